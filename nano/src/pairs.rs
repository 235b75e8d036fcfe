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
//!
//! Each pass runs over blocks of consecutive particles (`forces::PAIR_BLOCK`,
//! in parallel, each in order). A pair inside a block is evaluated once, by
//! its lower index, which adds the terms to its own sums and to the
//! neighbour's running sums (every pair term is a symmetric expression times
//! ±∇W, so j's term is i's with m_i for m_j and exact sign flips); pairs
//! reaching outside the block are evaluated from each side. Since a list is
//! in ascending order, j receives its terms in list order, each in the lane
//! one pass over its list would use: the sums are bitwise those of a plain
//! per-particle gather, for any block size and thread count.

use crate::contact::{ContactLaw, ContactSurface, Probe};
use crate::kernel::CubicSpline;
#[cfg(target_arch = "x86_64")]
use crate::lanes::{col_avx2, rows3_avx2, rows6_avx2, transpose4};
use crate::lanes::{gather, lane_sums, Rows, F4, LANES};
use crate::neighbours::NeighbourList;
use materials::Sym6;

/// Pairs held at once (a multiple of `LANES`).
const CAP: usize = 64;
/// How many particles ahead pass B prefetches the lists it will read.
const LIST_AHEAD: usize = 4;
/// Free slots below which the buffer is flushed before filtering more.
const SUB: usize = 8;

/// The next entries of `rest` to filter into a buffer holding `m` pairs:
/// as many as it has room for (in whole lane groups unless they are the
/// last), so that a list takes few calls of the filter.
#[inline(always)]
fn next_chunk<'l>(rest: &mut &'l [u32], m: usize) -> &'l [u32] {
    let room = CAP.saturating_sub(m);
    let take = if rest.len() <= room {
        rest.len()
    } else {
        room / LANES * LANES
    };
    let (chunk, tail) = rest.split_at(take);
    *rest = tail;
    chunk
}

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

/// Geometry of the buffered pairs of particle i.
struct Geom {
    m: usize,
    /// Leading slots that are pads (see `start_run`).
    pads: usize,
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
            pads: 0,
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

    /// Kernel of the first `min(m, n)` pairs; pads m..n (n a multiple of
    /// `LANES`, so the kernel runs in whole lane groups) as pairs with
    /// particle `pad_j` (i itself) at zero separation with zero kernel
    /// (their terms are zeros, which leave every sum as it is: a sum that
    /// starts at +0 is never −0).
    #[inline(always)]
    fn kernel_and_pad(&mut self, kern: &CubicSpline, n: usize, pad_j: usize) {
        let real = self.m.min(n);
        for k in real..n.min(CAP) {
            self.j[k] = pad_j as u32;
            self.dx[k] = 0.0;
            self.dy[k] = 0.0;
            self.dz[k] = 0.0;
            self.r2[k] = 1.0;
            self.inv_h[k] = 1.0;
        }
        kern.eval_block_inline(n, &self.r2, &self.inv_h, &mut self.w, &mut self.gf);
        // The run's leading pads (see `start_run`) also add exact zeros.
        for k in (0..self.pads.min(real)).chain(real..n.min(CAP)) {
            self.w[k] = 0.0;
            self.gf[k] = 0.0;
        }
    }

    /// Lane group k..k + 4 of the neighbour indices.
    #[inline(always)]
    fn j4(&self, k: usize) -> &[u32; LANES] {
        self.j[k..k + LANES].try_into().expect("four lanes")
    }

    /// After a flush of the first `done` pairs (a whole number of lane
    /// groups), move the rest to the front: their lanes stay the same.
    #[inline(always)]
    fn carry(&mut self, done: usize) {
        let m = self.m.min(CAP);
        self.pads = self.pads.saturating_sub(done);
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
    /// With `AVX` (AVX2 present) the uniform filter runs four entries at a
    /// time (see `filter_uniform_avx2`); the buffer gets the same pairs.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn filter<const AVX: bool>(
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
            #[cfg(target_arch = "x86_64")]
            if AVX {
                // SAFETY: AVX2 is enabled in the caller (`AVX`); the entries
                // are < n = x.len() (see `at`).
                unsafe { self.filter_uniform_avx2(chunk, x, xi, four_h2, inv_hi) };
                return;
            }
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

/// `KEEP64[m]`: the 32-bit lane indices that move the f64 lanes set in the
/// 4-bit mask m to the front, in order (for a permute of a 256-bit vector).
#[cfg(target_arch = "x86_64")]
const KEEP64: [[i32; 8]; 16] = keep_tables().0;
/// `KEEP32[m]`: the same for four u32 lanes (first four entries).
#[cfg(target_arch = "x86_64")]
pub(crate) const KEEP32: [[i32; 8]; 16] = keep_tables().1;
/// `KEEP_N[m]`: the lanes set in m (a table: no POPCNT in the AVX2 build).
#[cfg(target_arch = "x86_64")]
pub(crate) const KEEP_N: [u8; 16] = [0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4];

const fn keep_tables() -> ([[i32; 8]; 16], [[i32; 8]; 16]) {
    let (mut t64, mut t32) = ([[0i32; 8]; 16], [[0i32; 8]; 16]);
    let mut m = 0;
    while m < 16 {
        let (mut o, mut s): (usize, i32) = (0, 0);
        while s < 4 {
            if m & (1 << s) != 0 {
                t64[m][2 * o] = 2 * s;
                t64[m][2 * o + 1] = 2 * s + 1;
                t32[m][o] = s;
                o += 1;
            }
            s += 1;
        }
        m += 1;
    }
    (t64, t32)
}

impl Geom {
    /// The uniform filter four list entries at a time: x_j loaded, r² and
    /// the support test in lanes (the scalar operations in the scalar order,
    /// so the same bits), the kept lanes moved to the front and stored at m
    /// whole (the slots past the kept ones are overwritten later or never
    /// read). The caller keeps m + `chunk.len()` <= CAP.
    ///
    /// # Safety
    /// AVX2 is present, and every entry of `chunk` is < `x.len()`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn filter_uniform_avx2(
        &mut self,
        chunk: &[u32],
        x: &[[f64; 3]],
        xi: [f64; 3],
        four_h2: f64,
        inv_hi: f64,
    ) {
        use std::arch::x86_64::*;
        let (xi0, xi1, xi2) = (
            _mm256_set1_pd(xi[0]),
            _mm256_set1_pd(xi[1]),
            _mm256_set1_pd(xi[2]),
        );
        let (lim, ih) = (_mm256_set1_pd(four_h2), _mm256_set1_pd(inv_hi));
        // Room for every entry (the caller's bound; checked once, as the
        // stores below are unchecked: each group's four lanes land at m <=
        // self.m + its first entry's index). A local m: the stores through
        // raw pointers could alias the field.
        let mut m = self.m;
        assert!(m + chunk.len() <= CAP);
        let mut groups = chunk.chunks_exact(LANES);
        for q in &mut groups {
            let jv = _mm_loadu_si128(q.as_ptr() as *const __m128i);
            let xj = rows3_avx2(x.as_ptr(), std::array::from_fn(|l| q[l] as usize));
            let d0 = _mm256_sub_pd(xi0, xj[0]);
            let d1 = _mm256_sub_pd(xi1, xj[1]);
            let d2 = _mm256_sub_pd(xi2, xj[2]);
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)),
                _mm256_mul_pd(d2, d2),
            );
            let keep = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, lim)) as usize & 15;
            let p64 = _mm256_loadu_si256(KEEP64[keep].as_ptr() as *const __m256i);
            let p32 = _mm256_loadu_si256(KEEP32[keep].as_ptr() as *const __m256i);
            let front =
                |v: __m256d| _mm256_castps_pd(_mm256_permutevar8x32_ps(_mm256_castpd_ps(v), p64));
            _mm256_storeu_pd(self.dx.as_mut_ptr().add(m), front(d0));
            _mm256_storeu_pd(self.dy.as_mut_ptr().add(m), front(d1));
            _mm256_storeu_pd(self.dz.as_mut_ptr().add(m), front(d2));
            _mm256_storeu_pd(self.r2.as_mut_ptr().add(m), front(r2));
            _mm256_storeu_pd(self.inv_h.as_mut_ptr().add(m), ih);
            let jf = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(jv), p32);
            _mm_storeu_si128(
                self.j.as_mut_ptr().add(m) as *mut __m128i,
                _mm256_castsi256_si128(jf),
            );
            m += KEEP_N[keep] as usize;
        }
        self.m = m;
        for &j in groups.remainder() {
            let j = j as usize;
            let xj = at(x, j);
            let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            self.push(r2 < four_h2, j, d, r2, inv_hi);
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
    pub active: &'a [bool],
    pub nl: &'a NeighbourList,
    /// Particles whose whole list shares their primary and h.
    pub uniform: &'a [bool],
}

