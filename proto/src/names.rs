//! iceoryx2 service names.
//!
//! Per memory `<m>` (a valid memory name, see [`validate_name`]):
//!
//! | service | pattern | payload | who sends → who receives |
//! |---|---|---|---|
//! | `sdm/<m>/stream` | publish-subscribe | [`StreamSample`](crate::StreamSample) | controllers (publishers) → daemon (subscriber) |
//! | `sdm/<m>/stream_wake` | event | — | publishers notify after each sample → daemon listens |
//! | `sdm/<m>/rpc` | request-response | [`Request`](crate::Request) / [`Response`](crate::Response) | clients → daemon (the one server) |
//! | `sdm/<m>/rpc_wake` | event | — | clients notify after sending a request → daemon listens |
//! | `sdm/<m>/reply_wake` | event | — | daemon notifies the requesting client's listener → client listens |
//!
//! Daemon-wide: [`CONTROL`] (request-response, same payloads) with [`CONTROL_RPC_WAKE`] and
//! [`CONTROL_REPLY_WAKE`]. The control names have two path components and every memory name
//! has three, so no memory name (not even `control`) can collide with them.
//!
//! The iceoryx2 prefix (`Config::global.prefix`, the "domain") separates deployments; the
//! names are the same in every domain.

use iceoryx2::prelude::ServiceName;

pub use crate::name::validate_name;
use crate::name::{NameError, WireName};

/// Common prefix of every sdm service.
pub const ROOT: &str = "sdm";

/// The daemon-wide control service (request-response: [`Request`](crate::Request) /
/// [`Response`](crate::Response)).
pub const CONTROL: &str = "sdm/control";

/// Event: a client → the daemon, "a request is waiting on [`CONTROL`]".
pub const CONTROL_RPC_WAKE: &str = "sdm/control.rpc_wake";

/// Event: the daemon → a client's listener, "your response on [`CONTROL`] is waiting".
pub const CONTROL_REPLY_WAKE: &str = "sdm/control.reply_wake";

/// The iceoryx2 `global.prefix` of a domain: every process of one deployment uses the same
/// one, and processes of different domains never see each other's services.
pub fn domain_prefix(domain: &str) -> String {
    format!("{ROOT}_{domain}_")
}

/// Whether a domain name is usable: 1 to 32 of `A-Z a-z 0-9 _ -`.
pub fn valid_domain(domain: &str) -> bool {
    (1..=32).contains(&domain.len())
        && domain
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// Why a Zenoh endpoint string cannot be used (see [`check_endpoint`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EndpointError {
    /// The endpoint as given.
    pub endpoint: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl std::fmt::Display for EndpointError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "unusable endpoint {:?}: {} (expected e.g. tcp/192.0.2.7:7447)",
            self.endpoint, self.reason
        )
    }
}

impl std::error::Error for EndpointError {}

/// Checks a Zenoh endpoint (`<protocol>/<address>[?<metadata>][#<config>]`) before any
/// session is opened, so that a typo is a usage error with one line of text rather than a
/// failure deep inside Zenoh. For the IP protocols (`tcp`, `udp`, `tls`, `quic`, `ws`) the
/// address must be `host:port` with a port in 1..=65535 (an IPv6 host in brackets).
pub fn check_endpoint(endpoint: &str) -> Result<(), EndpointError> {
    let bad = |reason| {
        Err(EndpointError {
            endpoint: endpoint.to_owned(),
            reason,
        })
    };
    if endpoint
        .chars()
        .any(|c| c.is_control() || c == '"' || c == '\\' || c == ' ')
    {
        return bad("it holds a space, a quote, a backslash or a control character");
    }
    let Some((protocol, rest)) = endpoint.split_once('/') else {
        return bad("no protocol/ prefix");
    };
    if protocol.is_empty()
        || !protocol
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-')
    {
        return bad("the protocol must be letters, digits and dashes, e.g. tcp");
    }
    let address = rest.split(['?', '#']).next().unwrap_or("");
    if address.is_empty() {
        return bad("no address after the protocol");
    }
    if matches!(protocol, "tcp" | "udp" | "tls" | "quic" | "ws") {
        let Some((host, port)) = address.rsplit_once(':') else {
            return bad("no :port after the host");
        };
        let host_ok = if let Some(inner) = host.strip_prefix('[') {
            inner.strip_suffix(']').is_some_and(|h| !h.is_empty())
        } else {
            !host.is_empty() && !host.contains(':')
        };
        if !host_ok {
            return bad("no host before the port (an IPv6 address goes in brackets)");
        }
        if !matches!(port.parse::<u16>(), Ok(p) if p > 0) {
            return bad("the port must be a number in 1..=65535");
        }
    }
    Ok(())
}

