"""``fmcw pose train | evaluate | predict`` end to end on a small recording."""

import json

import numpy as np

from fmcw.cli import main
from fmcw.pointcloud import save_npz


def test_train_evaluate_predict(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    clouds = moving_recording(rec)
    model = tmp_path / "m.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "mars", "--epochs", "2", "--seed", "1",
                 "--quiet", "-o", str(model), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["epochs_run"] == 2 and out["n_train"] + out["n_val"] == 60

    figs = tmp_path / "figs"
    assert main(["pose", "evaluate", str(model), "--data", str(rec), "--figures", str(figs), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["n_frames"] == 60
    for key in ("mae_cm", "mae_cm_17", "baseline_mae_cm_17"):
        assert set(s[key]) == {"x", "y", "z"}
    assert isinstance(s["mpjpe_cm_17"], float)
    names = {p.name for p in figs.iterdir()}
    assert names == {"loss_curves.png", "mae_per_joint.png", "skeletons.png", "euclid_vs_baseline.png",
                     "error_cdf.png"}
    assert all((figs / n).stat().st_size > 1000 for n in names)
    # a second run into the same folder is refused (nothing replaced) unless --overwrite says so
    before = {n: (figs / n).stat().st_mtime_ns for n in names}
    assert main(["pose", "evaluate", str(model), "--data", str(rec), "--figures", str(figs)]) == 2
    err = capsys.readouterr().err
    assert "--figures" in err and "--overwrite" in err and err.count("\n") == 1
    assert {n: (figs / n).stat().st_mtime_ns for n in names} == before
    assert main(["pose", "evaluate", str(model), "--data", str(rec), "--figures", str(figs), "--overwrite",
                 "--json"]) == 0
    capsys.readouterr()
    assert all((figs / n).stat().st_mtime_ns > before[n] for n in names)

    assert main(["pose", "evaluate", str(model), "--data", str(rec), "--per-joint"]) == 0
    assert "beats the mean pose in every axis" in capsys.readouterr().out

    pts = tmp_path / "pts.npz"
    save_npz(pts, clouds[:7])
    sk = tmp_path / "sk.npz"
    assert main(["pose", "predict", str(model), str(pts), "-o", str(sk)]) == 0
    with np.load(sk, allow_pickle=False) as z:
        assert z["joints_m"].shape == (7, 25, 3)
        assert z["frame_index"].tolist() == list(range(7))
        assert z["joint_names"][3] == "Head"
        pred = z["joints_m"]

    # scored against ground truth by frame index (frames without truth are NaN and left out), and drawn
    truth = np.full((9, 25, 3), np.nan)
    truth[:5] = pred[:5] + np.array([0.03, 0.0, -0.04])  # 3 cm in x, 4 cm in z: 5 cm Euclidean
    np.savez(tmp_path / "truth.npz", joints=truth)
    fig = tmp_path / "sk.png"
    assert main(["pose", "predict", str(model), str(pts), "-o", str(sk), "--truth", str(tmp_path / "truth.npz"),
                 "--figure", str(fig)]) == 0
    out = capsys.readouterr().out
    assert "(5 frames, 17 joints): MAE x 3.00  y 0.00  z 4.00 cm, MPJPE 5.00 cm" in out
    assert fig.stat().st_size > 1000
    np.savez(tmp_path / "bad.npz", skeleton=truth)
    assert main(["pose", "predict", str(model), str(pts), "-o", str(sk), "--truth", str(tmp_path / "bad.npz")]) == 2
    assert "no `joints` array" in capsys.readouterr().err


def test_bad_data_exits_2(tmp_path, capsys):
    assert main(["pose", "train", "--data", str(tmp_path / "nothing"), "-o", str(tmp_path / "m.pt")]) == 2
    assert "neither a dataset name" in capsys.readouterr().err
    assert main(["pose", "train", "--data", "mars", "--subjects", "x", "-o", str(tmp_path / "m.pt")]) == 2


def test_predict_two_radars_from_two_files(tmp_path, capsys, two_radar_model):
    """R-2 clouds given with --r2 (as two `fmcw process` outputs) == the same clouds as r2_* arrays of one file."""
    m = two_radar_model(tmp_path)
    r1, r2, both, model = m["r1"], m["r2"], m["both"], m["model"]
    capsys.readouterr()
    p1, p2 = tmp_path / "p1.npz", tmp_path / "p2.npz"
    save_npz(p1, r1)
    save_npz(p2, r2)
    assert main(["pose", "predict", str(model), str(p1), "--r2", str(p2), "-o", str(tmp_path / "a.npz")]) == 0
    assert main(["pose", "predict", str(model), str(both), "-o", str(tmp_path / "b.npz")]) == 0
    with np.load(tmp_path / "a.npz") as a, np.load(tmp_path / "b.npz") as b:
        assert a["joints_m"].shape == (40, 25, 3)
        np.testing.assert_array_equal(a["joints_m"], b["joints_m"])
    # without R-2 the two-radar model refuses; R-2 given twice is refused
    assert main(["pose", "predict", str(model), str(p1), "-o", str(tmp_path / "c.npz")]) == 2
    assert "R-2" in capsys.readouterr().err
    assert main(["pose", "predict", str(model), str(both), "--r2", str(p2), "-o", str(tmp_path / "d.npz")]) == 2
    assert "already holds R-2" in capsys.readouterr().err
