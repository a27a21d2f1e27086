//! The size of what a memory has learnt, and the settings derived from it (DESIGN §14).
//!
//! The radius and the conditioning step are distances, and a distance only means something
//! against the size of the motion: 6° keeps fifty states of a 300° take and two of a 12° one.
//! So unless they are set, a memory derives them from its first take ([`Derive`]): the take
//! is held back until it ends, its per-joint extent becomes the memory's [`Scale`], and the
//! effective values follow from that scale by fixed ratios — the ratios the PA10-fitted
//! defaults had on the PA10 tasks, so that those tasks are learnt as before and a take ten
//! times smaller is learnt the same way, ten times smaller.
//!
//! The scale comes from the log, never from the clock: the same states in the same order
//! give the same scale and the same effective values, bit for bit, in a snapshot reload, a
//! log replay and a replica.

use serde::{Deserialize, Serialize};

use super::config::{Derive, FieldRange, MemoryConfig, Mode};
use super::quant::Codec;
use super::state::{MAX_JOINTS, State};

/// Arithmetic: a take's Euclidean joint extent over the conditioning step. The PA10 tasks
/// span 150–220° (Euclidean norm of the per-joint ranges). Measured with `sim-arm
/// generalise` on tasks A–C at 10, 100 and 1000 Hz (6 takes, leave-one-out, DTW per point):
/// the absolute 6° / r 10 scored 1.17–1.55° against replay's 1.28–1.51°, and losing to
/// replay in 2 of 9 cells; extent / 36 with r = extent / 27 (4.2–6° and 5.6–8°) scores
/// 1.06–1.31°, ahead of replay and of the arc-aligned mean in all 9 (mean 1.13 against
/// replay's 1.39). A radius of about 1.33 steps keeps each take's nearest member within
/// reach without averaging across phases of the motion.
pub const ARITHMETIC_STEPS_PER_EXTENT: f64 = 36.0;
/// Arithmetic: the Euclidean joint extent over the radius (see
/// [`ARITHMETIC_STEPS_PER_EXTENT`]).
pub const ARITHMETIC_RADII_PER_EXTENT: f64 = 27.0;
/// Sum-code: a take's L1 extent in levels over the conditioning step, as many states per
/// take as arithmetic keeps ([`ARITHMETIC_STEPS_PER_EXTENT`]).
///
/// Until 2026-12-25 it was 220 (16 levels on the PA10 tasks at 0.1°) with a radius of half
/// a step: a coarser step with a wider radius averaged the takes of the issue-22 grid
/// better (L1 / 38 at 1.4 steps: 2.53 % of the extent against 2.63 %) but lost to replay on
/// tasks A–C with takes 3° apart (1.58° against 1.41°), because the paper's write
/// overwrote the neighbouring takes' locations within the radius. Since a memory whose
/// radius follows the data writes locally ([`MemoryConfig::writes_locally`]) the wider
/// radius costs nothing there. `sim-arm generalise --grid --mode sum-code` (ratio of the
/// grid mean to the nearest-take replay's, cells above that replay of 72), with local
/// writes: L1 / 24 at 0.5, 0.7, 1.0, 1.1, 1.4, 2.0 steps 0.85, 0.82, 0.78, 0.77, 0.89,
/// 1.06; L1 / 36 at 0.7, 1.0, 1.2, 1.33, 1.4, 2.0 steps 0.87, 0.82, **0.81** (2 cells, both
/// the zigzag; every goal), 0.82, 0.82, 1.00; L1 / 48 at 1.0 and 1.33 steps 0.85, 0.84. A radius past about L1 / 24
/// reaches across task B's path to another phase of it (4.7× replay there at L1 / 8).
/// On tasks A–C with takes 3° apart (`sim-arm/tests/generalisation.rs`, 10 / 100 / 1000
/// Hz, replay 1.41 / 1.39 / 1.39°): L1 / 24 at one step 1.54 / 1.09 / 1.05°, L1 / 36 at
/// 1.2 steps 1.13 / 1.08 / 1.07°.
///
/// Since the noise floor stopped counting a 10 Hz take's motion as noise
/// (`noise_levels_l1`, 2026-12-25), the floor of [`SUM_CODE_NOISE_FLOOR`] no longer
/// coarsened the 10 Hz cells, and L1 / 36 left the ×1 zigzag at 10 Hz 8 % above the replay.
/// With the floor at 3.5× (grid ratio, cells above the nearest replay, cells above the
/// arc-aligned mean; tasks A–C with takes 3° apart at 10 Hz, replay 1.41°): L1 / 28 0.765,
/// 0, 0, 1.31°; / 30 0.773, 0, 0, 1.41°; / 31 0.779, 0, 0; **/ 32 0.780, 0, 0, 1.27°**; / 33
/// 0.786, 1, 0, 1.27°; / 34 0.791, 2, 0, 1.25°; / 36 0.789, 1, 0, 1.13°. Every goal at each.
/// L1 / 32 meets the per-cell margins with the most room left on tasks A–C.
pub const SUM_CODE_STEPS_PER_EXTENT: f64 = 32.0;
/// Sum-code: the radius is this multiple of the conditioning step (a sum-code Hamming
/// distance is an L1 distance in levels), so about L1 / 30 of the take: wide enough to take
/// in the neighbouring takes at the query's phase, which the read with a gain then
/// averages (see [`SUM_CODE_STEPS_PER_EXTENT`]).
pub const SUM_CODE_RADIUS_PER_STEP: f64 = 1.2;
/// Sum-code: the smallest derived conditioning step, in levels. Sensor noise of 0.02° per
/// joint is 0.2 of a 0.1° level, and the L1 distance over six joints adds it up: two
/// samples of a resting arm lie a level or two apart. On a motion of a few degrees the
/// relative step fell below one level (L1 / 220 of a 7° planar motion is 0.4 levels), every
/// sample was written and the memory filled with noise: capacity reached, 20–45 % of the
/// extent at ×0.2 and 1000 Hz. On the issue-22 grid (`sim-arm generalise --grid`, mean
/// normalised DTW, goals of 504, jumps): no floor 6.71 %, 359, 27; 2 levels 3.60 %, 455,
/// 27; 4 levels 2.63 %, 465, 24 (decaying replay 2.28 %).
pub const SUM_CODE_MIN_STEP_LEVELS: f64 = 4.0;
/// Binary: a take's L1 extent in levels over the conditioning step (150 levels on the
/// PA10 tasks).
pub const BINARY_STEPS_PER_EXTENT: f64 = 23.0;
/// Binary writing locally (its radius derived, [`MemoryConfig::writes_locally`]): the take's
/// L1 extent in levels over the conditioning step. Finer than [`BINARY_STEPS_PER_EXTENT`]:
/// the read then averages the neighbouring takes within [`BINARY_LOCAL_REACH_STEPS`] of
/// the query, and a finer step keeps that reach short of the path's other phases. With the
/// reach at 1.2 steps (`sim-arm generalise --grid --mode binary`, ratio to the nearest-take
/// replay, cells above it of 72, goals missed of 504; tasks A–C with takes 3° apart at 10 Hz,
/// replay 1.41°): L1 / 23 0.822, 4, 0, 1.48° (and scale invariance broken: the planar N at
/// ×0.1 22 % above ×1); / 33 0.817, 6, 0, 1.27°; / 40 0.839, 5, 2, 1.13°.
pub const BINARY_LOCAL_STEPS_PER_EXTENT: f64 = 33.0;
/// Binary writing locally: the read with a gain takes as its members the locations within
/// this many conditioning steps of the query along the joints (L1 in levels), and within
/// the jump limit, whatever its Hamming ball holds: a Hamming distance over natural binary
/// does not follow the joints, and this reach sizes the read as sum-code's radius of
/// [`SUM_CODE_RADIUS_PER_STEP`] steps does. Figures measured with a ball of 4× (which
/// held every member of the reach). On the grid at L1 / 33 (as above): 1.0 steps
/// 0.826, 6 cells; 1.2 0.817, 6; 1.33 0.813, 5; **1.4 0.806, 4** (0.888 of the decaying
/// replay); 1.5 0.806, 6; 1.6 0.834, 7; 1.75 0.920, 9 (scale invariance broken); 2.0 0.983,
/// 10. Every goal reached at each; tasks A–C 1.27 / 1.07 / 1.07° at 10 / 100 / 1000 Hz
/// throughout. Past about 1.6 steps the reach takes in another phase of the path.
pub const BINARY_LOCAL_REACH_STEPS: f64 = 1.4;
/// Binary: the smallest derived conditioning step, in levels (see
/// [`SUM_CODE_MIN_STEP_LEVELS`] for why a floor): on the grid no floor (4 levels at ×0.2)
/// scored 3.35 % of the extent and 416 goals, a floor of 6 levels 2.73 % and 432, 8 levels
/// 2.97 % and 401, 10 levels 2.85 % and 371.
pub const BINARY_MIN_STEP_LEVELS: f64 = 6.0;
/// Binary: the radius is [`BINARY_RADIUS_FRACTION`] times the Hamming distance from each of
/// the take's kept states to the nearest other one, at this quantile. Over natural binary a
/// Hamming distance does not follow the joints (two states far apart along the path can be
/// a bit apart, neighbours can be many bits apart), so the radius is measured on the codes
/// themselves rather than derived from the step. A derived radius writes locally: the ball
/// decides which locations the read can see, not which a write overwrites.
pub const BINARY_RADIUS_QUANTILE: f64 = 0.1;
/// Binary: the multiple of the take's nearest-neighbour Hamming distance the radius is (see
/// [`BINARY_RADIUS_QUANTILE`]). A derived radius writes locally, and its read with a gain
/// takes its members along the joints, within [`BINARY_LOCAL_REACH_STEPS`], not from the
/// ball; the ball sizes |NB|, the k-fold vote and a write's activation, and what a
/// prediction costs. Below the take's own spacing (0.25×, when the read took the ball's
/// members and the paper's write overwrote the takes beside it) binary read one take at a
/// time: 0.907 of the nearest-take replay over the issue-22 grid (`sim-arm generalise
/// --grid`), 24 cells of 72 above it, 502 goals of 504. Reading within the reach, the grid
/// is the same at 0.5×, 1× and 4× (0.806, 4 cells, every goal); `sdm-bench engine --derived
/// --read-gain 0.8 --mode binary` at 10 000 locations (the ball's bits in brackets):
/// 0.5× 23.9 µs (7; the ball mostly empty, so the two nearest are searched for), 1× 8.8–15
/// µs (15; the memory given 10 bits 8.5–14.6 µs in the same runs), 4× 31.5 µs (60: the
/// ball held all 10 000 locations).
pub const BINARY_RADIUS_FRACTION: f64 = 1.0;
/// Binary and sum-code: a take's L1 joint extent (degrees, summed over the joints) over the
/// derived quantisation step, so that a motion spans the same number of levels at any
/// scale. At the fixed 0.1° a planar motion of 10–30° in two joints spans 400 levels at ×1
/// and 80 at ×0.2, where one level is 1.5 % of the motion and the quantised modes fell
/// behind replay (binary 1.38×, sum-code 1.15× the decaying replay over the grid's ×0.2
/// half). On the issue-22 grid (`sim-arm generalise --grid`, grid mean of the normalised
/// DTW, goals of 504, with the noise floors below), binary / sum-code: 400 levels 2.82 /
/// 2.34 %; 800 2.36 / 2.31 %; 1600 2.30 / 2.30 %; 3200 and 6400 the same as 1600, against
/// 2.73 / 2.47 % at the fixed 0.1°.
pub const RESOLUTION_LEVELS_PER_EXTENT: f64 = 1600.0;
/// Sum-code with a derived resolution: the smallest conditioning step is this many times
/// the take's sensor noise, summed over the joints in levels (`noise_levels_l1`). A
/// level of a derived resolution is no longer a fixed number of degrees, so the floor of
/// [`SUM_CODE_MIN_STEP_LEVELS`] cannot be either: it is there to keep the noise of a
/// resting arm from being learnt as motion, and the noise is measured on the take itself.
/// On the grid (binary at 1×): 1× the noise 10.1 % (every noisy sample kept, the memory full
/// of noise), 2× 2.34 % and 484 goals, 2.5× 2.33 % and 483, 3× 2.33 % and 480, 5× 2.38 %
/// and 436. (4 levels at 0.1° was 3.3× the grid's 0.02° noise.) Those figures are of the
/// noise summed over the joints, which at 10 Hz counted a turning joint's motion too; with
/// the median over the joints (`noise_levels_l1`) and L1 / 36 (grid ratio to the nearest
/// replay, cells above it, above the arc-aligned mean): 2.5× 0.812, 3, 1; 3× 0.798, 2, 1;
/// 3.25× 0.795, 2, 0; **3.5×** 0.789, 1, 0; 3.75× 0.785, 1, 0; 4× 0.791, 2, 0; with L1 / 32
/// (the step kept, [`SUM_CODE_STEPS_PER_EXTENT`]): 2.5× 0.804, 2, 1; 3× 0.790, 1, 1; 3.5×
/// 0.780, 0, 0.
pub const SUM_CODE_NOISE_FLOOR: f64 = 3.5;
/// Binary with a derived resolution: the smallest conditioning step in noise units (see
/// [`SUM_CODE_NOISE_FLOOR`]). On the grid (sum-code at 2.5×): 0.7× 2.28 % and 490 goals, 1×
/// 2.28 % and 490, 1.5× 2.27 % and 490, 3× 2.30 % and 478, 7.5× 2.45 % and 382.
pub const BINARY_NOISE_FLOOR: f64 = 1.0;
/// A take is held back until it ends; past this many states held back in all open
/// sequences together the scale is taken from the largest of them, so that a stream that
/// never ends cannot hold the memory's heap.
pub const MAX_HELD_STATES: usize = 1 << 16;

