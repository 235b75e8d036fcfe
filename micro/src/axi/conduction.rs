//! Implicit heat conduction for the axisymmetric model, operator split from
//! the explicit mechanics: the shared solver ([`crate::conduction`]) on the
//! faces (edges) of the quads.
//!
//! Two live elements of the same body that share an edge exchange heat
//! through the two-point conductance (per radian, like every extensive
//! quantity of the model)
//!
//! G = k · L · r_mid / d,
//!
//! with L the edge length, r_mid the radius of its midpoint (the face area
//! per radian is L r_mid) and d the distance between the two area centroids,
//! all in the current configuration. The capacity of an element is
//! C = ρ0 V0 c_p per radian; the stats report the full revolution.

use super::solver::ElemState;
use crate::conduction::{element_properties, Face, Geometry, Thermal};
use materials::{Material, PointState};
use std::collections::HashMap;

pub use crate::conduction::{ConductionSpec, ConductionStats};

pub(super) type Conduction = crate::conduction::Conduction<2>;

const TWO_PI: f64 = 2.0 * std::f64::consts::PI;

/// The conduction of a model with quads `elems` of bodies `elem_body`;
/// `emass`: element masses ρ0 V0 (per radian).
pub(super) fn build(
    spec: ConductionSpec,
    elems: &[[u32; 4]],
    elem_body: &[u32],
    bodies: &[&Material],
    emass: &[f64],
) -> Result<Conduction, String> {
    let (cap, k) = element_properties(elem_body, bodies, emass)?;
    // Shared edges: the first element to use an edge waits in the map for
    // the second (lookups only: the face order is the element order).
    let mut open: HashMap<(u32, u32), u32> = HashMap::new();
    let mut faces = Vec::new();
    for (e, q) in elems.iter().enumerate() {
        if k[e] == 0.0 {
            continue;
        }
        for j in 0..4 {
            let (n0, n1) = (q[j], q[(j + 1) % 4]);
            let key = (n0.min(n1), n0.max(n1));
            match open.remove(&key) {
                Some(a) if elem_body[a as usize] == elem_body[e] => faces.push(Face {
                    a,
                    b: e as u32,
                    nodes: [n0, n1],
                }),
                Some(_) => {}
                None => {
                    open.insert(key, e as u32);
                }
            }
        }
    }
    Conduction::new(spec, cap, k, faces, TWO_PI)
}

/// The current (r, z) geometry.
pub(super) struct AxiGeometry<'a> {
    pub x: &'a [[f64; 2]],
    pub elems: &'a [[u32; 4]],
}

impl Geometry<2> for AxiGeometry<'_> {
    fn centroid(&self, e: usize) -> [f64; 3] {
        let c = centroid(&self.elems[e].map(|i| self.x[i as usize]));
        [c[0], c[1], 0.0]
    }

    fn conductance(&self, nodes: &[u32; 2], dtk: f64, ca: &[f64; 3], cb: &[f64; 3]) -> (f64, f64) {
        let (p, q) = (self.x[nodes[0] as usize], self.x[nodes[1] as usize]);
        let len = (q[0] - p[0]).hypot(q[1] - p[1]);
        let r_mid = 0.5 * (p[0] + q[0]);
        let d = (ca[0] - cb[0]).hypot(ca[1] - cb[1]);
        (dtk * len * r_mid / d, d)
    }
}

impl Thermal for ElemState {
    fn point(&self) -> &PointState {
        &self.pt
    }
    fn point_mut(&mut self) -> &mut PointState {
        &mut self.pt
    }
}

/// Area centroid of a quad (r, z).
pub fn centroid(p: &[[f64; 2]; 4]) -> [f64; 2] {
    let mut a = 0.0;
    let mut c = [0.0; 2];
    for i in 0..4 {
        let (p0, p1) = (p[i], p[(i + 1) % 4]);
        let w = p0[0] * p1[1] - p1[0] * p0[1];
        a += w;
        c[0] += (p0[0] + p1[0]) * w;
        c[1] += (p0[1] + p1[1]) * w;
    }
    [c[0] / (3.0 * a), c[1] / (3.0 * a)]
}
