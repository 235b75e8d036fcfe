//! PNG plots (plotters, bitmap backend). Text uses DejaVu Sans from the
//! system (`install.sh` installs fonts-dejavu-core); without it the plot is
//! drawn without labels rather than failing the run.

use crate::converge::Study;
use plotters::prelude::*;
use std::path::Path;
use std::sync::OnceLock;

const FONT_PATHS: [&str; 2] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
];

/// Register a system font once; false when none is available.
fn font_ready() -> bool {
    static READY: OnceLock<bool> = OnceLock::new();
    *READY.get_or_init(|| {
        for p in FONT_PATHS {
            if let Ok(bytes) = std::fs::read(p) {
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

/// Relative error (vs the extrapolated value) against wall time, log–log, one line per metric.
pub fn error_vs_cost(study: &Study, path: &Path) -> Result<(), String> {
    let labels = font_ready();
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (name, m) in &study.metrics {
        let pts: Vec<(f64, f64)> = study
            .levels
            .iter()
            .zip(&m.error_rel)
            .filter_map(|(l, e)| {
                e.filter(|e| *e > 0.0 && l.wall_s > 0.0)
                    .map(|e| (l.wall_s, e))
            })
            .collect();
        if pts.len() >= 2 {
            series.push((name.clone(), pts));
        }
    }
    let all: Vec<(f64, f64)> = series.iter().flat_map(|s| s.1.iter().copied()).collect();
    let (x0, x1, y0, y1) = if all.is_empty() {
        (1e-3, 1.0, 1e-6, 1.0)
    } else {
        let f = |a: f64, b: f64| (a.min(b), a.max(b));
        let (x0, x1) = all.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), p| {
            (lo.min(p.0), hi.max(p.0))
        });
        let (y0, y1) = all.iter().fold((f64::INFINITY, 0.0_f64), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
        let (x0, x1) = f(x0 / 1.5, x1 * 1.5);
        (x0, x1, y0 / 2.0, y1 * 2.0)
    };
    let root = BitMapBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(20)
        .x_label_area_size(if labels { 45 } else { 10 })
        .y_label_area_size(if labels { 70 } else { 10 });
    if labels {
        builder.caption(format!("{}: error vs cost", study.case), ("sans-serif", 22));
    }
    let mut chart = builder
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(|e| e.to_string())?;
    if labels {
        chart
            .configure_mesh()
            .x_desc("wall time, s")
            .y_desc("|value − extrapolated| / extrapolated")
            .draw()
            .map_err(|e| e.to_string())?;
    }
    for (i, (name, pts)) in series.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let s = chart
            .draw_series(LineSeries::new(pts.clone(), color.stroke_width(2)))
            .map_err(|e| e.to_string())?;
        if labels {
            s.label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, color.filled())))
            .map_err(|e| e.to_string())?;
    }
    if labels && !series.is_empty() {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| e.to_string())?;
    }
    root.present().map_err(|e| e.to_string())
}
