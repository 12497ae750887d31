"""Virtual experiment: time-domain simulation of the paper's two-stage spring task.

Aydin et al. (2020), Sec. IV: the subject pushes the robot into a spring
k1 = 610 N/m, joined by a second spring k2 = 400 N/m beyond 45 mm of
compression, follows a cursor moving at 20 mm/s up to 55 mm (ramp phase) and
holds that depth for 5 s (hold phase).  This package simulates that task for
one design with the loop of the paper's Fig. 1::

    F_int = F_h − F_e  →  H(s)  →  Y(s) = 1/Z_c(s)  →  v_ref  →  G(s) e^(−T s)  →  v,   x = ∫ v dt

Parts: :mod:`.operator` (the Grünwald–Letnikov operator of s^α),
:mod:`.discrete` (the exact zero-order-hold discretisation of G and H, the
dead time and the time loop), :mod:`.trial_metrics` (the force, energy and
amplitude metrics of a trial), all with the fixed step ``dt`` of the problem's
``[simulation]`` table; this module holds the task (reference
profile, the design's time-domain form) and :func:`simulate`.

Human model (documented assumption, the paper has none): a trained subject
(the paper's 15 training trials) pushes with an anticipatory force equal to
the spring force at the cursor position, F_ff = F_e(x_ref), plus an arm
impedance (m_h, b_h, k_h) pulled along the cursor,

    F_h = F_ff + k_h (x_ref − x) + b_h (v_c − v) − m_h a,

so the robot sees Z_eq(s) = m_h s + b_h + (k_h + k_e)/s, the equivalent
impedance of the frequency-domain analysis (k_eq = k_h + 610 … k_h + 1010 N/m).
With ``feedforward = false`` F_ff = 0 (the arm spring alone compresses the
springs and the robot stops short of the target).

A plant given as frequency-response data has no G, H or dead time to
discretise: :func:`simulate` refuses it (:func:`no_time_domain_model`).

``simulate(..., implementation=...)`` runs the same trial with the discrete
controller of ``robust-phri implement`` at its true rate instead of the
continuous design (:mod:`.sampled`: hold, delays, the force-driven
:func:`corner_response`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd

from ...model.loop import Plant
from ..problem import Problem, ProblemError
from ..problem.simulation import SimulationDesign, SimulationSettings
from .discrete import discretise, time_loop
from .operator import gl_frequency_response, gl_weights
from .sampled import LoopRun, controller_arrays, corner_response, loop_delay_steps
from .trial_metrics import METRIC_KEYS, METRIC_UNITS, hold_peak_amplitude, trial_metrics


__all__ = [
    "SimulationSettings",
    "SimulationDesign",
    "SimulationResult",
    "METRIC_KEYS",
    "METRIC_UNITS",
    "simulate",
    "no_time_domain_model",
    "gl_weights",
    "gl_frequency_response",
    "admittance_form",
    "reference_profile",
    "hold_peak_amplitude",
    "corner_response",
    "LoopRun",
]


@dataclass
class SimulationResult:
    """Time series and metrics of one simulated trial.

    Attributes
    ----------
    data : DataFrame
        Columns ``t`` [s], ``x`` [m], ``v`` [m/s], ``F_int`` [N], ``F_h`` [N],
        ``F_e`` [N], ``E_int`` [J], plus ``x_ref`` [m] and ``v_ref`` [m/s]
        (the admittance output).  NaN after a divergence.
    metrics : dict
        :data:`METRIC_KEYS` → value in SI units (:data:`METRIC_UNITS`).
    diverged : bool
        The run was stopped because |x| exceeded ``diverge_m`` or became non-finite.
    structure : str
    params : dict
    settings : SimulationSettings
    implementation : dict or None
        With an implemented controller: its ``method``, ``order``,
        ``rate_hz``, ``hold`` and ``delay_samples``.
    """

    data: pd.DataFrame
    metrics: dict
    diverged: bool
    structure: str
    params: dict
    settings: SimulationSettings
    implementation: dict | None = None



# ------------------------------------------------------------ the design
def admittance_form(spec, params: Mapping[str, float]) -> tuple[float, float, float, float]:
    """(α, m_F, b_F, k_F) of Z_c = m_F s^α + b_F + k_F/s of a structure with a time-domain model.

    The structure's :meth:`~robust_phri.model.structures.base.Structure.time_domain_form`.

    Raises
    ------
    ValueError
        For a structure without a time-domain model, or a missing parameter.
    """
    try:
        return spec.structure.time_domain_form(dict(params))
    except KeyError as exc:
        raise ValueError(f"structure {spec.id!r} needs parameter {exc.args[0]!r}") from None


def reference_profile(settings: SimulationSettings, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cursor position x_ref [m] and velocity v_c [m/s] at times ``t`` [s] (ramp, then hold)."""
    t = np.asarray(t, dtype=float)
    speed = settings.speed_mm_s * 1e-3
    target = settings.target_mm * 1e-3
    x_ref = np.minimum(speed * t, target)
    v_c = np.where(t < settings.ramp_s, speed, 0.0)
    return x_ref, v_c


