//! Bad input is refused with its own error and leaves the memory byte for byte unchanged;
//! nonsense configurations are refused; majority ties are deterministic.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use sdm_service::engine::{
    ConfigError, FieldRange, Memory, MemoryConfig, Mode, PredictError, Read, State, Storage,
    ValueError, WriteError,
};

const POSE: [f64; 6] = [0.1, 0.2, 0.3, 0.0, 0.0, 0.0];

fn trained(mode: Mode) -> Memory {
    let read = if mode == Mode::Binary {
        Read::Majority
    } else {
        Read::Mean
    };
    let mut m = Memory::new(MemoryConfig::builder(mode).read(read).build().unwrap()).unwrap();
    common::learn(&mut m, &common::trajectory(4, 30));
    m
}

#[test]
fn every_bad_input_class_gets_its_own_error_and_changes_nothing() {
    for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
        let mut m = trained(mode);
        let before = m.to_bytes().unwrap();
        let ok = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut nan = ok;
        nan[2] = f64::NAN;
        let mut inf = ok;
        inf[5] = f64::INFINITY;
        let mut far = ok;
        far[0] = 185.5;

        assert!(matches!(
            m.predict(&ok[..5]),
            Err(PredictError::WrongDimension {
                expected: 6,
                got: 5
            })
        ));
        assert!(matches!(
            m.predict(&nan),
            Err(PredictError::Value(ValueError::NotFinite {
                field: "j3",
                ..
            }))
        ));
        assert!(matches!(
            m.predict(&inf),
            Err(PredictError::Value(ValueError::NotFinite {
                field: "j6",
                ..
            }))
        ));
        assert!(matches!(
            m.predict(&far),
            Err(PredictError::Value(ValueError::OutOfRange {
                field: "j1",
                value: 185.5,
                ..
            }))
        ));

        let good = State::new(9, 0, ok, POSE);
        let seven = [0.0; 7];
        assert!(matches!(
            m.write(&seven, &good),
            Err(WriteError::WrongDimension {
                expected: 6,
                got: 7
            })
        ));
        assert!(matches!(
            m.write(&nan, &good),
            Err(WriteError::Value(ValueError::NotFinite { .. }))
        ));
        assert!(matches!(
            m.write(&ok, &State::new(9, 0, far, POSE)),
            Err(WriteError::Value(ValueError::OutOfRange { .. }))
        ));
        let mut bad_pose = POSE;
        bad_pose[2] = 2.5; // z above its 2 m range
        assert!(matches!(
            m.observe(&State::new(9, 0, ok, bad_pose)),
            Err(WriteError::Value(ValueError::OutOfRange { field: "z", .. }))
        ));
        bad_pose[2] = f64::NEG_INFINITY;
        assert!(matches!(
            m.observe(&State::new(9, 0, ok, bad_pose)),
            Err(WriteError::Value(ValueError::NotFinite { field: "z", .. }))
        ));
        // The demonstration's sequence 4 ended at index 29: going back is refused.
        assert_eq!(
            m.observe(&State::new(4, 29, ok, POSE)),
            Err(WriteError::NotIncreasing {
                seq_id: 4,
                last: 29,
                got: 29
            })
        );
        assert_eq!(
            m.to_bytes().unwrap(),
            before,
            "{mode:?}: a refused input changed the memory"
        );
    }
}

#[test]
fn nonsense_configurations_are_refused() {
    let b = || MemoryConfig::builder(Mode::SumCode);
    assert_eq!(b().capacity(0).build(), Err(ConfigError::ZeroCapacity));
    assert_eq!(b().min_active(0).build(), Err(ConfigError::ZeroMinActive));
    assert_eq!(b().radius(-1.0).build(), Err(ConfigError::Radius(-1.0)));
    assert!(matches!(
        b().radius(f64::NAN).build(),
        Err(ConfigError::Radius(_))
    ));
    assert!(matches!(
        b().radius(f64::INFINITY).build(),
        Err(ConfigError::Radius(_))
    ));
    assert_eq!(
        b().learning_rate(1.5).build(),
        Err(ConfigError::LearningRate(1.5))
    );
    assert_eq!(
        b().novelty(Some(-0.5)).build(),
        Err(ConfigError::Novelty(-0.5))
    );
    assert!(
        b().novelty(None).build().is_ok(),
        "pure Ratitch & Precup allocation is allowed"
    );
    assert_eq!(
        MemoryConfig::builder(Mode::Binary).read(Read::Mean).build(),
        Err(ConfigError::BinaryMeanRead)
    );
    let field = |r| b().joint_range(r).build();
    assert!(matches!(
        field(FieldRange::new(10.0, 10.0, 0.1)),
        Err(ConfigError::Field { field: "j1", .. })
    ));
    assert!(matches!(
        field(FieldRange::new(10.0, -10.0, 0.1)),
        Err(ConfigError::Field { .. })
    ));
    // Resolution 0 gives the range only (the level follows the data, 0.1° until then); a
    // negative one, or 0 on an empty range, is refused.
    assert_eq!(
        field(FieldRange::new(-10.0, 10.0, 0.0)).map(|c| c.fields[0].levels()),
        Ok(200)
    );
    assert!(matches!(
        field(FieldRange::new(-10.0, 10.0, -0.1)),
        Err(ConfigError::Field { .. })
    ));
    assert!(matches!(
        field(FieldRange::new(10.0, 10.0, 0.0)),
        Err(ConfigError::Field { .. })
    ));
    assert!(
        matches!(
            field(FieldRange::new(-10.0, 10.0, 0.3)),
            Err(ConfigError::Field { .. })
        ),
        "20 / 0.3 is no whole number"
    );
    assert!(matches!(
        field(FieldRange::new(-10.0, f64::NAN, 0.1)),
        Err(ConfigError::Field { .. })
    ));
    assert!(
        matches!(
            field(FieldRange::new(0.0, 1e6, 1.0)),
            Err(ConfigError::Field { .. })
        ),
        "too many levels"
    );
    let wide = FieldRange::new(0.0, 60000.0, 1.0); // 16 bits × 6 = 96 ≤ 128 is fine
    assert!(
        MemoryConfig::builder(Mode::Binary)
            .read(Read::Majority)
            .joint_range(wide)
            .build()
            .is_ok()
    );
    assert!(
        Memory::new(MemoryConfig {
            capacity: 0,
            ..MemoryConfig::defaults(Mode::Arithmetic)
        })
        .is_err()
    );
}

