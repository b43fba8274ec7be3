"""``fmcw bench pose``: the JSON layout (timings are not checked: this is not a timed test)."""

import argparse

from bench import pose as bench_pose


def test_bench_pose_json_layout():
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    bench_pose.add_arguments(p)
    args = p.parse_args(["--repeat", "3", "--warmup", "1", "--no-temporal",
                         "--variants", "eager,int8,lowrank16_int8_torchscript,lowrank16_conv8_int8_torchscript,nope"])
    r = bench_pose.run(args)
    assert set(r["variants"]) == {"eager", "int8", "lowrank16_int8_torchscript", "lowrank16_conv8_int8_torchscript", "nope"}
    for name in ("eager", "int8", "lowrank16_int8_torchscript", "lowrank16_conv8_int8_torchscript"):
        v = r["variants"][name]
        assert v["batch1_median_ms"] > 0 and v["batch1_p99_ms"] >= v["batch1_median_ms"]
        assert v["batch256_frames_per_s"] > 0
        assert v["mae_cm_17_delta"] is None  # no trained model and data given
    assert r["variants"]["eager"]["max_abs_diff_cm"] == 0.0
    assert r["variants"]["nope"]["error"]
    assert "eager" in bench_pose.format_result(r)


def test_bench_pose_times_a_compressed_checkpoint(tmp_path):
    import numpy as np
    import torch

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.compress import compress_mmpose
    from pose.model import MmPoseNet

    torch.manual_seed(0)
    small = compress_mmpose(MmPoseNet().eval(), conv_ranks=(0, 0, 8), dense_rank=16)
    path = tmp_path / "small.pt"
    save_checkpoint(path, PoseModel(small, None, np.zeros((25, 3), np.float32), {}, {}))
    p = argparse.ArgumentParser()
    bench_pose.add_arguments(p)
    r = bench_pose.run(p.parse_args(["--repeat", "3", "--warmup", "1", "--compressed", str(path), "--no-temporal",
                                     "--variants", "eager,compressed,compressed_int8_torchscript"]))
    for name in ("compressed", "compressed_int8_torchscript"):
        assert r["variants"][name]["batch1_median_ms"] > 0, r["variants"][name]
        assert r["variants"][name]["max_abs_diff_cm"] > 0  # another network than eager's
    assert r["compressed"] == str(path)
    r = bench_pose.run(p.parse_args(["--repeat", "2", "--warmup", "1", "--variants", "compressed", "--no-temporal"]))
    assert "needs --compressed" in r["variants"]["compressed"]["error"]


def test_bench_pose_temporal_rolling_window(tmp_path):
    import numpy as np

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.model import TemporalConfig, TemporalNet

    net = TemporalNet(TemporalConfig(window=4, conv_channels=(4, 8), frame_features=16, temporal_hidden=16,
                                     hidden=(16,), temporal="gru"))
    path = tmp_path / "t.pt"
    save_checkpoint(path, PoseModel(net, None, np.zeros((25, 3), np.float32), {}, {}))
    p = argparse.ArgumentParser()
    bench_pose.add_arguments(p)
    r = bench_pose.run(p.parse_args(["--repeat", "3", "--warmup", "1", "--variants", "eager", "--model", str(path)]))
    t = r["temporal"]
    assert t["window"] == 4 and t["temporal"] == "gru" and t["model"] == str(path)
    for key in ("rolling_eager_median_ms", "rolling_int8_torchscript_median_ms", "full_window_median_ms"):
        assert t[key] > 0
    assert 0 <= t["int8_torchscript_max_abs_diff_cm"] < 50
    assert r["variants"]["eager"]["batch1_median_ms"] > 0  # mm-Pose variants still run (untrained weights)
    assert "per new frame" in bench_pose.format_result(r)
    r = bench_pose.run(p.parse_args(["--repeat", "2", "--warmup", "1", "--variants", "eager", "--no-temporal"]))
    assert r["temporal"] is None


def test_bench_pose_times_a_point_set_model_per_new_frame(tmp_path):
    import numpy as np

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.model import PointNet, PointNetConfig

    net = PointNet(PointNetConfig(window=3, point_mlp=(8, 16), frame_features=16, temporal_hidden=16, hidden=(16,)))
    path = tmp_path / "p.pt"
    save_checkpoint(path, PoseModel(net, None, np.zeros((25, 3), np.float32), {}, {}))
    p = argparse.ArgumentParser()
    bench_pose.add_arguments(p)
    r = bench_pose.run(p.parse_args(["--repeat", "3", "--warmup", "1", "--variants", "eager", "--model", str(path)]))
    t = r["temporal"]
    assert t["window"] == 3 and t["temporal"] == "point-set" and t["model"] == str(path)
    assert t["rolling_eager_median_ms"] > 0 and 0 <= t["int8_torchscript_max_abs_diff_cm"] < 50
