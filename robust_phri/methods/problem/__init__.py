"""Problem files: a design study as TOML (plant, scenarios, metric settings, structures).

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
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, NoReturn

import numpy as np

from ...model.impedance import ImpedanceBounds
from ...model.loop import PLANT_RESPONSE_LIMITS, DelayedTransferFunction, Plant
from ..metrics import DesignEvaluator, FrequencyGrid, TransparencySettings
from ...model.stability import contour_path
from ...model.structures import Parameter, Structure, StructureLoadError, get_structure_class
from .simulation import SimulationDesign, SimulationSettings

__all__ = ["Problem", "StructureSpec", "RobustnessSettings", "ProblemError", "load_problem", "parse_problem",
           "read_published"]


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

    def theta(self, params: Mapping[str, float]) -> np.ndarray:
        """Parameter vector θ (columns as :attr:`param_names`) of a design given by name.

        Raises
        ------
        ProblemError
            A name that is not a parameter, a missing parameter or a value that is not finite.
        """
        names = self.param_names
        unknown = set(params) - set(names)
        if unknown:
            k = sorted(unknown)[0]
            raise ProblemError(f"parameter {k!r} is not a parameter of structure {self.id!r} ({', '.join(names)})")
        missing = [n for n in names if n not in params]
        if missing:
            raise ProblemError(f"structure {self.id!r} needs parameter {missing[0]!r} ({', '.join(names)})")
        theta = np.array([float(params[n]) for n in names])
        for n, v in zip(names, theta):
            if not np.isfinite(v):
                raise ProblemError(f"parameter {n} must be finite (got {v!r})")
        return theta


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
        ``"corners"`` (the paper's conservative ρ at the four (m_eq, b_eq)
        corners, stability at the scenario corners) or ``"box"`` (the exact
        minimum of |1 + L| over the whole (m_eq, b_eq) box at ``k_eq``, and
        stability of every member of the stability scenarios' boxes, m_eq,
        b_eq and k_eq all in their ranges, by zero exclusion).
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
    #: [simulation] table (robust_phri.methods.problem.simulation.SimulationSettings), None when absent
    simulation: Any = field(default=None, repr=False, compare=False)
    #: every setting that changes a number: (field_path, value, defaulted) rows, in file order
    settings: tuple = field(default=(), repr=False, compare=False)
    #: True when loaded with the opt-in for module:Class structures and data files outside the folder
    trusted: bool = False
    #: data files the problem reads, by field path ("plant.frd", "report.published"), resolved
    data_files: Mapping[str, Path] = field(default_factory=dict, repr=False, compare=False)
    #: how a derived default was obtained, by field path (e.g. "selection.stiffness")
    default_rules: Mapping[str, str] = field(default_factory=dict, repr=False, compare=False)

    @property
    def defaulted(self) -> frozenset:
        """Field paths of the settings that took a default (rows of :attr:`settings`)."""
        return frozenset(p for p, _, d in self.settings if d)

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
            cls = get_structure_class(name, trusted=self.trusted)
            struct = cls()
        except TypeError as exc:
            req = sorted(_settings_signature(cls)[0])
            hint = (f"it needs the setting {', '.join(req)}: add a [structures.<id>] entry with type = {name!r} and "
                    f"{req[0]} = <value> to the problem" if req else str(exc))
            raise ProblemError(f"{self.path or self.name}: structure {name!r} is not in the problem "
                               f"(it has: {', '.join(self.structures)}); {hint}") from None
        except (StructureLoadError, ValueError) as exc:
            raise ProblemError(
                f"{self.path or self.name}: structure {name!r} is not in the problem "
                f"(it has: {', '.join(self.structures)}) and cannot be made from the registry: {exc}"
            ) from None
        return StructureSpec(name, struct, tuple(struct.parameters), name)

    def evaluator(self, name: str, stability_scenarios: tuple[str, ...] | None = None) -> DesignEvaluator:
        """A :class:`DesignEvaluator` of structure ``name`` with this problem's settings.

        One stability group per stability scenario, so that ``evaluate``
        also returns ``stable_<scenario>`` for each.
        """
        spec = self.structure(name)
        names = tuple(dict.fromkeys(stability_scenarios or self.stability_scenarios))
        return DesignEvaluator(
            spec.structure,
            self.plant,
            self.robustness_corners(),
            self.stability_corners(stability_scenarios),
            self.robustness.grid,
            self.transparency,
            worst_case=self.robustness.worst_case,
            robustness_box=self.robustness_box(),
            stability_boxes=[self.scenarios[s] for s in names],
            stability_groups={s: self.scenarios[s].corners() for s in names},
        )

    def robustness_box(self) -> ImpedanceBounds:
        """The (m_eq, b_eq) box of the robustness scenario at stiffness k_eq (``worst_case="box"``)."""
        k = self.robustness.k_eq
        return self.scenarios[self.robustness.scenario].with_stiffness(k, k)


# ---------------------------------------------------------------- parsing
_TOP_KEYS = {"problem", "plant", "scenarios", "robustness", "stability", "transparency", "selection", "weighted_sum", "structures", "report", "simulation", "limits"}

#: Largest magnitude of a physical quantity in a problem file (masses, dampings,
#: stiffnesses, parameter bounds, settings): far beyond any pHRI loop, and small
#: enough that no product of a few of them with the grid frequencies overflows.
MAX_MAGNITUDE = 1e12
#: Smallest magnitude of a nonzero physical quantity (0 itself is allowed where
#: the field allows it): a value of 1e-300 is a typo, and it overflows a ratio.
MIN_MAGNITUDE = 1e-12
#: Largest magnitude of a plant polynomial coefficient.
MAX_COEFFICIENT = 1e150
#: Allowed frequency range of every grid [Hz].
FREQ_LIMITS_HZ = (1e-6, 1e9)
#: Largest plant dead time [s].
MAX_DELAY_S = 1e3
#: Largest number of points of a structure's parameter grid (a scan table of
#: 10^7 rows is about half a gigabyte, and hours of computation).
MAX_GRID_POINTS = 10_000_000
#: Largest number of points of the robustness (argument-principle) grid; the
#: dense fallback grid is 16 times larger.
MAX_FREQ_POINTS = 100_000
#: Largest number of points of the transparency-cost grid.
MAX_COST_POINTS = 100_000
#: Smallest weighted-sum weight step (the weight scan has 1/w_step + 1 rows).
MIN_W_STEP = 1e-6
#: Most epsilon levels of one front (``report.epsilon_levels``, ``report.optimal_order.n_levels``,
#: ``front --n-levels``): each level is an optimisation of seconds, so more is days of computation.
MAX_LEVELS = 10_000
#: Longest list of a ``[report]`` setting or of the published file (levels, orders, stiffnesses,
#: scenarios, rules, points): each entry is a computation or a figure line.
MAX_LIST = 1_000
#: Largest published-values file read [bytes]: a table of a few dozen numbers.
MAX_PUBLISHED_BYTES = 2**20

_PLAIN_KEY = re.compile(r"[A-Za-z0-9_.\-]+")
#: A name that becomes a file-name component: letters, digits, '_', '-', '.', not starting with '-' or '.'.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}")
#: How to opt in to code and files outside the problem's folder (quoted by messages).
TRUSTED_HINT = "load it as trusted (robust-phri --trusted, or load_problem(..., trusted=True)) if you trust the file"


def _key(k: Any) -> str:
    """A table key as a path component: bare when plain, quoted otherwise."""
    return k if isinstance(k, str) and _PLAIN_KEY.fullmatch(k) else repr(k)


def _join(path: str, k: Any) -> str:
    return f"{path}.{_key(k)}" if path else _key(k)


def _short_repr(v: Any, limit: int = 120) -> str:
    if isinstance(v, np.generic):
        v = v.item()  # a plain number, not np.float64(2.5)
    try:
        r = repr(v)
    except Exception:  # pragma: no cover - a value whose repr fails
        r = f"<{type(v).__name__}>"
    r = " ".join(r.split())
    return r if len(r) <= limit else r[: limit - 3] + "..."


class _Ctx:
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
        got = "" if value is ... else f" (got {_short_repr(value)})"
        line = f"{self.source}: {path}: {msg}{got}"
        raise ProblemError(" ".join(line.split()))  # one line, whatever the parts hold

    def table(self, d: Any, path: str, required: set[str], optional: set[str] = frozenset()) -> dict:
        if not isinstance(d, Mapping):
            self.fail(path or "<top level>", "must be a table", d)
        allowed = set(required) | set(optional)
        unknown = [k for k in d if k not in allowed]
        if unknown:
            k = sorted(unknown, key=str)[0]
            self.fail(_join(path, k), f"unknown key; allowed: {', '.join(sorted(allowed)) or 'none'}")
        missing = set(required) - set(d)
        if missing:
            self.fail(_join(path, sorted(missing)[0]), "missing")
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


#: Largest problem file read [bytes]
MAX_PROBLEM_BYTES = 16 * 2**20

#: tomllib messages free of file content (others quote a key: only the position is given then)
_GENERIC_TOML_MESSAGE = re.compile(r"[A-Za-z ,/=']+")


def toml_error(exc: Exception) -> str:
    """A TOML error as "<message>, line L, column C": no exception class, never the text it quotes."""
    text = str(exc)
    m = re.search(r"\(at line (\d+), column (\d+)\)|\(at end of document\)", text)
    where = (f"line {m.group(1)}, column {m.group(2)}" if m.group(1) else "at the end of the file") if m else ""
    msg = text[: m.start()].strip() if m else ""
    msg = msg if _GENERIC_TOML_MESSAGE.fullmatch(msg or "-") else ""
    return ", ".join(x for x in (msg, where) if x) or "syntax error"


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
        from ...model.frd import read_regular_file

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
    source = cx.source
    required = {"problem", "plant", "scenarios", "robustness", "transparency", "structures"}
    data = cx.table(data, "", required, _TOP_KEYS - required)

    meta = cx.table(data["problem"], "problem", {"name"}, {"title", "source", "description"})
    name = cx.safe_name(meta["name"], "problem.name")
    for k in ("title", "source", "description"):
        if k in meta:
            cx.text(meta[k], f"problem.{k}")

    if isinstance(data["plant"], Mapping) and "frd" in data["plant"]:
        plant = _measured_plant(cx, data["plant"], source)
    else:
        plant_t = cx.table(data["plant"], "plant", {"G", "H"})
        plant = Plant(_transfer_function(cx, plant_t["G"], "plant.G"), _transfer_function(cx, plant_t["H"], "plant.H"))

    scen_t = data["scenarios"]
    if not isinstance(scen_t, Mapping) or not scen_t:
        cx.fail("scenarios", "must be a table with at least one scenario", scen_t)
    scenarios: dict[str, ImpedanceBounds] = {}
    descriptions: dict[str, str] = {}
    for sname, st in scen_t.items():
        p = _join("scenarios", sname)
        cx.safe_name(sname, p)
        st = cx.table(st, p, {"m_eq", "b_eq", "k_eq"}, {"description"})
        scenarios[sname] = ImpedanceBounds(
            cx.interval(st["m_eq"], f"{p}.m_eq"), cx.interval(st["b_eq"], f"{p}.b_eq"), cx.interval(st["k_eq"], f"{p}.k_eq")
        )
        descriptions[sname] = cx.text(st.get("description", ""), f"{p}.description")

    rob_t = cx.table(data["robustness"], "robustness", {"scenario", "k_eq"},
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
    if not isinstance(worst, str) or worst not in ("corners", "box"):
        cx.fail("robustness.worst_case", "must be 'corners' or 'box'", worst)
    robustness = RobustnessSettings(rs, rk, grid, worst)

    stab_t = cx.table(data.get("stability", {"scenarios": [rs]}), "stability", {"scenarios"})
    stab = stab_t["scenarios"]
    if not isinstance(stab, list) or not stab:
        cx.fail("stability.scenarios", "must be a non-empty list of scenario names", stab)
    for i, s in enumerate(stab):
        if not isinstance(s, str) or s not in scenarios:
            cx.fail(f"stability.scenarios[{i}]", f"unknown scenario; defined: {', '.join(map(str, scenarios))}", s)
    cx.record("stability.scenarios", tuple(stab), "stability" not in data)

    tr_t = cx.table(data["transparency"], "transparency", set(),
                    {"f_min_hz", "f_max_hz", "n_points", "log_base", "z_ref", "weight_order", "weight_cutoff_hz"})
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
    transparency = TransparencySettings(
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

    _check_plant_response(cx, plant, grid, transparency)

    sel_t = cx.table(data.get("selection", {}), "selection", set(), {"stiffness"})
    default_rules: dict[str, str] = {}
    if "stiffness" in sel_t:
        stiffness = cx.record("selection.stiffness", cx.number(sel_t["stiffness"], "selection.stiffness",
                                                               lo=0.0, lo_open=True), False)
    else:
        stiffness, rule = _default_stiffness(cx, scenarios, robustness)
        cx.record("selection.stiffness", stiffness, True)
        default_rules["selection.stiffness"] = rule
    ws_t = cx.table(data.get("weighted_sum", {}), "weighted_sum", set(), {"w_step"})
    w_step = cx.opt(ws_t, "w_step", 0.001, "weighted_sum.w_step",
                    lambda v, p: cx.number(v, p, lo=MIN_W_STEP, hi=1.0))

    # [report]: settings of the comparison report; checked in depth by robust_phri.applications.report
    cx.table(data.get("report", {}), "report", set(), {"published", "paper", "cutoff_stiffness", "boundary_scenarios", "epsilon_levels", "selection", "optimal_order"})
    _report_files_and_names(cx, data.get("report", {}))

    st_t = data["structures"]
    if not isinstance(st_t, Mapping) or not st_t:
        cx.fail("structures", "must be a table with at least one structure", st_t)
    probe_s = _probe_points(grid)
    structures = {}
    for sid, st in st_t.items():
        cx.safe_name(sid, _join("structures", sid))
        structures[sid] = _structure(cx, sid, st, probe_s)
    if "report.published" in cx.data_files:  # its contents, before any computation (the report reads them)
        read_published(cx.data_files["report.published"], source, structures, scenarios)
    simulation = (_simulation(cx, data["simulation"], scenarios, structures, plant, probe_s)
                  if "simulation" in data else None)
    lim_t = cx.table(data.get("limits", {}), "limits", set(), {"memory_gib"})
    budget = cx.opt(lim_t, "memory_gib", default_memory_gib(), "limits.memory_gib",
                    lambda v, p: cx.number(v, p, lo=0.0, lo_open=True, max_abs=1e6, min_abs=None))
    _check_memory(cx, budget, "limits" in data and "memory_gib" in lim_t, grid, transparency, robustness, scenarios,
                  structures, w_step, simulation)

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
        simulation=simulation,
        settings=tuple(cx.settings),
        trusted=cx.trusted,
        data_files=dict(cx.data_files),
        default_rules=default_rules,
    )


#: Designs per chunk of a grid scan (robust_phri.methods.scan.scan's default; the memory estimates use it).
SCAN_CHUNK_SIZE = 50_000
#: Default memory budget: this fraction of the machine's physical memory.
MEMORY_FRACTION = 0.5
#: Rows of a grid-front estimate per grid-axis point (the weighted-sum array is weights x front rows;
#: the front of a 2-D grid is a curve through it, of the order of the axes' sizes).
FRONT_ROWS_PER_AXIS_POINT = 10
#: Points per parameter of the epsilon-front's start grid (robust_phri.methods.epsilon.most_robust_design's
#: default n; not imported here, which would load the solvers: a test keeps the two equal).
EPSILON_START_POINTS = 15
#: Bytes per (row, frequency) sample of the metric arrays: complex Z_c or L plus temporaries (abs, log).
_SAMPLE_BYTES = 48


def default_memory_gib() -> float:
    """MEMORY_FRACTION of the physical memory [GiB] (os.sysconf); 4 GiB where it cannot be read."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return 4.0
    return MEMORY_FRACTION * total / 2**30 if total > 0 else 4.0


