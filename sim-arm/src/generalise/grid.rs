//! The grid of DESIGN §14 and its margins.

use std::fmt::Write as _;

use sdm_service::engine::Mode;
use serde::Serialize;

use super::{GeneraliseRun, Method};
use crate::tasks::TaskId;

/// One cell of the grid: a task recorded at one scale and one rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cell {
    /// The task.
    pub task: TaskId,
    /// The path scale about the goal.
    pub scale: f64,
    /// The fixed recording rate, Hz (`None`: the paper's jittered 6–10 Hz).
    pub rate_hz: Option<f64>,
}

impl Cell {
    /// The cell of a run.
    pub fn of(run: &GeneraliseRun) -> Self {
        Self {
            task: run.task,
            scale: run.scale,
            rate_hz: run.rate_hz,
        }
    }

    /// A name usable in file names, e.g. `x0.2-1000hz-planar-hook`.
    pub fn file_stem(&self) -> String {
        let rate = self
            .rate_hz
            .map_or_else(|| "6-10hz".to_owned(), |hz| format!("{hz}hz"));
        let task = self.task.to_string().replace(':', "-");
        format!("x{}-{rate}-{task}", self.scale)
    }

    /// The rate as printed: `1000 Hz` or `6–10 Hz`.
    pub fn rate_label(&self) -> String {
        self.rate_hz
            .map_or_else(|| "6–10 Hz".to_owned(), |hz| format!("{hz} Hz"))
    }
}

/// The cells of `runs`, in the order met.
pub fn cells(runs: &[GeneraliseRun]) -> Vec<Cell> {
    let mut out: Vec<Cell> = Vec::new();
    for r in runs {
        let c = Cell::of(r);
        if !out.contains(&c) {
            out.push(c);
        }
    }
    out
}

/// The methods of `runs`, in the order met.
pub fn methods(runs: &[GeneraliseRun]) -> Vec<Method> {
    let mut out: Vec<Method> = Vec::new();
    for r in runs {
        if !out.contains(&r.method) {
            out.push(r.method);
        }
    }
    out
}

/// Mean normalised DTW of `method`'s runs in `cell` (`None`: no run).
pub fn cell_mean(runs: &[GeneraliseRun], cell: &Cell, method: Method) -> Option<f64> {
    let v: Vec<f64> = runs
        .iter()
        .filter(|r| r.method == method && Cell::of(r) == *cell)
        .map(|r| r.dtw_norm)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The mean over the cells of `method`'s cell means (each cell weighs the same).
pub fn grid_mean(runs: &[GeneraliseRun], method: Method) -> Option<f64> {
    let means: Vec<f64> = cells(runs)
        .iter()
        .filter_map(|c| cell_mean(runs, c, method))
        .collect();
    (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64)
}

/// The grid's bound on every memory mode's grid mean: at most this fraction of the
/// replay's (DESIGN §14, "better than replaying").
pub const GRID_REPLAY_MARGIN: f64 = 0.9;

/// A margin of DESIGN §14 a memory mode missed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum MarginViolation {
    /// In a cell, the mode's mean normalised DTW is above the replay's.
    AboveReplay {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// Its mean normalised DTW.
        dtw_norm: f64,
        /// The replay's.
        replay: f64,
    },
    /// In a cell, the mode's mean normalised DTW is above the arc-aligned mean's.
    AboveArcMean {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// Its mean normalised DTW.
        dtw_norm: f64,
        /// The arc-aligned mean's.
        arc_mean: f64,
    },
    /// Over the grid, the mode's mean is above [`GRID_REPLAY_MARGIN`] × the replay's.
    GridAboveReplay {
        /// The memory mode.
        mode: Mode,
        /// Its grid mean of normalised DTW.
        dtw_norm: f64,
        /// The bound, [`GRID_REPLAY_MARGIN`] × the replay's grid mean.
        bound: f64,
    },
    /// A run did not reach the held-out take's goal (without a skip or a jump).
    GoalMissed {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// The held-out take.
        held_out: u32,
    },
    /// A run's predictions jumped.
    Jumps {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// The held-out take.
        held_out: u32,
        /// How many jumps.
        jumps: u32,
    },
}

