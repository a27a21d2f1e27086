//! The sparse distributed memory of arm states: write, predict, allocate, snapshot.

use std::collections::BTreeMap;
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::{ConfigError, Fallback, JumpPolicy, MemoryConfig, Mode, Reallocation};
use super::index::{Recency, TwoNearest};
pub(super) use super::modes::Query;
use super::modes::{
    Buffers, Ctx, Datum, Modes, Representation, Scan, dispatch, empty_store, scan_all, set_address,
};
use super::quant::{Codec, ValueError};
use super::scale::Scale;
use super::state::{DATUM_FIELDS, MAX_JOINTS, State};
use super::store::{Addresses, Data, Store};
use super::stream::{Ended, JUMP_FACTOR, JUMP_QUANTILE, Steps, Stream};

/// Why a prediction was refused. The memory is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    /// The query does not have one value per joint.
    #[error("a query has {expected} joint values, got {got}")]
    WrongDimension {
        /// Joints of the memory.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value is NaN, infinite or out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
}

/// Why a write was refused. The memory is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WriteError {
    /// The address does not have one value per joint.
    #[error("an address has {expected} joint values, got {got}")]
    WrongDimension {
        /// Joints of the memory.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A value of the address or the datum is NaN, infinite or out of range.
    #[error(transparent)]
    Value(#[from] ValueError),
    /// A streamed state's index is not above the previous one of its sequence.
    #[error("sequence {seq_id}: index {got} does not follow index {last}")]
    NotIncreasing {
        /// The sequence.
        seq_id: u32,
        /// Index of the sequence's previous state.
        last: u32,
        /// Index given.
        got: u32,
    },
}

/// Why a snapshot could not be read.
#[derive(Debug, thiserror::Error)]
pub enum SnapshotError {
    /// The bytes are not a snapshot of this format.
    #[error("not an sdm memory snapshot (bad magic or format {0})")]
    Format(u32),
    /// The bytes could not be decoded.
    #[error("the snapshot is damaged: {0}")]
    Decode(#[from] bincode::error::DecodeError),
    /// The snapshot's configuration is invalid.
    #[error("the snapshot's configuration is invalid: {0}")]
    Config(#[from] ConfigError),
    /// The snapshot decodes but its parts do not fit together.
    #[error("the snapshot is inconsistent: {0}")]
    Inconsistent(&'static str),
    /// The memory could not be encoded.
    #[error("the memory could not be encoded: {0}")]
    Encode(#[from] bincode::error::EncodeError),
}

/// Arithmetic memories holding more locations than this compute the exact average distance
/// (the `mean_distance` diagnostic) only when asked ([`MeanDistance::Always`]).
///
/// Arithmetic mode has no exact shortcut for a sum of Euclidean distances: the diagnostic is
/// a scan of every location, about 1 ns per location on the machine of BENCHMARKS.md, while
/// the rest of a prediction searches a k-d tree (1–2 µs up to 10 000 locations, 6 µs at a
/// million). Up to this size the scan costs at most ~16 µs, within the 20 µs a prediction
/// may take; beyond, it soon dwarfs the prediction (100 000 locations: 164 µs against 2.4,
/// ten million: 70 ms against 12). Binary and sum-code memories compute it exactly at any
/// size without extra cost. The daemon serves the same limit (`sdm_proto`'s
/// `MEAN_DISTANCE_EXACT_LIMIT`).
pub const MEAN_DISTANCE_EXACT_LIMIT: u32 = 16_384;

/// Whether a prediction computes the average distance to all locations (Table I).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MeanDistance {
    /// Where it is cheap: in binary and sum-code memories always (from per-bit counts of
    /// the index or the scan's running sum, from per-joint level sums), in arithmetic
    /// memories while they hold at most [`MEAN_DISTANCE_EXACT_LIMIT`] locations (see
    /// [`Memory::mean_distance_by_default`]). Otherwise the diagnostic is `None`.
    #[default]
    Auto,
    /// Always, exactly, whatever it costs (in a large arithmetic memory, most of the
    /// prediction's time).
    Always,
    /// Never: the diagnostic is `None`.
    Skip,
}

/// Options of one prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PredictOptions {
    /// Whether to compute the average distance to all locations (see [`MeanDistance`]).
    pub mean_distance: MeanDistance,
    /// Override the memory's configured fallback for this prediction.
    pub fallback: Option<Fallback>,
}

/// The diagnostics of paper Table I, reported with every prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    /// |NB|: locations within the radius (inclusive).
    pub neighbours: u32,
    /// Locations in the memory.
    pub locations: u32,
    /// Distance to the closest location (`None` in an empty memory).
    pub nearest: Option<f64>,
    /// Distance to the second closest location (`None` with fewer than two).
    pub second_nearest: Option<f64>,
    /// Average distance to all locations (`None` if empty or not computed: see
    /// [`MeanDistance`]).
    pub mean_distance: Option<f64>,
    /// Time spent in the engine.
    pub engine_time: Duration,
}

/// A prediction that lies farther from its query than the memory's jump limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// Distance from the query to the prediction as read, in the step metric
    /// ([`Mode::step_unit`](crate::engine::Mode::step_unit)).
    pub step: f64,
    /// The limit it exceeded ([`Memory::max_step_limit`]).
    pub limit: f64,
    /// What was done about it (the memory's [`JumpPolicy`]).
    pub action: JumpPolicy,
}

/// The answer to "where does the arm go next from here?".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// The combined datum of the neighbourhood; `None` when no location was within the
    /// radius and no fallback applied, or when a jump was refused. `seq_id` and `index` are
    /// those carried by the nearest location that contributed.
    pub state: Option<State>,
    /// True when the state is the nearest location's datum because the neighbourhood was
    /// empty.
    pub fell_back: bool,
    /// Set when the prediction as read lay farther than the jump limit from the query:
    /// with [`JumpPolicy::Clamp`] the joints of `state` were moved back along the step to
    /// the limit (the pose is the one read), with [`JumpPolicy::Refuse`] `state` is `None`.
    pub jump: Option<Jump>,
    /// Table I diagnostics.
    pub diagnostics: Diagnostics,
}

