//! Frictionless penalty contact, symmetric node-to-surface between bodies.
//!
//! Each pair (A, B) is treated twice: A's surface nodes against B's exterior
//! faces and B's nodes against A's faces. The penalty stiffness of a master
//! face is `k = contact_penalty · K · A² / V` of its element (LS-DYNA style).
//! Candidate (node, face) pairs come from a cell grid, rebuilt when nodes
//! may have moved more than the search margin. Every stage is a map over a
//! fixed-order list followed by a serial gather, so results do not depend on
//! the thread count.
//!
//! Initial penetration (LS-DYNA's IGNORE): a pair found with the node
//! already behind the face, at the start, behind a face that erosion has
//! just exposed, as a node that erosion has just brought to the surface, or
//! deeper than one step's approach could take it, stores that penetration
//! as an offset. The pair resists only penetration beyond the offset, and
//! the offset follows the node out (`offset = min(offset, penetration)`), so
//! the contact never pushes a node out with energy it did not store. A node
//! keeps its offset while it stays in contact with the same master body,
//! across faces and rebuilds, unless its face is a newly exposed one.

use rayon::prelude::*;

use crate::hex::element::b_matrix;
use crate::hex::mesh::HEX_FACES;

/// One exterior face of a body, with its penalty data.
#[derive(Debug, Clone, Copy)]
pub struct Face {
    pub nodes: [u32; 4],
    pub stiffness: f64,
    /// Penetrations deeper than this are ignored (element thickness), m.
    pub depth: f64,
    /// Exposed by the last surface rebuild, not yet seen by a contact pass.
    pub fresh: bool,
}

/// A node in contact this step.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    pub slave: u32,
    pub masters: [u32; 4],
    pub weights: [f64; 4],
    /// Force on the slave node; the masters get −weights·force.
    pub force: [f64; 3],
    /// Penetration the pair does not resist (initial penetration), m.
    pub offset: f64,
    /// The pair was not in contact at the last step.
    pub new_pair: bool,
}

/// A slave node in contact at the last step, with the penetration offset
/// it carries into the next (whichever face it then meets).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    pub slave: u32,
    pub offset: f64,
}

/// Surfaces of one body.
#[derive(Debug, Clone, Default)]
struct Surface {
    faces: Vec<Face>,
    nodes: Vec<u32>,
    /// Some face is fresh.
    fresh: bool,
}

impl Surface {
    fn mark_fresh(&mut self) {
        self.fresh = self.faces.iter().any(|f| f.fresh);
    }
}

/// Candidates of one pass (slave body → master body), CSR by slave node.
#[derive(Debug, Clone, Default)]
struct Pass {
    master_body: u32,
    slaves: Vec<u32>,
    start: Vec<u32>,
    faces: Vec<u32>,
}

#[derive(Debug, Clone, Default)]
pub struct Contact {
    pairs: Vec<(u32, u32)>,
    surfaces: Vec<Surface>,
    passes: Vec<Pass>,
    /// Search margin, m.
    margin: f64,
    /// Bound on any node's travel since the last candidate rebuild, m.
    travel: f64,
    /// Per-node scale of the slave force: ½ per symmetry plane the node
    /// lies on, since such a node carries that fraction of its full-model mass.
    pub node_scale: Vec<f64>,
    pub hits: Vec<Hit>,
    hits_pass: Vec<Option<Hit>>,
    pub rebuilds: u64,
    /// Every surface node, sorted: the candidate search reads only these.
    cand_nodes: Vec<u32>,
    /// Positions of `cand_nodes` at the last candidate rebuild: the
    /// candidates are a pure function of them, so a checkpoint stores them
    /// and not the lists.
    x_cand: Vec<[f64; 3]>,
    /// Per pass, the pairs in contact at the last step, by slave node.
    tracks: Vec<Vec<Track>>,
    tracks_scratch: Vec<Track>,
    /// Surface nodes the last rebuild exposed (sorted), not yet seen by a pass.
    fresh_nodes: Vec<u32>,
    /// Bound on any node's travel in the last step, m: a pair first seen
    /// deeper than a few times this was behind its face before the step.
    step_travel: f64,
    /// Pairs that began with a nonzero offset, and the largest such offset (m).
    pub initial_pairs: u64,
    pub max_initial_offset: f64,
}

