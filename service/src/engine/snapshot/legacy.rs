//! The snapshot formats before the current one, frozen: format 4 (joint counts, no derived
//! resolution), and before joint counts (1 to 3) six joints everywhere, twelve datum
//! fields. Each loads as the memory it was.

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::super::config::{
    Derive, Fallback, FieldRange, JumpPolicy, MemoryConfig, Mode, Read, Reallocation, Storage,
};
use super::super::memory::History;
use super::super::scale::Scale;
use super::super::state::{DATUM_FIELDS, DEFAULT_JOINTS, MAX_JOINTS, POSE_START, State};
use super::super::store::{Addresses, Data, Store};
use super::super::stream::{Steps, Stream};
use super::{FoldImage, SNAPSHOT_FORMAT, SNAPSHOT_MAGIC, Snapshot};

/// Which settings followed the data, as formats 3 and 4 stored it: no resolution was
/// derived before format 5.
#[derive(Serialize, Deserialize)]
struct DeriveV4 {
    radius: bool,
    min_step: bool,
}

impl DeriveV4 {
    fn upgrade(self) -> Derive {
        Derive {
            radius: self.radius,
            min_step: self.min_step,
            resolution: false,
        }
    }
}

/// The configuration as format 4 stored it.
#[derive(Serialize, Deserialize)]
struct ConfigV4 {
    mode: Mode,
    radius: f64,
    capacity: u32,
    min_active: u32,
    novelty: Option<f64>,
    reallocation: Reallocation,
    learning_rate: f64,
    storage: Storage,
    read: Read,
    fallback: Fallback,
    joints: u32,
    fields: [FieldRange; DATUM_FIELDS],
    seed: u64,
    folds: u32,
    read_gain: f64,
    min_step: f64,
    max_step: Option<f64>,
    jump: JumpPolicy,
    derive: DeriveV4,
}

/// Format 4: format 3 with joint counts; the same as format 5 but for its configuration.
#[derive(Serialize, Deserialize)]
pub(super) struct SnapshotV4 {
    magic: u32,
    format: u32,
    config: ConfigV4,
    folds: Vec<FoldImage>,
    streams: Vec<(u32, Stream)>,
    ended: Vec<(u32, u32)>,
    scale: Option<Scale>,
}

impl SnapshotV4 {
    /// The same memory in the current format: its resolution as it was.
    pub(super) fn upgrade(self) -> Snapshot {
        let c = self.config;
        Snapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            config: MemoryConfig {
                mode: c.mode,
                radius: c.radius,
                capacity: c.capacity,
                min_active: c.min_active,
                novelty: c.novelty,
                reallocation: c.reallocation,
                learning_rate: c.learning_rate,
                storage: c.storage,
                read: c.read,
                fallback: c.fallback,
                joints: c.joints,
                fields: c.fields,
                seed: c.seed,
                folds: c.folds,
                read_gain: c.read_gain,
                min_step: c.min_step,
                max_step: c.max_step,
                jump: c.jump,
                derive: c.derive.upgrade(),
            },
            folds: self.folds,
            streams: self.streams,
            ended: self.ended,
            scale: self.scale,
        }
    }
}

/// A memory as format 4 wrote it (for the test that loads format 4).
#[cfg(test)]
pub(super) fn v4_of(m: &super::super::memory::Memory) -> SnapshotV4 {
    let c = &m.config;
    let fold = |f: &super::super::memory::Memory| FoldImage {
        store: f.store.clone(),
        rng: f.rng.clone(),
        tick: f.tick,
        history: f.history,
        steps: f.steps.clone(),
    };
    SnapshotV4 {
        magic: SNAPSHOT_MAGIC,
        format: 4,
        config: ConfigV4 {
            mode: c.mode,
            radius: c.radius,
            capacity: c.capacity,
            min_active: c.min_active,
            novelty: c.novelty,
            reallocation: c.reallocation,
            learning_rate: c.learning_rate,
            storage: c.storage,
            read: c.read,
            fallback: c.fallback,
            joints: c.joints,
            fields: c.fields,
            seed: c.seed,
            folds: c.folds,
            read_gain: c.read_gain,
            min_step: c.min_step,
            max_step: c.max_step,
            jump: c.jump,
            derive: DeriveV4 {
                radius: c.derive.radius,
                min_step: c.derive.min_step,
            },
        },
        folds: std::iter::once(m).chain(&m.folds).map(fold).collect(),
        streams: m.streams.iter().map(|(&id, s)| (id, s.clone())).collect(),
        ended: m.ended.to_vec(),
        scale: m.scale,
    }
}

