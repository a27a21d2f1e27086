//! What the memory remembers about the streams that enter it: the open sequences with their
//! conditioning state, the recently ended sequences, and the lengths of the transitions
//! written (from which the jump limit is derived) — and the conditioning of the stream where
//! it enters the memory (`Memory::observe`, `Memory::end_sequence`).

use std::collections::{BTreeMap, VecDeque};

use serde::{Deserialize, Serialize};

use super::memory::{Memory, Observed, WriteError, WriteOutcome};
use super::scale::{MAX_HELD_STATES, Scale};
use super::state::{DATUM_FIELDS, MAX_JOINTS, State};
use super::store::{Addresses, Data, Store};

impl Memory {
    /// Streams one state: pairs it with the previous kept state of its sequence and writes
    /// the transition (address = previous joints, datum = this state), in every fold that has
    /// the history for it — unless conditioning holds it back ([`MemoryConfig::min_step`](super::config::MemoryConfig::min_step)).
    pub fn observe(&mut self, state: &State) -> Result<Observed, WriteError> {
        self.check_state(state)?;
        if self.awaits_scale() {
            return self.hold(state);
        }
        self.condition(state)
    }

    /// The conditioning of a validated state (see [`Memory::observe`]).
    fn condition(&mut self, state: &State) -> Result<Observed, WriteError> {
        let Some(mut stream) = self.streams.remove(&state.seq_id) else {
            self.streams.insert(state.seq_id, Stream::start(*state));
            return Ok(Observed::First);
        };
        let result = self.continue_stream(&mut stream, state);
        self.streams.insert(state.seq_id, stream);
        result
    }

    fn continue_stream(
        &mut self,
        stream: &mut Stream,
        state: &State,
    ) -> Result<Observed, WriteError> {
        stream.check_follows(state)?;
        let moved = stream.kept.first().map_or(f64::INFINITY, |k| {
            self.step_distance(&k.joints, &state.joints)
        });
        if stream.pending.is_some() {
            // The held-back sample is superseded, whether this one is kept or held back.
            self.history.merged += 1;
        }
        if moved >= self.config.min_step {
            let outcome = self.write_kept(&stream.kept, state)?;
            stream.keep(*state, self.config.folds as usize);
            Ok(Observed::Wrote(outcome))
        } else {
            stream.pending = Some(*state);
            Ok(Observed::Merged)
        }
    }

    /// Holds a validated state of a memory that has no scale yet (see [`super::scale`]).
    fn hold(&mut self, state: &State) -> Result<Observed, WriteError> {
        let stream = self
            .streams
            .entry(state.seq_id)
            .or_insert_with(Stream::held);
        stream.check_follows(state)?;
        stream.held.push(*state);
        let held: usize = self.streams.values().map(|s| s.held.len()).sum();
        if held > MAX_HELD_STATES {
            self.settle_scale(None);
        }
        Ok(Observed::Held)
    }

    /// Derives the memory's scale from the held take of `seq_id` (or, `None`, from the
    /// open take holding the most states; ties: the lowest seq_id) and conditions every
    /// held state, sequence by sequence in seq_id order, with the settings it gives. A take
    /// that never moved gives no scale: it alone is conditioned, at the provisional values.
    fn settle_scale(&mut self, seq_id: Option<u32>) {
        let from = seq_id.or_else(|| {
            self.streams
                .iter()
                .max_by_key(|&(&id, s)| (s.held.len(), std::cmp::Reverse(id)))
                .map(|(&id, _)| id)
        });
        let Some(from) = from else { return };
        let take = self
            .streams
            .get(&from)
            .map(|s| s.held.clone())
            .unwrap_or_default();
        let release: Vec<u32> = match Scale::of(&take) {
            Some(scale) => {
                self.adopt_scale(scale, &take);
                self.streams.keys().copied().collect()
            }
            None => vec![from],
        };
        for id in release {
            let Some(stream) = self.streams.get_mut(&id) else {
                continue;
            };
            let held = std::mem::take(&mut stream.held);
            if stream.kept.is_empty() && stream.pending.is_none() {
                self.streams.remove(&id);
            }
            for state in held {
                // Validated when it was held; a refusal now would leave the memory as it
                // was, and the state is counted like one merged away.
                if self.condition(&state).is_err() {
                    self.history.merged += 1;
                }
            }
        }
    }

    /// Writes `datum` in fold j at `kept[j − 1]` for every fold that has it.
    fn write_kept(&mut self, kept: &[State], datum: &State) -> Result<WriteOutcome, WriteError> {
        let mut total = WriteOutcome::default();
        let Some(first) = kept.first() else {
            return Ok(total);
        };
        let o = self.write(&first.joints, datum)?;
        total.active += o.active;
        total.allocated += o.allocated;
        total.reallocated += o.reallocated;
        for (fold, address) in self.folds.iter_mut().zip(&kept[1..]) {
            let o = fold.write_context(&address.joints, datum)?;
            total.active += o.active;
            total.allocated += o.allocated;
            total.reallocated += o.reallocated;
        }
        Ok(total)
    }