/// Scratch of one task of pass A.
pub(crate) struct RateBlock {
    g: Geom,
}

impl RateBlock {
    pub fn new() -> Self {
        RateBlock { g: Geom::new() }
    }
}

/// Pass A's sums of particle i.
pub(crate) struct Rates {
    /// Σ_j m_j (v_j − v_i) ⊗ ∇_i W_ij (not yet divided by ρ_i).
    pub l: [[f64; 3]; 3],
    /// m_i W(0) + Σ_j m_j W_ij.
    pub rho: f64,
}

/// Where a batch's pair terms for the neighbours go in pass B: the running
/// sums of the block's particles `lo..`, for neighbours j < `hi` (none when
/// hi = 0). The lane sums and the pair counts are kept apart from the rarely
/// touched sums, so that adding a pair touches little memory.
struct Scatter<'s> {
    rows: &'s mut [Rows<4>],
    rank: &'s mut [u32],
    seq: &'s mut [Seq],
    lo: usize,
    hi: usize,
}

impl Scatter<'_> {
    /// The index of neighbour j (lo <= j < hi) in the block's arrays.
    #[inline(always)]
    fn at(&self, j: u32) -> usize {
        let k = j as usize - self.lo;
        assert!(k < self.rank.len() && k < self.rows.len() && k < self.seq.len());
        k
    }

    /// Add a pair's lane terms to neighbour j's sums, in its next lane.
    #[inline(always)]
    fn add(&mut self, j: u32, t: &[f64; 4]) {
        let k = self.at(j);
        let r = self.rank[k];
        self.rows[k].add(r as usize, t);
        self.rank[k] = r + 1;
    }
}

/// `sc.add(j, t)` for each neighbour j in `js` with its terms in `fj`, in
/// AVX registers and out of line (inlined into the pair loops, its pointers
/// were reloaded from the stack for every pair). The same additions lane by
/// lane, so the same bits.
///
/// # Safety
/// AVX2 is present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline(never)]
unsafe fn scatter_avx2(sc: &mut Scatter, js: &[u32], fj: &[[f64; 4]]) {
    use std::arch::x86_64::*;
    let len = sc.rows.len().min(sc.rank.len());
    let (rows, rank, lo) = (sc.rows.as_mut_ptr(), sc.rank.as_mut_ptr(), sc.lo);
    for (&j, t) in js.iter().zip(fj) {
        let k = (j as usize).wrapping_sub(lo);
        assert!(k < len);
        // SAFETY: k < the lengths of `rows` and `rank` (checked above), and
        // the lane r mod 4 of j's rows holds four f64 (as `Rows::add`).
        unsafe {
            let r = *rank.add(k);
            let p = (*rows.add(k)).0[r as usize % LANES].as_mut_ptr();
            _mm256_storeu_pd(
                p,
                _mm256_add_pd(_mm256_loadu_pd(p), _mm256_loadu_pd(t.as_ptr())),
            );
            *rank.add(k) = r + 1;
        }
    }
}

/// How many of the buffered pairs `..real` go to the scatter range (the
/// buffer is in ascending j: those with j < hi, after the pads).
#[inline(always)]
fn scatter_count(g: &Geom, pads: usize, real: usize, hi: usize) -> usize {
    if real <= pads || (g.j[pads] as usize) >= hi {
        return pads;
    }
    if (g.j[real - 1] as usize) < hi {
        return real;
    }
    let mut n = pads;
    while n < real && (g.j[n] as usize) < hi {
        n += 1;
    }
    n
}

