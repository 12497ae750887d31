"""Right-half-plane zeros of Z_c (open-loop RHP poles of Y) and the stability verdicts they change.

* The counts of every built-in structure against polynomial roots (α = p/q:
  roots of m λ^p + b in λ = s^(1/q)), and the numerical default of the base
  class (argument principle on Z_c) against the analytic counts.
* Closed-loop cross-check (independent of the contour): random designs with
  negative, tiny (1e-9) and huge (1e6) parameters for ioac, foac (α = 1/2,
  1/3, 2/3, 3/2), foac-free-alpha and msd on three plants (the paper's, the
  contact robot of issue 13, an open-loop unstable one), the delay replaced
  by a Padé approximant in both the evaluator and the reference (Matignon's
  theorem on λ = s^(1/q), see tests/test_stability_certified.py).
* The case of issue 13: IOAC m_F = −1, b_F = 20 on the paper problem is not stable.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

import robust_phri as rp
from robust_phri.model.loop import DelayedTransferFunction, Plant
from robust_phri.methods.metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from robust_phri.methods.problem import ProblemError
from robust_phri.model.structures import FOAC, IOAC, FOACFreeAlpha, MassSpringDamper, Parameter, Structure
from robust_phri.model.structures.foac import power_law_rhp_zeros

from conftest import paper_dict
from test_stability_certified import BOUNDARY_SKIP, in_lambda, matignon_margin, pade

GRID = FrequencyGrid(1e-3, 1e5, 60)
S_RANGE = (2 * GRID.omega()[0], GRID.omega()[-1])
TRANSPARENCY = TransparencySettings()
STATS: Counter = Counter()


# ------------------------------------------------------------- counts vs roots
def _roots_count(poly_lambda: np.ndarray, q: int) -> int:
    """RHP zeros (in s = λ^q) of a polynomial in λ: principal-sheet roots with |arg λ| < π/(2q); −1 on the axis."""
    poly = np.trim_zeros(np.asarray(poly_lambda, dtype=float), "f")
    if poly.size == 0 or poly[-1] == 0:
        return -1  # a root at s = 0 (or Z_c ≡ 0)
    lam = np.roots(poly)
    arg = np.abs(np.angle(lam))
    sheet = arg < math.pi / q - 1e-12
    if np.any(sheet & (np.abs(arg - math.pi / (2 * q)) < 1e-15)):
        return -1
    return int(np.sum(sheet & (arg < math.pi / (2 * q))))


def _values(rng, n: int, extreme: float = 0.15, negative: float = 0.3, zero: float = 0.0) -> np.ndarray:
    """Moderate log-uniform magnitudes, some 1e-9 or 1e6, some negative, some 0."""
    v = np.exp(rng.uniform(math.log(0.05), math.log(200.0), n))
    u = rng.uniform(size=n)
    v = np.where(u < extreme / 2, 1e-9, np.where(u < extreme, 1e6, v))
    v = np.where(rng.uniform(size=n) < negative, -v, v)
    return np.where(rng.uniform(size=n) < zero, 0.0, v)


@pytest.mark.parametrize("p,q", [(1, 1), (1, 2), (1, 3), (2, 3), (3, 2), (19, 10)])
def test_power_law_counts_match_roots(p, q):
    rng = np.random.default_rng(p * 10 + q)
    m, b = _values(rng, 300, zero=0.05), _values(rng, 300, zero=0.05)
    got = power_law_rhp_zeros(m, b, p / q)
    zc = np.zeros((300, p + 1))
    zc[:, 0], zc[:, -1] = m, b
    # b_F = 0: the zero at s = 0 is outside the open half-plane (the indentation passes it); Z_c ≡ 0: −1
    want = np.array([_roots_count(row, q) if row[-1] != 0 else (-1 if row[0] == 0 else 0) for row in zc])
    np.testing.assert_array_equal(got, want)
    assert {0, 1} <= set(got)
    # FOAC, IOAC and foac-free-alpha use it
    theta = np.column_stack([m, b])
    struct = IOAC() if (p, q) == (1, 1) else FOAC(alpha=p / q)
    np.testing.assert_array_equal(struct.rhp_impedance_zeros(theta), want)
    np.testing.assert_array_equal(FOACFreeAlpha().rhp_impedance_zeros(np.column_stack([theta, np.full(300, p / q)])), want)


def test_msd_counts_match_roots():
    rng = np.random.default_rng(11)
    theta = np.column_stack([_values(rng, 400, zero=0.1), _values(rng, 400, zero=0.1), _values(rng, 400, zero=0.2)])
    got = MassSpringDamper().rhp_impedance_zeros(theta)
    # Z_c = (m s² + b s + k)/s: zeros of the numerator, or of m s + b when k = 0
    # (k = b = 0: Z_c = m s, its zero at s = 0 is outside the open half-plane)
    want = np.array([_roots_count([m, b, k] if k != 0 else [m, b], 1) if (m, b) != (0, 0) and (k, b) != (0, 0)
                     else 0 for m, b, k in theta])
    np.testing.assert_array_equal(got, want)
    assert {0, 1, 2, -1} <= set(got)
    # the existing Routh cases, and the imaginary-axis pair ±j (m = 1, b = 0, k = 1): marginal
    np.testing.assert_array_equal(
        MassSpringDamper().rhp_impedance_zeros([[1, 3, 2], [1, -3, 2], [1, 1, -2], [-1, 1, 2], [1, 0, 1], [0, 0, -5]]),
        [0, 2, 1, 1, -1, 0])


def test_radii_restrict_the_count():
    # IOAC zero at s = 20 (m = −1, b = 20), FOAC α = 1/2 zero at s = (20)^2 = 400
    assert IOAC().rhp_impedance_zeros([[-1.0, 20.0]], radii=(1.0, 100.0))[0] == 1
    assert IOAC().rhp_impedance_zeros([[-1.0, 20.0]], radii=(30.0, 100.0))[0] == 0
    assert FOAC(alpha=0.5).rhp_impedance_zeros([[-1.0, 20.0]], radii=(1.0, 100.0))[0] == 0
    assert FOAC(alpha=0.5).rhp_impedance_zeros([[-1.0, 20.0]], radii=(1.0, 1000.0))[0] == 1
    assert MassSpringDamper().rhp_impedance_zeros([[1.0, -3.0, 2.0]], radii=(1.5, 10.0))[0] == 1  # zeros 1, 2


class _Generic(Structure):
    """Z_c of a built-in written through ``_impedance`` only, to exercise the numerical default."""

    name = "generic"

    def __init__(self, builtin: Structure) -> None:
        self.builtin = builtin
        self.parameters = builtin.parameters
        self.settings = {}

    def _impedance(self, s, theta):
        return self.builtin.impedance(s, theta)


@pytest.mark.parametrize("builtin", [IOAC(), FOAC(alpha=0.5), FOAC(alpha=1.5), MassSpringDamper()],
                         ids=["ioac", "foac-0.5", "foac-1.5", "msd"])
def test_numerical_default_matches_analytic_counts(builtin):
    rng = np.random.default_rng(7)
    n = 400
    cols = [np.exp(rng.uniform(math.log(0.05), math.log(200.0), n)) * np.where(rng.uniform(size=n) < 0.3, -1, 1)
            for _ in builtin.parameters]
    theta = np.column_stack(cols)
    exact = builtin.rhp_impedance_zeros(theta)
    numeric = _Generic(builtin).rhp_impedance_zeros(theta)
    decided = numeric >= 0
    np.testing.assert_array_equal(numeric[decided], exact[decided])
    assert decided.mean() > 0.8, decided.mean()
    radii = (0.5, 300.0)
    numeric_r = _Generic(builtin).rhp_impedance_zeros(theta, radii=radii)
    exact_r = builtin.rhp_impedance_zeros(theta, radii=radii)
    both = (numeric_r >= 0) & (exact_r >= 0)
    np.testing.assert_array_equal(numeric_r[both], exact_r[both])
    STATS["numeric_counts"] += int(decided.sum())


def test_numerical_default_flags_zeros_on_the_axis():
    # b = 0: zero at s = 0; msd m = 1, b = 0, k = 4: zeros ±2j
    assert _Generic(IOAC()).rhp_impedance_zeros([[2.0, 0.0]])[0] == -1
    assert _Generic(FOAC(alpha=0.5)).rhp_impedance_zeros([[2.0, 0.0]])[0] == -1
    assert _Generic(MassSpringDamper()).rhp_impedance_zeros([[1.0, 0.0, 4.0]])[0] == -1


# ------------------------------------------------------ closed-loop cross-check
def _plants() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(num, den) of P = G H, the delay by an order-6 Padé approximant."""
    out = {}
    pn, pd = pade(0.0152, 6)
    out["paper"] = (np.polymul([30.27**2 * 207.0], pn), np.polymul(np.polymul([1.0, 2 * 0.6674 * 30.27, 30.27**2],
                                                                              [1.0, 207.0]), pd))
    pn, pd = pade(0.003, 6)
    out["contact"] = (np.polymul([5684.89 * 63165.5], pn),
                      np.polymul(np.polymul([1.0, 120.637, 5684.89], [1.0, 355.431, 63165.5]), pd))
    # G = 100/(s − 1), H = 200/(s + 200): one RHP pole that feedback can remove
    out["unstable"] = (np.array([20000.0]), np.polymul([1.0, -1.0], [1.0, 200.0]))
    return out


