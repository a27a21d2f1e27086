//! The generalisation benchmark of DESIGN §8: does a memory that learnt several
//! demonstrations of a task follow a new one, started where none of them started?
//!
//! # Protocol
//!
//! Per task, `N` human-like demonstrations ([`TaskSpec::generate_demos`]: own seq_ids,
//! starts a few degrees apart, different speeds, small shape variations, one recording
//! rate). Leave-one-out: for each held-out demonstration h, a fresh memory learns the other
//! N − 1 and the arm is put at h's first sample, a start none of them had. The memory is
//! followed in closed loop, judged against h ([`crate::eval::evaluate`]: errors — stuck
//! judged by progress along h's path, as h has its own speed — skips, jumps, "end reached" =
//! h's last sample reached without a skip or a jump), and its followed path
//! is scored against h by [`dtw_per_point`] (both resampled to 100 points by arc length,
//! DTW cost per point, degrees) and by the final error (joint distance of the last followed
//! state to h's last sample, degrees).
//!
//! # Judged relative to the motion
//!
//! Every threshold of the judgement is a fraction of h's [`extent`] (the Euclidean norm of
//! its per-joint ranges), so that the same motion scaled about its goal by ×0.1 or ×1
//! (`TaskSpec::with_scale`) is judged identically:
//!
//! - h is thinned to [`thin_spacing`] (its samples at least that far apart, the last kept)
//!   and resampled evenly along its joint arc at that spacing ([`judged_take`]): at 1000 Hz
//!   h's last stretch of arc is mostly sensor noise around the goal, and an arm that comes to
//!   rest a little off h's goal (the demonstrations' mean goal) would never be nearest to
//!   it, while one that overshoots past the goal would; and the even spacing makes the
//!   judge's sample-based figures (the skip limit in samples, the matching tolerance of half
//!   the median step) the same fractions of the motion at every rate and scale;
//! - a prediction that advances more than [`SKIP_FRACTION`] of the extent along h, and
//!   moves the arm at least [`MIN_SKIP_FRACTION`] of it and more than [`SKIP_STEP_FACTOR`]
//!   × the largest step between two samples of the learnt takes, is a skip (a short step
//!   that lands far along h crossed a cusp of h's path, and a step no longer than the takes'
//!   own passed over nothing they hold); the end counts as
//!   reached within the last [`END_FRACTION`] of it; stuck is judged by progress along h's
//!   path, which has no threshold;
//! - errors are counted but do not end the run: the followed path is scored whole, as the
//!   baselines' paths are (a takes' apex lower than h's makes a stretch look backwards
//!   against h while the arm follows the shape);
//! - the DTW score thins both paths the same way (see [`dtw_per_point`]), and is reported
//!   both in degrees and divided by the extent ([`GeneraliseRun::dtw_norm`]).
//!
//! One absolute figure is left, in the engine's judge: the matching tolerance is at most
//! 2° (`MATCH_TOLERANCE_DEG`), reached only when the spacing exceeds 4°, i.e. on motions
//! of more than 1200° of extent. Sensor noise is absolute too (it is the sensor's), so that
//! on small motions recorded densely it weighs more.
//!
//! Five baselines are computed in the same run on the same N − 1 demonstrations:
//! - **nearest-demonstration replay**: the demonstration whose first sample is nearest to
//!   h's start, replayed as it was recorded — what a memory that only recalls does;
//! - **replay, start decaying** (DESIGN §14): the same demonstration shifted onto h's start,
//!   the shift decaying linearly in arc fraction to zero at the goal ([`decaying_shift`]) —
//!   a replay that starts where the arm is. The bar of the margins check (it is the stronger
//!   replay: with starts up to a quarter of the motion apart, the plain replay pays the
//!   whole offset at the start);
//! - **arc-aligned mean**: every demonstration thinned and resampled to 100 points evenly
//!   along its joint arc, averaged point by point — the average take, aligned by phase;
//! - **arc mean, start decaying**: that mean shifted onto h's start the same way;
//! - **time-aligned mean**: every demonstration resampled to 100 points evenly in time
//!   (its own duration; sample index where the time is unknown), averaged point by point.
//!   The takes differ in speed (±25 %) and in their time warp (±20 %), so at equal
//!   fractions of time they are at different phases, and the mean cuts across them: it
//!   scores worse than replay (2.1° against 1.4°) for that reason alone. Kept because the
//!   issue names it; the arc-aligned mean is the fair average.

mod baselines;
mod grid;
mod judge;
mod summary;

