//! The pair loops of the two gathers (see `forces`). The pairs of particle i
//! are handled in buffers of up to `CAP` pairs held in lanes (structure of
//! arrays on the stack):
//!
//! 1. filter: the same-primary entries of i's list inside the support, with
//!    their separation, r² and 1/h̄, kept without a branch;
//! 2. the kernel of the buffer at once;
//! 3. the neighbours' data gathered into lanes;
//! 4. the pair arithmetic and the sums, vectorised over `LANES` interleaved
//!    partial sums: the k-th interacting pair of i (in list order) goes to
//!    lane k mod `LANES`, and the lanes are added in a fixed order at the end.
//!
//! So a sum depends only on which pairs interact, in index order: not on
//! where the buffer was flushed, on the skin or on the thread count (a
//! buffer is flushed in whole lane groups; the rest waits for the next
//! flush, and the last group is padded with pairs that add exact zeros).
//! The loops are compiled for baseline x86-64 and for AVX2 and picked at run
//! time: +, −, ×, ÷, √, min and max round the same in every width, and Rust
//! never fuses a multiply and an add, so both builds give the same bits.
//!
//! A particle whose whole list shares its primary and h ("uniform", the
//! usual case inside a body) takes a filter with fewer loads and tests; it
//! computes the same values as the general one.

use crate::contact::{ContactLaw, ContactSurface, Probe};
use crate::kernel::CubicSpline;
use crate::lanes::{lane_sums, F4, LANES};
use crate::neighbours::NeighbourList;
use materials::Sym6;

/// Pairs held at once (a multiple of `LANES`).
const CAP: usize = 64;
/// List entries filtered between two checks for room.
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

/// Geometry of the buffered pairs of particle i.
struct Geom {
    m: usize,
    j: [u32; CAP],
    dx: [f64; CAP],
    dy: [f64; CAP],
    dz: [f64; CAP],
    r2: [f64; CAP],
    inv_h: [f64; CAP],
    w: [f64; CAP],
    gf: [f64; CAP],
}

impl Geom {
    fn new() -> Self {
        Geom {
            m: 0,
            j: [0; CAP],
            dx: [0.0; CAP],
            dy: [0.0; CAP],
            dz: [0.0; CAP],
            r2: [1.0; CAP],
            inv_h: [1.0; CAP],
            w: [0.0; CAP],
            gf: [0.0; CAP],
        }
    }

