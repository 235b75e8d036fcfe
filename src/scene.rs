//! From a case to a runnable model: meshes, bodies, boundaries, metrics and
//! the model plan that `splat check` prints.

use crate::case::{Case, CaseError, Conduction, Geometry, Kind, LoadedCase, StrengthOverride};
use crate::metrics::{MetricKind, MetricsTracker};
use crate::run::{BuiltScene, Probe};
use crate::sim::{fe, Simulation};
use materials::{Material, Strength};
use micro::axi::mesh::AxiMesh;
use micro::axi::solver::{
    AxiModel, AxiModelSpec, BodySpec as AxiBody, Line, PrescribedVelocity as AxiPrescribed,
};
use micro::hex::mesh::{box_mesh, cylinder, graded_block, hex_sphere, Part};
use micro::hex::solver::{
    BodySpec as HexBody, HexModel, HexModelSpec, PrescribedVelocity, RigidWall, SymmetryPlane,
};
use micro::{CellKind, FeModel, Params};
use std::collections::BTreeMap;

/// Cells of a graded 1D line: uniform `fine` over `extent`, then growing by `growth`.
pub fn graded_count(length: f64, fine: f64, extent: f64, growth: f64) -> usize {
    // Saturating: absurd inputs give a huge count (refused by the memory check), never a panic.
    let uniform = (extent.min(length) / fine).ceil();
    if !uniform.is_finite() || uniform > 1e12 {
        return usize::MAX / 64;
    }
    let mut n = uniform as usize;
    let (mut x, mut h) = (extent.min(length), fine);
    while x < length * (1.0 - 1e-9) && n < 1_000_000_000 {
        h *= growth.max(1.0 + 1e-6);
        x += h;
        n += 1;
    }
    n.max(1)
}

/// Element count estimate used before meshing (memory check, plan).
pub fn estimate_elements(case: &Case) -> usize {
    let pi = std::f64::consts::PI;
    match case.kind {
        Kind::Impact => {
            let (Some(p), Some(s)) = (&case.particle, &case.substrate) else {
                return 0;
            };
            let n = p.elements_across as f64;
            let nr = graded_count(s.half_width.0, s.fine_size.0, s.fine_extent.0, s.growth) as f64;
            let nz = graded_count(s.depth.0, s.fine_size.0, s.fine_extent.0, s.growth) as f64;
            let (part, sub) = match case.geometry {
                Geometry::Axisymmetric => (pi * n * n / 8.0, nr * nz),
                Geometry::Quarter => (pi * n * n * n / 24.0, nr * nr * nz),
                Geometry::Half => (pi * n * n * n / 12.0, 2.0 * nr * nr * nz),
                Geometry::Full | Geometry::Auto => (pi * n * n * n / 6.0, 4.0 * nr * nr * nz),
            };
            let particles = if case.second_particle.is_some() {
                2.0
            } else {
                1.0
            };
            (part * particles + sub) as usize
        }
        Kind::Taylor => {
            let Some(b) = &case.bar else { return 0 };
            let (nr, na) = (b.elements_radial, b.elements_axial);
            match case.geometry {
                Geometry::Axisymmetric => nr * na,
                Geometry::Quarter => 3 * nr * nr * na,
                Geometry::Half => 6 * nr * nr * na,
                Geometry::Full | Geometry::Auto => 12 * nr * nr * na,
            }
        }
        Kind::PlateImpact => {
            case.flyer.as_ref().map_or(0, |f| f.elements)
                + case.target.as_ref().map_or(0, |t| t.elements)
        }
        Kind::ElasticWave => case.column.as_ref().map_or(0, |c| c.elements),
        Kind::Coupled => crate::scene_coupled::estimate_size(case),
        Kind::AgglomerateImpact => {
            // Particles: solid volume / spacing³; the memory check treats them like elements.
            let solid = |d: f64, phi: f64, across: usize, dp: f64| {
                let n = (across as f64).powi(3);
                (1.0 - phi) * d * d * d / (dp * dp * dp) * n
            };
            let a = case.agglomerate.as_ref().map_or(0.0, |a| {
                solid(
                    a.diameter.0,
                    a.porosity,
                    a.particles_across_primary,
                    a.primary_mean_diameter.0,
                ) * 0.52
            });
            let b = case.bed.as_ref().map_or(0.0, |b| {
                let v = 4.0 * b.half_width.0 * b.half_width.0 * b.depth.0;
                (1.0 - b.porosity) * v / b.primary_mean_diameter.0.powi(3)
                    * 1.9
                    * (b.particles_across_primary as f64).powi(3)
            });
            // The FE substrate block of state 2, as in the FE impact.
            let fe = case.substrate.as_ref().map_or(0.0, |s| {
                let nr = graded_count(s.half_width.0, s.fine_size.0, s.fine_extent.0, s.growth);
                let nz = graded_count(s.depth.0, s.fine_size.0, s.fine_extent.0, s.growth);
                4.0 * nr as f64 * nr as f64 * nz as f64
            });
            (a + b + fe) as usize
        }
    }
}

