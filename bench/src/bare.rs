//! The IPC floor under `sdm-bench ipc`: a bare iceoryx2 request-response round trip with the
//! same payloads (`Request`, `Response`), the same service settings (`sdm_proto::qos`), the
//! same wake events, the same pinning and the same wait strategy as the daemon's and the
//! client's, and nothing else. The server, a child process (`sdm-bench ipc-bare`, hidden),
//! answers each request at once with `Request::reply`; blocking, it lingers after each
//! answer as sdmd does. The client reads of each answer what `sdm_client` reads of a
//! prediction's. What `sdm-bench ipc` measures above it (its "overhead") is then the
//! daemon's and the client library's own cost, printed as a ratio to this floor; the two
//! servers take turns in blocks of the same run (see [`BareServer`]).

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
use crate::stats::Latency;

/// The memory name of the bare service (its own domain: it never meets a daemon).
const BARE_MEMORY: &str = "bare";

/// How long sdmd's memory thread keeps looking for requests after its last one before it
/// sleeps (`LINGER` in service/src/daemon/worker.rs); the bare server does the same.
const SERVER_LINGER: Duration = Duration::from_micros(50);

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
    let answer_all = || {
        let mut answered = false;
        while let Ok(Some(request)) = server.receive() {
            let response = request.payload().reply();
            if request.send_copy(response).is_ok() && blocking {
                let _ = reply.notify();
            }
            answered = true;
        }
        answered
    };
    while !stop.load(Ordering::Relaxed) {
        if !blocking {
            answer_all();
            std::hint::spin_loop();
            continue;
        }
        // Bounded, so that a closed stdin is noticed.
        let _ = listener.timed_wait(|_| {}, Duration::from_millis(100));
        // As sdmd's memory threads do: keep looking (yielding) until LINGER has passed
        // without a request, so that a controller's next request pays no wake-up.
        let mut last_work = Instant::now();
        loop {
            if answer_all() {
                last_work = Instant::now();
            }
            if last_work.elapsed() >= SERVER_LINGER {
                break;
            }
            std::thread::yield_now();
        }
    }
    Ok(())
}

/// A running bare server (the child process `sdm-bench ipc-bare`) and a client on it.
///
/// Dropping it ends the child (its stdin closes).
pub struct BareServer {
    // Field order is drop order: the ports go before their node, the child last.
    rpc: RawRpc,
    _node: iceoryx2::node::Node<ipc::Service>,
    request: Request,
    how: Wait,
    child: std::process::Child,
}

impl BareServer {
    /// Starts the server with `poll`'s wait strategy, pinned to `server_cpu` (when given),
    /// and connects to it. The client side waits as `sdm_client` does with the same
    /// strategy: `spin` busy-polls, `blocking` busy-polls for [`sdm_client::SPIN_FIRST`]
    /// and then sleeps on the reply event.
    pub fn start(poll: PollArg, server_cpu: Option<usize>) -> anyhow::Result<Self> {
        let domain = sdm_service::launch::unique_domain("bare");
        let mut cmd =
            std::process::Command::new(std::env::current_exe().context("finding this executable")?);
        cmd.args(["ipc-bare", "--domain", &domain, "--poll", poll.as_str()])
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped());
        if let Some(cpu) = server_cpu {
            // Pinned before exec, as sdmd is: a child inherits this thread's (pinned) CPU
            // mask, inside which `core_affinity` would not find the server's CPU.
            sdm_service::launch::pin_command(&mut cmd, cpu);
        }
        let mut child = cmd.spawn().context("starting the bare iceoryx2 server")?;
        let connected = (|| {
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
            Ok((node, rpc))
        })();
        let (node, rpc) = match connected {
            Ok(c) => c,
            Err(e) => {
                drop(child.stdin.take());
                let _ = child.wait();
                return Err(e);
            }
        };
        let (request, how) = match poll {
            PollArg::Blocking => (
                Request::default().with_reply_listener(rpc.listener_id()),
                Wait::SpinThenListener(sdm_client::SPIN_FIRST),
            ),
            PollArg::Spin => (Request::default(), Wait::Spin),
        };
        Ok(Self {
            rpc,
            _node: node,
            request,
            how,
            child,
        })
    }

    /// Sends `sig` to the server (SIGSTOP pauses it while sdmd is measured, SIGCONT
    /// resumes it).
    pub fn signal(&self, sig: i32) {
        if let Ok(pid) = libc::pid_t::try_from(self.child.id()) {
            // SAFETY: kill(2) on the pid of a child we spawned and have not reaped yet.
            unsafe {
                libc::kill(pid, sig);
            }
        }
    }

    /// One round trip, reading of the answer what `sdm_client` reads of a prediction's:
    /// its status and its prediction.
    pub fn ask(&self) -> anyhow::Result<()> {
        let read = |r: &Response| (r.version, r.status, r.prediction);
        match self
            .rpc
            .exchange_read(&self.request, self.how, Duration::from_secs(5), read)
        {
            Outcome::Answered(r) => {
                black_box(r);
                Ok(())
            }
            other => Err(anyhow!("bare round trip: {other:?}")),
        }
    }

    /// `n` round trips, each timed into `into`.
    pub fn time(&self, n: usize, into: &mut Latency) -> anyhow::Result<()> {
        for _ in 0..n {
            let t = Instant::now();
            self.ask()?;
            into.record(t.elapsed());
        }
        Ok(())
    }
}

impl Drop for BareServer {
    fn drop(&mut self) {
        // A paused server would never see its stdin close.
        self.signal(libc::SIGCONT);
        drop(self.child.stdin.take());
        let _ = self.child.wait();
    }
}
