"""``fmcw export`` of tracks (TRACKS.npz) and per-person skeletons: a simulated crowd tracked, exported, read back.

The bag is read with rosbags, the recording with rerun-sdk's reader, and
both are compared field for field with what ``load_tracks`` and the
skeleton file hold (ids, positions, stamps, deletions).
"""

from __future__ import annotations

import datetime

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.tracking import STATE_ACTIVE, STATE_DETECT, TRACK_DTYPE, TrackFrame, load_tracks, save_tracks

pytest.importorskip("rosbags", reason="the ros2 extra (rosbags) is not installed")

START = "2026-01-02T03:04:05.25Z"
START_NS = (int(datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.timezone.utc).timestamp()) * 10**9
            + 250_000_000)
DELETE, CYLINDER, TEXT_VIEW_FACING, SPHERE_LIST, LINE_LIST = 2, 3, 9, 7, 5


def _moving_recording(path, n=40, seed=0):
    """A small one-radar training recording of a person moving (for a one-epoch model)."""
    from fmcw.pointcloud import PointCloud
    from pose.data.recorded import save_recording

    rng = np.random.default_rng(seed)
    template = rng.normal(scale=0.3, size=(25, 3))
    clouds, joints = [], []
    for k in range(n):
        c = np.array([np.sin(k / 7), 2.0 + 0.3 * np.cos(k / 5), 0.1 * np.sin(k / 3)])
        m = int(rng.integers(5, 30))
        xyz = c + rng.normal(scale=0.1, size=(m, 3))
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=0.05 * k, x_m=xyz[:, 0], y_m=xyz[:, 1],
                                             z_m=xyz[:, 2], rcs_db=rng.uniform(0, 30, m),
                                             velocity_mps=rng.normal(size=m)))
        joints.append(template + c)
    save_recording(path, clouds, np.array(joints), np.array([c.timestamp_s for c in clouds]), subject=1)


@pytest.fixture(scope="module")
def crowd(tmp_path_factory):
    """Two simulated people with few scatterers, R-1 processed (mounted 1 m up: world axes), tracked, and the
    per-person skeletons of a one-epoch model (``pose predict --tracks``)."""
    root = tmp_path_factory.mktemp("crowd")
    sim = root / "sim"
    assert main(["simulate", "--scene", "crowd", "--people", "2", "--scatterers", "60", "--frames", "12",
                 "--seed", "0", "-o", str(sim), "--quiet"]) == 0
    pts, tracks = root / "p.npz", root / "t.npz"
    assert main(["process", str(sim / "R-1" / "adc_data.bin"), "--position-m", "0,0,1", "-o", str(pts),
                 "--quiet"]) == 0
    assert main(["track", str(pts), "-o", str(tracks), "--quiet"]) == 0
    rec, model, people = root / "rec.npz", root / "m.pt", root / "people.npz"
    _moving_recording(rec)
    assert main(["pose", "train", "--data", str(rec), "--model", "mars", "--epochs", "1", "--seed", "1", "--quiet",
                 "-o", str(model)]) == 0
    assert main(["pose", "predict", str(model), str(pts), "--tracks", str(tracks), "-o", str(people),
                 "--force"]) == 0
    return {"root": root, "sim": sim, "points": pts, "tracks": tracks, "people": people}


def _read_bag(path):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    with Reader(path) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, ts.deserialize_cdr(raw, conn.msgtype), conn.msgtype))
    return out


def _stamp(m):
    return m.header.stamp.sec * 10**9 + m.header.stamp.nanosec


def _active(frame):
    return frame.tracks[frame.tracks["state"] == STATE_ACTIVE]


