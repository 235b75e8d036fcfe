//! Verlet neighbour lists from a hashed uniform cell grid.
//!
//! Cells have edge `r_list = cutoff + skin`. Particles are counting-sorted by
//! hash bucket (stable, so the order inside a bucket is by particle index).
//! Each particle's list is filled by scanning the 3^d surrounding cells in a
//! fixed order, so the lists do not depend on the number of threads. Hash
//! collisions only add candidates that the distance test rejects; buckets
//! reached twice from one particle are scanned once.
//!
//! Each list is sorted by neighbour index, so a sum over the pairs inside
//! the support visits them in the same order whenever the list was built:
//! a restored run rebuilds its lists and continues bitwise identically.
//!
//! The list is reused until some particle has moved more than skin/2 since
//! the build (or the cutoff has grown by more than the remaining skin).

use rayon::prelude::*;

/// The reach of particle i (see [`NeighbourList::build_active_by`]).
pub type Reach<'a> = &'a (dyn Fn(usize) -> f64 + Sync);

/// Particles per parallel work unit when building lists (and per segment).
const CHUNK: usize = 512;

thread_local! {
    /// A chunk's lists and one particle's candidates while building (kept
    /// between builds: the lists are copied into the chunk's segment).
    static BUILD_SCRATCH: std::cell::RefCell<(Vec<u32>, Vec<u32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    /// The lists of the particles of chunk c (`CHUNK` consecutive
    /// particles), one after the other: each chunk's lists are allocated
    /// where they are built (within 1/8 of their size, see
    /// `store_segment`), and rewritten in place at a rebuild.
    seg: Vec<Vec<u32>>,
    /// Offsets into the chunk's segment, `CHUNK + 1` per chunk: the
    /// neighbours of i (in chunk c) are `seg[c][start[i + c]..start[i + c + 1]]`.
    start: Vec<u32>,
    /// Per particle: where its neighbours above it begin in its segment.
    upper: Vec<u32>,
    /// Particles.
    n: usize,
    /// List entries.
    total: usize,
    /// Cutoff the list was built for (without skin).
    pub cutoff: f64,
    pub skin: f64,
    /// Positions at build time relative to `x_ref`, rounded to f32 (the
    /// displacement test allows for the rounding, `x_err`).
    x_build: Vec<[f32; 3]>,
    x_ref: [f64; 3],
    x_err: f64,
    /// Per-particle reach at build time (empty: uniform cutoff, or one
    /// reach for all in `reach_one`), and how many particles had one.
    reach_build: Vec<f64>,
    reach_one: Option<f64>,
    reach_n: usize,
    pub builds: u64,
    /// Rebuild checks since the build, and the mean displacements of the
    /// last two (they predict the next one's centre).
    checks: u32,
    mean_hist: [[f64; 3]; 2],
}

/// Particles per part of the displacement sums (fixed, so the sums do not
/// depend on the thread count).
const SUM_PART: usize = 4096;

#[inline]
fn cell_of(x: &[f64; 3], inv: f64) -> [i64; 3] {
    [
        (x[0] * inv).floor() as i64,
        (x[1] * inv).floor() as i64,
        (x[2] * inv).floor() as i64,
    ]
}

/// Bucket of cell c among `mask + 1` (a power of two) buckets.
#[inline]
fn bucket(c: [i64; 3], mask: usize) -> usize {
    let h = (c[0].wrapping_mul(73_856_093))
        ^ (c[1].wrapping_mul(19_349_663))
        ^ (c[2].wrapping_mul(83_492_791));
    h as usize & mask
}

/// Write the candidates `js` (positions `xb`) of particle i closer than
/// √lim2(k) into `out`, kept without a branch; returns how many.
#[inline(always)]
fn scan(
    out: &mut [u32],
    js: &[u32],
    xb: [&[f64]; 3],
    xi: [f64; 3],
    i: usize,
    lim2: impl Fn(usize) -> f64,
) -> usize {
    let mut t = 0;
    let n = js.len().min(xb[0].len()).min(xb[1].len()).min(xb[2].len());
    for (k, &j) in js[..n].iter().enumerate() {
        let d = [xi[0] - xb[0][k], xi[1] - xb[1][k], xi[2] - xb[2][k]];
        let keep = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < lim2(k)) & (j as usize != i);
        // t <= k < out.len(): always a slot.
        if let Some(slot) = out.get_mut(t) {
            *slot = j;
        }
        t += keep as usize;
    }
    t
}

