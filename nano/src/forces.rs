//! The two per-particle gathers of a step.
//!
//! Pass A (`rates_and_update`): velocity gradient L_i = (1/ρ_i) Σ_j m_j (v_j − v_i) ⊗ ∇_i W_ij
//! over neighbours of the same primary, density (continuity ρ̇ = −ρ tr L, the
//! energy-consistent partner of the momentum equation, or summation), then the
//! constitutive update of particle i by `materials::update_point`.
//!
//! Pass B (`accelerations`): momentum
//! a_i = Σ_j m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I + f_ij^n (R_i + R_j))·∇_i W_ij
//! plus Hertz/DMT contacts with particles of other primaries and with
//! surfaces. Every pair term is a symmetric expression times an antisymmetric
//! vector, so the two sides of a pair cancel to round-off.

use crate::contact::Probe;
use crate::kernel::CubicSpline;
use crate::model::{DensityMode, SphModel};
use materials::tensor::{ddot, deviator};
use materials::{update_point, Material, PointInput, PointState, Sym6};
use rayon::prelude::*;

#[inline]
fn sym_dot(t: &Sym6, g: &[f64; 3]) -> [f64; 3] {
    [
        t[0] * g[0] + t[3] * g[1] + t[5] * g[2],
        t[3] * g[0] + t[1] * g[1] + t[4] * g[2],
        t[5] * g[0] + t[4] * g[1] + t[2] * g[2],
    ]
}

/// `a[j]` for a neighbour index `j`, without the bounds check (the pair loops
/// load ~10 arrays per neighbour, and the checks were a fifth of their work).
///
/// # Safety
/// `j < a.len()`. Neighbour indices come from `NeighbourList::build_active`
/// over `0..n` (the model's list is crate-private, so nothing else writes
/// it), and each pass asserts that its arrays hold `n` entries.
#[inline(always)]
unsafe fn at<T: Copy>(a: &[T], j: usize) -> T {
    debug_assert!(j < a.len());
    *a.get_unchecked(j)
}

/// Neighbours per block of the pair loops.
const BLOCK: usize = 32;

/// One block of same-primary pairs of particle i, on the stack: gathered
/// first, then the kernel of the whole block at once (vectorised, see
/// `CubicSpline::eval_block`), then the sums in list order.
struct PairBlock {
    j: [u32; BLOCK],
    d: [[f64; 3]; BLOCK],
    r2: [f64; BLOCK],
    inv_h: [f64; BLOCK],
    w: [f64; BLOCK],
    gf: [f64; BLOCK],
}

impl PairBlock {
    fn new() -> Self {
        PairBlock {
            j: [0; BLOCK],
            d: [[0.0; 3]; BLOCK],
            r2: [1.0; BLOCK],
            inv_h: [1.0; BLOCK],
            w: [0.0; BLOCK],
            gf: [0.0; BLOCK],
        }
    }

    #[inline(always)]
    /// Write the pair at slot `m` and advance `m` only if `keep`: a
    /// branch-free filter (about a third of a list with skin lies outside
    /// the support, in no predictable pattern).
    fn push(&mut self, m: &mut usize, keep: bool, j: usize, d: [f64; 3], r2: f64, inv_h: f64) {
        self.j[*m] = j as u32;
        self.d[*m] = d;
        self.r2[*m] = r2;
        self.inv_h[*m] = inv_h;
        *m += keep as usize;
    }
}

/// Sound speed used for dt and viscosity.
#[inline]
pub(crate) fn sound_speed(mat: &Material, st: &PointState, rho: f64) -> f64 {
    mat.wave_speed(rho, st.e_int)
}

