"""Running a grid scan as independent chunks: serially, in local processes, or on Dask.

A scan's parameter grid is cut into fixed, ordered chunks.  Each chunk is a
task that needs only the problem (as its parsed dict), the structure id and
the chunk's row range, so it runs anywhere the package is installed.
Results are gathered in chunk order, so every way of running gives the same
table.  With a ``chunk_dir``, every finished chunk is written atomically as
``chunk_NNNNN.parquet``; a later run with ``resume=True`` reads those
instead of recomputing them, so an interrupted scan loses no finished chunk.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
import pandas as pd

from .files import write_json, write_parquet

__all__ = ["chunk_ranges", "run_chunks", "evaluate_chunk", "problem_fingerprint", "clear_chunks"]

_CACHE: dict = {}


def chunk_ranges(n: int, chunk_size: int) -> list[tuple[int, int]]:
    """Row ranges [start, stop) of ``n`` rows in chunks of ``chunk_size``."""
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be >= 1, got {chunk_size!r}")
    return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]


def problem_fingerprint(raw: dict, structure: str, chunk_size: int) -> str:
    """Digest of what determines a chunk's content (resume refuses chunks of another scan)."""
    blob = json.dumps({"problem": raw, "structure": structure, "chunk_size": chunk_size}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def evaluate_chunk(raw: dict, source: str, structure: str, start: int, stop: int) -> dict[str, np.ndarray]:
    """Metrics of grid rows [start, stop) (a picklable task; the evaluator is cached per process)."""
    from .problem import parse_problem
    from .scan import SCAN_COLUMNS, parameter_grid

    key = (source, json.dumps(raw, sort_keys=True, default=str), structure)
    if key not in _CACHE:
        problem = parse_problem(raw, source=source)
        _CACHE.clear()
        _CACHE[key] = (parameter_grid(problem.structure(structure)), problem.evaluator(structure))
    theta, ev = _CACHE[key]
    r = ev.evaluate(theta[start:stop])
    return {k: r[k] for k in SCAN_COLUMNS}


def _init_worker() -> None:
    # each process gets one core: numba's own threads would oversubscribe
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba is a dependency, this is belt and braces
        pass


def run_chunks(
    raw: dict,
    source: str,
    structure: str,
    ranges: Sequence[tuple[int, int]],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    chunk_dir: str | Path | None = None,
    resume: bool = False,
    fingerprint: str = "",
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Evaluate every chunk and return the results in chunk order.

    Parameters
    ----------
    raw, source : the problem as parsed dict and its origin (for messages)
    structure : str
    ranges : list of (start, stop)
    workers : int
        Local processes (1: in this process).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); needs the
        ``robust_phri[dask]`` extra.
    chunk_dir : path, optional
        Where finished chunks are kept.
    resume : bool
        Reuse chunks already in ``chunk_dir`` (written by the same scan).
    """
    total = ranges[-1][1] if ranges else 0
    results: list[dict | None] = [None] * len(ranges)
    cdir = Path(chunk_dir) if chunk_dir is not None else None
    if cdir is not None:
        cdir.mkdir(parents=True, exist_ok=True)
        stamp = cdir / "scan.json"
        meta = {"fingerprint": fingerprint, "chunks": len(ranges), "rows": total}
        if resume and stamp.exists():
            old = json.loads(stamp.read_text())
            if old != meta:
                raise ValueError(f"--resume: {cdir} holds chunks of another scan ({old}), not of this one ({meta})")
            for k, (a, b) in enumerate(ranges):
                p = cdir / f"chunk_{k:05d}.parquet"
                if p.exists():
                    df = pd.read_parquet(p)
                    if len(df) == b - a:
                        results[k] = {c: df[c].to_numpy() for c in df.columns}
        else:
            for p in cdir.glob("chunk_*.parquet"):
                p.unlink()
        write_json(meta, stamp)

    done = sum(b - a for (a, b), r in zip(ranges, results) if r is not None)
    if progress:
        progress(done, total)
    todo = [k for k, r in enumerate(results) if r is None]

    def finish(k: int, r: dict) -> None:
        nonlocal done
        results[k] = r
        if cdir is not None:
            write_parquet(pd.DataFrame(r), cdir / f"chunk_{k:05d}.parquet")
        done += ranges[k][1] - ranges[k][0]
        if progress:
            progress(done, total)

    if scheduler:
        _run_dask(raw, source, structure, ranges, todo, scheduler, finish)
    elif workers > 1 and len(todo) > 1:
        # spawn, not fork: forking a process whose numba kernels started OpenMP threads aborts
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, mp_context=ctx) as pool:
            futures = {k: pool.submit(evaluate_chunk, raw, source, structure, *ranges[k]) for k in todo}
            for k in todo:  # in order: results are written and reported chunk by chunk
                finish(k, futures[k].result())
    else:
        for k in todo:
            finish(k, evaluate_chunk(raw, source, structure, *ranges[k]))
    return results  # type: ignore[return-value]


def _run_dask(raw, source, structure, ranges, todo: Iterable[int], scheduler: str, finish) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - depends on the optional extra
        raise RuntimeError("--scheduler needs dask.distributed: pip install 'robust_phri[dask]'") from exc
    with Client(scheduler) as client:
        todo = list(todo)
        futs = client.map(evaluate_chunk, [raw] * len(todo), [source] * len(todo), [structure] * len(todo),
                          [ranges[k][0] for k in todo], [ranges[k][1] for k in todo], pure=False)
        index = {f.key: k for f, k in zip(futs, todo)}
        for fut in as_completed(futs):
            finish(index[fut.key], fut.result())


def clear_chunks(chunk_dir: str | Path) -> None:
    """Remove a finished scan's chunk files."""
    cdir = Path(chunk_dir)
    for p in cdir.glob("chunk_*.parquet"):
        p.unlink()
    (cdir / "scan.json").unlink(missing_ok=True)
    try:
        os.rmdir(cdir)
    except OSError:
        pass
