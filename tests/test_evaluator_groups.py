"""Per-scenario stability verdicts (``stable_<scenario>``) and the cut-off of an unstable T_disp loop.

The contact robot of issue 13: G = 5684.89/(s² + 120.637 s + 5684.89) e^(−0.003 s),
H = 63165.5/(s² + 355.431 s + 63165.5); free: m_eq [0, 3], b_eq [0, 30],
k_eq [0, 400]; contact: the same m_eq, b_eq with k_eq [500, 3000].  The
verdicts are checked against closed-loop roots with the delay replaced by a
Padé approximant (an independent test: polynomial roots, no contour).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from robust_phri import DesignEvaluator, parse_problem

G_NUM, G_DEN, DELAY = [5684.89], [1.0, 120.637, 5684.89], 0.003
H_NUM, H_DEN = [63165.5], [1.0, 355.431, 63165.5]


def contact_dict(worst_case: str = "corners") -> dict:
    return {
        "problem": {"name": "contact-robot"},
        "plant": {"G": {"num": G_NUM, "den": G_DEN, "delay": DELAY}, "H": {"num": H_NUM, "den": H_DEN}},
        "scenarios": {"free": {"m_eq": [0.0, 3.0], "b_eq": [0.0, 30.0], "k_eq": [0.0, 400.0]},
                      "contact": {"m_eq": [0.0, 3.0], "b_eq": [0.0, 30.0], "k_eq": [500.0, 3000.0]}},
        "robustness": {"scenario": "free", "k_eq": 400.0, "worst_case": worst_case},
        "stability": {"scenarios": ["free", "contact"]},
        "transparency": {"z_ref": 1.0},
        "selection": {"stiffness": 3000.0},
        "structures": {"ioac": {"type": "ioac", "m_F": {"lower": 0.2, "upper": 30.0, "step": 1.0},
                                "b_F": {"lower": 0.001, "upper": 200.0, "step": 10.0}}},
    }


@pytest.fixture(scope="module")
def contact():
    return parse_problem(contact_dict(), source="contact-robot")


def pade(delay: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, n) Padé approximant of e^(−T s): numerator, denominator (highest power first)."""
    k = np.arange(n + 1)
    c = np.array([math.factorial(2 * n - j) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(j)
                                                                   * math.factorial(n - j)) for j in k])
    return (c * (-delay) ** k)[::-1], (c * delay ** k)[::-1]


def ioac_closed_loop_roots(m_f, b_f, corner, n_pade: int = 10) -> np.ndarray:
    """Roots of s D (m_F s + b_F) + N (m_e s² + b_e s + k_e), P = N/D with a Padé delay (k_e > 0)."""
    pn, pd = pade(DELAY, n_pade)
    num = np.polymul(np.polymul(G_NUM, H_NUM), pn)
    den = np.polymul(np.polymul(G_DEN, H_DEN), pd)
    m_e, b_e, k_e = corner
    assert k_e > 0
    char = np.polyadd(np.polymul(np.polymul(den, [1.0, 0.0]), [m_f, b_f]), np.polymul(num, [m_e, b_e, k_e]))
    return np.roots(char)


def roots_stable(m_f, b_f, corners) -> bool:
    return all(ioac_closed_loop_roots(m_f, b_f, c).real.max() < 0 for c in corners if c[2] > 0)


# ------------------------------------------------------------------ cut-off (I2)
def test_cutoff_is_nan_where_tdisp_loop_is_unstable(contact):
    """IOAC (2.2, 34.5) at k_e = 3000 N/m: T_disp has a pole at +6.1 1/s; the old code gave 6.95 Hz."""
    ev = contact.evaluator("ioac")
    theta = np.array([[2.2, 34.5]])
    roots = ioac_closed_loop_roots(2.2, 34.5, (0.0, 0.0, 3000.0))
    rhp = roots[roots.real > 0]
    assert rhp.size and rhp.real.max() == pytest.approx(6.1, abs=0.1)  # the independent verdict
    assert not ev.stable_at(theta, [[0.0, 0.0, 3000.0]])[0]
    assert np.isnan(ev.cutoff_hz(theta, 3000.0)[0])


def test_cutoff_kept_where_tdisp_loop_is_stable(contact):
    """A stiffness where the same design's T_disp loop is stable: ω_c is the magnitude's 3 dB point."""
    ev = contact.evaluator("ioac")
    theta = np.array([[2.2, 34.5]])
    k_e = 400.0
    assert roots_stable(2.2, 34.5, [(0.0, 0.0, k_e)])
    assert ev.stable_at(theta, [[0.0, 0.0, k_e]])[0]
    wc = ev.cutoff_hz(theta, k_e)[0]
    # |T_disp(j 2π f_c)| = |T_disp(0)|/√2 (1e-3 relative: the grid's linear interpolation in ln f)
    s = 2j * np.pi * wc
    d = abs(s * (2.2 * s + 34.5) / contact.plant(s) + k_e)
    assert_allclose(d, math.sqrt(2.0) * k_e, rtol=1e-3)


