//! Codes, names, text truncation and envelope checks.

// Test helpers outside #[test] fns may unwrap too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use sdm_proto::prelude::*;
use sdm_proto::{
    DaemonState, NAME_CAPACITY, REQUEST_FLAGS_KNOWN, SPEC_PRESENT_KNOWN, UnknownCode,
    decode_or_default, truncate_utf8, validate_name,
};

/// Round trip of every variant, and refusal of every other value in a range well past the
/// largest code.
fn check_codes<T>(all: &[T], kind: &str)
where
    T: Copy + PartialEq + std::fmt::Debug + Into<u32> + TryFrom<u32, Error = UnknownCode>,
{
    let codes: Vec<u32> = all.iter().map(|&v| v.into()).collect();
    for (&v, &c) in all.iter().zip(&codes) {
        assert_eq!(T::try_from(c), Ok(v), "{kind} {c}");
    }
    let mut sorted = codes.clone();
    sorted.sort_unstable();
    sorted.dedup();
    assert_eq!(sorted.len(), codes.len(), "{kind}: duplicate codes");
    assert_eq!(sorted, codes, "{kind}: ALL is in code order");
    for c in (0..=300).chain([u32::MAX, u32::MAX - 1, 1 << 31]) {
        if !codes.contains(&c) {
            let err = T::try_from(c).unwrap_err();
            assert_eq!(
                err,
                UnknownCode {
                    kind: err.kind,
                    value: c
                }
            );
            assert_eq!(err.kind, kind);
            assert!(err.to_string().contains(&c.to_string()));
        }
    }
}

#[test]
fn every_try_from_round_trips_and_refuses_unknown_values() {
    check_codes(Op::ALL, "Op");
    check_codes(ErrorCode::ALL, "ErrorCode");
    check_codes(Mode::ALL, "Mode");
    check_codes(Storage::ALL, "Storage");
    check_codes(ReadRule::ALL, "ReadRule");
    check_codes(Fallback::ALL, "Fallback");
    check_codes(Reallocation::ALL, "Reallocation");
    check_codes(Allocation::ALL, "Allocation");
    check_codes(DaemonState::ALL, "DaemonState");
    check_codes(JumpPolicy::ALL, "JumpPolicy");
    check_codes(MemoryState::ALL, "MemoryState");
}

