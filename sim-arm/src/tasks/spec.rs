//! What to generate ([`TaskSpec`]) and why it could not be generated ([`TaskError`]).

use super::TaskId;
use super::plan::plan_task;
use super::record::{arc_fractions, check_range, check_scaled, record};
use crate::arm::ArmModel;
use crate::kinematics::IkError;
use crate::timing::TimedPath;
use crate::trajectory::Trajectory;
use crate::variation::Variation;

/// What to generate: a task, its sequence id, and how to record it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    /// The task.
    pub task: TaskId,
    /// The `seq_id` of every sample.
    pub seq_id: u32,
    /// Seed of the sampling jitter and the sensor noise; same seed, same trajectory.
    pub seed: u64,
    /// Standard deviation of the Gaussian sensor noise on each joint, in degrees; 0 for a
    /// noise-free trajectory. Timing does not depend on it.
    pub noise_sigma_deg: f64,
    /// Sampling rate range `[min, max]` in Hz; each clock interval is uniform in
    /// `[1/max, 1/min]` seconds.
    pub rate_hz: [f64; 2],
    /// The recorder's dead-band: a clock sample is kept only when the (measured) joints moved
    /// at least this far (Euclidean, degrees) since the last kept sample; the first and the
    /// final sample are always kept. 0 keeps every clock sample.
    pub min_step_deg: f64,
    /// Human-like variation of start, speed and shape (`None`: the task as planned).
    pub variation: Option<Variation>,
    /// The task's joint path scaled about its goal (its last planned point) by this factor,
    /// in (0, [`TaskSpec::MAX_SCALE`]]: `q' = goal + scale·(q − goal)`; 1 is the task as
    /// planned. See [`TaskSpec::with_scale`].
    pub scale: f64,
}

impl TaskSpec {
    /// Default sensor noise: 0.02° per joint.
    pub const DEFAULT_NOISE_SIGMA_DEG: f64 = 0.02;
    /// The paper's sampling rate range, 6–10 Hz.
    pub const DEFAULT_RATE_HZ: [f64; 2] = [6.0, 10.0];
    /// Default recording dead-band, degrees.
    pub const DEFAULT_MIN_STEP_DEG: f64 = 2.0;
    /// The largest path scale, [`TaskSpec::with_scale`].
    pub const MAX_SCALE: f64 = 10.0;

    /// A spec with `seq_id` 0, seed 0, the default noise, the paper's rate range and the
    /// default dead-band.
    pub fn new(task: TaskId) -> Self {
        Self {
            task,
            seq_id: 0,
            seed: 0,
            noise_sigma_deg: Self::DEFAULT_NOISE_SIGMA_DEG,
            rate_hz: Self::DEFAULT_RATE_HZ,
            min_step_deg: Self::DEFAULT_MIN_STEP_DEG,
            variation: None,
            scale: 1.0,
        }
    }

    /// With this sequence id.
    pub fn with_seq_id(self, seq_id: u32) -> Self {
        Self { seq_id, ..self }
    }

    /// With this seed.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// With this sensor noise (degrees, standard deviation).
    pub fn with_noise_sigma_deg(self, noise_sigma_deg: f64) -> Self {
        Self {
            noise_sigma_deg,
            ..self
        }
    }

    /// With this sampling rate range (Hz).
    pub fn with_rate_hz(self, min_hz: f64, max_hz: f64) -> Self {
        Self {
            rate_hz: [min_hz, max_hz],
            ..self
        }
    }

    /// With this recording dead-band (degrees; 0 keeps every clock sample).
    pub fn with_min_step_deg(self, min_step_deg: f64) -> Self {
        Self {
            min_step_deg,
            ..self
        }
    }

    /// With the joint path scaled about the task's goal by `scale`, in
    /// (0, [`TaskSpec::MAX_SCALE`]]: every recorded state is `goal + scale·(q − goal)`,
    /// where q is the state the unscaled take would have had at that instant.
    ///
    /// The take is planned, varied and timed unscaled, and scaled as it is sampled, before
    /// sensor noise: so a scaled take lasts as long as the unscaled one (a person draws a
    /// small letter in about the time of a large one, not five times faster), its samples
    /// fall at the same instants, its variation scales with it, and the sensor noise stays
    /// absolute (it is the sensor's, not the motion's). Joint speeds scale by `scale`, so
    /// above 1 a take can exceed the arm's speed limits; a scaled take that leaves the
    /// joint limits is refused ([`TaskError::ScaledOutOfLimits`]) rather than clamped,
    /// which would change its shape. The recorder's dead-band ([`TaskSpec::min_step_deg`])
    /// is absolute too; at a fixed rate it is 0.
    pub fn with_scale(self, scale: f64) -> Self {
        Self { scale, ..self }
    }

    /// With this human-like variation (see [`Variation`]).
    pub fn with_variation(self, variation: Variation) -> Self {
        Self {
            variation: Some(variation),
            ..self
        }
    }

    /// `n` demonstrations of the task, as a person gives them: demonstration k (from 0) has
    /// `seq_id + k`, recording seed `seed + k` (its own jitter and noise) and its own
    /// variation of start, speed and shape — this spec's [`Variation`] (or the default one
    /// with seed 0) with a seed derived from its seed and k.
    pub fn generate_demos(&self, arm: &ArmModel, n: u32) -> Result<Vec<Trajectory>, TaskError> {
        let base = self.variation.unwrap_or_else(|| Variation::new(0));
        (0..n)
            .map(|k| {
                let variation = Variation {
                    seed: mix(base.seed, u64::from(k)),
                    ..base
                };
                self.with_seq_id(self.seq_id.wrapping_add(k))
                    .with_seed(self.seed.wrapping_add(u64::from(k)))
                    .with_variation(variation)
                    .generate(arm)
            })
            .collect()
    }

