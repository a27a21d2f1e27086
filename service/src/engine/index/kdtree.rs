use super::{NIL, Space};
use crate::engine::state::MAX_JOINTS;

/// Points per leaf before it splits (a leaf of identical points never splits).
const BUCKET: usize = 16;
/// Two sibling leaves merge back into their parent when together they hold at most this many.
const MERGE: usize = BUCKET / 2;

#[derive(Debug, Clone)]
enum Node<C> {
    Inner {
        dim: u8,
        split: C,
        /// Points with `p[dim] < split`, then the others; `NIL` for a side without points
        /// (a split along a trajectory leaves many cells empty, and they stay unallocated).
        kids: [u32; 2],
    },
    Leaf {
        ids: Vec<u32>,
        pts: Vec<[C; MAX_JOINTS]>,
    },
}

/// What a search found besides the neighbourhood.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct Nearest {
    /// The nearest location (ties: the lowest location) and its distance.
    pub(crate) nearest: Option<(u32, f64)>,
    /// The second smallest distance (equal to the nearest when two locations tie).
    pub(crate) second: Option<f64>,
}

/// The two smallest distances seen so far, as the brute-force scan keeps them.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TwoNearest {
    b1: f64,
    id1: u32,
    b2: f64,
    seen: u32,
}

impl Default for TwoNearest {
    fn default() -> Self {
        Self {
            b1: f64::INFINITY,
            id1: NIL,
            b2: f64::INFINITY,
            seen: 0,
        }
    }
}

impl TwoNearest {
    /// Records a location's distance; the outcome does not depend on the order of calls.
    #[inline]
    pub(crate) fn consider(&mut self, id: u32, d: f64) {
        if d < self.b1 {
            self.b2 = self.b1;
            self.b1 = d;
            self.id1 = id;
        } else if d == self.b1 {
            self.b2 = d;
            if id < self.id1 {
                self.id1 = id;
            }
        } else if d < self.b2 {
            self.b2 = d;
        }
        self.seen = self.seen.saturating_add(1);
    }

    /// A distance beyond which no location can change the result.
    #[inline]
    fn bound(&self) -> f64 {
        self.b2
    }

    /// [`TwoNearest::bound`] in whole bits (integer distances), saturating.
    #[inline]
    pub(crate) fn bound_bits(&self) -> u32 {
        self.b2 as u32
    }

    pub(crate) fn result(&self) -> Nearest {
        Nearest {
            nearest: (self.seen >= 1).then_some((self.id1, self.b1)),
            second: (self.seen >= 2).then_some(self.b2),
        }
    }
}

struct Search<'a, S: Space> {
    q: [S::C; MAX_JOINTS],
    r: f64,
    nb: &'a mut Vec<(u32, f64)>,
    /// `None`: the neighbourhood only.
    two: Option<TwoNearest>,
}

impl<S: Space> Search<'_, S> {
    #[inline]
    fn threshold(&self) -> f64 {
        match &self.two {
            Some(t) => self.r.max(t.bound()),
            None => self.r,
        }
    }
}

/// The bounding box of the points below a node: every point `p` of the subtree has
/// `lo ≤ p ≤ hi`. It only ever grows while points are added (a removal leaves it a superset,
/// which is still a valid bound), and is recomputed exactly when a leaf splits or merges.
#[derive(Debug, Clone, Copy)]
struct Bounds<C> {
    lo: [C; MAX_JOINTS],
    hi: [C; MAX_JOINTS],
}

impl<C: Copy + PartialOrd> Bounds<C> {
    fn grow(&mut self, p: &[C; MAX_JOINTS]) {
        for ((&x, lo), hi) in p.iter().zip(&mut self.lo).zip(&mut self.hi) {
            if x < *lo {
                *lo = x;
            }
            if x > *hi {
                *hi = x;
            }
        }
    }
}

/// A bucket point-region k-d tree over the joint coordinates of the locations, with the
/// bounding box of every node's points (the pruning bound: along a trajectory the points of
/// a cell occupy a thin sliver of it).
#[derive(Debug, Clone)]
pub(crate) struct KdTree<S: Space> {
    nodes: Vec<Node<S::C>>,
    /// `boxes[i]` bounds the points below `nodes[i]`.
    boxes: Vec<Bounds<S::C>>,
    /// Slots of merged-away nodes, reused before the vector grows.
    free: Vec<u32>,
    lo: [S::C; MAX_JOINTS],
    hi: [S::C; MAX_JOINTS],
    /// Coordinates the distance looks at (see [`Space::distance`]).
    dims: usize,
    len: usize,
    /// Reused by removals.
    path: Vec<u32>,
}

