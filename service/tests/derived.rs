//! Settings that follow the data (DESIGN §14, issue 22): a memory left at its defaults holds
//! its first take until it ends, takes that take's size as its scale and derives its radius
//! and conditioning step from it — the same way at any scale, reproducibly through a
//! snapshot and a log replay; explicit settings are kept as given.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "common/durable.rs"]
mod durable;

use sdm_service::durability::{DurableMemory, Record, SimDisk};
use sdm_service::engine::{
    DEFAULT_JOINTS, Derive, Memory, MemoryConfig, Mode, Observed, Scale, State, scale,
};

const MODES: [Mode; 3] = [Mode::Arithmetic, Mode::Binary, Mode::SumCode];

/// A smooth two-joint take of `n` states ending at a common goal, scaled by `f` about it:
/// joint 2 sweeps 20°, joint 3 10° with a bend (a small human-like motion), the other
/// joints still.
fn take(seq_id: u32, n: u32, f: f64) -> Vec<State> {
    let goal = [10.0, 30.0, 80.0, 0.0, 40.0, 0.0];
    (0..n)
        .map(|i| {
            let s = f64::from(i) / f64::from(n - 1);
            // Minimum-jerk phase: bell-shaped speed.
            let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
            let off = [
                0.0,
                -20.0 * (1.0 - p),
                -10.0 * (1.0 - p) + 4.0 * (std::f64::consts::PI * p).sin(),
                0.0,
                0.0,
                0.0,
            ];
            let joints: [f64; DEFAULT_JOINTS] = std::array::from_fn(|j| goal[j] + f * off[j]);
            State::new(seq_id, i, joints, [0.4, 0.1, 0.6, 0.0, 90.0, 0.0])
        })
        .collect()
}

fn learnt(config: MemoryConfig, takes: &[Vec<State>]) -> Memory {
    let mut m = Memory::new(config).unwrap();
    for t in takes {
        for s in t {
            m.observe(s).unwrap();
        }
        assert!(m.end_sequence(t[0].seq_id));
    }
    m
}

#[test]
fn a_default_memory_holds_its_first_take_until_it_ends_then_derives_its_settings() {
    for mode in MODES {
        let mut m = Memory::new(MemoryConfig::defaults(mode)).unwrap();
        assert!(m.awaits_scale());
        let t = take(1, 400, 1.0);
        for s in &t {
            assert_eq!(m.observe(s).unwrap(), Observed::Held, "{mode:?}");
        }
        assert!(
            m.is_empty(),
            "{mode:?}: nothing is written before the take ends"
        );
        assert_eq!(m.seen_index(1), Some(399), "{mode:?}: held states are seen");
        // Out of order is refused while held, as it is when conditioned.
        assert!(m.observe(&t[3]).is_err());
        assert!(m.end_sequence(1));
        assert!(!m.awaits_scale());
        let scale = *m.scale().unwrap();
        assert_eq!(scale.seq_id, 1);
        assert_eq!(scale.states, 400);
        assert!((scale.extent[1] - 20.0).abs() < 1e-9, "{:?}", scale.extent);
        assert_eq!(scale.extent[0], 0.0);
        let c = m.config();
        match mode {
            Mode::Arithmetic => {
                let e = scale.euclidean();
                assert_eq!(c.radius, e / scale::ARITHMETIC_RADII_PER_EXTENT);
                assert_eq!(c.min_step, e / scale::ARITHMETIC_STEPS_PER_EXTENT);
            }
            Mode::SumCode => {
                let e = scale.levels_l1(&c.fields);
                assert_eq!(
                    c.min_step,
                    (e / scale::SUM_CODE_STEPS_PER_EXTENT).max(scale::SUM_CODE_MIN_STEP_LEVELS)
                );
                assert_eq!(
                    c.radius,
                    (c.min_step * scale::SUM_CODE_RADIUS_PER_STEP).floor()
                );
            }
            Mode::Binary => {
                let e = scale.levels_l1(&c.fields);
                // Its radius derived, it writes locally, at the finer local step.
                assert!(c.writes_locally());
                assert_eq!(
                    c.min_step,
                    (e / scale::BINARY_LOCAL_STEPS_PER_EXTENT).max(scale::BINARY_MIN_STEP_LEVELS)
                );
                // Sized to the data: the take's own spacing in bits, well below the 10
                // bits fitted to 200° motions (the read takes its members along the
                // joints, not from the ball).
                assert!(
                    (1.0..10.0).contains(&c.radius),
                    "binary radius {}",
                    c.radius
                );
            }
        }
        // The take was learnt: a good part of it kept, far from the two or three states
        // the absolute defaults kept of a 20° motion.
        let kept = m.len();
        assert!(kept >= 15, "{mode:?}: {kept} locations");
        // The second take is conditioned as it arrives.
        let second = take(2, 300, 1.0);
        assert_ne!(m.observe(&second[0]).unwrap(), Observed::Held);
    }
}

