//! `sdmctl`: the operator's command line for a running `sdmd`. See `sdmctl --help`.

use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use sdm_client::{Client, ConnectError, Control, ErrorCode, Poll, RequestError};
use serde_json::json;

mod cmd;

#[derive(Debug, Parser)]
#[command(
    name = "sdmctl",
    version,
    about = "Operate a running sdmd: status, statistics, predictions, snapshots, creating and dropping memories.",
    after_help = "Exit status:\n  0  success\n  1  the daemon refused the request or failed (message on stderr)\n  2  bad usage\n  3  no daemon could be reached (not running on this domain, no answer in time, or it runs as another user)\n  4  a limit is reached (limit-reached): every client slot is taken (raise sdmd --max-clients), 16 memories, or a setting's maximum\n  5  status: the daemon is a follower that has not heard from its leader for 3 s or more (state not-connected); the status is printed all the same\n\nEnvironment: SDM_DOMAIN sets --domain, SDM_ZENOH_CONNECT --zenoh-connect (sdmd reads SDMD_DOMAIN: SDMD_* configure the daemon, SDM_* the clients)."
)]
struct Cli {
    /// The daemon's domain (its --domain).
    #[arg(long, global = true, env = "SDM_DOMAIN", default_value = sdm_client::DEFAULT_DOMAIN)]
    domain: String,
    /// Reach the daemon over Zenoh at this endpoint (its --zenoh-listen, e.g.
    /// tcp/192.0.2.7:7447) instead of shared memory.
    #[arg(
        long,
        global = true,
        env = "SDM_ZENOH_CONNECT",
        value_name = "ENDPOINT"
    )]
    zenoh_connect: Option<String>,
    /// Print JSON instead of text.
    #[arg(long, global = true)]
    json: bool,
    /// How long to wait for each answer, in milliseconds.
    #[arg(long, global = true, default_value_t = 5000, value_name = "MS")]
    timeout_ms: u64,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The daemon's version, uptime and memories.
    Status,
    /// A memory's statistics and settings.
    Stats {
        /// The memory.
        #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
        memory: String,
    },
    /// Ask a memory where the arm goes next from the given joints.
    Predict(cmd::predict::PredictArgs),
    /// Write a snapshot of a memory now.
    Snapshot {
        /// The memory.
        #[arg(default_value = sdm_client::DEFAULT_MEMORY)]
        memory: String,
    },
    /// Create a memory; unset options take the daemon's defaults.
    Create(cmd::create::CreateArgs),
    /// The memories the daemon serves.
    List,
    /// Stop serving a memory and delete its data for good.
    Drop {
        /// The memory.
        memory: String,
        /// Confirm: the memory's snapshots and log are deleted.
        #[arg(long)]
        yes: bool,
    },
}

thread_local! {
    /// Everything sdmctl prints, written to stdout once at the end, so that a closed or
    /// broken stdout is an error with a message, not a panic.
    static OUT: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// `println!` into [`OUT`].
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::OUT.with(|o| {
            let mut o = o.borrow_mut();
            o.push_str(&format!($($arg)*));
            o.push('\n');
        })
    };
}
pub(crate) use outln;

/// Writes what was printed; a stdout that cannot take it is reported on stderr.
fn flush_output() -> Result<(), std::io::Error> {
    use std::io::Write as _;
    let text = OUT.with(|o| std::mem::take(&mut *o.borrow_mut()));
    let mut stdout = std::io::stdout().lock();
    stdout.write_all(text.as_bytes())?;
    stdout.flush()
}

/// A failure and the exit status it maps to.
struct Failure {
    code: u8,
    error: anyhow::Error,
    /// The answer was printed (a status that is not healthy): `--json` prints no error
    /// object after it; the exit status and stderr say the rest.
    answered: bool,
}

impl From<ConnectError> for Failure {
    fn from(e: ConnectError) -> Self {
        let code = match &e {
            ConnectError::NoDaemon { .. }
            | ConnectError::DaemonNotRunning
            | ConnectError::PermissionDenied { .. } => 3,
            ConnectError::Request(RequestError::Timeout(_)) => 3,
            ConnectError::Request(e) if e.code() == Some(ErrorCode::LimitReached) => 4,
            ConnectError::InvalidName { .. } | ConnectError::InvalidEndpoint(_) => 2,
            _ => 1,
        };
        Self {
            code,
            error: anyhow::Error::new(e),
            answered: false,
        }
    }
}

impl From<RequestError> for Failure {
    fn from(e: RequestError) -> Self {
        let code = match &e {
            RequestError::Timeout(_) => 3,
            RequestError::InvalidInput(_) => 2,
            e if e.code() == Some(ErrorCode::LimitReached) => 4,
            _ => 1,
        };
        Self {
            code,
            error: anyhow::Error::new(e),
            answered: false,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = run(&cli);
    if let Err(f) = &result
        && cli.json
        && !f.answered
    {
        let code = f
            .error
            .downcast_ref::<RequestError>()
            .or_else(|| match f.error.downcast_ref::<ConnectError>() {
                Some(ConnectError::Request(e)) => Some(e),
                _ => None,
            })
            .and_then(RequestError::code)
            .map(|c| c.name());
        outln!(
            "{}",
            json!({ "error": format!("{:#}", f.error), "code": code, "exit": f.code })
        );
    }
    if let Err(e) = flush_output() {
        eprintln!("sdmctl: cannot write to stdout: {e}");
        return ExitCode::from(1);
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("sdmctl: {:#}", f.error);
            ExitCode::from(f.code)
        }
    }
}

fn client(cli: &Cli, memory: &str) -> Result<Client, Failure> {
    let mut b = Client::builder()
        .domain(&cli.domain)
        .memory(memory)
        .timeout(Duration::from_millis(cli.timeout_ms));
    if let Some(e) = &cli.zenoh_connect {
        b = b.zenoh_connect(e);
    }
    Ok(b.connect()?)
}

fn control(cli: &Cli) -> Result<Control, Failure> {
    if let Some(e) = &cli.zenoh_connect {
        return Ok(Control::connect_zenoh(
            e,
            &cli.domain,
            Duration::from_millis(cli.timeout_ms),
        )?);
    }
    Ok(Control::connect_with(
        &cli.domain,
        Duration::from_millis(cli.timeout_ms),
        Poll::Blocking,
    )?)
}

fn run(cli: &Cli) -> Result<(), Failure> {
    match &cli.command {
        Command::Status => cmd::status::status(cli),
        Command::List => cmd::memories::list(cli),
        Command::Drop { memory, yes } => cmd::memories::drop_memory(cli, memory, *yes),
        Command::Stats { memory } => cmd::stats::stats(cli, memory),
        Command::Snapshot { memory } => cmd::stats::snapshot(cli, memory),
        Command::Predict(args) => cmd::predict::predict(cli, args),
        Command::Create(args) => cmd::create::create(cli, args),
    }
}
