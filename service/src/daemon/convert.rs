//! Translation between the wire contract (`sdm_proto`) and the engine.

use sdm_proto::{
    DEFAULT_JOINT_COUNT, ErrorCode, MAX_HISTORY, MAX_JOINTS, PREDICTION_FLAG_CLAMPED,
    PREDICTION_FLAG_JUMP, PREDICTION_FLAG_REFUSED, Refusal, Request, SPEC_CAPACITY, SPEC_FOLDS,
    SPEC_JOINT_COUNT, SPEC_LEARNING_RATE, SPEC_MAX_STEP, SPEC_MIN_ACTIVE, SPEC_MIN_STEP,
    SPEC_NOVELTY, SPEC_PRESENT_KNOWN, SPEC_RADIUS, SPEC_READ_GAIN, SPEC_SEED, WireField,
    WireMemorySpec, WirePrediction, WireState, field,
};

use crate::engine::{
    ConfigError, Fallback, FieldRange, JumpPolicy, MemoryConfig, Mode, POSE_START, PredictError,
    Prediction, Read, Reallocation, State, Storage, ValueError, WriteError,
};

fn refusal(code: ErrorCode, message: impl Into<String>) -> Refusal {
    Refusal {
        code,
        message: message.into(),
    }
}

fn unknown_code(what: &str, e: impl std::fmt::Display) -> Refusal {
    refusal(ErrorCode::InvalidRequest, format!("{what}: {e}"))
}

/// The engine's view of a wire state of a memory of `joints` joints.
pub(crate) fn state_from_wire(w: &WireState, joints: usize) -> Result<State, Refusal> {
    joints_from_wire(w, joints).map(|slots| State {
        seq_id: w.seq_id,
        index: w.index,
        joints: slots,
        pose: w.pose,
    })
}

/// The joints of a wire state for a memory of `joints` joints: another `joint_count`, or a
/// value in a slot past the count, is a wrong dimension — a sender that fills a slot past
/// the count has an arm with more joints than the memory, whatever `joint_count` says, and
/// the same rule holds for `Request::history`.
pub(crate) fn joints_from_wire(w: &WireState, joints: usize) -> Result<[f64; MAX_JOINTS], Refusal> {
    if usize::try_from(w.joint_count).ok() != Some(joints) {
        return Err(refusal(
            ErrorCode::WrongDimension,
            format!(
                "this memory's states have {joints} joints, the request has {}",
                w.joint_count
            ),
        ));
    }
    slots_past(&w.joints_deg, joints).map_err(|slot| {
        refusal(
            ErrorCode::WrongDimension,
            format!(
                "joints_deg[{slot}] holds {} but a state of {joints} joints leaves it zero",
                w.joints_deg[slot]
            ),
        )
    })
}

/// The slots, if every one from `joints` on is zero; else the first that is not.
fn slots_past(slots: &[f64; MAX_JOINTS], joints: usize) -> Result<[f64; MAX_JOINTS], usize> {
    match slots.iter().skip(joints).position(|&v| v != 0.0) {
        Some(k) => Err(joints + k),
        None => Ok(*slots),
    }
}

/// A prediction's query and the states before it, as taken off the wire (`[0]` the query).
/// On the stack: a request carries at most 1 + [`MAX_HISTORY`] of them, and a `Vec` was an
/// allocation and a free on every prediction's path.
#[derive(Debug)]
pub(crate) struct History {
    rows: [[f64; MAX_JOINTS]; 1 + MAX_HISTORY],
    len: usize,
}

impl std::ops::Deref for History {
    type Target = [[f64; MAX_JOINTS]];

    fn deref(&self) -> &Self::Target {
        &self.rows[..self.len]
    }
}