/// What a checkpoint needs from the contact: the face data fixed at the
/// last surface rebuild (stiffness and depth came from the geometry of that
/// moment), the travel bound and the positions of the last candidate search.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ContactState {
    /// Per face, body by body: 4 node ids.
    pub face_nodes: Vec<u64>,
    /// Per face: stiffness, depth.
    pub face_data: Vec<f64>,
    pub travel: f64,
    pub rebuilds: u64,
    /// Positions of the surface nodes (ascending node id) at the last search.
    pub x_cand: Vec<[f64; 3]>,
    /// Nodes in contact at the last step: per node, its pass and id.
    pub track_ids: Vec<u64>,
    /// Their penetration offsets, m.
    pub track_offsets: Vec<f64>,
    /// Indices (in face order) of the faces the last rebuild exposed.
    pub fresh_faces: Vec<u64>,
    pub fresh_nodes: Vec<u64>,
    /// step travel, largest initial offset.
    pub ignore_data: [f64; 2],
    pub initial_pairs: u64,
}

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

/// Everything the contact needs to know about the model.
pub struct ContactInput<'a> {
    pub conn: &'a [[u32; 8]],
    pub elem_body: &'a [u32],
    pub live: &'a dyn Fn(usize) -> bool,
    pub neighbours: &'a [[u32; 6]],
    pub x: &'a [[f64; 3]],
    /// Bulk modulus of each body's material, Pa.
    pub bulk: &'a [f64],
    pub penalty: f64,
    /// Faces lying on a symmetry plane are not contact surfaces.
    pub on_symmetry: &'a dyn Fn(&[u32; 4]) -> bool,
}

impl Contact {
    pub fn new(pairs: Vec<(u32, u32)>) -> Self {
        Contact {
            tracks: vec![Vec::new(); 2 * pairs.len()],
            pairs,
            ..Default::default()
        }
    }

    pub fn is_active(&self) -> bool {
        !self.pairs.is_empty()
    }

    /// Rebuild exterior faces of the bodies in contact (at start and after
    /// erosion), then the candidate lists. A face that was already exterior
    /// keeps its stiffness and depth: recomputed from the deformed geometry,
    /// a flattened interface element's `A²/V` would make the contact many
    /// times stiffer at once, beyond the explicit step's stability (the
    /// coupled 500 m/s case at 32 across blew up the step after a rim
    /// element eroded 10 µm away). Only newly exposed faces take the
    /// current geometry's values. Newly exposed faces and surface nodes are
    /// marked fresh for the next pass (which stores their initial
    /// penetrations); faces and nodes still fresh from an earlier rebuild
    /// no pass has seen stay fresh.
    pub fn rebuild_surfaces(&mut self, inp: &ContactInput) {
        if !self.is_active() {
            return;
        }
        let old: std::collections::HashMap<[u32; 4], (f64, f64, bool)> = self
            .surfaces
            .iter()
            .flat_map(|s| &s.faces)
            .map(|f| (f.nodes, (f.stiffness, f.depth, f.fresh)))
            .collect();
        self.surfaces = self.build_surfaces(inp);
        for f in self.surfaces.iter_mut().flat_map(|s| &mut s.faces) {
            if let Some(&(k, d, fresh)) = old.get(&f.nodes) {
                f.stiffness = k;
                f.depth = d;
                f.fresh = fresh;
            }
        }
        self.surfaces.iter_mut().for_each(Surface::mark_fresh);
        let old_nodes = std::mem::take(&mut self.cand_nodes);
        let old_fresh = std::mem::take(&mut self.fresh_nodes);
        self.set_margin();
        self.set_cand_nodes();
        self.fresh_nodes = self
            .cand_nodes
            .iter()
            .copied()
            .filter(|n| old_nodes.binary_search(n).is_err() || old_fresh.binary_search(n).is_ok())
            .collect();
        self.rebuild_candidates(inp.x);
    }

