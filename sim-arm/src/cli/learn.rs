//! `sim-arm learn`: stream demonstrations into a daemon's memory, creating it when it does
//! not exist; every row is checked before anything is streamed, and a refusal by the daemon
//! fails the command.

use anyhow::{Context as _, anyhow};
use clap::Args;
use sdm_service::engine::{DATUM_FIELDS, DEFAULT_FIELDS, FIELD_NAMES, FieldRange};
use sim_arm::daemon::{DaemonBackend, DaemonError};
use sim_arm::eval::{Backend as _, MemorySpec, sample_to_state};
use sim_arm::{ArmModel, TASK_JOINTS, TaskSpec, Trajectory, read_csv_file};

use super::{
    ArmArg, BagArgs, DaemonArgs, DemoSource, Failure, MemoryArgs, bag_demos, daemon_failure,
    daemon_or_classify, generate,
};

#[derive(Debug, Args)]
pub(super) struct LearnArgs {
    #[command(flatten)]
    arm: ArmArg,
    #[command(flatten)]
    source: DemoSource,
    #[command(flatten)]
    bag: BagArgs,
    /// The sequence id to learn under (--from-csv: the sequence of the file to learn, kept
    /// under its id) [default: a fresh one per sequence, printed].
    #[arg(long, value_name = "N")]
    seq_id: Option<u32>,
    /// With --task: seed of the recording.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The memory to learn into.
    #[arg(long, value_name = "NAME", default_value = sdm_client::DEFAULT_MEMORY)]
    memory: String,
    /// Stream at the recording's own pace (its sample times) instead of as fast as possible.
    #[arg(long)]
    realtime: bool,
    /// Settings of the memory when it does not exist yet (it is then created); a memory that
    /// exists must have these settings.
    #[command(flatten)]
    memory_args: MemoryArgs,
    #[command(flatten)]
    daemon: DaemonArgs,
}

/// The demonstrations to learn, with a label each.
fn demonstrations(arm: &ArmModel, a: &LearnArgs) -> Result<Vec<(String, Trajectory)>, Failure> {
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
    let chosen: Vec<Trajectory> = all
        .into_iter()
        .filter(|t| a.seq_id.is_none_or(|id| t.seq_id == id))
        .collect();
    if chosen.is_empty() {
        return Err(Failure::Input(anyhow!(
            "{} holds no matching sequence",
            path.display()
        )));
    }
    Ok(chosen
        .into_iter()
        .map(|t| {
            (
                format!("{} (seq_id {} of the file)", path.display(), t.seq_id),
                t,
            )
        })
        .collect())
}

/// The field ranges of a daemon memory: the engine's defaults, with the memory's joint
/// quantisation where it has one.
fn field_ranges(settings: &sdm_client::MemorySettings) -> [FieldRange; DATUM_FIELDS] {
    let mut fields = DEFAULT_FIELDS;
    let joints = settings.joints.map_or(TASK_JOINTS, |n| n as usize);
    for (j, f) in fields.iter_mut().take(joints).enumerate() {
        let range = settings
            .per_joint
            .get(j)
            .copied()
            .flatten()
            .or(settings.joint_range);
        if let Some((min, max, resolution)) = range {
            *f = FieldRange::new(min, max, resolution);
        }
    }
    fields
}

/// Every sample within the arm's joint limits and the memory's ranges, or why not.
fn check_rows(
    arm: &ArmModel,
    fields: &[FieldRange; DATUM_FIELDS],
    demos: &[(String, Trajectory)],
) -> Result<(), Failure> {
    for (label, d) in demos {
        for s in &d.samples {
            let at = || format!("{label}, i = {}", s.index);
            for (j, (joint, &q)) in arm.joints().iter().zip(&s.joints_deg).enumerate() {
                if !(joint.min_deg..=joint.max_deg).contains(&q) {
                    return Err(Failure::Input(anyhow!(
                        "{}: {} = {q} lies outside the joint limits of {} ([{}, {}] deg); \
                         nothing was streamed",
                        at(),
                        FIELD_NAMES[j],
                        arm.name(),
                        joint.min_deg,
                        joint.max_deg
                    )));
                }
            }
            let values = sample_to_state(s).values();
            for ((name, f), v) in FIELD_NAMES.iter().zip(fields).zip(values) {
                if !(f.min..=f.max).contains(&v) {
                    return Err(Failure::Input(anyhow!(
                        "{}: {name} = {v} lies outside the memory's range [{}, {}]; nothing \
                         was streamed",
                        at(),
                        f.min,
                        f.max
                    )));
                }
            }
        }
    }
    Ok(())
}

