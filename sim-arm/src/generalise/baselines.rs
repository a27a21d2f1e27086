//! The averaged baselines: the demonstrations' mean aligned by arc length and by time.

use crate::arm::MAX_JOINTS;
use crate::dtw::{RESAMPLE_POINTS, resample_by_arc, thin, thin_spacing};
use crate::trajectory::Trajectory;

use super::joints_of;

/// The demonstrations thinned (each to [`thin_spacing`] of its own extent) and resampled
/// to [`RESAMPLE_POINTS`] points evenly along their joint arc (as [`dtw_per_point`] does)
/// and averaged point by point.
///
/// [`dtw_per_point`]: crate::dtw::dtw_per_point
pub fn arc_aligned_mean(demos: &[&Trajectory]) -> Vec<[f64; MAX_JOINTS]> {
    let mut sum = vec![[0.0; MAX_JOINTS]; RESAMPLE_POINTS];
    let mut n = 0.0;
    for d in demos {
        let joints = joints_of(d);
        let path = resample_by_arc(&thin(&joints, thin_spacing(&joints)), RESAMPLE_POINTS);
        if path.len() != RESAMPLE_POINTS {
            continue;
        }
        for (acc, q) in sum.iter_mut().zip(&path) {
            for j in 0..MAX_JOINTS {
                acc[j] += q[j];
            }
        }
        n += 1.0;
    }
    if n == 0.0 {
        return Vec::new();
    }
    sum.into_iter().map(|q| q.map(|v| v / n)).collect()
}

/// The demonstrations resampled to [`RESAMPLE_POINTS`] points evenly in time and averaged
/// point by point. Time is the samples' `t_s` where every one is known, else the index.
pub fn time_aligned_mean(demos: &[&Trajectory]) -> Vec<[f64; MAX_JOINTS]> {
    let mut sum = vec![[0.0; MAX_JOINTS]; RESAMPLE_POINTS];
    let mut n = 0.0;
    for d in demos {
        let s = &d.samples;
        if s.is_empty() {
            continue;
        }
        let timed = s.iter().all(|x| x.t_s.is_finite());
        let time = |k: usize| if timed { s[k].t_s } else { k as f64 };
        let (t0, t1) = (time(0), time(s.len() - 1));
        let mut k = 0;
        for (m, acc) in sum.iter_mut().enumerate() {
            let at = t0 + (t1 - t0) * m as f64 / (RESAMPLE_POINTS - 1) as f64;
            while k + 2 < s.len() && time(k + 1) < at {
                k += 1;
            }
            let k1 = (k + 1).min(s.len() - 1);
            let (ta, tb) = (time(k), time(k1));
            let f = if tb > ta {
                ((at - ta) / (tb - ta)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let (a, b) = (&s[k].joints_deg, &s[k1].joints_deg);
            for j in 0..MAX_JOINTS {
                acc[j] += a[j] + (b[j] - a[j]) * f;
            }
        }
        n += 1.0;
    }
    if n == 0.0 {
        return Vec::new();
    }
    sum.into_iter().map(|q| q.map(|v| v / n)).collect()
}

#[cfg(test)]
mod tests {
    use super::super::tests::traj;
    use super::*;

    #[test]
    fn the_time_aligned_mean_averages_at_equal_fractions_of_time() {
        // One demonstration at constant speed, one that waits first: at half time the first
        // is at 5, the second still at 0 → 2.5.
        let a = traj(1, &[(0.0, 0.0), (1.0, 10.0)]);
        let b = traj(2, &[(0.0, 0.0), (0.5, 0.0), (1.0, 10.0)]);
        let m = time_aligned_mean(&[&a, &b]);
        assert_eq!(m.len(), RESAMPLE_POINTS);
        assert!((m[0][0]).abs() < 1e-12);
        assert!((m[RESAMPLE_POINTS - 1][0] - 10.0).abs() < 1e-12);
        let half = (RESAMPLE_POINTS - 1) as f64 / 2.0;
        let k = half.floor() as usize;
        let frac = k as f64 / (RESAMPLE_POINTS - 1) as f64;
        let expect = (10.0 * frac + 0.0) / 2.0;
        assert!((m[k][0] - expect).abs() < 1e-9, "{} vs {expect}", m[k][0]);
    }
}
