#!/usr/bin/env python3
"""The field's baselines beside sdm's generalisation grid (DESIGN §14, issue 22).

A benchmark script, not a test: it reads the recordings that
`sim-arm generalise --grid --export-csv DIR` wrote and, per grid cell (task, scale,
rate), runs leave-one-out with

- a ProMP (movement_primitives.promp.ProMP) learnt from the other takes, each resampled
  to 100 points evenly in time, conditioned on the held-out take's first sample;
- a DMP (movement_primitives.dmp.DMP) learnt from the *nearest* take (the one whose first
  sample is nearest to the held-out start, as sdm's replay baseline picks it), started at
  the held-out start with that take's goal. The nearest take rather than the mean, because
  the mean of takes 2x apart in duration blurs corners, and a DMP of one take is what the
  field does with one demonstration.

Both are scored with the metric of `sim-arm/src/dtw.rs`: the extent of the held-out take
(Euclidean norm of its per-joint ranges), both paths thinned to extent/300 or four times
the reference's sensor noise where that is larger (`thin_spacing`), resampled to
100 points by arc length, DTW cost per point, divided by the extent. It prints one
Markdown table per grid, per cell the mean over held-out takes, in percent of the extent;
with `--grid-csv` (the output of `sim-arm generalise --grid --csv`) the Rust methods of the
same cells are added as columns, so one table holds all methods.

Both primitives work in normalised coordinates (joints minus the training takes' mean
goal, divided by their mean extent), so their regularisation means the same at every
scale; the score is computed in degrees and normalised like the Rust one.
"""

import argparse
import csv
import math
import os
import sys
from collections import OrderedDict

import numpy as np
from movement_primitives.dmp import DMP
from movement_primitives.promp import ProMP

RESAMPLE_POINTS = 100
THIN_FRACTION = 1.0 / 300.0
NOISE_SPACINGS = 4.0
MEDIAN_ABS_NORMAL = 0.6744897501960817


# --- The metric of sim-arm/src/dtw.rs ---------------------------------------------------

def extent(path):
    """Euclidean norm of the per-joint ranges."""
    if len(path) == 0:
        return 0.0
    return float(np.linalg.norm(path.max(axis=0) - path.min(axis=0)))


def thin(path, spacing):
    """Points at least `spacing` from the last kept one and from the last point."""
    if len(path) == 0:
        return path
    last = path[-1]
    out = []
    for p in path[:-1]:
        if not out or (np.linalg.norm(p - out[-1]) >= spacing
                       and np.linalg.norm(p - last) >= spacing):
            out.append(p)
    out.append(last)
    return np.array(out)


def resample_by_arc(path, n):
    """`n` points evenly along the polyline by arc length, both ends included."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = arc[-1]
    if total <= 0.0 or n == 1:
        return np.repeat(path[:1], n, axis=0)
    at = total * np.arange(n) / (n - 1)
    return np.stack([np.interp(at, arc, path[:, j]) for j in range(path.shape[1])], axis=1)


def dtw(a, b):
    """DTW cost with the Euclidean distance, first with first, last with last."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    m, n = d.shape
    acc = np.full((m, n), np.inf)
    acc[0, 0] = d[0, 0] * 0.0
    for i in range(m):
        for j in range(n):
            if i == 0 and j == 0:
                best = 0.0
            else:
                best = min(acc[i - 1, j] if i > 0 else np.inf,
                           acc[i, j - 1] if j > 0 else np.inf,
                           acc[i - 1, j - 1] if i > 0 and j > 0 else np.inf)
            acc[i, j] = best + d[i, j]
    return acc[-1, -1]


def noise_sigma(path):
    """Sensor noise from the median absolute second difference of each joint."""
    if len(path) < 3:
        return 0.0
    d2 = np.abs(path[2:] - 2.0 * path[1:-1] + path[:-2])
    # The Rust side takes the upper median of an even count: element len // 2 when sorted.
    k = d2.shape[0] // 2
    median = np.partition(d2, k, axis=0)[k]
    sigma = median / (MEDIAN_ABS_NORMAL * math.sqrt(6.0))
    return float(np.linalg.norm(sigma))


def thin_spacing(reference):
    return max(THIN_FRACTION * extent(reference), NOISE_SPACINGS * noise_sigma(reference))


def normalised_dtw(path, reference):
    e = extent(reference)
    spacing = thin_spacing(reference)
    a = resample_by_arc(thin(path, spacing), RESAMPLE_POINTS)
    b = resample_by_arc(thin(reference, spacing), RESAMPLE_POINTS)
    return dtw(a, b) / RESAMPLE_POINTS / e


# --- Recordings ----------------------------------------------------------------------------

