//! [`ConfigError`].

use super::{MAX_CAPACITY, MAX_FOLDS, MAX_MIN_ACTIVE, MAX_RADIUS, MAX_READ_GAIN};
use crate::engine::state::MAX_JOINTS;

/// A configuration that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The activation radius is negative, NaN or above [`MAX_RADIUS`].
    #[error("the activation radius must lie in [0, {MAX_RADIUS}], got {0}")]
    Radius(f64),
    /// A memory must be able to hold at least one location.
    #[error("the capacity must be at least 1")]
    ZeroCapacity,
    /// The capacity is above [`MAX_CAPACITY`].
    #[error("the capacity must be at most {MAX_CAPACITY}, got {0}")]
    CapacityTooLarge(u32),
    /// `min_active` 0 would never allocate a location.
    #[error("min_active must be at least 1")]
    ZeroMinActive,
    /// `min_active` is above [`MAX_MIN_ACTIVE`].
    #[error("min_active must be at most {MAX_MIN_ACTIVE}, got {0}")]
    MinActiveTooLarge(u32),
    /// A write could never hold `min_active` locations.
    #[error("min_active ({min_active}) must not exceed the capacity ({capacity})")]
    MinActiveAboveCapacity {
        /// The requested minimum.
        min_active: u32,
        /// The capacity.
        capacity: u32,
    },
    /// The novelty distance is negative, NaN or above [`MAX_RADIUS`].
    #[error("the novelty distance must lie in [0, {MAX_RADIUS}], got {0}")]
    Novelty(f64),
    /// The number of folds is 0 or above [`MAX_FOLDS`].
    #[error("folds must lie in 1..={MAX_FOLDS}, got {0}")]
    Folds(u32),
    /// κ is negative, NaN or above [`MAX_READ_GAIN`].
    #[error("the read gain must lie in [0, {MAX_READ_GAIN}], got {0}")]
    ReadGain(f64),
    /// The conditioning step is negative, NaN or above [`MAX_RADIUS`].
    #[error("min_step must lie in [0, {MAX_RADIUS}], got {0}")]
    MinStep(f64),
    /// The jump limit is negative, NaN or above [`MAX_RADIUS`].
    #[error("max_step must lie in [0, {MAX_RADIUS}], got {0}")]
    MaxStep(f64),
    /// α outside `[0, 1]` (or NaN).
    #[error("the learning rate must lie in [0, 1], got {0}")]
    LearningRate(f64),
    /// Binary mode reads by majority; a mean of natural-binary bits is not a value.
    #[error("binary mode reads by per-bit majority; read = \"mean\" applies to sum-code only")]
    BinaryMeanRead,
    /// The joint count is 0 or above [`MAX_JOINTS`].
    #[error("joints must lie in 1..={MAX_JOINTS}, got {0}")]
    Joints(u32),
    /// A quantisation range is unusable.
    #[error("field {field}: {reason}")]
    Field {
        /// The field's name (j1..j8, x, y, z, roll, pitch, yaw).
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// Binary addresses are packed into 128 bits.
    #[error("a binary address of {0} bits is wider than the supported 128")]
    BinaryAddressTooWide(u32),
}
