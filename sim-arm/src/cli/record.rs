//! `sim-arm record`: a task recorded like a teach-in, written as CSV.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use sim_arm::mcap_out::write_recording;
use sim_arm::{TaskId, TaskSpec, Trajectory, Variation, write_csv_file};

use super::{ArmArg, Failure, generate, parse_non_negative};

#[derive(Debug, Args)]
pub(super) struct RecordArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Task to record: A (table push), B (wastebin), C (U), D (figure 8), E (beckoning), or a
    /// planar shape drawn in S2 and E1: planar:angle, planar:N, planar:S, planar:W,
    /// planar:spiral, planar:hook, planar:L, planar:Z, planar:zigzag.
    #[arg(long, value_name = "T")]
    task: TaskId,
    /// Output CSV file (`seq_id,i,j1..j6,x,y,z,roll,pitch,yaw`).
    #[arg(long, value_name = "FILE", required_unless_present = "mcap")]
    csv: Option<PathBuf>,
    /// Also (or instead) write the recording as MCAP: ROS 2 JointState and PoseStamped
    /// messages (see the README, "Your own robot").
    #[arg(long, value_name = "FILE.mcap")]
    mcap: Option<PathBuf>,
    /// Seed of the sampling jitter and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sensor noise, standard deviation per joint in degrees.
    #[arg(long, value_name = "S", default_value_t = TaskSpec::DEFAULT_NOISE_SIGMA_DEG, value_parser = parse_non_negative, allow_negative_numbers = true)]
    noise_deg: f64,
    /// Sequence id of the recording.
    #[arg(long, default_value_t = 1)]
    seq_id: u32,
    /// Recording dead-band in degrees (0 keeps every clock sample) [default: 2 at the
    /// paper's rate, 0 with --rate-hz: a controller logs every tick].
    #[arg(long, value_name = "D", value_parser = parse_non_negative, allow_negative_numbers = true)]
    min_step_deg: Option<f64>,
    /// Sample at this fixed rate, like a controller's log [default: the paper's 6–10 Hz
    /// with jitter].
    #[arg(long, value_name = "HZ", value_parser = parse_rate)]
    rate_hz: Option<f64>,
    /// Record this many demonstrations, each its own seq_id (from --seq-id on), recording
    /// seed (from --seed on) and human-like variation of start, speed and shape.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=1000))]
    demos: u32,
    /// Seed of the human-like variation (implied, seed 0, by --demos N > 1).
    #[arg(long, value_name = "SEED")]
    variation: Option<u64>,
    /// How takes vary: `absolute` (starts 3° apart, shape 2°, speed ±25 %) or `human`
    /// (fractions of the motion: starts up to 25 % of its extent away, shape 10 %,
    /// durations ×0.5–×2, minimum-jerk strokes; see sim-arm/VARIATION.md).
    #[arg(long, value_enum, default_value_t = VariationModel::Absolute)]
    variation_model: VariationModel,
    /// Scale the task's joint path about its goal by F, in (0, 10]: q' = goal + F·(q − goal).
    /// The take keeps its duration and timing; sensor noise stays absolute.
    #[arg(long, value_name = "F", default_value_t = 1.0, value_parser = parse_scale)]
    scale: f64,
}

/// The variation models of `--variation-model`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(super) enum VariationModel {
    /// A few degrees, the same for every motion (`Variation::new`).
    Absolute,
    /// Fractions of the motion (`Variation::human`).
    Human,
}

impl VariationModel {
    /// The variation of this model with this seed.
    pub(super) fn variation(self, seed: u64) -> Variation {
        match self {
            Self::Absolute => Variation::new(seed),
            Self::Human => Variation::human(seed),
        }
    }
}

/// A path scale: finite, in (0, 10].
pub(super) fn parse_scale(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= TaskSpec::MAX_SCALE {
        Ok(v)
    } else {
        Err(format!(
            "{s} is not a scale in (0, {}]",
            TaskSpec::MAX_SCALE
        ))
    }
}

