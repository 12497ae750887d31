"""Issue 16 in one run: every target as a ratio measured in the same process, then a table of targets.

Run::

    PYTHONPATH=. python tests/benchmarks/bench_issue16.py [--budget 100] [--levels 61]
        [--scaling-budget 1] [--scaling-levels 11] [--skip-scaling] [--quick]

(pymoo and moocore: ``pip install robust_phri[bench]``.)  In this order, on
the paper problem (``problems/aydin2020.toml``):

1. evaluator calls (:mod:`bench_evaluator`): ms per design of one-design
   calls and of batches of 100, foac-0.4 and foac-free-alpha, on the machine
   as it is and beside two busy-loop processes (targets for foac-0.4: 0.1
   and 0.02 ms; for free-α designs, each its own α, a batch must cost no more
   per design than one design per call);
2. the issue's ε = 0.49 design of foac-0.4 against the front's at that
   level, with ``levels=[0.49]`` alone and within the 61 levels;
3. the ε-front against warm SLSQP, multi-start SLSQP, NSGA-II and a grid
   (:func:`bench_peers.compare`) for foac-0.4 and foac-free-alpha at
   ``--budget`` × the front's time (the issue: 100): never beaten, the
   certificate at every level, and free-α's time against warm SLSQP's;
4. box against corners: the ε-front (``--levels`` levels, median of 5
   alternating pairs) and the paper-resolution scan (median of 3);
5. scaling with the number of parameters: foac-0.4 (2), msd (3),
   msd-free-alpha (4) at ``--scaling-budget`` × T and ``--scaling-levels``
   levels (the issue: "at the same time budget"; 1 gives every method
   exactly the front's time).

The last table lists each target, the figure measured, its ratio to the
target (≤ 1 meets it) and yes/NO.  ``--quick`` is a smoke run (budget 1,
11 levels, no load, scaling at budget 1 with 3 levels).  Not collected by
pytest.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_evaluator  # noqa: E402
import bench_peers  # noqa: E402

import robust_phri as rp  # noqa: E402

PAPER = ROOT / "problems" / "aydin2020.toml"
#: The design of the issue that beat the front at ε = 0.49 (foac-0.4): (m_F, b_F).
ISSUE_DESIGN = np.array([15.34917680026514, 38.451455436420666])
ISSUE_LEVEL = 0.49
#: Certificates that state a verified local optimum (see robust_phri.methods.epsilon.polish).
CERTIFIED = {"kkt", "trust_region"}


class Targets:
    """Rows of (target, measured, ratio to the target, met)."""

    def __init__(self):
        self.rows = []

    def add(self, target: str, measured: str, ratio: float) -> None:
        """A target met when ``ratio`` ≤ 1."""
        self.rows.append((target, measured, f"{ratio:.3f}", bool(ratio <= 1.0)))

    def count(self, target: str, measured: str, n: int) -> None:
        """A target met when the count ``n`` (of levels beaten, uncertified, …) is 0."""
        self.rows.append((target, measured, f"n = {n}", n == 0))

    def print(self) -> None:
        print(f"\nIssue 16 targets (one run, load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores); "
              "ratio = measured / allowed (≤ 1 meets it); n = a count that must be 0")
        w = max(len(r[0]) for r in self.rows)
        for target, measured, ratio, ok in self.rows:
            print(f"  {target:<{w}}  {measured:<52} {ratio:>7}  {'yes' if ok else 'NO'}")
        print(f"  {sum(r[3] for r in self.rows)} of {len(self.rows)} met")


def evaluator_targets(out: Targets, repeats: int, load: bool) -> None:
    pb = rp.load_problem(PAPER)
    rng = np.random.default_rng(0)
    evs = {sid: pb.evaluator(sid) for sid in ("foac-0.4", "foac-free-alpha")}
    thetas = {sid: bench_evaluator.designs(ev, 400, rng) for sid, ev in evs.items()}
    runs = {"idle": bench_evaluator.measure(evs, thetas, repeats)}
    bench_evaluator.report("as the machine is", runs["idle"])
    if load:
        stop = mp.Event()
        procs = [mp.Process(target=bench_evaluator._busy, args=(stop,), daemon=True) for _ in range(2)]
        for p in procs:
            p.start()
        try:
            time.sleep(1.0)
            runs["two busy processes"] = bench_evaluator.measure(evs, thetas, repeats)
        finally:
            stop.set()
            for p in procs:
                p.join(5)
        bench_evaluator.report("with two busy-loop processes", runs["two busy processes"])
    for how, res in runs.items():
        for batch, allowed in bench_evaluator.TARGETS.items():
            ms = res["foac-0.4", batch, "fused"]
            what = "one design" if batch == 1 else f"batch of {batch}, per design"
            out.add(f"evaluator foac-0.4, {what}, {how}", f"{ms:.4f} ms (≤ {allowed} ms)", ms / allowed)
        # free-α designs (each its own α) are held to grouping, not to the affine targets (docs/performance.md):
        # a batch must cost no more per design than one design per call (no per-design compilation)
        one, batch = res["foac-free-alpha", 1, "fused"], res["foac-free-alpha", 100, "fused"]
        out.add(f"evaluator foac-free-alpha, batch of 100 grouped (≤ one per call), {how}",
                f"{batch:.4f} ms per design, one per call {one:.4f} ms", batch / one)


def issue_design_target(out: Targets, frame61) -> None:
    """The issue's ε = 0.49 design must not beat the front there (alone and within the 61 levels)."""
    pb = rp.load_problem(PAPER)
    r = pb.evaluator("foac-0.4").evaluate(ISSUE_DESIGN[None, :])
    c_issue = float(r["transparency_cost"][0])
    alone = rp.epsilon_front(pb, "foac-0.4", levels=[ISSUE_LEVEL]).to_frame()
    fronts = {"levels=[0.49]": alone}
    if frame61 is not None:
        fronts["61 levels"] = frame61[np.isclose(frame61["epsilon"], ISSUE_LEVEL, atol=1e-9)]
    for label, fr in fronts.items():
        if fr.empty:
            continue
        c_front = float(fr["transparency_cost"].iloc[0])
        tol = 1e-5 * max(1.0, abs(c_front))
        # ratio ≤ 1 iff the issue's design is not cheaper by more than tol
        out.add(f"issue's ε = 0.49 design does not beat the front ({label})",
                f"C front {c_front:.6f}, design {c_issue:.6f} (ρ {r['vector_margin'][0]:.10f})",
                max(0.0, c_front - c_issue) / tol)


