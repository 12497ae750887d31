"""Virtual experiment: time-domain simulation of the paper's two-stage spring task.

Aydin et al. (2020), Sec. IV: the subject pushes the robot into a spring
k1 = 610 N/m, joined by a second spring k2 = 400 N/m beyond 45 mm of
compression, follows a cursor moving at 20 mm/s up to 55 mm (ramp phase) and
holds that depth for 5 s (hold phase).  This module simulates that task for
one design with the loop of the paper's Fig. 1::

    F_int = F_h − F_e  →  H(s)  →  Y(s) = 1/Z_c(s)  →  v_ref  →  G(s) e^(−T s)  →  v,   x = ∫ v dt

Numerical method (all with the fixed step ``dt`` of the problem's
``[simulation]`` table):

* G (augmented with the integrator x = ∫v) and H are discretised exactly for
  a zero-order-hold input (matrix exponential).
* The dead times of G and H are one delay buffer of T/dt samples in front of
  G (the loop is linear between the force measurement and the robot, so
  delays in series add up); the problem validation requires T/dt to be an
  integer, which makes the delay exact.
* The admittance Z_c(D) v_ref = H F_int, with Z_c = m_F s^α + b_F (+ k_F/s),
  uses the Grünwald–Letnikov (GL) derivative
  D^α y(t_n) ≈ dt^(−α) Σ_{j=0}^{L} w_j y(t_{n−j}),  w_0 = 1,
  w_j = w_{j−1} (1 − (α+1)/j), with a memory of L = gl_memory_s/dt samples
  (the whole trial by default: no short-memory truncation).  Its frequency
  response is dt^(−α) Σ_j w_j e^(−jωj dt), i.e. ((1 − e^(−jω dt))/dt)^α for
  full memory: (jω)^α with a phase lag α ω dt/2 and a magnitude factor
  sinc(ω dt/2)^α (:func:`gl_frequency_response`).  For α = 1 it is the
  backward-Euler derivative.  Each step solves the GL relation for the newest
  v_ref (implicit in v_ref, explicit in the loop, as the force at t_n is known
  from the states at t_n).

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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
import pandas as pd
from numba import njit
from scipy import signal

from ..model.loop import DelayedTransferFunction, Plant
from .problem import Problem, ProblemError
from .problem.simulation import SimulationDesign, SimulationSettings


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
]

#: Metric name → unit, in the order of :attr:`SimulationResult.metrics`.
METRIC_UNITS = {
    "F_int_ramp_mean": "N",   # (1/t_ramp) ∫_ramp |F_int| dt
    "F_h_ramp_mean": "N",     # (1/t_ramp) ∫_ramp |F_h| dt
    "E_int_total": "J",       # ∫_trial F_int v dt
    "W_h": "J",               # ∫_trial F_h v dt
    "A_F_int": "N",           # FFT peak amplitude of F_int in the hold phase
    "A_F_h": "N",             # same, F_h
    "A_P": "m",               # same, position x
}
METRIC_KEYS = tuple(METRIC_UNITS)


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
    """

    data: pd.DataFrame
    metrics: dict
    diverged: bool
    structure: str
    params: dict
    settings: SimulationSettings


# ------------------------------------------------------------ GL operator
def gl_weights(alpha: float, n: int) -> np.ndarray:
    """Grünwald–Letnikov weights w_j = (−1)^j C(α, j), j = 0 … n−1.

    Recurrence w_0 = 1, w_j = w_{j−1} (1 − (α+1)/j) (no factorials, no overflow).
    """
    j = np.arange(1, n, dtype=float)
    return np.concatenate([[1.0], np.cumprod(1.0 - (alpha + 1.0) / j)]) if n > 1 else np.ones(min(n, 1))


