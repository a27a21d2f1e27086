//! The second thread of a two-thread scan: it scans the upper half of the hard locations
//! while the caller scans the lower.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::popcount;
use super::sliced::Sliced;

/// How long the helper busy-waits for the next scan before it sleeps.
const SPIN: Duration = Duration::from_millis(1);

/// One scan's query, posted by the caller.
#[derive(Default)]
struct Query {
    words: Vec<u64>,
    radius: u32,
}

/// The addresses a scan reads, cut in two halves.
pub(super) enum Layout {
    /// Word by word over the blocked addresses.
    Blocked {
        /// The blocked addresses.
        addresses: Arc<[u64]>,
        /// Locations.
        n: usize,
        /// Words per address.
        words: usize,
        /// The upper half starts at this location (a multiple of 8).
        split: usize,
    },
    /// The bit-sliced groups.
    Sliced {
        /// The sliced addresses.
        sliced: Arc<Sliced>,
        /// The upper half starts at this group.
        split: usize,
    },
}

impl Layout {
    /// Word by word, the upper half from location `(n / 16) · 8` on.
    pub(super) fn blocked(addresses: Arc<[u64]>, n: usize, words: usize) -> Self {
        let split = (n / 16) * 8;
        Self::Blocked {
            addresses,
            n,
            words,
            split,
        }
    }

    /// Bit-sliced, the upper half from the middle group on.
    pub(super) fn sliced(sliced: Arc<Sliced>) -> Self {
        let split = sliced.groups() / 2;
        Self::Sliced { sliced, split }
    }

    /// Pushes the locations within `r` of `q` of the whole memory (`upper: None`), of the
    /// lower half or of the upper one, in location order; `positions` is scratch.
    fn scan(
        &self,
        q: &[u64],
        r: u32,
        out: &mut Vec<u32>,
        positions: &mut Vec<u32>,
        upper: Option<bool>,
    ) {
        match self {
            Self::Blocked {
                addresses,
                n,
                words,
                split,
            } => {
                let (n, words, split) = (*n, *words, *split);
                match upper {
                    None => popcount::blocks_within(addresses, n, words, q, r, out),
                    Some(false) => {
                        let lower = &addresses[..split * words];
                        popcount::blocks_within(lower, split, words, q, r, out);
                    }
                    Some(true) => {
                        let from = out.len();
                        let high = &addresses[split * words..];
                        popcount::blocks_within(high, n - split, words, q, r, out);
                        for loc in &mut out[from..] {
                            *loc += split as u32;
                        }
                    }
                }
            }
            Self::Sliced { sliced, split } => {
                let groups = match upper {
                    None => 0..sliced.groups(),
                    Some(false) => 0..*split,
                    Some(true) => *split..sliced.groups(),
                };
                sliced.within_groups(q, r, out, positions, (&[], 0), groups);
            }
        }
    }
}

struct Shared {
    layout: Layout,
    query: Mutex<Query>,
    hits: Mutex<Vec<u32>>,
    posted: AtomicU64,
    finished: AtomicU64,
    asleep: Mutex<bool>,
    wake: Condvar,
    stop: AtomicBool,
}

/// A thread that scans the upper half of the addresses while the caller scans the lower.
pub(super) struct Helper {
    shared: Arc<Shared>,
    thread: Mutex<Option<JoinHandle<()>>>,
}

impl std::fmt::Debug for Helper {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let sliced = matches!(self.shared.layout, Layout::Sliced { .. });
        f.debug_struct("Helper")
            .field("sliced", &sliced)
            .finish_non_exhaustive()
    }
}

impl Helper {
    pub(super) fn start(layout: Layout) -> Self {
        let shared = Arc::new(Shared {
            layout,
            query: Mutex::new(Query::default()),
            hits: Mutex::new(Vec::new()),
            posted: AtomicU64::new(0),
            finished: AtomicU64::new(0),
            // Until the thread runs, scans do not wait for it.
            asleep: Mutex::new(true),
            wake: Condvar::new(),
            stop: AtomicBool::new(false),
        });
        let worker = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("sdm-kanerva-scan".into())
            .spawn(move || run(&worker))
            .ok();
        Self {
            shared,
            thread: Mutex::new(thread),
        }
    }

    /// Scans all locations: the lower part here, the upper part on the helper. `positions`
    /// is scratch.
    pub(super) fn scan(&self, q: &[u64], r: u32, out: &mut Vec<u32>, positions: &mut Vec<u32>) {
        let s = &*self.shared;
        let helper_alive = self
            .thread
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .is_some();
        if !helper_alive {
            s.layout.scan(q, r, out, positions, None);
            return;
        }
        {
            let mut query = s.query.lock().unwrap_or_else(PoisonError::into_inner);
            query.words.clear();
            query.words.extend_from_slice(q);
            query.radius = r;
        }
        {
            // A sleeping helper takes longer to wake than the whole scan takes: scan
            // alone this time and wake it for the scans that follow.
            let asleep = s.asleep.lock().unwrap_or_else(PoisonError::into_inner);
            if *asleep {
                s.wake.notify_one();
                drop(asleep);
                s.layout.scan(q, r, out, positions, None);
                return;
            }
        }
        let job = s.posted.fetch_add(1, Ordering::AcqRel) + 1;
        s.layout.scan(q, r, out, positions, Some(false));
        while s.finished.load(Ordering::Acquire) < job {
            std::hint::spin_loop();
        }
        let hits = s.hits.lock().unwrap_or_else(PoisonError::into_inner);
        out.extend_from_slice(&hits);
    }
}

impl Drop for Helper {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        {
            let _asleep = self
                .shared
                .asleep
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            self.shared.wake.notify_one();
        }
        if let Some(t) = self
            .thread
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
        {
            let _ = t.join();
        }
    }
}

fn run(s: &Shared) {
    let (mut seen, mut words, mut local, mut positions) =
        (0u64, Vec::new(), Vec::new(), Vec::new());
    *s.asleep.lock().unwrap_or_else(PoisonError::into_inner) = false;
    loop {
        let mut idle = Instant::now();
        let mut spins = 0u32;
        loop {
            if s.stop.load(Ordering::Acquire) {
                return;
            }
            if s.posted.load(Ordering::Acquire) > seen {
                break;
            }
            // Reading the clock costs more than a spin: look at it every 256 spins.
            spins = spins.wrapping_add(1);
            if !spins.is_multiple_of(256) || idle.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            // Sleep. A caller that finds `asleep` set scans alone and only wakes us; one
            // that posted just before we took the lock is seen by the check below.
            let mut asleep = s.asleep.lock().unwrap_or_else(PoisonError::into_inner);
            if s.posted.load(Ordering::Acquire) > seen {
                break;
            }
            *asleep = true;
            asleep = s.wake.wait(asleep).unwrap_or_else(PoisonError::into_inner);
            *asleep = false;
            drop(asleep);
            idle = Instant::now();
        }
        seen = s.posted.load(Ordering::Acquire);
        let radius = {
            let q = s.query.lock().unwrap_or_else(PoisonError::into_inner);
            words.clear();
            words.extend_from_slice(&q.words);
            q.radius
        };
        local.clear();
        s.layout
            .scan(&words, radius, &mut local, &mut positions, Some(true));
        std::mem::swap(
            &mut *s.hits.lock().unwrap_or_else(PoisonError::into_inner),
            &mut local,
        );
        s.finished.store(seen, Ordering::Release);
    }
}
