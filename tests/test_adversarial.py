"""A problem file is data (issue 14) and settings are never silently defaulted (issue 13 item 8).

Each test is one adversarial case: code execution from a problem file, paths
outside the problem's folder or the output folder, refused inputs, resource
limits.  The contract: a one-line :class:`ProblemError` (CLI exit 2) naming
the field, nothing imported, read or written that the file should not cause.
"""

from __future__ import annotations

import copy
import inspect
import os
import pickle
import re
import sys
import tomllib

import numpy as np
import pytest

from robust_phri.applications import files
from robust_phri.applications.cli import main
from robust_phri.model.frd import MAX_PHASE_STEP_DEG, read_frd_csv
from robust_phri.methods.problem import ProblemError, load_problem, parse_problem

from conftest import PAPER, paper_dict

DESIGN = ["--param", "m_F=3.2", "--param", "b_F=90"]


def _small() -> dict:
    """The paper problem with one structure, no [report] and no [simulation] (fast to parse)."""
    d = paper_dict()
    d.pop("simulation")
    d.pop("report")
    d["structures"] = {"ioac": d["structures"]["ioac"]}
    return d


def _toml_value(v) -> str:
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else '"' + k + '"'


def _write(path, d: dict):
    """``d`` as a TOML file (tables of tables as dotted headers)."""
    lines = []

    def emit(prefix, t):
        leaves = {k: v for k, v in t.items() if not (isinstance(v, dict) and any(isinstance(x, dict) for x in v.values())
                                                     or isinstance(v, dict) and prefix == "")}
        if prefix:
            lines.append(f"[{prefix}]")
        for k, v in t.items():
            if k in leaves:
                lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
        for k, v in t.items():
            if k not in leaves:
                emit(f"{prefix}.{_toml_key(k)}" if prefix else _toml_key(k), v)

    emit("", d)
    path.write_text("\n".join(lines) + "\n")
    assert tomllib.loads(path.read_text()) == d
    return path


# ------------------------------------------------------------------ code execution
SIDE_EFFECT_MODULE = """
import pathlib
print("IMPORTED-SIDE-EFFECT")
pathlib.Path({marker!r}).write_text("imported")
from robust_phri.model.structures import IOAC
class Thing(IOAC):
    pass
"""


@pytest.fixture
def side_effect_module(tmp_path, monkeypatch):
    """A module on sys.path whose import prints and creates a marker file."""
    name = f"rp_sidefx_{os.getpid()}"
    marker = tmp_path / "marker"
    (tmp_path / f"{name}.py").write_text(SIDE_EFFECT_MODULE.format(marker=str(marker)))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)  # load_problem used to import from the current directory
    yield name, marker
    sys.modules.pop(name, None)


