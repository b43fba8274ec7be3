"""``fmcw export`` (issue 25): ROS 2 bags read back with rosbags field for field, Rerun recordings, bad input."""

from __future__ import annotations

import datetime
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmcw.boards import Mounting
from fmcw.cli import main
from fmcw.pointcloud import load_npz, save_npz

rosbags = pytest.importorskip("rosbags", reason="the ros2 extra (rosbags) is not installed")

START = "2026-01-02T03:04:05.25Z"
START_NS = (int(datetime.datetime(2026, 1, 2, 3, 4, 5, tzinfo=datetime.timezone.utc).timestamp()) * 10**9
            + 250_000_000)


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """Both radars of a simulated walk processed to point files (R-2 mounted: world axes), the truth, and a
    skeleton file in the layout of ``fmcw pose predict``."""
    root = tmp_path_factory.mktemp("export")
    sim = root / "sim"
    assert main(["simulate", "--scene", "walk", "--frames", "5", "-o", str(sim), "--quiet"]) == 0
    r1, r2 = root / "r1.npz", root / "r2.npz"
    assert main(["process", str(sim / "R-1" / "adc_data.bin"), "--no-peak-grouping", "-o", str(r1), "--quiet"]) == 0
    assert main(["process", str(sim / "R-2" / "adc_data.bin"), "--no-peak-grouping", "--position-m", "0.1,0,1",
                 "--roll-deg", "-90", "-o", str(r2), "--quiet"]) == 0
    with np.load(sim / "skeleton.npz") as z:
        joints = z["joints"].astype(np.float32)
    times = np.array([c.timestamp_s for c in load_npz(r1)])
    pred = root / "pred.npz"
    np.savez(pred, joints_m=joints + 0.01, frame_index=np.arange(len(times)), timestamp_s=times,
             joint_names=np.array(["j"] * 25))
    return {"root": root, "sim": sim, "r1": r1, "r2": r2, "pred": pred, "joints": joints + 0.01, "times": times}


def _read_bag(path):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    out = {}
    with Reader(path) as r:
        for conn, t, raw in r.messages():
            out.setdefault(conn.topic, []).append((t, ts.deserialize_cdr(raw, conn.msgtype), conn.msgtype))
    return out


def _rotate(q, v):
    x, y, z, w = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return r @ v