/// The query and the history of a predict for a memory of `joints` joints: the current
/// joints first, then the earlier states, most recent first, each with the query's joint
/// count. Entries past `history_len` must be zero, like unused joint slots: values there
/// mean a sender whose count and data disagree, and a silently shorter history would read
/// other folds.
pub(crate) fn history_from_wire(r: &Request, joints: usize) -> Result<History, Refusal> {
    let current = joints_from_wire(&r.state, joints)?;
    let used = r.history().len();
    if let Some(k) = r.history[used..]
        .iter()
        .position(|h| h.iter().any(|&v| v != 0.0))
    {
        return Err(refusal(
            ErrorCode::WrongDimension,
            format!(
                "history[{}] holds values but history_len is {}",
                used + k,
                r.history_len
            ),
        ));
    }
    let mut out = History {
        rows: [[0.0; MAX_JOINTS]; 1 + MAX_HISTORY],
        len: 1 + used,
    };
    out.rows[0] = current;
    for (k, h) in r.history().iter().enumerate() {
        out.rows[1 + k] = slots_past(h, joints).map_err(|_| {
            refusal(
                ErrorCode::WrongDimension,
                format!("history[{k}] has values past joint {joints}"),
            )
        })?;
    }
    Ok(out)
}

/// An engine state of a memory of `joints` joints on the wire.
pub(crate) fn state_to_wire(s: &State, joints: usize) -> WireState {
    let mut w = WireState::zeroed();
    w.seq_id = s.seq_id;
    w.index = s.index;
    w.joint_count = joints as u32;
    w.joints_deg = s.joints;
    w.pose = s.pose;
    w
}

/// A prediction on the wire; undefined distances are NaN. `limit` is the jump limit in force,
/// `step` the distance from the query to the prediction as read (before any clamp), if
/// there is one; a jump's own step takes its place.
pub(crate) fn prediction_to_wire(
    p: &Prediction,
    joints: usize,
    limit: Option<f64>,
    step: Option<f64>,
) -> WirePrediction {
    let mut w = WirePrediction::zeroed();
    w.step = step.unwrap_or(f64::NAN);
    w.max_step = limit.unwrap_or(f64::NAN);
    if let Some(jump) = &p.jump {
        w.flags |= PREDICTION_FLAG_JUMP;
        w.step = jump.step;
        w.max_step = jump.limit;
        w.flags |= match jump.action {
            JumpPolicy::Flag => 0,
            JumpPolicy::Clamp => PREDICTION_FLAG_CLAMPED,
            JumpPolicy::Refuse => PREDICTION_FLAG_REFUSED,
        };
    }
    if let Some(s) = &p.state {
        w.has_state = 1;
        w.state = state_to_wire(s, joints);
    }
    w.fell_back = u32::from(p.fell_back);
    w.neighbours = p.diagnostics.neighbours;
    w.nearest = p.diagnostics.nearest.unwrap_or(f64::NAN);
    w.second_nearest = p.diagnostics.second_nearest.unwrap_or(f64::NAN);
    w.mean_distance = p.diagnostics.mean_distance.unwrap_or(f64::NAN);
    w.engine_ns = u64::try_from(p.diagnostics.engine_time.as_nanos()).unwrap_or(u64::MAX);
    w
}

fn value_refusal(e: &ValueError) -> Refusal {
    let code = match e {
        ValueError::NotFinite { .. } => ErrorCode::InvalidNumber,
        ValueError::OutOfRange { .. } => ErrorCode::OutOfRange,
        ValueError::Unused { .. } => ErrorCode::WrongDimension,
    };
    refusal(code, e.to_string())
}

/// The error code and message of a refused prediction.
pub(crate) fn predict_refusal(e: &PredictError) -> Refusal {
    match e {
        PredictError::WrongDimension { .. } => refusal(ErrorCode::WrongDimension, e.to_string()),
        PredictError::Value(v) => value_refusal(v),
    }
}

/// The error code and message of a refused write.
pub(crate) fn write_refusal(e: &WriteError) -> Refusal {
    match e {
        WriteError::WrongDimension { .. } => refusal(ErrorCode::WrongDimension, e.to_string()),
        WriteError::Value(v) => value_refusal(v),
        WriteError::NotIncreasing { .. } => {
            refusal(ErrorCode::SequenceNotIncreasing, e.to_string())
        }
    }
}

