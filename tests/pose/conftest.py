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


@pytest.fixture
def toy():
    """``toy(n=24, seed=0)``: a small single-radar PoseDataset a network can fit."""
    return _toy_dataset
