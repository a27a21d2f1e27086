//! Kanerva's classical SDM: a fixed set of uniformly random hard locations over raw n-bit
//! addresses, with a counter per data bit — the textbook workload (Kanerva 1988), independent
//! of the arm state.

use std::sync::Arc;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::popcount;

mod sliced;

/// Size and radius of a classical memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KanervaConfig {
    /// Number of hard locations N.
    pub locations: u32,
    /// Address width n in bits.
    pub address_bits: u32,
    /// Datum width in bits.
    pub data_bits: u32,
    /// Activation radius in bits (Hamming distance ≤ radius activates a location).
    pub radius: u32,
    /// Seed of the ChaCha8 generator that draws the hard-location addresses.
    pub seed: u64,
}

/// A classical configuration that makes no sense.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KanervaConfigError {
    /// N = 0.
    #[error("a memory needs at least one hard location")]
    NoLocations,
    /// n = 0 or datum width 0.
    #[error("addresses and data need at least one bit")]
    NoBits,
    /// Scans run on 1 or 2 threads.
    #[error("a scan runs on 1 or 2 threads, not {0}")]
    Threads(usize),
    /// The radius exceeds the address width, so every location would always be active.
    #[error("a radius of {radius} bits exceeds the {bits}-bit address")]
    Radius {
        /// Radius given.
        radius: u32,
        /// Address width.
        bits: u32,
    },
}

/// A bit vector passed to a classical memory is unusable. Nothing was changed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BitsError {
    /// The slice does not have `ceil(bits / 64)` words.
    #[error("expected {expected} 64-bit words, got {got}")]
    WrongLength {
        /// Words expected.
        expected: usize,
        /// Words given.
        got: usize,
    },
    /// Bits beyond the vector's width are set.
    #[error("bits beyond the {bits}-bit width are set")]
    StrayBits {
        /// The vector's width.
        bits: u32,
    },
}

/// Kanerva's memory: N random n-bit hard locations, `i8` saturating counters per data bit.
///
/// Bit vectors are packed little-endian into `u64` words: bit k is `words[k / 64] >> (k % 64)`.
///
/// ```
/// use sdm_service::engine::{KanervaConfig, KanervaMemory};
///
/// let mut m = KanervaMemory::new(KanervaConfig {
///     locations: 2000, address_bits: 128, data_bits: 64, radius: 54, seed: 7,
/// })?;
/// let address = [0x0123_4567_89ab_cdef_u64, 0xfedc_ba98_7654_3210];
/// m.write(&address, &[42])?;
/// assert_eq!(m.read(&address)?.data, vec![42]);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Serialize, Deserialize)]
#[serde(try_from = "Stored", into = "Stored")]
pub struct KanervaMemory {
    config: KanervaConfig,
    address_words: usize,
    data_words: usize,
    /// Packed addresses in blocks of eight locations: word `w` of location `l` at
    /// `(l / 8) · 8 · words + 8 · w + l % 8`, so that a scan compares one word of eight
    /// locations per vector instruction while reading memory strictly in order. The last
    /// block is padded with zero words (never reported: only real locations are). Shared
    /// with the helper thread of a two-thread scan; never changed after creation.
    addresses: Arc<[u64]>,
    /// `locations × data_bits` counters.
    counters: Vec<i8>,
    /// Scan with one helper thread (see [`KanervaMemory::set_scan_threads`]).
    scan_threads: usize,
    helper: Option<Arc<parallel::Helper>>,
    active: Vec<u32>,
    sums: Vec<i32>,
    /// The addresses again, bit-sliced, for the scans (see `sliced`: they load at most half
    /// of the addresses' bytes per scan). Derived from `addresses`, never stored; `None`
    /// only inside `empty`.
    sliced: Option<Arc<sliced::Sliced>>,
    /// Scratch of the bit-sliced scan: the cue positions it counts.
    positions: Vec<u32>,
}

