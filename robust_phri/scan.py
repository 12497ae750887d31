"""Point evaluation and the grid scan (the paper's Step 1–3 over a parameter grid).

``evaluate`` and ``scan`` share one code path
(:meth:`robust_phri.metrics.DesignEvaluator.evaluate`), so a scan row equals
the evaluation of its parameters exactly.

Columns of a scan table (one row per grid point)
-------------------------------------------------
<parameter names>
    Parameter values, in the structure's units.
stable : bool
    Closed-loop stable at every corner of the problem's stability scenarios.
vector_margin : float
    Conservative ρ [-]; NaN where not stable.
transparency_cost : float
    C [-].
marginal : bool
    The stability test could not decide even on its dense grid (the design
    is on or next to the stability boundary); such rows are not stable.
stable_<scenario> : bool
    One column per stability scenario, in the problem's order (e.g.
    ``stable_S1``, ``stable_contact``; after ``marginal``): stable at every
    corner of that scenario (in box mode: over its whole box).  ``stable``
    is their AND.

A scan's output does not depend on how it ran: serially, in ``workers``
local processes or on a Dask cluster, with any BLAS or numba thread count,
resumed or not, its table is the same bit for bit (the reductions over
frequencies run in a fixed order, see :func:`robust_phri.metrics.transparency_cost`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np
import pandas as pd

from .loop import equivalent_impedance
from .metrics import DesignEvaluator, FrequencyGrid
from .problem import Problem, ProblemError, StructureSpec
from .stability import d_decomposition

__all__ = ["Evaluation", "evaluate", "evaluate_table", "parameter_grid", "scan", "scan_columns", "SCAN_COLUMNS"]

#: Metric columns of every scan table (besides the ``stable_<scenario>`` ones, see :func:`scan_columns`).
SCAN_COLUMNS = ("stable", "vector_margin", "transparency_cost", "marginal")


def scan_columns(result: Mapping[str, np.ndarray]) -> list[str]:
    """Metric columns of a scan table from an evaluator's result: :data:`SCAN_COLUMNS`, then every
    per-scenario ``stable_<scenario>`` verdict (after them, so the older columns keep their places)."""
    return [*SCAN_COLUMNS, *(k for k in result if k.startswith("stable_"))]

ProgressCallback = Callable[[int, int], None]


@dataclass(frozen=True)
class Evaluation:
    """Metrics of one design.

    Attributes
    ----------
    structure : str
        Structure id.
    params : dict
        Parameter name → value.
    stable : bool
    vector_margin : float
        Conservative ρ [-], NaN when unstable.
    transparency_cost : float
        C [-].
    cutoff_hz : float
        ω_c of T_disp at the problem's selection stiffness [Hz].
    marginal : bool
    """

    structure: str
    params: dict
    stable: bool
    vector_margin: float
    transparency_cost: float
    cutoff_hz: float
    marginal: bool

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN → None)."""
        def clean(x):
            return None if isinstance(x, float) and not np.isfinite(x) else x

        return {
            "structure": self.structure,
            "params": {k: float(v) for k, v in self.params.items()},
            "stable": bool(self.stable),
            "vector_margin": clean(float(self.vector_margin)),
            "transparency_cost": clean(float(self.transparency_cost)),
            "cutoff_hz": clean(float(self.cutoff_hz)),
            "marginal": bool(self.marginal),
        }


def _theta_from_params(spec: StructureSpec, params: Mapping[str, float]) -> np.ndarray:
    names = spec.param_names
    unknown = set(params) - set(names)
    if unknown:
        k = sorted(unknown)[0]
        raise ProblemError(f"parameter {k!r} is not a parameter of structure {spec.id!r} ({', '.join(names)})")
    missing = [n for n in names if n not in params]
    if missing:
        raise ProblemError(f"structure {spec.id!r} needs parameter {missing[0]!r} ({', '.join(names)})")
    theta = np.array([float(params[n]) for n in names])
    for n, v in zip(names, theta):
        if not np.isfinite(v):
            raise ProblemError(f"parameter {n} must be finite (got {v!r})")
    return theta


