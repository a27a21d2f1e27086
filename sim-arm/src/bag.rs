//! Demonstrations from rosbag2 recordings (`ros2 bag record /joint_states`): the
//! `sensor_msgs/msg/JointState` messages of one topic, in MCAP or SQLite3 storage, turned into
//! [`Trajectory`]s of an arm.
//!
//! A bag is a directory (its `metadata.yaml` beside one or more data files, `*.mcap` or
//! `*.db3`, read in the order of their split number) or a single data file. Messages of other
//! topics are skipped; a message of the topic with another type is an error. Each message is
//! CDR, little- or big-endian as its encapsulation header says. The arm's joints are picked
//! from each message by name (the arm's own names, or `joints` in [`BagOptions`]), so the
//! order in the bag does not matter; positions are converted from radians to degrees
//! (revolute) or metres to millimetres (prismatic). Where the arm rests longer than
//! [`BagOptions::rest_s`] one demonstration ends and the next begins, each its own
//! [`Trajectory`]; the rests themselves are left out.
//!
//! ```no_run
//! use sim_arm::bag::{BagOptions, read_bag};
//! use sim_arm::prelude::*;
//!
//! let arm = ArmModel::pa10_6c();
//! let takes = read_bag("demos/".as_ref(), &arm, &BagOptions::default())?;
//! println!("{} demonstrations", takes.len());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use crate::arm::MAX_JOINTS;
use std::path::{Path, PathBuf};

use byteorder::{BigEndian, LittleEndian};

use crate::arm::{ArmModel, JointKind};
use crate::mcap_out::msg::JointState;
use crate::trajectory::{Sample, Trajectory};

/// The message type read.
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";

/// What to read from a bag.
#[derive(Debug, Clone)]
pub struct BagOptions {
    /// The topic (default `/joint_states`).
    pub topic: String,
    /// The names of the arm's joints in the bag, in the arm's order; `None`: the arm's own
    /// joint names.
    pub joints: Option<Vec<String>>,
    /// A rest longer than this (seconds) separates two demonstrations (default 1 s).
    pub rest_s: f64,
    /// The arm rests while every joint stays within this of where the rest began (degrees,
    /// or millimetres for prismatic joints; default 0.05).
    pub rest_band: f64,
}

impl Default for BagOptions {
    fn default() -> Self {
        Self {
            topic: "/joint_states".into(),
            joints: None,
            rest_s: 1.0,
            rest_band: 0.05,
        }
    }
}

/// Where a message is stored, for errors: a byte offset in an MCAP file (of the message's
/// record, or of the compressed chunk that holds it), or a row of a SQLite3 file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    /// The message record starts at this byte of the file.
    Byte(u64),
    /// The message is in the chunk record that starts at this byte of the file.
    Chunk(u64),
    /// The row id in the `messages` table.
    Row(i64),
}

impl std::fmt::Display for Place {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Place::Byte(b) => write!(f, "at byte {b}"),
            Place::Chunk(b) => write!(f, "in the chunk at byte {b}"),
            Place::Row(r) => write!(f, "row {r} of messages"),
        }
    }
}

