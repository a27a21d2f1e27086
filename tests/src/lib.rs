//! Multi-process integration tests of sdm: the real `sdmd`, `sdmctl` and `sim-arm` binaries
//! talking over real iceoryx2 shared memory, each test in its own domain and temporary
//! directory. The tests live in `tests/tests/`; this library is their harness, and
//! `sdm-test-peer` a controller process they can kill.
//!
//! Binaries of other packages are not in `CARGO_BIN_EXE_*`; [`bin`] finds them in the target
//! directory next to the test executable (`cargo test --workspace` builds them first).

#![allow(clippy::expect_used, clippy::panic)]

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
pub use sdm_proto::prelude as wire;
pub use sdm_service::launch::pin_command;
use sdm_service::launch::{Sdmd, SdmdBuilder, remove_domain_files, unique_domain};

/// The path of a workspace binary, e.g. `bin("sdmd")`.
///
/// # Panics
/// When the binary is missing: run the tests with `cargo test --workspace`.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the workspace's binaries first (cargo test --workspace does)",
        path.display()
    );
    path
}

/// A unique iceoryx2 domain for one test; its shared-memory leftovers go when it drops.
#[derive(Debug)]
pub struct Domain {
    name: String,
}

impl Domain {
    /// A domain no other test (or other run) uses.
    pub fn new(tag: &str) -> Self {
        Self {
            name: unique_domain(&format!("t{tag}")),
        }
    }

    /// The domain's name, for `--domain`.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        remove_domain_files(&self.name);
    }
}

/// A running `sdmd` of a test: the shared launcher, with a test's conveniences (it panics
/// with the daemon's log instead of returning errors).
#[derive(Debug)]
pub struct Daemon {
    inner: Sdmd,
}

/// How to start a daemon.
#[derive(Debug, Clone, Default)]
pub struct DaemonOptions {
    /// Extra command-line arguments.
    pub args: Vec<String>,
    /// Extra environment variables.
    pub env: Vec<(String, String)>,
    /// Core to pin the daemon to.
    pub cpu: Option<usize>,
    /// Largest file the daemon may write (`RLIMIT_FSIZE`): writes past it fail (`EFBIG`).
    pub file_size_limit: Option<u64>,
    /// The daemon's umask.
    pub umask: Option<u32>,
}

impl Daemon {
    /// Starts `sdmd` on `domain` with `data_dir` and waits for READY=1.
    ///
    /// # Panics
    /// When it does not become ready within 20 s (its log is in the message).
    pub fn start(domain: &str, data_dir: &Path, options: &DaemonOptions) -> Self {
        let mut b = SdmdBuilder::new(bin("sdmd"))
            .domain(domain)
            .data_dir(data_dir)
            .args(options.args.iter().cloned())
            .ready_timeout(Duration::from_secs(20));
        for (k, v) in &options.env {
            b = b.env(k, v);
        }
        if let Some(cpu) = options.cpu {
            b = b.cpu(cpu);
        }
        if let Some(bytes) = options.file_size_limit {
            b = b.file_size_limit(bytes);
        }
        if let Some(mask) = options.umask {
            b = b.umask(mask);
        }
        match b.spawn() {
            Ok(inner) => Self { inner },
            Err(e) => panic!("sdmd did not start: {e}"),
        }
    }

    /// The daemon's domain.
    pub fn domain(&self) -> &str {
        self.inner.domain()
    }

    /// The daemon's process id.
    pub fn pid(&self) -> u32 {
        self.inner.pid()
    }

    /// Its data directory.
    pub fn data_dir(&self) -> &Path {
        self.inner.data_dir()
    }

    /// Every systemd notification received so far.
    pub fn notifications(&self) -> &[String] {
        self.inner.notifications()
    }

    /// Reads notifications until one contains `needle` or the timeout passes.
    pub fn wait_for_notification(&mut self, needle: &str, timeout: Duration) -> bool {
        self.inner.wait_for(needle, timeout)
    }

