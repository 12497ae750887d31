"""The comparison report on a small problem: files, tables equal to their CSVs, settings errors."""

from __future__ import annotations

import copy
import re

import numpy as np
import pandas as pd
import pytest

import robust_phri as rp
from robust_phri.applications.cli import main
from robust_phri.applications.report import validate_report_settings, write_report

from conftest import ROOT, paper_dict


def small_problem(tmp_path, levels: int = 6):
    d = copy.deepcopy(paper_dict())
    d["structures"] = {k: d["structures"][k] for k in ("ioac", "foac-0.4")}
    d["simulation"]["designs"] = [x for x in d["simulation"]["designs"] if x["structure"] in d["structures"]]
    for st in d["structures"].values():
        st["m_F"]["step"] = 5.0
        st["b_F"]["step"] = 25.0
    d["report"]["epsilon_levels"] = levels
    d["report"]["boundary_scenarios"] = ["S3"]
    # the published file beside the problem file: relative data paths resolve inside its folder
    (tmp_path / "aydin2020_published.toml").write_bytes((ROOT / "problems" / "aydin2020_published.toml").read_bytes())
    d["report"]["published"] = "aydin2020_published.toml"
    return rp.parse_problem(d, source=str(tmp_path / "small.toml"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    pb = small_problem(tmp)
    path = write_report(pb, tmp / "out")
    return path, None


def _md_tables(text):
    """(rows of cells, csv link) of every table in the Markdown."""
    out = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        if lines[i].startswith("| ") and i + 1 < len(lines) and lines[i + 1].startswith("|---"):
            header = [c.strip() for c in lines[i].strip("|").split(" | ")]
            rows = []
            j = i + 2
            while j < len(lines) and lines[j].startswith("| "):
                rows.append([c.strip() for c in re.split(r"(?<!\\)\|", lines[j].strip()[1:-1])])
                j += 1
            link = re.search(r"data: \[([^\]]+)\]", lines[j + 1]).group(1)
            out.append((header, rows, link))
            i = j
        else:
            i += 1
    return out


def test_report_is_fast_and_complete(report):
    path, _ = report
    text = path.read_text()
    root = path.parent
    assert text.splitlines()[0].startswith("# Comparison report")
    assert "robust-phri compare" in text.split("## Problem")[0]  # the regenerating command at the top
    figs = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", text)
    assert {Path(f).stem for f in figs} >= {"pareto_fronts", "transparency_maps", "robustness_maps", "cutoff_vs_rho",
                                            "parasitic_impedance", "nyquist"}
    for f in figs:
        assert (root / f).stat().st_size > 10_000, f
    csvs = re.findall(r"\]\((data/[^)]+\.csv)\)", text)
    assert len(csvs) >= 15
    for c in csvs:
        assert (root / c).exists(), c
    html = (root / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(figs)
    for sid in ("ioac", "foac-0.4"):
        for f in ("front_grid.csv", "front_weighted_sum.csv", "front_epsilon.csv", "grid.parquet"):
            assert (root / sid / f).exists()


def test_report_tables_equal_their_csvs(report):
    path, _ = report
    tables = _md_tables(path.read_text())
    assert len(tables) >= 15
    for header, rows, link in tables:
        csv = pd.read_csv(path.parent / link, keep_default_na=True)
        assert list(csv.columns) == header, link
        assert len(csv) == len(rows), link
        for r, (_, c) in zip(rows, csv.iterrows()):
            for cell, col in zip(r, header):
                v = c[col]
                cell = cell.replace("\\|", "|")
                try:
                    x = float(cell)
                except ValueError:
                    x = None
                if cell == "—":  # em dash: none (e.g. no omega_c of an unstable loop), empty in the CSV
                    assert pd.isna(v), (link, col, v)
                elif x is not None and not isinstance(v, str):
                    if np.isnan(x):
                        assert pd.isna(v), (link, col)
                    else:
                        assert abs(x - float(v)) <= 5e-4 * max(1.0, abs(float(v))), (link, col, cell, v)
                else:
                    assert cell == ("" if pd.isna(v) else str(v)), (link, col, cell, v)


def test_report_renders_problem_from_file(report):
    path, _ = report
    text = path.read_text()
    assert "1 s^2 + 40.4044 s + 916.273" in text and "0.0152" in text
    assert "[610, 1610]" in text and "0.01–1000 Hz" in text


def test_report_reproduction_and_selection_sections(report):
    path, _ = report
    rep = pd.read_csv(path.parent / "data" / "reproduction.csv")
    # point evaluations do not depend on the grid: they pass on the small problem too
    pts = rep[rep["item"].str.startswith(("rho at", "C at"))]
    assert len(pts) == 6 and (pts["result"] == "pass").all()  # 3 published designs of ioac and foac-0.4
    sel = pd.read_csv(path.parent / "data" / "selection_table1_grid.csv")
    assert list(sel["structure"]) == ["ioac", "foac-0.4"]
    # a rule with nothing feasible names the constraint
    empty = sel[sel["vector_margin"].isna()]
    assert all("left no design" in n for n in empty["note"])


def test_report_virtual_experiment_section(report):
    """The [simulation] designs (here IOAC 3.2/90 and FOAC 0.4 15.4/49) side by side, with the paper's ordering."""
    path, _ = report
    text = path.read_text()
    assert "## Virtual experiment (paper Sec. IV)" in text
    assert "figures/experiment_time_series.png" in text
    ve = pd.read_csv(path.parent / "data" / "virtual_experiment.csv")
    assert list(ve["design"]) == ["IOAC 3.2/90", "FOAC 0.4 15.4/49"]
    assert {"F_int_ramp_mean", "F_h_ramp_mean", "E_int_total", "W_h", "A_F_int", "A_F_h", "A_P"} <= set(ve.columns)
    assert not ve["diverged"].any()
    assert ve["F_int_ramp_mean"].iloc[1] < ve["F_int_ramp_mean"].iloc[0]
    assert text.count("**Agrees** with the paper") == 2
    ts = pd.read_csv(path.parent / "data" / "experiment_time_series.csv")
    assert list(ts.columns) == ["t", "F_int IOAC 3.2/90", "E_int IOAC 3.2/90", "F_int FOAC 0.4 15.4/49", "E_int FOAC 0.4 15.4/49"]


@pytest.mark.parametrize("key,value,needle", [
    ("epsilon_levels", 1, "report.epsilon_levels"),
    ("cutoff_stiffness", [0.0], "report.cutoff_stiffness[0]"),
    ("boundary_scenarios", ["S9"], "report.boundary_scenarios"),
    ("published", "nope.toml", "report.published"),
    ("selection", {"a": {"rho_min_from": "b.ioac"}}, "report.selection.a.rho_min_from"),
    ("selection", {"a": {"objective": "max"}}, "report.selection.a.objective"),
    ("selection", {"a": {"bogus": 1}}, "report.selection.a.bogus"),
])
def test_report_settings_errors(tmp_path, key, value, needle):
    d = copy.deepcopy(paper_dict())
    d["report"][key] = value
    with pytest.raises(rp.ProblemError, match=re.escape(needle)):  # at load (files, names) or by validate_report_settings
        validate_report_settings(rp.parse_problem(d, source=str(ROOT / "problems" / "aydin2020.toml")))


def test_unknown_report_key_rejected_at_load():
    d = copy.deepcopy(paper_dict())
    d["report"]["colour"] = "red"
    with pytest.raises(rp.ProblemError, match="report.colour"):
        rp.parse_problem(d)


def test_problem_without_report_table(tmp_path):
    d = copy.deepcopy(paper_dict())
    del d["report"]
    pb = rp.parse_problem(d)
    s = validate_report_settings(pb)
    assert s.published is None and s.rules == () and s.cutoff_stiffness == (pb.selection_stiffness,)
    assert s.boundary_scenarios == ("S2", "S3")


def test_compare_cli(tmp_path, capsys):
    text = (ROOT / "problems" / "aydin2020.toml").read_text()
    text = text.replace("step = 0.1 }", "step = 10.0 }").replace("step = 1.0 }", "step = 50.0 }")
    (tmp_path / "aydin2020_published.toml").write_bytes((ROOT / "problems" / "aydin2020_published.toml").read_bytes())
    text = re.sub(r"\[report\.optimal_order\]\n([^\n]+\n)*", "", text)  # the CLI is tested here, not that section
    text = text.replace('boundary_scenarios = ["S2", "S3"]', "boundary_scenarios = []")
    pb = tmp_path / "tiny.toml"
    pb.write_text(text)
    out = tmp_path / "rep"
    assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    assert (out / "report.md").exists() and (out / "report.html").exists()
    assert f"robust-phri compare {pb} --out {out} --n-levels 3" in (out / "report.md").read_text()


from pathlib import Path  # noqa: E402


def test_paper_problem_keeps_its_text_and_opts_in_to_the_optimal_order(report):
    """`[report] paper = "aydin2020"` keeps the paper's captions; `[report.optimal_order]` runs the section, with
    alpha columns of the problem's own structures (here ioac and foac-0.4, not the paper's fixed 1/0.7/0.4/0.05)."""
    path, _ = report
    text = path.read_text()
    assert "paper Fig. 7" in text and "(paper Fig. 2)" in text and "## Virtual experiment (paper Sec. IV)" in text
    assert "## Optimal fractional order" in text
    fronts = pd.read_csv(path.parent / "data" / "optimal_order_fronts.csv")
    assert [c for c in fronts if c.startswith("cost_alpha_")] == ["cost_alpha_1", "cost_alpha_0.4"]
    np.testing.assert_allclose(fronts["epsilon"], np.arange(0.3, 0.9001, 0.05), atol=1e-12)
    sel = pd.read_csv(path.parent / "data" / "selection_table1_grid.csv")
    assert "stable_S1" in sel.columns
    assert sel.loc[sel["vector_margin"].notna(), "stable_S1"].astype(bool).all()
    assert "## Problem" in text  # the heading was dropped with the timing placeholder


@pytest.mark.parametrize("key,value,needle", [
    ("epsilon_levels", 100_000_000, "report.epsilon_levels: must be an integer in [2, 10000] (got 100000000)"),
    ("optimal_order", {"n_levels": 1e8}, "report.optimal_order.n_levels: must be an integer in [2, 10000] (got 100000000.0)"),
    ("optimal_order", {"grid_alphas": [0.5] * 100_000}, "report.optimal_order.grid_alphas: has 100000 entries (at most 1000)"),
    ("cutoff_stiffness", [610.0] * 200_000, "report.cutoff_stiffness: has 200000 entries (at most 1000)"),
    ("boundary_scenarios", ["S2"] * 2_000, "report.boundary_scenarios: has 2000 entries (at most 1000)"),
    ("selection", {f"r{i}": {} for i in range(1_001)}, "report.selection: has 1001 rules (at most 1000)"),
])
def test_report_counts_refused_up_front(key, value, needle):
    """adv14 item 3: epsilon_levels = 1e8 ran forever; 10^5 grid_alphas, 2 x 10^5 stiffnesses were accepted."""
    d = copy.deepcopy(paper_dict())
    d["report"][key] = value
    pb = rp.parse_problem(d, source=str(ROOT / "problems" / "aydin2020.toml"))
    with pytest.raises(rp.ProblemError) as info:
        validate_report_settings(pb)
    msg = str(info.value)
    assert needle in msg and len(msg) < 300, msg


def test_optimal_order_grid_check_memory_refused_up_front():
    """The grid check masks (alpha, level, design) arrays: sized from the lists, refused over the budget."""
    d = copy.deepcopy(paper_dict())
    d["report"]["optimal_order"] = {"grid_alphas": [round(0.001 * i, 3) for i in range(1, 1000)], "n_levels": 10_000}
    d["limits"] = {"memory_gib": 4.0}
    pb = rp.parse_problem(d, source=str(ROOT / "problems" / "aydin2020.toml"))
    with pytest.raises(rp.ProblemError, match=r"report\.optimal_order\.(grid_alphas|n_levels): needs about [0-9.e+]+ GiB "
                                              r"\(grid check: .*\), more than the memory budget of 4 GiB \(limits\.memory_gib\)"):
        validate_report_settings(pb)
    d["report"]["optimal_order"] = {"grid_alphas": [0.2, 0.5], "n_levels": 10_000}
    validate_report_settings(rp.parse_problem(d, source=str(ROOT / "problems" / "aydin2020.toml")))  # within the budget


# ------------------------------------------------------------------ the section registry
@pytest.fixture(scope="module")
def tiny_comparison(tmp_path_factory):
    """The comparison of a one-structure IOAC problem on a coarse grid with two ε levels (a few seconds)."""
    from robust_phri.applications.report import compare
    from test_report_robots import IOAC, _problem_file

    return compare(rp.load_problem(_problem_file(tmp_path_factory.mktemp("tiny"), IOAC)))


def _front_sizes(ctx):
    rows = [{"structure": sid, "front": kind, "designs": len(front)}
            for kind in ("grid", "epsilon") for sid, front in ctx.comp.fronts(kind).items()]
    ctx.doc.h(2, "Front sizes")
    ctx.doc.p("Designs on each **front**.")
    ctx.table(pd.DataFrame(rows), "front_sizes")


def test_a_section_added_to_the_registry_is_rendered(tmp_path, tiny_comparison, monkeypatch):
    """Issue 15: a new report section is one function plus one line in SECTIONS."""
    from robust_phri.applications.report import build_report, sections

    monkeypatch.setattr(sections, "SECTIONS", [*sections.SECTIONS, sections.Section("Front sizes", _front_sizes)])
    comp = build_report(tiny_comparison.problem, tmp_path, comparison=tiny_comparison)
    text = (tmp_path / "report.md").read_text()
    sec = text.split("## Front sizes\n\n", 1)[1].split("\n## ", 1)[0]
    assert sec.startswith("Designs on each **front**.\n\n| structure | front | designs |")
    assert "| ioac | grid |" in sec and "<sub>data: [data/front_sizes.csv](data/front_sizes.csv)</sub>" in sec
    assert text.index("## Front sizes") > text.index("## Corners vs the exact worst case") and "Failures" not in text
    html = (tmp_path / "report.html").read_text()
    assert "<h2>Front sizes</h2>" in html and "<b>front</b>" in html
    sizes = pd.read_csv(tmp_path / "data" / "front_sizes.csv")
    assert list(sizes["front"]) == ["grid", "epsilon"]
    assert sizes["designs"].tolist() == [len(tiny_comparison.fronts(k)["ioac"]) for k in ("grid", "epsilon")]
    assert comp.failures == {}


def test_a_failing_added_section_is_named_and_the_rest_written(tmp_path, tiny_comparison):
    from robust_phri.applications.report import SECTIONS, Section, build_report, outcome_messages

    def broken(ctx):
        ctx.doc.h(2, "Broken")
        ctx.table(pd.DataFrame({"x": [1]}), "broken")
        raise KeyError("no such column")

    comp = build_report(tiny_comparison.problem, tmp_path / "o", comparison=tiny_comparison,
                        sections=[SECTIONS[0], Section("Broken", broken), *SECTIONS[1:]])
    text = (tmp_path / "o" / "report.md").read_text()
    assert "## Broken\n\n**This section failed**: KeyError: 'no such column'\n" in text
    assert not (tmp_path / "o" / "data" / "broken.csv").exists()  # only what the report shows is written
    assert "## Problem" in text and "## Fair comparison" in text
    assert outcome_messages(comp) == ["section Broken failed: KeyError: 'no such column'"]


def test_report_figures_need_no_global_backend():
    """The report draws on figures with their own canvas: no ``matplotlib.use``, no pyplot."""
    import robust_phri.applications.report as R

    for path in Path(R.__file__).parent.glob("*.py"):
        src = path.read_text()
        assert "matplotlib.use(" not in src and "import matplotlib.pyplot" not in src and "plt." not in src, path.name
