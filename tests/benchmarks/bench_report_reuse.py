"""Report benchmark (issue 19): a first `compare`, a second one that reuses everything, and `plot`.

Run:  python tests/benchmarks/bench_report_reuse.py [PROBLEM] [--out FOLDER]

Runs ``robust-phri compare PROBLEM --out FOLDER --quiet`` in a fresh folder
(everything computed), then again (everything reused: the scans, ε-fronts,
optimal order and box comparison from the folder), then ``robust-phri plot``
of every structure's ``front_epsilon.csv`` into a PDF, each in its own
process (interpreter start-up and imports included, as a user sees it), and
prints the wall times, the report's own steps (``data/timings.csv``) and
whether the second report's CSVs and figures equal the first's.
"""

from __future__ import annotations

import argparse
import filecmp
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PAPER = ROOT / "problems" / "aydin2020.toml"


def cli(*args: str) -> float:
    """Wall time [s] of ``robust-phri ARGS`` in a new process (exit status 0 required)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    code = "from robust_phri.applications.cli import console_main; console_main()"
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        sys.exit(f"robust-phri {' '.join(args)} failed ({p.returncode}): {p.stderr.strip().splitlines()[-1:]}")
    return dt


def steps(folder: Path) -> str:
    import pandas as pd

    t = pd.read_csv(folder / "data" / "timings.csv")
    return ", ".join(f"{s} {v:.1f}" for s, v in zip(t["step"], t["time_s"]) if v >= 0.5) or "all under 0.5 s"


def same_files(a: Path, b: Path) -> list[str]:
    """Files of the report's data/, figures/ and studies/ that differ between ``a`` and ``b`` (timings apart)."""
    out = []
    for sub in ("data", "figures", "studies"):
        names = sorted(p.name for p in (a / sub).iterdir())
        _, mismatch, errors = filecmp.cmpfiles(a / sub, b / sub, names, shallow=False)
        out += [f"{sub}/{n}" for n in mismatch + errors if n != "timings.csv"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("problem", nargs="?", default=str(PAPER))
    ap.add_argument("--out", help="output folder (default: a new temporary one)")
    a = ap.parse_args()
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_report_")) / "report"
    shutil.rmtree(out, ignore_errors=True)
    print(f"problem {a.problem}, output {out}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}")
    t_first = cli("compare", a.problem, "--out", str(out), "--quiet")
    print(f"compare, first (everything computed): {t_first:.1f} s; steps ≥ 0.5 s: {steps(out)}")
    first = out.with_name(out.name + "_first")
    shutil.rmtree(first, ignore_errors=True)
    shutil.copytree(out, first)
    t_again = cli("compare", a.problem, "--out", str(out), "--quiet")
    print(f"compare, again (everything reused): {t_again:.1f} s; steps ≥ 0.5 s: {steps(out)}")
    diff = same_files(first, out)
    print("second report's CSVs, figures and studies: " + ("the same as the first's" if not diff else f"differ: {diff}"))
    fronts = sorted(str(p) for p in out.glob("*/front_epsilon.csv"))
    t_plot = cli("plot", *fronts, "--out", str(out / "fronts.pdf"))
    print(f"plot of {len(fronts)} ε-fronts into a PDF: {t_plot:.1f} s; load {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
