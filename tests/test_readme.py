"""The README's "add your own structure" example runs as written."""

from __future__ import annotations

import re

import numpy as np

from conftest import ROOT


def test_readme_structure_example_runs(monkeypatch, capsys):
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- readme-structure-example -->\s*```python\n(.*?)```", text, re.S).group(1)
    monkeypatch.chdir(ROOT)
    ns: dict = {}
    exec(compile(block, "README.md", "exec"), ns)
    rho = float(capsys.readouterr().out.strip().strip("[]"))
    assert 0.3 < rho < 0.8
    # extra damping makes a design more robust than plain IOAC with the same b_F
    import robust_phri as rp

    plain = rp.evaluate(ns["problem"], "ioac", {"m_F": 3.2, "b_F": 85.0})
    e90 = rp.evaluate(ns["problem"], "ioac", {"m_F": 3.2, "b_F": 90.0})
    assert np.isclose(rho, e90.vector_margin, rtol=1e-9)  # d = 5 adds to b_F exactly
    assert plain.vector_margin < rho
