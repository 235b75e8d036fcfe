//! Cubic B-spline kernel (seed Eq 7), support 2h, in 1, 2 or 3 dimensions.
//!
//! W(r, h) = σ_d / h^d · f(q), q = r/h, with
//! f(q) = 1 − 3/2 q² + 3/4 q³ (q ≤ 1), ¼ (2 − q)³ (1 < q ≤ 2), 0 otherwise.
//!
//! The seed prints the normalisation garbled. Requiring ∫ W dV = 1:
//! - 1D: 2 ∫₀² f dq = 2 · (11/16 + 1/16) = 3/2           → σ₁ = 2/3
//! - 2D: 2π ∫₀² f q dq = 2π · (11/40 + 3/40) = 7π/10     → σ₂ = 10/(7π)
//! - 3D: 4π ∫₀² f q² dq = 4π · (19/120 + 11/120) = π     → σ₃ = 1/π
//!
//! (the seed's "N(δ)" list is the reciprocal of these: 3/2, 7π/10, π.)

use std::f64::consts::PI;

/// Cubic B-spline kernel for one spatial dimension count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubicSpline {
    pub dim: usize,
    sigma: f64,
}

impl CubicSpline {
    pub fn new(dim: usize) -> Self {
        let sigma = match dim {
            1 => 2.0 / 3.0,
            2 => 10.0 / (7.0 * PI),
            3 => 1.0 / PI,
            _ => panic!("kernel dimension must be 1, 2 or 3, got {dim}"),
        };
        CubicSpline { dim, sigma }
    }

    /// Normalisation σ_d / h^d.
    #[inline]
    pub fn norm(&self, h: f64) -> f64 {
        match self.dim {
            1 => self.sigma / h,
            2 => self.sigma / (h * h),
            _ => self.sigma / (h * h * h),
        }
    }

    /// Dimensionless shape f(q).
    #[inline]
    pub fn shape(q: f64) -> f64 {
        if q <= 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else if q <= 2.0 {
            let t = 2.0 - q;
            0.25 * t * t * t
        } else {
            0.0
        }
    }

    /// df/dq.
    #[inline]
    pub fn shape_deriv(q: f64) -> f64 {
        if q <= 1.0 {
            -3.0 * q + 2.25 * q * q
        } else if q <= 2.0 {
            let t = 2.0 - q;
            -0.75 * t * t
        } else {
            0.0
        }
    }

    /// Σ_j V_j W_ij and |Σ_j V_j ∇W_ij|·Δx at a particle of an infinite simple
    /// cubic lattice (square in 2D, uniform in 1D) of spacing Δx = 1 with
    /// h = `h_over_dx`. The first is the partition of unity (1 for an exact
    /// quadrature of ∫W = 1), the second vanishes by symmetry up to round-off.
    pub fn lattice_sums(&self, h_over_dx: f64) -> (f64, f64) {
        let h = h_over_dx;
        let n = (2.0 * h).ceil() as i64 + 1;
        let range = |d: usize| if d < self.dim { -n..=n } else { 0..=0 };
        let (mut sum_w, mut grad) = (0.0, [0.0f64; 3]);
        for a in range(0) {
            for b in range(1) {
                for c in range(2) {
                    let x = [a as f64, b as f64, c as f64];
                    let r = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
                    sum_w += self.w(r, h);
                    if r > 0.0 {
                        let (_, gf) = self.w_and_grad_factor(r, h);
                        // ∇_i W_ij with x_i − x_j = −x.
                        for d in 0..3 {
                            grad[d] -= gf * x[d];
                        }
                    }
                }
            }
        }
        let g = (grad[0] * grad[0] + grad[1] * grad[1] + grad[2] * grad[2]).sqrt();
        (sum_w, g)
    }

    /// W(r, h).
    #[inline]
    pub fn w(&self, r: f64, h: f64) -> f64 {
        self.norm(h) * Self::shape(r / h)
    }

    /// dW/dr (≤ 0).
    #[inline]
    pub fn dw_dr(&self, r: f64, h: f64) -> f64 {
        self.norm(h) / h * Self::shape_deriv(r / h)
    }

    /// W and (dW/dr)/r together, for gradients ∇W = (dW/dr)/r · x_ij.
    #[inline]
    pub fn w_and_grad_factor(&self, r: f64, h: f64) -> (f64, f64) {
        self.w_and_grad_factor_inv(r, 1.0 / h)
    }

