"""The causal multi-frame model: windows, causality, training, checkpoints, live stepping, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from fmcw.cli import main
from fmcw.pointcloud import save_npz
from pose.checkpoint import PoseModel, load_checkpoint, save_checkpoint
from pose.data import Clouds, PoseDataset, split
from pose.data.windows import run_ids, window_indices, window_indices_from_times
from pose.errors import CheckpointError, ParameterError
from pose.model import TemporalConfig, TemporalNet, TemporalPredictor, config_dict
from pose.train import TrainConfig, target_stats, train_model

TINY = dict(conv_channels=(4, 8), frame_features=16, temporal_hidden=16, hidden=(16,))


def _dataset(subject, sequence, timestamp_s):
    n = len(timestamp_s)
    return PoseDataset(Clouds.from_list([np.zeros((1, 5))] * n), np.zeros((n, 25, 3)), subject=subject,
                       sequence=sequence, timestamp_s=timestamp_s)


def test_windows_stay_inside_runs_and_pad_with_the_earliest_frame():
    # stored out of time order; two subjects, two sequences, a gap of 3 periods inside sequence 1 of subject 1
    t = np.r_[np.arange(6) * 0.1, np.arange(4) * 0.1, [0.0, 0.1, 0.2, 0.5, 0.6, 0.7, 0.8]]
    subj = np.r_[[1] * 6, [2] * 4, [1] * 7]
    seq = np.r_[[0] * 6, [0] * 4, [1] * 7]
    perm = np.random.default_rng(0).permutation(t.size)
    ds = _dataset(subj[perm], seq[perm], t[perm])
    w = window_indices(ds, 4)
    assert w.shape == (t.size, 4)
    assert np.array_equal(w[:, -1], np.arange(t.size))  # the newest frame is the frame itself
    for i in range(t.size):
        frames = w[i]
        assert (ds.subject[frames] == ds.subject[i]).all() and (ds.sequence[frames] == ds.sequence[i]).all()
        assert (np.diff(ds.timestamp_s[frames]) >= 0).all()  # oldest first, never a later frame
        assert np.diff(ds.timestamp_s[frames]).max(initial=0) < 0.15  # never across the 0.3 s gap
    # the gap starts a new run: the frame at 0.5 s has only itself, repeated
    at = int(np.flatnonzero((ds.subject == 1) & (ds.sequence == 1) & np.isclose(ds.timestamp_s, 0.5))[0])
    assert (w[at] == at).all()
    # the second frame of a run: the earliest frame three times, then itself
    first = int(np.flatnonzero((ds.subject == 2) & np.isclose(ds.timestamp_s, 0.0))[0])
    second = int(np.flatnonzero((ds.subject == 2) & np.isclose(ds.timestamp_s, 0.1))[0])
    assert w[second].tolist() == [first, first, first, second]


def test_windows_do_not_cross_a_train_validation_boundary():
    n = 400
    ds = _dataset(np.zeros(n, int), np.zeros(n, int), np.arange(n) * 0.05)
    keep, hold = split(ds, "time", fraction=0.25)
    train = ds.take(keep)
    w = window_indices(train, 10)
    src = keep[w]  # original frame numbers of every window's frames
    assert (np.diff(src, axis=1) <= 1).all()  # consecutive or repeated, never a jump over held-out frames
    assert not np.isin(src, hold).any()


def test_run_ids_and_stream_windows():
    assert run_ids([0.0, 0.05, 0.1, 0.1, 0.15]).tolist() == [0, 0, 0, 1, 1]  # a repeated time restarts
    assert run_ids([0.0, 0.05, 0.125, 0.2], period_s=0.05).tolist() == [0, 0, 0, 0]  # 1.5 periods is not a gap
    assert run_ids([0.0, 0.05, 0.13, 0.18], period_s=0.05).tolist() == [0, 0, 1, 1]  # 1.6 periods is
    w = window_indices_from_times(np.arange(5) * 0.1, 3)
    assert w.tolist() == [[0, 0, 0], [0, 0, 1], [0, 1, 2], [1, 2, 3], [2, 3, 4]]
    with pytest.raises(ParameterError, match="window = 0"):
        window_indices_from_times(np.arange(5), 0)
    with pytest.raises(ParameterError, match="gap_factor"):
        run_ids(np.arange(5), gap_factor=0.5)


@pytest.mark.parametrize("kind, newest", [("conv", 0), ("gru", 0), ("conv", 6)])
def test_causality(kind, newest):
    torch.manual_seed(0)
    net = TemporalNet(TemporalConfig(window=4, temporal=kind, newest_features=newest, **TINY)).eval()
    frames = torch.rand(12, 2, 3, 16, 16)
    windows = torch.from_numpy(window_indices_from_times(np.arange(12.0), 4))
    with torch.no_grad():
        base = net.forward_windows(frames, windows)
        later = frames.clone()
        later[8:] = torch.rand(4, 2, 3, 16, 16)  # frames after frame 7
        out = net.forward_windows(later, windows)
        assert torch.equal(out[:8], base[:8])  # no prediction up to frame 7 reads a later frame
        assert not torch.allclose(out[8:], base[8:])
        past = frames.clone()
        past[5] = torch.rand(2, 3, 16, 16)  # inside the windows of frames 5..8 only
        out = net.forward_windows(past, windows)
        changed = ~torch.isclose(out, base).all(dim=(1, 2))
        assert changed.nonzero().flatten().tolist() == [5, 6, 7, 8]
        # the batched input form gives the same as the frame/window form
        assert torch.allclose(net(frames[windows]), base, atol=1e-6)


def _moving(n=48, seed=0, n_seq=3):
    """Frames whose skeleton is a template moved along a path; the cloud follows with a one-frame lag."""
    rng = np.random.default_rng(seed)
    template = rng.normal(scale=0.3, size=(25, 3)).astype(np.float32)
    frames, joints = [], []
    for k in range(n):
        c = np.array([np.sin(k / 4), 2.0 + 0.3 * np.cos(k / 5), 0.1 * np.sin(k / 3)], np.float32)
        pts = np.zeros((10, 5), np.float32)
        pts[:, :3] = c + rng.normal(scale=0.05, size=(10, 3))
        pts[:, 3] = rng.uniform(5, 20, size=10)
        frames.append(pts)
        joints.append(template + c)
    seq = np.arange(n) * n_seq // n
    return PoseDataset(Clouds.from_list(frames), np.array(joints), sequence=seq, timestamp_s=np.arange(n) * 0.05)


@pytest.mark.parametrize("newest", [0, 6])
def test_trains_a_few_steps_and_round_trips_through_a_checkpoint(tmp_path, newest):
    ds = _moving()
    train, val = ds.take(np.arange(36)), ds.take(np.arange(36, 48))
    cfg = TrainConfig(model="temporal", epochs=3, batch_size=16, chunk_frames=8, progress=False, window=5)
    model = train_model(train, val, cfg, model_config=TemporalConfig(window=5, newest_features=newest, **TINY))
    h = model.history
    assert len(h["train_loss"]) == 3 and np.isfinite(h["train_loss"]).all() and h["train_loss"][-1] < h["train_loss"][0]
    assert model.info["window"]["frames"] == 5 and model.info["window"]["train_runs"] == 3
    pred = model.predict(val)
    assert pred.shape == (12, 25, 3) and np.isfinite(pred).all()
    path = tmp_path / "t.pt"
    save_checkpoint(path, model)
    back = load_checkpoint(path)  # torch.load(weights_only=True) inside
    assert back.kind == "temporal" and back.window == 5 and back.net.config.newest_features == newest
    np.testing.assert_array_equal(back.predict(val), pred)
    # live: one frame at a time gives the same skeletons as the windows of the whole run
    live = TemporalPredictor(back)
    x = back.encode(val)
    steps = np.stack([live.step(x[k]) for k in range(len(val))])
    np.testing.assert_allclose(steps, back.predict_inputs(x), atol=1e-5)
    live.reset()
    np.testing.assert_allclose(live.step_clouds(val.clouds.frame(3)), steps[0] * 0 + back.predict_inputs(x[3:4])[0],
                               atol=1e-5)


@pytest.mark.parametrize("change, message", [
    ({"temporal": "lstm"}, "temporal = 'lstm'"),
    ({"pool": 3}, "does not divide"),
    ({"window": 0}, "window = 0"),
    ({"frame_features": 1 << 30}, "frame_features"),
    ({"newest_features": -1}, "newest_features = -1"),
    ({"dense_rank": -2}, "dense_rank = -2"),
])
def test_checkpoint_refuses_bad_temporal_configs(tmp_path, change, message):
    net = TemporalNet(TemporalConfig(window=3, **TINY))
    model = PoseModel(net, None, np.zeros((25, 3), np.float32))
    path = tmp_path / "bad.pt"
    save_checkpoint(path, model)
    payload = torch.load(path, weights_only=True)
    payload["model"]["config"].update(change)
    torch.save(payload, path)
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(path)


def test_config_errors():
    with pytest.raises(ParameterError, match="temporal"):
        TemporalConfig(temporal="lstm")
    with pytest.raises(ParameterError, match="pool"):
        TemporalConfig(pool=3)
    with pytest.raises(ParameterError, match="newest_features = -1"):
        TemporalConfig(newest_features=-1)
    with pytest.raises(ParameterError, match="reads 4"):
        TemporalNet(TemporalConfig(window=4, **TINY))(torch.zeros(1, 3, 2, 3, 16, 16))
    with pytest.raises(ParameterError, match="temporal model"):
        TemporalPredictor(torch.nn.Linear(2, 2))
    assert config_dict(TemporalNet(TemporalConfig(window=3, **TINY)))["window"] == 3


def test_unit_target_scaling_spans_zero_to_one():
    j = np.random.default_rng(0).normal(size=(50, 25, 3)).astype(np.float32)
    off, scale = target_stats(j, "unit")
    z = (j - off) / scale
    assert np.isclose(z.min(axis=(0, 1)), 0).all() and np.isclose(z.max(axis=(0, 1)), 1).all()
    assert np.allclose(scale[0], scale[7])  # one range per axis for every joint


def test_cli_train_evaluate_predict_compress(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    clouds = moving_recording(rec, n=40, points=12, pause_after=24)
    model = tmp_path / "t.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "temporal", "--window", "4", "--epochs", "1",
                 "--quiet", "--json", "-o", str(model)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["model"] == "temporal" and out["epochs_run"] == 1
    assert main(["pose", "evaluate", str(model), "--data", str(rec), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["n_frames"] == 40 and s["window"]["frames"] == 4 and s["window"]["runs"] == 2
    pts = tmp_path / "pts.npz"
    save_npz(pts, clouds)
    sk = tmp_path / "sk.npz"
    assert main(["pose", "predict", str(model), str(pts), "-o", str(sk)]) == 0
    assert "over 2 runs" in capsys.readouterr().err
    m = load_checkpoint(model)
    with np.load(sk) as z:  # chunked prediction by timestamp equals the dataset's windows
        from pose.data import load_dataset

        np.testing.assert_allclose(z["joints_m"], m.predict(load_dataset(str(rec))), atol=1e-5)
    # compress: the branches and the frame layer factorised; at full rank (every rank at its layer's width)
    # the network is unchanged, at a lower rank it is close and keeps its window
    small = tmp_path / "c.pt"
    assert main(["pose", "compress", str(model), "--data", str(rec), "--dense-rank", "4", "--conv-ranks", "0,0,8",
                 "--json", "--quiet", "-o", str(small)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["dense_rank"] == 4 and res["conv_ranks"] == [0, 0, 8] and 0 < res["calibration_rms_change_cm"] < 100
    c = load_checkpoint(small)
    assert c.kind == "temporal" and c.window == 4 and c.net.config.dense_rank == 4
    assert res["parameters_compressed"] < res["parameters"]
    assert main(["pose", "evaluate", str(small), "--data", str(rec), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["window"]["runs"] == 2
    from pose.compress import compress_mmpose

    full = compress_mmpose(m.net, conv_ranks=(16, 32, 64), dense_rank=m.net.config.frame_features)
    x = m.encode(load_dataset(str(rec)))
    w = np.repeat(np.arange(len(x))[:, None], 4, axis=1)
    np.testing.assert_allclose(PoseModel(full, m.encoder, m.mean_pose_m).predict_windows(x, w),
                               m.predict_windows(x, w), atol=1e-4)
    assert main(["pose", "compress", str(small), "--data", str(rec), "-o", str(tmp_path / "x.pt")]) == 2
    assert "already compressed" in capsys.readouterr().err


def test_cli_paper_preset(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    moving_recording(rec, n=40, points=12, pause_after=24)
    model = tmp_path / "p.pt"
    assert main(["pose", "train", "--data", str(rec), "--preset", "paper", "--epochs", "1", "--quiet",
                 "-o", str(model)]) == 0
    m = load_checkpoint(model)
    c = m.info["config"]
    assert (m.kind, m.encoder.order, m.encoder.third, c["target_scaling"], c["batch_size"], c["lr"]) == \
        ("mmpose", "depth", "power", "unit", 64, 1e-3)
    assert m.info["preset"] == "paper"
    capsys.readouterr()
    assert main(["pose", "train", "--data", str(rec), "--preset", "paper", "--order", "grid", "-o",
                 str(tmp_path / "x.pt")]) == 2
    assert "--order grid conflicts with --preset paper" in capsys.readouterr().err


def test_overfits_64_real_mars_frames_well_below_the_mean_pose(data_file):
    # Regression: with layer norm in the frame and temporal layers, the default network stayed at the
    # mean pose's loss (1.0 on z-scored targets): the sparse images give every frame nearly the same
    # pre-activation vector and layer norm kept that shared pattern. On these 64 frames (subject 1,
    # validate, frames 0-63; window 1, default widths and dropout, full-batch Adam 1e-3, seed 0)
    # 40 steps: training loss about 0.9 with layer norm, 0.6 with batch norm (mm-Pose 0.73 after 50).
    from pose.data.mars import load_mars
    from pose.train import encoder_for

    ds = load_mars(data_file("mars"), subjects=[1], parts=["validate"]).take(np.arange(64))
    enc = encoder_for(TrainConfig(model="temporal"))
    enc.fit(ds)
    x = torch.from_numpy(enc.encode(ds))
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        net = TemporalNet(TemporalConfig(window=1))
        net.set_target_stats(*target_stats(ds.joints_m))
        y = net.standardise(torch.from_numpy(ds.joints_m))
        windows = torch.arange(64)[:, None]
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        net.train()
        for _ in range(40):
            opt.zero_grad()
            loss = torch.nn.functional.mse_loss(net.forward_frames(x, windows), y)
            loss.backward()
            opt.step()
    finally:
        torch.set_num_threads(old)
    assert float(loss.detach()) < 0.75  # the mean pose scores 1.0


def test_cli_pool_option_reaches_the_model(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    moving_recording(rec, n=40, points=12, pause_after=24)
    model = tmp_path / "p1.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "temporal", "--window", "3", "--pool", "1",
                 "--epochs", "1", "--quiet", "-o", str(model)]) == 0
    net = load_checkpoint(model).net
    assert net.config.pool == 1 and net.frame[0].in_features == 2 * 64 * 16 * 16  # every pixel's features
    assert net.newest is None
    assert main(["pose", "train", "--data", str(rec), "--model", "temporal", "--window", "3", "--newest-features",
                 "32", "--chunk-frames", "4", "--epochs", "1", "--quiet", "-o", str(model)]) == 0
    back = load_checkpoint(model)
    net = back.net
    assert back.info["config"]["chunk_frames"] == 4
    assert net.config.newest_features == 32 and net.newest[0].out_features == 32
    assert net.head[0].in_features == net.config.temporal_hidden + 32
    capsys.readouterr()
    assert main(["pose", "train", "--data", str(rec), "--model", "temporal", "--pool", "0", "-o",
                 str(tmp_path / "x.pt")]) == 2
    assert "pool = 0" in capsys.readouterr().err
    assert main(["pose", "train", "--data", str(rec), "--model", "temporal", "--chunk-frames", "0", "-o",
                 str(tmp_path / "x.pt")]) == 2
    assert "chunk_frames = 0" in capsys.readouterr().err
    for option in ("--window", "--pool", "--newest-features", "--chunk-frames"):  # never ignored silently
        assert main(["pose", "train", "--data", str(rec), "--model", "mmpose", option, "2", "-o",
                     str(tmp_path / "x.pt")]) == 2
        models = "temporal or points" if option in ("--window", "--chunk-frames") else "temporal"
        assert f"{option} applies to --model {models} only; this trains 'mmpose'" in capsys.readouterr().err
    assert main(["pose", "train", "--data", str(rec), "--temporal", "gru", "-o", str(tmp_path / "x.pt")]) == 2
    assert "--temporal applies to --model temporal only" in capsys.readouterr().err


def test_compress_factorises_the_newest_frame_path_too_and_full_rank_is_exact():
    from pose.compress import compress_mmpose

    torch.manual_seed(0)
    net = TemporalNet(TemporalConfig(window=3, newest_features=TINY["frame_features"], **TINY)).eval()
    frames = torch.rand(6, 2, 3, 16, 16) * (torch.rand(6, 2, 3, 16, 16) < 0.2)
    windows = torch.from_numpy(window_indices_from_times(np.arange(6.0) * 0.05, 3))
    with torch.no_grad():
        base = net.forward_windows(frames, windows)
        full = compress_mmpose(net, conv_ranks=TINY["conv_channels"], dense_rank=TINY["frame_features"],
                               inputs=frames)
        torch.testing.assert_close(full.forward_windows(frames, windows), base, atol=1e-4, rtol=0)
        small = compress_mmpose(net, dense_rank=2, inputs=frames)
    for layer in (small.frame[0], small.newest[0]):  # both dense layers that read the branches factorised
        assert isinstance(layer, torch.nn.Sequential) and layer[0].out_features == 2
    torch.testing.assert_close(small.head[0].weight, net.head[0].weight)  # the head kept as trained
    back = TemporalNet(small.config)
    back.load_state_dict(small.state_dict())  # what the config builds: it saves and loads
