//! Seed state 2 on the FE substrate (issue 3): the SPH agglomerate meets the
//! micro FE hex block through its top faces (frictionless Hertz penalty), in
//! a coupling hierarchy with the block as parent and the agglomerate as its
//! one child (src/scene_sph.rs).
//!
//! - a single DEM particle bouncing slowly on the FE block and on the Hertz
//!   wall against Hertz's analytic impact (peak force, rebound);
//! - the deposit metrics against the deformed surface reduce to nano's wall
//!   metrics for a flat surface;
//! - the seed's 500 m/s case at CI resolution runs to its end with the
//!   energy balance closed, bitwise identical at 1 and 2 threads.

mod common;
use common::*;

use coupling::hex::HexParent;
use coupling::sph::{SphChild, SurfaceLink};
use coupling::surface::FaceSurface;
use coupling::{Hierarchy, Participant};

const SEED_500: &str = "cases/seed/sph_fe_agglomerate_500.toml";
const WALL_500: &str = "cases/verification/sph_wall_agglomerate_500.toml";

fn load(rel: &str, sets: &[&str]) -> splat::case::LoadedCase {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    splat::case::load_case(Some(&case(rel)), &sets).unwrap()
}

/// One SPH particle (a primary in the DEM limit) of radius `a` at height
/// `z` moving down at `v`, with restitution `e` for any wall it meets.
fn one_particle(a: f64, z: f64, v: f64, e: f64) -> (nano::SceneBuilder, materials::Material) {
    let lib = materials::MaterialLibrary::load_dir(case("cases/materials")).unwrap();
    let fe = lib.get("paper.fe").unwrap().clone();
    let params = nano::Params {
        restitution: e,
        surface_energy: 0.0,
        ..Default::default()
    };
    let mut b = nano::SceneBuilder::new(params);
    let m = b.add_material(fe.clone());
    let prim = b.new_primary();
    let dx = 2.0 * a;
    b.add_particle(nano::NewParticle {
        x: [0.0, 0.0, z],
        v: [0.0, 0.0, -v],
        mass: fe.density * 4.0 / 3.0 * std::f64::consts::PI * a * a * a,
        h: b.h_factor * dx,
        spacing: dx,
        radius: a,
        temperature: 300.0,
        material: m,
        body: 0,
        primary: prim,
    });
    (b, fe)
}

/// Hertz impact of a sphere (radius a, mass m, speed v) on a half-space,
/// E* = 1/(c1 + c2): peak force and contact duration.
fn hertz(a: f64, m: f64, v: f64, e_star: f64) -> (f64, f64) {
    let d_max = (15.0 * m * v * v / (16.0 * e_star * a.sqrt())).powf(0.4);
    let f_max = 4.0 / 3.0 * e_star * a.sqrt() * d_max.powf(1.5);
    let t_c = 2.868 * (m * m / (a * e_star * e_star * v)).powf(0.2);
    (f_max, t_c)
}

/// A particle's bounce: peak contact force (from m Δv per step), rebound
/// speed, contact duration.
struct Bounce {
    f_max: f64,
    rebound: f64,
    t_c: f64,
}

fn track(v: [f64; 3], v_prev: f64, dt: f64, m: f64, t: f64, b: &mut Bounce, t0: &mut f64) {
    let f = m * (v[2] - v_prev) / dt;
    if f > 0.0 && *t0 < 0.0 {
        *t0 = t - dt;
    }
    if f > 0.0 {
        b.t_c = t - *t0;
    }
    b.f_max = b.f_max.max(f);
    b.rebound = v[2];
}

