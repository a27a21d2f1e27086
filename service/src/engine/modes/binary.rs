//! Binary mode: each value is quantised to a level and written in natural binary at a fixed
//! width, the distance is Hamming over the packed joint codes, and the read is the per-bit
//! majority of the neighbourhood (a tie reads 0), decoded.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::{
    Buffers, Ctx, Datum, Query, Representation, level_step, levels_at, update_levels_datum,
};
use crate::engine::config::MemoryConfig;
use crate::engine::index::TwoNearest;
use crate::engine::popcount::{self, Visit};
use crate::engine::quant::{Codec, ValueError};
use crate::engine::state::{DATUM_FIELDS, JOINTS};
use crate::engine::store::Data;

/// Binary mode with the packed natural-binary address of every location.
#[derive(Debug, Clone)]
pub(crate) struct Binary {
    /// The packed address of each location, low and high 64 bits as two columns (the second
    /// empty for addresses of at most 64 bits). Derived from the stored levels.
    packed: [Vec<u64>; 2],
    /// Whether addresses are wider than 64 bits.
    wide: bool,
}

impl Binary {
    pub(super) fn new(_config: &MemoryConfig, codec: &Codec) -> Self {
        Self {
            packed: Default::default(),
            wide: codec.address_width() > 64,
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
    fn encode(&self, codec: &Codec, joints: &[f64; JOINTS]) -> Result<Query, ValueError> {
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

    fn step_distance(&self, codec: &Codec, a: &[f64; JOINTS], b: &[f64; JOINTS]) -> f64 {
        level_step(codec, a, b)
    }

    fn search(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        _with_sum: bool,
    ) -> Option<f64> {
        let Query::Levels(_, word) = query else {
            return None;
        };
        Some(self.scan(ctx.config.radius, *word, nb, two) as f64)
    }

    fn rebuild(&mut self, ctx: Ctx<'_>) {
        let n = ctx.store.len();
        let mut lo = Vec::with_capacity(n);
        let mut hi = Vec::with_capacity(if self.wide { n } else { 0 });
        for i in 0..n {
            let word = ctx.codec.pack(&levels_at(ctx.store, i));
            lo.push(word as u64);
            if self.wide {
                hi.push((word >> 64) as u64);
            }
        }
        self.packed = [lo, hi];
    }

    fn index(&mut self, _ctx: Ctx<'_>, i: usize, position: &Query, _old: Option<&Query>) {
        let Query::Levels(_, word) = *position else {
            return;
        };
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
        self.packed.iter().map(|c| c.len() * 8).sum()
    }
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
