//! Arithmetic mode: addresses and data are real values, the distance is Euclidean over the
//! joints, the read is the mean of the neighbourhood's data, and active locations move
//! toward a written datum by the learning rate (paper §III-A).

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::{Buffers, Ctx, Datum, LANES, Lanes, Query, Representation};
use crate::engine::config::MemoryConfig;
use crate::engine::index::{Euclid, KdTree, TwoNearest};
use crate::engine::quant::{Codec, ValueError};
use crate::engine::simd::{self, Level};
use crate::engine::state::{DATUM_FIELDS, MAX_JOINTS, joint_distance};
use crate::engine::store::{Addresses, Data};

/// Arithmetic mode with its k-d tree over the joint coordinates.
#[derive(Debug, Clone)]
pub(crate) struct Arithmetic {
    /// `None` while some stored address lies outside the configured joint range (only a
    /// damaged snapshot holds one): every query then scans, with the same answers.
    tree: Option<KdTree<Euclid>>,
    lo: [f64; MAX_JOINTS],
    hi: [f64; MAX_JOINTS],
}

impl Arithmetic {
    pub(super) fn new(config: &MemoryConfig) -> Self {
        let joints = &config.fields[..MAX_JOINTS];
        let lo = std::array::from_fn(|f| joints[f].min);
        let hi = std::array::from_fn(|f| joints[f].max);
        Self {
            tree: Some(KdTree::new(lo, hi).with_dims(config.joint_count())),
            lo,
            hi,
        }
    }
}

fn cols<'a>(ctx: &Ctx<'a>) -> Option<&'a [Vec<f64>; MAX_JOINTS]> {
    match &ctx.store.addr {
        Addresses::Real(cols) => Some(cols),
        Addresses::Levels(_) => None,
    }
}

impl Representation for Arithmetic {
    fn encode(&self, codec: &Codec, joints: &[f64; MAX_JOINTS]) -> Result<Query, ValueError> {
        for (f, &v) in joints.iter().enumerate() {
            codec.check(f, v)?;
        }
        Ok(Query::Real(*joints))
    }

    fn position(&self, ctx: Ctx<'_>, i: usize) -> Query {
        match cols(&ctx) {
            Some(cols) => Query::Real(std::array::from_fn(|f| cols[f][i])),
            None => Query::Real([0.0; MAX_JOINTS]),
        }
    }

    #[inline]
    fn distance(&self, ctx: Ctx<'_>, query: &Query, i: usize) -> f64 {
        match (query, cols(&ctx)) {
            (Query::Real(q), Some(cols)) => {
                let mut s = 0.0;
                for f in 0..ctx.codec.joints {
                    let d = cols[f][i] - q[f];
                    s += d * d;
                }
                s.sqrt()
            }
            // A query is always built in the representation of the memory's mode.
            _ => f64::INFINITY,
        }
    }

    fn step_distance(&self, _codec: &Codec, a: &[f64; MAX_JOINTS], b: &[f64; MAX_JOINTS]) -> f64 {
        joint_distance(a, b)
    }

    fn search(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
        with_sum: bool,
    ) -> Option<f64> {
        let (Some(tree), Query::Real(q), Some(cols)) = (&self.tree, query, cols(&ctx)) else {
            return None;
        };
        tree.search(q, ctx.config.radius, nb, two);
        Some(if with_sum {
            sum_distances(&cols[..ctx.codec.joints], ctx.store.len(), q)
        } else {
            0.0
        })
    }

    /// From the k-d tree (the Euclidean distance is the distance along the joints), or one
    /// pass over every location with `scan` or without a tree; in location order.
    fn within_reach(
        &self,
        ctx: Ctx<'_>,
        query: &Query,
        reach: f64,
        scan: bool,
        out: &mut Vec<(u32, f64)>,
    ) -> bool {
        out.clear();
        let Query::Real(q) = query else {
            return false;
        };
        match self.tree.as_ref().filter(|_| !scan) {
            Some(tree) => {
                tree.search(q, reach, out, None);
                out.sort_unstable_by_key(|m| m.0);
            }
            None => super::scan_within(self, ctx, query, reach, out),
        }
        true
    }

