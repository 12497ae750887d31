"""Plant-set benchmark (issue 18): scan and ε-front time for 1, 2, 4 and 8 plant models, in one run.

Run:  python tests/benchmarks/bench_plant_set.py [--structure foac-0.4] [--levels 31] [--models 1 2 4 8]
      [--repeats 1]

The models are the paper problem's reference plant (nominal) and a family of
dead times 12-18 ms (``[plants.latency]``, ``plant_set.samples = n - 1``).
The scan is the structure's grid at m_F step 0.5, b_F step 5 (20,000 designs;
serial, one process); the ε-front has ``--levels`` levels 0.30…0.90.  Each
is timed after a warm-up (compilation and caches outside the timing), the
least of ``--repeats`` runs (the machine's load moves single runs).
Printed: seconds and the ratio to the one-model time, and that ratio divided
by the number of models (≤ 1: no faster than linear growth); for the front
also its convex subproblems and its constraint points (a model's rows have
points only at the stride grid and at that model's own minima of |1 + L|).
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import robust_phri as rp  # noqa: E402
from robust_phri.methods.epsilon import EpsilonFront  # noqa: E402
from bench_box import timed  # noqa: E402  (least wall time of repeats; the benchmarks' folder is on the path)

PAPER = ROOT / "problems" / "aydin2020.toml"


def problem(n_models: int, structure: str):
    """The paper problem with ``n_models`` plant models (one structure, a coarser grid)."""
    with open(PAPER, "rb") as fh:
        d = tomllib.load(fh)
    d.pop("report")
    d.pop("simulation")
    st = d["structures"][structure]
    st["m_F"]["step"], st["b_F"]["step"] = 0.5, 5.0
    d["structures"] = {structure: st}
    if n_models == 2:
        d["plants"] = {"latency": {"like": "nominal", "G": {"delay": 0.018}}}
    elif n_models > 2:
        d["plants"] = {"latency": {"like": "nominal", "G": {"delay": [0.012, 0.018]}}}
        d["plant_set"] = {"samples": n_models - 1}
    pb = rp.parse_problem(d, source=str(PAPER), base_dir=PAPER.parent)
    assert len(pb.plant_models) == n_models
    return pb


def front_work(pb, sid: str, levels) -> tuple[int, int]:
    """(convex subproblems, constraint points at the end) of one ε-front."""
    front = EpsilonFront(pb, sid, levels)
    result = front.run()
    return int(result.to_frame()["iterations"].sum()), front.solver.grid.n_points


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--structure", default="foac-0.4")
    ap.add_argument("--levels", type=int, default=31)
    ap.add_argument("--models", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    sid = args.structure
    levels = list(np.linspace(0.30, 0.90, args.levels))
    rows = []
    for n in args.models:
        pb = problem(n, sid)
        rp.epsilon_front(pb, sid, levels=levels[:2])  # warm-up: kernels, caches
        t_scan = timed(lambda: rp.scan(pb, sid), args.repeats)
        t_front = timed(lambda: rp.epsilon_front(pb, sid, levels=levels), args.repeats)
        its, points = front_work(pb, sid, levels)
        rows.append((n, t_scan, t_front, its, points))
        print(f"  {n} models: scan {t_scan:7.2f} s   ε-front {t_front:7.2f} s", flush=True)
    n1, s1, f1 = rows[0][:3]
    print(f"\n{sid}: scan of {rp.parameter_grid(problem(1, sid).structure(sid)).shape[0]} designs, "
          f"ε-front of {args.levels} levels")
    print(f"{'models':>6} {'scan s':>8} {'ratio':>6} {'ratio/models':>12} {'front s':>8} {'ratio':>6} "
          f"{'ratio/models':>12} {'subproblems':>11} {'points':>7}")
    for n, s, f, its, points in rows:
        print(f"{n:>6} {s:>8.2f} {s / s1:>6.2f} {s / s1 / (n / n1):>12.2f} {f:>8.2f} {f / f1:>6.2f} "
              f"{f / f1 / (n / n1):>12.2f} {its:>11} {points:>7}")


if __name__ == "__main__":
    main()
