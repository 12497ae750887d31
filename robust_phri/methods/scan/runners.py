"""Running independent chunks of work: serially, in local processes, or on Dask.

A chunk is a task that needs only a picklable value (for a scan, the
:class:`~robust_phri.methods.problem.Problem` value: every data file was
read once, by the client, so a worker never resolves a path against its own
working directory), plain arguments and its row range.  Results are
gathered in chunk order, so every way of running gives the same result, bit
for bit (see :func:`robust_phri.methods.metrics.transparency_cost` on the
fixed summation order).

The runners know no domain type and do no file I/O: where finished chunks
are kept, and found again on a resume, is the business of a
:class:`ChunkStore` (e.g. the chunk files of
:class:`robust_phri.applications.checkpoint.ChunkFiles`).
"""

from __future__ import annotations

import multiprocessing
import os
import re
import signal
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Protocol, Sequence

import numpy as np

from .fingerprint import digest_parts

__all__ = [
    "chunk_ranges", "run_chunks", "ChunkStore", "ScanInterrupted", "SchedulerError", "caused_by_interrupt",
    "check_scheduler_address", "available_cores", "SCHEDULER_TIMEOUT_S",
]

#: Seconds to wait for a Dask scheduler to answer (a reachable one answers within a second or two).
SCHEDULER_TIMEOUT_S = 5.0


class ChunkStore(Protocol):
    """Where finished chunks are kept and found again (``run_chunks(store=...)``; without one, in memory only)."""

    def open(self, identity: dict[str, str], ranges: Sequence[tuple[int, int]]) -> list[dict | None]:
        """Begin a run of the chunks ``ranges`` of the work ``identity``.

        Returns the results already kept, in chunk order (None: to be computed).
        """

    def save(self, k: int, result: dict[str, np.ndarray]) -> None:
        """Keep the finished chunk ``k``."""

    def close(self) -> None:
        """End the run (also after a failure or Ctrl-C: the kept chunks stay)."""


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached (or dask.distributed is missing)."""


class ScanInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run; ``done`` of ``total`` chunks are finished (and ``kept`` by the chunk store)."""

    def __init__(self, done: int, total: int, kept: bool) -> None:
        self.done, self.total, self.kept = done, total, kept
        super().__init__(f"interrupted after {done} of {total} chunks"
                         + ("; rerun with --resume" if kept else ""))


def chunk_ranges(n: int, chunk_size: int) -> list[tuple[int, int]]:
    """Row ranges [start, stop) of ``n`` rows in chunks of ``chunk_size``."""
    if isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    chunk_size = int(chunk_size)
    return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # pragma: no cover - not on Linux
        return max(os.cpu_count() or 1, 1)


_ADDRESS = re.compile(
    r"(?:(?P<scheme>tcp|tls|ws|wss|ucx|inproc)://)?"
    r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.\-]*[A-Za-z0-9])?)"
    r"(?::(?P<port>[0-9]{1,5}))?(?P<path>/[A-Za-z0-9/\-]*)?")


def check_scheduler_address(address: str) -> str:
    """``address`` if it has the form of a Dask scheduler address (``tcp://host:8786``), else ValueError.

    Checked before connecting, so that a typo is a usage error, not a 20 s wait.
    """
    m = _ADDRESS.fullmatch(address.strip()) if isinstance(address, str) else None
    if m is None or (m["path"] and m["scheme"] != "inproc"):
        raise ValueError(f"--scheduler: not a scheduler address (expected tcp://HOST:PORT): {address!r}")
    if m["port"] is not None and not 1 <= int(m["port"]) <= 65535:
        raise ValueError(f"--scheduler: port must be 1..65535, got {m['port']} in {address!r}")
    return address.strip()


# ------------------------------------------------------------ fingerprint

def _init_worker() -> None:
    # Ctrl-C is the parent's to handle (it stops the pool): no traceback from every worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # each process gets one core: numba's own threads would oversubscribe (the
    # results do not depend on it: every kernel reduces per design, sequentially)
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba is a dependency, this is belt and braces
        pass


