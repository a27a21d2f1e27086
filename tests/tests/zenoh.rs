//! The memory over Zenoh (DESIGN.md §12): real sdmd processes serving on loopback TCP, with
//! multicast scouting off, a fresh port and domain per test.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, Instant};

use sdm_client::{Client, ConnectError, Control, RequestError};
use sdm_tests::{
    Daemon, DaemonOptions, Domain, bin, bits, client, demo, free_endpoint, run, teach,
};

fn serving(domain: &str, dir: &std::path::Path, endpoint: &str) -> Daemon {
    Daemon::start(
        domain,
        dir,
        &DaemonOptions {
            args: vec!["--zenoh-listen".into(), endpoint.into()],
            ..DaemonOptions::default()
        },
    )
}

fn remote(endpoint: &str, domain: &str, memory: &str) -> Client {
    Client::builder()
        .zenoh_connect(endpoint)
        .domain(domain)
        .memory(memory)
        .timeout(Duration::from_secs(10))
        .connect()
        .unwrap()
}

#[test]
fn remote_status_create_learn_and_predict_equal_shared_memory() {
    let domain = Domain::new("zsame");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let _d = serving(domain.name(), dir.path(), &endpoint);

    // Control: the same daemon answers on both transports.
    let mut over_zenoh =
        Control::connect_zenoh(&endpoint, domain.name(), Duration::from_secs(10)).unwrap();
    let mut over_shm = Control::connect(domain.name()).unwrap();
    let (a, b) = (over_zenoh.status().unwrap(), over_shm.status().unwrap());
    assert_eq!(
        (a.pid, &a.version, a.memories),
        (b.pid, &b.version, b.memories)
    );

    // A memory created remotely, with the settings of the default one, is a twin of it.
    let settings = client(domain.name(), "arm").settings().clone();
    over_zenoh.create("twin", &settings).unwrap();
    assert_eq!(over_shm.list().unwrap(), vec!["arm", "twin"]);

    // The same demonstration, taught over Zenoh to one and over shared memory to the other.
    let states = demo(1, 60);
    let mut r_arm = remote(&endpoint, domain.name(), "arm");
    let mut l_twin = client(domain.name(), "twin");
    teach(&mut r_arm, &states);
    teach(&mut l_twin, &states);
    let mut l_arm = client(domain.name(), "arm");
    let mut r_twin = remote(&endpoint, domain.name(), "twin");
    let (ra, lt) = (r_arm.stats().unwrap(), l_twin.stats().unwrap());
    let learned = |s: &sdm_client::Stats| {
        (
            s.locations,
            s.writes,
            s.stream_samples,
            s.stream_gaps,
            s.stream_lost,
            s.wal_records,
        )
    };
    assert_eq!(learned(&ra), learned(&lt));
    let writes = l_arm.stats().unwrap().writes;
    assert!(
        writes > 10,
        "the demonstration was learned: {writes} writes"
    );

    for q in &states {
        let expected = bits(&l_arm.predict(&q.joints).unwrap());
        assert_eq!(bits(&r_arm.predict(&q.joints).unwrap()), expected);
        assert_eq!(bits(&l_twin.predict(&q.joints).unwrap()), expected);
        assert_eq!(bits(&r_twin.predict(&q.joints).unwrap()), expected);
    }
}

#[test]
fn remote_refusals_carry_the_shared_memory_codes() {
    let domain = Domain::new("zcode");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let _d = serving(domain.name(), dir.path(), &endpoint);

    let unknown = Client::builder()
        .zenoh_connect(&endpoint)
        .domain(domain.name())
        .memory("nowhere")
        .timeout(Duration::from_secs(10))
        .connect();
    assert!(
        matches!(unknown, Err(ConnectError::UnknownMemory { ref memory }) if memory == "nowhere"),
        "{unknown:?}"
    );
    let mut r = remote(&endpoint, domain.name(), "arm");
    let mut l = client(domain.name(), "arm");
    let nan = [f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0];
    let (re, le) = (r.predict(&nan).unwrap_err(), l.predict(&nan).unwrap_err());
    assert_eq!(format!("{re:?}"), format!("{le:?}"));
}

