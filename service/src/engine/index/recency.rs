use super::NIL;

/// The locations in ascending (last use, location) order, as a doubly linked list over
/// location numbers: the least recently used location is the head.
#[derive(Debug, Clone, Default)]
pub(crate) struct Recency {
    prev: Vec<u32>,
    next: Vec<u32>,
    head: u32,
    tail: u32,
}

impl Recency {
    /// The order of the locations with these last-use ticks.
    pub(crate) fn new(last_used: &[u64]) -> Self {
        let mut order: Vec<u32> = (0..last_used.len() as u32).collect();
        order.sort_unstable_by_key(|&i| (last_used[i as usize], i));
        let n = last_used.len();
        let mut r = Self {
            prev: vec![NIL; n],
            next: vec![NIL; n],
            head: NIL,
            tail: NIL,
        };
        for &i in &order {
            r.link_after(r.tail, i);
        }
        r
    }

    pub(crate) fn heap_bytes(&self) -> usize {
        (self.prev.capacity() + self.next.capacity()) * 4
    }

    /// The least recently used location.
    pub(crate) fn oldest(&self) -> Option<u32> {
        (self.head != NIL).then_some(self.head)
    }

    /// Inserts `i` after `at` (`NIL`: at the front).
    fn link_after(&mut self, at: u32, i: u32) {
        let iu = i as usize;
        let after = if at == NIL {
            self.head
        } else {
            self.next[at as usize]
        };
        self.prev[iu] = at;
        self.next[iu] = after;
        if at == NIL {
            self.head = i;
        } else {
            self.next[at as usize] = i;
        }
        if after == NIL {
            self.tail = i;
        } else {
            self.prev[after as usize] = i;
        }
    }

    fn unlink(&mut self, i: u32) {
        let iu = i as usize;
        let (p, n) = (self.prev[iu], self.next[iu]);
        if p == NIL {
            self.head = n;
        } else {
            self.next[p as usize] = n;
        }
        if n == NIL {
            self.tail = p;
        } else {
            self.prev[n as usize] = p;
        }
    }

    /// Places `i` (a new location, or one whose `last_used` was just raised) in order,
    /// searching back from the tail: O(1) when its key is the largest, as for the active
    /// locations of a write touched in location order.
    pub(crate) fn touch(&mut self, i: u32, is_new: bool, last_used: &[u64]) {
        if is_new {
            self.prev.push(NIL);
            self.next.push(NIL);
        } else {
            self.unlink(i);
        }
        let key = (last_used[i as usize], i);
        let mut at = self.tail;
        while at != NIL && (last_used[at as usize], at) > key {
            at = self.prev[at as usize];
        }
        self.link_after(at, i);
    }

    #[cfg(test)]
    fn order(&self) -> Vec<u32> {
        let mut out = Vec::new();
        let mut i = self.head;
        while i != NIL {
            out.push(i);
            i = self.next[i as usize];
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        #[test]
        fn recency_keeps_the_order_of_last_use(
            ticks in proptest::collection::vec(0u64..20, 1..60),
            touches in proptest::collection::vec((any::<prop::sample::Index>(), 0u64..40), 0..80),
        ) {
            let mut used = ticks.clone();
            let mut r = Recency::new(&used);
            for (k, t) in touches {
                let i = k.index(used.len());
                used[i] = t;
                r.touch(i as u32, false, &used);
            }
            used.push(7);
            r.touch((used.len() - 1) as u32, true, &used);
            let mut want: Vec<u32> = (0..used.len() as u32).collect();
            want.sort_by_key(|&i| (used[i as usize], i));
            prop_assert_eq!(r.order(), want.clone());
            prop_assert_eq!(r.oldest(), want.first().copied());
        }
    }
}
