"""Problem files: TOML → :class:`~robust_phri.methods.problem.value.Problem`.

``load_problem(path)`` reads and validates a file; every error is a
:class:`ProblemError` whose one-line message names the file, the field path
(e.g. ``structures.foac-0.7.m_F.upper``) and the offending value.

A problem file is data.  Untrusted (the default), it can name only
structures registered as ``robust_phri.model.structures`` entry points (no
``module:Class``, which would import code) and read data files (``plant.frd``,
``report.published``) only inside its own folder.  ``trusted=True`` (CLI
``--trusted``) lifts both.  Ids that become file names (``problem.name``,
structure ids, scenario names, ``report.selection`` rule names) must be safe
names (:data:`SAFE_NAME`).
"""

from __future__ import annotations

import inspect
import itertools
import math
import os
import tomllib
from pathlib import Path
from typing import Any, Mapping, NoReturn

import numpy as np

from ...model.frd import read_regular_file
from ...model.impedance import ImpedanceBounds
from ...model.loop import Plant
from ...model.structures import Parameter, Structure, StructureLoadError, get_structure_class
from ..metrics import WORST_CASES, FrequencyGrid, TransparencySettings
from .fields import SAFE_NAME, TRUSTED_HINT, join_path, short_repr, toml_error
from .limits import (FREQ_LIMITS_HZ, MAX_COST_POINTS, MAX_FREQ_POINTS, MAX_GRID_POINTS,
                     MAX_MAGNITUDE, MAX_PROBLEM_BYTES, MAX_SIM_STEPS, MIN_MAGNITUDE, MIN_W_STEP, default_memory_gib,
                     memory_estimates, memory_message)
from .plants import check_plant_models, parse_plant_models
from .published import read_published
from .implementation import parse_implementation
from .simulation import SimulationDesign, SimulationSettings
from .value import COST_OVER, Problem, ProblemError, RobustnessSettings, StructureSpec, structure_settings

__all__ = ["load_problem", "parse_problem", "probe_points"]

_TOP_KEYS = {"problem", "plant", "scenarios", "robustness", "stability", "transparency", "selection", "weighted_sum", "structures", "report", "simulation", "limits", "implementation", "plants", "plant_set"}


