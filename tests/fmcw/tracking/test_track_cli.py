"""``fmcw track``: point files and captures to TRACKS.npz and JSON lines; bad input exits 2 with one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.errors import CaptureError
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.provenance import encode_provenance
from fmcw.tracking import TRACK_DTYPE, load_tracks

KEYS = ["id", "x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "n_points", "state"]


def _walker_clouds(n_frames=30, seed=0, sensor_z=1.0):
    """Two synthetic people in world axes, as a mounted radar at (0, 0, sensor_z) sees them."""
    rng = np.random.default_rng(seed)
    clouds = []
    for k in range(n_frames):
        t = 0.05 * k
        parts = []
        for start, v in (((-1.0, 2.0), (0.0, 0.8)), ((1.2, 3.5), (-0.8, 0.0))):
            c = np.asarray(start) + np.asarray(v) * t
            xy = c + rng.normal(0, 0.1, (15, 2))
            radial = xy @ np.asarray(v) / np.linalg.norm(xy, axis=1)
            parts.append((xy, radial))
        xy = np.concatenate([p[0] for p in parts])
        v = np.concatenate([p[1] for p in parts])
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=t, x_m=xy[:, 0], y_m=xy[:, 1],
                                             z_m=np.full(len(v), sensor_z), velocity_mps=v,
                                             snr_db=np.full(len(v), 20.0), range_m=np.linalg.norm(xy, axis=1)))
    return clouds


def _provenance(roll_deg=0.0, axes="world", profile_text="frameCfg 0 1 128 0 50 1 0\n"):
    return {"format": "fmcw-point-provenance", "version": 1, "producer": "test", "source": None,
            "profile": {"source": "test", "text": profile_text}, "board": "AWR1642BOOST", "chain": None,
            "mounting": {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": roll_deg,
                         "axes": axes}, "power_fields": ["snr_db"]}


@pytest.fixture()
def points(tmp_path):
    path = tmp_path / "r1.npz"
    save_npz(path, _walker_clouds(), provenance=_provenance())
    return path


def test_track_writes_tracks_and_json_lines(points, tmp_path, capsys):
    out = tmp_path / "tracks.npz"
    assert main(["track", str(points), "-o", str(out), "--json-lines"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = json.loads(lines[0])
    assert header["provenance"]["format"] == "fmcw-tracks"
    assert header["provenance"]["points"]["mounting"]["position_m"] == [0.0, 0.0, 1.0]
    frames = [json.loads(x) for x in lines[1:]]
    assert len(frames) == 30 and list(frames[0]) == ["frame", "timestamp_s", "tracks"]
    last = frames[-1]["tracks"]
    assert len(last) == 2 and all(list(t) == KEYS for t in last)
    assert {t["state"] for t in last} == {"active"}
    # the lines and the file say the same
    tf = load_tracks(out)
    assert len(tf.frames) == 30
    f = tf.frames[-1]
    assert f.tracks.dtype == TRACK_DTYPE and f.point_track.size == 30
    assert sorted(f.tracks["id"].tolist()) == sorted(t["id"] for t in last)
    # every point of the last frame belongs to one of the two people (no reason codes)
    assert set(f.point_track.tolist()) == set(f.tracks["id"].tolist())
    assert np.allclose(sorted(f.tracks["x_m"]), sorted(t["x_m"] for t in last))
    assert tf.provenance["tracker"]["frame_period_s"] == pytest.approx(0.05)


def test_track_r2_gives_heights(points, tmp_path, capsys):
    # R-2 sees the two people's depth and height (lateral position unknown: x = 0)
    r2 = []
    for c in _walker_clouds():
        p = c.points.copy()
        p["x_m"] = 0.0
        p["z_m"] = np.where(p["y_m"] > 2.9, 1.6, 0.9)
        r2.append(PointCloud(p, c.frame, c.timestamp_s))
    r2_path = tmp_path / "r2.npz"
    save_npz(r2_path, r2, provenance=_provenance(roll_deg=-90.0))
    out = tmp_path / "tracks.npz"
    assert main(["track", str(points), "--r2", str(r2_path), "-o", str(out)]) == 0
    # frame 10: the first person at 2.4 m depth, the second at 3.5 m; by frame 29 they are 0.3 m apart in depth
    f = load_tracks(out).frames[10]
    back, front = sorted(f.tracks, key=lambda t: -t["y_m"])
    assert back["z_m"] == pytest.approx(1.6) and front["z_m"] == pytest.approx(0.9)
    assert "between two tracks at one depth" in capsys.readouterr().err
    assert load_tracks(out).r2_point_track[-1].size == 30


def _one_line_exit_2(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


def test_points_without_velocity_exit_2(tmp_path, capsys):
    path = tmp_path / "novel.npz"
    c = _walker_clouds(3)
    arrays = {name: np.concatenate([x.points[name] for x in c]) for name in ("x_m", "y_m", "z_m", "range_m")}
    arrays["frame_offsets"] = np.array([0, 30, 60, 90])
    arrays["provenance"] = encode_provenance(_provenance())
    np.savez(path, **arrays)
    _one_line_exit_2(capsys, ["track", str(path), "-o", str(tmp_path / "t.npz")], "no velocity")


def test_mountings_that_disagree_exit_2(points, tmp_path, capsys):
    _one_line_exit_2(capsys, ["track", str(points), "--position-m", "0,0,2", "-o", str(tmp_path / "t.npz")],
                     "disagree")
    board = tmp_path / "board.npz"
    save_npz(board, _walker_clouds(), provenance=_provenance(axes="board"))
    _one_line_exit_2(capsys, ["track", str(points), "--r2", str(board), "-o", str(tmp_path / "t.npz")], "disagree")
    other = tmp_path / "other.npz"
    save_npz(other, _walker_clouds(), provenance=_provenance(roll_deg=-90.0, profile_text="frameCfg 0 1 64 0 100 1 0\n"))
    _one_line_exit_2(capsys, ["track", str(points), "--r2", str(other), "-o", str(tmp_path / "t.npz")],
                     "different chirp profiles")


def test_crowd_larger_than_max_tracks_is_reported(points, tmp_path, capsys):
    assert main(["track", str(points), "--max-tracks", "1", "-o", str(tmp_path / "t.npz")]) == 0
    err = capsys.readouterr().err
    assert "larger than --max-tracks 1" in err
    tf = load_tracks(tmp_path / "t.npz")
    assert max(len(f.tracks) for f in tf.frames) == 1 and sum(f.refused for f in tf.frames) > 0


def test_damaged_track_files_are_refused(points, tmp_path):
    out = tmp_path / "t.npz"
    assert main(["track", str(points), "-o", str(out), "--quiet"]) == 0
    with np.load(out) as z:
        arrays = dict(z)
    bad = dict(arrays, track_offsets=arrays["track_offsets"][::-1].copy())
    np.savez(tmp_path / "bad.npz", **bad)
    with pytest.raises(CaptureError, match="track_offsets"):
        load_tracks(tmp_path / "bad.npz")
    with pytest.raises(CaptureError, match="not a track file"):
        load_tracks(points)
    (tmp_path / "cut.npz").write_bytes(out.read_bytes()[:200])
    with pytest.raises(CaptureError):
        load_tracks(tmp_path / "cut.npz")


@pytest.mark.timeout(300)
def test_track_a_simulated_capture_with_truth(tmp_path, capsys):
    pytest.importorskip("motmetrics")
    sim = tmp_path / "sim"
    assert main(["simulate", "--scene", "crowd", "--people", "2", "--frames", "30", "--seed", "5",
                 "--scatterers", "80", "-o", str(sim), "--quiet"]) == 0
    out = tmp_path / "t.npz"
    assert main(["track", str(sim / "R-1" / "adc_data.bin"), "--position-m", "0,0,1", "--no-peak-grouping",
                 "--r2", str(sim / "R-2" / "adc_data.bin"), "-o", str(out), "--truth", str(sim)]) == 0
    text = capsys.readouterr().out
    lines = [ln for ln in text.splitlines() if "MOTA" in ln]
    assert lines[0].startswith("group tracker: MOTA") and lines[1].startswith("nearest neighbour: MOTA")
    mota = float(lines[0].split("MOTA ")[1].split(",")[0])
    assert mota >= 0.9
    tf = load_tracks(out)
    assert tf.provenance["points"]["mounting"]["axes"] == "world"
    assert tf.provenance["r2_points"]["mounting"]["roll_deg"] == -90.0
    # people are 1.6-1.9 m tall: their R-2 points put a 2-D track's height between knee and head
    z = np.concatenate([f.active["z_m"] for f in tf.frames[10:]])
    assert z.size and 0.3 < np.median(z) < 1.6
