//! Quantisation of field values into levels, and the errors of values from outside.

use super::config::{FieldRange, MemoryConfig};
use super::state::{DATUM_FIELDS, FIELD_NAMES, MAX_JOINTS, POSE_START};

/// A value that the memory refuses.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ValueError {
    /// NaN or ±∞.
    #[error("{field} is not a finite number ({value})")]
    NotFinite {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: f64,
    },
    /// Outside the field's configured range; values are never clamped silently.
    #[error("{field} = {value} lies outside its range [{min}, {max}]")]
    OutOfRange {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: f64,
        /// Lower end of the range.
        min: f64,
        /// Upper end of the range.
        max: f64,
    },
    /// A joint slot past the memory's joint count holds a value.
    #[error("{field} = {value}, but the memory's states have fewer joints")]
    Unused {
        /// The field's name.
        field: &'static str,
        /// The value given.
        value: f64,
    },
}

/// The per-field quantisers of one memory, derived from its configuration.
#[derive(Debug, Clone)]
pub(crate) struct Codec {
    pub(crate) fields: [FieldRange; DATUM_FIELDS],
    /// Number of levels per field (1 for a joint slot past the memory's count: its one level
    /// is 0, which is where its zero value falls).
    pub(crate) levels: [u32; DATUM_FIELDS],
    /// Natural-binary width per field (0 for an unused joint slot).
    pub(crate) widths: [u32; DATUM_FIELDS],
    /// The memory's joint count.
    pub(crate) joints: usize,
}

impl Codec {
    pub(crate) fn new(config: &MemoryConfig) -> Self {
        let fields = config.fields;
        let joints = config.joint_count();
        let mut codec = Self {
            fields,
            levels: [1; DATUM_FIELDS],
            widths: [0; DATUM_FIELDS],
            joints,
        };
        for f in config.used_fields() {
            codec.levels[f] = fields[f].levels();
            codec.widths[f] = fields[f].binary_width();
        }
        codec
    }

    /// Width of field `f`'s sum code (thermometer): its levels, 0 for an unused joint slot.
    pub(crate) fn sum_width(&self, f: usize) -> usize {
        if self.used(f) {
            self.levels[f] as usize
        } else {
            0
        }
    }

    /// Whether datum field `f` is in use.
    pub(crate) fn used(&self, f: usize) -> bool {
        f < self.joints || f >= POSE_START
    }

    /// Refuses NaN, infinities and values outside the field's range.
    pub(crate) fn check(&self, field: usize, value: f64) -> Result<(), ValueError> {
        let name = FIELD_NAMES[field];
        if !value.is_finite() {
            return Err(ValueError::NotFinite { field: name, value });
        }
        if !self.used(field) {
            // The memory checks the joint count first; this keeps the codec total.
            return if value == 0.0 {
                Ok(())
            } else {
                Err(ValueError::Unused { field: name, value })
            };
        }
        let r = &self.fields[field];
        if value < r.min || value > r.max {
            return Err(ValueError::OutOfRange {
                field: name,
                value,
                min: r.min,
                max: r.max,
            });
        }
        Ok(())
    }

    /// The level of a value that passed [`Codec::check`].
    pub(crate) fn level(&self, field: usize, value: f64) -> u16 {
        if !self.used(field) {
            return 0;
        }
        let r = &self.fields[field];
        let q = ((value - r.min) / r.resolution).floor();
        let top = self.levels[field] - 1;
        (q.max(0.0) as u32).min(top) as u16
    }

    /// The value at a (possibly fractional) level: the centre of its bin.
    pub(crate) fn value(&self, field: usize, level: f64) -> f64 {
        if !self.used(field) {
            return 0.0;
        }
        let r = &self.fields[field];
        r.min + (level + 0.5) * r.resolution
    }

    /// Checks and quantises the joint values (the unused slots are level 0).
    pub(crate) fn joint_levels(
        &self,
        joints: &[f64; MAX_JOINTS],
    ) -> Result<[u16; MAX_JOINTS], ValueError> {
        let mut q = [0u16; MAX_JOINTS];
        for (f, (&v, out)) in joints.iter().zip(&mut q).enumerate() {
            self.check(f, v)?;
            *out = self.level(f, v);
        }
        Ok(q)
    }

    /// Checks every datum value (joints then pose).
    pub(crate) fn check_datum(&self, values: &[f64; DATUM_FIELDS]) -> Result<(), ValueError> {
        values
            .iter()
            .enumerate()
            .try_for_each(|(f, &v)| self.check(f, v))
    }

    /// Quantises the values that passed [`Codec::check_datum`].
    pub(crate) fn datum_levels(&self, values: &[f64; DATUM_FIELDS]) -> [u16; DATUM_FIELDS] {
        let mut q = [0u16; DATUM_FIELDS];
        for (f, (&v, out)) in values.iter().zip(&mut q).enumerate() {
            *out = self.level(f, v);
        }
        q
    }

    /// Packs the joint levels into one natural-binary word, field 0 in the lowest bits (an
    /// unused slot has width 0).
    pub(crate) fn pack(&self, levels: &[u16; MAX_JOINTS]) -> u128 {
        let mut word = 0u128;
        let mut shift = 0;
        for (f, &q) in levels.iter().enumerate() {
            word |= u128::from(q) << shift;
            shift += self.widths[f];
        }
        word
    }

    /// Unpacks a natural-binary word; `None` if a field holds a level beyond its range.
    pub(crate) fn unpack(&self, mut word: u128) -> Option<[u16; MAX_JOINTS]> {
        let mut levels = [0u16; MAX_JOINTS];
        for (f, out) in levels.iter_mut().enumerate() {
            let w = self.widths[f];
            let q = (word & ((1u128 << w) - 1)) as u32;
            if q >= self.levels[f] {
                return None;
            }
            *out = q as u16;
            word >>= w;
        }
        Some(levels)
    }

    /// Total natural-binary width of the address.
    pub(crate) fn address_width(&self) -> u32 {
        self.widths[..self.joints].iter().sum()
    }
}