def _check_track_messages(msgs, frames, start_ns=START_NS):
    """Every frame's message against the track file: stamps, ids, positions, labels, deletions, colours."""
    assert len(msgs) == len(frames)
    colours = {}
    before = set()
    for (t, m, kind), f in zip(msgs, frames):
        assert kind == "visualization_msgs/msg/MarkerArray"
        ns = start_ns + round(f.timestamp_s * 1e9)
        assert t == ns and all(_stamp(x) == ns for x in m.markers)
        act = _active(f)
        now = set(act["id"].tolist())
        dels = [x for x in m.markers if x.action == DELETE]
        assert sorted((x.ns, x.id) for x in dels) == sorted((s, i) for i in before - now
                                                              for s in ("tracks", "track_labels"))
        bodies = [x for x in m.markers if x.action != DELETE and x.ns == "tracks"]
        labels = [x for x in m.markers if x.action != DELETE and x.ns == "track_labels"]
        assert [x.id for x in bodies] == [x.id for x in labels] == act["id"].tolist()
        for x, lab, row in zip(bodies, labels, act):
            assert x.type == CYLINDER and lab.type == TEXT_VIEW_FACING
            assert x.header.frame_id == lab.header.frame_id == "world"
            assert (x.pose.position.x, x.pose.position.y, x.pose.position.z) == \
                (float(row["x_m"]), float(row["y_m"]), float(row["z_m"]))
            assert (lab.pose.position.x, lab.pose.position.y) == (float(row["x_m"]), float(row["y_m"]))
            assert lab.pose.position.z > x.pose.position.z + x.scale.z / 2  # the label above the cylinder
            assert lab.text == x.text == f"track {row['id']}"
            rgb = (x.color.r, x.color.g, x.color.b)
            assert colours.setdefault(int(row["id"]), rgb) == rgb  # one track, one colour
        before = now
    return colours


def test_tracks_of_a_crowd_read_back_from_the_bag(crowd, tmp_path):
    bag = tmp_path / "bag"
    assert main(["export", str(crowd["points"]), str(crowd["tracks"]), "--format", "ros2", "-o", str(bag),
                 "--start-utc", START, "--quiet"]) == 0
    msgs = _read_bag(bag)
    assert set(msgs) == {"/tf_static", "/ti_mmwave/radar_scan_pcl", "/fmcw/tracks"}
    frames = load_tracks(crowd["tracks"]).frames
    assert len(frames) == 12 and len(_active(frames[-1])) == 2  # both people are tracked by the end
    colours = _check_track_messages(msgs["/fmcw/tracks"], frames)
    assert len(set(colours.values())) == len(colours) == 2
    # the tracks and the clouds share the time line: one cloud per track message, same stamps
    assert [t for t, _, _ in msgs["/fmcw/tracks"]] == [t for t, _, _ in msgs["/ti_mmwave/radar_scan_pcl"]]
    # the tracks stand on the simulated people (world axes, SpineMid in the floor plane)
    with np.load(crowd["sim"] / "skeleton.npz") as z:
        truth = z["joints_all"][-1, :, 1, :2]
    last = _active(frames[-1])
    d = np.linalg.norm(np.c_[last["x_m"], last["y_m"]][:, None] - truth[None], axis=2)
    assert np.all(d.min(axis=1) < 0.5), d


def _frame(k, rows, n_points=3):
    tracks = np.zeros(len(rows), TRACK_DTYPE)
    for r, (tid, state, x) in zip(tracks, rows):
        r["id"], r["state"], r["x_m"], r["y_m"], r["z_m"], r["n_points"] = tid, state, x, 2.0 + 0.1 * k, 1.0, 5
    return TrackFrame(tracks, np.full(n_points, 255, np.uint8), k, 0.05 * k, 0)


