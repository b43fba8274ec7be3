"""Damaged archive folders and reruns of ``fmcw archive process``: complete, duplicate-free, nothing else deleted.

An archive of a small simulated two-radar walk is written once; each case is
a copy of it with damage (a partition cut, emptied, filled with garbage,
copied over another of the same or the other capture, replaced by a link;
temporary files of a dead run, of a live one and a user's; the folder locked
by another run). A rerun (one child, under the harness's limits) must then
leave the same table as the clean run, without duplicate rows, and never
delete a file that is not its own.
"""

from __future__ import annotations

import os
import shutil
import time

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")

from fmcw.archive import read_archive  # noqa: E402
from fmcw.archive.engine import LOCK_NAME  # noqa: E402

N_FRAMES = 24
K = 8

_LOCKER = r"""
import fcntl, os, sys
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX)
os.pwrite(fd, b"pid 424242 since a while\n", 0)
print("locked", flush=True)
sys.stdin.read()
"""


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    from fmcw.config import RadarConfig
    from fmcw.simulate import run_simulation

    cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
    out = tmp_path_factory.mktemp("fuzz_archive") / "sim"
    run_simulation(cfg, "walk", N_FRAMES, 3, out, n_scatterers=60, start_utc="2024-05-01T12:00:00Z")
    return out


def _argv(src, out):
    return ["archive", "process", src, "-o", out, "--engine", "serial", "--frames-per-task", K,
            "--no-peak-grouping", "--quiet"]


def _keys(table):
    return list(zip(table["capture_id"].to_pylist(), table["frame_index"].to_pylist(),
                    table["point_index"].to_pylist()))


def _parts(folder):
    return sorted(f for f in folder.iterdir() if f.name.endswith(".parquet") and not f.name.startswith("."))


def _damages(clean, root):
    """(name, folder, check) of damaged copies; ``check(folder)`` asserts what must hold after the rerun."""
    parts = _parts(clean)
    r1 = [p for p in parts if "R-1" in p.name]
    r2 = [p for p in parts if "R-2" in p.name]
    assert len(r1) == len(r2) == N_FRAMES // K
    out = []

    def copy(name):
        d = root / name
        shutil.copytree(clean, d, symlinks=True)
        return d

    d = copy("cut_half")
    with open(d / r1[1].name, "r+b") as f:
        f.truncate(os.path.getsize(d / r1[1].name) // 2)
    out.append(("cut_half", d, None))
    d = copy("empty")
    (d / r1[0].name).write_bytes(b"")
    (d / r2[2].name).write_bytes(b"")
    out.append(("empty", d, None))
    d = copy("garbage")
    (d / r2[1].name).write_bytes(np.random.default_rng(0).bytes(5000))
    out.append(("garbage", d, None))
    d = copy("copied_over_same_capture")
    shutil.copy(d / r1[0].name, d / r1[2].name)
    out.append(("copied_over_same_capture", d, None))
    d = copy("copied_over_other_capture")
    shutil.copy(d / r2[0].name, d / r1[0].name)
    out.append(("copied_over_other_capture", d, None))
    d = copy("link_to_other")
    (d / r1[1].name).unlink()
    (d / r1[1].name).symlink_to(d / r1[0].name)
    out.append(("link_to_other", d, None))
    d = copy("footer_of_plain_parquet")
    import pyarrow.parquet as pq

    pq.write_table(pa.table({"x": [1, 2, 3]}), d / r2[0].name)
    out.append(("footer_of_plain_parquet", d, None))

    d = copy("temp_files")
    old = time.time() - 3600
    dead = d / f".tmp-{'ab' * 16}-{r1[0].name}"  # a dead run's, in the own format: removed
    dead.write_bytes(b"half a partition")
    os.utime(dead, (old, old))
    notes = d / ".tmp-notes.txt"  # a user's: kept
    notes.write_text("my notes")
    os.utime(notes, (old, old))
    other = d / ".tmp-0123-scratch.parquet"  # not the own format: kept
    other.write_bytes(b"someone else's")
    os.utime(other, (old, old))
    future = time.time() + 3600
    live = d / f".tmp-{'cd' * 16}-{r2[0].name}"  # newer than the run: not a dead run's, kept
    live.write_bytes(b"being written")
    os.utime(live, (future, future))

    def temp_check(folder):
        assert not dead.exists()
        assert notes.read_text() == "my notes" and other.exists() and live.exists()

    out.append(("temp_files", d, temp_check))
    return out


@pytest.mark.timeout(600)
def test_damaged_archives_are_repaired_by_a_rerun(walk, tmp_path, run_cli_cases, spawn_python,
                                                  assert_case_refused):
    clean = tmp_path / "clean.parquet"
    (first,) = run_cli_cases([_argv(walk, clean)], per_case_s=300, timeout_s=400)
    assert first.returncode == 0, first.describe()
    want = read_archive(clean)
    assert want.num_rows > 0 and len(set(_keys(want))) == want.num_rows

    cases = _damages(clean, tmp_path / "cases")
    locked = tmp_path / "cases" / "locked"
    shutil.copytree(clean, locked)
    locker = spawn_python(_LOCKER.replace("sys.argv[1]", repr(str(locked / LOCK_NAME))))
    assert locker.stdout.readline().strip() == b"locked"
    argvs = [_argv(walk, d) for _, d, _ in cases] + [_argv(walk, locked)]
    results = run_cli_cases(argvs, per_case_s=120, timeout_s=540)
    locker.communicate(b"", timeout=30)
    for (name, d, check), res in zip(cases, results):
        assert res.returncode == 0, (name, res.describe())
        assert "Traceback" not in res.stderr, (name, res.describe())
        got = read_archive(d)
        keys = _keys(got)
        assert len(set(keys)) == len(keys), f"{name}: duplicate rows"
        assert keys == _keys(want), f"{name}: the table differs from the clean run's"
        if check is not None:
            check(d)
    lock_res = results[-1]
    assert_case_refused(lock_res)
    assert "another fmcw archive process" in lock_res.stderr and "pid 424242" in lock_res.stderr
    assert _parts(locked) == [locked / p.name for p in _parts(clean)]  # the refused run touched nothing
    print(f"{len(cases) + 1} archive damage cases")


def test_a_capture_that_fails_in_any_way_is_skipped(walk, tmp_path):
    from fmcw.archive import chain_settings, find_captures, plan_archive, run_archive
    from fmcw.archive.tasks import run_task

    out = tmp_path / "mixed.parquet"
    tasks, existing, failed = plan_archive(find_captures([walk]), out, chain_settings(peak_grouping=False),
                                           frames_per_task=K)
    boom = {"R-1": MemoryError("cannot allocate"), "R-2": TimeoutError("the share stopped answering")}

    def flaky(task, out_dir):
        radar = "R-1" if "/R-1/" in task.capture_path else "R-2"
        if task.frame_start == K:  # one task of each capture fails
            raise boom[radar]
        return run_task(task, out_dir)

    res = run_archive(tasks, out, engine="serial", progress=False, task_fn=flaky, existing=existing, failed=failed)
    assert len(res.failed) == 2 and res.computed == len(tasks) - 2
    msgs = " ".join(res.failed.values())
    assert "MemoryError" in msgs and "the share stopped answering" in msgs