/// Start the buffer of a run continuing sums that hold `rank` pairs: the
/// first `rank % LANES` slots are pads (their terms are set to zero), so
/// that the run's pairs land in the lanes they would in one pass over the
/// whole list.
#[inline(always)]
fn start_run(g: &mut Geom, i: usize, rank: u32) {
    let off = rank as usize % LANES;
    for k in 0..off {
        g.j[k] = i as u32;
        g.dx[k] = 0.0;
        g.dy[k] = 0.0;
        g.dz[k] = 0.0;
        g.r2[k] = 1.0;
        g.inv_h[k] = 1.0;
    }
    g.m = off;
    g.pads = off;
}

impl RateInputs<'_> {
    /// Pass A of the particles `lo..hi`, in order: `out(i, sums)` (None for
    /// an eroded particle). A plain gather over each list: the 10 sums of a
    /// pair would cost more to add to the neighbour than to evaluate again.
    pub fn block(
        &self,
        lo: usize,
        hi: usize,
        b: &mut RateBlock,
        out: impl FnMut(usize, Option<Rates>),
    ) {
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::have_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.block_avx2(lo, hi, b, out) };
        }
        self.block_any::<false>(lo, hi, b, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn block_avx2(
        &self,
        lo: usize,
        hi: usize,
        b: &mut RateBlock,
        out: impl FnMut(usize, Option<Rates>),
    ) {
        self.block_any::<true>(lo, hi, b, out)
    }

    #[inline(always)]
    fn block_any<const AVX: bool>(
        &self,
        lo: usize,
        hi: usize,
        b: &mut RateBlock,
        mut out: impl FnMut(usize, Option<Rates>),
    ) {
        for i in lo..hi {
            if !self.active[i] {
                out(i, None);
                continue;
            }
            let s = self.gather::<AVX>(i, b);
            let mut l = [[0.0; 3]; 3];
            for (a, row) in l.iter_mut().enumerate() {
                for (c, e) in row.iter_mut().enumerate() {
                    *e = s[3 * a + c].total();
                }
            }
            let rates = Rates {
                l,
                rho: self.mass[i] * self.kern.w(0.0, self.h[i]) + s[9].total(),
            };
            out(i, Some(rates));
        }
    }

    /// The lane sums of i over its list (the 9 of L row-major, then ρ).
    #[inline(always)]
    fn gather<const AVX: bool>(&self, i: usize, b: &mut RateBlock) -> [F4; 10] {
        let xi = self.x[i];
        let vi = self.v[i];
        let hi = self.h[i];
        let inv_hi = 1.0 / hi;
        let pi = self.primary[i];
        let uniform = self.uniform[i];
        let arrays = (self.x, self.h, self.primary);
        let mut lanes = [F4([0.0; LANES]); 10];
        b.g.m = 0;
        b.g.pads = 0;
        let mut rest = self.nl.of(i);
        while !rest.is_empty() {
            if b.g.m > CAP - SUB {
                self.flush::<AVX>(i, b, vi, &mut lanes, false);
            }
            let chunk = next_chunk(&mut rest, b.g.m);
            b.g.filter::<AVX>(chunk, uniform, arrays, xi, hi, inv_hi, pi);
        }
        self.flush::<AVX>(i, b, vi, &mut lanes, true);
        lanes
    }

    #[inline(always)]
    fn flush<const AVX: bool>(
        &self,
        i: usize,
        b: &mut RateBlock,
        vi: [f64; 3],
        lanes: &mut [F4; 10],
        last: bool,
    ) {
        let n = b.g.take(last);
        b.g.kernel_and_pad(&self.kern, n, i);
        // Pair by pair in lane groups, each group's terms added to the lanes
        // (pair k to lane k mod 4, as one pass over the list puts it).
        let g = &b.g;
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: AVX2 is on (`AVX`); j < n (see `at`).
            unsafe { rate_terms_avx2(g, n, self.v, self.mass, vi, lanes) };
            b.g.carry(n);
            return;
        }
        let mass: &[[f64; 1]] = self.mass_rows();
        let vi4 = [F4([vi[0]; LANES]), F4([vi[1]; LANES]), F4([vi[2]; LANES])];
        for k in (0..n.min(CAP)).step_by(LANES) {
            let j4 = g.j4(k);
            // SAFETY: j < n (see `at`); AVX2 is on with `AVX`.
            let (vj, [mj]) = unsafe { (gather::<AVX, 3>(self.v, j4), gather::<AVX, 1>(mass, j4)) };
            lanes[9] += mj * F4::load(&g.w, k);
            // m_j (v_j − v_i) ⊗ ∇W with ∇W = gf·d.
            let mg = mj * F4::load(&g.gf, k);
            let mdv = [
                mg * (vj[0] - vi4[0]),
                mg * (vj[1] - vi4[1]),
                mg * (vj[2] - vi4[2]),
            ];
            let d = [F4::load(&g.dx, k), F4::load(&g.dy, k), F4::load(&g.dz, k)];
            for (a, &mdva) in mdv.iter().enumerate() {
                for (c, &dc) in d.iter().enumerate() {
                    lanes[3 * a + c] += mdva * dc;
                }
            }
        }
        b.g.carry(n);
    }

    /// The masses as one-component rows (for `gather`).
    #[inline(always)]
    fn mass_rows(&self) -> &[[f64; 1]] {
        // SAFETY: [f64; 1] has the layout of f64.
        unsafe {
            std::slice::from_raw_parts(self.mass.as_ptr() as *const [f64; 1], self.mass.len())
        }
    }
}

