//! The daemon-wide control service: hello, status, list and create memories.

use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::prelude::ipc;
use sdm_proto::prelude::*;

use crate::DEFAULT_TIMEOUT;
use crate::error::{ConnectError, RequestError};
use crate::rpc::{Rpc, RpcClient, node};
use crate::types::{DaemonInfo, MemorySettings, MemoryState, Poll, Stats};

/// A connection to a daemon's control service, for operators and tools.
///
/// ```
/// match sdm_client::Control::connect("docs") {
///     Ok(mut control) => {
///         for name in control.list()? {
///             println!("{name}");
///         }
///     }
///     Err(e) => println!("{e}"),
/// }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Control {
    link: Link,
    rpc: Rpc,
    timeout: Duration,
}

// SAFETY: as for `Client` (lib.rs): the node and every port made from it stay inside this
// value, which is `!Sync`; moving it moves every `Rc` of the node together.
unsafe impl Send for Control {}

/// How a [`Control`] and its clients reach the daemon.
pub(crate) enum Link {
    /// Shared memory on this host.
    Shm(Node<ipc::Service>),
    /// A Zenoh session to the daemon's endpoints.
    #[cfg(feature = "zenoh")]
    Zenoh(crate::remote::Remote),
}

impl std::fmt::Debug for Control {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Control")
            .field("timeout", &self.timeout)
            .finish_non_exhaustive()
    }
}

impl Control {
    /// Connects to the daemon of `domain` with the default timeout and checks the contract
    /// version.
    pub fn connect(domain: &str) -> Result<Self, ConnectError> {
        Self::connect_with(domain, DEFAULT_TIMEOUT, Poll::Blocking)
    }

    /// Connects with an explicit timeout and wait strategy.
    pub fn connect_with(domain: &str, timeout: Duration, poll: Poll) -> Result<Self, ConnectError> {
        let mut c = Self::with_node(node(domain)?, domain, timeout, poll)?;
        c.hello(None, Instant::now())?;
        Ok(c)
    }

    pub(crate) fn with_node(
        node: Node<ipc::Service>,
        domain: &str,
        timeout: Duration,
        poll: Poll,
    ) -> Result<Self, ConnectError> {
        let services = RpcServices::control().map_err(|e| ConnectError::Ipc(e.to_string()))?;
        let rpc = RpcClient::open(&node, &services, poll).map_err(|e| match e {
            ConnectError::DaemonNotRunning => ConnectError::NoDaemon {
                domain: domain.to_owned(),
            },
            ConnectError::Ipc(detail) => {
                crate::rpc::permission_problem(domain).unwrap_or(ConnectError::Ipc(detail))
            }
            e => e,
        })?;
        Ok(Self {
            link: Link::Shm(node),
            rpc: Rpc::Shm(rpc),
            timeout,
        })
    }

    /// Connects to the daemon of `domain` over Zenoh at `endpoint` (e.g.
    /// `tcp/192.0.2.7:7447`, its `--zenoh-listen`) and checks the contract version. Behaves
    /// as over shared memory; no daemon answering within `timeout` is
    /// [`ConnectError::NoDaemon`].
    #[cfg(feature = "zenoh")]
    pub fn connect_zenoh(
        endpoint: &str,
        domain: &str,
        timeout: Duration,
    ) -> Result<Self, ConnectError> {
        let start = Instant::now();
        let mut c = Self::with_zenoh(&[endpoint.to_owned()], domain, timeout)?;
        c.hello(None, start)?;
        Ok(c)
    }

    #[cfg(feature = "zenoh")]
    pub(crate) fn with_zenoh(
        endpoints: &[String],
        domain: &str,
        timeout: Duration,
    ) -> Result<Self, ConnectError> {
        if !names::valid_domain(domain) {
            return Err(ConnectError::InvalidName {
                name: domain.to_owned(),
                reason: "a domain is 1 to 32 of A-Z a-z 0-9 _ -".into(),
            });
        }
        let remote = crate::remote::Remote::open(endpoints, domain, timeout)?;
        Ok(Self {
            rpc: Rpc::Zenoh(remote.control()),
            link: Link::Zenoh(remote),
            timeout,
        })
    }

    /// Sets how long each call waits for its answer from now on.
    pub fn set_timeout(&mut self, timeout: Duration) {
        self.timeout = timeout;
    }

    /// Installs a check that a waiting call asks every few milliseconds; when it returns
    /// `true` the call gives up with [`RequestError::Interrupted`]. `None` removes it.
    pub fn set_interrupt_check(&mut self, check: Option<crate::InterruptCheck>) {
        self.rpc.set_interrupt_check(check);
    }

    /// A link of its own for a memory's client: over shared memory a new node, so that the
    /// client's ports share no state with this connection's (the client hands this
    /// connection out as `&mut`, and it may be moved away from them); over Zenoh the same
    /// session.
    pub(crate) fn link_for_client(&self, domain: &str) -> Result<Link, ConnectError> {
        match &self.link {
            Link::Shm(_) => Ok(Link::Shm(crate::rpc::node(domain)?)),
            #[cfg(feature = "zenoh")]
            Link::Zenoh(r) => Ok(Link::Zenoh(r.clone())),
        }
    }