    fn set_cand_nodes(&mut self) {
        self.cand_nodes = self
            .surfaces
            .iter()
            .flat_map(|s| &s.nodes)
            .copied()
            .collect();
        self.cand_nodes.sort_unstable();
        self.cand_nodes.dedup();
    }

    /// The state a checkpoint must store (see [`ContactState`]).
    pub fn save(&self) -> ContactState {
        let mut st = ContactState {
            travel: self.travel,
            rebuilds: self.rebuilds,
            x_cand: self.x_cand.clone(),
            ..Default::default()
        };
        for (k, f) in self.surfaces.iter().flat_map(|s| &s.faces).enumerate() {
            st.face_nodes.extend(f.nodes.map(u64::from));
            st.face_data.extend([f.stiffness, f.depth]);
            if f.fresh {
                st.fresh_faces.push(k as u64);
            }
        }
        for (pi, tracks) in self.tracks.iter().enumerate() {
            for t in tracks {
                st.track_ids.extend([pi as u64, u64::from(t.slave)]);
                st.track_offsets.push(t.offset);
            }
        }
        st.fresh_nodes = self.fresh_nodes.iter().map(|&n| u64::from(n)).collect();
        st.ignore_data = [self.step_travel, self.max_initial_offset];
        st.initial_pairs = self.initial_pairs;
        st
    }

    /// Restore from a checkpoint: the exterior faces are rebuilt from the
    /// live elements and must match the saved ones; their stiffness and depth
    /// are taken from the checkpoint; the candidates are searched again at
    /// the saved positions of the last search.
    pub fn restore(&mut self, inp: &ContactInput, st: &ContactState) -> Result<(), String> {
        if !self.is_active() {
            return Ok(());
        }
        let mut surfaces = self.build_surfaces(inp);
        let n_faces: usize = surfaces.iter().map(|s| s.faces.len()).sum();
        if st.face_nodes.len() != 4 * n_faces || st.face_data.len() != 2 * n_faces {
            return Err(format!(
                "checkpoint contact has {} faces, the live elements give {n_faces}",
                st.face_data.len() / 2
            ));
        }
        for (k, f) in surfaces.iter_mut().flat_map(|s| &mut s.faces).enumerate() {
            if st.face_nodes[4 * k..4 * k + 4] != f.nodes.map(u64::from) {
                return Err(format!(
                    "checkpoint contact face {k} does not match the live elements"
                ));
            }
            f.stiffness = st.face_data[2 * k];
            f.depth = st.face_data[2 * k + 1];
            f.fresh = false;
        }
        let mut faces: Vec<&mut Face> = surfaces.iter_mut().flat_map(|s| &mut s.faces).collect();
        for &k in &st.fresh_faces {
            let f = faces
                .get_mut(k as usize)
                .ok_or(format!("checkpoint contact fresh face {k} of {n_faces}"))?;
            f.fresh = true;
        }
        surfaces.iter_mut().for_each(Surface::mark_fresh);
        let n_nodes = inp.x.len() as u64;
        let node = |n: u64| -> Result<u32, String> {
            if n < n_nodes {
                Ok(n as u32)
            } else {
                Err(format!("checkpoint contact node {n} of {n_nodes}"))
            }
        };
        let n_tracks = st.track_offsets.len();
        if st.track_ids.len() != 2 * n_tracks {
            return Err(format!(
                "checkpoint contact tracks: {} ids for {n_tracks} offsets",
                st.track_ids.len()
            ));
        }
        let mut tracks = vec![Vec::new(); 2 * self.pairs.len()];
        for (id, &offset) in st.track_ids.chunks_exact(2).zip(&st.track_offsets) {
            let pass = tracks
                .get_mut(id[0] as usize)
                .ok_or(format!("checkpoint contact track pass {}", id[0]))?;
            pass.push(Track {
                slave: node(id[1])?,
                offset,
            });
        }
        // The contact pass finds a node's track by binary search.
        if tracks
            .iter()
            .any(|t| t.windows(2).any(|w| w[0].slave >= w[1].slave))
        {
            return Err("checkpoint contact tracks: slave nodes not ascending".into());
        }
        let fresh_nodes = st
            .fresh_nodes
            .iter()
            .map(|&n| node(n))
            .collect::<Result<Vec<u32>, String>>()?;
        self.tracks = tracks;
        self.fresh_nodes = fresh_nodes;
        [self.step_travel, self.max_initial_offset] = st.ignore_data;
        self.initial_pairs = st.initial_pairs;
        self.surfaces = surfaces;
        self.set_margin();
        self.set_cand_nodes();
        if st.x_cand.len() != self.cand_nodes.len() {
            return Err(format!(
                "checkpoint contact search positions: {} nodes, the surfaces have {}",
                st.x_cand.len(),
                self.cand_nodes.len()
            ));
        }
        let mut xs = inp.x.to_vec();
        for (&n, p) in self.cand_nodes.iter().zip(&st.x_cand) {
            xs[n as usize] = *p;
        }
        self.rebuild_candidates(&xs);
        self.travel = st.travel;
        self.rebuilds = st.rebuilds;
        self.hits.clear();
        Ok(())
    }

