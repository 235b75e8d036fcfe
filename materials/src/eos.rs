//! Equations of state: Mie-Grüneisen with a cubic us–up fit (seed Eqs 3–4)
//! and a linear bulk law for purely elastic verification cases.

/// Mie-Grüneisen EOS in the LS-DYNA form the seed uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MieGruneisen {
    pub rho0: f64,
    /// us–up intercept C0, m/s.
    pub c0: f64,
    pub s1: f64,
    pub s2: f64,
    pub s3: f64,
    pub gamma0: f64,
    /// First-order volume correction to γ0.
    pub a: f64,
}

/// Pressure law of a material. Pressure is `p = f(ρ) + g(ρ)·E`, linear in
/// the internal energy per initial volume `E` (J/m³), which lets the solvers
/// update energy and pressure together without iteration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Eos {
    /// `p = K μ`, μ = ρ/ρ0 − 1.
    Linear {
        rho0: f64,
        bulk: f64,
    },
    MieGruneisen(MieGruneisen),
}

/// The EOS at one density: `p = f + g E` and the slopes `df/dρ`, `dg/dρ`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EosAt {
    pub f: f64,
    pub g: f64,
    pub df: f64,
    pub dg: f64,
}

/// A [`MieGruneisen`] with the constants of every evaluation computed once
/// (at model setup): the same operations on the same numbers, so the results
/// are bitwise those of [`MieGruneisen::at`] (which goes through it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MgPrepared {
    pub(crate) rho0: f64,
    pub(crate) inv_rho0: f64,
    /// ρ0 c0².
    pub(crate) k0: f64,
    pub(crate) gamma0: f64,
    pub(crate) a: f64,
    pub(crate) dg: f64,
    pub(crate) alpha: f64,
    pub(crate) beta: f64,
    pub(crate) two_alpha: f64,
    pub(crate) three_beta: f64,
    pub(crate) s1m1: f64,
    pub(crate) s2: f64,
    pub(crate) s3: f64,
    /// S2 = S3 = 0: the denominator is linear in μ.
    pub(crate) linear_den: bool,
    /// Floor of the tangent bulk modulus, 0.1 ρ0 c0².
    pub(crate) k_floor: f64,
}

impl MgPrepared {
    pub fn new(mg: &MieGruneisen) -> Self {
        let alpha = 1.0 - 0.5 * mg.gamma0;
        let beta = 0.5 * mg.a;
        let inv_rho0 = 1.0 / mg.rho0;
        MgPrepared {
            rho0: mg.rho0,
            inv_rho0,
            k0: mg.rho0 * mg.c0 * mg.c0,
            gamma0: mg.gamma0,
            a: mg.a,
            dg: mg.a * inv_rho0,
            alpha,
            beta,
            two_alpha: 2.0 * alpha,
            three_beta: 3.0 * beta,
            s1m1: mg.s1 - 1.0,
            s2: mg.s2,
            s3: mg.s3,
            linear_den: mg.s2 == 0.0 && mg.s3 == 0.0,
            k_floor: 0.1 * mg.rho0 * mg.c0 * mg.c0,
        }
    }

    /// `f`, `g` and their analytic density derivatives ([`MieGruneisen::at`]).
    #[inline(always)]
    pub fn eval(&self, rho: f64) -> EosAt {
        let inv_rho0 = self.inv_rho0;
        let mu = rho * inv_rho0 - 1.0;
        let k0 = self.k0;
        let g = self.gamma0 + self.a * mu;
        let dg = self.dg;
        if mu > 0.0 {
            let num = k0 * mu * (1.0 + self.alpha * mu - self.beta * mu * mu);
            let dnum = k0 * (1.0 + mu * (self.two_alpha - self.three_beta * mu));
            // LS-DYNA writes the S3 term over (μ+1)²; the seed prints (μ+1).
            // Every set here has S2 = S3 = 0, so the two readings agree.
            let (den, dden) = if self.linear_den {
                (1.0 - self.s1m1 * mu, -self.s1m1)
            } else {
                let m1 = 1.0 / (mu + 1.0);
                (
                    1.0 - self.s1m1 * mu
                        - self.s2 * mu * mu * m1
                        - self.s3 * mu * mu * mu * m1 * m1,
                    -self.s1m1
                        - self.s2 * mu * (mu + 2.0) * m1 * m1
                        - self.s3 * mu * mu * (mu + 3.0) * m1 * m1 * m1,
                )
            };
            let inv_den = 1.0 / den;
            let inv_den2 = inv_den * inv_den;
            EosAt {
                f: num * inv_den2,
                g,
                df: (dnum - 2.0 * num * dden * inv_den) * inv_den2 * inv_rho0,
                dg,
            }
        } else {
            EosAt {
                f: k0 * mu,
                g,
                df: k0 * inv_rho0,
                dg,
            }
        }
    }

