//! The 4-node axisymmetric quad with one-point integration.
//!
//! Quantities are per radian: volume V = ∫ r dA = r̄ A with r̄ the radius of
//! the area centroid (exact for the straight-edged quad), mass ρ V, nodal
//! forces and energies all refer to one radian of the revolved body.
//!
//! The in-plane rates use the centroid B-matrix; the hoop rate is what the
//! exact volume rate leaves over, D_θθ = V̇/V − D_rr − D_zz (the
//! volume-weighted mean of v_r/r, equal to a for v_r = a r). The internal
//! force is the exact gradient of the stress work, so a uniform hydrostatic
//! stress balances every interior node on any mesh, and nothing divides by
//! a nodal radius (the axis is safe).

// The kernels index several per-node arrays with one node counter.
#![allow(clippy::needless_range_loop)]

use crate::hex::element::Lanes;

/// Centroid geometry of one quad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geom {
    pub area: f64,
    /// Radius of the area centroid, V / A.
    pub rbar: f64,
    /// Volume per radian, ∫ r dA.
    pub vol: f64,
    /// ∂V/∂x_a, per node (r, z).
    pub dvol: [[f64; 2]; 4],
    /// ∂N_a/∂r at the centre (Flanagan–Belytschko: (1/A) ∂A/∂r_a).
    pub br: [f64; 4],
    /// ∂N_a/∂z at the centre.
    pub bz: [f64; 4],
}

#[inline]
pub fn geometry(x: &[[f64; 2]; 4]) -> Geom {
    // One formula: the lane kernel with a single lane (bitwise the same).
    let r = x.map(|p| Lanes([p[0]]));
    let z = x.map(|p| Lanes([p[1]]));
    let g = geometry_lanes::<1>(&r, &z);
    Geom {
        area: g.area.0[0],
        rbar: g.rbar.0[0],
        vol: g.vol.0[0],
        dvol: g.dvol.map(|d| [d[0].0[0], d[1].0[0]]),
        br: g.br.map(|b| b.0[0]),
        bz: g.bz.map(|b| b.0[0]),
    }
}

/// `g` as a one-lane block, for the scalar forms of the lane kernels.
fn one_lane(g: &Geom) -> GeomLanes<1> {
    let l = |v: f64| Lanes([v]);
    GeomLanes {
        area: l(g.area),
        rbar: l(g.rbar),
        vol: l(g.vol),
        dvol: g.dvol.map(|d| [l(d[0]), l(d[1])]),
        br: g.br.map(l),
        bz: g.bz.map(l),
    }
}

/// Rate of deformation (Sym6: rr, zz, θθ, rz, 0, 0) and spin ([W_rz, 0, 0]).
/// One formula: the lane kernel with a single lane.
#[inline]
pub fn rates(g: &Geom, v: &[[f64; 2]; 4]) -> ([f64; 6], [f64; 3]) {
    let (d, w) = rates_lanes(
        &one_lane(g),
        &v.map(|p| Lanes([p[0]])),
        &v.map(|p| Lanes([p[1]])),
    );
    (
        [d[0].0[0], d[1].0[0], d[2].0[0], d[3].0[0], 0.0, 0.0],
        [w.0[0], 0.0, 0.0],
    )
}

/// Nodal internal forces (per radian) from the Cauchy stress
/// `[σrr, σzz, σθθ, σrz]`: f_a = −∂/∂x_a of the stress work (the lane kernel
/// with a single lane).
#[inline]
pub fn stress_forces(g: &Geom, sig: &[f64; 4]) -> [[f64; 2]; 4] {
    let f = stress_forces_lanes(&one_lane(g), &sig.map(|s| Lanes([s])));
    f.map(|fa| [fa[0].0[0], fa[1].0[0]])
}

/// Flanagan–Belytschko hourglass shape vector: Γ = (1, −1, 1, −1)
/// orthogonalised against the linear fields, γ_a = Γ_a − (Γ·r) b_ra − (Γ·z) b_za.
#[inline]
pub fn hourglass_gamma(g: &Geom, x: &[[f64; 2]; 4]) -> [f64; 4] {
    let r = x.map(|p| Lanes([p[0]]));
    let z = x.map(|p| Lanes([p[1]]));
    hourglass_gamma_lanes(&one_lane(g), &r, &z).map(|v| v.0[0])
}

