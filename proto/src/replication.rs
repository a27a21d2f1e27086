//! The messages between a leader and its followers over Zenoh (`sdmd --follow`, DESIGN.md
//! §12; byte layout in LAYOUT.md, "Replication").
//!
//! A leader publishes each memory's log records on [`zenoh_log`](crate::names::zenoh_log)
//! once they are durable, as a [`ReplicaMessage`] of kind [`ReplicaKind::Records`], and
//! every [`HEARTBEAT_MS`] a heartbeat (records with none in it) naming its newest record. A
//! follower that misses records asks [`zenoh_catchup`](crate::names::zenoh_catchup) with a
//! [`CatchUp`] and gets one `ReplicaMessage`: the records from there on (at most
//! [`CATCH_UP_MAX_RECORDS`]), the memory's snapshot when the log no longer holds them, or an
//! error.
//!
//! ```
//! use sdm_proto::replication::{CatchUp, ReplicaKind, ReplicaMessage};
//!
//! let ask = CatchUp { from: 42 }.to_bytes();
//! assert_eq!(CatchUp::from_bytes(&ask)?.from, 42);
//! let beat = ReplicaMessage::heartbeat(41).to_bytes();
//! let got = ReplicaMessage::from_bytes(&beat)?;
//! assert_eq!((got.kind, got.first, got.last), (ReplicaKind::Records, 42, 41));
//! # Ok::<(), sdm_proto::replication::ReplicaDecodeError>(())
//! ```

use crate::CONTRACT_VERSION;

/// The first bytes of a [`ReplicaMessage`].
pub const REPLICA_MAGIC: [u8; 4] = *b"SDMR";
/// The first bytes of a [`CatchUp`].
pub const CATCH_UP_MAGIC: [u8; 4] = *b"SDMQ";
/// Bytes before a [`ReplicaMessage`]'s data.
pub const REPLICA_HEADER_LEN: usize = 48;
/// Bytes of a [`CatchUp`].
pub const CATCH_UP_LEN: usize = 16;
/// How often a leader names each memory's newest durable record when nothing else is sent.
pub const HEARTBEAT_MS: u64 = 250;
/// A follower that has heard nothing from its leader (no record, no heartbeat, no answer to
/// its list of memories, which it asks for twice a second) for this long is not connected:
/// [`DaemonState::NotConnected`](crate::DaemonState::NotConnected).
pub const LEADER_SILENT_MS: u64 = 3000;
/// Most records in one catch-up answer; a follower asks again for the rest.
pub const CATCH_UP_MAX_RECORDS: usize = 8192;

/// What a [`ReplicaMessage`] carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReplicaKind {
    /// Records `first..=last`, framed as in the write-ahead log (none if `first > last`).
    Records = 1,
    /// The memory after operation `last` (= `first`): a snapshot payload.
    Snapshot = 2,
    /// The leader could not answer; the data is a UTF-8 message.
    Error = 3,
}

/// Why bytes are not a replication message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ReplicaDecodeError {
    /// Shorter than the header.
    Short {
        /// The header's length.
        expected: usize,
        /// The bytes there are.
        found: usize,
    },
    /// The magic bytes are wrong: not a replication message.
    Magic([u8; 4]),
    /// Another contract version: leader and follower must run the same one.
    Version {
        /// The sender's version.
        found: u32,
    },
    /// An unknown kind code.
    Kind(u32),
}

impl std::fmt::Display for ReplicaDecodeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Short { expected, found } => {
                write!(f, "{found} bytes, shorter than the {expected}-byte header")
            }
            Self::Magic(m) => write!(f, "not an sdm replication message (magic {m:?})"),
            Self::Version { found } => write!(
                f,
                "contract version {found}, this process speaks {CONTRACT_VERSION}"
            ),
            Self::Kind(k) => write!(f, "unknown replication message kind {k}"),
        }
    }
}

impl std::error::Error for ReplicaDecodeError {}

