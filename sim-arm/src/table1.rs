//! The paper's Table I: its figures as data, ours computed the same way, and both rendered
//! side by side as Markdown or CSV.
//!
//! # Protocol
//!
//! One cell = one task × mode × radius: a fresh memory ([`MemorySpec`], seed 0) learns the
//! task's demonstration (default recording, seed 0), then the arm is put exactly at the
//! demonstration's first sample and the memory makes **30 predictions** in closed loop, each
//! prediction's joints being the next query ([`RunOptions::table1`]). The loop does not stop
//! at errors nor at the end of the demonstration: as on the paper's robot, a prediction made
//! at the end repeats the end and is an error ("a prediction of a state that is before or
//! equal to the current state"). Our tasks have 40–55 samples, so a memory that follows the
//! demonstration sample by sample makes its 30 predictions without reaching the end; one
//! that jumps ahead reaches it early and then errs. The distances are averaged over the 30
//! predictions, the increments computed from those means as in the paper.
//!
//! # Units
//!
//! The radius and every distance are in the mode's unit ([`Mode::distance_unit`]):
//! arithmetic — degrees, Euclidean over the joints; binary (the paper's "bitwise") —
//! bits, Hamming over the natural-binary joint codes (the PA10-6C's: 6 × 12 bits); sum-code
//! — bits, Hamming over the thermometer codes (the PA10-6C's: 6 × 3700 bits), i.e. 0.1°
//! quantisation steps summed over the joints (L1). The same r = 10 is therefore 10° in
//! arithmetic mode, 10 bits in binary mode and 1.0° of summed joint steps in sum-code mode.
//! A URDF arm's joints are coded over their own limits, so its code widths differ by joint
//! (the table's notes give them).

use std::fmt::Write as _;

use sdm_service::engine::{FieldRange, Mode};
use serde::{Deserialize, Serialize};

use crate::arm::ArmModel;
use crate::eval::{
    BackendFactory, MemorySpec, Placement, RunOptions, TABLE1_PREDICTIONS, Table1Metrics,
    learn_and_run,
};
use crate::tasks::{TaskId, TaskSpec};

/// A processing time as the paper prints it: a number of milliseconds, or "< 1".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperTime {
    /// Milliseconds (the bound, for "< 1").
    pub ms: f64,
    /// True when the paper gives only the upper bound `< ms`.
    pub less_than: bool,
}

impl std::fmt::Display for PaperTime {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.less_than {
            write!(f, "<{}", self.ms)
        } else {
            write!(f, "{}", self.ms)
        }
    }
}

/// One row of the paper's Table I.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperRow {
    /// Task A, B or C.
    pub task: TaskId,
    /// Operation mode ("bitwise" in the paper's table is its natural-binary mode).
    pub mode: Mode,
    /// Activation radius, 10 or 30.
    pub radius: f64,
    /// Distance to the closest hard location.
    pub dist_closest: f64,
    /// Distance to the second closest hard location.
    pub dist_second: f64,
    /// Increment closest → second, %.
    pub inc_pct: f64,
    /// Average distance to all hard locations.
    pub avg_dist: f64,
    /// Increment closest → average, %.
    pub avg_inc_pct: f64,
    /// Sequence errors.
    pub errors: u32,
    /// Processing time per prediction.
    pub time: PaperTime,
}

const fn row(
    task: TaskId,
    mode: Mode,
    radius: f64,
    d: [f64; 5],
    errors: u32,
    time: PaperTime,
) -> PaperRow {
    PaperRow {
        task,
        mode,
        radius,
        dist_closest: d[0],
        dist_second: d[1],
        inc_pct: d[2],
        avg_dist: d[3],
        avg_inc_pct: d[4],
        errors,
        time,
    }
}

const LT1: PaperTime = PaperTime {
    ms: 1.0,
    less_than: true,
};

const fn ms(ms: f64) -> PaperTime {
    PaperTime {
        ms,
        less_than: false,
    }
}

use Mode::{Arithmetic as AR, Binary as BI, SumCode as SC};
use TaskId::{A, B, C};