/// What one write did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WriteOutcome {
    /// Existing locations within the radius that were updated.
    pub active: u32,
    /// New locations added.
    pub allocated: u32,
    /// Existing locations given up and placed anew (memory full).
    pub reallocated: u32,
}

/// What observing one streamed state did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observed {
    /// The first state of its sequence: remembered, nothing written yet.
    First,
    /// The state was kept: written as the datum of the transitions from the sequence's
    /// previous kept states (one per fold that has its history). The outcome sums the folds.
    Wrote(WriteOutcome),
    /// The state is closer than `min_step` to the sequence's last kept state: held back
    /// (and written when the sequence ends, unless a later state replaces it).
    Merged,
    /// The memory derives its settings from its first take and has not learnt one yet: the
    /// state is held, nothing written, until its sequence ends (see [`super::scale`]).
    Held,
}

/// Counts that describe a memory's history; part of its snapshot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct History {
    /// Writes applied.
    pub writes: u64,
    /// Locations allocated.
    pub allocations: u64,
    /// Locations reallocated because the memory was full.
    pub reallocations: u64,
    /// Streamed samples absorbed by conditioning (never written; see
    /// [`MemoryConfig::min_step`]).
    pub merged: u64,
}

/// A sparse distributed memory of arm-state transitions (paper §III, DESIGN §2).
///
/// ```
/// use sdm_service::engine::{Memory, MemoryConfig, Mode, State};
///
/// let config = MemoryConfig::builder(Mode::Arithmetic).radius(5.0).min_step(0.0).build()?;
/// let mut memory = Memory::new(config)?;
/// for i in 0..20u32 {
///     let joints = [f64::from(i), 10.0, 20.0, 0.0, 30.0, 0.0];
///     memory.observe(&State::new(1, i, joints, [0.5, 0.0, 0.8, 0.0, 0.0, 0.0]))?;
/// }
/// let p = memory.predict(&[4.0, 10.0, 20.0, 0.0, 30.0, 0.0])?;
/// assert!(p.state.is_some_and(|s| s.joints[0] > 4.0));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
///
/// ## Search
///
/// The stored state is the configuration, the locations (as structure-of-arrays columns),
/// the RNG, the open sequences and the history; everything else is derived from it, never
/// saved, and rebuilt by [`Memory::from_bytes`]:
///
/// - arithmetic and sum-code: a k-d tree over the joint coordinates answers the
///   neighbourhood and the two nearest locations without scanning every location;
/// - sum-code: per-joint level sums give the exact average distance;
/// - binary: a multi-index hash of the packed address words (exact Hamming-radius search,
///   per-bit counts for the average distance), or a scan of the words with the CPU's
///   `popcnt` where that is cheaper (a small memory, a radius spanning most codes); and a
///   k-d tree over the levels for the fallback of the read with a gain (the intact
///   location nearest in levels);
/// - least-recently-used reallocation: the locations in order of last use.
///
/// Each mode's structure belongs to its module (`modes/{arithmetic,binary,sumcode}.rs`).
///
/// Every answer is exactly the brute-force scan's, which is kept as the oracle
/// ([`Memory::set_exhaustive`]).
#[derive(Debug, Clone)]
pub struct Memory {
    pub(super) config: MemoryConfig,
    pub(super) codec: Codec,
    pub(super) store: Store,
    /// The mode's implementation with its derived search structure (see the type's
    /// documentation).
    pub(super) mode: Modes,
    /// `LeastRecentlyUsed` reallocation: the locations in (last use, location) order.
    recency: Option<Recency>,
    /// Use the brute-force scans (the oracles) instead of the derived structures.
    pub(super) exhaustive: bool,
    pub(super) rng: ChaCha8Rng,
    /// Incremented by every write; `last_used` holds the tick of a location's last activation.
    pub(super) tick: u64,
    /// The conditioning state of every open sequence, for pairing.
    pub(super) streams: BTreeMap<u32, Stream>,
    /// The highest index of recently ended sequences.
    pub(super) ended: Ended,
    /// Lengths of the transitions written, for the derived jump limit.
    pub(super) steps: Steps,
    /// Folds 2..=k, each a one-fold memory of its own (own locations, allocation and RNG
    /// stream) written and read through this one. Empty for k = 1.
    pub(super) folds: Vec<Memory>,
    pub(super) history: History,
    /// The size of the take the derived settings come from (`None` before one is learnt,
    /// and always when nothing is derived).
    pub(super) scale: Option<Scale>,
    pub(super) scratch: Scratch,
}

