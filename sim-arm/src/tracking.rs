//! How far a followed path is from the demonstration: to the nearest sample and to the
//! demonstrated joint path (consecutive samples joined linearly), in joint degrees and at
//! the tool.

use crate::arm::MAX_JOINTS;
use serde::{Deserialize, Serialize};

use crate::arm::ArmModel;
use crate::trajectory::{Trajectory, joint_distance};

/// How far the followed states are from the demonstration.
///
/// Over the *predicted* states (where the memory sent the arm; the start is excluded, its
/// distance is the placement's offset). "Sample" errors compare with the nearest
/// demonstrated sample, as a table of recorded samples would; with brisk recordings (7–9°
/// between samples) a state halfway between two samples is ~4° from both although it lies on
/// the demonstrated path, so "path" errors compare with the nearest point of the
/// demonstrated joint path (consecutive samples joined linearly in joint space; TCP: forward
/// kinematics of that point).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Tracking {
    /// Number of states measured.
    pub points: usize,
    /// Mean joint distance to the nearest demonstrated sample, degrees.
    pub mean_joint_err_deg: f64,
    /// Largest joint distance to the nearest demonstrated sample, degrees.
    pub max_joint_err_deg: f64,
    /// Mean TCP distance to the nearest demonstrated sample's pose, millimetres.
    pub mean_tcp_err_mm: f64,
    /// Largest TCP distance to the nearest demonstrated sample's pose, millimetres.
    pub max_tcp_err_mm: f64,
    /// Mean joint distance to the demonstrated path, degrees.
    pub mean_path_err_deg: f64,
    /// Largest joint distance to the demonstrated path, degrees.
    pub max_path_err_deg: f64,
    /// Mean TCP distance to the demonstrated path's nearest point, millimetres.
    pub mean_path_tcp_err_mm: f64,
    /// Largest TCP distance to the demonstrated path's nearest point, millimetres.
    pub max_path_tcp_err_mm: f64,
}

/// The point of the demonstrated joint path (consecutive samples joined linearly) nearest to
/// `q`: its distance (degrees), joints, and position along the demonstration as a
/// fractional sample index.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathPoint {
    /// Joint distance from `q`, degrees.
    pub distance_deg: f64,
    /// The joints of the nearest point.
    pub joints: [f64; MAX_JOINTS],
    /// Fractional sample index: `k + f` for the point `f` of the way from sample k to k+1.
    pub progress: f64,
}

/// The nearest point of `demo`'s joint path to `q` (`None` for an empty demonstration).
pub fn nearest_on_path(demo: &Trajectory, q: &[f64; MAX_JOINTS]) -> Option<PathPoint> {
    let samples = &demo.samples;
    let first = samples.first()?;
    let mut best = PathPoint {
        distance_deg: joint_distance(&first.joints_deg, q),
        joints: first.joints_deg,
        progress: 0.0,
    };
    for (k, w) in samples.windows(2).enumerate() {
        let (a, b) = (&w[0].joints_deg, &w[1].joints_deg);
        let ab: [f64; MAX_JOINTS] = std::array::from_fn(|j| b[j] - a[j]);
        let len2: f64 = ab.iter().map(|x| x * x).sum();
        let f = if len2 > 0.0 {
            let t: f64 = (0..MAX_JOINTS).map(|j| (q[j] - a[j]) * ab[j]).sum::<f64>() / len2;
            t.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let p: [f64; MAX_JOINTS] = std::array::from_fn(|j| a[j] + ab[j] * f);
        let d = joint_distance(&p, q);
        if d < best.distance_deg {
            best = PathPoint {
                distance_deg: d,
                joints: p,
                progress: k as f64 + f,
            };
        }
    }
    Some(best)
}

fn tcp_mm(arm: &ArmModel, a: &[f64; MAX_JOINTS], b_xyz: &[f64; 3]) -> f64 {
    match arm.fk(a) {
        Ok(p) => {
            let d: f64 = (0..3).map(|k| (p.xyz_m[k] - b_xyz[k]).powi(2)).sum();
            d.sqrt() * 1000.0
        }
        Err(_) => f64::NAN,
    }
}

pub(crate) fn tracking(
    arm: &ArmModel,
    demo: &Trajectory,
    followed: &[[f64; MAX_JOINTS]],
) -> Tracking {
    let mut t = Tracking {
        points: followed.len(),
        ..Tracking::default()
    };
    if followed.is_empty() || demo.samples.is_empty() {
        return t;
    }
    let (mut sj, mut st, mut pj, mut pt) = (0.0, 0.0, 0.0, 0.0);
    for q in followed {
        let nearest = demo
            .samples
            .iter()
            .map(|s| (joint_distance(&s.joints_deg, q), s))
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((d, s)) = nearest {
            let tcp = tcp_mm(arm, q, &s.pose.xyz_m);
            sj += d;
            st += tcp;
            t.max_joint_err_deg = t.max_joint_err_deg.max(d);
            t.max_tcp_err_mm = t.max_tcp_err_mm.max(tcp);
        }
        if let Some(p) = nearest_on_path(demo, q) {
            let on_path = arm.fk(&p.joints).map(|x| x.xyz_m).unwrap_or([f64::NAN; 3]);
            let tcp = tcp_mm(arm, q, &on_path);
            pj += p.distance_deg;
            pt += tcp;
            t.max_path_err_deg = t.max_path_err_deg.max(p.distance_deg);
            t.max_path_tcp_err_mm = t.max_path_tcp_err_mm.max(tcp);
        }
    }
    let n = followed.len() as f64;
    t.mean_joint_err_deg = sj / n;
    t.mean_tcp_err_mm = st / n;
    t.mean_path_err_deg = pj / n;
    t.mean_path_tcp_err_mm = pt / n;
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tasks::{TaskId, TaskSpec};

    #[test]
    fn path_projection_interpolates() {
        let arm = ArmModel::pa10_6c();
        let demo = TaskSpec::new(TaskId::A).generate(&arm).unwrap();
        let (a, b) = (&demo.samples[3].joints_deg, &demo.samples[4].joints_deg);
        let mid: [f64; MAX_JOINTS] = std::array::from_fn(|j| 0.5 * (a[j] + b[j]));
        let p = nearest_on_path(&demo, &mid).unwrap();
        assert!(p.distance_deg < 1e-9);
        assert!((p.progress - 3.5).abs() < 1e-9);
    }
}
