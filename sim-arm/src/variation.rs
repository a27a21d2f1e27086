//! Human-like variation of a demonstration: a person never demonstrates a task the same way
//! twice. A [`Variation`] changes where the motion starts, how fast it goes and its shape,
//! all from one seed, while the goal stays common to every demonstration. Two models:
//!
//! - **absolute** ([`Variation::new`], the model of issue 9 and the figures of
//!   `tests/generalisation.rs`): the start moves by a few degrees ([`Variation::start_deg`],
//!   3° by default) and the offset fades out over the first 30 % of the path, the shape
//!   deviates by up to [`Variation::shape_deg`] (2°) per joint, the cruise speed varies by
//!   ±25 % and a smooth time warp by ±20 %, on the task's brisk time law;
//! - **relative** ([`Variation::human`], DESIGN §14 "human variation is relative"): every
//!   amount is a fraction of the motion — starts up to 25 % of the path's extent away,
//!   converging onto the common goal; shape deviation up to 10 % of each joint's range;
//!   durations ×0.5–×2 the nominal one (up to 4× apart between takes); each stroke
//!   (between the path's planned corners) drawn with a bell-shaped, minimum-jerk speed
//!   profile. See [`RelativeVariation`]. Dense logs (100–1000 Hz) are the recorder's
//!   choice (`TaskSpec::with_rate_hz`), not the variation's.
//!
//! The deformation acts on the planned joint path before it is timed (and before a path
//! scale, `TaskSpec::with_scale`, is applied, so that the variation scales with the path),
//! and every node is clamped into the joint limits. Under the absolute model the timed path
//! still respects the arm's speed limits (the time law caps each joint at a margin of its
//! limit, and the warp never speeds up by more than that margin leaves); under the relative
//! model each stroke is slowed where its bell would exceed that margin.
//!
//! `sim-arm/VARIATION.md` describes both models with figures.

use std::f64::consts::{PI, TAU};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, MAX_JOINTS};
use crate::trajectory::Slots;

/// How far demonstrations differ, and the seed that picks one of them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Variation {
    /// Picks the start offset, speed, warp and shape.
    pub seed: u64,
    /// Euclidean size of the start's offset, degrees. It fades out smoothly over the first
    /// [`Variation::START_FADE`] of the path.
    pub start_deg: f64,
    /// Peak size of the shape deviation per joint, degrees; zero at both ends of the path.
    pub shape_deg: f64,
    /// Cruise speed factor range: the speed is scaled by a factor uniform in
    /// `[1 − speed, 1 + speed]`.
    pub speed: f64,
    /// Depth of the time warp: the speed along the path varies by a factor within
    /// `[1 − warp, 1 + warp]` over the motion (at most [`Variation::MAX_WARP`], which keeps
    /// every joint within its speed limit).
    pub warp: f64,
    /// The relative, human-like model ([`Variation::human`]); when set, the four absolute
    /// amounts above are not used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relative: Option<RelativeVariation>,
}

/// The relative, human-like model of [`Variation::human`]: every amount is a fraction of the
/// motion's size, so that the takes of a motion of 10° and of one of 200° differ alike.
///
/// Per joint, amounts are proportional to the joint's range over the planned path (a
/// joint the task does not move does not vary): with `r_j` that range and
/// `E = sqrt(Σ r_j²)` the path's extent,
///
/// - **start**: the start moves by `u·start·E` (u uniform in [0, 1]) in a random direction
///   whose joint j component is weighted by `r_j`; the offset fades out smoothly
///   (smoothstep) over a random first 30–100 % of the path's arc, so the takes converge onto
///   the common goal at different rates;
/// - **shape**: a smooth deviation (three harmonics of random amplitude and phase per joint,
///   zero at both ends, peaking mid-path), at most `shape·r_j` on joint j and so at most
///   `shape·E` in all;
/// - **duration**: the whole take lasts a nominal duration times a factor log-uniform in
///   `[duration[0], duration[1]]`, so two takes differ by up to their ratio. The nominal
///   duration is the task's time law's or, if longer, the shortest one that keeps every
///   joint within [`RelativeVariation::SPEED_MARGIN`] of its speed limit divided by
///   `duration[0]`, so that even the fastest take keeps the limits (stopping at every
///   corner, a bell-shaped take needs longer than the brisk time law);
/// - **speed profile**: the path is cut into strokes at its planned corners (the junctions
///   of its legs); each stroke is drawn with a minimum-jerk (bell-shaped) speed profile,
///   starting and ending at rest, and lasts a share of the take's duration proportional to
///   the square root of its arc length (longer strokes are drawn faster, as people do). A
///   stroke whose bell would push a joint past [`RelativeVariation::SPEED_MARGIN`] of its
///   speed limit is slowed to stay within it (the take then lasts longer than drawn).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RelativeVariation {
    /// Largest start offset, as a fraction of the path's extent.
    pub start: f64,
    /// Largest shape deviation per joint, as a fraction of that joint's range.
    pub shape: f64,
    /// Range of the duration factor applied to the nominal duration.
    pub duration: [f64; 2],
}

