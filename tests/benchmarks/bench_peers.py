"""Benchmark: the ε-front against general-purpose peers on the same evaluator.

Run::

    PYTHONPATH=. python tests/benchmarks/bench_peers.py [--structures foac-0.4,foac-free-alpha]
        [--levels 61] [--budget 100] [--problem problems/aydin2020.toml] [--add msd]

(scaling with the number of parameters: ``--add msd --structures
foac-0.4,msd`` for 2 and 3.)

(pymoo and moocore: ``pip install robust_phri[bench]``.)  For each structure,
on the levels ε = 0.90 … 0.30 (those up to the most robust design's ρ):

* ``eps-front`` — :func:`robust_phri.methods.epsilon.epsilon_front` (polished; time T);
* ``warm-slsqp`` — ``scipy.optimize.minimize(method="SLSQP")`` per level,
  warm-started from the previous level's result (the first from the most
  robust design, fully zoomed: :func:`time_start_search`), forward
  differences on the evaluator (each point and its n neighbours in one
  batch), constraint ρ(θ) ≥ ε (−1 when unstable); its note gives the time
  with the search for that start design (timed on a fresh evaluator), as
  the front's T includes its own;
* ``ms-slsqp`` — the warm SLSQP plus SLSQP from uniformly random starts,
  cycling over the levels until ``budget`` · T is spent;
* ``nsga2`` — pymoo's NSGA-II on (C, −ρ), stability as a constraint,
  population 100, for ``budget`` · T; per level the cheapest verified
  design with ρ ≥ ε of everything it evaluated;
* ``grid`` — a uniform grid over the bounds (log-spaced where positive)
  whose size takes about T.

Printed per structure and method: the time ratio to T, the per-level gap
C_method − C_eps-front (median, worst; positive: the ε-front is cheaper),
levels where the method beats the front by more than 1e-5 · max(1, |C|)
(``n_beat``), levels it failed, and the hypervolume of the points
(ε_k, C_k) at the common levels (moocore; reference: the lowest level, the
largest C × 1.01) — sampled at the levels because a plain hypervolume
rewards denser sets.  Every design counted is verified by the evaluator:
stable and at least as robust as the front's design at that level, or with
ρ ≥ ε (both less 1e-8; :func:`needs`); ``n_beat_tol`` counts the levels
beaten under the verification's plain tolerance ρ ≥ ε − 1e-6, where a
peer's design may buy C with less ρ than the front's.
Not collected by pytest.
"""

from __future__ import annotations

import argparse
import os
import time
import warnings
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from robust_phri import load_problem, parse_problem
from robust_phri.methods.epsilon import epsilon_front

ROOT = Path(__file__).resolve().parents[2]
RHO_TOL = 1e-6
#: A peer's design within this below its level (or the front's design's ρ) still counts (:func:`needs`) [-].
PEER_SLACK = 1e-8


class Functions:
    """C and ρ − ε with batched forward-difference gradients in θ/D (D: the bounds' span)."""

    def __init__(self, ev, span, upper=None, h=1e-7):
        self.ev, self.span, self.h = ev, span, h
        self.upper = np.full(span.size, np.inf) if upper is None else upper  # scaled upper bounds
        self.cache, self.epsilon = {}, 0.0

    def at(self, x):
        key = (x.tobytes(), self.epsilon)
        if key not in self.cache:
            if len(self.cache) >= 10000:  # bounded memory; cleared before the insert, which the caller reads
                self.cache.clear()
            n = x.size
            # backward differences at an upper bound (a structure may refuse values beyond it, e.g. alpha > 1)
            step = np.where(x + self.h <= self.upper, self.h, -self.h)
            pts = (np.vstack([x, x + np.diag(step)])) * self.span
            r = self.ev.evaluate(pts)
            rho = np.where(r["stable"], np.nan_to_num(r["vector_margin"], nan=-1.0), -1.0) - self.epsilon
            c = np.nan_to_num(np.asarray(r["transparency_cost"], float), nan=1e6)
            self.cache[key] = (c[0], (c[1:] - c[0]) / step, rho[0], (rho[1:] - rho[0]) / step)
        return self.cache[key]