/// Refuses to learn into an existing memory whose settings differ from those given.
fn check_settings(
    name: &str,
    have: &sdm_client::MemorySettings,
    given: &[&str],
    spec: &MemorySpec,
) -> Result<(), Failure> {
    let have = sim_arm::daemon::spec_of(have);
    let show = |v: Option<f64>| v.map_or_else(|| "the default".to_owned(), |v| v.to_string());
    let checks: [(&str, bool, String, String); 8] = [
        (
            "--mode",
            have.mode == spec.mode,
            have.mode.as_str().to_owned(),
            spec.mode.as_str().to_owned(),
        ),
        (
            "--radius",
            have.radius == spec.radius,
            show(have.radius),
            show(spec.radius),
        ),
        (
            "--memory-seed",
            have.seed == spec.seed,
            have.seed.to_string(),
            spec.seed.to_string(),
        ),
        (
            "--folds",
            have.folds == spec.folds,
            have.folds.to_string(),
            spec.folds.to_string(),
        ),
        (
            "--read-gain",
            have.read_gain == spec.read_gain,
            show(have.read_gain),
            show(spec.read_gain),
        ),
        (
            "--min-step",
            have.min_step == spec.min_step,
            show(have.min_step),
            show(spec.min_step),
        ),
        (
            "--max-step",
            have.max_step == spec.max_step,
            show(have.max_step),
            show(spec.max_step),
        ),
        (
            "--jump",
            have.jump == spec.jump,
            format!("{:?}", have.jump),
            format!("{:?}", spec.jump),
        ),
    ];
    let differ: Vec<String> = checks
        .iter()
        .filter(|(flag, same, _, _)| given.contains(flag) && !same)
        .map(|(flag, _, h, w)| format!("{} {h} (asked {w})", &flag[2..]))
        .collect();
    if differ.is_empty() {
        Ok(())
    } else {
        Err(Failure::Input(anyhow!(
            "memory {name} exists with other settings: {}; drop it (sdmctl) or learn into \
             another memory",
            differ.join(", ")
        )))
    }
}

/// A sequence id no other demonstration of the memory uses, handed out by the daemon.
fn fresh_seq_id(backend: &mut DaemonBackend) -> Result<u32, Failure> {
    backend
        .client()
        .new_sequence()
        .context("asking the daemon for a fresh seq_id")
        .map_err(Failure::Runtime)
}

