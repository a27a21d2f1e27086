//! The sparse distributed memory of arm states: write, predict, allocate, snapshot.

use std::collections::BTreeMap;
use std::time::Duration;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::{
    ConfigError, Fallback, JumpPolicy, MemoryConfig, Mode, Read, Reallocation, Storage,
};
use super::index::{Euclid, KdTree, LevelSums, Manhattan, Recency, TwoNearest};
use super::popcount::{self, Visit};
use super::quant::{Codec, ValueError};
use super::state::{DATUM_FIELDS, JOINTS, State};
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

/// Options of one prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PredictOptions {
    /// Compute the average distance to all locations (Table I). Binary and sum-code memories
    /// compute it exactly without extra cost (the binary scan sums as it goes; sum-code keeps
    /// per-joint level sums). Arithmetic memories have no exact shortcut for a sum of
    /// Euclidean distances and scan every location for it: `false` skips that scan, which
    /// at a million locations is most of the prediction's time.
    pub mean_distance: bool,
    /// Override the memory's configured fallback for this prediction.
    pub fallback: Option<Fallback>,
}

impl Default for PredictOptions {
    fn default() -> Self {
        Self {
            mean_distance: true,
            fallback: None,
        }
    }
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
    /// Average distance to all locations (`None` if empty or not requested).
    pub mean_distance: Option<f64>,
    /// Time spent in the engine.
    pub engine_time: Duration,
}

/// A prediction that lies farther from its query than the memory's jump limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// Distance from the query to the prediction as read, in the step metric
    /// ([`Mode::step_unit`]).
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
/// let mut memory = Memory::new(MemoryConfig::builder(Mode::Arithmetic).radius(5.0).build()?)?;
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
/// - binary: the packed address words, scanned with the CPU's `popcnt` where it has one;
/// - least-recently-used reallocation: the locations in order of last use.
///
/// Every answer is exactly the brute-force scan's, which is kept as the oracle
/// ([`Memory::set_exhaustive`]).
#[derive(Debug, Clone)]
pub struct Memory {
    pub(super) config: MemoryConfig,
    pub(super) codec: Codec,
    pub(super) store: Store,
    /// Binary mode: the packed natural-binary address of each location, low and high 64
    /// bits as two columns (the second empty for addresses of at most 64 bits). Derived from
    /// the stored levels, rebuilt on load.
    packed: [Vec<u64>; 2],
    /// Derived search structures (see the type's documentation).
    index: SearchIndex,
    /// `LeastRecentlyUsed` reallocation: the locations in (last use, location) order.
    recency: Option<Recency>,
    /// Use the brute-force scans (the oracles) instead of the derived structures.
    exhaustive: bool,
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
    pub(super) scratch: Scratch,
}

/// Buffers reused by every call so that the predict path does not allocate.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    /// (location, distance) of the neighbourhood.
    pub(super) nb: Vec<(u32, f64)>,
    pub(super) levels: Vec<u16>,
    pub(super) sums: Vec<i32>,
    /// The higher folds' neighbourhoods of a k-fold read.
    pub(super) context: Vec<Vec<(u32, f64)>>,
    /// Whether the members of fold 1's last read are the fallback (nearest) location.
    pub(super) fell_back_member: bool,
}

/// The search structure of the memory's mode.
// One per memory, built once and updated in place: the size of the variants does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum SearchIndex {
    /// Binary mode (a popcount scan), or addresses that the tree cannot hold (a snapshot
    /// with arithmetic addresses outside the configured range): every query scans.
    Scan,
    /// Arithmetic mode.
    Real(KdTree<Euclid>),
    /// Sum-code mode: the tree over levels and the level sums for the average distance.
    Levels(KdTree<Manhattan>, LevelSums),
}

/// A query in the representation of the memory's mode.
#[derive(Debug, Clone, Copy)]
pub(super) enum Query {
    Real([f64; JOINTS]),
    Levels([u16; JOINTS], u128),
}

