"""The report on robots other than the paper's (issue 13 items 2, 3, 7; issue 14 report side).

A made-up Franka-like velocity loop (the plant of issue 13) with the two built-in
3-parameter structures on a coarse 12 x 12 x 5 grid, and small 2-parameter variants:
run/compare complete, maps of 3-parameter structures are slices, no paper text,
failing sections are named, the regenerate line is shell-quoted, [report] is
validated before any computation, an empty front is a stated result.
"""

from __future__ import annotations

import copy
import re
import shlex

import numpy as np
import pandas as pd
import pytest

import robust_phri as rp
from robust_phri.applications import report as R
from robust_phri.applications.report import compute, figure_data
from robust_phri.applications.cli import main
from robust_phri.methods.fronts.pareto import grid_front
from robust_phri.methods.studies.baseline import Baseline

from conftest import paper_dict

PLANT = """
[plant.G]
num = [5684.89]
den = [1.0, 120.637, 5684.89]
delay = 0.003

[plant.H]
num = [63165.5]
den = [1.0, 355.431, 63165.5]

[scenarios.free]
m_eq = [0.0, 3.0]
b_eq = [0.0, 30.0]
k_eq = [0.0, 400.0]

[robustness]
scenario = "free"
k_eq = 400.0
f_min_hz = 0.05
f_max_hz = 300.0
points_per_decade = 10

[stability]
scenarios = ["free"]

[transparency]
f_min_hz = 0.01
f_max_hz = 30.0
n_points = 11
z_ref = 10.0
weight_order = 5
weight_cutoff_hz = 5.0

[selection]
stiffness = 300.0

[weighted_sum]
w_step = 0.01
"""

def _structure(sid, kind, third="", m_step=2.7, b_step=18.0, b_lower=0.001):
    """A structure table over m_F [0.2, 30], b_F [b_lower, 200] (and a third parameter line)."""
    return (f'\n[structures.{sid}]\ntype = "{kind}"\nm_F = {{ lower = 0.2, upper = 30.0, step = {m_step} }}\n'
            f"b_F = {{ lower = {b_lower}, upper = 200.0, step = {b_step} }}\n{third}")


REPORT = "\n[report]\nepsilon_levels = 2\n"
# b_F from 2: with b_F near 0 and k_F > 0 Z_c has zeros next to the imaginary axis at most of the epsilon-front's
# start designs, whose clustered contour samples make the run minutes long (issue 16 note); the 3-parameter
# pipeline this file tests is the same
MSD = _structure("msd", "msd", "k_F = { lower = 0.0, upper = 400.0, step = 100.0 }\n", b_lower=2.0)
# 12 x 12 x 5 grids
THREE = PLANT + MSD + _structure("ffa", "foac-free-alpha", "alpha = { lower = 0.2, upper = 1.0, step = 0.2 }\n") + REPORT
IOAC = PLANT + _structure("ioac", "ioac", m_step=3.0, b_step=20.0) + REPORT


def _problem_file(folder, text, name="robot"):
    path = folder / f"{name}.toml"
    path.write_text(f'[problem]\nname = "{name}"\ntitle = "Franka-like velocity loop"\n' + text)
    return path


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """``robust-phri run`` of the 3-parameter problem into a folder with a space in its name."""
    tmp = tmp_path_factory.mktemp("three")
    path = _problem_file(tmp, THREE)
    out = tmp / "out dir"
    code = main(["run", str(path), "--out", str(out), "--quiet"])
    return code, path, out, (out / "report.md").read_text()