#[test]
fn a_memory_dropped_and_created_again_is_served_remotely_as_the_new_one() {
    let domain = Domain::new("zagain");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let _d = serving(domain.name(), dir.path(), &endpoint);
    let mut control =
        Control::connect_zenoh(&endpoint, domain.name(), Duration::from_secs(10)).unwrap();
    let settings = client(domain.name(), "arm").settings().clone();
    let states = demo(2, 40);

    control.create("again", &settings).unwrap();
    let mut first = remote(&endpoint, domain.name(), "again");
    teach(&mut first, &states);
    let taught = first.stats().unwrap().writes;
    assert!(taught > 10, "{taught} writes");
    control.drop_memory("again").unwrap();
    let gone = first.predict(&states[0].joints).unwrap_err();
    assert!(
        matches!(
            gone,
            RequestError::Refused {
                code: sdm_client::ErrorCode::UnknownMemory,
                ..
            }
        ),
        "a dropped memory is unknown to a remote client: {gone:?}"
    );

    // The new memory of that name is empty, and what it learns is what it predicts, over
    // Zenoh exactly as over shared memory.
    control.create("again", &settings).unwrap();
    let mut second = remote(&endpoint, domain.name(), "again");
    assert_eq!(second.stats().unwrap().writes, 0);
    teach(&mut second, &states[..20]);
    let mut local = client(domain.name(), "again");
    assert_eq!(
        second.stats().unwrap().writes,
        local.stats().unwrap().writes
    );
    for q in &states[..20] {
        assert_eq!(
            bits(&second.predict(&q.joints).unwrap()),
            bits(&local.predict(&q.joints).unwrap())
        );
    }
}

#[test]
fn a_remote_client_without_a_daemon_fails_with_no_daemon_after_its_timeout() {
    let endpoint = free_endpoint();
    let timeout = Duration::from_millis(300);
    let started = Instant::now();
    let r = Client::builder()
        .zenoh_connect(&endpoint)
        .domain("zabsent")
        .timeout(timeout)
        .connect();
    assert!(
        matches!(r, Err(ConnectError::NoDaemon { ref domain }) if domain == "zabsent"),
        "{r:?}"
    );
    assert!(started.elapsed() >= timeout);
}

#[test]
fn a_remote_call_after_the_daemon_stopped_times_out() {
    let domain = Domain::new("zgone");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let mut d = serving(domain.name(), dir.path(), &endpoint);
    let mut r = remote(&endpoint, domain.name(), "arm");
    r.predict(&[0.0; 6]).unwrap();
    d.stop();
    let timeout = Duration::from_millis(300);
    r.set_timeout(timeout);
    let e = r.predict(&[0.0; 6]).unwrap_err();
    assert!(
        matches!(e, RequestError::Timeout(t) if t == timeout),
        "{e:?}"
    );
}

#[test]
fn a_remote_client_carries_on_across_a_daemon_restart() {
    let domain = Domain::new("zrestart");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let mut d = serving(domain.name(), dir.path(), &endpoint);
    let mut r = remote(&endpoint, domain.name(), "arm");
    let states = demo(3, 40);
    teach(&mut r, &states);
    let before = bits(&r.predict(&states[5].joints).unwrap());
    d.stop();
    let _d = serving(domain.name(), dir.path(), &endpoint);
    // The same client, not reconnected: its next call reaches the new daemon, which
    // recovered the memory from its log.
    let after = bits(&r.predict(&states[5].joints).unwrap());
    assert_eq!(after, before);
    teach(&mut r, &demo(4, 20));
}

#[test]
fn zenoh_settings_come_from_the_command_line_and_a_taken_endpoint_is_exit_1() {
    let endpoint = free_endpoint();
    let (status, out, err) = run(
        &bin("sdmd"),
        &[
            "--print-config",
            "--zenoh-listen",
            &endpoint,
            "--zenoh-mode",
            "client",
        ],
    );
    assert!(status.success(), "{err}");
    assert!(out.contains("[zenoh]"), "{out}");
    assert!(out.contains(&format!("listen = [\"{endpoint}\"]")), "{out}");
    assert!(out.contains("mode = \"client\""), "{out}");

    let (status, _, err) = run(&bin("sdmd"), &["--print-config", "--zenoh-listen", "a\"b"]);
    assert_eq!(status.code(), Some(2), "{err}");

    // A second daemon (its own domain and data) cannot listen where the first does.
    let domain = Domain::new("ztaken");
    let dir = tempfile::tempdir().unwrap();
    let _first = serving(domain.name(), dir.path(), &endpoint);
    let other = Domain::new("ztaken2");
    let other_dir = tempfile::tempdir().unwrap();
    let (status, _, err) = run(
        &bin("sdmd"),
        &[
            "--domain",
            other.name(),
            "--data-dir",
            other_dir.path().to_str().unwrap(),
            "--zenoh-listen",
            &endpoint,
        ],
    );
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(err.contains("zenoh"), "{err}");
}

