//! `sim-arm run`: follow a learnt demonstration in closed loop, in process or from a daemon's
//! memory, scored against the demonstration the memory learnt.

use std::path::{Path, PathBuf};

use anyhow::{Context as _, anyhow};
use clap::Args;
use sdm_service::engine::Mode;
use serde::Serialize;
use sim_arm::daemon::DaemonBackend;
use sim_arm::eval::{Backend, InProcess, Placement, RunOptions, RunReport, evaluate, learn};
use sim_arm::plot::plot_run;
use sim_arm::{
    ArmModel, MAX_JOINTS, Sample, TaskSpec, Trajectory, joint_distance, joint_slots, read_csv_file,
    write_csv_file,
};

use super::{
    ArmArg, BagArgs, DaemonArgs, DemoSource, Failure, JointList, MemoryArgs, bag_demos,
    daemon_failure, daemon_or_classify, generate, parse_joint_list, parse_non_negative,
    print_stdout,
};

#[derive(Debug, Args)]
pub(super) struct RunArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Learn into a fresh memory in this process and follow it there (the memory flags
    /// apply); without it, follow the daemon's memory --memory, which must have learnt the
    /// demonstration (sim-arm learn) and has its own settings.
    #[arg(long)]
    in_process: bool,
    /// The daemon memory to follow (without --in-process).
    #[arg(long, value_name = "NAME", default_value = sdm_client::DEFAULT_MEMORY)]
    memory: String,
    #[command(flatten)]
    daemon: DaemonArgs,
    /// The demonstration the memory learnt (--in-process: learns now); the run is scored
    /// against it.
    #[command(flatten)]
    source: DemoSource,
    #[command(flatten)]
    bag: BagArgs,
    /// With --from-csv: the sequence of the file to learn and score against (default: every
    /// sequence is learnt, the run is scored against the one nearest to the start).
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
    /// Start here instead (degrees, one per joint; within the arm's limits).
    #[arg(long, value_name = "A,B,C,D,E,F", value_parser = parse_joint_list, allow_hyphen_values = true, conflicts_with_all = ["start_index", "offset_deg"])]
    start_joints: Option<JointList>,
    /// Give up after this many predictions [default: three traversals of the
    /// demonstration].
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    max_steps: Option<u64>,
    #[command(flatten)]
    memory_args: MemoryArgs,
    /// Print the whole report as JSON instead of a summary.
    #[arg(long)]
    json: bool,
    /// Also print every step (current → predicted sample, |NB|).
    #[arg(long)]
    trace: bool,
    /// Write a PNG plot of the run (joints and tool path, demonstrated vs followed).
    #[arg(long, value_name = "FILE.png")]
    plot: Option<PathBuf>,
    /// Write the followed states as CSV (the columns of `record`; seq_id 0, i = step).
    #[arg(long, value_name = "FILE")]
    csv_out: Option<PathBuf>,
    /// Write the run as MCAP: demonstrated and followed paths and every prediction with its
    /// flags as ROS 2 JointState, the tool paths as PoseStamped (see the README, "Your own
    /// robot").
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
}

/// The demonstrations the memory learnt: recorded, or read from CSV (one sequence, or every
/// sequence of the file).
fn demonstrations(arm: &ArmModel, a: &RunArgs) -> Result<Vec<(String, Trajectory)>, Failure> {
    if !a.source.from_bag.is_empty() {
        return bag_demos(arm, &a.source.from_bag, &a.bag);
    }
    if let Some(task) = a.source.task {
        let spec = TaskSpec::new(task).with_seq_id(1).with_seed(a.seed);
        return Ok(vec![(format!("task {task}"), generate(arm, &spec)?)]);
    }
    let path = a
        .source
        .from_csv
        .as_deref()
        .ok_or_else(|| Failure::Input(anyhow!("--task or --from-csv is required")))?;
    let all = read_csv_file(path, arm)
        .with_context(|| format!("reading {}", path.display()))
        .map_err(Failure::Input)?;
    let chosen: Vec<Trajectory> = match a.seq_id {
        Some(id) => {
            let t = all.into_iter().find(|t| t.seq_id == id).ok_or_else(|| {
                Failure::Input(anyhow!("{} has no sequence {id}", path.display()))
            })?;
            vec![t]
        }
        None => all,
    };
    if chosen.is_empty() {
        return Err(Failure::Input(anyhow!(
            "{} holds no samples",
            path.display()
        )));
    }
    for t in &chosen {
        if t.samples.len() < 2 {
            return Err(Failure::Input(anyhow!(
                "sequence {} of {} has {} sample(s); following needs at least 2",
                t.seq_id,
                path.display(),
                t.samples.len()
            )));
        }
    }
    Ok(chosen
        .into_iter()
        .map(|t| (format!("{} (seq_id {})", path.display(), t.seq_id), t))
        .collect())
}

