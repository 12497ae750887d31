"""Results already in the output folder: reused by ``compare`` when they are of the same problem.

``run`` and ``compare`` write, beside the results, ``results.json``: per
structure the fingerprint of its scan (every problem value that changes a
scan row, :func:`robust_phri.methods.scan.fingerprint.fingerprint_parts`,
and the code that computed it) and of its ε-front (the scan's, the number
of levels and the selection rules, which add levels).  A later report of the
same folder loads the scan files and ``front_epsilon.csv`` of each structure
whose fingerprints match instead of computing them; whatever changed is
computed again.  Each scan is recorded as soon as its files are written
(:func:`scan_recorder`), so the scans of an interrupted run are reused; an
ε-front only once every front is final (refined for the selection rules).
The report's other slow parts (boundaries, optimal order, box comparison)
are stored by :mod:`.stored_parts`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ...methods.problem import Problem
from ...methods.problem.report import ReportSettings
from ...methods.scan.fingerprint import digest_parts, fingerprint_parts, hexdigest
from ...methods.studies.baseline import Baseline
from ..checkpoint import source_digest
from ..files import write_text
from ..study import output_path

__all__ = ["STORE_NAME", "Stored", "fingerprints", "scan_fingerprint", "load_stored", "write_fingerprints", "scan_recorder", "computing_code_digest"]

#: The fingerprint file, in the output folder.
STORE_NAME = "results.json"
_FORMAT = 1


def computing_code_digest() -> str:
    """Digest of the source of the floors that compute scans and fronts (``robust_phri/model``, ``methods``).

    The report's own code (figures, tables) is left out: changing how a
    result is drawn does not make it stale.
    """
    return source_digest(("model", "methods"))


def scan_fingerprint(problem: Problem, sid: str, code: str) -> str:
    """Digest of the scan of structure ``sid`` computed by the code of digest ``code`` (:func:`computing_code_digest`)."""
    return digest_parts({**fingerprint_parts(problem, sid, 0, 0), "code": code})


def fingerprints(problem: Problem, settings: ReportSettings | None, n_levels: int) -> dict[str, dict[str, str]]:
    """structure → {"scan": digest, "epsilon": digest} of the results the report computes (no settings: scans only)."""
    code = computing_code_digest()
    out = {}
    for sid in problem.structures:
        scan = scan_fingerprint(problem, sid, code)
        if settings is None:
            out[sid] = {"scan": scan}
            continue
        eps = hexdigest((scan, int(n_levels), [(r.name, r.rho_min, r.rho_min_from, r.cost_max, r.cutoff_min_hz,
                                                 r.stiffness, r.objective) for r in settings.rules]))
        out[sid] = {"scan": scan, "epsilon": eps}
    return out


def write_fingerprints(out: Path, prints: dict[str, dict[str, str]], baselines, epsilon) -> Path:
    """Write ``results.json``: the fingerprints of the structures whose scan (and ε-front) are on disk."""
    entries = {}
    for sid, fp in prints.items():
        if sid in baselines:
            entries[sid] = {"scan": fp["scan"], **({"epsilon": fp["epsilon"]} if sid in epsilon else {})}
    text = json.dumps({"format": _FORMAT, "structures": entries}, indent=1, sort_keys=True) + "\n"
    return write_text(text, output_path(out, STORE_NAME))


def scan_recorder(out: Path, problem: Problem, prints: dict | None = None, epsilon: dict | None = None):
    """An ``on_scan(summary)`` for :func:`~robust_phri.applications.study.run_study`: ``results.json`` of the scans done so far.

    So the scans of a run interrupted later are reused.  ``prints``: the
    :func:`fingerprints` (default: of the scans only); ``epsilon``: ε-fronts
    already on disk (and recorded in ``prints``) that stay recorded.
    """
    prints = prints if prints is not None else fingerprints(problem, None, 0)
    return lambda summary: write_fingerprints(out, prints, summary.done, epsilon or {})


@dataclass
class Stored:
    """What :func:`load_stored` found: reusable baselines and ε-fronts, and why the others are not."""

    baselines: dict[str, Baseline] = field(default_factory=dict)
    epsilon: dict[str, pd.DataFrame] = field(default_factory=dict)
    recompute: dict[str, str] = field(default_factory=dict)

    def lines(self) -> list[str]:
        """One line per structure: reused, or recomputed and why."""
        out = []
        for sid in dict.fromkeys([*self.baselines, *self.recompute]):
            if sid in self.baselines:
                what = "scan and ε-front" if sid in self.epsilon else "scan"
                out.append(f"{sid}: {what} reused from the output folder (same problem fingerprint)"
                           + (f"; {self.recompute[sid]}" if sid in self.recompute else ""))
            else:
                out.append(f"{sid}: {self.recompute[sid]}")
        return out


def _read_baseline(folder: Path, sid: str) -> Baseline:
    grid = pd.read_parquet(folder / "grid.parquet")
    fg = pd.read_csv(folder / "front_grid.csv")
    ws = pd.read_csv(folder / "front_weighted_sum.csv")
    return Baseline(sid, grid, fg, ws, 0.0)


def load_stored(out: Path, prints: dict[str, dict[str, str]]) -> Stored:
    """The results in ``out`` whose fingerprints equal ``prints`` (:func:`fingerprints`); nothing when none are."""
    st = Stored()
    path = Path(out) / STORE_NAME
    try:
        saved = json.loads(path.read_text(encoding="utf-8"))
        entries = saved["structures"] if saved.get("format") == _FORMAT else {}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        entries = {}
    for sid, fp in prints.items():
        e = entries.get(sid) if isinstance(entries, dict) else None
        if not isinstance(e, dict) or e.get("scan") != fp["scan"]:
            st.recompute[sid] = ("scan and ε-front computed (none stored)" if not e else
                                 "scan and ε-front computed (the problem or the code changed)")
            continue
        folder = output_path(out, sid)
        try:
            st.baselines[sid] = _read_baseline(folder, sid)
        except Exception as exc:  # a missing or torn file: compute it again
            st.recompute[sid] = f"scan and ε-front computed (stored scan unreadable: {type(exc).__name__})"
            continue
        if st.baselines[sid].empty_front:  # no stable design: no ε-front to load
            continue
        if e.get("epsilon") != fp["epsilon"]:
            st.recompute[sid] = ("ε-front computed (none stored)" if "epsilon" not in e else
                                 "ε-front computed (its levels or the selection rules changed)")
            continue
        try:
            st.epsilon[sid] = pd.read_csv(folder / "front_epsilon.csv")
        except Exception as exc:
            st.recompute[sid] = f"ε-front computed (stored front unreadable: {type(exc).__name__})"
    return st
