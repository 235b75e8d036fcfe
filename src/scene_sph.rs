//! SPH scenes: an agglomerate of primary nanoparticles onto the continuous
//! substrate (seed state 2: the micro FE hex block of `[substrate]`, or its
//! stand-in, the Hertz elastic half-space `[wall]`) or into a disperse bed
//! of Al primaries (seed state 3).
//!
//! On the FE substrate the scene is a `coupling::Hierarchy` whose FE parent
//! is the substrate block alone and whose one SPH child is the whole
//! agglomerate (the same particles, SPH parameters and inter-primary
//! contact/cohesion as on the wall), with no handshake points: the two meet
//! only through the substrate's top faces, a frictionless Hertz penalty
//! (`coupling::surface`), whose reaction the FE receives each window.

use crate::case::{CaseError, LoadedCase};
use crate::coupled::CoupledState;
use crate::metrics::MetricKind;
use crate::scene::{plan_base, Assembled};
use crate::sim::{Simulation, Snapshot, Sph};
use coupling::hex::HexParent;
use coupling::sph::{SphChild, SurfaceLink};
use coupling::surface::FaceSurface;
use coupling::{Hierarchy, Participant};
use nano::{Agglomerate, AgglomerateSpec, DensityMode, Fill, SceneBuilder, Shape, Wall};

fn fill(across: usize) -> Fill {
    if across <= 1 {
        Fill::Single
    } else {
        Fill::Across(across)
    }
}

pub fn agglomerate_impact(lc: &LoadedCase) -> Result<Assembled, CaseError> {
    let (model, spec, substrate_body, plan) = agglomerate_model(lc)?;
    if let Some(sub) = &lc.case.substrate {
        let (sim, plan) = on_fe_substrate(lc, sub, model, spec, plan)?;
        return Ok(Assembled {
            model: Box::new(sim),
            metrics: MetricKind::AgglomerateOnFe,
            plan,
            sample_every_step: false,
        });
    }
    Ok(Assembled {
        model: Box::new(Sph(model)),
        metrics: MetricKind::Agglomerate {
            particle_body: 0,
            substrate_body,
            substrate_z: spec.substrate_z,
            r0: spec.r0,
            spacing: spec.spacing,
        },
        plan,
        sample_every_step: false,
    })
}

/// The seed state-2 scene of an agglomerate_impact case with `[substrate]`
/// (what `splat run` steps), for tests and diagnostics.
pub fn on_fe(lc: &LoadedCase) -> Result<OnFeSubstrate, CaseError> {
    let sub = lc.case.substrate.as_ref().ok_or_else(|| {
        CaseError::new(lc.file(), "substrate", "missing: not an FE-substrate case")
    })?;
    let (model, spec, _, plan) = agglomerate_model(lc)?;
    Ok(on_fe_substrate(lc, sub, model, spec, plan)?.0)
}

/// The agglomerate (and a bed or wall, if the case has one) as an SPH model,
/// the deposit metrics' spec, the bed's body and the plan.
#[allow(clippy::type_complexity)]
fn agglomerate_model(
    lc: &LoadedCase,
) -> Result<
    (
        nano::SphModel,
        nano::MetricsSpec,
        Option<u32>,
        std::collections::BTreeMap<String, String>,
    ),
    CaseError,
> {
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
        plan.insert("substrate".into(), format!("elastic half-space wall of {} (Hertz): the stand-in for the FE substrate ([substrate])", w.material));
    }
    plan.extend(consts);
    plan.insert(
        "lammps_data".into(),
        "primaries.data (one atom per primary, type = body + 1)".into(),
    );
    let model = b.build().map_err(|e| err("agglomerate", e.to_string()))?;
    let spacing = a.primary_mean_diameter.0 / a.particles_across_primary.max(1) as f64;
    plan.insert("particles".into(), model.len().to_string());
    let mut spec = nano::MetricsSpec::new(0, 0.0, r0, spacing);
    spec.substrate_body = substrate_body;
    Ok((model, spec, substrate_body, plan))
}