class _Ctx:
    """The state of one parse: source, trust, data folder, the settings rows and data files met; typed readers."""

    def __init__(self, source: str, trusted: bool = False, base_dir: Path | None = None, located: bool = True) -> None:
        self.source = source
        #: False for a dict parsed without a folder: optional data files are then only checked for containment
        self.located = located
        self.trusted = trusted
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.settings: list[tuple[str, Any, bool]] = []
        self.data_files: dict[str, Path] = {}

    def record(self, path: str, value: Any, defaulted: bool) -> Any:
        """Note a setting that changes a number (Problem.settings); returns ``value``."""
        self.settings.append((path, value, bool(defaulted)))
        return value

    def opt(self, t: Mapping, key: str, default: Any, path: str, convert) -> Any:
        """``convert(t[key] or default, path)``, recorded with whether it was defaulted."""
        return self.record(path, convert(t.get(key, default), path), key not in t)

    def safe_name(self, v: Any, path: str) -> str:
        if not isinstance(v, str) or not SAFE_NAME.fullmatch(v):
            self.fail(path, "must be a safe name (letters, digits, '_', '-', '.'; not starting with '-' or '.'; "
                      "at most 100 characters): it becomes part of file names", v)
        return v

    def data_file(self, v: Any, path: str, required: bool = True) -> Path | None:
        """A data file named by the problem: relative to its folder, inside it unless trusted; a regular file.

        ``required=False`` (report.published): a problem parsed without a folder
        (``parse_problem`` of a dict, no ``base_dir``) checks containment only.
        """
        name = self.string(v, path)
        if "\0" in name:
            self.fail(path, "must be a file name", name)
        p = Path(name) if Path(name).is_absolute() else self.base_dir / name
        resolved = p.resolve()
        base = self.base_dir.resolve()
        if not self.trusted and base not in resolved.parents:
            self.fail(path, f"names a file outside the problem's folder {str(base)!r}; {TRUSTED_HINT}", name)
        if not resolved.exists() and not required and not self.located:
            return None
        if not resolved.exists():
            self.fail(path, "file not found", name)
        if not resolved.is_file():
            self.fail(path, "must be a regular file", name)
        if not os.access(resolved, os.R_OK):
            self.fail(path, "file is not readable", name)
        self.data_files[path] = resolved
        return resolved

    def fail(self, path: str, msg: str, value: Any = ...) -> NoReturn:
        got = "" if value is ... else f" (got {short_repr(value)})"
        line = f"{self.source}: {path}: {msg}{got}"
        raise ProblemError(" ".join(line.split()))  # one line, whatever the parts hold

    def table(self, d: Any, path: str, required: set[str], optional: set[str] = frozenset()) -> dict:
        if not isinstance(d, Mapping):
            self.fail(path or "<top level>", "must be a table", d)
        allowed = set(required) | set(optional)
        unknown = [k for k in d if k not in allowed]
        if unknown:
            k = sorted(unknown, key=str)[0]
            self.fail(join_path(path, k), f"unknown key; allowed: {', '.join(sorted(allowed)) or 'none'}")
        missing = set(required) - set(d)
        if missing:
            self.fail(join_path(path, sorted(missing)[0]), "missing")
        return dict(d)

    def number(self, v: Any, path: str, *, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, integer: bool = False, max_abs: float | None = MAX_MAGNITUDE,
               min_abs: float | None = MIN_MAGNITUDE) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            self.fail(path, "must be a number", v)
        try:
            x = float(v)
        except OverflowError:
            self.fail(path, "must be finite", v)
        if not math.isfinite(x):
            self.fail(path, "must be finite", v)
        if integer and not x.is_integer():
            self.fail(path, "must be an integer", v)
        if lo is not None and (x < lo or (lo_open and x == lo)):
            self.fail(path, f"must be {'>' if lo_open else '>='} {lo:g}", v)
        if hi is not None and x > hi:
            self.fail(path, f"must be <= {hi:g}", v)
        if max_abs is not None and abs(x) > max_abs:
            self.fail(path, f"magnitude must be <= {max_abs:g}", v)
        if min_abs is not None and x != 0 and abs(x) < min_abs:
            self.fail(path, f"magnitude must be 0 or >= {min_abs:g}", v)
        return int(x) if integer else x

    def frequency(self, v: Any, path: str) -> float:
        lo, hi = FREQ_LIMITS_HZ
        x = self.number(v, path, lo=0.0, lo_open=True, max_abs=None, min_abs=None)
        if not lo <= x <= hi:
            self.fail(path, f"must be within [{lo:g}, {hi:g}] Hz", v)
        return x

    def string(self, v: Any, path: str) -> str:
        if not isinstance(v, str) or not v:
            self.fail(path, "must be a non-empty string", v)
        return v

    def text(self, v: Any, path: str) -> str:
        if not isinstance(v, str):
            self.fail(path, "must be a string", v)
        return v

    def interval(self, v: Any, path: str, lo: float = 0.0) -> tuple[float, float]:
        if not isinstance(v, list) or len(v) != 2:
            self.fail(path, "must be [lower, upper]", v)
        a = self.number(v[0], f"{path}[0]", lo=lo)
        b = self.number(v[1], f"{path}[1]", lo=lo)
        if a > b:
            self.fail(path, "lower > upper", v)
        return a, b



def load_problem(path: str | Path, *, trusted: bool = False) -> Problem:
    """Read and validate a problem file.

    Parameters
    ----------
    path : path
    trusted : bool
        Allow ``module:Class`` structures (imports code) and data files
        outside the problem file's folder.

    Raises
    ------
    ProblemError
        One-line message naming the file, the field path and the value.
    """
    if not str(path):  # Path("") is ".", the current folder: name what was given
        raise ProblemError("problem file: empty path (got '')")
    path = Path(path)
    try:
        text = read_regular_file(path, MAX_PROBLEM_BYTES).decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProblemError(f"{path}: cannot be read: {getattr(exc, 'strerror', None) or exc}") from None
    except ValueError as exc:
        raise ProblemError(" ".join(str(exc).split())) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ProblemError(" ".join(f"{path}: not valid TOML ({toml_error(exc)})".split())) from None
    except RecursionError:
        raise ProblemError(f"{path}: not valid TOML: nested too deeply") from None
    return parse_problem(data, source=str(path), trusted=trusted, base_dir=path.parent)