/// The size of the take a memory derived its settings from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Scale {
    /// Range (largest minus smallest value) of each joint over the take, degrees.
    pub extent: [f64; MAX_JOINTS],
    /// The take's sequence id.
    pub seq_id: u32,
    /// States of the take.
    pub states: u32,
}

impl Scale {
    /// The scale of a take, `None` when it has fewer than two states or never moves.
    pub fn of(take: &[State]) -> Option<Self> {
        let first = take.first()?;
        let mut lo = first.joints;
        let mut hi = first.joints;
        for s in take {
            for j in 0..MAX_JOINTS {
                lo[j] = lo[j].min(s.joints[j]);
                hi[j] = hi[j].max(s.joints[j]);
            }
        }
        let extent: [f64; MAX_JOINTS] = std::array::from_fn(|j| hi[j] - lo[j]);
        let moved = extent.iter().any(|&e| e > 0.0);
        (take.len() >= 2 && moved).then(|| Self {
            extent,
            seq_id: first.seq_id,
            states: u32::try_from(take.len()).unwrap_or(u32::MAX),
        })
    }

    /// Euclidean norm of the per-joint extent, degrees.
    pub fn euclidean(&self) -> f64 {
        self.extent.iter().map(|e| e * e).sum::<f64>().sqrt()
    }