/// Params from the case's `[solver]` table over the documented defaults.
pub fn params(case: &Case) -> Params {
    let s = &case.solver;
    let d = Params::default();
    Params {
        dt_safety: s.dt_safety.unwrap_or(d.dt_safety),
        bulk_q_linear: s.bulk_q_linear.unwrap_or(d.bulk_q_linear),
        bulk_q_quadratic: s.bulk_q_quadratic.unwrap_or(d.bulk_q_quadratic),
        hourglass: s.hourglass.unwrap_or(d.hourglass),
        contact_penalty: s.contact_penalty.unwrap_or(d.contact_penalty),
        erosion: s.erosion.unwrap_or(d.erosion),
        erode_on_failure: s.erode_on_failure.unwrap_or(d.erode_on_failure),
        ..d
    }
}

fn with_override(m: Material, o: StrengthOverride) -> Material {
    match o {
        StrengthOverride::Material => m,
        StrengthOverride::Hydrodynamic => m.with_strength(Strength::Hydrodynamic),
        StrengthOverride::Elastic => m.with_strength(Strength::Elastic),
    }
}

fn part(g: Geometry) -> Part {
    match g {
        Geometry::Quarter => Part::Quarter,
        Geometry::Half => Part::Half,
        _ => Part::Full,
    }
}

/// Symmetry planes of a hex model: x = 0 for half and quarter, y = 0 for quarter.
fn symmetry_planes(g: Geometry) -> Vec<SymmetryPlane> {
    match g {
        Geometry::Quarter => vec![
            SymmetryPlane {
                axis: 0,
                coord: 0.0,
            },
            SymmetryPlane {
                axis: 1,
                coord: 0.0,
            },
        ],
        Geometry::Half => vec![SymmetryPlane {
            axis: 0,
            coord: 0.0,
        }],
        _ => vec![],
    }
}

/// A built model plus the facts the plan reports.
pub struct Assembled {
    pub model: Box<dyn Simulation>,
    pub metrics: MetricKind,
    pub plan: BTreeMap<String, String>,
    pub sample_every_step: bool,
}

/// Mechanical steps per conduction solve when the case does not say: ~0.16
/// ns at case resolution. Measured on the seed's 500 m/s case at case
/// resolution, a solve every 50 steps is not converged against every 10
/// (mean eps_p +22 % against +12 % over adiabatic, energy error 1.9e-3
/// against 7.3e-4), though at 20 elements per radius they agree to 1 K in
/// peak temperature (micro/tests/axi_conduction.rs). A solve costs about
/// 4 to 9 mechanical steps, so every 10 steps roughly doubles the cost.
pub const DEFAULT_CONDUCTION_EVERY: u32 = 10;

/// Whether the case's model is one of the FE solvers (axisymmetric or 3D
/// hex), the ones that model heat conduction.
pub fn is_fe(case: &Case) -> bool {
    !matches!(case.kind, Kind::AgglomerateImpact | Kind::Coupled)
}

/// Whether the case's model has an FE body that can conduct heat: the FE
/// solvers, the coupled model's FE parent, and the FE block under an
/// agglomerate (the SPH side stays adiabatic).
pub fn has_fe(case: &Case) -> bool {
    is_fe(case)
        || case.kind == Kind::Coupled
        || (case.kind == Kind::AgglomerateImpact && case.substrate.is_some())
}

/// Whether the case's model is the axisymmetric FE solver.
pub fn is_fe_axi(case: &Case) -> bool {
    case.geometry == Geometry::Axisymmetric && is_fe(case)
}

