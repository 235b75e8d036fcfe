//! The pair loops of the two gathers (see `forces`), in blocks of up to
//! `BLOCK` pairs held in lanes (structure of arrays on the stack):
//!
//! 1. filter: the same-primary entries of i's list inside the support, with
//!    their separation, r² and 1/h̄, kept without a branch;
//! 2. the kernel of the whole block at once;
//! 3. the neighbours' data gathered into lanes;
//! 4. the pair arithmetic lane by lane (no branches, no calls: it vectorises);
//! 5. the sums, pair by pair in list order.
//!
//! Each pair term is the IEEE expression a scalar loop evaluates and every
//! sum runs in list order, so a result depends only on which pairs interact:
//! not on block boundaries, vector width or skin. The loops are compiled for
//! baseline x86-64 and for AVX2 and picked at run time (+, −, ×, ÷, √, min
//! and max round the same in every width, and Rust never fuses a multiply
//! and an add, so both builds give the same bits).

use crate::contact::{ContactLaw, ContactSurface, Probe};
use crate::kernel::CubicSpline;
use crate::neighbours::NeighbourList;
use materials::Sym6;

/// Pairs per block.
const BLOCK: usize = 32;
/// List entries filtered between two checks for a full block.
const SUB: usize = 8;

#[inline(always)]
fn sym_dot(t: &Sym6, g: &[f64; 3]) -> [f64; 3] {
    [
        t[0] * g[0] + t[3] * g[1] + t[5] * g[2],
        t[3] * g[0] + t[1] * g[1] + t[4] * g[2],
        t[5] * g[0] + t[4] * g[1] + t[2] * g[2],
    ]
}

/// `a[j]` for a neighbour index `j`, without the bounds check (the pair loops
/// load ~15 values per neighbour, and the checks were a fifth of their work).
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

/// True when the AVX2 build of the pair loops can run here.
#[inline]
fn have_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Geometry of one block of pairs.
struct Geom {
    m: usize,
    j: [u32; BLOCK],
    dx: [f64; BLOCK],
    dy: [f64; BLOCK],
    dz: [f64; BLOCK],
    r2: [f64; BLOCK],
    inv_h: [f64; BLOCK],
    w: [f64; BLOCK],
    gf: [f64; BLOCK],
}

impl Geom {
    fn new() -> Self {
        Geom {
            m: 0,
            j: [0; BLOCK],
            dx: [0.0; BLOCK],
            dy: [0.0; BLOCK],
            dz: [0.0; BLOCK],
            r2: [1.0; BLOCK],
            inv_h: [1.0; BLOCK],
            w: [0.0; BLOCK],
            gf: [0.0; BLOCK],
        }
    }

    /// Write the pair at slot m and advance m only if `keep`: a branch-free
    /// filter (about a third of a list with skin lies outside the support,
    /// in no predictable pattern). The caller keeps m < BLOCK.
    #[inline(always)]
    fn push(&mut self, keep: bool, j: usize, d: [f64; 3], r2: f64, inv_h: f64) {
        // m < BLOCK, so `% BLOCK` changes nothing but drops the bounds checks.
        let s = self.m % BLOCK;
        self.j[s] = j as u32;
        self.dx[s] = d[0];
        self.dy[s] = d[1];
        self.dz[s] = d[2];
        self.r2[s] = r2;
        self.inv_h[s] = inv_h;
        self.m += keep as usize;
    }

    /// Separation of pair k.
    #[inline(always)]
    fn d(&self, k: usize) -> [f64; 3] {
        [self.dx[k], self.dy[k], self.dz[k]]
    }
}

/// Inputs of pass A's gather: the velocity gradient and density sums.
pub(crate) struct RateInputs<'a> {
    pub kern: CubicSpline,
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub mass: &'a [f64],
    pub h: &'a [f64],
    pub primary: &'a [u32],
    pub nl: &'a NeighbourList,
}

/// Scratch of one task of pass A.
pub(crate) struct RateBlock {
    g: Geom,
    vx: [f64; BLOCK],
    vy: [f64; BLOCK],
    vz: [f64; BLOCK],
    m: [f64; BLOCK],
    rw: [f64; BLOCK],
    l: [[f64; BLOCK]; 9],
}

