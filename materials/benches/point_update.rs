//! Cost of one material-point update (the inner call of every FE element and
//! SPH particle step), elastic and plastic, seed Fe.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use materials::{update_point, MaterialLibrary, PointInput, PointState};

fn bench(c: &mut Criterion) {
    let lib = MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap();
    let fe = lib.get("paper.fe").unwrap().clone();
    for (name, rate) in [("elastic", 1e3), ("plastic", 1e7)] {
        c.bench_function(&format!("update_point_{name}"), |b| {
            let mut st = PointState::new(500.0);
            st.eps_p = 0.1;
            let inp = PointInput {
                d: [-rate, 0.5 * rate, 0.5 * rate, 0.1 * rate, 0.0, 0.0],
                spin: [0.0, 0.0, 0.0],
                dt: 1e-10,
                rho_old: fe.density,
                rho_new: fe.density,
                q: 0.0,
            };
            b.iter(|| {
                let mut s = st;
                black_box(update_point(&fe, &mut s, black_box(&inp)))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
