//! SPH particles meeting an FE surface: a frictionless elastic penalty
//! between each particle and the triangles of FE boundary faces.
//!
//! The force on a particle of contact radius a at signed gap g from the
//! nearest triangle it projects into is the law of `nano::Wall`: Hertz of
//! a sphere on a half-space, F = 4/3 E* √(a δ) δ along the triangle
//! normal, δ = a − g, with the damping of a restitution coefficient on the
//! normal velocity of the particle relative to the surface at the contact
//! point (the nodes' velocities interpolated), and the model's cohesion.
//! Restitution 1 (as built) is an elastic penalty that stores and returns
//! its energy, which a continuum body on a frictionless surface wants;
//! `restitution: None` takes the particles' own law (an agglomerate's
//! primaries landing on the substrate, as on the wall). The reaction −F
//! goes to the triangle's three nodes with its linear shape functions at
//! the projection point; they sum to 1, so the FE receives exactly the
//! impulse the particle lost (momentum to round-off).
//!
//! The triangles are found through a uniform grid over the xy-plane, each
//! cell listing (in index order) the triangles whose box, grown by the
//! index reach, covers it: a query of that reach or less visits one cell
//! and finds exactly the triangles the full scan finds, in the same order.
//!
//! [`FaceSurface`] is a `nano::ContactSurface`: any SPH model can carry it
//! (the coupled impact, and the nano state-2 scene later). The geometry is
//! shared (`Arc`) with the owner, who moves the nodes between steps.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, RwLock};

use nano::{ContactLaw, ContactSurface, Probe};

use crate::tri_grid::TriGrid;

/// One evaluated contact.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touch {
    /// Triangle index.
    pub tri: u32,
    /// Shape-function weights of the triangle's three nodes (Σ = 1).
    pub weights: [f64; 3],
    /// Force on the particle, N.
    pub force: [f64; 3],
    /// Tangent stiffness, N/m.
    pub stiffness: f64,
    /// c·vn·n, minus the damping force on the particle, N, and the
    /// surface's velocity at the contact point, m/s: the damping's work
    /// over a half-step is this force on the velocities then
    /// ([`damping_power`]).
    pub damping: [f64; 3],
    pub surface_velocity: [f64; 3],
}

#[derive(Debug, Clone, Copy, Default)]
struct Tri {
    v0: [f64; 3],
    e1: [f64; 3],
    e2: [f64; 3],
    n: [f64; 3],
    lo: [f64; 3],
    hi: [f64; 3],
    d00: f64,
    d01: f64,
    d11: f64,
    inv_den: f64,
}

/// Triangulated surface over a set of nodes whose positions are updated
/// by the owner.
#[derive(Debug, Clone)]
pub struct FaceGeometry {
    /// Node ids of the owner (e.g. FE node numbers), one per local node.
    pub nodes: Vec<u32>,
    /// Triangles over local node indices, normals pointing to the particle side.
    pub tris: Vec<[u32; 3]>,
    x: Vec<[f64; 3]>,
    data: Vec<Tri>,
    /// (1 − ν²)/E of the surface material.
    pub compliance: f64,
    /// Particles deeper than this below a triangle are not caught by it
    /// (the far side of a thin body), m.
    pub depth: f64,
    /// Also catch a particle outside the surface that projects into no
    /// triangle (above a convex crease or beyond the surface's edge) by
    /// its distance to the nearest triangle edge, pushed away from that
    /// point (see [`FaceGeometry::closest`]). Off (as built): such a
    /// particle meets nothing until it projects into a triangle it has
    /// already sunk into, and the penalty energy jumps by what that
    /// overlap holds.
    pub edge_contact: bool,
    /// Restitution of the contacts; `None` takes the particles' law.
    pub restitution: Option<f64>,
    /// Node velocities (3 per local node; zero as built), m/s.
    v: Vec<[f64; 3]>,
    /// Queries of this reach or less use the grid, m.
    index_reach: f64,
    grid: TriGrid,
    zmax: f64,
}

