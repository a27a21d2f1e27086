//! A literal bit-vector implementation of the binary and sum-code modes.
//!
//! The production path computes in quantisation levels: the Hamming distance of two
//! thermometer codes is the L1 distance of their levels, and the per-bit mean of thermometer
//! codes summed per field is the mean level. This module does neither shortcut: it builds the
//! 22200-bit addresses (with the default fields) and the datum codes bit by bit, XORs and
//! counts, and reads bit by bit. It exists to prove, in property tests, that the production
//! answers are identical; it is also handy as an oracle in benchmarks.

use super::config::{Fallback, Mode, Read, Storage};
use super::memory::Memory;
use super::quant::{Codec, ValueError};
use super::state::{DATUM_FIELDS, MAX_JOINTS, State};
use super::store::{Addresses, Data};

/// A fixed-width vector of bits.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BitVector {
    len: usize,
    words: Vec<u64>,
}

impl BitVector {
    /// `len` zero bits.
    pub fn zeros(len: usize) -> Self {
        Self {
            len,
            words: vec![0; len.div_ceil(64)],
        }
    }

    /// Width in bits.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True for a zero-width vector.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Bit `k` (false beyond the width).
    pub fn get(&self, k: usize) -> bool {
        k < self.len && self.words[k / 64] >> (k % 64) & 1 == 1
    }

    /// Sets bit `k` (ignored beyond the width).
    pub fn set(&mut self, k: usize, value: bool) {
        if k < self.len {
            let mask = 1u64 << (k % 64);
            if value {
                self.words[k / 64] |= mask;
            } else {
                self.words[k / 64] &= !mask;
            }
        }
    }

    /// Number of ones.
    pub fn count_ones(&self) -> u32 {
        self.words.iter().map(|w| w.count_ones()).sum()
    }

    /// Hamming distance; vectors of different widths are compared over the shorter one.
    pub fn hamming(&self, other: &Self) -> u32 {
        self.words
            .iter()
            .zip(&other.words)
            .map(|(a, b)| (a ^ b).count_ones())
            .sum()
    }
}

/// The memory was not built in a bitwise mode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("the reference implementation covers the binary and sum-code modes only")]
pub struct NotBitwise;

/// The literal answer to a prediction.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferencePrediction {
    /// (location, Hamming distance) of every location within the radius, in location order.
    pub neighbourhood: Vec<(u32, u32)>,
    /// Distance to the closest location.
    pub nearest: Option<u32>,
    /// Distance to the second closest location.
    pub second_nearest: Option<u32>,
    /// Average distance to all locations.
    pub mean_distance: Option<f64>,
    /// The combined datum, decoded (as the production path reports it).
    pub state: Option<State>,
    /// True when the nearest location answered for an empty neighbourhood.
    pub fell_back: bool,
}

/// The hard locations of a binary or sum-code memory as literal bit vectors.
#[derive(Debug, Clone)]
pub struct ReferenceMemory {
    mode: Mode,
    storage: Storage,
    read: Read,
    radius: f64,
    codec: Codec,
    addresses: Vec<BitVector>,
    /// Single-bit storage: the stored datum codes.
    data: Vec<BitVector>,
    /// Counter storage: the counters, bit for bit.
    counters: Vec<Vec<i8>>,
    seq: Vec<u32>,
    index: Vec<u32>,
}

impl ReferenceMemory {
    /// Encodes every location of `memory` literally.
    pub fn from_memory(memory: &Memory) -> Result<Self, NotBitwise> {
        let (config, codec, store) = memory.parts();
        if config.mode == Mode::Arithmetic {
            return Err(NotBitwise);
        }
        let Addresses::Levels(cols) = &store.addr else {
            return Err(NotBitwise);
        };
        let mut r = Self {
            mode: config.mode,
            storage: config.storage,
            read: config.read,
            radius: config.radius,
            codec: codec.clone(),
            addresses: Vec::new(),
            data: Vec::new(),
            counters: Vec::new(),
            seq: store.seq.clone(),
            index: store.index.clone(),
        };
        for i in 0..store.len() {
            let q: [u16; MAX_JOINTS] = std::array::from_fn(|f| cols[f][i]);
            r.addresses.push(r.encode(&q));
            match &store.data {
                Data::Levels(rows) => r.data.push(r.encode(&rows[i])),
                Data::Counters { stride, counters } => {
                    r.counters
                        .push(counters[i * stride..(i + 1) * stride].to_vec());
                }
                Data::Real(_) => return Err(NotBitwise),
            }
        }
        Ok(r)
    }

    /// Width of a field's code in bits.
    fn width(&self, f: usize) -> usize {
        match self.mode {
            Mode::Binary => self.codec.widths[f] as usize,
            _ => self.codec.sum_width(f),
        }
    }

    /// The literal code of the first `levels.len()` fields, field after field.
    fn encode(&self, levels: &[u16]) -> BitVector {
        let total: usize = (0..levels.len()).map(|f| self.width(f)).sum();
        let mut v = BitVector::zeros(total);
        let mut offset = 0;
        for (f, &q) in levels.iter().enumerate() {
            let w = self.width(f);
            for b in 0..w {
                let one = match self.mode {
                    Mode::Binary => u32::from(q) >> b & 1 == 1,
                    _ => b < usize::from(q),
                };
                v.set(offset + b, one);
            }
            offset += w;
        }
        v
    }

