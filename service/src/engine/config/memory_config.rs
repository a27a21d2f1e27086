//! [`MemoryConfig`], what it derives from the data ([`Derive`]), and its validation.

use serde::{Deserialize, Serialize};

use super::{
    ConfigError, DEFAULT_FIELDS, Fallback, FieldRange, JumpPolicy, MAX_CAPACITY, MAX_FOLDS,
    MAX_MIN_ACTIVE, MAX_RADIUS, MAX_READ_GAIN, MemoryConfigBuilder, Mode, Read, Reallocation,
    Storage,
};
use crate::engine::state::{DATUM_FIELDS, DEFAULT_JOINTS, FIELD_NAMES, MAX_JOINTS, POSE_START};

/// Default κ of every mode (see [`MemoryConfig::defaults`]).
pub const DEFAULT_READ_GAIN: f64 = 0.8;
/// Default `min_step` of an arithmetic memory, degrees (see [`MemoryConfig::defaults`]).
pub const DEFAULT_MIN_STEP_ARITHMETIC: f64 = 6.0;
/// Default `min_step` of a binary memory, quantisation levels (see [`MemoryConfig::defaults`]).
pub const DEFAULT_MIN_STEP_BINARY: f64 = 150.0;
/// Default `min_step` of a sum-code memory, quantisation levels.
pub const DEFAULT_MIN_STEP_SUM_CODE: f64 = 20.0;

