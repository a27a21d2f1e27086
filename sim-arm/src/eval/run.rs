use sdm_service::engine::State;
use sdm_service::engine::follow::{Answer, FollowOptions, follow_answers, nearest_index};
use serde::{Deserialize, Serialize};

use super::{
    Backend, BackendFactory, MemorySpec, Placement, PredictionInfo, learn, trajectory_states,
};
use crate::arm::{ArmModel, MAX_JOINTS};
use crate::tracking::{Tracking, tracking};
use crate::trajectory::Trajectory;

// ---------------------------------------------------------------------------------------------
// Closed loop.

/// How long a closed-loop run may go on, and how many predictions Table I averages over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunOptions {
    /// Step limit and patience of the closed loop.
    pub follow: FollowOptions,
    /// Table I's metrics average over this many first predictions (the paper: 30).
    pub table1_predictions: usize,
    /// Stop when the arm reaches the demonstration's last sample (a controller following a
    /// task). When false the loop goes on predicting until `follow.max_steps` (or the
    /// patience runs out): a prediction at the end repeats the end, which is stuck and so an
    /// error by the paper's definition. This is Table I's protocol ("30 predictions").
    pub stop_at_end: bool,
    /// Count only the paper's errors (stuck or backwards), not skips nor jumps: Table I's
    /// protocol, so that its figures stay comparable with the paper's.
    pub paper_errors: bool,
}

/// The paper's number of predictions per Table I run.
pub const TABLE1_PREDICTIONS: usize = 30;

impl RunOptions {
    /// Following a task to its end: [`FollowOptions::for_states`] (up to three traversals,
    /// patience 3, the skip limit scaled to the recording's density), Table I metrics over
    /// the first 30 predictions, skips and jumps counted as errors.
    pub fn for_demo(demo: &Trajectory) -> Self {
        Self {
            follow: FollowOptions::for_states(&trajectory_states(demo)),
            table1_predictions: TABLE1_PREDICTIONS,
            stop_at_end: true,
            paper_errors: false,
        }
    }

    /// Table I's protocol: exactly `predictions` predictions (the paper: 30), not stopping
    /// at errors nor at the end of the demonstration.
    pub fn table1(predictions: usize) -> Self {
        Self {
            follow: FollowOptions {
                max_steps: predictions,
                patience: predictions.max(1),
                max_advance: u32::MAX,
                min_skip_deg: 0.0,
                max_jump_deg: None,
                progress_on_path: false,
                end_arc_deg: 0.0,
                monotone: false,
            },
            table1_predictions: predictions,
            stop_at_end: false,
            paper_errors: true,
        }
    }
}

/// Paper Table I's figures of one run, over its first predictions.
///
/// Distances are in the mode's unit (arithmetic: degrees; binary: bits of the natural-binary
/// joint codes; sum-code: bits = 0.1° steps, L1). Increments are computed from the means, as
/// in the paper: `(second − closest) / closest · 100` and `(avg − closest) / closest · 100`;
/// they are `None` when the mean closest distance is 0 (every query hit a location exactly).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table1Metrics {
    /// Predictions averaged over (at most the requested number).
    pub predictions: usize,
    /// Mean distance to the closest hard location.
    pub dist_closest: f64,
    /// Mean distance to the second closest hard location.
    pub dist_second: f64,
    /// Increment from closest to second closest, percent.
    pub inc_pct: Option<f64>,
    /// Mean of the average distance to all hard locations.
    pub avg_dist: f64,
    /// Increment from closest to the average distance, percent.
    pub avg_inc_pct: Option<f64>,
    /// Mean time per prediction, microseconds.
    pub predict_us: f64,
}

/// One closed-loop step, for traces and plots.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    /// The joints asked from.
    pub query: [f64; MAX_JOINTS],
    /// The predicted joints (`None`: nothing to follow).
    pub predicted: Option<[f64; MAX_JOINTS]>,
    /// Index of the demonstrated sample nearest to the query.
    pub current_index: u32,
    /// Index of the demonstrated sample nearest to the prediction.
    pub predicted_index: Option<u32>,
    /// |NB|.
    pub neighbours: u32,
    /// Whether the answer fell back to the nearest location.
    pub fell_back: bool,
    /// Distance to the closest location, in the mode's unit.
    pub nearest: Option<f64>,
    /// The step was an error: stuck or backwards (the paper's), a skip or a jump.
    pub error: bool,
    /// The prediction skipped part of the demonstration (see [`FollowOptions::max_advance`]).
    pub skip: bool,
    /// The memory flagged the prediction as a jump.
    pub jump: bool,
}

