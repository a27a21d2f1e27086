//! sdmd, the client library and sdmctl over real shared memory between real processes.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::process::{Command, Stdio};
use std::time::Duration;

use sdm_client::{Client, ErrorCode, RequestError, State};
use sdm_proto::prelude as wire;
use sdm_service::engine::{Memory, MemoryConfig, Mode, PredictOptions as EngineOptions};
use sdm_tests::{
    Daemon, DaemonOptions, Domain, Raw, arm_memory_of, bin, demo, eventually, process_state, run,
};

fn connect(d: &Daemon, memory: &str) -> Client {
    Client::builder()
        .domain(d.domain())
        .memory(memory)
        .timeout(Duration::from_secs(10))
        .connect()
        .unwrap()
}

/// The writes the daemon's default memory makes of these states (see [`arm_memory_of`]).
fn default_writes(states: &[State]) -> u64 {
    arm_memory_of(states).history().writes
}

/// The daemon's answers from near every `every`-th of `states` equal the engine's, field by
/// field.
fn assert_predicts_as(
    client: &mut Client,
    engine: &mut Memory,
    states: &[State],
    every: usize,
    what: &str,
) {
    for (k, s) in states.iter().enumerate().step_by(every) {
        let mut q = s.joints;
        q[k % 6] += 1.25;
        let remote = client.predict(&q).unwrap();
        let local = engine.predict_with(&q, EngineOptions::default()).unwrap();
        let local_state = local
            .state
            .map(|s| State::from_slice(s.seq_id, s.index, &s.joints[..6], s.pose).unwrap());
        assert_eq!(remote.state, local_state, "{what}: query {k}");
        // (neighbours, nearest, second nearest, mean distance, fell back)
        let d = &local.diagnostics;
        assert_eq!(
            (
                remote.neighbours,
                remote.nearest,
                remote.second_nearest,
                remote.mean_distance,
                remote.fell_back
            ),
            (
                d.neighbours,
                d.nearest,
                d.second_nearest,
                d.mean_distance,
                local.fell_back
            ),
            "{what}: query {k}"
        );
    }
}

#[test]
fn streaming_then_predicting_matches_the_in_process_engine() {
    let domain = Domain::new("engine");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = connect(&daemon, "arm");
    let states = demo(4, 60);
    for s in &states {
        client.stream(s).unwrap();
    }
    let stats = client.flush().unwrap();
    assert_eq!(
        stats.writes,
        default_writes(&states),
        "every streamed pair is applied once flush returns"
    );
    assert_eq!(stats.durable_seq, stats.applied_seq);

    // The daemon's default memory is the engine's default arithmetic memory.
    let mut engine = arm_memory_of(&states);
    assert_predicts_as(&mut client, &mut engine, &states, 7, "streamed");
    assert_eq!(client.stats().unwrap().locations, engine.len() as u64);
}

/// A spinning memory looks at its stream only every few rounds and before every request but
/// a prediction, and publishes its statistics once it is quiet: it must learn and answer
/// what a sleeping one does. States of a take are streamed to a paused daemon and the next
/// one written with `Write` behind them; resumed, the daemon finds both in one round, and
/// pairs them in order only if it takes the stream first.
#[test]
fn a_spinning_daemon_learns_and_answers_what_a_sleeping_one_does() {
    let states = demo(4, 60);
    let mut engine = arm_memory_of(&states);
    for poll in ["blocking", "spin"] {
        let domain = Domain::new(&format!("poll{poll}"));
        let dir = tempfile::tempdir().unwrap();
        let options = DaemonOptions {
            args: vec!["--poll".into(), poll.into()],
            ..DaemonOptions::default()
        };
        let daemon = Daemon::start(domain.name(), dir.path(), &options);
        let mut client = connect(&daemon, "arm");
        // Three times: paused, so that streamed states and the write behind them wait for
        // the same round.
        for round in 0..3 {
            daemon.signal(libc::SIGSTOP);
            assert!(eventually(Duration::from_secs(5), || process_state(
                daemon.pid()
            ) == Some('T')));
            for s in &states[11 * round..11 * round + 10] {
                client.stream(s).unwrap();
            }
            assert_eq!(client.stream_queue().undelivered, 0, "{poll}: all sent");
            let behind = states[11 * round + 10];
            let writer = std::thread::spawn(move || {
                let result = client.write(&behind);
                (client, result)
            });
            std::thread::sleep(Duration::from_millis(100));
            daemon.signal(libc::SIGCONT);
            let result;
            (client, result) = writer.join().unwrap();
            result.unwrap_or_else(|e| panic!("{poll}, round {round}: {e}"));
        }
        for s in &states[33..] {
            client.write(s).unwrap();
        }
        let stats = client.flush().unwrap();
        assert_eq!(stats.writes, engine.history().writes, "{poll}");
        assert_eq!(stats.locations, engine.len() as u64, "{poll}");
        assert_predicts_as(&mut client, &mut engine, &states, 5, poll);
        // The control service reports what the memory's thread last published; the
        // memory's own answer is computed as it is asked.
        let now = client.stats().unwrap();
        assert!(now.predictions >= 12, "{poll}: {now:?}");
        let mut control = sdm_client::Control::connect(daemon.domain()).unwrap();
        assert!(
            eventually(Duration::from_secs(5), || control
                .memory_stats("arm")
                .is_ok_and(
                    |st| st.predictions == now.predictions && st.writes == engine.history().writes
                )),
            "{poll}: published {:?}",
            control.memory_stats("arm")
        );
    }
}

