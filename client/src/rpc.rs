//! One request-response connection: send, wake the daemon, wait for the one answer, and
//! resend across a daemon restart.

use std::time::{Duration, Instant};

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::port::client::Client as IpcClient;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::{
    FileDescriptorBased as _, FileName, SemanticString, SignalHandlingMode, ipc,
};
use iceoryx2::service::builder::event::EventOpenError;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::request_response::PortFactory;
use sdm_proto::prelude::*;

use crate::InterruptCheck;
use crate::error::{ConnectError, RequestError};
use crate::types::{Poll, StreamReport};

/// How often a waiting call asks its interrupt check: Ctrl-C in Python interrupts within a
/// fraction of the 100 ms a person notices.
pub(crate) const INTERRUPT_EVERY: Duration = Duration::from_millis(20);

/// Whether the interrupt check, asked at most every [`INTERRUPT_EVERY`], wants the wait
/// given up.
pub(crate) fn interrupted(check: &Option<InterruptCheck>, last: &mut Instant) -> bool {
    let Some(check) = check.as_ref() else {
        return false;
    };
    if last.elapsed() < INTERRUPT_EVERY {
        return false;
    }
    *last = Instant::now();
    check()
}

/// A node in the domain's iceoryx2 prefix. Signal handling stays with the application.
pub(crate) fn node(domain: &str) -> Result<Node<ipc::Service>, ConnectError> {
    if !names::valid_domain(domain) {
        return Err(ConnectError::InvalidName {
            name: domain.to_owned(),
            reason: "a domain is 1 to 32 of A-Z a-z 0-9 _ -".into(),
        });
    }
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(names::domain_prefix(domain).as_bytes())
        .map_err(|e| ConnectError::Ipc(format!("domain {domain}: {e:?}")))?;
    NodeBuilder::new()
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            permission_problem(domain)
                .unwrap_or_else(|| ConnectError::Ipc(format!("creating a node: {e:?}")))
        })
}

/// When iceoryx2 fails, the usual reason on a deployment is that the daemon runs as another
/// user: its shared memory is private to that user (iceoryx2 0.10 creates it 0600). Looks at
/// the domain's files in /dev/shm for one this process may not open.
pub(crate) fn permission_problem(domain: &str) -> Option<ConnectError> {
    use std::os::unix::fs::MetadataExt;
    // SAFETY: geteuid has no preconditions and cannot fail.
    let me = unsafe { libc::geteuid() };
    if me == 0 {
        return None;
    }
    let prefix = names::domain_prefix(domain);
    let entries = std::fs::read_dir("/dev/shm").ok()?;
    for e in entries.flatten() {
        if !e.file_name().to_string_lossy().starts_with(&prefix) {
            continue;
        }
        if let Ok(meta) = e.metadata()
            && meta.uid() != me
        {
            return Some(ConnectError::PermissionDenied {
                domain: domain.to_owned(),
                owner_uid: meta.uid(),
                uid: me,
            });
        }
    }
    None
}

/// A random, nonzero stream id (the daemon tells streams apart by it).
pub(crate) fn random_stream_id() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    // RandomState is seeded from the OS per process; mix in the time and pid so that two
    // streams of one process differ too.
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u128(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos()),
    );
    h.write_u32(std::process::id());
    h.finish().max(1)
}

pub(crate) struct RpcClient {
    factory: PortFactory<ipc::Service, Request, (), Response, ()>,
    client: IpcClient<ipc::Service, Request, (), Response, ()>,
    wake: Notifier<ipc::Service>,
    reply: Listener<ipc::Service>,
    poll: Poll,
    next_id: u64,
    /// Blocking calls in a row whose answer did not come while spinning.
    slow_streak: u32,
    /// Recent round trips (exponentially weighted): how long spinning is worth it.
    recent_rtt: Duration,
    interrupt: Option<InterruptCheck>,
    /// The last call got its answer (the daemon was there a moment ago).
    answered_last: bool,
}

/// How often a blocked wait looks at the connection even without a wake-up (a restarted
/// daemon does not know our listener until our request reaches it).
const RECHECK: Duration = Duration::from_millis(20);
/// How long a blocking call busy-polls for its answer before it sleeps on the reply event,
/// at least; twice the recent round trip when that is longer, up to 100 µs (an
/// answer that comes after 35 µs should not pay for a 50 µs wake-up).
pub const SPIN_FIRST: Duration = Duration::from_micros(30);
/// The longest a blocking call busy-polls.
const SPIN_MAX: Duration = Duration::from_micros(100);
/// After this many answers in a row that did not come within [`SPIN_FIRST`], a blocking
/// call sleeps at once: a daemon that is busy with other clients answers in hundreds of
/// microseconds, and sixteen clients spinning on two cores would take the CPU it needs.
const SLOW_STREAK: u32 = 3;
/// Every so many calls, a client that stopped spinning tries again (the load may be gone).
const SPIN_PROBE_EVERY: u64 = 16;
/// A waiting call looks at its connection, the clock and its interrupt check once per this
/// many looks for the answer: each of them costs more than a look, and an answer usually
/// comes within a few (a look is tens of nanoseconds, so the timeout still holds to within
/// microseconds).
const LOOKS_PER_CHECK: u32 = 16;

