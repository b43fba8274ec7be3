"""Training infrastructure: the time budget inside an epoch, the reported best epoch, devices, threads, help,
progress, and what pose evaluate prints."""

import json
import types

import numpy as np
import pytest
import torch

import pose.train
from fmcw.cli import main
from pose.checkpoint import load_checkpoint
from pose.device import available_cores, resolve_device
from pose.errors import ParameterError
from pose.train import TrainConfig, train_model


def _ticking_clock(step_s=1.0):
    """A stand-in for ``time`` whose ``perf_counter`` advances ``step_s`` on every call."""
    t = [0.0]

    def perf_counter():
        t[0] += step_s
        return t[0]

    return types.SimpleNamespace(perf_counter=perf_counter)


def test_budget_stops_between_batches_and_the_epoch_count_reproduces_the_run(toy, monkeypatch):
    ds = toy(48)
    train, val = ds.take(range(40)), ds.take(range(40, 48))
    cfg = dict(model="mars", batch_size=4, seed=3, progress=False)  # 10 batches an epoch
    monkeypatch.setattr(pose.train, "time", _ticking_clock())
    lines = []
    # one tick per batch and a few per epoch: 30 ticks end the run inside its third epoch
    budget = train_model(train, val, TrainConfig(epochs=10, max_minutes=30 / 60, **cfg), log=lines.append)
    assert budget.info["stopped_on_budget"] and budget.info["epochs_run"] == 2
    assert 0 < budget.info["discarded_batches"] < 10  # stopped inside the epoch, not at its end
    assert len(budget.history["val_loss"]) == 2
    assert any("stopped after" in line and "discarded" in line for line in lines)
    monkeypatch.undo()
    again = train_model(train, val, TrainConfig(epochs=budget.info["epochs_run"], **cfg))
    for (k, a), (_, b) in zip(budget.net.state_dict().items(), again.net.state_dict().items()):
        assert torch.equal(a, b), k
    assert again.history["val_loss"] == budget.history["val_loss"]


def test_budget_spent_in_the_first_epoch_keeps_the_partial_network(toy, monkeypatch):
    ds = toy(48)
    monkeypatch.setattr(pose.train, "time", _ticking_clock())
    m = train_model(ds, None, TrainConfig(model="mars", batch_size=4, epochs=5, max_minutes=5 / 60, progress=False))
    assert m.info["epochs_run"] == 0 and m.info["stopped_on_budget"]
    assert 0 < m.info["partial_epoch_batches"] < 12


