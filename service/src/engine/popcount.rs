//! Hamming-distance scans over packed `u64` words, using the x86 `popcnt` instruction when the
//! CPU has it.
//!
//! The default x86-64 target (and so an ordinary `cargo build --release`) does not assume
//! `popcnt`, and `count_ones` then compiles to a bit-twiddling sequence of a dozen
//! instructions. Each scan below is written once as an `#[inline(always)]` body and compiled
//! twice: inside a `#[target_feature(enable = "popcnt")]` function, where `count_ones` becomes
//! one instruction, and as the portable fallback. Which one runs is decided by
//! [`has_popcnt`], detected once per process.

use std::sync::OnceLock;

use super::simd::{self, Level};

/// Whether this CPU has `popcnt` (detected on first use, then cached).
pub(crate) fn has_popcnt() -> bool {
    static DETECTED: OnceLock<bool> = OnceLock::new();
    *DETECTED.get_or_init(detect)
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
fn detect() -> bool {
    std::arch::is_x86_feature_detected!("popcnt")
}

#[cfg(not(any(target_arch = "x86", target_arch = "x86_64")))]
fn detect() -> bool {
    false
}

/// Receives the locations a scan finds within its current threshold.
pub(crate) trait Visit {
    /// Distances above this are not reported.
    fn threshold(&self) -> u32;
    /// Location `i` lies at distance `d ≤ threshold`; returns the new threshold.
    fn visit(&mut self, i: usize, d: u32) -> u32;
}

/// Scans packed one- or two-word addresses (`lo[i]`, `hi[i]`; `hi` empty for addresses of at
/// most 64 bits) against `q`, reporting to `v` every location within its threshold. Returns
/// the sum of all distances. Runs at the [`simd::level`].
pub(crate) fn scan_packed<V: Visit>(lo: &[u64], hi: &[u64], q: [u64; 2], v: &mut V) -> u64 {
    scan_packed_at(simd::level(), lo, hi, q, v)
}

/// [`scan_packed`] at `level` (or the detected level, where that is lower).
pub(crate) fn scan_packed_at<V: Visit>(
    level: Level,
    lo: &[u64],
    hi: &[u64],
    q: [u64; 2],
    v: &mut V,
) -> u64 {
    // AVX2 has no vector popcount: the compiler's nibble lookups (`vpshufb`) measured slower
    // than one `popcnt` per word (binary predict at 10k: 16.3 against 14.3 µs), so the AVX2
    // level scans as the scalar one does.
    #[cfg(target_arch = "x86_64")]
    if level.min(simd::detected()) == Level::Avx512 && simd::has_vpopcntdq() {
        // SAFETY: the detected level includes avx512f/bw/vl and AVX2, and `has_vpopcntdq`
        // confirmed VPOPCNTDQ at run time.
        return unsafe { scan_packed_avx512(lo, hi, q, v) };
    }
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    if has_popcnt() {
        // SAFETY: `scan_packed_popcnt` only requires the `popcnt` target feature, and
        // `has_popcnt` has just confirmed at run time that this CPU supports it.
        return unsafe { scan_packed_popcnt(lo, hi, q, v) };
    }
    let _ = level;
    scan_packed_body(lo, hi, q, v)
}

/// [`scan_packed`] with the portable `count_ones` and no vector extension, for the tests.
#[cfg(test)]
pub(crate) fn scan_packed_portable<V: Visit>(
    lo: &[u64],
    hi: &[u64],
    q: [u64; 2],
    v: &mut V,
) -> u64 {
    scan_packed_body(lo, hi, q, v)
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "popcnt")]
fn scan_packed_popcnt<V: Visit>(lo: &[u64], hi: &[u64], q: [u64; 2], v: &mut V) -> u64 {
    scan_packed_body(lo, hi, q, v)
}

