"""``fmcw track --scene-boxes``: boundary and static boxes from a simulated scene's scene.json or a JSON file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.simulate.scene import ROOM_DEPTH_M, room_boxes
from fmcw.tracking import MAX_BOXES, POINT_OUTSIDE, load_tracks

_PEOPLE = (((-1.0, 2.0), (0.0, 0.8)),   # walks away from the radars at x = -1
           ((1.2, 3.5), (-0.8, 0.0)),   # crosses at y = 3.5, x > 0 for the first 1.5 s
           ((0.0, 5.6), (0.8, 0.0)))    # walks across 0.6 m behind the simulated room's back wall (y = 5)


def _clouds(n_frames=24, seed=0):
    """Three people walking in world axes, as a radar at (0, 0, 1) sees them (15 points each)."""
    rng = np.random.default_rng(seed)
    clouds = []
    for k in range(n_frames):
        t = 0.05 * k
        xy, v = [], []
        for start, vel in _PEOPLE:
            p = np.asarray(start) + np.asarray(vel) * t + rng.normal(0, 0.08, (15, 2))
            xy.append(p)
            v.append(p @ np.asarray(vel) / np.linalg.norm(p, axis=1))
        xy, v = np.concatenate(xy), np.concatenate(v)
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=t, x_m=xy[:, 0], y_m=xy[:, 1],
                                             z_m=np.full(len(v), 1.0), velocity_mps=v, snr_db=np.full(len(v), 20.0),
                                             range_m=np.linalg.norm(xy, axis=1)))
    return clouds


@pytest.fixture()
def points(tmp_path):
    prov = {"format": "fmcw-point-provenance", "version": 1, "producer": "test", "source": None,
            "profile": {"source": "test", "text": "frameCfg 0 1 128 0 50 1 0\n"}, "board": "AWR1642BOOST",
            "chain": None, "mounting": {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0,
                                        "roll_deg": 0.0, "axes": "world"}, "power_fields": ["snr_db"]}
    path = tmp_path / "points.npz"
    save_npz(path, _clouds(), provenance=prov)
    return path


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """A (two-frame) fmcw simulate folder: its scene.json carries the simulated room's boxes."""
    out = tmp_path_factory.mktemp("boxes") / "sim"
    assert main(["simulate", "--scene", "point", "--frames", "2", "--quiet", "-o", str(out)]) == 0
    return out


def _people_tracked(path):
    tf = load_tracks(path)
    last = tf.frames[-1]
    return tf, sorted(last.active["y_m"].round(1).tolist())


def test_the_simulated_rooms_boxes_leave_out_the_walker_behind_its_back_wall(points, scene, tmp_path):
    # the default boundary box reaches y = 10 m: the third walker is a person there
    assert main(["track", str(points), "-o", str(tmp_path / "default.npz"), "--quiet"]) == 0
    _, ys = _people_tracked(tmp_path / "default.npz")
    assert len(ys) == 3 and max(ys) > ROOM_DEPTH_M
    # the scene's room ends at its back wall: those points are outside the scene, and nobody is tracked there
    assert main(["track", str(points), "--scene-boxes", str(scene), "-o", str(tmp_path / "room.npz"),
                 "--quiet"]) == 0
    tf, ys = _people_tracked(tmp_path / "room.npz")
    assert len(ys) == 2 and max(ys) < ROOM_DEPTH_M
    assert tf.provenance["tracker"]["boundary_boxes"] == room_boxes()["boundary_boxes"]
    assert tf.provenance["tracker"]["static_boxes"] == room_boxes()["static_boxes"]
    for f, cloud in zip(tf.frames, _clouds()):
        behind = cloud.points["y_m"] > ROOM_DEPTH_M
        assert np.all(f.point_track[behind] == POINT_OUTSIDE)
        assert not np.any(f.point_track[~behind] == POINT_OUTSIDE)


def test_a_json_file_of_boxes_sets_them(points, tmp_path):
    boxes = tmp_path / "boxes.json"
    # only the left half of the room: the walker at x = -1 is the one person in the scene
    boxes.write_text(json.dumps({"boundary_boxes": [[-3.0, 0.0, 0.2, 5.0, -0.2, 2.7]],
                                 "static_boxes": [[-2.5, -0.3, 0.5, 4.5, 0.0, 2.5]]}))
    assert main(["track", str(points), "--scene-boxes", str(boxes), "-o", str(tmp_path / "t.npz"), "--quiet"]) == 0
    tf = load_tracks(tmp_path / "t.npz")
    last = tf.frames[-1].active
    assert len(last) == 1 and last["x_m"][0] == pytest.approx(-1.0, abs=0.2)
    assert tf.provenance["tracker"]["static_boxes"] == [[-2.5, -0.3, 0.5, 4.5, 0.0, 2.5]]


