//! Verification of the implicit heat conduction of the axisymmetric model
//! (`micro::axi::conduction`): a planar step against the erf solution, a
//! radial step against an independent 1D radial reference, energy
//! conservation on a skewed mesh, and bitwise equality for 1 and 2 threads.
//!
//! The analytic cases hold every node fixed, so the geometry is exactly the
//! initial one and only conduction changes temperatures (the heated
//! elements' thermal pressure has nothing to move).

#![allow(clippy::needless_range_loop)]

use materials::Material;
use micro::axi::{AxiMesh, AxiModel, AxiModelSpec, BodySpec, ConductionSpec, SphereImpact};
use micro::FeModel;

fn library_material(key: &str) -> Material {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials");
    let lib = materials::MaterialLibrary::load_dir(dir).expect("material library");
    lib.get(key).expect("material").clone()
}

fn diffusivity(m: &Material) -> f64 {
    m.conductivity.unwrap() / (m.density * m.specific_heat)
}

/// One body on `mesh`, every node fixed, conduction every `every` steps.
fn still_model(mesh: AxiMesh, mat: &Material, every: u32) -> AxiModel {
    let n = mesh.nodes.len() as u32;
    let bodies = vec![BodySpec {
        name: "body".into(),
        material: mat.clone(),
        velocity: [0.0, 0.0],
        temperature: 300.0,
    }];
    let mut spec = AxiModelSpec::new(&[mesh], bodies);
    spec.fixed_nodes = (0..n).collect();
    spec.conduction = Some(ConductionSpec::every(every));
    AxiModel::new(spec).unwrap()
}

/// Area centroids of the model's elements (initial geometry).
fn centroids(m: &AxiModel) -> Vec<[f64; 2]> {
    let x = m.positions();
    m.elements()
        .iter()
        .map(|q| micro::axi::conduction::centroid(&q.map(|i| x[i as usize])))
        .collect()
}

/// Step until `t_end` is passed and the last step was a conduction step, so
/// all the time run has been conducted. Returns the time.
fn run_conducted(m: &mut AxiModel, t_end: f64, every: u32) -> f64 {
    while m.time() < t_end || !m.steps().is_multiple_of(every as u64) {
        m.step().unwrap();
    }
    m.time()
}

fn temps(m: &AxiModel) -> Vec<f64> {
    (0..m.elements().len()).map(|e| m.point(e).temp).collect()
}

/// erf by Simpson's rule on 2/√π e^{−t²} (2000 intervals per unit: error < 1e-13).
fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    let x = x.min(8.0);
    let n = 2 * ((1000.0 * x).ceil() as usize).max(1);
    let h = x / n as f64;
    let f = |t: f64| (-t * t).exp();
    let mut s = f(0.0) + f(x);
    for i in 1..n {
        s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * h);
    }
    s * h / 3.0 * 2.0 / std::f64::consts::PI.sqrt()
}

/// ∫ erf = x erf(x) + e^{−x²}/√π.
fn erf_integral(x: f64) -> f64 {
    x * erf(x) + (-x * x).exp() / std::f64::consts::PI.sqrt()
}

const T1: f64 = 400.0;
const T2: f64 = 300.0;

/// The planar step: a column of `nz` cells of `h` along z (one cell across,
/// at the axis, so no radial gradient), T1 below z = 0 and T2 above, run to
/// about `t_end`. Returns (largest |T − T_exact| / ΔT over the cells, temps, time).
fn planar_step(nz: usize, h: f64, t_end: f64, every: u32) -> (f64, Vec<f64>, f64) {
    let al = library_material("paper.al2024");
    let half = 0.5 * nz as f64 * h;
    let mut m = still_model(AxiMesh::rect(1, nz, h, -half, half), &al, every);
    let c = centroids(&m);
    for (e, p) in c.iter().enumerate() {
        m.set_temperature(e, if p[1] < 0.0 { T1 } else { T2 });
    }
    // A step count common to every conduction step tried (divisors of 400),
    // so all runs end at the same time.
    let steps = (t_end / m.stable_dt() / 400.0).ceil() as u64 * 400;
    assert!(steps.is_multiple_of(every as u64));
    for _ in 0..steps {
        m.step().unwrap();
    }
    let t = m.time();
    let ell = 2.0 * (diffusivity(&al) * t).sqrt();
    let mut worst = 0.0_f64;
    let temps = temps(&m);
    for (e, p) in c.iter().enumerate() {
        // Cell average of the exact solution.
        let (a, b) = ((p[1] - 0.5 * h) / ell, (p[1] + 0.5 * h) / ell);
        let mean_erf = (erf_integral(b) - erf_integral(a)) / (b - a);
        let exact = 0.5 * (T1 + T2) + 0.5 * (T2 - T1) * mean_erf;
        worst = worst.max((temps[e] - exact).abs() / (T1 - T2));
    }
    (worst, temps, t)
}