fn mode_to_wire(m: Mode) -> sdm_proto::Mode {
    match m {
        Mode::Arithmetic => sdm_proto::Mode::Arithmetic,
        Mode::Binary => sdm_proto::Mode::Binary,
        Mode::SumCode => sdm_proto::Mode::SumCode,
    }
}

fn mode_from_wire(m: sdm_proto::Mode) -> Mode {
    match m {
        sdm_proto::Mode::Arithmetic => Mode::Arithmetic,
        sdm_proto::Mode::Binary => Mode::Binary,
        sdm_proto::Mode::SumCode => Mode::SumCode,
    }
}

fn field_to_wire(f: &FieldRange) -> WireField {
    WireField::new(f.min, f.max, f.resolution)
}

/// The effective settings of a memory, every default resolved.
pub(crate) fn config_to_spec(c: &MemoryConfig) -> WireMemorySpec {
    let mut s = WireMemorySpec::zeroed();
    s.mode = mode_to_wire(c.mode).code();
    s.storage = match c.storage {
        Storage::SingleBit => sdm_proto::Storage::SingleBit,
        Storage::Counters => sdm_proto::Storage::Counters,
    }
    .code();
    s.read = match c.read {
        Read::Mean => sdm_proto::ReadRule::Mean,
        Read::Majority => sdm_proto::ReadRule::Majority,
    }
    .code();
    s.fallback = match c.fallback {
        Fallback::None => sdm_proto::Fallback::None,
        Fallback::Nearest => sdm_proto::Fallback::Nearest,
    }
    .code();
    s.reallocation = match c.reallocation {
        Reallocation::Random => sdm_proto::Reallocation::Random,
        Reallocation::LeastRecentlyUsed => sdm_proto::Reallocation::LeastRecentlyUsed,
    }
    .code();
    s.allocation = sdm_proto::Allocation::Dynamic.code();
    s.jump = jump_to_wire(c.jump).code();
    s.present = SPEC_PRESENT_KNOWN & !derived_bits(c);
    s.capacity = c.capacity;
    s.min_active = c.min_active;
    s.folds = c.folds;
    s.joint_count = c.joints;
    s.radius = c.radius;
    s.learning_rate = c.learning_rate;
    s.seed = c.seed;
    s.novelty = c.novelty.unwrap_or(-1.0);
    s.read_gain = c.read_gain;
    s.min_step = c.min_step;
    if let Some(m) = c.max_step {
        s.present |= SPEC_MAX_STEP;
        s.max_step = m;
    }
    for j in 0..c.joint_count() {
        s.fields[field::joint(j)] = field_to_wire(&c.fields[j]);
    }
    for k in 0..6 {
        s.fields[field::X + k] = field_to_wire(&c.fields[POSE_START + k]);
    }
    s
}

/// The `SPEC_*` bits of the settings that follow the data (`WireStats::derived`).
pub(crate) fn derived_bits(c: &MemoryConfig) -> u32 {
    let mut bits = 0;
    if c.derive.radius {
        bits |= SPEC_RADIUS;
    }
    if c.derive.min_step {
        bits |= SPEC_MIN_STEP;
    }
    if c.max_step.is_none() {
        bits |= SPEC_MAX_STEP;
    }
    if c.derive.resolution {
        bits |= sdm_proto::DERIVED_RESOLUTION;
    }
    bits
}