    /// Ends a sequence: its held-back sample, if any, is written (a sequence's last sample
    /// is always kept), and its next state starts a new pairing. Returns whether the
    /// sequence was open.
    pub fn end_sequence(&mut self, seq_id: u32) -> bool {
        if self
            .streams
            .get(&seq_id)
            .is_some_and(|s| !s.held.is_empty())
        {
            self.settle_scale(Some(seq_id));
        }
        let Some(stream) = self.streams.remove(&seq_id) else {
            return false;
        };
        let mut kept = stream.kept;
        if let Some(pending) = stream.pending {
            // Validated when it was observed, so the write cannot be refused; were it
            // refused, the memory would be unchanged and the sample lost like a merged one.
            if self.write_kept(&kept, &pending).is_err() {
                self.history.merged += 1;
            } else {
                kept.insert(0, pending);
                kept.truncate(self.config.folds as usize);
                // The sequence came to rest: its last sample was held back, closer than
                // `min_step` to the last one kept. It is also written as its own successor.
                // Without that the end is only ever a datum, never an address: a query that
                // reaches it reads the last transition, whose read gain carries the arm on
                // past the end (κ·(q − a) with q beyond a), farther at every step. As an
                // address it holds the arm there: p = end + κ·(q − end). (A stream cut off
                // while the arm still moved a full step — its last sample kept — does not
                // end at rest.)
                let _ = self.write_kept(&kept, &pending);
            }
        }
        if let Some(last) = kept.first() {
            self.ended.record(seq_id, last.index);
        }
        true
    }

    /// The last state streamed for a sequence (kept or held back), if it is open.
    pub fn last_state(&self, seq_id: u32) -> Option<&State> {
        self.streams.get(&seq_id).and_then(Stream::last)
    }
}

impl Memory {
    /// A context fold's write (fold j ≥ 2, see [`Memory::predict_history`]). A fold beyond
    /// the first exists to tell transitions apart by where the arm came from. With
    /// single-bit storage a write overwrites the datum of every active location, so where a
    /// path passes near itself (the figure 8's second pass through its centre, one step
    /// before the crossing) the second pass would erase the first pass's context — the very
    /// thing the fold is for — and both passes' context would name the second's
    /// continuation. So a context fold's single-bit write stores its datum only at the
    /// location at its address (found there or allocated there); its other active locations
    /// keep theirs. Arithmetic data and counters superimpose rather than overwrite and are
    /// written as in fold 1.
    fn write_context(
        &mut self,
        address: &[f64; MAX_JOINTS],
        datum: &State,
    ) -> Result<WriteOutcome, WriteError> {
        if !matches!(self.store.data, Data::Levels(_)) {
            return self.write(address, datum);
        }
        let query = self.query(address)?;
        let mut nb = Vec::new();
        self.within(&query, &mut nb);
        let kept: Vec<Held> = nb
            .iter()
            .filter(|&&(_, d)| d > 0.0)
            .filter_map(|&(i, _)| Held::of(&self.store, i as usize))
            .collect();
        let outcome = self.write(address, datum)?;
        for held in kept {
            held.restore(&mut self.store);
        }
        Ok(outcome)
    }
}

/// A context fold's location as it was before a write (see `Memory::write_context`).
struct Held {
    location: usize,
    address: [u16; MAX_JOINTS],
    datum: [u16; DATUM_FIELDS],
    seq: u32,
    index: u32,
}

impl Held {
    /// Location `i` of a single-bit store (`None` for other stores).
    fn of(store: &Store, i: usize) -> Option<Self> {
        let (Addresses::Levels(cols), Data::Levels(rows)) = (&store.addr, &store.data) else {
            return None;
        };
        Some(Self {
            location: i,
            address: std::array::from_fn(|f| cols[f][i]),
            datum: rows[i],
            seq: store.seq[i],
            index: store.index[i],
        })
    }

    /// Puts the datum back — unless the write reallocated the location to its own address
    /// (a full memory), which makes it the write's own.
    fn restore(&self, store: &mut Store) {
        let i = self.location;
        let (Addresses::Levels(cols), Data::Levels(rows)) = (&store.addr, &mut store.data) else {
            return;
        };
        if (0..MAX_JOINTS).any(|f| cols[f][i] != self.address[f]) {
            return;
        }
        rows[i] = self.datum;
        store.seq[i] = self.seq;
        store.index[i] = self.index;
    }
}