/// CPU time of a conduction solve per element (2-core reference machine):
/// axisymmetric, sparse Cholesky, 0.4–1.1 µs (3.3k–108k elements,
/// micro/tests/axi_conduction.rs); 3D hex, Jacobi CG, 0.8–1.0 µs (51k–57k
/// elements, micro/tests/hex_conduction.rs `conduction_cost`, where the
/// Cholesky fill-in costs 11–20 µs), ns.
pub fn conduction_solve_ns(case: &Case) -> f64 {
    if is_fe_axi(case) {
        800.0
    } else {
        1_000.0
    }
}

/// Relative residual the 3D models' CG conduction solves reach (the heat
/// moved is conserved to rounding whatever it is).
pub const HEX_CG_TOLERANCE: f64 = 1e-10;

/// Whether the model is built with conduction: as the case says, or with
/// "auto" (the default) where the Fourier number over the finest element
/// says it matters, in the FE bodies (`has_fe`; axisymmetric and 3D: a solve every
/// `DEFAULT_CONDUCTION_EVERY` steps costs ~0.1 µs per element-step, see
/// `conduction_solve_ns`).
pub fn conduction_on(lc: &LoadedCase) -> bool {
    match lc.case.solver.conduction.unwrap_or(Conduction::Auto) {
        Conduction::On => has_fe(&lc.case),
        Conduction::Off => false,
        Conduction::Auto => has_fe(&lc.case) && crate::reduction::conduction_matters(lc),
    }
}

/// The conduction an FE model is built with (None: adiabatic).
pub(crate) fn conduction(lc: &LoadedCase) -> Option<micro::conduction::ConductionSpec> {
    conduction_on(lc).then(|| {
        let every = lc
            .case
            .solver
            .conduction_every_steps
            .unwrap_or(DEFAULT_CONDUCTION_EVERY);
        let spec = micro::conduction::ConductionSpec::every(every);
        // A 3D mesh's Cholesky factor fills in; CG does not (see
        // `conduction_solve_ns`).
        if is_fe_axi(&lc.case) {
            spec
        } else {
            spec.with_cg(HEX_CG_TOLERANCE)
        }
    })
}

pub fn build(lc: &LoadedCase) -> Result<BuiltScene, CaseError> {
    let case = &lc.case;
    let bad = |field: &str, msg: String| CaseError::new(lc.file(), field, msg);
    if case.solver.conduction == Some(Conduction::On) && !has_fe(case) {
        return Err(bad(
            "solver.conduction",
            "heat conduction is modelled in FE bodies only (kinds impact, taylor, plate_impact, elastic_wave, coupled, and agglomerate_impact on a [substrate]); allowed here: false or \"auto\"".into(),
        ));
    }
    let a = match (case.kind, case.geometry) {
        (Kind::Impact, Geometry::Axisymmetric) => impact_axi(lc)?,
        (Kind::Impact, g) => impact_hex(lc, g)?,
        (Kind::Taylor, Geometry::Axisymmetric) => taylor_axi(lc)?,
        (Kind::Taylor, g) => taylor_hex(lc, g)?,
        (Kind::PlateImpact, g) | (Kind::ElasticWave, g) => column(lc, g)?,
        (Kind::AgglomerateImpact, _) => crate::scene_sph::agglomerate_impact(lc)?,
        (Kind::Coupled, _) => crate::scene_coupled::build(lc)?,
    };
    let mut plan = a.plan;
    crate::reduction::decisions(lc, &mut plan);
    let model = a.model;
    let f0 = match model.snapshot() {
        crate::sim::Snapshot::Fe(f) => f,
        crate::sim::Snapshot::Sph(_) => micro::Fields::default(),
    };
    let probes = probes(lc, &f0).map_err(|m| bad("probes", m))?;
    let dt = model.stable_dt();
    let steps = (case.end_time.0 / dt).ceil();
    let elements = model.live();
    let unit = model.unit();
    // Planning figures per element- or particle-step with 2 threads on the
    // 2-core reference machine (CPU time of `splat bench` scenes, issue notes
    // 2026-12-14); the targets are lower (60 / 150 / 700 ns).
    const NS_PARTICLE: f64 = 1000.0;
    let mut ns_element = match f0.kind {
        Some(CellKind::AxiQuad4) => 85.0,
        _ => 185.0,
    };
    // A conduction solve once every `every_steps` steps.
    if let Some(c) = conduction(lc) {
        ns_element += (conduction_solve_ns(case) / c.every_steps as f64).round();
    }
    if unit == "element" {
        plan.insert("elements".into(), elements.to_string());
        plan.insert("nodes".into(), f0.coords0.len().to_string());
    }
    plan.insert("dt_initial".into(), format!("{dt:.3e} s"));
    plan.insert(
        "steps_estimated".into(),
        format!("{steps:.0} (before deformation shrinks dt)"),
    );
    let work = model.work_rate();
    let seconds = case.end_time.0
        * (work.element_steps * ns_element + work.particle_steps * NS_PARTICLE)
        * 1e-9;
    let rate = match (work.element_steps > 0.0, work.particle_steps > 0.0) {
        (true, true) => format!(
            "{ns_element} ns per element-step and {NS_PARTICLE} ns per particle-step ({:.3e} element-steps and {:.3e} SPH particle-steps)",
            work.element_steps * case.end_time.0,
            work.particle_steps * case.end_time.0
        ),
        (false, true) => format!("{NS_PARTICLE} ns per particle-step"),
        _ => format!("{ns_element} ns per element-step"),
    };
    plan.insert(
        "run_time_estimated".into(),
        format!("{seconds:.1} s at {rate}"),
    );
    // The model's own arrays: FE elements and SPH particles at their
    // planning sizes (the process adds the binary and the libraries).
    let (n_fe, n_sph) = model.zones();
    plan.insert(
        "memory_estimated".into(),
        format!(
            "{:.1} MiB",
            (n_fe as f64 * crate::validate::BYTES_PER_ELEMENT
                + n_sph as f64 * crate::scene_coupled::BYTES_PER_PARTICLE)
                / 1048576.0
        ),
    );
    Ok(BuiltScene {
        case_name: case.name.clone(),
        model,
        metrics: MetricsTracker::new(a.metrics),
        probes,
        end_time: case.end_time.0,
        frames: case.frames,
        sample_every_step: a.sample_every_step,
        plan,
    })
}

