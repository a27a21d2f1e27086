//! Settings of a memory on the wire: [`WireMemorySpec`] and its per-field quantisation
//! [`WireField`]. Every optional number carries an explicit presence bit (`present`), because
//! 0 is a meaningful value for several of them (a radius of 0, seed 0, κ = 0).

use iceoryx2::prelude::ZeroCopySend;

use crate::codes::{
    Allocation, Fallback, JumpPolicy, Mode, ReadRule, Reallocation, Storage, UnknownCode,
    decode_or_default,
};
use crate::messages::{FIELD_COUNT, MAX_JOINTS};

/// Indices into [`WireMemorySpec::fields`], and the fields' names.
pub mod field {
    use super::{FIELD_COUNT, MAX_JOINTS};

    /// Index of joint `i` (0-based: joint j1 is `joint(0)`).
    pub const fn joint(i: usize) -> usize {
        i
    }
    /// Index of the TCP x position (m).
    pub const X: usize = MAX_JOINTS;
    /// Index of the TCP y position (m).
    pub const Y: usize = MAX_JOINTS + 1;
    /// Index of the TCP z position (m).
    pub const Z: usize = MAX_JOINTS + 2;
    /// Index of roll (degrees).
    pub const ROLL: usize = MAX_JOINTS + 3;
    /// Index of pitch (degrees).
    pub const PITCH: usize = MAX_JOINTS + 4;
    /// Index of yaw (degrees).
    pub const YAW: usize = MAX_JOINTS + 5;
    /// The name of each field, by index.
    pub const NAMES: [&str; FIELD_COUNT] = [
        "j1", "j2", "j3", "j4", "j5", "j6", "j7", "j8", "x", "y", "z", "roll", "pitch", "yaw",
    ];
}

/// Quantisation of one state field (24 bytes). All zeros means "use the default".
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireField")]
pub struct WireField {
    /// Smallest accepted value (degrees or metres, as the field).
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Quantisation step; levels = (max − min) / resolution.
    pub resolution: f64,
}

impl WireField {
    /// All zeros: the default for this field.
    pub const fn zeroed() -> Self {
        Self {
            min: 0.0,
            max: 0.0,
            resolution: 0.0,
        }
    }

    /// A field from `min` to `max` at `resolution`.
    pub const fn new(min: f64, max: f64, resolution: f64) -> Self {
        Self {
            min,
            max,
            resolution,
        }
    }

    /// `true` when every value is exactly +0.0 (the "use the default" marker).
    pub fn is_default(&self) -> bool {
        self.min.to_bits() == 0 && self.max.to_bits() == 0 && self.resolution.to_bits() == 0
    }
}

impl Default for WireField {
    fn default() -> Self {
        Self::zeroed()
    }
}

/// `WireMemorySpec::present` bit: `radius` is set.
pub const SPEC_RADIUS: u32 = 1 << 0;
/// `WireMemorySpec::present` bit: `capacity` is set.
pub const SPEC_CAPACITY: u32 = 1 << 1;
/// `WireMemorySpec::present` bit: `min_active` is set.
pub const SPEC_MIN_ACTIVE: u32 = 1 << 2;
/// `WireMemorySpec::present` bit: `folds` is set.
pub const SPEC_FOLDS: u32 = 1 << 3;
/// `WireMemorySpec::present` bit: `learning_rate` is set.
pub const SPEC_LEARNING_RATE: u32 = 1 << 4;
/// `WireMemorySpec::present` bit: `seed` is set.
pub const SPEC_SEED: u32 = 1 << 5;
/// `WireMemorySpec::present` bit: `novelty` is set (a negative value: never).
pub const SPEC_NOVELTY: u32 = 1 << 6;
/// `WireMemorySpec::present` bit: `read_gain` is set.
pub const SPEC_READ_GAIN: u32 = 1 << 7;
/// `WireMemorySpec::present` bit: `min_step` is set.
pub const SPEC_MIN_STEP: u32 = 1 << 8;
/// `WireMemorySpec::present` bit: `max_step` is set; without it the limit is derived from
/// the data.
pub const SPEC_MAX_STEP: u32 = 1 << 9;
/// `WireMemorySpec::present` bit: `joint_count` is set.
pub const SPEC_JOINT_COUNT: u32 = 1 << 10;
/// `WireStats::derived` bit (never a `present` bit): the joints' resolution in
/// `WireStats::spec.fields` follows the data. A binary or sum-code memory created without
/// joint fields that carry a resolution (a joint's field with resolution 0 gives its range
/// only), radius, `min_step` or `max_step` derives it from its first take, as it derives the
/// radius and the step; before that take ends the fields hold the levels nearest to 0.1°.
pub const DERIVED_RESOLUTION: u32 = 1 << 16;
/// Every `WireMemorySpec::present` bit this contract version defines; other bits are refused
/// with [`ErrorCode::InvalidRequest`](crate::ErrorCode::InvalidRequest).
pub const SPEC_PRESENT_KNOWN: u32 = (1 << 11) - 1;

