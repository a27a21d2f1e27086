//! Forward kinematics, the geometric Jacobian and damped least-squares inverse kinematics.

use nalgebra::{
    Isometry3, Matrix4, Matrix6, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6,
};

use crate::arm::{ArmModel, Chain, ChainJoint, Geometry, JointKind};
use crate::pose::Pose;

/// A joint vector has the wrong number of entries for the arm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("expected {expected} joint values, got {found}")]
pub struct DofMismatchError {
    /// The arm's joint count.
    pub expected: usize,
    /// The length of the vector given.
    pub found: usize,
}

/// Settings of the damped least-squares (Levenberg–Marquardt) inverse kinematics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Initial damping λ of `Δq = Jᵀ(JJᵀ + λ²I)⁻¹e`. It shrinks after steps that reduce the
    /// error (to at most 1/100 of this) and grows after steps that do not, so this mainly sets
    /// how cautiously the solver moves near singularities.
    pub damping: f64,
    /// Maximum number of iterations (accepted or rejected steps) before giving up.
    pub max_iterations: usize,
    /// Converged when the position error is at most this, in metres …
    pub position_tolerance_m: f64,
    /// … and the rotation error is at most this, in degrees.
    pub orientation_tolerance_deg: f64,
    /// Largest change of any joint in one step, in degrees, to keep the linearisation valid.
    pub max_step_deg: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            damping: 0.05,
            max_iterations: 200,
            position_tolerance_m: 1e-6,
            orientation_tolerance_deg: 1e-4,
            max_step_deg: 10.0,
        }
    }
}

/// Why inverse kinematics gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The seed has the wrong number of joints.
    #[error(transparent)]
    Dof(#[from] DofMismatchError),
    /// The target pose or the seed contains NaN or infinity.
    #[error("IK target or seed is not finite")]
    NonFinite,
    /// The iteration cap was reached before the tolerances were met (target out of reach,
    /// blocked by joint limits, or seed too far away).
    #[error(
        "IK did not converge in {iterations} iterations: {position_error_m:.3e} m, \
         {orientation_error_deg:.3e} deg left"
    )]
    NotConverged {
        /// Iterations spent.
        iterations: usize,
        /// Remaining position error of the best joints found, in metres.
        position_error_m: f64,
        /// Remaining rotation error of the best joints found, in degrees.
        orientation_error_deg: f64,
        /// The best joints found, in degrees (within limits).
        best_deg: Vec<f64>,
    },
}

/// The error of `current` relative to `target`: translation (m) and rotation vector (rad),
/// both in the base frame, matching the geometric Jacobian's rows.
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - current.translation.vector;
    let dr = (target.rotation * current.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

/// A joint's line of motion in the world frame, for the geometric Jacobian.
struct JointAxis {
    /// A point on the axis (the joint frame's origin).
    origin: Vector3<f64>,
    /// The unit direction of turning or sliding.
    axis: Vector3<f64>,
    kind: JointKind,
}

/// A solver step (radians or metres) in the joint's units (degrees or millimetres).
fn to_joint_units(kind: JointKind, si: f64) -> f64 {
    match kind {
        JointKind::Revolute => si.to_degrees(),
        JointKind::Prismatic => si * 1000.0,
    }
}

/// The motion of one URDF joint at value `q` (degrees or millimetres).
fn motion(j: &ChainJoint, q: f64) -> Isometry3<f64> {
    match j.kind {
        JointKind::Revolute => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&j.axis, q.to_radians()),
        ),
        JointKind::Prismatic => Isometry3::from_parts(
            Translation3::from(j.axis.into_inner() * (q / 1000.0)),
            UnitQuaternion::identity(),
        ),
    }
}

/// The joint axes and tip pose of a URDF chain (its base link is the world frame).
fn chain_frames(c: &Chain, joints: &[f64]) -> (Vec<JointAxis>, Isometry3<f64>) {
    let mut axes = Vec::with_capacity(c.joints.len());
    let mut t = Isometry3::identity();
    for (j, &q) in c.joints.iter().zip(joints) {
        t *= j.origin;
        axes.push(JointAxis {
            origin: t.translation.vector,
            axis: t.rotation * j.axis.into_inner(),
            kind: j.kind,
        });
        t *= motion(j, q);
    }
    (axes, t * c.tip)
}

