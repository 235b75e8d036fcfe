//! The 4-node axisymmetric quad with one-point integration.
//!
//! Quantities are per radian: volume V = r̄ A, mass ρ V, nodal forces and
//! energies all refer to one radian of the revolved body. r̄ is the mean of
//! the nodal radii (the isoparametric centre), so V B_ra + A/4 = ∂V/∂r_a
//! exactly and the internal force is the exact gradient of the pressure
//! work; the hoop rate v̄_r / r̄ never divides by zero on the axis.

/// Centroid geometry of one quad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geom {
    pub area: f64,
    /// Mean nodal radius.
    pub rbar: f64,
    /// Volume per radian, r̄ A.
    pub vol: f64,
    /// ∂N_a/∂r at the centre (Flanagan–Belytschko: (1/A) ∂A/∂r_a).
    pub br: [f64; 4],
    /// ∂N_a/∂z at the centre.
    pub bz: [f64; 4],
}

#[inline]
pub fn geometry(x: &[[f64; 2]; 4]) -> Geom {
    let (r, z) = ([x[0][0], x[1][0], x[2][0], x[3][0]], [x[0][1], x[1][1], x[2][1], x[3][1]]);
    let a2 = (r[2] - r[0]) * (z[3] - z[1]) - (r[3] - r[1]) * (z[2] - z[0]);
    let area = 0.5 * a2;
    let inv = 1.0 / a2;
    let br = [
        (z[1] - z[3]) * inv,
        (z[2] - z[0]) * inv,
        (z[3] - z[1]) * inv,
        (z[0] - z[2]) * inv,
    ];
    let bz = [
        (r[3] - r[1]) * inv,
        (r[0] - r[2]) * inv,
        (r[1] - r[3]) * inv,
        (r[2] - r[0]) * inv,
    ];
    let rbar = 0.25 * (r[0] + r[1] + r[2] + r[3]);
    Geom {
        area,
        rbar,
        vol: rbar * area,
        br,
        bz,
    }
}

/// Rate of deformation (Sym6: rr, zz, θθ, rz, 0, 0) and spin ([W_rz, 0, 0]).
#[inline]
pub fn rates(g: &Geom, v: &[[f64; 2]; 4]) -> ([f64; 6], [f64; 3]) {
    let mut drr = 0.0;
    let mut dzz = 0.0;
    let mut lrz = 0.0; // ∂v_r/∂z
    let mut lzr = 0.0; // ∂v_z/∂r
    let mut vr = 0.0;
    for a in 0..4 {
        drr += g.br[a] * v[a][0];
        dzz += g.bz[a] * v[a][1];
        lrz += g.bz[a] * v[a][0];
        lzr += g.br[a] * v[a][1];
        vr += v[a][0];
    }
    let dtt = 0.25 * vr / g.rbar;
    (
        [drr, dzz, dtt, 0.5 * (lrz + lzr), 0.0, 0.0],
        [0.5 * (lrz - lzr), 0.0, 0.0],
    )
}

/// Nodal internal forces (per radian) from the Cauchy stress
/// `[σrr, σzz, σθθ, σrz]`: f_a = −∂/∂x_a of the stress work.
#[inline]
pub fn stress_forces(g: &Geom, sig: &[f64; 4]) -> [[f64; 2]; 4] {
    let [srr, szz, stt, srz] = *sig;
    let hoop = 0.25 * g.area * stt;
    let mut f = [[0.0; 2]; 4];
    for a in 0..4 {
        f[a][0] = -(g.vol * (srr * g.br[a] + srz * g.bz[a]) + hoop);
        f[a][1] = -g.vol * (srz * g.br[a] + szz * g.bz[a]);
    }
    f
}

/// Flanagan–Belytschko hourglass shape vector: Γ = (1, −1, 1, −1)
/// orthogonalised against the linear fields, γ_a = Γ_a − (Γ·r) b_ra − (Γ·z) b_za.
#[inline]
pub fn hourglass_gamma(g: &Geom, x: &[[f64; 2]; 4]) -> [f64; 4] {
    let hr = x[0][0] - x[1][0] + x[2][0] - x[3][0];
    let hz = x[0][1] - x[1][1] + x[2][1] - x[3][1];
    let h = [1.0, -1.0, 1.0, -1.0];
    let mut gam = [0.0; 4];
    for a in 0..4 {
        gam[a] = h[a] - hr * g.br[a] - hz * g.bz[a];
    }
    gam
}

/// Hourglass mode velocities q_i = Σ γ_a v_ia (zero for any linear field).
#[inline]
pub fn hourglass_velocity(gam: &[f64; 4], v: &[[f64; 2]; 4]) -> [f64; 2] {
    let mut q = [0.0; 2];
    for a in 0..4 {
        q[0] += gam[a] * v[a][0];
        q[1] += gam[a] * v[a][1];
    }
    q
}

/// Viscous hourglass coefficient (per radian), LS-DYNA type-1 style:
/// a_h = QH ρ c √A r̄ / 4, so a mode of nodal amplitude u feels about
/// QH × critical damping.
#[inline]
pub fn hourglass_coefficient(qh: f64, rho: f64, c: f64, g: &Geom) -> f64 {
    0.25 * qh * rho * c * g.area.sqrt() * g.rbar
}

/// Characteristic length for the time step: area over the longest diagonal
/// (≈ 0.71 h for a square), the conservative quad estimate.
#[inline]
pub fn char_length(x: &[[f64; 2]; 4], area: f64) -> f64 {
    let d02 = (x[2][0] - x[0][0]).powi(2) + (x[2][1] - x[0][1]).powi(2);
    let d13 = (x[3][0] - x[1][0]).powi(2) + (x[3][1] - x[1][1]).powi(2);
    area / d02.max(d13).sqrt()
}

/// Bulk viscosity (compression only): q = ρ l (q2 l ε̇v² + q1 c |ε̇v|).
#[inline]
pub fn bulk_viscosity(q_lin: f64, q_quad: f64, rho: f64, c: f64, l: f64, vol_rate: f64) -> f64 {
    if vol_rate < 0.0 {
        rho * l * (q_quad * l * vol_rate * vol_rate - q_lin * c * vol_rate)
    } else {
        0.0
    }
}

/// Stable step of one element: l / (Q + √(Q² + c²)), Q = q1 c + q2 l |ε̇v| (compression).
#[inline]
pub fn element_dt(q_lin: f64, q_quad: f64, c: f64, l: f64, vol_rate: f64) -> f64 {
    let qv = if vol_rate < 0.0 {
        q_lin * c + q_quad * l * (-vol_rate)
    } else {
        0.0
    };
    l / (qv + (qv * qv + c * c).sqrt())
}
