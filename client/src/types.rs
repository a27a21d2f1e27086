//! The client's own types: states, predictions, statistics, settings.

use std::time::Duration;

use sdm_proto::prelude::*;
pub use sdm_proto::{Fallback, JumpPolicy, MemoryState, Mode, ReadRule, Reallocation, Storage};

use crate::error::RequestError;

/// How a call waits for its answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Poll {
    /// Sleep on an event until the daemon wakes this client (default).
    #[default]
    Blocking,
    /// Busy-poll: the lowest latency, one core at 100 % while waiting.
    Spin,
}

/// An arm state: joint angles in degrees, the tool pose (x, y, z in metres, then roll, pitch,
/// yaw in degrees, R = Rz(yaw)·Ry(pitch)·Rx(roll)), the demonstration it belongs to and its
/// index there. An arm has 1 to [`MAX_JOINTS`](sdm_proto::MAX_JOINTS) joints; the memory it
/// goes to must have as many (six by default), or the daemon answers `wrong-dimension`.
///
/// ```
/// use sdm_client::State;
///
/// let panda = State::new(1, 0, [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 45.0], [0.0; 6]);
/// assert_eq!(panda.angles().len(), 7);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// The demonstration (sequence).
    pub seq_id: u32,
    /// The sample's index in its sequence.
    pub index: u32,
    /// Joint angles j1..jn in degrees, zero past `joint_count`.
    pub joints: [f64; MAX_JOINTS],
    /// How many of `joints` the arm has.
    pub joint_count: usize,
    /// x, y, z (m), roll, pitch, yaw (°).
    pub pose: [f64; 6],
}

impl State {
    /// A state of an arm of `N` joints (checked at compile time: `N` ≤ `MAX_JOINTS`).
    pub fn new<const N: usize>(seq_id: u32, index: u32, joints: [f64; N], pose: [f64; 6]) -> Self {
        const { assert!(N <= MAX_JOINTS, "a state holds at most MAX_JOINTS joints") };
        let mut slots = [0.0; MAX_JOINTS];
        slots[..N].copy_from_slice(&joints);
        Self {
            seq_id,
            index,
            joints: slots,
            joint_count: N,
            pose,
        }
    }

    /// A state of as many joints as `joints` holds, for counts known only at run time.
    pub fn from_slice(
        seq_id: u32,
        index: u32,
        joints: &[f64],
        pose: [f64; 6],
    ) -> Result<Self, RequestError> {
        let w = WireState::new(seq_id, index, joints, pose)
            .map_err(|e| RequestError::InvalidInput(e.to_string()))?;
        Ok(Self::from_wire(&w))
    }

    /// The arm's joint angles: the first `joint_count` slots.
    pub fn angles(&self) -> &[f64] {
        &self.joints[..self.joint_count.min(MAX_JOINTS)]
    }

    pub(crate) fn to_wire(self) -> WireState {
        let mut w = WireState::zeroed();
        let n = self.joint_count.min(MAX_JOINTS);
        w.seq_id = self.seq_id;
        w.index = self.index;
        w.joint_count = n as u32;
        // Every slot: a value past the count is the daemon's to refuse, not ours to drop.
        w.joints_deg = self.joints;
        w.pose = self.pose;
        w
    }

    pub(crate) fn from_wire(w: &WireState) -> Self {
        let used = w.joints();
        let mut joints = [0.0; MAX_JOINTS];
        joints[..used.len()].copy_from_slice(used);
        Self {
            seq_id: w.seq_id,
            index: w.index,
            joints,
            joint_count: used.len(),
            pose: w.pose,
        }
    }
}

/// A predict query: the joints go on the wire as given; the daemon checks their number.
pub(crate) fn query(joints: &[f64]) -> Result<WireState, RequestError> {
    WireState::new(0, 0, joints, [0.0; 6]).map_err(|e| RequestError::InvalidInput(e.to_string()))
}