    /// Sum of the per-joint extents in quantisation levels of `fields`.
    pub fn levels_l1(&self, fields: &[FieldRange]) -> f64 {
        self.extent
            .iter()
            .zip(fields)
            .map(|(e, f)| e / f.resolution)
            .sum()
    }
}

/// The joints' quantisation a memory derives from `scale` ([`Derive::resolution`]): each
/// joint keeps its range, cut into whole levels ([`super::config::FieldRange::levels`]) as
/// near as they come to the take's L1 extent over [`RESOLUTION_LEVELS_PER_EXTENT`], but
/// never fewer than the configured levels (0.1° by default) nor more than 65535. Finer
/// only: the PA10 tasks (150–350° of L1 extent) keep the 0.1° their settings were fitted
/// at — a coarser 0.2° level lost to replay on tasks A–C with takes 3° apart (binary 1.48°
/// against 1.41° at 10 Hz, `sim-arm/tests/generalisation.rs`) — while a motion of less
/// than 160° gets finer levels, as many per extent at any scale. `None` when nothing is to
/// be derived.
pub(crate) fn derived_fields(config: &MemoryConfig, scale: &Scale) -> Option<Vec<FieldRange>> {
    if !config.derive.resolution || config.mode == Mode::Arithmetic {
        return None;
    }
    let joints = config.joint_count();
    let l1: f64 = scale.extent[..joints].iter().sum();
    let target = l1 / RESOLUTION_LEVELS_PER_EXTENT;
    (target > 0.0 && target.is_finite()).then(|| {
        config.fields[..joints]
            .iter()
            .map(|f| f.cut_near(target, f64::from(f.levels())))
            .collect()
    })
}

