//! The client library as a controller uses it: moved into its control thread, bounded by
//! its timeout whatever the daemon does, waiting for a daemon that starts later, and
//! following a k-fold memory with the history it keeps.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use sdm_client::{Client, ConnectError, MemorySettings, Poll, RequestError, State};
use sdm_tests::{Daemon, DaemonOptions, Domain, eventually, process_state};

fn state(seq_id: u32, i: u32) -> State {
    let t = f64::from(i);
    State::new(
        seq_id,
        i,
        [10.0 + t, 20.0, 30.0 - 0.5 * t, 0.0, 40.0, 0.0],
        [0.3, 0.1, 0.6, 0.0, 0.0, 0.0],
    )
}

#[test]
fn a_client_built_in_main_works_in_the_control_thread() {
    let domain = Domain::new("send");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = Client::builder().domain(daemon.domain()).connect().unwrap();
    let far = |i: u32| {
        let mut s = state(1, i);
        s.joints[0] = 10.0 * f64::from(i);
        s
    };
    client.write(&far(0)).unwrap();
    let joined = std::thread::spawn(move || {
        client.write(&far(1)).unwrap();
        client.write(&far(2)).unwrap();
        client.predict(&far(0).joints).unwrap()
    })
    .join()
    .unwrap();
    assert_eq!(joined.state.map(|s| s.index), Some(1));
}

/// `Client::control` hands the control connection out as `&mut`, so it can be swapped out of
/// a client and moved to another thread. The client's own ports come from a node of their
/// own (the `Send` of sdm_client's `Client`), so both go on working: the control connection
/// asked 200 times on the other thread while the client streams and predicts on this one.
#[test]
fn a_control_connection_taken_from_a_client_works_on_another_thread() {
    let domain = Domain::new("swap");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = Client::builder().domain(daemon.domain()).connect().unwrap();
    let replacement = sdm_client::Control::connect(daemon.domain()).unwrap();
    let taken = std::mem::replace(client.control(), replacement);
    let other = std::thread::spawn(move || {
        let mut taken = taken;
        (0..200)
            .map(|_| taken.status().unwrap().pid)
            .collect::<Vec<_>>()
    });
    for i in 0..100 {
        client.stream(&state(3, i)).unwrap();
        client.predict(&state(3, 0).joints).unwrap();
    }
    let pids = other.join().unwrap();
    assert!(pids.iter().all(|&p| p == daemon.pid()), "{pids:?}");
    let stats = client.flush().unwrap();
    assert_eq!((stats.stream_samples, stats.predictions), (100, 100));
    assert!(client.control().status().is_ok());
}

/// How far past a 1 ms timeout each of `n` predicts returns (all must time out).
fn overruns(c: &mut Client, n: usize, what: &str) -> Vec<Duration> {
    let timeout = Duration::from_millis(1);
    c.set_timeout(timeout);
    let mut over: Vec<Duration> = (0..n)
        .map(|_| {
            let started = Instant::now();
            let r = c.predict(&state(1, 0).joints);
            let took = started.elapsed();
            assert!(matches!(r, Err(RequestError::Timeout(_))), "{what}: {r:?}");
            took.saturating_sub(timeout)
        })
        .collect();
    over.sort();
    over
}

/// The bounds are generous on purpose: this machine is shared (the distribution is a
/// benchmark, `sdm-bench timeouts`). What is tested is that the wait is not made of
/// scheduler ticks: iceoryx2's own timed wait overran a 1 ms timeout by 7–11 ms here.
fn assert_bounded(over: &[Duration], what: &str) {
    let median = over[over.len() / 2];
    let worst = over[over.len() - 1];
    assert!(
        median < Duration::from_millis(3),
        "{what}: median overrun {median:?} ({over:?})"
    );
    assert!(
        worst < Duration::from_millis(50),
        "{what}: worst overrun {worst:?}"
    );
}

#[test]
fn a_paused_dead_or_stopped_daemon_cannot_hold_a_call_past_its_timeout() {
    for poll in [Poll::Blocking, Poll::Spin] {
        let connect = |d: &Daemon| {
            let mut c = Client::builder()
                .domain(d.domain())
                .poll(poll)
                .connect()
                .unwrap();
            c.predict(&state(1, 0).joints).unwrap();
            c
        };
        let domain = Domain::new("pause");
        let dir = tempfile::tempdir().unwrap();
        let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        let mut c = connect(&daemon);
        daemon.signal(libc::SIGSTOP);
        // The signal is asynchronous: a request sent at once may still be answered.
        assert!(eventually(Duration::from_secs(5), || process_state(
            daemon.pid()
        ) == Some('T')));
        let over = overruns(&mut c, 21, "paused");
        daemon.signal(libc::SIGCONT);
        assert_bounded(&over, &format!("{poll:?}, paused"));
        c.set_timeout(Duration::from_secs(5));
        c.predict(&state(1, 0).joints).unwrap();
        assert!(daemon.stop().success(), "{}", daemon.log());
        let over = overruns(&mut c, 21, "stopped");
        assert_bounded(&over, &format!("{poll:?}, stopped"));
        drop(c);

        let domain = Domain::new("killed");
        let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        let mut c = connect(&daemon);
        daemon.kill();
        let over = overruns(&mut c, 21, "killed");
        assert_bounded(&over, &format!("{poll:?}, killed"));
    }
}

