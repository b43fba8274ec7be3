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


def _two_radar_model(folder, *, n=40, seed=3, r2_lateral=True, r2_delay_s=0.004, r2_seed=3):
    """A moving person seen by both radars, and mm-Pose trained one epoch on it (``fmcw pose train``).

    R-2's clouds are R-1's points with their heights jittered by 5 cm (drawn from ``r2_seed``), ``r2_delay_s`` later; with
    ``r2_lateral`` False their x is 0, as the paper's R-2 (which does not measure it) gives. Writes
    ``r1.npz`` (R-1 alone, with the skeleton), ``both.npz`` (both radars) and ``m2.pt`` into ``folder``.
    Returns ``{"r1", "r2", "joints", "stamps", "both", "model"}``.
    """
    from fmcw.cli import main
    from fmcw.pointcloud import PointCloud
    from pose.data.recorded import save_recording

    rng = np.random.default_rng(r2_seed)
    r1 = _moving_recording(folder / "r1.npz", n=n, seed=seed)
    r2 = [PointCloud.from_fields(frame=c.frame, timestamp_s=c.timestamp_s + r2_delay_s,
                                 x_m=c.points["x_m"] if r2_lateral else np.zeros(len(c)), y_m=c.points["y_m"],
                                 z_m=c.points["z_m"] + rng.normal(scale=0.05, size=len(c)),
                                 rcs_db=c.points["rcs_db"], velocity_mps=c.points["velocity_mps"]) for c in r1]
    with np.load(folder / "r1.npz", allow_pickle=False) as z:
        joints, stamps = z["skeleton_joints_m"], z["skeleton_timestamp_s"]
    both = folder / "both.npz"
    save_recording(both, r1, joints, stamps, clouds_r2=r2, subject=1)
    model = folder / "m2.pt"
    assert main(["pose", "train", "--data", str(both), "--model", "mmpose", "--epochs", "1", "--seed", "1",
                 "--quiet", "-o", str(model)]) == 0
    return {"r1": r1, "r2": r2, "joints": joints, "stamps": stamps, "both": both, "model": model}


@pytest.fixture(scope="session")
def two_radar_model():
    """``two_radar_model(folder, n=40, seed=3, r2_lateral=True, r2_delay_s=0.004, r2_seed=3)``: a two-radar recording
    and mm-Pose trained on it; see :func:`_two_radar_model`."""
    return _two_radar_model
