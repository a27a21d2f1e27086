//! Judging a held-out take: the take as the evaluation sees it, and the thresholds of the
//! judgement as fractions of its extent.

use crate::arm::ArmModel;
use crate::dtw::{THIN_FRACTION, extent, resample_by_arc, thin, thin_spacing};
use crate::eval::RunOptions;
use crate::trajectory::{Sample, Trajectory, joint_distance};

use super::joints_of;

/// The stretch of the held-out take, as a fraction of its [`extent`], that one prediction
/// may advance over before it is a skip: 1/6, 25° on a motion of 150° (the engine's
/// `FollowOptions::SKIP_ARC_DEG`, two and a half default radii, on tasks A–C).
pub const SKIP_FRACTION: f64 = 1.0 / 6.0;

/// A prediction that moves the arm less than this fraction of the held-out take's
/// [`extent`] is no skip however far along h it lands (`FollowOptions::min_skip_deg`): half
/// of [`SKIP_FRACTION`]. Takes differ in shape by up to a tenth of the motion, so at a cusp
/// (an N's apex) h's turn can lie a tenth of the extent beyond the arm's, and an arm that
/// turns there is nearest to h's return stroke a fifth of the extent ahead.
pub const MIN_SKIP_FRACTION: f64 = SKIP_FRACTION / 2.0;

/// The end zone, as a fraction of the held-out take's [`extent`]: the end counts as reached
/// once the arm is nearest to the take within this much joint arc of its last sample. 1/300,
/// 0.5° on a motion of 150° (the engine's `FollowOptions::END_ARC_DEG` on tasks A–C).
pub const END_FRACTION: f64 = 1.0 / 300.0;

/// The held-out take `t` as the evaluation judges against it: thinned to
/// [`thin_spacing`] of its [`extent`] (see the module docs), then resampled evenly along its
/// joint arc at that spacing (its first and last sample kept), numbered from 0. A take that
/// does not move is returned as it is.
pub fn judged_take(arm: &ArmModel, t: &Trajectory) -> Trajectory {
    let joints = joints_of(t);
    let spacing = thin_spacing(&joints);
    let thinned = thin(&joints, spacing);
    let arc: f64 = thinned
        .windows(2)
        .map(|w| joint_distance(&w[0], &w[1]))
        .sum();
    if !(spacing > 0.0 && arc > 0.0) {
        return t.clone();
    }
    // At least two points; a count of points whose spacing is at most `spacing`.
    let n = ((arc / spacing).ceil() as usize).max(1) + 1;
    let samples: Option<Vec<Sample>> = resample_by_arc(&thinned, n)
        .into_iter()
        .enumerate()
        .map(|(k, q)| Sample::from_joints(arm, t.seq_id, k as u32, f64::NAN, q).ok())
        .collect();
    match samples {
        Some(samples) => Trajectory {
            seq_id: t.seq_id,
            samples,
        },
        None => t.clone(),
    }
}

/// A prediction that moves the arm no farther than this many times the largest step
/// between two samples of the takes the memory learnt is no skip (with
/// [`MIN_SKIP_FRACTION`], whichever is larger): the memory steps from sample to sample of
/// what it learnt, and a take recorded at 10 Hz steps up to 0.18 of the motion's extent
/// between two samples. At a corner such a step, the takes' own chord across it, lands
/// farther along the held-out take's arc than [`SKIP_FRACTION`], and the takes themselves,
/// replayed, would be judged to skip there. A quarter more than the largest step: a read
/// averages the successors of several neighbours around the arm, not one sample's.
pub const SKIP_STEP_FACTOR: f64 = 1.25;