def slsqp(fn, x0, eps, bounds_x, maxiter=100):
    """One SLSQP run at level ``eps`` from ``x0`` (scaled); the end point (scaled)."""
    fn.epsilon = eps
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        out = minimize(lambda x: fn.at(x)[0], x0, jac=lambda x: fn.at(x)[1], method="SLSQP", bounds=bounds_x,
                       constraints=[{"type": "ineq", "fun": lambda x: fn.at(x)[2], "jac": lambda x: fn.at(x)[3]}],
                       options={"maxiter": maxiter, "ftol": 1e-10})
    return np.clip(out.x, bounds_x[:, 0], bounds_x[:, 1])


def best_of(r, need):
    """Per rule and level the cheapest stable design's C with ρ ≥ need (NaN: none), shape (2, n_levels).

    ``r``: evaluator results of the designs; ``need``: shape (2, n_levels),
    row 0 the comparison's rule, row 1 the verification tolerance's (see
    :func:`needs`).
    """
    ok = np.asarray(r["stable"], bool)
    rho = np.where(ok, np.nan_to_num(np.asarray(r["vector_margin"], float), nan=-np.inf), -np.inf)
    c = np.where(ok, np.asarray(r["transparency_cost"], float), np.inf)
    out = np.array([[c[rho >= e].min(initial=np.inf) for e in row] for row in need])
    return np.where(np.isfinite(out), out, np.nan)


def best_per_level(ev, theta, need):
    """:func:`best_of` designs ``theta``."""
    return best_of(ev.evaluate(np.atleast_2d(theta)), need)


def needs(levels, rho_front):
    """ρ a peer's design needs at each level: (at least as robust as the front's design, up to ε; ε − RHO_TOL).

    The front's verification accepts ρ ≥ ε − RHO_TOL, and its designs use
    some of that (foac-0.4 at ε = 0.31: ρ = ε − 1.6e-7); a peer's design
    that uses more of it buys C at dC/dρ (there ≈ 44: ρ = ε − 4.9e-7 was
    1.45e-5 cheaper), a different trade-off, not a better design.  So a
    design beats the front only when it is also at least as robust as the
    front's design, or has ρ ≥ ε (less PEER_SLACK, SLSQP's constraint
    round-off); row 1 is the plain rule, printed as ``n_beat_tol``.
    """
    rho_front = np.where(np.isfinite(rho_front), rho_front, levels - RHO_TOL)
    return np.vstack([np.minimum(levels, rho_front) - PEER_SLACK, levels - RHO_TOL])


def run_eps(problem, sid, levels):
    # two levels first, untimed: numba's compilation (a fresh install has no cache) and the
    # evaluator's lazily built grids stay out of T, as every other benchmark here keeps them out
    epsilon_front(problem, sid, levels=levels[:2])
    t = time.perf_counter()
    fr = epsilon_front(problem, sid, levels=levels).to_frame()
    dt = time.perf_counter() - t
    ok = fr["status"].isin(["optimal", "refined", "max_iterations", "path_best"])
    c = np.where(ok, fr["transparency_cost"], np.nan)
    return dt, fr["epsilon"].to_numpy(float), c.astype(float), fr


def run_warm_slsqp(problem, sid, levels, need, theta_start):
    spec = problem.structure(sid)
    ev, bounds = problem.evaluator(sid), spec.bounds()
    span = np.maximum(np.abs(bounds[:, 1]), 1e-12)
    bx = bounds / span[:, None]
    fn = Functions(ev, span, bx[:, 1])
    t = time.perf_counter()
    x, designs = theta_start / span, []
    for e in levels:
        xe = slsqp(fn, x, e, bx)
        designs.append(xe * span)
        r = ev.evaluate((xe * span)[None, :])
        if r["stable"][0] and r["vector_margin"][0] >= e - RHO_TOL:
            x = xe
    dt = time.perf_counter() - t
    c = np.array([best_per_level(ev, d, need[:, [k]])[:, 0] for k, d in enumerate(designs)]).T
    return dt, c


def time_start_search(problem, sid):
    """(time [s], design): the most robust design warm SLSQP starts from, fully zoomed (fresh evaluator).

    The ε-front's own start search (which its T includes) may stop zooming
    once a design meets the highest level; warm SLSQP gets the fully zoomed
    design, independent of the front's path (its time swings with a start
    8e-8 away).
    """
    from robust_phri.methods.epsilon.front import _start_points, most_robust_design
    from robust_phri.methods.epsilon.threads import outer_thread_count

    bounds = problem.structure(sid).bounds()
    t = time.perf_counter()
    with outer_thread_count():
        theta, _, _ = most_robust_design(problem.evaluator(sid), bounds, n=_start_points(bounds.shape[0]))
    return time.perf_counter() - t, theta