impl RelativeVariation {
    /// Start offsets up to a quarter of the extent, shape deviations up to a tenth, takes
    /// ×0.5 to ×2 the nominal duration (up to 4× apart).
    pub const DEFAULT: Self = Self {
        start: 0.25,
        shape: 0.10,
        duration: [0.5, 2.0],
    };

    /// The share of a joint's speed limit a stroke's peak may use.
    pub const SPEED_MARGIN: f64 = 0.8;

    /// Whether every amount is finite and within its range.
    pub fn is_valid(&self) -> bool {
        let [lo, hi] = self.duration;
        self.start.is_finite()
            && (0.0..=1.0).contains(&self.start)
            && self.shape.is_finite()
            && (0.0..=1.0).contains(&self.shape)
            && lo.is_finite()
            && hi.is_finite()
            && lo > 0.0
            && lo <= hi
            && hi <= 100.0
    }
}

impl Variation {
    /// Default start offset: 3° (a person puts the arm down a few degrees apart).
    pub const DEFAULT_START_DEG: f64 = 3.0;
    /// Default shape deviation: 2° per joint at most.
    pub const DEFAULT_SHAPE_DEG: f64 = 2.0;
    /// Default cruise speed range: ±25 %.
    pub const DEFAULT_SPEED: f64 = 0.25;
    /// Default time warp depth: ±20 %.
    pub const DEFAULT_WARP: f64 = 0.2;
    /// The largest warp: the time law uses 80 % of each joint's speed limit, and
    /// 0.8 × 1.25 = 1.
    pub const MAX_WARP: f64 = 0.25;
    /// Fraction of the path's arc length over which the start offset fades out.
    pub const START_FADE: f64 = 0.3;

    /// The default variation with this seed.
    pub fn new(seed: u64) -> Self {
        Self {
            seed,
            start_deg: Self::DEFAULT_START_DEG,
            shape_deg: Self::DEFAULT_SHAPE_DEG,
            speed: Self::DEFAULT_SPEED,
            warp: Self::DEFAULT_WARP,
            relative: None,
        }
    }

    /// The human-like, relative variation with this seed ([`RelativeVariation::DEFAULT`]);
    /// the absolute amounts are 0 and unused.
    pub fn human(seed: u64) -> Self {
        Self {
            seed,
            start_deg: 0.0,
            shape_deg: 0.0,
            speed: 0.0,
            warp: 0.0,
            relative: Some(RelativeVariation::DEFAULT),
        }
    }

    /// The relative deformation: start offset and shape deviation as fractions of each
    /// joint's range over `nodes` (see [`RelativeVariation`]); every node clamped into the
    /// joint limits.
    fn deform_relative(&self, rel: &RelativeVariation, arm: &ArmModel, nodes: &mut [Slots]) {
        let n = nodes.len();
        if n < 2 {
            return;
        }
        let dof = arm.dof();
        let mut lo = nodes[0];
        let mut hi = nodes[0];
        for q in nodes.iter() {
            for j in 0..dof {
                lo[j] = lo[j].min(q[j]);
                hi[j] = hi[j].max(q[j]);
            }
        }
        let range: Slots = std::array::from_fn(|j| hi[j] - lo[j]);
        let extent = range.iter().map(|r| r * r).sum::<f64>().sqrt();
        let mut rng = self.rng();
        // A direction weighted by each joint's range: a still joint does not move.
        let raw = unit_vector(&mut rng, dof);
        let weighted: Slots = std::array::from_fn(|j| raw[j] * range[j]);
        let wn = weighted.iter().map(|x| x * x).sum::<f64>().sqrt();
        let dir = if wn > 0.0 {
            weighted.map(|x| x / wn)
        } else {
            [0.0; MAX_JOINTS]
        };
        let offset = rel.start * extent * rng.random_range(0.0..=1.0);
        let fade_len = rng.random_range(0.3..=1.0);
        let mut harmonics = [[(0.0, 0.0); 3]; MAX_JOINTS];
        for joint in harmonics.iter_mut().take(dof) {
            for (h, c) in joint.iter_mut().enumerate() {
                let amp = rng.random_range(-1.0..=1.0) / (h as f64 + 1.0);
                *c = (amp, rng.random_range(0.0..TAU));
            }
        }
        let norm = rel.shape / (1.0 + 0.5 + 1.0 / 3.0);
        let arc = arc_of(nodes);
        let total = arc[n - 1].max(f64::MIN_POSITIVE);
        for (q, s) in nodes.iter_mut().zip(&arc) {
            let u = s / total;
            let fade = 1.0 - smoothstep(u / fade_len);
            let envelope = (PI * u).sin();
            for j in 0..dof {
                let shape: f64 = harmonics[j]
                    .iter()
                    .enumerate()
                    .map(|(h, &(a, phi))| a * ((h as f64 + 1.0) * PI * u + phi).sin())
                    .sum();
                q[j] += offset * dir[j] * fade + norm * range[j] * envelope * shape;
            }
            arm.clamp_to_limits(q);
        }
    }

