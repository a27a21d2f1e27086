//! Binary mode: each value is quantised to a level and written in natural binary at a fixed
//! width, the distance is Hamming over the packed joint codes, and the read is the per-bit
//! majority of the neighbourhood (a tie reads 0), decoded.
//!
//! The neighbourhood comes from a multi-index hash of the packed codes ([`Mih`]) when that
//! visits fewer buckets than a popcount scan of every location would cost, and from the
//! scan otherwise: a small memory, or a radius so large that the pigeonhole bound leaves
//! most of the code space to probe (see [`Binary::uses_index`]). Both give the same
//! answers, bit for bit; the average distance to all locations comes from per-bit counts
//! with the index and from the scan's sum without.
//!
//! Beside it a k-d tree of the levels under L1 answers the fallback of the read with a gain
//! ([`Representation::nearest_intact`]), which looks along the joints, not in bits.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::mih::{MAX_WIDTH, Mih, Outcome};
use super::{
    Buffers, Ctx, Datum, Query, Representation, level_step, levels_at, update_levels_datum,
};
use crate::engine::config::MemoryConfig;
use crate::engine::index::{KdTree, Manhattan, TwoNearest};
use crate::engine::popcount::{self, Visit};
use crate::engine::quant::{Codec, ValueError};
use crate::engine::state::{DATUM_FIELDS, MAX_JOINTS};
use crate::engine::store::{Addresses, Data};

/// Binary mode with the packed natural-binary address of every location.
#[derive(Debug, Clone)]
pub(crate) struct Binary {
    /// The packed address of each location, low and high 64 bits as two columns (the second
    /// empty for addresses of at most 64 bits). Derived from the stored levels.
    packed: [Vec<u64>; 2],
    /// Whether addresses are wider than 64 bits.
    wide: bool,
    /// The multi-index over the packed codes; `None` below [`INDEX_MIN_CAPACITY`] or if it
    /// lost a location (not reachable: every location is filed once), and the scan answers.
    mih: Option<Mih>,
    /// The locations' levels in a k-d tree under L1, for the fallback of the read with a
    /// gain ([`Representation::nearest_intact`]: the nearest along the joints of the
    /// intact locations); `None` below [`INDEX_MIN_CAPACITY`] (its upkeep, 0.2–0.3 µs per
    /// reallocation, buys little over a scan of a few thousand locations) or if a stored
    /// level lies outside its root cell (not reachable with validated fields), and that
    /// fallback scans.
    tree: Option<KdTree<Manhattan>>,
    /// Levels per joint: the tree's root cell.
    levels: [u16; MAX_JOINTS],
    width: u32,
    capacity: u32,
    /// Use the index whatever it costs (for the tests of the index inside a memory).
    always_index: bool,
}

/// Memories of a smaller capacity keep no index: the scan of a full one is faster.
pub(crate) const INDEX_MIN_CAPACITY: u32 = 2048;

/// Cost of visiting one bucket of the index, in units of one location of the popcount scan
/// (about 0.7 ns on the machine of BENCHMARKS.md): its header and its entries are two
/// cache misses once the memory outgrows the cache, prefetched a batch at a time.
/// Calibrated there with the `sdm-bench engine` workload from 10k to 300k locations (the
/// index answers a write faster than the scan from a few thousand locations, a prediction
/// from about 15 000).
const PROBE_COST: f64 = 30.0;
/// Cost of an entry of a visited bucket, in the same units (one 128-bit popcount, mostly).
const CANDIDATE_COST: f64 = 6.0;
/// A search that also needs the two nearest locations continues beyond the radius until
/// the second nearest is found: its cost is taken as this many times the radius search's.
const NEAREST_FACTOR: f64 = 5.0;

impl Binary {
    pub(super) fn new(config: &MemoryConfig, codec: &Codec) -> Self {
        let width = codec.address_width();
        let levels = std::array::from_fn(|f| codec.levels[f].min(u32::from(u16::MAX)) as u16);
        Self {
            packed: Default::default(),
            wide: width > 64,
            mih: (config.capacity >= INDEX_MIN_CAPACITY && width <= MAX_WIDTH)
                .then(|| Mih::new(width, config.capacity)),
            tree: (config.capacity >= INDEX_MIN_CAPACITY)
                .then(|| KdTree::new([0; MAX_JOINTS], levels).with_dims(codec.joints)),
            levels,
            width,
            capacity: config.capacity,
            always_index: false,
        }
    }

