"""Before/after of the final polish: C per level of the paper's default ε-fronts, polish off vs on.

Run: ``PYTHONPATH=. python tests/benchmarks/bench_polish.py [problem.toml]``.  Prints, per
structure, the time of both fronts, the largest and median decrease of C, the
largest increase (must be ≤ 1e-9), the levels improved by more than
1e-5 · max(1, |C|), and the certificates.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from robust_phri import load_problem
from robust_phri.methods.epsilon import epsilon_front

ROOT = Path(__file__).resolve().parents[2]


def main(path: str | None = None) -> None:
    problem = load_problem(path or ROOT / "problems" / "aydin2020.toml")
    print(f"{'structure':<10} {'levels':>6} {'t_off_s':>8} {'t_on_s':>8} {'max_drop':>10} {'med_drop':>10} "
          f"{'max_rise':>10} {'n>1e-5':>6}  certificates (max residual)")
    for sid in problem.structures:
        t0 = time.perf_counter()
        off = epsilon_front(problem, sid, polish=False).to_frame()
        t1 = time.perf_counter()
        on = epsilon_front(problem, sid).to_frame()
        t2 = time.perf_counter()
        c_off, c_on = off["transparency_cost"].to_numpy(float), on["transparency_cost"].to_numpy(float)
        ok = np.isfinite(c_off) & np.isfinite(c_on)
        drop = c_off[ok] - c_on[ok]
        big = int(np.sum(drop > 1e-5 * np.maximum(1.0, np.abs(c_off[ok]))))
        certs = ", ".join(f"{k} {len(g)} ({g['optimality_residual'].max():.1e})"
                          for k, g in on[on["certificate"] != ""].groupby("certificate"))
        print(f"{sid:<10} {len(on):>6} {t1 - t0:>8.2f} {t2 - t1:>8.2f} {drop.max():>10.3e} {np.median(drop):>10.3e} "
              f"{max(0.0, -drop.min()):>10.3e} {big:>6}  {certs}")
        for e, a, b in zip(off["epsilon"][ok], c_off[ok], c_on[ok]):
            if a - b > 1e-5 * max(1.0, abs(a)):
                print(f"    eps = {e:.4f}: C {a:.6f} -> {b:.6f}")


if __name__ == "__main__":
    main(*sys.argv[1:2])
