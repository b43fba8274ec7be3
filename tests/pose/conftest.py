"""Fixtures of the pose tests."""

import numpy as np
import pytest

from pose.data import Clouds, PoseDataset


def _toy_dataset(n=24, seed=0):
    """Frames whose skeleton is a translated template; the cloud is centred on the skeleton."""
    rng = np.random.default_rng(seed)
    template = rng.normal(scale=0.3, size=(25, 3)).astype(np.float32)
    frames, joints = [], []
    for _ in range(n):
        c = np.array([rng.uniform(-1, 1), rng.uniform(1.5, 3), rng.uniform(-0.5, 0.5)], np.float32)
        pts = np.zeros((12, 5), np.float32)
        pts[:, :3] = c + rng.normal(scale=0.05, size=(12, 3))
        pts[:, 3] = rng.uniform(5, 20, size=12)
        frames.append(pts)
        joints.append(template + c)
    return PoseDataset(Clouds.from_list(frames), np.array(joints))


def _moving_recording(path, n=60, seed=0, *, points=(5, 30), pause_after=None, velocity=True, provenance=None):
    """Write a one-radar recording of a person (a random template) moving along a smooth path, 20 fps.

    ``points``: points per frame, a fixed count or a ``(low, high)`` range drawn per frame;
    ``pause_after``: frame index after which the stream pauses 1 s (two runs for a temporal model).
    Returns the clouds written.
    """
    from fmcw.pointcloud import PointCloud
    from pose.data.recorded import save_recording

    rng = np.random.default_rng(seed)
    template = rng.normal(scale=0.3, size=(25, 3))
    clouds, joints = [], []
    for k in range(n):
        c = np.array([np.sin(k / 7), 2.0 + 0.3 * np.cos(k / 5), 0.1 * np.sin(k / 3)])
        m = points if isinstance(points, int) else int(rng.integers(*points))
        xyz = c + rng.normal(scale=0.1, size=(m, 3))
        t = k * 0.05 + (1.0 if pause_after is not None and k > pause_after else 0.0)
        extra = {"velocity_mps": rng.normal(size=m)} if velocity else {}
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=t, x_m=xyz[:, 0], y_m=xyz[:, 1], z_m=xyz[:, 2],
                                             rcs_db=rng.uniform(0, 30, m), **extra))
        joints.append(template + c)
    save_recording(path, clouds, np.array(joints), np.array([c.timestamp_s for c in clouds]), subject=1,
                   provenance=provenance)
    return clouds


@pytest.fixture(scope="session")
def moving_recording():
    """``moving_recording(path, n=60, seed=0, points=(5, 30), pause_after=None, velocity=True, provenance=None)``:
    write a small recording of a moving person a network can fit; returns its clouds."""
    return _moving_recording


@pytest.fixture
def toy():
    """``toy(n=24, seed=0)``: a small single-radar PoseDataset a network can fit."""
    return _toy_dataset