pub(super) fn learn(a: &LearnArgs) -> Result<(), Failure> {
    let arm = a.arm.load_for_memory()?;
    let mut demos = demonstrations(&arm, a)?;
    let domain = a.daemon.domain_or_default();
    let given = a.memory_args.given();
    let spec = a.memory_args.single_spec()?.for_arm(&arm);
    // Before anything talks to a daemon: every row within the arm's limits and the ranges
    // of the memory these settings would create (checked again against the memory's own
    // ranges once it is known).
    check_rows(
        &arm,
        &field_ranges(&sim_arm::daemon::settings(&spec)),
        &demos,
    )?;

    // The memory: created when missing, else checked against the settings given.
    let zenoh = a.daemon.zenoh_connect.as_deref();
    let mut control = sim_arm::daemon::control(&domain, zenoh, a.daemon.timeout())
        .map_err(|e| daemon_failure(e.into()))?;
    let exists = control
        .list()
        .map_err(|e| daemon_failure(e.into()))?
        .contains(&a.memory);
    if !exists {
        let settings = sim_arm::daemon::settings(&spec);
        control
            .create(&a.memory, &settings)
            .map_err(|e| daemon_failure(e.into()))?;
        eprintln!(
            "sim-arm: created memory {} ({} r = {})",
            a.memory,
            spec.mode.as_str(),
            spec.radius
                .map_or_else(|| "derived from the data".to_owned(), |r| r.to_string())
        );
    }
    let mut backend = DaemonBackend::connect_via(&domain, zenoh, &a.memory, a.daemon.timeout())
        .map_err(daemon_failure)?;
    let settings = backend.client().settings().clone();
    if backend.joints() != arm.dof() {
        return Err(Failure::Input(anyhow!(
            "the memory {} has {} joints and the arm {} has {}: a memory keeps the joint count \
             it was created with (learn into another --memory); nothing was streamed",
            a.memory,
            backend.joints(),
            arm.name(),
            arm.dof()
        )));
    }
    if exists {
        check_settings(&a.memory, &settings, &given, &spec)?;
    }
    check_rows(&arm, &field_ranges(&settings), &demos)?;

    // Sequence ids: the one given, or a fresh one per demonstration.
    for (label, demo) in &mut demos {
        let id = match a.seq_id {
            Some(id) => id,
            None => fresh_seq_id(&mut backend)?,
        };
        demo.seq_id = id;
        for s in &mut demo.samples {
            s.seq_id = id;
        }
        label.push_str(&format!(" as seq_id {id}"));
    }

    let before = backend
        .client()
        .stats()
        .map_err(|e| daemon_failure(e.into()))?;
    let started = std::time::Instant::now();
    for (label, demo) in &demos {
        let t0 = std::time::Instant::now();
        for sample in &demo.samples {
            if a.realtime && sample.t_s.is_finite() {
                let due = std::time::Duration::from_secs_f64(sample.t_s.max(0.0));
                if let Some(wait) = due.checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            backend
                .observe(&sample_to_state(sample))
                .with_context(|| format!("streaming {label} into {}", a.memory))
                .map_err(daemon_or_classify)?;
        }
        backend
            .end_sequence(demo.seq_id)
            .with_context(|| format!("ending {label}"))
            .map_err(daemon_or_classify)?;
    }
    let stats = backend
        .flush()
        .context("the final flush")
        .map_err(|e| refused_or_failure(e, &a.memory))?;
    let refused = stats.errors_refused.saturating_sub(before.errors_refused);
    let lost = stats.stream_lost.saturating_sub(before.stream_lost);
    if refused > 0 || lost > 0 {
        return Err(Failure::Runtime(anyhow!(
            "memory {}: the daemon refused {refused} and lost {lost} of the streamed samples \
             (stats errors_refused / stream_lost); the demonstration is incomplete",
            a.memory
        )));
    }
    let samples: usize = demos.iter().map(|(_, d)| d.samples.len()).sum();
    eprintln!(
        "sim-arm: learned {samples} samples of {} into memory {} on domain {domain} in {:.2} s: \
         {} writes (+{}), {} locations, durable up to operation {}",
        demos
            .iter()
            .map(|(l, _)| l.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        a.memory,
        started.elapsed().as_secs_f64(),
        stats.writes,
        stats.writes - before.writes,
        stats.locations,
        stats.durable_seq
    );
    Ok(())
}

/// A failed flush: the daemon's reasons (refused or lost samples) are printed with it.
fn refused_or_failure(e: anyhow::Error, memory: &str) -> Failure {
    let bad_input = e.chain().any(|c| {
        c.downcast_ref::<DaemonError>()
            .is_some_and(DaemonError::is_bad_input)
    });
    let e = e.context(format!("learning into memory {memory}"));
    if bad_input {
        Failure::Input(e)
    } else {
        Failure::Runtime(e)
    }
}