def memory_estimates(grid: FrequencyGrid, transparency: TransparencySettings, robustness: RobustnessSettings,
                     scenarios: Mapping[str, ImpedanceBounds], structures: Mapping[str, StructureSpec],
                     w_step: float, simulation: Any = None) -> list[tuple[str, str, float]]:
    """(field, what, bytes) of the largest arrays sized from the problem, per process.

    Chunk sizes are the scan's and the ε-front's own defaults (read from their
    signatures); the estimates count a complex sample and its temporaries as
    :data:`_SAMPLE_BYTES` bytes.
    """
    chunk = SCAN_CHUNK_SIZE
    n_start = EPSILON_START_POINTS
    dense = max(inspect.signature(DesignEvaluator).parameters["dense_factors"].default)
    n_freq = grid.omega().size
    n_cost = transparency.n_points
    n_corners = 4 * len(scenarios) + 4
    out = []
    for sid, spec in structures.items():
        rows = spec.grid_size()
        c = min(chunk, rows)
        p = _join("structures", sid)
        out.append(("transparency.n_points", f"scan of {sid}: chunk of {c} designs x {n_cost} cost frequencies",
                    c * n_cost * _SAMPLE_BYTES))
        out.append(("robustness.points_per_decade", f"scan of {sid}: chunk of {c} designs x {n_freq} robustness "
                    "frequencies", c * n_freq * _SAMPLE_BYTES))
        out.append((p, f"scan table of {sid}: {rows} rows", rows * (len(spec.parameters) + 8) * 8 * 2))
        axes = sum(a.size for a in spec.grid_axes())
        front = min(rows, FRONT_ROWS_PER_AXIS_POINT * axes)
        n_w = int(round(1.0 / w_step)) + 1
        out.append(("weighted_sum.w_step", f"weighted sum of {sid}: {n_w} weights x about {front} front rows",
                    n_w * front * 8 * 3))
        n_eps = n_start ** len(spec.parameters)
        out.append((p, f"epsilon-front start grid of {sid}: {n_eps} designs x {n_freq + n_cost} frequencies",
                    n_eps * (n_freq + n_cost) * _SAMPLE_BYTES))
    out.append(("robustness.points_per_decade", f"dense fallback contour: {dense} x {n_freq} samples at "
                f"{n_corners} corners", dense * n_freq * (n_corners + 2) * _SAMPLE_BYTES))
    if simulation is not None:
        steps = (simulation.target_mm / simulation.speed_mm_s + simulation.hold_s) / simulation.dt
        mem = simulation.gl_memory_s / simulation.dt
        # the term that dominates names the field: the memory samples come from gl_memory_s
        fld = "simulation.gl_memory_s" if mem * 4 > steps * 16 else "simulation.dt"
        out.append((fld, f"simulation: {steps:.0f} steps of dt = {simulation.dt:g} s, {mem:.3g} memory samples "
                    f"of gl_memory_s = {simulation.gl_memory_s:g} s", (steps * 16 + mem * 4) * 8))
    return out