pub fn plan_base(geometry: &str, why: &str) -> BTreeMap<String, String> {
    let mut p = BTreeMap::new();
    p.insert("geometry".into(), geometry.into());
    p.insert("geometry_reason".into(), why.into());
    p
}

fn impact_axi(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let (p, s) = (
        case.particle.as_ref().unwrap(),
        case.substrate.as_ref().unwrap(),
    );
    let pm = lc.material(&p.material, "particle.material")?;
    let sm = lc.material(&s.material, "substrate.material")?;
    let r = 0.5 * p.diameter.0;
    let disc = AxiMesh::disc(r + p.gap.0, r, (p.elements_across / 2).max(2));
    let sub = AxiMesh::graded_rect(
        s.half_width.0,
        0.0,
        s.depth.0,
        s.fine_size.0,
        s.fine_extent.0,
        s.growth,
    );
    let (np, ns) = (disc.elems.len(), sub.elems.len());
    let bodies = vec![
        AxiBody {
            name: "particle".into(),
            material: pm,
            velocity: [0.0, -p.velocity.0],
            temperature: p.temperature.0,
        },
        AxiBody {
            name: "substrate".into(),
            material: sm,
            velocity: [0.0, 0.0],
            temperature: s.temperature.0,
        },
    ];
    let mut spec = AxiModelSpec::new(&[disc, sub], bodies);
    if s.non_reflecting {
        spec.non_reflecting = vec![Line::R(s.half_width.0), Line::Z(-s.depth.0)];
    } else {
        spec.symmetry = vec![Line::R(s.half_width.0), Line::Z(-s.depth.0)];
    }
    spec.contact_pairs = vec![(0, 1)];
    spec.params = params(case);
    spec.conduction = conduction(lc);
    let model =
        AxiModel::new(spec).map_err(|e| CaseError::new(lc.file(), "mesh", e.to_string()))?;
    let mut plan = plan_base(
        "axisymmetric (4-node quads in r-z)",
        "one particle on the impact axis: the scene is axisymmetric",
    );
    plan.insert("elements_particle".into(), np.to_string());
    plan.insert("elements_substrate".into(), ns.to_string());
    plan.insert("substrate_bounds".into(), bounds_reason(s));
    Ok(Assembled {
        model: fe(model),
        metrics: MetricKind::Impact {
            particle_body: 0,
            substrate_body: 1,
            d0: p.diameter.0,
        },
        plan,
        sample_every_step: false,
    })
}