pub use baselines::{arc_aligned_mean, time_aligned_mean};
pub use grid::{
    Cell, GRID_REPLAY_MARGIN, MarginViolation, cell_mean, cells, grid_mean, margins, methods,
    render_grid_csv, render_grid_markdown,
};
pub use judge::{
    END_FRACTION, MIN_SKIP_FRACTION, SKIP_FRACTION, SKIP_STEP_FACTOR, judge_options, judged_take,
    largest_step,
};
pub use summary::{GeneraliseSummary, render_csv, render_markdown, summarise};

use crate::arm::MAX_JOINTS;

use anyhow::Context as _;
use sdm_service::engine::Mode;
use serde::Serialize;

use crate::arm::ArmModel;
use crate::dtw::{dtw_per_point, extent, thin, thin_spacing};
use crate::eval::{Backend, BackendFactory, MemorySpec, evaluate, learn};
use crate::tasks::{TaskId, TaskSpec};
use crate::trajectory::{Trajectory, joint_distance};

/// What to run.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneralisePlan {
    /// The tasks.
    pub tasks: Vec<TaskId>,
    /// The memory modes (each followed from every held-out start).
    pub modes: Vec<Mode>,
    /// Demonstrations per task, at least 2.
    pub demos: u32,
    /// How the demonstrations are recorded (task, seq_id and mode are set per run): rate,
    /// noise, dead-band, variation.
    pub recording: TaskSpec,
    /// The memory of every run (its mode is replaced by each of `modes`).
    pub memory: MemorySpec,
}

/// How a result was produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// A memory of this mode, followed in closed loop.
    Memory(Mode),
    /// Replaying the demonstration whose start is nearest to the held-out start.
    NearestReplay,
    /// The same demonstration shifted onto the held-out start, the shift decaying to zero at
    /// the goal ([`decaying_shift`]): DESIGN §14's replay baseline.
    DecayingReplay,
    /// The arc-length-aligned mean of the demonstrations.
    ArcAlignedMean,
    /// The arc-aligned mean shifted onto the held-out start, decaying to zero at the goal.
    DecayingArcMean,
    /// The time-aligned mean of the demonstrations.
    TimeAlignedMean,
}

impl Method {
    /// The name printed in tables.
    pub fn label(&self) -> String {
        match self {
            Method::Memory(m) => m.as_str().to_owned(),
            Method::NearestReplay => "nearest replay".to_owned(),
            Method::DecayingReplay => "decaying replay".to_owned(),
            Method::DecayingArcMean => "decaying arc mean".to_owned(),
            Method::ArcAlignedMean => "arc-aligned mean".to_owned(),
            Method::TimeAlignedMean => "time-aligned mean".to_owned(),
        }
    }
}

/// One held-out demonstration followed (or reproduced) by one method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GeneraliseRun {
    /// The task.
    pub task: TaskId,
    /// The path scale of the recordings ([`TaskSpec::scale`]).
    pub scale: f64,
    /// Their fixed rate, Hz (`None`: a rate range, e.g. the paper's jittered 6–10 Hz).
    pub rate_hz: Option<f64>,
    /// How.
    pub method: Method,
    /// The held-out demonstration's seq_id.
    pub held_out: u32,
    /// DTW per point against the held-out demonstration, degrees.
    pub dtw_deg: f64,
    /// The held-out demonstration's [`extent`], degrees.
    pub extent_deg: f64,
    /// Normalised DTW: `dtw_deg / extent_deg`, a fraction of the motion's size.
    pub dtw_norm: f64,
    /// Joint distance of the last state to the held-out demonstration's last sample, degrees.
    pub final_err_deg: f64,
    /// Closed loop only: the held-out end reached without a skip or a jump.
    pub reached_end: Option<bool>,
    /// Closed loop only: predictions flagged as jumps.
    pub jumps: Option<u32>,
    /// Closed loop only: demonstrated samples skipped.
    pub skipped: Option<u32>,
    /// Closed loop only: errors (stuck or backwards, skips, jumps).
    pub errors: Option<u32>,
}