/// The paper's Table I, row by row, as printed (Jockel, Lindner & Zhang, section V).
pub const PAPER_TABLE_I: [PaperRow; 18] = [
    row(A, AR, 10.0, [11.50, 17.60, 53.04, 1142.67, 9836.26], 1, LT1),
    row(
        A,
        BI,
        10.0,
        [1.23, 4.67, 278.38, 58.89, 4674.68],
        0,
        ms(1.0),
    ),
    row(
        A,
        SC,
        10.0,
        [8.37, 8.37, 0.00, 1100.44, 13052.69],
        0,
        ms(41.0),
    ),
    row(
        B,
        AR,
        10.0,
        [9.93, 21.87, 120.13, 1293.37, 12920.49],
        0,
        LT1,
    ),
    row(
        B,
        BI,
        10.0,
        [2.90, 7.77, 167.82, 62.65, 2060.33],
        0,
        ms(2.0),
    ),
    row(
        B,
        SC,
        10.0,
        [7.87, 7.87, 0.00, 1170.62, 14780.74],
        0,
        ms(50.0),
    ),
    row(C, AR, 10.0, [6.50, 14.23, 118.97, 851.38, 12998.15], 0, LT1),
    row(
        C,
        BI,
        10.0,
        [1.43, 4.90, 241.86, 56.93, 3871.58],
        0,
        ms(2.0),
    ),
    row(
        C,
        SC,
        10.0,
        [10.10, 10.10, 0.00, 845.30, 8269.32],
        0,
        ms(21.0),
    ),
    row(
        A,
        AR,
        30.0,
        [24.97, 32.30, 29.37, 1094.74, 4282.80],
        11,
        LT1,
    ),
    row(
        A,
        BI,
        30.0,
        [20.33, 22.33, 9.83, 58.25, 186.50],
        28,
        ms(2.0),
    ),
    row(
        A,
        SC,
        30.0,
        [16.77, 16.77, 0.00, 1090.53, 6404.14],
        0,
        ms(34.0),
    ),
    row(
        B,
        AR,
        30.0,
        [141.00, 149.00, 5.67, 1841.13, 1205.77],
        9,
        LT1,
    ),
    row(
        B,
        BI,
        30.0,
        [18.53, 24.10, 30.04, 60.47, 226.26],
        22,
        ms(2.0),
    ),
    row(
        B,
        SC,
        30.0,
        [20.90, 20.90, 0.00, 1144.38, 5375.48],
        0,
        ms(40.0),
    ),
    row(C, AR, 30.0, [13.97, 21.13, 51.31, 898.46, 6332.89], 0, LT1),
    row(
        C,
        BI,
        30.0,
        [21.87, 24.30, 11.13, 53.65, 145.36],
        9,
        ms(2.0),
    ),
    row(
        C,
        SC,
        30.0,
        [19.07, 19.07, 0.00, 819.42, 4197.64],
        0,
        ms(19.0),
    ),
];

/// The paper's row for a cell, if it has one.
pub fn paper_row(task: TaskId, mode: Mode, radius: f64) -> Option<&'static PaperRow> {
    PAPER_TABLE_I
        .iter()
        .find(|r| r.task == task && r.mode == mode && r.radius == radius)
}

/// The paper's name of a mode in Table I.
pub fn paper_mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::Arithmetic => "Arithmetic",
        Mode::Binary => "Bitwise",
        Mode::SumCode => "Sum Code",
    }
}

/// Which cells to compute.
#[derive(Debug, Clone, PartialEq)]
pub struct Table1Plan {
    /// Tasks (the paper: A, B, C).
    pub tasks: Vec<TaskId>,
    /// Modes (the paper: all three).
    pub modes: Vec<Mode>,
    /// Radii (the paper: 10 and 30).
    pub radii: Vec<f64>,
    /// Seed of the recordings (jitter and noise).
    pub recording_seed: u64,
    /// Seed of every memory.
    pub memory_seed: u64,
    /// Predictions per cell (the paper: 30).
    pub predictions: usize,
    /// Folds of every memory (the paper: 1). Whatever the folds, the memories keep the
    /// paper's read and take every sample ([`MemorySpec::paper`]).
    pub folds: u32,
}

