//! `sim-arm learn`: stream demonstrations into a daemon's memory.

use anyhow::{Context as _, anyhow};
use clap::Args;
use sim_arm::daemon::DaemonBackend;
use sim_arm::eval::Backend as _;
use sim_arm::{TaskSpec, Trajectory, read_csv_file};

use super::{
    ArmArg, DaemonArgs, DemoSource, Failure, daemon_failure, daemon_or_classify, generate,
};

#[derive(Debug, Args)]
pub(super) struct LearnArgs {
    #[command(flatten)]
    arm: ArmArg,
    #[command(flatten)]
    source: DemoSource,
    /// With --from-csv: which sequence of the file (default: every sequence).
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
    #[command(flatten)]
    daemon: DaemonArgs,
}

pub(super) fn learn(a: &LearnArgs) -> Result<(), Failure> {
    let arm = a.arm.load()?;
    let demos: Vec<(String, Trajectory)> = if let Some(task) = a.source.task {
        let spec = TaskSpec::new(task).with_seq_id(1).with_seed(a.seed);
        vec![(format!("task {task}"), generate(&arm, &spec)?)]
    } else {
        let path = a
            .source
            .from_csv
            .as_deref()
            .ok_or_else(|| Failure::Input(anyhow!("--task or --from-csv is required")))?;
        let all = read_csv_file(path, &arm)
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
        chosen
            .into_iter()
            .map(|t| (format!("{} (seq_id {})", path.display(), t.seq_id), t))
            .collect()
    };
    let domain = a.daemon.domain_or_default();
    let mut backend =
        DaemonBackend::connect(&domain, &a.memory, a.daemon.timeout()).map_err(daemon_failure)?;
    let before = backend
        .client()
        .stats()
        .map_err(|e| daemon_failure(e.into()))?;
    let started = std::time::Instant::now();
    for (label, demo) in &demos {
        let t0 = std::time::Instant::now();
        for sample in &demo.samples {
            if a.realtime {
                let due = std::time::Duration::from_secs_f64(sample.t_s.max(0.0));
                if let Some(wait) = due.checked_sub(t0.elapsed()) {
                    std::thread::sleep(wait);
                }
            }
            backend
                .observe(&sim_arm::eval::sample_to_state(sample))
                .with_context(|| format!("streaming {label} into {}", a.memory))
                .map_err(daemon_or_classify)?;
        }
        backend
            .end_sequence(demo.seq_id)
            .with_context(|| format!("ending {label}"))
            .map_err(daemon_or_classify)?;
    }
    let stats = backend.flush().map_err(daemon_failure)?;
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