/// Whether a prediction computes the average distance to all locations (`mean_distance`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MeanDistance {
    /// Where it is cheap (the daemon's default): in binary and sum-code memories always, in
    /// arithmetic memories (where it is a scan of every location) while they hold at most
    /// [`MEAN_DISTANCE_EXACT_LIMIT`](sdm_proto::MEAN_DISTANCE_EXACT_LIMIT) locations.
    #[default]
    Auto,
    /// Always, exactly, whatever it costs.
    Always,
    /// Never.
    Skip,
}

/// Options of one prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PredictOptions {
    /// Whether to compute the average distance to all locations (see [`MeanDistance`]).
    pub mean_distance: MeanDistance,
    /// Allow the memory's configured fallback to the nearest location.
    pub fallback: bool,
}

impl Default for PredictOptions {
    fn default() -> Self {
        Self {
            mean_distance: MeanDistance::Auto,
            fallback: true,
        }
    }
}

/// The request flags of a prediction's options.
pub(crate) fn predict_flags(options: PredictOptions) -> u32 {
    let mut flags = 0;
    match options.mean_distance {
        MeanDistance::Auto => {}
        MeanDistance::Always => flags |= REQUEST_FLAG_MEAN_DISTANCE,
        MeanDistance::Skip => flags |= REQUEST_FLAG_SKIP_MEAN_DISTANCE,
    }
    if !options.fallback {
        flags |= REQUEST_FLAG_NO_FALLBACK;
    }
    flags
}

fn defined(x: f64) -> Option<f64> {
    (!x.is_nan()).then_some(x)
}

/// The memory's answer to "where does the arm go next from here?", with the diagnostics of
/// the paper's Table I. Distances are in the memory's unit (degrees in arithmetic mode,
/// bits in binary and sum-code modes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// The predicted next state; `None` when no location was within the radius and no
    /// fallback applied.
    pub state: Option<State>,
    /// The state is the nearest location's datum (the neighbourhood was empty).
    pub fell_back: bool,
    /// Locations within the radius.
    pub neighbours: u32,
    /// Distance to the closest location (`None` in an empty memory).
    pub nearest: Option<f64>,
    /// Distance to the second closest location.
    pub second_nearest: Option<f64>,
    /// Average distance to all locations (`None` if empty or not computed: see
    /// [`MeanDistance`]).
    pub mean_distance: Option<f64>,
    /// Time the daemon's engine spent.
    pub engine_time: Duration,
    /// The whole round trip as this client measured it.
    pub round_trip: Duration,
    /// Set when the memory's prediction was farther than its jump limit from the query.
    pub jump: Option<Jump>,
}

/// A prediction that jumped: farther from its query than the memory's jump limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Jump {
    /// The distance from the query to what the memory read (degrees in arithmetic mode,
    /// quantisation levels in binary and sum-code mode).
    pub step: f64,
    /// The limit in force, in the same unit.
    pub limit: f64,
    /// What the memory did about it: answered it as read (flag), moved it back to the limit
    /// (clamp) or answered no state (refuse).
    pub action: JumpPolicy,
}

impl Prediction {
    pub(crate) fn from_wire(w: &WirePrediction, round_trip: Duration) -> Self {
        Self {
            state: w.state().map(State::from_wire),
            fell_back: w.fell_back != 0,
            neighbours: w.neighbours,
            nearest: defined(w.nearest),
            second_nearest: defined(w.second_nearest),
            mean_distance: defined(w.mean_distance),
            engine_time: Duration::from_nanos(w.engine_ns),
            round_trip,
            jump: w.is_jump().then_some(Jump {
                step: w.step,
                limit: w.max_step,
                action: if w.flags & PREDICTION_FLAG_REFUSED != 0 {
                    JumpPolicy::Refuse
                } else if w.flags & PREDICTION_FLAG_CLAMPED != 0 {
                    JumpPolicy::Clamp
                } else {
                    JumpPolicy::Flag
                },
            }),
        }
    }
}

