"""``fmcw live --tracks``: one skeleton per track, the same as ``fmcw pose predict --tracks`` on the same points."""

from __future__ import annotations

import time

import numpy as np
import pytest

from fmcw.cli import main
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.tracking import STATE_ACTIVE, GroupTracker, TrackerParams, save_tracks
from fmcw.tracking.files import tracks_provenance
from live.inference import build_backend
from live.pipeline import LiveSession
from live.record import Recorder
from live.sources import SimSource


class _Kept:
    """A stand-in that passes every call through to ``inner`` and keeps what it returned."""

    def __init__(self, inner, method):
        self.inner, self.method, self.kept = inner, method, []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def _keep(self, *a, **kw):
        out = getattr(self.inner, self.method)(*a, **kw)
        self.kept.append((a, out))
        return out


class _KeptTracker(_Kept):
    def step(self, cloud):
        return self._keep(cloud)


class _KeptChain(_Kept):
    def __call__(self, *a, **kw):
        return self._keep(*a, **kw)


def _warm(tracker):
    """Compile (or load) the tracker's kernel before the stream, so that the first frames do not wait on it."""
    tracker.step(PointCloud.from_fields(x_m=np.zeros(3), y_m=np.ones(3), z_m=np.ones(3), velocity_mps=np.ones(3),
                                        snr_db=np.full(3, 20.0)))
    tracker.reset()


@pytest.mark.timeout(600)
def test_a_simulated_crowd_of_two_gives_two_skeletons_that_pose_predict_tracks_agrees_with(tiny_model_path, tmp_path,
                                                                                             capsys):
    from fmcw.config import RadarConfig
    from live.cli import _message
    from pose.checkpoint import load_checkpoint

    cfg = RadarConfig.default()
    n_frames = 30
    src = SimSource(cfg, scene="crowd", n_people=2, n_frames=n_frames, seed=0, n_scatterers=100,
                    duration_frames=n_frames)
    model = load_checkpoint(tiny_model_path)
    tracker = _KeptTracker(GroupTracker(TrackerParams(frame_period_s=cfg.frame_period_s),
                                        sensor_position_m=src.mountings["R-1"].position_m), "step")
    _warm(tracker.inner)
    out = []
    s = LiveSession(src, model, build_backend("eager", model.net, model.encoder.input_shape), on_output=out.append,
                    queue_frames=64, tracker=tracker, recorder=Recorder(tmp_path / "rec", src))
    s.loops["R-2"].chain = s.chains["R-2"] = _KeptChain(s.chains["R-2"], "__call__")  # what the frame loop runs
    s.start()
    s.run(120.0)
    s.stop()
    assert not s.errors
    assert len(out) >= n_frames - 5  # a frame may be dropped on a busy machine (the queues drop the oldest)
    assert s.metrics()["stages"]["people"]["count"] == len(out)  # the per-track work has its own stage time
    # after the tracker's allocation (a few frames), every frame has both people, each with its own skeleton
    late = [o for o in out if o["frame"] >= 8]
    assert len(late) >= n_frames - 8 - 5
    for o in late:
        ids = [p[0] for p in o["people"]]
        assert len(ids) == 2 and len(set(ids)) == 2
        assert sorted(ids) == sorted(t[0] for t in o["tracks"])
        assert all(np.asarray(p[1]).shape == (25, 3) and np.all(np.isfinite(p[1])) for p in o["people"])
    msg = _message(s, late[-1], False)
    assert "joints" not in msg and [p[0] for p in msg["people"]] == [p[0] for p in late[-1]["people"]]

    # --record kept every person's skeleton, keyed by track id
    with np.load(tmp_path / "rec" / "people_00000.npz") as z:
        rec = {(int(f), int(t)): j for f, t, j in zip(z["frame_index"], z["track_id"], z["joints_m"])}
    assert len(rec) == sum(len(o["people"]) for o in out)
    for o in out:
        for tid, j in o["people"]:
            np.testing.assert_array_equal(rec[(o["frame"], tid)], j)

    # the same points and the same tracks through fmcw pose predict --tracks: the same skeletons
    clouds_r1 = [a[0] for a, _tf in tracker.kept[1:]]  # [0]: the warm-up
    frames = [tf for _a, tf in tracker.kept[1:]]
    clouds_r2 = [c for _a, c in s.chains["R-2"].kept[1:]]  # [0]: the session's warm-up frame
    save_npz(tmp_path / "r1.npz", clouds_r1)
    save_npz(tmp_path / "r2.npz", clouds_r2)
    save_tracks(tmp_path / "tracks.npz", frames, tracks_provenance(tracker.params, tracker.sensor_position_m, None))
    capsys.readouterr()
    assert main(["pose", "predict", str(tiny_model_path), str(tmp_path / "r1.npz"), "--r2", str(tmp_path / "r2.npz"),
                 "--tracks", str(tmp_path / "tracks.npz"), "-o", str(tmp_path / "people.npz"), "--force"]) == 0
    with np.load(tmp_path / "people.npz") as z:
        offline = {(int(f), int(t)): j for f, t, j in zip(z["frame_index"], z["track_id"], z["joints_m"])}
    n_active = sum(int(np.sum(tf.tracks["state"] == STATE_ACTIVE)) for tf in frames)
    assert len(offline) == n_active >= 2 * len(late)
    # (an untrained model's skeletons barely depend on their input: that each person's points were their own
    # is shown by the tracker's split: points near each track, in most frames; a person standing still may
    # have none in a frame, and the track lives on)
    with_points = {}
    for (cloud,), tf in tracker.kept[9:]:
        for row in tf.tracks[tf.tracks["state"] == STATE_ACTIVE]:
            mine = cloud.points[tf.point_track == row["id"]]
            with_points[int(row["id"])] = with_points.get(int(row["id"]), 0) + (len(mine) > 0)
            if len(mine):
                assert np.median(np.hypot(mine["x_m"] - row["x_m"], mine["y_m"] - row["y_m"])) < 0.5
    assert len(with_points) == 2 and min(with_points.values()) >= (len(tracker.kept) - 9) // 2
    for o in out:
        for tid, j in o["people"]:
            np.testing.assert_allclose(j, offline[(o["frame"], tid)], atol=1e-5)


