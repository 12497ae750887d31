"""Time-domain check of an implemented loop: the discrete filter at its true rate, the plant continuous.

The loop of one impedance corner (m_eq, b_eq, k_eq), driven by a force
pulse d(t): F_int = d − (m_eq a + b_eq v + k_eq x), F_meas = H F_int,
v_ref[k] = Y_d(F_meas(kT)) held over [kT, (k+1)T), v = G e^{−τs} v_ref.
G (with x = ∫v) and H are discretised exactly on a fine step dt = T/n_sub
(zero-order hold of their inputs, :func:`robust_phri.methods.simulation.discrete.discretise`),
chosen so that dt divides the plant dead time τ (else τ is rounded to the
nearest step).  The hold is always simulated (the physical robot holds v_ref).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..simulation.discrete import discretise
from .filters import DiscreteFilter

__all__ = ["LoopRun", "simulate_loop"]


@dataclass(frozen=True)
class LoopRun:
    """Time series of one run: ``t`` [s], ``x`` [m], ``v`` [m/s], ``v_ref`` [m/s]; ``diverged``."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    v_ref: np.ndarray
    diverged: bool


def _substeps(T: float, tau: float, n_min: int = 10, n_max: int = 400) -> int:
    for n in range(n_min, n_max + 1):
        q = tau / (T / n)
        if abs(q - round(q)) < 1e-6:
            return n
    return n_min


def simulate_loop(problem, filt: DiscreteFilter, corner, duration_s: float = 4.0, pulse_n: float = 10.0,
                  pulse_s: float = 0.1, limit_m: float = 1.0) -> LoopRun:
    """Run the sampled-data loop at ``corner`` = (m_eq, b_eq, k_eq) [kg, N s/m, N/m] after a force pulse [N, s].

    ``diverged``: |x| exceeded ``limit_m``, or the last quarter's peak |v| is
    above the first quarter's (the response grows instead of decaying).
    """
    T = filt.sample_time
    tau = problem.plant.G.delay + problem.plant.H.delay
    n_sub = _substeps(T, tau)
    dt = T / n_sub
    Phi_g, Gam_g, Cg, Dg, CAg, CBg, Phi_h, Gam_h, Ch, Dh = discretise(problem, dt)
    m, b, k = map(float, corner)
    n = int(round(duration_s / dt))
    nd = int(round(tau / dt))
    buf = np.zeros(max(nd, 1))
    z, zh = np.zeros(Phi_g.shape[0]), np.zeros(Phi_h.shape[0])
    sos = filt.sos() if filt.n_states <= 64 else None
    zi = (np.zeros((sos.shape[0], 2)) if sos is not None else np.zeros(len(filt.den) - 1))
    out = np.full((n, 3), np.nan)
    held, diverged = 0.0, False
    for j in range(n):
        # v_ref of step j − nd (nd = 0: of the previous step, which avoids an algebraic loop)
        u = buf[j % buf.size]
        v = float(Cg @ z[:-1]) + Dg * u
        a = float(CAg @ z[:-1]) + CBg * u
        x = z[-1]
        f_int = (pulse_n if j * dt < pulse_s else 0.0) - (m * a + b * v + k * x)
        f_meas = (float(Ch @ zh) if zh.size else 0.0) + Dh * f_int
        if j % n_sub == 0:
            if sos is not None:
                y, zi = signal.sosfilt(sos, [f_meas], zi=zi)
            else:
                y, zi = signal.lfilter(filt.num, filt.den, [f_meas], zi=zi)
            held = float(y[0])
        buf[j % buf.size] = held
        out[j] = (x, v, held)
        if not np.isfinite(x) or abs(x) > limit_m:
            diverged = True
            break
        z = Phi_g @ z + Gam_g * u
        if zh.size:
            zh = Phi_h @ zh + Gam_h * f_int
    t = np.arange(n) * dt
    if not diverged:
        q = n // 4
        diverged = bool(np.max(np.abs(out[-q:, 1])) > np.max(np.abs(out[:q, 1])))
    return LoopRun(t, out[:, 0], out[:, 1], out[:, 2], diverged)
