//! `sdm-bench fuzz`: random and structure-aware payloads into every service of a private
//! `sdmd`, and a check of every answer against the wire contract (proto/LAYOUT.md).
//!
//! Each payload goes to one of three places: `sdm/control`, the rpc service of memory `arm`,
//! or `arm`'s stream. Most payloads start as a valid message of a random operation and then
//! have one to four fields replaced by something hostile (a garbage enum code, NaN, ±inf,
//! 1e300, a bad name, a nonzero reserved field, an oversized `history_len`, unknown `present`
//! or flag bits, a wrong version or op); some are sent valid, some are random in every field.
//! The daemon must answer every request exactly once with a well-formed [`Response`]; stream
//! samples get no answer, so the check there is that the daemon lives and keeps answering.
//!
//! Two things are never sent, because they would measure the harness instead of the
//! daemon: `DropMemory` of `arm` itself (the rpc target would vanish), and barrier timeouts
//! above [`MAX_BARRIER_TIMEOUT_MS`] (a `Flush` on a stream that never sends waits that long
//! by contract).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use sdm_proto::prelude::*;
use serde::Serialize;

mod generator;

pub use generator::{Generator, Payload};

use crate::daemon::{Daemon, DaemonOptions, find_sdmd};
use crate::raw::{self, Outcome, RawRpc, RawStream, Wait};
use crate::report::{Table, print_json_lines};
use crate::stats::round3;

/// The memory the fuzzer aims its memory requests and samples at.
pub const TARGET: &str = "arm";
/// The largest `timeout_ms` a payload carries (a barrier waits that long for samples).
pub const MAX_BARRIER_TIMEOUT_MS: u32 = 50;
/// How long the fuzzer waits for one answer beyond the request's own timeout before it counts
/// the answer as missing.
pub const ANSWER_WAIT: Duration = Duration::from_secs(10);
/// Consecutive missing answers after which the run stops (the daemon hangs).
pub const MAX_MISSING_IN_A_ROW: u32 = 3;

/// A progress line on stderr every this many payloads (long runs take minutes).
const PROGRESS_EVERY: u64 = 100_000;

/// Payloads remembered for the report when the daemon dies.
const RECENT: usize = 4;

/// Options of `sdm-bench fuzz`.
#[derive(Debug, Clone, clap::Args)]
pub struct FuzzArgs {
    /// Payloads to send (requests and stream samples together).
    #[arg(long, default_value_t = 20_000)]
    pub payloads: u64,
    /// Seed of the payload generator (the same seed sends the same payloads).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The sdmd binary (default: $SDM_BENCH_SDMD, else next to this executable).
    #[arg(long, value_name = "PATH")]
    pub sdmd: Option<PathBuf>,
    /// Parent of the daemon's temporary data directory (default: /dev/shm where it exists,
    /// so that the fsyncs of accepted writes and snapshots cost nothing: the run is about
    /// input handling, not durability).
    #[arg(long, value_name = "DIR")]
    pub data_parent: Option<PathBuf>,
    /// Print one JSON object (JSON Lines) instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// What `sdm-bench fuzz` found: the row it prints.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FuzzReport {
    /// Seed of the generator.
    pub seed: u64,
    /// Payloads handed to iceoryx2 (requests and samples).
    pub sent: u64,
    /// Requests sent on `sdm/control`.
    pub control_sent: u64,
    /// Requests sent on `sdm/arm/rpc`.
    pub memory_sent: u64,
    /// Samples published on `sdm/arm/stream`.
    pub stream_sent: u64,
    /// Samples the daemon's subscriber took (the rest found its buffer full).
    pub stream_delivered: u64,
    /// Requests iceoryx2 refused to send (not counted in `sent`).
    pub not_sent: u64,
    /// Requests answered.
    pub answered: u64,
    /// Answers that broke the contract, plus requests never answered.
    pub malformed_answers: u64,
    /// Of those, requests never answered.
    pub missing_answers: u64,
    /// Answers with status ok, per service: how much of the daemon the payloads reached.
    pub ok_answers: u64,
    /// "panicked" lines in the daemon's log.
    pub panics: u64,
    /// The daemon runs and answers `Status` and `Stats` after the run.
    pub daemon_alive: bool,
    /// The daemon exited cleanly on SIGTERM after the run.
    pub clean_exit: bool,
    /// Wall time of the sending, s.
    pub seconds: f64,
    /// Payloads per second.
    pub payloads_per_s: f64,
    /// The first few contract breaches, with the request that caused them.
    pub first_failures: Vec<String>,
}