    /// S2 = S3 = 0 (the denominator is linear in μ).
    pub fn linear_den(&self) -> bool {
        self.linear_den
    }

    /// [`Eos::tangent_bulk_inv`].
    #[inline(always)]
    pub fn tangent_bulk_inv(&self, rho: f64, inv_rho: f64, e: f64, at: &EosAt) -> f64 {
        // Along an isentrope dE = p ρ0/ρ² dρ (E per initial volume).
        let p = at.f + at.g * e;
        let dpdrho = at.df + at.dg * e + at.g * p * self.rho0 * inv_rho * inv_rho;
        (rho * dpdrho).max(self.k_floor)
    }
}

/// An [`Eos`] prepared once (see [`MgPrepared`]); bitwise the same results.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PreparedEos {
    Linear { rho0: f64, bulk: f64, df: f64 },
    MieGruneisen(MgPrepared),
}

impl PreparedEos {
    pub fn new(eos: &Eos) -> Self {
        match *eos {
            Eos::Linear { rho0, bulk } => PreparedEos::Linear {
                rho0,
                bulk,
                df: bulk / rho0,
            },
            Eos::MieGruneisen(mg) => PreparedEos::MieGruneisen(MgPrepared::new(&mg)),
        }
    }

    /// [`Eos::at`].
    #[inline(always)]
    pub fn eval(&self, rho: f64) -> EosAt {
        match self {
            PreparedEos::Linear { rho0, bulk, df } => EosAt {
                f: bulk * (rho / rho0 - 1.0),
                g: 0.0,
                df: *df,
                dg: 0.0,
            },
            PreparedEos::MieGruneisen(mg) => mg.eval(rho),
        }
    }

    /// [`Eos::tangent_bulk_inv`].
    #[inline(always)]
    pub fn tangent_bulk_inv(&self, rho: f64, inv_rho: f64, e: f64, at: &EosAt) -> f64 {
        match self {
            PreparedEos::Linear { rho0, bulk, .. } => bulk * rho / rho0,
            PreparedEos::MieGruneisen(mg) => mg.tangent_bulk_inv(rho, inv_rho, e, at),
        }
    }
}

impl MieGruneisen {
    /// `(f, g)` with `p = f + g E`.
    #[inline]
    pub fn coefficients(&self, rho: f64) -> (f64, f64) {
        let a = self.at(rho);
        (a.f, a.g)
    }

    /// `f`, `g` and their analytic density derivatives in one pass (the
    /// solvers need both every step: the pressure and the sound speed).
    #[inline]
    pub fn at(&self, rho: f64) -> EosAt {
        MgPrepared::new(self).eval(rho)
    }

    /// Hugoniot state for particle velocity `up`: (ρ, E per initial volume, p = ρ0 us up).
    pub fn hugoniot(&self, up: f64) -> (f64, f64, f64) {
        let us = self.c0 + self.s1 * up;
        let rho = self.rho0 * us / (us - up);
        (rho, 0.5 * self.rho0 * up * up, self.rho0 * us * up)
    }
}

impl Eos {
    pub fn rho0(&self) -> f64 {
        match self {
            Eos::Linear { rho0, .. } => *rho0,
            Eos::MieGruneisen(mg) => mg.rho0,
        }
    }

    /// `(f, g)` with `p = f + g E`.
    #[inline]
    pub fn coefficients(&self, rho: f64) -> (f64, f64) {
        let a = self.at(rho);
        (a.f, a.g)
    }

    /// `f`, `g` and their density derivatives.
    #[inline]
    pub fn at(&self, rho: f64) -> EosAt {
        PreparedEos::new(self).eval(rho)
    }