/// A wake service that could not be opened: gone with its daemon, or unusable.
fn wake_error(service: &str, e: &EventOpenError) -> ConnectError {
    match e {
        EventOpenError::DoesNotExist => ConnectError::DaemonNotRunning,
        e => ConnectError::Ipc(format!("{service}: {e:?}")),
    }
}

impl RpcClient {
    pub(crate) fn open(
        node: &Node<ipc::Service>,
        services: &RpcServices,
        poll: Poll,
    ) -> Result<Self, ConnectError> {
        let ipc = |what: &str, e: &dyn std::fmt::Debug| ConnectError::Ipc(format!("{what}: {e:?}"));
        let factory = qos::rpc(
            node.service_builder(&services.rpc)
                .request_response::<Request, Response>(),
        )
        .open()
        .map_err(|e| match format!("{e:?}") {
            s if s.contains("DoesNotExist") => ConnectError::DaemonNotRunning,
            s if s.contains("IncompatibleTypes") || s.contains("IncompatibleRequestOrResponseType") => {
                ConnectError::Ipc(format!(
                    "{}: the daemon speaks another contract version (the message types differ: {s})",
                    services.rpc.as_str()
                ))
            }
            s => ConnectError::Ipc(format!("{}: {s}", services.rpc.as_str())),
        })?;
        // The service outlives its daemon while any client holds it open: without a server
        // port no daemon serves it (a paused daemon keeps its port: that one times out).
        // Creating this process's node has already removed the ports of dead processes.
        if factory.dynamic_config().number_of_servers() == 0 {
            return Err(ConnectError::DaemonNotRunning);
        }
        let client = factory
            .client_builder()
            .create()
            .map_err(|e| match format!("{e:?}") {
                s if s.contains("ExceedsMaxSupportedClients") => {
                    ConnectError::Request(RequestError::Refused {
                        code: ErrorCode::LimitReached,
                        message: format!(
                            "{} admits {} clients and all are connected; raise the daemon's limit: sdmd --max-clients N (SDMD_MAX_CLIENTS, or max_clients in sdmd.toml; up to {})",
                            services.rpc.as_str(),
                            factory.static_config().max_clients(),
                            qos::MAX_CLIENTS
                        ),
                    })
                }
                s => ConnectError::Ipc(format!("client port: {s}")),
            })?;
        // The daemon creates the wake services before its server port: with a server seen
        // above they exist, unless the daemon stopped since.
        let wake = qos::wake(node.service_builder(&services.rpc_wake).event())
            .open()
            .map_err(|e| wake_error(services.rpc_wake.as_str(), &e))?
            .notifier_builder()
            .default_event_id(EventId::new(wake_id::REQUEST))
            .create()
            .map_err(|e| ipc("request notifier", &e))?;
        let reply = qos::wake(node.service_builder(&services.reply_wake).event())
            .open()
            .map_err(|e| wake_error(services.reply_wake.as_str(), &e))?
            .listener_builder()
            .create()
            .map_err(|e| ipc("reply listener", &e))?;
        Ok(Self {
            factory,
            client,
            wake,
            reply,
            poll,
            next_id: 1,
            slow_streak: 0,
            recent_rtt: Duration::ZERO,
            interrupt: None,
            answered_last: false,
        })
    }