fn bounds_reason(s: &crate::case::SubstrateInput) -> String {
    if s.non_reflecting {
        "non-reflecting (viscous) sides and base: waves leave instead of returning".into()
    } else {
        "roller sides and base: waves reflect".into()
    }
}

/// Hex element count along the O-grid cube edge that gives about `across` elements over the diameter.
fn sphere_cube_edge(across: usize) -> usize {
    ((across as f64 * 0.42).round() as usize).max(2)
}

fn impact_hex(lc: &LoadedCase, g: Geometry) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let (p, s) = (
        case.particle.as_ref().unwrap(),
        case.substrate.as_ref().unwrap(),
    );
    let pm = lc.material(&p.material, "particle.material")?;
    let sm = lc.material(&s.material, "substrate.material")?;
    let r = 0.5 * p.diameter.0;
    let part = part(g);
    let n = sphere_cube_edge(p.elements_across);
    let w = s.half_width.0;
    let lo = if g == Geometry::Full { -w } else { 0.0 };
    let ylo = if g == Geometry::Quarter { 0.0 } else { -w };
    let sphere = hex_sphere([0.0, 0.0, r + p.gap.0], r, n, part);
    let block = graded_block(
        [lo, w],
        [ylo, w],
        [-s.depth.0, 0.0],
        s.fine_size.0,
        s.fine_extent.0,
        s.growth,
        part,
    );
    let mut meshes = vec![sphere, block];
    let mut bodies = vec![
        HexBody {
            name: "particle".into(),
            material: pm.clone(),
            velocity: [0.0, 0.0, -p.velocity.0],
            temperature: p.temperature.0,
        },
        HexBody {
            name: "substrate".into(),
            material: sm,
            velocity: [0.0; 3],
            temperature: s.temperature.0,
        },
    ];
    let mut contact = vec![(0, 1)];
    if let Some(sp) = &case.second_particle {
        // Offset along +y so the half model's plane x = 0 holds both axes.
        let z = 3.0 * r + p.gap.0 + sp.gap.0;
        let second = hex_sphere(
            [0.0, sp.offset.0, z],
            r,
            n,
            if sp.offset.0 == 0.0 { part } else { Part::Half },
        );
        meshes.push(second);
        bodies.push(HexBody {
            name: "second_particle".into(),
            material: pm,
            velocity: [0.0, 0.0, -sp.velocity.map_or(p.velocity.0, |v| v.0)],
            temperature: sp.temperature.map_or(p.temperature.0, |t| t.0),
        });
        contact.extend([(2, 1), (2, 0)]);
    }
    let counts: Vec<usize> = meshes.iter().map(|m| m.elems.len()).collect();
    let refs: Vec<&micro::hex::mesh::HexMesh> = meshes.iter().collect();
    let (mesh, elem_body) = micro::hex::mesh::HexMesh::merge(&refs);
    let sub_nodes_off: usize = meshes[0].nodes.len();
    let sub_nodes_end = sub_nodes_off + meshes[1].nodes.len();
    let tol = 1e-9 * w;
    let mut spec = HexModelSpec::new(mesh, elem_body, bodies);
    spec.symmetry = symmetry_planes(g);
    spec.conduction = conduction(lc);
    let side = move |x: [f64; 3]| {
        (x[0] - w).abs() < tol
            || (x[1] - w).abs() < tol
            || (g != Geometry::Quarter && (x[1] + w).abs() < tol)
            || (g == Geometry::Full && (x[0] + w).abs() < tol)
            || (x[2] + s.depth.0).abs() < tol
    };
    let faces: Vec<[u32; 4]> = spec
        .mesh
        .faces_where(side)
        .into_iter()
        .filter(|f| {
            f.iter()
                .all(|&v| (v as usize) >= sub_nodes_off && (v as usize) < sub_nodes_end)
        })
        .collect();
    if s.non_reflecting {
        spec.non_reflecting = faces;
    } else {
        let mut fixed: Vec<u32> = faces.iter().flatten().copied().collect();
        fixed.sort_unstable();
        fixed.dedup();
        spec.fixed = fixed;
    }
    spec.contact = contact;
    spec.params = params(case);
    let model = HexModel::new(spec).map_err(|e| CaseError::new(lc.file(), "mesh", e))?;
    let (geo, why) = match g {
        Geometry::Quarter => (
            "3D quarter model (symmetry planes x = 0, y = 0)",
            "one particle on the axis; quarter of the 3D model",
        ),
        Geometry::Half => (
            "3D half model (symmetry plane x = 0)",
            "particles on offset axes share one plane of symmetry",
        ),
        _ => ("full 3D", "as asked: no symmetry is used"),
    };
    let mut plan = plan_base(geo, why);
    plan.insert("elements_particle".into(), counts[0].to_string());
    plan.insert("elements_substrate".into(), counts[1].to_string());
    if counts.len() > 2 {
        plan.insert("elements_second_particle".into(), counts[2].to_string());
    }
    plan.insert("substrate_bounds".into(), bounds_reason(s));
    Ok(Assembled {
        model: fe(model),
        metrics: MetricKind::Impact {
            particle_body: 0,
            substrate_body: 1,
            d0: p.diameter.0,
        },
        plan,
        sample_every_step: false,
    })
}

