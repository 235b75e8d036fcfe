//! A benchmark scene: a 3D elastic-plastic block hitting a rigid wall.

use crate::contact::Wall;
use crate::model::{Params, SphModel};
use crate::scene::SceneBuilder;
use materials::{Elastic, Eos, Material, Strength};
use std::collections::BTreeMap;

/// A steel-like JC-free elastic material (self-contained: no library files needed).
pub fn bench_material() -> Material {
    let elastic = Elastic::from_e_nu(200e9, 0.3);
    Material {
        name: "bench.steel".into(),
        density: 7850.0,
        elastic,
        strength: Strength::Elastic,
        damage: None,
        eos: Eos::Linear {
            rho0: 7850.0,
            bulk: elastic.bulk,
        },
        pressure_cutoff: f64::NEG_INFINITY,
        specific_heat: 452.0,
        taylor_quinney: 0.9,
        conductivity: None,
        description: "benchmark elastic steel".into(),
        sources: BTreeMap::new(),
    }
}

/// A cube of about `n_particles` particles (h = 1.2 Δx, ≈ 55 neighbours
/// inside) at 200 m/s just above a rigid wall.
pub fn bench_model(n_particles: usize) -> SphModel {
    let n_side = (n_particles as f64).cbrt().round().max(2.0) as usize;
    let dx = 1e-6;
    let mut b = SceneBuilder::new(Params::default());
    b.h_factor = 1.2;
    let m = b.add_material(bench_material());
    let l = n_side as f64 * dx;
    b.add_lattice_body(
        |_| true,
        [0.0, 0.0, 0.01 * dx],
        [l, l, l + 0.01 * dx],
        dx,
        m,
        [0.0, 0.0, -200.0],
        300.0,
        0,
    );
    b.add_surface(Box::new(Wall::floor(0.0, 1e13, 0.3)));
    b.build().expect("bench model")
}

/// A memory figure of this process from /proc/self/status ("VmRSS" now,
/// "VmHWM" the peak), bytes; 0 where there is no /proc.
pub fn proc_status_bytes(key: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.strip_prefix(key).is_some_and(|r| r.starts_with(':')))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}

/// Reset this process's peak resident size (VmHWM) to its current one
/// (Linux: `5` to /proc/self/clear_refs); false where that is not possible.
pub fn reset_peak_memory() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

#[cfg(test)]
mod proc_status_tests {
    #[test]
    fn resident_and_peak_memory_are_read() {
        let (now, peak) = (
            super::proc_status_bytes("VmRSS"),
            super::proc_status_bytes("VmHWM"),
        );
        println!("VmRSS {now} B, VmHWM {peak} B (tol: 0 < now <= peak)");
        assert!(now > 0 && peak >= now);
        assert_eq!(super::proc_status_bytes("VmRS"), 0);
    }
}