/// The engine configuration a `CreateMemory` asks for; zeros take the defaults.
pub(crate) fn spec_to_config(s: &WireMemorySpec) -> Result<MemoryConfig, Refusal> {
    let mode = s
        .mode()
        .map_err(|e| unknown_code("mode", e))?
        .map_or(Mode::Arithmetic, mode_from_wire);
    if let Some(sdm_proto::Allocation::Fixed) =
        s.allocation().map_err(|e| unknown_code("allocation", e))?
    {
        return Err(refusal(
            ErrorCode::InvalidRequest,
            "allocation = fixed (Kanerva's random set) is served by the engine library only, not for arm memories: create the memory with dynamic allocation",
        ));
    }
    if s.present & !SPEC_PRESENT_KNOWN != 0 {
        return Err(refusal(
            ErrorCode::InvalidRequest,
            format!(
                "unknown spec.present bits {:#x}",
                s.present & !SPEC_PRESENT_KNOWN
            ),
        ));
    }
    let joints = s
        .get(SPEC_JOINT_COUNT, s.joint_count)
        .unwrap_or(DEFAULT_JOINT_COUNT);
    if !(1..=MAX_JOINTS as u32).contains(&joints) {
        return Err(refusal(
            ErrorCode::OutOfRange,
            format!("a memory has 1 to {MAX_JOINTS} joints, the spec asks for {joints}"),
        ));
    }
    let mut b = MemoryConfig::builder(mode).joints(joints);
    if let Some(st) = s.storage().map_err(|e| unknown_code("storage", e))? {
        b = b.storage(match st {
            sdm_proto::Storage::SingleBit => Storage::SingleBit,
            sdm_proto::Storage::Counters => Storage::Counters,
        });
    }
    if let Some(r) = s.read_rule().map_err(|e| unknown_code("read", e))? {
        b = b.read(match r {
            sdm_proto::ReadRule::Mean => Read::Mean,
            sdm_proto::ReadRule::Majority => Read::Majority,
        });
    }
    if let Some(f) = s.fallback().map_err(|e| unknown_code("fallback", e))? {
        b = b.fallback(match f {
            sdm_proto::Fallback::Nearest => Fallback::Nearest,
            sdm_proto::Fallback::None => Fallback::None,
        });
    }
    if let Some(r) = s
        .reallocation()
        .map_err(|e| unknown_code("reallocation", e))?
    {
        b = b.reallocation(match r {
            sdm_proto::Reallocation::Random => Reallocation::Random,
            sdm_proto::Reallocation::LeastRecentlyUsed => Reallocation::LeastRecentlyUsed,
        });
    }
    let numbers = [
        ("radius", SPEC_RADIUS, s.radius),
        ("learning_rate", SPEC_LEARNING_RATE, s.learning_rate),
        ("novelty", SPEC_NOVELTY, s.novelty),
        ("read_gain", SPEC_READ_GAIN, s.read_gain),
        ("min_step", SPEC_MIN_STEP, s.min_step),
        ("max_step", SPEC_MAX_STEP, s.max_step),
    ];
    if let Some((name, _, v)) = numbers
        .iter()
        .find(|(_, bit, v)| s.has(*bit) && !v.is_finite())
    {
        return Err(refusal(
            ErrorCode::InvalidNumber,
            format!("{name} is not a finite number ({v})"),
        ));
    }
    if let Some(j) = s.jump_policy().map_err(|e| unknown_code("jump", e))? {
        b = b.jump(jump_from_wire(j));
    }
    if let Some(v) = s.get(SPEC_SEED, s.seed) {
        b = b.seed(v);
    }
    if let Some(v) = s.get(SPEC_CAPACITY, s.capacity) {
        b = b.capacity(v);
    }
    if let Some(v) = s.get(SPEC_MIN_ACTIVE, s.min_active) {
        b = b.min_active(v);
    }
    if let Some(v) = s.get(SPEC_FOLDS, s.folds) {
        b = b.folds(v);
    }
    if let Some(v) = s.get(SPEC_RADIUS, s.radius) {
        b = b.radius(v);
    }
    if let Some(v) = s.get(SPEC_LEARNING_RATE, s.learning_rate) {
        b = b.learning_rate(v);
    }
    if let Some(v) = s.get(SPEC_NOVELTY, s.novelty) {
        b = b.novelty((v >= 0.0).then_some(v));
    }
    if let Some(v) = s.get(SPEC_READ_GAIN, s.read_gain) {
        b = b.read_gain(v);
    }
    if let Some(v) = s.get(SPEC_MIN_STEP, s.min_step) {
        b = b.min_step(v);
    }
    if let Some(v) = s.get(SPEC_MAX_STEP, s.max_step) {
        b = b.max_step(Some(v));
    }
    if let Some((i, _)) = s
        .fields
        .iter()
        .enumerate()
        .find(|(_, f)| !(f.min.is_finite() && f.max.is_finite() && f.resolution.is_finite()))
    {
        return Err(refusal(
            ErrorCode::InvalidNumber,
            format!("field {} is not finite", field::NAMES[i]),
        ));
    }
    let mut config = b.build().map_err(|e| config_refusal(&e))?;
    for j in 0..MAX_JOINTS {
        let f = &s.fields[field::joint(j)];
        if f.is_default() {
            continue;
        }
        if j >= config.joint_count() {
            return Err(refusal(
                ErrorCode::WrongDimension,
                format!(
                    "field j{} is set but the memory has {} joints",
                    j + 1,
                    config.joints
                ),
            ));
        }
        config.set_joint_field(j, FieldRange::new(f.min, f.max, f.resolution));
    }
    for k in 0..6 {
        let f = &s.fields[field::X + k];
        if !f.is_default() {
            config.fields[POSE_START + k] = FieldRange::new(f.min, f.max, f.resolution);
        }
    }
    config.validate().map_err(|e| config_refusal(&e))?;
    Ok(config)
}

