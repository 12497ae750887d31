"""Shared fixtures: the paper problem, coarse copies of it, and small analytic problems."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

from robust_phri import load_problem, parse_problem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "aydin2020.toml"
#: What each ```python block of a page printed when tests/test_docs.py ran it, by the block's text: a test of a block's
#: output (tests/test_readme.py) reads it here instead of running the block a second time (the quick start: seconds)
BLOCK_OUTPUT: dict[str, str] = {}


def paper_dict(structures: dict | None = None) -> dict:
    """The paper problem as the dict its TOML parses to (a fresh copy).

    With ``structures``, these structure tables replace the paper's, and the
    ``[simulation]`` designs keep only those naming one of them.
    """
    with open(PAPER, "rb") as fh:
        d = tomllib.load(fh)
    if structures is not None:
        d["structures"] = structures
        d["simulation"]["designs"] = [x for x in d["simulation"]["designs"] if x["structure"] in structures]
    return d


def coarse_problem(m_step: float = 1.0, b_step: float = 10.0, **robustness) -> "Problem":  # noqa: F821
    """The paper problem with a coarser parameter grid (same physics and metric grids)."""
    d = copy.deepcopy(paper_dict())
    for st in d["structures"].values():
        st["m_F"]["step"] = m_step
        st["b_F"]["step"] = b_step
    d["robustness"].update(robustness)
    return parse_problem(d, source="coarse-aydin2020")


def coarse_problem_file(folder: Path, m_step: float = 10.0, b_step: float = 50.0) -> Path:
    """The paper problem file with a coarse grid, written into ``folder`` with its data files."""
    for data in PAPER.parent.glob("aydin2020_*"):
        (folder / data.name).write_bytes(data.read_bytes())
    text = PAPER.read_text().replace("step = 0.1 }", f"step = {m_step} }}").replace("step = 1.0 }", f"step = {b_step} }}")
    path = folder / "coarse.toml"
    path.write_text(text)
    return path


def first_order_problem(a: float = 20.0, corners=((0.0, 0.0, 0.0), (0.0, 0.0, 300.0))) -> "Problem":  # noqa: F821
    """P(s) = a/(s + a), no delay, IOAC; one scenario whose box has the given corners."""
    m = sorted({c[0] for c in corners})
    b = sorted({c[1] for c in corners})
    k = sorted({c[2] for c in corners})
    span = lambda v: [v[0], v[-1]]  # noqa: E731
    d = {
        "problem": {"name": "first-order"},
        "plant": {"G": {"num": [a], "den": [1.0, a]}, "H": {"num": [1.0], "den": [1.0]}},
        "scenarios": {"S": {"m_eq": span(m), "b_eq": span(b), "k_eq": span(k)}},
        "robustness": {"scenario": "S", "k_eq": k[-1], "f_min_hz": 0.001, "f_max_hz": 1000.0, "points_per_decade": 100},
        "transparency": {"n_points": 21, "z_ref": 1.0},
        "selection": {"stiffness": k[-1] if k[-1] > 0 else 100.0},  # k_e of omega_c: stated when no corner is stiff
        "structures": {"ioac": {"type": "ioac", "m_F": {"lower": 0.2, "upper": 20.0, "step": 2.0}, "b_F": {"lower": 1.0, "upper": 200.0, "step": 20.0}}},
    }
    return parse_problem(d, source="first-order")


@pytest.fixture(scope="session")
def paper():
    return load_problem(PAPER)
