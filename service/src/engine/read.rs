//! Reading the memory: one fold's neighbourhood read with the read gain, the k-fold vote
//! over the recent path, and the jump guard (DESIGN §2, §8, §9).

use std::time::{Duration, Instant};

use super::config::{Fallback, JumpPolicy, MAX_FOLDS};
use super::memory::{
    Diagnostics, Jump, MeanDistance, Memory, PredictError, PredictOptions, Prediction, Query,
};
use super::state::{DATUM_FIELDS, JOINTS, State};
use super::store::Addresses;

impl Memory {
    /// Predicts the next state from six joint angles (paper eqs. 6–7): a history of one.
    pub fn predict_with(
        &mut self,
        joints: &[f64],
        options: PredictOptions,
    ) -> Result<Prediction, PredictError> {
        let joints: [f64; JOINTS] =
            joints
                .try_into()
                .map_err(|_| PredictError::WrongDimension {
                    expected: JOINTS,
                    got: joints.len(),
                })?;
        self.predict_history(&[joints], options)
    }

    /// Predicts the next state from the recent path: `history[0]` is the current joints,
    /// `history[j]` the state j steps back (steps of the kind the memory learnt: kept,
    /// conditioned samples — a closed loop feeds back its own predictions). Fold j reads at
    /// `history[j − 1]`; folds beyond the history are skipped, history beyond k is ignored.
    /// An empty history is refused ([`PredictError::WrongDimension`] with `got: 0`).
    ///
    /// The folds vote on the continuation (after Kanerva 1988, ch. 8, where a k-fold memory
    /// sums its folds' reads). Every fold stores the same datum for a transition — fold j
    /// at the state j − 1 steps before it — so the datum's (seq_id, index) names the
    /// transition in every fold. Fold j votes for every datum its neighbourhood (at its own
    /// history state) holds, with weight j × closeness, closeness = (r + 1 − d)/(r + 1) of
    /// the nearest member holding that datum: a longer context and a closer match count
    /// more. The data scoring at least 3/4 of the best win; the read is that of the lowest
    /// fold holding a winner, over its members holding one (combined as in one fold, κ at
    /// that fold's history state).
    ///
    /// On an unambiguous path all folds hold the same data and fold 1 reads as a one-fold
    /// memory would. At a crossing fold 1's neighbourhood holds the other branch too — or,
    /// with single-bit storage, its own locations overwritten by the other branch's writes
    /// — while fold 2's, one step back, holds only the branch the arm came along: fold 2's
    /// continuation wins. A fold whose neighbourhood is empty abstains. Only when every
    /// fold's neighbourhood is empty does fold 1's fallback apply. With one fold or a history
    /// of one the read is exactly the one-fold memory's. The diagnostics are fold 1's.
    ///
    /// An exact recurrence — the same states passed again with another continuation (task
    /// E's four identical strokes, then a different ending) — cannot be told apart by any
    /// context shorter than the repetition: every fold holds all repetitions' data near the
    /// same addresses and votes for all of them, so the read combines the repetitions'
    /// continuations (the same states while the strokes repeat) and, at the stroke's end,
    /// the ending's first step with the next strokes' starts: measured on task E with two
    /// folds, every mode traces the stroke faithfully but leaves for the ending a stroke or
    /// two early (sim-arm `tests/sequences.rs`). Counting repetitions needs a context as
    /// long as a stroke, which a history of joints a few steps back is not.
    pub fn predict_history(
        &mut self,
        history: &[[f64; JOINTS]],
        options: PredictOptions,
    ) -> Result<Prediction, PredictError> {
        let started = Instant::now();
        // An empty history lacks the current state's joints: the same refusal as a query
        // with no values.
        let Some(current) = history.first() else {
            return Err(PredictError::WrongDimension {
                expected: JOINTS,
                got: 0,
            });
        };
        let used = history.len().min(1 + self.folds.len());
        let mut queries = [Query::Real([0.0; JOINTS]); MAX_FOLDS as usize];
        queries[0] = self.query(current)?;
        for (j, h) in history.iter().enumerate().take(used).skip(1) {
            queries[j] = self.folds[j - 1].query(h)?;
        }
        let mut context = std::mem::take(&mut self.scratch.context);
        context.clear();
        for (fold, query) in self.folds.iter_mut().zip(&queries[1..used]) {
            let mut nb = Vec::new();
            fold.within(query, &mut nb);
            context.push(nb);
        }
        let fallback = options.fallback.unwrap_or(self.config.fallback);
        let (mut first, nb) = self.read_fold(&queries[0], options.mean_distance, fallback);
        if context.iter().any(|nb| !nb.is_empty()) {
            first.read = self.vote(&queries[..used], nb, &context);
            first.fell_back = false;
        } else {
            self.scratch.nb = nb;
        }
        self.scratch.context = context;
        let mut state = first
            .read
            .map(|r| State::from_values(r.carrier.0, r.carrier.1, &r.values));
        let jump = state
            .and_then(|s| self.guard(current, s))
            .map(|(jump, joints)| {
                match jump.action {
                    JumpPolicy::Flag => {}
                    JumpPolicy::Clamp => {
                        if let Some(s) = &mut state {
                            s.joints = joints;
                        }
                    }
                    JumpPolicy::Refuse => state = None,
                }
                jump
            });
        let mut diagnostics = first.diagnostics;
        diagnostics.engine_time = started.elapsed();
        Ok(Prediction {
            state,
            fell_back: first.fell_back,
            jump,
            diagnostics,
        })
    }

