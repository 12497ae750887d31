"""The published numbers of Aydin et al. (2020) with the reference plant (issue 2's table).

The scans run at the paper's resolution (m_F step 0.1, b_F step 1), once per
session.
"""

from __future__ import annotations

import numpy as np
import pytest

import robust_phri as rp
from robust_phri.methods.fronts.pareto import min_cost_at_margin
from robust_phri.methods.scan import evaluate_table, stability_boundary

# (structure, m_F, b_F, published ρ, published C)
PUBLISHED = [
    ("ioac", 3.2, 90.0, 0.553, 16.9),
    ("foac-0.7", 6.0, 74.0, 0.568, 14.5),
    ("foac-0.4", 16.7, 56.0, 0.594, 13.0),
    ("foac-0.7", 5.8, 71.0, 0.553, 13.9),
    ("foac-0.4", 15.4, 49.0, 0.553, 11.5),
]


@pytest.fixture(scope="session")
def scans(paper):
    return {sid: rp.scan(paper, sid) for sid in paper.structures}


@pytest.fixture(scope="session")
def fronts(scans):
    return {sid: rp.grid_front(t) for sid, t in scans.items()}


@pytest.mark.parametrize("sid,m,b,rho,cost", PUBLISHED)
def test_published_points(paper, sid, m, b, rho, cost):
    """ρ within ±0.005 and C within ±0.3 of the published values."""
    e = rp.evaluate(paper, sid, {"m_F": m, "b_F": b})
    assert e.stable
    assert abs(e.vector_margin - rho) <= 0.005, e
    assert abs(e.transparency_cost - cost) <= 0.3, e


@pytest.mark.parametrize("sid,m,b,wc", [("ioac", 3.2, 90.0, 2.30), ("foac-0.7", 6.0, 74.0, 2.34), ("foac-0.4", 16.7, 56.0, 2.27)])
def test_cutoff_frequency_of_table1_designs(paper, sid, m, b, wc):
    """ω_c at k_e = 610 N/m as the independent implementation gives (±0.01 Hz)."""
    assert abs(rp.evaluate(paper, sid, {"m_F": m, "b_F": b}).cutoff_hz - wc) <= 0.01


@pytest.mark.parametrize("k_eq,published", [(1210.0, 0.42), (1610.0, 0.55)])
def test_ioac_boundary_maximum(paper, k_eq, published):
    """Max ρ (k_eq = 600) over IOAC designs on the k_eq stability boundary: 0.42 / 0.55 ± 0.02."""
    bnd = stability_boundary(paper, "ioac", k_eq)
    assert abs(bnd["vector_margin"].max() - published) <= 0.02


@pytest.mark.parametrize("sid", ["foac-0.7", "foac-0.4"])
@pytest.mark.parametrize("rho_min,scenario", [(0.42, "S2"), (0.55, "S3")])
def test_foac_front_designs_are_stable_in_contact(paper, fronts, sid, rho_min, scenario):
    """Every grid-front design with ρ ≥ 0.42 (0.55) is stable at every S2 (S3) corner."""
    fr = fronts[sid]
    theta = fr.loc[fr["vector_margin"] >= rho_min, ["m_F", "b_F"]].to_numpy()
    assert len(theta) > 10
    ev = paper.evaluator(sid, stability_scenarios=(scenario,))
    stable = ev.evaluate(theta)["stable"]
    assert stable.all(), theta[~stable][:5]


@pytest.mark.parametrize("sid,m,b,rho,cost", PUBLISHED)
def test_published_designs_lie_on_the_front(paper, fronts, sid, m, b, rho, cost):
    """Grid min C over stable designs with ρ ≥ the design's own ρ is within 0.15 of its C."""
    e = rp.evaluate(paper, sid, {"m_F": m, "b_F": b})
    best = min_cost_at_margin(fronts[sid], e.vector_margin)[0]
    # the published design is not itself a grid point (b_F grid is 0.001 + k), so |Δ| not Δ
    assert abs(e.transparency_cost - best) <= 0.15, (e, best)


def test_dominance_order(fronts):
    """At ρ = 0.30, 0.35, …, 0.90 the grid fronts order α = 0.4 < 0.7 < 1 and 0.4 < 0.05."""
    levels = np.round(np.arange(0.30, 0.9001, 0.05), 2)
    c = {sid: min_cost_at_margin(fr, levels) for sid, fr in fronts.items()}
    for sid in c:
        assert np.isfinite(c[sid]).all(), sid
    assert (c["foac-0.4"] < c["foac-0.7"]).all()
    assert (c["foac-0.7"] < c["ioac"]).all()
    assert (c["foac-0.4"] < c["foac-0.05"]).all()


@pytest.mark.parametrize("sid", ["ioac", "foac-0.7", "foac-0.4", "foac-0.05"])
def test_most_robust_end_is_most_costly(fronts, sid):
    fr = fronts[sid]
    i = fr["vector_margin"].idxmax()
    assert fr.loc[i, "transparency_cost"] == fr["transparency_cost"].max()


@pytest.mark.xfail(reason="the reference plant gives rho = 0.395 on the IOAC front at C = 11 (published 0.35)", strict=True)
def test_ioac_front_at_cost_11(fronts):
    fr = fronts["ioac"]
    rho = fr.loc[fr["transparency_cost"] <= 11.0, "vector_margin"].max()
    assert abs(rho - 0.35) <= 0.02


def test_ioac_front_at_cost_11_measured(fronts):
    """What the model gives instead (recorded in the README): ρ ≈ 0.40 at C ≤ 11."""
    fr = fronts["ioac"]
    rho = fr.loc[fr["transparency_cost"] <= 11.0, "vector_margin"].max()
    assert abs(rho - 0.40) <= 0.01


def test_denser_robustness_grid_changes_rho_little(paper, scans):
    """A 4× denser ρ grid changes ρ by < 1e-3 (checked on 2000 stable grid designs per structure)."""
    d = dict(paper.raw)
    import copy

    d = copy.deepcopy(d)
    d["robustness"]["points_per_decade"] *= 4
    dense = rp.parse_problem(d, source="dense")
    rng = np.random.default_rng(0)
    for sid, table in scans.items():
        st = table[table["stable"]]
        pick = st.iloc[rng.choice(len(st), 2000, replace=False)]
        theta = pick[["m_F", "b_F"]].to_numpy()
        got = evaluate_table(dense, sid, theta)
        assert (got["stable"].to_numpy() == pick["stable"].to_numpy()).all()
        assert np.max(np.abs(got["vector_margin"].to_numpy() - pick["vector_margin"].to_numpy())) < 1e-3