    /// Sleeps until the daemon wakes us or `wait` has passed, to within microseconds.
    ///
    /// Not `Listener::timed_wait`: iceoryx2 0.10 implements it with a socket receive
    /// timeout (`SO_RCVTIMEO`), which the kernel counts in scheduler ticks — a 1 ms wait
    /// took 7–11 ms here. `ppoll(2)` on the listener's descriptor uses a high-resolution
    /// timer.
    fn wait_for_wake(&self, wait: Duration) {
        // SAFETY: the descriptor belongs to `self.reply`, which outlives this call; it is
        // neither stored nor closed here.
        let fd = unsafe { self.reply.file_descriptor().native_handle() };
        let mut pfd = libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: libc::time_t::try_from(wait.as_secs()).unwrap_or(libc::time_t::MAX),
            tv_nsec: libc::c_long::from(wait.subsec_nanos()),
        };
        // SAFETY: one valid pollfd, a valid timespec, and no signal mask to install.
        let ready = unsafe { libc::ppoll(&raw mut pfd, 1, &raw const ts, std::ptr::null()) };
        if ready > 0 {
            // Consume the wake-ups, so that the next wait sleeps until a new one.
            if let Err(e) = self.reply.try_wait(|_| {}) {
                tracing::debug!(error = ?e, "reading a wake-up failed");
            }
        } else if ready < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != std::io::ErrorKind::Interrupted {
                tracing::debug!(error = %e, "waiting for a wake-up failed");
                std::thread::sleep(wait.min(Duration::from_micros(200)));
            }
        }
    }

    fn servers(&self) -> usize {
        self.factory.dynamic_config().number_of_servers()
    }

    /// Sends `request` (its id is assigned here) and returns what `read` takes from the
    /// daemon's one answer, and the round trip. An error status becomes
    /// [`RequestError::Refused`].
    pub(crate) fn call<R>(
        &mut self,
        request: &mut Request,
        timeout: Duration,
        read: fn(&Response) -> R,
    ) -> Result<(R, Duration), RequestError> {
        request.request_id = self.next_id;
        self.next_id += 1;
        if self.poll == Poll::Blocking {
            request.set_reply_listener(self.reply.id().value());
        }
        // A barrier sets its own (shorter) wait for the daemon.
        if request.timeout_ms == 0 {
            request.set_timeout(timeout);
        }
        self.exchange(request, timeout, read)
    }

    fn exchange<R>(
        &mut self,
        request: &Request,
        timeout: Duration,
        read: fn(&Response) -> R,
    ) -> Result<(R, Duration), RequestError> {
        // One clock reading before and one after, on the path of an answer that comes at
        // once: each costs tens of nanoseconds of a round trip of about one microsecond.
        let started = Instant::now();
        let deadline = started + timeout;
        let mut resent = false;
        let mut asked = started;
        let mut sent = started;
        // The servers are counted (iceoryx2 scans their slots: 0.2-0.5 µs, a fifth of a
        // round trip) only when the last call found none or went unanswered, and on a
        // resend. While a daemon answers, a request sent after it went away shows as a
        // pending request without a server connection below, and is sent again from here.
        let mut count_servers = !self.answered_last;
        self.answered_last = false;
        'send: loop {
            while count_servers && self.servers() == 0 {
                let now = Instant::now();
                if now >= deadline {
                    return Err(RequestError::Timeout(timeout));
                }
                if interrupted(&self.interrupt, &mut asked) {
                    return Err(RequestError::Interrupted);
                }
                // Short naps, so that the timeout holds to within a fraction of a millisecond.
                std::thread::sleep((deadline - now).min(Duration::from_micros(500)));
            }
            let pending = match self.client.send_copy(*request) {
                Ok(p) => p,
                Err(e) => {
                    let s = format!("{e:?}");
                    if s.contains("ExceedsMaxActiveRequests") || s.contains("OutOfMemory") {
                        return Err(RequestError::Busy);
                    }
                    return Err(RequestError::Protocol(format!("sending the request: {s}")));
                }
            };
            if let Err(e) = self.wake.notify() {
                tracing::debug!(error = ?e, "waking the daemon failed");
            }
            let spin = self.slow_streak < SLOW_STREAK
                || request.request_id.is_multiple_of(SPIN_PROBE_EVERY);
            let spin_for = (2 * self.recent_rtt).clamp(SPIN_FIRST, SPIN_MAX);
            let mut slept = false;
            // Wake-ups of earlier answers are dropped just before the first sleep, not on
            // every call: reading the listener is a system call, and an answer that comes
            // while spinning needs none. (iceoryx2 sends one wake-up until it is read, so
            // they do not pile up.)
            let mut stale_dropped = false;
            let mut looks: u32 = 0;
            loop {
                match pending.receive() {
                    Ok(Some(response)) => {
                        let rtt = started.elapsed();
                        self.recent_rtt = (self.recent_rtt * 7 + rtt) / 8;
                        if !slept {
                            self.slow_streak = 0;
                        } else if spin {
                            self.slow_streak = self.slow_streak.saturating_add(1);
                        }
                        // Read where it lies: a prediction is 456 of the answer's 2616 bytes,
                        // and each cache line not read is one the daemon's core keeps.
                        let answer = response.payload();
                        self.answered_last = true;
                        return check_status(answer).map(|()| (read(answer), rtt));
                    }
                    Ok(None) => {}
                    Err(e) => return Err(RequestError::Protocol(format!("receiving: {e:?}"))),
                }
                looks = looks.wrapping_add(1);
                if !looks.is_multiple_of(LOOKS_PER_CHECK) {
                    std::hint::spin_loop();
                    continue;
                }
                if !pending.is_connected() || pending.number_of_server_connections() == 0 {
                    // The daemon lets go of a request just after answering it: an answer that
                    // came since the look above is in the queue, and sending the request
                    // again would have it served twice (a write answered as its own repeat).
                    if pending.has_response() {
                        continue;
                    }
                    // The daemon went away with our request: send it again to its successor.
                    if !resent {
                        tracing::info!(
                            "the daemon went away; resending the request to its successor"
                        );
                    }
                    resent = true;
                    count_servers = true;
                    sent = Instant::now();
                    continue 'send;
                }
                let now = Instant::now();
                if now >= deadline {
                    return Err(RequestError::Timeout(timeout));
                }
                if interrupted(&self.interrupt, &mut asked) {
                    return Err(RequestError::Interrupted);
                }
                match self.poll {
                    // A fast answer comes within microseconds: look for it a little before
                    // paying for a sleep and a wake-up.
                    Poll::Blocking if spin && now.duration_since(sent) < spin_for => {
                        std::hint::spin_loop();
                    }
                    Poll::Blocking if !stale_dropped => {
                        // Looked at again before sleeping: this may have taken the wake-up
                        // of this very answer.
                        stale_dropped = true;
                        let _ = self.reply.try_wait(|_| {});
                    }
                    Poll::Blocking => {
                        slept = true;
                        self.wait_for_wake((deadline - now).min(RECHECK));
                    }
                    Poll::Spin => std::hint::spin_loop(),
                }
            }
        }
    }
}

