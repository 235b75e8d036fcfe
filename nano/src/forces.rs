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

use crate::model::{DensityMode, ForceParts, SphModel};
use crate::pairs::{ForceBlock, ForceInputs, RateBlock, RateInputs, Rates};
use materials::tensor::{ddot, deviator};
use materials::{update_point, Material, PointInput, PointState, Sym6};
use rayon::prelude::*;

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

/// [`sym_eigen`] of four tensors at once, one per AVX2 lane: every lane
/// runs the scalar sequence of operations (the same +, −, ×, ÷, √ and
/// comparisons, no FMA), and a lane whose scalar loop would stop or skip a
/// rotation keeps its values (blends), so each result has the bits
/// `sym_eigen` gives. Four rotations' latency chains overlap.
///
/// # Safety
/// AVX2 is present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn sym_eigen4(a: &[Sym6; 4]) -> [([f64; 3], [[f64; 3]; 3]); 4] {
    use std::arch::x86_64::*;
    let (add, sub, mul, div) = (
        |x, y| _mm256_add_pd(x, y),
        |x, y| _mm256_sub_pd(x, y),
        |x, y| _mm256_mul_pd(x, y),
        |x, y| _mm256_div_pd(x, y),
    );
    let lane = |e: usize| _mm256_setr_pd(a[0][e], a[1][e], a[2][e], a[3][e]);
    let (zero, one, two) = (
        _mm256_setzero_pd(),
        _mm256_set1_pd(1.0),
        _mm256_set1_pd(2.0),
    );
    let sign = _mm256_set1_pd(-0.0);
    let mut m = [
        [lane(0), lane(3), lane(5)],
        [lane(3), lane(1), lane(4)],
        [lane(5), lane(4), lane(2)],
    ];
    let mut q = [[one, zero, zero], [zero, one, zero], [zero, zero, one]];
    // Lanes still iterating (all bits set).
    let mut live = _mm256_castsi256_pd(_mm256_set1_epi64x(-1));
    let tiny = _mm256_set1_pd(1e-30);
    for _sweep in 0..12 {
        let off = add(
            add(mul(m[0][1], m[0][1]), mul(m[1][2], m[1][2])),
            mul(m[0][2], m[0][2]),
        );
        let scale = add(
            add(mul(m[0][0], m[0][0]), mul(m[1][1], m[1][1])),
            mul(m[2][2], m[2][2]),
        );
        let stop = _mm256_or_pd(
            _mm256_cmp_pd::<_CMP_LE_OQ>(off, mul(tiny, scale)),
            _mm256_cmp_pd::<_CMP_EQ_OQ>(off, zero),
        );
        live = _mm256_andnot_pd(stop, live);
        if _mm256_movemask_pd(live) == 0 {
            break;
        }
        for (p, r) in [(0usize, 1usize), (1, 2), (0, 2)] {
            let on = _mm256_and_pd(live, _mm256_cmp_pd::<_CMP_NEQ_UQ>(m[p][r], zero));
            if _mm256_movemask_pd(on) == 0 {
                continue;
            }
            let theta = div(sub(m[r][r], m[p][p]), mul(two, m[p][r]));
            // f64::signum: ±1 with θ's sign, NaN for NaN.
            let sgn = _mm256_or_pd(_mm256_and_pd(theta, sign), one);
            let sgn = _mm256_blendv_pd(
                sgn,
                _mm256_set1_pd(f64::NAN),
                _mm256_cmp_pd::<_CMP_UNORD_Q>(theta, theta),
            );
            let abs = _mm256_andnot_pd(sign, theta);
            let t = div(sgn, add(abs, _mm256_sqrt_pd(add(mul(theta, theta), one))));
            let t = _mm256_blendv_pd(t, one, _mm256_cmp_pd::<_CMP_EQ_OQ>(theta, zero));
            let c = div(one, _mm256_sqrt_pd(add(mul(t, t), one)));
            let s = mul(t, c);
            let pick = |new: __m256d, old: __m256d| _mm256_blendv_pd(old, new, on);
            for row in m.iter_mut() {
                let (mkp, mkr) = (row[p], row[r]);
                row[p] = pick(sub(mul(c, mkp), mul(s, mkr)), mkp);
                row[r] = pick(add(mul(s, mkp), mul(c, mkr)), mkr);
            }
            let (rp, rr) = (m[p], m[r]);
            for k in 0..3 {
                m[p][k] = pick(sub(mul(c, rp[k]), mul(s, rr[k])), rp[k]);
                m[r][k] = pick(add(mul(s, rp[k]), mul(c, rr[k])), rr[k]);
            }
            for row in q.iter_mut() {
                let (qp, qr) = (row[p], row[r]);
                row[p] = pick(sub(mul(c, qp), mul(s, qr)), qp);
                row[r] = pick(add(mul(s, qp), mul(c, qr)), qr);
            }
        }
    }
    let get = |v: __m256d| {
        let mut o = [0.0; 4];
        _mm256_storeu_pd(o.as_mut_ptr(), v);
        o
    };
    let (md, qv) = (
        [get(m[0][0]), get(m[1][1]), get(m[2][2])],
        q.map(|row| row.map(get)),
    );
    std::array::from_fn(|l| {
        (
            [md[0][l], md[1][l], md[2][l]],
            std::array::from_fn(|i| std::array::from_fn(|k| qv[i][k][l])),
        )
    })
}

