//! The five tasks: planned in Cartesian space (joint space for the beckoning gesture), turned
//! into joint paths by IK chained from the previous solution, moved along briskly and
//! recorded like the paper's teach-in recordings. The geometry and timing are documented on
//! [`TaskId`].

use std::f64::consts::{PI, TAU};
use std::fmt;
use std::str::FromStr;

use nalgebra::{Isometry3, Translation3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, MAX_JOINTS, TASK_JOINTS};
use crate::kinematics::{IkError, IkOptions};
use crate::pose::Pose;
use crate::timing::{TimeLaw, TimedPath};
use crate::trajectory::{Sample, Slots, Trajectory, joint_distance, joint_slots, six};
use crate::variation::Variation;

/// The memory's default quantisation range: every joint of a generated task stays within
/// ±this many degrees.
pub const QUANTISATION_RANGE_DEG: f64 = 185.0;

/// Which task to perform.
///
/// # Workspace
///
/// The base frame is the PA10's base plate, z up, and **the robot faces −y**: at S1 = 0 a
/// positive S2 leans the arm towards −y, as in the notes' "hand above the table" example, so
/// "lateral" is along x. The floor is at z = −0.50 m (base plate 0.50 m above the floor, S2
/// axis at 0.817 m), the table top at z = +0.22 m (a 0.72 m table, 0.10 m below the S2 axis).
///
/// Why so high: with S2 limited to ±91° the elbow can never go below the S2 axis, so the
/// flange reaches at most about 0.55 m below it (z ≈ −0.24 m, at 0.40–0.45 m out). A table
/// "0.7 m below the S2 axis" or a floor-level bin under a tall robot is out of reach.
///
/// All targets keep the wrist centre within 0.70 m of the S2 axis (reach 0.93 m), E1 ≥ 60°
/// and |W1| ≥ 25°, far from the singular E1 = 0 and W1 = 0. The tool never points exactly
/// down: that is roll = ±180°, where the angle wraps and noise would flip it between
/// +179.99° and −179.99°; within one task roll, pitch and yaw vary continuously.
///
/// Each task starts from its own rest pose (so that several tasks in one memory do not share
/// a first state); A and B end in a common park pose `(0, −10, 125, 0, 85, 0)°`, flange at
/// (0, −0.333, 0.492) m.
///
/// # Timing: brisk demonstrations
///
/// The memory's radius is in degrees of joint distance, and the paper's arithmetic mode
/// predicts the *mean* next state of the neighbourhood: it follows a demonstration well when
/// the radius spans about one sample step, and stalls where many samples lie within the
/// radius. So the tasks are demonstrated briskly, like a quick teach-in by hand:
///
/// - A task's legs (joint moves, Cartesian lines and curves, joint-space loops) are joined
///   into one joint path whose corners are rounded by quadratic blends (half-length up to
///   10° of joint arc). The arm moves along it **without stopping**: it starts at rest,
///   accelerates at 450°/s² along the path, cruises at a Euclidean joint speed of 60°/s,
///   slows only where a joint would exceed 80 % of its speed limit (S1/S2-dominated moves,
///   about 55°/s) or the normal acceleration would exceed 1500°/s² (tight blends), and comes
///   to rest at the end.
/// - The recorder samples at intervals drawn uniformly from `[1/max_hz, 1/min_hz]` (the
///   paper's 6–10 Hz by default), so consecutive samples are 6–10° apart (median about 8°).
///   60°/s is chosen so that even the longest interval stays within r = 10° of joint
///   distance: the arithmetic read relies on consecutive samples sharing a neighbourhood.
/// - A **dead-band** as in a real teach-in recorder: a clock sample is kept only when the
///   joints moved at least [`TaskSpec::min_step_deg`] (default 2°) since the last kept one,
///   except the first sample (at rest at the start) and the final one (the first clock tick
///   after the motion ended, at rest at the end), which are always kept; if the final pose
///   is within the dead-band of the last kept sample it replaces that sample, so a
///   recording never ends in a near-duplicate pair. Kept samples are re-indexed 0, 1, 2, …;
///   their `t_s` is the clock time they were taken, so the interval between two kept samples
///   is one clock interval or, where the dead-band dropped samples (only while starting or
///   stopping, or at higher sampling rates), the sum of several. With `min_step_deg` = 0
///   every clock sample is kept.
///
/// A task lasts about 5.5–9.5 s and has 40–75 samples at the default rate, enough that
/// Table I's 30 predictions from the start do not reach the end of a correctly followed task.
///
/// The paths avoid hairpins (two branches of the path within the activation radius of each
/// other away from a corner): a memory of first-order transitions cannot tell such branches
/// apart. D and E cross and repeat themselves on purpose.
///
/// # Other arms
///
/// The tasks are designed for the PA10-6C: their targets are places in its workspace and
/// their IK seeds its joint values. They are planned as above on any arm with the
/// PA10-6C's kinematics ([`has_pa10_kinematics`]: the built-in model, its URDF). On any
/// other arm — of 1 to 8 joints, six included — a task is the PA10-6C's joint path carried
/// over joint by joint: each joint of the arm goes through the same fraction of its own
/// range as the PA10-6C joint it follows goes through of the PA10-6C's, and a joint that
/// follows none holds the middle of its range. Which joint follows which:
///
/// | joints | follow S1, S2, E1, E2, W1, W2 (PA10-6C joints 1–6) |
/// |---|---|
/// | 1 | S2 |
/// | 2 | S2, E1 (the planar family is drawn as on the PA10-6C) |
/// | 3 | S1, S2, E1 |
/// | 4 | S1, S2, E1, W1 |
/// | 5 | S1, S2, E1, W1, W2 |
/// | 6 | S1, S2, E1, E2, W1, W2 |
/// | 7 | S1, S2, —, E1, E2, W1, W2 (the shoulder–elbow–wrist layout of the Franka Panda and the KUKA iiwa; the upper-arm roll holds still) |
/// | 8 | as 7, and the eighth joint holds still |
///
/// So the carried-over path stays within the arm's limits and keeps its shape in joint
/// space (corners, D's crossings, E's repeated loops), its time law and its variation; the
/// Cartesian meaning of A–D (the table, the bin, the drawing plane) does not carry over. A
/// joint that follows a still PA10-6C joint is still too, so with fewer joints a task can
/// lose a leg (the planar N on one joint is its strokes along S2). On one joint every
/// corner is a reversal, a hairpin, which a memory of first-order transitions cannot tell
/// apart from the way back: there a failed run says more about the task than the memory. To teach an arm a task of
/// its own, record it and learn from the recording (`sim-arm learn --from-bag|--from-csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum TaskId {
    /// Table push: from a rest pose far on the left, swing over the table to
    /// (−0.30, −0.55, 0.47) m, lower to 5 cm above the table top (z = 0.27 m), push 0.60 m
    /// sideways along +x at constant height, lift off 0.20 m, withdraw up and back towards
    /// the robot, go to the park pose. Tool down, tilted 20° towards the robot (roll −160°).
    A,
    /// Wastebin: a 0.40 m tall bin on the floor, rim centre at (−0.08, −0.42, −0.10) m. From
    /// a rest pose on the right, go 0.25 m left of and 0.22 m above the rim, swoop down (a
    /// quarter ellipse) to arrive horizontally at the rim ("grip", no dwell), lift the bin
    /// straight up into an arch 0.25 m high and put it down 0.22 m further right, swoop off
    /// the rim horizontally and up ("release"), go to the park pose. In the x–z plane the
    /// hand draws a "W", whose branches meet only at its corners. Tool as in A.
    B,
    /// A U in the vertical plane y = −0.62 m: 0.40 m wide, from z = 0.62 m down 0.27 m, round
    /// a half circle of radius 0.20 m (bottom at z = 0.15 m) and up again; tool pointing
    /// forward and 30° up (roll 60°). Rest poses far to the left before and far to the right
    /// after are mirror images.
    C,
    /// A figure 8 in the plane y = −0.62 m, `x = 0.15·sin 2φ`, `z = 0.40 + 0.20·sin φ` m,
    /// φ from π/2 (top) once round: the centre (0, −0.62, 0.40) m is crossed twice and the
    /// drawing ends at its top, where it began. Tool as in C.
    D,
    /// Beckoning, defined in joint space: raise the hand to `(0, 5, 80, 0, 30, 0)°`, then
    /// four strokes, each a closed loop that curls E1 by +16° and W1 by +40° (to
    /// `(0, 5, 96, 0, 70, 0)°`) while W2 twists out by up to 15° and back, returning to the
    /// raised pose — the same loop four times — then lower the hand.
    E,
    /// A shape of the planar family ([`PlanarShape`]), drawn in two joints.
    Planar(PlanarShape),
}