    /// Sends a signal to the daemon. For SIGSTOP, returns once every thread of it is
    /// stopped: kill(2) returns before the last of them has, and a test that then expects
    /// no answer would race the daemon's last microseconds.
    ///
    /// # Panics
    /// When the daemon is not stopped within 5 s of a SIGSTOP.
    pub fn signal(&self, signal: i32) {
        self.inner.signal(signal);
        if signal == libc::SIGSTOP {
            let pid = self.inner.pid();
            assert!(
                eventually(Duration::from_secs(5), || all_threads_stopped(pid)),
                "sdmd ({pid}) did not stop within 5 s of SIGSTOP"
            );
        }
    }

    /// SIGTERM, then waits for the exit (at most 20 s).
    ///
    /// # Panics
    /// When the daemon does not exit in time.
    pub fn stop(&mut self) -> ExitStatus {
        self.inner.signal(libc::SIGTERM);
        self.inner
            .wait_exit(Duration::from_secs(20))
            .expect("sdmd exits after SIGTERM")
    }

    /// Waits for the process to exit.
    pub fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        self.inner.wait_exit(timeout)
    }

    /// SIGKILL and reap (a crash).
    pub fn kill(&mut self) {
        self.inner.kill();
    }

    /// The daemon's log so far.
    pub fn log(&self) -> String {
        self.inner.log()
    }
}

/// A raw request-response client of one service, to send what the typed client never would.
pub struct Raw {
    client: iceoryx2::port::client::Client<ipc::Service, wire::Request, (), wire::Response, ()>,
    node: Node<ipc::Service>,
}

impl Raw {
    /// Opens memory `memory`'s rpc service on `domain`.
    ///
    /// # Panics
    /// When the service does not exist.
    pub fn open(domain: &str, memory: &str) -> Self {
        let node = raw_node(domain);
        let service = wire::qos::rpc(
            node.service_builder(&wire::names::rpc_service(memory).expect("a valid name"))
                .request_response::<wire::Request, wire::Response>(),
        )
        .open()
        .expect("the memory's rpc service exists");
        let client = service.client_builder().create().expect("a client port");
        Self { client, node }
    }

    /// Opens the daemon's control service (`sdm/control`) on `domain`.
    ///
    /// # Panics
    /// When the service does not exist.
    pub fn open_control(domain: &str) -> Self {
        let node = raw_node(domain);
        let service = wire::qos::rpc(
            node.service_builder(&wire::names::control_service().expect("a valid name"))
                .request_response::<wire::Request, wire::Response>(),
        )
        .open()
        .expect("the control service exists");
        let client = service.client_builder().create().expect("a client port");
        Self { client, node }
    }

    /// The node, to open more ports (a stream publisher, a listener).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Sends a request; returns its pending answer.
    ///
    /// # Panics
    /// When iceoryx2 refuses to send.
    pub fn send(
        &self,
        request: wire::Request,
    ) -> iceoryx2::pending_response::PendingResponse<
        ipc::Service,
        wire::Request,
        (),
        wire::Response,
        (),
    > {
        self.client.send_copy(request).expect("send the request")
    }

    /// Sends a request and waits (at most 10 s) for the one answer.
    ///
    /// # Panics
    /// Without an answer in time.
    pub fn call(&self, request: wire::Request) -> wire::Response {
        let pending = self.send(request);
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            if let Some(r) = pending.receive().expect("receive") {
                return *r.payload();
            }
            assert!(Instant::now() < deadline, "no answer");
            std::thread::sleep(Duration::from_micros(200));
        }
    }
}

/// A stream published by hand, as a client written from LAYOUT.md alone would: any sample
/// number, any envelope.
pub struct RawStream {
    /// The memory's rpc service, for barriers and other requests.
    pub raw: Raw,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, wire::StreamSample, ()>,
    memory: wire::WireName,
    /// The stream's id.
    pub id: u64,
}

