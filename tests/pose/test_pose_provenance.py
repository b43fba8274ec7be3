"""A model knows how its training clouds were made; `pose predict` refuses clouds made otherwise (issue 11 §2)."""

import numpy as np
import pytest
import torch

from fmcw.chain import Chain
from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.limits import LimitError
from fmcw.pointcloud import save_npz
from fmcw.provenance import chain_provenance
from pose.checkpoint import PoseModel, load_checkpoint, parameter_count, save_checkpoint, validate_model_config
from pose.data import Clouds, PoseDataset
from pose.encode import MarsEncoder
from pose.errors import CheckpointError
from pose.model import MODELS, build_model, count_parameters
from pose.train import training_provenance


@pytest.fixture(scope="module")
def records():
    cfg = RadarConfig.default()
    return {"ungrouped": chain_provenance(Chain(cfg, peak_grouping=False), producer="fmcw process"),
            "grouped": chain_provenance(Chain(cfg, peak_grouping=True), producer="fmcw process")}


@pytest.fixture(scope="module")
def trained(tmp_path_factory, records, moving_recording):
    """A tiny MARS-CNN trained one epoch on clouds made without peak grouping."""
    d = tmp_path_factory.mktemp("prov")
    rec = d / "rec.npz"
    clouds = moving_recording(rec, n=40, points=(5, 20), provenance=records["ungrouped"])
    model = d / "m.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "mars", "--epochs", "1", "--quiet",
                 "-o", str(model)]) == 0
    return d, model, clouds


def test_checkpoint_stores_training_provenance(trained):
    _, model, _ = trained
    prov = load_checkpoint(model).info["provenance"]
    assert prov["peak_grouping"] is False and prov["clutter_removal"] is True
    assert prov["mounting"]["axes"] == "board" and prov["power_field"] == "rcs_db"
    assert prov["records"][0]["chain"]["peak_grouping"] is False


def test_predict_refuses_peak_grouped_clouds(trained, records, capsys):
    d, model, clouds = trained
    same, grouped, old = d / "same.npz", d / "grouped.npz", d / "old.npz"
    save_npz(same, clouds[:6], provenance=records["ungrouped"])
    save_npz(grouped, clouds[:6], provenance=records["grouped"])
    save_npz(old, clouds[:6])
    capsys.readouterr()
    assert main(["pose", "predict", str(model), str(same), "-o", str(d / "a.npz")]) == 0
    assert main(["pose", "predict", str(model), str(grouped), "-o", str(d / "b.npz")]) == 2
    err = capsys.readouterr().err
    assert "peak grouping: the model was trained on off, the input has on" in err and "--force" in err
    assert len(err.strip().splitlines()) == 1
    assert not (d / "b.npz").exists()
    assert main(["pose", "predict", str(model), str(grouped), "-o", str(d / "b.npz"), "--force"]) == 0
    assert "warning" in capsys.readouterr().err and (d / "b.npz").exists()
    # a file without provenance: unknown, refused unless --force
    assert main(["pose", "predict", str(model), str(old), "-o", str(d / "c.npz")]) == 2
    assert "has no provenance" in capsys.readouterr().err
    assert main(["pose", "predict", str(model), str(old), "-o", str(d / "c.npz"), "--force"]) == 0
    # the power field is one of the fields that matter
    assert main(["pose", "predict", str(model), str(same), "--power-field", "snr_db", "-o", str(d / "e.npz")]) == 2
    assert "power field: the model was trained on rcs_db, the input has snr_db" in capsys.readouterr().err


def test_predict_refuses_other_mounting(trained, capsys):
    d, model, clouds = trained
    from fmcw.boards import Mounting

    moved = chain_provenance(Chain(RadarConfig.default(), peak_grouping=False, mounting=Mounting((0, 0, 1))))
    save_npz(d / "moved.npz", clouds[:4], provenance=moved)
    assert main(["pose", "predict", str(model), str(d / "moved.npz"), "-o", str(d / "f.npz")]) == 2
    assert "mounting: the model was trained on none (board frame), the input has position 0,0,1 m" in \
        capsys.readouterr().err


def test_known_datasets_provenance():
    sim = PoseDataset(Clouds.from_list([np.zeros((1, 5), np.float32)]), np.zeros((1, 25, 3), np.float32),
                      meta={"spec": {"peak_grouping": False}})
    p = training_provenance(sim)
    assert p["peak_grouping"] is False and p["mounting"]["position_m"] == [0.0, 0.0, 1.0]
    assert p["mounting_r2"]["roll_deg"] == -90.0
    mars = PoseDataset(sim.clouds, sim.joints_m, meta={"variant": "woutlier", "axes": "..."})
    assert training_provenance(mars)["peak_grouping"] is True  # TI's on-chip demo groups peaks
    assert training_provenance(mars)["clutter_removal"] is None