/// The buffers of one reader, reused by every call so that the predict path does not
/// allocate: a memory keeps one for its own predictions, and each thread that reads a shared
/// memory ([`Memory::predict_history_in`]) keeps its own.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    /// (location, distance) of the neighbourhood.
    pub(super) nb: Vec<(u32, f64)>,
    pub(super) levels: Vec<u16>,
    pub(super) sums: Vec<i32>,
    /// The higher folds' neighbourhoods of a k-fold read.
    pub(super) context: Vec<Vec<(u32, f64)>>,
    /// Whether the members of fold 1's last read are the fallback (nearest) location.
    pub(super) fell_back_member: bool,
    /// The members fold 1's last read with a gain was taken over (one per sequence).
    pub(super) gain_members: Vec<(u32, f64)>,
}

impl Memory {
    /// An empty memory.
    pub fn new(config: MemoryConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let folds = (2..=config.folds)
            .map(|j| {
                let mut fold = Self::single(fold_config(&config))?;
                // Fold j draws from stream j − 1 of the seed: independent of fold 1's draws,
                // which stay those of a one-fold memory.
                fold.rng.set_stream(u64::from(j - 1));
                Ok(fold)
            })
            .collect::<Result<Vec<_>, ConfigError>>()?;
        let mut memory = Self::single(config)?;
        memory.folds = folds;
        Ok(memory)
    }

    /// An empty memory of one fold.
    fn single(config: MemoryConfig) -> Result<Self, ConfigError> {
        let codec = Codec::new(&config);
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut memory = Self {
            mode: Modes::new(&config, &codec),
            store: empty_store(&config),
            config,
            codec,
            recency: None,
            exhaustive: false,
            rng,
            tick: 0,
            streams: BTreeMap::new(),
            ended: Ended::default(),
            steps: Steps::default(),
            folds: Vec::new(),
            history: History::default(),
            scale: None,
            scratch: Scratch::default(),
        };
        memory.rebuild_derived();
        Ok(memory)
    }

    /// The memory's configuration, with the values in force: a derived setting
    /// ([`MemoryConfig::derive`]) holds its provisional default until the memory has
    /// learnt its first take, then the value derived from it.
    pub fn config(&self) -> &MemoryConfig {
        &self.config
    }

