"""``fmcw bench pose``: the JSON layout (timings are not checked: this is not a timed test)."""

import argparse

from bench import pose as bench_pose


def test_bench_pose_json_layout():
    p = argparse.ArgumentParser()
    p.add_argument("--json", action="store_true")
    bench_pose.add_arguments(p)
    args = p.parse_args(["--repeat", "3", "--warmup", "1", "--variants", "eager,int8,lowrank16_int8_torchscript,lowrank16_conv8_int8_torchscript,nope"])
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
    r = bench_pose.run(p.parse_args(["--repeat", "3", "--warmup", "1", "--compressed", str(path),
                                     "--variants", "eager,compressed,compressed_int8_torchscript"]))
    for name in ("compressed", "compressed_int8_torchscript"):
        assert r["variants"][name]["batch1_median_ms"] > 0, r["variants"][name]
        assert r["variants"][name]["max_abs_diff_cm"] > 0  # another network than eager's
    assert r["compressed"] == str(path)
    r = bench_pose.run(p.parse_args(["--repeat", "2", "--warmup", "1", "--variants", "compressed"]))
    assert "needs --compressed" in r["variants"]["compressed"]["error"]