impl Default for Table1Plan {
    /// The paper's grid: A–C × arithmetic, binary, sum-code × r ∈ {10, 30}, 30 predictions.
    fn default() -> Self {
        Self {
            tasks: vec![A, B, C],
            modes: vec![AR, BI, SC],
            radii: vec![10.0, 30.0],
            recording_seed: 0,
            memory_seed: 0,
            predictions: TABLE1_PREDICTIONS,
            folds: 1,
        }
    }
}

impl Table1Plan {
    /// The cells in the paper's order: by radius, then task, then mode.
    pub fn cells(&self) -> Vec<(TaskId, Mode, f64)> {
        let mut out = Vec::new();
        for &r in &self.radii {
            for &t in &self.tasks {
                for &m in &self.modes {
                    out.push((t, m, r));
                }
            }
        }
        out
    }
}

/// One computed cell, with the paper's figures where it has them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table1Row {
    /// The task.
    pub task: TaskId,
    /// The mode.
    pub mode: Mode,
    /// The activation radius, in the mode's unit.
    pub radius: f64,
    /// Samples of the demonstration.
    pub samples: usize,
    /// Our Table I metrics over the predictions.
    pub ours: Table1Metrics,
    /// Errors among the predictions (paper definition).
    pub errors: u32,
    /// The furthest demonstrated sample reached.
    pub progress_index: u32,
    /// Samples jumped over (not errors in the paper's sense).
    pub skipped: u32,
    /// Whether the end of the demonstration was reached within the predictions.
    pub reached_end: bool,
    /// The paper's figures for this cell.
    pub paper: Option<PaperRow>,
}

