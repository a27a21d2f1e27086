//! Learning a demonstration into a memory and following it in closed loop, with the paper's
//! error count, its Table I diagnostics and the tracking error against the demonstration.
//!
//! Everything here talks to a memory through the [`Backend`] trait (stream states, end a
//! sequence, predict), so the same code runs against the in-process engine ([`InProcess`])
//! and, once the client library exists, against a daemon over IPC. Closed-loop runs go
//! through [`sdm_service::engine::follow::follow_answers`], which decides what counts as an
//! error: a prediction whose nearest demonstrated sample has an index ≤ that of the current
//! state's (the paper's), one that skips part of the demonstration, or one that jumps (the
//! memory flagged it as farther than its `max_step`).
//!
//! ```
//! use sim_arm::eval::{self, InProcess, MemorySpec, RunOptions};
//! use sim_arm::prelude::*;
//! use sdm_service::engine::Mode;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let arm = ArmModel::pa10_6c();
//! let demo = TaskSpec::new(TaskId::C).generate(&arm)?;
//! let mut memory = InProcess::new(&MemorySpec::new(Mode::SumCode, 10.0))?;
//! eval::learn(&mut memory, &demo)?;
//! let start = demo.samples[0].joints_deg;
//! let report = eval::evaluate(&arm, &demo, start, &RunOptions::for_demo(&demo), |q| {
//!     eval::Backend::predict(&mut memory, q)
//! })?;
//! assert!(report.reached_end && report.errors == 0);
//! # Ok(())
//! # }
//! ```

use crate::arm::MAX_JOINTS;
use std::time::{Duration, Instant};

use sdm_service::engine::follow::{Answer, FollowOptions, follow_answers, nearest_index};
use sdm_service::engine::{
    ConfigError, DEFAULT_FIELDS, DEFAULT_JOINT_RANGE, FieldRange, JumpPolicy, Memory, MemoryConfig,
    Mode, PredictError, PredictOptions, Prediction, State, WriteError,
};
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, TASK_JOINTS};
use crate::perturb::{PerturbError, perturbed_start};
use crate::tracking::tracking;
pub use crate::tracking::{PathPoint, Tracking, nearest_on_path};
use crate::trajectory::{Sample, Trajectory};

// ---------------------------------------------------------------------------------------------
// Backends.

/// What one prediction answered, as any backend (in-process engine, IPC client) can report it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionInfo {
    /// The predicted next state; `None` when the memory had nothing to answer.
    pub state: Option<State>,
    /// True when the answer is the nearest location's datum because no location was within
    /// the radius.
    pub fell_back: bool,
    /// |NB|: locations within the radius.
    pub neighbours: u32,
    /// Distance to the closest location, in the mode's unit.
    pub nearest: Option<f64>,
    /// Distance to the second closest location.
    pub second_nearest: Option<f64>,
    /// Average distance to all locations (paper eq. 8).
    pub mean_distance: Option<f64>,
    /// Time the prediction took as seen by the caller (in-process: the engine call; over IPC:
    /// the round trip).
    pub predict_time: Duration,
    /// The memory flagged the answer as a jump (farther than its `max_step` from the query;
    /// clamped or not, per its setting). Always false from a backend that cannot say.
    pub jump: bool,
}

impl PredictionInfo {
    /// The information of an engine [`Prediction`], with the time the caller measured.
    pub fn from_prediction(p: &Prediction, predict_time: Duration) -> Self {
        Self {
            state: p.state,
            fell_back: p.fell_back,
            neighbours: p.diagnostics.neighbours,
            nearest: p.diagnostics.nearest,
            second_nearest: p.diagnostics.second_nearest,
            mean_distance: p.diagnostics.mean_distance,
            predict_time,
            jump: p.jump.is_some(),
        }
    }
}

/// A memory the arm streams its states into and asks for predictions.
pub trait Backend {
    /// What can go wrong talking to the memory.
    type Error: std::error::Error + Send + Sync + 'static;

    /// Streams one state; the memory pairs consecutive states of a sequence.
    fn observe(&mut self, state: &State) -> Result<(), Self::Error>;

    /// Ends a sequence, so that its next state starts a new pairing.
    fn end_sequence(&mut self, seq_id: u32) -> Result<(), Self::Error>;

    /// Predicts the next state from six joint angles. A backend of a k-fold memory keeps
    /// the last k − 1 queries since [`Backend::begin_run`] as the history the folds read
    /// (a closed loop's queries are its own earlier predictions).
    fn predict(&mut self, joints: &[f64; MAX_JOINTS]) -> Result<PredictionInfo, Self::Error>;

    /// A new closed-loop run begins: forget the history of earlier queries.
    fn begin_run(&mut self) {}
}

