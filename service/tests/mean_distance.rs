//! The average-distance diagnostic: computed by default where it is cheap, in arithmetic
//! memories only up to `MEAN_DISTANCE_EXACT_LIMIT` locations, and exactly whenever asked.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_service::engine::{
    MEAN_DISTANCE_EXACT_LIMIT, MeanDistance, Memory, MemoryConfig, Mode, PredictOptions, State,
    joint_distance,
};

const LIMIT: usize = MEAN_DISTANCE_EXACT_LIMIT as usize;

/// The `i`-th address of a grid 2° apart: distinct, never within the radius of another.
fn address(i: usize) -> [f64; 6] {
    let mut a = [0.0; 6];
    let mut k = i;
    for x in &mut a[..4] {
        *x = -150.0 + 2.0 * (k % 150) as f64;
        k /= 150;
    }
    a
}

/// A memory of `mode` whose every write allocates (radius 0.5° or 1 step, capacity above
/// the limit).
fn memory(mode: Mode) -> Memory {
    let radius = if mode == Mode::Arithmetic { 0.5 } else { 1.0 };
    let config = MemoryConfig::builder(mode)
        .radius(radius)
        .capacity(MEAN_DISTANCE_EXACT_LIMIT + 100)
        .build()
        .unwrap();
    Memory::new(config).unwrap()
}

fn fill(memory: &mut Memory, from: usize, to: usize) {
    for i in from..to {
        let a = address(i);
        memory
            .write(&a, &State::new(1, i as u32, a, [0.0; 6]))
            .unwrap();
    }
    assert_eq!(memory.len(), to, "every write allocates");
}

fn mean_with(memory: &mut Memory, q: &[f64; 6], mean_distance: MeanDistance) -> Option<f64> {
    let options = PredictOptions {
        mean_distance,
        fallback: None,
    };
    memory
        .predict_with(q, options)
        .unwrap()
        .diagnostics
        .mean_distance
}

/// The average Euclidean distance from `q` to the first `n` grid addresses, summed here.
fn brute_mean(q: &[f64; 6], n: usize) -> f64 {
    (0..n).map(|i| joint_distance(q, &address(i))).sum::<f64>() / n as f64
}

#[test]
fn arithmetic_computes_the_mean_distance_by_default_up_to_the_limit_and_beyond_only_when_asked() {
    let mut m = memory(Mode::Arithmetic);
    let q = [3.3, -7.1, 20.0, 1.0, 0.5, -0.5];
    fill(&mut m, 0, LIMIT);
    assert!(m.mean_distance_by_default());
    let auto = mean_with(&mut m, &q, MeanDistance::Auto).expect("computed at the limit");
    let always = mean_with(&mut m, &q, MeanDistance::Always).expect("computed when asked");
    assert_eq!(auto, always, "the same computation");
    let want = brute_mean(&q, LIMIT);
    assert!((auto - want).abs() <= 1e-9 * want, "{auto} against {want}");
    assert_eq!(mean_with(&mut m, &q, MeanDistance::Skip), None);

    fill(&mut m, LIMIT, LIMIT + 1);
    assert!(!m.mean_distance_by_default());
    assert_eq!(
        mean_with(&mut m, &q, MeanDistance::Auto),
        None,
        "above the limit"
    );
    assert_eq!(m.predict(&q).unwrap().diagnostics.mean_distance, None);
    assert_eq!(mean_with(&mut m, &q, MeanDistance::Skip), None);
    let asked = mean_with(&mut m, &q, MeanDistance::Always).expect("computed when asked");
    let want = brute_mean(&q, LIMIT + 1);
    assert!(
        (asked - want).abs() <= 1e-9 * want,
        "{asked} against {want}"
    );
    // Asked, it is the exhaustive scan's value, bit for bit.
    m.set_exhaustive(true);
    assert_eq!(mean_with(&mut m, &q, MeanDistance::Always), Some(asked));
}

#[test]
fn binary_and_sum_code_compute_the_mean_distance_by_default_above_the_limit() {
    for mode in [Mode::Binary, Mode::SumCode] {
        let mut m = memory(mode);
        fill(&mut m, 0, LIMIT + 1);
        assert!(m.mean_distance_by_default(), "{mode:?}");
        let q = address(17).map(|x| x + 0.3);
        let auto = mean_with(&mut m, &q, MeanDistance::Auto);
        assert!(auto.is_some(), "{mode:?}");
        assert_eq!(
            auto,
            mean_with(&mut m, &q, MeanDistance::Always),
            "{mode:?}"
        );
        m.set_exhaustive(true);
        assert_eq!(
            auto,
            mean_with(&mut m, &q, MeanDistance::Always),
            "{mode:?}"
        );
        assert_eq!(mean_with(&mut m, &q, MeanDistance::Skip), None, "{mode:?}");
    }
}