/// Eigen-decomposition of a symmetric 3×3 (cyclic Jacobi). Returns (λ, Q) with columns of Q the vectors.
fn sym_eigen(a: &Sym6) -> ([f64; 3], [[f64; 3]; 3]) {
    let mut m = [[a[0], a[3], a[5]], [a[3], a[1], a[4]], [a[5], a[4], a[2]]];
    let mut q = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    for _sweep in 0..12 {
        let off = m[0][1] * m[0][1] + m[1][2] * m[1][2] + m[0][2] * m[0][2];
        let scale = m[0][0] * m[0][0] + m[1][1] * m[1][1] + m[2][2] * m[2][2];
        if off <= 1e-30 * scale || off == 0.0 {
            break;
        }
        for (p, r) in [(0usize, 1usize), (1, 2), (0, 2)] {
            if m[p][r] == 0.0 {
                continue;
            }
            let theta = (m[r][r] - m[p][p]) / (2.0 * m[p][r]);
            let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
            let t = if theta == 0.0 { 1.0 } else { t };
            let c = 1.0 / (t * t + 1.0).sqrt();
            let s = t * c;
            // m ← Jᵀ m J with J the rotation in the (p, r) plane.
            for row in m.iter_mut() {
                let mkp = row[p];
                let mkr = row[r];
                row[p] = c * mkp - s * mkr;
                row[r] = s * mkp + c * mkr;
            }
            let (rp, rr) = (m[p], m[r]);
            for k in 0..3 {
                m[p][k] = c * rp[k] - s * rr[k];
                m[r][k] = s * rp[k] + c * rr[k];
            }
            for row in q.iter_mut() {
                let qp = row[p];
                let qr = row[r];
                row[p] = c * qp - s * qr;
                row[r] = s * qp + c * qr;
            }
        }
    }
    ([m[0][0], m[1][1], m[2][2]], q)
}

/// Gray–Monaghan–Swift artificial stress of σ, divided by ρ²:
/// R_a = −ε σ_a/ρ² for tensile principal stresses σ_a > 0, else 0.
pub(crate) fn artificial_stress(sigma: &Sym6, rho: f64, eps: f64) -> Sym6 {
    if eps == 0.0 {
        return [0.0; 6];
    }
    // Gershgorin: every eigenvalue ≤ max_i (σ_ii + Σ_j≠i |σ_ij|); skip compression.
    let s = sigma;
    let g = (s[0] + s[3].abs() + s[5].abs())
        .max(s[1] + s[3].abs() + s[4].abs())
        .max(s[2] + s[4].abs() + s[5].abs());
    if g <= 0.0 {
        return [0.0; 6];
    }
    let (lam, q) = sym_eigen(sigma);
    if lam.iter().all(|&l| l <= 0.0) {
        return [0.0; 6];
    }
    let r: Vec<f64> = lam
        .iter()
        .map(|&l| if l > 0.0 { -eps * l / (rho * rho) } else { 0.0 })
        .collect();
    let comp = |i: usize, j: usize| (0..3).map(|k| q[i][k] * r[k] * q[j][k]).sum::<f64>();
    [
        comp(0, 0),
        comp(1, 1),
        comp(2, 2),
        comp(0, 1),
        comp(1, 2),
        comp(2, 0),
    ]
}

/// Out-of-plane extent that turns a 1D/2D particle mass into a 3D one for
/// contacts (1 in 3D).
#[inline]
fn thickness(spacing: f64, dim: usize) -> f64 {
    match dim {
        1 => spacing * spacing,
        2 => spacing,
        _ => 1.0,
    }
}

/// Failure of one particle found in a pass.
pub(crate) struct Bad {
    pub particle: usize,
    pub cause: String,
}

impl SphModel {
    /// Recompute c, σ/ρ² and R from a state (committed or trial).
    pub(crate) fn derive(&mut self, trial: bool) {
        let eps = self.params.art_stress_eps;
        let mats = &self.materials;
        let mat = &self.mat;
        let (state, rho) = if trial {
            (&self.state_new, &self.rho_new)
        } else {
            (&self.state, &self.rho)
        };
        (&mut self.c, &mut self.sr, &mut self.rart, &mut self.art_on)
            .into_par_iter()
            .enumerate()
            .for_each(|(i, (c, sr, ra, on))| {
                let m = &mats[mat[i] as usize];
                let st = &state[i];
                let r = rho[i];
                *c = sound_speed(m, st, r);
                let sig = st.stress();
                let ir2 = 1.0 / (r * r);
                *sr = [
                    sig[0] * ir2,
                    sig[1] * ir2,
                    sig[2] * ir2,
                    sig[3] * ir2,
                    sig[4] * ir2,
                    sig[5] * ir2,
                ];
                *ra = artificial_stress(&sig, r, eps);
                *on = ra.iter().any(|&e| e != 0.0);
            });
    }