/// Zenoh key expression of a domain's control operations between hosts (DESIGN.md §12):
/// `"sdm/<domain>/control"`, a queryable whose query payload is a [`Request`](crate::Request)
/// and whose one reply is its [`Response`](crate::Response), the same bytes as on
/// [`CONTROL`].
pub fn zenoh_control(domain: &str) -> String {
    format!("{ROOT}/{domain}/control")
}

/// Zenoh key expression of a memory's request-response operations: `"sdm/<domain>/<memory>/rpc"`
/// (the same bytes as on [`rpc`]).
pub fn zenoh_rpc(domain: &str, memory: &str) -> String {
    format!("{ROOT}/{domain}/{memory}/rpc")
}

/// Zenoh key expression of a memory's stream: `"sdm/<domain>/<memory>/stream"`, each put one
/// [`StreamSample`](crate::StreamSample) (the same bytes as on [`stream`]).
pub fn zenoh_stream(domain: &str, memory: &str) -> String {
    format!("{ROOT}/{domain}/{memory}/stream")
}

/// Zenoh key expression on which a leader publishes a memory's log records once they are
/// durable: `"sdm/<domain>/<memory>/log"`. Each put is a
/// [`ReplicaMessage`](crate::replication::ReplicaMessage): records framed as in the
/// write-ahead log, or a heartbeat naming the newest record.
pub fn zenoh_log(domain: &str, memory: &str) -> String {
    format!("{ROOT}/{domain}/{memory}/log")
}

/// Zenoh key expression of the queryable a follower asks for the records it missed:
/// `"sdm/<domain>/<memory>/catchup"` (see [`replication`](crate::replication)).
pub fn zenoh_catchup(domain: &str, memory: &str) -> String {
    format!("{ROOT}/{domain}/{memory}/catchup")
}

/// Zenoh liveliness token of a leader that serves `domain` and is not isolated:
/// `"sdm/<domain>/leaders/<id>"` (the id in hex; see
/// [`LeaderId`](crate::replication::LeaderId)). Two such tokens on one domain are two leaders.
pub fn zenoh_leader(domain: &str, leader_hex: &str) -> String {
    format!("{ROOT}/{domain}/leaders/{leader_hex}")
}

/// Zenoh key expression of one leader's control operations, answered by that leader alone:
/// `"sdm/<domain>/leaders/<id>/control"`. A follower asks its leader's list of memories
/// there, so that another daemon answering for the domain can never make it drop one.
pub fn zenoh_leader_control(domain: &str, leader_hex: &str) -> String {
    format!("{ROOT}/{domain}/leaders/{leader_hex}/control")
}

fn memory_service(memory: &str, kind: &str) -> String {
    format!("{ROOT}/{memory}/{kind}")
}

/// `"sdm/<memory>/stream"` (publish-subscribe of [`StreamSample`](crate::StreamSample)).
/// Not validated; use [`stream_service`] for a checked [`ServiceName`].
pub fn stream(memory: &str) -> String {
    memory_service(memory, "stream")
}

/// `"sdm/<memory>/stream_wake"` (event: publisher → daemon, "a sample is waiting").
pub fn stream_wake(memory: &str) -> String {
    memory_service(memory, "stream_wake")
}

/// `"sdm/<memory>/rpc"` (request-response of [`Request`](crate::Request) /
/// [`Response`](crate::Response)).
pub fn rpc(memory: &str) -> String {
    memory_service(memory, "rpc")
}

/// `"sdm/<memory>/rpc_wake"` (event: client → daemon, "a request is waiting").
pub fn rpc_wake(memory: &str) -> String {
    memory_service(memory, "rpc_wake")
}

/// `"sdm/<memory>/reply_wake"` (event: daemon → one client, "a response is waiting").
pub fn reply_wake(memory: &str) -> String {
    memory_service(memory, "reply_wake")
}

fn service_name(name: &str) -> Result<ServiceName, NameError> {
    ServiceName::new(name).map_err(NameError::ServiceName)
}

fn checked(memory: &str, f: fn(&str) -> String) -> Result<ServiceName, NameError> {
    validate_name(memory)?;
    service_name(&f(memory))
}

/// [`stream`] as a [`ServiceName`], after validating `memory`.
pub fn stream_service(memory: &str) -> Result<ServiceName, NameError> {
    checked(memory, stream)
}

