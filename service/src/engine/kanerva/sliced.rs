//! Kanerva's activation over bit-sliced addresses: a lane of 512 bits holds one address bit
//! of 512 hard locations, so that one vector instruction handles that bit for all of them.
//!
//! Why it is faster than comparing addresses word by word: the distance of a location with
//! address a from the cue q is d = |a| + |q| − 2·M, where M counts the address's ones at the
//! cue's ones (or, counting at the cue's zeros, d = 2·P + |q| − |a|). |a| is stored with the
//! lanes, so a scan needs only the lanes of the positions where the cue holds its rarer value
//! — at most half of them, so half the bytes a word-by-word scan loads — and it counts them
//! with carry-save adders (Harley–Seal, two `vpternlogq` per lane and a little more for the
//! carries) on all 512 locations at once, where XOR, count and add take three instructions
//! per 512 address bits (64 bits of 8 locations) and must load every bit. The distance never
//! appears as a number: the test d ≤ r is the sign of a bit-sliced sum.

use crate::engine::simd::{self, Level};

/// Locations per lane.
const GROUP: usize = 512;

/// Lanes counted per carry-save round.
const ROUND: usize = 16;

/// 512 bits, one per location of a group, on a cache line of its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(64))]
pub(super) struct Lane([u64; 8]);

/// A cue prepared for the scans ([`Sliced::within_avx512`], [`Sliced::within_words`]).
#[derive(Clone, Copy)]
struct Cue<'a> {
    /// The lanes to count, padded with the zero lane to whole rounds.
    positions: &'a [u32],
    /// Whether they are the cue's ones (else its zeros).
    at_ones: bool,
    /// Bits of the sum whose sign tests d ≤ r.
    width: usize,
    /// (|q| − r) mod 2^width.
    c: u64,
}

/// Bits needed to write `x` in binary.
fn bit_len(x: usize) -> usize {
    (usize::BITS - x.leading_zeros()) as usize
}

/// The hard-location addresses, bit-sliced. Group g (locations 512·g …) takes `stride`
/// lanes: lane i < bits is address bit i, lane `bits` is all zeros (padding for a round
/// that runs out of positions), and the `a_width` lanes after it hold |a| bit by bit.
#[derive(Debug, Clone)]
pub(super) struct Sliced {
    n: usize,
    bits: usize,
    groups: usize,
    stride: usize,
    a_width: usize,
    lanes: Vec<Lane>,
}

impl Sliced {
    /// Slices the `n` addresses of `bits` bits; `address(l, w)` is word w of location l.
    pub(super) fn new(n: usize, bits: usize, address: impl Fn(usize, usize) -> u64) -> Self {
        let words = bits.div_ceil(64);
        let a_width = bit_len(bits);
        let stride = bits + 1 + a_width;
        let groups = n.div_ceil(GROUP);
        let mut lanes = vec![Lane([0; 8]); groups * stride];
        for l in 0..n {
            let (base, word, bit) = ((l / GROUP) * stride, (l % GROUP) / 64, l % 64);
            let mut ones = 0usize;
            for w in 0..words {
                let mut x = address(l, w);
                while x != 0 {
                    let i = w * 64 + x.trailing_zeros() as usize;
                    x &= x - 1;
                    if i < bits {
                        lanes[base + i].0[word] |= 1 << bit;
                        ones += 1;
                    }
                }
            }
            for b in 0..a_width {
                if ones >> b & 1 == 1 {
                    lanes[base + bits + 1 + b].0[word] |= 1 << bit;
                }
            }
        }
        Self {
            n,
            bits,
            groups,
            stride,
            a_width,
            lanes,
        }
    }

    /// Pushes, in location order, every location within Hamming distance `r` of `q`
    /// (`q.len() ≥ ceil(bits / 64)`; bits of `q` past `bits` are ignored) and prefetches
    /// each one's counter row (`rows`: the counters and their row length, or an empty
    /// array). `positions` is scratch. Runs at the [`simd::level`].
    pub(super) fn within(
        &self,
        q: &[u64],
        r: u32,
        out: &mut Vec<u32>,
        positions: &mut Vec<u32>,
        rows: (&[i8], usize),
    ) {
        self.within_groups(q, r, out, positions, rows, 0..self.groups);
    }

    /// Groups of 512 locations (the last one partly padding).
    pub(super) fn groups(&self) -> usize {
        self.groups
    }

