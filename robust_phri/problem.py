"""Problem files: a design study as TOML (plant, scenarios, metric settings, structures).

``load_problem(path)`` reads and validates a file; every error is a
:class:`ProblemError` whose one-line message names the file, the field path
(e.g. ``structures.foac-0.7.m_F.upper``) and the offending value.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .impedance import ImpedanceBounds
from .loop import DelayedTransferFunction, Plant
from .metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from .structures import Parameter, Structure, StructureLoadError, get_structure_class

__all__ = ["Problem", "StructureSpec", "RobustnessSettings", "ProblemError", "load_problem", "parse_problem"]


class ProblemError(ValueError):
    """A problem file that cannot be used; the message is one line."""


@dataclass(frozen=True)
class StructureSpec:
    """A structure instance of a problem, with its parameter grid.

    Attributes
    ----------
    id : str
        Name in the problem file (``"foac-0.7"``).
    structure : Structure
        The configured structure (fixed settings applied).
    parameters : tuple of Parameter
        Search ranges and grid steps, in the structure's column order.
    type : str
        Registry name or ``"module:Class"`` the structure was made from.
    """

    id: str
    structure: Structure
    parameters: tuple[Parameter, ...]
    type: str = ""

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    def bounds(self) -> np.ndarray:
        """(n_params, 2) array of [lower, upper]."""
        return np.array([[p.lower, p.upper] for p in self.parameters], dtype=float)

    def grid_axes(self) -> list[np.ndarray]:
        """Grid values per parameter."""
        return [p.grid() for p in self.parameters]

    def grid_size(self) -> int:
        return int(np.prod([a.size for a in self.grid_axes()]))

    def label(self) -> str:
        return self.structure.label()


@dataclass(frozen=True)
class RobustnessSettings:
    """Where and how ρ is computed.

    Attributes
    ----------
    scenario : str
        Scenario whose (m_eq, b_eq) corners are used.
    k_eq : float
        Stiffness of those corners [N/m] (paper: 600).
    grid : FrequencyGrid
        Frequency grid of ρ and of the argument principle.
    worst_case : str
        ``"corners"`` (the paper's conservative ρ).
    """

    scenario: str
    k_eq: float
    grid: FrequencyGrid
    worst_case: str = "corners"


@dataclass(frozen=True)
class Problem:
    """A validated design study."""

    name: str
    title: str
    source: str
    plant: Plant
    scenarios: Mapping[str, ImpedanceBounds]
    scenario_descriptions: Mapping[str, str]
    robustness: RobustnessSettings
    stability_scenarios: tuple[str, ...]
    transparency: TransparencySettings
    selection_stiffness: float
    w_step: float
    structures: Mapping[str, StructureSpec]
    path: str = ""
    raw: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def robustness_corners(self) -> np.ndarray:
        """(m_eq, b_eq, k_eq) corners over which ρ is minimised, shape (n, 3)."""
        return self.scenarios[self.robustness.scenario].corners_at_stiffness(self.robustness.k_eq)

    def stability_corners(self, scenarios: tuple[str, ...] | None = None) -> np.ndarray:
        """All corners of the stability scenarios, shape (n, 3)."""
        names = scenarios or self.stability_scenarios
        return np.unique(np.vstack([self.scenarios[s].corners() for s in names]), axis=0)

    def structure(self, name: str) -> StructureSpec:
        """The structure ``name`` of this problem, or a registered one with default ranges.

        Raises
        ------
        ProblemError
            When ``name`` is neither in the problem nor a known structure.
        """
        if name in self.structures:
            return self.structures[name]
        try:
            cls = get_structure_class(name)
            struct = cls()
        except (StructureLoadError, TypeError, ValueError) as exc:
            raise ProblemError(
                f"{self.path or self.name}: structure {name!r} is not in the problem "
                f"(it has: {', '.join(self.structures)}) and cannot be made from the registry: {exc}"
            ) from None
        return StructureSpec(name, struct, tuple(struct.parameters), name)

    def evaluator(self, name: str, stability_scenarios: tuple[str, ...] | None = None) -> DesignEvaluator:
        """A :class:`DesignEvaluator` of structure ``name`` with this problem's settings."""
        spec = self.structure(name)
        return DesignEvaluator(
            spec.structure,
            self.plant,
            self.robustness_corners(),
            self.stability_corners(stability_scenarios),
            self.robustness.grid,
            self.transparency,
        )


# ---------------------------------------------------------------- parsing
_TOP_KEYS = {"problem", "plant", "scenarios", "robustness", "stability", "transparency", "selection", "weighted_sum", "structures", "report"}


class _Ctx:
    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, path: str, msg: str, value: Any = ...) -> None:
        got = "" if value is ... else f" (got {value!r})"
        raise ProblemError(f"{self.source}: {path}: {msg}{got}")

    def table(self, d: Any, path: str, required: set[str], optional: set[str] = frozenset()) -> dict:
        if not isinstance(d, dict):
            self.fail(path, "must be a table", d)
        unknown = set(d) - required - set(optional)
        if unknown:
            k = sorted(unknown)[0]
            self.fail(f"{path}.{k}" if path else k, f"unknown key; allowed: {', '.join(sorted(required | set(optional)))}")
        missing = required - set(d)
        if missing:
            k = sorted(missing)[0]
            self.fail(f"{path}.{k}" if path else k, "missing")
        return d

    def number(self, v: Any, path: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, integer: bool = False) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(path, "must be a number", v)
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            self.fail(path, "must be an integer", v)
        x = float(v)
        if not math.isfinite(x):
            self.fail(path, "must be finite", v)
        if lo is not None and (x < lo or (lo_open and x == lo)):
            self.fail(path, f"must be {'>' if lo_open else '>='} {lo:g}", v)
        if hi is not None and x > hi:
            self.fail(path, f"must be <= {hi:g}", v)
        return int(x) if integer else x

    def string(self, v: Any, path: str) -> str:
        if not isinstance(v, str) or not v:
            self.fail(path, "must be a non-empty string", v)
        return v

    def interval(self, v: Any, path: str, lo: float = 0.0) -> tuple[float, float]:
        if not isinstance(v, list) or len(v) != 2:
            self.fail(path, "must be [lower, upper]", v)
        a = self.number(v[0], f"{path}[0]", lo=lo)
        b = self.number(v[1], f"{path}[1]", lo=lo)
        if a > b:
            self.fail(path, "lower > upper", v)
        return a, b


