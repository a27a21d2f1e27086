//! The memory as bytes: the current snapshot format (5) and the earlier ones (4, 3, 2 and
//! 1, in `legacy`), which still load as the memories they were.

mod legacy;

use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::config::MemoryConfig;
use super::memory::{History, Memory, SnapshotError};
use super::scale::Scale;
use super::store::{Addresses, Data, Store};
use super::stream::{Ended, Steps, Stream};
use legacy::{SnapshotV1, SnapshotV2, SnapshotV3, SnapshotV4};

const SNAPSHOT_MAGIC: u32 = 0x5344_4d31; // "SDM1"
/// Format 5: format 4 with a resolution that may follow the data ([`super::Derive`]).
const SNAPSHOT_FORMAT: u32 = 5;
/// Format 4: format 3 with the memory's joint count (DESIGN §16), and every state, address
/// and datum with all [`super::state::MAX_JOINTS`] joint slots.
const SNAPSHOT_FORMAT_V4: u32 = 4;
/// Format 3: format 2 and the settings that follow the data (DESIGN §14): which are
/// derived, the memory's scale, and the states held while it waits for its first take.
const SNAPSHOT_FORMAT_V3: u32 = 3;
/// Format 2: folds, conditioning state, the ended-sequence table and the transition-length
/// histogram, and a configuration with the settings of DESIGN §8–9.
const SNAPSHOT_FORMAT_V2: u32 = 2;
/// The format of the first engine (one fold, no conditioning).
const SNAPSHOT_FORMAT_V1: u32 = 1;

/// The part every format begins with.
#[derive(Deserialize)]
struct Header {
    magic: u32,
    format: u32,
}

/// One fold's stored state.
#[derive(Serialize, Deserialize)]
struct FoldImage {
    store: Store,
    rng: ChaCha8Rng,
    tick: u64,
    history: History,
    steps: Steps,
}

/// Format 5, the current one.
#[derive(Serialize, Deserialize)]
struct Snapshot {
    magic: u32,
    format: u32,
    config: MemoryConfig,
    /// Fold 1 first.
    folds: Vec<FoldImage>,
    streams: Vec<(u32, Stream)>,
    ended: Vec<(u32, u32)>,
    scale: Option<Scale>,
}

impl Memory {
    /// The whole memory as bytes (serde + bincode 2): configuration, every fold's locations
    /// and RNG state, open sequences with their conditioning state, the ended-sequence table
    /// and the histories.
    pub fn to_bytes(&self) -> Result<Vec<u8>, SnapshotError> {
        let image = |m: &Memory| FoldImage {
            store: m.store.clone(),
            rng: m.rng.clone(),
            tick: m.tick,
            history: m.history,
            steps: m.steps.clone(),
        };
        let snapshot = Snapshot {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT,
            config: self.config.clone(),
            folds: std::iter::once(self)
                .chain(&self.folds)
                .map(image)
                .collect(),
            streams: self
                .streams
                .iter()
                .map(|(&id, s)| (id, s.clone()))
                .collect(),
            ended: self.ended.to_vec(),
            scale: self.scale,
        };
        Ok(bincode::serde::encode_to_vec(
            &snapshot,
            bincode::config::standard(),
        )?)
    }

