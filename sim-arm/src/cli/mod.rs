//! The command line: argument parsing, output formats and exit codes, over the library.
//!
//! Commands that use a memory (`run`, `table1`, `learn`, `demo`) are written against
//! [`sim_arm::eval::Backend`] / [`sim_arm::eval::BackendFactory`]: `--in-process` selects the engine in this
//! process ([`sim_arm::eval::InProcessFactory`]), otherwise memories live in a running `sdmd`
//! ([`sim_arm::daemon::DaemonFactory`], [`sim_arm::daemon::DaemonBackend`]) — the one named by `--domain`, or for `demo` and
//! `table1` a private daemon started for the command. One file per subcommand.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand, ValueEnum};
use sdm_service::engine::{JumpPolicy, Mode};
use sdm_service::launch::{Sdmd, SdmdBuilder, find_sdmd};
use sim_arm::daemon::DaemonError;
use sim_arm::eval::{InProcessError, MemorySpec};
use sim_arm::{ArmModel, ChainEnds, TaskError, TaskId, TaskSpec, Trajectory};

const EXIT_CODES: &str = "\
Exit codes:
  0  success
  1  runtime failure (a file could not be written, the memory failed, …)
  2  usage error or bad input (unknown option or task, NaN or out-of-range numbers,
     missing or malformed CSV or arm file)

Units: joints in degrees, positions in metres, roll/pitch/yaw in degrees. The activation
radius is in the memory mode's unit: arithmetic — degrees (Euclidean over the joints);
binary — bits (Hamming over natural-binary joint codes); sum-code — bits (0.1° joint steps,
summed over the joints).";

/// A simulated PA10-6C arm with the tasks of Jockel, Lindner & Zhang (2009), following them
/// from a sparse distributed memory.
#[derive(Debug, Parser)]
#[command(name = "sim-arm", version, after_help = EXIT_CODES)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

mod demo;
mod fk;
mod generalise;
mod learn;
mod record;
mod run;
mod table1;

#[derive(Debug, Subcommand)]
enum Command {
    /// Forward kinematics: print the tool pose of a joint vector as JSON.
    Fk(fk::FkArgs),
    /// Record a task (plan, sample at 6–10 Hz or --rate-hz, with noise; --demos N varied
    /// takes) and write it as CSV.
    Record(record::RecordArgs),
    /// Follow a learnt demonstration in closed loop (a daemon's memory, or --in-process a
    /// fresh in-process memory that learns it first).
    Run(run::RunArgs),
    /// Stream demonstrations into a daemon's memory (created when missing); returns once all
    /// of it is durable, fails if any sample was refused.
    Learn(learn::LearnArgs),
    /// Learn tasks A-C, follow each from perturbed starts, print the results, write plots.
    Demo(demo::DemoArgs),
    /// The paper's Table I: tasks A–C × modes × radii 10 and 30, ours beside the paper's.
    Table1(table1::Table1Args),
    /// Leave-one-out over several human-like demonstrations per task: every mode beside
    /// nearest-demonstration replay and the time-aligned mean (in this process).
    Generalise(generalise::GeneraliseArgs),
}

#[derive(Debug, Args)]
struct ArmArg {
    /// Arm model: a URDF (robot.urdf; xacro must be expanded first) or a TOML file (DH rows,
    /// limits, speeds, tool); default: the built-in PA10-6C.
    #[arg(long, value_name = "FILE")]
    arm: Option<PathBuf>,
    /// URDF: the chain's base link [default: the root link].
    #[arg(long, value_name = "LINK", requires = "arm")]
    base_link: Option<String>,
    /// URDF: the chain's tip link [default: the end of the serial chain from the base, where
    /// it branches (a hand with fingers) or ends].
    #[arg(long, value_name = "LINK", requires = "arm")]
    tip_link: Option<String>,
}

/// Whether an arm file is URDF (XML) rather than TOML: its first character is `<`.
fn is_xml(text: &str) -> bool {
    text.trim_start_matches('\u{feff}')
        .trim_start()
        .starts_with('<')
}

