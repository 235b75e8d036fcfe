//! Quad meshes in the (r, z) half-plane and the meshers for the scenes splat
//! needs: a half-disc (sphere cross-section), a graded substrate block and a
//! plain rectangle (columns, Taylor bars).

/// A quad mesh in (r, z). Elements are counter-clockwise in (r, z).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AxiMesh {
    pub nodes: Vec<[f64; 2]>,
    pub elems: Vec<[u32; 4]>,
}

/// Signed area of a quad (positive when counter-clockwise in (r, z)).
pub fn quad_area(p: &[[f64; 2]; 4]) -> f64 {
    0.5 * ((p[2][0] - p[0][0]) * (p[3][1] - p[1][1]) - (p[3][0] - p[1][0]) * (p[2][1] - p[0][1]))
}

/// Node positions at `1..=n` steps of a geometric sequence: steps of `fine`
/// up to `extent`, then growing by `growth` until `total` is reached; the
/// last step is stretched so the end lands exactly on `total`.
pub fn graded_coords(fine: f64, extent: f64, growth: f64, total: f64) -> Vec<f64> {
    assert!(fine > 0.0 && total > 0.0 && growth >= 1.0);
    let mut xs = vec![0.0];
    let mut pos = 0.0;
    let mut step = fine;
    while total - pos > 1e-12 * total {
        if pos + 0.5 * step >= extent {
            step *= growth;
        }
        let mut s = step.min(total - pos);
        // Avoid a sliver at the end: absorb a remainder shorter than half a step.
        if total - pos - s < 0.5 * step {
            s = total - pos;
        }
        pos += s;
        xs.push(pos);
    }
    *xs.last_mut().unwrap() = total;
    xs
}

impl AxiMesh {
    /// Tensor-product mesh on the given (ascending) r and z coordinates.
    pub fn tensor(rs: &[f64], zs: &[f64]) -> Self {
        let nr = rs.len();
        let mut nodes = Vec::with_capacity(nr * zs.len());
        for &z in zs {
            for &r in rs {
                nodes.push([r, z]);
            }
        }
        let mut elems = Vec::with_capacity((nr - 1) * (zs.len() - 1));
        for j in 0..zs.len() - 1 {
            for i in 0..nr - 1 {
                let n0 = (j * nr + i) as u32;
                let n3 = ((j + 1) * nr + i) as u32;
                elems.push([n0, n0 + 1, n3 + 1, n3]);
            }
        }
        AxiMesh { nodes, elems }
    }

    /// `nr × nz` uniform rectangle on [0, r_max] × [z0, z1].
    pub fn rect(nr: usize, nz: usize, r_max: f64, z0: f64, z1: f64) -> Self {
        let rs: Vec<f64> = (0..=nr).map(|i| r_max * i as f64 / nr as f64).collect();
        let zs: Vec<f64> = (0..=nz)
            .map(|j| z0 + (z1 - z0) * j as f64 / nz as f64)
            .collect();
        Self::tensor(&rs, &zs)
    }

    /// Substrate block [0, r_max] × [z_top − depth, z_top]: cells of
    /// `fine_size` within `fine_extent` of the axis and of the top surface,
    /// growing geometrically by `growth` outwards and downwards.
    pub fn graded_rect(
        r_max: f64,
        z_top: f64,
        depth: f64,
        fine_size: f64,
        fine_extent: f64,
        growth: f64,
    ) -> Self {
        let rs = graded_coords(fine_size, fine_extent, growth, r_max);
        let mut zs: Vec<f64> = graded_coords(fine_size, fine_extent, growth, depth)
            .iter()
            .map(|d| z_top - d)
            .collect();
        zs.reverse();
        let last = zs.len() - 1;
        zs[last] = z_top;
        Self::tensor(&rs, &zs)
    }

