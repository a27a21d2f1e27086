//! Recordings and closed-loop runs as MCAP, in the ROS 2 message encoding, so that
//! Foxglove, PlotJuggler and rerun open them without a plugin.
//!
//! The file has the `ros2` profile; every channel's messages are CDR (little-endian, with
//! the 4-byte encapsulation header) and its schema is the `ros2msg` text of the type, the
//! way rosbag2 writes them. Topics:
//!
//! | topic | type | one message per |
//! |---|---|---|
//! | `/demonstration/joint_states` | `sensor_msgs/msg/JointState` | demonstrated sample |
//! | `/demonstration/tool_pose` | `geometry_msgs/msg/PoseStamped` | demonstrated sample |
//! | `/followed/joint_states` | `sensor_msgs/msg/JointState` | followed state (start, then each step) |
//! | `/followed/tool_pose` | `geometry_msgs/msg/PoseStamped` | followed state |
//! | `/prediction/joint_states` | `sensor_msgs/msg/JointState` | prediction |
//!
//! A recording (`sim-arm record --mcap`) has the two demonstration topics, a run
//! (`sim-arm run --mcap`) all five. Joint states carry the arm's joint names and ROS units:
//! radians (revolute) and metres (prismatic). Poses are the tool's, in the frame named by
//! `header.frame_id` (the URDF's base link, else `base`), metres and a unit quaternion.
//!
//! A prediction's flags are in its `effort` array, in the order of [`PREDICTION_FLAGS`]:
//! 1 or 0 for `error`, `skip`, `jump`, `fell_back`, then the counts `neighbours`,
//! `current_index` and `predicted_index` (−1 when the prediction has no nearest sample).
//! Its `position` holds the predicted joints, empty when the memory answered nothing.
//!
//! Time stamps (header and log time, nanoseconds from 0): a demonstrated sample at its
//! sample time (`t_s`), or at index × 0.125 s when the trajectory has none (one read from
//! CSV); several demonstrations follow one another, 2 s apart (so that `learn --from-bag`,
//! which splits where no message came for its `--rest-s`, 1 s, reads them back as the takes
//! they were). A run has no clock of its
//! own: followed state k and the prediction asked from it are stamped k × the
//! demonstration's mean sample interval.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use byteorder::LittleEndian;
use nalgebra::UnitQuaternion;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, JointKind};
use crate::eval::RunReport;
use crate::trajectory::Trajectory;

/// Topic of the demonstrated joint states.
pub const DEMONSTRATION_JOINTS: &str = "/demonstration/joint_states";
/// Topic of the demonstrated tool poses.
pub const DEMONSTRATION_POSE: &str = "/demonstration/tool_pose";
/// Topic of the followed joint states.
pub const FOLLOWED_JOINTS: &str = "/followed/joint_states";
/// Topic of the followed tool poses.
pub const FOLLOWED_POSE: &str = "/followed/tool_pose";
/// Topic of the predictions.
pub const PREDICTION_JOINTS: &str = "/prediction/joint_states";

/// What a prediction's `effort` entries mean, in order.
pub const PREDICTION_FLAGS: [&str; 7] = [
    "error",
    "skip",
    "jump",
    "fell_back",
    "neighbours",
    "current_index",
    "predicted_index",
];

/// The sample interval assumed for samples without times (8 Hz, the middle of the paper's
/// 6–10 Hz).
pub const UNTIMED_INTERVAL_S: f64 = 0.125;

/// The gap between consecutive demonstrations of one recording: longer than the bag
/// reader's default rest (1 s), so that reading the file back splits them.
const DEMO_GAP_S: f64 = 2.0;

/// `sensor_msgs/msg/JointState` as `ros2msg` schema text, with its dependencies.
pub const JOINT_STATE_SCHEMA: &str = "\
std_msgs/Header header
string[] name
float64[] position
float64[] velocity
float64[] effort
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// `geometry_msgs/msg/PoseStamped` as `ros2msg` schema text, with its dependencies.
pub const POSE_STAMPED_SCHEMA: &str = "\
std_msgs/Header header
geometry_msgs/Pose pose
================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id
================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
================================================================================
MSG: geometry_msgs/Pose
geometry_msgs/Point position
geometry_msgs/Quaternion orientation
================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z
================================================================================
MSG: geometry_msgs/Quaternion
float64 x
float64 y
float64 z
float64 w
";

/// The ROS 2 messages written, as serde types for CDR (field order is the wire order).
pub use sdm_bag::msg;

/// The CDR encapsulation header of little-endian plain CDR.
const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A message as rosbag2 stores it: encapsulation header, then the little-endian CDR body.
pub fn to_cdr<T: Serialize>(message: &T) -> Result<Vec<u8>, McapError> {
    let body = cdr_encoding::to_vec::<T, LittleEndian>(message)
        .map_err(|e| McapError::Cdr(e.to_string()))?;
    let mut out = Vec::with_capacity(body.len() + CDR_LE.len());
    out.extend_from_slice(&CDR_LE);
    out.extend_from_slice(&body);
    Ok(out)
}

