"""Grid-scan benchmark (issue 6): speed, accuracy against a dense reference, memory, scaling.

Run:  python tests/benchmarks/bench_scan.py [--structure foac-0.4] [--skip-reference] [--skip-scaling] [--skip-box]

Prints
* the paper-resolution scan time of one structure;
* ρ error against a reference on a 20,000-point log frequency grid over the
  same range (max and 99th percentile over every stable grid point) and the
  number of grid points whose stability verdict differs (must be 0); the
  reference is a separate, plain implementation (compiled here): minimum of
  the sampled |1 + L| and the winding number by signed crossings of every
  sample, no refinement, no trust test, no fallback;
* the speed ratio against a plain numpy implementation that broadcasts the
  parameter × frequency array on that dense grid (timed on a random subset,
  extrapolated linearly to the whole grid);
* time and peak RSS of scans of 10^4, 10^5 and 10^6 points (each in a fresh
  process);
* the same paper-resolution scan with ``worst_case = "box"`` (compiled box
  margin and zero exclusion), its time beside the corners scan's, the
  largest corner − box ρ and the number of differing stability verdicts.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
from numba import njit, prange

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

import robust_phri as rp  # noqa: E402
from robust_phri.model.loop import equivalent_impedance  # noqa: E402
from robust_phri.model.stability import contour_path  # noqa: E402

PAPER = ROOT / "problems" / "aydin2020.toml"
N_REF = 20_000


@njit(parallel=True, cache=True)
def _reference(theta, phi0, phi, g, n_arc, rob, stab):
    n, n_c, n_path = theta.shape[0], g.shape[0], phi0.shape[0]
    rho2 = np.full(n, np.inf)
    wind = np.zeros((n, n_c), dtype=np.int64)
    for i in prange(n):
        for c in range(n_c):
            if not (rob[c] or stab[c]):
                continue
            pre = 0.0
            pim = 0.0
            w = 0
            for j in range(n_path):
                zc = phi0[j] + theta[i, 0] * phi[0, j] + theta[i, 1] * phi[1, j]
                f = 1.0 + g[c, j] / zc
                if rob[c] and j >= n_arc:
                    m2 = f.real * f.real + f.imag * f.imag
                    if m2 < rho2[i]:
                        rho2[i] = m2
                if j > 0 and (pim > 0) != (f.imag > 0):
                    x = pre - (f.real - pre) * pim / (f.imag - pim)
                    if x < 0:
                        w += 1 if pim > 0 else -1
                pre = f.real
                pim = f.imag
            wind[i, c] = 2 * w
    return np.sqrt(rho2), wind


def reference(problem, sid, theta):
    """ρ and stability on the dense 20,000-point grid (plain method)."""
    grid = problem.robustness.grid
    omega = 2 * np.pi * np.logspace(np.log10(grid.f_min_hz), np.log10(grid.f_max_hz), N_REF)
    path = contour_path(omega)
    n_arc = path.size - omega.size
    ev = problem.evaluator(sid)
    basis = ev.structure.affine_basis(path)
    c = ev.corners
    g = problem.plant(path)[None, :] * equivalent_impedance(path, c[:, 0], c[:, 1], c[:, 2])
    rob = np.zeros(len(c), bool)
    rob[ev.rob_idx] = True
    stab = np.zeros(len(c), bool)
    stab[ev.stab_idx] = True
    rho, wind = _reference(theta, basis.phi0, basis.phi, g, n_arc, rob, stab)
    stable = np.all(wind[:, stab] == 0, axis=1)
    return rho, stable


def numpy_broadcast(problem, sid, theta):
    """The plain numpy reference: the whole (sets × frequencies) array per corner."""
    grid = problem.robustness.grid
    omega = 2 * np.pi * np.logspace(np.log10(grid.f_min_hz), np.log10(grid.f_max_hz), N_REF)
    s = 1j * omega
    ev = problem.evaluator(sid)
    zc = ev.structure.impedance(s, theta)
    p = problem.plant(s)
    rho = np.full(theta.shape[0], np.inf)
    stable = np.ones(theta.shape[0], bool)
    for c in ev.corners[ev.stab_idx]:
        f = 1.0 + p * equivalent_impedance(s, *c) / zc
        rho = np.minimum(rho, np.abs(f).min(axis=1))
        ph = np.unwrap(np.angle(f), axis=1)
        stable &= np.abs(ph[:, -1] + np.pi / 2 * (c[2] > 0)) < np.pi
    cost = ev.transparency_cost(theta)
    return rho, stable, cost


def scaling_run(n_target: int) -> dict:
    """One scan of about n_target points in a fresh process: time and peak RSS."""
    code = f"""