def test_three_parameter_structures_run(three):
    """Issue 13 item 2: was ValueError: cannot reshape array of size 720 into shape (12,12), exit 1, no report."""
    code, _, out, text = three
    assert code == 0
    for sid, n in (("msd", 12 * 12 * 5), ("ffa", 12 * 12 * 5)):
        assert len(pd.read_parquet(out / sid / "grid.parquet")) == n
        assert (out / sid / "front_epsilon.csv").exists()
    assert (out / "figures" / "transparency_maps.png").stat().st_size > 10_000
    assert (out / "figures" / "robustness_maps.png").stat().st_size > 10_000
    # the slice is stated: through the most robust grid design (no selection rule here)
    caption = re.search(r"\*(Transparency maps: [^*]+)\*", text).group(1)
    assert re.search(r"msd: slice at k_F = [0-9.]+ N/m, through the most robust stable grid design", caption), caption
    assert re.search(r"ffa: slice at alpha = [0-9.]+, through the most robust stable grid design", caption), caption
    assert "Failures" not in text


def test_map_slice_goes_through_the_most_robust_design(three):
    _, path, out, _ = three
    pb = rp.load_problem(path)
    comp = R.Comparison(pb, R.validate_report_settings(pb))
    for sid in pb.structures:
        grid = pd.read_parquet(out / sid / "grid.parquet")
        comp.baselines[sid] = Baseline(sid, grid, grid_front(grid), pd.DataFrame(), 0.0)
    tables, slices, skipped = R.map_tables(comp, {})
    assert not skipped and set(slices) == {"msd", "ffa"}
    for sid, third in (("msd", "k_F"), ("ffa", "alpha")):
        fr = comp.fronts("grid")[sid]
        best = fr.loc[fr["vector_margin"].idxmax()]
        t = tables[sid]
        assert len(t) == 12 * 12 and t[third].nunique() == 1
        np.testing.assert_allclose(t[third].iloc[0], best[third], rtol=0, atol=1e-12)


def test_plain_robot_report_has_no_paper_text(three):
    """Issue 13 item 7: no paper captions, no optimal-order section, figures of selected designs say why they are absent."""
    _, _, out, text = three
    assert "paper" not in text.lower() and "Fig. 7" not in text
    assert "-inf" not in text and "dashed" not in text  # one cut-off stiffness: one (solid) line
    assert "all grid-front designs" in text
    assert "## Optimal fractional order" not in text and not (out / "data" / "optimal_order_fronts.csv").exists()
    assert "## Reproduction" not in text and "## Virtual experiment" not in text
    assert "Parasitic impedance |ΔZ| of the selected designs: not drawn, the problem has no selection rule" in text
    assert "Nyquist plots of the selected designs: not drawn, the problem has no selection rule" in text


def test_regenerate_line_is_shell_quoted(three):
    """Issue 14: a path with spaces was printed unquoted in the "Regenerate with:" line."""
    _, path, out, text = three
    line = text.split("Regenerate with:\n\n```\n", 1)[1].split("\n", 1)[0]
    assert shlex.split(line) == ["robust-phri", "run", str(path), "--out", str(out)]


def test_settings_table_marks_defaults(three):
    _, _, out, _ = three
    st = pd.read_csv(out / "data" / "settings.csv", keep_default_na=False).set_index("setting")
    assert st.loc["transparency.n_points", "value"] == "11" and st.loc["transparency.n_points", "default"] == ""
    assert st.loc["transparency.log_base", "default"] == "(default)"  # not in the file
    assert st.loc["report.epsilon_levels", "value"] == "2" and st.loc["report.cutoff_stiffness", "default"] == "(default)"


def test_compare_three_parameter_structure(tmp_path, capsys):
    path = _problem_file(tmp_path, PLANT + MSD + REPORT)
    out = tmp_path / "cmp"
    assert main(["compare", str(path), "--out", str(out), "--quiet"]) == 0
    assert (out / "msd" / "grid.parquet").exists() and (out / "msd" / "front_epsilon.csv").exists()
    assert "figures/robustness_maps.png" in (out / "report.md").read_text()


@pytest.fixture
def ioac_problem(tmp_path):
    return rp.load_problem(_problem_file(tmp_path, IOAC))