/// As [`scan`] with one limit, four candidates at a time: r² in lanes (the
/// scalar operations in the scalar order, without FMA, so the same test),
/// the kept indices moved to the front of each group by a permute table.
///
/// # Safety
/// AVX2 is present.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scan_avx2(
    out: &mut [u32],
    js: &[u32],
    xb: [&[f64]; 3],
    xi: [f64; 3],
    i: usize,
    lim2: f64,
) -> usize {
    use crate::pairs::{KEEP32, KEEP_N};
    use std::arch::x86_64::*;
    let n = js.len().min(xb[0].len()).min(xb[1].len()).min(xb[2].len());
    // Every group's four-lane store at t <= k lands inside `out`.
    assert!(out.len() >= n);
    let (xi0, xi1, xi2) = (
        _mm256_set1_pd(xi[0]),
        _mm256_set1_pd(xi[1]),
        _mm256_set1_pd(xi[2]),
    );
    // i < u32::MAX (see `build_active`): as i32 it has j's bits.
    let (lim, me) = (_mm256_set1_pd(lim2), _mm_set1_epi32(i as u32 as i32));
    let mut t = 0;
    let mut k = 0;
    while k + 4 <= n {
        // SAFETY: k + 4 <= n, so the four loads from each of xb[..] and js
        // are in bounds, and the store at t <= k writes out[t..t + 4], inside
        // `out` (its length is at least n).
        unsafe {
            let d0 = _mm256_sub_pd(xi0, _mm256_loadu_pd(xb[0].as_ptr().add(k)));
            let d1 = _mm256_sub_pd(xi1, _mm256_loadu_pd(xb[1].as_ptr().add(k)));
            let d2 = _mm256_sub_pd(xi2, _mm256_loadu_pd(xb[2].as_ptr().add(k)));
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)),
                _mm256_mul_pd(d2, d2),
            );
            let jv = _mm_loadu_si128(js.as_ptr().add(k) as *const __m128i);
            let near = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LT_OQ>(r2, lim)) as usize;
            let other = !(_mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(jv, me))) as usize);
            let keep = near & other & 15;
            let p32 = _mm256_loadu_si256(KEEP32[keep].as_ptr() as *const __m256i);
            let jf = _mm256_permutevar8x32_epi32(_mm256_castsi128_si256(jv), p32);
            _mm_storeu_si128(
                out.as_mut_ptr().add(t) as *mut __m128i,
                _mm256_castsi256_si128(jf),
            );
            t += KEEP_N[keep] as usize;
        }
        k += 4;
    }
    let rest = [&xb[0][k..n], &xb[1][k..n], &xb[2][k..n]];
    t + scan(&mut out[t..], &js[k..n], rest, xi, i, |_| lim2)
}

/// Copy a chunk's lists into its segment, reusing the segment's buffer
/// unless it is too small or more than an eighth too large (so a segment
/// stays within 1/8 of its lists' size).
fn store_segment(seg: &mut Vec<u32>, list: &[u32]) {
    let cap = seg.capacity();
    if cap < list.len() || cap - list.len() > list.len() / 8 {
        *seg = list.to_vec();
    } else {
        seg.clear();
        seg.extend_from_slice(list);
    }
}

impl NeighbourList {
    /// The neighbours of i, ascending.
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        let c = i / CHUNK;
        &self.seg[c][self.start[i + c] as usize..self.start[i + c + 1] as usize]
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn heap_bytes(&self) -> usize {
        self.heap_breakdown().iter().map(|(_, b)| b).sum()
    }

