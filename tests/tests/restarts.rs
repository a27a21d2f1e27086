//! A client across daemon outages (issue 26): an orderly stop (SIGTERM), a crash (SIGKILL)
//! and a pause (SIGSTOP/SIGCONT), each with states streamed while the daemon is away. After
//! the daemon is back the memory must hold exactly what an uninterrupted run writes, `flush`
//! must answer within its timeout, and `stream` must never stall the control loop.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use sdm_client::{Client, ConnectError, Control, ErrorCode, Poll, RequestError, State};
use sdm_tests::{Daemon, DaemonOptions, Domain, RawStream, bits, demo};

/// How the daemon is taken away.
#[derive(Debug, Clone, Copy)]
enum Outage {
    Term,
    Kill,
    Stop,
}

/// A generous bound for one `stream` call while no daemon answers: far above the 1 ms it
/// waits, far below the client's timeout it used to wait.
const STREAM_BOUND: Duration = Duration::from_millis(250);

fn connect(domain: &str, memory: &str, timeout: Duration) -> Client {
    Client::builder()
        .domain(domain)
        .memory(memory)
        .timeout(timeout)
        .connect()
        .expect("connect")
}

/// Streams `states[range]`, each call within [`STREAM_BOUND`], the last of the demo with the
/// end flag.
fn stream(c: &mut Client, states: &[State], range: std::ops::Range<usize>) {
    for i in range {
        let started = Instant::now();
        if i + 1 == states.len() {
            c.stream_last(&states[i]).expect("stream the last state");
        } else {
            c.stream(&states[i]).expect("stream a state");
        }
        let took = started.elapsed();
        assert!(
            took < STREAM_BOUND,
            "stream() took {took:?} while the daemon was away"
        );
    }
}

/// The same states streamed without an outage into memory `reference`: what the memory must
/// hold.
fn reference(domain: &str, states: &[State]) -> (u64, Vec<Vec<u64>>) {
    let mut control = Control::connect(domain).unwrap();
    control
        .create(
            "reference",
            &sdm_tests::explicit(sdm_client::MemorySettings::default()),
        )
        .unwrap();
    let mut r = connect(domain, "reference", Duration::from_secs(10));
    stream(&mut r, states, 0..states.len());
    r.flush().unwrap();
    let answers = states
        .iter()
        .map(|s| bits(&r.predict(&s.joints).unwrap()))
        .collect();
    (r.stats().unwrap().writes, answers)
}

fn across(outage: Outage) {
    let domain = Domain::new(&format!("out{outage:?}"));
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let states = demo(7, 40);
    let timeout = Duration::from_secs(3);
    let mut c = connect(domain.name(), "arm", timeout);
    stream(&mut c, &states, 0..10);
    c.flush().unwrap();

    match outage {
        Outage::Term => assert!(daemon.stop().success()),
        Outage::Kill => daemon.kill(),
        Outage::Stop => daemon.signal(libc::SIGSTOP),
    }
    // While the daemon is away: states stream on without stalling, and a flush answers
    // within its timeout naming what no daemon took.
    stream(&mut c, &states, 10..25);
    let started = Instant::now();
    let away = c.flush();
    let took = started.elapsed();
    assert!(
        took < timeout + Duration::from_secs(1),
        "the flush took {took:?} (timeout {timeout:?})"
    );
    match (outage, away) {
        (
            Outage::Term,
            Err(RequestError::NotDelivered {
                count,
                first_index,
                last_index,
                ..
            }),
        ) => {
            assert_eq!(count, 15, "every state streamed while away is named");
            assert_eq!((first_index, last_index), (10, 24));
        }
        // A paused daemon took the states into its buffer but cannot answer; so does a
        // killed one until a new process on the domain removes its ports.
        (
            Outage::Stop | Outage::Kill,
            Err(RequestError::Timeout(_) | RequestError::NotDelivered { .. }),
        ) => {}
        (_, other) => panic!("a flush with no daemon must not succeed: {other:?}"),
    }
    assert!(c.stream_queue().unconfirmed >= 15);

    match outage {
        Outage::Term | Outage::Kill => {
            daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        }
        Outage::Stop => daemon.signal(libc::SIGCONT),
    }
    stream(&mut c, &states, 25..states.len());
    let started = Instant::now();
    let stats = c.flush().expect("the flush after the restart");
    assert!(started.elapsed() < timeout + Duration::from_secs(1));
    assert_eq!(c.stream_queue().unconfirmed, 0);
    // A second flush with nothing new answers at once (no stream left to wait for).
    c.flush().expect("a flush with nothing unconfirmed");

    let (writes, answers) = reference(domain.name(), &states);
    assert_eq!(
        stats.writes, writes,
        "{outage:?}: the memory holds what an uninterrupted run writes"
    );
    for (s, want) in states.iter().zip(&answers) {
        assert_eq!(&bits(&c.predict(&s.joints).unwrap()), want);
    }
    drop(daemon);
}

#[test]
fn states_streamed_across_an_orderly_stop_are_applied_exactly_once() {
    across(Outage::Term);
}

#[test]
fn states_streamed_across_a_crash_are_applied_exactly_once() {
    across(Outage::Kill);
}

#[test]
fn states_streamed_across_a_pause_are_applied_exactly_once() {
    across(Outage::Stop);
}