    /// [`Sliced::within`] over the locations of `groups` only (ranges past the last group
    /// are cut there).
    pub(super) fn within_groups(
        &self,
        q: &[u64],
        r: u32,
        out: &mut Vec<u32>,
        positions: &mut Vec<u32>,
        rows: (&[i8], usize),
        groups: std::ops::Range<usize>,
    ) {
        self.within_groups_at(simd::level(), q, r, out, positions, rows, groups);
    }

    /// [`Sliced::within_groups`] at `level` (or the detected level, where that is lower).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn within_groups_at(
        &self,
        level: Level,
        q: &[u64],
        r: u32,
        out: &mut Vec<u32>,
        positions: &mut Vec<u32>,
        rows: (&[i8], usize),
        groups: std::ops::Range<usize>,
    ) {
        let words = self.bits.div_ceil(64);
        if q.len() < words {
            return;
        }
        let valid = |w: usize| {
            let left = self.bits - w * 64;
            if left >= 64 {
                u64::MAX
            } else {
                (1u64 << left) - 1
            }
        };
        let weight: usize = q[..words]
            .iter()
            .enumerate()
            .map(|(w, &x)| (x & valid(w)).count_ones() as usize)
            .sum();
        // Count at the cue's ones when they are the fewer, else at its zeros.
        let at_ones = 2 * weight <= self.bits;
        positions.clear();
        for (w, &x) in q[..words].iter().enumerate() {
            let mut x = if at_ones { x } else { !x } & valid(w);
            while x != 0 {
                positions.push((w * 64) as u32 + x.trailing_zeros());
                x &= x - 1;
            }
        }
        while !positions.len().is_multiple_of(ROUND) {
            positions.push(self.bits as u32);
        }
        // Z = X + Y + c over `width` bits has its top bit set exactly when d ≤ r (see
        // `within_avx512`); |d − r − 1| ≤ bits + 1 < 2^(width − 1).
        let width = bit_len(self.bits + 1) + 1;
        let c = (weight as u64).wrapping_sub(u64::from(r)) & ((1u64 << width) - 1);
        let cue = Cue {
            positions,
            at_ones,
            width,
            c,
        };
        let _ = rows;
        match level.min(simd::detected()) {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the detected AVX-512 level includes avx512f; every position is
            // < bits + 1 ≤ stride.
            Level::Avx512 => unsafe { self.within_avx512(&cue, out, groups) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the detected level includes AVX2.
            Level::Avx2 => unsafe { self.within_avx2(&cue, out, groups) },
            _ => self.within_words::<2>(&cue, out, groups),
        }
    }

    /// [`Sliced::within_avx512`] with AVX2: each group as two halves of 256 locations (half
    /// a lane per register), counted side by side in one walk over the positions, and a
    /// carry-save adder of five instructions (AVX2 has no three-input logic). Same counts, same sign bits, so the same locations. Intrinsics,
    /// not [`Sliced::within_words`] on four words: the compiler splits those arrays across
    /// SSE and AVX registers and runs at half this speed.
    ///
    /// # Safety
    /// The CPU must support avx2; every position is at most `bits`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn within_avx2(
        &self,
        cue: &Cue<'_>,
        out: &mut Vec<u32>,
        groups: std::ops::Range<usize>,
    ) {
        use std::arch::x86_64::{
            __m256i, _mm256_and_si256, _mm256_load_si256, _mm256_or_si256, _mm256_set1_epi64x,
            _mm256_setzero_si256, _mm256_storeu_si256, _mm256_xor_si256,
        };
        /// Carry-save adder: (majority, sum) of three lanes.
        #[inline]
        #[target_feature(enable = "avx2")]
        fn csa(a: __m256i, b: __m256i, c: __m256i) -> (__m256i, __m256i) {
            let u = _mm256_xor_si256(a, b);
            (
                _mm256_or_si256(_mm256_and_si256(a, b), _mm256_and_si256(u, c)),
                _mm256_xor_si256(u, c),
            )
        }
        #[inline]
        #[target_feature(enable = "avx2")]
        fn round(c: &mut [__m256i; 4], x: [__m256i; ROUND]) -> __m256i {
            carry_save_round(c, |i| x[i], |a, b, d| csa(a, b, d))
        }
        let Cue {
            positions,
            at_ones,
            width,
            c,
        } = *cue;
        let zero = _mm256_setzero_si256();
        let all = _mm256_set1_epi64x(-1);
        let rounds = positions.len() / ROUND;
        let high_width = bit_len(rounds / ROUND);
        let mut high = [[zero; usize::BITS as usize]; 2];
        for g in groups.start..groups.end.min(self.groups) {
            let base = &self.lanes[g * self.stride..(g + 1) * self.stride];
            let mut hits = [0u64; 8];
            let lane = |i: u32, part: usize| -> __m256i {
                // SAFETY: every position is ≤ bits < stride (the caller's promise); a Lane is
                // 64-byte aligned, so its half `part` is 32-byte aligned.
                unsafe {
                    _mm256_load_si256(base.as_ptr().add(i as usize).cast::<__m256i>().add(part))
                }
            };
            // Both halves of a group in one walk over the positions, half 1 right after half
            // 0 of the same 16 lanes: each lane's cache line is fetched once (two walks
            // fetched it twice, the second time mostly from L2).
            let (mut low, mut mid) = ([[zero; 4]; 2], [[zero; 4]; 2]);
            let mut sixteens = [[zero; ROUND]; 2];
            for h in &mut high {
                h[..high_width].fill(zero);
            }
            let carry_mid =
                |mid: &mut [__m256i; 4], sixteens: &[__m256i; ROUND], high: &mut [__m256i]| {
                    let mut carry = round(mid, *sixteens);
                    for h in &mut high[..high_width] {
                        let next = _mm256_and_si256(*h, carry);
                        *h = _mm256_xor_si256(*h, carry);
                        carry = next;
                    }
                };
            for (k, p) in positions.chunks_exact(ROUND).enumerate() {
                for part in 0..2 {
                    let x = std::array::from_fn(|i| lane(p[i], part));
                    sixteens[part][k % ROUND] = round(&mut low[part], x);
                    if k % ROUND == ROUND - 1 {
                        carry_mid(&mut mid[part], &sixteens[part], &mut high[part]);
                    }
                }
            }
            for part in 0..2 {
                if !rounds.is_multiple_of(ROUND) {
                    sixteens[part][rounds % ROUND..].fill(zero);
                    carry_mid(&mut mid[part], &sixteens[part], &mut high[part]);
                }
                let count = |j: usize| match j {
                    0..4 => low[part][j],
                    4..8 => mid[part][j - 4],
                    _ => high[part]
                        .get(j - 8)
                        .filter(|_| j - 8 < high_width)
                        .copied()
                        .unwrap_or(zero),
                };
                let (mut t, mut rc, mut sign) = (zero, zero, zero);
                for j in 0..width {
                    let twice = if j == 0 { zero } else { count(j - 1) };
                    let a = if j < self.a_width {
                        lane((self.bits + 1 + j) as u32, part)
                    } else {
                        zero
                    };
                    let (x, y) = if at_ones {
                        (a, _mm256_xor_si256(twice, all))
                    } else {
                        (twice, _mm256_xor_si256(a, all))
                    };
                    let cj = if c >> j & 1 == 1 { all } else { zero };
                    let (t_next, s) = csa(x, y, cj);
                    let (rc_next, z) = csa(s, t, rc);
                    (t, rc, sign) = (t_next, rc_next, z);
                }
                // SAFETY: words 4·part .. 4·part + 4 of `hits` are 32 writable bytes.
                unsafe { _mm256_storeu_si256(hits.as_mut_ptr().add(4 * part).cast(), sign) };
            }
            self.push_hits(g, &hits, out);
        }
    }

    /// The scan of [`Sliced::within_avx512`] in portable code, on `K` words of a lane at a
    /// time (`8 / K` passes per group): `[u64; K]` operations in straight lines, which the
    /// compiler turns into vector instructions (K = 2: one SSE2 or NEON register). Without
    /// a three-input logic instruction a carry-save adder takes five operations instead of
    /// two. Same counts, same sign bits, so the same locations.
    #[inline(always)]
    fn within_words<const K: usize>(
        &self,
        cue: &Cue<'_>,
        out: &mut Vec<u32>,
        groups: std::ops::Range<usize>,
    ) {
        type W<const K: usize> = [u64; K];
        #[inline(always)]
        fn op<const K: usize>(a: W<K>, b: W<K>, f: impl Fn(u64, u64) -> u64) -> W<K> {
            std::array::from_fn(|i| f(a[i], b[i]))
        }
        /// Carry-save adder: (majority, sum) of three lanes.
        #[inline(always)]
        fn csa<const K: usize>(a: W<K>, b: W<K>, c: W<K>) -> (W<K>, W<K>) {
            let u = op(a, b, |x, y| x ^ y);
            let maj = op(op(a, b, |x, y| x & y), op(u, c, |x, y| x & y), |x, y| x | y);
            (maj, op(u, c, |x, y| x ^ y))
        }
        /// Lane `i` of the round is `x(i)`, loaded where it is added (an array of 16
        /// lanes would be copied through memory).
        #[inline(always)]
        fn round<const K: usize>(c: &mut [W<K>; 4], x: impl Fn(usize) -> W<K>) -> W<K> {
            carry_save_round(c, x, csa)
        }
        let Cue {
            positions,
            at_ones,
            width,
            c,
        } = *cue;
        let zero = [0u64; K];
        let all = [u64::MAX; K];
        let rounds = positions.len() / ROUND;
        let high_width = bit_len(rounds / ROUND);
        /// Adds a round's 16 sixteens to `mid` (bits 4–7) and ripples its carry through
        /// `high` (bits 8 and up). A function, not a closure: a closure here would be
        /// compiled without the caller's target features, and not inlined.
        #[inline(always)]
        fn carry_mid<const K: usize>(
            mid: &mut [W<K>; 4],
            sixteens: &[W<K>; ROUND],
            high: &mut [W<K>],
        ) {
            let mut carry = round(mid, |i| sixteens[i]);
            for h in high {
                let next = op(*h, carry, |x, y| x & y);
                *h = op(*h, carry, |x, y| x ^ y);
                carry = next;
            }
        }
        /// Words `part · K ..` of lane `i`.
        #[inline(always)]
        fn lane<const K: usize>(base: &[Lane], part: usize, i: usize) -> W<K> {
            let l = &base[i].0;
            std::array::from_fn(|j| l[part * K + j])
        }
        let mut high = [zero; usize::BITS as usize];
        let high = &mut high[..high_width];
        for g in groups.start..groups.end.min(self.groups) {
            let base = &self.lanes[g * self.stride..(g + 1) * self.stride];
            let mut hits = [0u64; 8];
            for part in 0..8 / K {
                let (mut low, mut mid) = ([zero; 4], [zero; 4]);
                let mut sixteens = [zero; ROUND];
                high.fill(zero);
                for (k, p) in positions.chunks_exact(ROUND).enumerate() {
                    sixteens[k % ROUND] = round(&mut low, |i| lane(base, part, p[i] as usize));
                    if k % ROUND == ROUND - 1 {
                        carry_mid(&mut mid, &sixteens, high);
                    }
                }
                if !rounds.is_multiple_of(ROUND) {
                    sixteens[rounds % ROUND..].fill(zero);
                    carry_mid(&mut mid, &sixteens, high);
                }
                // Z = X + Y + c as in `within_avx512`, bit j of the count being
                // low / mid / high[j].
                let (mut t, mut rc, mut sign) = (zero, zero, zero);
                for j in 0..width {
                    let twice = match j {
                        0 => zero,
                        1..5 => low[j - 1],
                        5..9 => mid[j - 5],
                        _ => high.get(j - 9).copied().unwrap_or(zero),
                    };
                    let a = if j < self.a_width {
                        lane(base, part, self.bits + 1 + j)
                    } else {
                        zero
                    };
                    let (x, y) = if at_ones {
                        (a, op(twice, all, |x, y| x ^ y))
                    } else {
                        (twice, op(a, all, |x, y| x ^ y))
                    };
                    let cj = if c >> j & 1 == 1 { all } else { zero };
                    let (t_next, s) = csa(x, y, cj);
                    let (rc_next, z) = csa(s, t, rc);
                    (t, rc, sign) = (t_next, rc_next, z);
                }
                hits[part * K..(part + 1) * K].copy_from_slice(&sign);
            }
            self.push_hits(g, &hits, out);
        }
    }

    /// Pushes the locations of group `g` whose bit is set in `hits`, in order.
    #[inline]
    fn push_hits(&self, g: usize, hits: &[u64; 8], out: &mut Vec<u32>) {
        for (w, &word) in hits.iter().enumerate() {
            let mut word = word;
            while word != 0 {
                let loc = g * GROUP + w * 64 + word.trailing_zeros() as usize;
                word &= word - 1;
                if loc < self.n {
                    out.push(loc as u32);
                }
            }
        }
    }

    /// The scan. Per group: P (or M) = the number of ones among the lanes at the cue's
    /// positions, bit-sliced, by carry-save rounds of 16 lanes (bits 0–3), rounds over 16
    /// of their carries (bits 4–7) and a ripple counter above; then, with A = |a| and
    /// `c` = (|q| − r) mod 2^width,
    /// Z = 2P + ¬A + c = d − r − 1 (counted at zeros) or Z = A + ¬(2M) + c = d − r − 1
    /// (at ones), whose sign bit marks the locations within the radius.
    ///
    /// # Safety
    /// The CPU must support avx512f; every position is at most `bits`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn within_avx512(
        &self,
        cue: &Cue<'_>,
        out: &mut Vec<u32>,
        groups: std::ops::Range<usize>,
    ) {
        use std::arch::x86_64::{
            __m512i, _mm512_and_si512, _mm512_load_si512, _mm512_set1_epi64, _mm512_setzero_si512,
            _mm512_storeu_si512, _mm512_ternarylogic_epi64, _mm512_xor_si512,
        };
        /// Carry-save adder: (majority, sum) of three lanes.
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn csa(a: __m512i, b: __m512i, c: __m512i) -> (__m512i, __m512i) {
            (
                _mm512_ternarylogic_epi64::<0xE8>(a, b, c),
                _mm512_ternarylogic_epi64::<0x96>(a, b, c),
            )
        }
        #[inline]
        #[target_feature(enable = "avx512f")]
        fn round(c: &mut [__m512i; 4], x: [__m512i; ROUND]) -> __m512i {
            carry_save_round(c, |i| x[i], |a, b, d| csa(a, b, d))
        }
        let Cue {
            positions,
            at_ones,
            width,
            c,
        } = *cue;
        let zero = _mm512_setzero_si512();
        let all = _mm512_set1_epi64(-1);
        let rounds = positions.len() / ROUND;
        // Bits 0–3 of the count come from the rounds over the lanes, bits 4–7 from rounds
        // over 16 of their sixteens at a time, bits 8 and up from a ripple counter of what
        // those carry out (one every 256 lanes: rare, so its cost does not matter).
        let high_width = bit_len(rounds / ROUND);
        let mut high = [zero; usize::BITS as usize];
        for g in groups.start..groups.end.min(self.groups) {
            let base = &self.lanes[g * self.stride..(g + 1) * self.stride];
            let lane = |i: u32| -> __m512i {
                // SAFETY: every position is ≤ bits < stride (the caller's promise), and a
                // Lane is 64-byte aligned.
                unsafe { _mm512_load_si512(base.as_ptr().add(i as usize).cast()) }
            };
            let (mut low, mut mid) = ([zero; 4], [zero; 4]);
            let mut sixteens = [zero; ROUND];
            high[..high_width].fill(zero);
            let mut carry_mid = |mid: &mut [__m512i; 4], sixteens: &[__m512i; ROUND]| {
                let mut carry = round(mid, *sixteens);
                for h in &mut high[..high_width] {
                    let next = _mm512_and_si512(*h, carry);
                    *h = _mm512_xor_si512(*h, carry);
                    carry = next;
                }
            };
            for (k, p) in positions.chunks_exact(ROUND).enumerate() {
                let x = std::array::from_fn(|i| lane(p[i]));
                sixteens[k % ROUND] = round(&mut low, x);
                if k % ROUND == ROUND - 1 {
                    carry_mid(&mut mid, &sixteens);
                }
            }
            if !rounds.is_multiple_of(ROUND) {
                sixteens[rounds % ROUND..].fill(zero);
                carry_mid(&mut mid, &sixteens);
            }
            // Bit j of the count.
            let count = |j: usize| match j {
                0..4 => low[j],
                4..8 => mid[j - 4],
                _ => high
                    .get(j - 8)
                    .filter(|_| j - 8 < high_width)
                    .copied()
                    .unwrap_or(zero),
            };
            let a = |j: usize| {
                if j < self.a_width {
                    lane((self.bits + 1 + j) as u32)
                } else {
                    zero
                }
            };
            // Z = X + Y + c: a carry-save step, then a ripple through the width.
            let (mut t, mut rc, mut sign) = (zero, zero, zero);
            for j in 0..width {
                let (x, y) = if at_ones {
                    let twice_m = if j == 0 { zero } else { count(j - 1) };
                    (a(j), _mm512_xor_si512(twice_m, all))
                } else {
                    let twice_p = if j == 0 { zero } else { count(j - 1) };
                    (twice_p, _mm512_xor_si512(a(j), all))
                };
                let cj = if c >> j & 1 == 1 { all } else { zero };
                let (t_next, s) = csa(x, y, cj);
                let (rc_next, z) = csa(s, t, rc);
                (t, rc, sign) = (t_next, rc_next, z);
            }
            let mut hits = [0u64; 8];
            // SAFETY: `hits` is 64 writable bytes; an unaligned store is allowed.
            unsafe { _mm512_storeu_si512(hits.as_mut_ptr().cast(), sign) };
            self.push_hits(g, &hits, out);
        }
    }
}