    /// Heap bytes of the lists' buffers (capacity × element size): the
    /// entries, the offsets (list starts and upper halves), the positions
    /// and reaches kept from the build.
    pub fn heap_breakdown(&self) -> [(&'static str, usize); 4] {
        use std::mem::size_of;
        let entries = self.seg.iter().map(|s| s.capacity()).sum::<usize>() * size_of::<u32>()
            + self.seg.capacity() * size_of::<Vec<u32>>();
        [
            ("neighbour list entries", entries),
            (
                "neighbour list offsets",
                (self.start.capacity() + self.upper.capacity()) * size_of::<u32>(),
            ),
            (
                "neighbour build positions",
                self.x_build.capacity() * size_of::<[f32; 3]>(),
            ),
            (
                "neighbour build reaches",
                self.reach_build.capacity() * size_of::<f64>(),
            ),
        ]
    }

    /// Ask for the first and last entries of i's list to be brought into
    /// cache (a hint: no effect on results; nothing for i out of range).
    #[inline]
    pub fn prefetch(&self, i: usize) {
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
            let c = i / CHUNK;
            if let (Some(seg), Some(&a), Some(&z)) = (
                self.seg.get(c),
                self.start.get(i + c),
                self.start.get(i + c + 1),
            ) {
                let p = seg.as_ptr();
                // SAFETY: a prefetch does not fault; a <= z <= seg.len(), so
                // the offsets stay inside (or one past) the segment.
                unsafe {
                    _mm_prefetch::<_MM_HINT_T0>(p.add(a as usize) as *const i8);
                    _mm_prefetch::<_MM_HINT_T0>(
                        p.add(z.saturating_sub(1).max(a) as usize) as *const i8
                    );
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = i;
    }

    /// The neighbours of i above it (the tail of its list).
    #[inline]
    pub fn upper_of(&self, i: usize) -> &[u32] {
        let c = i / CHUNK;
        &self.seg[c][self.upper[i] as usize..self.start[i + c + 1] as usize]
    }

    /// Mean list length.
    pub fn mean_len(&self) -> f64 {
        if self.is_empty() {
            0.0
        } else {
            self.total as f64 / self.len() as f64
        }
    }

    /// True when the list must be rebuilt for positions `x` and `cutoff`
    /// (and, if given, per-particle reaches).
    pub fn needs_rebuild(&mut self, x: &[[f64; 3]], cutoff: f64, reach: Option<&[f64]>) -> bool {
        match reach {
            Some(r) if r.len() != x.len() => true,
            Some(r) => self.needs_rebuild_by(x, cutoff, Some(&|i| r[i])),
            None => self.needs_rebuild_by(x, cutoff, None),
        }
    }

    /// As [`needs_rebuild`](Self::needs_rebuild) with the reach of particle
    /// i given by a function (no array of them needed).
    pub fn needs_rebuild_by(&mut self, x: &[[f64; 3]], cutoff: f64, reach: Option<Reach>) -> bool {
        if self.x_build.len() != x.len() {
            return true;
        }
        let n = x.len();
        let mut grow = (cutoff - self.cutoff).max(0.0);
        if let Some(r) = reach {
            if n != self.reach_n {
                return true;
            }
            grow = match self.reach_one {
                Some(r0) => (0..n).fold(0.0, |m, i| m.max(r(i) - r0)),
                None => (0..n)
                    .zip(&self.reach_build)
                    .map(|(i, b)| r(i) - b)
                    .fold(0.0, f64::max),
            };
        }
        // A common translation does not change pair distances, so measure
        // displacements d_k relative to a centre c: |d_i − d_j| ≤ 2 max |d_k − c|
        // for any c. c is the mean displacement predicted from the last two
        // checks (one pass over the particles; this one's mean, summed in
        // fixed parts, predicts the next).
        let (xb, x0) = (&self.x_build, self.x_ref);
        let c = match self.checks {
            0 => [0.0; 3],
            1 => self.mean_hist[1],
            _ => std::array::from_fn(|k| 2.0 * self.mean_hist[1][k] - self.mean_hist[0][k]),
        };
        let parts: Vec<([f64; 3], f64)> = x
            .par_chunks(SUM_PART)
            .zip(xb.par_chunks(SUM_PART))
            .map(|(xp, bp)| {
                let (mut s, mut m) = ([0.0; 3], 0.0f64);
                for (p, b) in xp.iter().zip(bp) {
                    let d = [
                        p[0] - (x0[0] + b[0] as f64),
                        p[1] - (x0[1] + b[1] as f64),
                        p[2] - (x0[2] + b[2] as f64),
                    ];
                    let e = [d[0] - c[0], d[1] - c[1], d[2] - c[2]];
                    // (A NaN d_k makes the sum NaN: caught below.)
                    m = m.max(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
                    for k in 0..3 {
                        s[k] += d[k];
                    }
                }
                (s, m)
            })
            .collect();
        // In part order: the same sums and max for any thread count.
        let (mut sum, mut max_d2) = ([0.0; 3], 0.0f64);
        let mut finite = true;
        for (s, m) in parts {
            for k in 0..3 {
                sum[k] += s[k];
            }
            max_d2 = max_d2.max(m);
            finite &= m.is_finite();
        }
        let inv_n = 1.0 / x.len().max(1) as f64;
        self.mean_hist = [self.mean_hist[1], sum.map(|s| s * inv_n)];
        self.checks = self.checks.saturating_add(1);
        finite &= sum.iter().all(|s| s.is_finite());
        // Each stored coordinate is within x_err of the true one: allow
        // √3·x_err (with margin) on every |d_k − c|.
        2.0 * (max_d2.sqrt() + 3.5 * self.x_err) + grow > self.skin || !finite
    }

    /// Build lists of all pairs closer than `cutoff + skin` in `dim` dimensions
    /// (coordinates beyond `dim` are assumed constant).
    pub fn build(&mut self, x: &[[f64; 3]], cutoff: f64, skin: f64, dim: usize) {
        self.build_with_reach(x, None, cutoff, skin, dim)
    }

    /// As [`build`](Self::build), but with per-particle reaches ρ_i ≤ cutoff:
    /// a pair is listed when r < ½(ρ_i + ρ_j) + skin. Polydisperse scenes
    /// then keep short lists for their small particles.
    pub fn build_with_reach(
        &mut self,
        x: &[[f64; 3]],
        reach: Option<&[f64]>,
        cutoff: f64,
        skin: f64,
        dim: usize,
    ) {
        self.build_active(x, reach, None, cutoff, skin, dim)
    }

    /// Force the next [`needs_rebuild`](Self::needs_rebuild) to say yes.
    pub fn invalidate(&mut self) {
        self.x_build.clear();
    }

    /// As [`build_with_reach`](Self::build_with_reach); particles with
    /// `active[i] == false` get empty lists and appear in no list.
    pub fn build_active(
        &mut self,
        x: &[[f64; 3]],
        reach: Option<&[f64]>,
        active: Option<&[bool]>,
        cutoff: f64,
        skin: f64,
        dim: usize,
    ) {
        if let Some(r) = reach {
            assert_eq!(r.len(), x.len(), "one reach per particle");
        }
        let by = |i: usize| reach.map_or(0.0, |r| r[i]);
        let reach_by: Option<Reach> = reach.map(|_| &by as Reach);
        self.build_active_by(x, reach_by, active, cutoff, skin, dim, None)
    }

    /// As [`build_active`](Self::build_active) with the reach of particle
    /// i given by a function (no array of them needed), and optionally
    /// `scratch` of at least 3 values per particle for the positions in
    /// bucket order (else they are allocated for the build).
    #[allow(clippy::too_many_arguments)]
    pub fn build_active_by(
        &mut self,
        x: &[[f64; 3]],
        reach: Option<Reach>,
        active: Option<&[bool]>,
        cutoff: f64,
        skin: f64,
        dim: usize,
        scratch: Option<&mut [f64]>,
    ) {
        let n = x.len();
        assert!(n < u32::MAX as usize);
        let live = |i: usize| active.is_none_or(|a| a[i]);
        let r_list = cutoff + skin;
        let r2 = r_list * r_list;
        let inv = 1.0 / r_list;
        // At least one bucket per particle: cells hold ~20 particles, so
        // collisions are rare.
        let nb = n.max(64).next_power_of_two();
        let mask = nb - 1;
        // Stable counting sort by bucket: counts, then starts, then each
        // particle placed at its bucket's cursor (which ends at the next
        // bucket's start, so shifting by one gives the starts back).
        // Each live particle's bucket (u32::MAX: not live), in parallel.
        let bk: Vec<u32> = x
            .par_iter()
            .enumerate()
            .map(|(i, p)| {
                if live(i) {
                    bucket(cell_of(p, inv), mask) as u32
                } else {
                    u32::MAX
                }
            })
            .collect();
        let mut bstart = vec![0u32; nb + 1];
        for &b in &bk {
            if b != u32::MAX {
                bstart[b as usize + 1] += 1;
            }
        }
        for b in 0..nb {
            bstart[b + 1] += bstart[b];
        }
        let mut sorted = vec![0u32; bstart[nb] as usize];
        for (i, &b) in bk.iter().enumerate() {
            if b != u32::MAX {
                sorted[bstart[b as usize] as usize] = i as u32;
                bstart[b as usize] += 1;
            }
        }
        drop(bk);
        for b in (1..=nb).rev() {
            bstart[b] = bstart[b - 1];
        }
        bstart[0] = 0;
        let range = |d: usize| if d < dim { -1i64..=1 } else { 0i64..=0 };
        let mut offsets = Vec::with_capacity(27);
        for dz in range(2) {
            for dy in range(1) {
                for dx in range(0) {
                    offsets.push([dx, dy, dz]);
                }
            }
        }
        // Positions and reaches in bucket order: the scans read them in
        // sequence. With one reach for every live particle (the usual case)
        // the pair limit is one number.
        let m = sorted.len();
        let mut own = Vec::new();
        let buf = match scratch {
            Some(s) if s.len() >= 3 * m => s,
            _ => {
                own.resize(3 * m, 0.0);
                &mut own[..]
            }
        };
        let (b0, rest) = buf.split_at_mut(m);
        let (b1, rest) = rest.split_at_mut(m);
        let b2 = &mut rest[..m];
        for (c, b) in [&mut *b0, &mut *b1, &mut *b2].into_iter().enumerate() {
            b.par_iter_mut()
                .zip(&sorted)
                .for_each(|(o, &j)| *o = x[j as usize][c]);
        }
        let xs: [&[f64]; 3] = [b0, b1, b2];
        let same_reach = reach.and_then(|r| {
            let mut live_r = sorted.iter().map(|&j| r(j as usize));
            let r0 = live_r.next()?;
            live_r.all(|a| a == r0).then_some(r0)
        });
        let rs: Vec<f64> = match (reach, same_reach) {
            (Some(r), None) => sorted.iter().map(|&j| r(j as usize)).collect(),
            _ => Vec::new(),
        };
        let pair_lim2 = |ri: f64, rj: f64| {
            let l = 0.5 * (ri + rj) + skin;
            l * l
        };
        let uniform_lim2 = match (reach, same_reach) {
            (None, _) => Some(r2),
            (Some(_), Some(r0)) => Some(pair_lim2(r0, r0)),
            (Some(_), None) => None,
        };
        let chunks = n.div_ceil(CHUNK);
        let avx = crate::lanes::have_avx2();
        self.start.clear();
        self.start.resize(n + chunks, 0);
        self.upper.clear();
        self.upper.resize(n, 0);
        // Each chunk's segment is rewritten in its buffer of the last build:
        // freed and allocated anew on the worker threads, the lists stayed
        // resident twice over in the workers' malloc arenas after a rebuild.
        self.seg.resize_with(chunks, Vec::new);
        (
            self.start.par_chunks_mut(CHUNK + 1),
            self.upper.par_chunks_mut(CHUNK),
            self.seg.par_iter_mut(),
        )
            .into_par_iter()
            .enumerate()
            .for_each(|(ch, (start, upper, seg))| {
                let lo = ch * CHUNK;
                let hi = (lo + CHUNK).min(n);
                // The buckets of the cell last seen, each once (consecutive
                // particles often share a cell).
                let (mut seen, mut nseen) = ([usize::MAX; 27], 0);
                let mut last_cell = None;
                BUILD_SCRATCH.with(|cell| {
                    let (list, cand) = &mut *cell.borrow_mut();
                    list.clear();
                    start[0] = 0;
                    for (i, &xi) in x.iter().enumerate().take(hi).skip(lo) {
                        let k = i - lo;
                        if !live(i) {
                            start[k + 1] = list.len() as u32;
                            upper[k] = list.len() as u32;
                            continue;
                        }
                        let ri = reach.map_or(0.0, |r| r(i));
                        let ci = cell_of(&xi, inv);
                        if last_cell != Some(ci) {
                            last_cell = Some(ci);
                            nseen = 0;
                            for off in &offsets {
                                let c = [ci[0] + off[0], ci[1] + off[1], ci[2] + off[2]];
                                let b = bucket(c, mask);
                                if !seen[..nseen].contains(&b) {
                                    seen[nseen] = b;
                                    nseen += 1;
                                }
                            }
                        }
                        let mut m = 0;
                        for &b in &seen[..nseen] {
                            let (p0, p1) = (bstart[b] as usize, bstart[b + 1] as usize);
                            if cand.len() < m + (p1 - p0) {
                                cand.resize(m + (p1 - p0), 0);
                            }
                            let out = &mut cand[m..m + (p1 - p0)];
                            let js = &sorted[p0..p1];
                            let xb = [&xs[0][p0..p1], &xs[1][p0..p1], &xs[2][p0..p1]];
                            let t = match uniform_lim2 {
                                #[cfg(target_arch = "x86_64")]
                                // SAFETY: AVX2 is present (`avx`).
                                Some(l2) if avx => unsafe { scan_avx2(out, js, xb, xi, i, l2) },
                                Some(l2) => scan(out, js, xb, xi, i, |_| l2),
                                None => scan(out, js, xb, xi, i, |k| pair_lim2(ri, rs[p0 + k])),
                            };
                            m += t;
                        }
                        // Ascending j: the pair sums then depend only on which
                        // pairs interact, not on the build history (skin, restart).
                        cand[..m].sort_unstable();
                        let below = cand[..m].partition_point(|&j| (j as usize) < i);
                        upper[k] = (list.len() + below) as u32;
                        list.extend_from_slice(&cand[..m]);
                        start[k + 1] = list.len() as u32;
                    }
                    assert!(list.len() < u32::MAX as usize);
                    store_segment(seg, list);
                })
            });
        self.n = n;
        self.total = self.seg.iter().map(|s| s.len()).sum();
        self.cutoff = cutoff;
        self.skin = skin;
        // Positions about the middle of their box, in f32: the rounding is
        // at most 2⁻²⁴ of the largest offset (and the f64 sums round less).
        let (lo, hi) = x.iter().fold(
            ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
            |(mut lo, mut hi), p| {
                for c in 0..3 {
                    lo[c] = lo[c].min(p[c]);
                    hi[c] = hi[c].max(p[c]);
                }
                (lo, hi)
            },
        );
        self.x_ref = [0.0; 3];
        let mut half_span = 0.0f64;
        for c in 0..3 {
            if lo[c].is_finite() && hi[c].is_finite() {
                self.x_ref[c] = 0.5 * (lo[c] + hi[c]);
                half_span = half_span
                    .max(hi[c] - self.x_ref[c])
                    .max(self.x_ref[c] - lo[c]);
            }
        }
        self.x_err = 1.01 * half_span * f64::powi(2.0, -24);
        let x0 = self.x_ref;
        self.x_build.clear();
        self.x_build.extend(x.iter().map(|p| {
            [
                (p[0] - x0[0]) as f32,
                (p[1] - x0[1]) as f32,
                (p[2] - x0[2]) as f32,
            ]
        }));
        self.reach_build.clear();
        self.reach_one = None;
        self.reach_n = reach.map_or(0, |_| n);
        if let Some(r) = reach {
            match (n > 0)
                .then(|| r(0))
                .filter(|&r0| (0..n).all(|i| r(i) == r0))
            {
                Some(r0) => self.reach_one = Some(r0),
                None => self.reach_build.extend((0..n).map(r)),
            }
        }
        self.builds += 1;
        self.checks = 0;
        self.mean_hist = [[0.0; 3]; 2];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lists against all pairs by brute force: random points (several
    /// chunks), a uniform cutoff and per-particle reaches, eroded particles.
    #[test]
    fn lists_are_the_pairs_within_reach_in_ascending_order() {
        let mut next = crate::test_rng::xorshift(0x9e37_79b9_7f4a_7c15_u64);
        let n = 1800;
        let x: Vec<[f64; 3]> = (0..n)
            .map(|_| [next() * 12.0, next() * 12.0, next() * 6.0 - 3.0])
            .collect();
        let reach: Vec<f64> = (0..n).map(|_| 0.6 + next()).collect();
        let active: Vec<bool> = (0..n).map(|i| i % 17 != 3).collect();
        let (cutoff, skin) = (1.6, 0.2);
        let mut checked = 0;
        for (r, a) in [(None, None), (Some(&reach[..]), Some(&active[..]))] {
            let mut nl = NeighbourList::default();
            nl.build_active(&x, r, a, cutoff, skin, 3);
            assert_eq!(nl.len(), n);
            let mut total = 0;
            for i in 0..n {
                let live = |k: usize| a.is_none_or(|a| a[k]);
                let want: Vec<u32> = (0..n)
                    .filter(|&j| {
                        let d: f64 = (0..3).map(|k| (x[i][k] - x[j][k]).powi(2)).sum();
                        let lim = match r {
                            None => cutoff + skin,
                            Some(r) => 0.5 * (r[i] + r[j]) + skin,
                        };
                        j != i && live(i) && live(j) && d < lim * lim
                    })
                    .map(|j| j as u32)
                    .collect();
                assert_eq!(nl.of(i), &want[..], "particle {i}");
                let up: Vec<u32> = want.iter().copied().filter(|&j| j as usize > i).collect();
                assert_eq!(nl.upper_of(i), &up[..], "particle {i}");
                total += want.len();
            }
            checked += total;
            assert_eq!(nl.mean_len(), total as f64 / n as f64);
        }
        println!("neighbour lists: {checked} entries of 2 x {n} particles equal brute force (tol: exact)");
    }

    /// The AVX2 scan keeps exactly the candidates the scalar one keeps:
    /// every length mod 4, the particle itself among them, pairs on the limit.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_scan_equals_scalar_scan() {
        if !crate::lanes::have_avx2() {
            println!("AVX2 scan: no AVX2 here, not tested");
            return;
        }
        let mut next = crate::test_rng::xorshift(0x2545_f491_4f6c_dd1d_u64);
        let (mut cases, mut kept) = (0, 0);
        for len in 0..40 {
            for _ in 0..50 {
                let xi = [next(), next(), next()];
                // i = 7 is the candidate k = 3 (when there is one).
                let i = 7;
                let js: Vec<u32> = (0..len).map(|k| 2 * k + k % 2).collect();
                let xb: [Vec<f64>; 3] =
                    std::array::from_fn(|_| (0..len).map(|_| 2.0 * next()).collect());
                // The limit is candidate 2's r² (on the limit: not kept).
                let lim2 = if len > 2 {
                    let d: [f64; 3] = std::array::from_fn(|c| xi[c] - xb[c][2]);
                    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
                } else {
                    0.7
                };
                let xs = [&xb[0][..], &xb[1][..], &xb[2][..]];
                let (mut a, mut b) = (vec![0u32; len as usize], vec![0u32; len as usize]);
                let ta = scan(&mut a, &js, xs, xi, i, |_| lim2);
                // SAFETY: AVX2 is present (checked above).
                let tb = unsafe { scan_avx2(&mut b, &js, xs, xi, i, lim2) };
                assert_eq!((ta, &a[..ta]), (tb, &b[..tb]), "length {len}");
                cases += 1;
                kept += ta;
            }
        }
        println!(
            "AVX2 scan: {cases} candidate sets, {kept} kept, equal to the scalar scan (tol: exact)"
        );
    }
}
