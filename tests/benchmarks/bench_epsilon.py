"""Benchmark: 100-level ε-constraint front vs the paper-resolution grid scan.

Run:  python tests/benchmarks/bench_epsilon.py [structure] [n_levels]

Prints

* the subproblem backends compared on the same SOCPs: built once in cvxpy
  with ``cp.Parameter`` (DPP) and re-solved with ``solver=cp.CLARABEL``, vs
  the direct Clarabel call of :class:`robust_phri.methods.epsilon.ClarabelBackend`
  (median setup + solve time per subproblem), and the readable cvxpy backend
  (:class:`robust_phri.methods.epsilon.CvxpyBackend`, canonicalised anew each
  time);
* the total time of the ε-front (every point verified by the evaluator)
  for the default ``constraint="disc"`` and for ``"soc"``, the solver time
  per convex subproblem and the subproblems (CCP iterations) per level
  (median, max);
* the time of ``robust_phri.methods.scan`` of the same structure on the paper's grid
  (m_F step 0.1, b_F step 1), the ratio ε-front / scan (target ≤ 1/10) and
  how the fronts compare.

Fronts are timed ``REPEATS`` times and scans twice; the best of each is
used for the ratio (the median and the CPU time are printed too).

Every timing line carries the 1-minute load average (the machine may be
shared).  Not collected by pytest.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from robust_phri import load_problem, scan
from robust_phri.methods.epsilon import ClarabelBackend, CvxpyBackend, epsilon_front
from robust_phri.methods.fronts.pareto import grid_front, min_cost_at_margin

PAPER = Path(__file__).resolve().parents[2] / "problems" / "aydin2020.toml"
#: Timed runs of each front; the best is reported (timeit's convention: the
#: others measure the machine's other load, not the code).
REPEATS = 3


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


class _Recorder(ClarabelBackend):
    """The direct Clarabel backend, keeping each subproblem (its conic form) and its solve time."""

    def __init__(self, keep: bool = False) -> None:
        self.keep = keep
        self.problems: list = []
        self.times: list = []

    def solve(self, problem):
        t = time.perf_counter()
        try:
            return super().solve(problem)
        finally:
            self.times.append(time.perf_counter() - t)
            if self.keep and problem.role == "descent":
                self.problems.append(problem)


def compare_backends(problems, n_max: int = 300) -> None:
    """Same SOCPs, cvxpy (Parameters, DPP, built once) vs direct Clarabel."""
    import cvxpy as cp

    subs = problems[:: max(1, len(problems) // n_max)]
    probs = [p.conic() for p in subs]
    # the cone layout is [nonnegative(n_lin), SOC(3) × n_soc]; n_soc (cost cones)
    # is fixed, n_lin (box + active constraint rows) varies: a fixed-size DPP
    # problem must be padded.  In favour of cvxpy, pad only to the 90th
    # percentile of n_lin and compare on the subproblems that fit
    n = probs[0].q.size
    n_soc = len(probs[0].cones) - 1
    M = int(np.percentile([p.cones[0].dim for p in probs], 90))
    subs = [s for s, p in zip(subs, probs) if p.cones[0].dim <= M]
    probs = [p for p in probs if p.cones[0].dim <= M]
    x = cp.Variable(n)
    q = cp.Parameter(n)
    A_lin, b_lin = cp.Parameter((M, n)), cp.Parameter(M)
    A_soc = [cp.Parameter((n_soc, n)) for _ in range(3)]
    b_soc = [cp.Parameter(n_soc) for _ in range(3)]
    u = [b_soc[r] - A_soc[r] @ x for r in range(3)]
    prob = cp.Problem(cp.Minimize(q @ x), [A_lin @ x <= b_lin, cp.SOC(u[0], cp.vstack([u[1], u[2]]), axis=0)])
    assert prob.is_dcp(dpp=True)
    opts = dict(solver=cp.CLARABEL, tol_gap_abs=1e-7, tol_gap_rel=1e-7)

    t_cvx, t_dir, t_read, dx = [], [], [], []
    direct, readable = ClarabelBackend(), CvxpyBackend()
    for k, (p, sub) in enumerate(zip(probs, subs)):
        A = p.A.toarray()
        nl = p.cones[0].dim
        a = np.zeros((M, n))
        b = np.ones(M)  # padding rows 0 ≤ 1: never active
        a[:nl], b[:nl] = A[:nl], p.b[:nl]
        t0 = time.perf_counter()
        q.value, A_lin.value, b_lin.value = p.q, a, b
        for r in range(3):
            A_soc[r].value = A[nl + r :: 3]
            b_soc[r].value = p.b[nl + r :: 3]
        prob.solve(**opts)
        t1 = time.perf_counter()
        x_dir = direct.solve(p)
        t2 = time.perf_counter()
        readable.solve(sub)
        t3 = time.perf_counter()
        if k:  # the first cvxpy solve canonicalises: not a re-solve
            t_cvx.append(t1 - t0)
            t_dir.append(t2 - t1)
            t_read.append(t3 - t2)
        dx.append(np.max(np.abs(x.value[: n - n_soc] - x_dir[: n - n_soc])))
    print(f"backends on {len(t_cvx)} subproblems (n = {n}, ≤ {M} linear rows + {n_soc} SOC(3)), {_load()}:")
    print(f"  cvxpy Parameters + CLARABEL: median {np.median(t_cvx) * 1e3:.2f} ms, max {np.max(t_cvx) * 1e3:.2f} ms")
    print(f"  direct Clarabel:             median {np.median(t_dir) * 1e3:.2f} ms, max {np.max(t_dir) * 1e3:.2f} ms")
    print(f"  readable cvxpy backend:      median {np.median(t_read) * 1e3:.2f} ms, max {np.max(t_read) * 1e3:.2f} ms")
    print(f"  ratio cvxpy / direct (medians): {np.median(t_cvx) / np.median(t_dir):.1f}; "
          f"max |Δξ| between the two {max(dx):.1e}")


def main(structure: str = "foac-0.4", n_levels: int = 100) -> None:
    problem = load_problem(PAPER)
    epsilon_front(problem, "ioac", levels=[0.8])  # warm-up: imports, numba kernel cache

    fronts = {}
    for constraint in ("disc", "soc"):
        walls, cpus = [], []
        for rep in range(REPEATS):
            # the same front each time (deterministic): repeats only time it
            rec = _Recorder(keep=constraint == "disc" and rep == 0)
            t0, c0 = time.perf_counter(), time.process_time()
            front = epsilon_front(problem, structure, n_levels=n_levels, constraint=constraint, backend=rec).to_frame()
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            if rep == 0:
                first = rec
        rec = first
        t_front = min(walls)
        fronts[constraint] = (front, t_front)
        it = front["iterations"].to_numpy()
        ts = np.asarray(rec.times)
        tag = f"[{constraint}]"
        print(f"{tag} ε-front of {structure}: {len(front)} levels "
              f"(ε {front['epsilon'].max():.4f} → {front['epsilon'].min():.4f}) in {t_front:.2f} s "
              f"(best of {REPEATS}; median {np.median(walls):.2f} s; CPU {min(cpus):.2f} s), {_load()}")
        print(f"{tag}   statuses: {front['status'].value_counts().to_dict()}")
        print(f"{tag}   solver time {ts.sum():.2f} s over {ts.size} subproblems: "
              f"per subproblem median {np.median(ts) * 1e3:.2f} ms, max {ts.max() * 1e3:.2f} ms")
        print(f"{tag}   subproblems (CCP iterations) per level: median {np.median(it):.0f}, max {it.max()}")
        short = front["vector_margin"] < front["epsilon"] - 1e-6
        print(f"{tag}   verified ρ < ε − 1e-6 at {int(short.sum())} levels; all stable: {bool(front['stable'].all())}")
        if constraint == "disc":
            compare_backends(rec.problems)
    d, s = fronts["disc"][0], fronts["soc"][0]
    print(f"C(disc) − C(soc): min {np.min(d.transparency_cost - s.transparency_cost):+.2e}, "
          f"max {np.max(d.transparency_cost - s.transparency_cost):+.2e}")

    walls = []
    for _ in range(2):
        t0 = time.perf_counter()
        table = scan(problem, structure)
        walls.append(time.perf_counter() - t0)
    t_scan = min(walls)
    print(f"grid scan of {structure}: {len(table)} points in {t_scan:.2f} s (best of 2: "
          f"{', '.join(f'{w:.2f}' for w in walls)} s), {_load()}")
    front, t_front = fronts["disc"]
    print(f"ratio ε-front (disc, default) / scan: {t_front / t_scan:.3f} (target ≤ 0.1); "
          f"soc: {fronts['soc'][1] / t_scan:.3f}")

    best = min_cost_at_margin(table[table["stable"]], front["epsilon"].to_numpy())
    gain = best - front["transparency_cost"].to_numpy()
    fin = np.isfinite(gain)
    print(f"C_grid(ρ ≥ ε) − C_ε over {int(fin.sum())} levels with a grid point: min {gain[fin].min():.5f}, "
          f"median {np.median(gain[fin]):.5f}, max {gain[fin].max():.5f}")
    gf = grid_front(table)
    print(f"grid front: {len(gf)} points, ρ {gf['vector_margin'].min():.4f} … {gf['vector_margin'].max():.4f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "foac-0.4", int(sys.argv[2]) if len(sys.argv) > 2 else 100)