/// The agglomerate `model` on the FE substrate block `sub` (see the module
/// notes); `spec` the deposit metrics' spec.
fn on_fe_substrate(
    lc: &LoadedCase,
    sub: &crate::case::SubstrateInput,
    model: nano::SphModel,
    spec: nano::MetricsSpec,
    mut plan: std::collections::BTreeMap<String, String>,
) -> Result<(OnFeSubstrate, std::collections::BTreeMap<String, String>), CaseError> {
    // All of the block's top faces: splashed primaries land anywhere on it.
    let (fe, mut geo) = crate::scene_coupled::substrate_block(lc, sub, f64::INFINITY)?;
    // The crater's rim and the facets between deformed elements are convex
    // creases: particles above them are caught by the distance to the
    // nearest edge, not left to sink unresisted (coupling::surface).
    geo.edge_contact = true;
    // The primaries land on the substrate as they land on the wall: with
    // the agglomerate's restitution (and cohesion).
    geo.restitution = None;
    let elements = fe.elements().len();
    let faces = geo.tris.len() / 2;
    let el = &model.materials()[0].elastic;
    let compliance = nano::contact::compliance(el.youngs(), el.poisson());
    let radius = model.fields().radius;
    let mut model = model;
    // Every window's last SPH step is clipped; without the rebooking each
    // clip leaves the account off by its half-kick's work (3.6 % in 12 ns).
    model.coupling_rebook_on_clip(true);
    let mut child = SphChild::new(model);
    child.attach_surface(SurfaceLink::new(FaceSurface::new(geo), radius, compliance));
    let h = Hierarchy::new(HexParent::new(fe), vec![child], 0, false)
        .map_err(|e| CaseError::new(lc.file(), "substrate", e.to_string()))?;
    let mut st = CoupledState {
        h,
        subs: Vec::new(),
        initial: 0.0,
        p0: [0.0; 3],
        case_name: lc.case.name.clone(),
        recorder: Default::default(),
    };
    st.initial = st.account().total();
    st.p0 = st.momentum();
    plan.insert(
        "substrate".into(),
        format!(
            "FE hex block of {} ({}): the SPH particles meet its {faces} top faces through a frictionless Hertz penalty; one coupling window per FE step, the SPH sub-cycled at its own step",
            sub.material,
            if sub.non_reflecting {
                "non-reflecting sides and base"
            } else {
                "fixed sides and base"
            }
        ),
    );
    plan.insert("elements_substrate".into(), elements.to_string());
    Ok((
        OnFeSubstrate {
            st,
            spec,
            steps_at_attach: [0; 2],
        },
        plan,
    ))
}

/// The agglomerate on the FE substrate as a [`Simulation`]: a step is one
/// coupling window; the snapshot is the agglomerate's particles (as on the
/// wall, so fields.h5 and primaries.data keep their layout); the FE
/// substrate enters the energy account and the metrics.
pub struct OnFeSubstrate {
    pub st: CoupledState,
    pub spec: nano::MetricsSpec,
    /// Windows and SPH steps when this process took the run up (start or
    /// resume): the cost figures count the steps since, as the coupling's
    /// clocks do.
    pub steps_at_attach: [u64; 2],
}

/// The window the penalty allows while particles press on the block, in
/// SPH steps: 1.5–1.6 in the seed's 500 m/s case at CI resolution (after
/// the first contact, tests/state2_fe.rs), for the run-time estimate.
pub const CONTACT_WINDOW_SPH_STEPS: f64 = 1.5;

/// The window is at most this fraction of 1/ω of the stiffest surface
/// node, ω² = (its share of the touching particles' penalty stiffness) /
/// (its mass).
pub const PENALTY_WINDOW: f64 = 0.2;

impl OnFeSubstrate {
    fn child(&self) -> &SphChild {
        &self.st.h.children[0]
    }

    /// The longest window the penalty allows now. The FE's stable step
    /// knows nothing of the particles pressing on its top nodes: a top node
    /// of a 1 µm Al element (~1.4e-15 kg) under a 0.5 µm Fe particle pressed
    /// in by half its radius (~4e4 N/m) has ω·dt ≈ 0.8 at the FE step, and
    /// the load the hierarchy holds over a window lags the contact, so the
    /// FE–penalty pair then gains energy every window (5 % in 17 ns of the
    /// 500 m/s case, 11 % in 10 ns at CI resolution). A node's stiffness is
    /// Σ (its barycentric weight × the particle's tangent stiffness) over
    /// the particles touching its triangles (an upper bound: the weight
    /// enters squared).
    pub fn penalty_window(&self) -> f64 {
        let c = self.child();
        let Some(link) = c.surface.as_ref() else {
            return f64::INFINITY;
        };
        let k = link.node_stiffness(&c.model);
        let g = link.surface.geometry.read().expect("surface lock");
        let m = self.st.h.parent.model.node_mass();
        k.iter()
            .zip(&g.nodes)
            .filter(|(kn, _)| **kn > 0.0)
            .map(|(kn, &n)| PENALTY_WINDOW * (m[n as usize] / kn).sqrt())
            .fold(f64::INFINITY, f64::min)
    }