/// The planar family (DESIGN §14: "shapes with sharp corners and long straight strokes,
/// such as handwriting drawn in two joints"): letters and strokes drawn in joint space in
/// **S2 and E1** alone — the PA10 as a planar two-link arm, the hand moving in a vertical
/// plane — about the centre `(0, 20, 95, 0, 50, 0)°`. There S2 stays within 5–35° (limit
/// ±91°), E1 within 80–110° (limit ±137°, singular at 0) and W1 at 50° (singular at 0), so
/// that even starts a quarter of the extent away stay far from limits and singularities.
///
/// On an arm other than the PA10-6C the shapes are carried over like every task (see
/// [`TaskId`], "Other arms"): with two or more joints, in the joints that follow S2 and E1.
///
/// Each shape spans 10–30° per joint at scale 1 (so with a path scale anything), is drawn
/// from its first point to its last without an approach leg, and ends at its own goal,
/// common to its takes. Straight legs meet in sharp corners (blends of 0.5° of joint arc);
/// under the relative variation each leg is a stroke of its own, starting and ending at
/// rest. Cruise 40°/s. In shape coordinates (x: S2, y: E1, degrees, before centring):
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PlanarShape {
    /// ∠: from (24, 24) down the diagonal to (0, 0), then along to (26, 0) — a 45° corner.
    Angle,
    /// N: up, diagonally down, up: (0, 0) → (0, 26) → (18, 0) → (18, 26).
    N,
    /// S: two bowls of radius 7 in one stroke, from the upper one's right side over the
    /// top, through the middle, round the lower one to its left side (14 × 28).
    S,
    /// W: four strokes, (0, 24) → (6, 0) → (12, 16) → (18, 0) → (24, 24).
    W,
    /// An Archimedean spiral inwards, radius 13° to 1.5° over 2¼ turns (turns 5° apart,
    /// never crossing).
    Spiral,
    /// A hook (J): a long stroke down (14, 26) → (14, 7), then a half circle of radius 7 to
    /// (0, 7).
    Hook,
    /// L: (0, 26) → (0, 0) → (16, 0).
    L,
    /// Z: (0, 22) → (22, 22) → (0, 0) → (22, 0).
    Z,
    /// A zigzag of six strokes 16° high, 5° apart along x, from (0, 0) to (30, 0).
    Zigzag,
}

impl PlanarShape {
    /// The whole family, in order.
    pub const ALL: [Self; 9] = [
        Self::Angle,
        Self::N,
        Self::S,
        Self::W,
        Self::Spiral,
        Self::Hook,
        Self::L,
        Self::Z,
        Self::Zigzag,
    ];

    /// The shape's name, as `--task planar:NAME` takes it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Angle => "angle",
            Self::N => "N",
            Self::S => "S",
            Self::W => "W",
            Self::Spiral => "spiral",
            Self::Hook => "hook",
            Self::L => "L",
            Self::Z => "Z",
            Self::Zigzag => "zigzag",
        }
    }
}

impl TaskId {
    /// The paper's tasks and D and E, in order (not the planar family).
    pub const ALL: [Self; 5] = [Self::A, Self::B, Self::C, Self::D, Self::E];

    /// The planar family as tasks ([`PlanarShape::ALL`]).
    pub fn planar_family() -> Vec<Self> {
        PlanarShape::ALL.into_iter().map(Self::Planar).collect()
    }

    /// A comma-separated list of tasks: letters, `planar:NAME` (or the bare shape name),
    /// and `planar` for the whole family.
    pub fn parse_list(s: &str) -> Result<Vec<Self>, ParseTaskIdError> {
        let mut out = Vec::new();
        for item in s.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            if item.eq_ignore_ascii_case("planar") {
                out.extend(Self::planar_family());
            } else {
                out.push(item.parse()?);
            }
        }
        Ok(out)
    }

    /// A one-line description.
    pub fn description(self) -> &'static str {
        match self {
            Self::A => "reach above a table, push an object aside, park",
            Self::B => "lift a wastebin from the floor and place it back",
            Self::C => "draw a U in the air",
            Self::D => "draw a figure 8 in the air",
            Self::E => "beckon (recurring motion)",
            Self::Planar(_) => "a planar shape drawn in S2 and E1",
        }
    }
}

impl fmt::Display for TaskId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Self::A => "A",
            Self::B => "B",
            Self::C => "C",
            Self::D => "D",
            Self::E => "E",
            Self::Planar(shape) => return write!(f, "planar:{}", shape.name()),
        };
        f.write_str(s)
    }
}

/// The text is not a task letter.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "unknown task `{0}` (expected one of A, B, C, D, E, planar:NAME with NAME one of angle, N, S, W, spiral, hook, L, Z, zigzag)"
)]
pub struct ParseTaskIdError(pub String);

impl FromStr for TaskId {
    type Err = ParseTaskIdError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        let name = t
            .strip_prefix("planar:")
            .or_else(|| t.strip_prefix("PLANAR:"))
            .unwrap_or(t);
        // Shape names match whatever the case: none is a task letter (A–E).
        if let Some(shape) = PlanarShape::ALL
            .into_iter()
            .find(|p| p.name().eq_ignore_ascii_case(name))
        {
            return Ok(Self::Planar(shape));
        }
        match t.to_ascii_uppercase().as_str() {
            "A" => Ok(Self::A),
            "B" => Ok(Self::B),
            "C" => Ok(Self::C),
            "D" => Ok(Self::D),
            "E" => Ok(Self::E),
            _ => Err(ParseTaskIdError(s.to_owned())),
        }
    }
}

/// What to generate: a task, its sequence id, and how to record it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    /// The task.
    pub task: TaskId,
    /// The `seq_id` of every sample.
    pub seq_id: u32,
    /// Seed of the sampling jitter and the sensor noise; same seed, same trajectory.
    pub seed: u64,
    /// Standard deviation of the Gaussian sensor noise on each joint, in degrees; 0 for a
    /// noise-free trajectory. Timing does not depend on it.
    pub noise_sigma_deg: f64,
    /// Sampling rate range `[min, max]` in Hz; each clock interval is uniform in
    /// `[1/max, 1/min]` seconds.
    pub rate_hz: [f64; 2],
    /// The recorder's dead-band: a clock sample is kept only when the (measured) joints moved
    /// at least this far (Euclidean, degrees) since the last kept sample; the first and the
    /// final sample are always kept. 0 keeps every clock sample.
    pub min_step_deg: f64,
    /// Human-like variation of start, speed and shape (`None`: the task as planned).
    pub variation: Option<Variation>,
    /// The task's joint path scaled about its goal (its last planned point) by this factor,
    /// in (0, [`TaskSpec::MAX_SCALE`]]: `q' = goal + scale·(q − goal)`; 1 is the task as
    /// planned. See [`TaskSpec::with_scale`].
    pub scale: f64,
}

