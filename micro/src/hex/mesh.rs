//! Hexahedral meshes and the meshers for impact scenes.
//!
//! Node order is the standard one: the bottom face (ζ = −1) counter-clockwise
//! seen from +ζ, then the top face above it. Every mesher orients its
//! elements so that the Jacobian is positive at all eight corners.

use std::collections::HashMap;

/// Which part of a symmetric body to mesh. Cut planes pass through the
/// body's centre; nodes on them lie exactly on the plane.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Full,
    /// x ≥ cx (one symmetry plane, x = cx).
    Half,
    /// x ≥ cx and y ≥ cy (two symmetry planes).
    Quarter,
}

impl Part {
    fn keeps(self, p: [f64; 3], c: [f64; 3]) -> bool {
        match self {
            Part::Full => true,
            Part::Half => p[0] >= c[0],
            Part::Quarter => p[0] >= c[0] && p[1] >= c[1],
        }
    }
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct HexMesh {
    pub nodes: Vec<[f64; 3]>,
    pub elems: Vec<[u32; 8]>,
}

/// Local faces, each ordered so that its right-hand normal points outward.
pub const HEX_FACES: [[usize; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [1, 2, 6, 5],
    [2, 3, 7, 6],
    [3, 0, 4, 7],
];

/// Isoparametric corner coordinates (ξ, η, ζ) of the eight nodes.
pub const HEX_CORNERS: [[f64; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Area of a quad face (nodes in cyclic order): the length of its vector
/// area ½ d₁ × d₂ (d₁, d₂ the diagonals), exact for a planar face.
pub fn face_area(p: &[[f64; 3]; 4]) -> f64 {
    let n = cross(sub(p[2], p[0]), sub(p[3], p[1]));
    0.5 * dot(n, n).sqrt()
}

/// Volume centroid of a trilinear hex (nodes in [`HEX_CORNERS`] order):
/// 2×2×2 Gauss points integrate x det J exactly.
pub fn volume_centroid(p: &[[f64; 3]; 8]) -> [f64; 3] {
    let g = 1.0 / 3.0_f64.sqrt();
    let mut vol = 0.0;
    let mut c = [0.0; 3];
    for q in &HEX_CORNERS {
        let xi = q.map(|v| v * g);
        let mut x = [0.0; 3];
        // Tangents t[b] = ∂x/∂ξ_b.
        let mut t = [[0.0; 3]; 3];
        for (s, pi) in HEX_CORNERS.iter().zip(p) {
            let f = [0, 1, 2].map(|a| 1.0 + xi[a] * s[a]);
            let n = 0.125 * f[0] * f[1] * f[2];
            let dn = [
                0.125 * s[0] * f[1] * f[2],
                0.125 * f[0] * s[1] * f[2],
                0.125 * f[0] * f[1] * s[2],
            ];
            for a in 0..3 {
                x[a] += n * pi[a];
                for b in 0..3 {
                    t[b][a] += dn[b] * pi[a];
                }
            }
        }
        let det = dot(t[0], cross(t[1], t[2]));
        vol += det;
        for a in 0..3 {
            c[a] += det * x[a];
        }
    }
    c.map(|v| v / vol)
}

/// Jacobian determinant at each corner (the triple product of the three
/// edges leaving it, in ξ, η, ζ order).
pub fn corner_jacobians(x: &[[f64; 3]; 8]) -> [f64; 8] {
    // For each corner: neighbours along +ξ/−ξ, +η/−η, +ζ/−ζ.
    const NB: [[usize; 3]; 8] = [
        [1, 3, 4],
        [0, 2, 5],
        [3, 1, 6],
        [2, 0, 7],
        [5, 7, 0],
        [4, 6, 1],
        [7, 5, 2],
        [6, 4, 3],
    ];
    let mut out = [0.0; 8];
    for (i, nb) in NB.iter().enumerate() {
        let c = HEX_CORNERS[i];
        // Edge vectors along increasing ξ, η, ζ.
        let e: [[f64; 3]; 3] = std::array::from_fn(|a| {
            let d = sub(x[nb[a]], x[i]);
            let s = -c[a]; // neighbour lies at −c[a] along axis a
            [d[0] * s, d[1] * s, d[2] * s]
        });
        out[i] = dot(e[0], cross(e[1], e[2]));
    }
    out
}

impl HexMesh {
    pub fn element_coords(&self, e: usize) -> [[f64; 3]; 8] {
        std::array::from_fn(|i| self.nodes[self.elems[e][i] as usize])
    }

    pub fn centroid(&self, e: usize) -> [f64; 3] {
        let x = self.element_coords(e);
        let mut c = [0.0; 3];
        for p in &x {
            for a in 0..3 {
                c[a] += p[a] / 8.0;
            }
        }
        c
    }

    pub fn volume(&self, e: usize) -> f64 {
        crate::hex::element::b_matrix(&self.element_coords(e)).1
    }

    pub fn total_volume(&self) -> f64 {
        (0..self.elems.len()).map(|e| self.volume(e)).sum()
    }

    /// Flip elements with negative volume (swap bottom and top faces).
    pub fn orient(&mut self) {
        for e in 0..self.elems.len() {
            if self.volume(e) < 0.0 {
                let c = self.elems[e];
                self.elems[e] = [c[4], c[5], c[6], c[7], c[0], c[1], c[2], c[3]];
            }
        }
    }

    /// First element with a non-positive corner Jacobian, if any.
    pub fn check_jacobians(&self) -> Result<(), String> {
        for e in 0..self.elems.len() {
            let j = corner_jacobians(&self.element_coords(e));
            if let Some(k) = j.iter().position(|&v| v <= 0.0) {
                return Err(format!("element {e}: corner {k} Jacobian {:.3e} ≤ 0", j[k]));
            }
        }
        Ok(())
    }

    /// Merge nodes closer than `tol` (blocks that share faces), keeping the
    /// first occurrence; then drop unused nodes.
    pub fn weld(&mut self, tol: f64) {
        let key =
            |p: [f64; 3]| -> [i64; 3] { std::array::from_fn(|a| (p[a] / tol).round() as i64) };
        let mut map: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        let mut new_id = vec![0u32; self.nodes.len()];
        let mut kept: Vec<[f64; 3]> = Vec::new();
        for (i, &p) in self.nodes.iter().enumerate() {
            let k = key(p);
            let mut found = None;
            'search: for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(list) = map.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) {
                            for &j in list {
                                let q = kept[j as usize];
                                let d = sub(p, q);
                                if dot(d, d).sqrt() <= tol {
                                    found = Some(j);
                                    break 'search;
                                }
                            }
                        }
                    }
                }
            }
            new_id[i] = match found {
                Some(j) => j,
                None => {
                    let j = kept.len() as u32;
                    kept.push(p);
                    map.entry(k).or_default().push(j);
                    j
                }
            };
        }
        self.nodes = kept;
        for el in &mut self.elems {
            for n in el.iter_mut() {
                *n = new_id[*n as usize];
            }
        }
        self.compact();
    }

