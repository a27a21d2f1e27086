//! The planar family: letters and strokes drawn in two joints (S2 and E1), and their plans.

use std::f64::consts::{PI, TAU};

use serde::{Deserialize, Serialize};

use super::TaskId;
use super::plan::{JOINT_LEG_SPACING_DEG, Plan, Planner};
use crate::arm::ArmModel;
use crate::trajectory::{Slots, six};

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
pub(super) fn plan_planar(arm: &ArmModel, shape: PlanarShape) -> Plan {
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
