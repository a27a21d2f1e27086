//! Storage faults (issue 27) over real processes: a deleted or shortened log is refused with
//! exit 3, the operator's override counts what it drops, a memory failed by a full disk serves
//! again once space is freed (or the daemon exits, if told to), and a paused process is told
//! apart from a stuck memory.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::fs::OpenOptions;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use sdm_client::{Client, Control, ErrorCode, MemorySettings, MemoryState, State};
use sdm_tests::{Daemon, DaemonOptions, Domain, bin, client, eventually};

/// Bytes of a segment header and of one observe record's frame (as in the module docs).
const SEGMENT_HEADER: u64 = 20;
const OBSERVE_FRAME: u64 = 125;

fn state(seq_id: u32, i: u32) -> State {
    sdm_tests::spread_state(seq_id, i)
}

/// `n` acknowledged writes of a fresh sequence; returns the memory's last record.
fn write_acknowledged(c: &mut Client, n: u32) -> u64 {
    let seq = c.new_sequence().unwrap();
    for i in 0..n {
        c.write(&state(seq, i)).unwrap();
    }
    c.stats().unwrap().applied_seq
}

fn memory_dir(data: &Path, memory: &str) -> PathBuf {
    data.join("memories").join(memory)
}

fn segment(data: &Path, memory: &str, first: u64) -> PathBuf {
    memory_dir(data, memory).join(format!("wal-{first:020}.log"))
}

/// The durable point the memory's manifest records (bytes 16..24).
fn manifest_durable(data: &Path, memory: &str) -> u64 {
    std::fs::read(memory_dir(data, memory).join("MANIFEST"))
        .ok()
        .and_then(|b| {
            b.get(16..24)
                .map(|d| u64::from_le_bytes(d.try_into().unwrap()))
        })
        .unwrap_or(0)
}

/// A daemon that held `n` acknowledged writes of memory `arm`, recorded durable in its
/// manifest, and was then killed (no final snapshot): `wal-1` holds them all.
fn killed_after(domain: &Domain, data: &Path, n: u32) -> u64 {
    let mut daemon = Daemon::start(domain.name(), data, &DaemonOptions::default());
    let last = write_acknowledged(&mut client(domain.name(), "arm"), n);
    assert!(
        eventually(Duration::from_secs(10), || manifest_durable(data, "arm")
            >= last),
        "the manifest records the durable point within its checkpoint period"
    );
    daemon.kill();
    last
}