def memory_message(what: str, nbytes: float, budget_gib: float, stated: bool) -> str | None:
    """"needs about X GiB (what), more than the memory budget ..." when ``nbytes`` exceeds it, else None."""
    if nbytes <= budget_gib * 2**30:
        return None
    origin = "limits.memory_gib" if stated else f"{MEMORY_FRACTION:g} of the physical memory; [limits] memory_gib"
    return (f"needs about {nbytes / 2**30:.3g} GiB ({what}), more than the memory budget of "
            f"{budget_gib:.3g} GiB ({origin})")


def memory_budget(problem: Problem) -> tuple[float, bool]:
    """(budget [GiB], stated in the file) of a parsed problem, from its settings rows."""
    for fld, value, defaulted in problem.settings:
        if fld == "limits.memory_gib":
            return float(value), not defaulted
    return default_memory_gib(), False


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
            cx.safe_name(rule, _join("report.selection", rule))


class _Published:
    """Checks of the published-values file; messages name the key path and the value's type, never the value."""

    def __init__(self, prefix: str, structures: Mapping[str, StructureSpec], scenarios: Mapping[str, Any]) -> None:
        self.prefix, self.structures, self.scenarios = prefix, structures, scenarios

    def fail(self, path: str, msg: str, value: Any = ...) -> NoReturn:
        got = "" if value is ... else f" (got a value of type {type(value).__name__})"
        raise ProblemError(" ".join(f"{self.prefix}: {path or '<top level>'}: {msg}{got}".split()))

    @staticmethod
    def join(path: str, k: Any) -> str:
        k = _key(k)
        return _join(path, k if len(k) <= 40 else k[:37] + "...")  # a key is file content: named, but short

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
            t = self.table(t, p, {"structure", "params", "vector_margin", "transparency_cost"})
            self.design(t, p)
            for k in ("vector_margin", "transparency_cost"):
                self.number(t[k], f"{p}.{k}")
        for i, t in enumerate(self.items(data.get("cutoff", []), "cutoff")):
            p = f"cutoff[{i}]"
            t = self.table(t, p, {"structure", "params", "bound_hz", "expected_hz"})
            self.design(t, p)
            for k in ("bound_hz", "expected_hz"):
                self.number(t[k], f"{p}.{k}", lo=0.0)
        for i, t in enumerate(self.items(data.get("boundary", []), "boundary")):
            p = f"boundary[{i}]"
            t = self.table(t, p, {"structure", "k_eq", "vector_margin"})
            self.string(t["structure"], f"{p}.structure")
            self.number(t["k_eq"], f"{p}.k_eq", lo=0.0)
            self.number(t["vector_margin"], f"{p}.vector_margin")
        for name, keys in (("point_tolerance", {"vector_margin", "transparency_cost"}), ("cutoff_tolerance", {"hz"}),
                           ("boundary_tolerance", {"vector_margin"}), ("on_front", {"tolerance"})):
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
            t = self.table(data["front_at_cost"], "front_at_cost", {"structure", "cost", "vector_margin", "tolerance"},
                           {"known_gap"})
            self.string(t["structure"], "front_at_cost.structure")
            for k in ("cost", "vector_margin", "tolerance"):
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
    from ...model.frd import read_regular_file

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