/// Runs the benchmark with memories from `factory`; `progress(done, total)` after each
/// held-out demonstration of each task.
pub fn run_generalise<F: BackendFactory>(
    factory: &mut F,
    arm: &ArmModel,
    plan: &GeneralisePlan,
    mut progress: impl FnMut(usize, usize),
) -> anyhow::Result<Vec<GeneraliseRun>> {
    anyhow::ensure!(
        plan.demos >= 2,
        "leave-one-out needs at least 2 demonstrations, got {}",
        plan.demos
    );
    let total = plan.tasks.len() * plan.demos as usize;
    let mut done = 0;
    let mut runs = Vec::new();
    for &task in &plan.tasks {
        let demos = demos_of(arm, plan, task)?;
        let scale = plan.recording.scale;
        let [lo, hi] = plan.recording.rate_hz;
        let rate_hz = (lo == hi).then_some(lo);
        for (h, held) in demos.iter().enumerate() {
            let train: Vec<&Trajectory> = demos
                .iter()
                .enumerate()
                .filter(|&(k, _)| k != h)
                .map(|(_, d)| d)
                .collect();
            let Some(start) = held.samples.first().map(|s| s.joints_deg) else {
                continue;
            };
            let judged = judged_take(arm, held);
            let extent_deg = extent(&joints_of(held));
            for &mode in &plan.modes {
                let spec = MemorySpec {
                    mode,
                    ..plan.memory
                };
                let name = format!("gen-{task}-{}-{}", mode.as_str(), held.seq_id);
                let mut backend = factory
                    .create(&name, &spec)
                    .with_context(|| format!("creating memory {name}"))?;
                for d in &train {
                    learn(&mut backend, d)
                        .with_context(|| format!("learning seq_id {}", d.seq_id))?;
                }
                backend.begin_run();
                // Judged against a take the memory never saw, at its own speed: progress
                // along its path, not its sample indices, tells stuck from moving on.
                let options = judge_options(&judged, &train);
                let report = evaluate(arm, &judged, start, &options, |q| backend.predict(q))
                    .with_context(|| {
                        format!("following task {task} from seq_id {}", held.seq_id)
                    })?;
                let dtw_deg = score(&report.followed, held);
                runs.push(GeneraliseRun {
                    task,
                    scale,
                    rate_hz,
                    method: Method::Memory(mode),
                    held_out: held.seq_id,
                    dtw_deg,
                    extent_deg,
                    dtw_norm: dtw_deg / extent_deg,
                    final_err_deg: final_error(&report.followed, held),
                    reached_end: Some(report.reached_end),
                    jumps: Some(report.jumps),
                    skipped: Some(report.skipped),
                    errors: Some(report.errors),
                });
            }
            let nearest = nearest_start(&train, &start);
            let replay = nearest.map(joints_of).unwrap_or_default();
            // Shifted along the replayed take thinned as the score thins it: at 1000 Hz the
            // raw samples' arc is lengthened by noise where the arm is slow.
            let replay_thinned = thin(&replay, thin_spacing(&replay));
            let arc_mean = arc_aligned_mean(&train);
            let baselines = [
                (Method::NearestReplay, replay.clone()),
                (
                    Method::DecayingReplay,
                    decaying_shift(&replay_thinned, &start),
                ),
                (Method::ArcAlignedMean, arc_mean.clone()),
                (Method::DecayingArcMean, decaying_shift(&arc_mean, &start)),
                (Method::TimeAlignedMean, time_aligned_mean(&train)),
            ];
            for (method, path) in baselines {
                let dtw_deg = score(&path, held);
                runs.push(GeneraliseRun {
                    task,
                    scale,
                    rate_hz,
                    method,
                    held_out: held.seq_id,
                    dtw_deg,
                    extent_deg,
                    dtw_norm: dtw_deg / extent_deg,
                    final_err_deg: final_error(&path, held),
                    reached_end: None,
                    jumps: None,
                    skipped: None,
                    errors: None,
                });
            }
            done += 1;
            progress(done, total);
        }
    }
    Ok(runs)
}

/// The demonstrations of `task` that `plan` records (seq_ids from 1), as
/// [`run_generalise`] learns and holds them out; the same every time.
pub fn demos_of(
    arm: &ArmModel,
    plan: &GeneralisePlan,
    task: TaskId,
) -> anyhow::Result<Vec<Trajectory>> {
    TaskSpec {
        task,
        ..plan.recording
    }
    .with_seq_id(1)
    .generate_demos(arm, plan.demos)
    .with_context(|| format!("recording task {task}"))
}

fn joints_of(t: &Trajectory) -> Vec<[f64; MAX_JOINTS]> {
    t.samples.iter().map(|s| s.joints_deg).collect()
}

fn score(path: &[[f64; MAX_JOINTS]], reference: &Trajectory) -> f64 {
    dtw_per_point(path, &joints_of(reference)).unwrap_or(f64::NAN)
}

fn final_error(path: &[[f64; MAX_JOINTS]], reference: &Trajectory) -> f64 {
    match (path.last(), reference.samples.last()) {
        (Some(a), Some(b)) => joint_distance(a, &b.joints_deg),
        _ => f64::NAN,
    }
}

