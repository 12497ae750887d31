"""Scans that lose nothing and mix nothing (issue 14): lock, fingerprints, torn chunks, Ctrl-C, workers, determinism."""

from __future__ import annotations

import contextlib
import copy
import json
import os
import pickle
import re
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

import robust_phri as rp
import robust_phri.methods.scan.grid as scan_grid
import robust_phri.applications.checkpoint as checkpoint
import robust_phri.methods.scan.runners as executor
from robust_phri.applications.checkpoint import ChunkFiles
from robust_phri.methods.scan.fingerprint import problem_fingerprint
from robust_phri.applications.cli import main

from conftest import PAPER, coarse_problem_file, paper_dict

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT_S = 180  # bound of every subprocess (never reached when things work)


def frd_problem_file(folder: Path, m_step: float = 10.0, b_step: float = 50.0) -> Path:
    """problems/aydin2020_frd.toml with a coarse grid, and its CSV, in ``folder``."""
    src = PAPER.parent / "aydin2020_frd.toml"
    for data in ("aydin2020_reference_frd.csv", "aydin2020_published.toml"):
        (folder / data).write_bytes((PAPER.parent / data).read_bytes())
    text = src.read_text().replace("step = 0.1 }", f"step = {m_step} }}").replace("step = 1.0 }", f"step = {b_step} }}")
    path = folder / "coarse_frd.toml"
    path.write_text(text)
    return path


def scale_frd(csv: Path, factor: float) -> None:
    """Multiply the response of an FRD CSV (real, imag columns) by ``factor``."""
    lines = csv.read_text().splitlines()
    out = []
    for line in lines:
        parts = line.split(",")
        if line.startswith("#") or not parts[0][:1].isdigit():
            out.append(line)
        else:
            out.append(",".join([parts[0]] + [repr(float(x) * factor) for x in parts[1:]]))
    csv.write_text("\n".join(out) + "\n")


def env_with(**extra) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(ROOT / "tests"), env.get("PYTHONPATH", "")])
    env.update(extra)
    return env


def one_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


@pytest.fixture()
def pb(tmp_path):
    return coarse_problem_file(tmp_path, m_step=10.0, b_step=50.0)


def partial_scan(problem, structure, chunk_dir, n_chunks, chunk_size):
    """Scan until ``n_chunks`` chunks are finished, then interrupt (as Ctrl-C would)."""
    def interrupt(done, total):
        if done >= n_chunks * chunk_size:
            raise KeyboardInterrupt

    with pytest.raises(executor.ScanInterrupted) as info:
        rp.scan(problem, structure, chunk_size=chunk_size, store=ChunkFiles(chunk_dir), progress=interrupt)
    return info.value


