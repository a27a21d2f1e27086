//! Synthetic, deterministic arm data for the benchmarks: trajectory-like clusters spread
//! randomly over the joint space.
//!
//! A [`Trajectories`] generator yields demonstrations one after the other. Each demonstration
//! (one `seq_id`) starts at a uniformly random point of the joint space (every joint in
//! ±[`JOINT_SPAN`]°) and moves through a few random waypoints, 0.5–2° per sample along a
//! smooth (cosine-eased) path, with ±0.05° of sensor-like noise on every joint. So a filled
//! memory holds dense clusters along paths, and the paths are spread at random over the whole
//! space: what a memory of many demonstrations looks like, without the simulator. The pose
//! fields are a cheap deterministic function of the joints that stays within the engine's
//! default ranges.
//!
//! Everything is drawn from a ChaCha8 generator: one seed, one data set, on every machine.

use std::time::{Duration, Instant};

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sdm_service::engine::{Memory, State, WriteError};

/// Joints stay within ±this many degrees (the engine accepts ±185°).
pub const JOINT_SPAN: f64 = 170.0;

/// Samples per demonstration: between these two numbers.
pub const SEQUENCE_LEN: (u32, u32) = (100, 300);

/// An endless, deterministic stream of demonstration states.
#[derive(Debug, Clone)]
pub struct Trajectories {
    rng: ChaCha8Rng,
    seq_id: u32,
    index: u32,
    remaining: u32,
    /// Current noiseless position.
    at: [f64; 6],
    /// Segment being followed: from, to, samples in it, sample within it.
    from: [f64; 6],
    to: [f64; 6],
    steps: u32,
    step: u32,
}

impl Trajectories {
    /// A generator whose demonstrations are numbered from `first_seq_id`.
    pub fn new(seed: u64, first_seq_id: u32) -> Self {
        let mut t = Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            seq_id: first_seq_id.wrapping_sub(1),
            index: 0,
            remaining: 0,
            at: [0.0; 6],
            from: [0.0; 6],
            to: [0.0; 6],
            steps: 0,
            step: 0,
        };
        t.start_sequence();
        t
    }

    fn random_point(&mut self) -> [f64; 6] {
        std::array::from_fn(|_| self.rng.random_range(-JOINT_SPAN..=JOINT_SPAN))
    }

    fn start_sequence(&mut self) {
        self.seq_id = self.seq_id.wrapping_add(1);
        self.index = 0;
        self.remaining = self.rng.random_range(SEQUENCE_LEN.0..=SEQUENCE_LEN.1);
        self.at = self.random_point();
        self.new_segment();
    }

    fn new_segment(&mut self) {
        self.from = self.at;
        // A waypoint 20–60° away in a random direction, kept inside the span.
        let distance = self.rng.random_range(20.0..=60.0);
        let mut dir: [f64; 6] = std::array::from_fn(|_| self.rng.random_range(-1.0..=1.0));
        let norm = dir.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-9);
        for d in &mut dir {
            *d /= norm;
        }
        self.to = std::array::from_fn(|j| {
            (self.from[j] + distance * dir[j]).clamp(-JOINT_SPAN, JOINT_SPAN)
        });
        let speed = self.rng.random_range(0.5..=2.0);
        self.steps = ((distance / speed).ceil() as u32).max(2);
        self.step = 0;
    }

    /// The next state of the current demonstration (a new one starts when it ends).
    pub fn next_state(&mut self) -> State {
        if self.remaining == 0 {
            self.start_sequence();
        }
        if self.step >= self.steps {
            self.new_segment();
        }
        self.step += 1;
        // Cosine easing: slow at the waypoints, fastest in between, like a real motion.
        let s = f64::from(self.step) / f64::from(self.steps);
        let w = 0.5 - 0.5 * (std::f64::consts::PI * s).cos();
        for j in 0..6 {
            self.at[j] = self.from[j] + w * (self.to[j] - self.from[j]);
        }
        let joints: [f64; 6] = std::array::from_fn(|j| {
            (self.at[j] + self.rng.random_range(-0.05..=0.05)).clamp(-JOINT_SPAN, JOINT_SPAN)
        });
        let state = State::new(self.seq_id, self.index, joints, pose_of(&joints));
        self.index += 1;
        self.remaining -= 1;
        state
    }

    /// The next `n` states.
    pub fn take_states(&mut self, n: usize) -> Vec<State> {
        (0..n).map(|_| self.next_state()).collect()
    }

    /// The next `n` transitions as (address = six joints, datum = next state) pairs, for
    /// [`Memory::write`]. Pairs never straddle two demonstrations.
    pub fn take_pairs(&mut self, n: usize) -> Vec<([f64; 6], State)> {
        let mut out = Vec::with_capacity(n);
        let mut prev = self.next_state();
        while out.len() < n {
            let next = self.next_state();
            if next.seq_id == prev.seq_id {
                out.push((six(&prev.joints), next));
            }
            prev = next;
        }
        out
    }

    /// `n` predict queries: states of fresh demonstrations with up to ±`jitter_deg` added to
    /// every joint. Use a generator with the fill's seed and `first_seq_id` to query near
    /// learnt paths; a different seed queries unknown territory.
    pub fn take_queries(&mut self, n: usize, jitter_deg: f64) -> Vec<[f64; 6]> {
        (0..n)
            .map(|_| {
                let s = self.next_state();
                std::array::from_fn(|j| {
                    let d = if jitter_deg > 0.0 {
                        self.rng.random_range(-jitter_deg..=jitter_deg)
                    } else {
                        0.0
                    };
                    (s.joints[j] + d).clamp(-JOINT_SPAN, JOINT_SPAN)
                })
            })
            .collect()
    }
}

