//! Kanerva's classical memory against his capacity theory, and its input checks.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sdm_service::engine::theory::{activation_probability, bit_error_rate, normal_cdf};
use sdm_service::engine::{BitsError, KanervaConfig, KanervaConfigError, KanervaMemory};

fn random_bits(rng: &mut ChaCha8Rng, words: usize) -> Vec<u64> {
    (0..words).map(|_| rng.random()).collect()
}

#[test]
fn theory_helpers_match_known_values() {
    assert!((normal_cdf(0.0) - 0.5).abs() < 1e-7);
    assert!((normal_cdf(-1.96) - 0.025).abs() < 1e-4);
    assert!((activation_probability(256, 256) - 1.0).abs() < 1e-12);
    assert!((activation_probability(4, 1) - 5.0 / 16.0).abs() < 1e-12);
    // P(Binomial(256, 1/2) <= 109) is about 1.1 %.
    let p = activation_probability(256, 109);
    assert!((0.008..0.014).contains(&p), "p = {p}");
}

/// N = 10000 random locations over 256 bits, radius 109, counters; T random (address,
/// independent random datum) pairs; read back at the write addresses.
#[test]
fn read_error_follows_kanervas_capacity_theory() {
    let (n_locations, bits, radius) = (10_000u32, 256u32, 109u32);
    let mut memory = KanervaMemory::new(KanervaConfig {
        locations: n_locations,
        address_bits: bits,
        data_bits: bits,
        radius,
        seed: 2026,
    })
    .unwrap();
    let p = activation_probability(bits, radius);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let mut pairs: Vec<(Vec<u64>, Vec<u64>)> = Vec::new();
    let mut measured = Vec::new();
    for target in [500usize, 1000, 2000] {
        while pairs.len() < target {
            let pair = (random_bits(&mut rng, 4), random_bits(&mut rng, 4));
            memory.write(&pair.0, &pair.1).unwrap();
            pairs.push(pair);
        }
        let wrong: u32 = pairs
            .iter()
            .map(|(a, d)| {
                let read = memory.read(a).unwrap();
                read.data
                    .iter()
                    .zip(d)
                    .map(|(x, y)| (x ^ y).count_ones())
                    .sum::<u32>()
            })
            .sum();
        let rate = f64::from(wrong) / (target as f64 * f64::from(bits));
        let theory = bit_error_rate(p, f64::from(n_locations), target as f64);
        let ratio = rate / theory;
        eprintln!("T = {target}: measured {rate:.5}, theory {theory:.5}, ratio {ratio:.3}");
        assert!(
            (1.0 / 1.5..=1.5).contains(&ratio),
            "T = {target}: measured {rate}, theory {theory}"
        );
        measured.push(rate);
    }
    assert!(
        measured.windows(2).all(|w| w[0] < w[1]),
        "the error grows with T: {measured:?}"
    );
}

#[test]
fn bad_bit_vectors_are_refused_and_change_nothing() {
    let config = KanervaConfig {
        locations: 100,
        address_bits: 100,
        data_bits: 70,
        radius: 40,
        seed: 1,
    };
    let mut memory = KanervaMemory::new(config).unwrap();
    memory.write(&[1, 2], &[3, 4]).unwrap();
    let before = memory.clone();
    assert_eq!(
        memory.write(&[1], &[3, 4]),
        Err(BitsError::WrongLength {
            expected: 2,
            got: 1
        })
    );
    assert_eq!(
        memory.write(&[1, 1 << 40], &[3, 4]),
        Err(BitsError::StrayBits { bits: 100 })
    );
    assert_eq!(
        memory.write(&[1, 2], &[3, 1 << 6]),
        Err(BitsError::StrayBits { bits: 70 })
    );
    assert_eq!(
        memory.read(&[1, 2, 3]).map(|r| r.activated),
        Err(BitsError::WrongLength {
            expected: 2,
            got: 3
        })
    );
    assert_eq!(memory, before);
}