/// Everything that defines a memory. Build one with [`MemoryConfig::builder`].
///
/// ```
/// use sdm_service::engine::{MemoryConfig, Mode};
///
/// let config = MemoryConfig::builder(Mode::SumCode).radius(30.0).capacity(5000).build()?;
/// assert_eq!(config.address_bits(), 6 * 3700);
/// # Ok::<(), sdm_service::engine::ConfigError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MemoryConfig {
    /// Representation and distance.
    pub mode: Mode,
    /// Activation radius (inclusive), in the mode's unit (see [`Mode::distance_unit`]),
    /// `0..=MAX_RADIUS`. A derived radius is the read's; the write is then local (see
    /// [`MemoryConfig::writes_locally`]).
    pub radius: f64,
    /// Maximum number of hard locations per fold, `1..=MAX_CAPACITY`.
    pub capacity: u32,
    /// A write whose neighbourhood holds fewer locations allocates new ones up to this
    /// number, `1..=MAX_MIN_ACTIVE` and at most the capacity.
    pub min_active: u32,
    /// A write also allocates a location at its address when no location lies within this
    /// distance of it (`None`: only `min_active` decides, as in Ratitch & Precup). The
    /// default, 0, gives every distinct address of a demonstration its own location, so that
    /// a learnt trajectory is represented entirely by hard locations (the paper's set-up).
    /// `0..=MAX_RADIUS` in the mode's unit.
    pub novelty: Option<f64>,
    /// Which location is reallocated when the memory is full.
    pub reallocation: Reallocation,
    /// Arithmetic learning rate α in Δh = α(x − h), `0..=1`.
    pub learning_rate: f64,
    /// Datum storage of binary and sum-code locations.
    pub storage: Storage,
    /// How a sum-code read combines the neighbourhood (binary always uses the majority).
    pub read: Read,
    /// What to answer when the neighbourhood is empty.
    pub fallback: Fallback,
    /// Joints of every state, `1..=MAX_JOINTS` (DESIGN §16): the address is this many joint
    /// angles. Fixed when the memory is created; a state with more is refused.
    pub joints: u32,
    /// Quantisation of j1..j8, x, y, z, roll, pitch, yaw; the joint slots past `joints` are
    /// not used (but must still be valid ranges). In arithmetic mode only the ranges are
    /// used, to refuse values outside them.
    pub fields: [FieldRange; DATUM_FIELDS],
    /// Seed of the memory's ChaCha8 random number generator.
    pub seed: u64,
    /// k, the number of folds, `1..=MAX_FOLDS`: fold j is addressed by the state j − 1 kept
    /// steps back and stores the next state (Kanerva 1988, ch. 8). 1 is the paper's memory.
    pub folds: u32,
    /// κ in p = mean(d) + κ·(q − mean(a)), `0..=MAX_READ_GAIN`: 0 is the paper's read, 1
    /// applies the neighbourhood's mean displacement at the query instead of at the
    /// neighbourhood's centre, which removes the mean's lag. Joints only (an address has no
    /// pose); binary and sum-code compute it in quantisation levels and decode after.
    ///
    /// With κ > 0 the read is taken over each sequence's member nearest to the query (the
    /// datum's seq_id names the sequence), not over every member; κ = 0 reads every member,
    /// as the paper does. Why: a neighbourhood of several demonstrations holds a few
    /// consecutive samples of each, and their mean blends phases of the motion — it lags
    /// and cuts corners by about the radius, which κ can only partly undo. Each
    /// demonstration's nearest sample is where it is at the query's phase, so the read is
    /// the demonstrations' mean flow there, what a new start should converge onto (with one
    /// demonstration: its nearest sample). Measured on `sim-arm generalise` (tasks A–C, 6
    /// takes, 10/100/1000 Hz, DTW per point): arithmetic at κ 0.5 over every member 1.65 /
    /// 1.72 / 1.74°, over each sequence's nearest 1.52 / 1.33 / 1.53°, at κ 0.8 1.39 / 1.22
    /// / 1.14° against 1.41 / 1.38 / 1.39° for nearest-demonstration replay. It is not a
    /// setting of its own because a memory is created over the wire with κ and the other
    /// settings of the contract, and the paper's read over the wire must stay κ = 0.
    ///
    /// In binary mode the read with a gain differs in three ways, because Hamming distance
    /// over natural binary does not follow the joints (1023 and 1024 levels are 11 bits
    /// apart, 0 and 512 one bit) and the paper's write overwrites the datum of every
    /// location within the radius, near in bits but possibly far along the path: each
    /// sequence's member is the one nearest in levels (L1); a location holding a step from
    /// its address to its datum longer than the 99th percentile of the transitions written
    /// (fold j: j times that) holds another place's continuation and is left out, as is
    /// one farther from the query in levels than the jump limit (near in bits only),
    /// unless every member is such a location; and the members' datum levels are averaged (a
    /// per-bit majority of two different codes is their bitwise AND). When the
    /// neighbourhood holds no intact location and the fallback is `nearest`, the read is
    /// that of the intact location nearest in levels (ties: the lowest location), found
    /// exactly in a k-d tree of the levels, and the prediction is flagged as a fallback.
    pub read_gain: f64,
    /// Stream conditioning, `0..=MAX_RADIUS` in the step metric of
    /// [`Mode::step_unit`]: a streamed sample is kept only once the arm has moved at least
    /// this far from the last kept sample of its sequence; the others are merged (counted
    /// in `History::merged`), and a sequence's last sample is always kept (written when the
    /// sequence ends). 0 keeps every sample.
    pub min_step: f64,
    /// Jump limit in the step metric of [`Mode::step_unit`], `0..=MAX_RADIUS`: a prediction
    /// farther than this from its query is a jump. `None` derives it from the data (see
    /// `Memory::max_step_limit`).
    pub max_step: Option<f64>,
    /// What a jump does.
    pub jump: JumpPolicy,
    /// Which of `radius`, `min_step` and the joints' resolution follow the data (see
    /// [`Derive`]). Set by [`MemoryConfig::defaults`]; the builder's setters clear their
    /// flag.
    pub derive: Derive,
}

/// Which settings a memory derives from what it has learnt instead of taking them as given
/// (DESIGN §14). A derived setting's value in [`MemoryConfig`] is the one in force: the
/// provisional default (the PA10-fitted constant) until the memory has learnt its first
/// take, then the value derived from that take's size ([`super::scale::Scale`]). Explicit
/// settings win: a flag is cleared by the builder's setter.
///
/// [`super::scale::Scale`]: crate::engine::scale::Scale
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub struct Derive {
    /// The activation radius follows the data (and the memory writes locally:
    /// [`MemoryConfig::writes_locally`]).
    pub radius: bool,
    /// The stream conditioning step follows the data.
    pub min_step: bool,
    /// Binary and sum-code: the joints' quantisation step follows the data (their ranges
    /// stay as configured; see [`super::scale::RESOLUTION_LEVELS_PER_EXTENT`]). Cleared by
    /// anything that fixes what a level is: the joints' fields given with a resolution (a
    /// range with resolution 0 gives only the range, [`FieldRange::derived`]), or a setting
    /// counted in levels or bits (radius, conditioning step, jump limit) given. Never set in
    /// arithmetic mode, whose addresses are not quantised, nor with counter storage, whose
    /// size follows the number of levels.
    ///
    /// [`super::scale::RESOLUTION_LEVELS_PER_EXTENT`]: crate::engine::scale::RESOLUTION_LEVELS_PER_EXTENT
    pub resolution: bool,
}

