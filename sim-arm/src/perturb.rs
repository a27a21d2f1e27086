//! Perturbed starting points for closed-loop tests ("put the arm near the learnt path").

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::arm::{ArmModel, MAX_JOINTS};
use crate::trajectory::Trajectory;

/// Why no perturbed start could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerturbError {
    /// The offset is negative or not finite.
    #[error("invalid offset {offset_deg} deg")]
    InvalidOffset {
        /// The value given.
        offset_deg: f64,
    },
    /// The trajectory has no sample `k`.
    #[error("sample {k} requested, the trajectory has {len}")]
    NoSuchSample {
        /// The index requested.
        k: usize,
        /// The number of samples.
        len: usize,
    },
}

/// `joints` moved by `offset_deg` (Euclidean, degrees) in a random direction drawn from
/// `seed`, kept within the joint limits and the ±185° quantisation range.
///
/// The direction is uniform on the sphere of the arm's joint space. A component that would leave the allowed range
/// is mirrored (its sign flipped), which keeps the distance exact; only if the range is
/// narrower than the offset on both sides is the joint clamped and the distance shorter.
pub fn perturb_joints(
    arm: &ArmModel,
    joints: &[f64; MAX_JOINTS],
    offset_deg: f64,
    seed: u64,
) -> Result<[f64; MAX_JOINTS], PerturbError> {
    if !(offset_deg.is_finite() && offset_deg >= 0.0) {
        return Err(PerturbError::InvalidOffset { offset_deg });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = loop {
        // Gaussian components make the direction uniform; Box–Muller keeps us on `rand` alone.
        // One draw per joint of the arm: a six-joint arm's stream is what it always was.
        let mut v = [0.0; MAX_JOINTS];
        for x in v.iter_mut().take(arm.dof()) {
            let u1 = 1.0 - rng.random::<f64>();
            let u2 = rng.random::<f64>();
            *x = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
        }
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if n > 1e-6 {
            break v.map(|x| x / n);
        }
    };
    let mut out = *joints;
    for ((q, d), (lo, hi)) in out.iter_mut().zip(dir).zip(arm.usable_ranges()) {
        let step = offset_deg * d;
        let mut v = *q + step;
        if !(lo..=hi).contains(&v) {
            v = *q - step;
        }
        *q = v.clamp(lo, hi);
    }
    Ok(out)
}

/// The joints of sample `k` of `trajectory`, perturbed as by [`perturb_joints`].
pub fn perturbed_start(
    arm: &ArmModel,
    trajectory: &Trajectory,
    k: usize,
    offset_deg: f64,
    seed: u64,
) -> Result<[f64; MAX_JOINTS], PerturbError> {
    let sample = trajectory
        .samples
        .get(k)
        .ok_or(PerturbError::NoSuchSample {
            k,
            len: trajectory.samples.len(),
        })?;
    perturb_joints(arm, &sample.joints_deg, offset_deg, seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trajectory::joint_distance;

    #[test]
    fn offset_is_exact_and_within_limits() {
        let arm = ArmModel::pa10_6c();
        let q = [0.0, 45.0, 90.0, 0.0, 45.0, 0.0, 0.0, 0.0];
        for seed in 0..50 {
            let p = perturb_joints(&arm, &q, 10.0, seed).unwrap();
            assert!((joint_distance(&p, &q) - 10.0).abs() < 1e-9);
            assert!(arm.within_limits(&p));
        }
        assert_ne!(
            perturb_joints(&arm, &q, 10.0, 1).unwrap(),
            perturb_joints(&arm, &q, 10.0, 2).unwrap()
        );
        assert_eq!(
            perturb_joints(&arm, &q, 10.0, 1).unwrap(),
            perturb_joints(&arm, &q, 10.0, 1).unwrap()
        );
    }

    #[test]
    fn mirrors_at_the_limits() {
        let arm = ArmModel::pa10_6c();
        let q = [177.0, 91.0, -137.0, 185.0, 165.0, -185.0, 0.0, 0.0];
        for seed in 0..50 {
            let p = perturb_joints(&arm, &q, 8.0, seed).unwrap();
            assert!(arm.within_limits(&p));
            assert!(
                p.iter()
                    .all(|v| v.abs() <= crate::tasks::QUANTISATION_RANGE_DEG)
            );
            assert!((joint_distance(&p, &q) - 8.0).abs() < 1e-9);
        }
    }

    #[test]
    fn errors() {
        let arm = ArmModel::pa10_6c();
        let t = Trajectory::default();
        assert_eq!(
            perturbed_start(&arm, &t, 0, 1.0, 0),
            Err(PerturbError::NoSuchSample { k: 0, len: 0 })
        );
        assert!(matches!(
            perturb_joints(&arm, &[0.0; 8], -1.0, 0),
            Err(PerturbError::InvalidOffset { .. })
        ));
    }
}
