"""The robot problems of problems/ (issue 13): `robust-phri run` completes, and its stability verdicts
agree with the independent closed-loop check of tests/robot_reference.py in every stability scenario.

* every design the outputs report stable (grid, weighted-sum and ε fronts, selection tables; at most
  :data:`MAX_STABLE` per problem) is stable at every corner of every stability scenario
  ("marginal", within :data:`robot_reference.BOUNDARY` of the boundary, is accepted);
* a sample of grid designs reported unstable (not marginal) is unstable, or marginal, in at least one
  stability scenario; where the scan table has per-scenario columns ``stable_<scenario>``, each
  scenario's verdict is checked the same way.

Every problem runs on a reduced copy written to tmp_path (:func:`_coarsened`): the m_F and b_F grid steps doubled
(the same ranges, a quarter of the designs), 6 ε levels instead of 20; the paper problem also with two structures,
no published-values file or virtual experiment and a two-order, two-level optimal-order section.  Every stage of
`run` still runs (scan, ε-fronts, boundaries, box vs corners, selections, figures), on each problem's own plant,
scenarios and structures; the verdicts checked are those of the reduced outputs.
"""

from __future__ import annotations

import importlib.util
import math
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import robust_phri as rp
from robust_phri.applications.cli import main

import robot_reference as ref

ROOT = Path(__file__).resolve().parents[1]
PROBLEMS = ROOT / "problems"
#: reported-stable designs checked per problem (selected designs first, then ε-, grid and weighted-sum fronts)
MAX_STABLE = 50
#: reported-unstable grid designs checked per problem
N_UNSTABLE = 15