    /// The relative model's timing of a path (blended and finely spaced, `nodes`) whose
    /// strokes end at the arc fractions `breaks` (in (0, 1), ascending) and whose nominal
    /// duration is `nominal_s`: a take-specific duration and one minimum-jerk stroke
    /// between consecutive breaks. `None` for the absolute model.
    pub(crate) fn stroke_profile(
        &self,
        arm: &ArmModel,
        nodes: &[Slots],
        breaks: &[f64],
        nominal_s: f64,
    ) -> Option<StrokeProfile> {
        let rel = self.relative?;
        let dof = arm.dof();
        let arc = arc_of(nodes);
        let total = arc.last().copied().unwrap_or(0.0);
        let mut rng = self.rng();
        rng.set_word_pos(3 << 20);
        let [lo, hi] = rel.duration;
        let factor = (lo.ln() + (hi.ln() - lo.ln()) * rng.random_range(0.0..=1.0)).exp();
        // Stroke ends in arc length.
        let mut ends: Vec<f64> = breaks
            .iter()
            .map(|f| f * total)
            .filter(|s| *s > 0.0 && *s < total)
            .collect();
        ends.push(total);
        let mut strokes = Vec::with_capacity(ends.len());
        let mut from = 0.0;
        for &to in &ends {
            if to > from {
                strokes.push((from, to));
                from = to;
            }
        }
        let weight: Vec<f64> = strokes.iter().map(|(a, b)| (b - a).sqrt()).collect();
        let wsum: f64 = weight.iter().sum();
        // The shortest duration of each stroke that keeps every joint within the margin of
        // its speed limit: the peak of a minimum-jerk stroke of length L and duration T is
        // 1.875·L/T along the arc, and joint j moves |dq_j/ds| of it.
        let t_min: Vec<f64> = strokes
            .iter()
            .map(|&(a, b)| {
                let mut slope = [0.0f64; MAX_JOINTS];
                for (k, w2) in nodes.windows(2).enumerate() {
                    if arc[k + 1] < a || arc[k] > b {
                        continue;
                    }
                    let ds = arc[k + 1] - arc[k];
                    if ds > 0.0 {
                        for j in 0..dof {
                            slope[j] = slope[j].max((w2[1][j] - w2[0][j]).abs() / ds);
                        }
                    }
                }
                arm.joints()
                    .iter()
                    .zip(slope)
                    .map(|(joint, sl)| {
                        let limit = RelativeVariation::SPEED_MARGIN * joint.max_speed_deg_s;
                        if limit > 0.0 {
                            1.875 * (b - a) * sl / limit
                        } else {
                            0.0
                        }
                    })
                    .fold(0.0, f64::max)
            })
            .collect();
        // The nominal duration is the time law's, or twice the shortest feasible one if
        // that is longer, so that the fastest take (×0.5) still keeps the speed limits.
        let feasible = strokes
            .iter()
            .zip(&weight)
            .zip(&t_min)
            .map(|((_, w), t)| if *w > 0.0 { t * wsum / w } else { 0.0 })
            .fold(0.0, f64::max);
        let duration = nominal_s.max(feasible / lo.min(1.0)) * factor;
        let mut out = Vec::with_capacity(strokes.len());
        let mut t0 = 0.0;
        for ((&(a, b), w), tm) in strokes.iter().zip(&weight).zip(&t_min) {
            // Never below the stroke's feasible duration (a duration range below 0.5 could
            // ask for it).
            let t = if wsum > 0.0 { duration * w / wsum } else { 0.0 }.max(*tm);
            out.push(Stroke {
                t0,
                duration: t,
                from: a,
                to: b,
            });
            t0 += t;
        }
        Some(StrokeProfile {
            strokes: out,
            total_s: t0,
        })
    }