def gl_frequency_response(alpha: float, dt: float, memory: int, omega) -> np.ndarray:
    """Frequency response of the truncated GL operator, dt^(−α) Σ_{j=0}^{memory} w_j e^(−jω j dt).

    Parameters
    ----------
    alpha : float
        Order [-].
    dt : float
        Step [s].
    memory : int
        Number of past samples L of the sum.
    omega : array_like
        Angular frequencies [rad/s].

    Returns
    -------
    ndarray of complex
        To compare with the exact (jω)^α.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    w = gl_weights(alpha, memory + 1)
    # Horner evaluation of the polynomial in z^-1 keeps memory O(len(omega)) for long memories
    z = np.exp(-1j * omega * dt)
    acc = np.zeros_like(z)
    for wj in w[::-1]:
        acc = acc * z + wj
    return acc * dt ** (-alpha)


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


def _state_space(tf: DelayedTransferFunction):
    num = np.trim_zeros(np.asarray(tf.num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den, dtype=float), "f")
    A, B, C, D = signal.tf2ss(num, den)
    return A, B.ravel(), C.ravel(), float(np.squeeze(D)) if np.size(D) else 0.0


def _discretise(problem: Problem, dt: float):
    """ZOH discretisations of [G; ∫] and H, and the rows that give v and a from G's state."""
    A, B, C, D = _state_space(problem.plant.G)
    n = A.shape[0]
    # augment with x' = v = C z + D u so the position is integrated exactly too
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = A
    Aa[n, :n] = C
    Ba = np.concatenate([B, [D]])
    Phi_g, Gam_g, *_ = signal.cont2discrete((Aa, Ba[:, None], np.eye(n + 1), np.zeros((n + 1, 1))), dt, method="zoh")
    # a = dv/dt = C (A z + B u) + D u' ; the D u' term (relative degree 0) is ignored: u is piecewise constant
    ca = C @ A if n else np.zeros(0)
    cb = float(C @ B) if n else 0.0
    Ah, Bh, Ch, Dh = _state_space(problem.plant.H)
    nh = Ah.shape[0]
    if nh:
        Phi_h, Gam_h, *_ = signal.cont2discrete((Ah, Bh[:, None], np.eye(nh), np.zeros((nh, 1))), dt, method="zoh")
    else:
        Phi_h, Gam_h = np.zeros((0, 0)), np.zeros((0, 1))
    return (np.ascontiguousarray(Phi_g), np.ascontiguousarray(Gam_g.ravel()), np.ascontiguousarray(C), D,
            np.ascontiguousarray(ca), cb, np.ascontiguousarray(Phi_h), np.ascontiguousarray(Gam_h.ravel()),
            np.ascontiguousarray(Ch), Dh)


@njit(cache=True)
def _run(Phi_g, Gam_g, Cg, Dg, CAg, CBg, Phi_h, Gam_h, Ch, Dh, delay, w, c_frac, b_F, k_F_dt,
         x_ref, v_c, f_ff, m_h, b_h, k_h, k1, k2, x_eng, diverge):  # pragma: no cover - compiled
    """The sequential time loop; returns the series and the number of valid samples."""
    n = x_ref.shape[0]
    ng = Phi_g.shape[0] - 1
    nh = Phi_h.shape[0]
    L = w.shape[0] - 1
    zg = np.zeros(ng + 1)  # [G state; x]
    zg_new = np.zeros(ng + 1)
    zh = np.zeros(nh)
    zh_new = np.zeros(nh)
    vr = np.zeros(n)       # admittance output v_ref
    x = np.full(n, np.nan)
    v = np.full(n, np.nan)
    a = np.full(n, np.nan)
    fint = np.full(n, np.nan)
    fh = np.full(n, np.nan)
    fe = np.full(n, np.nan)
    integ = 0.0            # ∫ v_ref dt of a virtual spring k_F (backward Euler)
    denom = c_frac + b_F + k_F_dt
    valid = n
    for i in range(n):
        # robot input: v_ref delayed by `delay` samples (0 before the trial)
        j = i - delay
        u = vr[j] if j >= 0 else 0.0
        if delay == 0:
            u = vr[i - 1] if i > 0 else 0.0  # no algebraic loop: one-sample lag when the plant has no dead time
        vi = Dg * u
        ai = CBg * u
        for k in range(ng):
            vi += Cg[k] * zg[k]
            ai += CAg[k] * zg[k]
        xi = zg[ng]
        if not (abs(xi) <= diverge) or not np.isfinite(vi):
            valid = i
            break
        # environment: spring 1 from x = 0, spring 2 beyond the engagement depth; springs only push
        fei = k1 * max(xi, 0.0) + k2 * max(xi - x_eng, 0.0)
        fhi = f_ff[i] + k_h * (x_ref[i] - xi) + b_h * (v_c[i] - vi) - m_h * ai
        fi = fhi - fei
        # filter H: output from the state at t_i (plus feedthrough)
        ff = Dh * fi
        for k in range(nh):
            ff += Ch[k] * zh[k]
        # GL admittance: c (Σ_{j=0}^{L} w_j v_ref[i-j]) + b_F v_ref[i] + k_F ∫v_ref = F_f, solved for v_ref[i]
        hist = 0.0
        top = L if L < i else i
        for m in range(1, top + 1):
            hist += w[m] * vr[i - m]
        # integ = k_F ∫_0^{t_(i-1)} v_ref dt; backward Euler adds k_F dt v_ref[i] (in denom)
        vri = (ff - c_frac * hist - integ) / denom
        integ += k_F_dt * vri
        vr[i] = vri
        x[i] = xi
        v[i] = vi
        a[i] = ai
        fint[i] = fi
        fh[i] = fhi
        fe[i] = fei
        # advance the ZOH-discretised states to t_{i+1}
        for r in range(ng + 1):
            s = Gam_g[r] * u
            for k in range(ng + 1):
                s += Phi_g[r, k] * zg[k]
            zg_new[r] = s
        for r in range(ng + 1):
            zg[r] = zg_new[r]
        for r in range(nh):
            s = Gam_h[r] * fi
            for k in range(nh):
                s += Phi_h[r, k] * zh[k]
            zh_new[r] = s
        for r in range(nh):
            zh[r] = zh_new[r]
    return x, v, a, fint, fh, fe, vr, valid


