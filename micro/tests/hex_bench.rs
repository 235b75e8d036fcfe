//! Cost per element-cycle of the benchmark impact scene (ignored by default:
//! run with `cargo test -p micro --release --test hex_bench -- --ignored --nocapture`).

use micro::hex::bench_model;
use micro::FeModel;

/// CPU time of this process (user + system), s, from /proc (Linux).
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// (elements, wall ns per element-cycle, CPU ns per element-cycle, bytes per element)
fn measure(threads: usize, target: usize, steps: usize) -> (usize, f64, f64, f64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut m = bench_model(target);
        let ne = m.elements().len();
        // Warm up into contact so the contact search is exercised.
        for _ in 0..20 {
            m.step().unwrap();
        }
        let t0 = std::time::Instant::now();
        let c0 = cpu_seconds();
        for _ in 0..steps {
            m.step().unwrap();
        }
        let cycles = (steps * ne) as f64;
        let ns = t0.elapsed().as_secs_f64() * 1e9 / cycles;
        let cpu = (cpu_seconds() - c0) * 1e9 / cycles;
        (ne, ns, cpu, m.memory_bytes() as f64 / ne as f64)
    })
}

#[test]
#[ignore]
fn ns_per_element_cycle() {
    let target: usize = std::env::var("HEX_BENCH_ELEMS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    for threads in [1, 2] {
        let (ne, ns, cpu, mem) = measure(threads, target, 50);
        println!(
            "bench_model({target}): {ne} elements, {threads} thread(s): {ns:.0} ns wall per element-cycle (target ≤ 150 with 2 threads), \
             {cpu:.0} ns CPU (all threads), {mem:.0} B per element (target ≤ 1024)"
        );
    }
}

/// Cost of the element kernel alone (hot cache), and of its parts.
#[test]
#[ignore]
fn element_kernel_cost() {
    use materials::{update_point, MaterialLibrary, PointInput, PointState};
    use micro::hex::element::{b_matrix, update_element, ElemParams, ElemState};
    let lib = MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap();
    let mat = lib.get("paper.fe").unwrap().clone();
    let x0: [[f64; 3]; 8] = micro::hex::mesh::HEX_CORNERS.map(|c| c.map(|v| 0.5e-6 * (v + 1.0)));
    let v: [[f64; 3]; 8] = std::array::from_fn(|i| [0.0, 0.0, -0.5 * x0[i][2] / 0.5e-6]);
    let prm = ElemParams {
        q_lin: 0.06,
        q_quad: 1.5,
        hourglass: 0.1,
    };
    let (_, vol0) = b_matrix(&x0);
    let n = 2_000_000;
    let dt = 1e-11;
    let mut st = ElemState {
        pt: PointState::new(300.0),
        vol: vol0,
        c: 5000.0,
        ..Default::default()
    };
    let mut next = st;
    let mut f = [[0.0; 3]; 8];
    let c0 = cpu_seconds();
    let mut x = x0;
    for k in 0..n {
        // Tiny oscillating compression keeps the state bounded.
        let s = if (k / 1000) % 2 == 0 { 1.0 } else { -1.0 };
        for i in 0..8 {
            x[i][2] += s * dt * v[i][2];
        }
        let vs = v.map(|p| p.map(|c| s * c));
        update_element(&mat, &prm, vol0, &st, &mut next, &x, &vs, dt, &mut f);
        std::mem::swap(&mut st, &mut next);
    }
    let t_elem = (cpu_seconds() - c0) * 1e9 / n as f64;
    let c0 = cpu_seconds();
    let mut acc = 0.0;
    for k in 0..n {
        x[0][0] += 1e-20 * k as f64;
        acc += b_matrix(&x).1;
    }
    let t_b = (cpu_seconds() - c0) * 1e9 / n as f64;
    let c0 = cpu_seconds();
    let mut ps = PointState::new(300.0);
    let rho = mat.density;
    for k in 0..n {
        let r = if (k / 1000) % 2 == 0 { 1e5 } else { -1e5 };
        let inp = PointInput {
            d: [-r, 0.3 * r, 0.1 * r, 0.2 * r, 0.0, 0.0],
            spin: [0.0; 3],
            dt,
            rho_old: rho,
            rho_new: rho * (1.0 + 1e-7),
            q: 0.0,
        };
        update_point(&mat, &mut ps, &inp);
    }
    let t_p = (cpu_seconds() - c0) * 1e9 / n as f64;
    println!(
        "kernel (hot cache): update_element {t_elem:.0} ns, b_matrix {t_b:.0} ns, update_point (JC) {t_p:.0} ns, wave_speed included in the element; eps_p {:.2e} {acc:.1e}",
        st.pt.eps_p
    );
}