def test_failing_section_is_named_and_the_rest_written(tmp_path, ioac_problem, monkeypatch):
    """A section that raises is named in report.md (title and one-line reason); the scans, fronts and other sections stay."""
    def boom(*_a, **_k):
        raise RuntimeError("boom in the comparison tables")

    def broken_maps(*_a, **_k):
        raise ValueError("maps broken")

    monkeypatch.setattr(compute, "comparison_tables", boom)
    monkeypatch.setitem(figure_data.FIGURES, "maps", broken_maps)
    out = tmp_path / "rep"
    comp = R.build_report(ioac_problem, out)
    text = (out / "report.md").read_text()
    sec = re.split(r'\n(?:<a id="[^"]+"></a>\n\n)?## ', text.split("## Fair comparison\n\n", 1)[1], maxsplit=1)[0]
    assert sec.strip() == "**This section failed**: RuntimeError: boom in the comparison tables"
    assert "- section Fair comparison: RuntimeError: boom in the comparison tables" in text
    assert "- figure maps: ValueError: maps broken" in text
    assert "**Figure transparency_maps failed**" not in text  # the maps' note is in the maps section
    for title in ("## Problem", "## Transparency and robustness maps", "## Design selection", "## Timings"):
        assert title in text
    assert "figures/cutoff_vs_rho.png" in text and (out / "figures" / "pareto_fronts.png").exists()
    for f in ("grid.parquet", "front_grid.csv", "front_weighted_sum.csv", "front_epsilon.csv"):
        assert (out / "ioac" / f).exists(), f
    assert (out / "report.html").exists()
    assert sorted(R.outcome_messages(comp)) == ["figure maps failed: ValueError: maps broken",
                                                "section Fair comparison failed: RuntimeError: boom in the comparison tables"]


