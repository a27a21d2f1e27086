//! `sdmctl create`: its flags, their values and the settings they make.

use clap::ValueEnum;
use sdm_client::{Fallback, JumpPolicy, MemorySettings, Mode, ReadRule, Reallocation, Storage};

use super::stats::{print_stats, stats_json};
use crate::{Cli, Failure, control, outln};

/// The flags of `sdmctl create` (its help text is the `Command` variant's doc comment).
#[derive(Debug, clap::Args)]
pub(crate) struct CreateArgs {
    /// The new memory's name (A-Z a-z 0-9 _ -, at most 48).
    memory: String,
    /// Representation.
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Activation radius: degrees (arithmetic) or bits (binary, sum-code).
    #[arg(long)]
    radius: Option<f64>,
    /// Most hard locations.
    #[arg(long)]
    capacity: Option<u32>,
    /// Minimum active locations after a write.
    #[arg(long)]
    min_active: Option<u32>,
    /// Allocate at a write's address when no location is this close (negative: never).
    #[arg(long, allow_hyphen_values = true)]
    novelty: Option<f64>,
    /// Arithmetic learning rate.
    #[arg(long)]
    learning_rate: Option<f64>,
    /// Datum storage (binary, sum-code).
    #[arg(long, value_enum)]
    storage: Option<StorageArg>,
    /// Read rule.
    #[arg(long, value_enum)]
    read: Option<ReadArg>,
    /// Answer to an empty neighbourhood.
    #[arg(long, value_enum)]
    fallback: Option<FallbackArg>,
    /// Reallocation policy of a full memory.
    #[arg(long, value_enum)]
    reallocation: Option<ReallocationArg>,
    /// RNG seed (default 0).
    #[arg(long)]
    seed: Option<u64>,
    /// Joints of every state, 1..=8 (default 6): a 7-joint arm needs a 7-joint memory.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=8))]
    joints: Option<u32>,
    /// Quantisation of every joint: min,max,resolution in degrees, e.g. -185,185,0.1.
    #[arg(long, value_delimiter = ',', num_args = 1, allow_hyphen_values = true)]
    joint_range: Option<Vec<f64>>,
    /// k of a k-fold memory, 1..=8: follows paths that cross or recur.
    #[arg(long)]
    folds: Option<u32>,
    /// κ of the read p = mean(d) + κ·(q − mean(a)); 0 is the paper's read.
    #[arg(long)]
    read_gain: Option<f64>,
    /// Stream conditioning step (degrees in arithmetic mode, quantisation levels otherwise).
    #[arg(long)]
    min_step: Option<f64>,
    /// Jump limit in the same unit (default: derived from the data).
    #[arg(long)]
    max_step: Option<f64>,
    /// What a jump does.
    #[arg(long, value_enum)]
    jump: Option<JumpArg>,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ModeArg {
    Arithmetic,
    Binary,
    SumCode,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum StorageArg {
    SingleBit,
    Counters,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ReadArg {
    Mean,
    Majority,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum FallbackArg {
    Nearest,
    None,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum JumpArg {
    Flag,
    Clamp,
    Refuse,
}
#[derive(Debug, Clone, Copy, ValueEnum)]
enum ReallocationArg {
    Random,
    LeastRecentlyUsed,
}

/// `sdmctl create`: prints the new memory's statistics.
pub(crate) fn create(cli: &Cli, args: &CreateArgs) -> Result<(), Failure> {
    let CreateArgs {
        memory,
        mode,
        radius,
        capacity,
        min_active,
        novelty,
        learning_rate,
        storage,
        read,
        fallback,
        reallocation,
        seed,
        joints,
        joint_range,
        folds,
        read_gain,
        min_step,
        max_step,
        jump,
    } = args;
    let joint_range = match joint_range.as_deref() {
        None => None,
        Some([a, b, c]) => Some((*a, *b, *c)),
        Some(other) => {
            return Err(Failure {
                code: 2,
                error: anyhow::anyhow!(
                    "--joint-range takes min,max,resolution (three numbers), got {} values",
                    other.len()
                ),
                answered: false,
            });
        }
    };
    let settings = MemorySettings {
        mode: mode.map(|m| match m {
            ModeArg::Arithmetic => Mode::Arithmetic,
            ModeArg::Binary => Mode::Binary,
            ModeArg::SumCode => Mode::SumCode,
        }),
        radius: *radius,
        capacity: *capacity,
        min_active: *min_active,
        novelty: *novelty,
        learning_rate: *learning_rate,
        storage: storage.map(|s| match s {
            StorageArg::SingleBit => Storage::SingleBit,
            StorageArg::Counters => Storage::Counters,
        }),
        read: read.map(|r| match r {
            ReadArg::Mean => ReadRule::Mean,
            ReadArg::Majority => ReadRule::Majority,
        }),
        fallback: fallback.map(|f| match f {
            FallbackArg::Nearest => Fallback::Nearest,
            FallbackArg::None => Fallback::None,
        }),
        reallocation: reallocation.map(|r| match r {
            ReallocationArg::Random => Reallocation::Random,
            ReallocationArg::LeastRecentlyUsed => Reallocation::LeastRecentlyUsed,
        }),
        seed: *seed,
        joints: *joints,
        joint_range,
        per_joint: Vec::new(),
        folds: *folds,
        read_gain: *read_gain,
        min_step: *min_step,
        max_step: *max_step,
        jump: jump.map(|j| match j {
            JumpArg::Flag => JumpPolicy::Flag,
            JumpArg::Clamp => JumpPolicy::Clamp,
            JumpArg::Refuse => JumpPolicy::Refuse,
        }),
    };
    let stats = control(cli)?.create(memory, &settings)?;
    if cli.json {
        outln!("{}", stats_json(memory, &stats));
    } else {
        outln!("memory {memory} created");
        print_stats(false, memory, &stats);
    }
    Ok(())
}