/// Which memory to create: mode, activation radius (in the mode's unit, see
/// [`Mode::distance_unit`]), RNG seed, folds, and the read and stream settings of DESIGN §8.
/// A setting left `None` is the engine's default; everything else is the engine's default
/// too (capacity 10000, α = 0.02, nearest-location fallback, the arm's quantisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemorySpec {
    /// Representation and distance.
    pub mode: Mode,
    /// Activation radius (`None`: derived from the data, the engine's default).
    pub radius: Option<f64>,
    /// Seed of the memory's random number generator.
    pub seed: u64,
    /// k, the number of folds (1: the paper's memory).
    pub folds: u32,
    /// κ of the read p = mean(d) + κ·(q − mean(a)) (0: the paper's read).
    pub read_gain: Option<f64>,
    /// Stream conditioning step, in [`Mode::step_unit`] (0: every sample is written).
    pub min_step: Option<f64>,
    /// Jump limit, in [`Mode::step_unit`]; `None` here and in the engine: derived from the
    /// data.
    pub max_step: Option<f64>,
    /// What a jump does.
    pub jump: Option<JumpPolicy>,
    /// Quantisation of every joint (`None`: the engine's default, ±185° at 0.1°).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_range: Option<FieldRange>,
    /// Quantisation of joint j, overriding `joint_range` where given: a URDF arm's limits
    /// ([`MemorySpec::for_arm`]).
    #[serde(default, skip_serializing_if = "no_joint_ranges")]
    pub per_joint: [Option<FieldRange>; MAX_JOINTS],
    /// Joints of every state (the arm's; [`TASK_JOINTS`] by default).
    #[serde(default = "task_joints")]
    pub joints: u32,
}

fn task_joints() -> u32 {
    TASK_JOINTS as u32
}

fn no_joint_ranges(ranges: &[Option<FieldRange>; MAX_JOINTS]) -> bool {
    ranges.iter().all(Option::is_none)
}

impl MemorySpec {
    /// A spec with this radius, seed 0, one fold and the engine's defaults for the rest.
    pub fn new(mode: Mode, radius: f64) -> Self {
        Self {
            radius: Some(radius),
            ..Self::defaults(mode)
        }
    }

    /// The engine's defaults: radius and conditioning step derived from the data (DESIGN
    /// §14), seed 0, one fold.
    pub fn defaults(mode: Mode) -> Self {
        Self {
            mode,
            radius: None,
            seed: 0,
            folds: 1,
            read_gain: None,
            min_step: None,
            max_step: None,
            jump: None,
            joint_range: None,
            per_joint: [None; MAX_JOINTS],
            joints: task_joints(),
        }
    }

    /// With the joint count of `arm` and its joint quantisation
    /// ([`ArmModel::memory_joint_ranges`]): a URDF arm's limits, joint by joint, each level
    /// left to the data ([`FieldRange::derived`]: provisionally 0.1°, or 0.1 mm on a
    /// prismatic joint, and finer on a small motion unless a setting counted in levels is
    /// given); unchanged for DH arms.
    pub fn for_arm(self, arm: &ArmModel) -> Self {
        let mut per_joint = [None; MAX_JOINTS];
        if let Some(ranges) = arm.memory_joint_ranges() {
            for (p, (lo, hi)) in per_joint.iter_mut().zip(ranges) {
                *p = Some(FieldRange::derived(lo, hi));
            }
        }
        Self {
            joints: arm.dof() as u32,
            joint_range: None,
            per_joint,
            ..self
        }
    }

    /// The quantisation of joint `j`: its own range, the common one or the engine's
    /// default.
    pub fn joint_field(&self, j: usize) -> FieldRange {
        self.per_joint
            .get(j)
            .copied()
            .flatten()
            .or(self.joint_range)
            .unwrap_or(DEFAULT_JOINT_RANGE)
    }

    /// The paper's memory, stated explicitly so that a change of the engine's defaults
    /// cannot change it: one fold, the paper's read (κ = 0), no stream conditioning, jumps
    /// only flagged. Table I and the demo use it, so that their figures stay comparable with
    /// the paper's.
    pub fn paper(mode: Mode, radius: f64) -> Self {
        Self {
            read_gain: Some(0.0),
            min_step: Some(0.0),
            jump: Some(JumpPolicy::Flag),
            ..Self::new(mode, radius)
        }
    }

    /// With `folds` folds.
    pub fn with_folds(self, folds: u32) -> Self {
        Self { folds, ..self }
    }