def test_ros2_bag_reads_back_field_for_field(sim, tmp_path):
    bag = tmp_path / "bag"
    assert main(["export", str(sim["r1"]), str(sim["r2"]), str(sim["pred"]), "--format", "ros2", "-o", str(bag),
                 "--topic-prefix", "/left", "--topic-prefix", "/right", "--start-utc", START, "--quiet"]) == 0
    assert (bag / "metadata.yaml").is_file() and (bag / "bag.mcap").is_file()
    msgs = _read_bag(bag)
    assert set(msgs) == {"/tf_static", "/left/ti_mmwave/radar_scan_pcl", "/right/ti_mmwave/radar_scan_pcl",
                         "/skeleton"}
    mount = Mounting(position_m=(0.1, 0.0, 1.0), roll_deg=-90.0)
    frame_ids = []
    for topic, src, world in (("/left", sim["r1"], False), ("/right", sim["r2"], True)):
        clouds = load_npz(src)
        got = msgs[topic + "/ti_mmwave/radar_scan_pcl"]
        assert len(got) == len(clouds) > 0
        for (t, m, kind), c in zip(got, clouds):
            assert kind == "sensor_msgs/msg/PointCloud2"
            assert [(f.name, f.offset, f.datatype, f.count) for f in m.fields] == \
                [("x", 0, 7, 1), ("y", 4, 7, 1), ("z", 8, 7, 1), ("intensity", 12, 7, 1), ("velocity", 16, 7, 1)]
            assert (m.height, m.width, m.point_step, m.row_step, m.is_bigendian) == (1, len(c), 20, 20 * len(c), False)
            ns = START_NS + round(c.timestamp_s * 1e9)
            assert t == ns and m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == ns
            a = np.frombuffer(m.data.tobytes(), "<f4").reshape(-1, 5)
            xyz = np.stack([c.points["x_m"], c.points["y_m"], c.points["z_m"]], axis=1).astype(np.float64)
            if world:  # published in the radar's own frame: the mounting undone
                xyz = mount.world_to_board(xyz)
            np.testing.assert_allclose(a[:, :3], xyz, atol=1e-5)
            np.testing.assert_array_equal(a[:, 3], c.points["snr_db"])
            np.testing.assert_array_equal(a[:, 4], c.points["velocity_mps"])
        frame_ids.append(got[0][1].header.frame_id)
    assert len(set(frame_ids)) == 2
    assert any(m.header.stamp.nanosec for _, m, _ in msgs["/left/ti_mmwave/radar_scan_pcl"])  # not whole seconds
    (_, tf, _), = msgs["/tf_static"]
    by_child = {x.child_frame_id: x for x in tf.transforms}
    assert set(by_child) == set(frame_ids) and all(x.header.frame_id == "world" for x in tf.transforms)
    right = by_child[frame_ids[1]].transform
    assert (right.translation.x, right.translation.y, right.translation.z) == pytest.approx((0.1, 0.0, 1.0))
    q = (right.rotation.x, right.rotation.y, right.rotation.z, right.rotation.w)
    for v in np.eye(3):  # the quaternion is the mounting's rotation
        np.testing.assert_allclose(_rotate(q, v), mount.rotation @ v, atol=1e-9)
    left = by_child[frame_ids[0]].transform.rotation
    assert (left.x, left.y, left.z, left.w) == (0.0, 0.0, 0.0, 1.0)
    sk = msgs["/skeleton"]
    assert len(sk) == len(sim["times"])
    from fmcw.skeleton import BONES

    for (t, m, kind), joints, ts in zip(sk, sim["joints"], sim["times"]):
        assert kind == "visualization_msgs/msg/MarkerArray" and t == START_NS + round(ts * 1e9)
        pts, bones = m.markers
        assert (pts.type, bones.type) == (7, 5)  # SPHERE_LIST, LINE_LIST
        np.testing.assert_allclose([[p.x, p.y, p.z] for p in pts.points], joints, atol=1e-6)
        assert len(bones.points) == 2 * len(BONES)
        a, b = BONES[5]
        np.testing.assert_allclose([bones.points[10].x, bones.points[11].x], [joints[a, 0], joints[b, 0]], atol=1e-6)


def test_ros2_one_radar_has_tis_topic_and_frame(sim, tmp_path):
    bag = tmp_path / "one"
    assert main(["export", str(sim["r1"]), "--format", "ros2", "-o", str(bag), "--quiet"]) == 0
    msgs = _read_bag(bag)
    assert set(msgs) == {"/tf_static", "/ti_mmwave/radar_scan_pcl"}
    assert msgs["/ti_mmwave/radar_scan_pcl"][0][1].header.frame_id == "ti_mmwave"


def test_rerun_recording_of_a_capture_and_skeletons(sim, tmp_path):
    rr = pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    out = tmp_path / "walk.rrd"
    cap = sim["sim"] / "R-1" / "adc_data.bin"
    assert main(["export", str(cap), str(sim["sim"] / "skeleton.npz"), "--format", "rerun", "-o", str(out),
                 "--quiet"]) == 0
    assert out.stat().st_size > 1000
    rows = {}
    for c in rr.chunk.RrdReader(out).stream().to_chunks():
        rows[str(c.entity_path)] = rows.get(str(c.entity_path), 0) + c.num_rows
    assert rows["/world/adc_data.bin/points"] == 5
    assert rows["/adc_data.bin/range_doppler"] == 5
    assert rows["/world/skeleton/joints"] == rows["/world/skeleton/bones"] == 5


