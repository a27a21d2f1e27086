//! The arm's heading in the read with a gain (LAYOUT.md "The arm's heading"): the arm's
//! own last step, `current − history[0]`, tells a stroke it is on from the return stroke of
//! another take lying beside it, and where every member turns back, whether the takes turn
//! there or the arm's own stroke lies just beyond the read's reach. Both are measured over
//! the joints the demonstrations move ([`Memory::heading_joints`]).

use super::memory::{Memory, Query};
use super::modes::{Representation as _, dispatch};
use super::state::MAX_JOINTS;

impl Memory {
    /// Screens `members` (one per sequence) by the arm's `heading`: where some go on along
    /// it, keeps those ([`retain_heading`](Self::retain_heading)); where every one turns
    /// back, turns with them if some came along the heading to where they are (the takes
    /// turn here), else looks past the turn ([`look_past_turn`](Self::look_past_turn)).
    /// Whether any goes on is asked once for both.
    pub(super) fn screen_heading(
        &self,
        query: &Query,
        joints: &[f64; MAX_JOINTS],
        heading: &[f64; MAX_JOINTS],
        members: &mut Vec<(u32, f64)>,
    ) {
        // None at all: the fallback decides (with none, the prediction has no state).
        if members.is_empty() {
            return;
        }
        // The joints are asked once here, not per member: the screen runs on every
        // predict with a history.
        let arm = Arm {
            step: heading,
            norm: norm(heading),
            joints: self.heading_joints(),
        };
        if members.iter().any(|m| self.is_along(&arm, m.0)) {
            self.retain_heading(&arm, members);
        } else if !members.iter().any(|m| self.arrived_along(&arm, m.0)) {
            self.look_past_turn(query, joints, &arm, members);
        }
    }

    /// The joints the heading is measured over: with derived settings, those the memory's
    /// first take moves at least [`STILL_FRACTION`] as far as its widest joint; every joint
    /// otherwise. Why: a joint the demonstrations hold still shows only sensor noise in the
    /// arm's step and in the locations' held steps, and noise on four resting joints pulls
    /// every cosine towards 0. On the issue-22 grid (planar shapes drawn in two joints, 0.02°
    /// of noise on all six) a stroke 129° from the heading (cosine −0.63) was read at −0.49,
    /// within the 120° limit, and a binary memory followed the other takes' return stroke.
    pub(super) fn heading_joints(&self) -> [bool; MAX_JOINTS] {
        let Some(scale) = &self.scale else {
            return [true; MAX_JOINTS];
        };
        let widest = scale.extent.iter().copied().fold(0.0, f64::max);
        std::array::from_fn(|j| scale.extent[j] >= STILL_FRACTION * widest)
    }