    /// With this RNG seed.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// The engine configuration of this spec.
    pub fn config(&self) -> Result<MemoryConfig, ConfigError> {
        let mut b = MemoryConfig::builder(self.mode)
            .seed(self.seed)
            .folds(self.folds)
            .joints(self.joints);
        if let Some(r) = self.radius {
            b = b.radius(r);
        }
        if let Some(k) = self.read_gain {
            b = b.read_gain(k);
        }
        if let Some(s) = self.min_step {
            b = b.min_step(s);
        }
        if self.max_step.is_some() {
            b = b.max_step(self.max_step);
        }
        if let Some(j) = self.jump {
            b = b.jump(j);
        }
        if self.joint_range.is_some() || !no_joint_ranges(&self.per_joint) {
            let mut fields = DEFAULT_FIELDS;
            for (j, f) in fields.iter_mut().take(MAX_JOINTS).enumerate() {
                *f = self.joint_field(j);
            }
            b = b.fields(fields);
        }
        b.build()
    }
}

/// Makes fresh memories, so that experiments over many memories (Table I) can run against
/// any backend.
pub trait BackendFactory {
    /// The memories made.
    type Backend: Backend;
    /// What can go wrong making one.
    type Error: std::error::Error + Send + Sync + 'static;

    /// A new, empty memory; `name` identifies it (a daemon-backed factory may use it as the
    /// memory's name).
    fn create(&mut self, name: &str, spec: &MemorySpec) -> Result<Self::Backend, Self::Error>;
}

/// The engine in this process.
#[derive(Debug, Clone)]
pub struct InProcess {
    memory: Memory,
    /// The queries of this run, newest first, at most `folds` of them.
    history: Vec<[f64; MAX_JOINTS]>,
}

