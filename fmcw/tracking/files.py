"""TRACKS.npz: the tracks of every frame and the track of every point, with provenance.

Layout (one array per member, no pickles; ``n_frames`` frames, ``n_tracks``
track rows over all frames, ``n_points`` points over all frames):

``frame_index`` (n_frames,) int64, ``frame_timestamp_s`` (n_frames,) float64
    The frames, as in the point file tracked.
``track_offsets`` (n_frames + 1,) int64
    The tracks of frame ``k`` are rows ``[track_offsets[k], track_offsets[k+1])``.
``track_<field>`` (n_tracks,)
    One member per field of :data:`fmcw.tracking.TRACK_DTYPE`: ``track_id``
    (0-249), ``track_x_m`` ... ``track_vz_mps``, ``track_ax_mps2`` ...,
    ``track_n_points``, ``track_state`` (1 detect, 2 active).
``point_offsets`` (n_frames + 1,) int64, ``point_track`` (n_points,) uint8
    Per point of the tracked cloud (in the point file's order): its track's
    id, or 253 (too weak), 254 (outside the boundary boxes), 255 (not
    associated: noise, or a person the tracker has no room for) — TI's codes.
``r2_point_offsets``, ``r2_point_track`` (optional)
    The same for the points of a second, elevation radar (``--r2``), given to
    the tracks by depth (:func:`fmcw.tracking.assign_by_depth`).
``refused`` (n_frames,) int32
    Sets of points that would have made a new track but found ``max_tracks``
    tracks alive.
``provenance``
    UTF-8 JSON as uint8 (:func:`fmcw.provenance.encode_provenance`):
    ``format`` ``"fmcw-tracks"``, ``version`` 1, ``producer``, ``tracker``
    (the :class:`~fmcw.tracking.TrackerParams`), ``sensor_position_m``,
    ``points`` (the provenance of the tracked clouds: profile, chain,
    mounting), ``r2_points`` (or None), ``toolkit_version``.

Read with :func:`load_tracks`, which checks every header first (untrusted input).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import CaptureError
from .group import TRACK_DTYPE, TrackFrame

__all__ = ["save_tracks", "load_tracks", "TrackFile", "TRACKS_FORMAT", "tracks_provenance"]

TRACKS_FORMAT = "fmcw-tracks"


def tracks_provenance(params, sensor_position_m, points_provenance, *, producer="fmcw track",
                      r2_points_provenance=None, on_chip: str | None = None) -> dict:
    """The provenance record of a TRACKS.npz.

    ``params`` is the :class:`~fmcw.tracking.TrackerParams` of the toolkit's
    tracker, or None with ``on_chip`` naming the TI demo whose tracker made
    the tracks (``fmcw board parse``); ``sensor_position_m`` may then be None.
    """
    from ..provenance import _version

    tracker = params.to_json_dict() if params is not None else {"on_chip": on_chip}
    sensor = None if sensor_position_m is None else [float(v) for v in sensor_position_m]
    return {"format": TRACKS_FORMAT, "version": 1, "producer": producer, "tracker": tracker,
            "sensor_position_m": sensor, "points": points_provenance, "r2_points": r2_points_provenance,
            "toolkit_version": _version()}


def save_tracks(path, frames, provenance: dict, *, r2_point_track=None) -> None:
    """Write :class:`~fmcw.tracking.TrackFrame` s (and optional R-2 point ids per frame) as TRACKS.npz.

    Written beside ``path`` and renamed into place (:func:`fmcw.atomicio.atomic_output`).
    """
    from ..atomicio import atomic_output
    from ..provenance import encode_provenance

    frames = list(frames)
    arrays = {}
    arrays["frame_index"] = np.array([f.frame for f in frames], np.int64)
    arrays["frame_timestamp_s"] = np.array([f.timestamp_s for f in frames], np.float64)
    arrays["refused"] = np.array([f.refused for f in frames], np.int32)
    tracks = np.concatenate([f.tracks for f in frames]) if frames else np.zeros(0, TRACK_DTYPE)
    arrays["track_offsets"] = _offsets([len(f.tracks) for f in frames])
    for name in TRACK_DTYPE.names:
        arrays[f"track_{name}"] = tracks[name]
    arrays["point_offsets"] = _offsets([f.point_track.size for f in frames])
    arrays["point_track"] = (np.concatenate([f.point_track for f in frames]) if frames
                             else np.zeros(0, np.uint8)).astype(np.uint8)
    if r2_point_track is not None:
        r2 = list(r2_point_track)
        arrays["r2_point_offsets"] = _offsets([a.size for a in r2])
        arrays["r2_point_track"] = (np.concatenate(r2) if r2 else np.zeros(0, np.uint8)).astype(np.uint8)
    arrays["provenance"] = encode_provenance(provenance)
    with atomic_output(path, "wb", what="-o") as handle:
        np.savez_compressed(handle, **arrays)


def _offsets(counts):
    return np.concatenate([[0], np.cumsum(np.asarray(counts, dtype=np.int64))]).astype(np.int64)


@dataclass
class TrackFile:
    """What :func:`load_tracks` read: the frames (:class:`TrackFrame`), R-2 point ids, provenance."""

    frames: list
    provenance: dict
    r2_point_track: list | None = None

    def by_frame(self) -> dict:
        """``{frame index: TrackFrame}``."""
        return {f.frame: f for f in self.frames}


def load_tracks(path) -> TrackFile:
    """Read a TRACKS.npz (:func:`save_tracks`); :class:`~fmcw.errors.CaptureError` on any damage."""
    from ..limits import check_limit
    from ..pointcloud import CheckedNpz
    from ..provenance import decode_provenance

    with CheckedNpz(path, what="track file") as npz:
        h = npz.headers
        need = ["frame_index", "frame_timestamp_s", "track_offsets", "point_offsets", "point_track", "provenance"]
        need += [f"track_{n}" for n in TRACK_DTYPE.names]
        missing = [k for k in need if k not in h]
        if missing:
            raise CaptureError(f"{path}: not a track file (fmcw track): it lacks {missing}")
        n_frames = h["frame_index"][0][0] if len(h["frame_index"][0]) == 1 else -1
        if n_frames < 0:
            raise CaptureError(f"{path}: member 'frame_index' must be 1-D")
        check_limit("max_frames", n_frames, what=f"{path}: frame_index")
        for key in ("track_offsets", "point_offsets") + (("r2_point_offsets",) if "r2_point_offsets" in h else ()):
            shape, dtype = h[key]
            if shape != (n_frames + 1,) or dtype.kind not in "iu":
                raise CaptureError(f"{path}: member {key!r} must be {n_frames + 1} integers, got shape {shape} "
                                   f"dtype {dtype}")
        n_tracks = h["track_id"][0]
        for name in TRACK_DTYPE.names:
            shape, dtype = h[f"track_{name}"]
            if len(shape) != 1 or shape != n_tracks or dtype.kind not in "fiu":
                raise CaptureError(f"{path}: member 'track_{name}' must be 1-D numeric with {n_tracks} rows, got "
                                   f"shape {shape} dtype {dtype}")
        check_limit("max_points", n_tracks[0], what=f"{path}: track rows")
        for key in ("point_track",) + (("r2_point_track",) if "r2_point_track" in h else ()):
            shape, dtype = h[key]
            if len(shape) != 1 or dtype != np.uint8:
                raise CaptureError(f"{path}: member {key!r} must be 1-D uint8, got shape {shape} dtype {dtype}")
            check_limit("max_points", shape[0], what=f"{path}: {key}")
        prov = decode_provenance(npz.read("provenance"), what=f"{path}: member 'provenance'",
                                 expected_format=TRACKS_FORMAT)
        index = npz.read("frame_index").astype(np.int64)
        stamps = npz.read("frame_timestamp_s").astype(np.float64)
        refused = npz.read("refused").astype(np.int64) if "refused" in h else np.zeros(n_frames, np.int64)
        t_off = _checked_offsets(npz.read("track_offsets"), n_tracks[0], path, "track_offsets")
        p_track = npz.read("point_track")
        p_off = _checked_offsets(npz.read("point_offsets"), p_track.size, path, "point_offsets")
        tracks = np.zeros(n_tracks[0], TRACK_DTYPE)
        for name in TRACK_DTYPE.names:
            tracks[name] = npz.read(f"track_{name}")
        r2 = None
        if "r2_point_track" in h and "r2_point_offsets" in h:
            r2_track = npz.read("r2_point_track")
            r2_off = _checked_offsets(npz.read("r2_point_offsets"), r2_track.size, path, "r2_point_offsets")
            r2 = [r2_track[r2_off[k]:r2_off[k + 1]] for k in range(n_frames)]
    if refused.shape != (n_frames,):
        raise CaptureError(f"{path}: member 'refused' must have {n_frames} entries")
    frames = [TrackFrame(tracks[t_off[k]:t_off[k + 1]].copy(), p_track[p_off[k]:p_off[k + 1]], int(index[k]),
                         float(stamps[k]), int(refused[k])) for k in range(n_frames)]
    return TrackFile(frames, prov, r2)


def _checked_offsets(off, total, path, name):
    off = off.astype(np.int64)
    if off[0] != 0 or off[-1] != total or np.any(np.diff(off) < 0):
        raise CaptureError(f"{path}: {name} are inconsistent with {total} rows (must rise from 0 to {total})")
    return off