#[test]
fn a_client_can_wait_for_a_daemon_that_starts_later() {
    let domain = Domain::new("waitd");
    let dir = tempfile::tempdir().unwrap();
    let name = domain.name().to_owned();
    let nothing = Client::builder().domain(&name).connect();
    assert!(matches!(nothing, Err(ConnectError::NoDaemon { .. })));
    let waiter = std::thread::spawn(move || {
        Client::builder()
            .domain(&name)
            .wait_for_daemon(Duration::from_secs(30))
            .connect()
            .map(|c| c.memory().to_owned())
    });
    std::thread::sleep(Duration::from_millis(300));
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    assert_eq!(waiter.join().unwrap().unwrap(), "arm");
}

#[test]
fn predict_next_keeps_the_history_a_folded_memory_needs() {
    let domain = Domain::new("folds");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut control = sdm_client::Control::connect(daemon.domain()).unwrap();
    let settings = MemorySettings {
        folds: Some(2),
        ..MemorySettings::default()
    };
    let stats = control
        .create("k2", &sdm_tests::explicit(settings))
        .unwrap();
    assert_eq!(stats.settings.folds, Some(2));
    let mut c = Client::builder()
        .domain(daemon.domain())
        .memory("k2")
        .connect()
        .unwrap();
    let seq = c.new_sequence().unwrap();
    for i in 0..30 {
        c.stream(&state(seq, i)).unwrap();
    }
    c.end_sequence(seq).unwrap();
    // Closed loop with the client's own history: it follows the sequence forward.
    let mut q = state(seq, 0).joints;
    let mut last = 0;
    for _ in 0..10 {
        let p = c.predict_next(&q).unwrap();
        let s = p.state.expect("a prediction");
        assert!(s.index >= last, "moves forward: {} after {last}", s.index);
        last = s.index;
        q = s.joints;
    }
    assert!(last >= 5, "followed {last} samples in 10 steps");
    // The explicit form equals predict_next for the same history.
    c.reset_history();
    let a = c.predict_next(&state(seq, 3).joints).unwrap();
    let b = c
        .predict_with_history(
            &state(seq, 4).joints,
            &[state(seq, 3).joints],
            sdm_client::PredictOptions::default(),
        )
        .unwrap();
    let via_next = c.predict_next(&state(seq, 4).joints).unwrap();
    assert_eq!(via_next.state, b.state);
    assert!(a.state.is_some());
}

/// The daemon answers a request and lets go of it at once: a client that looks at the
/// connection between the two must take the answer, not send the request again. Before the
/// client looked for an answer once more, a spinning client had 1-4 % of its requests served
/// twice on this 2-core machine; each shows as one refusal too many, or a write counted as
/// its own repeat.
#[test]
fn each_request_is_served_once_however_its_answer_meets_the_client() {
    const PER_CLIENT: u32 = 4000;
    for poll in [Poll::Spin, Poll::Blocking] {
        let domain = Domain::new("once");
        let dir = tempfile::tempdir().unwrap();
        let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        let connect = || {
            Client::builder()
                .domain(daemon.domain())
                .poll(poll)
                .timeout(Duration::from_secs(10))
                .connect()
                .unwrap()
        };
        let mut watcher = connect();
        let before = watcher.stats().unwrap();
        let mut far = state(1, 0).joints;
        far[0] = 400.0;
        // Spinning clients, one more than the cores beside the daemon's, would wait for
        // the scheduler's tick on every call.
        let clients = if poll == Poll::Spin { 1 } else { 2 };
        std::thread::scope(|s| {
            for seq_id in 1..=clients {
                let mut c = connect();
                s.spawn(move || {
                    for k in 0..PER_CLIENT {
                        match c.predict(&far) {
                            Err(RequestError::Refused { .. }) => {}
                            other => panic!("{poll:?}, request {k}: {other:?}"),
                        }
                        // Writes wait for the log: fewer of them keep the test short.
                        if k % 10 == 0 {
                            let along = state(seq_id, k % 100);
                            c.write(&State::new(seq_id, k, along.joints, along.pose))
                                .unwrap();
                        }
                    }
                });
            }
        });
        let after = watcher.stats().unwrap();
        assert_eq!(
            (
                after.errors_refused - before.errors_refused,
                after.duplicates - before.duplicates
            ),
            (u64::from(clients * PER_CLIENT), 0),
            "{poll:?}: (refusals, repeated writes) served"
        );
    }
}
