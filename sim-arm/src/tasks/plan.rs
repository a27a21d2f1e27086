//! Planning the tasks' joint paths: the geometry of A–E, the planner that chains IK and
//! joint-space legs, and the choice between planning on the arm and carrying over.

use std::f64::consts::{PI, TAU};

use nalgebra::{Isometry3, Translation3};

use super::other_arms::{carry_over, has_pa10_kinematics};
use super::planar::plan_planar;
use super::{TaskError, TaskId};
use crate::arm::{ArmModel, MAX_JOINTS};
use crate::kinematics::IkOptions;
use crate::pose::Pose;
use crate::timing::TimeLaw;
use crate::trajectory::{Slots, joint_distance, joint_slots, six};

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
pub(super) struct Plan {
    pub(super) nodes: Vec<Slots>,
    pub(super) corners: Vec<usize>,
    pub(super) law: TimeLaw,
}

/// IK solutions per Cartesian leg (at least); fine enough that linear interpolation between
/// them stays on the Cartesian path to well under a millimetre.
const GRID: usize = 200;
/// Spacing of the points of a joint-space leg, degrees.
pub(super) const JOINT_LEG_SPACING_DEG: f64 = 0.25;

fn ik_opts() -> IkOptions {
    IkOptions {
        position_tolerance_m: 1e-7,
        orientation_tolerance_deg: 1e-5,
        ..IkOptions::default()
    }
}

pub(super) struct Planner<'a> {
    arm: &'a ArmModel,
    task: TaskId,
    nodes: Vec<Slots>,
    corners: Vec<usize>,
}

impl<'a> Planner<'a> {
    pub(super) fn new(arm: &'a ArmModel, task: TaskId, start: Slots) -> Self {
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
    pub(super) fn joint_to(&mut self, to: Slots) {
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
    pub(super) fn joint_curve(&mut self, f: impl Fn(f64) -> Slots, points: usize) {
        self.push_leg((1..=points).map(|k| f(k as f64 / points as f64)));
    }

    pub(super) fn finish(self, cruise_deg_s: f64) -> Plan {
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
pub(super) fn plan_task(arm: &ArmModel, task: TaskId) -> Result<Plan, TaskError> {
    if has_pa10_kinematics(arm) {
        return plan_native(arm, task);
    }
    let pa10 = ArmModel::pa10_6c();
    let plan = plan_native(&pa10, task)?;
    Ok(carry_over(&pa10, arm, plan))
}

pub(super) fn plan_native(arm: &ArmModel, task: TaskId) -> Result<Plan, TaskError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::timing::TimedPath;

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
}
