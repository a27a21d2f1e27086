//! Human-like variation of a demonstration: a person never demonstrates a task the same way
//! twice. A [`Variation`] changes where the motion starts (a few degrees), how fast it goes
//! (a cruise speed factor and a smooth time warp) and its shape (smooth low-amplitude
//! deviations), all from one seed, while the goal stays common to every demonstration.
//!
//! The deformation acts on the planned joint path before it is timed, so the timed path
//! still respects the arm's speed limits (the time law caps each joint at a margin of its
//! limit, and the warp never speeds up by more than that margin leaves), and every node is
//! clamped into the joint limits.

use std::f64::consts::{PI, TAU};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::arm::{ArmModel, JOINTS};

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
        }
    }

    /// Whether every amount is finite and within its range.
    pub fn is_valid(&self) -> bool {
        let amount = |v: f64| v.is_finite() && v >= 0.0;
        amount(self.start_deg)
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
    pub(crate) fn deform(&self, arm: &ArmModel, nodes: &mut [[f64; JOINTS]]) {
        let n = nodes.len();
        if n < 2 {
            return;
        }
        let mut rng = self.rng();
        let dir = unit_vector(&mut rng);
        // Three harmonics per joint, random amplitude and phase.
        let mut harmonics = [[(0.0, 0.0); 3]; JOINTS];
        for joint in &mut harmonics {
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
            for j in 0..JOINTS {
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

/// A uniformly random direction in joint space.
fn unit_vector(rng: &mut ChaCha8Rng) -> [f64; JOINTS] {
    loop {
        let v: [f64; JOINTS] = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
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
        let line: Vec<[f64; JOINTS]> = (0..=100)
            .map(|k| {
                let f = f64::from(k) / 100.0;
                [0.0, 10.0 + 20.0 * f, 90.0, 0.0, 40.0, 0.0]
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
