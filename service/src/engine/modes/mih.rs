//! Multi-index hashing (Norouzi, Punjani & Fleet, "Fast exact search in Hamming space with
//! multi-index hashing", 2014): an exact index for Hamming-radius search over the binary
//! mode's packed codes.
//!
//! The W-bit code is cut into `m` contiguous substrings, and every location is filed in one
//! table per substring under the value of its substring (a direct table of `2^b` buckets).
//! Let `d_j` be the Hamming distance of substring `j` of a location to the query's. Probe
//! `k` (table `j = k mod m`, substring distance `w = k div m`) visits every bucket whose
//! key differs from the query's substring in exactly `w` bits. A location with total
//! distance `d ≤ R` is visited by some probe `k ≤ R`: were `m·d_j + j > R` for every `j`,
//! then `d_j ≥ ⌊(R − j)/m⌋ + 1` and `d = Σ d_j ≥ Σ_j (⌊(R − j)/m⌋ + 1) = R + 1` (pigeonhole,
//! with the thresholds spread over the tables so that their sum is as small as possible).
//! So probes `0..=R` find the whole neighbourhood, and every candidate is verified with its
//! exact distance. A location is visited by one probe per table; it is taken only at its
//! first, the probe `min_j (m·d_j + j)`, so no location is reported twice and no "seen"
//! set is needed.
//!
//! The two nearest locations (Table I's diagnostics) continue with probes `R + 1, R + 2, …`:
//! before probe `k` every location not yet visited lies at `k` or farther, so the search
//! ends once the second smallest distance found is below `k` (or at `k`, with the nearest
//! below), or every location has been seen.

use super::super::index::TwoNearest;
#[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
use super::super::popcount::has_popcnt;

/// The widest code: six fields of at most 65 536 levels, 16 bits each.
pub(crate) const MAX_WIDTH: u32 = 96;
/// Substring widths of at most this many bits: a table has at most 2^20 buckets.
const MAX_SUBSTRING_BITS: u32 = 20;
/// Substring widths of at least this many bits (unless the code is narrower).
const MIN_SUBSTRING_BITS: u32 = 8;

/// The multi-index over the packed codes of the locations (kept beside them).
#[derive(Debug, Clone)]
pub(crate) struct Mih {
    /// Substring `j` is bits `offsets[j] .. offsets[j] + bits[j]` of the code.
    offsets: Vec<u32>,
    bits: Vec<u32>,
    /// `tables[j][key]`: the locations whose substring `j` equals `key`, each with its
    /// code, so that verifying a candidate reads the bucket and nothing else.
    tables: Vec<Vec<Vec<Entry>>>,
    /// `ones[b]`: how many locations have bit `b` set (the exact sum of the distances to
    /// all locations, bit by bit).
    ones: Vec<u64>,
    len: u64,
    /// `probes[k]`: buckets visited by probes `0..=k` together (saturating).
    probes: Vec<u64>,
}

/// A location filed in a bucket: its number and its code (low 64 bits, then the rest: a
/// binary address is at most 6 × 16 = 96 bits wide, as a field has at most 65 536 levels).
/// 16 bytes, so that four fit a cache line.
#[derive(Debug, Clone, Copy)]
struct Entry {
    lo: u64,
    hi: u32,
    id: u32,
}

impl Entry {
    #[inline(always)]
    fn code(&self) -> u128 {
        u128::from(self.lo) | u128::from(self.hi) << 64
    }
}

/// Buckets of one probe handled together: their headers, then their contents, are
/// prefetched before any is read, so that the cache misses of a probe overlap instead of
/// following one another.
const BATCH: usize = 32;
/// Entries in a cache line of 64 bytes.
const ENTRIES_PER_LINE: usize = 64 / std::mem::size_of::<Entry>();
/// Lines of each bucket of a probe's batch prefetched ahead of reading it.
const PREFETCH_LINES: usize = 4;