impl RateBlock {
    pub fn new() -> Self {
        RateBlock {
            g: Geom::new(),
            vx: [0.0; BLOCK],
            vy: [0.0; BLOCK],
            vz: [0.0; BLOCK],
            m: [0.0; BLOCK],
            rw: [0.0; BLOCK],
            l: [[0.0; BLOCK]; 9],
        }
    }
}

/// Pass A's sums of particle i.
pub(crate) struct Rates {
    /// Σ_j m_j (v_j − v_i) ⊗ ∇_i W_ij (not yet divided by ρ_i).
    pub l: [[f64; 3]; 3],
    /// m_i W(0) + Σ_j m_j W_ij.
    pub rho: f64,
}

impl RateInputs<'_> {
    /// The sums of particle i over its same-primary neighbours.
    pub fn gather(&self, i: usize, b: &mut RateBlock) -> Rates {
        #[cfg(target_arch = "x86_64")]
        if have_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.gather_avx2(i, b) };
        }
        self.gather_any(i, b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gather_avx2(&self, i: usize, b: &mut RateBlock) -> Rates {
        self.gather_any(i, b)
    }

    #[inline(always)]
    fn gather_any(&self, i: usize, b: &mut RateBlock) -> Rates {
        let (x, h, primary) = (self.x, self.h, self.primary);
        let xi = x[i];
        let vi = self.v[i];
        let hi = h[i];
        let inv_hi = 1.0 / hi;
        let pi = primary[i];
        let mut out = Rates {
            l: [[0.0; 3]; 3],
            rho: self.mass[i] * self.kern.w(0.0, hi),
        };
        b.g.m = 0;
        for chunk in self.nl.of(i).chunks(SUB) {
            if b.g.m > BLOCK - SUB {
                self.flush(b, vi, &mut out);
            }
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
                b.g.push(r2 < 4.0 * hij * hij, j, d, r2, inv_h);
            }
        }
        if b.g.m > 0 {
            self.flush(b, vi, &mut out);
        }
        out
    }

    #[inline(always)]
    fn flush(&self, b: &mut RateBlock, vi: [f64; 3], out: &mut Rates) {
        let m = b.g.m.min(BLOCK);
        let g = &mut b.g;
        self.kern
            .eval_block_inline(m, &g.r2, &g.inv_h, &mut g.w, &mut g.gf);
        for k in 0..m {
            let j = b.g.j[k] as usize;
            // SAFETY: j < n (see `at`).
            let (vj, mj) = unsafe { (at(self.v, j), at(self.mass, j)) };
            b.vx[k] = vj[0];
            b.vy[k] = vj[1];
            b.vz[k] = vj[2];
            b.m[k] = mj;
        }
        for k in 0..m {
            let mj = b.m[k];
            b.rw[k] = mj * b.g.w[k];
            // m_j (v_j − v_i) ⊗ ∇W with ∇W = gf·d.
            let mg = mj * b.g.gf[k];
            let dv = [b.vx[k] - vi[0], b.vy[k] - vi[1], b.vz[k] - vi[2]];
            let d = b.g.d(k);
            for (a, &dva) in dv.iter().enumerate() {
                let mdv = mg * dva;
                for (c, &dc) in d.iter().enumerate() {
                    b.l[3 * a + c][k] = mdv * dc;
                }
            }
        }
        for k in 0..m {
            out.rho += b.rw[k];
            for a in 0..3 {
                for c in 0..3 {
                    out.l[a][c] += b.l[3 * a + c][k];
                }
            }
        }
        b.g.m = 0;
    }
}

/// Inputs of pass B: momentum, viscous heat, contacts, walls, dt.
pub(crate) struct ForceInputs<'a> {
    pub kern: CubicSpline,
    pub law: ContactLaw,
    pub x: &'a [[f64; 3]],
    pub v: &'a [[f64; 3]],
    pub rho: &'a [f64],
    pub h: &'a [f64],
    pub mass: &'a [f64],
    pub primary: &'a [u32],
    pub radius: &'a [f64],
    pub compl: &'a [f64],
    pub dx0: &'a [f64],
    pub c: &'a [f64],
    pub bal: &'a [f64],
    /// σ/ρ².
    pub sr: &'a [Sym6],
    /// Artificial stress R/ρ².
    pub rart: &'a [Sym6],
    pub art_on: &'a [bool],
    pub nl: &'a NeighbourList,
    pub surfaces: &'a [Box<dyn ContactSurface>],
    pub use_art: bool,
    pub n_art: f64,
    pub alpha: f64,
    pub beta: f64,
    pub xsph_eps: f64,
    pub dim: usize,
    pub cfl: f64,
}

