"""Field paths and one-line messages of problem files (shared by the problem and published-values readers)."""

from __future__ import annotations

import re
from typing import Any

import numpy as np

__all__ = ["SAFE_NAME", "TRUSTED_HINT", "key_text", "join_path", "short_repr", "toml_error"]

_PLAIN_KEY = re.compile(r"[A-Za-z0-9_.\-]+")
#: A name that becomes a file-name component: letters, digits, '_', '-', '.', not starting with '-' or '.'.
SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]{0,99}")
#: How to opt in to code and files outside the problem's folder (quoted by messages).
TRUSTED_HINT = "load it as trusted (robust-phri --trusted, or load_problem(..., trusted=True)) if you trust the file"


def key_text(k: Any) -> str:
    """A table key as a path component: bare when plain, quoted otherwise."""
    return k if isinstance(k, str) and _PLAIN_KEY.fullmatch(k) else repr(k)


def join_path(path: str, k: Any) -> str:
    """``path.k`` (``k`` alone at the top level), the key as :func:`key_text`."""
    return f"{path}.{key_text(k)}" if path else key_text(k)


def short_repr(v: Any, limit: int = 120) -> str:
    """repr of a value on one line, at most ``limit`` characters."""
    if isinstance(v, np.generic):
        v = v.item()  # a plain number, not np.float64(2.5)
    try:
        r = repr(v)
    except Exception:  # pragma: no cover - a value whose repr fails
        r = f"<{type(v).__name__}>"
    r = " ".join(r.split())
    return r if len(r) <= limit else r[: limit - 3] + "..."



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