impl ArmModel {
    /// The arm's joints of `joints_deg`: exactly [`ArmModel::dof`] values, or all
    /// [`MAX_JOINTS`](crate::MAX_JOINTS) slots of a [`crate::Sample`] with zero past the
    /// arm's joints.
    pub(crate) fn used_joints<'a>(
        &self,
        joints_deg: &'a [f64],
    ) -> Result<&'a [f64], DofMismatchError> {
        let n = self.dof();
        let slots = joints_deg.len() == crate::MAX_JOINTS
            && joints_deg
                .get(n..)
                .is_some_and(|rest| rest.iter().all(|&v| v == 0.0));
        if joints_deg.len() == n || slots {
            Ok(&joints_deg[..n])
        } else {
            Err(DofMismatchError {
                expected: n,
                found: joints_deg.len(),
            })
        }
    }

    /// Each joint's axis in the world frame, and the tool's pose.
    fn frames(&self, joints_deg: &[f64]) -> (Vec<JointAxis>, Isometry3<f64>) {
        match self.geometry() {
            Geometry::Dh => self.dh_frames(joints_deg),
            Geometry::Chain(c) => chain_frames(c, joints_deg),
        }
    }

    fn dh_frames(&self, joints_deg: &[f64]) -> (Vec<JointAxis>, Isometry3<f64>) {
        let mut axes = Vec::with_capacity(self.dof());
        let mut t = self.base().to_isometry();
        for (j, &q) in self.joints().iter().zip(joints_deg) {
            // Joint i turns about the z axis of frame i-1 (standard DH).
            axes.push(JointAxis {
                origin: t.translation.vector,
                axis: t.rotation * Vector3::z(),
                kind: JointKind::Revolute,
            });
            let rz = UnitQuaternion::from_axis_angle(
                &Vector3::z_axis(),
                (q + j.theta_offset_deg).to_radians(),
            );
            let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), j.alpha_deg.to_radians());
            // Rz(θ)·Tz(d)·Tx(a)·Rx(α) = Rz(θ)·T(a, 0, d)·Rx(α).
            let link = Isometry3::from_parts(Translation3::identity(), rz)
                * Isometry3::from_parts(Translation3::new(j.a_m, 0.0, j.d_m), rx);
            t *= link;
        }
        let tool = t * self.tool().to_isometry();
        (axes, tool)
    }

    /// The tool pose in the world frame as a rigid transform; joints in degrees.
    pub fn fk_isometry(&self, joints_deg: &[f64]) -> Result<Isometry3<f64>, DofMismatchError> {
        let q = self.used_joints(joints_deg)?;
        Ok(self.frames(q).1)
    }

    /// The tool pose in the world frame as a homogeneous 4×4 matrix; joints in degrees.
    pub fn fk_matrix(&self, joints_deg: &[f64]) -> Result<Matrix4<f64>, DofMismatchError> {
        Ok(self.fk_isometry(joints_deg)?.to_homogeneous())
    }

    /// The tool pose in the world frame; joints in degrees.
    pub fn fk(&self, joints_deg: &[f64]) -> Result<Pose, DofMismatchError> {
        Ok(Pose::from_isometry(&self.fk_isometry(joints_deg)?))
    }

    /// The geometric Jacobian at the tool frame origin, 6×n, in the world frame.
    ///
    /// Rows 0–2 map joint rates to linear velocity (m per rad), rows 3–5 to angular velocity
    /// (rad per rad). Columns are per **radian** even though joints are given in degrees
    /// (a prismatic joint's column: per **metre**, though its values are millimetres).
    pub fn jacobian(&self, joints_deg: &[f64]) -> Result<Matrix6xX<f64>, DofMismatchError> {
        let q = self.used_joints(joints_deg)?;
        let (frames, tool) = self.frames(q);
        Ok(self.jacobian_of(&frames, &tool))
    }

    fn jacobian_of(&self, frames: &[JointAxis], tool: &Isometry3<f64>) -> Matrix6xX<f64> {
        let p = tool.translation.vector;
        let mut jac = Matrix6xX::zeros(self.dof());
        for (i, f) in frames.iter().take(self.dof()).enumerate() {
            let z = f.axis;
            match f.kind {
                JointKind::Revolute => {
                    let v = z.cross(&(p - f.origin));
                    jac.fixed_view_mut::<3, 1>(0, i).copy_from(&v);
                    jac.fixed_view_mut::<3, 1>(3, i).copy_from(&z);
                }
                // Sliding moves the tool along the axis and turns nothing.
                JointKind::Prismatic => jac.fixed_view_mut::<3, 1>(0, i).copy_from(&z),
            }
        }
        jac
    }

    /// Joint values (degrees, within limits) that put the tool at `target`, starting from
    /// `seed`.
    ///
    /// Seed from a nearby configuration — usually the previous solution along a path — so the
    /// solver stays on the same elbow/wrist branch. Never seed from all zeros on the PA10: that
    /// configuration is singular (E1 = 0 and W1 = 0).
    pub fn ik(&self, target: &Pose, seed: &[f64], opts: &IkOptions) -> Result<Vec<f64>, IkError> {
        if !target.is_finite() {
            return Err(IkError::NonFinite);
        }
        self.ik_isometry(&target.to_isometry(), seed, opts)
    }

    /// [`ArmModel::ik`] for a target given as a rigid transform.
    pub fn ik_isometry(
        &self,
        target: &Isometry3<f64>,
        seed: &[f64],
        opts: &IkOptions,
    ) -> Result<Vec<f64>, IkError> {
        let seed = self.used_joints(seed)?;
        let finite = target.translation.vector.iter().all(|v| v.is_finite())
            && target.rotation.coords.iter().all(|v| v.is_finite())
            && seed.iter().all(|v| v.is_finite());
        if !finite {
            return Err(IkError::NonFinite);
        }
        let tol_r = opts.orientation_tolerance_deg.to_radians();
        let converged = |e: &Vector6<f64>| {
            e.fixed_rows::<3>(0).norm() <= opts.position_tolerance_m
                && e.fixed_rows::<3>(3).norm() <= tol_r
        };

        let mut q = seed.to_vec();
        self.clamp_to_limits(&mut q);
        let (mut frames, mut tool) = self.frames(&q);
        let mut err = pose_error(target, &tool);
        let mut lambda = opts.damping;
        let min_lambda = opts.damping * 0.01;
        let max_step = opts.max_step_deg.to_radians();
        // The step limit counts 1 mm of a prismatic joint as 1°: in the solver's SI units,
        // 1 m as 1000 · π/180 rad.
        let kinds = self.joint_kinds();
        let weights: Vec<f64> = kinds
            .iter()
            .map(|k| match k {
                JointKind::Revolute => 1.0,
                JointKind::Prismatic => 1000.0 * std::f64::consts::PI / 180.0,
            })
            .collect();
        for _ in 0..opts.max_iterations {
            if converged(&err) {
                return Ok(q);
            }
            let jac = self.jacobian_of(&frames, &tool);
            let a = &jac * jac.transpose() + Matrix6::identity() * (lambda * lambda);
            let Some(chol) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let mut dq = jac.transpose() * chol.solve(&err);
            let largest = dq
                .iter()
                .zip(&weights)
                .map(|(d, w)| d.abs() * w)
                .fold(0.0, f64::max);
            if largest > max_step {
                dq *= max_step / largest;
            }
            let mut trial: Vec<f64> = q
                .iter()
                .zip(dq.iter())
                .zip(&kinds)
                .map(|((qi, d), k)| qi + to_joint_units(*k, *d))
                .collect();
            self.clamp_to_limits(&mut trial);
            let (trial_frames, trial_tool) = self.frames(&trial);
            let trial_err = pose_error(target, &trial_tool);
            if trial_err.norm() < err.norm() {
                q = trial;
                frames = trial_frames;
                tool = trial_tool;
                err = trial_err;
                lambda = (lambda * 0.5).max(min_lambda);
            } else {
                lambda *= 4.0;
            }
        }
        if converged(&err) {
            return Ok(q);
        }
        Err(IkError::NotConverged {
            iterations: opts.max_iterations,
            position_error_m: err.fixed_rows::<3>(0).norm(),
            orientation_error_deg: err.fixed_rows::<3>(3).norm().to_degrees(),
            best_deg: q,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::rot_z_deg;
    use nalgebra::Rotation3;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn pa10() -> ArmModel {
        ArmModel::pa10_6c()
    }

    #[test]
    fn zero_pose_points_straight_up() {
        let p = pa10().fk(&[0.0; 6]).unwrap();
        let expected = Pose::new([0.0, 0.0, 1.317], [0.0; 3]);
        let (dp, dr) = p.distance(&expected);
        assert!(dp < 1e-12 && dr < 1e-9, "{p:?}");
    }

    #[test]
    fn hand_above_table_example_from_notes() {
        let p = pa10().fk(&[0.0, 45.0, 90.0, 0.0, 45.0, 0.0]).unwrap();
        let s = std::f64::consts::FRAC_1_SQRT_2;
        let y = -(0.450 + 0.480) * s;
        let z = 0.317 + (0.450 - 0.480) * s - 0.070;
        assert!((p.xyz_m[0]).abs() < 1e-12);
        assert!((p.xyz_m[1] - y).abs() < 1e-12, "{p:?}");
        assert!((p.xyz_m[2] - z).abs() < 1e-12, "{p:?}");
        assert!((p.xyz_m[1] + 0.658).abs() < 5e-4 && (p.xyz_m[2] - 0.226).abs() < 5e-4);
        // Tool z axis straight down.
        let iso = pa10()
            .fk_isometry(&[0.0, 45.0, 90.0, 0.0, 45.0, 0.0])
            .unwrap();
        let z_axis = iso.rotation * Vector3::z();
        assert!((z_axis - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    /// The notes' product-of-rotations chain.
    fn chain(q: &[f64]) -> Isometry3<f64> {
        let rx = |d: f64| Isometry3::rotation(Vector3::x() * d.to_radians());
        let rz = |d: f64| Isometry3::rotation(Vector3::z() * d.to_radians());
        let tz = |m: f64| Isometry3::translation(0.0, 0.0, m);
        tz(0.317)
            * rz(q[0])
            * rx(q[1])
            * tz(0.450)
            * rx(q[2])
            * rz(q[3])
            * tz(0.480)
            * rx(q[4])
            * rz(q[5])
            * tz(0.070)
    }

    #[test]
    fn chain_form_agrees_with_dh_form() {
        let arm = pa10();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for _ in 0..500 {
            let q: Vec<f64> = arm
                .joints()
                .iter()
                .map(|j| rng.random_range(j.min_deg..=j.max_deg))
                .collect();
            let a = arm.fk_isometry(&q).unwrap();
            let b = chain(&q);
            let dp = (a.translation.vector - b.translation.vector).norm();
            assert!(dp < 1e-12, "{q:?}: {dp}");
            // With the Rz(+90°) tool frame the orientations are identical, not just the
            // positions.
            let dr = a.rotation.angle_to(&b.rotation);
            assert!(dr < 1e-12, "{q:?}: {dr}");
        }
    }

    #[test]
    fn without_tool_rotation_dh_frame_6_is_chain_turned_by_minus_90() {
        let arm = pa10();
        let bare = ArmModel::new(
            "bare",
            Pose::IDENTITY,
            Pose::IDENTITY,
            arm.joints().to_vec(),
        )
        .unwrap();
        let q = [10.0, -20.0, 30.0, 40.0, -50.0, 60.0];
        let dh6 = bare.fk_isometry(&q).unwrap().rotation.to_rotation_matrix();
        let c = chain(&q).rotation.to_rotation_matrix();
        let rel: Rotation3<f64> = c.inverse() * dh6;
        assert!((rel.matrix() - rot_z_deg(-90.0).matrix()).norm() < 1e-12);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let arm = pa10();
        let q = [12.0, 33.0, 71.0, -20.0, 40.0, 15.0];
        let jac = arm.jacobian(&q).unwrap();
        let h = 1e-6_f64;
        let t0 = arm.fk_isometry(&q).unwrap();
        for i in 0..6 {
            let mut qp = q;
            qp[i] += h.to_degrees();
            let t1 = arm.fk_isometry(&qp).unwrap();
            let e = pose_error(&t1, &t0) / h;
            let col = jac.column(i);
            assert!((e - col).norm() < 1e-5, "column {i}: {e} vs {col}");
        }
    }

    #[test]
    fn wrong_joint_count_is_an_error() {
        let err = pa10().fk(&[0.0; 5]).unwrap_err();
        assert_eq!(
            err,
            DofMismatchError {
                expected: 6,
                found: 5
            }
        );
    }

    #[test]
    fn ik_reports_unreachable_target() {
        let arm = pa10();
        let target = Pose::new([3.0, 0.0, 0.0], [0.0; 3]);
        let err = arm
            .ik(
                &target,
                &[0.0, 30.0, 60.0, 0.0, 30.0, 0.0],
                &IkOptions::default(),
            )
            .unwrap_err();
        assert!(matches!(err, IkError::NotConverged { .. }), "{err:?}");
    }

    #[test]
    fn ik_solves_example_pose() {
        let arm = pa10();
        let q = [0.0, 45.0, 90.0, 0.0, 45.0, 0.0];
        let target = arm.fk(&q).unwrap();
        let sol = arm
            .ik(
                &target,
                &[5.0, 40.0, 80.0, 5.0, 50.0, -5.0],
                &IkOptions::default(),
            )
            .unwrap();
        let (dp, dr) = arm.fk(&sol).unwrap().distance(&target);
        assert!(dp < 1e-6 && dr < 1e-4);
    }
}