    fn build_surfaces(&self, inp: &ContactInput) -> Vec<Surface> {
        let n_bodies = inp
            .elem_body
            .iter()
            .map(|&b| b as usize + 1)
            .max()
            .unwrap_or(0);
        let mut wanted = vec![false; n_bodies];
        for &(a, b) in &self.pairs {
            wanted[a as usize] = true;
            wanted[b as usize] = true;
        }
        let mut surfaces = vec![Surface::default(); n_bodies];
        for (e, el) in inp.conn.iter().enumerate() {
            let body = inp.elem_body[e] as usize;
            if !wanted[body] || !(inp.live)(e) {
                continue;
            }
            let mut vol = None;
            for (f, lf) in HEX_FACES.iter().enumerate() {
                let nb = inp.neighbours[e][f];
                if nb != u32::MAX && (inp.live)(nb as usize) {
                    continue;
                }
                let nodes = lf.map(|i| el[i]);
                if (inp.on_symmetry)(&nodes) {
                    continue;
                }
                let p = nodes.map(|n| inp.x[n as usize]);
                let area = 0.5
                    * dot(
                        cross(sub(p[2], p[0]), sub(p[3], p[1])),
                        cross(sub(p[2], p[0]), sub(p[3], p[1])),
                    )
                    .sqrt();
                // Volume only for elements on the surface (rebuilds follow erosion).
                let vol = *vol.get_or_insert_with(|| {
                    let x: [[f64; 3]; 8] = std::array::from_fn(|i| inp.x[el[i] as usize]);
                    b_matrix(&x).1.max(1e-300)
                });
                surfaces[body].faces.push(Face {
                    nodes,
                    stiffness: inp.penalty * inp.bulk[body] * area * area / vol,
                    depth: vol / area.max(1e-300),
                    fresh: true,
                });
            }
        }
        for s in &mut surfaces {
            s.nodes = s.faces.iter().flat_map(|f| f.nodes).collect();
            s.nodes.sort_unstable();
            s.nodes.dedup();
        }
        surfaces
    }

    /// Margin: a fraction of the typical face thickness.
    fn set_margin(&mut self) {
        let mut depths: Vec<f64> = self
            .surfaces
            .iter()
            .flat_map(|s| s.faces.iter().map(|f| f.depth))
            .collect();
        depths.sort_by(f64::total_cmp);
        self.margin = if depths.is_empty() {
            0.0
        } else {
            depths[depths.len() / 10]
        };
    }