/// The daemon's answer's status as a result: an error status becomes the matching
/// [`RequestError`]. The same over shared memory and over Zenoh.
pub(crate) fn check_status(response: &Response) -> Result<(), RequestError> {
    if response.version != CONTRACT_VERSION {
        return Err(RequestError::VersionMismatch {
            ours: CONTRACT_VERSION,
            theirs: response.version,
        });
    }
    match response.status_code() {
        Ok(ErrorCode::Ok) => Ok(()),
        Ok(ErrorCode::VersionMismatch) => Err(RequestError::VersionMismatch {
            ours: CONTRACT_VERSION,
            theirs: response.version,
        }),
        Ok(ErrorCode::ShuttingDown) => Err(RequestError::ShuttingDown(
            response.message_str().into_owned(),
        )),
        Ok(code @ (ErrorCode::StreamGap | ErrorCode::SamplesRefused | ErrorCode::ResendNeeded)) => {
            Err(RequestError::Stream {
                code,
                report: StreamReport::from_wire(
                    &response.report,
                    response.message_str().into_owned(),
                ),
            })
        }
        Ok(code) => Err(RequestError::Refused {
            code,
            message: response.message_str().into_owned(),
        }),
        Err(e) => Err(RequestError::Protocol(format!("unknown status: {e}"))),
    }
}

/// One request-response connection, over shared memory or over Zenoh.
// One per connection, made once and never moved on a call's path: boxing the shared-memory
// client would only add an indirection to the fast transport.
#[allow(clippy::large_enum_variant)]
pub(crate) enum Rpc {
    Shm(RpcClient),
    #[cfg(feature = "zenoh")]
    Zenoh(crate::remote::RemoteRpc),
}

impl Rpc {
    /// Sends `request` (its id is assigned here) and returns the daemon's one answer. An
    /// error status becomes [`RequestError::Refused`] and its kin.
    pub(crate) fn call(
        &mut self,
        mut request: Request,
        timeout: Duration,
    ) -> Result<Response, RequestError> {
        self.call_with(&mut request, timeout, |r| *r)
            .map(|(r, _)| r)
    }

    /// [`Rpc::call`], returning only what `read` takes from the answer (read in place), and
    /// the round trip.
    pub(crate) fn call_with<R>(
        &mut self,
        request: &mut Request,
        timeout: Duration,
        read: fn(&Response) -> R,
    ) -> Result<(R, Duration), RequestError> {
        match self {
            Rpc::Shm(c) => c.call(request, timeout, read),
            #[cfg(feature = "zenoh")]
            Rpc::Zenoh(c) => {
                let started = Instant::now();
                let response = c.exchange(*request, timeout)?;
                check_status(&response).map(|()| (read(&response), started.elapsed()))
            }
        }
    }

    /// Installs (or removes) the check a waiting call asks every [`INTERRUPT_EVERY`].
    pub(crate) fn set_interrupt_check(&mut self, check: Option<InterruptCheck>) {
        match self {
            Rpc::Shm(c) => c.interrupt = check,
            #[cfg(feature = "zenoh")]
            Rpc::Zenoh(c) => c.interrupt = check,
        }
    }
}
