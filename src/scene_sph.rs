//! SPH scenes: an agglomerate of primary nanoparticles onto a wall (the
//! continuous substrate until SPH–FE coupling supplies the FE surface) or
//! into a disperse bed of Al primaries (seed state 3).

use crate::case::{CaseError, LoadedCase};
use crate::metrics::MetricKind;
use crate::scene::{plan_base, Assembled};
use crate::sim::Sph;
use nano::{Agglomerate, AgglomerateSpec, DensityMode, Fill, SceneBuilder, Shape, Wall};

fn fill(across: usize) -> Fill {
    if across <= 1 {
        Fill::Single
    } else {
        Fill::Across(across)
    }
}

pub fn agglomerate_impact(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    let case = &lc.case;
    let err = |field: &str, m: String| CaseError::new(lc.file(), field, m);
    let a = case.agglomerate.as_ref().expect("validated");
    let s = &case.sph;
    let mut params = nano::Params::default();
    params.cfl = s.cfl.unwrap_or(params.cfl);
    params.av_alpha = s.av_alpha.unwrap_or(params.av_alpha);
    params.av_beta = s.av_beta.unwrap_or(params.av_beta);
    params.art_stress_eps = s.artificial_stress.unwrap_or(params.art_stress_eps);
    params.xsph_eps = s.xsph.unwrap_or(params.xsph_eps);
    params.restitution = s.restitution.unwrap_or(params.restitution);
    params.surface_energy = s.surface_energy.map_or(params.surface_energy, |e| e.0);
    // The same switch as the FE solvers': erode a failed particle and carry on.
    params.erode_on_failure = case.solver.erode_on_failure.unwrap_or(false);
    if s.density.as_deref() == Some("summation") {
        params.density = DensityMode::Summation;
    }
    let mut b = SceneBuilder::new(params);
    if let Some(h) = s.h_factor {
        b.h_factor = h;
    }
    let pm = lc.material(&a.material, "agglomerate.material")?;
    let r0 = 0.5 * a.diameter.0;
    let spec = AgglomerateSpec {
        shape: Shape::Sphere {
            centre: [0.0; 3],
            diameter: a.diameter.0,
        },
        primary_mean_diameter: a.primary_mean_diameter.0,
        primary_sigma_ln: a.primary_sigma_ln,
        porosity: a.porosity,
        seed: a.seed,
        ..Default::default()
    };
    let agg = Agglomerate::generate(&spec).map_err(|e| err("agglomerate", e.0))?;
    // Contact-law and material constants for primaries.data (LAMMPS, validation/).
    let constants = |m: &materials::Material| {
        format!(
            "rho={:e} E={:e} nu={:e}",
            m.density,
            m.elastic.youngs(),
            m.elastic.poisson()
        )
    };
    let mut consts = vec![
        (
            "contact_restitution".to_string(),
            format!("{:e}", params.restitution),
        ),
        (
            "contact_surface_energy_j_m2".to_string(),
            format!("{:e}", params.surface_energy),
        ),
        ("material_0".to_string(), constants(&pm)),
    ];
    let mat = b.add_material(pm);
    let z0 = r0 + a.gap.0 + 0.5 * a.primary_mean_diameter.0;
    let n_particle = b.add_agglomerate(
        &agg,
        fill(a.particles_across_primary),
        mat,
        [0.0, 0.0, z0],
        [0.0, 0.0, -a.velocity.0],
        a.temperature.0,
        0,
    );
    let mut plan = plan_base(
        "3D SPH (cubic B-spline)",
        "an agglomerate of primaries: SPH holds each primary, contact joins them",
    );
    plan.insert("primaries_particle".into(), agg.len().to_string());
    plan.insert("particles_agglomerate".into(), n_particle.to_string());
    plan.insert(
        "particles_per_primary".into(),
        format!("{} across", a.particles_across_primary),
    );
    let mut substrate_body = None;
    if let Some(bed) = &case.bed {
        let bm = lc.material(&bed.material, "bed.material")?;
        let bspec = AgglomerateSpec {
            shape: Shape::Box {
                lo: [-bed.half_width.0, -bed.half_width.0, -bed.depth.0],
                hi: [bed.half_width.0, bed.half_width.0, 0.0],
            },
            primary_mean_diameter: bed.primary_mean_diameter.0,
            primary_sigma_ln: bed.primary_sigma_ln,
            porosity: bed.porosity,
            seed: bed.seed,
            ..Default::default()
        };
        let bagg = Agglomerate::generate(&bspec).map_err(|e| err("bed", e.0))?;
        consts.push(("material_1".into(), constants(&bm)));
        let floor = -bed.depth.0 - bed.primary_mean_diameter.0;
        consts.push((
            "surface_floor".into(),
            format!("z={floor:e} {}", constants(&bm)),
        ));
        let m = b.add_material(bm.clone());
        let n = b.add_agglomerate(
            &bagg,
            fill(bed.particles_across_primary),
            m,
            [0.0; 3],
            [0.0; 3],
            bed.temperature.0,
            1,
        );
        // The bed rests on its own base: a wall of the bed material.
        b.add_surface(Box::new(Wall::floor(
            floor,
            bm.elastic.youngs(),
            bm.elastic.poisson(),
        )));
        plan.insert("primaries_bed".into(), bagg.len().to_string());
        plan.insert("particles_bed".into(), n.to_string());
        plan.insert(
            "substrate".into(),
            "disperse bed of primaries (seed state 3) on a rigid base".into(),
        );
        substrate_body = Some(1);
    }
    if let Some(w) = &case.wall {
        let wm = lc.material(&w.material, "wall.material")?;
        consts.push(("surface_wall".into(), format!("z=0e0 {}", constants(&wm))));
        b.add_surface(Box::new(Wall::floor(
            0.0,
            wm.elastic.youngs(),
            wm.elastic.poisson(),
        )));
        plan.insert("substrate".into(), format!("elastic half-space wall of {} (Hertz): stands in for the FE surface until SPH-FE coupling", w.material));
    }
    plan.extend(consts);
    plan.insert(
        "lammps_data".into(),
        "primaries.data (one atom per primary, type = body + 1)".into(),
    );
    let model = b.build().map_err(|e| err("agglomerate", e.to_string()))?;
    let spacing = a.primary_mean_diameter.0 / a.particles_across_primary.max(1) as f64;
    plan.insert("particles".into(), model.len().to_string());
    Ok(Assembled {
        model: Box::new(Sph(model)),
        metrics: MetricKind::Agglomerate {
            particle_body: 0,
            substrate_body,
            substrate_z: 0.0,
            r0,
            spacing,
        },
        plan,
        sample_every_step: false,
    })
}
