//! The five tasks: planned in Cartesian space (joint space for the beckoning gesture), turned
//! into joint paths by IK chained from the previous solution, moved along briskly and
//! recorded like the paper's teach-in recordings. The geometry and timing are documented on
//! [`TaskId`].

mod other_arms;
mod plan;
mod planar;
mod record;
mod spec;

pub use other_arms::has_pa10_kinematics;
pub use planar::PlanarShape;
pub use spec::{TaskError, TaskSpec};

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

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
}