import json, resource, sys, time, tomllib, copy
sys.path.insert(0, {str(ROOT)!r})
import robust_phri as rp
d = tomllib.load(open({str(PAPER)!r}, "rb"))
st = d["structures"]["foac-0.4"]
steps = {{10_000: (1.0, 5.0), 100_000: (0.5, 1.0), 1_000_000: (0.05, 1.0)}}[{n_target}]
st["m_F"]["step"], st["b_F"]["step"] = steps
pb = rp.parse_problem(d, source="bench")
rp.scan(pb, "foac-0.4", chunk_size=1000)  # compile / warm the cache
t = time.perf_counter(); table = rp.scan(pb, "foac-0.4"); dt = time.perf_counter() - t
# VmHWM belongs to this exec'd image; ru_maxrss would carry the parent's peak over
hwm = [l for l in open("/proc/self/status") if l.startswith("VmHWM")][0].split()[1]
print(json.dumps({{"points": len(table), "time_s": dt, "peak_rss_mib": int(hwm) / 1024}}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def box_scan(sid: str, corners, t_corners: float) -> None:
    """The paper-resolution scan in box mode, against the corners scan ``corners`` (t_corners s)."""
    raw = tomllib.load(open(PAPER, "rb"))
    raw["robustness"]["worst_case"] = "box"
    pb = rp.parse_problem(raw, source="bench-box")
    rp.scan(pb, sid, chunk_size=1000)  # warm-up outside the timing
    t = time.perf_counter()
    table = rp.scan(pb, sid)
    t_box = time.perf_counter() - t
    print(f"paper-resolution box scan of {sid}: {len(table)} points in {t_box:.2f} s "
          f"(corners {t_corners:.2f} s, ratio {t_box / t_corners:.1f}x)")
    both = table["stable"].to_numpy() & corners["stable"].to_numpy()
    diff = corners["vector_margin"].to_numpy()[both] - table["vector_margin"].to_numpy()[both]
    n_diff = int(np.sum(table["stable"].to_numpy() != corners["stable"].to_numpy()))
    print(f"box vs corners: max corner - box rho {diff.max():.3g} over {both.sum()} designs stable in both, "
          f"{n_diff} stability verdicts differ")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--structure", default="foac-0.4")
    ap.add_argument("--skip-reference", action="store_true")
    ap.add_argument("--skip-scaling", action="store_true")
    ap.add_argument("--skip-box", action="store_true")
    args = ap.parse_args()
    sid = args.structure
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}")
    pb = rp.load_problem(PAPER)
    theta = rp.parameter_grid(pb.structures[sid])
    rp.scan(pb, sid, chunk_size=1000)  # JIT / cache warm-up outside the timing
    t = time.perf_counter()
    table = rp.scan(pb, sid)
    t_scan = time.perf_counter() - t
    print(f"paper-resolution scan of {sid}: {len(table)} points in {t_scan:.2f} s (target <= 5 s)")

    if not args.skip_box:
        box_scan(sid, table, t_scan)

    if not args.skip_reference:
        t = time.perf_counter()
        rho_ref, stable_ref = reference(pb, sid, theta)
        t_ref = time.perf_counter() - t
        ours_stable = table["stable"].to_numpy()
        diff = int(np.sum(ours_stable != stable_ref))
        both = ours_stable & stable_ref
        err = np.abs(table["vector_margin"].to_numpy()[both] - rho_ref[both])
        print(f"reference ({N_REF} frequencies, compiled plain method) took {t_ref:.1f} s")
        print(f"stability verdicts differing from the reference: {diff} of {len(table)}")
        for i in np.flatnonzero(ours_stable != stable_ref)[:10]:
            print(f"  differs at {dict(zip(pb.structures[sid].param_names, theta[i]))}: ours stable={ours_stable[i]} "
                  f"marginal={table['marginal'].iloc[i]}, reference stable={stable_ref[i]}, reference min|1+L| = {rho_ref[i]:.3g}")
        print(f"|rho - rho_ref| over {both.sum()} stable points: max {err.max():.3g}, p99 {np.percentile(err, 99):.3g} (target < 1e-3)")

        rng = np.random.default_rng(0)
        sub = theta[rng.choice(len(theta), 2000, replace=False)]
        t = time.perf_counter()
        numpy_broadcast(pb, sid, sub)
        t_np = (time.perf_counter() - t) * len(theta) / len(sub)
        print(f"plain numpy broadcast on the dense grid: {t_np:.0f} s for the whole grid (from 2000 points), ratio {t_np / t_scan:.0f}x (target >= 20x)")

    if not args.skip_scaling:
        for n in (10_000, 100_000, 1_000_000):
            r = scaling_run(n)
            print(f"scaling: {r['points']:>8d} points  {r['time_s']:7.2f} s  {r['time_s'] / r['points'] * 1e6:6.2f} us/point  peak RSS {r['peak_rss_mib']:.0f} MiB")


if __name__ == "__main__":
    main()