/// The code of a refused configuration: a setting above its documented maximum is
/// `limit-reached`, settings that contradict each other `config-conflict`, anything else out
/// of its documented range `out-of-range` (NaN is caught as `invalid-number` before). A
/// field's quantisation is one setting, not several: an empty range, a resolution that is
/// not positive or does not cut the range into 2..=65535 whole levels is out of range.
pub(crate) fn config_refusal(e: &ConfigError) -> Refusal {
    let code = match e {
        ConfigError::CapacityTooLarge(_) | ConfigError::MinActiveTooLarge(_) => {
            ErrorCode::LimitReached
        }
        ConfigError::BinaryMeanRead
        | ConfigError::MinActiveAboveCapacity { .. }
        | ConfigError::BinaryAddressTooWide(_) => ErrorCode::ConfigConflict,
        ConfigError::Radius(_)
        | ConfigError::ZeroCapacity
        | ConfigError::ZeroMinActive
        | ConfigError::Novelty(_)
        | ConfigError::Folds(_)
        | ConfigError::ReadGain(_)
        | ConfigError::MinStep(_)
        | ConfigError::MaxStep(_)
        | ConfigError::LearningRate(_)
        | ConfigError::Joints(_)
        | ConfigError::Field { .. } => ErrorCode::OutOfRange,
    };
    refusal(code, e.to_string())
}

fn jump_to_wire(j: JumpPolicy) -> sdm_proto::JumpPolicy {
    match j {
        JumpPolicy::Flag => sdm_proto::JumpPolicy::Flag,
        JumpPolicy::Clamp => sdm_proto::JumpPolicy::Clamp,
        JumpPolicy::Refuse => sdm_proto::JumpPolicy::Refuse,
    }
}