def _rerun_cli():
    """The ``rerun`` command that rerun-sdk installs (beside this interpreter, or on PATH), or None."""
    here = Path(sys.executable).with_name("rerun")
    return str(here) if here.is_file() else shutil.which("rerun")


def _rerun(*args):
    return subprocess.run([_rerun_cli(), "rrd", *map(str, args)], capture_output=True, text=True, timeout=120)


def test_rerun_recording_loads_with_the_viewers_own_loader(sim, tmp_path):
    """``rerun rrd verify`` decodes every message as the viewer loads it; ``rerun rrd print`` lists its chunks."""
    pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    if _rerun_cli() is None:
        pytest.skip("rerun-sdk's rerun command is neither beside this interpreter nor on PATH")
    out = tmp_path / "walk.rrd"
    assert main(["export", str(sim["sim"] / "R-1" / "adc_data.bin"), str(sim["sim"] / "skeleton.npz"),
                 "--format", "rerun", "-o", str(out), "--quiet"]) == 0
    verified = _rerun("verify", out)
    assert verified.returncode == 0, verified.stderr
    printed = _rerun("print", out)
    assert printed.returncode == 0, printed.stderr
    rows, columns = {}, {}
    for n, entity, cols in re.findall(r"with (\d+) rows .*? - (/\S*) - data columns: \[(.*)\]", printed.stdout):
        rows[entity] = rows.get(entity, 0) + int(n)
        columns.setdefault(entity, set()).update(cols.split())
    assert rows["/world/adc_data.bin/points"] == rows["/adc_data.bin/range_doppler"] == 5
    assert rows["/world/skeleton/joints"] == rows["/world/skeleton/bones"] == 5
    assert {"Points3D:positions", "Points3D:colors"} <= columns["/world/adc_data.bin/points"]
    assert "Image:buffer" in columns["/adc_data.bin/range_doppler"]
    assert "LineStrips3D:strips" in columns["/world/skeleton/bones"]
    cut = tmp_path / "cut.rrd"  # the same loader refuses a recording cut short
    cut.write_bytes(out.read_bytes()[: out.stat().st_size // 2])
    assert _rerun("verify", cut).returncode != 0


@pytest.mark.parametrize("case", ["empty", "disjoint", "prefixes", "tracks", "not-npz"])
def test_bad_input_exits_2_with_one_line(sim, tmp_path, capsys, case):
    from fmcw.provenance import encode_provenance  # noqa: F401 - the point file's own writer below

    out = tmp_path / "bag"
    if case == "empty":
        empty = tmp_path / "empty.npz"
        save_npz(empty, [], provenance={"format": "fmcw-point-provenance", "version": 1})
        args = [str(empty)]
        want = "holds no frames"
    elif case == "disjoint":
        late = tmp_path / "late.npz"
        np.savez(late, joints_m=sim["joints"], frame_index=np.arange(5), timestamp_s=sim["times"] + 100.0)
        args = [str(sim["r1"]), str(late)]
        want = "do not overlap"
    elif case == "prefixes":
        args = [str(sim["r1"]), str(sim["r2"]), "--topic-prefix", "/only"]
        want = "--topic-prefix"
    elif case == "tracks":
        tracks = tmp_path / "tracks.npz"
        np.savez(tracks, track_id=np.zeros(3, np.int64), x_m=np.zeros(3, np.float32))
        args = [str(tracks)]
        want = "not a track file"
    else:
        cfg = tmp_path / "x.cfg"
        cfg.write_text("sensorStop\nflushCfg\n")
        args = [str(cfg)]
        want = "x.cfg"
    assert main(["export", *args, "--format", "ros2", "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and want in err[0], err
    assert not out.exists()


def _live_recording(folder, sim, raw):
    """A ``fmcw live --record`` folder written by live's own Recorder: both radars (points in world axes, or raw
    ADC frames) and skeletons."""
    from types import SimpleNamespace

    from fmcw.capture import open_capture_with_profile
    from live.record import Recorder

    mounts = {"R-1": Mounting(position_m=(0.0, 0.0, 1.0)), "R-2": Mounting(position_m=(0.1, 0.0, 1.0),
                                                                            roll_deg=-90.0)}
    caps = {r: open_capture_with_profile(sim["sim"] / r / "adc_data.bin") for r in ("R-1", "R-2")}
    source = SimpleNamespace(raw=raw, cfg=caps["R-1"][1].config if raw else None, world=not raw, mountings=mounts,
                             describe=lambda: {"kind": "test"})
    rec = Recorder(folder, source)
    clouds = {"R-1": load_npz(sim["r1"]), "R-2": load_npz(sim["r2"])}
    for k, t in enumerate(sim["times"]):
        for r in ("R-1", "R-2"):
            adc = caps[r][0][k] if raw else None
            cloud = None if raw else clouds[r][k]
            if not raw and r == "R-1":  # stored in world axes: R-1 sits 1 m up
                pts = cloud.points.copy()
                pts["z_m"] += 1.0
                cloud = type(cloud)(pts, cloud.frame, cloud.timestamp_s)
            rec.frame(SimpleNamespace(radar=r, frame=k, timestamp_s=float(t), adc=adc, cloud=cloud))
        rec.skeleton({"frame": k, "timestamp_s": float(t), "joints_m": sim["joints"][k]})
    rec.close()
    for cap, _ in caps.values():
        cap.close()
    return folder


def test_live_record_folder_to_ros2(sim, tmp_path):
    live = _live_recording(tmp_path / "live", sim, raw=False)
    bag = tmp_path / "bag"
    assert main(["export", str(live), "--format", "ros2", "-o", str(bag), "--quiet"]) == 0
    msgs = _read_bag(bag)
    assert set(msgs) == {"/tf_static", "/r1/ti_mmwave/radar_scan_pcl", "/r2/ti_mmwave/radar_scan_pcl", "/skeleton"}
    for r, src in (("/r1", sim["r1"]), ("/r2", sim["r2"])):
        got = msgs[r + "/ti_mmwave/radar_scan_pcl"]
        clouds = load_npz(src)
        assert len(got) == len(clouds) == 5
        a = np.frombuffer(got[2][1].data.tobytes(), "<f4").reshape(-1, 5)
        p = clouds[2].points
        want = np.stack([p["x_m"], p["y_m"], p["z_m"]], axis=1).astype(np.float64)
        if r == "/r2":
            want = Mounting(position_m=(0.1, 0.0, 1.0), roll_deg=-90.0).world_to_board(want)
        np.testing.assert_allclose(a[:, :3], want, atol=1e-5)
    (_, tf, _), = msgs["/tf_static"]
    r1 = next(x for x in tf.transforms if x.child_frame_id == "ti_mmwave_r1").transform.translation
    assert (r1.x, r1.y, r1.z) == (0.0, 0.0, 1.0)
    assert len(msgs["/skeleton"]) == 5


def test_raw_live_record_folder_to_rerun(sim, tmp_path):
    rr = pytest.importorskip("rerun", reason="the rerun extra (rerun-sdk) is not installed")
    live = _live_recording(tmp_path / "live", sim, raw=True)
    out = tmp_path / "live.rrd"
    assert main(["export", str(live), "--format", "rerun", "-o", str(out), "--quiet"]) == 0
    rows = {}
    for c in rr.chunk.RrdReader(out).stream().to_chunks():
        rows[str(c.entity_path)] = rows.get(str(c.entity_path), 0) + c.num_rows
    for r in ("R-1", "R-2"):
        assert rows[f"/world/{r}/points"] == rows[f"/{r}/range_doppler"] == 5
        assert rows[f"/world/{r}"] == 1  # the mounting
