use sdm_service::engine::{
    ConfigError, DEFAULT_FIELDS, DEFAULT_JOINT_RANGE, FieldRange, JumpPolicy, MemoryConfig, Mode,
};
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, MAX_JOINTS, TASK_JOINTS};

/// Which memory to create: mode, activation radius (in the mode's unit, see
/// [`Mode::distance_unit`]), RNG seed, folds, and the read and stream settings of DESIGN §8.
/// A setting left `None` is the engine's default; everything else is the engine's default
/// too (capacity 10000, α = 0.02, nearest-location fallback, the arm's quantisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemorySpec {
    /// Representation and distance.
    pub mode: Mode,
    /// Activation radius (`None`: derived from the data, the engine's default).
    pub radius: Option<f64>,
    /// Seed of the memory's random number generator.
    pub seed: u64,
    /// k, the number of folds (1: the paper's memory).
    pub folds: u32,
    /// κ of the read p = mean(d) + κ·(q − mean(a)) (0: the paper's read).
    pub read_gain: Option<f64>,
    /// Stream conditioning step, in [`Mode::step_unit`] (0: every sample is written).
    pub min_step: Option<f64>,
    /// Jump limit, in [`Mode::step_unit`]; `None` here and in the engine: derived from the
    /// data.
    pub max_step: Option<f64>,
    /// What a jump does.
    pub jump: Option<JumpPolicy>,
    /// Quantisation of every joint (`None`: the engine's default, ±185° at 0.1°).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_range: Option<FieldRange>,
    /// Quantisation of joint j, overriding `joint_range` where given: a URDF arm's limits
    /// ([`MemorySpec::for_arm`]).
    #[serde(default, skip_serializing_if = "no_joint_ranges")]
    pub per_joint: [Option<FieldRange>; MAX_JOINTS],
    /// Joints of every state (the arm's; [`TASK_JOINTS`] by default).
    #[serde(default = "task_joints")]
    pub joints: u32,
}

fn task_joints() -> u32 {
    TASK_JOINTS as u32
}

fn no_joint_ranges(ranges: &[Option<FieldRange>; MAX_JOINTS]) -> bool {
    ranges.iter().all(Option::is_none)
}

impl MemorySpec {
    /// A spec with this radius, seed 0, one fold and the engine's defaults for the rest.
    pub fn new(mode: Mode, radius: f64) -> Self {
        Self {
            radius: Some(radius),
            ..Self::defaults(mode)
        }
    }

    /// The engine's defaults: radius and conditioning step derived from the data (DESIGN
    /// §14), seed 0, one fold.
    pub fn defaults(mode: Mode) -> Self {
        Self {
            mode,
            radius: None,
            seed: 0,
            folds: 1,
            read_gain: None,
            min_step: None,
            max_step: None,
            jump: None,
            joint_range: None,
            per_joint: [None; MAX_JOINTS],
            joints: task_joints(),
        }
    }

    /// With the joint count of `arm` and its joint quantisation
    /// ([`ArmModel::memory_joint_ranges`]): a URDF arm's limits, joint by joint, each level
    /// left to the data ([`FieldRange::derived`]: provisionally 0.1°, or 0.1 mm on a
    /// prismatic joint, and finer on a small motion unless a setting counted in levels is
    /// given); unchanged for DH arms.
    pub fn for_arm(self, arm: &ArmModel) -> Self {
        let mut per_joint = [None; MAX_JOINTS];
        if let Some(ranges) = arm.memory_joint_ranges() {
            for (p, (lo, hi)) in per_joint.iter_mut().zip(ranges) {
                *p = Some(FieldRange::derived(lo, hi));
            }
        }
        Self {
            joints: arm.dof() as u32,
            joint_range: None,
            per_joint,
            ..self
        }
    }

    /// The quantisation of joint `j`: its own range, the common one or the engine's
    /// default.
    pub fn joint_field(&self, j: usize) -> FieldRange {
        self.per_joint
            .get(j)
            .copied()
            .flatten()
            .or(self.joint_range)
            .unwrap_or(DEFAULT_JOINT_RANGE)
    }

    /// The paper's memory, stated explicitly so that a change of the engine's defaults
    /// cannot change it: one fold, the paper's read (κ = 0), no stream conditioning, jumps
    /// only flagged. Table I and the demo use it, so that their figures stay comparable with
    /// the paper's.
    pub fn paper(mode: Mode, radius: f64) -> Self {
        Self {
            read_gain: Some(0.0),
            min_step: Some(0.0),
            jump: Some(JumpPolicy::Flag),
            ..Self::new(mode, radius)
        }
    }

    /// With `folds` folds.
    pub fn with_folds(self, folds: u32) -> Self {
        Self { folds, ..self }
    }

    /// With this RNG seed.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// The engine configuration of this spec.
    pub fn config(&self) -> Result<MemoryConfig, ConfigError> {
        let mut b = MemoryConfig::builder(self.mode)
            .seed(self.seed)
            .folds(self.folds)
            .joints(self.joints);
        if let Some(r) = self.radius {
            b = b.radius(r);
        }
        if let Some(k) = self.read_gain {
            b = b.read_gain(k);
        }
        if let Some(s) = self.min_step {
            b = b.min_step(s);
        }
        if self.max_step.is_some() {
            b = b.max_step(self.max_step);
        }
        if let Some(j) = self.jump {
            b = b.jump(j);
        }
        if self.joint_range.is_some() || !no_joint_ranges(&self.per_joint) {
            let mut fields = DEFAULT_FIELDS;
            for (j, f) in fields.iter_mut().take(MAX_JOINTS).enumerate() {
                *f = self.joint_field(j);
            }
            b = b.fields(fields);
        }
        b.build()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_spec_states_the_papers_read() {
        let c = MemorySpec::paper(Mode::Binary, 30.0)
            .with_folds(2)
            .config()
            .unwrap();
        assert_eq!((c.read_gain, c.min_step, c.folds), (0.0, 0.0, 2));
        assert_eq!(c.jump, JumpPolicy::Flag);
    }
}