def _coefficients(cx: _Ctx, v: Any, path: str) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        cx.fail(path, "must be a non-empty list of numbers", v)
    out = tuple(cx.number(x, f"{path}[{i}]", max_abs=MAX_COEFFICIENT, min_abs=None) for i, x in enumerate(v))
    if all(x == 0 for x in out):
        cx.fail(path, "must not be all zero", v)
    return out


def _transfer_function(cx: _Ctx, t: Any, path: str) -> DelayedTransferFunction:
    t = cx.table(t, path, {"num", "den"}, {"delay"})
    num = _coefficients(cx, t["num"], f"{path}.num")
    den = _coefficients(cx, t["den"], f"{path}.den")
    if den[0] == 0:
        cx.fail(f"{path}.den[0]", "leading coefficient must be nonzero (drop leading zeros)", t["den"])
    delay = cx.opt(t, "delay", 0.0, f"{path}.delay", lambda v, p: cx.number(v, p, lo=0.0, hi=MAX_DELAY_S))
    tf = DelayedTransferFunction(num, den, delay)
    if tf.relative_degree < 0:
        cx.fail(f"{path}.num", f"improper transfer function (numerator degree > denominator degree {len(den) - 1})", list(num))
    poles = tf.poles()
    if not np.all(np.isfinite(poles)):
        cx.fail(f"{path}.den", "poles cannot be computed", list(den))
    on_axis = np.abs(poles.real) <= 1e-9 * np.maximum(np.abs(poles), 1.0)
    if np.any(on_axis):
        p = complex(poles[on_axis][0])
        cx.fail(f"{path}.den", f"has a pole on the imaginary axis at s = {p:.6g}; the stability test supports "
                "none (the Nyquist contour is indented only at s = 0, for Z_eq and s^alpha)", list(den))
    return tf


