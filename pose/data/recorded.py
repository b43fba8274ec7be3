"""The toolkit's own recorded pose dataset: one NPZ file per recording.

Layout (every array plain, read with ``allow_pickle=False``):

- the azimuth radar R-1's (or a single 3-D radar's) point clouds exactly as
  :func:`fmcw.pointcloud.save_npz` writes them (one array per
  ``POINT_DTYPE`` field, ``frame_offsets``, ``frame_index``,
  ``frame_timestamp_s``), so :func:`fmcw.pointcloud.load_npz` reads them;
- optionally the elevation radar R-2's clouds, the same arrays prefixed
  ``r2_`` (in world axes: its points' z is elevation);
- ``skeleton_joints_m`` float32 ``(n_skeletons, 25, 3)`` (Kinect V2 order,
  toolkit axes) and ``skeleton_timestamp_s`` float64 ``(n_skeletons,)`` on
  the same clock as the radar timestamps;
- ``subject`` int64 scalar, ``format`` = ``"fmcw-pose-recording"``,
  ``version`` = 1.

:func:`load_recording` associates radar frames with skeleton frames by
timestamp (nearest within ``tolerance_s``; R-2 frames likewise with R-1
frames) and returns a :class:`PoseDataset`.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from fmcw.pointcloud import POINT_FIELDS, PointCloud

from ..errors import DatasetError
from ..skeleton import N_JOINTS
from .association import associate
from .dataset import Clouds, PoseDataset

__all__ = ["FORMAT", "save_recording", "load_recording", "load_points", "is_recording", "POWER_FIELDS"]

FORMAT = "fmcw-pose-recording"
POWER_FIELDS = ("rcs_db", "snr_db", "power_db", "rcs_dbsm")


def _cloud_arrays(clouds, prefix=""):
    clouds = list(clouds)
    counts = np.array([len(c) for c in clouds], dtype=np.int64)
    pts = np.concatenate([c.points for c in clouds]) if clouds else np.zeros(0, PointCloud.empty().points.dtype)
    out = {f"{prefix}{name}": pts[name] for name in POINT_FIELDS}
    out[f"{prefix}frame_offsets"] = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    out[f"{prefix}frame_index"] = np.array([c.frame for c in clouds], dtype=np.int64)
    out[f"{prefix}frame_timestamp_s"] = np.array([c.timestamp_s for c in clouds], dtype=np.float64)
    return out


def save_recording(path, clouds, skeleton_joints_m, skeleton_timestamp_s, *, clouds_r2=None, subject: int = 0):
    """Write a recording: radar clouds (PointCloud sequence), optional R-2 clouds, skeletons and times."""
    joints = np.asarray(skeleton_joints_m, dtype=np.float32)
    stamps = np.asarray(skeleton_timestamp_s, dtype=np.float64).reshape(-1)
    if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3) or joints.shape[0] != stamps.size:
        raise DatasetError(
            f"skeleton_joints_m must be (n, {N_JOINTS}, 3) with n = len(skeleton_timestamp_s) = {stamps.size}, "
            f"got {joints.shape}"
        )
    arrays = _cloud_arrays(clouds)
    if clouds_r2 is not None:
        arrays.update(_cloud_arrays(clouds_r2, "r2_"))
    arrays["skeleton_joints_m"] = joints
    arrays["skeleton_timestamp_s"] = stamps
    arrays["subject"] = np.int64(subject)
    arrays["format"] = np.array(FORMAT)
    arrays["version"] = np.int64(1)
    np.savez_compressed(os.fspath(path), **arrays)


def _read(path) -> dict:
    try:
        with np.load(os.fspath(path), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise DatasetError(f"{path}: not a readable NPZ file ({exc})") from exc


def _clouds_from(data: dict, prefix: str, power_field: str, path) -> tuple:
    need = [f"{prefix}frame_offsets", f"{prefix}x_m", f"{prefix}y_m", f"{prefix}z_m"]
    missing = [k for k in need if k not in data]
    if missing:
        raise DatasetError(f"{path}: point-cloud arrays {missing} are missing")
    offsets = np.asarray(data[f"{prefix}frame_offsets"]).astype(np.int64)
    n = data[f"{prefix}x_m"].shape[0]
    if offsets.ndim != 1 or offsets.size < 1 or offsets[0] != 0 or offsets[-1] != n or np.any(np.diff(offsets) < 0):
        raise DatasetError(f"{path}: {prefix}frame_offsets are inconsistent with {n} points")
    n_frames = offsets.size - 1

    def col(name, default=0.0):
        key = f"{prefix}{name}"
        if key not in data:
            return np.full(n, default, np.float32)
        v = np.asarray(data[key])
        if v.shape != (n,):
            raise DatasetError(f"{path}: array {key} has shape {v.shape}, expected ({n},)")
        return v.astype(np.float32)

    if power_field not in POWER_FIELDS:
        raise DatasetError(f"power_field = {power_field!r} is unknown; allowed: {POWER_FIELDS}")
    pts = np.stack([col("x_m"), col("y_m"), col("z_m"), col(power_field), col("velocity_mps")], axis=-1)
    if not np.all(np.isfinite(pts)):
        raise DatasetError(f"{path}: non-finite point values")
    stamps = np.asarray(data.get(f"{prefix}frame_timestamp_s", np.arange(n_frames, dtype=np.float64)), np.float64)
    index = np.asarray(data.get(f"{prefix}frame_index", np.arange(n_frames)), np.int64)
    if stamps.shape != (n_frames,) or index.shape != (n_frames,):
        raise DatasetError(f"{path}: {prefix}frame_timestamp_s / frame_index do not have {n_frames} entries")
    return Clouds(pts, offsets), stamps, index


def is_recording(path) -> bool:
    """True for an ``.npz`` file or a folder holding ``.npz`` files."""
    p = Path(path)
    return (p.is_file() and p.suffix == ".npz") or (p.is_dir() and any(p.glob("*.npz")))


def load_points(path, *, power_field: str = "rcs_db", tolerance_s: float = 0.05, r2_path=None):
    """Read only the radar part of an NPZ (a recording, or a ``save_npz`` file).

    R-2's clouds come from the ``r2_*`` arrays of ``path``, or from a second
    ``save_npz`` file ``r2_path`` (e.g. the elevation radar's ``fmcw process``
    output, in world axes), not both.

    Returns
    -------
    clouds : Clouds
        R-1 (or single radar) clouds.
    clouds_r2 : Clouds or None
        R-2 clouds associated to R-1 frames (frames of R-1 without an R-2
        frame within ``tolerance_s`` get an empty R-2 cloud).
    frame_index : numpy.ndarray
        int64 ``(n_frames,)``.
    timestamp_s : numpy.ndarray
        float64 ``(n_frames,)``.
    """
    data = _read(path)
    clouds, stamps, index = _clouds_from(data, "", power_field, path)
    clouds_r2 = None
    if r2_path is not None and "r2_frame_offsets" in data:
        raise DatasetError(f"{path} already holds R-2 clouds (r2_* arrays); do not also give {r2_path}")
    if r2_path is not None:
        c2, t2, _ = _clouds_from(_read(r2_path), "", power_field, r2_path)
    elif "r2_frame_offsets" in data:
        c2, t2, _ = _clouds_from(data, "r2_", power_field, path)
    if r2_path is not None or "r2_frame_offsets" in data:
        r, s = associate(stamps, t2, tolerance_s)
        pick = np.full(len(clouds), -1, np.int64)
        pick[r] = s
        empty = np.zeros((0, 5), np.float32)
        clouds_r2 = Clouds.from_list([c2.frame(k) if k >= 0 else empty for k in pick])
    return clouds, clouds_r2, index, stamps


def load_recording(path=None, *, subjects=None, parts=None, tolerance_s: float = 0.05,
                   power_field: str = "rcs_db") -> PoseDataset:
    """Load one recording (``.npz``) or every ``.npz`` of a folder as a :class:`PoseDataset`.

    Radar frames without a skeleton within ``tolerance_s`` are dropped.
    ``parts`` selects files of a folder by stem (e.g. ``("walk1",)``);
    ``subjects`` filters by the stored ``subject``.
    """
    if path is None:
        raise DatasetError("a recording path (.npz file or folder of them) is required")
    p = Path(path)
    files = sorted(p.glob("*.npz")) if p.is_dir() else [p]
    if parts is not None:
        files = [f for f in files if f.stem in set(parts)]
    if not files:
        raise DatasetError(f"{p}: no recordings (.npz) found" + (f" among parts {list(parts)}" if parts else ""))
    out = []
    for seq, f in enumerate(files):
        data = _read(f)
        if "skeleton_joints_m" not in data or "skeleton_timestamp_s" not in data:
            raise DatasetError(f"{f}: no skeleton_joints_m / skeleton_timestamp_s arrays: not a pose recording")
        subject = int(np.asarray(data.get("subject", 0)).reshape(-1)[0])
        if subjects is not None and subject not in set(int(s) for s in subjects):
            continue
        clouds, clouds_r2, _, stamps = load_points(f, power_field=power_field, tolerance_s=tolerance_s)
        joints = np.asarray(data["skeleton_joints_m"], np.float32)
        sk_t = np.asarray(data["skeleton_timestamp_s"], np.float64).reshape(-1)
        if joints.ndim != 3 or joints.shape[1:] != (N_JOINTS, 3) or joints.shape[0] != sk_t.size:
            raise DatasetError(f"{f}: skeleton_joints_m {joints.shape} does not match skeleton_timestamp_s {sk_t.shape}")
        r, s = associate(stamps, sk_t, tolerance_s)
        if r.size == 0:
            raise DatasetError(f"{f}: no radar frame has a skeleton within tolerance_s = {tolerance_s}")
        out.append(PoseDataset(
            clouds=clouds.take(r),
            joints_m=joints[s],
            clouds_xz=None if clouds_r2 is None else clouds_r2.take(r),
            timestamp_s=stamps[r],
            subject=np.full(r.size, subject, np.int64),
            sequence=np.full(r.size, seq, np.int64),
            name=f.stem,
            meta={"source": str(f), "radar_frames": len(clouds), "matched": int(r.size)},
        ))
    if not out:
        raise DatasetError(f"{p}: no recording of subjects {list(subjects)}")
    return out[0] if len(out) == 1 else PoseDataset.concat(out, name=p.name)