    /// Candidate (slave node, master face) pairs within the margin.
    fn rebuild_candidates(&mut self, x: &[[f64; 3]]) {
        self.rebuilds += 1;
        self.travel = 0.0;
        self.x_cand.clear();
        self.x_cand
            .extend(self.cand_nodes.iter().map(|&n| x[n as usize]));
        let margin = self.margin;
        let mut passes = Vec::new();
        for &(a, b) in &self.pairs {
            for (s, m) in [(a, b), (b, a)] {
                passes.push(build_pass(
                    &self.surfaces[s as usize],
                    &self.surfaces[m as usize],
                    m,
                    x,
                    margin,
                ));
            }
        }
        self.passes = passes;
    }

    /// Note that nodes moved by at most `dist` this step; rebuild the
    /// candidates if relative motion may exceed the margin.
    pub fn advance(&mut self, dist: f64, x: &[[f64; 3]]) {
        if !self.is_active() {
            return;
        }
        self.note_step(dist);
        self.travel += dist;
        if 2.0 * self.travel > self.margin {
            self.rebuild_candidates(x);
        }
    }

    /// Note that nodes moved by at most `dist` in the step just taken
    /// (called by [`advance`](Self::advance); call it before a surface
    /// rebuild that replaces `advance`).
    pub fn note_step(&mut self, dist: f64) {
        self.step_travel = dist;
    }

    /// Penalty forces at positions `x`, added to `f`; flags contact nodes.
    pub fn compute(&mut self, x: &[[f64; 3]], f: &mut [[f64; 3]], in_contact: &mut [bool]) {
        self.hits.clear();
        let node_scale = &self.node_scale;
        let fresh_nodes = &self.fresh_nodes;
        // How far a pair newly in contact may have approached in the last
        // step: the node and the face each moved by at most `step_travel`,
        // and the face's turn adds about as much again under a node near its
        // edge. Deeper than this, the node was behind the face before.
        let approach = 5.0 * self.step_travel;
        for (pi, pass) in self.passes.iter().enumerate() {
            let master = &self.surfaces[pass.master_body as usize];
            let prev = &self.tracks[pi];
            (0..pass.slaves.len())
                .into_par_iter()
                .map(|k| {
                    let s = pass.slaves[k];
                    let cands = &pass.faces[pass.start[k] as usize..pass.start[k + 1] as usize];
                    let (pen, fi, n) = nearest_penetration(x[s as usize], cands, &master.faces, x)?;
                    let face = &master.faces[fi as usize];
                    let (offset, new_pair) = match prev.binary_search_by_key(&s, |t| t.slave) {
                        Ok(i) if !face.fresh => (prev[i].offset.min(pen), false),
                        _ if face.fresh || fresh_nodes.binary_search(&s).is_ok() => (pen, true),
                        _ => ((pen - approach).max(0.0), true),
                    };
                    let mut hit = penalty_hit(
                        s,
                        x[s as usize],
                        pen,
                        offset,
                        face,
                        n,
                        x,
                        node_scale[s as usize],
                    );
                    hit.new_pair = new_pair;
                    Some(hit)
                })
                .collect_into_vec(&mut self.hits_pass);
            self.tracks_scratch.clear();
            for h in self.hits_pass.iter().flatten() {
                if h.new_pair && h.offset > 0.0 {
                    self.initial_pairs += 1;
                    self.max_initial_offset = self.max_initial_offset.max(h.offset);
                }
                self.tracks_scratch.push(Track {
                    slave: h.slave,
                    offset: h.offset,
                });
            }
            std::mem::swap(&mut self.tracks[pi], &mut self.tracks_scratch);
            self.hits.extend(self.hits_pass.iter().flatten());
        }
        // Every pass has seen the fresh faces and nodes now.
        if !self.fresh_nodes.is_empty() || self.surfaces.iter().any(|s| s.fresh) {
            for s in &mut self.surfaces {
                if s.fresh {
                    s.faces.iter_mut().for_each(|f| f.fresh = false);
                    s.fresh = false;
                }
            }
            self.fresh_nodes.clear();
        }
        for h in &self.hits {
            let s = h.slave as usize;
            for c in 0..3 {
                f[s][c] += h.force[c];
            }
            in_contact[s] = true;
            for j in 0..4 {
                let m = h.masters[j] as usize;
                for c in 0..3 {
                    f[m][c] -= h.weights[j] * h.force[c];
                }
                in_contact[m] = true;
            }
        }
    }