/// The take's sensor noise, summed over the joints, in levels of `codec`: per joint the
/// median absolute second difference of its samples, scaled to a standard deviation
/// (×1.4826 for a normal law, /√6 because a second difference of white noise has six times
/// its variance), and of those the median over the joints, times the joint count.
///
/// Why the median over the joints and not their sum: at dense rates a smooth motion's own
/// second differences are small beside the noise, but at 10 Hz a joint that turns within
/// three samples adds its motion to them. On the issue-22 zigzag at ×0.2 and 10 Hz the
/// elbow's estimate was 0.080° against the 0.017–0.029° of the other five (the sensor's
/// 0.02°), which raised sum-code's noise floor above the step of the data (0.45° of a 9.9°
/// motion against L1 / 36 = 0.28°), and a radius of 1.2 steps took in the other strokes.
/// The noise of one sensor is alike on its joints; the motion is not.
pub(crate) fn noise_levels_l1(take: &[State], codec: &Codec) -> f64 {
    let mut per_joint: Vec<f64> = Vec::with_capacity(codec.joints);
    let mut d: Vec<f64> = Vec::with_capacity(take.len());
    for j in 0..codec.joints {
        d.clear();
        d.extend(
            take.windows(3)
                .map(|w| (w[2].joints[j] - 2.0 * w[1].joints[j] + w[0].joints[j]).abs()),
        );
        if d.is_empty() {
            continue;
        }
        let mid = d.len() / 2;
        let (_, median, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
        per_joint.push(1.4826 * *median / 6f64.sqrt() / codec.fields[j].resolution);
    }
    median(&mut per_joint) * codec.joints as f64
}

/// The median of `v` (the mean of the two middle values of an even count; 0 when empty).
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// Where a setting's value in force came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// Given explicitly.
    Set,
    /// Derived from the memory's scale.
    Derived,
    /// To be derived, but the memory has not learnt a take yet: the provisional default.
    Provisional,
}