def parse_problem(data: Mapping[str, Any], source: str = "<problem>", *, trusted: bool = False,
                  base_dir: str | Path | None = None) -> Problem:
    """Validate a problem given as the dict a TOML file parses to.

    ``trusted`` allows ``module:Class`` structures and data files outside
    ``base_dir`` (default: the folder of ``source``; the current directory
    for a bare name), where relative data-file paths resolve.

    Besides types, keys and ranges, the checks make every later computation
    well defined: magnitudes at most :data:`MAX_MAGNITUDE`, frequencies within
    :data:`FREQ_LIMITS_HZ`, grids no larger than :data:`MAX_GRID_POINTS`,
    :data:`MAX_FREQ_POINTS` and :data:`MAX_COST_POINTS`, a proper plant with
    no pole on the imaginary axis (the Nyquist contour is indented only at
    s = 0, for Z_eq and s^α) and no right-half-plane pole inside that
    indentation, a plant response that is finite and nonzero on the grids, and
    a controller impedance that is finite and nonzero over the parameter box.

    Raises
    ------
    ProblemError
        One-line message naming the source, the field path and the value.
    """
    located = base_dir is not None or Path(source).is_file()
    if base_dir is None:  # as before: data files relative to the source's folder (a worker re-parsing sees the same)
        base_dir = Path(source).parent
    cx = _Ctx(source, trusted, base_dir, located)
    try:
        return _parse(cx, data)
    except RecursionError:
        raise ProblemError(f"{source}: nested too deeply") from None


def _parse(cx: _Ctx, data: Mapping[str, Any]) -> Problem:
    """The problem of a parsed TOML table, section by section (in file-reference order: the settings rows keep it)."""
    required = {"problem", "plant", "scenarios", "robustness", "transparency", "structures"}
    data = cx.table(data, "", required, _TOP_KEYS - required)
    meta, name = _meta(cx, data["problem"])
    models = parse_plant_models(cx, data)
    scenarios, descriptions = _scenarios(cx, data["scenarios"])
    robustness = _robustness(cx, data["robustness"], scenarios)
    stab = _stability(cx, data, scenarios, robustness.scenario)
    transparency = _transparency(cx, data["transparency"])
    check_plant_models(cx, models, robustness.grid, transparency)
    plant = models.models[models.nominal]
    cost_over = _cost_over(cx, data["transparency"], len(models.models))
    stiffness, default_rules = _selection(cx, data.get("selection", {}), scenarios, robustness)
    ws_t = cx.table(data.get("weighted_sum", {}), "weighted_sum", set(), {"w_step"})
    w_step = cx.opt(ws_t, "w_step", 0.001, "weighted_sum.w_step",
                    lambda v, p: cx.number(v, p, lo=MIN_W_STEP, hi=1.0))

    # [report]: settings of the comparison report; checked in depth by robust_phri.applications.report
    cx.table(data.get("report", {}), "report", set(), {"published", "paper", "cutoff_stiffness", "boundary_scenarios", "epsilon_levels", "selection", "optimal_order"})
    _report_files_and_names(cx, data.get("report", {}))

    probe_s = probe_points(robustness.grid)
    structures = _structures(cx, data["structures"], probe_s)
    if "report.published" in cx.data_files:  # its contents, before any computation (the report reads them)
        read_published(cx.data_files["report.published"], cx.source, structures, scenarios)
    simulation = (_simulation(cx, data["simulation"], scenarios, structures, plant, probe_s)
                  if "simulation" in data else None)
    implementation = (parse_implementation(data["implementation"], cx.fail) if "implementation" in data else None)
    lim_t = cx.table(data.get("limits", {}), "limits", set(), {"memory_gib"})
    budget = cx.opt(lim_t, "memory_gib", default_memory_gib(), "limits.memory_gib",
                    lambda v, p: cx.number(v, p, lo=0.0, lo_open=True, max_abs=1e6, min_abs=None))
    _check_memory(cx, budget, "limits" in data and "memory_gib" in lim_t, robustness.grid, transparency, robustness,
                  scenarios, structures, w_step, simulation)
    return Problem(
        name=name,
        title=str(meta.get("title", name)),
        source=str(meta.get("source", "")),
        plant=plant,
        plant_variants={k: v for k, v in models.models.items() if k != models.nominal},
        nominal_model=models.nominal,
        model_descriptions=models.descriptions,
        cost_over=cost_over,
        scenarios=scenarios,
        scenario_descriptions=descriptions,
        robustness=robustness,
        stability_scenarios=tuple(stab),
        transparency=transparency,
        selection_stiffness=stiffness,
        w_step=w_step,
        structures=structures,
        path=cx.source,
        raw=dict(data),
        simulation=simulation,
        implementation=implementation,
        settings=tuple(cx.settings),
        trusted=cx.trusted,
        data_files=dict(cx.data_files),
        default_rules=default_rules,
    )