def test_live_tracks_refuses_a_temporal_model_with_one_line(temporal_path, capsys):
    code = main(["live", "--model", str(temporal_path), "--tracks", "--no-web", "--duration-s", "1"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("fmcw: error:")]
    assert code == 2 and len(err) == 1 and "temporal model" in err[0]


@pytest.mark.timeout(300)
def test_the_page_draws_each_persons_skeleton_in_its_tracks_colour(tiny_model_path, open_page):
    from fmcw.config import RadarConfig
    from live.cli import _message, page_setup
    from live.web import LiveServer
    from pose.checkpoint import load_checkpoint

    cfg = RadarConfig.default()
    src = SimSource(cfg, scene="crowd", n_people=2, n_frames=20, seed=0, n_scatterers=100, duration_frames=20)
    model = load_checkpoint(tiny_model_path)
    tracker = GroupTracker(TrackerParams(frame_period_s=cfg.frame_period_s),
                           sensor_position_m=src.mountings["R-1"].position_m)
    _warm(tracker)
    session = LiveSession(src, model, build_backend("eager", model.net, model.encoder.input_shape), queue_frames=64,
                          tracker=tracker)
    server = LiveServer("127.0.0.1", 0, setup=page_setup(src), metrics=session.metrics).start()
    session.on_output = lambda sk: server.publish(_message(session, sk, False))
    try:
        driver = open_page(server.url)
        t_end = time.monotonic() + 30
        while time.monotonic() < t_end and not driver.execute_script("return typeof setup !== 'undefined' && "
                                                                     "setup.radars.length > 0"):
            time.sleep(0.2)
        session.start()
        session.run(60.0)  # until the source's 20 frames went through; the page keeps the last one drawn
        time.sleep(1.0)
        # the last message and, in the top view, the colour under every joint of the person drawn last
        snap = driver.execute_script("""
            const msg = window.liveLast, e = setup.extent_m, cv = document.getElementById('top');
            const v = view(cv, e.x, e.y), ctx = cv.getContext('2d');
            const [id, joints] = msg.people[msg.people.length - 1];
            const px = joints.map((q) => Array.from(ctx.getImageData(Math.round(v.px(q[0])),
                                                                    Math.round(v.py(q[1])), 1, 1).data));
            return {msg, id, px, colours: msg.people.map((p) => trackColour(p[0]))};
        """)
    finally:
        session.stop()
        server.stop()
    msg = snap["msg"]
    assert "joints" not in msg and len(msg["people"]) == 2 and len({p[0] for p in msg["people"]}) == 2
    assert len(set(snap["colours"])) == 2  # two tracks, two colours
    want = [int(snap["colours"][-1][k:k + 2], 16) for k in (1, 3, 5)]
    hits = sum(1 for rgba in snap["px"] if max(abs(a - b) for a, b in zip(rgba, want)) <= 8)  # antialiasing
    assert hits >= 20, (want, snap["px"])  # a joint may sit under a track's ring or id
