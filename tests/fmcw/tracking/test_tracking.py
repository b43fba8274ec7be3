"""The group tracker (fmcw.tracking): its EKF, its rules, and people simulated through the radar chain.

The crowd tests run the simulator's people through R-1 (AWR1642, azimuth
only) and the chain, track them, and score the active tracks against the
simulator's ground truth with motmetrics, after a 10-frame warm-up — the
targets of issue 24 on small scatterer counts, so that they run in seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmcw.errors import ParameterError
from fmcw.pointcloud import PointCloud
from fmcw.tracking import (POINT_NOT_ASSOCIATED, POINT_OUTSIDE, POINT_TOO_WEAK, STATE_ACTIVE, GroupTracker,
                           TrackerParams)
from fmcw.tracking.group import _predict_h

WARMUP = 10


# ------------------------------------------------------------- synthetic clouds

def _person_points(rng, centre_xy, velocity_xy, n=20, sensor=(0.0, 0.0, 0.0), spread_m=0.12, snr_db=25.0):
    """Points scattered round a body centre, with the radial velocity a radar at ``sensor`` measures."""
    xy = np.asarray(centre_xy) + rng.normal(0.0, spread_m, (n, 2))
    d = xy - np.asarray(sensor[:2])
    r = np.linalg.norm(d, axis=1)
    radial = d @ np.asarray(velocity_xy) / r + rng.normal(0.0, 0.3, n)
    return xy, radial, np.full(n, snr_db)


def _cloud(k, parts):
    xy = np.concatenate([p[0] for p in parts]) if parts else np.zeros((0, 2))
    v = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    snr = np.concatenate([p[2] for p in parts]) if parts else np.zeros(0)
    return PointCloud.from_fields(frame=k, timestamp_s=0.05 * k, x_m=xy[:, 0], y_m=xy[:, 1], z_m=np.zeros(len(v)),
                                  velocity_mps=v, snr_db=snr)


def test_jacobian_matches_finite_differences():
    """The EKF's measurement Jacobian (range, azimuth, elevation, radial velocity) is the derivative of h."""
    for dims, x in ((2, np.array([0.7, 2.9, -0.4, 0.8])), (3, np.array([0.7, 2.9, 0.3, -0.4, 0.8, 0.2]))):
        sensor = np.array([0.1, -0.2, 1.0]) if dims == 3 else np.array([0.1, -0.2, 0.0])
        m = dims + 1
        h, hj = np.zeros(m), np.zeros((m, x.size))
        _predict_h(x, sensor, dims, h, hj)
        num = np.zeros_like(hj)
        for j in range(x.size):
            e = np.zeros(x.size)
            e[j] = 1e-6
            hp, hm, dummy = np.zeros(m), np.zeros(m), np.zeros((m, x.size))
            _predict_h(x + e, sensor, dims, hp, dummy)
            _predict_h(x - e, sensor, dims, hm, dummy)
            num[:, j] = (hp - hm) / 2e-6
        np.testing.assert_allclose(hj, num, atol=1e-6)
        assert h[1] == pytest.approx(math.atan2(x[0] - sensor[0], x[1] - sensor[1]))


def test_two_walkers_keep_their_ids_and_velocities():
    rng = np.random.default_rng(1)
    tr = GroupTracker(TrackerParams())
    va, vb = np.array([0.0, 1.0]), np.array([-1.0, 0.0])
    seen = {}
    for k in range(40):
        t = 0.05 * k
        a = _person_points(rng, (-1.0, 2.0) + va * t, va)
        b = _person_points(rng, (1.5, 4.0) + vb * t, vb)
        out = tr.step(_cloud(k, [a, b]))
        for row in out.active:
            seen.setdefault(int(row["id"]), []).append((k, row["x_m"], row["y_m"], row["vx_mps"], row["vy_mps"]))
    assert len(seen) == 2
    for rows in seen.values():
        first_is_a = rows[0][1] < 0
        k, x, y, vx, vy = rows[-1]
        truth_v = va if first_is_a else vb
        truth_xy = ((-1.0, 2.0) + va * 0.05 * k) if first_is_a else ((1.5, 4.0) + vb * 0.05 * k)
        assert math.hypot(x - truth_xy[0], y - truth_xy[1]) < 0.1
        assert math.hypot(vx - truth_v[0], vy - truth_v[1]) < 0.25


