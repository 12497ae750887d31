"""Section "Implementation" of the report (issue 17): the table of methods per selected design and the ρ figure."""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from robust_phri.applications.report import validate_report_settings
from robust_phri.applications.report.compute import ReportData
from robust_phri.applications.report.document import Document
from robust_phri.applications.report.implementation import (
    RATES_HZ,
    implementation_data,
    implementation_figure,
    implementation_table,
    render_implementation,
)
from robust_phri.applications.report.results import Comparison
from robust_phri.applications.report.sections import SECTIONS, Context
from robust_phri.methods.problem.parse import load_problem

TABLE2 = [("ioac", 3.2, 90.0), ("foac-0.7", 5.8, 71.0), ("foac-0.4", 15.4, 49.0)]


@pytest.fixture(scope="module")
def comp():
    problem = load_problem("problems/aydin2020.toml")
    return Comparison(problem, validate_report_settings(problem))


@pytest.fixture(scope="module")
def selections():
    grid = pd.DataFrame([{"structure": s, "m_F": m, "b_F": b, "vector_margin": 0.55, "transparency_cost": 12.0}
                         for s, m, b in TABLE2])
    return {"table2": {"grid": grid, "epsilon": grid}}


def test_table_every_method_and_the_auto_choice(comp, selections):
    t = implementation_table(comp, selections)
    assert set(t["structure"]) == {s for s, _, _ in TABLE2}
    assert (t.groupby("structure")["chosen"].apply(lambda c: (c != "").sum()) == 1).all()
    ioac = t[t["structure"] == "ioac"].set_index("method")
    assert set(ioac.index) == {"euler", "backward_euler", "zoh", "tustin"} and ioac.loc["tustin", "chosen"] == "auto"
    frac = t[t["structure"] == "foac-0.4"].set_index("method")
    assert {"oustaloup", "oustaloup_refined", "cfe", "cfe_al_alaoui", "grunwald"} <= set(frac.index)
    assert frac.loc["grunwald", "states"] == 1250 and bool(frac["stable"].all())
    # the refined Oustaloup filter of order 4 keeps rho of the Table II design (as test_implementation checks)
    assert abs(frac.loc["oustaloup_refined", "delta_rho"]) < 0.001
    np.testing.assert_allclose(t["vector_margin"] - t["rho_ideal"], t["delta_rho"], atol=1e-12)


def test_figure_rho_against_order_and_rate(comp, selections):
    figs = implementation_figure(comp, selections)
    fd = figs["implementation_rho"]
    sweeps = fd.args[0]
    assert set(sweeps["design"].str.contains("FOAC")) == {True}  # the fractional designs only
    rate = sweeps[sweeps["sweep"] == "rate"]
    assert sorted(set(rate["rate_hz"])) == list(RATES_HZ) and len(rate) == 2 * len(RATES_HZ)
    order = sweeps[(sweeps["sweep"] == "order") & (sweeps["method"] == "oustaloup_refined")]
    last = order[order["order"] == order["order"].max()]
    assert np.all(np.abs(last["vector_margin"] - last["rho_ideal"]) < 0.002)
    assert fd.draw(*fd.args).axes  # draws
    assert "implementation_rho" in fd.data


def test_section_renders_and_is_registered(comp, selections):
    assert [s.render for s in SECTIONS if s.title == "Implementation"] == [render_implementation]
    doc = Document()
    data = ReportData(comp, selections)
    data.implementation = implementation_data(comp, selections)
    assert "implementation_rho" in data.all_figures()
    render_implementation(Context(data, doc, {}))
    assert doc.blocks[0] == ("h", 2, "Implementation") and any(b[0] == "table" for b in doc.blocks)
    # a problem without [implementation]: no section, no figure
    bare = Comparison(dataclasses.replace(comp.problem, implementation=None), comp.settings)
    doc = Document()
    render_implementation(Context(ReportData(bare, selections), doc, {}))
    assert doc.blocks == [] and implementation_figure(bare, selections) == {}
    assert implementation_data(bare, selections) is None
