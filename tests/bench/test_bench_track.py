"""``fmcw bench track``: the tracker's time per frame of 10 synthetic people."""

from __future__ import annotations

import argparse

from bench import track


def test_bench_track_carries_every_person_and_reports_its_time():
    p = argparse.ArgumentParser()
    track.add_arguments(p)
    r = track.run(p.parse_args(["--frames", "40", "--warmup", "5", "--in-process"]))
    # the benchmark means something only while the tracker holds all ten people
    assert r["active_tracks_median"] == 10 and r["points_per_frame"] == 270
    assert 0 < r["frame_min_ms"] <= r["frame_median_ms"] <= r["frame_p90_ms"]
    assert r["frame_median_ms"] < 50.0  # a hang guard only; the 0.2 ms target is for the single-threaded worker
    assert "target 0.2 ms" in track.format_result(r)