    /// The k-fold read (see [`Memory::predict_history`]): `nb` is fold 1's neighbourhood
    /// (before any fallback), `context[j − 2]` fold j's.
    fn vote(
        &mut self,
        queries: &[Query],
        mut nb: Vec<(u32, f64)>,
        context: &[Vec<(u32, f64)>],
    ) -> Option<Read1> {
        if self.scratch.fell_back_member {
            nb.clear();
        }
        // (datum tag, fold, closeness) for every member of every fold, folds numbered from
        // 1; closeness (r + 1 − d)/(r + 1) is 1 at the query and falls to 1/(r + 1) at the
        // radius.
        let r = self.config.radius;
        let mut tags: Vec<((u32, u32), usize, f64)> = Vec::new();
        for (j, members) in std::iter::once(&nb).chain(context).enumerate() {
            let store = if j == 0 {
                &self.store
            } else {
                &self.folds[j - 1].store
            };
            tags.extend(members.iter().map(|&(i, d)| {
                let tag = (store.seq[i as usize], store.index[i as usize]);
                (tag, j + 1, (r + 1.0 - d) / (r + 1.0))
            }));
        }
        tags.sort_unstable_by(|a, b| a.0.cmp(&b.0).then(a.1.cmp(&b.1)).then(b.2.total_cmp(&a.2)));
        // Score of each tag: Σ over the folds voting for it of j × its closest member's
        // closeness in fold j.
        let mut scores: Vec<((u32, u32), f64)> = Vec::new();
        let mut previous: Option<((u32, u32), usize)> = None;
        for &(tag, j, c) in &tags {
            if previous == Some((tag, j)) {
                continue;
            }
            previous = Some((tag, j));
            let vote = j as f64 * c;
            match scores.last_mut() {
                Some((t, score)) if *t == tag => *score += vote,
                _ => scores.push((tag, vote)),
            }
        }
        let best = scores
            .iter()
            .map(|&(_, s)| s)
            .fold(f64::NEG_INFINITY, f64::max);
        let winners: Vec<(u32, u32)> = scores
            .iter()
            .filter(|&&(_, s)| s >= WIN_FRACTION * best)
            .map(|&(t, _)| t)
            .collect();
        let fold = tags
            .iter()
            .filter(|(t, _, _)| winners.binary_search(t).is_ok())
            .map(|&(_, j, _)| j)
            .min()?;
        let (memory, members) = if fold == 1 {
            (&mut *self, nb)
        } else {
            (&mut self.folds[fold - 2], context[fold - 2].clone())
        };
        let store = &memory.store;
        let mut kept: Vec<(u32, f64)> = members
            .into_iter()
            .filter(|&(i, _)| {
                let tag = (store.seq[i as usize], store.index[i as usize]);
                winners.binary_search(&tag).is_ok()
            })
            .collect();
        if memory.config.read_gain != 0.0 {
            memory.nearest_per_sequence(&mut kept);
        }
        let read = memory.read_members(&queries[fold - 1], &kept);
        if fold == 1 {
            self.scratch.nb = kept;
        }
        read
    }

    /// Keeps of `members` only each sequence's member nearest to the query (ties: the
    /// lowest location), in location order: the sample where each demonstration is at the
    /// query's phase. The read with a gain (κ > 0) is taken over these (see
    /// [`MemoryConfig::read_gain`]).
    ///
    /// [`MemoryConfig::read_gain`]: super::config::MemoryConfig::read_gain
    fn nearest_per_sequence(&self, members: &mut Vec<(u32, f64)>) {
        if members.len() < 2 {
            return;
        }
        let seq = &self.store.seq;
        members.sort_unstable_by(|a, b| {
            seq[a.0 as usize]
                .cmp(&seq[b.0 as usize])
                .then(a.1.total_cmp(&b.1))
                .then(a.0.cmp(&b.0))
        });
        members.dedup_by(|later, kept| seq[later.0 as usize] == seq[kept.0 as usize]);
        members.sort_unstable_by_key(|m| m.0);
    }

