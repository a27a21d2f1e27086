//! Starting `sdmd` as a child process: for tools that need a daemon of their own (`sim-arm
//! demo`, `sdm-bench`) and for integration tests.
//!
//! A launched daemon reports readiness the way systemd sees it: the child gets a
//! `NOTIFY_SOCKET` in a private directory, and [`SdmdBuilder::spawn`] returns once `READY=1`
//! arrives (every notification is kept, see [`Sdmd::notifications`]). Without an explicit
//! domain the daemon gets a unique one, and without a data directory a temporary one; both
//! are removed again when the [`Sdmd`] is dropped (after SIGTERM, then SIGKILL if it does not
//! stop in time).
//!
//! ```no_run
//! use sdm_service::launch::{SdmdBuilder, find_sdmd};
//!
//! let mut daemon = SdmdBuilder::new(find_sdmd(None)?).arg("--poll").arg("spin").spawn()?;
//! println!("sdmd {} serves domain {}", daemon.pid(), daemon.domain());
//! assert!(daemon.stop()?.success());
//! # Ok::<(), sdm_service::launch::LaunchError>(())
//! ```

use std::io::Read as _;
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// Why a daemon could not be launched or stopped.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// No `sdmd` binary was found.
    #[error(
        "the sdmd binary was not found (tried {tried}); build the workspace (cargo build --release --workspace) or name it explicitly"
    )]
    NotFound {
        /// The paths tried.
        tried: String,
    },
    /// A file, directory, socket or process could not be set up.
    #[error("{what}")]
    Io {
        /// What was being done.
        what: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The daemon exited before it was ready.
    #[error("sdmd exited ({status}) before it was ready; its log:\n{log}")]
    Exited {
        /// Its exit status.
        status: ExitStatus,
        /// What it logged.
        log: String,
    },
    /// The daemon did not report READY=1 in time (it was killed).
    #[error("sdmd was not ready after {timeout:?}; its log:\n{log}")]
    NotReady {
        /// How long we waited.
        timeout: Duration,
        /// What it logged.
        log: String,
    },
    /// The daemon stopped with a failure, or had to be killed.
    #[error("sdmd did not stop cleanly ({status}); its log:\n{log}")]
    Unclean {
        /// Its exit status, or "killed".
        status: String,
        /// What it logged.
        log: String,
    },
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> LaunchError {
    let what = what.into();
    move |source| LaunchError::Io { what, source }
}

/// Finds `sdmd`: `explicit` if given, else next to the running executable or one directory
/// up (test and bench executables live in `target/<profile>/deps/`), else on `PATH`.
pub fn find_sdmd(explicit: Option<&Path>) -> Result<PathBuf, LaunchError> {
    if let Some(p) = explicit {
        return if p.is_file() {
            Ok(p.to_path_buf())
        } else {
            Err(LaunchError::NotFound {
                tried: p.display().to_string(),
            })
        };
    }
    let mut tried = Vec::new();
    if let Ok(exe) = std::env::current_exe() {
        for dir in exe.ancestors().skip(1).take(2) {
            let p = dir.join("sdmd");
            if p.is_file() {
                return Ok(p);
            }
            tried.push(p);
        }
    }
    if let Some(paths) = std::env::var_os("PATH") {
        if let Some(p) = std::env::split_paths(&paths)
            .map(|d| d.join("sdmd"))
            .find(|p| p.is_file())
        {
            return Ok(p);
        }
        tried.push(PathBuf::from("$PATH/sdmd"));
    }
    Err(LaunchError::NotFound {
        tried: tried
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

/// A domain name no other process uses: `<tag><pid>x<counter>x<nanoseconds>` (the tag is cut
/// so that the name stays within the 32 characters a domain may have).
pub fn unique_domain(tag: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let tag: String = tag
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .take(8)
        .collect();
    format!(
        "{tag}{}x{}x{nanos:x}",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// Removes a domain's iceoryx2 files (`/dev/shm/sdm_<domain>_*` and the same names under
/// `/tmp/iceoryx2`). Only when no process of the domain runs any more: iceoryx2 leaves a
/// small management segment per domain behind even after a clean stop.
pub fn remove_domain_files(domain: &str) {
    let prefix = sdm_proto_prefix(domain);
    remove_matching(Path::new("/dev/shm"), &prefix);
    for sub in ["", "nodes", "services"] {
        remove_matching(&Path::new("/tmp/iceoryx2").join(sub), &prefix);
    }
}

/// The iceoryx2 prefix of a domain (the same as `sdm_proto::names::domain_prefix`, which
/// this module cannot use: it builds without the IPC crates).
fn sdm_proto_prefix(domain: &str) -> String {
    format!("sdm_{domain}_")
}

fn remove_matching(dir: &Path, prefix: &str) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(prefix) {
            let p = e.path();
            let _ = if p.is_dir() {
                std::fs::remove_dir_all(&p)
            } else {
                std::fs::remove_file(&p)
            };
        }
    }
}

/// Makes `cmd` (and every thread it starts) run on one CPU only.
pub fn pin_command(cmd: &mut Command, cpu: usize) {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: between fork and exec only async-signal-safe calls are made: sched_setaffinity
    // on a stack-allocated set.
    unsafe {
        cmd.pre_exec(move || {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            if libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Runs `cmd` with a file size limit (`RLIMIT_FSIZE`, `SIGXFSZ` ignored so that a write past
/// it fails with `EFBIG` instead of killing the process) and/or a umask.
pub fn limit_command(cmd: &mut Command, file_size: Option<u64>, umask: Option<u32>) {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: between fork and exec only async-signal-safe calls are made: signal,
    // setrlimit and umask with stack values.
    unsafe {
        cmd.pre_exec(move || {
            if let Some(bytes) = file_size {
                libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
                let limit = libc::rlimit {
                    rlim_cur: bytes,
                    rlim_max: bytes,
                };
                if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
            }
            if let Some(mask) = umask {
                libc::umask(mask as libc::mode_t);
            }
            Ok(())
        });
    }
}

/// How to start a daemon. Every option has a sensible default; see the module docs.
#[derive(Debug, Clone)]
#[must_use]
pub struct SdmdBuilder {
    binary: PathBuf,
    domain: Option<String>,
    data_dir: Option<PathBuf>,
    scratch_parent: Option<PathBuf>,
    config: Option<String>,
    args: Vec<String>,
    env: Vec<(String, String)>,
    cpu: Option<usize>,
    file_size_limit: Option<u64>,
    umask: Option<u32>,
    ready_timeout: Duration,
    stop_timeout: Duration,
}

impl SdmdBuilder {
    /// A daemon from this binary.
    pub fn new(binary: impl Into<PathBuf>) -> Self {
        Self {
            binary: binary.into(),
            domain: None,
            data_dir: None,
            scratch_parent: None,
            config: None,
            args: Vec::new(),
            env: vec![("RUST_LOG".into(), "info".into())],
            cpu: None,
            file_size_limit: None,
            umask: None,
            ready_timeout: Duration::from_secs(30),
            stop_timeout: Duration::from_secs(20),
        }
    }
    /// Serve this domain (default: a unique one, removed when the daemon is dropped).
    pub fn domain(mut self, domain: impl Into<String>) -> Self {
        self.domain = Some(domain.into());
        self
    }
    /// Keep the memories here (default: a temporary directory, removed when dropped).
    pub fn data_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.data_dir = Some(dir.into());
        self
    }
    /// Make the temporary directory (socket, log, default data) under this one.
    pub fn scratch_parent(mut self, dir: impl Into<PathBuf>) -> Self {
        self.scratch_parent = Some(dir.into());
        self
    }
    /// The daemon's configuration file, as TOML text (default: none, every setting default).
    pub fn config_toml(mut self, toml: impl Into<String>) -> Self {
        self.config = Some(toml.into());
        self
    }
    /// One more command-line argument.
    pub fn arg(mut self, arg: impl Into<String>) -> Self {
        self.args.push(arg.into());
        self
    }
    /// More command-line arguments.
    pub fn args<I: IntoIterator<Item = S>, S: Into<String>>(mut self, args: I) -> Self {
        self.args.extend(args.into_iter().map(Into::into));
        self
    }
    /// An environment variable for the daemon (`RUST_LOG` is `info` unless set here).
    pub fn env(mut self, key: impl Into<String>, value: impl Into<String>) -> Self {
        let key = key.into();
        self.env.retain(|(k, _)| *k != key);
        self.env.push((key, value.into()));
        self
    }
    /// Pin the daemon (every thread of it) to this CPU.
    pub fn cpu(mut self, cpu: usize) -> Self {
        self.cpu = Some(cpu);
        self
    }
    /// Limit every file the daemon writes to this many bytes (`RLIMIT_FSIZE`, with `SIGXFSZ`
    /// ignored): a write beyond it fails with `EFBIG`, as a full disk fails with `ENOSPC` —
    /// how tests make a memory's storage fail without root or a small file system.
    pub fn file_size_limit(mut self, bytes: u64) -> Self {
        self.file_size_limit = Some(bytes);
        self
    }
    /// Start the daemon with this umask (default: the caller's).
    pub fn umask(mut self, mask: u32) -> Self {
        self.umask = Some(mask);
        self
    }
    /// How long to wait for READY=1 (default 30 s).
    pub fn ready_timeout(mut self, timeout: Duration) -> Self {
        self.ready_timeout = timeout;
        self
    }

    /// Starts the daemon and waits until it is ready.
    pub fn spawn(self) -> Result<Sdmd, LaunchError> {
        let scratch = match &self.scratch_parent {
            Some(p) => tempfile::Builder::new().prefix("sdmd-").tempdir_in(p),
            None => tempfile::Builder::new().prefix("sdmd-").tempdir(),
        }
        .map_err(io("creating a temporary directory for the daemon"))?;
        let private_domain = self.domain.is_none();
        let domain = self.domain.clone().unwrap_or_else(|| unique_domain("sdmd"));
        let data_dir = self
            .data_dir
            .clone()
            .unwrap_or_else(|| scratch.path().join("data"));
        let socket_path = scratch.path().join("notify.sock");
        let socket = UnixDatagram::bind(&socket_path)
            .map_err(io(format!("binding {}", socket_path.display())))?;
        socket
            .set_read_timeout(Some(Duration::from_millis(50)))
            .map_err(io("setting the notify socket's timeout"))?;
        let log = scratch.path().join("sdmd.log");
        let log_file = std::fs::File::create(&log).map_err(io("creating the daemon's log"))?;
        let log_err = log_file
            .try_clone()
            .map_err(io("opening the daemon's log"))?;
        let mut cmd = Command::new(&self.binary);
        if let Some(config) = &self.config {
            let path = scratch.path().join("sdmd.toml");
            std::fs::write(&path, config).map_err(io("writing the daemon's configuration"))?;
            cmd.arg("--config").arg(path);
        }
        cmd.arg("--domain")
            .arg(&domain)
            .arg("--data-dir")
            .arg(&data_dir)
            .args(&self.args)
            .stdin(Stdio::null())
            .stdout(log_file)
            .stderr(log_err);
        // Only the settings given here: no configuration file or SDMD_* variable, no systemd
        // watchdog of the caller's environment.
        for (k, _) in std::env::vars_os() {
            if k.to_string_lossy().starts_with("SDMD_") {
                cmd.env_remove(k);
            }
        }
        cmd.env_remove("WATCHDOG_USEC").env_remove("WATCHDOG_PID");
        cmd.env("NOTIFY_SOCKET", &socket_path);
        for (k, v) in &self.env {
            cmd.env(k, v);
        }
        if let Some(cpu) = self.cpu {
            pin_command(&mut cmd, cpu);
        }
        if self.file_size_limit.is_some() || self.umask.is_some() {
            limit_command(&mut cmd, self.file_size_limit, self.umask);
        }
        let child = cmd
            .spawn()
            .map_err(io(format!("starting {}", self.binary.display())))?;
        let mut daemon = Sdmd {
            child: Some(child),
            domain,
            private_domain,
            data_dir,
            log,
            socket,
            notifications: Vec::new(),
            stop_timeout: self.stop_timeout,
            _scratch: scratch,
        };
        if daemon.wait_for("READY=1", self.ready_timeout) {
            return Ok(daemon);
        }
        let log = daemon.log();
        match daemon.child.as_mut().map(Child::try_wait) {
            Some(Ok(Some(status))) => {
                daemon.child = None;
                Err(LaunchError::Exited { status, log })
            }
            _ => {
                daemon.kill();
                Err(LaunchError::NotReady {
                    timeout: self.ready_timeout,
                    log,
                })
            }
        }
    }
}

/// A running `sdmd` child. Dropping it stops it (SIGTERM, then SIGKILL).
#[derive(Debug)]
pub struct Sdmd {
    child: Option<Child>,
    domain: String,
    private_domain: bool,
    data_dir: PathBuf,
    log: PathBuf,
    socket: UnixDatagram,
    notifications: Vec<String>,
    stop_timeout: Duration,
    _scratch: tempfile::TempDir,
}

impl Sdmd {
    /// The domain it serves.
    pub fn domain(&self) -> &str {
        &self.domain
    }

    /// Its process id (0 once it has exited).
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Its data directory.
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    /// What it logged so far.
    pub fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// Every systemd notification received so far (READY=1, STATUS=…, WATCHDOG=1, …).
    pub fn notifications(&self) -> &[String] {
        &self.notifications
    }

    /// Reads notifications until one contains `needle` or `timeout` passes (or the process
    /// exits). Returns whether one did.
    pub fn wait_for(&mut self, needle: &str, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        let mut buf = [0u8; 4096];
        loop {
            if self.notifications.iter().any(|n| n.contains(needle)) {
                return true;
            }
            if Instant::now() > deadline {
                return false;
            }
            if let Ok(n) = self.socket.recv(&mut buf) {
                self.notifications
                    .push(String::from_utf8_lossy(&buf[..n]).into_owned());
                continue;
            }
            if let Some(Ok(Some(_))) = self.child.as_mut().map(Child::try_wait) {
                return self.notifications.iter().any(|n| n.contains(needle));
            }
        }
    }

    /// Sends a signal (e.g. `libc::SIGHUP`).
    pub fn signal(&self, signal: i32) {
        if let Some(pid) = self
            .child
            .as_ref()
            .and_then(|c| libc::pid_t::try_from(c.id()).ok())
        {
            // SAFETY: kill(2) on the pid of a child we spawned and have not reaped yet.
            unsafe {
                libc::kill(pid, signal);
            }
        }
    }

    /// Waits up to `timeout` for the process to exit; `None` if it still runs.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let deadline = Instant::now() + timeout;
        let child = self.child.as_mut()?;
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                self.child = None;
                return Some(status);
            }
            if Instant::now() > deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGTERM and wait for the exit; SIGKILL if it does not stop in time. A daemon that
    /// stopped with a failure, or had to be killed, is an error.
    pub fn stop(&mut self) -> Result<ExitStatus, LaunchError> {
        if self.child.is_none() {
            return Err(LaunchError::Unclean {
                status: "not running".into(),
                log: self.log(),
            });
        }
        self.signal(libc::SIGTERM);
        match self.wait_exit(self.stop_timeout) {
            Some(status) if status.success() => Ok(status),
            Some(status) => Err(LaunchError::Unclean {
                status: status.to_string(),
                log: self.log(),
            }),
            None => {
                self.kill();
                Err(LaunchError::Unclean {
                    status: "killed after SIGTERM timed out".into(),
                    log: self.log(),
                })
            }
        }
    }

    /// SIGKILL and reap: a crash.
    pub fn kill(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

impl Drop for Sdmd {
    fn drop(&mut self) {
        if self.child.is_some() && self.stop().is_err() {
            self.kill();
        }
        if self.private_domain {
            remove_domain_files(&self.domain);
        }
    }
}

#[cfg(all(test, feature = "daemon"))]
mod tests {
    #[test]
    fn the_prefix_is_the_contracts() {
        for d in ["sdm", "lab-1", "t_x"] {
            assert_eq!(
                super::sdm_proto_prefix(d),
                sdm_proto::names::domain_prefix(d)
            );
        }
    }
}