/// The replay and the arc-aligned mean the margins hold a memory to: the start-corrected
/// ones when present (the stronger baselines), else the plain ones.
fn bars(methods: &[Method]) -> (Option<Method>, Option<Method>) {
    let pick = |a: Method, b: Method| {
        if methods.contains(&a) {
            Some(a)
        } else if methods.contains(&b) {
            Some(b)
        } else {
            None
        }
    };
    (
        pick(Method::DecayingReplay, Method::NearestReplay),
        pick(Method::DecayingArcMean, Method::ArcAlignedMean),
    )
}

/// Checks the margins of DESIGN §14 on a grid's runs: in every cell, every memory mode's
/// mean normalised DTW at most the replay's and the arc-aligned mean's (the start-corrected
/// variants, [`Method::DecayingReplay`] and [`Method::DecayingArcMean`], when the runs have
/// them); over the grid, every mode's mean of cell means at most [`GRID_REPLAY_MARGIN`] ×
/// the replay's; every run reaching the goal; no jump. Empty when every margin holds.
pub fn margins(runs: &[GeneraliseRun]) -> Vec<MarginViolation> {
    let all = methods(runs);
    let (replay, arc) = bars(&all);
    let modes: Vec<Mode> = all
        .iter()
        .filter_map(|m| match m {
            Method::Memory(mode) => Some(*mode),
            _ => None,
        })
        .collect();
    let mut out = Vec::new();
    for cell in cells(runs) {
        let bar = |m: Option<Method>| m.and_then(|m| cell_mean(runs, &cell, m));
        let (replay_mean, arc_mean) = (bar(replay), bar(arc));
        for &mode in &modes {
            let Some(dtw_norm) = cell_mean(runs, &cell, Method::Memory(mode)) else {
                continue;
            };
            if let Some(replay) = replay_mean
                && dtw_norm > replay
            {
                out.push(MarginViolation::AboveReplay {
                    cell,
                    mode,
                    dtw_norm,
                    replay,
                });
            }
            if let Some(arc_mean) = arc_mean
                && dtw_norm > arc_mean
            {
                out.push(MarginViolation::AboveArcMean {
                    cell,
                    mode,
                    dtw_norm,
                    arc_mean,
                });
            }
            for r in runs
                .iter()
                .filter(|r| r.method == Method::Memory(mode) && Cell::of(r) == cell)
            {
                if r.reached_end != Some(true) {
                    out.push(MarginViolation::GoalMissed {
                        cell,
                        mode,
                        held_out: r.held_out,
                    });
                }
                if let Some(jumps) = r.jumps
                    && jumps > 0
                {
                    out.push(MarginViolation::Jumps {
                        cell,
                        mode,
                        held_out: r.held_out,
                        jumps,
                    });
                }
            }
        }
    }
    if let Some(replay_grid) = replay.and_then(|m| grid_mean(runs, m)) {
        let bound = GRID_REPLAY_MARGIN * replay_grid;
        for &mode in &modes {
            if let Some(dtw_norm) = grid_mean(runs, Method::Memory(mode))
                && dtw_norm > bound
            {
                out.push(MarginViolation::GridAboveReplay {
                    mode,
                    dtw_norm,
                    bound,
                });
            }
        }
    }
    out
}