/// The learnt demonstration a run from `start` is scored against: the one with the sample
/// nearest to the start (the first on a tie).
fn nearest_demo(demos: &[(String, Trajectory)], start: &[f64; MAX_JOINTS]) -> usize {
    let dist = |t: &Trajectory| {
        t.samples
            .iter()
            .map(|s| joint_distance(&s.joints_deg, start))
            .fold(f64::INFINITY, f64::min)
    };
    let mut best = (0, f64::INFINITY);
    for (k, (_, t)) in demos.iter().enumerate() {
        let d = dist(t);
        if d < best.1 {
            best = (k, d);
        }
    }
    best.0
}

#[derive(Serialize)]
struct RunJson<'a> {
    demonstration: &'a str,
    samples: usize,
    mode: Mode,
    radius: f64,
    radius_unit: &'static str,
    memory_seed: u64,
    folds: u32,
    /// `None` when the run started at `--start-joints`.
    placement: Option<Placement>,
    report: &'a RunReport,
}

/// Where the run starts: the given joints (checked against the arm), or a placement on the
/// first demonstration (with one demonstration: on it).
fn start_of(
    arm: &ArmModel,
    a: &RunArgs,
    demos: &[(String, Trajectory)],
) -> Result<([f64; MAX_JOINTS], String, Option<Placement>), Failure> {
    if let Some(JointList(q)) = &a.start_joints {
        if q.len() != arm.dof() {
            return Err(Failure::Input(anyhow!(
                "--start-joints needs {} values (the joints of {}), got {}",
                arm.dof(),
                arm.name(),
                q.len()
            )));
        }
        let joints = joint_slots(q);
        if !arm.within_limits(&joints) {
            return Err(Failure::Input(anyhow!(
                "--start-joints {q:?} lies outside the joint limits of {}",
                arm.name()
            )));
        }
        let label = format!(
            "joints {}",
            q.iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(",")
        );
        return Ok((joints, label, None));
    }
    let (_, first) = &demos[0];
    if a.start_index >= first.samples.len() {
        return Err(Failure::Input(anyhow!(
            "--start-index {} is beyond the demonstration's {} samples",
            a.start_index,
            first.samples.len()
        )));
    }
    let placement = Placement {
        start_index: a.start_index,
        offset_deg: a.offset_deg,
        seed: a.offset_seed,
    };
    let joints = placement
        .joints(arm, first)
        .with_context(|| format!("placing the arm at {}", placement.label()))
        .map_err(Failure::Input)?;
    Ok((joints, placement.label(), Some(placement)))
}

/// The report's joint vectors hold every slot a state has (`MAX_JOINTS`); its JSON shows
/// the arm's joints only, as the CSV does.
fn only_the_arms_joints(report: &mut serde_json::Value, dof: usize) {
    let cut = |v: &mut serde_json::Value| {
        if let Some(a) = v.as_array_mut() {
            a.truncate(dof);
        }
    };
    cut(&mut report["start"]);
    if let Some(followed) = report["followed"].as_array_mut() {
        followed.iter_mut().for_each(cut);
    }
    if let Some(trace) = report["trace"].as_array_mut() {
        for step in trace {
            cut(&mut step["query"]);
            cut(&mut step["predicted"]);
        }
    }
}

/// Follows from `start` with any backend.
fn follow_with<B: Backend>(
    backend: &mut B,
    arm: &ArmModel,
    demo: &Trajectory,
    start: [f64; MAX_JOINTS],
    options: &RunOptions,
) -> anyhow::Result<RunReport> {
    backend.begin_run();
    evaluate(arm, demo, start, options, |q| backend.predict(q)).context("following")
}

