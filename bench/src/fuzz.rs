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
//! Three things are never sent, because they would measure the harness instead of the
//! daemon: `DropMemory` of `arm` itself (the rpc target would vanish), and barrier timeouts
//! above [`MAX_BARRIER_TIMEOUT_MS`] (a `Flush` on a stream that never sends waits that long
//! by contract).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use rand::{Rng as _, RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use sdm_proto::prelude::*;
use serde::Serialize;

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

/// Where a payload goes.
#[derive(Debug, Clone, Copy)]
pub enum Payload {
    /// A request on `sdm/control`.
    Control(Request),
    /// A request on the target memory's rpc service.
    Memory(Request),
    /// A sample on the target memory's stream.
    Stream(StreamSample),
}

/// The payload generator: deterministic for a seed.
pub struct Generator {
    rng: ChaCha8Rng,
    target: WireName,
    next_id: u64,
    stream_id: u64,
    stream_seq: u64,
    seq_index: u32,
    reply_listener: u128,
}

const CONTROL_OPS: [Op; 5] = [
    Op::Hello,
    Op::Status,
    Op::ListMemories,
    Op::CreateMemory,
    Op::DropMemory,
];
const MEMORY_OPS: [Op; 8] = [
    Op::Hello,
    Op::Predict,
    Op::Write,
    Op::Stats,
    Op::Snapshot,
    Op::Flush,
    Op::EndSequence,
    Op::NewSequence,
];

