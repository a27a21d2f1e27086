//! `sim-arm demo`: the README's main command — learn tasks into a daemon, follow each from
//! perturbed starts, print the table, write plots.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use clap::Args;
use sdm_service::engine::Mode;
use sdm_service::launch::Sdmd;
use serde::Serialize;
use sim_arm::daemon::DaemonBackend;
use sim_arm::eval::{
    Backend, InProcess, MemorySpec, Placement, RunOptions, RunReport, run_from, standard_placements,
};
use sim_arm::plot::plot_run;
use sim_arm::{ArmModel, TaskId, TaskSpec, Trajectory};

use super::{
    ArmArg, DaemonArgs, Failure, GridArgs, daemon_failure, daemon_or_classify, generate, join,
    parse_non_negative, print_stdout,
};

#[derive(Debug, Args)]
pub(super) struct DemoArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Directory for the plots.
    #[arg(long, value_name = "DIR", default_value = "sim-arm-out")]
    out: PathBuf,
    /// Activation radius of every memory, in each mode's unit.
    #[arg(long, value_name = "R", default_value_t = 10.0, value_parser = parse_non_negative, allow_negative_numbers = true)]
    radius: f64,
    /// Folds of every memory (1..=8); with more than one the demo covers tasks A–E unless
    /// --tasks says otherwise. The memories keep the paper's read either way.
    #[arg(long, value_name = "K", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=8))]
    folds: u32,
    /// Use memories in this process instead of a daemon.
    #[arg(long)]
    in_process: bool,
    #[command(flatten)]
    grid: GridArgs,
    /// Print the results as JSON instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// One closed-loop run of the demo.
#[derive(Serialize)]
struct DemoRun<'a> {
    task: TaskId,
    mode: Mode,
    radius: f64,
    memory: &'a str,
    placement: String,
    start_index: usize,
    offset_deg: f64,
    steps: usize,
    errors: u32,
    reached_end: bool,
    mean_path_err_deg: f64,
    max_path_err_deg: f64,
    mean_tcp_err_mm: f64,
    max_tcp_err_mm: f64,
    predict_us: f64,
}

/// Where the demo's memories live.
// One value per command: the size of the daemon variant does not matter.
#[allow(clippy::large_enum_variant)]
enum Memories {
    /// A daemon (running, or private to the demo).
    Daemon {
        domain: String,
        // Fields drop in order: the connection before the private daemon it talks to, so
        // that the daemon's shared-memory files are still there when the client lets go.
        control: Box<sdm_client::Control>,
        existing: Vec<String>,
        private: Option<Sdmd>,
    },
    /// This process.
    InProcess,
}

/// Learns `demo` into a memory and follows it from the standard placements; plots the
/// hardest placement (the farthest start midway) to `plot`.
fn learn_and_follow<B: Backend>(
    backend: &mut B,
    arm: &ArmModel,
    demo: &Trajectory,
    plot: &Path,
    title: &str,
) -> anyhow::Result<Vec<(Placement, RunReport)>> {
    sim_arm::eval::learn(backend, demo).context("learning")?;
    let placements = standard_placements(demo.samples.len());
    let mut out = Vec::new();
    for (k, p) in placements.iter().enumerate() {
        let report = run_from(backend, arm, demo, p, &RunOptions::for_demo(demo))?;
        if k + 1 == placements.len() {
            plot_run(
                plot,
                arm,
                demo,
                &report,
                &format!("{title} · start {}", p.label()),
            )
            .with_context(|| format!("writing the plot {}", plot.display()))?;
        }
        out.push((*p, report));
    }
    Ok(out)
}