/// Settings of a memory. In [`Control::create`](crate::Control::create) a `None` takes the
/// daemon's default; in [`Stats::settings`] every value is the effective one.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MemorySettings {
    /// Representation and distance.
    pub mode: Option<Mode>,
    /// Activation radius in the mode's unit (degrees, or bits).
    pub radius: Option<f64>,
    /// Most hard locations.
    pub capacity: Option<u32>,
    /// A write with fewer active locations allocates new ones up to this number.
    pub min_active: Option<u32>,
    /// Allocate at a write's address when no location is this close; negative = never.
    pub novelty: Option<f64>,
    /// Arithmetic learning rate α.
    pub learning_rate: Option<f64>,
    /// Datum storage of binary and sum-code memories.
    pub storage: Option<Storage>,
    /// Read rule (sum-code: mean or majority; binary: majority).
    pub read: Option<ReadRule>,
    /// Answer to an empty neighbourhood.
    pub fallback: Option<Fallback>,
    /// Which location gives way when the memory is full.
    pub reallocation: Option<Reallocation>,
    /// Seed of the memory's RNG (`None`: 0).
    pub seed: Option<u64>,
    /// Joints of every state, 1 to [`MAX_JOINTS`](sdm_proto::MAX_JOINTS) (`None`: six).
    pub joints: Option<u32>,
    /// Quantisation of every joint: (min, max, resolution) in degrees; resolution 0 gives the
    /// range only and leaves the level to the data (binary, sum-code).
    pub joint_range: Option<(f64, f64, f64)>,
    /// Quantisation per joint, overriding `joint_range` for the joints given: the arm's own
    /// limits (joint j is `per_joint[j]`; a `None` keeps the common range). A resolution of 0
    /// gives the range only and leaves the level to the data (binary, sum-code).
    pub per_joint: Vec<Option<(f64, f64, f64)>>,
    /// k of a k-fold memory (1..=8): fold j is addressed by the state j − 1 steps back, so
    /// that paths that cross or recur are followed. Predictions then need history
    /// ([`Client::predict_next`](crate::Client::predict_next)).
    pub folds: Option<u32>,
    /// κ of the read p = mean(d) + κ·(q − mean(a)); 0 is the paper's read.
    pub read_gain: Option<f64>,
    /// Stream conditioning: a streamed state is kept once the arm moved this far since the
    /// last kept one (degrees in arithmetic mode, quantisation levels otherwise); 0 keeps all.
    pub min_step: Option<f64>,
    /// Jump limit in the unit of `min_step`; `None` when creating: derived from the data (in
    /// [`Stats::settings`]: `None` when it is derived).
    pub max_step: Option<f64>,
    /// What a jump does.
    pub jump: Option<JumpPolicy>,
}

fn code<T: Copy + Into<u32>>(v: Option<T>) -> u32 {
    v.map_or(0, Into::into)
}

/// Sets `field` and its presence bit when `value` is given.
fn put<T>(present: &mut u32, bit: u32, field: &mut T, value: Option<T>) {
    if let Some(v) = value {
        *present |= bit;
        *field = v;
    }
}