/// One bounce of a 0.5 µm Fe particle at `v` with restitution `e` on the
/// FE block (1 µm elements) and on the Hertz wall, with Hertz's (peak
/// force, duration).
fn bounce(v: f64, e: f64) -> ((f64, f64), Bounce, Bounce, u64, f64) {
    let a = 0.5e-6;
    let z = a + 1e-11;
    // The FE block of the seed case, smaller: the contact (tens of nm
    // across) is far below any element, so the block only has to carry
    // the load as a half-space would.
    let lc = load(
        SEED_500,
        &[
            "substrate.half_width=\"12 um\"",
            "substrate.depth=\"12 um\"",
            "substrate.fine_extent=\"3 um\"",
        ],
    );
    let sub = lc.case.substrate.clone().unwrap();
    let al = lc.material(&sub.material, "substrate.material").unwrap();
    let c = |m: &materials::Material| {
        nano::contact::compliance(m.elastic.youngs(), m.elastic.poisson())
    };
    let (b, fe) = one_particle(a, z, v, e);
    let mass = fe.density * 4.0 / 3.0 * std::f64::consts::PI * a * a * a;
    let e_star = 1.0 / (c(&fe) + c(&al));
    let (f_h, t_h) = hertz(a, mass, v, e_star);
    let end = 2.5 * t_h;

    // On the FE substrate, stepped as `splat run` steps the seed case.
    let model = b.build().unwrap();
    let (block, mut geo) = splat::scene_coupled::substrate_block(&lc, &sub, f64::INFINITY).unwrap();
    geo.edge_contact = true;
    // The particle's own restitution, as the state-2 scene has it.
    geo.restitution = None;
    let radius = model.fields().radius;
    let mut model = model;
    model.coupling_rebook_on_clip(true);
    let mut child = SphChild::new(model);
    child.attach_surface(SurfaceLink::new(FaceSurface::new(geo), radius, c(&fe)));
    let mut h = Hierarchy::new(HexParent::new(block), vec![child], 0, false).unwrap();
    // Sample the particle every SPH step: one window per SPH step.
    h.window_limit = 1;
    let mut sim = splat::scene_sph::OnFeSubstrate {
        st: splat::coupled::CoupledState {
            h,
            subs: Vec::new(),
            initial: 0.0,
            p0: [0.0; 3],
            case_name: "one particle".into(),
            recorder: Default::default(),
        },
        spec: nano::MetricsSpec::new(0, 0.0, a, 2.0 * a),
        steps_at_attach: [0; 2],
    };
    sim.st.initial = sim.st.account().total();
    let mut fe_b = Bounce {
        f_max: 0.0,
        rebound: 0.0,
        t_c: 0.0,
    };
    let mut t0 = -1.0;
    use splat::sim::Simulation;
    while sim.time() < end {
        let vp = sim.st.h.children[0].model.fields().velocity[0][2];
        let t_before = sim.time();
        sim.step().unwrap();
        let t = sim.time();
        let vv = sim.st.h.children[0].model.fields().velocity[0];
        track(vv, vp, t - t_before, mass, t, &mut fe_b, &mut t0);
    }
    let windows = sim.steps();
    let fe_energy_error = sim.energy().error_rel();

    // On the Hertz wall (the particle's restitution).
    let (mut b, _) = one_particle(a, z, v, e);
    b.add_surface(Box::new(nano::Wall::floor(
        0.0,
        al.elastic.youngs(),
        al.elastic.poisson(),
    )));
    let mut m = b.build().unwrap();
    let mut wall_b = Bounce {
        f_max: 0.0,
        rebound: 0.0,
        t_c: 0.0,
    };
    let mut t0 = -1.0;
    while m.time() < end {
        let vp = m.fields().velocity[0][2];
        let tb = m.time();
        m.step().unwrap();
        track(
            m.fields().velocity[0],
            vp,
            m.time() - tb,
            mass,
            m.time(),
            &mut wall_b,
            &mut t0,
        );
    }
    ((f_h, t_h), fe_b, wall_b, windows, fe_energy_error)
}