impl TaskSpec {
    /// Default sensor noise: 0.02° per joint.
    pub const DEFAULT_NOISE_SIGMA_DEG: f64 = 0.02;
    /// The paper's sampling rate range, 6–10 Hz.
    pub const DEFAULT_RATE_HZ: [f64; 2] = [6.0, 10.0];
    /// Default recording dead-band, degrees.
    pub const DEFAULT_MIN_STEP_DEG: f64 = 2.0;
    /// The largest path scale, [`TaskSpec::with_scale`].
    pub const MAX_SCALE: f64 = 10.0;

    /// A spec with `seq_id` 0, seed 0, the default noise, the paper's rate range and the
    /// default dead-band.
    pub fn new(task: TaskId) -> Self {
        Self {
            task,
            seq_id: 0,
            seed: 0,
            noise_sigma_deg: Self::DEFAULT_NOISE_SIGMA_DEG,
            rate_hz: Self::DEFAULT_RATE_HZ,
            min_step_deg: Self::DEFAULT_MIN_STEP_DEG,
            variation: None,
            scale: 1.0,
        }
    }

    /// With this sequence id.
    pub fn with_seq_id(self, seq_id: u32) -> Self {
        Self { seq_id, ..self }
    }

    /// With this seed.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// With this sensor noise (degrees, standard deviation).
    pub fn with_noise_sigma_deg(self, noise_sigma_deg: f64) -> Self {
        Self {
            noise_sigma_deg,
            ..self
        }
    }

    /// With this sampling rate range (Hz).
    pub fn with_rate_hz(self, min_hz: f64, max_hz: f64) -> Self {
        Self {
            rate_hz: [min_hz, max_hz],
            ..self
        }
    }

    /// With this recording dead-band (degrees; 0 keeps every clock sample).
    pub fn with_min_step_deg(self, min_step_deg: f64) -> Self {
        Self {
            min_step_deg,
            ..self
        }
    }

    /// With the joint path scaled about the task's goal by `scale`, in
    /// (0, [`TaskSpec::MAX_SCALE`]]: every recorded state is `goal + scale·(q − goal)`,
    /// where q is the state the unscaled take would have had at that instant.
    ///
    /// The take is planned, varied and timed unscaled, and scaled as it is sampled, before
    /// sensor noise: so a scaled take lasts as long as the unscaled one (a person draws a
    /// small letter in about the time of a large one, not five times faster), its samples
    /// fall at the same instants, its variation scales with it, and the sensor noise stays
    /// absolute (it is the sensor's, not the motion's). Joint speeds scale by `scale`, so
    /// above 1 a take can exceed the arm's speed limits; a scaled take that leaves the
    /// joint limits is refused ([`TaskError::ScaledOutOfLimits`]) rather than clamped,
    /// which would change its shape. The recorder's dead-band ([`TaskSpec::min_step_deg`])
    /// is absolute too; at a fixed rate it is 0.
    pub fn with_scale(self, scale: f64) -> Self {
        Self { scale, ..self }
    }

    /// With this human-like variation (see [`Variation`]).
    pub fn with_variation(self, variation: Variation) -> Self {
        Self {
            variation: Some(variation),
            ..self
        }
    }

    /// `n` demonstrations of the task, as a person gives them: demonstration k (from 0) has
    /// `seq_id + k`, recording seed `seed + k` (its own jitter and noise) and its own
    /// variation of start, speed and shape — this spec's [`Variation`] (or the default one
    /// with seed 0) with a seed derived from its seed and k.
    pub fn generate_demos(&self, arm: &ArmModel, n: u32) -> Result<Vec<Trajectory>, TaskError> {
        let base = self.variation.unwrap_or_else(|| Variation::new(0));
        (0..n)
            .map(|k| {
                let variation = Variation {
                    seed: mix(base.seed, u64::from(k)),
                    ..base
                };
                self.with_seq_id(self.seq_id.wrapping_add(k))
                    .with_seed(self.seed.wrapping_add(u64::from(k)))
                    .with_variation(variation)
                    .generate(arm)
            })
            .collect()
    }

    /// Plans the task on `arm` and records it.
    pub fn generate(&self, arm: &ArmModel) -> Result<Trajectory, TaskError> {
        let [min_hz, max_hz] = self.rate_hz;
        if !(min_hz.is_finite() && max_hz.is_finite() && min_hz > 0.0 && min_hz <= max_hz) {
            return Err(TaskError::InvalidRate { min_hz, max_hz });
        }
        if !(self.noise_sigma_deg.is_finite() && self.noise_sigma_deg >= 0.0) {
            return Err(TaskError::InvalidNoise {
                sigma_deg: self.noise_sigma_deg,
            });
        }
        if !(self.min_step_deg.is_finite() && self.min_step_deg >= 0.0) {
            return Err(TaskError::InvalidMinStep {
                min_step_deg: self.min_step_deg,
            });
        }
        if !(self.scale.is_finite() && self.scale > 0.0 && self.scale <= Self::MAX_SCALE) {
            return Err(TaskError::InvalidScale { scale: self.scale });
        }
        if let Some(v) = &self.variation
            && !v.is_valid()
        {
            return Err(TaskError::InvalidVariation { variation: *v });
        }
        let mut plan = plan_task(arm, self.task)?;
        if let Some(v) = &self.variation {
            v.deform(arm, &mut plan.nodes);
            if v.relative.is_none() {
                plan.law.cruise_deg_s *= v.speed_factor();
            }
        }
        let timed = TimedPath::new(arm, &plan.nodes, &plan.corners, &plan.law);
        check_range(arm, self.task, timed.nodes())?;
        check_scaled(arm, self.task, self.scale, timed.nodes())?;
        let profile = self.variation.as_ref().and_then(|v| {
            // The relative model's strokes end at the planned corners, found on the timed
            // (blended, respaced) path at the same fraction of arc length.
            let arc = arc_fractions(&plan.nodes);
            let breaks: Vec<f64> = plan
                .corners
                .iter()
                .filter_map(|&c| arc.get(c).copied())
                .collect();
            v.stroke_profile(arm, timed.nodes(), &breaks, timed.duration_s())
        });
        match (&self.variation, profile) {
            (_, Some(profile)) => {
                let by_arc = timed.by_arc();
                record(arm, &by_arc, self, profile.duration_s(), |t| {
                    profile.arc_at(t)
                })
            }
            (Some(v), None) => {
                let total = timed.duration_s();
                record(arm, &timed, self, total, v.time_warp(total))
            }
            (None, None) => record(arm, &timed, self, timed.duration_s(), |t| t),
        }
    }
}

