//! An SPH sub-domain inside an FE body: a box on the contact interface.
//!
//! The FE elements of the body are classified by their centroid:
//! - *outside* the box: FE only (energy weight 1);
//! - in the *shell* (closer than the handshake width to a box face that
//!   cuts the body: the four sides and the top; the bottom is open, the
//!   body's own surface closes it): FE and SPH overlap; the FE element keeps
//!   its nodes but gets energy weight 0, and the SPH particles in it are
//!   slaved to the FE (the handshake points);
//! - in the *core*: SPH only; these FE elements are removed before the FE
//!   model is built.
//!
//! The SPH particles fill exactly the shell and core elements (lattice
//! points inside them), so every bit of material is counted once. The
//! shell elements should be a body of their own that is in no FE contact
//! pair: the walls of the hole the core leaves are then not FE contact
//! faces, and where the shell meets another body the SPH particles (all
//! of them, slaved or free) make the contact.
//!
//! Why the weight is 0/1 and not a linear ramp: the SPH solver cannot
//! weight its pair forces, and with the child at weight 1 an FE weight
//! w > 0 in the overlap would count that stiffness twice; scaling the
//! slaved forces instead would break the pair-wise momentum balance. The
//! step is the sharp limit of the bridging-domain ramp, with mass and
//! stiffness counted once and momentum exact.

use materials::Material;
use nano::{NewParticle, Params, SceneBuilder};

use crate::hex::invert;
use crate::sph::{SphChild, SurfaceLink};
use crate::surface::{FaceGeometry, FaceSurface};

/// Where an FE element lies relative to a sub-domain box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Region {
    Outside,
    Shell,
    Core,
}

/// An axis-aligned box, open at the bottom, with a handshake shell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxRegion {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
    pub width: f64,
}

impl BoxRegion {
    pub fn region(&self, c: [f64; 3]) -> Region {
        if c[0] < self.lo[0]
            || c[0] > self.hi[0]
            || c[1] < self.lo[1]
            || c[1] > self.hi[1]
            || c[2] > self.hi[2]
        {
            return Region::Outside;
        }
        let d = (c[0] - self.lo[0])
            .min(self.hi[0] - c[0])
            .min(c[1] - self.lo[1])
            .min(self.hi[1] - c[1])
            .min(self.hi[2] - c[2]);
        if d < self.width {
            Region::Shell
        } else {
            Region::Core
        }
    }
}

fn centroid(nodes: &[[f64; 3]], el: &[u32; 8]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for &n in el {
        for a in 0..3 {
            c[a] += 0.125 * nodes[n as usize][a];
        }
    }
    c
}

/// Lattice points (spacing `dx`, aligned with the box's x/y sides and its
/// top) inside the shell and core elements of `elems`; `true` marks a
/// point in a shell element (a handshake point).
pub fn fill(
    nodes: &[[f64; 3]],
    elems: &[[u32; 8]],
    region: &BoxRegion,
    dx: f64,
) -> Vec<([f64; 3], bool)> {
    let mut cand: Vec<(usize, bool, [f64; 3], [f64; 3])> = Vec::new();
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for (e, el) in elems.iter().enumerate() {
        let r = region.region(centroid(nodes, el));
        if r == Region::Outside {
            continue;
        }
        let (mut a, mut b) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for &n in el {
            for k in 0..3 {
                a[k] = a[k].min(nodes[n as usize][k]);
                b[k] = b[k].max(nodes[n as usize][k]);
            }
        }
        for k in 0..3 {
            lo[k] = lo[k].min(a[k]);
            hi[k] = hi[k].max(b[k]);
        }
        cand.push((e, r == Region::Shell, a, b));
    }
    let mut out = Vec::new();
    if cand.is_empty() {
        return out;
    }
    let first = |k: usize| ((lo[k] - region.lo[k]) / dx).floor() as i64 - 1;
    let last = |k: usize| ((hi[k] - region.lo[k]) / dx).ceil() as i64 + 1;
    let kz0 = ((region.hi[2] - hi[2]) / dx).floor() as i64 - 1;
    let kz1 = ((region.hi[2] - lo[2]) / dx).ceil() as i64 + 1;
    for kz in kz0..=kz1 {
        let z = region.hi[2] - (kz as f64 + 0.5) * dx;
        for ky in first(1)..=last(1) {
            let y = region.lo[1] + (ky as f64 + 0.5) * dx;
            for kx in first(0)..=last(0) {
                let x = region.lo[0] + (kx as f64 + 0.5) * dx;
                let p = [x, y, z];
                let tol = 1e-12 * dx;
                let hit = cand.iter().find(|(e, _, a, b)| {
                    (0..3).all(|k| p[k] >= a[k] - tol && p[k] <= b[k] + tol) && {
                        let el = elems[*e];
                        let xe: [[f64; 3]; 8] = std::array::from_fn(|i| nodes[el[i] as usize]);
                        invert(&xe, &p).is_some()
                    }
                });
                if let Some(&(_, shell, _, _)) = hit {
                    out.push((p, shell));
                }
            }
        }
    }
    out
}

/// The material and state of a sub-domain's particles.
#[derive(Debug, Clone)]
pub struct ChildSpec {
    pub material: Material,
    pub velocity: [f64; 3],
    pub temperature: f64,
    pub spacing: f64,
    pub params: Params,
}

/// Build the SPH child from `points` (see [`fill`]); its particles meet
/// `surface` (FE faces of another body).
pub fn build_child(
    points: &[([f64; 3], bool)],
    spec: &ChildSpec,
    surface: FaceGeometry,
) -> Result<SphChild, String> {
    let mut sb = SceneBuilder::new(spec.params);
    let m = sb.add_material(spec.material.clone());
    let prim = sb.new_primary();
    let dx = spec.spacing;
    for &(x, _) in points {
        sb.add_particle(NewParticle {
            x,
            v: spec.velocity,
            mass: spec.material.density * dx * dx * dx,
            h: sb.h_factor * dx,
            spacing: dx,
            radius: 0.5 * dx,
            temperature: spec.temperature,
            material: m,
            body: 0,
            primary: prim,
        });
    }
    let model = sb.build().map_err(|e| e.to_string())?;
    let ids = model.fields().id;
    let slaves: Vec<u32> = (0..ids.len() as u32)
        .filter(|&i| points[ids[i as usize] as usize].1)
        .collect();
    let radius = model.fields().radius;
    let mut child = SphChild::new(model);
    child.set_slaves(slaves);
    let el = &spec.material.elastic;
    let c = nano::contact::compliance(el.youngs(), el.poisson());
    child.attach_surface(SurfaceLink::new(FaceSurface::new(surface), radius, c));
    Ok(child)
}
