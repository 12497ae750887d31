"""The plant models of a problem: ``[plant]`` (the nominal model), ``[plants.<name>]`` and ``[plant_set]``.

A robot's velocity loop is a set of models (poses, payloads, latency bands,
identification error).  ``[plant]`` is the nominal model as before (optionally
``name``, default ``"nominal"``); each ``[plants.<name>]`` table is a further
model:

* a transfer-function pair ``G``, ``H`` (``num``, ``den``, ``delay``), or
* frequency-response data ``frd = "file.csv"`` with ``rhp_poles``, or
* ``like = "<model>"``: a copy of another transfer-function model with the
  fields given replaced (``G.delay = 0.018``, ``G.den = [...]``).

Any number of a transfer-function model (a coefficient of ``num``/``den``,
a ``delay``) may be a range ``[lower, upper]``: the table is then a *family*,
expanded to ``plant_set.samples`` evenly spaced values per range (the grid of
all combinations for several ranges), named ``<name>_1``, ``<name>_2``, ...
A stated ``rhp_poles`` of a transfer-function model is checked against its
denominators.  Reading a plant imports nothing; every data file is inside the
problem's folder unless trusted (the parse context's ``data_file``).
"""

from __future__ import annotations

import itertools
from typing import Any, Mapping

import numpy as np

from ...model.frd import read_frd_csv
from ...model.loop import PLANT_RESPONSE_LIMITS, DelayedTransferFunction, Plant
from ...model.stability import contour_path
from ..metrics import FrequencyGrid, TransparencySettings
from .fields import join_path
from .limits import MAX_COEFFICIENT, MAX_DELAY_S

__all__ = ["MAX_PLANT_MODELS", "MAX_FAMILY_SAMPLES", "PlantModels", "parse_plant_models", "check_plant_models"]

#: Most plant models of one problem (after expanding the families): each model is a full evaluation of every design.
MAX_PLANT_MODELS = 64
#: Most samples per range of a family (``plant_set.samples``).
MAX_FAMILY_SAMPLES = 33
#: Default ``plant_set.samples``: a range's two ends and its middle.
DEFAULT_SAMPLES = 3


class PlantModels:
    """The parsed models: ``nominal`` (name), ``models`` (name → plant, nominal first), ``descriptions``,
    ``paths`` (name → the field path of its table, for messages)."""

    def __init__(self, nominal: str, models: dict, descriptions: dict, paths: dict) -> None:
        self.nominal, self.models, self.descriptions, self.paths = nominal, models, descriptions, paths


def check_plant_models(cx, models: PlantModels, grid: FrequencyGrid, transparency: TransparencySettings) -> None:
    """Every model's response as the single plant's always was: finite and nonzero on the robustness and
    transparency grids, no RHP pole inside the contour's indentation; frequency-response data covering both grids."""
    for name, plant in models.models.items():
        _check_plant_response(cx, plant, grid, transparency, models.paths[name])


def parse_plant_models(cx, data: Mapping[str, Any]) -> PlantModels:
    """[plant], [plants.*] and [plant_set] of a parsed problem table (``cx``: the parse context).

    Every model is a proper transfer function pair without a pole on the
    imaginary axis, or frequency-response data with a stated RHP pole count;
    :func:`check_plant_models` checks their responses on the grids (after the
    grids are read: the settings rows stay in file order).
    """
    nominal_t = data["plant"]
    nominal = "nominal"
    desc = ""
    if isinstance(nominal_t, Mapping):
        nominal = cx.safe_name(nominal_t.get("name", "nominal"), "plant.name")
        desc = cx.text(nominal_t.get("description", ""), "plant.description")
        nominal_t = {k: v for k, v in nominal_t.items() if k not in ("name", "description")}
    plant = _plant(cx, nominal_t, "plant")
    models, descriptions, paths = {nominal: plant}, {nominal: desc}, {nominal: "plant"}
    tf_tables = {nominal: nominal_t} if isinstance(plant, Plant) else {}

    if "plants" not in data and "plant_set" not in data:
        return PlantModels(nominal, models, descriptions, paths)
    set_t = cx.table(data.get("plant_set", {}), "plant_set", set(), {"samples"})
    samples = cx.opt(set_t, "samples", DEFAULT_SAMPLES, "plant_set.samples",
                     lambda v, p: cx.number(v, p, lo=2, hi=MAX_FAMILY_SAMPLES, integer=True))
    if "plants" not in data:
        return PlantModels(nominal, models, descriptions, paths)
    plants_t = data["plants"]
    if not isinstance(plants_t, Mapping) or not plants_t:
        cx.fail("plants", "must be a table of models [plants.<name>]", plants_t)
    for name, t in plants_t.items():
        p = join_path("plants", name)
        cx.safe_name(name, p)
        t = cx.table(t, p, set(), {"G", "H", "frd", "rhp_poles", "like", "description"})
        text = cx.text(t.get("description", ""), f"{p}.description")
        if "frd" in t:
            extra = sorted(set(t) & {"G", "H", "like"})
            if extra:
                cx.fail(join_path(p, extra[0]), "a model is either frequency-response data (frd) or transfer functions")
            family = [(name, _plant(cx, {"frd": t["frd"], "rhp_poles": t.get("rhp_poles")}, p), "")]
        else:
            family = _tf_family(cx, p, name, t, tf_tables, samples)
        for mname, model, values in family:
            if mname in models:
                cx.fail(p, f"model name {mname!r} is used twice (the nominal [plant] is named {nominal!r})")
            models[mname] = model
            paths[mname] = p
            descriptions[mname] = "; ".join(x for x in (text, values) if x)
            if len(models) > MAX_PLANT_MODELS:
                cx.fail("plants", f"more than {MAX_PLANT_MODELS} plant models after expanding the families "
                        f"(plant_set.samples = {samples}); sample the ranges more coarsely")
        if "frd" not in t and len(family) == 1:
            tf_tables[name] = _merged(cx, p, t, tf_tables)[0]
    return PlantModels(nominal, models, descriptions, paths)


