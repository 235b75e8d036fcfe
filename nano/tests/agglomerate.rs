//! Agglomerate generator: porosity, primary size, determinism, LAMMPS export.

use nano::{Agglomerate, AgglomerateSpec, Shape};

#[test]
fn porosity_and_mean_size_hit_targets() {
    for (porosity, seed) in [(0.4, 1u64), (0.5, 7), (0.35, 3)] {
        let spec = AgglomerateSpec {
            porosity,
            seed,
            ..AgglomerateSpec::default()
        };
        let a = Agglomerate::generate(&spec).unwrap();
        let measured = a.measured_porosity(120);
        let mean = a.mean_diameter();
        println!(
            "porosity target {porosity}: {} primaries, measured {measured:.4} (tol ±0.01), nominal {:.4}, max overlap {:.1e} after {} iterations; mean d {:.4e} vs {:.4e} ({:.2} %, tol 2 %)",
            a.len(),
            a.nominal_porosity(),
            a.max_overlap,
            a.iterations,
            mean,
            spec.primary_mean_diameter,
            100.0 * (mean - spec.primary_mean_diameter).abs() / spec.primary_mean_diameter
        );
        assert!((measured - porosity).abs() < 0.01);
        assert!((mean - spec.primary_mean_diameter).abs() / spec.primary_mean_diameter < 0.02);
        // Every primary inside the envelope.
        if let Shape::Sphere { centre, diameter } = spec.shape {
            for (c, d) in a.centres.iter().zip(&a.diameters) {
                let l = ((c[0] - centre[0]).powi(2)
                    + (c[1] - centre[1]).powi(2)
                    + (c[2] - centre[2]).powi(2))
                .sqrt();
                assert!(l + 0.5 * d <= 0.5 * diameter * (1.0 + 1e-9));
            }
        }
    }
}

#[test]
fn same_seed_same_cluster_bitwise() {
    let spec = AgglomerateSpec::default();
    let a = Agglomerate::generate(&spec).unwrap();
    let b = Agglomerate::generate(&spec).unwrap();
    let same = a
        .centres
        .iter()
        .zip(&b.centres)
        .all(|(p, q)| (0..3).all(|k| p[k].to_bits() == q[k].to_bits()))
        && a.diameters
            .iter()
            .zip(&b.diameters)
            .all(|(p, q)| p.to_bits() == q.to_bits());
    println!(
        "same seed: {} primaries, bitwise identical = {same}",
        a.len()
    );
    assert!(same && a.len() == b.len());
    let c = Agglomerate::generate(&AgglomerateSpec { seed: 2, ..spec }).unwrap();
    assert!(c.centres != a.centres);
}

#[test]
fn box_bed_and_lammps_export() {
    let spec = AgglomerateSpec {
        shape: Shape::Box {
            lo: [-15e-6, -15e-6, -8e-6],
            hi: [15e-6, 15e-6, 0.0],
        },
        porosity: 0.45,
        seed: 11,
        ..AgglomerateSpec::default()
    };
    let a = Agglomerate::generate(&spec).unwrap();
    let measured = a.measured_porosity(100);
    println!(
        "box bed: {} primaries, porosity {measured:.4} (target 0.45, tol ±0.01)",
        a.len()
    );
    assert!((measured - 0.45).abs() < 0.01);
    let path = std::env::temp_dir().join("nano_bed_test.data");
    a.export_lammps_data(&path, 2780.0).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let atoms: Vec<&str> = text
        .lines()
        .skip_while(|l| !l.starts_with("Atoms"))
        .skip(2)
        .collect();
    assert!(text.contains(&format!("{} atoms", a.len())));
    assert_eq!(atoms.len(), a.len());
    let first: Vec<f64> = atoms[0]
        .split_whitespace()
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(first.len(), 7);
    assert!((first[2] - a.diameters[0]).abs() < 1e-8 * a.diameters[0]);
}