/// The result of one closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// Samples of the demonstration followed.
    pub demo_samples: usize,
    /// Where the run started.
    pub start: [f64; MAX_JOINTS],
    /// Index of the demonstrated sample nearest to the start.
    pub start_index: u32,
    /// Predictions made.
    pub steps: usize,
    /// Predictions that were errors: did not move forward along the demonstration (paper
    /// Table I), skipped part of it, or jumped. Only the first kind under Table I's protocol
    /// ([`RunOptions::paper_errors`]).
    pub errors: u32,
    /// Predictions that skipped part of the demonstration (advanced more than
    /// [`FollowOptions::max_advance`] samples at once).
    pub skips: u32,
    /// Predictions the memory flagged as jumps.
    pub jumps: u32,
    /// Whether the run reached the demonstration's last sample without a skip or a jump.
    pub reached_end: bool,
    /// Whether the run came to the demonstration's last sample at all, skips and jumps
    /// included.
    pub arrived: bool,
    /// The furthest demonstrated sample reached (index of the sample nearest to a followed
    /// state).
    pub progress_index: u32,
    /// Demonstrated samples skipped: `predicted − current − 1` summed over the skip steps
    /// (those that advanced more than [`FollowOptions::max_advance`] samples; the samples an
    /// advance within that limit passes over count as followed).
    pub skipped: u32,
    /// The largest forward jump of one step, in samples (1 when every step moves on by one).
    pub max_advance: u32,
    /// Predictions that fell back to the nearest location (empty neighbourhood).
    pub fallbacks: u32,
    /// Table I's metrics over the first predictions.
    pub table1: Table1Metrics,
    /// Distance of the followed states to the demonstration.
    pub tracking: Tracking,
    /// Every step.
    pub trace: Vec<TraceStep>,
    /// The followed joint path: the start, then every predicted state.
    pub followed: Vec<[f64; MAX_JOINTS]>,
    /// Tool centre point of every followed state (forward kinematics), metres.
    pub followed_tcp_m: Vec<[f64; 3]>,
}

impl RunReport {
    /// One line per step: `current → predicted |NB| (fallback) ERROR`, for investigating a run.
    pub fn trace_text(&self) -> String {
        let mut out = String::new();
        for (n, s) in self.trace.iter().enumerate() {
            let predicted = s
                .predicted_index
                .map_or_else(|| "-".to_owned(), |p| p.to_string());
            out.push_str(&format!(
                "{n:4}: {:4} -> {:>4}  |NB| {:3}{}{}  nearest {}\n",
                s.current_index,
                predicted,
                s.neighbours,
                if s.fell_back { " fallback" } else { "" },
                match (s.error, s.jump, s.skip) {
                    (false, ..) => "",
                    (true, true, _) => "  ERROR (jump)",
                    (true, false, true) => "  ERROR (skip)",
                    (true, false, false) => "  ERROR",
                },
                s.nearest
                    .map_or_else(|| "-".to_owned(), |d| format!("{d:.2}")),
            ));
        }
        out
    }
}

/// Follows `demo` in closed loop from `start`, asking `predict` at every step, and measures
/// the run. The predictor is any closure, e.g. `|q| backend.predict(q)`.
pub fn evaluate<E>(
    arm: &ArmModel,
    demo: &Trajectory,
    start: [f64; MAX_JOINTS],
    options: &RunOptions,
    mut predict: impl FnMut(&[f64; MAX_JOINTS]) -> Result<PredictionInfo, E>,
) -> Result<RunReport, E> {
    let mut states = trajectory_states(demo);
    let last = states.last().map(|s| s.index);
    if !options.stop_at_end
        && let Some(last) = last
    {
        // `follow` stops when the current state is nearest to the sample of the highest
        // index. A sentinel after the last sample, with NaN joints, is never nearest to
        // anything (NaN distances never compare below), so the loop goes on; errors are
        // still judged against the real samples.
        states.push(State::new(
            demo.seq_id,
            last.saturating_add(1),
            [f64::NAN; MAX_JOINTS],
            [f64::NAN; 6],
        ));
    }
    let paper = options.paper_errors;
    let report = follow_answers(&states, &start, options.follow, |q| {
        let info = predict(q)?;
        Ok(Answer {
            state: info.state,
            jump: info.jump && !paper,
            extra: info,
        })
    })?;

    let trace: Vec<TraceStep> = report
        .steps
        .iter()
        .map(|s| TraceStep {
            query: s.query,
            predicted: s.predicted.map(|p| p.joints),
            current_index: s.current_index,
            predicted_index: s.predicted_index,
            neighbours: s.answer.neighbours,
            fell_back: s.answer.fell_back,
            nearest: s.answer.nearest,
            error: s.error,
            skip: s.skip,
            jump: s.jump,
        })
        .collect();
    let mut followed = vec![start];
    followed.extend(
        report
            .steps
            .iter()
            .filter_map(|s| s.predicted.map(|p| p.joints)),
    );
    let followed_tcp_m = followed
        .iter()
        .map(|q| arm.fk(q).map(|p| p.xyz_m).unwrap_or([f64::NAN; 3]))
        .collect();

    let answers: Vec<&PredictionInfo> = report
        .steps
        .iter()
        .take(options.table1_predictions)
        .map(|s| &s.answer)
        .collect();
    let table1 = table1_metrics(&answers);
    let tracking = tracking(arm, demo, &followed[1..]);
    let start_index = nearest_index(&states, &start).unwrap_or(0);
    let progress_index = trace
        .iter()
        .flat_map(|s| [Some(s.current_index), s.predicted_index])
        .flatten()
        .fold(start_index, u32::max);
    let max_advance = trace
        .iter()
        .filter_map(|s| s.predicted_index.map(|p| p.saturating_sub(s.current_index)))
        .max()
        .unwrap_or(0);
    let arrived = report.arrived || last.is_some_and(|l| progress_index >= l);

    Ok(RunReport {
        demo_samples: demo.samples.len(),
        start,
        start_index,
        steps: report.steps.len(),
        errors: report.errors,
        skips: report.skips,
        jumps: report.jumps,
        reached_end: arrived && report.skips == 0 && report.jumps == 0,
        arrived,
        progress_index,
        skipped: report.skipped,
        max_advance,
        fallbacks: report.steps.iter().filter(|s| s.answer.fell_back).count() as u32,
        table1,
        tracking,
        trace,
        followed,
        followed_tcp_m,
    })
}

