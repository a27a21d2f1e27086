//! `sim-arm generalise`: leave-one-out over human-like demonstrations, every mode beside
//! the baselines (DESIGN §8's benchmark), and with `--grid` (or lists of scales and rates)
//! the grid of DESIGN §14.

use std::io::IsTerminal as _;
use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};
use clap::Args;
use sdm_service::engine::Mode;
use sim_arm::eval::InProcessFactory;
use sim_arm::generalise::{
    Cell, GeneralisePlan, GeneraliseRun, demos_of, margins, render_csv, render_grid_csv,
    render_grid_markdown, render_markdown, run_generalise, summarise,
};
use sim_arm::{ArmModel, TaskId, write_csv_file};

use super::record::{VariationModel, parse_rate, parse_scale, recording_spec};
use super::{ArmArg, Failure, MemoryArgs, print_stdout};

#[derive(Debug, Args)]
pub(super) struct GeneraliseArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Tasks, comma-separated: A–E, planar:NAME (NAME: angle, N, S, W, spiral, hook, L, Z,
    /// zigzag; the bare name works too) or `planar` for the whole planar family
    /// [default: A,B,C; with --grid: A,B,C,planar].
    #[arg(long, value_name = "T,...")]
    task: Option<String>,
    /// Demonstrations per task (each held out once) [default: 6; with --grid: 7].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(2..=100))]
    demos: Option<u32>,
    /// Record at these fixed rates, comma-separated, one grid cell each [default: the
    /// paper's 6–10 Hz with jitter; with --grid: 10,100,1000].
    #[arg(long, value_name = "HZ,...", value_delimiter = ',', value_parser = parse_rate)]
    rate_hz: Vec<f64>,
    /// Seed of the recordings (jitter and noise of demonstration k: seed + k).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seed of the human-like variation.
    #[arg(long, value_name = "SEED", default_value_t = 0)]
    variation: u64,
    /// How takes vary (see `record --variation-model`) [default: absolute; with --grid:
    /// human].
    #[arg(long, value_enum)]
    variation_model: Option<VariationModel>,
    /// Scale every task's joint path about its goal by these factors, comma-separated, in
    /// (0, 10], one grid cell each (see `record --scale`). Every judging threshold is a
    /// fraction of the held-out take's extent, so the same motion at any scale is judged
    /// alike; compare the normalised DTW (DTW / extent) [default: 1; with --grid: 0.2,1].
    #[arg(long, value_name = "F,...", value_delimiter = ',', value_parser = parse_scale)]
    scale: Vec<f64>,
    /// The grid of DESIGN §14: scales 0.2,1 × rates 10,100,1000 Hz × tasks A,B,C and the
    /// planar family × 7 takes, human variation, every mode of --mode [default: all];
    /// prints one row per cell (normalised DTW of every method, goals, jumps, each mode's
    /// ratio to the decaying replay), the grid means and the margins check. Any of
    /// --task, --scale, --rate-hz, --demos, --variation-model narrows or overrides it.
    #[arg(long)]
    grid: bool,
    /// Write every recording of the run as CSV (the `record` format), one file per cell and
    /// take, with DIR/index.csv naming file, cell, task, scale, rate, take and seq_id (for
    /// bench/baselines/promp_dmp.py).
    #[arg(long, value_name = "DIR")]
    export_csv: Option<PathBuf>,
    /// The memories (in this process); --mode takes a comma-separated list or `all`
    /// [default: all].
    #[command(flatten)]
    memory: MemoryArgs,
    /// Print CSV instead of Markdown (with a grid: one line per cell and method).
    #[arg(long)]
    csv: bool,
}

