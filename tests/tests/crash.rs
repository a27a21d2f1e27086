//! Durability through real crashes: kill -9 of sdmd at random moments under a writing client,
//! and restarts whose configuration conflicts with the stored memory.
//!
//! `SDM_SOAK_KILLS=N` sets the number of kills (default 20, as CI runs it); a long soak is
//! `SDM_SOAK_KILLS=500 cargo test -p sdm-tests --test crash -- --nocapture`.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use sdm_client::{Client, State};
use sdm_tests::{Daemon, DaemonOptions, Domain, arm_memory_of, bin, run};

/// The i-th state of a long, wandering demonstration (every address distinct).
fn state(i: u32) -> State {
    let t = f64::from(i);
    let joints = [
        -150.0 + (t * 0.37) % 300.0,
        -60.0 + (t * 0.11) % 120.0,
        40.0 * (t * 0.05).sin(),
        30.0 * (t * 0.03).cos(),
        20.0 + (t * 0.07) % 60.0,
        -90.0 + (t * 0.13) % 180.0,
    ];
    State::new(
        1,
        i,
        joints,
        [0.2, -0.3, 0.4 + 0.001 * (t % 100.0), 10.0, 20.0, 30.0],
    )
}

/// A small deterministic generator for kill timings (xorshift64*).
struct Rng(u64);
impl Rng {
    fn below(&mut self, n: u64) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) % n
    }
}

fn probes() -> Vec<[f64; 8]> {
    (0..40)
        .map(|k| {
            let mut j = state(k * 17).joints;
            j[k as usize % 6] += 0.7;
            j
        })
        .collect()
}

#[test]
fn no_acknowledged_write_is_lost_when_sdmd_is_killed_at_random_moments() {
    let kills: u32 = std::env::var("SDM_SOAK_KILLS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let domain = Domain::new("kill9");
    let dir = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());

    let acked = Arc::new(Mutex::new(Vec::<State>::new()));
    let stop = Arc::new(AtomicBool::new(false));
    let writer = std::thread::spawn({
        let (acked, stop, name) = (
            Arc::clone(&acked),
            Arc::clone(&stop),
            domain.name().to_owned(),
        );
        move || {
            let mut client = Client::builder()
                .domain(&name)
                .timeout(Duration::from_secs(30))
                .connect()
                .unwrap();
            let mut i = 0;
            while !stop.load(Ordering::Relaxed) {
                let s = state(i);
                // An acknowledgement means durable: record it only then.
                client
                    .write(&s)
                    .unwrap_or_else(|e| panic!("write {i} failed: {e:#}"));
                acked.lock().unwrap().push(s);
                i += 1;
            }
        }
    });

    let mut rng = Rng(0x5eed_cafe_f00d_0001);
    for k in 0..kills {
        std::thread::sleep(Duration::from_millis(20 + rng.below(230)));
        let before = acked.lock().unwrap().len();
        daemon.kill();
        if rng.below(2) == 0 {
            std::thread::sleep(Duration::from_millis(rng.below(100)));
        }
        daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
        if k % 5 == 4 {
            eprintln!("kill {}: {} acknowledged writes so far", k + 1, before);
        }
    }
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    writer.join().unwrap();
    let acked = acked.lock().unwrap().clone();
    assert!(
        acked.len() > usize::try_from(kills).unwrap(),
        "the writer made progress: {}",
        acked.len()
    );

    // Once more through a crash, then compare with a model fed exactly the acknowledged states.
    daemon.kill();
    let daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let mut client = Client::builder().domain(daemon.domain()).connect().unwrap();
    let stats = client.stats().unwrap();
    assert_eq!(
        stats.applied_seq,
        acked.len() as u64,
        "every acknowledged write is present, none twice"
    );
    let mut model = arm_memory_of(&acked);
    // One write per kept pair: the default memory conditions the stream.
    assert_eq!(stats.writes, model.history().writes);
    assert_eq!(stats.locations, model.len() as u64);
    for q in probes() {
        let remote = client.predict(&q).unwrap();
        let local = model.predict(&q).unwrap();
        assert_eq!(
            remote.state.map(|s| (s.index, s.joints, s.pose)),
            local.state.map(|s| (s.index, s.joints, s.pose))
        );
        assert_eq!(remote.neighbours, local.diagnostics.neighbours);
        assert_eq!(remote.nearest, local.diagnostics.nearest);
        assert_eq!(remote.mean_distance, local.diagnostics.mean_distance);
    }
}

fn tree_digest(dir: &std::path::Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "bin" || x == "log") {
                out.push((p.display().to_string(), std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn a_restart_whose_configuration_conflicts_with_the_stored_memory_is_refused() {
    let domain = Domain::new("conflict");
    let dir = tempfile::tempdir().unwrap();
    let config = dir.path().join("sdmd.toml");
    std::fs::write(
        &config,
        "[[memory]]\nname = \"arm\"\nmode = \"arithmetic\"\nradius = 10\nmin_step = 6\n",
    )
    .unwrap();
    let options = DaemonOptions {
        args: vec!["--config".into(), config.display().to_string()],
        ..DaemonOptions::default()
    };
    let data = dir.path().join("data");
    let mut daemon = Daemon::start(domain.name(), &data, &options);
    let mut client = Client::builder().domain(domain.name()).connect().unwrap();
    for i in 0..25 {
        client.write(&state(i)).unwrap();
    }
    drop(client);
    assert!(daemon.stop().success());
    let stored = tree_digest(&data);

    std::fs::write(
        &config,
        "[[memory]]\nname = \"arm\"\nmode = \"sum-code\"\nradius = 30\n",
    )
    .unwrap();
    let (status, _, err) = run(
        &bin("sdmd"),
        &[
            "--config",
            config.to_str().unwrap(),
            "--domain",
            domain.name(),
            "--data-dir",
            data.to_str().unwrap(),
        ],
    );
    assert_eq!(status.code(), Some(3), "{err}");
    assert!(err.contains("different configuration"), "{err}");
    assert!(
        err.contains("mode") && err.contains("radius"),
        "the differences are named: {err}"
    );
    assert_eq!(tree_digest(&data), stored, "the stored data is untouched");

    // With the original configuration the memory is back, complete.
    std::fs::write(
        &config,
        "[[memory]]\nname = \"arm\"\nmode = \"arithmetic\"\nradius = 10\nmin_step = 6\n",
    )
    .unwrap();
    let _daemon = Daemon::start(domain.name(), &data, &options);
    let mut client = Client::builder().domain(domain.name()).connect().unwrap();
    let states: Vec<State> = (0..25).map(state).collect();
    assert_eq!(
        client.stats().unwrap().writes,
        arm_memory_of(&states).history().writes
    );
}