/// Joints of every memory before format 4.
const J: usize = DEFAULT_JOINTS;
/// Datum fields before format 4.
const F: usize = J + 6;

/// The fields of a six-joint memory, in the datum order of format 4 (the two unused joint
/// slots take the default range: they are not used, but a configuration validates them).
fn widen_fields(old: [FieldRange; F]) -> [FieldRange; DATUM_FIELDS] {
    let mut fields = super::super::config::DEFAULT_FIELDS;
    fields[..J].copy_from_slice(&old[..J]);
    fields[POSE_START..].copy_from_slice(&old[J..]);
    fields
}

/// A datum row of twelve, in the datum order of format 4 (unused slots zero).
fn widen_row<T: Copy + Default>(old: &[T; F]) -> [T; DATUM_FIELDS] {
    let mut row = [T::default(); DATUM_FIELDS];
    row[..J].copy_from_slice(&old[..J]);
    row[POSE_START..].copy_from_slice(&old[J..]);
    row
}

/// Six columns of addresses and two of zeros, as format 4 keeps a six-joint memory's.
fn widen_columns<T: Clone + Default>(old: [Vec<T>; J]) -> [Vec<T>; MAX_JOINTS] {
    let n = old.first().map_or(0, Vec::len);
    let mut old = old.into_iter();
    std::array::from_fn(|f| match old.next() {
        Some(col) if f < J => col,
        _ => vec![T::default(); n],
    })
}

/// A state as formats 1–3 stored it.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub(super) struct StateV3 {
    seq_id: u32,
    index: u32,
    joints: [f64; J],
    pose: [f64; 6],
}

impl StateV3 {
    fn widen(self) -> State {
        State::new(self.seq_id, self.index, self.joints, self.pose)
    }

    #[cfg(test)]
    pub(super) fn narrow(s: &State) -> Self {
        let mut joints = [0.0; J];
        joints.copy_from_slice(&s.joints[..J]);
        Self {
            seq_id: s.seq_id,
            index: s.index,
            joints,
            pose: s.pose,
        }
    }
}

/// Addresses as formats 1–3 stored them.
#[derive(Debug, Clone, Serialize, Deserialize)]
enum AddressesV3 {
    Real([Vec<f64>; J]),
    Levels([Vec<u16>; J]),
}

/// Data as formats 1–3 stored them.
#[derive(Debug, Clone, Serialize, Deserialize)]
enum DataV3 {
    Real(Vec<[f64; F]>),
    Levels(Vec<[u16; F]>),
    Counters { stride: usize, counters: Vec<i8> },
}

/// The hard locations as formats 1–3 stored them.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(super) struct StoreV3 {
    addr: AddressesV3,
    data: DataV3,
    seq: Vec<u32>,
    index: Vec<u32>,
    last_used: Vec<u64>,
}

impl StoreV3 {
    fn widen(self) -> Store {
        Store {
            addr: match self.addr {
                AddressesV3::Real(c) => Addresses::Real(widen_columns(c)),
                AddressesV3::Levels(c) => Addresses::Levels(widen_columns(c)),
            },
            data: match self.data {
                DataV3::Real(rows) => Data::Real(rows.iter().map(widen_row).collect()),
                DataV3::Levels(rows) => Data::Levels(rows.iter().map(widen_row).collect()),
                DataV3::Counters { stride, counters } => Data::Counters { stride, counters },
            },
            seq: self.seq,
            index: self.index,
            last_used: self.last_used,
        }
    }

