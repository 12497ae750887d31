"""The plant in discrete time and the trial's time loop.

G (augmented with the integrator x = ∫v) and H are discretised exactly for
a zero-order-hold input (matrix exponential).  The dead times of G and H are
one delay buffer of T/dt samples in front of G (the loop is linear between
the force measurement and the robot, so delays in series add up); the
problem validation requires T/dt to be an integer, which makes the delay
exact.  Each step of :func:`time_loop` solves the GL relation
(:mod:`.operator`) for the newest v_ref (implicit in v_ref, explicit in the
loop, as the force at t_n is known from the states at t_n).

An implemented (discrete) controller runs in the same loop (``stride`` > 0):
every ``stride`` steps (one control period T = stride dt) the measured force
goes through its direct-form II transposed sections and the output is held
until the next period (:mod:`.sampled`).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy import signal

from ...model.loop import DelayedTransferFunction
from ..problem import Problem

__all__ = ["discretise", "time_loop"]


def _state_space(tf: DelayedTransferFunction):
    num = np.trim_zeros(np.asarray(tf.num, dtype=float), "f")
    den = np.trim_zeros(np.asarray(tf.den, dtype=float), "f")
    A, B, C, D = signal.tf2ss(num, den)
    return A, B.ravel(), C.ravel(), float(np.squeeze(D)) if np.size(D) else 0.0


def discretise(problem: Problem, dt: float):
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
def time_loop(Phi_g, Gam_g, Cg, Dg, CAg, CBg, Phi_h, Gam_h, Ch, Dh, delay, w, c_frac, b_F, k_F_dt,
              x_ref, v_c, f_ff, m_h, b_h, k_h, k1, k2, x_eng, diverge,
              stride, sec_b, sec_a):  # pragma: no cover - compiled
    """The sequential time loop; returns the series and the number of valid samples.

    ``stride`` = 0: the continuous design by the GL relation at every step;
    ``stride`` > 0: the discrete filter of sections ``sec_b``, ``sec_a``
    (shape (n_sections, m + 1), zero-padded, a[:, 0] = 1) every ``stride``
    steps, its output held in between.
    """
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
    n_sec = sec_b.shape[0]
    m_sec = sec_b.shape[1] - 1
    zs = np.zeros((n_sec, max(m_sec, 1)))  # DF2T states of the discrete filter's sections
    held = 0.0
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
        if stride > 0:
            if i % stride == 0:  # a control period starts: sample, filter, hold
                xin = ff
                for q in range(n_sec):
                    yq = sec_b[q, 0] * xin + zs[q, 0]
                    for k in range(m_sec - 1):
                        zs[q, k] = sec_b[q, k + 1] * xin - sec_a[q, k + 1] * yq + zs[q, k + 1]
                    zs[q, m_sec - 1] = sec_b[q, m_sec] * xin - sec_a[q, m_sec] * yq
                    xin = yq
                held = xin
            vri = held
        else:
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
