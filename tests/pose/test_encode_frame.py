"""The single-frame encoders (``encode_frame``, what ``fmcw live`` and ``fmcw bench e2e`` call every frame) equal
the batched ones (``encode_clouds``) exactly: images, point-set features and ``last_stats``, on real MARS frames
and on the edge cases (no points, more points than pixels or ``max_points``, points outside the bounds)."""

import numpy as np
import pytest

from pose.data import Clouds
from pose.encode import ORDERS, ImageEncoder, MarsEncoder, PointEncoder
from pose.errors import ParameterError

THIRDS = ("power", "constant", "cross", "density")


@pytest.fixture(scope="module")
def mars(data_file):
    """Real MARS frames (subject 1, test split: 2362 frames of 1 to 64 points), the encoders' training data."""
    from pose.data.mars import read_mars_split

    return read_mars_split(data_file("mars") / "woutlier" / "subject1", "test", subject=1)


def _two_radar(clouds: Clouds, n: int):
    """Frames 0..n-1 as R-1's clouds and frames n..2n-1 as R-2's: two real clouds of differing sizes a frame."""
    o = clouds.offsets
    xy = Clouds(clouds.points[: o[n]], o[: n + 1])
    xz = Clouds(clouds.points[o[n]: o[2 * n]], o[n: 2 * n + 1] - o[n])
    return xy, xz


def _one(points):
    return Clouds(points, np.array([0, len(points)]))


def _frames_equal_batch(enc, xy, xz):
    """Encode every frame alone and all at once; the arrays and each frame's ``last_stats`` must be equal."""
    batch = enc.encode_clouds(xy, xz)
    for k in range(len(xy)):
        one_xz = None if xz is None else xz.frame(k)
        single = enc.encode_frame(xy.frame(k), one_xz)
        stats = enc.last_stats
        np.testing.assert_array_equal(single[0], batch[k])
        enc.encode_clouds(_one(xy.frame(k)), None if xz is None else _one(one_xz))
        assert stats == enc.last_stats
    return batch


def _clouds(points_per_frame):
    return Clouds.from_list(points_per_frame)


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("third", THIRDS)
def test_image_frames_equal_the_batch_on_real_mars_frames(mars, order, third):
    xy, xz = _two_radar(mars.clouds, 150)
    enc = ImageEncoder(order=order, third=third).fit(mars)
    batch = _frames_equal_batch(enc, xy, xz)
    assert np.count_nonzero(batch[:, :, 2]) > 0.9 * (xy.points.shape[0] + xz.points.shape[0])  # points landed
    # a single 3-D radar: its cloud gives both images
    single = np.concatenate([enc.encode_frame(xy.frame(k)) for k in range(20)])
    np.testing.assert_array_equal(single, enc.encode_clouds(_two_radar(mars.clouds, 20)[0]))


@pytest.mark.parametrize("max_points", [64, 8])
@pytest.mark.parametrize("two_radar", [True, False])
def test_point_frames_equal_the_batch_on_real_mars_frames(mars, max_points, two_radar):
    xy, xz = _two_radar(mars.clouds, 150)
    enc = PointEncoder(max_points=max_points).fit(mars)
    batch = _frames_equal_batch(enc, xy, xz if two_radar else None)
    n_valid = int(batch[..., 6].sum())
    counts = xy.counts + (xz.counts if two_radar else 0)
    assert n_valid == int(np.minimum(counts, max_points).sum())
    if max_points == 8:
        assert counts.max() > 8  # frames over max_points were there


BOUNDS = {"depth_m": (1.0, 3.0), "lateral_m": (-1.0, 1.0), "elevation_m": (-0.5, 1.5),
          "power_xy_db": (10.0, 40.0), "power_xz_db": (10.0, 40.0), "density_xy": (0.0, 4.0),
          "density_xz": (0.0, 4.0)}
PBOUNDS = {"x_m": (-1.0, 1.0), "y_m": (1.0, 3.0), "z_m": (-0.5, 1.5), "velocity_mps": (-1.0, 1.0),
           "power_db": (10.0, 40.0)}


def _points(rng, n, spread=1.0):
    """``n`` points around the bounds' box; ``spread`` > 1 puts many outside it."""
    return np.stack([rng.uniform(-spread, spread, n), rng.uniform(2 - spread, 2 + spread, n),
                     rng.uniform(0.5 - spread, 0.5 + spread, n), rng.choice([15.0, 25.0, 25.0, 50.0], n),
                     rng.normal(0, spread, n)], axis=-1).astype(np.float32)


EDGE_FRAMES = {  # (R-1 points, R-2 points) of one frame
    "no points": (0, 0),
    "no R-1 points": (0, 5),
    "no R-2 points": (7, 0),
    "more points than pixels": (40, 100),
    "one point": (1, 1),
}