def _merged(cx, path: str, t: Mapping, tf_tables: Mapping) -> tuple[dict, dict]:
    """The model's G/H tables with ``like``'s fields under its own, and its own (unmerged) fields."""
    own = {k: t[k] for k in ("G", "H") if k in t}
    if "like" not in t:
        missing = [k for k in ("G", "H") if k not in t]
        if missing:
            cx.fail(join_path(path, missing[0]), "missing (or name a transfer-function model to start from with like)")
        return dict(own), own
    base = cx.string(t["like"], f"{path}.like")
    if base not in tf_tables:
        cx.fail(f"{path}.like", "must name the nominal [plant] or a [plants.*] transfer-function model defined "
                f"before it without ranges (known: {', '.join(tf_tables) or 'none'})", base)
    out = {}
    for k in ("G", "H"):
        b = dict(tf_tables[base][k]) if isinstance(tf_tables[base].get(k), Mapping) else {}
        o = own.get(k, {})
        if not isinstance(o, Mapping):
            cx.fail(f"{path}.{k}", "must be a table (num, den, delay)", o)
        b.update(o)
        out[k] = b
    return out, own


def _tf_family(cx, path: str, name: str, t: Mapping, tf_tables: Mapping, samples: int) -> list:
    """[(model name, Plant, "field = value; ...")]: one model, or the expanded family of a table with ranges."""
    tables, _ = _merged(cx, path, t, tf_tables)
    ranges = []  # (field path, location in tables, (lower, upper))
    for k in ("G", "H"):
        tk = tables[k]
        if not isinstance(tk, Mapping):
            cx.fail(f"{path}.{k}", "must be a table (num, den, delay)", tk)
        if isinstance(tk.get("delay"), list):
            ranges.append((f"{path}.{k}.delay", (k, "delay", None), _range(cx, tk["delay"], f"{path}.{k}.delay",
                                                                            0.0, MAX_DELAY_S)))
        for c in ("num", "den"):
            if isinstance(tk.get(c), list):
                for i, v in enumerate(tk[c]):
                    if isinstance(v, list):
                        fp = f"{path}.{k}.{c}[{i}]"
                        ranges.append((fp, (k, c, i), _range(cx, v, fp, -MAX_COEFFICIENT, MAX_COEFFICIENT)))
    if not ranges:
        return [(name, _tf_plant(cx, tables, path, t), "")]
    values = [np.linspace(lo, hi, samples) if hi > lo else np.array([lo]) for _, _, (lo, hi) in ranges]
    n_rows = len(cx.settings)
    combos = list(itertools.product(*values))
    if len(combos) > 64 * MAX_FAMILY_SAMPLES:  # refuse before building them (the total is checked by the caller)
        cx.fail(path, f"a family of {len(combos)} models (plant_set.samples = {samples} per range of "
                f"{len(ranges)} ranges); sample more coarsely")
    out = []
    for j, combo in enumerate(combos, start=1):
        tabs = {k: dict(v) for k, v in tables.items()}
        for (fp, (k, c, i), _), x in zip(ranges, combo):
            if i is None:
                tabs[k][c] = float(x)
            else:
                lst = list(tabs[k][c])
                lst[i] = float(x)
                tabs[k][c] = lst
        label = "; ".join(f"{fp.split('.', 2)[2]} = {x:.6g}" for (fp, _, _), x in zip(ranges, combo))
        out.append((f"{name}_{j}", _tf_plant(cx, tabs, path, t, f"family member {name}_{j}: {label}"), label))
    # one settings row per range, not one per member of the family
    del cx.settings[n_rows:]
    for fp, _, (lo, hi) in ranges:
        cx.record(fp, f"[{lo:g}, {hi:g}], {samples} samples", False)
    return out