/// [`stream_wake`] as a [`ServiceName`], after validating `memory`.
pub fn stream_wake_service(memory: &str) -> Result<ServiceName, NameError> {
    checked(memory, stream_wake)
}

/// [`rpc`] as a [`ServiceName`], after validating `memory`.
pub fn rpc_service(memory: &str) -> Result<ServiceName, NameError> {
    checked(memory, rpc)
}

/// [`rpc_wake`] as a [`ServiceName`], after validating `memory`.
pub fn rpc_wake_service(memory: &str) -> Result<ServiceName, NameError> {
    checked(memory, rpc_wake)
}

/// [`reply_wake`] as a [`ServiceName`], after validating `memory`.
pub fn reply_wake_service(memory: &str) -> Result<ServiceName, NameError> {
    checked(memory, reply_wake)
}

/// [`CONTROL`] as a [`ServiceName`].
pub fn control_service() -> Result<ServiceName, NameError> {
    service_name(CONTROL)
}

/// [`CONTROL_RPC_WAKE`] as a [`ServiceName`].
pub fn control_rpc_wake_service() -> Result<ServiceName, NameError> {
    service_name(CONTROL_RPC_WAKE)
}

/// [`CONTROL_REPLY_WAKE`] as a [`ServiceName`].
pub fn control_reply_wake_service() -> Result<ServiceName, NameError> {
    service_name(CONTROL_REPLY_WAKE)
}

/// The request-response service and its two wake events, for a memory or for control.
#[derive(Debug, Clone)]
pub struct RpcServices {
    /// Request-response of [`Request`](crate::Request) / [`Response`](crate::Response).
    pub rpc: ServiceName,
    /// Event: client → daemon.
    pub rpc_wake: ServiceName,
    /// Event: daemon → client.
    pub reply_wake: ServiceName,
}

impl RpcServices {
    /// The control services ([`CONTROL`], [`CONTROL_RPC_WAKE`], [`CONTROL_REPLY_WAKE`]).
    pub fn control() -> Result<Self, NameError> {
        Ok(Self {
            rpc: control_service()?,
            rpc_wake: control_rpc_wake_service()?,
            reply_wake: control_reply_wake_service()?,
        })
    }

    /// A memory's rpc services.
    pub fn memory(memory: &str) -> Result<Self, NameError> {
        Ok(Self {
            rpc: rpc_service(memory)?,
            rpc_wake: rpc_wake_service(memory)?,
            reply_wake: reply_wake_service(memory)?,
        })
    }
}

/// Every service of one memory, validated.
#[derive(Debug, Clone)]
pub struct MemoryServices {
    /// The memory's name.
    pub memory: WireName,
    /// `sdm/<memory>/stream`.
    pub stream: ServiceName,
    /// `sdm/<memory>/stream_wake`.
    pub stream_wake: ServiceName,
    /// `sdm/<memory>/rpc`, `rpc_wake`, `reply_wake`.
    pub rpc: RpcServices,
}

impl MemoryServices {
    /// Validates `memory` and builds all its service names.
    pub fn new(memory: &str) -> Result<Self, NameError> {
        Ok(Self {
            memory: WireName::new(memory)?,
            stream: stream_service(memory)?,
            stream_wake: stream_wake_service(memory)?,
            rpc: RpcServices::memory(memory)?,
        })
    }

    /// The same from a [`WireName`] (validated again, never panics).
    pub fn from_wire(memory: &WireName) -> Result<Self, NameError> {
        Self::new(memory.as_str()?)
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod endpoint_tests {
    use super::check_endpoint;

    #[test]
    fn endpoints_are_checked_before_a_session_opens() {
        for good in [
            "tcp/127.0.0.1:7447",
            "tcp/localhost:1",
            "udp/[::1]:7447",
            "tcp/192.0.2.7:7447?iface=eth0",
            "tls/example.org:7447#root_ca_certificate=/x",
            "unixsock-stream//tmp/zenoh.sock",
        ] {
            assert_eq!(check_endpoint(good), Ok(()), "{good}");
        }
        for bad in [
            "",
            "garbage",
            "tcp/",
            "tcp/127.0.0.1",
            "tcp/127.0.0.1:notaport",
            "tcp/127.0.0.1:0",
            "tcp/127.0.0.1:70000",
            "tcp/:7447",
            "tcp/::1:7447",
            "tcp/1.2.3:x",
            "tcp/a b:1",
            "t_p/a:1",
        ] {
            let e = check_endpoint(bad).unwrap_err();
            assert!(e.to_string().starts_with("unusable endpoint"), "{bad}: {e}");
            assert!(!e.to_string().contains('\n'), "one line");
        }
    }
}
