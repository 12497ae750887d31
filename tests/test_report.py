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
    # the paper's 13 optimal-order levels and compared orders (1, 0.4), but three swept and grid-check orders instead
    # of the default 20 and 39: the section's whole time on this grid
    d["report"]["optimal_order"].update(alphas=[0.4, 0.7, 1.0], grid_alphas=[0.4, 0.7, 1.0])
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
    text = text.split("\n[simulation]")[0]  # nor the virtual experiment (the compare runs twice below)
    pb = tmp_path / "tiny.toml"
    pb.write_text(text)
    out = tmp_path / "rep"
    assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    assert (out / "report.md").exists() and (out / "report.html").exists()
    assert f"robust-phri compare {pb} --out {out} --n-levels 3" in (out / "report.md").read_text()
    first = (out / "report.md").read_text()
    grid_mtime = (out / "ioac" / "grid.parquet").stat().st_mtime_ns

    # issue 19: a second compare of the same problem computes no scan and no ε-front, and gives the same report
    import robust_phri.applications.report.build as build
    import robust_phri.applications.report.comparison as C
    import robust_phri.applications.study as S
    import robust_phri.methods.studies.baseline as B

    def computed(*a, **k):
        raise AssertionError("computed again")

    with pytest.MonkeyPatch.context() as mp:
        for mod, name in ((C, "_epsilon"), (S, "baseline"), (B, "baseline")):
            mp.setattr(mod, name, computed)
        # the figures of the first compare are listed, not drawn again (half this test's time): that a reused
        # comparison draws the same figures byte for byte is test_report_reuse's
        mp.setattr(build, "draw_figures", lambda data, out, progress=None: data.all_figures())
        capsys.readouterr()
        assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "ioac: scan and ε-front reused from the output folder (same problem fingerprint)" in err
    assert (out / "ioac" / "grid.parquet").stat().st_mtime_ns == grid_mtime  # not rewritten
    second = (out / "report.md").read_text()

    def body(t):  # the wall time and the timings differ; the reuse is stated
        t = re.sub(r"Generating this report took .*\n", "", t)
        t = re.sub(r"Results already in the output folder[^\n]*\n\n(?:- [^\n]*\n)+\n", "", t)
        return t.split("## Timings")[0]

    assert body(second) == body(first)
    # another number of levels: the ε-fronts computed again, the scans reused; --recompute: nothing reused
    from robust_phri.applications.cli import build_parser
    from robust_phri.applications.report.stored import fingerprints, load_stored

    problem = rp.load_problem(pb)
    stored = load_stored(out, fingerprints(problem, validate_report_settings(problem), 4))
    assert set(stored.baselines) == {"ioac", "foac-0.7", "foac-0.4", "foac-0.05"} and not stored.epsilon
    assert stored.lines()[0] == ("ioac: scan reused from the output folder (same problem fingerprint); "
                                 "ε-front computed (its levels or the selection rules changed)")
    assert build_parser().parse_args(["compare", str(pb), "--recompute"]).recompute
    assert not build_parser().parse_args(["compare", str(pb)]).recompute

    # issue 19: `plot` draws front CSVs into a vector figure
    fig = tmp_path / "fronts.pdf"
    assert main(["plot", str(out / "ioac" / "front_epsilon.csv"), str(out / "ioac" / "front_grid.csv"),
                 "--label", "ioac ε", "--label", "ioac grid", "--out", str(fig)]) == 0
    assert fig.read_bytes()[:5] == b"%PDF-"
    assert main(["plot", str(out / "ioac" / "front_grid.csv"), "--out", str(tmp_path / "f.jpg")]) == 2
    assert "--out" in capsys.readouterr().err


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
    assert "<h2 id='front-sizes'>Front sizes</h2>" in html and "<a href='#front-sizes'>" in html
    assert "<b>front</b>" in html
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


# ------------------------------------------------------------------ issue 19: figures and page a reviewer accepts
def _png_dpi(path: Path) -> float:
    """Horizontal resolution of a PNG from its pHYs chunk [dots per inch]."""
    import struct

    data = path.read_bytes()
    i = data.index(b"pHYs")
    ppm_x, _, unit = struct.unpack(">IIB", data[i + 4:i + 13])
    assert unit == 1  # per metre
    return ppm_x * 0.0254


def test_report_figures_have_a_pdf_and_200_dpi(report):
    path, _ = report
    pngs = sorted((path.parent / "figures").glob("*.png"))
    assert len(pngs) >= 6
    for png in pngs:
        assert png.with_suffix(".pdf").read_bytes()[:5] == b"%PDF-", png.name
        assert _png_dpi(png) >= 199.5, png.name
    html = (path.parent / "report.html").read_text()
    assert "href='figures/pareto_fronts.pdf'" in html


