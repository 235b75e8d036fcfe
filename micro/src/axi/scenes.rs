//! Ready-made model specs for the scenes splat runs and verifies.

use super::mesh::AxiMesh;
use super::solver::{AxiModel, AxiModelSpec, BodySpec, Line, RigidWall};
use crate::model::Params;
use materials::Material;

/// A sphere (body 0) hitting a half-space block (body 1) along −z, with
/// frictionless contact and non-reflecting side and base.
#[derive(Debug, Clone)]
pub struct SphereImpact {
    pub particle: Material,
    pub substrate: Material,
    /// Particle diameter, m.
    pub diameter: f64,
    /// Impact speed, m/s (the particle moves along −z).
    pub velocity: f64,
    pub particle_temperature: f64,
    pub substrate_temperature: f64,
    /// Elements along the particle radius; the substrate's fine size matches.
    pub elems_per_radius: usize,
    /// Substrate radius and depth in particle radii.
    pub substrate_radius: f64,
    pub substrate_depth: f64,
    /// Fine zone of the substrate (radius and depth) in particle radii.
    pub fine_extent: f64,
    pub growth: f64,
    /// Initial gap between the particle's pole and the substrate, in fine sizes.
    pub gap: f64,
    pub params: Params,
}

impl SphereImpact {
    /// Defaults: 20 elements per radius, substrate 5 R wide and deep, fine
    /// within 1.5 R, growth 1.1, particle 500 K, substrate 300 K.
    pub fn new(particle: Material, substrate: Material, diameter: f64, velocity: f64) -> Self {
        SphereImpact {
            particle,
            substrate,
            diameter,
            velocity,
            particle_temperature: 500.0,
            substrate_temperature: 300.0,
            elems_per_radius: 20,
            substrate_radius: 5.0,
            substrate_depth: 5.0,
            fine_extent: 1.5,
            growth: 1.1,
            gap: 0.05,
            params: Params::default(),
        }
    }

    pub fn meshes(&self) -> (AxiMesh, AxiMesh) {
        let r = 0.5 * self.diameter;
        let h = r / self.elems_per_radius as f64;
        let disc = AxiMesh::disc(r + self.gap * h, r, self.elems_per_radius);
        let sub = AxiMesh::graded_rect(
            self.substrate_radius * r,
            0.0,
            self.substrate_depth * r,
            h,
            self.fine_extent * r,
            self.growth,
        );
        (disc, sub)
    }

    pub fn spec(&self) -> AxiModelSpec {
        let r = 0.5 * self.diameter;
        let (disc, sub) = self.meshes();
        let bodies = vec![
            BodySpec {
                name: "particle".into(),
                material: self.particle.clone(),
                velocity: [0.0, -self.velocity],
                temperature: self.particle_temperature,
            },
            BodySpec {
                name: "substrate".into(),
                material: self.substrate.clone(),
                velocity: [0.0, 0.0],
                temperature: self.substrate_temperature,
            },
        ];
        let mut spec = AxiModelSpec::new(&[disc, sub], bodies);
        spec.non_reflecting = vec![
            Line::R(self.substrate_radius * r),
            Line::Z(-self.substrate_depth * r),
        ];
        spec.contact_pairs = vec![(0, 1)];
        spec.params = self.params;
        spec
    }
}

/// Taylor bar on a rigid frictionless wall at z = 0: `nr × nz` elements,
/// bar from z = 0 to `length`, moving at −`velocity`.
#[allow(clippy::too_many_arguments)]
pub fn taylor_bar(
    material: Material,
    radius: f64,
    length: f64,
    nr: usize,
    nz: usize,
    velocity: f64,
    temperature: f64,
    params: Params,
) -> AxiModelSpec {
    let bar = AxiMesh::rect(nr, nz, radius, 0.0, length);
    let mut spec = AxiModelSpec::new(
        &[bar],
        vec![BodySpec {
            name: "bar".into(),
            material,
            velocity: [0.0, -velocity],
            temperature,
        }],
    );
    spec.rigid_walls = vec![RigidWall { z: 0.0 }];
    spec.params = params;
    spec
}

/// Plate impact in uniaxial strain: a flyer column (body 0, above z = 0,
/// `flyer_length` long, moving at −`velocity`) on a target column (body 1,
/// below z = 0), square cells of size `h`, `nr` columns of radius `nr h`,
/// radial rollers on the outer radius, contact between the two, a
/// non-reflecting base.
#[allow(clippy::too_many_arguments)]
pub fn plate_column(
    flyer: Material,
    target: Material,
    flyer_length: f64,
    target_length: f64,
    velocity: f64,
    h: f64,
    nr: usize,
    params: Params,
) -> AxiModelSpec {
    let r_max = nr as f64 * h;
    let nf = (flyer_length / h).round() as usize;
    let nt = (target_length / h).round() as usize;
    let gap = 1e-3 * h;
    let f = AxiMesh::rect(nr, nf, r_max, gap, gap + nf as f64 * h);
    let t = AxiMesh::rect(nr, nt, r_max, -(nt as f64) * h, 0.0);
    let bodies = vec![
        BodySpec {
            name: "flyer".into(),
            material: flyer,
            velocity: [0.0, -velocity],
            temperature: 300.0,
        },
        BodySpec {
            name: "target".into(),
            material: target,
            velocity: [0.0, 0.0],
            temperature: 300.0,
        },
    ];
    let mut spec = AxiModelSpec::new(&[f, t], bodies);
    spec.symmetry = vec![Line::R(r_max)];
    spec.non_reflecting = vec![Line::Z(-(nt as f64) * h)];
    spec.contact_pairs = vec![(0, 1)];
    spec.params = params;
    spec
}

/// A disc-on-substrate impact scene of about `n_elems_target` elements
/// (20 µm `paper.fe` sphere at 500 m/s on `paper.al2024`), for timing.
pub fn bench_model(n_elems_target: usize) -> AxiModel {
    let (fe, al) = bench_materials();
    let mut n = 4;
    loop {
        let mut s = SphereImpact::new(fe.clone(), al.clone(), 20e-6, 500.0);
        s.elems_per_radius = n;
        s.growth = 1.04;
        s.fine_extent = 2.0;
        let (a, b) = s.meshes();
        if a.elems.len() + b.elems.len() >= n_elems_target || n > 4000 {
            return AxiModel::new(s.spec()).expect("bench scene");
        }
        n = (n as f64 * 1.05).ceil() as usize;
    }
}

fn bench_materials() -> (Material, Material) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials");
    let lib = materials::MaterialLibrary::load_dir(dir).expect("material library");
    (
        lib.get("paper.fe").expect("paper.fe").clone(),
        lib.get("paper.al2024").expect("paper.al2024").clone(),
    )
}