    /// Deposit metrics (against the deformed FE surface), the substrate's
    /// crater and maxima, and the coupling's time split.
    pub fn metrics(&self) -> std::collections::BTreeMap<String, f64> {
        let c = self.child();
        let f = c.model.fields();
        let mut m = match c.surface.as_ref() {
            Some(link) => {
                let g = link.surface.geometry.read().expect("surface lock");
                crate::metrics::agglomerate_on_surface(&f, &self.spec, &|x, y| g.height_at(x, y))
            }
            None => Default::default(),
        };
        m.insert("neighbours_mean".into(), c.model.neighbours_mean());
        m.extend(crate::metrics::substrate_surface(&micro::FeModel::fields(
            &self.st.h.parent.model,
        )));
        // No momentum balance: the block's non-reflecting (or fixed) sides
        // and base take momentum out of the system.
        let t = self.st.h.timing;
        m.insert("coupling_parent_s".into(), t.parent);
        m.insert("coupling_child_s".into(), t.child);
        m.insert("coupling_mapping_s".into(), t.mapping);
        // Each side's wall time over its own steps (a window holds several
        // SPH steps); live counts as now.
        let [w0, s0] = self.steps_at_attach;
        let windows = (self.st.h.windows() - w0).max(1) as f64;
        let sph_steps = (c.model.steps() - s0).max(1) as f64;
        let elements = micro::FeModel::live_elements(&self.st.h.parent.model).max(1) as f64;
        m.insert("sph_steps".into(), c.model.steps() as f64);
        m.insert(
            "ns_per_particle_step".into(),
            t.child * 1e9 / (sph_steps * c.model.live().max(1) as f64),
        );
        m.insert(
            "ns_per_element_step_fe".into(),
            t.parent * 1e9 / (windows * elements),
        );
        m
    }
}

impl Simulation for OnFeSubstrate {
    fn time(&self) -> f64 {
        self.st.h.parent.time()
    }
    fn steps(&self) -> u64 {
        self.st.h.windows()
    }
    fn stable_dt(&self) -> f64 {
        self.st.h.window().min(self.penalty_window())
    }
    fn step(&mut self) -> Result<(), String> {
        let w = self.penalty_window();
        if w.is_finite() {
            self.st.h.parent.model.coupling_clip_dt(w);
        }
        self.st.h.step().map_err(|e| e.to_string())
    }
    fn energy(&self) -> micro::EnergyAccount {
        self.st.account()
    }
    fn live(&self) -> usize {
        self.child().model.live()
    }
    fn snapshot(&self) -> Snapshot {
        let mut f = self.child().model.fields();
        // The run loop counts windows.
        f.step = self.st.h.windows();
        f.time = self.time();
        Snapshot::Sph(f)
    }
    fn save_state(&self) -> Result<micro::StateBlob, String> {
        let mut b = micro::StateBlob::default();
        self.st.h.parent.save_state("p.", &mut b)?;
        self.child().save_state("c0.", &mut b);
        b.put_u64("state2.windows", vec![self.st.h.windows()]);
        Ok(b)
    }
    fn restore_state(&mut self, b: &micro::StateBlob) -> Result<(), String> {
        let w = b.u64("state2.windows", 1)?[0];
        self.st.h.parent.restore_state("p.", b)?;
        self.st.h.children[0].restore_state("c0.", b)?;
        self.st.h.set_windows(w);
        Ok(())
    }
    fn unit(&self) -> &'static str {
        "particle"
    }
    fn neighbours_mean(&self) -> f64 {
        self.child().model.neighbours_mean()
    }
    /// While the particles press on the block the penalty clips the window
    /// to `CONTACT_WINDOW_SPH_STEPS` SPH steps (`penalty_window`), and the
    /// SPH takes whole steps plus a clipped one in each: counted so
    /// throughout (the contact lasts most of a seed run).
    fn work_rate(&self) -> crate::sim::WorkRate {
        let sph_dt = self.child().model.stable_dt();
        let window = self.stable_dt().min(CONTACT_WINDOW_SPH_STEPS * sph_dt);
        let sph_steps = (window / sph_dt).ceil();
        crate::sim::WorkRate {
            element_steps: micro::FeModel::live_elements(&self.st.h.parent.model) as f64 / window,
            particle_steps: self.live() as f64 * sph_steps / window,
        }
    }
    fn zones(&self) -> (usize, usize) {
        (
            micro::FeModel::live_elements(&self.st.h.parent.model),
            self.child().model.len(),
        )
    }
    fn substrate_fields(&self) -> Option<micro::Fields> {
        let mut f = micro::FeModel::fields(&self.st.h.parent.model);
        f.step = self.st.h.windows();
        Some(f)
    }
    fn attach_output(&mut self, _out: &std::path::Path, _resumed: bool) -> Result<(), String> {
        self.steps_at_attach = [self.st.h.windows(), self.child().model.steps()];
        Ok(())
    }
    fn finish_output(
        &mut self,
        _out: &std::path::Path,
        _status: &str,
    ) -> Result<std::collections::BTreeMap<String, f64>, String> {
        Ok(self.metrics())
    }
}