impl Generator {
    /// A generator aiming at `target`; valid requests name `reply_listener` for the wake-up.
    pub fn new(seed: u64, target: WireName, reply_listener: u128) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let stream_id = rng.random::<u64>() | 1;
        Self {
            rng,
            target,
            next_id: 1,
            stream_id,
            stream_seq: 0,
            seq_index: 0,
            reply_listener,
        }
    }

    /// The next payload.
    pub fn next_payload(&mut self) -> Payload {
        let where_to = self.rng.random_range(0..10u32);
        match where_to {
            0..=2 => Payload::Control(self.request(true)),
            3..=7 => Payload::Memory(self.request(false)),
            _ => Payload::Stream(self.sample()),
        }
    }

    fn request(&mut self, control: bool) -> Request {
        let id = self.next_id;
        self.next_id += 1;
        let kind = self.rng.random_range(0..20u32);
        let mut r = if kind == 0 {
            self.random_request()
        } else {
            let mut r = self.valid_request(control, id);
            if kind > 4 {
                for _ in 0..self.rng.random_range(1..=4u32) {
                    self.mutate_request(&mut r);
                }
            }
            r
        };
        r.request_id = if self.rng.random_bool(0.02) {
            self.rng.random()
        } else {
            id
        };
        self.keep_harness_sane(control, &mut r);
        r
    }

    /// See the module docs: no drop of the target, no long barrier.
    fn keep_harness_sane(&mut self, control: bool, r: &mut Request) {
        if control && r.op == Op::DropMemory.code() && r.memory == self.target {
            r.memory = name_of(&format!("fz{}", self.rng.random_range(0..24u32)));
        }
        if r.timeout_ms > MAX_BARRIER_TIMEOUT_MS {
            r.timeout_ms %= MAX_BARRIER_TIMEOUT_MS + 1;
        }
    }

    fn valid_state(&mut self) -> WireState {
        let mut joints = [0.0; 6];
        for j in &mut joints {
            *j = self.rng.random_range(-90.0..90.0);
        }
        self.seq_index += 1;
        WireState::six(
            self.rng.random_range(1..4u32),
            self.seq_index,
            joints,
            [0.0; POSE_LEN],
        )
    }

    fn valid_spec(&mut self) -> WireMemorySpec {
        let mut s = WireMemorySpec::zeroed();
        s.mode = self.rng.random_range(0..=3u32);
        if self.rng.random_bool(0.5) {
            s.present |= SPEC_CAPACITY;
            s.capacity = self.rng.random_range(1..5000u32);
        }
        if self.rng.random_bool(0.5) {
            s.present |= SPEC_RADIUS;
            s.radius = self.rng.random_range(0.0..30.0);
        }
        if self.rng.random_bool(0.3) {
            s.present |= SPEC_FOLDS;
            s.folds = self.rng.random_range(1..=8u32);
        }
        s
    }

    fn valid_request(&mut self, control: bool, id: u64) -> Request {
        let r = if control {
            let op = CONTROL_OPS[self.rng.random_range(0..CONTROL_OPS.len())];
            let name = name_of(&format!("fz{}", self.rng.random_range(0..24u32)));
            match op {
                Op::Hello if self.rng.random_bool(0.5) => Request::hello(id),
                Op::Hello => Request::hello(id).with_memory(self.target),
                Op::Status => Request::status(id),
                Op::ListMemories => Request::list_memories(id),
                Op::CreateMemory => {
                    let spec = self.valid_spec();
                    Request::create_memory(id, name, spec)
                }
                _ => Request::drop_memory(id, name),
            }
        } else {
            let op = MEMORY_OPS[self.rng.random_range(0..MEMORY_OPS.len())];
            let m = self.target;
            match op {
                Op::Hello => Request::hello(id).with_memory(m),
                Op::Predict => {
                    let q = self.valid_state();
                    let mut r = Request::predict(id, m, q)
                        .with_flags(self.rng.random_range(0..=REQUEST_FLAG_NO_FALLBACK | 1));
                    let len = self.rng.random_range(0..=MAX_HISTORY);
                    for h in r.history.iter_mut().take(len) {
                        for v in h.iter_mut().take(6) {
                            *v = self.rng.random_range(-90.0..90.0);
                        }
                    }
                    r.history_len = len as u32;
                    r
                }
                Op::Write => {
                    let s = self.valid_state();
                    Request::write(id, m, s)
                }
                Op::Stats => Request::stats(id, m),
                Op::Snapshot => Request::snapshot(id, m),
                Op::Flush => {
                    let (sid, seq) = if self.rng.random_bool(0.5) {
                        (self.stream_id, self.stream_seq.saturating_sub(1))
                    } else {
                        (0, 0)
                    };
                    let mut r = Request::flush(id, m, sid, seq);
                    r.timeout_ms = self.rng.random_range(0..20);
                    r
                }
                Op::EndSequence => Request::end_sequence(id, m, self.rng.random_range(0..5u32)),
                _ => Request::new_sequence(id, m),
            }
        };
        r.with_reply_listener(self.reply_listener)
    }

    fn random_request(&mut self) -> Request {
        let mut r = Request::zeroed();
        r.version = self.garbage_u32();
        r.op = self.garbage_u32();
        r.request_id = self.rng.random();
        r.memory = self.garbage_name();
        r.flags = self.rng.random();
        r.timeout_ms = self.rng.random();
        r.stream_id = self.rng.random();
        r.stream_seq = self.rng.random();
        r.reply_listener = [self.rng.random(), self.rng.random()];
        r.state = self.random_state();
        r.history_len = self.rng.random();
        r._reserved = self.rng.random();
        for h in &mut r.history {
            for v in h.iter_mut() {
                *v = f64::from_bits(self.rng.random());
            }
        }
        r.spec = self.random_spec();
        r
    }

    fn random_state(&mut self) -> WireState {
        let mut s = WireState::zeroed();
        s.seq_id = self.rng.random();
        s.index = self.rng.random();
        s.joint_count = self.garbage_u32();
        s._reserved = if self.rng.random_bool(0.5) {
            0
        } else {
            self.rng.random()
        };
        for v in &mut s.joints_deg {
            *v = self.garbage_f64();
        }
        for v in &mut s.pose {
            *v = self.garbage_f64();
        }
        s
    }

    fn random_spec(&mut self) -> WireMemorySpec {
        let mut s = WireMemorySpec::zeroed();
        s.mode = self.garbage_u32();
        s.storage = self.garbage_u32();
        s.read = self.garbage_u32();
        s.fallback = self.garbage_u32();
        s.reallocation = self.garbage_u32();
        s.allocation = self.garbage_u32();
        s.jump = self.garbage_u32();
        s.present = self.rng.random();
        s.capacity = self.garbage_u32();
        s.min_active = self.garbage_u32();
        s.folds = self.garbage_u32();
        s.joint_count = self.garbage_u32();
        s.radius = self.garbage_f64();
        s.learning_rate = self.garbage_f64();
        s.seed = self.rng.random();
        s.novelty = self.garbage_f64();
        s.read_gain = self.garbage_f64();
        s.min_step = self.garbage_f64();
        s.max_step = self.garbage_f64();
        for f in &mut s.fields {
            f.min = self.garbage_f64();
            f.max = self.garbage_f64();
            f.resolution = self.garbage_f64();
        }
        s
    }

    /// Replaces one field (or one part of one) of a request with a hostile value.
    fn mutate_request(&mut self, r: &mut Request) {
        match self.rng.random_range(0..16u32) {
            0 => r.version = self.garbage_u32(),
            1 => r.op = self.garbage_u32(),
            2 => r.memory = self.garbage_name(),
            3 => r.flags = 1 << self.rng.random_range(0..32u32),
            4 => r.timeout_ms = self.garbage_u32(),
            5 => {
                r.stream_id = self.garbage_u64();
                r.stream_seq = self.garbage_u64();
            }
            6 => r.reply_listener = [self.rng.random(), self.rng.random()],
            7 => self.mutate_state(&mut r.state),
            8 => r.history_len = self.garbage_u32(),
            9 => {
                let i = self.rng.random_range(0..MAX_HISTORY);
                let j = self.rng.random_range(0..MAX_JOINTS);
                r.history[i][j] = self.garbage_f64();
            }
            10 => r._reserved = self.rng.random::<u32>() | 1,
            11 => r.state._reserved = self.rng.random::<u32>() | 1,
            12 => r.spec.present = self.rng.random(),
            13 => self.mutate_spec_code(&mut r.spec),
            14 => self.mutate_spec_number(&mut r.spec),
            _ => {
                let i = self.rng.random_range(0..FIELD_COUNT);
                let f = &mut r.spec.fields[i];
                match self.rng.random_range(0..3u32) {
                    0 => f.min = self.garbage_f64(),
                    1 => f.max = self.garbage_f64(),
                    _ => f.resolution = self.garbage_f64(),
                }
            }
        }
    }

    fn mutate_state(&mut self, s: &mut WireState) {
        match self.rng.random_range(0..6u32) {
            0 => s.joint_count = self.garbage_u32(),
            1 => s.seq_id = self.garbage_u32(),
            2 => s.index = self.garbage_u32(),
            3 | 4 => {
                let i = self.rng.random_range(0..MAX_JOINTS);
                s.joints_deg[i] = self.garbage_f64();
            }
            _ => {
                let i = self.rng.random_range(0..POSE_LEN);
                s.pose[i] = self.garbage_f64();
            }
        }
    }

    fn mutate_spec_code(&mut self, s: &mut WireMemorySpec) {
        let v = self.garbage_u32();
        match self.rng.random_range(0..7u32) {
            0 => s.mode = v,
            1 => s.storage = v,
            2 => s.read = v,
            3 => s.fallback = v,
            4 => s.reallocation = v,
            5 => s.allocation = v,
            _ => s.jump = v,
        }
    }

    fn mutate_spec_number(&mut self, s: &mut WireMemorySpec) {
        // Set the value and its present bit, so that the daemon has to look at it.
        match self.rng.random_range(0..11u32) {
            0 => (s.capacity, s.present) = (self.garbage_u32(), s.present | SPEC_CAPACITY),
            1 => (s.min_active, s.present) = (self.garbage_u32(), s.present | SPEC_MIN_ACTIVE),
            2 => (s.folds, s.present) = (self.garbage_u32(), s.present | SPEC_FOLDS),
            3 => (s.joint_count, s.present) = (self.garbage_u32(), s.present | SPEC_JOINT_COUNT),
            4 => (s.radius, s.present) = (self.garbage_f64(), s.present | SPEC_RADIUS),
            5 => {
                (s.learning_rate, s.present) = (self.garbage_f64(), s.present | SPEC_LEARNING_RATE);
            }
            6 => (s.seed, s.present) = (self.rng.random(), s.present | SPEC_SEED),
            7 => (s.novelty, s.present) = (self.garbage_f64(), s.present | SPEC_NOVELTY),
            8 => (s.read_gain, s.present) = (self.garbage_f64(), s.present | SPEC_READ_GAIN),
            9 => (s.min_step, s.present) = (self.garbage_f64(), s.present | SPEC_MIN_STEP),
            _ => (s.max_step, s.present) = (self.garbage_f64(), s.present | SPEC_MAX_STEP),
        }
    }

    fn sample(&mut self) -> StreamSample {
        let kind = self.rng.random_range(0..10u32);
        let seq = self.stream_seq;
        self.stream_seq += 1;
        if kind == 0 {
            let mut s = StreamSample::zeroed();
            s.version = self.garbage_u32();
            s.flags = self.rng.random();
            s.stream_id = self.garbage_u64();
            s.stream_seq = self.garbage_u64();
            s.state = self.random_state();
            return s;
        }
        let state = self.valid_state();
        let mut s = StreamSample::new(self.stream_id, seq, state);
        if self.rng.random_bool(0.1) {
            s.flags |= STREAM_FLAG_END_OF_SEQUENCE;
        }
        if kind > 3 {
            match self.rng.random_range(0..6u32) {
                0 => s.version = self.garbage_u32(),
                1 => s.flags = self.rng.random(),
                2 => s.stream_id = self.garbage_u64(),
                3 => s.stream_seq = self.garbage_u64(),
                4 => s.state._reserved = self.rng.random::<u32>() | 1,
                _ => self.mutate_state(&mut s.state),
            }
        }
        s
    }

    fn garbage_u32(&mut self) -> u32 {
        const EDGES: [u32; 22] = [
            0,
            1,
            2,
            3,
            4,
            5,
            6,
            7,
            8,
            9,
            15,
            16,
            17,
            22,
            23,
            48,
            49,
            60,
            255,
            0x8000_0000,
            u32::MAX - 1,
            u32::MAX,
        ];
        if self.rng.random_bool(0.8) {
            EDGES[self.rng.random_range(0..EDGES.len())]
        } else {
            self.rng.random()
        }
    }

    fn garbage_u64(&mut self) -> u64 {
        match self.rng.random_range(0..5u32) {
            0 => 0,
            1 => u64::MAX,
            2 => self.stream_id,
            _ => self.rng.random(),
        }
    }

    fn garbage_f64(&mut self) -> f64 {
        const EDGES: [f64; 16] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            5e-324,
            -0.0,
            0.0,
            1e9,
            -1e9,
            185.0,
            -185.000_001,
            4_294_967_296.0,
        ];
        match self.rng.random_range(0..10u32) {
            0..=5 => EDGES[self.rng.random_range(0..EDGES.len())],
            6 | 7 => self.rng.random_range(-200.0..200.0),
            _ => f64::from_bits(self.rng.next_u64()),
        }
    }

    fn garbage_name(&mut self) -> WireName {
        let mut n = WireName::EMPTY;
        match self.rng.random_range(0..8u32) {
            0 => {}
            1 => {
                // Longer than a name may be (49), or beyond the array (61, u32::MAX).
                n.len = [49, 60, 61, u32::MAX][self.rng.random_range(0..4)];
                n.bytes = [b'a'; 60];
            }
            2 => {
                n = self.target;
                n.bytes[59] = b'x'; // nonzero padding
            }
            3 => {
                let len = self.rng.random_range(1..=48usize);
                for b in n.bytes.iter_mut().take(len) {
                    *b = self.rng.random();
                }
                n.len = len as u32;
            }
            4 => n = name_of("control"),
            5 => n = name_of("no-such-memory"),
            6 => {
                n = self.target;
                n.len = 2; // "ar": a prefix of the target
            }
            _ => {
                for b in &mut n.bytes {
                    *b = self.rng.random();
                }
                n.len = self.rng.random();
            }
        }
        n
    }
}