/// Hourglass mode velocities q_i = Σ γ_a v_ia (zero for any linear field).
#[inline]
pub fn hourglass_velocity(gam: &[f64; 4], v: &[[f64; 2]; 4]) -> [f64; 2] {
    let q = hourglass_velocity_lanes(
        &gam.map(|g| Lanes([g])),
        &v.map(|p| Lanes([p[0]])),
        &v.map(|p| Lanes([p[1]])),
    );
    q.map(|v| v.0[0])
}

/// Viscous hourglass coefficient (per radian), LS-DYNA type-1 style:
/// a_h = QH ρ c √A r̄ / 4, so a mode of nodal amplitude u feels about
/// QH × critical damping.
#[inline]
pub fn hourglass_coefficient(qh: f64, rho: f64, c: f64, area: f64, rbar: f64) -> f64 {
    let l1 = |v: f64| Lanes([v]);
    hourglass_coefficient_lanes(qh, l1(rho), l1(c), l1(area), l1(rbar)).0[0]
}

/// Characteristic length for the time step: area over the longest diagonal
/// (≈ 0.71 h for a square), the conservative quad estimate.
#[inline]
pub fn char_length(x: &[[f64; 2]; 4], area: f64) -> f64 {
    let r = x.map(|p| Lanes([p[0]]));
    let z = x.map(|p| Lanes([p[1]]));
    char_length_lanes(&r, &z, Lanes([area])).0[0]
}

/// Bulk viscosity (compression only): q = ρ l (q2 l ε̇v² + q1 c |ε̇v|).
#[inline]
pub fn bulk_viscosity(q_lin: f64, q_quad: f64, rho: f64, c: f64, l: f64, vol_rate: f64) -> f64 {
    let l1 = |v: f64| Lanes([v]);
    bulk_viscosity_lanes(q_lin, q_quad, l1(rho), l1(c), l1(l), l1(vol_rate)).0[0]
}

/// Largest bulk-viscosity length, in element thicknesses A/d_max: 2√2, so
/// √A (the usual 2D length) is kept for every rectangle up to aspect ratio
/// 7.9 (a square has √A = √2 A/d_max) and only slivers are limited.
pub const Q_LENGTH_PER_THICKNESS: f64 = 2.0 * std::f64::consts::SQRT_2;

/// Bulk-viscosity length of an element with area `area` and thickness
/// `char_len` (A/d_max, as for dt): √A, but at most 2√2 thicknesses. √A is
/// the element's size along any direction; a sliver (a crushed rim element
/// tens of times longer than it is thick) is crushed across its thickness,
/// and q ∝ l² ε̇v² with l = √A would be (√A/h)² too large: its work q ΔV in
/// one step would be many times the kinetic energy of the motion making it.
#[inline]
pub fn viscosity_length(area: f64, char_len: f64) -> f64 {
    viscosity_length_lanes(Lanes([area]), Lanes([char_len])).0[0]
}

/// Stable step of one element: l / (Q + √(Q² + c²)), Q = q1 c + q2 l |ε̇v| (compression).
#[inline]
pub fn element_dt(q_lin: f64, q_quad: f64, c: f64, l: f64, vol_rate: f64) -> f64 {
    element_dt_lanes(q_lin, q_quad, Lanes([c]), Lanes([l]), Lanes([vol_rate])).0[0]
}

/// Lumped-mass weights ∫ N_a r dA (per radian; they sum to V). 2×2 Gauss is
/// exact here. These weights match the exact volume gradient, so a uniform
/// pressure accelerates a column uniformly even next to the axis.
pub fn mass_weights(x: &[[f64; 2]; 4]) -> [f64; 4] {
    let g = 1.0 / 3.0_f64.sqrt();
    let xi_a = [-1.0, 1.0, 1.0, -1.0];
    let eta_a = [-1.0, -1.0, 1.0, 1.0];
    let mut w = [0.0; 4];
    for (xi, eta) in [(-g, -g), (g, -g), (g, g), (-g, g)] {
        let n: [f64; 4] =
            std::array::from_fn(|a| 0.25 * (1.0 + xi_a[a] * xi) * (1.0 + eta_a[a] * eta));
        let (mut r, mut drx, mut dre, mut dzx, mut dze) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for a in 0..4 {
            r += n[a] * x[a][0];
            drx += 0.25 * xi_a[a] * (1.0 + eta_a[a] * eta) * x[a][0];
            dre += 0.25 * eta_a[a] * (1.0 + xi_a[a] * xi) * x[a][0];
            dzx += 0.25 * xi_a[a] * (1.0 + eta_a[a] * eta) * x[a][1];
            dze += 0.25 * eta_a[a] * (1.0 + xi_a[a] * xi) * x[a][1];
        }
        let jac = drx * dze - dre * dzx;
        for a in 0..4 {
            w[a] += n[a] * r * jac;
        }
    }
    w
}

