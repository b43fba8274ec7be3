"""``fmcw live --tracks``: every person of R-1's clouds tracked, with an id, on the page's messages."""

from __future__ import annotations

import numpy as np

from fmcw.pointcloud import PointCloud, save_npz
from fmcw.tracking import GroupTracker, TrackerParams
from live.inference import build_backend
from live.pipeline import LiveSession
from live.sources import ReplaySource


def _walkers(t0, n_frames=30, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_frames):
        t = 0.05 * k
        xy = np.concatenate([np.array(c) + np.array(v) * t + rng.normal(0, 0.1, (15, 2))
                             for c, v in (((-1.0, 2.0), (0.0, 0.8)), ((1.2, 3.6), (-0.6, 0.0)))])
        v = np.concatenate([xy[:15] @ np.array([0.0, 0.8]) / np.linalg.norm(xy[:15], axis=1),
                            xy[15:] @ np.array([-0.6, 0.0]) / np.linalg.norm(xy[15:], axis=1)])
        out.append(PointCloud.from_fields(k, t0 + t, x_m=xy[:, 0], y_m=xy[:, 1], z_m=np.full(30, 1.0),
                                          velocity_mps=v, rcs_db=rng.uniform(10, 40, 30), snr_db=np.full(30, 20.0)))
    return out


def test_replay_with_a_tracker_gives_each_person_an_id(tiny_model_path, tmp_path):
    from live.cli import _message
    from pose.checkpoint import load_checkpoint

    save_npz(tmp_path / "r1.npz", _walkers(0.0))
    save_npz(tmp_path / "r2.npz", _walkers(0.004, seed=1))
    model = load_checkpoint(tiny_model_path)
    src = ReplaySource(tmp_path / "r1.npz", r2_path=tmp_path / "r2.npz", speed=20.0)
    tracker = GroupTracker(TrackerParams(), sensor_position_m=(0.0, 0.0, 0.0))
    out = []
    s = LiveSession(src, model, build_backend("eager", model.net, model.encoder.input_shape), on_output=out.append,
                    queue_frames=64, tracker=tracker)
    s.start()
    s.run(30.0)
    s.stop()
    assert len(out) == 30
    last = out[-1]["tracks"]
    assert len(last) == 2 and len({t[0] for t in last}) == 2
    truth = [(-1.0, 2.0 + 0.8 * 1.45), (1.2 - 0.6 * 1.45, 3.6)]
    for _tid, x, y, _z in last:
        assert min(np.hypot(x - a, y - b) for a, b in truth) < 0.15
    assert _message(s, out[-1], False)["tracks"][0][0] == last[0][0]
