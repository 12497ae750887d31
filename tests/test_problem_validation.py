"""Problem-file validation: random mutations of the paper problem, targeted error cases, the CLI.

Every malformed problem must either load, and then give finite metrics for a
sample design (NaN only where documented: ``vector_margin`` of a design that
is not stable, ``cutoff_hz`` without a 3 dB drop on its grid), or fail with a
one-line :class:`ProblemError` that names the source and a field path.
Nothing else may escape.
"""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import robust_phri as rp
from robust_phri.applications.cli import main
from robust_phri.methods.metrics import DesignEvaluator, FrequencyGrid
from robust_phri.methods.problem import ProblemError, parse_problem

from conftest import PAPER, paper_dict

SOURCE = "mutated.toml"
TOP = {"problem", "plant", "scenarios", "robustness", "stability", "transparency", "selection", "weighted_sum",
       "structures", "report", "simulation"}
#: outcome counts of the property test (printed by test_zz_summary)
OUTCOMES: Counter = Counter()
EXAMPLES = 500
SCALED_EXAMPLES = 300


# ------------------------------------------------------------ mutation machinery
def _nodes(d, prefix=()):
    """Every (path, value) below ``d``: tables, lists and leaves."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        p = prefix + (k,)
        out.append(p)
        out.extend(_nodes(v, p))
    return out


def _parent(d, path):
    for k in path[:-1]:
        d = d[k]
    return d


NASTY = st.sampled_from([
    math.nan, math.inf, -math.inf, 0, 0.0, -0.0, -1, -1.0, 1, 1e-300, 1e300, -1e300, 1e12, 1.1e12, 1e-12, 5e-324,
    2**63 - 1, -(2**63), True, False, "", "e", "S1", "ioac", "foac", "msd", "foac-free-alpha", "nope", "os:path",
    "corners", "linear", "log", "1.0", [], [1.0], [0.0, 0.0], [1.0, 2.0, 3.0], [5.0, 1.0], {}, {"lower": 1.0},
])
NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
)
VALUES = st.one_of(
    NASTY,
    NUMBERS,
    st.text(max_size=4),
    st.lists(st.one_of(NUMBERS, st.text(max_size=2)), max_size=3),
    st.dictionaries(st.sampled_from(["lower", "upper", "step", "spacing", "num", "den", "x"]), NUMBERS, max_size=2),
)


def _mutate(data, d) -> list[tuple]:
    """Apply 1–3 random mutations to ``d`` in place; return the mutated paths."""
    paths = []
    for _ in range(data.draw(st.integers(1, 3), label="n_mutations")):
        nodes = _nodes(d)
        if not nodes:
            break
        path = data.draw(st.sampled_from(nodes), label="path")
        parent, key = _parent(d, path), path[-1]
        old = parent[key]
        kind = data.draw(st.sampled_from(["replace", "replace", "scale", "scale", "negate", "delete", "extra"]), label="kind")
        if kind == "scale" and isinstance(old, (int, float)) and not isinstance(old, bool):
            parent[key] = old * 10.0 ** data.draw(st.integers(-16, 16), label="exponent")
        elif kind == "negate" and isinstance(old, (int, float)) and not isinstance(old, bool):
            parent[key] = -old
        elif kind == "delete":
            if isinstance(parent, dict):
                del parent[key]
            else:
                parent.pop(key)
        elif kind == "extra" and isinstance(old, dict):
            old[data.draw(st.sampled_from(["x", "lower", "alpha", "delay", "m_F", "step", "description"]), label="new")] = \
                data.draw(VALUES, label="new_value")
        else:
            parent[key] = data.draw(VALUES, label="value")
        paths.append(path)
    return paths


def _check_error(exc: ProblemError, paths) -> str:
    msg = str(exc)
    assert "\n" not in msg and "\r" not in msg, msg
    assert msg.startswith(f"{SOURCE}: "), msg
    field = msg[len(SOURCE) + 2 :].split(": ", 1)
    assert len(field) == 2 and field[0] and field[1], msg
    head = field[0].split(".")[0].split("[")[0]
    assert head in TOP or head == "<top level>" or any(head == repr(p[0]) or head == p[0] for p in paths), msg
    return field[0]


def _sample_metrics(problem, spec):
    """Evaluate one design (the grid midpoint) on a reduced robustness grid."""
    g = problem.robustness.grid
    grid = FrequencyGrid(g.f_min_hz, g.f_max_hz, min(g.points_per_decade, 10))
    theta = np.array([[a[a.size // 2] for a in spec.grid_axes()]])
    ev = DesignEvaluator(spec.structure, problem.plant, problem.robustness_corners(), problem.stability_corners(),
                         grid, problem.transparency)
    with np.errstate(all="ignore"):
        r = ev.evaluate(theta)
        wc = ev.cutoff_hz(theta, problem.selection_stiffness)
    return theta, r, wc


@settings(max_examples=EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])
@given(st.data())
def test_mutated_problem_loads_or_fails_cleanly(data):
    d = copy.deepcopy(_PAPER)
    paths = _mutate(data, d)
    _load_or_fail_cleanly(d, paths)


def _load_or_fail_cleanly(d, paths):
    """A mutated problem either loads with finite metrics or raises a ProblemError naming a mutated field."""
    try:
        problem = parse_problem(d, source=SOURCE)
    except ProblemError as exc:
        _check_error(exc, paths)
        OUTCOMES["ProblemError"] += 1
        return
    except Exception as exc:  # pragma: no cover - the failure this test looks for
        OUTCOMES["other"] += 1
        raise AssertionError(f"mutations {paths} raised {type(exc).__name__}: {exc}") from exc
    _assert_finite(problem, paths)
    OUTCOMES["loaded"] += 1


def _assert_finite(problem, paths):
    for spec in problem.structures.values():
        _assert_finite_design(problem, spec, paths)


def _assert_finite_design(problem, spec, paths):
    theta, r, wc = _sample_metrics(problem, spec)
    ctx = f"mutations {paths}, {spec.id} theta {theta}: {r}"
    stable = bool(r["stable"][0])
    assert np.isfinite(r["transparency_cost"][0]), ctx
    assert np.isfinite(r["min_return_difference"][0]) and r["min_return_difference"][0] >= 0, ctx
    assert np.isfinite(r["vector_margin"][0]) == stable, ctx  # NaN exactly when not stable
    assert r["rhp_poles"][0] >= -1 and (r["rhp_poles"][0] == 0 or not stable), ctx
    assert not (stable and r["marginal"][0]), ctx
    assert np.isnan(wc[0]) or (np.isfinite(wc[0]) and wc[0] > 0), ctx


_PAPER = paper_dict()


def _numeric_paths(d):
    return [p for p in _nodes(d) if isinstance(_parent(d, p)[p[-1]], (int, float))
            and not isinstance(_parent(d, p)[p[-1]], bool)]


@settings(max_examples=SCALED_EXAMPLES, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(st.data())
def test_rescaled_problem_loads_or_fails_cleanly(data):
    """Numbers only: rescaled by 10^k, negated, zeroed or made tiny, so that many variants still load."""
    d = copy.deepcopy(_PAPER)
    paths = []
    for _ in range(data.draw(st.integers(1, 4), label="n_mutations")):
        path = data.draw(st.sampled_from(_numeric_paths(d)), label="path")
        parent = _parent(d, path)
        old = parent[path[-1]]
        op = data.draw(st.sampled_from(["scale", "scale", "scale", "negate", "zero", "tiny", "huge"]), label="op")
        parent[path[-1]] = {"scale": lambda: old * 10.0 ** data.draw(st.integers(-12, 12), label="k"),
                            "negate": lambda: -old, "zero": lambda: 0.0, "tiny": lambda: 1e-300,
                            "huge": lambda: 1e11}[op]()
        paths.append(path)
    _load_or_fail_cleanly(d, paths)


# ------------------------------------------------------------- targeted cases
def _set(path, value):
    def f(d):
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        parent[path[-1]] = value
    return f


def _delete(path):
    def f(d):
        parent = d
        for k in path[:-1]:
            parent = parent[k]
        del parent[path[-1]]
    return f


FOAC = ("structures", "foac-0.7")
CASES = [
    # unknown keys
    ("unknown top key", _set(("plot",), {}), "plot", None),
    ("unknown plant key", _set(("plant", "K"), {"num": [1.0], "den": [1.0]}), "plant.K", None),
    ("unknown range key", _set(FOAC + ("m_F", "stride"), 2), "structures.foac-0.7.m_F.stride", None),
    ("misspelled parameter", _set(FOAC + ("m_f",), {"lower": 1.0}), "structures.foac-0.7.m_f", None),
    ("setting of a structure without settings", _set(("structures", "ioac", "alpha"), 0.5), "structures.ioac.alpha", "0.5"),
    ("missing key", _delete(("robustness", "scenario")), "robustness.scenario", None),
    ("missing setting", _delete(FOAC + ("alpha",)), "structures.foac-0.7.alpha", None),
    # wrong types
    ("string for a number", _set(("scenarios", "S1", "k_eq"), [0.0, "600"]), "scenarios.S1.k_eq[1]", "'600'"),
    ("list for a table", _set(("plant", "G"), [1.0, 2.0]), "plant.G", "[1.0, 2.0]"),
    ("table for a list", _set(("plant", "H", "num"), {"a": 1}), "plant.H.num", "{'a': 1}"),
    ("bool for a number", _set(("robustness", "k_eq"), True), "robustness.k_eq", "True"),
    ("list of lists of scenarios", _set(("stability", "scenarios"), [["S1"]]), "stability.scenarios[0]", "['S1']"),
    ("number for a string", _set(("problem", "name"), 3), "problem.name", "3"),
    ("spacing not a string", _set(FOAC + ("m_F", "spacing"), 1), "structures.foac-0.7.m_F.spacing", "1"),
    ("string for the step", _set(FOAC + ("b_F", "step"), "fine"), "structures.foac-0.7.b_F.step", "'fine'"),
    # ranges
    ("lower > upper", _set(FOAC + ("m_F", "upper"), 0.1), "structures.foac-0.7.m_F.upper", "0.1"),
    ("scenario lower > upper", _set(("scenarios", "S2", "k_eq"), [1210.0, 610.0]), "scenarios.S2.k_eq", "[1210.0, 610.0]"),
    ("negative mass", _set(("scenarios", "S1", "m_eq"), [-1.0, 5.0]), "scenarios.S1.m_eq[0]", "-1.0"),
    ("negative damping", _set(("scenarios", "S3", "b_eq"), [0.0, -41.0]), "scenarios.S3.b_eq[1]", "-41.0"),
    ("negative stiffness", _set(("robustness", "k_eq"), -600.0), "robustness.k_eq", "-600.0"),
    ("NaN stiffness", _set(("scenarios", "S1", "k_eq"), [0.0, math.nan]), "scenarios.S1.k_eq[1]", "nan"),
    ("NaN parameter bound", _set(FOAC + ("b_F", "lower"), math.nan), "structures.foac-0.7.b_F.lower", "nan"),
    ("inf parameter bound", _set(FOAC + ("b_F", "upper"), math.inf), "structures.foac-0.7.b_F.upper", "inf"),
    ("huge mass", _set(("scenarios", "S1", "m_eq"), [0.0, 1e300]), "scenarios.S1.m_eq[1]", "1e+300"),
    ("huge integer", _set(("selection", "stiffness"), 10**400), "selection.stiffness", None),
    ("zero controller impedance", _set(("structures", "ioac"), {"m_F": {"lower": 0.0, "upper": 1.0, "step": 0.5},
                                                                "b_F": {"lower": 0.0, "upper": 1.0, "step": 0.5}}),
     "structures.ioac", "'m_F': 0.0, 'b_F': 0.0"),
    # steps and grids
    ("zero step", _set(FOAC + ("m_F", "step"), 0.0), "structures.foac-0.7.m_F.step", "0.0"),
    ("negative step", _set(FOAC + ("m_F", "step"), -0.1), "structures.foac-0.7.m_F.step", "-0.1"),
    ("step larger than the range", _set(FOAC + ("b_F", "step"), 1000.0), "structures.foac-0.7.b_F.step", "1000.0"),
    ("log step not a ratio", _set(FOAC + ("b_F",), {"spacing": "log", "lower": 0.1, "step": 0.5}),
     "structures.foac-0.7.b_F.step", "0.5"),
    ("grid too large (one axis)", _set(FOAC + ("m_F", "step"), 1e-9), "structures.foac-0.7.m_F.step", "1e-09"),
    ("grid too large (product)", lambda d: (d["structures"]["ioac"]["m_F"].update(step=0.01),
                                            d["structures"]["ioac"]["b_F"].update(step=0.01)),
     "structures.ioac", "points"),
    ("robustness grid too dense", _set(("robustness", "points_per_decade"), 50000), "robustness.points_per_decade", "50000"),
    ("cost grid too large", _set(("transparency", "n_points"), 10**7), "transparency.n_points", "10000000"),
    ("non-integer grid count", _set(("transparency", "n_points"), 20.5), "transparency.n_points", "20.5"),
    ("w_step too small", _set(("weighted_sum", "w_step"), 1e-9), "weighted_sum.w_step", "1e-09"),
    # frequency ranges
    ("empty robustness range", _set(("robustness", "f_max_hz"), 0.01), "robustness.f_max_hz", "0.01"),
    ("empty transparency range", _set(("transparency", "f_min_hz"), 30.0), "transparency.f_max_hz", "30.0"),
    ("zero frequency", _set(("robustness", "f_min_hz"), 0.0), "robustness.f_min_hz", "0.0"),
    ("frequency out of limits", _set(("robustness", "f_max_hz"), 1e300), "robustness.f_max_hz", "1e+300"),
    # alpha
    ("alpha too large", _set(FOAC + ("alpha",), 2.5), "structures.foac-0.7.alpha", "2.5"),
    ("alpha zero", _set(FOAC + ("alpha",), 0.0), "structures.foac-0.7.alpha", "0.0"),
    ("alpha negative", _set(FOAC + ("alpha",), -0.7), "structures.foac-0.7.alpha", "-0.7"),
    ("alpha NaN", _set(FOAC + ("alpha",), math.nan), "structures.foac-0.7.alpha", "nan"),
    ("alpha a string", _set(FOAC + ("alpha",), "0.7"), "structures.foac-0.7.alpha", "'0.7'"),
    ("free alpha range out of (0, 2)", _set(("structures", "ffa"), {"type": "foac-free-alpha",
                                                                    "alpha": {"lower": 0.5, "upper": 2.5, "step": 0.5}}),
     "structures.ffa.alpha.upper", "2.5"),
    # plant
    ("improper plant", _set(("plant", "H", "num"), [1.0, 0.0, 207.0]), "plant.H.num", "[1.0, 0.0, 207.0]"),
    ("NaN plant coefficient", _set(("plant", "G", "den"), [1.0, math.nan, 916.2729]), "plant.G.den[1]", "nan"),
    ("inf plant coefficient", _set(("plant", "G", "num"), [math.inf]), "plant.G.num[0]", "inf"),
    ("all-zero numerator", _set(("plant", "G", "num"), [0.0, 0.0]), "plant.G.num", "[0.0, 0.0]"),
    ("empty denominator", _set(("plant", "G", "den"), []), "plant.G.den", "[]"),
    ("leading zero of the denominator", _set(("plant", "H", "den"), [0.0, 1.0, 207.0]), "plant.H.den[0]", "[0.0, 1.0, 207.0]"),
    ("pole at s = 0", _set(("plant", "H", "den"), [1.0, 0.0]), "plant.H.den", "[1.0, 0.0]"),
    ("poles on the imaginary axis", _set(("plant", "G", "den"), [1.0, 0.0, 916.2729]), "plant.G.den", "[1.0, 0.0, 916.2729]"),
    ("RHP pole inside the indentation", _set(("plant", "H", "den"), [1.0, -0.01]), "plant.H.den", "[1.0, -0.01]"),
    ("negative delay", _set(("plant", "G", "delay"), -0.0152), "plant.G.delay", "-0.0152"),
    ("huge delay", _set(("plant", "G", "delay"), 1e9), "plant.G.delay", "1000000000.0"),
    ("plant response overflows", _set(("plant", "G"), {"num": [1.0], "den": [1.0] + [0.0] * 90 + [1.0]}),
     "plant", None),
    # structures and scenarios
    ("unknown structure", _set(("structures", "ioac", "type"), "pid"), "structures.ioac.type", "pid"),
    ("unimportable structure", _set(("structures", "ioac", "type"), "no_such_module:X"), "structures.ioac.type", "no_such_module"),
    ("structure not a table", _set(("structures", "ioac"), "ioac"), "structures.ioac", "'ioac'"),
    ("no structures", _set(("structures",), {}), "structures", "{}"),
    ("unknown robustness scenario", _set(("robustness", "scenario"), "S9"), "robustness.scenario", "'S9'"),
    ("worst case", _set(("robustness", "worst_case"), "mean"), "robustness.worst_case", "'mean'"),
    ("log base 1", _set(("transparency", "log_base"), 1), "transparency.log_base", "1"),
    ("log base a word", _set(("transparency", "log_base"), "ten"), "transparency.log_base", "'ten'"),
    ("newline in a key", _set(("scenarios", "S1", "m\neq"), [0.0, 1.0]), "scenarios.S1.'m\\neq'", None),
]


@pytest.mark.parametrize("what,mutate,path,value", CASES, ids=[c[0] for c in CASES])
def test_targeted_error(what, mutate, path, value):
    d = paper_dict()
    mutate(d)
    with pytest.raises(ProblemError) as info:
        parse_problem(d, source=SOURCE)
    msg = str(info.value)
    assert "\n" not in msg and "np.float64" not in msg, msg  # plain numbers
    assert msg.startswith(f"{SOURCE}: {path}: "), msg
    if value is not None:
        assert value in msg, msg


def test_paper_problem_and_edge_values_load():
    """Valid edge cases are accepted: equal bounds, an open-loop unstable plant, α near 2, a log grid."""
    d = paper_dict()
    d["scenarios"]["S1"]["m_eq"] = [5.0, 5.0]
    d["simulation"]["m_h"] = 5.0  # the human arm stays inside the S1 box
    d["plant"]["H"]["den"] = [1.0, -1.0]  # RHP pole outside the indentation: counted by the test
    d["structures"]["foac-0.7"]["alpha"] = 1.99
    d["structures"]["ioac"]["b_F"] = {"lower": 0.1, "upper": 100.0, "step": 2.0, "spacing": "log"}
    d["structures"]["ioac"]["m_F"] = {"lower": 1.0, "upper": 1.0}
    pb = parse_problem(d, source=SOURCE)
    assert pb.plant.rhp_poles() == 1
    assert pb.structures["ioac"].grid_size() == 10


def test_toml_nan_inf_and_syntax(tmp_path):
    text = PAPER.read_text()
    cases = {
        "nan.toml": (text.replace("k_eq = 600.0", "k_eq = nan"), "robustness.k_eq", "nan"),
        "inf.toml": (text.replace("z_ref = 34.9", "z_ref = inf"), "transparency.z_ref", "inf"),
        "str.toml": (text.replace("n_points = 21", 'n_points = "21"'), "transparency.n_points", "'21'"),
        "list.toml": ("selection = [610.0]\n" + text.replace("[selection]\nstiffness = 610.0", "# moved"),
                      "selection", "[610.0]"),
        "bad.toml": (text.replace("[robustness]", "[robustness"), "not valid TOML", None),
    }
    for name, (body, needle, value) in cases.items():
        p = tmp_path / name
        p.write_text(body)
        with pytest.raises(ProblemError) as info:
            rp.load_problem(p)
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith(str(p)), msg
        assert needle in msg and (value is None or value in msg), msg


def _bad_file(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(PAPER.read_text().replace("step = 0.1 }", "step = 0.0 }", 1))
    # the published file is checked at load time too: the one beside the paper problem
    (tmp_path / "aydin2020_published.toml").write_bytes((PAPER.parent / "aydin2020_published.toml").read_bytes())
    return p


def test_cli_exit_2_one_line_no_traceback(tmp_path, capsys):
    p = _bad_file(tmp_path)
    for argv in (["evaluate", str(p), "--structure", "ioac", "--param", "m_F=1", "--param", "b_F=1"],
                 ["run", str(p), "--out", str(tmp_path / "out"), "--quiet"],
                 ["scan", str(p), "--structure", "ioac", "--out", str(tmp_path / "o2"), "--quiet"]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert "Traceback" not in err
        assert "structures.ioac.m_F.step" in err and "0.0" in err and str(p) in err
    assert not (tmp_path / "out").exists()


def test_cli_debug_shows_traceback(tmp_path, capsys):
    p = _bad_file(tmp_path)
    assert main(["--debug", "evaluate", str(p), "--structure", "ioac", "--param", "m_F=1", "--param", "b_F=1"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "ProblemError" in err
    assert err.strip().splitlines()[-1].startswith("robust-phri: error:")


def test_cli_process_exit_status(tmp_path):
    """The console entry point itself exits with status 2 and one stderr line."""
    p = _bad_file(tmp_path)
    code = "from robust_phri.applications.cli import console_main; console_main()"
    r = subprocess.run([sys.executable, "-c", code, "evaluate", str(p), "--structure", "ioac", "--param", "m_F=1",
                        "--param", "b_F=1"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert "structures.ioac.m_F.step" in r.stderr


def test_zz_summary(capsys):
    """Outcome counts of the property test (run last in this module)."""
    total = sum(OUTCOMES.values())
    with capsys.disabled():
        print(f"\n[problem validation] {total} mutated problems: {OUTCOMES['loaded']} loaded (metrics finite), "
              f"{OUTCOMES['ProblemError']} ProblemError, {OUTCOMES['other']} other exceptions")
    if total:
        assert OUTCOMES["other"] == 0


# ------------------------------------------------------------ the problem as a value
def test_with_worst_case_equals_the_file_stating_it():
    """Problem.with_worst_case gives the value (settings rows and raw table too) of a file with that worst case."""
    from dataclasses import replace

    base = parse_problem(paper_dict(), source=str(PAPER))
    d = paper_dict()
    d["robustness"]["worst_case"] = "box"
    stated = parse_problem(d, source=str(PAPER))
    changed = base.with_worst_case("box")
    # Structure instances of two parses are equal in value, not by ==: compared by their repr
    assert repr(changed.structures) == repr(stated.structures)
    assert replace(changed, structures=stated.structures) == stated
    assert changed.settings == stated.settings and changed.raw == stated.raw
    assert changed.with_worst_case("box") is changed
    assert changed.with_worst_case("corners").robustness == base.robustness
    with pytest.raises(ProblemError, match="robustness.worst_case"):
        base.with_worst_case("edges")


def test_a_problem_built_in_python_is_scanned_as_its_file():
    """Nothing of a scan reads ``raw``: a problem changed with dataclasses.replace (raw={}) scans the same, pickled too."""
    import dataclasses
    import pickle

    from conftest import coarse_problem

    problem = coarse_problem(m_step=20.0, b_step=100.0)
    from robust_phri.methods.scan.fingerprint import problem_fingerprint

    bare = pickle.loads(pickle.dumps(dataclasses.replace(problem, raw={})))
    assert problem_fingerprint(bare, "ioac", 50) == problem_fingerprint(problem, "ioac", 50)
    a, b = rp.scan(problem, "ioac"), rp.scan(bare, "ioac", workers=2)
    assert a.equals(b)
