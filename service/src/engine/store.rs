//! The hard locations, stored as structure-of-arrays per mode.

use serde::{Deserialize, Serialize};

use super::state::{DATUM_FIELDS, MAX_JOINTS};

/// Addresses of the hard locations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) enum Addresses {
    /// Arithmetic mode: joint angles in degrees, one column per joint.
    Real([Vec<f64>; MAX_JOINTS]),
    /// Binary and sum-code modes: quantisation levels, one column per joint. (Binary mode
    /// also keeps the packed natural-binary words in the memory as a derived cache.)
    Levels([Vec<u16>; MAX_JOINTS]),
}

/// Data of the hard locations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) enum Data {
    /// Arithmetic mode: the twelve real values.
    Real(Vec<[f64; DATUM_FIELDS]>),
    /// Single-bit storage: a stored code is always a valid code, so it is kept as the
    /// levels it encodes (natural binary or thermometer, per mode).
    Levels(Vec<[u16; DATUM_FIELDS]>),
    /// Kanerva's counters, `stride` per location, field after field, bit 0 first.
    Counters {
        /// Counters per location (= datum bits).
        stride: usize,
        /// All counters, location after location.
        counters: Vec<i8>,
    },
}

/// The hard locations of one memory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(crate) struct Store {
    /// Address of each location.
    pub(crate) addr: Addresses,
    /// Datum of each location.
    pub(crate) data: Data,
    /// The integers carried with each datum: sequence id and sample index.
    pub(crate) seq: Vec<u32>,
    /// See `seq`.
    pub(crate) index: Vec<u32>,
    /// Write tick of the last activation (for reallocation).
    pub(crate) last_used: Vec<u64>,
}

impl Store {
    pub(crate) fn len(&self) -> usize {
        self.seq.len()
    }

    /// Consistency of a store read from outside (a snapshot): every column has `len` rows.
    pub(crate) fn is_consistent(&self) -> bool {
        let n = self.len();
        let addr_ok = match &self.addr {
            Addresses::Real(c) => c.iter().all(|v| v.len() == n),
            Addresses::Levels(c) => c.iter().all(|v| v.len() == n),
        };
        let data_ok = match &self.data {
            Data::Real(v) => v.len() == n,
            Data::Levels(v) => v.len() == n,
            Data::Counters { stride, counters } => Some(counters.len()) == stride.checked_mul(n),
        };
        addr_ok && data_ok && self.index.len() == n && self.last_used.len() == n
    }
}
