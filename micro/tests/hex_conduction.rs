//! Verification of the implicit heat conduction of the hex model
//! (`micro::hex::conduction`): the decay of a cosine mode in a bar against
//! the analytic rate (second order in space, first order in the conduction
//! step), conservation of the heat on a distorted mesh, bitwise equality for
//! 1 and 2 threads and across a restart, and an impact with conduction.
//!
//! The analytic and conservation cases hold every node fixed, so the
//! geometry is exactly the initial one and only conduction changes
//! temperatures (the heated elements' thermal pressure has nothing to move).

use materials::Material;
use micro::hex::{
    box_mesh, hex_sphere, BodySpec, ConductionSpec, HexMesh, HexModel, HexModelSpec, ImpactScene,
    Part,
};
use micro::FeModel;
use std::ops::Range;

fn library() -> materials::MaterialLibrary {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials");
    materials::MaterialLibrary::load_dir(dir).expect("material library")
}

fn library_material(key: &str) -> Material {
    library().get(key).expect("material").clone()
}

fn diffusivity(m: &Material) -> f64 {
    m.conductivity.unwrap() / (m.density * m.specific_heat)
}

/// One body on `mesh`, every node fixed, conduction every `every` steps.
fn still_model(mesh: HexMesh, mat: &Material, every: u32) -> HexModel {
    still_model_with(mesh, mat, ConductionSpec::every(every))
}

/// The same with the conduction `spec`.
fn still_model_with(mesh: HexMesh, mat: &Material, conduction: ConductionSpec) -> HexModel {
    let (nn, ne) = (mesh.nodes.len() as u32, mesh.elems.len());
    let body = BodySpec {
        name: "body".into(),
        material: mat.clone(),
        velocity: [0.0; 3],
        temperature: 300.0,
    };
    let mut spec = HexModelSpec::new(mesh, vec![0; ne], vec![body]);
    spec.fixed = (0..nn).collect();
    spec.conduction = Some(conduction);
    HexModel::new(spec).unwrap()
}

fn centroids(m: &HexModel) -> Vec<[f64; 3]> {
    let x = m.positions();
    m.elements()
        .iter()
        .map(|el| micro::hex::mesh::volume_centroid(&el.map(|i| x[i as usize])))
        .collect()
}

fn temps(m: &HexModel) -> Vec<f64> {
    m.element_states().iter().map(|s| s.pt.temp).collect()
}

const T0: f64 = 300.0;
const DT: f64 = 50.0;

/// The cosine mode in a bar of `n` cubes along x (length `len`, insulated
/// ends), T = T0 + ΔT cos(π x / L) at the centroids, run for `steps`
/// mechanical steps with a solve every `every`. Returns (amplitude / ΔT,
/// time, discrete rate λ_h = 4α/h² sin²(πh / 2L)).
fn cosine_bar(n: usize, len: f64, every: u32, steps: u64) -> (f64, f64, f64) {
    let al = library_material("paper.al2024");
    let h = len / n as f64;
    let mut m = still_model(
        box_mesh(n, 1, 1, [[0.0, len], [0.0, h], [0.0, h]]),
        &al,
        every,
    );
    let c = centroids(&m);
    let mode: Vec<f64> = c
        .iter()
        .map(|p| (std::f64::consts::PI * p[0] / len).cos())
        .collect();
    for (e, w) in mode.iter().enumerate() {
        m.set_temperature(e, T0 + DT * w);
    }
    assert!(steps.is_multiple_of(every as u64));
    for _ in 0..steps {
        m.step().unwrap();
    }
    let t = temps(&m);
    let num: f64 = t.iter().zip(&mode).map(|(t, w)| (t - T0) * w).sum();
    let den: f64 = mode.iter().map(|w| w * w).sum();
    let alpha = diffusivity(&al);
    let lambda_h = 4.0 * alpha / (h * h) * (std::f64::consts::PI * h / (2.0 * len)).sin().powi(2);
    (num / den / DT, m.time(), lambda_h)
}

/// Mechanical steps to about `t_end` on the bar of `n` cubes, rounded up
/// to a multiple of `multiple`.
fn steps_for(n: usize, len: f64, t_end: f64, multiple: u64) -> u64 {
    let al = library_material("paper.al2024");
    let h = len / n as f64;
    let m = still_model(box_mesh(n, 1, 1, [[0.0, len], [0.0, h], [0.0, h]]), &al, 1);
    (t_end / m.stable_dt() / multiple as f64).ceil() as u64 * multiple
}

