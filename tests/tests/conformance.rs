//! Conformance with `proto/LAYOUT.md` (issue 23 item 7): one row per documented error code
//! (and per case of "Cases a client meets"), each built from raw wire structs — what a client
//! written from LAYOUT.md alone would send — against a real `sdmd`, asserting the exact code
//! and, for barriers, the report.
//!
//! Codes no row provokes, and where they are covered instead:
//! - `storage-failure`: integrity.rs,
//!   `a_failing_memory_does_not_take_the_others_down_and_a_failed_snapshot_is_retried` (a file
//!   size limit makes a memory's log and snapshot fail);
//! - `read-only`: replica.rs, `a_follower_refuses_writes_and_follows_create_and_drop` (it
//!   needs a leader and a follower over Zenoh);
//! - `internal`: a daemon bug, which no request can provoke on purpose;
//! - `limit-reached` for client slots (`max_clients`): the client reports it itself, never
//!   the daemon — clients.rs. `limit-reached` from the daemon has rows below.
//!
//! `shutting-down` has a test of its own below (it stops the daemon), and so has the
//! refusal iceoryx2 gives a peer of another contract version before any request is sent.

#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::cell::Cell;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use sdm_client::State;
use sdm_tests::wire::{
    self, ErrorCode, Op, Request, Response, SPEC_CAPACITY, SPEC_FOLDS, SPEC_JOINT_COUNT,
    SPEC_MIN_ACTIVE, SPEC_MIN_STEP, SPEC_RADIUS, WireField, WireMemorySpec, WireName, WireState,
};
use sdm_tests::{Daemon, DaemonOptions, Domain, Raw, RawStream, demo, raw_node, spread_state};

/// What the rows share: one daemon, raw ports on its control service and on memory `arm`,
/// and counters that give every row its own sequence ids and stream ids, so that no row
/// depends on another.
struct Ctx {
    domain: String,
    arm: WireName,
    memory: Raw,
    control: Raw,
    next_seq: Cell<u32>,
    next_stream: Cell<u64>,
    next_id: Cell<u64>,
}

impl Ctx {
    fn id(&self) -> u64 {
        let id = self.next_id.get();
        self.next_id.set(id + 1);
        id
    }

    /// A sequence id no other row uses.
    fn seq(&self) -> u32 {
        let s = self.next_seq.get();
        self.next_seq.set(s + 1);
        s
    }

    /// A request of `op` for memory `arm`, everything else zero.
    fn req(&self, op: Op) -> Request {
        Request::new(op, self.id()).with_memory(self.arm)
    }

    fn call(&self, r: Request) -> Response {
        self.memory.call(r)
    }

    fn call_control(&self, r: Request) -> Response {
        self.control.call(r)
    }

    /// A stream of its own on memory `arm`.
    fn stream(&self) -> RawStream {
        let id = self.next_stream.get();
        self.next_stream.set(id + 1);
        RawStream::open(&self.domain, "arm", id)
    }

    /// `Write` of `s` on `arm`.
    fn write(&self, s: &State) -> Response {
        self.call(self.req(Op::Write).with_state(wire_state(s)))
    }

    fn stats(&self) -> wire::WireStats {
        let r = self.call(self.req(Op::Stats));
        assert!(r.is_ok(), "stats: {}", r.message_str());
        r.stats
    }

    /// `CreateMemory` of `name` with `spec`, on the control service.
    fn create(&self, name: &str, spec: WireMemorySpec) -> Response {
        let name = WireName::new(name).unwrap();
        self.call_control(Request::create_memory(self.id(), name, spec))
    }
}

fn wire_state(s: &State) -> WireState {
    WireState::new(s.seq_id, s.index, s.angles(), s.pose).unwrap()
}

/// A state of sequence `seq` that stays well inside the default field ranges.
fn state(seq: u32, i: u32) -> State {
    spread_state(seq, i)
}

/// A spec with only the given numbers set.
fn spec(edit: impl FnOnce(&mut WireMemorySpec)) -> WireMemorySpec {
    let mut s = WireMemorySpec::zeroed();
    edit(&mut s);
    s
}

/// A row's answer and whatever it found wrong besides the code.
struct Answer {
    response: Response,
    problems: Vec<String>,
}

impl Answer {
    fn of(response: Response) -> Self {
        Self {
            response,
            problems: Vec::new(),
        }
    }

