"""An independent closed-loop stability check of admittance designs (test helper, numpy only).

It does not use robust_phri's argument principle, frequency grids or structures: only the problem's
numbers (plant polynomials and delay, scenario boxes, structure type and α).  Two methods:

* **Closed-loop roots** for rational structures (``ioac``, ``msd``) and for FOAC with a commensurate
  order α = p/q (``foac``, and ``foac-free-alpha`` designs whose α is a simple fraction, q <= 10).
  With P = N/D (the delay replaced by its (n, n) Padé approximant), Z_eq = E/s,
  E = m_eq s² + b_eq s + k_eq, and Z_c = Zn/Zd, the characteristic equation 1 + P Z_eq / Z_c = 0
  times s D Zn is

      Q = s D Zn + N E Zd,

  IOAC: Zn = m_F s + b_F, Zd = 1;  MSD: Zn = m_F s² + b_F s + k_F, Zd = s;  FOAC(p/q): in λ = s^(1/q)
  (principal branch), Zn = m_F λ^p + b_F, Zd = 1, and every polynomial A(s) becomes A(λ^q).  Factors
  λ at the origin are divided out: they are the pole of Z_eq at s = 0 cancelled by the zero of
  E (k_eq = 0) or by the pole of MSD's Z_c (the position mode at rest, which no force excites; the
  loop transfer L that robust_phri tests does not contain it either).  Matignon's theorem: the loop
  is stable iff every root λ on the principal sheet, |arg λ| < π/q, has |arg λ| > π/(2q); for q = 1
  that is Re s < 0 for every root.  The *margin* of a corner is min(|arg λ| − π/(2q)) over those
  roots [rad]: > 0 stable, < 0 unstable.
* **Nyquist on a dense grid** (:func:`nyquist_margin`) for ``foac-free-alpha`` designs whose α is not a
  simple fraction: the exact delay e^(−jωT) and (jω)^α, both halves of the imaginary axis, the
  indentation around s = 0 into the right half-plane, 4000 points per decade over 1e-4..1e6 rad/s
  (refined 8× where a phase step exceeds 0.5 rad); closed-loop RHP roots = open-loop RHP poles
  (roots of D, RHP zeros of Z_c) − clockwise winding of 1 + L around 0.

Why a Padé approximant of order :data:`PADE_ORDER` = 10 is enough: R(jω) is all-pass, |R| = |e^(−jωT)|
= 1, so P_R and P differ only in phase, by less than :data:`PADE_PHASE_TOL` = 1e-3 rad up to
ω* ≈ 4.5/T (computed by :func:`pade_valid_omega`; 900 rad/s = 143 Hz for T = 5 ms), far above the
loops' crossovers (a few Hz to about 20 Hz).  Above ω* :func:`check_corner` requires |L| < 0.9 at the
corner: then 1 + |L| e^(jφ) ≠ 0 for every phase φ, so the phase homotopy between the exact and the
approximated loop never crosses 0, the windings (and, with the same open-loop RHP poles — Padé poles
are in the left half-plane — the closed-loop RHP root counts) agree.  A corner where that fails is
reported ``"unchecked"``.

A corner whose margin is within :data:`BOUNDARY` (1e-3 rad for roots; |1 + L| < 1e-3 on the contour
for the Nyquist check) of 0 is ``"marginal"``: either verdict is accepted there.
"""

from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

import numpy as np

PADE_ORDER = 10
#: largest phase error of the Padé approximant accepted below ω* [rad]
PADE_PHASE_TOL = 1e-3
#: margin [rad] (roots) or min |1 + L| (Nyquist) within which a corner is "marginal"
BOUNDARY = 1e-3
#: largest denominator q of a "simple fraction" α = p/q checked by roots
MAX_Q = 10


# ------------------------------------------------------------------ polynomials
def pade(delay: float, n: int = PADE_ORDER) -> tuple[np.ndarray, np.ndarray]:
    """(n, n) Padé approximant of e^(−T s): numerator, denominator (highest power first)."""
    if delay == 0:
        return np.array([1.0]), np.array([1.0])
    k = np.arange(n + 1)
    c = np.array([math.factorial(2 * n - j) * math.factorial(n)
                  / (math.factorial(2 * n) * math.factorial(j) * math.factorial(n - j)) for j in k])
    return (c * (-delay) ** k)[::-1], (c * delay ** k)[::-1]


@lru_cache(maxsize=None)
def pade_valid_omega(delay: float, n: int = PADE_ORDER, tol: float = PADE_PHASE_TOL) -> float:
    """Largest ω [rad/s] up to which the Padé phase error stays below ``tol`` (inf without delay)."""
    if delay == 0:
        return math.inf
    x = np.linspace(1e-3, 4.0 * n, 40001)  # ωT
    pn, pd = pade(1.0, n)
    r = np.polyval(pn, 1j * x) / np.polyval(pd, 1j * x)
    err = np.abs(np.angle(r * np.exp(1j * x)))
    bad = np.nonzero(err > tol)[0]
    return float(x[bad[0] - 1] / delay) if bad.size else float(x[-1] / delay)