    /// Keeps of `members` (one per sequence, some of them along the arm's heading) those
    /// whose held step ([`held_motion`]) turns at most [`TURN_LIMIT_COS`]'s 120° away from
    /// that heading, the arm's own last step. A member whose take went back from there is on
    /// the other side of a cusp — the return stroke of an N or a zigzag, lying beside the
    /// stroke the arm is on — and averaging it in turns the arm before the take it follows
    /// turns. A member without a held step stays.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    fn retain_heading(&self, arm: &Arm<'_>, members: &mut Vec<(u32, f64)>) {
        if members.len() > 1 {
            members.retain(|m| self.is_along(arm, m.0));
        }
    }

    /// Whether location `i`'s held step ([`held_motion`]) turns at most [`TURN_LIMIT_COS`]'s
    /// 120° away from the arm's heading; a location without a held step is.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    fn is_along(&self, arm: &Arm<'_>, i: u32) -> bool {
        self.step_along(arm, i as usize).unwrap_or(true)
    }

    /// Whether location `i`'s take came to it along the arm's heading: whether the location
    /// written before it, of the same take and no later sample (a sum-code location
    /// rewritten by its take's later states carries the latest index), held a step within [`TURN_LIMIT_COS`]'s 120° of the heading. A member that did is at the takes'
    /// turn (an N's apex); one that did not is on a stroke that was going the other way
    /// already (another take's return stroke beside the arm). Why it matters: at an apex
    /// where one take goes on a little farther than the others, looking past the turn
    /// followed that take up and along its own, farther, diagonal (N ×0.2, 10 Hz,
    /// arithmetic: a held-out take at 3.7 % against the replay's 2.0 %).
    fn arrived_along(&self, arm: &Arm<'_>, i: u32) -> bool {
        let i = i as usize;
        let store = &self.store;
        i > 0
            && store.seq[i - 1] == store.seq[i]
            && store.index[i - 1] <= store.index[i]
            && self.step_along(arm, i - 1) == Some(true)
    }

    /// Whether location `i`'s held step ([`held_motion`]) over the [`heading_joints`] turns
    /// at most [`TURN_LIMIT_COS`]'s 120° away from the arm's heading (over the same
    /// joints); `None` for a location without a held step.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    /// [`heading_joints`]: Self::heading_joints
    fn step_along(&self, arm: &Arm<'_>, i: usize) -> Option<bool> {
        let d = dispatch!(&self.mode, r => r.held_motion(self.ctx(), i))?;
        let d: [f64; MAX_JOINTS] = std::array::from_fn(|j| if arm.joints[j] { d[j] } else { 0.0 });
        let dot: f64 = d.iter().zip(arm.step).map(|(a, b)| a * b).sum();
        Some(dot >= TURN_LIMIT_COS * norm(&d) * arm.norm)
    }

    /// Where every member turns back from the arm's heading, replaces them with the
    /// locations within [`PAST_TURN_REACH`] of the read's own reach that go on along it and lie ahead
    /// of the arm (not behind it along the heading), one per sequence — if there are any.
    ///
    /// Why: every member turning back is either a turn all the takes make here (the apex of
    /// an N or a zigzag: nothing lies ahead that goes on, and the arm turns with them) or the
    /// arm's own stroke passing just beyond the read's reach while the return stroke of
    /// another take lies inside it. The second turned the arm onto that take's stroke, a zig
    /// early: on the issue-22 grid at ×0.2, 10 Hz, a held-out zigzag whose first stroke only
    /// one take shared was followed down at its second prediction (its nearest member the
    /// other takes' return stroke, 0.27° away; its own continuation at 0.33°, the radius
    /// 0.3°) and scored 9.0 % against the nearest-take replay's 3.4 %.
    fn look_past_turn(
        &self,
        query: &Query,
        joints: &[f64; MAX_JOINTS],
        arm: &Arm<'_>,
        members: &mut Vec<(u32, f64)>,
    ) {
        let Some(reach) = self.reach_along_joints() else {
            return;
        };
        let mut wide = Vec::new();
        if !self.within_reach(query, PAST_TURN_REACH * reach, &mut wide) {
            return;
        }
        wide.retain(|m| {
            let Some(a) = self.location_address(m.0 as usize) else {
                return false;
            };
            let ahead: f64 = (0..MAX_JOINTS)
                .map(|j| (a[j] - joints[j]) * arm.step[j])
                .sum();
            ahead >= 0.0 && self.is_along(arm, m.0)
        });
        if wide.is_empty() {
            return;
        }
        self.nearest_per_sequence(query, &mut wide);
        *members = wide;
    }
}

/// The read with a gain leaves out a member whose held step turns farther than this
/// (cosine; 120°) from the arm's last step (see [`Memory::retain_heading`]). Measured with
/// `sim-arm generalise --grid`, arithmetic at the derived defaults (mean normalised DTW,
/// ratio to the decaying replay): no screen 2.17 % (0.95), cos > 0 2.13 % (0.93), > −0.3
/// 2.07 % (0.91), > −0.5 2.04 % (0.89), > −0.8 2.15 % (0.94). Stricter limits keep the arm
/// from turning at an apex where every take turns; looser ones let the return strokes in.
const TURN_LIMIT_COS: f64 = -0.5;

