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

use crate::arm::MAX_JOINTS;
use std::fmt::Write as _;

use anyhow::Context as _;
use sdm_service::engine::Mode;
use serde::Serialize;

use crate::arm::ArmModel;
use crate::dtw::{
    RESAMPLE_POINTS, THIN_FRACTION, dtw_per_point, extent, resample_by_arc, thin, thin_spacing,
};
use crate::eval::{Backend, BackendFactory, MemorySpec, RunOptions, evaluate, learn};
use crate::tasks::{TaskId, TaskSpec};
use crate::trajectory::{Sample, Trajectory, joint_distance};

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

/// The demonstrations thinned (each to [`thin_spacing`] of its own extent) and resampled
/// to [`RESAMPLE_POINTS`] points evenly along their joint arc (as [`dtw_per_point`] does)
/// and averaged point by point.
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

/// The summary of one task (or "all") and method over its held-out runs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneraliseSummary {
    /// The task, or `None` for all tasks together.
    pub task: Option<TaskId>,
    /// How.
    pub method: Method,
    /// Held-out demonstrations.
    pub runs: usize,
    /// Mean DTW per point, degrees.
    pub dtw_mean_deg: f64,
    /// Largest DTW per point, degrees.
    pub dtw_max_deg: f64,
    /// Mean normalised DTW (DTW per point / extent of the held-out take).
    pub dtw_norm_mean: f64,
    /// Largest normalised DTW.
    pub dtw_norm_max: f64,
    /// Mean final error, degrees.
    pub final_mean_deg: f64,
    /// Largest final error, degrees.
    pub final_max_deg: f64,
    /// Closed loop: runs that reached the end without a skip or a jump.
    pub reached: Option<usize>,
    /// Closed loop: jumps over all runs.
    pub jumps: Option<u32>,
    /// Closed loop: skipped samples over all runs.
    pub skipped: Option<u32>,
    /// Closed loop: errors over all runs.
    pub errors: Option<u32>,
}

/// One summary per task and method in the order met, then one per method over all tasks
/// (when there is more than one task).
pub fn summarise(runs: &[GeneraliseRun]) -> Vec<GeneraliseSummary> {
    let mut tasks: Vec<TaskId> = Vec::new();
    let mut methods: Vec<Method> = Vec::new();
    for r in runs {
        if !tasks.contains(&r.task) {
            tasks.push(r.task);
        }
        if !methods.contains(&r.method) {
            methods.push(r.method);
        }
    }
    let mut out = Vec::new();
    let mut groups: Vec<Option<TaskId>> = tasks.iter().copied().map(Some).collect();
    if tasks.len() > 1 {
        groups.push(None);
    }
    for task in groups {
        for &method in &methods {
            let g: Vec<&GeneraliseRun> = runs
                .iter()
                .filter(|r| r.method == method && task.is_none_or(|t| r.task == t))
                .collect();
            if g.is_empty() {
                continue;
            }
            let n = g.len() as f64;
            let sum_opt = |f: fn(&GeneraliseRun) -> Option<u32>| -> Option<u32> {
                g.iter().map(|r| f(r)).sum::<Option<u32>>()
            };
            out.push(GeneraliseSummary {
                task,
                method,
                runs: g.len(),
                dtw_mean_deg: g.iter().map(|r| r.dtw_deg).sum::<f64>() / n,
                dtw_max_deg: g.iter().map(|r| r.dtw_deg).fold(0.0, f64::max),
                dtw_norm_mean: g.iter().map(|r| r.dtw_norm).sum::<f64>() / n,
                dtw_norm_max: g.iter().map(|r| r.dtw_norm).fold(0.0, f64::max),
                final_mean_deg: g.iter().map(|r| r.final_err_deg).sum::<f64>() / n,
                final_max_deg: g.iter().map(|r| r.final_err_deg).fold(0.0, f64::max),
                reached: g
                    .iter()
                    .map(|r| r.reached_end.map(usize::from))
                    .sum::<Option<usize>>(),
                jumps: sum_opt(|r| r.jumps),
                skipped: sum_opt(|r| r.skipped),
                errors: sum_opt(|r| r.errors),
            });
        }
    }
    out
}

fn task_label(t: Option<TaskId>) -> String {
    t.map_or_else(|| "all".to_owned(), |t| t.to_string())
}

fn opt<T: ToString>(v: Option<T>) -> String {
    v.map_or_else(|| "–".to_owned(), |v| v.to_string())
}