    /// Drop nodes no element uses, renumbering in order of first use.
    pub fn compact(&mut self) {
        let mut used = vec![false; self.nodes.len()];
        for el in &self.elems {
            for &n in el {
                used[n as usize] = true;
            }
        }
        let mut new_id = vec![u32::MAX; self.nodes.len()];
        let mut nodes = Vec::new();
        for (i, &u) in used.iter().enumerate() {
            if u {
                new_id[i] = nodes.len() as u32;
                nodes.push(self.nodes[i]);
            }
        }
        self.nodes = nodes;
        for el in &mut self.elems {
            for n in el.iter_mut() {
                *n = new_id[*n as usize];
            }
        }
    }

    /// Keep the elements whose centroid satisfies `keep`, then snap nodes
    /// within `tol` of the given planes onto them exactly.
    pub fn select(&mut self, keep: impl Fn([f64; 3]) -> bool) {
        let elems: Vec<[u32; 8]> = (0..self.elems.len())
            .filter(|&e| keep(self.centroid(e)))
            .map(|e| self.elems[e])
            .collect();
        self.elems = elems;
        self.compact();
    }

    fn snap(&mut self, axis: usize, coord: f64, tol: f64) {
        for p in &mut self.nodes {
            if (p[axis] - coord).abs() <= tol {
                p[axis] = coord;
            }
        }
    }

    fn cut(&mut self, part: Part, c: [f64; 3], tol: f64) {
        if part == Part::Full {
            return;
        }
        self.select(|p| part.keeps(p, c));
        self.snap(0, c[0], tol);
        if part == Part::Quarter {
            self.snap(1, c[1], tol);
        }
    }

    /// Concatenate meshes (no welding); returns the mesh and each element's
    /// body id (the index of its source mesh).
    pub fn merge(parts: &[&HexMesh]) -> (HexMesh, Vec<u32>) {
        let mut out = HexMesh::default();
        let mut body = Vec::new();
        for (b, m) in parts.iter().enumerate() {
            let off = out.nodes.len() as u32;
            out.nodes.extend_from_slice(&m.nodes);
            out.elems
                .extend(m.elems.iter().map(|el| el.map(|n| n + off)));
            body.extend(std::iter::repeat_n(b as u32, m.elems.len()));
        }
        (out, body)
    }

