//! PNG plots of a closed-loop run: the six joints along the demonstration (demonstrated vs
//! followed) and the tool centre point's path in the x–y and x–z planes.
//!
//! Text is drawn with an embedded subset of DejaVu Sans (ASCII, °, µ, ±, ·, ×, Δ, α, –, —,
//! …; see `assets/README.md`), so no system font libraries are needed. Colours: the
//! demonstration in blue, the followed states in red, the start in green; a legend sits in
//! the summary panel.

use std::path::Path;
use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::arm::ArmModel;
use crate::eval::{RunReport, nearest_on_path};
use crate::trajectory::Trajectory;

/// DejaVu Sans, subset (see `assets/README.md` and `assets/DejaVuSans-LICENSE.txt`).
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans-subset.ttf");
/// The family name the plots use.
const FAMILY: &str = "sans-serif";

const DEMO: RGBColor = RGBColor(31, 119, 180);
const FOLLOWED: RGBColor = RGBColor(214, 39, 40);
const START: RGBColor = RGBColor(44, 160, 44);

/// A plot could not be drawn or written.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("plot: {0}")]
pub struct PlotError(pub String);

fn err(e: impl std::fmt::Display) -> PlotError {
    PlotError(e.to_string())
}

/// Registers the embedded font with plotters (once per process).
pub fn register_fonts() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(PlotError("the embedded font could not be loaded".into()))
    }
}

/// Size of the PNG written by [`plot_run`], pixels.
pub const PLOT_SIZE: (u32, u32) = (1500, 1150);

/// Axis range with a margin, at least `min_span` wide.
fn range(values: impl Iterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = (hi - lo).max(min_span);
    let mid = 0.5 * (lo + hi);
    (mid - 0.55 * span, mid + 0.55 * span)
}

