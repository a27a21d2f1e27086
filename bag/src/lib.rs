//! Demonstrations from rosbag2 recordings (`ros2 bag record /joint_states`): the
//! `sensor_msgs/msg/JointState` messages of one topic, in MCAP or SQLite3 storage, as takes
//! of joint values — for `sim-arm learn --from-bag` and Python's `sdm.read_bag`, one reader
//! for both.
//!
//! A bag is a directory (its `metadata.yaml` beside one or more data files, `*.mcap` or
//! `*.db3`, read in the order of their split number) or a single data file. Messages of other
//! topics are skipped; a message of the topic with another type is an error. Each message is
//! CDR, little- or big-endian as its encapsulation header says. The joints are picked from
//! each message by name ([`BagJoint::name`], or [`BagOptions::names`]), so the order in the
//! bag does not matter; positions are converted from radians to degrees (revolute) or metres
//! to millimetres (prismatic). Where every joint rests longer than [`BagOptions::rest_s`], or
//! no message came for that long, one demonstration ends and the next begins, each its own
//! [`Take`]; the rests themselves are left out. A message on the topic that names none of
//! the joints (another device's, such as a gripper's own `JointState` on `/joint_states`) is
//! skipped; one that names some of them but not all is an error. Times are the messages'
//! header stamps when every message has one, else the times the bag received them. Every
//! error names the file, the topic, the message's number and where it is stored ([`Place`]:
//! the byte offset of its MCAP record or of the chunk that holds it, or its SQLite3 row).
//!
//! ```no_run
//! use sdm_bag::{BagJoint, BagOptions, read_bag};
//!
//! let joints: Vec<BagJoint> = ["S1", "S2", "E1", "E2", "W1", "W2"]
//!     .into_iter()
//!     .map(BagJoint::revolute)
//!     .collect();
//! let takes = read_bag("demos/".as_ref(), &joints, &BagOptions::default())?;
//! for take in &takes {
//!     println!("{} samples over {:.1} s", take.samples.len(), take.duration_s());
//! }
//! # Ok::<(), sdm_bag::ReadBagError>(())
//! ```

mod mcap_file;
pub mod msg;
mod sqlite;

use std::path::{Path, PathBuf};

use byteorder::{BigEndian, LittleEndian};

use crate::msg::JointState;

/// The message type read.
pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";

/// How a joint moves, which says the unit its positions are converted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// Turns: radians in the bag, degrees out.
    Revolute,
    /// Slides: metres in the bag, millimetres out.
    Prismatic,
}

/// One joint to read.
#[derive(Debug, Clone, PartialEq)]
pub struct BagJoint {
    /// Its name in the messages (unless [`BagOptions::names`] says otherwise).
    pub name: String,
    /// How it moves.
    pub motion: Motion,
    /// Its limits `(min, max)` in degrees or millimetres: a position outside them is an
    /// error ([`ReadBagError::Position`]). `None`: any finite position.
    pub limits: Option<(f64, f64)>,
}

impl BagJoint {
    /// A revolute joint of this name, without limits.
    pub fn revolute(name: impl Into<String>) -> Self {
        Self {
            name: name.into(),
            motion: Motion::Revolute,
            limits: None,
        }
    }

    /// A prismatic joint of this name, without limits.
    pub fn prismatic(name: impl Into<String>) -> Self {
        Self {
            motion: Motion::Prismatic,
            ..Self::revolute(name)
        }
    }

    /// With these limits, in degrees or millimetres.
    pub fn with_limits(self, min: f64, max: f64) -> Self {
        Self {
            limits: Some((min, max)),
            ..self
        }
    }

    /// The position in the bag (radians or metres) in this joint's unit.
    fn convert(&self, value: f64) -> f64 {
        match self.motion {
            Motion::Revolute => value.to_degrees(),
            Motion::Prismatic => value * 1000.0,
        }
    }
}

/// What to read from a bag.
#[derive(Debug, Clone)]
pub struct BagOptions {
    /// The topic (default `/joint_states`).
    pub topic: String,
    /// The names of the joints in the bag, in the joints' order, where they differ from
    /// [`BagJoint::name`] (`sim-arm --joints`); `None`: the joints' own names.
    pub names: Option<Vec<String>>,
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
            names: None,
            rest_s: 1.0,
            rest_band: 0.05,
        }
    }
}