def _range(cx, v: list, path: str, lo: float, hi: float) -> tuple[float, float]:
    """A family range [lower, upper] of a plant number."""
    if len(v) != 2:
        cx.fail(path, "a range must be [lower, upper]", v)
    a = cx.number(v[0], f"{path}[0]", lo=lo, hi=hi, max_abs=None, min_abs=None)
    b = cx.number(v[1], f"{path}[1]", lo=lo, hi=hi, max_abs=None, min_abs=None)
    if a > b:
        cx.fail(path, "lower > upper", v)
    return a, b


def _tf_plant(cx, tables: Mapping, path: str, t: Mapping, member: str = "") -> Plant:
    """The Plant of G/H tables; a stated ``rhp_poles`` must equal the count of the denominators (of every family member)."""
    plant = Plant(_transfer_function(cx, tables["G"], f"{path}.G"), _transfer_function(cx, tables["H"], f"{path}.H"))
    if "rhp_poles" in t:
        stated = cx.number(t["rhp_poles"], f"{path}.rhp_poles", lo=0, hi=1000, integer=True)
        if stated != plant.rhp_poles():
            cx.fail(f"{path}.rhp_poles", f"states {stated} right-half-plane poles, but G H "
                    + (f"of {member} " if member else "") + f"has {plant.rhp_poles()} (counted from the denominators)",
                    stated)
    return plant


def _plant(cx, t: Any, path: str):
    """A plant table: G and H as transfer functions, or a measured frequency response (``frd``, ``rhp_poles``)."""
    if isinstance(t, Mapping) and "frd" in t:
        return _measured_plant(cx, t, path)
    plant_t = cx.table(t, path, {"G", "H"})
    return Plant(_transfer_function(cx, plant_t["G"], f"{path}.G"), _transfer_function(cx, plant_t["H"], f"{path}.H"))


def _coefficients(cx, v: Any, path: str) -> tuple[float, ...]:
    if not isinstance(v, list) or not v:
        cx.fail(path, "must be a non-empty list of numbers", v)
    out = tuple(cx.number(x, f"{path}[{i}]", max_abs=MAX_COEFFICIENT, min_abs=None) for i, x in enumerate(v))
    if all(x == 0 for x in out):
        cx.fail(path, "must not be all zero", v)
    return out


def _transfer_function(cx, t: Any, path: str) -> DelayedTransferFunction:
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


def _measured_plant(cx, t: Mapping, path: str):
    """``frd = "file.csv", rhp_poles = n``: a measured plant (robust_phri.model.frd), path relative to the problem file."""
    t = cx.table(t, path, {"frd", "rhp_poles"})
    name = cx.string(t["frd"], f"{path}.frd")
    if t["rhp_poles"] is None:
        cx.fail(f"{path}.rhp_poles", "missing: frequency-response data cannot tell how many RHP poles the plant has")
    rhp = cx.record(f"{path}.rhp_poles", cx.number(t["rhp_poles"], f"{path}.rhp_poles", lo=0, hi=1000,
                                                   integer=True), False)
    file = cx.data_file(name, f"{path}.frd")
    try:
        return read_frd_csv(file, rhp)
    except ValueError as exc:
        cx.fail(f"{path}.frd", str(exc))


def _check_plant_response(cx, plant, grid: FrequencyGrid, transparency: TransparencySettings, path: str) -> None:
    """P finite and nonzero on the contour and on the cost grid; no RHP pole inside the indentation."""
    eps = float(grid.omega()[0])
    if not isinstance(plant, Plant):  # a measured plant: the data must cover every grid
        for what, s in (("robustness grid", 1j * grid.omega()), ("transparency grid", 1j * transparency.omega())):
            try:
                plant(s)
            except ValueError as exc:
                cx.fail(f"{path}.frd", f"does not cover the {what}: {exc}")
        return
    for name, tf in (("G", plant.G), ("H", plant.H)):
        poles = tf.poles()
        inside = (poles.real > 0) & (np.abs(poles) <= eps)
        if np.any(inside):
            cx.fail(f"{path}.{name}.den", f"has a right-half-plane pole at s = {complex(poles[inside][0]):.6g} inside "
                    f"the contour's indentation around s = 0 (radius {eps:.6g} rad/s = 2 pi robustness.f_min_hz), "
                    "where the stability test cannot count it", list(tf.den))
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
            cx.fail(path, f"P = G H is {state} at s = {complex(s[i]):.6g} rad/s on the {what}", complex(p[i]))