def _meta(cx: _Ctx, t: Any) -> tuple[dict, str]:
    """[problem]: the table and its safe name."""
    meta = cx.table(t, "problem", {"name"}, {"title", "source", "description"})
    name = cx.safe_name(meta["name"], "problem.name")
    for k in ("title", "source", "description"):
        if k in meta:
            cx.text(meta[k], f"problem.{k}")
    return meta, name


def _scenarios(cx: _Ctx, scen_t: Any) -> tuple[dict[str, ImpedanceBounds], dict[str, str]]:
    """[scenarios]: the impedance boxes and their descriptions, by name."""
    if not isinstance(scen_t, Mapping) or not scen_t:
        cx.fail("scenarios", "must be a table with at least one scenario", scen_t)
    scenarios: dict[str, ImpedanceBounds] = {}
    descriptions: dict[str, str] = {}
    for sname, st in scen_t.items():
        p = join_path("scenarios", sname)
        cx.safe_name(sname, p)
        st = cx.table(st, p, {"m_eq", "b_eq", "k_eq"}, {"description"})
        scenarios[sname] = ImpedanceBounds(
            cx.interval(st["m_eq"], f"{p}.m_eq"), cx.interval(st["b_eq"], f"{p}.b_eq"), cx.interval(st["k_eq"], f"{p}.k_eq")
        )
        descriptions[sname] = cx.text(st.get("description", ""), f"{p}.description")
    return scenarios, descriptions


def _robustness(cx: _Ctx, t: Any, scenarios: Mapping[str, ImpedanceBounds]) -> RobustnessSettings:
    """[robustness]: scenario, stiffness, grid and worst case of ρ."""
    rob_t = cx.table(t, "robustness", {"scenario", "k_eq"},
                     {"f_min_hz", "f_max_hz", "points_per_decade", "worst_case"})
    rs = cx.string(rob_t["scenario"], "robustness.scenario")
    if rs not in scenarios:
        cx.fail("robustness.scenario", f"unknown scenario; defined: {', '.join(map(str, scenarios))}", rs)
    cx.record("robustness.scenario", rs, False)
    rk = cx.record("robustness.k_eq", cx.number(rob_t["k_eq"], "robustness.k_eq", lo=0.0), False)
    k_lo, k_hi = scenarios[rs].k_eq
    if not k_lo <= rk <= k_hi:
        cx.fail("robustness.k_eq", f"must lie within scenario {rs}'s k_eq range [{k_lo:g}, {k_hi:g}] N/m", rk)
    grid = _grid(cx, rob_t, "robustness", 0.01, 1000.0, 100)
    worst = cx.opt(rob_t, "worst_case", "corners", "robustness.worst_case", lambda v, p: v)
    if not isinstance(worst, str) or worst not in WORST_CASES:
        cx.fail("robustness.worst_case", "must be 'corners' or 'box'", worst)
    return RobustnessSettings(rs, rk, grid, worst)


def _stability(cx: _Ctx, data: Mapping, scenarios: Mapping[str, ImpedanceBounds], rs: str) -> list[str]:
    """[stability]: the scenarios that must be stable (default: the robustness scenario)."""
    stab_t = cx.table(data.get("stability", {"scenarios": [rs]}), "stability", {"scenarios"})
    stab = stab_t["scenarios"]
    if not isinstance(stab, list) or not stab:
        cx.fail("stability.scenarios", "must be a non-empty list of scenario names", stab)
    for i, s in enumerate(stab):
        if not isinstance(s, str) or s not in scenarios:
            cx.fail(f"stability.scenarios[{i}]", f"unknown scenario; defined: {', '.join(map(str, scenarios))}", s)
    cx.record("stability.scenarios", tuple(stab), "stability" not in data)
    return stab


