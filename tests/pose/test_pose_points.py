"""The point-set model: its encoder, pooling, windows, augmentation, checkpoint and rolling-window use."""

import json

import numpy as np
import pytest
import torch

from fmcw.cli import main
from pose.checkpoint import load_checkpoint, parameter_count, save_checkpoint
from pose.data import Clouds, PoseDataset
from pose.encode import PointEncoder, point_slots
from pose.evaluate import pose_metrics
from pose.model import PointNet, PointNetConfig, TemporalPredictor, config_dict
from pose.train import TrainConfig, _PointAugment, train_model

TINY = {"point_mlp": [16, 32], "frame_features": 32, "temporal_hidden": 32, "hidden": [32], "mlp_dropout": 0.0}


def test_point_slots_keep_evenly_spaced_points_of_crowded_frames():
    keep, frame, slot = point_slots([0, 3, 3, 13], 4)
    assert frame.tolist() == [0, 0, 0, 2, 2, 2, 2]
    assert slot.tolist() == [0, 1, 2, 0, 1, 2, 3]
    kept_ranks = np.flatnonzero(keep[3:])  # the 10-point frame: ranks 0, 3, 5, 8 (ceil(k * 10 / 4))
    assert kept_ranks.tolist() == [0, 3, 5, 8]


def test_encoder_centres_scales_and_marks_points():
    pts = [np.array([[0.0, 2.0, -1.0, 10.0, 0.5], [1.0, 3.0, 1.0, 20.0, -0.5]], np.float32),
           np.zeros((0, 5), np.float32)]
    ds = PoseDataset(Clouds.from_list(pts), np.zeros((2, 25, 3), np.float32))
    enc = PointEncoder(max_points=3).fit(ds)
    np.testing.assert_allclose(enc.centre_m, [0.5, 2.5, 0.0])
    assert enc.scale_m == pytest.approx(1.0)  # half the largest side (z spans 2 m)
    x = enc.encode(ds)
    assert x.shape == (2, 3, 7)
    np.testing.assert_allclose(x[0, :2, :3], [[-0.5, -0.5, -1.0], [0.5, 0.5, 1.0]])
    assert x[0, :, 6].tolist() == [1, 1, 0] and not x[1].any()  # validity flag; an empty frame is all zeros
    np.testing.assert_allclose(x[0, :2, 4], [0.0, 1.0])  # power to [0, 1]


def test_pooling_ignores_empty_slots_and_point_order():
    net = PointNet(PointNetConfig(**TINY)).eval()
    rng = np.random.default_rng(0)
    frame = np.zeros((1, 64, 7), np.float32)
    frame[0, :5, :6] = rng.normal(size=(5, 6))
    frame[0, :5, 6] = 1
    shuffled = frame.copy()
    shuffled[0, :5] = frame[0, [3, 1, 4, 0, 2]]
    moved = np.zeros_like(frame)
    moved[0, 20:25] = frame[0, :5]  # the same points in other slots
    junk = frame.copy()
    junk[0, 10:, :6] = 9.0  # features in empty slots are not read
    with torch.no_grad():
        outs = [net(torch.from_numpy(a)) for a in (frame, shuffled, moved, junk)]
    for o in outs[1:]:
        torch.testing.assert_close(o, outs[0])


def test_trains_saves_and_runs_frame_by_frame(toy, tmp_path):
    ds = toy(64)
    cfg = TrainConfig(model="points", window=3, epochs=40, batch_size=8, lr=3e-3, seed=1, progress=False)
    m = train_model(ds.take(range(48)), ds.take(range(48, 64)), cfg, model_config=TINY)
    err = pose_metrics(m.predict(ds), ds.joints_m)["mae_cm_mean"]
    base = pose_metrics(m.baseline(len(ds)), ds.joints_m)["mae_cm_mean"]
    assert err < 0.5 * base
    path = tmp_path / "p.pt"
    save_checkpoint(path, m)
    back = load_checkpoint(path)
    assert parameter_count("points", config_dict(back.net)) == sum(p.numel() for p in back.net.parameters())
    pred = back.predict(ds)
    np.testing.assert_allclose(pred, m.predict(ds), atol=1e-6)
    # the rolling window gives the same skeletons as the windows of the whole recording
    live = TemporalPredictor(back)
    c = ds.clouds
    steps = [live.step_clouds(c.points[c.offsets[i]:c.offsets[i + 1]]) for i in range(6)]
    windows = back.windows_for(ds.take(range(6)))
    assert windows.shape == (6, 3)
    np.testing.assert_allclose(np.array(steps), back.predict(ds.take(range(6))), atol=1e-5)