/// Why a task could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// A recorded state does not fit the arm's joints. Not expected: the planner works in
    /// the arm's own joints.
    #[error("a recorded state does not fit the arm's {found} joints")]
    WrongDof {
        /// The arm's joint count.
        found: usize,
    },
    /// The sampling rate range is not `0 < min ≤ max` (finite).
    #[error("invalid sampling rate range [{min_hz}, {max_hz}] Hz")]
    InvalidRate {
        /// Lower rate given.
        min_hz: f64,
        /// Upper rate given.
        max_hz: f64,
    },
    /// The noise standard deviation is negative or not finite.
    #[error("invalid noise standard deviation {sigma_deg} deg")]
    InvalidNoise {
        /// The value given.
        sigma_deg: f64,
    },
    /// The dead-band is negative or not finite.
    #[error("invalid recording dead-band {min_step_deg} deg")]
    InvalidMinStep {
        /// The value given.
        min_step_deg: f64,
    },
    /// The path scale is not in (0, [`TaskSpec::MAX_SCALE`]].
    #[error("invalid path scale {scale} (expected a factor in (0, 10])")]
    InvalidScale {
        /// The value given.
        scale: f64,
    },
    /// Scaled about its goal, the task's path leaves a joint's limits.
    #[error(
        "task {task} scaled by {scale}: joint {joint} reaches {value_deg:.1} deg, outside its limits"
    )]
    ScaledOutOfLimits {
        /// The task.
        task: TaskId,
        /// The scale.
        scale: f64,
        /// Joint index, from 0.
        joint: usize,
        /// The offending value.
        value_deg: f64,
    },
    /// A variation amount is negative, not finite or beyond its range.
    #[error("invalid variation {variation:?}")]
    InvalidVariation {
        /// The variation given.
        variation: Variation,
    },
    /// The arm cannot follow the task's path (out of reach or blocked by a joint limit).
    #[error("task {task}: {step}")]
    Unreachable {
        /// The task.
        task: TaskId,
        /// Which part of the task.
        step: &'static str,
        /// What the IK reported.
        source: IkError,
    },
    /// The planned path leaves the memory's quantisation range (±185° for a DH arm, the
    /// joint's limits for a URDF arm: [`ArmModel::memory_joint_ranges`]).
    #[error(
        "task {task}: joint {joint} reaches {value_deg:.1}, outside the memory's range [{min}, {max}]"
    )]
    OutOfRange {
        /// The task.
        task: TaskId,
        /// Joint index, from 0.
        joint: usize,
        /// The offending value (degrees, or millimetres for a prismatic joint).
        value_deg: f64,
        /// The range's lower end.
        min: f64,
        /// The range's upper end.
        max: f64,
    },
}

// ---------------------------------------------------------------------------------------------
// Geometry (documented on `TaskId`).

/// Where A and B end: elbow folded, hand 0.33 m in front of the base at z = 0.49 m.
const PARK: Slots = six([0.0, -10.0, 125.0, 0.0, 85.0, 0.0]);
/// Table top height; the hand pushes 5 cm above it.
const TABLE_Z: f64 = 0.22;
/// Floor height (the PA10 base plate is 0.50 m above the floor).
const FLOOR_Z: f64 = -0.50;
/// Wastebin: 0.40 m tall, rim centre straight in front at 0.42 m.
const BIN_RIM: [f64; 3] = [-0.08, -0.42, FLOOR_Z + 0.40];
/// Tool orientation of A and B: pointing down, tilted 20° towards the robot. (Tilting it
/// forward instead would bring W1 close to its singular zero.)
const DOWN_RPY: [f64; 3] = [-160.0, 0.0, 0.0];
/// Tool orientation of C and D: pointing forward and 30° up. (Pointing straight forward
/// would align the tool with the forearm, W1 = 0.)
const DRAW_RPY: [f64; 3] = [60.0, 0.0, 0.0];
/// Drawing plane (y) and reference height of the drawings.
const DRAW_Y: f64 = -0.62;
const DRAW_Z: f64 = 0.40;

/// The time law of every task but its cruise speed (see `TaskId`, "Timing").
fn law(cruise_deg_s: f64) -> TimeLaw {
    TimeLaw {
        cruise_deg_s,
        speed_margin: 0.8,
        accel_deg_s2: 450.0,
        normal_accel_deg_s2: 1500.0,
        blend_deg: 10.0,
    }
}

fn iso(xyz: [f64; 3], rpy_deg: [f64; 3]) -> Isometry3<f64> {
    Pose::new(xyz, rpy_deg).to_isometry()
}

// ---------------------------------------------------------------------------------------------
// Planning.

type PathFn = Box<dyn Fn(f64) -> Isometry3<f64>>;

/// A task's joint path before timing: nodes, the node indices where legs join (to be
/// blended), and the time law.
struct Plan {
    nodes: Vec<Slots>,
    corners: Vec<usize>,
    law: TimeLaw,
}

/// IK solutions per Cartesian leg (at least); fine enough that linear interpolation between
/// them stays on the Cartesian path to well under a millimetre.
const GRID: usize = 200;
/// Spacing of the points of a joint-space leg, degrees.
const JOINT_LEG_SPACING_DEG: f64 = 0.25;

fn ik_opts() -> IkOptions {
    IkOptions {
        position_tolerance_m: 1e-7,
        orientation_tolerance_deg: 1e-5,
        ..IkOptions::default()
    }
}

struct Planner<'a> {
    arm: &'a ArmModel,
    task: TaskId,
    nodes: Vec<Slots>,
    corners: Vec<usize>,
}

impl<'a> Planner<'a> {
    fn new(arm: &'a ArmModel, task: TaskId, start: Slots) -> Self {
        Self {
            arm,
            task,
            nodes: vec![start],
            corners: Vec::new(),
        }
    }

    fn q(&self) -> Slots {
        // `nodes` starts with the start pose and only grows.
        self.nodes.last().copied().unwrap_or([0.0; MAX_JOINTS])
    }

    fn ik(
        &self,
        step: &'static str,
        target: &Isometry3<f64>,
        seed: &Slots,
    ) -> Result<Slots, TaskError> {
        self.arm
            .ik_isometry(target, seed, &ik_opts())
            .map(|q| joint_slots(&q))
            .map_err(|source| TaskError::Unreachable {
                task: self.task,
                step,
                source,
            })
    }

    fn pose(&self) -> Isometry3<f64> {
        // The nodes are the arm's joints in their slots, so this cannot fail.
        self.arm
            .fk_isometry(&self.q())
            .unwrap_or_else(|_| Isometry3::identity())
    }

    /// Appends a leg (its points after the current one); the junction becomes a corner.
    fn push_leg(&mut self, points: impl IntoIterator<Item = Slots>) {
        if self.nodes.len() > 1 {
            self.corners.push(self.nodes.len() - 1);
        }
        self.nodes.extend(points);
    }

    /// A straight joint-space move.
    fn joint_to(&mut self, to: Slots) {
        let from = self.q();
        let n = (joint_distance(&from, &to) / JOINT_LEG_SPACING_DEG).ceil() as usize;
        let n = n.max(1);
        self.push_leg((1..=n).map(|k| {
            let f = k as f64 / n as f64;
            std::array::from_fn(|i| from[i] + (to[i] - from[i]) * f)
        }));
    }

    /// A joint-space move to the IK solution of `target`, found from `guess`.
    fn joint_to_pose(
        &mut self,
        step: &'static str,
        target: [f64; 3],
        rpy: [f64; 3],
        guess: Slots,
    ) -> Result<(), TaskError> {
        let q = self.ik(step, &iso(target, rpy), &guess)?;
        self.joint_to(q);
        Ok(())
    }

    /// A Cartesian path starting at the current tool pose, `path(0)`, ending at `path(1)`.
    fn path(&mut self, step: &'static str, path: &PathFn) -> Result<(), TaskError> {
        let mut q = self.q();
        let mut points = Vec::with_capacity(GRID);
        for k in 1..GRID {
            let s = k as f64 / (GRID - 1) as f64;
            q = self.ik(step, &path(s), &q)?;
            points.push(q);
        }
        self.push_leg(points);
        Ok(())
    }