impl MemorySettings {
    pub(crate) fn to_wire(&self) -> WireMemorySpec {
        let mut s = WireMemorySpec::zeroed();
        s.mode = code(self.mode);
        s.storage = code(self.storage);
        s.read = code(self.read);
        s.fallback = code(self.fallback);
        s.reallocation = code(self.reallocation);
        s.jump = code(self.jump);
        let p = &mut s.present;
        put(p, SPEC_CAPACITY, &mut s.capacity, self.capacity);
        put(p, SPEC_MIN_ACTIVE, &mut s.min_active, self.min_active);
        put(p, SPEC_FOLDS, &mut s.folds, self.folds);
        put(p, SPEC_RADIUS, &mut s.radius, self.radius);
        put(
            p,
            SPEC_LEARNING_RATE,
            &mut s.learning_rate,
            self.learning_rate,
        );
        put(p, SPEC_NOVELTY, &mut s.novelty, self.novelty);
        put(p, SPEC_SEED, &mut s.seed, self.seed);
        put(p, SPEC_READ_GAIN, &mut s.read_gain, self.read_gain);
        put(p, SPEC_MIN_STEP, &mut s.min_step, self.min_step);
        put(p, SPEC_MAX_STEP, &mut s.max_step, self.max_step);
        put(p, SPEC_JOINT_COUNT, &mut s.joint_count, self.joints);
        let joints = self
            .joints
            .map_or(sdm_proto::DEFAULT_JOINT_COUNT as usize, |n| n as usize)
            .min(MAX_JOINTS);
        for j in 0..joints {
            let range = self
                .per_joint
                .get(j)
                .copied()
                .flatten()
                .or(self.joint_range);
            if let Some((min, max, resolution)) = range {
                s.fields[field::joint(j)] = WireField::new(min, max, resolution);
            }
        }
        s
    }

    pub(crate) fn from_wire(s: &WireMemorySpec) -> Self {
        let j = &s.fields[field::joint(0)];
        let per_joint = {
            let n = usize::try_from(s.joint_count).unwrap_or(0).min(MAX_JOINTS);
            let all: Vec<_> = (0..n)
                .map(|k| {
                    let f = &s.fields[field::joint(k)];
                    (!f.is_default()).then_some((f.min, f.max, f.resolution))
                })
                .collect();
            // Reported only when the joints differ: a common range is `joint_range`.
            if all.windows(2).all(|w| w[0] == w[1]) {
                Vec::new()
            } else {
                all
            }
        };
        Self {
            mode: s.mode().ok().flatten(),
            radius: s.get(SPEC_RADIUS, s.radius),
            capacity: s.get(SPEC_CAPACITY, s.capacity),
            min_active: s.get(SPEC_MIN_ACTIVE, s.min_active),
            novelty: s.get(SPEC_NOVELTY, s.novelty),
            learning_rate: s.get(SPEC_LEARNING_RATE, s.learning_rate),
            storage: s.storage().ok().flatten(),
            read: s.read_rule().ok().flatten(),
            fallback: s.fallback().ok().flatten(),
            reallocation: s.reallocation().ok().flatten(),
            seed: s.get(SPEC_SEED, s.seed),
            joints: s.get(SPEC_JOINT_COUNT, s.joint_count),
            // A common range is `joint_range`; joints that differ are `per_joint` (and then
            // there is no common range to report).
            joint_range: per_joint
                .is_empty()
                .then_some(j)
                .filter(|j| !j.is_default())
                .map(|j| (j.min, j.max, j.resolution)),
            per_joint,
            folds: s.get(SPEC_FOLDS, s.folds),
            read_gain: s.get(SPEC_READ_GAIN, s.read_gain),
            min_step: s.get(SPEC_MIN_STEP, s.min_step),
            max_step: s.get(SPEC_MAX_STEP, s.max_step),
            jump: s.jump_policy().ok().flatten(),
        }
    }
}