#: (structure id, α as (p, q) or None for msd)
CASES = [("ioac", (1, 1)), ("foac", (1, 2)), ("foac", (1, 3)), ("foac", (2, 3)), ("foac", (3, 2)),
         ("foac-free-alpha", None), ("msd", (1, 1))]
FFA_ORDERS = [(1, 2), (2, 3), (1, 1), (3, 2)]


def _reference(num, den, zc_num, zc_den, q, corner) -> float:
    """Matignon margin of 1 + P Z_eq / Z_c (> 0 stable), NaN when the contour cannot see the deciding root.

    Z_c = zc_num(λ)/zc_den(λ), Z_eq = (m_e s² + b_e s + k_e)/s, s = λ^q;
    characteristic polynomial D(λ^q) Dz A + N(λ^q) E C, a common factor λ^q
    (Z_c with a pole and Z_eq with a pole at s = 0) divided out.
    """
    m_e, b_e, k_e = corner
    d, n = in_lambda(den, q), in_lambda(num, q)
    lam_q = in_lambda(np.array([1.0, 0.0]), q)
    if m_e == 0 and b_e == 0 and k_e == 0:
        # no feedback: stable iff P and Y are
        if np.any(np.roots(den).real >= 0):
            return -1.0
        count = _roots_count(zc_num, q)
        return math.nan if count < 0 else (1.0 if count == 0 else -1.0)
    if k_e > 0:
        e, dz = in_lambda(np.array([m_e, b_e, k_e]), q), lam_q
    else:
        e, dz = in_lambda(np.array([m_e, b_e]), q), np.array([1.0])
    char = np.polyadd(np.polymul(np.polymul(d, dz), zc_num), np.polymul(np.polymul(n, e), zc_den))
    if len(zc_den) > 1 and len(dz) > 1:
        char = char[:-q]
    char = np.trim_zeros(char, "f")
    if char.size < 2 or char[-1] == 0:
        return math.nan
    return matignon_margin(char, q, S_RANGE)