impl RawStream {
    /// Publishes on memory `memory`'s stream as stream `id`.
    ///
    /// # Panics
    /// When the memory's services cannot be opened.
    pub fn open(domain: &str, memory: &str, id: u64) -> Self {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        let raw = Raw::open(domain, memory);
        let factory = wire::qos::stream(
            raw.node()
                .service_builder(&wire::names::stream_service(memory).expect("a valid name"))
                .publish_subscribe::<wire::StreamSample>(),
        )
        .open()
        .expect("the memory's stream service");
        let publisher = factory
            .publisher_builder()
            .backpressure_strategy(wire::qos::STREAM_PUBLISHER_BACKPRESSURE)
            .create()
            .expect("a publisher");
        publisher
            .update_connections()
            .expect("connect the publisher");
        Self {
            raw,
            publisher,
            memory: wire::WireName::new(memory).expect("a valid name"),
            id,
        }
    }

    /// Sends `s` as sample `stream_seq`.
    ///
    /// # Panics
    /// When the daemon's subscriber does not take it.
    pub fn send(&self, stream_seq: u64, s: &sdm_client::State) {
        self.send_with(stream_seq, s, |_| {});
    }

    /// Sends `s` as sample `stream_seq`, changed by `edit` first (a bad envelope).
    ///
    /// # Panics
    /// When the daemon's subscriber does not take it.
    pub fn send_with(
        &self,
        stream_seq: u64,
        s: &sdm_client::State,
        edit: impl FnOnce(&mut wire::StreamSample),
    ) {
        let w =
            wire::WireState::new(s.seq_id, s.index, s.angles(), s.pose).expect("at most 8 joints");
        let mut sample = wire::StreamSample::new(self.id, stream_seq, w);
        edit(&mut sample);
        let delivered = self.publisher.send_copy(sample).expect("send the sample");
        assert_eq!(delivered, 1, "the daemon's subscriber took the sample");
    }

    /// A `Flush` barrier up to `upto`, waiting at most `timeout_ms` in the daemon.
    pub fn flush(&self, request_id: u64, upto: u64, timeout_ms: u32) -> wire::Response {
        let mut r = wire::Request::flush(request_id, self.memory, self.id, upto);
        r.timeout_ms = timeout_ms;
        self.raw.call(r)
    }
}

/// A node in `domain`'s iceoryx2 prefix.
///
/// # Panics
/// When iceoryx2 cannot create it.
pub fn raw_node(domain: &str) -> Node<ipc::Service> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(wire::names::domain_prefix(domain).as_bytes())
        .expect("a valid domain prefix");
    NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .expect("an iceoryx2 node")
}

/// A straight demonstration of `n` states in joint space (2.5°, 1.5° and 1° per step on
/// three joints), with a pose, for sequence `seq_id`: what the integration tests teach.
pub fn demo(seq_id: u32, n: u32) -> Vec<sdm_client::State> {
    (0..n)
        .map(|i| {
            let t = f64::from(i);
            sdm_client::State::new(
                seq_id,
                i,
                [
                    -40.0 + 2.5 * t,
                    20.0 + 1.5 * t,
                    60.0 - t,
                    5.0,
                    45.0 + 0.5 * t,
                    -10.0,
                ],
                [0.3, -0.4 + 0.01 * t, 0.5, 10.0, 20.0, 30.0],
            )
        })
        .collect()
}

/// Sample `i` of a demonstration that moves 7° or more per sample (past the default stream
/// conditioning step of 6°), so that every sample is kept and each pair is one write.
pub fn spread_state(seq_id: u32, i: u32) -> sdm_client::State {
    sdm_client::State::new(
        seq_id,
        i,
        [
            -150.0 + f64::from((7 * i) % 301),
            20.0 + f64::from(i % 5),
            60.0,
            5.0,
            45.0,
            -10.0,
        ],
        [0.3, -0.4, 0.5, 10.0, 20.0, 30.0],
    )
}