impl Derive {
    /// Every scale-dependent setting follows the data (the defaults).
    pub const ALL: Self = Self {
        radius: true,
        min_step: true,
        resolution: true,
    };
    /// Every setting is as given (the paper's set-up, and every snapshot before format 3).
    pub const NONE: Self = Self {
        radius: false,
        min_step: false,
        resolution: false,
    };

    /// Whether anything is derived.
    pub fn any(self) -> bool {
        self.radius || self.min_step || self.resolution
    }

    /// [`Derive::ALL`] as far as `mode` has the setting: no quantisation to derive in
    /// arithmetic mode.
    pub fn all_for(mode: Mode) -> Self {
        Self {
            resolution: mode != Mode::Arithmetic,
            ..Self::ALL
        }
    }
}

impl MemoryConfig {
    /// The defaults for a mode: radius and conditioning step derived from the data
    /// ([`Derive::ALL`], see [`super::scale`]: the memory's first take sets its scale, and
    /// until it ends the values in force are the provisional ones below), capacity 10000,
    /// `min_active` 1, novelty 0, α = 0.02, single-bit storage, mean read (binary: majority
    /// at κ 0), nearest-location fallback, the arm's default fields, one fold, a jump limit
    /// derived from the data and only flagged.
    ///
    /// The provisional values — and the ratios to a take's size that the derived ones keep
    /// (a take of the PA10 tasks spans 150–220°) — are the radius 10 and, measured on tasks
    /// A–C recorded at 10, 100 and 1000 Hz (sim-arm `tests/real_recordings.rs`), the read and
    /// conditioning that follow any of those recordings to the end:
    ///
    /// - arithmetic: κ = 0.8, `min_step` 6° (a little over half the radius). κ is also how
    ///   fast a start off the demonstrations converges onto their flow: the offset shrinks to
    ///   κ of itself per step. A person's takes start a few degrees apart and their offsets
    ///   fade over about a third of the path, so a held-out take keeps its own offset that
    ///   long; κ 0.5 (the earlier default) converged within two steps and scored 1.52 /
    ///   1.33 / 1.53° DTW per point on `sim-arm generalise` at 10 / 100 / 1000 Hz, κ 0.8
    ///   scores 1.39 / 1.22 / 1.14°, κ 0.9 1.49 / 1.36 / 1.27° (replay: 1.41 / 1.38 / 1.39°);
    ///   κ 1 keeps an offset for ever. The read over each sequence's nearest member has no
    ///   lag of a neighbourhood's mean to undo, so a κ below 1 does not stall;
    /// - sum-code: κ = 0.8, `min_step` 20 levels (2° of joint travel, L1, at 0.1° levels);
    ///   κ 0.5 scored 1.47 / 1.44 / 1.44° on the same benchmark, κ 0.8 1.31 / 1.31 / 1.33°;
    /// - binary: κ = 0.8, `min_step` 150 levels (15° of joint travel, L1). A Hamming ball
    ///   over natural binary holds codes hundreds of levels apart (one high bit), and the
    ///   paper's write overwrites every location in it, so the read with a gain is taken
    ///   in levels: each take's member nearest by L1, of the locations that still hold
    ///   their own continuation, their data levels averaged, and the nearest such location
    ///   in levels when the ball holds none (see [`MemoryConfig::read_gain`]). The wide
    ///   spacing keeps a write's 10 bits from reaching the previous sample of its own take,
    ///   whose continuation it would otherwise overwrite with its own, a skip. On `sim-arm
    ///   generalise` (10 / 100 / 1000 Hz, against replay's 1.41 / 1.38 / 1.39°): κ 0 with
    ///   100 levels (the earlier default) scored 1.62 / 1.99 / 1.75° with 13–17 of 18
    ///   goals; the read in levels at κ 0.8 1.42 / 1.32 / 1.35° with 100 levels, 1.36 /
    ///   1.30 / 1.34° with 150, 1.38 / 1.37 / 1.35° with 200; κ 0.7 1.34 / 1.37 / 1.39°,
    ///   κ 0.9 1.51 / 1.40 / 1.30° (150 levels). Every goal is reached at 150 levels with
    ///   κ 0.8 on variation seeds 0–3. κ 0.8 over the Hamming-nearest member with the
    ///   bitwise majority (100 levels) jumped: 9.9 / 10.5 / 6.3°, 7–12 of 18 goals.
    ///
    /// The paper's own set-up is [`MemoryConfig::paper`].
    ///
    /// [`super::scale`]: crate::engine::scale
    pub fn defaults(mode: Mode) -> Self {
        Self {
            mode,
            radius: 10.0,
            capacity: 10_000,
            min_active: 1,
            novelty: Some(0.0),
            reallocation: Reallocation::Random,
            learning_rate: 0.02,
            storage: Storage::SingleBit,
            read: if mode == Mode::Binary {
                Read::Majority
            } else {
                Read::Mean
            },
            fallback: Fallback::Nearest,
            joints: DEFAULT_JOINTS as u32,
            fields: DEFAULT_FIELDS,
            seed: 0,
            folds: 1,
            read_gain: DEFAULT_READ_GAIN,
            min_step: match mode {
                Mode::Arithmetic => DEFAULT_MIN_STEP_ARITHMETIC,
                Mode::Binary => DEFAULT_MIN_STEP_BINARY,
                Mode::SumCode => DEFAULT_MIN_STEP_SUM_CODE,
            },
            max_step: None,
            jump: JumpPolicy::Flag,
            derive: Derive::all_for(mode),
        }
    }