    /// The combined datum of `members` (a neighbourhood, or the nearest location), with the
    /// read gain applied at `query`, carried by the nearest member (ties: the lowest).
    fn read_members(&mut self, query: &Query, members: &[(u32, f64)]) -> Option<Read1> {
        let carrier = members
            .iter()
            .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))?
            .0 as usize;
        let mut values = self.combine(members);
        if self.config.read_gain != 0.0 {
            self.apply_gain(query, members, &mut values);
        }
        Some(Read1 {
            carrier: (self.store.seq[carrier], self.store.index[carrier]),
            values,
        })
    }

    /// The jump a predicted state makes from `current`, if it is one, with the joints moved
    /// back along the step to the limit.
    fn guard(&self, current: &[f64; JOINTS], state: State) -> Option<(Jump, [f64; JOINTS])> {
        let limit = self.max_step_limit()?;
        let step = self.step_distance(current, &state.joints);
        if step <= limit {
            return None;
        }
        let scale = limit / step;
        let joints = std::array::from_fn(|f| current[f] + (state.joints[f] - current[f]) * scale);
        Some((
            Jump {
                step,
                limit,
                action: self.config.jump,
            },
            joints,
        ))
    }

    /// Fold 1's read at `query`: the combined datum of its neighbourhood or, with the
    /// fallback, of the nearest location, with the read gain applied. Also returns the
    /// members read (`scratch.fell_back_member` says whether that is the fallback).
    fn read_fold(
        &mut self,
        query: &Query,
        mean_distance: MeanDistance,
        fallback: Fallback,
    ) -> (FoldRead, Vec<(u32, f64)>) {
        let mean_distance = match mean_distance {
            MeanDistance::Auto => self.mean_distance_by_default(),
            MeanDistance::Always => true,
            MeanDistance::Skip => false,
        };
        let mut nb = std::mem::take(&mut self.scratch.nb);
        let scan = self.neighbourhood(query, &mut nb, mean_distance);
        let mut fell_back = false;
        let mut carrier = scan.best_in_nb;
        if nb.is_empty()
            && let (Fallback::Nearest, Some((i, d))) = (fallback, scan.nearest)
        {
            nb.push((i, d));
            carrier = Some(i);
            fell_back = true;
        }
        self.scratch.fell_back_member = fell_back;
        let read = carrier.map(|c| {
            let mut values;
            if self.config.read_gain != 0.0 {
                // |NB| and the k-fold vote see the whole neighbourhood; the read with a gain
                // one member per sequence.
                let mut members = nb.clone();
                self.nearest_per_sequence(&mut members);
                values = self.combine(&members);
                self.apply_gain(query, &members, &mut values);
            } else {
                values = self.combine(&nb);
            }
            let c = c as usize;
            Read1 {
                carrier: (self.store.seq[c], self.store.index[c]),
                values,
            }
        });
        let n = self.store.len();
        let neighbours = if fell_back { 0 } else { nb.len() as u32 };
        let read = FoldRead {
            read,
            fell_back,
            diagnostics: Diagnostics {
                neighbours,
                locations: n as u32,
                nearest: scan.nearest.map(|(_, d)| d),
                second_nearest: scan.second,
                mean_distance: (mean_distance && n > 0).then(|| scan.sum / n as f64),
                engine_time: Duration::ZERO,
            },
        };
        (read, nb)
    }

    /// Adds κ·(q − mean(a)) to the read joints: in degrees in arithmetic mode, in
    /// quantisation levels otherwise (the query's level and the mean level of the
    /// neighbourhood's addresses; the read value is taken back to its level, shifted and
    /// decoded). The result is kept inside each joint's range, so that it is a valid query.
    fn apply_gain(&self, query: &Query, nb: &[(u32, f64)], values: &mut [f64; DATUM_FIELDS]) {
        let kappa = self.config.read_gain;
        let n = nb.len() as f64;
        match (query, &self.store.addr) {
            (Query::Real(q), Addresses::Real(cols)) => {
                for f in 0..JOINTS {
                    let mean: f64 = nb.iter().map(|&(i, _)| cols[f][i as usize]).sum::<f64>() / n;
                    let r = &self.codec.fields[f];
                    values[f] = (values[f] + kappa * (q[f] - mean)).clamp(r.min, r.max);
                }
            }
            (Query::Levels(q, _), Addresses::Levels(cols)) => {
                for f in 0..JOINTS {
                    let mean: f64 = nb
                        .iter()
                        .map(|&(i, _)| f64::from(cols[f][i as usize]))
                        .sum::<f64>()
                        / n;
                    let r = &self.codec.fields[f];
                    let level = (values[f] - r.min) / r.resolution - 0.5;
                    let top = f64::from(self.codec.levels[f] - 1);
                    let shifted = (level + kappa * (f64::from(q[f]) - mean)).clamp(0.0, top);
                    values[f] = self.codec.value(f, shifted);
                }
            }
            // A query is always built in the representation of the memory's mode.
            _ => {}
        }
    }
}

/// A continuation is read in a k-fold read when its score is at least this fraction of the
/// best (see [`Memory::predict_history`]).
const WIN_FRACTION: f64 = 0.75;

/// What one fold read.
#[derive(Debug, Clone, Copy)]
struct Read1 {
    /// (seq_id, index) carried by the nearest contributing location.
    carrier: (u32, u32),
    values: [f64; DATUM_FIELDS],
}

/// One fold's read with its diagnostics.
#[derive(Debug, Clone, Copy)]
struct FoldRead {
    read: Option<Read1>,
    fell_back: bool,
    diagnostics: Diagnostics,
}