#[test]
fn nonsense_classical_configurations_are_refused() {
    let ok = KanervaConfig {
        locations: 10,
        address_bits: 64,
        data_bits: 64,
        radius: 20,
        seed: 0,
    };
    assert_eq!(
        KanervaMemory::new(KanervaConfig { locations: 0, ..ok }).err(),
        Some(KanervaConfigError::NoLocations)
    );
    assert_eq!(
        KanervaMemory::new(KanervaConfig {
            address_bits: 0,
            ..ok
        })
        .err(),
        Some(KanervaConfigError::NoBits)
    );
    assert_eq!(
        KanervaMemory::new(KanervaConfig { data_bits: 0, ..ok }).err(),
        Some(KanervaConfigError::NoBits)
    );
    assert_eq!(
        KanervaMemory::new(KanervaConfig { radius: 65, ..ok }).err(),
        Some(KanervaConfigError::Radius {
            radius: 65,
            bits: 64
        })
    );
}

#[test]
fn a_two_thread_scan_reads_exactly_what_one_thread_reads() {
    let config = KanervaConfig {
        locations: 5003,
        address_bits: 256,
        data_bits: 200,
        radius: 112,
        seed: 4,
    };
    let mut one = KanervaMemory::new(config).unwrap();
    let mut two = KanervaMemory::new(config).unwrap();
    two.set_scan_threads(2).unwrap();
    assert!(one.set_scan_threads(3).is_err() && one.set_scan_threads(0).is_err());
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for k in 0..400 {
        let a = random_bits(&mut rng, 4);
        let d: Vec<u64> = (0..4).map(|_| rng.random::<u64>()).collect();
        let d = [d[0], d[1], d[2], d[3] & ((1 << 8) - 1)];
        if k % 2 == 0 {
            assert_eq!(one.write(&a, &d), two.write(&a, &d), "write {k}");
        } else {
            assert_eq!(one.read(&a), two.read(&a), "read {k}");
        }
        if k % 97 == 0 {
            // Let the helper fall asleep now and then: a sleeping helper must not change answers.
            std::thread::sleep(std::time::Duration::from_millis(3));
        }
    }
    assert_eq!(one, two);
}

#[test]
fn a_stored_classical_memory_round_trips_and_a_damaged_one_is_refused() {
    let config = KanervaConfig {
        locations: 300,
        address_bits: 100,
        data_bits: 70,
        radius: 40,
        seed: 2,
    };
    let mut m = KanervaMemory::new(config).unwrap();
    m.write(&[5, 6], &[7, 8]).unwrap();
    let bytes = bincode::serde::encode_to_vec(&m, bincode::config::standard()).unwrap();
    let (mut back, _): (KanervaMemory, usize) =
        bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
    assert_eq!(back, m);
    // The scan's derived layout is rebuilt on loading: reads agree, and find locations.
    let mut found = 0;
    for l in 0..300 {
        let a = m.address(l).unwrap();
        let read = m.read(&a).unwrap();
        assert_eq!(back.read(&a).unwrap(), read, "location {l}");
        found += read.activated;
    }
    assert!(
        found >= 300,
        "each address activates at least its own location"
    );
    // The same bytes with a shorter counter array: refused, not a memory that panics later.
    let other = KanervaConfig {
        locations: 299,
        ..config
    };
    let small = KanervaMemory::new(other).unwrap();
    let good = bincode::serde::encode_to_vec(&small, bincode::config::standard()).unwrap();
    // Splice: the configuration of 300 locations with the arrays of 299.
    let mut spliced = bincode::serde::encode_to_vec(config, bincode::config::standard()).unwrap();
    let header = bincode::serde::encode_to_vec(other, bincode::config::standard())
        .unwrap()
        .len();
    spliced.extend_from_slice(&good[header..]);
    let r: Result<(KanervaMemory, usize), _> =
        bincode::serde::decode_from_slice(&spliced, bincode::config::standard());
    assert!(r.is_err(), "mismatched lengths are refused");
}