/// Why a bag could not be read. Message numbers count the topic's messages from 0, in the
/// order they are stored; `at` says where in the file.
#[derive(Debug, thiserror::Error)]
pub enum ReadBagError {
    /// A file or directory could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The directory holds no `*.mcap` or `*.db3` file.
    #[error("{path} holds no rosbag2 data file (*.mcap or *.db3)")]
    NoDataFile {
        /// The directory.
        path: PathBuf,
    },
    /// The file is neither MCAP nor SQLite3 (by its name).
    #[error("{path}: not a rosbag2 data file (expected *.mcap or *.db3)")]
    UnknownStorage {
        /// The file.
        path: PathBuf,
    },
    /// The MCAP file is corrupt or truncated.
    #[error(
        "{path}: corrupt or truncated MCAP at byte {offset} (the record there), after \
         {messages} message(s) of {topic}: {detail}"
    )]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The topic read.
        topic: String,
        /// Where the record that could not be read starts.
        offset: u64,
        /// Messages of the topic read before the fault.
        messages: usize,
        /// The reader's error.
        detail: String,
    },
    /// The SQLite3 file could not be queried.
    #[error("{path}: not a readable rosbag2 SQLite3 file: {detail}")]
    Sqlite {
        /// The file.
        path: PathBuf,
        /// The error.
        detail: String,
    },
    /// The topic is not in the bag.
    #[error("{path}: no topic {topic} (topics: {})", topics.join(", "))]
    NoTopic {
        /// The bag.
        path: PathBuf,
        /// The topic asked for.
        topic: String,
        /// The topics there are.
        topics: Vec<String>,
    },
    /// The topic carries another message type.
    #[error("{path}: topic {topic} carries {found}, not {JOINT_STATE}")]
    WrongType {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Its type (or message encoding, if not CDR).
        found: String,
    },
    /// A message is not a CDR-encoded `JointState`.
    #[error("{path}: message {message} of {topic} ({at}) is not a CDR JointState: {detail}")]
    Decode {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's number.
        message: usize,
        /// Where it is stored.
        at: Place,
        /// Why.
        detail: String,
    },
    /// A joint of the arm is not in a message.
    #[error("{path}: message {message} of {topic} ({at}) has no joint {joint} (it has: {})", present.join(", "))]
    MissingJoint {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's number.
        message: usize,
        /// Where it is stored.
        at: Place,
        /// The joint looked for.
        joint: String,
        /// The names in the message.
        present: Vec<String>,
    },
    /// `joints` does not name one joint per joint of the arm.
    #[error("--joints names {given} joint(s); the arm has {expected}")]
    JointCount {
        /// Names given.
        given: usize,
        /// The arm's joints.
        expected: usize,
    },
    /// No demonstration of at least two samples was found.
    #[error("{path}: no demonstration on {topic} (the arm never moves, or fewer than 2 messages)")]
    Empty {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
    },
    /// A position is not finite, or outside the arm's joint limits.
    #[error(
        "{path}: message {message} of {topic} ({at}): {joint} = {value} is not a usable position"
    )]
    Position {
        /// The file.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// The message's number.
        message: usize,
        /// Where it is stored.
        at: Place,
        /// The joint.
        joint: String,
        /// The value, in the arm's units.
        value: f64,
    },
}

/// One `JointState` as stored: when, and its CDR bytes.
struct Raw {
    t_ns: u64,
    data: Vec<u8>,
    at: Place,
}

/// Reads the demonstrations on `options.topic` of the bag at `path` (a rosbag2 directory or
/// one data file) for `arm`, seq ids 1, 2, … in order.
pub fn read_bag(
    path: &Path,
    arm: &ArmModel,
    options: &BagOptions,
) -> Result<Vec<Trajectory>, ReadBagError> {
    let names: Vec<String> = match &options.joints {
        Some(j) => j.clone(),
        None => arm.joint_names().iter().map(|n| (*n).to_owned()).collect(),
    };
    if names.len() != arm.dof() || names.len() > MAX_JOINTS {
        return Err(ReadBagError::JointCount {
            given: names.len(),
            expected: arm.joints().len(),
        });
    }
    let mut messages = Vec::new();
    let mut topics = Vec::new();
    let mut seen = false;
    for file in data_files(path)? {
        let (found, raw) = match file.extension().and_then(|e| e.to_str()) {
            Some("mcap") => read_mcap(&file, &options.topic)?,
            Some("db3") => read_sqlite(&file, &options.topic)?,
            _ => return Err(ReadBagError::UnknownStorage { path: file }),
        };
        seen |= found.contains(&options.topic);
        topics.extend(found);
        messages.extend(raw.into_iter().map(|r| (file.clone(), r)));
    }
    if !seen {
        topics.sort();
        topics.dedup();
        return Err(ReadBagError::NoTopic {
            path: path.to_owned(),
            topic: options.topic.clone(),
            topics,
        });
    }
    let kinds = arm.joint_kinds();
    let mut points: Vec<(f64, [f64; MAX_JOINTS])> = Vec::with_capacity(messages.len());
    for (n, (file, raw)) in messages.iter().enumerate() {
        let m = decode(&raw.data).map_err(|detail| ReadBagError::Decode {
            path: file.clone(),
            topic: options.topic.clone(),
            message: n,
            at: raw.at,
            detail,
        })?;
        let mut q = [0.0; MAX_JOINTS];
        for (k, name) in names.iter().enumerate() {
            let at = m.name.iter().position(|x| x == name);
            let value = at.and_then(|i| m.position.get(i)).copied().ok_or_else(|| {
                ReadBagError::MissingJoint {
                    path: file.clone(),
                    topic: options.topic.clone(),
                    message: n,
                    at: raw.at,
                    joint: name.clone(),
                    present: m.name.clone(),
                }
            })?;
            q[k] = match kinds.get(k) {
                Some(JointKind::Prismatic) => value * 1000.0,
                _ => value.to_degrees(),
            };
            let joint = &arm.joints()[k];
            if !q[k].is_finite() || !(joint.min_deg..=joint.max_deg).contains(&q[k]) {
                return Err(ReadBagError::Position {
                    path: file.clone(),
                    topic: options.topic.clone(),
                    message: n,
                    at: raw.at,
                    joint: name.clone(),
                    value: q[k],
                });
            }
        }
        let stamp = u64::try_from(m.header.stamp.sec).unwrap_or(0) * 1_000_000_000
            + u64::from(m.header.stamp.nanosec);
        // The header's stamp when the recorder set one, else when the bag received it.
        let t_ns = if stamp > 0 { stamp } else { raw.t_ns };
        points.push((t_ns as f64 * 1e-9, q));
    }
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let takes = split_at_rests(&points, options.rest_s, options.rest_band);
    let mut out = Vec::new();
    for take in takes {
        let seq_id = u32::try_from(out.len() + 1).unwrap_or(u32::MAX);
        let t0 = take[0].0;
        let samples = take
            .iter()
            .enumerate()
            .map(|(i, (t, q))| Sample::from_joints(arm, seq_id, i as u32, t - t0, *q))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|_| ReadBagError::JointCount {
                given: names.len(),
                expected: arm.dof(),
            })?;
        out.push(Trajectory { seq_id, samples });
    }
    if out.is_empty() {
        return Err(ReadBagError::Empty {
            path: path.to_owned(),
            topic: options.topic.clone(),
        });
    }
    Ok(out)
}

