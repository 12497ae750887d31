"""Closed-loop roots and zeros of Z_c inside the contour's indentation (|s| below the grid's first frequency).

The Nyquist contour is indented around s = 0 by the robustness grid's first frequency ε (2π·0.01 rad/s).
Huge, tiny or negative parameters put closed-loop roots or zeros of Z_c inside that half-disc; the
evaluator must then indent below them (``DesignEvaluator._indentation``).  Every verdict here is checked
against the independent closed-loop roots of ``robot_reference`` (Padé delay, Matignon for α = p/q), with
a margin threshold far below the reference's own ``BOUNDARY``: the roots of these cases are decided by
their sign, e.g. a pair at 7e-6 ± 0.017j rad/s.
"""

from __future__ import annotations

import math
import tomllib
from types import SimpleNamespace

import numpy as np
import pytest

import robot_reference as ref
import robust_phri as rp
from robust_phri.model.lowfreq import root_free_radius

#: |margin| [rad] below which the reference's root arguments are not trusted (np.roots, balanced)
TOL = 1e-7

#: The reviewer's problem: second-order plant with a 5 ms delay, three scenarios.
REV_A = """
[problem]
name = "rev_a"
[plant.G]
num = [1600.0]
den = [1.0, 40.0, 1600.0]
delay = 0.005
[plant.H]
num = [628.3]
den = [1.0, 628.3]
[scenarios.free]
m_eq = [0.0, 3.0]
b_eq = [0.0, 30.0]
k_eq = [0.0, 500.0]
[scenarios.contact]
m_eq = [0.0, 3.0]
b_eq = [0.0, 30.0]
k_eq = [500.0, 3000.0]
[scenarios.stiff]
m_eq = [0.5, 3.0]
b_eq = [0.0, 30.0]
k_eq = [3000.0, 10000.0]
[robustness]
scenario = "free"
k_eq = 500.0
points_per_decade = 40
[stability]
scenarios = ["free", "contact", "stiff"]
[transparency]
z_ref = 20.0
[selection]
stiffness = 2000.0
[structures.ioac]
m_F = { lower = 0.5, upper = 20.0, step = 0.5 }
b_F = { lower = 10.0, upper = 400.0, step = 10.0 }
[structures."foac-0.5"]
type = "foac"
alpha = 0.5
m_F = { lower = 0.5, upper = 40.0, step = 1.0 }
b_F = { lower = 10.0, upper = 400.0, step = 10.0 }
[structures."foac-0.3"]
type = "foac"
alpha = 0.3
m_F = { lower = 0.5, upper = 40.0, step = 1.0 }
b_F = { lower = 10.0, upper = 400.0, step = 10.0 }
[structures.msd]
m_F = { lower = 0.5, upper = 20.0, step = 2.0 }
b_F = { lower = 10.0, upper = 400.0, step = 40.0 }
k_F = { lower = 0.0, upper = 400.0, step = 100.0 }
"""

#: The reviewer's third-order plant with a 10 ms delay.
REV_NEG = """
[problem]
name = "rev_neg"
[plant.G]
num = [60000.0]
den = [1.0, 90.0, 3000.0, 60000.0]
delay = 0.01
[plant.H]
num = [300.0]
den = [1.0, 300.0]
[scenarios.free]
m_eq = [0.0, 2.0]
b_eq = [0.0, 20.0]
k_eq = [0.0, 400.0]
[scenarios.hard]
m_eq = [0.0, 2.0]
b_eq = [0.0, 20.0]
k_eq = [400.0, 10000.0]
[robustness]
scenario = "free"
k_eq = 400.0
points_per_decade = 40
[stability]
scenarios = ["free", "hard"]
[transparency]
z_ref = 10.0
[selection]
stiffness = 1000.0
[structures."foac-0.3"]
type = "foac"
alpha = 0.3
m_F = { lower = -9.9, upper = 30.1, step = 1.0 }
b_F = { lower = -95.0, upper = 505.0, step = 20.0 }
"""