#[test]
fn cosine_mode_decays_at_the_analytic_rate() {
    // A 20 um Al bar; run to t = L^2 / (alpha pi^2) (amplitude 1/e).
    let al = library_material("paper.al2024");
    let alpha = diffusivity(&al);
    let len = 20e-6;
    let pi2 = std::f64::consts::PI.powi(2);
    let t_end = len * len / (alpha * pi2);
    // Space: a solve every step (its time error is ~5 % of the spatial one),
    // n = 10, 20, 40.
    let mut errs = vec![];
    for n in [10usize, 20, 40] {
        let steps = steps_for(n, len, t_end, 1);
        let (amp, t, lambda_h) = cosine_bar(n, len, 1, steps);
        let exact = (-alpha * pi2 * t / (len * len)).exp();
        let err = (amp / exact - 1.0).abs();
        // The two parts: backward Euler against the exact decay of the
        // discrete mode, and the discrete mode's against the continuum's.
        let time_part = amp / (-lambda_h * t).exp() - 1.0;
        let space_part = (-lambda_h * t).exp() / exact - 1.0;
        println!(
            "cosine bar n = {n}: t = {:.1} ns ({steps} steps), amplitude {amp:.6} vs exact {exact:.6}: relative error {err:.3e} (time part {time_part:.2e}, space part {space_part:.2e})",
            t * 1e9
        );
        errs.push(err);
    }
    println!("  error at n = 20: {:.3e} (tol 3e-3)", errs[1]);
    assert!(errs[1] < 3e-3, "cosine bar error {:e}", errs[1]);
    check_ratios("n =", &[10, 20, 40], &errs, "second order: 4", 3.5..4.5);

    // Time: n = 20, a solve every 400, 200, 100 steps (same step count);
    // the backward-Euler error against the discrete mode's exact decay
    // halves with the conduction step.
    let steps = steps_for(20, len, t_end, 400);
    let mut terrs = vec![];
    for every in [400u32, 200, 100] {
        let (amp, t, lambda_h) = cosine_bar(20, len, every, steps);
        let e = amp / (-lambda_h * t).exp() - 1.0;
        println!(
            "cosine bar n = 20, a solve every {every} steps (lambda_h dt_cond = {:.3}): time error {e:.3e}",
            lambda_h * t * every as f64 / steps as f64
        );
        terrs.push(e);
    }
    check_ratios(
        "a solve every",
        &[400, 200, 100],
        &terrs,
        "first order: 2",
        1.8..2.2,
    );
}

/// Ratios of successive errors (runs `labels`), printed and checked.
fn check_ratios(what: &str, labels: &[u32], errs: &[f64], order: &str, tol: Range<f64>) {
    for (i, w) in errs.windows(2).enumerate() {
        let ratio = w[0] / w[1];
        let (a, b) = (labels[i], labels[i + 1]);
        println!("  {what} {a} -> {b}: error ratio {ratio:.3} ({order}, tol {tol:?})");
        assert!(tol.contains(&ratio), "{what} {a} -> {b}: ratio {ratio}");
    }
}