def test_static_points_never_allocate_but_keep_a_track_alive():
    rng = np.random.default_rng(2)
    tr = GroupTracker(TrackerParams(active_to_free_frames=5, static_to_free_frames=1000, static_boxes=()))
    wall_xy = np.c_[np.linspace(-2, 2, 30), np.full(30, 4.5)]
    wall = (wall_xy, np.zeros(30), np.full(30, 40.0))
    ids = set()
    for k in range(30):  # a wall alone: strong, many points, zero Doppler
        out = tr.step(_cloud(k, [wall]))
        assert len(out.tracks) == 0
        assert np.all(out.point_track == POINT_NOT_ASSOCIATED)
    for k in range(30, 50):  # a person walks in, then stands still: only static points from then on
        moving = k < 40
        xy, v, snr = _person_points(rng, (0.0, 2.0 + (0.05 * (k - 30) if moving else 0.5)), (0.0, 1.0))
        if not moving:
            v = np.zeros_like(v)
        out = tr.step(_cloud(k, [wall, (xy, v, snr)]))
        ids |= {int(i) for i in out.active["id"]}
    assert len(ids) == 1 and len(out.active) == 1
    assert abs(float(out.active["y_m"][0]) - 2.5) < 0.15


def test_point_reasons_too_weak_and_outside():
    tr = GroupTracker(TrackerParams(min_snr_db=10.0, boundary_boxes=((-3.0, 3.0, 0.5, 6.0, -1.0, 3.0),)))
    cloud = PointCloud.from_fields(x_m=[0.0, 0.0, 5.0], y_m=[2.0, 2.0, 2.0], velocity_mps=[1.0, 1.0, 1.0],
                                   snr_db=[5.0, 20.0, 20.0])
    ids = tr.step(cloud).point_track
    assert ids.tolist() == [POINT_TOO_WEAK, POINT_NOT_ASSOCIATED, POINT_OUTSIDE]


def test_crowd_larger_than_max_tracks_is_counted():
    rng = np.random.default_rng(3)
    tr = GroupTracker(TrackerParams(max_tracks=2))
    refused = 0
    for k in range(10):
        parts = [_person_points(rng, (x, 3.0), (0.0, 1.0)) for x in (-2.0, 0.0, 2.0)]
        out = tr.step(_cloud(k, parts))
        refused += out.refused
        assert len(out.tracks) <= 2
    assert refused >= 9 and tr.refused_total == refused


def test_params_are_checked():
    with pytest.raises(ParameterError, match="max_tracks"):
        TrackerParams(max_tracks=300)
    with pytest.raises(ParameterError, match="state_model"):
        TrackerParams(state_model="4d")
    with pytest.raises(ParameterError, match="boundary box"):
        TrackerParams(boundary_boxes=((1.0, 0.0, 0.0, 1.0, 0.0, 1.0),))
    p = TrackerParams(state_model="ca3d")
    assert p.n_state == 9 and TrackerParams.from_json_dict(p.to_json_dict()) == p


@pytest.mark.parametrize("model", ["ca2d", "cv3d", "ca3d"])
def test_every_state_model_tracks_a_walker(model):
    rng = np.random.default_rng(4)
    tr = GroupTracker(TrackerParams(state_model=model))
    v = np.array([0.8, 0.3])
    for k in range(30):
        xy, rv, snr = _person_points(rng, np.array([-1.0, 3.0]) + v * 0.05 * k, v)
        cloud = PointCloud.from_fields(frame=k, x_m=xy[:, 0], y_m=xy[:, 1], z_m=1.0 + rng.normal(0, 0.2, len(rv)),
                                       velocity_mps=rv, snr_db=snr)
        out = tr.step(cloud)
    (row,) = out.active
    truth = np.array([-1.0, 3.0]) + v * 0.05 * 29
    assert math.hypot(row["x_m"] - truth[0], row["y_m"] - truth[1]) < 0.12
    if model.endswith("3d"):
        assert abs(row["z_m"] - 1.0) < 0.15


# ------------------------------------------------------------- people through the chain

