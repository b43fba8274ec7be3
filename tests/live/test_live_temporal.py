"""The temporal model live: its rolling window against the offline windows, gaps, the session, the CLI, bench e2e."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fmcw.pointcloud import PointCloud, save_npz
from live.inference import TEMPORAL_BACKENDS, RollingWindow, build_backend, compare_backends
from pose.data.windows import window_indices_from_times


def _frames(n, seed=1):
    rng = np.random.default_rng(seed)
    return (rng.random((n, 2, 3, 16, 16)) * (rng.random((n, 2, 3, 16, 16)) < 0.2)).astype(np.float32)


@pytest.mark.parametrize("which", ["temporal", "temporal_newest"])
def test_rolling_window_equals_the_offline_causal_windows_gaps_included(which, request):
    """Streaming frame by frame gives what evaluation computes from the whole recording's windows
    (with and without the newest frame's own path, whose features the window caches beside the others)."""
    temporal = request.getfixturevalue(which)
    x = _frames(9)
    t = np.array([0.0, 0.05, 0.10, 0.15, 0.20, 0.60, 0.65, 0.70, 0.75])  # a 0.4 s gap: a new run at frame 5
    offline = temporal.predict_windows(x, window_indices_from_times(t, temporal.window))
    f = RollingWindow(temporal.net)
    starts = [f.observe_time(ti) for ti in t[:1]]
    live = [f(x[:1])[0]]
    for k in range(1, len(t)):
        starts.append(f.observe_time(t[k]))
        live.append(f(x[k : k + 1])[0])
    assert starts == [True, False, False, False, False, True, False, False, False] and f.runs == 2
    np.testing.assert_allclose(np.stack(live), offline, atol=1e-5)
    # without the gap reset frame 5's window would hold frames 3 and 4: a different answer
    g = RollingWindow(temporal.net)
    assert np.abs(g(x)[5] - offline[5]).max() > 1e-4


def test_rolling_window_resets_on_time_going_back_and_given_period(temporal):
    f = RollingWindow(temporal.net, period_s=0.05)
    assert f.observe_time(1.0) and not f.observe_time(1.05) and f.observe_time(1.05)  # a repeated stamp
    assert f.observe_time(0.0)  # a looped replay starts again
    assert not f.observe_time(0.07) and f.observe_time(0.2)  # 0.13 s > 1.5 x 0.05 s
    with pytest.raises(ValueError, match="period_s"):
        RollingWindow(temporal.net, period_s=0)


@pytest.mark.parametrize("which", ["temporal", "temporal_newest"])
def test_temporal_backends_int8_close_to_fp32_and_others_refused(which, request):
    temporal = request.getfixturevalue(which)
    x = _frames(12)
    table = compare_backends(temporal.net, x, repeat=3)
    assert set(table) == set(TEMPORAL_BACKENDS)
    assert table["eager"]["mean_abs_diff_cm"] == 0.0 and table["int8"]["error"] is None
    assert table["int8"]["mean_abs_diff_cm"] < 1.0
    with pytest.raises(ValueError, match="temporal model"):
        build_backend("lowrank", temporal.net, temporal.encoder.input_shape)


def test_live_session_runs_the_temporal_model(small_cfg, temporal):
    from live.pipeline import LiveSession
    from live.sources import SimSource, simulated_frames

    frames, _, sc = simulated_frames(small_cfg, "arms", 4, 1, 120)
    src = SimSource(small_cfg, frames=frames, speed=20.0, duration_frames=10)
    src.mountings = {r.name: r.mounting for r in sc.radars}
    predict = build_backend("eager", temporal.net, temporal.encoder.input_shape)
    out = []
    s = LiveSession(src, temporal, predict, on_output=out.append, queue_frames=64)
    s.start()
    s.run(30.0)
    s.stop()
    assert not s.errors and src.error is None and len(out) == 10
    assert all(np.isfinite(o["joints_m"]).all() for o in out)
    assert predict.runs == 1  # the warm-up frame was forgotten; one unbroken stream


def _fmcw(*args):
    return subprocess.run([sys.executable, "-m", "fmcw", *args], capture_output=True, text=True, timeout=600)


def test_cli_live_with_a_temporal_checkpoint(temporal_path, tmp_path):
    save_npz(tmp_path / "r1.npz", [PointCloud.from_fields(k, 0.05 * k, x_m=[0.0], y_m=[3.0], z_m=[1.0])
                                   for k in range(12)])
    common = ("live", "--model", str(temporal_path), "--replay", str(tmp_path / "r1.npz"), "--replay-r2",
              str(tmp_path / "r1.npz"), "--speed", "2", "--queue-frames", "64", "--no-web", "--json", "--quiet")
    r = _fmcw(*common)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["skeletons"] == 12 and m["backend"] in TEMPORAL_BACKENDS and set(m["backends"]) == set(TEMPORAL_BACKENDS)
    assert m["device"] == "cpu"  # --device auto without a GPU
    r = _fmcw(*common, "--backend", "lowrank")
    assert r.returncode == 2 and "temporal model" in r.stderr and r.stderr.count("\n") == 1
    import torch

    if not torch.cuda.is_available():
        r = _fmcw(*common, "--device", "cuda")
        assert r.returncode == 2 and "no CUDA GPU" in r.stderr and r.stderr.count("\n") == 1


def test_device_backends_give_the_cpu_networks_skeletons(temporal, tiny_model_path):
    """The GPU path (numpy in, the network on the device, numpy out) run on the CPU device gives the same
    skeletons as the CPU backends; CPU-only builds are refused on another device."""
    from pose.checkpoint import load_checkpoint
    from pose.inference import _device_backend

    x = _frames(5)
    on_device = RollingWindow(temporal.net, device="cpu")
    np.testing.assert_allclose(on_device(x), RollingWindow(temporal.net)(x), atol=1e-6)
    model = load_checkpoint(tiny_model_path)
    frames = _frames(3)
    np.testing.assert_allclose(_device_backend(model.net, "cpu")(frames),
                               build_backend("eager", model.net, model.encoder.input_shape)(frames), atol=1e-6)
    with pytest.raises(Exception, match="only the eager backend"):
        build_backend("int8", model.net, model.encoder.input_shape, device="cuda")
    with pytest.raises(Exception, match="runs on the CPU"):
        RollingWindow(temporal.net, optimise=True, device="cuda")


def test_bench_e2e_times_the_temporal_model(small_cfg, tiny_model_path, temporal_path, tmp_path):
    from bench.e2e import format_result, measure

    cfg = tmp_path / "small.cfg"
    cfg.write_text(small_cfg.to_text())
    kw = {"frames": 6, "scene_frames": 2, "backend_repeat": 3, "workers": 1}
    r = measure(str(cfg), str(tiny_model_path), temporal_model=str(temporal_path), **kw)
    t = r["temporal"]
    assert t["window"] == 3 and t["backend"] in TEMPORAL_BACKENDS and t["target_model_ms"] == 2.0
    assert t["e2e"]["median_ms"] > t["model_ms"]["median_ms"] > 0
    assert "temporal model" in format_result(r)
    r = measure(str(cfg), str(temporal_path), **kw)  # the main model temporal: `temporal` is the main run
    assert r["temporal"]["e2e"] == r["e2e"] and set(r["backends"]) == set(TEMPORAL_BACKENDS)
    assert measure(str(cfg), str(tiny_model_path), no_temporal=True, **kw)["temporal"] is None
    with pytest.raises(ValueError, match="not a temporal"):
        measure(str(cfg), str(tiny_model_path), temporal_model=str(tiny_model_path), **kw)


@pytest.mark.parametrize("window", [1, 3])
def test_cli_live_runs_a_point_set_model(tmp_path, window):
    """``fmcw live`` takes a point-set model (issue 20's --model points), one frame or a causal window: the live
    skeletons equal the model's own on the same replayed points, frame by frame."""
    import torch

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.data import Clouds, PoseDataset
    from pose.encode import PointEncoder
    from pose.model import PointNet, PointNetConfig, TemporalPredictor

    clouds = [PointCloud.from_fields(k, 0.05 * k, x_m=[0.1 * np.sin(k), -0.2], y_m=[3.0, 3.1 + 0.01 * k],
                                     z_m=[1.0, 0.5], velocity_mps=[0.1, -0.1]) for k in range(12)]
    save_npz(tmp_path / "r1.npz", clouds)
    torch.manual_seed(window)
    net = PointNet(PointNetConfig(window=window, max_points=8, point_mlp=(8, 16), frame_features=16,
                                  temporal_hidden=16, hidden=(16,))).eval()
    mean = np.zeros((25, 3), np.float32)
    mean[:, 1], mean[:, 2] = 3.0, np.linspace(0.1, 1.7, 25)
    net.set_target_stats(torch.from_numpy(mean.reshape(-1)), torch.full((75,), 0.3))
    pts = np.array([[-1.0, 0.0, -1.0, -2.0, 0.0], [1.0, 6.0, 3.0, 2.0, 80.0]], np.float32)
    enc = PointEncoder(max_points=8).fit(PoseDataset(Clouds.from_list([pts]), np.zeros((1, 25, 3), np.float32)))
    save_checkpoint(tmp_path / "points.pt", PoseModel(net, enc, mean, info={"two_radar": True}))
    r = _fmcw("live", "--model", str(tmp_path / "points.pt"), "--replay", str(tmp_path / "r1.npz"), "--replay-r2",
              str(tmp_path / "r1.npz"), "--speed", "2", "--queue-frames", "64", "--no-web", "--json", "--quiet",
              "--backend", "eager", "--record", str(tmp_path / "rec"))
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["skeletons"] == 12
    with np.load(tmp_path / "rec" / "skeletons_00000.npz") as z:
        live = z["joints_m"]
    # offline: the same clouds (R-1 and, as R-2, the same file) through the encoder and the model, frame by frame
    def xyzp(c):
        return np.stack([c.points["x_m"], c.points["y_m"], c.points["z_m"], c.points["velocity_mps"],
                         np.zeros(len(c), np.float32)], axis=1).astype(np.float32)

    step = TemporalPredictor(net) if window > 1 else None
    for k, c in enumerate(clouds):
        x = enc.encode_clouds(Clouds.from_list([xyzp(c)]), Clouds.from_list([xyzp(c)]))
        with torch.no_grad():
            want = step.step(x[0]) if step is not None else net(torch.from_numpy(x)).numpy().reshape(25, 3)
        np.testing.assert_allclose(live[k], np.asarray(want).reshape(25, 3), atol=1e-4)