    /// The size of the take the derived settings come from; `None` while the memory has
    /// not learnt one (or derives nothing).
    pub fn scale(&self) -> Option<&Scale> {
        self.scale.as_ref()
    }

    /// Whether the memory still waits for its first take to derive its settings: streamed
    /// states are then held until their sequence ends.
    pub fn awaits_scale(&self) -> bool {
        self.config.derive.any() && self.scale.is_none()
    }

    /// Takes `scale` as the memory's (from `take`'s states) and puts the derived settings
    /// in force, in every fold; the search structures are rebuilt for the new radius.
    pub(super) fn adopt_scale(&mut self, scale: Scale, take: &[State]) {
        // The codec first: the step and the radius are counted in its levels. A memory
        // that has only held its states has encoded nothing yet; one written directly
        // ([`Memory::write`]) before its first take ended keeps the levels its locations
        // were placed in.
        if !self.is_empty() {
            self.config.fix_levels();
        }
        if let Some(fields) = super::scale::derived_fields(&self.config, &scale) {
            self.config.fields[..fields.len()].copy_from_slice(&fields);
            self.codec = Codec::new(&self.config);
            for fold in &mut self.folds {
                fold.config.fields = self.config.fields;
                fold.codec = Codec::new(&fold.config);
            }
        }
        let (min_step, radius) =
            super::scale::derived_settings(&self.config, &self.codec, &scale, take);
        self.config.min_step = min_step;
        self.config.radius = radius;
        self.scale = Some(scale);
        self.mode = Modes::new(&self.config, &self.codec);
        self.rebuild_derived();
        for fold in &mut self.folds {
            fold.config.radius = radius;
            fold.mode = Modes::new(&fold.config, &fold.codec);
            fold.rebuild_derived();
        }
    }

    /// Whether a prediction with [`MeanDistance::Auto`] (the default) computes the average
    /// distance now: always in binary and sum-code mode, in arithmetic mode while the memory
    /// holds at most [`MEAN_DISTANCE_EXACT_LIMIT`] locations ([`Memory::len`], all folds, as
    /// the daemon's stats count them; the diagnostic itself is the first fold's).
    pub fn mean_distance_by_default(&self) -> bool {
        self.config.mode != Mode::Arithmetic || self.len() <= MEAN_DISTANCE_EXACT_LIMIT as usize
    }

    /// Number of hard locations, summed over the folds.
    pub fn len(&self) -> usize {
        self.store.len() + self.folds.iter().map(|f| f.store.len()).sum::<usize>()
    }

    /// True when no location has been allocated yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of hard locations of each fold, fold 1 first.
    pub fn fold_lens(&self) -> Vec<usize> {
        std::iter::once(self.store.len())
            .chain(self.folds.iter().map(|f| f.store.len()))
            .collect()
    }

    /// Counts of writes and allocations so far, summed over the folds.
    pub fn history(&self) -> History {
        let mut h = self.history;
        for f in &self.folds {
            h.writes += f.history.writes;
            h.allocations += f.history.allocations;
            h.reallocations += f.history.reallocations;
        }
        h
    }

    /// The jump limit in force now, in the step metric of [`Mode::step_unit`](crate::engine::Mode::step_unit): the
    /// configured `max_step`, or else `JUMP_FACTOR` (3) times the 99th
    /// percentile of the lengths of the transitions written to fold 1 (known to within a
    /// quarter octave, from a histogram kept in the snapshot). `None` while nothing has been
    /// written and no limit is configured.
    pub fn max_step_limit(&self) -> Option<f64> {
        self.config
            .max_step
            .or_else(|| self.steps.quantile(JUMP_QUANTILE).map(|q| q * JUMP_FACTOR))
    }

    /// The highest seq_id among the stored locations, the open sequences and the recently
    /// ended ones: a client wanting a fresh sequence takes the next one.
    pub fn max_seq_id(&self) -> Option<u32> {
        let stored = self.store.seq.iter().copied().max();
        let open = self.streams.keys().next_back().copied();
        stored.max(open).max(self.ended.max_seq_id())
    }