#[test]
fn documented_code_values() {
    let ops: Vec<(u32, &str)> = Op::ALL.iter().map(|o| (o.code(), o.name())).collect();
    assert_eq!(
        ops,
        [
            (1, "hello"),
            (2, "status"),
            (3, "list-memories"),
            (4, "create-memory"),
            (5, "drop-memory"),
            (16, "predict"),
            (17, "write"),
            (18, "stats"),
            (19, "snapshot"),
            (20, "flush"),
            (21, "end-sequence"),
            (22, "new-sequence"),
        ]
    );
    let errors: Vec<u32> = ErrorCode::ALL.iter().map(|e| e.code()).collect();
    assert_eq!(errors, (0..=18).collect::<Vec<_>>());
    assert_eq!(ErrorCode::SamplesRefused.code(), 16);
    assert_eq!(ErrorCode::ReadOnly.code(), 17);
    assert_eq!(ErrorCode::ResendNeeded.code(), 18);
    assert_eq!(ErrorCode::ResendNeeded.name(), "resend-needed");
    assert_eq!(JumpPolicy::Flag.code(), 1);
    assert_eq!(JumpPolicy::Clamp.code(), 2);
    assert_eq!(JumpPolicy::Refuse.code(), 3);
    assert_eq!(MemoryState::Serving.code(), 1);
    assert_eq!(MemoryState::Failed.code(), 2);
    assert_eq!(STREAM_FLAG_RESENT, 2);
    assert_eq!(PREDICTION_FLAG_JUMP, 1);
    assert_eq!(PREDICTION_FLAG_CLAMPED, 2);
    assert_eq!(PREDICTION_FLAG_REFUSED, 4);
    assert_eq!(SPEC_RADIUS, 1);
    assert_eq!(SPEC_JOINT_COUNT, 0x400);
    assert_eq!(SPEC_PRESENT_KNOWN, 0x7ff);
    assert_eq!(ErrorCode::Ok.code(), 0);
    assert_eq!(ErrorCode::VersionMismatch.code(), 1);
    assert_eq!(ErrorCode::StreamGap.code(), 13);
    assert_eq!(Mode::Arithmetic.code(), 1);
    assert_eq!(Mode::Binary.code(), 2);
    assert_eq!(Mode::SumCode.code(), 3);
    assert_eq!(Storage::SingleBit.code(), 1);
    assert_eq!(Storage::Counters.code(), 2);
    assert_eq!(ReadRule::Mean.code(), 1);
    assert_eq!(ReadRule::Majority.code(), 2);
    assert_eq!(Fallback::Nearest.code(), 1);
    assert_eq!(Fallback::None.code(), 2);
    assert_eq!(Reallocation::Random.code(), 1);
    assert_eq!(Reallocation::LeastRecentlyUsed.code(), 2);
    assert_eq!(Allocation::Dynamic.code(), 1);
    assert_eq!(Allocation::Fixed.code(), 2);
    assert_eq!(REQUEST_FLAG_SKIP_MEAN_DISTANCE, 1);
    assert_eq!(REQUEST_FLAG_NO_FALLBACK, 2);
    assert_eq!(REQUEST_FLAG_MEAN_DISTANCE, 4);
    assert_eq!(MEAN_DISTANCE_EXACT_LIMIT, 16_384);
    assert_eq!(STREAM_FLAG_END_OF_SEQUENCE, 1);
}

#[test]
fn names_and_display() {
    for &e in ErrorCode::ALL {
        assert_eq!(ErrorCode::from_name(e.name()), Some(e));
        assert!(!e.to_string().is_empty());
        assert_eq!(e.is_ok(), e == ErrorCode::Ok);
    }
    assert_eq!(Op::from_name("predict"), Some(Op::Predict));
    assert_eq!(Mode::from_name("sum-code"), Some(Mode::SumCode));
    assert_eq!(Mode::from_name("nope"), None);
    assert_eq!(Op::Predict.to_string(), "predict");
    assert_eq!(ErrorCode::UnknownMemory.to_string(), "unknown memory");
}

#[test]
fn op_scopes() {
    assert!(Op::Hello.served_on_control() && Op::Hello.served_on_memory());
    for op in [
        Op::Status,
        Op::ListMemories,
        Op::CreateMemory,
        Op::DropMemory,
    ] {
        assert!(op.served_on_control() && !op.served_on_memory(), "{op}");
    }
    for op in [
        Op::Predict,
        Op::Write,
        Op::Stats,
        Op::Snapshot,
        Op::Flush,
        Op::EndSequence,
    ] {
        assert!(!op.served_on_control() && op.served_on_memory(), "{op}");
        assert!(op.needs_memory_name());
    }
    assert!(Op::CreateMemory.needs_memory_name());
    assert!(Op::DropMemory.needs_memory_name());
    assert!(!Op::Hello.needs_memory_name());
}

#[test]
fn decode_zero_as_default() {
    assert_eq!(decode_or_default::<Mode>(0), Ok(None));
    assert_eq!(decode_or_default::<Mode>(3), Ok(Some(Mode::SumCode)));
    assert!(decode_or_default::<Mode>(4).is_err());
    let mut spec = WireMemorySpec::zeroed();
    assert_eq!(spec.mode(), Ok(None));
    assert_eq!(spec.fallback(), Ok(None));
    spec.storage = 2;
    spec.read = 9;
    assert_eq!(spec.storage(), Ok(Some(Storage::Counters)));
    assert_eq!(
        spec.read_rule(),
        Err(UnknownCode {
            kind: "ReadRule",
            value: 9
        })
    );
    assert!(spec.fields.iter().all(WireField::is_default));
    assert!(!WireField::new(-185.0, 185.0, 0.1).is_default());
    assert!(
        !WireField::new(-0.0, 0.0, 0.0).is_default(),
        "only +0.0 means default"
    );
}

