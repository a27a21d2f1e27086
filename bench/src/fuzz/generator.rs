//! The payload generator of `sdm-bench fuzz`: valid messages of every operation, the same
//! with hostile fields, and messages random in every field; deterministic for a seed.

use rand::{Rng as _, RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use sdm_proto::prelude::*;

use super::MAX_BARRIER_TIMEOUT_MS;

/// Where a payload goes.
#[derive(Debug, Clone, Copy)]
pub enum Payload {
    /// A request on `sdm/control`.
    Control(Request),
    /// A request on the target memory's rpc service.
    Memory(Request),
    /// A sample on the target memory's stream.
    Stream(StreamSample),
}

/// The payload generator: deterministic for a seed.
pub struct Generator {
    rng: ChaCha8Rng,
    target: WireName,
    next_id: u64,
    stream_id: u64,
    stream_seq: u64,
    seq_index: u32,
    reply_listener: u128,
}

const CONTROL_OPS: [Op; 5] = [
    Op::Hello,
    Op::Status,
    Op::ListMemories,
    Op::CreateMemory,
    Op::DropMemory,
];
const MEMORY_OPS: [Op; 8] = [
    Op::Hello,
    Op::Predict,
    Op::Write,
    Op::Stats,
    Op::Snapshot,
    Op::Flush,
    Op::EndSequence,
    Op::NewSequence,
];

impl Generator {
    /// A generator aiming at `target`; valid requests name `reply_listener` for the wake-up.
    pub fn new(seed: u64, target: WireName, reply_listener: u128) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let stream_id = rng.random::<u64>() | 1;
        Self {
            rng,
            target,
            next_id: 1,
            stream_id,
            stream_seq: 0,
            seq_index: 0,
            reply_listener,
        }
    }

    /// The next payload.
    pub fn next_payload(&mut self) -> Payload {
        let where_to = self.rng.random_range(0..10u32);
        match where_to {
            0..=2 => Payload::Control(self.request(true)),
            3..=7 => Payload::Memory(self.request(false)),
            _ => Payload::Stream(self.sample()),
        }
    }

    fn request(&mut self, control: bool) -> Request {
        let id = self.next_id;
        self.next_id += 1;
        let kind = self.rng.random_range(0..20u32);
        let mut r = if kind == 0 {
            self.random_request()
        } else {
            let mut r = self.valid_request(control, id);
            if kind > 4 {
                for _ in 0..self.rng.random_range(1..=4u32) {
                    self.mutate_request(&mut r);
                }
            }
            r
        };
        r.request_id = if self.rng.random_bool(0.02) {
            self.rng.random()
        } else {
            id
        };
        self.keep_harness_sane(control, &mut r);
        r
    }

    /// See the module docs: no drop of the target, no long barrier.
    fn keep_harness_sane(&mut self, control: bool, r: &mut Request) {
        if control && r.op == Op::DropMemory.code() && r.memory == self.target {
            r.memory = name_of(&format!("fz{}", self.rng.random_range(0..24u32)));
        }
        if r.timeout_ms > MAX_BARRIER_TIMEOUT_MS {
            r.timeout_ms %= MAX_BARRIER_TIMEOUT_MS + 1;
        }
    }

    fn valid_state(&mut self) -> WireState {
        let mut joints = [0.0; 6];
        for j in &mut joints {
            *j = self.rng.random_range(-90.0..90.0);
        }
        self.seq_index += 1;
        WireState::six(
            self.rng.random_range(1..4u32),
            self.seq_index,
            joints,
            [0.0; POSE_LEN],
        )
    }

    fn valid_spec(&mut self) -> WireMemorySpec {
        let mut s = WireMemorySpec::zeroed();
        s.mode = self.rng.random_range(0..=3u32);
        if self.rng.random_bool(0.5) {
            s.present |= SPEC_CAPACITY;
            s.capacity = self.rng.random_range(1..5000u32);
        }
        if self.rng.random_bool(0.5) {
            s.present |= SPEC_RADIUS;
            s.radius = self.rng.random_range(0.0..30.0);
        }
        if self.rng.random_bool(0.3) {
            s.present |= SPEC_FOLDS;
            s.folds = self.rng.random_range(1..=8u32);
        }
        s
    }

    fn valid_request(&mut self, control: bool, id: u64) -> Request {
        let r = if control {
            let op = CONTROL_OPS[self.rng.random_range(0..CONTROL_OPS.len())];
            let name = name_of(&format!("fz{}", self.rng.random_range(0..24u32)));
            match op {
                Op::Hello if self.rng.random_bool(0.5) => Request::hello(id),
                Op::Hello => Request::hello(id).with_memory(self.target),
                Op::Status => Request::status(id),
                Op::ListMemories => Request::list_memories(id),
                Op::CreateMemory => {
                    let spec = self.valid_spec();
                    Request::create_memory(id, name, spec)
                }
                _ => Request::drop_memory(id, name),
            }
        } else {
            let op = MEMORY_OPS[self.rng.random_range(0..MEMORY_OPS.len())];
            let m = self.target;
            match op {
                Op::Hello => Request::hello(id).with_memory(m),
                Op::Predict => {
                    let q = self.valid_state();
                    let mut r = Request::predict(id, m, q)
                        .with_flags(self.rng.random_range(0..=REQUEST_FLAG_NO_FALLBACK | 1));
                    let len = self.rng.random_range(0..=MAX_HISTORY);
                    for h in r.history.iter_mut().take(len) {
                        for v in h.iter_mut().take(6) {
                            *v = self.rng.random_range(-90.0..90.0);
                        }
                    }
                    r.history_len = len as u32;
                    r
                }
                Op::Write => {
                    let s = self.valid_state();
                    Request::write(id, m, s)
                }
                Op::Stats => Request::stats(id, m),
                Op::Snapshot => Request::snapshot(id, m),
                Op::Flush => {
                    let (sid, seq) = if self.rng.random_bool(0.5) {
                        (self.stream_id, self.stream_seq.saturating_sub(1))
                    } else {
                        (0, 0)
                    };
                    let mut r = Request::flush(id, m, sid, seq);
                    r.timeout_ms = self.rng.random_range(0..20);
                    r
                }
                Op::EndSequence => Request::end_sequence(id, m, self.rng.random_range(0..5u32)),
                _ => Request::new_sequence(id, m),
            }
        };
        r.with_reply_listener(self.reply_listener)
    }

    fn random_request(&mut self) -> Request {
        let mut r = Request::zeroed();
        r.version = self.garbage_u32();
        r.op = self.garbage_u32();
        r.request_id = self.rng.random();
        r.memory = self.garbage_name();
        r.flags = self.rng.random();
        r.timeout_ms = self.rng.random();
        r.stream_id = self.rng.random();
        r.stream_seq = self.rng.random();
        r.reply_listener = [self.rng.random(), self.rng.random()];
        r.state = self.random_state();
        r.history_len = self.rng.random();
        r._reserved = self.rng.random();
        for h in &mut r.history {
            for v in h.iter_mut() {
                *v = f64::from_bits(self.rng.random());
            }
        }
        r.spec = self.random_spec();
        r
    }

    fn random_state(&mut self) -> WireState {
        let mut s = WireState::zeroed();
        s.seq_id = self.rng.random();
        s.index = self.rng.random();
        s.joint_count = self.garbage_u32();
        s._reserved = if self.rng.random_bool(0.5) {
            0
        } else {
            self.rng.random()
        };
        for v in &mut s.joints_deg {
            *v = self.garbage_f64();
        }
        for v in &mut s.pose {
            *v = self.garbage_f64();
        }
        s
    }

    fn random_spec(&mut self) -> WireMemorySpec {
        let mut s = WireMemorySpec::zeroed();
        s.mode = self.garbage_u32();
        s.storage = self.garbage_u32();
        s.read = self.garbage_u32();
        s.fallback = self.garbage_u32();
        s.reallocation = self.garbage_u32();
        s.allocation = self.garbage_u32();
        s.jump = self.garbage_u32();
        s.present = self.rng.random();
        s.capacity = self.garbage_u32();
        s.min_active = self.garbage_u32();
        s.folds = self.garbage_u32();
        s.joint_count = self.garbage_u32();
        s.radius = self.garbage_f64();
        s.learning_rate = self.garbage_f64();
        s.seed = self.rng.random();
        s.novelty = self.garbage_f64();
        s.read_gain = self.garbage_f64();
        s.min_step = self.garbage_f64();
        s.max_step = self.garbage_f64();
        for f in &mut s.fields {
            f.min = self.garbage_f64();
            f.max = self.garbage_f64();
            f.resolution = self.garbage_f64();
        }
        s
    }

    /// Replaces one field (or one part of one) of a request with a hostile value.
    fn mutate_request(&mut self, r: &mut Request) {
        match self.rng.random_range(0..16u32) {
            0 => r.version = self.garbage_u32(),
            1 => r.op = self.garbage_u32(),
            2 => r.memory = self.garbage_name(),
            3 => r.flags = 1 << self.rng.random_range(0..32u32),
            4 => r.timeout_ms = self.garbage_u32(),
            5 => {
                r.stream_id = self.garbage_u64();
                r.stream_seq = self.garbage_u64();
            }
            6 => r.reply_listener = [self.rng.random(), self.rng.random()],
            7 => self.mutate_state(&mut r.state),
            8 => r.history_len = self.garbage_u32(),
            9 => {
                let i = self.rng.random_range(0..MAX_HISTORY);
                let j = self.rng.random_range(0..MAX_JOINTS);
                r.history[i][j] = self.garbage_f64();
            }
            10 => r._reserved = self.rng.random::<u32>() | 1,
            11 => r.state._reserved = self.rng.random::<u32>() | 1,
            12 => r.spec.present = self.rng.random(),
            13 => self.mutate_spec_code(&mut r.spec),
            14 => self.mutate_spec_number(&mut r.spec),
            _ => {
                let i = self.rng.random_range(0..FIELD_COUNT);
                let f = &mut r.spec.fields[i];
                match self.rng.random_range(0..3u32) {
                    0 => f.min = self.garbage_f64(),
                    1 => f.max = self.garbage_f64(),
                    _ => f.resolution = self.garbage_f64(),
                }
            }
        }
    }

    fn mutate_state(&mut self, s: &mut WireState) {
        match self.rng.random_range(0..6u32) {
            0 => s.joint_count = self.garbage_u32(),
            1 => s.seq_id = self.garbage_u32(),
            2 => s.index = self.garbage_u32(),
            3 | 4 => {
                let i = self.rng.random_range(0..MAX_JOINTS);
                s.joints_deg[i] = self.garbage_f64();
            }
            _ => {
                let i = self.rng.random_range(0..POSE_LEN);
                s.pose[i] = self.garbage_f64();
            }
        }
    }

    fn mutate_spec_code(&mut self, s: &mut WireMemorySpec) {
        let v = self.garbage_u32();
        match self.rng.random_range(0..7u32) {
            0 => s.mode = v,
            1 => s.storage = v,
            2 => s.read = v,
            3 => s.fallback = v,
            4 => s.reallocation = v,
            5 => s.allocation = v,
            _ => s.jump = v,
        }
    }

    fn mutate_spec_number(&mut self, s: &mut WireMemorySpec) {
        // Set the value and its present bit, so that the daemon has to look at it.
        match self.rng.random_range(0..11u32) {
            0 => (s.capacity, s.present) = (self.garbage_u32(), s.present | SPEC_CAPACITY),
            1 => (s.min_active, s.present) = (self.garbage_u32(), s.present | SPEC_MIN_ACTIVE),
            2 => (s.folds, s.present) = (self.garbage_u32(), s.present | SPEC_FOLDS),
            3 => (s.joint_count, s.present) = (self.garbage_u32(), s.present | SPEC_JOINT_COUNT),
            4 => (s.radius, s.present) = (self.garbage_f64(), s.present | SPEC_RADIUS),
            5 => {
                (s.learning_rate, s.present) = (self.garbage_f64(), s.present | SPEC_LEARNING_RATE);
            }
            6 => (s.seed, s.present) = (self.rng.random(), s.present | SPEC_SEED),
            7 => (s.novelty, s.present) = (self.garbage_f64(), s.present | SPEC_NOVELTY),
            8 => (s.read_gain, s.present) = (self.garbage_f64(), s.present | SPEC_READ_GAIN),
            9 => (s.min_step, s.present) = (self.garbage_f64(), s.present | SPEC_MIN_STEP),
            _ => (s.max_step, s.present) = (self.garbage_f64(), s.present | SPEC_MAX_STEP),
        }
    }

    fn sample(&mut self) -> StreamSample {
        let kind = self.rng.random_range(0..10u32);
        let seq = self.stream_seq;
        self.stream_seq += 1;
        if kind == 0 {
            let mut s = StreamSample::zeroed();
            s.version = self.garbage_u32();
            s.flags = self.rng.random();
            s.stream_id = self.garbage_u64();
            s.stream_seq = self.garbage_u64();
            s.state = self.random_state();
            return s;
        }
        let state = self.valid_state();
        let mut s = StreamSample::new(self.stream_id, seq, state);
        if self.rng.random_bool(0.1) {
            s.flags |= STREAM_FLAG_END_OF_SEQUENCE;
        }
        if kind > 3 {
            match self.rng.random_range(0..6u32) {
                0 => s.version = self.garbage_u32(),
                1 => s.flags = self.rng.random(),
                2 => s.stream_id = self.garbage_u64(),
                3 => s.stream_seq = self.garbage_u64(),
                4 => s.state._reserved = self.rng.random::<u32>() | 1,
                _ => self.mutate_state(&mut s.state),
            }
        }
        s
    }

    fn garbage_u32(&mut self) -> u32 {
        const EDGES: [u32; 22] = [
            0,
            1,
            2,
            3,
            4,
            5,
            6,
            7,
            8,
            9,
            15,
            16,
            17,
            22,
            23,
            48,
            49,
            60,
            255,
            0x8000_0000,
            u32::MAX - 1,
            u32::MAX,
        ];
        if self.rng.random_bool(0.8) {
            EDGES[self.rng.random_range(0..EDGES.len())]
        } else {
            self.rng.random()
        }
    }

    fn garbage_u64(&mut self) -> u64 {
        match self.rng.random_range(0..5u32) {
            0 => 0,
            1 => u64::MAX,
            2 => self.stream_id,
            _ => self.rng.random(),
        }
    }

    fn garbage_f64(&mut self) -> f64 {
        const EDGES: [f64; 16] = [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e300,
            -1e300,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            5e-324,
            -0.0,
            0.0,
            1e9,
            -1e9,
            185.0,
            -185.000_001,
            4_294_967_296.0,
        ];
        match self.rng.random_range(0..10u32) {
            0..=5 => EDGES[self.rng.random_range(0..EDGES.len())],
            6 | 7 => self.rng.random_range(-200.0..200.0),
            _ => f64::from_bits(self.rng.next_u64()),
        }
    }

    fn garbage_name(&mut self) -> WireName {
        let mut n = WireName::EMPTY;
        match self.rng.random_range(0..8u32) {
            0 => {}
            1 => {
                // Longer than a name may be (49), or beyond the array (61, u32::MAX).
                n.len = [49, 60, 61, u32::MAX][self.rng.random_range(0..4)];
                n.bytes = [b'a'; 60];
            }
            2 => {
                n = self.target;
                n.bytes[59] = b'x'; // nonzero padding
            }
            3 => {
                let len = self.rng.random_range(1..=48usize);
                for b in n.bytes.iter_mut().take(len) {
                    *b = self.rng.random();
                }
                n.len = len as u32;
            }
            4 => n = name_of("control"),
            5 => n = name_of("no-such-memory"),
            6 => {
                n = self.target;
                n.len = 2; // "ar": a prefix of the target
            }
            _ => {
                for b in &mut n.bytes {
                    *b = self.rng.random();
                }
                n.len = self.rng.random();
            }
        }
        n
    }
}

