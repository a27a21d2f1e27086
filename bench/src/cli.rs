//! The `sdm-bench` command line.

use clap::{Parser, Subcommand};
use sdm_service::engine::simd::{self, Level};

use crate::bare::BareArgs;
use crate::durability::DurabilityArgs;
use crate::engine::EngineArgs;
use crate::fuzz::FuzzArgs;
use crate::ipc::IpcArgs;
use crate::kanerva::KanervaArgs;
use crate::load::{LoadArgs, WorkerArgs};
use crate::looprate::LoopArgs;
use crate::remote::{EchoArgs, RemoteArgs};
use crate::timeouts::TimeoutArgs;

/// Exit status: success.
pub const EXIT_OK: u8 = 0;
/// Exit status: a benchmark failed (the daemon did not start, an IPC or storage error, …).
pub const EXIT_FAILED: u8 = 1;
/// Exit status: bad usage (clap's own status for an unknown option or a bad value).
pub const EXIT_USAGE: u8 = 2;

/// The `sdm-bench` command line.
#[derive(Debug, Parser)]
#[command(
    name = "sdm-bench",
    version,
    about = "Benchmarks of sdm: the engine per mode and size, IPC round trips through sdmd, \
             durable writes and recovery, and the Kanerva textbook workload.",
    after_help = "Output: a table by default; --json prints JSON Lines (one object per line).\n\
\n\
Exit status:\n  0  done\n  1  a benchmark failed (the cause is printed)\n  2  bad usage"
)]
pub struct Cli {
    /// Cap the engine's SIMD dispatch at this level (as the environment variable SDM_SIMD
    /// does; a private sdmd inherits it). Levels above what the CPU has change nothing: the
    /// level in force is printed in the header and the JSON.
    #[arg(long, global = true, value_enum, value_name = "LEVEL")]
    pub simd: Option<SimdCap>,
    /// What to measure.
    #[command(subcommand)]
    pub command: Command,
}

/// A dispatch level for `--simd`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SimdCap {
    /// Portable code at the target's baseline instruction set.
    Scalar,
    /// AVX2.
    Avx2,
    /// AVX-512 (the most the engine uses).
    Avx512,
}

impl From<SimdCap> for Level {
    fn from(c: SimdCap) -> Self {
        match c {
            SimdCap::Scalar => Level::Scalar,
            SimdCap::Avx2 => Level::Avx2,
            SimdCap::Avx512 => Level::Avx512,
        }
    }
}

impl Command {
    /// Whether the output is a table for people (which opens with the machine header; JSON
    /// rows carry the same facts as keys, and the spawned helpers print no header).
    fn prints_header(&self) -> bool {
        match self {
            Command::Engine(a) => !a.json,
            Command::Ipc(a) => !a.json,
            Command::Remote(a) => !a.json,
            Command::Durability(a) => !a.json,
            Command::Kanerva(a) => !a.json,
            Command::Fuzz(a) => !a.json,
            Command::Load(a) => !a.json,
            Command::Loop(a) => !a.json,
            Command::Timeouts(a) => !a.json,
            Command::LoadWorker(_) | Command::ZenohEcho(_) | Command::IpcBare(_) => false,
        }
    }
}

/// The benchmarks.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Engine predict and write latency per mode, in process.
    Engine(EngineArgs),
    /// Predict round trips and streamed-write throughput through a private sdmd.
    Ipc(IpcArgs),
    /// Predict round trip and stream throughput over Zenoh on loopback beside shared memory,
    /// in the same run against the same daemon.
    Remote(RemoteArgs),
    /// Durable write throughput (daemon and DurableMemory) and recovery time.
    Durability(DurabilityArgs),
    /// Kanerva's textbook workload on KanervaMemory (our side of bench/peer).
    Kanerva(KanervaArgs),
    /// Random and field-by-field mutated payloads into every service of a private sdmd;
    /// every answer checked against the wire contract.
    Fuzz(FuzzArgs),
    /// Many client processes predicting at full rate plus a streaming writer: fairness,
    /// status latency and leaks; or connect/disconnect cycles (--cycles).
    Load(LoadArgs),
    /// A controller's pattern: one predict per tick at a fixed rate, idle in between,
    /// beside the back-to-back round trip of the same run.
    Loop(LoopArgs),
    /// How far past its timeout a call returns when the daemon is paused, dead or absent,
    /// in both wait modes.
    Timeouts(TimeoutArgs),
    /// One predicting client of `load` (spawned by it).
    #[command(hide = true)]
    LoadWorker(WorkerArgs),
    /// The Zenoh echo queryable of `remote`'s zenoh-raw row (spawned by it).
    #[command(hide = true)]
    ZenohEcho(EchoArgs),
    /// The bare iceoryx2 echo server of `ipc`'s floor (spawned by it).
    #[command(hide = true)]
    IpcBare(BareArgs),
}

/// Runs the parsed command, after fixing the SIMD dispatch level (`--simd`, else
/// `SDM_SIMD`) and printing the machine header above a table.
pub fn run(cli: &Cli) -> anyhow::Result<()> {
    // A misspelt SDM_SIMD would otherwise be ignored silently by the engine.
    let env_cap = simd::cap_from_env()?;
    match cli.simd {
        Some(cap) => {
            simd::set_cap(cap.into())?;
        }
        None => {
            if let Some(cap) = env_cap {
                simd::set_cap(cap)?;
            }
        }
    }
    if cli.command.prints_header() {
        println!("{}", crate::report::machine_header());
    }
    match &cli.command {
        Command::Engine(a) => crate::engine::run(a),
        Command::Ipc(a) => crate::ipc::run(a),
        Command::Remote(a) => crate::remote::run(a),
        Command::Durability(a) => crate::durability::run(a),
        Command::Kanerva(a) => crate::kanerva::run(a),
        Command::Fuzz(a) => crate::fuzz::run(a),
        Command::Load(a) => crate::load::run(a),
        Command::Loop(a) => crate::looprate::run(a),
        Command::Timeouts(a) => crate::timeouts::run(a),
        Command::LoadWorker(a) => crate::load::worker(a),
        Command::ZenohEcho(a) => crate::remote::echo(a),
        Command::IpcBare(a) => crate::bare::serve(a),
    }
}
