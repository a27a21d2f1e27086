//! Sum-code mode: each value is a thermometer code of its level (q ones, then zeros), the
//! distance is Hamming — which for thermometer codes is the L1 distance of the levels, so
//! the mode computes in levels (the bit-vector reference in `reference.rs` proves the
//! answers equal) — and the read is the per-bit mean summed per field (the mean level) or
//! the per-bit majority.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::{
    Buffers, Ctx, Datum, Query, Representation, level_step, levels_at, update_levels_datum,
};
use crate::engine::config::{MemoryConfig, Read};
use crate::engine::index::{KdTree, LevelSums, Manhattan, TwoNearest};
use crate::engine::quant::{Codec, ValueError};
use crate::engine::state::{DATUM_FIELDS, MAX_JOINTS};
use crate::engine::store::Data;

/// Sum-code mode with its k-d tree over the joint levels and the per-joint level sums that
/// give the exact average distance.
#[derive(Debug, Clone)]
pub(crate) struct SumCode {
    /// `None` if a stored level lies outside the tree's root cell (not reachable with
    /// validated snapshots): every query then scans.
    index: Option<(KdTree<Manhattan>, LevelSums)>,
    levels: [u32; MAX_JOINTS],
    /// The memory's joints: what the distances look at.
    joints: usize,
}

impl SumCode {
    pub(super) fn new(codec: &Codec) -> Self {
        let levels: [u32; MAX_JOINTS] = std::array::from_fn(|f| codec.levels[f]);
        Self {
            index: Some(Self::empty(&levels, codec.joints)),
            levels,
            joints: codec.joints,
        }
    }

    /// The tree's root cell: every level of every joint.
    fn cell(levels: &[u32; MAX_JOINTS]) -> ([u16; MAX_JOINTS], [u16; MAX_JOINTS]) {
        (
            [0; MAX_JOINTS],
            levels.map(|l| l.min(u32::from(u16::MAX)) as u16),
        )
    }

    fn empty(levels: &[u32; MAX_JOINTS], joints: usize) -> (KdTree<Manhattan>, LevelSums) {
        let (lo, hi) = Self::cell(levels);
        (
            KdTree::<Manhattan>::new(lo, hi).with_dims(joints),
            LevelSums::new(levels),
        )
    }
}

impl Representation for SumCode {
    fn gain_from_unrounded_level(&self, _local: bool) -> bool {
        true
    }

    fn encode(&self, codec: &Codec, joints: &[f64; MAX_JOINTS]) -> Result<Query, ValueError> {
        let q = codec.joint_levels(joints)?;
        Ok(Query::Levels(q, codec.pack(&q)))
    }

    fn position(&self, ctx: Ctx<'_>, i: usize) -> Query {
        let q = levels_at(ctx.store, i);
        Query::Levels(q, ctx.codec.pack(&q))
    }

    #[inline]
    fn distance(&self, ctx: Ctx<'_>, query: &Query, i: usize) -> f64 {
        let Query::Levels(q, _) = query else {
            // A query is always built in the representation of the memory's mode.
            return f64::INFINITY;
        };
        let mut s = 0u32;
        if let crate::engine::store::Addresses::Levels(cols) = &ctx.store.addr {
            for f in 0..ctx.codec.joints {
                s += u32::from(cols[f][i].abs_diff(q[f]));
            }
        }
        f64::from(s)
    }

