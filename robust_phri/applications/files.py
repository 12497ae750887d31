"""Writing results to disk: atomic (temporary file, then rename) and deterministic."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Callable

import pandas as pd

__all__ = ["atomic_write", "write_csv", "write_parquet", "write_text", "write_json", "write_figure",
           "OutputPathError", "check_output_dir", "safe_path"]


class OutputPathError(ValueError):
    """An output path that cannot be used (CLI exit 2); the message is one line."""


def check_output_dir(path: str | Path | None, field: str = "--out") -> Path:
    """``path`` as an output folder that exists or can be made, and is writable.

    Refused (:class:`OutputPathError`, one line naming ``field``): an empty
    path, an existing non-folder, a folder (or nearest existing parent) that is
    not writable, and a ``chunks`` entry inside it that is not a folder.  The
    folder itself is not created here.
    """
    if path is None or not str(path).strip():
        raise OutputPathError(f"{field}: must name a folder (got an empty path)")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise OutputPathError(f"{field}: {str(p)!r} exists and is not a folder")
    probe = p
    while not probe.exists():  # the nearest existing ancestor is where the folder would be made
        if probe.parent == probe:
            break
        probe = probe.parent
    if probe.exists() and not probe.is_dir():
        raise OutputPathError(f"{field}: {str(probe)!r} is not a folder, so {str(p)!r} cannot be made")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputPathError(f"{field}: {str(probe)!r} is not writable")
    chunks = p / "chunks"
    if chunks.exists() and not chunks.is_dir():
        raise OutputPathError(f"{field}: {str(chunks)!r} exists and is not a folder (scan chunks go there)")
    return p


def safe_path(root: str | Path, *parts: str) -> Path:
    """``root / parts...``, refused (:class:`OutputPathError`) when the result leaves ``root``.

    Symbolic links are resolved for the check; the returned path is the
    unresolved join.
    """
    root = Path(root)
    out = root.joinpath(*[str(p) for p in parts])
    for part in parts:
        if not str(part) or Path(str(part)).is_absolute():
            raise OutputPathError(f"output path component {str(part)!r} under {str(root)!r} must be a relative name")
    base = root.resolve()
    target = out.resolve()
    if target != base and base not in target.parents:
        raise OutputPathError(f"output path {str(out)!r} leaves its output folder {str(root)!r}")
    return out


def atomic_write(path: str | Path, write: Callable[[Path], None]) -> Path:
    """Call ``write(tmp_path)`` then rename onto ``path``: readers see the old or the new file, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)  # mkstemp's 0600 would make results unreadable to others
        _fsync(tmp)  # the content is on disk before the name points to it (survives a crash, not only a kill)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync(path.parent)
    return path


def _remove_stale_temporaries(path: Path) -> None:
    """Delete temporaries of ``path`` left by a killed writer (its pid is in the name and gone)."""
    for tmp in path.parent.glob(f".{path.name}.*.tmp"):
        pid = tmp.name[len(path.name) + 2 :].split(".", 1)[0]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
        except OSError:  # alive but not ours: leave it
            pass


def _fsync(path) -> None:
    """Flush a file's (or a folder's) data to disk; a no-op where the OS does not allow it."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_csv(df: pd.DataFrame, path: str | Path) -> Path:
    """CSV with shortest round-trip floats and '\\n' line ends (byte-identical across runs)."""
    return atomic_write(path, lambda p: df.to_csv(p, index=False, lineterminator="\n"))


def write_parquet(df: pd.DataFrame, path: str | Path) -> Path:
    """Parquet (pyarrow engine)."""
    return atomic_write(path, lambda p: df.to_parquet(p, index=False))


def write_text(text: str, path: str | Path) -> Path:
    return atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json(obj, path: str | Path) -> Path:
    return write_text(json.dumps(obj, indent=2, sort_keys=False) + "\n", path)


def write_figure(fig, path: str | Path, dpi: int = 110) -> Path:
    """A matplotlib figure as PNG, atomically."""
    return atomic_write(path, lambda p: fig.savefig(p, format="png", dpi=dpi))