/// A leader's identity: 16 random bytes made at its first start and kept in its data
/// directory, so that a follower can tell its leader from another daemon that answers for the
/// same domain (a second leader, a leader restored elsewhere) and never follows that one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct LeaderId(pub [u8; 16]);

impl LeaderId {
    /// No identity (a message from a leader that did not say).
    pub const NONE: Self = Self([0; 16]);

    /// 32 lowercase hex digits, as in key expressions and files.
    pub fn to_hex(self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }

    /// The leader whose liveliness token is `key` on `domain`
    /// ([`zenoh_leader`](crate::names::zenoh_leader)); `None` for any other key.
    pub fn from_token_key(domain: &str, key: &str) -> Option<Self> {
        key.strip_prefix(&crate::names::zenoh_leader(domain, ""))
            .and_then(Self::from_hex)
    }

    /// Parses [`to_hex`](Self::to_hex)'s form; `None` for anything else.
    pub fn from_hex(text: &str) -> Option<Self> {
        let text = text.trim();
        if text.len() != 32 || !text.is_ascii() {
            return None;
        }
        let mut id = [0; 16];
        for (i, b) in id.iter_mut().enumerate() {
            *b = u8::from_str_radix(&text[2 * i..2 * i + 2], 16).ok()?;
        }
        Some(Self(id))
    }
}

impl std::fmt::Display for LeaderId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.to_hex())
    }
}

/// A leader's publication or catch-up answer (header 48 bytes, then the data).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReplicaMessage {
    /// What the data is.
    pub kind: ReplicaKind,
    /// The first record (records), the snapshot's operation (snapshot), 0 (error).
    pub first: u64,
    /// The last record (records), the snapshot's operation (snapshot), 0 (error).
    pub last: u64,
    /// Who sent it.
    pub leader: LeaderId,
    /// Frames, snapshot payload or message.
    pub data: Vec<u8>,
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut a = [0; 4];
    a.copy_from_slice(&b[at..at + 4]);
    u32::from_le_bytes(a)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(a)
}

fn check_header(b: &[u8], magic: [u8; 4], len: usize) -> Result<(), ReplicaDecodeError> {
    if b.len() < len {
        return Err(ReplicaDecodeError::Short {
            expected: len,
            found: b.len(),
        });
    }
    let mut m = [0; 4];
    m.copy_from_slice(&b[0..4]);
    if m != magic {
        return Err(ReplicaDecodeError::Magic(m));
    }
    let found = u32_at(b, 4);
    if found != CONTRACT_VERSION {
        return Err(ReplicaDecodeError::Version { found });
    }
    Ok(())
}

impl ReplicaMessage {
    /// Records `first..=last` as framed in the log.
    pub fn records(first: u64, last: u64, frames: Vec<u8>) -> Self {
        Self {
            kind: ReplicaKind::Records,
            first,
            last,
            leader: LeaderId::NONE,
            data: frames,
        }
    }

    /// No records; the newest durable one is `head`.
    pub fn heartbeat(head: u64) -> Self {
        Self::records(head + 1, head, Vec::new())
    }

    /// The memory after operation `seq`.
    pub fn snapshot(seq: u64, payload: Vec<u8>) -> Self {
        Self {
            kind: ReplicaKind::Snapshot,
            first: seq,
            last: seq,
            leader: LeaderId::NONE,
            data: payload,
        }
    }

    /// The leader could not answer.
    pub fn error(message: &str) -> Self {
        Self {
            kind: ReplicaKind::Error,
            first: 0,
            last: 0,
            leader: LeaderId::NONE,
            data: message.as_bytes().to_vec(),
        }
    }

    /// The same message, sent by `leader`.
    #[must_use]
    pub fn from_leader(mut self, leader: LeaderId) -> Self {
        self.leader = leader;
        self
    }