def peer_targets(out: Targets, n_levels: int, budget: float) -> dict:
    pb = rp.load_problem(PAPER)
    res = {}
    for sid in ("foac-0.4", "foac-free-alpha"):
        s = bench_peers.compare(pb, sid, n_levels, budget)
        res[sid] = s
        rows = s["rows"]
        for name in ("ms-slsqp", "nsga2"):
            row = rows[name]
            out.count(f"{sid}: {name} at {row['time_ratio']:.0f}x T beats the front at no level",
                      f"n_beat {row['n_beat']} (n_beat_tol {row['n_beat_tol']})", row["n_beat"])
        fr = s["frame"]
        reached = fr["status"] != "unreachable"
        cert = fr.loc[reached, "certificate"].isin(CERTIFIED)
        out.count(f"{sid}: every level a verified local optimum (certificate)",
                f"{int(cert.sum())} of {int(reached.sum())} levels "
                f"({', '.join(f'{k} {v}' for k, v in fr.loc[reached, 'certificate'].value_counts().items())})",
                  int(reached.sum() - cert.sum()))
        if sid == "foac-free-alpha":
            warm = rows["warm-slsqp"]["time_ratio"]
            # T / (0.5 · warm SLSQP's time) = 2 / (warm / T)
            out.add("foac-free-alpha: front time ≤ 0.5 × warm SLSQP's", f"T {s['T']:.2f} s, warm SLSQP {warm:.2f} T",
                    2.0 / warm)
            with_start = warm + s["t_start"] / s["T"]
            out.add("  … counting SLSQP's start search (the front's T has it)", f"warm SLSQP {with_start:.2f} T",
                    2.0 / with_start)
            w = rows["warm-slsqp"]
            out.count("foac-free-alpha: no level worse than warm SLSQP's", f"n_beat {w['n_beat']}, "
                      f"gap median {w['gap_median']:+.1e}", w["n_beat"])
    return res


def _median_ratio(run_a, run_b, pairs: int) -> tuple[float, float, float]:
    """Median over alternating pairs of (time of run_b, time of run_a, ratio b/a)."""
    ta, tb = [], []
    for _ in range(pairs):
        for f, t in ((run_a, ta), (run_b, tb)):
            t0 = time.perf_counter()
            f()
            t.append(time.perf_counter() - t0)
    ratios = np.array(tb) / np.array(ta)
    return float(np.median(tb)), float(np.median(ta)), float(np.median(ratios))