/// True when every eigenvalue of σ is below −10⁻⁹·max|σ_ij| (Sylvester's
/// criterion on −σ with margins far above round-off): then the eigenvalues
/// Jacobi finds are all negative too, and the artificial stress is zero
/// without decomposing σ (compression with shear, the usual case inside
/// a body).
fn clearly_negative_definite(s: &Sym6) -> bool {
    let scale = s.iter().fold(0.0f64, |m, &e| m.max(e.abs()));
    let eps = 1e-8;
    let a = [-s[0], -s[1], -s[2], -s[3], -s[4], -s[5]];
    let m1 = a[0];
    let m2 = a[0] * a[1] - a[3] * a[3];
    let det = a[0] * (a[1] * a[2] - a[4] * a[4]) - a[3] * (a[3] * a[2] - a[4] * a[5])
        + a[5] * (a[3] * a[4] - a[1] * a[5]);
    // λ_min(−σ) ≥ det/λ_max² ≥ det/(3 scale)²: with det > ε scale³ it is
    // > ε scale/9 ≈ 1e-9 scale, while the minors' and Jacobi's rounding
    // errors are ~1e-15 of scale (powers).
    m1 > eps * scale && m2 > eps * scale * scale && det > eps * scale * scale * scale
}

/// Gray–Monaghan–Swift artificial stress of σ, divided by ρ²:
/// R_a = −ε σ_a/ρ² for tensile principal stresses σ_a > 0, else 0.
/// (`derive` takes its steps four particles at a time.)
#[cfg(test)]
fn artificial_stress(sigma: &Sym6, rho: f64, eps: f64) -> Sym6 {
    if !needs_eigen(sigma, eps) {
        return [0.0; 6];
    }
    let (lam, q) = sym_eigen(sigma);
    art_from_eigen(lam, &q, rho, eps)
}

/// False when the artificial stress of σ is zero without decomposing σ
/// (no artificial stress, or σ has no positive eigenvalue by Gershgorin or
/// by `clearly_negative_definite`).
fn needs_eigen(s: &Sym6, eps: f64) -> bool {
    if eps == 0.0 {
        return false;
    }
    // Gershgorin: every eigenvalue ≤ max_i (σ_ii + Σ_j≠i |σ_ij|); skip compression.
    let g = (s[0] + s[3].abs() + s[5].abs())
        .max(s[1] + s[3].abs() + s[4].abs())
        .max(s[2] + s[4].abs() + s[5].abs());
    !(g <= 0.0 || clearly_negative_definite(s))
}