/// Scratch of one task of pass B.
pub(crate) struct ForceBlock {
    g: Geom,
    vx: [f64; BLOCK],
    vy: [f64; BLOCK],
    vz: [f64; BLOCK],
    m: [f64; BLOCK],
    h: [f64; BLOCK],
    rho: [f64; BLOCK],
    c: [f64; BLOCK],
    bal: [f64; BLOCK],
    s: [[f64; BLOCK]; 6],
    fx: [f64; BLOCK],
    fy: [f64; BLOCK],
    fz: [f64; BLOCK],
    q: [f64; BLOCK],
    mg: [f64; BLOCK],
}

impl ForceBlock {
    pub fn new() -> Self {
        let z = [0.0; BLOCK];
        ForceBlock {
            g: Geom::new(),
            vx: z,
            vy: z,
            vz: z,
            m: z,
            h: z,
            rho: z,
            c: z,
            bal: z,
            s: [z; 6],
            fx: z,
            fy: z,
            fz: z,
            q: z,
            mg: z,
        }
    }
}

/// Pass B's results for particle i.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct ForceOut {
    /// Total acceleration.
    pub a: [f64; 3],
    /// Its artificial-stress, contact and wall parts.
    pub art: [f64; 3],
    pub con: [f64; 3],
    pub wall: [f64; 3],
    /// Viscous heating rate Σ ½ Π m ∇W·v_ij, per unit mass.
    pub heat: f64,
    /// XSPH velocity correction (ε applied).
    pub xsph: [f64; 3],
    /// Stable dt of the particle.
    pub dt: f64,
    /// Interacting pairs.
    pub pairs: u64,
}

/// Particle i's own values used by every pair.
struct Own {
    v: [f64; 3],
    h: f64,
    rho: f64,
    c: f64,
    bal: f64,
    sr: Sym6,
    ra: Sym6,
    art: bool,
    dx0: f64,
    /// 1/W(Δp, h_i) of the artificial stress.
    inv_w_dp: f64,
}

