"""Radar-to-image encoding: the mm-Pose paper's representation and the MARS peer's.

mm-Pose (Sengupta et al.) projects each frame's points onto the
depth-azimuth (XY) and depth-elevation (XZ) planes and turns each plane
into an ``N × N × 3`` image, one pixel per point, with the channels
(depth, azimuth or elevation, normalised power) and zeros where there is
no point. ``N = 16`` holds up to 256 points.

Arrays here are channel-first, as torch wants them: one plane image is
``(3, N, N)`` indexed ``[channel, row, col]``; a frame is
``(2, 3, N, N)`` with branch 0 the XY image (channels depth y, azimuth x,
power) and branch 1 the XZ image (channels depth y, elevation z, power).

Every value of an occupied pixel is normalised to ``[0, 1]`` with bounds
fitted on training data (``(v - low) / (high - low)``, clipped; the number
of clipped values is counted in ``last_stats``).

Where a point goes in the image (``order``) is a choice the paper leaves
open:

``"depth"``
    points sorted by depth, nearest first, filling pixels in row-major
    order (pixel ``k`` is row ``k // N``, column ``k % N``);
``"power"``
    the same, strongest point first;
``"grid"``
    a spatial layout: the pixel's row is the quantised azimuth (or
    elevation) and its column the quantised depth, ``floor(v * N)``; points
    are placed strongest first and a point whose pixel is taken goes to the
    nearest free pixel (Euclidean in pixels, ties by row then column).

A frame with more than ``N²`` points keeps its ``N²`` strongest points
(counted in ``last_stats["n_dropped"]``).

The third channel (``third``) is the paper's normalised power by default.
Data without power (mmPose-NLP: voxelised points, no intensity) can use
instead:

``"constant"``
    1 at every occupied pixel (an occupancy mask; without it a point whose
    depth and azimuth normalise to 0 looks like an empty pixel);
``"density"``
    how many of the frame's points fall in the same cell of an ``N × N``
    grid over the plane (normalised depth × normalised azimuth or
    elevation), divided by a bound fitted on training data; it keeps what
    the projection of a 3-D cloud onto a plane loses, the number of points
    stacked along the dropped axis;
``"cross"``
    the other plane's coordinate: normalised elevation z in the XY image,
    normalised azimuth x in the XZ image, so each image sees all three
    coordinates of its points.

Whatever fills the third channel also ranks the points where ``order``
says "strongest" (``"power"`` order, the ``"grid"`` placement and the
``N²``-point cap).

Two radars (the paper's set-up): R-1's cloud gives the XY image, R-2's
(turned 90° about boresight, points already in world axes) the XZ image.
A single 3-D radar's cloud is projected onto both planes.

The MARS peer (An and Ogras 2021) takes an ``8 × 8 × 5`` map: up to 64
points sorted by x, then y, then z, channels (x, y, z, Doppler, power),
zero padding; here its values are normalised by fitted bounds as well.

Each encoder has ``encode_clouds`` (many frames, :class:`pose.data.Clouds`)
and ``encode_frame`` (one frame's float32 ``(n, 5)`` point arrays: what
``fmcw live`` and ``fmcw bench e2e`` call every frame, one numba call with
the bounds checked once), and the two give the same arrays.

Examples
--------
>>> import numpy as np
>>> depth = np.array([0.5, 0.25], np.float32); other = np.array([0.125, 0.75], np.float32)
>>> power = np.array([1.0, 0.5], np.float32); offsets = np.array([0, 2])
>>> img = plane_images(depth, other, power, offsets, size=4, order="depth")
>>> img.shape, img[0, :, 0, 0].tolist(), img[0, :, 0, 1].tolist()   # nearest point first
((1, 3, 4, 4), [0.25, 0.75, 0.5], [0.5, 0.125, 1.0])
>>> g = plane_images(depth, other, power, offsets, size=4, order="grid")
>>> g[0, 2, 0, 2], g[0, 2, 3, 1]    # row floor(other*4), column floor(depth*4)
(np.float32(1.0), np.float32(0.5))
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numba import njit

from .data.dataset import Clouds, PoseDataset
from .errors import CheckpointError, ParameterError

__all__ = [
    "ORDERS",
    "THIRD_CHANNELS",
    "cell_density",
    "normalise",
    "plane_images",
    "mars_feature_maps",
    "ImageEncoder",
    "MarsEncoder",
    "PointEncoder",
    "point_slots",
    "encoder_from_dict",
]

#: Point orders of :func:`plane_images`.
ORDERS = ("depth", "power", "grid")
#: What fills the third channel of the mm-Pose images (see the module docstring).
THIRD_CHANNELS = ("power", "constant", "density", "cross")

# Column indices of pose.data.CLOUD_COLUMNS
_X, _Y, _Z, _P, _V = range(5)


def normalise(values, low: float, high: float):
    """Map ``values`` to ``[0, 1]`` by ``(v - low) / (high - low)``, clipping.

    Returns
    -------
    normalised : numpy.ndarray
        float32, same shape as ``values``.
    n_clipped : int
        How many values were outside ``[low, high]``.

    Examples
    --------
    >>> v, n = normalise([0.0, 1.0, 3.0], 0.0, 2.0)
    >>> v.tolist(), n
    ([0.0, 0.5, 1.0], 1)
    """
    v = np.asarray(values, dtype=np.float32)
    low = float(low)
    high = float(high)
    if not np.isfinite(low) or not np.isfinite(high) or high < low:
        raise ParameterError(f"bounds ({low}, {high}) must be finite with high >= low")
    span = high - low if high > low else 1.0
    n_clipped = int(np.count_nonzero((v < low) | (v > high)))
    out = np.clip((v - np.float32(low)) / np.float32(span), 0.0, 1.0).astype(np.float32)
    return out, n_clipped


def _rank_within(frame_of_point, key, offsets):
    """Rank of each point within its frame by ``key`` ascending (stable)."""
    order = np.lexsort((key, frame_of_point))
    rank = np.empty(order.size, np.int64)
    rank[order] = np.arange(order.size, dtype=np.int64) - offsets[frame_of_point[order]]
    return rank


def _keep_strongest(power, offsets, capacity):
    """Boolean mask keeping at most ``capacity`` strongest points per frame, and the new offsets."""
    counts = np.diff(offsets)
    if counts.size == 0 or counts.max() <= capacity:
        return None, offsets, 0
    fop = np.repeat(np.arange(counts.size, dtype=np.int64), counts)
    rank = _rank_within(fop, -power, offsets)
    keep = rank < capacity
    new_counts = np.minimum(counts, capacity)
    new_off = np.concatenate([[0], np.cumsum(new_counts)]).astype(np.int64)
    return keep, new_off, int(np.count_nonzero(~keep))


@lru_cache(maxsize=8)
def _ring_offsets(size):
    """Pixel steps ``(dr, dc)`` int64, nearest first (Euclidean, ties by row then column): the grid order's
    search for a free pixel. Cached per size (read-only arrays)."""
    d = np.arange(-(size - 1), size)
    dr, dc = np.meshgrid(d, d, indexing="ij")
    dr = dr.ravel()
    dc = dc.ravel()
    order = np.lexsort((dc, dr, dr * dr + dc * dc))
    dr, dc = dr[order].astype(np.int64), dc[order].astype(np.int64)
    dr.flags.writeable = dc.flags.writeable = False
    return dr, dc


@njit(cache=True)
def _grid_cell(other, depth, size, ring_dr, ring_dc, occupied):
    """The grid order's pixel for a point at normalised ``(other, depth)``: its own cell, else the nearest
    free one on the rings (:func:`_ring_offsets`), marked occupied; ``row * size + col``, or -1 when none."""
    r0 = min(int(other * size), size - 1)
    c0 = min(int(depth * size), size - 1)
    for k in range(ring_dr.size):
        r = r0 + ring_dr[k]
        c = c0 + ring_dc[k]
        if r >= 0 and r < size and c >= 0 and c < size and not occupied[r, c]:
            occupied[r, c] = True
            return r * size + c
    return -1


@njit(cache=True)
def _grid_place(depth, other, power, offsets, size, ring_dr, ring_dc, out):
    n_frames = offsets.size - 1
    occupied = np.zeros((size, size), np.bool_)
    for f in range(n_frames):
        occupied[:, :] = False
        s = offsets[f]
        e = offsets[f + 1]
        order = np.argsort(-power[s:e], kind="mergesort")
        for t in range(order.size):
            i = s + order[t]
            cell = _grid_cell(other[i], depth[i], size, ring_dr, ring_dc, occupied)
            if cell >= 0:
                r, c = cell // size, cell % size
                out[f, 0, r, c] = depth[i]
                out[f, 1, r, c] = other[i]
                out[f, 2, r, c] = power[i]


#: Point-set feature columns (:class:`PointEncoder`): the R-2 flag and the filled-slot flag (the last).
_RADAR_FEATURE, _VALID_FEATURE = 5, 6

#: Codes of :data:`ORDERS` in the numba kernels.
_ORDER_CODE = {"depth": 0, "power": 1, "grid": 2}


@njit(cache=True)
def _image_frame(pts, s, n, col_other, col_third, lo, hi, span, size, order, ring_dr, ring_dc, out, f, branch,
                 clipped):
    """Points ``pts[s:s + n]`` of frame ``f`` into ``out[f, branch]`` (one plane image), in one pass.

    The same arithmetic as :func:`normalise` and :func:`plane_images` (float32, clipped to [0, 1], stable
    sorts): ``lo``, ``hi``, ``span`` are float32 ``(3,)`` bounds of depth, the other axis and the third
    channel; ``col_third`` < 0 puts 1 in the third channel (``third="constant"``); ``order`` is
    :data:`_ORDER_CODE`; ``clipped`` int64 ``(3,)`` counts the values outside their bounds.
    """
    if n == 0:
        return
    cap = size * size
    d = np.empty(n, np.float32)
    o = np.empty(n, np.float32)
    p = np.empty(n, np.float32)
    for i in range(n):
        for k, col in ((0, 1), (1, col_other), (2, col_third)):
            if col < 0:
                p[i] = 1.0
                continue
            v = pts[s + i, col]
            if v < lo[k] or v > hi[k]:
                clipped[k] += 1
            x = (v - lo[k]) / span[k]
            x = np.float32(0.0) if x < 0.0 else (np.float32(1.0) if x > 1.0 else x)
            if k == 0:
                d[i] = x
            elif k == 1:
                o[i] = x
            else:
                p[i] = x
    if n > cap:  # the strongest cap points, in their own order
        sel = np.sort(np.argsort(-p, kind="mergesort")[:cap])
    else:
        sel = np.arange(n)
    key = np.empty(sel.size, np.float32)
    for j in range(sel.size):
        key[j] = d[sel[j]] if order == 0 else -p[sel[j]]
    rank = np.argsort(key, kind="mergesort")
    if order == 2:  # grid: strongest first, each at its (other, depth) cell or the nearest free pixel
        occupied = np.zeros((size, size), np.bool_)
        for t in range(sel.size):
            i = sel[rank[t]]
            cell = _grid_cell(o[i], d[i], size, ring_dr, ring_dc, occupied)
            if cell >= 0:
                r, c = cell // size, cell % size
                out[f, branch, 0, r, c] = d[i]
                out[f, branch, 1, r, c] = o[i]
                out[f, branch, 2, r, c] = p[i]
        return
    for t in range(sel.size):
        i = sel[rank[t]]
        r = t // size
        c = t - r * size
        out[f, branch, 0, r, c] = d[i]
        out[f, branch, 1, r, c] = o[i]
        out[f, branch, 2, r, c] = p[i]


@njit(cache=True)
def _encode_branch(pts, offsets, col_other, col_third, lo, hi, span, size, order, ring_dr, ring_dc, out, branch,
                   clipped):
    """One branch of :meth:`ImageEncoder.encode_clouds` for every frame (:func:`_image_frame` each)."""
    for f in range(offsets.size - 1):
        s = offsets[f]
        _image_frame(pts, s, offsets[f + 1] - s, col_other, col_third, lo, hi, span, size, order, ring_dr, ring_dc,
                     out, f, branch, clipped)


@njit(cache=True)
def _encode_frame_images(p_xy, p_xz, cols, bounds, size, order, ring_dr, ring_dc, out, clipped):
    """Both images of one frame (:meth:`ImageEncoder.encode_frame`): ``cols`` int64 ``(2, 2)`` (other axis,
    third channel) and ``bounds`` float32 ``(2, 3, 3)`` (lo, hi, span of depth, other, third) per branch;
    ``clipped`` int64 ``(2, 3)``."""
    for branch in range(2):
        pts = p_xy if branch == 0 else p_xz
        _image_frame(pts, 0, pts.shape[0], cols[branch, 0], cols[branch, 1], bounds[branch, 0], bounds[branch, 1],
                     bounds[branch, 2], size, order, ring_dr, ring_dc, out, 0, branch, clipped[branch])


@njit(cache=True)
def _encode_frame_points(p_a, p_b, two, centre, scale, bounds, out, clipped):
    """The point-set features of one frame (:meth:`PointEncoder.encode_frame`) into ``out[0]``.

    The frame's points are ``p_a``'s, then ``p_b``'s when ``two`` (radar flag 1); ``centre`` float32 ``(3,)``,
    ``scale`` float32 ``(1,)``, ``bounds`` float32 ``(2, 3)`` (lo, hi, span of velocity and power);
    ``clipped`` int64 ``(2,)``. Kept points as :func:`point_slots`; returns how many were kept.
    """
    n_a = p_a.shape[0]
    n = n_a + (p_b.shape[0] if two else 0)
    cap = out.shape[1]
    kept = 0
    for rank in range(n):
        pts = p_a if rank < n_a else p_b
        i = rank if rank < n_a else rank - n_a
        slot = rank
        keep = True
        if n > cap:
            slot = (rank * cap) // n
            keep = rank == (slot * n + cap - 1) // cap
        for k, col in ((0, 4), (1, 3)):  # velocity, power (pose.data.CLOUD_COLUMNS)
            v = pts[i, col]
            if v < bounds[k, 0] or v > bounds[k, 1]:
                clipped[k] += 1
            if keep:
                x = (v - bounds[k, 0]) / bounds[k, 2]
                out[0, slot, 3 + k] = np.float32(0.0) if x < 0.0 else (np.float32(1.0) if x > 1.0 else x)
        if keep:
            for j in range(3):
                out[0, slot, j] = (pts[i, j] - centre[j]) / scale[0]
            out[0, slot, _RADAR_FEATURE] = np.float32(0.0) if rank < n_a else np.float32(1.0)
            out[0, slot, _VALID_FEATURE] = 1.0
            kept += 1
    return kept


def _frame_points(points) -> np.ndarray:
    """One frame's points as the kernels read them: float32 C-contiguous ``(n, 5)`` (pose.data.CLOUD_COLUMNS);
    an empty input of any shape (``[]``) is no point."""
    p = points
    if type(p) is not np.ndarray or p.dtype != np.float32 or not p.flags.c_contiguous:
        p = np.ascontiguousarray(p, dtype=np.float32)
    if p.size == 0:
        return p.reshape(0, 5)
    if p.ndim != 2 or p.shape[1] != 5:
        raise ParameterError(f"a frame's points must have shape (n_points, 5) with columns (x, y, z, power, "
                             f"velocity), got {p.shape}")
    return p


def _kept_plan(encoder, settings: tuple, build):
    """``encoder``'s kernel constants for ``settings`` and its current bounds: the ones kept in ``encoder._plan``
    while neither changed, else ``build()``'s, kept with a copy of the bounds (changed in place, they are seen)."""
    kept = encoder._plan
    if kept is not None and kept[0] == settings and kept[1] == encoder.bounds:
        return kept[2]
    plan = build()
    encoder._plan = (settings, None if encoder.bounds is None else dict(encoder.bounds), plan)
    return plan


