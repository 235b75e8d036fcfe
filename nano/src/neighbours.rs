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

/// Particles per parallel work unit when building lists (and per segment).
const CHUNK: usize = 512;

thread_local! {
    /// A chunk's lists and one particle's candidates while building (kept
    /// between builds: the lists are copied out at their exact size).
    static BUILD_SCRATCH: std::cell::RefCell<(Vec<u32>, Vec<u32>)> =
        const { std::cell::RefCell::new((Vec::new(), Vec::new())) };
}

#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    /// The lists of the particles of chunk c (`CHUNK` consecutive
    /// particles), one after the other: each chunk's lists are allocated at
    /// their exact size where they are built, and never copied.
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
    xb: &[[f64; 3]],
    xi: [f64; 3],
    i: usize,
    lim2: impl Fn(usize) -> f64,
) -> usize {
    let mut t = 0;
    for (k, (&j, xj)) in js.iter().zip(xb).enumerate() {
        let d = [xi[0] - xj[0], xi[1] - xj[1], xi[2] - xj[2]];
        let keep = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < lim2(k)) & (j as usize != i);
        // t <= k < out.len(): always a slot.
        if let Some(slot) = out.get_mut(t) {
            *slot = j;
        }
        t += keep as usize;
    }
    t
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
        4 * (self.start.capacity() + self.upper.capacity())
            + self.seg.iter().map(|s| 4 * s.capacity()).sum::<usize>()
            + 24 * self.seg.capacity()
            + 12 * self.x_build.capacity()
            + 8 * self.reach_build.capacity()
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
    pub fn needs_rebuild(&self, x: &[[f64; 3]], cutoff: f64, reach: Option<&[f64]>) -> bool {
        if self.x_build.len() != x.len() {
            return true;
        }
        let mut grow = (cutoff - self.cutoff).max(0.0);
        if let Some(r) = reach {
            if r.len() != self.reach_n {
                return true;
            }
            grow = match self.reach_one {
                Some(r0) => r.iter().fold(0.0, |m, &a| m.max(a - r0)),
                None => r
                    .iter()
                    .zip(&self.reach_build)
                    .map(|(a, b)| a - b)
                    .fold(0.0, f64::max),
            };
        }
        // A common translation does not change pair distances, so measure
        // displacements relative to the mean one: |d_i − d_j| ≤ 2 max |d_k − d̄|.
        let (xb, x0) = (&self.x_build, self.x_ref);
        let disp = |k: usize| {
            let b = xb[k];
            [
                x[k][0] - (x0[0] + b[0] as f64),
                x[k][1] - (x0[1] + b[1] as f64),
                x[k][2] - (x0[2] + b[2] as f64),
            ]
        };
        let n = x.len().max(1) as f64;
        let parts: Vec<[f64; 3]> = (0..x.len().div_ceil(SUM_PART))
            .into_par_iter()
            .map(|p| {
                let mut s = [0.0; 3];
                for k in p * SUM_PART..((p + 1) * SUM_PART).min(x.len()) {
                    let d = disp(k);
                    for c in 0..3 {
                        s[c] += d[c] / n;
                    }
                }
                s
            })
            .collect();
        let mut mean = [0.0; 3];
        for p in parts {
            for c in 0..3 {
                mean[c] += p[c];
            }
        }
        // A max is exact, so the parallel reduction is deterministic.
        let max_d2 = (0..x.len())
            .into_par_iter()
            .with_min_len(SUM_PART)
            .map(|k| {
                let a = disp(k);
                let d = [a[0] - mean[0], a[1] - mean[1], a[2] - mean[2]];
                d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
            })
            .reduce(|| 0.0, f64::max);
        // Each stored coordinate is within x_err of the true one, and so the
        // mean displacement: allow 2·√3·x_err on every |d_k − d̄|.
        2.0 * (max_d2.sqrt() + 3.5 * self.x_err) + grow > self.skin || !max_d2.is_finite()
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
        let mut bstart = vec![0u32; nb + 1];
        for (i, p) in x.iter().enumerate() {
            if live(i) {
                bstart[bucket(cell_of(p, inv), mask) + 1] += 1;
            }
        }
        for b in 0..nb {
            bstart[b + 1] += bstart[b];
        }
        let mut sorted = vec![0u32; bstart[nb] as usize];
        for (i, p) in x.iter().enumerate() {
            if live(i) {
                let b = bucket(cell_of(p, inv), mask);
                sorted[bstart[b] as usize] = i as u32;
                bstart[b] += 1;
            }
        }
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
        let xs: Vec<[f64; 3]> = sorted.par_iter().map(|&j| x[j as usize]).collect();
        let same_reach = reach.and_then(|r| {
            let mut live_r = sorted.iter().map(|&j| r[j as usize]);
            let r0 = live_r.next()?;
            live_r.all(|a| a == r0).then_some(r0)
        });
        let rs: Vec<f64> = match (reach, same_reach) {
            (Some(r), None) => sorted.iter().map(|&j| r[j as usize]).collect(),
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
        self.start.clear();
        self.start.resize(n + chunks, 0);
        self.upper.clear();
        self.upper.resize(n, 0);
        let old = std::mem::take(&mut self.seg);
        drop(old);
        self.seg = (
            self.start.par_chunks_mut(CHUNK + 1),
            self.upper.par_chunks_mut(CHUNK),
        )
            .into_par_iter()
            .enumerate()
            .map(|(ch, (start, upper))| {
                let lo = ch * CHUNK;
                let hi = (lo + CHUNK).min(n);
                let mut seen = [usize::MAX; 27];
                BUILD_SCRATCH.with(|cell| {
                    let (list, cand) = &mut *cell.borrow_mut();
                    list.clear();
                    start[0] = 0;
                    for i in lo..hi {
                        let k = i - lo;
                        if !live(i) {
                            start[k + 1] = list.len() as u32;
                            upper[k] = list.len() as u32;
                            continue;
                        }
                        let xi = x[i];
                        let ri = reach.map_or(0.0, |r| r[i]);
                        let ci = cell_of(&xi, inv);
                        let mut nseen = 0;
                        let mut m = 0;
                        for off in &offsets {
                            let b = bucket([ci[0] + off[0], ci[1] + off[1], ci[2] + off[2]], mask);
                            if seen[..nseen].contains(&b) {
                                continue;
                            }
                            seen[nseen] = b;
                            nseen += 1;
                            let (p0, p1) = (bstart[b] as usize, bstart[b + 1] as usize);
                            if cand.len() < m + (p1 - p0) {
                                cand.resize(m + (p1 - p0), 0);
                            }
                            let out = &mut cand[m..m + (p1 - p0)];
                            let (js, xb) = (&sorted[p0..p1], &xs[p0..p1]);
                            let t = match uniform_lim2 {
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
                    // The chunk's lists at their exact size.
                    list.to_vec()
                })
            })
            .collect();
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
        self.reach_n = reach.map_or(0, |r| r.len());
        if let Some(r) = reach {
            match r.first().filter(|&&r0| r.iter().all(|&a| a == r0)) {
                Some(&r0) => self.reach_one = Some(r0),
                None => self.reach_build.extend_from_slice(r),
            }
        }
        self.builds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Lists against all pairs by brute force: random points (several
    /// chunks), a uniform cutoff and per-particle reaches, eroded particles.
    #[test]
    fn lists_are_the_pairs_within_reach_in_ascending_order() {
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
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
}
