//! Awake for a controller's next request.
//!
//! A controller asks once per tick (1 ms at 1 kHz) and idles in between. A memory's thread
//! that sleeps between those requests makes each of them pay for a wake-up of the daemon, and
//! the client, whose answer then comes late, sleeps too and pays for its own: measured here,
//! 109 µs at p50 for a 15 µs round trip. The pacer learns each client's request period from
//! the arrivals (a client that asks at a steady rate is a controller) and tells the memory's
//! thread when the next request is due, so that the thread wakes shortly before it and
//! busy-polls until it comes. A client without a steady rate, or slower than
//! [`MAX_PERIOD`], is not anticipated; with no client at all the thread sleeps as before.
//!
//! The price is the window of busy-polling per expected request (about [`EARLY`] +
//! [`LATE`] at most, less when the request comes on time, plus whatever the early window has
//! grown to on a machine whose sleeps overrun): with one controller at 1 kHz the daemon used
//! 35–41 % of a core (`sdmd_cpu_share` of `sdm-bench loop`, this project's 2-core VM), and
//! nothing measurable once the controller stops.

use std::time::{Duration, Instant};

/// The slowest rate that is anticipated: slower clients lose < 1 % of their period to a
/// wake-up.
pub(crate) const MAX_PERIOD: Duration = Duration::from_millis(20);
/// Requests closer together than this belong to one burst (a predict and a stats of the
/// same tick); the period is measured from burst to burst.
const BURST: Duration = Duration::from_micros(100);
/// How long before a request is due the thread is awake, at least: the sleep's own overrun
/// (timer slack, a virtual machine's wake-up) must fit into it.
const EARLY: Duration = Duration::from_micros(150);
/// How long after a request was due the thread waits for it, at least.
const LATE: Duration = Duration::from_micros(150);
/// Clients followed at once; more are not anticipated.
const MAX_CLIENTS: usize = 32;

/// One client's rhythm.
#[derive(Debug, Clone, Copy)]
struct Rhythm<K> {
    id: K,
    /// The first arrival of its last burst.
    last: Instant,
    /// Mean period and mean absolute deviation (exponentially weighted), seconds.
    period: Option<(f64, f64)>,
}

impl<K> Rhythm<K> {
    /// The window in which its next request is expected: `(wake, give_up)`. The thread
    /// wakes `oversleep` (seconds) earlier still, because that is how late its sleeps end.
    fn window(&self, oversleep: f64) -> Option<(Instant, Instant)> {
        let (period, jitter) = self.period?;
        let spread = Duration::from_secs_f64((4.0 * jitter).min(period / 4.0));
        let early = (EARLY.max(spread) + Duration::from_secs_f64(2.0 * oversleep))
            .min(Duration::from_secs_f64(period / 2.0));
        let due = self.last + Duration::from_secs_f64(period);
        Some((
            due.checked_sub(early).unwrap_or(due),
            due + LATE.max(spread),
        ))
    }
}

/// The rhythms of a memory's clients, told apart by `K` (iceoryx2's client port id).
#[derive(Debug)]
pub(crate) struct Pacer<K> {
    clients: Vec<Rhythm<K>>,
    /// How late the thread's short sleeps end (exponentially weighted), seconds: on a busy
    /// virtual machine 100–160 µs, which the wake-up must come early by.
    oversleep: f64,
}

impl<K> Default for Pacer<K> {
    fn default() -> Self {
        Self {
            clients: Vec::new(),
            oversleep: 0.0,
        }
    }
}

impl<K: PartialEq + Copy> Pacer<K> {
    /// Records a request of `id` that arrived at `now`.
    pub(crate) fn arrived(&mut self, id: K, now: Instant) {
        if let Some(r) = self.clients.iter_mut().find(|r| r.id == id) {
            let dt = now.saturating_duration_since(r.last);
            if dt < BURST {
                return;
            }
            r.last = now;
            if dt > 2 * MAX_PERIOD {
                r.period = None;
                return;
            }
            let dt = dt.as_secs_f64();
            r.period = Some(match r.period {
                None => (dt, dt / 4.0),
                Some((p, j)) => (p + (dt - p) / 8.0, j + ((dt - p).abs() - j) / 8.0),
            });
            return;
        }
        self.forget_stale(now);
        if self.clients.len() < MAX_CLIENTS {
            self.clients.push(Rhythm {
                id,
                last: now,
                period: None,
            });
        }
    }