    /// Write the pair at slot m and advance m only if `keep`: a branch-free
    /// filter (about a third of a list with skin lies outside the support,
    /// in no predictable pattern). The caller keeps m < CAP.
    #[inline(always)]
    fn push(&mut self, keep: bool, j: usize, d: [f64; 3], r2: f64, inv_h: f64) {
        // m < CAP, so `% CAP` changes nothing but drops the bounds checks.
        let s = self.m % CAP;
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

    /// Pairs a flush handles: whole lane groups only, or on the `last`
    /// flush all of them with the tail group padded.
    #[inline(always)]
    fn take(&self, last: bool) -> usize {
        let n = if last {
            self.m.div_ceil(LANES) * LANES
        } else {
            self.m / LANES * LANES
        };
        n.min(CAP)
    }

    /// Kernel of the first `min(m, n)` pairs; pads m..n with zero kernel,
    /// zero separation and r² = 1 (their terms are exact zeros).
    #[inline(always)]
    fn kernel_and_pad(&mut self, kern: &CubicSpline, n: usize) {
        let real = self.m.min(n);
        kern.eval_block_inline(real, &self.r2, &self.inv_h, &mut self.w, &mut self.gf);
        for k in real..n {
            self.j[k] = 0;
            self.dx[k] = 0.0;
            self.dy[k] = 0.0;
            self.dz[k] = 0.0;
            self.r2[k] = 1.0;
            self.w[k] = 0.0;
            self.gf[k] = 0.0;
        }
    }

    /// After a flush of the first `done` pairs (a whole number of lane
    /// groups), move the rest to the front: their lanes stay the same.
    #[inline(always)]
    fn carry(&mut self, done: usize) {
        let m = self.m.min(CAP);
        if done >= m {
            self.m = 0;
            return;
        }
        for k in done..m {
            let t = k - done;
            self.j[t] = self.j[k];
            self.dx[t] = self.dx[k];
            self.dy[t] = self.dy[k];
            self.dz[t] = self.dz[k];
            self.r2[t] = self.r2[k];
            self.inv_h[t] = self.inv_h[k];
        }
        self.m = m - done;
    }

    /// Filter the entries of `chunk` of the same primary as i (`pi`), all of
    /// them when i is `uniform` (its whole list shares its primary and h).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn filter(
        &mut self,
        chunk: &[u32],
        uniform: bool,
        (x, h, primary): (&[[f64; 3]], &[f64], &[u32]),
        xi: [f64; 3],
        hi: f64,
        inv_hi: f64,
        pi: u32,
    ) {
        if uniform {
            // h̄ = ½(h_i + h_i) = h_i exactly.
            let four_h2 = 4.0 * hi * hi;
            for &j in chunk {
                let j = j as usize;
                // SAFETY: j < n (see `at`).
                let xj = unsafe { at(x, j) };
                let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                self.push(r2 < four_h2, j, d, r2, inv_hi);
            }
            return;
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
            self.push(r2 < 4.0 * hij * hij, j, d, r2, inv_h);
        }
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
    /// Particles whose whole list shares their primary and h.
    pub uniform: &'a [bool],
}

/// Scratch of one task of pass A.
pub(crate) struct RateBlock {
    g: Geom,
    vx: [f64; CAP],
    vy: [f64; CAP],
    vz: [f64; CAP],
    m: [f64; CAP],
    /// Pair terms: the 9 of m_j (v_j − v_i) ⊗ ∇W, then m_j W.
    f: [[f64; CAP]; 10],
}

impl RateBlock {
    pub fn new() -> Self {
        RateBlock {
            g: Geom::new(),
            vx: [0.0; CAP],
            vy: [0.0; CAP],
            vz: [0.0; CAP],
            m: [0.0; CAP],
            f: [[0.0; CAP]; 10],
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

/// Lane sums of pass A: the 9 of L (row-major), then ρ.
struct RateLanes {
    l: [F4; 10],
}

impl RateInputs<'_> {
    /// The sums of particle i over its same-primary neighbours.
    pub fn gather(&self, i: usize, b: &mut RateBlock) -> Rates {
        #[cfg(target_arch = "x86_64")]
        if have_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.gather_avx2(i, b) };
        }
        self.gather_any::<false>(i, b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn gather_avx2(&self, i: usize, b: &mut RateBlock) -> Rates {
        self.gather_any::<true>(i, b)
    }

    #[inline(always)]
    fn gather_any<const AVX: bool>(&self, i: usize, b: &mut RateBlock) -> Rates {
        let xi = self.x[i];
        let vi = self.v[i];
        let hi = self.h[i];
        let inv_hi = 1.0 / hi;
        let pi = self.primary[i];
        let uniform = self.uniform[i];
        let arrays = (self.x, self.h, self.primary);
        let mut s = RateLanes {
            l: [F4::splat(0.0); 10],
        };
        b.g.m = 0;
        for chunk in self.nl.of(i).chunks(SUB) {
            if b.g.m > CAP - SUB {
                self.flush::<AVX>(b, vi, &mut s, false);
            }
            b.g.filter(chunk, uniform, arrays, xi, hi, inv_hi, pi);
        }
        self.flush::<AVX>(b, vi, &mut s, true);
        let mut l = [[0.0; 3]; 3];
        for (a, row) in l.iter_mut().enumerate() {
            for (c, e) in row.iter_mut().enumerate() {
                *e = s.l[3 * a + c].total();
            }
        }
        Rates {
            l,
            rho: self.mass[i] * self.kern.w(0.0, hi) + s.l[9].total(),
        }
    }

    #[inline(always)]
    fn flush<const AVX: bool>(
        &self,
        b: &mut RateBlock,
        vi: [f64; 3],
        s: &mut RateLanes,
        last: bool,
    ) {
        let n = b.g.take(last);
        let real = b.g.m.min(n);
        b.g.kernel_and_pad(&self.kern, n);
        for k in 0..real {
            let j = b.g.j[k] as usize;
            // SAFETY: j < n (see `at`).
            let (vj, mj) = unsafe { (at(self.v, j), at(self.mass, j)) };
            b.vx[k] = vj[0];
            b.vy[k] = vj[1];
            b.vz[k] = vj[2];
            b.m[k] = mj;
        }
        for k in real..n {
            b.vx[k] = vi[0];
            b.vy[k] = vi[1];
            b.vz[k] = vi[2];
            b.m[k] = 0.0;
        }
        // The pair terms into lanes (a plain loop over pairs: it vectorises)...
        for k in 0..n {
            let g = &b.g;
            let mj = b.m[k];
            b.f[9][k] = mj * g.w[k];
            // m_j (v_j − v_i) ⊗ ∇W with ∇W = gf·d.
            let mg = mj * g.gf[k];
            let mdv = [
                mg * (b.vx[k] - vi[0]),
                mg * (b.vy[k] - vi[1]),
                mg * (b.vz[k] - vi[2]),
            ];
            let d = g.d(k);
            for (a, &mdva) in mdv.iter().enumerate() {
                for (c, &dc) in d.iter().enumerate() {
                    b.f[3 * a + c][k] = mdva * dc;
                }
            }
        }
        // ... then summed in lanes.
        lane_sums::<AVX, 10, CAP>(&b.f, n, &mut s.l);
        b.g.carry(n);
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
    /// Particles whose whole list shares their primary and h.
    pub uniform: &'a [bool],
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
    vx: [f64; CAP],
    vy: [f64; CAP],
    vz: [f64; CAP],
    m: [f64; CAP],
    h: [f64; CAP],
    rho: [f64; CAP],
    c: [f64; CAP],
    bal: [f64; CAP],
    s: [[f64; CAP]; 6],
    /// Pair terms: m_j gf t·d (3 components) and the heat.
    f: [[f64; CAP]; 4],
}

impl ForceBlock {
    pub fn new() -> Self {
        let z = [0.0; CAP];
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
            f: [z; 4],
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
    uniform: bool,
}

/// Running sums of pass B: the SPH momentum and heat in lanes, the rest in
/// list order.
struct ForceSums {
    /// The SPH acceleration (3) and heat.
    acc: [F4; 4],
    art: [f64; 3],
    con: [f64; 3],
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
        self.particle_any::<false>(i, b)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn particle_avx2(&self, i: usize, b: &mut ForceBlock) -> ForceOut {
        self.particle_any::<true>(i, b)
    }

    #[inline(always)]
    fn particle_any<const AVX: bool>(&self, i: usize, b: &mut ForceBlock) -> ForceOut {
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
            uniform: self.uniform[i],
        };
        let mut s = ForceSums {
            acc: [F4::splat(0.0); 4],
            art: [0.0; 3],
            con: [0.0; 3],
            xsph: [0.0; 3],
            k_sum: 0.0,
            pairs: 0,
        };
        b.g.m = 0;
        for chunk in self.nl.of(i).chunks(SUB) {
            if b.g.m > CAP - SUB {
                self.flush::<AVX>(b, &own, &mut s, false);
            }
            if own.uniform {
                // All of the same primary: SPH pairs only.
                let m0 = b.g.m;
                b.g.filter(chunk, true, (x, h, primary), xi, hi, inv_hi, pi);
                s.pairs += (b.g.m - m0) as u64;
                continue;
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
        self.flush::<AVX>(b, &own, &mut s, true);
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
        let acc = [s.acc[0].total(), s.acc[1].total(), s.acc[2].total()];
        ForceOut {
            a: [
                acc[0] + s.art[0] + s.con[0] + wall[0],
                acc[1] + s.art[1] + s.con[1] + wall[1],
                acc[2] + s.art[2] + s.con[2] + wall[2],
            ],
            art: s.art,
            con: s.con,
            wall,
            heat: s.acc[3].total(),
            xsph: [eps * s.xsph[0], eps * s.xsph[1], eps * s.xsph[2]],
            dt,
            pairs: s.pairs,
        }
    }

    /// The SPH terms of the buffered pairs:
    /// m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I)·∇W and the viscous heat, then the
    /// artificial stress and XSPH where they apply.
    #[inline(always)]
    fn flush<const AVX: bool>(&self, b: &mut ForceBlock, own: &Own, s: &mut ForceSums, last: bool) {
        let n = b.g.take(last);
        let real = b.g.m.min(n);
        b.g.kernel_and_pad(&self.kern, n);
        for k in 0..real {
            let j = b.g.j[k] as usize;
            // SAFETY: j < n (see `at`).
            let (vj, mj, rhoj, cj, balj, srj) = unsafe {
                (
                    at(self.v, j),
                    at(self.mass, j),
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
            b.rho[k] = rhoj;
            b.c[k] = cj;
            b.bal[k] = balj;
            for (e, &sj) in srj.iter().enumerate() {
                b.s[e][k] = sj;
            }
        }
        if own.uniform {
            b.h[..n].fill(own.h);
        } else {
            for k in 0..real {
                // SAFETY: j < n (see `at`).
                b.h[k] = unsafe { at(self.h, b.g.j[k] as usize) };
            }
        }
        // Padding: a neighbour identical to i with no mass.
        for k in real..n {
            b.vx[k] = own.v[0];
            b.vy[k] = own.v[1];
            b.vz[k] = own.v[2];
            b.m[k] = 0.0;
            b.h[k] = own.h;
            b.rho[k] = own.rho;
            b.c[k] = own.c;
            b.bal[k] = own.bal;
            for e in 0..6 {
                b.s[e][k] = 0.0;
            }
        }
        let (alpha, beta) = (self.alpha, self.beta);
        let vi = own.v;
        let sri = own.sr;
        // The pair terms into lanes (a plain loop over pairs: it vectorises)...
        for k in 0..n {
            let g = &b.g;
            let vij = [vi[0] - b.vx[k], vi[1] - b.vy[k], vi[2] - b.vz[k]];
            let d = g.d(k);
            let hij = 0.5 * (own.h + b.h[k]);
            let vr = vij[0] * d[0] + vij[1] * d[1] + vij[2] * d[2];
            let rho_bar = 0.5 * (own.rho + b.rho[k]);
            // Π = b̄ (−α c̄ μ + β μ²)/ρ̄, μ = h v·r/(r² + 0.01 h²) for
            // approaching pairs (0 otherwise), with one division.
            let mu_num = hij * vr.min(0.0);
            let den = g.r2[k] + 0.01 * hij * hij;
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
            let mg = b.m[k] * g.gf[k];
            let f = sym_dot(&t, &d);
            b.f[0][k] = mg * f[0];
            b.f[1][k] = mg * f[1];
            b.f[2][k] = mg * f[2];
            // v_ij·∇W = gf (v_ij·x_ij) = gf v_r.
            b.f[3][k] = 0.5 * pi_ij * mg * vr;
        }
        // ... then summed in lanes.
        lane_sums::<AVX, 4, CAP>(&b.f, n, &mut s.acc);
        if self.use_art {
            self.artificial(b, own, s, real);
        }
        if self.xsph_eps != 0.0 {
            for k in 0..real {
                let rho_bar = 0.5 * (own.rho + b.rho[k]);
                let f = b.m[k] / rho_bar * b.g.w[k];
                s.xsph[0] -= f * (vi[0] - b.vx[k]);
                s.xsph[1] -= f * (vi[1] - b.vy[k]);
                s.xsph[2] -= f * (vi[2] - b.vz[k]);
            }
        }
        b.g.carry(n);
    }

    /// Gray–Monaghan–Swift artificial stress m_j f^n (R_i + R_j)·∇W of the
    /// first `real` buffered pairs where R_i or R_j is not zero (in list
    /// order: few pairs have it).
    #[inline(always)]
    fn artificial(&self, b: &ForceBlock, own: &Own, s: &mut ForceSums, real: usize) {
        let rai = own.ra;
        for k in 0..real.min(CAP) {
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
            let sc = b.m[k] * b.g.gf[k] * fnn;
            s.art[0] += sc * fa[0];
            s.art[1] += sc * fa[1];
            s.art[2] += sc * fa[2];
        }
    }
}

/// Per particle: does its whole list share its primary and smoothing length?
/// Computed at each list build (h changes only with variable h, which
/// passes `all_false`).
pub(crate) fn mark_uniform(
    out: &mut [bool],
    nl: &NeighbourList,
    primary: &[u32],
    h: &[f64],
    all_false: bool,
) {
    use rayon::prelude::*;
    out.par_iter_mut().enumerate().for_each(|(i, u)| {
        *u = !all_false
            && nl
                .of(i)
                .iter()
                .all(|&j| primary[j as usize] == primary[i] && h[j as usize] == h[i]);
    });
}