def _zero_near_axis(zc_num, q, tol: float = 1e-6) -> bool:
    """A principal-sheet zero of Z_c within ``tol`` rad (in arg λ) of the imaginary axis, or at s = 0."""
    poly = np.trim_zeros(np.asarray(zc_num, dtype=float), "f")
    if poly.size < 2:
        return False
    if poly[-1] == 0:
        return True
    arg = np.abs(np.angle(np.roots(poly)))
    return bool(np.any((arg < math.pi / q) & (np.abs(arg - math.pi / (2 * q)) < tol)))


def _zc_polys(sid, theta, pq):
    m, b = theta[0], theta[1]
    if sid == "msd":
        k = theta[2]
        return (np.array([m, b, k]), np.array([1.0, 0.0])) if k != 0 else (np.array([m, b]), np.array([1.0]))
    p, _ = pq
    zc = np.zeros(p + 1)
    zc[0], zc[-1] = m, b
    return zc, np.array([1.0])


def _designs(sid, rng, n):
    m, b = _values(rng, n), _values(rng, n)
    if sid == "msd":
        return np.column_stack([m, b, np.where(rng.uniform(size=n) < 0.2, 0.0, _values(rng, n))]), [(1, 1)] * n
    if sid == "foac-free-alpha":
        orders = [FFA_ORDERS[i] for i in rng.integers(0, len(FFA_ORDERS), n)]
        return np.column_stack([m, b, [p / q for p, q in orders]]), orders
    return np.column_stack([m, b]), None


