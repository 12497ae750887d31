"""CLI contract under adversarial input (issue 14 follow-up, adversarial suite round 14).

Bad input: exit 2 and one stderr line naming the option or field and the
value, no traceback, no exception class name.  A computation failure: exit
1 and one line.  Ctrl-C: exit 130 and one line, files already written kept.
Each test runs on a reduced grid (seconds).
"""

from __future__ import annotations

import json
import os
import re
import socket
import sys
import warnings
from types import SimpleNamespace

import pandas as pd
import pytest

import robust_phri.methods.scan.grid as scan_grid
import robust_phri.applications.checkpoint as checkpoint
import robust_phri.methods.scan.runners as executor
from robust_phri.applications import cli
from robust_phri.applications.cli import main

from conftest import paper_dict
from test_adversarial import _write
from test_scan_reliability import lock_held_elsewhere

#: What a user message must not contain: exception class names, tracebacks, numpy warnings.
EXC_NAME = re.compile(r"\b[A-Z][A-Za-z]*(Error|Exception|Warning|Invalid)\b|Traceback")


def _problem(tmp_path, structures=("ioac",), m=(0.2, 100.0, 10.0), b=(0.001, 500.0, 50.0), name="p"):
    """A one- (or few-) structure copy of the paper problem on a coarse grid, no report, no simulation."""
    d = paper_dict()
    d.pop("simulation")
    d.pop("report")
    d["structures"] = {k: d["structures"][k] for k in structures}
    for st in d["structures"].values():
        st["m_F"] = {"lower": m[0], "upper": m[1], "step": m[2]}
        st["b_F"] = {"lower": b[0], "upper": b[1], "step": b[2]}
    return _write(tmp_path / f"{name}.toml", d)


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert not EXC_NAME.search(lines[0]), lines[0]
    return lines[0]


@pytest.fixture()
def pb(tmp_path):
    return _problem(tmp_path)


