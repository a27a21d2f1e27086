#!/usr/bin/env python3
"""Predict round trip from Python vs from Rust, against one daemon in the same run.

What is compared, and why it is a fair comparison:

* One private sdmd (release build, temporary data dir, unique domain, pinned to --daemon-cpu)
  with one arithmetic memory filled with --locations locations.
* The Python loop: ``sdm.Client.predict(q, mean_distance=False)`` timed around each call
  with ``time.perf_counter_ns`` — argument conversion, GIL release and re-acquisition, the
  answer as a ``Prediction`` with two numpy arrays: everything a Python controller pays.
* The Rust loop: ``python/bench/predict_loop.rs`` (a cargo example, release build), the
  same ``sdm_client::Client::predict_with`` call timed the same way, same queries, same
  wait strategy, same CPU.
* Rounds alternate Python and Rust (--rounds), so that both see the same machine state; each
  side's percentiles are over all its rounds.
* Inside the Python loop, each ``Prediction.round_trip`` is the Rust client's own timing of
  that very call, so ``wall − round_trip`` per call is exactly what the Python layer adds,
  free of the noise between the two processes.

Build first (the extension too must be a release build: plain ``pip install ./python``)::

    cargo build --release -p sdm-service --bin sdmd -p sdm-python --example predict_loop
    pip install ./python
    python python/bench/predict_latency.py            # --poll spin for the busy-poll figures
"""

import argparse
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import sdm

REPO = Path(__file__).resolve().parents[2]


def start_daemon(sdmd: str, domain: str, data_dir: str, poll: str, cpu):
    """sdmd as a child; returns once it has sent READY=1."""
    notify = os.path.join(data_dir, "notify")
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(notify)
    sock.settimeout(30.0)
    env = dict(os.environ, NOTIFY_SOCKET=notify, RUST_LOG="warn")
    pin = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    process = subprocess.Popen(
        [sdmd, "--domain", domain, "--data-dir", os.path.join(data_dir, "data"), "--poll", poll],
        env=env, stdin=subprocess.DEVNULL, preexec_fn=pin,
    )
    try:
        while b"READY=1" not in sock.recv(4096):
            pass
    finally:
        sock.close()
    return process


def remove_domain_files(domain: str) -> None:
    prefix = f"sdm_{domain}_"
    for d in ("/dev/shm", "/tmp/iceoryx2", "/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"):
        if os.path.isdir(d):
            for name in os.listdir(d):
                if name.startswith(prefix):
                    path = os.path.join(d, name)
                    if os.path.isdir(path):
                        shutil.rmtree(path, ignore_errors=True)
                    else:
                        os.unlink(path)


def fill(client: sdm.Client, locations: int, rng: np.random.Generator) -> None:
    """Streams random-walk demonstrations, 200 states per flush, until `locations` writes.

    The memory conditions the stream (states closer than its `min_step` are merged), so the
    writes are counted by the daemon, not by the states sent."""
    written, seq_id = 0, 1
    while written < locations:
        joints = rng.uniform(-120.0, 120.0, size=6)
        n = min(200, locations - written + 1)
        for i in range(n):
            joints = np.clip(joints + rng.normal(0.0, 1.0, size=6), -180.0, 180.0)
            client.stream(seq_id, i, joints, last=(i == n - 1))
        seq_id += 1
        written = client.flush()["writes"]


def percentiles(ns) -> dict:
    a = np.asarray(ns, dtype=np.float64) / 1000.0
    return {
        "p50_us": round(float(np.percentile(a, 50)), 2),
        "p90_us": round(float(np.percentile(a, 90)), 2),
        "p99_us": round(float(np.percentile(a, 99)), 2),
        "p999_us": round(float(np.percentile(a, 99.9)), 2),
    }


