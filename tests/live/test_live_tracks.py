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
    assert len(out) >= 25  # a frame may be dropped on a busy machine (the queues drop the oldest)
    last = out[-1]["tracks"]
    assert len(last) == 2 and len({t[0] for t in last}) == 2
    t = 0.05 * out[-1]["frame"]
    truth = [(-1.0, 2.0 + 0.8 * t), (1.2 - 0.6 * t, 3.6)]
    for _tid, x, y, _z in last:
        assert min(np.hypot(x - a, y - b) for a, b in truth) < 0.15
    assert _message(s, out[-1], False)["tracks"][0][0] == last[0][0]


def test_replay_of_a_people_tracking_recording_gives_the_chips_tracks(tiny_model_path, tmp_path):
    from fmcw.tracking import TRACK_DTYPE
    from hw.tracker_tlv import tracker_tlvs
    from hw.uart import build_packet
    from pose.checkpoint import load_checkpoint

    for name in ("r1.dat", "r2.dat"):
        blob = b""
        for k in range(12):
            cloud = PointCloud.from_fields(range_m=np.full(8, 3.0), azimuth_rad=np.linspace(-0.1, 0.1, 8),
                                           velocity_mps=np.full(8, 0.5), snr_db=np.full(8, 20.0))
            targets = np.zeros(1, TRACK_DTYPE)
            targets["id"], targets["x_m"], targets["y_m"], targets["z_m"] = 4, 0.1, 3.0, 1.2
            blob += build_packet(k + 1, None, platform=0xA6843,
                                 extra_tlvs=tracker_tlvs("3d-people-tracking", cloud, targets, np.full(8, 4)))
        (tmp_path / name).write_bytes(blob)
    src = ReplaySource(tmp_path / "r1.dat", r2_path=tmp_path / "r2.dat", speed=20.0)
    assert sorted(src.chip_tracks) == ["R-1", "R-2"]
    model = load_checkpoint(tiny_model_path)
    out = []
    s = LiveSession(src, model, build_backend("eager", model.net, model.encoder.input_shape), on_output=out.append,
                    queue_frames=64)
    s.start()
    s.run(30.0)
    s.stop()
    assert len(out) >= 6 and all(len(o["r1"]) == 8 for o in out)  # frames may drop on a busy machine
    for o in out:
        (track,) = o["tracks"]
        assert track[0] == 4 and np.allclose(track[1:], [0.1, 3.0, 1.2], atol=1e-6)
