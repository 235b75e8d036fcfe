//! Recording of the handshake data of every window, and replay of a child
//! sub-domain alone driven by it (MOOSE: the sub-app does not know its
//! parent). Replaying at the recorded resolution is bitwise identical to
//! the coupled run because the child sees exactly the same calls with
//! exactly the same values.

use crate::participant::{Child, CouplingError};
use crate::window::drive_child_window;

/// Handshake data of one window (flat, 3 values per point for vectors).
#[derive(Debug, Clone, PartialEq)]
pub struct WindowRecord {
    pub index: u64,
    pub substeps: u32,
    /// Imposed velocity/temperature at the window start and (trial) end.
    pub v_start: Vec<f64>,
    pub v_end: Vec<f64>,
    pub temp_start: Vec<f64>,
    pub temp_end: Vec<f64>,
    /// Values after the end-of-window correction.
    pub v_final: Vec<f64>,
    pub temp_final: Vec<f64>,
    /// Window-average force of the child on each point, N, and heat, J.
    pub force_mean: Vec<f64>,
    pub heat: Vec<f64>,
    /// Point positions at the window end.
    pub positions: Vec<f64>,
}

/// Everything a child needs to be rerun alone.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub window: f64,
    /// Reference positions of the handshake points.
    pub points: Vec<[f64; 3]>,
    pub initial_velocity: Vec<f64>,
    pub initial_temperature: Vec<f64>,
    pub windows: Vec<WindowRecord>,
}

/// Outcome of a replay.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ReplayReport {
    pub windows: usize,
    /// Windows whose forces, heat or positions differ bitwise from the record.
    pub mismatched: Vec<u64>,
    /// max |F_replay − F_record| / max |F_record| over all windows.
    pub max_force_rel: f64,
}

/// Rerun `child` (built from the same sub-domain spec, not yet blended)
/// through every recorded window and compare with the record bit for bit.
pub fn replay_child<C: Child>(
    child: &mut C,
    blend: &crate::participant::Blend,
    rec: &Recording,
) -> Result<ReplayReport, CouplingError> {
    child.set_blending(blend);
    let pts = child.handshake_points();
    if pts.len() != rec.points.len() {
        return Err(CouplingError::Replay(format!(
            "child has {} handshake points, the record {}",
            pts.len(),
            rec.points.len()
        )));
    }
    child.set_state(&rec.initial_velocity, &rec.initial_temperature);
    let (mut vt, mut tt) = (Vec::new(), Vec::new());
    let mut report = ReplayReport::default();
    let mut fmax: f64 = 0.0;
    let mut dmax: f64 = 0.0;
    for w in &rec.windows {
        let n = drive_child_window(
            child,
            rec.window,
            &w.v_start,
            &w.v_end,
            &w.temp_start,
            &w.temp_end,
            &mut vt,
            &mut tt,
        )?;
        let (g, heat) = child.take_window_sums();
        let force: Vec<f64> = g.iter().map(|gi| gi / rec.window).collect();
        child.set_state(&w.v_final, &w.temp_final);
        let pos: Vec<f64> = child
            .handshake_positions()
            .iter()
            .flat_map(|p| p.iter().copied())
            .collect();
        let same = n == w.substeps
            && bits_eq(&force, &w.force_mean)
            && bits_eq(&heat, &w.heat)
            && bits_eq(&pos, &w.positions);
        if !same {
            report.mismatched.push(w.index);
        }
        for (a, b) in force.iter().zip(&w.force_mean) {
            fmax = fmax.max(b.abs());
            dmax = dmax.max((a - b).abs());
        }
        report.windows += 1;
    }
    report.max_force_rel = if fmax > 0.0 { dmax / fmax } else { dmax };
    Ok(report)
}

fn bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}