/// Level `q` of the default joint range, at the centre of its bin.
fn at(q: u32) -> f64 {
    -185.0 + (f64::from(q) + 0.5) * 0.1
}

/// Two locations whose data differ in one field, both within the radius of a third point.
fn tie(mode: Mode, storage: Storage, j2_levels: (u32, u32)) -> Option<State> {
    // κ 0: the read combines every member (a read with a gain takes one per sequence).
    let cfg = MemoryConfig::builder(mode)
        .radius(1.0)
        .read_gain(0.0)
        .read(Read::Majority)
        .storage(storage)
        .build()
        .unwrap();
    let mut m = Memory::new(cfg).unwrap();
    // Binary: levels 0 and 3 of j1 are 2 bits apart (00 vs 11); level 1 is 1 bit from each.
    // Sum-code: levels 0 and 2 are 2 apart; level 1 is 1 from each.
    let far = if mode == Mode::Binary { 3 } else { 2 };
    let a = [at(0), at(100), at(100), at(100), at(100), at(100)];
    let mut b = a;
    b[0] = at(far);
    let datum = |j2| State::new(1, 1, [at(50), at(j2), at(50), at(50), at(50), at(50)], POSE);
    m.write(&a, &datum(j2_levels.0)).unwrap();
    m.write(&b, &datum(j2_levels.1)).unwrap();
    assert_eq!(m.len(), 2);
    let mut q = a;
    q[0] = at(1);
    let p = m.predict(&q).unwrap();
    assert_eq!(p.diagnostics.neighbours, 2);
    p.state
}

#[test]
fn majority_ties_read_zero() {
    // Binary: j2 levels 4 (100) and 6 (110) tie on bit 1 → 0, agree on bit 2 → level 4.
    let s = tie(Mode::Binary, Storage::SingleBit, (4, 6)).unwrap();
    assert!((s.joints[1] - at(4)).abs() < 1e-9, "{}", s.joints[1]);
    // With counters the tie is a zero sum: the same answer.
    let s = tie(Mode::Binary, Storage::Counters, (4, 6)).unwrap();
    assert!((s.joints[1] - at(4)).abs() < 1e-9, "{}", s.joints[1]);
    // Sum-code: thermometer levels 4 and 6 tie on bits 4 and 5 → 0 → level 4.
    let s = tie(Mode::SumCode, Storage::SingleBit, (4, 6)).unwrap();
    assert!((s.joints[1] - at(4)).abs() < 1e-9, "{}", s.joints[1]);
    let s = tie(Mode::SumCode, Storage::Counters, (4, 6)).unwrap();
    assert!((s.joints[1] - at(4)).abs() < 1e-9, "{}", s.joints[1]);
}

#[test]
fn an_empty_neighbourhood_is_reported_not_an_error() {
    let cfg = MemoryConfig::builder(Mode::Arithmetic)
        .radius(1.0)
        .min_step(sdm_service::engine::DEFAULT_MIN_STEP_ARITHMETIC)
        .fallback(sdm_service::engine::Fallback::None)
        .build()
        .unwrap();
    let mut m = Memory::new(cfg).unwrap();
    let empty = m.predict(&[0.0; 6]).unwrap();
    assert_eq!(
        (
            empty.state,
            empty.diagnostics.nearest,
            empty.diagnostics.locations
        ),
        (None, None, 0)
    );
    common::learn(&mut m, &common::trajectory(1, 20));
    let p = m.predict(&[100.0, 100.0, 100.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(p.state, None);
    assert_eq!(p.diagnostics.neighbours, 0);
    assert!(p.diagnostics.nearest.is_some_and(|d| d > 1.0));
    // Asked for it, the nearest location answers.
    let options = sdm_service::engine::PredictOptions {
        fallback: Some(sdm_service::engine::Fallback::Nearest),
        ..Default::default()
    };
    let p = m
        .predict_with(&[100.0, 100.0, 100.0, 0.0, 0.0, 0.0], options)
        .unwrap();
    assert!(p.fell_back && p.state.is_some());
}