#[test]
fn a_thousand_streams_in_a_row_return_at_once_while_no_daemon_runs() {
    let domain = Domain::new("away");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut c = connect(domain.name(), "arm", Duration::from_secs(5));
    assert!(daemon.stop().success());
    // A back-and-forth motion, so that a thousand states stay within the joint ranges.
    let states: Vec<State> = (0..1000u32)
        .map(|i| {
            let mut s = demo(3, 60)[(i % 60) as usize];
            s.index = i;
            s
        })
        .collect();
    stream(&mut c, &states, 0..1000);
    let q = c.stream_queue();
    assert_eq!((q.undelivered, q.unconfirmed), (1000, 1000));
    // Back: everything arrives.
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let stats = c.flush().unwrap();
    let (writes, _) = reference(domain.name(), &states);
    assert_eq!(stats.writes, writes, "every state applied exactly once");
}

#[test]
fn connecting_without_a_daemon_is_no_daemon_even_while_another_client_holds_the_domain() {
    let domain = Domain::new("nod");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let _other = connect(domain.name(), "arm", Duration::from_secs(5));
    let _other_control = Control::connect(domain.name()).unwrap();
    assert!(daemon.stop().success());
    let started = Instant::now();
    match Control::connect_with(domain.name(), Duration::from_secs(5), Poll::Blocking) {
        Err(ConnectError::NoDaemon { .. }) => {}
        other => panic!("expected NoDaemon, got {other:?}"),
    }
    match Client::builder()
        .domain(domain.name())
        .timeout(Duration::from_secs(5))
        .connect()
    {
        Err(ConnectError::NoDaemon { .. }) => {}
        other => panic!("expected NoDaemon, got {other:?}"),
    }
    assert!(
        started.elapsed() < Duration::from_secs(4),
        "answered without waiting for the timeout"
    );
    // A paused daemon is a timeout, not a missing one.
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    daemon.signal(libc::SIGSTOP);
    match Control::connect_with(domain.name(), Duration::from_millis(500), Poll::Blocking) {
        Err(ConnectError::Request(RequestError::Timeout(_))) => {}
        other => panic!("expected a timeout from a paused daemon, got {other:?}"),
    }
    daemon.signal(libc::SIGCONT);
}

#[test]
fn a_stream_that_starts_late_or_skips_is_not_reported_ok() {
    let domain = Domain::new("late");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let s = RawStream::open(domain.name(), "arm", 0x1a7e);
    let states = demo(9, 10);
    for (seq, state) in states.iter().enumerate().skip(5) {
        s.send(seq as u64, state);
    }
    // First the daemon asks for the samples it is owed…
    let r = s.flush(1, 9, 500);
    assert_eq!(
        r.status_code(),
        Ok(ErrorCode::ResendNeeded),
        "{}",
        r.message_str()
    );
    assert_eq!(r.report.next_seq, 0);
    // …and when they do not come, they are a gap: 0..=4 never arrived, 5..=9 were held back.
    let r = s.flush(2, 9, 500);
    assert_eq!(
        r.status_code(),
        Ok(ErrorCode::StreamGap),
        "{}",
        r.message_str()
    );
    assert_eq!(r.report.missing, 10);
    assert_eq!(r.report.ranges(), &[[0, 9]]);
}

#[test]
fn a_sample_refused_for_its_envelope_is_reported_refused_not_missing() {
    let domain = Domain::new("env");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let s = RawStream::open(domain.name(), "arm", 0xe1e1);
    let states = demo(4, 5);
    s.send(0, &states[0]);
    s.send_with(1, &states[1], |x| x.version = 1);
    s.send_with(2, &states[2], |x| x.flags = 0x4);
    s.send_with(3, &states[3], |x| x.state._reserved = 7);
    s.send(4, &states[4]);
    let r = s.flush(1, 4, 500);
    assert_eq!(
        r.status_code(),
        Ok(ErrorCode::SamplesRefused),
        "{}",
        r.message_str()
    );
    assert_eq!(r.report.refused, 3);
    assert_eq!(r.report.refused_seqs(), &[1, 2, 3]);
    assert_eq!(r.report.missing, 0);
}

#[test]
fn a_repeated_write_is_answered_as_a_repeat_and_counted() {
    use sdm_tests::wire;
    let domain = Domain::new("rep");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let raw = sdm_tests::Raw::open(domain.name(), "arm");
    let memory = wire::WireName::new("arm").unwrap();
    let states = demo(6, 2);
    let write = |id: u64, s: &State| {
        let w = wire::WireState::new(s.seq_id, s.index, s.angles(), s.pose).unwrap();
        raw.call(wire::Request::write(id, memory, w))
    };
    let first = write(1, &states[0]);
    assert!(first.is_ok(), "{}", first.message_str());
    assert_eq!(first.report.applied, 1);
    let second = write(2, &states[1]);
    assert_eq!(second.report.applied, 1);
    let mut c = connect(domain.name(), "arm", Duration::from_secs(5));
    let before = c.stats().unwrap();
    let again = write(3, &states[1]);
    assert!(again.is_ok(), "{}", again.message_str());
    assert_eq!(again.report.applied, 0, "the repeat is told apart");
    let after = c.stats().unwrap();
    assert_eq!(after.writes, before.writes, "nothing applied twice");
    assert_eq!(after.duplicates, before.duplicates + 1, "and it is counted");
}
