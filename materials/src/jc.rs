//! Johnson-Cook flow stress (seed Eq 1) and its radial-return map.

/// Johnson-Cook strength: σy = (A + B εpⁿ)(1 + C ln ε*)(1 − T*ᵐ).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JohnsonCook {
    pub a: f64,
    pub b: f64,
    pub n: f64,
    pub c: f64,
    pub m: f64,
    /// Reference (room) temperature of the fit, K.
    pub t_ref: f64,
    /// Melt temperature, K. At or above it the deviatoric strength is zero.
    pub t_melt: f64,
    /// Reference strain rate ε̇0, 1/s.
    pub eps_dot0: f64,
    /// LAMMPS MACHDYN comments the thermal term out; switch it off to compare.
    pub thermal_softening: bool,
}

impl JohnsonCook {
    /// Homologous temperature T* = (T − Tref)/(Tm − Tref), clamped to [0, 1].
    pub fn homologous_temperature(&self, temp: f64) -> f64 {
        ((temp - self.t_ref) / (self.t_melt - self.t_ref)).clamp(0.0, 1.0)
    }

    /// Thermal factor 1 − T*ᵐ, 0 at and above melt. With softening off the
    /// strength does not depend on temperature at all, melt included: that
    /// is LAMMPS `smd/tlsph` Johnson-Cook, which splat is compared against.
    pub fn thermal_factor(&self, temp: f64) -> f64 {
        if !self.thermal_softening {
            return 1.0;
        }
        if temp >= self.t_melt {
            return 0.0;
        }
        1.0 - self.homologous_temperature(temp).powf(self.m)
    }

    /// Rate factor 1 + C ln ε*, with ε* = ε̇p/ε̇0 floored at 1.
    pub fn rate_factor(&self, eps_dot_p: f64) -> f64 {
        let star = (eps_dot_p / self.eps_dot0).max(1.0);
        1.0 + self.c * star.ln()
    }

    fn hardening(&self, eps_p: f64) -> f64 {
        self.a + self.b * eps_p.max(0.0).powf(self.n)
    }

    /// Flow stress σy (Pa) at plastic strain εp, plastic strain rate ε̇p (1/s) and T (K).
    pub fn flow_stress(&self, eps_p: f64, eps_dot_p: f64, temp: f64) -> f64 {
        self.hardening(eps_p) * self.rate_factor(eps_dot_p) * self.thermal_factor(temp)
    }
}

/// Result of one radial return.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReturnMap {
    /// Deviatoric stress after the return.
    pub s: crate::Sym6,
    /// Plastic strain increment Δεp ≥ 0.
    pub d_eps_p: f64,
    /// Flow stress at the returned state (the trial von Mises stress if elastic).
    pub yield_stress: f64,
}

/// Radial return of a trial deviatoric stress onto the JC yield surface.
///
/// Solves `σ_trial − 3G Δεp − σy(εp + Δεp, Δεp/dt, T) = 0` for Δεp with a
/// bracketed Newton iteration, so the returned state satisfies
/// `|σvm − σy| ≤ 1e-12 σy`. Temperature is held at its start-of-step value
/// (heating is applied by the caller after the return).
pub fn radial_return(
    jc: &JohnsonCook,
    shear_modulus: f64,
    s_trial: &crate::Sym6,
    eps_p: f64,
    temp: f64,
    dt: f64,
) -> ReturnMap {
    let hard0 = jc.static_hardening(eps_p);
    radial_return_with(
        jc,
        shear_modulus,
        s_trial,
        eps_p,
        hard0,
        jc.thermal_factor(temp),
        dt,
    )
}

impl JohnsonCook {
    /// Hardening term A + B εpⁿ at the start of a step (A at εp = 0).
    #[inline]
    pub fn static_hardening(&self, eps_p: f64) -> f64 {
        if eps_p > 0.0 {
            self.a + self.b * eps_p.powf(self.n)
        } else {
            self.a
        }
    }
}

