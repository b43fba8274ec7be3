"""TI's people-tracking TLVs (SDK 3.x People Counting 6/7/8; 3D People Tracking 1010/1011/1012/1020/1021).

The recordings are written by :func:`hw.tracker_tlv.tracker_tlvs` and
:func:`hw.uart.build_packet` from TI's documented layouts, then read back by
``fmcw board parse`` into the TRACKS layout of ``fmcw track``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.pointcloud import PointCloud, load_npz
from fmcw.tracking import TRACK_DTYPE, load_tracks
from hw.tracker_tlv import COMPRESSED_POINT, POINT_UNIT, TARGET, claimed_tlvs, tracker_frame, tracker_tlvs
from hw.uart import UartParser, build_packet


def _frame_data(k, rng):
    n = 6 + k % 3
    r = rng.uniform(1.0, 4.0, n)
    az = rng.uniform(-0.5, 0.5, n)
    el = rng.uniform(-0.2, 0.3, n)
    cloud = PointCloud.from_fields(frame=k, range_m=r, azimuth_rad=az, elevation_rad=el,
                                   velocity_mps=rng.uniform(-1, 1, n), snr_db=rng.uniform(5, 40, n))
    targets = np.zeros(2, TRACK_DTYPE)
    targets["id"] = [3, 7]
    targets["x_m"], targets["y_m"], targets["z_m"] = [0.5, -1.0], [2.0, 3.5], [1.1, 0.9]
    targets["vx_mps"], targets["vy_mps"] = [0.1, -0.4], [0.8, 0.0]
    targets["ax_mps2"] = [0.05, 0.0]
    index = np.where(np.arange(n) % 2, 3, 7).astype(np.uint8)
    index[0] = 255
    return cloud, targets, index


def _recording(path, demo, n_frames=5, seed=0):
    """A recording: frame k's index TLV holds the ids of frame k-1's points (TI's lag)."""
    rng = np.random.default_rng(seed)
    data = [_frame_data(k, rng) for k in range(n_frames)]
    blob = b"\x00garbage"
    for k, (cloud, targets, _index) in enumerate(data):
        prev_index = data[k - 1][2] if k else None
        extra = tracker_tlvs(demo, cloud, targets, prev_index,
                             heights=[(3, 1.8, 0.1), (7, 1.6, 0.0)] if demo == "3d-people-tracking" else None,
                             presence=1 if demo == "3d-people-tracking" else None)
        blob += build_packet(k + 1, None, platform=0xA6843, extra_tlvs=extra)
    path.write_bytes(blob)
    return data


def test_layout_sizes_are_tis():
    assert POINT_UNIT.itemsize == 20 and COMPRESSED_POINT.itemsize == 8 and TARGET.itemsize == 112


def test_people_counting_tlvs_are_told_from_the_out_of_box_demos():
    # the out-of-box demo's stats TLV (6) is 24 bytes and comes with TLV 1; a People Counting cloud is 20 + 8 n
    assert claimed_tlvs([(1, 0, 16), (6, 0, 24), (7, 0, 4)]) == frozenset()
    assert claimed_tlvs([(6, 0, 24)]) == frozenset()
    assert claimed_tlvs([(6, 0, 20 + 8 * 3), (7, 0, 112), (8, 0, 3)]) == {6, 7, 8}
    assert claimed_tlvs([(1020, 0, 28), (1010, 0, 112), (1021, 0, 4)]) == {1020, 1010, 1021}


@pytest.mark.parametrize("demo", ["people-counting", "3d-people-tracking"])
def test_packets_decode_to_points_and_targets(demo):
    rng = np.random.default_rng(1)
    cloud, targets, index = _frame_data(0, rng)
    packet = build_packet(9, None, platform=0xA6843, extra_tlvs=tracker_tlvs(demo, cloud, targets, index))
    (frame,) = UartParser().feed(packet)
    out = tracker_frame(frame.unknown_tlvs, frame=9)
    assert out.demo == demo
    # quantised to pointUnit steps: range 0.25 mm, angles 0.01 rad, doppler 0.28 mm/s
    np.testing.assert_allclose(out.cloud.range_m, cloud.range_m, atol=0.00025)
    np.testing.assert_allclose(out.cloud.azimuth_rad, cloud.azimuth_rad, atol=0.005 + 1e-6)
    np.testing.assert_allclose(out.cloud.velocity_mps, cloud.velocity_mps, atol=0.00015)
    r, az, el = out.cloud.range_m, out.cloud.azimuth_rad, out.cloud.elevation_rad
    np.testing.assert_allclose(out.cloud.y_m, r * np.cos(el) * np.cos(az), rtol=1e-5)
    assert out.targets["id"].tolist() == [3, 7]
    np.testing.assert_allclose(out.targets["y_m"], [2.0, 3.5])
    np.testing.assert_allclose(out.targets["ax_mps2"], [0.05, 0.0], atol=1e-7)
    assert out.index.tolist() == index.tolist()


@pytest.mark.parametrize("demo", ["people-counting", "3d-people-tracking"])
def test_board_parse_writes_the_chips_tracks(tmp_path, capsys, demo):
    rec = tmp_path / "pc.dat"
    data = _recording(rec, demo)
    pts, trk = tmp_path / "pts.npz", tmp_path / "tracks.npz"
    assert main(["board", "parse", str(rec), "-o", str(pts), "--tracks", str(trk), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["tracker"]["demo"] == demo and summary["tracker"]["target_ids"] == [3, 7]
    assert summary["n_points"] == sum(len(d[0]) for d in data)
    clouds = load_npz(pts)
    tf = load_tracks(trk)
    assert tf.provenance["tracker"] == {"on_chip": demo}
    assert len(tf.frames) == len(clouds) == 5
    for k, f in enumerate(tf.frames):
        assert f.point_track.size == len(clouds[k])
        if k < 4:  # the index of frame k arrived with frame k + 1
            assert f.point_track.tolist() == data[k][2].tolist()
            assert f.tracks["n_points"].tolist() == [int(np.sum(data[k][2] == 3)), int(np.sum(data[k][2] == 7))]
    # the last frame's index never came: its points are not associated, and that is counted
    assert set(tf.frames[-1].point_track.tolist()) == {255}
    assert summary["tracker"]["frames_without_point_index"] == 1
    if demo == "3d-people-tracking":
        assert summary["tracker"]["target_heights"] == 10 and summary["tracker"]["frames_with_presence"] == 5
    # and the tracks file feeds what reads fmcw track's: the json-ready frames have the keys of `fmcw track`
    assert list(tf.frames[0].to_json_dict()["tracks"][0]) == ["id", "x_m", "y_m", "z_m", "vx_mps", "vy_mps",
                                                               "vz_mps", "n_points", "state"]


def test_tracks_asked_of_an_out_of_box_recording_exit_2(tmp_path, capsys):
    rec = tmp_path / "oob.dat"
    cloud = PointCloud.from_fields(x_m=[0.5], y_m=[2.0], z_m=[0.1], velocity_mps=[-0.3], snr_db=[18.0],
                                   power_db=[60.0])
    rec.write_bytes(build_packet(1, cloud) + build_packet(2, cloud))
    assert main(["board", "parse", str(rec), "-o", str(tmp_path / "p.npz"), "--tracks", str(tmp_path / "t.npz")]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("fmcw: error:")]
    assert len(err) == 1 and "no tracker TLVs" in err[0]


def test_damaged_tracker_tlvs_are_refused():
    from fmcw.errors import CaptureError

    with pytest.raises(CaptureError, match="target-list"):
        tracker_frame({1010: b"\x00" * 100})
    with pytest.raises(CaptureError, match="pointUnit"):
        tracker_frame({1020: b"\x00" * 10})
    with pytest.raises(CaptureError, match="presence"):
        tracker_frame({1010: b"", 1021: b"\x00"})