def plant_model(problem, frd_model=None) -> tuple[np.ndarray, np.ndarray, float]:
    """(num, den, delay) of P: from G and H, or ``frd_model`` = (num, den, delay) for an FRD plant."""
    if frd_model is not None:
        num, den, delay = frd_model
        return np.asarray(num, float), np.asarray(den, float), float(delay)
    G, H = problem.plant.G, problem.plant.H
    return (np.polymul(np.asarray(G.num, float), np.asarray(H.num, float)),
            np.polymul(np.asarray(G.den, float), np.asarray(H.den, float)), float(G.delay + H.delay))


def _in_lambda(c: np.ndarray, q: int) -> np.ndarray:
    """Coefficients of A(λ^q) from those of A(s) (highest power first)."""
    c = np.atleast_1d(np.asarray(c, float))
    out = np.zeros(q * (len(c) - 1) + 1)
    out[::q] = c
    return out


def commensurate(stype: str, params: dict, alpha: float | None) -> tuple[int, int] | None:
    """(p, q) of the structure's order, or None when it is not a simple fraction (q <= MAX_Q)."""
    if stype in ("ioac", "msd"):
        return 1, 1
    a = float(params["alpha"]) if stype == "foac-free-alpha" else float(alpha)
    f = Fraction(a).limit_denominator(MAX_Q)
    if f.numerator <= 0 or abs(a - f.numerator / f.denominator) > 1e-9:
        return None
    return f.numerator, f.denominator


def characteristic(stype: str, params: dict, pq: tuple[int, int], num, den, corner) -> np.ndarray:
    """Q(λ) = λ^q D(λ^q) Zn(λ) + N(λ^q) E(λ^q) Zd(λ), factors λ at the origin divided out."""
    p, q = pq
    m_e, b_e, k_e = (float(x) for x in corner)
    if stype == "ioac":
        zn, zd = np.array([params["m_F"], params["b_F"]], float), np.array([1.0])
    elif stype == "msd":
        zn, zd = np.array([params["m_F"], params["b_F"], params["k_F"]], float), np.array([1.0, 0.0])
    else:  # m_F λ^p + b_F
        zn = np.zeros(p + 1)
        zn[0], zn[-1] = params["m_F"], params["b_F"]
        zd = np.array([1.0])
    s_q = _in_lambda([1.0, 0.0], q)
    poly = np.polyadd(np.polymul(np.polymul(s_q, _in_lambda(den, q)), zn),
                      np.polymul(np.polymul(_in_lambda(num, q), _in_lambda([m_e, b_e, k_e], q)), zd))
    poly = np.trim_zeros(poly, "f")
    return np.trim_zeros(poly, "b")  # exact zeros: the cancelled factors λ


def root_margin(poly: np.ndarray, q: int) -> float:
    """min over principal-sheet roots of |arg λ| − π/(2q) [rad] (+inf without such roots)."""
    n = len(poly) - 1
    if n < 1:
        return math.inf
    c = (abs(poly[-1]) / abs(poly[0])) ** (1.0 / n)  # λ = c μ balances the coefficients
    scaled = poly * c ** np.arange(n, -1, -1)
    scaled = scaled / np.max(np.abs(scaled))
    mu = np.roots(scaled)
    d = np.polyder(scaled)
    for _ in range(3):  # Newton polish in the balanced variable
        with np.errstate(all="ignore"):
            step = np.polyval(scaled, mu) / np.polyval(d, mu)
        mu = np.where(np.isfinite(step) & (np.abs(step) < 1e-2 * np.abs(mu)), mu - step, mu)
    arg = np.abs(np.angle(mu))
    sheet = arg < math.pi / q
    return float((arg[sheet] - math.pi / (2 * q)).min(initial=math.inf))


# --------------------------------------------------------------------- Nyquist
def _impedance(stype: str, params: dict, alpha: float | None, s: np.ndarray) -> np.ndarray:
    """Z_c(s) on the principal branch (own code, not robust_phri's structures)."""
    if stype == "ioac":
        return params["m_F"] * s + params["b_F"]
    if stype == "msd":
        return params["m_F"] * s + params["b_F"] + params["k_F"] / s
    a = float(params["alpha"]) if stype == "foac-free-alpha" else float(alpha)
    return params["m_F"] * np.exp(a * np.log(s)) + params["b_F"]


def _loop(stype, params, alpha, num, den, delay, corner, s):
    m_e, b_e, k_e = corner
    return (np.polyval(num, s) / np.polyval(den, s) * np.exp(-delay * s)
            * (m_e * s + b_e + k_e / s) / _impedance(stype, params, alpha, s))