def _simulate_r1(n_people, n_frames, seed, n_scatterers=100, clutter=True, points=(), clutter_removal=True):
    """R-1's clouds of the crowd scene (or of ``points`` alone) and the people's floor positions per frame."""
    from fmcw.chain import Chain
    from fmcw.config import load_config
    from fmcw.simulate import SceneSimulator, make_scene, paper_radars

    cfg = load_config(None)
    radars = paper_radars()[:1]
    kind = "crowd" if n_people else "point"
    scene = make_scene(kind, seed=seed, n_people=max(n_people, 1), n_scatterers=n_scatterers, radars=radars,
                       clutter=clutter, points=points)
    sim = SceneSimulator(scene, cfg, seed=seed)
    chain = Chain(cfg, mounting=radars[0].mounting, peak_grouping=False, clutter_removal=clutter_removal)
    clouds, truth = [], []
    for k in range(n_frames):
        clouds.append(chain(sim.frame(k)["R-1"], frame=k, timestamp_s=k * cfg.frame_period_s))
        truth.append(sim.skeleton(k)[:, 1, :2] if n_people else np.zeros((0, 2)))
    return cfg, radars[0], clouds, np.asarray(truth)


def _track(cfg, radar, clouds, **kw):
    tr = GroupTracker(TrackerParams(frame_period_s=cfg.frame_period_s, **kw), sensor_position_m=radar.position_m)
    return [tr.step(c) for c in clouds]


def _scores(frames, truth):
    from fmcw.tracking.metrics import mot_metrics

    return mot_metrics(((f.frame, f.active["id"], np.c_[f.active["x_m"], f.active["y_m"]]) for f in frames), truth,
                       first_frame=WARMUP)


@pytest.mark.timeout(240)
def test_three_people_tracked():
    pytest.importorskip("motmetrics")
    cfg, radar, clouds, truth = _simulate_r1(3, 70, seed=2)
    m = _scores(_track(cfg, radar, clouds), truth)
    assert m["n_truth"] == 180
    assert m["mota"] >= 0.95 and m["id_switches"] == 0 and m["median_position_error_m"] <= 0.10, m


@pytest.mark.timeout(240)
def test_five_people_two_crossing_0p6_m_apart():
    pytest.importorskip("motmetrics")
    cfg, radar, clouds, truth = _simulate_r1(5, 70, seed=1)
    # the scene: persons 4 and 5 pass each other 0.6 m apart inside the scored frames
    gap = np.linalg.norm(truth[:, 3] - truth[:, 4], axis=1)
    k_min = int(np.argmin(gap))
    assert WARMUP < k_min < 70 and abs(gap[k_min] - 0.6) < 0.1
    assert truth[WARMUP, 3, 0] < truth[WARMUP, 4, 0] and truth[-1, 3, 0] > truth[-1, 4, 0]
    frames = _track(cfg, radar, clouds)
    m = _scores(frames, truth)
    assert m["mota"] >= 0.9 and m["id_switches"] == 0, m
    # and the naive tracker, for contrast, does worse on the same clouds
    from fmcw.tracking import NearestNeighbourTracker

    nn = NearestNeighbourTracker(frame_period_s=cfg.frame_period_s)
    assert _scores([nn.step(c) for c in clouds], truth)["mota"] < m["mota"]


@pytest.mark.timeout(240)
def test_person_standing_still_5_s_keeps_the_track():
    # crowd person 2 walks in for 1.2 s and then stands: 130 frames of 50 ms leave 5.3 s standing still
    cfg, radar, clouds, truth = _simulate_r1(2, 130, seed=3)
    assert cfg.frame_period_s == pytest.approx(0.05)
    still = truth[-1, 1]
    assert np.allclose(truth[30:, 1], still)
    frames = _track(cfg, radar, clouds)
    ids_near = []
    for f in frames[WARMUP:]:
        a = f.active
        dist = np.hypot(a["x_m"] - truth[f.frame, 1, 0], a["y_m"] - truth[f.frame, 1, 1])
        near = a["id"][dist < 0.3]
        assert near.size == 1, (f.frame, a)
        ids_near.append(int(near[0]))
    assert len(set(ids_near)) == 1


@pytest.mark.timeout(240)
def test_static_reflector_never_gets_a_track():
    # a strong static point target and the room's walls and furniture, kept by turning clutter removal off
    cfg, radar, clouds, _ = _simulate_r1(0, 60, seed=4, points=["2.5,0,10,0,10"], clutter_removal=False)
    assert sum(len(c) for c in clouds) > 60  # the reflector and the walls are there, frame after frame
    frames = _track(cfg, radar, clouds)
    assert all(len(f.tracks) == 0 for f in frames)