    /// Checks the contract version and, if `memory` is given, that the daemon serves it,
    /// within the timeout counted from `start` (when connecting began: opening a Zenoh
    /// session takes part of it).
    pub(crate) fn hello(
        &mut self,
        memory: Option<&str>,
        start: Instant,
    ) -> Result<(DaemonInfo, MemorySettings), ConnectError> {
        let mut request = Request::hello(0);
        if let Some(m) = memory {
            request =
                request.with_memory(WireName::new(m).map_err(|e| ConnectError::InvalidName {
                    name: m.to_owned(),
                    reason: e.to_string(),
                })?);
        }
        // At least a millisecond: a call with no time left would not even be sent.
        let left = self
            .timeout
            .saturating_sub(start.elapsed())
            .max(Duration::from_millis(1));
        match self.rpc.call(request, left) {
            Ok(r) => Ok((
                DaemonInfo::from_wire(&r.info),
                MemorySettings::from_wire(&r.stats.spec),
            )),
            Err(RequestError::Refused {
                code: ErrorCode::UnknownMemory,
                ..
            }) => Err(ConnectError::UnknownMemory {
                memory: memory.unwrap_or_default().to_owned(),
            }),
            Err(RequestError::VersionMismatch { ours, theirs }) => {
                Err(ConnectError::VersionMismatch { ours, theirs })
            }
            // Over shared memory a missing daemon is seen before any request; over Zenoh it
            // is the handshake that nobody answers.
            #[cfg(feature = "zenoh")]
            Err(RequestError::Timeout(_)) if matches!(self.link, Link::Zenoh(_)) => {
                Err(ConnectError::NoDaemon {
                    domain: self.domain_name(),
                })
            }
            Err(e) => Err(ConnectError::Request(e)),
        }
    }

    #[cfg(feature = "zenoh")]
    fn domain_name(&self) -> String {
        match &self.link {
            Link::Zenoh(r) => r.domain().to_owned(),
            Link::Shm(_) => String::new(),
        }
    }

    /// The daemon's version, process id, uptime and counters.
    pub fn status(&mut self) -> Result<DaemonInfo, RequestError> {
        let r = self.rpc.call(Request::status(0), self.timeout)?;
        Ok(DaemonInfo::from_wire(&r.info))
    }

    /// One memory's statistics, asked of the control service (a replica's lag, say, without
    /// connecting to the memory).
    pub fn memory_stats(&mut self, name: &str) -> Result<Stats, RequestError> {
        let wire = WireName::new(name)
            .map_err(|e| RequestError::InvalidInput(format!("memory name {name:?}: {e}")))?;
        let r = self
            .rpc
            .call(Request::hello(0).with_memory(wire), self.timeout)?;
        Ok(Stats::from_wire(&r.stats))
    }

    /// The names of the memories the daemon serves.
    pub fn list(&mut self) -> Result<Vec<String>, RequestError> {
        let r = self.rpc.call(Request::list_memories(0), self.timeout)?;
        Ok(r.names()
            .iter()
            .filter_map(|n| n.as_str().ok().map(str::to_owned))
            .collect())
    }

    /// The memories the daemon serves, each with its state (serving, or failed).
    pub fn memories(&mut self) -> Result<Vec<(String, Option<MemoryState>)>, RequestError> {
        let r = self.rpc.call(Request::list_memories(0), self.timeout)?;
        Ok(r.names()
            .iter()
            .zip(r.states)
            .filter_map(|(n, st)| {
                n.as_str()
                    .ok()
                    .map(|n| (n.to_owned(), MemoryState::try_from(st).ok()))
            })
            .collect())
    }

    /// Stops serving a memory and deletes its data (snapshots and log) for good.
    pub fn drop_memory(&mut self, name: &str) -> Result<(), RequestError> {
        let wire = WireName::new(name)
            .map_err(|e| RequestError::InvalidInput(format!("memory name {name:?}: {e}")))?;
        self.rpc
            .call(Request::drop_memory(0, wire), self.timeout)
            .map(drop)
    }

    /// Creates a memory; unset settings take the daemon's defaults.
    pub fn create(&mut self, name: &str, settings: &MemorySettings) -> Result<Stats, RequestError> {
        let wire = WireName::new(name)
            .map_err(|e| RequestError::InvalidInput(format!("memory name {name:?}: {e}")))?;
        // The wire has a range per joint of the memory: more would be dropped unseen.
        let joints = settings
            .joints
            .map_or(sdm_proto::DEFAULT_JOINT_COUNT as usize, |n| n as usize);
        if settings.per_joint.len() > joints {
            return Err(RequestError::InvalidInput(format!(
                "per_joint gives {} ranges for a memory of {joints} joints",
                settings.per_joint.len()
            )));
        }
        let r = self.rpc.call(
            Request::create_memory(0, wire, settings.to_wire()),
            self.timeout,
        )?;
        Ok(Stats::from_wire(&r.stats))
    }
}