# ------------------------------------------------------------ lock
@contextlib.contextmanager
def lock_held_elsewhere(folder: Path):
    """Another process holding ``folder``'s lock as OutputLock does (flock + holder record); yields its pid.

    It does not import robust_phri (fast to start).
    """
    folder.mkdir(parents=True, exist_ok=True)
    holder = subprocess.Popen(
        [sys.executable, "-c", "import fcntl, json, os, socket, sys; "
         f"fd = os.open({str(folder / checkpoint.LOCK_NAME)!r}, os.O_RDWR | os.O_CREAT); fcntl.flock(fd, fcntl.LOCK_EX); "
         "os.write(fd, json.dumps({'pid': os.getpid(), 'host': socket.gethostname(), "
         "'started': '2026-12-16T16:00:00+00:00'}).encode()); print('locked', flush=True); sys.stdin.read()"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "locked"
        yield holder.pid
    finally:
        holder.stdin.close()
        holder.wait(TIMEOUT_S)


def test_second_writer_is_refused_naming_the_holder(pb, tmp_path, capsys):
    out = tmp_path / "out"
    with lock_held_elsewhere(out) as pid:
        assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet"]) == 2
        line = one_line(capsys.readouterr().err)
        assert f"pid {pid} on {socket.gethostname()} since 2026-12-16T16:00:00+00:00" in line, line
        assert "in use by another robust-phri run" in line
        assert not (out / "grid.parquet").exists()
    # the holder is gone (its record stays): the scan takes the lock over and runs
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet"]) == 0
    assert f"taking over the stale lock of pid {pid}" in one_line(capsys.readouterr().err)
    assert not (out / checkpoint.LOCK_NAME).exists()


def test_stale_lock_of_a_dead_process_is_taken_over_with_a_notice(pb, tmp_path, capsys):
    out = tmp_path / "out"
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    pid = int(dead.stdout)
    out.mkdir()
    (out / checkpoint.LOCK_NAME).write_text(json.dumps({"pid": pid, "host": socket.gethostname(),
                                                       "started": "2026-12-16T10:00:00+00:00"}))
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet"]) == 0
    line = one_line(capsys.readouterr().err)
    assert f"taking over the stale lock of pid {pid}" in line, line
    assert (out / "grid.parquet").exists() and not (out / checkpoint.LOCK_NAME).exists()


def test_lock_of_another_host_is_refused(pb, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / checkpoint.LOCK_NAME).write_text(json.dumps({"pid": 1, "host": "elsewhere.example", "started": "x"}))
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "pid 1 on elsewhere.example" in line and "delete" in line


def test_api_scan_locks_its_chunk_dir(tmp_path):
    problem = rp.load_problem(coarse_problem_file(tmp_path))
    with lock_held_elsewhere(tmp_path / "chunks") as pid:
        with pytest.raises(checkpoint.OutputLocked, match=f"pid {pid} on "):
            rp.scan(problem, "ioac", store=ChunkFiles(tmp_path / "chunks"))


# ------------------------------------------------------------ fingerprints
def test_chunk_of_another_scan_is_not_reused(tmp_path):
    """The mixed folder two concurrent scans used to leave: a foreign chunk is recomputed."""
    d = paper_dict()
    for st in d["structures"].values():
        st["m_F"]["step"], st["b_F"]["step"] = 10.0, 50.0
    a = rp.parse_problem(d, source="a")
    d2 = copy.deepcopy(d)
    d2["transparency"]["z_ref"] = 2 * d["transparency"]["z_ref"]  # another scan, same grid and chunking
    b = rp.parse_problem(d2, source="b")
    clean = rp.scan(b, "ioac", chunk_size=20)
    rp.scan(a, "ioac", chunk_size=20, store=ChunkFiles(tmp_path / "a"))
    partial_scan(b, "ioac", tmp_path / "b", 2, 20)
    foreign = (tmp_path / "a" / "chunk_00001.parquet").read_bytes()
    (tmp_path / "b" / "chunk_00001.parquet").write_bytes(foreign)
    notes = []
    table = rp.scan(b, "ioac", chunk_size=20, store=ChunkFiles(tmp_path / "b", resume=True, notice=notes.append))
    assert notes == ["chunk_00001.parquet is of another scan; recomputing it"]
    assert_frame_equal(table, clean, check_exact=True)


def test_changed_frd_data_is_not_resumed(tmp_path, capsys):
    pb = frd_problem_file(tmp_path)
    out = tmp_path / "out"
    problem = rp.load_problem(pb)
    partial_scan(problem, "ioac", out / "chunks", 2, 20)
    scale_frd(tmp_path / "aydin2020_reference_frd.csv", 1.2)  # same path, other contents
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", "20"]
    assert main(argv + ["--resume"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "holds chunks of another scan (plant differ)" in line and "rerun without --resume" in line, line
    assert main(argv) == 0
    fresh = pd.read_parquet(out / "grid.parquet")
    assert_frame_equal(fresh, rp.scan(rp.load_problem(pb), "ioac"), check_exact=True)
    assert not fresh["transparency_cost"].equals(rp.scan(problem, "ioac")["transparency_cost"])


def test_fingerprint_covers_data_not_path(tmp_path):
    """The same data under another folder resumes; the same path with other data does not."""
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    fa, fb = (problem_fingerprint(rp.load_problem(frd_problem_file(p)), "ioac", 50) for p in (a, b))
    assert fa == fb
    scale_frd(b / "aydin2020_reference_frd.csv", 1.2)
    assert problem_fingerprint(rp.load_problem(b / "coarse_frd.toml"), "ioac", 50) != fa


# ------------------------------------------------------------ torn chunk, corrupt scan.json
def test_torn_chunk_is_recomputed_with_a_notice(pb, tmp_path, capsys):
    out = tmp_path / "out"
    problem = rp.load_problem(pb)
    clean = rp.scan(problem, "ioac", chunk_size=20)
    partial_scan(problem, "ioac", out / "chunks", 3, 20)
    chunk = out / "chunks" / "chunk_00001.parquet"
    chunk.write_bytes(chunk.read_bytes()[: chunk.stat().st_size // 2])
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", "20", "--resume"]
    assert main(argv) == 0
    err = capsys.readouterr().err
    assert re.fullmatch(r"robust-phri: scan: chunk_00001\.parquet is unreadable \(torn, or not a chunk file\); recomputing it",
                        one_line(err)), err
    assert_frame_equal(pd.read_parquet(out / "grid.parquet"), clean, check_exact=True)


@pytest.mark.parametrize("garbage", ["{\"fingerprint\": ", "[1, 2]", "\x00\x01"])
def test_corrupt_scan_json_is_one_line_and_a_fresh_run_works(pb, tmp_path, capsys, garbage):
    out = tmp_path / "out"
    partial_scan(rp.load_problem(pb), "ioac", out / "chunks", 1, 20)
    (out / "chunks" / "scan.json").write_text(garbage)
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", "20"]
    assert main(argv + ["--resume"]) == 2
    line = one_line(capsys.readouterr().err)
    assert "scan.json is unreadable" in line and "rerun without --resume to start afresh" in line, line
    assert main(argv) == 0


# ------------------------------------------------------------ no stable design
def test_grid_without_stable_design_keeps_the_grid_and_exits_1(tmp_path, capsys):
    pb = coarse_problem_file(tmp_path)
    text = pb.read_text()
    for a, b in [("lower = 0.2, upper = 100.0, step = 10.0", "lower = 0.2, upper = 1.0, step = 0.4"),
                 ("lower = 0.001, upper = 500.0, step = 50.0", "lower = 1.0, upper = 20.0, step = 9.5")]:
        assert a in text
        text = text.replace(a, b)  # a corner of the paper grid where no IOAC design is stable
    pb.write_text(text)
    out = tmp_path / "out"
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet"]) == 1
    line = one_line(capsys.readouterr().err)
    assert "no stable design among the 9 grid points" in line, line
    grid = pd.read_parquet(out / "grid.parquet")
    assert len(grid) == 9 and not grid["stable"].any()
    assert len(pd.read_csv(out / "front_grid.csv")) == 0
    assert list(pd.read_csv(out / "front_weighted_sum.csv").columns)[:3] == ["w", "m_F", "b_F"]
    assert not (out / "chunks").exists()


# ------------------------------------------------------------ Ctrl-C
#: Chunks of the interrupted scan below that finish before the Ctrl-C; the later ones wait for it (see SLOW_MODULE).
FREE_CHUNKS = 4
#: Its chunk size [grid rows].
CHUNK_SIZE = 5
#: Bound of its exit after the SIGINT [s] (about 1 s; it waits for no running chunk: the workers are stopped).
STOP_S = 60

# The workers' chunk task: 0.2 s slower, and from chunk FREE_CHUNKS on held until the test has sent its SIGINT (the
# file `interrupt_sent` beside the module, at most 60 s), so that the scan cannot finish before the signal reaches it.
SLOW_MODULE = f'''
import time
from pathlib import Path

import robust_phri.methods.scan.grid as scan_grid

_real = scan_grid.evaluate_chunk
SENT = Path(__file__).with_name("interrupt_sent")


def slow_chunk(problem, structure, start, stop, key=""):
    time.sleep(0.2)
    deadline = time.monotonic() + 60.0
    while start >= {FREE_CHUNKS * CHUNK_SIZE} and not SENT.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return _real(problem, structure, start, stop, key)
'''


def test_ctrl_c_in_a_serial_scan_is_one_line(pb, tmp_path, monkeypatch, capsys):
    real, calls = scan_grid.evaluate_chunk, []

    def chunk(*args):
        if len(calls) == 3:
            raise KeyboardInterrupt
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(scan_grid, "evaluate_chunk", chunk)
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(tmp_path / "o"), "--chunk-size", "10", "--quiet"]
    assert main(argv) == 130
    assert one_line(capsys.readouterr().err) == \
        "robust-phri: scan: interrupted after 3 of 10 chunks; rerun with --resume"
    assert len(list((tmp_path / "o" / "chunks").glob("chunk_*.parquet"))) == 3


def test_ctrl_c_with_workers_is_one_line_and_resume_finishes(pb, tmp_path):
    """A terminal's Ctrl-C reaches the worker processes too: still one line, no traceback, exit 130.

    Race-free: the scan cannot end before the SIGINT is sent (its later chunks wait for it, so the scan also ends
    only if the interrupt stops its workers), and the scan process starts with Python's own SIGINT handler, as a
    terminal's foreground job, even when pytest runs with SIGINT ignored (a background job of a non-interactive
    shell), which every child inherits (the CLI leaves an ignored SIGINT ignored: the scan finished, exit 0).
    """
    workers = 2
    (tmp_path / "slowchunk.py").write_text(SLOW_MODULE)
    out = tmp_path / "out"
    script = ("import signal, sys, slowchunk, robust_phri.methods.scan.grid as scan_grid; "
              "signal.signal(signal.SIGINT, signal.default_int_handler); scan_grid.evaluate_chunk = slowchunk.slow_chunk; "
              "from robust_phri.applications.cli import main; sys.exit(main(sys.argv[1:]))")
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", str(CHUNK_SIZE),
            "--workers", str(workers), "--allow-oversubscribe"]
    proc = subprocess.Popen([sys.executable, "-c", script, *argv], stderr=subprocess.PIPE, text=True,
                            env=env_with(PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT)])),
                            start_new_session=True)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while len(list((out / "chunks").glob("chunk_*.parquet"))) < 2:
            assert proc.poll() is None and time.monotonic() < deadline, "scan ended before it could be interrupted"
            time.sleep(0.05)
        assert proc.poll() is None, "scan ended before it could be interrupted"
        os.killpg(proc.pid, signal.SIGINT)  # the whole process group, as a terminal's Ctrl-C
        try:
            _, err = proc.communicate(timeout=STOP_S)
        except subprocess.TimeoutExpired:  # lost, or the workers not stopped: release the held chunks, then say so
            (tmp_path / "interrupt_sent").touch()
            _, err = proc.communicate(timeout=TIMEOUT_S)
            pytest.fail(f"the scan did not end within {STOP_S} s of its SIGINT (once its held chunks were released: "
                        f"exit {proc.returncode}, stderr {err!r})")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    m = re.fullmatch(r"robust-phri: scan: interrupted after (\d+) of 20 chunks; rerun with --resume", one_line(err))
    assert m, err
    kept = len(list((out / "chunks").glob("chunk_*.parquet")))
    # K counts the chunks the parent has collected; workers may have written more (under load, seen: 1 of 2)
    assert kept >= int(m[1])
    assert not (out / checkpoint.LOCK_NAME).exists() and not (out / "chunks" / checkpoint.LOCK_NAME).exists()
    assert int(m[1]) <= FREE_CHUNKS  # the held chunks were not finished
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", str(CHUNK_SIZE),
                 "--resume"]) == 0
    assert_frame_equal(pd.read_parquet(out / "grid.parquet"), rp.scan(rp.load_problem(pb), "ioac"),
                       check_exact=True)