def test_rotation_and_mirror_move_points_and_joints_together(toy):
    ds = toy(8)
    cfg = TrainConfig(model="points", augment_rotate_deg=90, augment_mirror=True, progress=False)
    enc = PointEncoder().fit(ds)
    aug = _PointAugment(cfg, enc, torch.Generator().manual_seed(0), "cpu")
    x = torch.from_numpy(enc.encode(ds))
    j = torch.from_numpy(ds.joints_m)
    c, s, f, k1 = aug._draw(len(ds))
    assert f.any() and (~f).any() and torch.equal(k1, torch.ones(len(ds)))
    xa, ja = aug._points(x, c, s, f, k1), aug._joints(j, c, s, f, k1)
    # every point keeps its distance to every joint (a rigid move of the whole scene)
    for i in range(len(ds)):
        n = int(x[i, :, 6].sum())
        p0 = x[i, :n, :3] * enc.scale_m + torch.from_numpy(enc.centre_m)
        p1 = xa[i, :n, :3] * enc.scale_m + torch.from_numpy(enc.centre_m)
        torch.testing.assert_close(torch.cdist(p1, ja[i].float()).sort(dim=1).values,
                                   torch.cdist(p0, j[i].float()).sort(dim=1).values, atol=1e-4, rtol=0)
    from pose.skeleton import JOINT_NAMES

    hl, hr = JOINT_NAMES.index("HandLeft"), JOINT_NAMES.index("HandRight")
    k = int(torch.nonzero(f)[0])  # a mirrored frame with a zero turn: HandLeft takes HandRight's mirror image
    mirrored = aug._joints(j[k:k + 1], torch.ones(1), torch.zeros(1), torch.ones(1, dtype=torch.bool), torch.ones(1))
    torch.testing.assert_close(mirrored[0, hl, 0], 2 * float(enc.centre_m[0]) - j[k, hr, 0], atol=1e-5, rtol=0)
    with pytest.raises(Exception, match="point-set model"):
        TrainConfig(model="mmpose", augment_drop=0.1)


def test_scale_augmentation_scales_the_scene_about_the_box_centre(toy):
    ds = toy(8)
    cfg = TrainConfig(model="points", augment_scale=0.2, progress=False)
    enc = PointEncoder().fit(ds)
    aug = _PointAugment(cfg, enc, torch.Generator().manual_seed(0), "cpu")
    x, j = torch.from_numpy(enc.encode(ds)), torch.from_numpy(ds.joints_m)
    c, s, f, k = aug._draw(len(ds))
    assert torch.equal(c, torch.ones(len(ds))) and not f.any()
    assert (k >= 0.8).all() and (k <= 1.2).all() and k.std() > 0.01
    xa, ja = aug._points(x, c, s, f, k), aug._joints(j, c, s, f, k)
    centre = torch.from_numpy(enc.centre_m)
    for i in range(len(ds)):
        n = int(x[i, :, 6].sum())
        p0 = x[i, :n, :3] * enc.scale_m + centre
        p1 = xa[i, :n, :3] * enc.scale_m + centre
        # every point-joint distance grows by the frame's factor; the other features are untouched
        torch.testing.assert_close(torch.cdist(p1, ja[i].float()), k[i] * torch.cdist(p0, j[i].float()),
                                   atol=1e-4, rtol=1e-4)
        torch.testing.assert_close(xa[i, :, 3:], x[i, :, 3:])
    torch.testing.assert_close(ja.mean(dim=(0, 1)) - centre, (k[:, None] * (j.mean(dim=1) - centre)).mean(0),
                               atol=1e-4, rtol=1e-4)
    with pytest.raises(Exception, match="augment_scale"):
        TrainConfig(model="points", augment_scale=1.5)