/// `sim-arm learn` and `run` over Zenoh give what they give over shared memory: the same
/// memory learnt (one over each transport, on one daemon) and the same followed path.
#[test]
fn sim_arm_learns_and_follows_over_zenoh_as_over_shared_memory() {
    let domain = Domain::new("zsim");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let _d = serving(domain.name(), dir.path(), &endpoint);
    let d = domain.name();
    let over = |args: &[&str], zenoh: bool| {
        let mut all: Vec<&str> = args.to_vec();
        all.extend(["--domain", d]);
        if zenoh {
            all.extend(["--zenoh-connect", &endpoint]);
        }
        let (s, out, err) = run(&bin("sim-arm"), &all);
        assert!(s.success(), "{all:?}: {out}{err}");
        out
    };
    over(&["learn", "--task", "A", "--memory", "viaz"], true);
    over(&["learn", "--task", "A", "--memory", "vias"], false);
    let (z, s) = (
        client(d, "viaz").stats().unwrap(),
        client(d, "vias").stats().unwrap(),
    );
    assert_eq!((z.writes, z.locations), (s.writes, s.locations));
    assert!(z.writes > 0);
    let followed = |memory: &str, zenoh: bool| {
        let out = over(&["run", "--task", "A", "--memory", memory, "--json"], zenoh);
        let mut v: serde_json::Value = serde_json::from_str(&out).unwrap();
        // The one timing in the report.
        v["report"]["table1"]
            .as_object_mut()
            .unwrap()
            .remove("predict_us");
        v["report"].clone()
    };
    assert_eq!(followed("viaz", true), followed("vias", false));
}

/// `[zenoh] config` points at a Zenoh JSON5 file, read before the daemon's own settings: here
/// access control. Denying every message, nothing reaches the memories over Zenoh while
/// shared-memory clients are unaffected; the same file allowing them, the same call succeeds.
/// A file Zenoh refuses is a configuration error (exit 2) naming the file.
#[test]
fn a_zenoh_configuration_file_is_honoured() {
    let dir = tempfile::tempdir().unwrap();
    for permission in ["deny", "allow"] {
        let domain = Domain::new(&format!("zacl{permission}"));
        let endpoint = free_endpoint();
        let acl = dir.path().join(format!("{permission}.json5"));
        std::fs::write(
            &acl,
            format!(
                r#"{{ access_control: {{ enabled: true, default_permission: "{permission}",
                     rules: [], subjects: [], policies: [] }} }}"#
            ),
        )
        .unwrap();
        let config = dir.path().join(format!("{permission}.toml"));
        std::fs::write(&config, format!("[zenoh]\nconfig = {:?}\n", acl.display())).unwrap();
        let _d = Daemon::start(
            domain.name(),
            &dir.path().join(permission),
            &DaemonOptions {
                args: vec![
                    "--config".into(),
                    config.display().to_string(),
                    "--zenoh-listen".into(),
                    endpoint.clone(),
                ],
                ..DaemonOptions::default()
            },
        );
        let remote = Control::connect_zenoh(&endpoint, domain.name(), Duration::from_secs(3));
        match permission {
            "deny" => assert!(
                matches!(remote, Err(ConnectError::NoDaemon { .. })),
                "{remote:?}"
            ),
            _ => assert!(remote.is_ok(), "{remote:?}"),
        }
        assert!(Control::connect(domain.name()).unwrap().status().is_ok());
    }

    let bad = dir.path().join("bad.json5");
    std::fs::write(&bad, "{ this is not json5").unwrap();
    let config = dir.path().join("bad.toml");
    std::fs::write(&config, format!("[zenoh]\nconfig = {:?}\n", bad.display())).unwrap();
    let (status, out, err) = run(
        &bin("sdmd"),
        &[
            "--config",
            &config.display().to_string(),
            "--domain",
            "zaclbad",
            "--data-dir",
            &dir.path().join("bad").display().to_string(),
        ],
    );
    assert_eq!(status.code(), Some(2), "{out}{err}");
    assert!(err.contains("bad.json5"), "the file is named: {err}");
}

