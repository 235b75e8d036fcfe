//! primaries.data: an SPH run's primaries as a LAMMPS `atom_style sphere`
//! data file (`units si`), so LAMMPS `pair granular` can run on the same
//! geometry (validation/splatval/lammps_granular.py reads it).
//!
//! One atom per primary, type = body + 1 (1 the agglomerate, 2 a bed),
//! `id type diameter density x y z`, then `Velocities`. A primary held by one
//! particle (the DEM limit) keeps that particle's contact radius (after the
//! builder's overlap relaxation) and its mass: the density column is
//! m / (π/6 d³). A resolved primary is its particles' centre of mass, total
//! mass and total volume (d from V = π/6 d³). The contact-law and material
//! constants are in summary.json's plan (`contact_*`, `material_*`, `surface_*`).

use nano::ParticleFields;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::path::Path;

struct Primary {
    body: u32,
    count: usize,
    mass: f64,
    volume: f64,
    radius: f64,
    mx: [f64; 3],
    mv: [f64; 3],
}

/// The data file's text.
pub fn render(case: &str, p: &ParticleFields) -> String {
    let mut prims: BTreeMap<(u32, u32), Primary> = BTreeMap::new();
    for i in 0..p.positions.len() {
        let e = prims.entry((p.body[i], p.primary[i])).or_insert(Primary {
            body: p.body[i],
            count: 0,
            mass: 0.0,
            volume: 0.0,
            radius: p.radius[i],
            mx: [0.0; 3],
            mv: [0.0; 3],
        });
        let m = p.mass[i];
        e.count += 1;
        e.mass += m;
        e.volume += p.volume[i];
        for k in 0..3 {
            e.mx[k] += m * p.positions[i][k];
            e.mv[k] += m * p.velocity[i][k];
        }
    }
    let mut rows = Vec::with_capacity(prims.len());
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    let mut dmax = 0.0_f64;
    let mut types = 1;
    for q in prims.values() {
        let d = if q.count == 1 {
            2.0 * q.radius
        } else {
            (6.0 * q.volume / std::f64::consts::PI).cbrt()
        };
        let rho = q.mass / (std::f64::consts::PI / 6.0 * d * d * d);
        let x = [q.mx[0] / q.mass, q.mx[1] / q.mass, q.mx[2] / q.mass];
        let v = [q.mv[0] / q.mass, q.mv[1] / q.mass, q.mv[2] / q.mass];
        for k in 0..3 {
            lo[k] = lo[k].min(x[k] - 0.5 * d);
            hi[k] = hi[k].max(x[k] + 0.5 * d);
        }
        dmax = dmax.max(d);
        types = types.max(q.body + 1);
        rows.push((q.body + 1, d, rho, x, v));
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "LAMMPS data file from splat case {case}: primaries at t = 0, units si\n"
    );
    let _ = writeln!(s, "{} atoms\n{types} atom types\n", rows.len());
    for (k, a) in ["x", "y", "z"].iter().enumerate() {
        let _ = writeln!(s, "{:.12e} {:.12e} {a}lo {a}hi", lo[k] - dmax, hi[k] + dmax);
    }
    s.push_str("\nAtoms # sphere\n\n");
    for (i, (t, d, rho, x, _)) in rows.iter().enumerate() {
        let _ = writeln!(
            s,
            "{} {t} {d:.12e} {rho:.12e} {:.12e} {:.12e} {:.12e}",
            i + 1,
            x[0],
            x[1],
            x[2]
        );
    }
    s.push_str("\nVelocities\n\n");
    for (i, (.., v)) in rows.iter().enumerate() {
        let _ = writeln!(
            s,
            "{} {:.12e} {:.12e} {:.12e} 0 0 0",
            i + 1,
            v[0],
            v[1],
            v[2]
        );
    }
    s
}

/// Write `dir/primaries.data`.
pub fn write(dir: &Path, case: &str, p: &ParticleFields) -> std::io::Result<()> {
    super::write_atomic(&dir.join("primaries.data"), render(case, p).as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fields() -> ParticleFields {
        // Body 0: one single-particle primary (radius 1 µm, 2 µm centre z).
        // Body 1: one primary of 8 particles on a cube of side 1 µm around (5, 0, 0) µm.
        let mut f = ParticleFields {
            dim: 3,
            ..Default::default()
        };
        let mut push =
            |x: [f64; 3], v: [f64; 3], m: f64, vol: f64, r: f64, body: u32, prim: u32| {
                f.positions.push(x);
                f.velocity.push(v);
                f.mass.push(m);
                f.volume.push(vol);
                f.radius.push(r);
                f.body.push(body);
                f.primary.push(prim);
            };
        push(
            [0.0, 0.0, 2e-6],
            [0.0, 0.0, -500.0],
            3e-14,
            4e-18,
            1e-6,
            0,
            0,
        );
        for k in 0..8 {
            let s = |b: usize| if k >> b & 1 == 1 { 0.5e-6 } else { -0.5e-6 };
            push(
                [5e-6 + s(0), s(1), s(2)],
                [1.0, 0.0, 0.0],
                1e-15,
                0.5e-18,
                0.5e-6,
                1,
                0,
            );
        }
        f
    }

    #[test]
    fn one_atom_per_primary_keeps_mass_radius_and_centre() {
        let text = render("t", &fields());
        let atoms: Vec<Vec<f64>> = text
            .split("Atoms # sphere")
            .nth(1)
            .unwrap()
            .split("Velocities")
            .next()
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert!(text.contains("2 atoms") && text.contains("2 atom types"));
        let pi6 = std::f64::consts::PI / 6.0;
        // Single particle: d = 2 a, density gives back its mass.
        let (d, rho) = (atoms[0][2], atoms[0][3]);
        let m = rho * pi6 * d * d * d;
        println!("single: d {d:e} (want 2e-6), mass {m:e} (want 3e-14)");
        assert_eq!(atoms[0][1], 1.0);
        assert!((d - 2e-6).abs() < 1e-18 && (m / 3e-14 - 1.0).abs() < 1e-12);
        assert_eq!(&atoms[0][4..7], &[0.0, 0.0, 2e-6]);
        // Resolved: total volume 4e-18 m³ -> d = (6V/π)^(1/3); centre of mass (5, 0, 0) µm.
        let (d, rho) = (atoms[1][2], atoms[1][3]);
        let want_d = (6.0 * 4e-18 / std::f64::consts::PI).cbrt();
        let m = rho * pi6 * d * d * d;
        println!(
            "resolved: d {d:e} (want {want_d:e}), mass {m:e} (want 8e-15), x {:?}",
            &atoms[1][4..7]
        );
        assert_eq!(atoms[1][1], 2.0);
        assert!((d / want_d - 1.0).abs() < 1e-11 && (m / 8e-15 - 1.0).abs() < 1e-11);
        assert!((atoms[1][4] - 5e-6).abs() < 1e-18 && atoms[1][5].abs() < 1e-18);
        let vel: Vec<Vec<f64>> = text
            .split("Velocities")
            .nth(1)
            .unwrap()
            .lines()
            .filter(|l| !l.trim().is_empty())
            .map(|l| l.split_whitespace().map(|v| v.parse().unwrap()).collect())
            .collect();
        assert_eq!(vel[0], vec![1.0, 0.0, 0.0, -500.0, 0.0, 0.0, 0.0]);
        assert_eq!(vel[1], vec![2.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
