//! Johnson-Cook cumulative damage (seed Eq 2).
//!
//! Sign convention: the triaxiality is `σ* = σm/σeq = −p/σeq`, the mean
//! stress over the von Mises stress, positive in tension (Johnson & Cook 1985).
//! With D3 < 0, tension lowers the failure strain and compression raises it.
//! The seed writes "P/σeff" with P the mean stress; this is the same ratio.

/// JC failure-strain constants D1..D5.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JcDamage {
    pub d1: f64,
    pub d2: f64,
    pub d3: f64,
    pub d4: f64,
    pub d5: f64,
}

/// Failure strain is floored here so printed sets with D1 < 0 cannot give
/// a negative or zero εf (which would fail on the first plastic increment).
pub const MIN_FAILURE_STRAIN: f64 = 1e-4;

impl JcDamage {
    /// εf = [D1 + D2 exp(D3 σ*)] [1 + D4 ln ε*] [1 + D5 T*], ε* floored at 1.
    pub fn failure_strain(&self, triaxiality: f64, eps_dot_star: f64, t_star: f64) -> f64 {
        let star = eps_dot_star.max(1.0);
        let ef = (self.d1 + self.d2 * (self.d3 * triaxiality).exp())
            * (1.0 + self.d4 * star.ln())
            * (1.0 + self.d5 * t_star);
        if ef.is_finite() {
            ef.max(MIN_FAILURE_STRAIN)
        } else {
            f64::INFINITY
        }
    }

    /// Damage increment Δεp/εf.
    pub fn increment(&self, d_eps_p: f64, triaxiality: f64, eps_dot_star: f64, t_star: f64) -> f64 {
        if d_eps_p <= 0.0 {
            return 0.0;
        }
        d_eps_p / self.failure_strain(triaxiality, eps_dot_star, t_star)
    }
}

/// Triaxiality σ* = −p/σeq; zero when there is no deviatoric stress.
pub fn triaxiality(pressure: f64, von_mises: f64) -> f64 {
    if von_mises > 0.0 {
        (-pressure / von_mises).clamp(-10.0, 10.0)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tension_fails_sooner_than_compression() {
        let cu = JcDamage {
            d1: 0.54,
            d2: 4.89,
            d3: -3.03,
            d4: 0.014,
            d5: 1.12,
        };
        let tens = cu.failure_strain(1.0 / 3.0, 1.0, 0.0);
        let comp = cu.failure_strain(-1.0 / 3.0, 1.0, 0.0);
        let expect = 0.54 + 4.89 * (-3.03_f64 / 3.0).exp();
        println!("OFHC Cu εf(σ*=1/3) = {tens:.4} (analytic {expect:.4}), εf(σ*=-1/3) = {comp:.4}");
        assert!((tens - expect).abs() < 1e-12);
        assert!(comp > tens);
    }

    #[test]
    fn negative_d1_is_floored() {
        let paper_al = JcDamage {
            d1: -0.54,
            d2: 4.89,
            d3: -3.03,
            d4: 0.014,
            d5: 1.12,
        };
        assert_eq!(paper_al.failure_strain(2.0, 1.0, 0.0), MIN_FAILURE_STRAIN);
    }
}
