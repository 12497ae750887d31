"""The evaluator's fused small-batch path gives the general path's bits (issue 16).

Random designs of every built-in structure, in their bounds and outside
(negative, zero, tiny and huge parameters), one per call and in batches, with
two stability scenarios; timings are in ``tests/benchmarks/bench_evaluator.py``.
"""

from __future__ import annotations

import numpy as np
import pytest

import robust_phri as rp
from robust_phri.methods.metrics import DesignEvaluator

CASES = [  # (problem file, structure, stability scenarios)
    ("problems/aydin2020.toml", "ioac", ("S1", "S2")),
    ("problems/aydin2020.toml", "foac-0.4", ("S1", "S2")),
    ("problems/aydin2020.toml", "foac-0.05", ("S1", "S3")),
    ("problems/aydin2020.toml", "foac-0.7", ("S1", "S2")),
    ("problems/exo_unstable.toml", "foac-0.8", None),  # an unstable plant, two stability scenarios
    ("problems/rehab_msd.toml", "msd", ("free", "spastic")),
    ("problems/rehab_msd.toml", "foac-free-alpha", ("free", "spastic")),
]

_PROBLEMS: dict = {}


def _problem(path):
    if path not in _PROBLEMS:
        _PROBLEMS[path] = rp.load_problem(path)
    return _PROBLEMS[path]


