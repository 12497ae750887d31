"""Box-mode benchmark (issue 16): the exact box worst case against the corners, as ratios measured in one run.

Run:  python tests/benchmarks/bench_box.py [--structure foac-0.4] [--levels 61] [--skip-scan] [--kernels]

Prints the time of the ε-front (levels 0.30…0.90) with ``worst_case = "box"``
and with the corners, and their ratio (target ≤ 1.5), then the same for the
paper-resolution grid scan (target ≤ 2); ``--kernels`` first prints the CPU
time per design of the two box kernels and of the whole corners evaluation,
on one thread (20,000 random designs), and of ``evaluate`` called with one
design at a time, box and corners (2,000 calls).  Each is timed after a warm-up run
(compilation and caches outside the timing); only the ratios mean anything
on a shared machine.  Each ratio is printed twice: of the wall times (best of
``--repeats``) and of the CPU times of this process (median; numba's threads
included), which another process's load moves far less.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import robust_phri as rp  # noqa: E402

PAPER = ROOT / "problems" / "aydin2020.toml"


def timed(f, repeats: int = 1) -> tuple[float, float]:
    """Best wall time and median CPU time (this process, all its threads) of ``repeats`` runs [s]."""
    best, cpu = np.inf, []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        f()
        best = min(best, time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return best, float(np.median(cpu))


def kernel_costs(corners, box, sid: str, n: int = 20_000) -> None:
    """CPU µs per design, one thread: zero exclusion, box margin, corners evaluation."""
    from robust_phri.methods.metrics import kernels
    from robust_phri.model.stability import TRUST_RATIO

    ev = box.evaluator(sid)
    spec = box.structure(sid)
    lo = np.array([p.lower for p in spec.parameters])
    hi = np.array([p.upper for p in spec.parameters])
    theta = lo + (hi - lo) * np.random.default_rng(1).random((n, lo.size))
    basis, sp, z0, gz, gterms, n_arc = ev._box_path_kernel_terms(1)
    _, a0, a, feat = ev._box_axis_terms(1)
    _, a0f, af, featf = ev._box_axis_terms(ev.refine_factor)
    fine = ev._fine_terms()[0]
    runs = {
        "zero exclusion": lambda t: kernels.affine_box_stability.serial(t, basis.phi0, basis.phi, sp, z0, gz, *gterms,
                                                                        n_arc, TRUST_RATIO),
        "box margin": lambda t: kernels.affine_box_margin.serial(t, basis.phi0[ev.n_arc:], basis.phi[:, ev.n_arc:], a0,
                                                                 a, feat, fine.phi0, fine.phi, a0f, af, featf,
                                                                 ev.refine_factor),
    }
    ev_c = corners.evaluator(sid)

    def corners_eval(t):
        with kernels.threads_for(1):
            ev_c._evaluate_general(t)

    runs["corners evaluation"] = corners_eval
    for name, f in runs.items():
        f(theta[:10])
        best = np.inf
        for _ in range(3):
            t0 = time.process_time()
            f(theta)
            best = min(best, time.process_time() - t0)
        print(f"{sid}, {name}: {best / n * 1e6:.1f} us per design (CPU, one thread)")
    # the documented API one design per call, as the ε-front's polish and start search call it
    for label, pb in (("box", box), ("corners", corners)):
        e = pb.evaluator(sid)
        e.evaluate(theta[:1])
        best = np.inf
        for _ in range(3):
            t0 = time.process_time()
            for k in range(2000):
                e.evaluate(theta[k : k + 1])
            best = min(best, time.process_time() - t0)
        print(f"{sid}, evaluate, one design per call, {label}: {best / 2000 * 1e6:.1f} us per call (CPU)")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--structure", default="foac-0.4")
    ap.add_argument("--levels", type=int, default=61)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--skip-scan", action="store_true")
    ap.add_argument("--kernels", action="store_true", help="first the box kernels' cost per design")
    args = ap.parse_args()
    corners = rp.load_problem(PAPER)
    box = corners.with_worst_case("box")
    if args.kernels:
        kernel_costs(corners, box, args.structure)
    levels = list(np.linspace(0.30, 0.90, args.levels))
    sid = args.structure
    for pb in (corners, box):
        rp.epsilon_front(pb, sid, levels=levels[:3])  # warm-up
    (t_c, c_c), (t_b, c_b) = (timed(lambda pb=pb: rp.epsilon_front(pb, sid, levels=levels), args.repeats)
                              for pb in (corners, box))
    print(f"{sid}, {args.levels}-level epsilon-front (load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores): "
          f"box {t_b:.2f} s, corners {t_c:.2f} s, ratio {t_b / t_c:.2f} (target <= 1.5); "
          f"CPU (median) box {c_b:.2f} s, corners {c_c:.2f} s, ratio {c_b / c_c:.2f}")
    if args.skip_scan:
        return
    for pb in (corners, box):
        rp.scan(pb, sid, chunk_size=1000)  # warm-up
    (t_c, c_c), (t_b, c_b) = (timed(lambda pb=pb: rp.scan(pb, sid)) for pb in (corners, box))
    print(f"{sid}, paper-resolution scan (load {os.getloadavg()[0]:.1f}): box {t_b:.2f} s, corners {t_c:.2f} s, "
          f"ratio {t_b / t_c:.2f} (target <= 2); CPU box {c_b:.2f} s, corners {c_c:.2f} s, ratio {c_b / c_c:.2f}")


if __name__ == "__main__":
    main()