// ---- the same kernels on blocks of elements ------------------------------

/// [`Geom`] of `W` quads at once (lane `l` is element `l` of a block).
#[derive(Debug, Clone, Copy)]
pub struct GeomLanes<const W: usize> {
    pub area: Lanes<W>,
    pub rbar: Lanes<W>,
    pub vol: Lanes<W>,
    pub dvol: [[Lanes<W>; 2]; 4],
    pub br: [Lanes<W>; 4],
    pub bz: [Lanes<W>; 4],
}

/// [`geometry`] on lanes: the same operations in the same order, so each
/// lane is bitwise the scalar result. `r[a]`, `z[a]`: node a's coordinates.
#[inline(always)]
pub fn geometry_lanes<const W: usize>(r: &[Lanes<W>; 4], z: &[Lanes<W>; 4]) -> GeomLanes<W> {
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
    let mut cr = [Lanes::splat(0.0); 4];
    let mut sr = [Lanes::splat(0.0); 4];
    for i in 0..4 {
        let j = (i + 1) & 3;
        cr[i] = r[i] * z[j] - r[j] * z[i];
        sr[i] = r[i] + r[j];
    }
    let vol = (sr[0] * cr[0] + sr[1] * cr[1] + sr[2] * cr[2] + sr[3] * cr[3]) / Lanes::splat(6.0);
    let mut dvol = [[Lanes::splat(0.0); 2]; 4];
    for a in 0..4 {
        let (p, nx) = ((a + 3) & 3, (a + 1) & 3);
        dvol[a][0] = (cr[a] + sr[a] * z[nx] + cr[p] - sr[p] * z[p]) / Lanes::splat(6.0);
        dvol[a][1] = (sr[p] * r[p] - sr[a] * r[nx]) / Lanes::splat(6.0);
    }
    GeomLanes {
        area,
        rbar: 2.0 * vol * inv,
        vol,
        dvol,
        br,
        bz,
    }
}

/// [`rates`] on lanes: `[D_rr, D_zz, D_θθ, D_rz]` and `W_rz`.
#[inline(always)]
pub fn rates_lanes<const W: usize>(
    g: &GeomLanes<W>,
    vr: &[Lanes<W>; 4],
    vz: &[Lanes<W>; 4],
) -> ([Lanes<W>; 4], Lanes<W>) {
    let zero = Lanes::splat(0.0);
    let (mut drr, mut dzz, mut lrz, mut lzr, mut vdot) = (zero, zero, zero, zero, zero);
    for a in 0..4 {
        drr = drr + g.br[a] * vr[a];
        dzz = dzz + g.bz[a] * vz[a];
        lrz = lrz + g.bz[a] * vr[a];
        lzr = lzr + g.br[a] * vz[a];
        vdot = vdot + (g.dvol[a][0] * vr[a] + g.dvol[a][1] * vz[a]);
    }
    let dtt = vdot / g.vol - drr - dzz;
    ([drr, dzz, dtt, 0.5 * (lrz + lzr)], 0.5 * (lrz - lzr))
}

/// [`stress_forces`] on lanes; `f[a][0]`, `f[a][1]`: node a's (r, z) force.
#[inline(always)]
pub fn stress_forces_lanes<const W: usize>(
    g: &GeomLanes<W>,
    sig: &[Lanes<W>; 4],
) -> [[Lanes<W>; 2]; 4] {
    let [srr, szz, stt, srz] = *sig;
    let (arr, azz, arz) = (g.vol * (srr - stt), g.vol * (szz - stt), g.vol * srz);
    let mut f = [[Lanes::splat(0.0); 2]; 4];
    for a in 0..4 {
        f[a][0] = -(arr * g.br[a] + arz * g.bz[a] + stt * g.dvol[a][0]);
        f[a][1] = -(azz * g.bz[a] + arz * g.br[a] + stt * g.dvol[a][1]);
    }
    f
}

