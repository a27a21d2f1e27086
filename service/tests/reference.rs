//! The level-based fast paths of the binary and sum-code modes give exactly the answers of a
//! literal bit-vector implementation (DESIGN §2, "Sum-code shortcut").

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use sdm_service::engine::reference::{ReferenceMemory, ReferencePrediction};
use sdm_service::engine::{Fallback, Memory, MemoryConfig, Mode, Prediction, Read, State, Storage};

#[derive(Debug, Clone)]
struct Case {
    config: MemoryConfig,
    writes: Vec<([f64; 6], State)>,
    queries: Vec<[f64; 6]>,
}

/// Joint values clustered around a centre so that neighbourhoods overlap.
fn joints_near(centre: [f64; 6], spread: f64) -> impl Strategy<Value = [f64; 6]> {
    proptest::array::uniform6(-1.0f64..1.0)
        .prop_map(move |u| std::array::from_fn(|k| centre[k] + spread * u[k]))
}

fn state() -> impl Strategy<Value = State> {
    (
        0u32..3,
        0u32..1000,
        proptest::array::uniform6(-185.0f64..=185.0),
        (-1.5f64..=1.5, -1.5f64..=1.5, -1.0f64..=2.0),
        proptest::array::uniform3(-180.0f64..=180.0),
    )
        .prop_map(|(seq, i, joints, (x, y, z), rpy)| {
            State::new(seq, i, joints, [x, y, z, rpy[0], rpy[1], rpy[2]])
        })
}

fn case() -> impl Strategy<Value = Case> {
    let mode = prop_oneof![Just(Mode::Binary), Just(Mode::SumCode)];
    (
        mode,
        any::<bool>(),
        any::<bool>(),
        1u32..4,
        3u32..40,
        any::<u64>(),
        any::<bool>(),
    )
        .prop_flat_map(
            |(mode, counters, majority, min_active, capacity, seed, far_fallback)| {
                let radius = match mode {
                    Mode::Binary => (0.0f64..30.0).boxed(),
                    _ => (0.0f64..3000.0).boxed(),
                };
                let spread = if far_fallback { 40.0 } else { 8.0 };
                let centre = [10.0, -20.0, 30.0, 0.0, 45.0, -90.0];
                (
                    radius,
                    proptest::collection::vec((joints_near(centre, spread), state()), 1..40),
                    proptest::collection::vec(joints_near(centre, spread), 1..12),
                )
                    .prop_map(move |(radius, writes, queries)| {
                        let read = if mode == Mode::Binary || majority {
                            Read::Majority
                        } else {
                            Read::Mean
                        };
                        let storage = if counters {
                            Storage::Counters
                        } else {
                            Storage::SingleBit
                        };
                        let config = MemoryConfig::paper_builder(mode)
                            .radius(radius.floor())
                            .read(read)
                            .storage(storage)
                            .min_active(min_active)
                            .capacity(capacity)
                            .seed(seed)
                            .build()
                            .unwrap();
                        Case {
                            config,
                            writes,
                            queries,
                        }
                    })
            },
        )
}

fn assert_same(fast: &Prediction, fast_nb: &[(u32, f64)], slow: &ReferencePrediction) {
    let slow_nb: Vec<(u32, f64)> = slow
        .neighbourhood
        .iter()
        .map(|&(i, d)| (i, f64::from(d)))
        .collect();
    let fast_nb: &[(u32, f64)] = if fast.fell_back { &[] } else { fast_nb };
    assert_eq!(fast_nb, slow_nb.as_slice(), "neighbourhood");
    assert_eq!(
        fast.diagnostics.neighbours as usize,
        slow.neighbourhood.len()
    );
    assert_eq!(
        fast.diagnostics.nearest,
        slow.nearest.map(f64::from),
        "nearest"
    );
    assert_eq!(
        fast.diagnostics.second_nearest,
        slow.second_nearest.map(f64::from),
        "second"
    );
    assert_eq!(
        fast.diagnostics.mean_distance, slow.mean_distance,
        "mean distance"
    );
    assert_eq!(fast.fell_back, slow.fell_back);
    assert_eq!(fast.state, slow.state, "prediction");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn bitwise_fast_paths_equal_the_literal_bit_vectors(case in case()) {
        let mut memory = Memory::new(case.config.clone()).unwrap();
        for (address, datum) in &case.writes {
            memory.write(address, datum).unwrap();
        }
        let reference = ReferenceMemory::from_memory(&memory).unwrap();
        for q in &case.queries {
            for fallback in [Fallback::None, Fallback::Nearest] {
                let options = sdm_service::engine::PredictOptions { mean_distance: sdm_service::engine::MeanDistance::Always, fallback: Some(fallback) };
                let fast = memory.predict_with(q, options).unwrap();
                let nb = memory.neighbourhood_of(q).unwrap();
                let slow = reference.predict(&sdm_service::engine::slots(*q), fallback).unwrap();
                assert_same(&fast, &nb, &slow);
            }
        }
    }

    #[test]
    fn bitwise_datum_updates_equal_the_literal_bit_vectors(case in case()) {
        // Revisit three addresses with min_active 1, so that most writes allocate nothing and
        // update existing locations only — the path under test.
        let mut config = case.config.clone();
        config.min_active = 1;
        let mut memory = Memory::new(config).unwrap();
        let addresses: Vec<[f64; 6]> = case.writes.iter().take(3).map(|w| w.0).collect();
        let mut compared = 0;
        for (k, (_, datum)) in case.writes.iter().enumerate() {
            let address = addresses[k % addresses.len()];
            let mut reference = ReferenceMemory::from_memory(&memory).unwrap();
            let outcome = memory.write(&address, datum).unwrap();
            if outcome.allocated == 0 && outcome.reallocated == 0 {
                let written = reference.write_existing(&sdm_service::engine::slots(address), datum).unwrap();
                prop_assert_eq!(written, outcome.active);
                prop_assert!(reference.same_contents(&ReferenceMemory::from_memory(&memory).unwrap()));
                compared += 1;
            }
        }
        prop_assert!(compared + addresses.len() >= case.writes.len(), "only {} of {} writes compared", compared, case.writes.len());
    }
}

#[test]
fn the_default_sum_code_address_is_22200_bits() {
    let memory = Memory::new(MemoryConfig::defaults(Mode::SumCode)).unwrap();
    let reference = ReferenceMemory::from_memory(&memory).unwrap();
    let code = reference.address_code(&[0.0; 8]).unwrap();
    assert_eq!(code.len(), 22_200);
    // 0° is level 1850 of 3700 in every joint: 1850 ones per field.
    assert_eq!(code.count_ones(), 6 * 1850);
}
