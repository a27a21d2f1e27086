use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, MAX_JOINTS};
use crate::perturb::{PerturbError, perturbed_start};
use crate::trajectory::Trajectory;

// ---------------------------------------------------------------------------------------------
// Starting points.

/// Where a closed-loop run starts: sample `start_index` of the demonstration, moved by
/// `offset_deg` (Euclidean, degrees) in a direction drawn from `seed`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The demonstrated sample the arm is put near.
    pub start_index: usize,
    /// Distance from that sample, degrees (0: exactly on it).
    pub offset_deg: f64,
    /// Seed of the offset's direction.
    pub seed: u64,
}

impl Placement {
    /// Exactly at the demonstration's first sample.
    pub const EXACT_START: Self = Self {
        start_index: 0,
        offset_deg: 0.0,
        seed: 0,
    };

    /// The joints of this placement on `demo`.
    pub fn joints(
        &self,
        arm: &ArmModel,
        demo: &Trajectory,
    ) -> Result<[f64; MAX_JOINTS], PerturbError> {
        perturbed_start(arm, demo, self.start_index, self.offset_deg, self.seed)
    }

    /// A short label, e.g. `k=0` or `k=24+3.5°#2`.
    pub fn label(&self) -> String {
        if self.offset_deg == 0.0 {
            format!("k={}", self.start_index)
        } else {
            format!("k={}+{}°#{}", self.start_index, self.offset_deg, self.seed)
        }
    }
}

/// The standard set of starting points of the acceptance tests and the demo: exactly at the
/// start, then offsets of 2, 3.5 and 5° at the start (k = 0) and midway (k = n/2), each with
/// its own direction.
pub fn standard_placements(demo_len: usize) -> Vec<Placement> {
    let mid = demo_len / 2;
    let mut out = vec![Placement::EXACT_START];
    let mut seed = 1;
    for k in [0, mid] {
        for offset_deg in [2.0, 3.5, 5.0] {
            out.push(Placement {
                start_index: k,
                offset_deg,
                seed,
            });
            seed += 1;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placements_cover_start_and_midway() {
        let p = standard_placements(40);
        assert_eq!(p[0], Placement::EXACT_START);
        assert!(p.len() >= 6);
        assert!(
            p.iter()
                .filter(|x| x.start_index == 0 && x.offset_deg > 0.0)
                .count()
                >= 2
        );
        assert!(p.iter().filter(|x| x.start_index == 20).count() >= 2);
        assert!(
            p.iter()
                .filter(|x| x.offset_deg > 0.0)
                .all(|x| (2.0..=5.0).contains(&x.offset_deg))
        );
    }
}