def _designs(structure, n, seed):
    """In-bounds designs, then edge cases: signs flipped, zeros, huge and (two) tiny values."""
    rng = np.random.default_rng(seed)
    params = structure.parameters
    lo = np.array([p.lower for p in params])
    up = np.array([p.upper for p in params])
    th = lo + (up - lo) * rng.random((n, len(params)))
    # tiny and huge parameters take the general path up to seconds per design (deep indentations): two rows
    scale = rng.choice([-1.0, 0.0, 1e4, 1.0], size=(n // 2, len(params)))
    scale[:2] = rng.choice([1e-12, 1e-300, 1e12, 1.0], size=(2, len(params)))
    edge = th[: n // 2] * scale
    if structure.name == "foac-free-alpha":  # α must stay in (0, 2); one α shared by some designs
        edge[:, 2] = rng.choice([1e-6, 0.5, 1.0, 1.999], size=edge.shape[0])
        th[: n // 3, 2] = 0.5
    edge[2] = 0.0 if structure.name != "foac-free-alpha" else [0.0, 0.0, 0.5]
    edge[3, :2] = [1.0, -1.0]
    edge[4, :2] = [-0.7, 4.6e-4]  # handed back to the general path (foac-0.4: an untrusted winding)
    return np.vstack([th, edge])


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("path, sid, scen", CASES, ids=[c[1] + "-" + c[0].split("/")[-1][:-5] for c in CASES])
def test_fused_path_gives_the_general_paths_bits(monkeypatch, path, sid, scen):
    pb = _problem(path)
    theta = _designs(pb.structure(sid).structure, 24, seed=len(sid))
    fused = pb.evaluator(sid, stability_scenarios=scen)
    assert fused._basis is not None or fused._sections is not None  # the fused path is reachable
    batch = fused.evaluate(theta)
    single = [fused.evaluate(t[None]) for t in theta[::5]]
    monkeypatch.setattr(DesignEvaluator, "FUSED", False)
    general = pb.evaluator(sid, stability_scenarios=scen)
    _assert_same(batch, general.evaluate(theta))
    for t, one in zip(theta[::5], single):
        _assert_same(one, general.evaluate(t[None]))
    # the designs cover stable, unstable and undecided verdicts
    assert batch["stable"].any() and (~batch["stable"] & ~batch["marginal"]).any()


def test_fused_path_is_taken_and_hands_back_hard_designs(monkeypatch):
    pb = _problem("problems/aydin2020.toml")
    ev = pb.evaluator("foac-0.4")
    calls = []
    general = DesignEvaluator._evaluate_general
    monkeypatch.setattr(DesignEvaluator, "_evaluate_general", lambda self, th: calls.append(th.shape[0])
                        or general(self, th))
    ev.evaluate(np.array([[13.9, 40.2], [20.0, 30.0]]))
    assert calls == []  # two ordinary designs: no general path at all
    ev.evaluate(np.array([[13.9, 40.2], [-0.7, 4.6e-4]]))  # an untrusted winding number
    assert calls == [1]


class _PlainMass(rp.Structure):
    """Z_c = m_F s + b_F declared affine only: no impedance terms (no indentation radii), its own zero count."""

    name = "plain-mass"
    is_affine = True
    parameters = (rp.Parameter("m_F", "kg", 0.2, 100.0, 0.1), rp.Parameter("b_F", "N s/m", 0.001, 500.0, 1.0))

    def _affine_basis(self, s):
        return np.zeros_like(s), np.vstack([s, np.ones_like(s)])

    def rhp_impedance_zeros(self, theta):  # no radii: every zero taken to be inside the contour
        theta = np.atleast_2d(theta)
        return ((theta[:, 0] * theta[:, 1]) < 0).astype(int)


def test_fused_path_of_a_plugin_structure_without_terms(monkeypatch):
    pb = _problem("problems/aydin2020.toml")
    args = (_PlainMass(), pb.plant, pb.robustness_corners(), pb.stability_corners(), pb.robustness.grid,
            pb.transparency)
    groups = {s: pb.scenarios[s].corners() for s in ("S1", "S2")}
    theta = _designs(_PlainMass(), 24, seed=9)
    fused = DesignEvaluator(*args, stability_groups=groups)
    assert fused._low_frequency() is None
    batch = fused.evaluate(theta)
    monkeypatch.setattr(DesignEvaluator, "FUSED", False)
    _assert_same(batch, DesignEvaluator(*args, stability_groups=groups).evaluate(theta))


def test_fused_path_of_msd_free_alpha(monkeypatch):
    """The four-parameter msd-free-alpha (sections with three parameters each) on the fused path: the general path's bits."""
    pb = _problem("problems/aydin2020.toml")
    rng = np.random.default_rng(16)
    n = 24
    theta = np.column_stack([rng.uniform(0.0, 100.0, n), rng.uniform(1e-3, 500.0, n), rng.uniform(0.0, 500.0, n),
                             rng.choice([0.2, 0.5, 0.5, 0.8, 1.0], n)])
    theta[:3, 1] = [1e-3, 1e-3, 1e-3]  # the low-damping edge, where designs go unstable
    fused = pb.evaluator("msd-free-alpha")
    batch = fused.evaluate(theta)
    single = [fused.evaluate(t[None]) for t in theta[::5]]
    monkeypatch.setattr(DesignEvaluator, "FUSED", False)
    general = pb.evaluator("msd-free-alpha")
    _assert_same(batch, general.evaluate(theta))
    for t, one in zip(theta[::5], single):
        _assert_same(one, general.evaluate(t[None]))



BOX_CASES = [CASES[0], CASES[1], CASES[4], CASES[5]]


@pytest.mark.parametrize("path, sid, scen", BOX_CASES, ids=[c[1] + "-" + c[0].split("/")[-1][:-5] for c in BOX_CASES])
def test_fused_path_in_box_mode_gives_the_general_paths_bits(monkeypatch, path, sid, scen):
    # the box step runs on the fused verdicts; the designs handed back get the general path's box step
    pb = _problem(path).with_worst_case("box")
    theta = _designs(pb.structure(sid).structure, 16, seed=3 + len(sid))
    # |Z_c|² underflowing and overflowing on the whole grid (the margin's bounds then decide nothing)
    theta = np.vstack([theta, theta[:1] * 1e-300, theta[1:2] * 1e150])
    fused = pb.evaluator(sid, stability_scenarios=scen)
    calls = []
    general_path = DesignEvaluator._evaluate_general
    monkeypatch.setattr(DesignEvaluator, "_evaluate_general", lambda self, th, contour=None: calls.append(th.shape[0])
                        or general_path(self, th, contour))
    batch = fused.evaluate(theta)
    single = [fused.evaluate(t[None]) for t in theta[:4]]
    assert sum(calls) < theta.shape[0]  # most designs took the fused path
    monkeypatch.setattr(DesignEvaluator, "FUSED", False)
    general = pb.evaluator(sid, stability_scenarios=scen)
    _assert_same(batch, general.evaluate(theta))
    for t, one in zip(theta[:4], single):
        _assert_same(one, general.evaluate(t[None]))
    assert batch["stable"].any() and (~batch["stable"] & ~batch["marginal"]).any()


@pytest.mark.parametrize("scen", [None, ("S1", "S2")], ids=["one-box", "groups"])
def test_fused_box_step_takes_the_dense_paths_as_the_general_path(monkeypatch, scen):
    # designs the grid's path leaves undecided in the zero exclusion: the fused step's dense stage between
    # its two compiled calls (small_batch.box_part, box_verdicts) gives the general path's bits
    from robust_phri.methods.metrics import kernels
    from robust_phri.model.stability import TRUST_RATIO

    pb = _problem("problems/aydin2020.toml").with_worst_case("box")
    fused = pb.evaluator("foac-0.4", stability_scenarios=scen)
    spec = pb.structure("foac-0.4")
    lo = np.array([p.lower for p in spec.parameters])
    up = np.array([p.upper for p in spec.parameters])
    theta = lo + (up - lo) * np.random.default_rng(5).random((4000, lo.size))
    basis, sp, z0, gz, gterms, n_arc = fused._box_path_kernel_terms(1)
    hit, ok = kernels.affine_box_stability(theta, basis.phi0, basis.phi, sp, z0, gz, *gterms, n_arc, TRUST_RATIO)
    theta = np.vstack([theta[~hit & ~ok][:12], theta[:4]])
    dense = []
    stage = type(fused)._box_stability_dense
    monkeypatch.setattr(type(fused), "_box_stability_dense",
                        lambda self, th, todo, *a: dense.append(todo.size) or stage(self, th, todo, *a))
    batch = fused.evaluate(theta)
    single = [fused.evaluate(t[None]) for t in theta[:6]]
    assert sum(dense) > 0
    monkeypatch.setattr(DesignEvaluator, "FUSED", False)
    general = pb.evaluator("foac-0.4", stability_scenarios=scen)
    _assert_same(batch, general.evaluate(theta))
    for t, one in zip(theta[:6], single):
        _assert_same(one, general.evaluate(t[None]))
    assert batch["stable"].any()
