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

impl MieGruneisen {
    /// `(f, g)` with `p = f + g E`.
    pub fn coefficients(&self, rho: f64) -> (f64, f64) {
        let mu = rho / self.rho0 - 1.0;
        let k0 = self.rho0 * self.c0 * self.c0;
        let g = self.gamma0 + self.a * mu;
        if mu > 0.0 {
            let num = k0 * mu * (1.0 + (1.0 - 0.5 * self.gamma0) * mu - 0.5 * self.a * mu * mu);
            // LS-DYNA writes the S3 term over (μ+1)²; the seed prints (μ+1).
            // Every set here has S2 = S3 = 0, so the two readings agree.
            let den = 1.0
                - (self.s1 - 1.0) * mu
                - self.s2 * mu * mu / (mu + 1.0)
                - self.s3 * mu * mu * mu / ((mu + 1.0) * (mu + 1.0));
            (num / (den * den), g)
        } else {
            (k0 * mu, g)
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
    pub fn coefficients(&self, rho: f64) -> (f64, f64) {
        match self {
            Eos::Linear { rho0, bulk } => (bulk * (rho / rho0 - 1.0), 0.0),
            Eos::MieGruneisen(mg) => mg.coefficients(rho),
        }
    }

    /// Pressure at density ρ and internal energy per initial volume E.
    pub fn pressure(&self, rho: f64, e: f64) -> f64 {
        let (f, g) = self.coefficients(rho);
        f + g * e
    }

    /// Isentropic bulk modulus ρ dp/dρ at (ρ, E); used for wave speeds and dt.
    pub fn tangent_bulk(&self, rho: f64, e: f64) -> f64 {
        match self {
            Eos::Linear { rho0, bulk } => bulk * rho / rho0,
            Eos::MieGruneisen(mg) => {
                let h = 1e-6 * rho;
                let (f1, g1) = mg.coefficients(rho + h);
                let (f0, g0) = mg.coefficients(rho - h);
                let p = self.pressure(rho, e);
                // Along an isentrope dE = p ρ0/ρ² dρ (E per initial volume).
                let dpdrho = (f1 - f0 + (g1 - g0) * e) / (2.0 * h)
                    + mg.coefficients(rho).1 * p * mg.rho0 / (rho * rho);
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

    #[test]
    fn small_strain_bulk_modulus() {
        let mg = fe_seed();
        let k = Eos::MieGruneisen(mg).tangent_bulk(mg.rho0, 0.0);
        let k0 = mg.rho0 * mg.c0 * mg.c0;
        println!("MG tangent bulk at rho0 {k:.4e} vs rho0 c0^2 {k0:.4e}");
        assert!((k - k0).abs() / k0 < 1e-4);
    }
}
