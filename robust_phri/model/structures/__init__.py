"""Controller structures: the interface, the built-ins and plugin discovery.

Structures are found through the entry-point group ``robust_phri.structures``
(the built-ins are registered the same way in robust_phri's own pyproject),
or named directly as ``"package.module:ClassName"``.
"""

from __future__ import annotations

import importlib
import warnings
from functools import lru_cache
from importlib.metadata import entry_points

from .base import AffineBasis, Parameter, Structure
from .foac import FOAC
from .foac_free_alpha import FOACFreeAlpha
from .ioac import IOAC
from .msd import MassSpringDamper
from .msd_free_alpha import FractionalMSD, MSDFreeAlpha

__all__ = [
    "AffineBasis",
    "Parameter",
    "Structure",
    "IOAC",
    "FOAC",
    "FOACFreeAlpha",
    "MassSpringDamper",
    "MSDFreeAlpha",
    "FractionalMSD",
    "ENTRY_POINT_GROUP",
    "available_structures",
    "get_structure_class",
    "make_structure",
    "StructureLoadError",
]

ENTRY_POINT_GROUP = "robust_phri.structures"
#: Built-ins by name.  They are also registered as entry points (so that
#: ``importlib.metadata`` lists them), but are resolved here first: a plugin
#: cannot shadow a built-in name.
_BUILTIN: dict[str, type[Structure]] = {
    "ioac": IOAC,
    "foac": FOAC,
    "foac-free-alpha": FOACFreeAlpha,
    "msd": MassSpringDamper,
    "msd-free-alpha": MSDFreeAlpha,
    "fmsd": FractionalMSD,
}


class StructureLoadError(LookupError):
    """A structure name that is unknown, or a plugin that failed to load."""


@lru_cache(maxsize=1)
def _discover() -> dict[str, object]:
    """Plugin entry points of the group by name (cached; ``_discover.cache_clear()`` rescans).

    Only metadata is read here, no plugin is imported, so a broken plugin
    cannot break discovery.  The built-ins' own entry points are left out
    (they resolve through ``_BUILTIN``); a foreign entry point that uses a
    built-in name is ignored, and when two distributions register one
    plugin name the first found wins.  Both cases warn, once per discovery.
    """
    found: dict[str, object] = {}
    try:
        eps = entry_points(group=ENTRY_POINT_GROUP)
    except Exception as exc:  # corrupt metadata of some distribution: keep the built-ins usable
        warnings.warn(f"robust_phri: structure plugin discovery failed: {type(exc).__name__}: {exc}",
                      RuntimeWarning, stacklevel=2)
        return found
    for ep in eps:
        if ep.name in _BUILTIN:
            if not ep.value.startswith("robust_phri."):
                warnings.warn(
                    f"structure plugin {ep.name!r} ({ep.value}) is ignored: {ep.name!r} is a built-in structure",
                    RuntimeWarning,
                    stacklevel=2,
                )
            continue
        if ep.name in found:
            if found[ep.name].value != ep.value:
                warnings.warn(
                    f"structure plugin {ep.name!r} is registered twice ({found[ep.name].value} and {ep.value}); "
                    f"using {found[ep.name].value}",
                    RuntimeWarning,
                    stacklevel=2,
                )
            continue
        found[ep.name] = ep
    return found


def _check_class(cls, what: str) -> type[Structure]:
    if not (isinstance(cls, type) and issubclass(cls, Structure)):
        raise StructureLoadError(f"{what} is not a robust_phri Structure subclass (got {cls!r})")
    return cls


def _load_entry_point(name: str, ep) -> type[Structure]:
    try:
        cls = ep.load()
    except Exception as exc:  # a broken plugin must not break the others
        raise StructureLoadError(f"structure plugin {name!r} ({ep.value}) failed to load: {_import_why(exc)}") from exc
    return _check_class(cls, f"structure plugin {name!r} ({ep.value})")


def _import_why(exc: BaseException) -> str:
    """Why an import failed, in words (a user message names no exception class)."""
    if isinstance(exc, ModuleNotFoundError):
        return f"no module named {exc.name!r}" if exc.name else "module not found"
    if isinstance(exc, SyntaxError):
        return f"syntax error in {exc.filename} line {exc.lineno}"
    text = str(exc).splitlines()[0] if str(exc) else ""
    if isinstance(exc, AttributeError):
        return text or "no such attribute"
    return f"its import raised an error: {text}" if text else "its import raised an error"


def available_structures() -> dict[str, type[Structure] | StructureLoadError]:
    """All registered structures by name; a broken plugin maps to its load error.

    A plugin that fails to load is reported with a warning, and the others
    stay usable.  Built-in names cannot be taken over by a plugin.
    """
    out: dict[str, type[Structure] | StructureLoadError] = dict(_BUILTIN)
    for name, ep in sorted(_discover().items()):
        try:
            out[name] = _load_entry_point(name, ep)
        except StructureLoadError as exc:
            warnings.warn(str(exc), RuntimeWarning, stacklevel=2)
            out[name] = exc
    return out


def get_structure_class(name: str, *, trusted: bool = True) -> type[Structure]:
    """The structure class registered as ``name``, or named ``"module:Class"``.

    ``trusted=False`` (what an untrusted problem file passes) refuses
    ``"module:Class"`` before importing anything: only registered entry
    points are loaded.

    Raises
    ------
    StructureLoadError
        Unknown name (the message lists the known ones), a broken plugin, or
        ``module:Class`` when not trusted.
    """
    if ":" in name and not trusted:
        raise StructureLoadError(f"structure {name!r}: 'module:Class' imports code and needs the trusted opt-in "
                                 "(robust-phri --trusted, or load_problem(..., trusted=True))")
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            obj = importlib.import_module(module)
            # "pkg.mod:Outer.Inner", as in entry-point values
            for part in attr.split("."):
                obj = getattr(obj, part)
        except Exception as exc:
            raise StructureLoadError(f"structure {name!r} could not be imported: {_import_why(exc)}") from exc
        return _check_class(obj, f"structure {name!r}")
    if name in _BUILTIN:
        return _BUILTIN[name]
    eps = _discover()
    if name in eps:
        return _load_entry_point(name, eps[name])
    known = sorted(set(_BUILTIN) | set(eps))
    raise StructureLoadError(f"unknown structure {name!r}; known structures: {', '.join(known)}")


def make_structure(name: str, **settings) -> Structure:
    """Instantiate the structure ``name`` with its fixed settings (e.g. ``alpha``)."""
    cls = get_structure_class(name)
    try:
        return cls(**settings)
    except TypeError as exc:
        raise ValueError(f"structure {name!r}: bad settings {settings}: {exc}") from exc