def test_one_style_per_structure_in_every_figure(tiny_comparison):
    """The style map is built once from the problem's structures: the same colour in the Pareto and ω_c figures."""
    from robust_phri.applications.report import figures as F
    from robust_phri.applications.report.styles import UNSTABLE_COLOR

    comp = tiny_comparison
    styles = comp.styles()
    assert styles == comp.styles() and list(styles) == list(comp.problem.structures)
    fr = {sid: {"epsilon": e, "grid": comp.fronts("grid")[sid]} for sid, e in comp.fronts("epsilon").items()}
    fig = F.pareto_figure(fr, comp.labels(), [], styles=styles)
    left, right = fig.axes[:2]
    eps_line = next(ln for ln in left.lines if ln.get_label() == comp.labels()["ioac"])
    assert eps_line.get_color() == styles["ioac"].color
    assert all(len(ln.get_xdata()) <= F.MAX_GRID_POINTS for ln in right.lines)
    # the maps: unstable designs in their own colour, one colour bar for the panels
    grid = comp.baselines["ioac"].grid
    names = comp.problem.structures["ioac"].param_names
    fig = F.map_figure({"ioac": grid}, {"ioac": names}, {"ioac": ["kg", "N s/m"]}, {"ioac": "IOAC"}, "vector_margin")
    mesh = fig.axes[0].collections[0]
    assert np.allclose(mesh.get_cmap().get_bad(), __import__("matplotlib").colors.to_rgba(UNSTABLE_COLOR))
    assert len(fig.axes) == 2  # one panel and one colour bar


def test_report_html_has_contents_and_no_nan(report):
    path, _ = report
    html = (path.parent / "report.html").read_text()
    md = path.read_text()
    assert "<nav class='toc'>" in html and "<a href='#reproduction-of-the-published-numbers'>" in html
    assert "id='reproduction-of-the-published-numbers'" in html
    assert not re.search(r"<td[^>]*>nan</td>", html) and "| nan |" not in md
    assert "<td class=n>" in html and "<div class='tw'>" in html
    rep = pd.read_csv(path.parent / "data" / "reproduction.csv")
    # the paper states a bound for omega_c: kept as a bound, checked as the inequality; ours in reference_from
    bound = rep[rep["item"].str.contains("meets the published bound")]
    assert len(bound) and (bound["paper"] == "≥ 2.3").all()
    assert ((bound["ours"] >= 2.3) == (bound["result"] == "pass")).all()
    indep = rep[rep["item"].str.contains("independent T_disp")]
    assert indep["paper"].isna().all() and (indep["reference_from"] == "ours: independent T_disp").all()


def _browser():
    import shutil

    return next((b for b in ("chromium-headless-shell", "chromium", "chromium-browser", "google-chrome")
                 if shutil.which(b)), None)


def test_report_html_fits_800_px_in_a_real_browser(report, tmp_path):
    """Rendered by headless Chromium at 800 px: no element reaches past the page width (wide tables scroll
    in their own box) — and a screenshot is taken."""
    import subprocess

    browser = _browser()
    if browser is None:
        pytest.skip("no Chromium on this machine (Debian: apt-get install chromium-headless-shell)")
    path, _ = report
    page = (path.parent / "report.html").read_text()
    probe = ("<script>addEventListener('load',()=>{const w=document.documentElement.clientWidth;const bad=[];"
             "for(const e of document.body.querySelectorAll('*')){if(e.closest('.tw')&&!e.classList.contains('tw'))"
             "continue;const r=e.getBoundingClientRect();if(r.right>w+1)bad.push(e.tagName+':'+Math.round(r.right));}"
             "document.body.setAttribute('data-overflow',bad.slice(0,5).join(' ')||'none');"
             "document.body.setAttribute('data-scroll',document.documentElement.scrollWidth+'/'+w);});</script>")
    (path.parent / "probe.html").write_text(page.replace("</body>", probe + "</body>"))
    try:
        args = [browser, "--no-sandbox", "--disable-gpu", "--hide-scrollbars", "--window-size=800,1000"]
        dom = subprocess.run([*args, "--virtual-time-budget=5000", "--dump-dom", (path.parent / "probe.html").as_uri()],
                             capture_output=True, text=True, timeout=120).stdout
        shot = tmp_path / "report800.png"
        subprocess.run([*args, f"--screenshot={shot}", (path.parent / "report.html").as_uri()],
                       capture_output=True, timeout=120)
    finally:
        (path.parent / "probe.html").unlink()
    m = re.search(r'data-overflow="([^"]*)"', dom)
    assert m, dom[:500]
    assert m.group(1) == "none", m.group(1)
    w, client = re.search(r'data-scroll="(\d+)/(\d+)"', dom).groups()
    assert int(w) <= int(client)
    assert shot.exists() and shot.stat().st_size > 10_000