    /// A six-joint store as the earlier formats wrote it (for the tests that write them).
    #[cfg(test)]
    pub(super) fn narrow(s: &Store) -> Self {
        let six =
            |c: &[Vec<f64>; MAX_JOINTS]| -> [Vec<f64>; J] { std::array::from_fn(|f| c[f].clone()) };
        let six_levels =
            |c: &[Vec<u16>; MAX_JOINTS]| -> [Vec<u16>; J] { std::array::from_fn(|f| c[f].clone()) };
        fn row<T: Copy + Default>(r: &[T; DATUM_FIELDS]) -> [T; F] {
            let mut out = [T::default(); F];
            out[..J].copy_from_slice(&r[..J]);
            out[J..].copy_from_slice(&r[POSE_START..]);
            out
        }
        Self {
            addr: match &s.addr {
                Addresses::Real(c) => AddressesV3::Real(six(c)),
                Addresses::Levels(c) => AddressesV3::Levels(six_levels(c)),
            },
            data: match &s.data {
                Data::Real(rows) => DataV3::Real(rows.iter().map(row).collect()),
                Data::Levels(rows) => DataV3::Levels(rows.iter().map(row).collect()),
                Data::Counters { stride, counters } => DataV3::Counters {
                    stride: *stride,
                    counters: counters.clone(),
                },
            },
            seq: s.seq.clone(),
            index: s.index.clone(),
            last_used: s.last_used.clone(),
        }
    }
}

/// One fold as format 2 and 3 stored it.
#[derive(Serialize, Deserialize)]
struct FoldImageV3 {
    store: StoreV3,
    rng: ChaCha8Rng,
    tick: u64,
    history: History,
    steps: Steps,
}

/// An open sequence as format 3 stored it.
#[derive(Serialize, Deserialize)]
struct StreamV3 {
    kept: Vec<StateV3>,
    pending: Option<StateV3>,
    held: Vec<StateV3>,
}

/// The scale as format 3 stored it.
#[derive(Serialize, Deserialize)]
struct ScaleV3 {
    extent: [f64; J],
    seq_id: u32,
    states: u32,
}

/// The configuration as format 3 stored it.
#[derive(Serialize, Deserialize)]
struct ConfigV3 {
    mode: Mode,
    radius: f64,
    capacity: u32,
    min_active: u32,
    novelty: Option<f64>,
    reallocation: Reallocation,
    learning_rate: f64,
    storage: Storage,
    read: Read,
    fallback: Fallback,
    fields: [FieldRange; F],
    seed: u64,
    folds: u32,
    read_gain: f64,
    min_step: f64,
    max_step: Option<f64>,
    jump: JumpPolicy,
    derive: DeriveV4,
}

/// Format 3: format 2 and the settings that follow the data (DESIGN §14).
#[derive(Serialize, Deserialize)]
pub(super) struct SnapshotV3 {
    magic: u32,
    format: u32,
    config: ConfigV3,
    folds: Vec<FoldImageV3>,
    streams: Vec<(u32, StreamV3)>,
    ended: Vec<(u32, u32)>,
    scale: Option<ScaleV3>,
}

impl SnapshotV3 {
    /// The same memory in the current format: six joints.
    pub(super) fn upgrade(self) -> Snapshot {
        let c = self.config;
        Snapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            config: MemoryConfig {
                mode: c.mode,
                radius: c.radius,
                capacity: c.capacity,
                min_active: c.min_active,
                novelty: c.novelty,
                reallocation: c.reallocation,
                learning_rate: c.learning_rate,
                storage: c.storage,
                read: c.read,
                fallback: c.fallback,
                joints: J as u32,
                fields: widen_fields(c.fields),
                seed: c.seed,
                folds: c.folds,
                read_gain: c.read_gain,
                min_step: c.min_step,
                max_step: c.max_step,
                jump: c.jump,
                derive: c.derive.upgrade(),
            },
            folds: self
                .folds
                .into_iter()
                .map(|f| FoldImage {
                    store: f.store.widen(),
                    rng: f.rng,
                    tick: f.tick,
                    history: f.history,
                    steps: f.steps,
                })
                .collect(),
            streams: self
                .streams
                .into_iter()
                .map(|(id, s)| {
                    (
                        id,
                        Stream {
                            kept: s.kept.into_iter().map(StateV3::widen).collect(),
                            pending: s.pending.map(StateV3::widen),
                            held: s.held.into_iter().map(StateV3::widen).collect(),
                        },
                    )
                })
                .collect(),
            ended: self.ended,
            scale: self.scale.map(|s| Scale {
                extent: super::super::state::pad(&s.extent),
                seq_id: s.seq_id,
                states: s.states,
            }),
        }
    }
}