/// How far the read looks past a turn ([`Memory::look_past_turn`]), as a multiple of its
/// reach (arithmetic and sum-code: the radius; binary writing locally: its reach along the
/// joints). Measured with `sim-arm generalise --grid` at the defaults (mean normalised DTW
/// over the nearest-take replay's, cells above it): arithmetic without 0.811 and 2 cells,
/// 1.5× 0.801 and 0, 2× 0.802 and 1, 3× 0.803 and 0; binary 0.806 and 4, 1.5× 0.799 and 2,
/// 2× 0.800 and 2; sum-code 0.814 and 2, 1.25× 0.814 and 2, 1.5× 0.817 and 2, 2× 0.821 and 2
/// (its cells above the replay are the zigzag's, where the read goes wrong at the first
/// prediction, which has no heading).
const PAST_TURN_REACH: f64 = 1.5;

/// The arm's heading as the screen reads it: its last step (over `joints`), the step's
/// norm, and the joints it is measured over ([`Memory::heading_joints`]).
struct Arm<'a> {
    step: &'a [f64; MAX_JOINTS],
    norm: f64,
    joints: [bool; MAX_JOINTS],
}

/// A joint whose range over the memory's first take is below this fraction of the widest
/// joint's is held still by the demonstrations ([`Memory::heading_joints`]). On the issue-22
/// grid (`sim-arm generalise --grid`, every mode at its defaults) fractions from 0.03 to
/// 0.3 give the same figures: the planar shapes move two joints of six, tasks A–C all six.
const STILL_FRACTION: f64 = 0.1;

/// The Euclidean norm of a joint vector.
fn norm(v: &[f64; MAX_JOINTS]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The arm's last step, `current − previous`, over the joints in `moving`
/// ([`Memory::heading_joints`]); `None` when it did not move along them (no heading).
pub(super) fn heading(
    previous: &[f64; MAX_JOINTS],
    current: &[f64; MAX_JOINTS],
    moving: &[bool; MAX_JOINTS],
) -> Option<[f64; MAX_JOINTS]> {
    let h: [f64; MAX_JOINTS] = std::array::from_fn(|j| {
        if moving[j] {
            current[j] - previous[j]
        } else {
            0.0
        }
    });
    (h.iter().any(|&x| x != 0.0) && h.iter().all(|x| x.is_finite())).then_some(h)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::engine::{MemoryConfig, Mode, State};

    /// A take drawn in j1 and j2 (10° and 6°) with 0.05° of noise on every joint.
    fn learnt(config: MemoryConfig) -> Memory {
        let mut m = Memory::new(config).unwrap();
        for i in 0..200u32 {
            let t = f64::from(i) / 199.0;
            let noise = (f64::from(i * 7919 % 100) / 100.0 - 0.5) * 0.1;
            let q = [10.0 * t, 6.0 * t, 90.0, 0.0, 45.0, 0.0].map(|x| x + noise);
            m.observe(&State::new(1, i, q, [0.0; 6])).unwrap();
        }
        m.end_sequence(1);
        m
    }

    /// The joints a take holds still do not enter the heading, so their noise cannot pull
    /// the cosine of a turn towards 0; with the paper's settings every joint does.
    #[test]
    fn the_heading_is_taken_over_the_joints_the_takes_move() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            let derived = learnt(MemoryConfig::builder(mode).build().unwrap());
            assert!(derived.scale().is_some(), "{mode:?}");
            let moving = derived.heading_joints();
            assert_eq!(
                moving,
                [true, true, false, false, false, false, false, false],
                "{mode:?}"
            );
            let previous = [1.0, 1.0, 90.03, -0.04, 45.02, 0.05, 0.0, 0.0];
            let current = [1.5, 1.2, 89.97, 0.04, 44.98, -0.05, 0.0, 0.0];
            let h = heading(&previous, &current, &moving).unwrap();
            assert!((h[0] - 0.5).abs() < 1e-12 && (h[1] - 0.2).abs() < 1e-12);
            assert!(h[2..].iter().all(|&x| x == 0.0), "{h:?}");
            // Noise on the resting joints alone is no heading.
            let still = [1.0, 1.0, 89.97, 0.04, 44.98, -0.05, 0.0, 0.0];
            assert_eq!(heading(&previous, &still, &moving), None);
        }
        let paper = learnt(
            MemoryConfig::builder(Mode::Arithmetic)
                .radius(2.0)
                .min_step(1.0)
                .build()
                .unwrap(),
        );
        assert_eq!(paper.heading_joints(), [true; MAX_JOINTS]);
    }
}