def test_summary_history_and_kept_weights_agree_on_the_best_epoch(toy, tmp_path, capsys, moving_recording):
    ds = toy(40)
    other = toy(10, seed=9)  # validation frames of another template: the best epoch is not the last
    m = train_model(ds, other, TrainConfig(model="mars", epochs=12, batch_size=8, patience=3, lr=1e-2,
                                           seed=0, progress=False))
    h, best = m.history, m.info["best_epoch"]
    assert best == int(np.argmin(h["val_loss"])) + 1
    assert m.info["best_val_mae_cm"] == h["val_mae_cm"][best - 1]
    assert m.info["best_val_loss"] == h["val_loss"][best - 1]
    # the kept weights score that value on the validation frames
    kept = 100 * np.abs(m.predict(other) - other.joints_m).mean()
    assert kept == pytest.approx(m.info["best_val_mae_cm"], abs=1e-3)

    rec = tmp_path / "rec.npz"
    moving_recording(rec)
    out = tmp_path / "m.pt"
    # with these settings the lowest validation loss (epoch 3) and the lowest MAE (epoch 5) differ
    assert main(["pose", "train", "--data", str(rec), "--model", "mars", "--epochs", "6", "--lr", "0.003",
                 "--device", "cpu", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    ck = load_checkpoint(out)
    b = summary["best_epoch"]
    assert b == ck.info["best_epoch"] == int(np.argmin(ck.history["val_loss"])) + 1
    assert summary["best_val_mae_cm"] == pytest.approx(ck.history["val_mae_cm"][b - 1], abs=1e-3)
    assert np.argmin(ck.history["val_mae_cm"]) + 1 != b  # so the test tells the kept epoch from the lowest MAE
    assert ck.info["device"] == "cpu"
    assert ck.info["config"]["threads"] == available_cores()  # --threads defaults to every core


def test_device_choice(tmp_path, capsys, moving_recording):
    assert resolve_device("cpu") == "cpu"
    assert resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(ParameterError):
        resolve_device("tpu")
    if torch.cuda.is_available():
        pytest.skip("a CUDA GPU is present: the refusal of --device cuda is not testable here")
    with pytest.raises(ParameterError, match="no CUDA GPU"):
        resolve_device("cuda")
    rec = tmp_path / "rec.npz"
    moving_recording(rec)
    assert main(["pose", "train", "--data", str(rec), "--model", "mean", "--device", "cuda",
                 "-o", str(tmp_path / "m.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--device cuda" in err[0]
    assert not (tmp_path / "m.pt").exists()


def test_progress_line_per_epoch_and_a_bar_only_on_a_terminal(toy, capsys, monkeypatch):
    ds = toy(24)
    cfg = TrainConfig(model="mars", epochs=2, batch_size=4, seed=0)
    lines = []
    train_model(ds.take(range(16)), ds.take(range(16, 24)), cfg, log=lines.append)
    assert [line.split()[:2] for line in lines] == [["epoch", "1/2"], ["epoch", "2/2"]]
    assert "val MAE" in lines[0] and "min)" in lines[0]
    assert "|" not in capsys.readouterr().err  # stderr is not a terminal here: no bar
    monkeypatch.setattr(pose.train, "_on_terminal", lambda: True)
    train_model(ds.take(range(16)), ds.take(range(16, 24)), cfg)
    assert "epoch 1/2" in capsys.readouterr().err  # the tqdm bar


def test_train_help_is_grouped_and_every_option_explained(capsys):
    with pytest.raises(SystemExit):
        main(["pose", "train", "--help"])
    text = capsys.readouterr().out
    for group in ("data:", "model:", "training:", "output:"):
        assert f"\n{group}\n" in text
    assert "--seed SEED" in text and "example:" in text and "fmcw pose train --data" in text.split("example:")[1]
    import argparse

    parser = argparse.ArgumentParser()
    from pose.cli import register

    register(parser.add_subparsers())
    pose_parser = parser._subparsers._group_actions[0].choices["pose"]
    for name in ("train", "evaluate", "predict", "compress"):
        sub = pose_parser._subparsers._group_actions[0].choices[name]
        undocumented = [a.option_strings or a.dest for a in sub._actions if not a.help]
        assert not undocumented, (name, undocumented)
        assert any("--device" in a.option_strings for a in sub._actions) or name == "compress"


def test_pck_and_grid_snapping_scores():
    from pose.evaluate import grid_scores, pose_metrics, snap_to_grid

    true = np.zeros((4, 25, 3))
    pred = true.copy()
    pred[0, :, 0] = 0.03  # 3 cm: inside 5 and 10 cm
    pred[1, :, 0] = 0.07  # 7 cm: inside 10 cm only
    pred[2, :, 2] = 0.12  # 12 cm: inside neither
    m = pose_metrics(pred, true, "17")
    assert m["pck_cm"] == {"5": pytest.approx(50.0), "10": pytest.approx(75.0)}
    # true joints on a 5 cm lattice: a prediction within 2.5 cm of the right point scores 0 once snapped
    lattice = np.round(np.random.default_rng(0).normal(scale=0.4, size=(6, 25, 3)) / 0.05) * 0.05
    noisy = lattice + np.random.default_rng(1).uniform(-0.024, 0.024, size=lattice.shape)
    np.testing.assert_allclose(snap_to_grid(noisy, 0.05), lattice, atol=1e-12)
    g = grid_scores(noisy, lattice, 0.05)
    assert g["snapped"]["none"]["mae_cm_mean"] == pytest.approx(0.0, abs=1e-9)
    assert g["raw"]["none"]["mae_cm_mean"] > 0.5
    assert g["snapped"]["centroid"]["mae_cm_mean"] == pytest.approx(0.0, abs=1e-9)


def test_evaluate_json_is_rounded_and_the_text_is_a_short_table(toy, tmp_path, capsys, monkeypatch):
    from pose.checkpoint import save_checkpoint

    ds = toy(30)
    ds.joints_m = (np.round(ds.joints_m / 0.05) * 0.05).astype(np.float32)  # on mmPose-NLP's lattice
    ds.meta = {**ds.meta, "joint_grid_m": 0.05}
    m = train_model(ds, None, TrainConfig(model="mars", epochs=1, batch_size=8, progress=False))
    path = tmp_path / "m.pt"
    save_checkpoint(path, m)
    from pose import cli as pose_cli

    monkeypatch.setattr(pose_cli, "_load", lambda args: ds)  # the synthetic set in place of a loaded one
    assert main(["pose", "evaluate", str(path), "--data", "x", "--json", "--figures", str(tmp_path / "f")]) == 0
    text = capsys.readouterr().out
    s = json.loads(text)
    assert main(["pose", "evaluate", str(path), "--data", "x"]) == 0
    table = capsys.readouterr().out
    import re

    assert not re.search(r"\d\.\d{4,}", text)  # 0.01 mm in cm: at most three decimals
    assert s["pck_cm_17"].keys() == {"5", "10"} and s["baseline_pck_cm_17"].keys() == {"5", "10"}
    assert isinstance(s["mpjpe_cm_17"], float) and s["per_joint"]["Head"]["mae_cm"].keys() == {"x", "y", "z"}
    assert set(s["grid"]["model"]) >= {"raw", "snapped"} and set(s["grid"]["model"]["raw"]) == {"none", "centroid"}
    assert (tmp_path / "f" / "mae_per_joint.png").stat().st_size > 1000  # the per-joint figure
    lines = table.strip().splitlines()
    assert len(lines) <= 14 and "MPJPE" in lines[1] and "PCK@5cm" in lines[1]
    mean17 = next(line for line in lines if line.strip().startswith("mean pose, 17")).split()
    assert float(mean17[3]) == pytest.approx(s["baseline_mae_cm_17"]["x"], abs=0.006)
    assert "snapped, align none" in table