    /// Whether a write stores its datum only at the locations at its own address (and those
    /// it allocates), leaving the other locations within the radius as they were: so in a
    /// memory whose radius follows the data ([`Derive::radius`]); one given a radius writes
    /// as the paper does, into every location within it.
    ///
    /// The read with a gain takes each location's datum as the continuation from that
    /// location's own address (κ·(q − mean(a)) moves the read by the query's offset from
    /// the addresses). The paper's write breaks that: a take written after another
    /// overwrites the earlier take's locations within the radius with its own
    /// continuation, which starts elsewhere. Sum-code at its derived step and radius
    /// ([`super::scale::SUM_CODE_RADIUS_PER_STEP`], a radius wide enough to average the
    /// neighbouring takes) scores, with the paper's write and writing locally: on tasks A–C
    /// with takes 3° apart (`sim-arm generalise`, 10 / 100 / 1000 Hz, replay 1.41 / 1.39 /
    /// 1.39°) 1.60 / 1.63 / 1.62° and 1.13 / 1.08 / 1.07°; on the issue-22 grid 0.96 and
    /// 0.81 of the nearest-take replay, 500 and 504 goals of 504. Arithmetic (an existing
    /// location moves by only α = 0.02 of a write) scores 0.812 and 0.811, binary (its
    /// radius kept below its takes' own spacing) 0.906 and 0.907.
    ///
    /// [`super::scale::SUM_CODE_RADIUS_PER_STEP`]: crate::engine::scale::SUM_CODE_RADIUS_PER_STEP
    pub fn writes_locally(&self) -> bool {
        self.derive.radius
    }

    /// The paper's memory (Jockel et al.): the defaults with one fold, the paper's read
    /// (κ = 0) and no stream conditioning — the set-up of Table I, stated explicitly so that
    /// a change of the defaults does not change it.
    pub fn paper(mode: Mode) -> Self {
        Self {
            folds: 1,
            read_gain: 0.0,
            min_step: 0.0,
            max_step: None,
            jump: JumpPolicy::Flag,
            derive: Derive::NONE,
            ..Self::defaults(mode)
        }
    }

    /// A builder starting from [`MemoryConfig::defaults`].
    pub fn builder(mode: Mode) -> MemoryConfigBuilder {
        MemoryConfigBuilder {
            config: Self::defaults(mode),
        }
    }

