"""Where R-2 assignment by depth fails (README, pose.people): two people at one depth.

R-2 (the paper's elevation radar) measures height and depth, not the
lateral position, so it cannot tell two people at the same depth apart.
What the toolkit does there, as documented: every such R-2 point is counted
as ambiguous and reported (by ``fmcw track --r2`` and in the per-track
split that ``pose predict --tracks`` and ``live --tracks`` share), and it
still goes to the nearer track in depth, so one person's R-2 cloud holds
both people's heights.
"""

from __future__ import annotations

import re

import numpy as np

from fmcw.cli import main
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.tracking import STATE_ACTIVE, TRACK_DTYPE, load_tracks
from pose.people import AMBIGUITY_M, track_points

HEIGHTS_M = (1.6, 0.9)  # a tall person and a short (or seated) one


def _frame(ys_m, rng, n=15):
    """R-1 rows (x, y, z, power, velocity) of two people at x = -0.7 and +0.7 m, depths ``ys_m``; R-2 rows of the
    same people (x unknown: 0) at their depths and heights; two active tracks where they are."""
    r1, r2, ids = [], [], []
    tracks = np.zeros(2, TRACK_DTYPE)
    for k, (x, y, h) in enumerate(zip((-0.7, 0.7), ys_m, HEIGHTS_M)):
        xy = np.c_[x + rng.normal(0, 0.08, n), y + rng.normal(0, 0.05, n)]
        r1.append(np.c_[xy, np.full(n, 1.0), np.full(n, 20.0), np.full(n, 0.5)])
        r2.append(np.c_[np.zeros(n), y + rng.normal(0, 0.05, n), h + rng.normal(0, 0.05, n), np.full(n, 20.0),
                        np.full(n, 0.5)])
        ids.append(np.full(n, 10 + k))
        tracks[k]["id"], tracks[k]["x_m"], tracks[k]["y_m"], tracks[k]["state"] = 10 + k, x, y, STATE_ACTIVE
    return (np.concatenate(r1).astype(np.float32), np.concatenate(ids), tracks,
            np.concatenate(r2).astype(np.float32))


def test_two_people_at_one_depth_their_r2_points_are_counted_ambiguous_and_their_heights_mix():
    rng = np.random.default_rng(0)
    # 1.2 m apart in depth: R-2 splits them, each gets their own height, nothing ambiguous
    r1, pt, tracks, r2 = _frame((2.4, 3.6), rng)
    people, n_amb = track_points(r1, pt, tracks, r2)
    assert n_amb == 0
    for (tid, mine, mine_r2), h in zip(people, HEIGHTS_M):
        assert len(mine) == 15 and len(mine_r2) == 15
        assert np.allclose(mine_r2[:, 2], h, atol=0.25)
    # at one depth (tracks 2 cm apart, well within AMBIGUITY_M): R-1 still splits them by x, R-2 cannot
    r1, pt, tracks, r2 = _frame((3.0, 3.02), rng)
    tracks["y_m"] = (3.0, 3.02)
    assert abs(tracks["y_m"][1] - tracks["y_m"][0]) < AMBIGUITY_M
    people, n_amb = track_points(r1, pt, tracks, r2)
    assert n_amb == len(r2) == 30  # every R-2 point is counted as ambiguous: reported, not silent
    assert [len(m) for _t, m, _r in people] == [15, 15]  # R-1's split is untouched
    got = [m_r2 for _t, _m, m_r2 in people]
    assert sum(len(g) for g in got) == 30  # each R-2 point still goes to one track (the nearer in depth) ...
    mixed = [g for g in got if len(g) and np.ptp(g[:, 2]) > 0.5]
    assert mixed, [np.sort(g[:, 2]) for g in got]  # ... so one person's R-2 cloud holds both people's heights


def test_fmcw_track_r2_reports_the_ambiguous_points_of_two_people_walking_side_by_side(tmp_path, capsys):
    """Two people walk side by side (1.4 m apart across, same depth); fmcw track --r2 counts R-2's points there."""
    rng = np.random.default_rng(1)
    c1, c2 = [], []
    for k in range(30):
        t = 0.05 * k
        r1, _pt, _tracks, r2 = _frame((2.0 + 0.8 * t, 2.0 + 0.8 * t), rng)
        for rows, out in ((r1, c1), (r2, c2)):
            radial = rows[:, :2] @ np.array([0.0, 0.8]) / np.linalg.norm(rows[:, :2] + [0.0, 1e-9], axis=1)
            out.append(PointCloud.from_fields(frame=k, timestamp_s=t, x_m=rows[:, 0], y_m=rows[:, 1],
                                              z_m=rows[:, 2], velocity_mps=radial, snr_db=rows[:, 3]))
    mount = {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0, "axes": "world"}
    prov = {"format": "fmcw-point-provenance", "version": 1, "producer": "test", "source": None,
            "profile": {"source": "test", "text": "frameCfg 0 1 128 0 50 1 0\n"}, "board": "AWR1642BOOST",
            "chain": None, "mounting": mount, "power_fields": ["snr_db"]}
    save_npz(tmp_path / "r1.npz", c1, provenance=prov)
    save_npz(tmp_path / "r2.npz", c2, provenance=dict(prov, mounting=dict(mount, roll_deg=-90.0)))
    capsys.readouterr()
    assert main(["track", str(tmp_path / "r1.npz"), "--r2", str(tmp_path / "r2.npz"), "-o",
                 str(tmp_path / "t.npz")]) == 0
    err = capsys.readouterr().err
    m = re.search(r"(\d+) R-2 point\(s\) between two tracks at one depth", err)
    assert m, err
    tf = load_tracks(tmp_path / "t.npz")
    two = [f for f in tf.frames if np.sum(f.tracks["state"] == STATE_ACTIVE) == 2]
    assert len(two) >= 20  # R-1 tells the two apart: two tracks for most of the walk
    # the tracks are side by side, so every R-2 point of a frame with two tracks (fmcw track gives R-2's points
    # to its tracks in detect as well as active) is ambiguous, and no point of a frame with fewer can be
    n_side_by_side = sum(len(c2[f.frame]) for f in tf.frames if len(f.tracks) >= 2)
    assert n_side_by_side >= 15 * 2 * len(two)
    assert int(m.group(1)) == n_side_by_side
