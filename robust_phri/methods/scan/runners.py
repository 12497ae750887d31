"""Running a grid scan as independent chunks: serially, in local processes, or on Dask.

A scan's parameter grid is cut into fixed, ordered chunks.  Each chunk is a
task that needs only the :class:`~robust_phri.methods.problem.Problem` *value* (sent
pickled: every data file was read once, by the client, so a worker never
resolves a path against its own working directory), the structure id and
the chunk's row range.  Results are gathered in chunk order, so every way of
running gives the same table, bit for bit (see
:func:`robust_phri.methods.metrics.transparency_cost` on the fixed summation order).

With a ``chunk_dir``:

* the folder is locked (:class:`OutputLock`): a second writer is refused
  with :class:`OutputLocked` naming the holder (pid, host, start time); the
  lock of a process that died is taken over with a notice;
* every finished chunk is written atomically as ``chunk_NNNNN.parquet``
  carrying, in its Parquet metadata, the scan's fingerprint
  (:func:`problem_fingerprint`: the problem's values, the contents of its
  data files, the structure, the chunking and the robust_phri code) and its
  row range;
* a later run with ``resume=True`` reuses exactly the chunks whose
  fingerprint and range match; a torn, unreadable or foreign chunk is
  recomputed, with a one-line notice.  An interrupted scan so loses no
  finished chunk, and a resumed scan equals an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import json
import multiprocessing
import os
import re
import signal
import socket
import sys
import time
import types
import warnings
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pandas as pd

from ...applications.files import atomic_write, write_json

try:  # POSIX; elsewhere the lock falls back to an exclusive-create pid file
    import fcntl
except ImportError:  # pragma: no cover - not on Linux/macOS
    fcntl = None

__all__ = [
    "chunk_ranges", "run_chunks", "problem_fingerprint", "clear_chunks",
    "OutputLock", "OutputLocked", "ResumeError", "ScanInterrupted", "SchedulerError", "ChunkNotice",
    "check_scheduler_address", "available_cores", "LOCK_NAME", "SCHEDULER_TIMEOUT_S",
]

#: Name of the lock file in a locked output folder.
LOCK_NAME = ".robust-phri.lock"
#: Seconds to wait for a Dask scheduler to answer (a reachable one answers within a second or two).
SCHEDULER_TIMEOUT_S = 5.0
#: Version of the chunk file layout (part of the fingerprint).
CHUNK_FORMAT = 2
#: Parquet metadata key of a chunk's identity.
_META_KEY = b"robust_phri.chunk"
#: Problem fields that do not change a scan row (names, texts, report and selection settings).
#: (``data_files`` holds paths: the data themselves are digested where they are used, e.g. in the plant.)
_NOT_IN_CHUNKS = frozenset({"name", "title", "source", "path", "raw", "scenario_descriptions", "simulation",
                            "structures", "selection_stiffness", "w_step", "settings", "defaulted", "trusted",
                            "data_files", "default_rules"})

#: Attributes of data-holding objects that only say where the data came from.
_LABELS = frozenset({"source", "path"})

#: Folders this process holds an OutputLock on (a folder inside one needs no lock of its own).
_HELD: set = set()


class ChunkNotice(UserWarning):
    """A chunk or lock event a user should know of (a torn chunk recomputed, a stale lock taken over)."""


class OutputLocked(RuntimeError):
    """Another live process writes into the folder (the message names it)."""


class ResumeError(ValueError):
    """``resume`` cannot use the chunk folder (another scan's chunks, an unreadable ``scan.json``)."""


class SchedulerError(RuntimeError):
    """The Dask scheduler cannot be reached (or dask.distributed is missing)."""


class ScanInterrupted(KeyboardInterrupt):
    """Ctrl-C during a scan; ``done`` of ``total`` chunks are finished (and kept in the chunk folder)."""

    def __init__(self, done: int, total: int, kept: bool) -> None:
        self.done, self.total, self.kept = done, total, kept
        super().__init__(f"interrupted after {done} of {total} chunks"
                         + ("; rerun with --resume" if kept else ""))


def chunk_ranges(n: int, chunk_size: int) -> list[tuple[int, int]]:
    """Row ranges [start, stop) of ``n`` rows in chunks of ``chunk_size``."""
    if isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
    chunk_size = int(chunk_size)
    return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity, else the machine's count)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except (AttributeError, OSError):  # pragma: no cover - not on Linux
        return max(os.cpu_count() or 1, 1)


_ADDRESS = re.compile(
    r"(?:(?P<scheme>tcp|tls|ws|wss|ucx|inproc)://)?"
    r"(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.\-]*[A-Za-z0-9])?)"
    r"(?::(?P<port>[0-9]{1,5}))?(?P<path>/[A-Za-z0-9/\-]*)?")


def check_scheduler_address(address: str) -> str:
    """``address`` if it has the form of a Dask scheduler address (``tcp://host:8786``), else ValueError.

    Checked before connecting, so that a typo is a usage error, not a 20 s wait.
    """
    m = _ADDRESS.fullmatch(address.strip()) if isinstance(address, str) else None
    if m is None or (m["path"] and m["scheme"] != "inproc"):
        raise ValueError(f"--scheduler: not a scheduler address (expected tcp://HOST:PORT): {address!r}")
    if m["port"] is not None and not 1 <= int(m["port"]) <= 65535:
        raise ValueError(f"--scheduler: port must be 1..65535, got {m['port']} in {address!r}")
    return address.strip()


# ------------------------------------------------------------ fingerprint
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
        parts = sorted(_hexdigest(x) for x in obj)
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


def _hexdigest(obj: Any) -> str:
    h = hashlib.sha256()
    _digest(obj, h, set())
    return h.hexdigest()[:16]


def _code_digest() -> str:
    """Digest of robust_phri's own source files (chunks of other code are not reused)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def fingerprint_parts(problem, structure: str, chunk_size: int, n_rows: int) -> dict[str, str]:
    """Digest per part of what determines a chunk's content.

    The parts are every Problem field that changes a scan row (plant — for a
    measured plant its sampled data, i.e. the file's contents, not its path —
    scenarios, robustness, stability and transparency settings), the
    structure's spec, the chunking and robust_phri's code.
    """
    parts = {}
    for f in dataclasses.fields(problem):
        if f.name not in _NOT_IN_CHUNKS:
            parts[f.name] = _hexdigest(getattr(problem, f.name))
    parts["structure"] = _hexdigest(problem.structure(structure))
    parts["chunking"] = _hexdigest((CHUNK_FORMAT, int(chunk_size), int(n_rows)))
    parts["code"] = _code_digest()
    return parts


def problem_fingerprint(problem, structure: str, chunk_size: int, n_rows: int = 0) -> str:
    """One digest of :func:`fingerprint_parts` (resume refuses chunks of another scan)."""
    parts = fingerprint_parts(problem, structure, chunk_size, n_rows)
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


# ------------------------------------------------------------ tasks
def _init_worker() -> None:
    # Ctrl-C is the parent's to handle (it stops the pool): no traceback from every worker
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # each process gets one core: numba's own threads would oversubscribe (the
    # results do not depend on it: every kernel reduces per design, sequentially)
    try:
        import numba

        numba.set_num_threads(1)
    except Exception:  # pragma: no cover - numba is a dependency, this is belt and braces
        pass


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


# ------------------------------------------------------------ running
def run_chunks(
    task: Callable[..., dict[str, np.ndarray]],
    problem,
    structure: str,
    ranges: Sequence[tuple[int, int]],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    chunk_dir: str | Path | None = None,
    resume: bool = False,
    fingerprint: dict | None = None,
    progress: Callable[[int, int], None] | None = None,
    notice: Callable[[str], None] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Evaluate every chunk and return the results in chunk order.

    Parameters
    ----------
    task : callable
        ``task(problem, structure, start, stop, key)`` -> dict of arrays: the
        work of one chunk, a picklable module-level function (e.g.
        :func:`robust_phri.methods.scan.grid.evaluate_chunk`).
    problem : Problem
        Shipped as a value to the workers.
    structure : str
    ranges : list of (start, stop)
    workers : int
        Local processes (1: in this process).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); needs the
        ``robust_phri[dask]`` extra.
    chunk_dir : path, optional
        Where finished chunks are kept (locked while the scan runs).
    resume : bool
        Reuse chunks already in ``chunk_dir`` (written by the same scan).
    fingerprint : dict, optional
        :func:`fingerprint_parts` of the scan (computed when not given).
    progress : callable, optional
        ``progress(done_rows, total_rows)``.
    notice : callable, optional
        Called with one-line notices (a chunk recomputed, a stale lock taken
        over); default a :class:`ChunkNotice` warning.

    Raises
    ------
    ScanInterrupted
        On Ctrl-C (a KeyboardInterrupt); finished chunks are kept.
    OutputLocked, ResumeError, SchedulerError
    """
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    notice = notice or _warn
    total = ranges[-1][1] if ranges else 0
    if fingerprint is None:
        fingerprint = fingerprint_parts(problem, structure, (ranges[0][1] - ranges[0][0]) if ranges else 1, total)
    fp = hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode()).hexdigest()[:16]
    cdir = Path(chunk_dir) if chunk_dir is not None else None
    # a chunk folder inside a folder this process has locked (scan --out) is covered by that lock
    covered = cdir is not None and any(d in _HELD for d in (cdir.resolve(), *cdir.resolve().parents))
    lock = OutputLock(cdir, notice) if cdir is not None and not covered else None
    if lock is not None:
        lock.acquire()
    try:
        if cdir is not None:
            meta = {"fingerprint": fp, "chunks": len(ranges), "rows": total, "parts": fingerprint}
            results = _prepare_chunk_dir(cdir, meta, resume, ranges, notice)
        else:
            results = [None] * len(ranges)
        _run(task, problem, structure, ranges, results, fp, workers, scheduler, cdir, progress)
    finally:
        if lock is not None:
            lock.release()
    return results  # type: ignore[return-value]