impl<S: Space> KdTree<S> {
    /// An empty tree whose root cell is `[lo, hi]` (every point must lie inside it).
    pub(crate) fn new(lo: [S::C; MAX_JOINTS], hi: [S::C; MAX_JOINTS]) -> Self {
        let mut t = Self {
            nodes: Vec::new(),
            boxes: Vec::new(),
            free: Vec::new(),
            lo,
            hi,
            dims: MAX_JOINTS,
            len: 0,
            path: Vec::new(),
        };
        t.alloc(Vec::new(), Vec::new());
        t
    }

    /// The tree with distances over the first `dims` coordinates only: a memory's joints,
    /// the slots past them being zero everywhere.
    pub(crate) fn with_dims(mut self, dims: usize) -> Self {
        self.dims = dims.min(MAX_JOINTS);
        self
    }

    /// Whether `p` lies in the root cell (a point outside it cannot be indexed).
    pub(crate) fn contains(&self, p: &[S::C; MAX_JOINTS]) -> bool {
        (0..MAX_JOINTS).all(|f| self.lo[f] <= p[f] && p[f] <= self.hi[f])
    }

    /// Heap bytes held by the tree.
    pub(crate) fn heap_bytes(&self) -> usize {
        let leaves: usize = self
            .nodes
            .iter()
            .map(|n| match n {
                Node::Leaf { ids, pts } => {
                    ids.capacity() * 4 + pts.capacity() * std::mem::size_of::<[S::C; MAX_JOINTS]>()
                }
                Node::Inner { .. } => 0,
            })
            .sum();
        leaves
            + self.nodes.capacity() * std::mem::size_of::<Node<S::C>>()
            + self.boxes.capacity() * std::mem::size_of::<Bounds<S::C>>()
            + self.free.capacity() * 4
            + self.path.capacity() * 4
    }

    /// The exact bounding box of `pts` (an inverted, empty box for none: it bounds every
    /// query away, as far as the root cell allows).
    fn bounds_of(&self, pts: &[[S::C; MAX_JOINTS]]) -> Bounds<S::C> {
        Self::bounds_in(self.lo, self.hi, pts)
    }

    /// [`KdTree::bounds_of`] for a root cell `[lo, hi]`.
    fn bounds_in(
        lo: [S::C; MAX_JOINTS],
        hi: [S::C; MAX_JOINTS],
        pts: &[[S::C; MAX_JOINTS]],
    ) -> Bounds<S::C> {
        let mut b = Bounds { lo: hi, hi: lo };
        for p in pts {
            b.grow(p);
        }
        b
    }

    /// A new leaf holding these points.
    fn alloc(&mut self, ids: Vec<u32>, pts: Vec<[S::C; MAX_JOINTS]>) -> u32 {
        let b = self.bounds_of(&pts);
        let node = Node::Leaf { ids, pts };
        if let Some(i) = self.free.pop() {
            self.nodes[i as usize] = node;
            self.boxes[i as usize] = b;
            i
        } else {
            self.nodes.push(node);
            self.boxes.push(b);
            (self.nodes.len() - 1) as u32
        }
    }

    /// Adds location `id` at `p` (which must lie in the root cell).
    pub(crate) fn insert(&mut self, id: u32, p: [S::C; MAX_JOINTS]) {
        let (mut lo, mut hi) = (self.lo, self.hi);
        let mut node = 0u32;
        loop {
            self.boxes[node as usize].grow(&p);
            match &mut self.nodes[node as usize] {
                Node::Inner { dim, split, kids } => {
                    let d = *dim as usize;
                    let side = usize::from(p[d] >= *split);
                    if side == 0 {
                        hi[d] = *split;
                    } else {
                        lo[d] = *split;
                    }
                    if kids[side] == NIL {
                        let leaf = self.alloc(vec![id], vec![p]);
                        if let Node::Inner { kids, .. } = &mut self.nodes[node as usize] {
                            kids[side] = leaf;
                        }
                        self.len += 1;
                        return;
                    }
                    node = kids[side];
                }
                Node::Leaf { ids, pts } => {
                    ids.push(id);
                    pts.push(p);
                    if ids.len() > BUCKET {
                        self.split(node, lo, hi);
                    }
                    self.len += 1;
                    return;
                }
            }
        }
    }

