use crate::engine::state::MAX_JOINTS;

/// Per-joint Fenwick trees of the number of locations at each level and of their levels, so
/// that `Σ_i Σ_f |q_f − level_if|` is exact integer arithmetic in `O(6 log L)`.
#[derive(Debug, Clone)]
pub(crate) struct LevelSums {
    /// 1-based Fenwick arrays (index 0 unused), one per joint.
    counts: [Vec<u64>; MAX_JOINTS],
    sums: [Vec<u64>; MAX_JOINTS],
    total: u64,
    total_levels: [u64; MAX_JOINTS],
}

impl LevelSums {
    /// Empty sums over `levels[f]` levels per joint.
    pub(crate) fn new(levels: &[u32; MAX_JOINTS]) -> Self {
        Self {
            counts: std::array::from_fn(|f| vec![0; levels[f] as usize + 1]),
            sums: std::array::from_fn(|f| vec![0; levels[f] as usize + 1]),
            total: 0,
            total_levels: [0; MAX_JOINTS],
        }
    }

    /// Adds (`add`) or removes one location's levels. Removal uses wrapping arithmetic: the
    /// prefix sums of the remaining locations are exact.
    pub(crate) fn update(&mut self, q: &[u16; MAX_JOINTS], add: bool) {
        for (f, &q) in q.iter().enumerate() {
            let level = u64::from(q);
            let (dc, ds) = if add {
                (1u64, level)
            } else {
                (1u64.wrapping_neg(), level.wrapping_neg())
            };
            let mut k = usize::from(q) + 1;
            let (counts, sums) = (&mut self.counts[f], &mut self.sums[f]);
            while k < counts.len() {
                counts[k] = counts[k].wrapping_add(dc);
                sums[k] = sums[k].wrapping_add(ds);
                k += k & k.wrapping_neg();
            }
            self.total_levels[f] = self.total_levels[f].wrapping_add(ds);
        }
        self.total = self
            .total
            .wrapping_add(if add { 1 } else { 1u64.wrapping_neg() });
    }

    /// Number and level sum of the locations whose level in joint `f` is below `q`.
    fn below(&self, f: usize, q: u16) -> (u64, u64) {
        let (counts, sums) = (&self.counts[f], &self.sums[f]);
        let (mut n, mut s) = (0u64, 0u64);
        let mut k = usize::from(q).min(counts.len() - 1);
        while k > 0 {
            n = n.wrapping_add(counts[k]);
            s = s.wrapping_add(sums[k]);
            k &= k - 1;
        }
        (n, s)
    }

    /// Σ over all locations of the L1 distance to `q`, exactly.
    pub(crate) fn distance_sum(&self, q: &[u16; MAX_JOINTS]) -> u64 {
        let mut total = 0u64;
        for (f, &level) in q.iter().enumerate() {
            let qv = u64::from(level);
            let (n_lt, s_lt) = self.below(f, level);
            // Σ_{c<q} (q − c) + Σ_{c≥q} (c − q); both parts are non-negative.
            let lower = qv * n_lt - s_lt;
            let upper = (self.total_levels[f] - s_lt) - qv * (self.total - n_lt);
            total += lower + upper;
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Manhattan, Space};
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn level_sums_equal_the_sum_of_distances(
            raw in proptest::collection::vec(proptest::array::uniform8(0u16..50), 0..100),
            removed in proptest::collection::vec(any::<prop::sample::Index>(), 0..30),
            q in proptest::array::uniform8(0u16..50),
        ) {
            let mut sums = LevelSums::new(&[50; MAX_JOINTS]);
            let mut pts = raw.clone();
            for p in &pts {
                sums.update(p, true);
            }
            for k in removed {
                if pts.is_empty() { break; }
                let p = pts.swap_remove(k.index(pts.len()));
                sums.update(&p, false);
            }
            let want: u64 = pts.iter().map(|p| Manhattan::distance(p, &q, MAX_JOINTS) as u64).sum();
            prop_assert_eq!(sums.distance_sum(&q), want);
        }
    }
}