_PROBLEMS: dict = {}


def _problem(name: str):
    if name not in _PROBLEMS:
        if name == "rehab_msd":
            from conftest import ROOT

            _PROBLEMS[name] = rp.load_problem(ROOT / "problems" / "rehab_msd.toml")
        else:
            _PROBLEMS[name] = rp.parse_problem(tomllib.loads({"rev_a": REV_A, "rev_neg": REV_NEG}[name]), source=name)
    return _PROBLEMS[name]


def _kind(pb, sid):
    """(reference structure type, α) of a problem's structure."""
    spec = pb.structures[sid]
    return spec.type, spec.structure.settings.get("alpha")


def corner_margin(pb, stype, params, alpha, corner) -> float | None:
    """Reference root margin [rad] of one corner (> 0 stable), None where the Padé model is not valid."""
    num, den, delay = ref.plant_model(pb)
    pq = ref.commensurate(stype, params, alpha)
    w_star = ref.pade_valid_omega(delay)
    if math.isfinite(w_star):
        w = np.logspace(math.log10(w_star), math.log10(w_star) + 4, 400)
        if np.abs(ref._loop(stype, params, alpha, num, den, 0.0, corner, 1j * w)).max() >= 0.9:
            return None
    pn, pd = ref.pade(delay)
    poly = ref.characteristic(stype, params, pq, np.polymul(num, pn), np.polymul(den, pd), corner)
    return ref.root_margin(poly, pq[1])


def reference_verdict(pb, stype, params, alpha, corners, tol=TOL) -> bool | None:
    """True (every corner stable), False (some corner unstable), None (undecided by the reference)."""
    margins = [corner_margin(pb, stype, params, alpha, c) for c in corners]
    if any(m is not None and m < -tol for m in margins):
        return False
    if all(m is not None and m > tol for m in margins):
        return True
    return None


def _evaluate(pb, sid, params):
    names = pb.structures[sid].param_names if sid in pb.structures else tuple(params)
    theta = np.array([[params[n] for n in names]], dtype=float)
    return pb.evaluator(sid), theta, pb.evaluator(sid).evaluate(theta)


def _check_scenarios(pb, sid, params):
    """Assert every scenario verdict equals the reference's; return the reference verdicts."""
    stype, alpha = _kind(pb, sid)
    _, _, out = _evaluate(pb, sid, params)
    verdicts = {}
    for name in pb.stability_scenarios:
        want = reference_verdict(pb, stype, params, alpha, pb.scenarios[name].corners())
        assert want is not None, (sid, params, name)
        assert bool(out[f"stable_{name}"][0]) == want, (sid, params, name, want)
        verdicts[name] = want
    return verdicts


# F1: closed-loop RHP roots with |s| below the indentation were missed ("stable: true")
F1 = [
    ("rehab_msd", "msd", {"m_F": 1e6, "b_F": 0.01, "k_F": 0.0}),   # pair at 7e-6 ± 0.0173j rad/s
    ("rev_a", "msd", {"m_F": 1e6, "b_F": 0.01, "k_F": 0.0}),
    ("rev_a", "ioac", {"m_F": 1e6, "b_F": 0.01}),
    ("rev_a", "ioac", {"m_F": -1.0, "b_F": -1e6}),                 # real root at +5e-4 rad/s
    ("rev_a", "ioac", {"m_F": 1e6, "b_F": 1e-9}),
    ("rev_a", "msd", {"m_F": 509288.0, "b_F": 1.0, "k_F": 1.7e-9}),
    ("rev_a", "foac-0.5", {"m_F": -583808.0, "b_F": -0.001}),
    ("rev_neg", "foac-0.3", {"m_F": -1e6, "b_F": -1.4}),
]


