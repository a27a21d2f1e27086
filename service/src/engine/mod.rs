//! The memory engine: pure computation, no IPC, no files.
//!
//! - [`Memory`]: the paper's SDM of arm-state transitions in three modes ([`Mode`]), with
//!   dynamic allocation after Ratitch & Precup and the diagnostics of Table I.
//! - [`KanervaMemory`]: Kanerva's classical memory over raw n-bit vectors, with [`theory`].
//! - [`follow`](follow::follow): closed-loop following of a demonstration and its error count.
//! - [`reference`](mod@reference): a literal bit-vector implementation that the fast paths are tested against.
//!
//! Beyond the paper (DESIGN §8–9): the stream is conditioned where it enters the memory
//! (`min_step`, merged samples counted, a sequence's last sample always kept), the read can
//! correct the neighbourhood mean's lag (κ in p = mean(d) + κ·(q − mean(a))), a prediction
//! farther than the jump limit from its query is flagged, clamped or refused, and a k-fold
//! memory reads with the recent path ([`Memory::predict_history`]), so that crossings and
//! several tasks in one memory are followed. [`MemoryConfig::paper`] is the paper's set-up.
//!
//! At its defaults a memory sizes its radius and conditioning step to its data (DESIGN
//! §14, [`scale`]): its first take is held until it ends and sets the memory's [`Scale`].
//!
//! Each of the three modes is one module behind one trait (`modes/`: encode, distance,
//! search over the mode's own index, combine, placement, datum update); [`Memory`] keeps
//! what they share and dispatches once per call.
//!
//! A prediction does not scan every location: arithmetic and sum-code memories keep a k-d
//! tree over the joint coordinates (and sum-code memories per-joint level sums for the
//! average distance), binary memories a multi-index hash of their codes (with a scan of
//! packed words with the CPU's `popcnt` where that is cheaper: small memories, large radii),
//! Kanerva memories scan bit-sliced addresses (with AVX-512, AVX2 or portable code that the
//! compiler vectorises, see [`simd`] for the dispatch and its cap). These structures are derived state — never in a snapshot, rebuilt on
//! load — and every answer equals the brute-force scan's, which stays available as the
//! oracle ([`Memory::set_exhaustive`]).

mod config;
pub mod follow;
mod heading;
mod index;
mod kanerva;
mod memory;
mod modes;
mod popcount;
mod quant;
mod read;
pub mod reference;
pub mod scale;
pub mod simd;
mod snapshot;
mod state;
mod store;
mod stream;

pub use config::{
    ConfigError, DEFAULT_ANGLE_RANGE, DEFAULT_FIELDS, DEFAULT_JOINT_RANGE,
    DEFAULT_MIN_STEP_ARITHMETIC, DEFAULT_MIN_STEP_BINARY, DEFAULT_MIN_STEP_SUM_CODE,
    DEFAULT_READ_GAIN, DEFAULT_XY_RANGE, DEFAULT_Z_RANGE, Derive, Fallback, FieldRange, JumpPolicy,
    MAX_CAPACITY, MAX_FOLDS, MAX_MIN_ACTIVE, MAX_RADIUS, MAX_READ_GAIN, MemoryConfig,
    MemoryConfigBuilder, Mode, Read, Reallocation, Storage,
};
pub use kanerva::{
    BitsError, KanervaConfig, KanervaConfigError, KanervaMemory, KanervaRead, theory,
};
pub use memory::{
    Diagnostics, History, Jump, MEAN_DISTANCE_EXACT_LIMIT, MeanDistance, Memory, Observed,
    PredictError, PredictOptions, Prediction, Scratch, SnapshotError, WriteError, WriteOutcome,
};
pub use quant::ValueError;
pub use scale::{Scale, Source};
pub use state::{
    DATUM_FIELDS, DEFAULT_JOINTS, FIELD_NAMES, MAX_JOINTS, POSE_START, State, TooManyJoints,
    joint_distance, slots,
};