    /// Pressure at density ρ and internal energy per initial volume E.
    pub fn pressure(&self, rho: f64, e: f64) -> f64 {
        let (f, g) = self.coefficients(rho);
        f + g * e
    }

    /// Isentropic bulk modulus ρ dp/dρ at (ρ, E); used for wave speeds and dt.
    #[inline]
    pub fn tangent_bulk(&self, rho: f64, e: f64) -> f64 {
        self.tangent_bulk_at(rho, e, &self.at(rho))
    }

    /// [`Eos::tangent_bulk`] from an evaluation `at` = `self.at(rho)`.
    #[inline]
    pub fn tangent_bulk_at(&self, rho: f64, e: f64, at: &EosAt) -> f64 {
        self.tangent_bulk_inv(rho, 1.0 / rho, e, at)
    }

    /// [`Eos::tangent_bulk_at`] given also `inv_rho` = 1/ρ (no division on
    /// the path from E).
    #[inline]
    pub fn tangent_bulk_inv(&self, rho: f64, inv_rho: f64, e: f64, at: &EosAt) -> f64 {
        PreparedEos::new(self).tangent_bulk_inv(rho, inv_rho, e, at)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fe_seed() -> MieGruneisen {
        MieGruneisen {
            rho0: 7850.0,
            c0: 4569.0,
            s1: 1.49,
            s2: 0.0,
            s3: 0.0,
            gamma0: 2.17,
            a: 0.46,
        }
    }

    fn cu() -> MieGruneisen {
        MieGruneisen {
            rho0: 8930.0,
            c0: 3940.0,
            s1: 1.489,
            s2: 0.0,
            s3: 0.0,
            gamma0: 2.02,
            a: 0.47,
        }
    }

    #[test]
    fn hugoniot_pressure_matches_rankine_hugoniot() {
        let mut worst = 0.0_f64;
        for mg in [fe_seed(), cu()] {
            for i in 1..=20 {
                let up = 50.0 * i as f64; // to 1 km/s
                let (rho, e, p_rh) = mg.hugoniot(up);
                let p = Eos::MieGruneisen(mg).pressure(rho, e);
                worst = worst.max((p - p_rh).abs() / p_rh);
            }
        }
        println!("MG Hugoniot p vs rho0*us*up, up <= 1 km/s: worst rel err {worst:.2e} (tol 5e-3)");
        assert!(worst <= 5e-3);
    }

    #[test]
    fn cu_plate_impact_reference() {
        let (_, _, p) = cu().hugoniot(250.0);
        println!("Cu on Cu 500 m/s: P = {:.4} GPa (reference 9.63)", p / 1e9);
        assert!((p / 1e9 - 9.63).abs() < 0.01);
    }

    /// The analytic slopes against central differences, in compression and
    /// expansion, with and without S2/S3 terms.
    #[test]
    fn analytic_slopes_match_finite_differences() {
        let mut with_s23 = fe_seed();
        with_s23.s2 = 0.3;
        with_s23.s3 = -0.2;
        let mut worst = 0.0_f64;
        for mg in [fe_seed(), cu(), with_s23] {
            for k in -20..=40 {
                let rho = mg.rho0 * (1.0 + 0.01 * k as f64 + 0.0013);
                let h = 1e-6 * rho;
                let a = mg.at(rho);
                let (f1, g1) = mg.coefficients(rho + h);
                let (f0, g0) = mg.coefficients(rho - h);
                let df = (f1 - f0) / (2.0 * h);
                let dg = (g1 - g0) / (2.0 * h);
                let scale = mg.rho0 * mg.c0 * mg.c0 / mg.rho0;
                worst = worst.max((a.df - df).abs() / scale);
                worst = worst.max((a.dg - dg).abs() / (mg.a / mg.rho0));
            }
        }
        println!("MG analytic df/drho, dg/drho vs central differences: worst rel err {worst:.2e} (tol 1e-6)");
        assert!(worst < 1e-6);
    }

    #[test]
    fn small_strain_bulk_modulus() {
        let mg = fe_seed();
        let k = Eos::MieGruneisen(mg).tangent_bulk(mg.rho0, 0.0);
        let k0 = mg.rho0 * mg.c0 * mg.c0;
        println!("MG tangent bulk at rho0 {k:.4e} vs rho0 c0^2 {k0:.4e}");
        assert!((k - k0).abs() / k0 < 1e-4);
    }
}