def evaluate(problem: Problem, structure: str, params: Mapping[str, float]) -> Evaluation:
    """Stability, ρ, C and ω_c of one design.

    Parameters
    ----------
    problem : Problem
    structure : str
        Structure id of the problem (or a registered name).
    params : mapping
        Parameter name → value, e.g. ``{"m_F": 6.0, "b_F": 74.0}``.

    >>> from robust_phri import load_problem
    >>> e = evaluate(load_problem("problems/aydin2020.toml"), "ioac", {"m_F": 3.2, "b_F": 90})
    >>> round(e.vector_margin, 3), round(e.transparency_cost, 2)
    (0.552, 16.77)
    """
    spec = problem.structure(structure)
    theta = _theta_from_params(spec, params)
    ev = problem.evaluator(structure)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # undefined metrics are NaN, not warnings
        r = ev.evaluate(theta[None, :])
        wc = ev.cutoff_hz(theta[None, :], problem.selection_stiffness)
    return Evaluation(
        structure=spec.id,
        params=dict(zip(spec.param_names, theta.tolist())),
        stable=bool(r["stable"][0]),
        vector_margin=float(r["vector_margin"][0]),
        transparency_cost=float(r["transparency_cost"][0]),
        cutoff_hz=float(wc[0]),
        marginal=bool(r["marginal"][0]),
    )


def evaluate_table(problem: Problem, structure: str, theta, cutoff: bool = False) -> pd.DataFrame:
    """Metrics of many designs as a table (scan columns, plus ``cutoff_hz`` if asked).

    Parameters
    ----------
    theta : array_like, shape (n, n_params)
    cutoff : bool
        Also compute ω_c at the problem's selection stiffness [Hz].
    """
    spec = problem.structure(structure)
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    ev = problem.evaluator(structure)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # undefined metrics are NaN, not warnings
        r = ev.evaluate(theta)
        wc = ev.cutoff_hz(theta, problem.selection_stiffness) if cutoff else None
    out = pd.DataFrame(theta, columns=list(spec.param_names))
    for k in scan_columns(r):
        out[k] = r[k]
    if cutoff:
        out["cutoff_hz"] = wc
    return out


def parameter_grid(spec: StructureSpec) -> np.ndarray:
    """Cartesian grid of a structure's parameters, shape (n_points, n_params).

    The first parameter varies slowest (``indexing="ij"``, C order).
    """
    axes = spec.grid_axes()
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])


