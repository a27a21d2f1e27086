//! Reads on more than one core: the predictions of one round computed by several threads.
//!
//! A memory's thread takes every waiting request of a round and answers them in order
//! (`Hosted::serve`). Writes change the memory and must stay in that order; predictions do
//! not change it (`Memory::predict_history_in` reads through `&Memory`). So a run of
//! predictions with no write between them reads one state of the memory — the state that
//! every write answered before them produced — and may be computed at once by several threads
//! and answered in order afterwards: each answer is exactly the one the memory's thread alone
//! would have sent, and no read ever sees half a write.
//!
//! Splitting costs a wake-up of another thread and, when the memory's thread is done first,
//! one of its own (tens of microseconds each on a VM), so a run is split only when its work,
//! estimated from the memory's recent engine time per prediction, is well above that (the
//! daemon's `read_split_us`, default [`DEFAULT_SPLIT_US`]). A lone controller's request is
//! never split: its round holds one prediction.

use sdm_proto::prelude::*;
use std::cell::RefCell;

use super::convert::{history_from_wire, predict_refusal, prediction_to_wire};
use crate::engine::{Fallback, MeanDistance, Memory, PredictOptions, Scratch};

/// A run of predictions is split over the threads when its estimated work is at least this
/// many microseconds, unless the daemon is told otherwise (`read_split_us`): at 40 µs,
/// splits of runs of cheap predictions (3 µs each, 16 at a time) made the daemon about 10 %
/// slower on a 2-vCPU VM (BENCHMARKS.md, "Many clients on one memory").
pub(crate) const DEFAULT_SPLIT_US: u64 = 100;

/// The weight of the newest prediction in the running mean of the engine time.
const EWMA_WEIGHT: f64 = 1.0 / 16.0;

thread_local! {
    /// Each reading thread's buffers, kept across rounds so that reads do not allocate.
    static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
}

/// The threads that compute predictions in parallel, shared by every memory of the daemon.
#[derive(Debug)]
pub(crate) struct ReadPool {
    /// `threads − 1` workers: the memory's own thread computes a share too.
    pool: rayon::ThreadPool,
    threads: usize,
    /// The least estimated work of a run that is split, µs.
    split_us: f64,
}

/// Why the read threads could not be started.
#[derive(Debug, thiserror::Error)]
#[error("starting {threads} read threads failed")]
pub struct ReadPoolError {
    /// How many were asked for.
    threads: usize,
    /// The cause.
    #[source]
    source: rayon::ThreadPoolBuildError,
}

impl ReadPool {
    /// Starts `threads − 1` workers; `None` for one thread (the memory's own alone).
    pub(crate) fn start(threads: usize, split_us: u64) -> Result<Option<Self>, ReadPoolError> {
        if threads <= 1 {
            return Ok(None);
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads - 1)
            .thread_name(|i| format!("sdm-read:{i}"))
            .build()
            .map_err(|source| ReadPoolError { threads, source })?;
        Ok(Some(Self {
            pool,
            threads,
            split_us: split_us as f64,
        }))
    }

    /// Whether a run of `n` predictions that cost `cost` each is worth splitting.
    pub(crate) fn worth_splitting(&self, n: usize, cost: Cost) -> bool {
        n >= 2 && cost.mean_us * n as f64 >= self.split_us
    }

    /// The number of threads that compute a split run, the memory's own included.
    pub(crate) fn threads(&self) -> usize {
        self.threads
    }

    /// The answers to `requests` (predictions, validated or not), in their order, computed
    /// in `self.threads()` shares: the first on the calling thread, the others on the pool.
    pub(crate) fn predict_all(
        &self,
        memory: &Memory,
        requests: &[&Request],
    ) -> Vec<Result<WirePrediction, Refusal>> {
        let mut answers: Vec<Option<Result<WirePrediction, Refusal>>> = vec![None; requests.len()];
        let share = requests.len().div_ceil(self.threads);
        self.pool.in_place_scope(|scope| {
            let mut parts = requests.chunks(share).zip(answers.chunks_mut(share));
            let first = parts.next();
            for (asked, out) in parts {
                scope.spawn(move |_| answer_into(memory, asked, out));
            }
            if let Some((asked, out)) = first {
                answer_into(memory, asked, out);
            }
        });
        answers
            .into_iter()
            .map(|a| {
                // Every share fills its slots; this is unreachable.
                a.unwrap_or_else(|| {
                    Err(Refusal {
                        code: ErrorCode::Internal,
                        message: "a read thread computed no answer".into(),
                    })
                })
            })
            .collect()
    }
}

fn answer_into(
    memory: &Memory,
    asked: &[&Request],
    out: &mut [Option<Result<WirePrediction, Refusal>>],
) {
    SCRATCH.with(|scratch| {
        let mut scratch = scratch.borrow_mut();
        for (request, slot) in asked.iter().zip(out) {
            *slot = Some(predict_on(memory, request, &mut scratch));
        }
    });
}

/// One prediction request answered from `memory` with `scratch`: what the memory's thread
/// computes for `Op::Predict`, on whichever thread.
pub(crate) fn predict_on(
    memory: &Memory,
    request: &Request,
    scratch: &mut Scratch,
) -> Result<WirePrediction, Refusal> {
    let history = history_from_wire(request, memory.joint_count())?;
    let options = PredictOptions {
        // validate_envelope has refused both bits together.
        mean_distance: if request.flags & REQUEST_FLAG_SKIP_MEAN_DISTANCE != 0 {
            MeanDistance::Skip
        } else if request.flags & REQUEST_FLAG_MEAN_DISTANCE != 0 {
            MeanDistance::Always
        } else {
            MeanDistance::Auto
        },
        fallback: (request.flags & REQUEST_FLAG_NO_FALLBACK != 0).then_some(Fallback::None),
    };
    let p = memory
        .predict_history_in(&history, options, scratch)
        .map_err(|e| predict_refusal(&e))?;
    // The engine measures the step only against a jump limit; the wire reports it for every
    // prediction, so that a client sees how far each one moves before a limit exists.
    let step = match (&p.jump, &p.state) {
        (Some(jump), _) => Some(jump.step),
        (None, Some(s)) => Some(memory.step_distance(&history[0], &s.joints)),
        (None, None) => None,
    };
    Ok(prediction_to_wire(
        &p,
        memory.joint_count(),
        memory.max_step_limit(),
        step,
    ))
}

/// The running mean of one memory's engine time per prediction, which decides whether a
/// run is worth splitting.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Cost {
    mean_us: f64,
}

impl Cost {
    /// Folds in one prediction's engine time.
    pub(crate) fn record(&mut self, engine_time_ns: u64) {
        let us = engine_time_ns as f64 / 1e3;
        self.mean_us = if self.mean_us == 0.0 {
            us
        } else {
            self.mean_us + EWMA_WEIGHT * (us - self.mean_us)
        };
    }
}

// A read pool shares the memory between threads by reference.
const _: fn() = || {
    fn shared<T: Sync>() {}
    shared::<Memory>();
};