#[test]
fn the_derived_settings_scale_with_the_motion() {
    for mode in MODES {
        // The quantised modes' level follows the motion too, so their step and radius in
        // levels stay the same and their step in degrees scales.
        let at = |f: f64| {
            let m = learnt(MemoryConfig::defaults(mode), &[take(1, 1000, f)]);
            let c = m.config();
            (c.radius, c.min_step, m.len(), c.fields[1].resolution)
        };
        let (r1, s1, n1, q1) = at(1.0);
        // Below ×0.5 this 32° take's L1 extent over 1600 levels is finer than the ±185°
        // range holds in 65535 levels, above ×5 coarser than 0.1° (see the test below).
        for f in [0.5, 2.0, 4.0] {
            let (r, s, n, q) = at(f);
            match mode {
                Mode::Arithmetic => {
                    assert!(
                        (s - s1 * f).abs() / (s1 * f) < 1e-9,
                        "×{f}: step {s} vs {s1}"
                    );
                    assert!(
                        (r - r1 * f).abs() / (r1 * f) < 1e-9,
                        "×{f}: radius {r} vs {r1}"
                    );
                    assert_eq!(q, q1, "arithmetic keeps its fields");
                }
                Mode::Binary | Mode::SumCode => {
                    // Up to the rounding of the range to whole levels (370° in thousands).
                    assert!(
                        (q - q1 * f).abs() / (q1 * f) < 1e-3,
                        "{mode:?} ×{f}: {q} vs {q1}"
                    );
                    assert!(
                        (s - s1).abs() / s1 < 1e-2,
                        "{mode:?} ×{f}: {s} levels vs {s1}"
                    );
                    // A radius in bits: the same or a bit apart (a natural-binary code's
                    // bits are not its levels).
                    assert!((r - r1).abs() <= 1.0, "{mode:?} ×{f}: radius {r} vs {r1}");
                }
            }
            // And so the take keeps about as many states at every scale.
            let ratio = n as f64 / n1 as f64;
            assert!(
                (0.75..=1.35).contains(&ratio),
                "{mode:?} ×{f}: {n} locations against {n1} at ×1"
            );
        }
    }
}

/// The derived resolution of binary and sum-code: the take's L1 extent over 1600 levels,
/// each joint's range cut into whole levels — at most 65535, so a motion too small for
/// that in its range gets the finest level the range has, never an invalid one; and never
/// coarser than the configured 0.1°, which a large motion keeps.
#[test]
fn the_derived_resolution_follows_the_take_down_to_the_finest_level_of_the_range() {
    for mode in [Mode::Binary, Mode::SumCode] {
        let provisional = MemoryConfig::defaults(mode);
        assert!(provisional.derive.resolution, "{mode:?}");
        let m = learnt(provisional.clone(), &[take(1, 1000, 1.0)]);
        let l1: f64 = m.scale().unwrap().extent.iter().sum();
        for f in &m.config().fields[..DEFAULT_JOINTS] {
            let levels = f64::from(f.levels());
            assert!(((f.max - f.min) / levels - f.resolution).abs() < 1e-12);
            let want = l1 / scale::RESOLUTION_LEVELS_PER_EXTENT;
            assert!((f.resolution - want).abs() / want < 1e-3, "{mode:?}: {f:?}");
        }
        // The pose fields are not joints: as configured.
        assert_eq!(
            m.config().fields[DEFAULT_JOINTS + 2..],
            provisional.fields[DEFAULT_JOINTS + 2..]
        );
        let tiny = learnt(MemoryConfig::defaults(mode), &[take(1, 1000, 0.05)]);
        for f in &tiny.config().fields[..DEFAULT_JOINTS] {
            assert_eq!(f.levels(), 65535, "{mode:?}: {f:?}");
        }
        // Still a memory that follows its take.
        assert!(tiny.len() >= 15, "{mode:?}: {} locations", tiny.len());
        // ×8: an L1 extent of 256°, 0.16° a level over 1600 levels; 0.1° is kept.
        let large = learnt(MemoryConfig::defaults(mode), &[take(1, 1000, 8.0)]);
        assert_eq!(large.config().fields, provisional.fields, "{mode:?}");
        assert!(
            large.config().derive.resolution,
            "{mode:?}: derived, as 0.1°"
        );
    }
}