def scan(
    problem: Problem,
    structure: str,
    *,
    chunk_size: int = 50_000,
    progress: ProgressCallback | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    chunk_dir=None,
    resume: bool = False,
    notice: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Evaluate the structure's whole parameter grid.

    The grid is evaluated in chunks of ``chunk_size`` rows (memory stays
    flat whatever the grid size); chunks are independent tasks, run here,
    in ``workers`` local processes or on a Dask cluster (each receives the
    problem value, data files already read), and gathered in order, so the
    table is the same whichever way it ran.

    Parameters
    ----------
    problem : Problem
    structure : str
        Structure id.
    chunk_size : int
        Parameter sets per chunk.
    progress : callable, optional
        Called as ``progress(done, total)`` after each chunk.
    workers : int
        Local worker processes (>= 1).
    scheduler : str, optional
        Address of a Dask scheduler (``robust_phri[dask]`` extra).
    chunk_dir : path, optional
        Keep finished chunks there, locked while the scan runs (see
        :mod:`robust_phri.executor`).
    resume : bool
        Reuse the chunks of this same scan already in ``chunk_dir``.
    notice : callable, optional
        Called with one-line notices (a torn chunk recomputed, a stale lock
        taken over); default a :class:`robust_phri.executor.ChunkNotice` warning.

    Returns
    -------
    DataFrame
        Parameters and the metric columns (:func:`scan_columns`), one row per grid point.

    Raises
    ------
    robust_phri.executor.ScanInterrupted
        On Ctrl-C (a KeyboardInterrupt); the finished chunks stay in ``chunk_dir``.
    robust_phri.executor.OutputLocked
        Another live process scans into ``chunk_dir``.
    robust_phri.executor.ResumeError
        ``resume`` and ``chunk_dir`` holds another scan's chunks or an unreadable ``scan.json``.
    """
    from .executor import chunk_ranges, fingerprint_parts, run_chunks

    spec = problem.structure(structure)
    theta = parameter_grid(spec)
    ranges = chunk_ranges(theta.shape[0], chunk_size)
    parts = run_chunks(
        problem, spec.id, ranges,
        workers=workers, scheduler=scheduler, chunk_dir=chunk_dir, resume=resume,
        fingerprint=fingerprint_parts(problem, spec.id, chunk_size, theta.shape[0]),
        progress=progress, notice=notice,
    )
    out = pd.DataFrame(theta, columns=list(spec.param_names))
    if not parts:  # an empty grid: the columns of an evaluation of no design
        parts = [problem.evaluator(spec.id).evaluate(theta[:0])]
    for k in scan_columns(parts[0]):
        out[k] = np.concatenate([p[k] for p in parts])
    for k in out.columns[len(spec.param_names):]:
        if k == "marginal" or k.startswith("stable"):
            out[k] = out[k].astype(bool)
    return out


def stability_boundary(
    problem: Problem,
    structure: str,
    k_eq: float,
    *,
    scenario: str | None = None,
    points_per_decade: int = 400,
    relative_step: float = 1e-3,
) -> pd.DataFrame:
    """Designs on the boundary of the region stable at every (m_eq, b_eq) corner at ``k_eq``.

    D-decomposition (two-parameter affine structures): at each corner the
    loop has a pole at s = jω exactly when Z_c(jω; θ) = −P(jω) Z_eq(jω), two
    real linear equations in θ.  A solution θ(ω) inside the parameter
    bounds is on the stable region's boundary when, perturbed by
    ``relative_step`` in the last parameter, one side is stable at every
    corner and the other is not (checked by the argument principle).

    Parameters
    ----------
    problem : Problem
    structure : str
        Structure id (two parameters, affine Z_c).
    k_eq : float
        Stiffness of the corners [N/m] (paper: 1210 for S2, 1610 for S3).
    scenario : str, optional
        Scenario giving the (m_eq, b_eq) corners; default the robustness scenario.
    points_per_decade : int
        Density of ω along the boundary curve [1/decade].
    relative_step : float
        Relative perturbation used to decide which side is stable.

    Returns
    -------
    DataFrame
        One row per boundary sample: the parameters, ``omega`` [rad/s] of the
        imaginary-axis pole, ``m_eq``, ``b_eq`` of the corner that is marginal,
        and ``vector_margin``, the problem's conservative ρ at the stable side.
    """
    spec = problem.structure(structure)
    if len(spec.parameters) != 2 or not spec.structure.is_affine:
        raise ProblemError(f"stability_boundary needs a two-parameter affine structure; {spec.id!r} is not")
    bounds = problem.scenarios[scenario or problem.robustness.scenario]
    corners = bounds.corners_at_stiffness(k_eq)
    grid = problem.robustness.grid
    omega = FrequencyGrid(grid.f_min_hz, grid.f_max_hz, points_per_decade).omega()
    s = 1j * omega
    basis = spec.structure.affine_basis(s)
    lim = spec.bounds()
    p = problem.plant(s)
    blocks = []
    for m_eq, b_eq, k in corners:  # a few corners; each block is vectorised over ω
        theta = d_decomposition(omega, basis.phi, p * equivalent_impedance(s, m_eq, b_eq, k) + basis.phi0)
        inside = np.all(np.isfinite(theta), axis=1) & np.all((theta >= lim[:, 0]) & (theta <= lim[:, 1]), axis=1)
        n_in = int(inside.sum())
        blocks.append(np.column_stack([omega[inside], np.full(n_in, m_eq), np.full(n_in, b_eq), theta[inside]]))
    cols = ["omega", "m_eq", "b_eq", *spec.param_names]
    cand = pd.DataFrame(np.vstack(blocks), columns=cols)
    if cand.empty:
        return cand.assign(vector_margin=np.array([], dtype=float))
    th = cand[list(spec.param_names)].to_numpy()
    step = np.zeros_like(th)
    step[:, -1] = relative_step * np.maximum(np.abs(th[:, -1]), 1.0)
    ev = problem.evaluator(structure)
    ev_k = DesignEvaluator(spec.structure, problem.plant, problem.robustness_corners(), corners, grid, problem.transparency)
    up, down = ev_k.evaluate(th + step)["stable"], ev_k.evaluate(th - step)["stable"]
    on = up != down
    stable_side = np.where(up[:, None], th + step, th - step)[on]
    out = cand[on].reset_index(drop=True)
    out["vector_margin"] = ev.evaluate(stable_side)["min_return_difference"]
    return out