# ------------------------------------------------------------ workers and scheduler
class _RecordingPool:
    """A ProcessPoolExecutor stand-in that records its size and runs tasks in threads."""

    sizes: list = []

    def __init__(self, max_workers, initializer=None, mp_context=None):
        from concurrent.futures import ThreadPoolExecutor

        _RecordingPool.sizes.append(max_workers)
        self._pool = ThreadPoolExecutor(max_workers)

    def submit(self, *a, **k):
        return self._pool.submit(*a, **k)

    def shutdown(self, wait=True, cancel_futures=False):
        self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)


@pytest.mark.parametrize("extra, size, capped", [([], 2, True), (["--allow-oversubscribe"], 5, False)])
def test_workers_capped_at_the_cores_unless_asked(pb, tmp_path, monkeypatch, capsys, extra, size, capped):
    monkeypatch.setattr(executor, "available_cores", lambda: 2)
    monkeypatch.setattr(executor, "ProcessPoolExecutor", _RecordingPool)
    _RecordingPool.sizes = []
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(tmp_path / "o"), "--quiet", "--workers", "5",
            "--chunk-size", "10"]
    assert main(argv + extra) == 0
    assert _RecordingPool.sizes == [size]
    err = capsys.readouterr().err
    if capped:
        assert one_line(err) == ("robust-phri: scan: --workers 5 capped at the 2 available cores "
                                 "(add --allow-oversubscribe to run 5)")
    else:
        assert err == ""