#[inline]
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl FaceGeometry {
    /// Quads (owner node ids, any orientation) → triangles oriented so that
    /// their normal has a positive component along `outward` at the start.
    pub fn from_quads(
        quads: &[[u32; 4]],
        positions: impl Fn(u32) -> [f64; 3],
        outward: [f64; 3],
        compliance: f64,
        depth: f64,
    ) -> Self {
        let mut nodes: Vec<u32> = quads.iter().flatten().copied().collect();
        nodes.sort_unstable();
        nodes.dedup();
        let local = |n: u32| nodes.binary_search(&n).unwrap() as u32;
        let mut tris = Vec::with_capacity(2 * quads.len());
        for q in quads {
            for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                let x = t.map(&positions);
                let n = cross(sub(x[1], x[0]), sub(x[2], x[0]));
                let t = if dot(n, outward) >= 0.0 {
                    t
                } else {
                    [t[0], t[2], t[1]]
                };
                tris.push(t.map(local));
            }
        }
        let x: Vec<[f64; 3]> = nodes.iter().map(|&n| positions(n)).collect();
        let mut g = FaceGeometry {
            nodes,
            tris,
            x: Vec::new(),
            data: Vec::new(),
            compliance,
            depth,
            edge_contact: false,
            restitution: Some(1.0),
            v: vec![[0.0; 3]; x.len()],
            index_reach: 0.0,
            grid: TriGrid::default(),
            zmax: f64::NEG_INFINITY,
        };
        g.set_positions(&x.iter().flatten().copied().collect::<Vec<_>>());
        g
    }

    /// New node positions (3 per local node).
    pub fn set_positions(&mut self, flat: &[f64]) {
        self.x.clear();
        self.x
            .extend(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        self.data.clear();
        let mut zmax = f64::NEG_INFINITY;
        for t in &self.tris {
            let [a, b, c] = t.map(|i| self.x[i as usize]);
            let e1 = sub(b, a);
            let e2 = sub(c, a);
            let nr = cross(e1, e2);
            let len = dot(nr, nr).sqrt();
            let n = [nr[0] / len, nr[1] / len, nr[2] / len];
            let (d00, d01, d11) = (dot(e1, e1), dot(e1, e2), dot(e2, e2));
            let lo = std::array::from_fn(|k| a[k].min(b[k]).min(c[k]));
            let hi: [f64; 3] = std::array::from_fn(|k| a[k].max(b[k]).max(c[k]));
            zmax = zmax.max(hi[2]);
            self.data.push(Tri {
                v0: a,
                e1,
                e2,
                n,
                lo,
                hi,
                d00,
                d01,
                d11,
                inv_den: 1.0 / (d00 * d11 - d01 * d01),
            });
        }
        self.zmax = zmax;
        let boxes = self
            .data
            .iter()
            .map(|t| ([t.lo[0], t.lo[1]], [t.hi[0], t.hi[1]]));
        self.grid.build(boxes, self.index_reach);
    }

    /// Index the triangles for queries of reach up to `reach` (the largest
    /// particle contact radius); larger queries scan every triangle.
    pub fn set_index_reach(&mut self, reach: f64) {
        self.index_reach = reach;
        let flat: Vec<f64> = self.x.iter().flatten().copied().collect();
        self.set_positions(&flat);
    }

    /// New node velocities (3 per local node), m/s.
    pub fn set_velocities(&mut self, flat: &[f64]) {
        self.v.clear();
        self.v
            .extend(flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
    }

    /// Triangles to test for a query at `x` of `reach`, ascending.
    fn candidates(&self, x: &[f64; 3], reach: f64) -> Candidates<'_> {
        if reach <= self.index_reach {
            Candidates::Cell(self.grid.cell(x[0], x[1]).iter())
        } else {
            Candidates::All(0..self.data.len() as u32)
        }
    }

    pub fn positions(&self) -> &[[f64; 3]] {
        &self.x
    }

    /// Highest point of the surface, m.
    pub fn zmax(&self) -> f64 {
        self.zmax
    }

    /// Signed gap of `x` to the nearest triangle it projects into (+ on the
    /// particle side), with that triangle; `None` when it projects into none
    /// within `reach` above or `depth` below.
    pub fn gap(&self, x: &[f64; 3], reach: f64) -> Option<(u32, f64, [f64; 3])> {
        self.nearest(x, reach, false).map(|(k, g, w, _)| (k, g, w))
    }

    /// The contact point of `x`: as [`gap`](Self::gap) (the triangle it
    /// projects into with the smallest signed gap, the force along that
    /// triangle's normal) and, with `edge_contact`, for a point outside a
    /// triangle's projection but on its outer side, the nearest point of
    /// the triangle's edges at distance d < `reach`, the force along the
    /// line from that point to `x`: the gap is then the distance to the
    /// surface, continuous across convex creases, and the force its
    /// gradient. Returns (triangle, gap, weights of its nodes at the
    /// contact point, unit direction of the force on the particle).
    pub fn closest(&self, x: &[f64; 3], reach: f64) -> Option<(u32, f64, [f64; 3], [f64; 3])> {
        self.nearest(x, reach, self.edge_contact)
    }

    /// [`closest`](Self::closest), with the edge contact as asked.
    fn nearest(
        &self,
        x: &[f64; 3],
        reach: f64,
        edge_contact: bool,
    ) -> Option<(u32, f64, [f64; 3], [f64; 3])> {
        let mut best: Option<(u32, f64, [f64; 3], [f64; 3])> = None;
        let tol = 1e-9;
        for k in self.candidates(x, reach) {
            let t = &self.data[k as usize];
            if (0..3).any(|c| x[c] < t.lo[c] - reach || x[c] > t.hi[c] + reach) {
                continue;
            }
            let d = sub(*x, t.v0);
            let g = dot(d, t.n);
            if g >= reach || g < -self.depth {
                continue;
            }
            let (d20, d21) = (dot(d, t.e1), dot(d, t.e2));
            let u = (t.d11 * d20 - t.d01 * d21) * t.inv_den;
            let v = (t.d00 * d21 - t.d01 * d20) * t.inv_den;
            let inside = u >= -tol && v >= -tol && u + v <= 1.0 + tol;
            let cand = if inside {
                let u = u.clamp(0.0, 1.0);
                let v = v.clamp(0.0, 1.0 - u);
                (g, [1.0 - u - v, u, v], t.n)
            } else if edge_contact && g > 0.0 {
                // Nearest point of the three edges: (start, edge, weights
                // of the start and end nodes' slots).
                let b = [t.v0[0] + t.e1[0], t.v0[1] + t.e1[1], t.v0[2] + t.e1[2]];
                let edges = [
                    (t.v0, t.e1, [0, 1]),
                    (t.v0, t.e2, [0, 2]),
                    (b, sub(t.e2, t.e1), [1, 2]),
                ];
                let mut near: Option<(f64, [f64; 3], [f64; 3])> = None;
                for (p0, e, slot) in edges {
                    let s = (dot(sub(*x, p0), e) / dot(e, e)).clamp(0.0, 1.0);
                    let p = [p0[0] + s * e[0], p0[1] + s * e[1], p0[2] + s * e[2]];
                    let r = sub(*x, p);
                    let dist = dot(r, r).sqrt();
                    if near.is_none_or(|n| dist < n.0) {
                        let mut w = [0.0; 3];
                        w[slot[0]] = 1.0 - s;
                        w[slot[1]] = s;
                        near = Some((dist, w, r));
                    }
                }
                match near {
                    Some((dist, w, r)) if dist < reach && dist > 0.0 => {
                        (dist, w, [r[0] / dist, r[1] / dist, r[2] / dist])
                    }
                    _ => continue,
                }
            } else {
                continue;
            };
            if best.is_none_or(|b| cand.0 < b.1) {
                best = Some((k, cand.0, cand.1, cand.2));
            }
        }
        best
    }

    /// Height of the surface above (x, y): the highest triangle whose
    /// projection on the xy-plane holds the point.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let mut best: Option<f64> = None;
        for k in self.candidates(&[x, y, 0.0], 0.0) {
            let t = &self.data[k as usize];
            if x < t.lo[0] || x > t.hi[0] || y < t.lo[1] || y > t.hi[1] {
                continue;
            }
            // Barycentric coordinates in the xy-projection.
            let (a, b) = ([t.e1[0], t.e1[1]], [t.e2[0], t.e2[1]]);
            let d = [x - t.v0[0], y - t.v0[1]];
            let den = a[0] * b[1] - a[1] * b[0];
            if den.abs() < 1e-300 {
                continue;
            }
            let u = (d[0] * b[1] - d[1] * b[0]) / den;
            let v = (a[0] * d[1] - a[1] * d[0]) / den;
            if u < -1e-9 || v < -1e-9 || u + v > 1.0 + 1e-9 {
                continue;
            }
            let z = t.v0[2] + u * t.e1[2] + v * t.e2[2];
            if best.is_none_or(|b| z > b) {
                best = Some(z);
            }
        }
        best
    }

    /// The law of this surface's contacts with particles of law `law`.
    fn law(&self, law: &ContactLaw) -> ContactLaw {
        match self.restitution {
            Some(e) => ContactLaw::new(e, law.surface_energy),
            None => *law,
        }
    }

    /// The contact of probe `p` (particles of law `law`).
    pub fn touch(&self, p: &Probe, law: &ContactLaw) -> Option<Touch> {
        if p.mass <= 0.0 {
            return None;
        }
        let (tri, g, weights, n) = self.closest(&p.x, p.radius)?;
        let law = self.law(law);
        let delta = p.radius - g;
        let e_eff = 1.0 / (p.compliance + self.compliance);
        let nodes = self.tris[tri as usize];
        let vs: [f64; 3] = std::array::from_fn(|k| {
            (0..3)
                .map(|j| weights[j] * self.v[nodes[j] as usize][k])
                .sum()
        });
        let vn = dot(sub(p.v, vs), n);
        let f = law.normal(delta, p.radius, e_eff, p.mass, vn);
        let damping = law.damping(delta, p.radius, e_eff, p.mass);
        Some(Touch {
            tri,
            weights,
            force: [f.force * n[0], f.force * n[1], f.force * n[2]],
            stiffness: f.stiffness,
            damping: [
                damping * vn * n[0],
                damping * vn * n[1],
                damping * vn * n[2],
            ],
            surface_velocity: vs,
        })
    }

    /// Energy stored in the penalty by the probes (particles of law `law`):
    /// Σ 8/15 E* √a δ^{5/2} − 4πγa δ (elastic, and the cohesion's
    /// potential), J.
    pub fn potential(&self, probes: &[Probe], law: &ContactLaw) -> f64 {
        let law = self.law(law);
        let mut e = 0.0;
        for p in probes {
            if p.mass <= 0.0 || p.x[2] - p.radius > self.zmax {
                continue;
            }
            if let Some((_, g, _, _)) = self.closest(&p.x, p.radius) {
                let (a, delta) = (p.radius, p.radius - g);
                let e_eff = 1.0 / (p.compliance + self.compliance);
                e += 8.0 / 15.0 * e_eff * a.sqrt() * delta.powf(2.5)
                    - 4.0 * std::f64::consts::PI * law.surface_energy * a * delta;
            }
        }
        e
    }

    /// Reaction (3 per local node) of the probes on the surface, added
    /// into `out` in probe order; `damping` gets, per probe, the
    /// [`Touch::damping`] and [`Touch::surface_velocity`] of its contact
    /// (zeros without one).
    pub fn reaction(
        &self,
        probes: &[Probe],
        law: &ContactLaw,
        out: &mut Vec<f64>,
        damping: &mut Vec<[f64; 6]>,
    ) {
        out.clear();
        out.resize(3 * self.x.len(), 0.0);
        damping.clear();
        damping.resize(probes.len(), [0.0; 6]);
        for (i, p) in probes.iter().enumerate() {
            if p.x[2] - p.radius > self.zmax {
                continue;
            }
            if let Some(t) = self.touch(p, law) {
                let tri = self.tris[t.tri as usize];
                for (j, &n) in tri.iter().enumerate() {
                    for k in 0..3 {
                        out[3 * n as usize + k] -= t.weights[j] * t.force[k];
                    }
                }
                let (d, vs) = (t.damping, t.surface_velocity);
                damping[i] = [d[0], d[1], d[2], vs[0], vs[1], vs[2]];
            }
        }
    }
}