def _transparency(cx: _Ctx, t: Any) -> TransparencySettings:
    """[transparency]: the grid, weighting and reference of C."""
    tr_t = cx.table(t, "transparency", set(),
                    {"f_min_hz", "f_max_hz", "n_points", "log_base", "z_ref", "weight_order", "weight_cutoff_hz", "over"})
    tf_lo = cx.opt(tr_t, "f_min_hz", 0.01, "transparency.f_min_hz", cx.frequency)
    tf_hi = cx.opt(tr_t, "f_max_hz", 30.0, "transparency.f_max_hz", cx.frequency)
    if tf_lo >= tf_hi:
        cx.fail("transparency.f_max_hz", f"must be > f_min_hz = {tf_lo:g} (empty frequency range)", tr_t.get("f_max_hz", 30.0))
    n_cost = cx.opt(tr_t, "n_points", 21, "transparency.n_points",
                    lambda v, p: cx.number(v, p, lo=2, hi=MAX_COST_POINTS, integer=True))
    if "z_ref" not in tr_t:
        cx.fail("transparency.z_ref", "missing: the reference impedance of C [N s/m] sets its scale and sign "
                "(C sums log(|Z_c|/|P| / z_ref)); the paper problem states 34.9")
    base = tr_t.get("log_base", "e")
    if isinstance(base, str) and base == "e":
        base_v = math.e
    else:
        if isinstance(base, str):
            cx.fail("transparency.log_base", "must be \"e\" or a number > 0, not 1", base)
        base_v = cx.number(base, "transparency.log_base", lo=0.0, lo_open=True)
        if abs(math.log(base_v)) < 1e-9:
            cx.fail("transparency.log_base", "must not be 1", base)
    cx.record("transparency.log_base", base, "log_base" not in tr_t)
    return TransparencySettings(
        f_min_hz=tf_lo,
        f_max_hz=tf_hi,
        n_points=n_cost,
        log_base=base_v,
        # required: z_ref sets the scale (and the sign) of C; the paper problem states 34.9 N s/m
        z_ref=cx.opt(tr_t, "z_ref", None, "transparency.z_ref", lambda v, p: cx.number(v, p, lo=0.0, lo_open=True)),
        weight_order=cx.opt(tr_t, "weight_order", 5, "transparency.weight_order",
                            lambda v, p: cx.number(v, p, lo=1, hi=100, integer=True)),
        weight_cutoff_hz=cx.opt(tr_t, "weight_cutoff_hz", 5.0, "transparency.weight_cutoff_hz", cx.frequency),
    )


def _cost_over(cx: _Ctx, t: Mapping, n_models: int) -> str:
    """transparency.over: C on the nominal plant model, or the worst (largest) C over the models."""
    over = cx.string(t.get("over", "nominal"), "transparency.over")
    if over not in COST_OVER:
        cx.fail("transparency.over", f"must be one of {', '.join(map(repr, COST_OVER))}", over)
    if n_models > 1 or "over" in t:  # with one model it changes no number: no settings row
        cx.record("transparency.over", over, "over" not in t)
    return over


def _selection(cx: _Ctx, t: Any, scenarios: Mapping[str, ImpedanceBounds],
               robustness: RobustnessSettings) -> tuple[float, dict[str, str]]:
    """[selection]: the cut-off stiffness (derived when omitted) and the rule of a derived default."""
    sel_t = cx.table(t, "selection", set(), {"stiffness"})
    default_rules: dict[str, str] = {}
    if "stiffness" in sel_t:
        stiffness = cx.record("selection.stiffness", cx.number(sel_t["stiffness"], "selection.stiffness",
                                                               lo=0.0, lo_open=True), False)
    else:
        stiffness, rule = _default_stiffness(cx, scenarios, robustness)
        cx.record("selection.stiffness", stiffness, True)
        default_rules["selection.stiffness"] = rule
    return stiffness, default_rules


def _structures(cx: _Ctx, st_t: Any, probe_s: np.ndarray) -> dict[str, StructureSpec]:
    """[structures]: every structure instance with its parameter grid, by id."""
    if not isinstance(st_t, Mapping) or not st_t:
        cx.fail("structures", "must be a table with at least one structure", st_t)
    structures = {}
    for sid, st in st_t.items():
        cx.safe_name(sid, join_path("structures", sid))
        structures[sid] = _structure(cx, sid, st, probe_s)
    return structures


def _check_memory(cx: _Ctx, budget_gib: float, stated: bool, *args) -> None:
    """Refuse, up front, a setting whose largest array exceeds the memory budget (naming field and estimate)."""
    for fld, what, nbytes in memory_estimates(*args):
        msg = memory_message(what, nbytes, budget_gib, stated)
        if msg:
            cx.fail(fld, msg)


def _default_stiffness(cx: _Ctx, scenarios: Mapping[str, ImpedanceBounds],
                       robustness: RobustnessSettings) -> tuple[float, str]:
    """selection.stiffness when omitted: derived from the scenarios (no paper constant), with its rule."""
    contact = [(b.k_eq[0], n) for n, b in scenarios.items() if b.k_eq[0] > 0]
    if contact:
        k, n = min(contact)
        return k, f"lowest k_eq of the contact scenarios (scenario {n})"
    k = scenarios[robustness.scenario].k_eq[1]
    if k > 0:
        return k, f"upper k_eq of the robustness scenario {robustness.scenario}"
    cx.fail("selection.stiffness", "missing: no scenario has a positive k_eq to derive the cut-off stiffness "
            "k_e from; state it [N/m]")


