//! Frictionless penalty contact between bodies in the (r, z) plane:
//! symmetric node-to-segment (each body's surface nodes against the other's
//! surface segments), evaluated serially in a fixed order so it is
//! deterministic. Forces are per radian.

use super::mesh::boundary_edges;

/// The outer surface of one body: boundary segments of its live elements,
/// without the segments lying on the axis.
#[derive(Debug, Clone, Default)]
pub struct Surface {
    /// Oriented so the outward normal is (Δz, −Δr)/L.
    pub segs: Vec<[u32; 2]>,
    /// Thickness of the segment's element normal to it (A/L, initial mesh).
    pub seg_h: Vec<f64>,
    /// The element each segment bounds.
    pub seg_elem: Vec<u32>,
    pub nodes: Vec<u32>,
    /// Up to two surface segments at each surface node (u32::MAX: none).
    pub node_segs: Vec<[u32; 2]>,
}

impl Surface {
    pub fn build(
        elems: &[[u32; 4]],
        x0: &[[f64; 2]],
        on_axis: &[bool],
        live: impl Fn(usize) -> bool,
    ) -> Surface {
        let mut s = Surface::default();
        for (seg, e) in boundary_edges(elems, live) {
            if on_axis[seg[0] as usize] && on_axis[seg[1] as usize] {
                continue;
            }
            let q = elems[e as usize].map(|i| x0[i as usize]);
            let a = super::mesh::quad_area(&q);
            let (p, r) = (x0[seg[0] as usize], x0[seg[1] as usize]);
            let l = ((r[0] - p[0]).powi(2) + (r[1] - p[1]).powi(2)).sqrt();
            s.segs.push(seg);
            s.seg_h.push(a / l);
            s.seg_elem.push(e);
        }
        let mut nodes: Vec<u32> = s.segs.iter().flatten().copied().collect();
        nodes.sort_unstable();
        nodes.dedup();
        let mut node_segs = vec![[u32::MAX; 2]; nodes.len()];
        for (k, seg) in s.segs.iter().enumerate() {
            for &n in seg {
                let i = nodes.binary_search(&n).unwrap();
                let slot = if node_segs[i][0] == u32::MAX { 0 } else { 1 };
                node_segs[i][slot] = k as u32;
            }
        }
        s.nodes = nodes;
        s.node_segs = node_segs;
        s
    }

    fn bbox(&self, x: &[[f64; 2]]) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for &n in &self.nodes {
            let p = x[n as usize];
            b[0] = b[0].min(p[0]);
            b[1] = b[1].min(p[1]);
            b[2] = b[2].max(p[0]);
            b[3] = b[3].max(p[1]);
        }
        b
    }

    fn max_h(&self) -> f64 {
        self.seg_h.iter().fold(0.0, |a, &b| a.max(b))
    }

    /// Per-radian tributary area of surface node `i` facing a master normal
    /// `nm`: Σ over its segments of ∫ N_i r ds = L (2 r_i + r_other)/6
    /// (consistent with the element's volume gradient and the mass lumping,
    /// so a uniform contact pressure gives a uniform acceleration), each
    /// projected on `nm` so a side face meeting the contact edge adds nothing.
    fn tributary(&self, i: usize, x: &[[f64; 2]], nm: [f64; 2]) -> f64 {
        let n = self.nodes[i];
        let mut w = 0.0;
        for &k in &self.node_segs[i] {
            if k == u32::MAX {
                continue;
            }
            let seg = self.segs[k as usize];
            let (a, b) = (x[seg[0] as usize], x[seg[1] as usize]);
            let t = [b[0] - a[0], b[1] - a[1]];
            let l = (t[0] * t[0] + t[1] * t[1]).sqrt();
            let facing = (-(t[1] * nm[0] - t[0] * nm[1]) / l).max(0.0);
            let other = if seg[0] == n { b } else { a };
            let p = x[n as usize];
            w += facing * l * (2.0 * p[0] + other[0]) / 6.0;
        }
        w
    }
}

/// Contact between two bodies with penalty scale `k_scale` = penalty × bulk modulus (Pa).
#[derive(Debug, Clone)]
pub struct ContactPair {
    pub body_a: u32,
    pub body_b: u32,
    pub k_scale: f64,
}

/// Scratch for one evaluation; forces are accumulated into a caller array.
#[derive(Debug, Clone, Default)]
pub struct ContactScratch {
    cand: Vec<u32>,
    /// Nodes that received a contact force this step (may repeat).
    pub touched: Vec<u32>,
}

/// Whether `p` lies on the inner side of the two edges of the
/// counter-clockwise quad (coordinates `x`, nodes `q`) that meet the edge
/// `seg`, allowing `tol`.
fn inside_strip(x: &[[f64; 2]; 4], q: &[u32; 4], seg: [u32; 2], p: [f64; 2], tol: f64) -> bool {
    let j = q.iter().position(|&n| n == seg[0]).unwrap_or(0);
    [(j + 3) & 3, (j + 1) & 3].iter().all(|&k| {
        let (a, b) = (x[k], x[(k + 1) & 3]);
        let t = [b[0] - a[0], b[1] - a[1]];
        let l = (t[0] * t[0] + t[1] * t[1]).sqrt();
        // Signed distance to the left of edge a→b (inside for a CCW quad).
        (t[0] * (p[1] - a[1]) - t[1] * (p[0] - a[0])) / l >= -tol
    })
}