#[test]
fn planar_step_matches_erf_and_converges() {
    let al = library_material("paper.al2024");
    let alpha = diffusivity(&al);
    // 0.1 um cells, 40 um column; diffusion length sqrt(alpha t) = 20 cells,
    // so the insulated ends (10 diffusion lengths away) are not reached.
    let h: f64 = 0.1e-6;
    let nz = 400;
    let t_end = (20.0 * h).powi(2) / alpha;
    let (err, _, t) = planar_step(nz, h, t_end, 100);
    println!(
        "planar step: t = {:.2} ns, sqrt(alpha t) = {:.1} cells, every 100 steps: max |T - erf| = {:.3e} dT (tol 5e-3)",
        t * 1e9,
        (alpha * t).sqrt() / h,
        err
    );
    assert!(err < 5e-3, "planar step error {err:e}");

    // First order in the conduction step: errors against the every-step
    // solution (same mesh, same step count) halve with the step.
    let (_, reference, _) = planar_step(nz, h, t_end, 1);
    let mut errs = vec![];
    for every in [200u32, 100, 50, 25] {
        let (_, tt, _) = planar_step(nz, h, t_end, every);
        let d = tt
            .iter()
            .zip(&reference)
            .fold(0.0_f64, |s, (a, b)| s.max((a - b).abs()))
            / (T1 - T2);
        errs.push(d);
    }
    for (i, w) in errs.windows(2).enumerate() {
        let ratio = w[0] / w[1];
        println!(
            "  conduction step {} -> {} mechanical steps: error {:.3e} -> {:.3e}, ratio {ratio:.3} (first order: 2, tol 1.8..2.2)",
            200 >> i,
            100 >> i,
            w[0],
            w[1]
        );
        assert!(
            (1.8..2.2).contains(&ratio),
            "time convergence ratio {ratio}"
        );
    }
}

#[test]
fn planar_step_converges_in_space() {
    // Second order in space: the same column and time with h and h/2, the
    // conduction step a mechanical step (its error far below the spatial one).
    let al = library_material("paper.al2024");
    let alpha = diffusivity(&al);
    let h: f64 = 0.2e-6;
    let t_end = (10.0 * h).powi(2) / alpha;
    let (e1, _, _) = planar_step(200, h, t_end, 1);
    let (e2, _, _) = planar_step(400, 0.5 * h, t_end, 1);
    let ratio = e1 / e2;
    println!(
        "planar step in space: max error {e1:.3e} dT at h, {e2:.3e} dT at h/2: ratio {ratio:.2} (second order: 4, tol 3.2..5)"
    );
    assert!(
        (3.2..5.0).contains(&ratio),
        "space convergence ratio {ratio}"
    );
}

/// Backward-Euler finite volumes of the radial heat equation on [0, R]
/// (insulated), `n` cells, `steps` steps to `t`; `radial` false drops the
/// r weighting (the planar equation) to show the test can tell.
fn radial_reference(
    n: usize,
    r_max: f64,
    t: f64,
    steps: usize,
    alpha: f64,
    radial: bool,
) -> Vec<f64> {
    let h = r_max / n as f64;
    let face = |i: usize| if radial { i as f64 * h } else { 1.0 };
    let vol = |i: usize| {
        if radial {
            0.5 * (((i + 1) as f64 * h).powi(2) - (i as f64 * h).powi(2))
        } else {
            h
        }
    };
    let mut temp: Vec<f64> = (0..n)
        .map(|i| {
            if (i as f64 + 0.5) * h < 0.5 * r_max {
                T1
            } else {
                T2
            }
        })
        .collect();
    let dt = t / steps as f64;
    // g_i between cells i-1 and i (face i).
    let g: Vec<f64> = (0..=n)
        .map(|i| {
            if i == 0 || i == n {
                0.0
            } else {
                alpha * face(i) / h
            }
        })
        .collect();
    let (mut cp, mut dp) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..steps {
        // (V/dt + L) T_new = V/dt T_old, tridiagonal (Thomas).
        for i in 0..n {
            let a = -g[i];
            let c = -g[i + 1];
            let b = vol(i) / dt + g[i] + g[i + 1];
            let d = vol(i) / dt * temp[i];
            if i == 0 {
                cp[i] = c / b;
                dp[i] = d / b;
            } else {
                let den = b - a * cp[i - 1];
                cp[i] = c / den;
                dp[i] = (d - a * dp[i - 1]) / den;
            }
        }
        temp[n - 1] = dp[n - 1];
        for i in (0..n - 1).rev() {
            temp[i] = dp[i] - cp[i] * temp[i + 1];
        }
    }
    temp
}