/// With VPOPCNTDQ a chunk's eight counts are one instruction per address word.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl,avx512vpopcntdq,avx2,popcnt")]
fn scan_packed_avx512<V: Visit>(lo: &[u64], hi: &[u64], q: [u64; 2], v: &mut V) -> u64 {
    scan_packed_body(lo, hi, q, v)
}

/// Locations per chunk of [`scan_packed_body`]: eight `u64` counts fill one AVX-512 register
/// (four NEON ones, whose `cnt` counts bytes in vectors).
const CHUNK: usize = 8;

/// Chunks of eight locations: their distances and sum are computed branch-free (which the
/// compiler vectorises), and only a chunk holding a distance within the threshold is
/// visited, location by location in order with the threshold of the moment — exactly the
/// visits of a plain loop.
#[inline(always)]
fn scan_packed_body<V: Visit>(lo: &[u64], hi: &[u64], q: [u64; 2], v: &mut V) -> u64 {
    let mut t = v.threshold();
    let mut sum = 0u64;
    let two = !hi.is_empty();
    let n = if two {
        lo.len().min(hi.len())
    } else {
        lo.len()
    };
    let (lo_chunks, _) = lo[..n].as_chunks::<CHUNK>();
    let hi_chunks = if two {
        hi[..n].as_chunks::<CHUNK>().0
    } else {
        &[]
    };
    for (c, a) in lo_chunks.iter().enumerate() {
        let mut d: [u32; CHUNK] = std::array::from_fn(|k| (a[k] ^ q[0]).count_ones());
        if let Some(b) = hi_chunks.get(c) {
            for (dk, &bk) in d.iter_mut().zip(b) {
                *dk += (bk ^ q[1]).count_ones();
            }
        }
        sum += u64::from(d.iter().sum::<u32>());
        if d.iter().fold(u32::MAX, |m, &x| m.min(x)) <= t {
            for (k, &dk) in d.iter().enumerate() {
                if dk <= t {
                    t = v.visit(c * CHUNK + k, dk);
                }
            }
        }
    }
    for i in lo_chunks.len() * CHUNK..n {
        let mut d = (lo[i] ^ q[0]).count_ones();
        if two {
            d += (hi[i] ^ q[1]).count_ones();
        }
        sum += u64::from(d);
        if d <= t {
            t = v.visit(i, d);
        }
    }
    sum
}

/// Where word `w` of location `loc` lives in the blocked layout of [`blocks_within`].
#[inline]
pub(crate) fn block_index(loc: usize, w: usize, words: usize) -> usize {
    (loc / 8) * 8 * words + 8 * w + loc % 8
}

/// Kanerva's activation over addresses stored in blocks of eight locations (see
/// [`block_index`]; `blocks.len() = ceil(n / 8) · 8 · words`). Pushes, in location order,
/// every location `< n` within Hamming distance `r` of `q` (`q.len() ≥ words`).
pub(crate) fn blocks_within(
    blocks: &[u64],
    n: usize,
    words: usize,
    q: &[u64],
    r: u32,
    out: &mut Vec<u32>,
) {
    if words == 0 || blocks.len() != n.div_ceil(8) * 8 * words || q.len() < words {
        return;
    }
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    if has_popcnt() {
        // SAFETY: `blocks_within_popcnt` only requires `popcnt`, confirmed at run time.
        unsafe { blocks_within_popcnt(blocks, n, words, q, r, out) };
        return;
    }
    blocks_within_body(blocks, n, words, q, r, out);
}

/// [`blocks_within`] with the portable `count_ones`, for the tests.
#[cfg(test)]
pub(crate) fn blocks_within_portable(
    blocks: &[u64],
    n: usize,
    words: usize,
    q: &[u64],
    r: u32,
    out: &mut Vec<u32>,
) {
    blocks_within_body(blocks, n, words, q, r, out);
}

#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
#[target_feature(enable = "popcnt")]
fn blocks_within_popcnt(
    blocks: &[u64],
    n: usize,
    words: usize,
    q: &[u64],
    r: u32,
    out: &mut Vec<u32>,
) {
    blocks_within_body(blocks, n, words, q, r, out);
}