fn taylor_axi(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let b = case.bar.as_ref().unwrap();
    let m = lc.material(&b.material, "bar.material")?;
    let mut spec = micro::axi::scenes::taylor_bar(
        m,
        b.radius.0,
        b.length.0,
        b.elements_radial,
        b.elements_axial,
        b.velocity.0,
        b.temperature.0,
        params(case),
    );
    spec.conduction = conduction(lc);
    let model =
        AxiModel::new(spec).map_err(|e| CaseError::new(lc.file(), "mesh", e.to_string()))?;
    Ok(Assembled {
        model: fe(model),
        metrics: MetricKind::Taylor { bar_body: 0 },
        plan: plan_base(
            "axisymmetric (4-node quads in r-z)",
            "a bar on its axis hitting a wall normally",
        ),
        sample_every_step: false,
    })
}

fn taylor_hex(lc: &LoadedCase, g: Geometry) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let b = case.bar.as_ref().unwrap();
    let m = lc.material(&b.material, "bar.material")?;
    let mesh = cylinder(
        b.radius.0,
        b.length.0,
        b.elements_radial,
        b.elements_axial,
        part(g),
    );
    let ne = mesh.elems.len();
    let bodies = vec![HexBody {
        name: "bar".into(),
        material: m,
        velocity: [0.0, 0.0, -b.velocity.0],
        temperature: b.temperature.0,
    }];
    let mut spec = HexModelSpec::new(mesh, vec![0; ne], bodies);
    spec.symmetry = symmetry_planes(g);
    spec.conduction = conduction(lc);
    spec.rigid_walls = vec![RigidWall {
        axis: 2,
        coord: 0.0,
        normal_sign: 1.0,
    }];
    spec.params = params(case);
    let model = HexModel::new(spec).map_err(|e| CaseError::new(lc.file(), "mesh", e))?;
    Ok(Assembled {
        model: fe(model),
        metrics: MetricKind::Taylor { bar_body: 0 },
        plan: plan_base(
            &format!("3D {g:?} model (hex)"),
            "3D check of the axisymmetric benchmark",
        ),
        sample_every_step: false,
    })
}