/// Settings of a memory (440 bytes): sent with [`Op::CreateMemory`](crate::Op::CreateMemory),
/// returned (effective, every default resolved) in
/// [`WireStats::spec`](crate::WireStats::spec).
///
/// Enum codes: 0 means "the daemon's default" (0 is never a valid code). Numbers: a number is
/// used only when its bit in `present` is set, otherwise the daemon's default applies — so 0
/// is an ordinary value (a radius of 0 is a radius). A zeroed spec is therefore a complete
/// request for a default memory. In [`WireStats::spec`](crate::WireStats::spec) every bit is
/// set except [`SPEC_MAX_STEP`] when the jump limit is derived from the data.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("sdm::v3::WireMemorySpec")]
pub struct WireMemorySpec {
    /// [`Mode`] code; 0 = default (arithmetic).
    pub mode: u32,
    /// [`Storage`] code (binary and sum-code); 0 = default (single bit).
    pub storage: u32,
    /// [`ReadRule`] code; 0 = default (mean; majority in binary mode).
    pub read: u32,
    /// [`Fallback`] code; 0 = default (nearest).
    pub fallback: u32,
    /// [`Reallocation`] code; 0 = default (random).
    pub reallocation: u32,
    /// [`Allocation`] code; 0 = default (dynamic).
    pub allocation: u32,
    /// [`JumpPolicy`] code; 0 = default (flag).
    pub jump: u32,
    /// `SPEC_*` bits: which of the numbers below are set.
    pub present: u32,
    /// Most hard locations ([`SPEC_CAPACITY`]).
    pub capacity: u32,
    /// A write whose neighbourhood has fewer locations allocates new ones up to this number
    /// ([`SPEC_MIN_ACTIVE`]).
    pub min_active: u32,
    /// k of a k-fold memory: fold j is addressed by the state j − 1 steps back
    /// ([`SPEC_FOLDS`]; default 1, unfolded).
    pub folds: u32,
    /// Joints per state, 1..=8 ([`SPEC_JOINT_COUNT`]; default 6), fixed for the memory's life.
    pub joint_count: u32,
    /// Activation radius r (inclusive) in the mode's distance unit: degrees (Euclidean) for
    /// arithmetic, bits (Hamming) for binary and sum-code ([`SPEC_RADIUS`]).
    pub radius: f64,
    /// Arithmetic update rate α (Δh = α(x − h)) ([`SPEC_LEARNING_RATE`]; default 0.02).
    pub learning_rate: f64,
    /// Seed of the memory's RNG ([`SPEC_SEED`]; default 0).
    pub seed: u64,
    /// A write also allocates a location at its address when no location lies within this
    /// distance (mode's unit); negative = never, pure Ratitch & Precup ([`SPEC_NOVELTY`]).
    pub novelty: f64,
    /// κ of the read p = mean(d) + κ·(q − mean(a)); 0 = the paper's read
    /// ([`SPEC_READ_GAIN`]).
    pub read_gain: f64,
    /// Conditioning of every state the memory takes, streamed or written with
    /// [`Op::Write`](crate::Op::Write): a state is kept only once the arm moved this far
    /// (step metric: degrees, or quantisation levels summed over the joints) since the last
    /// kept one; 0 keeps every state ([`SPEC_MIN_STEP`]).
    pub min_step: f64,
    /// A prediction farther than this from its query (step metric, as `min_step`) is a jump
    /// ([`SPEC_MAX_STEP`]; unset: derived from the data).
    pub max_step: f64,
    /// Quantisation per field, indexed as in [`field`]: joints 0..8, then x, y, z, roll,
    /// pitch, yaw; an all-zero field uses the default (joints ±185° at 0.1°).
    pub fields: [WireField; FIELD_COUNT],
}

impl WireMemorySpec {
    /// All zeros: the daemon's default memory.
    pub const fn zeroed() -> Self {
        Self {
            mode: 0,
            storage: 0,
            read: 0,
            fallback: 0,
            reallocation: 0,
            allocation: 0,
            jump: 0,
            present: 0,
            capacity: 0,
            min_active: 0,
            folds: 0,
            joint_count: 0,
            radius: 0.0,
            learning_rate: 0.0,
            seed: 0,
            novelty: 0.0,
            read_gain: 0.0,
            min_step: 0.0,
            max_step: 0.0,
            fields: [WireField::zeroed(); FIELD_COUNT],
        }
    }

    /// Whether every bit of `bit` is set in `present`.
    pub const fn has(&self, bit: u32) -> bool {
        self.present & bit == bit
    }

    /// `value` when `bit` is set in `present`, else `None` (the daemon's default).
    pub fn get<T: Copy>(&self, bit: u32, value: T) -> Option<T> {
        self.has(bit).then_some(value)
    }

    /// `mode`, `None` for 0 (default).
    pub fn mode(&self) -> Result<Option<Mode>, UnknownCode> {
        decode_or_default(self.mode)
    }

    /// `storage`, `None` for 0 (default).
    pub fn storage(&self) -> Result<Option<Storage>, UnknownCode> {
        decode_or_default(self.storage)
    }

    /// `read`, `None` for 0 (default).
    pub fn read_rule(&self) -> Result<Option<ReadRule>, UnknownCode> {
        decode_or_default(self.read)
    }

    /// `fallback`, `None` for 0 (default).
    pub fn fallback(&self) -> Result<Option<Fallback>, UnknownCode> {
        decode_or_default(self.fallback)
    }

    /// `reallocation`, `None` for 0 (default).
    pub fn reallocation(&self) -> Result<Option<Reallocation>, UnknownCode> {
        decode_or_default(self.reallocation)
    }

    /// `allocation`, `None` for 0 (default).
    pub fn allocation(&self) -> Result<Option<Allocation>, UnknownCode> {
        decode_or_default(self.allocation)
    }

    /// `jump`, `None` for 0 (default).
    pub fn jump_policy(&self) -> Result<Option<JumpPolicy>, UnknownCode> {
        decode_or_default(self.jump)
    }
}

impl Default for WireMemorySpec {
    fn default() -> Self {
        Self::zeroed()
    }
}
