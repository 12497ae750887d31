"""The grid scan: every design of a structure's parameter grid (the paper's Step 1–3).

``evaluate`` and ``scan`` share one code path
(:meth:`robust_phri.methods.metrics.DesignEvaluator.evaluate`), so a scan row equals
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
frequencies run in a fixed order, see :func:`robust_phri.methods.metrics.transparency_cost`).
"""

from __future__ import annotations

from typing import Callable, Mapping

import numpy as np
import pandas as pd

from ..metrics import names
from ..problem import SCAN_CHUNK_SIZE, Problem, StructureSpec
from .fingerprint import fingerprint_parts
from .runners import ChunkStore, chunk_ranges, run_chunks

__all__ = ["parameter_grid", "scan", "scan_columns", "SCAN_COLUMNS", "evaluate_chunk"]

#: Metric columns of every scan table (besides the ``stable_<scenario>`` ones, see :func:`scan_columns`).
SCAN_COLUMNS = (names.STABLE, names.VECTOR_MARGIN, names.TRANSPARENCY_COST, names.MARGINAL)


def scan_columns(result: Mapping[str, np.ndarray]) -> list[str]:
    """Metric columns of a scan table from an evaluator's result: :data:`SCAN_COLUMNS`, then every
    per-scenario ``stable_<scenario>`` verdict (after them, so the older columns keep their places), and for a
    plant set each model's ``vector_margin@<model>`` and ``stable@<model>``."""
    return [*SCAN_COLUMNS, *(k for k in result if k.startswith(names.STABLE_PREFIX)),
            *(k for k in result if "@" in k)]

ProgressCallback = Callable[[int, int], None]

#: Per-process cache of the (grid, evaluator) of the last (problem, structure) a worker evaluated.
_CACHE: dict = {}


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
    chunk_size: int = SCAN_CHUNK_SIZE,
    progress: ProgressCallback | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    store: ChunkStore | None = None,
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
    store : ChunkStore, optional
        Where finished chunks are kept and, on a resume, found again (e.g.
        :class:`robust_phri.applications.checkpoint.ChunkFiles`); None: in memory.

    Returns
    -------
    DataFrame
        Parameters and the metric columns (:func:`scan_columns`), one row per grid point.

    Raises
    ------
    robust_phri.methods.scan.runners.ScanInterrupted
        On Ctrl-C (a KeyboardInterrupt); the finished chunks stay in the ``store``.
    Exception
        Whatever the ``store`` raises when it cannot be used (e.g. another
        live process writes into its folder).
    """
    spec = problem.structure(structure)
    theta = parameter_grid(spec)
    ranges = chunk_ranges(theta.shape[0], chunk_size)
    parts = run_chunks(
        evaluate_chunk, problem, ranges, args=(spec.id,),
        identity=fingerprint_parts(problem, spec.id, chunk_size, theta.shape[0]),
        store=store, workers=workers, scheduler=scheduler, progress=progress,
    )
    out = pd.DataFrame(theta, columns=list(spec.param_names))
    if not parts:  # an empty grid: the columns of an evaluation of no design
        parts = [problem.evaluator(spec.id).evaluate(theta[:0])]
    for k in scan_columns(parts[0]):
        out[k] = np.concatenate([p[k] for p in parts])
    for k in out.columns[len(spec.param_names):]:
        if k == names.MARGINAL or k.startswith(names.STABLE):
            out[k] = out[k].astype(bool)
    return out


def evaluate_chunk(problem, structure: str, start: int, stop: int, key: str = "") -> dict[str, np.ndarray]:
    """Metrics of grid rows [start, stop) (a picklable task; the evaluator is cached per process).

    Parameters
    ----------
    problem : Problem
        The problem value (pickled to the worker as it is; nothing is re-read).
    key : str
        Cache key of the (problem, structure) pair, e.g. its fingerprint.
    """
    cache_key = (key or id(problem), structure)
    if cache_key not in _CACHE:
        _CACHE.clear()
        _CACHE[cache_key] = (parameter_grid(problem.structure(structure)), problem.evaluator(structure))
    theta, ev = _CACHE[cache_key]
    # a grid point where Z_c vanishes (m_F = b_F = 0) evaluates to NaN C / unstable: a value, not a warning
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = ev.evaluate(theta[start:stop])
    return {k: r[k] for k in scan_columns(r)}
