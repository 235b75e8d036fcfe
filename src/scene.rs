//! From a case to a runnable model: meshes, bodies, boundaries, metrics and
//! the model plan that `splat check` prints.

use crate::case::{Case, CaseError, Geometry, Kind, LoadedCase};
use crate::run::BuiltScene;
use std::process::ExitCode;

/// Cells of a graded 1D line: uniform `fine` over `extent`, then growing by `growth`.
pub fn graded_count(length: f64, fine: f64, extent: f64, growth: f64) -> usize {
    let mut n = (extent.min(length) / fine).ceil() as usize;
    let (mut x, mut h) = (extent.min(length), fine);
    while x < length * (1.0 - 1e-9) {
        h *= growth;
        x += h;
        n += 1;
    }
    n.max(1)
}

/// Element count estimate used before meshing (memory check, plan).
pub fn estimate_elements(case: &Case) -> usize {
    let pi = std::f64::consts::PI;
    match case.kind {
        Kind::Impact => {
            let (Some(p), Some(s)) = (&case.particle, &case.substrate) else {
                return 0;
            };
            let n = p.elements_across as f64;
            let nr = graded_count(s.half_width.0, s.fine_size.0, s.fine_extent.0, s.growth);
            let nz = graded_count(s.depth.0, s.fine_size.0, s.fine_extent.0, s.growth);
            let (part, sub) = match case.geometry {
                Geometry::Axisymmetric => (pi * n * n / 8.0, (nr * nz) as f64),
                Geometry::Quarter => (pi * n * n * n / 24.0, (nr * nr * nz) as f64),
                Geometry::Half => (pi * n * n * n / 12.0, (2 * nr * nr * nz) as f64),
                Geometry::Full => (pi * n * n * n / 6.0, (4 * nr * nr * nz) as f64),
            };
            let particles = if case.second_particle.is_some() {
                2.0
            } else {
                1.0
            };
            (part * particles + sub) as usize
        }
        Kind::Taylor => {
            let Some(b) = &case.bar else { return 0 };
            let (nr, na) = (b.elements_radial, b.elements_axial);
            match case.geometry {
                Geometry::Axisymmetric => nr * na,
                Geometry::Quarter => 3 * nr * nr * na,
                Geometry::Half => 6 * nr * nr * na,
                Geometry::Full => 12 * nr * nr * na,
            }
        }
        Kind::PlateImpact => {
            case.flyer.as_ref().map_or(0, |f| f.elements)
                + case.target.as_ref().map_or(0, |t| t.elements)
        }
        Kind::ElasticWave => case.column.as_ref().map_or(0, |c| c.elements),
    }
}

pub fn build(lc: &LoadedCase) -> Result<BuiltScene, CaseError> {
    Err(CaseError::new(
        lc.file(),
        "kind",
        "scene building is not wired yet",
    ))
}

pub fn bench(_elements: usize, _steps: u64, _threads: &[usize]) -> ExitCode {
    eprintln!("bench is not wired yet");
    ExitCode::from(1)
}
