//! The summary tables: per task and method over the held-out runs, as Markdown and CSV.

use std::fmt::Write as _;

use serde::Serialize;

use super::{GeneraliseRun, Method};
use crate::tasks::TaskId;

/// The summary of one task (or "all") and method over its held-out runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneraliseSummary {
    /// The task, or `None` for all tasks together.
    pub task: Option<TaskId>,
    /// How.
    pub method: Method,
    /// Held-out demonstrations.
    pub runs: usize,
    /// Mean DTW per point, degrees.
    pub dtw_mean_deg: f64,
    /// Largest DTW per point, degrees.
    pub dtw_max_deg: f64,
    /// Mean normalised DTW (DTW per point / extent of the held-out take).
    pub dtw_norm_mean: f64,
    /// Largest normalised DTW.
    pub dtw_norm_max: f64,
    /// Mean final error, degrees.
    pub final_mean_deg: f64,
    /// Largest final error, degrees.
    pub final_max_deg: f64,
    /// Closed loop: runs that reached the end without a skip or a jump.
    pub reached: Option<usize>,
    /// Closed loop: jumps over all runs.
    pub jumps: Option<u32>,
    /// Closed loop: skipped samples over all runs.
    pub skipped: Option<u32>,
    /// Closed loop: errors over all runs.
    pub errors: Option<u32>,
}

/// One summary per task and method in the order met, then one per method over all tasks
/// (when there is more than one task).
pub fn summarise(runs: &[GeneraliseRun]) -> Vec<GeneraliseSummary> {
    let mut tasks: Vec<TaskId> = Vec::new();
    let mut methods: Vec<Method> = Vec::new();
    for r in runs {
        if !tasks.contains(&r.task) {
            tasks.push(r.task);
        }
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
    }
    let mut out = Vec::new();
    let mut groups: Vec<Option<TaskId>> = tasks.iter().copied().map(Some).collect();
    if tasks.len() > 1 {
        groups.push(None);
    }
    for task in groups {
        for &method in &methods {
            let g: Vec<&GeneraliseRun> = runs
                .iter()
                .filter(|r| r.method == method && task.is_none_or(|t| r.task == t))
                .collect();
            if g.is_empty() {
                continue;
            }
            let n = g.len() as f64;
            let sum_opt = |f: fn(&GeneraliseRun) -> Option<u32>| -> Option<u32> {
                g.iter().map(|r| f(r)).sum::<Option<u32>>()
            };
            out.push(GeneraliseSummary {
                task,
                method,
                runs: g.len(),
                dtw_mean_deg: g.iter().map(|r| r.dtw_deg).sum::<f64>() / n,
                dtw_max_deg: g.iter().map(|r| r.dtw_deg).fold(0.0, f64::max),
                dtw_norm_mean: g.iter().map(|r| r.dtw_norm).sum::<f64>() / n,
                dtw_norm_max: g.iter().map(|r| r.dtw_norm).fold(0.0, f64::max),
                final_mean_deg: g.iter().map(|r| r.final_err_deg).sum::<f64>() / n,
                final_max_deg: g.iter().map(|r| r.final_err_deg).fold(0.0, f64::max),
                reached: g
                    .iter()
                    .map(|r| r.reached_end.map(usize::from))
                    .sum::<Option<usize>>(),
                jumps: sum_opt(|r| r.jumps),
                skipped: sum_opt(|r| r.skipped),
                errors: sum_opt(|r| r.errors),
            });
        }
    }
    out
}

fn task_label(t: Option<TaskId>) -> String {
    t.map_or_else(|| "all".to_owned(), |t| t.to_string())
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(|| "–".to_owned(), |v| v.to_string())
}

/// The summaries as a Markdown table.
pub fn render_markdown(rows: &[GeneraliseSummary]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| task | method | runs | DTW per point mean / max (deg) | DTW / extent mean / max (%) | final error mean / max (deg) | end reached | jumps | skipped | errors |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let reached = r
            .reached
            .map_or_else(|| "–".to_owned(), |k| format!("{k}/{}", r.runs));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {reached} | {} | {} | {} |",
            task_label(r.task),
            r.method.label(),
            r.runs,
            r.dtw_mean_deg,
            r.dtw_max_deg,
            100.0 * r.dtw_norm_mean,
            100.0 * r.dtw_norm_max,
            r.final_mean_deg,
            r.final_max_deg,
            opt(r.jumps),
            opt(r.skipped),
            opt(r.errors),
        );
    }
    out
}

/// The summaries as CSV (empty fields where a column does not apply).
pub fn render_csv(rows: &[GeneraliseSummary]) -> String {
    let mut out = String::from(
        "task,method,runs,dtw_mean_deg,dtw_max_deg,dtw_norm_mean,dtw_norm_max,final_mean_deg,final_max_deg,reached,jumps,skipped,errors\n",
    );
    let e = |v: Option<String>| v.unwrap_or_default();
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            task_label(r.task),
            r.method.label(),
            r.runs,
            r.dtw_mean_deg,
            r.dtw_max_deg,
            r.dtw_norm_mean,
            r.dtw_norm_max,
            r.final_mean_deg,
            r.final_max_deg,
            e(r.reached.map(|v| v.to_string())),
            e(r.jumps.map(|v| v.to_string())),
            e(r.skipped.map(|v| v.to_string())),
            e(r.errors.map(|v| v.to_string())),
        );
    }
    out
}
