"""The report's own studies kept in the output folder: stability boundaries, optimal order, box comparison.

They are the slow parts of a report after the scans and ε-fronts (the
optimal order half a minute on the paper's problem).  Each is written, once
computed, as ``studies/<name>.json``: its fingerprint (every input that
changes its numbers, and the code that computed them) and its result, with
full-precision floats, so that a reused result gives the same report.  A
later report of the same folder (``compare`` without ``--recompute``) loads
it when the fingerprint matches and computes it otherwise; a part that
failed is not written, so it is computed again.

The fingerprints:

``optimal_order``
    The scan fingerprint of the base structure (plant, scenarios, metric
    settings, its ranges), the ``[report.optimal_order]`` settings, the
    levels and grid sizes the section uses (:func:`~.order.order_plan`).
``box_vs_corners``
    The scan fingerprint of every structure and the parameters of every
    front design it re-evaluates.
``boundaries``
    The scan fingerprint of every structure and the boundary scenarios with
    their upper k_eq; stored only when every structure has its boundaries.
``plant_set_fronts``
    (a plant set) The scan fingerprint of every structure and the levels of
    each model's own ε-front (:func:`~.plant_set.single_model_levels`).
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ...methods.problem import Problem
from ...methods.scan.fingerprint import hexdigest
from ...methods.studies.order import GridOrder, OrderStudy, OrderSweep
from ..files import write_text
from ..study import output_path
from . import box, plant_set
from .stored import computing_code_digest, scan_fingerprint

__all__ = ["PartStore", "order_fingerprint", "box_fingerprint", "boundaries_fingerprint", "plant_set_fingerprint",
           "PARTS_FOLDER"]

#: Folder of the stored studies, in the output folder.
PARTS_FOLDER = "studies"
_FORMAT = 1


def order_fingerprint(problem: Problem, order, plan) -> str:
    """Fingerprint of the optimal-order study of ``order`` (OrderSettings) run with ``plan`` (:class:`~.order.OrderPlan`)."""
    settings = (order.base, order.alphas, order.grid_alphas, order.compared_alphas)
    return hexdigest(("optimal_order", scan_fingerprint(problem, order.base, computing_code_digest()), settings,
                      np.asarray(plan.levels, dtype=float), float(plan.at), int(plan.n_m), int(plan.n_b)))


def box_fingerprint(problem: Problem, fronts_by_kind) -> str:
    """Fingerprint of :func:`~.box.box_comparison` of ``fronts_by_kind`` (kind → structure → front)."""
    code = computing_code_digest()
    scans = {sid: scan_fingerprint(problem, sid, code) for sid in problem.structures}
    designs = {kind: {sid: fr[list(problem.structure(sid).param_names)].to_numpy(dtype=float)
                      for sid, fr in fronts.items()} for kind, fronts in fronts_by_kind.items()}
    # the comparison's own code is in this floor, outside the computing code's digest
    own = hashlib.sha256(Path(box.__file__).read_bytes()).hexdigest()
    return hexdigest(("box_vs_corners", scans, designs, own))


def boundaries_fingerprint(problem: Problem, settings) -> str:
    """Fingerprint of the stability boundaries of every structure at ``settings.boundary_scenarios`` (ReportSettings)."""
    code = computing_code_digest()
    scans = {sid: scan_fingerprint(problem, sid, code) for sid in problem.structures}
    at = [(sc, float(problem.scenarios[sc].k_eq[1])) for sc in settings.boundary_scenarios]
    return hexdigest(("boundaries", scans, at))


def plant_set_fingerprint(problem: Problem, levels: dict) -> str:
    """Fingerprint of the single-model ε-fronts of a plant set at ``levels`` (structure → levels)."""
    code = computing_code_digest()
    scans = {sid: scan_fingerprint(problem, sid, code) for sid in problem.structures}
    # the table is made in this floor (plant_set.py), outside the computing code's digest
    own = hashlib.sha256(Path(plant_set.__file__).read_bytes()).hexdigest()
    return hexdigest(("plant_set_fronts", scans, {sid: np.asarray(v, dtype=float) for sid, v in levels.items()}, own))


def _number(x):
    """A float for JSON (NaN and ±inf as strings: JSON has no such numbers)."""
    x = float(x)
    return x if math.isfinite(x) else repr(x)


def _frame_to_json(df: pd.DataFrame) -> dict:
    cols = {}
    for c in df.columns:
        s = df[c]
        if pd.api.types.is_bool_dtype(s):
            cols[str(c)] = {"dtype": "bool", "values": [bool(v) for v in s]}
        elif pd.api.types.is_integer_dtype(s):
            cols[str(c)] = {"dtype": "int", "values": [int(v) for v in s]}
        elif pd.api.types.is_float_dtype(s):
            cols[str(c)] = {"dtype": "float", "values": [_number(v) for v in s]}
        else:  # text (status, start, on_bound): None where missing
            cols[str(c)] = {"dtype": "object", "values": [None if v is None or v is pd.NA or (isinstance(v, float)
                                                                                             and math.isnan(v)) else str(v)
                                                          for v in s]}
    return {"columns": list(cols), "data": cols}


def _frame_from_json(d: dict) -> pd.DataFrame:
    out = {}
    for c in d["columns"]:
        col = d["data"][c]
        if col["dtype"] == "float":
            out[c] = np.array([float(v) for v in col["values"]], dtype=float)
        elif col["dtype"] == "object":
            out[c] = pd.Series([np.nan if v is None else v for v in col["values"]], dtype=object)
        else:
            out[c] = np.array(col["values"], dtype=bool if col["dtype"] == "bool" else np.int64)
    return pd.DataFrame(out, columns=d["columns"])


def _array(a) -> dict:
    a = np.asarray(a, dtype=float)
    return {"shape": list(a.shape), "values": [_number(v) for v in a.ravel()]}


def _from_array(d: dict) -> np.ndarray:
    return np.array([float(v) for v in d["values"]], dtype=float).reshape(d["shape"])


def _order_to_json(st: OrderStudy) -> dict:
    sw, gr = st.sweep, st.grid
    return {
        "sweep": {"table": _frame_to_json(sw.table), "alphas": _array(sw.alphas), "cost": _array(sw.cost),
                  "params": _array(sw.params), "reference_alpha": float(sw.reference_alpha)},
        "free": _frame_to_json(st.free),
        "grid": {"table": _frame_to_json(gr.table), "alphas": _array(gr.alphas), "cost": _array(gr.cost),
                 "steps": [float(x) for x in gr.steps], "n": [int(x) for x in gr.n]},
        "fronts": _frame_to_json(st.fronts),
        "summary": {k: {"float": _number(v)} if isinstance(v, float) else v for k, v in st.summary.items()},
    }


def _order_from_json(d: dict) -> OrderStudy:
    sw, gr = d["sweep"], d["grid"]
    sweep = OrderSweep(_frame_from_json(sw["table"]), _from_array(sw["alphas"]), _from_array(sw["cost"]),
                       _from_array(sw["params"]), float(sw["reference_alpha"]))
    grid = GridOrder(_frame_from_json(gr["table"]), _from_array(gr["alphas"]), _from_array(gr["cost"]),
                     tuple(gr["steps"]), tuple(gr["n"]))
    summary = {k: float(v["float"]) if isinstance(v, dict) else v for k, v in d["summary"].items()}
    return OrderStudy(sweep, _frame_from_json(d["free"]), grid, _frame_from_json(d["fronts"]), summary)


def _boundaries_to_json(boundaries: dict) -> dict:
    return {"keys": [list(k) for k in boundaries], "frames": [_frame_to_json(f) for f in boundaries.values()]}


def _boundaries_from_json(d: dict) -> dict:
    return {(k[0], k[1]): _frame_from_json(f) for k, f in zip(d["keys"], d["frames"], strict=True)}


#: name → (encode, decode) of each stored study.
_CODECS = {
    "boundaries": (_boundaries_to_json, _boundaries_from_json),
    "optimal_order": (_order_to_json, _order_from_json),
    "box_vs_corners": (_frame_to_json, _frame_from_json),
    "plant_set_fronts": (_frame_to_json, _frame_from_json),
}


class PartStore:
    """The stored studies of one output folder: :meth:`load` what matches, :meth:`save` what was computed.

    Parameters
    ----------
    out : path
        The output folder.
    reuse : bool
        Load matching studies; False (``--recompute``, ``run``): every study
        is computed, and still saved.
    """

    def __init__(self, out: str | Path, reuse: bool) -> None:
        self.out, self.reuse = Path(out), reuse
        self.lines: list[str] = []  # what was reused, or computed and why, one line per study
        self.reused = 0

    def _path(self, name: str) -> Path:
        return output_path(self.out, PARTS_FOLDER, f"{name}.json")

    def load(self, name: str, fingerprint: str, title: str):
        """The stored result of ``name`` if its fingerprint is ``fingerprint``, else None (the reason noted)."""
        if not self.reuse:
            return None
        try:
            saved = json.loads(self._path(name).read_text(encoding="utf-8"))
        except FileNotFoundError:
            self.lines.append(f"{title}: computed (none stored)")
            return None
        except (OSError, ValueError) as exc:
            self.lines.append(f"{title}: computed (stored result unreadable: {type(exc).__name__})")
            return None
        if not isinstance(saved, dict) or saved.get("format") != _FORMAT or saved.get("fingerprint") != fingerprint:
            self.lines.append(f"{title}: computed (the problem, its settings or the code changed)")
            return None
        try:
            value = _CODECS[name][1](saved["result"])
        except Exception as exc:  # a torn or hand-edited file: compute it again
            self.lines.append(f"{title}: computed (stored result unreadable: {type(exc).__name__})")
            return None
        self.lines.append(f"{title}: reused from the output folder (same fingerprint)")
        self.reused += 1
        return value

    def save(self, name: str, fingerprint: str, value) -> Path:
        """Write ``value`` (the result of study ``name``) with its fingerprint."""
        doc = {"format": _FORMAT, "fingerprint": fingerprint, "result": _CODECS[name][0](value)}
        return write_text(json.dumps(doc, allow_nan=False, sort_keys=True) + "\n", self._path(name))
