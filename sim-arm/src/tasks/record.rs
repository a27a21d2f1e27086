//! The recorder: range and scale checks on the timed path, and sampling it on a jittered
//! clock with sensor noise and a dead-band.

use std::f64::consts::TAU;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{TaskError, TaskId, TaskSpec};
use crate::arm::{ArmModel, MAX_JOINTS};
use crate::timing::TimedPath;
use crate::trajectory::{Sample, Slots, Trajectory, joint_distance};

/// Checks the timed joint path against the memory's ranges.
pub(super) fn check_range(arm: &ArmModel, task: TaskId, nodes: &[Slots]) -> Result<(), TaskError> {
    let ranges = arm.memory_ranges_or_default();
    for q in nodes {
        for (joint, (&v, &(min, max))) in q.iter().zip(&ranges).enumerate() {
            if v < min || v > max {
                return Err(TaskError::OutOfRange {
                    task,
                    joint,
                    value_deg: v,
                    min,
                    max,
                });
            }
        }
    }
    Ok(())
}

/// `q` scaled about `goal` by `scale`, in place.
fn scale_about(q: &mut Slots, goal: &Slots, scale: f64) {
    for (v, g) in q.iter_mut().zip(goal) {
        *v = g + scale * (*v - g);
    }
}

/// Checks the timed joint path, scaled about its last node, against the joint limits and
/// the ±185° range.
pub(super) fn check_scaled(
    arm: &ArmModel,
    task: TaskId,
    scale: f64,
    nodes: &[Slots],
) -> Result<(), TaskError> {
    let Some(goal) = nodes.last() else {
        return Ok(());
    };
    if scale == 1.0 {
        return Ok(());
    }
    let ranges = arm.memory_ranges_or_default();
    for q in nodes {
        let mut s = *q;
        scale_about(&mut s, goal, scale);
        for (joint, ((&v, limits), &(min, max))) in
            s.iter().zip(arm.joints()).zip(&ranges).enumerate()
        {
            if v < limits.min_deg || v > limits.max_deg || v < min || v > max {
                return Err(TaskError::ScaledOutOfLimits {
                    task,
                    scale,
                    joint,
                    value_deg: v,
                });
            }
        }
    }
    Ok(())
}

/// A standard normal variate (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1 = 1.0 - rng.random::<f64>(); // (0, 1], so the log is finite
    let u2 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
}

/// Cumulative arc length of a polyline as a fraction of its length (0 … 1).
pub(super) fn arc_fractions(nodes: &[Slots]) -> Vec<f64> {
    let mut arc = vec![0.0; nodes.len()];
    for k in 1..nodes.len() {
        arc[k] = arc[k - 1] + joint_distance(&nodes[k - 1], &nodes[k]);
    }
    let total = arc.last().copied().unwrap_or(0.0);
    if total > 0.0 {
        for a in &mut arc {
            *a /= total;
        }
    }
    arc
}

/// Samples the timed path for `total` seconds on the recorder's jittered clock, scales it
/// about its goal, adds sensor noise and applies the dead-band (see `TaskId`, "Timing").
/// `warp` maps clock time to the path's own time (a variation's speed profile; the identity
/// otherwise).
pub(super) fn record(
    arm: &ArmModel,
    path: &TimedPath,
    spec: &TaskSpec,
    total: f64,
    warp: impl Fn(f64) -> f64,
) -> Result<Trajectory, TaskError> {
    let [min_hz, max_hz] = spec.rate_hz;
    let (dt_min, dt_max) = (1.0 / max_hz, 1.0 / min_hz);
    let mut timing = ChaCha8Rng::seed_from_u64(spec.seed);
    // A separate stream, so the timing is the same whatever the noise level.
    let mut noise = ChaCha8Rng::seed_from_u64(spec.seed);
    noise.set_stream(1);

    let goal = path.nodes().last().copied().unwrap_or([0.0; MAX_JOINTS]);
    let mut samples: Vec<Sample> = Vec::new();
    let mut t = 0.0;
    loop {
        let last_tick = t >= total;
        let mut q = path.joints_at(warp(t));
        if spec.scale != 1.0 {
            scale_about(&mut q, &goal, spec.scale);
        }
        if spec.noise_sigma_deg > 0.0 {
            for v in q.iter_mut().take(arm.dof()) {
                *v += spec.noise_sigma_deg * gaussian(&mut noise);
            }
            arm.clamp_to_limits(&mut q);
        }
        let moved = samples
            .last()
            .map_or(f64::INFINITY, |prev| joint_distance(&prev.joints_deg, &q));
        if last_tick && samples.len() > 1 && moved < spec.min_step_deg {
            // The arm settled within the dead-band of the last kept sample: the final pose
            // takes its place, so the recording never ends in a near-duplicate pair.
            samples.pop();
        }
        if last_tick || moved >= spec.min_step_deg {
            let pose = arm
                .fk(&q)
                .map_err(|_| TaskError::WrongDof { found: arm.dof() })?;
            samples.push(Sample {
                seq_id: spec.seq_id,
                index: samples.len() as u32,
                t_s: t,
                joints_deg: crate::trajectory::joint_slots(&q),
                pose,
            });
        }
        if last_tick {
            break;
        }
        t += if dt_min < dt_max {
            timing.random_range(dt_min..=dt_max)
        } else {
            dt_min
        };
    }
    Ok(Trajectory {
        seq_id: spec.seq_id,
        samples,
    })
}