/// Statistics of one memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Stats {
    /// Hard locations in use.
    pub locations: u64,
    /// Most hard locations.
    pub capacity: u64,
    /// Writes (state pairs) applied.
    pub writes: u64,
    /// Predictions answered since the daemon loaded the memory.
    pub predictions: u64,
    /// Stream samples received.
    pub stream_samples: u64,
    /// Gaps detected in streams (runs of missing samples).
    pub stream_gaps: u64,
    /// Samples missing in all gaps.
    pub stream_lost: u64,
    /// Requests and samples refused with an error.
    pub errors_refused: u64,
    /// Log records not yet covered by a snapshot.
    pub wal_records: u64,
    /// Sequence number of the last applied state.
    pub applied_seq: u64,
    /// Sequence number of the last durable state.
    pub durable_seq: u64,
    /// Sequence number the latest snapshot covers.
    pub snapshot_seq: u64,
    /// Approximate bytes held by the locations.
    pub memory_bytes: u64,
    /// Address width in bits (binary, sum-code); 0 for arithmetic.
    pub address_bits: u32,
    /// Client connections on the memory's service.
    pub clients: u32,
    /// Publishers on the memory's stream.
    pub publishers: u32,
    /// Time since the memory was loaded.
    pub uptime: Duration,
    /// Serving, or failed (its storage failed; it refuses all work until the daemon restarts).
    pub state: Option<MemoryState>,
    /// Streamed states absorbed by stream conditioning (not lost: counted).
    pub merged: u64,
    /// Re-sent samples dropped because they had been applied before a daemon restart.
    pub duplicates: u64,
    /// Stream samples refused.
    pub stream_refused: u64,
    /// Snapshots that failed (each retried).
    pub snapshot_failures: u64,
    /// The jump limit in force (`None` before there is data to derive it from).
    pub max_step_limit: Option<f64>,
    /// `Some` if the memory is a read-only replica of a leader's (`sdmd --follow`).
    pub replica: Option<ReplicaStats>,
    /// Effective settings. A setting that follows the data reads `None` here; its value in
    /// force is in `effective`.
    pub settings: MemorySettings,
    /// The scale-dependent settings in force and where each came from (DESIGN §14).
    pub effective: EffectiveSettings,
}

/// Where a setting's value in force came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SettingSource {
    /// Given when the memory was created.
    Set,
    /// Derived from the take the memory's scale came from.
    Derived,
    /// To be derived, but the memory has not learnt a take yet: the provisional default
    /// (the jump limit: none yet).
    Provisional,
}

impl SettingSource {
    /// The name `sdmctl stats` and Python's `stats()` print.
    pub fn name(self) -> &'static str {
        match self {
            SettingSource::Set => "set",
            SettingSource::Derived => "derived",
            SettingSource::Provisional => "provisional",
        }
    }
}

/// One setting in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effective {
    /// Its value in the mode's unit (`None`: no jump limit yet).
    pub value: Option<f64>,
    /// Where it came from.
    pub source: SettingSource,
}

/// The size of the take a memory derived its settings from.
#[derive(Debug, Clone, PartialEq)]
pub struct TakeScale {
    /// The take's seq_id.
    pub seq_id: u32,
    /// Its states.
    pub states: u32,
    /// Its range per joint (largest minus smallest), degrees.
    pub extent: Vec<f64>,
}

/// The settings whose value depends on the size of the data, in force.
#[derive(Debug, Clone, PartialEq)]
pub struct EffectiveSettings {
    /// Activation radius, in the mode's unit.
    pub radius: Effective,
    /// Stream conditioning step.
    pub min_step: Effective,
    /// Jump limit (derived from the transitions written unless set).
    pub max_step: Effective,
    /// The first joint's quantisation step, degrees (binary and sum-code; every joint's is
    /// in the memory's fields). Derived where nothing counted in levels was given.
    pub resolution: Effective,
    /// The memory's scale, once it has learnt a take (`None` also when nothing is derived).
    pub scale: Option<TakeScale>,
}

impl EffectiveSettings {
    /// Whether the memory writes each state only at its own address (its radius follows the
    /// data, so the radius is the read's), not into every location within the radius as
    /// the paper does (its radius was given). LAYOUT.md, "A derived radius is the read's".
    pub fn writes_locally(&self) -> bool {
        self.radius.source != SettingSource::Set
    }

