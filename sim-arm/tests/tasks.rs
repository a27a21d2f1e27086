//! Properties of the generated tasks.
#![allow(missing_docs, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sim_arm::prelude::*;
use sim_arm::{QUANTISATION_RANGE_DEG, Variation, joint_slots};

const SEEDS: [u64; 4] = [0, 1, 7, 12345];

fn arm() -> ArmModel {
    ArmModel::pa10_6c()
}

fn clean(task: TaskId, seed: u64) -> Trajectory {
    TaskSpec::new(task)
        .with_seed(seed)
        .with_noise_sigma_deg(0.0)
        .generate(&arm())
        .unwrap_or_else(|e| panic!("task {task} seed {seed}: {e}"))
}

/// Every clock sample, without the dead-band.
fn clock(spec: TaskSpec) -> Trajectory {
    spec.with_min_step_deg(0.0).generate(&arm()).unwrap()
}

#[test]
fn tasks_stay_within_limits_range_and_speeds() {
    let arm = arm();
    for task in TaskId::ALL {
        for seed in SEEDS {
            let spec = TaskSpec::new(task)
                .with_seed(seed)
                .with_noise_sigma_deg(0.0);
            let kept = spec.generate(&arm).unwrap();
            let n = kept.samples.len();
            assert!(
                (30..=120).contains(&n),
                "task {task} seed {seed}: {n} samples"
            );
            let all = clock(spec);
            for t in [&kept, &all] {
                for s in &t.samples {
                    assert!(arm.within_limits(&s.joints_deg), "{task}: {s:?}");
                    assert!(
                        s.joints_deg
                            .iter()
                            .all(|q| q.abs() <= QUANTISATION_RANGE_DEG)
                    );
                }
                // Average joint speeds between consecutive samples (clock or kept) stay
                // within 80 % of the limits, the planner's margin.
                for w in t.samples.windows(2) {
                    let dt = w[1].t_s - w[0].t_s;
                    for (i, j) in arm.joints().iter().enumerate() {
                        let v = (w[1].joints_deg[i] - w[0].joints_deg[i]).abs() / dt;
                        assert!(
                            v <= 0.8 * j.max_speed_deg_s * 1.001,
                            "{task} joint {i}: {v} deg/s"
                        );
                    }
                }
            }
            // The clock ticks at 6–10 Hz.
            for w in all.samples.windows(2) {
                let dt = w[1].t_s - w[0].t_s;
                assert!(
                    (0.1 - 1e-9..=1.0 / 6.0 + 1e-9).contains(&dt),
                    "{task}: dt {dt}"
                );
            }
        }
    }
}

#[test]
fn samples_are_well_formed() {
    let arm = arm();
    for task in TaskId::ALL {
        let t = TaskSpec::new(task)
            .with_seq_id(42)
            .with_seed(3)
            .generate(&arm)
            .unwrap();
        assert_eq!(t.seq_id, 42);
        assert_eq!(t.samples[0].t_s, 0.0);
        for (k, s) in t.samples.iter().enumerate() {
            assert_eq!(s.seq_id, 42);
            assert_eq!(s.index as usize, k);
            let fk = arm.fk(&s.joints_deg).unwrap();
            assert_eq!(fk, s.pose, "pose must be FK of the (noisy) joints");
        }
        for w in t.samples.windows(2) {
            assert!(w[1].t_s > w[0].t_s);
        }
    }
}