/// The largest step between consecutive samples of any of `takes` (Euclidean over the
/// joints, degrees); 0 for takes of fewer than two samples.
pub fn largest_step(takes: &[&Trajectory]) -> f64 {
    takes
        .iter()
        .map(|t| {
            joints_of(t)
                .windows(2)
                .map(|w| joint_distance(&w[0], &w[1]))
                .filter(|d| d.is_finite())
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max)
}

/// How a run is judged against `judged` (from [`judged_take`]) for a memory that learnt
/// `learnt`: the engine's `FollowOptions::for_states` (three traversals' worth of steps,
/// patience 3, monotone matching), stuck judged by progress along the take's path (it has
/// its own speed), the skip limit [`SKIP_FRACTION`] of the take's extent for a prediction
/// that moves at least [`MIN_SKIP_FRACTION`] of it and [`SKIP_STEP_FACTOR`] × the learnt
/// takes' largest step, and the end zone [`END_FRACTION`] of the extent.
pub fn judge_options(judged: &Trajectory, learnt: &[&Trajectory]) -> RunOptions {
    let mut options = RunOptions::for_demo(judged);
    options.follow.progress_on_path = true;
    // The judged take is spaced evenly (at `THIN_FRACTION` of its extent, or the noise
    // floor of `thin_spacing` where that is larger), so a fraction of the extent is a fixed
    // number of its samples.
    let joints = joints_of(judged);
    let extent_deg = extent(&joints);
    let spacing = joints
        .windows(2)
        .map(|w| joint_distance(&w[0], &w[1]))
        .sum::<f64>()
        / joints.len().saturating_sub(1).max(1) as f64;
    let advance = if spacing > 0.0 {
        SKIP_FRACTION * extent_deg / spacing
    } else {
        SKIP_FRACTION / THIN_FRACTION
    };
    options.follow.max_advance = advance.ceil().max(1.0) as u32;
    options.follow.min_skip_deg =
        (MIN_SKIP_FRACTION * extent_deg).max(SKIP_STEP_FACTOR * largest_step(learnt));
    options.follow.end_arc_deg = END_FRACTION * extent_deg;
    // The run is scored whole, as the baselines' paths are: a stretch the judge calls
    // stuck or backwards (an arm on a take whose stroke is shorter than h's, the same
    // shape shifted) is counted, and the run goes on to where the memory takes it — the
    // goal, a cycle, or a standstill until the step limit.
    options.follow.patience = options.follow.max_steps;
    options
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::MAX_JOINTS;

    /// An L drawn in two joints, sparsely: 5° between samples, as at 10 Hz.
    fn sparse_l() -> Trajectory {
        let arm = ArmModel::pa10_6c();
        let mut points: Vec<(f64, f64)> = (0..=4).map(|k| (5.0 * f64::from(k), 10.0)).collect();
        points.extend((1..=4).map(|k| (20.0, 10.0 + 5.0 * f64::from(k))));
        Trajectory {
            seq_id: 1,
            samples: points
                .iter()
                .enumerate()
                .map(|(i, &(a, b))| {
                    Sample::from_joints(
                        &arm,
                        1,
                        i as u32,
                        i as f64 * 0.1,
                        [a, b, 90.0, 0.0, 40.0, 0.0],
                    )
                    .unwrap()
                })
                .collect(),
        }
    }

    /// Follows `take` judged against itself, learnt, each prediction given by `next`.
    fn judge_self(
        take: &Trajectory,
        mut next: impl FnMut(&[f64; MAX_JOINTS]) -> [f64; MAX_JOINTS],
    ) -> crate::eval::RunReport {
        let arm = ArmModel::pa10_6c();
        let judged = judged_take(&arm, take);
        let options = judge_options(&judged, &[take]);
        let start = take.samples[0].joints_deg;
        crate::eval::evaluate(&arm, &judged, start, &options, |q| {
            let to = next(q);
            let state = Sample::from_joints(&arm, 1, 0, f64::NAN, &to[..6])
                .map(|s| crate::eval::sample_to_state(&s));
            Ok::<_, std::convert::Infallible>(crate::eval::PredictionInfo {
                state: state.ok(),
                fell_back: false,
                neighbours: 1,
                nearest: Some(0.0),
                second_nearest: None,
                mean_distance: None,
                predict_time: std::time::Duration::ZERO,
                jump: false,
            })
        })
        .unwrap()
    }

    #[test]
    fn a_step_as_long_as_the_learnt_takes_own_is_no_skip_and_a_leap_to_the_goal_is() {
        let take = sparse_l();
        let joints = joints_of(&take);
        // Every step, 5°, is more than a sixth of the extent (28.3°): judged by the extent
        // alone, the take replayed would skip at every sample.
        assert!(5.0 > SKIP_FRACTION * extent(&joints));
        let mut k = 0;
        let replayed = judge_self(&take, |_| {
            k = (k + 1).min(joints.len() - 1);
            joints[k]
        });
        assert!(replayed.reached_end, "{}", replayed.trace_text());
        assert_eq!(replayed.skipped, 0, "{}", replayed.trace_text());
        let goal = joints[joints.len() - 1];
        let leapt = judge_self(&take, |_| goal);
        assert!(leapt.skipped > 0, "{}", leapt.trace_text());
        assert!(!leapt.reached_end);
    }
}
