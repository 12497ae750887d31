"""Checkpoints of a chunked scan on disk: chunk files, ``scan.json``, resume checks and the folder lock.

:class:`ChunkFiles` is the file-backed
:class:`~robust_phri.methods.scan.runners.ChunkStore` of ``scan --out`` and
of ``scan(..., store=ChunkFiles(folder))``:

* the folder is locked (:class:`OutputLock`): a second writer is refused
  with :class:`OutputLocked` naming the holder (pid, host, start time); the
  lock of a process that died is taken over with a notice;
* every finished chunk is written atomically as ``chunk_NNNNN.parquet``
  carrying, in its Parquet metadata, the scan's fingerprint (the identity
  the scan gives, :func:`robust_phri.methods.scan.fingerprint.fingerprint_parts`:
  the problem's values, the contents of its data files, the structure, the
  chunking; plus the robust_phri code and chunk layout, :func:`code_digest`)
  and its row range;
* a later run with ``resume=True`` reuses exactly the chunks whose
  fingerprint and range match; a torn, unreadable or foreign chunk is
  recomputed, with a one-line notice.  An interrupted scan so loses no
  finished chunk, and a resumed scan equals an uninterrupted one.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import socket
import sys
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..methods.scan.fingerprint import digest_parts
from .files import atomic_write, write_json

try:  # POSIX; elsewhere the lock falls back to an exclusive-create pid file
    import fcntl
except ImportError:  # pragma: no cover - not on Linux/macOS
    fcntl = None

__all__ = ["ChunkFiles", "OutputLock", "OutputLocked", "ResumeError", "ChunkNotice", "clear_chunks", "code_digest",
           "LOCK_NAME", "CHUNK_FORMAT"]

#: Name of the lock file in a locked output folder.
LOCK_NAME = ".robust-phri.lock"
#: Version of the chunk file layout (part of the fingerprint).
CHUNK_FORMAT = 2
#: Parquet metadata key of a chunk's identity.
_META_KEY = b"robust_phri.chunk"

#: Folders this process holds an OutputLock on (a folder inside one needs no lock of its own).
_HELD: set = set()


class ChunkNotice(UserWarning):
    """A chunk or lock event a user should know of (a torn chunk recomputed, a stale lock taken over)."""


class OutputLocked(RuntimeError):
    """Another live process writes into the folder (the message names it)."""


class ResumeError(ValueError):
    """``resume`` cannot use the chunk folder (another scan's chunks, an unreadable ``scan.json``)."""


def source_digest(floors: tuple[str, ...] = (".",), salt: str = "") -> str:
    """Digest of robust_phri's source files under ``floors`` (folders of the package; "." is all of it).

    Results computed by other code are not reused: the chunk files and the
    report's stored results are keyed by it.
    """
    h = hashlib.sha256(salt.encode())
    root = Path(__file__).resolve().parents[1]  # the robust_phri package
    for floor in floors:
        for p in sorted((root / floor).rglob("*.py")):
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def code_digest() -> str:
    """Digest of robust_phri's own source files and the chunk layout (chunks of other code are not reused)."""
    return source_digest(salt=f"chunk format {CHUNK_FORMAT}\0")


class ChunkFiles:
    """Finished chunks as files in ``folder``, locked while a scan runs (a chunk store).

    Parameters
    ----------
    folder : path
    resume : bool
        Reuse the chunks of this same scan already in ``folder`` (else they are removed).
    notice : callable, optional
        Called with one-line notices (a chunk recomputed, a stale lock taken
        over); default a :class:`ChunkNotice` warning.

    Raises (from :meth:`open`)
    --------------------------
    OutputLocked
        Another live process writes into ``folder``.
    ResumeError
        ``resume`` and ``folder`` holds another scan's chunks or an unreadable ``scan.json``.
    """

    def __init__(self, folder, *, resume: bool = False, notice: Callable[[str], None] | None = None) -> None:
        self.folder = Path(folder)
        self.resume = resume
        self.notice = notice or _warn
        self._lock: OutputLock | None = None
        self._fp = ""
        self._ranges: Sequence[tuple[int, int]] = ()

    def open(self, identity: dict[str, str], ranges: Sequence[tuple[int, int]]) -> list[dict | None]:
        """Lock the folder (unless a lock of this process covers it), check it and return the reusable chunks."""
        parts = {**identity, "code": code_digest()}
        self._fp, self._ranges = digest_parts(parts), list(ranges)
        cdir = self.folder
        # a chunk folder inside a folder this process has locked (scan --out) is covered by that lock
        covered = any(d in _HELD for d in (cdir.resolve(), *cdir.resolve().parents))
        self._lock = None if covered else OutputLock(cdir, self.notice)
        if self._lock is not None:
            self._lock.acquire()
        try:
            meta = {"fingerprint": self._fp, "chunks": len(ranges), "rows": ranges[-1][1] if ranges else 0,
                    "parts": parts}
            return _prepare_chunk_dir(cdir, meta, self.resume, ranges, self.notice)
        except BaseException:
            self.close()
            raise

    def save(self, k: int, result: dict[str, np.ndarray]) -> None:
        """Write chunk ``k`` atomically, with its identity."""
        a, b = self._ranges[k]
        _write_chunk(_chunk_path(self.folder, k), result, {"fingerprint": self._fp, "index": k, "start": a, "stop": b})

    def close(self) -> None:
        """Release the lock (the chunk files stay)."""
        if self._lock is not None:
            self._lock.release()
            self._lock = None


# ------------------------------------------------------------ lock
def _holder_text(h: dict) -> str:
    return f"pid {h.get('pid', '?')} on {h.get('host', '?')} since {h.get('started', '?')}"


class OutputLock:
    """Exclusive lock of an output folder, held by one live process.

    ``folder/.robust-phri.lock`` holds the holder's pid, host and start time;
    an ``flock`` on it proves the holder alive (the kernel drops it when the
    process dies, however it dies).  A lock file whose flock is free was left
    by a dead process: on this host it is taken over with a notice; from
    another host (a shared file system) it is refused, since that process
    cannot be checked from here.

    Parameters
    ----------
    folder : path
    notice : callable, optional
        Called with a one-line message on a takeover (default: a
        :class:`ChunkNotice` warning).
    what : str
        How the folder is named in messages (e.g. ``"--out out/ioac"``).
    """

    def __init__(self, folder, notice: Callable[[str], None] | None = None, what: str | None = None) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self.notice = notice or _warn
        self.what = what or str(self.folder)
        self._fd: int | None = None

    def __enter__(self) -> "OutputLock":
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()

    def _me(self) -> dict:
        return {"pid": os.getpid(), "host": socket.gethostname(),
                "started": datetime.now(timezone.utc).isoformat(timespec="seconds"),
                "command": " ".join(sys.argv)[:300]}

    def acquire(self) -> None:
        self.folder.mkdir(parents=True, exist_ok=True)
        if fcntl is None:  # pragma: no cover - not on POSIX
            return self._acquire_exclusive_create()
        for _ in range(20):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                holder = _read_holder(fd, wait=True)
                os.close(fd)
                if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise OutputLocked(f"{self.what} is in use by another robust-phri run: {_holder_text(holder)} "
                                       f"(wait for it, or write elsewhere)") from None
                raise
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # the holder released (and unlinked) it meanwhile: lock the current file
                os.close(fd)
                continue
            old = _read_holder(fd)
            if old:
                if old.get("host") != socket.gethostname():
                    os.close(fd)
                    raise OutputLocked(
                        f"{self.what} is locked by {_holder_text(old)}, which cannot be checked from this host; "
                        f"if no scan runs there, delete {self.path}")
                self.notice(f"{self.what}: taking over the stale lock of {_holder_text(old)} "
                            "(that process is gone)")
            os.ftruncate(fd, 0)
            os.pwrite(fd, (json.dumps(self._me()) + "\n").encode(), 0)
            os.fsync(fd)
            self._fd = fd
            _HELD.add(self.folder.resolve())
            return
        raise OutputLocked(f"{self.what}: cannot lock {self.path} (it keeps changing)")  # pragma: no cover

    def _acquire_exclusive_create(self) -> None:  # pragma: no cover - not on POSIX
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                old = json.loads(self.path.read_text() or "{}")
                if old.get("host") == socket.gethostname() and not _pid_alive(int(old.get("pid", -1))):
                    self.notice(f"{self.what}: taking over the stale lock of {_holder_text(old)}")
                    self.path.unlink(missing_ok=True)
                    continue
                raise OutputLocked(f"{self.what} is in use by another robust-phri run: {_holder_text(old)}") from None
            os.write(fd, (json.dumps(self._me()) + "\n").encode())
            self._fd = fd
            return
        raise OutputLocked(f"{self.what}: cannot lock {self.path}")

    def release(self) -> None:
        if self._fd is None:
            return
        _HELD.discard(self.folder.resolve())
        try:
            self.path.unlink(missing_ok=True)  # while still holding it: a waiter re-checks the inode
        finally:
            os.close(self._fd)
            self._fd = None


def _read_holder(fd: int, wait: bool = False) -> dict:
    """The holder record of an open lock file ({} when empty or unreadable)."""
    for _ in range(20 if wait else 1):  # the holder may be between truncating and writing
        try:
            text = os.pread(fd, 4096, 0).decode("utf-8", "replace")
            rec = json.loads(text) if text.strip() else {}
            if rec or not wait:
                return rec if isinstance(rec, dict) else {}
        except (OSError, ValueError):
            if not wait:
                return {}
        time.sleep(0.01)
    return {}


def _pid_alive(pid: int) -> bool:  # pragma: no cover - only the non-POSIX fallback
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return pid > 0


def _warn(message: str) -> None:
    warnings.warn(message, ChunkNotice, stacklevel=3)


# ------------------------------------------------------------ chunk files
def _chunk_path(cdir: Path, k: int) -> Path:
    return cdir / f"chunk_{k:05d}.parquet"


def _write_chunk(path: Path, r: dict, ident: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(pd.DataFrame(r), preserve_index=False)
    table = table.replace_schema_metadata({**(table.schema.metadata or {}), _META_KEY: json.dumps(ident).encode()})
    atomic_write(path, lambda p: pq.write_table(table, p))


def _read_chunk(path: Path, ident: dict) -> tuple[dict | None, str]:
    """The chunk's columns if it is this scan's chunk ``ident``; else None and why not."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
        meta = json.loads((table.schema.metadata or {}).get(_META_KEY, b"{}"))
    except Exception:  # torn or garbage file: any reader error means "recompute"
        return None, "unreadable (torn, or not a chunk file)"
    if meta != ident:
        return None, "of another scan" if meta.get("fingerprint") != ident["fingerprint"] else "misplaced"
    if table.num_rows != ident["stop"] - ident["start"]:  # pragma: no cover - fingerprinted, so only by hand
        return None, f"{table.num_rows} rows instead of {ident['stop'] - ident['start']}"
    df = table.to_pandas()
    return {c: df[c].to_numpy() for c in df.columns}, ""


def _unreadable_why(exc: Exception) -> str:
    """Why a file could not be read, in words (with the position where there is one), no class names."""
    if isinstance(exc, json.JSONDecodeError):
        return f"not valid JSON at line {exc.lineno} column {exc.colno}"
    if isinstance(exc, UnicodeDecodeError):
        return f"not UTF-8 text at byte {exc.start}"
    if isinstance(exc, IsADirectoryError):
        return "a folder, not a file"
    if isinstance(exc, OSError):
        return exc.strerror or "cannot be read"
    return str(exc).splitlines()[0] if str(exc) else "not a scan record"


def _prepare_chunk_dir(cdir: Path, meta: dict, resume: bool, ranges, notice) -> list[dict | None]:
    """Results of the reusable chunks in ``cdir`` (all None unless resuming); stamps ``scan.json``."""
    results: list[dict | None] = [None] * len(ranges)
    stamp = cdir / "scan.json"
    if resume and stamp.exists():  # without it (deleted) every chunk is judged by its own fingerprint
        try:
            old = json.loads(stamp.read_text())
            if not isinstance(old, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            raise ResumeError(f"--resume: {stamp} is unreadable ({_unreadable_why(exc)}); "
                              "rerun without --resume to start afresh") from None
        if old.get("fingerprint") != meta["fingerprint"]:
            old_parts = old.get("parts") if isinstance(old.get("parts"), dict) else {}
            changed = [k for k, v in meta["parts"].items() if old_parts.get(k) != v] or ["fingerprint"]
            raise ResumeError(f"--resume: {cdir} holds chunks of another scan ({', '.join(changed)} "
                              "differ); rerun without --resume to start afresh")
    if resume:
        for k, (a, b) in enumerate(ranges):
            p = _chunk_path(cdir, k)
            if p.exists():
                r, why = _read_chunk(p, {"fingerprint": meta["fingerprint"], "index": k, "start": a, "stop": b})
                if r is None:
                    notice(f"{p.name} is {why}; recomputing it")
                results[k] = r
        for p in sorted(cdir.glob("chunk_*.parquet")):  # beyond this scan's chunks: stale
            if not re.fullmatch(r"chunk_\d{5}\.parquet", p.name) or int(p.name[6:11]) >= len(ranges):
                p.unlink()
    else:
        for p in cdir.glob("chunk_*.parquet"):
            p.unlink()
    write_json(meta, stamp)
    return results



def clear_chunks(chunk_dir: str | Path) -> None:
    """Remove a finished scan's chunk files."""
    cdir = Path(chunk_dir)
    for p in cdir.glob("chunk_*.parquet"):
        p.unlink()
    (cdir / "scan.json").unlink(missing_ok=True)
    _remove_stale_lock(cdir)
    try:
        os.rmdir(cdir)
    except OSError:
        pass


def _remove_stale_lock(folder: Path) -> None:
    """Delete the lock file a killed process left in ``folder`` (none is removed that a live process holds)."""
    path = folder / LOCK_NAME
    if fcntl is None or folder.resolve() in _HELD or not path.exists():
        return
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        path.unlink(missing_ok=True)
    except OSError:
        pass
    finally:
        os.close(fd)