@pytest.mark.parametrize("argv, needle", [
    (["--workers", "0"], "--workers: must be >= 1, got 0"),
    (["--workers", "-3"], "--workers: must be >= 1, got -3"),
    (["--chunk-size", "0"], "--chunk-size: must be >= 1, got 0"),
    (["--scheduler", "not an address"], "--scheduler: not a scheduler address"),
    (["--scheduler", "tcp://host:99999"], "--scheduler: port must be 1..65535"),
])
def test_bad_scan_arguments_exit_2_with_one_line(pb, tmp_path, capsys, argv, needle):
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(tmp_path / "o"), "--quiet", *argv]) == 2
    assert needle in one_line(capsys.readouterr().err)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:8786", "127.0.0.1:8786", "tls://sched.example.org:8786",
                                     "tcp://[::1]:8786", "inproc://10.0.0.1/1234/5"])
def test_scheduler_address_forms_accepted(address):
    assert executor.check_scheduler_address(address) == address


def test_unreachable_scheduler_exits_1_with_one_line(pb, tmp_path, monkeypatch, capsys):
    pytest.importorskip("dask.distributed")
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(executor, "SCHEDULER_TIMEOUT_S", 1.0)
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(tmp_path / "o"), "--quiet",
            "--scheduler", f"tcp://127.0.0.1:{port}"]
    assert main(argv) == 1
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 1 s" in one_line(capsys.readouterr().err)