/// Hertz on the wall to its own accuracy. On the FE block the penalty
/// carries Hertz's law with the substrate's compliance, and the FE adds the
/// compliance of its top node under the load, a share that shrinks with the
/// contact radius over the element size (a_c ∝ v^0.4): ≤ 6 % at 0.25 m/s
/// (a_c ≈ 20 nm on 1 µm elements), and less than at 1 m/s.
#[test]
fn single_particle_bounces_as_hertz_on_the_fe_substrate_and_the_wall() {
    let rel = |x: f64, r: f64| (x - r).abs() / r.abs();
    let mut worst = Vec::new();
    for v in [1.0, 0.25] {
        let ((f_h, t_h), fe_b, wall_b, windows, _) = bounce(v, 1.0);
        println!("Hertz, a = 0.5 um, v = {v} m/s: F_max {f_h:.4e} N, t_c {t_h:.4e} s; FE run {windows} windows");
        let tol_fe = if v < 0.5 { 0.06 } else { f64::INFINITY };
        let mut dev = 0.0_f64;
        for (who, bnc, tol) in [
            ("FE substrate", &fe_b, tol_fe),
            ("Hertz wall", &wall_b, 0.02),
        ] {
            let d = [rel(bnc.f_max, f_h), rel(bnc.t_c, t_h), rel(bnc.rebound, v)];
            println!(
                "  {who:<12}: F_max {:.4e} N (rel {:.3e}), t_c {:.4e} s (rel {:.3e}), rebound {:.4e} m/s (rel to v {:.3e}); tol {tol}",
                bnc.f_max, d[0], bnc.t_c, d[1], bnc.rebound, d[2]
            );
            assert!(d.iter().all(|&x| x <= tol), "{who} at {v} m/s: {d:?}");
            if who == "FE substrate" {
                dev = d.iter().fold(0.0, |a, &b| a.max(b));
            }
        }
        worst.push(dev);
    }
    println!(
        "FE substrate, largest deviation from Hertz: {:.3e} at 1 m/s, {:.3e} at 0.25 m/s (expected smaller at 0.25)",
        worst[0], worst[1]
    );
    assert!(worst[1] < worst[0]);
}

/// Restitution on the FE substrate: the damping acts on the particle's
/// velocity relative to the surface, so a particle bouncing off the FE
/// block rebounds at e·v as on the wall, to the FE's own accuracy against
/// Hertz at this speed (the elastic bounce above: ≤ 6 %; the block's waves
/// take some energy, its extra compliance lengthens the contact).
#[test]
fn a_damped_particle_rebounds_at_its_restitution_on_the_fe_substrate() {
    let v = 0.25;
    for e in [0.5, 0.8] {
        let (_, fe_b, wall_b, _, err) = bounce(v, e);
        let (r_fe, r_wall) = (fe_b.rebound / v, wall_b.rebound / v);
        let d_fe = (r_fe - e).abs() / e;
        let d_wall = (r_wall - e).abs() / e;
        // The damping takes out 1 − e² of the particle's energy, which is
        // most of the scene's: its account must book what the forces did.
        println!(
            "restitution {e}: rebound/v on the FE substrate {r_fe:.4} (rel to e {d_fe:.3e}, tol 0.06), on the wall {r_wall:.4} (rel to e {d_wall:.3e}, tol 0.01); FE scene energy error {err:.3e} (tol 1e-3)"
        );
        assert!(d_fe < 0.06, "FE restitution {r_fe} vs {e}");
        assert!(d_wall < 0.01, "wall restitution {r_wall} vs {e}");
        assert!(err < 1e-3, "energy error {err}");
    }
}

#[test]
fn deposit_metrics_on_a_flat_surface_equal_nano_wall_metrics() {
    // The wall case's agglomerate at t = 0 with the plane put 2 µm up, so
    // that its lower primaries lie on or under it.
    let lc = load(WALL_500, &[]);
    let scene = splat::scene::build(&lc).unwrap();
    let splat::sim::Snapshot::Sph(f) = scene.model.snapshot() else {
        panic!("not SPH")
    };
    let zs = 2.0e-6;
    let a = lc.case.agglomerate.as_ref().unwrap();
    let s = a.primary_mean_diameter.0 / a.particles_across_primary as f64;
    let spec = nano::MetricsSpec::new(0, zs, 0.5 * a.diameter.0, s);
    let n = nano::metrics::compute(&f, &spec, 0.0);
    let m = splat::metrics::agglomerate_on_surface(&f, &spec, &|_, _| Some(zs));
    let pairs = [
        ("area_ratio", n.area_ratio),
        ("splash_fraction", n.splash_fraction),
        ("rebound_velocity_m_s", n.rebound_velocity_m_s),
        ("max_plastic_strain", n.max_plastic_strain),
        ("mean_plastic_strain", n.mean_plastic_strain),
        ("fragment_count", n.fragment_count as f64),
        ("particles", n.particles as f64),
    ];
    for (k, v) in pairs {
        println!("{k:<22} nano {v:.6e}  on surface {:.6e} (tol: equal)", m[k]);
        assert_eq!(m[k], v, "{k}");
    }
    assert!(n.area_ratio > 0.1, "the plane cuts the agglomerate");
    // Raising the surface under half the footprint must raise the layer.
    let bump = splat::metrics::agglomerate_on_surface(&f, &spec, &|x, _| {
        Some(if x > 0.0 { zs + 1.5 * s } else { zs })
    });
    println!(
        "interface layer: flat {:.3e} m, with a {:.1e} m step under x > 0 {:.3e} m (expected larger)",
        m["interface_layer_thickness_m"],
        1.5 * s,
        bump["interface_layer_thickness_m"]
    );
    assert!(bump["interface_layer_thickness_m"] > m["interface_layer_thickness_m"]);
}