def _bounds32(bounds, keys):
    """float32 ``(3, 3)``: rows lo, hi, span of the ``bounds`` ``keys`` (None: 0, 0, 1), as :func:`normalise`
    takes them (span 1 where high == low); refuses bounds that :func:`normalise` refuses."""
    b = np.zeros((3, len(keys)), np.float32)
    b[2] = 1.0
    for k, key in enumerate(keys):
        if key is None:
            continue
        low, high = (float(v) for v in bounds[key])
        if not np.isfinite(low) or not np.isfinite(high) or high < low:
            raise ParameterError(f"bounds ({low}, {high}) must be finite with high >= low")
        b[0, k], b[1, k], b[2, k] = low, high, (high - low if high > low else 1.0)
    return b


def plane_images(depth, other, power, offsets, *, size: int = 16, order: str = "depth", out=None):
    """Images of one plane for many frames, from already normalised values.

    Parameters
    ----------
    depth, other, power : numpy.ndarray
        float32 ``(n_points,)`` in ``[0, 1]``: normalised depth, azimuth (or
        elevation) and power of every point, frames one after the other.
    offsets : numpy.ndarray
        int64 ``(n_frames + 1,)``, frame ``k`` owns points ``offsets[k]:offsets[k+1]``.
    size : int
        Image side ``N`` (at most ``N²`` points a frame are kept, the strongest).
    order : {"depth", "power", "grid"}
        Where points go, see the module docstring.
    out : numpy.ndarray, optional
        float32 ``(n_frames, 3, N, N)`` to fill (it is zeroed first).

    Returns
    -------
    numpy.ndarray
        float32 ``(n_frames, 3, N, N)``; channels (depth, other, power).
    """
    if order not in ORDERS:
        raise ParameterError(f"order = {order!r} is unknown; allowed: {ORDERS}")
    size = int(size)
    if not 1 <= size <= 256:
        raise ParameterError(f"size = {size} is outside the allowed range [1, 256]")
    depth = np.ascontiguousarray(depth, dtype=np.float32).reshape(-1)
    other = np.ascontiguousarray(other, dtype=np.float32).reshape(-1)
    power = np.ascontiguousarray(power, dtype=np.float32).reshape(-1)
    offsets = np.ascontiguousarray(offsets, dtype=np.int64).reshape(-1)
    if not (depth.size == other.size == power.size == offsets[-1]):
        raise ParameterError(
            f"depth, other and power must all have offsets[-1] = {offsets[-1]} points, "
            f"got {depth.size}, {other.size}, {power.size}"
        )
    n_frames = offsets.size - 1
    if out is None:
        out = np.zeros((n_frames, 3, size, size), np.float32)
    else:
        if out.shape != (n_frames, 3, size, size) or out.dtype != np.float32:
            raise ParameterError(f"out must be float32 {(n_frames, 3, size, size)}, got {out.dtype} {out.shape}")
        out[...] = 0.0
    keep, offsets, _ = _keep_strongest(power, offsets, size * size)
    if keep is not None:
        depth, other, power = depth[keep], other[keep], power[keep]
    if depth.size == 0:
        return out
    if order == "grid":
        dr, dc = _ring_offsets(size)
        _grid_place(depth, other, power, offsets, size, dr, dc, out)
        return out
    fop = np.repeat(np.arange(n_frames, dtype=np.int64), np.diff(offsets))
    key = depth if order == "depth" else -power
    rank = _rank_within(fop, key, offsets)
    rows, cols = rank // size, rank % size
    out[fop, 0, rows, cols] = depth
    out[fop, 1, rows, cols] = other
    out[fop, 2, rows, cols] = power
    return out


