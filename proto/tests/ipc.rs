//! The contract types on real iceoryx2 services: one request and its response, with the wake
//! events, a short stream, and the QoS checks that make mismatched peers fail.

// Test helpers outside #[test] fns may unwrap too.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::time::{Duration, SystemTime, UNIX_EPOCH};

use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::*;
use sdm_proto::prelude::*;

const TIMEOUT: Duration = Duration::from_secs(5);

/// An iceoryx2 domain no other test (or daemon) uses. Declare it before the nodes, so that it
/// is dropped after them.
struct Domain {
    config: Config,
}

impl Domain {
    fn new(test: &str) -> Self {
        let nanos = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        // The prefix is the whole isolation: processes with another prefix see nothing.
        let mut config = Config::default();
        config.global.prefix =
            FileName::new(format!("sdmtest_{test}_{}_{nanos}_", std::process::id()).as_bytes())
                .unwrap();
        Self { config }
    }
}

impl Drop for Domain {
    fn drop(&mut self) {
        // Dropping the last node removes every service and port, but not the domain's 16-byte
        // node counter in /dev/shm (`<prefix>…node.0_10_0.global_mgmt`); remove it too.
        // SAFETY: all nodes of this private domain are gone and no other process uses it.
        let _ =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) };
    }
}

fn node(config: &Config) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(config)
        .create::<ipc::Service>()
        .unwrap()
}

fn drain(listener: &iceoryx2::port::listener::Listener<ipc::Service>) -> Vec<usize> {
    let mut ids = Vec::new();
    listener.try_wait(|e| ids.push(e.id.as_value())).unwrap();
    ids
}

#[test]
fn request_response_round_trip_with_wake_events() {
    let domain = Domain::new("rpc");
    let config = &domain.config;
    let names = MemoryServices::new("arm").unwrap();

    // The daemon's side.
    let daemon = node(config);
    let limits = qos::Limits::default();
    let d_rpc = qos::rpc_with(
        daemon
            .service_builder(&names.rpc.rpc)
            .request_response::<Request, Response>(),
        limits,
    )
    .create()
    .unwrap();
    let d_rpc_wake = qos::wake_with(daemon.service_builder(&names.rpc.rpc_wake).event(), limits)
        .create()
        .unwrap();
    let d_reply_wake = qos::wake_with(
        daemon.service_builder(&names.rpc.reply_wake).event(),
        limits,
    )
    .create()
    .unwrap();
    let server = d_rpc.server_builder().create().unwrap();
    let request_listener = d_rpc_wake.listener_builder().create().unwrap();
    let reply_notifier = d_reply_wake
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::RESPONSE))
        .create()
        .unwrap();

    // Only one server per rpc service: a second daemon cannot answer too.
    assert!(d_rpc.server_builder().create().is_err());

    // The client's side, in another node, opening what the daemon created.
    let controller = node(config);
    let c_rpc = qos::rpc(
        controller
            .service_builder(&names.rpc.rpc)
            .request_response::<Request, Response>(),
    )
    .open()
    .unwrap();
    let c_rpc_wake = qos::wake(controller.service_builder(&names.rpc.rpc_wake).event())
        .open()
        .unwrap();
    let c_reply_wake = qos::wake(controller.service_builder(&names.rpc.reply_wake).event())
        .open()
        .unwrap();
    let client = c_rpc.client_builder().create().unwrap();
    let reply_listener = c_reply_wake.listener_builder().create().unwrap();
    let request_notifier = c_rpc_wake
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::REQUEST))
        .create()
        .unwrap();
    assert!(drain(&reply_listener).is_empty());

    // Send one predict, with the listener to wake.
    let state = WireState::six(
        1,
        0,
        [0.0, 10.0, 20.0, 30.0, 40.0, 50.0],
        [0.5, 0.0, 0.4, 0.0, 0.0, 0.0],
    );
    let request =
        Request::predict(42, names.memory, state).with_reply_listener(reply_listener.id().value());
    let pending = client
        .loan_uninit()
        .unwrap()
        .write_payload(request)
        .send()
        .unwrap();
    request_notifier.notify().unwrap();

    // The daemon wakes, drains its listener, answers, wakes only that client.
    let mut woken = Vec::new();
    request_listener
        .timed_wait(|e| woken.push(e.id.as_value()), TIMEOUT)
        .unwrap();
    woken.extend(drain(&request_listener));
    assert!(woken.contains(&wake_id::REQUEST), "{woken:?}");
    let active = server.receive().unwrap().expect("a request is waiting");
    let got = *active.payload();
    assert_eq!(got, request);
    let op = got.validate_envelope().unwrap();
    assert_eq!(op, Op::Predict);
    let mut response = got.reply();
    response.prediction.has_state = 1;
    response.prediction.neighbours = 3;
    response.prediction.state = got.state;
    response.prediction.nearest = 1.5;
    response.prediction.second_nearest = f64::NAN;
    response.set_message("fine");
    active
        .loan_uninit()
        .unwrap()
        .write_payload(response)
        .send()
        .unwrap();
    drop(active);
    assert!(server.receive().unwrap().is_none(), "exactly one request");

    let wanted = got.reply_listener_id();
    let mut key = None;
    reply_notifier.for_each_listener(|monofier, details| {
        if details.listener_id.value() == wanted {
            key = Some(monofier.listener_key());
            CallbackProgression::Stop
        } else {
            CallbackProgression::Continue
        }
    });
    let key = key.expect("the client's listener is connected");
    reply_notifier.notify_single_listener(&key).unwrap();

    // The client wakes and reads its one response.
    let mut woken = Vec::new();
    reply_listener
        .timed_wait(|e| woken.push(e.id.as_value()), TIMEOUT)
        .unwrap();
    woken.extend(drain(&reply_listener));
    assert!(woken.contains(&wake_id::RESPONSE), "{woken:?}");
    let reply = pending.receive().unwrap().expect("the response is waiting");
    assert!(reply.is_ok());
    assert_eq!(reply.request_id, 42);
    assert_eq!(reply.op, Op::Predict.code());
    assert_eq!(reply.version, CONTRACT_VERSION);
    assert_eq!(reply.message_str(), "fine");
    assert_eq!(reply.prediction.state(), Some(&state));
    assert!(reply.prediction.second_nearest.is_nan());
    drop(reply);
    assert!(pending.receive().unwrap().is_none());
}