impl FuzzReport {
    /// Whether the daemon passed: every answer well formed, none missing, no panic, alive and
    /// cleanly stopped.
    pub fn passed(&self) -> bool {
        self.malformed_answers == 0 && self.panics == 0 && self.daemon_alive && self.clean_exit
    }

    fn fail(&mut self, what: String) {
        self.malformed_answers += 1;
        if self.first_failures.len() < 5 {
            self.first_failures.push(what);
        }
    }
}

/// Checks one answer against the contract; `Err` says what is wrong.
pub fn check_answer(request: &Request, response: &Response, control: bool) -> Result<(), String> {
    if response.version != CONTRACT_VERSION {
        return Err(format!("version {} in the answer", response.version));
    }
    if response.op != request.op {
        return Err(format!("op {} echoed as {}", request.op, response.op));
    }
    if response.request_id != request.request_id {
        return Err(format!(
            "request_id {} echoed as {}",
            request.request_id, response.request_id
        ));
    }
    let status = response
        .status_code()
        .map_err(|e| format!("status code: {e}"))?;
    let len = response.message_len as usize;
    if len > MESSAGE_CAPACITY {
        return Err(format!("message_len {len} > {MESSAGE_CAPACITY}"));
    }
    if std::str::from_utf8(&response.message[..len]).is_err() {
        return Err("message is not UTF-8".into());
    }
    if response.message[len..].iter().any(|&b| b != 0) {
        return Err("message padding is not zero".into());
    }
    if request.version != CONTRACT_VERSION && status != ErrorCode::VersionMismatch {
        return Err(format!(
            "request version {} answered {status}, not version-mismatch",
            request.version
        ));
    }
    if let Err(refusal) = request.validate_envelope()
        && status == ErrorCode::Ok
    {
        return Err(format!(
            "accepted although the contract refuses it: {}",
            refusal.message
        ));
    }
    if status == ErrorCode::Ok {
        let served = Op::try_from(request.op).is_ok_and(|op| {
            if control {
                op.served_on_control()
            } else {
                op.served_on_memory()
            }
        });
        if !served {
            return Err(format!(
                "op {} answered ok on the wrong service",
                request.op
            ));
        }
        if response.names_count as usize > MAX_NAMES {
            return Err(format!("names_count {}", response.names_count));
        }
    }
    Ok(())
}

/// Runs `sdm-bench fuzz`.
pub fn run(args: &FuzzArgs) -> anyhow::Result<()> {
    let sdmd = find_sdmd(args.sdmd.as_deref())?;
    let report = fuzz(&sdmd, args)?;
    if args.json {
        print_json_lines(std::slice::from_ref(&report))?;
    } else {
        print!("{}", table(&report).render());
        for f in &report.first_failures {
            println!("failure: {f}");
        }
        println!(
            "{} payloads (seed {}) in {:.1} s into sdm/control, sdm/arm/rpc and sdm/arm/stream \
             of a private sdmd; malformed = answers breaking proto/LAYOUT.md or missing.",
            report.sent, report.seed, report.seconds
        );
    }
    anyhow::ensure!(
        report.passed(),
        "the daemon failed the fuzz run: {} malformed or missing answers, {} panics, alive {}, \
         clean exit {}",
        report.malformed_answers,
        report.panics,
        report.daemon_alive,
        report.clean_exit
    );
    Ok(())
}