#[test]
fn radial_step_matches_radial_reference() {
    // A cylinder of radius 8 um, 80 cells of 0.1 um, one cell high
    // (insulated top and bottom): T1 inside r = 4 um, T2 outside, to a
    // diffusion length of 20 cells. Reference: 1D radial finite volumes
    // with 8x finer cells and 20000 backward-Euler steps, volume-averaged
    // over each model cell.
    let al = library_material("paper.al2024");
    let alpha = diffusivity(&al);
    let (n, h) = (80usize, 0.1e-6);
    let r_max = n as f64 * h;
    let every = 20;
    let mut m = still_model(AxiMesh::rect(n, 1, r_max, 0.0, h), &al, every);
    let c = centroids(&m);
    for (e, p) in c.iter().enumerate() {
        m.set_temperature(e, if p[0] < 0.5 * r_max { T1 } else { T2 });
    }
    let t = run_conducted(&mut m, (20.0 * h).powi(2) / alpha, every);
    let tt = temps(&m);
    let sub = 8;
    let average = |radial: bool| -> Vec<f64> {
        let fine = radial_reference(n * sub, r_max, t, 20_000, alpha, radial);
        let hf = h / sub as f64;
        (0..n)
            .map(|i| {
                let (mut s, mut v) = (0.0, 0.0);
                for k in i * sub..(i + 1) * sub {
                    let w = if radial {
                        ((k + 1) as f64 * hf).powi(2) - (k as f64 * hf).powi(2)
                    } else {
                        1.0
                    };
                    s += w * fine[k];
                    v += w;
                }
                s / v
            })
            .collect()
    };
    let max_diff = |r: &[f64]| {
        tt.iter()
            .zip(r)
            .fold(0.0_f64, |s, (a, b)| s.max((a - b).abs()))
            / (T1 - T2)
    };
    let err = max_diff(&average(true));
    let planar = max_diff(&average(false));
    println!(
        "radial step: t = {:.2} ns, {} solves: max |T - radial reference| = {err:.3e} dT (tol 5e-3); the planar (no 2 pi r) solution differs by {planar:.3e} dT (must exceed 5e-2)",
        t * 1e9,
        m.conduction_stats().unwrap().solves
    );
    assert!(err < 5e-3, "radial error {err:e}");
    assert!(
        planar > 5e-2,
        "the test cannot tell radial from planar: {planar:e}"
    );
}

#[test]
fn conduction_conserves_energy_on_a_skewed_mesh() {
    // The O-grid half disc (skewed quads, axis cells), a smooth-plus-step
    // temperature field, 50 solves: the heat each solve creates relative to
    // the heat it moves, and the change of the thermal energy sum C T.
    let fe = library_material("paper.fe");
    let mut m = still_model(AxiMesh::disc(0.0, 10e-6, 12), &fe, 5);
    let c = centroids(&m);
    for (e, p) in c.iter().enumerate() {
        let bump = 100.0 * (p[0] * 3e5).sin() * (p[1] * 2e5).cos();
        m.set_temperature(e, if p[1] > 2e-6 { 600.0 } else { 300.0 } + bump);
    }
    let cap: Vec<f64> = m
        .fields()
        .volume
        .iter()
        .map(|v| fe.density * fe.specific_heat * v)
        .collect();
    let thermal = |m: &AxiModel| -> f64 { (0..cap.len()).map(|e| cap[e] * m.point(e).temp).sum() };
    let t0 = temps(&m);
    let mean = thermal(&m) / cap.iter().sum::<f64>();
    let spread: f64 = (0..cap.len()).map(|e| cap[e] * (t0[e] - mean).abs()).sum();
    let e0 = thermal(&m);
    for _ in 0..250 {
        m.step().unwrap();
    }
    let s = m.conduction_stats().unwrap();
    let e1 = thermal(&m);
    let drift = (e1 - e0).abs() / spread;
    let t1 = temps(&m);
    let change = t0
        .iter()
        .zip(&t1)
        .fold(0.0_f64, |s, (a, b)| s.max((a - b).abs()));
    let internal = m.energy().internal;
    println!(
        "energy: {} elements, {} solves, largest temperature change {change:.1} K; worst |sum dE| / sum |dE| per solve {:.2e} (tol 1e-12); change of sum C T {:.2e} of sum C |T - mean| (tol 1e-12); internal energy {internal:.3e} J after moving {:.3e} J in the last solve; worst solver residual {:.1e}",
        cap.len(),
        s.solves,
        s.worst_imbalance,
        drift,
        s.heat_moved,
        s.worst_residual
    );
    // Two-point fluxes make backward Euler monotone: no new extremes.
    let range = |t: &[f64]| {
        t.iter()
            .fold((f64::MAX, f64::MIN), |r, &v| (r.0.min(v), r.1.max(v)))
    };
    let (r0, r1) = (range(&t0), range(&t1));
    println!(
        "  maximum principle: temperatures {:.3}..{:.3} K within the initial {:.3}..{:.3} K",
        r1.0, r1.1, r0.0, r0.1
    );
    assert!(r1.0 >= r0.0 && r1.1 <= r0.1);
    assert_eq!(s.solves, 50);
    assert!(change > 10.0, "conduction did not move heat");
    assert!(s.worst_imbalance < 1e-12);
    assert!(drift < 1e-12);
    assert!(s.worst_residual < 1e-10);
}