impl Clone for KanervaMemory {
    /// A copy with its own scan thread (started on its first two-thread scan): a helper
    /// serves one memory only.
    fn clone(&self) -> Self {
        Self {
            config: self.config,
            address_words: self.address_words,
            data_words: self.data_words,
            addresses: Arc::clone(&self.addresses),
            counters: self.counters.clone(),
            scan_threads: self.scan_threads,
            helper: None,
            active: Vec::new(),
            sums: Vec::new(),
            sliced: self.sliced.clone(),
            positions: Vec::new(),
        }
    }
}

impl PartialEq for KanervaMemory {
    /// Equal contents: configuration, addresses and counters (not the scan threads).
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config
            && self.addresses == other.addresses
            && self.counters == other.counters
    }
}

/// What a [`KanervaMemory`] serialises to; checked when read back.
#[derive(Serialize, Deserialize)]
struct Stored {
    config: KanervaConfig,
    addresses: Vec<u64>,
    counters: Vec<i8>,
}

impl From<KanervaMemory> for Stored {
    fn from(m: KanervaMemory) -> Self {
        Self {
            config: m.config,
            addresses: m.addresses.to_vec(),
            counters: m.counters,
        }
    }
}

/// A serialised classical memory that does not fit together.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StoredKanervaError {
    /// The configuration is invalid.
    #[error(transparent)]
    Config(#[from] KanervaConfigError),
    /// The addresses or counters have the wrong length for the configuration.
    #[error("the addresses or counters do not match the configuration")]
    Lengths,
}

impl TryFrom<Stored> for KanervaMemory {
    type Error = StoredKanervaError;

    fn try_from(s: Stored) -> Result<Self, StoredKanervaError> {
        let mut m = KanervaMemory::empty(s.config)?;
        if s.addresses.len() != m.addresses.len() || s.counters.len() != m.counters.len() {
            return Err(StoredKanervaError::Lengths);
        }
        m.addresses = s.addresses.into();
        m.counters = s.counters;
        m.slice();
        Ok(m)
    }
}

/// The result of a read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KanervaRead {
    /// The data read: bit k is 1 when the counters of the active locations sum to more than
    /// zero (a tie reads 0).
    pub data: Vec<u64>,
    /// Number of activated locations.
    pub activated: u32,
}

fn words(bits: u32) -> usize {
    bits.div_ceil(64) as usize
}

impl KanervaMemory {
    /// A memory whose hard-location addresses are drawn uniformly at random from the seed.
    pub fn new(config: KanervaConfig) -> Result<Self, KanervaConfigError> {
        let mut m = Self::empty(config)?;
        let n = config.locations as usize;
        let words = m.address_words;
        let mut addresses = vec![0u64; m.addresses.len()];
        let tail = tail_mask(config.address_bits);
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        // Drawn location by location (the order a seed has always meant), stored by block.
        for loc in 0..n {
            for w in 0..words {
                let word: u64 = rng.random();
                addresses[popcount::block_index(loc, w, words)] =
                    if w + 1 == words { word & tail } else { word };
            }
        }
        m.addresses = addresses.into();
        m.slice();
        Ok(m)
    }

    /// Builds the bit-sliced copy of the addresses (every dispatch level scans it).
    fn slice(&mut self) {
        let (addresses, words) = (&self.addresses, self.address_words);
        self.sliced = Some(Arc::new(sliced::Sliced::new(
            self.config.locations as usize,
            self.config.address_bits as usize,
            |l, w| addresses[popcount::block_index(l, w, words)],
        )));
    }

    /// A memory of this shape with all-zero addresses and counters.
    fn empty(config: KanervaConfig) -> Result<Self, KanervaConfigError> {
        if config.locations == 0 {
            return Err(KanervaConfigError::NoLocations);
        }
        if config.address_bits == 0 || config.data_bits == 0 {
            return Err(KanervaConfigError::NoBits);
        }
        if config.radius > config.address_bits {
            return Err(KanervaConfigError::Radius {
                radius: config.radius,
                bits: config.address_bits,
            });
        }
        let address_words = words(config.address_bits);
        let n = config.locations as usize;
        Ok(Self {
            config,
            address_words,
            data_words: words(config.data_bits),
            addresses: vec![0u64; n.div_ceil(8) * 8 * address_words].into(),
            counters: resident_zeros(n * config.data_bits as usize),
            scan_threads: 1,
            helper: None,
            active: Vec::new(),
            sums: Vec::new(),
            sliced: None,
            positions: Vec::new(),
        })
    }