/// CI resolution of the seed case: 4 µm primaries of 2 SPH particles
/// across (1 µm radius, below the 2 µm substrate elements), 40 ns.
pub const CI: [&str; 5] = [
    "agglomerate.primary_mean_diameter=\"4 um\"",
    "agglomerate.particles_across_primary=2",
    "substrate.fine_size=\"2 um\"",
    "end_time=\"40 ns\"",
    "frames=4",
];

#[test]
fn seed_500_on_fe_runs_closed_and_bitwise_for_1_and_2_threads() {
    let mut runs = Vec::new();
    for threads in [1, 2] {
        let out = out_dir(&format!("state2_fe_t{threads}"));
        let clock = std::time::Instant::now();
        let (o, s) = run_case(SEED_500, &out, threads, &CI);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(s["status"], "complete");
        let err = s["energy"]["error_rel"].as_f64().unwrap();
        println!(
            "seed 500 m/s on FE, CI resolution, {threads} thread(s): {:.1} s, {} windows, energy error {err:.3e} (tol 2e-2); metrics {}",
            clock.elapsed().as_secs_f64(),
            s["cost"]["steps"],
            s["metrics"]
        );
        assert!(err <= 0.02, "energy error {err}");
        for k in [
            "area_ratio",
            "crater_depth_m",
            "substrate_max_plastic_strain",
        ] {
            assert!(metric(&s, k) > 0.0, "{k}");
        }
        substrate_in_fields_h5(&out, &s);
        runs.push((out, s));
    }
    let (a, b) = (
        frame_bits(&runs[0].0.join("fields.h5")),
        frame_bits(&runs[1].0.join("fields.h5")),
    );
    assert_eq!(a.len(), b.len());
    let differ: Vec<&String> = a
        .iter()
        .zip(&b)
        .filter(|(x, y)| x != y)
        .map(|(x, _)| &x.0)
        .collect();
    let strip = |s: &serde_json::Value| {
        let mut m = s["metrics"].clone();
        let m = m.as_object_mut().unwrap();
        // Wall-clock figures are the only ones that may differ.
        m.retain(|k, _| !k.ends_with("_s") && !k.starts_with("ns_per"));
        serde_json::Value::Object(m.clone())
    };
    let (ma, mb) = (strip(&runs[0].1), strip(&runs[1].1));
    println!(
        "threads 1 vs 2: {} fields.h5 datasets, {} differ (tol 0); metrics equal: {} (tol: bitwise); energy {} vs {}",
        a.len(),
        differ.len(),
        ma == mb,
        runs[0].1["energy"]["error_rel"],
        runs[1].1["energy"]["error_rel"]
    );
    assert!(differ.is_empty(), "{differ:?}");
    assert_eq!(ma, mb);
    assert_eq!(runs[0].1["energy"], runs[1].1["energy"]);
}