/// `path` moved onto `start`: point k shifted by `(start − path[0])·w(s_k)`, where `s_k` is
/// its fraction of `path`'s joint arc length and `w(s) = 1 − s` — the whole offset at the
/// start, none at the goal, linear in between. What a controller that replays a recorded
/// take from a start it did not have would do: blend the offset out along the way, so as
/// to start where it is and still reach the demonstrated goal. A path of zero length is
/// shifted by `w = 1` at its only point and left alone elsewhere.
pub fn decaying_shift(
    path: &[[f64; MAX_JOINTS]],
    start: &[f64; MAX_JOINTS],
) -> Vec<[f64; MAX_JOINTS]> {
    let Some(first) = path.first() else {
        return Vec::new();
    };
    let offset: [f64; MAX_JOINTS] = std::array::from_fn(|j| start[j] - first[j]);
    let mut arc = Vec::with_capacity(path.len());
    let mut acc = 0.0;
    arc.push(0.0);
    for w in path.windows(2) {
        acc += joint_distance(&w[0], &w[1]);
        arc.push(acc);
    }
    path.iter()
        .zip(&arc)
        .enumerate()
        .map(|(k, (q, s))| {
            let w = if acc > 0.0 {
                1.0 - s / acc
            } else if k == 0 {
                1.0
            } else {
                0.0
            };
            std::array::from_fn(|j| q[j] + offset[j] * w)
        })
        .collect()
}

/// The demonstration whose first sample is nearest to `start` (the first on a tie).
fn nearest_start<'a>(
    demos: &[&'a Trajectory],
    start: &[f64; MAX_JOINTS],
) -> Option<&'a Trajectory> {
    let d = |t: &Trajectory| {
        t.samples
            .first()
            .map_or(f64::INFINITY, |s| joint_distance(&s.joints_deg, start))
    };
    let mut best: Option<(&Trajectory, f64)> = None;
    for &t in demos {
        let dt = d(t);
        if best.is_none_or(|(_, b)| dt < b) {
            best = Some((t, dt));
        }
    }
    best.map(|(t, _)| t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::InProcessFactory;
    use crate::trajectory::Sample;

    pub(super) fn traj(seq_id: u32, points: &[(f64, f64)]) -> Trajectory {
        let arm = ArmModel::pa10_6c();
        Trajectory {
            seq_id,
            samples: points
                .iter()
                .enumerate()
                .map(|(i, &(t, x))| {
                    Sample::from_joints(&arm, seq_id, i as u32, t, [x, 10.0, 90.0, 0.0, 40.0, 0.0])
                        .unwrap()
                })
                .collect(),
        }
    }

    #[test]
    fn the_decaying_shift_starts_at_the_start_and_ends_at_the_goal() {
        let path: Vec<[f64; MAX_JOINTS]> = (0..=10)
            .map(|k| [f64::from(k), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .collect();
        let start = [0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let s = decaying_shift(&path, &start);
        assert_eq!(s[0], start);
        assert_eq!(s[10], path[10]);
        // Halfway along the arc, half the offset.
        assert!((s[5][1] - 2.0).abs() < 1e-12 && (s[5][0] - 5.0).abs() < 1e-12);
        assert!(decaying_shift(&[], &start).is_empty());
    }

    #[test]
    fn the_nearest_start_is_chosen() {
        let a = traj(1, &[(0.0, 0.0), (1.0, 10.0)]);
        let b = traj(2, &[(0.0, 3.0), (1.0, 10.0)]);
        let start = [2.5, 10.0, 90.0, 0.0, 40.0, 0.0, 0.0, 0.0];
        assert_eq!(nearest_start(&[&a, &b], &start).map(|t| t.seq_id), Some(2));
    }

    #[test]
    fn a_small_plan_scores_every_method_for_every_held_out_demonstration() {
        let plan = GeneralisePlan {
            tasks: vec![TaskId::C],
            modes: vec![Mode::SumCode],
            demos: 3,
            recording: TaskSpec::new(TaskId::C),
            memory: MemorySpec::new(Mode::SumCode, 10.0),
        };
        let mut calls = 0;
        let runs = run_generalise(
            &mut InProcessFactory,
            &ArmModel::pa10_6c(),
            &plan,
            |_, _| {
                calls += 1;
            },
        )
        .unwrap();
        assert_eq!(calls, 3);
        // sum-code and five baselines, per held-out take.
        assert_eq!(runs.len(), 3 * 6);
        assert!(
            runs.iter()
                .all(|r| r.dtw_deg.is_finite() && r.dtw_deg >= 0.0)
        );
        let s = summarise(&runs);
        assert_eq!(s.len(), 6);
        assert!(render_markdown(&s).contains("| C | sum-code | 3 |"));
        assert_eq!(render_csv(&s).lines().count(), 7);
    }
}
