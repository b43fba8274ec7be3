"""Training: a tiny set is overfitted; seeded runs repeat; early stopping and history."""

import numpy as np
import pytest
import torch

from pose.data import PoseDataset
from pose.errors import ParameterError
from pose.evaluate import pose_metrics
from pose.train import TrainConfig, train_model


SMALL_MMPOSE = {"image_size": 4, "conv_channels": [4, 8, 8], "hidden": [64, 32, 16], "conv_dropout": 0.0,
                "mlp_dropout": 0.0}


def test_overfits_a_tiny_set_and_beats_the_mean_pose(toy):
    ds = toy()
    cfg = TrainConfig(model="mmpose", epochs=150, batch_size=8, lr=3e-3, order="depth", image_size=4, seed=0,
                      progress=False)
    model = train_model(ds, None, cfg, model_config=SMALL_MMPOSE)
    h = model.history
    assert len(h["train_loss"]) == 150
    assert h["train_loss"][-1] < 0.05 * h["train_loss"][0]
    pred = model.predict(ds)
    err = pose_metrics(pred, ds.joints_m)["mae_cm_mean"]
    base = pose_metrics(model.baseline(len(ds)), ds.joints_m)["mae_cm_mean"]
    assert err < 0.25 * base


def test_mars_peer_trains_and_runs_are_seeded(toy):
    ds = toy(32)
    cfg = TrainConfig(model="mars", epochs=3, batch_size=8, seed=5, progress=False)
    a = train_model(ds.take(range(24)), ds.take(range(24, 32)), cfg)
    b = train_model(ds.take(range(24)), ds.take(range(24, 32)), cfg)
    for (k, va), (_, vb) in zip(a.net.state_dict().items(), b.net.state_dict().items()):
        assert torch.equal(va, vb), k
    assert a.history["val_loss"] == b.history["val_loss"]
    assert a.info["n_train"] == 24 and a.info["n_val"] == 8


def test_early_stopping_keeps_the_best_epoch(toy):
    ds = toy(32)
    # validation frames from another template: the model cannot improve on them for long
    other = toy(8, seed=9)
    cfg = TrainConfig(model="mars", epochs=40, batch_size=8, patience=2, seed=0, progress=False, lr=1e-2)
    m = train_model(ds, other, cfg)
    h = m.history
    assert m.info["stopped_early"] and m.info["epochs_run"] < 40
    assert m.info["best_epoch"] == int(np.argmin(h["val_loss"])) + 1
    assert m.info["epochs_run"] - m.info["best_epoch"] == 2


def test_mean_pose_model_and_bad_config(toy):
    ds = toy(5)
    m = train_model(ds, None, TrainConfig(model="mean", progress=False))
    np.testing.assert_allclose(m.predict(ds)[0], ds.joints_m.mean(axis=0), atol=1e-5)
    with pytest.raises(ParameterError):
        TrainConfig(model="transformer")
    with pytest.raises(ParameterError):
        TrainConfig(lr=0.0)


def test_translated_moves_clouds_and_joints_together(toy):
    ds = toy(5)
    two = PoseDataset(ds.clouds, ds.joints_m, clouds_xz=ds.clouds)  # as if a second (elevation) radar
    off = np.array([[0.1, -0.2, 0.0]] * 5, np.float32)
    off[3] = [0.5, 0.25, 0.0]
    moved = two.translated(off)
    fr = np.repeat(np.arange(5), ds.clouds.counts)
    np.testing.assert_allclose(moved.clouds.points[:, :3], ds.clouds.points[:, :3] + off[fr], atol=1e-6)
    np.testing.assert_allclose(moved.joints_m, ds.joints_m + off[:, None, :], atol=1e-6)
    # the elevation radar does not measure x: its cloud keeps it
    np.testing.assert_array_equal(moved.clouds_xz.points[:, 0], ds.clouds.points[:, 0])
    np.testing.assert_allclose(moved.clouds_xz.points[:, 1], ds.clouds.points[:, 1] + off[fr, 1], atol=1e-6)
    np.testing.assert_array_equal(moved.clouds.points[:, 3:], ds.clouds.points[:, 3:])
    with pytest.raises(Exception, match="offsets_m has shape"):
        ds.translated(np.zeros((4, 3)))


def test_shift_augmentation_widens_bounds_and_is_seeded(toy):
    ds = toy(32)
    base = dict(model="mmpose", epochs=2, batch_size=8, image_size=4, seed=3, progress=False, order="depth")
    plain = train_model(ds.take(range(24)), ds.take(range(24, 32)), TrainConfig(**base), model_config=SMALL_MMPOSE)
    cfg = TrainConfig(**base, augment_shift_m=0.25)
    a = train_model(ds.take(range(24)), ds.take(range(24, 32)), cfg, model_config=SMALL_MMPOSE)
    b = train_model(ds.take(range(24)), ds.take(range(24, 32)), cfg, model_config=SMALL_MMPOSE)
    assert a.history["train_loss"] == b.history["train_loss"] != plain.history["train_loss"]
    for key in ("depth_m", "lateral_m"):
        lo, hi = plain.encoder.bounds[key]
        np.testing.assert_allclose(a.encoder.bounds[key], (lo - 0.25, hi + 0.25), atol=1e-6)
    assert a.encoder.bounds["elevation_m"] == plain.encoder.bounds["elevation_m"]
    with pytest.raises(ParameterError, match="augment_shift_m"):
        TrainConfig(augment_shift_m=-1.0)
