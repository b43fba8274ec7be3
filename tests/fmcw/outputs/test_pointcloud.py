"""PointCloud type, the NPZ layout and its bad input."""

import numpy as np
import pytest

from fmcw.errors import CaptureError, ParameterError
from fmcw.pointcloud import POINT_FIELDS, PointCloud, cartesian_from_spherical, load_npz, save_npz


def test_spherical_to_cartesian_convention():
    # azimuth positive towards +x, elevation positive up
    x, y, z = cartesian_from_spherical(2.0, np.deg2rad(30), np.deg2rad(10))
    r_h = 2.0 * np.cos(np.deg2rad(10))
    np.testing.assert_allclose([x, y, z], [r_h * 0.5, r_h * np.sqrt(3) / 2, 2.0 * np.sin(np.deg2rad(10))])


def test_from_fields_fills_xyz_and_frame_columns():
    pc = PointCloud.from_fields(frame=7, timestamp_s=1.5, range_m=[1.0], azimuth_rad=[0.0])
    assert pc.y_m[0] == pytest.approx(1.0)
    assert pc.frame == 7 and pc.points["frame"][0] == 7 and pc.points["timestamp_s"][0] == 1.5


def test_npz_round_trip_with_empty_frames(tmp_path):
    rng = np.random.default_rng(1)
    clouds = []
    for k, n in enumerate([3, 0, 5]):
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=0.05 * k,
                                             range_m=rng.uniform(1, 5, n), snr_db=rng.uniform(10, 30, n)))
    path = tmp_path / "p.npz"
    save_npz(path, clouds)
    with np.load(path) as z:
        assert set(POINT_FIELDS) <= set(z.files)
        assert z["frame_offsets"].tolist() == [0, 3, 3, 8]
    back = load_npz(path)
    assert [len(c) for c in back] == [3, 0, 5]
    for a, b in zip(clouds, back):
        assert a.frame == b.frame and a.timestamp_s == b.timestamp_s
        np.testing.assert_array_equal(a.points, b.points)


def test_bad_inputs(tmp_path):
    with pytest.raises(ParameterError, match="unknown point fields"):
        PointCloud.from_fields(speed=[1.0])
    with pytest.raises(ParameterError, match="differ in length"):
        PointCloud.from_fields(range_m=[1.0, 2.0], snr_db=[1.0])
    with pytest.raises(ParameterError):
        PointCloud(np.zeros(3))
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"garbage")
    with pytest.raises(CaptureError):
        load_npz(bad)
    np.savez(tmp_path / "off.npz", frame_offsets=np.array([0, 5]), x_m=np.zeros(3), range_m=np.zeros(3))
    with pytest.raises(CaptureError, match="inconsistent"):
        load_npz(tmp_path / "off.npz")


def test_json_dict_has_every_field():
    pc = PointCloud.from_fields(range_m=[1.0, 2.0])
    d = pc.to_json_dict()
    assert len(d["points"]) == 2 and set(d["points"][0]) == set(POINT_FIELDS)