def test_module_class_is_not_imported_without_the_opt_in(tmp_path, side_effect_module, capsys):
    name, marker = side_effect_module
    d = _small()
    d["structures"]["ioac"]["type"] = f"{name}:Thing"
    path = _write(tmp_path / "p.toml", d)
    with pytest.raises(ProblemError, match=r"structures\.ioac\.type: .*--trusted") as info:
        load_problem(path)
    assert "\n" not in str(info.value)
    assert not marker.exists() and name not in sys.modules
    assert main(["evaluate", str(path), "--structure", "ioac", *DESIGN, "--json"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "--trusted" in out.err and not marker.exists()
    # with the opt-in (API argument, or the CLI flag anywhere on the line) it is imported
    pb = load_problem(path, trusted=True)
    assert marker.exists() and pb.trusted and type(pb.structures["ioac"].structure).__name__ == "Thing"
    assert main(["evaluate", str(path), "--structure", "ioac", *DESIGN, "--json", "--trusted"]) == 0


def test_zen_of_python_is_not_printed(tmp_path, capsys):
    d = _small()
    d["structures"]["ioac"]["type"] = "this:Anything"
    path = _write(tmp_path / "p.toml", d)
    sys.modules.pop("this", None)
    assert main(["evaluate", str(path), "--structure", "ioac", *DESIGN, "--json"]) == 2
    out = capsys.readouterr()
    assert out.out == "" and "this" not in sys.modules and len(out.err.strip().splitlines()) == 1


def test_cli_structure_name_is_not_imported(capsys):
    sys.modules.pop("this", None)
    assert main(["evaluate", str(PAPER), "--structure", "this:Anything", *DESIGN]) == 2
    assert "this" not in sys.modules and capsys.readouterr().out == ""


def test_untrusted_problem_pickles_with_entry_point_structures_only():
    pb = parse_problem(paper_dict(), source=str(PAPER))
    back = pickle.loads(pickle.dumps(pb))
    assert back.settings == pb.settings and back.trusted is False
    assert all(type(s.structure).__module__.startswith("robust_phri.") for s in back.structures.values())
    ev = back.evaluator("ioac").evaluate(np.array([[3.2, 90.0]]))
    np.testing.assert_allclose(ev["vector_margin"], [0.5522236], rtol=1e-6)


# ------------------------------------------------------------------ safe names
@pytest.mark.parametrize("where,mutate", [
    ("problem.name", lambda d: d["problem"].update(name="../x")),
    ("structures.'../x'", lambda d: d["structures"].update({"../x": d["structures"].pop("ioac")})),
    ("scenarios.'a/b'", lambda d: d["scenarios"].update({"a/b": d["scenarios"]["S1"]})),
    ("scenarios.-S", lambda d: d["scenarios"].update({"-S": d["scenarios"]["S1"]})),
    ("report.selection.'../r'", lambda d: d.update(report={"selection": {"../r": {"rho_min": 0.5}}})),
])
def test_ids_are_safe_names(where, mutate):
    d = _small()
    mutate(d)
    with pytest.raises(ProblemError, match="must be a safe name") as info:
        parse_problem(d, source="x.toml")
    assert str(info.value).startswith(f"x.toml: {where}: ")


def test_safe_path_and_output_dir(tmp_path):
    assert files.safe_path(tmp_path, "a", "b.csv") == tmp_path / "a" / "b.csv"
    for bad in (("..", "x"), ("/etc/passwd",), ("a/../../x",)):
        with pytest.raises(files.OutputPathError):
            files.safe_path(tmp_path, *bad)
    assert files.check_output_dir(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"


@pytest.mark.parametrize("case", ["empty", "file", "chunks-file", "read-only"])
def test_out_refused_with_exit_2(tmp_path, capsys, case):
    if case == "empty":
        out = ""
    elif case == "file":
        out = str(tmp_path / "f")
        (tmp_path / "f").write_text("x")
    elif case == "chunks-file":
        out = str(tmp_path / "o")
        (tmp_path / "o").mkdir()
        (tmp_path / "o" / "chunks").write_text("x")
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into read-only folders")
        (tmp_path / "ro").mkdir(mode=0o500)
        out = str(tmp_path / "ro" / "out")
    for argv in (["run", str(PAPER), "--out", out], ["compare", str(PAPER), "--out", out],
                 ["simulate", str(PAPER), "--structure", "ioac", *DESIGN, "--out", out]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and err.startswith("robust-phri: error: --out: "), err
    assert main(["front", str(PAPER), "--structure", "ioac", "--out", str(tmp_path)]) == 2


# ------------------------------------------------------------------ data files
def _located(tmp_path, d):
    (tmp_path / "in").mkdir(exist_ok=True)
    (tmp_path / "out").mkdir(exist_ok=True)
    return tmp_path / "in"


def test_published_outside_the_folder_needs_the_opt_in(tmp_path):
    folder = _located(tmp_path, None)
    (tmp_path / "out" / "pub.toml").write_text('[source]\ncitation = "x"\n')
    d = _small()
    d["report"] = {"published": "../out/pub.toml"}
    path = _write(folder / "p.toml", d)
    with pytest.raises(ProblemError, match=r"report\.published: names a file outside the problem's folder.*--trusted"):
        load_problem(path)
    assert load_problem(path, trusted=True).data_files["report.published"] == (tmp_path / "out" / "pub.toml").resolve()
    d["report"] = {"published": "/etc/hostname"}
    with pytest.raises(ProblemError, match=r"report\.published: names a file outside"):
        load_problem(_write(folder / "p.toml", d))


def test_published_checked_at_load_time(tmp_path):
    d = _small()
    d["report"] = {"published": "missing.toml"}
    with pytest.raises(ProblemError, match=r"report\.published: file not found"):
        load_problem(_write(tmp_path / "p.toml", d))


def _frd_problem(tmp_path, csv_name):
    d = _small()
    d["plant"] = {"frd": csv_name, "rhp_poles": 0}
    return _write(tmp_path / "p.toml", d)


def test_frd_outside_the_folder_needs_the_opt_in(tmp_path):
    folder = _located(tmp_path, None)
    csv = PAPER.parent / "aydin2020_reference_frd.csv"
    (tmp_path / "out" / "frd.csv").write_bytes(csv.read_bytes())
    path = _frd_problem(folder, "../out/frd.csv")
    with pytest.raises(ProblemError, match=r"plant\.frd: names a file outside.*--trusted"):
        load_problem(path)
    assert load_problem(path, trusted=True).plant.rhp_poles() == 0


@pytest.mark.parametrize("content,where", [
    ("SECRET-HEADER,x\n1,2\n", "missing column 'frequency_hz'"),
    ("frequency_hz,real,imag\n1,2,3\n2,SECRET-CELL,3\n", "row 2 of the data, column 'real'"),
    ('frequency_hz,real,imag\n1,2,3\n"SECRET\n', "cannot be read as CSV"),
])
def test_frd_messages_name_the_position_not_the_content(tmp_path, content, where):
    (tmp_path / "frd.csv").write_text(content)
    with pytest.raises(ProblemError) as info:
        load_problem(_frd_problem(tmp_path, "frd.csv"))
    msg = str(info.value)
    assert where in msg and "SECRET" not in msg and "\n" not in msg and "frd.csv" in msg


def _frd_lines(f, p, both=False, phase_deg=None):
    mag, ph = np.abs(p), np.degrees(np.angle(p)) if phase_deg is None else phase_deg
    if both:
        return ["frequency_hz,real,imag,magnitude,phase_deg"] + [
            f"{float(a)!r},{float(b.real)!r},{float(b.imag)!r},{float(m)!r},{float(q)!r}" for a, b, m, q in zip(f, p, mag, ph)]
    return ["frequency_hz,magnitude,phase_deg"] + [f"{float(a)!r},{float(m)!r},{float(q)!r}" for a, m, q in zip(f, mag, ph)]


def test_frd_contradicting_columns_refused_consistent_accepted(tmp_path):
    f = np.logspace(-1, 1, 50)
    p = 1.0 / (1.0 + 1j * f)
    (tmp_path / "ok.csv").write_text("\n".join(_frd_lines(f, p, both=True)) + "\n")
    np.testing.assert_allclose(read_frd_csv(tmp_path / "ok.csv", 0).response, p, rtol=1e-12)
    lines = _frd_lines(f, p, both=True)
    a, re_, im, m, q = lines[5].split(",")
    lines[5] = ",".join([a, re_, im, repr(2 * float(m)), q])  # magnitude doubled in data row 5
    (tmp_path / "bad.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(ValueError, match="row 5 of the data: real, imag and magnitude, phase_deg describe different"):
        read_frd_csv(tmp_path / "bad.csv", 0)


def test_frd_phase_turn_over_limit_refused(tmp_path):
    f = np.logspace(-1, 1, 20)
    phase = -np.linspace(0.0, 90.0, 20)
    phase[10:] -= 200.0  # a 200 deg turn between data rows 10 and 11 (would unwrap as +160)
    (tmp_path / "turn.csv").write_text("\n".join(_frd_lines(f, np.exp(1j * np.radians(phase)), phase_deg=phase)) + "\n")
    with pytest.raises(ValueError, match=r"between rows 10 and 11 .*denser data"):
        read_frd_csv(tmp_path / "turn.csv", 0)
    assert MAX_PHASE_STEP_DEG < 180


@pytest.mark.parametrize("scale", [1e-120, 1e120])
def test_frd_magnitude_limits_as_for_transfer_functions(tmp_path, scale):
    f = np.logspace(-1, 1, 20)
    (tmp_path / "m.csv").write_text("\n".join(_frd_lines(f, scale / (1.0 + 1j * f))) + "\n")
    with pytest.raises(ValueError, match=r"row 1: \|P\| = .* is outside \[1e-100, 1e\+100\]"):
        read_frd_csv(tmp_path / "m.csv", 0)


def test_frd_not_a_regular_file_and_size_cap(tmp_path, monkeypatch):
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)  # reading it would hang: it must be refused without a read
    for p in (fifo, "/dev/zero"):
        with pytest.raises(ValueError, match="not a regular file"):
            read_frd_csv(p, 0)
    with pytest.raises(ProblemError, match=r"plant\.frd: must be a regular file"):
        load_problem(_frd_problem(tmp_path, "fifo.csv"))
    monkeypatch.setattr("robust_phri.model.frd.MAX_FRD_BYTES", 100)
    (tmp_path / "big.csv").write_text("frequency_hz,real,imag\n" + "1,1,1\n" * 50)
    with pytest.raises(ValueError, match="larger than the limit of 100 bytes"):
        read_frd_csv(tmp_path / "big.csv", 0)


def test_deeply_nested_toml(tmp_path, capsys):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ProblemError, match="nested too deeply"):
        load_problem(path)
    assert main(["evaluate", str(path), "--structure", "ioac", *DESIGN]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# ------------------------------------------------------------------ CLI refusals
@pytest.mark.parametrize("params,expect", [
    (["m_F=3", "m_F=4", "b_F=90"], "--param m_F: given twice"),
    (["m_F=1e300", "b_F=90"], "--param m_F=1e300: magnitude must be"),
    (["m_F=0", "b_F=0"], "Z_c is zero"),
])
def test_cli_param_refusals(params, expect, capsys):
    argv = ["evaluate", str(PAPER), "--structure", "ioac"] + [a for p in params for a in ("--param", p)]
    for extra in ([], ["--json"]):
        assert main(argv + extra) == 2
        out = capsys.readouterr()
        assert out.out == "" and len(out.err.strip().splitlines()) == 1 and expect in out.err, out.err
        assert "RuntimeWarning" not in out.err


def test_cli_foac_without_alpha(capsys):
    assert main(["evaluate", str(PAPER), "--structure", "foac", *DESIGN]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "alpha" in err and "__init__" not in err and "[structures." in err


@pytest.mark.parametrize("flag", ["--debug", "--trusted"])
def test_global_flags_anywhere(flag, capsys):
    for argv in ([flag, "evaluate", str(PAPER), "--structure", "ioac", *DESIGN],
                 ["evaluate", str(PAPER), flag, "--structure", "ioac", *DESIGN],
                 ["evaluate", str(PAPER), "--structure", "ioac", *DESIGN, flag]):
        assert main(argv) == 0
    capsys.readouterr()


def test_evaluate_json_per_scenario_range_warning_and_exit_codes(tmp_path, capsys):
    import json

    d = paper_dict()
    d["stability"]["scenarios"] = ["S1", "S2"]
    path = _write(tmp_path / "p.toml", {**d, "report": {k: v for k, v in d["report"].items() if k != "published"}})
    argv = ["evaluate", str(path), "--structure", "ioac", "--param", "m_F=300", "--param", "b_F=90"]
    assert main(argv + ["--json"]) == 0
    out = capsys.readouterr()
    res = json.loads(out.out)
    assert {"stable_S1", "stable_S2", "cutoff_note"} <= set(res)
    assert res["stable"] == (res["stable_S1"] and res["stable_S2"])
    assert out.err.strip().count("\n") == 0 and "m_F = 300 outside [0.2, 100]" in out.err
    assert main(argv) == 0
    assert "stable_S2" in capsys.readouterr().out


def test_cutoff_null_with_reason_when_the_t_disp_loop_is_unstable(tmp_path, capsys):
    import json

    d = _small()
    d["selection"] = {"stiffness": 1e7}  # far beyond what the design can hold
    path = _write(tmp_path / "p.toml", d)
    assert main(["evaluate", str(path), "--structure", "ioac", *DESIGN, "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["cutoff_hz"] is None and res["cutoff_note"] == "closed loop unstable at k_e = 1e+07 N/m"


# ------------------------------------------------------------------ memory
@pytest.mark.parametrize("section,key,value,field", [
    ("transparency", "n_points", 100000, "transparency.n_points"),
    ("weighted_sum", "w_step", 1e-6, "weighted_sum.w_step"),
    ("robustness", "points_per_decade", 10000, "robustness.points_per_decade"),
])
def test_memory_estimate_refused_up_front(section, key, value, field):
    d = _small()
    d.setdefault(section, {})[key] = value
    d["limits"] = {"memory_gib": 8.0}
    with pytest.raises(ProblemError, match=rf"^x: {field}: needs about [0-9.]+ GiB .*more than the memory budget of 8 GiB"):
        parse_problem(d, source="x")


def test_memory_budget_is_a_setting():
    d = _small()
    d["limits"] = {"memory_gib": 0.01}
    with pytest.raises(ProblemError, match=r"needs about .* GiB .*memory budget of 0.01 GiB \(limits\.memory_gib\)"):
        parse_problem(d, source="x")
    pb = parse_problem(_small(), source="x")
    assert "limits.memory_gib" in pb.defaulted


def test_epsilon_start_grid_constant_matches():
    from robust_phri.methods.epsilon import most_robust_design
    from robust_phri.methods.problem import EPSILON_START_POINTS

    assert inspect.signature(most_robust_design).parameters["n"].default == EPSILON_START_POINTS


# ------------------------------------------------------------------ defaults (issue 13 item 8)
def test_z_ref_is_required():
    d = _small()
    del d["transparency"]["z_ref"]
    with pytest.raises(ProblemError, match=r"^x: transparency\.z_ref: missing: .*34\.9"):
        parse_problem(d, source="x")


def test_settings_rows_and_defaults():
    d = _small()
    del d["selection"]
    del d["transparency"]["n_points"]
    pb = parse_problem(d, source="x")
    rows = {p: (v, dflt) for p, v, dflt in pb.settings}
    assert rows["transparency.n_points"] == (21, True) and rows["transparency.z_ref"] == (34.9, False)
    # no paper constant: the lowest k_eq of the contact scenarios (S2, S3 start at 610 N/m)
    assert pb.selection_stiffness == 610.0 and "selection.stiffness" in pb.defaulted
    assert "contact" in pb.default_rules["selection.stiffness"]
    assert "robustness.k_eq" not in pb.defaulted and "structures.ioac.m_F.step" in rows
    d["scenarios"] = {"S1": d["scenarios"]["S1"]}
    assert parse_problem(d, source="x").selection_stiffness == 600.0  # upper k_eq of the free scenario


def test_robustness_k_eq_inside_its_scenario():
    d = _small()
    d["robustness"]["k_eq"] = 900.0
    with pytest.raises(ProblemError, match=r"^x: robustness\.k_eq: must lie within scenario S1's k_eq range \[0, 600\]"):
        parse_problem(d, source="x")


def test_stiffness_cannot_be_derived():
    d = _small()
    d["scenarios"] = {"S1": {**d["scenarios"]["S1"], "k_eq": [0.0, 0.0]}}
    d["robustness"]["k_eq"] = 0.0
    del d["selection"]
    with pytest.raises(ProblemError, match=r"selection\.stiffness: missing"):
        parse_problem(d, source="x")
    d["selection"] = {"stiffness": 100.0}
    assert parse_problem(copy.deepcopy(d), source="x").selection_stiffness == 100.0


def test_simulation_design_with_zero_impedance_refused():
    d = paper_dict()
    d["simulation"]["designs"][0].update(m_F=0.0, b_F=0.0)
    with pytest.raises(ProblemError, match=r"^x: simulation\.designs\[0\]: Z_c of this design is zero"):
        parse_problem(d, source="x")


def test_problem_file_must_be_a_regular_file(tmp_path, capsys):
    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    for p in (fifo, "/dev/zero"):
        with pytest.raises(ProblemError, match="not a regular file"):
            load_problem(p)
    assert main(["evaluate", str(fifo), "--structure", "ioac", *DESIGN]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


# ------------------------------------------------------------------ issue adv14: published contents, counts, messages
_PUB_OK = '[[point]]\nstructure = "ioac"\nparams = { m_F = 3.2, b_F = 90.0 }\nvector_margin = 0.553\ntransparency_cost = 16.9\n'


@pytest.mark.parametrize("content,where", [
    (_PUB_OK.replace("vector_margin = 0.553\n", ""), "point[0].vector_margin: missing"),
    (_PUB_OK.replace("0.553", '"SECRET_VALUE"'), "point[0].vector_margin: must be a number (got a value of type str)"),
    ("point = 3\n", "point: must be a list"),
    (_PUB_OK.replace("m_F = 3.2", 'm_F = "SECRET_X"'), "point[0].params.m_F: must be a number (got a value of type str)"),
    (_PUB_OK.replace("m_F = 3.2", "d = 3.2"), "point[0].params: must give exactly the parameters of structure 'ioac'"),
    (_PUB_OK.replace("structure", "SECRET_KEY = 1\nstructure"), "point[0].SECRET_KEY: unknown key"),
    ("[dominance]\nrho = [0.5]\norder = [['SECRET_A']]\n", "dominance.order[0]: must be a pair"),
    ("[[contact_stability]]\nstructures = ['ioac']\nrho_min = 0.4\nscenario = 'SECRET_S'\n",
     "contact_stability[0].scenario: must be a scenario of the problem"),
])
def test_published_contents_checked_at_load_and_before_any_computation(tmp_path, capsys, content, where):
    """adv14 item 1: the published file's values were read only by the report, after every scan had run."""
    (tmp_path / "pub.toml").write_text(content)
    d = {**_small(), "report": {"published": "pub.toml"}}
    path = _write(tmp_path / "p.toml", d)
    needle = f"report.published: pub.toml: {where}"
    with pytest.raises(ProblemError, match=re.escape(needle)):
        load_problem(path)
    with pytest.raises(ProblemError, match=re.escape(needle)):  # a dict in Python, with its folder
        parse_problem(d, source="p", base_dir=tmp_path)
    from robust_phri.applications.report import validate_report_settings

    pb = parse_problem(d, source="p")  # no folder: the file is not found at parse time ...
    with pytest.raises(ProblemError, match="report.published"):  # ... and refused before compare computes
        validate_report_settings(pb)
    for cmd in ("compare", "run"):
        assert main([cmd, str(path), "--out", str(tmp_path / cmd), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err and "SECRET_V" not in err and "SECRET_X" not in err, err
        assert not (tmp_path / cmd).exists()


def test_published_paper_file_passes_its_schema():
    from robust_phri.methods.problem import read_published

    pb = load_problem(PAPER)
    data = read_published(pb.data_files["report.published"], "x", pb.structures, pb.scenarios)
    assert len(data["point"]) == 5


def test_published_size_capped_without_reading(tmp_path, capsys):
    """adv14 item 2: a 2 GiB published file was read whole (4.4 GiB RSS)."""
    with open(tmp_path / "pub.toml", "wb") as fh:
        fh.truncate(2 * 2**30)  # sparse: costs no disk
    path = _write(tmp_path / "p.toml", {**_small(), "report": {"published": "pub.toml"}})
    with pytest.raises(ProblemError, match=r"report\.published: .*pub\.toml: 2147483648 bytes, larger than the limit "
                                           r"of 1048576 bytes"):
        load_problem(path)
    (tmp_path / "pub.toml").unlink()
    os.mkfifo(tmp_path / "pub.toml")  # reading it would hang
    with pytest.raises(ProblemError, match=r"report\.published: must be a regular file"):
        load_problem(path)


@pytest.mark.parametrize("content,shown", [
    ("SECRET = [[[\nx = 1\n", "(Invalid value, line 2, column 1)"),
    ("[SECRET_T]\nx = 1\n[SECRET_T]\n", "(line 3, column 10)"),
])
def test_toml_errors_give_the_position_not_the_class_or_content(tmp_path, content, shown):
    """adv14 item 6: "(TOMLDecodeError, line 2, column 1)"; tomllib's own text may quote a key."""
    (tmp_path / "pub.toml").write_text(content)
    path = _write(tmp_path / "p.toml", {**_small(), "report": {"published": "pub.toml"}})
    with pytest.raises(ProblemError) as info:
        load_problem(path)
    assert str(info.value).endswith(f"report.published: pub.toml: cannot be read as TOML {shown}")
    (tmp_path / "q.toml").write_text(content)
    with pytest.raises(ProblemError) as info:
        load_problem(tmp_path / "q.toml")
    assert str(info.value) == f"{tmp_path / 'q.toml'}: not valid TOML {shown}"
    assert "SECRET" not in str(info.value) and "Error" not in str(info.value)


def test_empty_problem_path_is_named(capsys):
    """adv14 item 5: "" was read as the current folder ("robust-phri: error: .: not a regular file")."""
    with pytest.raises(ProblemError, match=r"^problem file: empty path \(got ''\)$"):
        load_problem("")
    assert main(["evaluate", "", "--structure", "ioac", *DESIGN]) == 2
    assert capsys.readouterr().err.strip() == "robust-phri: error: problem file: empty path (got '')"


def test_simulation_memory_names_gl_memory_s():
    """adv14 item 4: a huge gl_memory_s was blamed on simulation.dt."""
    d = paper_dict()
    d["simulation"]["gl_memory_s"] = 1e9
    with pytest.raises(ProblemError, match=r"^x: simulation\.gl_memory_s: needs about 7\.45e\+04 GiB \(.*"
                                           r"gl_memory_s = 1e\+09 s\)"):
        parse_problem(d, source="x")


@pytest.mark.parametrize("argv,needle", [
    (["front", "--structure", "ioac", "--n-levels", "100000000"], "--n-levels: must be at most 10000, got 100000000"),
    (["compare", "--n-levels", "100000000"], "n_levels (--n-levels): must be an integer in [2, 10000] (got 100000000)"),
])
def test_n_levels_capped_before_any_computation(tmp_path, capsys, argv, needle):
    """adv14 item 3: front --n-levels 1e8 took 1.3 GiB and 9 s per level."""
    path = _write(tmp_path / "p.toml", _small())
    out = tmp_path / ("f.csv" if argv[0] == "front" else "o")
    assert main([argv[0], str(path), *argv[1:], "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()