/// A client of `memory` on `domain` over shared memory, with a 10 s timeout.
///
/// # Panics
/// When it cannot connect.
pub fn client(domain: &str, memory: &str) -> sdm_client::Client {
    sdm_client::Client::builder()
        .domain(domain)
        .memory(memory)
        .timeout(Duration::from_secs(10))
        .connect()
        .expect("connect a client")
}

/// Streams `states` (the last one ends its sequence) and waits until every one is applied
/// and durable.
///
/// # Panics
/// When a sample cannot be sent or the flush is refused.
pub fn teach(c: &mut sdm_client::Client, states: &[sdm_client::State]) {
    for (i, s) in states.iter().enumerate() {
        if i + 1 == states.len() {
            c.stream_last(s).expect("stream the last state");
        } else {
            c.stream(s).expect("stream a state");
        }
    }
    c.flush().expect("flush");
}

/// A loopback Zenoh endpoint nothing listens on now (the port the kernel just handed out).
pub fn free_endpoint() -> String {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("a free loopback port");
    let port = l.local_addr().expect("its address").port();
    format!("tcp/127.0.0.1:{port}")
}

/// Everything of a prediction the daemon computed, as bits (not the timings): two equal
/// vectors are the same answer, bit for bit. The layout is [`engine_bits`]'s.
pub fn bits(p: &sdm_client::Prediction) -> Vec<u64> {
    let mut v = vec![
        u64::from(p.fell_back),
        u64::from(p.neighbours),
        p.nearest.map_or(u64::MAX, f64::to_bits),
        p.second_nearest.map_or(u64::MAX, f64::to_bits),
        p.mean_distance.map_or(u64::MAX, f64::to_bits),
        u64::from(p.jump.is_some()),
    ];
    if let Some(s) = &p.state {
        v.extend([u64::from(s.seq_id), u64::from(s.index)]);
        v.extend(s.joints.iter().chain(&s.pose).map(|x| x.to_bits()));
    }
    v
}

/// [`bits`] of a prediction of the in-process engine: equal to the daemon's answer's bits
/// when the two computed the same answer.
pub fn engine_bits(p: &sdm_service::engine::Prediction) -> Vec<u64> {
    let d = &p.diagnostics;
    let mut v = vec![
        u64::from(p.fell_back),
        u64::from(d.neighbours),
        d.nearest.map_or(u64::MAX, f64::to_bits),
        d.second_nearest.map_or(u64::MAX, f64::to_bits),
        d.mean_distance.map_or(u64::MAX, f64::to_bits),
        u64::from(p.jump.is_some()),
    ];
    if let Some(s) = &p.state {
        v.extend([u64::from(s.seq_id), u64::from(s.index)]);
        v.extend(s.joints.iter().chain(&s.pose).map(|x| x.to_bits()));
    }
    v
}

/// Runs a binary to completion and returns (status, stdout, stderr).
pub fn run(program: &Path, args: &[&str]) -> (ExitStatus, String, String) {
    let out = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run the program");
    (
        out.status,
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The state letter of a process (`T`: stopped), from /proc.
pub fn process_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) S ...": the comm may hold spaces, the state follows its last ')'.
    stat.rsplit_once(')')?.1.trim_start().chars().next()
}

/// Polls `f` until it returns true or the timeout passes.
pub fn eventually(timeout: Duration, mut f: impl FnMut() -> bool) -> bool {
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        if f() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    f()
}