    /// Whether every amount is finite and within its range.
    pub fn is_valid(&self) -> bool {
        let amount = |v: f64| v.is_finite() && v >= 0.0;
        self.relative.is_none_or(|r| r.is_valid())
            && amount(self.start_deg)
            && amount(self.shape_deg)
            && amount(self.speed)
            && self.speed < 1.0
            && amount(self.warp)
            && self.warp <= Self::MAX_WARP
    }

    fn rng(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        // Apart from the recorder's streams (0 and 1) of a seed equal to this one.
        rng.set_stream(7);
        rng
    }

    /// The cruise speed factor of this variation.
    pub(crate) fn speed_factor(&self) -> f64 {
        let mut rng = self.rng();
        rng.set_word_pos(1 << 20);
        if self.speed > 0.0 {
            rng.random_range(1.0 - self.speed..=1.0 + self.speed)
        } else {
            1.0
        }
    }

    /// Deforms a planned joint path: start offset fading out, smooth shape deviation
    /// vanishing at both ends; every node clamped into the joint limits.
    pub(crate) fn deform(&self, arm: &ArmModel, nodes: &mut [Slots]) {
        if let Some(rel) = self.relative {
            self.deform_relative(&rel, arm, nodes);
            return;
        }
        let n = nodes.len();
        if n < 2 {
            return;
        }
        let dof = arm.dof();
        let mut rng = self.rng();
        let dir = unit_vector(&mut rng, dof);
        // Three harmonics per joint, random amplitude and phase.
        let mut harmonics = [[(0.0, 0.0); 3]; MAX_JOINTS];
        for joint in harmonics.iter_mut().take(dof) {
            for (h, c) in joint.iter_mut().enumerate() {
                let amp = rng.random_range(-1.0..=1.0) / (h as f64 + 1.0);
                *c = (amp, rng.random_range(0.0..TAU));
            }
        }
        // Normalised by the largest possible sum, 1 + 1/2 + 1/3.
        let norm = self.shape_deg / (1.0 + 0.5 + 1.0 / 3.0);
        let mut arc = vec![0.0; n];
        for k in 1..n {
            arc[k] = arc[k - 1] + crate::trajectory::joint_distance(&nodes[k - 1], &nodes[k]);
        }
        let total = arc[n - 1].max(f64::MIN_POSITIVE);
        for (q, s) in nodes.iter_mut().zip(&arc) {
            let u = s / total;
            let fade = 1.0 - smoothstep(u / Self::START_FADE);
            let envelope = (PI * u).sin();
            for j in 0..dof {
                let shape: f64 = harmonics[j]
                    .iter()
                    .enumerate()
                    .map(|(h, &(a, phi))| a * ((h as f64 + 1.0) * PI * u + phi).sin())
                    .sum();
                q[j] += self.start_deg * dir[j] * fade + norm * envelope * shape;
            }
            arm.clamp_to_limits(q);
        }
    }

    /// The time warp over a motion of `total` seconds: path time as a function of clock
    /// time, monotone, fixing 0 and `total`, with slope within `[1 − warp, 1 + warp]`.
    pub(crate) fn time_warp(&self, total: f64) -> impl Fn(f64) -> f64 + use<> {
        let mut rng = self.rng();
        rng.set_word_pos(2 << 20);
        let cycles = f64::from(rng.random_range(1u32..=2));
        let phase = rng.random_range(0.0..TAU);
        let w = self.warp.min(Self::MAX_WARP);
        let omega = if total > 0.0 {
            TAU * cycles / total
        } else {
            0.0
        };
        let amp = if omega > 0.0 { w / omega } else { 0.0 };
        move |tau: f64| {
            let t = tau + amp * ((omega * tau + phase).sin() - phase.sin());
            t.clamp(0.0, total.max(0.0))
        }
    }
}

/// One stroke of a [`StrokeProfile`].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stroke {
    t0: f64,
    duration: f64,
    from: f64,
    to: f64,
}

