"""The naive alternative, and R-2's points given to tracks by depth.

:class:`NearestNeighbourTracker` is what one writes without a group
tracker: cluster each frame's points (every point, moving or not), take the
clusters' centroids as people, and join each centroid to the nearest track
of the frame before. No motion model, no gating on a spread, no allocation
rule: it is the baseline the README's figures compare the group tracker
with.

:func:`assign_by_depth` gives the points of the paper's second radar (R-2,
turned 90° so that it measures height and depth but not the lateral
position) to the tracks of R-1 by depth alone. Two people at the same
depth cannot be told apart that way: such points go to the nearer track
in depth, and the count of ambiguous points says how often that happened.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .group import POINT_NOT_ASSOCIATED, POINT_OUTSIDE, STATE_ACTIVE, TRACK_DTYPE, TrackFrame

__all__ = ["NearestNeighbourTracker", "assign_by_depth"]


class NearestNeighbourTracker:
    """Clusters per frame joined to the nearest track of the frame before.

    Parameters
    ----------
    cluster_distance_m : float
        Points within this distance of a cluster's seed (strongest first) join it.
    min_points : int
        Least points of a cluster.
    max_jump_m : float
        Largest distance between a track and the centroid it is joined to.
    max_misses : int
        Frames without a centroid after which a track is dropped.
    frame_period_s : float
        For the velocities (position differences).
    boundary_box : (6,) float
        Points outside are ignored (id 254).
    """

    def __init__(self, cluster_distance_m=0.5, min_points=4, max_jump_m=0.5, max_misses=5, frame_period_s=0.05,
                 boundary_box=(-6.0, 6.0, 0.2, 10.0, -1.0, 3.0)):
        if not (cluster_distance_m > 0 and max_jump_m > 0 and frame_period_s > 0):
            raise ParameterError("cluster_distance_m, max_jump_m and frame_period_s must be > 0")
        self.cluster_distance_m = float(cluster_distance_m)
        self.min_points = int(min_points)
        self.max_jump_m = float(max_jump_m)
        self.max_misses = int(max_misses)
        self.frame_period_s = float(frame_period_s)
        self.boundary_box = tuple(float(v) for v in boundary_box)
        self._tracks = {}  # id -> [x, y, z, misses]
        self._next = 0

    def step(self, cloud) -> TrackFrame:
        p = cloud.points
        x, y, z, snr = (np.asarray(p[k], np.float64) for k in ("x_m", "y_m", "z_m", "snr_db"))
        b = self.boundary_box
        inside = (x >= b[0]) & (x <= b[1]) & (y >= b[2]) & (y <= b[3])
        ids = np.where(inside, POINT_NOT_ASSOCIATED, POINT_OUTSIDE).astype(np.int64)
        free = inside.copy()
        centroids, members = [], []
        for s in np.argsort(-snr):
            if not free[s]:
                continue
            near = free & ((x - x[s]) ** 2 + (y - y[s]) ** 2 <= self.cluster_distance_m ** 2)
            if near.sum() < self.min_points:
                continue
            free &= ~near
            centroids.append((x[near].mean(), y[near].mean(), z[near].mean()))
            members.append(near)
        # greedy nearest pairs: the closest (track, centroid) first
        pairs = []
        for tid, (tx, ty, _tz, _m) in self._tracks.items():
            for c, (cx, cy, _cz) in enumerate(centroids):
                d = float(np.hypot(cx - tx, cy - ty))
                if d <= self.max_jump_m:
                    pairs.append((d, tid, c))
        pairs.sort()
        used_t, used_c, rows = set(), set(), []
        for _d, tid, c in pairs:
            if tid in used_t or c in used_c:
                continue
            used_t.add(tid)
            used_c.add(c)
            rows.append((tid, c))
        for c in range(len(centroids)):
            if c not in used_c:
                tid = self._next % 250
                self._next += 1
                self._tracks[tid] = [*centroids[c], 0]
                rows.append((tid, None, c))
        out = []
        for row in rows:
            tid, c = row[0], row[-1]
            old = self._tracks[tid]
            cx, cy, cz = centroids[c]
            vx = (cx - old[0]) / self.frame_period_s if len(row) == 2 else 0.0
            vy = (cy - old[1]) / self.frame_period_s if len(row) == 2 else 0.0
            self._tracks[tid] = [cx, cy, cz, 0]
            ids[members[c]] = tid
            out.append((tid, cx, cy, cz, vx, vy, int(members[c].sum())))
        for tid in list(self._tracks):
            if tid not in {r[0] for r in rows}:
                self._tracks[tid][3] += 1
                if self._tracks[tid][3] > self.max_misses:
                    del self._tracks[tid]
        tracks = np.zeros(len(out), TRACK_DTYPE)
        for i, (tid, cx, cy, cz, vx, vy, n) in enumerate(sorted(out)):
            tracks[i]["id"], tracks[i]["x_m"], tracks[i]["y_m"], tracks[i]["z_m"] = tid, cx, cy, cz
            tracks[i]["vx_mps"], tracks[i]["vy_mps"], tracks[i]["n_points"] = vx, vy, n
            tracks[i]["state"] = STATE_ACTIVE
        return TrackFrame(tracks, ids.astype(np.uint8), cloud.frame, cloud.timestamp_s)


def assign_by_depth(r2_points, tracks, *, max_depth_gap_m: float = 0.4, ambiguity_m: float = 0.3):
    """R-2's points given to R-1's tracks by depth (world y) alone.

    Parameters
    ----------
    r2_points : numpy.ndarray
        Structured :data:`fmcw.pointcloud.POINT_DTYPE` in world axes.
    tracks : numpy.ndarray
        Structured :data:`~fmcw.tracking.TRACK_DTYPE` of the same frame.
    max_depth_gap_m : float
        A point farther than this in depth from every track is not associated (255).
    ambiguity_m : float
        A point whose two nearest tracks differ in depth by less than this is
        ambiguous (two people at one depth): it still goes to the nearer one.

    Returns
    -------
    ids : numpy.ndarray
        uint8 track id per point, or 255.
    n_ambiguous : int
    """
    y = np.asarray(r2_points["y_m"], np.float64)
    ids = np.full(y.shape[0], POINT_NOT_ASSOCIATED, np.uint8)
    if not len(tracks) or not y.size:
        return ids, 0
    ty = np.asarray(tracks["y_m"], np.float64)
    gap = np.abs(y[:, None] - ty[None, :])
    order = np.argsort(gap, axis=1)
    best = gap[np.arange(y.size), order[:, 0]]
    ok = best <= max_depth_gap_m
    ids[ok] = np.asarray(tracks["id"])[order[ok, 0]].astype(np.uint8)
    n_amb = 0
    if ty.size > 1:
        second = gap[np.arange(y.size), order[:, 1]]
        n_amb = int(np.sum(ok & (second - best < ambiguity_m)))
    return ids, n_amb