/// fields.h5 holds the FE block beside the particles: its mesh under
/// `/substrate/mesh`, its fields in every frame, whose last frame gives the
/// summary's substrate metrics exactly; fields.xdmf shows both.
fn substrate_in_fields_h5(out: &std::path::Path, s: &serde_json::Value) {
    let f = hdf5::File::open(out.join("fields.h5")).unwrap();
    let cells = f.dataset("substrate/mesh/cells").unwrap().shape();
    let mut frames = f.group("frames").unwrap().member_names().unwrap();
    frames.sort();
    for fr in &frames {
        let n = f
            .dataset(&format!("frames/{fr}/substrate/eps_p"))
            .unwrap()
            .shape();
        assert_eq!(n[0], cells[0], "frame {fr}");
    }
    let last = f
        .group(&format!("frames/{}/substrate", frames.last().unwrap()))
        .unwrap();
    let eps = last.dataset("eps_p").unwrap().read_raw::<f64>().unwrap();
    let eroded = last.dataset("eroded").unwrap().read_raw::<u8>().unwrap();
    let max = eps
        .iter()
        .zip(&eroded)
        .filter(|(_, e)| **e == 0)
        .map(|(v, _)| *v)
        .fold(0.0_f64, f64::max);
    let summary = metric(s, "substrate_max_plastic_strain");
    println!(
        "fields.h5: substrate of {} hex cells in {} frames; last frame max eps_p {max:.6e}, summary {summary:.6e} (tol: equal)",
        cells[0],
        frames.len()
    );
    assert_eq!(max, summary);
    let xdmf = std::fs::read_to_string(out.join("fields.xdmf")).unwrap();
    assert_eq!(
        xdmf.matches("CollectionType=\"Spatial\"").count(),
        frames.len()
    );
    assert!(xdmf.contains("fields.h5:/substrate/mesh/cells"));
}

/// Conduction in the FE block under the agglomerate (`solver.conduction =
/// true`; the seed's cases are adiabatic): the run closes its energy
/// balance as the adiabatic one does, the block's hottest element is
/// cooler (heat leaves the sheared crater skin), and the deposit's
/// mechanics move little (the SPH side stays adiabatic; the block's
/// thermal softening is all that changes them): area ratio within 5 %.
#[test]
fn conduction_in_the_fe_block_cools_its_hottest_element_and_keeps_the_balance() {
    let mut runs = Vec::new();
    for cond in ["false", "true"] {
        let out = out_dir(&format!("state2_fe_conduction_{cond}"));
        let mut sets: Vec<String> = CI.iter().map(|s| s.to_string()).collect();
        sets.push(format!("solver.conduction={cond}"));
        let sets: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
        let (o, s) = run_case(SEED_500, &out, 1, &sets);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let err = s["energy"]["error_rel"].as_f64().unwrap();
        let plan = s["plan"]["decision_conduction"]
            .as_str()
            .unwrap_or("")
            .to_string();
        println!(
            "conduction {cond}: energy error {err:.3e} (tol 2e-2), substrate max T {:.2} K, area ratio {:.4}, crater {:.4e} m; {plan}",
            metric(&s, "substrate_max_temperature_k"),
            metric(&s, "area_ratio"),
            metric(&s, "crater_depth_m")
        );
        assert!(err <= 0.02, "energy error {err}");
        assert_eq!(
            plan.contains("implicit conduction"),
            cond == "true",
            "{plan}"
        );
        runs.push(s);
    }
    let (t_ad, t_c) = (
        metric(&runs[0], "substrate_max_temperature_k"),
        metric(&runs[1], "substrate_max_temperature_k"),
    );
    let (a_ad, a_c) = (
        metric(&runs[0], "area_ratio"),
        metric(&runs[1], "area_ratio"),
    );
    let rel = (a_c - a_ad).abs() / a_ad;
    println!(
        "substrate max T adiabatic {t_ad:.2} K, conducting {t_c:.2} K (must be lower); area ratio change {rel:.3e} (tol 5e-2)"
    );
    assert!(t_c < t_ad);
    assert!(rel <= 0.05);
}