def read_take(path):
    """Joints (n, 6) of a `sim-arm record` CSV, in sample order."""
    rows = []
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.append((int(r["i"]), [float(r[f"j{k}"]) for k in range(1, 7)]))
    rows.sort()
    return np.array([j for _, j in rows])


def read_index(directory):
    cells = OrderedDict()
    with open(os.path.join(directory, "index.csv"), newline="") as f:
        for r in csv.DictReader(f):
            key = (r["task"], float(r["scale"]), r["rate_hz"])
            cells.setdefault(key, []).append(os.path.join(directory, r["file"]))
    return cells


def by_time(path, n):
    """`n` points evenly in time (the takes are logged at a fixed rate: index ∝ time)."""
    t = np.linspace(0.0, 1.0, len(path))
    at = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(at, t, path[:, j]) for j in range(path.shape[1])], axis=1)


# --- Baselines -----------------------------------------------------------------------------

def promp_path(train, start, weights):
    goal = np.mean([t[-1] for t in train], axis=0)
    size = np.mean([extent(t) for t in train])
    ys = np.stack([(by_time(t, RESAMPLE_POINTS) - goal) / size for t in train])
    ts = np.tile(np.linspace(0.0, 1.0, RESAMPLE_POINTS), (len(train), 1))
    promp = ProMP(n_dims=ys.shape[2], n_weights_per_dim=weights)
    promp.imitate(ts, ys)
    # A small observation variance keeps the conditioning well posed on joints the takes
    # do not move (their weight variance is ~0).
    cov = np.eye(ys.shape[2]) * 1e-6
    cond = promp.condition_position((start - goal) / size, y_cov=cov, t=0.0, t_max=1.0)
    y = cond.mean_trajectory(np.linspace(0.0, 1.0, RESAMPLE_POINTS))
    return y * size + goal


def dmp_path(train, start, weights):
    nearest = min(train, key=lambda t: np.linalg.norm(t[0] - start))
    goal = nearest[-1]
    size = extent(nearest)
    y = (by_time(nearest, 200) - goal) / size
    t = np.linspace(0.0, 1.0, len(y))
    dmp = DMP(n_dims=y.shape[1], execution_time=1.0, dt=0.005, n_weights_per_dim=weights)
    dmp.imitate(t, y)
    dmp.configure(start_y=(start - goal) / size, goal_y=np.zeros(y.shape[1]))
    _, out = dmp.open_loop()
    return out * size + goal


# --- Main ----------------------------------------------------------------------------------

def read_grid_csv(path):
    """(task, scale, rate) -> {method: mean normalised DTW} from `generalise --grid --csv`."""
    out = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            key = (r["task"], float(r["scale"]), r["rate_hz"])
            out.setdefault(key, OrderedDict())[r["method"]] = float(r["dtw_norm_mean"])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("directory", help="the --export-csv directory of sim-arm generalise")
    ap.add_argument("--grid-csv", help="`sim-arm generalise --grid --csv` output of the same run")
    ap.add_argument("--weights", type=int, default=20, help="basis functions per joint")
    args = ap.parse_args()

    cells = read_index(args.directory)
    rust = read_grid_csv(args.grid_csv) if args.grid_csv else {}
    rust_methods = []
    for v in rust.values():
        for m in v:
            if m not in rust_methods:
                rust_methods.append(m)

    cols = ["ProMP", "DMP"] + rust_methods
    print("| scale | rate | task | " + " | ".join(f"{c} (%)" for c in cols) + " |")
    print("|---|---|---|" + "---|" * len(cols))
    sums = {c: [] for c in cols}
    for (task, scale, rate), files in cells.items():
        takes = [read_take(f) for f in files]
        scores = {"ProMP": [], "DMP": []}
        for h, held in enumerate(takes):
            train = [t for k, t in enumerate(takes) if k != h]
            start = held[0]
            scores["ProMP"].append(normalised_dtw(promp_path(train, start, args.weights), held))
            scores["DMP"].append(normalised_dtw(dmp_path(train, start, args.weights), held))
        row = {c: float(np.mean(v)) for c, v in scores.items()}
        row.update(rust.get((task, scale, rate), {}))
        cells_txt = []
        for c in cols:
            if c in row:
                sums[c].append(row[c])
                cells_txt.append(f"{100.0 * row[c]:.2f}")
            else:
                cells_txt.append("–")
        rate_txt = f"{rate} Hz" if rate else "6–10 Hz"
        print(f"| ×{scale:g} | {rate_txt} | {task} | " + " | ".join(cells_txt) + " |")
        sys.stdout.flush()
    means = [f"**{100.0 * np.mean(sums[c]):.2f}**" if sums[c] else "–" for c in cols]
    print("| **grid** | | **mean** | " + " | ".join(means) + " |")


if __name__ == "__main__":
    main()
