"""A controller.json read back: the discrete filter, its hold and delay, the design it came from, checked.

The file is :meth:`~.implement.ImplementationResult.to_dict` as written by
``robust-phri implement --out``.  The filter is rebuilt from its
second-order sections where the file has them (their zeros and poles: better
conditioned than the polynomials of an Oustaloup filter) unless a section
holds a pure delay (b0 = 0, e.g. the zero-order-hold equivalent), else from b/a.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..problem import ProblemError
from .controller import HOLDS
from .filters import DiscreteFilter

__all__ = ["StoredController", "controller_from_dict"]


@dataclass(frozen=True)
class StoredController:
    """A controller as the simulation runs it: ``filter``, ``hold``, ``delay_samples``, and its design."""

    structure: str
    params: dict
    filter: DiscreteFilter
    hold: str
    delay_samples: int
    problem_name: str = ""

    @property
    def rate_hz(self) -> float:
        """1/T [Hz]."""
        return 1.0 / self.filter.sample_time


def _fail(field: str, msg: str, value: Any):
    text = repr(value)
    raise ValueError(f"{field}: {msg} (got {text[:60] + '...' if len(text) > 60 else text})")


def _numbers(v: Any, field: str, ndim: int = 1) -> np.ndarray:
    try:
        arr = np.array(v, dtype=float)
    except (TypeError, ValueError):
        _fail(field, "must be a list of numbers", v)
    if arr.ndim != ndim or arr.size == 0 or not np.all(np.isfinite(arr)):
        _fail(field, f"must be a non-empty {'list' if ndim == 1 else 'table'} of finite numbers", v)
    return arr


def controller_from_dict(d: Any, problem) -> StoredController:
    """The controller of a controller.json object, for ``problem``.

    Raises
    ------
    ValueError
        One line naming the field and the value: not an object, a missing
        or malformed field, another problem, a structure or parameters the
        problem does not have, a rate that disagrees with the filter's.
    """
    if not isinstance(d, Mapping):
        _fail("controller", "must be a JSON object (robust-phri implement's controller.json)", type(d).__name__)
    for key in ("problem", "structure", "params", "rate_hz", "hold", "delay_samples", "filter"):
        if key not in d:
            _fail(key, "missing in controller.json", sorted(d)[:8])
    if d["problem"] != problem.name:
        _fail("problem", f"controller.json was made for another problem, not {problem.name!r}", d["problem"])
    sid = d["structure"]
    # a built-in structure by name is accepted as implement accepts it; never a module:Class (would import code)
    spec = None
    if isinstance(sid, str) and ":" not in sid:
        try:
            spec = problem.structure(sid)
        except ProblemError:
            pass
    if spec is None:
        _fail("structure", f"not a structure of problem {problem.name!r}", sid)
    names = spec.param_names
    params = d["params"]
    if not isinstance(params, Mapping) or set(params) != set(names):
        _fail("params", f"structure {d['structure']!r} takes {', '.join(names)}", params)
    if not all(isinstance(params[p], (int, float)) and not isinstance(params[p], bool)
               and math.isfinite(params[p]) for p in names):
        _fail("params", "must be finite numbers", params)
    if d["hold"] not in HOLDS:
        _fail("hold", f"must be one of {', '.join(HOLDS)}", d["hold"])
    if isinstance(d["delay_samples"], bool) or not isinstance(d["delay_samples"], int) or d["delay_samples"] < 0:
        _fail("delay_samples", "must be an integer >= 0", d["delay_samples"])
    return StoredController(d["structure"], {p: float(params[p]) for p in names}, _filter(d["filter"], d["rate_hz"]),
                            d["hold"], d["delay_samples"], d["problem"])


def _filter(f: Any, rate_hz: Any) -> DiscreteFilter:
    if not isinstance(f, Mapping):
        _fail("filter", "must be an object", type(f).__name__)
    for key in ("method", "order", "sample_time_s", "num", "den"):
        if key not in f:
            _fail(f"filter.{key}", "missing in controller.json", sorted(f)[:8])
    T = f["sample_time_s"]
    if isinstance(T, bool) or not isinstance(T, (int, float)) or not (math.isfinite(T) and T > 0):
        _fail("filter.sample_time_s", "must be a finite number > 0", T)
    if (isinstance(rate_hz, bool) or not isinstance(rate_hz, (int, float))
            or not math.isclose(rate_hz * T, 1.0, rel_tol=1e-9)):
        _fail("rate_hz", f"must be 1/filter.sample_time_s = {1 / T:g}", rate_hz)
    num, den = _numbers(f["num"], "filter.num"), _numbers(f["den"], "filter.den")
    if num.size != den.size or den[0] == 0:
        _fail("filter.den", "must have the length of filter.num and den[0] != 0", f["den"])
    zpk = None
    if "sos" in f:
        from scipy import signal

        sos = _numbers(f["sos"], "filter.sos", ndim=2)
        if sos.shape[1] != 6 or np.any(sos[:, 3] == 0):
            _fail("filter.sos", "must be rows (b0, b1, b2, 1, a1, a2)", f["sos"])
        # a section with b0 = 0 holds a pure delay, which (zeros, poles, gain) in z cannot: b/a then
        if np.all(sos[:, 0] != 0):
            z, p, k = signal.sos2zpk(sos)
            zpk = (tuple(z), tuple(p), float(k))
    order = f["order"]
    if isinstance(order, bool) or not isinstance(order, int) or order < 0:
        _fail("filter.order", "must be an integer >= 0", order)
    return DiscreteFilter.from_polynomials(str(f["method"]), order, float(T), num, den, zpk)