/// An open sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Stream {
    /// The kept samples, most recent first, at most `folds` of them: fold j's next write is
    /// addressed by `kept[j − 1]`.
    pub(crate) kept: Vec<State>,
    /// The latest sample held back by conditioning (closer than `min_step` to `kept[0]`).
    /// Written when the sequence ends, replaced (merged) by the next sample otherwise.
    pub(crate) pending: Option<State>,
    /// The states held, oldest first, while the memory waits for the take that sets its
    /// scale (see [`super::scale`]); conditioned once the scale is known.
    pub(crate) held: Vec<State>,
}

impl Stream {
    /// A sequence whose first sample is `first`.
    pub(crate) fn start(first: State) -> Self {
        Self {
            kept: vec![first],
            pending: None,
            held: Vec::new(),
        }
    }

    /// A sequence whose states are held until the memory has a scale.
    pub(crate) fn held() -> Self {
        Self {
            kept: Vec::new(),
            pending: None,
            held: Vec::new(),
        }
    }

    /// The last sample observed, kept, held back or held.
    pub(crate) fn last(&self) -> Option<&State> {
        self.held
            .last()
            .or(self.pending.as_ref())
            .or(self.kept.first())
    }

    /// Refuses `state` unless its index follows the last one observed.
    pub(crate) fn check_follows(&self, state: &State) -> Result<(), WriteError> {
        match self.last() {
            Some(last) if state.index <= last.index => Err(WriteError::NotIncreasing {
                seq_id: state.seq_id,
                last: last.index,
                got: state.index,
            }),
            _ => Ok(()),
        }
    }

    /// Records a kept sample, remembering at most `folds` of them.
    pub(crate) fn keep(&mut self, state: State, folds: usize) {
        self.pending = None;
        self.kept.insert(0, state);
        self.kept.truncate(folds.max(1));
    }
}

/// How many ended sequences [`Ended`] remembers.
pub(crate) const ENDED_CAPACITY: usize = 4096;

/// The highest index seen of the most recently ended sequences, oldest forgotten first: a
/// client that re-sends samples after a daemon restart can be recognised and its samples
/// dropped. Bounded, so that a long-running memory does not grow with every sequence.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Ended {
    order: VecDeque<u32>,
    last: BTreeMap<u32, u32>,
}

impl Ended {
    /// Remembers that `seq_id` ended at `index`, forgetting the oldest beyond the bound.
    pub(crate) fn record(&mut self, seq_id: u32, index: u32) {
        if self.last.insert(seq_id, index).is_some() {
            self.order.retain(|&s| s != seq_id);
        }
        self.order.push_back(seq_id);
        while self.order.len() > ENDED_CAPACITY {
            if let Some(old) = self.order.pop_front() {
                self.last.remove(&old);
            }
        }
    }

    /// The highest index of `seq_id` if it ended recently.
    pub(crate) fn get(&self, seq_id: u32) -> Option<u32> {
        self.last.get(&seq_id).copied()
    }

    /// The highest remembered sequence id.
    pub(crate) fn max_seq_id(&self) -> Option<u32> {
        self.last.keys().next_back().copied()
    }

    /// (seq_id, index) oldest first, for a snapshot.
    pub(crate) fn to_vec(&self) -> Vec<(u32, u32)> {
        self.order
            .iter()
            .filter_map(|s| self.last.get(s).map(|&i| (*s, i)))
            .collect()
    }

    /// The table of a snapshot (oldest first).
    pub(crate) fn from_vec(entries: &[(u32, u32)]) -> Self {
        let mut ended = Self::default();
        for &(s, i) in entries {
            ended.record(s, i);
        }
        ended
    }
}

/// Bins per doubling of the histogram of transition lengths.
const BINS_PER_OCTAVE: f64 = 4.0;
/// Bin of length 1: bins below cover lengths down to 2^−16, bins above up to 2^24.
const UNIT_BIN: usize = 64;
/// Bins of the histogram.
pub(crate) const STEP_BINS: usize = 160;
/// The quantile of the transition lengths the derived jump limit is a multiple of.
pub(crate) const JUMP_QUANTILE: f64 = 0.99;
/// The derived jump limit is this many times [`JUMP_QUANTILE`] of the transition lengths.
pub(crate) const JUMP_FACTOR: f64 = 3.0;

/// A histogram of the lengths of the transitions written, in geometric bins (a quarter
/// octave each, so a quantile is known to within 19 %), maintained in O(1) per write and
/// part of the snapshot. It gives the jump limit a scale that follows the data: the same
/// motion recorded densely has short transitions and a tight limit, a sparse recording a
/// wide one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Steps {
    counts: Vec<u64>,
}

impl Default for Steps {
    fn default() -> Self {
        Self {
            counts: vec![0; STEP_BINS],
        }
    }
}

