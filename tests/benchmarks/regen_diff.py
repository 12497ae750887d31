"""Regenerate every number the package produces and diff it against a reference.

Run:  python tests/benchmarks/regen_diff.py OUT [--reference REF] [--skip-report]

Writes into OUT, through the command line (so the script does not depend on
the package's internal layout):

* ``report/``: ``robust-phri run problems/aydin2020.toml`` (the committed
  report's study), compared against ``reports/aydin2020`` unless
  ``--reference`` is given;
* ``fronts/<problem>/<structure>_{epsilon,grid,weighted_sum}.csv`` and the
  scans' ``grid.parquet`` for the robot problems of ``problems/``;
* ``evaluate/<problem>.json``: ``evaluate --json`` of fixed designs.

With ``--reference REF`` (a previous OUT, e.g. made on the old layout), every
CSV, Parquet and JSON file under REF is compared with its twin under OUT:
same columns, same rows, numbers equal to 1e-12 relative (timing columns
and timing lines aside).  Prints one line per differing file and exits 1 if
any differ.  Made for the redesign of issue 15 ("every number the package
produced before is produced again"); not collected by pytest.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[2]
PROBLEMS = ROOT / "problems"
#: Columns that measure the machine, not the method.
TIMING = {"solve_time_s", "time_s", "wall_s", "seconds", "elapsed_s", "cpu_s"}
#: Robot problems and the structures whose fronts and scans are regenerated.
FRONTS = {
    "franka_contact": ["ioac", "foac-0.5"],
    "rehab_msd": ["msd", "foac-free-alpha"],
    "cobot_resonance": None,
    "exo_unstable": None,
    "gantry_frd": None,
    "aydin2020_frd": ["ioac"],
}
DESIGNS = {
    "aydin2020": [("ioac", "m_F=3", "b_F=90"), ("foac-0.4", "m_F=3", "b_F=40"), ("ioac", "m_F=-1", "b_F=20")],
    "franka_contact": [("ioac", "m_F=2.2", "b_F=34.5"), ("foac-0.5", "m_F=40", "b_F=0")],
    "rehab_msd": [("msd", "m_F=1e6", "b_F=0.01", "k_F=0")],
}
RTOL = 1e-12


def cli(*args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "robust_phri", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)


def regenerate(out: Path, report: bool) -> None:
    out.mkdir(parents=True, exist_ok=True)
    if report:
        r = cli("run", str(PROBLEMS / "aydin2020.toml"), "--out", str(out / "report"), "--quiet")
        print(f"run aydin2020: exit {r.returncode}", flush=True)
    for problem, structures in FRONTS.items():
        toml = str(PROBLEMS / f"{problem}.toml")
        if structures is None:
            structures = _first_structures(toml)
        folder = out / "fronts" / problem
        folder.mkdir(parents=True, exist_ok=True)
        for s in structures:
            r = cli("front", toml, "--structure", s, "--method", "epsilon", "--n-levels", "30",
                    "--out", str(folder / f"{s}_epsilon.csv"), "--quiet")
            (folder / f"{s}_epsilon.exit").write_text(f"{r.returncode}\n{r.stderr.strip()}\n")
            r = cli("scan", toml, "--structure", s, "--out", str(folder / f"{s}_scan"), "--quiet")
            (folder / f"{s}_scan.exit").write_text(f"{r.returncode}\n")
            print(f"{problem} {s}: done", flush=True)
    for problem, designs in DESIGNS.items():
        rows = []
        for s, *params in designs:
            args = ["evaluate", str(PROBLEMS / f"{problem}.toml"), "--structure", s, "--json"]
            for p in params:
                args += ["--param", p]
            r = cli(*args)
            rows.append({"args": args[2:], "exit": r.returncode,
                         "result": json.loads(r.stdout) if r.stdout.strip().startswith("{") else r.stdout})
        (out / "evaluate").mkdir(exist_ok=True)
        (out / "evaluate" / f"{problem}.json").write_text(json.dumps(rows, indent=1, default=str))


def _first_structures(toml: str) -> list[str]:
    import tomllib

    return list(tomllib.loads(Path(toml).read_text()).get("structures", {}))[:2]


def _frame(path: Path) -> pd.DataFrame:
    if path.suffix == ".parquet":
        return pd.read_parquet(path)
    return pd.read_csv(path)


def _same_values(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        try:
            fa, fb = float(a), float(b)
        except (TypeError, ValueError):
            return a == b
        if math.isnan(fa) and math.isnan(fb):
            return True
        return fa == fb or abs(fa - fb) <= RTOL * max(abs(fa), abs(fb))
    if isinstance(a, dict) and isinstance(b, dict):
        keys = (set(a) | set(b)) - TIMING
        return all(_same_values(a.get(k), b.get(k)) for k in keys)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same_values(x, y) for x, y in zip(a, b))
    return a == b


def _text(x: np.ndarray) -> np.ndarray:
    """Values as plain strings, every missing value as one token (pandas 3 keeps NaN in string columns)."""
    return np.array(["<NA>" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v) for v in x], dtype=object)


def diff_frames(a: pd.DataFrame, b: pd.DataFrame) -> str | None:
    cols_a = [c for c in a.columns if c not in TIMING]
    cols_b = [c for c in b.columns if c not in TIMING]
    if cols_a != cols_b:
        return f"columns {cols_a} != {cols_b}"
    if len(a) != len(b):
        return f"rows {len(a)} != {len(b)}"
    if len(a) and "step" in a.columns and "time_s" in a.columns:
        return None  # the timings table itself
    for c in cols_a:
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind in "fc" or y.dtype.kind in "fc":
            try:
                xf, yf = x.astype(float), y.astype(float)
            except (TypeError, ValueError):
                bad = _text(x) != _text(y)
                if bad.any():
                    return f"column {c}: {bad.sum()} differ"
                continue
            close = np.isclose(xf, yf, rtol=RTOL, atol=0.0, equal_nan=True)
            if not close.all():
                i = int(np.flatnonzero(~close)[0])
                return f"column {c}: {int((~close).sum())} differ, first row {i}: {xf[i]!r} vs {yf[i]!r}"
        else:
            xs, ys = _text(x), _text(y)
            bad = xs != ys
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                return f"column {c}: {int(bad.sum())} differ, first row {i}: {xs[i]!r} vs {ys[i]!r}"
    return None


def compare(ref: Path, out: Path) -> int:
    failures = 0
    files = sorted(p for p in ref.rglob("*") if p.suffix in {".csv", ".parquet", ".json", ".exit"})
    for p in files:
        rel = p.relative_to(ref)
        if "chunks" in rel.parts or rel.name in {"timings.csv", "manifest.json"}:
            continue
        q = out / rel
        if not q.exists():
            print(f"MISSING {rel}")
            failures += 1
            continue
        if p.suffix == ".json":
            same = _same_values(json.loads(p.read_text()), json.loads(q.read_text()))
            msg = None if same else "JSON differs"
        elif p.suffix == ".exit":
            msg = None if p.read_text().splitlines()[:1] == q.read_text().splitlines()[:1] else "exit code differs"
        else:
            msg = diff_frames(_frame(p), _frame(q))
        if msg:
            print(f"DIFF {rel}: {msg}")
            failures += 1
    print(f"{len(files)} files compared, {failures} differ")
    return 1 if failures else 0


def main(argv: list[str]) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path)
    ap.add_argument("--reference", type=Path, default=None)
    ap.add_argument("--skip-report", action="store_true")
    ap.add_argument("--compare-only", action="store_true")
    args = ap.parse_args(argv)
    if not args.compare_only:
        regenerate(args.out, report=not args.skip_report)
    status = 0
    if not args.skip_report and args.reference is None:
        status |= compare(ROOT / "reports" / "aydin2020", args.out / "report")
    if args.reference is not None:
        status |= compare(args.reference, args.out)
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