def test_stable_at_matches_closed_loop_roots(contact):
    """stable_at on a small design grid at several stiffnesses, against Padé roots."""
    ev = contact.evaluator("ioac")
    theta = np.array([(m, b) for m in (0.5, 2.2, 8.0, 25.0) for b in (5.0, 34.5, 120.0)])
    for k_e in (100.0, 1000.0, 3000.0):
        got = ev.stable_at(theta, [[0.0, 0.0, k_e]])
        want = np.array([roots_stable(m, b, [(0.0, 0.0, k_e)]) for m, b in theta])
        np.testing.assert_array_equal(got, want, err_msg=f"k_e = {k_e}")
    assert not want.all() and want.any()


# ------------------------------------------------------- per-scenario verdicts (I1)
DESIGNS = np.array([(m, b) for m in (0.2, 1.0, 2.2, 6.0, 20.0) for b in (2.0, 34.5, 100.0, 200.0)])


@pytest.mark.parametrize("worst_case", ["corners", "box"])
def test_per_scenario_columns_and_overall(worst_case):
    pb = parse_problem(contact_dict(worst_case), source="contact-robot")
    r = pb.evaluator("ioac").evaluate(DESIGNS)
    assert {"stable_free", "stable_contact"} <= set(r)
    np.testing.assert_array_equal(r["stable"], r["stable_free"] & r["stable_contact"])
    # some designs are free-stable but contact-unstable: the verdicts differ
    assert np.any(r["stable_free"] & ~r["stable_contact"])
    # each group's verdict is that of a problem with that scenario alone
    for name in ("free", "contact"):
        d = contact_dict(worst_case)
        d["stability"]["scenarios"] = [name]
        alone = parse_problem(d, source=name).evaluator("ioac").evaluate(DESIGNS)
        np.testing.assert_array_equal(r[f"stable_{name}"], alone["stable"], err_msg=name)
        np.testing.assert_array_equal(alone[f"stable_{name}"], alone["stable"])


def test_per_scenario_verdicts_match_closed_loop_roots(contact):
    r = contact.evaluator("ioac").evaluate(DESIGNS)
    for name in ("free", "contact"):
        corners = contact.scenarios[name].corners()
        # the free box has corners with k_eq = 0, whose loop (integer order, no
        # pole of Z_eq at 0) the roots below do not cover: compare where k_eq > 0
        # only when every corner has k_eq > 0, otherwise check soundness only
        want = np.array([roots_stable(m, b, corners) for m, b in DESIGNS])
        if np.all(corners[:, 2] > 0):
            np.testing.assert_array_equal(r[f"stable_{name}"], want, err_msg=name)
        else:
            assert not np.any(r[f"stable_{name}"] & ~want), name


@pytest.mark.parametrize("worst_case", ["corners", "box"])
def test_groups_leave_every_number_unchanged(worst_case):
    """The same evaluator with and without stability_groups: identical arrays (paper problem)."""
    from conftest import paper_dict

    d = paper_dict()
    d["robustness"]["worst_case"] = worst_case
    d["stability"]["scenarios"] = ["S1", "S2"]
    pb = parse_problem(d, source="paper")
    spec = pb.structure("ioac")
    names = pb.stability_scenarios
    common = (spec.structure, pb.plant, pb.robustness_corners(), pb.stability_corners(), pb.robustness.grid,
              pb.transparency)
    kw = dict(worst_case=worst_case, robustness_box=pb.robustness_box(),
              stability_boxes=[pb.scenarios[s] for s in names])
    theta = np.array([(m, b) for m in (0.3, 3.2, 20.0, 80.0) for b in (1.0, 90.0, 300.0)])
    plain = DesignEvaluator(*common, **kw).evaluate(theta)
    grouped = pb.evaluator("ioac").evaluate(theta)
    assert set(grouped) == set(plain) | {"stable_S1", "stable_S2"}
    for k, v in plain.items():
        np.testing.assert_array_equal(grouped[k], v, err_msg=k)


def test_groups_with_sections_and_empty():
    """foac-free-alpha goes through the affine sections: the columns survive, also for no design."""
    d = contact_dict()
    d["structures"] = {"ffa": {"type": "foac-free-alpha", "m_F": {"lower": 0.2, "upper": 30.0, "step": 5.0},
                               "b_F": {"lower": 1.0, "upper": 200.0, "step": 50.0},
                               "alpha": {"lower": 0.5, "upper": 1.0, "step": 0.5}}}
    pb = parse_problem(d, source="ffa")
    ev = pb.evaluator("ffa")
    theta = np.array([[2.2, 34.5, 1.0], [2.2, 34.5, 0.5], [20.0, 200.0, 1.0]])
    r = ev.evaluate(theta)
    np.testing.assert_array_equal(r["stable"], r["stable_free"] & r["stable_contact"])
    empty = ev.evaluate(np.empty((0, 3)))
    assert set(empty) == set(r) and all(v.shape == (0,) for v in empty.values())


def test_box_mode_needs_one_box_per_group(contact):
    spec = contact.structure("ioac")
    with pytest.raises(ValueError, match="2 stability groups need as many stability boxes"):
        DesignEvaluator(spec.structure, contact.plant, contact.robustness_corners(), contact.stability_corners(),
                        contact.robustness.grid, contact.transparency, worst_case="box",
                        stability_boxes=[contact.scenarios["free"]],
                        stability_groups={s: contact.scenarios[s].corners() for s in ("free", "contact")})
