//! Frictionless kinematic contact between bodies in the (r, z) plane:
//! symmetric node-to-segment (each body's surface nodes against the other's
//! surface segments), evaluated serially in a fixed order so it is
//! deterministic.
//!
//! Why kinematic and not penalty: a penalty spring soft enough to be stable
//! for Fe on Al lets a node sink most of an element at 10 GPa, and a node
//! found already deep (segment switch, strip entry) is pushed out by a force
//! that did no work on the way in, so the contact *adds* energy. Here the
//! predicted end-of-step positions are checked instead, and each penetrating
//! slave node and its master segment get equal and opposite normal impulses
//! P n, −(1−ξ) P n, −ξ P n that bring the linearised gap to zero
//! (P = −g / (dt Σ w²/m)): a perfectly inelastic normal collision of the
//! node with the segment point. Momentum is conserved to rounding, the
//! impulse is compressive only (P ≥ 0, so release is free), and the work is
//! booked exactly as the kinetic-energy change it causes; it is dissipative
//! (the normal approach velocity of an arriving node is removed), apart from
//! the tiny second-order residual gaps it closes.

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
        s.nodes = nodes;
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
}

/// Contact between two bodies.
#[derive(Debug, Clone)]
pub struct ContactPair {
    pub body_a: u32,
    pub body_b: u32,
}

/// One active node-to-segment constraint of the current step.
#[derive(Debug, Clone, Copy)]
struct Constraint {
    slave: u32,
    seg: [u32; 2],
    /// Segment parameter of the slave's projection, clamped to [0, 1].
    xi: f64,
    /// Master outward unit normal at detection.
    nrm: [f64; 2],
    /// 1 / effective mass along `nrm`: Σ w² / m over the free directions.
    inv_m: f64,
    /// The gap the constraint allows at the end of the step (≤ 0).
    g_target: f64,
    /// Accumulated impulse (≥ 0), per radian.
    p: f64,
}

/// Scratch for one evaluation (no state survives a step).
#[derive(Debug, Clone, Default)]
pub struct ContactScratch {
    cand: Vec<u32>,
    cons: Vec<Constraint>,
    /// Nodes that took part in a constraint this step (sorted, unique after [`resolve`]).
    pub touched: Vec<u32>,
    /// Velocities of `touched` before the impulses.
    v_pred: Vec<[f64; 2]>,
}

impl ContactScratch {
    pub fn clear(&mut self) {
        self.cons.clear();
        self.touched.clear();
    }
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

/// Whether `p` lies inside the quad with corners `x` (any shape, also a
/// non-convex chevron): the crossing-number test.
fn inside_quad(x: &[[f64; 2]; 4], p: [f64; 2]) -> bool {
    let mut inside = false;
    for k in 0..4 {
        let (a, b) = (x[k], x[(k + 1) & 3]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let r = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < r {
                inside = !inside;
            }
        }
    }
    inside
}

fn overlaps(a: &[f64; 4], b: &[f64; 4], pad: f64) -> bool {
    a[0] - pad <= b[2] && b[0] - pad <= a[2] && a[1] - pad <= b[3] && b[1] - pad <= a[3]
}

/// Direction mask of a node: bit 1 holds r, bit 2 holds z.
fn free(fix: u8) -> [f64; 2] {
    [
        if fix & 1 != 0 { 0.0 } else { 1.0 },
        if fix & 2 != 0 { 0.0 } else { 1.0 },
    ]
}

/// Finds the slave nodes of `slave` that penetrate segments of `master` at
/// the predicted positions `x` and adds a constraint for each. A node that
/// was outside at the start of the step (positions `x_old`, same segment
/// point and normal) is stopped on the segment. One already inside (a
/// linearisation residual, or a node that reached a new segment below its
/// surface) is only kept from going deeper and eased out by at most 2.5 % of
/// its depth and 0.25 % of the segment's element thickness per step (faster
/// recovery put more energy in; none left nodes inside): closing a
/// gap g in one step would throw it out at g/dt (tens of km/s for an element
/// thickness) and create energy from nothing.
#[allow(clippy::too_many_arguments)]
pub fn detect(
    slave: &Surface,
    master: &Surface,
    elems: &[[u32; 4]],
    x: &[[f64; 2]],
    x_old: &[[f64; 2]],
    mass: &[f64],
    fix: &[u8],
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
    // Deepest penetration recognised at the predicted positions, and at the
    // start of the step, in element thicknesses. The constraint keeps real
    // penetrations to a linearisation residual, so a node deeper than this
    // is a false match (a node behind a folded or sliding side face).
    const MAX_DEPTH: f64 = 0.5;
    const MAX_DEPTH_OLD: f64 = 0.3;
    // Scale of the push-out of nodes already inside (see above).
    const PUSH_OUT: f64 = 0.25;
    for &n in &slave.nodes {
        let s = x[n as usize];
        if s[0] < bm[0] - pad || s[0] > bm[2] + pad || s[1] < bm[1] - pad || s[1] > bm[3] + pad {
            continue;
        }
        // Whether the node lies inside the master body's surface layer: in
        // one of the elements that own the candidate segments. A node there
        // has penetrated whatever the element's shape, while the strip test
        // below fails for a sheared crater-rim element, whose side edges lie
        // almost along its segment, and at a corner where the node has slid
        // past the end of one segment under the next.
        // Evaluated only when a strip test fails, since it visits every
        // candidate element.
        let mut in_body: Option<bool> = None;
        let mut body_test = || {
            *in_body.get_or_insert_with(|| {
                scratch.cand.iter().any(|&k| {
                    let q = elems[master.seg_elem[k as usize] as usize];
                    inside_quad(&q.map(|i| x[i as usize]), s)
                })
            })
        };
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
            ) && !body_test()
            {
                continue;
            }
            if best.is_none_or(|b| g > b.1) {
                best = Some((k, g, xi.clamp(0.0, 1.0), nrm));
            }
        }
        if let Some((k, _, xi, nrm)) = best {
            let seg = master.segs[k as usize];
            let mut inv_m = 0.0;
            for (node, w) in [(n, 1.0), (seg[0], 1.0 - xi), (seg[1], xi)] {
                let m = mass[node as usize];
                if m > 0.0 {
                    let f = free(fix[node as usize]);
                    inv_m += w * w * (f[0] * nrm[0] * nrm[0] + f[1] * nrm[1] * nrm[1]) / m;
                }
            }
            let (a, b) = (x_old[seg[0] as usize], x_old[seg[1] as usize]);
            let so = x_old[n as usize];
            let g_old = (so[0] - (1.0 - xi) * a[0] - xi * b[0]) * nrm[0]
                + (so[1] - (1.0 - xi) * a[1] - xi * b[1]) * nrm[1];
            if g_old < -MAX_DEPTH_OLD * master.seg_h[k as usize] {
                continue;
            }
            let g_target = if g_old >= 0.0 {
                0.0
            } else {
                g_old + PUSH_OUT * (0.1 * -g_old).min(0.01 * master.seg_h[k as usize])
            };
            if inv_m > 0.0 && mass[n as usize] > 0.0 {
                scratch.cons.push(Constraint {
                    slave: n,
                    seg,
                    xi,
                    nrm,
                    inv_m,
                    g_target,
                    p: 0.0,
                });
                scratch.touched.extend_from_slice(&[n, seg[0], seg[1]]);
            }
        }
    }
}