    /// Pass A on the trial positions/velocities (x_new, v_new): writes
    /// rho_new, h_new, state_new. Returns the first bad particle, if any.
    pub(crate) fn rates_and_update(&mut self, dt: f64) -> Option<Bad> {
        let kern = self.kernel;
        let p = self.params;
        let x = &self.x_new;
        let v = &self.v_new;
        let mass = &self.mass;
        let h = &self.h;
        let h_coef = &self.h_coef;
        let primary = &self.primary;
        let nl = &self.nl;
        let mats = &self.materials;
        let mat = &self.mat;
        let rho_old = &self.rho;
        let st_old = &self.state;
        let inv_dim = 1.0 / p.dim as f64;
        let c_old = &self.c;
        let active = &self.active;
        let n = x.len();
        assert!(v.len() == n && h.len() == n && mass.len() == n && primary.len() == n);
        // The failure with the lowest index, if any (a min over unique
        // indices is independent of scheduling; no per-step array).
        (
            &mut self.rho_new,
            &mut self.h_new,
            &mut self.state_new,
            &mut self.balsara,
        )
            .into_par_iter()
            .enumerate()
            .map_init(PairBlock::new, |pb, (i, (rho_n, h_n, st_n, bal))| {
                if !active[i] {
                    // Eroded: frozen, in no list.
                    *rho_n = rho_old[i];
                    *h_n = h[i];
                    *st_n = st_old[i];
                    *bal = 1.0;
                    return None;
                }
                let xi = x[i];
                let vi = v[i];
                let hi = h[i];
                let inv_hi = 1.0 / hi;
                let pi = primary[i];
                let mut l = [[0.0f64; 3]; 3];
                let mut rho_sum = mass[i] * kern.w(0.0, hi);
                for chunk in nl.of(i).chunks(BLOCK) {
                    let mut m = 0;
                    for &j in chunk {
                        let j = j as usize;
                        // SAFETY: j < n (see `at`).
                        let (pj, xj, hj) = unsafe { (at(primary, j), at(x, j), at(h, j)) };
                        if pj != pi {
                            continue;
                        }
                        let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
                        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                        // Pairs beyond the support (W = ∇W = 0) are dropped
                        // without a branch. Equal h needs no division.
                        let hij = 0.5 * (hi + hj);
                        let inv_h = if hj == hi { inv_hi } else { 1.0 / hij };
                        pb.push(&mut m, r2 < 4.0 * hij * hij, j, d, r2, inv_h);
                    }
                    kern.eval_block(m, &pb.r2, &pb.inv_h, &mut pb.w, &mut pb.gf);
                    for k in 0..m {
                        let j = pb.j[k] as usize;
                        // SAFETY: j < n (see `at`).
                        let (vj, mj) = unsafe { (at(v, j), at(mass, j)) };
                        let (w, gf, d) = (pb.w[k], pb.gf[k], pb.d[k]);
                        rho_sum += mj * w;
                        // m_j (v_j − v_i) ⊗ ∇W with ∇W = gf·d.
                        let mg = mj * gf;
                        let dv = [vj[0] - vi[0], vj[1] - vi[1], vj[2] - vi[2]];
                        for a in 0..3 {
                            let mdv = mg * dv[a];
                            for b in 0..3 {
                                l[a][b] += mdv * d[b];
                            }
                        }
                    }
                }
                let r_old = rho_old[i];
                let inv_r = 1.0 / r_old;
                for row in l.iter_mut() {
                    for e in row.iter_mut() {
                        *e *= inv_r;
                    }
                }
                let tr = l[0][0] + l[1][1] + l[2][2];
                // Balsara (1995) switch: viscosity off in shear, on in compression.
                *bal = if p.balsara {
                    let curl = ((l[2][1] - l[1][2]).powi(2)
                        + (l[0][2] - l[2][0]).powi(2)
                        + (l[1][0] - l[0][1]).powi(2))
                    .sqrt();
                    tr.abs() / (tr.abs() + curl + 1e-4 * c_old[i] / hi)
                } else {
                    1.0
                };
                let r_new = match p.density {
                    DensityMode::Continuity => r_old * (-dt * tr).exp(),
                    DensityMode::Summation => rho_sum,
                };
                *rho_n = r_new;
                *h_n = if p.variable_h {
                    h_coef[i] * (mass[i] / r_new).powf(inv_dim)
                } else {
                    hi
                };
                let (d, spin) = materials::tensor::split_velocity_gradient(&l);
                let m = &mats[mat[i] as usize];
                let mut st = st_old[i];
                let out = update_point(
                    m,
                    &mut st,
                    &PointInput {
                        d,
                        spin,
                        dt,
                        rho_old: r_old,
                        rho_new: r_new,
                        q: 0.0,
                    },
                );
                // The no-tension rule for failed points changes the stress the
                // force will use after update_point booked its work: book the
                // work of the stress actually used (½(s⁰ + 0), ½(p⁰ + p_used)).
                if out.failed && p.failed_no_tension {
                    let rho0 = m.density;
                    let dv = rho0 / r_new - rho0 / r_old;
                    let d_dev = deviator(&d);
                    st.e_int -= 0.5 * dt * ddot(&st.s, &d_dev) * 2.0 * rho0 / (r_old + r_new);
                    st.s = [0.0; 6];
                    let p_used = st.p.max(0.0);
                    st.e_int += 0.5 * (st.p - p_used) * dv;
                    st.p = p_used;
                }
                *st_n = st;
                if !(r_new.is_finite() && r_new > 0.0) {
                    return Some(format!("density {r_new:e}"));
                }
                if !(st.p.is_finite() && st.e_int.is_finite() && st.s.iter().all(|s| s.is_finite()))
                {
                    return Some(format!(
                        "stress/energy non-finite (p {:e}, e_int {:e})",
                        st.p, st.e_int
                    ));
                }
                None
            })
            .enumerate()
            .filter_map(|(i, f)| f.map(|cause| Bad { particle: i, cause }))
            .min_by_key(|b| b.particle)
    }

