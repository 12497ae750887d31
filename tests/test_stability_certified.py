"""The argument-principle stability test against independent references.

* Matignon's theorem on commensurate-order loops: FOAC with α = p/q and the
  delay replaced by a Padé approximant.  The SAME rational plant goes into
  :class:`DesignEvaluator` and into the reference, so the comparison is exact.
  With λ = s^(1/q) (principal branch), Z_c = m_F λ^p + b_F and
  Z_eq = (m_eq λ^(2q) + b_eq λ^q + k_eq)/λ^q, the characteristic equation
  1 + P Z_eq / Z_c = 0 times λ^q D(λ^q) is the polynomial

      Q(λ) = (m_F λ^p + b_F) D(λ^q) λ^q + N(λ^q) (m_eq λ^(2q) + b_eq λ^q + k_eq)

  (without the λ^q factors when k_eq = 0).  The loop is stable iff every root
  on the principal sheet, |arg λ| < π/q, has |arg λ| > π/(2q).  Cases whose
  closest root is within :data:`BOUNDARY_SKIP` rad of π/(2q) are skipped.
* A time-domain simulation of integer-order loops (bounded vs growing).
* An open-loop unstable plant that feedback stabilises (P_ol counted).
* Designs on the D-decomposition boundary are never reported stable with a margin.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.linalg import expm, matrix_balance
from scipy.signal import tf2ss

import robust_phri as rp
from robust_phri.model.loop import DelayedTransferFunction, Plant
from robust_phri.methods.metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from robust_phri.methods.scan import stability_boundary
from robust_phri.model.structures import FOAC, IOAC

from conftest import paper_dict

#: Cases whose closest principal-sheet root λ has | |arg λ| − π/(2q) | below this [rad]
#: are too close to the stability boundary to be compared, and skipped.
BOUNDARY_SKIP = 0.01
#: Frequency grid of the cross-checks: wide enough that |L| has settled at both ends.
GRID = FrequencyGrid(1e-3, 1e5, 100)
#: |s| of closed-loop poles that the contour of GRID can see: outside its indentation
#: (2× the radius) and below its last frequency [rad/s]
S_RANGE = (2 * GRID.omega()[0], GRID.omega()[-1])
TRANSPARENCY = TransparencySettings()
STATS: Counter = Counter()
ORDERS = [(1, 2), (1, 3), (2, 3), (1, 1), (3, 2)]
MATIGNON_EXAMPLES = int(__import__("os").environ.get("RP_MATIGNON_EXAMPLES", 400))


# ----------------------------------------------------------------- references
def pade(delay: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, n) Padé approximant of e^(−T s): numerator, denominator (highest power first)."""
    if delay == 0:
        return np.array([1.0]), np.array([1.0])
    k = np.arange(n + 1)
    c = np.array([math.factorial(2 * n - j) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(j)
                                                                   * math.factorial(n - j)) for j in k])
    num = c * (-delay) ** k
    den = c * delay ** k
    return num[::-1], den[::-1]