#[test]
fn heat_is_conserved_on_a_distorted_mesh() {
    // The O-grid sphere (skewed hexes), a smooth-plus-step temperature
    // field, 100 solves: the heat each solve creates relative to the heat it
    // moves, and the change of the thermal energy sum C T relative to
    // sum C |T - mean|.
    let fe = library_material("paper.fe");
    let mut m = still_model(hex_sphere([0.0; 3], 10e-6, 6, Part::Full), &fe, 3);
    let c = centroids(&m);
    for (e, p) in c.iter().enumerate() {
        let bump = 100.0 * (p[0] * 3e5).sin() * (p[1] * 2e5).cos() * (p[2] * 1e5 + 0.3).cos();
        m.set_temperature(e, if p[2] > 2e-6 { 600.0 } else { 300.0 } + bump);
    }
    let ne = c.len();
    let cap: Vec<f64> = (0..ne)
        .map(|e| fe.density * fe.specific_heat * m.initial_volume(e))
        .collect();
    let thermal = |m: &HexModel| -> f64 {
        let t = temps(m);
        (0..ne).map(|e| cap[e] * t[e]).sum()
    };
    let t0 = temps(&m);
    let e0 = thermal(&m);
    let mean = e0 / cap.iter().sum::<f64>();
    let spread: f64 = (0..ne).map(|e| cap[e] * (t0[e] - mean).abs()).sum();
    for _ in 0..300 {
        m.step().unwrap();
    }
    let s = m.conduction_stats().unwrap();
    let t1 = temps(&m);
    let drift = (thermal(&m) - e0).abs() / spread;
    let change = t0
        .iter()
        .zip(&t1)
        .fold(0.0_f64, |s, (a, b)| s.max((a - b).abs()));
    println!(
        "energy: {ne} elements, {} solves, largest temperature change {change:.1} K; worst |sum dE| / sum |dE| per solve {:.2e} (tol 1e-12); change of sum C T {drift:.2e} of sum C |T - mean| (tol 1e-12); worst solver residual {:.1e} (tol 1e-10)",
        s.solves, s.worst_imbalance, s.worst_residual
    );
    // Two-point fluxes make backward Euler monotone: no new extremes.
    let lo = |t: &[f64]| t.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = |t: &[f64]| t.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (r0, r1) = ((lo(&t0), hi(&t0)), (lo(&t1), hi(&t1)));
    println!(
        "  maximum principle: temperatures {:.3}..{:.3} K within the initial {:.3}..{:.3} K",
        r1.0, r1.1, r0.0, r0.1
    );
    assert!(r1.0 >= r0.0 && r1.1 <= r0.1);
    assert_eq!(s.solves, 100);
    assert_eq!(s.unknowns, ne);
    assert!(change > 10.0, "conduction did not move heat");
    assert!(s.worst_imbalance < 1e-12);
    assert!(drift < 1e-12);
    assert!(s.worst_residual < 1e-10);
}

/// A coarse quarter impact (Fe on Al, 600 m/s) with conduction every `every`
/// steps (None: adiabatic).
fn impact_scene(every: Option<u32>) -> ImpactScene {
    ImpactScene {
        sphere_n: 6,
        block_half_width: 2.0,
        block_depth: 2.0,
        growth: 1.3,
        speed: 600.0,
        conduction: every.map(ConductionSpec::every),
        ..ImpactScene::cold_spray(&library())
    }
}

/// Every node position and velocity and element state, as bits.
fn fingerprint(m: &HexModel) -> Vec<u64> {
    let mut bits: Vec<u64> = vec![];
    for p in m.positions().iter().chain(m.velocities()) {
        bits.extend(p.map(f64::to_bits));
    }
    for s in m.element_states() {
        bits.extend([s.pt.temp, s.pt.e_int, s.pt.p, s.pt.eps_p].map(f64::to_bits));
    }
    let en = m.energy();
    bits.extend([en.kinetic, en.internal].map(f64::to_bits));
    bits
}

#[test]
fn impact_with_conduction_is_bitwise_for_1_and_2_threads() {
    let steps = 300;
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut m = impact_scene(Some(5)).build().unwrap();
            for _ in 0..steps {
                m.step().unwrap();
            }
            (fingerprint(&m), m.conduction_stats().unwrap().solves)
        })
    };
    let (a, solves) = run(1);
    let (b, _) = run(2);
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    println!(
        "threads: impact with conduction, {steps} steps, {solves} solves: {} values compared, {differ} differ between 1 and 2 threads (tol 0)",
        a.len()
    );
    assert_eq!(solves, 60);
    assert_eq!(differ, 0);
}

