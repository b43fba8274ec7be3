"""Low-rank compression: exact at full rank, optimal response error, checkpoints, fine-tuning, CLI."""

import json

import numpy as np
import pytest
import torch

from fmcw.cli import main
from pose.checkpoint import PoseModel, load_checkpoint, save_checkpoint
from pose.compress import compress_mmpose, factorise
from pose.errors import CheckpointError, ParameterError
from pose.model import MmPoseConfig, MmPoseNet, build_model, count_parameters
from pose.train import TrainConfig, _evaluate_loss, train_model

SMALL = MmPoseConfig(image_size=4, conv_channels=(4, 8, 8), hidden=(32, 16, 8))


def _net(seed=0):
    torch.manual_seed(seed)
    return MmPoseNet(SMALL).eval()


def test_full_rank_factorisation_is_exact():
    net = _net()
    x = torch.rand(20, 2, 3, 4, 4)
    # conv ranks min(c_out, 9 c_in) and a full dense rank reproduce the network
    full = compress_mmpose(net, conv_ranks=(4, 8, 8), dense_rank=32, inputs=x)
    with torch.inference_mode():
        np.testing.assert_allclose(full(x).numpy(), net(x).numpy(), atol=1e-5, rtol=0)
    assert count_parameters(full) > count_parameters(net)  # full rank costs more: only low ranks save


def test_weight_factorisation_recovers_a_low_rank_weight():
    rng = np.random.default_rng(1)
    w = torch.from_numpy(rng.normal(size=(12, 3)) @ rng.normal(size=(3, 40))).float()
    a, b = factorise(w, 3)
    assert a.shape == (3, 40) and b.shape == (12, 3)
    np.testing.assert_allclose((b @ a).numpy(), w.numpy(), atol=1e-4)


def test_response_factorisation_minimises_output_error():
    """With inputs in a subspace, the response-based factors beat the weight SVD on those inputs."""
    rng = np.random.default_rng(2)
    w = torch.from_numpy(rng.normal(size=(16, 30))).float()
    basis = rng.normal(size=(30, 4))
    x = torch.from_numpy(rng.normal(size=(500, 4)) @ basis.T).float()  # inputs of rank 4
    y = x @ w.T
    a_svd, b_svd = factorise(w, 4)
    a_resp, b_resp = factorise(w, 4, responses=y)
    err_svd = float(((x @ (b_svd @ a_svd).T - y) ** 2).mean())
    err_resp = float(((x @ (b_resp @ a_resp).T - y) ** 2).mean())
    assert err_resp < 1e-8 * float((y ** 2).mean())  # rank-4 responses: exact
    assert err_svd > 1e3 * max(err_resp, 1e-12)
    # the factors' outer product is a projection of the responses: b has orthonormal columns
    np.testing.assert_allclose((b_resp.T @ b_resp).numpy(), np.eye(4), atol=1e-5)


def test_compressed_model_saves_and_loads(tmp_path):
    net = _net()
    x = torch.rand(8, 2, 3, 4, 4)
    small = compress_mmpose(net, conv_ranks=(0, 0, 3), dense_rank=5, inputs=x)
    assert small.config.conv_ranks == (0, 0, 3) and small.config.dense_rank == 5
    assert count_parameters(small) < count_parameters(net)
    model = PoseModel(small, None, np.zeros((25, 3), np.float32), {}, {})
    path = tmp_path / "small.pt"
    save_checkpoint(path, model)
    again = load_checkpoint(path)
    with torch.inference_mode():
        assert torch.equal(again.net(x), small(x))
    assert again.net.config == small.config


def test_bad_requests_are_refused():
    net = _net()
    with pytest.raises(ParameterError, match="conv rank 9 is outside"):
        compress_mmpose(net, conv_ranks=(0, 0, 9))
    with pytest.raises(ParameterError, match="one entry per convolution"):
        compress_mmpose(net, conv_ranks=(0, 2))
    with pytest.raises(ParameterError, match="dense_rank 33"):
        compress_mmpose(net, dense_rank=33)
    with pytest.raises(ParameterError, match="shape"):
        compress_mmpose(net, dense_rank=4, inputs=torch.rand(3, 2, 3, 8, 8))
    small = compress_mmpose(net, dense_rank=4)
    with pytest.raises(ParameterError, match="already compressed"):
        compress_mmpose(small, dense_rank=2)
    with pytest.raises(ParameterError, match="rank 0"):
        factorise(torch.ones(3, 3), 0)
    with pytest.raises(CheckpointError, match="conv rank"):
        build_model("mmpose", {"image_size": 4, "conv_channels": [4, 8, 8], "conv_ranks": [0, 0, 100]})