/// A valid name (the fuzzer's own names are all valid).
fn name_of(name: &str) -> WireName {
    WireName::new(name).unwrap_or(WireName::EMPTY)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use crate::fuzz::TARGET;

    fn target() -> WireName {
        WireName::new(TARGET).unwrap()
    }

    #[test]
    fn the_same_seed_sends_the_same_payloads() {
        let mut a = Generator::new(9, target(), 1);
        let mut b = Generator::new(9, target(), 1);
        for _ in 0..500 {
            assert_eq!(
                format!("{:?}", a.next_payload()),
                format!("{:?}", b.next_payload())
            );
        }
    }

    #[test]
    fn payloads_reach_every_service_and_never_drop_the_target() {
        let mut g = Generator::new(3, target(), 1);
        let (mut control, mut memory, mut stream) = (0, 0, 0);
        for _ in 0..5000 {
            match g.next_payload() {
                Payload::Control(r) => {
                    control += 1;
                    assert!(!(r.op == Op::DropMemory.code() && r.memory == target()));
                    assert!(r.timeout_ms <= MAX_BARRIER_TIMEOUT_MS);
                }
                Payload::Memory(r) => {
                    memory += 1;
                    assert!(r.timeout_ms <= MAX_BARRIER_TIMEOUT_MS);
                }
                Payload::Stream(_) => stream += 1,
            }
        }
        assert!(control > 500 && memory > 1500 && stream > 500);
    }

    #[test]
    fn payloads_mix_valid_and_refusable_requests() {
        let mut g = Generator::new(5, target(), 1);
        let (mut valid, mut invalid) = (0, 0);
        for _ in 0..5000 {
            if let Payload::Memory(r) | Payload::Control(r) = g.next_payload() {
                match r.validate_envelope() {
                    Ok(_) => valid += 1,
                    Err(_) => invalid += 1,
                }
            }
        }
        assert!(
            valid > 500 && invalid > 500,
            "{valid} valid, {invalid} invalid"
        );
    }
}