impl ArmArg {
    fn load(&self) -> Result<ArmModel, Failure> {
        let Some(path) = &self.arm else {
            return Ok(ArmModel::pa10_6c());
        };
        let context = || format!("loading the arm model {}", path.display());
        let text = std::fs::read_to_string(path)
            .with_context(context)
            .map_err(Failure::Input)?;
        if is_xml(&text) {
            let ends = ChainEnds {
                base: self.base_link.clone(),
                tip: self.tip_link.clone(),
            };
            return ArmModel::from_urdf_str(&text, &ends)
                .with_context(context)
                .map_err(Failure::Input);
        }
        if self.base_link.is_some() || self.tip_link.is_some() {
            return Err(Failure::Input(anyhow::anyhow!(
                "--base-link and --tip-link choose a URDF chain; {} is a TOML arm",
                path.display()
            )));
        }
        ArmModel::from_toml_str(&text)
            .with_context(context)
            .map_err(Failure::Input)
    }

    /// The arm, for a command that gives its joints to a memory (a memory has as many
    /// joints as its arm: 1 to [`sim_arm::MAX_JOINTS`]).
    fn load_for_memory(&self) -> Result<ArmModel, Failure> {
        self.load()
    }
}

/// Where a daemon-backed memory lives.
#[derive(Debug, Args)]
struct DaemonArgs {
    /// The domain of a running sdmd (default for learn and run: sdm; demo and table1 start a
    /// private daemon when this is not given).
    #[arg(long, value_name = "NAME")]
    domain: Option<String>,
    /// The sdmd binary for a private daemon (default: next to sim-arm, else on PATH).
    #[arg(long, value_name = "FILE")]
    sdmd: Option<PathBuf>,
    /// How long to wait for each answer of the daemon, in milliseconds.
    #[arg(long, value_name = "MS", default_value_t = 10_000)]
    timeout_ms: u64,
    /// learn and run: reach the daemon over Zenoh at this endpoint (its --zenoh-listen,
    /// e.g. tcp/192.0.2.7:7447) instead of shared memory; give its --domain too.
    #[arg(long, value_name = "ENDPOINT")]
    zenoh_connect: Option<String>,
}

impl DaemonArgs {
    fn timeout(&self) -> std::time::Duration {
        std::time::Duration::from_millis(self.timeout_ms)
    }

    /// The domain to use: the given one, or a private daemon's (returned to keep it alive).
    fn domain_or_private(&self) -> Result<(String, Option<Sdmd>), Failure> {
        if let Some(d) = &self.domain {
            return Ok((d.clone(), None));
        }
        let sdmd = find_sdmd(self.sdmd.as_deref()).map_err(|e| Failure::Runtime(e.into()))?;
        let daemon = SdmdBuilder::new(sdmd)
            .env("RUST_LOG", "warn")
            .spawn()
            .map_err(|e| {
                Failure::Runtime(anyhow::Error::new(e).context("starting a private sdmd"))
            })?;
        Ok((daemon.domain().to_owned(), Some(daemon)))
    }

    fn domain_or_default(&self) -> String {
        self.domain
            .clone()
            .unwrap_or_else(|| sdm_client::DEFAULT_DOMAIN.to_owned())
    }
}

fn daemon_failure(e: DaemonError) -> Failure {
    if e.is_bad_input() {
        Failure::Input(e.into())
    } else {
        Failure::Runtime(e.into())
    }
}

/// Which tasks and modes a multi-memory command covers, and the recordings' seed.
#[derive(Debug, Args)]
struct GridArgs {
    /// Tasks, comma-separated [default: A,B,C; demo --folds K > 1: A,B,C,D,E].
    #[arg(long, value_name = "T", value_delimiter = ',')]
    tasks: Vec<TaskId>,
    /// Modes, comma-separated.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "arithmetic,binary,sum-code"
    )]
    modes: Vec<ModeArg>,
    /// Seed of the recordings.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