/// A message from rosbag2's bytes (little-endian CDR only, which is what this module writes).
pub fn from_cdr<T: for<'de> Deserialize<'de>>(bytes: &[u8]) -> Result<T, McapError> {
    match bytes {
        [0x00, 0x01, _, _, body @ ..] => cdr_encoding::from_bytes::<T, LittleEndian>(body)
            .map(|(m, _)| m)
            .map_err(|e| McapError::Cdr(e.to_string())),
        _ => Err(McapError::Cdr(
            "not little-endian CDR (encapsulation 00 01)".into(),
        )),
    }
}

/// Why an MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    /// The file could not be created or written.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// A message could not be encoded (or, reading back, decoded) as CDR.
    #[error("CDR: {0}")]
    Cdr(String),
    /// Forward kinematics of a state failed (its joint count is not the arm's).
    #[error("forward kinematics of a state")]
    Kinematics(#[from] crate::kinematics::DofMismatchError),
    /// A time stamp is negative, not finite or beyond 2038 (ROS 2 time is 32-bit seconds).
    #[error("time stamp {0} s cannot be written")]
    Time(f64),
}

/// How many messages went to each topic.
pub type TopicCounts = BTreeMap<&'static str, usize>;

fn stamp(t_s: f64) -> Result<(msg::Time, u64), McapError> {
    if !(t_s.is_finite() && t_s >= 0.0 && t_s < f64::from(i32::MAX)) {
        return Err(McapError::Time(t_s));
    }
    let ns = (t_s * 1e9).round() as u64;
    let sec = i32::try_from(ns / 1_000_000_000).map_err(|_| McapError::Time(t_s))?;
    let nanosec = u32::try_from(ns % 1_000_000_000).map_err(|_| McapError::Time(t_s))?;
    Ok((msg::Time { sec, nanosec }, ns))
}

/// An MCAP file being written, with its channels.
struct Out<'a> {
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<&'static str, u16>,
    counts: TopicCounts,
    arm: &'a ArmModel,
    names: Vec<String>,
    kinds: Vec<JointKind>,
    frame_id: String,
}

impl<'a> Out<'a> {
    fn create(path: &Path, arm: &'a ArmModel, topics: &[&'static str]) -> Result<Self, McapError> {
        let file = File::create(path).map_err(|source| McapError::Io {
            path: path.to_owned(),
            source,
        })?;
        // Uncompressed chunks: every reader opens them, and runs are small.
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(None)
            .create(BufWriter::new(file))?;
        let joint_schema = writer.add_schema(
            "sensor_msgs/msg/JointState",
            "ros2msg",
            JOINT_STATE_SCHEMA.as_bytes(),
        )?;
        let pose_schema = writer.add_schema(
            "geometry_msgs/msg/PoseStamped",
            "ros2msg",
            POSE_STAMPED_SCHEMA.as_bytes(),
        )?;
        let mut channels = HashMap::new();
        for &topic in topics {
            let schema = if topic.ends_with("tool_pose") {
                pose_schema
            } else {
                joint_schema
            };
            let id = writer.add_channel(schema, topic, "cdr", &BTreeMap::new())?;
            channels.insert(topic, id);
        }
        let frame_id = arm
            .chain()
            .map_or_else(|| "base".to_owned(), |c| c.links.0.clone());
        Ok(Self {
            writer,
            channels,
            counts: topics.iter().map(|&t| (t, 0)).collect(),
            arm,
            names: arm.joint_names().into_iter().map(str::to_owned).collect(),
            kinds: arm.joint_kinds(),
            frame_id,
        })
    }

    fn write(&mut self, topic: &'static str, log_time: u64, data: &[u8]) -> Result<(), McapError> {
        let channel_id = self.channels.get(topic).copied().unwrap_or_default();
        let count = self.counts.entry(topic).or_default();
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: u32::try_from(*count).unwrap_or(u32::MAX),
            log_time,
            publish_time: log_time,
        };
        *count += 1;
        self.writer.write_to_known_channel(&header, data)?;
        Ok(())
    }

    /// Joint values in the arm's units (degrees, millimetres) in ROS units (rad, m).
    fn ros_units(&self, joints: &[f64]) -> Vec<f64> {
        joints
            .iter()
            .zip(&self.kinds)
            .map(|(&q, k)| match k {
                JointKind::Revolute => q.to_radians(),
                JointKind::Prismatic => q / 1000.0,
            })
            .collect()
    }

    fn joint_state(
        &mut self,
        topic: &'static str,
        t_s: f64,
        joints: Option<&[f64]>,
        effort: Vec<f64>,
    ) -> Result<(), McapError> {
        let (time, ns) = stamp(t_s)?;
        let message = msg::JointState {
            header: msg::Header {
                stamp: time,
                frame_id: String::new(),
            },
            name: self.names.clone(),
            position: joints.map(|q| self.ros_units(q)).unwrap_or_default(),
            velocity: Vec::new(),
            effort,
        };
        self.write(topic, ns, &to_cdr(&message)?)
    }

    fn tool_pose(
        &mut self,
        topic: &'static str,
        t_s: f64,
        joints: &[f64],
    ) -> Result<(), McapError> {
        let (time, ns) = stamp(t_s)?;
        let iso = self.arm.fk_isometry(joints)?;
        let p = iso.translation.vector;
        let q: &UnitQuaternion<f64> = &iso.rotation;
        let message = msg::PoseStamped {
            header: msg::Header {
                stamp: time,
                frame_id: self.frame_id.clone(),
            },
            pose: msg::Pose {
                position: msg::Point {
                    x: p.x,
                    y: p.y,
                    z: p.z,
                },
                orientation: msg::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
        };
        self.write(topic, ns, &to_cdr(&message)?)
    }

    /// Writes the demonstrations one after the other, from time 0.
    fn demonstrations(&mut self, demos: &[Trajectory]) -> Result<(), McapError> {
        let mut t0 = 0.0;
        for demo in demos {
            let times = sample_times(demo);
            for (s, &t) in demo.samples.iter().zip(&times) {
                self.joint_state(
                    DEMONSTRATION_JOINTS,
                    t0 + t,
                    Some(&s.joints_deg),
                    Vec::new(),
                )?;
                self.tool_pose(DEMONSTRATION_POSE, t0 + t, &s.joints_deg)?;
            }
            t0 += times.last().copied().unwrap_or(0.0) + DEMO_GAP_S;
        }
        Ok(())
    }

    fn finish(mut self) -> Result<TopicCounts, McapError> {
        self.writer.finish()?;
        Ok(self.counts)
    }
}

