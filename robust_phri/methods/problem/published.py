"""The published-values file (``report.published``): read and checked against its schema.

The report compares its results with these values; the problem reader
checks the file when it parses the problem, before any computation.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, Mapping, NoReturn

from ...model.frd import read_regular_file
from ..metrics import names
from .fields import join_path, key_text, toml_error
from .limits import MAX_LIST, MAX_MAGNITUDE, MAX_PUBLISHED_BYTES
from .value import ProblemError, StructureSpec

__all__ = ["read_published"]


def read_published(path: Path, source: str, structures: Mapping[str, StructureSpec],
                   scenarios: Mapping[str, Any]) -> dict:
    """The published-values file (``report.published``), read and checked against its schema.

    A regular file of at most :data:`MAX_PUBLISHED_BYTES` (refused
    without reading it otherwise), TOML, with the tables and types that
    :func:`robust_phri.applications.report.reproduction_table` reads.

    Raises
    ------
    ProblemError
        One line naming the problem, the file, the key path and the value's
        type (never the file's content).
    """
    path = Path(path)
    prefix = f"{source}: report.published: {path.name}"
    try:
        text = read_regular_file(path, MAX_PUBLISHED_BYTES).decode("utf-8")
    except UnicodeDecodeError:
        raise ProblemError(f"{prefix}: cannot be read as TOML (not UTF-8 text)") from None
    except ValueError as exc:  # not a regular file, too large, unreadable: the reader's one line, after the field
        raise ProblemError(" ".join(f"{source}: report.published: {exc}".split())) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{prefix}: cannot be read as TOML ({toml_error(exc)})") from None
    except RecursionError:
        raise ProblemError(f"{prefix}: cannot be read as TOML (nested too deeply)") from None
    try:
        _Published(prefix, structures, scenarios).check(data)
    except RecursionError:  # pragma: no cover - tomllib refuses deeper nesting first
        raise ProblemError(f"{prefix}: nested too deeply") from None
    return data


class _Published:
    """Checks of the published-values file; messages name the key path and the value's type, never the value."""

    def __init__(self, prefix: str, structures: Mapping[str, StructureSpec], scenarios: Mapping[str, Any]) -> None:
        self.prefix, self.structures, self.scenarios = prefix, structures, scenarios

    def fail(self, path: str, msg: str, value: Any = ...) -> NoReturn:
        got = "" if value is ... else f" (got a value of type {type(value).__name__})"
        raise ProblemError(" ".join(f"{self.prefix}: {path or '<top level>'}: {msg}{got}".split()))

    @staticmethod
    def join(path: str, k: Any) -> str:
        k = key_text(k)
        return join_path(path, k if len(k) <= 40 else k[:37] + "...")  # a key is file content: named, but short

    def table(self, v: Any, path: str, required: set[str] = frozenset(), optional: set[str] = frozenset(),
              any_keys: bool = False) -> dict:
        if not isinstance(v, Mapping):
            self.fail(path, "must be a table", v)
        if not any_keys:
            allowed = set(required) | set(optional)
            unknown = sorted((k for k in v if k not in allowed), key=str)
            if unknown:
                self.fail(self.join(path, unknown[0]), f"unknown key; allowed: {', '.join(sorted(allowed))}")
        missing = sorted(set(required) - set(v))
        if missing:
            self.fail(self.join(path, missing[0]), "missing")
        if len(v) > MAX_LIST:
            self.fail(path, f"has {len(v)} entries (at most {MAX_LIST})")
        return dict(v)

    def items(self, v: Any, path: str) -> list:
        if not isinstance(v, list):
            self.fail(path, "must be a list (an array of tables [[...]])", v)
        if len(v) > MAX_LIST:
            self.fail(path, f"has {len(v)} entries (at most {MAX_LIST})")
        return v

    def number(self, v: Any, path: str, lo: float | None = None) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(path, "must be a number", v)
        if not math.isfinite(v) or abs(v) > MAX_MAGNITUDE:
            self.fail(path, f"must be a finite number of magnitude <= {MAX_MAGNITUDE:g}", v)
        if lo is not None and v < lo:
            self.fail(path, f"must be >= {lo:g}", v)
        return float(v)

    def string(self, v: Any, path: str) -> str:
        if not isinstance(v, str) or not v:
            self.fail(path, "must be a non-empty string", v)
        return v

    def numbers(self, t: Any, path: str, lo: float | None = None) -> None:
        for k, v in self.table(t, path, any_keys=True).items():
            self.number(v, self.join(path, k), lo)

    def design(self, t: Mapping, path: str) -> None:
        """``structure`` and ``params`` of a published design: the structure's parameters, when the problem has it."""
        sid = self.string(t["structure"], f"{path}.structure")
        self.numbers(t["params"], f"{path}.params")
        if sid in self.structures:  # a structure the problem lacks is skipped by the report
            names = self.structures[sid].param_names
            if set(t["params"]) != set(names):
                self.fail(f"{path}.params", f"must give exactly the parameters of structure {sid!r} ({', '.join(names)})")

    def check(self, data: Mapping) -> None:
        top = {"source", "point", "point_tolerance", "cutoff", "cutoff_tolerance", "boundary", "boundary_tolerance",
               "selection", "selection_tolerance", "front_at_cost", "dominance", "contact_stability", "on_front"}
        data = self.table(data, "", optional=top)
        if "source" in data:
            for k, v in self.table(data["source"], "source", any_keys=True).items():
                if not isinstance(v, str):
                    self.fail(self.join("source", k), "must be a string", v)
        for i, t in enumerate(self.items(data.get("point", []), "point")):
            p = f"point[{i}]"
            t = self.table(t, p, {"structure", "params", names.VECTOR_MARGIN, names.TRANSPARENCY_COST})
            self.design(t, p)
            for k in (names.VECTOR_MARGIN, names.TRANSPARENCY_COST):
                self.number(t[k], f"{p}.{k}")
        for i, t in enumerate(self.items(data.get("cutoff", []), "cutoff")):
            p = f"cutoff[{i}]"
            t = self.table(t, p, {"structure", "params", "bound_hz", "expected_hz"}, {"known_gap"})
            self.design(t, p)
            for k in ("bound_hz", "expected_hz"):
                self.number(t[k], f"{p}.{k}", lo=0.0)
            if not isinstance(t.get("known_gap", False), bool):
                self.fail(f"{p}.known_gap", "must be true or false", t["known_gap"])
        for i, t in enumerate(self.items(data.get("boundary", []), "boundary")):
            p = f"boundary[{i}]"
            t = self.table(t, p, {"structure", "k_eq", names.VECTOR_MARGIN})
            self.string(t["structure"], f"{p}.structure")
            self.number(t["k_eq"], f"{p}.k_eq", lo=0.0)
            self.number(t[names.VECTOR_MARGIN], f"{p}.{names.VECTOR_MARGIN}")
        for name, keys in (("point_tolerance", {names.VECTOR_MARGIN, names.TRANSPARENCY_COST}), ("cutoff_tolerance", {"hz"}),
                           ("boundary_tolerance", {names.VECTOR_MARGIN}), ("on_front", {"tolerance"})):
            if name in data:
                t = self.table(data[name], name, {"tolerance"} if name == "on_front" else set(), keys)
                for k, v in t.items():
                    self.number(v, f"{name}.{k}", lo=0.0)
        for name, lo in (("selection", None), ("selection_tolerance", 0.0)):
            for rule, t in self.table(data.get(name, {}), name, any_keys=True).items():
                p = self.join(name, rule)
                if name == "selection":
                    for sid, d in self.table(t, p, any_keys=True).items():
                        self.numbers(d, self.join(p, sid))
                else:
                    self.numbers(t, p, lo)
        if "front_at_cost" in data:
            t = self.table(data["front_at_cost"], "front_at_cost", {"structure", "cost", names.VECTOR_MARGIN, "tolerance"},
                           {"known_gap"})
            self.string(t["structure"], "front_at_cost.structure")
            for k in ("cost", names.VECTOR_MARGIN, "tolerance"):
                self.number(t[k], f"front_at_cost.{k}", lo=0.0 if k == "tolerance" else None)
            if not isinstance(t.get("known_gap", False), bool):
                self.fail("front_at_cost.known_gap", "must be true or false", t["known_gap"])
        if "dominance" in data:
            t = self.table(data["dominance"], "dominance", {"rho", "order"})
            rho = self.items(t["rho"], "dominance.rho")
            if not rho:
                self.fail("dominance.rho", "must not be empty")
            for i, v in enumerate(rho):
                self.number(v, f"dominance.rho[{i}]")
            for i, pair in enumerate(self.items(t["order"], "dominance.order")):
                if not (isinstance(pair, list) and len(pair) == 2 and all(isinstance(x, str) and x for x in pair)):
                    self.fail(f"dominance.order[{i}]", "must be a pair of structure names [better, worse]", pair)
        for i, t in enumerate(self.items(data.get("contact_stability", []), "contact_stability")):
            p = f"contact_stability[{i}]"
            t = self.table(t, p, {"structures", "rho_min", "scenario"})
            sids = self.items(t["structures"], f"{p}.structures")
            for j, sid in enumerate(sids):
                self.string(sid, f"{p}.structures[{j}]")
            self.number(t["rho_min"], f"{p}.rho_min")
            sc = self.string(t["scenario"], f"{p}.scenario")
            if sc not in self.scenarios and any(sid in self.structures for sid in sids):
                self.fail(f"{p}.scenario", f"must be a scenario of the problem ({', '.join(map(str, self.scenarios))})")

