"""The public entry point: :func:`implement` a design at the robot's rate, verified in the loop."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ...model.structures.base import Structure
from ..problem.implementation import ImplementationSettings, check_settings
from .auto import choose
from .controller import ImplementedController
from .filters import DiscreteFilter
from .realise import realise
from .verify import Verification, verify

__all__ = ["ImplementationResult", "band_rad_s", "implement", "implementation_settings"]


@dataclass(frozen=True)
class ImplementationResult:
    """A discrete controller, its settings and its verification.

    Attributes
    ----------
    structure : str
        Structure id of the design.
    params : dict
        The design's parameters.
    settings : ImplementationSettings
        Rate, hold, delay, tolerances, band (``method``: the one asked for).
    filter : DiscreteFilter
        The chosen realisation.
    verification : Verification
        Ideal vs implemented ρ, C, stability.
    within : bool
        Stable and within the tolerances.
    tried : tuple
        ``auto``: (method, order, states, Δρ, ΔC, stable) of every candidate.
    problem_name : str
    design : Structure
        The design's structure (for the ideal frequency response).
    """

    structure: str
    params: dict
    settings: ImplementationSettings
    filter: DiscreteFilter
    verification: Verification
    within: bool
    tried: tuple = field(default=())
    problem_name: str = ""
    design: Structure | None = field(default=None, repr=False, compare=False)

    @property
    def hold(self) -> str:
        """The settings' hold (what :func:`robust_phri.methods.simulation.simulate` reads)."""
        return self.settings.hold

    @property
    def delay_samples(self) -> int:
        """The settings' computation delay [periods]."""
        return self.settings.delay_samples

    def frequency_response(self, f_hz) -> dict:
        """Ideal Y(jω) and implemented Y_eq(jω) [m/(N s)] (hold and delay included) at ``f_hz`` [Hz]."""
        s = 2j * np.pi * np.asarray(f_hz, dtype=float)
        theta = np.array([[self.params[p] for p in self.design.param_names]])
        ideal = 1.0 / self.design.impedance(s, theta)[0]
        impl = ImplementedController(self.filter, self.settings.delay_samples, self.settings.hold).admittance(s)
        return {"f_hz": np.asarray(f_hz, dtype=float), "ideal": ideal, "implemented": impl}

    def to_dict(self) -> dict:
        """controller.json: method, order, rate, filter (b/a, SOS, state space), design, verification."""
        s = self.settings
        return {
            "problem": self.problem_name, "structure": self.structure, "params": dict(self.params),
            "rate_hz": s.rate_hz, "hold": s.hold, "delay_samples": s.delay_samples,
            "method": self.filter.method, "order": self.filter.order, "states": self.filter.n_states,
            "filter": self.filter.to_dict(),
            "verification": self.verification.to_dict(), "within_tolerances": self.within,
            "rho_tolerance": s.rho_tolerance, "cost_tolerance": s.cost_tolerance,
            "tried": [dict(zip(("method", "order", "states", "delta_rho", "delta_cost", "stable"), t))
                      for t in self.tried],
        }


def implementation_settings(problem, rate_hz=None, method=None, order=None, **kw) -> ImplementationSettings:
    """The problem's [implementation] (or the defaults) with the given fields replaced, checked.

    Raises
    ------
    ValueError
        One line naming the field and the value.
    """
    base = problem.implementation or ImplementationSettings()
    changes = {k: v for k, v in (("rate_hz", rate_hz), ("method", method), ("order", order)) if v is not None}
    changes.update(kw)
    s = replace(base, **changes)

    def fail(path, msg, value):
        raise ValueError(f"{path.split('.')[-1]}: {msg} (got {value!r})")

    return check_settings(s, fail)


def band_rad_s(problem, s: ImplementationSettings) -> tuple[float, float]:
    """Band of Oustaloup [rad/s]: the setting, or (f_min of the cost grid / 100, 0.4 × rate)."""
    if s.band_hz is not None:
        lo, hi = s.band_hz
    else:
        lo, hi = problem.transparency.f_min_hz / 100.0, 0.4 * s.rate_hz
    return 2 * math.pi * lo, 2 * math.pi * hi


def implement(problem, structure: str, params, *, rate_hz: float | None = None, method: str | None = None,
              order: int | None = None, **settings) -> ImplementationResult:
    """Discretise a design at the control rate and verify the loop with it.

    Parameters
    ----------
    problem : Problem
        Its ``[implementation]`` table gives the defaults.
    structure : str
        Structure id (needs a time-domain form, Z_c = m_F s^α + b_F (+ k_F/s)).
    params : mapping of str to float
        The design, e.g. ``{"m_F": 3.2, "b_F": 90.0}``.
    rate_hz : float, optional
        Control rate [Hz].
    method : str, optional
        ``auto`` or one of ``zoh``, ``tustin``, ``backward_euler``,
        ``euler``, ``oustaloup``, ``oustaloup_refined``, ``grunwald``, ``cfe``, ``cfe_al_alaoui``.
    order : int, optional
        Order of the method (Oustaloup N, GL memory taps L, CFE n).
    **settings
        Other fields of :class:`ImplementationSettings` (``hold``,
        ``delay_samples``, tolerances, ``band_hz``).

    Raises
    ------
    ValueError
        One line naming the bad field and value.
    """
    s = implementation_settings(problem, rate_hz, method, order, **settings)
    spec = problem.structure(structure)
    missing = [p for p in spec.param_names if p not in params]
    extra = [p for p in params if p not in spec.param_names]
    if missing or extra:
        raise ValueError(f"params: structure {structure!r} takes {', '.join(spec.param_names)} "
                         f"(got {', '.join(map(str, params)) or 'none'})")
    params = {p: float(params[p]) for p in spec.param_names}
    if not spec.structure.has_time_domain_form:
        raise ValueError(f"structure: {structure!r} has no time-domain form (Z_c = m_F s^alpha + b_F + k_F/s)")
    band = band_rad_s(problem, s)
    if s.method == "auto":
        filt, v, within, tried = choose(problem, structure, params, s, band)
        tried = tuple((m, o, n, _f(t.delta_rho), _f(t.delta_cost), t.stable) for m, o, n, _, t in tried)
    else:
        filt = realise(spec.structure, params, s.method, s.sample_time, s.order, band)
        v = verify(problem, structure, params, filt, s.delay_samples, s.hold)
        within, tried = v.within(s.rho_tolerance, s.cost_tolerance), ()
    return ImplementationResult(structure, params, s, filt, v, within, tried, problem.name, spec.structure)


def _f(x):
    x = float(x)
    return x if math.isfinite(x) else None
