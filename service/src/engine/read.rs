//! Reading the memory: one fold's neighbourhood read with the read gain, the k-fold vote
//! over the recent path, and the jump guard (DESIGN §2, §8, §9).

use std::time::{Duration, Instant};

use super::config::{Fallback, JumpPolicy, MAX_FOLDS};
use super::heading::heading;
use super::memory::{
    Diagnostics, Jump, MeanDistance, Memory, PredictError, PredictOptions, Prediction, Query,
    Scratch,
};
use super::modes::{Buffers, Ctx, Representation as _, dispatch};
use super::scale::BINARY_LOCAL_REACH_STEPS;
use super::state::{DATUM_FIELDS, MAX_JOINTS, State};
use super::store::Addresses;
use super::stream::JUMP_QUANTILE;

impl Memory {
    /// Predicts the next state from the memory's joint angles (paper eqs. 6–7): a history
    /// of one. `joints` holds [`Memory::joint_count`] values (or all the slots of a
    /// [`State`], zero past the count).
    pub fn predict_with(
        &mut self,
        joints: &[f64],
        options: PredictOptions,
    ) -> Result<Prediction, PredictError> {
        let joints = self.query_slots(joints)?;
        self.predict_history(&[joints], options)
    }

    /// Predicts the next state from the recent path: `history[0]` is the current joints,
    /// `history[j]` the state j steps back (steps of the kind the memory learnt: kept,
    /// conditioned samples — a closed loop feeds back its own predictions). Fold j reads at
    /// `history[j − 1]`; folds beyond the history are skipped, history beyond k is ignored.
    /// An empty history is refused ([`PredictError::WrongDimension`] with `got: 0`).
    ///
    /// With a history of two or more, in a memory of any fold count, the read with a gain
    /// also takes the arm's heading from `history[1] → history[0]` and leaves out the members
    /// whose stored step turns back against it (by more than 120°): at a cusp the other
    /// stroke lies beside the arm, and averaging it in turns the arm early.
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
        history: &[[f64; MAX_JOINTS]],
        options: PredictOptions,
    ) -> Result<Prediction, PredictError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let p = self.predict_history_in(history, options, &mut scratch);
        self.scratch = scratch;
        p
    }

    /// [`Memory::predict_history`] with the caller's buffers: the read changes nothing in
    /// the memory, so several threads may read one memory at once, each with its own
    /// [`Scratch`]. The answer is the same bit for bit.
    pub fn predict_history_in(
        &self,
        history: &[[f64; MAX_JOINTS]],
        options: PredictOptions,
        scratch: &mut Scratch,
    ) -> Result<Prediction, PredictError> {
        let started = Instant::now();
        // An empty history lacks the current state's joints: the same refusal as a query
        // with no values.
        let Some(current) = history.first() else {
            return Err(PredictError::WrongDimension {
                expected: self.joint_count(),
                got: 0,
            });
        };
        if let Some(h) = history
            .iter()
            .find(|h| super::state::used(h) > self.joint_count())
        {
            return Err(PredictError::WrongDimension {
                expected: self.joint_count(),
                got: super::state::used(h),
            });
        }
        let used = history.len().min(1 + self.folds.len());
        let mut queries = [Query::Real([0.0; MAX_JOINTS]); MAX_FOLDS as usize];
        queries[0] = self.query(current)?;
        for (j, h) in history.iter().enumerate().take(used).skip(1) {
            queries[j] = self.folds[j - 1].query(h)?;
        }
        let mut context = std::mem::take(&mut scratch.context);
        context.clear();
        let reach = self.vote_reach();
        for (fold, query) in self.folds.iter().zip(&queries[1..used]) {
            let mut nb = Vec::new();
            // Empty where none lies within reach: the fold does not vote.
            match reach {
                Some(reach) => _ = fold.within_reach(query, reach, &mut nb),
                None => fold.within(query, &mut nb),
            }
            context.push(nb);
        }
        let fallback = options.fallback.unwrap_or(self.config.fallback);
        let heading = history
            .get(1)
            .and_then(|previous| heading(previous, current, &self.heading_joints()));
        let (mut first, nb) = self.read_fold(
            &queries[0],
            current,
            options.mean_distance,
            fallback,
            heading.as_ref(),
            scratch,
        );
        if context.iter().any(|nb| !nb.is_empty()) {
            first.read = self.vote(
                &queries[..used],
                &history[..used],
                nb,
                &context,
                reach,
                scratch,
            );
            first.fell_back = false;
            first.gain_read = false;
        } else {
            scratch.nb = nb;
        }
        scratch.context = context;
        let mut state = first
            .read
            .map(|r| State::from_values(r.carrier.0, r.carrier.1, &r.values));
        let jump = state
            .and_then(|s| self.guard(current, s))
            .and_then(|(jump, joints)| {
                // The takes' own step from where they are is within the limit: the rest is
                // the read's pull from the arm towards them (κ·(q − mean(a)) keeps only κ of
                // the offset), which a start far from every take makes long. That is no jump:
                // the pull is capped at the limit and the arm approaches the takes at it.
                let held = first
                    .gain_read
                    .then(|| self.held_step_of(&scratch.gain_members))
                    .flatten();
                if held.is_some_and(|h| h <= jump.limit) {
                    if let Some(s) = &mut state {
                        s.joints = joints;
                    }
                    return None;
                }
                Some((jump, joints))
            })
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
    /// (before any fallback), `context[j − 2]` fold j's; with `reach` ([`Memory::vote_reach`])
    /// each fold's members within it along the joints, fold 1's taken here.
    fn vote(
        &self,
        queries: &[Query],
        history: &[[f64; MAX_JOINTS]],
        mut nb: Vec<(u32, f64)>,
        context: &[Vec<(u32, f64)>],
        reach: Option<f64>,
        scratch: &mut Scratch,
    ) -> Option<Read1> {
        if let Some(reach) = reach {
            // Fold 1's members as the read with a gain takes them, along the joints (the
            // ball, which does not follow them, is |NB|'s).
            self.within_reach(&queries[0], reach, &mut nb);
        } else if scratch.fell_back_member {
            nb.clear();
        }
        // (datum tag, fold, closeness) for every member of every fold, folds numbered from
        // 1; closeness (r + 1 − d)/(r + 1) is 1 at the query and falls to 1/(r + 1) at the
        // radius — along the joints, at the reach, where the members are taken from there.
        let mut tags: Vec<((u32, u32), usize, f64)> = Vec::new();
        for (j, members) in std::iter::once(&nb).chain(context).enumerate() {
            let memory = if j == 0 { self } else { &self.folds[j - 1] };
            let store = &memory.store;
            tags.extend(members.iter().map(|&m| {
                let (r, d) = match reach {
                    Some(reach) => (reach, memory.phase_distance(&queries[j], m)),
                    None => (self.config.radius, m.1),
                };
                let i = m.0 as usize;
                (
                    (store.seq[i], store.index[i]),
                    j + 1,
                    (r + 1.0 - d) / (r + 1.0),
                )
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
        let screen = self.screen(fold);
        let (memory, members) = if fold == 1 {
            (self, nb)
        } else {
            (&self.folds[fold - 2], context[fold - 2].clone())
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
            if let Some(s) = screen {
                memory.retain_screened(&queries[fold - 1], &mut kept, s);
            }
            memory.nearest_per_sequence(&queries[fold - 1], &mut kept);
        }
        let read = memory.read_members(&queries[fold - 1], &history[fold - 1], &kept, scratch);
        if fold == 1 {
            scratch.nb = kept;
        }
        read
    }

    /// Keeps of `members` only each sequence's member nearest to the query along the joints
    /// (the mode's phase distance — binary: L1 of the levels; ties: the lowest location),
    /// in location order: the sample where each demonstration is at the query's phase. The
    /// read with a gain (κ > 0) is taken over these (see [`MemoryConfig::read_gain`]).
    ///
    /// [`MemoryConfig::read_gain`]: super::config::MemoryConfig::read_gain
    pub(super) fn nearest_per_sequence(&self, query: &Query, members: &mut Vec<(u32, f64)>) {
        if members.len() < 2 {
            return;
        }
        let seq = &self.store.seq;
        let mut keyed: Vec<(u32, f64, (u32, f64))> = members
            .iter()
            .map(|&m| (seq[m.0 as usize], self.phase_distance(query, m), m))
            .collect();
        keyed.sort_unstable_by(|a, b| {
            a.0.cmp(&b.0)
                .then(a.1.total_cmp(&b.1))
                .then(a.2.0.cmp(&b.2.0))
        });
        keyed.dedup_by(|later, kept| later.0 == kept.0);
        members.clear();
        members.extend(keyed.iter().map(|k| k.2));
        members.sort_unstable_by_key(|m| m.0);
    }

    /// The mean over `members` of the step each holds ([`held_motion`]), in the step metric
    /// of [`Mode::step_unit`]: how far the takes go on from where they are. `None` when
    /// there are no members or one's step is unknown.
    ///
    /// [`held_motion`]: super::modes::Representation::held_motion
    /// [`Mode::step_unit`]: super::config::Mode::step_unit
    fn held_step_of(&self, members: &[(u32, f64)]) -> Option<f64> {
        let mut sum = [0.0; MAX_JOINTS];
        for m in members {
            let d = dispatch!(&self.mode, r => r.held_motion(self.ctx(), m.0 as usize))?;
            for (s, v) in sum.iter_mut().zip(d) {
                *s += v;
            }
        }
        let n = members.len() as f64;
        let mean: [f64; MAX_JOINTS] = sum.map(|v| v / n);
        // The step metric of joint vectors: from a state to that state moved by the mean.
        let from = self.location_address(members.first()?.0 as usize)?;
        let to: [f64; MAX_JOINTS] = std::array::from_fn(|j| from[j] + mean[j]);
        Some(self.step_distance(&from, &to))
    }

    /// The phase distance of member `m` = (location, distance) from the query.
    pub(super) fn phase_distance(&self, query: &Query, m: (u32, f64)) -> f64 {
        dispatch!(&self.mode, r => r.phase_distance(self.ctx(), query, m.0 as usize, m.1))
    }

    /// What a member of fold `fold` (1: this memory) must satisfy to be read with a gain,
    /// where the mode's writes can leave foreign data (binary, [`held_step`]); `None`:
    /// nothing to screen.
    ///
    /// It must be intact: fold j's address lies j − 1 transitions before the state fold 1
    /// is addressed by, so its datum lies j transitions on, each at most the 99th
    /// percentile of the transitions written; a location holding a longer step was
    /// overwritten by a write elsewhere on the path, and its datum is not the continuation
    /// at its address. And it must lie within the jump limit of the query along the joints:
    /// one farther (near in bits only) is not where any take is at the query's phase, and
    /// reading it would be a jump.
    ///
    /// [`held_step`]: super::modes::Representation::held_step
    fn screen(&self, fold: usize) -> Option<Screen> {
        let screens = dispatch!(&self.mode, r => r.screens_foreign_data());
        if !screens {
            return None;
        }
        let p99 = self.steps.quantile(JUMP_QUANTILE)?;
        let jump = self.max_step_limit().unwrap_or(f64::INFINITY);
        let (held, reach) = if self.config.writes_locally() {
            // Every location holds its own take's step onward: none is foreign, and a
            // bound on the held step would only drop the take's longest step (task B at
            // 1000 Hz, followed alone, then left its path by 0.52° and stalled short of
            // its end). The reach is also where the read takes its members from
            // (`reads_along_joints`): a Hamming ball does not follow the joints.
            (
                f64::INFINITY,
                jump.min(BINARY_LOCAL_REACH_STEPS * self.config.min_step),
            )
        } else {
            (p99 * fold as f64, jump)
        };
        Some(Screen { held, reach })
    }

    /// Whether location `i` holds a step of at most `limit` (see [`Memory::screen`]).
    fn is_intact(&self, i: u32, limit: f64) -> bool {
        dispatch!(&self.mode, r => r.held_step(self.ctx(), i as usize)) <= limit
    }

    /// Whether the read with a gain takes its members along the joints (binary writing
    /// locally, [`Representation::reads_along_joints`]).
    ///
    /// [`Representation::reads_along_joints`]: super::modes::Representation::reads_along_joints
    fn reads_along_joints(&self) -> bool {
        let local = self.config.writes_locally();
        dispatch!(&self.mode, r => r.reads_along_joints(local))
    }

    /// How far along the joints the read with a gain takes its members: binary writing
    /// locally its reach ([`Memory::screen`]), arithmetic and sum-code their radius;
    /// `None` for binary given a radius, a Hamming radius being no distance along the joints.
    pub(super) fn reach_along_joints(&self) -> Option<f64> {
        if self.reads_along_joints() {
            self.screen(1).map(|s| s.reach)
        } else if dispatch!(&self.mode, r => r.screens_foreign_data()) {
            None
        } else {
            Some(self.config.radius)
        }
    }

    /// The reach along the joints within which every fold's members are taken in the
    /// k-fold read, where the read with a gain takes them along the joints
    /// ([`Memory::reads_along_joints`]); `None`: from each fold's ball. The folds hold no
    /// conditioning step of their own (`fold_config`): the memory's reach is theirs, in the
    /// same levels. Not asked of a one-fold memory, which has no vote.
    fn vote_reach(&self) -> Option<f64> {
        if self.folds.is_empty() || self.config.read_gain == 0.0 || !self.reads_along_joints() {
            return None;
        }
        self.reach_along_joints()
    }

    /// Fills `members` with the locations within `reach` of the query along the joints;
    /// returns whether there is any.
    pub(super) fn within_reach(
        &self,
        query: &Query,
        reach: f64,
        members: &mut Vec<(u32, f64)>,
    ) -> bool {
        dispatch!(&self.mode, r => r.within_reach(self.ctx(), query, reach, self.exhaustive, members))
            && !members.is_empty()
    }

    /// Keeps of `members` those that pass the screen, unless none does: then all (the read
    /// is over what was activated). Returns whether any passes.
    fn retain_screened(&self, query: &Query, members: &mut Vec<(u32, f64)>, s: Screen) -> bool {
        let pass = |m: &(u32, f64)| {
            self.is_intact(m.0, s.held) && self.phase_distance(query, *m) <= s.reach
        };
        if !members.iter().any(pass) {
            return false;
        }
        members.retain(pass);
        true
    }

    /// The intact location nearest to the query by phase distance (ties: the lowest), with
    /// its distance in the mode's metric: from the mode's index, or one pass over every
    /// location in an exhaustive memory (the oracle).
    fn nearest_intact(&self, query: &Query, limit: f64) -> Option<(u32, f64)> {
        dispatch!(&self.mode, r => r.nearest_intact(self.ctx(), query, limit, self.exhaustive))
    }

    /// The combined datum of `members` (a neighbourhood, or the nearest location), with the
    /// read gain applied at `query`, carried by the nearest member (ties: the lowest).
    fn read_members(
        &self,
        query: &Query,
        joints: &[f64; MAX_JOINTS],
        members: &[(u32, f64)],
        scratch: &mut Scratch,
    ) -> Option<Read1> {
        // The paper's read is carried by the member nearest in the mode's distance; the read
        // with a gain by the one nearest along the joints, which it is taken from.
        let gain = self.config.read_gain != 0.0;
        let carrier = members
            .iter()
            .map(|&m| {
                (
                    if gain {
                        self.phase_distance(query, m)
                    } else {
                        m.1
                    },
                    m.0,
                )
            })
            .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)))?
            .1 as usize;
        let mut values;
        if gain {
            values = self.combine_gain(members, scratch);
            self.apply_gain(query, joints, members, &mut values);
        } else {
            values = self.combine(members, scratch);
        }
        Some(Read1 {
            carrier: (self.store.seq[carrier], self.store.index[carrier]),
            values,
        })
    }

    /// The jump a predicted state makes from `current`, if it is one, with the joints moved
    /// back along the step to the limit.
    fn guard(
        &self,
        current: &[f64; MAX_JOINTS],
        state: State,
    ) -> Option<(Jump, [f64; MAX_JOINTS])> {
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
        &self,
        query: &Query,
        joints: &[f64; MAX_JOINTS],
        mean_distance: MeanDistance,
        fallback: Fallback,
        heading: Option<&[f64; MAX_JOINTS]>,
        scratch: &mut Scratch,
    ) -> (FoldRead, Vec<(u32, f64)>) {
        let mean_distance = match mean_distance {
            MeanDistance::Auto => self.mean_distance_by_default(),
            MeanDistance::Always => true,
            MeanDistance::Skip => false,
        };
        let mut nb = std::mem::take(&mut scratch.nb);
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
        scratch.fell_back_member = fell_back;
        let neighbours = if fell_back { 0 } else { nb.len() as u32 };
        let mut gain_read = false;
        let read = if self.config.read_gain != 0.0 {
            // |NB| and the k-fold vote see the whole neighbourhood; the read with a gain
            // one member per sequence, of those that pass the screen. When none does, the
            // fallback answers from the nearest intact location.
            let mut members = nb.clone();
            if let Some(s) = self.screen(1) {
                let passed = if self.reads_along_joints() {
                    // The members are what lies within reach, whatever the ball holds;
                    // with none there, as below when none passes the screen.
                    let found = self.within_reach(query, s.reach, &mut members);
                    if found {
                        fell_back = false;
                    } else {
                        members.clone_from(&nb);
                    }
                    found
                } else {
                    !fell_back && self.retain_screened(query, &mut members, s)
                };
                if !passed
                    && fallback == Fallback::Nearest
                    && let Some(m) = self.nearest_intact(query, s.held)
                {
                    members.clear();
                    members.push(m);
                    fell_back = true;
                }
            }
            self.nearest_per_sequence(query, &mut members);
            if let Some(h) = heading {
                self.screen_heading(query, joints, h, &mut members);
            }
            let read = self.read_members(query, joints, &members, scratch);
            // Kept for the jump guard, which asks the members' own step only on a jump.
            scratch.gain_members = members;
            gain_read = true;
            read
        } else {
            carrier.map(|c| {
                let c = c as usize;
                Read1 {
                    carrier: (self.store.seq[c], self.store.index[c]),
                    values: self.combine(&nb, scratch),
                }
            })
        };
        let n = self.store.len();
        let read = FoldRead {
            read,
            fell_back,
            gain_read,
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
    /// quantisation levels otherwise (the query's fractional level and the mean level of
    /// the neighbourhood's addresses; the read value is taken back to its level, shifted and
    /// decoded). The result is kept inside each joint's range, so that it is a valid query.
    ///
    /// The query's level is taken from its joints unrounded, `(q − min)/resolution − 0.5`
    /// (an address is the floor of its sample's level, so this is the address a sample at
    /// `q` has on average): with the rounded level the loop's rest point lay up to
    /// κ/(1 − κ) = 4 rounding errors, two levels per joint, from the takes' goal, and
    /// sum-code came to rest 0.2–0.3° short of it (issue-22 grid: 2.62 → 2.47 % of the
    /// extent). Sum-code, and binary writing locally: with the paper's write binary's
    /// natural-binary ball overwrites locations far along the joints, and there the
    /// unrounded rest point moved the arm across code boundaries (task E in one memory with
    /// A–D, two folds, left its path by 9.7°; `sim-arm/tests/sequences.rs` bounds it at
    /// 5°), though the grid improved (2.73 → 2.51 %, goals 432 → 480).
    fn apply_gain(
        &self,
        query: &Query,
        joints: &[f64; MAX_JOINTS],
        nb: &[(u32, f64)],
        values: &mut [f64; DATUM_FIELDS],
    ) {
        let kappa = self.config.read_gain;
        let n = nb.len() as f64;
        match (query, &self.store.addr) {
            (Query::Real(q), Addresses::Real(cols)) => {
                for f in 0..self.codec.joints {
                    let mean: f64 = nb.iter().map(|&(i, _)| cols[f][i as usize]).sum::<f64>() / n;
                    let r = &self.codec.fields[f];
                    values[f] = (values[f] + kappa * (q[f] - mean)).clamp(r.min, r.max);
                }
            }
            (Query::Levels(q, _), Addresses::Levels(cols)) => {
                // Binary's Hamming distance does not follow the levels: see the docs above.
                let local = self.config.writes_locally();
                let fractional = dispatch!(&self.mode, r => r.gain_from_unrounded_level(local));
                for f in 0..self.codec.joints {
                    let mean: f64 = nb
                        .iter()
                        .map(|&(i, _)| f64::from(cols[f][i as usize]))
                        .sum::<f64>()
                        / n;
                    let r = &self.codec.fields[f];
                    let level = (values[f] - r.min) / r.resolution - 0.5;
                    let top = f64::from(self.codec.levels[f] - 1);
                    let at = if fractional {
                        ((joints[f] - r.min) / r.resolution - 0.5).clamp(0.0, top)
                    } else {
                        f64::from(q[f])
                    };
                    let shifted = (level + kappa * (at - mean)).clamp(0.0, top);
                    values[f] = self.codec.value(f, shifted);
                }
            }
            // A query is always built in the representation of the memory's mode.
            _ => {}
        }
    }

    /// The combined datum of `nb` for the read with a gain (see
    /// [`Representation::combine_gain`]).
    fn combine_gain(&self, nb: &[(u32, f64)], scratch: &mut Scratch) -> [f64; DATUM_FIELDS] {
        let ctx = Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        };
        let buffers = Buffers {
            levels: &mut scratch.levels,
            sums: &mut scratch.sums,
        };
        dispatch!(&self.mode, m => m.combine_gain(ctx, nb, buffers))
    }
}

/// A continuation is read in a k-fold read when its score is at least this fraction of the
/// best (see [`Memory::predict_history`]).
const WIN_FRACTION: f64 = 0.75;

/// The screen of the read with a gain (see [`Memory::screen`]), in the step metric.
#[derive(Debug, Clone, Copy)]
struct Screen {
    /// The longest step an intact location holds.
    held: f64,
    /// The farthest a member may lie from the query along the joints.
    reach: f64,
}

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
    /// A read with a gain over `Scratch::gain_members` (not the paper's read, not a vote).
    gain_read: bool,
    diagnostics: Diagnostics,
}