    fn rebuild(&mut self, ctx: Ctx<'_>) {
        self.tree = None;
        let Some(cols) = cols(&ctx) else { return };
        let points = (0..ctx.store.len())
            .map(|i| (i as u32, std::array::from_fn(|f| cols[f][i])))
            .collect();
        // A snapshot may hold addresses outside the range (or not finite): those memories
        // keep scanning (no tree), with the same answers.
        self.tree =
            KdTree::from_points(self.lo, self.hi, points).map(|t| t.with_dims(ctx.codec.joints));
    }

    fn index(&mut self, _ctx: Ctx<'_>, i: usize, position: &Query, old: Option<&Query>) {
        let (Some(tree), Query::Real(p)) = (&mut self.tree, position) else {
            return;
        };
        let id = i as u32;
        let mut lost = false;
        if let Some(Query::Real(o)) = old {
            lost |= !tree.remove(id, o);
        }
        if tree.contains(p) {
            tree.insert(id, *p);
        } else {
            lost = true;
        }
        if lost {
            // Not reachable with validated positions; if it were, scanning stays exact.
            self.tree = None;
        }
    }

    fn combine(
        &self,
        ctx: Ctx<'_>,
        nb: &[(u32, f64)],
        _buffers: Buffers<'_>,
    ) -> [f64; DATUM_FIELDS] {
        let mut out = [0.0; DATUM_FIELDS];
        let Data::Real(rows) = &ctx.store.data else {
            return out;
        };
        for &(i, _) in nb {
            for (o, v) in out.iter_mut().zip(&rows[i as usize]) {
                *o += v;
            }
        }
        for o in &mut out {
            *o /= nb.len() as f64;
        }
        out
    }

    fn held_motion(&self, ctx: Ctx<'_>, i: usize) -> Option<[f64; MAX_JOINTS]> {
        let (Data::Real(rows), Addresses::Real(cols)) = (&ctx.store.data, &ctx.store.addr) else {
            return None;
        };
        let row = rows.get(i)?;
        Some(std::array::from_fn(|j| row[j] - cols[j][i]))
    }

    fn random_near(&self, ctx: Ctx<'_>, rng: &mut ChaCha8Rng, query: &Query) -> Query {
        const TRIES: usize = 64;
        let Query::Real(q) = *query else {
            return *query;
        };
        let r = ctx.config.radius;
        for _ in 0..TRIES {
            let mut v = [0.0; MAX_JOINTS];
            // Only the memory's joints: the other slots stay zero, and the random stream of
            // a six-joint memory is what it always was.
            for x in v.iter_mut().take(ctx.codec.joints) {
                *x = rng.random_range(-1.0..=1.0);
            }
            let norm2: f64 = v.iter().map(|x| x * x).sum();
            if norm2 > 1.0 {
                continue;
            }
            // A hair inside the radius so that rounding never puts it outside.
            let scale = r * (1.0 - 1e-9);
            let p: [f64; MAX_JOINTS] = std::array::from_fn(|f| q[f] + scale * v[f]);
            if p.iter()
                .enumerate()
                .all(|(f, &x)| ctx.codec.check(f, x).is_ok())
            {
                return Query::Real(p);
            }
        }
        *query
    }

    fn update_datum(
        &self,
        config: &MemoryConfig,
        _codec: &Codec,
        data: &mut Data,
        i: usize,
        is_new: bool,
        datum: Datum<'_>,
    ) -> bool {
        if let Data::Real(rows) = data {
            let h = &mut rows[i];
            if is_new {
                *h = *datum.values;
            } else {
                let alpha = config.learning_rate;
                for (h, x) in h.iter_mut().zip(datum.values) {
                    *h += alpha * (x - *h);
                }
            }
        }
        // An existing location keeps the sequence it was placed for.
        is_new
    }

    fn heap_bytes(&self) -> usize {
        self.tree.as_ref().map_or(0, KdTree::heap_bytes)
    }
}

/// The sum of the distances from `q` to the first `n` locations of `cols`, computed exactly
/// as the scan does (same distance operations, same [`Lanes`] order of summation), at the
/// [`simd::level`].
fn sum_distances(cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    sum_distances_at(simd::level(), cols, n, q)
}