def python_round(client: sdm.Client, queries, samples: int, warmup: int):
    wall, inner = [], []
    perf = time.perf_counter_ns
    predict = client.predict
    for i in range(warmup + samples):
        q = queries[i % len(queries)]
        t0 = perf()
        p = predict(q, mean_distance=False)
        t1 = perf()
        if i >= warmup:
            wall.append(t1 - t0)
            inner.append(round(p.round_trip * 1e9))
    return wall, inner


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sdmd", default=str(REPO / "target/release/sdmd"))
    parser.add_argument("--loop", default=str(REPO / "target/release/examples/predict_loop"),
                        help="the Rust loop (cargo example predict_loop)")
    parser.add_argument("--poll", choices=["blocking", "spin"], default="blocking",
                        help="wait strategy of daemon and both clients")
    parser.add_argument("--locations", type=int, default=10_000)
    parser.add_argument("--samples", type=int, default=20_000, help="timed calls per round")
    parser.add_argument("--warmup", type=int, default=1000, help="untimed calls per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--daemon-cpu", type=int, default=0)
    parser.add_argument("--client-cpu", type=int, default=1)
    parser.add_argument("--no-pin", action="store_true")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args()

    for path in (args.sdmd, args.loop):
        if not os.path.isfile(path):
            sys.exit(f"{path} not found; build it first (see this script's docstring)")
    if not args.no_pin:
        os.sched_setaffinity(0, {args.client_cpu})  # the Rust loop inherits it
    rng = np.random.default_rng(1)
    domain = f"bench{os.getpid()}x{secrets.token_hex(4)}"
    scratch = tempfile.mkdtemp(prefix="sdm-pybench-")
    daemon = start_daemon(args.sdmd, domain, scratch, args.poll,
                          None if args.no_pin else args.daemon_cpu)
    try:
        with sdm.Client(domain=domain, poll=args.poll, timeout=30.0) as client:
            fill(client, args.locations, rng)
            # Queries near the learnt paths: locations' own addresses, slightly moved.
            queries = []
            for _ in range(256):
                p = client.predict(rng.uniform(-100.0, 100.0, size=6), mean_distance=False)
                queries.append([float(v) for v in p.joints + rng.normal(0.0, 0.5, size=6)])
            query_file = os.path.join(scratch, "queries.csv")
            with open(query_file, "w") as f:
                f.writelines(",".join(repr(v) for v in q) + "\n" for q in queries)
            locations = client.stats()["locations"]

            py_wall, py_inner, rust_rounds = [], [], []
            for _ in range(args.rounds):
                wall, inner = python_round(client, queries, args.samples, args.warmup)
                py_wall += wall
                py_inner += inner
                done = subprocess.run(
                    [args.loop, "--domain", domain, "--queries", query_file, "--samples",
                     str(args.samples), "--warmup", str(args.warmup), "--poll", args.poll],
                    capture_output=True, text=True, check=True,
                )
                rust_rounds.append(json.loads(done.stdout))
    finally:
        daemon.send_signal(signal.SIGTERM)
        daemon.wait(30)
        remove_domain_files(domain)
        shutil.rmtree(scratch, ignore_errors=True)

    rust = {
        "p50_us": round(float(np.median([r["p50_ns"] for r in rust_rounds])) / 1000, 2),
        "p99_us": round(float(np.median([r["p99_ns"] for r in rust_rounds])) / 1000, 2),
        "rounds": rust_rounds,
    }
    python = percentiles(py_wall)
    added = np.asarray(py_wall) - np.asarray(py_inner)
    result = {
        "poll": args.poll,
        "locations": locations,
        "samples_per_round": args.samples,
        "rounds": args.rounds,
        "cpus": os.cpu_count(),
        "python_wall": python,
        "python_inner_rust_round_trip": percentiles(py_inner),
        "rust_loop": rust,
        "python_added_per_call": percentiles(added),
        "python_minus_rust_p50_us": round(python["p50_us"] - rust["p50_us"], 2),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"predict round trip, {args.poll} waits, {locations} locations, "
          f"{args.rounds} rounds x {args.samples} calls, {os.cpu_count()} CPUs")
    print(f"  Python  sdm.Client.predict   p50 {python['p50_us']:8.2f} us   "
          f"p99 {python['p99_us']:8.2f} us")
    print(f"  Rust    Client::predict_with p50 {rust['p50_us']:8.2f} us   "
          f"p99 {rust['p99_us']:8.2f} us   (median of the rounds' percentiles)")
    a = result["python_added_per_call"]
    print(f"  Python adds per call (wall - Rust's own round trip of that call): "
          f"p50 {a['p50_us']:.2f} us, p99 {a['p99_us']:.2f} us")
    print(f"  Python p50 - Rust p50: {result['python_minus_rust_p50_us']:.2f} us")
    return 0


if __name__ == "__main__":
    sys.exit(main())