/// Power the damping forces of a pass (per probe, as
/// [`FaceGeometry::reaction`] gives them) take out of the probes moving at
/// their velocities `probes` relative to the surface, W: c·vn² for the
/// pass's own probes.
pub fn damping_power(damping: &[[f64; 6]], probes: &[Probe]) -> f64 {
    damping
        .iter()
        .zip(probes)
        .map(|(d, p)| (0..3).map(|k| d[k] * (p.v[k] - d[3 + k])).sum::<f64>())
        .sum()
}

/// The triangles a query tests: one grid cell's list, or all.
enum Candidates<'a> {
    Cell(std::slice::Iter<'a, u32>),
    All(std::ops::Range<u32>),
}

impl Iterator for Candidates<'_> {
    type Item = u32;
    #[inline]
    fn next(&mut self) -> Option<u32> {
        match self {
            Candidates::Cell(it) => it.next().copied(),
            Candidates::All(r) => r.next(),
        }
    }
}

/// The shared handle an SPH model holds as one of its contact surfaces.
#[derive(Debug, Clone)]
pub struct FaceSurface {
    pub geometry: Arc<RwLock<FaceGeometry>>,
    /// Bits of the surface's highest z: a lock-free early out for particles
    /// far above it.
    zmax: Arc<AtomicU64>,
}