#[test]
fn restart_mid_interval_is_bitwise() {
    // Save 30 steps in (2 steps into a conduction interval of 7), restore
    // into a fresh model and into one that has run 11 steps, run all to 100.
    let scene = impact_scene(Some(7));
    let mut a = scene.build().unwrap();
    for _ in 0..30 {
        a.step().unwrap();
    }
    let blob = a.save_state().unwrap();
    for _ in 30..100 {
        a.step().unwrap();
    }
    let reference = fingerprint(&a);
    for pre_steps in [0, 11] {
        let mut b = scene.build().unwrap();
        for _ in 0..pre_steps {
            b.step().unwrap();
        }
        b.restore_state(&blob).unwrap();
        while b.steps() < 100 {
            b.step().unwrap();
        }
        let got = fingerprint(&b);
        let differ = got.iter().zip(&reference).filter(|(x, y)| x != y).count();
        println!(
            "restart: saved at step 30 (conduction every 7), restored after {pre_steps} steps, run to 100: {} values compared, {differ} differ (tol 0); solves {} vs {} uninterrupted",
            reference.len(),
            b.conduction_stats().unwrap().solves,
            a.conduction_stats().unwrap().solves,
        );
        assert_eq!(differ, 0);
    }
    // An adiabatic checkpoint has no conduction clock: refused.
    let adiabatic = impact_scene(None).build().unwrap().save_state().unwrap();
    let err = scene
        .build()
        .unwrap()
        .restore_state(&adiabatic)
        .unwrap_err();
    println!("restart: an adiabatic checkpoint into a conducting model is refused: {err}");
}

#[test]
fn no_conductivity_is_bitwise_adiabatic() {
    // Conduction on, but materials without conductivity: nothing conducts,
    // and the run equals the adiabatic one bit for bit.
    let run = |conduct: bool| {
        let mut s = impact_scene(conduct.then_some(3));
        s.particle.conductivity = None;
        s.substrate.conductivity = None;
        let mut m = s.build().unwrap();
        for _ in 0..150 {
            m.step().unwrap();
        }
        fingerprint(&m)
    };
    let (a, b) = (run(true), run(false));
    let differ = a.iter().zip(&b).filter(|(x, y)| x != y).count();
    println!(
        "no conductivity: conduction on vs adiabatic, {differ} of {} values differ (tol 0)",
        a.len()
    );
    assert_eq!(differ, 0);
}

#[test]
fn conduction_lowers_the_impact_peak_temperature() {
    // The coarse impact to 15 ns, adiabatic and with a solve every 5 steps:
    // conduction spreads the heat of the hottest (sheared) elements, so
    // the peak temperature of each body falls; the energy balance holds.
    let run = |every: Option<u32>| {
        let mut m = impact_scene(every).build().unwrap();
        while m.time() < 15e-9 {
            m.step().unwrap();
        }
        let peak = |body: u32| {
            m.element_states()
                .iter()
                .zip(m.element_body())
                .filter(|(_, &b)| b == body)
                .map(|(s, _)| s.pt.temp)
                .fold(f64::MIN, f64::max)
        };
        (
            [peak(0), peak(1)],
            m.energy().error_rel(),
            m.conduction_stats(),
            m.steps(),
        )
    };
    let (adiabatic, err_a, _, steps) = run(None);
    let (conducted, err_c, stats, _) = run(Some(5));
    let s = stats.unwrap();
    println!(
        "impact 600 m/s, 15 ns, {steps} steps: peak T particle {:.1} K adiabatic, {:.1} K with conduction; substrate {:.1} K, {:.1} K (conduction must lower both); energy error {err_a:.2e} adiabatic, {err_c:.2e} with conduction (tol 1e-2); {} solves of {} unknowns, worst imbalance {:.1e}, conduction wall {:.3} s",
        adiabatic[0], conducted[0], adiabatic[1], conducted[1], s.solves, s.unknowns, s.worst_imbalance, s.wall_time
    );
    assert!(conducted[0] < adiabatic[0] && conducted[1] < adiabatic[1]);
    assert!(err_c < 1e-2);
}