fn jump_from_wire(j: sdm_proto::JumpPolicy) -> JumpPolicy {
    match j {
        sdm_proto::JumpPolicy::Flag => JumpPolicy::Flag,
        sdm_proto::JumpPolicy::Clamp => JumpPolicy::Clamp,
        sdm_proto::JumpPolicy::Refuse => JumpPolicy::Refuse,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_daemon_serves_the_engines_mean_distance_limit() {
        assert_eq!(
            u64::from(crate::engine::MEAN_DISTANCE_EXACT_LIMIT),
            sdm_proto::MEAN_DISTANCE_EXACT_LIMIT
        );
    }

    #[test]
    fn a_zeroed_spec_is_the_default_memory() {
        let c = spec_to_config(&WireMemorySpec::zeroed()).unwrap();
        assert_eq!(c, MemoryConfig::defaults(Mode::Arithmetic));
    }

    #[test]
    fn effective_specs_round_trip() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            let c = MemoryConfig::builder(mode)
                .radius(30.0)
                .capacity(77)
                .storage(Storage::Counters)
                .read(Read::Majority)
                .fallback(Fallback::None)
                .novelty(None)
                .seed(9)
                .joint_range(FieldRange::new(-90.0, 90.0, 0.5))
                .folds(2)
                .read_gain(0.5)
                .min_step(1.5)
                .max_step(Some(20.0))
                .jump(JumpPolicy::Clamp)
                .build()
                .unwrap();
            assert_eq!(spec_to_config(&config_to_spec(&c)).unwrap(), c);
        }
    }

    #[test]
    fn unsupported_or_nonsense_specs_are_refused() {
        let code = |f: fn(&mut WireMemorySpec)| {
            let mut s = WireMemorySpec::zeroed();
            f(&mut s);
            spec_to_config(&s).unwrap_err().code
        };
        assert_eq!(code(|s| s.mode = 99), ErrorCode::InvalidRequest);
        assert_eq!(code(|s| s.jump = 9), ErrorCode::InvalidRequest);
        assert_eq!(code(|s| s.present = 1 << 20), ErrorCode::InvalidRequest);
        assert_eq!(code(|s| s.allocation = 2), ErrorCode::InvalidRequest);
        let folds = |s: &mut WireMemorySpec| {
            s.present = SPEC_FOLDS;
            s.folds = 9;
        };
        assert_eq!(code(folds), ErrorCode::OutOfRange);
        let joints = |s: &mut WireMemorySpec| {
            s.present = SPEC_JOINT_COUNT;
            s.joint_count = 9;
        };
        assert_eq!(code(joints), ErrorCode::OutOfRange);
        let none = |s: &mut WireMemorySpec| {
            s.present = SPEC_JOINT_COUNT;
            s.joint_count = 0;
        };
        assert_eq!(code(none), ErrorCode::OutOfRange);
        let past = |s: &mut WireMemorySpec| {
            s.present = SPEC_JOINT_COUNT;
            s.joint_count = 5;
            s.fields[field::joint(5)] = WireField {
                min: -10.0,
                max: 10.0,
                resolution: 1.0,
            };
        };
        assert_eq!(code(past), ErrorCode::WrongDimension);
        let mut seven = WireMemorySpec::zeroed();
        seven.present = SPEC_JOINT_COUNT;
        seven.joint_count = 7;
        assert_eq!(spec_to_config(&seven).map(|c| c.joints), Ok(7));
        // A joint range with resolution 0 keeps the level to the data (binary, sum-code);
        // with a resolution it is fixed; resolution 0 on an empty range is refused.
        let mut ranged = WireMemorySpec::zeroed();
        ranged.mode = 3;
        ranged.fields[field::joint(0)] = WireField::new(-100.0, 100.0, 0.0);
        let c = spec_to_config(&ranged).unwrap_or_else(|e| panic!("{e:?}"));
        assert!(c.derive.resolution);
        assert_eq!((c.fields[0].min, c.fields[0].levels()), (-100.0, 2000));
        assert_ne!(derived_bits(&c) & sdm_proto::DERIVED_RESOLUTION, 0);
        ranged.fields[field::joint(0)].resolution = 0.5;
        let c = spec_to_config(&ranged).unwrap_or_else(|e| panic!("{e:?}"));
        assert!(!c.derive.resolution);
        assert_eq!(derived_bits(&c) & sdm_proto::DERIVED_RESOLUTION, 0);
        let empty = |s: &mut WireMemorySpec| {
            s.fields[field::joint(0)] = WireField::new(5.0, 5.0, 0.0);
        };
        assert_eq!(code(empty), ErrorCode::OutOfRange);
        let nan = |s: &mut WireMemorySpec| {
            s.present = SPEC_RADIUS;
            s.radius = f64::NAN;
        };
        assert_eq!(code(nan), ErrorCode::InvalidNumber);
        let kappa_nan = |s: &mut WireMemorySpec| {
            s.present = SPEC_READ_GAIN;
            s.read_gain = f64::NAN;
        };
        assert_eq!(code(kappa_nan), ErrorCode::InvalidNumber);
        let negative = |s: &mut WireMemorySpec| {
            s.present = SPEC_RADIUS;
            s.radius = -3.0;
        };
        assert_eq!(code(negative), ErrorCode::OutOfRange);
        let huge = |s: &mut WireMemorySpec| {
            s.present = SPEC_RADIUS;
            s.radius = 1e300;
        };
        assert_eq!(code(huge), ErrorCode::OutOfRange);
        let bomb = |s: &mut WireMemorySpec| {
            s.present = SPEC_CAPACITY | SPEC_MIN_ACTIVE;
            s.capacity = u32::MAX;
            s.min_active = u32::MAX;
        };
        assert_eq!(code(bomb), ErrorCode::LimitReached);
        let zero_capacity = |s: &mut WireMemorySpec| {
            s.present = SPEC_CAPACITY;
            s.capacity = 0;
        };
        assert_eq!(code(zero_capacity), ErrorCode::OutOfRange);
        assert_eq!(
            code(|s| s.fields[7] = WireField::new(0.0, 1.0, 0.5)),
            ErrorCode::WrongDimension
        );
        assert_eq!(
            code(|s| s.fields[0] = WireField::new(1.0, 0.0, 0.5)),
            ErrorCode::OutOfRange
        );
        assert_eq!(
            code(|s| s.fields[8] = WireField::new(0.0, 1.0, 0.3)),
            ErrorCode::OutOfRange,
            "a resolution that does not cut the range into whole levels"
        );
        let binary_mean = |s: &mut WireMemorySpec| {
            s.mode = sdm_proto::Mode::Binary.code();
            s.read = sdm_proto::ReadRule::Mean.code();
        };
        assert_eq!(code(binary_mean), ErrorCode::ConfigConflict);
        assert_eq!(
            code(|s| s.fields[0] = WireField::new(f64::NAN, 0.0, 0.5)),
            ErrorCode::InvalidNumber
        );
    }

    #[test]
    fn zero_is_a_value_not_a_default() {
        let mut s = WireMemorySpec::zeroed();
        s.present = SPEC_RADIUS | SPEC_SEED;
        s.radius = 0.0;
        s.seed = 0;
        let c = spec_to_config(&s).unwrap();
        assert_eq!(c.radius, 0.0, "radius 0 is kept");
        assert_eq!(
            spec_to_config(&WireMemorySpec::zeroed()).unwrap().radius,
            MemoryConfig::defaults(Mode::Arithmetic).radius,
            "an absent radius takes the default"
        );
    }

    #[test]
    fn a_state_needs_the_memorys_joint_count() {
        let mut w = WireState::six(1, 2, [1.0; 6], [0.0; 6]);
        assert!(state_from_wire(&w, 6).is_ok());
        assert_eq!(
            state_from_wire(&w, 7).unwrap_err().code,
            ErrorCode::WrongDimension
        );
        w.joint_count = 7;
        assert_eq!(
            state_from_wire(&w, 6).unwrap_err().code,
            ErrorCode::WrongDimension
        );
        w.joints_deg[6] = 2.0;
        assert_eq!(state_from_wire(&w, 7).map(|s| s.joints[6]), Ok(2.0));
        w.joint_count = 6;
        assert_eq!(
            state_from_wire(&w, 6).unwrap_err().code,
            ErrorCode::WrongDimension,
            "an unused slot must be zero, in a state as in a history"
        );
    }

    #[test]
    fn history_past_its_length_or_its_joints_is_a_wrong_dimension() {
        let arm = sdm_proto::WireName::new("arm").unwrap();
        let query = WireState::six(1, 2, [1.0; 6], [0.0; 6]);
        let good = Request::predict(1, arm, query).with_history(&[&[2.0; 6]]);
        assert_eq!(history_from_wire(&good, 6).unwrap().len(), 2);
        let mut past_len = good;
        past_len.history[3][0] = 5.0;
        assert_eq!(
            history_from_wire(&past_len, 6).unwrap_err().code,
            ErrorCode::WrongDimension
        );
        let mut past_joints = good;
        past_joints.history[0][7] = 5.0;
        assert_eq!(
            history_from_wire(&past_joints, 6).unwrap_err().code,
            ErrorCode::WrongDimension
        );
    }
}
