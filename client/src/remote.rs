//! The daemon over Zenoh (feature `zenoh`, DESIGN.md §12): the same requests, responses and
//! stream samples as over shared memory, as the payloads of Zenoh queries and puts on
//! `sdm/<domain>/…` (see `proto/LAYOUT.md`).
//!
//! The session is a Zenoh peer that listens nowhere, connects to the given endpoints and
//! does no multicast scouting: it reaches exactly the daemons it is told about.

use std::time::{Duration, Instant};

use sdm_proto::prelude::*;
use zenoh::Wait as _;
use zenoh::query::ConsolidationMode;

use crate::error::{ConnectError, RequestError, StreamError};

/// How long a call waits before it asks again when no daemon answered (none is connected
/// yet, or it is restarting).
const RETRY: Duration = Duration::from_millis(5);

/// A session connected to a daemon's endpoints, shared by a [`Control`](crate::Control) and
/// its [`Client`](crate::Client).
#[derive(Clone)]
pub(crate) struct Remote {
    session: zenoh::Session,
    domain: String,
}

impl Remote {
    /// Opens a session towards `endpoints`. `timeout` bounds what Zenoh waits for on its
    /// own: a link's handshake (a paused daemon accepts the TCP connection and never
    /// answers; Zenoh's 10 s default made connecting and closing take 10 s), though never
    /// below 250 ms, so that a client with a 1 ms timeout can still reconnect across a
    /// slow network; and, at open, the scouting delay (500 ms by default; a quarter of the
    /// timeout at most here).
    pub(crate) fn open(
        endpoints: &[String],
        domain: &str,
        timeout: Duration,
    ) -> Result<Self, ConnectError> {
        if endpoints.is_empty() {
            return Err(ConnectError::Zenoh(
                "no endpoint to connect to (e.g. tcp/192.0.2.7:7447)".into(),
            ));
        }
        for e in endpoints {
            sdm_proto::names::check_endpoint(e).map_err(ConnectError::InvalidEndpoint)?;
        }
        let quoted: Vec<String> = endpoints.iter().map(|e| format!("\"{e}\"")).collect();
        let mut config = zenoh::Config::default();
        for e in endpoints {
            e.parse::<zenoh::config::EndPoint>().map_err(|err| {
                ConnectError::Zenoh(format!(
                    "unusable endpoint {e:?} (e.g. tcp/192.0.2.7:7447): {}",
                    plain(&err.to_string())
                ))
            })?;
        }
        for (key, value) in [
            ("mode", "\"peer\"".to_owned()),
            ("listen/endpoints", "[]".to_owned()),
            ("connect/endpoints", format!("[{}]", quoted.join(","))),
            ("scouting/multicast/enabled", "false".to_owned()),
            // Find a restarted daemon again within a fraction of a second, not Zenoh's
            // default backoff of seconds.
            (
                "connect/retry",
                "{ period_init_ms: 50, period_max_ms: 500 }".to_owned(),
            ),
            (
                "transport/unicast/open_timeout",
                timeout.as_millis().clamp(250, 10_000).to_string(),
            ),
            (
                "scouting/delay",
                (timeout.as_millis() / 4).min(500).to_string(),
            ),
        ] {
            config.insert_json5(key, &value).map_err(|e| {
                ConnectError::Zenoh(format!("{key} = {value}: {}", plain(&e.to_string())))
            })?;
        }
        let session = zenoh::open(config).wait().map_err(|e| {
            ConnectError::Zenoh(format!("opening the session: {}", plain(&e.to_string())))
        })?;
        Ok(Self {
            session,
            domain: domain.to_owned(),
        })
    }

    pub(crate) fn domain(&self) -> &str {
        &self.domain
    }

    pub(crate) fn rpc(&self, key: String) -> RemoteRpc {
        RemoteRpc {
            session: self.session.clone(),
            key,
            next_id: 1,
            interrupt: None,
        }
    }

    pub(crate) fn control(&self) -> RemoteRpc {
        self.rpc(names::zenoh_control(&self.domain))
    }

    pub(crate) fn memory(&self, memory: &str) -> RemoteRpc {
        self.rpc(names::zenoh_rpc(&self.domain, memory))
    }