/// A joint range given without a resolution ([`FieldRange::derived`], resolution 0) keeps
/// its range and leaves its level to the data: provisionally the levels nearest to 0.1°,
/// then the take's. A URDF arm's limits come this way.
#[test]
fn a_range_given_without_a_resolution_leaves_the_level_to_the_data() {
    use sdm_service::engine::{DEFAULT_FIELDS, FieldRange};
    for mode in [Mode::Binary, Mode::SumCode] {
        let mut fields = DEFAULT_FIELDS;
        for f in &mut fields[..DEFAULT_JOINTS] {
            *f = FieldRange::derived(-120.0, 120.0);
        }
        let config = MemoryConfig::builder(mode).fields(fields).build().unwrap();
        assert!(config.derive.resolution, "{mode:?}");
        assert_eq!(
            config.fields[0].levels(),
            2400,
            "{mode:?}: 0.1° until the take ends"
        );
        let m = learnt(config.clone(), &[take(1, 1000, 1.0)]);
        let f = m.config().fields[1];
        assert_eq!((f.min, f.max), (-120.0, 120.0));
        let l1: f64 = m.scale().unwrap().extent.iter().sum();
        let want = l1 / scale::RESOLUTION_LEVELS_PER_EXTENT;
        assert!((f.resolution - want).abs() / want < 1e-3, "{mode:?}: {f:?}");
        // A setting counted in levels still fixes it, at the provisional 0.1°.
        let fixed = MemoryConfig::builder(mode)
            .radius(3.0)
            .fields(fields)
            .build()
            .unwrap();
        let m = learnt(fixed.clone(), &[take(1, 400, 1.0)]);
        assert_eq!(m.config().fields, fixed.fields);
        assert_eq!(m.config().fields[0].levels(), 2400);
    }
}

/// What fixes a level keeps it: joint fields, a radius, a step or a jump limit given (all
/// in levels or bits), counter storage (its size is a counter per level), arithmetic mode.
#[test]
fn a_setting_counted_in_levels_keeps_the_resolution_as_given() {
    use sdm_service::engine::{DEFAULT_FIELDS, Storage};
    for mode in [Mode::Binary, Mode::SumCode] {
        let fixed = [
            MemoryConfig::builder(mode).radius(3.0).build().unwrap(),
            MemoryConfig::builder(mode).min_step(5.0).build().unwrap(),
            MemoryConfig::builder(mode)
                .max_step(Some(50.0))
                .build()
                .unwrap(),
            MemoryConfig::builder(mode)
                .fields(DEFAULT_FIELDS)
                .build()
                .unwrap(),
            MemoryConfig::builder(mode)
                .storage(Storage::Counters)
                .build()
                .unwrap(),
        ];
        for config in fixed {
            assert!(!config.derive.resolution, "{mode:?}: {config:?}");
            let m = learnt(config.clone(), &[take(1, 400, 1.0)]);
            assert_eq!(m.config().fields, config.fields, "{mode:?}");
        }
        // Left at its defaults, the level follows the take.
        let m = learnt(MemoryConfig::defaults(mode), &[take(1, 400, 1.0)]);
        assert_ne!(
            m.config().fields[1].resolution,
            DEFAULT_FIELDS[1].resolution
        );
    }
    assert!(!MemoryConfig::defaults(Mode::Arithmetic).derive.resolution);
    let all = MemoryConfig::builder(Mode::Arithmetic)
        .derive(Derive::ALL)
        .build()
        .unwrap();
    assert!(!all.derive.resolution, "arithmetic has no level to derive");
}