def mars_feature_maps(features, offsets, *, grid: int = 8, out=None):
    """MARS feature maps: up to ``grid²`` points sorted by x, y, z, zero padded.

    Parameters
    ----------
    features : numpy.ndarray
        float32 ``(n_points, 5)``: normalised x, y, z, Doppler and power;
        frames one after the other.
    offsets : numpy.ndarray
        int64 ``(n_frames + 1,)``.
    grid : int
        Map side (8 in MARS, for 64 points). Frames with more points keep the strongest.

    Returns
    -------
    numpy.ndarray
        float32 ``(n_frames, 5, grid, grid)``; point ``k`` of the sorted
        frame is pixel ``(k // grid, k % grid)``.
    """
    feats = np.ascontiguousarray(features, dtype=np.float32)
    offsets = np.ascontiguousarray(offsets, dtype=np.int64).reshape(-1)
    if feats.ndim != 2 or feats.shape[0] != offsets[-1]:
        raise ParameterError(f"features must be (offsets[-1] = {offsets[-1]}, C), got {feats.shape}")
    n_frames = offsets.size - 1
    c = feats.shape[1]
    if out is None:
        out = np.zeros((n_frames, c, grid, grid), np.float32)
    else:
        out[...] = 0.0
    keep, offsets, _ = _keep_strongest(feats[:, -1], offsets, grid * grid)
    if keep is not None:
        feats = feats[keep]
    if feats.shape[0] == 0:
        return out
    fop = np.repeat(np.arange(n_frames, dtype=np.int64), np.diff(offsets))
    order = np.lexsort((feats[:, 2], feats[:, 1], feats[:, 0], fop))
    rank = np.empty(order.size, np.int64)
    rank[order] = np.arange(order.size, dtype=np.int64) - offsets[fop[order]]
    out[fop, :, rank // grid, rank % grid] = feats
    return out


def cell_density(depth, other, offsets, size: int = 16):
    """Points of the same frame in each point's cell of a ``size × size`` plane grid.

    Parameters
    ----------
    depth, other : numpy.ndarray
        float32 ``(n_points,)`` normalised to ``[0, 1]``.
    offsets : numpy.ndarray
        int64 ``(n_frames + 1,)``.
    size : int
        Cells per side; the cell of a value ``v`` is ``min(floor(v * size), size - 1)``.

    Returns
    -------
    numpy.ndarray
        float32 ``(n_points,)``: for every point, how many points of its
        frame share its cell (itself included, so at least 1).

    Examples
    --------
    >>> cell_density(np.array([0.1, 0.12, 0.9]), np.array([0.5, 0.52, 0.5]), np.array([0, 3]), 4).tolist()
    [2.0, 2.0, 1.0]
    """
    depth = np.asarray(depth, dtype=np.float32).reshape(-1)
    other = np.asarray(other, dtype=np.float32).reshape(-1)
    offsets = np.asarray(offsets, dtype=np.int64).reshape(-1)
    if depth.size == 0:
        return np.zeros(0, np.float32)
    size = int(size)
    col = np.minimum((depth * size).astype(np.int64), size - 1).clip(0)
    row = np.minimum((other * size).astype(np.int64), size - 1).clip(0)
    fop = np.repeat(np.arange(offsets.size - 1, dtype=np.int64), np.diff(offsets))
    key = (fop * size + row) * size + col
    _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
    return counts[inverse.reshape(-1)].astype(np.float32)


def _fit_bounds(values, quantiles):
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (0.0, 1.0)
    lo, hi = np.quantile(v, quantiles)
    lo, hi = float(lo), float(hi)
    if hi <= lo:
        hi = lo + 1.0
    return (lo, hi)


def _check_quantiles(quantiles):
    q = tuple(float(x) for x in quantiles)
    if len(q) != 2 or not 0.0 <= q[0] < q[1] <= 1.0:
        raise ParameterError(f"quantiles = {quantiles!r} must be (low, high) with 0 <= low < high <= 1")
    return q


def _merge_frames(a: Clouds, b: Clouds) -> Clouds:
    """Per frame, the points of ``a`` then those of ``b``."""
    fa, fb = a.frame_of_point, b.frame_of_point
    frame = np.concatenate([fa, fb])
    pts = np.concatenate([a.points, b.points])
    order = np.argsort(frame, kind="stable")
    counts = a.counts + b.counts
    return Clouds(pts[order], np.concatenate([[0], np.cumsum(counts)]))


@dataclass
class ImageEncoder:
    """The mm-Pose encoder with its normalisation bounds (no torch inside).

    Parameters
    ----------
    size : int
        Image side ``N`` (16 in the paper: up to 256 points).
    order : {"depth", "power", "grid"}
        Point order within the image, see the module docstring.
    bounds : dict, optional
        ``{"depth_m", "lateral_m", "elevation_m", "power_xy_db", "power_xz_db"}``
        → ``(low, high)`` (plus ``"density_xy"``, ``"density_xz"`` for
        ``third="density"``); fitted by :meth:`fit` when None.
    third : {"power", "constant", "density", "cross"}
        What fills the third channel (default the paper's power), see the
        module docstring.

    Examples
    --------
    >>> import numpy as np
    >>> from pose.data import Clouds, PoseDataset
    >>> pts = np.array([[0.1, 2.0, 0.5, 10.0, 0.0], [-0.2, 2.5, 1.0, 20.0, 0.0]], np.float32)
    >>> ds = PoseDataset(Clouds(pts, [0, 2]), np.zeros((1, 25, 3), np.float32))
    >>> enc = ImageEncoder(order="power").fit(ds)
    >>> x = enc.encode(ds)
    >>> x.shape, x[0, 0, :, 0, 0].tolist()   # strongest point first: depth 1, azimuth 0, power 1
    ((1, 2, 3, 16, 16), [1.0, 0.0, 1.0])
    """

    size: int = 16
    order: str = "depth"
    bounds: dict | None = None
    last_stats: dict = field(default_factory=dict, repr=False, compare=False)
    third: str = "power"
    _plan: tuple | None = field(default=None, init=False, repr=False, compare=False)

    kind = "mmpose-image"

    def __post_init__(self):
        if self.order not in ORDERS:
            raise ParameterError(f"order = {self.order!r} is unknown; allowed: {ORDERS}")
        if self.third not in THIRD_CHANNELS:
            raise ParameterError(f"third = {self.third!r} is unknown; allowed: {THIRD_CHANNELS}")
        self.size = int(self.size)
        if not 1 <= self.size <= 256:
            raise ParameterError(f"size = {self.size} is outside the allowed range [1, 256]")

    @property
    def input_shape(self) -> tuple:
        """Shape of one encoded frame: ``(2, 3, N, N)``."""
        return (2, 3, self.size, self.size)

    @property
    def capacity(self) -> int:
        return self.size * self.size

    def fit(self, dataset: PoseDataset, quantiles=(0.0, 1.0)) -> "ImageEncoder":
        """Fit the bounds on (training) data; ``quantiles`` (0, 1) means min and max."""
        q = _check_quantiles(quantiles)
        xy, xz = dataset.cloud_xy.points, dataset.cloud_xz.points
        self.bounds = {
            "depth_m": _fit_bounds(np.concatenate([xy[:, _Y], xz[:, _Y]]), q),
            "lateral_m": _fit_bounds(xy[:, _X], q),
            "elevation_m": _fit_bounds(xz[:, _Z], q),
            "power_xy_db": _fit_bounds(xy[:, _P], q),
            "power_xz_db": _fit_bounds(xz[:, _P], q),
        }
        if self.third == "density":
            b = self.bounds
            for key, cloud, col, okey in (("density_xy", dataset.cloud_xy, _X, "lateral_m"),
                                          ("density_xz", dataset.cloud_xz, _Z, "elevation_m")):
                d, _ = normalise(cloud.points[:, _Y], *b["depth_m"])
                o, _ = normalise(cloud.points[:, col], *b[okey])
                counts = cell_density(d, o, cloud.offsets, self.size)
                # low bound 0, so that a lone point (density 1) differs from an empty pixel
                b[key] = (0.0, _fit_bounds(counts, q)[1] if counts.size else 1.0)
        return self

    def _third_channel(self, branch, cloud, d, o):
        """Third-channel values of a branch's points (already-normalised depth ``d``, other ``o``)."""
        b = self.bounds
        if self.third == "power":
            return normalise(cloud.points[:, _P], *b["power_xy_db" if branch == 0 else "power_xz_db"])
        if self.third == "constant":
            return np.ones(cloud.points.shape[0], np.float32), 0
        if self.third == "cross":
            if branch == 0:
                return normalise(cloud.points[:, _Z], *b["elevation_m"])
            return normalise(cloud.points[:, _X], *b["lateral_m"])
        key = "density_xy" if branch == 0 else "density_xz"
        if key not in b:
            raise ParameterError(f"third = 'density' needs bounds[{key!r}]: call fit(training_data) first")
        return normalise(cell_density(d, o, cloud.offsets, self.size), *b[key])

    def _need_bounds(self):
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")

    def encode(self, dataset: PoseDataset) -> np.ndarray:
        """Encode every frame: float32 ``(n_frames, 2, 3, N, N)``."""
        return self.encode_clouds(dataset.cloud_xy, dataset.cloud_xz)

    def encode_clouds(self, cloud_xy: Clouds, cloud_xz: Clouds | None = None) -> np.ndarray:
        """Encode from the XY cloud and the XZ cloud (same as XY for a single 3-D radar)."""
        self._need_bounds()
        if cloud_xz is None:
            cloud_xz = cloud_xy
        if len(cloud_xy) != len(cloud_xz):
            raise ParameterError(f"cloud_xy has {len(cloud_xy)} frames but cloud_xz has {len(cloud_xz)}")
        b = self.bounds
        out = np.zeros((len(cloud_xy), 2, 3, self.size, self.size), np.float32)
        plan = self._kernel_plan()
        if plan is not None:
            return self._encode_fast(cloud_xy, cloud_xz, out, plan)
        stats = {"n_points": int(cloud_xy.points.shape[0] + cloud_xz.points.shape[0]), "n_clipped": {}, "n_dropped": 0}
        for branch, (cloud, col, key, pkey) in enumerate(
            ((cloud_xy, _X, "lateral_m", "power_xy_db"), (cloud_xz, _Z, "elevation_m", "power_xz_db"))
        ):
            d, n_d = normalise(cloud.points[:, _Y], *b["depth_m"])
            o, n_o = normalise(cloud.points[:, col], *b[key])
            p, n_p = self._third_channel(branch, cloud, d, o)
            img = plane_images(d, o, p, cloud.offsets, size=self.size, order=self.order)
            out[:, branch] = img
            clipped = stats["n_clipped"]
            clipped["depth_m"] = clipped.get("depth_m", 0) + n_d
            clipped[key] = n_o
            if self.third in ("power", "density"):  # cross values are counted under their own axes
                clipped[pkey if self.third == "power" else f"density_{'xy' if branch == 0 else 'xz'}"] = n_p
            stats["n_dropped"] += int(np.maximum(cloud.counts - self.capacity, 0).sum())
        self.last_stats = stats
        return out

    def encode_frame(self, points_xy, points_xz=None) -> np.ndarray:
        """Encode one frame: float32 ``(1, 2, 3, N, N)``, the same as :meth:`encode_clouds` of one-frame clouds.

        What the live loop runs every frame: ``points_xy``, ``points_xz`` are float32 ``(n, 5)`` arrays
        (:data:`pose.data.CLOUD_COLUMNS`; ``points_xz`` None: the XY cloud for both images), encoded in one
        numba call with the bounds checked once (:meth:`_kernel_plan`), not per frame. ``last_stats`` as
        :meth:`encode_clouds` gives them.
        """
        p1 = _frame_points(points_xy)
        p2 = p1 if points_xz is None else _frame_points(points_xz)
        plan = self._kernel_plan()
        if plan is None:  # third="density": the numpy steps
            return self.encode_clouds(Clouds(p1, np.array([0, p1.shape[0]])), Clouds(p2, np.array([0, p2.shape[0]])))
        size = self.size
        out = np.zeros((1, 2, 3, size, size), np.float32)
        clipped = np.zeros((2, 3), np.int64)
        _encode_frame_images(p1, p2, plan["cols"], plan["bounds"], size, plan["order"], plan["ring_dr"],
                             plan["ring_dc"], out, clipped)
        n1, n2 = p1.shape[0], p2.shape[0]
        (d1, o1, t1), (d2, o2, t2) = clipped.tolist()
        n_clipped = {"depth_m": d1 + d2, "lateral_m": o1, "elevation_m": o2}
        if self.third == "power":  # cross values are counted under their own axes
            n_clipped["power_xy_db"], n_clipped["power_xz_db"] = t1, t2
        cap = size * size
        self.last_stats = {"n_points": n1 + n2, "n_clipped": n_clipped,
                           "n_dropped": (n1 - cap if n1 > cap else 0) + (n2 - cap if n2 > cap else 0)}
        return out

    def _kernel_plan(self):
        """The numba kernels' constants, made once per (size, order, third, bounds) and kept; None for
        ``third="density"`` (the numpy steps).

        ``{"cols": int64 (2, 2) other-axis and third-channel columns per branch (-1: constant 1),
        "bounds": float32 (2, 3, 3) lo, hi, span of (depth, other, third) per branch, "order": code,
        "ring_dr", "ring_dc": the grid order's search steps}``.
        """
        return _kept_plan(self, (self.size, self.order, self.third), self._build_plan)

    def _build_plan(self):
        self._need_bounds()
        if self.third == "density":
            plan = None
        else:
            third_col = {"power": (_P, _P), "cross": (_Z, _X), "constant": (-1, -1)}[self.third]
            third_key = {"power": ("power_xy_db", "power_xz_db"), "cross": ("elevation_m", "lateral_m"),
                         "constant": (None, None)}[self.third]
            bounds = np.stack([_bounds32(self.bounds, ("depth_m", key_other, third_key[branch]))
                               for branch, key_other in enumerate(("lateral_m", "elevation_m"))])
            ring_dr, ring_dc = _ring_offsets(self.size)
            plan = {"cols": np.array([[_X, third_col[0]], [_Z, third_col[1]]], np.int64), "bounds": bounds,
                    "order": _ORDER_CODE[self.order], "ring_dr": ring_dr, "ring_dc": ring_dc,
                    "third_keys": third_key}
        return plan

    def _encode_fast(self, cloud_xy, cloud_xz, out, plan):
        """:meth:`encode_clouds` with a third channel power, constant or cross: one numba pass per branch,
        equal to the numpy steps."""
        stats = {"n_points": int(cloud_xy.points.shape[0] + cloud_xz.points.shape[0]), "n_clipped": {},
                 "n_dropped": 0}
        clipped = stats["n_clipped"]
        for branch, (cloud, key) in enumerate(((cloud_xy, "lateral_m"), (cloud_xz, "elevation_m"))):
            lo, hi, span = plan["bounds"][branch]
            n = np.zeros(3, np.int64)
            _encode_branch(cloud.points, cloud.offsets, plan["cols"][branch, 0], plan["cols"][branch, 1], lo, hi,
                           span, self.size, plan["order"], plan["ring_dr"], plan["ring_dc"], out, branch, n)
            clipped["depth_m"] = clipped.get("depth_m", 0) + int(n[0])
            clipped[key] = int(n[1])
            if self.third == "power":  # cross values are counted under their own axes
                clipped[plan["third_keys"][branch]] = int(n[2])
            counts = cloud.offsets[1:] - cloud.offsets[:-1]
            stats["n_dropped"] += int(np.maximum(counts - self.capacity, 0).sum())
        self.last_stats = stats
        return out

    def to_dict(self) -> dict:
        """Plain data (for a ``weights_only`` checkpoint)."""
        self._need_bounds()
        return {
            "kind": self.kind,
            "size": self.size,
            "order": self.order,
            "third": self.third,
            "bounds": {k: [float(v[0]), float(v[1])] for k, v in self.bounds.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ImageEncoder":
        return cls(size=int(d["size"]), order=str(d["order"]), bounds={k: tuple(v) for k, v in d["bounds"].items()},
                   third=str(d.get("third", "power")))


@dataclass
class MarsEncoder:
    """The MARS peer's input: ``(5, 8, 8)`` maps of up to 64 points sorted by x, y, z.

    Channels (x, y, z, Doppler, power), each normalised by bounds fitted on
    training data. For two-radar data the two clouds are merged (R-1's
    points carry z = 0 and R-2's x = 0, as their radars do not measure them).
    """

    grid: int = 8
    bounds: dict | None = None
    last_stats: dict = field(default_factory=dict, repr=False, compare=False)

    kind = "mars-map"
    _KEYS = ("x_m", "y_m", "z_m", "velocity_mps", "power_db")
    _COLS = (_X, _Y, _Z, _V, _P)

    def __post_init__(self):
        self.grid = int(self.grid)
        if not 1 <= self.grid <= 64:
            raise ParameterError(f"grid = {self.grid} is outside the allowed range [1, 64]")

    @property
    def input_shape(self) -> tuple:
        return (5, self.grid, self.grid)

    def _cloud(self, dataset: PoseDataset) -> Clouds:
        if dataset.clouds_xz is None:
            return dataset.clouds
        return _merge_frames(dataset.clouds, dataset.clouds_xz)

    def fit(self, dataset: PoseDataset, quantiles=(0.0, 1.0)) -> "MarsEncoder":
        q = _check_quantiles(quantiles)
        pts = self._cloud(dataset).points
        self.bounds = {k: _fit_bounds(pts[:, c], q) for k, c in zip(self._KEYS, self._COLS)}
        return self

    def encode(self, dataset: PoseDataset) -> np.ndarray:
        return self.encode_clouds(self._cloud(dataset))

    def encode_clouds(self, cloud: Clouds, cloud_xz: Clouds | None = None) -> np.ndarray:
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")
        if cloud_xz is not None:
            cloud = _merge_frames(cloud, cloud_xz)
        feats = np.empty((cloud.points.shape[0], 5), np.float32)
        clipped = {}
        for j, (k, c) in enumerate(zip(self._KEYS, self._COLS)):
            feats[:, j], clipped[k] = normalise(cloud.points[:, c], *self.bounds[k])
        out = mars_feature_maps(feats, cloud.offsets, grid=self.grid)
        self.last_stats = {
            "n_points": int(cloud.points.shape[0]),
            "n_clipped": clipped,
            "n_dropped": int(np.maximum(cloud.counts - self.grid * self.grid, 0).sum()),
        }
        return out

    def encode_frame(self, points, points_xz=None) -> np.ndarray:
        """Encode one frame's float32 ``(n, 5)`` points (and R-2's): :meth:`encode_clouds` of one-frame clouds."""
        one = [_frame_points(p) for p in (points, points_xz) if p is not None]
        clouds = [Clouds(p, np.array([0, p.shape[0]])) for p in one]
        return self.encode_clouds(*clouds)

    def to_dict(self) -> dict:
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")
        return {
            "kind": self.kind,
            "grid": self.grid,
            "bounds": {k: [float(v[0]), float(v[1])] for k, v in self.bounds.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "MarsEncoder":
        return cls(grid=int(d["grid"]), bounds={k: tuple(v) for k, v in d["bounds"].items()})


def point_slots(offsets, capacity: int):
    """``(keep, frame, slot)`` for the points of frames ``offsets``: at most ``capacity`` a frame.

    A frame with more points keeps ``capacity`` of them evenly spaced in its
    stored order (ranks ``ceil(k * count / capacity)``), so the choice is
    the same on every run. ``keep`` is a boolean mask over all points;
    ``frame`` and ``slot`` give each kept point's place.

    Examples
    --------
    >>> keep, frame, slot = point_slots([0, 2, 7], 3)
    >>> keep.astype(int).tolist(), frame.tolist(), slot.tolist()
    ([1, 1, 1, 0, 1, 0, 1], [0, 0, 1, 1, 1], [0, 1, 0, 1, 2])
    """
    off = np.asarray(offsets, np.int64)
    counts = np.diff(off)
    frame_of_point = np.repeat(np.arange(counts.size), counts)
    rank = np.arange(off[-1] if off.size else 0) - off[:-1][frame_of_point]
    c = counts[frame_of_point]
    over = c > capacity
    slot = np.where(over, (rank * capacity) // np.maximum(c, 1), rank)
    # over capacity: the first point of each slot, rank ceil(slot * count / capacity), holds it
    keep = ~over | (rank == (slot * c + capacity - 1) // capacity)
    return keep, frame_of_point[keep], slot[keep]


@dataclass
class PointEncoder:
    """The point-set model's input: up to ``max_points`` points a frame, ``(max_points, 7)`` features each.

    Features of a point: x, y and z minus the centre of the training points'
    box, divided by one scale for all three (half the box's largest side),
    so that a rotation about the vertical stays a rotation; velocity and
    power normalised to [0, 1] by their training bounds; 1 for a point of
    R-2 (two-radar data), else 0; and 1 (an empty slot is all zeros, its
    last feature 0). A frame with more than ``max_points`` points keeps
    evenly spaced ones (:func:`point_slots`).
    """

    max_points: int = 64
    bounds: dict | None = None
    last_stats: dict = field(default_factory=dict, repr=False, compare=False)
    _plan: tuple | None = field(default=None, init=False, repr=False, compare=False)

    kind = "point-set"
    N_FEATURES = 7
    #: Feature columns: 1 for a point of R-2, and 1 for a filled slot (0 in an empty one).
    RADAR_FEATURE, VALID_FEATURE = _RADAR_FEATURE, _VALID_FEATURE
    _KEYS = ("x_m", "y_m", "z_m", "velocity_mps", "power_db")

    def __post_init__(self):
        self.max_points = int(self.max_points)
        if not 1 <= self.max_points <= 1024:
            raise ParameterError(f"max_points = {self.max_points} is outside the allowed range [1, 1024]")

    @property
    def input_shape(self) -> tuple:
        return (self.max_points, self.N_FEATURES)

    def fit(self, dataset: PoseDataset, quantiles=(0.0, 1.0)) -> "PointEncoder":
        q = _check_quantiles(quantiles)
        pts = dataset.clouds.points if dataset.clouds_xz is None else \
            np.concatenate([dataset.clouds.points, dataset.clouds_xz.points])
        self.bounds = {k: _fit_bounds(pts[:, c], q) for k, c in zip(self._KEYS, (_X, _Y, _Z, _V, _P))}
        return self

    @property
    def centre_m(self) -> np.ndarray:
        """``(3,)``: the point (x, y, z) that the encoded coordinates are relative to."""
        return np.array([(self.bounds[k][0] + self.bounds[k][1]) / 2 for k in self._KEYS[:3]], np.float32)

    @property
    def scale_m(self) -> float:
        """Metres per unit of the encoded coordinates."""
        return float(max(max((self.bounds[k][1] - self.bounds[k][0]) / 2 for k in self._KEYS[:3]), 1e-3))

    def encode(self, dataset: PoseDataset) -> np.ndarray:
        return self.encode_clouds(dataset.clouds, dataset.clouds_xz)

    def encode_clouds(self, cloud: Clouds, cloud_xz: Clouds | None = None) -> np.ndarray:
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")
        radar = np.zeros(cloud.points.shape[0], np.float32)
        if cloud_xz is not None:
            radar = np.concatenate([radar, np.ones(cloud_xz.points.shape[0], np.float32)])
            frame = np.concatenate([cloud.frame_of_point, cloud_xz.frame_of_point])
            order = np.argsort(frame, kind="stable")
            cloud, radar = _merge_frames(cloud, cloud_xz), radar[order]
        pts = cloud.points
        feats = np.empty((pts.shape[0], self.N_FEATURES), np.float32)
        feats[:, :3] = (pts[:, :3] - self.centre_m) / np.float32(self.scale_m)
        clipped = {}
        for j, (k, c) in enumerate((("velocity_mps", _V), ("power_db", _P))):
            feats[:, 3 + j], clipped[k] = normalise(pts[:, c], *self.bounds[k])
        feats[:, self.RADAR_FEATURE] = radar
        feats[:, self.VALID_FEATURE] = 1.0
        keep, frame, slot = point_slots(cloud.offsets, self.max_points)
        out = np.zeros((len(cloud), self.max_points, self.N_FEATURES), np.float32)
        out[frame, slot] = feats[keep]
        self.last_stats = {"n_points": int(pts.shape[0]), "n_clipped": clipped,
                           "n_dropped": int(pts.shape[0] - int(keep.sum()))}
        return out

    def encode_frame(self, points, points_xz=None) -> np.ndarray:
        """Encode one frame: float32 ``(1, max_points, 7)``, the same as :meth:`encode_clouds` of one-frame clouds.

        What the live loop runs every frame: ``points`` (R-1, or the single radar) and ``points_xz`` (R-2, or
        None) are float32 ``(n, 5)`` arrays (:data:`pose.data.CLOUD_COLUMNS`), encoded in one numba call with
        the bounds checked once (:meth:`_kernel_plan`), not per frame. ``last_stats`` as :meth:`encode_clouds`
        gives them.
        """
        p1 = _frame_points(points)
        two = points_xz is not None
        p2 = _frame_points(points_xz) if two else p1
        plan = self._kernel_plan()
        out = np.zeros((1, self.max_points, self.N_FEATURES), np.float32)
        clipped = np.zeros(2, np.int64)
        kept = _encode_frame_points(p1, p2, two, plan["centre"], plan["scale"], plan["bounds"], out, clipped)
        n = p1.shape[0] + (p2.shape[0] if two else 0)
        v, p = clipped.tolist()
        self.last_stats = {"n_points": n, "n_clipped": {"velocity_mps": v, "power_db": p}, "n_dropped": n - kept}
        return out

    def _kernel_plan(self) -> dict:
        """:func:`_encode_frame_points`' constants, made once per (max_points, bounds) and kept:
        ``{"centre": float32 (3,), "scale": float32 (1,), "bounds": float32 (2, 3) lo, hi, span of velocity and
        power}``."""
        return _kept_plan(self, (self.max_points,), self._build_plan)

    def _build_plan(self) -> dict:
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")
        return {"centre": self.centre_m, "scale": np.array([self.scale_m], np.float32),
                "bounds": np.ascontiguousarray(_bounds32(self.bounds, ("velocity_mps", "power_db")).T)}

    def to_dict(self) -> dict:
        if self.bounds is None:
            raise ParameterError("the encoder has no bounds: call fit(training_data) first")
        return {"kind": self.kind, "max_points": self.max_points,
                "bounds": {k: [float(v[0]), float(v[1])] for k, v in self.bounds.items()}}

    @classmethod
    def from_dict(cls, d: dict) -> "PointEncoder":
        return cls(max_points=int(d["max_points"]), bounds={k: tuple(v) for k, v in d["bounds"].items()})


_ENCODERS = {ImageEncoder.kind: ImageEncoder, MarsEncoder.kind: MarsEncoder, PointEncoder.kind: PointEncoder}


def encoder_from_dict(d: dict):
    """Rebuild an encoder from :meth:`to_dict` output (as stored in checkpoints)."""
    try:
        cls = _ENCODERS[d["kind"]]
        return cls.from_dict(d)
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"encoder description {d!r:.200} is not valid ({exc!r})") from exc