    /// Work done on the nodes by this step's contact forces, with the
    /// mid-interval velocity `(v_old + v_new)/2` and interval `dt_avg`.
    pub fn work(&self, v_old: &[[f64; 3]], v_new: &[[f64; 3]], dt_avg: f64) -> f64 {
        let va = |n: u32| -> [f64; 3] {
            let n = n as usize;
            std::array::from_fn(|c| 0.5 * (v_old[n][c] + v_new[n][c]))
        };
        let mut w = 0.0;
        for h in &self.hits {
            let mut rel = va(h.slave);
            for j in 0..4 {
                let vm = va(h.masters[j]);
                for c in 0..3 {
                    rel[c] -= h.weights[j] * vm[c];
                }
            }
            w += dot(h.force, rel) * dt_avg;
        }
        w
    }
}

fn bbox(points: impl Iterator<Item = [f64; 3]>) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for c in 0..3 {
            lo[c] = lo[c].min(p[c]);
            hi[c] = hi[c].max(p[c]);
        }
    }
    (lo, hi)
}

fn overlaps(lo: &[f64; 3], hi: &[f64; 3], lo2: &[f64; 3], hi2: &[f64; 3]) -> bool {
    (0..3).all(|c| lo[c] <= hi2[c] && lo2[c] <= hi[c])
}

/// Candidates of one pass: only faces and nodes near the other body, binned
/// on a grid whose cell is the largest retained face extent.
fn build_pass(slave: &Surface, master: &Surface, m_body: u32, x: &[[f64; 3]], margin: f64) -> Pass {
    let mut pass = Pass {
        master_body: m_body,
        start: vec![0],
        ..Default::default()
    };
    if slave.nodes.is_empty() || master.faces.is_empty() {
        return pass;
    }
    let (slo, shi) = bbox(slave.nodes.iter().map(|&n| x[n as usize]));
    let (mlo, mhi) = bbox(
        master
            .faces
            .iter()
            .flat_map(|f| f.nodes)
            .map(|n| x[n as usize]),
    );
    let grow = |lo: [f64; 3], hi: [f64; 3], d: f64| (lo.map(|v| v - d), hi.map(|v| v + d));
    let (slo, shi) = grow(slo, shi, margin);
    let (mlo, mhi) = grow(mlo, mhi, margin);
    // Master faces near the slave body, with their expanded boxes.
    let mut near: Vec<(u32, [f64; 3], [f64; 3])> = Vec::new();
    let mut cell = 0.0_f64;
    for (i, f) in master.faces.iter().enumerate() {
        let (lo, hi) = bbox(f.nodes.iter().map(|&n| x[n as usize]));
        let (lo, hi) = grow(lo, hi, margin + f.depth);
        if overlaps(&lo, &hi, &slo, &shi) {
            for c in 0..3 {
                cell = cell.max(hi[c] - lo[c]);
            }
            near.push((i as u32, lo, hi));
        }
    }
    let slaves: Vec<u32> = slave
        .nodes
        .iter()
        .copied()
        .filter(|&n| {
            let p = x[n as usize];
            (0..3).all(|c| p[c] >= mlo[c] && p[c] <= mhi[c])
        })
        .collect();
    if near.is_empty() || slaves.is_empty() {
        return pass;
    }
    let origin = mlo;
    let key = |p: [f64; 3]| -> [i64; 3] {
        std::array::from_fn(|c| ((p[c] - origin[c]) / cell).floor() as i64)
    };
    // (cell, face) entries sorted by cell, then searched per node.
    let mut bins: Vec<([i64; 3], u32)> = Vec::new();
    for (i, lo, hi) in &near {
        let (k0, k1) = (key(*lo), key(*hi));
        for a in k0[0]..=k1[0] {
            for b in k0[1]..=k1[1] {
                for c in k0[2]..=k1[2] {
                    bins.push(([a, b, c], *i));
                }
            }
        }
    }
    bins.sort_unstable();
    for &n in &slaves {
        let k = key(x[n as usize]);
        let from = bins.partition_point(|(c, _)| *c < k);
        let mut any = false;
        for (c, f) in &bins[from..] {
            if *c != k {
                break;
            }
            pass.faces.push(*f);
            any = true;
        }
        if any {
            pass.slaves.push(n);
            pass.start.push(pass.faces.len() as u32);
        }
    }
    pass
}

