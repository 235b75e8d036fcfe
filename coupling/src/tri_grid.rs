//! A uniform grid over the xy-plane listing, per cell, the items (by
//! index, ascending) whose xy box grown by a reach covers the cell. A
//! query point within that reach of an item's box always finds the item
//! in its own cell, so one cell replaces a scan of every item, and the
//! items come in the scan's order (ties are broken as the scan breaks
//! them). Built as a compressed row list by a counting sort: two passes
//! over the items, no per-cell allocation.

#[derive(Debug, Clone, Default)]
pub struct TriGrid {
    origin: [f64; 2],
    /// Upper corner of the grown boxes.
    top: [f64; 2],
    inv_cell: f64,
    nx: usize,
    ny: usize,
    /// Cell c lists `items[start[c]..start[c + 1]]`.
    start: Vec<u32>,
    items: Vec<u32>,
}

/// Cells per item at most, on average (bounds the memory when the items
/// differ much in size).
const CELLS_PER_ITEM: usize = 4;

impl TriGrid {
    /// Rebuild over the boxes (lo, hi) grown by `reach`.
    pub fn build(&mut self, boxes: impl Iterator<Item = ([f64; 2], [f64; 2])> + Clone, reach: f64) {
        let n = boxes.clone().count();
        self.start.clear();
        self.items.clear();
        self.nx = 0;
        self.ny = 0;
        if n == 0 {
            return;
        }
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut extents: Vec<f64> = Vec::with_capacity(n);
        for (l, h) in boxes.clone() {
            for k in 0..2 {
                lo[k] = lo[k].min(l[k] - reach);
                hi[k] = hi[k].max(h[k] + reach);
            }
            extents.push((h[0] - l[0]).max(h[1] - l[1]) + 2.0 * reach);
        }
        if !(lo[0].is_finite() && lo[1].is_finite() && hi[0].is_finite() && hi[1].is_finite()) {
            // Non-finite geometry: one cell holding everything (a scan).
            self.origin = [0.0; 2];
            self.inv_cell = 0.0;
            self.nx = 1;
            self.ny = 1;
            self.start = vec![0, n as u32];
            self.items = (0..n as u32).collect();
            return;
        }
        // Cell: the median grown extent, enlarged until the grid has at
        // most CELLS_PER_ITEM cells per item.
        let mid = extents.len() / 2;
        let mut cell = *extents.select_nth_unstable_by(mid, |a, b| a.total_cmp(b)).1;
        let span = [hi[0] - lo[0], hi[1] - lo[1]];
        let max_cells = CELLS_PER_ITEM * n;
        cell = cell.max(span[0].max(span[1]) * 1e-9).max(f64::MIN_POSITIVE);
        let dims = |c: f64| {
            (
                (span[0] / c).floor() as usize + 1,
                (span[1] / c).floor() as usize + 1,
            )
        };
        while {
            let (nx, ny) = dims(cell);
            nx.saturating_mul(ny) > max_cells
        } {
            cell *= 1.5;
        }
        let (nx, ny) = dims(cell);
        self.origin = lo;
        self.top = hi;
        self.inv_cell = 1.0 / cell;
        self.nx = nx;
        self.ny = ny;
        // Count, prefix-sum, fill (items ascending in every cell).
        self.start.resize(nx * ny + 1, 0);
        let range = |l: [f64; 2], h: [f64; 2]| {
            let i0 = self.index(l[0] - reach, 0);
            let i1 = self.index(h[0] + reach, 0);
            let j0 = self.index(l[1] - reach, 1);
            let j1 = self.index(h[1] + reach, 1);
            (i0, i1, j0, j1)
        };
        let ranges: Vec<_> = boxes.map(|(l, h)| range(l, h)).collect();
        for &(i0, i1, j0, j1) in &ranges {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    self.start[j * nx + i + 1] += 1;
                }
            }
        }
        for c in 0..nx * ny {
            self.start[c + 1] += self.start[c];
        }
        self.items.resize(self.start[nx * ny] as usize, 0);
        let mut fill: Vec<u32> = self.start[..nx * ny].to_vec();
        for (k, &(i0, i1, j0, j1)) in ranges.iter().enumerate() {
            for j in j0..=j1 {
                for i in i0..=i1 {
                    let c = j * nx + i;
                    self.items[fill[c] as usize] = k as u32;
                    fill[c] += 1;
                }
            }
        }
    }

    /// Cell index along axis `k` of coordinate `x`, clamped to the grid.
    fn index(&self, x: f64, k: usize) -> usize {
        let n = if k == 0 { self.nx } else { self.ny };
        let f = ((x - self.origin[k]) * self.inv_cell).floor();
        if f.is_nan() || f < 0.0 {
            0
        } else {
            (f as usize).min(n - 1)
        }
    }

    /// The items of the cell holding (x, y); none outside the grid.
    pub fn cell(&self, x: f64, y: f64) -> &[u32] {
        if self.nx == 0 {
            return &[];
        }
        if self.inv_cell == 0.0 {
            return &self.items;
        }
        let inside =
            x >= self.origin[0] && x <= self.top[0] && y >= self.origin[1] && y <= self.top[1];
        if !inside {
            return &[];
        }
        // Clamped as the fill clamps, so a point on the top edge finds
        // what was put there.
        let c = self.index(y, 1) * self.nx + self.index(x, 0);
        &self.items[self.start[c] as usize..self.start[c + 1] as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every box within `reach` of a query point is in the point's cell,
    /// in ascending order, over random boxes of mixed sizes.
    #[test]
    fn a_cell_holds_every_box_within_reach_in_order() {
        let mut rnd = crate::test_rng::lcg(12345u64);
        let mut boxes = Vec::new();
        for _ in 0..2000 {
            let (x, y) = (rnd(), rnd());
            let s = if rnd() < 0.1 {
                0.2 * rnd()
            } else {
                0.01 * rnd()
            };
            boxes.push(([x, y], [x + s, y + 0.5 * s]));
        }
        let reach = 0.005;
        let mut g = TriGrid::default();
        g.build(boxes.iter().copied(), reach);
        let (mut missed, mut queries, mut listed) = (0, 0, 0usize);
        for _ in 0..5000 {
            let (x, y) = (1.1 * rnd() - 0.05, 1.1 * rnd() - 0.05);
            let cell = g.cell(x, y);
            assert!(cell.windows(2).all(|w| w[0] < w[1]), "cell not ascending");
            listed += cell.len();
            queries += 1;
            for (k, (l, h)) in boxes.iter().enumerate() {
                let near = x >= l[0] - reach
                    && x <= h[0] + reach
                    && y >= l[1] - reach
                    && y <= h[1] + reach;
                if near && cell.binary_search(&(k as u32)).is_err() {
                    missed += 1;
                }
            }
        }
        println!(
            "tri_grid: {missed} boxes within reach missed (tol 0) in {queries} queries; {:.1} candidates per query of 2000 boxes",
            listed as f64 / queries as f64
        );
        assert_eq!(missed, 0);
        assert!(listed < queries * 200, "the grid should prune");
    }
}