/// Computes the cells of `plan` with memories from `factory`. `progress` is called after
/// each cell with (cells done, cells in total).
pub fn run_table1<F: BackendFactory>(
    factory: &mut F,
    arm: &ArmModel,
    plan: &Table1Plan,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<Table1Row>> {
    use anyhow::Context as _;
    let cells = plan.cells();
    let mut rows = Vec::with_capacity(cells.len());
    for (n, &(task, mode, radius)) in cells.iter().enumerate() {
        let seq_id = TaskId::ALL.iter().position(|&t| t == task).unwrap_or(0) as u32 + 1;
        let demo = TaskSpec::new(task)
            .with_seq_id(seq_id)
            .with_seed(plan.recording_seed)
            .generate(arm)
            .with_context(|| format!("recording task {task}"))?;
        let spec = MemorySpec::paper(mode, radius)
            .with_seed(plan.memory_seed)
            .with_folds(plan.folds)
            .for_arm(arm);
        let name = format!("table1-{task}-{}-r{radius}", mode.as_str());
        let report = learn_and_run(
            factory,
            &name,
            &spec,
            arm,
            &demo,
            &Placement::EXACT_START,
            &RunOptions::table1(plan.predictions),
        )?;
        rows.push(Table1Row {
            task,
            mode,
            radius,
            samples: demo.samples.len(),
            ours: report.table1,
            errors: report.errors,
            progress_index: report.progress_index,
            skipped: samples_jumped_over(&report),
            reached_end: report.reached_end,
            paper: paper_row(task, mode, radius).copied(),
        });
        progress(n + 1, cells.len());
    }
    Ok(rows)
}

/// Every demonstrated sample a prediction passed over (`predicted − current − 1` summed over
/// all steps): Table I's "Skipped" column, which counts more than the evaluation's skips
/// (those beyond the skip limit) so that the column keeps its meaning.
fn samples_jumped_over(report: &crate::eval::RunReport) -> u32 {
    report
        .trace
        .iter()
        .filter_map(|s| {
            s.predicted_index
                .map(|p| p.saturating_sub(s.current_index).saturating_sub(1))
        })
        .sum()
}

fn num(v: f64) -> String {
    format!("{v:.2}")
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(|| "–".to_owned(), num)
}

fn time_us(us: f64) -> String {
    if us >= 1000.0 {
        format!("{:.2} ms", us / 1000.0)
    } else {
        format!("{us:.1} µs")
    }
}

/// How the joints of `arm`'s memories are coded, in words.
struct JointCodes {
    binary: String,
    sum_code: String,
}

fn joint_codes(arm: &ArmModel) -> JointCodes {
    let spec = MemorySpec::defaults(Mode::Binary).for_arm(arm);
    let fields: Vec<FieldRange> = (0..arm.dof())
        .map(|j| spec.joint_field(j).resolved())
        .collect();
    let n = fields.len();
    let same = fields.windows(2).all(|w| w[0] == w[1]);
    let step = fields.first().map_or(0.1, |f| f.resolution);
    let prismatic = arm
        .joint_kinds()
        .contains(&crate::arm::JointKind::Prismatic);
    let steps = match (fields.iter().all(|f| f.resolution == step), prismatic) {
        (true, false) => format!("{step}° steps"),
        (true, true) => format!("{step} steps (degrees, millimetres on prismatic joints)"),
        _ => "quantisation steps".to_owned(),
    };
    match fields.first() {
        Some(f) if same => JointCodes {
            binary: format!("{n} × {}-bit natural-binary joint codes", f.binary_width()),
            sum_code: format!(
                "{n} × {}-bit thermometer codes = {steps} summed over the joints",
                f.levels()
            ),
        },
        _ => JointCodes {
            binary: format!(
                "{n} natural-binary joint codes, one per joint's range, {} bits in all",
                fields.iter().map(FieldRange::binary_width).sum::<u32>()
            ),
            sum_code: format!(
                "{n} thermometer codes, one per joint's range, {} bits in all = {steps} \
                 summed over the joints",
                fields.iter().map(FieldRange::levels).sum::<u32>()
            ),
        },
    }
}

/// The rows as Markdown: one table per radius, ours beside the paper's `(in brackets)`, then
/// notes on units (the codes of `arm`'s joints) and protocol.
pub fn render_markdown(rows: &[Table1Row], arm: &ArmModel) -> String {
    let codes = joint_codes(arm);
    let mut out = String::new();
    let mut radii: Vec<f64> = Vec::new();
    for r in rows {
        if !radii.contains(&r.radius) {
            radii.push(r.radius);
        }
    }
    let _ = writeln!(
        out,
        "# Table I — ours (paper)\n\nDistances to the hard locations (HL) over the first \
         predictions from the start of each demonstration, in each mode's unit; errors are \
         predictions that do not move forward along the demonstration.\n"
    );
    for radius in radii {
        let _ = writeln!(out, "## Activation radius r = {radius}\n");
        let _ = writeln!(
            out,
            "| Task | Mode | Dist. closest HL | Dist. 2nd closest HL | Inc. % | Avg. dist. to all HLs | Inc. % | Errors | Time per prediction | Reached sample (last) | Skipped |"
        );
        let _ = writeln!(
            out,
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"
        );
        for r in rows.iter().filter(|r| r.radius == radius) {
            let p = r.paper.as_ref();
            let both = |ours: String, paper: Option<String>| match paper {
                Some(p) => format!("{ours} ({p})"),
                None => ours,
            };
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} ({}) | {} |",
                r.task,
                r.mode.as_str(),
                both(num(r.ours.dist_closest), p.map(|p| num(p.dist_closest))),
                both(num(r.ours.dist_second), p.map(|p| num(p.dist_second))),
                both(opt(r.ours.inc_pct), p.map(|p| num(p.inc_pct))),
                both(num(r.ours.avg_dist), p.map(|p| num(p.avg_dist))),
                both(opt(r.ours.avg_inc_pct), p.map(|p| num(p.avg_inc_pct))),
                both(r.errors.to_string(), p.map(|p| p.errors.to_string())),
                both(
                    time_us(r.ours.predict_us),
                    p.map(|p| format!("{} ms", p.time))
                ),
                r.progress_index,
                r.samples.saturating_sub(1),
                r.skipped,
            );
        }
        let _ = writeln!(out);
    }
    let _ = writeln!(
        out,
        "Units: arithmetic — degrees (Euclidean over the joints); binary (the paper's \
         \"bitwise\") — bits (Hamming over {}); sum-code — bits (Hamming over {}). \
         \"–\": the increment is undefined because every query hit a location \
         exactly (closest distance 0). Protocol: 30 closed-loop predictions from the first \
         sample, not stopping at errors or at the end of the demonstration (a prediction at \
         the end repeats it: an error). \"Reached sample\": the furthest demonstrated sample \
         reached (the demonstration's last index in brackets); \"Skipped\": samples jumped \
         over (not errors in the paper's sense). Our times are per prediction as the caller \
         saw them: the engine call in process, the whole IPC round trip through sdmd; the \
         paper's are per prediction on its 2009 robot PC.",
        codes.binary, codes.sum_code,
    );
    out
}