/// The timing of the relative model: arc length along the path as a function of clock
/// time, one minimum-jerk stroke after another.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct StrokeProfile {
    strokes: Vec<Stroke>,
    total_s: f64,
}

impl StrokeProfile {
    /// How long the take lasts, seconds.
    pub(crate) fn duration_s(&self) -> f64 {
        self.total_s
    }

    /// Arc length along the path at clock time `t` (clamped to the take).
    pub(crate) fn arc_at(&self, t: f64) -> f64 {
        let Some(last) = self.strokes.last() else {
            return 0.0;
        };
        if t >= self.total_s {
            return last.to;
        }
        let k = self.strokes.partition_point(|s| s.t0 + s.duration <= t);
        let Some(s) = self.strokes.get(k) else {
            return last.to;
        };
        let tau = if s.duration > 0.0 {
            ((t - s.t0) / s.duration).clamp(0.0, 1.0)
        } else {
            1.0
        };
        s.from + (s.to - s.from) * minimum_jerk(tau)
    }
}

/// The minimum-jerk position profile, 10τ³ − 15τ⁴ + 6τ⁵: 0 at 0, 1 at 1, at rest (zero
/// speed and acceleration) at both ends, bell-shaped speed peaking at 1.875 at τ = ½.
fn minimum_jerk(tau: f64) -> f64 {
    let t = tau.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Cumulative arc length of a polyline.
fn arc_of(nodes: &[Slots]) -> Vec<f64> {
    let mut arc = vec![0.0; nodes.len()];
    for k in 1..nodes.len() {
        arc[k] = arc[k - 1] + crate::trajectory::joint_distance(&nodes[k - 1], &nodes[k]);
    }
    arc
}

/// A uniformly random direction in the space of the first `dof` joints (one draw per
/// joint, so a six-joint arm draws what it always drew).
fn unit_vector(rng: &mut ChaCha8Rng, dof: usize) -> Slots {
    loop {
        let mut v = [0.0; MAX_JOINTS];
        for x in v.iter_mut().take(dof) {
            *x = rng.random_range(-1.0..=1.0);
        }
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        // Rejection sampling in the unit ball makes the direction uniform.
        if norm > 1e-6 && norm <= 1.0 {
            return v.map(|x| x / norm);
        }
    }
}

/// 0 below 0, 1 above 1, smooth (C¹) in between.
fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warp_is_monotone_and_fixes_both_ends() {
        for seed in 0..20 {
            let warp = Variation::new(seed).time_warp(7.0);
            assert!(warp(0.0).abs() < 1e-12);
            assert!((warp(7.0) - 7.0).abs() < 1e-9);
            let mut prev = 0.0;
            for k in 1..=700 {
                let tau = f64::from(k) * 0.01;
                let t = warp(tau);
                let slope = (t - prev) / 0.01;
                assert!(
                    (0.8 - 1e-6..=1.2 + 1e-6).contains(&slope),
                    "seed {seed}: {slope}"
                );
                prev = t;
            }
        }
    }

    #[test]
    fn the_deformation_moves_the_start_keeps_the_goal() {
        let arm = ArmModel::pa10_6c();
        let line: Vec<Slots> = (0..=100)
            .map(|k| {
                let f = f64::from(k) / 100.0;
                crate::trajectory::six([0.0, 10.0 + 20.0 * f, 90.0, 0.0, 40.0, 0.0])
            })
            .collect();
        let mut nodes = line.clone();
        Variation::new(3).deform(&arm, &mut nodes);
        let d0 = crate::trajectory::joint_distance(&nodes[0], &line[0]);
        let d_end = crate::trajectory::joint_distance(&nodes[100], &line[100]);
        assert!((d0 - 3.0).abs() < 1e-9, "{d0}");
        assert!(d_end < 1e-9, "{d_end}");
        let max_mid = nodes[40..]
            .iter()
            .zip(&line[40..])
            .map(|(a, b)| crate::trajectory::joint_distance(a, b))
            .fold(0.0, f64::max);
        assert!(max_mid > 0.1 && max_mid <= 2.0 * 6f64.sqrt(), "{max_mid}");
    }

    #[test]
    fn speed_factors_stay_in_range_and_differ_by_seed() {
        let f: Vec<f64> = (0..10).map(|s| Variation::new(s).speed_factor()).collect();
        assert!(f.iter().all(|x| (0.75..=1.25).contains(x)));
        assert!(f.windows(2).any(|w| (w[0] - w[1]).abs() > 1e-3));
    }
}