/// [`hourglass_gamma`] on lanes.
#[inline(always)]
pub fn hourglass_gamma_lanes<const W: usize>(
    g: &GeomLanes<W>,
    r: &[Lanes<W>; 4],
    z: &[Lanes<W>; 4],
) -> [Lanes<W>; 4] {
    let hr = r[0] - r[1] + r[2] - r[3];
    let hz = z[0] - z[1] + z[2] - z[3];
    let h = [1.0, -1.0, 1.0, -1.0];
    std::array::from_fn(|a| Lanes::splat(h[a]) - hr * g.br[a] - hz * g.bz[a])
}

/// [`hourglass_velocity`] on lanes.
#[inline(always)]
pub fn hourglass_velocity_lanes<const W: usize>(
    gam: &[Lanes<W>; 4],
    vr: &[Lanes<W>; 4],
    vz: &[Lanes<W>; 4],
) -> [Lanes<W>; 2] {
    let mut q = [Lanes::splat(0.0); 2];
    for a in 0..4 {
        q[0] = q[0] + gam[a] * vr[a];
        q[1] = q[1] + gam[a] * vz[a];
    }
    q
}

/// [`char_length`] on lanes.
#[inline(always)]
pub fn char_length_lanes<const W: usize>(
    r: &[Lanes<W>; 4],
    z: &[Lanes<W>; 4],
    area: Lanes<W>,
) -> Lanes<W> {
    let (a, b) = (r[2] - r[0], z[2] - z[0]);
    let (c, d) = (r[3] - r[1], z[3] - z[1]);
    let d02 = a * a + b * b;
    let d13 = c * c + d * d;
    let m = Lanes(std::array::from_fn(|l| d02.0[l].max(d13.0[l]).sqrt()));
    area / m
}

/// [`bulk_viscosity`] on lanes.
#[inline(always)]
pub fn bulk_viscosity_lanes<const W: usize>(
    q_lin: f64,
    q_quad: f64,
    rho: Lanes<W>,
    c: Lanes<W>,
    l: Lanes<W>,
    vol_rate: Lanes<W>,
) -> Lanes<W> {
    let (q1, q2) = (Lanes::splat(q_lin), Lanes::splat(q_quad));
    let q = rho * l * (q2 * l * vol_rate * vol_rate - q1 * c * vol_rate);
    Lanes(std::array::from_fn(|k| {
        if vol_rate.0[k] < 0.0 {
            q.0[k]
        } else {
            0.0
        }
    }))
}

/// [`viscosity_length`] on lanes.
#[inline(always)]
pub fn viscosity_length_lanes<const W: usize>(area: Lanes<W>, char_len: Lanes<W>) -> Lanes<W> {
    Lanes(std::array::from_fn(|k| {
        area.0[k].sqrt().min(Q_LENGTH_PER_THICKNESS * char_len.0[k])
    }))
}

/// [`hourglass_coefficient`] on lanes.
#[inline(always)]
pub fn hourglass_coefficient_lanes<const W: usize>(
    qh: f64,
    rho: Lanes<W>,
    c: Lanes<W>,
    area: Lanes<W>,
    rbar: Lanes<W>,
) -> Lanes<W> {
    let sqrt_a = Lanes(std::array::from_fn(|k| area.0[k].sqrt()));
    Lanes::splat(0.25 * qh) * rho * c * sqrt_a * rbar
}

/// [`element_dt`] on lanes.
#[inline(always)]
pub fn element_dt_lanes<const W: usize>(
    q_lin: f64,
    q_quad: f64,
    c: Lanes<W>,
    l: Lanes<W>,
    vol_rate: Lanes<W>,
) -> Lanes<W> {
    let q = Lanes::splat(q_lin) * c + Lanes::splat(q_quad) * l * (-vol_rate);
    let qv = Lanes(std::array::from_fn(|k| {
        if vol_rate.0[k] < 0.0 {
            q.0[k]
        } else {
            0.0
        }
    }));
    let root = qv * qv + c * c;
    l / (qv + Lanes(std::array::from_fn(|k| root.0[k].sqrt())))
}
