"""The command line's entry points: ``robust-phri``, ``python -m robust_phri`` and ``python -m robust_phri.applications.cli``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "problems" / "aydin2020.toml"


@pytest.mark.parametrize("module", ["robust_phri", "robust_phri.applications.cli"])
def test_python_dash_m_runs_the_cli(module):
    """(was: ``python -m robust_phri.applications.cli ...`` printed nothing and exited 0)"""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-m", module, "evaluate", str(PAPER), "--structure", "ioac",
                          "--param", "m_F=3.2", "--param", "b_F=90", "--json"],
                         capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    # k_e of cutoff_hz is in the JSON, so cutoff_hz can be read without the problem file
    assert d["cutoff_stiffness"] == 610.0 and d["stable"] is True
    bad = subprocess.run([sys.executable, "-m", module, "evaluate", str(PAPER), "--structure", "nope",
                          "--param", "m_F=1"], capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
