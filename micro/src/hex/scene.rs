//! Ready-made scenes: a sphere hitting a graded block (the spray impact),
//! and the benchmark model built from it.

use materials::{Material, MaterialLibrary};

use crate::hex::conduction::ConductionSpec;
use crate::hex::mesh::{graded_block, hex_sphere, HexMesh, Part};
use crate::hex::solver::{BodySpec, HexModel, HexModelSpec, SymmetryPlane};
use crate::model::Params;

/// A particle (sphere) hitting a substrate (graded block) normally at the
/// block's top-centre. The block's top face is z = 0; the particle sits just
/// above it. `Quarter` and `Half` cut through the impact axis x = y = 0.
#[derive(Debug, Clone)]
pub struct ImpactScene {
    pub particle: Material,
    pub substrate: Material,
    /// Particle radius, m.
    pub radius: f64,
    /// Impact speed, m/s (the particle moves along −z).
    pub speed: f64,
    pub particle_temperature: f64,
    pub substrate_temperature: f64,
    /// Elements along the particle's central-cube edge (full sphere count).
    pub sphere_n: usize,
    /// Substrate element size at the impact point, m (default: the
    /// particle's element size).
    pub fine_size: Option<f64>,
    /// Half-width and depth of the block, in particle radii.
    pub block_half_width: f64,
    pub block_depth: f64,
    /// Extent of the fine zone, in particle radii.
    pub fine_extent: f64,
    pub growth: f64,
    pub part: Part,
    /// Non-reflecting tractions on the block's far faces.
    pub absorbing: bool,
    pub params: Params,
    /// Heat conduction within each body (None: adiabatic).
    pub conduction: Option<ConductionSpec>,
}

impl ImpactScene {
    /// Fe particle (`paper.fe`, 500 K) on Al-2024 (`paper.al2024`, 300 K):
    /// 20 µm diameter, 500 m/s, quarter model.
    pub fn cold_spray(lib: &MaterialLibrary) -> Self {
        ImpactScene {
            particle: lib.get("paper.fe").expect("paper.fe").clone(),
            substrate: lib.get("paper.al2024").expect("paper.al2024").clone(),
            radius: 10e-6,
            speed: 500.0,
            particle_temperature: 500.0,
            substrate_temperature: 300.0,
            sphere_n: 8,
            fine_size: None,
            block_half_width: 3.0,
            block_depth: 3.0,
            fine_extent: 1.2,
            growth: 1.15,
            part: Part::Quarter,
            absorbing: true,
            params: Params::default(),
            conduction: None,
        }
    }

    /// Particle element size at the surface, m.
    pub fn particle_size(&self) -> f64 {
        std::f64::consts::FRAC_PI_2 * self.radius / self.sphere_n as f64
    }

    pub fn meshes(&self) -> (HexMesh, HexMesh) {
        let r = self.radius;
        let fine = self.fine_size.unwrap_or(0.8 * self.particle_size());
        let w = self.block_half_width * r;
        let d = self.block_depth * r;
        let (xr, yr) = match self.part {
            Part::Full => ([-w, w], [-w, w]),
            Part::Half => ([0.0, w], [-w, w]),
            Part::Quarter => ([0.0, w], [0.0, w]),
        };
        let block = graded_block(
            xr,
            yr,
            [-d, 0.0],
            fine,
            self.fine_extent * r,
            self.growth,
            self.part,
        );
        let gap = 0.02 * fine;
        let sphere = hex_sphere([0.0, 0.0, r + gap], r, self.sphere_n, self.part);
        (sphere, block)
    }

    pub fn spec(&self) -> HexModelSpec {
        let (sphere, block) = self.meshes();
        let (mesh, elem_body) = HexMesh::merge(&[&sphere, &block]);
        let bodies = vec![
            BodySpec {
                name: "particle".into(),
                material: self.particle.clone(),
                velocity: [0.0, 0.0, -self.speed],
                temperature: self.particle_temperature,
            },
            BodySpec {
                name: "substrate".into(),
                material: self.substrate.clone(),
                velocity: [0.0; 3],
                temperature: self.substrate_temperature,
            },
        ];
        let mut spec = HexModelSpec::new(mesh, elem_body, bodies);
        match self.part {
            Part::Full => {}
            Part::Half => spec.symmetry.push(SymmetryPlane {
                axis: 0,
                coord: 0.0,
            }),
            Part::Quarter => {
                spec.symmetry.push(SymmetryPlane {
                    axis: 0,
                    coord: 0.0,
                });
                spec.symmetry.push(SymmetryPlane {
                    axis: 1,
                    coord: 0.0,
                });
            }
        }
        if self.absorbing {
            let w = self.block_half_width * self.radius;
            let d = self.block_depth * self.radius;
            let tol = 1e-9 * w;
            let full = self.part == Part::Full;
            let half_or_full = self.part != Part::Quarter;
            let far = |p: [f64; 3]| -> bool {
                (p[2] + d).abs() < tol
                    || (p[0] - w).abs() < tol
                    || (p[1] - w).abs() < tol
                    || (full && (p[0] + w).abs() < tol)
                    || (half_or_full && (p[1] + w).abs() < tol)
            };
            let off = sphere.nodes.len() as u32;
            spec.non_reflecting = block
                .boundary_faces()
                .into_iter()
                .filter(|f| {
                    // All four nodes on the same far plane.
                    let p = f.map(|n| block.nodes[n as usize]);
                    far(p[0]) && far(p[1]) && far(p[2]) && far(p[3]) && {
                        let same = |a: usize, c: f64| p.iter().all(|q| (q[a] - c).abs() < tol);
                        same(2, -d) || same(0, w) || same(1, w) || same(0, -w) || same(1, -w)
                    }
                })
                .map(|f| f.map(|n| n + off))
                .collect();
        }
        spec.contact = vec![(0, 1)];
        spec.params = self.params;
        spec.conduction = self.conduction;
        spec
    }

    pub fn build(&self) -> Result<HexModel, String> {
        HexModel::new(self.spec())
    }
}

/// A cold-spray impact scene (Fe sphere on a graded Al block, quarter
/// model) with about `n_elems_target` elements, for benchmarking.
pub fn bench_model(n_elems_target: usize) -> HexModel {
    let lib = MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .expect("material library");
    let mut scene = ImpactScene::cold_spray(&lib);
    let mut n = 4;
    loop {
        scene.sphere_n = n;
        let (s, b) = scene.meshes();
        if s.elems.len() + b.elems.len() >= n_elems_target || n > 400 {
            break;
        }
        n += 2;
    }
    scene.build().expect("bench scene")
}