@pytest.mark.parametrize("name,sid,params", F1)
def test_small_closed_loop_roots_are_seen(name, sid, params):
    pb = _problem(name)
    verdicts = _check_scenarios(pb, sid, params)
    assert not all(verdicts.values())  # the case is unstable somewhere: "stable: true" was the bug
    _, _, out = _evaluate(pb, sid, params)
    assert not out["stable"][0] and not out["marginal"][0]


@pytest.mark.parametrize("name,sid,params", F1)
def test_cutoff_needs_a_stable_displacement_loop(name, sid, params):
    """cutoff_hz is NaN exactly where the loop of T_disp (Z_eq = k_e/s) is unstable (same contour)."""
    pb = _problem(name)
    stype, alpha = _kind(pb, sid)
    ev, theta, _ = _evaluate(pb, sid, params)
    k_e = pb.selection_stiffness
    want = reference_verdict(pb, stype, params, alpha, [(0.0, 0.0, k_e)])
    assert want is not None
    assert bool(ev.stable_at(theta, [[0.0, 0.0, k_e]])[0]) == want
    if not want:
        assert np.isnan(ev.cutoff_hz(theta, k_e)[0])


# F2: stable designs whose Z_c has a zero on or inside the indentation were reported not stable
F2 = [
    ("rev_a", "foac-0.5", {"m_F": 40.0, "b_F": 0.0}, "contact"),
    ("rev_a", "foac-0.5", {"m_F": 40.0, "b_F": -0.01}, "contact"),
    ("rev_a", "foac-0.5", {"m_F": 140.976, "b_F": -1.0}, "contact"),
    ("rev_a", "ioac", {"m_F": 1.59e6, "b_F": 729.3}, "stiff"),
]


@pytest.mark.parametrize("name,sid,params,scenario", F2)
def test_zero_of_zc_near_origin_is_decided(name, sid, params, scenario):
    pb = _problem(name)
    verdicts = _check_scenarios(pb, sid, params)
    assert verdicts[scenario]
    _, _, out = _evaluate(pb, sid, params)
    assert out[f"stable_{scenario}"][0]


def test_cutoff_note_says_undecided_not_unstable():
    """A design with a zero of Z_c on the imaginary axis (msd, b_F = 0): undecided, and the note says so."""
    from robust_phri.applications.cli import _evaluate_details

    pb = _problem("rev_a")
    ev = pb.evaluator("msd")
    theta = np.array([[1.0, 0.0, 4.0]])  # Z_c zeros at ±2j
    stable, marginal = ev.stable_at(theta, [[0.0, 0.0, pb.selection_stiffness]], marginal=True)
    assert not stable[0] and marginal[0]
    result = SimpleNamespace(structure="msd", params={"m_F": 1.0, "b_F": 0.0, "k_F": 4.0}, cutoff_hz=math.nan)
    assert "undecided" in _evaluate_details(pb, result)["cutoff_note"]


def test_root_free_radius_bounds():
    """Closed forms: m s² + b s + k (b, k > 0 and k < 0) and the two-term head."""
    # s² + 2 s + 1 = (s + 1)²: no RHP root at all near 0; the head 1 + 2 s is root-free in Re s ≥ 0
    r = root_free_radius(np.array([[1.0, 2.0, 1.0]]), np.array([[0.0, 1.0, 2.0]]))[0]
    assert r > 0.1
    # 1 − 1e6 s + s²: root at 1e-6; the bound must stay below it
    r = root_free_radius(np.array([[1.0, -1e6, 1.0]]), np.array([[0.0, 1.0, 2.0]]))[0]
    assert 0 < r < 1e-6
    # 300 + 0.01 s + 1e6 s²: pair at ±0.0173j, so r < 0.0173
    r = root_free_radius(np.array([[300.0, 0.01, 1e6]]), np.array([[0.0, 1.0, 2.0]]))[0]
    assert 0 < r < 0.0173
    # fractional: 1 + s^0.5 has no root in Re s ≥ 0, −1 + s^0.5 has s = 1
    assert root_free_radius(np.array([[1.0, 1.0]]), np.array([[0.0, 0.5]]))[0] == np.inf
    assert root_free_radius(np.array([[-1.0, 1.0]]), np.array([[0.0, 0.5]]))[0] <= 1.0