#[test]
fn valid_names() {
    for name in [
        "arm",
        "a",
        "ARM_2-left",
        "0",
        "-",
        "_",
        &"x".repeat(NAME_MAX_LEN),
    ] {
        let w = WireName::new(name).unwrap();
        assert_eq!(w.as_str(), Ok(name));
        assert_eq!(w.to_string(), name);
        assert_eq!(name.parse::<WireName>(), Ok(w));
        assert_eq!(validate_name(name), Ok(()));
        assert!(w.bytes[name.len()..].iter().all(|&b| b == 0));
    }
}

#[test]
fn invalid_names() {
    assert_eq!(WireName::new(""), Err(NameError::Empty));
    assert_eq!(
        WireName::new(&"x".repeat(NAME_MAX_LEN + 1)),
        Err(NameError::TooLong {
            len: NAME_MAX_LEN + 1
        })
    );
    for (name, index, byte) in [
        ("a b", 1, b' '),
        ("sdm/arm", 3, b'/'),
        ("arm.1", 3, b'.'),
        ("ärm", 0, 0xc3),
        ("arm\0", 3, 0),
        ("x\n", 1, b'\n'),
    ] {
        assert_eq!(
            WireName::new(name),
            Err(NameError::InvalidByte { index, byte }),
            "{name:?}"
        );
    }
    assert!(names::rpc_service("a/b").is_err());
    assert!(MemoryServices::new("").is_err());
    assert!(!NameError::Empty.to_string().is_empty());
}

#[test]
fn garbage_wire_names_never_panic() {
    // Deterministic pseudo-random garbage (xorshift), plus hand-picked cases.
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut cases = vec![
        WireName {
            len: u32::MAX,
            bytes: [b'a'; NAME_CAPACITY],
        },
        WireName {
            len: 60,
            bytes: [b'a'; NAME_CAPACITY],
        },
        WireName {
            len: 49,
            bytes: [b'a'; NAME_CAPACITY],
        },
        WireName {
            len: 3,
            bytes: [0xff; NAME_CAPACITY],
        },
        WireName {
            len: 0,
            bytes: [b'a'; NAME_CAPACITY],
        },
    ];
    for _ in 0..10_000 {
        let mut w = WireName::EMPTY;
        w.len = match next() % 4 {
            0 => next() as u32,
            _ => (next() % 64) as u32,
        };
        for b in &mut w.bytes {
            *b = next() as u8;
        }
        cases.push(w);
    }
    let mut valid = 0;
    for w in &cases {
        let _ = w.to_string();
        let _ = MemoryServices::from_wire(w);
        if let Ok(s) = w.as_str() {
            valid += 1;
            assert_eq!(
                WireName::new(s).as_ref(),
                Ok(w),
                "a valid WireName is canonical"
            );
        }
    }
    assert_eq!(valid, 0, "garbage is not a name");
    assert_eq!(
        cases[0].as_str(),
        Err(NameError::TooLong {
            len: u32::MAX as usize
        })
    );
    assert_eq!(cases[4].as_str(), Err(NameError::Empty));

    let mut padded = WireName::new("arm").unwrap();
    padded.bytes[10] = b'x';
    assert_eq!(
        padded.as_str(),
        Err(NameError::NonZeroPadding { index: 10 })
    );
    assert!(padded.to_string().starts_with("<invalid name"));
}

