"""``fmcw bench capture --codec``: every candidate decodes back byte for byte, and the default is the best ratio."""

from __future__ import annotations

import argparse

import pytest

pytest.importorskip("pyarrow", reason="compressed captures need pyarrow (the archive extra)")


def test_codec_benchmark_on_a_simulated_walk(tmp_path):
    from bench.capture_codec import CANDIDATES, format_codec, run_codec
    from fmcw.config import load_config
    from fmcw.simulate import run_simulation

    run_simulation(load_config(None), "walk", 3, 0, tmp_path / "sim")
    src = tmp_path / "sim" / "R-1" / "adc_data.bin"
    result = run_codec(argparse.Namespace(files=[str(src)], repeats=0, sim_frames=3))
    (row,) = result["captures"]
    codecs = row["codecs"]
    assert set(codecs) == {name for name, *_ in CANDIDATES}
    assert all(c["lossless"] for c in codecs.values())
    default = codecs[CANDIDATES[0][0]]
    assert default["predict"] == "mean-chirp" and default["planes"]
    # a plane is stored raw only where zstd saves < 10 % of it, so at most 10 % of one zstd frame's ratio goes
    assert 0.9 * codecs["meanchirp/tx+zz+shuffle+zstd1"]["ratio"] <= default["ratio"]
    # each TX's mean chirp removes the static room: better than no prediction and than one mean over both TX
    assert default["ratio"] > codecs["zz+shuffle+zstd1"]["ratio"] > row["zstd1_alone_ratio"]
    assert default["ratio"] > codecs["meanchirp(all tx)+zz+shuffle+zstd1"]["ratio"]
    assert row["process_ms_per_frame"]["raw"] > 0 and row["process_ms_per_frame"]["compressed"] > 0
    assert len(row["process_ms_per_frame"]["load_average_1min"]) == 2
    assert "process:" in format_codec(result)