    /// A memory from [`Memory::to_bytes`] (format 5), from format 4 (its resolution as
    /// given), from the six-joint formats before it
    /// (3 and 2), or from the first engine's snapshots (format 1, loaded with the settings
    /// that reproduce its behaviour); damaged or inconsistent bytes give an error.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, SnapshotError> {
        let standard = bincode::config::standard();
        let (header, _): (Header, usize) = bincode::serde::decode_from_slice(bytes, standard)?;
        if header.magic != SNAPSHOT_MAGIC {
            return Err(SnapshotError::Format(header.format));
        }
        let s = match header.format {
            SNAPSHOT_FORMAT => bincode::serde::decode_from_slice::<Snapshot, _>(bytes, standard)?.0,
            SNAPSHOT_FORMAT_V4 => {
                bincode::serde::decode_from_slice::<SnapshotV4, _>(bytes, standard)?
                    .0
                    .upgrade()
            }
            SNAPSHOT_FORMAT_V3 => {
                bincode::serde::decode_from_slice::<SnapshotV3, _>(bytes, standard)?
                    .0
                    .upgrade()
            }
            SNAPSHOT_FORMAT_V2 => {
                bincode::serde::decode_from_slice::<SnapshotV2, _>(bytes, standard)?
                    .0
                    .upgrade()
                    .upgrade()
            }
            SNAPSHOT_FORMAT_V1 => {
                bincode::serde::decode_from_slice::<SnapshotV1, _>(bytes, standard)?
                    .0
                    .upgrade()
                    .upgrade()
            }
            other => return Err(SnapshotError::Format(other)),
        };
        let mut memory = Memory::new(s.config)?;
        if s.folds.len() != memory.config.folds as usize {
            return Err(SnapshotError::Inconsistent(
                "the number of folds does not match the configuration",
            ));
        }
        let mut images = s.folds.into_iter();
        if let Some(first) = images.next() {
            load_fold(&mut memory, first)?;
        }
        for (fold, image) in memory.folds.iter_mut().zip(images) {
            load_fold(fold, image)?;
        }
        let folds = memory.config.folds as usize;
        let awaits = memory.config.derive.any() && s.scale.is_none();
        if !memory.config.derive.any() && s.scale.is_some() {
            return Err(SnapshotError::Inconsistent(
                "a scale in a memory that derives nothing",
            ));
        }
        for (id, stream) in &s.streams {
            let ordered = stream.kept.windows(2).all(|w| w[0].index > w[1].index)
                && stream.held.windows(2).all(|w| w[0].index < w[1].index);
            let above = match (&stream.pending, stream.kept.first()) {
                (Some(p), Some(k)) => p.index > k.index,
                (None, Some(_)) => true,
                (_, None) => stream.pending.is_none() && !stream.held.is_empty(),
            };
            let held_above = match (
                stream.held.first(),
                stream.pending.as_ref().or(stream.kept.first()),
            ) {
                (Some(h), Some(last)) => h.index > last.index,
                _ => true,
            };
            if stream.kept.len() > folds
                || !ordered
                || !above
                || !held_above
                || (!awaits && !stream.held.is_empty())
                || stream
                    .kept
                    .iter()
                    .chain(&stream.pending)
                    .chain(&stream.held)
                    .any(|st| st.seq_id != *id)
            {
                return Err(SnapshotError::Inconsistent(
                    "an open sequence's states are out of order",
                ));
            }
            for st in stream
                .kept
                .iter()
                .chain(&stream.pending)
                .chain(&stream.held)
            {
                if memory.codec.check_datum(&st.values()).is_err() {
                    return Err(SnapshotError::Inconsistent(
                        "an open sequence holds a value out of range",
                    ));
                }
            }
        }
        memory.streams = s.streams.into_iter().collect();
        memory.ended = Ended::from_vec(&s.ended);
        memory.scale = s.scale;
        Ok(memory)
    }
}