fn table(r: &FuzzReport) -> Table {
    let mut t = Table::new([
        "sent",
        "answered",
        "ok",
        "malformed",
        "missing",
        "panics",
        "alive",
        "stream sent",
        "delivered",
        "s",
    ]);
    t.push([
        r.sent.to_string(),
        r.answered.to_string(),
        r.ok_answers.to_string(),
        r.malformed_answers.to_string(),
        r.missing_answers.to_string(),
        r.panics.to_string(),
        r.daemon_alive.to_string(),
        r.stream_sent.to_string(),
        r.stream_delivered.to_string(),
        format!("{:.1}", r.seconds),
    ]);
    t
}

/// Starts a private daemon, sends the payloads, checks the daemon afterwards.
pub fn fuzz(sdmd: &std::path::Path, args: &FuzzArgs) -> anyhow::Result<FuzzReport> {
    let daemon = Daemon::start(&DaemonOptions {
        sdmd: sdmd.to_path_buf(),
        data_parent: args.data_parent.clone().or_else(|| {
            let shm = PathBuf::from("/dev/shm");
            shm.is_dir().then_some(shm)
        }),
        ..DaemonOptions::default()
    })?;
    let mut report = FuzzReport {
        seed: args.seed,
        ..FuzzReport::default()
    };
    let result = send_all(&daemon, args, &mut report);
    report.panics = daemon.log_text().matches("panicked").count() as u64;
    report.daemon_alive = result.is_ok() && raw::alive(daemon.pid()) && still_answers(&daemon);
    let log = daemon.log_text();
    report.clean_exit = daemon.stop().is_ok();
    if let Err(e) = result {
        eprintln!("sdm-bench fuzz: {e:#}\n--- daemon log ---\n{log}");
    }
    Ok(report)
}

fn send_all(daemon: &Daemon, args: &FuzzArgs, report: &mut FuzzReport) -> anyhow::Result<()> {
    let node = raw::node(daemon.domain())?;
    let control = RawRpc::open(&node, &RpcServices::control()?)?;
    let services = MemoryServices::new(TARGET)?;
    let memory = RawRpc::open(&node, &services.rpc)?;
    let stream = RawStream::open(&node, &services)?;
    let target = WireName::new(TARGET)?;
    let mut control_gen = Generator::new(args.seed, target, control.listener_id());
    // Memory requests name the memory's listener; the generator is the same otherwise.
    let memory_listener = memory.listener_id();
    let mut missing_in_a_row = 0;
    let mut recent = std::collections::VecDeque::with_capacity(RECENT);
    let start = Instant::now();
    for i in 0..args.payloads {
        if i > 0 && i % PROGRESS_EVERY == 0 {
            eprintln!(
                "sdm-bench fuzz: {i} payloads, {} malformed, {:.0} s",
                report.malformed_answers,
                start.elapsed().as_secs_f64()
            );
        }
        let payload = control_gen.next_payload();
        if recent.len() == RECENT {
            recent.pop_front();
        }
        recent.push_back(format!("{payload:?}"));
        let (port, mut request, is_control) = match payload {
            Payload::Control(r) => (&control, r, true),
            Payload::Memory(r) => (&memory, r, false),
            Payload::Stream(s) => {
                report.sent += 1;
                report.stream_sent += 1;
                report.stream_delivered += stream.send(s)? as u64;
                continue;
            }
        };
        if !is_control && request.reply_listener_id() == control.listener_id() {
            request = request.with_reply_listener(memory_listener);
        }
        let wait = ANSWER_WAIT + Duration::from_millis(u64::from(request.timeout_ms));
        match port.exchange(&request, Wait::Poll, wait) {
            Outcome::NotSent => report.not_sent += 1,
            Outcome::NoAnswer => {
                report.sent += 1;
                report.missing_answers += 1;
                report.fail(format!("no answer within {wait:?} to {request:?}"));
                if !raw::alive(daemon.pid()) {
                    // The killer may be a stream sample, which has no answer of its own.
                    for p in recent.drain(..) {
                        report
                            .first_failures
                            .push(format!("sent shortly before: {p}"));
                    }
                    anyhow::bail!("the daemon died after {} payloads", report.sent);
                }
                missing_in_a_row += 1;
                anyhow::ensure!(
                    missing_in_a_row < MAX_MISSING_IN_A_ROW,
                    "{MAX_MISSING_IN_A_ROW} requests in a row without an answer: the daemon hangs"
                );
            }
            Outcome::Answered(response) => {
                missing_in_a_row = 0;
                report.sent += 1;
                report.answered += 1;
                if response.status == 0 {
                    report.ok_answers += 1;
                }
                if let Err(e) = check_answer(&request, &response, is_control) {
                    report.fail(format!(
                        "{e} (on {}): {request:?}",
                        if is_control { "control" } else { "memory" }
                    ));
                }
            }
        }
        if is_control {
            report.control_sent += 1;
        } else {
            report.memory_sent += 1;
        }
    }
    report.seconds = round3(start.elapsed().as_secs_f64());
    report.payloads_per_s = round3(report.sent as f64 / report.seconds.max(1e-9));
    Ok(())
}

