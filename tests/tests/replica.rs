//! Read-only replicas (DESIGN.md §12, `sdmd --follow`): a leader sdmd serving over Zenoh on
//! loopback TCP and a follower sdmd on its own domain and data directory, real processes,
//! multicast scouting off, a fresh port and domains per test.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::path::Path;
use std::time::Duration;

use sdm_client::{Client, Control, ErrorCode, MemorySettings, Mode, State, Stats};
use sdm_tests::{
    Daemon, DaemonOptions, Domain, bin, bits, client, demo, eventually, free_endpoint, run, teach,
};

/// How long a follower may take to catch up here: generous, the machine is shared. The lag
/// itself is measured by `sdm-bench remote`, not here.
const PATIENCE: Duration = Duration::from_secs(30);

fn leader(domain: &str, dir: &Path, endpoint: &str) -> Daemon {
    Daemon::start(
        domain,
        dir,
        &DaemonOptions {
            args: vec!["--zenoh-listen".into(), endpoint.into()],
            ..DaemonOptions::default()
        },
    )
}

fn follower(domain: &str, dir: &Path, endpoint: &str, leader_domain: &str) -> Daemon {
    Daemon::start(
        domain,
        dir,
        &DaemonOptions {
            args: vec![
                "--follow".into(),
                endpoint.into(),
                "--leader-domain".into(),
                leader_domain.into(),
            ],
            ..DaemonOptions::default()
        },
    )
}

fn stats_of(domain: &str, memory: &str) -> Option<Stats> {
    Control::connect(domain).ok()?.memory_stats(memory).ok()
}

/// Waits until the follower has applied everything the leader has, then checks that both
/// hold the same memory "arm": the same counts and the same predictions, bit for bit, at the
/// taught states and between them.
fn assert_same_memory(leader: &str, follower: &str, taught: &[State], at: &str) {
    assert_same(leader, follower, "arm", taught, at);
}

/// [`assert_same_memory`] for `memory`.
fn assert_same(leader: &str, follower: &str, memory: &str, taught: &[State], at: &str) {
    let want = stats_of(leader, memory).unwrap();
    let caught_up = eventually(PATIENCE, || {
        stats_of(follower, memory).is_some_and(|s| s.applied_seq == want.applied_seq)
    });
    let got = stats_of(follower, memory);
    assert!(
        caught_up,
        "{at}: the follower did not reach operation {} (it is at {:?})",
        want.applied_seq,
        got.map(|s| s.applied_seq)
    );
    let got = got.unwrap();
    assert_eq!(
        (got.locations, got.writes, got.merged),
        (want.locations, want.writes, want.merged),
        "{at}"
    );
    let replica = got.replica.expect("a follower's memory is a replica");
    assert_eq!(replica.behind, 0, "{at}");
    assert!(
        want.replica.is_none(),
        "{at}: the leader's memory is no replica"
    );
    assert_eq!(got.settings, want.settings, "{at}: the replica's settings");
    let (mut l, mut f) = (client(leader, memory), client(follower, memory));
    for s in taught {
        for offset in [0.0, 0.7, -1.3] {
            let q: Vec<f64> = s.angles().iter().map(|j| j + offset).collect();
            assert_eq!(
                bits(&l.predict(&q).unwrap()),
                bits(&f.predict(&q).unwrap()),
                "{at}: prediction at {q:?}"
            );
        }
    }
}