def test_ended_tracks_are_deleted_and_detect_tracks_not_drawn(tmp_path):
    from fmcw.tracking.files import tracks_provenance

    a, d = STATE_ACTIVE, STATE_DETECT
    frames = [_frame(0, [(4, d, 0.0)]), _frame(1, [(4, a, 0.0), (7, a, 1.0)]), _frame(2, [(4, a, 0.1), (7, a, 1.1)]),
              _frame(3, [(7, a, 1.2), (9, d, -1.0)]), _frame(4, []), _frame(5, [(9, a, -1.0)])]
    path = tmp_path / "t.npz"
    save_tracks(path, frames, tracks_provenance(None, None, None, on_chip="test"))
    bag = tmp_path / "bag"
    assert main(["export", str(path), "--format", "ros2", "-o", str(bag), "--topic-prefix", "/left",
                 "--start-utc", START, "--quiet"]) == 0
    msgs = _read_bag(bag)
    assert set(msgs) == {"/left/fmcw/tracks"}  # no radar: no /tf_static; the prefix given is kept
    _check_track_messages(msgs["/left/fmcw/tracks"], frames)
    deleted = [sorted({x.id for x in m.markers if x.action == DELETE}) for _, m, _ in msgs["/left/fmcw/tracks"]]
    assert deleted == [[], [], [], [4], [7], []]
    drawn = [[x.id for x in m.markers if x.action != DELETE and x.ns == "tracks"] for _, m, _ in
             msgs["/left/fmcw/tracks"]]
    assert drawn == [[], [4, 7], [4, 7], [7], [], [9]]


def _rrd_rows(path):
    """``{entity: [(time ns or None, row dict)]}`` of a recording, read with rerun-sdk's reader."""
    import rerun as rr

    out = {}
    for c in rr.chunk.RrdReader(path).stream().to_chunks():
        b = c.to_record_batch()
        times = b.column("time").cast("int64").to_pylist() if "time" in b.schema.names else [None] * b.num_rows
        for t, row in zip(times, b.to_pylist()):
            out.setdefault(str(c.entity_path), []).append((t, row))
    for rows in out.values():
        rows.sort(key=lambda r: -1 if r[0] is None else r[0])
    return out


def _rgba(rgb):
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 0xFF


def test_tracks_and_people_in_the_rerun_recording(crowd, tmp_path):
    pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    from fmcw.export.people import track_color

    out = tmp_path / "crowd.rrd"
    assert main(["export", str(crowd["points"]), str(crowd["tracks"]), str(crowd["people"]), "--format", "rerun",
                 "-o", str(out), "--start-utc", START, "--quiet"]) == 0
    rows = _rrd_rows(out)
    frames = load_tracks(crowd["tracks"]).frames
    got = rows["/world/tracks"]
    assert len(got) == len(frames)
    for (t, row), f in zip(got, frames):
        act = _active(f)
        assert t == START_NS + round(f.timestamp_s * 1e9)
        assert (row.get("Boxes3D:class_ids") or []) == act["id"].tolist()
        assert (row.get("Boxes3D:labels") or []) == [f"track {i}" for i in act["id"]]
        np.testing.assert_array_equal(np.asarray(row.get("Boxes3D:centers") or np.zeros((0, 3)), np.float32),
                                      np.c_[act["x_m"], act["y_m"], act["z_m"]])
    (_, ctx), = rows["/world"]
    info = {e["class_id"]: e["class_description"]["info"] for e in ctx["AnnotationContext:context"][0]}
    ids = {int(i) for f in frames for i in _active(f)["id"]}
    assert set(info) == ids
    for i in ids:  # one colour per track id, the one the bag gives it too
        assert info[i]["color"] == _rgba(track_color(i)) and info[i]["label"] == f"track {i}"
    with np.load(crowd["people"]) as z:
        joints, tid, stamps = z["joints_m"], z["track_id"], z["timestamp_s"]
    for i in set(tid.tolist()):  # one entity path per track
        mine = np.flatnonzero(tid == i)
        j = rows[f"/world/people/{i}/joints"]
        assert len(j) == mine.size == len(rows[f"/world/people/{i}/bones"])
        assert [t for t, _ in j] == [START_NS + round(s * 1e9) for s in stamps[mine]]
        np.testing.assert_array_equal(np.asarray(j[-1][1]["Points3D:positions"], np.float32), joints[mine[-1]])


