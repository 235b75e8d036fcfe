//! Adiabatic (Taylor–Quinney) heating.

/// Default Taylor–Quinney coefficient: the fraction of plastic work turned to heat.
pub const DEFAULT_TAYLOR_QUINNEY: f64 = 0.9;

/// ΔT = β σy Δεp / (ρ Cp).
#[inline]
pub fn plastic_heating(beta: f64, yield_stress: f64, d_eps_p: f64, rho: f64, cp: f64) -> f64 {
    beta * yield_stress * d_eps_p / (rho * cp)
}

#[cfg(test)]
mod tests {
    #[test]
    fn heating_formula() {
        let dt = super::plastic_heating(0.9, 1e9, 0.1, 7850.0, 452.0);
        let expect = 0.9 * 1e9 * 0.1 / (7850.0 * 452.0);
        println!("ΔT = {dt:.3} K (expected {expect:.3})");
        assert!((dt - expect).abs() < 1e-12);
    }
}