def run_ms_slsqp(problem, sid, levels, need, c_warm, budget_s, seed=0):
    spec = problem.structure(sid)
    ev, bounds = problem.evaluator(sid), spec.bounds()
    span = np.maximum(np.abs(bounds[:, 1]), 1e-12)
    bx = bounds / span[:, None]
    fn = Functions(ev, span, bx[:, 1])
    rng = np.random.default_rng(seed)
    best = c_warm.copy()
    t, k = time.perf_counter(), 0
    while time.perf_counter() - t < budget_s:
        i = k % len(levels)
        x0 = rng.uniform(bx[:, 0], bx[:, 1])
        c = best_per_level(ev, slsqp(fn, x0, levels[i], bx) * span, need[:, [i]])[:, 0]
        better = np.isfinite(c) & ~(c >= best[:, i])
        best[better, i] = c[better]
        k += 1
    return time.perf_counter() - t, best, k


def run_nsga2(problem, sid, need, budget_s, seed=0):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem as PymooProblem
    from pymoo.optimize import minimize as pymoo_minimize
    from pymoo.termination.max_time import TimeBasedTermination

    spec = problem.structure(sid)
    ev, bounds = problem.evaluator(sid), spec.bounds()
    seen = []

    class Design(PymooProblem):
        def __init__(self):
            super().__init__(n_var=bounds.shape[0], n_obj=2, n_ieq_constr=1, xl=bounds[:, 0], xu=bounds[:, 1])

        def _evaluate(self, x, out, *args, **kwargs):
            r = ev.evaluate(x)
            # the results, not the designs: evaluating every design seen once more at the end cost more than
            # the run itself for free-α designs (a batch over 1024 designs of distinct α takes the general path)
            seen.append({k: np.asarray(r[k]).copy() for k in ("stable", "vector_margin", "transparency_cost")})
            stable = r["stable"]
            out["F"] = np.column_stack([np.where(stable, r["transparency_cost"], 1e3),
                                        np.where(stable, -np.nan_to_num(r["vector_margin"], nan=0.0), 0.0)])
            out["G"] = np.where(stable, -1.0, 1.0)[:, None]

    t = time.perf_counter()
    # seconds as a float: the "HH:MM:SS" form rounds a short budget up to a whole second (4.5 T for a 0.23 s front)
    pymoo_minimize(Design(), NSGA2(pop_size=100), TimeBasedTermination(max_time=budget_s), seed=seed, verbose=False)
    dt = time.perf_counter() - t
    return dt, best_of({k: np.concatenate([v[k] for v in seen]) for k in seen[0]}, need)


def run_grid(problem, sid, need, budget_s):
    spec = problem.structure(sid)
    ev, bounds = problem.evaluator(sid), spec.bounds()
    n_p, n = bounds.shape[0], 8
    t = time.perf_counter()
    while True:  # grow the grid until one pass takes about the budget
        axes = [np.geomspace(lo, up, n) if lo > 0 else np.linspace(lo, up, n) for lo, up in bounds]
        theta = np.column_stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")])
        t0 = time.perf_counter()
        c = best_per_level(ev, theta, need)
        used = time.perf_counter() - t0
        if time.perf_counter() - t + used * 2 ** n_p > budget_s:
            return time.perf_counter() - t, c, theta.shape[0]
        n *= 2


def hypervolume(levels, c, ref):
    """Hypervolume of the points (−ε_k, C_k) (both minimised) w.r.t. ``ref``; failed levels left out."""
    import moocore

    ok = np.isfinite(c)
    if not ok.any():
        return 0.0
    return float(moocore.hypervolume(np.column_stack([-levels[ok], c[ok]]), ref=ref))


