//! The IPC floor under `sdm-bench ipc`: a bare iceoryx2 request-response round trip with the
//! same payloads (`Request`, `Response`), the same service settings (`sdm_proto::qos`), the
//! same wake events and the same pinning as the daemon's, and nothing else — the server in a
//! child process (`sdm-bench ipc-bare`, hidden) answers each request at once with
//! `Request::reply`. What `sdm-bench ipc` measures above it (its "overhead") is then the
//! daemon's and the client library's own cost, printed as a ratio to this floor.

use std::hint::black_box;
use std::io::{BufRead as _, Write as _};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow};
use iceoryx2::port::event_id::EventId;
use iceoryx2::prelude::ipc;
use sdm_proto::prelude::*;

use crate::ipc::PollArg;
use crate::raw::{self, Outcome, RawRpc, Wait};
use crate::stats::{Latency, Summary};

/// The memory name of the bare service (its own domain: it never meets a daemon).
const BARE_MEMORY: &str = "bare";

/// Options of the hidden `sdm-bench ipc-bare` (the server; spawned by `ipc`).
#[derive(Debug, Clone, clap::Args)]
pub struct BareArgs {
    /// The iceoryx2 domain to serve in.
    #[arg(long)]
    pub domain: String,
    /// Wait strategy: `blocking` sleeps on the request wake event, `spin` busy-polls.
    #[arg(long, value_enum)]
    pub poll: PollArg,
}

/// Serves bare round trips until stdin closes (the parent ended). Prints `ready` once the
/// service exists.
pub fn serve(args: &BareArgs) -> anyhow::Result<()> {
    let node = raw::node(&args.domain)?;
    let services = RpcServices::memory(BARE_MEMORY).map_err(|e| anyhow!("{e:?}"))?;
    let limits = qos::Limits::default();
    let factory = qos::rpc_with(
        node.service_builder(&services.rpc)
            .request_response::<Request, Response>(),
        limits,
    )
    .create()
    .map_err(|e| anyhow!("creating {}: {e:?}", services.rpc.as_str()))?;
    let server = factory
        .server_builder()
        .create()
        .map_err(|e| anyhow!("server port: {e:?}"))?;
    let listener = qos::wake_with(node.service_builder(&services.rpc_wake).event(), limits)
        .open_or_create()
        .map_err(|e| anyhow!("{}: {e:?}", services.rpc_wake.as_str()))?
        .listener_builder()
        .create()
        .map_err(|e| anyhow!("request listener: {e:?}"))?;
    let reply = qos::wake_with(node.service_builder(&services.reply_wake).event(), limits)
        .open_or_create()
        .map_err(|e| anyhow!("{}: {e:?}", services.reply_wake.as_str()))?
        .notifier_builder()
        .default_event_id(EventId::new(wake_id::RESPONSE))
        .create()
        .map_err(|e| anyhow!("reply notifier: {e:?}"))?;
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = Arc::clone(&stop);
    std::thread::spawn(move || {
        let mut sink = Vec::new();
        let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut sink);
        watcher.store(true, Ordering::Relaxed);
    });
    println!("ready");
    std::io::stdout().flush()?;
    let blocking = args.poll == PollArg::Blocking;
    while !stop.load(Ordering::Relaxed) {
        if blocking {
            // Bounded, so that a closed stdin is noticed.
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        }
        while let Ok(Some(request)) = server.receive() {
            let response = request.payload().reply();
            if request.send_copy(response).is_ok() && blocking {
                let _ = reply.notify();
            }
        }
        if !blocking {
            std::hint::spin_loop();
        }
    }
    Ok(())
}

/// The bare round trip with `poll`'s wait strategy on both sides: the server pinned to
/// `server_cpu` (when given), this thread as it is; `warmup` untimed and `samples` timed.
pub fn round_trips(
    poll: PollArg,
    server_cpu: Option<usize>,
    warmup: usize,
    samples: usize,
) -> anyhow::Result<Summary> {
    let domain = sdm_service::launch::unique_domain("bare");
    let mut cmd =
        std::process::Command::new(std::env::current_exe().context("finding this executable")?);
    cmd.args(["ipc-bare", "--domain", &domain, "--poll", poll.as_str()])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped());
    if let Some(cpu) = server_cpu {
        // Pinned before exec, as sdmd is: a child inherits this thread's (pinned) CPU mask,
        // inside which `core_affinity` would not find the server's CPU.
        sdm_service::launch::pin_command(&mut cmd, cpu);
    }
    let mut child = cmd.spawn().context("starting the bare iceoryx2 server")?;
    let result = (|| {
        let out = child.stdout.take().context("the server's stdout")?;
        let mut line = String::new();
        std::io::BufReader::new(out).read_line(&mut line)?;
        anyhow::ensure!(
            line.trim() == "ready",
            "the bare server did not start: {line:?}"
        );
        let node: iceoryx2::node::Node<ipc::Service> = raw::node(&domain)?;
        let services = RpcServices::memory(BARE_MEMORY).map_err(|e| anyhow!("{e:?}"))?;
        let rpc = RawRpc::open(&node, &services)?;
        let request = Request::default().with_reply_listener(rpc.listener_id());
        let how = match poll {
            PollArg::Blocking => Wait::Listener,
            PollArg::Spin => Wait::Spin,
        };
        let ask = || -> anyhow::Result<()> {
            match rpc.exchange(&request, how, Duration::from_secs(5)) {
                Outcome::Answered(r) => {
                    black_box(r);
                    Ok(())
                }
                other => Err(anyhow!("bare round trip: {other:?}")),
            }
        };
        for _ in 0..warmup {
            ask()?;
        }
        let mut l = Latency::new();
        for _ in 0..samples {
            let t = Instant::now();
            ask()?;
            l.record(t.elapsed());
        }
        Ok(l.summary())
    })();
    drop(child.stdin.take());
    let _ = child.wait();
    result
}
