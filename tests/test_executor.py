"""Chunked scans: local processes, Dask, and resuming an interrupted scan."""

from __future__ import annotations

import pandas as pd
import pytest
from pandas.testing import assert_frame_equal

import robust_phri as rp
import robust_phri.methods.scan.grid as scan_grid
from robust_phri.applications.checkpoint import ChunkFiles
from robust_phri.applications.cli import main

from conftest import coarse_problem, coarse_problem_file


@pytest.fixture(scope="module")
def problem():
    return coarse_problem(m_step=5.0, b_step=25.0)


@pytest.fixture(scope="module")
def serial(problem):
    return rp.scan(problem, "foac-0.7", chunk_size=50)


def test_chunk_size_does_not_change_the_table(problem, serial):
    assert_frame_equal(rp.scan(problem, "foac-0.7", chunk_size=137), serial, check_exact=True)


def test_local_processes_equal_serial(problem, serial):
    assert_frame_equal(rp.scan(problem, "foac-0.7", chunk_size=50, workers=2), serial, check_exact=True)


def test_dask_local_cluster_equals_serial(problem, serial, tmp_path, monkeypatch):
    """Bit-identical to the serial scan; a relative plant.frd is the client's file, not the workers' folder's."""
    distributed = pytest.importorskip("dask.distributed")
    from test_scan_reliability import frd_problem_file, scale_frd

    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir()
    frd_problem_file(tmp_path / "a")
    frd_problem_file(tmp_path / "b")
    scale_frd(tmp_path / "b" / "aydin2020_reference_frd.csv", 1.2)  # another folder's CSV of the same name
    monkeypatch.chdir(tmp_path / "a")
    frd = rp.load_problem("coarse_frd.toml")
    frd_serial = rp.scan(frd, "ioac", chunk_size=25)
    monkeypatch.chdir(tmp_path / "b")  # the workers start here
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        table = rp.scan(problem, "foac-0.7", chunk_size=50, scheduler=cluster.scheduler_address)
        frd_table = rp.scan(frd, "ioac", chunk_size=25, scheduler=cluster.scheduler_address)
    assert_frame_equal(table, serial, check_exact=True)
    assert_frame_equal(frd_table, frd_serial, check_exact=True)


def test_resume_after_interrupt_loses_no_chunk(problem, serial, tmp_path, monkeypatch):
    calls = []
    real = scan_grid.evaluate_chunk

    def counting(*args):
        calls.append(args[3:])
        return real(*args)

    monkeypatch.setattr(scan_grid, "evaluate_chunk", counting)

    def interrupt(done, total):
        if len(calls) == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        rp.scan(problem, "foac-0.7", chunk_size=50, store=ChunkFiles(tmp_path), progress=interrupt)
    assert len(list(tmp_path.glob("chunk_*.parquet"))) == 3
    n_chunks = -(-len(serial) // 50)
    calls.clear()
    table = rp.scan(problem, "foac-0.7", chunk_size=50, store=ChunkFiles(tmp_path, resume=True))
    assert len(calls) == n_chunks - 3  # only the missing chunks were computed
    assert_frame_equal(table, serial, check_exact=True)


def test_resume_refuses_chunks_of_another_scan(problem, tmp_path):
    rp.scan(problem, "foac-0.7", chunk_size=50, store=ChunkFiles(tmp_path))
    with pytest.raises(ValueError, match="another scan"):
        rp.scan(problem, "foac-0.7", chunk_size=40, store=ChunkFiles(tmp_path, resume=True))


def test_cli_scan_resume_gives_identical_files(tmp_path):
    pb = coarse_problem_file(tmp_path, m_step=5.0, b_step=25.0)
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(a), "--quiet"]) == 0
    # a partial chunk folder as an interrupted run leaves it
    problem = rp.load_problem(pb)
    rp.scan(problem, "ioac", chunk_size=50_000, store=ChunkFiles(b / "chunks"))
    assert main(["scan", str(pb), "--structure", "ioac", "--out", str(b), "--quiet", "--resume"]) == 0
    for name in ["front_grid.csv", "front_weighted_sum.csv"]:
        assert (a / name).read_bytes() == (b / name).read_bytes()
    assert_frame_equal(pd.read_parquet(a / "grid.parquet"), pd.read_parquet(b / "grid.parquet"))
    assert not (b / "chunks").exists()