/// A coarse impact with conduction: every node, velocity and element state
/// after `steps` steps, as bits.
fn impact_fingerprint(threads: usize, steps: usize) -> (Vec<u64>, f64, u64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut s = SphereImpact::new(
            library_material("paper.fe"),
            library_material("paper.al2024"),
            20e-6,
            600.0,
        );
        s.elems_per_radius = 8;
        let mut spec = s.spec();
        spec.conduction = Some(ConductionSpec::every(7));
        let mut m = AxiModel::new(spec).unwrap();
        for _ in 0..steps {
            m.step().unwrap();
        }
        let mut bits: Vec<u64> = vec![];
        for p in m.positions().iter().chain(m.velocities()) {
            bits.extend(p.iter().map(|v| v.to_bits()));
        }
        for e in 0..m.elements().len() {
            let pt = m.point(e);
            bits.extend([pt.temp, pt.e_int, pt.p, pt.eps_p].map(f64::to_bits));
        }
        (
            bits,
            m.energy().error_rel(),
            m.conduction_stats().unwrap().solves,
        )
    })
}

#[test]
fn impact_with_conduction_is_bitwise_for_1_and_2_threads() {
    let steps = 700;
    let (a, err, solves) = impact_fingerprint(1, steps);
    let (b, _, _) = impact_fingerprint(2, steps);
    let same = a == b;
    println!(
        "threads: impact with conduction, {steps} steps, {solves} solves: 1 vs 2 threads bitwise {same}; energy error {err:.2e} (tol 1e-2)"
    );
    assert!(same);
    assert!(err < 1e-2);
}

#[test]
fn restart_mid_interval_is_bitwise() {
    // Save 30 steps in (2 steps into a conduction interval of 7), restore
    // into a fresh model and run both to 100 steps.
    let spec = || {
        let mut s = SphereImpact::new(
            library_material("paper.fe"),
            library_material("paper.al2024"),
            20e-6,
            600.0,
        );
        s.elems_per_radius = 6;
        let mut spec = s.spec();
        spec.conduction = Some(ConductionSpec::every(7));
        spec
    };
    let fingerprint = |m: &AxiModel| -> Vec<u64> {
        (0..m.elements().len())
            .flat_map(|e| [m.point(e).temp.to_bits(), m.point(e).e_int.to_bits()])
            .chain(m.positions().iter().map(|p| p[1].to_bits()))
            .collect()
    };
    let mut a = AxiModel::new(spec()).unwrap();
    for _ in 0..30 {
        a.step().unwrap();
    }
    let blob = a.save_state().unwrap();
    for _ in 30..100 {
        a.step().unwrap();
    }
    let mut b = AxiModel::new(spec()).unwrap();
    b.restore_state(&blob).unwrap();
    for _ in 30..100 {
        b.step().unwrap();
    }
    let same = fingerprint(&a) == fingerprint(&b);
    println!(
        "restart: saved at step 30 (conduction every 7), 100 steps: restored run equals uninterrupted bitwise: {same}"
    );
    assert!(same);
}