/// The first six joint slots of a state: the benchmark arm has six joints.
pub fn six(joints: &[f64]) -> [f64; 6] {
    std::array::from_fn(|j| joints.get(j).copied().unwrap_or(0.0))
}

/// A tool pose within the engine's default ranges, computed cheaply from the joints.
pub fn pose_of(joints: &[f64]) -> [f64; 6] {
    let r = |deg: f64| deg.to_radians();
    let reach = 0.4 + 0.3 * r(joints[1]).cos().abs();
    [
        reach * r(joints[0]).cos(),
        reach * r(joints[0]).sin(),
        0.5 + 0.4 * r(joints[2]).sin(),
        joints[3].clamp(-179.9, 179.9),
        joints[4].clamp(-179.9, 179.9),
        joints[5].clamp(-179.9, 179.9),
    ]
}

/// What filling a memory took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fill {
    /// States streamed (`Memory::observe` calls).
    pub states: u64,
    /// Writes (state pairs) applied.
    pub writes: u64,
    /// Locations at the end.
    pub locations: usize,
    /// Wall time.
    pub duration: Duration,
}

/// Streams demonstrations into `memory` until it holds `target` locations (or `max_states`
/// states were streamed). Set the memory's capacity to `target` so that it stays there.
/// With `end_takes` each demonstration is ended when the next begins, as a recorder does:
/// a memory that derives its settings holds its first take until then. `progress` is
/// called about every tenth of the way with the locations so far.
pub fn fill(
    memory: &mut Memory,
    data: &mut Trajectories,
    target: usize,
    max_states: u64,
    end_takes: bool,
    mut progress: impl FnMut(usize),
) -> Result<Fill, WriteError> {
    let started = Instant::now();
    let mut states = 0u64;
    let step = (target / 10).max(1);
    let mut next_report = step;
    let mut open: Option<u32> = None;
    while memory.len() < target && states < max_states {
        let state = data.next_state();
        if end_takes && let Some(seq_id) = open.filter(|&s| s != state.seq_id) {
            memory.end_sequence(seq_id);
        }
        open = Some(state.seq_id);
        memory.observe(&state)?;
        states += 1;
        if memory.len() >= next_report {
            progress(memory.len());
            next_report = memory.len() + step;
        }
    }
    Ok(Fill {
        states,
        writes: memory.history().writes,
        locations: memory.len(),
        duration: started.elapsed(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

    use super::*;
    use sdm_service::engine::{Derive, MemoryConfig, Mode};

    #[test]
    fn the_same_seed_gives_the_same_states() {
        let a = Trajectories::new(7, 1).take_states(1000);
        let b = Trajectories::new(7, 1).take_states(1000);
        assert_eq!(a, b);
        let c = Trajectories::new(8, 1).take_states(1000);
        assert_ne!(a, c);
    }

    #[test]
    fn states_are_accepted_by_every_mode_and_fill_reaches_the_target() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            let config = MemoryConfig::builder(mode)
                .capacity(300)
                .derive(Derive::NONE)
                .build()
                .unwrap();
            let mut memory = Memory::new(config).unwrap();
            let mut data = Trajectories::new(1, 1);
            let f = fill(&mut memory, &mut data, 300, 100_000, false, |_| {}).unwrap();
            assert_eq!(f.locations, 300, "{mode:?}");
            assert!(f.writes >= 299, "{mode:?}");
        }
    }

    #[test]
    fn a_memory_left_to_its_data_is_filled_when_its_takes_are_ended() {
        for mode in [Mode::Arithmetic, Mode::Binary, Mode::SumCode] {
            let config = MemoryConfig::builder(mode).capacity(300).build().unwrap();
            let mut memory = Memory::new(config.clone()).unwrap();
            let f = fill(
                &mut memory,
                &mut Trajectories::new(1, 1),
                300,
                100_000,
                true,
                |_| {},
            )
            .unwrap();
            assert_eq!(f.locations, 300, "{mode:?}");
            assert!(
                memory.scale().is_some(),
                "{mode:?}: the first take set the scale"
            );
            // Left open, the first take is held and nothing is written.
            let mut held = Memory::new(config).unwrap();
            let f = fill(
                &mut held,
                &mut Trajectories::new(1, 1),
                300,
                5_000,
                false,
                |_| {},
            )
            .unwrap();
            assert_eq!(f.locations, 0, "{mode:?}");
        }
    }

    #[test]
    fn sequences_have_increasing_indices_and_pairs_stay_within_one() {
        let mut t = Trajectories::new(3, 10);
        let states = t.take_states(2000);
        assert!(states.iter().any(|s| s.seq_id > 10));
        for w in states.windows(2) {
            if w[0].seq_id == w[1].seq_id {
                assert_eq!(w[1].index, w[0].index + 1);
            } else {
                assert_eq!(w[1].index, 0);
            }
        }
        let pairs = Trajectories::new(3, 10).take_pairs(500);
        assert_eq!(pairs.len(), 500);
    }
}