def _run(task, problem, structure, ranges, results, fp, workers, scheduler, cdir, progress) -> None:
    total = ranges[-1][1] if ranges else 0
    done = sum(b - a for (a, b), r in zip(ranges, results) if r is not None)
    if progress:
        progress(done, total)
    todo = [k for k, r in enumerate(results) if r is None]

    def finish(k: int, r: dict) -> None:
        nonlocal done
        if cdir is not None:
            a, b = ranges[k]
            _write_chunk(_chunk_path(cdir, k), r, {"fingerprint": fp, "index": k, "start": a, "stop": b})
        results[k] = r
        done += ranges[k][1] - ranges[k][0]
        if progress:
            progress(done, total)

    try:
        if scheduler:
            _run_dask(task, problem, structure, ranges, todo, scheduler, fp, finish)
        elif workers > 1 and len(todo) > 1:
            _run_processes(task, problem, structure, ranges, todo, workers, fp, finish)
        else:
            for k in todo:
                finish(k, task(problem, structure, *ranges[k], fp))
    except BaseException as exc:
        # a Ctrl-C inside a numba kernel surfaces as a SystemError caused by the KeyboardInterrupt
        if not caused_by_interrupt(exc):
            raise
        raise ScanInterrupted(sum(r is not None for r in results), len(ranges), cdir is not None) from None