    /// Plans the task on `arm` and records it.
    pub fn generate(&self, arm: &ArmModel) -> Result<Trajectory, TaskError> {
        let [min_hz, max_hz] = self.rate_hz;
        if !(min_hz.is_finite() && max_hz.is_finite() && min_hz > 0.0 && min_hz <= max_hz) {
            return Err(TaskError::InvalidRate { min_hz, max_hz });
        }
        if !(self.noise_sigma_deg.is_finite() && self.noise_sigma_deg >= 0.0) {
            return Err(TaskError::InvalidNoise {
                sigma_deg: self.noise_sigma_deg,
            });
        }
        if !(self.min_step_deg.is_finite() && self.min_step_deg >= 0.0) {
            return Err(TaskError::InvalidMinStep {
                min_step_deg: self.min_step_deg,
            });
        }
        if !(self.scale.is_finite() && self.scale > 0.0 && self.scale <= Self::MAX_SCALE) {
            return Err(TaskError::InvalidScale { scale: self.scale });
        }
        if let Some(v) = &self.variation
            && !v.is_valid()
        {
            return Err(TaskError::InvalidVariation { variation: *v });
        }
        let mut plan = plan_task(arm, self.task)?;
        if let Some(v) = &self.variation {
            v.deform(arm, &mut plan.nodes);
            if v.relative.is_none() {
                plan.law.cruise_deg_s *= v.speed_factor();
            }
        }
        let timed = TimedPath::new(arm, &plan.nodes, &plan.corners, &plan.law);
        check_range(arm, self.task, timed.nodes())?;
        check_scaled(arm, self.task, self.scale, timed.nodes())?;
        let profile = self.variation.as_ref().and_then(|v| {
            // The relative model's strokes end at the planned corners, found on the timed
            // (blended, respaced) path at the same fraction of arc length.
            let arc = arc_fractions(&plan.nodes);
            let breaks: Vec<f64> = plan
                .corners
                .iter()
                .filter_map(|&c| arc.get(c).copied())
                .collect();
            v.stroke_profile(arm, timed.nodes(), &breaks, timed.duration_s())
        });
        match (&self.variation, profile) {
            (_, Some(profile)) => {
                let by_arc = timed.by_arc();
                record(arm, &by_arc, self, profile.duration_s(), |t| {
                    profile.arc_at(t)
                })
            }
            (Some(v), None) => {
                let total = timed.duration_s();
                record(arm, &timed, self, total, v.time_warp(total))
            }
            (None, None) => record(arm, &timed, self, timed.duration_s(), |t| t),
        }
    }
}

/// Why a task could not be generated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// A recorded state does not fit the arm's joints. Not expected: the planner works in
    /// the arm's own joints.
    #[error("a recorded state does not fit the arm's {found} joints")]
    WrongDof {
        /// The arm's joint count.
        found: usize,
    },
    /// The sampling rate range is not `0 < min ≤ max` (finite).
    #[error("invalid sampling rate range [{min_hz}, {max_hz}] Hz")]
    InvalidRate {
        /// Lower rate given.
        min_hz: f64,
        /// Upper rate given.
        max_hz: f64,
    },
    /// The noise standard deviation is negative or not finite.
    #[error("invalid noise standard deviation {sigma_deg} deg")]
    InvalidNoise {
        /// The value given.
        sigma_deg: f64,
    },
    /// The dead-band is negative or not finite.
    #[error("invalid recording dead-band {min_step_deg} deg")]
    InvalidMinStep {
        /// The value given.
        min_step_deg: f64,
    },
    /// The path scale is not in (0, [`TaskSpec::MAX_SCALE`]].
    #[error("invalid path scale {scale} (expected a factor in (0, 10])")]
    InvalidScale {
        /// The value given.
        scale: f64,
    },
    /// Scaled about its goal, the task's path leaves a joint's limits.
    #[error(
        "task {task} scaled by {scale}: joint {joint} reaches {value_deg:.1} deg, outside its limits"
    )]
    ScaledOutOfLimits {
        /// The task.
        task: TaskId,
        /// The scale.
        scale: f64,
        /// Joint index, from 0.
        joint: usize,
        /// The offending value.
        value_deg: f64,
    },
    /// A variation amount is negative, not finite or beyond its range.
    #[error("invalid variation {variation:?}")]
    InvalidVariation {
        /// The variation given.
        variation: Variation,
    },
    /// The arm cannot follow the task's path (out of reach or blocked by a joint limit).
    #[error("task {task}: {step}")]
    Unreachable {
        /// The task.
        task: TaskId,
        /// Which part of the task.
        step: &'static str,
        /// What the IK reported.
        source: IkError,
    },
    /// The planned path leaves the memory's quantisation range (±185° for a DH arm, the
    /// joint's limits for a URDF arm: [`ArmModel::memory_joint_ranges`]).
    #[error(
        "task {task}: joint {joint} reaches {value_deg:.1}, outside the memory's range [{min}, {max}]"
    )]
    OutOfRange {
        /// The task.
        task: TaskId,
        /// Joint index, from 0.
        joint: usize,
        /// The offending value (degrees, or millimetres for a prismatic joint).
        value_deg: f64,
        /// The range's lower end.
        min: f64,
        /// The range's upper end.
        max: f64,
    },
}

/// A seed for item `k` of a family seeded by `seed` (SplitMix64's finaliser), so that
/// neighbouring seeds give unrelated variations.
fn mix(seed: u64, k: u64) -> u64 {
    let mut z = seed ^ k.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