@pytest.mark.parametrize("order", ORDERS)
@pytest.mark.parametrize("third", THIRDS)
@pytest.mark.parametrize("case", sorted(EDGE_FRAMES))
@pytest.mark.parametrize("spread", [1.0, 3.0])
def test_image_edge_cases_equal_the_batch(order, third, case, spread):
    rng = np.random.default_rng(len(case))
    n1, n2 = EDGE_FRAMES[case]
    xy, xz = _clouds([_points(rng, n1, spread)]), _clouds([_points(rng, n2, spread)])
    enc = ImageEncoder(size=4, order=order, third=third, bounds=dict(BOUNDS))  # 16 pixels
    batch = _frames_equal_batch(enc, xy, xz)
    stats = enc.last_stats
    assert stats["n_dropped"] == max(n1 - 16, 0) + max(n2 - 16, 0)
    if third != "cross":  # every kept point has a pixel, its third channel > 0
        assert np.count_nonzero(batch[0, :, 2]) == min(n1, 16) + min(n2, 16)
    if spread > 1 and n1 + n2 > 2:  # outside the bounds: counted and clipped to [0, 1]
        assert stats["n_clipped"]["depth_m"] > 0
        assert 0.0 <= batch.min() and batch.max() <= 1.0


@pytest.mark.parametrize("case", sorted(EDGE_FRAMES))
@pytest.mark.parametrize("spread", [1.0, 3.0])
def test_point_edge_cases_equal_the_batch(case, spread):
    rng = np.random.default_rng(len(case) + 1)
    n1, n2 = EDGE_FRAMES[case]
    xy, xz = _clouds([_points(rng, n1, spread)]), _clouds([_points(rng, n2, spread)])
    enc = PointEncoder(max_points=16, bounds=dict(PBOUNDS))
    batch = _frames_equal_batch(enc, xy, xz)
    assert enc.last_stats["n_dropped"] == max(n1 + n2 - 16, 0)
    assert batch[0, :, 6].sum() == min(n1 + n2, 16)
    if spread > 1 and n1 + n2 > 2:  # outside the bounds: counted and clipped to [0, 1]
        assert enc.last_stats["n_clipped"]["velocity_mps"] > 0
        v = batch[0][batch[0, :, 6] == 1.0][:, 3:5]
        assert 0.0 <= v.min() and v.max() <= 1.0


def test_new_bounds_are_used_at_the_next_frame():
    """The kernels' constants are kept between frames; bounds changed (in place or replaced) are read anew."""
    rng = np.random.default_rng(5)
    p1, p2 = _points(rng, 30), _points(rng, 20)
    for enc in (ImageEncoder(order="grid", bounds=dict(BOUNDS)), PointEncoder(bounds=dict(PBOUNDS))):
        first = enc.encode_frame(p1, p2)
        key = "depth_m" if isinstance(enc, ImageEncoder) else "power_db"
        enc.bounds[key] = (0.0, 10.0)
        moved = enc.encode_frame(p1, p2)
        assert not np.array_equal(first, moved)
        np.testing.assert_array_equal(moved, enc.encode_clouds(_one(p1), _one(p2)))
        enc.bounds = {**enc.bounds, key: (-5.0, 50.0)}
        np.testing.assert_array_equal(enc.encode_frame(p1, p2), enc.encode_clouds(_one(p1), _one(p2)))


def test_mars_maps_frame_equals_the_batch():
    rng = np.random.default_rng(6)
    p1, p2 = _points(rng, 50, 3.0), _points(rng, 30, 3.0)
    enc = MarsEncoder(bounds=dict(PBOUNDS))
    np.testing.assert_array_equal(enc.encode_frame(p1, p2), enc.encode_clouds(_one(p1), _one(p2)))


@pytest.mark.parametrize("enc", [ImageEncoder(bounds=dict(BOUNDS)), PointEncoder(bounds=dict(PBOUNDS))],
                         ids=["image", "points"])
def test_a_frame_of_the_wrong_shape_is_refused(enc):
    with pytest.raises(ParameterError, match=r"\(n_points, 5\)"):
        enc.encode_frame(np.zeros((3, 4), np.float32))
    with pytest.raises(ParameterError, match=r"\(n_points, 5\)"):
        enc.encode_frame(np.zeros((3, 5), np.float32), np.zeros(5, np.float32))
    # float64 or strided input is taken as the float32 points it holds
    pts = _points(np.random.default_rng(7), 12)
    wide = np.zeros((12, 10), np.float64)
    wide[:, ::2] = pts
    np.testing.assert_array_equal(enc.encode_frame(wide[:, ::2]), enc.encode_frame(pts))
    # an empty list is a frame without points
    np.testing.assert_array_equal(enc.encode_frame([], []), enc.encode_frame(np.zeros((0, 5)), np.zeros((0, 5))))


def test_encoder_without_bounds_is_refused():
    for enc in (ImageEncoder(), PointEncoder()):
        with pytest.raises(ParameterError, match="no bounds"):
            enc.encode_frame(np.zeros((0, 5), np.float32))