#[test]
fn stream_and_mismatched_settings() {
    let domain = Domain::new("stream");
    let config = &domain.config;
    let names = MemoryServices::new("arm").unwrap();
    let daemon = node(config);
    let limits = qos::Limits::default();
    let d_stream = qos::stream_with(
        daemon
            .service_builder(&names.stream)
            .publish_subscribe::<StreamSample>(),
        limits,
    )
    .create()
    .unwrap();
    let subscriber = d_stream.subscriber_builder().create().unwrap();
    let wake = qos::wake_with(daemon.service_builder(&names.stream_wake).event(), limits)
        .create()
        .unwrap();
    let sample_listener = wake.listener_builder().create().unwrap();

    let controller = node(config);
    let c_stream = qos::stream(
        controller
            .service_builder(&names.stream)
            .publish_subscribe::<StreamSample>(),
    )
    .open()
    .unwrap();
    let publisher = c_stream
        .publisher_builder()
        .backpressure_strategy(qos::STREAM_PUBLISHER_BACKPRESSURE)
        .create()
        .unwrap();
    let c_wake = qos::wake(controller.service_builder(&names.stream_wake).event())
        .open()
        .unwrap();
    let notifier = c_wake
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::SAMPLE))
        .create()
        .unwrap();
    // The new notifier announced itself.
    assert!(drain(&sample_listener).contains(&wake_id::PEER_CREATED));

    let stream_id = 0x5eed_u64;
    for seq in 0..3u64 {
        let state = WireState::six(7, seq as u32, [seq as f64; 6], [0.0; 6]);
        let sample = StreamSample::new(stream_id, seq, state);
        assert_eq!(
            publisher.send_copy(sample).unwrap(),
            1,
            "delivered to the daemon"
        );
    }
    notifier.notify().unwrap();
    assert!(drain(&sample_listener).contains(&wake_id::SAMPLE));
    let mut seqs = Vec::new();
    while let Some(sample) = subscriber.receive().unwrap() {
        assert_eq!(sample.validate_envelope(), Ok(()));
        assert_eq!(sample.stream_id, stream_id);
        seqs.push(sample.stream_seq);
    }
    assert_eq!(seqs, [0, 1, 2]);

    // A peer with other settings cannot open the services.
    let overwriting = controller
        .service_builder(&names.stream)
        .publish_subscribe::<StreamSample>()
        .enable_safe_overflow(true)
        .open();
    assert!(overwriting.is_err());
    let greedy = qos::stream(
        controller
            .service_builder(&names.stream)
            .publish_subscribe::<StreamSample>(),
    )
    .subscriber_max_buffer_size(qos::STREAM_BUFFER + 1)
    .open();
    assert!(greedy.is_err());
    // Another payload type under the same name is refused too.
    let wrong_type = controller
        .service_builder(&names.stream)
        .publish_subscribe::<WireState>()
        .open();
    assert!(wrong_type.is_err());
}

/// A client requires none of the daemon's limits: the same opening code works against a
/// service created for 3 clients and one created for the default, and the fourth client
/// port of the small one is refused by iceoryx2 (the client crate turns that into
/// `limit-reached`).
#[test]
fn clients_open_services_of_any_limit() {
    let domain = Domain::new("limits");
    let config = &domain.config;
    for (memory, clients) in [("small", 3), ("large", qos::DEFAULT_MAX_CLIENTS)] {
        let names = MemoryServices::new(memory).unwrap();
        let daemon = node(config);
        let limits = qos::Limits::new(clients).unwrap();
        let _d_rpc = qos::rpc_with(
            daemon
                .service_builder(&names.rpc.rpc)
                .request_response::<Request, Response>(),
            limits,
        )
        .create()
        .unwrap();
        let _d_wake = qos::wake_with(
            daemon.service_builder(&names.rpc.reply_wake).event(),
            limits,
        )
        .create()
        .unwrap();
        let controller = node(config);
        let c_rpc = qos::rpc(
            controller
                .service_builder(&names.rpc.rpc)
                .request_response::<Request, Response>(),
        )
        .open()
        .unwrap();
        assert_eq!(c_rpc.static_config().max_clients(), clients);
        let c_wake = qos::wake(controller.service_builder(&names.rpc.reply_wake).event())
            .open()
            .unwrap();
        assert_eq!(c_wake.static_config().max_listeners(), limits.wake_ports());
        let ports: Vec<_> = (0..clients.min(3))
            .map(|_| c_rpc.client_builder().create().unwrap())
            .collect();
        if clients == 3 {
            let refused = c_rpc.client_builder().create();
            assert!(
                format!("{:?}", refused.err()).contains("ExceedsMaxSupportedClients"),
                "the fourth port of a 3-client service is refused"
            );
        }
        drop(ports);
    }
    assert_eq!(qos::Limits::new(0), None);
    assert_eq!(qos::Limits::new(qos::MAX_CLIENTS + 1), None);
}