/// Running sums of pass B.
#[derive(Default)]
struct ForceSums {
    acc: [f64; 3],
    art: [f64; 3],
    con: [f64; 3],
    heat: f64,
    xsph: [f64; 3],
    k_sum: f64,
    pairs: u64,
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

impl ForceInputs<'_> {
    /// Pass B for (active) particle i.
    pub fn particle(&self, i: usize, b: &mut ForceBlock) -> ForceOut {
        #[cfg(target_arch = "x86_64")]
        if have_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.particle_avx2(i, b) };
        }
        self.particle_any(i, b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn particle_avx2(&self, i: usize, b: &mut ForceBlock) -> ForceOut {
        self.particle_any(i, b)
    }

    #[inline(always)]
    fn particle_any(&self, i: usize, b: &mut ForceBlock) -> ForceOut {
        let (x, v, h, primary, radius) = (self.x, self.v, self.h, self.primary, self.radius);
        let (mass, compl, dx0, dim) = (self.mass, self.compl, self.dx0, self.dim);
        let xi = x[i];
        let vi = v[i];
        let hi = h[i];
        let inv_hi = 1.0 / hi;
        let pi = primary[i];
        let mi = mass[i];
        let own = Own {
            v: vi,
            h: hi,
            rho: self.rho[i],
            c: self.c[i],
            bal: self.bal[i],
            sr: self.sr[i],
            ra: self.rart[i],
            art: self.art_on[i],
            dx0: dx0[i],
            inv_w_dp: 1.0 / self.kern.w(dx0[i], hi),
        };
        let mut s = ForceSums::default();
        b.g.m = 0;
        for chunk in self.nl.of(i).chunks(SUB) {
            if b.g.m > BLOCK - SUB {
                self.flush(b, &own, &mut s);
            }
            for &j in chunk {
                let j = j as usize;
                // SAFETY: j < n (see `at`).
                let (xj, pj) = unsafe { (at(x, j), at(primary, j)) };
                let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if pj == pi {
                    // Pairs beyond the support (W = ∇W = 0: every SPH term
                    // vanishes) are dropped without a branch.
                    // SAFETY: j < n (see `at`).
                    let hj = unsafe { at(h, j) };
                    let hij = 0.5 * (hi + hj);
                    let inside = r2 < 4.0 * hij * hij;
                    s.pairs += inside as u64;
                    let inv_h = if hj == hi { inv_hi } else { 1.0 / hij };
                    b.g.push(inside, j, d, r2, inv_h);
                    continue;
                }
                let rs = radius[i] + radius[j];
                if r2 >= rs * rs {
                    continue;
                }
                // SAFETY: j < n (see `at`).
                let (vj, mj) = unsafe { (at(v, j), at(mass, j)) };
                let vij = [vi[0] - vj[0], vi[1] - vj[1], vi[2] - vj[2]];
                s.pairs += 1;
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
                let nf = self.law.normal(delta, r_eff, e_eff, m_eff, vn);
                let fm = nf.force / (mi * t);
                s.con[0] += fm * n[0];
                s.con[1] += fm * n[1];
                s.con[2] += fm * n[2];
                s.k_sum += nf.stiffness / t;
            }
        }
        if b.g.m > 0 {
            self.flush(b, &own, &mut s);
        }
        let mut wall = [0.0f64; 3];
        if !self.surfaces.is_empty() {
            let t = thickness(dx0[i], dim);
            let probe = Probe {
                x: xi,
                v: vi,
                radius: radius[i],
                mass: mi * t,
                compliance: compl[i],
            };
            for surf in self.surfaces {
                if let Some((f, k)) = surf.contact(&self.law, &probe) {
                    wall[0] += f[0] / (mi * t);
                    wall[1] += f[1] / (mi * t);
                    wall[2] += f[2] / (mi * t);
                    s.k_sum += k / t;
                }
            }
        }
        let speed = (vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2]).sqrt();
        let mut dt = self.cfl * hi / (own.c + speed);
        if s.k_sum > 0.0 {
            dt = dt.min(self.cfl / (s.k_sum / mi).sqrt());
        }
        let eps = self.xsph_eps;
        ForceOut {
            a: [
                s.acc[0] + s.art[0] + s.con[0] + wall[0],
                s.acc[1] + s.art[1] + s.con[1] + wall[1],
                s.acc[2] + s.art[2] + s.con[2] + wall[2],
            ],
            art: s.art,
            con: s.con,
            wall,
            heat: s.heat,
            xsph: [eps * s.xsph[0], eps * s.xsph[1], eps * s.xsph[2]],
            dt,
            pairs: s.pairs,
        }
    }

    /// The SPH terms of one block:
    /// m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I)·∇W, the viscous heat, then the
    /// artificial stress and XSPH where they apply.
    #[inline(always)]
    fn flush(&self, b: &mut ForceBlock, own: &Own, s: &mut ForceSums) {
        let m = b.g.m.min(BLOCK);
        let g = &mut b.g;
        self.kern
            .eval_block_inline(m, &g.r2, &g.inv_h, &mut g.w, &mut g.gf);
        for k in 0..m {
            let j = b.g.j[k] as usize;
            // SAFETY: j < n (see `at`).
            let (vj, mj, hj, rhoj, cj, balj, srj) = unsafe {
                (
                    at(self.v, j),
                    at(self.mass, j),
                    at(self.h, j),
                    at(self.rho, j),
                    at(self.c, j),
                    at(self.bal, j),
                    at(self.sr, j),
                )
            };
            b.vx[k] = vj[0];
            b.vy[k] = vj[1];
            b.vz[k] = vj[2];
            b.m[k] = mj;
            b.h[k] = hj;
            b.rho[k] = rhoj;
            b.c[k] = cj;
            b.bal[k] = balj;
            for (e, &sj) in srj.iter().enumerate() {
                b.s[e][k] = sj;
            }
        }
        let (alpha, beta) = (self.alpha, self.beta);
        let vi = own.v;
        let sri = own.sr;
        for k in 0..m {
            let vij = [vi[0] - b.vx[k], vi[1] - b.vy[k], vi[2] - b.vz[k]];
            let d = b.g.d(k);
            let hij = 0.5 * (own.h + b.h[k]);
            let vr = vij[0] * d[0] + vij[1] * d[1] + vij[2] * d[2];
            let rho_bar = 0.5 * (own.rho + b.rho[k]);
            // Π = b̄ (−α c̄ μ + β μ²)/ρ̄, μ = h v·r/(r² + 0.01 h²) for
            // approaching pairs (0 otherwise), with one division.
            let mu_num = hij * vr.min(0.0);
            let den = b.g.r2[k] + 0.01 * hij * hij;
            let pi_ij = 0.5
                * (own.bal + b.bal[k])
                * mu_num
                * (-alpha * 0.5 * (own.c + b.c[k]) * den + beta * mu_num)
                / (den * den * rho_bar);
            let t = [
                sri[0] + b.s[0][k] - pi_ij,
                sri[1] + b.s[1][k] - pi_ij,
                sri[2] + b.s[2][k] - pi_ij,
                sri[3] + b.s[3][k],
                sri[4] + b.s[4][k],
                sri[5] + b.s[5][k],
            ];
            // ∇W = gf·d: scale once by m_j gf instead of forming ∇W.
            let mg = b.m[k] * b.g.gf[k];
            let f = sym_dot(&t, &d);
            b.fx[k] = mg * f[0];
            b.fy[k] = mg * f[1];
            b.fz[k] = mg * f[2];
            // v_ij·∇W = gf (v_ij·x_ij) = gf v_r.
            b.q[k] = 0.5 * pi_ij * mg * vr;
            b.mg[k] = mg;
        }
        for k in 0..m {
            s.acc[0] += b.fx[k];
            s.acc[1] += b.fy[k];
            s.acc[2] += b.fz[k];
            s.heat += b.q[k];
        }
        if self.use_art {
            self.artificial(b, own, s);
        }
        if self.xsph_eps != 0.0 {
            for k in 0..m {
                let rho_bar = 0.5 * (own.rho + b.rho[k]);
                let f = b.m[k] / rho_bar * b.g.w[k];
                s.xsph[0] -= f * (vi[0] - b.vx[k]);
                s.xsph[1] -= f * (vi[1] - b.vy[k]);
                s.xsph[2] -= f * (vi[2] - b.vz[k]);
            }
        }
        b.g.m = 0;
    }

    /// Gray–Monaghan–Swift artificial stress m_j f^n (R_i + R_j)·∇W of the
    /// block's pairs where R_i or R_j is not zero.
    #[inline(always)]
    fn artificial(&self, b: &ForceBlock, own: &Own, s: &mut ForceSums) {
        let m = b.g.m.min(BLOCK);
        let rai = own.ra;
        for k in 0..m {
            let j = b.g.j[k] as usize;
            // Skip the (48-byte) load of R_j when both are zero.
            // SAFETY: j < n (see `at`).
            if !(own.art || unsafe { at(self.art_on, j) }) {
                continue;
            }
            // SAFETY: j < n (see `at`).
            let (raj, dx0j) = unsafe { (at(self.rart, j), at(self.dx0, j)) };
            let rs = [
                rai[0] + raj[0],
                rai[1] + raj[1],
                rai[2] + raj[2],
                rai[3] + raj[3],
                rai[4] + raj[4],
                rai[5] + raj[5],
            ];
            if rs.iter().all(|&e| e == 0.0) {
                continue;
            }
            let (w, hj, inv_h) = (b.g.w[k], b.h[k], b.g.inv_h[k]);
            // f = W(r)/W(Δp): with i's spacing and h (the usual case)
            // 1/W(Δp) is i's own constant.
            let fr = if dx0j == own.dx0 && hj == own.h {
                w * own.inv_w_dp
            } else {
                let dp = 0.5 * (own.dx0 + dx0j);
                CubicSpline::shape(b.g.r2[k].sqrt() * inv_h) / CubicSpline::shape(dp * inv_h)
            };
            let fnn = if self.n_art == 4.0 {
                let f2 = fr * fr;
                f2 * f2
            } else {
                fr.powf(self.n_art)
            };
            let fa = sym_dot(&rs, &b.g.d(k));
            let sc = b.mg[k] * fnn;
            s.art[0] += sc * fa[0];
            s.art[1] += sc * fa[1];
            s.art[2] += sc * fa[2];
        }
    }
}