/// The daemon counts its heap bytes again only when a record was applied (counting walks
/// the search structures): the count must still follow every write, and equal the
/// engine's for the same states, across predictions in between.
#[test]
fn the_reported_heap_bytes_follow_the_writes_and_equal_the_engines() {
    let domain = Domain::new("heapbytes");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = connect(&daemon, "arm");
    let mut engine = Memory::new(sdm_tests::arm_config()).unwrap();
    let engine_bytes = |m: &Memory| (m.len() * m.bytes_per_location()) as u64;
    let states = demo(6, 60);
    let (first, second) = states.split_at(states.len() / 2);
    let mut before = None;
    for part in [first, second] {
        for s in part {
            client.stream(s).unwrap();
            engine
                .observe(&sdm_service::engine::State::new(
                    s.seq_id, s.index, s.joints, s.pose,
                ))
                .unwrap();
        }
        let flushed = client.flush().unwrap().memory_bytes;
        assert_eq!(flushed, engine_bytes(&engine), "after the flush");
        for s in part.iter().step_by(5) {
            client.predict(&s.joints).unwrap();
        }
        let after_reads = client.stats().unwrap().memory_bytes;
        assert_eq!(after_reads, flushed, "predictions change no heap byte");
        if let Some(b) = before {
            assert!(
                flushed > b,
                "more locations, more bytes: {b} then {flushed}"
            );
        }
        before = Some(flushed);
    }
}