/// The dead-band keeps a subsequence of the clock samples: the first and the final one, and
/// otherwise exactly those that moved at least `min_step` from the last kept one (the final
/// pose replacing a last kept sample closer than that).
fn check_dead_band(spec: TaskSpec) -> (usize, usize) {
    let kept = spec.generate(&arm()).unwrap();
    let all = clock(spec);
    let min_step = spec.min_step_deg;
    let (first, last) = (&all.samples[0], &all.samples[all.samples.len() - 1]);
    assert_eq!(kept.samples[0].joints_deg, first.joints_deg);
    let end = &kept.samples[kept.samples.len() - 1];
    assert_eq!(end.joints_deg, last.joints_deg);
    assert_eq!(end.t_s, last.t_s);
    let mut expected: Vec<&Sample> = vec![first];
    for s in &all.samples[1..all.samples.len() - 1] {
        let prev = expected[expected.len() - 1];
        if joint_distance(&prev.joints_deg, &s.joints_deg) >= min_step {
            expected.push(s);
        }
    }
    if expected.len() > 1
        && joint_distance(&expected[expected.len() - 1].joints_deg, &last.joints_deg) < min_step
    {
        expected.pop();
    }
    expected.push(last);
    assert_eq!(kept.samples.len(), expected.len(), "{spec:?}");
    for (k, e) in kept.samples.iter().zip(&expected) {
        assert_eq!(k.t_s, e.t_s);
        assert_eq!(k.joints_deg, e.joints_deg);
    }
    for w in kept.samples.windows(2) {
        assert!(joint_distance(&w[0].joints_deg, &w[1].joints_deg) >= min_step);
    }
    (all.samples.len(), kept.samples.len())
}

#[test]
fn dead_band_keeps_moving_samples_and_both_ends() {
    for task in TaskId::ALL {
        for seed in SEEDS {
            let (all, kept) = check_dead_band(TaskSpec::new(task).with_seed(seed));
            // At 6–10 Hz the arm moves 6–10° per tick while cruising: only samples while
            // starting or stopping can fall inside a 2° dead-band.
            assert!(all - kept <= 2, "{task} seed {seed}: {all} -> {kept}");
        }
        // At 50 Hz the arm moves ~1.2° per tick: the dead-band drops about every other one.
        let (all, kept) = check_dead_band(TaskSpec::new(task).with_rate_hz(50.0, 50.0));
        assert!(kept * 10 < all * 6, "{task}: {all} -> {kept}");
        // A wider dead-band drops more.
        check_dead_band(TaskSpec::new(task).with_min_step_deg(7.0));
    }
}

#[test]
fn demonstrations_are_brisk() {
    // The per-sample step the memory's activation radius (r = 10° in arithmetic mode) is to
    // be compared with; printed for reference (run with --nocapture).
    for task in TaskId::ALL {
        for sigma in [0.0, TaskSpec::DEFAULT_NOISE_SIGMA_DEG] {
            let mut steps = Vec::new();
            let mut lens = Vec::new();
            for seed in SEEDS {
                let t = TaskSpec::new(task)
                    .with_seed(seed)
                    .with_noise_sigma_deg(sigma)
                    .generate(&arm())
                    .unwrap();
                lens.push(t.samples.len());
                let s = t.joint_steps();
                // All but the last step (into the final rest pose) are at least the
                // dead-band; none exceeds the radius.
                assert!(s[..s.len() - 1].iter().all(|&x| x >= 2.0), "{task}: {s:?}");
                steps.extend(s);
            }
            steps.sort_by(f64::total_cmp);
            let n = steps.len();
            let (median, p10, p90, max) =
                (steps[n / 2], steps[n / 10], steps[n * 9 / 10], steps[n - 1]);
            println!(
                "task {task} sigma {sigma}: samples {lens:?}, step p10 {p10:.2} median {median:.2} \
                 p90 {p90:.2} max {max:.2} deg"
            );
            assert!((7.0..=9.0).contains(&median), "{task}: median {median}");
            assert!(p10 > 5.5, "{task}: p10 {p10}");
            assert!(max <= 10.0, "{task}: max {max}");
        }
    }
}

#[test]
fn no_singular_configurations() {
    for task in TaskId::ALL {
        let t = clean(task, 5);
        for s in &t.samples {
            // E1 = 0 (stretched) and W1 = 0 (E2, W2 aligned) are singular.
            assert!(s.joints_deg[2].abs() > 20.0, "{task}: {s:?}");
            assert!(s.joints_deg[4].abs() > 20.0, "{task}: {s:?}");
        }
    }
}

