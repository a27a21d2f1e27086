//! Integrity (issue 11): one daemon per data directory, nothing refused reported as success,
//! one failing memory never stops the rest — each over real processes and shared memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::os::unix::fs::PermissionsExt;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use sdm_client::{Client, Control, ErrorCode, MemorySettings, MemoryState, RequestError, State};
use sdm_service::launch::limit_command;
use sdm_tests::{Daemon, DaemonOptions, Domain, RawStream, bin, client, raw_node, run, wire};

fn state(seq_id: u32, i: u32) -> State {
    sdm_tests::spread_state(seq_id, i)
}

/// Runs sdmd to its exit (it is expected not to become ready).
fn sdmd_exit(domain: &str, dir: &Path, file_size: Option<u64>) -> (Option<i32>, String) {
    let mut cmd = Command::new(bin("sdmd"));
    cmd.args(["--domain", domain, "--data-dir"])
        .arg(dir)
        .env("RUST_LOG", "info");
    if file_size.is_some() {
        // The file size limit applies to iceoryx2's shared-memory files too: at the default
        // 128 client slots the servers' segments (16 MB each) would not fit under it.
        cmd.args(["--max-clients", "16"]);
        limit_command(&mut cmd, file_size, None);
    }
    let out = cmd.output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code(), text)
}

#[test]
fn a_second_daemon_on_the_same_data_dir_is_refused_and_the_first_keeps_its_writes() {
    let (a, b) = (Domain::new("lock-a"), Domain::new("lock-b"));
    let dir = tempfile::tempdir().unwrap();
    let mut first = Daemon::start(a.name(), dir.path(), &DaemonOptions::default());
    let (code, text) = sdmd_exit(b.name(), dir.path(), None);
    assert_eq!(code, Some(4), "{text}");
    assert!(
        text.contains(&dir.path().display().to_string())
            && text.contains(&format!("pid {}", first.pid())),
        "the refusal names the data dir and the holder: {text}"
    );
    // The first daemon is undisturbed and keeps what it acknowledged across a restart.
    let mut c = client(a.name(), "arm");
    for i in 0..20 {
        c.write(&state(1, i)).unwrap();
    }
    drop(c);
    assert!(first.stop().success());
    let restarted = Daemon::start(a.name(), dir.path(), &DaemonOptions::default());
    let stats = client(restarted.domain(), "arm").stats().unwrap();
    assert_eq!(stats.writes, 19);
}

#[test]
fn a_second_daemon_on_the_same_domain_says_so() {
    let domain = Domain::new("dom2");
    let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let _first = Daemon::start(domain.name(), d1.path(), &DaemonOptions::default());
    let (code, text) = sdmd_exit(domain.name(), d2.path(), None);
    assert_eq!(code, Some(4), "{text}");
    assert!(text.contains("already serves domain"), "{text}");
    assert!(!text.contains("ExceedsMaxSupportedServers"), "{text}");
}