impl Steps {
    /// Bin of a length: bin b holds lengths in (2^((b − 1 − 64)/4), 2^((b − 64)/4)].
    fn bin(length: f64) -> usize {
        if length.is_nan() || length <= 0.0 {
            return 0;
        }
        let b = (length.log2() * BINS_PER_OCTAVE).ceil() + UNIT_BIN as f64;
        b.clamp(0.0, (STEP_BINS - 1) as f64) as usize
    }

    /// Upper edge of bin `b`.
    fn edge(b: usize) -> f64 {
        ((b as f64 - UNIT_BIN as f64) / BINS_PER_OCTAVE).exp2()
    }

    /// Counts one transition of `length`.
    pub(crate) fn record(&mut self, length: f64) {
        let b = Self::bin(length);
        if let Some(c) = self.counts.get_mut(b) {
            *c = c.saturating_add(1);
        }
    }

    /// Whether the histogram has the shape a snapshot must have.
    pub(crate) fn is_valid(&self) -> bool {
        self.counts.len() == STEP_BINS
    }

    /// The upper edge of the bin holding quantile `q` (`None` before any transition).
    pub(crate) fn quantile(&self, q: f64) -> Option<f64> {
        let total: u64 = self.counts.iter().sum();
        if total == 0 {
            return None;
        }
        let want = ((total as f64) * q).ceil().max(1.0) as u64;
        let mut seen = 0u64;
        for (b, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= want {
                return Some(Self::edge(b));
            }
        }
        Some(Self::edge(STEP_BINS - 1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quantile_bounds_the_lengths_below_it_within_a_bin() {
        let mut s = Steps::default();
        for i in 1..=100 {
            s.record(f64::from(i));
        }
        let q = s.quantile(0.99).unwrap_or(0.0);
        assert!((99.0..=99.0 * 1.19).contains(&q), "{q}");
        assert_eq!(Steps::default().quantile(0.99), None);
        s.record(0.0);
        s.record(f64::MAX);
        assert!(s.is_valid());
    }

    use super::super::config::{MemoryConfig, Mode};

    fn state(seq: u32, i: u32, j1: f64) -> State {
        State::new(seq, i, [j1, 10.0, 90.0, 0.0, 40.0, 0.0], [0.0; 6])
    }

    /// Two sequences whose first two states lie 0.2° apart (within the radius of 10
    /// levels) and whose third states differ: fold 2 (addressed one state back) keeps each
    /// sequence's continuation at its own location, while fold 1 — the paper's single-bit
    /// write — lets the second sequence overwrite the first.
    #[test]
    fn a_context_folds_single_bit_write_keeps_its_neighbours_data() {
        let config = MemoryConfig::builder(Mode::SumCode)
            .folds(2)
            .radius(10.0)
            .min_step(0.0)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        let mut m = Memory::new(config).unwrap_or_else(|e| panic!("{e}"));
        for (seq, base, end) in [(1, 0.0, 20.0), (2, 0.2, -20.0)] {
            for (i, j1) in [(0, base - 5.0), (1, base), (2, end)] {
                m.observe(&state(seq, i, j1))
                    .unwrap_or_else(|e| panic!("{e}"));
            }
            m.end_sequence(seq);
        }
        // Fold 2's location at sequence 1's first state keeps sequence 1's third state;
        // sequence 2's, 0.2° away, holds sequence 2's third.
        let fold = &m.folds[0];
        let tags: Vec<(u32, u32)> = (0..fold.store.len())
            .map(|i| (fold.store.seq[i], fold.store.index[i]))
            .collect();
        assert!(tags.contains(&(1, 2)), "{tags:?}");
        assert!(tags.contains(&(2, 2)), "{tags:?}");
        // In fold 1 the location at sequence 1's second state (0.2° from sequence 2's)
        // was overwritten by sequence 2's third state.
        let fold1: Vec<(u32, u32)> = (0..m.store.len())
            .map(|i| (m.store.seq[i], m.store.index[i]))
            .collect();
        assert!(!fold1.contains(&(1, 2)), "{fold1:?}");
    }

    #[test]
    fn the_ended_table_forgets_the_oldest_beyond_its_bound() {
        let mut e = Ended::default();
        for s in 0..(ENDED_CAPACITY as u32 + 10) {
            e.record(s, s * 2);
        }
        assert_eq!(e.get(0), None);
        assert_eq!(e.get(9), None);
        assert_eq!(e.get(10), Some(20));
        e.record(10, 99);
        assert_eq!(e.get(10), Some(99));
        assert_eq!(Ended::from_vec(&e.to_vec()), e);
        assert_eq!(e.max_seq_id(), Some(ENDED_CAPACITY as u32 + 9));
    }
}
