"""Thread count of the evaluator's compiled kernels during an ε-front.

The ε-front evaluates one to a few designs at a time; a parallel numba
launch then costs far more than the work (measured 11 ms per one-design
:meth:`DesignEvaluator.evaluate` with 2 OpenMP threads on a loaded 2-core
machine, 0.09 ms with one), so the front and a level run them on the calling
thread (:func:`one_thread`).  Results are identical: every design is an
independent iteration of the kernels' ``prange``.
"""

from __future__ import annotations

import contextlib
import functools
import threading

import numba

__all__ = ["one_thread", "outer_thread_count", "single_threaded"]


class _OuterThreads(threading.local):
    """Per Python thread: numba thread counts in force when :func:`one_thread` was entered (innermost last)."""

    def __init__(self) -> None:
        self.counts: list[int] = []


_outer = _OuterThreads()


@contextlib.contextmanager
def one_thread():
    """Run the evaluator's compiled kernels on the calling thread only (numba's count is per thread; restored on exit)."""
    n = numba.get_num_threads()
    _outer.counts.append(n)
    numba.set_num_threads(1)
    try:
        yield
    finally:
        _outer.counts.pop()
        numba.set_num_threads(n)


@contextlib.contextmanager
def outer_thread_count():
    """Inside :func:`one_thread`: the caller's thread count again, for a batch of designs.

    The start and candidate grids of the front evaluate thousands of designs
    in one call, where the parallel kernels pay off (setup of the foac-0.4
    front 0.062 → 0.040 s on 2 idle cores).
    """
    if not _outer.counts:
        yield
        return
    n = numba.get_num_threads()
    numba.set_num_threads(_outer.counts[-1])
    try:
        yield
    finally:
        numba.set_num_threads(n)


def single_threaded(func):
    """Decorator: ``func`` runs inside :func:`one_thread`."""
    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        with one_thread():
            return func(*args, **kwargs)
    return wrapper