    /// Half-disc (r ≥ 0) of `radius` centred on the axis at `center_z`: the
    /// cross-section of a sphere. O-grid: a central rectangle [0, a] × [−a, a]
    /// plus a ring mapped onto the arc, about `n` elements along the radius.
    /// Axis nodes have r = 0 exactly; no element is degenerate.
    pub fn disc(center_z: f64, radius: f64, n: usize) -> Self {
        let n = n.max(2);
        let h = radius / n as f64;
        // m block cells per quarter arc: arc cells of about h.
        let m = ((std::f64::consts::PI * n as f64 / 4.0).round() as usize).max(1);
        let a = (0.8 * m as f64 * h).min(0.62 * radius);
        let k = (((radius - a) / h).round() as usize).max(1);
        let mut nodes = Vec::new();
        // Block grid (m+1) × (2m+1), uniform.
        let bid = |i: usize, j: usize| (j * (m + 1) + i) as u32;
        for j in 0..=2 * m {
            for i in 0..=m {
                let r = a * i as f64 / m as f64;
                let z = center_z - a + 2.0 * a * j as f64 / (2 * m) as f64;
                nodes.push([r, z]);
            }
        }
        let mut elems = Vec::new();
        for j in 0..2 * m {
            for i in 0..m {
                elems.push([bid(i, j), bid(i + 1, j), bid(i + 1, j + 1), bid(i, j + 1)]);
            }
        }
        // Block boundary path (bottom, right, top), 4m + 1 points.
        let mut path: Vec<u32> = Vec::with_capacity(4 * m + 1);
        path.extend((0..=m).map(|i| bid(i, 0)));
        path.extend((1..=2 * m).map(|j| bid(m, j)));
        path.extend((0..m).rev().map(|i| bid(i, 2 * m)));
        // Ring layers l = 1..=k between the path and the arc.
        let np = path.len();
        let mut ring = vec![path.clone()];
        for l in 1..=k {
            let s = l as f64 / k as f64;
            let mut layer = Vec::with_capacity(np);
            for (jp, &pn) in path.iter().enumerate() {
                let th = -std::f64::consts::FRAC_PI_2
                    + std::f64::consts::PI * jp as f64 / (np - 1) as f64;
                let p = nodes[pn as usize];
                let q = [radius * th.cos(), center_z + radius * th.sin()];
                let mut x = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])];
                if jp == 0 || jp == np - 1 {
                    x[0] = 0.0; // exactly on the axis
                }
                layer.push(nodes.len() as u32);
                nodes.push(x);
            }
            ring.push(layer);
        }
        for l in 0..k {
            for jp in 0..np - 1 {
                elems.push([
                    ring[l][jp],
                    ring[l + 1][jp],
                    ring[l + 1][jp + 1],
                    ring[l][jp + 1],
                ]);
            }
        }
        AxiMesh { nodes, elems }
    }

    /// Check every element has positive area; returns the first bad element.
    pub fn check(&self) -> Result<(), String> {
        for (e, q) in self.elems.iter().enumerate() {
            let p = q.map(|i| self.nodes[i as usize]);
            let a = quad_area(&p);
            if a.is_nan() || a <= 0.0 {
                return Err(format!("element {e} has area {a:.3e} (nodes {q:?})"));
            }
            if p.iter().any(|x| x[0] < 0.0) {
                return Err(format!("element {e} has a node at r < 0"));
            }
        }
        Ok(())
    }

    /// Smallest element edge length.
    pub fn min_edge(&self) -> f64 {
        let mut h = f64::INFINITY;
        for q in &self.elems {
            for k in 0..4 {
                let a = self.nodes[q[k] as usize];
                let b = self.nodes[q[(k + 1) % 4] as usize];
                h = h.min(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt());
            }
        }
        h
    }

    /// Concatenate meshes (no nodes shared); returns the mesh and each element's part index.
    pub fn merge(parts: &[AxiMesh]) -> (AxiMesh, Vec<u32>) {
        let mut out = AxiMesh::default();
        let mut body = Vec::new();
        for (b, p) in parts.iter().enumerate() {
            let off = out.nodes.len() as u32;
            out.nodes.extend_from_slice(&p.nodes);
            out.elems.extend(p.elems.iter().map(|q| q.map(|i| i + off)));
            body.extend(std::iter::repeat_n(b as u32, p.elems.len()));
        }
        (out, body)
    }

    /// Total area of the mesh (for tests).
    pub fn area(&self) -> f64 {
        self.elems
            .iter()
            .map(|q| quad_area(&q.map(|i| self.nodes[i as usize])))
            .sum()
    }

    /// Revolved volume per radian, Σ ∫ r dA.
    pub fn volume_per_radian(&self) -> f64 {
        self.elems
            .iter()
            .map(|q| super::element::geometry(&q.map(|i| self.nodes[i as usize])).vol)
            .sum()
    }

    /// Nodes whose coordinate `axis` (0 = r, 1 = z) equals `value` within `tol`.
    pub fn nodes_on(&self, axis: usize, value: f64, tol: f64) -> Vec<u32> {
        (0..self.nodes.len() as u32)
            .filter(|&i| (self.nodes[i as usize][axis] - value).abs() <= tol)
            .collect()
    }
}

/// Boundary edges of the live elements `elems` (edges used by exactly one of
/// them), oriented as in their element (so the outward normal is
/// (Δz, −Δr)/L), in element order, each with its element index.
pub fn boundary_edges(elems: &[[u32; 4]], live: impl Fn(usize) -> bool) -> Vec<([u32; 2], u32)> {
    let mut count: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    for (e, q) in elems.iter().enumerate() {
        if !live(e) {
            continue;
        }
        for k in 0..4 {
            let (a, b) = (q[k], q[(k + 1) % 4]);
            *count.entry((a.min(b), a.max(b))).or_insert(0) += 1;
        }
    }
    let mut out = Vec::new();
    for (e, q) in elems.iter().enumerate() {
        if !live(e) {
            continue;
        }
        for k in 0..4 {
            let (a, b) = (q[k], q[(k + 1) % 4]);
            if count[&(a.min(b), a.max(b))] == 1 {
                out.push(([a, b], e as u32));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disc_is_valid_and_has_the_right_area() {
        for n in [4, 10, 24] {
            let m = AxiMesh::disc(1.0, 0.5, n);
            m.check().unwrap();
            let exact = std::f64::consts::PI * 0.25 / 2.0;
            let err = (m.area() - exact).abs() / exact;
            println!(
                "disc n={n}: {} elems, area error {err:.2e} (tol 2e-2)",
                m.elems.len()
            );
            assert!(err < 2e-2);
            assert!(m.nodes.iter().all(|p| p[0] >= 0.0));
        }
    }

    #[test]
    fn graded_rect_spans_its_box() {
        let m = AxiMesh::graded_rect(100e-6, 0.0, 80e-6, 1e-6, 20e-6, 1.1);
        m.check().unwrap();
        let err = (m.area() - 100e-6 * 80e-6).abs() / (100e-6 * 80e-6);
        println!("graded rect: {} elems, area error {err:.2e}", m.elems.len());
        assert!(err < 1e-12);
        let rs = graded_coords(1e-6, 20e-6, 1.1, 100e-6);
        assert!((rs[1] - 1e-6).abs() < 1e-15 && *rs.last().unwrap() == 100e-6);
    }
}