#[test]
fn a_flush_reports_an_interior_gap_and_waits_for_samples_not_yet_sent() {
    let domain = Domain::new("gap");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let s = RawStream::open(domain.name(), "arm", 0x5eed_0001);
    for (seq, i) in [(0, 0), (1, 1), (3, 3)] {
        s.send(seq, &state(5, i));
    }
    let r = s.flush(1, 3, 2000);
    assert_eq!(
        r.status_code(),
        Ok(ErrorCode::StreamGap),
        "{}",
        r.message_str()
    );
    assert_eq!(r.report.missing, 1);
    assert_eq!(r.report.ranges(), &[[2, 2]]);
    assert!(r.message_str().contains("2..=2"), "{}", r.message_str());
    // Reported once: the stream goes on, and a clean stretch flushes ok.
    s.send(4, &state(5, 4));
    let r = s.flush(1, 4, 2000);
    assert!(r.is_ok(), "{}", r.message_str());

    // A barrier beyond what was sent waits for the samples instead of failing at once…
    let memory = wire::WireName::new("arm").unwrap();
    let mut early = wire::Request::flush(2, memory, s.id, 6);
    early.timeout_ms = 5000;
    let pending = s.raw.send(early);
    std::thread::sleep(Duration::from_millis(150));
    assert!(pending.receive().unwrap().is_none(), "it waits");
    s.send(5, &state(5, 5));
    s.send(6, &state(5, 6));
    let started = Instant::now();
    let answer = loop {
        if let Some(r) = pending.receive().unwrap() {
            break *r.payload();
        }
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "answered once they arrived"
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    assert!(answer.is_ok(), "{}", answer.message_str());
    // …and answers stream-gap when its time is up.
    let started = Instant::now();
    let r = s.flush(1, 9, 300);
    assert_eq!(r.status_code(), Ok(ErrorCode::StreamGap));
    assert!(started.elapsed() >= Duration::from_millis(250));
}

#[test]
fn refused_samples_are_reported_to_their_stream() {
    let domain = Domain::new("refused");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut c = client(domain.name(), "arm");
    let seq = c.new_sequence().unwrap();
    for i in 0..10 {
        let mut s = state(seq, i);
        if i == 4 {
            s.joints[0] = 999.0;
        }
        if i == 7 {
            s.joints[2] = f64::NAN;
        }
        c.stream(&s).unwrap();
    }
    match c.flush() {
        Err(RequestError::Stream { code, report }) => {
            assert_eq!(code, ErrorCode::SamplesRefused);
            assert_eq!(report.refused, 2);
            assert_eq!(report.refused_samples, [4, 7]);
            assert!(report.message.contains("999"), "{}", report.message);
        }
        other => panic!("a refusal must not be reported as success: {other:?}"),
    }
    // Reported once; the next flush covers only what came after.
    c.stream(&state(seq, 10)).unwrap();
    assert!(c.flush().is_ok());
    // The crate-level example run twice against one memory: the second run's samples do
    // not follow the first's and are refused — loudly.
    let mut again = client(domain.name(), "arm");
    for i in 0..5 {
        again.stream(&state(seq, i)).unwrap();
    }
    assert!(matches!(
        again.flush(),
        Err(RequestError::Stream {
            code: ErrorCode::SamplesRefused,
            ..
        })
    ));
}

#[test]
fn fresh_sequence_ids_never_collide_and_an_open_sequence_belongs_to_its_stream() {
    let domain = Domain::new("seqid");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let (mut a, mut b) = (client(domain.name(), "arm"), client(domain.name(), "arm"));
    let (sa, sb) = (a.new_sequence().unwrap(), b.new_sequence().unwrap());
    assert_ne!(sa, sb, "two demonstrations get two ids");
    // Two streams on one open sequence: the second is refused while the first lives.
    for i in 0..5 {
        a.stream(&state(sa, i)).unwrap();
    }
    a.flush().unwrap();
    b.stream(&state(sa, 5)).unwrap();
    let second = b.flush();
    assert!(
        matches!(
            second,
            Err(RequestError::Stream {
                code: ErrorCode::SamplesRefused,
                ..
            })
        ),
        "the second stream's flush: {second:?}"
    );
    // Once the owner is gone, its orphaned sequence is ended: the next stream starts afresh
    // instead of being paired with the dead one's last state.
    drop(a);
    let mut c = client(domain.name(), "arm");
    let writes = c.stats().unwrap().writes;
    let cleaned = sdm_tests::eventually(Duration::from_secs(10), || {
        c.stream(&state(sa, 100)).unwrap();
        c.flush().is_ok()
    });
    assert!(cleaned, "the orphaned sequence was taken over");
    let stats = c.stats().unwrap();
    assert_eq!(
        stats.writes, writes,
        "the first state of the new run pairs with nothing"
    );
}

#[test]
fn a_stream_carries_on_across_daemon_restarts_without_losing_a_sample() {
    let domain = Domain::new("restart");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut c = client(domain.name(), "arm");
    let seq = c.new_sequence().unwrap();
    for i in 0..300u32 {
        if i == 100 {
            assert!(daemon.stop().success());
            daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        }
        if i == 200 {
            daemon.kill();
            daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        }
        c.stream(&state(seq, i)).unwrap();
    }
    c.flush().unwrap();
    let stats = c.stats().unwrap();
    assert_eq!(stats.writes, 299, "every pair written exactly once");
    assert_eq!(stats.applied_seq, 300, "every sample logged exactly once");
}

/// Every file the daemon writes is limited to this size: a write past it fails (EFBIG), as a
/// full disk fails with ENOSPC. Room for iceoryx2's segments (about 2 MB), not for a large
/// log or snapshot.
const FILE_LIMIT: u64 = 4 << 20;

/// Streams `n` states of a fresh sequence into `c`.
fn stream_many(c: &mut Client, n: u32) -> u32 {
    let seq = c.new_sequence().unwrap();
    for i in 0..n {
        c.stream(&state(seq, i)).unwrap();
    }
    seq
}

#[test]
fn a_failing_memory_does_not_take_the_others_down_and_a_failed_snapshot_is_retried() {
    let domain = Domain::new("fail");
    let dir = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        file_size_limit: Some(FILE_LIMIT),
        // The limit applies to the shared-memory segments too (see sdmd_exit).
        args: vec!["--max-clients".into(), "16".into()],
        ..DaemonOptions::default()
    };
    let _daemon = Daemon::start(domain.name(), dir.path(), &options);
    let mut control = Control::connect(domain.name()).unwrap();
    let counters = MemorySettings {
        mode: Some(sdm_client::Mode::SumCode),
        storage: Some(sdm_client::Storage::Counters),
        ..MemorySettings::default()
    };
    control
        .create("sc", &sdm_tests::explicit(counters))
        .unwrap();

    // A snapshot of "sc" (45 KB of counters per location, 120 locations) does not fit: it
    // fails, is counted, and the memory keeps serving.
    let mut sc = client(domain.name(), "sc");
    let sc_seq = stream_many(&mut sc, 120);
    sc.flush().unwrap();
    let err = sc.snapshot().unwrap_err();
    assert_eq!(err.code(), Some(ErrorCode::StorageFailure), "{err}");
    let stats = sc.stats().unwrap();
    assert_eq!(stats.snapshot_failures, 1);
    assert_eq!(stats.state, Some(MemoryState::Serving));
    sc.write(&state(sc_seq, 120)).unwrap();
    assert!(sc.predict(&state(1, 0).joints).unwrap().state.is_some());

    // Memory "arm"'s log outgrows the limit: arm fails, sc and the daemon carry on.
    let mut arm = client(domain.name(), "arm");
    stream_many(&mut arm, 40_000);
    let e = arm.flush().unwrap_err();
    assert_eq!(e.code(), Some(ErrorCode::StorageFailure), "{e}");
    let e = arm.predict(&state(1, 3).joints).unwrap_err();
    assert_eq!(
        e.code(),
        Some(ErrorCode::StorageFailure),
        "a failed memory refuses work"
    );
    assert_eq!(arm.stats().unwrap().state, Some(MemoryState::Failed));
    assert!(
        sc.predict(&state(1, 0).joints).is_ok(),
        "the other memory serves"
    );
    sc.write(&state(sc_seq, 121)).unwrap();
    let info = control.status().unwrap();
    assert_eq!(info.memories_failed, 1);
    let states = control.memories().unwrap();
    assert!(states.contains(&("arm".to_owned(), Some(MemoryState::Failed))));
    assert!(states.contains(&("sc".to_owned(), Some(MemoryState::Serving))));
    let (st, out, _) = run(&bin("sdmctl"), &["--domain", domain.name(), "status"]);
    assert!(st.success());
    assert!(out.contains("arm (FAILED)"), "{out}");
}