def _report_files_and_names(cx: _Ctx, r: Any) -> None:
    """[report]: the published file exists and is readable (before any computation), rule names are safe."""
    if not isinstance(r, Mapping):
        return
    if "published" in r:
        cx.data_file(r["published"], "report.published", required=False)
    sel = r.get("selection", {})
    if isinstance(sel, Mapping):
        for rule in sel:
            cx.safe_name(rule, join_path("report.selection", rule))


def _grid(cx: _Ctx, t: dict, path: str, lo: float, hi: float, ppd: int) -> FrequencyGrid:
    f_lo = cx.opt(t, "f_min_hz", lo, f"{path}.f_min_hz", cx.frequency)
    f_hi = cx.opt(t, "f_max_hz", hi, f"{path}.f_max_hz", cx.frequency)
    if f_lo >= f_hi:
        cx.fail(f"{path}.f_max_hz", f"must be > f_min_hz = {f_lo:g} (empty frequency range)", t.get("f_max_hz", hi))
    n = cx.opt(t, "points_per_decade", ppd, f"{path}.points_per_decade",
               lambda v, p: cx.number(v, p, lo=4, hi=100000, integer=True))
    total = math.log10(f_hi / f_lo) * n + 1
    if total > MAX_FREQ_POINTS:
        cx.fail(f"{path}.points_per_decade",
                f"the grid would have {total:.3g} points over {math.log10(f_hi / f_lo):.3g} decades "
                f"(at most {MAX_FREQ_POINTS} allowed)", n)
    return FrequencyGrid(f_lo, f_hi, n)


def probe_points(grid: FrequencyGrid) -> np.ndarray:
    """Points of the contour where Z_c of every range corner is checked."""
    omega = grid.omega()
    return np.array([omega[0], 1j * omega[0], 1j * math.sqrt(omega[0] * omega[-1]), 1j * omega[-1]], dtype=complex)


def _grid_count(cx: _Ctx, pp: str, lower: float, upper: float, step: float, spacing: str) -> float:
    if spacing == "log":
        return math.floor(math.log(upper / lower) / math.log(step) + 1e-9) + 1
    return math.floor((upper - lower) / step + 1e-9) + 1


def _structure(cx: _Ctx, sid: str, t: Any, probe_s: np.ndarray) -> StructureSpec:
    path = join_path("structures", sid)
    if not isinstance(t, Mapping):
        cx.fail(path, "must be a table", t)
    stype = cx.string(t.get("type", sid), f"{path}.type")
    if ":" in stype and not cx.trusted:
        cx.fail(f"{path}.type", "a 'module:Class' structure imports code, refused for an untrusted problem; name a "
                f"structure registered as a robust_phri.model.structures entry point, or {TRUSTED_HINT}", stype)
    try:
        cls = get_structure_class(stype, trusted=cx.trusted)
    except StructureLoadError as exc:
        cx.fail(f"{path}.type", str(exc))
    try:
        defaults = {p.name: p for p in cls.parameters}
    except Exception as exc:
        cx.fail(f"{path}.type", f"structure class has no valid parameters: {type(exc).__name__}: {exc}", stype)
    req, opt, anyk = structure_settings(cls)
    settings = {k: v for k, v in t.items() if k != "type" and k not in defaults}
    for k, v in settings.items():
        if not anyk and k not in req | opt:
            allowed = ["type", *defaults, *sorted(req | opt)]
            cx.fail(join_path(path, k), f"unknown key; allowed: {', '.join(allowed)}")
        cx.record(join_path(path, k), cx.number(v, join_path(path, k)), False)
    missing = sorted(req - set(settings))
    if missing:
        cx.fail(join_path(path, missing[0]), f"missing (a setting of structure {stype!r})")
    try:
        struct = cls(**settings)
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        key = next((k for k in settings if k in msg), next(iter(settings), None))
        if key is None:
            cx.fail(f"{path}.type", f"structure cannot be made: {msg}", stype)
        cx.fail(join_path(path, key), msg, settings[key])
    params = []
    n_total = 1.0
    for pname, default in defaults.items():
        pp = join_path(path, pname)
        if pname not in t:
            params.append(default)
            n_total *= _grid_count(cx, pp, default.lower, default.upper, default.step, default.spacing)
            continue
        pt = cx.table(t[pname], pp, set(), {"lower", "upper", "step", "spacing"})
        lower = cx.number(pt.get("lower", default.lower), f"{pp}.lower")
        upper = cx.number(pt.get("upper", default.upper), f"{pp}.upper")
        spacing = pt.get("spacing", default.spacing)
        if not isinstance(spacing, str) or spacing not in ("linear", "log"):
            cx.fail(f"{pp}.spacing", "must be 'linear' or 'log'", spacing)
        step = cx.number(pt.get("step", default.step), f"{pp}.step", lo=0.0, lo_open=True)
        # negative values are valid for every structure: the stability test counts the
        # right-half-plane zeros of Z_c they create (Structure.rhp_impedance_zeros)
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
        n = _grid_count(cx, pp, lower, upper, step, spacing)
        if n > MAX_GRID_POINTS:
            cx.fail(f"{pp}.step", f"gives {n:.3g} grid points (at most {MAX_GRID_POINTS} per structure)", step)
        n_total *= n
        params.append(Parameter(pname, default.unit, lower, upper, step, spacing))
    if n_total > MAX_GRID_POINTS:
        sizes = " x ".join(f"{_grid_count(cx, '', p.lower, p.upper, p.step, p.spacing):g}" for p in params)
        cx.fail(path, f"the parameter grid has {n_total:.3g} points ({sizes}); at most {MAX_GRID_POINTS} "
                "fit a scan: use larger steps or smaller ranges")
    _record_structure(cx, path, cls, opt - set(settings), params, t)
    _probe_impedance(cx, path, stype, struct, params, probe_s)
    return StructureSpec(sid, struct, tuple(params), stype)