/// Uniaxial-strain columns: the elastic wave (one body, a velocity pulse on
/// its top) and the plate impact (flyer above target, in contact).
fn column(lc: &LoadedCase, g: Geometry) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let p = params(case);
    // (material, z0, z1, elements, velocity, temperature)
    let mut parts: Vec<(Material, f64, f64, usize, f64, f64, &str)> = Vec::new();
    let mut pulse = None;
    if let Some(col) = &case.column {
        let m = with_override(lc.material(&col.material, "column.material")?, col.strength);
        parts.push((m, 0.0, col.length.0, col.elements, 0.0, 293.15, "column"));
        pulse = Some((-col.pulse_velocity.0, col.pulse_duration.0));
    } else {
        let (f, t) = (case.flyer.as_ref().unwrap(), case.target.as_ref().unwrap());
        let fm = with_override(lc.material(&f.material, "flyer.material")?, f.strength);
        let tm = with_override(lc.material(&t.material, "target.material")?, t.strength);
        let h = t.thickness.0 / t.elements as f64;
        let gap = 1e-3 * h;
        parts.push((
            fm,
            gap,
            gap + f.thickness.0,
            f.elements,
            -f.velocity.0,
            f.temperature.0,
            "flyer",
        ));
        parts.push((
            tm,
            -t.thickness.0,
            0.0,
            t.elements,
            -t.velocity.0,
            t.temperature.0,
            "target",
        ));
    }
    let h = (parts.last().unwrap().2 - parts.last().unwrap().1) / parts.last().unwrap().3 as f64;
    // Gauges in the loaded body (the column, or the target): 30 % and 70 % along it,
    // measured from the end the wave enters.
    let (g_lo, g_hi) = {
        let last = parts.last().unwrap();
        let (z0, z1) = (last.1, last.2);
        (z1 - 0.3 * (z1 - z0), z1 - 0.7 * (z1 - z0))
    };
    let shock = case.column.is_none();
    let gauge_body = (parts.len() - 1) as u32;
    let (model, zs, bodies_of): (Box<dyn FeModel>, Vec<f64>, Vec<u32>) =
        if g == Geometry::Axisymmetric {
            let meshes: Vec<AxiMesh> = parts
                .iter()
                .map(|q| AxiMesh::rect(1, q.3, h, q.1, q.2))
                .collect();
            let bodies = parts
                .iter()
                .map(|q| AxiBody {
                    name: q.6.into(),
                    material: q.0.clone(),
                    velocity: [0.0, q.4],
                    temperature: q.5,
                })
                .collect();
            let mut spec = AxiModelSpec::new(&meshes, bodies);
            spec.symmetry = vec![Line::R(h)];
            if parts.len() == 2 {
                spec.contact_pairs = vec![(0, 1)];
                spec.non_reflecting = vec![Line::Z(parts[1].1)];
            }
            if let Some((v, until)) = pulse {
                let top = parts[0].2;
                let nodes = spec
                    .mesh
                    .nodes
                    .iter()
                    .enumerate()
                    .filter(|(_, x)| (x[1] - top).abs() < 1e-9 * top.abs().max(h))
                    .map(|(i, _)| i as u32)
                    .collect();
                spec.prescribed = vec![AxiPrescribed {
                    nodes,
                    velocity: [0.0, v],
                    until_time: until,
                }];
            }
            spec.params = p;
            spec.conduction = conduction(lc);
            let zs = spec
                .mesh
                .elems
                .iter()
                .map(|e| {
                    e.iter()
                        .map(|&n| spec.mesh.nodes[n as usize][1])
                        .sum::<f64>()
                        / 4.0
                })
                .collect::<Vec<_>>();
            let bodies_of = spec.elem_body.clone();
            let model = AxiModel::new(spec)
                .map_err(|e| CaseError::new(lc.file(), "mesh", e.to_string()))?;
            (Box::new(model), zs, bodies_of)
        } else {
            let meshes: Vec<micro::hex::mesh::HexMesh> = parts
                .iter()
                .map(|q| box_mesh(1, 1, q.3, [[0.0, h], [0.0, h], [q.1, q.2]]))
                .collect();
            let refs: Vec<&micro::hex::mesh::HexMesh> = meshes.iter().collect();
            let (mesh, elem_body) = micro::hex::mesh::HexMesh::merge(&refs);
            let bodies = parts
                .iter()
                .map(|q| HexBody {
                    name: q.6.into(),
                    material: q.0.clone(),
                    velocity: [0.0, 0.0, q.4],
                    temperature: q.5,
                })
                .collect();
            let mut spec = HexModelSpec::new(mesh, elem_body, bodies);
            spec.conduction = conduction(lc);
            spec.symmetry = vec![
                SymmetryPlane {
                    axis: 0,
                    coord: 0.0,
                },
                SymmetryPlane { axis: 0, coord: h },
                SymmetryPlane {
                    axis: 1,
                    coord: 0.0,
                },
                SymmetryPlane { axis: 1, coord: h },
            ];
            if parts.len() == 2 {
                spec.contact = vec![(0, 1)];
                let zb = parts[1].1;
                spec.non_reflecting = spec.mesh.faces_where(|x| (x[2] - zb).abs() < 1e-9 * h);
            }
            if let Some((v, until)) = pulse {
                let top = parts[0].2;
                let nodes = spec
                    .mesh
                    .nodes_where(|x| (x[2] - top).abs() < 1e-9 * top.abs().max(h));
                spec.prescribed_velocity = vec![PrescribedVelocity {
                    nodes,
                    velocity: [0.0, 0.0, v],
                    until,
                }];
            }
            spec.params = p;
            let zs: Vec<f64> = (0..spec.mesh.elems.len())
                .map(|e| spec.mesh.centroid(e)[2])
                .collect();
            let bodies_of = spec.elem_body.clone();
            let model = HexModel::new(spec).map_err(|e| CaseError::new(lc.file(), "mesh", e))?;
            (Box::new(model), zs, bodies_of)
        };
    // Cells of the loaded body with their initial height, for the gauges.
    let cells_z: Vec<(usize, f64)> = zs
        .into_iter()
        .zip(bodies_of)
        .enumerate()
        .filter(|(_, (_, b))| *b == gauge_body)
        .map(|(i, (z, _))| (i, z))
        .collect();
    let nearest = |z: f64| {
        cells_z
            .iter()
            .min_by(|a, b| (a.1 - z).abs().total_cmp(&(b.1 - z).abs()))
            .copied()
            .unwrap_or((0, z))
    };
    let gauges = [nearest(g_lo), nearest(g_hi)];
    let what = if shock {
        "plate impact"
    } else {
        "elastic wave"
    };
    let mut plan = plan_base(
        &format!(
            "uniaxial-strain column ({})",
            if g == Geometry::Axisymmetric {
                "axisymmetric quad"
            } else {
                "hex"
            }
        ),
        &format!("{what}: a 1D problem; one element across with roller sides"),
    );
    plan.insert(
        "gauges".into(),
        format!(
            "cells {} and {} at z = {:.4e}, {:.4e} m",
            gauges[0].0, gauges[1].0, gauges[0].1, gauges[1].1
        ),
    );
    Ok(Assembled {
        model: Box::new(model),
        metrics: MetricKind::Wave { gauges, shock },
        plan,
        sample_every_step: true,
    })
}