#[test]
fn explicit_settings_are_kept_and_nothing_is_held() {
    for mode in MODES {
        let config = MemoryConfig::builder(mode)
            .radius(7.0)
            .min_step(3.0)
            .build()
            .unwrap();
        assert_eq!(config.derive, Derive::NONE);
        let mut m = Memory::new(config.clone()).unwrap();
        assert!(!m.awaits_scale());
        let t = take(1, 50, 1.0);
        assert_eq!(m.observe(&t[0]).unwrap(), Observed::First);
        assert_ne!(m.observe(&t[1]).unwrap(), Observed::Held);
        for s in &t[2..] {
            m.observe(s).unwrap();
        }
        m.end_sequence(1);
        assert!(m.scale().is_none());
        assert_eq!(m.config(), &config, "{mode:?}: the settings stay as given");
        // One setting given, the other derived.
        let half = MemoryConfig::builder(mode).radius(7.0).build().unwrap();
        let m = learnt(half, &[take(1, 200, 1.0)]);
        assert_eq!(m.config().radius, 7.0);
        assert!(m.scale().is_some());
    }
}

/// A memory whose radius follows the data writes a transition only at the location at its
/// own address: a second write near the first leaves the first location's datum as it was,
/// so a read over both averages the two continuations. Given a radius, the memory writes as
/// the paper does: the second write overwrites (sum-code) or moves by α (arithmetic) the
/// first location, which lies within its radius.
#[test]
fn a_memory_whose_radius_follows_the_data_writes_at_its_own_address_only() {
    let a = [10.0, 30.0, 80.0, 0.0, 40.0, 0.0];
    let mut b = a;
    b[1] += 0.3;
    let next = |from: &[f64; 6], by: f64, index: u32| {
        let mut j = *from;
        j[1] += by;
        State::new(1, index, j, [0.4, 0.1, 0.6, 0.0, 90.0, 0.0])
    };
    let (d1, d2) = (next(&a, 2.0, 1), next(&a, 4.0, 2));
    for mode in [Mode::Arithmetic, Mode::SumCode] {
        let read_at_a = |mut config: MemoryConfig| {
            // The paper's read (the neighbourhood's mean) shows what each location holds.
            config.read_gain = 0.0;
            let mut m = Memory::new(config).unwrap();
            let first = m.write(&a, &d1).unwrap();
            let second = m.write(&b, &d2).unwrap();
            assert_eq!((first.allocated, second.allocated), (1, 1), "{mode:?}");
            assert_eq!(
                second.active, 1,
                "{mode:?}: the first location lies within the radius"
            );
            assert_eq!(m.neighbourhood_of(&a).unwrap().len(), 2, "{mode:?}");
            m.predict(&a).unwrap().state.unwrap().joints[1]
        };
        let derived = MemoryConfig::defaults(mode);
        assert!(derived.writes_locally());
        let local = read_at_a(derived);
        let given = MemoryConfig::builder(mode).radius(10.0).build().unwrap();
        assert!(!given.writes_locally());
        let paper = read_at_a(given);
        let (x1, x2) = (d1.joints[1], d2.joints[1]);
        let mean = (x1 + x2) / 2.0;
        // Sum-code decodes the mean level to its centre: within half a 0.1° level.
        let tolerance = if mode == Mode::SumCode { 0.05 } else { 0.0 } + 1e-9;
        assert!(
            (local - mean).abs() <= tolerance,
            "{mode:?}: {local} vs {mean}"
        );
        let overwritten = match mode {
            Mode::SumCode => x2,
            _ => (x1 + 0.02 * (x2 - x1) + x2) / 2.0,
        };
        assert!(
            (paper - overwritten).abs() <= tolerance,
            "{mode:?}: {paper} vs {overwritten}"
        );
        assert_ne!(local, paper, "{mode:?}");
    }
}

#[test]
fn the_paper_set_up_derives_nothing() {
    for mode in MODES {
        assert_eq!(MemoryConfig::paper(mode).derive, Derive::NONE);
    }
}