    /// The tree of `points` (each inside the root cell `[lo, hi]`; `None` if one is not), built
    /// top-down in one pass per level instead of one descent per point: what loading a
    /// snapshot or replacing a memory spends most of its time on at a million locations.
    ///
    /// Each cell is split by the rule [`KdTree::insert`] follows (the widest cell dimension
    /// in which its points differ, at the cell's midpoint, while it holds more than a bucket),
    /// but applied to all of the cell's points at once, so the shape may differ from the tree
    /// the same points inserted one by one would have grown. Every answer is the same: a
    /// search is exact whatever the shape, and later inserts and removals work on it as on
    /// any other tree.
    pub(crate) fn from_points(
        lo: [S::C; MAX_JOINTS],
        hi: [S::C; MAX_JOINTS],
        mut points: Vec<(u32, [S::C; MAX_JOINTS])>,
    ) -> Option<Self> {
        let mut t = Self::new(lo, hi);
        if !points.iter().all(|(_, p)| t.contains(p)) {
            return None;
        }
        t.len = points.len();
        let empty = Bounds { lo: hi, hi: lo };
        let mut root = empty;
        for (_, p) in &points {
            root.grow(p);
        }
        // (node, range of `points`, its cell, its points' box): an explicit stack, so that a
        // deep tree (the depth is bounded by the data's resolution, not by the count) needs
        // no deep calls. A node's box comes from its parent's partition: one pass over the
        // points per level.
        let mut work = vec![(0u32, 0, points.len(), lo, hi, root)];
        while let Some((node, start, end, cell_lo, cell_hi, b)) = work.pop() {
            let cell = &mut points[start..end];
            t.boxes[node as usize] = b;
            // The points differ in `d` exactly when their box has a width there.
            let mut best: Option<(usize, S::C, f64)> = None;
            if cell.len() > BUCKET {
                for d in 0..MAX_JOINTS {
                    if b.lo[d] == b.hi[d] {
                        continue;
                    }
                    if let Some(m) = S::midpoint(cell_lo[d], cell_hi[d]) {
                        let w = S::width(cell_lo[d], cell_hi[d]);
                        if best.is_none_or(|(_, _, bw)| w > bw) {
                            best = Some((d, m, w));
                        }
                    }
                }
            }
            let Some((d, m, _)) = best else {
                let (ids, pts) = cell.iter().copied().unzip();
                t.nodes[node as usize] = Node::Leaf { ids, pts };
                continue;
            };
            // Partition in place, the points below the split first, and box both sides.
            let (mut below, mut b_below, mut b_above) = (0, empty, empty);
            for k in 0..cell.len() {
                if cell[k].1[d] < m {
                    b_below.grow(&cell[k].1);
                    cell.swap(below, k);
                    below += 1;
                } else {
                    b_above.grow(&cell[k].1);
                }
            }
            let mut kids = [NIL; 2];
            if below > 0 {
                kids[0] = t.alloc(Vec::new(), Vec::new());
                let mut h = cell_hi;
                h[d] = m;
                work.push((kids[0], start, start + below, cell_lo, h, b_below));
            }
            if start + below < end {
                kids[1] = t.alloc(Vec::new(), Vec::new());
                let mut l = cell_lo;
                l[d] = m;
                work.push((kids[1], start + below, end, l, cell_hi, b_above));
            }
            t.nodes[node as usize] = Node::Inner {
                dim: d as u8,
                split: m,
                kids,
            };
        }
        Some(t)
    }