def _measured_plant(cx: _Ctx, t: Mapping, source: str):
    """[plant] frd = "file.csv", rhp_poles = n: a measured plant (robust_phri.model.frd), path relative to the problem file."""
    from ...model.frd import read_frd_csv

    t = cx.table(t, "plant", {"frd", "rhp_poles"})
    name = cx.string(t["frd"], "plant.frd")
    rhp = cx.record("plant.rhp_poles", cx.number(t["rhp_poles"], "plant.rhp_poles", lo=0, hi=1000, integer=True), False)
    path = cx.data_file(name, "plant.frd")
    try:
        return read_frd_csv(path, rhp)
    except ValueError as exc:
        cx.fail("plant.frd", str(exc))


def _check_plant_response(cx: _Ctx, plant: Plant, grid: FrequencyGrid, transparency: TransparencySettings) -> None:
    """P finite and nonzero on the contour and on the cost grid; no RHP pole inside the indentation."""
    eps = float(grid.omega()[0])
    if not isinstance(plant, Plant):  # a measured plant: the data must cover every grid
        for what, s in (("robustness grid", 1j * grid.omega()), ("transparency grid", 1j * transparency.omega())):
            try:
                plant(s)
            except ValueError as exc:
                cx.fail("plant.frd", f"does not cover the {what}: {exc}")
        return
    for name, tf in (("G", plant.G), ("H", plant.H)):
        poles = tf.poles()
        inside = (poles.real > 0) & (np.abs(poles) <= eps)
        if np.any(inside):
            cx.fail(f"plant.{name}.den", f"has a right-half-plane pole at s = {complex(poles[inside][0]):.6g} inside the "
                    f"contour's indentation around s = 0 (radius {eps:.6g} rad/s = 2 pi robustness.f_min_hz), where "
                    "the stability test cannot count it", list(tf.den))
    checks = (("robustness grid", contour_path(grid.omega())), ("transparency grid", 1j * transparency.omega()))
    for what, s in checks:
        with np.errstate(all="ignore"):
            p = plant(s)
            mag = np.abs(p)
        lo, hi = PLANT_RESPONSE_LIMITS
        bad = ~np.isfinite(p) | ~(mag >= lo) | ~(mag <= hi)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            state = "not finite" if not np.isfinite(p[i]) else f"outside [{lo:g}, {hi:g}] in magnitude"
            cx.fail("plant", f"P = G H is {state} at s = {complex(s[i]):.6g} rad/s on the {what}", complex(p[i]))