/// The summaries as a Markdown table.
pub fn render_markdown(rows: &[GeneraliseSummary]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| task | method | runs | DTW per point mean / max (deg) | DTW / extent mean / max (%) | final error mean / max (deg) | end reached | jumps | skipped | errors |"
    );
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let reached = r
            .reached
            .map_or_else(|| "–".to_owned(), |k| format!("{k}/{}", r.runs));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {reached} | {} | {} | {} |",
            task_label(r.task),
            r.method.label(),
            r.runs,
            r.dtw_mean_deg,
            r.dtw_max_deg,
            100.0 * r.dtw_norm_mean,
            100.0 * r.dtw_norm_max,
            r.final_mean_deg,
            r.final_max_deg,
            opt(r.jumps),
            opt(r.skipped),
            opt(r.errors),
        );
    }
    out
}

/// The summaries as CSV (empty fields where a column does not apply).
pub fn render_csv(rows: &[GeneraliseSummary]) -> String {
    let mut out = String::from(
        "task,method,runs,dtw_mean_deg,dtw_max_deg,dtw_norm_mean,dtw_norm_max,final_mean_deg,final_max_deg,reached,jumps,skipped,errors\n",
    );
    let e = |v: Option<String>| v.unwrap_or_default();
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{}",
            task_label(r.task),
            r.method.label(),
            r.runs,
            r.dtw_mean_deg,
            r.dtw_max_deg,
            r.dtw_norm_mean,
            r.dtw_norm_max,
            r.final_mean_deg,
            r.final_max_deg,
            e(r.reached.map(|v| v.to_string())),
            e(r.jumps.map(|v| v.to_string())),
            e(r.skipped.map(|v| v.to_string())),
            e(r.errors.map(|v| v.to_string())),
        );
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The grid of DESIGN §14 and its margins.

/// One cell of the grid: a task recorded at one scale and one rate.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cell {
    /// The task.
    pub task: TaskId,
    /// The path scale about the goal.
    pub scale: f64,
    /// The fixed recording rate, Hz (`None`: the paper's jittered 6–10 Hz).
    pub rate_hz: Option<f64>,
}

impl Cell {
    /// The cell of a run.
    pub fn of(run: &GeneraliseRun) -> Self {
        Self {
            task: run.task,
            scale: run.scale,
            rate_hz: run.rate_hz,
        }
    }

    /// A name usable in file names, e.g. `x0.2-1000hz-planar-hook`.
    pub fn file_stem(&self) -> String {
        let rate = self
            .rate_hz
            .map_or_else(|| "6-10hz".to_owned(), |hz| format!("{hz}hz"));
        let task = self.task.to_string().replace(':', "-");
        format!("x{}-{rate}-{task}", self.scale)
    }

    /// The rate as printed: `1000 Hz` or `6–10 Hz`.
    pub fn rate_label(&self) -> String {
        self.rate_hz
            .map_or_else(|| "6–10 Hz".to_owned(), |hz| format!("{hz} Hz"))
    }
}

/// The cells of `runs`, in the order met.
pub fn cells(runs: &[GeneraliseRun]) -> Vec<Cell> {
    let mut out: Vec<Cell> = Vec::new();
    for r in runs {
        let c = Cell::of(r);
        if !out.contains(&c) {
            out.push(c);
        }
    }
    out
}

/// The methods of `runs`, in the order met.
pub fn methods(runs: &[GeneraliseRun]) -> Vec<Method> {
    let mut out: Vec<Method> = Vec::new();
    for r in runs {
        if !out.contains(&r.method) {
            out.push(r.method);
        }
    }
    out
}