def compare(problem, sid, n_levels, budget):
    """Print the table of one structure; return its figures (see below) for a caller such as bench_issue16.

    Returns a dict: ``T`` (the ε-front's time [s]), ``t_start`` (the start
    search's time [s]), ``levels``, ``frame`` (the ε-front's frame) and
    ``rows``: per method a dict of ``time_ratio``, ``gap_median``,
    ``gap_worst``, ``n_beat``, ``n_beat_tol``, ``failed``, ``hv``, ``c``
    (C per level under the comparison's rule) and ``note``.
    """
    levels = np.linspace(0.90, 0.30, n_levels)
    t_eps, lev, c_eps, fr = run_eps(problem, sid, levels)
    reach = np.isfinite(c_eps) | (fr["status"].to_numpy() != "unreachable")
    lev, c_eps = lev[reach], c_eps[reach]
    need = needs(lev, np.where(np.isfinite(c_eps), fr.loc[reach, "vector_margin"].to_numpy(float), np.nan))
    rows = {"eps-front": (t_eps, np.vstack([c_eps, c_eps]), "")}
    t_start, theta0 = time_start_search(problem, sid)
    t, c = run_warm_slsqp(problem, sid, lev, need, theta0)
    rows["warm-slsqp"] = (t, c, f"with the search for its start design ({t_start:.2f} s): {(t + t_start) / t_eps:.2f} T")
    # the warm run counts towards the budget: every peer gets budget · T in all
    t2, c2, n_runs = run_ms_slsqp(problem, sid, lev, need, c, max(0.0, budget * t_eps - t))
    rows["ms-slsqp"] = (t + t2, c2, f"{n_runs} random starts")
    rows["nsga2"] = (*run_nsga2(problem, sid, need, budget * t_eps), "")
    t, c, n = run_grid(problem, sid, need, t_eps)
    rows["grid"] = (t, c, f"{n} designs")
    c_all = np.concatenate([v[1][0][np.isfinite(v[1][0])] for v in rows.values()])
    ref = np.array([-lev.min(), 1.01 * c_all.max()])
    print(f"\n{sid}: {len(lev)} levels {lev.max():.3f}..{lev.min():.3f}, T(eps-front) = {t_eps:.2f} s, "
          f"budget {budget}x, load {os.getloadavg()[0]:.1f}")
    print(f"  {'method':<11} {'time/T':>7} {'gap_median':>11} {'gap_worst':>10} {'n_beat':>6} {'n_beat_tol':>10} "
          f"{'failed':>6} {'HV':>10}  note")
    tol = 1e-5 * np.maximum(1.0, np.abs(c_eps))
    summary = {"T": t_eps, "t_start": t_start, "levels": lev, "frame": fr, "rows": {}}
    for name, (t, c, note) in rows.items():
        gap, gap_tol = c[0] - c_eps, c[1] - c_eps
        both = np.isfinite(gap)
        beat = int(np.sum(gap[both] < -tol[both]))
        beat_tol = int(np.sum(gap_tol[np.isfinite(gap_tol)] < -tol[np.isfinite(gap_tol)]))
        med = float(np.median(gap[both])) if both.any() else np.nan
        worst = float(np.max(gap[both])) if both.any() else np.nan
        hv = hypervolume(lev, c[0], ref)
        failed = int(np.sum(~np.isfinite(c[0])))
        summary["rows"][name] = {"time_ratio": t / t_eps, "gap_median": med, "gap_worst": worst, "n_beat": beat,
                                 "n_beat_tol": beat_tol, "failed": failed, "hv": hv, "c": c[0], "note": note}
        print(f"  {name:<11} {t / t_eps:>7.2f} {med:>+11.2e} {worst:>+10.2e} {beat:>6} {beat_tol:>10} "
              f"{failed:>6} {hv:>10.5f}  {note}")
        for label, g in (("beats the front", gap), ("beats the front within the tolerance only", gap_tol)):
            k = np.flatnonzero(np.isfinite(g) & (g < -tol))
            if name != "eps-front" and k.size and (label == "beats the front" or beat_tol > beat):
                print(f"      {label} at eps = " + ", ".join(f"{lev[j]:.3f} ({g[j]:+.1e})" for j in k))
    return summary


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problem", default=str(ROOT / "problems" / "aydin2020.toml"))
    ap.add_argument("--structures", default="foac-0.4,foac-free-alpha")
    ap.add_argument("--levels", type=int, default=61)
    ap.add_argument("--budget", type=float, default=100.0, help="peer budget as a multiple of the eps-front's time")
    ap.add_argument("--add", default="", help="built-in structure types to add to the problem with their default "
                    "ranges (comma-separated, e.g. msd: 3 parameters), named by their type")
    a = ap.parse_args(argv)
    problem = load_problem(a.problem)
    if a.add:
        import tomllib

        with open(a.problem, "rb") as fh:
            data = tomllib.load(fh)
        data["structures"].update({t: {"type": t} for t in a.add.split(",")})
        problem = parse_problem(data, source=a.problem)
    for sid in a.structures.split(","):
        compare(problem, sid, a.levels, a.budget)


if __name__ == "__main__":
    main()