impl Source {
    /// The name `stats` prints.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Set => "set",
            Source::Derived => "derived",
            Source::Provisional => "provisional",
        }
    }

    /// The source of a setting that `derive` says to derive (or not), given the scale.
    pub fn of(derived: bool, scale: Option<&Scale>) -> Self {
        match (derived, scale) {
            (false, _) => Source::Set,
            (true, Some(_)) => Source::Derived,
            (true, None) => Source::Provisional,
        }
    }
}

/// The settings a scale gives: the conditioning step and the radius, each only where
/// `config.derive` asks for it (the others keep the configured value).
pub(crate) fn derived_settings(
    config: &MemoryConfig,
    codec: &Codec,
    scale: &Scale,
    take: &[State],
) -> (f64, f64) {
    let Derive {
        radius,
        min_step,
        resolution,
    } = config.derive;
    let fields = &config.fields[..MAX_JOINTS];
    // A floor in levels where a level is 0.1°; in noise units where a level follows the data.
    let floor = |levels: f64, noise: f64| {
        if resolution {
            (noise * noise_levels_l1(take, codec)).max(1.0)
        } else {
            levels
        }
    };
    let step = if min_step {
        match config.mode {
            Mode::Arithmetic => scale.euclidean() / ARITHMETIC_STEPS_PER_EXTENT,
            Mode::SumCode => (scale.levels_l1(fields) / SUM_CODE_STEPS_PER_EXTENT)
                .max(floor(SUM_CODE_MIN_STEP_LEVELS, SUM_CODE_NOISE_FLOOR)),
            Mode::Binary => {
                let per_extent = if config.writes_locally() {
                    BINARY_LOCAL_STEPS_PER_EXTENT
                } else {
                    BINARY_STEPS_PER_EXTENT
                };
                (scale.levels_l1(fields) / per_extent)
                    .max(floor(BINARY_MIN_STEP_LEVELS, BINARY_NOISE_FLOOR))
            }
        }
    } else {
        config.min_step
    };
    let r = if radius {
        match config.mode {
            Mode::Arithmetic => scale.euclidean() / ARITHMETIC_RADII_PER_EXTENT,
            Mode::SumCode => (step * SUM_CODE_RADIUS_PER_STEP).floor(),
            Mode::Binary => binary_radius(codec, take, step),
        }
    } else {
        config.radius
    };
    (step, r)
}

