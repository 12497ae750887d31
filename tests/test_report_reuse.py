"""Issue 19: `compare` after `run` computes nothing again and writes the same report.

A reduced paper problem (two structures on a 10 x 50 grid, three ε levels, an optimal-order section of two
orders and two levels, no virtual experiment): every scan, ε-front, stability boundary, optimal-order study and
box comparison is counted while `run` and then `compare` write into the same folder.
"""

from __future__ import annotations

import filecmp
import json
import re
import shutil
from collections import Counter
from pathlib import Path

import pandas as pd
import pytest

from robust_phri.applications.cli import main

from conftest import ROOT


def tiny_problem(tmp_path: Path) -> Path:
    """The paper's problem reduced to ioac and foac-0.4 on a coarse grid, with a two-order optimal-order section."""
    text = (ROOT / "problems" / "aydin2020.toml").read_text()
    text = text.replace("step = 0.1 }", "step = 10.0 }").replace("step = 1.0 }", "step = 50.0 }")
    text = re.sub(r"\[structures\.\"foac-0\.(7|05)\"\]\n([^\n]+\n)*", "", text)
    text, n = re.subn(r"levels = \[0\.3[^\n]*\]", "levels = [0.5, 0.6]\nalphas = [0.4, 1.0]\ngrid_alphas = [0.4, 1.0]", text)
    assert n == 1
    text = text.split("\n[simulation]")[0]
    (tmp_path / "aydin2020_published.toml").write_bytes((ROOT / "problems" / "aydin2020_published.toml").read_bytes())
    pb = tmp_path / "tiny.toml"
    pb.write_text(text)
    return pb


@pytest.fixture
def counted(monkeypatch):
    """Counter of the computations a report can make: scans, ε-fronts, stability boundaries, optimal-order studies,
    box comparisons."""
    import robust_phri.applications.report.comparison as C
    import robust_phri.applications.report.compute as R
    import robust_phri.applications.study as S
    import robust_phri.methods.scan as M
    import robust_phri.methods.studies.baseline as B
    import robust_phri.methods.studies.order as O

    calls = Counter()

    def count(what, fn):
        def run(*args, **kwargs):
            calls[what] += 1
            return fn(*args, **kwargs)
        return run

    # every module that holds a name of a computing function (imported at its top or at call time)
    for mod, name, what in ((S, "baseline", "scan"), (B, "baseline", "scan"), (C, "_epsilon", "epsilon"),
                            (M, "stability_boundary", "boundary"), (O, "order_study", "order"),
                            (R, "box_comparison", "box")):
        monkeypatch.setattr(mod, name, count(what, getattr(mod, name)))
    return calls


def _body(md: str) -> str:
    """The report without what may differ between two writings of it: command, wall time, reuse list, timings."""
    md = re.sub(r"```\nrobust-phri [^\n]*\n```", "", md)
    md = re.sub(r"Generating this report took [^\n]*\n", "", md)
    md = re.sub(r"Results already in the output folder[^\n]*\n\n(?:- [^\n]*\n)+\n", "", md)
    return md.split("## Timings")[0]