# ------------------------------------------------------------ the problem value travels
@pytest.mark.parametrize("name", ["aydin2020.toml", "aydin2020_frd.toml"])
def test_problem_pickles_and_needs_no_file_afterwards(tmp_path, name):
    for f in PAPER.parent.glob("aydin2020*"):
        (tmp_path / f.name).write_bytes(f.read_bytes())
    problem = rp.load_problem(tmp_path / name)
    blob = pickle.dumps(problem)
    for f in tmp_path.iterdir():
        f.unlink()
    copy_ = pickle.loads(blob)
    theta = np.array([[3.2, 90.0], [6.0, 74.0]])
    for sid in ("ioac", "foac-0.7"):
        a, b = problem.evaluator(sid).evaluate(theta), copy_.evaluator(sid).evaluate(theta)
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])  # exactly equal
    assert copy_.simulation == problem.simulation
    assert problem_fingerprint(copy_, "ioac", 50) == problem_fingerprint(problem, "ioac", 50)


# ------------------------------------------------------------ determinism
THREADS = {"OPENBLAS_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
DETERMINISM_SCRIPT = textwrap.dedent("""
    import sys, numpy as np
    from robust_phri import load_problem
    from robust_phri.applications.cli import main
    from robust_phri.methods.scan import parameter_grid
    p = load_problem(sys.argv[1])
    theta = parameter_grid(p.structure("ioac"))[450_000:]  # the paper's last ioac chunk (49,500 rows)
    np.save(sys.argv[2], p.evaluator("ioac").transparency_cost(theta))
    sys.exit(main(sys.argv[3:]))
""")


def _threads_env(one: bool) -> dict:
    env = env_with()
    for k in THREADS:
        env.pop(k, None)
    if one:
        env.update(THREADS)
    else:
        env.update({k: "2" for k in THREADS})  # at least two threads even where the default is one
    return env


def test_scan_bit_identical_whatever_the_thread_counts(tmp_path):
    """OPENBLAS/NUMBA/OMP threads 1 vs 2: identical C of a large chunk and byte-identical scan files.

    Failed before the fixed-order sum: one C of that chunk differed by 1.4e-14 (2 vs 1 OpenBLAS threads).
    """
    pb = frd_problem_file(tmp_path)
    costs, outs = [], []
    for one in (False, True):
        out, cost = tmp_path / f"o{int(one)}", tmp_path / f"c{int(one)}.npy"
        subprocess.run([sys.executable, "-c", DETERMINISM_SCRIPT, str(PAPER), str(cost), "scan", str(pb),
                        "--structure", "foac-0.7", "--out", str(out), "--quiet", "--chunk-size", "30"],
                       check=True, env=_threads_env(one), timeout=TIMEOUT_S, cwd=tmp_path, capture_output=True)
        costs.append(np.load(cost))
        outs.append(out)
    assert np.array_equal(costs[0], costs[1])
    assert_frame_equal(*(pd.read_parquet(o / "grid.parquet") for o in outs), check_exact=True)
    for name in ("grid.parquet", "front_grid.csv", "front_weighted_sum.csv"):
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name


# ------------------------------------------------------------ per-scenario verdicts (issue 13 item 3, I1)
def test_scan_tables_carry_a_stable_column_per_scenario(pb, tmp_path):
    text = pb.read_text()
    assert 'scenarios = ["S1"]' in text
    pb.write_text(text.replace('scenarios = ["S1"]', 'scenarios = ["S1", "S3"]'))
    out = tmp_path / "out"
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", "30"]) == 0
    grid = pd.read_parquet(out / "grid.parquet")
    assert list(grid.columns) == ["m_F", "b_F", "stable", "vector_margin", "transparency_cost", "marginal",
                                  "stable_S1", "stable_S3"]
    assert grid["stable_S1"].dtype == bool and grid["stable_S3"].dtype == bool
    np.testing.assert_array_equal(grid["stable"], grid["stable_S1"] & grid["stable_S3"])
    assert grid["stable_S1"].sum() > grid["stable"].sum() > 0  # S3 (stiff contact) removes designs
    front = pd.read_csv(out / "front_grid.csv")
    assert {"stable_S1", "stable_S3"} <= set(front.columns) and front["stable_S3"].all()
    problem = rp.load_problem(pb)
    table = rp.evaluate_table(problem, "ioac", grid[["m_F", "b_F"]].to_numpy())
    assert_frame_equal(table, grid, check_exact=True)


def test_resume_without_scan_json_reuses_the_fingerprinted_chunks(pb, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    problem = rp.load_problem(pb)
    partial_scan(problem, "ioac", out / "chunks", 3, 20)
    (out / "chunks" / "scan.json").unlink()
    (out / "chunks" / checkpoint.LOCK_NAME).write_text("{}")  # as a killed API scan leaves it
    calls, real = [], scan_grid.evaluate_chunk
    monkeypatch.setattr(scan_grid, "evaluate_chunk", lambda *a: calls.append(a) or real(*a))
    argv = ["scan", str(pb), "--structure", "ioac", "--out", str(out), "--quiet", "--chunk-size", "20", "--resume"]
    assert main(argv) == 0
    assert len(calls) == 5 - 3 and capsys.readouterr().err == ""
    assert_frame_equal(pd.read_parquet(out / "grid.parquet"), rp.scan(problem, "ioac"), check_exact=True)
    assert not (out / "chunks").exists()