/// [`radial_return`] with the start-of-step hardening `hard0` =
/// [`JohnsonCook::static_hardening`]`(eps_p)` and `thermal` =
/// [`JohnsonCook::thermal_factor`]`(temp)` given (callers may cache them: both
/// change only when εp or T do).
#[inline]
pub fn radial_return_with(
    jc: &JohnsonCook,
    shear_modulus: f64,
    s_trial: &crate::Sym6,
    eps_p: f64,
    hard0: f64,
    thermal: f64,
    dt: f64,
) -> ReturnMap {
    let q2 = 1.5 * crate::tensor::ddot(s_trial, s_trial);
    match return_scale(jc, shear_modulus, q2, eps_p, hard0, thermal, dt) {
        ReturnScale::Melted => ReturnMap {
            s: [0.0; 6],
            d_eps_p: 0.0,
            yield_stress: 0.0,
        },
        ReturnScale::Elastic { yield_stress } => ReturnMap {
            s: *s_trial,
            d_eps_p: 0.0,
            yield_stress,
        },
        ReturnScale::Plastic {
            scale,
            d_eps_p,
            yield_stress,
        } => ReturnMap {
            s: crate::tensor::scale(s_trial, scale),
            d_eps_p,
            yield_stress,
        },
    }
}

/// The outcome of a radial return for a trial deviator of any storage (the
/// full tensor or its axisymmetric components), given its `q2` = 3/2 s:s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReturnScale {
    /// Melted: no deviatoric strength at all (the deviator is zero).
    Melted,
    /// On or inside the surface: the trial deviator stands.
    Elastic { yield_stress: f64 },
    /// The returned deviator is the trial one times `scale`.
    Plastic {
        scale: f64,
        d_eps_p: f64,
        yield_stress: f64,
    },
}

/// The scalar part of [`radial_return_with`]: the elastic exits inline, the
/// plastic iteration out of line (most points are elastic in most steps).
#[inline(always)]
pub fn return_scale(
    jc: &JohnsonCook,
    shear_modulus: f64,
    q2: f64,
    eps_p: f64,
    hard0: f64,
    thermal: f64,
    dt: f64,
) -> ReturnScale {
    if thermal <= 0.0 {
        return ReturnScale::Melted;
    }
    let sy0 = hard0 * thermal;
    // Elastic test on squares: no square root on the common elastic path.
    if q2 <= sy0 * sy0 {
        return ReturnScale::Elastic { yield_stress: sy0 };
    }
    plastic_return(jc, shear_modulus, q2, eps_p, sy0, thermal, dt)
}