/// Eight locations at a time, word by word: the eight running distances stay in registers
/// and memory is read in order.
#[inline(always)]
fn blocks_within_body(
    blocks: &[u64],
    n: usize,
    words: usize,
    q: &[u64],
    r: u32,
    out: &mut Vec<u32>,
) {
    for (b, block) in blocks.chunks_exact(8 * words).enumerate() {
        let mut d = [0u32; 8];
        for (lanes, &qw) in block.chunks_exact(8).zip(&q[..words]) {
            for (dj, &a) in d.iter_mut().zip(lanes) {
                *dj += (a ^ qw).count_ones();
            }
        }
        for (j, &dj) in d.iter().enumerate() {
            let loc = b * 8 + j;
            if dj <= r && loc < n {
                out.push(loc as u32);
            }
        }
    }
}

/// Asks the CPU to bring the counter rows of `rows` into the cache, so that a read's sums
/// find them there: the rows of random locations lie far apart, and each would otherwise be
/// a cache miss the sum waits for.
#[inline]
pub(crate) fn prefetch_rows(counters: &[i8], m: usize, rows: &[u32]) {
    #[cfg(target_arch = "x86_64")]
    for &loc in rows {
        let start = loc as usize * m;
        if let Some(row) = counters.get(start..start + m) {
            for line in row.chunks(64) {
                // SAFETY: prefetching is only a hint and never faults; the pointer lies
                // inside `counters`. SSE is part of the x86-64 baseline.
                unsafe {
                    std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
                        line.as_ptr(),
                    );
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (counters, m, rows);
}

/// Kanerva's read after the activation: sums the counters of the active locations and sets
/// every data bit whose sum is positive (a tie reads 0). `counters` holds `m` per location.
/// Runs at the [`simd::level`].
pub(crate) fn read_counters(
    counters: &[i8],
    m: usize,
    active: &[u32],
    sums: &mut Vec<i32>,
    data: &mut [u64],
) {
    read_counters_at(simd::level(), counters, m, active, sums, data);
}

/// [`read_counters`] at `level` (or the detected level, where that is lower).
pub(crate) fn read_counters_at(
    level: Level,
    counters: &[i8],
    m: usize,
    active: &[u32],
    sums: &mut Vec<i32>,
    data: &mut [u64],
) {
    let level = level.min(simd::detected());
    #[cfg(target_arch = "x86_64")]
    if m > 0
        && active.len() <= MAX_I16_ROWS
        && level == Level::Avx512
        && counters.len() >= m
        && data.len() == m.div_ceil(64)
        && active.iter().all(|&l| (l as usize) < counters.len() / m)
    {
        // SAFETY: avx512f/bw/vl are part of the detected AVX-512 level; every active row
        // lies inside `counters` and `data` has one bit per counter of a row, both checked
        // just above.
        unsafe { read_counters_avx512(counters, m, active, data) };
        return;
    }
    let columns = active.len() <= MAX_I16_ROWS && data.len() == m.div_ceil(64);
    #[cfg(target_arch = "x86_64")]
    if level >= Level::Avx2 {
        // SAFETY: `read_counters_avx2` only requires avx2, part of the detected level.
        unsafe { read_counters_avx2(counters, m, active, sums, data, columns) };
        return;
    }
    let _ = level;
    if columns {
        read_columns_body(counters, m, active, data);
    } else {
        read_counters_body(counters, m, active, sums, data);
    }
}

/// [`read_counters_avx512`]'s column sums in portable code: 32 counters of every active row
/// summed as `i16` in a fixed-size array (two AVX2 registers, four NEON ones), whose signs
/// become 32 bits of `data`. The caller guarantees `active.len() ≤ MAX_I16_ROWS` and
/// `data.len() = ceil(m / 64)`; a row outside `counters` panics (the memory's own rows never
/// are).
#[inline(always)]
fn read_columns_body(counters: &[i8], m: usize, active: &[u32], data: &mut [u64]) {
    const COLS: usize = 32;
    data.fill(0);
    for col in (0..m).step_by(COLS) {
        let width = (m - col).min(COLS);
        let mut sum = [0i16; COLS];
        for &loc in active {
            let start = loc as usize * m + col;
            let row = &counters[start..start + width];
            if let Ok(row) = <&[i8; COLS]>::try_from(row) {
                for (s, &c) in sum.iter_mut().zip(row) {
                    *s += i16::from(c);
                }
            } else {
                for (s, &c) in sum.iter_mut().zip(row) {
                    *s += i16::from(c);
                }
            }
        }
        // Columns past `width` summed nothing: 0, not positive, so their bits stay clear.
        let bits = sum
            .iter()
            .enumerate()
            .fold(0u64, |w, (b, &s)| w | (u64::from(s > 0) << b));
        data[col / 64] |= bits << (col % 64);
    }
}

/// The most rows whose `i8` counters an `i16` sum holds without overflow: 255 · 128 < 2¹⁵.
const MAX_I16_ROWS: usize = 255;

/// [`read_counters`] column by column: 32 counters of every active row are widened to `i16`
/// and summed in one register, whose signs become 32 bits of `data` at once. No sum is
/// stored, and each row is read in order, all rows side by side — the rows of a read lie far
/// apart in memory, and walking them together keeps a cache miss of each in flight at once.
///
/// # Safety
/// The CPU must support avx512f, avx512bw and avx512vl; every `active` row lies inside
/// `counters` (`(l + 1) · m ≤ counters.len()`), `data.len() = ceil(m / 64)` and
/// `active.len() ≤ MAX_I16_ROWS`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vl")]
unsafe fn read_counters_avx512(counters: &[i8], m: usize, active: &[u32], data: &mut [u64]) {
    use std::arch::x86_64::{
        __m256i, _mm256_loadu_si256, _mm256_maskz_loadu_epi8, _mm512_add_epi16,
        _mm512_cmpgt_epi16_mask, _mm512_cvtepi8_epi16, _mm512_setzero_si512,
    };
    data.fill(0);
    let base = counters.as_ptr();
    let mut col = 0;
    while col < m {
        let width = (m - col).min(32);
        let tail = if width == 32 {
            u32::MAX
        } else {
            (1u32 << width) - 1
        };
        let mut sum = _mm512_setzero_si512();
        for &loc in active {
            // SAFETY: row `loc` spans `loc · m .. loc · m + m` inside `counters` (the
            // caller's promise); this reads columns `col .. col + width` of it, `width`
            // bytes, the masked load touching no byte beyond them.
            let bytes = unsafe {
                let p = base.add(loc as usize * m + col);
                if width == 32 {
                    _mm256_loadu_si256(p.cast::<__m256i>())
                } else {
                    _mm256_maskz_loadu_epi8(tail, p)
                }
            };
            sum = _mm512_add_epi16(sum, _mm512_cvtepi8_epi16(bytes));
        }
        let bits = u64::from(_mm512_cmpgt_epi16_mask(sum, _mm512_setzero_si512()) & tail);
        data[col / 64] |= bits << (col % 64);
        col += 32;
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn read_counters_avx2(
    counters: &[i8],
    m: usize,
    active: &[u32],
    sums: &mut Vec<i32>,
    data: &mut [u64],
    columns: bool,
) {
    if columns {
        read_columns_body(counters, m, active, data);
    } else {
        read_counters_body(counters, m, active, sums, data);
    }
}

/// [`read_counters`] with the baseline instruction set, for the tests.
#[cfg(test)]
pub(crate) fn read_counters_portable(
    counters: &[i8],
    m: usize,
    active: &[u32],
    sums: &mut Vec<i32>,
    data: &mut [u64],
) {
    read_counters_body(counters, m, active, sums, data);
}

#[inline(always)]
fn read_counters_body(
    counters: &[i8],
    m: usize,
    active: &[u32],
    sums: &mut Vec<i32>,
    data: &mut [u64],
) {
    sums.clear();
    sums.resize(m, 0);
    for &loc in active {
        let start = loc as usize * m;
        for (s, &c) in sums.iter_mut().zip(&counters[start..start + m]) {
            *s += i32::from(c);
        }
    }
    // Branch-free, so that the compiler turns 64 comparisons into a few vector instructions.
    for (word, chunk) in data.iter_mut().zip(sums.chunks(64)) {
        *word = chunk
            .iter()
            .enumerate()
            .fold(0u64, |w, (b, &s)| w | (u64::from(s > 0) << b));
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use super::*;
    use proptest::prelude::*;

    /// Records every visit; with `.1` set, each visit lowers the threshold below the
    /// distance just found (as a nearest-neighbour search does).
    struct All(u32, bool, Vec<(usize, u32)>);

    impl Visit for All {
        fn threshold(&self) -> u32 {
            self.0
        }
        fn visit(&mut self, i: usize, d: u32) -> u32 {
            self.2.push((i, d));
            if self.1 {
                self.0 = d.saturating_sub(1);
            }
            self.0
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// Every dispatch level this CPU runs, and the portable body, against `u128`
        /// counts: the same visits in the same order and the same sum, for lengths around
        /// the chunk of eight and thresholds that the visitor lowers as it goes.
        #[test]
        fn popcount_scans_at_every_level_equal_the_u128_count(
            words in proptest::collection::vec(any::<u128>(), 0..200),
            q in any::<u128>(),
            r in 0u32..=129,
            one_word in any::<bool>(),
            shrinking in any::<bool>(),
        ) {
            let mask = if one_word { u128::from(u64::MAX) } else { u128::MAX };
            let words: Vec<u128> = words.iter().map(|w| w & mask).collect();
            let q = q & mask;
            let lo: Vec<u64> = words.iter().map(|&w| w as u64).collect();
            let hi: Vec<u64> = if one_word { Vec::new() } else { words.iter().map(|&w| (w >> 64) as u64).collect() };
            let qw = [q as u64, (q >> 64) as u64];
            let mut want = Vec::new();
            let mut t = r;
            for (i, &w) in words.iter().enumerate() {
                let d = (w ^ q).count_ones();
                if d <= t {
                    want.push((i, d));
                    if shrinking {
                        t = d.saturating_sub(1);
                    }
                }
            }
            let sum: u64 = words.iter().map(|&w| u64::from((w ^ q).count_ones())).sum();
            for level in simd::available() {
                let mut got = All(r, shrinking, Vec::new());
                prop_assert_eq!(scan_packed_at(level, &lo, &hi, qw, &mut got), sum, "{}", level);
                prop_assert_eq!(&got.2, &want, "{}", level);
            }
            let mut slow = All(r, shrinking, Vec::new());
            prop_assert_eq!(scan_packed_portable(&lo, &hi, qw, &mut slow), sum);
            prop_assert_eq!(&slow.2, &want);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// Blocked scans (popcnt or portable, whichever this CPU runs, and the
        /// portable one) against a bit-by-bit count, for every width and partial last block
        /// (whose zero padding must never be reported, even at a radius that would take it).
        #[test]
        fn blocked_scans_equal_the_naive_count(
            words in 1usize..20,
            n in 0usize..60,
            seed in any::<u64>(),
            r in 0u32..=1280,
        ) {
            let mut x = seed | 1;
            let mut next = || { x ^= x << 13; x ^= x >> 7; x ^= x << 17; x };
            let rows: Vec<Vec<u64>> = (0..n).map(|_| (0..words).map(|_| next()).collect()).collect();
            let q: Vec<u64> = (0..words).map(|_| next()).collect();
            let mut cols = vec![0u64; n.div_ceil(8) * 8 * words];
            for (l, row) in rows.iter().enumerate() {
                for (w, &v) in row.iter().enumerate() {
                    cols[block_index(l, w, words)] = v;
                }
            }
            let naive: Vec<u32> = rows
                .iter()
                .enumerate()
                .filter(|(_, row)| {
                    let d: u32 = row.iter().zip(&q).map(|(a, b)| {
                        (0..64).filter(|k| (a ^ b) >> k & 1 == 1).count() as u32
                    }).sum();
                    d <= r
                })
                .map(|(i, _)| i as u32)
                .collect();
            let mut fast = Vec::new();
            let mut slow = Vec::new();
            blocks_within(&cols, n, words, &q, r, &mut fast);
            blocks_within_portable(&cols, n, words, &q, r, &mut slow);
            prop_assert_eq!(&fast, &naive);
            prop_assert_eq!(&slow, &naive);
        }

    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

        /// The read's sums and sign bits at every dispatch level this CPU runs (column-wise
        /// `i16` sums with AVX-512, `i32` rows otherwise) and portable, against a plain loop.
        #[test]
        fn counter_reads_equal_a_plain_sum(
            m in 1usize..200,
            locations in 1usize..12,
            seed in any::<u64>(),
            // Past 255 rows an i16 sum could overflow: those reads take the i32 path.
            pick in proptest::collection::vec(any::<u8>(), 0..300),
        ) {
            let mut x = seed | 1;
            let counters: Vec<i8> = (0..m * locations)
                .map(|_| { x ^= x << 13; x ^= x >> 7; x ^= x << 17; (x % 255) as i8 })
                .collect();
            let active: Vec<u32> = pick.iter().map(|&p| u32::from(p) % locations as u32).collect();
            let mut want = vec![0u64; m.div_ceil(64)];
            for k in 0..m {
                let s: i32 = active.iter().map(|&l| i32::from(counters[l as usize * m + k])).sum();
                if s > 0 {
                    want[k / 64] |= 1 << (k % 64);
                }
            }
            let mut sums = Vec::new();
            for level in simd::available() {
                let mut got = vec![0u64; m.div_ceil(64)];
                read_counters_at(level, &counters, m, &active, &mut sums, &mut got);
                prop_assert_eq!(&got, &want, "{}", level);
            }
            let mut slow = vec![0u64; m.div_ceil(64)];
            read_counters_portable(&counters, m, &active, &mut sums, &mut slow);
            prop_assert_eq!(&slow, &want);
        }
    }

    /// The most rows the `i16` sums take, at the counters' extremes, and one row more (the
    /// `i32` path): the same bits as a plain sum.
    #[test]
    fn column_sums_hold_the_most_rows_at_the_extreme_counters() {
        let m = 70;
        let mut counters = vec![-128i8; m];
        counters.extend(std::iter::repeat_n(127i8, m));
        for k in 0..m {
            counters.push(if k % 3 == 0 { -128 } else { 127 });
        }
        for rows in [MAX_I16_ROWS, MAX_I16_ROWS + 1] {
            for (low, high) in [(rows, 0), (0, rows), (rows / 2, rows - rows / 2)] {
                let mut active = vec![0u32; low];
                active.extend(std::iter::repeat_n(1u32, high));
                active.push(2);
                let mut want = vec![0u64; 2];
                for k in 0..m {
                    let s: i32 = active
                        .iter()
                        .map(|&l| i32::from(counters[l as usize * m + k]))
                        .sum();
                    if s > 0 {
                        want[k / 64] |= 1 << (k % 64);
                    }
                }
                for level in simd::available() {
                    let (mut sums, mut got) = (Vec::new(), vec![0u64; 2]);
                    read_counters_at(level, &counters, m, &active, &mut sums, &mut got);
                    assert_eq!(got, want, "{level}: {low} rows of -128, {high} of 127");
                }
            }
        }
    }

    #[test]
    fn detection_is_stable() {
        assert_eq!(has_popcnt(), has_popcnt());
        #[cfg(target_arch = "x86_64")]
        assert_eq!(has_popcnt(), std::arch::is_x86_feature_detected!("popcnt"));
    }
}
