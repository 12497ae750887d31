"""The [implementation] table of a problem: control rate, hold, computation delay, tolerances, band.

The implementation itself is :mod:`robust_phri.methods.implementation`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Mapping

__all__ = ["ImplementationSettings", "parse_implementation"]

#: Methods the table (and the CLI) accept.
METHODS = ("auto", "zoh", "tustin", "backward_euler", "euler", "oustaloup", "oustaloup_refined", "grunwald", "cfe", "cfe_al_alaoui")


@dataclass(frozen=True)
class ImplementationSettings:
    """How the controller runs on the robot.

    Attributes
    ----------
    rate_hz : float
        Control rate 1/T [Hz].
    hold : str
        ``"zoh"``: v_ref is held constant over each period and the hold is
        added to the loop; ``"in_plant"``: the plant's identified dead time
        already contains the hold (a model identified from the robot's
        sampled commands), so it is not counted twice.
    delay_samples : int
        Computation delay of the controller output, in periods, *beyond*
        the hold and beyond the plant's own dead time (which already holds
        the measured transport and communication delay).
    rho_tolerance, cost_tolerance : float
        |Δρ| and |ΔC| that ``auto`` accepts [-].
    band_hz : (float, float) or None
        Band of the fractional approximations [Hz]; None: (f_min of the
        robustness grid, 0.4 × rate).
    method : str
        Default method (one of :data:`METHODS`).
    order : int or None
        Default order (None: the method's own default).
    source : str
        Where the rate comes from.
    """

    rate_hz: float = 125.0
    hold: str = "zoh"
    delay_samples: int = 0
    rho_tolerance: float = 0.005
    cost_tolerance: float = 0.1
    band_hz: tuple[float, float] | None = None
    method: str = "auto"
    order: int | None = None
    source: str = ""

    @property
    def sample_time(self) -> float:
        """T = 1/rate_hz [s]."""
        return 1.0 / self.rate_hz


def _finite(v: Any, path: str, fail: Callable) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        fail(path, "must be a finite number", v)
    return float(v)


def check_settings(s: ImplementationSettings, fail: Callable) -> ImplementationSettings:
    """Validate ``s``; ``fail(path, message, value)`` raises (one line naming field and value)."""
    if _finite(s.rate_hz, "implementation.rate_hz", fail) <= 0:
        fail("implementation.rate_hz", "must be > 0", s.rate_hz)
    if s.hold not in ("zoh", "in_plant"):
        fail("implementation.hold", "must be 'zoh' or 'in_plant'", s.hold)
    if isinstance(s.delay_samples, bool) or not isinstance(s.delay_samples, int) or s.delay_samples < 0:
        fail("implementation.delay_samples", "must be an integer >= 0", s.delay_samples)
    for k in ("rho_tolerance", "cost_tolerance"):
        if _finite(getattr(s, k), f"implementation.{k}", fail) <= 0:
            fail(f"implementation.{k}", "must be > 0", getattr(s, k))
    if s.band_hz is not None:
        b = s.band_hz
        if (not isinstance(b, (list, tuple)) or len(b) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in b)
                or not 0 < b[0] < b[1]):
            fail("implementation.band_hz", "must be [f_low, f_high] with 0 < f_low < f_high", b)
    if s.method not in METHODS:
        fail("implementation.method", f"unknown method; known: {', '.join(METHODS)}", s.method)
    if s.order is not None and (isinstance(s.order, bool) or not isinstance(s.order, int) or s.order < 1):
        fail("implementation.order", "must be an integer >= 1", s.order)
    return s


def parse_implementation(t: Mapping[str, Any], fail: Callable) -> ImplementationSettings:
    """[implementation] → :class:`ImplementationSettings`; ``fail(path, message, value)`` raises."""
    if not isinstance(t, Mapping):
        fail("implementation", "must be a table", t)
    known = set(ImplementationSettings.__dataclass_fields__)
    for k in t:
        if k not in known:
            fail(f"implementation.{k}", f"unknown key; allowed: {', '.join(sorted(known))}", t[k])
    kw = dict(t)
    if "band_hz" in kw and isinstance(kw["band_hz"], list):
        kw["band_hz"] = tuple(kw["band_hz"])
    if "source" in kw and not isinstance(kw["source"], str):
        fail("implementation.source", "must be a string", kw["source"])
    return check_settings(ImplementationSettings(**kw), fail)