def _gantry_model():
    spec = importlib.util.spec_from_file_location("make_gantry_frd", Path(__file__).with_name("make_gantry_frd.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------ reduced copies
def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f'"{k}" = {_toml_value(x)}' for k, x in v.items()) + " }"
    raise TypeError(type(v))


def _dump_toml(data: dict) -> str:
    """A problem dictionary as TOML: one line per top-level table, as (nested) inline tables."""
    return "".join(f'"{k}" = {_toml_value(v)}\n' for k, v in data.items())


#: ε levels per structure of every reduced copy (the problem files ask for 20, the paper 100): the ε-fronts are
#: most of a run's time; the levels still span each front's ρ range, and every ε-front design is checked
EPSILON_LEVELS = 6


def _coarsened(name: str, folder: Path, factor: float = 2.0, **report) -> dict:
    """problems/<name>.toml with every m_F / b_F grid step times ``factor`` (a quarter of the designs, the same
    ranges), :data:`EPSILON_LEVELS` ε levels and the ``report`` settings given; its data files copied beside it."""
    d = tomllib.loads((PROBLEMS / f"{name}.toml").read_text())
    d["problem"]["name"] = f"{name}_reduced"
    for s in d["structures"].values():  # other parameters (k_F, a free alpha) keep their grids
        for p in ("m_F", "b_F"):
            s[p]["step"] *= factor
    d.setdefault("report", {}).update(epsilon_levels=EPSILON_LEVELS, **report)
    frd = d["plant"].get("frd")
    if frd:  # a relative data path resolves in the copy's folder
        (folder / frd).write_bytes((PROBLEMS / frd).read_bytes())
    return d


def _write(d: dict, folder: Path) -> Path:
    path = folder / f"{d['problem']['name']}.toml"
    path.write_text(_dump_toml(d))
    return path


def _paper_reduced(folder: Path) -> Path:
    """The paper problem: ioac and foac-0.4 on a 50 x 50 grid, no published-values file, no virtual experiment,
    an optimal-order section of two orders at two levels."""
    d = _coarsened("aydin2020", folder)
    grid = {"m_F": {"lower": 0.2, "upper": 100.0, "step": 2.0}, "b_F": {"lower": 0.001, "upper": 500.0, "step": 10.0}}
    d["structures"] = {"ioac": {"type": "ioac", **grid}, "foac-0.4": {"type": "foac", "alpha": 0.4, **grid}}
    d.pop("simulation")
    d["report"].pop("published")
    d["report"]["optimal_order"].update(levels=[0.5, 0.6], alphas=[0.4, 1.0], grid_alphas=[0.4, 1.0])
    return _write(d, folder)


def _reduced(name: str, factor: float = 2.0):
    """A function writing the reduced copy of problems/<name>.toml into a folder."""
    return lambda folder: _write(_coarsened(name, folder, factor), folder)


#: name → (a function writing a reduced copy into a folder, FRD model or None)
CASES = {
    "rehab_msd": (_reduced("rehab_msd"), None),
    "exo_unstable": (_reduced("exo_unstable"), None),
    "gantry_frd": (_reduced("gantry_frd"), "gantry"),
    "cobot_resonance": (_reduced("cobot_resonance"), None),
    "franka_contact": (_reduced("franka_contact"), None),
    "aydin2020": (_paper_reduced, None),
}
_RUNS: dict = {}


def _run(name: str, tmp_path_factory):
    """(exit status, output folder, problem, FRD model) of `robust-phri run` on case ``name``, run once."""
    if name not in _RUNS:
        src, frd = CASES[name]
        folder = tmp_path_factory.mktemp(name)
        path = src(folder)
        out = folder / "out"
        rc = main(["run", str(path), "--out", str(out), "--quiet"])
        model = _gantry_model().rational_model() if frd == "gantry" else None
        _RUNS[name] = (rc, out, rp.load_problem(path), model)
    return _RUNS[name]


# ---------------------------------------------------------------- collection
def _reported_stable(problem, out: Path) -> pd.DataFrame:
    """Designs the outputs report stable: structure, parameters, source."""
    frames = []
    for f in sorted((out / "data").glob("selection_*_*.csv")) if (out / "data").is_dir() else []:
        t = pd.read_csv(f)
        frames.append(t.assign(source=f.name))
    for sid in problem.structures:
        for fname in ("front_epsilon.csv", "front_grid.csv", "front_weighted_sum.csv"):
            f = out / sid / fname
            if f.is_file():
                t = pd.read_csv(f)
                if "stable" in t:
                    t = t[t["stable"].astype(bool)]
                frames.append(t.assign(structure=sid, source=f"{sid}/{fname}"))
    rows = []
    for t in frames:
        for _, r in t.iterrows():
            sid = r["structure"]
            names = problem.structures[sid].param_names
            if all(n in r and np.isfinite(r[n]) for n in names):
                rows.append({"structure": sid, "source": r["source"], **{n: float(r[n]) for n in names}})
    df = pd.DataFrame(rows)
    if df.empty:
        return df
    pcols = [c for c in df.columns if c not in ("structure", "source")]
    df = df.drop_duplicates(subset=["structure", *pcols]).reset_index(drop=True)
    # selections first, then a spread over the fronts
    first = df[df["source"].str.startswith("selection_")]
    rest = df.drop(first.index)
    take = max(0, MAX_STABLE - len(first))
    if len(rest) > take:
        rest = rest.iloc[np.linspace(0, len(rest) - 1, take).round().astype(int)]
    return pd.concat([first, rest]).head(MAX_STABLE)


def _params(problem, sid, row) -> dict:
    return {n: float(row[n]) for n in problem.structures[sid].param_names}


# --------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", list(CASES))
def test_run_completes(name, tmp_path_factory):
    rc, out, problem, _ = _run(name, tmp_path_factory)
    assert rc == 0, f"robust-phri run {name}: exit {rc}"
    assert (out / "report.md").is_file()
    for sid in problem.structures:
        assert (out / sid / "grid.parquet").is_file()


@pytest.mark.parametrize("name", list(CASES))
def test_reported_stable_designs_are_stable(name, tmp_path_factory):
    rc, out, problem, model = _run(name, tmp_path_factory)
    designs = _reported_stable(problem, out)
    assert len(designs) > 0, f"{name}: no design reported stable in the outputs (exit {rc})"
    wrong = []
    for _, d in designs.iterrows():
        v = ref.design_verdicts(problem, d["structure"], _params(problem, d["structure"], d), model)
        bad = {sc: x for sc, x in v.items() if x[0] not in ("stable", "marginal")}
        if bad:
            wrong.append(f"{d['source']}: {d['structure']} {_params(problem, d['structure'], d)} -> {bad}")
    assert not wrong, f"{name}: {len(wrong)} of {len(designs)} reported-stable designs are not stable:\n" + "\n".join(wrong[:10])


@pytest.mark.parametrize("name", list(CASES))
def test_reported_unstable_designs_are_unstable(name, tmp_path_factory):
    rc, out, problem, model = _run(name, tmp_path_factory)
    rng = np.random.default_rng(13)
    wrong, n = [], 0
    for sid in problem.structures:
        f = out / sid / "grid.parquet"
        if not f.is_file():
            continue
        t = pd.read_parquet(f)
        per = [sc for sc in problem.stability_scenarios if f"stable_{sc}" in t]
        unstable = t[~t["stable"].astype(bool) & ~t["marginal"].astype(bool)]
        pick = unstable.iloc[rng.choice(len(unstable), size=min(N_UNSTABLE // len(problem.structures) + 1, len(unstable)), replace=False)]
        stable = t[t["stable"].astype(bool)]
        if per and len(stable):  # per-scenario columns: also reported-stable rows, each scenario checked
            pick = pd.concat([pick, stable.iloc[rng.choice(len(stable), size=min(5, len(stable)), replace=False)]])
        for _, r in pick.iterrows():
            n += 1
            p = _params(problem, sid, r)
            v = ref.design_verdicts(problem, sid, p, model)
            if not r["stable"] and not any(x[0] in ("unstable", "marginal") for x in v.values()):
                wrong.append(f"{sid} {p}: reported unstable, reference {v}")
            for sc in per:
                got = v[sc][0]
                if bool(r[f"stable_{sc}"]) and got not in ("stable", "marginal"):
                    wrong.append(f"{sid} {p}: stable_{sc} reported True, reference {v[sc]}")
                if not bool(r[f"stable_{sc}"]) and not r["marginal"] and got not in ("unstable", "marginal"):
                    wrong.append(f"{sid} {p}: stable_{sc} reported False, reference {v[sc]}")
    assert n > 0, f"{name}: no grid design reported unstable"
    assert not wrong, f"{name}: {len(wrong)} of {n} verdicts disagree with the closed-loop roots:\n" + "\n".join(wrong[:10])


# ------------------------------------------------------------- the problems
@pytest.mark.parametrize("path", sorted(PROBLEMS.glob("*.toml")), ids=lambda p: p.stem)
def test_every_problem_states_z_ref_and_a_contact_stiffness(path):
    """z_ref is explicit; [selection] stiffness lies inside a contact (k_eq > 0 lower bound) scenario if there is one."""
    if path.stem == "aydin2020_published":
        pytest.skip("published values, not a problem")
    d = tomllib.loads(path.read_text())
    assert "z_ref" in d["transparency"], f"{path.name}: transparency.z_ref is not stated"
    k = d["selection"]["stiffness"]
    contact = [s for s in d["scenarios"].values() if s["k_eq"][0] > 0]
    if contact:
        assert any(s["k_eq"][0] <= k <= s["k_eq"][1] for s in contact), f"{path.name}: selection.stiffness {k} in no contact box"


def test_gantry_csv_is_the_sampled_model(tmp_path):
    """problems/gantry_frd.csv is what make_gantry_frd.py writes (regenerated: identical text) and the package reads it."""
    mod = _gantry_model()
    pb = rp.load_problem(PROBLEMS / "gantry_frd.toml")
    f = mod.FREQUENCIES_HZ
    np.testing.assert_allclose(pb.plant(2j * np.pi * f), mod.plant(2j * np.pi * f), rtol=1e-12)
    data = pd.read_csv(mod.CSV, comment="#")
    np.testing.assert_array_equal(data["frequency_hz"], f)
    assert mod.main(tmp_path / "gantry_frd.csv").read_text() == mod.CSV.read_text()  # regenerated: identical
    np.testing.assert_allclose(data["real"] + 1j * data["imag"], mod.plant(2j * np.pi * f), rtol=1e-15, atol=0)


def test_exo_plant_is_open_loop_unstable_and_some_designs_stabilise_it():
    """exo_unstable.toml: one RHP pole of G (+0.4975 rad/s); closed-loop roots stable for IOAC (2, 80), not (2, 500)."""
    pb = rp.load_problem(PROBLEMS / "exo_unstable.toml")
    assert pb.plant.rhp_poles() == 1
    np.testing.assert_allclose(max(pb.plant.G.poles().real), 0.49752469, rtol=1e-6)
    assert all(v[0] == "stable" for v in ref.design_verdicts(pb, "ioac", {"m_F": 2.0, "b_F": 80.0}).values())
    assert ref.design_verdicts(pb, "ioac", {"m_F": 2.0, "b_F": 500.0})["strapped"][0] == "unstable"


# ---------------------------------------------------------- the reference
@pytest.mark.parametrize("delay", [0.002, 0.0025, 0.003, 0.004, 0.0152])
def test_pade_phase_error_below_tolerance_up_to_omega_star(delay):
    """The (10, 10) Padé approximant's phase error is < 1e-3 rad for ω ≤ ω* ≈ 4.5/T (all-pass: |R| = 1)."""
    w_star = ref.pade_valid_omega(delay)
    assert w_star * delay > 4.0
    w = np.linspace(0, w_star, 2000)
    pn, pd = ref.pade(delay)
    r = np.polyval(pn, 1j * w) / np.polyval(pd, 1j * w)
    np.testing.assert_allclose(np.abs(r), 1.0, rtol=1e-12)
    assert np.max(np.abs(np.angle(r * np.exp(1j * w * delay)))) <= ref.PADE_PHASE_TOL


@pytest.mark.parametrize("stype,params,alpha", [
    ("ioac", {"m_F": 2.0, "b_F": 30.0}, None),
    ("msd", {"m_F": 2.0, "b_F": 30.0, "k_F": 100.0}, None),
    ("foac", {"m_F": 5.0, "b_F": 20.0}, 0.5),
    ("foac", {"m_F": 5.0, "b_F": 20.0}, 0.6),
    ("ioac", {"m_F": -1.0, "b_F": 20.0}, None),
    ("ioac", {"m_F": 0.05, "b_F": 1.0}, None),
])
@pytest.mark.parametrize("corner", [(0.0, 0.0, 0.0), (3.0, 30.0, 400.0), (3.0, 0.0, 3000.0)])
def test_roots_and_nyquist_agree(stype, params, alpha, corner):
    """The two reference methods agree (roots with Padé delay vs. dense Nyquist with the exact delay),
    on the Franka-like plant of issue 13, whenever neither is marginal."""
    G = (np.array([5684.89]), np.array([1.0, 120.637, 5684.89]))
    H = (np.array([63165.5]), np.array([1.0, 355.431, 63165.5]))
    num, den, delay = np.polymul(G[0], H[0]), np.polymul(G[1], H[1]), 0.003
    v, method, m = ref.check_corner(stype, params, alpha, (num, den, delay), corner)
    assert method == "roots"
    n_rhp, dist = ref.nyquist_margin(stype, params, alpha, num, den, delay, corner)
    if v == "marginal" or dist < ref.BOUNDARY:
        pytest.skip("marginal")
    assert (v == "stable") == (n_rhp == 0), (v, m, n_rhp, dist)


def test_reference_sees_the_issue_13_rhp_zero_case():
    """IOAC m_F = -1, b_F = 20 on the paper plant is closed-loop unstable (issue 13 item 1: Re s of +20 to +63 1/s)."""
    pb = rp.load_problem(PROBLEMS / "aydin2020.toml")
    v = ref.design_verdicts(pb, "ioac", {"m_F": -1.0, "b_F": 20.0})
    assert v["S1"][0] == "unstable"
    assert math.isfinite(v["S1"][2])


# ------------------------------------------------------- docs/problem-files.md
# its `python -c` lines and `evaluate --json` claims are run by tests/test_docs.py
def test_problem_files_page_numbers():
    """The grid size, the toml snippets and the settings the problem-files page states."""
    sec = (ROOT / "docs" / "problem-files.md").read_text(encoding="utf-8")
    pb = rp.load_problem(PROBLEMS / "rehab_msd.toml")
    assert math.prod(len(a) for a in pb.structures["msd"].grid_axes()) == 2016 and "2016 `msd` designs" in sec
    # every toml snippet of the section is verbatim in the worked example's file (the plant-set one in its own)
    toml_text = (PROBLEMS / "cobot_resonance.toml").read_text()
    plants_text = (PROBLEMS / "aydin2020_plants.toml").read_text()
    import re

    for block in re.findall(r"```toml\n(.*?)```", sec, re.S):
        text = plants_text if "[plants." in block else toml_text
        for ln in block.splitlines():
            assert ln in text, ln
    pb = rp.load_problem(PROBLEMS / "cobot_resonance.toml")
    assert pb.transparency.z_ref == 150.0 and pb.selection_stiffness == 1500.0
