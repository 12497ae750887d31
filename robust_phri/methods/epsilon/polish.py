"""The final polish of a level: a local optimum of C on ρ = ε on the evaluator itself, and its KKT residual.

The descent (:mod:`.descent`) optimises convexified models on a constraint
grid and stops when a step changes C by less than ``tol``; where C is flat
along ρ = ε (foac-0.4 of the paper near ε = 0.49) it can stop 8e-4 above
the local optimum, at a point that depends on the anchor, i.e. on the other
levels asked for.  The polish starts from the level's verified design and
runs SLSQP (:func:`scipy.optimize.minimize`) on the true, verified functions
C(θ) and ρ(θ) of the :class:`~robust_phri.methods.metrics.DesignEvaluator`
(forward differences, each point and its n_p neighbours in one batch), in
the scaled variables u with θ = θ_0 + D u, D_j = |θ_0,j| (the parameter's
range when θ_0,j = 0).  The result is kept only when it is verified stable,
has ρ ≥ ε − ``rho_tol``, meets the further constraints and is cheaper, so a
polish never makes a level worse.

The stated certificate (:class:`Certificate`, :func:`certify`) is, where ρ
is smooth at the design, the KKT residual from central differences in u
(so [-]: change of C per relative change of the parameters):

    r = ‖P(∇C − λ ∇ρ)‖ / max(1, |C|),   λ = max(0, ∇C·∇ρ / ‖∇ρ‖²),

λ = 0 when ρ − ε > ``ACTIVE_TOL`` (constraint inactive), P zeroing the
components held by an active bound (≤ 1e-7 at most levels of foac-0.4).
Where ρ has a kink (two frequencies or corners active at once: the
one-sided differences disagree at the step ``CERT_STEP`` and at 1e-4 too,
there by more than the ripple of a minimum over sampled frequencies; the
upper part of the paper's fronts) a smooth solver stalls and KKT with one gradient does not apply: the design is
improved by a sampled trust-region search instead, and the certificate is the
trust-region check, the largest relative decrease of C among verified
feasible designs sampled at radii 1e-4 and 1e-3 around it (0: none cheaper).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from .level import LevelResult

__all__ = ["ACTIVE_TOL", "POLISH_STEP", "KKT_TOL", "Certificate", "certify", "polish_level"]

#: ρ − ε below which the margin constraint counts as active in the KKT residual [-].
ACTIVE_TOL = 1e-6

#: Forward-difference step of the polish, in the scaled variables u [-].
POLISH_STEP = 1e-7

#: KKT residual below which a smooth design needs no SLSQP polish [-].
KKT_TOL = 1e-6

#: KKT residual after SLSQP above which the trust-region search and check take over [-].
KKT_FALLBACK = 1e-4

#: Central-difference step of the certificate, in u [-].
CERT_STEP = 1e-6

#: Steps of the certificate's kink test, in u [-]: ρ is a minimum over sampled
#: frequencies, so its one-sided slopes also disagree where the sample holding
#: the minimum changes (free-α structures: a ripple of ~2e-10, 1 % of a slope at
#: 1e-6); a kink is where they disagree at every step, at the last by more than
#: ``RIPPLE`` / step too.
CERT_STEPS = (CERT_STEP, 1e-4)

#: Largest change of ρ taken for its sampling's ripple in the kink test [-]
#: (40× the largest measured, 2.4e-10 on msd-free-alpha; affine structures: 1e-15).
RIPPLE = 1e-8

#: (step, ripple) of each look of the kink test: the first as before the ripple was known.
_KINK_LOOKS = tuple(zip(CERT_STEPS, (0.0, RIPPLE)))

#: Radii of the trust-region check at a kink of ρ, in u [-].
RADII = (1e-4, 1e-3)


@dataclass
class Certificate:
    """The stated optimality of a level's design.

    Attributes
    ----------
    kind : str
        ``"kkt"`` (ρ smooth at the design) or ``"trust_region"`` (a kink of
        ρ: the one-sided differences disagree), ``""`` when not computed.
    residual : float
        ``"kkt"``: the KKT residual [-]; ``"trust_region"``: the largest
        decrease of C, / max(1, |C|), over the verified feasible designs
        sampled at the radii ``RADII`` around it (0: none is cheaper) [-].
    """

    kind: str = ""
    residual: float = math.nan


class _Functions:
    """C(θ) and ρ(θ) − ε with forward-difference gradients in u (cached per point).

    A value alone (SLSQP's line search asks for many) costs one design; a
    gradient the n_p neighbours more, with the point itself when its value is
    not known yet, in one evaluator batch.  (A design's numbers do not depend
    on the batch it is evaluated in.)
    """

    def __init__(self, ev, theta0: np.ndarray, scale: np.ndarray, epsilon: float, h: float) -> None:
        self.ev, self.theta0, self.scale, self.epsilon, self.h = ev, theta0, scale, epsilon, h
        self.values: dict[bytes, tuple] = {}
        self.grads: dict[bytes, tuple] = {}
        self.n = theta0.size

    def _metrics(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r = self.ev.evaluate(pts)
        # an unstable design has no ρ: a clear violation for SLSQP
        rho = np.where(r["stable"], np.nan_to_num(r["vector_margin"], nan=-1.0), -1.0) - self.epsilon
        return np.asarray(r["transparency_cost"], dtype=float), rho

    def value(self, u: np.ndarray) -> tuple:
        """(C, ρ − ε) at u."""
        key = np.asarray(u, dtype=float).tobytes()
        if key not in self.values:
            c, rho = self._metrics((self.theta0 + self.scale * u)[None, :])
            self.values[key] = (c[0], rho[0])
        return self.values[key]

    def grad(self, u: np.ndarray) -> tuple:
        """(∇C, ∇ρ) at u, forward differences of step ``h``."""
        key = np.asarray(u, dtype=float).tobytes()
        if key not in self.grads:
            steps = u + self.h * np.eye(self.n)
            if key in self.values:
                c0, r0 = self.values[key]
                c, rho = self._metrics(self.theta0 + self.scale * steps)
            else:
                c, rho = self._metrics(self.theta0 + self.scale * np.vstack([u, steps]))
                c0, r0 = self.values[key] = (c[0], rho[0])
                c, rho = c[1:], rho[1:]
            self.grads[key] = ((c - c0) / self.h, (rho - r0) / self.h)
        return self.grads[key]


def _scale(theta: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """D_j = |θ_j|, the parameter's range where θ_j = 0."""
    span = np.maximum(bounds[:, 1] - bounds[:, 0], 1e-12)
    return np.where(np.abs(theta) > 0, np.abs(theta), span)


def _ring(n: int) -> np.ndarray:
    """Unit directions of the trust-region samples: 32 on the circle for n = 2, else ±e_j and 16 n quasi-random ones."""
    if n == 1:
        return np.array([[1.0], [-1.0]])
    if n == 2:
        a = np.linspace(0.0, 2.0 * np.pi, 32, endpoint=False)
        return np.column_stack([np.cos(a), np.sin(a)])
    d = np.random.default_rng(0).standard_normal((16 * n, n))
    d = np.vstack([np.eye(n), -np.eye(n), d])
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _feasible(r, epsilon: float, rho_tol: float) -> np.ndarray:
    return r["stable"] & (np.nan_to_num(r["vector_margin"], nan=-1.0) >= epsilon - rho_tol)


def _stencil(ev, theta, scale, bounds, h):
    """C, ρ at θ and θ ± h D e_j (one batch), and the steps in u actually taken (clipped to the bounds)."""
    n = theta.size
    pts = np.clip(theta + np.vstack([np.zeros(n), h * np.eye(n), -h * np.eye(n)]) * scale, bounds[:, 0], bounds[:, 1])
    r = ev.evaluate(pts)
    du_p = (pts[1 : n + 1] - theta).diagonal() / scale
    du_m = (theta - pts[n + 1 :]).diagonal() / scale
    return r, du_p, du_m


def _kink(rho, du_p, du_m, ripple: float) -> bool:
    """One-sided slopes of ρ (stencil values ``rho``) that disagree by more than 0.1 % and ``ripple``/step somewhere."""
    n = du_p.size
    with np.errstate(divide="ignore", invalid="ignore"):
        gr_p = np.where(du_p > 0, (rho[1 : n + 1] - rho[0]) / du_p, np.nan)
        gr_m = np.where(du_m > 0, (rho[0] - rho[n + 1 :]) / du_m, np.nan)
        tol = 1e-3 * (np.abs(gr_p) + np.abs(gr_m) + 1e-9) + ripple / np.minimum(du_p, du_m)
    both = np.isfinite(gr_p) & np.isfinite(gr_m)
    return bool(np.any(np.abs(gr_p - gr_m)[both] > tol[both]))


def certify(solver, theta, epsilon: float) -> Certificate:
    """The :class:`Certificate` of design ``theta`` at level ``epsilon`` (one or two evaluator batches)."""
    theta = np.asarray(theta, dtype=float)
    bounds = np.asarray(solver.bounds, dtype=float)
    n = theta.size
    scale = _scale(theta, bounds)
    for h, ripple in _KINK_LOOKS:
        r, du_p, du_m = _stencil(solver.ev, theta, scale, bounds, h)
        if not np.all(r["stable"]) or np.any(du_p + du_m <= 0):
            return _trust_region(solver, theta, epsilon, scale, bounds)
        c, rho = np.asarray(r["transparency_cost"], float), np.asarray(r["vector_margin"], float)
        active = rho[0] - epsilon <= ACTIVE_TOL
        if not (active and _kink(rho, du_p, du_m, ripple)):
            break
    else:
        # (one-sided slopes that disagree at every step: a kink, not the sampling's ripple)
        return _trust_region(solver, theta, epsilon, scale, bounds)
    du = du_p + du_m
    g_c = (c[1 : n + 1] - c[n + 1 :]) / du
    g_r = (rho[1 : n + 1] - rho[n + 1 :]) / du
    lam = max(0.0, float(g_c @ g_r) / float(g_r @ g_r)) if active and g_r @ g_r > 0 else 0.0
    res = g_c - lam * g_r
    # an active bound holds the components that point out of the box
    tol = 1e-9 * np.maximum(bounds[:, 1] - bounds[:, 0], 1.0)
    res = np.where(((theta - bounds[:, 0] <= tol) & (res > 0)) | ((bounds[:, 1] - theta <= tol) & (res < 0)), 0.0, res)
    return Certificate("kkt", float(np.linalg.norm(res)) / max(1.0, abs(float(c[0]))))


def _cheaper(solver, pts: np.ndarray, c0: float) -> np.ndarray:
    """Indices of the designs ``pts`` that may cost less than ``c0``: C alone, without ρ, is cheap.

    (By :meth:`EpsilonSolver.costs`, which for free-α designs may differ from
    the evaluator's C in the last bits: a margin of 1e-12 · max(1, |c0|) keeps
    every design the evaluator would find cheaper.)
    """
    return np.flatnonzero(solver.costs(pts) < c0 + 1e-12 * max(1.0, abs(c0)))


def _trust_region(solver, theta, epsilon, scale, bounds, radii=RADII) -> Certificate:
    """The trust-region check: the largest relative decrease of C among feasible samples at ``radii`` (one batch).

    Only the samples that may be cheaper are verified (:func:`_cheaper`): the others cannot decrease C.
    """
    ring = _ring(theta.size)
    pts = np.vstack([theta] + [np.clip(theta + rad * ring * scale, bounds[:, 0], bounds[:, 1]) for rad in radii])
    c_theta = float(solver.cost(theta))
    keep = np.concatenate([[0], 1 + _cheaper(solver, pts[1:], c_theta)])
    r = solver.ev.evaluate(pts[keep])
    c = np.asarray(r["transparency_cost"], float)
    ok = _feasible(r, epsilon, 0.0)
    ok[0] = False
    gain = float(np.max(c[0] - c[ok], initial=0.0))
    return Certificate("trust_region", max(gain, 0.0) / max(1.0, abs(float(c[0]))))


def _pattern_search(solver, theta, c0, epsilon, bounds, max_iter: int = 60):
    """Descend at a kink of ρ by sampled trust regions: move to the cheapest feasible sample, else shrink (δ 1e-2 → 1e-6)."""
    rad, ring = 1e-2, _ring(theta.size)
    for _ in range(max_iter):
        if rad < 1e-6:
            break
        scale = _scale(theta, bounds)
        pts = np.clip(theta + rad * ring * scale, bounds[:, 0], bounds[:, 1])
        pts = pts[_cheaper(solver, pts, c0)]  # (the others cannot be taken)
        if not pts.shape[0]:
            rad /= 4.0
            continue
        r = solver.ev.evaluate(pts)
        ok = _feasible(r, epsilon, 0.0) & (r["transparency_cost"] < c0)
        if ok.any():
            k = int(np.flatnonzero(ok)[np.argmin(r["transparency_cost"][ok])])
            if solver.meets_constraints(pts[k]):
                theta, c0 = pts[k], float(r["transparency_cost"][k])
                continue
        rad /= 4.0
    return theta


def _slsqp(solver, theta0, epsilon, bounds, max_iter):
    """SLSQP on the evaluator's C and ρ from ``theta0`` (see the module docstring); the end point."""
    scale = _scale(theta0, bounds)
    fn = _Functions(solver.ev, theta0, scale, epsilon, POLISH_STEP)
    box = list(zip((bounds[:, 0] - theta0) / scale, (bounds[:, 1] - theta0) / scale))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        out = minimize(lambda u: fn.value(u)[0], np.zeros(theta0.size), jac=lambda u: fn.grad(u)[0], method="SLSQP",
                       bounds=box, constraints=[{"type": "ineq", "fun": lambda u: fn.value(u)[1],
                                                 "jac": lambda u: fn.grad(u)[1]}],
                       options={"ftol": 1e-12, "maxiter": max_iter})
    return np.clip(theta0 + scale * out.x, bounds[:, 0], bounds[:, 1])


def polish_level(solver, res: LevelResult, starts=(), max_iter: int = 30) -> LevelResult:
    """``res`` polished to a local optimum of C on ρ = ε, from its design or a cheaper feasible one of ``starts``.

    A smooth design whose KKT residual is above ``KKT_TOL`` is polished by
    SLSQP, one at a kink of ρ (or where SLSQP leaves a residual above
    ``KKT_FALLBACK``) by a sampled trust-region search; then its
    :class:`Certificate` is stated.

    Parameters
    ----------
    solver : EpsilonSolver
        Its evaluator, bounds, ``rho_tol`` and further constraints.
    res : LevelResult
        A level's result; returned as is when it failed.
    starts : sequence of array_like
        Further designs to start from when verified feasible and cheaper at
        this level (e.g. the polished design of the level above).
    max_iter : int
        SLSQP iterations.

    Returns
    -------
    LevelResult
        ``res`` itself, its design replaced by the polished one when that is
        verified and cheaper, ``certificate`` and ``optimality_residual``
        set; ``solve_time_s`` and ``iterations`` are unchanged (the polish
        solves no convex subproblem).
    """
    if not res.success:
        return res
    eps = float(res.epsilon)
    ev, bounds = solver.ev, np.asarray(solver.bounds, dtype=float)
    starts = [np.asarray(s, dtype=float) for s in starts if s is not None and np.all(np.isfinite(s))]
    if starts:
        r = ev.evaluate(np.array(starts))
        for k in np.flatnonzero(_feasible(r, eps, solver.rho_tol)):
            if r["transparency_cost"][k] < res.transparency_cost and solver.meets_constraints(starts[k]):
                _accept(res, starts[k], r, k)
    cert = certify(solver, res.theta, eps)
    if cert.residual <= (KKT_TOL if cert.kind == "kkt" else 0.0):
        # (a trust-region check that finds nothing cheaper needs no search)
        res.certificate, res.optimality_residual = cert.kind, cert.residual
        return res
    theta0 = np.asarray(res.theta, dtype=float)
    if cert.kind == "kkt":
        _try(solver, res, _slsqp(solver, theta0, eps, bounds, max_iter))
        cert = certify(solver, res.theta, eps)
    if cert.kind == "trust_region" or cert.residual > KKT_FALLBACK:
        # SLSQP stalled: a kink of ρ too close for the stencil to see, or no
        # stationary point of one smooth ρ; the sampled check then speaks
        _try(solver, res, _pattern_search(solver, np.asarray(res.theta, dtype=float), res.transparency_cost, eps, bounds))
        scale = _scale(res.theta, bounds)
        cert = _trust_region(solver, np.asarray(res.theta, dtype=float), eps, scale, bounds)
    res.certificate, res.optimality_residual = cert.kind, cert.residual
    return res


def _try(solver, res: LevelResult, theta) -> None:
    """Take design ``theta`` into ``res`` when it is verified feasible, cheaper, and meets the further constraints."""
    if theta is None or np.array_equal(theta, res.theta):
        return
    r = solver.ev.evaluate(np.asarray(theta, dtype=float)[None, :])
    if (_feasible(r, float(res.epsilon), solver.rho_tol)[0] and float(r["transparency_cost"][0]) < res.transparency_cost
            and solver.meets_constraints(theta)):
        _accept(res, theta, r, 0)


def _accept(res: LevelResult, theta, r, k: int) -> None:
    res.theta = np.array(theta, dtype=float)
    res.transparency_cost, res.vector_margin = float(r["transparency_cost"][k]), float(r["vector_margin"][k])
    res.stable = True
