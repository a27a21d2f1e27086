//! The `sdm-bench` command line.

use clap::{Parser, Subcommand};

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
    /// What to measure.
    #[command(subcommand)]
    pub command: Command,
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
}

/// Runs the parsed command.
pub fn run(cli: &Cli) -> anyhow::Result<()> {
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
    }
}