    /// Notes `what` as a problem unless `holds`.
    fn expect(mut self, holds: bool, what: impl Into<String>) -> Self {
        if !holds {
            self.problems.push(what.into());
        }
        self
    }

    /// A barrier's report must be exactly: `missing`, `refused`, and these ranges and refused
    /// sample numbers.
    fn report(self, missing: u64, refused: u64, ranges: &[[u64; 2]], refused_seqs: &[u64]) -> Self {
        let r = self.response.report;
        let seen = format!(
            "report: missing {}, refused {}, ranges {:?}, refused_seqs {:?}",
            r.missing,
            r.refused,
            r.ranges(),
            r.refused_seqs()
        );
        self.expect(
            r.missing == missing
                && r.refused == refused
                && r.ranges() == ranges
                && r.refused_seqs() == refused_seqs,
            seen,
        )
    }
}

struct Row {
    case: &'static str,
    code: ErrorCode,
    run: fn(&Ctx) -> Answer,
}

/// Sends good sample 0 and then sample 1 changed by `edit`, and flushes both: the barrier
/// must say that sample 1 arrived and was refused.
fn refused_sample(c: &Ctx, edit: fn(&mut wire::StreamSample)) -> Answer {
    let s = c.stream();
    let seq = c.seq();
    s.send(0, &state(seq, 0));
    s.send_with(1, &state(seq, 1), edit);
    let r = s.flush(c.id(), 1, 2000);
    Answer::of(r).report(0, 1, &[], &[1])
}