    /// Scans the hard locations with 1 thread (the default) or 2: the calling thread and one
    /// helper thread each take half of the addresses, which doubles the cache bandwidth a
    /// large scan is bound by. The helper busy-waits for the next scan for a millisecond
    /// after each one (then sleeps), so two threads pay off for bursts of reads on a machine
    /// with a core to spare. Memories under 1024 locations always scan on one thread.
    pub fn set_scan_threads(&mut self, threads: usize) -> Result<(), KanervaConfigError> {
        if !(1..=2).contains(&threads) {
            return Err(KanervaConfigError::Threads(threads));
        }
        self.scan_threads = threads;
        self.helper = None;
        Ok(())
    }

    /// The memory's configuration.
    pub fn config(&self) -> &KanervaConfig {
        &self.config
    }

    /// The address of hard location `location` (packed as the addresses given to
    /// [`KanervaMemory::read`]), for checking a memory against another implementation.
    pub fn address(&self, location: u32) -> Option<Vec<u64>> {
        let loc = location as usize;
        (loc < self.config.locations as usize).then(|| {
            (0..self.address_words)
                .map(|w| self.addresses[popcount::block_index(loc, w, self.address_words)])
                .collect()
        })
    }

    /// Adds the datum to the counters of every location within the radius of `address`
    /// (+1 for a one, −1 for a zero, saturating). Returns the number of active locations.
    pub fn write(&mut self, address: &[u64], data: &[u64]) -> Result<u32, BitsError> {
        check(address, self.config.address_bits)?;
        check(data, self.config.data_bits)?;
        self.activate(address, true);
        let m = self.config.data_bits as usize;
        for &loc in &self.active {
            let row = &mut self.counters[loc as usize * m..(loc as usize + 1) * m];
            for (k, c) in row.iter_mut().enumerate() {
                *c = if data[k / 64] >> (k % 64) & 1 == 1 {
                    c.saturating_add(1)
                } else {
                    c.saturating_sub(1)
                };
            }
        }
        Ok(self.active.len() as u32)
    }

    /// Reads at `address`: the sign of the summed counters of the active locations.
    pub fn read(&mut self, address: &[u64]) -> Result<KanervaRead, BitsError> {
        let mut data = vec![0u64; self.data_words];
        let activated = self.read_into(address, &mut data)?;
        Ok(KanervaRead { data, activated })
    }

    /// [`KanervaMemory::read`] into the caller's `data` (`ceil(data_bits / 64)` words, all
    /// overwritten), allocating nothing. Returns the number of active locations.
    pub fn read_into(&mut self, address: &[u64], data: &mut [u64]) -> Result<u32, BitsError> {
        check(address, self.config.address_bits)?;
        if data.len() != self.data_words {
            return Err(BitsError::WrongLength {
                expected: self.data_words,
                got: data.len(),
            });
        }
        let m = self.config.data_bits as usize;
        // No prefetch here: measured slower for reads (their sums walk the rows side by
        // side, which keeps the misses in flight anyway), faster for writes.
        self.activate(address, false);
        popcount::read_counters(&self.counters, m, &self.active, &mut self.sums, data);
        Ok(self.active.len() as u32)
    }