#[test]
fn every_bad_input_class_gets_its_error_and_changes_nothing() {
    let domain = Domain::new("badinput");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = connect(&daemon, "arm");
    for s in demo(1, 10) {
        client.write(&s).unwrap();
    }
    let before = client.stats().unwrap();
    let probe = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let probe_answer = client.predict(&probe).unwrap().state;
    let code = |r: Result<(), RequestError>| r.unwrap_err().code();

    let pose = [0.3, -0.4, 0.5, 10.0, 20.0, 30.0];
    let mut nan = probe;
    nan[1] = f64::NAN;
    assert_eq!(
        code(client.predict(&nan).map(drop)),
        Some(ErrorCode::InvalidNumber)
    );
    assert_eq!(
        code(client.write(&State::new(1, 10, nan, pose))),
        Some(ErrorCode::InvalidNumber)
    );
    let mut inf = probe;
    inf[5] = f64::NEG_INFINITY;
    assert_eq!(
        code(client.write(&State::new(1, 10, inf, pose))),
        Some(ErrorCode::InvalidNumber)
    );
    let mut far = probe;
    far[0] = 400.0;
    assert_eq!(
        code(client.predict(&far).map(drop)),
        Some(ErrorCode::OutOfRange)
    );
    assert_eq!(
        code(client.write(&State::new(1, 10, far, pose))),
        Some(ErrorCode::OutOfRange)
    );
    assert_eq!(
        code(client.predict(&probe[..5]).map(drop)),
        Some(ErrorCode::WrongDimension)
    );
    assert_eq!(
        code(client.predict(&[0.0; 7]).map(drop)),
        Some(ErrorCode::WrongDimension)
    );
    assert_eq!(
        code(client.write(&State::new(1, 3, probe, pose))),
        Some(ErrorCode::SequenceNotIncreasing)
    );

    let raw = Raw::open(domain.name(), "arm");
    let arm = wire::WireName::new("arm").unwrap();
    let mut old = wire::Request::stats(1, arm);
    old.version = 99;
    let r = raw.call(old);
    assert_eq!(r.status_code(), Ok(wire::ErrorCode::VersionMismatch));
    assert_eq!(r.version, wire::CONTRACT_VERSION);
    let mut unknown = wire::Request::stats(2, arm);
    unknown.op = 4242;
    assert_eq!(
        raw.call(unknown).status_code(),
        Ok(wire::ErrorCode::InvalidRequest)
    );
    let mut seven = wire::Request::write(3, arm, wire::WireState::six(1, 10, probe, pose));
    seven.state.joint_count = 7;
    assert_eq!(
        raw.call(seven).status_code(),
        Ok(wire::ErrorCode::WrongDimension)
    );
    let other = wire::Request::stats(4, wire::WireName::new("other").unwrap());
    assert_eq!(
        raw.call(other).status_code(),
        Ok(wire::ErrorCode::InvalidRequest)
    );
    let control_op = wire::Request::list_memories(5).with_memory(arm);
    assert_eq!(
        raw.call(control_op).status_code(),
        Ok(wire::ErrorCode::InvalidRequest)
    );

    let unknown_memory = Client::builder()
        .domain(domain.name())
        .memory("nosuch")
        .connect();
    assert!(matches!(
        unknown_memory,
        Err(sdm_client::ConnectError::UnknownMemory { .. })
    ));

    let after = client.stats().unwrap();
    assert_eq!(after.writes, before.writes);
    assert_eq!(after.locations, before.locations);
    assert_eq!(after.applied_seq, before.applied_seq);
    assert_eq!(after.errors_refused, before.errors_refused + 13);
    assert_eq!(
        client.predict(&probe).unwrap().state,
        probe_answer,
        "the memory is unchanged"
    );
}

#[test]
fn a_killed_client_does_not_disturb_the_others() {
    let domain = Domain::new("sigkill");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut peer = Command::new(bin("sdm-test-peer"))
        .args([domain.name(), "arm", "7"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    let mut out = std::io::BufReader::new(peer.stdout.take().unwrap());
    std::io::BufRead::read_line(&mut out, &mut line).unwrap();
    assert_eq!(line.trim(), "streaming");
    let mut second = connect(&daemon, "arm");
    assert!(eventually(Duration::from_secs(10), || second
        .stats()
        .unwrap()
        .stream_samples
        > 50));
    peer.kill().unwrap();
    peer.wait().unwrap();
    // The second client is served as before, reads and writes alike.
    for s in demo(9, 20) {
        second.write(&s).unwrap();
    }
    assert!(
        second
            .predict(&demo(9, 20)[3].joints)
            .unwrap()
            .state
            .is_some()
    );
    // The dead publisher's port is reclaimed.
    assert!(
        eventually(Duration::from_secs(15), || second
            .stats()
            .unwrap()
            .publishers
            == 0),
        "the killed client's publisher is cleaned up"
    );
    let samples = second.stats().unwrap().stream_samples;
    assert!(samples > 50);
}

#[test]
fn a_client_carries_on_across_a_daemon_restart() {
    let domain = Domain::new("restart");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = connect(&daemon, "arm");
    let states = demo(3, 30);
    for s in &states {
        client.write(s).unwrap();
    }
    let expected = client.predict(&states[10].joints).unwrap().state;
    assert!(expected.is_some());

    // A graceful restart.
    assert!(daemon.stop().success());
    let restart = std::thread::spawn({
        let path = dir.path().to_path_buf();
        let name = domain.name().to_owned();
        move || {
            std::thread::sleep(Duration::from_millis(300));
            Daemon::start(&name, &path, &DaemonOptions::default())
        }
    });
    // This request is sent while no daemon runs; it is answered by the new one.
    let during = client.predict(&states[10].joints).unwrap();
    assert_eq!(during.state, expected);
    let mut daemon = restart.join().unwrap();

    // A crash: kill -9 under a connected client.
    daemon.kill();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    assert_eq!(client.predict(&states[10].joints).unwrap().state, expected);
    assert_eq!(
        client.stats().unwrap().writes,
        default_writes(&states),
        "every acknowledged write survived"
    );
}

#[test]
fn systemd_notifications_and_a_clean_stop() {
    let domain = Domain::new("notify");
    let dir = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        env: vec![("WATCHDOG_USEC".into(), "300000".into())],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), dir.path(), &options);
    assert!(daemon.notifications().iter().any(|n| n.contains("READY=1")));
    assert!(daemon.wait_for_notification("STATUS=serving 1 memory", Duration::from_secs(5)));
    assert!(
        daemon.wait_for_notification("WATCHDOG=1", Duration::from_secs(5)),
        "{:?}",
        daemon.notifications()
    );
    let watchdogs_before = daemon
        .notifications()
        .iter()
        .filter(|n| n.contains("WATCHDOG=1"))
        .count();
    std::thread::sleep(Duration::from_millis(700));
    daemon.wait_for_notification("never", Duration::from_millis(50));
    let watchdogs = daemon
        .notifications()
        .iter()
        .filter(|n| n.contains("WATCHDOG=1"))
        .count();
    assert!(watchdogs > watchdogs_before, "the watchdog keeps being fed");
    let status = daemon.stop();
    assert!(status.success(), "SIGTERM gives exit 0, got {status:?}");
    assert!(daemon.wait_for_notification("STOPPING=1", Duration::from_secs(1)));
}