fn rows() -> Vec<Row> {
    vec![
        // --- ok -------------------------------------------------------------------------
        Row {
            case: "Stats",
            code: ErrorCode::Ok,
            run: |c| Answer::of(c.call(c.req(Op::Stats))),
        },
        Row {
            case: "Hello on sdm/arm/rpc naming arm",
            code: ErrorCode::Ok,
            run: |c| {
                let r = c.call(c.req(Op::Hello));
                Answer::of(r).expect(r.info.pid != 0, "Hello fills info")
            },
        },
        Row {
            case: "Status with flags 0x8, history_len 99, every spec.present bit (fields it does not read)",
            code: ErrorCode::Ok,
            run: |c| {
                let mut r = Request::status(c.id()).with_flags(8);
                r.history_len = 99;
                r.spec.present = u32::MAX;
                r.spec.mode = 99;
                r.timeout_ms = u32::MAX;
                Answer::of(c.call_control(r))
            },
        },
        Row {
            case: "Stats with a NaN state, history_len 99 and garbage flags (fields it does not read)",
            code: ErrorCode::Ok,
            run: |c| {
                let mut r = c.req(Op::Stats).with_flags(u32::MAX);
                r.history_len = 99;
                r.state.joint_count = 99;
                r.state.joints_deg = [f64::NAN; 8];
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "Write with garbage flags and spec (fields it does not read)",
            code: ErrorCode::Ok,
            run: |c| {
                let mut r = c.req(Op::Write).with_state(wire_state(&state(c.seq(), 0)));
                r.flags = u32::MAX;
                r.history_len = 99;
                r.spec.present = u32::MAX;
                let r = c.call(r);
                Answer::of(r).expect(r.report.applied == 1, "report.applied 1")
            },
        },
        Row {
            case: "a Write repeated exactly is a repeat: report.applied 0, counted",
            code: ErrorCode::Ok,
            run: |c| {
                let seq = c.seq();
                let first = c.write(&state(seq, 0));
                let second = c.write(&state(seq, 1));
                let before = c.stats();
                let again = c.write(&state(seq, 1));
                let after = c.stats();
                Answer::of(again)
                    .expect(first.is_ok() && second.is_ok(), "the first two writes ok")
                    .expect(second.report.applied == 1, "the second write applied")
                    .expect(again.report.applied == 0, "report.applied 0 for the repeat")
                    .expect(after.writes == before.writes, "nothing written twice")
                    .expect(after.duplicates == before.duplicates + 1, "duplicates + 1")
            },
        },
        Row {
            case: "Writes closer than min_step are merged by conditioning, as streamed states are",
            code: ErrorCode::Ok,
            run: |c| {
                let seq = c.seq();
                let kept = state(seq, 0);
                let near = |i: u32, by: f64| {
                    let mut s = kept;
                    s.index = i;
                    s.joints[1] += by;
                    s
                };
                let before = c.stats();
                c.write(&kept);
                c.write(&near(1, 1.0));
                let last = c.write(&near(2, 2.0));
                let after = c.stats();
                // arm conditions at 6°: 1 held back, then superseded by 2 (merged), 2 held.
                Answer::of(last)
                    .expect(last.report.applied == 1, "a merged write is taken")
                    .expect(after.merged == before.merged + 1, "merged + 1")
                    .expect(after.writes == before.writes, "nothing written yet")
            },
        },
        Row {
            case: "EndSequence of a sequence never opened",
            code: ErrorCode::Ok,
            run: |c| {
                let r = c.call(Request::end_sequence(c.id(), c.arm, c.seq()));
                Answer::of(r).expect(r.message_str().contains("not open"), "message says so")
            },
        },
        Row {
            case: "EndSequence twice",
            code: ErrorCode::Ok,
            run: |c| {
                let seq = c.seq();
                c.write(&state(seq, 0));
                let before = c.stats();
                let first = c.call(Request::end_sequence(c.id(), c.arm, seq));
                let second = c.call(Request::end_sequence(c.id(), c.arm, seq));
                let after = c.stats();
                Answer::of(second)
                    .expect(first.is_ok() && first.message_len == 0, "the first ends it")
                    .expect(second.message_str().contains("not open"), "message says so")
                    .expect(
                        after.applied_seq == before.applied_seq + 1,
                        "only the first is logged",
                    )
            },
        },
        Row {
            case: "EndSequence of a sequence the stream's end flag ended, with a barrier",
            code: ErrorCode::Ok,
            run: |c| {
                let s = c.stream();
                let seq = c.seq();
                s.send(0, &state(seq, 0));
                s.send_with(1, &state(seq, 1), |x| {
                    x.flags = wire::STREAM_FLAG_END_OF_SEQUENCE;
                });
                let mut r = Request::end_sequence(c.id(), c.arm, seq).with_stream(s.id, 1);
                r.timeout_ms = 2000;
                let r = c.call(r);
                Answer::of(r)
                    .report(0, 0, &[], &[])
                    .expect(r.report.applied == 2, "both samples applied")
                    .expect(r.message_str().contains("not open"), "message says so")
            },
        },
        Row {
            case: "stream samples after the end flag start a new pairing of that seq_id",
            code: ErrorCode::Ok,
            run: |c| {
                let s = c.stream();
                let seq = c.seq();
                let before = c.stats();
                s.send(0, &state(seq, 0));
                s.send_with(1, &state(seq, 1), |x| {
                    x.flags = wire::STREAM_FLAG_END_OF_SEQUENCE;
                });
                // Index 0 again, and 1: a new take of the same seq_id.
                s.send(2, &state(seq, 0));
                s.send(3, &state(seq, 1));
                let r = s.flush(c.id(), 3, 2000);
                let after = c.stats();
                Answer::of(r)
                    .report(0, 0, &[], &[])
                    .expect(r.report.applied == 4, "every sample taken")
                    .expect(
                        after.writes == before.writes + 2,
                        "two pairs, none across the end",
                    )
            },
        },
        Row {
            case: "Flush with timeout_ms above the 60 s cap is not refused",
            code: ErrorCode::Ok,
            run: |c| {
                let s = c.stream();
                s.send(0, &state(c.seq(), 0));
                let r = s.flush(c.id(), 0, u32::MAX);
                Answer::of(r)
                    .report(0, 0, &[], &[])
                    .expect(r.report.applied == 1, "applied 1")
            },
        },
        Row {
            case: "a stream sample with stream_id 0 is refused and counted, reported to no stream",
            code: ErrorCode::Ok,
            run: |c| {
                let s = c.stream();
                let before = c.stats();
                s.send_with(0, &state(c.seq(), 0), |x| x.stream_id = 0);
                let r = c.call(c.req(Op::Stats));
                Answer::of(r).expect(
                    r.stats.stream_refused == before.stream_refused + 1,
                    "stream_refused + 1",
                )
            },
        },
        Row {
            case: "Predict: step is the distance to the prediction, also without a jump",
            code: ErrorCode::Ok,
            run: |c| {
                // A memory of its own: explicit radius, no conditioning, derived jump limit,
                // policy flag (the defaults).
                let created = c.create(
                    "steps",
                    spec(|s| {
                        s.present = SPEC_RADIUS | SPEC_MIN_STEP;
                        s.radius = 10.0;
                    }),
                );
                assert!(created.is_ok(), "{}", created.message_str());
                let steps = Raw::open(&c.domain, "steps");
                let name = WireName::new("steps").unwrap();
                let states = demo(1, 12);
                for s in &states {
                    let w = steps.call(Request::write(c.id(), name, wire_state(s)));
                    assert!(w.is_ok(), "{}", w.message_str());
                }
                let query = wire_state(&states[4]);
                let r = steps.call(Request::predict(c.id(), name, query));
                let p = r.prediction;
                let euclid = p
                    .state()
                    .map(|s| {
                        (0..6)
                            .map(|j| (s.joints_deg[j] - query.joints_deg[j]).powi(2))
                            .sum::<f64>()
                            .sqrt()
                    })
                    .unwrap_or(f64::NAN);
                Answer::of(r)
                    .expect(p.has_state == 1, "a prediction")
                    .expect(p.flags == 0, format!("no jump (flags {:#x})", p.flags))
                    .expect(p.max_step.is_finite(), "a derived limit")
                    .expect(
                        (p.step - euclid).abs() < 1e-9,
                        format!("step {} is the distance {euclid}", p.step),
                    )
            },
        },
        // --- version-mismatch ----------------------------------------------------------
        Row {
            case: "version 1 on a memory's service",
            code: ErrorCode::VersionMismatch,
            run: |c| {
                let mut r = c.req(Op::Stats);
                r.version = 1;
                let r = c.call(r);
                Answer::of(r).expect(r.version == wire::CONTRACT_VERSION, "the daemon's version")
            },
        },
        Row {
            case: "version 2 on control, checked before anything else",
            code: ErrorCode::VersionMismatch,
            run: |c| {
                let mut r = Request::status(c.id());
                r.version = 2;
                r.op = 4242;
                r._reserved = 1;
                Answer::of(c.call_control(r))
            },
        },
        // --- unknown-memory --------------------------------------------------------------
        Row {
            case: "Hello on control naming a memory not served",
            code: ErrorCode::UnknownMemory,
            run: |c| {
                let r = Request::hello(c.id()).with_memory(WireName::new("nosuch").unwrap());
                Answer::of(c.call_control(r))
            },
        },
        Row {
            case: "DropMemory of a memory not served",
            code: ErrorCode::UnknownMemory,
            run: |c| {
                let r = Request::drop_memory(c.id(), WireName::new("nosuch").unwrap());
                Answer::of(c.call_control(r))
            },
        },
        // --- invalid-number --------------------------------------------------------------
        Row {
            case: "Predict with a NaN joint",
            code: ErrorCode::InvalidNumber,
            run: |c| {
                let mut q = wire_state(&state(1, 0));
                q.joints_deg[2] = f64::NAN;
                Answer::of(c.call(c.req(Op::Predict).with_state(q)))
            },
        },
        Row {
            case: "Write with an infinite pose value",
            code: ErrorCode::InvalidNumber,
            run: |c| {
                let mut s = wire_state(&state(c.seq(), 0));
                s.pose[4] = f64::NEG_INFINITY;
                Answer::of(c.call(c.req(Op::Write).with_state(s)))
            },
        },
        Row {
            case: "CreateMemory with a NaN radius",
            code: ErrorCode::InvalidNumber,
            run: |c| {
                Answer::of(c.create(
                    "nan",
                    spec(|s| {
                        s.present = SPEC_RADIUS;
                        s.radius = f64::NAN;
                    }),
                ))
            },
        },
        // --- out-of-range ----------------------------------------------------------------
        Row {
            case: "Predict with a joint at 400°",
            code: ErrorCode::OutOfRange,
            run: |c| {
                let mut q = wire_state(&state(1, 0));
                q.joints_deg[0] = 400.0;
                Answer::of(c.call(c.req(Op::Predict).with_state(q)))
            },
        },
        Row {
            case: "CreateMemory with a field whose range is empty",
            code: ErrorCode::OutOfRange,
            run: |c| {
                Answer::of(c.create(
                    "field",
                    spec(|s| s.fields[0] = WireField::new(10.0, -10.0, 0.5)),
                ))
            },
        },
        Row {
            case: "CreateMemory with a field that is not a whole number of levels",
            code: ErrorCode::OutOfRange,
            run: |c| {
                Answer::of(c.create(
                    "levels",
                    spec(|s| s.fields[1] = WireField::new(0.0, 1.0, 0.3)),
                ))
            },
        },
        Row {
            case: "CreateMemory with 9 folds",
            code: ErrorCode::OutOfRange,
            run: |c| {
                Answer::of(c.create(
                    "folds",
                    spec(|s| {
                        s.present = SPEC_FOLDS;
                        s.folds = 9;
                    }),
                ))
            },
        },
        // --- wrong-dimension -------------------------------------------------------------
        Row {
            case: "Write with joint_count 7",
            code: ErrorCode::WrongDimension,
            run: |c| {
                let mut s = wire_state(&state(c.seq(), 0));
                s.joint_count = 7;
                Answer::of(c.call(c.req(Op::Write).with_state(s)))
            },
        },
        Row {
            case: "Write with a nonzero joint slot past the sixth",
            code: ErrorCode::WrongDimension,
            run: |c| {
                let mut s = wire_state(&state(c.seq(), 0));
                s.joints_deg[7] = 1.0;
                Answer::of(c.call(c.req(Op::Write).with_state(s)))
            },
        },
        Row {
            case: "Predict with a nonzero joint slot past the sixth",
            code: ErrorCode::WrongDimension,
            run: |c| {
                let mut q = wire_state(&state(1, 0));
                q.joints_deg[6] = 1.0;
                Answer::of(c.call(c.req(Op::Predict).with_state(q)))
            },
        },
        Row {
            case: "Predict with a history entry's slot past the sixth nonzero",
            code: ErrorCode::WrongDimension,
            run: |c| {
                let q = wire_state(&state(1, 1));
                let mut r = c.req(Op::Predict).with_state(q).with_history(&[&[0.0; 6]]);
                r.history[0][6] = 1.0;
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "Predict with a history entry past history_len nonzero",
            code: ErrorCode::WrongDimension,
            run: |c| {
                let q = wire_state(&state(1, 1));
                let mut r = c.req(Op::Predict).with_state(q).with_history(&[&[0.0; 6]]);
                r.history[2][0] = 1.0;
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "CreateMemory of 5 joints with a field of the sixth",
            code: ErrorCode::WrongDimension,
            run: |c| {
                Answer::of(c.create(
                    "five",
                    spec(|s| {
                        s.present = SPEC_JOINT_COUNT;
                        s.joint_count = 5;
                        s.fields[5] = WireField::new(-90.0, 90.0, 0.5);
                    }),
                ))
            },
        },
        Row {
            case: "CreateMemory with joint_count 9",
            code: ErrorCode::OutOfRange,
            run: |c| {
                Answer::of(c.create(
                    "nine",
                    spec(|s| {
                        s.present = SPEC_JOINT_COUNT;
                        s.joint_count = 9;
                    }),
                ))
            },
        },
        // --- invalid-request -------------------------------------------------------------
        Row {
            case: "an unknown op",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let mut r = c.req(Op::Stats);
                r.op = 4242;
                let r = c.call(r);
                Answer::of(r).expect(r.op == 4242, "the op echoed")
            },
        },
        Row {
            case: "Predict with history_len 8",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let mut r = c.req(Op::Predict).with_state(wire_state(&state(1, 0)));
                r.history_len = 8;
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "Predict with an unknown flag",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let r = c.req(Op::Predict).with_state(wire_state(&state(1, 0)));
                Answer::of(c.call(r.with_flags(0x8)))
            },
        },
        Row {
            case: "Predict with flags 0x1 and 0x4 together",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let r = c.req(Op::Predict).with_state(wire_state(&state(1, 0)));
                Answer::of(c.call(r.with_flags(0x5)))
            },
        },
        Row {
            case: "Stats with _reserved nonzero",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let mut r = c.req(Op::Stats);
                r._reserved = 1;
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "Status with state._reserved nonzero (reserved fields are the envelope)",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let mut r = Request::status(c.id());
                r.state._reserved = 1;
                Answer::of(c.call_control(r))
            },
        },
        Row {
            case: "Hello on sdm/arm/rpc naming another memory",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let r = Request::hello(c.id()).with_memory(WireName::new("other").unwrap());
                Answer::of(c.call(r))
            },
        },
        Row {
            case: "Hello on sdm/arm/rpc naming no memory",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.call(Request::hello(c.id()))),
        },
        Row {
            case: "Stats on sdm/arm/rpc naming another memory",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.call(Request::stats(c.id(), WireName::new("other").unwrap()))),
        },
        Row {
            case: "a control op on a memory's service",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.call(c.req(Op::ListMemories))),
        },
        Row {
            case: "a memory op on control",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.call_control(c.req(Op::Stats))),
        },
        Row {
            case: "a memory name with a byte outside [A-Za-z0-9_-]",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                let mut name = WireName::new("a").unwrap();
                name.bytes[0] = b'/';
                Answer::of(c.call_control(Request::drop_memory(c.id(), name)))
            },
        },
        Row {
            case: "CreateMemory with allocation = fixed",
            code: ErrorCode::InvalidRequest,
            run: |c| {
                Answer::of(c.create(
                    "fixed",
                    spec(|s| s.allocation = wire::Allocation::Fixed.code()),
                ))
            },
        },
        Row {
            case: "CreateMemory with an unknown mode",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.create("mode", spec(|s| s.mode = 99))),
        },
        Row {
            case: "CreateMemory with an unknown present bit",
            code: ErrorCode::InvalidRequest,
            run: |c| Answer::of(c.create("present", spec(|s| s.present = 1 << 11))),
        },
        // --- already-exists --------------------------------------------------------------
        Row {
            case: "CreateMemory of arm",
            code: ErrorCode::AlreadyExists,
            run: |c| Answer::of(c.create("arm", WireMemorySpec::zeroed())),
        },
        // --- sequence-not-increasing -----------------------------------------------------
        Row {
            case: "Write of an index below the sequence's last",
            code: ErrorCode::SequenceNotIncreasing,
            run: |c| {
                let seq = c.seq();
                c.write(&state(seq, 5));
                Answer::of(c.write(&state(seq, 3)))
            },
        },
        Row {
            case: "Write of the sequence's last index with other joints",
            code: ErrorCode::SequenceNotIncreasing,
            run: |c| {
                let seq = c.seq();
                c.write(&state(seq, 5));
                let mut other = state(seq, 5);
                other.joints[0] += 10.0;
                Answer::of(c.write(&other))
            },
        },
        // --- busy ------------------------------------------------------------------------
        Row {
            case: "a 65th barrier waiting on one memory",
            code: ErrorCode::Busy,
            run: busy,
        },
        // --- config-conflict -------------------------------------------------------------
        Row {
            case: "CreateMemory binary with read = mean",
            code: ErrorCode::ConfigConflict,
            run: |c| {
                Answer::of(c.create(
                    "binmean",
                    spec(|s| {
                        s.mode = wire::Mode::Binary.code();
                        s.read = wire::ReadRule::Mean.code();
                    }),
                ))
            },
        },
        Row {
            case: "CreateMemory with min_active above capacity",
            code: ErrorCode::ConfigConflict,
            run: |c| {
                Answer::of(c.create(
                    "active",
                    spec(|s| {
                        s.present = SPEC_CAPACITY | SPEC_MIN_ACTIVE;
                        s.capacity = 10;
                        s.min_active = 20;
                    }),
                ))
            },
        },
        // --- stream-gap ------------------------------------------------------------------
        Row {
            case: "a flush over a stream with a hole",
            code: ErrorCode::StreamGap,
            run: |c| {
                let s = c.stream();
                let seq = c.seq();
                for (n, i) in [(0, 0), (1, 1), (3, 3)] {
                    s.send(n, &state(seq, i));
                }
                let r = s.flush(c.id(), 3, 2000);
                Answer::of(r).report(1, 0, &[[2, 2]], &[])
            },
        },
        Row {
            case: "a flush with timeout_ms 0 for a sample not sent yet",
            code: ErrorCode::StreamGap,
            run: |c| {
                let s = c.stream();
                s.send(0, &state(c.seq(), 0));
                let r = s.flush(c.id(), 1, 0);
                Answer::of(r)
                    .report(0, 0, &[], &[])
                    .expect(r.report.next_seq == 1, "report.next_seq 1")
            },
        },
        Row {
            case: "a stream that starts at 5: resend-needed, then a gap",
            code: ErrorCode::StreamGap,
            run: |c| {
                let s = c.stream();
                let seq = c.seq();
                for n in 5..10 {
                    s.send(n, &state(seq, n as u32));
                }
                let first = s.flush(c.id(), 9, 2000);
                let second = s.flush(c.id(), 9, 2000);
                Answer::of(second)
                    .expect(
                        first.status_code() == Ok(ErrorCode::ResendNeeded),
                        format!("the first barrier: {}", first.message_str()),
                    )
                    .expect(first.report.next_seq == 0, "from 0")
                    .report(10, 0, &[[0, 9]], &[])
            },
        },
        // --- limit-reached ---------------------------------------------------------------
        Row {
            case: "CreateMemory with a capacity above the maximum",
            code: ErrorCode::LimitReached,
            run: |c| {
                Answer::of(c.create(
                    "bomb",
                    spec(|s| {
                        s.present = SPEC_CAPACITY;
                        s.capacity = u32::MAX;
                    }),
                ))
            },
        },
        Row {
            case: "NewSequence once sequence id 4294967295 is taken",
            code: ErrorCode::LimitReached,
            run: |c| {
                let created = c.create("full", WireMemorySpec::zeroed());
                assert!(created.is_ok(), "{}", created.message_str());
                let full = Raw::open(&c.domain, "full");
                let name = WireName::new("full").unwrap();
                let last = wire_state(&state(u32::MAX, 0));
                let w = full.call(Request::write(c.id(), name, last));
                Answer::of(full.call(Request::new_sequence(c.id(), name)))
                    .expect(w.is_ok(), format!("the write: {}", w.message_str()))
            },
        },
        // --- samples-refused -------------------------------------------------------------
        Row {
            case: "a stream sample of version 1",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.version = 1),
        },
        Row {
            case: "a stream sample with flag 0x4",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.flags = 0x4),
        },
        Row {
            case: "a stream sample with state._reserved nonzero",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.state._reserved = 7),
        },
        Row {
            case: "a stream sample whose confirmed lies above its stream_seq",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.confirmed = 5),
        },
        Row {
            case: "a stream sample with a NaN joint",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.state.joints_deg[3] = f64::NAN),
        },
        Row {
            case: "a stream sample with a nonzero joint slot past the sixth",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.state.joints_deg[6] = 1.0),
        },
        Row {
            case: "a stream sample whose index does not increase",
            code: ErrorCode::SamplesRefused,
            run: |c| refused_sample(c, |x| x.state.index = 0),
        },
        // --- resend-needed ---------------------------------------------------------------
        Row {
            case: "a flush for a stream this daemon has no sample of",
            code: ErrorCode::ResendNeeded,
            run: |c| {
                let s = c.stream();
                let r = s.flush(c.id(), 3, 2000);
                Answer::of(r)
                    .expect(r.report.next_seq == 0, "report.next_seq 0")
                    .expect(r.report.stream_id == s.id, "report.stream_id")
            },
        },
    ]
}