/// What a scan of all locations found.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Scan {
    pub(super) nearest: Option<(u32, f64)>,
    pub(super) second: Option<f64>,
    pub(super) sum: f64,
    /// The neighbourhood member nearest to the query (ties: the lowest location).
    pub(super) best_in_nb: Option<u32>,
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
        let addr = match config.mode {
            Mode::Arithmetic => Addresses::Real(Default::default()),
            Mode::Binary | Mode::SumCode => Addresses::Levels(Default::default()),
        };
        let data = match (config.mode, config.storage) {
            (Mode::Arithmetic, _) => Data::Real(Vec::new()),
            (_, Storage::SingleBit) => Data::Levels(Vec::new()),
            (_, Storage::Counters) => Data::Counters {
                stride: config.datum_bits() as usize,
                counters: Vec::new(),
            },
        };
        let rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut memory = Self {
            config,
            codec,
            store: Store {
                addr,
                data,
                seq: Vec::new(),
                index: Vec::new(),
                last_used: Vec::new(),
            },
            packed: Default::default(),
            index: SearchIndex::Scan,
            recency: None,
            exhaustive: false,
            rng,
            tick: 0,
            streams: BTreeMap::new(),
            ended: Ended::default(),
            steps: Steps::default(),
            folds: Vec::new(),
            history: History::default(),
            scratch: Scratch::default(),
        };
        memory.rebuild_derived();
        Ok(memory)
    }

    /// The memory's configuration.
    pub fn config(&self) -> &MemoryConfig {
        &self.config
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

    /// The jump limit in force now, in the step metric of [`Mode::step_unit`]: the
    /// configured `max_step`, or else [`JUMP_FACTOR`](super::stream) (3) times the 99th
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

    /// Distance between two joint vectors in the step metric of [`Mode::step_unit`].
    pub fn step_distance(&self, a: &[f64; JOINTS], b: &[f64; JOINTS]) -> f64 {
        match self.config.mode {
            Mode::Arithmetic => super::state::joint_distance(a, b),
            Mode::Binary | Mode::SumCode => (0..JOINTS)
                .map(|f| (a[f] - b[f]).abs() / self.codec.fields[f].resolution)
                .sum(),
        }
    }

    /// Bytes of heap held per location: the store (addresses, data and carried integers)
    /// and, averaged over the locations, the derived search structures (packed binary
    /// words, the k-d tree with its copies of the addresses, the recency order). The
    /// sum-code level sums are a fixed table per memory (16 bytes × levels × 6 joints,
    /// 355 KB with the default fields) and are not counted.
    pub fn bytes_per_location(&self) -> usize {
        let addr = match &self.store.addr {
            Addresses::Real(_) => JOINTS * 8,
            Addresses::Levels(_) => JOINTS * 2,
        };
        let data = match &self.store.data {
            Data::Real(_) => DATUM_FIELDS * 8,
            Data::Levels(_) => DATUM_FIELDS * 2,
            Data::Counters { stride, .. } => *stride,
        };
        let n = self.store.len();
        let packed = self.packed.iter().filter(|c| !c.is_empty()).count() * 8;
        let derived = match &self.index {
            SearchIndex::Scan => 0,
            SearchIndex::Real(tree) => tree.heap_bytes(),
            SearchIndex::Levels(tree, _) => tree.heap_bytes(),
        } + self.recency.as_ref().map_or(0, Recency::heap_bytes);
        addr + data + 4 + 4 + 8 + packed + derived / n.max(1)
    }

    /// Switches this memory to the brute-force scans of every location (`true`) or back to
    /// its search structures (`false`, the default). The answers are the same either way —
    /// the scans are the oracles the fast paths are tested against, and the baseline
    /// benchmarks compare with. The setting is not part of a snapshot; the derived structures
    /// stay maintained while it is on.
    pub fn set_exhaustive(&mut self, exhaustive: bool) {
        self.exhaustive = exhaustive;
    }

    /// Whether [`Memory::set_exhaustive`] is on.
    pub fn is_exhaustive(&self) -> bool {
        self.exhaustive
    }

    /// Writes one transition: `datum` is stored at the locations within the radius of
    /// `address` (six joint angles), allocating locations as needed.
    pub fn write(&mut self, address: &[f64], datum: &State) -> Result<WriteOutcome, WriteError> {
        let address: [f64; JOINTS] =
            address.try_into().map_err(|_| WriteError::WrongDimension {
                expected: JOINTS,
                got: address.len(),
            })?;
        let values = datum.values();
        self.codec.check_datum(&values)?;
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
        for (n, &(i, _)) in nb.iter().enumerate() {
            self.update_datum(i as usize, n >= first_new, &values, &datum_levels, datum);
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
    pub fn location_address(&self, i: usize) -> Option<[f64; JOINTS]> {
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
        let joints: [f64; JOINTS] =
            joints
                .try_into()
                .map_err(|_| PredictError::WrongDimension {
                    expected: JOINTS,
                    got: joints.len(),
                })?;
        let query = self.query(&joints)?;
        let mut nb = Vec::new();
        self.within(&query, &mut nb);
        Ok(nb)
    }

    /// Closed loop: predicts from `start`, feeds each prediction's joints back as the next
    /// query (with the previous ones as the history of the folds), `steps` times or until a
    /// prediction has no state.
    pub fn follow(&mut self, start: &[f64], steps: usize) -> Result<Vec<Prediction>, PredictError> {
        let start: [f64; JOINTS] = start.try_into().map_err(|_| PredictError::WrongDimension {
            expected: JOINTS,
            got: start.len(),
        })?;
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

    // ---- internals -------------------------------------------------------------------------

    /// Configuration, quantisers and locations, for the reference implementation.
    pub(crate) fn parts(&self) -> (&MemoryConfig, &Codec, &Store) {
        (&self.config, &self.codec, &self.store)
    }

    pub(super) fn query(&self, joints: &[f64; JOINTS]) -> Result<Query, ValueError> {
        match self.config.mode {
            Mode::Arithmetic => {
                for (f, &v) in joints.iter().enumerate() {
                    self.codec.check(f, v)?;
                }
                Ok(Query::Real(*joints))
            }
            Mode::Binary | Mode::SumCode => {
                let q = self.codec.joint_levels(joints)?;
                Ok(Query::Levels(q, self.codec.pack(&q)))
            }
        }
    }

    /// The address of location `i` in the representation of the memory's mode.
    fn position(&self, i: usize) -> Query {
        match &self.store.addr {
            Addresses::Real(cols) => Query::Real(std::array::from_fn(|f| cols[f][i])),
            Addresses::Levels(cols) => {
                let q: [u16; JOINTS] = std::array::from_fn(|f| cols[f][i]);
                Query::Levels(q, self.codec.pack(&q))
            }
        }
    }

    /// Rebuilds every derived structure from the stored locations.
    pub(super) fn rebuild_derived(&mut self) {
        let n = self.store.len();
        self.packed = Default::default();
        self.index = SearchIndex::Scan;
        self.recency = (self.config.reallocation == Reallocation::LeastRecentlyUsed)
            .then(|| Recency::new(&self.store.last_used));
        match self.config.mode {
            Mode::Binary => {
                let wide = self.codec.address_width() > 64;
                let mut lo = Vec::with_capacity(n);
                let mut hi = Vec::with_capacity(if wide { n } else { 0 });
                for i in 0..n {
                    if let Query::Levels(_, word) = self.position(i) {
                        lo.push(word as u64);
                        if wide {
                            hi.push((word >> 64) as u64);
                        }
                    }
                }
                self.packed = [lo, hi];
            }
            Mode::Arithmetic => {
                let joints = &self.config.fields[..JOINTS];
                let mut tree = KdTree::<Euclid>::new(
                    std::array::from_fn(|f| joints[f].min),
                    std::array::from_fn(|f| joints[f].max),
                );
                for i in 0..n {
                    let Query::Real(p) = self.position(i) else {
                        return;
                    };
                    // A snapshot may hold addresses outside the range (or not finite):
                    // those memories keep scanning, with the same answers.
                    if !tree.contains(&p) {
                        return;
                    }
                    tree.insert(i as u32, p);
                }
                self.index = SearchIndex::Real(tree);
            }
            Mode::SumCode => {
                let levels: [u32; JOINTS] = std::array::from_fn(|f| self.codec.levels[f]);
                let mut tree = KdTree::<Manhattan>::new(
                    [0; JOINTS],
                    levels.map(|l| l.min(u32::from(u16::MAX)) as u16),
                );
                let mut sums = LevelSums::new(&levels);
                for i in 0..n {
                    let Query::Levels(q, _) = self.position(i) else {
                        return;
                    };
                    if !tree.contains(&q) {
                        return;
                    }
                    tree.insert(i as u32, q);
                    sums.update(&q, true);
                }
                self.index = SearchIndex::Levels(tree, sums);
            }
        }
    }

    /// Adds location `i`, just placed at `position`, to the derived structures; `old` is its
    /// previous address when it was reallocated.
    fn index_location(&mut self, i: usize, position: &Query, old: Option<&Query>) {
        let id = i as u32;
        let mut lost = false;
        match (&mut self.index, position) {
            (SearchIndex::Real(tree), Query::Real(p)) => {
                if let Some(Query::Real(o)) = old {
                    lost |= !tree.remove(id, o);
                }
                if tree.contains(p) {
                    tree.insert(id, *p);
                } else {
                    lost = true;
                }
            }
            (SearchIndex::Levels(tree, sums), Query::Levels(q, _)) => {
                if let Some(Query::Levels(o, _)) = old {
                    lost |= !tree.remove(id, o);
                    sums.update(o, false);
                }
                if tree.contains(q) {
                    tree.insert(id, *q);
                    sums.update(q, true);
                } else {
                    lost = true;
                }
            }
            _ => {}
        }
        if lost {
            // Not reachable with validated positions; if it were, scanning stays exact.
            self.index = SearchIndex::Scan;
        }
        if let Some(recency) = &mut self.recency {
            recency.touch(id, old.is_none(), &self.store.last_used);
        }
    }

    /// Distance from the query to location `i`.
    fn distance(&self, query: &Query, i: usize) -> f64 {
        match (query, &self.store.addr) {
            (Query::Real(q), Addresses::Real(cols)) => {
                let mut s = 0.0;
                for f in 0..JOINTS {
                    let d = cols[f][i] - q[f];
                    s += d * d;
                }
                s.sqrt()
            }
            // The oracle packs the stored levels afresh: independent of the packed cache.
            (Query::Levels(_, word), Addresses::Levels(cols))
                if self.config.mode == Mode::Binary =>
            {
                let levels: [u16; JOINTS] = std::array::from_fn(|f| cols[f][i]);
                f64::from((self.codec.pack(&levels) ^ word).count_ones())
            }
            (Query::Levels(q, _), Addresses::Levels(cols)) => {
                let mut s = 0u32;
                for f in 0..JOINTS {
                    s += u32::from(cols[f][i].abs_diff(q[f]));
                }
                f64::from(s)
            }
            // A query is always built in the representation of the memory's mode.
            _ => f64::INFINITY,
        }
    }

    /// Fills `nb` with the locations within the radius (in location order) and returns the
    /// nearest, the second nearest and (if asked) the sum of all distances: from the search
    /// structures, with exactly the answers of [`Memory::scan_all`].
    pub(super) fn neighbourhood(
        &self,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        with_sum: bool,
    ) -> Scan {
        if self.exhaustive {
            return self.scan_all(query, nb, with_sum);
        }
        nb.clear();
        let r = self.config.radius;
        let mut two = TwoNearest::default();
        let sum = match (query, &self.index) {
            (Query::Levels(_, word), _) if self.config.mode == Mode::Binary => {
                self.scan_binary(*word, nb, Some(&mut two)) as f64
            }
            (Query::Real(q), SearchIndex::Real(tree)) => {
                tree.search(q, r, nb, Some(&mut two));
                if with_sum { self.sum_real(q) } else { 0.0 }
            }
            (Query::Levels(q, _), SearchIndex::Levels(tree, sums)) => {
                tree.search(q, r, nb, Some(&mut two));
                // Exact: an integer below 2^53 (at most 2^32 locations × 6 × 65535 levels).
                if with_sum {
                    sums.distance_sum(q) as f64
                } else {
                    0.0
                }
            }
            _ => return self.scan_all(query, nb, with_sum),
        };
        nb.sort_unstable_by_key(|&(i, _)| i);
        let found = two.result();
        Scan {
            nearest: found.nearest,
            second: found.second,
            sum,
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
        if self.exhaustive {
            self.scan_all(query, nb, false);
            return;
        }
        nb.clear();
        let r = self.config.radius;
        match (query, &self.index) {
            (Query::Levels(_, word), _) if self.config.mode == Mode::Binary => {
                self.scan_binary(*word, nb, None);
            }
            (Query::Real(q), SearchIndex::Real(tree)) => tree.search(q, r, nb, None),
            (Query::Levels(q, _), SearchIndex::Levels(tree, _)) => tree.search(q, r, nb, None),
            _ => {
                self.scan_all(query, nb, false);
                return;
            }
        }
        nb.sort_unstable_by_key(|&(i, _)| i);
    }

    /// Binary mode: one pass over the packed words with the popcount kernel. Returns the sum
    /// of all distances (exact integers).
    fn scan_binary(
        &self,
        word: u128,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
    ) -> u64 {
        let mut v = BinaryVisit {
            // Distances are integers: d ≤ r ⟺ d ≤ ⌊r⌋ (saturating for huge radii).
            r: self.config.radius.floor() as u32,
            nb,
            two,
        };
        let [lo, hi] = &self.packed;
        popcount::scan_packed(lo, hi, [word as u64, (word >> 64) as u64], &mut v)
    }

    /// Arithmetic mode: the sum of the distances to all locations (see [`sum_distances`]).
    fn sum_real(&self, q: &[f64; JOINTS]) -> f64 {
        match &self.store.addr {
            Addresses::Real(cols) => sum_distances(cols, self.store.len(), q),
            Addresses::Levels(_) => 0.0,
        }
    }

    /// Scans every location (the oracle): fills `nb` with those within the radius and
    /// returns the nearest, the second nearest and (if asked) the sum of all distances.
    fn scan_all(&self, query: &Query, nb: &mut Vec<(u32, f64)>, with_sum: bool) -> Scan {
        nb.clear();
        let r = self.config.radius;
        let mut scan = Scan::default();
        let mut best_nb = f64::INFINITY;
        let mut sum = Lanes::default();
        for i in 0..self.store.len() {
            let d = self.distance(query, i);
            if with_sum {
                sum.add(i, d);
            }
            match scan.nearest {
                Some((_, n)) if d >= n => {
                    if scan.second.is_none_or(|s| d < s) {
                        scan.second = Some(d);
                    }
                }
                Some((_, n)) => {
                    scan.second = Some(n);
                    scan.nearest = Some((i as u32, d));
                }
                None => scan.nearest = Some((i as u32, d)),
            }
            if d <= r {
                nb.push((i as u32, d));
                if d < best_nb {
                    best_nb = d;
                    scan.best_in_nb = Some(i as u32);
                }
            }
        }
        scan.sum = sum.total();
        scan
    }

    /// The combined datum of the locations in `nb` (paper eq. 7 and its bitwise analogues).
    pub(super) fn combine(&mut self, nb: &[(u32, f64)]) -> [f64; DATUM_FIELDS] {
        let n = nb.len();
        let mut out = [0.0; DATUM_FIELDS];
        match &self.store.data {
            Data::Real(rows) => {
                for &(i, _) in nb {
                    for (o, v) in out.iter_mut().zip(&rows[i as usize]) {
                        *o += v;
                    }
                }
                for o in &mut out {
                    *o /= n as f64;
                }
            }
            Data::Levels(rows) => {
                for (f, o) in out.iter_mut().enumerate() {
                    let level = match (self.config.mode, self.config.read) {
                        (Mode::SumCode, Read::Mean) => {
                            let sum: u64 = nb
                                .iter()
                                .map(|&(i, _)| u64::from(rows[i as usize][f]))
                                .sum();
                            sum as f64 / n as f64
                        }
                        (Mode::SumCode, Read::Majority) => {
                            let buf = &mut self.scratch.levels;
                            buf.clear();
                            buf.extend(nb.iter().map(|&(i, _)| rows[i as usize][f]));
                            f64::from(upper_median(buf))
                        }
                        _ => {
                            let w = self.codec.widths[f];
                            let mut level = 0u32;
                            for b in 0..w {
                                let ones = nb
                                    .iter()
                                    .filter(|&&(i, _)| rows[i as usize][f] >> b & 1 == 1)
                                    .count();
                                if 2 * ones > n {
                                    level |= 1 << b;
                                }
                            }
                            f64::from(level.min(self.codec.levels[f] - 1))
                        }
                    };
                    *o = self.codec.value(f, level);
                }
            }
            Data::Counters { stride, counters } => {
                let mut offset = 0;
                for (f, o) in out.iter_mut().enumerate() {
                    let level = if self.config.mode == Mode::Binary {
                        let w = self.codec.widths[f] as usize;
                        let mut level = 0u32;
                        for b in 0..w {
                            let sum: i32 = nb
                                .iter()
                                .map(|&(i, _)| {
                                    i32::from(counters[i as usize * stride + offset + b])
                                })
                                .sum();
                            if sum > 0 {
                                level |= 1 << b;
                            }
                        }
                        offset += w;
                        f64::from(level.min(self.codec.levels[f] - 1))
                    } else {
                        let l = self.codec.levels[f] as usize;
                        let level = match self.config.read {
                            // Each location's counters are non-increasing along a thermometer
                            // field (every write adds +1 below its level and −1 from it on,
                            // and saturation preserves order), so the bits with a positive
                            // counter form a thermometer code whose level is a partition point.
                            Read::Mean => {
                                let total: usize = nb
                                    .iter()
                                    .map(|&(i, _)| {
                                        let start = i as usize * stride + offset;
                                        counters[start..start + l].partition_point(|&c| c > 0)
                                    })
                                    .sum();
                                total as f64 / n as f64
                            }
                            // The sum over the neighbourhood is non-increasing too.
                            Read::Majority => {
                                let sums = &mut self.scratch.sums;
                                sums.clear();
                                sums.resize(l, 0);
                                for &(i, _) in nb {
                                    let start = i as usize * stride + offset;
                                    for (s, &c) in sums.iter_mut().zip(&counters[start..start + l])
                                    {
                                        *s += i32::from(c);
                                    }
                                }
                                sums.partition_point(|&s| s > 0) as f64
                            }
                        };
                        offset += l;
                        level
                    };
                    *o = self.codec.value(f, level);
                }
            }
        }
        out
    }

    /// A position within the radius of `query`, drawn from the memory's RNG.
    fn random_near(&mut self, query: &Query) -> Query {
        const TRIES: usize = 64;
        let r = self.config.radius;
        match *query {
            Query::Real(q) => {
                for _ in 0..TRIES {
                    let mut v = [0.0; JOINTS];
                    for x in &mut v {
                        *x = self.rng.random_range(-1.0..=1.0);
                    }
                    let norm2: f64 = v.iter().map(|x| x * x).sum();
                    if norm2 > 1.0 {
                        continue;
                    }
                    // A hair inside the radius so that rounding never puts it outside.
                    let scale = r * (1.0 - 1e-9);
                    let p: [f64; JOINTS] = std::array::from_fn(|f| q[f] + scale * v[f]);
                    if p.iter()
                        .enumerate()
                        .all(|(f, &x)| self.codec.check(f, x).is_ok())
                    {
                        return Query::Real(p);
                    }
                }
                *query
            }
            Query::Levels(_, word) if self.config.mode == Mode::Binary => {
                let width = self.codec.address_width();
                let max_flips = (r.floor() as u32).min(width);
                if max_flips == 0 {
                    return *query;
                }
                for _ in 0..TRIES {
                    let flips = self.rng.random_range(1..=max_flips);
                    let mut mask = 0u128;
                    while mask.count_ones() < flips {
                        mask |= 1u128 << self.rng.random_range(0..width);
                    }
                    if let Some(levels) = self.codec.unpack(word ^ mask) {
                        return Query::Levels(levels, word ^ mask);
                    }
                }
                *query
            }
            Query::Levels(mut q, _) => {
                let max_steps = r.floor() as u32;
                if max_steps == 0 {
                    return *query;
                }
                let steps = self.rng.random_range(1..=max_steps);
                for _ in 0..steps {
                    let f = self.rng.random_range(0..JOINTS);
                    let top = (self.codec.levels[f] - 1) as u16;
                    let up = self.rng.random_bool(0.5);
                    q[f] = match (up, q[f]) {
                        (true, x) if x < top => x + 1,
                        (false, 0) => 1,
                        (false, x) => x - 1,
                        (true, x) => x - 1,
                    };
                }
                Query::Levels(q, self.codec.pack(&q))
            }
        }
    }

    fn push_location(&mut self, position: &Query, tick: u64) {
        match (&mut self.store.addr, position) {
            (Addresses::Real(cols), Query::Real(p)) => {
                for f in 0..JOINTS {
                    cols[f].push(p[f]);
                }
            }
            (Addresses::Levels(cols), Query::Levels(q, word)) => {
                for f in 0..JOINTS {
                    cols[f].push(q[f]);
                }
                if self.config.mode == Mode::Binary {
                    self.packed[0].push(*word as u64);
                    if self.codec.address_width() > 64 {
                        self.packed[1].push((*word >> 64) as u64);
                    }
                }
            }
            _ => {}
        }
        match &mut self.store.data {
            Data::Real(rows) => rows.push([0.0; DATUM_FIELDS]),
            Data::Levels(rows) => rows.push([0; DATUM_FIELDS]),
            Data::Counters { stride, counters } => counters.resize(counters.len() + *stride, 0),
        }
        self.store.seq.push(0);
        self.store.index.push(0);
        self.store.last_used.push(tick);
        self.index_location(self.store.len() - 1, position, None);
    }

    fn place_location(&mut self, i: u32, position: &Query, tick: u64) {
        let i = i as usize;
        let old = self.position(i);
        match (&mut self.store.addr, position) {
            (Addresses::Real(cols), Query::Real(p)) => {
                for f in 0..JOINTS {
                    cols[f][i] = p[f];
                }
            }
            (Addresses::Levels(cols), Query::Levels(q, word)) => {
                for f in 0..JOINTS {
                    cols[f][i] = q[f];
                }
                if self.config.mode == Mode::Binary {
                    self.packed[0][i] = *word as u64;
                    if let Some(h) = self.packed[1].get_mut(i) {
                        *h = (*word >> 64) as u64;
                    }
                }
            }
            _ => {}
        }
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
        let carry = is_new || self.config.mode != Mode::Arithmetic;
        match &mut self.store.data {
            Data::Real(rows) => {
                let h = &mut rows[i];
                if is_new {
                    *h = *values;
                } else {
                    let alpha = self.config.learning_rate;
                    for (h, x) in h.iter_mut().zip(values) {
                        *h += alpha * (x - *h);
                    }
                }
            }
            Data::Levels(rows) => rows[i] = *levels,
            Data::Counters { stride, counters } => {
                let row = &mut counters[i * *stride..(i + 1) * *stride];
                let mut offset = 0;
                for (f, &q) in levels.iter().enumerate() {
                    let q = usize::from(q);
                    let width = if self.config.mode == Mode::Binary {
                        self.codec.widths[f] as usize
                    } else {
                        self.codec.levels[f] as usize
                    };
                    for (b, c) in row[offset..offset + width].iter_mut().enumerate() {
                        let one = if self.config.mode == Mode::Binary {
                            q >> b & 1 == 1
                        } else {
                            b < q
                        };
                        *c = if one {
                            c.saturating_add(1)
                        } else {
                            c.saturating_sub(1)
                        };
                    }
                    offset += width;
                }
            }
        }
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
        ..config.clone()
    }
}

/// Interleaved partial sums of the distances to all locations.
const LANES: usize = 8;

/// The order in which the average distance sums: location `i` goes to lane `i % 8`, each
/// lane sums in location order, and the lanes are added pairwise. Fixed, so the answer is
/// deterministic; interleaved, so the sum is not one chain of dependent additions and the
/// full scan of an arithmetic memory runs at the speed of the square roots (and it rounds
/// less than a single running sum). Integer distances (binary, sum-code) sum exactly in
/// any order.
#[derive(Debug, Clone, Copy, Default)]
struct Lanes([f64; LANES]);

impl Lanes {
    #[inline]
    fn add(&mut self, i: usize, d: f64) {
        self.0[i % LANES] += d;
    }

    fn total(&self) -> f64 {
        let l = &self.0;
        ((l[0] + l[1]) + (l[2] + l[3])) + ((l[4] + l[5]) + (l[6] + l[7]))
    }
}

/// The sum of the distances from `q` to the first `n` locations of `cols`, computed exactly
/// as the scan does (same distance operations, same [`Lanes`] order of summation). Eight
/// locations at a time, so that the distances and square roots vectorise and overlap: the
/// loop runs at about the throughput of the square-root unit. Not inlined, so that it is
/// compiled on its own, with its lanes in registers.
#[inline(never)]
fn sum_distances(cols: &[Vec<f64>; JOINTS], n: usize, q: &[f64; JOINTS]) -> f64 {
    let split: [(&[[f64; LANES]], &[f64]); JOINTS] =
        std::array::from_fn(|f| cols[f][..n].as_chunks::<LANES>());
    let mut lanes = Lanes::default();
    for j in 0..n / LANES {
        let mut s = [0.0f64; LANES];
        for (f, (chunks, _)) in split.iter().enumerate() {
            let (c, qf) = (&chunks[j], q[f]);
            for k in 0..LANES {
                let x = c[k] - qf;
                s[k] += x * x;
            }
        }
        for (l, s) in lanes.0.iter_mut().zip(s) {
            *l += s.sqrt();
        }
    }
    // The last n % 8 locations: location i = 8⌊n/8⌋ + k goes to lane k.
    for k in 0..n % LANES {
        let mut s = 0.0;
        for (f, (_, tail)) in split.iter().enumerate() {
            let x = tail[k] - q[f];
            s += x * x;
        }
        lanes.0[k] += s.sqrt();
    }
    lanes.total()
}

/// Collects the binary scan's finds: the neighbourhood and the two nearest locations.
struct BinaryVisit<'a> {
    r: u32,
    nb: &'a mut Vec<(u32, f64)>,
    two: Option<&'a mut TwoNearest>,
}

impl Visit for BinaryVisit<'_> {
    #[inline]
    fn threshold(&self) -> u32 {
        match &self.two {
            // A location farther than both the radius and the second nearest changes nothing.
            Some(two) => self.r.max(two.bound_bits()),
            None => self.r,
        }
    }

    #[inline]
    fn visit(&mut self, i: usize, d: u32) -> u32 {
        let df = f64::from(d);
        if d <= self.r {
            self.nb.push((i as u32, df));
        }
        if let Some(two) = &mut self.two {
            two.consider(i as u32, df);
        }
        self.threshold()
    }
}

/// The element at sorted-descending position `n / 2`: the level of a per-bit majority of
/// thermometer codes (bit b is set iff more than half the codes have a level above b).
fn upper_median(levels: &mut [u16]) -> u16 {
    let n = levels.len();
    if n == 0 {
        return 0;
    }
    let k = n / 2;
    let (_, x, _) = levels.select_nth_unstable_by(k, |a, b| b.cmp(a));
    *x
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
    }
}