#[test]
fn no_conductivity_is_bitwise_adiabatic() {
    // Conduction on, but materials without conductivity: nothing conducts,
    // and the run equals the adiabatic one bit for bit.
    let run = |conduct: bool| {
        let mut fe = library_material("paper.fe");
        let mut al = library_material("paper.al2024");
        fe.conductivity = None;
        al.conductivity = None;
        let mut s = SphereImpact::new(fe, al, 20e-6, 600.0);
        s.elems_per_radius = 6;
        let mut spec = s.spec();
        if conduct {
            spec.conduction = Some(ConductionSpec::every(3));
        }
        let mut m = AxiModel::new(spec).unwrap();
        for _ in 0..200 {
            m.step().unwrap();
        }
        (0..m.elements().len())
            .map(|e| m.point(e).temp.to_bits())
            .chain(m.positions().iter().map(|p| p[1].to_bits()))
            .collect::<Vec<u64>>()
    };
    let same = run(true) == run(false);
    println!("no conductivity: conduction on equals adiabatic bitwise: {same}");
    assert!(same);
}

/// Cost of the conduction solves on the seed-size impact mesh and on about
/// 100k elements (1 thread; the solve is serial). Run with
/// `cargo test -p micro --release --test axi_conduction -- --ignored --nocapture`.
#[test]
#[ignore]
fn conduction_cost() {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        for target in [3_000usize, 100_000] {
            let mut n = 4;
            let s = loop {
                let mut s = SphereImpact::new(
                    library_material("paper.fe"),
                    library_material("paper.al2024"),
                    20e-6,
                    500.0,
                );
                s.elems_per_radius = n;
                s.growth = 1.04;
                s.fine_extent = 2.0;
                let (a, b) = s.meshes();
                if a.elems.len() + b.elems.len() >= target {
                    break s;
                }
                n = (n as f64 * 1.05).ceil() as usize;
            };
            let mut spec = s.spec();
            spec.conduction = Some(ConductionSpec::every(1));
            let mut m = AxiModel::new(spec).unwrap();
            let ne = m.elements().len();
            m.step().unwrap();
            let s0 = m.conduction_stats().unwrap();
            let first = s0.wall_time;
            let steps = if ne > 10_000 { 10 } else { 100 };
            let t0 = std::time::Instant::now();
            for _ in 0..steps {
                m.step().unwrap();
            }
            let total = t0.elapsed().as_secs_f64();
            let st = m.conduction_stats().unwrap();
            let per_solve = (st.wall_time - first) / steps as f64;
            let mech = total - (st.wall_time - first);
            println!(
                "conduction cost: {ne} elements ({} unknowns, {} symbolic factorisations): first solve (with symbolic) {:.1} ms, then {:.2} ms per solve = {:.0} ns per element per solve ({:.0} % numeric factorisation); mechanics {:.0} ns per element-step (1 thread)",
                st.unknowns,
                st.symbolic_factorisations,
                first * 1e3,
                per_solve * 1e3,
                per_solve * 1e9 / ne as f64,
                100.0 * (st.factor_time - s0.factor_time) / (st.wall_time - first),
                mech * 1e9 / (steps as f64 * ne as f64)
            );
        }
    });
}

/// What conduction does to a 500 m/s impact (defaults of `SphereImpact`,
/// 20 elements per radius) over 40 ns: peak temperatures and the energy
/// account, adiabatic and with a conduction solve every 10 and 50 steps.
/// Run with `cargo test -p micro --release --test axi_conduction -- --ignored --nocapture`.
#[test]
#[ignore]
fn impact_peak_temperature() {
    for every in [None, Some(50), Some(10)] {
        let s = SphereImpact::new(
            library_material("paper.fe"),
            library_material("paper.al2024"),
            20e-6,
            500.0,
        );
        let mut spec = s.spec();
        spec.conduction = every.map(ConductionSpec::every);
        let mut m = AxiModel::new(spec).unwrap();
        m.run_to(40e-9).unwrap();
        let peak = |body: u32| {
            (0..m.elements().len())
                .filter(|&e| m.elem_body()[e] == body)
                .map(|e| m.point(e).temp)
                .fold(f64::MIN, f64::max)
        };
        let st = m.conduction_stats();
        println!(
            "impact 500 m/s, 40 ns, {} elements, {} steps, conduction {every:?}: peak T particle {:.1} K, substrate {:.1} K; energy error {:.2e}; solves {}, worst imbalance {:.1e}, conduction wall {:.3} s",
            m.elements().len(),
            m.steps(),
            peak(0),
            peak(1),
            m.energy().error_rel(),
            st.map_or(0, |s| s.solves),
            st.map_or(0.0, |s| s.worst_imbalance),
            st.map_or(0.0, |s| s.wall_time),
        );
    }
}