def hold_peak_amplitude(y: np.ndarray, dt: float) -> float:
    """Peak single-sided FFT amplitude of ``y`` without its mean: max_k 2|Y_k|/N, k ≥ 1 [unit of y].

    A sinusoid of amplitude A at a bin frequency gives A (rectangular window,
    no zero padding); the paper does not state its FFT settings.
    """
    y = np.asarray(y, dtype=float)
    if y.size < 2 or not np.all(np.isfinite(y)):
        return float("nan")
    spec = np.abs(np.fft.rfft(y - y.mean())) * 2.0 / y.size
    return float(spec[1:].max())


def _metrics(t, x, v, fint, fh, e_int, settings: SimulationSettings, valid: bool) -> dict:
    if not valid:
        return {k: float("nan") for k in METRIC_KEYS}
    dt = settings.dt
    ramp = t <= settings.ramp_s + 1e-12
    hold = t > settings.ramp_s + 1e-12

    def mean_abs(y, m):
        tt = t[m]
        return float(np.trapezoid(np.abs(y[m]), tt) / (tt[-1] - tt[0]))

    return {
        "F_int_ramp_mean": mean_abs(fint, ramp),
        "F_h_ramp_mean": mean_abs(fh, ramp),
        "E_int_total": float(e_int[-1]),
        "W_h": float(np.trapezoid(fh * v, t)),
        "A_F_int": hold_peak_amplitude(fint[hold], dt),
        "A_F_h": hold_peak_amplitude(fh[hold], dt),
        "A_P": hold_peak_amplitude(x[hold], dt),
    }


def simulate(problem: Problem, structure_id: str, params: Mapping[str, float],
             settings: SimulationSettings | None = None) -> SimulationResult:
    """Simulate the two-stage spring task for one design.

    Parameters
    ----------
    problem : Problem
        Plant G, H and (unless ``settings`` is given) the ``[simulation]`` table.
    structure_id : str
        Structure of the problem (``ioac``, ``foac-0.4``, ...).
    params : mapping
        Design parameters, e.g. ``{"m_F": 15.4, "b_F": 49}`` [kg s^(α−1), N s/m].
    settings : SimulationSettings, optional
        Overrides the problem's ``[simulation]`` table.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ProblemError
        When the plant or the structure has no time-domain model (a plant
        given as frequency-response data, :func:`no_time_domain_model`), the
        problem has no ``[simulation]`` table (and no ``settings``), or a
        parameter is missing.
    """

    why = no_time_domain_model(problem)
    if why is not None:
        raise ProblemError(f"{problem.path or problem.name}: {why}; simulate needs plant.G and plant.H as transfer functions")
    settings = settings or getattr(problem, "simulation", None)
    if settings is None:
        raise ProblemError(f"{problem.path or problem.name}: simulation: the problem has no [simulation] table")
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
    mats = _discretise(problem, dt)
    x, v, a, fint, fh, fe, vr, valid = _run(
        *mats, delay, w, m_F * dt ** (-alpha), b_F, k_F * dt, x_ref, v_c, f_ff,
        settings.m_h, settings.b_h, settings.k_h, settings.k1, settings.k2, settings.engage_mm * 1e-3,
        settings.diverge_m,
    )
    diverged = valid < n
    vr = vr.copy()
    vr[valid:] = np.nan
    p = fint * v
    # E_int(t) = ∫_0^t F_int v dt (trapezoid)
    e_int = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * dt)])
    data = pd.DataFrame({"t": t, "x": x, "v": v, "F_int": fint, "F_h": fh, "F_e": fe, "E_int": e_int,
                         "x_ref": x_ref, "v_ref": vr})
    metrics = _metrics(t, x, v, fint, fh, e_int, settings, not diverged)
    return SimulationResult(data, metrics, diverged, spec.id, pdict, settings)