def test_per_person_skeletons_in_the_bag(crowd, tmp_path):
    bag = tmp_path / "bag"
    assert main(["export", str(crowd["points"]), str(crowd["people"]), "--format", "ros2", "-o", str(bag),
                 "--start-utc", START, "--quiet"]) == 0
    msgs = _read_bag(bag)["/skeleton"]
    with np.load(crowd["people"]) as z:
        joints, tid, index, stamps = z["joints_m"], z["track_id"], z["frame_index"], z["timestamp_s"]
    frames = sorted(set(index.tolist()))
    assert len(msgs) == len(frames) and len(set(tid.tolist())) == 2
    before = set()
    for (t, m, _), f in zip(msgs, frames):
        rows = np.flatnonzero(index == f)
        assert t == START_NS + round(stamps[rows[0]] * 1e9) and all(_stamp(x) == t for x in m.markers)
        now = set(tid[rows].tolist())
        assert sorted((x.ns, x.id) for x in m.markers if x.action == DELETE) == \
            sorted((f"skeleton_{i}", k) for i in before - now for k in (0, 1))
        added = [x for x in m.markers if x.action != DELETE]
        assert sorted({x.ns for x in added}) == sorted(f"skeleton_{i}" for i in now)  # one namespace per track
        for r in rows:
            pts, bones = [x for x in added if x.ns == f"skeleton_{tid[r]}"]
            assert (pts.type, pts.id, bones.type, bones.id) == (SPHERE_LIST, 0, LINE_LIST, 1)
            np.testing.assert_array_equal(np.array([[p.x, p.y, p.z] for p in pts.points], np.float32), joints[r])
            assert len(bones.points) == 48
        before = now