/// Mean normalised DTW of `method`'s runs in `cell` (`None`: no run).
pub fn cell_mean(runs: &[GeneraliseRun], cell: &Cell, method: Method) -> Option<f64> {
    let v: Vec<f64> = runs
        .iter()
        .filter(|r| r.method == method && Cell::of(r) == *cell)
        .map(|r| r.dtw_norm)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// The mean over the cells of `method`'s cell means (each cell weighs the same).
pub fn grid_mean(runs: &[GeneraliseRun], method: Method) -> Option<f64> {
    let means: Vec<f64> = cells(runs)
        .iter()
        .filter_map(|c| cell_mean(runs, c, method))
        .collect();
    (!means.is_empty()).then(|| means.iter().sum::<f64>() / means.len() as f64)
}

/// The grid's bound on every memory mode's grid mean: at most this fraction of the
/// replay's (DESIGN §14, "better than replaying").
pub const GRID_REPLAY_MARGIN: f64 = 0.9;

/// A margin of DESIGN §14 a memory mode missed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum MarginViolation {
    /// In a cell, the mode's mean normalised DTW is above the replay's.
    AboveReplay {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// Its mean normalised DTW.
        dtw_norm: f64,
        /// The replay's.
        replay: f64,
    },
    /// In a cell, the mode's mean normalised DTW is above the arc-aligned mean's.
    AboveArcMean {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// Its mean normalised DTW.
        dtw_norm: f64,
        /// The arc-aligned mean's.
        arc_mean: f64,
    },
    /// Over the grid, the mode's mean is above [`GRID_REPLAY_MARGIN`] × the replay's.
    GridAboveReplay {
        /// The memory mode.
        mode: Mode,
        /// Its grid mean of normalised DTW.
        dtw_norm: f64,
        /// The bound, [`GRID_REPLAY_MARGIN`] × the replay's grid mean.
        bound: f64,
    },
    /// A run did not reach the held-out take's goal (without a skip or a jump).
    GoalMissed {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// The held-out take.
        held_out: u32,
    },
    /// A run's predictions jumped.
    Jumps {
        /// The cell.
        cell: Cell,
        /// The memory mode.
        mode: Mode,
        /// The held-out take.
        held_out: u32,
        /// How many jumps.
        jumps: u32,
    },
}

/// The replay and the arc-aligned mean the margins hold a memory to: the start-corrected
/// ones when present (the stronger baselines), else the plain ones.
fn bars(methods: &[Method]) -> (Option<Method>, Option<Method>) {
    let pick = |a: Method, b: Method| {
        if methods.contains(&a) {
            Some(a)
        } else if methods.contains(&b) {
            Some(b)
        } else {
            None
        }
    };
    (
        pick(Method::DecayingReplay, Method::NearestReplay),
        pick(Method::DecayingArcMean, Method::ArcAlignedMean),
    )
}

/// Checks the margins of DESIGN §14 on a grid's runs: in every cell, every memory mode's
/// mean normalised DTW at most the replay's and the arc-aligned mean's (the start-corrected
/// variants, [`Method::DecayingReplay`] and [`Method::DecayingArcMean`], when the runs have
/// them); over the grid, every mode's mean of cell means at most [`GRID_REPLAY_MARGIN`] ×
/// the replay's; every run reaching the goal; no jump. Empty when every margin holds.
pub fn margins(runs: &[GeneraliseRun]) -> Vec<MarginViolation> {
    let all = methods(runs);
    let (replay, arc) = bars(&all);
    let modes: Vec<Mode> = all
        .iter()
        .filter_map(|m| match m {
            Method::Memory(mode) => Some(*mode),
            _ => None,
        })
        .collect();
    let mut out = Vec::new();
    for cell in cells(runs) {
        let bar = |m: Option<Method>| m.and_then(|m| cell_mean(runs, &cell, m));
        let (replay_mean, arc_mean) = (bar(replay), bar(arc));
        for &mode in &modes {
            let Some(dtw_norm) = cell_mean(runs, &cell, Method::Memory(mode)) else {
                continue;
            };
            if let Some(replay) = replay_mean
                && dtw_norm > replay
            {
                out.push(MarginViolation::AboveReplay {
                    cell,
                    mode,
                    dtw_norm,
                    replay,
                });
            }
            if let Some(arc_mean) = arc_mean
                && dtw_norm > arc_mean
            {
                out.push(MarginViolation::AboveArcMean {
                    cell,
                    mode,
                    dtw_norm,
                    arc_mean,
                });
            }
            for r in runs
                .iter()
                .filter(|r| r.method == Method::Memory(mode) && Cell::of(r) == cell)
            {
                if r.reached_end != Some(true) {
                    out.push(MarginViolation::GoalMissed {
                        cell,
                        mode,
                        held_out: r.held_out,
                    });
                }
                if let Some(jumps) = r.jumps
                    && jumps > 0
                {
                    out.push(MarginViolation::Jumps {
                        cell,
                        mode,
                        held_out: r.held_out,
                        jumps,
                    });
                }
            }
        }
    }
    if let Some(replay_grid) = replay.and_then(|m| grid_mean(runs, m)) {
        let bound = GRID_REPLAY_MARGIN * replay_grid;
        for &mode in &modes {
            if let Some(dtw_norm) = grid_mean(runs, Method::Memory(mode))
                && dtw_norm > bound
            {
                out.push(MarginViolation::GridAboveReplay {
                    mode,
                    dtw_norm,
                    bound,
                });
            }
        }
    }
    out
}