    /// Answers every search from the index and the fallback from the tree, however small
    /// the memory or large the radius (both are built by the next rebuild).
    #[cfg(test)]
    pub(crate) fn always_index(&mut self) {
        self.always_index = true;
    }

    /// Whether this memory keeps a k-d tree for the fallback.
    fn keeps_tree(&self) -> bool {
        self.capacity >= INDEX_MIN_CAPACITY || self.always_index
    }

    /// Whether this memory keeps an index.
    fn indexed(&self) -> bool {
        // Validated fields have at most 65 535 levels: codes are never wider than the index.
        (self.capacity >= INDEX_MIN_CAPACITY || self.always_index) && self.width <= MAX_WIDTH
    }

    /// Whether a search of radius `r` over `n` locations (with the two nearest when
    /// `nearest`) is cheaper in the index than in the scan: the buckets probes `0..=r`
    /// visit, each with about as many entries as the memory holds per bucket, against one
    /// unit per location. With the default fields (72-bit codes) at a radius of 10 bits the
    /// index answers writes from about 2 500 locations and predictions from about 20 000;
    /// a full memory of a million locations answers writes from it up to a radius of 19
    /// bits and predictions up to 14. Beyond, the scan is the faster exact answer.
    pub(crate) fn uses_index(&self, mih: &Mih, n: usize, r: u32, nearest: bool) -> bool {
        if self.always_index {
            return true;
        }
        let factor = if nearest { NEAREST_FACTOR } else { 1.0 };
        factor * mih.probes_within(r) as f64 * self.bucket_cost(mih) < n as f64
    }

    /// The cost of one bucket visit, in scan units per location.
    fn bucket_cost(&self, mih: &Mih) -> f64 {
        PROBE_COST + CANDIDATE_COST * mih.mean_bucket()
    }

    #[inline]
    fn code(&self, id: u32) -> u128 {
        let i = id as usize;
        let lo = u128::from(self.packed[0][i]);
        match self.packed[1].get(i) {
            Some(&hi) => lo | u128::from(hi) << 64,
            None => lo,
        }
    }

    /// One pass over the packed words with the popcount kernel. Returns the sum of all
    /// distances (exact integers).
    fn scan(
        &self,
        radius: f64,
        word: u128,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
    ) -> u64 {
        let mut v = BinaryVisit {
            // Distances are integers: d ≤ r ⟺ d ≤ ⌊r⌋ (saturating for huge radii).
            r: radius.floor() as u32,
            nb,
            two,
        };
        let [lo, hi] = &self.packed;
        popcount::scan_packed(lo, hi, [word as u64, (word >> 64) as u64], &mut v)
    }
}

impl Representation for Binary {
    fn encode(&self, codec: &Codec, joints: &[f64; MAX_JOINTS]) -> Result<Query, ValueError> {
        let q = codec.joint_levels(joints)?;
        Ok(Query::Levels(q, codec.pack(&q)))
    }

    fn position(&self, ctx: Ctx<'_>, i: usize) -> Query {
        let q = levels_at(ctx.store, i);
        Query::Levels(q, ctx.codec.pack(&q))
    }

    /// The oracle packs the stored levels afresh: independent of the packed cache.
    #[inline]
    fn distance(&self, ctx: Ctx<'_>, query: &Query, i: usize) -> f64 {
        let Query::Levels(_, word) = query else {
            // A query is always built in the representation of the memory's mode.
            return f64::INFINITY;
        };
        let levels = levels_at(ctx.store, i);
        f64::from((ctx.codec.pack(&levels) ^ word).count_ones())
    }