/// Format 2, frozen: its configuration had no derived settings, its open sequences no
/// held states.
#[derive(Serialize, Deserialize)]
pub(super) struct SnapshotV2 {
    magic: u32,
    format: u32,
    config: ConfigV2,
    folds: Vec<FoldImageV3>,
    streams: Vec<(u32, StreamV2)>,
    ended: Vec<(u32, u32)>,
}

/// The configuration as format 2 stored it.
#[derive(Serialize, Deserialize)]
struct ConfigV2 {
    mode: Mode,
    radius: f64,
    capacity: u32,
    min_active: u32,
    novelty: Option<f64>,
    reallocation: Reallocation,
    learning_rate: f64,
    storage: Storage,
    read: Read,
    fallback: Fallback,
    fields: [FieldRange; F],
    seed: u64,
    folds: u32,
    read_gain: f64,
    min_step: f64,
    max_step: Option<f64>,
    jump: JumpPolicy,
}

/// An open sequence as format 2 stored it.
#[derive(Serialize, Deserialize)]
struct StreamV2 {
    kept: Vec<StateV3>,
    pending: Option<StateV3>,
}

impl SnapshotV2 {
    /// The same memory in format 3: every setting as given (nothing derived), no scale.
    pub(super) fn upgrade(self) -> SnapshotV3 {
        let c = self.config;
        SnapshotV3 {
            magic: SNAPSHOT_MAGIC,
            format: 3,
            config: ConfigV3 {
                mode: c.mode,
                radius: c.radius,
                capacity: c.capacity,
                min_active: c.min_active,
                novelty: c.novelty,
                reallocation: c.reallocation,
                learning_rate: c.learning_rate,
                storage: c.storage,
                read: c.read,
                fallback: c.fallback,
                fields: c.fields,
                seed: c.seed,
                folds: c.folds,
                read_gain: c.read_gain,
                min_step: c.min_step,
                max_step: c.max_step,
                jump: c.jump,
                derive: DeriveV4 {
                    radius: false,
                    min_step: false,
                },
            },
            folds: self.folds,
            streams: self
                .streams
                .into_iter()
                .map(|(id, st)| {
                    (
                        id,
                        StreamV3 {
                            kept: st.kept,
                            pending: st.pending,
                            held: Vec::new(),
                        },
                    )
                })
                .collect(),
            ended: self.ended,
            scale: None,
        }
    }
}

/// The configuration as format 1 stored it: frozen, never to change. (Serialize only so
/// that the tests can write format-1 bytes.)
#[derive(Serialize, Deserialize)]
pub(super) struct ConfigV1 {
    pub(super) mode: Mode,
    pub(super) radius: f64,
    pub(super) capacity: u32,
    pub(super) min_active: u32,
    pub(super) novelty: Option<f64>,
    pub(super) reallocation: Reallocation,
    pub(super) learning_rate: f64,
    pub(super) storage: Storage,
    pub(super) read: Read,
    pub(super) fallback: Fallback,
    pub(super) fields: [FieldRange; F],
    pub(super) seed: u64,
}

/// The history as format 1 stored it.
#[derive(Serialize, Deserialize)]
pub(super) struct HistoryV1 {
    pub(super) writes: u64,
    pub(super) allocations: u64,
    pub(super) reallocations: u64,
}

/// Format 1, as the first engine wrote it.
#[derive(Serialize, Deserialize)]
pub(super) struct SnapshotV1 {
    pub(super) magic: u32,
    pub(super) format: u32,
    pub(super) config: ConfigV1,
    pub(super) store: StoreV3,
    pub(super) rng: ChaCha8Rng,
    pub(super) tick: u64,
    pub(super) streams: Vec<StateV3>,
    pub(super) history: HistoryV1,
}