/// Resolves the detected constraints by projected Gauss–Seidel sweeps in a
/// fixed order (each sweep brings each linearised gap to zero with the
/// accumulated impulse kept ≥ 0), updating the predicted velocities `v` and
/// positions `x`. Returns the work done on the nodes, Σ m Δv · (v_old + v_new)/2
/// with `v_old` the velocities of the previous half step (with the rest of the
/// central-difference work terms this books the kinetic-energy change
/// exactly), and the change of kinetic energy it made.
pub fn resolve(
    x: &mut [[f64; 2]],
    v: &mut [[f64; 2]],
    v_old: &[[f64; 2]],
    mass: &[f64],
    fix: &[u8],
    dt: f64,
    scratch: &mut ContactScratch,
) -> (f64, f64) {
    scratch.touched.sort_unstable();
    scratch.touched.dedup();
    if scratch.cons.is_empty() {
        return (0.0, 0.0);
    }
    scratch.v_pred.clear();
    scratch
        .v_pred
        .extend(scratch.touched.iter().map(|&n| v[n as usize]));
    const SWEEPS: usize = 12;
    for _ in 0..SWEEPS {
        let mut moved = 0.0_f64;
        for c in scratch.cons.iter_mut() {
            let (s, a, b) = (c.slave as usize, c.seg[0] as usize, c.seg[1] as usize);
            let xm = [
                (1.0 - c.xi) * x[a][0] + c.xi * x[b][0],
                (1.0 - c.xi) * x[a][1] + c.xi * x[b][1],
            ];
            let g = (x[s][0] - xm[0]) * c.nrm[0] + (x[s][1] - xm[1]) * c.nrm[1];
            let p_new = (c.p - (g - c.g_target) / (dt * c.inv_m)).max(0.0);
            let dp = p_new - c.p;
            if dp == 0.0 {
                continue;
            }
            c.p = p_new;
            moved = moved.max((dp * c.inv_m * dt).abs());
            for (node, w) in [(s, 1.0), (a, -(1.0 - c.xi)), (b, -c.xi)] {
                let f = free(fix[node]);
                let m = mass[node];
                if m <= 0.0 {
                    continue;
                }
                for d in 0..2 {
                    let dv = f[d] * w * dp * c.nrm[d] / m;
                    v[node][d] += dv;
                    x[node][d] += dt * dv;
                }
            }
        }
        // A fixed sweep count keeps the result independent of tolerances;
        // stop early only when nothing changed at all.
        if moved == 0.0 {
            break;
        }
    }
    let (mut w, mut d_ke) = (0.0, 0.0);
    for (k, &n) in scratch.touched.iter().enumerate() {
        let i = n as usize;
        let (p, u, o) = (scratch.v_pred[k], v[i], v_old[i]);
        let m = mass[i];
        w += m * ((u[0] - p[0]) * 0.5 * (o[0] + u[0]) + (u[1] - p[1]) * 0.5 * (o[1] + u[1]));
        d_ke += 0.5 * m * (u[0] * u[0] + u[1] * u[1] - p[0] * p[0] - p[1] * p[1]);
    }
    (w, d_ke)
}