    fn step_distance(&self, codec: &Codec, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64 {
        level_step(codec, a, b)
    }

    fn search(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        with_sum: bool,
    ) -> Option<f64> {
        let (Some((tree, sums)), Query::Levels(q, _)) = (&self.index, query) else {
            return None;
        };
        tree.search(q, ctx.config.radius, nb, two);
        // Exact: an integer below 2^53 (at most 2^32 locations × 6 × 65535 levels).
        Some(if with_sum {
            sums.distance_sum(q) as f64
        } else {
            0.0
        })
    }

    /// From the k-d tree of the levels (the L1 distance of the levels is the mode's own),
    /// or one pass over every location with `scan` or without a tree; in location order.
    fn within_reach(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        reach: f64,
        scan: bool,
        out: &mut Vec<(u32, f64)>,
    ) -> bool {
        out.clear();
        let Query::Levels(q, _) = query else {
            return false;
        };
        match self.index.as_ref().filter(|_| !scan) {
            Some((tree, _)) => {
                tree.search(q, reach, out, None);
                out.sort_unstable_by_key(|m| m.0);
            }
            None => super::scan_within(self, ctx, query, reach, out),
        }
        true
    }

    fn rebuild(&mut self, ctx: Ctx<'_>) {
        let mut sums = LevelSums::new(&self.levels);
        self.index = None;
        let points: Vec<_> = (0..ctx.store.len())
            .map(|i| (i as u32, levels_at(ctx.store, i)))
            .collect();
        for (_, q) in &points {
            sums.update(q, true);
        }
        // A level outside the tree's cell (not reachable with validated snapshots): scan.
        let (lo, hi) = Self::cell(&self.levels);
        self.index =
            KdTree::from_points(lo, hi, points).map(|tree| (tree.with_dims(self.joints), sums));
    }

    fn index(&mut self, _ctx: Ctx<'_>, i: usize, position: &Query, old: Option<&Query>) {
        let (Some((tree, sums)), Query::Levels(q, _)) = (&mut self.index, position) else {
            return;
        };
        let id = i as u32;
        let mut lost = false;
        if let Some(Query::Levels(o, _)) = old {
            lost |= !tree.remove(id, o);
            sums.update(o, false);
        }
        if tree.contains(q) {
            tree.insert(id, *q);
            sums.update(q, true);
        } else {
            lost = true;
        }
        if lost {
            // Not reachable with validated positions; if it were, scanning stays exact.
            self.index = None;
        }
    }

    fn combine(
        &self,
        ctx: Ctx<'_>,
        nb: &[(u32, f64)],
        buffers: Buffers<'_>,
    ) -> [f64; DATUM_FIELDS] {
        let n = nb.len();
        let codec = ctx.codec;
        let mut out = [0.0; DATUM_FIELDS];
        match &ctx.store.data {
            Data::Levels(rows) => {
                for (f, o) in out.iter_mut().enumerate() {
                    if !codec.used(f) {
                        // A joint slot past the memory's joints: zero, as every datum has it.
                        continue;
                    }
                    let level = match ctx.config.read {
                        Read::Mean => {
                            let sum: u64 = nb
                                .iter()
                                .map(|&(i, _)| u64::from(rows[i as usize][f]))
                                .sum();
                            sum as f64 / n as f64
                        }
                        Read::Majority => {
                            let buf = &mut *buffers.levels;
                            buf.clear();
                            buf.extend(nb.iter().map(|&(i, _)| rows[i as usize][f]));
                            f64::from(upper_median(buf))
                        }
                    };
                    *o = codec.value(f, level);
                }
            }
            Data::Counters { stride, counters } => {
                let mut offset = 0;
                for (f, o) in out.iter_mut().enumerate() {
                    let l = codec.sum_width(f);
                    let level = match ctx.config.read {
                        // Each location's counters are non-increasing along a thermometer
                        // field (every write adds +1 below its level and −1 from it on, and
                        // saturation preserves order), so the bits with a positive counter
                        // form a thermometer code whose level is a partition point.
                        Read::Mean => {
                            let total: usize = nb
                                .iter()
                                .map(|&(i, _)| {
                                    let start = i as usize * stride + offset;
                                    counters[start..start + l].partition_point(|&c| c > 0)
                                })
                                .sum();
                            total as f64 / n as f64
                        }
                        // The sum over the neighbourhood is non-increasing too.
                        Read::Majority => {
                            let sums = &mut *buffers.sums;
                            sums.clear();
                            sums.resize(l, 0);
                            for &(i, _) in nb {
                                let start = i as usize * stride + offset;
                                for (s, &c) in sums.iter_mut().zip(&counters[start..start + l]) {
                                    *s += i32::from(c);
                                }
                            }
                            sums.partition_point(|&s| s > 0) as f64
                        }
                    };
                    offset += l;
                    *o = codec.value(f, level);
                }
            }
            // A levels mode never stores reals.
            Data::Real(_) => {}
        }
        out
    }

    fn random_near(&self, ctx: Ctx<'_>, rng: &mut ChaCha8Rng, query: &Query) -> Query {
        let Query::Levels(mut q, _) = *query else {
            return *query;
        };
        let max_steps = ctx.config.radius.floor() as u32;
        if max_steps == 0 {
            return *query;
        }
        let steps = rng.random_range(1..=max_steps);
        for _ in 0..steps {
            let f = rng.random_range(0..ctx.codec.joints);
            let top = (ctx.codec.levels[f] - 1) as u16;
            let up = rng.random_bool(0.5);
            q[f] = match (up, q[f]) {
                (true, x) if x < top => x + 1,
                (false, 0) => 1,
                (false, x) => x - 1,
                (true, x) => x - 1,
            };
        }
        Query::Levels(q, ctx.codec.pack(&q))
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
            |f| codec.sum_width(f),
            |_, q, b| b < q,
        );
        // The datum overwrites (or is counted into) every active location.
        true
    }

    fn heap_bytes(&self) -> usize {
        self.index.as_ref().map_or(0, |(tree, _)| tree.heap_bytes())
    }
}

/// The element at sorted-descending position `n / 2`: the level of a per-bit majority of
/// thermometer codes (bit b is set iff more than half the codes have a level above b).
fn upper_median(levels: &mut [u16]) -> u16 {
    let n = levels.len();
    if n == 0 {
        return 0;
    }
    let k = n / 2;
    let (_, x, _) = levels.select_nth_unstable_by(k, |a, b| b.cmp(a));
    *x
}
#[cfg(test)]
impl SumCode {
    /// Whether the searches have the k-d tree (else every one is a scan).
    pub(super) fn indexed(&self) -> bool {
        self.index.is_some()
    }
}