impl SnapshotV1 {
    /// The same memory in format 3: one fold, no conditioning, the paper's read, a jump
    /// limit derived from the data and only flagged — the behaviour it had (a format-1
    /// memory never flagged; its histogram starts empty, so it flags nothing until it
    /// learns again).
    pub(super) fn upgrade(self) -> SnapshotV3 {
        let c = self.config;
        SnapshotV3 {
            magic: SNAPSHOT_MAGIC,
            format: 3,
            config: ConfigV3 {
                mode: c.mode,
                radius: c.radius,
                capacity: c.capacity,
                min_active: c.min_active,
                novelty: c.novelty,
                reallocation: c.reallocation,
                learning_rate: c.learning_rate,
                storage: c.storage,
                read: c.read,
                fallback: c.fallback,
                fields: c.fields,
                seed: c.seed,
                folds: 1,
                read_gain: 0.0,
                min_step: 0.0,
                max_step: None,
                jump: JumpPolicy::Flag,
                derive: DeriveV4 {
                    radius: false,
                    min_step: false,
                },
            },
            folds: vec![FoldImageV3 {
                store: self.store,
                rng: self.rng,
                tick: self.tick,
                history: History {
                    writes: self.history.writes,
                    allocations: self.history.allocations,
                    reallocations: self.history.reallocations,
                    merged: 0,
                },
                steps: Steps::default(),
            }],
            streams: self
                .streams
                .into_iter()
                .map(|s| {
                    (
                        s.seq_id,
                        StreamV3 {
                            kept: vec![s],
                            pending: None,
                            held: Vec::new(),
                        },
                    )
                })
                .collect(),
            ended: Vec::new(),
            scale: None,
        }
    }
}

/// Fields of a six-joint configuration in the order formats 1–3 stored them.
#[cfg(test)]
pub(super) fn narrow_fields(f: &[FieldRange; DATUM_FIELDS]) -> [FieldRange; F] {
    let mut out = [f[0]; F];
    out[..J].copy_from_slice(&f[..J]);
    out[J..].copy_from_slice(&f[POSE_START..]);
    out
}

/// A six-joint memory as format 3 wrote it (for the test that loads format 3).
#[cfg(test)]
pub(super) fn v3_of(m: &super::super::memory::Memory) -> SnapshotV3 {
    let c = &m.config;
    let fold = |f: &super::super::memory::Memory| FoldImageV3 {
        store: StoreV3::narrow(&f.store),
        rng: f.rng.clone(),
        tick: f.tick,
        history: f.history,
        steps: f.steps.clone(),
    };
    SnapshotV3 {
        magic: SNAPSHOT_MAGIC,
        format: 3,
        config: ConfigV3 {
            mode: c.mode,
            radius: c.radius,
            capacity: c.capacity,
            min_active: c.min_active,
            novelty: c.novelty,
            reallocation: c.reallocation,
            learning_rate: c.learning_rate,
            storage: c.storage,
            read: c.read,
            fallback: c.fallback,
            fields: narrow_fields(&c.fields),
            seed: c.seed,
            folds: c.folds,
            read_gain: c.read_gain,
            min_step: c.min_step,
            max_step: c.max_step,
            jump: c.jump,
            derive: DeriveV4 {
                radius: c.derive.radius,
                min_step: c.derive.min_step,
            },
        },
        folds: std::iter::once(m).chain(&m.folds).map(fold).collect(),
        streams: m
            .streams
            .iter()
            .map(|(&id, s)| {
                (
                    id,
                    StreamV3 {
                        kept: s.kept.iter().map(StateV3::narrow).collect(),
                        pending: s.pending.as_ref().map(StateV3::narrow),
                        held: s.held.iter().map(StateV3::narrow).collect(),
                    },
                )
            })
            .collect(),
        ended: m.ended.to_vec(),
        scale: m.scale.map(|s| ScaleV3 {
            extent: std::array::from_fn(|j| s.extent[j]),
            seq_id: s.seq_id,
            states: s.states,
        }),
    }
}