#[test]
fn a_zenoh_writer_across_a_kill_and_restart_keeps_every_state() {
    let domain = Domain::new("zkill");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let mut daemon = serving(domain.name(), dir.path(), &endpoint);
    let states = demo(3, 45);
    let mut c = remote(&endpoint, domain.name(), "arm");
    for s in &states[..15] {
        c.stream(s).unwrap();
    }
    c.flush().unwrap();
    daemon.kill();
    // Published while no daemon listens (Zenoh takes them and they go nowhere) …
    for s in &states[15..30] {
        c.stream(s).unwrap();
    }
    daemon = serving(domain.name(), dir.path(), &endpoint);
    // … and published to the new daemon, which meets the stream under way.
    for (i, s) in states.iter().enumerate().skip(30) {
        if i + 1 == states.len() {
            c.stream_last(s).unwrap();
        } else {
            c.stream(s).unwrap();
        }
    }
    let stats = c
        .flush()
        .expect("the restarted daemon is sent what it is owed");
    let mut control = Control::connect(domain.name()).unwrap();
    control.create("reference", &c.settings().clone()).unwrap();
    let mut reference = client(domain.name(), "reference");
    teach(&mut reference, &states);
    assert_eq!(
        stats.writes,
        reference.stats().unwrap().writes,
        "every state applied exactly once"
    );
    for s in &states {
        assert_eq!(
            bits(&c.predict(&s.joints).unwrap()),
            bits(&reference.predict(&s.joints).unwrap())
        );
    }
    drop(daemon);
}

/// A typo in an endpoint is bad usage: exit 2 with one line naming the endpoint and what is
/// wrong, no Zenoh internals, for the daemon (listen, connect, follow), sdmctl and sim-arm;
/// a Rust client gets `InvalidEndpoint` before any session is opened.
#[test]
fn a_bad_endpoint_is_bad_usage_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().to_str().unwrap();
    for (flag, endpoint) in [
        ("--zenoh-listen", "garbage"),
        ("--zenoh-listen", "tcp/127.0.0.1:notaport"),
        ("--zenoh-connect", "tcp/:7447"),
        ("--follow", "tcp/1.2.3:x"),
    ] {
        let (status, _, stderr) = run(
            &bin("sdmd"),
            &["--domain", "badep", "--data-dir", data, flag, endpoint],
        );
        assert_eq!(status.code(), Some(2), "sdmd {flag} {endpoint}: {stderr}");
        let lines: Vec<&str> = stderr.lines().collect();
        assert_eq!(lines.len(), 1, "one line: {stderr}");
        assert!(lines[0].contains(endpoint), "{stderr}");
        assert!(
            !stderr.contains(".rs:") && !stderr.contains("Json5"),
            "{stderr}"
        );
    }
    let (status, _, stderr) = run(&bin("sdmctl"), &["--zenoh-connect", "tcp/x:0", "status"]);
    assert_eq!(status.code(), Some(2), "sdmctl: {stderr}");
    assert!(
        stderr.contains("tcp/x:0") && stderr.contains("port"),
        "{stderr}"
    );
    let (status, _, stderr) = run(
        &bin("sim-arm"),
        &["learn", "--task", "A", "--zenoh-connect", "tcp/x:99999"],
    );
    assert_eq!(status.code(), Some(2), "sim-arm: {stderr}");
    let started = Instant::now();
    let refused = Client::builder()
        .zenoh_connect("udp/[::1]7447")
        .connect()
        .map(|_| ())
        .unwrap_err();
    assert!(
        matches!(refused, ConnectError::InvalidEndpoint(_)),
        "{refused:?}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(1),
        "no session was opened"
    );
}

/// Connects over Zenoh with `timeout` and returns what happened and how long it took,
/// dropping (closing) the session included.
fn timed_connect(endpoint: &str, domain: &str, timeout: Duration) -> (String, Duration) {
    let started = Instant::now();
    let r = Client::builder()
        .zenoh_connect(endpoint)
        .domain(domain)
        .timeout(timeout)
        .connect();
    let what = match &r {
        Ok(_) => "connected".to_owned(),
        Err(e) => format!("{e:?}"),
    };
    drop(r);
    (what, started.elapsed())
}

