"""The identity of a scan's chunks: a digest of every value that changes a scan row.

Canonical and process-independent (no memory addresses, no hash-randomised
order, no file paths: the same data in another folder give the same
digest), so a chunk computed by one process, host or run can be recognised
by another.  No I/O: the digests are of values.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import types
from typing import Any

import numpy as np

__all__ = ["fingerprint_parts", "problem_fingerprint", "digest_parts", "hexdigest"]

#: Problem fields that do not change a scan row (names, texts, report and selection settings).
#: (``data_files`` holds paths: the data themselves are digested where they are used, e.g. in the plant.)
_NOT_IN_CHUNKS = frozenset({"name", "title", "source", "path", "raw", "scenario_descriptions", "simulation",
                            "structures", "selection_stiffness", "w_step", "settings", "defaulted", "trusted",
                            "data_files", "default_rules", "implementation",
                            "model_descriptions"})

#: Attributes of data-holding objects that only say where the data came from.
_LABELS = frozenset({"source", "path"})


def _digest(obj: Any, h, seen: set) -> None:
    """Feed a canonical, process-independent encoding of ``obj`` into the hash ``h``."""
    if obj is None or isinstance(obj, (bool, int, str)):
        h.update(f"{type(obj).__name__}:{obj!r};".encode())
    elif isinstance(obj, float):
        h.update(f"f:{obj.hex()};".encode())
    elif isinstance(obj, complex):
        h.update(f"c:{obj.real.hex()},{obj.imag.hex()};".encode())
    elif isinstance(obj, (np.ndarray, np.generic)):
        a = np.ascontiguousarray(obj)
        if a.dtype == object:
            h.update(f"O{a.shape};".encode())
            for x in a.ravel().tolist():
                _digest(x, h, seen)
        else:
            h.update(f"a:{a.dtype.str}{a.shape};".encode())
            h.update(a.tobytes())
    elif isinstance(obj, (list, tuple)):
        h.update(f"{type(obj).__name__}[{len(obj)}];".encode())
        for x in obj:
            _digest(x, h, seen)
    elif isinstance(obj, (set, frozenset)):
        # hash-randomised iteration order: sort the members' own digests
        parts = sorted(hexdigest(x) for x in obj)
        h.update(f"set{parts};".encode())
    elif isinstance(obj, dict) or hasattr(obj, "items") and hasattr(obj, "keys"):
        items = sorted(((str(k), v) for k, v in obj.items()), key=lambda kv: kv[0])
        h.update(f"map[{len(items)}];".encode())
        for k, v in items:
            _digest(k, h, seen)
            _digest(v, h, seen)
    elif isinstance(obj, (type, types.FunctionType, types.BuiltinFunctionType, types.MethodType)):
        h.update(f"T:{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', repr(obj))};".encode())
    else:
        if id(obj) in seen:
            h.update(b"cycle;")
            return
        seen.add(id(obj))
        cls = type(obj)
        h.update(f"O:{cls.__module__}.{cls.__qualname__};".encode())
        if dataclasses.is_dataclass(obj):
            state = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
        elif hasattr(obj, "__dict__"):
            state = vars(obj)
        elif hasattr(obj, "__slots__"):
            state = {k: getattr(obj, k) for k in cls.__slots__ if hasattr(obj, k)}
        else:
            text = repr(obj)
            state = {"repr": re.sub(r" at 0x[0-9a-fA-F]+", "", text)}  # no memory addresses
        # where the data came from is a label for messages, not data: the same
        # file contents in another folder give the same chunks
        _digest({k: v for k, v in state.items() if k not in _LABELS}, h, seen)


def hexdigest(obj: Any) -> str:
    """16 hex digits of the canonical digest of ``obj``."""
    h = hashlib.sha256()
    _digest(obj, h, set())
    return h.hexdigest()[:16]


def fingerprint_parts(problem, structure: str, chunk_size: int, n_rows: int) -> dict[str, str]:
    """Digest per part of what determines a chunk's content.

    The parts are every Problem field that changes a scan row (plant — for a
    measured plant its sampled data, i.e. the file's contents, not its path —
    scenarios, robustness, stability and transparency settings), the
    structure's spec and the chunking.  A chunk store that keeps chunks
    beyond this process adds the code that computed them
    (:func:`robust_phri.applications.checkpoint.code_digest`).
    """
    parts = {}
    for f in dataclasses.fields(problem):
        if f.name in _NOT_IN_CHUNKS:
            continue
        value = getattr(problem, f.name)
        # a field at its default (one plant model, C on it) leaves the digest of the problems
        # that had no such field: their chunks and stored results stay valid
        if f.default is not dataclasses.MISSING and value == f.default:
            continue
        if f.default_factory is not dataclasses.MISSING and value == f.default_factory():
            continue
        parts[f.name] = hexdigest(value)
    parts["structure"] = hexdigest(problem.structure(structure))
    parts["chunking"] = hexdigest((int(chunk_size), int(n_rows)))
    return parts


def problem_fingerprint(problem, structure: str, chunk_size: int, n_rows: int = 0) -> str:
    """One digest of :func:`fingerprint_parts` (resume refuses chunks of another scan)."""
    return digest_parts(fingerprint_parts(problem, structure, chunk_size, n_rows))


def digest_parts(parts: dict[str, str]) -> str:
    """One digest of a dict of part digests (the order of its keys does not matter)."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]