    /// The message's bytes.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::with_capacity(REPLICA_HEADER_LEN + self.data.len());
        out.extend_from_slice(&REPLICA_MAGIC);
        out.extend_from_slice(&CONTRACT_VERSION.to_le_bytes());
        out.extend_from_slice(&(self.kind as u32).to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        out.extend_from_slice(&self.first.to_le_bytes());
        out.extend_from_slice(&self.last.to_le_bytes());
        out.extend_from_slice(&self.leader.0);
        out.extend_from_slice(&self.data);
        out
    }

    /// Decodes a message; its data is not looked into (frames carry their own checksums).
    pub fn from_bytes(b: &[u8]) -> Result<Self, ReplicaDecodeError> {
        check_header(b, REPLICA_MAGIC, REPLICA_HEADER_LEN)?;
        let kind = match u32_at(b, 8) {
            1 => ReplicaKind::Records,
            2 => ReplicaKind::Snapshot,
            3 => ReplicaKind::Error,
            other => return Err(ReplicaDecodeError::Kind(other)),
        };
        let mut leader = [0; 16];
        leader.copy_from_slice(&b[32..48]);
        Ok(Self {
            kind,
            first: u64_at(b, 16),
            last: u64_at(b, 24),
            leader: LeaderId(leader),
            data: b[REPLICA_HEADER_LEN..].to_vec(),
        })
    }
}

/// A follower's question: the records from `from` on (0: the snapshot).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CatchUp {
    /// The first record wanted; 0 asks for the snapshot.
    pub from: u64,
}

impl CatchUp {
    /// The question's 16 bytes.
    pub fn to_bytes(self) -> [u8; CATCH_UP_LEN] {
        let mut out = [0; CATCH_UP_LEN];
        out[0..4].copy_from_slice(&CATCH_UP_MAGIC);
        out[4..8].copy_from_slice(&CONTRACT_VERSION.to_le_bytes());
        out[8..16].copy_from_slice(&self.from.to_le_bytes());
        out
    }

    /// Decodes a question.
    pub fn from_bytes(b: &[u8]) -> Result<Self, ReplicaDecodeError> {
        check_header(b, CATCH_UP_MAGIC, CATCH_UP_LEN)?;
        Ok(Self { from: u64_at(b, 8) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_round_trip_and_garbage_is_refused() {
        let m = ReplicaMessage::records(5, 7, vec![1, 2, 3]).from_leader(LeaderId([7; 16]));
        assert_eq!(ReplicaMessage::from_bytes(&m.to_bytes()), Ok(m));
        let id = LeaderId([0xa5; 16]);
        assert_eq!(LeaderId::from_hex(&id.to_hex()), Some(id));
        assert_eq!(LeaderId::from_hex("a5"), None);
        let token = crate::names::zenoh_leader("lab", &id.to_hex());
        assert_eq!(LeaderId::from_token_key("lab", &token), Some(id));
        assert_eq!(LeaderId::from_token_key("lab2", &token), None);
        assert_eq!(LeaderId::from_hex(&"zz".repeat(16)), None);
        let s = ReplicaMessage::snapshot(9, vec![4; 100]);
        assert_eq!(ReplicaMessage::from_bytes(&s.to_bytes()), Ok(s));
        assert!(matches!(
            ReplicaMessage::from_bytes(&[0; 10]),
            Err(ReplicaDecodeError::Short { .. })
        ));
        let mut bad = ReplicaMessage::heartbeat(3).to_bytes();
        bad[8] = 9;
        assert_eq!(
            ReplicaMessage::from_bytes(&bad),
            Err(ReplicaDecodeError::Kind(9))
        );
        let mut old = CatchUp { from: 1 }.to_bytes();
        old[4] = 1;
        assert_eq!(
            CatchUp::from_bytes(&old),
            Err(ReplicaDecodeError::Version { found: 1 })
        );
        assert!(matches!(
            CatchUp::from_bytes(b"SDMRxxxxxxxxxxxx"),
            Err(ReplicaDecodeError::Magic(_))
        ));
    }
}