/// What a search did, besides reporting what it found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Outcome {
    /// The neighbourhood and (if asked) the two nearest are complete.
    Done,
    /// The search for the two nearest would have visited more buckets than the budget
    /// allowed: the caller must scan instead (what was reported is incomplete).
    OverBudget,
}

impl Mih {
    /// An empty index for codes of `width` bits (1..=96), with substrings sized for about
    /// `capacity` locations: about log2(capacity) bits each, so that a bucket holds about
    /// one location when the memory is full and the codes are spread.
    pub(crate) fn new(width: u32, capacity: u32) -> Self {
        let (width, m) = Self::plan(width, capacity);
        Self::with_substrings(width, m)
    }

    /// The code width and the number of substrings of [`Mih::new`].
    fn plan(width: u32, capacity: u32) -> (u32, u32) {
        let width = width.clamp(1, MAX_WIDTH);
        let target = (32 - capacity.max(1).leading_zeros())
            .saturating_sub(1)
            .clamp(MIN_SUBSTRING_BITS, MAX_SUBSTRING_BITS)
            .min(width);
        (width, width.div_ceil(target))
    }

    /// An upper estimate of the heap bytes of [`Mih::new`]`(width, capacity)` holding
    /// `capacity` locations: the bucket headers of every table, and per location one entry
    /// per table counted twice (a bucket's vector may have twice the room it uses).
    pub(crate) fn max_bytes(width: u32, capacity: u32) -> u64 {
        let (width, m) = Self::plan(width, capacity);
        let base = width / m;
        let buckets: u64 = (0..m)
            .map(|j| 1u64 << (base + u32::from(j < width % m)))
            .sum();
        let header = std::mem::size_of::<Vec<Entry>>() as u64;
        let entry = std::mem::size_of::<Entry>() as u64;
        buckets * header + u64::from(capacity) * u64::from(m) * 2 * entry + u64::from(width) * 8
    }

    /// An empty index with `m` substrings (as even as possible, each at most
    /// [`MAX_SUBSTRING_BITS`]).
    pub(crate) fn with_substrings(width: u32, m: u32) -> Self {
        let width = width.clamp(1, MAX_WIDTH);
        let m = m.clamp(width.div_ceil(MAX_SUBSTRING_BITS), width);
        let (base, extra) = (width / m, width % m);
        let bits: Vec<u32> = (0..m).map(|j| base + u32::from(j < extra)).collect();
        let mut offsets = Vec::with_capacity(bits.len());
        let mut at = 0;
        for &b in &bits {
            offsets.push(at);
            at += b;
        }
        let tables = bits.iter().map(|&b| vec![Vec::new(); 1 << b]).collect();
        // Probes beyond m · (widest substring + 1) find nothing new.
        let last = m * (base + 2);
        let mut probes = Vec::with_capacity(last as usize);
        let mut total = 0u64;
        for k in 0..last {
            let (j, w) = ((k % m) as usize, k / m);
            total = total.saturating_add(binomial(bits[j], w));
            probes.push(total);
        }
        Self {
            offsets,
            bits,
            tables,
            ones: vec![0; width as usize],
            len: 0,
            probes,
        }
    }

    /// Number of substrings.
    #[cfg(test)]
    pub(crate) fn substrings(&self) -> usize {
        self.bits.len()
    }

    /// Buckets visited by a search of radius `r` (saturating).
    pub(crate) fn probes_within(&self, r: u32) -> u64 {
        let k = (r as usize).min(self.probes.len() - 1);
        self.probes[k]
    }

    /// Average locations per bucket of the narrowest table.
    pub(crate) fn mean_bucket(&self) -> f64 {
        let narrowest = self.bits.iter().copied().min().unwrap_or(0);
        self.len as f64 / (1u64 << narrowest) as f64
    }