    fn step_distance(&self, codec: &Codec, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64 {
        level_step(codec, a, b)
    }

    fn search(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        mut two: Option<&mut TwoNearest>,
        with_sum: bool,
    ) -> Option<f64> {
        let Query::Levels(_, word) = *query else {
            return None;
        };
        let n = ctx.store.len();
        // Distances are integers: d ≤ r ⟺ d ≤ ⌊r⌋ (saturating for huge radii).
        let r = ctx.config.radius.floor() as u32;
        if let Some(mih) = &self.mih
            && self.uses_index(mih, n, r, two.is_some())
        {
            // The search for the two nearest beyond the radius stops where it would cost
            // more than the scan (which then answers: at worst twice the scan's time).
            let budget = if self.always_index {
                u64::MAX
            } else {
                (n as f64 / self.bucket_cost(mih)) as u64
            };
            match mih.search(word, r, nb, two.as_deref_mut(), budget) {
                Outcome::Done => {
                    return Some(if with_sum {
                        mih.distance_sum(word) as f64
                    } else {
                        0.0
                    });
                }
                Outcome::OverBudget => {
                    nb.clear();
                    if let Some(t) = two.as_deref_mut() {
                        *t = TwoNearest::default();
                    }
                }
            }
        }
        Some(self.scan(ctx.config.radius, word, nb, two) as f64)
    }

    fn rebuild(&mut self, ctx: Ctx<'_>) {
        let n = ctx.store.len();
        let mut lo = Vec::with_capacity(n);
        let mut hi = Vec::with_capacity(if self.wide { n } else { 0 });
        let keeps_tree = self.keeps_tree();
        let mut points = Vec::with_capacity(if keeps_tree { n } else { 0 });
        for i in 0..n {
            let levels = levels_at(ctx.store, i);
            let word = ctx.codec.pack(&levels);
            lo.push(word as u64);
            if self.wide {
                hi.push((word >> 64) as u64);
            }
            if keeps_tree {
                points.push((i as u32, levels));
            }
        }
        self.packed = [lo, hi];
        // A level outside the cell is not reachable with validated snapshots; the fallback
        // then scans.
        self.tree = keeps_tree
            .then(|| {
                KdTree::from_points([0; MAX_JOINTS], self.levels, points)
                    .map(|t| t.with_dims(ctx.codec.joints))
            })
            .flatten();
        self.mih = self.indexed().then(|| {
            let mut mih = Mih::new(self.width, self.capacity);
            let codes: Vec<_> = (0..n as u32).map(|i| (i, self.code(i))).collect();
            mih.insert_all(&codes);
            mih
        });
    }

    fn index(&mut self, _ctx: Ctx<'_>, i: usize, position: &Query, old: Option<&Query>) {
        let Query::Levels(levels, word) = *position else {
            return;
        };
        if let Some(tree) = &mut self.tree {
            let kept = match old {
                Some(Query::Levels(was, _)) => tree.remove(i as u32, was),
                _ => true,
            };
            if kept && tree.contains(&levels) {
                tree.insert(i as u32, levels);
            } else {
                // Not reachable with validated positions; the scan stays exact.
                self.tree = None;
            }
        }
        if let Some(mih) = &mut self.mih {
            let kept = match old {
                Some(&Query::Levels(_, was)) => mih.remove(i as u32, was),
                _ => true,
            };
            if kept {
                mih.insert(i as u32, word);
            } else {
                // Not reachable: every location is filed once. The scan stays exact.
                self.mih = None;
            }
        }
        let words = [word as u64, (word >> 64) as u64];
        let columns = if self.wide { 2 } else { 1 };
        for (col, w) in self.packed.iter_mut().zip(words).take(columns) {
            if let Some(x) = col.get_mut(i) {
                *x = w;
            } else {
                col.push(w);
            }
        }
    }

    fn combine(
        &self,
        ctx: Ctx<'_>,
        nb: &[(u32, f64)],
        _buffers: Buffers<'_>,
    ) -> [f64; DATUM_FIELDS] {
        let n = nb.len();
        let codec = ctx.codec;
        let mut out = [0.0; DATUM_FIELDS];
        match &ctx.store.data {
            Data::Levels(rows) => {
                for (f, o) in out.iter_mut().enumerate() {
                    let w = codec.widths[f];
                    let mut level = 0u32;
                    for b in 0..w {
                        let ones = nb
                            .iter()
                            .filter(|&&(i, _)| rows[i as usize][f] >> b & 1 == 1)
                            .count();
                        if 2 * ones > n {
                            level |= 1 << b;
                        }
                    }
                    *o = codec.value(f, f64::from(level.min(codec.levels[f] - 1)));
                }
            }
            Data::Counters { stride, counters } => {
                let mut offset = 0;
                for (f, o) in out.iter_mut().enumerate() {
                    let w = codec.widths[f] as usize;
                    let mut level = 0u32;
                    for b in 0..w {
                        let sum: i32 = nb
                            .iter()
                            .map(|&(i, _)| i32::from(counters[i as usize * stride + offset + b]))
                            .sum();
                        if sum > 0 {
                            level |= 1 << b;
                        }
                    }
                    offset += w;
                    *o = codec.value(f, f64::from(level.min(codec.levels[f] - 1)));
                }
            }
            // A levels mode never stores reals.
            Data::Real(_) => {}
        }
        out
    }

    /// The mean of the members' datum levels, decoded: a per-bit majority of different
    /// natural-binary codes is no value between them (of two members it is their bitwise
    /// AND — 3027 and 3032 read 3024 and, across a power of two, 1023 and 1024 read 0), so
    /// the read that combines one member per sequence averages what they hold.
    fn combine_gain(
        &self,
        ctx: Ctx<'_>,
        nb: &[(u32, f64)],
        _buffers: Buffers<'_>,
    ) -> [f64; DATUM_FIELDS] {
        let n = nb.len().max(1) as f64;
        std::array::from_fn(|f| {
            let sum: u32 = nb
                .iter()
                .map(|&(i, _)| datum_level(ctx, i as usize, f))
                .sum();
            ctx.codec.value(f, f64::from(sum) / n)
        })
    }

    /// Writing locally, every location holds its own take's step onward and the read
    /// screens its members along the joints, so the unrounded level is as safe as in
    /// sum-code; with the paper's write it is not (see `Memory::apply_gain`).
    fn gain_from_unrounded_level(&self, local: bool) -> bool {
        local
    }

    /// The L1 distance of the levels: Hamming over natural binary says nothing about how
    /// far along the joints a location lies (one level can flip every bit of a field, a
    /// single high bit is hundreds of levels).
    fn phase_distance(&self, ctx: Ctx<'_>, query: &Query, i: usize, d: f64) -> f64 {
        let Query::Levels(q, _) = query else {
            return d;
        };
        let a = levels_at(ctx.store, i);
        f64::from(
            (0..MAX_JOINTS)
                .map(|f| u32::from(q[f].abs_diff(a[f])))
                .sum::<u32>(),
        )
    }

    /// A write overwrites (or counts into) every location within the radius, and a Hamming
    /// ball holds codes hundreds of levels apart: a location can hold the datum of a
    /// transition elsewhere on the path.
    fn screens_foreign_data(&self) -> bool {
        true
    }

    fn held_motion(&self, ctx: Ctx<'_>, i: usize) -> Option<[f64; MAX_JOINTS]> {
        // Counters decode field by field here, as `held_step` reads them.
        let a = levels_at(ctx.store, i);
        Some(std::array::from_fn(|f| {
            (f64::from(datum_level(ctx, i, f)) - f64::from(a[f])) * ctx.codec.fields[f].resolution
        }))
    }

    fn held_step(&self, ctx: Ctx<'_>, i: usize) -> f64 {
        let a = levels_at(ctx.store, i);
        f64::from(
            (0..MAX_JOINTS)
                .map(|f| datum_level(ctx, i, f).abs_diff(u32::from(a[f])))
                .sum::<u32>(),
        )
    }

    /// From the k-d tree of the levels: exact and, unlike the pass over every location it
    /// replaces (1.8 ns a location, 1.8 ms at a million), about as fast as a neighbourhood
    /// search wherever intact locations lie near the query. With `scan`, or without a
    /// tree: over the level columns a block at a time (the L1 sums vectorise). Either way
    /// the step held is computed only for a location nearer than the best so far.
    fn nearest_intact(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        limit: f64,
        scan: bool,
    ) -> Option<(u32, f64)> {
        let (Query::Levels(q, _), Addresses::Levels(cols)) = (query, &ctx.store.addr) else {
            return None;
        };
        if let Some(tree) = self.tree.as_ref().filter(|_| !scan) {
            return tree
                .nearest_where(q, |i| self.held_step(ctx, i as usize) <= limit)
                .map(|(i, _)| (i, self.distance(ctx, query, i as usize)));
        }
        let mut best: Option<(u32, usize)> = None;
        level_l1_blocks(cols, q, ctx.store.len(), |start, block| {
            for (k, &p) in block.iter().enumerate() {
                if best.is_none_or(|(b, _)| p < b) && self.held_step(ctx, start + k) <= limit {
                    best = Some((p, start + k));
                }
            }
        });
        best.map(|(_, i)| (i as u32, self.distance(ctx, query, i)))
    }

    /// Writing locally, no location holds a datum from elsewhere, and the Hamming ball,
    /// which does not follow the joints, would have to hold most of the memory to hold
    /// the takes beside the arm (a ball of 60 bits held all 10 000 locations of the
    /// `sdm-bench engine` workload, 562 µs a prediction): the members are read along the
    /// joints, and the ball keeps its other uses (|NB|, the k-fold vote, a write's
    /// activation).
    fn reads_along_joints(&self, local: bool) -> bool {
        local
    }

    /// From the k-d tree of the levels, or (with `scan`, or without a tree) over the
    /// level columns a block at a time, as [`Representation::nearest_intact`].
    fn within_reach(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        reach: f64,
        scan: bool,
        out: &mut Vec<(u32, f64)>,
    ) -> bool {
        out.clear();
        let (Query::Levels(q, _), Addresses::Levels(cols)) = (query, &ctx.store.addr) else {
            return false;
        };
        if let Some(tree) = self.tree.as_ref().filter(|_| !scan) {
            tree.search(q, reach, out, None);
            out.sort_unstable_by_key(|m| m.0);
        } else {
            level_l1_blocks(cols, q, ctx.store.len(), |start, block| {
                out.extend(
                    block
                        .iter()
                        .enumerate()
                        .filter(|&(_, &p)| f64::from(p) <= reach)
                        .map(|(k, _)| ((start + k) as u32, 0.0)),
                );
            });
        }
        for m in out.iter_mut() {
            m.1 = self.distance(ctx, query, m.0 as usize);
        }
        true
    }

    fn random_near(&self, ctx: Ctx<'_>, rng: &mut ChaCha8Rng, query: &Query) -> Query {
        const TRIES: usize = 64;
        let Query::Levels(_, word) = *query else {
            return *query;
        };
        let width = ctx.codec.address_width();
        let max_flips = (ctx.config.radius.floor() as u32).min(width);
        if max_flips == 0 {
            return *query;
        }
        for _ in 0..TRIES {
            let flips = rng.random_range(1..=max_flips);
            let mut mask = 0u128;
            while mask.count_ones() < flips {
                mask |= 1u128 << rng.random_range(0..width);
            }
            if let Some(levels) = ctx.codec.unpack(word ^ mask) {
                return Query::Levels(levels, word ^ mask);
            }
        }
        *query
    }

    fn update_datum(
        &self,
        _config: &MemoryConfig,
        codec: &Codec,
        data: &mut Data,
        i: usize,
        _is_new: bool,
        datum: Datum<'_>,
    ) -> bool {
        update_levels_datum(
            data,
            i,
            datum.levels,
            |f| codec.widths[f] as usize,
            |_, q, b| q >> b & 1 == 1,
        );
        // The datum overwrites (or is counted into) every active location.
        true
    }

    fn heap_bytes(&self) -> usize {
        self.packed.iter().map(|c| c.len() * 8).sum::<usize>()
            + self.mih.as_ref().map_or(0, Mih::heap_bytes)
            + self.tree.as_ref().map_or(0, KdTree::heap_bytes)
    }
}

/// The level location `i` holds in datum field `f` (with counters: the bits whose counter
/// is positive, as the majority read of that location alone), within the field's levels.
fn datum_level(ctx: Ctx<'_>, i: usize, f: usize) -> u32 {
    let codec = ctx.codec;
    let level = match &ctx.store.data {
        Data::Levels(rows) => u32::from(rows[i][f]),
        Data::Counters { stride, counters } => {
            let offset: usize = codec.widths[..f].iter().map(|&w| w as usize).sum();
            let row = &counters[i * stride + offset..];
            (0..codec.widths[f] as usize)
                .filter(|&b| row[b] > 0)
                .fold(0u32, |level, b| level | 1 << b)
        }
        // A levels mode never stores reals.
        Data::Real(_) => 0,
    };
    level.min(codec.levels[f] - 1)
}

/// Collects the scan's finds: the neighbourhood and the two nearest locations.
struct BinaryVisit<'a> {
    r: u32,
    nb: &'a mut Vec<(u32, f64)>,
    two: Option<&'a mut TwoNearest>,
}

