//! A private `sdmd` for one benchmark (the shared launcher of [`sdm_service::launch`]: its own
//! temporary data directory, a unique domain, optionally pinned to one CPU; stopped with
//! SIGTERM and its domain's shared memory removed when dropped), and small helpers about the
//! machine.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;

use anyhow::Context as _;
use sdm_service::engine::simd::{self, SIMD_ENV};
use sdm_service::launch::{Sdmd, SdmdBuilder};

/// Finds the `sdmd` binary: `explicit` if given, else `$SDM_BENCH_SDMD`, else next to this
/// executable (or one folder up, for test and bench executables in `deps/`), else on `PATH`.
pub fn find_sdmd(explicit: Option<&Path>) -> anyhow::Result<PathBuf> {
    let from_env = std::env::var_os("SDM_BENCH_SDMD").map(PathBuf::from);
    Ok(sdm_service::launch::find_sdmd(
        explicit.or(from_env.as_deref()),
    )?)
}

/// How to start a daemon.
#[derive(Debug, Clone, Default)]
pub struct DaemonOptions {
    /// The binary.
    pub sdmd: PathBuf,
    /// Extra arguments (`--poll spin`, `--fsync batch`, …).
    pub args: Vec<String>,
    /// Pin the daemon (all its threads) to this CPU.
    pub cpu: Option<usize>,
    /// Put the data directory under this one instead of the system's temporary directory.
    pub data_parent: Option<PathBuf>,
    /// The daemon's configuration file (TOML); empty: all defaults (one memory `arm`).
    pub config: String,
}

/// A running private `sdmd`.
#[derive(Debug)]
pub struct Daemon {
    inner: Sdmd,
}

impl Daemon {
    /// Starts `sdmd` on a fresh domain and data directory and waits for READY=1.
    pub fn start(options: &DaemonOptions) -> anyhow::Result<Self> {
        let mut b = SdmdBuilder::new(&options.sdmd)
            .config_toml(options.config.clone())
            .args(options.args.iter().cloned())
            .env("RUST_LOG", "warn")
            // The daemon's engine at the level this run reports (`--simd` / SDM_SIMD).
            .env(SIMD_ENV, simd::level().as_str());
        if let Some(parent) = &options.data_parent {
            b = b.scratch_parent(parent);
        }
        if let Some(cpu) = options.cpu {
            b = b.cpu(cpu);
        }
        Ok(Self {
            inner: b.spawn().context("starting a private sdmd")?,
        })
    }

    /// The daemon's domain, for `Client::builder().domain(..)`.
    pub fn domain(&self) -> &str {
        self.inner.domain()
    }

    /// Its process id (for the leak counters of /proc).
    pub fn pid(&self) -> u32 {
        self.inner.pid()
    }

    /// Its data directory.
    pub fn data_dir(&self) -> PathBuf {
        self.inner.data_dir().to_path_buf()
    }

    /// What it logged so far.
    pub fn log_text(&self) -> String {
        self.inner.log()
    }

    /// Sends `signal` to the daemon (SIGSTOP to pause it, SIGCONT to resume).
    pub fn signal(&self, signal: i32) {
        self.inner.signal(signal);
    }

    /// SIGKILL, and waits for the exit: a daemon that dies without a word.
    pub fn kill(&mut self) {
        self.inner.kill();
    }

    /// SIGTERM, wait for the exit, remove the domain's shared-memory files. Returns the exit
    /// status; an unclean exit is an error.
    pub fn stop(mut self) -> anyhow::Result<ExitStatus> {
        Ok(self.inner.stop()?)
    }
}

/// Pins the calling thread to one CPU. Returns false when that CPU does not exist here.
pub fn pin_current_thread(cpu: usize) -> bool {
    let ids = core_affinity::get_core_ids().unwrap_or_default();
    match ids.into_iter().find(|c| c.id == cpu) {
        Some(core) => core_affinity::set_for_current(core),
        None => false,
    }
}

/// Number of CPUs this process may run on.
pub fn available_cpus() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Bytes of all files under `dir` (recursively).
pub fn dir_size(dir: &Path) -> u64 {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .flatten()
        .map(|e| match e.metadata() {
            Ok(m) if m.is_dir() => dir_size(&e.path()),
            Ok(m) => m.len(),
            Err(_) => 0,
        })
        .sum()
}

/// The file-system type of `path` as `statfs` names it (`ext4`, `tmpfs`, …), so that a
/// reader knows whether an fsync reached a disk.
pub fn fs_type(path: &Path) -> String {
    use std::os::unix::ffi::OsStrExt as _;
    let Ok(c) = std::ffi::CString::new(path.as_os_str().as_bytes()) else {
        return "unknown".to_owned();
    };
    // SAFETY: statfs(2) with a valid NUL-terminated path and a zeroed out-struct.
    let magic = unsafe {
        let mut s: libc::statfs = std::mem::zeroed();
        if libc::statfs(c.as_ptr(), &mut s) != 0 {
            return "unknown".to_owned();
        }
        s.f_type as i64
    };
    match magic {
        0xEF53 => "ext4".to_owned(),
        0x0102_1994 => "tmpfs".to_owned(),
        0x5846_5342 => "xfs".to_owned(),
        0x9123_683E => "btrfs".to_owned(),
        0x794C_7630 => "overlayfs".to_owned(),
        0x6969 => "nfs".to_owned(),
        0x0102_1997 => "9p".to_owned(),
        0x6573_5546 => "fuse".to_owned(),
        m => format!("0x{m:x}"),
    }
}