/// The data files of a bag, in the order of their split number (`name_0`, `name_1`, …,
/// `name_10`).
fn data_files(path: &Path) -> Result<Vec<PathBuf>, ReadBagError> {
    let io = |source| ReadBagError::Io {
        path: path.to_owned(),
        source,
    };
    if !path.metadata().map_err(io)?.is_dir() {
        return Ok(vec![path.to_owned()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(io)?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| matches!(p.extension().and_then(|e| e.to_str()), Some("mcap" | "db3")))
        .collect();
    let split = |p: &PathBuf| -> (u64, String) {
        let stem = p.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
        let n = stem
            .rsplit('_')
            .next()
            .and_then(|n| n.parse().ok())
            .unwrap_or(0);
        (n, stem.to_owned())
    };
    files.sort_by_key(split);
    if files.is_empty() {
        return Err(ReadBagError::NoDataFile {
            path: path.to_owned(),
        });
    }
    Ok(files)
}

/// The topics of an MCAP file and the messages of `topic`.
fn read_mcap(path: &Path, topic: &str) -> Result<(Vec<String>, Vec<Raw>), ReadBagError> {
    let bytes = std::fs::read(path).map_err(|source| ReadBagError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut scan = McapScan {
        path,
        topic,
        channels: Default::default(),
        topics: Vec::new(),
        out: Vec::new(),
    };
    // The records one by one, so that each has its byte offset: the crate's reader checks
    // and parses them, the offset is the sum of the record lengths before (MCAP's framing:
    // opcode, u64 length, body; the file starts with 8 magic bytes).
    let mut next_at = mcap::MAGIC.len() as u64;
    let records = mcap::read::LinearReader::new(&bytes).map_err(|e| scan.corrupt(0, &e))?;
    for record in records {
        let at = next_at;
        let record = record.map_err(|e| scan.corrupt(at, &e))?;
        next_at = record_end(&bytes, at);
        if let mcap::records::Record::Chunk { header, data } = record {
            let inner =
                mcap::read::ChunkReader::new(header, &data).map_err(|e| scan.corrupt(at, &e))?;
            for record in inner {
                let record = record.map_err(|e| scan.corrupt(at, &e))?;
                scan.record(record, Place::Chunk(at), at)?;
            }
        } else {
            scan.record(record, Place::Byte(at), at)?;
        }
    }
    Ok((scan.topics, scan.out))
}

/// What reading an MCAP file has gathered so far.
struct McapScan<'p> {
    path: &'p Path,
    topic: &'p str,
    /// Owned schemas: a chunk's records borrow its decompressed bytes, which go with it.
    channels: mcap::read::ChannelAccumulator<'static>,
    /// The topics with messages, in the order first seen.
    topics: Vec<String>,
    /// The messages of `topic`.
    out: Vec<Raw>,
}

impl McapScan<'_> {
    /// The record at byte `at` cannot be read.
    fn corrupt(&self, at: u64, e: &mcap::McapError) -> ReadBagError {
        ReadBagError::Mcap {
            path: self.path.to_owned(),
            topic: self.topic.to_owned(),
            offset: at,
            messages: self.out.len(),
            detail: e.to_string(),
        }
    }

    /// One record, stored at `place` (inside the record at byte `at`).
    fn record(
        &mut self,
        record: mcap::records::Record<'_>,
        place: Place,
        at: u64,
    ) -> Result<(), ReadBagError> {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => self
                .channels
                .add_schema(header, std::borrow::Cow::Owned(data.into_owned()))
                .map_err(|e| self.corrupt(at, &e)),
            Record::Channel(c) => self
                .channels
                .add_channel(c)
                .map_err(|e| self.corrupt(at, &e)),
            Record::Message { header, data } => self.message(&header, &data, place, at),
            _ => Ok(()),
        }
    }

    fn message(
        &mut self,
        header: &mcap::records::MessageHeader,
        data: &[u8],
        place: Place,
        at: u64,
    ) -> Result<(), ReadBagError> {
        let Some(channel) = self.channels.get(header.channel_id) else {
            return Err(self.corrupt(
                at,
                &mcap::McapError::UnknownChannel(header.sequence, header.channel_id),
            ));
        };
        if !self.topics.contains(&channel.topic) {
            self.topics.push(channel.topic.clone());
        }
        if channel.topic != self.topic {
            return Ok(());
        }
        let schema = channel.schema.as_ref().map(|s| s.name.as_str());
        if schema != Some(JOINT_STATE) || channel.message_encoding != "cdr" {
            return Err(ReadBagError::WrongType {
                path: self.path.to_owned(),
                topic: self.topic.to_owned(),
                found: format!(
                    "{} ({})",
                    schema.unwrap_or("no schema"),
                    channel.message_encoding
                ),
            });
        }
        self.out.push(Raw {
            t_ns: header.log_time,
            data: data.to_vec(),
            at: place,
        });
        Ok(())
    }
}

