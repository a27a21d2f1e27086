//! `sim-arm record`: a task recorded like a teach-in, written as CSV.

use std::path::PathBuf;

use anyhow::Context as _;
use clap::Args;
use sim_arm::{TaskId, TaskSpec, write_csv_file};

use super::{ArmArg, Failure, generate, parse_non_negative};

#[derive(Debug, Args)]
pub(super) struct RecordArgs {
    #[command(flatten)]
    arm: ArmArg,
    /// Task to record: A (table push), B (wastebin), C (U), D (figure 8), E (beckoning).
    #[arg(long, value_name = "T")]
    task: TaskId,
    /// Output CSV file (`seq_id,i,j1..j6,x,y,z,roll,pitch,yaw`).
    #[arg(long, value_name = "FILE")]
    csv: PathBuf,
    /// Seed of the sampling jitter and the sensor noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Sensor noise, standard deviation per joint in degrees.
    #[arg(long, value_name = "S", default_value_t = TaskSpec::DEFAULT_NOISE_SIGMA_DEG, value_parser = parse_non_negative, allow_negative_numbers = true)]
    noise_deg: f64,
    /// Sequence id of the recording.
    #[arg(long, default_value_t = 1)]
    seq_id: u32,
    /// Recording dead-band in degrees (0 keeps every clock sample).
    #[arg(long, value_name = "D", default_value_t = TaskSpec::DEFAULT_MIN_STEP_DEG, value_parser = parse_non_negative, allow_negative_numbers = true)]
    min_step_deg: f64,
}

pub(super) fn record(a: &RecordArgs) -> Result<(), Failure> {
    let arm = a.arm.load()?;
    let spec = TaskSpec::new(a.task)
        .with_seq_id(a.seq_id)
        .with_seed(a.seed)
        .with_noise_sigma_deg(a.noise_deg)
        .with_min_step_deg(a.min_step_deg);
    let t = generate(&arm, &spec)?;
    write_csv_file(&a.csv, std::slice::from_ref(&t))
        .with_context(|| format!("writing {}", a.csv.display()))
        .map_err(Failure::Runtime)?;
    let duration = t.samples.last().map_or(0.0, |s| s.t_s);
    eprintln!(
        "sim-arm: task {} ({}): {} samples over {duration:.2} s, seq_id {} -> {}",
        a.task,
        a.task.description(),
        t.samples.len(),
        t.seq_id,
        a.csv.display()
    );
    Ok(())
}
