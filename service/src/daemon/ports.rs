//! The iceoryx2 ports of one request-response service and its wake events.

use std::collections::HashMap;
use std::time::Duration;

use iceoryx2::active_request::ActiveRequest;
use iceoryx2::identifiers::{UniqueClientId, UniquePublisherId};
use iceoryx2::node::Node;
use iceoryx2::port::event_id::EventId;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::{ListenerKey, Notifier};
use iceoryx2::port::server::Server;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{CallbackProgression, ipc};
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as StreamFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as RpcFactory;
use sdm_proto::prelude::*;

use super::inbox::RemoteRequest;

/// A server port for sdm requests.
pub(crate) type RpcServer = Server<ipc::Service, Request, (), Response, ()>;
/// One request received through a server port, answered through itself.
pub(crate) type LocalRequest = ActiveRequest<ipc::Service, Request, (), Response, ()>;

/// One request to answer: from a client of the service, or handed over by the Zenoh bridge.
#[derive(Debug)]
pub(crate) enum Incoming {
    Local(LocalRequest),
    Remote(Box<RemoteRequest>),
}

impl Incoming {
    pub(crate) fn payload(&self) -> &Request {
        match self {
            Self::Local(r) => r.payload(),
            Self::Remote(r) => &r.request,
        }
    }

    /// The client port that sent it; `None` for a remote request.
    pub(crate) fn origin(&self) -> Option<UniqueClientId> {
        match self {
            Self::Local(r) => Some(r.origin()),
            Self::Remote(_) => None,
        }
    }
}

/// Why a port could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    /// A service name could not be formed.
    #[error("invalid service name: {0}")]
    Name(#[from] NameError),
    /// iceoryx2 refused to create or open a service or port.
    #[error("{what}: {detail}")]
    Ipc {
        /// The service or port.
        what: String,
        /// iceoryx2's error.
        detail: String,
    },
}