def _record_structure(cx: _Ctx, path: str, cls, omitted: set[str], params: list[Parameter], t: Mapping) -> None:
    """Settings rows of a structure: its omitted settings' class defaults, and every range field."""
    try:
        sig = inspect.signature(cls.__init__).parameters
    except (TypeError, ValueError):
        sig = {}
    for k in sorted(omitted):
        if k in sig:
            cx.record(join_path(path, k), sig[k].default, True)
    for p in params:
        pt = t.get(p.name, {})
        pt = pt if isinstance(pt, Mapping) else {}
        for k in ("lower", "upper", "step", "spacing"):
            cx.record(join_path(join_path(path, p.name), k), getattr(p, k), k not in pt)


def _probe_impedance(cx: _Ctx, path: str, stype: str, struct: Structure, params: list[Parameter],
                     s: np.ndarray) -> None:
    """Z_c finite and nonzero at each end of each range (others at mid-range) and at the box corners."""
    lo = np.array([p.lower for p in params], dtype=float)
    hi = np.array([p.upper for p in params], dtype=float)
    mid = np.where(
        [p.spacing == "log" for p in params], np.sqrt(np.abs(lo * hi)), 0.5 * (lo + hi)
    )

    def check(theta: np.ndarray, where: str, value: Any) -> None:
        try:
            with np.errstate(all="ignore"):
                z = np.asarray(struct.impedance(s, theta[None, :]), dtype=complex)
        except Exception as exc:
            msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            cx.fail(where, f"structure {stype!r} rejects it: {msg}", value)
        bad = ~np.isfinite(z) | (z == 0)
        if np.any(bad):
            j = int(np.flatnonzero(bad.ravel())[0]) % s.size
            what = "zero" if np.all(np.isfinite(z)) else "not finite"
            cx.fail(where, f"Z_c is {what} at s = {complex(s[j]):.6g} rad/s for "
                    + ", ".join(f"{p.name} = {v:g}" for p, v in zip(params, theta)), value)

    for i, p in enumerate(params):
        for end, v in (("lower", lo[i]), ("upper", hi[i])):
            th = mid.copy()
            th[i] = v
            check(th, join_path(join_path(path, p.name), end), float(v))
    if len(params) <= 6:
        for corner in itertools.product(*zip(lo, hi)):
            check(np.array(corner, dtype=float), path, {p.name: float(v) for p, v in zip(params, corner)})