/// The byte after the MCAP record that starts at `at`: its opcode, its u64 length and the
/// body. (Only called for a record the reader has just read in full.)
fn record_end(bytes: &[u8], at: u64) -> u64 {
    let len = usize::try_from(at)
        .ok()
        .and_then(|a| bytes.get(a + 1..a + 9))
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map_or(0, u64::from_le_bytes);
    at.saturating_add(9).saturating_add(len)
}

/// The topics of a rosbag2 SQLite3 file and the messages of `topic`, by time.
fn read_sqlite(path: &Path, topic: &str) -> Result<(Vec<String>, Vec<Raw>), ReadBagError> {
    let fail = |e: rusqlite::Error| ReadBagError::Sqlite {
        path: path.to_owned(),
        detail: e.to_string(),
    };
    if !path.is_file() {
        return Err(ReadBagError::Io {
            path: path.to_owned(),
            source: std::io::Error::from(std::io::ErrorKind::NotFound),
        });
    }
    let db = rusqlite::Connection::open_with_flags(
        path,
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
    )
    .map_err(fail)?;
    let mut topics = Vec::new();
    let mut wanted: Option<(i64, String, String)> = None;
    {
        let mut q = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(fail)?;
        let rows = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(fail)?;
        for row in rows {
            let (id, name, kind, format) = row.map_err(fail)?;
            if name == topic {
                wanted = Some((id, kind, format));
            }
            topics.push(name);
        }
    }
    let Some((id, kind, format)) = wanted else {
        return Ok((topics, Vec::new()));
    };
    if kind != JOINT_STATE || format != "cdr" {
        return Err(ReadBagError::WrongType {
            path: path.to_owned(),
            topic: topic.to_owned(),
            found: format!("{kind} ({format})"),
        });
    }
    let mut q = db
        .prepare(
            "SELECT timestamp, data, id FROM messages WHERE topic_id = ?1 ORDER BY timestamp, id",
        )
        .map_err(fail)?;
    let rows = q
        .query_map([id], |r| {
            Ok((
                r.get::<_, i64>(0)?,
                r.get::<_, Vec<u8>>(1)?,
                r.get::<_, i64>(2)?,
            ))
        })
        .map_err(fail)?;
    let mut out = Vec::new();
    for row in rows {
        let (t, data, row) = row.map_err(fail)?;
        out.push(Raw {
            t_ns: u64::try_from(t).unwrap_or(0),
            data,
            at: Place::Row(row),
        });
    }
    Ok((topics, out))
}