    /// A builder starting from [`MemoryConfig::paper`].
    pub fn paper_builder(mode: Mode) -> MemoryConfigBuilder {
        MemoryConfigBuilder {
            config: Self::paper(mode),
        }
    }

    /// Checks that the configuration makes sense: every setting within its documented
    /// range, nothing NaN.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let distance = |x: f64| (0.0..=MAX_RADIUS).contains(&x);
        if !distance(self.radius) {
            return Err(ConfigError::Radius(self.radius));
        }
        if self.capacity == 0 {
            return Err(ConfigError::ZeroCapacity);
        }
        if self.capacity > MAX_CAPACITY {
            return Err(ConfigError::CapacityTooLarge(self.capacity));
        }
        if self.min_active == 0 {
            return Err(ConfigError::ZeroMinActive);
        }
        if self.min_active > MAX_MIN_ACTIVE {
            return Err(ConfigError::MinActiveTooLarge(self.min_active));
        }
        if self.min_active > self.capacity {
            return Err(ConfigError::MinActiveAboveCapacity {
                min_active: self.min_active,
                capacity: self.capacity,
            });
        }
        if let Some(n) = self.novelty
            && !distance(n)
        {
            return Err(ConfigError::Novelty(n));
        }
        if !(1..=MAX_FOLDS).contains(&self.folds) {
            return Err(ConfigError::Folds(self.folds));
        }
        if !(0.0..=MAX_READ_GAIN).contains(&self.read_gain) {
            return Err(ConfigError::ReadGain(self.read_gain));
        }
        if !distance(self.min_step) {
            return Err(ConfigError::MinStep(self.min_step));
        }
        if let Some(m) = self.max_step
            && !distance(m)
        {
            return Err(ConfigError::MaxStep(m));
        }
        if !(0.0..=1.0).contains(&self.learning_rate) {
            return Err(ConfigError::LearningRate(self.learning_rate));
        }
        if self.mode == Mode::Binary && self.read == Read::Mean {
            return Err(ConfigError::BinaryMeanRead);
        }
        if !(1..=MAX_JOINTS as u32).contains(&self.joints) {
            return Err(ConfigError::Joints(self.joints));
        }
        for (i, f) in self.fields.iter().enumerate() {
            validate_field(FIELD_NAMES[i], f)?;
        }
        if self.mode == Mode::Binary {
            let bits: u32 = self
                .joint_fields()
                .iter()
                .map(FieldRange::binary_width)
                .sum();
            if bits > 128 {
                return Err(ConfigError::BinaryAddressTooWide(bits));
            }
        }
        Ok(())
    }

    /// The number of joints, as an index bound.
    pub fn joint_count(&self) -> usize {
        (self.joints as usize).min(MAX_JOINTS)
    }

    /// Sets joint `j`'s quantisation. A range with `resolution` 0 ([`FieldRange::derived`])
    /// leaves the level to the data: it takes the whole number of levels nearest to 0.1° until
    /// the memory derives its own, unless something else fixes the level. Any other
    /// resolution fixes it ([`MemoryConfig::fix_levels`]), as a range given whole does.
    pub fn set_joint_field(&mut self, j: usize, f: FieldRange) {
        let resolved = f.resolved();
        if resolved == f {
            self.fix_levels();
        }
        self.fields[j] = resolved;
    }

    /// Keeps the joints' quantisation as configured ([`Derive::resolution`] cleared): a
    /// setting counted in levels or bits, or the joints' fields, has been given, and a level
    /// must stay what it was when they were given.
    pub fn fix_levels(&mut self) {
        self.derive.resolution = false;
    }

    /// The quantisation of the joints in use.
    pub fn joint_fields(&self) -> &[FieldRange] {
        &self.fields[..self.joint_count()]
    }

    /// The datum fields in use, in datum order: the joints, then the pose.
    pub fn used_fields(&self) -> impl Iterator<Item = usize> + use<> {
        (0..self.joint_count()).chain(POSE_START..DATUM_FIELDS)
    }

    /// Width of an address in bits (binary and sum-code), or the number of joints (arithmetic).
    pub fn address_bits(&self) -> u32 {
        let joints = self.joint_fields();
        match self.mode {
            Mode::Arithmetic => self.joints,
            Mode::Binary => joints.iter().map(FieldRange::binary_width).sum(),
            Mode::SumCode => joints.iter().map(FieldRange::levels).sum(),
        }
    }

    /// An upper estimate of the heap bytes this memory holds when every fold is at capacity:
    /// the stored columns, the derived search structures (k-d tree leaves and nodes with
    /// their copies of the addresses, packed binary words and their multi-index beside
    /// binary's tree, the recency order), the sum-code
    /// level sums and the bounded per-sequence tables. The daemon checks it against its
    /// budget before creating a memory, so it errs high (the tree is counted at twice its
    /// points, for leaves half full after removals).
    pub fn max_bytes(&self) -> u64 {
        // Every joint slot is stored (see `DATUM_FIELDS`), in the address columns, the data
        // rows and the tree's points alike, whatever the memory's joint count.
        let joints = MAX_JOINTS as u64;
        let (addr, data, packed, tree) = match self.mode {
            Mode::Arithmetic => (joints * 8, DATUM_FIELDS as u64 * 8, 0, 2 * (joints * 8 + 4)),
            Mode::Binary => {
                let data = match self.storage {
                    Storage::SingleBit => DATUM_FIELDS as u64 * 2,
                    Storage::Counters => u64::from(self.datum_bits()),
                };
                let words = if self.address_bits() > 64 { 16 } else { 8 };
                // The multi-index over the codes, spread over the locations.
                let index = crate::engine::modes::mih_max_bytes(self.address_bits(), self.capacity)
                    .div_ceil(u64::from(self.capacity.max(1)));
                // And the k-d tree of the levels, for the fallback of the read with a gain.
                let (index, tree) = if self.capacity >= crate::engine::modes::INDEX_MIN_CAPACITY {
                    (index, 2 * (joints * 2 + 4))
                } else {
                    (0, 0)
                };
                (joints * 2, data, words + index, tree)
            }
            Mode::SumCode => {
                let data = match self.storage {
                    Storage::SingleBit => DATUM_FIELDS as u64 * 2,
                    Storage::Counters => u64::from(self.datum_bits()),
                };
                (joints * 2, data, 0, 2 * (joints * 2 + 4))
            }
        };
        // Nodes and bounding boxes of the tree: one per leaf of at least a few points.
        let nodes = if tree > 0 { 64 } else { 0 };
        let recency = if self.reallocation == Reallocation::LeastRecentlyUsed {
            8
        } else {
            0
        };
        // seq_id, index, last_used.
        let per_location = addr + data + 16 + packed + tree + nodes + recency;
        let level_sums = match self.mode {
            Mode::SumCode => self
                .joint_fields()
                .iter()
                .map(|f| u64::from(f.levels()) * 16)
                .sum(),
            _ => 0,
        };
        let fold = u64::from(self.capacity) * per_location + level_sums;
        // The table of recently ended sequences and the transition-length histogram.
        let fixed = 4096 * 16 + 4096;
        u64::from(self.folds) * fold + fixed
    }

    /// Width of a datum in bits (binary and sum-code), or the number of fields (arithmetic).
    pub fn datum_bits(&self) -> u32 {
        match self.mode {
            Mode::Arithmetic => self.joints + 6,
            Mode::Binary => self
                .used_fields()
                .map(|f| self.fields[f].binary_width())
                .sum(),
            Mode::SumCode => self.used_fields().map(|f| self.fields[f].levels()).sum(),
        }
    }
}

fn validate_field(name: &'static str, f: &FieldRange) -> Result<(), ConfigError> {
    let bad = |reason: &'static str| ConfigError::Field {
        field: name,
        reason,
    };
    if !(f.min.is_finite() && f.max.is_finite() && f.resolution.is_finite()) {
        return Err(bad("min, max and resolution must be finite"));
    }
    if f.min >= f.max {
        return Err(bad("the range is empty (min must be below max)"));
    }
    if f.resolution <= 0.0 {
        return Err(bad("the resolution must be positive"));
    }
    let steps = (f.max - f.min) / f.resolution;
    if (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
        return Err(bad(
            "(max - min) / resolution must be a whole number of levels",
        ));
    }
    if !(2.0..=65535.0).contains(&steps.round()) {
        return Err(bad("a field needs between 2 and 65535 levels"));
    }
    Ok(())
}