/// Probe cells: the cell of the named body nearest the probe's point.
fn probes(lc: &LoadedCase, f0: &micro::Fields) -> Result<Vec<Probe>, String> {
    let case = &lc.case;
    let axi = f0.kind == Some(CellKind::AxiQuad4);
    let mut out = Vec::new();
    for p in &case.probes {
        let body = match p.body.as_str() {
            "particle" | "bar" | "column" | "flyer" => 0,
            "substrate" | "target" => 1,
            "second_particle" => 2,
            other => return Err(format!("probe '{}': unknown body '{other}'", p.name)),
        };
        let point: [f64; 3] = if let Some(a) = p.angle_deg {
            let part = case
                .particle
                .as_ref()
                .ok_or("angle_deg probes need a [particle]")?;
            let r = 0.5 * part.diameter.0;
            let zc = r + part.gap.0;
            let a = a.to_radians();
            let eps = 1e-3 * r;
            if body == 1 {
                [r * a.sin() + eps, eps, -eps]
            } else {
                [r * a.sin() + eps, eps, zc - r * a.cos() + eps]
            }
        } else {
            let v = p.position.clone().unwrap_or_default();
            match v.len() {
                2 => [v[0], 0.0, v[1]],
                3 => [v[0], v[1], v[2]],
                _ => {
                    return Err(format!(
                        "probe '{}': position needs 2 (r, z) or 3 (x, y, z) values",
                        p.name
                    ))
                }
            }
        };
        let n = if axi { 4 } else { 8 };
        let mut best = (f64::INFINITY, usize::MAX);
        for (c, cell) in f0.cells.iter().enumerate() {
            if f0.cell_body[c] != body {
                continue;
            }
            let x = crate::metrics::centroid(&cell[..n], &f0.coords0);
            let d = if axi {
                (x[0] - point[0]).powi(2) + (x[1] - point[2]).powi(2)
            } else {
                (0..3).map(|k| (x[k] - point[k]).powi(2)).sum()
            };
            if d < best.0 {
                best = (d, c);
            }
        }
        if best.1 == usize::MAX {
            return Err(format!(
                "probe '{}': body '{}' has no cells",
                p.name, p.body
            ));
        }
        out.push(Probe {
            name: p.name.clone(),
            cell: best.1,
        });
    }
    Ok(out)
}