    /// Records that a sleep before a due request ended `late` after it should have.
    pub(crate) fn overslept(&mut self, late: Duration) {
        // Bounded, so that one descheduled sleep cannot keep the thread spinning for long.
        let late = late.min(MAX_PERIOD / 40).as_secs_f64();
        self.oversleep += (late - self.oversleep) / 16.0;
    }

    /// Clients that have not asked for a while are no longer anticipated.
    fn forget_stale(&mut self, now: Instant) {
        self.clients
            .retain(|r| now.saturating_duration_since(r.last) <= 4 * MAX_PERIOD);
    }

    /// The nearest window, among the steady clients, that has not closed yet at `now`.
    pub(crate) fn next_window(&self, now: Instant) -> Option<(Instant, Instant)> {
        self.clients
            .iter()
            .filter(|r| {
                r.period
                    .is_some_and(|(p, j)| p <= MAX_PERIOD.as_secs_f64() && j < p / 2.0)
            })
            .filter_map(|r| r.window(self.oversleep))
            .filter(|&(_, end)| end > now)
            .min_by_key(|&(start, _)| start)
    }

    /// Whether a request is due now: the thread should stay awake and poll.
    pub(crate) fn expecting(&self, now: Instant) -> bool {
        self.next_window(now).is_some_and(|(start, _)| start <= now)
    }

    /// How long the thread may sleep before it must be awake for a due request.
    pub(crate) fn sleep_limit(&self, now: Instant) -> Option<Duration> {
        self.next_window(now)
            .map(|(start, _)| start.saturating_duration_since(now))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(x: f64) -> Duration {
        Duration::from_secs_f64(x / 1000.0)
    }

    #[test]
    fn a_steady_client_is_expected_shortly_before_its_next_request() {
        let t0 = Instant::now();
        let mut p = Pacer::default();
        for k in 0..20 {
            p.arrived(1_u32, t0 + ms(f64::from(k)));
        }
        let last = t0 + ms(19.0);
        let (start, end) = p.next_window(last).unwrap();
        assert!(
            start > last + ms(0.5) && start < last + ms(1.0),
            "{:?}",
            start - last
        );
        assert!(
            end > last + ms(1.0) && end < last + ms(1.5),
            "{:?}",
            end - last
        );
        assert!(!p.expecting(last + ms(0.5)));
        assert!(p.expecting(last + ms(0.95)));
        assert!(p.expecting(last + ms(1.05)));
        // Missed: the thread stops waiting and sleeps again.
        assert!(!p.expecting(last + ms(1.6)));
        assert!(p.sleep_limit(last + ms(1.6)).is_none());
    }

    #[test]
    fn bursts_slow_and_irregular_clients_are_not_anticipated() {
        let t0 = Instant::now();
        let mut p = Pacer::default();
        // A predict and a stats 20 µs apart every 2 ms: the period is 2 ms.
        for k in 0..20 {
            let t = t0 + ms(2.0 * f64::from(k));
            p.arrived(7_u32, t);
            p.arrived(7_u32, t + ms(0.02));
        }
        let last = t0 + ms(38.0);
        let (start, _) = p.next_window(last).unwrap();
        assert!(
            start > last + ms(1.5) && start < last + ms(2.0),
            "{:?}",
            start - last
        );

        let mut slow = Pacer::default();
        for k in 0..10 {
            slow.arrived(1_u32, t0 + ms(50.0 * f64::from(k)));
        }
        assert!(slow.next_window(t0 + ms(450.0)).is_none());

        // Intervals of 0.3 to 15 ms in no order: no rhythm to anticipate.
        let mut irregular = Pacer::default();
        let mut t = t0;
        for gap in [
            0.3, 9.0, 0.4, 12.0, 0.2, 7.0, 0.5, 15.0, 0.3, 11.0, 0.4, 14.0,
        ] {
            t += ms(gap);
            irregular.arrived(1_u32, t);
        }
        assert!(irregular.next_window(t).is_none());
    }

    #[test]
    fn the_nearest_of_several_clients_is_expected_first() {
        let t0 = Instant::now();
        let mut p = Pacer::default();
        for k in 0..20 {
            p.arrived(1_u32, t0 + ms(f64::from(k)));
            p.arrived(2_u32, t0 + ms(f64::from(k) + 0.4));
        }
        let now = t0 + ms(19.5);
        let (start, _) = p.next_window(now).unwrap();
        // Client 1 is due at 20.0 ms, client 2 at 20.4 ms.
        assert!(
            start < t0 + ms(20.0) && start > t0 + ms(19.5),
            "{:?}",
            start - t0
        );
    }
}