@pytest.fixture()
def front_csv(pb, tmp_path, capsys):
    out = tmp_path / "front.csv"
    assert main(["front", str(pb), "--structure", "ioac", "--method", "grid", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    return out


# ------------------------------------------------------------ 1. grid / weighted-sum fronts
@pytest.mark.parametrize("method", ["grid", "weighted-sum"])
def test_front_grid_and_weighted_sum_exit_0(pb, tmp_path, capsys, method):
    out = tmp_path / "f.csv"
    assert main(["front", str(pb), "--structure", "ioac", "--method", method, "--out", str(out), "--quiet"]) == 0
    io = capsys.readouterr()
    assert io.out.strip() == str(out) and io.err == ""
    assert len(pd.read_csv(out)) > 0


# ------------------------------------------------------------ 2, 3. Ctrl-C
def _interrupt_in_kernel(*_a, **_k):
    """What numba makes of a Ctrl-C inside a kernel: a SystemError caused by the KeyboardInterrupt."""
    try:
        raise KeyboardInterrupt
    except KeyboardInterrupt as ki:
        raise SystemError("CPUDispatcher(<function affine_contour_metrics>) returned a result with an exception set") from ki


def test_ctrl_c_inside_a_kernel_during_a_serial_scan(pb, tmp_path, monkeypatch, capsys):
    calls = []
    real = scan_grid.evaluate_chunk

    def chunk(*a, **k):
        calls.append(1)
        return real(*a, **k) if len(calls) < 3 else _interrupt_in_kernel()

    monkeypatch.setattr(scan_grid, "evaluate_chunk", chunk)
    out = tmp_path / "o"
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--chunk-size", "20", "--workers", "1", "--quiet"]
    assert main(argv) == 130
    assert one_line(capsys.readouterr().err) == "robust-phri: scan: interrupted after 2 of 5 chunks; rerun with --resume"
    assert len(list((out / "chunks").glob("chunk_*.parquet"))) == 2


def test_ctrl_c_during_run_one_line_and_written_files_kept(tmp_path, monkeypatch, capsys):
    import robust_phri.methods.studies.baseline as study

    pb = _problem(tmp_path, structures=("ioac", "foac-0.4"))
    real = study.scan

    def scan(problem, sid, **kw):
        if sid == "foac-0.4":
            raise executor.ScanInterrupted(1, 3, False)
        return real(problem, sid, **kw)

    monkeypatch.setattr(study, "scan", scan)
    out = tmp_path / "r"
    assert main(["run", str(pb), "--out", str(out), "--quiet", "--no-report"]) == 130
    assert one_line(capsys.readouterr().err) == "robust-phri: run: interrupted; results written so far are kept"
    assert len(pd.read_parquet(out / "ioac" / "grid.parquet")) > 0
    assert not (out / checkpoint.LOCK_NAME).exists()


@pytest.mark.parametrize("swallowed", [False, True])
def test_ctrl_c_during_front(pb, tmp_path, monkeypatch, capsys, swallowed):
    import robust_phri.methods.epsilon as epsilon

    def front(*a, **k):
        try:
            cli._on_sigint(2, None)  # the CLI's own SIGINT handler, as the signal would run it
        except KeyboardInterrupt:
            if swallowed:  # a level's failure handler recorded the SystemError numba made of it
                return SimpleNamespace(to_frame=lambda: pd.DataFrame({"epsilon": [0.5], "status": ["failed"]}))
            _interrupt_in_kernel()

    monkeypatch.setattr(epsilon, "epsilon_front", front)
    out = tmp_path / "f.csv"
    assert main(["front", str(pb), "--structure", "ioac", "--levels", "0.5", "--out", str(out), "--quiet"]) == 130
    assert one_line(capsys.readouterr().err) == "robust-phri: front: interrupted; results written so far are kept"
    assert not out.exists()


# ------------------------------------------------------------ 4, 5, 6. select
@pytest.mark.skipif(not os.path.exists("/dev/zero"), reason="no /dev/zero")
def test_select_device_and_fifo_refused(tmp_path, capsys):
    fifo = tmp_path / "f.csv"
    os.mkfifo(fifo)
    for path in ("/dev/zero", str(fifo)):
        assert main(["select", path, "--rho-min", "0.5"]) == 2
        line = one_line(capsys.readouterr().err)
        assert "not a regular file" in line and path in line


@pytest.mark.parametrize("col,with_problem", [("m_F", True), ("cutoff_hz", False)])
def test_select_text_in_a_numeric_column(front_csv, pb, tmp_path, capsys, col, with_problem):
    df = pd.read_csv(front_csv)
    if col not in df:
        df[col] = 2.5
    df[col] = df[col].astype(object)
    df.loc[1, col] = "some text"
    bad = tmp_path / "bad.csv"
    df.to_csv(bad, index=False)
    extra = ["--problem", str(pb), "--structure", "ioac"] if with_problem else []
    assert main(["select", str(bad), "--rho-min", "0.5", "--cutoff-min-hz", "2.3", "--json", *extra]) == 2
    line = one_line(capsys.readouterr().err)
    assert f"column {col!r}, row 2: not a number (got 'some text')" in line, line


def test_select_zero_impedance_rows_are_not_designs(front_csv, pb, tmp_path, capsys):
    df = pd.read_csv(front_csv)
    df["m_F"], df["b_F"] = 0.0, 0.0
    bad = tmp_path / "zero.csv"
    df.to_csv(bad, index=False)
    argv = ["select", str(bad), "--problem", str(pb), "--structure", "ioac", "--rho-min", "0.5",
            "--cutoff-min-hz", "2.3", "--json"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no numpy RuntimeWarning either
        assert main(argv) == 2
    io = capsys.readouterr()
    line = one_line(io.err)
    assert "row 1" in line and "'m_F'" in line and "Z_c is zero" in line and "m_F = 0, b_F = 0" in line, line
    assert io.out == ""


# ------------------------------------------------------------ 7. Z_c = 0 inside the grid
def test_zero_impedance_grid_point_no_warning_no_failure(tmp_path, capsys):
    pb = _problem(tmp_path, structures=("ioac", "foac-0.4"), m=(-2.0, 2.0, 1.0), b=(-20.0, 20.0, 10.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rc = main(["run", str(pb), "--out", str(tmp_path / "r"), "--quiet", "--no-report"])
    err = capsys.readouterr().err
    assert not EXC_NAME.search(err), err
    assert rc == 1 and "failed" not in err  # every structure scanned (no stable design: a result)
    grid = pd.read_parquet(tmp_path / "r" / "foac-0.4" / "grid.parquet")
    zero = grid[(grid["m_F"] == 0) & (grid["b_F"] == 0)]
    assert len(zero) == 1 and not zero["stable"].iloc[0]


# ------------------------------------------------------------ 8. argparse errors
@pytest.mark.parametrize("argv,line", [
    (["scan", "P", "--structure", "ioac", "--out", "o", "--workers", "abc"],
     "robust-phri: error: argument --workers: invalid int value: 'abc'"),
    (["front", "P", "--structure", "ioac", "--out", "f.csv", "--n-levels", "abc"],
     "robust-phri: error: argument --n-levels: invalid int value: 'abc'"),
    (["evaluate", "P", "--structure", "ioac", "--worst-case", "nope"],
     "robust-phri: error: argument --worst-case: invalid choice: 'nope' (choose from 'corners', 'box')"),
    (["nosuchcommand"], None),
])
def test_argparse_errors_are_one_line(argv, line, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("robust-phri: error: ")
    if line:
        assert err.strip() == line


# ------------------------------------------------------------ 9. no exception class names
@pytest.mark.parametrize("kind", ["json", "binary", "dir"])
def test_unreadable_scan_json_named_in_words(pb, tmp_path, capsys, kind):
    out = tmp_path / "o"
    chunks = out / "chunks"
    chunks.mkdir(parents=True)
    stamp = chunks / "scan.json"
    if kind == "json":
        stamp.write_text("{not json SECRET")
    elif kind == "binary":
        stamp.write_bytes(b"\xff\xfe\x00garbage")
    else:
        stamp.mkdir()
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--resume"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "scan.json is unreadable" in line and "SECRET" not in line
    assert {"json": "line 1 column 2", "binary": "byte 0", "dir": "a folder"}[kind] in line, line


def test_torn_chunk_notice_in_words(pb, tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--chunk-size", "20", "--quiet"]
    chunks = out / "chunks"
    # a first, interrupted scan leaves its chunks; then one is torn
    calls = []
    real = scan_grid.evaluate_chunk

    def chunk(*a, **k):
        calls.append(1)
        if len(calls) > 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    import unittest.mock as mock

    with mock.patch.object(scan_grid, "evaluate_chunk", chunk):
        assert main(argv) == 130
    capsys.readouterr()
    first = chunks / "chunk_00000.parquet"
    first.write_bytes(first.read_bytes()[:100])
    assert main([*argv, "--resume"]) == 0
    notes = [ln for ln in capsys.readouterr().err.splitlines() if first.name in ln]
    assert notes == [f"robust-phri: scan: {first.name} is unreadable (torn, or not a chunk file); recomputing it"]


def test_computation_failures_without_class_names(pb, tmp_path, monkeypatch, capsys):
    import robust_phri.methods.epsilon as epsilon

    def no_start(*a, **k):
        raise ValueError("structure 'ioac': no stable design on the start grid")

    monkeypatch.setattr(epsilon, "epsilon_front", no_start)
    argv = ["front", str(pb), "--structure", "ioac", "--levels", "0.5", "--out", str(tmp_path / "f.csv"), "--quiet"]
    assert main(argv) == 1
    assert one_line(capsys.readouterr().err) == "robust-phri: front: structure 'ioac': no stable design on the start grid"

    def bug(*a, **k):  # an unexpected internal error keeps its class: it is a bug to report
        raise KeyError("status")

    monkeypatch.setattr(epsilon, "epsilon_front", bug)
    assert main(argv) == 1
    assert capsys.readouterr().err.strip() == "robust-phri: front failed: KeyError: 'status'"


def test_missing_trusted_module_in_words(tmp_path, capsys):
    d = paper_dict()
    d.pop("simulation")
    d.pop("report")
    d["structures"] = {"x": {"type": "no_such_module_rp:Thing", "m_F": {"lower": 1.0, "upper": 2.0, "step": 1.0},
                             "b_F": {"lower": 1.0, "upper": 2.0, "step": 1.0}}}
    pb = _write(tmp_path / "m.toml", d)
    assert main(["--trusted", "evaluate", str(pb), "--structure", "x", "--param", "m_F=1", "--param", "b_F=1"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "no module named 'no_such_module_rp'" in line, line


# ------------------------------------------------------------ 10. --json stdout is one document
def test_trusted_plugin_print_goes_to_stderr(tmp_path, monkeypatch, capsys):
    (tmp_path / "noisy_rp_struct.py").write_text(
        "print('NOISY IMPORT')\nfrom robust_phri.model.structures.ioac import IOAC\n\n\nclass Noisy(IOAC):\n    pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "noisy_rp_struct", raising=False)
    d = paper_dict()
    d.pop("simulation")
    d.pop("report")
    d["structures"] = {"noisy": {"type": "noisy_rp_struct:Noisy", "m_F": {"lower": 0.2, "upper": 40.0, "step": 10.0},
                                 "b_F": {"lower": 0.001, "upper": 400.0, "step": 50.0}}}
    pb = _write(tmp_path / "n.toml", d)
    assert main(["--trusted", "evaluate", str(pb), "--structure", "noisy", "--param", "m_F=3.2", "--param", "b_F=90",
                 "--json"]) == 0
    io = capsys.readouterr()
    assert json.loads(io.out)["structure"] == "noisy"
    assert "NOISY IMPORT" in io.err


# ------------------------------------------------------------ 11. unreachable scheduler
def test_unreachable_scheduler_leaves_no_debris(pb, tmp_path, monkeypatch, capsys):
    pytest.importorskip("dask.distributed")
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert executor.SCHEDULER_TIMEOUT_S <= 5
    monkeypatch.setattr(executor, "SCHEDULER_TIMEOUT_S", 1.0)
    fresh = tmp_path / "new" / "o"
    kept = tmp_path / "kept"
    (kept / "chunks").mkdir(parents=True)
    (kept / "mine.txt").write_text("data")
    for out in (fresh, kept):
        argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--scheduler", f"tcp://127.0.0.1:{port}"]
        assert main(argv) == 1
        assert "cannot reach the Dask scheduler" in one_line(capsys.readouterr().err)
    assert not (tmp_path / "new").exists()  # the folders this run made are gone
    assert (kept / "mine.txt").read_text() == "data" and (kept / "chunks").is_dir()  # what existed stays


# ------------------------------------------------------------ 12. run / compare lock their --out
@pytest.mark.parametrize("command", ["run", "compare"])
def test_run_and_compare_refuse_a_locked_out(pb, tmp_path, capsys, command):
    out = tmp_path / "out"
    argv = [command, str(pb), "--out", str(out), "--quiet"] + (["--no-report"] if command == "run" else [])
    with lock_held_elsewhere(out) as pid:
        assert main(argv) == 2
        line = one_line(capsys.readouterr().err)
        assert f"--out {out} is in use" in line and f"pid {pid}" in line, line
    assert not (out / "summary.csv").exists()