    /// Move every node by `d`.
    pub fn translate(&mut self, d: [f64; 3]) {
        for p in &mut self.nodes {
            for a in 0..3 {
                p[a] += d[a];
            }
        }
    }

    /// Boundary faces (faces used by exactly one element), outward-oriented,
    /// in element order.
    pub fn boundary_faces(&self) -> Vec<[u32; 4]> {
        let nb = face_neighbours(&self.elems);
        let mut out = Vec::new();
        for (e, el) in self.elems.iter().enumerate() {
            for (f, lf) in HEX_FACES.iter().enumerate() {
                if nb[e][f] == u32::MAX {
                    out.push(lf.map(|i| el[i]));
                }
            }
        }
        out
    }

    /// Boundary faces whose four nodes all satisfy `pred`.
    pub fn faces_where(&self, pred: impl Fn([f64; 3]) -> bool) -> Vec<[u32; 4]> {
        self.boundary_faces()
            .into_iter()
            .filter(|f| f.iter().all(|&n| pred(self.nodes[n as usize])))
            .collect()
    }

    /// Nodes satisfying `pred`.
    pub fn nodes_where(&self, pred: impl Fn([f64; 3]) -> bool) -> Vec<u32> {
        (0..self.nodes.len() as u32)
            .filter(|&n| pred(self.nodes[n as usize]))
            .collect()
    }
}

/// For each element face, the element on the other side (`u32::MAX` if none).
pub fn face_neighbours(elems: &[[u32; 8]]) -> Vec<[u32; 6]> {
    let mut map: HashMap<[u32; 4], (u32, u8)> = HashMap::with_capacity(elems.len() * 3);
    let mut out = vec![[u32::MAX; 6]; elems.len()];
    for (e, el) in elems.iter().enumerate() {
        for (f, lf) in HEX_FACES.iter().enumerate() {
            let mut k = lf.map(|i| el[i]);
            k.sort_unstable();
            if let Some((e2, f2)) = map.remove(&k) {
                out[e][f] = e2;
                out[e2 as usize][f2 as usize] = e as u32;
            } else {
                map.insert(k, (e as u32, f as u8));
            }
        }
    }
    out
}

/// A structured block of `ni × nj × nk` elements with node positions from
/// `pos(i, j, k)`; orientation is fixed afterwards.
pub fn block(
    ni: usize,
    nj: usize,
    nk: usize,
    pos: impl Fn(usize, usize, usize) -> [f64; 3],
) -> HexMesh {
    let id = |i: usize, j: usize, k: usize| ((k * (nj + 1) + j) * (ni + 1) + i) as u32;
    let mut m = HexMesh::default();
    for k in 0..=nk {
        for j in 0..=nj {
            for i in 0..=ni {
                m.nodes.push(pos(i, j, k));
            }
        }
    }
    for k in 0..nk {
        for j in 0..nj {
            for i in 0..ni {
                m.elems.push([
                    id(i, j, k),
                    id(i + 1, j, k),
                    id(i + 1, j + 1, k),
                    id(i, j + 1, k),
                    id(i, j, k + 1),
                    id(i + 1, j, k + 1),
                    id(i + 1, j + 1, k + 1),
                    id(i, j + 1, k + 1),
                ]);
            }
        }
    }
    m.orient();
    m
}

/// Uniform box: `n[a]` elements over `ranges[a] = [lo, hi]`.
pub fn box_mesh(nx: usize, ny: usize, nz: usize, ranges: [[f64; 2]; 3]) -> HexMesh {
    let n = [nx, ny, nz];
    let coord = |a: usize, i: usize| {
        if i == n[a] {
            ranges[a][1]
        } else {
            ranges[a][0] + (ranges[a][1] - ranges[a][0]) * i as f64 / n[a] as f64
        }
    };
    block(nx, ny, nz, |i, j, k| {
        [coord(0, i), coord(1, j), coord(2, k)]
    })
}