/// The artificial stress from σ's eigenvalues `lam` and vectors `q` (as
/// `sym_eigen` gives them).
fn art_from_eigen(lam: [f64; 3], q: &[[f64; 3]; 3], rho: f64, eps: f64) -> Sym6 {
    if lam.iter().all(|&l| l <= 0.0) {
        return [0.0; 6];
    }
    let r = lam.map(|l| if l > 0.0 { -eps * l / (rho * rho) } else { 0.0 });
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

/// The artificial stress of the particles `wait[..n]` (indices into `rho`,
/// `ra` and `on`) from their stresses `sig`, decomposed four at a time.
#[allow(clippy::type_complexity)]
fn decompose4(
    avx2: bool,
    (wait, sig, n): (&[usize; 4], &[Sym6; 4], usize),
    rho: &[f64],
    eps: f64,
    (ra, on): (&mut [Sym6], &mut [bool]),
) {
    #[cfg(target_arch = "x86_64")]
    let eig = if avx2 {
        // SAFETY: AVX2 is present (the caller's check).
        unsafe { sym_eigen4(sig) }
    } else {
        sig.map(|s| sym_eigen(&s))
    };
    #[cfg(not(target_arch = "x86_64"))]
    let eig = {
        let _ = avx2;
        sig.map(|s| sym_eigen(&s))
    };
    for (&k, (lam, q)) in wait.iter().zip(&eig).take(n) {
        ra[k] = art_from_eigen(*lam, q, rho[k], eps);
        on[k] = ra[k].iter().any(|&e| e != 0.0);
    }
}

/// Particles per parallel task of `derive`.
const DERIVE_CHUNK: usize = 256;

/// Particles per block of the pair passes: each pair inside a block is
/// evaluated once (see `pairs`). The results do not depend on it.
pub(crate) const PAIR_BLOCK: usize = 8192;

thread_local! {
    /// Pass A scratch of this thread (kept between steps: no allocation).
    static RATE_SCRATCH: std::cell::RefCell<RateBlock> = std::cell::RefCell::new(RateBlock::new());
    /// Pass B scratch of this thread.
    static FORCE_SCRATCH: std::cell::RefCell<ForceBlock> = std::cell::RefCell::new(ForceBlock::new());
}

/// What the per-particle end of pass A reads.
struct RateCtx<'a> {
    p: &'a crate::model::Params,
    dt: f64,
    inv_dim: f64,
    h: &'a [f64],
    h_coef: &'a [f64],
    mass: &'a [f64],
    rho_old: &'a [f64],
    st_old: &'a [PointState],
    c_old: &'a [f64],
    mats: &'a [Material],
    mat: &'a [u32],
}

/// The end of pass A for particle i from its sums (None: eroded): density,
/// h, Balsara factor and the constitutive update. Returns a failure cause.
fn rate_update(
    i: usize,
    sums: Option<Rates>,
    (rho_n, h_n, st_n, bal): (&mut f64, Option<&mut f64>, &mut PointState, &mut f64),
    cx: &RateCtx,
) -> Option<String> {
    let (p, dt, h) = (cx.p, cx.dt, cx.h);
    let Some(sums) = sums else {
        // Eroded: frozen, in no list.
        *rho_n = cx.rho_old[i];
        if let Some(h_n) = h_n {
            *h_n = h[i];
        }
        *st_n = cx.st_old[i];
        *bal = 1.0;
        return None;
    };
    let hi = h[i];
    let (mut l, rho_sum) = (sums.l, sums.rho);
    let r_old = cx.rho_old[i];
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
        tr.abs() / (tr.abs() + curl + 1e-4 * cx.c_old[i] / hi)
    } else {
        1.0
    };
    let r_new = match p.density {
        DensityMode::Continuity => r_old * (-dt * tr).exp(),
        DensityMode::Summation => rho_sum,
    };
    *rho_n = r_new;
    // (Constant h has no trial h.)
    if let Some(h_n) = h_n {
        *h_n = if p.variable_h {
            cx.h_coef[i] * (cx.mass[i] / r_new).powf(cx.inv_dim)
        } else {
            hi
        };
    }
    let (d, spin) = materials::tensor::split_velocity_gradient(&l);
    let m = &cx.mats[cx.mat[i] as usize];
    let mut st = cx.st_old[i];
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
    if !(st.p.is_finite() && st.e_int.is_finite() && st.s.iter().all(|s| s.is_finite())) {
        return Some(format!(
            "stress/energy non-finite (p {:e}, e_int {:e})",
            st.p, st.e_int
        ));
    }
    None
}