/// Runs sdmd until it exits (at most 20 s); returns its status code and its output.
fn sdmd_exit(domain: &str, data: &Path, args: &[&str]) -> (Option<i32>, String) {
    let mut child = Command::new(bin("sdmd"))
        .args(["--domain", domain, "--data-dir"])
        .arg(data)
        .args(args)
        .env("RUST_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while child.try_wait().unwrap().is_none() {
        if Instant::now() > deadline {
            child.kill().unwrap();
            let out = child.wait_with_output().unwrap();
            panic!(
                "sdmd did not exit: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code(), text)
}

#[test]
fn the_deleted_only_log_of_a_never_snapshotted_memory_is_refused_with_exit_3() {
    let domain = Domain::new("st-del");
    let data = tempfile::tempdir().unwrap();
    let last = killed_after(&domain, data.path(), 600);
    std::fs::remove_file(segment(data.path(), "arm", 1)).unwrap();
    let (code, text) = sdmd_exit(domain.name(), data.path(), &[]);
    assert_eq!(code, Some(3), "{text}");
    assert!(text.contains("wal-00000000000000000001.log"), "{text}");
    assert!(
        text.contains(&format!("records 1 to {last} ({last}) are lost")),
        "{text}"
    );
}

#[test]
fn the_deleted_last_segment_is_refused_with_exit_3_and_its_records() {
    let domain = Domain::new("st-last");
    let data = tempfile::tempdir().unwrap();
    let mut daemon = Daemon::start(domain.name(), data.path(), &DaemonOptions::default());
    let mut c = client(domain.name(), "arm");
    let snap = write_acknowledged(&mut c, 300);
    assert_eq!(c.snapshot().unwrap().snapshot_seq, snap);
    let last = write_acknowledged(&mut c, 300);
    assert!(eventually(Duration::from_secs(10), || manifest_durable(
        data.path(),
        "arm"
    ) >= last));
    daemon.kill();
    std::fs::remove_file(segment(data.path(), "arm", snap + 1)).unwrap();
    let (code, text) = sdmd_exit(domain.name(), data.path(), &[]);
    assert_eq!(code, Some(3), "{text}");
    let first = snap + 1;
    assert!(text.contains(&format!("wal-{first:020}.log")), "{text}");
    assert!(
        text.contains(&format!(
            "records {first} to {last} ({}) are lost",
            last - snap
        )),
        "{text}"
    );
}

#[test]
fn a_log_cut_before_the_durable_point_is_refused_and_the_override_counts_the_loss() {
    let domain = Domain::new("st-cut");
    let data = tempfile::tempdir().unwrap();
    let last = killed_after(&domain, data.path(), 600);
    let wal = segment(data.path(), "arm", 1);
    // Keep the first 300 records (each write is one observe record).
    OpenOptions::new()
        .write(true)
        .open(&wal)
        .unwrap()
        .set_len(SEGMENT_HEADER + 300 * OBSERVE_FRAME)
        .unwrap();
    let (code, text) = sdmd_exit(domain.name(), data.path(), &[]);
    assert_eq!(code, Some(3), "{text}");
    assert!(text.contains("wal-00000000000000000001.log"), "{text}");
    assert!(
        text.contains(&format!(
            "ends at record 300 but the manifest records {last} as durable: records 301 to {last} ({}) are missing",
            last - 300
        )),
        "{text}"
    );

    // The operator accepts the loss: sdmd starts, says how many records it dropped.
    let options = DaemonOptions {
        args: vec!["--accept-data-loss".into()],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), data.path(), &options);
    let log = daemon.log();
    assert!(
        log.contains(&format!("records_dropped={}", last - 300)),
        "{log}"
    );
    assert_eq!(
        client(domain.name(), "arm").stats().unwrap().applied_seq,
        300
    );
    assert!(daemon.stop().success());
    // The manifest was rewritten: a plain start accepts the shorter log.
    let daemon = Daemon::start(domain.name(), data.path(), &DaemonOptions::default());
    assert_eq!(
        client(daemon.domain(), "arm").stats().unwrap().applied_seq,
        300
    );
}

#[test]
fn a_torn_tail_after_the_durable_point_still_starts_with_its_warning() {
    let domain = Domain::new("st-torn");
    let data = tempfile::tempdir().unwrap();
    let last = killed_after(&domain, data.path(), 100);
    // Zeros after the durable point: an interrupted append whose data never reached the
    // disk, never acknowledged.
    let wal = segment(data.path(), "arm", 1);
    let mut file = OpenOptions::new().append(true).open(&wal).unwrap();
    file.write_all(&[0; 60]).unwrap();
    drop(file);
    let daemon = Daemon::start(domain.name(), data.path(), &DaemonOptions::default());
    let log = daemon.log();
    assert!(
        log.contains("WARN") && log.contains("dropping an interrupted write"),
        "{log}"
    );
    assert_eq!(
        client(domain.name(), "arm").stats().unwrap().applied_seq,
        last
    );
}

#[test]
fn with_on_storage_failure_exit_a_failed_memory_makes_sdmd_exit_1() {
    let domain = Domain::new("st-exit");
    let data = tempfile::tempdir().unwrap();
    // A log that outgrows the file size limit fails (EFBIG), as a full disk would.
    let options = DaemonOptions {
        // The file size limit applies to iceoryx2's shared-memory segments too, which are
        // 16 MB each at the default 128 client slots.
        args: vec![
            "--on-storage-failure".into(),
            "exit".into(),
            "--max-clients".into(),
            "16".into(),
        ],
        file_size_limit: Some(4 << 20),
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), data.path(), &options);
    let mut c = client(domain.name(), "arm");
    let seq = c.new_sequence().unwrap();
    // 40 000 records are 5 MB of log.
    for i in 0..40_000 {
        c.stream(&state(seq, i)).unwrap();
    }
    let err = c.flush().expect_err("the log cannot hold them");
    // The daemon exits as soon as the memory fails. A flush parked there gets
    // `storage-failure`; when the client was still handing samples over at that moment (the
    // daemon kept up with it), the rest never reach a daemon and the flush says which: the
    // tail of the stream, still queued. Either way nothing is reported durable that is not.
    // Which one happens is a race between the client's streaming and the daemon's log.
    match &err {
        sdm_client::RequestError::NotDelivered {
            last_stream_seq,
            count,
            ..
        } => {
            assert_eq!(*last_stream_seq, 39_999, "{err}");
            assert!(*count > 0, "{err}");
        }
        _ => assert_eq!(err.code(), Some(ErrorCode::StorageFailure), "{err}"),
    }
    let status = daemon
        .wait(Duration::from_secs(10))
        .expect("sdmd exits on its own");
    assert_eq!(status.code(), Some(1), "{}", daemon.log());
    let log = daemon.log();
    assert!(
        log.contains("sdmd exits with status 1 (on_storage_failure = \"exit\")"),
        "{log}"
    );
    assert!(!log.contains("process must exit"), "{log}");
}

/// A tmpfs of `size` bytes mounted on a directory, unmounted on drop.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// `None` when this process may not mount (not root): the caller says so and skips.
    fn mount(size: u64) -> Option<Self> {
        let dir = tempfile::tempdir().unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o"])
            .arg(format!("size={size}"))
            .arg("tmpfs")
            .arg(dir.path())
            .stderr(Stdio::null())
            .status()
            .ok()?;
        status.success().then_some(Self { dir })
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

/// Fills the file system with one file until it is full; returns the file.
fn fill(dir: &Path) -> PathBuf {
    let path = dir.join("filler");
    let mut f = std::fs::File::create(&path).unwrap();
    let chunk = vec![0xA5u8; 64 << 10];
    while f.write_all(&chunk).is_ok() {}
    // The last partial chunk: byte by byte up to the last free byte.
    while f.write_all(&[0]).is_ok() {}
    path
}

#[test]
fn a_memory_failed_by_a_full_disk_serves_again_once_space_is_freed_with_nothing_lost() {
    // Needs a small file system of its own: a tmpfs, which only root may mount. The same
    // recovery is tested without privileges on the simulated disk
    // (service/tests/durability_manifest.rs, a_memory_failed_by_a_full_disk_...).
    let Some(fs) = Tmpfs::mount(8 << 20) else {
        eprintln!("not run: mounting a tmpfs needs root");
        return;
    };
    let domain = Domain::new("st-full");
    let data = fs.path().join("sdmd");
    let mut daemon = Daemon::start(domain.name(), &data, &DaemonOptions::default());
    let mut control = Control::connect(domain.name()).unwrap();
    for name in ["pa", "pb"] {
        control
            .create(name, &sdm_tests::explicit(MemorySettings::default()))
            .unwrap();
    }
    let mut pa = client(domain.name(), "pa");
    let mut pb = client(domain.name(), "pb");
    write_acknowledged(&mut pb, 20);
    let seq = pa.new_sequence().unwrap();
    for i in 0..50 {
        pa.write(&state(seq, i)).unwrap();
    }
    let filler = fill(fs.path());
    // The next writes still fill the log's last page; then the disk is full.
    let refused = (50..10_050).find_map(|i| pa.write(&state(seq, i)).err().map(|e| (i, e)));
    let (acknowledged, err) = refused.expect("a write on the full disk is refused");
    assert_eq!(err.code(), Some(ErrorCode::StorageFailure), "{err}");
    assert!(err.to_string().contains("No space left on device"), "{err}");
    assert_eq!(pa.stats().unwrap().state, Some(MemoryState::Failed));
    let durable = pa.stats().unwrap().durable_seq;
    assert_eq!(
        durable,
        u64::from(acknowledged),
        "acknowledged means durable"
    );
    // While the disk stays full the memory tries again, says so, and the others serve.
    assert!(
        eventually(Duration::from_secs(10), || daemon
            .log()
            .contains("could not be reopened yet")),
        "{}",
        daemon.log()
    );
    assert!(pb.predict(&state(1, 3).joints).is_ok(), "pb serves");
    assert_eq!(pa.stats().unwrap().state, Some(MemoryState::Failed));

    std::fs::remove_file(filler).unwrap();
    let started = Instant::now();
    assert!(
        eventually(Duration::from_secs(10), || pa.stats().unwrap().state
            == Some(MemoryState::Serving)),
        "serves again within 10 s of the space being freed: {}",
        daemon.log()
    );
    eprintln!("served again after {:?}", started.elapsed());
    assert!(daemon.log().contains("the memory serves again"));
    let stats = pa.stats().unwrap();
    assert_eq!(
        stats.applied_seq, durable,
        "every acknowledged write, no more"
    );
    pa.write(&state(seq, acknowledged)).unwrap();
    assert!(pb.predict(&state(1, 3).joints).is_ok(), "pb still serves");
    assert!(daemon.stop().success());
    let daemon = Daemon::start(domain.name(), &data, &DaemonOptions::default());
    let after = client(daemon.domain(), "pa").stats().unwrap();
    assert_eq!(after.applied_seq, durable + 1, "nothing acknowledged lost");
    drop(daemon);
    drop(fs);
}

#[test]
fn a_paused_process_is_told_apart_from_a_stuck_memory() {
    let domain = Domain::new("st-pause");
    let data = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        env: vec![("WATCHDOG_USEC".into(), "2000000".into())],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), data.path(), &options);
    let mut control = Control::connect(domain.name()).unwrap();
    for name in ["pb", "pc"] {
        control
            .create(name, &sdm_tests::explicit(MemorySettings::default()))
            .unwrap();
    }
    assert!(daemon.wait_for_notification("WATCHDOG=1", Duration::from_secs(5)));
    let pings = |d: &mut Daemon| {
        d.wait_for_notification("never", Duration::from_millis(50));
        d.notifications()
            .iter()
            .filter(|n| n.contains("WATCHDOG=1"))
            .count()
    };
    let before = pings(&mut daemon);
    daemon.signal(libc::SIGSTOP);
    std::thread::sleep(Duration::from_secs(5));
    daemon.signal(libc::SIGCONT);
    assert!(
        eventually(Duration::from_secs(5), || daemon
            .log()
            .contains("the whole process was paused for")),
        "{}",
        daemon.log()
    );
    // Pinging goes on, and no memory is blamed.
    std::thread::sleep(Duration::from_secs(3));
    let log = daemon.log();
    assert!(!log.contains("a memory is stuck"), "{log}");
    assert!(!log.contains("has not gone round its loop"), "{log}");
    // The ping after the pause and those of the 3 s since (one every second).
    assert!(
        pings(&mut daemon) >= before + 3,
        "{:?}",
        daemon.notifications()
    );
}