def load_problem(path: str | Path) -> Problem:
    """Read and validate a problem file.

    Raises
    ------
    ProblemError
        One-line message naming the file, the field path and the value.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ProblemError(f"{path}: cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(f"{path}: not valid TOML: {exc}") from None
    return parse_problem(data, source=str(path))


def parse_problem(data: Mapping[str, Any], source: str = "<problem>") -> Problem:
    """Validate a problem given as the dict a TOML file parses to."""
    cx = _Ctx(source)
    cx.table(dict(data), "", {"problem", "plant", "scenarios", "robustness", "transparency", "structures"},
             _TOP_KEYS - {"problem", "plant", "scenarios", "robustness", "transparency", "structures"})

    meta = cx.table(data["problem"], "problem", {"name"}, {"title", "source", "description"})
    name = cx.string(meta["name"], "problem.name")

    plant_t = cx.table(data["plant"], "plant", {"G", "H"})
    plant = Plant(_transfer_function(cx, plant_t["G"], "plant.G"), _transfer_function(cx, plant_t["H"], "plant.H"))

    scen_t = data["scenarios"]
    if not isinstance(scen_t, dict) or not scen_t:
        cx.fail("scenarios", "must be a table with at least one scenario", scen_t)
    scenarios: dict[str, ImpedanceBounds] = {}
    descriptions: dict[str, str] = {}
    for sname, st in scen_t.items():
        p = f"scenarios.{sname}"
        cx.table(st, p, {"m_eq", "b_eq", "k_eq"}, {"description"})
        scenarios[sname] = ImpedanceBounds(
            cx.interval(st["m_eq"], f"{p}.m_eq"), cx.interval(st["b_eq"], f"{p}.b_eq"), cx.interval(st["k_eq"], f"{p}.k_eq")
        )
        descriptions[sname] = str(st.get("description", ""))

    rob_t = cx.table(data["robustness"], "robustness", {"scenario", "k_eq"},
                     {"f_min_hz", "f_max_hz", "points_per_decade", "worst_case"})
    rs = cx.string(rob_t["scenario"], "robustness.scenario")
    if rs not in scenarios:
        cx.fail("robustness.scenario", f"unknown scenario; defined: {', '.join(scenarios)}", rs)
    rk = cx.number(rob_t["k_eq"], "robustness.k_eq", lo=0.0)
    grid = _grid(cx, rob_t, "robustness", 0.01, 1000.0, 100)
    worst = rob_t.get("worst_case", "corners")
    if worst != "corners":
        cx.fail("robustness.worst_case", "must be 'corners'", worst)
    robustness = RobustnessSettings(rs, rk, grid, worst)

    stab_t = cx.table(data.get("stability", {"scenarios": [rs]}), "stability", {"scenarios"})
    stab = stab_t["scenarios"]
    if not isinstance(stab, list) or not stab:
        cx.fail("stability.scenarios", "must be a non-empty list of scenario names", stab)
    for i, s in enumerate(stab):
        if s not in scenarios:
            cx.fail(f"stability.scenarios[{i}]", f"unknown scenario; defined: {', '.join(scenarios)}", s)

    tr_t = cx.table(data["transparency"], "transparency", set(),
                    {"f_min_hz", "f_max_hz", "n_points", "log_base", "z_ref", "weight_order", "weight_cutoff_hz"})
    tf_lo = cx.number(tr_t.get("f_min_hz", 0.01), "transparency.f_min_hz", lo=0.0, lo_open=True)
    tf_hi = cx.number(tr_t.get("f_max_hz", 30.0), "transparency.f_max_hz", lo=0.0, lo_open=True)
    if tf_lo >= tf_hi:
        cx.fail("transparency.f_max_hz", f"must be > f_min_hz = {tf_lo:g}", tf_hi)
    base = tr_t.get("log_base", "e")
    if base == "e":
        base_v = math.e
    else:
        base_v = cx.number(base, "transparency.log_base", lo=0.0, lo_open=True)
        if base_v == 1.0:
            cx.fail("transparency.log_base", "must not be 1", base)
    transparency = TransparencySettings(
        f_min_hz=tf_lo,
        f_max_hz=tf_hi,
        n_points=cx.number(tr_t.get("n_points", 21), "transparency.n_points", lo=2, integer=True),
        log_base=base_v,
        z_ref=cx.number(tr_t.get("z_ref", 1.0), "transparency.z_ref", lo=0.0, lo_open=True),
        weight_order=cx.number(tr_t.get("weight_order", 5), "transparency.weight_order", lo=1, integer=True),
        weight_cutoff_hz=cx.number(tr_t.get("weight_cutoff_hz", 5.0), "transparency.weight_cutoff_hz", lo=0.0, lo_open=True),
    )

    sel_t = cx.table(data.get("selection", {}), "selection", set(), {"stiffness"})
    stiffness = cx.number(sel_t.get("stiffness", 610.0), "selection.stiffness", lo=0.0, lo_open=True)
    ws_t = cx.table(data.get("weighted_sum", {}), "weighted_sum", set(), {"w_step"})
    w_step = cx.number(ws_t.get("w_step", 0.001), "weighted_sum.w_step", lo=0.0, lo_open=True, hi=1.0)

    # [report]: settings of the comparison report; checked in depth by robust_phri.report
    cx.table(data.get("report", {}), "report", set(), {"published", "cutoff_stiffness", "boundary_scenarios", "epsilon_levels", "selection"})

    st_t = data["structures"]
    if not isinstance(st_t, dict) or not st_t:
        cx.fail("structures", "must be a table with at least one structure", st_t)
    structures = {sid: _structure(cx, sid, st) for sid, st in st_t.items()}

    return Problem(
        name=name,
        title=str(meta.get("title", name)),
        source=str(meta.get("source", "")),
        plant=plant,
        scenarios=scenarios,
        scenario_descriptions=descriptions,
        robustness=robustness,
        stability_scenarios=tuple(stab),
        transparency=transparency,
        selection_stiffness=stiffness,
        w_step=w_step,
        structures=structures,
        path=source,
        raw=dict(data),
    )


def _grid(cx: _Ctx, t: dict, path: str, lo: float, hi: float, ppd: int) -> FrequencyGrid:
    f_lo = cx.number(t.get("f_min_hz", lo), f"{path}.f_min_hz", lo=0.0, lo_open=True)
    f_hi = cx.number(t.get("f_max_hz", hi), f"{path}.f_max_hz", lo=0.0, lo_open=True)
    if f_lo >= f_hi:
        cx.fail(f"{path}.f_max_hz", f"must be > f_min_hz = {f_lo:g}", f_hi)
    n = cx.number(t.get("points_per_decade", ppd), f"{path}.points_per_decade", lo=4, hi=100000, integer=True)
    return FrequencyGrid(f_lo, f_hi, n)


def _coefficients(cx: _Ctx, v: Any, path: str) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        cx.fail(path, "must be a non-empty list of numbers", v)
    out = tuple(cx.number(x, f"{path}[{i}]") for i, x in enumerate(v))
    if all(x == 0 for x in out):
        cx.fail(path, "must not be all zero", v)
    return out


def _transfer_function(cx: _Ctx, t: Any, path: str) -> DelayedTransferFunction:
    cx.table(t, path, {"num", "den"}, {"delay"})
    num = _coefficients(cx, t["num"], f"{path}.num")
    den = _coefficients(cx, t["den"], f"{path}.den")
    delay = cx.number(t.get("delay", 0.0), f"{path}.delay", lo=0.0)
    tf = DelayedTransferFunction(num, den, delay)
    if tf.relative_degree < 0:
        cx.fail(f"{path}.num", f"improper transfer function (numerator degree > denominator degree {len(den) - 1})", list(num))
    return tf


def _structure(cx: _Ctx, sid: str, t: Any) -> StructureSpec:
    path = f"structures.{sid}"
    if not isinstance(t, dict):
        cx.fail(path, "must be a table", t)
    stype = cx.string(t.get("type", sid), f"{path}.type")
    try:
        cls = get_structure_class(stype)
    except StructureLoadError as exc:
        cx.fail(f"{path}.type", str(exc))
    defaults = {p.name: p for p in cls.parameters}
    settings = {k: v for k, v in t.items() if k != "type" and k not in defaults}
    for k, v in settings.items():
        cx.number(v, f"{path}.{k}")
    try:
        struct = cls(**settings)
    except (TypeError, ValueError) as exc:
        key = next(iter(settings), "type")
        cx.fail(f"{path}.{key}", str(exc).split("\n")[0], settings.get(key, stype))
    params = []
    for pname, default in defaults.items():
        pp = f"{path}.{pname}"
        if pname not in t:
            params.append(default)
            continue
        pt = cx.table(t[pname], pp, set(), {"lower", "upper", "step", "spacing"})
        lower = cx.number(pt.get("lower", default.lower), f"{pp}.lower")
        upper = cx.number(pt.get("upper", default.upper), f"{pp}.upper")
        spacing = pt.get("spacing", default.spacing)
        if spacing not in ("linear", "log"):
            cx.fail(f"{pp}.spacing", "must be 'linear' or 'log'", spacing)
        step = cx.number(pt.get("step", default.step), f"{pp}.step", lo=0.0, lo_open=True)
        if lower > upper:
            cx.fail(f"{pp}.upper", f"must be >= lower = {lower:g}", upper)
        if spacing == "log":
            if lower <= 0:
                cx.fail(f"{pp}.lower", "must be > 0 for log spacing", lower)
            if step <= 1.0:
                cx.fail(f"{pp}.step", "must be a ratio > 1 for log spacing", step)
            if upper > lower and step > upper / lower:
                cx.fail(f"{pp}.step", f"is larger than the range ratio {upper / lower:g}", step)
        elif upper > lower and step > upper - lower:
            cx.fail(f"{pp}.step", f"is larger than the range {upper - lower:g}", step)
        params.append(Parameter(pname, default.unit, lower, upper, step, spacing))
    return StructureSpec(sid, struct, tuple(params), stype)
