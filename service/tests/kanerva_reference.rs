//! Kanerva's memory against a literal transcription of the textbook definition: for every
//! hard location the Hamming distance is counted bit by bit, a location within the radius is
//! active, a write adds ±1 to each counter of every active location (saturating at the `i8`
//! bounds, as documented), and a read sets a bit where the active counters sum to more than
//! zero. Every read path — `read`, `read_into`, one or two scan threads, whichever scan this
//! CPU runs (bit-sliced with AVX-512, word by word otherwise) — must give exactly the
//! reference's bits and activation counts.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use proptest::prelude::*;
use sdm_service::engine::{BitsError, KanervaConfig, KanervaMemory};

/// The textbook memory, as slow and plain as it can be written.
struct Reference {
    addresses: Vec<Vec<bool>>,
    counters: Vec<Vec<i32>>,
    radius: u32,
}

fn bit(v: &[u64], k: usize) -> bool {
    v[k / 64] >> (k % 64) & 1 == 1
}

impl Reference {
    fn of(memory: &KanervaMemory) -> Self {
        let c = *memory.config();
        let addresses = (0..c.locations)
            .map(|l| {
                let a = memory.address(l).unwrap();
                (0..c.address_bits as usize).map(|k| bit(&a, k)).collect()
            })
            .collect();
        Self {
            addresses,
            counters: vec![vec![0; c.data_bits as usize]; c.locations as usize],
            radius: c.radius,
        }
    }

    fn active(&self, address: &[u64]) -> Vec<usize> {
        (0..self.addresses.len())
            .filter(|&l| {
                let d = self.addresses[l]
                    .iter()
                    .enumerate()
                    .filter(|&(k, &b)| b != bit(address, k))
                    .count();
                d as u32 <= self.radius
            })
            .collect()
    }

    fn write(&mut self, address: &[u64], data: &[u64]) -> u32 {
        let active = self.active(address);
        for &l in &active {
            for (k, c) in self.counters[l].iter_mut().enumerate() {
                *c = (*c + if bit(data, k) { 1 } else { -1 }).clamp(-128, 127);
            }
        }
        active.len() as u32
    }

    fn read(&self, address: &[u64], data_bits: usize) -> (Vec<u64>, u32) {
        let active = self.active(address);
        let mut data = vec![0u64; data_bits.div_ceil(64)];
        for k in 0..data_bits {
            let sum: i32 = active.iter().map(|&l| self.counters[l][k]).sum();
            if sum > 0 {
                data[k / 64] |= 1 << (k % 64);
            }
        }
        (data, active.len() as u32)
    }
}

/// A bit vector of `bits` bits: hard location `near`'s address with each bit flipped when a
/// draw says so (so that reads and writes activate locations at any radius).
fn near(memory: &KanervaMemory, near: u32, flips: &[u64], bits: u32) -> Vec<u64> {
    let base = memory.address(near % memory.config().locations).unwrap();
    base.iter()
        .zip(flips.iter().cycle())
        .enumerate()
        .map(|(w, (&a, &f))| {
            let tail = if (w as u32 + 1) * 64 > bits && !bits.is_multiple_of(64) {
                (1u64 << (bits % 64)) - 1
            } else {
                u64::MAX
            };
            (a ^ f) & tail
        })
        .collect()
}

fn data_bits(seed: u64, bits: u32) -> Vec<u64> {
    let mut x = seed | 1;
    (0..bits.div_ceil(64))
        .map(|w| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if (w + 1) * 64 > bits && !bits.is_multiple_of(64) {
                x & ((1u64 << (bits % 64)) - 1)
            } else {
                x
            }
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn every_read_path_equals_the_textbook_definition(
        locations in prop_oneof![1u32..300, 1024u32..1100],
        address_bits in 1u32..300,
        data_bits_n in 1u32..140,
        radius_frac in 0.0f64..0.6,
        seed in any::<u64>(),
        ops in proptest::collection::vec((any::<bool>(), any::<u32>(), proptest::collection::vec(any::<u64>(), 1..4), any::<u64>()), 1..40),
        two_threads in any::<bool>(),
    ) {
        let radius = (f64::from(address_bits) * radius_frac) as u32;
        let config = KanervaConfig { locations, address_bits, data_bits: data_bits_n, radius, seed };
        let mut memory = KanervaMemory::new(config).unwrap();
        if two_threads {
            memory.set_scan_threads(2).unwrap();
        }
        let mut reference = Reference::of(&memory);
        for (k, (is_write, at, flips, d)) in ops.iter().enumerate() {
            // Sparse flips (three draws ANDed) keep the address near the location.
            let sparse: Vec<u64> = flips.iter().map(|f| f & f.rotate_left(17) & f.rotate_left(41)).collect();
            let address = near(&memory, *at, &sparse, address_bits);
            if *is_write {
                let data = data_bits(*d, data_bits_n);
                prop_assert_eq!(memory.write(&address, &data).unwrap(), reference.write(&address, &data), "write {}", k);
                continue;
            }
            let want = reference.read(&address, data_bits_n as usize);
            let got = memory.read(&address).unwrap();
            prop_assert_eq!((&got.data, got.activated), (&want.0, want.1), "read {}", k);
            let mut into = vec![u64::MAX; want.0.len()];
            prop_assert_eq!(memory.read_into(&address, &mut into).unwrap(), want.1);
            prop_assert_eq!(&into, &want.0);
        }
    }
}

#[test]
fn bad_read_buffers_and_locations_are_refused() {
    let config = KanervaConfig {
        locations: 100,
        address_bits: 100,
        data_bits: 70,
        radius: 40,
        seed: 1,
    };
    let mut memory = KanervaMemory::new(config).unwrap();
    assert_eq!(
        memory.read_into(&[1, 2], &mut [0u64; 3]),
        Err(BitsError::WrongLength {
            expected: 2,
            got: 3
        })
    );
    assert_eq!(memory.address(100), None);
    assert_eq!(memory.address(99).map(|a| a.len()), Some(2));
}