/// Learns `demo` into a fresh memory from `factory` and follows it from `placement`.
pub fn learn_and_run<F: BackendFactory>(
    factory: &mut F,
    name: &str,
    spec: &MemorySpec,
    arm: &ArmModel,
    demo: &Trajectory,
    placement: &Placement,
    options: &RunOptions,
) -> anyhow::Result<RunReport> {
    use anyhow::Context as _;
    let mut backend = factory
        .create(name, spec)
        .with_context(|| format!("creating memory {name}"))?;
    learn(&mut backend, demo).with_context(|| format!("learning into memory {name}"))?;
    run_from(&mut backend, arm, demo, placement, options)
}

/// Follows `demo` from `placement` on an already learnt backend.
pub fn run_from<B: Backend>(
    backend: &mut B,
    arm: &ArmModel,
    demo: &Trajectory,
    placement: &Placement,
    options: &RunOptions,
) -> anyhow::Result<RunReport> {
    use anyhow::Context as _;
    let start = placement
        .joints(arm, demo)
        .with_context(|| format!("placing the arm at {}", placement.label()))?;
    backend.begin_run();
    evaluate(arm, demo, start, options, |q| backend.predict(q))
        .with_context(|| format!("following from {}", placement.label()))
}

fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 { 0.0 } else { sum / n as f64 }
}

fn increment_pct(from: f64, to: f64) -> Option<f64> {
    (from > 0.0).then(|| (to - from) / from * 100.0)
}

fn table1_metrics(answers: &[&PredictionInfo]) -> Table1Metrics {
    let dist_closest = mean(answers.iter().filter_map(|a| a.nearest));
    let dist_second = mean(answers.iter().filter_map(|a| a.second_nearest));
    let avg_dist = mean(answers.iter().filter_map(|a| a.mean_distance));
    Table1Metrics {
        predictions: answers.len(),
        dist_closest,
        dist_second,
        inc_pct: increment_pct(dist_closest, dist_second),
        avg_dist,
        avg_inc_pct: increment_pct(dist_closest, avg_dist),
        predict_us: mean(answers.iter().map(|a| a.predict_time.as_secs_f64() * 1e6)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::sample_to_state;
    use crate::tasks::{TaskId, TaskSpec};
    use std::time::Duration;

    #[test]
    fn increments_follow_the_paper() {
        // Paper Table I, task A, arithmetic, r = 10.
        assert!((increment_pct(11.50, 17.60).unwrap() - 53.04).abs() < 0.01);
        assert!((increment_pct(11.50, 1142.67).unwrap() - 9836.26).abs() < 0.01);
        assert_eq!(increment_pct(0.0, 5.0), None);
    }

    #[test]
    fn perfect_replay_has_no_tracking_error() {
        let arm = ArmModel::pa10_6c();
        let demo = TaskSpec::new(TaskId::C).generate(&arm).unwrap();
        let mut next = 1;
        let samples = demo.samples.clone();
        let report = evaluate(
            &arm,
            &demo,
            samples[0].joints_deg,
            &RunOptions::for_demo(&demo),
            |_| {
                let s = sample_to_state(&samples[next.min(samples.len() - 1)]);
                next += 1;
                Ok::<_, std::convert::Infallible>(PredictionInfo {
                    state: Some(s),
                    fell_back: false,
                    neighbours: 1,
                    nearest: Some(0.0),
                    second_nearest: Some(4.0),
                    mean_distance: Some(100.0),
                    predict_time: Duration::from_micros(3),
                    jump: false,
                })
            },
        )
        .unwrap();
        assert!(report.reached_end);
        assert_eq!(report.errors, 0);
        assert_eq!(report.steps, samples.len() - 1);
        assert!(report.tracking.max_joint_err_deg < 1e-12);
        assert!(report.tracking.max_tcp_err_mm < 1e-9);
        assert_eq!(report.table1.predictions, 30.min(report.steps));
        assert_eq!(report.table1.inc_pct, None);
        assert!((report.table1.predict_us - 3.0).abs() < 1e-9);
        assert_eq!(report.followed.len(), samples.len());
    }
}