def no_time_domain_model(problem: Problem) -> str | None:
    """Why the problem's plant cannot be simulated, or None when it can.

    The simulation needs G and H as transfer functions (with their dead
    times).  A plant given as frequency-response data (``[plant] frd``, or
    :class:`robust_phri.model.frd.MeasuredPlant` from Python) has none: fitting a
    model to it would be a modelling choice this package does not make.

    Returns
    -------
    str or None
        One line starting with the problem's plant field, e.g. ``"plant.frd:
        plant given as frequency-response data (data.csv): no time-domain
        model"``.
    """
    if isinstance(problem.plant, Plant):
        return None
    raw = problem.raw.get("plant", {}) if problem.raw else {}
    name = raw.get("frd") if isinstance(raw, Mapping) else None
    field_ = "plant.frd" if name else "plant"
    what = name or getattr(problem.plant, "source", "") or type(problem.plant).__name__
    return f"{field_}: plant given as frequency-response data ({what}): no time-domain model"


def simulate(problem: Problem, structure_id: str | None, params: Mapping[str, float] | None,
             settings: SimulationSettings | None = None, *, implementation=None) -> SimulationResult:
    """Simulate the two-stage spring task for one design.

    Parameters
    ----------
    problem : Problem
        Plant G, H and (unless ``settings`` is given) the ``[simulation]`` table.
    structure_id : str
        Structure of the problem (``ioac``, ``foac-0.4``, ...); None: the implementation's.
    params : mapping
        Design parameters, e.g. ``{"m_F": 15.4, "b_F": 49}`` [kg s^(α−1), N s/m];
        None: the implementation's.
    settings : SimulationSettings, optional
        Overrides the problem's ``[simulation]`` table.
    implementation : ImplementationResult or StoredController, optional
        Run this discrete controller at its rate instead of the continuous
        design (:mod:`.sampled`); it must be of the same design.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ProblemError
        When the plant or the structure has no time-domain model (a plant
        given as frequency-response data, :func:`no_time_domain_model`), the
        problem has no ``[simulation]`` table (and no ``settings``), a
        parameter is missing, the implementation is of another design, or
        its period or delays are not whole numbers of steps dt.
    """

    why = no_time_domain_model(problem)
    if why is not None:
        raise ProblemError(f"{problem.path or problem.name}: {why}; simulate needs plant.G and plant.H as transfer functions")
    settings = settings or getattr(problem, "simulation", None)
    if settings is None:
        raise ProblemError(f"{problem.path or problem.name}: simulation: the problem has no [simulation] table")
    if implementation is not None:
        structure_id, params = _implemented_design(problem, implementation, structure_id, params)
    spec = problem.structure(structure_id)
    theta = spec.theta(params)
    pdict = dict(zip(spec.param_names, theta.tolist()))
    try:
        alpha, m_F, b_F, k_F = admittance_form(spec, pdict)
    except (ValueError, KeyError) as exc:
        raise ProblemError(f"simulate: {exc}") from None
    dt = settings.dt
    delay_s = problem.plant.G.delay + problem.plant.H.delay
    delay = int(round(delay_s / dt))
    if abs(delay * dt - delay_s) > 1e-9 * max(delay_s, dt):
        raise ProblemError(f"simulation.dt: the plant delay {delay_s:g} s is not a multiple of it (got {dt!r})")
    n = settings.n_steps()
    t = np.arange(n) * dt
    x_ref, v_c = reference_profile(settings, t)
    f_ff = settings.spring_force(x_ref) if settings.feedforward else np.zeros(n)
    mem = max(1, min(n, int(round(settings.gl_memory_s / dt))))
    w = gl_weights(alpha, mem + 1)
    mats = discretise(problem, dt)
    stride, sec_b, sec_a, impl = 0, np.zeros((1, 2)), np.zeros((1, 2)), None
    if implementation is not None:
        stride, delay = loop_delay_steps(problem, implementation, dt)
        sec_b, sec_a = controller_arrays(implementation.filter)
        f = implementation.filter
        impl = {"method": f.method, "order": f.order, "rate_hz": 1.0 / f.sample_time,
                "hold": implementation.hold, "delay_samples": implementation.delay_samples}
    x, v, a, fint, fh, fe, vr, valid = time_loop(
        *mats, delay, w, m_F * dt ** (-alpha), b_F, k_F * dt, x_ref, v_c, f_ff,
        settings.m_h, settings.b_h, settings.k_h, settings.k1, settings.k2, settings.engage_mm * 1e-3,
        settings.diverge_m, stride, sec_b, sec_a,
    )
    diverged = valid < n
    vr = vr.copy()
    vr[valid:] = np.nan
    p = fint * v
    # E_int(t) = ∫_0^t F_int v dt (trapezoid)
    e_int = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * dt)])
    data = pd.DataFrame({"t": t, "x": x, "v": v, "F_int": fint, "F_h": fh, "F_e": fe, "E_int": e_int,
                         "x_ref": x_ref, "v_ref": vr})
    metrics = trial_metrics(t, x, v, fint, fh, e_int, settings, not diverged)
    return SimulationResult(data, metrics, diverged, spec.id, pdict, settings, impl)


def _implemented_design(problem, implementation, structure_id, params) -> tuple[str, dict]:
    """The implementation's (structure, params), checked against the ones given and the problem."""
    sid, p = implementation.structure, dict(implementation.params)
    made_for = getattr(implementation, "problem_name", "")
    if made_for and made_for != problem.name:
        raise ProblemError(f"simulate: implementation: made for problem {made_for!r}, not {problem.name!r}")
    if structure_id is not None and structure_id != sid:
        raise ProblemError(f"simulate: structure {structure_id!r} is not the implementation's ({sid!r})")
    if params is not None and {k: float(v) for k, v in params.items()} != p:
        raise ProblemError(f"simulate: params {dict(params)!r} are not the implementation's ({p!r})")
    return sid, p