    /// The name `sdmctl stats` and Python's `stats()` give the write: `local` or `radius`.
    pub fn write_name(&self) -> &'static str {
        if self.writes_locally() {
            "local"
        } else {
            "radius"
        }
    }

    fn from_wire(s: &WireStats) -> Self {
        let scaled = s.scale_states > 0;
        let source = |bit: u32| match (s.derived & bit != 0, scaled) {
            (false, _) => SettingSource::Set,
            (true, true) => SettingSource::Derived,
            (true, false) => SettingSource::Provisional,
        };
        let limit = defined(s.max_step_limit);
        Self {
            radius: Effective {
                value: Some(s.spec.radius),
                source: source(SPEC_RADIUS),
            },
            min_step: Effective {
                value: Some(s.spec.min_step),
                source: source(SPEC_MIN_STEP),
            },
            max_step: Effective {
                value: limit,
                source: match (s.derived & SPEC_MAX_STEP != 0, limit) {
                    (false, _) => SettingSource::Set,
                    (true, Some(_)) => SettingSource::Derived,
                    (true, None) => SettingSource::Provisional,
                },
            },
            resolution: Effective {
                value: Some(s.spec.fields[field::joint(0)].resolution),
                source: source(DERIVED_RESOLUTION),
            },
            scale: scaled.then(|| {
                let joints = match s.spec.joint_count {
                    0 => s.scale_extent.len(),
                    n => (n as usize).min(s.scale_extent.len()),
                };
                TakeScale {
                    seq_id: s.scale_seq_id,
                    states: s.scale_states,
                    extent: s.scale_extent[..joints].to_vec(),
                }
            }),
        }
    }
}

/// How far a replica is behind its leader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplicaStats {
    /// The leader's newest durable log record the replica knows of.
    pub leader_seq: u64,
    /// Records the leader has and the replica has not applied yet
    /// (`leader_seq - applied_seq`).
    pub behind: u64,
    /// When the replica last heard from its leader (ms since the Unix epoch); 0 = never.
    pub leader_unix_ms: u64,
}

impl ReplicaStats {
    /// Whether its leader was heard within the last 3 s
    /// ([`LEADER_SILENT_MS`](sdm_proto::replication::LEADER_SILENT_MS)): a heartbeat comes
    /// every 250 ms, so a silent leader is not reached.
    pub fn connected(&self) -> bool {
        self.last_heard()
            .is_some_and(|d| d < Duration::from_millis(sdm_proto::replication::LEADER_SILENT_MS))
    }

    /// How long ago the replica last heard from its leader (`None`: never).
    pub fn last_heard(&self) -> Option<Duration> {
        if self.leader_unix_ms == 0 {
            return None;
        }
        let now = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX));
        Some(Duration::from_millis(
            now.saturating_sub(self.leader_unix_ms),
        ))
    }
}

impl Stats {
    /// Whether a prediction with [`MeanDistance::Auto`] (the default) gets the average
    /// distance: always in binary and sum-code memories, in arithmetic memories while they
    /// hold at most [`MEAN_DISTANCE_EXACT_LIMIT`](sdm_proto::MEAN_DISTANCE_EXACT_LIMIT)
    /// locations (beyond, only with [`MeanDistance::Always`]).
    pub fn mean_distance_by_default(&self) -> bool {
        self.settings.mode != Some(Mode::Arithmetic)
            || self.locations <= sdm_proto::MEAN_DISTANCE_EXACT_LIMIT
    }

    pub(crate) fn from_wire(s: &WireStats) -> Self {
        Self {
            locations: s.locations,
            capacity: s.capacity,
            writes: s.writes,
            predictions: s.predictions,
            stream_samples: s.stream_samples,
            stream_gaps: s.stream_gaps,
            stream_lost: s.stream_lost,
            errors_refused: s.errors_refused,
            wal_records: s.wal_records,
            applied_seq: s.applied_seq,
            durable_seq: s.durable_seq,
            snapshot_seq: s.snapshot_seq,
            memory_bytes: s.memory_bytes,
            address_bits: s.address_bits,
            clients: s.clients,
            publishers: s.publishers,
            uptime: Duration::from_millis(s.uptime_ms),
            state: MemoryState::try_from(s.state).ok(),
            merged: s.merged,
            duplicates: s.duplicates,
            stream_refused: s.stream_refused,
            snapshot_failures: s.snapshot_failures,
            max_step_limit: defined(s.max_step_limit),
            replica: (s.role == sdm_proto::MEMORY_ROLE_REPLICA).then(|| ReplicaStats {
                leader_seq: s.leader_seq,
                behind: s.leader_seq.saturating_sub(s.applied_seq),
                leader_unix_ms: s.leader_unix_ms,
            }),
            settings: MemorySettings::from_wire(&s.spec),
            effective: EffectiveSettings::from_wire(s),
        }
    }
}