#[test]
fn service_names() {
    assert_eq!(names::stream("arm"), "sdm/arm/stream");
    assert_eq!(names::stream_wake("arm"), "sdm/arm/stream_wake");
    assert_eq!(names::rpc("arm"), "sdm/arm/rpc");
    assert_eq!(names::rpc_wake("arm"), "sdm/arm/rpc_wake");
    assert_eq!(names::reply_wake("arm"), "sdm/arm/reply_wake");
    assert_eq!(names::CONTROL, "sdm/control");
    let s = MemoryServices::new("arm").unwrap();
    assert_eq!(s.stream.as_str(), "sdm/arm/stream");
    assert_eq!(s.stream_wake.as_str(), "sdm/arm/stream_wake");
    assert_eq!(s.rpc.rpc.as_str(), "sdm/arm/rpc");
    assert_eq!(s.rpc.rpc_wake.as_str(), "sdm/arm/rpc_wake");
    assert_eq!(s.rpc.reply_wake.as_str(), "sdm/arm/reply_wake");
    assert_eq!(s.memory.as_str(), Ok("arm"));
    let c = RpcServices::control().unwrap();
    assert_eq!(c.rpc.as_str(), names::CONTROL);
    assert_eq!(c.rpc_wake.as_str(), names::CONTROL_RPC_WAKE);
    assert_eq!(c.reply_wake.as_str(), names::CONTROL_REPLY_WAKE);
    // A memory called "control" does not collide with the control services.
    let m = MemoryServices::new("control").unwrap();
    for name in [
        &m.stream,
        &m.stream_wake,
        &m.rpc.rpc,
        &m.rpc.rpc_wake,
        &m.rpc.reply_wake,
    ] {
        assert!(
            ![&c.rpc, &c.rpc_wake, &c.reply_wake].contains(&name),
            "{name}"
        );
    }
    let longest = "x".repeat(NAME_MAX_LEN);
    assert!(MemoryServices::new(&longest).is_ok());
}

#[test]
fn utf8_truncation() {
    assert_eq!(truncate_utf8("abc", 2), "ab");
    assert_eq!(truncate_utf8("abc", 3), "abc");
    assert_eq!(truncate_utf8("", 0), "");
    assert_eq!(truncate_utf8("é", 1), "");
    assert_eq!(truncate_utf8("aé", 2), "a");
    assert_eq!(truncate_utf8("a€", 3), "a");
    assert_eq!(truncate_utf8("a€", 4), "a€");

    // A message whose multi-byte characters straddle the 240-byte capacity.
    for prefix in 0..4 {
        let msg = format!("{}{}", "x".repeat(prefix), "€".repeat(100)); // 3 bytes each
        let r = Response::error(Op::Predict, 5, ErrorCode::OutOfRange, &msg);
        let stored = r.message_str();
        assert!(stored.len() <= MESSAGE_CAPACITY && stored.len() > MESSAGE_CAPACITY - 4);
        assert!(msg.starts_with(&*stored));
        assert_eq!(r.message_len as usize, stored.len());
        assert!(r.message[stored.len()..].iter().all(|&b| b == 0));
    }
    let emoji = "🦾".repeat(70); // 4 bytes each, 280 bytes
    let r = Response::error(1u32, 1, ErrorCode::Internal, &emoji);
    assert_eq!(r.message_str().len(), 240);

    // Garbage on the wire is read safely.
    let mut r = Response::ok(Op::Stats, 1);
    r.message_len = u32::MAX;
    r.message[..4].copy_from_slice(&[0xff, b'o', b'k', 0xfe]);
    assert!(r.message_str().contains("ok"));
    let mut info = WireInfo::zeroed();
    info.set_daemon_version("0.1.0-very-long-prerelease");
    assert_eq!(info.daemon_version_str(), "0.1.0-very-long-");
    info.daemon_version_len = 1000;
    let _ = info.daemon_version_str();
}