/// 1D node coordinates on [lo, hi]: size `fine` within `extent` of `p`, then
/// geometric growth by `growth` per element away from `p`.
pub fn graded_1d(lo: f64, hi: f64, p: f64, fine: f64, extent: f64, growth: f64) -> Vec<f64> {
    // Element sizes leaving p in one direction, covering `len` exactly.
    let side = |len: f64| -> Vec<f64> {
        if len <= 0.0 {
            return Vec::new();
        }
        let n_fine = ((extent.min(len) / fine) - 1e-9).ceil().max(1.0) as usize;
        let fine_len = (n_fine as f64 * fine).min(len);
        let mut sizes = vec![fine_len / n_fine as f64; n_fine];
        let rest = len - fine_len;
        if rest > 1e-9 * len {
            let mut graded = Vec::new();
            let mut h = fine * growth;
            let mut sum = 0.0;
            while sum + h < rest {
                graded.push(h);
                sum += h;
                h *= growth;
            }
            // Absorb the remainder: stretch the last element or add one.
            let gap = rest - sum;
            if graded.is_empty() || gap > 0.5 * h {
                graded.push(gap.max(1e-12));
                sum += gap;
            } else {
                let s = rest / sum;
                for g in &mut graded {
                    *g *= s;
                }
                sum = rest;
            }
            debug_assert!((sum - rest).abs() <= 1e-9 * len);
            sizes.extend(graded);
        }
        sizes
    };
    let left = side(p - lo);
    let right = side(hi - p);
    let mut xs = vec![p];
    let mut x = p;
    for h in &left {
        x -= h;
        xs.push(x);
    }
    xs.reverse();
    *xs.first_mut().unwrap() = lo;
    let mut x = p;
    for h in &right {
        x += h;
        xs.push(x);
    }
    *xs.last_mut().unwrap() = hi;
    xs.dedup_by(|a, b| (*a - *b).abs() < 1e-12 * (hi - lo));
    xs
}

/// A box graded towards the impact point on its top face (z = z_max):
/// the centre of the top face for `Full`, (x0, cy) for `Half`, the corner
/// (x0, y0) for `Quarter` (the symmetry planes then are x = x0, y = y0).
pub fn graded_block(
    x_range: [f64; 2],
    y_range: [f64; 2],
    z_range: [f64; 2],
    fine_size: f64,
    fine_extent: f64,
    growth: f64,
    part: Part,
) -> HexMesh {
    let px = match part {
        Part::Full => 0.5 * (x_range[0] + x_range[1]),
        _ => x_range[0],
    };
    let py = match part {
        Part::Quarter => y_range[0],
        _ => 0.5 * (y_range[0] + y_range[1]),
    };
    let xs = graded_1d(x_range[0], x_range[1], px, fine_size, fine_extent, growth);
    let ys = graded_1d(y_range[0], y_range[1], py, fine_size, fine_extent, growth);
    let zs = graded_1d(
        z_range[0],
        z_range[1],
        z_range[1],
        fine_size,
        fine_extent,
        growth,
    );
    block(xs.len() - 1, ys.len() - 1, zs.len() - 1, |i, j, k| {
        [xs[i], ys[j], zs[k]]
    })
}

/// Parameters of a radial shell between the inner cube (size `h_in`) and
/// the sphere (size `h_out`): layer count and a grading that matches both.
fn shell_layers(depth: f64, h_in: f64, h_out: f64) -> (usize, impl Fn(f64) -> f64) {
    let h_mean = 0.5 * (h_in + h_out);
    let m = ((depth / h_mean).round() as usize).max(1);
    // t(s) = α s + (1 − α) s² has end slopes α and 2 − α; pick their ratio.
    let r = (h_out / h_in).clamp(0.5, 2.0);
    let alpha = 2.0 / (1.0 + r);
    (m, move |s: f64| alpha * s + (1.0 - alpha) * s * s)
}