    /// A straight line (position) with a slerp (orientation) to `to`.
    fn line_to(
        &mut self,
        step: &'static str,
        to: [f64; 3],
        rpy: [f64; 3],
    ) -> Result<(), TaskError> {
        let a = self.pose();
        let b = iso(to, rpy);
        let path: PathFn = Box::new(move |s| a.lerp_slerp(&b, s));
        self.path(step, &path)
    }

    /// A joint-space curve `f(u)`, u ∈ [0, 1], starting at the current joints.
    fn joint_curve(&mut self, f: impl Fn(f64) -> Slots, points: usize) {
        self.push_leg((1..=points).map(|k| f(k as f64 / points as f64)));
    }

    fn finish(self, cruise_deg_s: f64) -> Plan {
        Plan {
            nodes: self.nodes,
            corners: self.corners,
            law: law(cruise_deg_s),
        }
    }
}

/// The task's joint path on `arm`: planned on the arm itself when it is the PA10-6C
/// ([`has_pa10_kinematics`]), otherwise planned on the PA10-6C and carried over
/// ([`carry_over`]).
fn plan_task(arm: &ArmModel, task: TaskId) -> Result<Plan, TaskError> {
    if has_pa10_kinematics(arm) {
        return plan_native(arm, task);
    }
    let pa10 = ArmModel::pa10_6c();
    let plan = plan_native(&pa10, task)?;
    Ok(carry_over(&pa10, arm, plan))
}

/// Whether the tasks are planned on `arm` as designed: it has six joints and the PA10-6C's
/// forward kinematics (the built-in model, its URDF, or a copy with other limits or names),
/// checked at configurations spread over the joint space. The tasks' targets are places in
/// the PA10-6C's workspace, and its IK seeds are PA10-6C joint values; on another six-joint
/// arm they would be out of reach or reached in some other way.
pub fn has_pa10_kinematics(arm: &ArmModel) -> bool {
    const PROBES: [[f64; 6]; 4] = [
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [30.0, -45.0, 100.0, 20.0, 60.0, -90.0],
        [-120.0, 70.0, -30.0, -150.0, -100.0, 170.0],
        [75.0, 15.0, 135.0, 90.0, 25.0, 40.0],
    ];
    let pa10 = ArmModel::pa10_6c();
    arm.dof() == TASK_JOINTS
        && PROBES
            .iter()
            .all(|q| match (arm.fk_isometry(q), pa10.fk_isometry(q)) {
                (Ok(a), Ok(b)) => {
                    (a.translation.vector - b.translation.vector).norm() < 1e-6
                        && a.rotation.angle_to(&b.rotation) < 1e-6
                }
                _ => false,
            })
}

/// Which PA10-6C joint each joint of an arm of `dof` joints follows when a task is carried
/// over (`None`: held still). The PA10-6C's joints are S1 (base turn), S2 (shoulder), E1
/// (elbow), E2 (forearm roll), W1 (wrist bend), W2 (flange roll). Fewer joints keep the ones
/// that move the most: one joint follows S2, two follow S2 and E1 (so the planar family is
/// drawn as on the PA10), three S1, S2 and E1, four add W1, five W2. Seven joints are taken
/// to be the shoulder–elbow–wrist layout of the Franka Panda and the KUKA iiwa: S1, S2, an
/// upper-arm roll held still, E1, E2, W1, W2; an eighth joint is held still too.
fn carried_joints(dof: usize) -> [Option<usize>; MAX_JOINTS] {
    let table: &[Option<usize>] = match dof {
        1 => &[Some(1)],
        2 => &[Some(1), Some(2)],
        3 => &[Some(0), Some(1), Some(2)],
        4 => &[Some(0), Some(1), Some(2), Some(4)],
        5 => &[Some(0), Some(1), Some(2), Some(4), Some(5)],
        6 => &[Some(0), Some(1), Some(2), Some(3), Some(4), Some(5)],
        _ => &[
            Some(0),
            Some(1),
            None,
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            None,
        ],
    };
    let mut out = [None; MAX_JOINTS];
    for (o, t) in out.iter_mut().zip(table).take(dof) {
        *o = *t;
    }
    out
}

/// A PA10-6C plan carried over to `arm`, joint by joint ([`carried_joints`]): each joint
/// goes through the same fraction of its own range (its limits, within what the memory
/// holds: ±185° for a DH arm) as the PA10-6C joint it follows does of the PA10-6C's, and a
/// joint that follows none holds the middle of its range. So the path
/// stays within the arm's limits and keeps its shape in joint space — its corners, its
/// crossings (D), its repeated loops (E) — while the Cartesian meaning of A–D (the table,
/// the bin, the drawing plane) is the PA10-6C's and does not carry over. Corners and time
/// law are kept.
fn carry_over(pa10: &ArmModel, arm: &ArmModel, plan: Plan) -> Plan {
    let from = pa10.joints();
    let map = carried_joints(arm.dof());
    let to = arm.usable_ranges();
    let nodes = plan
        .nodes
        .iter()
        .map(|q| {
            let mut out = [0.0; MAX_JOINTS];
            for ((o, &(lo, hi)), source) in out.iter_mut().zip(&to).zip(map) {
                let fraction = source
                    .and_then(|i| Some((q.get(i)?, from.get(i)?)))
                    .map_or(0.5, |(v, p)| (v - p.min_deg) / (p.max_deg - p.min_deg));
                *o = lo + fraction * (hi - lo);
            }
            out
        })
        .collect();
    Plan { nodes, ..plan }
}

fn plan_native(arm: &ArmModel, task: TaskId) -> Result<Plan, TaskError> {
    match task {
        TaskId::A => plan_a(arm),
        TaskId::B => plan_b(arm),
        TaskId::C => plan_c(arm),
        TaskId::D => plan_d(arm),
        TaskId::E => Ok(plan_e(arm)),
        TaskId::Planar(shape) => Ok(plan_planar(arm, shape)),
    }
}

/// A: table push, from a rest pose on the left to the park pose.
fn plan_a(arm: &ArmModel) -> Result<Plan, TaskError> {
    let mut p = Planner::new(arm, TaskId::A, six([-95.0, -15.0, 125.0, 0.0, 90.0, 60.0]));
    let (y, hover, touch) = (-0.55, TABLE_Z + 0.25, TABLE_Z + 0.05);
    let (x0, x1) = (-0.30, 0.30);
    p.joint_to_pose(
        "reach above the table",
        [x0, y, hover],
        DOWN_RPY,
        six([-25.0, 20.0, 100.0, 0.0, 80.0, 0.0]),
    )?;
    p.line_to("lower to the table", [x0, y, touch], DOWN_RPY)?;
    p.line_to("push aside", [x1, y, touch], DOWN_RPY)?;
    p.line_to("lift off", [x1, y, touch + 0.20], DOWN_RPY)?;
    p.line_to("withdraw", [x1 - 0.15, y + 0.10, touch + 0.33], DOWN_RPY)?;
    p.joint_to(PARK);
    Ok(p.finish(60.0))
}