/// Checks one fold's image against the fold (its configuration, freshly created) and
/// installs it.
fn load_fold(memory: &mut Memory, image: FoldImage) -> Result<(), SnapshotError> {
    let store = image.store;
    if !store.is_consistent() {
        return Err(SnapshotError::Inconsistent("columns of different lengths"));
    }
    if store.len() > memory.config.capacity as usize {
        return Err(SnapshotError::Inconsistent(
            "more locations than the capacity",
        ));
    }
    if std::mem::discriminant(&store.addr) != std::mem::discriminant(&memory.store.addr)
        || std::mem::discriminant(&store.data) != std::mem::discriminant(&memory.store.data)
    {
        return Err(SnapshotError::Inconsistent(
            "storage does not match the mode",
        ));
    }
    if let (Data::Counters { stride, .. }, Data::Counters { stride: want, .. }) =
        (&store.data, &memory.store.data)
        && stride != want
    {
        return Err(SnapshotError::Inconsistent("counter width does not match"));
    }
    let codec = &memory.codec;
    let levels_ok = |cols: &[Vec<u16>], fields: std::ops::Range<usize>| {
        cols.iter()
            .zip(fields)
            .all(|(col, f)| col.iter().all(|&q| u32::from(q) < codec.levels[f]))
    };
    match (&store.addr, &store.data) {
        (Addresses::Levels(cols), _) if !levels_ok(cols, 0..cols.len()) => {
            return Err(SnapshotError::Inconsistent(
                "an address level is out of range",
            ));
        }
        (_, Data::Levels(rows))
            if !rows.iter().all(|r| {
                r.iter()
                    .enumerate()
                    .all(|(f, &q)| u32::from(q) < codec.levels[f])
            }) =>
        {
            return Err(SnapshotError::Inconsistent("a datum level is out of range"));
        }
        _ => {}
    }
    if store.last_used.iter().any(|&t| t > image.tick) {
        return Err(SnapshotError::Inconsistent(
            "a location was used after the last write",
        ));
    }
    if !image.steps.is_valid() {
        return Err(SnapshotError::Inconsistent(
            "the transition histogram has the wrong shape",
        ));
    }
    memory.store = store;
    memory.rng = image.rng;
    memory.tick = image.tick;
    memory.history = image.history;
    memory.steps = image.steps;
    memory.rebuild_derived();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::super::config::{Derive, Mode};
    use super::super::memory::fold_config;
    use super::super::state::State;
    use super::legacy::{ConfigV1, HistoryV1, StateV3, StoreV3, narrow_fields};
    use super::*;

    #[test]
    fn every_fold_of_a_memory_has_the_fold_configuration() {
        let config = MemoryConfig::builder(Mode::SumCode)
            .folds(3)
            .min_step(5.0)
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        let m = Memory::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(m.folds.len(), 2);
        assert!(m.folds.iter().all(|f| f.config == fold_config(&config)));
        assert_eq!(m.fold_lens(), vec![0, 0, 0]);
    }

    /// Format-1 bytes, written as the first engine wrote them (the frozen structures above),
    /// from a memory that learnt a path and has a sequence open.
    fn v1_bytes(m: &Memory) -> Vec<u8> {
        let c = &m.config;
        let v1 = SnapshotV1 {
            magic: SNAPSHOT_MAGIC,
            format: SNAPSHOT_FORMAT_V1,
            config: ConfigV1 {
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
            },
            store: StoreV3::narrow(&m.store),
            rng: m.rng.clone(),
            tick: m.tick,
            streams: m
                .streams
                .values()
                .filter_map(|s| s.last().map(StateV3::narrow))
                .collect(),
            history: HistoryV1 {
                writes: m.history.writes,
                allocations: m.history.allocations,
                reallocations: m.history.reallocations,
            },
        };
        bincode::serde::encode_to_vec(&v1, bincode::config::standard())
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn a_format_1_snapshot_loads_as_the_memory_it_was() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            let config = MemoryConfig::paper_builder(mode)
                .min_active(2)
                .build()
                .unwrap_or_else(|e| panic!("{e}"));
            let mut m = Memory::new(config.clone()).unwrap_or_else(|e| panic!("{e}"));
            let state = |seq: u32, i: u32| {
                let t = f64::from(i);
                State::new(seq, i, [t, -t / 2.0, 30.0, 0.0, 10.0 + t, 5.0], [0.1; 6])
            };
            for i in 0..40 {
                m.observe(&state(1, i)).unwrap_or_else(|e| panic!("{e}"));
            }
            m.end_sequence(1);
            for i in 0..5 {
                m.observe(&state(2, i)).unwrap_or_else(|e| panic!("{e}"));
            }
            let mut loaded = Memory::from_bytes(&v1_bytes(&m)).unwrap_or_else(|e| panic!("{e}"));
            // The settings of the first engine: one fold, κ 0, no conditioning, flag only.
            assert_eq!(loaded.config, config);
            assert_eq!(loaded.store, m.store);
            assert_eq!(loaded.rng, m.rng);
            assert_eq!(loaded.tick, m.tick);
            assert_eq!(loaded.streams, m.streams);
            assert_eq!(loaded.history, m.history);
            assert!(loaded.folds.is_empty());
            for i in 0..40 {
                let q = state(1, i).joints;
                let a = m.predict(&q).unwrap_or_else(|e| panic!("{e}"));
                let b = loaded.predict(&q).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(a.state, b.state);
            }
            // It learns on as the original does and is saved in the current format.
            let (mut a, mut b) = (m.clone(), loaded.clone());
            for i in 5..20 {
                assert_eq!(a.observe(&state(2, i)).ok(), b.observe(&state(2, i)).ok());
            }
            assert_eq!(a.store, b.store);
            let again = Memory::from_bytes(&loaded.to_bytes().unwrap_or_else(|e| panic!("{e}")))
                .unwrap_or_else(|e| panic!("{e}"));
            assert!(again == loaded);
        }
    }

    /// A six-joint memory saved in format 3 (before joint counts) loads as the memory it
    /// was: the same locations, streams and scale, and the same answers bit for bit.
    #[test]
    fn a_format_3_snapshot_loads_as_the_six_joint_memory_it_was() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            for folds in [1, 2] {
                let mut m = learnt(mode, folds, false);
                let v3 =
                    bincode::serde::encode_to_vec(legacy::v3_of(&m), bincode::config::standard())
                        .unwrap_or_else(|e| panic!("{e}"));
                let mut loaded = Memory::from_bytes(&v3).unwrap_or_else(|e| panic!("{e}"));
                assert!(loaded == m, "{mode:?}, {folds} folds");
                assert_eq!(loaded.joint_count(), 6);
                same_answers(&mut m, &mut loaded);
            }
        }
    }

    /// A memory learnt with its settings derived but its resolution fixed, as every
    /// memory before format 5 (`resolution` false), or with everything derived.
    fn learnt(mode: Mode, folds: u32, derive_resolution: bool) -> Memory {
        let config = MemoryConfig::builder(mode)
            .folds(folds)
            .min_active(2)
            .derive(Derive {
                resolution: derive_resolution,
                ..Derive::ALL
            })
            .build()
            .unwrap_or_else(|e| panic!("{e}"));
        let mut m = Memory::new(config).unwrap_or_else(|e| panic!("{e}"));
        for i in 0..40 {
            m.observe(&ramp(1, i)).unwrap_or_else(|e| panic!("{e}"));
        }
        m.end_sequence(1);
        for i in 0..5 {
            m.observe(&ramp(2, i)).unwrap_or_else(|e| panic!("{e}"));
        }
        m
    }

    fn ramp(seq: u32, i: u32) -> State {
        let t = f64::from(i);
        State::new(seq, i, [t, -t / 2.0, 30.0, 0.0, 10.0 + t, 5.0], [0.1; 6])
    }

    fn same_answers(a: &mut Memory, b: &mut Memory) {
        for i in 0..40 {
            let q = ramp(1, i).joints;
            let x = a.predict(&q).unwrap_or_else(|e| panic!("{e}"));
            let y = b.predict(&q).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(x.state, y.state);
        }
    }

    /// A format-4 snapshot (before derived resolutions) loads as the memory it was, its
    /// resolution as given.
    #[test]
    fn a_format_4_snapshot_loads_as_the_memory_it_was() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            for folds in [1, 2] {
                let mut m = learnt(mode, folds, false);
                let v4 =
                    bincode::serde::encode_to_vec(legacy::v4_of(&m), bincode::config::standard())
                        .unwrap_or_else(|e| panic!("{e}"));
                let mut loaded = Memory::from_bytes(&v4).unwrap_or_else(|e| panic!("{e}"));
                assert!(loaded == m, "{mode:?}, {folds} folds");
                assert!(!loaded.config().derive.resolution);
                same_answers(&mut m, &mut loaded);
            }
        }
    }

    /// A derived resolution survives the current format bit for bit: the same fields, and
    /// the same answers.
    #[test]
    fn a_derived_resolution_survives_a_snapshot() {
        for mode in [Mode::Binary, Mode::SumCode] {
            for folds in [1, 2] {
                let mut m = learnt(mode, folds, true);
                assert!(m.config().derive.resolution);
                assert_ne!(
                    m.config().fields[0].resolution,
                    0.1,
                    "{mode:?}: not derived"
                );
                let bytes = m.to_bytes().unwrap_or_else(|e| panic!("{e}"));
                let mut loaded = Memory::from_bytes(&bytes).unwrap_or_else(|e| panic!("{e}"));
                assert!(loaded == m, "{mode:?}, {folds} folds");
                let bits = |m: &Memory| m.config().fields.map(|f| f.resolution.to_bits());
                assert_eq!(bits(&loaded), bits(&m));
                same_answers(&mut m, &mut loaded);
            }
        }
    }

    #[test]
    fn an_unknown_format_is_refused() {
        let m = Memory::new(MemoryConfig::paper(Mode::SumCode)).unwrap_or_else(|e| panic!("{e}"));
        let mut bytes = m.to_bytes().unwrap_or_else(|e| panic!("{e}"));
        // The format is the second varint: 5 → 6.
        assert_eq!(bytes[5], 5);
        bytes[5] = 6;
        assert!(matches!(
            Memory::from_bytes(&bytes),
            Err(SnapshotError::Format(6))
        ));
    }
}