pub(super) fn generalise(a: &GeneraliseArgs) -> Result<(), Failure> {
    let arm = a.arm.load_for_memory()?;
    let default_tasks = if a.grid {
        let mut t = vec![TaskId::A, TaskId::B, TaskId::C];
        t.extend(TaskId::planar_family());
        t
    } else {
        vec![TaskId::A, TaskId::B, TaskId::C]
    };
    let tasks = match &a.task {
        None => default_tasks,
        Some(list) => TaskId::parse_list(list)
            .map_err(|e| Failure::Input(anyhow::Error::new(e).context("--task")))?,
    };
    if tasks.is_empty() {
        return Err(Failure::Input(anyhow!("--task names no task")));
    }
    let mut modes = a.memory.mode_list();
    if modes.is_empty() {
        modes = vec![Mode::Arithmetic, Mode::Binary, Mode::SumCode];
    }
    let scales = match (a.scale.is_empty(), a.grid) {
        (false, _) => a.scale.clone(),
        (true, true) => vec![0.2, 1.0],
        (true, false) => vec![1.0],
    };
    let rates: Vec<Option<f64>> = match (a.rate_hz.is_empty(), a.grid) {
        (false, _) => a.rate_hz.iter().copied().map(Some).collect(),
        (true, true) => vec![Some(10.0), Some(100.0), Some(1000.0)],
        (true, false) => vec![None],
    };
    let demos = a.demos.unwrap_or(if a.grid { 7 } else { 6 });
    let model = a.variation_model.unwrap_or(if a.grid {
        VariationModel::Human
    } else {
        VariationModel::Absolute
    });
    let memory = a.memory.spec().for_arm(&arm);
    let plans: Vec<GeneralisePlan> = scales
        .iter()
        .flat_map(|&scale| rates.iter().map(move |&rate| (scale, rate)))
        .map(|(scale, rate)| GeneralisePlan {
            tasks: tasks.clone(),
            modes: modes.clone(),
            demos,
            recording: recording_spec(TaskId::A, a.seed, rate, None)
                .with_variation(model.variation(a.variation))
                .with_scale(scale),
            memory,
        })
        .collect();
    let is_grid = a.grid || plans.len() > 1;

    if let Some(dir) = &a.export_csv {
        export(&arm, &plans, dir).map_err(Failure::Runtime)?;
    }

    let total = plans.len() as u64 * tasks.len() as u64 * u64::from(demos);
    let bar = std::io::stderr().is_terminal().then(|| {
        let bar = indicatif::ProgressBar::new(total);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("generalise {bar:30} {pos}/{len} held out")
        {
            bar.set_style(style);
        }
        bar
    });
    let mut runs: Vec<GeneraliseRun> = Vec::new();
    let mut before = 0u64;
    for plan in &plans {
        let r = run_generalise(&mut InProcessFactory, &arm, plan, |done, _| {
            if let Some(b) = &bar {
                b.set_position(before + done as u64);
            }
        });
        let r = r.map_err(Failure::classify)?;
        before += r
            .iter()
            .filter(|x| x.method == sim_arm::generalise::Method::NearestReplay)
            .count() as u64;
        runs.extend(r);
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if runs.is_empty() {
        return Err(Failure::Runtime(anyhow!("no run was made")));
    }
    let text = if is_grid {
        if a.csv {
            render_grid_csv(&runs)
        } else {
            let violations = margins(&runs);
            let mut text = format!(
                "grid: leave-one-out over {demos} takes per cell ({} variation); mean DTW per \
                 point after arc-length resampling to 100 points, divided by the held-out \
                 take's extent (norm of its per-joint ranges), in percent; goals = held-out \
                 goal reached without a skip or a jump; ratio = memory / replay with the \
                 start offset decaying to the goal\n\n{}",
                match model {
                    VariationModel::Absolute => "absolute",
                    VariationModel::Human => "human",
                },
                render_grid_markdown(&runs)
            );
            if violations.is_empty() {
                text.push_str("\nmargins (DESIGN §14): all hold\n");
            } else {
                text.push_str(&format!(
                    "\nmargins (DESIGN §14): {} violated\n",
                    violations.len()
                ));
                // The first twenty; the count says how many more.
                for v in violations.iter().take(20) {
                    text.push_str(&format!(
                        "- {}\n",
                        serde_json::to_string(v).unwrap_or_default()
                    ));
                }
            }
            text
        }
    } else {
        let rows = summarise(&runs);
        if a.csv {
            render_csv(&rows)
        } else {
            let rate =
                rates[0].map_or_else(|| "6–10 Hz (jittered)".to_owned(), |hz| format!("{hz} Hz"));
            format!(
                "leave-one-out over {demos} demonstrations per task at {rate}, path scale ×{}; \
                 DTW per point after arc-length resampling to 100 points, degrees, and \
                 divided by the held-out take's extent (norm of its per-joint ranges); \
                 judged against the held-out demonstration\n\n{}",
                scales[0],
                render_markdown(&rows)
            )
        }
    };
    print_stdout(&text)
}

/// Writes every recording of `plans` under `dir`: `<cell>-take<k>.csv` and `index.csv`.
fn export(arm: &ArmModel, plans: &[GeneralisePlan], dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut index = String::from("file,cell,task,scale,rate_hz,take,seq_id\n");
    for plan in plans {
        let [lo, hi] = plan.recording.rate_hz;
        for &task in &plan.tasks {
            let cell = Cell {
                task,
                scale: plan.recording.scale,
                rate_hz: (lo == hi).then_some(lo),
            };
            let stem = cell.file_stem();
            for (k, d) in demos_of(arm, plan, task)?.iter().enumerate() {
                let file = format!("{stem}-take{}.csv", k + 1);
                let path = dir.join(&file);
                write_csv_file(&path, std::slice::from_ref(d), arm)
                    .with_context(|| format!("writing {}", path.display()))?;
                index.push_str(&format!(
                    "{file},{stem},{task},{},{},{},{}\n",
                    cell.scale,
                    cell.rate_hz.map(|r| r.to_string()).unwrap_or_default(),
                    k + 1,
                    d.seq_id
                ));
            }
        }
    }
    let path = dir.join("index.csv");
    std::fs::write(&path, index).with_context(|| format!("writing {}", path.display()))
}