/// What a daemon says about itself.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DaemonInfo {
    /// The daemon's package version.
    pub version: String,
    /// Its process id.
    pub pid: u32,
    /// Memories served.
    pub memories: u32,
    /// Time since it started.
    pub uptime: Duration,
    /// Requests answered.
    pub requests: u64,
    /// Requests and samples refused.
    pub errors_refused: u64,
    /// Client connections on all its services.
    pub clients: u32,
    /// `ready`, `shutting-down`, or `not-connected` (a follower that has not heard from
    /// its leader for 3 s, or never: [`leader_silent`](Self::leader_silent) says how long).
    pub state: String,
    /// Memories in the failed state.
    pub memories_failed: u32,
    /// The daemon's memory budget (all memories at full capacity), in bytes.
    pub budget_bytes: u64,
    /// The part of the budget its memories take.
    pub committed_bytes: u64,
    /// A follower: how long since it last heard from its leader (since it started if it
    /// never has). Zero on a daemon that follows no leader.
    pub leader_silent: Duration,
}

impl DaemonInfo {
    pub(crate) fn from_wire(i: &WireInfo) -> Self {
        Self {
            version: i.daemon_version_str().into_owned(),
            pid: i.pid,
            memories: i.memories,
            uptime: Duration::from_millis(i.uptime_ms),
            requests: i.requests,
            errors_refused: i.errors_refused,
            clients: i.clients,
            state: DaemonState::try_from(i.state)
                .map_or_else(|_| "unknown".to_owned(), |s| s.name().to_owned()),
            memories_failed: i.memories_failed,
            budget_bytes: i.budget_bytes,
            committed_bytes: i.committed_bytes,
            leader_silent: Duration::from_millis(u64::from(i.leader_silent_ms)),
        }
    }
}

/// What a client's stream holds back, from [`Client::stream_queue`](crate::Client::stream_queue).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct StreamQueue {
    /// Samples no daemon has taken yet (none is running, it is paused, or its buffer is
    /// full); sent, in order, as soon as one takes them.
    pub undelivered: usize,
    /// Samples not yet confirmed by a flush (the undelivered ones included): sent again if
    /// the daemon restarts before confirming them.
    pub unconfirmed: usize,
    /// The most the client holds; one more sample is
    /// [`StreamError::Backlog`](crate::StreamError::Backlog).
    pub limit: usize,
}

/// What became of a stream's samples, as its flush reports them: samples that never reached
/// the daemon and samples it refused, with the first reasons.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct StreamReport {
    /// Samples that never arrived.
    pub missing: u64,
    /// The first missing ranges of `stream_seq` numbers, inclusive.
    pub missing_ranges: Vec<(u64, u64)>,
    /// Samples that arrived and were refused.
    pub refused: u64,
    /// The `stream_seq` numbers of the first refused samples.
    pub refused_samples: Vec<u64>,
    /// Samples applied since the previous report.
    pub applied: u64,
    /// The `stream_seq` the daemon expects next (with
    /// [`ErrorCode::ResendNeeded`](crate::ErrorCode::ResendNeeded): the first to send again).
    pub next_seq: u64,
    /// The daemon's explanation (the first reasons).
    pub message: String,
}

impl StreamReport {
    pub(crate) fn from_wire(r: &WireStreamReport, message: String) -> Self {
        Self {
            missing: r.missing,
            missing_ranges: r.ranges().iter().map(|[a, b]| (*a, *b)).collect(),
            refused: r.refused,
            refused_samples: r.refused_seqs().to_vec(),
            applied: r.applied,
            next_seq: r.next_seq,
            message,
        }
    }
}