    /// Heap bytes held.
    pub(crate) fn heap_bytes(&self) -> usize {
        let buckets: usize = self
            .tables
            .iter()
            .map(|t| {
                t.capacity() * std::mem::size_of::<Vec<Entry>>()
                    + t.iter()
                        .map(|b| b.capacity() * std::mem::size_of::<Entry>())
                        .sum::<usize>()
            })
            .sum();
        buckets + self.ones.capacity() * 8 + self.probes.capacity() * 8
    }

    #[inline]
    fn key(&self, j: usize, code: u128) -> usize {
        ((code >> self.offsets[j]) & ((1u128 << self.bits[j]) - 1)) as usize
    }

    /// Files location `id` under `code`.
    pub(crate) fn insert(&mut self, id: u32, code: u128) {
        for j in 0..self.bits.len() {
            let key = self.key(j, code);
            self.tables[j][key].push(Entry {
                lo: code as u64,
                hi: (code >> 64) as u32,
                id,
            });
        }
        for (b, ones) in self.ones.iter_mut().enumerate() {
            *ones += (code >> b & 1) as u64;
        }
        self.len += 1;
    }

    /// Files every `(id, code)` of `codes`, in their order: the index [`Mih::insert`] one
    /// by one would build, but with each bucket allocated once at its final size instead of
    /// growing (the bulk of a rebuild's time at a million locations).
    pub(crate) fn insert_all(&mut self, codes: &[(u32, u128)]) {
        let mut counts = Vec::new();
        for j in 0..self.bits.len() {
            counts.clear();
            counts.resize(self.tables[j].len(), 0usize);
            for &(_, code) in codes {
                counts[self.key(j, code)] += 1;
            }
            for (bucket, &n) in self.tables[j].iter_mut().zip(&counts) {
                bucket.reserve_exact(n);
            }
            for &(id, code) in codes {
                let key = self.key(j, code);
                self.tables[j][key].push(Entry {
                    lo: code as u64,
                    hi: (code >> 64) as u32,
                    id,
                });
            }
        }
        for &(_, code) in codes {
            let mut rest = code;
            while rest != 0 {
                // A code has `width` bits; like `insert`, count no others.
                if let Some(ones) = self.ones.get_mut(rest.trailing_zeros() as usize) {
                    *ones += 1;
                }
                rest &= rest - 1;
            }
        }
        self.len += codes.len() as u64;
    }

    /// Removes location `id`, filed under `code`. Returns whether it was there.
    pub(crate) fn remove(&mut self, id: u32, code: u128) -> bool {
        let mut found = true;
        for j in 0..self.bits.len() {
            let key = self.key(j, code);
            let bucket = &mut self.tables[j][key];
            match bucket.iter().position(|e| e.id == id) {
                Some(k) => {
                    bucket.swap_remove(k);
                }
                None => found = false,
            }
        }
        if found {
            for (b, ones) in self.ones.iter_mut().enumerate() {
                *ones -= (code >> b & 1) as u64;
            }
            self.len -= 1;
        }
        found
    }

    /// The sum of the Hamming distances from `q` to every location, exactly.
    pub(crate) fn distance_sum(&self, q: u128) -> u64 {
        self.ones
            .iter()
            .enumerate()
            .map(|(b, &ones)| {
                if q >> b & 1 == 1 {
                    self.len - ones
                } else {
                    ones
                }
            })
            .sum()
    }

    /// Reports to `nb` every location within `r` of `q` (in no particular order) and, if
    /// `two` is given, finds the two nearest locations. Gives up with [`Outcome::OverBudget`] once the two-nearest search would visit
    /// more than `budget` buckets.
    pub(crate) fn search(
        &self,
        q: u128,
        r: u32,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        budget: u64,
    ) -> Outcome {
        #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
        if has_popcnt() {
            // SAFETY: `search_popcnt` only requires the `popcnt` target feature, which
            // `has_popcnt` has just confirmed at run time.
            return unsafe { self.search_popcnt(q, r, nb, two, budget) };
        }
        self.search_body(q, r, nb, two, budget)
    }