    /// Splits an overfull leaf, and its children while they are overfull and splittable.
    fn split(&mut self, node: u32, lo: [S::C; MAX_JOINTS], hi: [S::C; MAX_JOINTS]) {
        let Node::Leaf { pts, .. } = &self.nodes[node as usize] else {
            return;
        };
        let Some(first) = pts.first() else { return };
        // The widest cell dimension in which the points differ and the cell can be halved.
        let mut best: Option<(usize, S::C, f64)> = None;
        for d in 0..MAX_JOINTS {
            let differ = pts.iter().any(|p| p[d] != first[d]);
            if !differ {
                continue;
            }
            if let Some(m) = S::midpoint(lo[d], hi[d]) {
                let w = S::width(lo[d], hi[d]);
                if best.is_none_or(|(_, _, bw)| w > bw) {
                    best = Some((d, m, w));
                }
            }
        }
        let Some((d, m, _)) = best else { return };
        let Node::Leaf { ids, pts } = std::mem::replace(
            &mut self.nodes[node as usize],
            Node::Leaf {
                ids: Vec::new(),
                pts: Vec::new(),
            },
        ) else {
            return;
        };
        let nl = pts.iter().filter(|p| p[d] < m).count();
        let nr = pts.len() - nl;
        let mut left = (Vec::with_capacity(nl), Vec::with_capacity(nl));
        let mut right = (Vec::with_capacity(nr), Vec::with_capacity(nr));
        for (id, p) in ids.into_iter().zip(pts) {
            let side = if p[d] < m { &mut left } else { &mut right };
            side.0.push(id);
            side.1.push(p);
        }
        let a = if nl == 0 {
            NIL
        } else {
            self.alloc(left.0, left.1)
        };
        let b = if nr == 0 {
            NIL
        } else {
            self.alloc(right.0, right.1)
        };
        self.nodes[node as usize] = Node::Inner {
            dim: d as u8,
            split: m,
            kids: [a, b],
        };
        if nl > BUCKET {
            let mut h = hi;
            h[d] = m;
            self.split(a, lo, h);
        }
        if nr > BUCKET {
            let mut l = lo;
            l[d] = m;
            self.split(b, l, hi);
        }
    }

    /// Removes location `id`, which was inserted at `p`. Returns whether it was found.
    pub(crate) fn remove(&mut self, id: u32, p: &[S::C; MAX_JOINTS]) -> bool {
        let mut path = std::mem::take(&mut self.path);
        path.clear();
        let (lo, hi) = (self.lo, self.hi);
        let mut node = 0u32;
        let found = loop {
            match &mut self.nodes[node as usize] {
                Node::Inner { dim, split, kids } => {
                    path.push(node);
                    node = if p[*dim as usize] < *split {
                        kids[0]
                    } else {
                        kids[1]
                    };
                    if node == NIL {
                        break false;
                    }
                }
                Node::Leaf { ids, pts } => {
                    let Some(k) = ids.iter().position(|&i| i == id) else {
                        break false;
                    };
                    ids.swap_remove(k);
                    pts.swap_remove(k);
                    // A leaf's box stays exact (cheap: at most a bucket of points).
                    self.boxes[node as usize] = Self::bounds_in(lo, hi, pts);
                    break true;
                }
            }
        };
        if found {
            self.len -= 1;
            // Merge sibling leaves that have become sparse, bottom up.
            while let Some(parent) = path.pop() {
                if !self.try_merge(parent) {
                    break;
                }
            }
        }
        self.path = path;
        found
    }

    fn leaf_len(&self, node: u32) -> Option<usize> {
        if node == NIL {
            return Some(0);
        }
        match &self.nodes[node as usize] {
            Node::Leaf { ids, .. } => Some(ids.len()),
            Node::Inner { .. } => None,
        }
    }

    fn try_merge(&mut self, parent: u32) -> bool {
        let Node::Inner { kids, .. } = self.nodes[parent as usize] else {
            return false;
        };
        let (Some(a), Some(b)) = (self.leaf_len(kids[0]), self.leaf_len(kids[1])) else {
            return false;
        };
        if a + b > MERGE {
            return false;
        }
        let (mut ids, mut pts) = (Vec::with_capacity(a + b), Vec::with_capacity(a + b));
        for kid in kids {
            if kid == NIL {
                continue;
            }
            let empty = Node::Leaf {
                ids: Vec::new(),
                pts: Vec::new(),
            };
            if let Node::Leaf { ids: i, pts: p } =
                std::mem::replace(&mut self.nodes[kid as usize], empty)
            {
                ids.extend(i);
                pts.extend(p);
            }
            self.free.push(kid);
        }
        self.boxes[parent as usize] = self.bounds_of(&pts);
        self.nodes[parent as usize] = Node::Leaf { ids, pts };
        true
    }

