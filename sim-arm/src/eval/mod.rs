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

mod backend;
mod learning;
mod placement;
mod run;
mod spec;

pub use crate::tracking::{PathPoint, Tracking, nearest_on_path};
pub use backend::{
    Backend, BackendFactory, InProcess, InProcessError, InProcessFactory, PredictionInfo,
};
pub use learning::{learn, sample_to_state, trajectory_states};
pub use placement::{Placement, standard_placements};
pub use run::{
    RunOptions, RunReport, TABLE1_PREDICTIONS, Table1Metrics, TraceStep, evaluate, learn_and_run,
    run_from,
};
pub use spec::MemorySpec;