/// A `JointState` from its stored bytes: the 4-byte encapsulation header (`00 01`
/// little-endian CDR, `00 00` big-endian), then the body.
fn decode(bytes: &[u8]) -> Result<JointState, String> {
    let (little, body) = match bytes {
        [0x00, 0x01, _, _, body @ ..] => (true, body),
        [0x00, 0x00, _, _, body @ ..] => (false, body),
        [a, b, ..] => return Err(format!("encapsulation {a:02x} {b:02x} is not plain CDR")),
        _ => return Err("shorter than the CDR encapsulation header".into()),
    };
    let (m, _) = if little {
        cdr_encoding::from_bytes::<JointState, LittleEndian>(body)
    } else {
        cdr_encoding::from_bytes::<JointState, BigEndian>(body)
    }
    .map_err(|e| e.to_string())?;
    if m.position.len() != m.name.len() {
        return Err(format!(
            "{} names but {} positions",
            m.name.len(),
            m.position.len()
        ));
    }
    Ok(m)
}

/// The demonstrations between rests: a rest is a stretch of at least `rest_s` seconds in which
/// every joint stays within `band` of where it began. Each take runs from the last sample of
/// one rest (where the arm starts to move) to the first of the next; a take of fewer than two
/// samples, or one that does not move, is left out.
fn split_at_rests(
    points: &[(f64, [f64; MAX_JOINTS])],
    rest_s: f64,
    band: f64,
) -> Vec<Vec<(f64, [f64; MAX_JOINTS])>> {
    let near = |a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]| {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= band)
    };
    // Rests as index ranges [start, end] (inclusive), longest stretches within the band.
    let mut rests: Vec<(usize, usize)> = Vec::new();
    let mut start = 0;
    for i in 1..=points.len() {
        let ends = i == points.len() || !near(&points[start].1, &points[i].1);
        if ends {
            let end = i - 1;
            if points[end].0 - points[start].0 >= rest_s {
                rests.push((start, end));
            }
            start = i;
        }
    }
    let mut takes = Vec::new();
    let mut from = 0;
    for (s, e) in rests {
        if s > from {
            takes.push(points[from..=s].to_vec());
        }
        from = e;
    }
    if from + 1 < points.len() {
        takes.push(points[from..].to_vec());
    }
    takes
        .into_iter()
        .filter(|t| t.len() >= 2 && moves(t, band))
        .collect()
}

fn moves(take: &[(f64, [f64; MAX_JOINTS])], band: f64) -> bool {
    take.iter()
        .any(|(_, q)| q.iter().zip(&take[0].1).any(|(x, y)| (x - y).abs() > band))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64, x: f64) -> (f64, [f64; MAX_JOINTS]) {
        (t, [x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    }

    #[test]
    fn two_takes_split_at_a_long_rest_and_short_pauses_stay() {
        let mut p = Vec::new();
        // Rest 2 s, move 0..10 with a 0.5 s pause at 5, rest 2 s, move back, rest 1.5 s.
        for k in 0..20 {
            p.push(at(f64::from(k) * 0.1, 0.0));
        }
        for k in 0..=10 {
            p.push(at(2.0 + f64::from(k) * 0.1, f64::from(k)));
            if k == 5 {
                for j in 1..5 {
                    p.push(at(2.5 + f64::from(j) * 0.1, 5.0));
                }
            }
        }
        let t = p.last().unwrap().0;
        for k in 1..=20 {
            p.push(at(t + f64::from(k) * 0.1, 10.0));
        }
        let t = p.last().unwrap().0;
        for k in 1..=10 {
            p.push(at(t + f64::from(k) * 0.1, 10.0 - f64::from(k)));
        }
        let t = p.last().unwrap().0;
        for k in 1..=15 {
            p.push(at(t + f64::from(k) * 0.1, 0.0));
        }
        let takes = split_at_rests(&p, 1.0, 0.05);
        assert_eq!(takes.len(), 2, "{takes:?}");
        assert_eq!(takes[0][0].1[0], 0.0);
        assert_eq!(takes[0].last().unwrap().1[0], 10.0);
        assert_eq!(takes[1][0].1[0], 10.0);
        assert_eq!(takes[1].last().unwrap().1[0], 0.0);
        // The 0.4 s pause inside the first take is kept.
        assert!(takes[0].iter().filter(|s| s.1[0] == 5.0).count() >= 4);
    }

    #[test]
    fn a_bag_that_never_moves_has_no_take() {
        let p: Vec<_> = (0..50).map(|k| at(f64::from(k) * 0.1, 3.0)).collect();
        assert!(split_at_rests(&p, 1.0, 0.05).is_empty());
    }

    #[test]
    fn garbage_is_a_decode_error_not_a_panic() {
        for bytes in [
            &[][..],
            &[0],
            &[0x00, 0x01, 0, 0],
            &[0x00, 0x01, 0, 0, 255, 255, 255, 255],
            &[7, 7, 7, 7],
        ] {
            assert!(decode(bytes).is_err(), "{bytes:?}");
        }
    }
}