#[test]
fn sighup_reloads_the_log_filter_and_keeps_the_old_config_on_error() {
    let domain = Domain::new("sighup");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("sdmd.toml");
    std::fs::write(&config, "log_filter = \"info\"\n").unwrap();
    let options = DaemonOptions {
        args: vec!["--config".into(), config.display().to_string()],
        env: vec![("RUST_LOG".into(), String::new())],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), dir.path(), &options);
    std::fs::write(&config, "log_filter = \"debug\"\n").unwrap();
    daemon.signal(libc::SIGHUP);
    assert!(
        daemon.wait_for_notification("RELOADING=1", Duration::from_secs(5)),
        "{:?}\n{}",
        daemon.notifications(),
        daemon.log()
    );
    assert!(eventually(Duration::from_secs(5), || daemon
        .log()
        .contains("configuration reloaded")));
    let mut client = connect(&daemon, "arm");
    client.stats().unwrap();
    assert!(
        eventually(Duration::from_secs(5), || daemon.log().contains("DEBUG")),
        "debug lines appear once the filter says debug"
    );
    assert!(
        !daemon
            .log()
            .split("configuration reloaded")
            .next()
            .unwrap_or("")
            .contains("DEBUG")
    );
    std::fs::write(&config, "log_filter = \"info\"\nno_such_setting = 1\n").unwrap();
    daemon.signal(libc::SIGHUP);
    assert!(eventually(Duration::from_secs(5), || daemon
        .log()
        .contains("configuration not reloaded")));
    // Still serving.
    assert!(client.stats().is_ok());
    assert!(daemon.stop().success());
}

#[test]
fn settings_come_from_defaults_file_environment_and_command_line_in_that_order() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("sdmd.toml");
    std::fs::write(
        &config,
        "domain = \"fromfile\"\npoll = \"spin\"\n[[memory]]\nname = \"sc\"\nmode = \"sum-code\"\nradius = 30\n",
    )
    .unwrap();
    let print = |env: &[(&str, &str)], args: &[&str]| {
        let out = Command::new(bin("sdmd"))
            .args(["--config", config.to_str().unwrap(), "--print-config"])
            .args(args)
            .env_remove("SDMD_DOMAIN")
            .envs(env.iter().copied())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let file = print(&[], &[]);
    assert!(file.contains("domain = \"fromfile\""), "{file}");
    assert!(file.contains("poll = \"spin\""));
    assert!(file.contains("mode = \"sum-code\"") && file.contains("radius = 30.0"));
    assert!(
        file.contains("capacity = 10000"),
        "defaults are filled in: {file}"
    );
    let env = print(&[("SDMD_DOMAIN", "fromenv")], &[]);
    assert!(env.contains("domain = \"fromenv\""));
    let cli = print(&[("SDMD_DOMAIN", "fromenv")], &["--domain", "fromcli"]);
    assert!(cli.contains("domain = \"fromcli\""));

    // Unknown keys and nonsense values are refused with exit status 2.
    std::fs::write(&config, "domian = \"typo\"\n").unwrap();
    let (status, _, err) = run(
        &bin("sdmd"),
        &["--config", config.to_str().unwrap(), "--print-config"],
    );
    assert_eq!(status.code(), Some(2));
    assert!(err.contains("domian"), "{err}");
    std::fs::write(
        &config,
        "[[memory]]\nname = \"x\"\nmode = \"arithmetic\"\nradius = -1\n",
    )
    .unwrap();
    let (status, _, err) = run(
        &bin("sdmd"),
        &["--config", config.to_str().unwrap(), "--print-config"],
    );
    assert_eq!(status.code(), Some(2));
    assert!(err.contains("radius"), "{err}");
}