def test_windowed_augmentation_moves_each_run_of_windows_as_one(toy):
    """A batch's runs of ``chunk_frames`` windows each get one move for all their frames, each frame is
    encoded once per run, and the result equals moving every window's frames by its run's move."""
    ds = toy(12)
    cfg = TrainConfig(model="points", window=3, chunk_frames=2, augment_scale=0.3, augment_rotate_deg=30,
                      progress=False)
    enc = PointEncoder().fit(ds)
    net = PointNet(PointNetConfig(window=3, **TINY)).eval()
    x, j = torch.from_numpy(enc.encode(ds)), torch.from_numpy(ds.joints_m)
    windows = torch.from_numpy(np.array([[max(0, i - 2), max(0, i - 1), i] for i in range(12)]))
    idx = torch.tensor([4, 5, 9, 10, 2])  # runs {4, 5}, {9, 10}, {2}: frames 3, 4 read by both windows of run 0
    aug = _PointAugment(cfg, enc, torch.Generator().manual_seed(3), "cpu")
    with torch.no_grad():
        out, target = aug.forward(net, x, j, idx, windows)
        c, s, f, k = _PointAugment(cfg, enc, torch.Generator().manual_seed(3), "cpu")._draw(3)
        assert len(set(k.tolist())) == 3
        for row, (i, r) in enumerate(zip(idx.tolist(), [0, 0, 1, 1, 2])):
            w = windows[i]
            n = len(w)
            frames = aug._points(x[w], c[r].repeat(n), s[r].repeat(n), f[r].repeat(n), k[r].repeat(n))
            want = net.from_features(net.frame_features(frames)[None])
            torch.testing.assert_close(out[row], want[0], atol=1e-5, rtol=1e-5)
            moved = aug._joints(j[i:i + 1], c[r:r + 1], s[r:r + 1], f[r:r + 1], k[r:r + 1])
            torch.testing.assert_close(target[row], net.standardise(moved)[0])