/// After the run: `Status` on control and `Stats` on the target both answered ok.
fn still_answers(daemon: &Daemon) -> bool {
    let Ok(node) = raw::node(daemon.domain()) else {
        return false;
    };
    let (Ok(services), Ok(control_services), Ok(target)) = (
        MemoryServices::new(TARGET),
        RpcServices::control(),
        WireName::new(TARGET),
    ) else {
        return false;
    };
    let ok = |port: &RawRpc, r: Request| matches!(port.exchange(&r, Wait::Poll, ANSWER_WAIT), Outcome::Answered(a) if a.is_ok());
    match (
        RawRpc::open(&node, &control_services),
        RawRpc::open(&node, &services.rpc),
    ) {
        (Ok(c), Ok(m)) => ok(&c, Request::status(1)) && ok(&m, Request::stats(2, target)),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;

    fn target() -> WireName {
        WireName::new(TARGET).unwrap()
    }

    fn stats_request() -> Request {
        Request::stats(42, target())
    }

    #[test]
    fn a_well_formed_answer_passes() {
        let r = stats_request();
        assert_eq!(check_answer(&r, &r.reply(), false), Ok(()));
        let refused = r.refuse(ErrorCode::Busy, "retry");
        assert_eq!(check_answer(&r, &refused, false), Ok(()));
    }

    #[test]
    fn every_kind_of_malformed_answer_is_caught() {
        let r = stats_request();
        let mut a = r.reply();
        a.version = 1;
        assert!(check_answer(&r, &a, false).unwrap_err().contains("version"));
        let mut a = r.reply();
        a.op = 99;
        assert!(check_answer(&r, &a, false).unwrap_err().contains("op"));
        let mut a = r.reply();
        a.request_id = 43;
        assert!(
            check_answer(&r, &a, false)
                .unwrap_err()
                .contains("request_id")
        );
        let mut a = r.reply();
        a.status = 999;
        assert!(check_answer(&r, &a, false).unwrap_err().contains("status"));
        let mut a = r.reply();
        a.message_len = 241;
        assert!(
            check_answer(&r, &a, false)
                .unwrap_err()
                .contains("message_len")
        );
        let mut a = r.reply();
        a.message[0] = 0xff;
        a.message_len = 1;
        assert!(check_answer(&r, &a, false).unwrap_err().contains("UTF-8"));
        let mut a = r.reply();
        a.message[5] = b'x';
        assert!(check_answer(&r, &a, false).unwrap_err().contains("padding"));
        // Stats is a memory op: ok on control is the wrong service.
        assert!(
            check_answer(&r, &r.reply(), true)
                .unwrap_err()
                .contains("wrong service")
        );
    }

    #[test]
    fn accepting_what_the_contract_refuses_is_caught() {
        let mut r = stats_request();
        r._reserved = 1;
        assert!(
            check_answer(&r, &r.reply(), false)
                .unwrap_err()
                .contains("accepted")
        );
        let mut old = stats_request();
        old.version = 1;
        let mut a = old.refuse(ErrorCode::InvalidRequest, "no");
        a.version = CONTRACT_VERSION;
        assert!(
            check_answer(&old, &a, false)
                .unwrap_err()
                .contains("version-mismatch")
        );
    }
}
