"""``fmcw bench archive``: the JSON layout and its CPU-time figures, on a tiny archive (timings not checked)."""

import pytest

pytest.importorskip("distributed")
pytest.importorskip("pyarrow")


def test_bench_archive_json_layout_and_cpu_time(tmp_path, monkeypatch):
    from bench.archive import format_result, measure

    monkeypatch.setenv("FMCW_CACHE", str(tmp_path))  # the simulated archive is made here
    r = measure(frames=6, captures=3, frames_per_task=2, repeat=1)
    assert r["serial"]["n_frames"] == 18 and r["serial"]["tasks"] == 9
    assert set(r["dask"]["workers"]) == set(r["dask"]["cpu_ms_per_frame_workers"]) == {"1", "2"}
    for cpu in (r["serial"]["cpu_ms_per_frame"], *r["dask"]["cpu_ms_per_frame_workers"].values()):
        assert 0.05 < cpu < 1e4  # a frame of the mm-Pose profile costs a core some tenths of a ms at least
    assert r["per_core_cpu_vs_serial"] == pytest.approx(r["serial"]["cpu_ms_per_frame"]
                                                        / r["dask"]["cpu_ms_per_frame_workers"]["1"])
    assert r["per_core_vs_serial"] == pytest.approx(r["dask"]["workers"]["1"] / r["serial"]["frames_per_s"])
    assert "CPU ms a frame" in format_result(r)