def _probe_points(grid: FrequencyGrid) -> np.ndarray:
    """Points of the contour where Z_c of every range corner is checked."""
    omega = grid.omega()
    return np.array([omega[0], 1j * omega[0], 1j * math.sqrt(omega[0] * omega[-1]), 1j * omega[-1]], dtype=complex)


def _settings_signature(cls) -> tuple[set[str], set[str], bool]:
    """(required, optional, accepts_any) keyword settings of a structure class."""
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):
        return set(), set(), True
    req, opt, anyk = set(), set(), False
    for i, (pname, p) in enumerate(sig.parameters.items()):
        if i == 0 and pname == "self":
            continue
        if p.kind is inspect.Parameter.VAR_KEYWORD:
            anyk = True
        elif p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY):
            (opt if p.default is not inspect.Parameter.empty else req).add(pname)
    return req, opt, anyk


def _grid_count(cx: _Ctx, pp: str, lower: float, upper: float, step: float, spacing: str) -> float:
    if spacing == "log":
        return math.floor(math.log(upper / lower) / math.log(step) + 1e-9) + 1
    return math.floor((upper - lower) / step + 1e-9) + 1


def _structure(cx: _Ctx, sid: str, t: Any, probe_s: np.ndarray) -> StructureSpec:
    path = _join("structures", sid)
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
    req, opt, anyk = _settings_signature(cls)
    settings = {k: v for k, v in t.items() if k != "type" and k not in defaults}
    for k, v in settings.items():
        if not anyk and k not in req | opt:
            allowed = ["type", *defaults, *sorted(req | opt)]
            cx.fail(_join(path, k), f"unknown key; allowed: {', '.join(allowed)}")
        cx.record(_join(path, k), cx.number(v, _join(path, k)), False)
    missing = sorted(req - set(settings))
    if missing:
        cx.fail(_join(path, missing[0]), f"missing (a setting of structure {stype!r})")
    try:
        struct = cls(**settings)
    except Exception as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        key = next((k for k in settings if k in msg), next(iter(settings), None))
        if key is None:
            cx.fail(f"{path}.type", f"structure cannot be made: {msg}", stype)
        cx.fail(_join(path, key), msg, settings[key])
    params = []
    n_total = 1.0
    for pname, default in defaults.items():
        pp = _join(path, pname)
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
            cx.record(_join(path, k), sig[k].default, True)
    for p in params:
        pt = t.get(p.name, {})
        pt = pt if isinstance(pt, Mapping) else {}
        for k in ("lower", "upper", "step", "spacing"):
            cx.record(_join(_join(path, p.name), k), getattr(p, k), k not in pt)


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
            check(th, _join(_join(path, p.name), end), float(v))
    if len(params) <= 6:
        for corner in itertools.product(*zip(lo, hi)):
            check(np.array(corner, dtype=float), path, {p.name: float(v) for p, v in zip(params, corner)})


#: Largest number of time steps of a simulated trial (duration / dt).
MAX_SIM_STEPS = 5_000_000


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
