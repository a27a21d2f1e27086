//! Configuration of a memory: its mode, radius, allocation and per-field quantisation.
//!
//! One concept per file:
//!
//! - `kinds`: the enums a setting chooses from ([`Mode`], [`Storage`], [`Read`],
//!   [`Fallback`], [`Reallocation`], [`JumpPolicy`]);
//! - `limits`: the bounds validation enforces ([`MAX_FOLDS`], [`MAX_CAPACITY`],
//!   [`MAX_MIN_ACTIVE`], [`MAX_RADIUS`], [`MAX_READ_GAIN`]);
//! - `fields`: per-field quantisation ([`FieldRange`]) and the default ranges;
//! - `memory_config`: [`MemoryConfig`], [`Derive`], the default read gain and steps, and
//!   validation;
//! - `builder`: [`MemoryConfigBuilder`];
//! - `error`: [`ConfigError`].

mod builder;
mod error;
mod fields;
mod kinds;
mod limits;
mod memory_config;

pub use builder::MemoryConfigBuilder;
pub use error::ConfigError;
pub use fields::{
    DEFAULT_ANGLE_RANGE, DEFAULT_FIELDS, DEFAULT_JOINT_RANGE, DEFAULT_XY_RANGE, DEFAULT_Z_RANGE,
    FieldRange,
};
pub use kinds::{Fallback, JumpPolicy, Mode, Read, Reallocation, Storage};
pub use limits::{MAX_CAPACITY, MAX_FOLDS, MAX_MIN_ACTIVE, MAX_RADIUS, MAX_READ_GAIN};
pub use memory_config::{
    DEFAULT_MIN_STEP_ARITHMETIC, DEFAULT_MIN_STEP_BINARY, DEFAULT_MIN_STEP_SUM_CODE,
    DEFAULT_READ_GAIN, Derive, MemoryConfig,
};