def _one_line_exit_2(capsys, argv, match):
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and match in err[0], err


BOX = [-2.0, 2.0, 0.2, 5.0, 0.0, 2.5]


@pytest.mark.parametrize("text, match", [
    ('{"boundary_boxes": [[-2, 2, 0.2, NaN, 0, 2.5]]}', "six finite numbers"),
    ('{"boundary_boxes": [[-2, 2, 0.2, Infinity, 0, 2.5]]}', "six finite numbers"),
    ('{"boundary_boxes": [[-2, 2, 0.2, 1e400, 0, 2.5]]}', "six finite numbers"),
    ('{"boundary_boxes": [[-2, 2, 0.2, "5", 0, 2.5]]}', "six finite numbers"),
    ('{"boundary_boxes": [[-2, 2, 0.2, true, 0, 2.5]]}', "six finite numbers"),
    ('{"boundary_boxes": [[-2, 2, 0.2, 5, 0]]}', "six finite numbers"),
    ('{"boundary_boxes": [[2, -2, 0.2, 5, 0, 2.5]]}', "X0 < X1"),
    ('{"static_boxes": [[-2, 2, 5, 5, 0, 2.5]]}', "Y0 < Y1"),
    (json.dumps({"boundary_boxes": [BOX] * (MAX_BOXES + 1)}), f"1 to {MAX_BOXES} boxes"),
    (json.dumps({"static_boxes": [BOX] * (MAX_BOXES + 1)}), f"0 to {MAX_BOXES} boxes"),
    ('{"boundary_boxes": []}', "1 to"),
    ('{"boundary_box": [[-2, 2, 0.2, 5, 0, 2.5]]}', "unknown key"),
    ('[[-2, 2, 0.2, 5, 0, 2.5]]', "expected an object"),
    ('{}', "expected an object"),
    ('{"boundary_boxes": [[-2, 2, 0.2, 5, 0, 2.5]', "not readable as JSON"),
])
def test_bad_boxes_exit_2_with_one_line(points, tmp_path, capsys, text, match):
    boxes = tmp_path / "boxes.json"
    boxes.write_text(text)
    _one_line_exit_2(capsys, ["track", str(points), "--scene-boxes", str(boxes), "-o", str(tmp_path / "t.npz")],
                     match)
    assert not (tmp_path / "t.npz").exists()


def test_boxes_given_two_ways_or_missing_exit_2(points, scene, tmp_path, capsys):
    out = str(tmp_path / "t.npz")
    _one_line_exit_2(capsys, ["track", str(points), "--scene-boxes", str(scene), "--boundary-box=-3,3,0.2,6,0,2.5",
                              "-o", out], "give them one way")
    _one_line_exit_2(capsys, ["track", str(points), "--scene-boxes", str(tmp_path), "-o", out], "no scene.json")
    _one_line_exit_2(capsys, ["track", str(points), "--scene-boxes", str(tmp_path / "none.json"), "-o", out],
                     "--scene-boxes")
    # a scene.json of a run written before it carried the boxes
    old = tmp_path / "old"
    old.mkdir()
    doc = json.loads((scene / "scene.json").read_text())
    del doc["tracking_boxes"]
    (old / "scene.json").write_text(json.dumps(doc))
    _one_line_exit_2(capsys, ["track", str(points), "--scene-boxes", str(old), "-o", out], "no tracking_boxes")
    # --static-box with a file that gives only boundary boxes: each kind one way
    boxes = tmp_path / "boundary.json"
    boxes.write_text(json.dumps({"boundary_boxes": [BOX]}))
    assert main(["track", str(points), "--scene-boxes", str(boxes), "--static-box=-1,1,1,4,0,2", "-o", out,
                 "--quiet"]) == 0
    tracker = load_tracks(out).provenance["tracker"]
    assert tracker["boundary_boxes"] == [BOX] and tracker["static_boxes"] == [[-1.0, 1.0, 1.0, 4.0, 0.0, 2.0]]