/// The grid as a Markdown table: per cell the mean normalised DTW of every method (percent
/// of the held-out take's extent), goals reached and jumps per memory mode, and per memory
/// mode the ratio of its mean to the replay's ([`margins`]' replay); then the grid means
/// (each cell weighing the same) and the goals and jumps over the grid.
pub fn render_grid_markdown(runs: &[GeneraliseRun]) -> String {
    let all = methods(runs);
    let (replay, _) = bars(&all);
    let modes: Vec<Mode> = all
        .iter()
        .filter_map(|m| match m {
            Method::Memory(mode) => Some(*mode),
            _ => None,
        })
        .collect();
    let mut out = String::new();
    let mut head = String::from("| scale | rate | task |");
    let mut rule = String::from("|---|---|---|");
    for m in &all {
        let _ = write!(head, " {} (%) |", m.label());
        rule.push_str("---|");
    }
    for mode in &modes {
        let _ = write!(head, " {} goals | {} jumps |", mode.as_str(), mode.as_str());
        rule.push_str("---|---|");
    }
    if replay.is_some() {
        for mode in &modes {
            let _ = write!(head, " {} / replay |", mode.as_str());
            rule.push_str("---|");
        }
    }
    let _ = writeln!(out, "{head}");
    let _ = writeln!(out, "{rule}");
    let pct = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{:.2}", 100.0 * v));
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
        _ => "–".to_owned(),
    };
    let goals_jumps = |pred: &dyn Fn(&GeneraliseRun) -> bool, mode: Mode| {
        let g: Vec<&GeneraliseRun> = runs
            .iter()
            .filter(|r| r.method == Method::Memory(mode) && pred(r))
            .collect();
        let reached = g.iter().filter(|r| r.reached_end == Some(true)).count();
        let jumps: u32 = g.iter().filter_map(|r| r.jumps).sum();
        format!(" {reached}/{} | {jumps} |", g.len())
    };
    for cell in cells(runs) {
        let mut row = format!(
            "| ×{} | {} | {} |",
            cell.scale,
            cell.rate_label(),
            cell.task
        );
        for &m in &all {
            let _ = write!(row, " {} |", pct(cell_mean(runs, &cell, m)));
        }
        for &mode in &modes {
            row.push_str(&goals_jumps(&|r| Cell::of(r) == cell, mode));
        }
        if let Some(rm) = replay {
            for &mode in &modes {
                let _ = write!(
                    row,
                    " {} |",
                    ratio(
                        cell_mean(runs, &cell, Method::Memory(mode)),
                        cell_mean(runs, &cell, rm)
                    )
                );
            }
        }
        let _ = writeln!(out, "{row}");
    }
    let mut row = String::from("| **grid** | | **mean** |");
    for &m in &all {
        let _ = write!(row, " **{}** |", pct(grid_mean(runs, m)));
    }
    for &mode in &modes {
        row.push_str(&goals_jumps(&|_| true, mode));
    }
    if let Some(rm) = replay {
        for &mode in &modes {
            let _ = write!(
                row,
                " **{}** |",
                ratio(grid_mean(runs, Method::Memory(mode)), grid_mean(runs, rm))
            );
        }
    }
    let _ = writeln!(out, "{row}");
    out
}