/// The grid as a Markdown table: per cell the mean normalised DTW of every method (percent
/// of the held-out take's extent), goals reached and jumps per memory mode, and per memory
/// mode the ratio of its mean to the replay's ([`margins`]' replay); then the grid means
/// (each cell weighing the same) and the goals and jumps over the grid.
pub fn render_grid_markdown(runs: &[GeneraliseRun]) -> String {
    let all = methods(runs);
    let (replay, _) = bars(&all);
    let modes: Vec<Mode> = all
        .iter()
        .filter_map(|m| match m {
            Method::Memory(mode) => Some(*mode),
            _ => None,
        })
        .collect();
    let mut out = String::new();
    let mut head = String::from("| scale | rate | task |");
    let mut rule = String::from("|---|---|---|");
    for m in &all {
        let _ = write!(head, " {} (%) |", m.label());
        rule.push_str("---|");
    }
    for mode in &modes {
        let _ = write!(head, " {} goals | {} jumps |", mode.as_str(), mode.as_str());
        rule.push_str("---|---|");
    }
    if replay.is_some() {
        for mode in &modes {
            let _ = write!(head, " {} / replay |", mode.as_str());
            rule.push_str("---|");
        }
    }
    let _ = writeln!(out, "{head}");
    let _ = writeln!(out, "{rule}");
    let pct = |v: Option<f64>| v.map_or_else(|| "–".to_owned(), |v| format!("{:.2}", 100.0 * v));
    let ratio = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) if b > 0.0 => format!("{:.2}", a / b),
        _ => "–".to_owned(),
    };
    let goals_jumps = |pred: &dyn Fn(&GeneraliseRun) -> bool, mode: Mode| {
        let g: Vec<&GeneraliseRun> = runs
            .iter()
            .filter(|r| r.method == Method::Memory(mode) && pred(r))
            .collect();
        let reached = g.iter().filter(|r| r.reached_end == Some(true)).count();
        let jumps: u32 = g.iter().filter_map(|r| r.jumps).sum();
        format!(" {reached}/{} | {jumps} |", g.len())
    };
    for cell in cells(runs) {
        let mut row = format!(
            "| ×{} | {} | {} |",
            cell.scale,
            cell.rate_label(),
            cell.task
        );
        for &m in &all {
            let _ = write!(row, " {} |", pct(cell_mean(runs, &cell, m)));
        }
        for &mode in &modes {
            row.push_str(&goals_jumps(&|r| Cell::of(r) == cell, mode));
        }
        if let Some(rm) = replay {
            for &mode in &modes {
                let _ = write!(
                    row,
                    " {} |",
                    ratio(
                        cell_mean(runs, &cell, Method::Memory(mode)),
                        cell_mean(runs, &cell, rm)
                    )
                );
            }
        }
        let _ = writeln!(out, "{row}");
    }
    let mut row = String::from("| **grid** | | **mean** |");
    for &m in &all {
        let _ = write!(row, " **{}** |", pct(grid_mean(runs, m)));
    }
    for &mode in &modes {
        row.push_str(&goals_jumps(&|_| true, mode));
    }
    if let Some(rm) = replay {
        for &mode in &modes {
            let _ = write!(
                row,
                " **{}** |",
                ratio(grid_mean(runs, Method::Memory(mode)), grid_mean(runs, rm))
            );
        }
    }
    let _ = writeln!(out, "{row}");
    out
}