def _simulation(cx: _Ctx, t: Any, scenarios: Mapping[str, ImpedanceBounds], structures: Mapping[str, StructureSpec],
                plant: Plant, probe_s: np.ndarray | None = None):
    """[simulation]: the virtual experiment of :mod:`robust_phri.methods.simulation` (paper Sec. IV)."""

    d = SimulationSettings()
    keys = {"k1", "k2", "engage_mm", "target_mm", "speed_mm_s", "hold_s", "dt", "m_h", "b_h", "k_h",
            "feedforward", "gl_memory_s", "diverge_m", "human_scenario", "designs"}
    t = cx.table(t, "simulation", set(), keys)

    def num(k, **kw):
        return cx.opt(t, k, getattr(d, k), f"simulation.{k}", lambda v, p: cx.number(v, p, **kw))

    k1 = num("k1", lo=0.0, lo_open=True)
    k2 = num("k2", lo=0.0)
    target = num("target_mm", lo=0.0, lo_open=True)
    engage = num("engage_mm", lo=0.0)
    speed = num("speed_mm_s", lo=0.0, lo_open=True)
    hold = num("hold_s", lo=0.0, lo_open=True)
    dt = num("dt", lo=0.0, lo_open=True, hi=0.1)
    if hold < 4 * dt:
        cx.fail("simulation.hold_s", f"must span at least 4 steps of dt = {dt:g} s", hold)
    steps = (target / speed + hold) / dt
    if steps > MAX_SIM_STEPS:
        cx.fail("simulation.dt", f"gives {steps:.3g} time steps (at most {MAX_SIM_STEPS})", dt)
    # a measured plant has no separate dead time to divide; simulate() refuses it (no time-domain model)
    if isinstance(plant, Plant):
        delay = plant.G.delay + plant.H.delay
        if abs(round(delay / dt) * dt - delay) > 1e-9 * max(delay, dt):
            cx.fail("simulation.dt", f"must divide the plant dead time {delay:g} s (G + H) for an exact delay buffer", dt)
    memory = num("gl_memory_s", lo=dt)
    diverge = num("diverge_m", lo=0.0, lo_open=True)
    if diverge <= target * 1e-3:
        cx.fail("simulation.diverge_m", f"must be > target_mm = {target:g} mm", diverge)
    ff = cx.opt(t, "feedforward", d.feedforward, "simulation.feedforward", lambda v, p: v)
    if not isinstance(ff, bool):
        cx.fail("simulation.feedforward", "must be true or false", ff)
    hs = cx.opt(t, "human_scenario", d.human_scenario, "simulation.human_scenario", lambda v, p: v)
    if not isinstance(hs, str) or hs not in scenarios:
        cx.fail("simulation.human_scenario", f"unknown scenario; defined: {', '.join(map(str, scenarios))}", hs)
    box = scenarios[hs]
    human = {}
    for k, (lo, hi) in (("m_h", box.m_eq), ("b_h", box.b_eq), ("k_h", box.k_eq)):
        v = num(k, lo=0.0)
        if not lo <= v <= hi:
            cx.fail(f"simulation.{k}", f"must lie within the {hs} bounds [{lo:g}, {hi:g}]", v)
        human[k] = v
    designs_t = t.get("designs", [])
    if not isinstance(designs_t, list):
        cx.fail("simulation.designs", "must be a list of tables {structure = ..., <parameters>}", designs_t)
    designs = []
    for i, dd in enumerate(designs_t):
        p = f"simulation.designs[{i}]"
        if not isinstance(dd, Mapping):
            cx.fail(p, "must be a table", dd)
        sid = dd.get("structure")
        if not isinstance(sid, str) or sid not in structures:
            cx.fail(f"{p}.structure", f"unknown structure; defined: {', '.join(structures)}", sid)
        spec = structures[sid]
        dd = cx.table(dd, p, {"structure", *spec.param_names}, {"label"})
        label = cx.text(dd.get("label", ""), f"{p}.label")
        params = {n: cx.number(dd[n], f"{p}.{n}") for n in spec.param_names}
        if probe_s is not None:  # Y = 1/Z_c of the design must exist (m_F = b_F = 0 would divide by zero)
            with np.errstate(all="ignore"):
                z = np.asarray(spec.structure.impedance(probe_s, np.array([[params[n] for n in spec.param_names]])))
            if not np.all(np.isfinite(z) & (z != 0)):
                cx.fail(p, "Z_c of this design is zero or not finite (Y = 1/Z_c undefined)", params)
        try:
            spec.structure.time_domain_form(params)
        except (ValueError, KeyError) as exc:
            cx.fail(f"{p}.structure", str(exc), sid)
        designs.append(SimulationDesign(sid, params, label))
    return SimulationSettings(k1=k1, k2=k2, engage_mm=engage, target_mm=target, speed_mm_s=speed, hold_s=hold, dt=dt,
                              feedforward=ff, gl_memory_s=memory, diverge_m=diverge, human_scenario=hs,
                              designs=tuple(designs), **human)
