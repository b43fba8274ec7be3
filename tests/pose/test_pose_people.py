"""``fmcw pose predict MODEL POINTS --tracks TRACKS.npz``: one skeleton per track and frame (pose.people)."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.tracking import load_tracks


def _two_people(n=30, seed=0, profile_text="frameCfg 0 1 128 0 50 1 0\n"):
    """Two people walking apart (1.5 m), as a mounted radar at (0, 0, 1) sees them, with provenance."""
    rng = np.random.default_rng(seed)
    clouds = []
    for k in range(n):
        t = 0.05 * k
        parts = []
        for start, v in (((-0.8, 2.0), (0.0, 0.8)), ((0.8, 3.5), (0.0, -0.6))):
            c = np.asarray(start) + np.asarray(v) * t
            xy = c + rng.normal(0, 0.1, (15, 2))
            z = 1.0 + rng.normal(0, 0.3, 15)
            parts.append((xy, z, xy @ np.asarray(v) / np.linalg.norm(xy, axis=1)))
        xy = np.concatenate([p[0] for p in parts])
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=t, x_m=xy[:, 0], y_m=xy[:, 1],
                                             z_m=np.concatenate([p[1] for p in parts]),
                                             velocity_mps=np.concatenate([p[2] for p in parts]),
                                             snr_db=np.full(30, 20.0), rcs_db=rng.uniform(0, 30, 30)))
    prov = {"format": "fmcw-point-provenance", "version": 1, "producer": "test", "source": None,
            "profile": {"source": "test", "text": profile_text}, "board": "AWR1642BOOST", "chain": None,
            "mounting": {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0,
                         "axes": "world"}, "power_fields": ["rcs_db", "snr_db"]}
    return clouds, prov


@pytest.mark.timeout(300)
def test_one_skeleton_per_track_equals_the_single_person_path(tmp_path, capsys, moving_recording):
    rec = tmp_path / "rec.npz"
    moving_recording(rec)
    model = tmp_path / "m.pt"
    assert main(["pose", "train", "--data", str(rec), "--model", "mars", "--epochs", "1", "--seed", "1",
                 "--quiet", "-o", str(model)]) == 0
    clouds, prov = _two_people()
    pts = tmp_path / "pts.npz"
    save_npz(pts, clouds, provenance=prov)
    tracks = tmp_path / "tracks.npz"
    assert main(["track", str(pts), "-o", str(tracks), "--quiet"]) == 0
    out = tmp_path / "people.npz"
    capsys.readouterr()
    assert main(["pose", "predict", str(model), str(pts), "--tracks", str(tracks), "-o", str(out), "--force",
                 "--absolute"]) == 0
    tf = load_tracks(tracks)
    n_rows = sum(int(np.sum(f.tracks["state"] == 2)) for f in tf.frames)
    with np.load(out, allow_pickle=False) as z:
        joints, ids, frames = z["joints_m"], z["track_id"], z["frame_index"]
    assert joints.shape == (n_rows, 25, 3) and n_rows >= 2 * 25
    assert len(set(ids.tolist())) == 2
    # each person's skeleton is what the single-person path gives for that person's points alone
    k = int(frames[-1])
    f = tf.frames[k]
    for tid in set(ids.tolist()):
        mine = f.point_track == tid
        single = tmp_path / f"single{tid}.npz"
        save_npz(single, [PointCloud(clouds[k].points[mine], k, clouds[k].timestamp_s)], provenance=prov)
        assert main(["pose", "predict", str(model), str(single), "-o", str(tmp_path / "s.npz"), "--force"]) == 0
        with np.load(tmp_path / "s.npz") as z:
            np.testing.assert_allclose(joints[(frames == k) & (ids == tid)][0], z["joints_m"][0], atol=1e-5)
        assert 10 <= mine.sum() <= 20  # and the tracker gave it one person's 15 points, give or take
    # by default each person is predicted moved to where the training people stood, then moved back
    from pose.checkpoint import load_checkpoint
    from pose.people import model_centre_xy_m

    centre = model_centre_xy_m(load_checkpoint(model))
    assert main(["pose", "predict", str(model), str(pts), "--tracks", str(tracks), "-o", str(out), "--force"]) == 0
    with np.load(out, allow_pickle=False) as z:
        moved_joints, ids, frames = z["joints_m"], z["track_id"], z["frame_index"]
    for tid in set(ids.tolist()):
        row = f.tracks[f.tracks["id"] == tid][0]
        offset = centre - (row["x_m"], row["y_m"])
        assert np.hypot(*offset) > 0.3  # the two people stand away from the training data's centre
        mine = clouds[k].points[f.point_track == tid].copy()
        mine["x_m"] += offset[0]
        mine["y_m"] += offset[1]
        save_npz(tmp_path / "moved.npz", [PointCloud(mine, k, clouds[k].timestamp_s)], provenance=prov)
        assert main(["pose", "predict", str(model), str(tmp_path / "moved.npz"), "-o", str(tmp_path / "s.npz"),
                     "--force"]) == 0
        with np.load(tmp_path / "s.npz") as z:
            want = z["joints_m"][0].copy()
        want[:, :2] -= offset.astype(np.float32)
        np.testing.assert_allclose(moved_joints[(frames == k) & (ids == tid)][0], want, atol=1e-4)
    capsys.readouterr()
    assert main(["pose", "predict", str(model), str(pts), "-o", str(out), "--force", "--absolute"]) == 2
    assert "--absolute applies with --tracks only" in capsys.readouterr().err
    # tracks made from clouds of another profile are refused with one line
    other = tmp_path / "other.npz"
    clouds2, prov2 = _two_people(profile_text="frameCfg 0 1 64 0 100 1 0\n")
    save_npz(other, clouds2, provenance=prov2)
    capsys.readouterr()
    assert main(["pose", "predict", str(model), str(other), "--tracks", str(tracks), "-o", str(out), "--force"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("fmcw: error:")]
    assert len(err) == 1 and "another chirp profile" in err[0]


@pytest.mark.timeout(300)
def test_two_radar_model_gets_each_persons_r2_points_by_depth(tmp_path, capsys, two_radar_model):
    model = two_radar_model(tmp_path, r2_lateral=False, r2_delay_s=0.0, r2_seed=5)["model"]
    clouds, prov = _two_people()
    # each person's points at their depth and a height of their own (x unknown to R-2)
    r2_people = []
    for c in clouds:
        p = c.points.copy()
        p["x_m"] = 0.0
        p["z_m"] = np.repeat([0.8, 1.5], 15)
        r2_people.append(PointCloud(p, c.frame, c.timestamp_s))
    pts, pts2 = tmp_path / "pts.npz", tmp_path / "pts2.npz"
    save_npz(pts, clouds, provenance=prov)
    prov2 = dict(prov, mounting=dict(prov["mounting"], roll_deg=-90.0))
    save_npz(pts2, r2_people, provenance=prov2)
    tracks = tmp_path / "tracks.npz"
    assert main(["track", str(pts), "--r2", str(pts2), "-o", str(tracks), "--quiet"]) == 0
    out = tmp_path / "people.npz"
    capsys.readouterr()
    assert main(["pose", "predict", str(model), str(pts), "--r2", str(pts2), "--tracks", str(tracks), "-o", str(out),
                 "--force"]) == 0
    with np.load(out) as z:
        ids, frames = z["track_id"], z["frame_index"]
    assert len(set(ids.tolist())) == 2
    # the people are 1.5 m apart in depth at frame 0 and 0.5 m apart at the end: R-2's points split by depth
    from pose.data.recorded import load_points
    from pose.people import split_by_track

    c1, c2, index, _ = load_points(pts, power_field="rcs_db", r2_path=pts2)
    person, person_r2, rows = split_by_track(c1, c2, index, load_tracks(tracks))
    first = np.flatnonzero(rows["frame_index"] == 5)
    heights = sorted(float(np.median(person_r2.frame(int(i))[:, 2])) for i in first)
    assert heights == pytest.approx([0.8, 1.5])
