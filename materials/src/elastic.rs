//! Isotropic elasticity, given as (E, ν) or (K, G).

use serde::Deserialize;

/// Isotropic elastic constants, stored as bulk and shear modulus (Pa).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Elastic {
    pub bulk: f64,
    pub shear: f64,
}

/// How a material file gives its elasticity: either pair is accepted.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(untagged, deny_unknown_fields)]
pub enum ElasticInput {
    YoungPoisson {
        youngs_modulus: f64,
        poisson_ratio: f64,
    },
    BulkShear {
        bulk_modulus: f64,
        shear_modulus: f64,
    },
}

impl Elastic {
    pub fn from_e_nu(e: f64, nu: f64) -> Self {
        Elastic {
            bulk: e / (3.0 * (1.0 - 2.0 * nu)),
            shear: e / (2.0 * (1.0 + nu)),
        }
    }

    pub fn from_k_g(k: f64, g: f64) -> Self {
        Elastic { bulk: k, shear: g }
    }

    pub fn youngs(&self) -> f64 {
        9.0 * self.bulk * self.shear / (3.0 * self.bulk + self.shear)
    }

    pub fn poisson(&self) -> f64 {
        (3.0 * self.bulk - 2.0 * self.shear) / (2.0 * (3.0 * self.bulk + self.shear))
    }

    /// Lamé's first parameter λ.
    pub fn lambda(&self) -> f64 {
        self.bulk - 2.0 * self.shear / 3.0
    }

    /// Uniaxial-strain (P-wave) modulus K + 4G/3.
    pub fn p_wave_modulus(&self) -> f64 {
        self.bulk + 4.0 * self.shear / 3.0
    }
}

impl ElasticInput {
    pub fn resolve(&self) -> Elastic {
        match *self {
            ElasticInput::YoungPoisson {
                youngs_modulus,
                poisson_ratio,
            } => Elastic::from_e_nu(youngs_modulus, poisson_ratio),
            ElasticInput::BulkShear {
                bulk_modulus,
                shear_modulus,
            } => Elastic::from_k_g(bulk_modulus, shear_modulus),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn e_nu_round_trip() {
        let el = Elastic::from_e_nu(207e9, 0.3);
        let e_err = (el.youngs() - 207e9).abs() / 207e9;
        let nu_err = (el.poisson() - 0.3).abs();
        println!("E round-trip rel err {e_err:.2e}, nu abs err {nu_err:.2e} (tol 1e-12)");
        assert!(e_err < 1e-12 && nu_err < 1e-12);
        let g = 207e9 / 2.6;
        assert!((el.shear - g).abs() / g < 1e-12);
    }
}
