#!/usr/bin/env python3
"""Compare sdm's KanervaMemory with the PyPI package kanervasdm 1.0.1 on Kanerva's textbook
workload: N = 10000 random hard locations, n = 1000-bit addresses, radius 451, counters,
100 auto-associative writes, 200 reads at cues with 10 % of the bits flipped.

Steps: (1) make a virtual environment (python3 -m venv) and pip-install kanervasdm==1.0.1
into it, unless it is there already; (2) run `sdm-bench kanerva --json --workload-out FILE`
(building sdm-bench with cargo if it is missing); (3) run the same patterns and cues on
kanervasdm in the virtual environment; (4) print per-operation times, bit accuracies and the
speed ratios. `--cap LEVEL` (repeatable) measures our side per SIMD dispatch level (sdm-bench
--simd). Standard library only. See README.md beside this file.

Exit status: 0 done (whether or not the 100x target is met), 1 a step failed, 3 kanervasdm
could not be installed (the reason is printed).
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
PACKAGE = "kanervasdm==1.0.1"
TARGET_RATIO = 100.0


def fail(msg, code=1):
    print(f"peer: {msg}", file=sys.stderr)
    sys.exit(code)


def venv_python(venv):
    return venv / "bin" / "python"


def ensure_venv(venv, quiet):
    py = venv_python(venv)
    if not py.exists():
        print(f"peer: creating the virtual environment {venv}", file=sys.stderr)
        r = subprocess.run([sys.executable, "-m", "venv", str(venv)], capture_output=True, text=True)
        if r.returncode != 0:
            fail(f"python3 -m venv {venv} failed:\n{r.stdout}{r.stderr}")
    probe = "import kanerva_sdm, importlib.metadata as m; print(m.version('kanervasdm'))"
    r = subprocess.run([str(py), "-c", probe], capture_output=True, text=True)
    if r.returncode == 0 and r.stdout.strip() == "1.0.1":
        return py
    print(f"peer: pip install {PACKAGE} (an sdist: it compiles a C++ extension)", file=sys.stderr)
    cmd = [str(py), "-m", "pip", "install", "--disable-pip-version-check", PACKAGE]
    if quiet:
        cmd.insert(4, "-q")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        tail = "\n".join((r.stdout + r.stderr).strip().splitlines()[-30:])
        hint = ""
        if "g++" in tail or "gcc" in tail or "compiler" in tail.lower():
            hint = "\n(it needs a C++11 compiler: apt-get install g++)"
        fail(f"pip could not install {PACKAGE}:\n{tail}{hint}", code=3)
    return py


def find_sdm_bench(explicit, build):
    if explicit:
        p = Path(explicit)
        if not p.is_file():
            fail(f"--sdm-bench {p}: no such file")
        return p
    env = os.environ.get("SDM_BENCH")
    if env:
        return Path(env)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    p = target / "release" / "sdm-bench"
    if not p.is_file() and build:
        cargo = shutil.which("cargo")
        if not cargo:
            fail(f"{p} is missing and cargo is not on PATH; pass --sdm-bench PATH")
        print("peer: building sdm-bench (cargo build -p sdm-bench --release)", file=sys.stderr)
        r = subprocess.run([cargo, "build", "-p", "sdm-bench", "--release"], cwd=REPO)
        if r.returncode != 0:
            fail("cargo build -p sdm-bench --release failed")
    if not p.is_file():
        fail(f"{p} is missing; build it or pass --sdm-bench PATH")
    return p


def run_json(cmd):
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        fail(f"{' '.join(map(str, cmd))} failed ({r.returncode}):\n{r.stderr}")
    lines = [l for l in r.stdout.splitlines() if l.strip()]
    if not lines:
        fail(f"{' '.join(map(str, cmd))} printed nothing")
    return json.loads(lines[-1])


def ratio(peer, ours):
    return peer / ours if ours and ours > 0 else float("nan")


def main():
    ap = argparse.ArgumentParser(description="sdm KanervaMemory vs kanervasdm 1.0.1")
    ap.add_argument("--venv", default=str(HERE / ".venv"), help="virtual environment (default: bench/peer/.venv)")
    ap.add_argument("--sdm-bench", help="the sdm-bench binary (default: $SDM_BENCH, else target/release/sdm-bench)")
    ap.add_argument("--no-build", action="store_true", help="do not build sdm-bench if it is missing")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--locations", type=int, default=10000)
    ap.add_argument("--bits", type=int, default=1000)
    ap.add_argument("--radius", type=int, default=451)
    ap.add_argument("--writes", type=int, default=100)
    ap.add_argument("--reads", type=int, default=200)
    ap.add_argument("--noise", type=float, default=0.1)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    ap.add_argument("--cap", action="append", choices=["scalar", "avx2", "avx512"], metavar="LEVEL",
                    help="run our side with the SIMD dispatch capped at LEVEL (sdm-bench --simd; "
                         "scalar, avx2 or avx512); repeat it to measure several levels against the "
                         "same kanervasdm run, alternating the levels between repeats")
    ap.add_argument("--repeat", type=int, default=1,
                    help="with --cap: measure each level this many times, alternating (the ratio "
                         "reported is the median repeat's)")
    args = ap.parse_args()

    py = ensure_venv(Path(args.venv), quiet=True)
    bench = find_sdm_bench(args.sdm_bench, build=not args.no_build)
    # (key, threads, level): each read on its own, its scan on one thread and on two, per cap.
    threads = [1, 2] if (os.cpu_count() or 1) >= 2 else [1]
    if args.cap:
        configs = [(f"{c}/{t}", t, c) for c in args.cap for t in threads]
    else:
        configs = [(str(t), t, None) for t in threads]
    repeats = max(1, args.repeat) if args.cap else 1
    with tempfile.TemporaryDirectory(prefix="sdm-peer-") as tmp:
        workload = Path(tmp) / "workload.json"
        runs = {key: [] for key, _, _ in configs}
        for _ in range(repeats):
            for key, t, cap in configs:
                cmd = [
                    str(bench), "kanerva", "--json", "--workload-out", str(workload),
                    "--seed", str(args.seed), "--locations", str(args.locations), "--bits", str(args.bits),
                    "--radius", str(args.radius), "--writes", str(args.writes), "--reads", str(args.reads),
                    "--noise", str(args.noise), "--warmup", str(args.warmup), "--threads", str(t),
                ]
                if cap:
                    cmd += ["--simd", cap]
                runs[key].append(run_json(cmd))
        # The median repeat by read p50.
        ours = {key: sorted(rs, key=lambda o: o["read_p50_us"])[len(rs) // 2] for key, rs in runs.items()}
        peer = run_json([str(py), str(HERE / "peer_kanervasdm.py"), str(workload)])

    def ratios(o):
        return {
            "read_speed_ratio_mean": ratio(peer["read_mean_us"], o["read_mean_us"]),
            "read_speed_ratio_p50": ratio(peer["read_p50_us"], o["read_p50_us"]),
            "read_speed_ratio_cpu_p50": ratio(peer["read_cpu_p50_us"], o["read_cpu_p50_us"]),
            "write_speed_ratio_mean": ratio(peer["write_mean_us"], o["write_mean_us"]),
            "write_speed_ratio_p50": ratio(peer["write_p50_us"], o["write_p50_us"]),
            "bit_accuracy_difference": o["bit_accuracy"] - peer["bit_accuracy"],
        }

    summary = {
        "peer": peer,
        "ours": {key: dict(ours[key], **ratios(ours[key])) for key, _, _ in configs},
        "target_read_ratio": TARGET_RATIO,
    }
    if repeats > 1:
        summary["read_p50_us_per_repeat"] = {key: [o["read_p50_us"] for o in rs] for key, rs in runs.items()}
    best = max(summary["ours"], key=lambda k: summary["ours"][k]["read_speed_ratio_p50"])
    # Single thread: every level measured must meet it.
    single = [key for key, t, _ in configs if t == 1]
    summary["target_met_single_thread"] = all(
        summary["ours"][k]["read_speed_ratio_p50"] >= TARGET_RATIO for k in single)
    summary["target_met"] = summary["ours"][best]["read_speed_ratio_p50"] >= TARGET_RATIO
    if args.json:
        print(json.dumps(summary))
        return

    def label(key, t, cap):
        level = ours[key].get("simd_level", "?")
        return f"sdm, {t} thread{'s' if t > 1 else ''}, {level}"

    keys = [key for key, _, _ in configs]
    head = [""] + [label(*c) for c in configs] + [peer["implementation"]] + [f"ratio {k}" for k in keys]
    def row(name, key, fmt="{:.1f}", ratio_key=None):
        cells = [name] + [fmt.format(ours[k][key]) for k in keys] + [fmt.format(peer[key])]
        cells += [f"{summary['ours'][k][ratio_key]:.0f}x" if ratio_key else "" for k in keys]
        return cells
    rows = [
        head,
        row("write µs, mean", "write_mean_us", ratio_key="write_speed_ratio_mean"),
        row("write µs, median", "write_p50_us", ratio_key="write_speed_ratio_p50"),
        row("read µs, mean", "read_mean_us", ratio_key="read_speed_ratio_mean"),
        row("read µs, median", "read_p50_us", ratio_key="read_speed_ratio_p50"),
        row("read µs, p99", "read_p99_us"),
        row("read CPU µs, median", "read_cpu_p50_us", ratio_key="read_speed_ratio_cpu_p50"),
        row("bit accuracy", "bit_accuracy", fmt="{:.4f}"),
        ["perfect recalls"] + [f"{ours[k]['perfect_recalls']}/{ours[k]['reads']}" for k in keys]
        + [f"{peer['perfect_recalls']}/{peer['reads']}"] + ["" for _ in keys],
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    for r in rows:
        print("  ".join([r[0].ljust(widths[0])] + [c.rjust(widths[i + 1]) for i, c in enumerate(r[1:])]).rstrip())
    o = ours[keys[0]]
    print(f"\nCPU: {o.get('cpu_model', 'unknown')}; SIMD detected: {o.get('simd_detected', '?')}")
    print(
        f"\nN = {o['locations']}, n = {o['bits']} bits, r = {o['radius']}, "
        f"{o['writes']} auto-associative writes, {o['reads']} reads with "
        f"{o['noise_bits']} bits flipped (cue accuracy {o['cue_accuracy']:.3f}); "
        f"seed {o['seed']}; same patterns and cues on both sides, each library's own hard locations. "
        f"kanervasdm runs on one thread; 'sdm, 2 threads' splits each scan between two cores. "
        f"CPU time: of the reading thread only, without the waits of a descheduled read."
    )
    for key, t, cap in configs:
        r = summary["ours"][key]["read_speed_ratio_p50"]
        rc = summary["ours"][key]["read_speed_ratio_cpu_p50"]
        verdict = "met" if r >= TARGET_RATIO else "NOT met"
        print(f"read speed ratio (median), {label(key, t, cap)}: {r:.0f}x wall clock, {rc:.0f}x CPU time "
              f"— the >= {TARGET_RATIO:.0f}x target (wall clock) is {verdict}.")


if __name__ == "__main__":
    main()