    /// The publisher of a memory's stream. Congestion control `Block`: a sample is never
    /// dropped by Zenoh under load; a slow daemon slows the publisher instead.
    pub(crate) fn stream(&self, memory: &str) -> Result<RemoteStream, StreamError> {
        let key = names::zenoh_stream(&self.domain, memory);
        let publisher = self
            .session
            .declare_publisher(key.clone())
            .congestion_control(zenoh::qos::CongestionControl::Block)
            .wait()
            .map_err(|e| StreamError::Ipc(format!("zenoh publisher on {key}: {e}")))?;
        Ok(RemoteStream { publisher })
    }
}

/// Zenoh's error text without the source locations it appends (`at /…/zenoh-…/src/x.rs:12`):
/// they name files on the machine that built the client, not anything a user can act on.
pub(crate) fn plain(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        let mut line = line.trim_end();
        while let Some(i) = line.rfind(" at ") {
            if line[i..].contains(".rs:") {
                line = line[..i].trim_end();
            } else {
                break;
            }
        }
        if line.is_empty() || (line.contains(".rs:") && !line.contains(' ')) {
            continue;
        }
        if !out.is_empty() {
            out.push(' ');
        }
        out.push_str(line);
    }
    out
}

/// Request-response with one key expression.
pub(crate) struct RemoteRpc {
    session: zenoh::Session,
    key: String,
    next_id: u64,
    pub(crate) interrupt: Option<crate::InterruptCheck>,
}

impl RemoteRpc {
    /// Sends `request` and returns the one answer; the caller checks its status. No answer
    /// (no daemon is connected, or it is restarting) is asked again until `timeout`, like a
    /// shared-memory client waiting for a server.
    pub(crate) fn exchange(
        &mut self,
        mut request: Request,
        timeout: Duration,
    ) -> Result<Response, RequestError> {
        request.request_id = self.next_id;
        self.next_id += 1;
        // No listener of ours exists in the daemon's process; the bridge sets its own. A
        // barrier sets its own (shorter) wait for the daemon.
        request = request.with_reply_listener(0);
        if request.timeout_ms == 0 {
            request = request.with_timeout(timeout);
        }
        let deadline = Instant::now() + timeout;
        let mut asked = Instant::now();
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(RequestError::Timeout(timeout));
            }
            let replies = self
                .session
                .get(self.key.as_str())
                .payload(request.as_bytes().to_vec())
                .consolidation(ConsolidationMode::None)
                .timeout(left)
                .wait()
                .map_err(|e| RequestError::Protocol(format!("zenoh get on {}: {e}", self.key)))?;
            // One daemon serves a domain: its first reply is the answer. Waited for in slices,
            // so that the interrupt check is asked.
            let reply = loop {
                match replies.recv_timeout(crate::rpc::INTERRUPT_EVERY) {
                    Ok(Some(reply)) => break Some(reply),
                    Ok(None) => {
                        if crate::rpc::interrupted(&self.interrupt, &mut asked) {
                            return Err(RequestError::Interrupted);
                        }
                        if Instant::now() >= deadline {
                            return Err(RequestError::Timeout(timeout));
                        }
                    }
                    // Every reply is in (none came: no daemon is connected yet).
                    Err(_) => break None,
                }
            };
            if let Some(reply) = reply {
                match reply.result() {
                    Ok(sample) => {
                        return Response::from_bytes(&sample.payload().to_bytes()).map_err(|e| {
                            RequestError::Protocol(format!("zenoh reply on {}: {e}", self.key))
                        });
                    }
                    Err(e) => {
                        let text = e.payload().to_bytes();
                        let text = String::from_utf8_lossy(&text);
                        if Instant::now() >= deadline || text.contains("Timeout") {
                            return Err(RequestError::Timeout(timeout));
                        }
                        return Err(RequestError::Protocol(format!(
                            "zenoh reply on {}: {text}",
                            self.key
                        )));
                    }
                }
            }
            if crate::rpc::interrupted(&self.interrupt, &mut asked) {
                return Err(RequestError::Interrupted);
            }
            std::thread::sleep(RETRY.min(deadline.saturating_duration_since(Instant::now())));
        }
    }
}

/// A memory's stream over Zenoh.
pub(crate) struct RemoteStream {
    publisher: zenoh::pubsub::Publisher<'static>,
}

impl RemoteStream {
    pub(crate) fn send(&self, sample: &StreamSample) -> Result<(), StreamError> {
        self.publisher
            .put(sample.as_bytes().to_vec())
            .wait()
            .map_err(|_| StreamError::NotDelivered {
                stream_seq: sample.stream_seq,
            })
    }
}
