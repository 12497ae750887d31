"""Evaluator-call benchmark (issue 16): cost per design of ``DesignEvaluator.evaluate`` by batch size and load.

Run:  python tests/benchmarks/bench_evaluator.py [--repeats 200] [--skip-load] [--front]

Prints, for foac-0.4 (affine, compiled kernels) and foac-free-alpha (each
design its own α), the median wall time per design of one-design calls and
of batches of 100, twice: on the machine as it is, and with two busy-loop
processes this script starts (and stops) itself, as when a user runs other
optimisers beside it.  Each figure is printed for the default (the fused
small-batch path of :mod:`robust_phri.methods.metrics.small_batch`), for the
general path with numba's thread choice by batch size (the evaluator before
the fused path) and for the general path with numba's threads forced for
every batch (before issue 16), with the targets (one design ≤ 0.1 ms,
batches of 100 ≤ 0.02 ms per design) and the default's ratio to them.
``--front`` first times the default ε-front of foac-0.4 with the fused and
with the general path (and checks that its numbers are the same).
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import robust_phri as rp  # noqa: E402
from robust_phri.methods.metrics import kernels  # noqa: E402

PAPER = ROOT / "problems" / "aydin2020.toml"
TARGETS = {1: 0.1, 100: 0.02}  # ms per design


def _busy(stop) -> None:  # pragma: no cover - child process
    x = 0
    while not stop.is_set():
        for _ in range(100_000):
            x += 1


def designs(ev, n: int, rng) -> np.ndarray:
    """n stable designs of the evaluator's structure (rejection sampling in its bounds)."""
    params = ev.structure.parameters
    lo = np.array([p.lower for p in params])
    up = np.array([p.upper for p in params])
    th = lo + (up - lo) * rng.random((20 * n, len(params)))
    ok = ev.evaluate(th)["stable"]
    return th[ok][:n]


def per_design_ms(ev, theta: np.ndarray, batch: int, repeats: int) -> float:
    """Median wall time per design [ms] of ``evaluate`` on consecutive batches of ``batch`` designs."""
    n_calls = max(1, repeats // batch) if batch > 1 else repeats
    times = []
    for k in range(n_calls):
        i = (k * batch) % max(1, theta.shape[0] - batch + 1)
        t0 = time.perf_counter()
        ev.evaluate(theta[i : i + batch])
        times.append((time.perf_counter() - t0) / batch)
    return 1e3 * float(np.median(times))


MODES = ("fused", "general", "threads always")


def measure(evs, thetas, repeats: int) -> dict:
    out = {}
    for sid, ev in evs.items():
        for batch in (1, 100):
            for mode in MODES:
                saved = kernels.PARALLEL_MIN_DESIGNS, kernels.PARALLEL_MIN_BOX_DESIGNS
                if mode == "threads always":
                    kernels.PARALLEL_MIN_DESIGNS = kernels.PARALLEL_MIN_BOX_DESIGNS = 0
                ev.FUSED = mode == "fused"
                try:
                    ev.evaluate(thetas[sid][:batch])  # warm (compilation, caches)
                    n = repeats if batch == 1 else 10 * repeats
                    out[sid, batch, mode] = per_design_ms(ev, thetas[sid], batch, n)
                finally:
                    kernels.PARALLEL_MIN_DESIGNS, kernels.PARALLEL_MIN_BOX_DESIGNS = saved
                    del ev.FUSED  # back to the class default
    return out


def report(title: str, res: dict) -> None:
    print(f"\n{title} (load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores), ms per design")
    print(f"{'structure':<18}{'batch':>6}" + "".join(f"{m:>16}" for m in MODES) + f"{'target':>8}{'ratio':>7}  ok")
    for sid, batch in sorted({(k[0], k[1]) for k in res}):
        t = TARGETS[batch]
        a = res[sid, batch, "fused"]
        row = "".join(f"{res[sid, batch, m]:>16.4f}" for m in MODES)
        print(f"{sid:<18}{batch:>6}{row}{t:>8.3f}{a / t:>7.2f}  {'yes' if a <= t else 'NO'}")


def front_times(pb, repeats: int = 2) -> None:
    """The default ε-front of foac-0.4 with the fused and with the general path (wall time, same numbers)."""
    from robust_phri.methods.epsilon import epsilon_front
    from robust_phri.methods.metrics import DesignEvaluator

    epsilon_front(pb, "foac-0.4", levels=[0.8])  # warm
    times, frames = {True: [], False: []}, {}
    try:
        for _ in range(repeats):
            for fused in (True, False):
                DesignEvaluator.FUSED = fused
                t0 = time.perf_counter()
                frames[fused] = epsilon_front(pb, "foac-0.4").to_frame()
                times[fused].append(time.perf_counter() - t0)
    finally:
        DesignEvaluator.FUSED = True
    a, b = frames[True], frames[False]
    cols = [c for c in a.columns if c != "solve_time_s"]
    same = a[cols].equals(b[cols])
    print(f"\nε-front of foac-0.4, {len(a)} levels (load {os.getloadavg()[0]:.1f}): fused "
          f"{min(times[True]):.2f} s, general {min(times[False]):.2f} s (best of {repeats}); "
          f"same numbers: {same}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--skip-load", action="store_true")
    ap.add_argument("--front", action="store_true", help="also time the default ε-front of foac-0.4 both ways")
    args = ap.parse_args()
    pb = rp.load_problem(PAPER)
    if args.front:
        front_times(pb)
    rng = np.random.default_rng(0)
    evs = {sid: pb.evaluator(sid) for sid in ("foac-0.4", "foac-free-alpha")}
    thetas = {sid: designs(ev, 400, rng) for sid, ev in evs.items()}
    import numba
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, "
          f"parallel kernels from {kernels.PARALLEL_MIN_DESIGNS} designs")
    report("as the machine is", measure(evs, thetas, args.repeats))
    if args.skip_load:
        return
    stop = mp.Event()
    procs = [mp.Process(target=_busy, args=(stop,), daemon=True) for _ in range(2)]
    for p in procs:
        p.start()
    try:
        time.sleep(1.0)
        res = measure(evs, thetas, args.repeats)
    finally:
        stop.set()
        for p in procs:
            p.join(5)
    report("with two busy-loop processes", res)


if __name__ == "__main__":
    main()