#[test]
fn zenoh_connects_and_calls_keep_their_timeout_paused_closed_or_unroutable() {
    // DESIGN.md §15: within the timeout + 200 ms; + 400 ms here, the machine is shared. Zenoh's
    // own defaults made these 10 s (paused: a TCP connection accepted, the handshake never
    // answered), 2.5 s (closed port) and up to 4 s (unroutable).
    let timeout = Duration::from_millis(2000);
    let bound = timeout + Duration::from_millis(400);
    let domain = Domain::new("ztimeout");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let d = serving(domain.name(), dir.path(), &endpoint);
    let mut connected = Client::builder()
        .zenoh_connect(&endpoint)
        .domain(domain.name())
        .timeout(timeout)
        .connect()
        .unwrap();
    connected.predict(&[0.0; 6]).unwrap();

    d.signal(libc::SIGSTOP);
    let (paused, paused_took) = timed_connect(&endpoint, domain.name(), timeout);
    let call_started = Instant::now();
    let call = connected.predict(&[0.0; 6]);
    let call_took = call_started.elapsed();
    let drop_started = Instant::now();
    drop(connected);
    let drop_took = drop_started.elapsed();
    d.signal(libc::SIGCONT);

    let (closed, closed_took) = timed_connect(&free_endpoint(), domain.name(), timeout);
    // TEST-NET-1 (RFC 5737): routed nowhere.
    let (unroutable, unroutable_took) = timed_connect("tcp/192.0.2.7:7447", domain.name(), timeout);
    for (case, what, took) in [
        ("paused", &paused, paused_took),
        ("closed port", &closed, closed_took),
        ("unroutable", &unroutable, unroutable_took),
    ] {
        assert!(what.starts_with("NoDaemon"), "{case}: {what}");
        assert!(
            took >= timeout && took <= bound,
            "{case}: connecting took {took:?} with a timeout of {timeout:?}"
        );
    }
    assert!(
        matches!(call, Err(RequestError::Timeout(t)) if t == timeout),
        "{call:?}"
    );
    assert!(
        call_took <= bound,
        "a call to the paused daemon took {call_took:?}"
    );
    assert!(
        drop_took <= Duration::from_millis(400),
        "closing a session to the paused daemon took {drop_took:?}"
    );
    // The daemon resumed: a new connection works at once.
    assert_eq!(
        timed_connect(&endpoint, domain.name(), timeout).0,
        "connected"
    );
}

#[test]
fn sim_arm_learning_over_zenoh_across_a_kill_and_restart_keeps_every_write_or_fails() {
    // The report: killed at 3 s, restarted at 5 s, sim-arm printed "learned 72 samples" and
    // exited 0 with 49-53 of 70 writes applied. Now: exactly the uninterrupted run's writes,
    // or a non-zero exit.
    let domain = Domain::new("zsimkill");
    let dir = tempfile::tempdir().unwrap();
    let endpoint = free_endpoint();
    let mut daemon = serving(domain.name(), dir.path(), &endpoint);
    let learner = std::process::Command::new(bin("sim-arm"))
        .args([
            "learn",
            "--task",
            "E",
            "--seed",
            "5",
            "--realtime",
            "--memory",
            "taught",
            "--domain",
            domain.name(),
            "--zenoh-connect",
            &endpoint,
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    daemon.kill();
    std::thread::sleep(Duration::from_secs(1));
    daemon = serving(domain.name(), dir.path(), &endpoint);
    let out = learner.wait_with_output().unwrap();
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    // The same demonstration without an outage, over shared memory.
    let (status, ref_out, ref_err) = run(
        &bin("sim-arm"),
        &[
            "learn",
            "--task",
            "E",
            "--seed",
            "5",
            "--memory",
            "reference",
            "--domain",
            domain.name(),
        ],
    );
    assert!(status.success(), "{ref_out}{ref_err}");
    let mut control = Control::connect(domain.name()).unwrap();
    let want = control.memory_stats("reference").unwrap().writes;
    eprintln!("sim-arm over the outage: {}; {stdout}{stderr}", out.status);
    if out.status.success() {
        let got = control.memory_stats("taught").unwrap().writes;
        assert_eq!(
            got, want,
            "sim-arm exited 0: every write must be there\n{stdout}{stderr}"
        );
    } else {
        assert!(!stderr.trim().is_empty(), "a failure says why: {stdout}");
    }
    drop(daemon);
}