#[test]
fn sdmctl_reports_in_text_and_json_and_fails_clearly() {
    let domain = Domain::new("sdmctl");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let ctl = bin("sdmctl");
    let d = domain.name();
    let (s, out, _) = run(&ctl, &["--domain", d, "status"]);
    assert!(s.success() && out.contains("memories (1): arm"), "{out}");
    let (s, out, err) = run(
        &ctl,
        &[
            "--domain",
            d,
            "create",
            "sc",
            "--mode",
            "sum-code",
            "--radius",
            "30",
            "--min-step",
            "20",
            "--json",
        ],
    );
    assert!(s.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["settings"]["mode"], "sum-code");
    assert_eq!(v["settings"]["radius"], 30.0);
    let (s, _, err) = run(&ctl, &["--domain", d, "create", "sc"]);
    assert_eq!(s.code(), Some(1));
    assert!(err.contains("already exists"), "{err}");
    let mut client = connect(&daemon, "sc");
    for st in demo(2, 12) {
        client.write(&st).unwrap();
    }
    let (s, out, _) = run(
        &ctl,
        &[
            "--domain",
            d,
            "predict",
            "sc",
            "--joints",
            "-35,23,58,5,46,-10",
            "--json",
        ],
    );
    assert!(s.success());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["state"]["seq_id"], 2);
    assert!(v["neighbours"].as_u64().is_some());
    let (s, out, _) = run(&ctl, &["--domain", d, "stats", "sc", "--json"]);
    assert!(s.success());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["writes"], 11);
    // Given its radius, the memory writes as the paper does: into every location within it.
    assert_eq!(v["effective"]["write"], "radius");
    let (s, out, _) = run(&ctl, &["--domain", d, "stats", "sc"]);
    assert!(
        s.success() && out.contains("write           radius: "),
        "{out}"
    );
    let (s, out, _) = run(&ctl, &["--domain", d, "snapshot", "sc"]);
    assert!(s.success() && out.contains("snapshot written"), "{out}");
    let (s, out, _) = run(&ctl, &["--domain", d, "list", "--json"]);
    assert!(s.success());
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&out).unwrap(),
        serde_json::json!(["arm", "sc"])
    );

    let (s, _, err) = run(&ctl, &["--domain", d, "drop", "sc"]);
    assert_eq!(s.code(), Some(2), "drop wants --yes: {err}");
    drop(client);
    let (s, out, err) = run(&ctl, &["--domain", d, "drop", "sc", "--yes"]);
    assert!(s.success() && out.contains("memory sc dropped"), "{err}");
    assert!(
        !daemon.data_dir().join("memories/sc").exists(),
        "its data is deleted"
    );
    let (s, out, _) = run(&ctl, &["--domain", d, "list", "--json"]);
    assert!(s.success());
    assert_eq!(
        serde_json::from_str::<serde_json::Value>(&out).unwrap(),
        serde_json::json!(["arm"])
    );
    let (s, _, err) = run(&ctl, &["--domain", d, "drop", "sc", "--yes"]);
    assert_eq!(s.code(), Some(1));
    assert!(err.contains("no memory named"), "{err}");

    let (s, _, err) = run(
        &ctl,
        &["--domain", d, "predict", "arm", "--joints", "1,nan,3,4,5,6"],
    );
    assert_eq!(s.code(), Some(1));
    assert!(err.contains("not a finite number"), "{err}");
    let (s, _, err) = run(&ctl, &["--domain", d, "stats", "nosuch"]);
    assert_eq!(s.code(), Some(1));
    assert!(err.contains("no memory named \"nosuch\""), "{err}");
    let nobody = Domain::new("nobody");
    let (s, _, err) = run(
        &ctl,
        &["--domain", nobody.name(), "--timeout-ms", "500", "status"],
    );
    assert_eq!(s.code(), Some(3));
    assert!(err.contains("no sdmd is running"), "{err}");
    let (s, _, _) = run(&ctl, &["--domain", d, "predict", "arm", "--joints", "1,x"]);
    assert_eq!(s.code(), Some(2));
}