def test_compare_after_run_computes_nothing_and_gives_the_same_report(tmp_path, counted, capsys):
    pb = tiny_problem(tmp_path)
    out = tmp_path / "rep"
    capsys.readouterr()
    assert main(["run", str(pb), "--out", str(out), "--n-levels", "3"]) == 0
    err = capsys.readouterr().err
    # progress of every step over a few seconds (here shorter: the problem is small)
    for label in ("scan ioac", "epsilon ioac", "box vs corners", "optimal order", "figures"):
        assert re.search(rf"^{label} \[#+\] 100% (\d+)/\1 ", err, re.M), label
    # the order study's steps: 2 swept α, 2 free-α levels, the grid check
    assert re.findall(r"^optimal order \[[# ]+\] +\d+% (\d)/5 ", err, re.M) == ["0", "1", "2", "3", "4", "5"]
    # the counters see the run's computations (so that zero below means something)
    assert counted["scan"] == 2 and counted["epsilon"] >= 2 and counted["order"] == 1 and counted["box"] == 1
    assert counted["boundary"] == 4  # ioac and foac-0.4 at S2 and S3 (the reproduction's are these)
    assert len(pd.read_csv(out / "data" / "box_vs_corners.csv")) > 0
    assert (out / "studies" / "optimal_order.json").is_file() and (out / "studies" / "box_vs_corners.json").is_file()
    first = tmp_path / "first"
    shutil.copytree(out, first)

    counted.clear()
    capsys.readouterr()
    assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    assert dict(counted) == {}  # no scan, ε-front, stability boundary, optimal order or box comparison
    err = capsys.readouterr().err
    assert "%" not in err  # --quiet: no progress, the results still said
    for line in ("ioac: scan and ε-front reused", "foac-0.4: scan and ε-front reused",
                 "stability boundaries: reused from the output folder",
                 "box vs corners: reused from the output folder", "optimal order: reused from the output folder"):
        assert f"robust-phri: compare: {line}" in err

    # the same report files: every table's CSV and every figure byte for byte (timings apart), the same text
    cmp = filecmp.dircmp(first, out)
    for sub in ("data", "figures", "ioac", "foac-0.4", "studies"):
        c = cmp.subdirs[sub]
        assert not c.left_only and not c.right_only, sub
        _, mismatch, errors = filecmp.cmpfiles(first / sub, out / sub, c.common_files, shallow=False)
        assert mismatch in ([], ["timings.csv"]) and not errors, (sub, mismatch)
    assert _body((out / "report.md").read_text()) == _body((first / "report.md").read_text())
    md = (out / "report.md").read_text()
    assert "optimal order: reused from the output folder (same fingerprint)" in md

    # the Markdown's table of contents: every level-2 and -3 heading, each link to its own anchor (as in the HTML)
    toc = re.search(r"\*\*Contents\*\*\n\n((?:[ ]*- \[[^\n]*\n)+)", md).group(1)
    links = re.findall(r"\]\(#([^)]+)\)", toc)
    heads = re.findall(r'<a id="([^"]+)"></a>\n\n#{2,3} ', md)
    assert links == heads and len(links) > 10 and "optimal-fractional-order" in links
    html = (out / "report.html").read_text()
    assert all(f"<h2 id='{a}'>" in html or f"<h3 id='{a}'>" in html for a in links)
    assert md.index("**Contents**") < md.index("## Problem")

    # another headline level: only the optimal order is computed again, the box comparison still reused
    # (the figures are not drawn here: they were compared above, and drawing them is most of a report's time)
    import robust_phri.applications.report.build as build

    text = pb.read_text().replace("at = 0.55 ", "at = 0.6 ")
    assert text != pb.read_text()
    pb.write_text(text)
    counted.clear()
    capsys.readouterr()
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(build, "draw_figures", lambda data, out, progress=None: {})
        assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 0
    assert dict(counted) == {"order": 1}
    err = capsys.readouterr().err
    assert "optimal order: computed (the problem, its settings or the code changed)" in err
    assert json.loads((out / "studies" / "optimal_order.json").read_text())["result"]["summary"]["at_epsilon"] == \
        {"float": 0.6}


def test_an_interrupted_run_keeps_its_scans_and_summary_and_compare_computes_only_the_rest(tmp_path, counted, capsys,
                                                                                           monkeypatch):
    """A partial store: `run` interrupted in its second scan writes summary.csv (the second "missing") and
    results.json of the first; `compare` then computes only the missing scan, and a failing section is named,
    not stored, and computed again by the next report."""
    import robust_phri.applications.report.build as build
    import robust_phri.applications.study as S
    import robust_phri.methods.studies.order as O

    pb = tiny_problem(tmp_path)
    out = tmp_path / "rep"
    scan = S.baseline

    def interrupt_second(problem, sid, progress=None):
        if sid == "foac-0.4":
            raise KeyboardInterrupt
        return scan(problem, sid, progress)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(S, "baseline", interrupt_second)
        assert main(["run", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 130
    summary = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert summary[["structure", "status"]].values.tolist() == [["ioac", "ok"], ["foac-0.4", "missing"]]
    assert summary.loc[1, "error"] == "not computed: the run was interrupted"
    assert set(json.loads((out / "results.json").read_text())["structures"]) == {"ioac"}

    def failing(*args, **kwargs):
        raise RuntimeError("order study broke")

    counted.clear()
    capsys.readouterr()
    monkeypatch.setattr(build, "draw_figures", lambda data, out, progress=None: {})  # the figures are not what is tested here
    monkeypatch.setattr(O, "order_study", failing)
    assert main(["compare", str(pb), "--out", str(out), "--n-levels", "3", "--quiet"]) == 1
    assert counted["scan"] == 1  # foac-0.4 only
    err = capsys.readouterr().err
    for line in ("ioac: scan reused from the output folder (same problem fingerprint); ε-front computed (none stored)",
                 "foac-0.4: scan and ε-front computed (none stored)", "stability boundaries: computed (none stored)",
                 "box vs corners: computed (none stored)",
                 "optimal order: computed (none stored)",
                 "section Optimal fractional order failed: RuntimeError: order study broke"):
        assert f"robust-phri: compare: {line}\n" in err, line
    summary = pd.read_csv(out / "summary.csv", keep_default_na=False)
    assert summary[["structure", "status"]].values.tolist() == [["ioac", "ok"], ["foac-0.4", "ok"]]
    assert not (out / "studies" / "optimal_order.json").exists() and (out / "studies" / "box_vs_corners.json").exists()
    assert "## Optimal fractional order" in (out / "report.md").read_text()  # named as failed, the rest written