def test_compare_exit_1_names_the_failed_section(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compute, "box_comparison", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("no box")))
    path = _problem_file(tmp_path, IOAC)
    assert main(["compare", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["robust-phri: compare: section Corners vs the exact worst case over the impedance box failed: "
                   "RuntimeError: no box"]
    assert "**This section failed**: RuntimeError: no box" in (tmp_path / "o" / "report.md").read_text()


@pytest.mark.parametrize("content,needle", [
    (None, "report.published: file not found"),
    ("this is = = not toml", "report.published: pub.toml: cannot be read as TOML ("),
])
def test_published_checked_before_any_computation(tmp_path, capsys, content, needle):
    """Issue 14: `published` was read only after every scan and epsilon-front had run."""
    if content is not None:
        (tmp_path / "pub.toml").write_text(content)
    path = _problem_file(tmp_path, IOAC.replace("[report]\n", '[report]\npublished = "pub.toml"\n'))
    for cmd in ("run", "compare"):
        assert main([cmd, str(path), "--out", str(tmp_path / cmd), "--quiet"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and needle in err, err
        assert "not toml" not in err  # never the file's content
        assert not (tmp_path / cmd).exists()  # nothing computed


@pytest.mark.parametrize("lines,needle", [
    ("[report.optimal_order]\n", "report.optimal_order: needs a structure of type 'foac'"),
    ('paper = "smith1999"\n', "report.paper: must be one of 'aydin2020'"),
])
def test_report_opt_ins_validated_at_start(tmp_path, capsys, lines, needle):
    path = _problem_file(tmp_path, IOAC + lines)
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert needle in err and not (tmp_path / "o").exists()


def test_empty_front_is_a_stated_result(tmp_path, capsys):
    """Issue 14: a grid without a stable design failed in the weighted sum; now everything is written, exit 1 with the message."""
    text = IOAC.replace("m_F = { lower = 0.2, upper = 30.0, step = 3.0 }", "m_F = { lower = 0.2, upper = 0.5, step = 0.1 }")
    text = text.replace("b_F = { lower = 0.001, upper = 200.0, step = 20.0 }", "b_F = { lower = 0.001, upper = 1.0, step = 0.5 }")
    path = _problem_file(tmp_path, text)
    out = tmp_path / "o"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    # --quiet hides the progress, not the results: the summary table first (issue 19), then the message
    assert err[0].split()[:2] == ["structure", "grid_points"] and err[1].split()[:2] == ["ioac", "8"]
    assert err[2:] == [f"robust-phri: run: structure ioac: no stable design on the grid (empty front); everything else is written to {out}"]
    grid = pd.read_parquet(out / "ioac" / "grid.parquet")
    assert len(grid) == 4 * 2 and not grid["stable"].any()
    assert pd.read_csv(out / "summary.csv")["status"].tolist() == ["empty front"]
    text = (out / "report.md").read_text()
    assert "**No stable design on the grid** of `ioac`" in text and "## Timings" in text
    assert "This section failed" not in text


def test_selection_shows_scenario_verdicts_and_no_cutoff_of_an_unstable_loop(tmp_path):
    """Issue 13 items 3-4: `stable_<scenario>` per selected design; omega_c null, with the reason, where T_disp is unstable."""
    text = IOAC.replace("[scenarios.free]", '[scenarios.contact]\nm_eq = [0.0, 3.0]\nb_eq = [0.0, 30.0]\nk_eq = [500.0, 3000.0]\n\n[scenarios.free]')
    text = text.replace('[report]\n', '[report]\nboundary_scenarios = []\n[report.selection.r]\nrho_min = 0.3\ncutoff_min_hz = 0.0\nstiffness = 3000.0\n')
    pb = rp.load_problem(_problem_file(tmp_path, text))
    hz, why = R.cutoff_with_reason(pb, "ioac", np.array([[2.2, 34.5]]), 3000.0)
    assert np.isnan(hz) and why == "omega_c: none, the closed loop is unstable at k_e = 3000 N/m"
    hz, why = R.cutoff_with_reason(pb, "ioac", np.array([[2.2, 34.5]]), 300.0)
    assert np.isfinite(hz) and why == ""
    assert R.scenario_verdicts(pb, "ioac", np.array([[2.2, 34.5]])) == {"stable_free": True}


def _paper_without_files():
    d = copy.deepcopy(paper_dict())
    del d["report"]["published"], d["simulation"]
    return d


def test_settings_table_of_a_problem_with_an_omitted_setting():
    d = _paper_without_files()
    del d["weighted_sum"]
    pb = rp.parse_problem(d, source="x.toml")
    st = R.settings_table(pb, R.validate_report_settings(pb)).set_index("setting")
    assert st.loc["weighted_sum.w_step", "default"] == "(default)"
    assert st.loc["transparency.z_ref", "value"] == "34.9" and st.loc["transparency.z_ref", "default"] == ""
    assert st.loc["report.epsilon_levels", "default"] == ""


def test_optimal_order_settings_from_the_problem():
    """Columns and levels from the problem's own structures, not the paper's fixed alpha = 1/0.7/0.4/0.05."""
    d = _paper_without_files()
    d["structures"] = {"ioac": d["structures"]["ioac"], "foac-0.4": d["structures"]["foac-0.4"]}
    d["structures"]["foac-0.4"]["alpha"] = 0.45
    d["report"]["optimal_order"] = {"n_levels": 5}
    pb = rp.parse_problem(d, source="x.toml")
    o = R.validate_report_settings(pb).optimal_order
    assert o.base == "foac-0.4" and o.levels is None and o.compared_alphas == (1.0, 0.45)
    assert {1.0, 0.45} <= set(o.alphas)
    comp = R.Comparison(pb, R.validate_report_settings(pb))
    comp.epsilon["foac-0.4"] = pd.DataFrame({"epsilon": [0.8, 0.2], "vector_margin": [0.8, 0.2], "transparency_cost": [5.0, 1.0],
                                             "stable": [True, True], "status": ["optimal", "optimal"]})
    np.testing.assert_allclose(R.order_levels(comp), [0.3, 0.4, 0.5, 0.6, 0.7], atol=1e-12)
    d["report"]["optimal_order"] = {"levels": [0.5, "x"]}
    with pytest.raises(rp.ProblemError, match=re.escape("report.optimal_order.levels[1]")):
        R.validate_report_settings(rp.parse_problem(d, source="x.toml"))
