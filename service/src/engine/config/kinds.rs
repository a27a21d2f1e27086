//! The kinds a memory's settings choose between: mode, storage, read, fallback,
//! reallocation and jump policy.

use serde::{Deserialize, Serialize};

/// How addresses and data are represented, and which distance compares them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Real values, Euclidean distance over the joints (degrees), mean of the neighbourhood.
    Arithmetic,
    /// Natural binary per field at a fixed width, Hamming distance, per-bit majority.
    Binary,
    /// Thermometer ("sum") code per field, Hamming distance, mean level (or majority).
    SumCode,
}

impl Mode {
    /// The mode's name as used in configuration files and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Arithmetic => "arithmetic",
            Mode::Binary => "binary",
            Mode::SumCode => "sum-code",
        }
    }

    /// The unit of `min_step`, `max_step` and a jump's step: Euclidean degrees over the
    /// joints in arithmetic mode; in binary and sum-code mode the L1 distance of the joint
    /// levels (quantisation steps, 0.1° at the default fields). For sum-code that is its own
    /// Hamming distance; for binary it is not — a Hamming step over natural binary says
    /// nothing about how far the arm moved (one level can flip every bit), so motion is
    /// measured in levels there too.
    pub fn step_unit(self) -> &'static str {
        match self {
            Mode::Arithmetic => "degrees (Euclidean over the joints)",
            Mode::Binary | Mode::SumCode => "quantisation levels (L1 over the joints)",
        }
    }

    /// The unit of the activation radius and of every distance this mode reports.
    pub fn distance_unit(self) -> &'static str {
        match self {
            Mode::Arithmetic => "degrees (Euclidean over the joints)",
            Mode::Binary => "bits (Hamming over the natural-binary joint codes)",
            Mode::SumCode => {
                "bits (Hamming over the sum-code joint codes = quantisation steps, L1)"
            }
        }
    }
}

/// How a binary or sum-code location stores its datum.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Storage {
    /// One bit per datum bit; a write overwrites the datum of every active location (the
    /// paper's rule).
    SingleBit,
    /// Kanerva's counters: an `i8` per datum bit, +1 for a one and −1 for a zero, saturating
    /// at ±127 (never wrapping).
    Counters,
}

/// How a sum-code read combines the neighbourhood.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Read {
    /// Per-bit mean summed per field, which is the mean quantisation level (default).
    Mean,
    /// Per-bit majority (a tie reads 0).
    Majority,
}

/// What a prediction answers when no location lies within the radius.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Fallback {
    /// Report "no neighbours" and no state.
    None,
    /// Answer with the datum of the nearest location (flagged as a fallback).
    Nearest,
}

/// Which location is given up when a full memory must allocate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reallocation {
    /// A location drawn uniformly at random from those not active in the current write
    /// (Ratitch & Precup's randomised reallocation). Default. Up to 32 random draws; only
    /// when they all hit active locations (a write activating most of the memory) is the
    /// first inactive location after a random start searched for by a scan.
    Random,
    /// The location whose last activation is oldest (ties: the lowest location number).
    /// Found in O(1): the memory keeps its locations in order of last activation (a write
    /// reorders its active locations, O(1) each).
    LeastRecentlyUsed,
}

/// What a prediction farther than the jump limit from its query does (see
/// [`MemoryConfig::max_step`]).
///
/// [`MemoryConfig::max_step`]: super::MemoryConfig::max_step
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JumpPolicy {
    /// Answer the prediction as read, flagged as a jump (default: the caller decides).
    Flag,
    /// Move the predicted joints back along the step to the limit, flagged.
    Clamp,
    /// Answer no state, flagged.
    Refuse,
}