/// Bilinear weights of the point `p` on quad `q` (Gauss–Newton on the
/// parametric coordinates, clamped to the face).
fn quad_weights(q: &[[f64; 3]; 4], p: [f64; 3]) -> [f64; 4] {
    const S: [[f64; 2]; 4] = [[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]];
    let (mut xi, mut eta) = (0.0_f64, 0.0_f64);
    for _ in 0..4 {
        let mut r = [0.0; 3];
        let mut t1 = [0.0; 3];
        let mut t2 = [0.0; 3];
        for i in 0..4 {
            let n = 0.25 * (1.0 + S[i][0] * xi) * (1.0 + S[i][1] * eta);
            let dxi = 0.25 * S[i][0] * (1.0 + S[i][1] * eta);
            let deta = 0.25 * S[i][1] * (1.0 + S[i][0] * xi);
            for c in 0..3 {
                r[c] += n * q[i][c];
                t1[c] += dxi * q[i][c];
                t2[c] += deta * q[i][c];
            }
        }
        let d = sub(p, r);
        let (a11, a12, a22) = (dot(t1, t1), dot(t1, t2), dot(t2, t2));
        let (b1, b2) = (dot(t1, d), dot(t2, d));
        let det = a11 * a22 - a12 * a12;
        if det.abs() < 1e-300 {
            break;
        }
        xi = (xi + (a22 * b1 - a12 * b2) / det).clamp(-1.0, 1.0);
        eta = (eta + (a11 * b2 - a12 * b1) / det).clamp(-1.0, 1.0);
    }
    std::array::from_fn(|i| 0.25 * (1.0 + S[i][0] * xi) * (1.0 + S[i][1] * eta))
}

