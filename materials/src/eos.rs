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
        let inv_rho0 = 1.0 / self.rho0;
        let mu = rho * inv_rho0 - 1.0;
        let k0 = self.rho0 * self.c0 * self.c0;
        let g = self.gamma0 + self.a * mu;
        let dg = self.a * inv_rho0;
        if mu > 0.0 {
            let alpha = 1.0 - 0.5 * self.gamma0;
            let beta = 0.5 * self.a;
            let num = k0 * mu * (1.0 + alpha * mu - beta * mu * mu);
            let dnum = k0 * (1.0 + mu * (2.0 * alpha - 3.0 * beta * mu));
            // LS-DYNA writes the S3 term over (μ+1)²; the seed prints (μ+1).
            // Every set here has S2 = S3 = 0, so the two readings agree.
            let (den, dden) = if self.s2 == 0.0 && self.s3 == 0.0 {
                (1.0 - (self.s1 - 1.0) * mu, -(self.s1 - 1.0))
            } else {
                let m1 = 1.0 / (mu + 1.0);
                (
                    1.0 - (self.s1 - 1.0) * mu
                        - self.s2 * mu * mu * m1
                        - self.s3 * mu * mu * mu * m1 * m1,
                    -(self.s1 - 1.0)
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
        match self {
            Eos::Linear { rho0, bulk } => EosAt {
                f: bulk * (rho / rho0 - 1.0),
                g: 0.0,
                df: bulk / rho0,
                dg: 0.0,
            },
            Eos::MieGruneisen(mg) => mg.at(rho),
        }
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
        match self {
            Eos::Linear { rho0, bulk } => bulk * rho / rho0,
            Eos::MieGruneisen(mg) => {
                // Along an isentrope dE = p ρ0/ρ² dρ (E per initial volume).
                let p = at.f + at.g * e;
                let dpdrho = at.df + at.dg * e + at.g * p * mg.rho0 * inv_rho * inv_rho;
                (rho * dpdrho).max(0.1 * mg.rho0 * mg.c0 * mg.c0)
            }
        }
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
