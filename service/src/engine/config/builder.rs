//! [`MemoryConfigBuilder`].

use super::{
    ConfigError, DEFAULT_JOINT_RANGE, Derive, Fallback, FieldRange, JumpPolicy, MemoryConfig, Mode,
    Read, Reallocation, Storage,
};
use crate::engine::state::{DATUM_FIELDS, MAX_JOINTS};

/// Builds a [`MemoryConfig`] from [`MemoryConfig::defaults`] or [`MemoryConfig::paper`].
#[derive(Debug, Clone)]
#[must_use]
pub struct MemoryConfigBuilder {
    pub(super) config: MemoryConfig,
}

impl MemoryConfigBuilder {
    /// Activation radius in the mode's unit.
    pub fn radius(mut self, radius: f64) -> Self {
        self.config.radius = radius;
        self.config.derive.radius = false;
        self.config.fix_levels();
        self
    }
    /// Which settings follow the data ([`Derive`]); a later `radius` or `min_step` still
    /// clears its flag.
    pub fn derive(mut self, derive: Derive) -> Self {
        self.config.derive = derive;
        self
    }
    /// Maximum number of hard locations.
    pub fn capacity(mut self, capacity: u32) -> Self {
        self.config.capacity = capacity;
        self
    }
    /// Minimum number of active locations after a write.
    pub fn min_active(mut self, min_active: u32) -> Self {
        self.config.min_active = min_active;
        self
    }
    /// Novelty distance: allocate at an address with no location this close (`None`: never).
    pub fn novelty(mut self, novelty: Option<f64>) -> Self {
        self.config.novelty = novelty;
        self
    }
    /// Reallocation policy of a full memory.
    pub fn reallocation(mut self, policy: Reallocation) -> Self {
        self.config.reallocation = policy;
        self
    }
    /// Arithmetic learning rate α.
    pub fn learning_rate(mut self, alpha: f64) -> Self {
        self.config.learning_rate = alpha;
        self
    }
    /// Datum storage of binary and sum-code locations.
    pub fn storage(mut self, storage: Storage) -> Self {
        self.config.storage = storage;
        self
    }
    /// Read rule of sum-code memories.
    pub fn read(mut self, read: Read) -> Self {
        self.config.read = read;
        self
    }
    /// Answer to an empty neighbourhood.
    pub fn fallback(mut self, fallback: Fallback) -> Self {
        self.config.fallback = fallback;
        self
    }
    /// Number of joints of every state, 1 to [`MAX_JOINTS`].
    pub fn joints(mut self, joints: u32) -> Self {
        self.config.joints = joints;
        self
    }
    /// Quantisation of every joint; with `resolution` 0 the range is given and the level left
    /// to the data ([`MemoryConfig::set_joint_field`]).
    pub fn joint_range(mut self, range: FieldRange) -> Self {
        for j in 0..MAX_JOINTS {
            self.config.set_joint_field(j, range);
        }
        self
    }
    /// Quantisation of all fields; a joint's range with `resolution` 0 leaves its level to
    /// the data ([`MemoryConfig::set_joint_field`]). Set [`MemoryConfigBuilder::joints`]
    /// first: the slots past the joint count are not the memory's and fix nothing.
    pub fn fields(mut self, fields: [FieldRange; DATUM_FIELDS]) -> Self {
        self.config.fields = fields;
        for (j, f) in fields
            .into_iter()
            .enumerate()
            .take(self.config.joint_count())
        {
            self.config.set_joint_field(j, f);
        }
        self
    }
    /// Seed of the memory's random number generator.
    pub fn seed(mut self, seed: u64) -> Self {
        self.config.seed = seed;
        self
    }
    /// Number of folds k.
    pub fn folds(mut self, folds: u32) -> Self {
        self.config.folds = folds;
        self
    }
    /// Read gain κ.
    pub fn read_gain(mut self, kappa: f64) -> Self {
        self.config.read_gain = kappa;
        self
    }
    /// Stream conditioning step.
    pub fn min_step(mut self, step: f64) -> Self {
        self.config.min_step = step;
        self.config.derive.min_step = false;
        self.config.fix_levels();
        self
    }
    /// Jump limit (`None`: derived from the data).
    pub fn max_step(mut self, limit: Option<f64>) -> Self {
        self.config.max_step = limit;
        if limit.is_some() {
            self.config.fix_levels();
        }
        self
    }
    /// What a jump does.
    pub fn jump(mut self, policy: JumpPolicy) -> Self {
        self.config.jump = policy;
        self
    }
    /// The validated configuration. The joint slots past the joint count take the default
    /// range, whatever was set for them: they are not used, and a memory's configuration
    /// is then the same however it was built (or read back from the wire).
    pub fn build(mut self) -> Result<MemoryConfig, ConfigError> {
        self.config.validate()?;
        // An arithmetic address is not quantised: nothing to derive, whatever `derive` said.
        // Counter storage keeps a counter per level, so its size, checked against the
        // limits here, must not change with the data.
        if self.config.mode == Mode::Arithmetic || self.config.storage == Storage::Counters {
            self.config.fix_levels();
        }
        let used = self.config.joint_count();
        self.config.fields[used..MAX_JOINTS].fill(DEFAULT_JOINT_RANGE);
        Ok(self.config)
    }
}
