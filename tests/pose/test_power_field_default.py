"""One default power field (issue 12 §4): ``fmcw.pointcloud.DEFAULT_POWER_FIELD``, the paper's RCS value."""

import inspect

import numpy as np

from fmcw.pointcloud import DEFAULT_POWER_FIELD, POWER_FIELDS, PointCloud
from pose.data.dataset import Clouds
from pose.data.recorded import load_points, load_recording, save_recording


def _cloud():
    # every power field a different value, so that the column says which one was taken
    return PointCloud.from_fields(frame=0, timestamp_s=0.0, x_m=[0.1, -0.2], y_m=[2.0, 3.0], z_m=[1.0, 1.2],
                                  range_m=[2.0, 3.2], velocity_mps=[0.0, 0.5], snr_db=[11.0, 12.0],
                                  power_db=[21.0, 22.0], rcs_db=[31.0, 32.0], rcs_dbsm=[-41.0, -42.0])


def test_the_default_is_the_papers_rcs_value():
    assert DEFAULT_POWER_FIELD == "rcs_db" and DEFAULT_POWER_FIELD in POWER_FIELDS


def test_every_loader_defaults_to_it():
    from live.pipeline import LiveSession, cloud_xyzp

    from fmcw.provenance import pose_power_field

    for fn in (load_points, load_recording, Clouds.from_pointclouds, cloud_xyzp):
        assert inspect.signature(fn).parameters["power_field"].default == DEFAULT_POWER_FIELD, fn
    # the live session takes the model's own field (its provenance), the default when the model does not say
    assert inspect.signature(LiveSession.__init__).parameters["power_field"].default is None
    assert pose_power_field(None) == pose_power_field({"power_field": None}) == DEFAULT_POWER_FIELD
    assert pose_power_field({"power_field": "snr_db"}) == "snr_db"


def test_loaders_read_the_default_field(tmp_path):
    cloud = _cloud()
    np.testing.assert_array_equal(Clouds.from_pointclouds([cloud]).points[:, 3], [31.0, 32.0])
    path = tmp_path / "rec.npz"
    save_recording(path, [cloud], np.zeros((1, 25, 3)), [0.0])
    clouds = load_points(path)[0]
    np.testing.assert_array_equal(clouds.points[:, 3], [31.0, 32.0])
    ds = load_recording(path, tolerance_s=0.01)
    assert ds.meta["power_field"] == "rcs_db"
    np.testing.assert_array_equal(load_points(path, power_field="snr_db")[0].points[:, 3], [11.0, 12.0])