    /// Finds the active locations of `address` into `self.active`, prefetching their counter
    /// rows when `prefetch` is set.
    fn activate(&mut self, address: &[u64], prefetch: bool) {
        self.active.clear();
        let rows = if prefetch {
            (&self.counters[..], self.config.data_bits as usize)
        } else {
            (&[][..], 0)
        };
        let n = self.config.locations as usize;
        let (words, r) = (self.address_words, self.config.radius);
        if self.scan_threads == 2 && n >= 1024 {
            let helper = match &self.helper {
                Some(h) => Arc::clone(h),
                None => {
                    let layout = match &self.sliced {
                        Some(sl) => parallel::Layout::sliced(Arc::clone(sl)),
                        None => parallel::Layout::blocked(Arc::clone(&self.addresses), n, words),
                    };
                    let h = Arc::new(parallel::Helper::start(layout));
                    self.helper = Some(Arc::clone(&h));
                    h
                }
            };
            helper.scan(address, r, &mut self.active, &mut self.positions);
            popcount::prefetch_rows(rows.0, rows.1, &self.active);
            return;
        }
        if let Some(s) = &self.sliced {
            s.within(address, r, &mut self.active, &mut self.positions, rows);
            return;
        }
        // One pass over the N × words addresses, with the CPU's popcount where it has one.
        popcount::blocks_within(&self.addresses, n, words, address, r, &mut self.active);
        popcount::prefetch_rows(rows.0, rows.1, &self.active);
    }
}

/// Zeroed counters whose pages are all mapped now: a fresh allocation is mapped lazily, and
/// a first write to each page would otherwise fault during the writes (with a scan thread
/// running, each fault also costs a TLB shootdown of the other core).
fn resident_zeros(len: usize) -> Vec<i8> {
    let mut v = vec![0i8; len];
    for page in v.chunks_mut(4096) {
        // SAFETY: `page` is a valid, non-empty `&mut [i8]`; the volatile write keeps the
        // compiler from dropping a store of the value already there.
        unsafe { std::ptr::write_volatile(page.as_mut_ptr(), 0) };
    }
    v
}

fn tail_mask(bits: u32) -> u64 {
    match bits % 64 {
        0 => u64::MAX,
        r => (1u64 << r) - 1,
    }
}

fn check(v: &[u64], bits: u32) -> Result<(), BitsError> {
    let expected = words(bits);
    if v.len() != expected {
        return Err(BitsError::WrongLength {
            expected,
            got: v.len(),
        });
    }
    if v.last().is_some_and(|&w| w & !tail_mask(bits) != 0) {
        return Err(BitsError::StrayBits { bits });
    }
    Ok(())
}

/// Kanerva's capacity theory for reads at the write addresses with independent random data.
pub mod theory {
    /// p = P(Binomial(n, ½) ≤ r): the probability that a random location is activated.
    pub fn activation_probability(n: u32, r: u32) -> f64 {
        // Sum the binomial pmf in log space to stay exact enough for n in the thousands.
        let ln_half_n = f64::from(n) * 0.5f64.ln();
        let mut ln_c = 0.0; // ln C(n, 0)
        let mut p = 0.0;
        for k in 0..=r.min(n) {
            if k > 0 {
                ln_c += (f64::from(n - k + 1)).ln() - f64::from(k).ln();
            }
            p += (ln_c + ln_half_n).exp();
        }
        p.min(1.0)
    }

    /// The expected bit-error rate Φ(−ρ), ρ = √(pN / (1 + pT(1 + p²N))), after T writes of
    /// independent random data into N locations activated with probability p.
    pub fn bit_error_rate(p: f64, locations: f64, writes: f64) -> f64 {
        let rho = (p * locations / (1.0 + p * writes * (1.0 + p * p * locations))).sqrt();
        normal_cdf(-rho)
    }

    /// The standard normal distribution function Φ(z).
    pub fn normal_cdf(z: f64) -> f64 {
        0.5 * erfc(-z / std::f64::consts::SQRT_2)
    }

    /// The complementary error function: the Chebyshev fit of Numerical Recipes (`erfcc`),
    /// fractional error below 1.2e-7 everywhere — ample for comparing error rates.
    fn erfc(x: f64) -> f64 {
        let z = x.abs();
        let t = 1.0 / (1.0 + 0.5 * z);
        let poly = -z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77))))))));
        let r = t * poly.exp();
        if x >= 0.0 { r } else { 2.0 - r }
    }
}

/// The second thread of a two-thread scan.
mod parallel;