    /// Fills `nb` with every location within `r` of `q` (inclusive; in no particular order)
    /// and, if `two` is given, records the two nearest locations there.
    pub(crate) fn search(
        &self,
        q: &[S::C; MAX_JOINTS],
        r: f64,
        nb: &mut Vec<(u32, f64)>,
        two: Option<&mut TwoNearest>,
    ) {
        let mut s = Search::<S> {
            q: *q,
            r,
            nb,
            two: two.as_ref().map(|t| **t),
        };
        if !self.beyond(0, &s) {
            self.visit(0, &mut s);
        }
        if let (Some(out), Some(found)) = (two, s.two) {
            *out = found;
        }
    }

    /// Whether every point below `node` lies farther from the query than the threshold.
    #[inline]
    fn beyond(&self, node: u32, s: &Search<'_, S>) -> bool {
        self.box_exceeds(node, &s.q, s.threshold())
    }

    /// Whether every point below `node` lies farther than `t` from `q`.
    #[inline]
    fn box_exceeds(&self, node: u32, q: &[S::C; MAX_JOINTS], t: f64) -> bool {
        let b = &self.boxes[node as usize];
        let mut off = [S::Off::default(); MAX_JOINTS];
        for (f, o) in off.iter_mut().enumerate() {
            let q = q[f];
            if q < b.lo[f] {
                *o = S::offset(q, b.lo[f]);
            } else if q > b.hi[f] {
                *o = S::offset(b.hi[f], q);
            }
        }
        S::exceeds(&off, t)
    }

    /// The location nearest to `q` (ties: the lowest location) of those that `accept`
    /// takes, with its distance; `None` when it takes none. The brute-force answer: a box
    /// is skipped only when all its points lie strictly farther than the best so far, so a
    /// tie with a lower location is still reached. `accept` is asked only about a location
    /// that would be the best so far, nearest first along the tree's order, so a cheap
    /// distance keeps an expensive test rare. A filter that rejects the many nearest points
    /// makes it visit them all: at worst the whole tree, slower than a scan.
    pub(crate) fn nearest_where(
        &self,
        q: &[S::C; MAX_JOINTS],
        mut accept: impl FnMut(u32) -> bool,
    ) -> Option<(u32, f64)> {
        let mut best = None;
        if self.len > 0 {
            self.visit_nearest(0, q, &mut accept, &mut best);
        }
        best
    }

    fn visit_nearest(
        &self,
        node: u32,
        q: &[S::C; MAX_JOINTS],
        accept: &mut impl FnMut(u32) -> bool,
        best: &mut Option<(u32, f64)>,
    ) {
        match &self.nodes[node as usize] {
            Node::Leaf { ids, pts } => {
                for (&id, p) in ids.iter().zip(pts) {
                    let d = S::distance(p, q, self.dims);
                    let better = best.is_none_or(|(bi, bd)| d < bd || (d == bd && id < bi));
                    if better && accept(id) {
                        *best = Some((id, d));
                    }
                }
            }
            Node::Inner { dim, split, kids } => {
                let (near, far) = if q[*dim as usize] < *split {
                    (kids[0], kids[1])
                } else {
                    (kids[1], kids[0])
                };
                for kid in [near, far] {
                    let t = best.map_or(f64::INFINITY, |(_, d)| d);
                    if kid != NIL && !self.box_exceeds(kid, q, t) {
                        self.visit_nearest(kid, q, accept, best);
                    }
                }
            }
        }
    }

    fn visit(&self, node: u32, s: &mut Search<'_, S>) {
        match &self.nodes[node as usize] {
            Node::Leaf { ids, pts } => {
                for (&id, p) in ids.iter().zip(pts) {
                    let d = S::distance(p, &s.q, self.dims);
                    if d <= s.r {
                        s.nb.push((id, d));
                    }
                    if let Some(t) = &mut s.two {
                        t.consider(id, d);
                    }
                }
            }
            Node::Inner { dim, split, kids } => {
                // The query's side first; the other is tested after, against the threshold
                // that the near side may have lowered.
                let (near, far) = if s.q[*dim as usize] < *split {
                    (kids[0], kids[1])
                } else {
                    (kids[1], kids[0])
                };
                if near != NIL && !self.beyond(near, s) {
                    self.visit(near, s);
                }
                if far != NIL && !self.beyond(far, s) {
                    self.visit(far, s);
                }
            }
        }
    }

