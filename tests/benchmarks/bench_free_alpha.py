"""Benchmark: the free-α ε-front against warm-started SLSQP from a fixed start, in one process, per phase.

Run::

    PYTHONPATH=. python tests/benchmarks/bench_free_alpha.py [--repeats 3] [--levels 61]

For ``--repeats`` runs: the 61-level ε-front of foac-free-alpha on the paper
problem (ε = 0.90 … 0.30; time T, wall and CPU, split into the start search
and setup, the levels and the final polish), then warm-started SLSQP per
level as in ``bench_peers.py`` (:func:`bench_peers.run_warm_slsqp`) from a
fixed design, ``SLSQP_START``: the front's design at ε = 0.90 before issue
16's SCP changes, which bench_peers started from until then.  Warm SLSQP's
time depends chaotically on its start (from a design 8e-8 away in b_F it
took 3× as long and failed at 55 of 61 levels), so a fixed start keeps its
time comparable across versions of the front.  Prints each run and the
medians of T and of the ratio warm SLSQP / T (wall and CPU).  Not collected
by pytest.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_peers  # noqa: E402

from robust_phri import load_problem  # noqa: E402
from robust_phri.methods.epsilon import EpsilonFront, epsilon_front  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SID = "foac-free-alpha"
#: (m_F, b_F, α) of the ε-front at ε = 0.90 before issue 16's SCP changes.
SLSQP_START = np.array([100.0, 263.7476810813218, 0.2407660094742527])


def timed_front(problem, levels):
    """(front table, wall [s], CPU [s], wall per phase [s]) of one ε-front."""
    front = EpsilonFront(problem, SID, levels)
    phases = {"setup": 0.0, "levels": 0.0, "polish": 0.0}

    def timer(name, fun):
        def run(*a, **k):
            t = time.perf_counter()
            try:
                return fun(*a, **k)
            finally:
                phases[name] += time.perf_counter() - t
        return run

    front.setup, front.next = timer("setup", front.setup), timer("levels", front.next)
    front.polish_levels = timer("polish", front.polish_levels)
    w, c = time.perf_counter(), time.process_time()
    table = front.run().to_frame()
    return table, time.perf_counter() - w, time.process_time() - c, phases


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--levels", type=int, default=61)
    ap.add_argument("--problem", default=str(ROOT / "problems" / "aydin2020.toml"))
    a = ap.parse_args(argv)
    levels = np.linspace(0.90, 0.30, a.levels)
    epsilon_front(load_problem(a.problem), SID, levels=levels[:2])  # compiled kernels, caches
    rows = []
    for k in range(a.repeats):
        table, t_wall, t_cpu, ph = timed_front(load_problem(a.problem), levels)
        need = bench_peers.needs(levels, table["vector_margin"].to_numpy(float))
        problem = load_problem(a.problem)
        w, c = time.perf_counter(), time.process_time()
        bench_peers.run_warm_slsqp(problem, SID, levels, need, SLSQP_START)
        s_wall, s_cpu = time.perf_counter() - w, time.process_time() - c
        rows.append((t_wall, t_cpu, s_wall, s_cpu))
        print(f"run {k}: T = {t_wall:.2f} s (CPU {t_cpu:.2f}; setup {ph['setup']:.2f}, levels {ph['levels']:.2f}, "
              f"polish {ph['polish']:.2f}; {int(table['iterations'].sum())} subproblems), warm SLSQP {s_wall:.2f} s "
              f"(CPU {s_cpu:.2f}): {s_wall / t_wall:.2f} T (CPU {s_cpu / t_cpu:.2f}), load {os.getloadavg()[0]:.1f}",
              flush=True)
    r = np.array(rows)
    print(f"median T = {np.median(r[:, 0]):.2f} s, warm SLSQP / T = {np.median(r[:, 2] / r[:, 0]):.2f} "
          f"(CPU {np.median(r[:, 3] / r[:, 1]):.2f}) over {a.repeats} runs")


if __name__ == "__main__":
    main()