/// 64 barriers wait for samples of one stream (16 clients, 4 requests each: iceoryx2's limit
/// per client); one more is `busy`. Then the samples come and the 64 are answered `ok`, so
/// that no barrier is left for the rows after this one.
fn busy(c: &Ctx) -> Answer {
    let s = c.stream();
    let seq = c.seq();
    s.send(0, &state(seq, 0));
    let upto = 64;
    let ports: Vec<Raw> = (0..17).map(|_| Raw::open(&c.domain, "arm")).collect();
    let barrier = |id| {
        let mut r = Request::flush(id, c.arm, s.id, upto);
        r.timeout_ms = 30_000;
        r
    };
    let mut pending: Vec<_> = ports
        .iter()
        .flat_map(|p| (0..4).map(move |_| p))
        .take(65)
        .map(|p| p.send(barrier(c.id())))
        .collect();
    // Exactly one is answered while the other 64 wait for their samples: that one's answer
    // is the row's.
    let mut first = None;
    let deadline = Instant::now() + Duration::from_secs(20);
    while first.is_none() {
        for (i, p) in pending.iter().enumerate() {
            if let Some(r) = p.receive().unwrap() {
                first = Some((i, *r.payload()));
                break;
            }
        }
        assert!(Instant::now() < deadline, "no barrier was answered");
        std::thread::sleep(Duration::from_millis(1));
    }
    let (i, response) = first.unwrap();
    pending.remove(i);
    for n in 1..=upto {
        s.send(n, &state(seq, n as u32));
    }
    let mut waited_ok = 0;
    for p in &pending {
        let deadline = Instant::now() + Duration::from_secs(20);
        let r = loop {
            if let Some(r) = p.receive().unwrap() {
                break *r.payload();
            }
            assert!(
                Instant::now() < deadline,
                "a waiting barrier was not answered"
            );
            std::thread::sleep(Duration::from_millis(1));
        };
        waited_ok += usize::from(r.is_ok());
    }
    Answer::of(response).expect(
        waited_ok == 64,
        format!("the 64 waiting barriers answer ok once the samples came ({waited_ok} did)"),
    )
}