fn overlaps(a: &[f64; 4], b: &[f64; 4], pad: f64) -> bool {
    a[0] - pad <= b[2] && b[0] - pad <= a[2] && a[1] - pad <= b[3] && b[1] - pad <= a[3]
}

/// Slave nodes of `slave` against segments of `master`: adds penalty forces
/// to `force` and records touched nodes.
#[allow(clippy::too_many_arguments)]
pub fn node_to_segment(
    slave: &Surface,
    master: &Surface,
    elems: &[[u32; 4]],
    k_scale: f64,
    x: &[[f64; 2]],
    mass: &[f64],
    dt: f64,
    force: &mut [[f64; 2]],
    scratch: &mut ContactScratch,
) {
    if slave.nodes.is_empty() || master.segs.is_empty() {
        return;
    }
    let pad = master.max_h();
    let bs = slave.bbox(x);
    let bm = master.bbox(x);
    if !overlaps(&bs, &bm, pad) {
        return;
    }
    scratch.cand.clear();
    for (k, seg) in master.segs.iter().enumerate() {
        let (p, q) = (x[seg[0] as usize], x[seg[1] as usize]);
        let sb = [
            p[0].min(q[0]),
            p[1].min(q[1]),
            p[0].max(q[0]),
            p[1].max(q[1]),
        ];
        if overlaps(&sb, &bs, master.seg_h[k]) {
            scratch.cand.push(k as u32);
        }
    }
    if scratch.cand.is_empty() {
        return;
    }
    const XI_TOL: f64 = 0.02;
    // Deepest penetration still recognised, in element thicknesses.
    const MAX_DEPTH: f64 = 2.0;
    for (i, &n) in slave.nodes.iter().enumerate() {
        let s = x[n as usize];
        if s[0] < bm[0] - pad || s[0] > bm[2] + pad || s[1] < bm[1] - pad || s[1] > bm[3] + pad {
            continue;
        }
        // Best segment: penetrated, projection inside, least penetration.
        let mut best: Option<(u32, f64, f64, [f64; 2])> = None;
        for &k in &scratch.cand {
            let seg = master.segs[k as usize];
            if seg[0] == n || seg[1] == n {
                continue;
            }
            let (p, q) = (x[seg[0] as usize], x[seg[1] as usize]);
            let t = [q[0] - p[0], q[1] - p[1]];
            let l2 = t[0] * t[0] + t[1] * t[1];
            let l = l2.sqrt();
            let d = [s[0] - p[0], s[1] - p[1]];
            let xi = (d[0] * t[0] + d[1] * t[1]) / l2;
            if !(-XI_TOL..=1.0 + XI_TOL).contains(&xi) {
                continue;
            }
            let nrm = [t[1] / l, -t[0] / l];
            let g = d[0] * nrm[0] + d[1] * nrm[1];
            if g >= 0.0 || g < -MAX_DEPTH * master.seg_h[k as usize] {
                continue;
            }
            // Only a node inside the strip swept inwards from the segment
            // between its element's two side edges has penetrated it: this
            // rejects nodes merely "behind" a side face of the other body,
            // yet keeps nodes that went deeper than the first element.
            let q = elems[master.seg_elem[k as usize] as usize];
            if !inside_strip(
                &q.map(|i| x[i as usize]),
                &q,
                seg,
                s,
                1e-6 * master.seg_h[k as usize],
            ) {
                continue;
            }
            if best.is_none_or(|b| g > b.1) {
                best = Some((k, g, xi.clamp(0.0, 1.0), nrm));
            }
        }
        if let Some((k, g, xi, nrm)) = best {
            let h = master.seg_h[k as usize];
            let seg = master.segs[k as usize];
            // Penalty k_scale · tributary / h, capped so the two-mass spring
            // stays well inside the explicit stability limit:
            // k (1/m_s + 1/m_m) dt² ≤ 0.5 (ω dt ≤ 0.7).
            let m_m = (1.0 - xi) * mass[seg[0] as usize] + xi * mass[seg[1] as usize];
            let m_s = mass[n as usize];
            let inv_m = 1.0 / m_s.max(1e-300) + 1.0 / m_m.max(1e-300);
            let kk = (k_scale * slave.tributary(i, x, nrm) / h).min(0.5 / (inv_m * dt * dt));
            let fmag = -kk * g;
            let f = [fmag * nrm[0], fmag * nrm[1]];
            force[n as usize][0] += f[0];
            force[n as usize][1] += f[1];
            for (node, w) in [(seg[0], 1.0 - xi), (seg[1], xi)] {
                force[node as usize][0] -= w * f[0];
                force[node as usize][1] -= w * f[1];
            }
            scratch.touched.extend_from_slice(&[n, seg[0], seg[1]]);
        }
    }
}
