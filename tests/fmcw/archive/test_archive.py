"""fmcw archive process: Dask equals serial equals fmcw process; lost workers, resumed runs, corrupt captures.

All on loopback: one LocalCluster of two single-threaded worker processes for
the module. Captures: a small simulated two-radar walk (R-1, R-2) made once
per session with the simulator (a reduced profile, so a frame is 32 KiB).
Floats are compared to float32 rounding: the range FFT is FFTW, planned with
FFTW_MEASURE in each process, so two processes may pick plans that round
differently; keys, bins and row counts are compared exactly.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
distributed = pytest.importorskip("distributed")

from fmcw.archive import chain_settings, find_captures, plan_archive, read_archive, read_archive_metadata  # noqa: E402
from fmcw.archive import run_archive  # noqa: E402
from fmcw.archive.parquet import POINT_COLUMNS  # noqa: E402
from fmcw.archive.tasks import run_task  # noqa: E402
from fmcw.cli import main  # noqa: E402

N_FRAMES = 24
K = 8  # frames per task: 3 tasks per capture


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory):
    from fmcw.simulate import run_simulation
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
    out = tmp_path_factory.mktemp("archive") / "sim"
    run_simulation(cfg, "walk", N_FRAMES, 3, out, n_scatterers=80, start_utc="2024-05-01T12:00:00Z")
    return out


@pytest.fixture(scope="module")
def client():
    from dask.distributed import Client

    from fmcw.archive.engine import local_cluster

    cluster = local_cluster(2, silence_logs=50)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


def _archive(src, out, engine="serial", client=None, task_fn=None, settings=None, k=K):
    settings = settings or chain_settings(peak_grouping=False)
    tasks, existing, failed = plan_archive(find_captures(src), out, settings, frames_per_task=k)
    res = run_archive(tasks, out, engine=engine, client=client, progress=False, task_fn=task_fn,
                      existing=existing, failed=failed)
    return tasks, res


def _assert_tables_equal(a, b):
    assert a.num_rows == b.num_rows > 0
    for name in ("capture_id", "frame_index", "point_index", "range_bin", "doppler_bin"):
        assert a[name].to_pylist() == b[name].to_pylist(), name
    for name in ("frame_timestamp_s",) + tuple(c for c in POINT_COLUMNS if c not in ("range_bin", "doppler_bin")):
        np.testing.assert_allclose(a[name].to_numpy(), b[name].to_numpy(), rtol=1e-5, atol=1e-5, err_msg=name)


@pytest.fixture(scope="module")
def serial_table(sim_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out.parquet"
    tasks, res = _archive([sim_dir], out)
    assert res.computed == len(tasks) == 2 * (N_FRAMES // K) and not res.failed
    return read_archive(out)


def test_serial_equals_fmcw_process_of_each_capture(sim_dir, serial_table, tmp_path):
    from fmcw.pointcloud import load_npz

    ids = sorted(set(serial_table["capture_id"].to_pylist()))
    assert [Path(i).parent.name for i in ids] == ["R-1", "R-2"]
    start = 1714564800.0  # 2024-05-01T12:00:00Z, from scene.json
    for cid in ids:
        npz = tmp_path / (Path(cid).parent.name + ".npz")
        assert main(["process", cid, "--no-peak-grouping", "--quiet", "-o", str(npz)]) == 0
        clouds = load_npz(npz)
        assert len(clouds) == N_FRAMES
        rows = serial_table.filter(pa.compute.equal(serial_table["capture_id"], cid))
        pts = np.concatenate([c.points for c in clouds])
        assert rows.num_rows == pts.size > 0
        assert rows["frame_index"].to_pylist() == pts["frame"].tolist()
        np.testing.assert_allclose(rows["frame_timestamp_s"].to_numpy() - start, pts["timestamp_s"], atol=1e-6)
        for name in POINT_COLUMNS:
            np.testing.assert_allclose(rows[name].to_numpy(), pts[name], rtol=1e-5, atol=1e-5, err_msg=name)


def test_dask_two_workers_equals_serial(sim_dir, serial_table, client, tmp_path):
    assert len(client.scheduler_info()["workers"]) == 2
    out = tmp_path / "dask.parquet"
    tasks, res = _archive([sim_dir], out, engine="dask", client=client)
    assert res.computed == len(tasks) and not res.failed
    workers = {r["worker"] for r in client.run(lambda dask_worker: {"worker": dask_worker.address}).values()}
    assert len(workers) == 2
    _assert_tables_equal(read_archive(out), serial_table)
    meta = read_archive_metadata(out)
    for m in meta.values():
        assert m["frames"] == [(0, 8), (8, 16), (16, 24)]
        assert "profileCfg" in m["profile_text"] and m["chain_settings"]["chain_options"] == {"peak_grouping": False}
        assert m["toolkit_version"] and m["timestamp_origin"] == "utc"


def _fail_one(partition):
    def fn(task, out_dir):
        if task.partition == partition:
            raise ValueError("this partition's task broke")
        return run_task(task, out_dir)

    return fn


def test_dask_runs_several_partitions_per_task_and_a_failing_one_alone(sim_dir, serial_table, client, tmp_path):
    import cloudpickle

    from fmcw.archive.engine import task_chunks

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    out = tmp_path / "chunks.parquet"
    tasks, res = _archive([sim_dir], out, engine="dask", client=client, k=2)
    assert [len(c) for c in task_chunks(tasks, 2)] == [3] * 8  # 24 partitions, 8 Dask tasks on 2 workers
    assert res.computed == len(tasks) == 24 and not res.failed
    assert len(list(out.glob("*.parquet"))) == 24
    _assert_tables_equal(read_archive(out), serial_table)
    # one task of a chunk raises: it is reported, its chunk-mates before and after it are written
    out = tmp_path / "one_bad.parquet"
    planned = plan_archive(find_captures([sim_dir]), out, chain_settings(peak_grouping=False), frames_per_task=2)[0]
    bad = planned[4]  # the middle one of the second chunk
    tasks, res = _archive([sim_dir], out, engine="dask", client=client, k=2, task_fn=_fail_one(bad.partition))
    assert res.computed == 23 and list(res.failed) == [bad.capture_path]
    assert "ValueError: this partition's task broke" in res.failed[bad.capture_path]
    assert {f.name for f in out.glob("*.parquet")} == {t.partition for t in tasks} - {bad.partition}


def _worker_chains():
    """``{id: chain settings (JSON)}`` of the chains this process keeps (fmcw.archive.tasks' per-process cache)."""
    from fmcw.archive import tasks

    return {id(chain): key[2] for key, chain in tasks._CHAIN_CACHE.items()}


def test_each_worker_builds_the_chain_of_a_profile_once(sim_dir, client, tmp_path):
    _archive([sim_dir], tmp_path / "a.parquet", engine="dask", client=client, k=2)  # one profile
    import json

    mine = json.dumps(chain_settings(peak_grouping=False), sort_keys=True)
    before = client.run(_worker_chains)
    assert len(before) == 2
    assert all(list(chains.values()).count(mine) == 1 for chains in before.values())  # one chain for both captures
    _archive([sim_dir], tmp_path / "b.parquet", engine="dask", client=client, k=2)  # 24 more tasks
    assert client.run(_worker_chains) == before  # the same chain objects: none built again, in any task


def _kill_once(marker):
    def fn(task, out_dir):
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return run_task(task, out_dir)
        os.close(fd)
        os._exit(17)  # the worker process dies mid-run, before writing its partition

    return fn


def test_worker_killed_mid_run_result_complete_without_duplicates(sim_dir, serial_table, client, tmp_path):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    marker = tmp_path / "killed"
    out = tmp_path / "killed.parquet"
    tasks, res = _archive([sim_dir], out, engine="dask", client=client, task_fn=_kill_once(str(marker)))
    assert marker.exists()  # a worker did die
    assert res.computed == len(tasks) and not res.failed
    t = read_archive(out)
    keys = list(zip(t["capture_id"].to_pylist(), t["frame_index"].to_pylist(), t["point_index"].to_pylist()))
    assert len(keys) == len(set(keys))
    _assert_tables_equal(t, serial_table)
    client.wait_for_workers(2, timeout=60)


class _Crash(BaseException):
    """The process dies mid-run (not one capture's failure, which is reported and skipped)."""


def test_rerun_after_partial_run_computes_only_missing_partitions(sim_dir, serial_table, tmp_path):
    out = tmp_path / "partial.parquet"
    ran = []

    def crash_after_two(task, out_dir):
        if len(ran) == 2:
            (Path(out_dir) / f".tmp-deadbeef-{task.partition}").write_bytes(b"half a partition")
            raise _Crash("the machine went down")
        ran.append(task.partition)
        return run_task(task, out_dir)

    with pytest.raises(_Crash):
        _archive([sim_dir], out, task_fn=crash_after_two)
    assert len([f for f in out.glob("*.parquet") if not f.name.startswith(".")]) == 2
    again = []

    def count(task, out_dir):
        again.append(task.partition)
        return run_task(task, out_dir)

    tasks, res = _archive([sim_dir], out, task_fn=count)
    assert res.existing == 2 and res.computed == len(again) == 4
    assert not set(again) & set(ran)
    assert not list(out.glob(".tmp-*"))
    _assert_tables_equal(read_archive(out), serial_table)
    tasks, res = _archive([sim_dir], out, task_fn=count)  # nothing left to do
    assert tasks == [] and res.existing == 6 and res.computed == 0


def _copy_capture(src_dir, dst_dir):
    dst_dir.mkdir(parents=True)
    for f in src_dir.iterdir():
        shutil.copy(f, dst_dir / f.name)
    return dst_dir / "adc_data.bin"


def test_corrupt_capture_reported_others_complete(sim_dir, serial_table, tmp_path, capsys):
    bad = _copy_capture(sim_dir / "R-1", tmp_path / "bad" / "cut")
    with open(bad, "r+b") as f:
        f.truncate(os.path.getsize(bad) - 1000)  # cut: differs from its sidecar's size
    noprof = tmp_path / "bad" / "noprofile" / "adc_data.bin"
    noprof.parent.mkdir()
    shutil.copy(sim_dir / "R-1" / "adc_data.bin", noprof)  # no sidecar, no --cfg: refused
    out = tmp_path / "mixed.parquet"
    rc = main(["archive", "process", str(sim_dir), str(tmp_path / "bad"), "-o", str(out), "--engine", "serial",
               "--frames-per-task", str(K), "--no-peak-grouping", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"skipped {bad.resolve()}" in err and "bytes" in err
    assert f"skipped {noprof.resolve()}" in err and "--cfg" in err
    assert "2 of 4 captures" in err
    _assert_tables_equal(read_archive(out), serial_table)


def test_no_usable_capture_is_one_error_and_no_archive(sim_dir, tmp_path, capsys):
    bad = _copy_capture(sim_dir / "R-1", tmp_path / "bad" / "cut")
    with open(bad, "r+b") as f:
        f.truncate(os.path.getsize(bad) - 1000)  # differs from its sidecar's size
    noprof = tmp_path / "bad" / "noprofile" / "adc_data.bin"
    noprof.parent.mkdir()
    shutil.copy(sim_dir / "R-1" / "adc_data.bin", noprof)
    out = tmp_path / "none.parquet"
    rc = main(["archive", "process", str(tmp_path / "bad"), "-o", str(out), "--engine", "serial", "--quiet"])
    err = capsys.readouterr().err.splitlines()
    errors = [e for e in err if e.startswith("fmcw: error:")]
    assert rc == 2 and len(errors) == 1 and "none of the 2 captures could be processed" in errors[0]
    assert len(err) == 2 and err[0].startswith("fmcw archive process: skipped ")  # the other one's reason
    assert not out.exists()  # nothing to write: no empty archive folder left behind


def test_dask_skips_corrupt_capture(sim_dir, serial_table, client, tmp_path):
    bad = _copy_capture(sim_dir / "R-2", tmp_path / "bad" / "R-2")
    (bad.parent / "adc_data.bin.cfg").write_text("this is not a profile\n")  # changed since: SHA-256 differs
    out = tmp_path / "mixed.parquet"
    tasks, res = _archive([sim_dir, bad], out, engine="dask", client=client)
    assert list(res.failed) == [str(bad.resolve())] and "SHA-256" in res.failed[str(bad.resolve())]
    _assert_tables_equal(read_archive(out), serial_table)


def test_other_settings_into_the_same_folder_are_refused(sim_dir, tmp_path):
    out = tmp_path / "o.parquet"
    _archive([sim_dir / "R-1"], out)
    tasks, res = _archive([sim_dir / "R-1"], out, settings=chain_settings())  # peak grouping back on
    assert tasks == [] and "other chain settings" in next(iter(res.failed.values()))
    tasks, res = _archive([sim_dir / "R-1"], out, k=5)
    assert tasks == [] and "--frames-per-task" in next(iter(res.failed.values()))


@pytest.mark.parametrize("argv, words", [
    (["--frames-per-task", "0"], "--frames-per-task = 0"),
    (["--engine", "serial", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler"),
    (["--workers", "0"], "--workers = 0"),
    (["--pfa", "2"], "pfa"),
    (["--position-m", "1,2"], "--position-m"),
])
def test_bad_options_exit_2_with_one_line(sim_dir, tmp_path, capsys, argv, words):
    rc = main(["archive", "process", str(sim_dir / "R-1"), "-o", str(tmp_path / "o.parquet"), "--quiet"] + argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("fmcw: error:") and words in err[0]


def test_bad_sources_exit_2(tmp_path, capsys):
    assert main(["archive", "process", str(tmp_path / "missing"), "-o", str(tmp_path / "o")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["archive", "process", str(tmp_path / "empty"), "-o", str(tmp_path / "o")]) == 2
    assert "without captures" in capsys.readouterr().err


def test_points_table_trains_like_a_recording(sim_dir, tmp_path):
    """The pose loader pairs R-1/R-2 and skeletons by time stamp: frame k gets skeleton k of fmcw simulate."""
    from pose.data import load_dataset

    out = tmp_path / "pose.parquet"
    settings = chain_settings(peak_grouping=False)
    _archive([sim_dir], out, settings=settings)
    sk = np.load(sim_dir / "skeleton.npz")
    ds = load_dataset(f"points:{out}", skeletons=str(sim_dir / "skeleton.npz"))
    assert len(ds) == N_FRAMES and ds.clouds_xz is not None
    np.testing.assert_array_equal(ds.joints_m, sk["joints"].astype(np.float32))
    np.testing.assert_allclose(ds.timestamp_s, sk["timestamp_utc_ns"] / 1e9, atol=1e-6)
    t = read_archive(out)
    r1 = t.filter(pa.compute.equal(t["capture_id"], ds.meta["source"]))
    assert ds.clouds.counts.tolist() == np.bincount(r1["frame_index"].to_numpy(), minlength=N_FRAMES).tolist()
    with pytest.raises(Exception, match="--skeletons"):
        load_dataset(f"points:{out}")


def test_import_fmcw_without_dask_and_pyarrow():
    import subprocess

    code = ("import sys; sys.modules['dask'] = sys.modules['distributed'] = sys.modules['pyarrow'] = None; "
            "import fmcw, fmcw.archive; from fmcw.cli import build_parser; build_parser(); "
            "from fmcw.archive.parquet import schema\n"
            "try:\n    schema()\nexcept fmcw.errors.FmcwError as e:\n    print('refused:', e)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "refused:" in r.stdout and "archive" in r.stdout


def test_every_archive_command_offers_the_engines_the_engine_runs():
    import argparse

    from fmcw.archive.engine import ENGINES
    from fmcw.cli.archive_cmd import _add_engine_options

    p = argparse.ArgumentParser()
    _add_engine_options(p, "address")
    action = next(a for a in p._actions if a.dest == "engine")
    assert tuple(action.choices) == ENGINES and action.default in ENGINES


@pytest.mark.parametrize("n_tasks", [1, 5, 7, 24, 40, 120, 121, 500])
@pytest.mark.parametrize("threads", [1, 2, 3, 8])
def test_task_chunks_keep_order_and_fill_every_round_of_workers(n_tasks, threads):
    from fmcw.archive.engine import CHUNK_TASKS_MAX, task_chunks

    chunks = task_chunks(list(range(n_tasks)), threads)
    assert [t for c in chunks for t in c] == list(range(n_tasks))  # each task once, in order
    sizes = [len(c) for c in chunks]
    assert max(sizes) <= CHUNK_TASKS_MAX and max(sizes) - min(sizes) <= 1
    # whole rounds: the last Dask tasks keep every worker busy, unless each task is a chunk already
    assert len(chunks) % threads == 0 or len(chunks) == n_tasks