/// [`sum_distances`] at `level` (or the detected level, where that is lower). Every level
/// runs the same operations in the same order (IEEE additions, multiplications and square
/// roots, none fused), so the sums are bit for bit the same; wider registers only take more
/// of the eight lanes per instruction.
fn sum_distances_at(level: Level, cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    match level.min(simd::detected()) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the detected AVX-512 level includes avx512f.
        Level::Avx512 => unsafe { sum_distances_avx512(cols, n, q) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the detected level includes AVX2.
        Level::Avx2 => unsafe { sum_distances_avx2(cols, n, q) },
        _ => sum_distances_portable(cols, n, q),
    }
}

/// Not inlined, so that it is compiled on its own, with its lanes in registers.
#[inline(never)]
fn sum_distances_portable(cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    sum_distances_body(cols, n, q)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn sum_distances_avx2(cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    sum_distances_body(cols, n, q)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
fn sum_distances_avx512(cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    sum_distances_body(cols, n, q)
}

/// Eight locations at a time, so that the distances and square roots vectorise and overlap:
/// the loop runs at about the throughput of the square-root unit.
#[inline(always)]
fn sum_distances_body(cols: &[Vec<f64>], n: usize, q: &[f64; MAX_JOINTS]) -> f64 {
    // The memory's joints only (`cols` holds their columns): the slots past them are zero.
    let used = cols.len().min(MAX_JOINTS);
    let split: [(&[[f64; LANES]], &[f64]); MAX_JOINTS] = std::array::from_fn(|f| {
        cols.get(f)
            .map_or((&[][..], &[][..]), |c| c[..n].as_chunks::<LANES>())
    });
    let split = &split[..used];
    let mut lanes = Lanes::default();
    for j in 0..n / LANES {
        let mut s = [0.0f64; LANES];
        for (f, (chunks, _)) in split.iter().enumerate() {
            let (c, qf) = (&chunks[j], q[f]);
            for k in 0..LANES {
                let x = c[k] - qf;
                s[k] += x * x;
            }
        }
        for (l, s) in lanes.0.iter_mut().zip(s) {
            *l += s.sqrt();
        }
    }
    // The last n % 8 locations: location i = 8⌊n/8⌋ + k goes to lane k.
    for k in 0..n % LANES {
        let mut s = 0.0;
        for (f, (_, tail)) in split.iter().enumerate() {
            let x = tail[k] - q[f];
            s += x * x;
        }
        lanes.0[k] += s.sqrt();
    }
    lanes.total()
}

#[cfg(test)]
impl Arithmetic {
    /// Whether the searches have the k-d tree (else every one is a scan).
    pub(super) fn indexed(&self) -> bool {
        self.tree.is_some()
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;

    /// Σ_f (cols[f][i] − q[f])², summed in joint order (as the scan does).
    fn squared_distance(cols: &[Vec<f64>; MAX_JOINTS], i: usize, q: &[f64; MAX_JOINTS]) -> f64 {
        cols.iter()
            .zip(q)
            .map(|(c, &qf)| (c[i] - qf) * (c[i] - qf))
            .fold(0.0, |a, b| a + b)
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

        /// Every dispatch level this CPU runs sums to the very bits of the portable path and
        /// of the scan's own order (location i in lane i mod 8), for every count of
        /// locations mod 8 and values of any magnitude.
        #[test]
        fn mean_distance_sums_at_every_level_equal_the_scalar_bits(
            n in 0usize..100,
            seed in any::<u64>(),
            scale in prop_oneof![Just(1e-3), Just(1.0), Just(1e6)],
        ) {
            let mut x = seed | 1;
            let mut next = || {
                x ^= x << 13; x ^= x >> 7; x ^= x << 17;
                ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * scale
            };
            let cols: [Vec<f64>; MAX_JOINTS] = std::array::from_fn(|_| (0..n + 3).map(|_| next()).collect());
            let q: [f64; MAX_JOINTS] = std::array::from_fn(|_| next());
            let mut lanes = Lanes::default();
            for (i, s) in (0..n).map(|i| squared_distance(&cols, i, &q)).enumerate() {
                lanes.add(i, s.sqrt());
            }
            let want = lanes.total().to_bits();
            prop_assert_eq!(sum_distances_portable(&cols, n, &q).to_bits(), want);
            for level in simd::available() {
                prop_assert_eq!(sum_distances_at(level, &cols, n, &q).to_bits(), want, "{}", level);
            }
        }
    }
}
