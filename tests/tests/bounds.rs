//! Bounds of the daemon under hostile and heavy use (issue 12): fuzzed payloads, a memory too
//! large to serve, many connect/disconnect cycles. Real `sdmd`, `sdmctl` and `sdm-bench`
//! processes over real shared memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use iceoryx2::port::event_id::EventId;
use iceoryx2::port::update_connections::UpdateConnections as _;
use sdm_client::Client;
use sdm_proto::prelude as wire;
use sdm_tests::{Daemon, DaemonOptions, Domain, Raw, bin, eventually, run};

/// Open file descriptors of a process.
fn fds(pid: u32) -> usize {
    std::fs::read_dir(format!("/proc/{pid}/fd"))
        .unwrap()
        .count()
}

/// The domain's entries in /dev/shm (iceoryx2's shared memory under its prefix).
fn shm_entries(domain: &str) -> usize {
    let prefix = wire::names::domain_prefix(domain);
    std::fs::read_dir("/dev/shm").map_or(0, |d| {
        d.flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .count()
    })
}

/// `sdmctl status` answers ok within its 5 s timeout (the daemon is not stalled).
fn assert_status_answers(domain: &str) {
    let (s, out, err) = run(
        &bin("sdmctl"),
        &["--domain", domain, "--timeout-ms", "5000", "status"],
    );
    assert!(s.success(), "status failed: {out} {err}");
}

#[test]
fn a_short_fuzz_run_leaves_the_daemon_alive_with_every_answer_well_formed() {
    let sdmd = bin("sdmd");
    let (s, out, err) = run(
        &bin("sdm-bench"),
        &[
            "fuzz",
            "--payloads",
            "3000",
            "--seed",
            "7",
            "--json",
            "--sdmd",
            sdmd.to_str().unwrap(),
        ],
    );
    let line = out
        .lines()
        .next()
        .unwrap_or_else(|| panic!("no report: {err}"));
    let v: serde_json::Value = serde_json::from_str(line).unwrap();
    assert_eq!(v["panics"], 0, "the daemon panicked: {v}\n{err}");
    assert_eq!(v["sent"], 3000, "{v}");
    assert!(v["answered"].as_u64().unwrap() > 1000, "{v}");
    assert_eq!(v["malformed_answers"], 0, "{v}");
    assert_eq!(v["daemon_alive"], true, "{v}");
    assert_eq!(v["clean_exit"], true, "{v}");
    assert!(s.success(), "{err}");
}

/// Found by `sdm-bench fuzz`: a stream sample whose `stream_seq` is `u64::MAX` overflows
/// `seq + 1` in the daemon's stream tracking (service/src/daemon/streams.rs): a panic that
/// kills the daemon in a build with overflow checks, a wrapped counter without.
#[test]
fn stream_seqs_at_the_top_of_u64_leave_the_daemon_serving() {
    let domain = Domain::new("seqmax");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let raw = Raw::open(domain.name(), "arm");
    let services = wire::MemoryServices::new("arm").unwrap();
    let stream = wire::qos::stream(
        raw.node()
            .service_builder(&services.stream)
            .publish_subscribe::<wire::StreamSample>(),
    )
    .open_or_create()
    .unwrap();
    let publisher = stream
        .publisher_builder()
        .backpressure_strategy(wire::qos::STREAM_PUBLISHER_BACKPRESSURE)
        .create()
        .unwrap();
    let wake = wire::qos::wake(raw.node().service_builder(&services.stream_wake).event())
        .open_or_create()
        .unwrap()
        .notifier_builder()
        .default_event_id(EventId::new(wire::wake_id::SAMPLE))
        .create()
        .unwrap();
    publisher.update_connections().unwrap();
    let state = wire::WireState::six(1, 1, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0.0; 6]);
    // Also found by the fuzzer: two gaps of nearly 2^64 samples each overflowed the count of
    // lost samples.
    let sends = [
        (0x5eed, u64::MAX, 1),
        (0x5eed, 0, 2),
        (0x5eee, 0, 3),
        (0x5eee, u64::MAX - 1, 4),
        (0x5eef, 0, 5),
        (0x5eef, u64::MAX - 1, 6),
    ];
    for (stream, seq, index) in sends {
        let mut s = state;
        s.index = index;
        assert_eq!(
            publisher
                .send_copy(wire::StreamSample::new(stream, seq, s))
                .unwrap(),
            1
        );
        wake.notify().unwrap();
    }
    let arm = wire::WireName::new("arm").unwrap();
    let stats = raw.call(wire::Request::stats(1, arm));
    assert_eq!(stats.status_code(), Ok(wire::ErrorCode::Ok));
    assert!(
        daemon.wait(Duration::from_millis(200)).is_none(),
        "sdmd exited"
    );
    assert!(!daemon.log().contains("panicked"), "{}", daemon.log());
    assert!(daemon.stop().success(), "{}", daemon.log());
}

#[test]
fn the_bomb_memory_is_refused_and_status_still_answers() {
    let domain = Domain::new("bomb");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let d = domain.name();
    let (s, out, err) = run(
        &bin("sdmctl"),
        &[
            "--domain",
            d,
            "create",
            "bomb",
            "--capacity",
            "4294967295",
            "--min-active",
            "4294967295",
        ],
    );
    // limit-reached has its own exit status.
    assert_eq!(s.code(), Some(4), "{out} {err}");
    // The code's name (limit-reached) or its text (limit reached).
    assert!(
        err.contains("limit-reached") || err.contains("limit reached"),
        "{err}"
    );
    let started = Instant::now();
    assert_status_answers(d);
    let (s, out, _) = run(&bin("sdmctl"), &["--domain", d, "list"]);
    assert!(s.success() && !out.contains("bomb"), "{out}");
    // Generous: "answers at all within seconds", not a latency bound.
    assert!(started.elapsed() < Duration::from_secs(10));
    assert!(daemon.stop().success(), "{}", daemon.log());
}

fn connect(domain: &str) -> Client {
    Client::builder()
        .domain(domain)
        .memory("arm")
        .timeout(Duration::from_secs(10))
        .connect()
        .unwrap()
}

fn counts(daemon: &Daemon, domain: &str) -> (usize, usize) {
    (fds(daemon.pid()), shm_entries(domain))
}

#[test]
fn connect_disconnect_cycles_leak_no_file_descriptors_and_no_shared_memory() {
    let domain = Domain::new("cycles");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let d = domain.name();
    let q = [10.0, 20.0, 30.0, 0.0, 45.0, 0.0];
    // A first cycle creates what exists once per domain (the wake events of the reply path).
    connect(d).predict(&q).unwrap();
    assert!(eventually(Duration::from_secs(5), || {
        std::thread::sleep(Duration::from_millis(200));
        let a = counts(&daemon, d);
        std::thread::sleep(Duration::from_millis(200));
        a == counts(&daemon, d)
    }));
    let before = counts(&daemon, d);
    for _ in 0..200 {
        let mut c = connect(d);
        c.predict(&q).unwrap();
    }
    // While a client is connected, its ports show in both counters: the comparison can fail.
    let during = {
        let _c = connect(d);
        counts(&daemon, d)
    };
    assert!(during.1 > before.1, "a connected client adds shm entries");
    let settled = eventually(Duration::from_secs(5), || {
        let (f, s) = counts(&daemon, d);
        f <= before.0 && s <= before.1
    });
    assert!(settled, "before {before:?}, after {:?}", counts(&daemon, d));
    assert_status_answers(d);
    assert!(daemon.stop().success(), "{}", daemon.log());
}