impl GridArgs {
    /// The tasks given, or `default` when none were.
    fn tasks_or(&self, default: &[TaskId]) -> Vec<TaskId> {
        if self.tasks.is_empty() {
            default.to_vec()
        } else {
            self.tasks.clone()
        }
    }
}

/// Where the demonstration comes from.
#[derive(Debug, Args)]
#[group(required = true, multiple = false)]
struct DemoSource {
    /// Record this task (default recording: seed 0, default noise and dead-band).
    #[arg(long, value_name = "T")]
    task: Option<TaskId>,
    /// Read the demonstration from a CSV file (see `record`).
    #[arg(long, value_name = "FILE")]
    from_csv: Option<PathBuf>,
    /// Read the demonstrations from a rosbag2 recording: a bag directory (metadata.yaml and
    /// its *.mcap or *.db3 files) or one data file; repeatable, one bag per take or several
    /// takes in one bag, split where the arm rests (see --rest-s).
    #[arg(long, value_name = "BAG")]
    from_bag: Vec<PathBuf>,
}

/// How a rosbag2 recording is read (with --from-bag).
#[derive(Debug, Args)]
struct BagArgs {
    /// The sensor_msgs/msg/JointState topic.
    #[arg(
        long,
        value_name = "TOPIC",
        default_value = "/joint_states",
        requires = "from_bag"
    )]
    topic: String,
    /// The bag's names of the arm's joints, in the arm's order, comma separated [default: the
    /// arm's joint names (a URDF's, or the built-in arm's)].
    #[arg(
        long,
        value_name = "A,B,…",
        value_delimiter = ',',
        requires = "from_bag"
    )]
    joints: Vec<String>,
    /// A rest longer than this separates two demonstrations, in seconds.
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = parse_non_negative, requires = "from_bag")]
    rest_s: f64,
}

/// The takes of every bag, seq ids 1, 2, … across the bags, each labelled by its bag.
fn bag_demos(
    arm: &ArmModel,
    bags: &[PathBuf],
    args: &BagArgs,
) -> Result<Vec<(String, Trajectory)>, Failure> {
    let options = sim_arm::bag::BagOptions {
        topic: args.topic.clone(),
        names: (!args.joints.is_empty()).then(|| args.joints.clone()),
        rest_s: args.rest_s,
        ..sim_arm::bag::BagOptions::default()
    };
    let mut out = Vec::new();
    for bag in bags {
        let takes = sim_arm::bag::read_bag(bag, arm, &options)
            .map_err(|e| Failure::Input(anyhow::Error::new(e)))?;
        let n = takes.len();
        for (k, mut t) in takes.into_iter().enumerate() {
            let seq_id = u32::try_from(out.len() + 1).unwrap_or(u32::MAX);
            t.seq_id = seq_id;
            for s in &mut t.samples {
                s.seq_id = seq_id;
            }
            out.push((format!("{} (take {} of {n})", bag.display(), k + 1), t));
        }
    }
    Ok(out)
}

/// The settings of a memory a command creates (in process, or in a daemon when `learn`
/// creates it). Every one is optional so that a command can tell which were given: a memory
/// that already exists has its own settings, and flags that would be ignored are refused.
#[derive(Debug, Args)]
struct MemoryArgs {
    /// Memory mode: arithmetic, binary or sum-code [default: arithmetic]. `generalise` takes
    /// a comma-separated list or `all` [default there: all].
    #[arg(long = "mode", value_name = "MODE", value_delimiter = ',', value_parser = parse_mode)]
    modes: Vec<ModeSel>,
    /// Activation radius, in the mode's unit (see below) [default: derived from the data:
    /// the memory's first take sets its scale].
    #[arg(long, value_name = "R", value_parser = parse_non_negative, allow_negative_numbers = true)]
    radius: Option<f64>,
    /// Seed of the memory's random number generator [default: 0].
    #[arg(long, value_name = "N")]
    memory_seed: Option<u64>,
    /// k, the number of folds: fold j reads the state j − 1 steps back (1..=8) [default: 1].
    #[arg(long, value_name = "K", value_parser = clap::value_parser!(u32).range(1..=8))]
    folds: Option<u32>,
    /// κ of the read p = mean(d) + κ·(q − mean(a)), 0..=2 (0: the paper's read)
    /// [default: the engine's].
    #[arg(long, value_name = "KAPPA", value_parser = parse_non_negative, allow_negative_numbers = true)]
    read_gain: Option<f64>,
    /// Stream conditioning: keep a sample once the arm moved this far from the last kept one
    /// (arithmetic: degrees; binary, sum-code: 0.1° levels, L1) [default: derived from the
    /// data].
    #[arg(long, value_name = "STEP", value_parser = parse_non_negative, allow_negative_numbers = true)]
    min_step: Option<f64>,
    /// Jump limit, in the unit of --min-step [default: derived from the data].
    #[arg(long, value_name = "STEP", value_parser = parse_non_negative, allow_negative_numbers = true)]
    max_step: Option<f64>,
    /// What a prediction beyond the jump limit does [default: flag].
    #[arg(long, value_enum)]
    jump: Option<JumpArg>,
}