def rational_plant(wn: float, zeta: float, delay: float, wf: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    pn, pd = pade(delay, order)
    num = np.polymul([wn * wn], np.polymul([wf], pn))
    den = np.polymul([1.0, 2 * zeta * wn, wn * wn], np.polymul([1.0, wf], pd))
    return num, den


def in_lambda(c: np.ndarray, q: int) -> np.ndarray:
    """Coefficients of A(λ^q), given A(s) (highest power first)."""
    deg = len(c) - 1
    out = np.zeros(q * deg + 1)
    out[:: q] = c
    return out


def characteristic(num, den, m_f, b_f, p, q, corner) -> np.ndarray:
    m_e, b_e, k_e = corner
    zc = np.zeros(p + 1)
    zc[0], zc[-1] = m_f, b_f  # m_F λ^p + b_F
    if p == 0:
        zc = np.array([m_f + b_f])
    d, n = in_lambda(den, q), in_lambda(num, q)
    lam_q = np.zeros(q + 1)
    lam_q[0] = 1.0
    if k_e > 0:
        zeq = in_lambda(np.array([m_e, b_e, k_e]), q)
        return np.polyadd(np.polymul(np.polymul(zc, d), lam_q), np.polymul(n, zeq))
    zeq = in_lambda(np.array([m_e, b_e]), q)
    return np.polyadd(np.polymul(zc, d), np.polymul(n, zeq))


def matignon_margin(poly: np.ndarray, q: int, s_range: tuple[float, float] = (0.0, math.inf)) -> float:
    """min over principal-sheet roots of |arg λ| − π/(2q) (> 0: stable); +inf without such roots.

    NaN when a principal-sheet root that is unstable (or within BOUNDARY_SKIP of it) has
    |s| = |λ|^q outside ``s_range``: inside the contour's indentation around 0 or beyond its
    last frequency, where no sampled test can see it.
    """
    poly = np.trim_zeros(poly, "f")
    n = len(poly) - 1
    assert poly[-1] != 0, "a root at λ = 0"
    # balance the coefficients: λ = c μ, c the geometric mean of the root radii
    c = (abs(poly[-1]) / abs(poly[0])) ** (1.0 / n)
    scaled = poly * c ** np.arange(n, -1, -1)
    lam = c * np.roots(scaled / np.max(np.abs(scaled)))
    # polish (Newton, two steps) against the unscaled polynomial
    dpoly = np.polyder(poly)
    for _ in range(2):
        with np.errstate(all="ignore"):
            step = np.polyval(poly, lam) / np.polyval(dpoly, lam)
        lam = np.where(np.isfinite(step) & (np.abs(step) < 1e-3 * np.abs(lam)), lam - step, lam)
    arg = np.abs(np.angle(lam))
    sheet = arg < math.pi / q
    if not sheet.any():
        return math.inf
    margin = arg[sheet] - math.pi / (2 * q)
    radius = np.abs(lam[sheet]) ** q
    unseen = (radius < s_range[0]) | (radius > s_range[1])
    if np.any(unseen & (margin < BOUNDARY_SKIP)):
        return math.nan
    return float(margin[~unseen].min(initial=math.inf))


def _structure(p, q):
    return IOAC() if (p, q) == (1, 1) and STATS["ioac_toggle"] % 2 else FOAC(alpha=p / q)


# ------------------------------------------------------------ Matignon cross-check
@settings(max_examples=MATIGNON_EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(
    order=st.sampled_from(ORDERS),
    log_m=st.floats(math.log(0.05), math.log(200.0)),
    log_b=st.floats(math.log(0.01), math.log(500.0)),
    m_e=st.floats(0.0, 5.0),
    b_e=st.floats(0.0, 41.0),
    k_e=st.one_of(st.just(0.0), st.floats(0.1, 3000.0)),
    wn=st.floats(10.0, 60.0),
    zeta=st.floats(0.2, 1.0),
    delay=st.one_of(st.just(0.0), st.floats(0.002, 0.03)),
    n_pade=st.sampled_from([6, 8, 10]),
)
def test_argument_principle_matches_matignon(order, log_m, log_b, m_e, b_e, k_e, wn, zeta, delay, n_pade):
    p, q = order
    m_f, b_f = math.exp(log_m), math.exp(log_b)
    corner = (m_e, b_e, k_e)
    if m_e == 0 and b_e == 0 and k_e == 0:
        return
    num, den = rational_plant(wn, zeta, delay, 207.0, n_pade)
    margin = matignon_margin(characteristic(num, den, m_f, b_f, p, q, corner), q, S_RANGE)
    if math.isnan(margin):  # a closed-loop pole that the contour cannot see
        STATS["skipped_unseen"] += 1
        return
    if abs(margin) < BOUNDARY_SKIP:
        STATS["skipped"] += 1
        return
    truth = margin > 0
    plant = Plant(DelayedTransferFunction(tuple(num), tuple(den), 0.0), DelayedTransferFunction((1.0,), (1.0,), 0.0))
    STATS["ioac_toggle"] += 1
    struct = _structure(p, q)
    c = np.array([corner])
    got = []
    for use_kernel in (True, False):
        ev = DesignEvaluator(struct, plant, c, c, GRID, TRANSPARENCY, use_kernel=use_kernel)
        r = ev.evaluate(np.array([[m_f, b_f]]))
        got.append((bool(r["stable"][0]), bool(r["marginal"][0])))
    STATS["checked"] += 1
    STATS["stable" if truth else "unstable"] += 1
    ok = all(s == truth for s, _ in got)
    if not ok:
        STATS["disagreements"] += 1
    assert ok, (f"alpha={p}/{q} ({type(struct).__name__}) m_F={m_f!r} b_F={b_f!r} corner={corner} wn={wn!r} "
                f"zeta={zeta!r} delay={delay!r} pade={n_pade}: Matignon margin {margin:.4g} rad "
                f"(stable={truth}), argument principle (kernel, numpy) = {got} (stable, marginal)")


def test_matignon_reference_itself():
    """The reference on loops with known roots: α = 1 is the ordinary Hurwitz test; α = 1/2 by hand."""
    # α = 1, P = 1, corner (0, b_e, 0): Q = m s + b + b_e, root −(b + b_e)/m: stable
    assert matignon_margin(characteristic(np.array([1.0]), np.array([1.0]), 2.0, 3.0, 1, 1, (0, 1.0, 0)), 1) > 0
    # α = 1/2, P = 1, corner (0, b_e, 0): Q = m λ + b + b_e, λ = −(b + b_e)/m has arg π ≥ π/q: off the sheet
    assert matignon_margin(characteristic(np.array([1.0]), np.array([1.0]), 2.0, 3.0, 1, 2, (0, 1.0, 0)), 2) == math.inf
    # α = 1/2, P = −1 (b_e ... ): Q = m λ + b − b_e with b_e > b: root on the positive real axis: unstable
    assert matignon_margin(characteristic(np.array([-1.0]), np.array([1.0]), 2.0, 3.0, 1, 2, (0, 5.0, 0)), 2) < 0


# --------------------------------------------------------- time-domain simulation
def _closed_loop_matrix(num, den, m_f, b_f, corner):
    """State matrix of e = −y, v = P e, y = K v with K = Y Z_eq = (m_e s² + b_e s + k_e)/(m_F s² + b_F s)."""
    a_p, b_p, c_p, d_p = tf2ss(num, den)
    assert np.allclose(d_p, 0)
    m_e, b_e, k_e = corner
    a_k, b_k, c_k, d_k = tf2ss([m_e, b_e, k_e], [m_f, b_f, 0.0])
    top = np.hstack([a_p - b_p @ d_k @ c_p, -b_p @ c_k])
    bot = np.hstack([b_k @ c_p, a_k])
    # balance (a diagonal similarity, same dynamics): the companion form of the Padé-approximated
    # plant is badly scaled
    a_bal, _ = matrix_balance(np.vstack([top, bot]), permute=False)
    return a_bal


SIM_CASES = [
    # (m_F, b_F, corner, delay): integer order (IOAC), k_e > 0
    (3.2, 90.0, (5.0, 41.0, 600.0), 0.0152),
    (6.0, 74.0, (0.0, 0.0, 600.0), 0.0152),
    (20.0, 200.0, (5.0, 0.0, 1210.0), 0.0152),
    (0.2, 5.0, (5.0, 41.0, 1610.0), 0.0152),
    (0.5, 2.0, (0.0, 41.0, 600.0), 0.0152),
    (1.0, 10.0, (5.0, 0.0, 3000.0), 0.03),
]


@pytest.mark.parametrize("m_f,b_f,corner,delay", SIM_CASES)
def test_argument_principle_matches_simulation(m_f, b_f, corner, delay):
    num, den = rational_plant(30.27, 0.6674, delay, 207.0, 8)
    a = _closed_loop_matrix(num, den, m_f, b_f, corner)
    x = np.random.default_rng(0).standard_normal(a.shape[0])
    # x(t + dt) = expm(A dt) x(t): the exact zero-input response, sampled every millisecond for 10 s
    dt, n = 1e-3, 10_000
    phi = expm(a * dt)
    norm = np.empty(n + 1)
    norm[0] = np.linalg.norm(x)
    for i in range(1, n + 1):
        x = phi @ x
        norm[i] = np.linalg.norm(x)
        if norm[i] > 1e8 * norm[0]:
            norm = norm[: i + 1]
            break
    early, late = norm[:2000].max(), norm[-2000:].max()
    if norm.size < n + 1 or late > 1e3 * early:
        simulated = False
    elif late < 1e-3 * early:
        simulated = True
    else:
        pytest.fail(f"simulation undecided: early {early:.3g}, late {late:.3g}")
    plant = Plant(DelayedTransferFunction(tuple(num), tuple(den), 0.0), DelayedTransferFunction((1.0,), (1.0,), 0.0))
    c = np.array([corner])
    r = DesignEvaluator(IOAC(), plant, c, c, GRID, TRANSPARENCY).evaluate(np.array([[m_f, b_f]]))
    STATS["simulated"] += 1
    assert bool(r["stable"][0]) == simulated, (m_f, b_f, corner, early, late, r)
    SIM_VERDICTS.add(simulated)


SIM_VERDICTS: set = set()


def test_simulation_cases_cover_both_verdicts():
    assert SIM_VERDICTS == {True, False} or not SIM_VERDICTS


# ------------------------------------------------------- open-loop unstable plant
def _unstable_plant_problem(den, b_f: float, h_den=(1.0,), h_num=(1.0,)):
    """G = 100/den(s) with right-half-plane poles; scenario without the zero corner (m_eq, b_eq in [1, 2])."""
    d = {
        "problem": {"name": "unstable-plant"},
        "plant": {"G": {"num": [100.0], "den": list(den)}, "H": {"num": list(h_num), "den": list(h_den)}},
        "scenarios": {"S": {"m_eq": [1.0, 2.0], "b_eq": [1.0, 2.0], "k_eq": [0.0, 0.0]}},
        "robustness": {"scenario": "S", "k_eq": 0.0, "f_min_hz": 1e-3, "f_max_hz": 1e4},
        "transparency": {"z_ref": 1.0},
        "selection": {"stiffness": 100.0},  # no stiff corner to derive the k_e of omega_c from
        "structures": {"ioac": {"m_F": {"lower": 1.0, "upper": 1.0}, "b_F": {"lower": b_f, "upper": b_f}}},
    }
    return rp.parse_problem(d, source="unstable-plant")


def _closed_loop_worst_real_part(pb, b_f):
    """Largest real part of the roots of (s + b_F) den_P + num_P (m_e s + b_e) over the corners (m_F = 1)."""
    num = np.polymul(pb.plant.G.num, pb.plant.H.num)
    den = np.polymul(pb.plant.G.den, pb.plant.H.den)
    worst = -np.inf
    for m_e, b_e, _ in pb.stability_corners():
        char = np.polyadd(np.polymul([1.0, b_f], den), np.polymul(num, [m_e, b_e]))
        worst = max(worst, np.roots(char).real.max())
    return worst


@pytest.mark.parametrize("b_f,expect", [(10.0, True), (300.0, False), (2.0, False)])
def test_open_loop_unstable_plant(b_f, expect):
    """G = 100/((s − 1)(s − 2)): two RHP poles, which the feedback of b_F = 10 stabilises at every corner."""
    pb = _unstable_plant_problem([1.0, -3.0, 2.0], b_f)
    assert pb.plant.rhp_poles() == 2
    assert (_closed_loop_worst_real_part(pb, b_f) < 0) == expect
    e = rp.evaluate(pb, "ioac", {"m_F": 1.0, "b_F": b_f})
    assert e.stable == expect and not e.marginal
    if expect:
        assert e.vector_margin > 0


def test_open_loop_unstable_plant_odd_pole_count():
    """G = 100/(s − 1): one RHP pole; b_F = 20 stabilises (roots checked), f(ε) < 0 on the real axis."""
    pb = _unstable_plant_problem([1.0, -1.0], 20.0, h_num=(200.0,), h_den=(1.0, 200.0))
    assert pb.plant.rhp_poles() == 1
    assert _closed_loop_worst_real_part(pb, 20.0) < 0
    e = rp.evaluate(pb, "ioac", {"m_F": 1.0, "b_F": 20.0})
    assert e.stable


# ------------------------------------------------------------ boundary designs
@pytest.fixture(scope="module")
def s2_boundary():
    d = paper_dict()
    for sid in d["structures"]:
        d["structures"][sid]["m_F"]["step"] = 10.0
        d["structures"][sid]["b_F"]["step"] = 50.0
    pb = rp.parse_problem(d, source="boundary")
    return pb, stability_boundary(pb, "ioac", 1210.0, points_per_decade=100)


def test_boundary_designs_are_not_stable_with_margin(s2_boundary):
    """On the D-decomposition curve (a pole on the imaginary axis at one corner, ρ → 0)."""
    pb, bd = s2_boundary
    assert len(bd) >= 5
    spec = pb.structure("ioac")
    corners = pb.scenarios["S2"].corners_at_stiffness(1210.0)
    ev = DesignEvaluator(spec.structure, pb.plant, corners, corners, pb.robustness.grid, pb.transparency)
    theta = bd[list(spec.param_names)].to_numpy()
    r = ev.evaluate(theta)
    stable = r["stable"]
    rho = r["min_return_difference"]
    # ρ of a boundary point is ~0 (the pole is on the axis), so "stable with ρ > 0" is impossible
    assert np.all(rho < 1e-3), rho.max()
    assert not np.any(stable & (rho > 1e-6)), theta[stable & (rho > 1e-6)]
    STATS["boundary_points"] += len(theta)
    STATS["boundary_stable"] += int(stable.sum())


def test_zz_summary(capsys):
    with capsys.disabled():
        print(f"\n[stability cross-checks] Matignon: {STATS['checked']} randomised loops compared "
              f"({STATS['stable']} stable, {STATS['unstable']} unstable), {STATS['disagreements']} disagreements; "
              f"skipped: {STATS['skipped']} within {BOUNDARY_SKIP} rad of the boundary, {STATS['skipped_unseen']} "
              f"with a pole outside |s| in [{S_RANGE[0]:.3g}, {S_RANGE[1]:.3g}]; simulation: {STATS['simulated']} "
              f"loops; boundary: {STATS['boundary_points']} points, {STATS['boundary_stable']} reported stable")
    assert STATS["disagreements"] == 0


def test_zero_impedance_corner_with_unstable_plant_is_unstable():
    """At Z_eq ≡ 0 there is no feedback: an open-loop-unstable plant makes that corner unstable."""
    pb = _unstable_plant_problem([1.0, -3.0, 2.0], 50.0)
    ev = pb.evaluator("ioac")
    ev0 = rp.DesignEvaluator(ev.structure, pb.plant, pb.robustness_corners(), np.zeros((1, 3)),
                             pb.robustness.grid, pb.transparency)
    r = ev0.evaluate(np.array([[1.0, 50.0]]))
    assert not r["stable"][0] and not r["marginal"][0] and r["rhp_poles"][0] == 2