def _open_loop_rhp(stype, params, alpha, den) -> int:
    """Open-loop RHP poles of L: roots of D plus RHP zeros of Z_c (counted here, analytically)."""
    n = int(np.sum(np.roots(np.trim_zeros(np.asarray(den, float), "f")).real > 0))
    m, b = params["m_F"], params["b_F"]
    if stype == "msd":
        return n + int(np.sum(np.roots([m, b, params["k_F"]]).real > 0)) if m else n + int(b * params["k_F"] < 0)
    if stype == "ioac":
        return n + int(m != 0 and -b / m > 0)
    # m s^α + b = 0 ⇔ s^α = −b/m: for 0 < α < 2 only a positive −b/m has a root with |arg s| <= π/2
    return n + int(m != 0 and -b / m > 0)


def nyquist_margin(stype, params, alpha, num, den, delay, corner,
                   w_range=(1e-4, 1e6), per_decade=4000) -> tuple[int, float]:
    """(closed-loop RHP roots, min |1 + L| on the contour) with the exact delay and s^α."""
    w = np.logspace(math.log10(w_range[0]), math.log10(w_range[1]),
                    int(per_decade * math.log10(w_range[1] / w_range[0])) + 1)
    phi = np.linspace(-math.pi / 2, math.pi / 2, 2001)
    eps = w_range[0]

    def f(s):
        return 1.0 + _loop(stype, params, alpha, num, den, delay, corner, s)

    def refined(s_path):
        v = f(s_path)
        jump = np.abs(np.angle(v[1:] / v[:-1])) > 0.5
        if not jump.any():
            return v
        # 8× denser between the offending samples (log-spaced on the axis, linear on the arc)
        parts = [v[:1]]
        for i in range(len(s_path) - 1):
            if jump[i]:
                t = np.linspace(0, 1, 9)[1:]
                seg = s_path[i] + t * (s_path[i + 1] - s_path[i])
                parts.append(f(seg))
            else:
                parts.append(v[i + 1:i + 2])
        return np.concatenate(parts)

    up = refined(1j * w)                               # jε → j∞ (the big arc adds nothing: L → 0)
    arc = refined(eps * np.exp(1j * phi))              # −jε → jε through the right half-plane
    path = np.concatenate([np.conj(up[::-1]), arc, up])  # −j∞ → −jε → jε → j∞ (real system: conjugate)
    dphase = np.angle(path[1:] / path[:-1])
    if np.max(np.abs(dphase)) > 1.0 or abs(up[-1] - 1) > 1e-3:
        raise RuntimeError("Nyquist contour under-resolved or |L| not small at the last frequency")
    # going up the axis keeps the right half-plane on the right: a clockwise contour around it, so
    # (1/2π) Δarg(1 + L) = −(closed-loop RHP roots − open-loop RHP poles)
    winding = dphase.sum() / (2 * math.pi)
    rhp_roots = _open_loop_rhp(stype, params, alpha, den) - int(round(winding))
    return rhp_roots, float(np.min(np.abs(path)))


# -------------------------------------------------------------------- verdicts
def check_corner(stype: str, params: dict, alpha: float | None, model, corner) -> tuple[str, str, float]:
    """(verdict, method, margin) of one corner: "stable" | "unstable" | "marginal" | "unchecked"."""
    num, den, delay = model
    pq = commensurate(stype, params, alpha)
    if pq is None:
        n_rhp, dist = nyquist_margin(stype, params, alpha, num, den, delay, corner)
        if dist < BOUNDARY:
            return "marginal", "nyquist", dist
        return ("stable" if n_rhp == 0 else "unstable"), "nyquist", dist
    w_star = pade_valid_omega(delay)
    if math.isfinite(w_star):
        w = np.logspace(math.log10(w_star), math.log10(w_star) + 4, 400)
        mag = np.abs(_loop(stype, params, alpha, num, den, 0.0, corner, 1j * w))
        if mag.max() >= 0.9:
            return "unchecked", "roots", math.nan
    pn, pd = pade(delay)
    poly = characteristic(stype, params, pq, np.polymul(num, pn), np.polymul(den, pd), corner)
    m = root_margin(poly, pq[1])
    if abs(m) < BOUNDARY:
        return "marginal", "roots", m
    return ("stable" if m > 0 else "unstable"), "roots", m


def design_verdicts(problem, structure_id: str, params: dict, frd_model=None) -> dict[str, tuple[str, str, float]]:
    """Per stability scenario: (verdict, method, worst margin) over all its corners.

    The verdict is "unstable" if a corner is unstable, else "marginal"/"unchecked" if one is, else
    "stable".
    """
    spec = problem.structures[structure_id]
    alpha = spec.structure.settings.get("alpha") if spec.type == "foac" else None
    model = plant_model(problem, frd_model)
    out = {}
    for name in problem.stability_scenarios:
        verdicts, methods, margins = [], set(), []
        for corner in problem.scenarios[name].corners():
            v, method, m = check_corner(spec.type, params, alpha, model, corner)
            verdicts.append(v)
            methods.add(method)
            margins.append(m)
        worst = next((v for v in ("unstable", "unchecked", "marginal") if v in verdicts), "stable")
        out[name] = (worst, "/".join(sorted(methods)), float(np.nanmin(margins)) if not all(np.isnan(margins)) else math.nan)
    return out