impl Visit for BinaryVisit<'_> {
    #[inline]
    fn threshold(&self) -> u32 {
        match &self.two {
            // A location farther than both the radius and the second nearest changes nothing.
            Some(two) => self.r.max(two.bound_bits()),
            None => self.r,
        }
    }

    #[inline]
    fn visit(&mut self, i: usize, d: u32) -> u32 {
        let df = f64::from(d);
        if d <= self.r {
            self.nb.push((i as u32, df));
        }
        if let Some(two) = &mut self.two {
            two.consider(i as u32, df);
        }
        self.threshold()
    }
}

/// Calls `visit(start, block)` with the L1 distances in levels from `q` to the locations
/// `start..start + block.len()` of `n`, a block at a time: the sums over the level columns
/// vectorise.
fn level_l1_blocks(
    cols: &[Vec<u16>; MAX_JOINTS],
    q: &[u16; MAX_JOINTS],
    n: usize,
    mut visit: impl FnMut(usize, &[u32]),
) {
    const BLOCK: usize = 256;
    let mut phase = [0u32; BLOCK];
    for start in (0..n).step_by(BLOCK) {
        let len = BLOCK.min(n - start);
        let block = &mut phase[..len];
        block.fill(0);
        for (col, &qf) in cols.iter().zip(q) {
            for (p, &a) in block.iter_mut().zip(&col[start..start + len]) {
                *p += u32::from(a.abs_diff(qf));
            }
        }
        visit(start, block);
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use proptest::prelude::*;

    use crate::engine::{
        DEFAULT_JOINT_RANGE, Fallback, FieldRange, MeanDistance, Memory, MemoryConfig, Mode,
        PredictOptions, Prediction, Reallocation, State, Storage,
    };

    fn key(p: &Prediction) -> Prediction {
        let mut p = *p;
        p.diagnostics.engine_time = Default::default();
        p
    }

    fn datum(i: usize, joints: [f64; 6]) -> State {
        let t = (i % 100) as f64 / 100.0;
        State::new(
            (i % 3) as u32,
            i as u32,
            joints,
            [0.5 * t, -0.3, 1.0 - t, 90.0 * t, -45.0, 10.0],
        )
    }

    /// Every prediction (with and without the average distance and the fallback) and every
    /// neighbourhood of the index equal the oracle scan's.
    fn assert_same(fast: &mut Memory, oracle: &mut Memory, queries: &[[f64; 6]], at: &str) {
        let options = [
            PredictOptions::default(),
            PredictOptions {
                mean_distance: MeanDistance::Skip,
                fallback: None,
            },
            PredictOptions {
                mean_distance: MeanDistance::Always,
                fallback: Some(Fallback::None),
            },
            PredictOptions {
                mean_distance: MeanDistance::Always,
                fallback: Some(Fallback::Nearest),
            },
        ];
        for q in queries {
            for o in options {
                let a = fast.predict_with(q, o).unwrap();
                let b = oracle.predict_with(q, o).unwrap();
                assert_eq!(key(&a), key(&b), "{at}: {q:?} {o:?}");
            }
            assert_eq!(
                fast.neighbourhood_of(q).unwrap(),
                oracle.neighbourhood_of(q).unwrap(),
                "{at}: {q:?}"
            );
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// A binary memory answering from its multi-index equals the exhaustive scan, bit for
        /// bit, through allocation, random placement, reallocation at capacity (eviction),
        /// snapshot reload and cloning, with single bits or counters, one fold or two.
        #[test]
        fn the_index_answers_like_the_scan_through_eviction_and_reload(
            walk in proptest::collection::vec(proptest::array::uniform6(-3i32..=3), 1..200),
            start in proptest::array::uniform6(-100i32..=100),
            uniform in proptest::collection::vec(proptest::array::uniform6(-185.0f64..=185.0), 0..40),
            capacity in prop_oneof![5u32..60, Just(1000u32)],
            min_active in 1u32..4,
            radius in 0u32..20,
            counters in any::<bool>(),
            lru in any::<bool>(),
            small in any::<bool>(),
            folds in 1u32..3,
            seed in any::<u64>(),
        ) {
            let range = if small { FieldRange::new(-64.0, 64.0, 0.5) } else { DEFAULT_JOINT_RANGE };
            let clamp = |a: [f64; 6]| a.map(|x| x.clamp(range.min, range.max));
            let mut p = start.map(|x| f64::from(x) * 0.5);
            let mut addresses = Vec::new();
            for s in &walk {
                for f in 0..6 {
                    p[f] += f64::from(s[f]) * 0.3;
                }
                p = clamp(p);
                addresses.push(p);
            }
            addresses.extend(uniform.iter().map(|&a| clamp(a)));
            let config = MemoryConfig::builder(Mode::Binary)
                .joint_range(range)
                .radius(f64::from(radius))
                .capacity(capacity)
                .min_active(min_active.min(capacity))
                .reallocation(if lru { Reallocation::LeastRecentlyUsed } else { Reallocation::Random })
                .storage(if counters { Storage::Counters } else { Storage::SingleBit })
                .folds(folds)
                .seed(seed)
                .build()
                .unwrap();
            let mut fast = Memory::new(config.clone()).unwrap();
            fast.always_index();
            let mut oracle = Memory::new(config).unwrap();
            oracle.set_exhaustive(true);
            let queries: Vec<[f64; 6]> = addresses
                .iter()
                .step_by(7)
                .flat_map(|a| [*a, clamp(a.map(|x| x + 0.7)), clamp(a.map(|x| -x))])
                .collect();
            for (i, a) in addresses.iter().enumerate() {
                let d = datum(i, *a);
                prop_assert_eq!(fast.write(a, &d).unwrap(), oracle.write(a, &d).unwrap());
                if i % 25 == 0 {
                    assert_same(&mut fast, &mut oracle, &queries, &format!("write {i}"));
                }
            }
            assert_same(&mut fast, &mut oracle, &queries, "filled");
            let bytes = fast.to_bytes().unwrap();
            prop_assert_eq!(&bytes, &oracle.to_bytes().unwrap());
            let mut reloaded = Memory::from_bytes(&bytes).unwrap();
            reloaded.always_index();
            let mut cloned = fast.clone();
            for (i, a) in addresses.iter().rev().enumerate() {
                let shifted = clamp(a.map(|x| x + 1.1));
                let d = datum(i + 1000, shifted);
                let want = oracle.write(&shifted, &d).unwrap();
                prop_assert_eq!(reloaded.write(&shifted, &d).unwrap(), want);
                prop_assert_eq!(cloned.write(&shifted, &d).unwrap(), want);
            }
            assert_same(&mut reloaded, &mut oracle, &queries, "reloaded");
            assert_same(&mut cloned, &mut oracle, &queries, "cloned");
            prop_assert_eq!(reloaded.to_bytes().unwrap(), oracle.to_bytes().unwrap());
        }
    }

    /// The fallback of the read with a gain, from the k-d tree of the levels, equals the
    /// pass over every location at every limit, and so do the members within reach along
    /// the joints at every reach: on walks that cross and revisit (many ties along the
    /// joints), with data both one step on and far away (locations that fail the screen),
    /// through reallocation.
    #[test]
    fn the_nearest_intact_location_and_the_members_within_reach_from_the_tree_equal_the_scan() {
        use crate::engine::modes::{Modes, Representation as _};
        let config = MemoryConfig::builder(Mode::Binary)
            .joint_range(FieldRange::new(-20.0, 20.0, 0.5))
            .radius(3.0)
            .capacity(1500)
            .seed(7)
            .build()
            .unwrap();
        let mut memory = Memory::new(config).unwrap();
        memory.always_index();
        let mut next = crate::engine::modes::tests::xorshift();
        let mut at = [0.0f64; 6];
        let mut addresses = Vec::new();
        for i in 0..3000 {
            let step: [f64; 6] = std::array::from_fn(|_| (next() % 5) as f64 * 0.5 - 1.0);
            let to = std::array::from_fn(|f| (at[f] + step[f]).clamp(-20.0, 20.0));
            // One datum in ten lies far from its address: a location that fails the screen.
            let held = if i % 10 == 0 { to.map(|x: f64| -x) } else { to };
            memory.write(&at, &datum(i, held)).unwrap();
            addresses.push(at);
            at = to;
        }
        let Modes::Binary(b) = &memory.mode else {
            panic!("a binary memory");
        };
        assert!(b.tree.is_some(), "every level lies in the tree's cell");
        let ctx = memory.ctx();
        let query_of = |q: &[f64; 6]| {
            b.encode(&memory.codec, &crate::engine::state::pad(q))
                .unwrap()
        };
        let (mut asked, mut within) = (0, 0);
        for (k, a) in addresses.iter().enumerate().step_by(37) {
            let shifted = a.map(|x| (x + 0.5 * (k % 3) as f64).clamp(-20.0, 20.0));
            for q in [*a, shifted, a.map(|x| -x)] {
                let query = b
                    .encode(&memory.codec, &crate::engine::state::pad(&q))
                    .unwrap();
                for limit in [0.0, 2.0, 6.0, 20.0, 1e9] {
                    let fast = b.nearest_intact(ctx, &query, limit, false);
                    let scan = b.nearest_intact(ctx, &query, limit, true);
                    assert_eq!(fast, scan, "{q:?} limit {limit}");
                    asked += usize::from(scan.is_some());
                }
                // The members within reach along the joints, as the read of a memory
                // writing locally takes them: the tree's and the scan's are the same.
                for reach in [0.0, 1.0, 4.0, 9.0, 40.0] {
                    let (mut fast, mut scan) = (Vec::new(), Vec::new());
                    assert!(b.within_reach(ctx, &query_of(&q), reach, false, &mut fast));
                    assert!(b.within_reach(ctx, &query_of(&q), reach, true, &mut scan));
                    assert_eq!(fast, scan, "{q:?} reach {reach}");
                    assert!(scan.iter().all(|&(i, d)| {
                        b.phase_distance(ctx, &query_of(&q), i as usize, d) <= reach
                            && d == b.distance(ctx, &query_of(&q), i as usize)
                    }));
                    within += scan.len();
                }
            }
        }
        assert!(asked > 100, "the screen left locations to find: {asked}");
        assert!(within > 1000, "the reaches held locations: {within}");
    }

    /// Without the test switch, a large memory at a small radius uses the index and a radius
    /// that spans most codes falls back to the scan; both answer like the oracle.
    #[test]
    fn the_cost_model_picks_the_index_for_large_memories_and_small_radii() {
        let config = MemoryConfig::builder(Mode::Binary)
            .capacity(1 << 20)
            .build()
            .unwrap();
        let memory = Memory::new(config).unwrap();
        let crate::engine::modes::Modes::Binary(b) = &memory.mode else {
            panic!("a binary memory");
        };
        let Some(mih) = &b.mih else {
            panic!("an index")
        };
        assert!(!b.uses_index(mih, 100, 10, false), "100 locations: scan");
        let full = 1 << 20;
        assert!(
            b.uses_index(mih, full, 10, false),
            "a million locations at 10 bits: index"
        );
        assert!(
            !b.uses_index(mih, full, 40, false),
            "a million locations at 40 bits: scan"
        );
    }
}