/// Failure of one particle found in a pass.
pub(crate) struct Bad {
    pub particle: usize,
    pub cause: String,
}

/// `v` in blocks of `blk` for `n` particles; an array a feature left
/// empty gives every block an empty slice.
fn optional_blocks<T>(v: &mut [T], n: usize, blk: usize) -> Vec<&mut [T]> {
    if v.is_empty() {
        (0..n.div_ceil(blk)).map(|_| Default::default()).collect()
    } else {
        v.chunks_mut(blk).collect()
    }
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
        let avx2 = crate::lanes::have_avx2();
        let dc = DERIVE_CHUNK;
        (
            self.c.par_chunks_mut(dc),
            self.sr.par_chunks_mut(dc),
            self.rart.par_chunks_mut(dc),
            self.art_on.par_chunks_mut(dc),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(ci, (c, sr, ra, on))| {
                let lo = ci * dc;
                // Particles whose R needs Jacobi, four at a time.
                let (mut wait, mut sig4, mut n4) = ([0usize; 4], [[0.0; 6]; 4], 0);
                let rho = &rho[lo..lo + c.len()];
                for k in 0..c.len() {
                    let i = lo + k;
                    let m = &mats[mat[i] as usize];
                    let st = &state[i];
                    let r = rho[k];
                    c[k] = sound_speed(m, st, r);
                    let sig = st.stress();
                    let ir2 = 1.0 / (r * r);
                    sr[k] = [
                        sig[0] * ir2,
                        sig[1] * ir2,
                        sig[2] * ir2,
                        sig[3] * ir2,
                        sig[4] * ir2,
                        sig[5] * ir2,
                    ];
                    if needs_eigen(&sig, eps) {
                        (wait[n4], sig4[n4]) = (k, sig);
                        n4 += 1;
                        if n4 == 4 {
                            decompose4(avx2, (&wait, &sig4, n4), rho, eps, (ra, on));
                            n4 = 0;
                        }
                    } else {
                        ra[k] = [0.0; 6];
                        on[k] = false;
                    }
                }
                if n4 > 0 {
                    // The lanes past n4: zero tensors (no rotation).
                    sig4[n4..].fill([0.0; 6]);
                    decompose4(avx2, (&wait, &sig4, n4), rho, eps, (ra, on));
                }
            });
    }

    /// Pass A on the trial positions/velocities (x_new, v_new): writes
    /// rho_new, h_new (with variable h), state_new. Returns the first bad particle, if any.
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
        assert!(active.len() == n && self.uniform.len() == n);
        assert!(v.len() == n && h.len() == n && mass.len() == n && primary.len() == n);
        let pairs = RateInputs {
            kern,
            x,
            v,
            mass,
            h,
            primary,
            active,
            nl,
            uniform: &self.uniform,
        };
        let blk = self.pair_block.max(1);
        // Constant h: no trial h.
        let mut h_blocks = optional_blocks(&mut self.h_new, n, blk);
        // Blocks of particles in parallel, each in order; the failure with
        // the lowest index, if any (a min over unique indices is independent
        // of scheduling; no per-step array).
        (
            self.rho_new.par_chunks_mut(blk),
            h_blocks.par_iter_mut(),
            self.state_new.par_chunks_mut(blk),
            self.balsara.par_chunks_mut(blk),
        )
            .into_par_iter()
            .enumerate()
            .filter_map(|(bi, (rho_c, h_c, st_c, bal_c))| {
                let lo = bi * blk;
                let mut first: Option<Bad> = None;
                RATE_SCRATCH.with(|cell| {
                    let pb = &mut *cell.borrow_mut();
                    pairs.block(lo, lo + rho_c.len(), pb, |i, sums| {
                        let k = i - lo;
                        let cause = rate_update(
                            i,
                            sums,
                            (&mut rho_c[k], h_c.get_mut(k), &mut st_c[k], &mut bal_c[k]),
                            &RateCtx {
                                p: &p,
                                dt,
                                inv_dim,
                                h,
                                h_coef,
                                mass,
                                rho_old,
                                st_old,
                                c_old,
                                mats,
                                mat,
                            },
                        );
                        if first.is_none() {
                            first = cause.map(|cause| Bad { particle: i, cause });
                        }
                    });
                });
                first
            })
            .min_by_key(|b| b.particle)
    }

    /// Pass B on the trial state: writes a_new, a_art, parts, heat, xsph; returns (min stable dt, its particle index, interacting pairs). Uses x_new, v_new, rho_new, h_new and the derived
    /// arrays (which must describe the trial state).
    pub(crate) fn accelerations(&mut self) -> (f64, usize, u64) {
        let p = self.params;
        let pairs = ForceInputs {
            kern: self.kernel,
            law: self.law,
            x: &self.x_new,
            v: &self.v_new,
            rho: &self.rho_new,
            h: if self.h_new.is_empty() {
                &self.h
            } else {
                &self.h_new
            },
            mass: &self.mass,
            primary: &self.primary,
            radius: &self.radius,
            compl: &self.compl,
            mat: &self.mat,
            dx0: &self.dx0,
            c: &self.c,
            bal: &self.balsara,
            sr: &self.sr,
            rart: &self.rart,
            art_on: &self.art_on,
            // An exact "any": the same for every schedule.
            art_any: self.art_on.par_iter().any(|&on| on),
            active: &self.active,
            nl: &self.nl,
            uniform: &self.uniform,
            surfaces: &self.surfaces,
            use_art: p.art_stress_eps != 0.0,
            n_art: p.art_stress_n,
            alpha: p.av_alpha,
            beta: p.av_beta,
            xsph_eps: p.xsph_eps,
            dim: p.dim,
            cfl: p.cfl,
        };
        let n = pairs.x.len();
        assert!([
            pairs.v.len(),
            pairs.rho.len(),
            pairs.h.len(),
            pairs.mass.len(),
            pairs.primary.len(),
            pairs.radius.len(),
            pairs.mat.len(),
            pairs.dx0.len(),
            pairs.c.len(),
            pairs.bal.len(),
            pairs.sr.len(),
            pairs.rart.len(),
            pairs.art_on.len(),
            pairs.uniform.len(),
            pairs.active.len(),
        ]
        .iter()
        .all(|&l| l == n));
        let blk = self.pair_block.max(1);
        // No XSPH array without XSPH, no artificial-stress part without
        // artificial stress.
        let mut xs_blocks = optional_blocks(&mut self.xsph, n, blk);
        let mut art_blocks = optional_blocks(&mut self.a_art, n, blk);
        self.parts.resize_with(n.div_ceil(blk), Vec::new);
        (
            self.a_new.par_chunks_mut(blk),
            art_blocks.par_iter_mut(),
            self.heat.par_chunks_mut(blk),
            xs_blocks.par_iter_mut(),
            self.parts.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .map(|(bi, (ai, aart, heat, xs, parts))| {
                let lo = bi * blk;
                parts.clear();
                // (min dt, its particle, pairs) of the block, in order.
                let mut red = (f64::INFINITY, usize::MAX, 0u64);
                FORCE_SCRATCH.with(|cell| {
                    let pb = &mut *cell.borrow_mut();
                    pairs.block(lo, lo + ai.len(), pb, |i, f| {
                        let k = i - lo;
                        let Some(f) = f else {
                            ai[k] = [0.0; 3];
                            if let Some(a) = aart.get_mut(k) {
                                *a = [0.0; 3];
                            }
                            heat[k] = 0.0;
                            if let Some(x) = xs.get_mut(k) {
                                *x = [0.0; 3];
                            }
                            red = min_dt(red, (f64::INFINITY, i, 0));
                            return;
                        };
                        ai[k] = f.a;
                        // (Zero without artificial stress.)
                        if let Some(a) = aart.get_mut(k) {
                            *a = f.art;
                        }
                        heat[k] = f.heat;
                        // Zero parts add exact zeros to the work sums (see
                        // `work_half`): only the others are kept.
                        if f.con.iter().chain(&f.wall).any(|&e| e != 0.0) {
                            parts.push(ForceParts {
                                i: i as u32,
                                con: f.con,
                                wall: f.wall,
                            });
                        }
                        if let Some(x) = xs.get_mut(k) {
                            *x = f.xsph;
                        }
                        red = min_dt(red, (f.dt, i, f.pairs));
                    });
                });
                red
            })
            // Exact min with ties to the lower index: independent of scheduling.
            .reduce(|| (f64::INFINITY, usize::MAX, 0), min_dt)
    }
}