    /// [`Mih::search`] compiled with `popcnt`: every candidate costs m + 1 popcounts of a
    /// 128-bit word, which without the instruction are a dozen operations each.
    #[cfg(any(target_arch = "x86", target_arch = "x86_64"))]
    #[target_feature(enable = "popcnt")]
    fn search_popcnt(
        &self,
        q: u128,
        r: u32,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        budget: u64,
    ) -> Outcome {
        self.search_body(q, r, nb, two, budget)
    }

    #[inline(always)]
    fn search_body(
        &self,
        q: u128,
        r: u32,
        nb: &mut Vec<(u32, f64)>,
        mut two: Option<&mut TwoNearest>,
        budget: u64,
    ) -> Outcome {
        let m = self.bits.len() as u32;
        let last = self.probes.len() as u32;
        let mut k = 0u32;
        loop {
            if k >= last {
                // Every location has been visited.
                return Outcome::Done;
            }
            if k > r {
                match two.as_deref() {
                    None => return Outcome::Done,
                    Some(t) => {
                        // Every location not visited yet lies at k or farther: the two
                        // nearest are known once the second is nearer than k, or at k with
                        // the nearest nearer (a location at k could only tie the second,
                        // which keeps its distance; a tie with the nearest could change
                        // which location is nearest).
                        let found = t.result();
                        let kf = f64::from(k);
                        if let (Some((_, d1)), Some(d2)) = (found.nearest, found.second)
                            && (d2 < kf || (d2 == kf && d1 < kf))
                        {
                            return Outcome::Done;
                        }
                        if self.probes[k as usize] > budget {
                            return Outcome::OverBudget;
                        }
                    }
                }
            }
            let (j, w) = ((k % m) as usize, k / m);
            let b = self.bits[j];
            if w <= b {
                let base = self.key(j, q);
                let table = &self.tables[j];
                let mut masks = Masks::new(b, w);
                let mut keys = [0usize; BATCH];
                loop {
                    let mut len = 0;
                    for (slot, mask) in keys.iter_mut().zip(masks.by_ref()) {
                        *slot = base ^ mask;
                        len += 1;
                    }
                    if len == 0 {
                        break;
                    }
                    let keys = &keys[..len];
                    for &key in keys {
                        prefetch(std::ptr::from_ref(&table[key]));
                    }
                    for &key in keys {
                        // The first lines of every bucket: a bucket of a large memory spans
                        // several (four entries each), and the hardware prefetcher only
                        // follows a bucket once its first misses have been paid one by one.
                        for e in table[key]
                            .iter()
                            .step_by(ENTRIES_PER_LINE)
                            .take(PREFETCH_LINES)
                        {
                            prefetch(std::ptr::from_ref(e));
                        }
                    }
                    for &key in keys {
                        for e in &table[key] {
                            self.verify(e, q, r, j, k, nb, two.as_deref_mut());
                        }
                    }
                }
            }
            k += 1;
        }
    }

    /// Reports entry `e`, visited by probe `k` of table `j`, unless an earlier probe has
    /// visited it (the probe `min_i (m·d_i + i)` takes it).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn verify(
        &self,
        e: &Entry,
        q: u128,
        r: u32,
        j: usize,
        k: u32,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
    ) {
        let x = e.code() ^ q;
        let d = x.count_ones();
        // Most entries lie beyond both the radius and the second nearest found so far: they
        // change nothing, wherever else they are visited.
        let threshold = match &two {
            Some(t) => r.max(t.bound_bits()),
            None => r,
        };
        if d > threshold {
            return;
        }
        let m = self.bits.len();
        for i in 0..m {
            if i != j && m as u32 * self.masked(i, x).count_ones() + (i as u32) < k {
                return;
            }
        }
        let df = f64::from(d);
        if d <= r {
            nb.push((e.id, df));
        }
        if let Some(t) = two {
            t.consider(e.id, df);
        }
    }

    #[inline]
    fn masked(&self, j: usize, x: u128) -> u128 {
        (x >> self.offsets[j]) & ((1u128 << self.bits[j]) - 1)
    }
}