def caused_by_interrupt(exc: BaseException | None) -> bool:
    """``exc`` is a KeyboardInterrupt or was raised while handling / because of one."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


def _run_processes(task, problem, structure, ranges, todo, workers, fp, finish) -> None:
    # spawn, not fork: forking a process whose numba kernels started OpenMP threads aborts
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)), initializer=_init_worker, mp_context=ctx)
    try:
        futures = {k: pool.submit(task, problem, structure, *ranges[k], fp) for k in todo}
        for k in todo:  # in order: results are written and reported chunk by chunk
            finish(k, futures[k].result())
    except BaseException:
        # do not wait for the running chunks (minutes on a large grid): stop the workers
        pool.shutdown(wait=False, cancel_futures=True)
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(5)
        raise
    pool.shutdown(wait=True)


def _run_dask(task, problem, structure, ranges, todo, scheduler: str, fp, finish) -> None:
    try:
        from dask.distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the optional extra
        raise SchedulerError("--scheduler needs dask.distributed: pip install 'robust_phri[dask]'") from None
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerError(f"cannot reach the Dask scheduler at {scheduler} within {SCHEDULER_TIMEOUT_S:g} s: "
                             f"{msg}") from None
    with client:
        todo = list(todo)
        # the problem value once per worker, not once per task
        pf = client.scatter(problem, broadcast=True, hash=False)
        futs = [client.submit(task, pf, structure, *ranges[k], fp, pure=False) for k in todo]
        index = {f.key: k for f, k in zip(futs, todo)}
        for fut in as_completed(futs):
            finish(index[fut.key], fut.result())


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