/// The times of a trajectory's samples from its first, in seconds: its own when every
/// sample has one, else index × [`UNTIMED_INTERVAL_S`].
pub fn sample_times(t: &Trajectory) -> Vec<f64> {
    let t0 = t.samples.first().map_or(0.0, |s| s.t_s);
    if t.samples.iter().all(|s| s.t_s.is_finite()) {
        t.samples.iter().map(|s| s.t_s - t0).collect()
    } else {
        (0..t.samples.len())
            .map(|i| i as f64 * UNTIMED_INTERVAL_S)
            .collect()
    }
}

/// The interval between the steps of a run following `demo`: its mean sample interval.
pub fn run_interval(demo: &Trajectory) -> f64 {
    let times = sample_times(demo);
    match times.last() {
        Some(&last) if times.len() > 1 && last > 0.0 => last / (times.len() - 1) as f64,
        _ => UNTIMED_INTERVAL_S,
    }
}

/// Writes recorded demonstrations (the two demonstration topics).
pub fn write_recording(
    path: impl AsRef<Path>,
    arm: &ArmModel,
    demos: &[Trajectory],
) -> Result<TopicCounts, McapError> {
    let mut out = Out::create(
        path.as_ref(),
        arm,
        &[DEMONSTRATION_JOINTS, DEMONSTRATION_POSE],
    )?;
    out.demonstrations(demos)?;
    out.finish()
}

/// Writes a closed-loop run: the demonstration it followed, the followed states and every
/// prediction with its flags (all five topics).
pub fn write_run(
    path: impl AsRef<Path>,
    arm: &ArmModel,
    demo: &Trajectory,
    report: &RunReport,
) -> Result<TopicCounts, McapError> {
    let mut out = Out::create(
        path.as_ref(),
        arm,
        &[
            DEMONSTRATION_JOINTS,
            DEMONSTRATION_POSE,
            FOLLOWED_JOINTS,
            FOLLOWED_POSE,
            PREDICTION_JOINTS,
        ],
    )?;
    out.demonstrations(std::slice::from_ref(demo))?;
    let dt = run_interval(demo);
    for (k, q) in report.followed.iter().enumerate() {
        let t = k as f64 * dt;
        out.joint_state(FOLLOWED_JOINTS, t, Some(q), Vec::new())?;
        out.tool_pose(FOLLOWED_POSE, t, q)?;
    }
    for (k, s) in report.trace.iter().enumerate() {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let effort = vec![
            flag(s.error),
            flag(s.skip),
            flag(s.jump),
            flag(s.fell_back),
            f64::from(s.neighbours),
            f64::from(s.current_index),
            s.predicted_index.map_or(-1.0, f64::from),
        ];
        let predicted = s.predicted.as_ref().map(|p| p.as_slice());
        out.joint_state(PREDICTION_JOINTS, k as f64 * dt, predicted, effort)?;
    }
    out.finish()
}