/// Writes the plot of one run to `path` (PNG, [`PLOT_SIZE`]).
///
/// Top: one panel per joint, degrees over the position along the demonstration (sample
/// index; a followed state is placed at its nearest point on the demonstrated joint path).
/// Bottom: the tool centre point in the x–y and x–z planes (metres), and a summary with the
/// legend.
pub fn plot_run(
    path: &Path,
    arm: &ArmModel,
    demo: &Trajectory,
    report: &RunReport,
    title: &str,
) -> Result<(), PlotError> {
    register_fonts()?;
    let root = BitMapBackend::new(path, PLOT_SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (head, body) = root.split_vertically(44);
    head.draw(&Text::new(
        title.to_owned(),
        (16, 10),
        (FAMILY, 24).into_font().color(&BLACK),
    ))
    .map_err(err)?;
    let (top, bottom) = body.split_vertically(640);
    let joint_panels = top.split_evenly((2, arm.dof().div_ceil(2).max(3)));
    let progress: Vec<f64> = report
        .followed
        .iter()
        .map(|q| nearest_on_path(demo, q).map_or(f64::NAN, |p| p.progress))
        .collect();
    let n = demo.samples.len().max(2) as f64 - 1.0;
    for (j, panel) in joint_panels.iter().enumerate().take(arm.dof()) {
        let demo_pts: Vec<(f64, f64)> = demo
            .samples
            .iter()
            .enumerate()
            .map(|(k, s)| (k as f64, s.joints_deg[j]))
            .collect();
        let followed_pts: Vec<(f64, f64)> = progress
            .iter()
            .zip(&report.followed)
            .filter(|(x, _)| x.is_finite())
            .map(|(&x, q)| (x, q[j]))
            .collect();
        let (y0, y1) = range(demo_pts.iter().chain(&followed_pts).map(|&(_, y)| y), 4.0);
        let name = arm.joints().get(j).map_or("", |jt| jt.name.as_str());
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("j{} {name} [°]", j + 1), (FAMILY, 18))
            .margin(8)
            .x_label_area_size(34)
            .y_label_area_size(52)
            .build_cartesian_2d(-0.5..n + 0.5, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("demonstrated sample")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .light_line_style(RGBColor(238, 238, 238))
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .draw()
            .map_err(err)?;
        draw_paths(&mut chart, &demo_pts, &followed_pts)?;
    }

    let panels = bottom.split_evenly((1, 3));
    let demo_xyz: Vec<[f64; 3]> = demo.samples.iter().map(|s| s.pose.xyz_m).collect();
    for (panel, (b, label)) in panels.iter().zip([(1usize, "y"), (2usize, "z")]) {
        let proj = |p: &[f64; 3]| (p[0], p[b]);
        let demo_pts: Vec<(f64, f64)> = demo_xyz.iter().map(proj).collect();
        let followed_pts: Vec<(f64, f64)> = report
            .followed_tcp_m
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .map(proj)
            .collect();
        let all = || demo_pts.iter().chain(&followed_pts);
        let (x0, x1) = range(all().map(|p| p.0), 0.1);
        let (y0, y1) = range(all().map(|p| p.1), 0.1);
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("tool centre point, x–{label} [m]"), (FAMILY, 18))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(56)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc(format!("{label} [m]"))
            .x_label_formatter(&|x| format!("{x:.2}"))
            .y_label_formatter(&|y| format!("{y:.2}"))
            .light_line_style(RGBColor(238, 238, 238))
            .label_style((FAMILY, 13))
            .axis_desc_style((FAMILY, 14))
            .draw()
            .map_err(err)?;
        draw_paths(&mut chart, &demo_pts, &followed_pts)?;
    }
    if let Some(panel) = panels.get(2) {
        draw_summary(panel, report)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// The demonstrated path (line and dots), the followed one (line and crosses) and the start.
fn draw_paths<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    demo_pts: &[(f64, f64)],
    followed_pts: &[(f64, f64)],
) -> Result<(), PlotError> {
    chart
        .draw_series(LineSeries::new(
            demo_pts.iter().copied(),
            DEMO.stroke_width(2),
        ))
        .map_err(err)?;
    chart
        .draw_series(demo_pts.iter().map(|&p| Circle::new(p, 2, DEMO.filled())))
        .map_err(err)?;
    chart
        .draw_series(LineSeries::new(
            followed_pts.iter().copied(),
            FOLLOWED.stroke_width(1),
        ))
        .map_err(err)?;
    chart
        .draw_series(
            followed_pts
                .iter()
                .map(|&p| Cross::new(p, 4, FOLLOWED.stroke_width(2))),
        )
        .map_err(err)?;
    if let Some(&p) = followed_pts.first() {
        chart
            .draw_series(std::iter::once(TriangleMarker::new(p, 7, START.filled())))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_summary<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    r: &RunReport,
) -> Result<(), PlotError> {
    let style = (FAMILY, 17).into_font().color(&BLACK);
    let legend = [
        (DEMO, "demonstration (samples)"),
        (FOLLOWED, "followed (predicted states)"),
        (START, "start"),
    ];
    let mut y = 24;
    for (colour, text) in legend {
        area.draw(&Rectangle::new(
            [(20, y + 4), (50, y + 12)],
            colour.filled(),
        ))
        .map_err(err)?;
        area.draw(&Text::new(text.to_owned(), (60, y), style.clone()))
            .map_err(err)?;
        y += 26;
    }
    y += 10;
    let t = &r.tracking;
    let m = &r.table1;
    let pct = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.0} %"));
    let lines = [
        format!(
            "{} predictions, {} errors, end {}",
            r.steps,
            r.errors,
            if r.reached_end {
                "reached"
            } else {
                "NOT reached"
            }
        ),
        format!(
            "start near sample {}, reached sample {} of {}",
            r.start_index,
            r.progress_index,
            r.demo_samples.saturating_sub(1)
        ),
        format!(
            "skipped {} samples (largest jump {}), {} fallbacks",
            r.skipped, r.max_advance, r.fallbacks
        ),
        format!(
            "off the path: mean {:.2}°, max {:.2}°",
            t.mean_path_err_deg, t.max_path_err_deg
        ),
        format!(
            "   TCP: mean {:.1} mm, max {:.1} mm",
            t.mean_path_tcp_err_mm, t.max_path_tcp_err_mm
        ),
        format!(
            "to nearest sample: mean {:.2}°, max {:.2}°",
            t.mean_joint_err_deg, t.max_joint_err_deg
        ),
        format!(
            "Table I ({} predictions): closest {:.2}, 2nd {:.2} ({})",
            m.predictions,
            m.dist_closest,
            m.dist_second,
            pct(m.inc_pct)
        ),
        format!(
            "   average {:.2} ({}), {:.1} µs per prediction",
            m.avg_dist,
            pct(m.avg_inc_pct),
            m.predict_us
        ),
    ];
    for line in lines {
        area.draw(&Text::new(line, (20, y), style.clone()))
            .map_err(err)?;
        y += 26;
    }
    Ok(())
}