#[test]
fn roll_pitch_yaw_never_wrap_within_a_task() {
    for task in TaskId::ALL {
        let t = clean(task, 2);
        for w in t.samples.windows(2) {
            for k in 0..3 {
                // A wrap would jump by nearly 360°; brisk steps turn the tool by < 30°.
                let d = (w[1].pose.rpy_deg[k] - w[0].pose.rpy_deg[k]).abs();
                assert!(
                    d < 30.0,
                    "{task}: rpy jumps {:?} -> {:?}",
                    w[0].pose,
                    w[1].pose
                );
            }
        }
    }
}

#[test]
fn deterministic_per_seed() {
    let arm = arm();
    for task in TaskId::ALL {
        let spec = TaskSpec::new(task).with_seed(9);
        assert_eq!(spec.generate(&arm).unwrap(), spec.generate(&arm).unwrap());
        assert_ne!(
            spec.generate(&arm).unwrap(),
            spec.with_seed(10).generate(&arm).unwrap()
        );
    }
}

#[test]
fn noise_does_not_change_timing() {
    let quiet = clock(
        TaskSpec::new(TaskId::A)
            .with_seed(4)
            .with_noise_sigma_deg(0.0),
    );
    let noisy = clock(
        TaskSpec::new(TaskId::A)
            .with_seed(4)
            .with_noise_sigma_deg(0.05),
    );
    assert_eq!(quiet.samples.len(), noisy.samples.len());
    let mut sum_sq = 0.0;
    let mut count = 0.0;
    for (a, b) in quiet.samples.iter().zip(&noisy.samples) {
        assert_eq!(a.t_s, b.t_s);
        for k in 0..6 {
            let d = b.joints_deg[k] - a.joints_deg[k];
            assert!(d.abs() < 0.05 * 6.0);
            sum_sq += d * d;
            count += 1.0;
        }
    }
    let sigma = (sum_sq / count).sqrt();
    assert!((sigma - 0.05).abs() < 0.015, "measured noise {sigma}");
}

#[test]
fn sampling_rate_and_dead_band_are_validated() {
    let arm = arm();
    let t = clock(TaskSpec::new(TaskId::C).with_rate_hz(20.0, 20.0));
    for w in t.samples.windows(2) {
        assert!((w[1].t_s - w[0].t_s - 0.05).abs() < 1e-9);
    }
    for (lo, hi) in [(0.0, 10.0), (10.0, 6.0), (f64::NAN, 10.0)] {
        assert!(matches!(
            TaskSpec::new(TaskId::C).with_rate_hz(lo, hi).generate(&arm),
            Err(sim_arm::TaskError::InvalidRate { .. })
        ));
    }
    assert!(matches!(
        TaskSpec::new(TaskId::C)
            .with_noise_sigma_deg(-1.0)
            .generate(&arm),
        Err(sim_arm::TaskError::InvalidNoise { .. })
    ));
    for bad in [-1.0, f64::NAN, f64::INFINITY] {
        assert!(matches!(
            TaskSpec::new(TaskId::C)
                .with_min_step_deg(bad)
                .generate(&arm),
            Err(sim_arm::TaskError::InvalidMinStep { .. })
        ));
    }
}

// ---- geometry of the demonstrated joint path (samples joined linearly) ------------------

type Q = [f64; MAX_JOINTS];

fn sub(a: &Q, b: &Q) -> Q {
    std::array::from_fn(|i| a[i] - b[i])
}

fn dot(a: &Q, b: &Q) -> f64 {
    (0..6).map(|i| a[i] * b[i]).sum()
}

/// Distance between the segments p0–p1 and q0–q1 (closest points by alternating
/// projection, exact enough for a test that allows chord errors of a degree).
fn segment_distance(p0: &Q, p1: &Q, q0: &Q, q1: &Q) -> f64 {
    let (u, v) = (sub(p1, p0), sub(q1, q0));
    let at = |a: &Q, d: &Q, t: f64| -> Q { std::array::from_fn(|i| a[i] + d[i] * t) };
    let project = |a: &Q, d: &Q, x: &Q| -> f64 {
        let l = dot(d, d);
        if l == 0.0 {
            0.0
        } else {
            (dot(&sub(x, a), d) / l).clamp(0.0, 1.0)
        }
    };
    let (mut s, mut t) = (0.5, 0.5);
    for _ in 0..50 {
        t = project(q0, &v, &at(p0, &u, s));
        s = project(p0, &u, &at(q0, &v, t));
    }
    joint_distance(&at(p0, &u, s), &at(q0, &v, t))
}

