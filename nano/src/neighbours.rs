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

/// Particles per parallel work unit when building lists.
const CHUNK: usize = 512;

#[derive(Debug, Clone, Default)]
pub struct NeighbourList {
    /// CSR offsets: neighbours of i are `list[start[i]..start[i+1]]`.
    pub start: Vec<u32>,
    pub list: Vec<u32>,
    /// Per particle: where its neighbours above it begin in `list`.
    pub upper: Vec<u32>,
    /// Cutoff the list was built for (without skin).
    pub cutoff: f64,
    pub skin: f64,
    /// Positions at build time.
    x_build: Vec<[f64; 3]>,
    /// Per-particle reach at build time (empty: uniform cutoff).
    reach_build: Vec<f64>,
    pub builds: u64,
}

#[inline]
fn cell_of(x: &[f64; 3], inv: f64) -> [i64; 3] {
    [
        (x[0] * inv).floor() as i64,
        (x[1] * inv).floor() as i64,
        (x[2] * inv).floor() as i64,
    ]
}

#[inline]
fn bucket(c: [i64; 3], nb: usize) -> usize {
    let h = (c[0].wrapping_mul(73_856_093))
        ^ (c[1].wrapping_mul(19_349_663))
        ^ (c[2].wrapping_mul(83_492_791));
    (h.rem_euclid(nb as i64)) as usize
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
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        &self.list[self.start[i] as usize..self.start[i + 1] as usize]
    }

    pub fn len(&self) -> usize {
        self.start.len().saturating_sub(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    pub fn heap_bytes(&self) -> usize {
        4 * (self.start.capacity() + self.list.capacity() + self.upper.capacity())
            + 24 * self.x_build.capacity()
    }

    /// The neighbours of i above it (the tail of its list).
    #[inline]
    pub fn upper_of(&self, i: usize) -> &[u32] {
        &self.list[self.upper[i] as usize..self.start[i + 1] as usize]
    }

    /// Mean list length.
    pub fn mean_len(&self) -> f64 {
        if self.is_empty() {
            0.0
        } else {
            self.list.len() as f64 / self.len() as f64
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
            if r.len() != self.reach_build.len() {
                return true;
            }
            grow = r
                .iter()
                .zip(&self.reach_build)
                .map(|(a, b)| a - b)
                .fold(0.0, f64::max);
        }
        // A common translation does not change pair distances, so measure
        // displacements relative to the mean one: |d_i − d_j| ≤ 2 max |d_k − d̄|.
        let n = x.len().max(1) as f64;
        let mut mean = [0.0; 3];
        for (a, b) in x.iter().zip(&self.x_build) {
            for k in 0..3 {
                mean[k] += (a[k] - b[k]) / n;
            }
        }
        let mut max_d2 = 0.0_f64;
        for (a, b) in x.iter().zip(&self.x_build) {
            let d = [
                a[0] - b[0] - mean[0],
                a[1] - b[1] - mean[1],
                a[2] - b[2] - mean[2],
            ];
            max_d2 = max_d2.max(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
        }
        2.0 * max_d2.sqrt() + grow > self.skin || !max_d2.is_finite()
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
        let live = |i: usize| active.is_none_or(|a| a[i]);
        let r_list = cutoff + skin;
        let r2 = r_list * r_list;
        let inv = 1.0 / r_list;
        let nb = (2 * n).max(64);
        let cells: Vec<[i64; 3]> = x.par_iter().map(|p| cell_of(p, inv)).collect();
        // Stable counting sort by bucket.
        let mut bstart = vec![0u32; nb + 1];
        for (i, c) in cells.iter().enumerate() {
            if live(i) {
                bstart[bucket(*c, nb) + 1] += 1;
            }
        }
        for b in 0..nb {
            bstart[b + 1] += bstart[b];
        }
        let mut fill = bstart.clone();
        let mut sorted = vec![0u32; n];
        for (i, c) in cells.iter().enumerate() {
            if !live(i) {
                continue;
            }
            let b = bucket(*c, nb);
            sorted[fill[b] as usize] = i as u32;
            fill[b] += 1;
        }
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
        let n_live = bstart[nb] as usize;
        let xs: Vec<[f64; 3]> = sorted[..n_live]
            .par_iter()
            .map(|&j| x[j as usize])
            .collect();
        let rs: Vec<f64> = match reach {
            Some(r) => sorted[..n_live].iter().map(|&j| r[j as usize]).collect(),
            None => Vec::new(),
        };
        let same_reach = rs.first().filter(|&&r0| rs.iter().all(|&r| r == r0));
        let pair_lim2 = |ri: f64, rj: f64| {
            let l = 0.5 * (ri + rj) + skin;
            l * l
        };
        let uniform_lim2 = match (reach, same_reach) {
            (None, _) => Some(r2),
            (Some(_), Some(&r0)) => Some(pair_lim2(r0, r0)),
            (Some(_), None) => None,
        };
        let chunks: Vec<(Vec<u32>, Vec<u32>, Vec<u32>)> = (0..n.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ch| {
                let lo = ch * CHUNK;
                let hi = (lo + CHUNK).min(n);
                let mut counts = Vec::with_capacity(hi - lo);
                let mut below = Vec::with_capacity(hi - lo);
                let mut list = Vec::with_capacity((hi - lo) * 64);
                let mut seen = [usize::MAX; 27];
                // Candidates of one particle, kept without a branch.
                let mut cand: Vec<u32> = Vec::new();
                for i in lo..hi {
                    if !live(i) {
                        counts.push(0);
                        below.push(0);
                        continue;
                    }
                    let xi = x[i];
                    let ri = reach.map_or(0.0, |r| r[i]);
                    let ci = cells[i];
                    let mut nseen = 0;
                    let mut m = 0;
                    for off in &offsets {
                        let b = bucket([ci[0] + off[0], ci[1] + off[1], ci[2] + off[2]], nb);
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
                    // Ascending j: the pair sums then depend only on which pairs
                    // interact, not on the build history (skin, restart).
                    cand[..m].sort_unstable();
                    list.extend_from_slice(&cand[..m]);
                    counts.push(m as u32);
                    below.push(cand[..m].partition_point(|&j| (j as usize) < i) as u32);
                }
                (counts, below, list)
            })
            .collect();
        self.start.clear();
        self.start.reserve(n + 1);
        self.start.push(0);
        self.list.clear();
        self.upper.clear();
        self.upper.reserve(n);
        let total: usize = chunks.iter().map(|c| c.2.len()).sum();
        self.list.reserve_exact(total);
        let mut acc = 0u32;
        for (counts, below, list) in &chunks {
            for (c, b) in counts.iter().zip(below) {
                self.upper.push(acc + b);
                acc += c;
                self.start.push(acc);
            }
            self.list.extend_from_slice(list);
        }
        self.cutoff = cutoff;
        self.skin = skin;
        self.x_build.clear();
        self.x_build.extend_from_slice(x);
        self.reach_build.clear();
        if let Some(r) = reach {
            self.reach_build.extend_from_slice(r);
        }
        self.builds += 1;
    }
}