    #[cfg(test)]
    fn depth(&self, node: u32) -> usize {
        match &self.nodes[node as usize] {
            Node::Leaf { .. } => 0,
            Node::Inner { kids, .. } => {
                1 + kids
                    .iter()
                    .filter(|&&k| k != NIL)
                    .map(|&k| self.depth(k))
                    .max()
                    .unwrap_or(0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::panic)]

    use super::super::{Euclid, Manhattan};
    use super::*;
    use proptest::prelude::*;

    fn brute<S: Space>(
        pts: &[(u32, [S::C; MAX_JOINTS])],
        q: &[S::C; MAX_JOINTS],
        r: f64,
    ) -> (Vec<(u32, f64)>, Nearest) {
        let mut two = TwoNearest::default();
        let mut nb = Vec::new();
        for &(id, p) in pts {
            let d = S::distance(&p, q, MAX_JOINTS);
            if d <= r {
                nb.push((id, d));
            }
            two.consider(id, d);
        }
        nb.sort_by_key(|e| e.0);
        (nb, two.result())
    }

    fn indexed<S: Space>(
        t: &KdTree<S>,
        q: &[S::C; MAX_JOINTS],
        r: f64,
    ) -> (Vec<(u32, f64)>, Nearest) {
        let mut nb = Vec::new();
        let mut two = TwoNearest::default();
        t.search(q, r, &mut nb, Some(&mut two));
        nb.sort_by_key(|e| e.0);
        let mut only = Vec::new();
        t.search(q, r, &mut only, None);
        only.sort_by_key(|e| e.0);
        assert_eq!(
            nb, only,
            "the neighbourhood does not depend on the k-NN part"
        );
        (nb, two.result())
    }

    /// The tree of `pts` in the root cell `[lo, hi]`, built in bulk or one insert at a time.
    fn built<S: Space>(
        lo: [S::C; MAX_JOINTS],
        hi: [S::C; MAX_JOINTS],
        pts: &[(u32, [S::C; MAX_JOINTS])],
        bulk: bool,
    ) -> KdTree<S> {
        if bulk {
            return KdTree::from_points(lo, hi, pts.to_vec()).unwrap();
        }
        let mut t = KdTree::new(lo, hi);
        for &(id, p) in pts {
            t.insert(id, p);
        }
        t
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// Integer-grid real points: many ties and many points at exactly the radius.
        #[test]
        fn euclid_tree_equals_brute_force_built_either_way_and_under_moves(
            raw in proptest::collection::vec(proptest::array::uniform8(-6i32..=6), 1..300),
            moves in proptest::collection::vec((any::<prop::sample::Index>(), proptest::array::uniform8(-6i32..=6)), 0..100),
            queries in proptest::collection::vec(proptest::array::uniform8(-6i32..=6), 1..20),
            r2 in 0u32..40,
            bulk in any::<bool>(),
        ) {
            // A root cell aligned with the grid: split planes (0, ±4, ±2, ±6, ±1, …) carry
            // points, so a bound that rounds the wrong way or a pruning test at `d == r`
            // loses locations.
            let lo = [-8.0; MAX_JOINTS];
            let hi = [8.0; MAX_JOINTS];
            let to = |a: [i32; 8]| a.map(f64::from);
            let mut pts: Vec<(u32, [f64; MAX_JOINTS])> = raw.iter().enumerate().map(|(i, a)| (i as u32, to(*a))).collect();
            let mut t = built::<Euclid>(lo, hi, &pts, bulk);
            for (k, p) in &moves {
                let k = k.index(pts.len());
                let (id, old) = pts[k];
                prop_assert!(t.remove(id, &old));
                t.insert(id, to(*p));
                pts[k].1 = to(*p);
            }
            prop_assert_eq!(t.len, pts.len());
            let r = f64::from(r2).sqrt();
            for q in &queries {
                let q = to(*q);
                prop_assert_eq!(indexed(&t, &q, r), brute::<Euclid>(&pts, &q, r));
            }
        }

        #[test]
        fn manhattan_tree_equals_brute_force_built_either_way_and_under_moves(
            raw in proptest::collection::vec(proptest::array::uniform8(0u16..40), 1..300),
            moves in proptest::collection::vec((any::<prop::sample::Index>(), proptest::array::uniform8(0u16..40)), 0..100),
            queries in proptest::collection::vec(proptest::array::uniform8(0u16..40), 1..20),
            r in 0u32..60,
            bulk in any::<bool>(),
        ) {
            let mut pts: Vec<(u32, [u16; MAX_JOINTS])> = raw.iter().enumerate().map(|(i, a)| (i as u32, *a)).collect();
            let mut t = built::<Manhattan>([0; MAX_JOINTS], [40; MAX_JOINTS], &pts, bulk);
            for (k, p) in &moves {
                let k = k.index(pts.len());
                let (id, old) = pts[k];
                prop_assert!(t.remove(id, &old));
                t.insert(id, *p);
                pts[k].1 = *p;
            }
            let r = f64::from(r);
            for q in &queries {
                prop_assert_eq!(indexed(&t, q, r), brute::<Manhattan>(&pts, q, r));
            }
        }

        /// The nearest accepted location equals the scan's (lowest location among ties),
        /// with an arbitrary filter, through moves and removals.
        #[test]
        fn the_nearest_accepted_location_equals_the_scan(
            raw in proptest::collection::vec(proptest::array::uniform8(0u16..12), 1..300),
            moves in proptest::collection::vec((any::<prop::sample::Index>(), proptest::array::uniform8(0u16..12)), 0..60),
            removals in 0usize..40,
            queries in proptest::collection::vec(proptest::array::uniform8(0u16..12), 1..20),
            filter in any::<u64>(),
            bulk in any::<bool>(),
        ) {
            let mut pts: Vec<(u32, [u16; MAX_JOINTS])> = raw.iter().enumerate().map(|(i, a)| (i as u32, *a)).collect();
            let mut t = built::<Manhattan>([0; MAX_JOINTS], [12; MAX_JOINTS], &pts, bulk);
            for (k, p) in &moves {
                let k = k.index(pts.len());
                let (id, old) = pts[k];
                prop_assert!(t.remove(id, &old));
                t.insert(id, *p);
                pts[k].1 = *p;
            }
            for _ in 0..removals.min(pts.len()) {
                let k = (filter as usize) % pts.len();
                let (id, p) = pts.swap_remove(k);
                prop_assert!(t.remove(id, &p));
            }
            // Every fourth to every location accepted, by a hash of its number.
            let accepts = |id: u32| (u64::from(id).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ filter) % 4 < filter % 5;
            for q in &queries {
                let want = pts
                    .iter()
                    .filter(|&&(id, _)| accepts(id))
                    .map(|&(id, p)| (id, Manhattan::distance(&p, q, MAX_JOINTS)))
                    .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                prop_assert_eq!(t.nearest_where(q, accepts), want);
            }
        }
    }

    /// Every point of {−1, 0, 1}^6 around the root's split planes, queried from
    /// {−2, …, 2}^6 at every radius √k: points lie on cell boundaries at exactly the radius.
    #[test]
    fn a_dense_grid_on_the_split_planes_is_searched_exactly() {
        let mut t = KdTree::<Euclid>::new([-8.0; MAX_JOINTS], [8.0; MAX_JOINTS]);
        let mut pts = Vec::new();
        for k in 0..729u32 {
            let mut v = k;
            let p: [f64; MAX_JOINTS] = std::array::from_fn(|_| {
                let x = f64::from(v % 3) - 1.0;
                v /= 3;
                x
            });
            t.insert(k, p);
            pts.push((k, p));
        }
        let bulk =
            KdTree::<Euclid>::from_points([-8.0; MAX_JOINTS], [8.0; MAX_JOINTS], pts.clone())
                .unwrap();
        for k in 0..400u32 {
            let mut v = k.wrapping_mul(2_654_435_761);
            let q: [f64; MAX_JOINTS] = std::array::from_fn(|_| {
                let x = f64::from(v % 5) - 2.0;
                v /= 5;
                x
            });
            for r2 in 0..=8u32 {
                let r = f64::from(r2).sqrt();
                let want = brute::<Euclid>(&pts, &q, r);
                assert_eq!(indexed(&t, &q, r), want, "{q:?} r² = {r2}");
                assert_eq!(
                    indexed(&bulk, &q, r),
                    want,
                    "built in bulk: {q:?} r² = {r2}"
                );
            }
        }
    }

    #[test]
    fn sequential_insertion_along_a_line_keeps_the_tree_shallow() {
        let mut t = KdTree::<Euclid>::new([-185.0; MAX_JOINTS], [185.0; MAX_JOINTS]);
        for i in 0..100_000u32 {
            let x = -180.0 + f64::from(i) * 0.0036;
            t.insert(i, [x, 0.5 * x, 10.0, 0.0, -x, 3.0, 0.0, 0.0]);
        }
        let depth = t.depth(0);
        assert!(depth < 120, "depth {depth}");
    }

    #[test]
    fn a_tree_built_in_bulk_along_a_line_is_shallow_and_complete() {
        let pts: Vec<(u32, [f64; MAX_JOINTS])> = (0..100_000u32)
            .map(|i| {
                let x = -180.0 + f64::from(i) * 0.0036;
                (i, [x, 0.5 * x, 10.0, 0.0, -x, 3.0, 0.0, 0.0])
            })
            .collect();
        let t =
            KdTree::<Euclid>::from_points([-185.0; MAX_JOINTS], [185.0; MAX_JOINTS], pts.clone())
                .unwrap();
        assert_eq!(t.len, pts.len());
        let depth = t.depth(0);
        assert!(depth < 120, "depth {depth}");
        let q = [0.0, 0.0, 10.0, 0.0, 0.0, 3.0, 0.0, 0.0];
        assert_eq!(indexed(&t, &q, 1.0), brute::<Euclid>(&pts, &q, 1.0));
    }

    #[test]
    fn no_tree_is_built_in_bulk_around_a_point_outside_its_cell() {
        let inside = (0, [1u16; MAX_JOINTS]);
        let outside = (1, [1, 1, 1, 1, 1, 41, 1, 1]);
        assert!(
            KdTree::<Manhattan>::from_points([0; MAX_JOINTS], [40; MAX_JOINTS], vec![inside])
                .is_some()
        );
        assert!(
            KdTree::<Manhattan>::from_points(
                [0; MAX_JOINTS],
                [40; MAX_JOINTS],
                vec![inside, outside]
            )
            .is_none()
        );
        let nan = (2, [0.0, 0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0]);
        assert!(
            KdTree::<Euclid>::from_points([-1.0; MAX_JOINTS], [1.0; MAX_JOINTS], vec![nan])
                .is_none()
        );
    }

    #[test]
    fn identical_points_built_in_bulk_share_one_leaf_and_can_be_removed() {
        let pts: Vec<(u32, [u16; MAX_JOINTS])> = (0..100).map(|i| (i, [5; MAX_JOINTS])).collect();
        let mut t =
            KdTree::<Manhattan>::from_points([0; MAX_JOINTS], [100; MAX_JOINTS], pts).unwrap();
        assert_eq!(t.depth(0), 0);
        let mut nb = Vec::new();
        t.search(&[5; MAX_JOINTS], 0.0, &mut nb, None);
        assert_eq!(nb.len(), 100);
        for i in 0..100 {
            assert!(t.remove(i, &[5; MAX_JOINTS]));
        }
        assert_eq!(t.len, 0);
        t.insert(7, [6; MAX_JOINTS]);
        assert_eq!(
            t.nearest_where(&[5; MAX_JOINTS], |_| true),
            Some((7, MAX_JOINTS as f64))
        );
    }

    #[test]
    fn identical_points_share_one_leaf_and_are_all_found() {
        let mut t = KdTree::<Manhattan>::new([0; MAX_JOINTS], [100; MAX_JOINTS]);
        for i in 0..100 {
            t.insert(i, [5; MAX_JOINTS]);
        }
        let mut nb = Vec::new();
        t.search(&[5; MAX_JOINTS], 0.0, &mut nb, None);
        assert_eq!(nb.len(), 100);
        for i in 0..100 {
            assert!(t.remove(i, &[5; MAX_JOINTS]));
        }
        assert!(!t.remove(0, &[5; MAX_JOINTS]));
        assert_eq!(t.len, 0);
    }
}