/// The run-time estimate counts what the run costs: the SPH particles at
/// their own step, and the FE block at the window the penalty clips to
/// about 1.5 SPH steps while the particles press on it (the plan said
/// 1.7 s for a 64 s run when it counted one particle-step per window). At
/// CI resolution to the end, with the plan's ns per step: the cost
/// estimated within 25 % of the cost of the steps taken.
#[test]
fn the_run_time_estimate_counts_the_sph_sub_steps_and_the_fe_block() {
    use splat::sim::Simulation;
    let lc = load(SEED_500, &CI);
    let mut sim = splat::scene_sph::on_fe(&lc).unwrap();
    let end = lc.case.end_time.0;
    let work = sim.work_rate();
    let (est_p, est_e) = (work.particle_steps * end, work.element_steps * end);
    let elements = micro::FeModel::live_elements(&sim.st.h.parent.model) as f64;
    let (mut taken_p, mut taken_e) = (0.0, 0.0);
    while sim.time() < end * (1.0 - 1e-12) {
        let before = sim.st.h.children[0].model.steps();
        let live = sim.live() as f64;
        sim.step().unwrap();
        taken_p += live * (sim.st.h.children[0].model.steps() - before) as f64;
        taken_e += elements;
    }
    let cost = |e: f64, p: f64| 185e-9 * e + 1000e-9 * p;
    let (est, taken) = (cost(est_e, est_p), cost(taken_e, taken_p));
    let rel = (est - taken).abs() / taken;
    println!(
        "state 2, CI resolution, {:.0} ns: SPH particle-steps estimated {est_p:.4e}, taken {taken_p:.4e}; FE element-steps estimated {est_e:.4e}, taken {taken_e:.4e}; cost at 185/1000 ns estimated {est:.3} s, taken {taken:.3} s (rel err {rel:.3e}, tol 0.25)",
        end * 1e9,
    );
    assert!(rel <= 0.25, "cost {est} vs {taken}");
    let built = splat::scene::build(&lc).unwrap();
    let line = &built.plan["run_time_estimated"];
    println!("plan: run_time_estimated {line}");
    assert!(
        line.contains("particle-step") && line.contains("element-step"),
        "{line}"
    );
    // The memory estimate holds the block too (it counted the particles
    // alone: 0.5 MiB here).
    let mib: f64 = built.plan["memory_estimated"]
        .trim_end_matches(" MiB")
        .parse()
        .unwrap();
    let block = elements * splat::validate::BYTES_PER_ELEMENT / 1048576.0;
    println!("plan: memory_estimated {mib} MiB, the block alone {block:.1} MiB");
    assert!(mib > block);
}