    /// The highest index observed for `seq_id` while it is open, or when it ended if that
    /// was among the last 4096 sequences to end. A daemon restarted under a streaming client
    /// uses it to drop the samples the client sends again.
    pub fn seen_index(&self, seq_id: u32) -> Option<u32> {
        match self.streams.get(&seq_id) {
            Some(stream) => stream.last().map(|s| s.index),
            None => self.ended.get(seq_id),
        }
    }

    /// Distance between two joint vectors in the step metric of [`Mode::step_unit`](crate::engine::Mode::step_unit).
    pub fn step_distance(&self, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64 {
        dispatch!(&self.mode, m => m.step_distance(&self.codec, a, b))
    }

    /// Bytes of heap held per location: the store (addresses, data and carried integers)
    /// and, averaged over the locations, the derived search structures (packed binary
    /// words and their index, the k-d tree with its copies of the addresses, the recency
    /// order). The sum-code level sums are a fixed table per memory (16 bytes × levels × 6
    /// joints, 355 KB with the default fields) and are not counted.
    pub fn bytes_per_location(&self) -> usize {
        let addr = match &self.store.addr {
            Addresses::Real(_) => MAX_JOINTS * 8,
            Addresses::Levels(_) => MAX_JOINTS * 2,
        };
        let data = match &self.store.data {
            Data::Real(_) => DATUM_FIELDS * 8,
            Data::Levels(_) => DATUM_FIELDS * 2,
            Data::Counters { stride, .. } => *stride,
        };
        let n = self.store.len();
        let derived = dispatch!(&self.mode, m => m.heap_bytes())
            + self.recency.as_ref().map_or(0, Recency::heap_bytes);
        addr + data + 4 + 4 + 8 + derived / n.max(1)
    }

    /// Switches this memory to the brute-force scans of every location (`true`) or back to
    /// its search structures (`false`, the default). The answers are the same either way —
    /// the scans are the oracles the fast paths are tested against, and the baseline
    /// benchmarks compare with. The setting is not part of a snapshot; the derived structures
    /// stay maintained while it is on.
    pub fn set_exhaustive(&mut self, exhaustive: bool) {
        self.exhaustive = exhaustive;
    }

    /// Binary memories (and their folds) answer every search from their index, however
    /// small the memory or large the radius: the tests of the index inside a memory.
    #[cfg(test)]
    pub(crate) fn always_index(&mut self) {
        if let Modes::Binary(b) = &mut self.mode {
            b.always_index();
        }
        for f in &mut self.folds {
            f.always_index();
        }
        self.rebuild_derived();
    }

    /// Whether [`Memory::set_exhaustive`] is on.
    pub fn is_exhaustive(&self) -> bool {
        self.exhaustive
    }

    /// Writes one transition: `datum` is stored at the locations within the radius of
    /// `address` (the memory's joint angles), allocating locations as needed — or, in a
    /// memory whose radius follows the data ([`MemoryConfig::writes_locally`]), at the
    /// locations at `address` itself and those allocated for it; the others within the
    /// radius are activated (their recency is renewed) but keep their data.
    pub fn write(&mut self, address: &[f64], datum: &State) -> Result<WriteOutcome, WriteError> {
        let address = self
            .joint_slots(address)
            .ok_or_else(|| WriteError::WrongDimension {
                expected: self.joint_count(),
                got: address.len(),
            })?;
        self.check_state(datum)?;
        let values = datum.values();
        let query = self.query(&address)?;
        // Validated: nothing below can fail, so a refused write leaves the memory unchanged.
        self.tick += 1;
        let tick = self.tick;
        let mut nb = std::mem::take(&mut self.scratch.nb);
        self.within(&query, &mut nb);
        let mut outcome = WriteOutcome {
            active: nb.len() as u32,
            ..WriteOutcome::default()
        };
        // In location order, so that the recency order places each at its tail in O(1).
        for &(i, _) in &nb {
            self.store.last_used[i as usize] = tick;
            if let Some(recency) = &mut self.recency {
                recency.touch(i, false, &self.store.last_used);
            }
        }
        let exact_exists = nb.iter().any(|&(_, d)| d == 0.0);
        let novel = self
            .config
            .novelty
            .is_some_and(|n| nb.iter().all(|&(_, d)| d > n));
        let deficit = (self.config.min_active as usize)
            .saturating_sub(nb.len())
            .max(usize::from(novel));
        let first_new = nb.len();
        for k in 0..deficit {
            let place_exactly = k == 0 && !exact_exists;
            let position = if place_exactly {
                query
            } else {
                self.random_near(&query)
            };
            if self.store.len() < self.config.capacity as usize {
                self.push_location(&position, tick);
                nb.push(((self.store.len() - 1) as u32, 0.0));
                outcome.allocated += 1;
            } else if let Some(victim) = self.choose_victim(tick) {
                self.place_location(victim, &position, tick);
                nb.push((victim, 0.0));
                outcome.reallocated += 1;
            } else {
                // Every location is active at this address: the memory is as dense as it can be.
                break;
            }
        }
        let datum_levels = self.codec.datum_levels(&values);
        let local = self.config.writes_locally();
        for (n, &(i, d)) in nb.iter().enumerate() {
            let is_new = n >= first_new;
            if local && !is_new && d != 0.0 {
                continue;
            }
            self.update_datum(i as usize, is_new, &values, &datum_levels, datum);
        }
        self.steps
            .record(self.step_distance(&address, &datum.joints));
        self.history.writes += 1;
        self.history.allocations += u64::from(outcome.allocated);
        self.history.reallocations += u64::from(outcome.reallocated);
        self.scratch.nb = nb;
        Ok(outcome)
    }

    /// Predicts the next state from six joint angles, with the default options.
    pub fn predict(&mut self, joints: &[f64]) -> Result<Prediction, PredictError> {
        self.predict_with(joints, PredictOptions::default())
    }

    /// The address of fold 1's location `i` in joint degrees (binary and sum-code: the
    /// centres of its levels), for tools and tests; `None` beyond the locations.
    pub fn location_address(&self, i: usize) -> Option<[f64; MAX_JOINTS]> {
        if i >= self.store.len() {
            return None;
        }
        Some(match &self.store.addr {
            Addresses::Real(cols) => std::array::from_fn(|f| cols[f][i]),
            Addresses::Levels(cols) => {
                std::array::from_fn(|f| self.codec.value(f, f64::from(cols[f][i])))
            }
        })
    }

    /// The neighbourhood of six joint angles: (location, distance) of every location within
    /// the radius, in location order. For tools and tests; [`Memory::predict`] reports |NB|.
    pub fn neighbourhood_of(&self, joints: &[f64]) -> Result<Vec<(u32, f64)>, PredictError> {
        let joints = self.query_slots(joints)?;
        let query = self.query(&joints)?;
        let mut nb = Vec::new();
        self.within(&query, &mut nb);
        Ok(nb)
    }

    /// Closed loop: predicts from `start`, feeds each prediction's joints back as the next
    /// query (with the previous ones as the history of the folds), `steps` times or until a
    /// prediction has no state.
    pub fn follow(&mut self, start: &[f64], steps: usize) -> Result<Vec<Prediction>, PredictError> {
        let start = self.query_slots(start)?;
        let mut out = Vec::with_capacity(steps);
        let mut history = vec![start];
        let k = self.config.folds as usize;
        for _ in 0..steps {
            let p = self.predict_history(&history, PredictOptions::default())?;
            out.push(p);
            match p.state {
                Some(s) => {
                    history.insert(0, s.joints);
                    history.truncate(k);
                }
                None => break,
            }
        }
        Ok(out)
    }

    /// The number of joints of the memory's states.
    pub fn joint_count(&self) -> usize {
        self.config.joint_count()
    }

    // ---- internals -------------------------------------------------------------------------

    /// Joint values as the memory's slots: exactly [`Memory::joint_count`] values, or all
    /// [`MAX_JOINTS`] slots (a [`State`]'s `joints`) with zero past the count.
    pub(super) fn joint_slots(&self, v: &[f64]) -> Option<[f64; MAX_JOINTS]> {
        let n = self.joint_count();
        let fits = v.len() == n || (v.len() == MAX_JOINTS && v[n..].iter().all(|&x| x == 0.0));
        fits.then(|| super::state::pad(v))
    }

    /// [`Memory::joint_slots`] of a query, or why not.
    pub(super) fn query_slots(&self, v: &[f64]) -> Result<[f64; MAX_JOINTS], PredictError> {
        self.joint_slots(v)
            .ok_or_else(|| PredictError::WrongDimension {
                expected: self.joint_count(),
                got: v.len(),
            })
    }

    /// A state the memory can hold: no joint past its count, every value in range.
    pub(super) fn check_state(&self, s: &State) -> Result<(), WriteError> {
        let used = s.used_joints();
        if used > self.joint_count() {
            return Err(WriteError::WrongDimension {
                expected: self.joint_count(),
                got: used,
            });
        }
        self.codec.check_datum(&s.values())?;
        Ok(())
    }

    /// Configuration, quantisers and locations, for the reference implementation.
    pub(crate) fn parts(&self) -> (&MemoryConfig, &Codec, &Store) {
        (&self.config, &self.codec, &self.store)
    }

    /// The read-only parts the mode works on.
    pub(super) fn ctx(&self) -> Ctx<'_> {
        Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        }
    }

    pub(super) fn query(&self, joints: &[f64; MAX_JOINTS]) -> Result<Query, ValueError> {
        dispatch!(&self.mode, m => m.encode(&self.codec, joints))
    }

    /// The address of location `i` in the representation of the memory's mode.
    fn position(&self, i: usize) -> Query {
        dispatch!(&self.mode, m => m.position(self.ctx(), i))
    }

    /// Rebuilds every derived structure from the stored locations.
    pub(super) fn rebuild_derived(&mut self) {
        self.recency = (self.config.reallocation == Reallocation::LeastRecentlyUsed)
            .then(|| Recency::new(&self.store.last_used));
        let ctx = Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        };
        dispatch!(&mut self.mode, m => m.rebuild(ctx));
    }

    /// Adds location `i`, just placed at `position`, to the derived structures; `old` is its
    /// previous address when it was reallocated.
    fn index_location(&mut self, i: usize, position: &Query, old: Option<&Query>) {
        let ctx = Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        };
        dispatch!(&mut self.mode, m => m.index(ctx, i, position, old));
        if let Some(recency) = &mut self.recency {
            recency.touch(i as u32, old.is_none(), &self.store.last_used);
        }
    }

    /// Fills `nb` with the locations within the radius (in location order) and returns the
    /// nearest, the second nearest and (if asked) the sum of all distances: from the search
    /// structures, with exactly the answers of the scan of every location.
    pub(super) fn neighbourhood(
        &self,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        with_sum: bool,
    ) -> Scan {
        dispatch!(&self.mode, m => self.neighbourhood_in(m, query, nb, with_sum))
    }

    fn neighbourhood_in<R: Representation>(
        &self,
        mode: &R,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        with_sum: bool,
    ) -> Scan {
        if self.exhaustive {
            return scan_all(mode, self.ctx(), query, nb, with_sum);
        }
        nb.clear();
        let mut two = TwoNearest::default();
        let Some(sum) = mode.search(self.ctx(), query, nb, Some(&mut two), with_sum) else {
            return scan_all(mode, self.ctx(), query, nb, with_sum);
        };
        nb.sort_unstable_by_key(|&(i, _)| i);
        let found = two.result();
        Scan {
            nearest: found.nearest,
            second: found.second,
            sum: if with_sum { sum } else { 0.0 },
            // The nearest location lies within the radius whenever any does.
            best_in_nb: if nb.is_empty() {
                None
            } else {
                found.nearest.map(|(i, _)| i)
            },
        }
    }

    /// Fills `nb` with the locations within the radius, in location order (the write path:
    /// no nearest-location search).
    pub(super) fn within(&self, query: &Query, nb: &mut Vec<(u32, f64)>) {
        dispatch!(&self.mode, m => self.within_in(m, query, nb));
    }

    fn within_in<R: Representation>(&self, mode: &R, query: &Query, nb: &mut Vec<(u32, f64)>) {
        if self.exhaustive {
            scan_all(mode, self.ctx(), query, nb, false);
            return;
        }
        nb.clear();
        if mode.search(self.ctx(), query, nb, None, false).is_none() {
            scan_all(mode, self.ctx(), query, nb, false);
            return;
        }
        nb.sort_unstable_by_key(|&(i, _)| i);
    }

    /// The combined datum of the locations in `nb` (paper eq. 7 and its bitwise analogues).
    pub(super) fn combine(&self, nb: &[(u32, f64)], scratch: &mut Scratch) -> [f64; DATUM_FIELDS] {
        let ctx = Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        };
        let buffers = Buffers {
            levels: &mut scratch.levels,
            sums: &mut scratch.sums,
        };
        dispatch!(&self.mode, m => m.combine(ctx, nb, buffers))
    }

    /// A position within the radius of `query`, drawn from the memory's RNG.
    fn random_near(&mut self, query: &Query) -> Query {
        let ctx = Ctx {
            config: &self.config,
            codec: &self.codec,
            store: &self.store,
        };
        dispatch!(&self.mode, m => m.random_near(ctx, &mut self.rng, query))
    }

    fn push_location(&mut self, position: &Query, tick: u64) {
        let i = self.store.len();
        set_address(&mut self.store.addr, i, position);
        match &mut self.store.data {
            Data::Real(rows) => rows.push([0.0; DATUM_FIELDS]),
            Data::Levels(rows) => rows.push([0; DATUM_FIELDS]),
            Data::Counters { stride, counters } => counters.resize(counters.len() + *stride, 0),
        }
        self.store.seq.push(0);
        self.store.index.push(0);
        self.store.last_used.push(tick);
        self.index_location(i, position, None);
    }

    fn place_location(&mut self, i: u32, position: &Query, tick: u64) {
        let i = i as usize;
        let old = self.position(i);
        set_address(&mut self.store.addr, i, position);
        if let Data::Counters { stride, counters } = &mut self.store.data {
            counters[i * *stride..(i + 1) * *stride].fill(0);
        }
        self.store.last_used[i] = tick;
        self.index_location(i, position, Some(&old));
    }

    /// A location not active in the current write (whose `last_used` is older than `tick`).
    fn choose_victim(&mut self, tick: u64) -> Option<u32> {
        let n = self.store.len();
        let used = &self.store.last_used;
        match self.config.reallocation {
            Reallocation::Random => {
                for _ in 0..32 {
                    let i = self.rng.random_range(0..n);
                    if used[i] < tick {
                        return Some(i as u32);
                    }
                }
                // Most locations are active: take the first eligible after a random start.
                let start = self.rng.random_range(0..n);
                (0..n)
                    .map(|k| (start + k) % n)
                    .find(|&i| used[i] < tick)
                    .map(|i| i as u32)
            }
            // The head of the recency order, unless scanning as the oracle does.
            Reallocation::LeastRecentlyUsed => match &self.recency {
                Some(recency) if !self.exhaustive => {
                    recency.oldest().filter(|&i| used[i as usize] < tick)
                }
                _ => used
                    .iter()
                    .enumerate()
                    .filter(|&(_, &t)| t < tick)
                    .min_by_key(|&(i, &t)| (t, i))
                    .map(|(i, _)| i as u32),
            },
        }
    }

    fn update_datum(
        &mut self,
        i: usize,
        is_new: bool,
        values: &[f64; DATUM_FIELDS],
        levels: &[u16; DATUM_FIELDS],
        datum: &State,
    ) {
        let carry = dispatch!(&self.mode, m => m.update_datum(
            &self.config,
            &self.codec,
            &mut self.store.data,
            i,
            is_new,
            Datum { values, levels },
        ));
        if carry {
            self.store.seq[i] = datum.seq_id;
            self.store.index[i] = datum.index;
        }
    }
}

/// The configuration of fold j ≥ 2 of a memory: the memory's own, as one fold that neither
/// conditions (the memory conditions before the folds) nor guards jumps (the memory guards
/// the combined read).
pub(super) fn fold_config(config: &MemoryConfig) -> MemoryConfig {
    MemoryConfig {
        folds: 1,
        min_step: 0.0,
        max_step: None,
        jump: JumpPolicy::Flag,
        // The memory derives, and puts its radius in force in its folds.
        derive: super::config::Derive::NONE,
        ..config.clone()
    }
}

impl PartialEq for Memory {
    /// Two memories are equal when their snapshots would be: configuration, locations, RNG
    /// state, open sequences and history (scratch buffers and caches are not compared).
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config
            && self.store == other.store
            && self.rng == other.rng
            && self.tick == other.tick
            && self.streams == other.streams
            && self.ended == other.ended
            && self.steps == other.steps
            && self.folds == other.folds
            && self.history == other.history
            && self.scale == other.scale
    }
}