pub(crate) fn ipc_error(what: impl Into<String>, e: impl std::fmt::Debug) -> PortError {
    PortError::Ipc {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

/// A request-response service with its two wake events: `rpc_wake` (clients → daemon) and
/// `reply_wake` (daemon → the one client whose response is ready).
#[derive(Debug)]
pub(crate) struct RpcPorts {
    pub(crate) factory: RpcFactory<ipc::Service, Request, (), Response, ()>,
    pub(crate) server: RpcServer,
    pub(crate) reply: Notifier<ipc::Service>,
    /// Listener ids of clients → their key, so that a response wakes only its client.
    reply_keys: HashMap<u128, ListenerKey>,
    /// The reply service's listener limit, which bounds `reply_keys`.
    max_listeners: usize,
}

impl RpcPorts {
    /// Creates the server and the reply notifier for `limits`; returns the `rpc_wake`
    /// listener separately, because the main loop's WaitSet borrows it.
    ///
    /// The wake services come first: a client that sees the server finds them (a client
    /// never creates a service, it requires none of the limits).
    pub(crate) fn create(
        node: &Node<ipc::Service>,
        services: &RpcServices,
        limits: qos::Limits,
    ) -> Result<(Self, Listener<ipc::Service>), PortError> {
        let wake = at_limits(
            services.rpc_wake.as_str(),
            || {
                qos::wake_with(node.service_builder(&services.rpc_wake).event(), limits)
                    .open_or_create()
            },
            || qos::wake(node.service_builder(&services.rpc_wake).event()).open(),
        )?;
        let listener = wake
            .listener_builder()
            .create()
            .map_err(|e| ipc_error(format!("listener of {}", services.rpc_wake.as_str()), e))?;
        let reply_service = at_limits(
            services.reply_wake.as_str(),
            || {
                qos::wake_with(node.service_builder(&services.reply_wake).event(), limits)
                    .open_or_create()
            },
            || qos::wake(node.service_builder(&services.reply_wake).event()).open(),
        )?;
        let reply = reply_service
            .notifier_builder()
            .default_event_id(EventId::new(wake_id::RESPONSE))
            .create()
            .map_err(|e| ipc_error(format!("notifier of {}", services.reply_wake.as_str()), e))?;
        let factory = at_limits(
            services.rpc.as_str(),
            || {
                qos::rpc_with(
                    node.service_builder(&services.rpc)
                        .request_response::<Request, Response>(),
                    limits,
                )
                .open_or_create()
            },
            || {
                qos::rpc(
                    node.service_builder(&services.rpc)
                        .request_response::<Request, Response>(),
                )
                .open()
            },
        )?;
        let server = factory
            .server_builder()
            .create()
            .map_err(|e| ipc_error(format!("server of {}", services.rpc.as_str()), e))?;
        Ok((
            Self {
                factory,
                server,
                reply,
                reply_keys: HashMap::new(),
                max_listeners: reply_service.static_config().max_listeners(),
            },
            listener,
        ))
    }

    /// Sends the one response of a request and wakes the client that asked, if it listens.
    /// A client that went away cannot be answered; that is logged, not an error.
    #[allow(
        clippy::needless_pass_by_value,
        reason = "answering consumes the request: dropping it ends its response stream"
    )]
    pub(crate) fn answer(&mut self, incoming: Incoming, response: &Response) {
        tracing::debug!(
            service = self.factory.name().as_str(),
            op = response.op,
            request_id = response.request_id,
            status = response.status,
            remote = matches!(incoming, Incoming::Remote(_)),
            "answered"
        );
        let incoming = match incoming {
            Incoming::Local(r) => r,
            Incoming::Remote(r) => return (r.answer)(response),
        };
        let listener = incoming.payload().reply_listener_id();
        if let Err(e) = incoming.send_copy(*response) {
            tracing::debug!(error = ?e, "a response could not be delivered (the client is gone)");
            return;
        }
        if listener != 0 {
            self.wake(listener);
        }
    }

    fn wake(&mut self, listener: u128) {
        if let Some(key) = self.reply_keys.get(&listener)
            && self.reply.notify_single_listener(key).is_ok()
        {
            return;
        }
        self.reply_keys.remove(&listener);
        let mut found = None;
        self.reply.for_each_listener(|monofier, details| {
            if details.listener_id.value() == listener {
                found = Some(monofier.listener_key());
                return CallbackProgression::Stop;
            }
            CallbackProgression::Continue
        });
        match found {
            Some(key) => {
                if let Err(e) = self.reply.notify_single_listener(&key) {
                    tracing::debug!(error = ?e, "a client could not be woken");
                }
                // Bounded: a client that churns listeners must not grow the map forever.
                if self.reply_keys.len() >= 4 * self.max_listeners {
                    self.reply_keys.clear();
                }
                self.reply_keys.insert(listener, key);
            }
            None => tracing::debug!(listener, "no reply listener with this id is connected"),
        }
    }

    /// Tells every client listening on `reply_wake` that the daemon is stopping
    /// ([`wake_id::SHUTDOWN`]).
    pub(crate) fn notify_shutdown(&self) {
        if let Err(e) = self
            .reply
            .notify_with_custom_event_id(EventId::new(wake_id::SHUTDOWN))
        {
            tracing::debug!(error = ?e, "notifying clients of the shutdown failed");
        }
    }

    /// Client ports connected to the service.
    pub(crate) fn clients(&self) -> u32 {
        u32::try_from(self.factory.dynamic_config().number_of_clients()).unwrap_or(u32::MAX)
    }
}

/// The stream of one memory: its subscriber and the factory for counting publishers.
#[derive(Debug)]
pub(crate) struct StreamPorts {
    pub(crate) factory: StreamFactory<ipc::Service, StreamSample, ()>,
    pub(crate) subscriber: Subscriber<ipc::Service, StreamSample, ()>,
}

