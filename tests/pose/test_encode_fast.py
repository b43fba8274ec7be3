"""The one-pass encoder (:meth:`pose.encode.ImageEncoder.encode_clouds`, every order, third channel power, constant
or cross) equals the public numpy steps it replaces, :func:`pose.encode.normalise` and
:func:`pose.encode.plane_images`, exactly."""

import numpy as np
import pytest

from pose.data import Clouds
from pose.encode import ImageEncoder, normalise, plane_images

BOUNDS = {"depth_m": (0.5, 5.0), "lateral_m": (-2.0, 2.0), "elevation_m": (-0.5, 2.5),
          "power_xy_db": (10.0, 60.0), "power_xz_db": (5.0, 50.0)}


def _clouds(rng, counts):
    n = int(sum(counts))
    pts = np.stack([rng.uniform(-2.5, 2.5, n), rng.uniform(0.0, 6.0, n), rng.uniform(-1.0, 3.0, n),
                    rng.choice([20.0, 30.0, 30.0, 70.0], n) + rng.integers(0, 3, n), rng.normal(0, 1, n)],
                   axis=-1).astype(np.float32)  # repeated powers: ties that a stable sort must keep in order
    pts[::7, 1] = 3.0  # repeated depths too
    return Clouds(pts, np.concatenate([[0], np.cumsum(counts)]))


def _expected(enc, xy, xz):
    out = []
    for cloud, col, key, third_col, third_key in (
            (xy, 0, "lateral_m", {"power": 3, "cross": 2}.get(enc.third), {"power": "power_xy_db",
                                                                             "cross": "elevation_m"}.get(enc.third)),
            (xz, 2, "elevation_m", {"power": 3, "cross": 0}.get(enc.third), {"power": "power_xz_db",
                                                                               "cross": "lateral_m"}.get(enc.third))):
        d, _ = normalise(cloud.points[:, 1], *BOUNDS["depth_m"])
        o, _ = normalise(cloud.points[:, col], *BOUNDS[key])
        p = (np.ones(len(d), np.float32) if third_col is None else
             normalise(cloud.points[:, third_col], *BOUNDS[third_key])[0])
        out.append(plane_images(d, o, p, cloud.offsets, size=enc.size, order=enc.order))
    return np.stack(out, axis=1)


@pytest.mark.parametrize("order", ["depth", "power", "grid"])
@pytest.mark.parametrize("third", ["power", "constant", "cross"])
def test_one_pass_equals_the_numpy_steps(order, third):
    rng = np.random.default_rng(3)
    xy, xz = _clouds(rng, [0, 1, 40, 300, 256, 5]), _clouds(rng, [3, 0, 257, 12, 2, 600])
    enc = ImageEncoder(order=order, bounds=dict(BOUNDS), third=third)
    got = enc.encode_clouds(xy, xz)
    np.testing.assert_array_equal(got, _expected(enc, xy, xz))
    stats = enc.last_stats
    assert stats["n_dropped"] == (300 - 256) + (257 - 256) + (600 - 256)
    assert stats["n_points"] == len(xy.points) + len(xz.points)
    n_depth = sum(normalise(c.points[:, 1], *BOUNDS["depth_m"])[1] for c in (xy, xz))
    assert stats["n_clipped"]["depth_m"] == n_depth > 0
    assert stats["n_clipped"]["lateral_m"] == normalise(xy.points[:, 0], *BOUNDS["lateral_m"])[1]
    if third == "power":
        assert stats["n_clipped"]["power_xz_db"] == normalise(xz.points[:, 3], *BOUNDS["power_xz_db"])[1] > 0
    else:
        assert not any(k.startswith("power") for k in stats["n_clipped"])


def test_two_16x16_images_take_well_under_a_millisecond():
    """Hang guard only (the speed is ``fmcw bench e2e``'s ``encode`` stage): 1000 frames of 60 points."""
    import time

    rng = np.random.default_rng(4)
    enc = ImageEncoder(bounds=dict(BOUNDS))
    xy, xz = _clouds(rng, [60]), _clouds(rng, [60])
    enc.encode_clouds(xy, xz)
    t0 = time.process_time()
    for _ in range(1000):
        enc.encode_clouds(xy, xz)
    assert time.process_time() - t0 < 30
