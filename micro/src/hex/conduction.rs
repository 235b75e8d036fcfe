//! Implicit heat conduction for the hex model, operator split from the
//! explicit mechanics: the shared solver ([`crate::conduction`]) on the
//! faces of the hexahedra.
//!
//! Two live elements of the same body that share a face exchange heat
//! through the two-point conductance G = k · A / d, with A the area of the
//! face (the length of its vector area ½ d₁ × d₂, d₁ and d₂ its diagonals;
//! the exact area of a planar face) and d the distance between the two
//! volume centroids, all in the current configuration. The capacity of an
//! element is C = ρ0 V0 c_p. Eroded and retired elements do not conduct.

use super::element::ElemState;
use super::mesh::{face_area, volume_centroid, HEX_FACES};
use crate::conduction::{element_properties, Face, Geometry, Thermal};
use materials::{Material, PointState};

pub use crate::conduction::{ConductionSpec, ConductionStats};

pub(super) type Conduction = crate::conduction::Conduction<4>;

/// The conduction of a model with elements `conn` of bodies `elem_body`
/// (`neighbours`: the element across each local face, `u32::MAX` if none);
/// `vol0`: initial volumes.
pub(super) fn build(
    spec: ConductionSpec,
    conn: &[[u32; 8]],
    neighbours: &[[u32; 6]],
    elem_body: &[u32],
    bodies: &[Material],
    vol0: &[f64],
) -> Result<Conduction, String> {
    let refs: Vec<&Material> = bodies.iter().collect();
    let emass: Vec<f64> = (0..conn.len())
        .map(|e| bodies[elem_body[e] as usize].density * vol0[e])
        .collect();
    let (cap, k) = element_properties(elem_body, &refs, &emass)?;
    // Each face once, when its second element is reached (the order of the
    // faces is the element order).
    let mut faces = Vec::new();
    for (e, nb) in neighbours.iter().enumerate() {
        for (f, &a) in nb.iter().enumerate() {
            let conducts = |i: usize| k[i] > 0.0;
            if a < e as u32
                && conducts(e)
                && conducts(a as usize)
                && elem_body[a as usize] == elem_body[e]
            {
                faces.push(Face {
                    a,
                    b: e as u32,
                    nodes: HEX_FACES[f].map(|i| conn[e][i]),
                });
            }
        }
    }
    Conduction::new(spec, cap, k, faces, 1.0)
}

/// The current geometry.
pub(super) struct HexGeometry<'a> {
    pub x: &'a [[f64; 3]],
    pub conn: &'a [[u32; 8]],
}

impl Geometry<4> for HexGeometry<'_> {
    fn centroid(&self, e: usize) -> [f64; 3] {
        volume_centroid(&self.conn[e].map(|i| self.x[i as usize]))
    }

    fn conductance(&self, nodes: &[u32; 4], dtk: f64, ca: &[f64; 3], cb: &[f64; 3]) -> (f64, f64) {
        let area = face_area(&nodes.map(|n| self.x[n as usize]));
        let dc = [0, 1, 2].map(|c| ca[c] - cb[c]);
        let d = (dc[0] * dc[0] + dc[1] * dc[1] + dc[2] * dc[2]).sqrt();
        (dtk * area / d, d)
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