/// Pass A's pair terms of the buffered lane groups `..n` added to the lanes
/// in AVX2 registers: the portable loop of `RateInputs::flush` written out
/// (the same operations in the same order, so the same bits).
///
/// # Safety
/// AVX2 is present; the buffered j are < `v.len()` = `mass.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn rate_terms_avx2(
    g: &Geom,
    n: usize,
    v: &[[f64; 3]],
    mass: &[f64],
    vi: [f64; 3],
    lanes: &mut [F4; 10],
) {
    use std::arch::x86_64::*;
    debug_assert!(mass.len() == v.len());
    let mut acc = [_mm256_setzero_pd(); 10];
    for (a, l) in acc.iter_mut().zip(lanes.iter()) {
        *a = _mm256_loadu_pd(l.0.as_ptr());
    }
    let mb = mass.as_ptr();
    let vi4 = [
        _mm256_set1_pd(vi[0]),
        _mm256_set1_pd(vi[1]),
        _mm256_set1_pd(vi[2]),
    ];
    let n = n.min(CAP) / LANES * LANES;
    let mut k = 0;
    while k < n {
        let js = g.j4(k).map(|j| j as usize);
        let vj = rows3_avx2(v.as_ptr(), js);
        let mj = col_avx2(mb, js);
        let w = _mm256_loadu_pd(g.w.as_ptr().add(k));
        let gf = _mm256_loadu_pd(g.gf.as_ptr().add(k));
        acc[9] = _mm256_add_pd(acc[9], _mm256_mul_pd(mj, w));
        let mg = _mm256_mul_pd(mj, gf);
        let d = [
            _mm256_loadu_pd(g.dx.as_ptr().add(k)),
            _mm256_loadu_pd(g.dy.as_ptr().add(k)),
            _mm256_loadu_pd(g.dz.as_ptr().add(k)),
        ];
        for a in 0..3 {
            let mdv = _mm256_mul_pd(mg, _mm256_sub_pd(vj[a], vi4[a]));
            for c in 0..3 {
                acc[3 * a + c] = _mm256_add_pd(acc[3 * a + c], _mm256_mul_pd(mdv, d[c]));
            }
        }
        k += LANES;
    }
    for (a, l) in acc.iter().zip(lanes.iter_mut()) {
        _mm256_storeu_pd(l.0.as_mut_ptr(), *a);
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
    /// (1 − ν²)/E per material, and each particle's material.
    pub compl: &'a [f64],
    pub mat: &'a [u32],
    pub dx0: &'a [f64],
    pub c: &'a [f64],
    pub bal: &'a [f64],
    /// σ/ρ².
    pub sr: &'a [Sym6],
    /// Artificial stress R/ρ².
    pub rart: &'a [Sym6],
    pub art_on: &'a [bool],
    /// Some particle has R ≠ 0 (else no pair has an artificial stress).
    pub art_any: bool,
    pub active: &'a [bool],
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
    /// The same terms of the neighbour j, one row per pair.
    fj: [[f64; 4]; CAP],
    /// Running sums of the particles of the block: lanes, pair counts and
    /// the list-order sums.
    rows: Vec<Rows<4>>,
    rank: Vec<u32>,
    seq: Vec<Seq>,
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
            fj: [[0.0; 4]; CAP],
            rows: Vec::new(),
            rank: Vec::new(),
            seq: Vec::new(),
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
    /// Its index.
    i: usize,
    v: [f64; 3],
    h: f64,
    rho: f64,
    c: f64,
    bal: f64,
    sr: Sym6,
    ra: Sym6,
    art: bool,
    /// May a pair of i have R_i + R_j ≠ 0 (else its artificial stress is
    /// skipped, as every pair's term would be)?
    art_near: bool,
    dx0: f64,
    /// 1/W(Δp, h_i) of the artificial stress (0 without `art_near`).
    inv_w_dp: f64,
    uniform: bool,
    m: f64,
}

/// Running sums of pass B of one particle: the SPH momentum and heat in
/// lanes (its next pair goes to lane `rank % LANES`), the rest in list order.
#[derive(Clone, Copy)]
struct ForceSums {
    /// The SPH acceleration (3) and heat.
    acc: Rows<4>,
    seq: Seq,
    /// SPH pairs so far.
    rank: u32,
}

impl ForceSums {
    const ZERO: ForceSums = ForceSums {
        acc: Rows::ZERO,
        seq: Seq::ZERO,
        rank: 0,
    };
}

/// The sums of pass B added pair by pair in list order.
#[derive(Clone, Copy)]
pub(crate) struct Seq {
    art: [f64; 3],
    con: [f64; 3],
    xsph: [f64; 3],
    k_sum: f64,
    /// Contacts so far.
    contacts: u32,
}

impl Seq {
    const ZERO: Seq = Seq {
        art: [0.0; 3],
        con: [0.0; 3],
        xsph: [0.0; 3],
        k_sum: 0.0,
        contacts: 0,
    };
}

/// Out-of-plane extent that turns a 1D/2D particle mass into a 3D one for
/// contacts (1 in 3D).
#[inline]
pub(crate) fn thickness(spacing: f64, dim: usize) -> f64 {
    match dim {
        1 => spacing * spacing,
        2 => spacing,
        _ => 1.0,
    }
}

impl ForceInputs<'_> {
    /// Pass B of the particles `lo..hi`, in order: `out(i, result)` (None
    /// for an eroded particle). Pairs inside the block are evaluated once,
    /// as in [`RateInputs::block`]; every sum gets its terms in the order
    /// and lanes of one pass over the particle's list.
    pub fn block(
        &self,
        lo: usize,
        hi: usize,
        b: &mut ForceBlock,
        out: impl FnMut(usize, Option<ForceOut>),
    ) {
        #[cfg(target_arch = "x86_64")]
        if crate::lanes::have_avx2() {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.block_avx2(lo, hi, b, out) };
        }
        self.block_any::<false>(lo, hi, b, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn block_avx2(
        &self,
        lo: usize,
        hi: usize,
        b: &mut ForceBlock,
        out: impl FnMut(usize, Option<ForceOut>),
    ) {
        self.block_any::<true>(lo, hi, b, out)
    }

    #[inline(always)]
    fn block_any<const AVX: bool>(
        &self,
        lo: usize,
        hi: usize,
        b: &mut ForceBlock,
        mut out: impl FnMut(usize, Option<ForceOut>),
    ) {
        let len = hi - lo;
        let (mut rows, mut rank, mut seq) = (
            std::mem::take(&mut b.rows),
            std::mem::take(&mut b.rank),
            std::mem::take(&mut b.seq),
        );
        // Sized only: every entry is started below before its first use.
        rows.resize(len, Rows::ZERO);
        rank.resize(len, 0);
        seq.resize(len, Seq::ZERO);
        // The sweep: i's upper neighbours, the block's ones for both sides.
        // The sums of i and of its neighbours in the block are started (with
        // the pairs below the block, from their own side) just before their
        // first use: at the block's start they would have left the cache
        // again before most are used.
        let mut started = 0;
        for i in lo..hi {
            // The lists the sweep and the starts will read next.
            self.nl.prefetch(i + LIST_AHEAD);
            self.nl.prefetch(lo + started + LIST_AHEAD);
            let last = self.nl.upper_of(i).last().map_or(i, |&j| j as usize);
            let upto = last.clamp(i, hi - 1) + 1 - lo;
            while started < upto {
                let s = self.below_block::<AVX>(lo + started, lo, b);
                rows[started] = s.acc;
                rank[started] = s.rank;
                seq[started] = s.seq;
                started += 1;
            }
            if !self.active[i] {
                out(i, None);
                continue;
            }
            let own = self.own(i);
            let k = i - lo;
            let mut s = ForceSums {
                acc: rows[k],
                seq: seq[k],
                rank: rank[k],
            };
            if !own.uniform {
                // Contacts with the block's lower particles (their SPH
                // pairs came from those particles).
                let list = self.nl.of(i);
                let lower = &list[..list.len() - self.nl.upper_of(i).len()];
                for &j in lower.iter().filter(|&&j| (j as usize) >= lo) {
                    self.contact_pair(i, j as usize, &mut s.seq);
                }
            }
            let mut sc = Scatter {
                rows: &mut rows,
                rank: &mut rank,
                seq: &mut seq,
                lo,
                hi,
            };
            self.run::<AVX>(i, &own, self.nl.upper_of(i), &mut s, b, &mut sc);
            out(i, Some(self.finish(i, &own, &s)));
        }
        (b.rows, b.rank, b.seq) = (rows, rank, seq);
    }

    /// The sums of particle i (in the block from `lo`) over its neighbours
    /// below the block, from its side.
    #[inline(always)]
    fn below_block<const AVX: bool>(&self, i: usize, lo: usize, b: &mut ForceBlock) -> ForceSums {
        let mut s = ForceSums::ZERO;
        let list = self.nl.of(i);
        let n_below = list.iter().take_while(|&&j| (j as usize) < lo).count();
        if n_below > 0 {
            let own = self.own(i);
            let mut none = Scatter {
                rows: &mut [],
                rank: &mut [],
                seq: &mut [],
                lo,
                hi: 0,
            };
            self.run::<AVX>(i, &own, &list[..n_below], &mut s, b, &mut none);
        }
        s
    }

    /// (1 − ν²)/E of particle i's material.
    #[inline(always)]
    fn compliance(&self, i: usize) -> f64 {
        self.compl[self.mat[i] as usize]
    }

    /// Particle i's own values.
    #[inline(always)]
    fn own(&self, i: usize) -> Own {
        let hi = self.h[i];
        let art_near = self.use_art && self.art_any;
        Own {
            i,
            v: self.v[i],
            h: hi,
            rho: self.rho[i],
            c: self.c[i],
            bal: self.bal[i],
            sr: self.sr[i],
            ra: self.rart[i],
            art: self.art_on[i],
            art_near,
            dx0: self.dx0[i],
            inv_w_dp: if art_near {
                1.0 / self.kern.w(self.dx0[i], hi)
            } else {
                0.0
            },
            uniform: self.uniform[i],
            m: self.mass[i],
        }
    }

    /// Hertz/DMT contact of i with j if j is of another primary and they
    /// touch.
    #[inline(always)]
    fn contact_pair(&self, i: usize, j: usize, s: &mut Seq) {
        let (x, v, primary, radius) = (self.x, self.v, self.primary, self.radius);
        let (mass, dx0, dim) = (self.mass, self.dx0, self.dim);
        // SAFETY: j < n (see `at`).
        let (xj, pj) = unsafe { (at(x, j), at(primary, j)) };
        if pj == primary[i] {
            return;
        }
        let xi = x[i];
        let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let rs = radius[i] + radius[j];
        if r2 >= rs * rs {
            return;
        }
        let (vi, mi) = (v[i], mass[i]);
        // SAFETY: j < n (see `at`).
        let (vj, mj) = unsafe { (at(v, j), at(mass, j)) };
        let vij = [vi[0] - vj[0], vi[1] - vj[1], vi[2] - vj[2]];
        s.contacts += 1;
        let r = r2.sqrt();
        let delta = rs - r;
        let inv_r = 1.0 / r;
        let n = [d[0] * inv_r, d[1] * inv_r, d[2] * inv_r];
        let r_eff = radius[i] * radius[j] / rs;
        let e_eff = 1.0 / (self.compliance(i) + self.compliance(j));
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

    /// Add the pairs of i with the list entries `entries` to its sums `s`
    /// (SPH pairs with neighbours in the scatter range also to theirs;
    /// contacts only to i's).
    #[inline(always)]
    fn run<const AVX: bool>(
        &self,
        i: usize,
        own: &Own,
        entries: &[u32],
        s: &mut ForceSums,
        b: &mut ForceBlock,
        sc: &mut Scatter,
    ) {
        if entries.is_empty() {
            return;
        }
        let (x, h, primary) = (self.x, self.h, self.primary);
        let xi = x[i];
        let hi = own.h;
        let inv_hi = 1.0 / hi;
        let pi = primary[i];
        start_run(&mut b.g, i, s.rank);
        let mut lanes = s.acc.to_lanes();
        let mut kept = 0;
        let mut rest = entries;
        while !rest.is_empty() {
            if b.g.m > CAP - SUB {
                self.flush::<AVX>(b, own, (s, &mut lanes), sc, false);
            }
            let chunk = next_chunk(&mut rest, b.g.m);
            let m0 = b.g.m;
            if own.uniform {
                // All of the same primary: SPH pairs only.
                b.g.filter::<AVX>(chunk, true, (x, h, primary), xi, hi, inv_hi, pi);
            } else {
                for &j in chunk {
                    let j = j as usize;
                    // SAFETY: j < n (see `at`).
                    let (xj, pj) = unsafe { (at(x, j), at(primary, j)) };
                    if pj != pi {
                        self.contact_pair(i, j, &mut s.seq);
                        continue;
                    }
                    let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
                    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                    // Pairs beyond the support (W = ∇W = 0: every SPH term
                    // vanishes) are dropped without a branch.
                    // SAFETY: j < n (see `at`).
                    let hj = unsafe { at(h, j) };
                    let hij = 0.5 * (hi + hj);
                    let inside = r2 < 4.0 * hij * hij;
                    let inv_h = if hj == hi { inv_hi } else { 1.0 / hij };
                    b.g.push(inside, j, d, r2, inv_h);
                }
            }
            kept += b.g.m - m0;
        }
        self.flush::<AVX>(b, own, (s, &mut lanes), sc, true);
        s.acc = Rows::from_lanes(&lanes);
        s.rank += kept as u32;
    }

    /// Walls, dt and the totals of particle i from its complete sums.
    #[inline(always)]
    fn finish(&self, i: usize, own: &Own, s: &ForceSums) -> ForceOut {
        let (dx0, dim, mi) = (self.dx0, self.dim, own.m);
        let (xi, vi, hi) = (self.x[i], own.v, own.h);
        let (mut k_sum, q) = (s.seq.k_sum, &s.seq);
        let mut wall = [0.0f64; 3];
        if !self.surfaces.is_empty() {
            let t = thickness(dx0[i], dim);
            let probe = Probe {
                x: xi,
                v: vi,
                radius: self.radius[i],
                mass: mi * t,
                compliance: self.compliance(i),
            };
            for surf in self.surfaces {
                if let Some((f, k)) = surf.contact(&self.law, &probe) {
                    wall[0] += f[0] / (mi * t);
                    wall[1] += f[1] / (mi * t);
                    wall[2] += f[2] / (mi * t);
                    k_sum += k / t;
                }
            }
        }
        let speed = (vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2]).sqrt();
        let mut dt = self.cfl * hi / (own.c + speed);
        if k_sum > 0.0 {
            dt = dt.min(self.cfl / (k_sum / mi).sqrt());
        }
        let eps = self.xsph_eps;
        let acc = [s.acc.total(0), s.acc.total(1), s.acc.total(2)];
        ForceOut {
            a: [
                acc[0] + q.art[0] + q.con[0] + wall[0],
                acc[1] + q.art[1] + q.con[1] + wall[1],
                acc[2] + q.art[2] + q.con[2] + wall[2],
            ],
            art: q.art,
            con: q.con,
            wall,
            heat: s.acc.total(3),
            xsph: [eps * q.xsph[0], eps * q.xsph[1], eps * q.xsph[2]],
            dt,
            pairs: s.rank as u64 + q.contacts as u64,
        }
    }

    /// The SPH terms of the buffered pairs:
    /// m_j (σ_i/ρ_i² + σ_j/ρ_j² − Π_ij I)·∇W and the viscous heat, then the
    /// artificial stress and XSPH where they apply; for neighbours in the
    /// scatter range the same terms of j (m_i for m_j, −∇W for ∇W: every
    /// sign flip is exact).
    #[inline(always)]
    fn flush<const AVX: bool>(
        &self,
        b: &mut ForceBlock,
        own: &Own,
        (s, lanes): (&mut ForceSums, &mut [F4; 4]),
        sc: &mut Scatter,
        last: bool,
    ) {
        let n = b.g.take(last);
        let real = b.g.m.min(n);
        let pads = b.g.pads.min(n);
        b.g.kernel_and_pad(&self.kern, n, own.i);
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: AVX2 is on (`AVX`); j < n (see `at`).
            unsafe { self.terms_avx2(b, own, n, lanes) };
        } else {
            self.terms_any(b, own, n, pads, real, lanes);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.terms_any(b, own, n, pads, real, lanes);
        // The neighbours' terms, each into its next lane.
        let n_sc = scatter_count(&b.g, pads, real, sc.hi).min(CAP);
        let (js, fj) = (&b.g.j[pads.min(n_sc)..n_sc], &b.fj[pads.min(n_sc)..n_sc]);
        #[cfg(target_arch = "x86_64")]
        if AVX {
            // SAFETY: AVX2 is on (`AVX`).
            unsafe { scatter_avx2(sc, js, fj) };
        } else {
            for (&j, t) in js.iter().zip(fj) {
                sc.add(j, t);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        for (&j, t) in js.iter().zip(fj) {
            sc.add(j, t);
        }
        if own.art_near {
            #[cfg(target_arch = "x86_64")]
            if AVX && self.n_art == 4.0 {
                // SAFETY: AVX2 is on (`AVX`); j < n (see `at`).
                unsafe { self.artificial_avx2(b, own, s, sc, pads, real, n_sc) };
            } else {
                self.artificial(b, own, s, sc, pads, real, n_sc);
            }
            #[cfg(not(target_arch = "x86_64"))]
            self.artificial(b, own, s, sc, pads, real, n_sc);
        }
        if self.xsph_eps != 0.0 {
            let (vi, mi) = (own.v, own.m);
            for k in pads..real {
                let j = b.g.j[k] as usize;
                // SAFETY: j < n (see `at`).
                let (vj, rhoj, mj) = unsafe { (at(self.v, j), at(self.rho, j), at(self.mass, j)) };
                let rho_bar = 0.5 * (own.rho + rhoj);
                let w = b.g.w[k];
                let f = mj / rho_bar * w;
                s.seq.xsph[0] -= f * (vi[0] - vj[0]);
                s.seq.xsph[1] -= f * (vi[1] - vj[1]);
                s.seq.xsph[2] -= f * (vi[2] - vj[2]);
                if k < n_sc {
                    let t = &mut sc.seq[sc.at(b.g.j[k])];
                    let fj = mi / rho_bar * w;
                    t.xsph[0] -= fj * (vj[0] - vi[0]);
                    t.xsph[1] -= fj * (vj[1] - vi[1]);
                    t.xsph[2] -= fj * (vj[2] - vi[2]);
                }
            }
        }
        b.g.carry(n);
    }

    /// The SPH pair terms of the buffered lane groups `..n` (portable): the
    /// neighbours' data gathered into lanes, the terms of i summed into
    /// `lanes`, those of j left in `b.fj` (and m_j, h_j in `b.m`, `b.h`).
    #[inline(always)]
    fn terms_any(
        &self,
        b: &mut ForceBlock,
        own: &Own,
        n: usize,
        pads: usize,
        real: usize,
        lanes: &mut [F4; 4],
    ) {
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
        let mi = own.m;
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
            // j's: m_i gf t·(−d), and the heat with m_i.
            let mgj = mi * g.gf[k];
            b.fj[k] = [
                -(mgj * f[0]),
                -(mgj * f[1]),
                -(mgj * f[2]),
                0.5 * pi_ij * mgj * vr,
            ];
        }
        for f in b.f.iter_mut() {
            f[..pads].fill(0.0);
        }
        // ... then summed in lanes.
        lane_sums::<false, 4, CAP>(&b.f, n, lanes);
    }

    /// As [`terms_any`](Self::terms_any) in AVX2 registers, a lane group at
    /// a time (the same operations in the same order, so the same bits; the
    /// pads' terms are zeros as there).
    ///
    /// # Safety
    /// AVX2 is present; the buffered j are < n (see `at`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn terms_avx2(&self, b: &mut ForceBlock, own: &Own, n: usize, lanes: &mut [F4; 4]) {
        use std::arch::x86_64::*;
        let set = _mm256_set1_pd;
        let (add, sub, mul, div) = (
            |a, b| _mm256_add_pd(a, b),
            |a, b| _mm256_sub_pd(a, b),
            |a, b| _mm256_mul_pd(a, b),
            |a, b| _mm256_div_pd(a, b),
        );
        let mut acc = [_mm256_setzero_pd(); 4];
        for (a, l) in acc.iter_mut().zip(lanes.iter()) {
            *a = _mm256_loadu_pd(l.0.as_ptr());
        }
        let (mb, rb, cb, bb, hb) = (
            self.mass.as_ptr(),
            self.rho.as_ptr(),
            self.c.as_ptr(),
            self.bal.as_ptr(),
            self.h.as_ptr(),
        );
        let vi = [set(own.v[0]), set(own.v[1]), set(own.v[2])];
        let sri = own.sr.map(|e| set(e));
        let (hi, rhoi, ci, bali, mi) = (
            set(own.h),
            set(own.rho),
            set(own.c),
            set(own.bal),
            set(own.m),
        );
        let (half, zero, c001) = (set(0.5), _mm256_setzero_pd(), set(0.01));
        let (m_alpha, beta) = (set(-self.alpha), set(self.beta));
        let g = &b.g;
        let n = n.min(CAP) / LANES * LANES;
        let mut k = 0;
        while k < n {
            let js = g.j4(k).map(|j| j as usize);
            let gat = |p: *const f64| col_avx2(p, js);
            let vj = rows3_avx2(self.v.as_ptr(), js);
            let vij = [sub(vi[0], vj[0]), sub(vi[1], vj[1]), sub(vi[2], vj[2])];
            let mj = gat(mb);
            let hj = if own.uniform { hi } else { gat(hb) };
            _mm256_storeu_pd(b.m.as_mut_ptr().add(k), mj);
            _mm256_storeu_pd(b.h.as_mut_ptr().add(k), hj);
            let d = [
                _mm256_loadu_pd(g.dx.as_ptr().add(k)),
                _mm256_loadu_pd(g.dy.as_ptr().add(k)),
                _mm256_loadu_pd(g.dz.as_ptr().add(k)),
            ];
            let hij = mul(half, add(hi, hj));
            let vr = add(add(mul(vij[0], d[0]), mul(vij[1], d[1])), mul(vij[2], d[2]));
            let rho_bar = mul(half, add(rhoi, gat(rb)));
            // vr.min(0.0): minpd gives its second operand for a NaN, as f64::min.
            let mu_num = mul(hij, _mm256_min_pd(vr, zero));
            let den = add(
                _mm256_loadu_pd(g.r2.as_ptr().add(k)),
                mul(mul(c001, hij), hij),
            );
            let visc = add(
                mul(mul(mul(m_alpha, half), add(ci, gat(cb))), den),
                mul(beta, mu_num),
            );
            let pi_ij = div(
                mul(mul(mul(half, add(bali, gat(bb))), mu_num), visc),
                mul(mul(den, den), rho_bar),
            );
            let srj = rows6_avx2(self.sr.as_ptr(), js);
            let sj = |e: usize| add(sri[e], srj[e]);
            let t = [
                sub(sj(0), pi_ij),
                sub(sj(1), pi_ij),
                sub(sj(2), pi_ij),
                sj(3),
                sj(4),
                sj(5),
            ];
            let gf = _mm256_loadu_pd(g.gf.as_ptr().add(k));
            let mg = mul(mj, gf);
            let f = [
                add(add(mul(t[0], d[0]), mul(t[3], d[1])), mul(t[5], d[2])),
                add(add(mul(t[3], d[0]), mul(t[1], d[1])), mul(t[4], d[2])),
                add(add(mul(t[5], d[0]), mul(t[4], d[1])), mul(t[2], d[2])),
            ];
            let hp = mul(half, pi_ij);
            acc[0] = add(acc[0], mul(mg, f[0]));
            acc[1] = add(acc[1], mul(mg, f[1]));
            acc[2] = add(acc[2], mul(mg, f[2]));
            acc[3] = add(acc[3], mul(mul(hp, mg), vr));
            let mgj = mul(mi, gf);
            let neg = |v: __m256d| _mm256_xor_pd(v, set(-0.0));
            // j's terms, transposed to one row of 4 per pair.
            let (a, bb, c, dd) = (
                neg(mul(mgj, f[0])),
                neg(mul(mgj, f[1])),
                neg(mul(mgj, f[2])),
                mul(mul(hp, mgj), vr),
            );
            let fj = b.fj.as_mut_ptr().add(k) as *mut f64;
            for (l, row) in transpose4([a, bb, c, dd]).into_iter().enumerate() {
                _mm256_storeu_pd(fj.add(4 * l), row);
            }
            k += LANES;
        }
        for (a, l) in acc.iter().zip(lanes.iter_mut()) {
            _mm256_storeu_pd(l.0.as_mut_ptr(), *a);
        }
    }

    /// As [`artificial`](Self::artificial) for n = 4, the pair terms a lane
    /// group at a time in AVX2 registers (the same operations in the same
    /// order), then added to the sums pair by pair in list order as there.
    /// Groups without a pair of nonzero R are skipped, as pairs are there;
    /// pairs of another spacing or h take the scalar f.
    ///
    /// # Safety
    /// AVX2 is present; the buffered j are < n (see `at`).
    #[allow(clippy::too_many_arguments)]
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn artificial_avx2(
        &self,
        b: &ForceBlock,
        own: &Own,
        s: &mut ForceSums,
        sc: &mut Scatter,
        pads: usize,
        real: usize,
        n_sc: usize,
    ) {
        use std::arch::x86_64::*;
        let set = _mm256_set1_pd;
        let (add, mul) = (|a, b| _mm256_add_pd(a, b), |a, b| _mm256_mul_pd(a, b));
        let g = &b.g;
        let real = real.min(CAP);
        let rai = own.ra.map(|e| set(e));
        let (zero, dx0i, hi, inv_w) = (
            _mm256_setzero_pd(),
            set(own.dx0),
            set(own.h),
            set(own.inv_w_dp),
        );
        let mi = set(own.m);
        let db = self.dx0.as_ptr();
        let mut k0 = pads / LANES * LANES;
        while k0 < real {
            let js = g.j4(k0);
            let any = own.art || js.iter().any(|&j| at(self.art_on, j as usize));
            if !any {
                k0 += LANES;
                continue;
            }
            let ju = js.map(|j| j as usize);
            let raj = rows6_avx2(self.rart.as_ptr(), ju);
            let mut rs = [zero; 6];
            let mut nz = _mm256_setzero_pd();
            for (e, r) in rs.iter_mut().enumerate() {
                *r = add(rai[e], raj[e]);
                nz = _mm256_or_pd(nz, _mm256_cmp_pd::<_CMP_NEQ_UQ>(*r, zero));
            }
            // Pairs in pads..real with R_i + R_j not all zero.
            let in_range = |l: usize| k0 + l >= pads && k0 + l < real;
            let nzm = _mm256_movemask_pd(nz) as usize;
            let live: [bool; LANES] = std::array::from_fn(|l| nzm & (1 << l) != 0 && in_range(l));
            if !live.iter().any(|&v| v) {
                k0 += LANES;
                continue;
            }
            let hj = _mm256_loadu_pd(b.h.as_ptr().add(k0));
            let dx0j = col_avx2(db, ju);
            let same = _mm256_and_pd(
                _mm256_cmp_pd::<_CMP_EQ_OQ>(dx0j, dx0i),
                _mm256_cmp_pd::<_CMP_EQ_OQ>(hj, hi),
            );
            let samem = _mm256_movemask_pd(same) as usize;
            let mut fr = [0.0f64; LANES];
            _mm256_storeu_pd(
                fr.as_mut_ptr(),
                mul(_mm256_loadu_pd(g.w.as_ptr().add(k0)), inv_w),
            );
            let mut dx0s = [0.0f64; LANES];
            _mm256_storeu_pd(dx0s.as_mut_ptr(), dx0j);
            for (l, f) in fr.iter_mut().enumerate() {
                if live[l] && samem & (1 << l) == 0 {
                    let (k, inv_h) = (k0 + l, g.inv_h[k0 + l]);
                    let dp = 0.5 * (own.dx0 + dx0s[l]);
                    *f =
                        CubicSpline::shape(g.r2[k].sqrt() * inv_h) / CubicSpline::shape(dp * inv_h);
                }
            }
            let fr = _mm256_loadu_pd(fr.as_ptr());
            let f2 = mul(fr, fr);
            let fnn = mul(f2, f2);
            let d = [
                _mm256_loadu_pd(g.dx.as_ptr().add(k0)),
                _mm256_loadu_pd(g.dy.as_ptr().add(k0)),
                _mm256_loadu_pd(g.dz.as_ptr().add(k0)),
            ];
            let fa = [
                add(add(mul(rs[0], d[0]), mul(rs[3], d[1])), mul(rs[5], d[2])),
                add(add(mul(rs[3], d[0]), mul(rs[1], d[1])), mul(rs[4], d[2])),
                add(add(mul(rs[5], d[0]), mul(rs[4], d[1])), mul(rs[2], d[2])),
            ];
            let gf = _mm256_loadu_pd(g.gf.as_ptr().add(k0));
            let sc_i = mul(mul(_mm256_loadu_pd(b.m.as_ptr().add(k0)), gf), fnn);
            let sc_j = mul(mul(mi, gf), fnn);
            let neg = set(-0.0);
            let (mut ti, mut tj) = ([[0.0f64; LANES]; 3], [[0.0f64; LANES]; 3]);
            for c in 0..3 {
                _mm256_storeu_pd(ti[c].as_mut_ptr(), mul(sc_i, fa[c]));
                _mm256_storeu_pd(tj[c].as_mut_ptr(), _mm256_xor_pd(mul(sc_j, fa[c]), neg));
            }
            for l in 0..LANES {
                if !live[l] {
                    continue;
                }
                for (a, t) in s.seq.art.iter_mut().zip(&ti) {
                    *a += t[l];
                }
                if k0 + l < n_sc {
                    let t = &mut sc.seq[sc.at(js[l])];
                    for (a, tjc) in t.art.iter_mut().zip(&tj) {
                        *a += tjc[l];
                    }
                }
            }
            k0 += LANES;
        }
    }

    /// Gray–Monaghan–Swift artificial stress m_j f^n (R_i + R_j)·∇W of the
    /// buffered pairs `pads..real` where R_i or R_j is not zero (in list
    /// order: few pairs have it), and of j for those below `n_sc`.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn artificial(
        &self,
        b: &ForceBlock,
        own: &Own,
        s: &mut ForceSums,
        sc: &mut Scatter,
        pads: usize,
        real: usize,
        n_sc: usize,
    ) {
        let rai = own.ra;
        for k in pads..real.min(CAP) {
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
            let gf = b.g.gf[k];
            let sc_i = b.m[k] * gf * fnn;
            s.seq.art[0] += sc_i * fa[0];
            s.seq.art[1] += sc_i * fa[1];
            s.seq.art[2] += sc_i * fa[2];
            if k < n_sc {
                let t = &mut sc.seq[sc.at(j as u32)];
                let sc_j = own.m * gf * fnn;
                t.art[0] += -(sc_j * fa[0]);
                t.art[1] += -(sc_j * fa[1]);
                t.art[2] += -(sc_j * fa[2]);
            }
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