/// Every `b`-bit mask of exactly `w` ones (Gosper's hack), `w ≤ b ≤ 32`, in increasing
/// order. An iterator rather than a callback, so that it inlines into the `popcnt` build of
/// the search (a closure would be compiled without the feature).
struct Masks {
    next: u64,
    limit: u64,
    done: bool,
}

impl Masks {
    #[inline(always)]
    fn new(b: u32, w: u32) -> Self {
        Self {
            next: (1u64 << w) - 1,
            limit: 1u64 << b,
            done: w > b,
        }
    }
}

impl Iterator for Masks {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.done || self.next >= self.limit {
            return None;
        }
        let x = self.next;
        if x == 0 {
            self.done = true;
        } else {
            // c is the lowest set bit: dividing by it is a shift.
            let c = x & x.wrapping_neg();
            let r = x + c;
            self.next = ((r ^ x) >> (2 + c.trailing_zeros())) | r;
        }
        Some(x as usize)
    }
}

/// Asks the CPU to bring the cache line at `p` closer (a hint: never faults).
#[inline(always)]
fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch is a hint that never dereferences or faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast::<i8>());
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// C(n, k), saturating.
fn binomial(n: u32, k: u32) -> u64 {
    if k > n {
        return 0;
    }
    let k = k.min(n - k);
    let mut c = 1u64;
    for i in 0..k {
        c = c.saturating_mul(u64::from(n - i)) / u64::from(i + 1);
    }
    c
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use super::*;
    use proptest::prelude::*;

    #[test]
    fn masks_of_each_weight_are_all_and_distinct() {
        for b in 0..=10u32 {
            for w in 0..=b {
                let mut seen: Vec<usize> = Masks::new(b, w).collect();
                assert_eq!(seen.len() as u64, binomial(b, w), "b {b} w {w}");
                assert!(seen.iter().all(|&m| m < 1 << b && m.count_ones() == w));
                seen.sort_unstable();
                seen.dedup();
                assert_eq!(seen.len() as u64, binomial(b, w));
            }
        }
    }

    fn brute(codes: &[(u32, u128)], q: u128, r: u32) -> (Vec<(u32, f64)>, TwoNearest) {
        let mut two = TwoNearest::default();
        let mut nb = Vec::new();
        for &(id, c) in codes {
            let d = (c ^ q).count_ones();
            if d <= r {
                nb.push((id, f64::from(d)));
            }
            two.consider(id, f64::from(d));
        }
        nb.sort_by_key(|e| e.0);
        (nb, two)
    }

    fn codes() -> impl Strategy<Value = (u32, Vec<u128>)> {
        (1u32..=MAX_WIDTH).prop_flat_map(|width| {
            let mask = (1u128 << width) - 1;
            // Clustered: a few centres and codes a few bits from them, so that buckets
            // fill up and many distances tie; plus uniform codes.
            let centres = proptest::collection::vec(any::<u128>(), 1..6);
            let flips = proptest::collection::vec(
                (any::<prop::sample::Index>(), any::<u128>(), 0u32..4),
                0..300,
            );
            (Just(width), centres, flips).prop_map(move |(w, centres, flips)| {
                let codes = flips
                    .into_iter()
                    .map(|(c, noise, k)| {
                        let mut x = centres[c.index(centres.len())];
                        let mut n = noise;
                        for _ in 0..k {
                            x ^= 1u128 << (n % u128::from(w)) as u32;
                            n /= 131;
                        }
                        x & mask
                    })
                    .collect();
                (w, codes)
            })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        /// The neighbourhood and the two nearest equal brute force's for any width, number
        /// of substrings and radius, through insertions, moves and removals.
        #[test]
        fn search_equals_brute_force_through_inserts_moves_and_removals_built_either_way(
            (width, raw) in codes(),
            m in 1u32..12,
            moves in proptest::collection::vec((any::<prop::sample::Index>(), any::<prop::sample::Index>()), 0..60),
            removals in 0usize..20,
            queries in proptest::collection::vec(any::<prop::sample::Index>(), 1..8),
            noise in any::<u128>(),
            r in 0u32..40,
            bulk in any::<bool>(),
        ) {
            let mut index = Mih::with_substrings(width, m);
            let mut codes: Vec<(u32, u128)> = raw.iter().enumerate().map(|(i, &c)| (i as u32, c)).collect();
            // Filed in one batch (a rebuild) or one by one (writes): the same index.
            if bulk {
                index.insert_all(&codes);
            } else {
                for &(id, c) in &codes {
                    index.insert(id, c);
                }
            }
            for (a, b) in &moves {
                if codes.is_empty() { break; }
                let (k, to) = (a.index(codes.len()), b.index(codes.len()));
                let (id, old) = codes[k];
                let new = codes[to].1 ^ (noise & 0b101);
                let new = new & ((1u128 << width) - 1);
                prop_assert!(index.remove(id, old));
                index.insert(id, new);
                codes[k].1 = new;
            }
            for _ in 0..removals.min(codes.len()) {
                let (id, c) = codes.pop().unwrap();
                prop_assert!(index.remove(id, c));
                prop_assert!(!index.remove(id, c));
            }
            for qi in &queries {
                let q = if codes.is_empty() { noise } else { codes[qi.index(codes.len())].1 ^ (noise >> 64 & 0xff) };
                let q = q & ((1u128 << width) - 1);
                let (want_nb, want_two) = brute(&codes, q, r);
                let mut nb = Vec::new();
                let mut two = TwoNearest::default();
                let outcome = index.search(q, r, &mut nb, Some(&mut two), u64::MAX);
                prop_assert_eq!(outcome, Outcome::Done);
                nb.sort_by_key(|e| e.0);
                prop_assert_eq!(&nb, &want_nb);
                prop_assert_eq!(two.result(), want_two.result());
                let mut only = Vec::new();
                index.search(q, r, &mut only, None, 0);
                only.sort_by_key(|e| e.0);
                prop_assert_eq!(&only, &want_nb);
                let sum: u64 = codes.iter().map(|&(_, c)| u64::from((c ^ q).count_ones())).sum();
                prop_assert_eq!(index.distance_sum(q), sum);
            }
        }
    }

    #[test]
    fn a_small_budget_gives_up_the_nearest_search_but_not_the_neighbourhood() {
        let mut index = Mih::with_substrings(64, 4);
        index.insert(0, 0);
        index.insert(1, u128::from(u64::MAX));
        let mut nb = Vec::new();
        let mut two = TwoNearest::default();
        let outcome = index.search(0, 2, &mut nb, Some(&mut two), 10);
        assert_eq!(outcome, Outcome::OverBudget);
        let outcome = index.search(0, 2, &mut nb, None, 10);
        assert_eq!(outcome, Outcome::Done);
    }

    #[test]
    fn substrings_follow_the_capacity() {
        assert_eq!(Mih::new(72, 1_000_000).substrings(), 4);
        // Ten million 72-bit codes stay in four 18-bit substrings: three of 24 bits would
        // probe 4 951 buckets at a radius of 10 instead of 535 (~40 locations each) and hold
        // 1.2 GB of bucket headers, for about the same search cost.
        assert_eq!(Mih::new(72, 10_000_000).substrings(), 4);
        assert_eq!(Mih::new(72, 10_000).substrings(), 6);
        assert_eq!(Mih::new(12, 10).substrings(), 2);
        assert_eq!(Mih::new(96, 1 << 16).substrings(), 6);
    }
}