def _structure(sid, pq):
    return {"ioac": IOAC, "msd": MassSpringDamper, "foac-free-alpha": FOACFreeAlpha}[sid]() if sid != "foac" \
        else FOAC(alpha=pq[0] / pq[1])


@pytest.mark.parametrize("plant_name", ["paper", "contact", "unstable"])
def test_verdicts_match_closed_loop_roots(plant_name):
    """Every decided verdict equals the closed-loop roots' (marginal only where a zero of Z_c is hidden or on the axis)."""
    num, den = _plants()[plant_name]
    plant = Plant(DelayedTransferFunction(tuple(num), tuple(den), 0.0), DelayedTransferFunction((1.0,), (1.0,), 0.0))
    rng = np.random.default_rng({"paper": 1, "contact": 2, "unstable": 3}[plant_name])
    corners = [(0.0, 0.0, 0.0), (2.0, 20.0, 0.0), (5.0, 41.0, 3000.0)]
    disagreements = []
    for sid, pq in CASES:
        struct = _structure(sid, pq)
        theta, orders = _designs(sid, rng, 20)
        for corner in corners:
            c = np.array([corner])
            r = DesignEvaluator(struct, plant, c, c, GRID, TRANSPARENCY).evaluate(theta)
            # the count the contour surely encloses, as the evaluator takes it
            lo, hi = DesignEvaluator.VISIBLE_RADII
            visible = struct.rhp_impedance_zeros(theta, radii=(lo * GRID.omega()[0], hi * GRID.omega()[-1]))
            hidden = (struct.rhp_impedance_zeros(theta) != visible) | (visible < 0)
            for i, th in enumerate(theta):
                pq_i = orders[i] if orders else pq
                margin = _reference(num, den, *_zc_polys(sid, th, pq_i), pq_i[1], corner)
                if math.isnan(margin) or abs(margin) < BOUNDARY_SKIP:
                    STATS["skipped"] += 1
                    continue
                truth = margin > 0
                stable, marginal = bool(r["stable"][i]), bool(r["marginal"][i])
                STATS["checked"] += 1
                STATS["stable" if truth else "unstable"] += 1
                assert not (stable and marginal)
                if marginal:
                    # undecided: an open-loop pole of L outside the contour, on it or within
                    # 1e-6 rad of it (explained), or |L| not settled at ω_max / a closed-loop
                    # pole near the contour (the grid's limits): never "stable"
                    explained = hidden[i] or _zero_near_axis(_zc_polys(sid, th, pq_i)[0], pq_i[1])
                    STATS["marginal_open_loop_pole" if explained else "marginal_other"] += 1
                    continue
                STATS["decided_stable" if stable else "decided_unstable"] += 1
                if stable != truth:
                    disagreements.append((sid, pq_i, tuple(th), corner, margin, stable, marginal))
    STATS["disagreements"] += len(disagreements)
    assert not disagreements, disagreements[:5]


def test_zz_summary(capsys):
    with capsys.disabled():
        print(f"\n[RHP zeros of Z_c] closed-loop roots: {STATS['checked']} (design, corner) pairs compared "
              f"({STATS['stable']} stable, {STATS['unstable']} unstable), {STATS['disagreements']} disagreements, "
              f"{STATS['marginal_open_loop_pole']} marginal with a zero of Z_c outside the contour or (next to) the axis, {STATS['marginal_other']} other marginal, "
              f"{STATS['skipped']} skipped (boundary or unseen root); numerical default: "
              f"{STATS['numeric_counts']} counts equal to the analytic ones")
    assert STATS["disagreements"] == 0
    # not vacuous: most verdicts are decided, both ways
    assert STATS["marginal_other"] <= 0.05 * STATS["checked"]
    assert STATS["decided_stable"] > 100 and STATS["decided_unstable"] > 100