/// Why the in-process engine refused something.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InProcessError {
    /// The configuration is invalid.
    #[error("invalid memory configuration")]
    Config(#[from] ConfigError),
    /// A streamed state was refused.
    #[error("the memory refused a state")]
    Write(#[from] WriteError),
    /// A prediction was refused.
    #[error("the memory refused a query")]
    Predict(#[from] PredictError),
}

impl InProcess {
    /// A new, empty in-process memory.
    pub fn new(spec: &MemorySpec) -> Result<Self, InProcessError> {
        Ok(Self {
            memory: Memory::new(spec.config()?)?,
            history: Vec::new(),
        })
    }

    /// The engine's memory.
    pub fn memory(&self) -> &Memory {
        &self.memory
    }
}

impl Backend for InProcess {
    type Error = InProcessError;

    fn observe(&mut self, state: &State) -> Result<(), Self::Error> {
        self.memory.observe(state)?;
        Ok(())
    }

    fn end_sequence(&mut self, seq_id: u32) -> Result<(), Self::Error> {
        self.memory.end_sequence(seq_id);
        Ok(())
    }

    fn predict(&mut self, joints: &[f64; MAX_JOINTS]) -> Result<PredictionInfo, Self::Error> {
        // At least the query before this one: a one-fold memory's read with a gain takes
        // the arm's heading from it.
        let depth = self.memory.config().folds.max(2) as usize;
        self.history.insert(0, *joints);
        self.history.truncate(depth);
        let started = Instant::now();
        let p = self
            .memory
            .predict_history(&self.history, PredictOptions::default())?;
        Ok(PredictionInfo::from_prediction(&p, started.elapsed()))
    }

    fn begin_run(&mut self) {
        self.history.clear();
    }
}

/// Makes [`InProcess`] memories.
#[derive(Debug, Clone, Copy, Default)]
pub struct InProcessFactory;

impl BackendFactory for InProcessFactory {
    type Backend = InProcess;
    type Error = InProcessError;

    fn create(&mut self, _name: &str, spec: &MemorySpec) -> Result<InProcess, InProcessError> {
        InProcess::new(spec)
    }
}

// ---------------------------------------------------------------------------------------------
// Learning.

/// A sample as the engine's state vector (paper eq. 4): joints in degrees, tool centre point
/// in metres, roll/pitch/yaw in degrees, `seq_id` and index.
pub fn sample_to_state(s: &Sample) -> State {
    let [x, y, z] = s.pose.xyz_m;
    let [roll, pitch, yaw] = s.pose.rpy_deg;
    State::new(s.seq_id, s.index, s.joints_deg, [x, y, z, roll, pitch, yaw])
}

/// All samples of a trajectory as engine states.
pub fn trajectory_states(t: &Trajectory) -> Vec<State> {
    t.samples.iter().map(sample_to_state).collect()
}

/// Streams a demonstration into a memory, then ends its sequence. Returns the number of
/// states streamed (the memory writes one transition fewer).
pub fn learn<B: Backend>(backend: &mut B, demo: &Trajectory) -> Result<usize, B::Error> {
    for s in &demo.samples {
        backend.observe(&sample_to_state(s))?;
    }
    backend.end_sequence(demo.seq_id)?;
    Ok(demo.samples.len())
}

// ---------------------------------------------------------------------------------------------
// Starting points.

/// Where a closed-loop run starts: sample `start_index` of the demonstration, moved by
/// `offset_deg` (Euclidean, degrees) in a direction drawn from `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The demonstrated sample the arm is put near.
    pub start_index: usize,
    /// Distance from that sample, degrees (0: exactly on it).
    pub offset_deg: f64,
    /// Seed of the offset's direction.
    pub seed: u64,
}

impl Placement {
    /// Exactly at the demonstration's first sample.
    pub const EXACT_START: Self = Self {
        start_index: 0,
        offset_deg: 0.0,
        seed: 0,
    };

    /// The joints of this placement on `demo`.
    pub fn joints(
        &self,
        arm: &ArmModel,
        demo: &Trajectory,
    ) -> Result<[f64; MAX_JOINTS], PerturbError> {
        perturbed_start(arm, demo, self.start_index, self.offset_deg, self.seed)
    }

    /// A short label, e.g. `k=0` or `k=24+3.5°#2`.
    pub fn label(&self) -> String {
        if self.offset_deg == 0.0 {
            format!("k={}", self.start_index)
        } else {
            format!("k={}+{}°#{}", self.start_index, self.offset_deg, self.seed)
        }
    }
}

/// The standard set of starting points of the acceptance tests and the demo: exactly at the
/// start, then offsets of 2, 3.5 and 5° at the start (k = 0) and midway (k = n/2), each with
/// its own direction.
pub fn standard_placements(demo_len: usize) -> Vec<Placement> {
    let mid = demo_len / 2;
    let mut out = vec![Placement::EXACT_START];
    let mut seed = 1;
    for k in [0, mid] {
        for offset_deg in [2.0, 3.5, 5.0] {
            out.push(Placement {
                start_index: k,
                offset_deg,
                seed,
            });
            seed += 1;
        }
    }
    out
}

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
    use crate::tasks::{TaskId, TaskSpec};

    #[test]
    fn placements_cover_start_and_midway() {
        let p = standard_placements(40);
        assert_eq!(p[0], Placement::EXACT_START);
        assert!(p.len() >= 6);
        assert!(
            p.iter()
                .filter(|x| x.start_index == 0 && x.offset_deg > 0.0)
                .count()
                >= 2
        );
        assert!(p.iter().filter(|x| x.start_index == 20).count() >= 2);
        assert!(
            p.iter()
                .filter(|x| x.offset_deg > 0.0)
                .all(|x| (2.0..=5.0).contains(&x.offset_deg))
        );
    }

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

    #[test]
    fn a_k_fold_backend_sends_its_queries_as_history() {
        let arm = ArmModel::pa10_6c();
        let demo = TaskSpec::new(TaskId::D).generate(&arm).unwrap();
        let q: Vec<[f64; MAX_JOINTS]> = demo.samples.iter().map(|s| s.joints_deg).collect();
        for folds in [1, 2, 3] {
            let spec = MemorySpec::new(Mode::Arithmetic, 10.0).with_folds(folds);
            let mut backend = InProcess::new(&spec).unwrap();
            learn(&mut backend, &demo).unwrap();
            let mut reference = backend.memory().clone();
            for k in 0..6 {
                let got = backend.predict(&q[k]).unwrap();
                // history[0] = the current query, then the earlier ones, at most k of them.
                let history: Vec<[f64; MAX_JOINTS]> =
                    (0..=k).rev().take(folds as usize).map(|i| q[i]).collect();
                let want = reference
                    .predict_history(&history, PredictOptions::default())
                    .unwrap();
                assert_eq!(got.state, want.state, "folds {folds}, step {k}");
            }
            // A new run forgets the history: its first prediction is a history of one.
            backend.begin_run();
            let got = backend.predict(&q[10]).unwrap();
            let want = reference
                .predict_history(&[q[10]], PredictOptions::default())
                .unwrap();
            assert_eq!(got.state, want.state, "folds {folds} after begin_run");
        }
    }

    #[test]
    fn one_fold_is_the_plain_prediction() {
        let arm = ArmModel::pa10_6c();
        let demo = TaskSpec::new(TaskId::A).generate(&arm).unwrap();
        let mut backend = InProcess::new(&MemorySpec::new(Mode::SumCode, 10.0)).unwrap();
        learn(&mut backend, &demo).unwrap();
        let mut plain = backend.memory().clone();
        for s in &demo.samples {
            let mut q = s.joints_deg;
            q[0] += 1.0;
            let a = backend.predict(&q).unwrap();
            let b = plain.predict(&q).unwrap();
            assert_eq!(a.state, b.state);
            assert_eq!(a.neighbours, b.diagnostics.neighbours);
        }
    }

    #[test]
    fn the_paper_spec_states_the_papers_read() {
        let c = MemorySpec::paper(Mode::Binary, 30.0)
            .with_folds(2)
            .config()
            .unwrap();
        assert_eq!((c.read_gain, c.min_step, c.folds), (0.0, 0.0, 2));
        assert_eq!(c.jump, JumpPolicy::Flag);
    }
}
