//! `sim-arm run`: follow a learnt demonstration in closed loop, in process or from a daemon's
//! memory.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};
use clap::Args;
use sdm_service::engine::Mode;
use serde::Serialize;
use sim_arm::daemon::DaemonBackend;
use sim_arm::eval::{
    BackendFactory, InProcessFactory, MemorySpec, Placement, RunOptions, RunReport, learn_and_run,
    run_from,
};
use sim_arm::plot::plot_run;
use sim_arm::{ArmModel, TaskSpec, Trajectory, read_csv_file};

use super::{
    ArmArg, DaemonArgs, DemoSource, Failure, ModeArg, daemon_failure, daemon_or_classify, generate,
    parse_non_negative, print_stdout,
};

#[derive(Debug, Args)]
pub(super) struct RunArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Learn into a fresh memory in this process and follow it there (--mode, --radius,
    /// --memory-seed apply); without it, follow the daemon's memory --memory, which must
    /// have learnt the demonstration (sim-arm learn).
    #[arg(long)]
    in_process: bool,
    /// The daemon memory to follow (without --in-process).
    #[arg(long, value_name = "NAME", default_value = sdm_client::DEFAULT_MEMORY)]
    memory: String,
    #[command(flatten)]
    daemon: DaemonArgs,
    #[command(flatten)]
    source: DemoSource,
    /// With --from-csv: which sequence of the file (default: the first).
    #[arg(long, value_name = "N")]
    seq_id: Option<u32>,
    /// With --task: seed of the recording.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Put the arm near this demonstrated sample.
    #[arg(long, value_name = "K", default_value_t = 0)]
    start_index: usize,
    /// … moved this far (Euclidean, degrees) in a random direction.
    #[arg(long, value_name = "D", default_value_t = 0.0, value_parser = parse_non_negative, allow_negative_numbers = true)]
    offset_deg: f64,
    /// Seed of the offset's direction.
    #[arg(long, value_name = "N", default_value_t = 1)]
    offset_seed: u64,
    /// Memory mode.
    #[arg(long, value_enum, default_value_t = ModeArg::Arithmetic)]
    mode: ModeArg,
    /// Activation radius, in the mode's unit (see below).
    #[arg(long, value_name = "R", default_value_t = 10.0, value_parser = parse_non_negative, allow_negative_numbers = true)]
    radius: f64,
    /// Seed of the memory's random number generator.
    #[arg(long, value_name = "N", default_value_t = 0)]
    memory_seed: u64,
    /// Print the whole report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also print every step (current → predicted sample, |NB|).
    #[arg(long)]
    trace: bool,
    /// Write a PNG plot of the run (joints and tool path, demonstrated vs followed).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
}

/// The demonstration of `run`: recorded, or read from CSV.
fn demonstration(arm: &ArmModel, a: &RunArgs) -> Result<(String, Trajectory), Failure> {
    if let Some(task) = a.source.task {
        let spec = TaskSpec::new(task).with_seq_id(1).with_seed(a.seed);
        return Ok((format!("task {task}"), generate(arm, &spec)?));
    }
    let path = a
        .source
        .from_csv
        .as_deref()
        .ok_or_else(|| Failure::Input(anyhow!("--task or --from-csv is required")))?;
    let all = read_csv_file(path, arm)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(Failure::Input)?;
    let t = match a.seq_id {
        Some(id) => all
            .into_iter()
            .find(|t| t.seq_id == id)
            .ok_or_else(|| Failure::Input(anyhow!("{} has no sequence {id}", path.display())))?,
        None => all
            .into_iter()
            .next()
            .ok_or_else(|| Failure::Input(anyhow!("{} holds no samples", path.display())))?,
    };
    if t.samples.len() < 2 {
        return Err(Failure::Input(anyhow!(
            "sequence {} of {} has {} sample(s); following needs at least 2",
            t.seq_id,
            path.display(),
            t.samples.len()
        )));
    }
    Ok((format!("{} (seq_id {})", path.display(), t.seq_id), t))
}

#[derive(Serialize)]
struct RunJson<'a> {
    demonstration: &'a str,
    samples: usize,
    mode: Mode,
    radius: f64,
    radius_unit: &'static str,
    memory_seed: u64,
    placement: Placement,
    report: &'a RunReport,
}