# ------------------------------------------------------------------- the issue
def test_issue_13_negative_mass_is_unstable():
    """IOAC m_F = −1, b_F = 20 on the paper problem: Y has a pole at s = +20; the old code said stable, ρ 0.613."""
    pb = rp.load_problem(__import__("conftest").PAPER)
    e = rp.evaluate(pb, "ioac", {"m_F": -1.0, "b_F": 20.0})
    assert not e.stable and not e.marginal
    assert IOAC().rhp_impedance_zeros([[-1.0, 20.0]])[0] == 1
    # independent: closed-loop roots with the delay by a Padé approximant, at a corner of S1
    pn, pd = pade(pb.plant.G.delay + pb.plant.H.delay, 10)
    num = np.polymul(np.polymul(pb.plant.G.num, pb.plant.H.num), pn)
    den = np.polymul(np.polymul(pb.plant.G.den, pb.plant.H.den), pd)
    worst = max(np.roots(np.polyadd(np.polymul(np.polymul(den, [1.0, 0.0]), [-1.0, 20.0]),
                                    np.polymul(num, [m, b, k]))).real.max()
                for m, b, k in pb.stability_corners() if k > 0)
    assert worst > 0


def test_zero_of_zc_at_origin_is_decided():
    """b_F = 0: the zero of Z_c = m_F s^α at s = 0 is no RHP pole of L; the closed-loop roots decide (unstable here)."""
    pb = rp.load_problem(__import__("conftest").PAPER)
    for sid in ("ioac", "foac-0.7"):
        r = pb.evaluator(sid).evaluate(np.array([[3.0, 0.0]]))
        assert not r["stable"][0] and not r["marginal"][0] and r["rhp_poles"][0] > 0


def test_negative_ranges_are_valid_for_every_structure():
    d = paper_dict()
    d.pop("simulation", None)
    d["structures"] = {"ioac": {"type": "ioac", "m_F": {"lower": -2.0, "upper": 2.0, "step": 1.0},
                                "b_F": {"lower": -20.0, "upper": 100.0, "step": 40.0}},
                       "msd": {"type": "msd", "m_F": {"lower": 1.0, "upper": 2.0, "step": 1.0},
                               "b_F": {"lower": 10.0, "upper": 50.0, "step": 40.0},
                               "k_F": {"lower": -100.0, "upper": 100.0, "step": 100.0}}}
    pb = rp.parse_problem(d, source="negative")
    spec = pb.structure("ioac")
    grid = np.array(np.meshgrid(*[p.grid() for p in spec.parameters], indexing="ij")).reshape(2, -1).T
    r = pb.evaluator("ioac").evaluate(grid)
    # every design with m_F b_F < 0 has an open-loop RHP pole of Y, which the free-motion corner Z_eq = 0 shows
    assert not np.any(r["stable"] & (grid[:, 0] * grid[:, 1] < 0))
    r = pb.evaluator("msd").evaluate(np.array([[1.0, 10.0, -100.0]]))
    assert not r["stable"][0]


def test_a_structure_that_raises_keeps_its_one_line_error():
    d = paper_dict()
    d.pop("simulation", None)
    d["structures"] = {"ffa": {"type": "foac-free-alpha", "alpha": {"lower": 0.5, "upper": 2.5, "step": 0.5}}}
    with pytest.raises(ProblemError) as info:
        rp.parse_problem(d, source="raises")
    msg = str(info.value)
    assert "\n" not in msg and "structures.ffa.alpha.upper" in msg and "2.5" in msg


def test_custom_structure_uses_the_numerical_count():
    """A plugin-like structure without an override: its RHP zero is counted, so the verdict is right."""

    class Negative(Structure):
        name = "plain"
        parameters = (Parameter("m_F", "kg", 1.0, 2.0, 1.0), Parameter("b_F", "N s/m", 1.0, 2.0, 1.0))

        def _impedance(self, s, theta):
            return theta[:, 0:1] * s[None, :] + theta[:, 1:2]

    pb = rp.load_problem(__import__("conftest").PAPER)
    theta = np.array([[-1.0, 20.0], [3.2, 90.0], [1.0, -5.0]])
    got = DesignEvaluator(Negative(), pb.plant, pb.robustness_corners(), pb.stability_corners(), pb.robustness.grid,
                          pb.transparency).evaluate(theta)
    want = pb.evaluator("ioac").evaluate(theta)
    np.testing.assert_array_equal(got["stable"], want["stable"])
    np.testing.assert_array_equal(got["stable"], [False, True, False])