    /// The literal address code of six joint angles.
    pub fn address_code(&self, joints: &[f64; MAX_JOINTS]) -> Result<BitVector, ValueError> {
        Ok(self.encode(&self.codec.joint_levels(joints)?))
    }

    /// Stored bit `k` of location `i`'s datum, as a vote: single-bit storage votes its bit;
    /// counters vote their value.
    fn vote(&self, i: usize, k: usize) -> i32 {
        match self.storage {
            Storage::SingleBit => i32::from(self.data[i].get(k)),
            Storage::Counters => i32::from(self.counters[i][k]),
        }
    }

    /// Whether location `i` on its own holds a one at datum bit `k`.
    fn holds_one(&self, i: usize, k: usize) -> bool {
        match self.storage {
            Storage::SingleBit => self.data[i].get(k),
            Storage::Counters => self.counters[i][k] > 0,
        }
    }

    /// Predicts bit by bit.
    pub fn predict(
        &self,
        joints: &[f64; MAX_JOINTS],
        fallback: Fallback,
    ) -> Result<ReferencePrediction, ValueError> {
        let query = self.address_code(joints)?;
        let distances: Vec<u32> = self.addresses.iter().map(|a| a.hamming(&query)).collect();
        let mut sorted = distances.clone();
        sorted.sort_unstable();
        let mut nb: Vec<(u32, u32)> = distances
            .iter()
            .enumerate()
            .filter(|&(_, &d)| f64::from(d) <= self.radius)
            .map(|(i, &d)| (i as u32, d))
            .collect();
        let mut fell_back = false;
        if nb.is_empty()
            && fallback == Fallback::Nearest
            && let Some(min) = sorted.first()
        {
            let i = distances.iter().position(|d| d == min).unwrap_or(0);
            nb.push((i as u32, *min));
            fell_back = true;
        }
        let state = self.combine(&nb);
        let total: u64 = distances.iter().map(|&d| u64::from(d)).sum();
        Ok(ReferencePrediction {
            neighbourhood: if fell_back { Vec::new() } else { nb },
            nearest: sorted.first().copied(),
            second_nearest: sorted.get(1).copied(),
            mean_distance: (!distances.is_empty()).then(|| total as f64 / distances.len() as f64),
            state,
            fell_back,
        })
    }

    fn combine(&self, nb: &[(u32, u32)]) -> Option<State> {
        let carrier = nb.iter().min_by_key(|&&(i, d)| (d, i))?.0 as usize;
        let n = nb.len();
        let mut values = [0.0; DATUM_FIELDS];
        let mut offset = 0;
        for (f, value) in values.iter_mut().enumerate() {
            let w = self.width(f);
            let mean_read = self.mode == Mode::SumCode && self.read == Read::Mean;
            let level = if mean_read {
                // Per-bit mean summed over the field: Σ_b (ones_b / n), accumulated as one
                // integer and divided once so that no rounding differs from the mean level.
                let ones: usize = (0..w)
                    .map(|b| {
                        nb.iter()
                            .filter(|&&(i, _)| self.holds_one(i as usize, offset + b))
                            .count()
                    })
                    .sum();
                ones as f64 / n as f64
            } else {
                let mut bits = BitVector::zeros(w);
                for b in 0..w {
                    let one = match self.storage {
                        Storage::SingleBit => {
                            let ones: i32 = nb
                                .iter()
                                .map(|&(i, _)| self.vote(i as usize, offset + b))
                                .sum();
                            2 * ones as usize > n
                        }
                        Storage::Counters => {
                            nb.iter()
                                .map(|&(i, _)| self.vote(i as usize, offset + b))
                                .sum::<i32>()
                                > 0
                        }
                    };
                    bits.set(b, one);
                }
                match self.mode {
                    Mode::Binary => {
                        let v: u32 = (0..w).filter(|&b| bits.get(b)).map(|b| 1u32 << b).sum();
                        f64::from(v.min(self.codec.levels[f] - 1))
                    }
                    _ => f64::from(bits.count_ones()),
                }
            };
            *value = self.codec.value(f, level);
            offset += w;
        }
        Some(State::from_values(
            self.seq[carrier],
            self.index[carrier],
            &values,
        ))
    }

    /// Applies a write to the locations already within the radius, bit by bit (the datum
    /// overwrites, or each counter moves by ±1, saturating). No location is allocated.
    /// Returns the number of locations written.
    pub fn write_existing(
        &mut self,
        address: &[f64; MAX_JOINTS],
        datum: &State,
    ) -> Result<u32, ValueError> {
        let query = self.address_code(address)?;
        let values = datum.values();
        self.codec.check_datum(&values)?;
        let code = self.encode(&self.codec.datum_levels(&values));
        let mut written = 0;
        for i in 0..self.addresses.len() {
            if f64::from(self.addresses[i].hamming(&query)) > self.radius {
                continue;
            }
            written += 1;
            match self.storage {
                Storage::SingleBit => self.data[i] = code.clone(),
                Storage::Counters => {
                    for (k, c) in self.counters[i].iter_mut().enumerate() {
                        *c = if code.get(k) {
                            c.saturating_add(1)
                        } else {
                            c.saturating_sub(1)
                        };
                    }
                }
            }
            self.seq[i] = datum.seq_id;
            self.index[i] = datum.index;
        }
        Ok(written)
    }

    /// True when both hold the same locations, bit for bit.
    pub fn same_contents(&self, other: &Self) -> bool {
        self.addresses == other.addresses
            && self.data == other.data
            && self.counters == other.counters
            && self.seq == other.seq
            && self.index == other.index
    }
}