impl StreamPorts {
    /// Creates the subscriber for `limits`; returns the `stream_wake` listener separately.
    pub(crate) fn create(
        node: &Node<ipc::Service>,
        services: &MemoryServices,
        limits: qos::Limits,
    ) -> Result<(Self, Listener<ipc::Service>), PortError> {
        let wake = at_limits(
            services.stream_wake.as_str(),
            || {
                qos::wake_with(node.service_builder(&services.stream_wake).event(), limits)
                    .open_or_create()
            },
            || qos::wake(node.service_builder(&services.stream_wake).event()).open(),
        )?;
        let listener = wake
            .listener_builder()
            .create()
            .map_err(|e| ipc_error(format!("listener of {}", services.stream_wake.as_str()), e))?;
        let factory = at_limits(
            services.stream.as_str(),
            || {
                qos::stream_with(
                    node.service_builder(&services.stream)
                        .publish_subscribe::<StreamSample>(),
                    limits,
                )
                .open_or_create()
            },
            || {
                qos::stream(
                    node.service_builder(&services.stream)
                        .publish_subscribe::<StreamSample>(),
                )
                .open()
            },
        )?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos::STREAM_BUFFER)
            .create()
            .map_err(|e| ipc_error(format!("subscriber of {}", services.stream.as_str()), e))?;
        Ok((
            Self {
                factory,
                subscriber,
            },
            listener,
        ))
    }

    /// Calls `f` with the id of every publisher connected to the stream.
    pub(crate) fn factory_publishers(
        &self,
        mut f: impl FnMut(UniquePublisherId) -> CallbackProgression,
    ) {
        self.factory
            .dynamic_config()
            .list_publishers(|details| f(details.publisher_id));
    }

    /// Publishers connected to the stream.
    pub(crate) fn publishers(&self) -> u32 {
        u32::try_from(self.factory.dynamic_config().number_of_publishers()).unwrap_or(u32::MAX)
    }
}

/// Opens or creates a service at the daemon's limits (`ours`). A service that outlived the
/// previous daemon, held open by its clients, keeps the limits it was created with: when
/// they are smaller than ours it is opened as it is (`as_is`, what a client requires) and
/// the log says so, rather than refusing to serve; it takes our limits once every client
/// has let go of it and the daemon restarts.
fn at_limits<T, E: std::fmt::Debug, F>(
    what: &str,
    ours: impl FnOnce() -> Result<T, E>,
    as_is: impl FnOnce() -> Result<T, F>,
) -> Result<T, PortError> {
    match ours() {
        Ok(t) => Ok(t),
        Err(first) => match as_is() {
            Ok(t) => {
                tracing::warn!(service = what, error = ?first, "the service exists with other limits than this daemon's (max_clients): it was created by an earlier daemon and is held open by running clients; it keeps its limits until they all disconnect");
                Ok(t)
            }
            Err(_) => Err(ipc_error(what, first)),
        },
    }
}

/// Empties a listener so that the WaitSet does not wake again for events already handled.
pub(crate) fn drain(listener: &Listener<ipc::Service>) {
    if let Err(e) = listener.try_wait(|_| {}) {
        tracing::debug!(error = ?e, "draining a wake listener failed");
    }
}

/// Sleeps until one of `listeners` has an event or `wait` has passed, to within
/// microseconds — for the short sleeps before a controller's next request. A WaitSet cannot:
/// iceoryx2 0.10 rounds its timeout up to whole milliseconds (`epoll_wait`).
pub(crate) fn wait_precisely(listeners: &[&Listener<ipc::Service>], wait: Duration) {
    use iceoryx2::prelude::FileDescriptorBased as _;
    let mut fds: Vec<libc::pollfd> = listeners
        .iter()
        .map(|l| libc::pollfd {
            // SAFETY: the descriptor belongs to the listener, which outlives this call; it is
            // neither stored nor closed here.
            fd: unsafe { l.file_descriptor().native_handle() },
            events: libc::POLLIN,
            revents: 0,
        })
        .collect();
    let ts = libc::timespec {
        tv_sec: libc::time_t::try_from(wait.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: libc::c_long::from(wait.subsec_nanos()),
    };
    let n = libc::nfds_t::try_from(fds.len()).unwrap_or(0);
    // SAFETY: `fds` holds `n` valid pollfds, `ts` is a valid timespec, no signal mask.
    let r = unsafe { libc::ppoll(fds.as_mut_ptr(), n, &raw const ts, std::ptr::null()) };
    if r < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() != std::io::ErrorKind::Interrupted {
            tracing::debug!(error = %e, "waiting on the wake listeners failed");
            std::thread::sleep(wait.min(Duration::from_micros(200)));
        }
    }
}