def test_tracks_of_another_profile_exit_2_with_one_line(crowd, tmp_path, capsys):
    tf = load_tracks(crowd["tracks"])
    prov = dict(tf.provenance)
    prov["points"] = dict(prov["points"], profile={"source": "other.cfg",
                                                   "text": prov["points"]["profile"]["text"].replace(
                                                       "frameCfg", "% other\nframeCfg")})
    other = tmp_path / "other.npz"
    save_tracks(other, tf.frames, prov)
    out = tmp_path / "bag"
    capsys.readouterr()
    assert main(["export", str(crowd["points"]), str(other), "--format", "ros2", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another chirp profile" in err[0] and "other.cfg" in err[0], err
    assert not out.exists()
    # the same tracks with their own profile export, under the prefix of the radar tracked (the first of two
    # with that profile)
    import shutil

    second = tmp_path / "second.npz"
    shutil.copy(crowd["points"], second)
    assert main(["export", str(crowd["points"]), str(second), str(crowd["tracks"]), "--format", "ros2", "-o",
                 str(out), "--topic-prefix", "/a", "--topic-prefix", "/b", "--quiet"]) == 0
    assert set(_read_bag(out)) == {"/tf_static", "/a/ti_mmwave/radar_scan_pcl", "/b/ti_mmwave/radar_scan_pcl",
                                   "/a/fmcw/tracks"}


def _people_file(path, rows):
    """A per-person skeleton file in the layout of ``pose predict --tracks``: rows ``(frame, track id)``."""
    from fmcw.skeleton import JOINT_NAMES

    rows = np.asarray(rows, np.int64).reshape(-1, 2)
    joints = np.stack([np.full((25, 3), 0.1 * f, np.float32) + np.float32(i) for f, i in rows]) if len(rows) else \
        np.zeros((0, 25, 3), np.float32)
    np.savez(path, joints_m=joints, track_id=rows[:, 1].astype(np.int32), frame_index=rows[:, 0],
             timestamp_s=0.05 * rows[:, 0], joint_names=np.array(JOINT_NAMES))
    return joints


def test_a_skeleton_whose_track_ended_is_deleted_and_cleared(tmp_path):
    rows = [(0, 3), (0, 5), (1, 3), (1, 5), (2, 3), (2, 5), (3, 5), (4, 5), (4, 6)]
    joints = _people_file(tmp_path / "people.npz", rows)
    bag = tmp_path / "bag"
    assert main(["export", str(tmp_path / "people.npz"), "--format", "ros2", "-o", str(bag), "--quiet"]) == 0
    msgs = _read_bag(bag)["/skeleton"]
    assert [sorted({x.ns for x in m.markers if x.action == DELETE}) for _, m, _ in msgs] == \
        [[], [], [], ["skeleton_3"], []]
    assert [sorted({x.ns for x in m.markers if x.action != DELETE}) for _, m, _ in msgs][3:] == \
        [["skeleton_5"], ["skeleton_5", "skeleton_6"]]
    last = [x for x in msgs[4][1].markers if x.ns == "skeleton_6" and x.id == 0][0]
    np.testing.assert_array_equal(np.array([[p.x, p.y, p.z] for p in last.points], np.float32), joints[-1])
    pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    out = tmp_path / "people.rrd"
    assert main(["export", str(tmp_path / "people.npz"), "--format", "rerun", "-o", str(out), "--quiet"]) == 0
    got = _rrd_rows(out)
    (t, clear), = got["/world/people/3"]
    assert t == round(0.15 * 1e9) and clear["Clear:is_recursive"] == [True]  # frame 3: track 3 is gone
    assert [len(got[f"/world/people/{i}/joints"]) for i in (3, 5, 6)] == [3, 5, 1]


def test_a_skeleton_file_with_two_rows_of_one_track_in_a_frame_exits_2(tmp_path, capsys):
    _people_file(tmp_path / "people.npz", [(0, 3), (0, 3)])
    assert main(["export", str(tmp_path / "people.npz"), "--format", "ros2", "-o", str(tmp_path / "bag")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "two skeletons of one track id" in err[0], err


def test_the_live_rerun_sink_logs_tracks_with_their_colours(tmp_path):
    pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    from fmcw.export.people import track_color
    from fmcw.export.rrd import RerunSink

    out = tmp_path / "live.rrd"
    sink = RerunSink(str(out))
    joints = np.zeros((25, 3), np.float32)
    outputs = [[[3, 1.0, 2.0, 1.0]], [[3, 1.1, 2.0, 1.0], [8, -1.0, 3.0, 1.0]], []]
    for k, tracks in enumerate(outputs):
        sink.skeleton({"timestamp_s": 0.05 * k, "joints_m": joints, "tracks": tracks})
    sink.close()
    rows = _rrd_rows(out)
    got = rows["/world/tracks"]
    assert [r.get("Boxes3D:class_ids") or [] for _, r in got] == [[3], [3, 8], []]
    assert [t for t, _ in got] == [round(0.05 * k * 1e9) for k in range(3)]
    np.testing.assert_allclose(got[1][1]["Boxes3D:centers"], [[1.1, 2.0, 1.0], [-1.0, 3.0, 1.0]], atol=1e-6)
    info = {e["class_id"]: e["class_description"]["info"]["color"]
            for e in rows["/world"][-1][1]["AnnotationContext:context"][0]}
    assert info == {3: _rgba(track_color(3)), 8: _rgba(track_color(8))}


def test_a_capture_takes_the_mounting_its_tracks_were_made_with(crowd, tmp_path):
    cap, tracks = crowd["sim"] / "R-1" / "adc_data.bin", tmp_path / "t.npz"
    assert main(["track", str(cap), "--position-m", "0,0,1", "-o", str(tracks), "--quiet"]) == 0
    bag = tmp_path / "bag"
    assert main(["export", str(cap), str(tracks), "--format", "ros2", "-o", str(bag), "--quiet"]) == 0
    msgs = _read_bag(bag)
    (_, tf, _), = msgs["/tf_static"]
    (x,) = tf.transforms
    assert x.child_frame_id == "ti_mmwave"
    assert (x.transform.translation.x, x.transform.translation.y, x.transform.translation.z) == (0.0, 0.0, 1.0)
    _check_track_messages(msgs["/fmcw/tracks"], load_tracks(tracks).frames, start_ns=0)
    # without the tracks the capture has no mounting: the radar is the world frame
    assert main(["export", str(cap), "--format", "ros2", "-o", str(tmp_path / "alone"), "--quiet"]) == 0
    (_, tf, _), = _read_bag(tmp_path / "alone")["/tf_static"]
    assert tf.transforms[0].transform.translation.z == 0.0