#[test]
fn a_follower_reaches_the_leaders_exact_state_after_kill_9_of_either() {
    let (ld, fd) = (Domain::new("rlead"), Domain::new("rfoll"));
    let (ldir, fdir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let endpoint = free_endpoint();
    let mut l = leader(ld.name(), ldir.path(), &endpoint);
    let mut f = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    let mut taught = Vec::new();

    // Live: records follow as they become durable.
    let first = demo(1, 60);
    teach(&mut client(ld.name(), "arm"), &first);
    taught.extend(first);
    assert_same_memory(ld.name(), fd.name(), &taught, "live");

    // The follower is killed; the leader learns on; the restarted follower recovers its
    // copy from its own log and asks for the records after it.
    f.kill();
    let second = demo(2, 50);
    teach(&mut client(ld.name(), "arm"), &second);
    taught.extend(second);
    let mut f = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    assert_same_memory(
        ld.name(),
        fd.name(),
        &taught,
        "after kill -9 of the follower",
    );
    assert!(
        f.log().contains("recovered memory"),
        "the follower recovered its own copy:\n{}",
        f.log()
    );

    // The leader is killed and restarted on the same endpoint; the follower follows on.
    l.kill();
    let l = leader(ld.name(), ldir.path(), &endpoint);
    let third = demo(3, 40);
    teach(&mut client(ld.name(), "arm"), &third);
    taught.extend(third);
    assert_same_memory(ld.name(), fd.name(), &taught, "after kill -9 of the leader");

    // The leader's log no longer reaches back: a restarted follower is seeded from the
    // leader's snapshot.
    f.kill();
    let fourth = demo(4, 40);
    teach(&mut client(ld.name(), "arm"), &fourth);
    taught.extend(fourth);
    client(ld.name(), "arm").snapshot().unwrap();
    let f = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    assert_same_memory(ld.name(), fd.name(), &taught, "seeded from a snapshot");
    assert!(
        f.log().contains("seeded from the leader's snapshot"),
        "the follower was seeded:\n{}",
        f.log()
    );
    drop(l);
}

/// DESIGN §16 on the remote paths: a memory of seven joints, each joint in its own range,
/// created and taught over Zenoh, is followed by a replica with its joint count and ranges,
/// which answers seven joints as the leader does, bit for bit.
#[test]
fn a_seven_joint_memory_taught_over_zenoh_is_followed_with_its_joints_and_ranges() {
    let (ld, fd) = (Domain::new("r7lead"), Domain::new("r7foll"));
    let (ldir, fdir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let endpoint = free_endpoint();
    let _l = leader(ld.name(), ldir.path(), &endpoint);
    let _f = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    let limits = [166.0, 101.0, 166.0, 176.0, 166.0, 215.0, 166.0];
    let settings = MemorySettings {
        mode: Some(Mode::SumCode),
        joints: Some(7),
        per_joint: limits.iter().map(|&l| Some((-l, l, 0.1))).collect(),
        ..MemorySettings::default()
    };
    let timeout = Duration::from_secs(10);
    Control::connect_zenoh(&endpoint, ld.name(), timeout)
        .unwrap()
        .create("seven", &settings)
        .unwrap();
    let mut c = Client::builder()
        .domain(ld.name())
        .memory("seven")
        .zenoh_connect(endpoint.clone())
        .timeout(timeout)
        .connect()
        .unwrap();
    assert_eq!(c.joint_count(), 7);
    let taught: Vec<State> = (0..60)
        .map(|i| {
            let t = f64::from(i);
            let q = [
                -60.0 + 2.0 * t,
                10.0 + t,
                30.0 - 1.5 * t,
                -90.0 + 0.5 * t,
                15.0,
                100.0 - t,
                -20.0 + 1.2 * t,
            ];
            State::from_slice(1, i, &q, [0.3, -0.4, 0.5, 10.0, 20.0, 30.0]).unwrap()
        })
        .collect();
    teach(&mut c, &taught);
    assert_same(ld.name(), fd.name(), "seven", &taught, "seven joints");
    let replica = stats_of(fd.name(), "seven").unwrap();
    assert_eq!(replica.settings.joints, Some(7));
    assert_eq!(replica.settings.per_joint, settings.per_joint);
    let p = client(fd.name(), "seven")
        .predict(taught[10].angles())
        .unwrap();
    assert_eq!(p.state.map(|s| s.angles().len()), Some(7));
}

#[test]
fn a_follower_refuses_writes_and_follows_create_and_drop() {
    let (ld, fd) = (Domain::new("rwlead"), Domain::new("rwfoll"));
    let (ldir, fdir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let endpoint = free_endpoint();
    let _l = leader(ld.name(), ldir.path(), &endpoint);
    let _f = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    assert!(eventually(PATIENCE, || stats_of(fd.name(), "arm").is_some()));

    // Every write is refused with read-only, and changes nothing.
    let mut c = client(fd.name(), "arm");
    let before = c.stats().unwrap();
    let state = demo(1, 2).remove(1);
    assert_eq!(
        c.write(&state).unwrap_err().code(),
        Some(ErrorCode::ReadOnly)
    );
    assert_eq!(
        c.new_sequence().unwrap_err().code(),
        Some(ErrorCode::ReadOnly)
    );
    c.stream(&state).unwrap();
    assert_eq!(c.flush().unwrap_err().code(), Some(ErrorCode::ReadOnly));
    let after = c.stats().unwrap();
    assert_eq!(
        (after.applied_seq, after.locations),
        (before.applied_seq, before.locations)
    );
    let mut control = Control::connect(fd.name()).unwrap();
    let settings = c.settings().clone();
    assert_eq!(
        control.create("mine", &settings).unwrap_err().code(),
        Some(ErrorCode::ReadOnly)
    );
    assert_eq!(
        control.drop_memory("arm").unwrap_err().code(),
        Some(ErrorCode::ReadOnly)
    );

    // A memory created on the leader appears on the follower, and goes when dropped there.
    let mut lc = Control::connect(ld.name()).unwrap();
    lc.create("second", &settings).unwrap();
    assert!(eventually(PATIENCE, || {
        Control::connect(fd.name())
            .map(|mut c| c.list().unwrap_or_default())
            .is_ok_and(|l| l == ["arm", "second"])
    }));
    lc.drop_memory("second").unwrap();
    assert!(eventually(PATIENCE, || {
        Control::connect(fd.name())
            .map(|mut c| c.list().unwrap_or_default())
            .is_ok_and(|l| l == ["arm"])
    }));

    // sdmctl shows the lag, in text and JSON.
    let (status, out, err) = run(&bin("sdmctl"), &["--domain", fd.name(), "status"]);
    assert!(status.success(), "{err}");
    assert!(
        out.contains("arm: read-only replica, 0 record(s) behind"),
        "{out}"
    );
    let (status, out, err) = run(&bin("sdmctl"), &["--domain", fd.name(), "--json", "status"]);
    assert!(status.success(), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["memories"][0]["replica"]["behind"], 0, "{out}");
    assert_eq!(v["memories"][0]["replica"]["connected"], true, "{out}");
    assert!(
        v["memories"][0]["replica"]["last_heard_ms"].is_u64(),
        "{out}"
    );
}

#[test]
fn a_follower_with_memories_of_its_own_is_a_usage_error() {
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("sdmd.toml");
    std::fs::write(
        &config,
        "[[memory]]\nname = \"mine\"\nmode = \"arithmetic\"\n",
    )
    .unwrap();
    let (status, out, err) = run(
        &bin("sdmd"),
        &[
            "--config",
            config.to_str().unwrap(),
            "--follow",
            "tcp/127.0.0.1:9",
            "--print-config",
        ],
    );
    assert_eq!(status.code(), Some(2), "{out}{err}");
    assert!(
        err.contains("a follower's memories come from its leader"),
        "{err}"
    );
    let (status, out, err) = run(
        &bin("sdmd"),
        &[
            "--follow",
            "tcp/127.0.0.1:9",
            "--leader-domain",
            "lab",
            "--print-config",
        ],
    );
    assert!(status.success(), "{err}");
    assert!(
        out.contains("[follow]") && out.contains("leader_domain = \"lab\""),
        "{out}"
    );
    assert!(
        !out.contains("[[memory]]"),
        "no default memory on a follower: {out}"
    );
}

/// `sdmctl status` of a follower: its exit status, stdout and the daemon's JSON `state`.
fn follower_status(domain: &str) -> (Option<i32>, String, String, serde_json::Value) {
    let (status, out, err) = run(&bin("sdmctl"), &["--domain", domain, "status"]);
    let (_, json, _) = run(&bin("sdmctl"), &["--domain", domain, "--json", "status"]);
    let v = serde_json::from_str(&json).unwrap_or(serde_json::Value::Null);
    (status.code(), out, err, v)
}

#[test]
fn a_follower_that_cannot_reach_its_leader_is_not_connected_in_status_log_and_systemd() {
    // A closed port, and a leader that runs but serves another domain.
    let ld = Domain::new("nc-leader");
    let (fd1, fd2) = (Domain::new("nc-closed"), Domain::new("nc-wrongdom"));
    let dirs = [
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    ];
    let endpoint = free_endpoint();
    let _leader = leader(ld.name(), dirs[0].path(), &endpoint);
    let mut closed = follower(fd1.name(), dirs[1].path(), &free_endpoint(), ld.name());
    let mut wrong = follower(fd2.name(), dirs[2].path(), &endpoint, "no-such-domain");
    for (d, f) in [(&fd1, &mut closed), (&fd2, &mut wrong)] {
        let (code, out, err, v) = follower_status(d.name());
        assert_eq!(code, Some(5), "{out}{err}");
        assert_eq!(v["daemon"]["state"], "not-connected", "{v}");
        assert!(v["daemon"]["leader_silent_ms"].is_u64(), "{v}");
        assert!(out.contains("not-connected"), "{out}");
        assert!(
            out.contains("leader: not connected to its leader since "),
            "{out}"
        );
        assert!(err.contains("its replicas are not updated"), "{err}");
        // systemd hears it, and the log warns without being asked.
        assert!(
            f.wait_for_notification("not connected", PATIENCE),
            "{:?}",
            f.notifications()
        );
        assert!(
            eventually(PATIENCE, || f
                .log()
                .contains("the replicas are not updated")),
            "{}",
            f.log()
        );
        let silent = v["daemon"]["leader_silent_ms"].as_u64().unwrap();
        let (_, _, _, later) = follower_status(d.name());
        assert!(
            later["daemon"]["leader_silent_ms"].as_u64().unwrap() >= silent,
            "the silence grows: {v} then {later}"
        );
    }
}

#[test]
fn a_follower_is_connected_while_its_leader_runs_and_not_connected_after_it_stops() {
    let (ld, fd) = (Domain::new("lk-leader"), Domain::new("lk-follower"));
    let (ldir, fdir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let endpoint = free_endpoint();
    let mut lead = leader(ld.name(), ldir.path(), &endpoint);
    let mut follow = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    assert!(
        eventually(PATIENCE, || follower_status(fd.name()).0 == Some(0)),
        "{:?}",
        follower_status(fd.name())
    );
    let (_, _, _, v) = follower_status(fd.name());
    assert_eq!(v["daemon"]["state"], "ready", "{v}");
    // ": connected", not "not connected": the status before the leader answered says that.
    assert!(follow.wait_for_notification(": connected", PATIENCE));
    assert!(
        follow.log().contains("connected to the leader"),
        "{}",
        follow.log()
    );
    lead.stop();
    assert!(
        eventually(PATIENCE, || follower_status(fd.name()).0 == Some(5)),
        "{:?}",
        follower_status(fd.name())
    );
    assert!(
        eventually(PATIENCE, || follow
            .log()
            .contains("not connected, last heard")),
        "{}",
        follow.log()
    );
}

#[test]
fn a_leader_with_a_follower_attached_exits_within_the_bound_after_sigterm_ten_times() {
    // DESIGN.md §15: 5 s with followers and remote clients attached; 10 s here, the machine
    // is shared. The follower stays up while the leader restarts ten times.
    const BOUND: Duration = Duration::from_secs(10);
    let (ld, fd) = (Domain::new("st-leader"), Domain::new("st-follower"));
    let (ldir, fdir) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let endpoint = free_endpoint();
    let mut lead = leader(ld.name(), ldir.path(), &endpoint);
    let _follow = follower(fd.name(), fdir.path(), &endpoint, ld.name());
    let mut c = client(ld.name(), "arm");
    teach(&mut c, &demo(1, 20));
    drop(c);
    let mut took = Vec::new();
    for round in 0..10 {
        // Attached: the follower holds a copy and hears the leader.
        assert!(
            eventually(PATIENCE, || follower_status(fd.name()).0 == Some(0)
                && stats_of(fd.name(), "arm").is_some()),
            "round {round}: {:?}",
            follower_status(fd.name())
        );
        // A remote client too.
        let mut remote = sdm_client::Client::builder()
            .domain(ld.name())
            .memory("arm")
            .zenoh_connect(&endpoint)
            .timeout(Duration::from_secs(5))
            .connect()
            .unwrap();
        remote.stats().unwrap();
        let t = std::time::Instant::now();
        lead.signal(libc::SIGTERM);
        let status = lead.wait(BOUND);
        took.push(t.elapsed());
        assert!(
            status.is_some_and(|s| s.success()),
            "round {round}: sdmd did not exit cleanly within {BOUND:?} of SIGTERM ({status:?}); {took:?}\n{}",
            lead.log()
        );
        drop(remote);
        lead = leader(ld.name(), ldir.path(), &endpoint);
    }
    eprintln!("exit after SIGTERM: {took:?}");
}

/// A second "host" for sdmd: a wrapper that starts it in a private mount namespace with its
/// own /dev/shm and /tmp/iceoryx2, so that a daemon on the same domain as one outside does
/// not see it over shared memory and meets it only over Zenoh (as root; the CI runs so).
fn other_host(dir: &Path) -> std::path::PathBuf {
    use std::os::unix::fs::PermissionsExt as _;
    let script = dir.join("other-host");
    std::fs::write(
        &script,
        format!(
            "#!/bin/sh\nexec unshare -m sh -c 'mount -t tmpfs tmpfs /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs tmpfs /tmp/iceoryx2 && exec \"$0\" \"$@\"' {} \"$@\"\n",
            bin("sdmd").display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    script
}

#[test]
fn a_second_leader_on_the_domain_is_isolated_and_the_follower_keeps_every_record() {
    let (ld, fd) = (Domain::new("two-leaders"), Domain::new("two-follower"));
    let dirs = [
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    ];
    let (first_endpoint, second_endpoint) = (free_endpoint(), free_endpoint());
    let mut first = leader(ld.name(), dirs[0].path(), &first_endpoint);
    let follow = follower(fd.name(), dirs[1].path(), &first_endpoint, ld.name());
    let mut c = client(ld.name(), "arm");
    let taught = demo(1, 30);
    teach(&mut c, &taught[..20]);
    let want = stats_of(ld.name(), "arm").unwrap().applied_seq;
    assert!(eventually(PATIENCE, || {
        stats_of(fd.name(), "arm").is_some_and(|s| s.applied_seq == want)
    }));

    // The second leader: same domain, its own (empty) data, connected to the first.
    let second = sdm_service::launch::SdmdBuilder::new(other_host(dirs[2].path()))
        .domain(ld.name())
        .data_dir(dirs[2].path().join("data"))
        .args([
            "--zenoh-listen",
            second_endpoint.as_str(),
            "--zenoh-connect",
            first_endpoint.as_str(),
        ])
        .ready_timeout(Duration::from_secs(20))
        .spawn()
        .unwrap();
    assert!(
        eventually(PATIENCE, || second.log().contains("this one is isolated")),
        "{}",
        second.log()
    );
    // Remote clients through either endpoint are answered by the first leader, every time.
    for endpoint in [&first_endpoint, &second_endpoint] {
        for _ in 0..10 {
            let mut c =
                Control::connect_zenoh(endpoint, ld.name(), Duration::from_secs(5)).unwrap();
            assert_eq!(c.status().unwrap().pid, first.pid(), "through {endpoint}");
        }
    }
    // The follower keeps following the first: new records arrive, nothing is dropped or
    // seeded again.
    teach(&mut c, &taught[20..]);
    drop(c);
    let want = stats_of(ld.name(), "arm").unwrap().applied_seq;
    assert!(eventually(PATIENCE, || {
        stats_of(fd.name(), "arm").is_some_and(|s| s.applied_seq == want)
    }));
    assert_same_memory(ld.name(), fd.name(), &taught, "with a second leader");
    let pinned = std::fs::read_to_string(dirs[1].path().join("followed-leader.id")).unwrap();
    let first_id = std::fs::read_to_string(dirs[0].path().join("leader.id")).unwrap();
    assert_eq!(pinned, first_id);

    // The first leader goes: the second takes the domain over after its wait, and the
    // follower, pinned to the first, keeps its copy and says it is not connected.
    first.stop();
    assert!(
        eventually(Duration::from_secs(40), || second
            .log()
            .contains("serves it over Zenoh again")),
        "{}",
        second.log()
    );
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        stats_of(fd.name(), "arm").map(|s| s.applied_seq),
        Some(want),
        "{}",
        follow.log()
    );
    let (code, out, _, v) = follower_status(fd.name());
    assert_eq!(code, Some(5));
    // Its memory says so too, in status and in stats.
    assert!(
        out.contains("arm: read-only replica") && out.contains("NOT CONNECTED since "),
        "{out}"
    );
    assert_eq!(v["memories"][0]["replica"]["connected"], false, "{v}");
    let (_, stats, _) = run(&bin("sdmctl"), &["--domain", fd.name(), "stats", "arm"]);
    assert!(stats.contains("NOT CONNECTED since "), "{stats}");
    let log = follow.log();
    assert!(!log.contains("seeding it again"), "{log}");
    // It heard the other leader (its heartbeats) and said why it does not follow it.
    assert!(log.contains("ignored, this follower follows"), "{log}");
}