#[test]
fn a_take_that_never_moves_gives_no_scale_and_is_learnt_at_the_provisional_values() {
    let mut m = Memory::new(MemoryConfig::defaults(Mode::Arithmetic)).unwrap();
    let still: Vec<State> = (0..10)
        .map(|i| State::new(1, i, [5.0; DEFAULT_JOINTS], [0.0; 6]))
        .collect();
    for s in &still {
        m.observe(s).unwrap();
    }
    m.end_sequence(1);
    assert!(m.scale().is_none());
    assert!(m.awaits_scale());
    assert_eq!(m.len(), 1);
    let m = learnt(m.config().clone(), &[take(2, 100, 1.0)]);
    assert!(m.scale().is_some());
    assert_eq!(Scale::of(&still), None);
}

#[test]
fn several_open_takes_are_learnt_once_the_first_ends() {
    let mut m = Memory::new(MemoryConfig::defaults(Mode::SumCode)).unwrap();
    let (a, b) = (take(1, 300, 1.0), take(2, 300, 0.9));
    for (x, y) in a.iter().zip(&b).take(150) {
        m.observe(x).unwrap();
        m.observe(y).unwrap();
    }
    for x in &a[150..] {
        m.observe(x).unwrap();
    }
    m.end_sequence(1);
    assert_eq!(m.scale().map(|s| s.seq_id), Some(1));
    // Take 2's first half is conditioned now, its rest as it comes.
    let before = m.len();
    for y in &b[150..] {
        assert_ne!(m.observe(y).unwrap(), Observed::Held);
    }
    m.end_sequence(2);
    assert!(m.len() > before);
}

#[test]
fn a_snapshot_mid_take_and_after_reproduces_the_memory_bit_for_bit() {
    for mode in MODES {
        let takes = [take(1, 500, 1.0), take(2, 400, 0.8), take(3, 450, 1.1)];
        let reference = learnt(MemoryConfig::defaults(mode), &takes);
        // Cut mid-take before the scale, and after it.
        for cut in [250usize, 700] {
            let mut m = Memory::new(MemoryConfig::defaults(mode)).unwrap();
            let mut n = 0;
            for t in &takes {
                for s in t {
                    if n == cut {
                        m = Memory::from_bytes(&m.to_bytes().unwrap()).unwrap();
                    }
                    m.observe(s).unwrap();
                    n += 1;
                }
                m.end_sequence(t[0].seq_id);
            }
            assert!(m == reference, "{mode:?}, snapshot after {cut} states");
            assert_eq!(m.to_bytes().unwrap(), reference.to_bytes().unwrap());
            assert_eq!(
                m.config().radius.to_bits(),
                reference.config().radius.to_bits()
            );
        }
    }
}

#[test]
fn a_log_replay_derives_the_same_settings() {
    for mode in MODES {
        let disk = SimDisk::new();
        let takes = [take(1, 300, 1.0), take(2, 300, 0.7)];
        let mut ops = Vec::new();
        for t in &takes {
            ops.extend(t.iter().map(|s| Record::Observe(*s)));
            ops.push(Record::EndSequence(t[0].seq_id));
        }
        let config = MemoryConfig::defaults(mode);
        let mut d = DurableMemory::create(disk.clone(), durable::dir(), config.clone()).unwrap();
        durable::feed(&mut d, &ops);
        d.sync().unwrap();
        let live = d.memory().to_bytes().unwrap();
        drop(d);
        disk.crash();
        let reopened = DurableMemory::open(disk.clone(), durable::dir()).unwrap();
        assert_eq!(reopened.memory().to_bytes().unwrap(), live, "{mode:?}");
        assert!(reopened.memory().scale().is_some());
        // And one reopened while the first take was still held.
        let disk = SimDisk::new();
        let mut d = DurableMemory::create(disk.clone(), durable::dir(), config.clone()).unwrap();
        durable::feed(&mut d, &ops[..200]);
        d.sync().unwrap();
        drop(d);
        disk.crash();
        let mut d = DurableMemory::open(disk.clone(), durable::dir()).unwrap();
        assert!(d.memory().awaits_scale());
        durable::feed(&mut d, &ops[200..]);
        assert_eq!(
            d.memory().to_bytes().unwrap(),
            live,
            "{mode:?} held across a crash"
        );
    }
}