/// Diagnostic (run by hand): the energy account of the state-2 scene split
/// into the SPH side (its own balance, the work it gives the surface
/// counted as spent) and the FE + penalty side (FE energy + penalty
/// potential − the work the SPH gave the surface), every 20 windows.
/// `SPLAT_SETS='agglomerate.velocity=700;...' SPLAT_END=1e-8 cargo test
/// --release --test state2_fe energy_split -- --ignored --nocapture`
#[test]
#[ignore]
fn energy_split() {
    let sets: Vec<String> = std::env::var("SPLAT_SETS")
        .map(|s| s.split(';').map(String::from).collect())
        .unwrap_or_default();
    let rel = std::env::var("SPLAT_CASE").unwrap_or(SEED_500.into());
    let lc = splat::case::load_case(Some(&case(&rel)), &sets).unwrap();
    // Seconds.
    let end: f64 = std::env::var("SPLAT_END")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(lc.case.end_time.0);
    let mut sim = splat::scene_sph::on_fe(&lc).unwrap();
    let e0 = sim.st.initial;
    let fe0 = sim.st.h.parent.account().total();
    use splat::sim::Simulation;
    let mut booked: Vec<f64> = Vec::new();
    let mut node_elems: Vec<Vec<usize>> = Vec::new();
    for (k, e) in sim.st.h.parent.model.elements().iter().enumerate() {
        for &n in e {
            if node_elems.len() <= n as usize {
                node_elems.resize(n as usize + 1, Vec::new());
            }
            node_elems[n as usize].push(k);
        }
    }
    while sim.st.h.parent.time() < end {
        sim.step().unwrap();
        {
            // Where the damping's dissipation goes: per particle, the
            // window-end power × the window.
            let c = &sim.st.h.children[0];
            let pw = c.surface.as_ref().unwrap().damping_power_by_particle();
            booked.resize(pw.len(), 0.0);
            let w = sim.st.h.window();
            for (b, p) in booked.iter_mut().zip(&pw) {
                *b += p * w;
            }
        }
        let every: u64 = std::env::var("SPLAT_EVERY")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(20);
        if sim.st.h.windows().is_multiple_of(every) {
            let c = &sim.st.h.children[0];
            let e = c.model.energy();
            let link = c.surface.as_ref().unwrap();
            let (pot, diss) = (link.potential(&c.model), link.dissipated());
            let p = pot + diss;
            let fe = sim.st.h.parent.account();
            // Particles below the surface: caught (δ > a) and lost (deeper
            // than the catch depth under the surface).
            let (mut deep, mut lost, mut dmax) = (0, 0, 0.0_f64);
            {
                let g = c.surface.as_ref().unwrap().surface.geometry.read().unwrap();
                let f = c.model.fields();
                for (i, x) in f.positions.iter().enumerate() {
                    if let Some(hz) = g.height_at(x[0], x[1]) {
                        let gap = x[2] - hz;
                        if gap < 0.0 {
                            deep += 1;
                        }
                        if gap < -g.depth {
                            lost += 1;
                        }
                        if gap < f.radius[i] {
                            dmax = dmax.max((f.radius[i] - gap) / f.radius[i]);
                        }
                    }
                }
            }
            println!(
                "  centres below the surface {deep}, below the catch depth {lost}, largest δ/a {dmax:.3}; penalty potential {pot:.4e} J, damping dissipated {diss:.4e} J; window {:.3e} s, penalty window {:.3e} s, windows {}",
                sim.st.h.window(),
                sim.penalty_window(),
                sim.st.h.windows()
            );
            {
                let g = c.surface.as_ref().unwrap().surface.geometry.read().unwrap();
                let f = c.model.fields();
                let mut order: Vec<usize> = (0..booked.len()).collect();
                order.sort_by(|&a, &b| booked[b].abs().total_cmp(&booked[a].abs()));
                let m = &sim.st.h.parent.model;
                let eroded: Vec<bool> = m
                    .element_states()
                    .iter()
                    .map(|s| s.status == micro::hex::element::Status::Eroded)
                    .collect();
                // The elements holding all three nodes of a triangle: a top
                // face has one; "eroded" when that one is.
                let under = |t: u32| -> Vec<(usize, bool)> {
                    let tn = g.tris[t as usize].map(|l| g.nodes[l as usize]);
                    node_elems[tn[0] as usize]
                        .iter()
                        .filter(|&&k| tn.iter().all(|n| m.elements()[k].contains(n)))
                        .map(|&k| (k, eroded[k]))
                        .collect()
                };
                println!(
                    "  eroded elements {}; surface triangles over an eroded element {} of {}",
                    eroded.iter().filter(|&&e| e).count(),
                    (0..g.tris.len() as u32)
                        .filter(|&t| under(t).iter().any(|u| u.1))
                        .count(),
                    g.tris.len()
                );
                let total: f64 = booked.iter().sum();
                let top: f64 = order.iter().take(10).map(|&i| booked[i]).sum();
                println!("  damping booked {total:.4e} J, the top 10 particles {top:.4e} J");
                for &i in order.iter().take(5) {
                    let x = f.positions[i];
                    let hit = g.closest(&x, f.radius[i]);
                    println!(
                        "    particle {i}: {:.3e} J, x ({:.3} {:.3} {:.3}) um, v ({:.1} {:.1} {:.1}) m/s, a {:.3} um, contact {:?}",
                        booked[i],
                        x[0] * 1e6,
                        x[1] * 1e6,
                        x[2] * 1e6,
                        f.velocity[i][0],
                        f.velocity[i][1],
                        f.velocity[i][2],
                        f.radius[i] * 1e6,
                        hit.map(|(t, gap, w, n)| (t, gap * 1e6, w, n, under(t)))
                    );
                }
            }
            let sph = (e.total() - e.initial) / e0;
            let rest = (fe.total() - fe0 + p - e.boundary) / e0;
            println!(
                "t {:.3e} s: total {:+.3e}; SPH own {sph:+.3e}, FE + penalty − surface work {rest:+.3e} (FE {:.3e} J: kin {:.3e} int {:.3e} hg {:.3e} bnd {:.3e}; penalty {p:.3e} J, surface work {:.3e} J)",
                sim.st.h.parent.time(),
                (sim.st.account().total() - e0) / e0,
                fe.total() - fe0,
                fe.kinetic,
                fe.internal,
                fe.hourglass,
                fe.boundary,
                e.boundary
            );
        }
    }
}