def test_predict_bounds_network_input(tmp_path, toy, capsys):
    """The issue's example: an ~11 KB NPZ with 10^6 (nearly) empty frames must not make predict allocate gigabytes."""
    from pose.train import TrainConfig, train_model

    m = train_model(toy(16), None, TrainConfig(model="mmpose", epochs=1, progress=False),
                    model_config={"conv_channels": (2,), "hidden": (4,)})
    save_checkpoint(tmp_path / "m.pt", m)
    p = tmp_path / "empty_frames.npz"
    arrays = {name: np.ones(1, np.float32) for name in ("x_m", "y_m", "z_m", "range_m")}
    offsets = np.zeros(10**6 + 1, np.int64)
    offsets[-1] = 1  # one point in the last frame, so the file is not refused as empty first
    np.savez_compressed(p, frame_offsets=offsets, **arrays)
    assert p.stat().st_size < 20_000
    assert main(["pose", "predict", str(tmp_path / "m.pt"), str(p), "-o", str(tmp_path / "o.npz"), "--force"]) == 2
    assert "network input for 1000000 frames" in capsys.readouterr().err


# ------------------------------------------------------------------ checkpoints (issue 16, named examples)


@pytest.mark.parametrize("kind, config", [("mmpose", {}), ("mmpose", {"conv_channels": [3, 5], "hidden": [7],
                                                                       "dense_rank": 2, "conv_ranks": [0, 2]}),
                                          ("mmpose", {"hidden": [9], "image_size": 5}), ("mars", {}), ("mars", {"grid": 4}),
                                          ("mean", {}), ("temporal", {}), ("temporal", {"temporal": "gru"}),
                                          ("temporal", {"newest_features": 64, "pool": 1, "window": 3}),
                                          ("temporal", {"conv_ranks": [0, 4, 8], "dense_rank": 16, "hidden": []})])
def test_parameter_count_matches_torch(kind, config):
    cfg = validate_model_config(kind, config)
    net = build_model(kind, {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.items()})
    assert parameter_count(kind, cfg) == count_parameters(net)


def _tiny_mars():
    net = build_model("mars", {"conv_channels": [2], "hidden": 4})
    enc = MarsEncoder(bounds={k: (0.0, 1.0) for k in MarsEncoder._KEYS})
    return PoseModel(net, enc, np.zeros((25, 3), np.float32))


def _crafted(tmp_path, name, edit):
    p = tmp_path / "base.pt"
    save_checkpoint(p, _tiny_mars())
    payload = torch.load(p, weights_only=True)
    edit(payload)
    out = tmp_path / name
    torch.save(payload, out)
    return out


def test_checkpoint_asking_for_huge_layers_is_refused_before_building(tmp_path):
    def huge(pl):
        pl["model"] = {"kind": "mmpose", "config": {"hidden": [40000, 40000, 40000]}}
        pl["encoder"] = {"kind": "mmpose-image", "size": 16, "order": "grid", "third": "power",
                         "bounds": {k: [0.0, 1.0] for k in ("depth_m", "lateral_m", "elevation_m", "power_xy_db",
                                                            "power_xz_db")}}
        pl["state_dict"] = {}

    p = _crafted(tmp_path, "huge.pt", huge)
    assert p.stat().st_size < 8000
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(LimitError, match=r"huge\.pt.*max_model_parameters.*--max-model-params"):
        load_checkpoint(p)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # KiB: nothing of 6.8 GB built


@pytest.mark.parametrize("name, edit, match", [
    ("nan_dropout", lambda pl: pl["model"]["config"].update(dropout=float("nan")), "dropout"),
    ("no_conv", lambda pl: pl["model"]["config"].update(conv_channels=[]), "conv_channels"),
    ("neg_hidden", lambda pl: pl["model"]["config"].update(hidden=-3), "hidden"),
    ("str_grid", lambda pl: pl["model"]["config"].update(grid="8"), "grid"),
    ("empty_bounds", lambda pl: pl["encoder"].update(bounds={}), "bounds"),
    ("nan_bound", lambda pl: pl["encoder"]["bounds"].update(x_m=[float("nan"), 1.0]), "x_m"),
    ("no_bound", lambda pl: pl["encoder"]["bounds"].pop("power_db"), "power_db"),
    ("model_list", lambda pl: pl.update(model=[1, 2]), "model"),
    ("state_shape", lambda pl: pl["state_dict"].update({"head.1.weight": torch.zeros(3)}), "inconsistent"),
    ("mean_pose", lambda pl: pl.update(mean_pose_m=torch.zeros(3)), "mean_pose_m"),
    ("empty_hidden", lambda pl: pl.update(model={"kind": "mmpose", "config": {"hidden": []}}), "hidden"),
    ("unknown_kind", lambda pl: pl["model"].update(kind="other"), "unknown"),
])
def test_crafted_checkpoints_are_checkpoint_errors(tmp_path, name, edit, match):
    p = _crafted(tmp_path, f"{name}.pt", edit)
    with pytest.raises(CheckpointError, match=match) as err:
        load_checkpoint(p)
    assert str(p) in str(err.value)


def test_models_registry_is_covered():
    assert set(MODELS) == {"mmpose", "mars", "mean", "temporal", "points"}  # parameter_count knows every kind