/// CG (Jacobi, relative residual 1e-10) against Cholesky on a still
/// 12³ block with a rough initial temperature, 40 solves: the temperatures
/// agree to far below what conduction changes, and the heat moved is
/// conserved as exactly (it comes from the face fluxes either way). (On a
/// moving impact the two drift apart as any perturbation of the mechanics
/// does, so the comparison is made with the nodes fixed.)
#[test]
fn cg_solves_as_cholesky_does() {
    let al = library_material("paper.al2024");
    let run = |spec: ConductionSpec| {
        let n = 12;
        let h = 1e-6;
        let mut m = still_model_with(box_mesh(n, n, n, [[0.0, n as f64 * h]; 3]), &al, spec);
        let mut seed = 99u64;
        for e in 0..m.elements().len() {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            m.set_temperature(
                e,
                300.0 + 400.0 * ((seed >> 11) as f64 / (1u64 << 53) as f64),
            );
        }
        let t0 = temps(&m);
        for _ in 0..40 {
            m.step().unwrap();
        }
        (t0, temps(&m), m.conduction_stats().unwrap())
    };
    let (t0, t_chol, s_chol) = run(ConductionSpec::every(1));
    let (_, t_cg, s_cg) = run(ConductionSpec::every(1).with_cg(1e-10));
    let max_diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let d = max_diff(&t_cg, &t_chol);
    let effect = max_diff(&t_chol, &t0);
    println!(
        "CG vs Cholesky, 12^3 block, {} solves: largest temperature difference {d:.3e} K, {:.2e} of what conduction changes ({effect:.2} K) (tol 1e-8); CG {:.1} iterations per solve, worst residual {:.1e} (Cholesky {:.1e}); worst imbalance CG {:.1e}, Cholesky {:.1e} (tol 1e-12)",
        s_cg.solves,
        d / effect,
        s_cg.cg_iterations as f64 / s_cg.solves as f64,
        s_cg.worst_residual,
        s_chol.worst_residual,
        s_cg.worst_imbalance,
        s_chol.worst_imbalance
    );
    assert!(d / effect < 1e-8, "CG differs by {d} K");
    assert!(s_cg.worst_imbalance < 1e-12 && s_cg.worst_residual <= 1e-10);
    assert_eq!(s_cg.symbolic_factorisations, 0);
    assert_eq!(s_chol.cg_iterations, 0);
}

/// Cost of the conduction solve on hex blocks of about 50k elements (a
/// solve every step, 1 thread; the solve is serial): a uniform 37³ cube and
/// the graded impact scene. Run with
/// `cargo test -p micro --release --test hex_conduction -- --ignored --nocapture`.
#[test]
#[ignore]
fn conduction_cost() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let al = library_material("paper.al2024");
        let cube = |spec: ConductionSpec| {
            let n = 37;
            let h = 1e-6;
            let mut m = still_model_with(box_mesh(n, n, n, [[0.0, n as f64 * h]; 3]), &al, spec);
            for (e, p) in centroids(&m).iter().enumerate() {
                m.set_temperature(e, 300.0 + 100.0 * (p[0] * 1e5).sin());
            }
            m
        };
        let cg_cube = ("uniform 37^3 cube, CG", cube(ConductionSpec::every(1).with_cg(1e-10)));
        let cube = ("uniform 37^3 cube, Cholesky", cube(ConductionSpec::every(1)));
        let scene = {
            let mut s = impact_scene(Some(1));
            s.block_half_width = 3.0;
            s.block_depth = 3.0;
            s.growth = 1.15;
            let mut n = 6;
            loop {
                s.sphere_n = n;
                let (a, b) = s.meshes();
                if a.elems.len() + b.elems.len() >= 50_000 {
                    break;
                }
                n += 2;
            }
            let cg = ImpactScene {
                conduction: s.conduction.map(|c| c.with_cg(1e-10)),
                ..s.clone()
            };
            (
                ("graded impact scene, Cholesky", s.build().unwrap()),
                ("graded impact scene, CG", cg.build().unwrap()),
            )
        };
        let (scene, cg_scene) = scene;
        for (name, mut m) in [cg_cube, cg_scene, cube, scene] {
            // The first solve includes the symbolic factorisation.
            m.step().unwrap();
            let first = m.conduction_stats().unwrap();
            let solves = 5;
            for _ in 0..solves {
                m.step().unwrap();
            }
            let last = m.conduction_stats().unwrap();
            let wall = last.wall_time - first.wall_time;
            println!(
                "conduction cost, {name}: {} elements ({} unknowns): first solve {:.0} ms, then {:.1} ms per solve = {:.0} ns per element per solve ({:.0} % numeric factorisation, {:.1} CG iterations per solve); mechanics {:.0} ns per element-step (1 thread)",
                m.elements().len(),
                last.unknowns,
                first.wall_time * 1e3,
                wall / solves as f64 * 1e3,
                wall * 1e9 / (solves * m.elements().len()) as f64,
                100.0 * (last.factor_time - first.factor_time) / wall,
                (last.cg_iterations - first.cg_iterations) as f64 / solves as f64,
                m.phase_seconds().iter().sum::<f64>() * 1e9 / (m.steps() as f64 * m.elements().len() as f64),
            );
        }
    });
}