/// B: wastebin, from a rest pose on the right to the park pose. In the x–z plane the hand
/// draws a "W": a swoop down onto the rim, an arch up and over to the place spot, a swoop
/// back up, so that no branch comes close to another except where two meet at a corner.
fn plan_b(arm: &ArmModel) -> Result<Plan, TaskError> {
    let mut p = Planner::new(arm, TaskId::B, six([50.0, -5.0, 120.0, 0.0, 85.0, 0.0]));
    let [x, y, rim] = BIN_RIM;
    let (reach_x, reach_z) = (0.25, 0.22);
    let (carry, lift) = (0.22, 0.25);
    let rot = iso([0.0; 3], DOWN_RPY).rotation;
    let at = move |xs: f64, zs: f64| Isometry3::from_parts(Translation3::new(xs, y, zs), rot);
    p.joint_to_pose(
        "above the bin",
        [x - reach_x, y, rim + reach_z],
        DOWN_RPY,
        six([-15.0, 40.0, 110.0, 0.0, 50.0, 0.0]),
    )?;
    // Down, curving to arrive horizontally at the rim ("grip").
    let swoop_in: PathFn = Box::new(move |s| {
        let a = PI / 2.0 * s;
        at(x - reach_x * a.cos(), rim + reach_z * (1.0 - a.sin()))
    });
    p.path("swoop down onto the rim", &swoop_in)?;
    // Straight up, over and straight down.
    let arch: PathFn = Box::new(move |s| {
        at(
            x + carry * (1.0 - (PI * s).cos()) / 2.0,
            rim + lift * (PI * s).sin(),
        )
    });
    p.path("lift and put down", &arch)?;
    // Off the rim horizontally ("release"), curving up.
    let swoop_out: PathFn = Box::new(move |s| {
        let a = PI / 2.0 * s;
        at(
            x + carry + reach_x * a.sin(),
            rim + reach_z * (1.0 - a.cos()),
        )
    });
    p.path("swoop up off the rim", &swoop_out)?;
    p.joint_to(PARK);
    Ok(p.finish(60.0))
}

/// C: the U, in the plane y = DRAW_Y: left arm down, half circle, right arm up.
fn plan_c(arm: &ArmModel) -> Result<Plan, TaskError> {
    let mut p = Planner::new(arm, TaskId::C, six([-80.0, 0.0, 115.0, 0.0, -55.0, -60.0]));
    let r = 0.20;
    let top = DRAW_Z + 0.22;
    let centre_z = DRAW_Z - 0.05;
    let straight = top - centre_z;
    // Parametrised by arc length.
    let total = 2.0 * straight + PI * r;
    let rot = iso([0.0; 3], DRAW_RPY).rotation;
    let u_path: PathFn = Box::new(move |s| {
        let l = s * total;
        let (x, z) = if l <= straight {
            (-r, top - l)
        } else if l <= straight + PI * r {
            let a = (l - straight) / r;
            (-r * a.cos(), centre_z - r * a.sin())
        } else {
            (r, centre_z + (l - straight - PI * r))
        };
        Isometry3::from_parts(Translation3::new(x, DRAW_Y, z), rot)
    });
    p.joint_to_pose(
        "start of the U",
        [-r, DRAW_Y, top],
        DRAW_RPY,
        six([-15.0, 20.0, 100.0, 0.0, -60.0, 0.0]),
    )?;
    p.path("draw the U", &u_path)?;
    p.joint_to(six([80.0, 0.0, 115.0, 0.0, -55.0, 60.0]));
    Ok(p.finish(60.0))
}

/// D: the 8, `x = w·sin 2φ`, `z = DRAW_Z + h·sin φ` for φ from π/2 (top) once round, so the
/// centre (φ = π and 2π) is crossed twice and the drawing ends where it began.
fn plan_d(arm: &ArmModel) -> Result<Plan, TaskError> {
    let mut p = Planner::new(
        arm,
        TaskId::D,
        six([-50.0, -10.0, 120.0, 0.0, -50.0, -45.0]),
    );
    let (w, h) = (0.15, 0.20);
    let rot = iso([0.0; 3], DRAW_RPY).rotation;
    let eight: PathFn = Box::new(move |s| {
        let phi = PI / 2.0 + TAU * s;
        Isometry3::from_parts(
            Translation3::new(w * (2.0 * phi).sin(), DRAW_Y, DRAW_Z + h * phi.sin()),
            rot,
        )
    });
    p.joint_to_pose(
        "top of the 8",
        [0.0, DRAW_Y, DRAW_Z + h],
        DRAW_RPY,
        six([0.0, 20.0, 100.0, 0.0, -60.0, 0.0]),
    )?;
    p.path("draw the 8", &eight)?;
    p.joint_to(six([50.0, -10.0, 120.0, 0.0, -50.0, 45.0]));
    Ok(p.finish(60.0))
}

/// E: beckoning, a gesture and therefore planned in joint space: raise the hand, curl elbow
/// and wrist in four identical loops, lower the hand.
fn plan_e(arm: &ArmModel) -> Plan {
    let raised = six([0.0, 5.0, 80.0, 0.0, 30.0, 0.0]);
    let mut p = Planner::new(arm, TaskId::E, six([0.0, -25.0, 120.0, 0.0, 60.0, 0.0]));
    p.joint_to(raised);
    let cycles = 4;
    let loop_at = move |u: f64| -> Slots {
        let phi = TAU * f64::from(cycles) * u;
        let curl = (1.0 - phi.cos()) / 2.0;
        let mut q = raised;
        q[2] += 16.0 * curl;
        q[4] += 40.0 * curl;
        q[5] += 15.0 * phi.sin();
        q
    };
    p.joint_curve(loop_at, 400 * cycles as usize);
    p.joint_to(six([0.0, -20.0, 125.0, 0.0, 55.0, 0.0]));
    p.finish(60.0)
}

// ---------------------------------------------------------------------------------------------
// The planar family (documented on `PlanarShape`).

/// Where every planar shape is centred: S2 20°, E1 95°, the rest still (W1 50°, far from
/// its singular 0).
const PLANAR_CENTRE: Slots = six([0.0, 20.0, 95.0, 0.0, 50.0, 0.0]);
/// The two joints a planar shape is drawn in: S2 (x) and E1 (y).
const PLANAR_JOINTS: [usize; 2] = [1, 2];
/// Cruise speed of a planar shape, °/s (a hand writing a letter, not a brisk teach-in).
const PLANAR_CRUISE_DEG_S: f64 = 40.0;
/// Corner blend of a planar shape, degrees of joint arc: small, so corners stay sharp.
const PLANAR_BLEND_DEG: f64 = 0.5;

/// One leg of a planar shape, in shape coordinates (degrees).
enum Stroke2 {
    /// A straight line to this point.
    To([f64; 2]),
    /// A curve `f(u)`, u ∈ [0, 1], from the current point (`f(0)`) to `f(1)`; about this
    /// long, degrees.
    Curve(Box<dyn Fn(f64) -> [f64; 2]>, f64),
}