/// The grid as CSV, one line per cell and method: `scale,rate_hz,task,method,runs,
/// dtw_norm_mean,dtw_mean_deg,extent_mean_deg,reached,jumps` (rate empty for the paper's
/// jittered rate; reached and jumps empty for a baseline).
pub fn render_grid_csv(runs: &[GeneraliseRun]) -> String {
    let mut out = String::from(
        "scale,rate_hz,task,method,runs,dtw_norm_mean,dtw_mean_deg,extent_mean_deg,reached,jumps\n",
    );
    for cell in cells(runs) {
        for m in methods(runs) {
            let g: Vec<&GeneraliseRun> = runs
                .iter()
                .filter(|r| r.method == m && Cell::of(r) == cell)
                .collect();
            if g.is_empty() {
                continue;
            }
            let n = g.len() as f64;
            let mean = |f: fn(&GeneraliseRun) -> f64| g.iter().map(|r| f(r)).sum::<f64>() / n;
            let reached: Option<usize> = g.iter().map(|r| r.reached_end.map(usize::from)).sum();
            let jumps: Option<u32> = g.iter().map(|r| r.jumps).sum();
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{}",
                cell.scale,
                cell.rate_hz.map(|v| v.to_string()).unwrap_or_default(),
                cell.task,
                m.label(),
                g.len(),
                mean(|r| r.dtw_norm),
                mean(|r| r.dtw_deg),
                mean(|r| r.extent_deg),
                reached.map(|v| v.to_string()).unwrap_or_default(),
                jumps.map(|v| v.to_string()).unwrap_or_default(),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        task: TaskId,
        scale: f64,
        method: Method,
        held_out: u32,
        dtw_norm: f64,
    ) -> GeneraliseRun {
        let memory = matches!(method, Method::Memory(_));
        GeneraliseRun {
            task,
            scale,
            rate_hz: Some(100.0),
            method,
            held_out,
            dtw_deg: dtw_norm * 10.0,
            extent_deg: 10.0,
            dtw_norm,
            final_err_deg: 0.0,
            reached_end: memory.then_some(true),
            jumps: memory.then_some(0),
            skipped: memory.then_some(0),
            errors: memory.then_some(0),
        }
    }

    /// Two cells, two held-out takes each: replay 0.10, arc mean 0.12 in both.
    fn grid(memory: [f64; 2]) -> Vec<GeneraliseRun> {
        let mut out = Vec::new();
        for (scale, m) in [(0.2, memory[0]), (1.0, memory[1])] {
            for h in 1..=2 {
                out.push(run(TaskId::C, scale, Method::Memory(Mode::SumCode), h, m));
                out.push(run(TaskId::C, scale, Method::DecayingReplay, h, 0.10));
                out.push(run(TaskId::C, scale, Method::DecayingArcMean, h, 0.12));
                // The plain replay is weaker; the margins hold a memory to the decaying one.
                out.push(run(TaskId::C, scale, Method::NearestReplay, h, 0.30));
            }
        }
        out
    }

    #[test]
    fn margins_hold_when_every_cell_beats_both_bars_and_the_grid_beats_replay_by_ten_percent() {
        assert!(margins(&grid([0.08, 0.09])).is_empty());
    }

    #[test]
    fn margins_flag_a_cell_above_replay_and_a_grid_above_nine_tenths_of_it() {
        // Cell ×1 at 0.11: above replay (0.10), not above the arc mean (0.12); the grid
        // mean 0.095 is above 0.9 × 0.10.
        let v = margins(&grid([0.08, 0.11]));
        assert_eq!(v.len(), 2, "{v:?}");
        assert!(matches!(
            v[0],
            MarginViolation::AboveReplay { cell, mode: Mode::SumCode, .. } if cell.scale == 1.0
        ));
        assert!(matches!(
            v[1],
            MarginViolation::GridAboveReplay {
                mode: Mode::SumCode,
                ..
            }
        ));
        // At 0.13 the arc mean is beaten too.
        let v = margins(&grid([0.08, 0.13]));
        assert!(
            v.iter()
                .any(|x| matches!(x, MarginViolation::AboveArcMean { .. }))
        );
    }

    #[test]
    fn margins_flag_missed_goals_and_jumps() {
        let mut runs = grid([0.05, 0.05]);
        runs[0].reached_end = Some(false);
        runs[0].jumps = Some(2);
        let v = margins(&runs);
        assert_eq!(v.len(), 2, "{v:?}");
        assert!(matches!(
            v[0],
            MarginViolation::GoalMissed { held_out: 1, .. }
        ));
        assert!(matches!(v[1], MarginViolation::Jumps { jumps: 2, .. }));
    }

    #[test]
    fn the_grid_table_has_a_row_per_cell_and_a_grid_line() {
        let runs = grid([0.08, 0.09]);
        let md = render_grid_markdown(&runs);
        assert_eq!(md.lines().count(), 2 + 2 + 1, "{md}");
        assert!(md.contains("| ×0.2 | 100 Hz | C | 8.00 |"), "{md}");
        assert!(md.contains("| 2/2 | 0 | 0.80 |"), "{md}");
        let csv = render_grid_csv(&runs);
        assert_eq!(csv.lines().count(), 1 + 2 * 4, "{csv}");
        assert!((grid_mean(&runs, Method::Memory(Mode::SumCode)).unwrap() - 0.085).abs() < 1e-12);
    }
}