/// Distance from `x` to the polyline of `samples`.
fn to_polyline(samples: &[Sample], x: &Q) -> f64 {
    samples
        .windows(2)
        .map(|w| segment_distance(&w[0].joints_deg, &w[1].joints_deg, x, x))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn figure_eight_crosses_itself_in_joint_space() {
    let centre = [0.0, -0.62, 0.40];
    let near_centre = |s: &Sample| {
        let d: f64 = (0..3).map(|k| (s.pose.xyz_m[k] - centre[k]).powi(2)).sum();
        d.sqrt() < 0.08
    };
    for seed in SEEDS {
        for noise in [0.0, TaskSpec::DEFAULT_NOISE_SIGMA_DEG] {
            let t = TaskSpec::new(TaskId::D)
                .with_seed(seed)
                .with_noise_sigma_deg(noise)
                .generate(&arm())
                .unwrap();
            let s = &t.samples;
            // Two passes through the centre, many samples apart, whose segments come within
            // a degree of each other: the path crosses itself.
            let mut best = (f64::INFINITY, 0, 0);
            for i in 0..s.len() - 1 {
                for j in i + 8..s.len() - 1 {
                    if !(near_centre(&s[i]) && near_centre(&s[j])) {
                        continue;
                    }
                    let d = segment_distance(
                        &s[i].joints_deg,
                        &s[i + 1].joints_deg,
                        &s[j].joints_deg,
                        &s[j + 1].joints_deg,
                    );
                    if d < best.0 {
                        best = (d, i, j);
                    }
                }
            }
            assert!(best.0 < 1.0, "seed {seed}: closest passes {best:?}");
        }
    }
}

#[test]
fn beckoning_repeats() {
    let raised = [0.0, 5.0, 80.0, 0.0, 30.0, 0.0];
    let curled = [0.0, 5.0, 96.0, 0.0, 70.0, 0.0];
    for seed in SEEDS {
        let t = clean(TaskId::E, seed);
        let s = &t.samples;
        // Separate passes of the path near a configuration: runs of segments within 1.5°.
        let passes = |q: &Q| {
            let mut runs: Vec<usize> = Vec::new();
            let mut inside = false;
            for (k, w) in s.windows(2).enumerate() {
                let now = segment_distance(&w[0].joints_deg, &w[1].joints_deg, q, q) < 1.5;
                if now && !inside {
                    runs.push(k);
                }
                inside = now;
            }
            runs
        };
        assert_eq!(passes(&joint_slots(&curled)).len(), 4, "seed {seed}");
        // Between strokes the path passes through the raised pose; the first and the last
        // pass are rounded off by the blends into and out of the gesture.
        let between = passes(&joint_slots(&raised));
        assert_eq!(between.len(), 3, "seed {seed}: {between:?}");
        // Every sample of the second stroke lies on the path of the third.
        let second = &s[between[0] + 1..=between[1]];
        let third = &s[between[1]..=between[2] + 1];
        for a in second {
            let d = to_polyline(third, &a.joints_deg);
            assert!(d < 1.0, "seed {seed}: sample {} is {d} deg off", a.index);
        }
    }
}

/// Human-like demonstrations (`--demos N --variation SEED`): every sample of every task,
/// demonstration and rate within the joint limits and the speed limits; each demonstration
/// its own seq_id; starts a few degrees apart, a common goal, different speeds.
#[test]
fn varied_demonstrations_stay_within_limits_and_share_the_goal() {
    let arm = arm();
    for task in TaskId::ALL {
        for hz in [None, Some(100.0)] {
            let mut spec = TaskSpec::new(task)
                .with_seq_id(5)
                .with_noise_sigma_deg(0.0)
                .with_variation(Variation::new(9));
            if let Some(hz) = hz {
                spec = spec.with_rate_hz(hz, hz).with_min_step_deg(0.0);
            }
            let demos = spec.generate_demos(&arm, 5).unwrap();
            let plain = TaskSpec::new(task)
                .with_noise_sigma_deg(0.0)
                .generate(&arm)
                .unwrap();
            let goal = plain.samples.last().unwrap().joints_deg;
            let start = plain.samples[0].joints_deg;
            assert_eq!(
                demos.iter().map(|d| d.seq_id).collect::<Vec<_>>(),
                vec![5, 6, 7, 8, 9]
            );
            let mut durations = Vec::new();
            for d in &demos {
                assert!(d.samples.iter().all(|s| s.seq_id == d.seq_id));
                for s in &d.samples {
                    assert!(arm.within_limits(&s.joints_deg), "{task}: {s:?}");
                }
                // The time warp never pushes a joint past its speed limit (the time law
                // uses 80 % of it, the warp at most 1.2×).
                for w in d.samples.windows(2) {
                    let dt = w[1].t_s - w[0].t_s;
                    for (i, j) in arm.joints().iter().enumerate() {
                        let v = (w[1].joints_deg[i] - w[0].joints_deg[i]).abs() / dt;
                        assert!(v <= j.max_speed_deg_s, "{task} {hz:?} joint {i}: {v} deg/s");
                    }
                }
                let s0 = joint_distance(&d.samples[0].joints_deg, &start);
                assert!((1.0..=3.0 + 1e-9).contains(&s0), "{task}: start {s0}° off");
                let end = d.samples.last().unwrap();
                assert!(
                    joint_distance(&end.joints_deg, &goal) < 1e-6,
                    "{task}: goal"
                );
                durations.push(end.t_s);
            }
            let (lo, hi) = durations
                .iter()
                .fold((f64::INFINITY, 0.0f64), |(l, h), &t| (l.min(t), h.max(t)));
            assert!(hi > lo * 1.05, "{task}: durations {durations:?}");
            if let Some(hz) = hz {
                for w in demos[0].samples.windows(2) {
                    assert!((w[1].t_s - w[0].t_s - 1.0 / hz).abs() < 1e-9);
                }
            }
        }
    }
}

#[test]
fn an_invalid_variation_is_refused() {
    let v = Variation {
        warp: 0.5,
        ..Variation::new(0)
    };
    assert!(matches!(
        TaskSpec::new(TaskId::A).with_variation(v).generate(&arm()),
        Err(sim_arm::TaskError::InvalidVariation { .. })
    ));
}

/// FNV-1a over the bits of every number of every sample (time, joint slots, pose).
fn fingerprint(takes: &[Trajectory]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for t in takes {
        for s in &t.samples {
            eat(u64::from(s.index));
            eat(s.t_s.to_bits());
            for v in s
                .joints_deg
                .iter()
                .chain(&s.pose.xyz_m)
                .chain(&s.pose.rpy_deg)
            {
                eat(v.to_bits());
            }
        }
    }
    h
}

/// The PA10-6C's recordings do not change when the task code changes (DESIGN §16: "the
/// PA10-6C stays the default and its figures do not change"): every task, plain, with each
/// variation model, scaled and at a fixed rate, bit for bit as at `a1aeeae` (before the
/// tasks were carried over to other arms). A change that means to alter them updates the
/// fingerprint and says why.
#[test]
fn the_pa10_recordings_are_bit_for_bit_what_they_were() {
    let arm = arm();
    let mut takes = Vec::new();
    let tasks = TaskId::ALL.into_iter().chain(TaskId::planar_family());
    for task in tasks {
        let spec = TaskSpec::new(task).with_seed(3);
        takes.push(spec.generate(&arm).unwrap());
        takes.extend(spec.generate_demos(&arm, 2).unwrap());
        let human = spec
            .with_rate_hz(100.0, 100.0)
            .with_min_step_deg(0.0)
            .with_variation(Variation::human(5));
        takes.extend(human.generate_demos(&arm, 2).unwrap());
        takes.extend(human.with_scale(0.2).generate_demos(&arm, 2).unwrap());
    }
    assert_eq!(
        fingerprint(&takes),
        3_184_150_084_485_082_490,
        "{} takes",
        takes.len()
    );
}