#[inline(never)]
fn plastic_return(
    jc: &JohnsonCook,
    shear_modulus: f64,
    q2: f64,
    eps_p: f64,
    sy0: f64,
    thermal: f64,
    dt: f64,
) -> ReturnScale {
    let q_trial = q2.sqrt();
    if q_trial <= sy0 {
        // Within rounding of the surface.
        return ReturnScale::Elastic { yield_stress: sy0 };
    }
    let g3 = 3.0 * shear_modulus;
    let rate_ref = if dt > 0.0 {
        dt * jc.eps_dot0
    } else {
        f64::INFINITY
    };
    // Flow stress and its derivative in Δεp (T is frozen over the return, so
    // the thermal factor is computed once): one powf and one ln per iterate.
    let flow = |dp: f64| -> (f64, f64) {
        let e = eps_p + dp;
        let (h, dh) = if e > 0.0 {
            let p = e.powf(jc.n);
            (jc.a + jc.b * p, jc.b * jc.n * p / e)
        } else {
            (jc.a, 0.0)
        };
        let star = dp / rate_ref;
        let (rf, drf) = if star > 1.0 {
            (1.0 + jc.c * star.ln(), jc.c / dp)
        } else {
            (1.0, 0.0)
        };
        (h * rf * thermal, (dh * rf + h * drf) * thermal)
    };
    // r(0) > 0 and r(q_trial/3G) ≤ 0: the root is bracketed; Newton with bisection fallback.
    let (mut lo, mut hi) = (0.0_f64, q_trial / g3);
    let mut dp = (q_trial - sy0) / g3;
    let mut sy = sy0;
    for _ in 0..100 {
        let (f, df) = flow(dp);
        sy = f;
        let r = q_trial - g3 * dp - f;
        if r > 0.0 {
            lo = dp;
        } else {
            hi = dp;
        }
        if r.abs() <= 1e-11 * f.max(1e-300) || hi - lo <= 1e-16 * hi.max(1e-300) {
            break;
        }
        let newton = dp + r / (g3 + df);
        dp = if newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
    }
    // Scale to the converged flow stress, not to q_trial - 3GΔεp: that
    // difference cancels to ε·q_trial, which near melt (σy ~ 1e-6 q_trial)
    // leaves the point far off the surface in relative terms.
    let scale = if q_trial > 0.0 { sy / q_trial } else { 0.0 };
    ReturnScale::Plastic {
        scale,
        d_eps_p: dp,
        yield_stress: sy,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensor::von_mises;

    pub(crate) fn steel_4340() -> JohnsonCook {
        JohnsonCook {
            a: 792e6,
            b: 510e6,
            n: 0.26,
            c: 0.014,
            m: 1.03,
            t_ref: 300.0,
            t_melt: 1793.0,
            eps_dot0: 1.0,
            thermal_softening: true,
        }
    }

    #[test]
    fn return_lands_on_yield_surface() {
        let jc = steel_4340();
        let g = 80e9;
        let mut worst = 0.0_f64;
        for &(k, eps_p, temp, dt) in &[
            (2.0, 0.0, 300.0, 1e-9),
            (10.0, 0.1, 500.0, 1e-10),
            (50.0, 1.0, 1200.0, 1e-8),
            (1.01, 0.0, 300.0, 1e-6),
            (200.0, 3.0, 1700.0, 1e-11),
        ] {
            let sy = jc.flow_stress(eps_p, 0.0, temp);
            let s_trial = [
                2.0 * k * sy / 3.0,
                -k * sy / 3.0,
                -k * sy / 3.0,
                0.1 * sy,
                0.0,
                0.05 * sy,
            ];
            let r = radial_return(&jc, g, &s_trial, eps_p, temp, dt);
            let f = (von_mises(&r.s) - r.yield_stress).abs() / r.yield_stress;
            worst = worst.max(f);
            assert!(r.d_eps_p > 0.0);
        }
        println!("radial return |f|/σy worst = {worst:.2e} (tol 1e-10)");
        assert!(worst <= 1e-10);
    }

    #[test]
    fn elastic_trial_is_untouched() {
        let jc = steel_4340();
        let s = [100e6, -50e6, -50e6, 0.0, 0.0, 0.0];
        let r = radial_return(&jc, 80e9, &s, 0.0, 300.0, 1e-9);
        assert_eq!(r.s, s);
        assert_eq!(r.d_eps_p, 0.0);
    }

    #[test]
    fn rate_floor_and_melt() {
        let jc = steel_4340();
        assert_eq!(jc.rate_factor(0.0), 1.0);
        assert_eq!(jc.rate_factor(0.5), 1.0);
        assert!(jc.rate_factor(1e6) > 1.19);
        assert_eq!(jc.flow_stress(0.5, 1e5, 1793.0), 0.0);
        assert_eq!(jc.flow_stress(0.5, 1e5, 2000.0), 0.0);
        let off = JohnsonCook {
            thermal_softening: false,
            ..jc
        };
        assert_eq!(off.flow_stress(0.0, 0.0, 1000.0), 792e6);
        assert_eq!(
            off.flow_stress(0.0, 0.0, 2000.0),
            792e6,
            "no melt cutoff when off"
        );
    }
}
