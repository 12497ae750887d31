"""An implemented (discrete) controller in the simulation's time loop: its sections, period and delays.

The controller is anything with ``filter`` (a
:class:`~robust_phri.methods.implementation.DiscreteFilter`: ``sample_time``
and ``sections()``), ``hold`` and ``delay_samples``, e.g. an
:class:`~robust_phri.methods.implementation.ImplementationResult` or a
controller.json read back (:func:`robust_phri.methods.implementation.stored.controller_from_dict`).
It runs at its true rate inside :func:`.discrete.time_loop` (the one time
loop of the package): every period T the measured force H F_int(kT) is
filtered, the output v_ref[k] is held over [kT, (k+1)T) (the robot's
zero-order hold, always simulated) and reaches G after

    τ + d T          (hold = "zoh":      the loop model Y_d(e^{sT}) (1 − e^{−sT})/(sT) e^{−dsT} G e^{−τs}),
    τ − T/2 + d T    (hold = "in_plant": the plant's dead time τ already holds the hold's mean delay T/2),

with τ the plant's dead time and d = ``delay_samples``: the delays of
:class:`~robust_phri.methods.implementation.controller.ImplementedController`,
so the time loop and the frequency-domain verification model the same loop.
Every delay must be a whole number of simulation steps dt.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..problem import ProblemError
from .discrete import discretise, time_loop

__all__ = ["LoopRun", "controller_arrays", "corner_response", "loop_delay_steps"]


def controller_arrays(filt) -> tuple[np.ndarray, np.ndarray]:
    """(b, a) of the filter's DF2T sections as arrays (n_sections, m + 1), zero-padded to the longest, m ≥ 1."""
    secs = filt.sections()
    m = max(1, max(len(b) - 1 for b, _ in secs))
    b_arr, a_arr = np.zeros((len(secs), m + 1)), np.zeros((len(secs), m + 1))
    for i, (b, a) in enumerate(secs):
        b_arr[i, : len(b)], a_arr[i, : len(a)] = b, a
    return b_arr, a_arr


def _steps(x: float, dt: float) -> int | None:
    q = x / dt
    return int(round(q)) if abs(q - round(q)) <= 1e-6 * max(1.0, abs(q)) else None


def loop_delay_steps(problem, controller, dt: float) -> tuple[int, int]:
    """(stride, delay): the period T and the delay from v_ref to G's input, in steps dt.

    Raises
    ------
    ProblemError
        One line naming ``simulation.dt`` when T or a delay is not a whole
        number of steps, or ``implementation.hold`` when the plant's dead
        time is shorter than the T/2 the hold takes from it.
    """
    T = float(controller.filter.sample_time)
    tau = problem.plant.G.delay + problem.plant.H.delay
    stride = _steps(T, dt)
    if stride is None or stride < 1:
        raise ProblemError(f"simulation.dt: the control period T = {T:g} s of the implementation is not a "
                           f"multiple of it (got {dt!r})")
    total = tau + controller.delay_samples * T - (T / 2 if controller.hold == "in_plant" else 0.0)
    if total < -1e-12:
        raise ProblemError(f"implementation.hold: 'in_plant' takes T/2 = {T / 2:g} s from the plant's dead time "
                           f"{tau:g} s, which is shorter (got {controller.hold!r})")
    delay = _steps(max(total, 0.0), dt)
    if delay is None:
        raise ProblemError(f"simulation.dt: the loop delay {total:g} s (plant, hold, delay_samples) is not a "
                           f"multiple of it (got {dt!r})")
    return stride, delay


@dataclass(frozen=True)
class LoopRun:
    """Series of a force-driven run: ``t`` [s], ``x`` [m], ``v`` [m/s], ``F_int`` [N], ``v_ref`` [m/s]; ``diverged``."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    F_int: np.ndarray
    v_ref: np.ndarray
    diverged: bool


def corner_response(problem, controller, force, dt: float, corner=(0.0, 0.0, 0.0),
                    diverge_m: float = 1.0) -> LoopRun:
    """The loop at one impedance corner (m_eq, b_eq, k_eq) [kg, N s/m, N/m], driven by ``force`` [N] at steps dt [s].

    F_int = force − (m_eq a + b_eq v + k_eq x): the task's time loop with the
    human's impedance set to the corner, no cursor and no springs.
    ``corner`` = (0, 0, 0) opens the loop (F_int = force): the run then
    measures the controller's response through H.  ``diverged``: |x| passed
    ``diverge_m`` [m], or the peak |v| of the last quarter is above that of
    the first (a growing response).
    """
    force = np.ascontiguousarray(force, dtype=float)
    n = force.size
    stride, delay = loop_delay_steps(problem, controller, dt)
    sec_b, sec_a = controller_arrays(controller.filter)
    zeros = np.zeros(n)
    m, b, k = map(float, corner)
    x, v, _, fint, _, _, vr, valid = time_loop(
        *discretise(problem, dt), delay, np.ones(1), 0.0, 0.0, 0.0, zeros, zeros, force,
        m, b, k, 0.0, 0.0, 0.0, diverge_m, stride, sec_b, sec_a)
    diverged = valid < n
    if not diverged and n >= 4:
        q = n // 4
        diverged = bool(np.max(np.abs(v[-q:])) > np.max(np.abs(v[:q])))
    vr = vr.copy()
    vr[valid:] = np.nan
    return LoopRun(np.arange(n) * dt, x, v, fint, vr, diverged)
