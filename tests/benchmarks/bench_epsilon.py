"""Benchmark: 100-level ε-constraint front vs the paper-resolution grid scan.

Run:  python tests/benchmarks/bench_epsilon.py [structure] [n_levels]

Prints the total time of the ε-front (every point verified by the
evaluator), the time of ``robust_phri.scan`` of the same structure on the
paper's grid (m_F step 0.1, b_F step 1), their ratio (target ≤ 1/10), the
solver time per convex subproblem and the subproblems per level (median,
max), and how the fronts compare.  Not collected by pytest.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from robust_phri import load_problem, scan
from robust_phri.epsilon import epsilon_front
from robust_phri.pareto import grid_front, min_cost_at_margin

PAPER = Path(__file__).resolve().parents[2] / "problems" / "aydin2020.toml"


def main(structure: str = "foac-0.4", n_levels: int = 100) -> None:
    problem = load_problem(PAPER)
    epsilon_front(problem, "ioac", levels=[0.8])  # warm-up: imports, numba kernel cache

    for constraint in ("soc", "disc"):
        t0 = time.perf_counter()
        front = epsilon_front(problem, structure, n_levels=n_levels, constraint=constraint)
        t_front = time.perf_counter() - t0
        it = front["iterations"].to_numpy()
        per_sub = front["solve_time_s"].sum() / max(it.sum(), 1)
        print(f"[{constraint}] ε-front of {structure}: {len(front)} levels "
              f"(ε {front['epsilon'].max():.4f} → {front['epsilon'].min():.4f}) in {t_front:.2f} s")
        print(f"[{constraint}]   statuses: {front['status'].value_counts().to_dict()}")
        print(f"[{constraint}]   solver time {front['solve_time_s'].sum():.2f} s, "
              f"{per_sub * 1e3:.2f} ms per subproblem, {it.sum()} subproblems")
        print(f"[{constraint}]   subproblems per level: median {np.median(it):.0f}, max {it.max()}")
        short = front["vector_margin"] < front["epsilon"] - 1e-6
        print(f"[{constraint}]   verified ρ < ε − 1e-6 at {int(short.sum())} levels")
        if constraint == "soc":
            soc_front, t_soc = front, t_front

    t0 = time.perf_counter()
    table = scan(problem, structure)
    t_scan = time.perf_counter() - t0
    print(f"grid scan of {structure}: {len(table)} points in {t_scan:.2f} s")
    print(f"ratio ε-front (soc) / scan: {t_soc / t_scan:.3f} (target ≤ 0.1)")

    best = min_cost_at_margin(table[table["stable"]], soc_front["epsilon"].to_numpy())
    gain = best - soc_front["transparency_cost"].to_numpy()
    print(f"C_grid(ρ ≥ ε) − C_ε: min {gain.min():.5f}, median {np.median(gain):.5f}, max {gain.max():.5f}")
    gf = grid_front(table)
    print(f"grid front: {len(gf)} points, ρ {gf['vector_margin'].min():.4f} … {gf['vector_margin'].max():.4f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "foac-0.4", int(sys.argv[2]) if len(sys.argv) > 2 else 100)