def test_cli_points_model_and_its_options(tmp_path, capsys, moving_recording):
    from fmcw.pointcloud import save_npz

    rec = tmp_path / "rec.npz"
    clouds = moving_recording(rec)
    out = tmp_path / "p.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "points", "--window", "4", "--epochs", "2",
                 "--augment-rotate-deg", "10", "--augment-drop", "0.1", "--schedule", "plateau",
                 "--optimizer", "adamw", "--weight-decay", "1e-4", "-o", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["epochs_run"] == 2
    m = load_checkpoint(out)
    assert m.kind == "points" and m.window == 4 and m.info["config"]["optimizer"] == "adamw"
    assert main(["pose", "evaluate", str(out), "--data", str(rec), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["n_frames"] == 60
    pts, sk = tmp_path / "pts.npz", tmp_path / "sk.npz"
    save_npz(pts, clouds[:9])
    assert main(["pose", "predict", str(out), str(pts), "-o", str(sk), "--device", "cpu"]) == 0
    assert "windows of 4 frames" in capsys.readouterr().err
    with np.load(sk) as z:
        assert z["joints_m"].shape == (9, 25, 3) and np.isfinite(z["joints_m"]).all()
    assert main(["pose", "train", "--data", str(rec), "--model", "mmpose", "--max-points", "32",
                 "-o", str(tmp_path / "x.pt")]) == 2
    assert "--max-points applies to --model points" in capsys.readouterr().err


def test_live_runs_a_multi_frame_point_model_as_a_rolling_window():
    from live.inference import RollingWindow, backends_for, build_backend

    windowed = PointNet(PointNetConfig(window=3, **TINY)).eval()
    single = PointNet(PointNetConfig(window=1, **TINY)).eval()
    backend = build_backend("eager", windowed, windowed.frame_shape)
    assert isinstance(backend, RollingWindow) and backend.window == 3
    assert backend(np.zeros((2, 64, 7), np.float32)).shape == (2, 25, 3)
    assert "eager" in backends_for(single)
    assert build_backend("eager", single, single.frame_shape)(np.zeros((2, 64, 7), np.float32)).shape == (2, 25, 3)


def test_point_model_defaults_are_its_measured_recipe():
    import argparse

    from pose.cli import _train_settings, register

    parser = argparse.ArgumentParser()
    register(parser.add_subparsers())

    def settings(*extra):  # what `pose train` trains with
        return TrainConfig(**_train_settings(parser.parse_args(["pose", "train", "--data", "x", "-o", "m.pt",
                                                                *extra])))

    s = settings("--model", "points")
    assert (s.schedule, s.patience) == ("plateau", 10)
    s = settings("--model", "points", "--schedule", "constant", "--patience", "3")
    assert (s.schedule, s.patience) == ("constant", 3)
    s = settings()
    assert (s.model, s.schedule, s.patience) == ("points", "plateau", 10)
    s = settings("--model", "mmpose")
    assert (s.model, s.schedule, s.patience) == ("mmpose", "constant", 6)
    s = settings("--preset", "paper", "--epochs", "12")
    assert (s.model, s.schedule, s.patience, s.epochs, s.target_scaling) == ("mmpose", "constant", 12, 12, "unit")
    cfg = TrainConfig()
    assert (cfg.model, cfg.schedule, cfg.patience, cfg.window, cfg.epochs) == ("points", "plateau", 10, 1, 100)
    assert (TrainConfig(model="mmpose").epochs, TrainConfig(epochs=7).epochs) == (30, 7)
    assert (TrainConfig(model="temporal").schedule, TrainConfig(model="temporal").patience) == ("constant", 6)


def test_windowed_augmentation_moves_each_run_of_windows_on_its_own(toy):
    # one move shared by a whole batch is invisible after batch norm: each run of windows must get its own
    ds = toy(40)
    ds.sequence = np.zeros(len(ds), np.int64)
    ds.timestamp_s = np.arange(len(ds)) * 0.05
    cfg = TrainConfig(model="points", window=3, augment_mirror=True, progress=False)
    enc = PointEncoder().fit(ds)
    net = PointNet(PointNetConfig(window=3, **TINY)).train()
    net.set_target_stats(ds.joints_m.mean(0), ds.joints_m.std(0) + 1e-3)
    aug = _PointAugment(cfg, enc, torch.Generator().manual_seed(0), "cpu")
    from pose.data.windows import window_indices

    x, j = torch.from_numpy(enc.encode(ds)), torch.from_numpy(ds.joints_m)
    w = torch.from_numpy(window_indices(ds, 3))
    idx = torch.arange(8, 24)
    out, target = aug.forward(net, x, j, idx, w)
    assert out.shape == target.shape == (16, 75)
    moved = ~torch.isclose(target, net.standardise(j[idx])).all(dim=1)
    assert moved.any() and (~moved).any()


def test_a_crafted_point_model_file_is_refused(toy, tmp_path):
    from pose.errors import CheckpointError

    ds = toy(16)
    m = train_model(ds, None, TrainConfig(model="points", epochs=1, batch_size=8, progress=False), model_config=TINY)
    path = tmp_path / "p.pt"
    save_checkpoint(path, m)
    for edit, match in ((lambda d: d["model"]["config"].update(in_features=8), "in_features"),
                        (lambda d: d["model"]["config"].update(point_mlp=[]), "point_mlp"),
                        (lambda d: d["model"]["config"].update(targets="pelvis"), "targets"),
                        (lambda d: d["encoder"].update(max_points=32), "max_points"),
                        (lambda d: d["encoder"]["bounds"].pop("z_m"), "z_m")):
        d = torch.load(path, weights_only=True)
        edit(d)
        bad = tmp_path / "bad.pt"
        torch.save(d, bad)
        with pytest.raises(CheckpointError, match=match):
            load_checkpoint(bad)


def test_r2_dropout_empties_exactly_the_r2_slots_of_the_chosen_frames(toy):
    ds = toy(16)
    enc = PointEncoder().fit(ds)
    x = torch.from_numpy(enc.encode(ds))
    x[:, :5, 5] = 1.0  # the first five points of every frame stand for R-2's
    cfg = TrainConfig(model="points", augment_drop_r2=0.5, progress=False)
    aug = _PointAugment(cfg, enc, torch.Generator().manual_seed(0), "cpu")
    off = aug._draw_r2_off(len(ds))
    assert off.any() and (~off).any()
    one = torch.ones(len(ds))
    xa = aug._points(x, one, torch.zeros(len(ds)), torch.zeros(len(ds), dtype=torch.bool), one, off)
    assert not xa[off][:, :5].any()  # every R-2 slot of a chosen frame is empty (validity 0 too)
    torch.testing.assert_close(xa[off][:, 5:], x[off][:, 5:])  # its R-1 points untouched
    torch.testing.assert_close(xa[~off], x[~off])  # the other frames untouched
    assert _PointAugment(TrainConfig(model="points", progress=False), enc, torch.Generator(), "cpu") \
        ._draw_r2_off(4) is None
    with pytest.raises(Exception, match="augment_drop_r2"):
        TrainConfig(model="points", augment_drop_r2=1.5)


def _skeletons(n, seed=0):
    """``(n, 25, 3)`` random skeletons: one random template, moved about and perturbed joint by joint."""
    rng = np.random.default_rng(seed)
    template = rng.normal(0, 0.3, (1, 25, 3))
    return (template + rng.normal(0, 0.3, (n, 1, 3)) + rng.normal(0, 0.05, (n, 25, 3))).astype(np.float32)


def test_root_targets_are_the_root_and_offsets_from_it_and_map_back_to_the_joints():
    joints = torch.from_numpy(_skeletons(6))
    net = PointNet(PointNetConfig(targets="root", **TINY)).eval()
    t = net.targets_of(joints)
    torch.testing.assert_close(t[:, 0], joints[:, 0])  # SpineBase where it is
    torch.testing.assert_close(t[:, 1:], joints[:, 1:] - joints[:, :1])  # the others from it
    net.set_target_stats(t.mean(0), t.std(0))
    torch.testing.assert_close(net.to_metres(net.standardise(joints)), joints, atol=1e-6, rtol=0)
    absolute = PointNet(PointNetConfig(**TINY)).eval()
    torch.testing.assert_close(absolute.targets_of(joints), joints)
    with pytest.raises(Exception, match="targets = 'pelvis' is unknown"):
        PointNetConfig(targets="pelvis")


def test_bone_length_loss_is_zero_for_the_same_bones_and_grows_with_a_stretch():
    from fmcw.skeleton import BONES
    from pose.train import BONE_LOSS_UNIT_M, bone_length_loss

    true = torch.from_numpy(_skeletons(4, seed=1))
    moved = true + torch.tensor([0.3, -0.2, 0.1])  # moving the whole skeleton keeps every bone
    assert float(bone_length_loss(moved, true)) == pytest.approx(0.0, abs=1e-10)
    stretched = true[:, :1] + 1.2 * (true - true[:, :1])  # every bone 20 % longer
    lengths = torch.stack([(true[:, a] - true[:, b]).norm(dim=-1) for a, b in BONES], 1)
    expected = float(((0.2 * lengths / BONE_LOSS_UNIT_M) ** 2).mean())
    assert float(bone_length_loss(stretched, true)) == pytest.approx(expected, rel=1e-5)


def test_root_targets_and_bone_term_train_save_and_run_frame_by_frame(toy, tmp_path):
    ds = toy(64)
    cfg = TrainConfig(model="points", window=3, epochs=40, batch_size=8, lr=3e-3, seed=1, progress=False,
                      targets="root", bone_weight=1.0)
    m = train_model(ds.take(range(48)), ds.take(range(48, 64)), cfg, model_config=TINY)
    assert m.net.targets == "root" and m.info["config"]["bone_weight"] == 1.0
    err = pose_metrics(m.predict(ds), ds.joints_m)["mae_cm_mean"]
    assert err < 0.5 * pose_metrics(m.baseline(len(ds)), ds.joints_m)["mae_cm_mean"]
    save_checkpoint(tmp_path / "r.pt", m)
    back = load_checkpoint(tmp_path / "r.pt")
    assert back.net.targets == "root"
    np.testing.assert_allclose(back.predict(ds), m.predict(ds), atol=1e-6)
    live = TemporalPredictor(back)
    c = ds.clouds
    steps = [live.step_clouds(c.points[c.offsets[i]:c.offsets[i + 1]]) for i in range(5)]
    np.testing.assert_allclose(np.array(steps), back.predict(ds.take(range(5))), atol=1e-5)


def test_root_targets_are_refused_for_other_models(tmp_path, capsys, moving_recording):
    with pytest.raises(Exception, match="targets = 'root' is for the point-set model"):
        TrainConfig(model="mmpose", targets="root")
    with pytest.raises(Exception, match="bone_weight"):
        TrainConfig(bone_weight=-1.0)
    with pytest.raises(Exception, match="dropout is set for the point-set model"):
        TrainConfig(model="mmpose", dropout=0.2)
    with pytest.raises(Exception, match=r"dropout = 1.0 is outside the allowed range \[0, 1\)"):
        TrainConfig(dropout=1.0)
    rec = tmp_path / "rec.npz"
    moving_recording(rec)
    assert main(["pose", "train", "--data", str(rec), "--model", "mmpose", "--targets", "root",
                 "-o", str(tmp_path / "x.pt")]) == 2
    assert "--targets applies to --model points" in capsys.readouterr().err
    assert main(["pose", "train", "--data", str(rec), "--preset", "paper", "--bone-weight", "1",
                 "-o", str(tmp_path / "y.pt")]) == 2
    assert "--bone-weight 1.0 conflicts with --preset paper" in capsys.readouterr().err


def test_dropout_option_sets_the_point_models_dense_dropout(toy):
    small = {k: v for k, v in TINY.items() if k != "mlp_dropout"}
    m = train_model(toy(16), None, TrainConfig(model="points", epochs=1, batch_size=8, progress=False, dropout=0.3),
                    model_config=small)
    assert m.net.config.mlp_dropout == 0.3
    assert {mod.p for mod in m.net.modules() if isinstance(mod, torch.nn.Dropout)} == {0.3}
