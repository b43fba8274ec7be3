"""``fmcw process``, ``fmcw plot`` and ``fmcw bench chain`` on small simulated captures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.pointcloud import POINT_FIELDS, load_npz
from fmcw.simulate import Scatterer, point_target, simulate_frame


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A 4-frame studio capture of two targets with a 32-loop profile, and its .cfg."""
    from fmcw.capture import write_capture

    root = tmp_path_factory.mktemp("cap")
    cfg = RadarConfig.default().replace(n_loops=32)
    cfg_path = root / "small.cfg"
    cfg.write(cfg_path)
    sc = Scatterer.concatenate([point_target(2.0, 1.0, 15.0, rcs_dbsm=5.0), point_target(3.5, -1.5, -30.0, rcs_dbsm=5.0)])
    frames = [simulate_frame(cfg, sc, frame_index=k, seed=1) for k in range(4)]
    path = root / "adc_data.bin"
    write_capture(path, frames, cfg, format="studio")
    return cfg, cfg_path, path


def test_process_writes_npz(small, tmp_path, capsys):
    cfg, cfg_path, cap = small
    out = tmp_path / "points.npz"
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(out), "--quiet"]) == 0
    clouds = load_npz(out)
    assert len(clouds) == 4 and [c.frame for c in clouds] == [0, 1, 2, 3]
    assert all(len(c) >= 2 for c in clouds)
    assert clouds[2].timestamp_s == pytest.approx(2 * cfg.frame_period_s)
    with np.load(out) as z:
        assert set(POINT_FIELDS) | {"frame_offsets", "provenance"} <= set(z.files)


def test_process_json_lines(small, capsys):
    _, cfg_path, cap = small
    assert main(["process", str(cap), "--cfg", str(cfg_path), "--json-lines", "--frames", "1:3"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    objs = [json.loads(line) for line in lines]
    # first a header with the same provenance the NPZ stores, then one object per frame
    prov = objs.pop(0)["provenance"]
    assert prov["producer"] == "fmcw process" and prov["source"]["path"] == str(cap.resolve())
    assert prov["source"]["size_bytes"] == cap.stat().st_size and "profileCfg" in prov["profile"]["text"]
    assert prov["chain"]["peak_grouping"] is True and prov["mounting"]["axes"] == "board"
    assert [o["frame"] for o in objs] == [1, 2]
    pt = objs[0]["points"][0]
    assert set(pt) == set(POINT_FIELDS)


@pytest.mark.parametrize("kind", ["range", "range-doppler", "range-azimuth", "points"])
def test_plot_kinds(small, tmp_path, kind):
    _, cfg_path, cap = small
    out = tmp_path / f"{kind}.png"
    assert main(["plot", str(cap), "--cfg", str(cfg_path), "--frame", "-1", "--kind", kind, "-o", str(out)]) == 0
    assert out.stat().st_size > 1000 and out.read_bytes()[:4] == b"\x89PNG"


def test_errors_exit_2(small, tmp_path, capsys):
    _, cfg_path, cap = small
    assert main(["plot", str(cap), "--cfg", str(cfg_path), "--frame", "7", "-o", str(tmp_path / "x.png")]) == 2
    assert "--frame" in capsys.readouterr().err
    assert main(["process", str(tmp_path / "missing.bin"), "--cfg", str(cfg_path), "-o", str(tmp_path / "p.npz")]) == 2


def test_bench_chain_measures(small):
    from bench.chain import format_result, measure

    _, cfg_path, _ = small
    res = measure(str(cfg_path), frames=5, reference_frames=2, scene_frames=2)
    for key in ("chain", "reference"):
        assert res[key]["median_ms"] > 0 and res[key]["p99_ms"] >= res[key]["median_ms"]
    assert res["fft_bound"]["median_ms"] > 0
    assert res["speedup"] == pytest.approx(res["reference"]["median_ms"] / res["chain"]["median_ms"])
    assert set(res["stages"]) == {"convert", "range_fft", "doppler", "cfar", "locate"}
    assert "speedup" in format_result(res)


def test_process_with_r2_mounting_gives_world_elevation(small, tmp_path):
    """Board turned -90 deg about boresight at 1 m height: board azimuth becomes world height."""
    cfg, cfg_path, cap = small
    plain, mounted = tmp_path / "board.npz", tmp_path / "world.npz"
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(plain), "--quiet"]) == 0
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(mounted), "--quiet",
                 "--roll-deg", "-90", "--position-m", "0,0,1"]) == 0
    a, b = load_npz(plain)[0], load_npz(mounted)[0]
    np.testing.assert_allclose(b.z_m, 1.0 + a.x_m, atol=1e-5)
    np.testing.assert_allclose(b.y_m, a.y_m, atol=1e-5)
    np.testing.assert_allclose(b.x_m, 0.0, atol=1e-5)


def test_process_rejects_a_bad_position(small, tmp_path, capsys):
    _, cfg_path, cap = small
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(tmp_path / "p.npz"),
                 "--position-m", "1,2"]) == 2
    assert "--position-m" in capsys.readouterr().err


def test_process_without_peak_grouping_keeps_more_detections(small, tmp_path):
    _, cfg_path, cap = small
    a, b = tmp_path / "grouped.npz", tmp_path / "all.npz"
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(a), "--quiet"]) == 0
    assert main(["process", str(cap), "--cfg", str(cfg_path), "-o", str(b), "--quiet", "--no-peak-grouping"]) == 0
    grouped, every = load_npz(a), load_npz(b)
    # a point target's CFAR detections spread over neighbouring cells; grouping keeps only the peak
    assert all(len(e) > len(g) for g, e in zip(grouped, every))
    for g, e in zip(grouped, every):
        assert set(zip(g.points["range_bin"], g.points["doppler_bin"])) <= set(
            zip(e.points["range_bin"], e.points["doppler_bin"]))