#[test]
fn start_up_on_storage_that_cannot_be_written_exits_1_with_one_message() {
    let domain = Domain::new("nospace");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut c = client(domain.name(), "arm");
    stream_many(&mut c, 40_000);
    c.flush().unwrap();
    drop(c);
    // A crash leaves a 5 MB log; recovery rewrites its tail, which no longer fits.
    daemon.kill();
    drop(daemon);
    let (code, text) = sdmd_exit(domain.name(), dir.path(), Some(FILE_LIMIT));
    assert_eq!(code, Some(1), "a retry may cure it: {text}");
    let line = text
        .lines()
        .find(|l| l.contains("File too large"))
        .unwrap_or_else(|| panic!("the cause is named: {text}"));
    assert_eq!(
        line.matches("File too large").count(),
        1,
        "said once: {line}"
    );
    // Without the limit the same files recover completely.
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    assert_eq!(
        client(daemon.domain(), "arm").stats().unwrap().applied_seq,
        40_000
    );
}

#[test]
fn shutdown_is_announced_and_requests_while_stopping_get_shutting_down() {
    let domain = Domain::new("stop");
    let dir = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        args: vec!["--shutdown-grace-ms".into(), "3000".into()],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), dir.path(), &options);
    let mut c = client(domain.name(), "arm");
    c.write(&state(1, 0)).unwrap();
    let node = raw_node(domain.name());
    let ids = sdm_tests::term_and_await_shutdown(&node, &daemon, "arm", Duration::from_secs(5));
    assert!(
        ids.contains(&wire::wake_id::SHUTDOWN),
        "SHUTDOWN received: {ids:?}"
    );
    match c.predict(&state(1, 0).joints) {
        Err(RequestError::ShuttingDown(_)) => {}
        other => panic!("expected shutting-down while the daemon stops, got {other:?}"),
    }
    let status = daemon.wait(Duration::from_secs(20)).unwrap();
    assert!(
        status.success(),
        "{status:?} {}",
        status.signal().unwrap_or(0)
    );
}

