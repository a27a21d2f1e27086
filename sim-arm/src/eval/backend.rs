use std::time::{Duration, Instant};

use sdm_service::engine::{
    ConfigError, Memory, PredictError, PredictOptions, Prediction, State, WriteError,
};

use super::MemorySpec;
use crate::arm::MAX_JOINTS;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm::ArmModel;
    use crate::eval::learn;
    use crate::tasks::{TaskId, TaskSpec};
    use sdm_service::engine::Mode;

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
}