/// One demonstration: its samples in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct Take {
    /// Seconds from the take's first sample, and the joints (in the order asked for, degrees
    /// or millimetres).
    pub samples: Vec<(f64, Vec<f64>)>,
}

impl Take {
    /// Seconds from the first sample to the last.
    pub fn duration_s(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.0)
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
    /// [`BagOptions::names`] (`sim-arm --joints`) does not name one joint per joint asked
    /// for, or no joint is asked for.
    #[error("{given} joint name(s) given for {expected} joint(s){}", if *expected == 0 { " (name at least one)" } else { "" })]
    JointCount {
        /// Names given.
        given: usize,
        /// The joints asked for.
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
    /// [`BagOptions::rest_s`] or [`BagOptions::rest_band`] is negative or not finite.
    #[error("{name} = {value} is not a non-negative number")]
    InvalidOption {
        /// Which option.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A position is not finite, or outside the joint's limits ([`BagJoint::limits`]).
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
        /// The value, in the joint's units (degrees or millimetres).
        value: f64,
    },
}

/// One `JointState` as stored: when, and its CDR bytes.
pub(crate) struct Raw {
    pub(crate) t_ns: u64,
    pub(crate) data: Vec<u8>,
    pub(crate) at: Place,
}

/// Reads the demonstrations on `options.topic` of the bag at `path` (a rosbag2 directory or
/// one data file): the positions of `joints`, in that order.
pub fn read_bag(
    path: &Path,
    joints: &[BagJoint],
    options: &BagOptions,
) -> Result<Vec<Take>, ReadBagError> {
    for (name, value) in [("rest_s", options.rest_s), ("rest_band", options.rest_band)] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(ReadBagError::InvalidOption { name, value });
        }
    }
    let names: Vec<String> = match &options.names {
        Some(n) => n.clone(),
        None => joints.iter().map(|j| j.name.clone()).collect(),
    };
    if names.len() != joints.len() || joints.is_empty() {
        return Err(ReadBagError::JointCount {
            given: names.len(),
            expected: joints.len(),
        });
    }
    let mut messages = Vec::new();
    let mut topics = Vec::new();
    let mut seen = false;
    for file in data_files(path)? {
        let (found, raw) = match file.extension().and_then(|e| e.to_str()) {
            Some("mcap") => mcap_file::read_mcap(&file, &options.topic)?,
            Some("db3") => sqlite::read_sqlite(&file, &options.topic)?,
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
    // (header stamp if the recorder set one, receive time, joints) of every message that
    // names the joints; a message naming none of them is another device's on the same topic
    // (a gripper's own JointState on /joint_states) and is skipped.
    let mut kept: Vec<(Option<u64>, u64, Vec<f64>)> = Vec::with_capacity(messages.len());
    let mut first_skipped = None;
    for (n, (file, raw)) in messages.iter().enumerate() {
        let m = decode(&raw.data).map_err(|detail| ReadBagError::Decode {
            path: file.clone(),
            topic: options.topic.clone(),
            message: n,
            at: raw.at,
            detail,
        })?;
        let missing = |name: &String| ReadBagError::MissingJoint {
            path: file.clone(),
            topic: options.topic.clone(),
            message: n,
            at: raw.at,
            joint: name.clone(),
            present: m.name.clone(),
        };
        if !names.iter().any(|name| m.name.contains(name)) {
            first_skipped = first_skipped.or_else(|| names.first().map(missing));
            continue;
        }
        let mut q = Vec::with_capacity(joints.len());
        for (joint, name) in joints.iter().zip(&names) {
            let at = m.name.iter().position(|x| x == name);
            let value = at
                .and_then(|i| m.position.get(i))
                .copied()
                .ok_or_else(|| missing(name))?;
            let v = joint.convert(value);
            let within = joint
                .limits
                .is_none_or(|(min, max)| (min..=max).contains(&v));
            if !v.is_finite() || !within {
                return Err(ReadBagError::Position {
                    path: file.clone(),
                    topic: options.topic.clone(),
                    message: n,
                    at: raw.at,
                    joint: name.clone(),
                    value: v,
                });
            }
            q.push(v);
        }
        let stamp = u64::try_from(m.header.stamp.sec)
            .ok()
            .map(|sec| sec * 1_000_000_000 + u64::from(m.header.stamp.nanosec))
            .filter(|&t| t > 0);
        kept.push((stamp, raw.t_ns, q));
    }
    if kept.is_empty()
        && let Some(e) = first_skipped
    {
        // Every message on the topic is another device's: none names the joints asked for.
        return Err(e);
    }
    // One time base for the whole bag: the header stamps when the recorder set them all,
    // else the receive times (mixing the two would put sim time beside wall time).
    let stamped = kept.iter().all(|(stamp, _, _)| stamp.is_some());
    let mut points: Vec<(f64, Vec<f64>)> = kept
        .into_iter()
        .map(|(stamp, received, q)| {
            let t_ns = stamp.filter(|_| stamped).unwrap_or(received);
            (t_ns as f64 * 1e-9, q)
        })
        .collect();
    points.sort_by(|a, b| a.0.total_cmp(&b.0));
    let takes: Vec<Take> = split_at_rests(&points, options.rest_s, options.rest_band)
        .into_iter()
        .map(|take| {
            let t0 = take[0].0;
            Take {
                samples: take.into_iter().map(|(t, q)| (t - t0, q)).collect(),
            }
        })
        .collect();
    if takes.is_empty() {
        return Err(ReadBagError::Empty {
            path: path.to_owned(),
            topic: options.topic.clone(),
        });
    }
    Ok(takes)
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

/// The demonstrations between rests and gaps. A gap is a stretch of at least `rest_s` seconds
/// with no message (the recorder was paused, or the file holds takes one after another):
/// one take ends before it and the next begins after it. Within the stretches between gaps,
/// see [`split_within`].
fn split_at_rests(points: &[(f64, Vec<f64>)], rest_s: f64, band: f64) -> Vec<Vec<(f64, Vec<f64>)>> {
    let mut out = Vec::new();
    let mut from = 0;
    for i in 1..=points.len() {
        if i == points.len() || (rest_s > 0.0 && points[i].0 - points[i - 1].0 >= rest_s) {
            out.extend(split_within(&points[from..i], rest_s, band));
            from = i;
        }
    }
    out
}

/// The demonstrations between rests: a rest is a stretch of at least `rest_s` seconds in which
/// every joint stays within `band` of where it began. Each take runs from the last sample of
/// one rest (where the arm starts to move) to the first of the next; a take of fewer than two
/// samples, or one that does not move, is left out.
fn split_within(points: &[(f64, Vec<f64>)], rest_s: f64, band: f64) -> Vec<Vec<(f64, Vec<f64>)>> {
    let near = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= band);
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

fn moves(take: &[(f64, Vec<f64>)], band: f64) -> bool {
    take.iter()
        .any(|(_, q)| q.iter().zip(&take[0].1).any(|(x, y)| (x - y).abs() > band))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(t: f64, x: f64) -> (f64, Vec<f64>) {
        (t, vec![x, 0.0, 0.0])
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
    fn a_gap_without_messages_splits_takes_that_never_rest() {
        // Two motions with no rest at either end, 1.5 s of silence between them (a paused
        // recorder, or takes written one after another).
        let mut p: Vec<_> = (0..=10)
            .map(|k| at(f64::from(k) * 0.1, f64::from(k)))
            .collect();
        p.extend((0..=10).map(|k| at(2.5 + f64::from(k) * 0.1, 20.0 - f64::from(k))));
        let takes = split_at_rests(&p, 1.0, 0.05);
        assert_eq!(takes.len(), 2, "{takes:?}");
        assert_eq!((takes[0].len(), takes[1].len()), (11, 11));
        assert_eq!(takes[1][0].1[0], 20.0);
        // A shorter pause is no split.
        let mut q: Vec<_> = (0..=10)
            .map(|k| at(f64::from(k) * 0.1, f64::from(k)))
            .collect();
        q.extend((0..=10).map(|k| at(1.5 + f64::from(k) * 0.1, 20.0 - f64::from(k))));
        assert_eq!(split_at_rests(&q, 1.0, 0.05).len(), 1);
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