    /// As [`w_and_grad_factor`](Self::w_and_grad_factor) with 1/h given.
    ///
    /// Branch-free (both pieces computed, one selected): in a pair loop the
    /// piece changes from one neighbour to the next, and a mispredicted
    /// branch costs more than the few extra multiplies.
    #[inline(always)]
    pub fn w_and_grad_factor_inv(&self, r: f64, inv_h: f64) -> (f64, f64) {
        let n = match self.dim {
            1 => self.sigma * inv_h,
            2 => self.sigma * inv_h * inv_h,
            _ => self.sigma * inv_h * inv_h * inv_h,
        };
        let q = r * inv_h;
        let t = (2.0 - q).max(0.0);
        let inner = q <= 1.0;
        let f = if inner {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else {
            0.25 * t * t * t
        };
        let df = if inner {
            -3.0 * q + 2.25 * q * q
        } else {
            -0.75 * t * t
        };
        // df/q is finite at q → 0 (≈ −3); r = 0 never occurs between distinct particles.
        let inv_r = if r > 0.0 { 1.0 / r } else { 0.0 };
        (n * f, n * df * inv_h * inv_r)
    }

    /// W and (dW/dr)/r of the first `m` pairs of a block given r² and 1/h.
    /// Elementwise and
    /// branch-free, so it vectorises; the AVX2 build of the same code is used
    /// where the CPU has it. Each lane computes exactly what
    /// [`w_and_grad_factor_inv`](Self::w_and_grad_factor_inv) does (IEEE
    /// +, ×, ÷, √ and max are exact in every vector width), so the results
    /// do not depend on the path taken.
    pub fn eval_block<const B: usize>(
        &self,
        m: usize,
        r2: &[f64; B],
        inv_h: &[f64; B],
        w: &mut [f64; B],
        gf: &mut [f64; B],
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { block_avx2(m, self.dim, self.sigma, r2, inv_h, w, gf) };
            return;
        }
        block_any(m, self.dim, self.sigma, r2, inv_h, w, gf)
    }

    /// As [`eval_block`](Self::eval_block), compiled for the instruction set
    /// of the caller (for pair loops that are themselves built for AVX2).
    #[inline(always)]
    pub fn eval_block_inline<const B: usize>(
        &self,
        m: usize,
        r2: &[f64; B],
        inv_h: &[f64; B],
        w: &mut [f64; B],
        gf: &mut [f64; B],
    ) {
        block_any(m, self.dim, self.sigma, r2, inv_h, w, gf)
    }
}

#[inline(always)]
fn block_dim<const D: usize, const B: usize>(
    m: usize,
    sigma: f64,
    r2: &[f64; B],
    inv_h: &[f64; B],
    w: &mut [f64; B],
    gf: &mut [f64; B],
) {
    for k in 0..m.min(B) {
        let ih = inv_h[k];
        let n = match D {
            1 => sigma * ih,
            2 => sigma * ih * ih,
            _ => sigma * ih * ih * ih,
        };
        let r = r2[k].sqrt();
        let q = r * ih;
        let t = (2.0 - q).max(0.0);
        let inner = q <= 1.0;
        let f = if inner {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else {
            0.25 * t * t * t
        };
        let df = if inner {
            -3.0 * q + 2.25 * q * q
        } else {
            -0.75 * t * t
        };
        let inv_r = if r > 0.0 { 1.0 / r } else { 0.0 };
        w[k] = n * f;
        gf[k] = n * df * ih * inv_r;
    }
}

#[inline(always)]
fn block_any<const B: usize>(
    m: usize,
    dim: usize,
    sigma: f64,
    r2: &[f64; B],
    inv_h: &[f64; B],
    w: &mut [f64; B],
    gf: &mut [f64; B],
) {
    match dim {
        1 => block_dim::<1, B>(m, sigma, r2, inv_h, w, gf),
        2 => block_dim::<2, B>(m, sigma, r2, inv_h, w, gf),
        _ => block_dim::<3, B>(m, sigma, r2, inv_h, w, gf),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn block_avx2<const B: usize>(
    m: usize,
    dim: usize,
    sigma: f64,
    r2: &[f64; B],
    inv_h: &[f64; B],
    w: &mut [f64; B],
    gf: &mut [f64; B],
) {
    block_any(m, dim, sigma, r2, inv_h, w, gf)
}