impl FaceSurface {
    pub fn new(g: FaceGeometry) -> Self {
        let z = g.zmax();
        FaceSurface {
            geometry: Arc::new(RwLock::new(g)),
            zmax: Arc::new(AtomicU64::new(z.to_bits())),
        }
    }

    /// Move the nodes (3 per local node); call between steps only.
    pub fn set_positions(&self, flat: &[f64]) {
        let mut g = self.geometry.write().expect("surface lock");
        g.set_positions(flat);
        self.zmax.store(g.zmax().to_bits(), Ordering::Relaxed);
    }

    /// The nodes' velocities (3 per local node) for the contact damping;
    /// call between steps only.
    pub fn set_velocities(&self, flat: &[f64]) {
        self.geometry
            .write()
            .expect("surface lock")
            .set_velocities(flat);
    }
}

impl ContactSurface for FaceSurface {
    fn contact(&self, law: &ContactLaw, p: &Probe) -> Option<([f64; 3], f64)> {
        if p.x[2] - p.radius > f64::from_bits(self.zmax.load(Ordering::Relaxed)) {
            return None;
        }
        let g = self.geometry.read().ok()?;
        g.touch(p, law).map(|t| (t.force, t.stiffness))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit square at z = 0 split into two triangles.
    fn square() -> FaceGeometry {
        let x = [
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        FaceGeometry::from_quads(
            &[[0, 3, 2, 1]],
            |n| x[n as usize],
            [0.0, 0.0, 1.0],
            1e-11,
            0.5,
        )
    }

    fn probe(x: [f64; 3], v: [f64; 3], a: f64, c: f64) -> Probe {
        Probe {
            x,
            v,
            radius: a,
            mass: 2.0,
            compliance: c,
        }
    }

    #[test]
    fn hertz_force_on_a_plane_and_reaction_balances() {
        let g = square();
        let (a, c) = (0.1, 1e-11);
        let law = ContactLaw::new(0.5, 0.0);
        let p = probe([0.3, 0.6, 0.08], [0.0; 3], a, c);
        let t = g.touch(&p, &law).unwrap();
        let delta: f64 = 0.02;
        let f = 4.0 / 3.0 / (2e-11) * (a * delta).sqrt() * delta;
        let rel = (t.force[2] - f).abs() / f;
        let mut r = Vec::new();
        g.reaction(&[p], &law, &mut r, &mut Vec::new());
        let sum: [f64; 3] = std::array::from_fn(|k| r.iter().skip(k).step_by(3).sum::<f64>());
        let bal = (0..3)
            .map(|k| (sum[k] + t.force[k]).abs())
            .fold(0.0, f64::max)
            / f;
        println!("surface: Hertz force error {rel:.2e} (tol 1e-12), reaction + force = {bal:.2e} (tol 1e-14)");
        assert!(rel < 1e-12 && bal < 1e-14);
        assert!(t.force[0] == 0.0 && t.force[1] == 0.0);
        assert!(g
            .touch(&probe([0.3, 0.6, 0.11], [0.0; 3], a, c), &law)
            .is_none());
        assert!(g
            .touch(&probe([1.3, 0.6, 0.05], [0.0; 3], a, c), &law)
            .is_none());
    }

    /// With `restitution: None` the damping is the particles' law on the
    /// velocity relative to the surface: the wall's force when the surface
    /// is still, none when the particle moves with it, and the reaction
    /// still balances the force.
    #[test]
    fn damping_acts_on_the_velocity_relative_to_the_surface() {
        let mut g = square();
        g.restitution = None;
        let (a, c) = (0.1, 1e-11);
        let law = ContactLaw::new(0.5, 0.0);
        let wall = nano::Wall::floor(0.0, 1.0 / 1e-11, 0.0);
        let v = [0.0, 0.0, -300.0];
        let p = probe([0.3, 0.6, 0.08], v, a, c);
        let still = g.touch(&p, &law).unwrap();
        let (fw, _) = wall.contact(&law, &p).unwrap();
        let rel = (still.force[2] - fw[2]).abs() / fw[2].abs();
        let elastic = g.touch(&probe(p.x, [0.0; 3], a, c), &law).unwrap();
        g.set_velocities(&v.repeat(4));
        let moving = g.touch(&p, &law).unwrap();
        let co = (moving.force[2] - elastic.force[2]).abs() / elastic.force[2];
        let mut r = Vec::new();
        g.set_velocities(&[0.0; 12]);
        let mut damping = Vec::new();
        g.reaction(&[p], &law, &mut r, &mut damping);
        let power = damping_power(&damping, &[p]);
        let sum: f64 = r.iter().skip(2).step_by(3).sum();
        let bal = (sum + still.force[2]).abs() / still.force[2];
        let c_d = law.damping(0.02, a, 1.0 / (2e-11), 2.0);
        let p_rel = (power - c_d * 9e4).abs() / (c_d * 9e4);
        println!(
            "surface damping: still vs wall {rel:.2e} (tol 1e-12), co-moving vs elastic {co:.2e} (tol 1e-12), reaction balance {bal:.2e} (tol 1e-14), power vs c v² {p_rel:.2e} (tol 1e-12); damped/elastic force {:.3}",
            still.force[2] / elastic.force[2]
        );
        assert!(rel < 1e-12 && co < 1e-12 && bal < 1e-14 && p_rel < 1e-12);
        assert!(
            still.force[2] > 1.01 * elastic.force[2],
            "approaching: damping pushes harder"
        );
    }

    /// The grid finds what the full scan finds: same triangle, gap and
    /// weights, for points over a deformed, graded surface.
    #[test]
    fn indexed_queries_equal_the_full_scan() {
        // A 12 × 12 quad patch, graded in x, with a bumpy height.
        let n = 12;
        let xs: Vec<f64> = (0..=n).map(|i| (i as f64 / n as f64).powf(1.6)).collect();
        let node = |i: usize, j: usize| (j * (n + 1) + i) as u32;
        let pos = |k: u32| {
            let (i, j) = (k as usize % (n + 1), k as usize / (n + 1));
            let (x, y) = (xs[i], j as f64 / n as f64);
            [x, y, 0.05 * (7.0 * x).sin() * (5.0 * y).cos()]
        };
        let mut quads = Vec::new();
        for j in 0..n {
            for i in 0..n {
                quads.push([
                    node(i, j),
                    node(i + 1, j),
                    node(i + 1, j + 1),
                    node(i, j + 1),
                ]);
            }
        }
        let mut g = FaceGeometry::from_quads(&quads, pos, [0.0, 0.0, 1.0], 1e-11, 0.2);
        g.edge_contact = true;
        let full = g.clone();
        let reach = 0.03;
        g.set_index_reach(reach);
        let mut rnd = crate::test_rng::lcg(7u64);
        let (mut differ, mut hits) = (0, 0);
        for _ in 0..20000 {
            let x = [1.2 * rnd() - 0.1, 1.2 * rnd() - 0.1, 0.16 * rnd() - 0.08];
            let r = reach * rnd();
            let (a, b) = (g.closest(&x, r), full.closest(&x, r));
            hits += a.is_some() as usize;
            let h = (g.height_at(x[0], x[1]), full.height_at(x[0], x[1]));
            if a != b || h.0 != h.1 {
                differ += 1;
            }
        }
        println!("surface grid: {differ} of 20000 queries differ from the full scan (tol 0); {hits} found a triangle");
        assert_eq!(differ, 0);
        assert!(hits > 1000);
    }
}