    /// Pass B on the trial state: writes a_new, a_art, a_con, a_wall, heat,
    /// xsph; returns (min stable dt, its particle index, interacting pairs). Uses x_new, v_new, rho_new, h_new and the derived
    /// arrays (which must describe the trial state).
    pub(crate) fn accelerations(&mut self) -> (f64, usize, u64) {
        let kern = self.kernel;
        let p = self.params;
        let law = self.law;
        let x = &self.x_new;
        let v = &self.v_new;
        let rho = &self.rho_new;
        let h = &self.h_new;
        let mass = &self.mass;
        let primary = &self.primary;
        let radius = &self.radius;
        let compl = &self.compl;
        let dx0 = &self.dx0;
        let c = &self.c;
        let bal = &self.balsara;
        let sr = &self.sr;
        let rart = &self.rart;
        let art_on = &self.art_on;
        let nl = &self.nl;
        let surfaces = &self.surfaces;
        let use_art = p.art_stress_eps != 0.0;
        let n_art = p.art_stress_n;
        let (alpha, beta) = (p.av_alpha, p.av_beta);
        let xsph_eps = p.xsph_eps;
        let dim = p.dim;
        let active = &self.active;
        let n = x.len();
        assert!([v.len(), rho.len(), h.len(), mass.len(), primary.len()]
            .iter()
            .chain(&[
                c.len(),
                bal.len(),
                sr.len(),
                rart.len(),
                art_on.len(),
                dx0.len()
            ])
            .all(|&l| l == n));
        (
            &mut self.a_new,
            &mut self.a_art,
            &mut self.a_con,
            &mut self.a_wall,
            &mut self.heat,
            &mut self.xsph,
        )
            .into_par_iter()
            .enumerate()
            .map_init(
                PairBlock::new,
                |pb, (i, (ai, aart, acon, awall, heat, xs))| {
                    if !active[i] {
                        *ai = [0.0; 3];
                        *aart = [0.0; 3];
                        *acon = [0.0; 3];
                        *awall = [0.0; 3];
                        *heat = 0.0;
                        *xs = [0.0; 3];
                        return (f64::INFINITY, i, 0);
                    }
                    let xi = x[i];
                    let vi = v[i];
                    let hi = h[i];
                    let inv_hi = 1.0 / hi;
                    let pi = primary[i];
                    let ri = rho[i];
                    let ci = c[i];
                    let mi = mass[i];
                    let sri = sr[i];
                    let rai = rart[i];
                    let art_i = art_on[i];
                    let inv_w_dp_i = 1.0 / kern.w(dx0[i], hi);
                    let (bal_i, dx0_i) = (bal[i], dx0[i]);
                    let mut acc = [0.0f64; 3];
                    let mut acc_art = [0.0f64; 3];
                    let mut acc_con = [0.0f64; 3];
                    let mut q_heat = 0.0;
                    let mut xsph = [0.0f64; 3];
                    let mut k_sum = 0.0;
                    let mut pairs = 0u64;
                    for chunk in nl.of(i).chunks(BLOCK) {
                        let mut m = 0;
                        for &j in chunk {
                            let j = j as usize;
                            // SAFETY: j < n (see `at`).
                            let (xj, pj) = unsafe { (at(x, j), at(primary, j)) };
                            let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
                            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            if pj == pi {
                                // Pairs beyond the support (W = ∇W = 0: every
                                // SPH term vanishes) are dropped without a branch.
                                // SAFETY: j < n (see `at`).
                                let hj = unsafe { at(h, j) };
                                let hij = 0.5 * (hi + hj);
                                let inside = r2 < 4.0 * hij * hij;
                                pairs += inside as u64;
                                let inv_h = if hj == hi { inv_hi } else { 1.0 / hij };
                                pb.push(&mut m, inside, j, d, r2, inv_h);
                                continue;
                            }
                            let rs = radius[i] + radius[j];
                            if r2 >= rs * rs {
                                continue;
                            }
                            // SAFETY: j < n (see `at`).
                            let (vj, mj) = unsafe { (at(v, j), at(mass, j)) };
                            let vij = [vi[0] - vj[0], vi[1] - vj[1], vi[2] - vj[2]];
                            pairs += 1;
                            let r = r2.sqrt();
                            let delta = rs - r;
                            let inv_r = 1.0 / r;
                            let n = [d[0] * inv_r, d[1] * inv_r, d[2] * inv_r];
                            let r_eff = radius[i] * radius[j] / rs;
                            let e_eff = 1.0 / (compl[i] + compl[j]);
                            // In 1D/2D the masses are per unit area/length: give each
                            // particle the thickness of the pair's mean spacing.
                            let t = thickness(0.5 * (dx0[i] + dx0[j]), dim);
                            let m_eff = mi * mj / (mi + mj) * t;
                            let vn = vij[0] * n[0] + vij[1] * n[1] + vij[2] * n[2];
                            let nf = law.normal(delta, r_eff, e_eff, m_eff, vn);
                            let fm = nf.force / (mi * t);
                            acc_con[0] += fm * n[0];
                            acc_con[1] += fm * n[1];
                            acc_con[2] += fm * n[2];
                            k_sum += nf.stiffness / t;
                        }
                        kern.eval_block(m, &pb.r2, &pb.inv_h, &mut pb.w, &mut pb.gf);
                        for k in 0..m {
                            let j = pb.j[k] as usize;
                            // SAFETY: j < n (see `at`).
                            let (vj, mj, hj, rhoj, cj, balj, srj) = unsafe {
                                (
                                    at(v, j),
                                    at(mass, j),
                                    at(h, j),
                                    at(rho, j),
                                    at(c, j),
                                    at(bal, j),
                                    at(sr, j),
                                )
                            };
                            let (d, r2, inv_h, w, gf) =
                                (pb.d[k], pb.r2[k], pb.inv_h[k], pb.w[k], pb.gf[k]);
                            let vij = [vi[0] - vj[0], vi[1] - vj[1], vi[2] - vj[2]];
                            let hij = 0.5 * (hi + hj);
                            let vr = vij[0] * d[0] + vij[1] * d[1] + vij[2] * d[2];
                            let rho_bar = 0.5 * (ri + rhoj);
                            // Π = b̄ (−α c̄ μ + β μ²)/ρ̄, μ = h v·r/(r² + 0.01 h²) for
                            // approaching pairs (0 otherwise), with one division.
                            let mu_num = hij * vr.min(0.0);
                            let den = r2 + 0.01 * hij * hij;
                            let pi_ij = 0.5
                                * (bal_i + balj)
                                * mu_num
                                * (-alpha * 0.5 * (ci + cj) * den + beta * mu_num)
                                / (den * den * rho_bar);
                            let t = [
                                sri[0] + srj[0] - pi_ij,
                                sri[1] + srj[1] - pi_ij,
                                sri[2] + srj[2] - pi_ij,
                                sri[3] + srj[3],
                                sri[4] + srj[4],
                                sri[5] + srj[5],
                            ];
                            // ∇W = gf·d: scale once by m_j gf instead of forming ∇W.
                            let mg = mj * gf;
                            let f = sym_dot(&t, &d);
                            acc[0] += mg * f[0];
                            acc[1] += mg * f[1];
                            acc[2] += mg * f[2];
                            // Skip the (48-byte) load of R_j when both are zero.
                            // SAFETY: j < n (see `at`).
                            if use_art && (art_i || unsafe { at(art_on, j) }) {
                                // SAFETY: j < n (see `at`).
                                let (raj, dx0j) = unsafe { (at(rart, j), at(dx0, j)) };
                                let rs = [
                                    rai[0] + raj[0],
                                    rai[1] + raj[1],
                                    rai[2] + raj[2],
                                    rai[3] + raj[3],
                                    rai[4] + raj[4],
                                    rai[5] + raj[5],
                                ];
                                if rs.iter().any(|&e| e != 0.0) {
                                    // f = W(r)/W(Δp): with i's spacing and h (the
                                    // usual case) 1/W(Δp) is i's own constant.
                                    let fr = if dx0j == dx0_i && hj == hi {
                                        w * inv_w_dp_i
                                    } else {
                                        let dp = 0.5 * (dx0_i + dx0j);
                                        CubicSpline::shape(r2.sqrt() * inv_h)
                                            / CubicSpline::shape(dp * inv_h)
                                    };
                                    let fnn = if n_art == 4.0 {
                                        let f2 = fr * fr;
                                        f2 * f2
                                    } else {
                                        fr.powf(n_art)
                                    };
                                    let fa = sym_dot(&rs, &d);
                                    let s = mg * fnn;
                                    acc_art[0] += s * fa[0];
                                    acc_art[1] += s * fa[1];
                                    acc_art[2] += s * fa[2];
                                }
                            }
                            // v_ij·∇W = gf (v_ij·x_ij) = gf v_r.
                            q_heat += 0.5 * pi_ij * mg * vr;
                            if xsph_eps != 0.0 {
                                let s = mj / rho_bar * w;
                                xsph[0] -= s * vij[0];
                                xsph[1] -= s * vij[1];
                                xsph[2] -= s * vij[2];
                            }
                        }
                    }
                    let mut acc_wall = [0.0f64; 3];
                    if !surfaces.is_empty() {
                        let t = thickness(dx0[i], dim);
                        let probe = Probe {
                            x: xi,
                            v: vi,
                            radius: radius[i],
                            mass: mi * t,
                            compliance: compl[i],
                        };
                        for s in surfaces {
                            if let Some((f, k)) = s.contact(&law, &probe) {
                                acc_wall[0] += f[0] / (mi * t);
                                acc_wall[1] += f[1] / (mi * t);
                                acc_wall[2] += f[2] / (mi * t);
                                k_sum += k / t;
                            }
                        }
                    }
                    *ai = [
                        acc[0] + acc_art[0] + acc_con[0] + acc_wall[0],
                        acc[1] + acc_art[1] + acc_con[1] + acc_wall[1],
                        acc[2] + acc_art[2] + acc_con[2] + acc_wall[2],
                    ];
                    *aart = acc_art;
                    *acon = acc_con;
                    *awall = acc_wall;
                    *heat = q_heat;
                    *xs = [xsph_eps * xsph[0], xsph_eps * xsph[1], xsph_eps * xsph[2]];
                    let speed = (vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2]).sqrt();
                    let mut dt_i = p.cfl * hi / (ci + speed);
                    if k_sum > 0.0 {
                        dt_i = dt_i.min(p.cfl / (k_sum / mi).sqrt());
                    }
                    (dt_i, i, pairs)
                },
            )
            // Exact min with ties to the lower index: independent of scheduling.
            .reduce(
                || (f64::INFINITY, usize::MAX, 0),
                |a, b| {
                    let pairs = a.2 + b.2;
                    if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) || a.0.is_nan() {
                        (b.0, b.1, pairs)
                    } else {
                        (a.0, a.1, pairs)
                    }
                },
            )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jacobi_reconstructs_tensor_and_artificial_stress_is_tensile_only() {
        let a: Sym6 = [3.0, -1.0, 2.0, 0.7, -0.4, 1.1];
        let (lam, q) = sym_eigen(&a);
        let back = |i: usize, j: usize| (0..3).map(|k| q[i][k] * lam[k] * q[j][k]).sum::<f64>();
        let r = [
            back(0, 0),
            back(1, 1),
            back(2, 2),
            back(0, 1),
            back(1, 2),
            back(2, 0),
        ];
        let err = (0..6).map(|k| (r[k] - a[k]).abs()).fold(0.0, f64::max);
        println!("Jacobi reconstruction error {err:.2e} (tol 1e-12)");
        assert!(err < 1e-12);
        // Pure compression: no artificial stress; pure tension: R = −ε σ/ρ².
        assert_eq!(
            artificial_stress(&[-1.0, -2.0, -3.0, 0.0, 0.0, 0.0], 1.0, 0.3),
            [0.0; 6]
        );
        let t = artificial_stress(&[2.0, 2.0, 2.0, 0.0, 0.0, 0.0], 2.0, 0.3);
        assert!((t[0] + 0.3 * 2.0 / 4.0).abs() < 1e-14 && t[3].abs() < 1e-14);
    }
}