/// The nearest candidate face whose projection contains `p`, if `p` is
/// behind it: (penetration > 0, face index, unit outward normal).
///
/// Faces that (nearly) tie for nearest (a node on a vertex or an edge the
/// faces share, as the pole nodes of a symmetric impact are) act together,
/// along the weighted mean of their normals (`BLEND`). Picking one of them by
/// candidate order would push the node sideways, along that face's tilt:
/// the full 3D seed impact's substrate pole node drifted at 33 m/s along a
/// diagonal and broke the model's mirror symmetry (quadrant mean εp 0.0746
/// to 0.0807), where the quarter model's symmetry planes hold it.
fn nearest_penetration(
    p: [f64; 3],
    cands: &[u32],
    faces: &[Face],
    x: &[[f64; 3]],
) -> Option<(f64, u32, [f64; 3])> {
    // The faces whose projection holds `p`: (|distance|, distance, face, normal).
    let mut near = [(f64::INFINITY, 0.0, 0u32, [0.0; 3]); MAX_NEAR];
    let mut count = 0;
    for &fi in cands {
        let f = &faces[fi as usize];
        let q = f.nodes.map(|n| x[n as usize]);
        let c: [f64; 3] = std::array::from_fn(|k| 0.25 * (q[0][k] + q[1][k] + q[2][k] + q[3][k]));
        let nrm = cross(sub(q[2], q[0]), sub(q[3], q[1]));
        let len = dot(nrm, nrm).sqrt();
        if len <= 0.0 {
            continue;
        }
        let n = nrm.map(|v| v / len);
        let g = dot(sub(p, c), n);
        if g.abs() > f.depth {
            continue;
        }
        // Inside test on the projected point, with a small tolerance.
        let proj: [f64; 3] = std::array::from_fn(|k| p[k] - g * n[k]);
        let inside = (0..4).all(|i| {
            let a = q[i];
            let b = q[(i + 1) % 4];
            let e = sub(b, a);
            dot(cross(e, sub(proj, a)), n) >= -0.02 * dot(e, e)
        });
        if !inside {
            continue;
        }
        // Keep the MAX_NEAR nearest (the farthest kept gives way).
        let slot = if count < MAX_NEAR {
            count += 1;
            count - 1
        } else {
            let far = (0..MAX_NEAR)
                .max_by(|&a, &b| near[a].0.total_cmp(&near[b].0))
                .unwrap();
            if g.abs() >= near[far].0 {
                continue;
            }
            far
        };
        near[slot] = (g.abs(), g, fi, n);
    }
    // The nearest face decides: a node just outside one face is not in
    // contact even if it lies behind a neighbouring face's plane. Ties go
    // to the first candidate; the normal below does not depend on it.
    let near = &near[..count];
    let &(ga, g, fi, n0) = near.iter().reduce(|a, b| if b.0 < a.0 { b } else { a })?;
    if g >= 0.0 {
        return None;
    }
    // Faces within a band of the nearest share the normal, with weights
    // falling linearly to 0 across the band.
    let band = BLEND * faces[fi as usize].depth;
    let mut n = [0.0; 3];
    for &(a, _, _, m) in near {
        let w = 1.0 - (a - ga) / band;
        if w > 0.0 {
            (0..3).for_each(|k| n[k] += w * m[k]);
        }
    }
    // Faces facing apart (the two sides of a thin sheet) give no mean.
    let len = dot(n, n).sqrt();
    if len < 0.5 {
        return Some((-g, fi, n0));
    }
    Some((-g, fi, n.map(|v| v / len)))
}

/// Candidate faces a node's normal is blended from (a vertex of a
/// hexahedral surface has at most 6 around it).
const MAX_NEAR: usize = 8;

/// Width of the blend, as a fraction of the nearest face's depth (16 nm
/// on 1.6 µm faces). Mirrored faces differ by rounding at first, but a
/// hard choice between them amplifies it: in the full seed impact the pole
/// faces' distances had drifted 2e-14 m apart within 0.3 ns, and with a
/// hard tie tolerance of 1e-4 of the depth the half model still lost its
/// remaining mirror symmetry after 12 ns. A linear blend has no such
/// switch; it rounds the surface's edges over a few nanometres.
const BLEND: f64 = 1e-2;

/// The penalty force on slave node `s` at `p`, `pen` behind face `f`
/// (outward normal `n`), resisting only the penetration beyond `offset`.
#[allow(clippy::too_many_arguments)]
fn penalty_hit(
    s: u32,
    p: [f64; 3],
    pen: f64,
    offset: f64,
    f: &Face,
    n: [f64; 3],
    x: &[[f64; 3]],
    scale: f64,
) -> Hit {
    let q = f.nodes.map(|k| x[k as usize]);
    let proj: [f64; 3] = std::array::from_fn(|k| p[k] + pen * n[k]);
    let weights = quad_weights(&q, proj);
    let mag = scale * f.stiffness * (pen - offset);
    Hit {
        slave: s,
        masters: f.nodes,
        weights,
        force: n.map(|v| mag * v),
        offset,
        new_pair: false,
    }
}