/// The grid as CSV, one line per cell and method: `scale,rate_hz,task,method,runs,
/// dtw_norm_mean,dtw_mean_deg,extent_mean_deg,reached,jumps` (rate empty for the paper's
/// jittered rate; reached and jumps empty for a baseline).
pub fn render_grid_csv(runs: &[GeneraliseRun]) -> String {
    let mut out = String::from(
        "scale,rate_hz,task,method,runs,dtw_norm_mean,dtw_mean_deg,extent_mean_deg,reached,jumps\n",
    );
    for cell in cells(runs) {
        for m in methods(runs) {
            let g: Vec<&GeneraliseRun> = runs
                .iter()
                .filter(|r| r.method == m && Cell::of(r) == cell)
                .collect();
            if g.is_empty() {
                continue;
            }
            let n = g.len() as f64;
            let mean = |f: fn(&GeneraliseRun) -> f64| g.iter().map(|r| f(r)).sum::<f64>() / n;
            let reached: Option<usize> = g.iter().map(|r| r.reached_end.map(usize::from)).sum();
            let jumps: Option<u32> = g.iter().map(|r| r.jumps).sum();
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{}",
                cell.scale,
                cell.rate_hz.map(|v| v.to_string()).unwrap_or_default(),
                cell.task,
                m.label(),
                g.len(),
                mean(|r| r.dtw_norm),
                mean(|r| r.dtw_deg),
                mean(|r| r.extent_deg),
                reached.map(|v| v.to_string()).unwrap_or_default(),
                jumps.map(|v| v.to_string()).unwrap_or_default(),
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::InProcessFactory;
    use crate::trajectory::Sample;

    fn traj(seq_id: u32, points: &[(f64, f64)]) -> Trajectory {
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

    fn run(
        task: TaskId,
        scale: f64,
        method: Method,
        held_out: u32,
        dtw_norm: f64,
    ) -> GeneraliseRun {
        let memory = matches!(method, Method::Memory(_));
        GeneraliseRun {
            task,
            scale,
            rate_hz: Some(100.0),
            method,
            held_out,
            dtw_deg: dtw_norm * 10.0,
            extent_deg: 10.0,
            dtw_norm,
            final_err_deg: 0.0,
            reached_end: memory.then_some(true),
            jumps: memory.then_some(0),
            skipped: memory.then_some(0),
            errors: memory.then_some(0),
        }
    }

    /// Two cells, two held-out takes each: replay 0.10, arc mean 0.12 in both.
    fn grid(memory: [f64; 2]) -> Vec<GeneraliseRun> {
        let mut out = Vec::new();
        for (scale, m) in [(0.2, memory[0]), (1.0, memory[1])] {
            for h in 1..=2 {
                out.push(run(TaskId::C, scale, Method::Memory(Mode::SumCode), h, m));
                out.push(run(TaskId::C, scale, Method::DecayingReplay, h, 0.10));
                out.push(run(TaskId::C, scale, Method::DecayingArcMean, h, 0.12));
                // The plain replay is weaker; the margins hold a memory to the decaying one.
                out.push(run(TaskId::C, scale, Method::NearestReplay, h, 0.30));
            }
        }
        out
    }

    #[test]
    fn margins_hold_when_every_cell_beats_both_bars_and_the_grid_beats_replay_by_ten_percent() {
        assert!(margins(&grid([0.08, 0.09])).is_empty());
    }

    #[test]
    fn margins_flag_a_cell_above_replay_and_a_grid_above_nine_tenths_of_it() {
        // Cell ×1 at 0.11: above replay (0.10), not above the arc mean (0.12); the grid
        // mean 0.095 is above 0.9 × 0.10.
        let v = margins(&grid([0.08, 0.11]));
        assert_eq!(v.len(), 2, "{v:?}");
        assert!(matches!(
            v[0],
            MarginViolation::AboveReplay { cell, mode: Mode::SumCode, .. } if cell.scale == 1.0
        ));
        assert!(matches!(
            v[1],
            MarginViolation::GridAboveReplay {
                mode: Mode::SumCode,
                ..
            }
        ));
        // At 0.13 the arc mean is beaten too.
        let v = margins(&grid([0.08, 0.13]));
        assert!(
            v.iter()
                .any(|x| matches!(x, MarginViolation::AboveArcMean { .. }))
        );
    }

    #[test]
    fn margins_flag_missed_goals_and_jumps() {
        let mut runs = grid([0.05, 0.05]);
        runs[0].reached_end = Some(false);
        runs[0].jumps = Some(2);
        let v = margins(&runs);
        assert_eq!(v.len(), 2, "{v:?}");
        assert!(matches!(
            v[0],
            MarginViolation::GoalMissed { held_out: 1, .. }
        ));
        assert!(matches!(v[1], MarginViolation::Jumps { jumps: 2, .. }));
    }

    #[test]
    fn the_grid_table_has_a_row_per_cell_and_a_grid_line() {
        let runs = grid([0.08, 0.09]);
        let md = render_grid_markdown(&runs);
        assert_eq!(md.lines().count(), 2 + 2 + 1, "{md}");
        assert!(md.contains("| ×0.2 | 100 Hz | C | 8.00 |"), "{md}");
        assert!(md.contains("| 2/2 | 0 | 0.80 |"), "{md}");
        let csv = render_grid_csv(&runs);
        assert_eq!(csv.lines().count(), 1 + 2 * 4, "{csv}");
        assert!((grid_mean(&runs, Method::Memory(Mode::SumCode)).unwrap() - 0.085).abs() < 1e-12);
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
