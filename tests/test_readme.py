"""The README's claims: its commands are those CI runs, its examples print what it says."""

from __future__ import annotations

import re

import numpy as np

from conftest import BLOCK_OUTPUT, ROOT

README = (ROOT / "README.md").read_text(encoding="utf-8")


def _block(marker: str) -> str:
    return re.search(rf"<!-- {marker} -->\s*```python\n(.*?)```", README, re.S).group(1)


def _run(block: str, monkeypatch) -> dict:
    monkeypatch.chdir(ROOT)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    return ns


def test_readme_is_the_door():
    # about 6-8 KB: what it is, install, the two commands, a quick start, links (the rest is in docs/)
    assert 4_000 < len(README.encode()) < 9_000


def test_readme_commands_are_what_ci_runs():
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert 'pip install -e ".[test]"' in README and 'pip install --quiet -e ".[test]"' in ci
    assert "\npytest\n" in README and "python -m pytest -q" in ci
    assert "robust-phri run problems/aydin2020.toml\n" in README


def test_readme_quickstart_prints_what_it_says(monkeypatch, capsys):
    block = _block("readme-quickstart")
    said = re.search(r"^print\(e\.stable.*#\s*(.+)$", block, re.M).group(1).strip()
    if block not in BLOCK_OUTPUT:  # not yet run by tests/test_docs.py in this session
        _run(block, monkeypatch)
        BLOCK_OUTPUT[block] = capsys.readouterr().out
    out = BLOCK_OUTPUT[block].splitlines()
    assert out[0] == said
    assert out[1].startswith("rho >= 0.6, minimise C") and "selected" in out[1]


def test_readme_structure_example_runs(monkeypatch, capsys):
    ns = _run(_block("readme-structure-example"), monkeypatch)
    rho = float(capsys.readouterr().out.strip())
    # extra damping makes a design more robust than plain IOAC with the same b_F
    import robust_phri as rp

    plain = rp.evaluate(ns["problem"], "ioac", {"m_F": 3.2, "b_F": 85.0})
    e90 = rp.evaluate(ns["problem"], "ioac", {"m_F": 3.2, "b_F": 90.0})
    assert np.isclose(rho, e90.vector_margin, rtol=1e-9)  # d = 5 adds to b_F exactly
    assert plain.vector_margin < rho
    assert ns["DampedMass"].is_affine and ns["problem"].structure("damped-mass").structure.is_affine
