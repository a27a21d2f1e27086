//! The arm's heading in the read with a gain (LAYOUT.md "The arm's heading"): the arm's
//! own last step, `current − history[0]`, tells a stroke it is on from the return stroke of
//! another take lying beside it, and where every member turns back, whether the takes turn
//! there or the arm's own stroke lies just beyond the read's reach.

use super::memory::{Memory, Query};
use super::modes::{Representation as _, dispatch};
use super::state::MAX_JOINTS;

impl Memory {
    /// Screens `members` (one per sequence) by the arm's `heading`: where some go on along
    /// it, keeps those ([`retain_heading`](Self::retain_heading)); where every one turns
    /// back, looks past the turn ([`look_past_turn`](Self::look_past_turn)). Whether any
    /// goes on is asked once for both.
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
        let h = norm(heading);
        if members.iter().any(|m| self.is_along(heading, h, m.0)) {
            self.retain_heading(heading, h, members);
        } else {
            self.look_past_turn(query, joints, heading, h, members);
        }
    }

    /// Keeps of `members` (one per sequence, some of them along `heading`) those whose held
    /// step ([`held_motion`]) turns at most [`TURN_LIMIT_COS`]'s 120° away from `heading`,
    /// the arm's own last step (of norm `h`). A member whose take went back from there is on
    /// the other side of a cusp — the return stroke of an N or a zigzag, lying beside the
    /// stroke the arm is on — and averaging it in turns the arm before the take it follows
    /// turns. A member without a held step stays.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    fn retain_heading(&self, heading: &[f64; MAX_JOINTS], h: f64, members: &mut Vec<(u32, f64)>) {
        if members.len() > 1 {
            members.retain(|m| self.is_along(heading, h, m.0));
        }
    }

    /// Whether location `i`'s held step ([`held_motion`]) turns at most [`TURN_LIMIT_COS`]'s
    /// 120° away from `heading` (of norm `h`); a location without a held step is.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    fn is_along(&self, heading: &[f64; MAX_JOINTS], h: f64, i: u32) -> bool {
        let Some(d) = dispatch!(&self.mode, r => r.held_motion(self.ctx(), i as usize)) else {
            return true;
        };
        let dot: f64 = d.iter().zip(heading).map(|(a, b)| a * b).sum();
        dot >= TURN_LIMIT_COS * norm(&d) * h
    }

    /// Where every member turns back from `heading` (of norm `h`), replaces them with the locations
    /// within [`PAST_TURN_REACH`] of the read's own reach that go on along it and lie ahead
    /// of the arm (not behind it along `heading`), one per sequence — if there are any.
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
        heading: &[f64; MAX_JOINTS],
        h: f64,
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
                .map(|j| (a[j] - joints[j]) * heading[j])
                .sum();
            ahead >= 0.0 && self.is_along(heading, h, m.0)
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

/// The Euclidean norm of a joint vector.
fn norm(v: &[f64; MAX_JOINTS]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The arm's last step, `current − previous`; `None` when it did not move (no heading).
pub(super) fn heading(
    previous: &[f64; MAX_JOINTS],
    current: &[f64; MAX_JOINTS],
) -> Option<[f64; MAX_JOINTS]> {
    let h: [f64; MAX_JOINTS] = std::array::from_fn(|j| current[j] - previous[j]);
    (h.iter().any(|&x| x != 0.0) && h.iter().all(|x| x.is_finite())).then_some(h)
}