def run_chunks(
    task: Callable[..., dict[str, np.ndarray]],
    data: Any,
    ranges: Sequence[tuple[int, int]],
    *,
    args: tuple = (),
    identity: dict[str, str] | None = None,
    store: ChunkStore | None = None,
    workers: int = 1,
    scheduler: str | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Evaluate every chunk and return the results in chunk order.

    Parameters
    ----------
    task : callable
        ``task(data, *args, start, stop, key)`` -> dict of arrays: the work
        of one chunk, a picklable module-level function (e.g.
        :func:`robust_phri.methods.scan.grid.evaluate_chunk`).
    data : object
        The chunks' common input, shipped as a value to the workers (once per
        Dask worker).
    ranges : list of (start, stop)
    args : tuple
        Further plain arguments of every task.
    identity : dict of str, optional
        Digests of everything that determines a chunk's result: what a
        ``store`` checks its kept chunks against; its digest is the ``key``
        every task receives (a cache key of ``data`` and ``args``).
    store : ChunkStore, optional
        Where finished chunks are kept and found again; None: in memory only.
    workers : int
        Local processes (1: in this process).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); needs the
        ``robust_phri[dask]`` extra.
    progress : callable, optional
        ``progress(done_rows, total_rows)``.

    Raises
    ------
    ScanInterrupted
        On Ctrl-C (a KeyboardInterrupt); finished chunks stay in the store.
    SchedulerError
    """
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    identity = dict(identity or {})
    key = digest_parts(identity)
    if store is None:
        results: list = [None] * len(ranges)
        _run(task, data, args, ranges, results, key, workers, scheduler, None, progress)
        return results
    results = store.open(identity, ranges)
    try:
        _run(task, data, args, ranges, results, key, workers, scheduler, store, progress)
    finally:
        store.close()
    return results


def _run(task, data, args, ranges, results, key, workers, scheduler, store, progress) -> None:
    total = ranges[-1][1] if ranges else 0
    done = sum(b - a for (a, b), r in zip(ranges, results) if r is not None)
    if progress:
        progress(done, total)
    todo = [k for k, r in enumerate(results) if r is None]

    def finish(k: int, r: dict) -> None:
        nonlocal done
        if store is not None:
            store.save(k, r)
        results[k] = r
        done += ranges[k][1] - ranges[k][0]
        if progress:
            progress(done, total)

    try:
        if scheduler:
            _run_dask(task, data, args, ranges, todo, scheduler, key, finish)
        elif workers > 1 and len(todo) > 1:
            _run_processes(task, data, args, ranges, todo, workers, key, finish)
        else:
            for k in todo:
                finish(k, task(data, *args, *ranges[k], key))
    except BaseException as exc:
        # a Ctrl-C inside a numba kernel surfaces as a SystemError caused by the KeyboardInterrupt
        if not caused_by_interrupt(exc):
            raise
        raise ScanInterrupted(sum(r is not None for r in results), len(ranges), store is not None) from None


def caused_by_interrupt(exc: BaseException | None) -> bool:
    """``exc`` is a KeyboardInterrupt or was raised while handling / because of one."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _run_processes(task, data, args, ranges, todo, workers, key, finish) -> None:
    # spawn, not fork: forking a process whose numba kernels started OpenMP threads aborts
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)), initializer=_init_worker, mp_context=ctx)
    try:
        futures = {k: pool.submit(task, data, *args, *ranges[k], key) for k in todo}
        for k in todo:  # in order: results are kept and reported chunk by chunk
            finish(k, futures[k].result())
    except BaseException:
        # do not wait for the running chunks (minutes on a large grid): stop the workers
        procs = list((getattr(pool, "_processes", None) or {}).values())  # before shutdown, which forgets them
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(5)
        raise
    pool.shutdown(wait=True)


def _run_dask(task, data, args, ranges, todo, scheduler: str, key, finish) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the optional extra
        raise SchedulerError("--scheduler needs dask.distributed: pip install 'robust_phri[dask]'") from None
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within {SCHEDULER_TIMEOUT_S:g} s: "
                             f"{msg}") from None
    with client:
        todo = list(todo)
        # the data value once per worker, not once per task
        pf = client.scatter(data, broadcast=True, hash=False)
        futs = [client.submit(task, pf, *args, *ranges[k], key, pure=False) for k in todo]
        index = {f.key: k for f, k in zip(futs, todo)}
        for fut in as_completed(futs):
            finish(index[fut.key], fut.result())