pub(super) fn demo(a: &DemoArgs) -> Result<(), Failure> {
    let arm = a.arm.load_for_memory()?;
    let tasks = a.grid.tasks_or(if a.folds > 1 {
        &TaskId::ALL
    } else {
        &[TaskId::A, TaskId::B, TaskId::C]
    });
    let mut memories = if a.in_process {
        Memories::InProcess
    } else {
        let (domain, private) = a.daemon.domain_or_private()?;
        let control = Box::new(
            sdm_client::Control::connect_with(
                &domain,
                a.daemon.timeout(),
                sdm_client::Poll::Blocking,
            )
            .map_err(|e| daemon_failure(e.into()))?,
        );
        let mut memories = Memories::Daemon {
            domain,
            private,
            control,
            existing: Vec::new(),
        };
        if let Memories::Daemon {
            control, existing, ..
        } = &mut memories
        {
            *existing = control.list().map_err(|e| daemon_failure(e.into()))?;
        }
        memories
    };
    let where_ = match &memories {
        Memories::Daemon {
            private: Some(_),
            domain,
            ..
        } => format!("a private sdmd (domain {domain})"),
        Memories::Daemon { domain, .. } => format!("the sdmd of domain {domain}"),
        Memories::InProcess => "memories in this process".to_owned(),
    };
    if !a.json {
        let folds = if a.folds > 1 {
            format!(" ({} folds)", a.folds)
        } else {
            String::new()
        };
        println!(
            "sim-arm demo: learning tasks {} into {where_}{folds}",
            join(&tasks)
        );
    }
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("creating {}", a.out.display()))
        .map_err(Failure::Runtime)?;
    let mut runs: Vec<(TaskId, Mode, String, Placement, RunReport)> = Vec::new();
    let mut plots = Vec::new();
    for &task in &tasks {
        let demo = generate(
            &arm,
            &TaskSpec::new(task).with_seq_id(1).with_seed(a.grid.seed),
        )?;
        if !a.json {
            println!(
                "  task {task} ({}): {} samples",
                task.description(),
                demo.samples.len()
            );
        }
        for &m in &a.grid.modes {
            let mode = Mode::from(m);
            let name = format!("demo-{task}-{}", mode.as_str());
            // The paper's memory, with the folds asked for: the demo's figures stay
            // comparable with the paper's whatever the engine's defaults.
            let spec = MemorySpec::paper(mode, a.radius)
                .with_folds(a.folds)
                .for_arm(&arm);
            let path = a.out.join(format!("{task}-{}.png", mode.as_str()));
            let title = format!("task {task} · {} r = {}", mode.as_str(), a.radius);
            let results = match &mut memories {
                Memories::InProcess => {
                    let mut memory = InProcess::new(&spec)
                        .context("creating the memory")
                        .map_err(Failure::Input)?;
                    learn_and_follow(&mut memory, &arm, &demo, &path, &title)
                        .map_err(Failure::classify)?
                }
                Memories::Daemon {
                    domain,
                    control,
                    existing,
                    ..
                } => {
                    let settings = sim_arm::daemon::settings(&spec);
                    // The demo owns the demo-* memories: a rerun starts them afresh.
                    if existing.contains(&name) {
                        control
                            .drop_memory(&name)
                            .map_err(|e| daemon_failure(e.into()))?;
                    }
                    control
                        .create(&name, &settings)
                        .map_err(|e| daemon_failure(e.into()))?;
                    let mut backend = DaemonBackend::connect(domain, &name, a.daemon.timeout())
                        .map_err(daemon_failure)?;
                    learn_and_follow(&mut backend, &arm, &demo, &path, &title)
                        .map_err(daemon_or_classify)?
                }
            };
            plots.push(path);
            for (p, report) in results {
                runs.push((task, mode, name.clone(), p, report));
            }
        }
    }
    let (domain, private) = match &mut memories {
        Memories::Daemon {
            domain, private, ..
        } => {
            if let Some(d) = private.as_mut() {
                d.stop().map_err(|e| {
                    Failure::Runtime(anyhow::Error::new(e).context("stopping the private sdmd"))
                })?;
            }
            (Some(domain.clone()), private.is_some())
        }
        Memories::InProcess => (None, false),
    };
    let rows: Vec<DemoRun<'_>> = runs
        .iter()
        .map(|(task, mode, name, p, r)| DemoRun {
            task: *task,
            mode: *mode,
            radius: a.radius,
            memory: name,
            placement: p.label(),
            start_index: p.start_index,
            offset_deg: p.offset_deg,
            steps: r.steps,
            errors: r.errors,
            reached_end: r.reached_end,
            mean_path_err_deg: r.tracking.mean_path_err_deg,
            max_path_err_deg: r.tracking.max_path_err_deg,
            mean_tcp_err_mm: r.tracking.mean_path_tcp_err_mm,
            max_tcp_err_mm: r.tracking.max_path_tcp_err_mm,
            predict_us: r.table1.predict_us,
        })
        .collect();
    if a.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "domain": domain,
            "private_daemon": private,
            "folds": a.folds,
            "radius": a.radius,
            "runs": rows,
            "plots": plots,
        }))
        .context("encoding the results as JSON")
        .map_err(Failure::Runtime)?;
        return print_stdout(&format!("{text}\n"));
    }
    print_stdout(&demo_table(&rows, a.radius))?;
    let names: Vec<String> = plots.iter().map(|p| p.display().to_string()).collect();
    println!("\nplots (demonstrated vs followed, joints over time and the tool path):");
    for n in names {
        println!("  {n}");
    }
    if let (Some(domain), false) = (&domain, private) {
        println!(
            "the memories demo-* stay in the daemon of domain {domain} for inspection (sdmctl stats)."
        );
    }
    Ok(())
}

fn demo_table(rows: &[DemoRun<'_>], radius: f64) -> String {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\nclosed loop at r = {radius} from {} starts per memory (exact start; 2, 3.5, 5 deg off the start and off the middle):\n",
        rows.first().map_or(0, |first| rows
            .iter()
            .filter(|r| r.task == first.task && r.mode == first.mode)
            .count())
    );
    let _ = writeln!(
        out,
        "| task | mode | errors per run | end reached | off path mean / max (deg) | TCP mean / max (mm) | predict (us) |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|");
    let mut groups: Vec<(TaskId, Mode)> = Vec::new();
    for r in rows {
        if !groups.contains(&(r.task, r.mode)) {
            groups.push((r.task, r.mode));
        }
    }
    for (task, mode) in groups {
        let g: Vec<&DemoRun<'_>> = rows
            .iter()
            .filter(|r| r.task == task && r.mode == mode)
            .collect();
        let n = g.len().max(1) as f64;
        let errors: Vec<String> = g.iter().map(|r| r.errors.to_string()).collect();
        let reached = g.iter().filter(|r| r.reached_end).count();
        let mean_path = g.iter().map(|r| r.mean_path_err_deg).sum::<f64>() / n;
        let max_path = g.iter().map(|r| r.max_path_err_deg).fold(0.0, f64::max);
        let mean_tcp = g.iter().map(|r| r.mean_tcp_err_mm).sum::<f64>() / n;
        let max_tcp = g.iter().map(|r| r.max_tcp_err_mm).fold(0.0, f64::max);
        let us = g.iter().map(|r| r.predict_us).sum::<f64>() / n;
        let _ = writeln!(
            out,
            "| {task} | {} | {} | {reached}/{} | {mean_path:.2} / {max_path:.2} | {mean_tcp:.1} / {max_tcp:.1} | {us:.0} |",
            mode.as_str(),
            errors.join(" "),
            g.len()
        );
    }
    out
}