/// `settings` with the radius and conditioning step stated where they are not: the
/// provisional PA10 values of the engine (radius 10; step 6° arithmetic, 20 levels sum-code,
/// 150 levels binary). Tests about other things than settings that follow the data stream
/// into such memories and expect each state learnt at once; a memory deriving its settings
/// holds its first take until it ends (DESIGN §14, `service/tests/derived.rs`).
pub fn explicit(mut settings: sdm_client::MemorySettings) -> sdm_client::MemorySettings {
    use sdm_service::engine::{
        DEFAULT_MIN_STEP_ARITHMETIC, DEFAULT_MIN_STEP_BINARY, DEFAULT_MIN_STEP_SUM_CODE,
    };
    settings.radius = settings.radius.or(Some(10.0));
    settings.min_step = settings.min_step.or(Some(match settings.mode {
        Some(sdm_client::Mode::Binary) => DEFAULT_MIN_STEP_BINARY,
        Some(sdm_client::Mode::SumCode) => DEFAULT_MIN_STEP_SUM_CODE,
        _ => DEFAULT_MIN_STEP_ARITHMETIC,
    }));
    settings
}

/// The configuration of sdmd's built-in memory `arm`: the arithmetic defaults with the
/// PA10 radius and step given, nothing derived.
pub fn arm_config() -> sdm_service::engine::MemoryConfig {
    let mut config =
        sdm_service::engine::MemoryConfig::defaults(sdm_service::engine::Mode::Arithmetic);
    config.derive = sdm_service::engine::Derive::NONE;
    config
}

/// The engine's memory of [`arm_config`] after observing `states` in order: what sdmd's
/// built-in memory `arm` holds once they were streamed (its conditioning merges states
/// closer than its `min_step`, so its writes are the engine's count, not one per pair).
pub fn arm_memory_of(states: &[sdm_client::State]) -> sdm_service::engine::Memory {
    let mut m = sdm_service::engine::Memory::new(arm_config())
        .unwrap_or_else(|e| panic!("the arm configuration is valid: {e}"));
    for s in states {
        if let Err(e) = m.observe(&sdm_service::engine::State::new(
            s.seq_id, s.index, s.joints, s.pose,
        )) {
            panic!("observing {s:?}: {e}");
        }
    }
    m
}

/// A client's predictions along [`demo`]`(1, 30)`, as one line of their [`bits`]: two
/// clients that print the same line got the same answers, bit for bit.
///
/// # Errors
/// The first failed prediction.
pub fn answers(c: &mut sdm_client::Client) -> Result<String, sdm_client::RequestError> {
    let mut line = String::new();
    for s in demo(1, 30) {
        let p = c.predict(&s.joints)?;
        for b in bits(&p) {
            line.push_str(&format!("{b:x},"));
        }
        line.push(';');
    }
    Ok(line)
}

/// Sends SIGTERM to `daemon` and waits, at most `within`, for the SHUTDOWN event on the reply
/// wake service of `memory` (the daemon's word to its clients that it stops). Returns the
/// event ids seen: they contain `wake_id::SHUTDOWN` unless it never came.
///
/// # Panics
/// When the event service cannot be opened.
pub fn term_and_await_shutdown(
    node: &Node<ipc::Service>,
    daemon: &Daemon,
    memory: &str,
    within: Duration,
) -> Vec<usize> {
    let listener = wire::qos::wake(
        node.service_builder(&wire::names::reply_wake_service(memory).expect("a memory name"))
            .event(),
    )
    .open_or_create()
    .expect("the reply wake service")
    .listener_builder()
    .create()
    .expect("a listener");
    daemon.signal(libc::SIGTERM);
    let mut ids = Vec::new();
    let deadline = Instant::now() + within;
    while !ids.contains(&wire::wake_id::SHUTDOWN) && Instant::now() < deadline {
        listener
            .timed_wait(|e| ids.push(e.id.as_value()), Duration::from_millis(100))
            .expect("waiting on the listener");
    }
    ids
}

/// Whether every thread of process `pid` is stopped (state `T` or `t` in
/// `/proc/<pid>/task/<tid>/stat`).
fn all_threads_stopped(pid: u32) -> bool {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return false;
    };
    let mut any = false;
    for task in tasks.flatten() {
        let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else {
            continue;
        };
        // The state follows the command name, which is in parentheses.
        let state = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next());
        if !matches!(state, Some("T" | "t")) {
            return false;
        }
        any = true;
    }
    any
}
