//! Per-field quantisation: [`FieldRange`] and the default ranges of every field.

use serde::{Deserialize, Serialize};

use crate::engine::state::DATUM_FIELDS;

/// Range and resolution of one quantised field.
///
/// A value `v` in `[min, max]` is quantised to level `q = floor((v − min) / resolution)`, with
/// `v = max` mapped to the top level, so a field has `levels = (max − min) / resolution` levels
/// `0..levels`. A level decodes to the centre of its bin. Values outside the range are refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FieldRange {
    /// Smallest accepted value.
    pub min: f64,
    /// Largest accepted value.
    pub max: f64,
    /// Width of one quantisation step.
    pub resolution: f64,
}

impl FieldRange {
    /// A range from its parts (validated by [`MemoryConfig::validate`]).
    ///
    /// [`MemoryConfig::validate`]: super::MemoryConfig::validate
    pub const fn new(min: f64, max: f64, resolution: f64) -> Self {
        Self {
            min,
            max,
            resolution,
        }
    }

    /// A joint's range whose quantisation step follows the data ([`Derive::resolution`]):
    /// `resolution` 0 (see [`MemoryConfig::set_joint_field`]).
    ///
    /// [`Derive::resolution`]: super::Derive::resolution
    /// [`MemoryConfig::set_joint_field`]: super::MemoryConfig::set_joint_field
    pub const fn derived(min: f64, max: f64) -> Self {
        Self::new(min, max, 0.0)
    }

    /// The quantisation in force until the data says otherwise: for a range whose level
    /// follows the data ([`FieldRange::derived`]) the whole number of levels nearest to 0.1°;
    /// any other range as it is.
    pub fn resolved(self) -> Self {
        let span = self.max - self.min;
        if self.resolution == 0.0 && span.is_finite() && span > 0.0 {
            self.cut_near(DEFAULT_JOINT_RANGE.resolution, 2.0)
        } else {
            self
        }
    }

    /// This range cut into the whole number of levels nearest to `step` each, at least
    /// `fewest` and at most 65535, so that it validates.
    pub(crate) fn cut_near(self, step: f64, fewest: f64) -> Self {
        let span = self.max - self.min;
        let levels = (span / step).round().clamp(fewest, 65535.0);
        Self::new(self.min, self.max, span / levels)
    }

    /// Number of quantisation levels. Only meaningful on a validated range.
    pub fn levels(&self) -> u32 {
        // Validation guarantees the quotient is within 1e-6 of an integer in 2..=65535.
        ((self.max - self.min) / self.resolution).round() as u32
    }

    /// Width in bits of the natural binary code of this field.
    pub fn binary_width(&self) -> u32 {
        bits_for(self.levels())
    }
}

/// Smallest width that holds the levels `0..levels`.
pub(crate) fn bits_for(levels: u32) -> u32 {
    u32::BITS - (levels.saturating_sub(1)).leading_zeros()
}

/// Default joint range: ±185° at 0.1° (3700 levels, so a sum-code address is 22200 bits).
pub const DEFAULT_JOINT_RANGE: FieldRange = FieldRange::new(-185.0, 185.0, 0.1);
/// Default x and y range of the tool centre point: ±1.5 m at 1 mm.
pub const DEFAULT_XY_RANGE: FieldRange = FieldRange::new(-1.5, 1.5, 0.001);
/// Default z range of the tool centre point: −1 m to 2 m at 1 mm.
pub const DEFAULT_Z_RANGE: FieldRange = FieldRange::new(-1.0, 2.0, 0.001);
/// Default range of roll, pitch and yaw: ±180° at 0.1°.
pub const DEFAULT_ANGLE_RANGE: FieldRange = FieldRange::new(-180.0, 180.0, 0.1);

/// The default quantisation of every field, suited to a PA10-6C-sized arm (joint slots
/// past a memory's joint count are not used).
pub const DEFAULT_FIELDS: [FieldRange; DATUM_FIELDS] = [
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_JOINT_RANGE,
    DEFAULT_XY_RANGE,
    DEFAULT_XY_RANGE,
    DEFAULT_Z_RANGE,
    DEFAULT_ANGLE_RANGE,
    DEFAULT_ANGLE_RANGE,
    DEFAULT_ANGLE_RANGE,
];
