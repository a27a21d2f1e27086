"""The kanervasdm side of the comparison: runs a workload file written by
`sdm-bench kanerva --workload-out FILE` on kanervasdm 1.0.1 and prints one JSON object.

Run it with the interpreter of the virtual environment that has kanervasdm installed
(run.py does). Standard library only, besides kanervasdm.

kanervasdm 1.0.1 (module `kanerva_sdm`, a pybind11 C++ extension):
    KanervaSDM(address_dimension, memory_dimension, num_locations, hamming_threshold,
               random_seed=42)
    .write(address: list[int], memory: list[int])   # 0/1 lists; +1/-1 into float counters
    .read(address: list[int]) -> list[int]          # sum of active counters >= 0 -> 1
A location is active when its Hamming distance to the address is <= hamming_threshold.
Hard locations are drawn with std::mt19937(random_seed).
"""

import argparse
import json
import statistics
import sys
import time


def bits(s):
    return [1 if c == "1" else 0 for c in s]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("workload", help="JSON file from sdm-bench kanerva --workload-out")
    args = ap.parse_args()

    import kanerva_sdm  # imported here so that a missing package gives a clear message

    with open(args.workload, encoding="utf-8") as f:
        w = json.load(f)
    n = w["bits"]
    sdm = kanerva_sdm.KanervaSDM(
        address_dimension=n,
        memory_dimension=n,
        num_locations=w["locations"],
        hamming_threshold=w["radius"],
        random_seed=w["seed"] & 0xFFFFFFFF,
    )
    patterns = [bits(p) for p in w["patterns"]]
    reads = [(r["pattern"], bits(r["cue"])) for r in w["reads"]]

    # Auto-associative writes: address = datum = pattern. Lists are built beforehand, so the
    # timings hold the call only (its list -> std::vector conversion included: that is the
    # package's API).
    write_ns = []
    for p in patterns:
        t = time.perf_counter_ns()
        sdm.write(p, p)
        write_ns.append(time.perf_counter_ns() - t)

    # The same untimed warm-up reads as our side (reads do not change the memory).
    warm = w.get("warmup", 0)
    for k in range(warm if reads else 0):
        sdm.read(reads[k % len(reads)][1])

    read_ns = []
    read_cpu_ns = []
    correct = 0
    perfect = 0
    for p, cue in reads:
        c = time.thread_time_ns()
        t = time.perf_counter_ns()
        out = sdm.read(cue)
        read_ns.append(time.perf_counter_ns() - t)
        read_cpu_ns.append(time.thread_time_ns() - c)
        ok = sum(1 for a, b in zip(out, patterns[p]) if a == b)
        correct += ok
        perfect += ok == n

    def us(xs, q=None):
        if not xs:
            return float("nan")
        if q is None:
            return statistics.fmean(xs) / 1000.0
        xs = sorted(xs)
        return xs[min(len(xs) - 1, int(q * len(xs)))] / 1000.0

    result = {
        "implementation": "kanervasdm " + getattr(kanerva_sdm, "__version__", "?"),
        "locations": w["locations"],
        "bits": n,
        "radius": w["radius"],
        "writes": len(patterns),
        "reads": len(reads),
        "warmup": warm,
        "noise_bits": w["noise_bits"],
        "seed": w["seed"],
        "write_mean_us": us(write_ns),
        "write_p50_us": us(write_ns, 0.5),
        "read_mean_us": us(read_ns),
        "read_p50_us": us(read_ns, 0.5),
        "read_p99_us": us(read_ns, 0.99),
        # CPU time of this thread per read: without the waits of a descheduled read.
        "read_cpu_p50_us": us(read_cpu_ns, 0.5),
        "read_cpu_mean_us": us(read_cpu_ns),
        "bit_accuracy": correct / (max(len(reads), 1) * n),
        "perfect_recalls": perfect,
        "read_rule": "float counters; a bit reads 1 when its sum is >= 0 (a tie reads 1); "
        "no active location reads all zeros",
        "python": sys.version.split()[0],
    }
    print(json.dumps(result))


if __name__ == "__main__":
    main()