/// The binary radius of [`BINARY_RADIUS_QUANTILE`]: the take conditioned at `step` (L1 in
/// levels, as the stream conditions it), each kept state's Hamming distance to the nearest
/// other one over natural binary, their quantile times [`BINARY_RADIUS_FRACTION`].
fn binary_radius(codec: &Codec, take: &[State], step: f64) -> f64 {
    // The take's states were validated when they were held.
    let level = |s: &State| -> [u32; MAX_JOINTS] {
        std::array::from_fn(|j| u32::from(codec.level(j, s.joints[j])))
    };
    let mut kept: Vec<[u32; MAX_JOINTS]> = Vec::new();
    for s in take {
        let q = level(s);
        let far = kept.last().is_none_or(|k: &[u32; MAX_JOINTS]| {
            let l1: u32 = (0..MAX_JOINTS).map(|j| k[j].abs_diff(q[j])).sum();
            f64::from(l1) >= step
        });
        if far {
            kept.push(q);
        }
    }
    // Bounded work: a take conditioned at its own step keeps a few dozen states, but a
    // step set explicitly near 0 could keep thousands.
    let stride = kept.len().div_ceil(512).max(1);
    let kept: Vec<[u32; MAX_JOINTS]> = kept.into_iter().step_by(stride).collect();
    let hamming = |a: &[u32; MAX_JOINTS], b: &[u32; MAX_JOINTS]| -> u32 {
        (0..MAX_JOINTS).map(|j| (a[j] ^ b[j]).count_ones()).sum()
    };
    let mut bits: Vec<u32> = kept
        .iter()
        .enumerate()
        .filter_map(|(i, a)| {
            kept.iter()
                .enumerate()
                .filter(|&(k, b)| k != i && b != a)
                .map(|(_, b)| hamming(a, b))
                .min()
        })
        .collect();
    if bits.is_empty() {
        return 0.0;
    }
    bits.sort_unstable();
    let at = ((bits.len() - 1) as f64 * BINARY_RADIUS_QUANTILE).floor() as usize;
    (f64::from(bits[at]) * BINARY_RADIUS_FRACTION).floor()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same white-ish noise on every joint (a fixed sequence), and on `moving` joints
    /// also a motion that reverses every 3 samples, as a joint turning at 10 Hz does.
    fn take(moving: &[usize]) -> Vec<State> {
        let mut x: u64 = 0x2545_f491_4f6c_dd1d;
        (0..200u32)
            .map(|i| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let noise = ((x % 1000) as f64 / 1000.0 - 0.5) * 0.07;
                let zig = f64::from(i % 6).min(f64::from(6 - i % 6)) * 0.5;
                let joints: [f64; 6] = std::array::from_fn(|j| {
                    10.0 + noise + if moving.contains(&j) { zig } else { 0.0 }
                });
                State::new(1, i, joints, [0.0; 6])
            })
            .collect()
    }

    /// A joint whose motion turns within three samples does not raise the noise: it is the
    /// median of the joints' estimates (the sum counted the motion as noise).
    #[test]
    fn a_joint_turning_within_three_samples_does_not_raise_the_noise() {
        let config = MemoryConfig::builder(Mode::SumCode).build().unwrap();
        let codec = Codec::new(&config);
        let still = noise_levels_l1(&take(&[]), &codec);
        let one_turning = noise_levels_l1(&take(&[2]), &codec);
        assert!(still > 0.0);
        assert_eq!(one_turning, still);
        // Most joints turning is motion the estimate cannot tell from noise: it rises.
        assert!(noise_levels_l1(&take(&[0, 1, 2, 3]), &codec) > still);
    }
}