impl MemoryArgs {
    /// The flags given, as typed on the command line.
    fn given(&self) -> Vec<&'static str> {
        let flags = [
            ("--mode", !self.modes.is_empty()),
            ("--radius", self.radius.is_some()),
            ("--memory-seed", self.memory_seed.is_some()),
            ("--folds", self.folds.is_some()),
            ("--read-gain", self.read_gain.is_some()),
            ("--min-step", self.min_step.is_some()),
            ("--max-step", self.max_step.is_some()),
            ("--jump", self.jump.is_some()),
        ];
        flags
            .into_iter()
            .filter_map(|(f, given)| given.then_some(f))
            .collect()
    }

    /// The memory these flags describe; what is not given is the default.
    /// The modes given (`all` expanded), in order, without repeats; empty when none was.
    fn mode_list(&self) -> Vec<Mode> {
        let mut out = Vec::new();
        for m in &self.modes {
            let add: Vec<Mode> = match m {
                ModeSel::One(m) => vec![Mode::from(*m)],
                ModeSel::All => vec![Mode::Arithmetic, Mode::Binary, Mode::SumCode],
            };
            for m in add {
                if !out.contains(&m) {
                    out.push(m);
                }
            }
        }
        out
    }

    /// The memory of a command that takes one mode: an error when several were given.
    fn single_spec(&self) -> Result<MemorySpec, Failure> {
        if self.mode_list().len() > 1 {
            return Err(Failure::Input(anyhow::anyhow!(
                "--mode takes one mode here (a list only with generalise)"
            )));
        }
        Ok(self.spec())
    }

    fn spec(&self) -> MemorySpec {
        MemorySpec {
            seed: self.memory_seed.unwrap_or(0),
            folds: self.folds.unwrap_or(1),
            read_gain: self.read_gain,
            min_step: self.min_step,
            max_step: self.max_step,
            jump: self.jump.map(JumpPolicy::from),
            radius: self.radius,
            ..MemorySpec::defaults(
                self.mode_list()
                    .first()
                    .copied()
                    .unwrap_or(Mode::Arithmetic),
            )
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum JumpArg {
    /// Answer the prediction, flagged as a jump.
    Flag,
    /// Move the prediction back to the limit, flagged.
    Clamp,
    /// Answer no state, flagged.
    Refuse,
}

impl From<JumpArg> for JumpPolicy {
    fn from(j: JumpArg) -> Self {
        match j {
            JumpArg::Flag => JumpPolicy::Flag,
            JumpArg::Clamp => JumpPolicy::Clamp,
            JumpArg::Refuse => JumpPolicy::Refuse,
        }
    }
}

/// One item of `--mode`: a mode, or `all`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ModeSel {
    One(ModeArg),
    All,
}

fn parse_mode(s: &str) -> Result<ModeSel, String> {
    let t = s.trim();
    if t.eq_ignore_ascii_case("all") {
        return Ok(ModeSel::All);
    }
    ModeArg::from_str(t, true)
        .map(ModeSel::One)
        .map_err(|_| format!("`{s}` is not a mode (arithmetic, binary, sum-code, all)"))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ModeArg {
    /// Real values, Euclidean distance, mean of the neighbourhood (radius in degrees).
    Arithmetic,
    /// Natural binary codes, Hamming distance, per-bit majority (radius in bits).
    Binary,
    /// Thermometer codes, Hamming distance = L1 in 0.1° steps, mean level (radius in bits).
    SumCode,
}

impl From<ModeArg> for Mode {
    fn from(m: ModeArg) -> Self {
        match m {
            ModeArg::Arithmetic => Mode::Arithmetic,
            ModeArg::Binary => Mode::Binary,
            ModeArg::SumCode => Mode::SumCode,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
struct JointList(Vec<f64>);

fn parse_joint_list(s: &str) -> Result<JointList, String> {
    let mut out = Vec::new();
    for (k, part) in s.split(',').enumerate() {
        let part = part.trim();
        let v: f64 = part
            .parse()
            .map_err(|_| format!("joint {}: `{part}` is not a number", k + 1))?;
        if !v.is_finite() {
            return Err(format!("joint {}: {part} is not a finite number", k + 1));
        }
        out.push(v);
    }
    Ok(JointList(out))
}

fn parse_non_negative(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("{s} is not a finite number ≥ 0"))
    }
}

/// How a command failed: bad input (exit 2) or at run time (exit 1).
#[derive(Debug)]
enum Failure {
    Input(anyhow::Error),
    Runtime(anyhow::Error),
}

impl Failure {
    fn report(&self) -> ExitCode {
        let (e, code) = match self {
            Failure::Input(e) => (e, 2),
            Failure::Runtime(e) => (e, 1),
        };
        eprintln!("sim-arm: error: {e:#}");
        ExitCode::from(code)
    }

    /// Bad input when the in-process engine refused a value, otherwise a runtime failure.
    fn classify(e: anyhow::Error) -> Self {
        if e.chain()
            .any(|c| c.downcast_ref::<InProcessError>().is_some())
        {
            Failure::Input(e)
        } else {
            Failure::Runtime(e)
        }
    }
}

/// Parses the command line, runs the command, maps the outcome to an exit code.
pub(crate) fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version exit 0, usage errors 2 (clap's convention).
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
        }
    };
    init_logging();
    let outcome = match cli.command {
        Command::Fk(a) => fk::fk(&a),
        Command::Record(a) => record::record(&a),
        Command::Run(a) => run::run(&a),
        Command::Learn(a) => learn::learn(&a),
        Command::Demo(a) => demo::demo(&a),
        Command::Table1(a) => table1::table1(&a),
        Command::Generalise(a) => generalise::generalise(&a),
    };
    match outcome {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => f.report(),
    }
}

fn init_logging() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("warn"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

fn print_stdout(text: &str) -> Result<(), Failure> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .context("writing to standard output")
        .map_err(Failure::Runtime)
}

fn generate(arm: &ArmModel, spec: &TaskSpec) -> Result<Trajectory, Failure> {
    spec.generate(arm).map_err(|e| {
        let input = matches!(
            e,
            TaskError::InvalidRate { .. }
                | TaskError::InvalidNoise { .. }
                | TaskError::InvalidMinStep { .. }
                | TaskError::InvalidVariation { .. }
                | TaskError::InvalidScale { .. }
                | TaskError::ScaledOutOfLimits { .. }
        );
        let e = anyhow::Error::new(e).context(format!("recording task {}", spec.task));
        if input {
            Failure::Input(e)
        } else {
            Failure::Runtime(e)
        }
    })
}

/// Bad input when the daemon or the in-process engine refused a value, else a runtime failure.
fn daemon_or_classify(e: anyhow::Error) -> Failure {
    if e.chain().any(|c| {
        c.downcast_ref::<DaemonError>()
            .is_some_and(DaemonError::is_bad_input)
    }) {
        Failure::Input(e)
    } else {
        Failure::classify(e)
    }
}

fn join(tasks: &[TaskId]) -> String {
    tasks
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(", ")
}