def box_targets(out: Targets, n_levels: int, front_pairs: int, scan_pairs: int) -> None:
    corners = rp.load_problem(PAPER)
    box = corners.with_worst_case("box")
    sid, levels = "foac-0.4", list(np.linspace(0.30, 0.90, n_levels))
    for pb in (corners, box):
        rp.epsilon_front(pb, sid, levels=levels[:3])  # warm-up: compilation and caches outside the timing
    tb, tc, ratio = _median_ratio(lambda: rp.epsilon_front(corners, sid, levels=levels),
                                  lambda: rp.epsilon_front(box, sid, levels=levels), front_pairs)
    print(f"\n{sid}, {n_levels}-level ε-front: box {tb:.2f} s, corners {tc:.2f} s, median ratio {ratio:.2f} "
          f"({front_pairs} pairs)")
    out.add(f"box ε-front ≤ 1.5 × corner front ({sid}, {n_levels} levels)", f"ratio {ratio:.2f}", ratio / 1.5)
    for pb in (corners, box):
        rp.scan(pb, sid, chunk_size=1000)
    tb, tc, ratio = _median_ratio(lambda: rp.scan(corners, sid), lambda: rp.scan(box, sid), scan_pairs)
    print(f"{sid}, paper-resolution scan: box {tb:.2f} s, corners {tc:.2f} s, median ratio {ratio:.2f} "
          f"({scan_pairs} pairs)")
    out.add(f"box scan ≤ 2 × corner scan ({sid}, paper resolution)", f"ratio {ratio:.2f}", ratio / 2.0)


def scaling(n_levels: int, budget: float) -> None:
    with open(PAPER, "rb") as fh:
        data = tomllib.load(fh)
    data["structures"].update({t: {"type": t} for t in ("msd", "msd-free-alpha")})
    pb = rp.parse_problem(data, source=str(PAPER))
    res = {sid: bench_peers.compare(pb, sid, n_levels, budget) for sid in ("foac-0.4", "msd", "msd-free-alpha")}
    print(f"\nScaling with the number of parameters ({n_levels} levels, peers at {budget}x T): "
          "time/T, gap median / worst, failed; n_beat of any peer")
    names = ("warm-slsqp", "ms-slsqp", "nsga2", "grid")
    print(f"  {'structure':<16} {'n_p':>3} {'T [s]':>7}  " + "  ".join(f"{n:<30}" for n in names) + "  n_beat")
    for sid, s in res.items():
        n_p = len(pb.structure(sid).param_names)
        cells = [f"{r['time_ratio']:.2f}, {r['gap_median']:+.1e} / {r['gap_worst']:+.1e}, {r['failed']}"
                 for r in (s["rows"][n] for n in names)]
        beat = max(s["rows"][n]["n_beat"] for n in names)
        print(f"  {sid:<16} {n_p:>3} {s['T']:>7.2f}  " + "  ".join(f"{c:<30}" for c in cells) + f"  {beat}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=100.0, help="peers' budget as a multiple of the front's time")
    ap.add_argument("--levels", type=int, default=61)
    ap.add_argument("--scaling-budget", type=float, default=1.0,
                    help="the scaling table's peer budget × T (1: every method the front's time)")
    ap.add_argument("--scaling-levels", type=int, default=11)
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--repeats", type=int, default=200, help="evaluator calls per figure")
    ap.add_argument("--quick", action="store_true", help="smoke run: budget 1, 11 levels, no load")
    a = ap.parse_args(argv)
    if a.quick:
        a.budget, a.levels, a.scaling_budget, a.scaling_levels, a.repeats = 1.0, 11, 1.0, 3, 20
    t0 = time.perf_counter()
    out = Targets()
    evaluator_targets(out, a.repeats, load=not a.quick)
    peers = peer_targets(out, a.levels, a.budget)
    issue_design_target(out, peers["foac-0.4"]["frame"])
    box_targets(out, a.levels, 5 if not a.quick else 1, 3 if not a.quick else 1)
    if not a.skip_scaling:
        scaling(a.scaling_levels, a.scaling_budget)
    out.print()
    print(f"  whole run {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