#[test]
fn the_shipped_unit_file_and_example_configuration_are_valid() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let unit = std::fs::read_to_string(root.join("packaging/sdmd.service")).unwrap();
    for required in [
        "Type=notify",
        "RemoveIPC=no",
        "PrivateTmp=no",
        "WatchdogSec=",
        "ExecReload=",
        "StateDirectory=sdmd",
    ] {
        assert!(unit.contains(required), "the unit lacks {required}");
    }
    let dir = tempfile::tempdir().unwrap();
    let local = dir.path().join("sdmd.service");
    std::fs::write(
        &local,
        unit.replace("/usr/local/bin/sdmd", bin("sdmd").to_str().unwrap()),
    )
    .unwrap();
    let (status, out, err) = run(
        std::path::Path::new("/usr/bin/systemd-analyze"),
        &["verify", local.to_str().unwrap()],
    );
    assert!(status.success(), "systemd-analyze verify: {out}{err}");
    assert!(err.trim().is_empty(), "systemd-analyze verify warns: {err}");

    // Each drop-in on top of the unit: loaded, and not one of its lines ignored (verify only
    // warns about those, and exits 0).
    for (file, opens) in [
        ("sdmd-zenoh-listen.conf", "SocketBindAllow=tcp:7447"),
        ("sdmd-follow.conf", "SocketBindDeny=any"),
    ] {
        let text = std::fs::read_to_string(root.join("packaging").join(file)).unwrap();
        for required in [
            "PrivateNetwork=no",
            "RestrictAddressFamilies=AF_UNIX AF_INET AF_INET6",
            "IPAddressDeny=any",
            opens,
        ] {
            assert!(text.contains(required), "{file} lacks {required}");
        }
        let drop_ins = dir.path().join("sdmd.service.d");
        let _ = std::fs::remove_dir_all(&drop_ins);
        std::fs::create_dir(&drop_ins).unwrap();
        std::fs::write(drop_ins.join(file), &text).unwrap();
        let out = std::process::Command::new("/usr/bin/systemd-analyze")
            .args(["verify", local.to_str().unwrap()])
            .env("SYSTEMD_LOG_LEVEL", "debug")
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&out.stderr).into_owned()
            + &String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{file}: {log}");
        assert!(
            log.contains(&format!("DropIn Path: {}", drop_ins.join(file).display())),
            "{file} not loaded: {log}"
        );
        let ignored: Vec<&str> = log
            .lines()
            .filter(|l| l.contains(file) && (l.contains("ignoring") || l.contains("Unknown")))
            .collect();
        assert!(ignored.is_empty(), "{file}: {ignored:?}");
    }

    let example = root.join("packaging/sdmd.toml");
    let (status, out, err) = run(
        &bin("sdmd"),
        &["--config", example.to_str().unwrap(), "--print-config"],
    );
    assert!(status.success(), "{err}");
    assert!(out.contains("name = \"arm-sumcode\""));
}

/// The `i`-th point of a grid 2° apart: distinct, never within another's radius of 0.5°.
fn grid(seq_id: u32, i: u32) -> State {
    let mut joints = [0.0; 6];
    let mut k = i;
    for x in &mut joints[..4] {
        *x = -150.0 + 2.0 * f64::from(k % 150);
        k /= 150;
    }
    State::new(seq_id, i, joints, [0.0; 6])
}