/// A valid name (the fuzzer's own names are all valid).
fn name_of(name: &str) -> WireName {
    WireName::new(name).unwrap_or(WireName::EMPTY)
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

    #[test]
    fn the_same_seed_sends_the_same_payloads() {
        let mut a = Generator::new(9, target(), 1);
        let mut b = Generator::new(9, target(), 1);
        for _ in 0..500 {
            assert_eq!(
                format!("{:?}", a.next_payload()),
                format!("{:?}", b.next_payload())
            );
        }
    }

    #[test]
    fn payloads_reach_every_service_and_never_drop_the_target() {
        let mut g = Generator::new(3, target(), 1);
        let (mut control, mut memory, mut stream) = (0, 0, 0);
        for _ in 0..5000 {
            match g.next_payload() {
                Payload::Control(r) => {
                    control += 1;
                    assert!(!(r.op == Op::DropMemory.code() && r.memory == target()));
                    assert!(r.timeout_ms <= MAX_BARRIER_TIMEOUT_MS);
                }
                Payload::Memory(r) => {
                    memory += 1;
                    assert!(r.timeout_ms <= MAX_BARRIER_TIMEOUT_MS);
                }
                Payload::Stream(_) => stream += 1,
            }
        }
        assert!(control > 500 && memory > 1500 && stream > 500);
    }

    #[test]
    fn payloads_mix_valid_and_refusable_requests() {
        let mut g = Generator::new(5, target(), 1);
        let (mut valid, mut invalid) = (0, 0);
        for _ in 0..5000 {
            if let Payload::Memory(r) | Payload::Control(r) = g.next_payload() {
                match r.validate_envelope() {
                    Ok(_) => valid += 1,
                    Err(_) => invalid += 1,
                }
            }
        }
        assert!(
            valid > 500 && invalid > 500,
            "{valid} valid, {invalid} invalid"
        );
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