#[test]
fn request_builders_and_envelope() {
    let arm = WireName::new("arm").unwrap();
    let state = WireState::six(
        3,
        9,
        [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        [0.1, 0.2, 0.3, 0.0, 90.0, 0.0],
    );
    assert_eq!(state.joints(), &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    assert_eq!(
        WireState::new(3, 9, &state.joints_deg[..6], state.pose),
        Ok(state)
    );
    assert!(WireState::new(0, 0, &[0.0; 9], [0.0; 6]).is_err());
    let mut garbage = state;
    garbage.joint_count = 1000;
    assert_eq!(garbage.joints().len(), MAX_JOINTS);

    let cases = [
        (Request::hello(1), Op::Hello),
        (Request::status(2), Op::Status),
        (Request::list_memories(3), Op::ListMemories),
        (
            Request::create_memory(4, arm, WireMemorySpec::zeroed()),
            Op::CreateMemory,
        ),
        (Request::drop_memory(4, arm), Op::DropMemory),
        (Request::predict(5, arm, state), Op::Predict),
        (Request::write(6, arm, state), Op::Write),
        (Request::stats(7, arm), Op::Stats),
        (Request::snapshot(8, arm), Op::Snapshot),
        (Request::flush(9, arm, 77, 12), Op::Flush),
        (Request::end_sequence(10, arm, 3), Op::EndSequence),
    ];
    for (r, op) in cases {
        assert_eq!(r.version, CONTRACT_VERSION);
        assert_eq!(r.op(), Ok(op));
        assert_eq!(r.validate_envelope(), Ok(op));
        let reply = r.reply();
        assert!(reply.is_ok());
        assert_eq!(
            (reply.op, reply.request_id, reply.version),
            (r.op, r.request_id, CONTRACT_VERSION)
        );
    }
    let flush = Request::flush(9, arm, 77, 12);
    assert_eq!((flush.stream_id, flush.stream_seq), (77, 12));
    assert_eq!(Request::end_sequence(1, arm, 42).state.seq_id, 42);

    let id: u128 = 0x0123_4567_89ab_cdef_fedc_ba98_7654_3210;
    let r = Request::hello(1).with_reply_listener(id);
    assert_eq!(
        r.reply_listener,
        [0xfedc_ba98_7654_3210, 0x0123_4567_89ab_cdef]
    );
    assert_eq!(r.reply_listener_id(), id);

    let refuse = |r: Request| r.validate_envelope().unwrap_err().code;
    let good = Request::predict(5, arm, state);
    assert_eq!(refuse(Request::zeroed()), ErrorCode::VersionMismatch);
    assert_eq!(
        refuse(Request { version: 1, ..good }),
        ErrorCode::VersionMismatch,
        "a version-1 request is refused with the version code"
    );
    assert_eq!(
        refuse(Request {
            history_len: 8,
            ..good
        }),
        ErrorCode::InvalidRequest
    );
    // Unknown `spec.present` bits are CreateMemory's to refuse: a predict does not read spec.
    let mut unknown_present = good;
    unknown_present.spec.present = 1 << 11;
    assert_eq!(unknown_present.validate_envelope(), Ok(Op::Predict));
    let mut create = Request::create_memory(4, arm, WireMemorySpec::zeroed());
    create.spec.present = 1 << 11;
    assert_eq!(refuse(create), ErrorCode::InvalidRequest);
    let with_history = good.with_history(&[&[1.0; 6], &[2.0; 6]]);
    assert_eq!(with_history.history_len, 2);
    assert_eq!(with_history.history()[1][..6], [2.0; 6]);
    assert_eq!(with_history.validate_envelope(), Ok(Op::Predict));
    assert_eq!(refuse(Request { op: 0, ..good }), ErrorCode::InvalidRequest);
    assert_eq!(
        refuse(Request { op: 99, ..good }),
        ErrorCode::InvalidRequest
    );
    assert_eq!(refuse(good.with_flags(8)), ErrorCode::InvalidRequest);
    for flags in [
        REQUEST_FLAG_SKIP_MEAN_DISTANCE | REQUEST_FLAG_NO_FALLBACK,
        REQUEST_FLAG_MEAN_DISTANCE | REQUEST_FLAG_NO_FALLBACK,
    ] {
        assert_eq!(good.with_flags(flags).validate_envelope(), Ok(Op::Predict));
    }
    // Skipping the mean distance and asking for it contradict.
    assert_eq!(
        refuse(good.with_flags(REQUEST_FLAGS_KNOWN)),
        ErrorCode::InvalidRequest
    );
    assert_eq!(
        refuse(Request {
            _reserved: 1,
            ..good
        }),
        ErrorCode::InvalidRequest
    );
    let mut bad_state = good;
    bad_state.state._reserved = 1;
    assert_eq!(refuse(bad_state), ErrorCode::InvalidRequest);
    assert_eq!(
        refuse(good.with_memory(WireName::EMPTY)),
        ErrorCode::InvalidRequest
    );
    let mut bad_name = good;
    bad_name.memory.bytes[0] = b'/';
    assert_eq!(refuse(bad_name), ErrorCode::InvalidRequest);
    assert_eq!(
        Request::hello(1).validate_envelope(),
        Ok(Op::Hello),
        "hello needs no name"
    );
    // One rule for every op: the envelope always, a field only for the ops that read it.
    let mut status = Request::status(11).with_flags(8);
    status.history_len = 99;
    status.spec.present = u32::MAX;
    status.spec.mode = 99;
    assert_eq!(status.validate_envelope(), Ok(Op::Status));
    let write = Request::write(12, arm, state);
    for garbage in [
        write.with_flags(u32::MAX),
        Request {
            history_len: 99,
            ..write
        },
    ] {
        assert_eq!(garbage.validate_envelope(), Ok(Op::Write));
    }
    let mut reserved = Request::status(13);
    reserved.state._reserved = 1;
    assert_eq!(
        refuse(reserved),
        ErrorCode::InvalidRequest,
        "reserved fields are the envelope, whatever the op"
    );
    assert_eq!(
        refuse(Request {
            version: 2,
            ..status
        }),
        ErrorCode::VersionMismatch
    );

    let refusal = Request { version: 7, ..good }
        .validate_envelope()
        .unwrap_err();
    let resp = good.refuse_with(&refusal);
    assert_eq!(resp.status_code(), Ok(ErrorCode::VersionMismatch));
    assert!(resp.message_str().contains('7'));
    assert_eq!(resp.request_id, 5);
    assert_eq!(resp.version, CONTRACT_VERSION);
    let unknown = Request { op: 99, ..good }.refuse(ErrorCode::InvalidRequest, "unknown op");
    assert_eq!(unknown.op, 99, "unknown op echoed");
    assert!(!unknown.is_ok());
}

#[test]
fn the_envelope_on_a_memory_s_service_has_the_verdict_of_the_general_check() {
    let arm = WireName::new("arm").unwrap();
    let state = WireState::six(1, 0, [1.0; 6], [0.0; 6]);
    let good = Request::predict(1, arm, state);
    let mut padded = good;
    padded.memory.bytes[10] = b'x';
    let mut slash = good;
    slash.memory.bytes[0] = b'/';
    let mut too_long = good;
    too_long.memory.len = 200;
    let cases = [
        good,
        good.with_memory(WireName::new("other").unwrap()),
        good.with_memory(WireName::EMPTY),
        padded,
        slash,
        too_long,
        Request { version: 2, ..good },
        Request::hello(2),
        Request::write(3, arm, state),
        good.with_flags(8),
    ];
    for served in [arm, WireName::new("other").unwrap()] {
        for r in cases {
            assert_eq!(
                r.validate_envelope_on(&served),
                r.validate_envelope(),
                "memory {:?} on the service of {served}",
                r.memory
            );
        }
    }
}

#[test]
fn stream_sample_envelope() {
    let state = WireState::six(1, 0, [0.0; 6], [0.0; 6]);
    let s = StreamSample::new(42, 0, state);
    assert_eq!(s.validate_envelope(), Ok(()));
    assert!(!s.ends_sequence());
    let end = StreamSample {
        flags: STREAM_FLAG_END_OF_SEQUENCE,
        ..s
    };
    assert!(end.ends_sequence());
    assert_eq!(end.validate_envelope(), Ok(()));
    let code = |s: StreamSample| s.validate_envelope().unwrap_err().code;
    assert_eq!(
        code(StreamSample { version: 0, ..s }),
        ErrorCode::VersionMismatch
    );
    assert_eq!(
        code(StreamSample { flags: 4, ..s }),
        ErrorCode::InvalidRequest
    );
    assert_eq!(
        code(StreamSample { stream_id: 0, ..s }),
        ErrorCode::InvalidRequest
    );
    // `confirmed` may reach `stream_seq`, never pass it.
    let later = StreamSample::new(42, 7, state);
    assert_eq!(
        StreamSample {
            confirmed: 7,
            ..later
        }
        .validate_envelope(),
        Ok(())
    );
    assert_eq!(
        code(StreamSample {
            confirmed: 8,
            ..later
        }),
        ErrorCode::InvalidRequest
    );
    assert_eq!(StreamSample::default().version, CONTRACT_VERSION);
}

#[test]
fn response_helpers() {
    let mut r = Response::ok(Op::ListMemories, 3);
    assert!(r.is_ok());
    assert_eq!(r.status_code(), Ok(ErrorCode::Ok));
    let names: Vec<WireName> = (0..20)
        .map(|i| WireName::new(&format!("m{i}")).unwrap())
        .collect();
    assert_eq!(r.set_names(&names[..2]), 2);
    assert_eq!(r.names(), &names[..2]);
    assert_eq!(r.set_names(&names), MAX_NAMES);
    assert_eq!(r.names().len(), MAX_NAMES);
    r.names_count = u32::MAX;
    assert_eq!(r.names().len(), MAX_NAMES);
    r.status = 1000;
    assert!(r.status_code().is_err());
    assert!(!r.is_ok());

    let mut p = WirePrediction::zeroed();
    assert!(p.state().is_none());
    p.has_state = 1;
    assert!(p.state().is_some());
}

#[test]
fn defaults() {
    assert_eq!(Request::default().version, CONTRACT_VERSION);
    assert_eq!(Request::default().op, 0);
    assert_eq!(Response::default().version, CONTRACT_VERSION);
    assert_eq!(Response::zeroed().version, 0);
    assert_eq!(WireState::default(), WireState::zeroed());
    assert_eq!(WireName::default(), WireName::EMPTY);
    assert_eq!(WireMemorySpec::default(), WireMemorySpec::zeroed());
    assert_eq!(WireStats::default(), WireStats::zeroed());
    assert_eq!(WireInfo::default(), WireInfo::zeroed());
    assert_eq!(WirePrediction::default(), WirePrediction::zeroed());
    assert_eq!(field::NAMES[field::X], "x");
    assert_eq!(field::NAMES[field::YAW], "yaw");
    assert_eq!(field::NAMES[field::joint(5)], "j6");
    assert_eq!(FIELD_COUNT, 14);
}

#[test]
fn type_names_carry_the_contract_version() {
    use iceoryx2::prelude::ZeroCopySend;
    let tag = format!("sdm::v{CONTRACT_VERSION}::");
    // SAFETY: `type_name` is an unsafe trait fn in iceoryx2 but only returns a string.
    let names = unsafe {
        [
            (Request::type_name(), "Request"),
            (Response::type_name(), "Response"),
            (StreamSample::type_name(), "StreamSample"),
            (WireState::type_name(), "WireState"),
            (WireName::type_name(), "WireName"),
            (WireMemorySpec::type_name(), "WireMemorySpec"),
            (WireField::type_name(), "WireField"),
            (WirePrediction::type_name(), "WirePrediction"),
            (WireStats::type_name(), "WireStats"),
            (WireInfo::type_name(), "WireInfo"),
        ]
    };
    for (name, ty) in names {
        assert_eq!(name, format!("{tag}{ty}"));
    }
}
