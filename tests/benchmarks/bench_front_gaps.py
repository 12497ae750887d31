"""Benchmark: standalone ε-fronts (no grid baseline) against the grid front, issue 13's last item.

Run:  python tests/benchmarks/bench_front_gaps.py PROBLEM[:STRUCTURE] ... [--levels N]

For each structure (all of the problem's unless one is named; grids above 300 000 designs are
skipped): ``scan`` + ``grid_front``, then a standalone ``epsilon_front`` of N default levels (30),
and prints its time, the ρ ranges of both fronts, the worst C excess of a level over the cheapest
grid-front design with ρ ≥ ε (negative: the ε-front is below the grid front at every level) and
the statuses.  Not collected by pytest.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import robust_phri as rp


def check(path: str, sid: str | None, n_levels: int) -> None:
    """Print one line per structure of ``path`` (or only ``sid``)."""
    pb = rp.load_problem(path)
    for s in [sid] if sid else list(pb.structures):
        spec = pb.structure(s)
        if spec.grid_size() > 300_000:
            print(path, s, "skipped: grid of", spec.grid_size(), "designs")
            continue
        g = rp.grid_front(rp.scan(pb, s))
        t = time.perf_counter()
        f = rp.epsilon_front(pb, s, n_levels=n_levels).to_frame()
        dt = time.perf_counter() - t
        worst, at = -np.inf, None
        for _, r in f.iterrows():
            ok = g[g.vector_margin >= r.epsilon]
            if len(ok) and np.isfinite(r.transparency_cost):
                c = ok.transparency_cost.min()
                d = (r.transparency_cost - c) / max(1.0, abs(c))
                if d > worst:
                    worst, at = d, (round(r.epsilon, 4), r.status)
        print(f"{path.split('/')[-1]} {s}: {dt:.1f} s, {len(f)} levels; grid front rho {g.vector_margin.min():.4f}"
              f"..{g.vector_margin.max():.4f}, levels {f.epsilon.min():.4f}..{f.epsilon.max():.4f}; worst C excess "
              f"/ max(1, |C|) {worst:+.4f} at {at}; {dict(f.status.value_counts())}", flush=True)


def main(argv: list[str]) -> None:
    n_levels = 30
    if "--levels" in argv:
        k = argv.index("--levels")
        n_levels = int(argv[k + 1])
        argv = argv[:k] + argv[k + 2 :]
    for arg in argv:
        path, _, sid = arg.partition(":")
        check(path, sid or None, n_levels)


if __name__ == "__main__":
    main(sys.argv[1:])
