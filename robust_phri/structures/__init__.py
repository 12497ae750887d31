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
from .ioac import IOAC

__all__ = [
    "AffineBasis",
    "Parameter",
    "Structure",
    "IOAC",
    "FOAC",
    "ENTRY_POINT_GROUP",
    "available_structures",
    "get_structure_class",
    "make_structure",
    "StructureLoadError",
]

ENTRY_POINT_GROUP = "robust_phri.structures"
_BUILTIN = {"ioac": IOAC, "foac": FOAC}


class StructureLoadError(LookupError):
    """A structure name that is unknown, or a plugin that failed to load."""


@lru_cache(maxsize=1)
def _discover() -> dict[str, object]:
    """Entry points of the group by name (cached; ``_discover.cache_clear()`` rescans)."""
    found: dict[str, object] = {}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(ep.name, ep)
    return found


def _load_entry_point(name: str, ep) -> type[Structure]:
    try:
        cls = ep.load()
    except Exception as exc:  # a broken plugin must not break the others
        raise StructureLoadError(f"structure plugin {name!r} ({ep.value}) failed to load: {type(exc).__name__}: {exc}") from exc
    if not (isinstance(cls, type) and issubclass(cls, Structure)):
        raise StructureLoadError(f"structure plugin {name!r} ({ep.value}) is not a robust_phri Structure subclass")
    return cls


def available_structures() -> dict[str, type[Structure] | StructureLoadError]:
    """All registered structures by name; a broken plugin maps to its load error.

    A plugin that fails to load is reported with a warning, and the others
    stay usable.
    """
    out: dict[str, type[Structure] | StructureLoadError] = dict(_BUILTIN)
    eps = _discover()
    for name, ep in sorted(eps.items()):
        if name in _BUILTIN and ep.value.startswith("robust_phri."):
            continue
        try:
            out[name] = _load_entry_point(name, ep)
        except StructureLoadError as exc:
            warnings.warn(str(exc), RuntimeWarning, stacklevel=2)
            out[name] = exc
    return out


def get_structure_class(name: str) -> type[Structure]:
    """The structure class registered as ``name``, or named ``"module:Class"``.

    Raises
    ------
    StructureLoadError
        Unknown name (the message lists the known ones) or a broken plugin.
    """
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except Exception as exc:
            raise StructureLoadError(f"structure {name!r} could not be imported: {type(exc).__name__}: {exc}") from exc
        if not (isinstance(cls, type) and issubclass(cls, Structure)):
            raise StructureLoadError(f"structure {name!r} is not a robust_phri Structure subclass")
        return cls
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
