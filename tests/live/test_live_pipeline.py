"""The live pipeline end to end: simulated radars -> chain -> association -> CNN, recording and replay, the CLI."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fmcw.pointcloud import PointCloud, save_npz
from live.inference import build_backend
from live.pipeline import LiveSession
from live.record import Recorder
from live.sources import ReplaySource, SimSource, simulated_frames


@pytest.fixture(scope="module")
def sim_frames(small_cfg):
    frames, joints, sc = simulated_frames(small_cfg, "arms", 6, 1, 120)
    return frames, joints, {r.name: r.mounting for r in sc.radars}


@pytest.fixture(scope="module")
def tiny(tiny_model_path):
    from pose.checkpoint import load_checkpoint

    m = load_checkpoint(tiny_model_path)
    return m, build_backend("eager", m.net, m.encoder.input_shape)


def _run(source, tiny, **kw):
    model, predict = tiny
    out = []
    s = LiveSession(source, model, predict, on_output=out.append, **kw)
    s.start()
    s.run(30.0)
    s.stop()
    return s, out


def test_sim_source_to_skeletons_records_and_replays(small_cfg, sim_frames, tiny, tmp_path):
    frames, _, mounts = sim_frames
    src = SimSource(small_cfg, frames=frames, speed=20.0, duration_frames=12)
    src.mountings = mounts
    rec = Recorder(tmp_path / "rec", src)
    s, out = _run(src, tiny, recorder=rec, queue_frames=64)
    m = s.metrics()
    assert not s.errors and src.error is None
    assert m["pairs"] == 12 and len(out) == 12 and m["unmatched"] == {"R-1": 0, "R-2": 0}
    assert all(q == 0 for q in m["drops"].values())
    assert out[0]["joints_m"].shape == (25, 3) and np.isfinite(out[0]["joints_m"]).all()
    # the person stands in front of the radars: points come out in world axes, above the floor, at depth
    pts = np.concatenate([o["r1"] for o in out])
    assert len(pts) > 0 and 0.5 < np.median(pts[:, 1]) < 6.0
    assert s.rd_map is not None and s.rd_map["u8"].dtype == np.uint8
    for stage in ("chain_r1", "chain_r2", "encode", "model", "e2e"):
        assert m["stages"][stage]["count"] == 12 and m["stages"][stage]["median_ms"] > 0
    doc = json.loads((tmp_path / "rec" / "live.json").read_text())
    assert doc["complete"] and doc["raw"] and doc["metrics"]["pairs"] == 12
    # the recording is a capture that fmcw capture reads, and replays to the same skeletons
    from fmcw.capture import open_capture

    assert len(open_capture(tmp_path / "rec" / "R-1" / "adc_data.bin", small_cfg)) == 12
    rep = ReplaySource(tmp_path / "rec", speed=50.0)
    assert rep.raw and rep.cfg.n_loops == small_cfg.n_loops
    s2, out2 = _run(rep, tiny, queue_frames=64)
    assert len(out2) == 12
    np.testing.assert_allclose(np.stack([o["joints_m"] for o in out2]), np.stack([o["joints_m"] for o in out]),
                               atol=1e-5)
    with np.load(tmp_path / "rec" / "skeletons_00000.npz") as z:
        np.testing.assert_allclose(z["joints_m"], np.stack([o["joints_m"] for o in out]), atol=1e-6)
        assert z["frame_index"].tolist() == list(range(12))


def test_slow_model_drops_oldest_and_counts(small_cfg, sim_frames, tiny):
    import time

    frames, _, mounts = sim_frames
    model, predict = tiny

    def slow(x):
        time.sleep(0.05)
        return predict(x)

    src = SimSource(small_cfg, frames=frames, speed=8.0, duration_frames=40)  # 160 frames/s offered, 20/s served
    src.mountings = mounts
    s = LiveSession(src, model, slow, queue_frames=2)
    s.start()
    s.run(30.0)
    s.stop()
    m = s.metrics()
    assert m["drops"]["pose"] > 0
    assert m["skeletons"] + m["drops"]["pose"] <= m["pairs"]
    assert m["skeletons"] < 40


def test_point_npz_replay_in_world_axes(tiny, tmp_path):
    rng = np.random.default_rng(0)

    def clouds(t0):
        out = []
        for k in range(10):
            n = 20
            out.append(PointCloud.from_fields(k, t0 + 0.05 * k, x_m=rng.normal(0, 0.2, n), y_m=rng.normal(3, 0.2, n),
                                              z_m=rng.uniform(0, 1.8, n), rcs_db=rng.uniform(10, 40, n)))
        return out

    save_npz(tmp_path / "r1.npz", clouds(0.0))
    save_npz(tmp_path / "r2.npz", clouds(0.004))
    src = ReplaySource(tmp_path / "r1.npz", r2_path=tmp_path / "r2.npz", speed=20.0)
    assert src.world and not src.raw
    s, out = _run(src, tiny, queue_frames=64)
    assert len(out) == 10 and s.metrics()["pairs"] == 10
    # world axes are kept as they are (no mounting applied a second time)
    np.testing.assert_allclose(out[0]["r1"][:, 1].mean(), 3.0, atol=0.2)


def test_point_npz_replay_takes_its_axes_from_the_provenance(tmp_path):
    from fmcw.boards import Mounting
    from fmcw.errors import FmcwError
    from fmcw.provenance import onchip_provenance

    c = [PointCloud.from_fields(k, 0.05 * k, x_m=[0.0], y_m=[3.0], z_m=[0.0]) for k in range(3)]
    save_npz(tmp_path / "board.npz", c, provenance=onchip_provenance())  # no mounting: board axes
    save_npz(tmp_path / "world.npz", c, provenance=onchip_provenance(mounting=Mounting(position_m=(0, 0, 1))))
    assert not ReplaySource(tmp_path / "board.npz", r2_path=tmp_path / "board.npz").world
    assert ReplaySource(tmp_path / "world.npz", r2_path=tmp_path / "world.npz").world
    with pytest.raises(FmcwError, match="different axes"):
        ReplaySource(tmp_path / "board.npz", r2_path=tmp_path / "world.npz")


def test_replay_refusals(tmp_path):
    from fmcw.errors import FmcwError

    save_npz(tmp_path / "r1.npz", [PointCloud.empty(0, 0.0)])
    with pytest.raises(FmcwError, match="r2"):
        ReplaySource(tmp_path / "r1.npz")
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(FmcwError, match="not a live recording"):
        ReplaySource(tmp_path / "x.txt")
    with pytest.raises(FmcwError, match="speed"):
        ReplaySource(tmp_path / "r1.npz", r2_path=tmp_path / "r1.npz", speed=0)


def _fmcw(*args, timeout=240):
    return subprocess.run([sys.executable, "-c", "import sys; from fmcw.cli import main; sys.exit(main())", *args], capture_output=True, text=True, timeout=timeout)


def test_cli_live_runs_and_exits_zero(tiny_model_path, tmp_path):
    save_npz(tmp_path / "r1.npz", [PointCloud.from_fields(k, 0.05 * k, x_m=[0.0], y_m=[3.0], z_m=[1.0])
                                   for k in range(20)])
    r = _fmcw("live", "--model", str(tiny_model_path), "--replay", str(tmp_path / "r1.npz"), "--replay-r2",
              str(tmp_path / "r1.npz"), "--speed", "2", "--queue-frames", "64", "--no-web", "--backend", "eager", "--json", "--quiet")
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["skeletons"] == 20 and m["backend"] == "eager"


def test_cli_live_bad_input_exits_2(tiny_model_path, tmp_path):
    r = _fmcw("live", "--model", str(tmp_path / "none.pt"), "--no-web")
    assert r.returncode == 2 and "none.pt" in r.stderr and r.stderr.count("\n") == 1
    r = _fmcw("live", "--model", str(tiny_model_path), "--no-web", "--duration-s", "-1")
    assert r.returncode == 2 and "--duration-s" in r.stderr
    r = _fmcw("live", "--model", str(tiny_model_path), "--no-web", "--source", "board", "--backend", "eager")
    assert r.returncode == 2 and "--r1-cli-port" in r.stderr