def test_fine_tuning_starts_from_the_given_model(toy):
    ds = toy(40)
    cfg = TrainConfig(model="mmpose", epochs=20, batch_size=8, lr=3e-3, image_size=4, seed=0, progress=False)
    base = train_model(ds.take(range(32)), ds.take(range(32, 40)), cfg,
                       model_config={**{k: getattr(SMALL, k) for k in ("image_size", "conv_channels", "hidden")}})
    x = torch.from_numpy(base.encode(ds.take(range(32))))
    small = compress_mmpose(base.net, conv_ranks=(0, 0, 2), dense_rank=2, inputs=x)
    start = PoseModel(small, base.encoder, base.mean_pose_m, base.history, base.info)
    tuned = train_model(ds.take(range(32)), ds.take(range(32, 40)), TrainConfig(
        model="mmpose", epochs=5, batch_size=8, lr=1e-3, image_size=4, seed=0, progress=False), init=start)
    assert tuned.encoder is base.encoder and tuned.net.config == small.config
    assert tuned.info["fine_tuned_from"] == base.info
    # the kept state is never worse on validation than the start (epoch 0 = the start itself)
    start_val = _evaluate_loss(small, torch.from_numpy(base.encode(ds.take(range(32, 40)))),
                               small.standardise(torch.from_numpy(ds.joints_m[32:])), 64)[0]
    assert tuned.info["best_val_loss"] <= start_val + 1e-9
    with pytest.raises(ParameterError, match="same kind"):
        train_model(ds, None, TrainConfig(model="mars", epochs=1, progress=False), init=start)


def test_compress_cli(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    moving_recording(rec, n=50, points=15, velocity=False)
    full = tmp_path / "full.pt"
    points = tmp_path / "points.pt"
    assert main(["pose", "train", "--data", str(rec), "--epochs", "1", "--quiet", "-o", str(points)]) == 0
    capsys.readouterr()
    assert main(["pose", "compress", str(points), "--data", str(rec), "-o", str(tmp_path / "x.pt")]) == 2
    err = capsys.readouterr().err
    assert "is a points model" in err and "parameters" in err and err.count("\n") == 1
    assert main(["pose", "train", "--data", str(rec), "--model", "mmpose", "--epochs", "1", "--quiet",
                 "-o", str(full)]) == 0
    capsys.readouterr()
    small = tmp_path / "small.pt"
    assert main(["pose", "compress", str(full), "--data", str(rec), "--dense-rank", "32", "--conv-ranks", "0,0,8",
                 "--epochs", "1", "--quiet", "--json", "-o", str(small)]) == 0
    out = json.loads(capsys.readouterr().out)
    branch = (3 * 16 * 9 + 16) + (16 * 32 * 9 + 32) + (32 * 8 * 9 + 8 * 64 + 64)  # conv3: 3x3 to 8, 1x1 to 64
    head = 32768 * 32 + (32 * 512 + 512) + (512 * 256 + 256) + (256 * 128 + 128) + (128 * 75 + 75)
    assert out["parameters"] == 16998795 and out["parameters_compressed"] == 2 * branch + head
    assert out["conv_ranks"] == [0, 0, 8] and out["dense_rank"] == 32 and out["fine_tune_epochs"] == 1
    assert 0 < out["calibration_rms_change_cm"] < 100  # rank 32 of 512 changes the outputs, by centimetres
    m = load_checkpoint(small)
    assert m.info["compressed"]["from"] == str(full) and m.net.config.dense_rank == 32
    assert main(["pose", "evaluate", str(small), "--data", str(rec), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_frames"] == 50
    assert main(["pose", "compress", str(small), "--data", str(rec), "-o", str(tmp_path / "x.pt")]) == 2
    assert "already compressed" in capsys.readouterr().err


def test_compress_checkpoint_at_full_rank_changes_nothing(toy, tmp_path):
    from pose.compress import compress_checkpoint

    ds = toy(24)
    cfg = TrainConfig(model="mmpose", epochs=1, batch_size=8, image_size=4, seed=0, progress=False)
    base = train_model(ds.take(range(20)), ds.take(range(20, 24)), cfg,
                       model_config={k: getattr(SMALL, k) for k in ("image_size", "conv_channels", "hidden")})
    out = tmp_path / "full_rank.pt"
    res = compress_checkpoint(base, ds.take(range(20)), output=out, source="base.pt", conv_ranks=(4, 8, 8),
                              dense_rank=32, calibration_frames=7)
    assert res["calibration_frames"] == 7 and res["parameters_compressed"] > res["parameters"]
    assert res["calibration_rms_change_cm"] < 1e-3  # full-rank factors reproduce the network
    assert res["fine_tune_epochs"] == 0 and res["best_epoch"] is None
    saved = load_checkpoint(out)
    assert saved.info["compressed"]["from"] == "base.pt" and saved.net.config.dense_rank == 32
    x = base.encode(ds.take(range(20, 24)))
    np.testing.assert_allclose(saved.predict_inputs(x), base.predict_inputs(x), atol=1e-4)
    with pytest.raises(ParameterError, match="calibration-frames = 0"):
        compress_checkpoint(base, ds, output=tmp_path / "x.pt", calibration_frames=0)
    mars = train_model(ds, None, TrainConfig(model="mars", epochs=1, progress=False))
    with pytest.raises(ParameterError, match="mars.pt is a mars model; `pose compress` factorises the mm-Pose"):
        compress_checkpoint(mars, ds, output=tmp_path / "x.pt", source="mars.pt")
    assert not (tmp_path / "x.pt").exists()