#[test]
fn radius_zero_is_kept_and_files_are_private_whatever_the_umask() {
    let domain = Domain::new("modes");
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let options = DaemonOptions {
        umask: Some(0o022),
        ..DaemonOptions::default()
    };
    let daemon = Daemon::start(domain.name(), &data, &options);
    let (st, out, err) = run(
        &bin("sdmctl"),
        &[
            "--domain",
            daemon.domain(),
            "--json",
            "create",
            "zero",
            "--radius",
            "0",
            "--seed",
            "0",
        ],
    );
    assert!(st.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["settings"]["radius"], 0.0, "{out}");
    let mut c = client(daemon.domain(), "zero");
    c.write(&state(1, 0)).unwrap();
    c.write(&state(1, 1)).unwrap();
    c.snapshot().unwrap();
    let mut checked = 0;
    let mut stack = vec![data.clone()];
    while let Some(d) = stack.pop() {
        let mode = std::fs::metadata(&d).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o700, "{}", d.display());
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let mode = std::fs::metadata(&p).unwrap().permissions().mode() & 0o777;
                assert_eq!(mode, 0o600, "{}", p.display());
                checked += 1;
            }
        }
    }
    assert!(
        checked >= 5,
        "lock, manifest, snapshots and logs were checked: {checked}"
    );
}

#[test]
fn two_learns_at_once_into_one_memory_each_keep_their_own_sequence() {
    let domain = Domain::new("twolearn");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let (st, _, err) = run(
        &bin("sdmctl"),
        &[
            "--domain",
            daemon.domain(),
            "create",
            "both",
            "--mode",
            "sum-code",
        ],
    );
    assert!(st.success(), "{err}");
    let learn = |task: &str| {
        Command::new(bin("sim-arm"))
            .args([
                "learn",
                "--task",
                task,
                "--domain",
                daemon.domain(),
                "--memory",
                "both",
            ])
            .output()
            .unwrap()
    };
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| learn("A"));
        let b = s.spawn(|| learn("B"));
        (a.join().unwrap(), b.join().unwrap())
    });
    let mut learnt = Vec::new();
    for (task, out) in [("A", &a), ("B", &b)] {
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            learnt.push(task);
        } else {
            // Refused, then loudly: a message and a non-zero exit, never a silent mix.
            assert!(!stderr.trim().is_empty(), "{task}: {stdout}");
        }
    }
    assert!(
        !learnt.is_empty(),
        "at least one learn went through: {a:?} {b:?}"
    );
    for task in learnt {
        let (st, out, err) = run(
            &bin("sim-arm"),
            &[
                "run",
                "--task",
                task,
                "--domain",
                daemon.domain(),
                "--memory",
                "both",
                "--json",
            ],
        );
        assert!(st.success(), "{task}: {err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let report = &v["report"];
        assert_eq!(
            report["reached_end"], true,
            "task {task} is followed to its own end: {out}"
        );
        assert_eq!(report["errors"], 0, "task {task}: {out}");
    }
}

#[test]
fn a_data_directory_that_cannot_be_written_exits_1_with_one_message() {
    let domain = Domain::new("rodir");
    // sysfs refuses new directories (EPERM, for root too): like a read-only file system, a
    // retry may cure it once the operator fixes the path.
    let dir = Path::new("/sys/fs").join(domain.name());
    let (code, text) = sdmd_exit(domain.name(), &dir, None);
    assert_eq!(code, Some(1), "{text}");
    let line = text
        .lines()
        .find(|l| l.contains("data directory"))
        .unwrap_or_else(|| panic!("the data directory is named: {text}"));
    assert!(line.contains(&dir.display().to_string()), "{line}");
    assert_eq!(line.matches("os error").count(), 1, "said once: {line}");
}