/// A sampling rate: finite, positive, at most 100 kHz.
pub(super) fn parse_rate(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v > 0.0 && v <= 100_000.0 {
        Ok(v)
    } else {
        Err(format!("{s} is not a rate in (0, 100000] Hz"))
    }
}

/// The recording spec of `task` with a rate and a variation as `record` takes them: the
/// paper's jittered 6–10 Hz and 2° dead-band by default, a fixed rate and no dead-band with
/// `rate_hz`.
pub(super) fn recording_spec(
    task: TaskId,
    seed: u64,
    rate_hz: Option<f64>,
    min_step_deg: Option<f64>,
) -> TaskSpec {
    let mut spec = TaskSpec::new(task).with_seed(seed);
    if let Some(hz) = rate_hz {
        spec = spec.with_rate_hz(hz, hz).with_min_step_deg(0.0);
    }
    if let Some(d) = min_step_deg {
        spec = spec.with_min_step_deg(d);
    }
    spec
}

pub(super) fn record(a: &RecordArgs) -> Result<(), Failure> {
    let arm = a.arm.load()?;
    let mut spec = recording_spec(a.task, a.seed, a.rate_hz, a.min_step_deg)
        .with_seq_id(a.seq_id)
        .with_noise_sigma_deg(a.noise_deg)
        .with_scale(a.scale);
    if let Some(v) = a.variation {
        spec = spec.with_variation(a.variation_model.variation(v));
    } else if a.variation_model == VariationModel::Human {
        spec = spec.with_variation(Variation::human(0));
    }
    let demos = if a.demos == 1 {
        vec![generate(&arm, &spec)?]
    } else {
        spec.generate_demos(&arm, a.demos)
            .map_err(|e| anyhow::Error::new(e).context(format!("recording task {}", a.task)))
            .map_err(Failure::Runtime)?
    };
    if let Some(path) = &a.csv {
        write_csv_file(path, &demos, &arm)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Runtime)?;
    }
    if let Some(path) = &a.mcap {
        write_recording(path, &arm, &demos)
            .with_context(|| format!("writing {}", path.display()))
            .map_err(Failure::Runtime)?;
    }
    let written: Vec<String> = [&a.csv, &a.mcap]
        .into_iter()
        .flatten()
        .map(|p| p.display().to_string())
        .collect();
    let written = written.join(", ");
    let duration = |t: &Trajectory| t.samples.last().map_or(0.0, |s| s.t_s);
    if !sim_arm::has_pa10_kinematics(&arm) {
        eprintln!(
            "sim-arm: {} is not the PA10-6C: task {} is the PA10-6C's joint path carried \
             over joint by joint, by fraction of each joint's range (see TaskId, \"Other \
             arms\"); to teach your own task, record it and learn --from-bag or --from-csv",
            arm.name(),
            a.task
        );
    }
    if let [t] = demos.as_slice() {
        eprintln!(
            "sim-arm: task {} ({}): {} samples over {:.2} s, seq_id {} -> {}",
            a.task,
            a.task.description(),
            t.samples.len(),
            duration(t),
            t.seq_id,
            written
        );
    } else {
        let lens: Vec<usize> = demos.iter().map(|t| t.samples.len()).collect();
        let secs: Vec<f64> = demos.iter().map(duration).collect();
        eprintln!(
            "sim-arm: task {} ({}): {} demonstrations, seq_id {}..={}, {}–{} samples over \
             {:.2}–{:.2} s -> {}",
            a.task,
            a.task.description(),
            demos.len(),
            demos.first().map_or(0, |t| t.seq_id),
            demos.last().map_or(0, |t| t.seq_id),
            lens.iter().min().unwrap_or(&0),
            lens.iter().max().unwrap_or(&0),
            secs.iter().copied().fold(f64::INFINITY, f64::min),
            secs.iter().copied().fold(0.0, f64::max),
            written
        );
    }
    Ok(())
}