pub(super) fn run(a: &RunArgs) -> Result<(), Failure> {
    let arm = a.arm.load()?;
    let (label, demo) = demonstration(&arm, a)?;
    if a.start_index >= demo.samples.len() {
        return Err(Failure::Input(anyhow!(
            "--start-index {} is beyond the demonstration's {} samples",
            a.start_index,
            demo.samples.len()
        )));
    }
    let placement = Placement {
        start_index: a.start_index,
        offset_deg: a.offset_deg,
        seed: a.offset_seed,
    };
    let mut mode = Mode::from(a.mode);
    let mut radius = a.radius;
    let spec = MemorySpec {
        mode,
        radius,
        seed: a.memory_seed,
    };
    let report = if a.in_process {
        run_with(&mut InProcessFactory, &arm, &demo, &spec, &placement)?
    } else {
        let mut backend =
            DaemonBackend::connect(&a.daemon.domain_or_default(), &a.memory, a.daemon.timeout())
                .map_err(daemon_failure)?;
        let settings = backend.client().settings().clone();
        mode = match settings.mode {
            Some(sdm_client::Mode::Binary) => Mode::Binary,
            Some(sdm_client::Mode::SumCode) => Mode::SumCode,
            _ => Mode::Arithmetic,
        };
        radius = settings.radius.unwrap_or(radius);
        run_from(
            &mut backend,
            &arm,
            &demo,
            &placement,
            &RunOptions::for_demo(&demo),
        )
        .map_err(daemon_or_classify)?
    };
    if let Some(path) = &a.plot {
        let title = format!(
            "{label} · {} memory, r = {} · start {}",
            mode.as_str(),
            radius,
            placement.label()
        );
        write_plot(path, &arm, &demo, &report, &title)?;
    }
    if a.json {
        let json = RunJson {
            demonstration: &label,
            samples: demo.samples.len(),
            mode,
            radius,
            radius_unit: mode.distance_unit(),
            memory_seed: a.memory_seed,
            placement,
            report: &report,
        };
        let text = serde_json::to_string_pretty(&json)
            .context("encoding the report as JSON")
            .map_err(Failure::Runtime)?;
        print_stdout(&format!("{text}\n"))?;
    } else {
        let mut text = summary(&label, &demo, mode, radius, &placement, &report);
        if a.trace {
            text.push_str(&report.trace_text());
        }
        print_stdout(&text)?;
    }
    Ok(())
}

/// Learns and follows with memories from any backend.
fn run_with<F: BackendFactory>(
    factory: &mut F,
    arm: &ArmModel,
    demo: &Trajectory,
    spec: &MemorySpec,
    placement: &Placement,
) -> Result<RunReport, Failure> {
    learn_and_run(
        factory,
        "run",
        spec,
        arm,
        demo,
        placement,
        &RunOptions::for_demo(demo),
    )
    .map_err(Failure::classify)
}

fn write_plot(
    path: &Path,
    arm: &ArmModel,
    demo: &Trajectory,
    report: &RunReport,
    title: &str,
) -> Result<(), Failure> {
    plot_run(path, arm, demo, report, title)
        .with_context(|| format!("writing the plot {}", path.display()))
        .map_err(Failure::Runtime)?;
    eprintln!("sim-arm: plot written to {}", path.display());
    Ok(())
}

fn summary(
    label: &str,
    demo: &Trajectory,
    mode: Mode,
    radius: f64,
    placement: &Placement,
    r: &RunReport,
) -> String {
    let t = &r.tracking;
    let m = &r.table1;
    let pct = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{v:.1} %"));
    format!(
        "demonstration: {label}, {} samples\n\
         memory: {} r = {radius} ({})\n\
         start: {} (nearest sample {})\n\
         result: {} predictions, {} errors, end {}; reached sample {} of {}, skipped {}, \
         {} jumps, {} fallbacks\n\
         off the demonstrated path: mean {:.2}°, max {:.2}°; TCP mean {:.1} mm, max {:.1} mm\n\
         to the nearest sample:     mean {:.2}°, max {:.2}°; TCP mean {:.1} mm, max {:.1} mm\n\
         Table I ({} predictions): closest {:.2}, 2nd {:.2} (+{}), average {:.2} (+{}), \
         {:.1} µs per prediction\n",
        demo.samples.len(),
        mode.as_str(),
        mode.distance_unit(),
        placement.label(),
        r.start_index,
        r.steps,
        r.errors,
        if r.reached_end {
            "reached"
        } else {
            "NOT reached"
        },
        r.progress_index,
        demo.samples.len().saturating_sub(1),
        r.skipped,
        r.jumps,
        r.fallbacks,
        t.mean_path_err_deg,
        t.max_path_err_deg,
        t.mean_path_tcp_err_mm,
        t.max_path_tcp_err_mm,
        t.mean_joint_err_deg,
        t.max_joint_err_deg,
        t.mean_tcp_err_mm,
        t.max_tcp_err_mm,
        m.predictions,
        m.dist_closest,
        m.dist_second,
        pct(m.inc_pct),
        m.avg_dist,
        pct(m.avg_inc_pct),
        m.predict_us,
    )
}