pub(super) fn run(a: &RunArgs) -> Result<(), Failure> {
    let arm = a.arm.load_for_memory()?;
    let given = a.memory_args.given();
    if !a.in_process && !given.is_empty() {
        return Err(Failure::Input(anyhow!(
            "{} configure the memory that --in-process creates; the daemon memory {} has its \
             own settings (sdmctl stats {}): add --in-process, or leave them out",
            given.join(", "),
            a.memory,
            a.memory
        )));
    }
    let demos = demonstrations(&arm, a)?;
    let (start, start_label, placement) = start_of(&arm, a, &demos)?;
    let (label, demo) = &demos[nearest_demo(&demos, &start)];
    let mut options = RunOptions::for_demo(demo);
    if let Some(n) = a.max_steps {
        options.follow.max_steps = usize::try_from(n).unwrap_or(usize::MAX);
    }
    let mut spec = a.memory_args.single_spec()?.for_arm(&arm);
    let report = if a.in_process {
        let mut memory = InProcess::new(&spec)
            .context("creating the in-process memory")
            .map_err(Failure::Input)?;
        for (l, d) in &demos {
            learn(&mut memory, d)
                .with_context(|| format!("learning {l}"))
                .map_err(Failure::Input)?;
        }
        spec.radius = Some(memory.memory().config().radius);
        follow_with(&mut memory, &arm, demo, start, &options).map_err(Failure::classify)?
    } else {
        let mut backend = DaemonBackend::connect_via(
            &a.daemon.domain_or_default(),
            a.daemon.zenoh_connect.as_deref(),
            &a.memory,
            a.daemon.timeout(),
        )
        .map_err(daemon_failure)?;
        if backend.joints() != arm.dof() {
            return Err(Failure::Input(anyhow!(
                "the memory {} has {} joints and the arm {} has {}",
                a.memory,
                backend.joints(),
                arm.name(),
                arm.dof()
            )));
        }
        spec = sim_arm::daemon::spec_of(backend.client().settings());
        // The radius in force, also where the memory derives it from its data.
        let stats = backend
            .client()
            .stats()
            .map_err(|e| daemon_failure(e.into()))?;
        spec.radius = stats.effective.radius.value;
        follow_with(&mut backend, &arm, demo, start, &options).map_err(daemon_or_classify)?
    };
    if let Some(path) = &a.csv_out {
        write_followed(path, &arm, &report)?;
    }
    if let Some(path) = &a.mcap {
        let counts = sim_arm::mcap_out::write_run(path, &arm, demo, &report)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Runtime)?;
        let total: usize = counts.values().sum();
        eprintln!("sim-arm: {total} messages written to {}", path.display());
    }
    let (mode, radius) = (spec.mode, spec.radius.unwrap_or(f64::NAN));
    if let Some(path) = &a.plot {
        let title = format!(
            "{label} · {} memory, r = {} · start {start_label}",
            mode.as_str(),
            radius,
        );
        write_plot(path, &arm, demo, &report, &title)?;
    }
    if a.json {
        let json = RunJson {
            demonstration: label,
            samples: demo.samples.len(),
            mode,
            radius,
            radius_unit: mode.distance_unit(),
            memory_seed: spec.seed,
            folds: spec.folds,
            placement,
            report: &report,
        };
        let mut value = serde_json::to_value(&json)
            .context("encoding the report as JSON")
            .map_err(Failure::Runtime)?;
        only_the_arms_joints(&mut value["report"], arm.dof());
        let text = serde_json::to_string_pretty(&value)
            .context("encoding the report as JSON")
            .map_err(Failure::Runtime)?;
        print_stdout(&format!("{text}\n"))?;
    } else {
        let mut text = summary(label, demo, mode, radius, &start_label, &report);
        if a.trace {
            text.push_str(&report.trace_text());
        }
        print_stdout(&text)?;
    }
    Ok(())
}

/// The followed states as a CSV trajectory: seq_id 0, index = step (the start is 0), pose by
/// forward kinematics.
fn write_followed(path: &Path, arm: &ArmModel, report: &RunReport) -> Result<(), Failure> {
    let samples = report
        .followed
        .iter()
        .enumerate()
        .map(|(i, q)| {
            let index = u32::try_from(i).unwrap_or(u32::MAX);
            Sample::from_joints(arm, 0, index, f64::NAN, *q)
        })
        .collect::<Result<Vec<_>, _>>()
        .context("forward kinematics of the followed states")
        .map_err(Failure::Runtime)?;
    let t = Trajectory { seq_id: 0, samples };
    write_csv_file(path, std::slice::from_ref(&t), arm)
        .with_context(|| format!("writing {}", path.display()))
        .map_err(Failure::Runtime)?;
    eprintln!("sim-arm: followed states written to {}", path.display());
    Ok(())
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
    start: &str,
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
        start,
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