/// A shape's first point, its legs, and its bounding box (width, height), degrees.
fn planar_geometry(shape: PlanarShape) -> ([f64; 2], Vec<Stroke2>, [f64; 2]) {
    use Stroke2::{Curve, To};
    let arc = |c: [f64; 2], r: f64, a0: f64, a1: f64| -> Box<dyn Fn(f64) -> [f64; 2]> {
        Box::new(move |u: f64| {
            let a = a0 + (a1 - a0) * u;
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
    };
    match shape {
        PlanarShape::Angle => (
            [24.0, 24.0],
            vec![To([0.0, 0.0]), To([26.0, 0.0])],
            [26.0, 24.0],
        ),
        PlanarShape::L => (
            [0.0, 26.0],
            vec![To([0.0, 0.0]), To([16.0, 0.0])],
            [16.0, 26.0],
        ),
        PlanarShape::N => (
            [0.0, 0.0],
            vec![To([0.0, 26.0]), To([18.0, 0.0]), To([18.0, 26.0])],
            [18.0, 26.0],
        ),
        PlanarShape::Z => (
            [0.0, 22.0],
            vec![To([22.0, 22.0]), To([0.0, 0.0]), To([22.0, 0.0])],
            [22.0, 22.0],
        ),
        PlanarShape::W => (
            [0.0, 24.0],
            vec![
                To([6.0, 0.0]),
                To([12.0, 16.0]),
                To([18.0, 0.0]),
                To([24.0, 24.0]),
            ],
            [24.0, 24.0],
        ),
        PlanarShape::Zigzag => (
            [0.0, 0.0],
            (1..=6)
                .map(|k| To([5.0 * f64::from(k), if k % 2 == 1 { 16.0 } else { 0.0 }]))
                .collect(),
            [30.0, 16.0],
        ),
        PlanarShape::S => {
            // Upper bowl counter-clockwise from its right side over the top down to the
            // middle, lower bowl clockwise from the middle round the right and the bottom
            // to its left side: one stroke.
            let r = 7.0;
            let upper = arc([7.0, 21.0], r, 0.0, 1.5 * PI);
            let lower = arc([7.0, 7.0], r, 0.5 * PI, -PI);
            let s: Box<dyn Fn(f64) -> [f64; 2]> = Box::new(move |u: f64| {
                if u <= 0.5 {
                    upper(2.0 * u)
                } else {
                    lower(2.0 * u - 1.0)
                }
            });
            ([14.0, 21.0], vec![Curve(s, 3.0 * PI * r)], [14.0, 28.0])
        }
        PlanarShape::Hook => {
            let r = 7.0;
            (
                [14.0, 26.0],
                vec![To([14.0, 7.0]), Curve(arc([7.0, 7.0], r, 0.0, -PI), PI * r)],
                [14.0, 26.0],
            )
        }
        PlanarShape::Spiral => {
            // Archimedean, inwards from a radius of 13° to 1.5° over 2¼ turns: its turns
            // are 5° apart, so it never crosses itself.
            let turns = 2.25;
            let (r0, r1) = (13.0, 1.5);
            let phi_max = TAU * turns;
            let spiral: Box<dyn Fn(f64) -> [f64; 2]> = Box::new(move |u: f64| {
                let phi = phi_max * u;
                let r = r0 + (r1 - r0) * u;
                [13.0 + r * phi.cos(), 13.0 + r * phi.sin()]
            });
            let length = phi_max * (r0 + r1) / 2.0;
            ([26.0, 13.0], vec![Curve(spiral, length)], [26.0, 26.0])
        }
    }
}

/// A planar shape drawn in S2 and E1 about [`PLANAR_CENTRE`], each leg its own stroke.
fn plan_planar(arm: &ArmModel, shape: PlanarShape) -> Plan {
    let (first, legs, [w, h]) = planar_geometry(shape);
    let at = move |p: [f64; 2]| -> Slots {
        let mut q = PLANAR_CENTRE;
        q[PLANAR_JOINTS[0]] += p[0] - w / 2.0;
        q[PLANAR_JOINTS[1]] += p[1] - h / 2.0;
        q
    };
    let mut p = Planner::new(arm, TaskId::Planar(shape), at(first));
    for leg in legs {
        match leg {
            Stroke2::To(to) => p.joint_to(at(to)),
            Stroke2::Curve(f, length) => {
                let points = ((length / JOINT_LEG_SPACING_DEG).ceil() as usize).max(1);
                p.joint_curve(|u| at(f(u)), points);
            }
        }
    }
    let mut plan = p.finish(PLANAR_CRUISE_DEG_S);
    plan.law.blend_deg = PLANAR_BLEND_DEG;
    plan
}

/// Checks the timed joint path against the memory's ranges.
fn check_range(arm: &ArmModel, task: TaskId, nodes: &[Slots]) -> Result<(), TaskError> {
    let ranges = arm.memory_ranges_or_default();
    for q in nodes {
        for (joint, (&v, &(min, max))) in q.iter().zip(&ranges).enumerate() {
            if v < min || v > max {
                return Err(TaskError::OutOfRange {
                    task,
                    joint,
                    value_deg: v,
                    min,
                    max,
                });
            }
        }
    }
    Ok(())
}

/// `q` scaled about `goal` by `scale`, in place.
fn scale_about(q: &mut Slots, goal: &Slots, scale: f64) {
    for (v, g) in q.iter_mut().zip(goal) {
        *v = g + scale * (*v - g);
    }
}

/// Checks the timed joint path, scaled about its last node, against the joint limits and
/// the ±185° range.
fn check_scaled(
    arm: &ArmModel,
    task: TaskId,
    scale: f64,
    nodes: &[Slots],
) -> Result<(), TaskError> {
    let Some(goal) = nodes.last() else {
        return Ok(());
    };
    if scale == 1.0 {
        return Ok(());
    }
    let ranges = arm.memory_ranges_or_default();
    for q in nodes {
        let mut s = *q;
        scale_about(&mut s, goal, scale);
        for (joint, ((&v, limits), &(min, max))) in
            s.iter().zip(arm.joints()).zip(&ranges).enumerate()
        {
            if v < limits.min_deg || v > limits.max_deg || v < min || v > max {
                return Err(TaskError::ScaledOutOfLimits {
                    task,
                    scale,
                    joint,
                    value_deg: v,
                });
            }
        }
    }
    Ok(())
}

/// A seed for item `k` of a family seeded by `seed` (SplitMix64's finaliser), so that
/// neighbouring seeds give unrelated variations.
fn mix(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal variate (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1], so the log is finite
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// Cumulative arc length of a polyline as a fraction of its length (0 … 1).
fn arc_fractions(nodes: &[Slots]) -> Vec<f64> {
    let mut arc = vec![0.0; nodes.len()];
    for k in 1..nodes.len() {
        arc[k] = arc[k - 1] + joint_distance(&nodes[k - 1], &nodes[k]);
    }
    let total = arc.last().copied().unwrap_or(0.0);
    if total > 0.0 {
        for a in &mut arc {
            *a /= total;
        }
    }
    arc
}

/// Samples the timed path for `total` seconds on the recorder's jittered clock, scales it
/// about its goal, adds sensor noise and applies the dead-band (see `TaskId`, "Timing").
/// `warp` maps clock time to the path's own time (a variation's speed profile; the identity
/// otherwise).
fn record(
    arm: &ArmModel,
    path: &TimedPath,
    spec: &TaskSpec,
    total: f64,
    warp: impl Fn(f64) -> f64,
) -> Result<Trajectory, TaskError> {
    let [min_hz, max_hz] = spec.rate_hz;
    let (dt_min, dt_max) = (1.0 / max_hz, 1.0 / min_hz);
    let mut timing = ChaCha8Rng::seed_from_u64(spec.seed);
    // A separate stream, so the timing is the same whatever the noise level.
    let mut noise = ChaCha8Rng::seed_from_u64(spec.seed);
    noise.set_stream(1);

    let goal = path.nodes().last().copied().unwrap_or([0.0; MAX_JOINTS]);
    let mut samples: Vec<Sample> = Vec::new();
    let mut t = 0.0;
    loop {
        let last_tick = t >= total;
        let mut q = path.joints_at(warp(t));
        if spec.scale != 1.0 {
            scale_about(&mut q, &goal, spec.scale);
        }
        if spec.noise_sigma_deg > 0.0 {
            for v in q.iter_mut().take(arm.dof()) {
                *v += spec.noise_sigma_deg * gaussian(&mut noise);
            }
            arm.clamp_to_limits(&mut q);
        }
        let moved = samples
            .last()
            .map_or(f64::INFINITY, |prev| joint_distance(&prev.joints_deg, &q));
        if last_tick && samples.len() > 1 && moved < spec.min_step_deg {
            // The arm settled within the dead-band of the last kept sample: the final pose
            // takes its place, so the recording never ends in a near-duplicate pair.
            samples.pop();
        }
        if last_tick || moved >= spec.min_step_deg {
            let pose = arm
                .fk(&q)
                .map_err(|_| TaskError::WrongDof { found: arm.dof() })?;
            samples.push(Sample {
                seq_id: spec.seq_id,
                index: samples.len() as u32,
                t_s: t,
                joints_deg: crate::trajectory::joint_slots(&q),
                pose,
            });
        }
        if last_tick {
            break;
        }
        t += if dt_min < dt_max {
            timing.random_range(dt_min..=dt_max)
        } else {
            dt_min
        };
    }
    Ok(Trajectory {
        seq_id: spec.seq_id,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn task_ids_parse_and_print() {
        for t in TaskId::ALL {
            assert_eq!(t.to_string().parse::<TaskId>().unwrap(), t);
        }
        assert_eq!("c".parse::<TaskId>().unwrap(), TaskId::C);
        assert!("F".parse::<TaskId>().is_err());
    }

    #[test]
    fn park_is_within_limits() {
        assert!(ArmModel::pa10_6c().within_limits(&PARK));
    }

    #[test]
    fn every_task_moves_without_stopping_between_its_ends() {
        let arm = ArmModel::pa10_6c();
        for task in TaskId::ALL {
            let plan = plan_task(&arm, task).unwrap();
            let timed = TimedPath::new(&arm, &plan.nodes, &plan.corners, &plan.law);
            let total = timed.duration_s();
            // Away from the start and end ramps (0.3 s each) the arm never drops below a
            // third of its cruise speed.
            let mut t = 0.3;
            while t < total - 0.3 {
                let a = timed.joints_at(t);
                let b = timed.joints_at(t + 0.01);
                let v = joint_distance(&a, &b) / 0.01;
                assert!(
                    v > plan.law.cruise_deg_s / 3.0,
                    "task {task}: {v} deg/s at {t} s"
                );
                t += 0.01;
            }
        }
    }

    /// An arm of `dof` joints with asymmetric limits of different widths, so that a joint
    /// carried over from the PA10-6C is stretched and shifted.
    fn arm_of(dof: usize) -> ArmModel {
        arm_with(dof, |k| (-120.0 + 10.0 * k, 60.0 + 15.0 * k))
    }

    /// An arm of `dof` DH joints with the limits `limits(k)` of joint k.
    fn arm_with(dof: usize, limits: impl Fn(f64) -> (f64, f64)) -> ArmModel {
        let joints = (0..dof)
            .map(|k| {
                let x = k as f64;
                crate::arm::Joint {
                    name: format!("J{k}"),
                    theta_offset_deg: 0.0,
                    d_m: 0.0,
                    a_m: 0.2,
                    alpha_deg: if k.is_multiple_of(2) { 90.0 } else { 0.0 },
                    min_deg: limits(x).0,
                    max_deg: limits(x).1,
                    max_speed_deg_s: 90.0,
                }
            })
            .collect();
        ArmModel::new(
            format!("arm{dof}"),
            Pose::default(),
            Pose::default(),
            joints,
        )
        .unwrap()
    }

    #[test]
    fn a_carried_over_task_keeps_each_joints_fraction_of_its_range() {
        let pa10 = ArmModel::pa10_6c();
        for dof in 1..=MAX_JOINTS {
            let arm = arm_of(dof);
            let map = carried_joints(dof);
            for task in [TaskId::A, TaskId::E, TaskId::Planar(PlanarShape::N)] {
                let native = plan_native(&pa10, task).unwrap();
                let carried = plan_task(&arm, task).unwrap();
                assert_eq!(carried.nodes.len(), native.nodes.len());
                assert_eq!(carried.corners, native.corners);
                for (c, n) in carried.nodes.iter().zip(&native.nodes) {
                    for (j, joint) in arm.joints().iter().enumerate() {
                        let f = (c[j] - joint.min_deg) / (joint.max_deg - joint.min_deg);
                        let want = map[j].map_or(0.5, |i| {
                            let p = &pa10.joints()[i];
                            (n[i] - p.min_deg) / (p.max_deg - p.min_deg)
                        });
                        assert!((f - want).abs() < 1e-12, "{dof} joints, {task}, joint {j}");
                    }
                    assert!(c[dof..].iter().all(|&v| v == 0.0));
                }
            }
        }
    }

    #[test]
    fn a_task_carried_over_to_joints_wider_than_the_memory_stays_within_it() {
        // A DH arm with ±360° joints (a UR-style arm described in TOML): its memory keeps
        // the default ±185°, so the task is carried over into that part of the limits.
        for dof in [6, 7] {
            let arm = arm_with(dof, |_| (-360.0, 360.0));
            for task in TaskId::ALL.into_iter().chain(TaskId::planar_family()) {
                let take = TaskSpec::new(task).generate(&arm).unwrap();
                for s in &take.samples {
                    assert!(
                        s.joints_deg
                            .iter()
                            .all(|v| v.abs() <= QUANTISATION_RANGE_DEG),
                        "{task} on {dof} joints: {:?}",
                        s.joints_deg
                    );
                }
            }
            let start = crate::perturb::perturb_joints(&arm, &six([184.0; 6]), 5.0, 1).unwrap();
            assert!(
                start.iter().all(|v| v.abs() <= QUANTISATION_RANGE_DEG),
                "{start:?}"
            );
        }
    }

    #[test]
    fn every_task_records_on_arms_of_one_to_eight_joints() {
        let tasks = TaskId::ALL.into_iter().chain(TaskId::planar_family());
        for task in tasks {
            for dof in 1..=MAX_JOINTS {
                let arm = arm_of(dof);
                for spec in [
                    TaskSpec::new(task),
                    TaskSpec::new(task)
                        .with_rate_hz(100.0, 100.0)
                        .with_min_step_deg(0.0)
                        .with_variation(Variation::human(3)),
                ] {
                    let take = spec.generate(&arm).unwrap();
                    assert!(take.samples.len() >= 3, "{task} on {dof} joints");
                    for s in &take.samples {
                        assert!(arm.within_limits(&s.joints_deg), "{task} on {dof} joints");
                    }
                    // The carried-over path moves: its first and last states differ, or it
                    // is a closed loop (D) that travels.
                    let travel: f64 = take.joint_steps().iter().sum();
                    assert!(travel > 5.0, "{task} on {dof} joints: {travel}");
                }
            }
        }
    }

    #[test]
    fn the_pa10_plans_the_tasks_itself_another_six_joint_arm_carries_them_over() {
        // The PA10-6C's tasks on the PA10-6C are its own plans, not carried over; a
        // six-joint arm of another geometry gets them carried over.
        let pa10 = ArmModel::pa10_6c();
        assert!(has_pa10_kinematics(&pa10));
        for task in [TaskId::A, TaskId::E] {
            let native = plan_native(&pa10, task).unwrap();
            assert_eq!(plan_task(&pa10, task).unwrap().nodes, native.nodes);
        }
        let other = arm_of(6);
        assert!(!has_pa10_kinematics(&other));
        let carried = plan_task(&other, TaskId::A).unwrap();
        assert_eq!(
            carried.nodes,
            carry_over(&pa10, &other, plan_native(&pa10, TaskId::A).unwrap()).nodes
        );
    }
}
