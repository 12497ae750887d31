"""Command-line interface: a thin layer over the Python API.

Exit status: 0 success, 1 a computation failed, 2 bad usage or input.
Diagnostics go to stderr; ``--json`` output goes to stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import traceback
from pathlib import Path

import numpy as np

from .. import __version__
from .progress import ProgressBar
from ..methods.scan.runners import SCHEDULER_TIMEOUT_S, caused_by_interrupt
from .files import OutputPathError, check_output_dir
from ..methods.problem import MAX_MAGNITUDE, MIN_MAGNITUDE, ProblemError, load_problem
from ..methods.problem.parse import probe_points
from ..methods.metrics import names
from ..model.structures import StructureLoadError, available_structures

__all__ = ["main", "console_main"]


class UsageError(Exception):
    """Bad command-line input (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line (exit 2), not the usage block (subparsers inherit the class)."""

    def error(self, message: str):  # noqa: D102
        first = str(message).splitlines()[0] if str(message) else "invalid arguments"
        self.exit(2, f"robust-phri: error: {first}\n")


#: Set by the CLI's SIGINT handler: a Ctrl-C that library code swallowed (e.g. a KeyboardInterrupt
#: raised inside a numba kernel surfaces as a SystemError, which "one failure" handlers record) still ends the run.
_INTERRUPTED = False
#: The stdout of the running command: ``--json`` output goes here while sys.stdout points to stderr.
_STDOUT = None


def _on_sigint(signum, frame) -> None:
    global _INTERRUPTED
    _INTERRUPTED = True
    raise KeyboardInterrupt


def _check_interrupted() -> None:
    """Raise KeyboardInterrupt if Ctrl-C was pressed (and possibly swallowed) since the command started."""
    if _INTERRUPTED:
        raise KeyboardInterrupt


def _guard(bar):
    """A progress callback that ends the command on a swallowed Ctrl-C, then draws ``bar`` (may be None)."""
    def progress(done: int, total: int) -> None:
        _check_interrupted()
        if bar is not None:
            bar(done, total)

    progress.abort = getattr(bar, "abort", lambda: None)
    return progress


def _print_json(obj) -> None:
    """The command's one JSON document, on the command's real stdout."""
    print(json.dumps(obj), file=_STDOUT or sys.stdout)


def _quiet_imports():
    """Plugin and structure imports print to stderr: stdout carries only the command's output."""
    return contextlib.redirect_stdout(sys.stderr)


def _parse_params(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--param: expected NAME=VALUE, got {item!r}")
        try:
            v = float(value)
        except ValueError:
            raise UsageError(f"--param {name}: not a number: {value!r}") from None
        if not math.isfinite(v):
            raise UsageError(f"--param {name}: must be finite, got {value!r}")
        if abs(v) > MAX_MAGNITUDE or (v != 0 and abs(v) < MIN_MAGNITUDE):
            raise UsageError(f"--param {name}={value}: magnitude must be 0 or within [{MIN_MAGNITUDE:g}, "
                             f"{MAX_MAGNITUDE:g}] (the problem file's limit)")
        if name in out:
            raise UsageError(f"--param {name}: given twice ({name}={out[name]:g} and {item}); give each parameter once")
        out[name] = v
    return out


def _design_params(problem, structure: str, items: list[str]) -> dict[str, float]:
    """``--param`` values of one design of ``structure``, a value the structure rejects a usage error.

    Unknown or missing names are left to the API's own message.
    """
    params = _parse_params(items)
    spec = problem.structure(structure)
    if set(params) != set(spec.param_names):
        return params
    theta = np.array([[params[n] for n in spec.param_names]])
    given = ", ".join(f"--param {n}={params[n]:g}" for n in spec.param_names)
    try:
        # Z_c on the contour's probe points: where a structure checks its parameters' valid ranges
        with np.errstate(all="ignore"):
            z = np.asarray(spec.structure.impedance(probe_points(problem.robustness.grid), theta), dtype=complex)
    except ValueError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        names = [n for n in spec.param_names if n in msg] or list(spec.param_names)
        raise UsageError(", ".join(f"--param {n}={params[n]:g}" for n in names) + f": {msg}") from None
    if not np.all(np.isfinite(z) & (z != 0)):
        what = "zero" if np.all(np.isfinite(z)) else "not finite"
        raise UsageError(f"{given}: Z_c is {what} there (Y = 1/Z_c is undefined); choose other values")
    outside = [f"{p.name} = {params[p.name]:g} outside [{p.lower:g}, {p.upper:g}]" for p in spec.parameters
               if not p.lower <= params[p.name] <= p.upper]
    if outside:
        print(f"robust-phri: warning: {'; '.join(outside)} (the declared range of structure {spec.id!r}); "
              "the result is computed all the same", file=sys.stderr)
    return params


def _parse_levels(text: str) -> list[float]:
    """``--levels``: comma-separated robustness levels, each finite and > 0 [-]."""
    if not text.strip():
        raise UsageError("--levels: no level given (expected comma-separated numbers, e.g. 0.6,0.5)")
    levels = []
    for item in text.split(","):
        try:
            v = float(item)
        except ValueError:
            raise UsageError(f"--levels: not a number: {item.strip()!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise UsageError(f"--levels: each level must be finite and > 0, got {item.strip()}")
        levels.append(v)
    return levels


def _load(args):
    """The problem file; with ``--worst-case``, that ``robustness.worst_case`` instead of the file's."""
    with _quiet_imports():
        problem = load_problem(args.problem, trusted=args.trusted)
        wc = getattr(args, "worst_case", None)
        if wc:
            problem = problem.with_worst_case(wc)
        for sid in problem.structures:  # a lazily imported structure class prints now, to stderr
            problem.structure(sid)
    return problem


def _progress(args):
    return lambda label: _guard(None if args.quiet else ProgressBar(label))


def _fmt(x) -> str:
    if isinstance(x, float):
        return "nan" if not math.isfinite(x) else f"{x:.6g}"
    return str(x)


def cmd_structures(args) -> int:
    rows = []
    with _quiet_imports():
        found = available_structures()
    for name, cls in found.items():
        if isinstance(cls, Exception):
            rows.append({"name": name, "error": str(cls)})
            continue
        rows.append(
            {
                "name": name,
                "description": cls.description,
                "parameters": [{"name": p.name, "unit": p.unit, "lower": p.lower, "upper": p.upper, "step": p.step} for p in cls.parameters],
                "affine": cls.is_affine,
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2), file=_STDOUT or sys.stdout)
        return 0
    for r in rows:
        if "error" in r:
            print(f"{r['name']:<18} BROKEN: {r['error']}")
            continue
        params = ", ".join(f"{p['name']} [{p['unit']}]" for p in r["parameters"])
        print(f"{r['name']:<18} {r['description']}  ({params})")
    return 0


def cmd_evaluate(args) -> int:
    from ..methods.scan import evaluate

    problem = _load(args)
    params = _design_params(problem, args.structure, args.param)
    with np.errstate(all="ignore"):  # a design's numbers, not numpy's warnings: NaN where undefined
        result = evaluate(problem, args.structure, params)
        d = {**result.to_dict(), **_evaluate_details(problem, result)}
    if args.json:
        clean = lambda v: None if isinstance(v, float) and not math.isfinite(v) else v  # noqa: E731
        _print_json({k: clean(v) for k, v in d.items()})
        return 0
    print(f"structure          {d['structure']}")
    for k, v in d["params"].items():
        print(f"{k:<18} {_fmt(v)}")
    print(f"stable             {d[names.STABLE]}" + ("  (marginal)" if d[names.MARGINAL] else ""))
    print(f"vector_margin      {_fmt(result.vector_margin)}   conservative rho [-]")
    print(f"transparency_cost  {_fmt(result.transparency_cost)}   C [-]")
    for k, v in d.items():
        if k.startswith(names.STABLE_PREFIX):
            print(f"{k:<18} {v}")
    print(f"cutoff_hz          {_fmt(result.cutoff_hz)}   omega_c of T_disp at k_e = {problem.selection_stiffness:g} N/m [Hz]"
          + (f"  ({d['cutoff_note']})" if d.get("cutoff_note") else ""))
    if result.models is not None:
        print(f"worst_model        {result.worst_model}   (smallest rho; rho, stable and omega_c above are over "
              f"all {len(result.models)} models)")
        print(f"{'model':<18} {'stable':<7} {'vector_margin':>13} {'transparency_cost':>17} {'cutoff_hz':>9}")
        for m, x in result.models.items():
            print(f"{m:<18} {str(x[names.STABLE]):<7} {_fmt(x[names.VECTOR_MARGIN]):>13} "
                  f"{_fmt(x[names.TRANSPARENCY_COST]):>17} {_fmt(x[names.CUTOFF_HZ]):>9}")
    return 0


def _evaluate_details(problem, result) -> dict:
    """Per-scenario verdicts ``stable_<scenario>`` (I1) and why ``cutoff_hz`` is missing (``cutoff_note``)."""
    spec = problem.structure(result.structure)
    theta = np.array([[result.params[n] for n in spec.param_names]])
    ev = problem.evaluator(result.structure)
    out = {k: bool(v[0]) for k, v in ev.evaluate(theta).items() if k.startswith(names.STABLE_PREFIX)}
    k_e = problem.selection_stiffness
    out["cutoff_stiffness"] = k_e  # k_e of cutoff_hz [N/m], so the JSON reads on its own
    note = None
    if not math.isfinite(result.cutoff_hz):
        stable, undecided = ev.stable_at(theta, [[0.0, 0.0, k_e]], marginal=True)
        if undecided[0]:
            # not proved unstable: on or next to the stability boundary, or not decidable
            note = f"closed loop undecided (marginal) at k_e = {k_e:g} N/m"
        elif not stable[0]:
            note = f"closed loop unstable at k_e = {k_e:g} N/m"
        else:
            note = f"no 3 dB drop of T_disp on the robustness grid at k_e = {k_e:g} N/m"
    out["cutoff_note"] = note
    return out


def cmd_scan(args) -> int:
    """``scan``: grid scan of one structure into ``--out`` (locked while it runs).

    Exit 130 on Ctrl-C (finished chunks kept for ``--resume``); 1 when the
    grid has no stable design (``grid.parquet`` is written, the fronts are
    empty); 2 for bad arguments, a folder another scan holds, or chunks that
    ``--resume`` cannot use.
    """
    import time

    from ..methods.scan import runners as ex
    from . import checkpoint
    from ..methods.scan import scan

    def notice(msg: str) -> None:
        print(f"robust-phri: scan: {msg}", file=sys.stderr)

    _check_scan_arguments(args, ex)
    out = check_output_dir(args.out, field="--out")  # before any computation (exit 2)
    problem = _load(args)
    spec = problem.structure(args.structure)
    workers = args.workers
    cores = ex.available_cores()
    if args.scheduler is None and workers > cores and not args.allow_oversubscribe:
        notice(f"--workers {workers} capped at the {cores} available cores (add --allow-oversubscribe to run {workers})")
        workers = cores
    bar = _guard(None if args.quiet else ProgressBar(f"scan {spec.id}"))
    chunks = out / "chunks"
    made = _folders_to_make(out, chunks)  # removed again if the scheduler cannot be reached
    t0 = time.perf_counter()
    try:
        with checkpoint.OutputLock(out, notice, what=f"--out {out}"):
            store = checkpoint.ChunkFiles(chunks, resume=args.resume, notice=notice)
            table = scan(problem, spec.id, progress=bar, workers=workers, scheduler=args.scheduler,
                         store=store, chunk_size=args.chunk_size)
            dt = time.perf_counter() - t0
            paths, front = _write_scan(table, problem, spec, out)
            checkpoint.clear_chunks(chunks)
    except ex.ScanInterrupted as exc:
        bar.abort()
        notice(str(exc))
        return 130
    except (checkpoint.OutputLocked, checkpoint.ResumeError) as exc:
        raise UsageError(str(exc)) from None
    except ex.SchedulerError as exc:
        _remove_made(made, checkpoint.clear_chunks)
        notice(str(exc))
        return 1
    except BaseException as exc:
        if not caused_by_interrupt(exc):
            raise
        bar.abort()
        notice("interrupted" + ("; rerun with --resume" if chunks.exists() else ""))
        return 130
    n_stable = int(table[names.STABLE].sum())
    if not args.quiet:
        rho = (f" (rho {front[names.VECTOR_MARGIN].min():.4f}..{front[names.VECTOR_MARGIN].max():.4f})" if len(front) else "")
        print(f"{spec.id}: {len(table)} grid points, {n_stable} stable, {len(front)} on the grid front{rho}, "
              f"{dt:.1f} s", file=sys.stderr)
    for p in paths:
        print(p)
    if not len(front):
        notice(f"{spec.id}: no stable design among the {len(table)} grid points: the fronts are empty "
               f"({out / 'grid.parquet'} holds the evaluated grid)")
        return 1
    return 0


def _check_scan_arguments(args, runners) -> None:
    """``--workers``, ``--chunk-size`` and the form of ``--scheduler`` (usage errors, before anything is read)."""
    if args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    if args.chunk_size < 1:
        raise UsageError(f"--chunk-size: must be >= 1, got {args.chunk_size}")
    if args.scheduler is not None:
        try:
            runners.check_scheduler_address(args.scheduler)
        except ValueError as exc:
            raise UsageError(str(exc)) from None


def _write_scan(table, problem, spec, out: Path):
    """``grid.parquet`` (first: whatever happens to the fronts, it is kept), then the two fronts; (paths, grid front)."""
    import pandas as pd

    from ..methods.fronts.pareto import grid_front, weighted_sum_front
    from .files import write_csv, write_parquet

    paths = [write_parquet(table, out / "grid.parquet")]
    front = grid_front(table)
    if len(front):
        ws = weighted_sum_front(table, spec.param_names, problem.w_step)
    else:  # no stable design: empty fronts, a stated result
        ws = pd.DataFrame(columns=["w", *spec.param_names, names.TRANSPARENCY_COST, names.VECTOR_MARGIN,
                                   "cost_normalised", "margin_normalised"])
    paths += [write_csv(front, out / "front_grid.csv"), write_csv(ws, out / "front_weighted_sum.csv")]
    return paths, front


def _folders_to_make(out: Path, chunks: Path) -> list[Path]:
    """The folders a scan into ``out`` creates (absent now), outermost first, ``chunks`` last."""
    made, d = [], out
    while not d.exists() and d.parent != d:
        made.insert(0, d)
        d = d.parent
    return made + ([] if chunks.exists() else [chunks])


def _remove_made(made: list[Path], clear_chunks) -> None:
    """Remove the folders this run created (the chunk folder with only its own files, then empty folders).

    Never anything that existed before: ``made`` lists only folders absent at the start.
    """
    for d in reversed(made):  # the innermost first
        if d.name == "chunks":
            clear_chunks(d)
        try:
            d.rmdir()
        except OSError:  # not empty (or already gone): keep it
            pass


@contextlib.contextmanager
def _out_lock(out: Path, command: str):
    """The output-folder lock the scan takes, held by ``run``/``compare`` on ``--out`` (a second writer: exit 2)."""
    from .checkpoint import OutputLock, OutputLocked

    lock = OutputLock(out, lambda m: print(f"robust-phri: {command}: {m}", file=sys.stderr), what=f"--out {out}")
    try:
        lock.acquire()
    except OutputLocked as exc:
        raise UsageError(str(exc)) from None
    try:
        yield lock
    finally:
        lock.release()


def cmd_run(args) -> int:
    """``run``: grid baselines, then the report, into ``--out`` (locked while it runs)."""
    from .report import check_n_levels, validate_report_settings

    problem = _load(args)
    # every [report] setting and every file it names, and --n-levels, before any computation
    settings = None if args.no_report else validate_report_settings(problem)
    check_n_levels(problem, args.n_levels)
    out = Path(args.out) if args.out else Path("reports") / problem.name
    with _out_lock(out, "run"):
        return _run_locked(args, problem, settings, out)


def _run_locked(args, problem, settings, out: Path) -> int:
    """The body of ``run`` once ``out`` is locked."""
    import shlex

    from .report import build_report, outcome_messages
    from .report.stored import scan_recorder
    from .study import run_study

    # scans written to disk (and their fingerprints to results.json) before any report work
    summary = run_study(problem, out, _progress(args), on_scan=scan_recorder(out, problem))
    _check_interrupted()  # a Ctrl-C that a structure's failure handler recorded ends the run here
    if summary.done:  # a result: shown with --quiet too (it hides only the progress)
        print(summary.table().to_string(index=False), file=sys.stderr)
    print(out)
    for sid, msg in summary.failures.items():
        print(f"robust-phri: run: structure {sid} failed: {msg}", file=sys.stderr)
        if args.debug:
            print(summary.tracebacks[sid], file=sys.stderr)
    messages = [f"structure {sid}: no stable design on the grid (empty front)" for sid in summary.empty]
    if not args.no_report:
        words = ["robust-phri", "run", str(args.problem)] + (["--out", str(args.out)] if args.out else []) + (
            ["--worst-case", args.worst_case] if args.worst_case else []) + (
            ["--n-levels", str(args.n_levels)] if args.n_levels else []) + (["--trusted"] if args.trusted else [])
        comp = build_report(problem, out, baselines=summary.done, scan_failures=summary.failures, n_levels=args.n_levels,
                            progress_factory=_progress(args), command=shlex.join(words), settings=settings,
                            baselines_on_disk=True)
        _check_interrupted()
        print(comp.report_path)
        messages = outcome_messages(comp, scans=False)  # scan failures: printed above
    for m in messages:
        print(f"robust-phri: run: {m}", file=sys.stderr)
    return 0 if summary.ok and not messages else 1


def cmd_compare(args) -> int:
    import shlex

    from .report import build_report, check_n_levels, outcome_messages, validate_report_settings

    problem = _load(args)
    settings = validate_report_settings(problem)  # every [report] setting and file, before any computation
    check_n_levels(problem, args.n_levels)  # before the lock makes --out
    out = Path(args.out) if args.out else Path("reports") / problem.name
    words = ["robust-phri", "compare", str(args.problem), "--out", str(out)] + (
        ["--n-levels", str(args.n_levels)] if args.n_levels else []) + (["--trusted"] if args.trusted else [])
    with _out_lock(out, "compare"):
        comp = build_report(problem, out, n_levels=args.n_levels, progress_factory=_progress(args),
                            command=shlex.join(words), settings=settings, reuse=not args.recompute)
    _check_interrupted()
    for line in comp.reused:
        print(f"robust-phri: compare: {line}", file=sys.stderr)
    print(comp.report_path)
    messages = outcome_messages(comp)
    for m in messages:
        print(f"robust-phri: compare: {m}", file=sys.stderr)
    return 1 if messages else 0


def cmd_plot(args) -> int:
    """``plot``: C against ρ of front CSVs, one line each, into ``--out`` (format from its suffix)."""
    from .files import atomic_write
    from .report.figures import front_file_figure

    out = Path(args.out)
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in ("pdf", "svg", "png"):
        raise UsageError(f"--out: {args.out!r}: the suffix must be .pdf, .svg or .png")
    labels = args.label or []
    if labels and len(labels) != len(args.fronts):
        raise UsageError(f"--label: {len(labels)} labels for {len(args.fronts)} front files")
    fronts = {}
    for i, path in enumerate(args.fronts):
        fronts[labels[i] if labels else path] = _read_front(path)  # checked as select's FRONT
    fig = front_file_figure(fronts)
    atomic_write(out, lambda p: fig.savefig(p, format=fmt, dpi=200, **({"metadata": {"CreationDate": None}}
                                                                         if fmt == "pdf" else {})))
    print(out)
    return 0


#: Largest front CSV ``select`` reads [bytes] (as for FRD files: 64 MiB).
MAX_FRONT_BYTES = 64 * 2**20


def _numeric_columns(front, name, columns) -> None:
    """Make ``columns`` of ``front`` (those present) float, in place; text in one is bad input (exit 2).

    An empty cell is NaN (a failed level), not bad input.
    """
    import pandas as pd

    for col in [c for c in columns if c in front]:
        num = pd.to_numeric(front[col], errors="coerce")
        bad = num.isna() & front[col].notna()
        if bad.any():
            lab = bad[bad].index[0]  # the CSV's data row (read_csv numbers them from 0)
            raise UsageError(f"{name}: column {col!r}, row {lab + 1}: not a number (got {front[col].loc[lab]!r})")
        front[col] = num.astype(float)


def _check_designs(front, name, problem, sid: str) -> None:
    """Rows of ``front`` whose parameters give Z_c zero or undefined are not designs (exit 2 naming the row)."""
    spec = problem.structure(sid)
    theta = front[list(spec.param_names)].to_numpy(dtype=float)
    s = probe_points(problem.robustness.grid)
    rows = np.flatnonzero(np.all(np.isfinite(theta), axis=1))  # NaN rows are failed levels: left to select
    try:
        with np.errstate(all="ignore"):
            z = np.asarray(spec.structure.impedance(s, theta[rows]), dtype=complex).reshape(len(rows), -1)
        rows = rows[~np.all(np.isfinite(z) & (z != 0), axis=1)]  # only these are looked at one by one
    except ValueError:  # a row the structure rejects: find it below
        pass
    for i in rows:
        with np.errstate(all="ignore"):
            try:
                z = np.asarray(spec.structure.impedance(s, theta[i:i + 1]), dtype=complex)
                why = None if np.all(np.isfinite(z) & (z != 0)) else (
                    "Z_c is zero there" if np.all(np.isfinite(z)) else "Z_c is not finite there")
            except ValueError as exc:
                why = str(exc).splitlines()[0] if str(exc) else "rejected by the structure"
        if why:
            given = ", ".join(f"{n} = {theta[i, j]:g}" for j, n in enumerate(spec.param_names))
            raise UsageError(f"{name}: row {int(front.index[i]) + 1}, column {spec.param_names[0]!r}: not a design of "
                             f"{sid!r}: {why} (got {given})")


def _read_front(path):
    """``select``'s FRONT CSV: a regular file of at most MAX_FRONT_BYTES, with numeric metric and bool stability columns."""
    import io

    import pandas as pd

    from ..model.frd import read_regular_file
    from ..methods.fronts.selection import _bool_column

    try:
        # a device or FIFO is refused without reading (it would never end), a huge file by its size
        data = read_regular_file(path, MAX_FRONT_BYTES)
    except ValueError as exc:
        raise UsageError(f"FRONT: {exc}") from None
    try:
        front = pd.read_csv(io.BytesIO(data))
    except (ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        why = "no data" if isinstance(exc, pd.errors.EmptyDataError) else (
            "not UTF-8 text" if isinstance(exc, UnicodeDecodeError) else "not a CSV table")
        raise UsageError(f"FRONT: {path}: cannot be read as CSV: {why}") from None
    missing = [c for c in (names.TRANSPARENCY_COST, names.VECTOR_MARGIN) if c not in front]
    if missing:
        raise UsageError(f"{path}: missing column {missing[0]!r}")
    _numeric_columns(front, path, [names.TRANSPARENCY_COST, names.VECTOR_MARGIN, names.CUTOFF_HZ])
    for col in [c for c in front.columns if c == names.STABLE or str(c).startswith(names.STABLE_PREFIX)]:
        try:
            front[col] = _bool_column(front, col)
        except ValueError as exc:
            raise UsageError(f"{path}: {exc}") from None
    return front


def cmd_select(args) -> int:
    import pandas as pd

    from ..methods.fronts.selection import add_cutoff, add_stability, select_design

    front = _read_front(args.front)
    for name in ("rho_min", "cost_max", "cutoff_min_hz", "stiffness"):
        v = getattr(args, name)
        if v is not None and not math.isfinite(v):
            raise UsageError(f"--{name.replace('_', '-')}: must be finite, got {v!r}")
    if args.rho_min is not None and args.rho_min < 0:
        raise UsageError(f"--rho-min: must be >= 0, got {args.rho_min!r}")
    if args.stiffness is not None and not args.stiffness > 0:
        raise UsageError(f"--stiffness: must be > 0 N/m, got {args.stiffness!r}")
    if args.problem:
        with _quiet_imports():
            problem = load_problem(args.problem, trusted=args.trusted)
    else:
        problem = None
    if "structure" in front:
        groups = list(front.groupby("structure", sort=False))
    elif args.structure:
        groups = [(args.structure, front)]
    elif problem is not None and len(problem.structures) == 1:
        groups = [(next(iter(problem.structures)), front)]
    else:
        groups = [("", front)]
    need_cutoff = args.cutoff_min_hz is not None
    if need_cutoff and problem is None and names.CUTOFF_HZ not in front:
        raise UsageError("--cutoff-min-hz needs --problem (to compute omega_c) or a cutoff_hz column in the CSV")
    objective = "minimize_cost" if args.minimize else "maximize_margin"
    rows, failed = [], []
    for sid, fr in groups:
        fr = fr.copy()
        if problem is not None and sid:
            _numeric_columns(fr, args.front, problem.structure(sid).param_names)
        checked = problem is not None and sid and all(n in fr for n in problem.structure(sid).param_names)
        if checked:
            _check_designs(fr, args.front, problem, sid)
            # each stability scenario's verdict, beside the overall one
            with np.errstate(all="ignore"):
                fr = add_stability(fr, problem, sid)
        if problem is not None and need_cutoff:
            if not sid:
                raise UsageError(f"{args.front}: no structure column; name the structure with --structure")
            spec = problem.structure(sid)
            miss = [n for n in spec.param_names if n not in fr]
            if miss:
                raise UsageError(f"{args.front}: missing parameter column {miss[0]!r} of structure {sid!r}")
            k = args.stiffness if args.stiffness is not None else problem.selection_stiffness
            if not checked:
                _check_designs(fr, args.front, problem, sid)
            with np.errstate(all="ignore"):
                fr = add_cutoff(fr, problem, sid, k)
        k = args.stiffness if args.stiffness is not None else (problem.selection_stiffness if problem else None)
        sel = select_design(fr, cost_max=args.cost_max, rho_min=args.rho_min, cutoff_min_hz=args.cutoff_min_hz,
                            objective=objective, stiffness=k)
        if sel.ok:
            d = sel.design.to_dict()
            d = {"structure": sid or d.get("structure", ""), **{k: v for k, v in d.items() if k != "structure"}}
            rows.append(d)
        else:
            failed.append((sid, sel.message()))
    if args.json:
        clean = lambda v: None if isinstance(v, float) and not math.isfinite(v) else (v.item() if hasattr(v, "item") else v)  # noqa: E731
        _print_json({"selected": [{k: clean(v) for k, v in r.items()} for r in rows],
                     "infeasible": [{"structure": s, "message": m} for s, m in failed]})
    elif rows:
        print(pd.DataFrame(rows).to_string(index=False))
    for sid, msg in failed:
        print(f"robust-phri: select: {sid + ': ' if sid else ''}{msg}", file=sys.stderr)
    return 1 if failed else 0


def cmd_simulate(args) -> int:
    from .files import write_csv
    from ..methods.simulation import METRIC_UNITS, simulate

    problem = load_problem(args.problem, trusted=args.trusted)
    controller = None
    if args.implementation is not None:
        from .codegen import read_controller

        try:
            controller = read_controller(args.implementation, problem)
        except ValueError as exc:
            raise UsageError(f"--implementation {exc}") from None
        if args.structure is not None and args.structure != controller.structure:
            raise UsageError(f"--structure {args.structure}: {args.implementation} is of structure "
                             f"{controller.structure!r}")
        if args.param:
            raise UsageError(f"--param: the design is {args.implementation}'s (give no --param with --implementation)")
        res = simulate(problem, None, None, implementation=controller)
    else:
        if args.structure is None:
            raise UsageError("--structure: required (or --implementation controller.json)")
        res = simulate(problem, args.structure, _design_params(problem, args.structure, args.param))
    if args.out is not None:
        write_csv(res.data, Path(args.out) / "simulation.csv")
    m = {k: (None if not math.isfinite(v) else float(v)) for k, v in res.metrics.items()}
    if args.json:
        _print_json(m if controller is None else {**m, "implementation": res.implementation})
    else:
        if controller is not None:
            i = res.implementation
            print(f"implemented {res.structure} {res.params}: {i['method']} order {i['order']} at "
                  f"{i['rate_hz']:g} Hz (hold {i['hold']}, delay {i['delay_samples']})")
        for k, v in res.metrics.items():
            print(f"{k:<18} {_fmt(v)}   [{METRIC_UNITS[k]}]")
    if res.diverged:
        t_end = float(res.data["t"][res.data["x"].notna()].iloc[-1]) if res.data["x"].notna().any() else 0.0
        print(f"robust-phri: simulate: diverged (|x| > {res.settings.diverge_m:g} m) at t = {t_end:.4g} s", file=sys.stderr)
        return 1
    return 0


def cmd_implement(args) -> int:
    from .codegen import finite_json, write_implementation
    from ..methods.implementation.implement import implement, implementation_settings

    problem = load_problem(args.problem, trusted=args.trusted)
    params = _design_params(problem, args.structure, args.param)
    try:  # the settings and the structure's time-domain form, before any computation
        implementation_settings(problem, args.rate_hz, args.method, args.order)
        if not problem.structure(args.structure).structure.has_time_domain_form:
            raise ValueError(f"structure {args.structure!r} has no time-domain form (Z_c = m_F s^alpha + b_F + k_F/s)")
    except ValueError as exc:
        field, _, rest = str(exc).partition(": ")
        flag = f"--{field.replace('_', '-')}" if field in ("rate_hz", "method", "order") else field
        raise UsageError(f"implement: {flag}: {rest}") from None
    res = implement(problem, args.structure, params, rate_hz=args.rate_hz, method=args.method, order=args.order)
    if args.out is not None:
        write_implementation(res, args.out, problem.transparency.f_min_hz)
    v = res.verification
    if args.json:
        _print_json(finite_json(res.to_dict()))
    else:
        print(f"method {res.filter.method}, order {res.filter.order}, {res.filter.n_states} states "
              f"at {res.settings.rate_hz:g} Hz (hold {res.settings.hold}, delay {res.settings.delay_samples})")
        for label, d in (("ideal", v.ideal), ("implemented", v.implemented)):
            stab = " ".join(f"{k[len('stable_'):]}={'yes' if d[k] else 'NO'}" for k in d if k.startswith("stable_"))
            print(f"{label:<12} rho {_fmt(d[names.VECTOR_MARGIN])}  C {_fmt(d[names.TRANSPARENCY_COST])}  "
                  f"stable {'yes' if d[names.STABLE] else 'NO'} ({stab})")
        print(f"delta        rho {_fmt(v.delta_rho)}  C {_fmt(v.delta_cost)}  (tolerances "
              f"{res.settings.rho_tolerance:g}, {res.settings.cost_tolerance:g})")
    if not res.within:
        why = "unstable" if not v.stable else "outside the tolerances"
        hint = "the best of the candidates is shown" if res.tried else "try another --method/--order/--rate-hz"
        print(f"robust-phri: implement: the implemented loop is {why} ({hint})", file=sys.stderr)
    # an explicit method outside the tolerances is the user's choice; an unstable loop or a failed auto is not
    return 1 if not v.stable or (res.tried and not res.within) else 0


def cmd_front(args) -> int:
    from .files import write_csv
    from ..methods.problem import MAX_LEVELS

    if args.n_levels is not None and not args.n_levels > 0:
        raise UsageError(f"--n-levels: must be a positive integer, got {args.n_levels}")
    if args.n_levels is not None and args.n_levels > MAX_LEVELS:  # each level is an optimisation
        raise UsageError(f"--n-levels: must be at most {MAX_LEVELS}, got {args.n_levels}")
    if args.rho_min is not None and not (math.isfinite(args.rho_min) and args.rho_min > 0):
        raise UsageError(f"--rho-min: must be finite and > 0, got {args.rho_min!r}")
    if args.method != "epsilon":
        given = [o for o, v in (("--levels", args.levels), ("--n-levels", args.n_levels), ("--rho-min", args.rho_min))
                 if v is not None]
        if given:
            raise UsageError(f"{given[0]}: applies to --method epsilon only (the {args.method} front comes from "
                             "the grid scan and has no levels)")
    levels = _parse_levels(args.levels) if args.levels is not None else None
    problem = _load(args)
    spec = problem.structure(args.structure)
    bar = _guard(None if args.quiet else ProgressBar(f"front {spec.id}"))
    if args.method == "epsilon":
        from ..methods.epsilon import epsilon_front

        front = epsilon_front(problem, spec.id, levels=levels, n_levels=args.n_levels or 100, rho_min=args.rho_min,
                              progress=bar).to_frame()
    else:
        from ..methods.studies.baseline import baseline

        b = baseline(problem, spec.id, bar)
        front = b.front_grid if args.method == "grid" else b.front_weighted_sum
    _check_interrupted()  # a Ctrl-C a level's failure handler recorded: not a front
    write_csv(front, args.out)
    print(args.out)
    if "status" not in front:  # grid and weighted-sum fronts: every row is a design, none failed
        return 0
    from ..methods.epsilon import OK_STATUSES

    failed = front[~front["status"].isin(OK_STATUSES)]
    unreachable = failed[failed["status"] == "unreachable"]
    if len(unreachable):
        eps = ", ".join(f"{e:.6g}" for e in unreachable["epsilon"])
        print(f"robust-phri: front: level{'s' if len(unreachable) > 1 else ''} epsilon={eps} unreachable: above "
              f"the largest rho of {spec.id}, {front.attrs.get('rho_max', float('nan')):.6g} (its most robust "
              "design); not solved", file=sys.stderr)
    for row in failed[failed["status"] != "unreachable"].itertuples():
        print(f"robust-phri: front: level epsilon={row.epsilon:.6g} {row.status}", file=sys.stderr)
    note = front.attrs.get("coverage")
    if note:
        print(f"robust-phri: front: {note}", file=sys.stderr)
    return 1 if len(failed) else 0


def _design_arguments(s: argparse.ArgumentParser) -> None:
    """PROBLEM, --structure and repeated --param NAME=VALUE: one design of one structure."""
    s.add_argument("problem")
    s.add_argument("--structure", required=True)
    s.add_argument("--param", action="append", metavar="NAME=VALUE", help="a parameter value (repeat)")


def _worst_case_argument(s: argparse.ArgumentParser) -> None:
    """--worst-case corners|box, overriding the problem file's robustness.worst_case."""
    s.add_argument("--worst-case", choices=["corners", "box"], default=None,
                   help="override robustness.worst_case: corners (paper) or box (exact over the impedance box)")


def _global_arguments(p: argparse.ArgumentParser, default) -> None:
    """--debug and --trusted; on the main parser and every subcommand (accepted anywhere on the line)."""
    p.add_argument("--debug", action="store_true", default=default, help="show tracebacks")
    p.add_argument("--trusted", action="store_true", default=default,
                   help="trust the problem file: allow 'module:Class' structures (imports code) and data files "
                        "outside its folder")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every command (one declaration per option, so it reads as the CLI reference)."""
    p = _Parser(prog="robust-phri", description="Transparency-robustness design of pHRI admittance controllers.")
    p.add_argument("--version", action="version", version=f"robust-phri {__version__}")
    _global_arguments(p, False)
    common = _Parser(add_help=False)
    # SUPPRESS: a subcommand without the flag leaves the main parser's value alone
    _global_arguments(common, argparse.SUPPRESS)
    sub = p.add_subparsers(dest="command", required=True)
    _add = sub.add_parser
    sub.add_parser = lambda *a, **kw: _add(*a, parents=[common], **kw)  # type: ignore[method-assign]

    s = sub.add_parser("structures", help="list the available controller structures")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_structures)

    s = sub.add_parser("evaluate", help="stability, rho, C and cut-off of one design")
    _design_arguments(s)
    _worst_case_argument(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_evaluate)

    s = sub.add_parser("scan", help="grid scan of one structure, with its grid and weighted-sum fronts")
    s.add_argument("problem")
    s.add_argument("--structure", required=True)
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--workers", type=int, default=1,
                   help="local worker processes (default 1; at most the available cores unless --allow-oversubscribe)")
    s.add_argument("--allow-oversubscribe", action="store_true", help="run --workers N even when N exceeds the cores")
    s.add_argument("--scheduler", help="address of a Dask scheduler to run the chunks on (tcp://HOST:PORT; "
                   f"given up after {SCHEDULER_TIMEOUT_S:g} s without an answer)")
    s.add_argument("--resume", action="store_true",
                   help="reuse the finished chunks of an interrupted scan in OUT/chunks (without it: start afresh)")
    s.add_argument("--chunk-size", type=int, default=50_000, help="designs per chunk (default 50000)")
    _worst_case_argument(s)
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_scan)

    s = sub.add_parser("front", help="Pareto front of one structure (epsilon-constraint, grid or weighted sum)")
    s.add_argument("problem")
    s.add_argument("--structure", required=True)
    s.add_argument("--method", choices=["epsilon", "grid", "weighted-sum"], default="epsilon")
    s.add_argument("--out", required=True, help="output CSV")
    s.add_argument("--n-levels", type=int, default=None, help="number of epsilon levels (default 100)")
    s.add_argument("--levels", help="comma-separated epsilon levels instead of --n-levels")
    s.add_argument("--rho-min", type=float, default=None,
                   help="lowest epsilon level (default: the low end of the grid front, estimated)")
    _worst_case_argument(s)
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_front)

    s = sub.add_parser("run", help="the whole study of a problem file")
    s.add_argument("problem")
    s.add_argument("--out", help="output folder (default reports/<problem name>)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--no-report", action="store_true", help="only the grid baselines, no comparison report")
    _worst_case_argument(s)
    s.add_argument("--n-levels", type=int, default=None, help="epsilon levels per structure (default: problem's [report])")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("compare", help="comparison report (fronts, maps, selection, reproduction) of a problem")
    s.add_argument("problem")
    s.add_argument("--out", help="output folder (default reports/<problem name>)")
    s.add_argument("--n-levels", type=int, default=None, help="epsilon levels per structure (default: problem's [report])")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--recompute", action="store_true",
                   help="compute every scan, epsilon-front and study again (default: reuse those in --out of the "
                        "same problem)")
    s.set_defaults(func=cmd_compare)

    s = sub.add_parser("plot", help="draw one or more front CSVs (rho against C) into a figure")
    s.add_argument("fronts", nargs="+", help="front CSVs (front_epsilon.csv, front_grid.csv, ...)")
    s.add_argument("--out", required=True, help="figure file (.pdf, .svg or .png)")
    s.add_argument("--label", action="append", help="legend label of each CSV, in order (default: its path)")
    s.set_defaults(func=cmd_plot)

    s = sub.add_parser("select", help="select a design from a front CSV by constraints and an objective")
    s.add_argument("front", help="front CSV (front_grid.csv, front_epsilon.csv, ...)")
    s.add_argument("--problem", help="problem file (needed to compute omega_c for --cutoff-min-hz)")
    s.add_argument("--structure", help="structure id of the CSV's designs (when it has no structure column)")
    s.add_argument("--rho-min", type=float, help="lower bound on rho [-]")
    s.add_argument("--cost-max", type=float, help="upper bound on C [-]")
    s.add_argument("--cutoff-min-hz", type=float, help="lower bound on omega_c [Hz]")
    s.add_argument("--stiffness", type=float, help="environment stiffness k_e for omega_c [N/m] (default: problem's)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--maximize", choices=[names.VECTOR_MARGIN], help="maximise rho (default)")
    g.add_argument("--minimize", choices=[names.TRANSPARENCY_COST], help="minimise C")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_select)

    s = sub.add_parser("simulate", help="virtual experiment: the two-stage spring task in the time domain")
    s.add_argument("problem")
    s.add_argument("--structure", help="structure id (not needed with --implementation)")
    s.add_argument("--param", action="append", metavar="NAME=VALUE", help="a parameter value (repeat)")
    s.add_argument("--implementation", metavar="CONTROLLER_JSON",
                   help="run robust-phri implement's discrete controller at its rate instead of the continuous design")
    s.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    s.add_argument("--out", help="folder for the time series (simulation.csv)")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("implement", help="discrete controller at the robot's rate, verified in the loop")
    _design_arguments(s)
    s.add_argument("--rate-hz", type=float, help="control rate [Hz] (default: the problem's [implementation])")
    s.add_argument("--method", help="auto, zoh, tustin, backward_euler, euler, oustaloup, oustaloup_refined, grunwald, "
                   "cfe (Tustin) or cfe_al_alaoui")
    s.add_argument("--order", type=int, help="order: Oustaloup N, Grünwald-Letnikov memory taps, CFE n")
    s.add_argument("--out", help="folder for controller.json, frequency_response.csv, bode.png, controller.py/.h")
    s.add_argument("--json", action="store_true", help="print controller.json's content")
    s.set_defaults(func=cmd_implement)
    return p


#: Subcommands whose --out is a folder, and those whose --out is a file.
_OUT_FOLDER = {"run", "compare", "simulate", "implement"}
_OUT_FILE = {"front"}


def _check_outputs(args) -> None:
    """--out usable before any computation (files.check_output_dir): exit 2 with one line otherwise."""
    out = getattr(args, "out", None)
    if out is None:
        return
    if args.command in _OUT_FOLDER:
        check_output_dir(out)
    elif args.command in _OUT_FILE:
        if not str(out).strip():
            raise OutputPathError("--out: must name a file (got an empty path)")
        if Path(out).is_dir():
            raise OutputPathError(f"--out: {str(out)!r} is a folder; name the CSV file to write")
        parent = Path(out).parent
        if parent.exists() and not parent.is_dir():
            raise OutputPathError(f"--out: {str(parent)!r} is not a folder")
        if parent.exists():
            check_output_dir(parent)


def _failure_text(exc: BaseException) -> str | None:
    """The one-line message of a known failure (a ValueError with a message, an OSError), else None (a bug)."""
    if isinstance(exc, OSError):
        where = exc.filename if exc.filename is not None else None
        what = exc.strerror or (str(exc).splitlines()[0] if str(exc) else None)
        if what is None:
            return None
        return f"{where}: {what}" if where is not None else what
    if type(exc) is ValueError and str(exc).strip():  # our own code's ValueErrors state what is wrong
        return str(exc).strip().splitlines()[0]
    return None


def _run_command(args) -> int:
    """``args.func(args)``, with ``--json`` commands' stdout holding only their JSON document."""
    global _STDOUT
    _STDOUT = sys.stdout
    try:
        if getattr(args, "json", False):
            # anything else printed meanwhile (a plugin's import-time print) goes to stderr
            with contextlib.redirect_stdout(sys.stderr):
                return args.func(args)
        return args.func(args)
    finally:
        _STDOUT = None


def main(argv: list[str] | None = None) -> int:
    """Run the CLI with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    global _INTERRUPTED
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed its message
        return int(exc.code or 0)
    args.debug = getattr(args, "debug", False)
    args.trusted = getattr(args, "trusted", False)
    _INTERRUPTED = False
    previous = None
    # only over Python's own handler: an ignored SIGINT (a background job) stays ignored
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        try:
            previous = signal.signal(signal.SIGINT, _on_sigint)
        except ValueError:  # not the main thread: Ctrl-C is not ours to handle
            previous = None
    try:
        _check_outputs(args)
        rc = _run_command(args)
        if _INTERRUPTED and rc != 130:  # Ctrl-C swallowed by a failure handler: the result is not complete
            raise KeyboardInterrupt
        return rc
    except (ProblemError, StructureLoadError, UsageError, OutputPathError) as exc:
        if args.debug:
            traceback.print_exc()
        print(f"robust-phri: error: {exc}", file=sys.stderr)
        return 2
    except BaseException as exc:
        if args.debug:
            traceback.print_exc()
        if caused_by_interrupt(exc) or _INTERRUPTED:
            print(f"robust-phri: {args.command}: interrupted; results written so far are kept", file=sys.stderr)
            return 130
        if not isinstance(exc, Exception):  # SystemExit and the like: not ours
            raise
        text = _failure_text(exc)
        if text is not None:
            print(f"robust-phri: {args.command}: {text}", file=sys.stderr)
        else:  # an unexpected internal error (a bug): its class helps the report
            first = str(exc).splitlines()[0] if str(exc) else ""
            print(f"robust-phri: {args.command} failed: {type(exc).__name__}: {first}", file=sys.stderr)
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)


def console_main() -> None:
    sys.exit(main())


if __name__ == "__main__":  # python -m robust_phri.applications.cli
    console_main()
