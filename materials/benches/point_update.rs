//! Cost of one material-point update (the inner call of every FE element and
//! SPH particle step), elastic and plastic, seed Fe: the plain driver, and
//! the cached driver the FE solvers call (which also returns the sound speed).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use materials::point::{update_point_cached, PointCache};
use materials::{update_point, MaterialLibrary, PointInput, PointState};

fn bench(c: &mut Criterion) {
    let lib = MaterialLibrary::load_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../cases/materials"))
        .unwrap();
    let fe = lib.get("paper.fe").unwrap().clone();
    for (name, rate) in [("elastic", 1e3), ("plastic", 1e7)] {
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
        c.bench_function(&format!("update_point_{name}"), |b| {
            b.iter(|| {
                let mut s = st;
                black_box(update_point(&fe, &mut s, black_box(&inp)))
            })
        });
        // Plain update plus the sound speed, as the solvers needed before.
        c.bench_function(&format!("update_point_and_wave_speed_{name}"), |b| {
            b.iter(|| {
                let mut s = st;
                let o = update_point(&fe, &mut s, black_box(&inp));
                black_box((o, fe.wave_speed(inp.rho_new, s.e_int)))
            })
        });
        // The solvers' call: cache warm (εp and T unchanged on the elastic path).
        let mut cache = PointCache::default();
        c.bench_function(&format!("update_point_cached_{name}"), |b| {
            b.iter(|| {
                let mut s = st;
                black_box(update_point_cached(
                    &fe,
                    &mut s,
                    black_box(&inp),
                    &mut cache,
                ))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
