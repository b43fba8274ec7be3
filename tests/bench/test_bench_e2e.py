"""fmcw bench e2e: the JSON interface, on a small profile and a tiny network (a few frames, in process)."""

import pytest


def test_e2e_json_keys_and_backends(small_cfg, tiny_model_path, tmp_path):
    from bench.e2e import format_result, measure

    cfg = tmp_path / "small.cfg"
    cfg.write_text(small_cfg.to_text())
    r = measure(str(cfg), str(tiny_model_path), frames=6, scene_frames=2, backend_repeat=3, workers=1, no_temporal=True)
    assert set(r["e2e"]) == {"median_ms", "p99_ms"} and r["e2e"]["p99_ms"] >= r["e2e"]["median_ms"] > 0
    assert set(r["stages"]) == {"chain_r1", "chain_r2", "encode", "model"}
    assert set(r["backends"]) == {"eager", "torchscript", "int8", "lowrank", "onnx"}
    assert r["backends"]["eager"]["mean_abs_diff_cm"] == 0.0
    ok = {k for k, v in r["backends"].items() if not v.get("error") and v["mean_abs_diff_cm"] <= 0.1}
    assert r["backend"] in ok
    assert min(r["backends"][k]["median_ms"] for k in ok) == r["backends"][r["backend"]]["median_ms"]
    assert r["frames_per_s_one_core"] == pytest.approx(1e3 / r["e2e"]["median_ms"])
    assert r["frames_per_s_all_cores"] > 0
    assert "backend" in format_result(r)


def _points_checkpoint(path, window):
    """A tiny untrained two-radar point-set checkpoint (``fmcw pose train --model points``) of ``window`` frames."""
    import numpy as np
    import torch

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.encode import PointEncoder
    from pose.model import PointNet, PointNetConfig

    torch.manual_seed(0)
    net = PointNet(PointNetConfig(window=window, point_mlp=(8, 16), frame_features=16, temporal_hidden=16,
                                  hidden=(16,))).eval()
    enc = PointEncoder(bounds={"x_m": (-3.0, 3.0), "y_m": (0.0, 6.0), "z_m": (-1.0, 3.0), "velocity_mps": (-2.0, 2.0),
                               "power_db": (0.0, 80.0)})
    save_checkpoint(path, PoseModel(net, enc, np.zeros((25, 3), np.float32), info={"two_radar": True}))
    return path


@pytest.mark.parametrize("window", [1, 3])
def test_e2e_runs_a_point_set_checkpoint(small_cfg, tmp_path, window):
    from bench.e2e import format_result, measure
    from pose.inference import BACKENDS, TEMPORAL_BACKENDS

    cfg = tmp_path / "small.cfg"
    cfg.write_text(small_cfg.to_text())
    path = _points_checkpoint(tmp_path / "points.pt", window)
    r = measure(str(cfg), str(path), frames=6, scene_frames=2, backend_repeat=3, workers=1, no_temporal=True)
    assert r["stages"]["encode"] > 0 and r["model"] == str(path)
    assert set(r["backends"]) == set(BACKENDS if window == 1 else TEMPORAL_BACKENDS)
    assert not r["backends"]["eager"]["error"] and r["backends"]["eager"]["mean_abs_diff_cm"] == 0.0
    if window > 1:  # a rolling window: the temporal figures are the main run's
        assert r["temporal"]["window"] == window and r["temporal"]["e2e"] == r["e2e"]
    else:
        assert r["temporal"] is None
    assert "backend" in format_result(r)


def test_e2e_times_a_point_set_checkpoint_as_the_temporal_model(small_cfg, tiny_model_path, tmp_path):
    from bench.e2e import measure
    from fmcw.errors import ParameterError

    cfg = tmp_path / "small.cfg"
    cfg.write_text(small_cfg.to_text())
    path = _points_checkpoint(tmp_path / "points3.pt", 3)
    r = measure(str(cfg), str(tiny_model_path), frames=4, scene_frames=2, backend_repeat=2, workers=1,
                temporal_model=str(path))
    assert r["temporal"]["model"] == str(path) and r["temporal"]["window"] == 3
    assert r["temporal"]["e2e"]["median_ms"] > 0
    single = _points_checkpoint(tmp_path / "points1.pt", 1)
    with pytest.raises(ParameterError, match="single frames"):
        measure(str(cfg), str(tiny_model_path), frames=2, scene_frames=2, backend_repeat=2, workers=1,
                temporal_model=str(single))