/// O-grid ("butterfly") sphere: a central cube of `n` elements per edge and
/// six shells projected onto the sphere, no degenerate elements. `n` must be
/// even for `Half` and `Quarter`.
pub fn hex_sphere(center: [f64; 3], radius: f64, n: usize, part: Part) -> HexMesh {
    // Even for every part, so that a half or quarter model is exactly the
    // cut of the full one (model reductions are checked against it).
    let n = n.max(2).div_ceil(2) * 2;
    let a = 0.42 * radius; // half-edge of the central cube
    let h_in = 2.0 * a / n as f64;
    let h_out = std::f64::consts::FRAC_PI_2 * radius / n as f64;
    let (m, grade) = shell_layers(radius - a, h_in, h_out);
    let u = |i: usize| (2.0 * i as f64 - n as f64) / n as f64; // exactly 0 at i = n/2
    let mut blocks = vec![block(n, n, n, |i, j, k| [a * u(i), a * u(j), a * u(k)])];
    // Shell on the face with normal ±axis `ax`; (p, q) are the other two axes.
    for ax in 0..3 {
        for sign in [-1.0, 1.0] {
            let (p, q) = ((ax + 1) % 3, (ax + 2) % 3);
            blocks.push(block(n, n, m, |i, j, k| {
                let (su, sv) = (u(i), u(j));
                let mut inner = [0.0; 3];
                inner[ax] = sign * a;
                inner[p] = a * su;
                inner[q] = a * sv;
                // Equiangular projection keeps the outer cells near-uniform.
                let mut dir = [0.0; 3];
                dir[ax] = sign;
                dir[p] = (std::f64::consts::FRAC_PI_4 * su).tan();
                dir[q] = (std::f64::consts::FRAC_PI_4 * sv).tan();
                let norm = dot(dir, dir).sqrt();
                let outer = dir.map(|d| radius * d / norm);
                let t = if k == m {
                    1.0
                } else {
                    grade(k as f64 / m as f64)
                };
                std::array::from_fn(|c| (1.0 - t) * inner[c] + t * outer[c])
            }));
        }
    }
    let refs: Vec<&HexMesh> = blocks.iter().collect();
    let (mut mesh, _) = HexMesh::merge(&refs);
    mesh.weld(1e-9 * radius);
    mesh.orient();
    mesh.cut(part, [0.0; 3], 1e-9 * radius);
    mesh.translate(center);
    if part != Part::Full {
        // Translation may round: put cut-plane nodes back exactly.
        mesh.snap(0, center[0], 1e-9 * radius);
        if part == Part::Quarter {
            mesh.snap(1, center[1], 1e-9 * radius);
        }
    }
    mesh
}

/// Cylinder along +z from z = 0 to `length`, axis at x = y = 0, O-grid
/// cross-section with about `n_radial` elements from axis to surface.
pub fn cylinder(radius: f64, length: f64, n_radial: usize, n_axial: usize, part: Part) -> HexMesh {
    let nc = n_radial.div_ceil(2).max(1); // elements over the square's half-edge
    let m = n_radial.saturating_sub(nc).max(1);
    let n = 2 * nc;
    let a = radius * nc as f64 / (nc as f64 + m as f64 * 1.15);
    let h_in = 2.0 * a / n as f64;
    let h_out = std::f64::consts::FRAC_PI_2 * radius / n as f64;
    let r = (h_out / h_in).clamp(0.5, 2.0);
    let alpha = 2.0 / (1.0 + r);
    let grade = |s: f64| alpha * s + (1.0 - alpha) * s * s;
    let u = |i: usize| (2.0 * i as f64 - n as f64) / n as f64;
    let z = |k: usize| {
        if k == n_axial {
            length
        } else {
            length * k as f64 / n_axial as f64
        }
    };
    let mut blocks = vec![block(n, n, n_axial, |i, j, k| [a * u(i), a * u(j), z(k)])];
    for ax in 0..2 {
        for sign in [-1.0, 1.0] {
            let p = 1 - ax;
            blocks.push(block(n, m, n_axial, |i, j, k| {
                let su = u(i);
                let mut inner = [0.0; 2];
                inner[ax] = sign * a;
                inner[p] = a * su;
                let mut dir = [0.0; 2];
                dir[ax] = sign;
                dir[p] = (std::f64::consts::FRAC_PI_4 * su).tan();
                let norm = (dir[0] * dir[0] + dir[1] * dir[1]).sqrt();
                let t = if j == m {
                    1.0
                } else {
                    grade(j as f64 / m as f64)
                };
                let xy: [f64; 2] =
                    std::array::from_fn(|c| (1.0 - t) * inner[c] + t * radius * dir[c] / norm);
                [xy[0], xy[1], z(k)]
            }));
        }
    }
    let refs: Vec<&HexMesh> = blocks.iter().collect();
    let (mut mesh, _) = HexMesh::merge(&refs);
    mesh.weld(1e-9 * radius);
    mesh.orient();
    mesh.cut(part, [0.0; 3], 1e-9 * radius);
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graded_1d_covers_range() {
        let xs = graded_1d(0.0, 10.0, 0.0, 0.1, 1.0, 1.2);
        assert_eq!(xs[0], 0.0);
        assert_eq!(*xs.last().unwrap(), 10.0);
        assert!(xs.windows(2).all(|w| w[1] > w[0]));
        assert!((xs[1] - 0.1).abs() < 1e-12);
        let xs = graded_1d(-5.0, 5.0, 0.0, 0.1, 1.0, 1.2);
        assert!(xs.contains(&0.0));
    }
}
