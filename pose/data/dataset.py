"""The common dataset type of :mod:`pose`: ragged radar clouds plus skeletons.

Every loader (MARS, simulated, the toolkit's own recordings, and any new
one) returns a :class:`PoseDataset`. Training, evaluation and the encoders
only ever see this type.

Axes are the toolkit's: x lateral (to the right of the radar looking along
its boresight), y depth (boresight), z up; metres.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmcw.pointcloud import DEFAULT_POWER_FIELD

from ..errors import DatasetError, ParameterError
from ..skeleton import N_JOINTS

__all__ = ["CLOUD_COLUMNS", "Clouds", "PoseDataset", "cloud_rows"]

#: Columns of :attr:`Clouds.points`: position (m), power (dB, any reference:
#: it is normalised by bounds fitted on training data), radial velocity (m/s).
CLOUD_COLUMNS = ("x_m", "y_m", "z_m", "power_db", "velocity_mps")


def cloud_rows(points, power_field: str = DEFAULT_POWER_FIELD) -> np.ndarray:
    """float32 ``(n, 5)`` rows in :data:`CLOUD_COLUMNS` order of structured points (``fmcw.pointcloud.POINT_DTYPE``),
    ``power_field`` in the power column.

    Filled column by column (a third of ``np.stack``'s time at live frame sizes).
    """
    if power_field not in points.dtype.names:
        raise ParameterError(f"power_field = {power_field!r} is not a point field; known: {points.dtype.names}")
    out = np.empty((points.shape[0], len(CLOUD_COLUMNS)), np.float32)
    for j, name in enumerate(("x_m", "y_m", "z_m", power_field, "velocity_mps")):
        out[:, j] = points[name]
    return out


@dataclass
class Clouds:
    """Point clouds of many frames as one ragged array.

    Parameters
    ----------
    points : numpy.ndarray
        float32 ``(n_points, 5)``, columns :data:`CLOUD_COLUMNS`.
    offsets : numpy.ndarray
        int64 ``(n_frames + 1,)``; frame ``k`` owns rows
        ``offsets[k]:offsets[k + 1]``.

    Examples
    --------
    >>> c = Clouds.from_list([np.ones((2, 5)), np.zeros((0, 5)), np.ones((1, 5))])
    >>> len(c), c.counts.tolist(), c.frame(2).shape
    (3, [2, 0, 1], (1, 5))
    >>> c.take([2, 0]).counts.tolist()
    [1, 2]
    """

    points: np.ndarray
    offsets: np.ndarray

    def __post_init__(self):
        pts = np.ascontiguousarray(self.points, dtype=np.float32)
        off = np.ascontiguousarray(self.offsets, dtype=np.int64)
        if pts.ndim != 2 or pts.shape[1] != len(CLOUD_COLUMNS):
            raise ParameterError(
                f"points must have shape (n_points, {len(CLOUD_COLUMNS)}) with columns "
                f"{CLOUD_COLUMNS}, got {pts.shape}"
            )
        if off.ndim != 1 or off.size < 1 or off[0] != 0 or off[-1] != pts.shape[0] or np.any(np.diff(off) < 0):
            raise ParameterError(
                f"offsets must rise from 0 to n_points = {pts.shape[0]}, got {off[:3]}...{off[-3:]}"
            )
        self.points = pts
        self.offsets = off

    @classmethod
    def from_list(cls, frames) -> "Clouds":
        """Build from a sequence of ``(n_k, 5)`` arrays (one per frame)."""
        frames = [np.asarray(f, dtype=np.float32).reshape(-1, len(CLOUD_COLUMNS)) for f in frames]
        counts = np.array([f.shape[0] for f in frames], dtype=np.int64)
        offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        pts = np.concatenate(frames) if frames else np.zeros((0, len(CLOUD_COLUMNS)), np.float32)
        return cls(pts, offsets)

    @classmethod
    def from_pointclouds(cls, clouds, power_field: str = DEFAULT_POWER_FIELD) -> "Clouds":
        """Build from :class:`fmcw.pointcloud.PointCloud` objects.

        Parameters
        ----------
        clouds : sequence of PointCloud
        power_field : str
            Which POINT_DTYPE field feeds the power column (``"snr_db"``,
            ``"power_db"``, ``"rcs_db"`` or ``"rcs_dbsm"``).
        """
        return cls.from_list([cloud_rows(pc.points, power_field) for pc in clouds])

    def __len__(self) -> int:
        return int(self.offsets.size - 1)

    @property
    def counts(self) -> np.ndarray:
        """Points per frame, int64 ``(n_frames,)``."""
        return np.diff(self.offsets)

    @property
    def frame_of_point(self) -> np.ndarray:
        """Frame index of every point, int64 ``(n_points,)``."""
        return np.repeat(np.arange(len(self), dtype=np.int64), self.counts)

    def frame(self, k: int) -> np.ndarray:
        """The ``(n_k, 5)`` points of frame ``k`` (a view)."""
        return self.points[self.offsets[k] : self.offsets[k + 1]]

    def take(self, indices) -> "Clouds":
        """A new :class:`Clouds` of the frames ``indices`` in that order."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < -len(self) or idx.max() >= len(self)):
            raise ParameterError(f"frame indices must lie in [0, {len(self) - 1}]")
        idx = np.where(idx < 0, idx + len(self), idx)
        counts = self.counts[idx]
        new_off = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        # gather rows: for each output frame, a run starting at offsets[idx]
        starts = np.repeat(self.offsets[idx] - new_off[:-1], counts)
        rows = np.arange(new_off[-1], dtype=np.int64) + starts
        return Clouds(self.points[rows], new_off)

    @classmethod
    def concat(cls, parts) -> "Clouds":
        parts = list(parts)
        if not parts:
            return cls(np.zeros((0, len(CLOUD_COLUMNS)), np.float32), np.zeros(1, np.int64))
        pts = np.concatenate([p.points for p in parts])
        counts = np.concatenate([p.counts for p in parts])
        return cls(pts, np.concatenate([[0], np.cumsum(counts)]).astype(np.int64))


@dataclass
class PoseDataset:
    """Radar frames with the skeleton of each frame.

    Parameters
    ----------
    clouds : Clouds
        The single 3-D radar's cloud, or the azimuth radar R-1's cloud
        (gives the depth-azimuth, XY, image) when ``clouds_xz`` is set.
    joints_m : numpy.ndarray
        float32 ``(n_frames, 25, 3)``, Kinect V2 order, toolkit axes, metres.
    clouds_xz : Clouds, optional
        The elevation radar R-2's cloud (gives the depth-elevation, XZ,
        image), in world axes. ``None`` for a single 3-D radar: both images
        are projections of ``clouds``.
    timestamp_s : numpy.ndarray, optional
        float64 ``(n_frames,)``; default the frame number (unknown rate).
    subject : numpy.ndarray, optional
        int ``(n_frames,)`` subject id (default 0).
    sequence : numpy.ndarray, optional
        int ``(n_frames,)`` id of the continuous recording a frame belongs
        to (time-wise splits keep blocks within one sequence).
    name : str
        Human-readable origin, e.g. ``"mars/woutlier s1,s3 validate"``.
    meta : dict
        JSON-ready extra facts (source folder, notes of the loader).
    centroid_relative : bool
        True when the skeletons are only known up to a translation (both
        points and joints relative to their own centroids, as in mmPose-NLP);
        evaluation should then align centroids.
    """

    clouds: Clouds
    joints_m: np.ndarray
    clouds_xz: Clouds | None = None
    timestamp_s: np.ndarray | None = None
    subject: np.ndarray | None = None
    sequence: np.ndarray | None = None
    name: str = "dataset"
    meta: dict = field(default_factory=dict)
    centroid_relative: bool = False

    def __post_init__(self):
        j = np.ascontiguousarray(self.joints_m, dtype=np.float32)
        n = len(self.clouds)
        if j.shape != (n, N_JOINTS, 3):
            raise DatasetError(f"{self.name}: joints_m has shape {j.shape}, expected ({n}, {N_JOINTS}, 3)")
        if not np.all(np.isfinite(j)):
            raise DatasetError(f"{self.name}: joints_m holds {int(np.sum(~np.isfinite(j)))} non-finite values")
        self.joints_m = j
        if self.clouds_xz is not None and len(self.clouds_xz) != n:
            raise DatasetError(f"{self.name}: clouds_xz has {len(self.clouds_xz)} frames, clouds has {n}")
        self.timestamp_s = self._column(self.timestamp_s, np.float64, np.arange(n, dtype=np.float64), "timestamp_s")
        self.subject = self._column(self.subject, np.int64, np.zeros(n, np.int64), "subject")
        self.sequence = self._column(self.sequence, np.int64, np.zeros(n, np.int64), "sequence")

    def _column(self, values, dtype, default, what):
        if values is None:
            return default
        arr = np.ascontiguousarray(values, dtype=dtype).reshape(-1)
        if arr.shape != (len(self.clouds),):
            raise DatasetError(f"{self.name}: {what} has {arr.size} entries, expected {len(self.clouds)}")
        return arr

    def __len__(self) -> int:
        return len(self.clouds)

    @property
    def two_radar(self) -> bool:
        """True when the XZ image comes from a separate elevation radar."""
        return self.clouds_xz is not None

    @property
    def cloud_xy(self) -> Clouds:
        """The cloud that feeds the depth-azimuth image."""
        return self.clouds

    @property
    def cloud_xz(self) -> Clouds:
        """The cloud that feeds the depth-elevation image."""
        return self.clouds if self.clouds_xz is None else self.clouds_xz

    def take(self, indices, name: str | None = None) -> "PoseDataset":
        """The frames ``indices`` (in that order) as a new dataset."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        return PoseDataset(
            clouds=self.clouds.take(idx),
            joints_m=self.joints_m[idx],
            clouds_xz=None if self.clouds_xz is None else self.clouds_xz.take(idx),
            timestamp_s=self.timestamp_s[idx],
            subject=self.subject[idx],
            sequence=self.sequence[idx],
            name=self.name if name is None else name,
            meta=dict(self.meta),
            centroid_relative=self.centroid_relative,
        )

    def translated(self, offsets_m, name: str | None = None) -> "PoseDataset":
        """Every frame moved by its own offset: points (both clouds) and joints, ``offsets_m`` ``(n_frames, 3)``.

        A rigid shift of the cloud is what a radar sees of a person standing
        elsewhere only approximately (angular spread grows with range, power
        falls with it): meant for small shifts, as training augmentation.
        A separate elevation radar's cloud (``clouds_xz``) keeps its x, which
        that radar does not measure.
        """
        off = np.asarray(offsets_m, dtype=np.float32)
        if off.shape != (len(self), 3):
            raise DatasetError(f"{self.name}: offsets_m has shape {off.shape}, expected ({len(self)}, 3)")

        def shift(clouds, first_axis):
            pts = clouds.points.copy()
            pts[:, first_axis:3] += np.repeat(off[:, first_axis:], clouds.counts, axis=0)
            return Clouds(pts, clouds.offsets)

        return PoseDataset(
            clouds=shift(self.clouds, 0),
            joints_m=self.joints_m + off[:, None, :],
            clouds_xz=None if self.clouds_xz is None else shift(self.clouds_xz, 1),
            timestamp_s=self.timestamp_s, subject=self.subject, sequence=self.sequence,
            name=self.name if name is None else name, meta=dict(self.meta),
            centroid_relative=self.centroid_relative,
        )

    @classmethod
    def concat(cls, parts, name: str | None = None) -> "PoseDataset":
        """Join datasets frame-wise; all must agree on ``two_radar`` and ``centroid_relative``."""
        parts = list(parts)
        if not parts:
            raise DatasetError("cannot concatenate zero datasets")
        if len({p.two_radar for p in parts}) > 1:
            raise DatasetError("cannot concatenate two-radar and single-radar datasets")
        if len({p.centroid_relative for p in parts}) > 1:
            raise DatasetError("cannot concatenate centroid-relative and absolute datasets")
        # keep sequence ids distinct across parts
        seqs, base = [], 0
        for p in parts:
            _, local = np.unique(p.sequence, return_inverse=True)  # 0, 1, ... within the part
            seqs.append(local.reshape(-1).astype(np.int64) + base)
            base += int(local.max()) + 1 if len(p) else 0
        return cls(
            clouds=Clouds.concat(p.clouds for p in parts),
            joints_m=np.concatenate([p.joints_m for p in parts]),
            clouds_xz=None if parts[0].clouds_xz is None else Clouds.concat(p.clouds_xz for p in parts),
            timestamp_s=np.concatenate([p.timestamp_s for p in parts]),
            subject=np.concatenate([p.subject for p in parts]),
            sequence=np.concatenate(seqs),
            name=name or " + ".join(p.name for p in parts),
            meta={"parts": [p.meta for p in parts]},
            centroid_relative=parts[0].centroid_relative,
        )

    def summary(self) -> dict:
        """JSON-ready description: sizes, subjects, points per frame."""
        counts = self.clouds.counts
        return {
            "name": self.name,
            "n_frames": len(self),
            "two_radar": self.two_radar,
            "subjects": sorted(int(s) for s in np.unique(self.subject)),
            "n_sequences": int(np.unique(self.sequence).size),
            "points_per_frame": {
                "min": int(counts.min()) if counts.size else 0,
                "median": float(np.median(counts)) if counts.size else 0.0,
                "max": int(counts.max()) if counts.size else 0,
            },
            "centroid_relative": self.centroid_relative,
        }
