"""Controller-structure interface: built-ins, shape conventions and plugin discovery (issue 3)."""

from __future__ import annotations

import importlib
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import robust_phri as rp
from robust_phri.model import structures as S
from robust_phri.methods.problem import ProblemError, parse_problem
from robust_phri.model.structures import (
    FOAC,
    IOAC,
    FOACFreeAlpha,
    MassSpringDamper,
    StructureLoadError,
    get_structure_class,
    make_structure,
)

from conftest import paper_dict

PLUGIN_DIR = Path(__file__).resolve().parent / "plugin_example"

#: every built-in with the settings it needs
BUILTINS = {
    "ioac": {},
    "foac": {"alpha": 0.7},
    "foac-free-alpha": {},
    "msd": {},
    "msd-free-alpha": {},
    "fmsd": {"alpha": 0.7},
}


def _direct(name: str, settings: dict, s: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Z_c written out by hand, independently of the structure classes."""
    m, b = theta[:, 0:1], theta[:, 1:2]
    if name == "ioac":
        return m * s + b
    if name == "foac":
        return m * np.exp(settings["alpha"] * np.log(s)) + b
    if name == "foac-free-alpha":
        return m * np.exp(theta[:, 2:3] * np.log(s)) + b
    if name == "msd":
        return m * s + b + theta[:, 2:3] / s
    if name == "msd-free-alpha":
        return m * np.exp(theta[:, 3:4] * np.log(s)) + b + theta[:, 2:3] / s
    if name == "fmsd":
        return m * np.exp(settings["alpha"] * np.log(s)) + b + theta[:, 2:3] / s
    raise AssertionError(name)


def _random_theta(struct, n: int, rng) -> np.ndarray:
    lo = np.array([p.lower for p in struct.parameters])
    hi = np.array([p.upper for p in struct.parameters])
    return lo + (hi - lo) * rng.random((n, lo.size))


def _s_points() -> np.ndarray:
    # the contour's shape: an arc near 0 (incl. the real point) and the imaginary axis
    return np.concatenate([[1e-2, 1e-2 * np.exp(0.5j)], 1j * np.logspace(-2, 3, 7), [2.0 + 3.0j]])


# ---------------------------------------------------------------- built-ins
def test_builtins_are_registered_as_entry_points():
    from importlib.metadata import entry_points

    import tomllib

    # the source's declarations, and the installed metadata (which lags them
    # until the next ``pip install -e .``: built-ins it predates are left out)
    with open(Path(__file__).resolve().parents[1] / "pyproject.toml", "rb") as fh:
        declared = tomllib.load(fh)["project"]["entry-points"][S.ENTRY_POINT_GROUP]
    assert set(declared) == set(BUILTINS)
    for name, target in declared.items():
        module, cls = target.split(":")
        assert getattr(importlib.import_module(module), cls) is get_structure_class(name)
    installed = {ep.name: ep for ep in entry_points(group=S.ENTRY_POINT_GROUP)}
    assert {"ioac", "foac", "foac-free-alpha", "msd"} <= set(installed)
    assert set(BUILTINS) <= set(S.available_structures())
    for name in set(BUILTINS) & set(installed):
        assert installed[name].load() is get_structure_class(name)


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_shape_conventions(name):
    struct = make_structure(name, **BUILTINS[name])
    assert struct.name == name
    p = len(struct.parameters)
    assert all(par.unit for par in struct.parameters)
    s = _s_points()
    theta = _random_theta(struct, 5, np.random.default_rng(1))

    z = struct.impedance(s, theta)
    assert z.shape == (5, s.size) and z.dtype == complex
    z1 = struct.impedance(s, theta[2])
    assert z1.shape == (s.size,)
    np.testing.assert_allclose(z1, z[2], rtol=1e-14)  # BLAS may sum in another order

    jac = struct.jacobian(s, theta)
    assert jac.shape == (5, p, s.size)
    assert struct.jacobian(s, theta[2]).shape == (p, s.size)

    basis = struct.affine_basis(s)
    if struct.is_affine:
        assert basis.phi0.shape == (s.size,) and basis.phi.shape == (p, s.size)
    else:
        assert basis is None
    assert struct.rhp_impedance_zeros(theta).shape == (5,)
    np.testing.assert_array_equal(struct.rhp_impedance_zeros(theta), 0)

    with pytest.raises(ValueError, match="columns"):
        struct.impedance(s, np.ones((2, p + 1)))


#: the capabilities each built-in declares (class attributes, not inferred from its methods)
CAPABILITIES = {
    "ioac": {"is_affine", "has_impedance_terms", "has_time_domain_form"},
    "foac": {"is_affine", "has_impedance_terms", "has_time_domain_form"},
    "foac-free-alpha": {"has_impedance_terms", "has_time_domain_form", "has_affine_sections"},
    "msd": {"is_affine", "has_impedance_terms", "has_impedance_zeros", "has_time_domain_form"},
    "msd-free-alpha": {"has_impedance_terms", "has_time_domain_form", "has_affine_sections"},
    "fmsd": {"is_affine", "has_impedance_terms", "has_time_domain_form"},
}
FLAGS = ("is_affine", "has_impedance_terms", "has_impedance_zeros", "has_time_domain_form", "has_affine_sections")


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_builtins_declare_their_capabilities(name):
    struct = make_structure(name, **BUILTINS[name])
    assert {f for f in FLAGS if getattr(type(struct), f)} == CAPABILITIES[name]
    s = _s_points()
    theta = _random_theta(struct, 3, np.random.default_rng(4))
    assert (struct.affine_basis(s) is not None) == struct.is_affine
    if struct.has_impedance_terms:
        coef, expo = struct.impedance_terms(theta)
        np.testing.assert_allclose((coef[:, None, :] * s[None, :, None] ** expo[:, None, :]).sum(-1),
                                   struct.impedance(s, theta), rtol=1e-12)
    if struct.has_time_domain_form:
        alpha, m_F, b_F, k_F = struct.time_domain_form(dict(zip(struct.param_names, theta[0])))
        np.testing.assert_allclose(m_F * s**alpha + b_F + k_F / s, struct.impedance(s, theta[0]), rtol=1e-12)


def test_a_plain_structure_declares_nothing_and_has_no_time_domain_model(plugin_env):
    ExampleIOAC = importlib.import_module("robust_phri_example_plugin").ExampleIOAC
    assert not any(getattr(ExampleIOAC, f) for f in FLAGS)
    with pytest.raises(ValueError, match="has no time-domain model"):
        ExampleIOAC().time_domain_form({"m_F": 1.0, "b_F": 1.0})


def test_a_capability_must_come_with_its_method():
    params = (rp.Parameter("m_F", "kg", 1.0, 2.0, 1.0), rp.Parameter("b_F", "N s/m", 1.0, 2.0, 1.0))
    with pytest.raises(TypeError, match="is_affine = True but it does not define _affine_basis"):
        type("Declared", (rp.Structure,), {"name": "declared", "parameters": params, "is_affine": True})
    with pytest.raises(TypeError, match="has_time_domain_form = False but it overrides time_domain_form"):
        type("Undeclared", (rp.Structure,), {"name": "undeclared", "parameters": params,
                                              "time_domain_form": lambda self, p: (1.0, 1.0, 1.0, 0.0)})
    # a subclass of a built-in inherits both the declaration and the method
    assert type("Sub", (IOAC,), {}).is_affine


@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_affine_form_and_impedance_match_direct_formula(name):
    settings = BUILTINS[name]
    struct = make_structure(name, **settings)
    s = _s_points()
    theta = _random_theta(struct, 50, np.random.default_rng(2))
    expected = _direct(name, settings, s, theta)
    np.testing.assert_allclose(struct.impedance(s, theta), expected, rtol=1e-12)
    if struct.is_affine:
        np.testing.assert_allclose(struct.affine_basis(s).impedance(theta), expected, rtol=1e-12)
        # the exact Jacobian of an affine structure is its basis
        np.testing.assert_array_equal(struct.jacobian(s, theta)[0], struct.affine_basis(s).phi)


def test_foac_free_alpha_jacobian_matches_finite_differences():
    struct = FOACFreeAlpha()
    s = _s_points()
    theta = _random_theta(struct, 20, np.random.default_rng(3))
    jac = struct.jacobian(s, theta)
    h = 1e-6
    for i in range(3):
        tp, tm = theta.copy(), theta.copy()
        tp[:, i] += h
        tm[:, i] -= h
        fd = (struct.impedance(s, tp) - struct.impedance(s, tm)) / (2 * h)
        np.testing.assert_allclose(jac[:, i, :], fd, rtol=1e-6, atol=1e-8 * np.abs(jac[:, i, :]).max())
    # ∂/∂α of m s^α at s = 0 is the limit 0, not NaN
    assert np.all(struct.jacobian(np.array([0.0]), theta)[:, 2, 0] == 0)


def test_foac_free_alpha_agrees_with_foac_at_fixed_alpha():
    s = _s_points()
    theta = _random_theta(FOAC(alpha=0.4), 10, np.random.default_rng(4))
    z_free = FOACFreeAlpha().impedance(s, np.column_stack([theta, np.full(10, 0.4)]))
    np.testing.assert_allclose(z_free, FOAC(alpha=0.4).impedance(s, theta), rtol=1e-14)


@pytest.mark.parametrize("alpha", [0.0, 2.0, -0.1, 2.5])
def test_foac_free_alpha_rejects_alpha_outside_the_valid_range(alpha):
    with pytest.raises(ValueError, match="outside"):
        FOACFreeAlpha().impedance([1j], [1.0, 1.0, alpha])


def test_msd_with_zero_spring_is_the_ioac():
    s = _s_points()
    theta = _random_theta(IOAC(), 10, np.random.default_rng(5))
    z = MassSpringDamper().impedance(s, np.column_stack([theta, np.zeros(10)]))
    np.testing.assert_array_equal(z, IOAC().impedance(s, theta))


def test_msd_rhp_impedance_zeros_routh():
    # roots of m s² + b s + k: (1, 3, 2) → −1, −2; (1, −3, 2) → 1, 2; (1, 1, −2) → 1, −2
    n = MassSpringDamper().rhp_impedance_zeros([[1, 3, 2], [1, -3, 2], [1, 1, -2], [-1, 1, 2]])
    np.testing.assert_array_equal(n, [0, 2, 1, 1])


# ------------------------------------------------- metrics of the new structures
@pytest.fixture(scope="module")
def paper_problem():
    return parse_problem(
        paper_dict(
            {
                "ioac": {"type": "ioac"},
                "msd": {"type": "msd"},
                "ffa": {"type": "foac-free-alpha"},
                "mfa": {"type": "msd-free-alpha"},
                "foac-0.4": {"type": "foac", "alpha": 0.4},
            }
        ),
        source="test",
    )


def _pade_max_real_pole(m, b, k, corners, plant, order):
    """Largest real part of the closed-loop poles of the msd loop, delay by a Padé approximant.

    1 + P Z_eq / Z_c = 0 with Z_c = (m s² + b s + k)/s, Z_eq = (m_e s² + b_e s + k_e)/s
    ⇔ (m s² + b s + k) den_P + num_P (m_e s² + b_e s + k_e) = 0.
    """
    control = pytest.importorskip("control")  # the robust_phri[control] extra

    num = np.polymul(plant.G.num, plant.H.num)
    den = np.polymul(plant.G.den, plant.H.den)
    delay = plant.G.delay + plant.H.delay
    if delay:
        pn, pd = control.pade(delay, order)
        num, den = np.polymul(num, pn), np.polymul(den, pd)
    worst = -np.inf
    for me, be, ke in corners:
        if me == 0 and be == 0 and ke == 0:
            continue
        char = np.polyadd(np.polymul([m, b, k], den), np.polymul(num, [me, be, ke]))
        worst = max(worst, np.roots(char).real.max())
    return worst


def test_msd_stability_against_closed_loop_poles(paper_problem):
    """Argument principle (kernel and numpy paths) vs. roots of the Padé-approximated loop."""
    ev = paper_problem.evaluator("msd")
    ev_np = rp.DesignEvaluator(
        ev.structure, paper_problem.plant, paper_problem.robustness_corners(), paper_problem.stability_corners(),
        paper_problem.robustness.grid, paper_problem.transparency, use_kernel=False,
    )
    rng = np.random.default_rng(6)
    theta = np.vstack([
        [[5.0, 100.0, 100.0], [0.2, 0.001, 2000.0], [0.5, 5.0, 300.0], [10.0, 50.0, 1500.0]],
        # k_F < 0: Y has an open-loop RHP pole (rhp_impedance_zeros = 1)
        [[5.0, 100.0, -50.0], [5.0, 100.0, -1000.0]],
        np.column_stack([rng.uniform(0.2, 20, 60), rng.uniform(0.001, 200, 60), rng.uniform(0, 2000, 60)]),
    ])
    r, r_np = ev.evaluate(theta), ev_np.evaluate(theta)
    np.testing.assert_array_equal(r["stable"], r_np["stable"])
    # the kernel refines ρ on a 64× finer grid, the numpy path by golden section (see test_kernels)
    np.testing.assert_allclose(r["vector_margin"], r_np["vector_margin"], rtol=0, atol=2e-5, equal_nan=True)

    corners = paper_problem.stability_corners()
    checked = {True: 0, False: 0}
    for i, (m, b, k) in enumerate(theta):
        p8 = _pade_max_real_pole(m, b, k, corners, paper_problem.plant, 8)
        p12 = _pade_max_real_pole(m, b, k, corners, paper_problem.plant, 12)
        if np.sign(p8) != np.sign(p12) or abs(p12) < 0.05:
            continue  # too close to the boundary for the Padé reference to be trusted
        truth = bool(p12 < 0)
        assert r["stable"][i] == truth, (theta[i], p12, r["marginal"][i])
        checked[truth] += 1
    assert checked[True] >= 10 and checked[False] >= 5, checked
    assert r["stable"][0] and not r["stable"][1]


def test_msd_with_zero_spring_evaluates_like_the_ioac(paper_problem):
    theta = np.array([[3.2, 90.0], [1.0, 10.0], [20.0, 300.0], [0.2, 0.001]])
    a = paper_problem.evaluator("ioac").evaluate(theta)
    b = paper_problem.evaluator("msd").evaluate(np.column_stack([theta, np.zeros(4)]))
    for key in ("stable", "vector_margin", "transparency_cost"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-12, equal_nan=True)


def test_foac_free_alpha_evaluates_like_foac(paper_problem):
    theta = np.array([[3.0, 60.0], [10.0, 200.0], [0.5, 1.0], [30.0, 5.0]])
    a = paper_problem.evaluator("foac-0.4").evaluate(theta)
    b = paper_problem.evaluator("ffa").evaluate(np.column_stack([theta, np.full(4, 0.4)]))
    np.testing.assert_array_equal(a["stable"], b["stable"])
    # C is the same formula; ρ: the compiled fine-grid refinement (foac) vs golden section (ffa)
    np.testing.assert_allclose(a["transparency_cost"], b["transparency_cost"], rtol=1e-10)
    np.testing.assert_allclose(a["vector_margin"], b["vector_margin"], rtol=1e-6, equal_nan=True)


# ------------------------------------------------------------- plugin discovery
def _fake_distribution(tmp_path: Path, entry_points_txt: str) -> Path:
    """A minimal installed-distribution record: what pip would write, minus the files."""
    site = tmp_path / "site"
    info = site / "robust_phri_example_plugin-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: robust_phri_example_plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(entry_points_txt)
    return site


@pytest.fixture
def plugin_env(tmp_path, monkeypatch):
    """The example plugin 'installed' through a temporary dist-info on sys.path.

    Also declares a broken plugin (missing module) and one that tries to
    shadow a built-in name.
    """
    site = _fake_distribution(
        tmp_path,
        "[robust_phri.structures]\n"
        "example-ioac = robust_phri_example_plugin:ExampleIOAC\n"
        "example-broken = robust_phri_no_such_module:Nope\n"
        "ioac = robust_phri_example_plugin:ExampleIOAC\n",
    )
    monkeypatch.syspath_prepend(str(PLUGIN_DIR))
    monkeypatch.syspath_prepend(str(site))
    importlib.invalidate_caches()
    S._discover.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the shadowing warning, tested separately
        S._discover()
    yield
    S._discover.cache_clear()
    sys.modules.pop("robust_phri_example_plugin", None)
    monkeypatch.undo()
    importlib.invalidate_caches()
    S._discover.cache_clear()


def _plugin_problem(structures: dict):
    data = paper_dict(structures)
    # a coarse ρ / argument-principle grid keeps the end-to-end runs fast
    data["robustness"]["points_per_decade"] = 40
    return parse_problem(data, source="plugin-test", trusted=True)  # module:Class entries need the opt-in


def test_plugin_is_discovered_without_installation(plugin_env):
    S._discover.cache_clear()
    with pytest.warns(RuntimeWarning) as rec:
        S._discover()  # warns about the shadowing attempt, once
        avail = S.available_structures()
    cls = avail["example-ioac"]
    assert cls.__module__ == "robust_phri_example_plugin" and cls.name == "example-ioac"
    assert get_structure_class("example-ioac") is cls
    # the broken plugin is reported with its name and error, and nothing else breaks
    assert isinstance(avail["example-broken"], StructureLoadError)
    msgs = [str(w.message) for w in rec]
    assert any("example-broken" in m and "no module named" in m for m in msgs)
    # a plugin cannot take over a built-in name
    assert avail["ioac"] is IOAC and get_structure_class("ioac") is IOAC
    assert any("'ioac'" in m and "ignored" in m for m in msgs)
    for name, settings in BUILTINS.items():
        make_structure(name, **settings).impedance([1j], np.ones(len(get_structure_class(name).parameters)))


def test_broken_plugin_error_names_the_plugin(plugin_env):
    with pytest.raises(StructureLoadError, match=r"'example-broken'.*no module named 'robust_phri_no_such_module'"):
        get_structure_class("example-broken")
    with pytest.raises(ProblemError, match=r"structures\.bad\.type.*example-broken"):
        _plugin_problem({"bad": {"type": "example-broken"}})
    # the other structures of the same problem file still load
    pr = _plugin_problem({"ok": {"type": "example-ioac"}, "ioac": {"type": "ioac"}})
    assert set(pr.structures) == {"ok", "ioac"}


def test_unknown_structure_lists_known_names(plugin_env):
    with pytest.raises(StructureLoadError) as exc:
        get_structure_class("no-such-structure")
    msg = str(exc.value)
    assert "'no-such-structure'" in msg
    for name in [*BUILTINS, "example-ioac", "example-broken"]:
        assert name in msg
    with pytest.raises(ProblemError, match=r"structures\.x\.type.*known structures: .*msd"):
        _plugin_problem({"x": {"type": "no-such-structure"}})


def test_plugin_end_to_end_evaluate_and_scan(plugin_env):
    """evaluate and scan on the plugin (numpy path) equal the built-in IOAC (compiled kernel)."""
    rng_m = {"lower": 1.0, "upper": 21.0, "step": 5.0}
    rng_b = {"lower": 10.0, "upper": 210.0, "step": 50.0}
    pr = _plugin_problem({
        "plug": {"type": "example-ioac", "m_F": rng_m, "b_F": rng_b},
        "ioac": {"type": "ioac", "m_F": rng_m, "b_F": rng_b},
    })
    assert not pr.structures["plug"].structure.is_affine
    e_plug = rp.evaluate(pr, "plug", {"m_F": 3.2, "b_F": 90.0})
    e_ref = rp.evaluate(pr, "ioac", {"m_F": 3.2, "b_F": 90.0})
    assert e_plug.structure == "plug" and e_plug.stable
    for key in ("transparency_cost", "cutoff_hz"):
        assert getattr(e_plug, key) == pytest.approx(getattr(e_ref, key), rel=1e-12)
    # ρ: the plugin (not affine) is refined by golden section, the built-in on the fine grid
    assert e_plug.vector_margin == pytest.approx(e_ref.vector_margin, rel=1e-6)

    table = rp.scan(pr, "plug")
    ref = rp.scan(pr, "ioac")
    assert len(table) == 25 and list(table.columns[:2]) == ["m_F", "b_F"]
    assert table["stable"].any()
    np.testing.assert_array_equal(table["stable"], ref["stable"])
    np.testing.assert_allclose(table["vector_margin"], ref["vector_margin"], rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(table["transparency_cost"], ref["transparency_cost"], rtol=1e-12)
    # a scan row is the point evaluation of its parameters
    row = table.iloc[7]
    e = rp.evaluate(pr, "plug", {"m_F": row["m_F"], "b_F": row["b_F"]})
    assert e.transparency_cost == pytest.approx(row["transparency_cost"], rel=1e-12)


def test_plugin_end_to_end_epsilon_front(plugin_env):
    """The ε-constraint front runs on a plugin structure (generic SCP path, no affine form)."""
    epsilon = pytest.importorskip("robust_phri.methods.epsilon")
    pr = _plugin_problem({"plug": {"type": "example-ioac"}})
    front = epsilon.epsilon_front(pr, "plug", n_levels=3).to_frame()
    assert len(front) == 3 and list(front["epsilon"]) == sorted(front["epsilon"], reverse=True)
    assert {"m_F", "b_F", "transparency_cost", "vector_margin", "stable", "status"} <= set(front.columns)
    ok = front[front["stable"]]
    assert len(ok) >= 1
    # verified points: ρ near or above its level, and each is the evaluation of its parameters
    assert np.all(ok["vector_margin"] >= ok["epsilon"] - 1e-2)
    row = ok.iloc[0]
    e = rp.evaluate(pr, "plug", {"m_F": row["m_F"], "b_F": row["b_F"]})
    assert e.transparency_cost == pytest.approx(row["transparency_cost"], rel=1e-9)


def test_module_class_naming_in_a_problem_file(plugin_env):
    pr = _plugin_problem({
        "direct": {"type": "robust_phri_example_plugin:ExampleIOAC"},
        "msd-by-path": {"type": "robust_phri.model.structures.msd:MassSpringDamper", "k_F": {"upper": 100.0, "step": 50.0}},
    })
    assert type(pr.structures["direct"].structure).__name__ == "ExampleIOAC"
    assert isinstance(pr.structures["msd-by-path"].structure, MassSpringDamper)
    assert pr.structures["msd-by-path"].parameters[2].grid().tolist() == [0.0, 50.0, 100.0]
    assert rp.evaluate(pr, "direct", {"m_F": 3.2, "b_F": 90.0}).stable
    with pytest.raises(ProblemError, match="could not be imported"):
        _plugin_problem({"x": {"type": "robust_phri_example_plugin:Missing"}})
    with pytest.raises(ProblemError, match="not a robust_phri Structure subclass"):
        _plugin_problem({"x": {"type": "numpy:ndarray"}})


def test_discovery_is_cached(plugin_env, monkeypatch):
    S._discover()
    calls = []
    monkeypatch.setattr(S, "entry_points", lambda **kw: calls.append(kw) or [])
    S._discover()
    assert calls == []
    S._discover.cache_clear()
    assert S._discover() == {} and len(calls) == 1


@pytest.mark.skipif(not hasattr(S.Structure, "impedance_pairwise"), reason="no pairwise evaluation in this core")
@pytest.mark.parametrize("name", sorted(BUILTINS))
def test_pairwise_impedance_is_the_diagonal(name):
    struct = make_structure(name, **BUILTINS[name])
    s = _s_points()
    theta = _random_theta(struct, s.size, np.random.default_rng(7))
    np.testing.assert_allclose(struct.impedance_pairwise(s, theta), np.diagonal(struct.impedance(s, theta)), rtol=1e-13)


def test_msd_cutoff_with_a_spring_is_finite(paper_problem):
    """The cut-off is measured against the DC gain with the spring, 1/(k_F/P(0) + k_e)."""
    ev = paper_problem.evaluator("msd")
    wc = ev.cutoff_hz(np.array([[3.2, 90.0, 300.0]]), paper_problem.selection_stiffness)
    assert np.isfinite(wc).all()


def test_msd_free_alpha_evaluates_like_msd_and_foac_free_alpha(paper_problem):
    """α = 1 is the msd, k_F = 0 the FOAC free α (through its affine sections, against those structures)."""
    theta = np.array([[3.2, 90.0, 0.0], [1.0, 10.0, 50.0], [20.0, 300.0, 200.0], [0.2, 0.001, 0.0]])
    a = paper_problem.evaluator("msd").evaluate(theta)
    b = paper_problem.evaluator("mfa").evaluate(np.column_stack([theta, np.ones(4)]))
    alpha = np.array([0.4, 0.7, 1.0, 0.2])
    c = paper_problem.evaluator("ffa").evaluate(np.column_stack([theta[:, :2], alpha]))
    d = paper_problem.evaluator("mfa").evaluate(np.column_stack([theta[:, :2], np.zeros(4), alpha]))
    for key in ("stable", "vector_margin", "transparency_cost"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-9, equal_nan=True)
        np.testing.assert_allclose(c[key], d[key], rtol=1e-9, equal_nan=True)


def test_msd_free_alpha_sections_equal_its_numpy_path(paper_problem):
    """The compiled per-α sections give the numpy path's metrics (random designs, shared and distinct α)."""
    from robust_phri.methods.metrics import DesignEvaluator

    spec = paper_problem.structure("mfa")
    rng = np.random.default_rng(4)
    th = np.column_stack([rng.uniform(0.2, 60, 24), rng.uniform(1.0, 400, 24), rng.uniform(0, 400, 24),
                          np.repeat([0.3, 0.55, 0.8, 1.0], 6)])
    fast = paper_problem.evaluator("mfa").evaluate(th)
    slow = DesignEvaluator(spec.structure, paper_problem.plant, paper_problem.robustness_corners(),
                           paper_problem.stability_corners(), paper_problem.robustness.grid,
                           paper_problem.transparency, use_kernel=False).evaluate(th)
    np.testing.assert_array_equal(fast["stable"], slow["stable"])
    for key in ("vector_margin", "transparency_cost"):
        np.testing.assert_allclose(fast[key], slow[key], rtol=1e-6, equal_nan=True)


def test_msd_free_alpha_refuses_designs_outside_its_stability_test():
    with pytest.raises(ValueError, match=r"msd-free-alpha.*alpha = 1\.5"):
        make_structure("msd-free-alpha").impedance([1j], [1.0, 1.0, 1.0, 1.5])
    with pytest.raises(ValueError, match=r"outside"):
        make_structure("fmsd", alpha=1.5)