#[test]
fn every_documented_code_is_answered_as_layout_md_says() {
    let domain = Domain::new("conform");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let ctx = Ctx {
        domain: domain.name().to_owned(),
        arm: WireName::new("arm").unwrap(),
        memory: Raw::open(domain.name(), "arm"),
        control: Raw::open_control(domain.name()),
        next_seq: Cell::new(1000),
        next_stream: Cell::new(0xc0_0000),
        next_id: Cell::new(1),
    };
    let rows = rows();
    let mut failures = Vec::new();
    for row in &rows {
        let answer = (row.run)(&ctx);
        let got = answer.response.status_code();
        if got != Ok(row.code) {
            failures.push(format!(
                "{}: expected {}, got {:?} ({})",
                row.case,
                row.code.name(),
                got.map(ErrorCode::name),
                answer.response.message_str()
            ));
        }
        for p in answer.problems {
            failures.push(format!("{}: {p}", row.case));
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    // Every code is in the table, or named in the module docs as covered elsewhere.
    let elsewhere = [
        ErrorCode::StorageFailure,
        ErrorCode::ShuttingDown,
        ErrorCode::Internal,
        ErrorCode::ReadOnly,
    ];
    for code in ErrorCode::ALL {
        assert!(
            rows.iter().any(|r| r.code == *code) || elsewhere.contains(code),
            "no row for {}",
            code.name()
        );
    }
}

#[test]
fn requests_that_arrive_while_the_daemon_stops_are_shutting_down() {
    let domain = Domain::new("confstop");
    let dir = tempfile::tempdir().unwrap();
    let options = DaemonOptions {
        args: vec!["--shutdown-grace-ms".into(), "3000".into()],
        ..DaemonOptions::default()
    };
    let mut daemon = Daemon::start(domain.name(), dir.path(), &options);
    let raw = Raw::open(domain.name(), "arm");
    let arm = WireName::new("arm").unwrap();
    // The SHUTDOWN event says the daemon stops; what arrives from then on is refused.
    let ids =
        sdm_tests::term_and_await_shutdown(raw.node(), &daemon, "arm", Duration::from_secs(10));
    assert!(ids.contains(&wire::wake_id::SHUTDOWN), "SHUTDOWN: {ids:?}");
    let r = raw.call(Request::stats(1, arm));
    assert_eq!(
        r.status_code(),
        Ok(ErrorCode::ShuttingDown),
        "{}",
        r.message_str()
    );
    assert!(
        daemon
            .wait(Duration::from_secs(20))
            .is_some_and(|s| s.success())
    );
}

/// What a peer of contract version 1 registers: its own type names and sizes.
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("sdm::v1::Request")]
struct OldRequest {
    version: u32,
    op: u32,
    rest: [u64; 100],
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("sdm::v1::Response")]
struct OldResponse {
    version: u32,
    status: u32,
    rest: [u64; 300],
}

#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("sdm::v1::StreamSample")]
struct OldSample {
    version: u32,
    flags: u32,
    rest: [u64; 18],
}

#[test]
fn a_peer_of_another_contract_version_cannot_open_the_services() {
    let domain = Domain::new("confv1");
    let dir = tempfile::tempdir().unwrap();
    let _daemon = Daemon::start(domain.name(), dir.path(), &DaemonOptions::default());
    let node = raw_node(domain.name());
    let rpc = |name: ServiceName| {
        node.service_builder(&name)
            .request_response::<OldRequest, OldResponse>()
            .open()
            .map(drop)
            .map_err(|e| format!("{e:?}"))
    };
    for service in [
        wire::names::control_service().unwrap(),
        wire::names::rpc_service("arm").unwrap(),
    ] {
        assert_eq!(
            rpc(service),
            Err("IncompatibleRequestOrResponseType".to_owned())
        );
    }
    let stream = node
        .service_builder(&wire::names::stream_service("arm").unwrap())
        .publish_subscribe::<OldSample>()
        .open()
        .map(drop)
        .map_err(|e| format!("{e:?}"));
    assert_eq!(stream, Err("IncompatibleTypes".to_owned()));
}
