"""The group tracker: an extended Kalman filter per person over the point cloud.

Written from the published description of TI's group tracker (the GTRACK
user guide of the mmWave SDK and the People Counting / 3D People Tracking
demo documents) and from the group-tracking literature it builds on
(Koch, "Bayesian approach to extended object and cluster tracking using
random matrices", IEEE T-AES 44(3), 2008; Blackman and Popoli, *Design and
Analysis of Modern Tracking Systems*, 1999, for gating and association by
likelihood). No code of TI's was used.

One frame (:meth:`GroupTracker.step`) runs, as GTRACK does:

1. **Predict** every track with its motion model: ``x ← F x``,
   ``P ← F P Fᵀ + Q``, ``Q`` the white-acceleration noise of
   ``max_acceleration_mps2``.
2. **Associate.** A point is measured in spherical coordinates from the
   sensor, ``u = (range, azimuth[, elevation], radial velocity)``; the
   track predicts ``h(x)`` with Jacobian ``H``. The group's covariance
   ``C = H P Hᵀ + R + D`` adds the point noise ``R`` and the group
   dispersion ``D`` (the spread of one person's points, estimated from
   the track's own points with a forgetting factor). A point gates into a
   track when its Mahalanobis distance ``d² = yᵀ C⁻¹ y`` is within
   ``gating_gain²`` and it lies in the ``gating_limits`` box round the
   predicted centroid; among the tracks it gates into it goes to the one
   of largest likelihood, the least ``d² + ln |C|``.
3. **Update** each track with the centroid of its points (in measurement
   space), whose covariance is ``R + D / n`` for ``n`` points; the measured
   spread of the points updates ``D``. A track without points keeps its
   prediction, its velocity multiplied by ``miss_velocity_decay``.
4. **Allocate** new tracks only from points no track took that move
   (``|v| >= static_velocity_mps``): a seed (strongest first) gathers the
   points within ``allocation_max_distance_m`` and
   ``allocation_max_velocity_delta_mps``; the set makes a track when it has
   ``allocation_min_points`` points, a total SNR of ``allocation_snr_db``
   and a mean radial speed of ``allocation_velocity_mps``, and its centroid
   lies ``allocation_min_separation_m`` from every track (this toolkit's
   addition: one person's points that no gate took, the swing of a leg,
   must not become a second person). Static points
   (a wall, furniture, a person who stopped) thus keep an existing track
   alive but never start one.
5. **States** detect → active → free: a detected track becomes active
   after ``det_to_active_frames`` frames with points and is freed after
   ``det_to_free_frames`` without; an active track is freed after
   ``active_to_free_frames`` frames without points, or
   ``static_to_free_frames`` inside a static box (a person standing or
   sitting still), or ``exit_to_free_frames`` outside the boundary boxes;
   a track fed only static points for ``static_to_free_frames`` frames is
   freed too.

Every point gets its track's id (0 to 249, reused round-robin), or a
reason: :data:`POINT_TOO_WEAK` (253), :data:`POINT_OUTSIDE` (254, outside
the boundary boxes), :data:`POINT_NOT_ASSOCIATED` (255), TI's codes.

The per-frame work is one numba kernel over arrays of track state; a frame
of 10 people costs well under a millisecond (``fmcw bench track``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..errors import ParameterError
from .params import TrackerParams

__all__ = ["GroupTracker", "TrackFrame", "TRACK_DTYPE", "STATE_NAMES", "POINT_TOO_WEAK", "POINT_OUTSIDE",
           "POINT_NOT_ASSOCIATED", "MAX_TRACK_ID", "STATE_DETECT", "STATE_ACTIVE"]

#: Point ids that are reasons, not tracks (TI's GTRACK codes).
POINT_TOO_WEAK = 253
POINT_OUTSIDE = 254
POINT_NOT_ASSOCIATED = 255
#: Track ids run from 0 to MAX_TRACK_ID - 1 (TI's target ids fit a byte below the reasons).
MAX_TRACK_ID = 250
STATE_DETECT = 1
STATE_ACTIVE = 2
#: Names of the track states in reports (free tracks are not reported).
STATE_NAMES = {STATE_DETECT: "detect", STATE_ACTIVE: "active"}

#: One reported track of one frame.
TRACK_DTYPE = np.dtype([
    ("id", "i4"),
    ("x_m", "f4"), ("y_m", "f4"), ("z_m", "f4"),
    ("vx_mps", "f4"), ("vy_mps", "f4"), ("vz_mps", "f4"),
    ("ax_mps2", "f4"), ("ay_mps2", "f4"), ("az_mps2", "f4"),
    ("n_points", "i4"),
    ("state", "u1"),
])

# int parameters of the kernel (positions in the array)
_I_DIMS, _I_CA, _I_MAXPTS, _I_DET2ACT, _I_DET2FREE, _I_ACT2FREE, _I_STAT2FREE, _I_EXIT2FREE, _I_ALLOC_N = range(9)
# float parameters
(_F_GAIN2, _F_LIMW, _F_LIMD, _F_LIMH, _F_LIMV, _F_ALLOC_SNR, _F_ALLOC_V, _F_ALLOC_DIST, _F_ALLOC_DV, _F_STATIC_V,
 _F_MIN_SNR, _F_FORGET, _F_DECAY, _F_WSTD, _F_DSTD, _F_HSTD, _F_VSPREAD, _F_INIT_POS, _F_INIT_VEL,
 _F_INIT_ACC, _F_ALLOC_SEP) = range(21)


class TrackFrame:
    """What the tracker reports for one frame.

    Attributes
    ----------
    tracks : numpy.ndarray
        Structured :data:`TRACK_DTYPE`, one row per track in state detect or active.
    point_track : numpy.ndarray
        uint8 ``(n_points,)``: each point's track id, or 253/254/255.
    frame : int
    timestamp_s : float
    refused : int
        Sets of points that would have made a track but found ``max_tracks`` tracks alive.
    """

    __slots__ = ("tracks", "point_track", "frame", "timestamp_s", "refused")

    def __init__(self, tracks, point_track, frame=0, timestamp_s=0.0, refused=0):
        self.tracks = tracks
        self.point_track = point_track
        self.frame = int(frame)
        self.timestamp_s = float(timestamp_s)
        self.refused = int(refused)

    @property
    def active(self) -> np.ndarray:
        """The active tracks (the people)."""
        return self.tracks[self.tracks["state"] == STATE_ACTIVE]

    def to_json_dict(self) -> dict:
        """``{"frame", "timestamp_s", "tracks": [{"id", "x_m", ..., "n_points", "state"}]}``."""
        keys = ("x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps")
        return {"frame": self.frame, "timestamp_s": self.timestamp_s,
                "tracks": [dict({"id": int(t["id"])}, **{k: float(t[k]) for k in keys},
                                n_points=int(t["n_points"]), state=STATE_NAMES[int(t["state"])])
                           for t in self.tracks]}


def motion_model(params: TrackerParams):
    """``(F, Q)`` of the state model over one frame period (float64)."""
    d = params.n_dims
    dt = params.frame_period_s
    blocks = 3 if params.constant_acceleration else 2
    n = d * blocks
    f = np.eye(n)
    g = np.zeros((n, d))
    for i in range(d):
        f[i, d + i] = dt
        g[i, i] = 0.5 * dt * dt
        g[d + i, i] = dt
        if blocks == 3:
            f[i, 2 * d + i] = 0.5 * dt * dt
            f[d + i, 2 * d + i] = dt
            g[2 * d + i, i] = 1.0
    a = np.diag(np.asarray(params.max_acceleration_mps2[:d], dtype=np.float64) ** 2)
    return f, g @ a @ g.T


def _kernel_params(params: TrackerParams):
    ip = np.zeros(9, np.int64)
    ip[_I_DIMS] = params.n_dims
    ip[_I_CA] = int(params.constant_acceleration)
    ip[_I_MAXPTS] = params.max_points
    ip[_I_DET2ACT] = params.det_to_active_frames
    ip[_I_DET2FREE] = params.det_to_free_frames
    ip[_I_ACT2FREE] = params.active_to_free_frames
    ip[_I_STAT2FREE] = params.static_to_free_frames
    ip[_I_EXIT2FREE] = params.exit_to_free_frames
    ip[_I_ALLOC_N] = params.allocation_min_points
    fp = np.zeros(21, np.float64)
    fp[_F_ALLOC_SEP] = params.allocation_min_separation_m
    fp[_F_GAIN2] = params.gating_gain ** 2
    fp[_F_LIMW:_F_LIMV + 1] = params.gating_limits
    fp[_F_ALLOC_SNR] = params.allocation_snr_db
    fp[_F_ALLOC_V] = params.allocation_velocity_mps
    fp[_F_ALLOC_DIST] = params.allocation_max_distance_m
    fp[_F_ALLOC_DV] = params.allocation_max_velocity_delta_mps
    fp[_F_STATIC_V] = params.static_velocity_mps
    fp[_F_MIN_SNR] = params.min_snr_db
    fp[_F_FORGET] = params.dispersion_forgetting
    fp[_F_DECAY] = params.miss_velocity_decay
    fp[_F_WSTD] = params.width_std_m
    fp[_F_DSTD] = params.depth_std_m
    fp[_F_HSTD] = params.height_std_m
    fp[_F_VSPREAD] = params.doppler_spread_std_mps
    fp[_F_INIT_POS] = 0.3
    fp[_F_INIT_VEL] = 1.5
    fp[_F_INIT_ACC] = 2.0
    r = [params.range_std_m, params.azimuth_std_rad] + ([params.elevation_std_rad] if params.n_dims == 3 else [])
    r.append(params.doppler_std_mps)
    return ip, fp, np.diag(np.asarray(r, dtype=np.float64) ** 2)


class GroupTracker:
    """TI-style group tracker (see the module notes): ``step(cloud) -> TrackFrame``.

    Parameters
    ----------
    params : TrackerParams, optional
    sensor_position_m : (3,) float
        Where the radar sits in the axes of the points (world axes of a
        mounted board, or the origin for the board frame): ranges, angles
        and radial velocities are measured from there.

    Examples
    --------
    >>> import numpy as np
    >>> from fmcw.pointcloud import PointCloud
    >>> tr = GroupTracker(TrackerParams(det_to_active_frames=2))
    >>> rng = np.random.default_rng(0)
    >>> for k in range(4):
    ...     xy = np.array([0.0, 2.0 + 0.05 * k]) + rng.normal(0, 0.1, (12, 2))
    ...     cloud = PointCloud.from_fields(frame=k, x_m=xy[:, 0], y_m=xy[:, 1], velocity_mps=np.full(12, 1.0),
    ...                                    snr_db=np.full(12, 20.0))
    ...     out = tr.step(cloud)
    >>> len(out.active), int(out.active["n_points"][0]), set(out.point_track.tolist())
    (1, 12, {0})
    """

    def __init__(self, params: TrackerParams | None = None, sensor_position_m=(0.0, 0.0, 0.0)):
        self.params = TrackerParams() if params is None else params
        s = np.asarray(sensor_position_m, dtype=np.float64).reshape(-1)
        if s.shape != (3,) or not np.all(np.isfinite(s)):
            raise ParameterError(f"sensor_position_m = {sensor_position_m!r} must be three finite numbers")
        self.sensor_position_m = s
        self._f, self._q = motion_model(self.params)
        self._ip, self._fp, self._r = _kernel_params(self.params)
        self._boundary = np.asarray(self.params.boundary_boxes, dtype=np.float64).reshape(-1, 6)
        static = self.params.static_boxes or self.params.boundary_boxes
        self._static = np.asarray(static, dtype=np.float64).reshape(-1, 6)
        self.reset()

    def reset(self) -> None:
        """Forget every track."""
        t, n = self.params.max_tracks, self.params.n_state
        m = self.params.n_dims + 1
        self._x = np.zeros((t, n))
        self._p = np.zeros((t, n, n))
        self._d = np.zeros((t, m, m))
        # per track: state, hits, misses, frames with static points only, id, points this frame
        self._counters = np.zeros((t, 6), np.int64)
        self._z = np.zeros(t)  # mean height of the track's points (2-D models)
        self._next_id = np.zeros(1, np.int64)
        self.refused_total = 0

    def step(self, cloud) -> TrackFrame:
        """Track one :class:`~fmcw.pointcloud.PointCloud` (its points in the tracker's axes)."""
        pts = cloud.points
        return self.step_arrays(pts["x_m"], pts["y_m"], pts["z_m"], pts["velocity_mps"], pts["snr_db"],
                                frame=cloud.frame, timestamp_s=cloud.timestamp_s)

    def step_arrays(self, x_m, y_m, z_m, velocity_mps, snr_db, frame=0, timestamp_s=0.0) -> TrackFrame:
        """Track one frame given as arrays of positions (m), radial velocities (m/s) and SNR (dB)."""
        cols = [np.ascontiguousarray(a, dtype=np.float64).reshape(-1) for a in (x_m, y_m, z_m, velocity_mps, snr_db)]
        n = cols[0].shape[0]
        if any(c.shape[0] != n for c in cols):
            raise ParameterError(f"point arrays differ in length: {[c.shape[0] for c in cols]}")
        assign = np.full(n, POINT_NOT_ASSOCIATED, np.int64)
        refused = np.zeros(1, np.int64)
        _frame_kernel(cols[0], cols[1], cols[2], cols[3], cols[4], self.sensor_position_m, self._f, self._q,
                      self._r, self._ip, self._fp, self._boundary, self._static, self._x, self._p, self._d,
                      self._counters, self._z, self._next_id, refused, assign)
        self.refused_total += int(refused[0])
        return TrackFrame(self._report(), assign.astype(np.uint8), frame, timestamp_s, int(refused[0]))

    def _report(self) -> np.ndarray:
        c = self._counters
        alive = np.flatnonzero(c[:, 0] > 0)
        alive = alive[np.argsort(c[alive, 4], kind="stable")]
        out = np.zeros(alive.size, TRACK_DTYPE)
        d = self.params.n_dims
        x = self._x[alive]
        out["id"] = c[alive, 4]
        out["x_m"], out["y_m"] = x[:, 0], x[:, 1]
        out["vx_mps"], out["vy_mps"] = x[:, d], x[:, d + 1]
        if d == 3:
            out["z_m"], out["vz_mps"] = x[:, 2], x[:, 5]
        else:
            out["z_m"] = self._z[alive]
        if self.params.constant_acceleration:
            out["ax_mps2"], out["ay_mps2"] = x[:, 2 * d], x[:, 2 * d + 1]
            if d == 3:
                out["az_mps2"] = x[:, 8]
        out["n_points"] = c[alive, 5]
        out["state"] = c[alive, 0]
        return out


# ------------------------------------------------------------------ kernels

@njit(cache=True)
def _measure(dx, dy, dz, vx, vy, vz, dims, out):
    """Spherical measurement of a relative position/velocity; returns the range used."""
    if dims == 3:
        rho = math.sqrt(dx * dx + dy * dy)
        r = math.sqrt(rho * rho + dz * dz)
        out[0] = r
        out[1] = math.atan2(dx, dy)
        out[2] = math.atan2(dz, rho)
        out[3] = (dx * vx + dy * vy + dz * vz) / max(r, 1e-6)
    else:
        r = math.sqrt(dx * dx + dy * dy)
        out[0] = r
        out[1] = math.atan2(dx, dy)
        out[2] = (dx * vx + dy * vy) / max(r, 1e-6)
    return r


@njit(cache=True)
def _wrap(a):
    while a > math.pi:
        a -= 2.0 * math.pi
    while a < -math.pi:
        a += 2.0 * math.pi
    return a


@njit(cache=True)
def _predict_h(x, sensor, dims, h, hj):
    """``h(x)`` and its Jacobian ``hj`` (m × n) at state ``x``."""
    hj[:, :] = 0.0
    dx = x[0] - sensor[0]
    dy = x[1] - sensor[1]
    if dims == 3:
        dz = x[2] - sensor[2]
        vx, vy, vz = x[3], x[4], x[5]
    else:
        dz = 0.0
        vx, vy, vz = x[2], x[3], 0.0
    r = max(_measure(dx, dy, dz, vx, vy, vz, dims, h), 1e-3)
    rho2 = max(dx * dx + dy * dy, 1e-6)
    rr = h[dims]
    # range
    hj[0, 0] = dx / r
    hj[0, 1] = dy / r
    # azimuth = atan2(dx, dy)
    hj[1, 0] = dy / rho2
    hj[1, 1] = -dx / rho2
    if dims == 3:
        hj[0, 2] = dz / r
        rho = math.sqrt(rho2)
        hj[2, 0] = -dx * dz / (r * r * rho)
        hj[2, 1] = -dy * dz / (r * r * rho)
        hj[2, 2] = rho / (r * r)
        hj[3, 0] = (vx - rr * dx / r) / r
        hj[3, 1] = (vy - rr * dy / r) / r
        hj[3, 2] = (vz - rr * dz / r) / r
        hj[3, 3] = dx / r
        hj[3, 4] = dy / r
        hj[3, 5] = dz / r
    else:
        hj[2, 0] = (vx - rr * dx / r) / r
        hj[2, 1] = (vy - rr * dy / r) / r
        hj[2, 2] = dx / r
        hj[2, 3] = dy / r
    return r


@njit(cache=True)
def _initial_dispersion(r, dims, fp, out):
    """The starting group dispersion at range ``r``: the person's spread in measurement space."""
    out[:, :] = 0.0
    rr = max(r, 0.3)
    out[0, 0] = fp[_F_DSTD] ** 2
    out[1, 1] = (fp[_F_WSTD] / rr) ** 2
    if dims == 3:
        out[2, 2] = (fp[_F_HSTD] / rr) ** 2
        out[3, 3] = fp[_F_VSPREAD] ** 2
    else:
        out[2, 2] = fp[_F_VSPREAD] ** 2


@njit(cache=True)
def _in_boxes(x, y, z, boxes, dims):
    for b in range(boxes.shape[0]):
        if boxes[b, 0] <= x <= boxes[b, 1] and boxes[b, 2] <= y <= boxes[b, 3]:
            if dims == 2 or boxes[b, 4] <= z <= boxes[b, 5]:
                return True
    return False


@njit(cache=True)
def _frame_kernel(px, py, pz, pv, psnr, sensor, f, q, rm, ip, fp, boundary, static_boxes, xs, ps, ds, cnt, zs,
                  next_id, refused, assign):
    n_pts = px.shape[0]
    n_tracks, n = xs.shape
    dims = ip[_I_DIMS]
    m = dims + 1
    # 0. points: too weak, outside the scene; keep the strongest max_points
    usable = np.zeros(n_pts, np.bool_)
    n_ok = 0
    for i in range(n_pts):
        if psnr[i] < fp[_F_MIN_SNR]:
            assign[i] = 253
        elif not _in_boxes(px[i], py[i], pz[i], boundary, dims):
            assign[i] = 254
        else:
            usable[i] = True
            n_ok += 1
    if n_ok > ip[_I_MAXPTS]:
        order = np.argsort(-psnr)
        kept = 0
        for j in range(n_pts):
            i = order[j]
            if usable[i]:
                if kept >= ip[_I_MAXPTS]:
                    usable[i] = False
                else:
                    kept += 1
    # measurements of the points
    u = np.zeros((n_pts, m))
    tmp = np.zeros(m)
    for i in range(n_pts):
        if usable[i]:
            _measure(px[i] - sensor[0], py[i] - sensor[1], pz[i] - sensor[2], 0.0, 0.0, 0.0, dims, tmp)
            for a in range(dims):
                u[i, a] = tmp[a]
            u[i, dims] = pv[i]
    # 1. predict
    ft = np.ascontiguousarray(f.T)
    for t in range(n_tracks):
        if cnt[t, 0] > 0:
            xs[t] = f @ xs[t]
            ps[t] = f @ ps[t] @ ft + q
    # 2. associate
    h = np.zeros((n_tracks, m))
    hj = np.zeros((n_tracks, m, n))
    cinv = np.zeros((n_tracks, m, m))
    logdet = np.zeros(n_tracks)
    for t in range(n_tracks):
        if cnt[t, 0] > 0:
            _predict_h(xs[t], sensor, dims, h[t], hj[t])
            c = hj[t] @ ps[t] @ np.ascontiguousarray(hj[t].T) + rm + ds[t]
            cinv[t] = np.linalg.inv(c)
            logdet[t] = math.log(max(np.linalg.det(c), 1e-300))
    y = np.zeros(m)
    for i in range(n_pts):
        if not usable[i]:
            continue
        best = 1e300
        for t in range(n_tracks):
            if cnt[t, 0] == 0:
                continue
            if fp[_F_LIMW] > 0 and abs(px[i] - xs[t, 0]) > 0.5 * fp[_F_LIMW]:
                continue
            if fp[_F_LIMD] > 0 and abs(py[i] - xs[t, 1]) > 0.5 * fp[_F_LIMD]:
                continue
            if dims == 3 and fp[_F_LIMH] > 0 and abs(pz[i] - xs[t, 2]) > 0.5 * fp[_F_LIMH]:
                continue
            if fp[_F_LIMV] > 0 and abs(pv[i] - h[t, dims]) > 0.5 * fp[_F_LIMV]:
                continue
            for a in range(m):
                y[a] = u[i, a] - h[t, a]
            y[1] = _wrap(y[1])
            d2 = 0.0
            for a in range(m):
                for b in range(m):
                    d2 += y[a] * cinv[t, a, b] * y[b]
            if d2 > fp[_F_GAIN2]:
                continue
            score = d2 + logdet[t]
            if score < best:
                best = score
                assign[i] = cnt[t, 4]
    # 3. update
    slot_of = np.full(256, -1, np.int64)
    for t in range(n_tracks):
        if cnt[t, 0] > 0:
            slot_of[cnt[t, 4]] = t
            cnt[t, 5] = 0
    count = np.zeros(n_tracks, np.int64)
    moving = np.zeros(n_tracks, np.int64)
    mean_y = np.zeros((n_tracks, m))
    zsum = np.zeros(n_tracks)
    for i in range(n_pts):
        if usable[i] and assign[i] < 250:
            t = slot_of[assign[i]]
            count[t] += 1
            if abs(pv[i]) >= fp[_F_STATIC_V]:
                moving[t] += 1
            zsum[t] += pz[i]
            for a in range(m):
                y[a] = u[i, a] - h[t, a]
            y[1] = _wrap(y[1])
            for a in range(m):
                mean_y[t, a] += y[a]
    spread = np.zeros((n_tracks, m, m))
    for t in range(n_tracks):
        if count[t] > 0:
            for a in range(m):
                mean_y[t, a] /= count[t]
    for i in range(n_pts):
        if usable[i] and assign[i] < 250:
            t = slot_of[assign[i]]
            for a in range(m):
                y[a] = u[i, a] - h[t, a]
            y[1] = _wrap(y[1])
            for a in range(m):
                for b in range(m):
                    spread[t, a, b] += (y[a] - mean_y[t, a]) * (y[b] - mean_y[t, b])
    eye = np.eye(n)
    dinit = np.zeros((m, m))
    for t in range(n_tracks):
        if cnt[t, 0] == 0:
            continue
        k_n = count[t]
        cnt[t, 5] = k_n
        if k_n > 0:
            rc = rm + ds[t] / k_n
            hjt = np.ascontiguousarray(hj[t].T)
            s = hj[t] @ ps[t] @ hjt + rc
            gain = ps[t] @ hjt @ np.linalg.inv(s)
            xs[t] = xs[t] + gain @ mean_y[t]
            ps[t] = (eye - gain @ hj[t]) @ ps[t]
            ps[t] = 0.5 * (ps[t] + np.ascontiguousarray(ps[t].T))
            zs[t] = zsum[t] / k_n
            # group dispersion: forget towards this frame's spread, within a factor 4 of a person's
            _initial_dispersion(h[t, 0], dims, fp, dinit)
            if k_n >= 3:
                alpha = fp[_F_FORGET]
                for a in range(m):
                    for b in range(m):
                        ds[t, a, b] = (1.0 - alpha) * ds[t, a, b] + alpha * spread[t, a, b] / k_n
            for a in range(m):
                lo = 0.25 * dinit[a, a]
                hi = 4.0 * dinit[a, a]
                if ds[t, a, a] < lo:
                    ds[t, a, a] = lo
                elif ds[t, a, a] > hi:
                    ds[t, a, a] = hi
        else:
            for a in range(dims, n):
                xs[t, a] *= fp[_F_DECAY]
    # 4. states
    for t in range(n_tracks):
        if cnt[t, 0] == 0:
            continue
        k_n = count[t]
        if cnt[t, 0] == 1:  # detect
            if k_n > 0:
                cnt[t, 1] += 1
                cnt[t, 2] = 0
                if cnt[t, 1] >= ip[_I_DET2ACT]:
                    cnt[t, 0] = 2
            else:
                cnt[t, 2] += 1
                if cnt[t, 2] >= ip[_I_DET2FREE]:
                    cnt[t, 0] = 0
            continue
        if moving[t] > 0:
            cnt[t, 2] = 0
            cnt[t, 3] = 0
        elif k_n > 0:
            cnt[t, 2] = 0
            cnt[t, 3] += 1
            if cnt[t, 3] >= ip[_I_STAT2FREE]:
                cnt[t, 0] = 0
        else:
            cnt[t, 2] += 1
            z_t = xs[t, 2] if dims == 3 else 0.0
            if not _in_boxes(xs[t, 0], xs[t, 1], z_t, boundary, dims):
                limit = ip[_I_EXIT2FREE]
            elif _in_boxes(xs[t, 0], xs[t, 1], z_t, static_boxes, dims):
                limit = ip[_I_STAT2FREE]
            else:
                limit = ip[_I_ACT2FREE]
            if cnt[t, 2] >= limit:
                cnt[t, 0] = 0
    # points of freed tracks go back to "not associated"
    for i in range(n_pts):
        if assign[i] < 250 and cnt[slot_of[assign[i]], 0] == 0:
            assign[i] = 255
    # 5. allocate from the moving points no track took, strongest seed first
    order = np.argsort(-psnr)
    taken = np.zeros(n_pts, np.bool_)
    members = np.zeros(n_pts, np.int64)
    for j in range(n_pts):
        s_i = order[j]
        if not usable[s_i] or taken[s_i] or assign[s_i] != 255 or abs(pv[s_i]) < fp[_F_STATIC_V]:
            continue
        n_mem = 0
        cx = 0.0
        cy = 0.0
        cz = 0.0
        for i in range(n_pts):
            if (not usable[i]) or taken[i] or assign[i] != 255 or abs(pv[i]) < fp[_F_STATIC_V]:
                continue
            dx = px[i] - px[s_i]
            dy = py[i] - py[s_i]
            dz = pz[i] - pz[s_i] if dims == 3 else 0.0
            if dx * dx + dy * dy + dz * dz > fp[_F_ALLOC_DIST] ** 2:
                continue
            if abs(pv[i] - pv[s_i]) > fp[_F_ALLOC_DV]:
                continue
            members[n_mem] = i
            n_mem += 1
        if n_mem < ip[_I_ALLOC_N]:
            continue
        snr_lin = 0.0
        vsum = 0.0
        for k in range(n_mem):
            i = members[k]
            snr_lin += 10.0 ** (psnr[i] / 10.0)
            vsum += pv[i]
            cx += px[i]
            cy += py[i]
            cz += pz[i]
        vmean = vsum / n_mem
        cx /= n_mem
        cy /= n_mem
        cz /= n_mem
        if 10.0 * math.log10(max(snr_lin, 1e-30)) < fp[_F_ALLOC_SNR] or abs(vmean) < fp[_F_ALLOC_V]:
            continue
        crowded = False
        for t in range(n_tracks):
            if cnt[t, 0] > 0 and (xs[t, 0] - cx) ** 2 + (xs[t, 1] - cy) ** 2 < fp[_F_ALLOC_SEP] ** 2:
                crowded = True
        if crowded:
            continue
        for k in range(n_mem):
            taken[members[k]] = True
        slot = -1
        for t in range(n_tracks):
            if cnt[t, 0] == 0:
                slot = t
                break
        if slot < 0:
            refused[0] += 1
            continue
        # a free id, round-robin from the last one given
        alive_ids = np.zeros(250, np.bool_)
        for t in range(n_tracks):
            if cnt[t, 0] > 0:
                alive_ids[cnt[t, 4]] = True
        tid = next_id[0]
        while alive_ids[tid]:
            tid = (tid + 1) % 250
        next_id[0] = (tid + 1) % 250
        xs[slot, :] = 0.0
        xs[slot, 0] = cx
        xs[slot, 1] = cy
        dxs = cx - sensor[0]
        dys = cy - sensor[1]
        dzs = cz - sensor[2] if dims == 3 else 0.0
        rr = max(math.sqrt(dxs * dxs + dys * dys + dzs * dzs), 1e-3)
        xs[slot, dims] = vmean * dxs / rr
        xs[slot, dims + 1] = vmean * dys / rr
        if dims == 3:
            xs[slot, 2] = cz
            xs[slot, 5] = vmean * dzs / rr
        ps[slot, :, :] = 0.0
        for a in range(dims):
            ps[slot, a, a] = fp[_F_INIT_POS] ** 2
            ps[slot, dims + a, dims + a] = fp[_F_INIT_VEL] ** 2
            if ip[_I_CA] == 1:
                ps[slot, 2 * dims + a, 2 * dims + a] = fp[_F_INIT_ACC] ** 2
        _initial_dispersion(rr, dims, fp, dinit)
        ds[slot] = dinit
        cnt[slot, 0] = 1
        cnt[slot, 1] = 1
        cnt[slot, 2] = 0
        cnt[slot, 3] = 0
        cnt[slot, 4] = tid
        cnt[slot, 5] = n_mem
        zs[slot] = cz
        for k in range(n_mem):
            assign[members[k]] = tid