#[test]
fn an_arithmetic_memory_above_the_limit_answers_the_mean_distance_only_when_asked() {
    let domain = Domain::new("meandist");
    let dir = tempfile::tempdir().unwrap();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut control = sdm_client::Control::connect(daemon.domain()).unwrap();
    let limit = wire::MEAN_DISTANCE_EXACT_LIMIT as u32;
    let settings = sdm_client::MemorySettings {
        mode: Some(sdm_client::Mode::Arithmetic),
        capacity: Some(limit + 100),
        radius: Some(0.5),
        min_step: Some(0.0),
        ..sdm_client::MemorySettings::default()
    };
    control.create("big", &settings).unwrap();
    let mut client = connect(&daemon, "big");
    // The same memory in process, fed the same stream.
    let config = MemoryConfig::builder(Mode::Arithmetic)
        .capacity(limit + 100)
        .radius(0.5)
        .min_step(0.0)
        .build()
        .unwrap();
    let mut engine = Memory::new(config).unwrap();
    let query = [3.3, -7.1, 20.0, 1.0, 0.5, -0.5];
    let ask = |mean_distance| sdm_client::PredictOptions {
        mean_distance,
        ..sdm_client::PredictOptions::default()
    };
    let feed = |client: &mut Client, engine: &mut Memory, from: u32, to: u32| {
        for i in from..to {
            let s = grid(1, i);
            client.stream(&s).unwrap();
            engine
                .observe(&sdm_service::engine::State::new(
                    s.seq_id, s.index, s.joints, s.pose,
                ))
                .unwrap();
        }
        client.flush().unwrap()
    };
    // limit + 1 states: limit writes, one location each.
    let stats = feed(&mut client, &mut engine, 0, limit + 1);
    assert_eq!(stats.locations, u64::from(limit));
    assert!(stats.mean_distance_by_default());
    let local = engine
        .predict_with(&query, EngineOptions::default())
        .unwrap()
        .diagnostics
        .mean_distance;
    assert!(local.is_some());
    assert_eq!(client.predict(&query).unwrap().mean_distance, local);

    let stats = feed(&mut client, &mut engine, limit + 1, limit + 2);
    assert_eq!(stats.locations, u64::from(limit) + 1);
    assert!(!stats.mean_distance_by_default());
    assert_eq!(client.predict(&query).unwrap().mean_distance, None);
    let skipped = client
        .predict_with(&query, ask(sdm_client::MeanDistance::Skip))
        .unwrap();
    assert_eq!(skipped.mean_distance, None);
    let asked = client
        .predict_with(&query, ask(sdm_client::MeanDistance::Always))
        .unwrap();
    let local = engine
        .predict_with(
            &query,
            EngineOptions {
                mean_distance: sdm_service::engine::MeanDistance::Always,
                fallback: None,
            },
        )
        .unwrap();
    assert!(asked.mean_distance.is_some());
    assert_eq!(asked.mean_distance, local.diagnostics.mean_distance);
}

/// DESIGN §16: a memory of seven joints, created over the control connection, keeps its
/// count and its answers across a daemon restart, and refuses six-joint states before and
/// after.
#[test]
fn a_seven_joint_memory_keeps_its_joints_and_answers_across_a_restart() {
    let domain = Domain::new("sevenrestart");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let settings = sdm_client::MemorySettings {
        joints: Some(7),
        radius: Some(6.0),
        min_step: Some(0.0),
        ..Default::default()
    };
    let mut control = sdm_client::Control::connect(domain.name()).unwrap();
    control.create("seven", &settings).unwrap();
    let take: Vec<State> = demo(1, 30)
        .iter()
        .map(|s| {
            let mut q = [0.0; 7];
            q[..6].copy_from_slice(&s.joints[..6]);
            q[6] = -20.0 + 1.2 * f64::from(s.index);
            State::new(s.seq_id, s.index, q, s.pose)
        })
        .collect();
    let mut client = connect(&daemon, "seven");
    assert_eq!(client.joint_count(), 7);
    for s in &take {
        client.write(s).unwrap();
    }
    let probes: Vec<[f64; 7]> = take
        .iter()
        .step_by(4)
        .map(|s| {
            let mut q = [0.0; 7];
            q.copy_from_slice(&s.joints[..7]);
            q[6] += 0.8;
            q
        })
        .collect();
    let before: Vec<_> = probes
        .iter()
        .map(|q| client.predict(q).unwrap().state)
        .collect();
    assert!(before.iter().all(|s| s.is_some_and(|s| s.joint_count == 7)));
    let six = demo(2, 1)[0];
    assert!(matches!(
        client.write(&six),
        Err(RequestError::Refused {
            code: ErrorCode::WrongDimension,
            ..
        })
    ));
    drop(client);
    drop(control);
    daemon.stop();

    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = connect(&daemon, "seven");
    assert_eq!(client.settings().joints, Some(7));
    let after: Vec<_> = probes
        .iter()
        .map(|q| client.predict(q).unwrap().state)
        .collect();
    assert_eq!(after, before, "the same answers after the restart");
    assert!(matches!(
        client.predict(&six.joints[..6]),
        Err(RequestError::Refused {
            code: ErrorCode::WrongDimension,
            ..
        })
    ));
}