/// The CSV header of [`render_csv`].
pub const CSV_COLUMNS: &str = "task,mode,radius,samples,predictions,dist_closest,dist_second,\
inc_pct,avg_dist,avg_inc_pct,errors,predict_us,progress_index,skipped,reached_end,\
paper_dist_closest,paper_dist_second,paper_inc_pct,paper_avg_dist,paper_avg_inc_pct,\
paper_errors,paper_time_ms";

/// The rows as CSV ([`CSV_COLUMNS`]). Undefined increments and absent paper figures are empty
/// fields; the paper's "< 1 ms" is written `<1`.
pub fn render_csv(rows: &[Table1Row]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "{CSV_COLUMNS}");
    let f = |v: f64| format!("{v:.4}");
    let o = |v: Option<f64>| v.map(f).unwrap_or_default();
    for r in rows {
        let m = &r.ours;
        let paper = r.paper.as_ref().map_or_else(
            || ",,,,,,".to_owned(),
            |p| {
                format!(
                    "{},{},{},{},{},{},{}",
                    p.dist_closest,
                    p.dist_second,
                    p.inc_pct,
                    p.avg_dist,
                    p.avg_inc_pct,
                    p.errors,
                    p.time
                )
            },
        );
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.task,
            r.mode.as_str(),
            r.radius,
            r.samples,
            m.predictions,
            f(m.dist_closest),
            f(m.dist_second),
            o(m.inc_pct),
            f(m.avg_dist),
            o(m.avg_inc_pct),
            r.errors,
            f(m.predict_us),
            r.progress_index,
            r.skipped,
            r.reached_end,
            paper,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_table_is_complete_and_consistent() {
        let plan = Table1Plan::default();
        for (t, m, r) in plan.cells() {
            let p = paper_row(t, m, r).unwrap();
            // The paper's increments follow from its distances (to its rounding).
            let inc = (p.dist_second - p.dist_closest) / p.dist_closest * 100.0;
            assert!(
                (inc - p.inc_pct).abs() < 0.2 || (inc - p.inc_pct).abs() / p.inc_pct < 0.01,
                "{t} {m:?} {r}: {inc} vs {}",
                p.inc_pct
            );
            let avg = (p.avg_dist - p.dist_closest) / p.dist_closest * 100.0;
            assert!(
                (avg - p.avg_inc_pct).abs() / p.avg_inc_pct < 0.01,
                "{t} {m:?} {r}: {avg} vs {}",
                p.avg_inc_pct
            );
        }
        assert_eq!(plan.cells().len(), PAPER_TABLE_I.len());
        assert_eq!(paper_row(A, BI, 30.0).unwrap().errors, 28);
        assert!(paper_row(TaskId::D, AR, 10.0).is_none());
    }

    #[test]
    fn csv_has_one_line_per_row_and_fixed_columns() {
        let m = Table1Metrics {
            predictions: 30,
            dist_closest: 0.0,
            dist_second: 5.0,
            inc_pct: None,
            avg_dist: 9.0,
            avg_inc_pct: None,
            predict_us: 2.5,
        };
        let rows = vec![Table1Row {
            task: A,
            mode: SC,
            radius: 10.0,
            samples: 40,
            ours: m,
            errors: 0,
            progress_index: 30,
            skipped: 0,
            reached_end: false,
            paper: paper_row(A, SC, 10.0).copied(),
        }];
        let csv = render_csv(&rows);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 2);
        let columns = CSV_COLUMNS.split(',').count();
        assert_eq!(lines[1].split(',').count(), columns);
        assert!(lines[1].starts_with("A,sum-code,10,40,30,0.0000,5.0000,,9.0000,,0,"));
        assert!(lines[1].ends_with(",0,41"));
        let md = render_markdown(&rows, &ArmModel::pa10_6c());
        assert!(md.contains("| A | sum-code | 0.00 (8.37) |"), "{md}");
        assert!(md.contains("6 × 12-bit natural-binary joint codes"), "{md}");
        assert!(
            md.contains("6 × 3700-bit thermometer codes = 0.1° steps"),
            "{md}"
        );
    }
}