def _random_params(rng, names, n):
    """Huge, tiny, moderate and negative values (and some zeros for b_F, k_F)."""
    out = []
    for _ in range(n):
        d = {}
        for name in names:
            u = rng.uniform()
            mag = 10 ** (rng.uniform(-9, -5) if u < 0.25 else rng.uniform(5, 7) if u < 0.5 else rng.uniform(-2, 3))
            v = mag * (1 if rng.uniform() < 0.6 else -1)
            if name != "m_F" and rng.uniform() < 0.08:
                v = 0.0
            d[name] = float(v)
        out.append(d)
    return out


@pytest.mark.parametrize("sid", ["ioac", "foac-0.5", "foac-0.3", "msd"])
def test_random_extreme_parameters_agree_with_roots(sid):
    """No verdict contradicts the closed-loop roots; undecided (marginal) verdicts are rare."""
    pb = _problem("rev_a")
    stype, alpha = _kind(pb, sid)
    names = pb.structures[sid].param_names
    rng = np.random.default_rng({"ioac": 1, "foac-0.5": 2, "foac-0.3": 3, "msd": 4}[sid])
    designs = _random_params(rng, names, 30)
    theta = np.array([[d[n] for n in names] for d in designs])
    out = pb.evaluator(sid).evaluate(theta)
    checked = marginal = 0
    for i, d in enumerate(designs):
        for name in pb.stability_scenarios:
            # roots within 1e-4 rad of the boundary (near-axis pairs at mid frequencies) are no small-root case
            want = reference_verdict(pb, stype, d, alpha, pb.scenarios[name].corners(), tol=1e-4)
            if want is None:
                continue
            checked += 1
            got = bool(out[f"stable_{name}"][i])
            if want and not got and out["marginal"][i]:
                marginal += 1
                continue
            assert got == want, (sid, d, name, want)
    assert checked >= 40
    assert marginal <= 0.1 * checked


def test_lightly_damped_zc_zeros_off_origin():
    pb = _problem("rev_a")
    d = {"m_F": 117404.04007979236, "b_F": 0.07103219145177561, "k_F": 1929709.0101830887}
    want = reference_verdict(pb, "msd", d, None, pb.scenarios["contact"].corners(), tol=1e-5)
    assert want is False
    _, _, out = _evaluate(pb, "msd", d)
    assert not out["stable_contact"][0]


def test_random_lightly_damped_msd_agree_with_roots():
    """Z_c zeros −ζω₀ ± jω₀ with ζ ≪ 1 (b_F ≪ √(m_F k_F)): poles of L next to the axis; never a false verdict."""
    pb = _problem("rev_a")
    names = pb.structures["msd"].param_names
    rng = np.random.default_rng(7)
    designs = []
    for _ in range(24):
        m = 10 ** rng.uniform(-1, 6)
        w0 = 10 ** rng.uniform(-0.5, 2.5)  # inside the contour's frequency range
        zeta = 10 ** rng.uniform(-12, -3) * (1 if rng.uniform() < 0.8 else -1)
        designs.append({"m_F": m, "b_F": 2 * zeta * w0 * m, "k_F": m * w0 * w0})
    theta = np.array([[d[n] for n in names] for d in designs])
    out = pb.evaluator("msd").evaluate(theta)
    checked = 0
    for i, d in enumerate(designs):
        for name in pb.stability_scenarios:
            want = reference_verdict(pb, "msd", d, None, pb.scenarios[name].corners(), tol=1e-5)
            if want is None:
                continue
            checked += 1
            got = bool(out[f"stable_{name}"][i])
            if want and not got and out["marginal"][i]:
                continue  # undecided, reported not stable: allowed
            assert got == want, (d, name, want)
    assert checked >= 30