/// One carry-save round of every level's scan: adds the 16 lanes `x(0..16)` (weight 1) to the
/// counter `c` (ones, twos, fours, eights) with the carry-save adder `csa` ((majority, sum) of
/// three lanes) and returns the lane of sixteens it carries out. Always inlined, so that it is
/// compiled inside each caller's target features.
#[inline(always)]
fn carry_save_round<T: Copy>(
    c: &mut [T; 4],
    x: impl Fn(usize) -> T,
    csa: impl Fn(T, T, T) -> (T, T),
) -> T {
    let (twos_a, o) = csa(c[0], x(0), x(1));
    let (twos_b, o) = csa(o, x(2), x(3));
    let (fours_a, t) = csa(c[1], twos_a, twos_b);
    let (twos_a, o) = csa(o, x(4), x(5));
    let (twos_b, o) = csa(o, x(6), x(7));
    let (fours_b, t) = csa(t, twos_a, twos_b);
    let (eights_a, f) = csa(c[2], fours_a, fours_b);
    let (twos_a, o) = csa(o, x(8), x(9));
    let (twos_b, o) = csa(o, x(10), x(11));
    let (fours_a, t) = csa(t, twos_a, twos_b);
    let (twos_a, o) = csa(o, x(12), x(13));
    let (twos_b, o) = csa(o, x(14), x(15));
    let (fours_b, t) = csa(t, twos_a, twos_b);
    let (eights_b, f) = csa(f, fours_a, fours_b);
    let (sixteens, e) = csa(c[3], eights_a, eights_b);
    *c = [o, t, f, e];
    sixteens
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// Against a bit-by-bit count: every width (one word or many, a partial last word),
        /// location counts around the group size, cues mostly ones or mostly zeros (both
        /// counting sides), any radius; and the two halves of a two-thread scan together; at
        /// every dispatch level this CPU runs.
        #[test]
        fn sliced_scans_at_every_level_equal_the_naive_count(
            // Past 512 bits a count can pass 256, the ripple counter's first bit.
            (bits, n) in prop_oneof![(1usize..300, 1usize..1100), (300usize..2200, 1usize..300)],
            seed in any::<u64>(),
            density in 0u32..4,
            r_frac in 0.0f64..=1.0,
        ) {
            let mut x = seed | 1;
            let mut next = || { x ^= x << 13; x ^= x >> 7; x ^= x << 17; x };
            let words = bits.div_ceil(64);
            let rows: Vec<Vec<u64>> = (0..n).map(|_| (0..words).map(|_| next()).collect()).collect();
            // Near location 0, flipped sparsely or densely, so that any radius finds some.
            let q: Vec<u64> = rows[0]
                .iter()
                .map(|&a| match density { 0 => a ^ (next() & next()), 1 => a ^ next(), 2 => !a ^ (next() & next()), _ => next() & next() })
                .collect();
            let r = (bits as f64 * r_frac) as u32;
            let sliced = Sliced::new(n, bits, |l, w| rows[l][w]);
            let bit = |v: &[u64], k: usize| v[k / 64] >> (k % 64) & 1;
            let naive: Vec<u32> = (0..n)
                .filter(|&l| (0..bits).filter(|&k| bit(&rows[l], k) != bit(&q, k)).count() as u32 <= r)
                .map(|l| l as u32)
                .collect();
            let counters = vec![0i8; n * 2];
            let split = sliced.groups() / 2;
            for level in simd::available() {
                let (mut got, mut scratch) = (Vec::new(), Vec::new());
                let all = 0..sliced.groups();
                sliced.within_groups_at(level, &q, r, &mut got, &mut scratch, (&counters, 2), all);
                prop_assert_eq!(&got, &naive, "{}", level);
                let mut halves = Vec::new();
                sliced.within_groups_at(level, &q, r, &mut halves, &mut scratch, (&[], 0), 0..split);
                sliced.within_groups_at(level, &q, r, &mut halves, &mut scratch, (&[], 0), split..usize::MAX);
                prop_assert_eq!(&halves, &naive, "{}", level);
            }
        }
    }
}