/// Combine two (dt, particle, pairs): the smaller dt (ties and NaN as
/// before: the lower index wins a tie, a NaN is replaced), pairs added.
fn min_dt(a: (f64, usize, u64), b: (f64, usize, u64)) -> (f64, usize, u64) {
    let pairs = a.2 + b.2;
    if b.0 < a.0 || (b.0 == a.0 && b.1 < a.1) || a.0.is_nan() {
        (b.0, b.1, pairs)
    } else {
        (a.0, a.1, pairs)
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

    #[test]
    fn four_lane_jacobi_has_the_bits_of_the_scalar_one() {
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::have_avx2() {
            let mut uniform = crate::test_rng::xorshift(0x9e37_79b9_7f4a_7c15_u64);
            let mut next = || uniform() * 2.0 - 1.0;
            let mut differ = 0;
            let cases = 50_000;
            for k in 0..cases {
                // Tension, compression and mixed, some with zero shears or
                // equal diagonals (θ = 0), and zero tensors.
                let mut s4 = [[0.0; 6]; 4];
                for (l, s) in s4.iter_mut().enumerate() {
                    let kind = (k + l) % 5;
                    for (e, v) in s.iter_mut().enumerate() {
                        *v = match kind {
                            0 => 1e9 * next(),
                            1 if e >= 3 => 0.0,
                            1 => 1e8 * next(),
                            2 if e < 3 => 5e8,
                            2 => 1e8 * next(),
                            3 => 0.0,
                            _ => 1e9 * next() + if e < 3 { 2e9 } else { 0.0 },
                        };
                    }
                }
                // SAFETY: AVX2 is present (checked above).
                let four = unsafe { sym_eigen4(&s4) };
                for (s, (lam, q)) in s4.iter().zip(&four) {
                    let (lam1, q1) = sym_eigen(s);
                    let bits = |l: &[f64; 3], q: &[[f64; 3]; 3]| {
                        l.iter()
                            .chain(q.iter().flatten())
                            .map(|v| v.to_bits())
                            .collect::<Vec<_>>()
                    };
                    differ += (bits(lam, q) != bits(&lam1, &q1)) as usize;
                }
            }
            println!(
                "four-lane Jacobi: {differ} of {} decompositions differ from the scalar one in any bit (tol 0)",
                4 * cases
            );
            assert_eq!(differ, 0);
        }
    }

    #[test]
    fn negative_definite_shortcut_agrees_with_jacobi() {
        // Compression with shear of every proportion, down to the edge of
        // definiteness: where the shortcut says "all negative", Jacobi must
        // find every eigenvalue <= 0 (so R = 0 either way).
        let mut uniform = crate::test_rng::xorshift(0x2545_f491_4f6c_dd1d_u64);
        let mut next = || uniform() * 2.0 - 1.0;
        let (mut taken, mut near, mut total) = (0, 0, 0);
        for k in 0..200_000 {
            let p = -1e9 * (1.0 + next());
            let shear = 1e9 * (k % 7) as f64 / 3.0;
            let s: Sym6 = [
                p + 1e8 * next(),
                p + 1e8 * next(),
                p + 1e8 * next(),
                shear * next(),
                shear * next(),
                shear * next(),
            ];
            total += 1;
            let (lam, _) = sym_eigen(&s);
            let lmax = lam.iter().fold(f64::NEG_INFINITY, |m, &l| m.max(l));
            if clearly_negative_definite(&s) {
                taken += 1;
                let scale = s.iter().fold(0.0f64, |m, &e| m.max(e.abs()));
                if lmax > -1e-6 * scale {
                    near += 1;
                }
                assert!(lmax < 0.0, "shortcut on {s:?} with eigenvalue {lmax:e}");
            }
        }
        println!(
            "negative-definite shortcut: {taken} of {total} stresses skip Jacobi, {near} of them within 1e-6 of semidefinite; Jacobi's largest eigenvalue < 0 for all (tol: none may be >= 0)"
        );
        assert!(taken > total / 3);
    }
}
