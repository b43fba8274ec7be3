"""What ``fmcw export`` reads: point files, skeleton files, ``live --record`` folders and captures, on one time line.

Every input is recognised by its content:

- a folder with ``live.json`` (format ``fmcw-live-recording``, the layout of
  ``fmcw live --record``): its radars' clouds (``R-1/points_*.npz``, or the
  raw ``R-1/adc_data.bin`` run through the chain), its mountings, and its
  skeletons (``skeletons_*.npz``);
- an NPZ with ``joints_m``: skeletons (``fmcw pose predict``: ``joints_m``
  ``(n, 25, 3)``, ``frame_index``, ``timestamp_s``; with ``track_id``, the
  per-person skeletons of ``pose predict --tracks``, one row per frame and
  track), or with ``joints`` and ``frame_start_s``: the ground truth of
  ``fmcw simulate`` (``skeleton.npz``);
- an NPZ with ``track_offsets`` or ``track_id``: a TRACKS.npz of ``fmcw
  track`` (:func:`fmcw.tracking.load_tracks`), its tracks in world axes;
  its clouds' profile must be that of a radar given (when the radars' are
  known), and a radar without a mounting of its own (a capture) takes the
  one the track file records for its clouds;
- an NPZ with point fields: a point file (``fmcw process``, ``board stream``,
  ``board parse``; :func:`fmcw.pointcloud.load_npz`), its mounting from its
  provenance record;
- anything else is opened as a capture (:func:`fmcw.capture.open_capture_with_profile`)
  and run through the chain (:class:`fmcw.chain.Chain`), which also gives the
  range-Doppler map of each frame.

Clouds are handed on in their radar's own axes (points a file stores in world
axes are turned back with the inverse of its mounting), so that a radar is
one coordinate frame and its mounting one transform. Times are the frames'
``timestamp_s``, seconds on the time line every input shares.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import CaptureError, ParameterError

__all__ = ["RadarInput", "SkeletonInput", "TracksInput", "read_inputs", "check_names", "tracked_radar",
           "LIVE_FORMAT"]

#: ``format`` of the ``live.json`` of a ``fmcw live --record`` folder.
LIVE_FORMAT = "fmcw-live-recording"
_SKELETON_KEYS = ("joints_m", "timestamp_s")


@dataclass
class RadarInput:
    """The point clouds of one radar.

    Attributes
    ----------
    name : str
        ``"R-1"``, ``"R-2"`` (live recordings) or the file's stem.
    source : str
    clouds : list of PointCloud
        In the radar's own axes.
    mounting : fmcw.boards.Mounting or None
        Radar to world (None: the radar is the world frame).
    rd_maps : list of numpy.ndarray or None
        float32 ``(n_range, n_doppler)`` detection matrix (log2 power) of each frame, for captures.
    range_m_per_bin, velocity_mps_per_bin : float or None
    profile_text : str or None
        The chirp profile's ``.cfg`` text (as a provenance record holds it), where known.
    """

    name: str
    source: str
    clouds: list
    mounting: object = None
    rd_maps: list | None = None
    range_m_per_bin: float | None = None
    velocity_mps_per_bin: float | None = None
    profile_text: str | None = None

    @property
    def times_s(self) -> np.ndarray:
        return np.array([c.timestamp_s for c in self.clouds], np.float64)


@dataclass
class SkeletonInput:
    """Skeletons ``joints_m`` ``(n, 25, 3)`` float32 at ``times_s`` (in the world, or the radar's, axes).

    ``track_id`` (int64 per row, or None): the person of each row, for the per-person skeletons of
    ``fmcw pose predict --tracks`` (several rows per frame, one per track).
    """

    name: str
    source: str
    joints_m: np.ndarray
    times_s: np.ndarray
    frame_index: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    track_id: np.ndarray | None = None


@dataclass
class TracksInput:
    """The tracks of a TRACKS.npz (``fmcw track``): one :class:`fmcw.tracking.TrackFrame` per frame, world axes."""

    name: str
    source: str
    frames: list
    provenance: dict

    @property
    def times_s(self) -> np.ndarray:
        return np.array([f.timestamp_s for f in self.frames], np.float64)

    @property
    def points_provenance(self) -> dict:
        """The provenance of the clouds the tracks were made from (empty where unknown)."""
        points = self.provenance.get("points") if isinstance(self.provenance, dict) else None
        return points if isinstance(points, dict) else {}

    @property
    def profile(self) -> dict:
        """``{"source", "text"}`` of the clouds the tracks were made from (empty where unknown)."""
        prof = self.points_provenance.get("profile")
        return prof if isinstance(prof, dict) else {}


def _mounting(doc):
    from ..boards import Mounting

    if not isinstance(doc, dict):
        return None
    try:
        return Mounting(position_m=tuple(float(v) for v in doc.get("position_m", (0, 0, 0))),
                        yaw_deg=float(doc.get("yaw_deg", 0)), pitch_deg=float(doc.get("pitch_deg", 0)),
                        roll_deg=float(doc.get("roll_deg", 0)))
    except (TypeError, ValueError) as exc:
        raise CaptureError(f"mounting {doc!r:.80}: not a mounting ({exc})") from None


def _to_board(clouds, mounting):
    """Clouds stored in world axes, back in their board's axes (x, y, z only)."""
    from ..pointcloud import PointCloud

    out = []
    for c in clouds:
        pts = c.points.copy()
        if len(pts):
            xyz = mounting.world_to_board(np.stack([pts["x_m"], pts["y_m"], pts["z_m"]], axis=1).astype(np.float64))
            pts["x_m"], pts["y_m"], pts["z_m"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        out.append(PointCloud(pts, c.frame, c.timestamp_s))
    return out


def _points_file(path: Path, name=None) -> RadarInput:
    from ..pointcloud import load_npz

    clouds, prov = load_npz(path, with_provenance=True)
    mount = prov.get("mounting") if isinstance(prov, dict) else None
    mounting = _mounting(mount)
    if mounting is not None and isinstance(mount, dict) and mount.get("axes") == "world":
        clouds = _to_board(clouds, mounting)
    prof = prov.get("profile") if isinstance(prov, dict) else None
    text = prof.get("text") if isinstance(prof, dict) else None
    return RadarInput(name or path.stem, str(path), clouds, mounting,
                      profile_text=text if isinstance(text, str) else None)


def _skeleton_arrays(npz, path: Path, name=None) -> SkeletonInput:
    joints = np.asarray(npz.read("joints_m"), np.float32)
    times = np.asarray(npz.read("timestamp_s"), np.float64)
    index = np.asarray(npz.read("frame_index"), np.int64) if "frame_index" in npz else np.arange(len(times))
    if joints.ndim != 3 or joints.shape[1:] != (25, 3) or times.shape != (joints.shape[0],) \
            or index.shape != times.shape:
        raise CaptureError(f"{path}: joints_m {joints.shape}, timestamp_s {times.shape}, frame_index {index.shape}: "
                           "a skeleton file has joints_m (n, 25, 3) and n time stamps")
    track_id = None
    if "track_id" in npz:  # pose predict --tracks: one row per frame and track
        raw = npz.read("track_id")
        if raw.shape != times.shape or raw.dtype.kind not in "iu":
            raise CaptureError(f"{path}: track_id has shape {raw.shape} dtype {raw.dtype}: a per-person skeleton "
                               f"file has one integer track id per row ({times.size})")
        track_id = raw.astype(np.int64)
        pairs = np.unique(np.stack([index, track_id], axis=1), axis=0)
        if len(pairs) != len(index):
            raise CaptureError(f"{path}: a frame holds two skeletons of one track id: not a per-person skeleton "
                               "file of fmcw pose predict --tracks")
    return SkeletonInput(name or path.stem, str(path), joints, times, index, track_id)


def _npz(path: Path):
    """A point or skeleton input from an NPZ, judged by its members."""
    from ..pointcloud import CheckedNpz

    with CheckedNpz(path, what="export input") as npz:
        if all(k in npz for k in _SKELETON_KEYS):
            return _skeleton_arrays(npz, path)
        if "joints" in npz and "frame_start_s" in npz:  # fmcw simulate's ground truth
            joints = np.asarray(npz.read("joints"), np.float32)
            times = np.asarray(npz.read("frame_start_s"), np.float64)
            if joints.ndim != 3 or joints.shape[1:] != (25, 3) or times.shape != (joints.shape[0],):
                raise CaptureError(f"{path}: joints {joints.shape}, frame_start_s {times.shape}: a simulated "
                                   "skeleton file has joints (n, 25, 3) and n frame times")
            return SkeletonInput("truth", str(path), joints, times, np.arange(times.size))
        is_points = "x_m" in npz and "frame_offsets" in npz
        is_tracks = "track_offsets" in npz or "track_id" in npz
    if is_points:
        return _points_file(path)
    if is_tracks:
        from ..tracking import load_tracks

        got = load_tracks(path)
        return TracksInput(path.stem, str(path), got.frames, got.provenance)
    raise CaptureError(f"{path}: an NPZ that is neither a point file (x_m, frame_offsets), a skeleton file "
                       "(joints_m, timestamp_s) nor a track file (track_offsets)")


def _chain_clouds(cap, cfg, times_s, name, source, mounting=None) -> RadarInput:
    from ..chain import Chain

    chain = Chain(cfg)
    clouds, maps = [], []
    for k in range(len(times_s)):
        clouds.append(chain(cap[k], frame=k, timestamp_s=float(times_s[k])))
        maps.append(chain.detection_matrix().astype(np.float32))
    s = chain.settings
    return RadarInput(name, source, clouds, mounting, maps, cfg.range_resolution_m * cfg.n_samples / s.n_range,
                      2 * cfg.max_velocity_mps / s.n_doppler, profile_text=cfg.to_text(header=False))


def _capture(path: Path, cfg=None) -> RadarInput:
    from ..capture import open_capture_with_profile

    cap, prof = open_capture_with_profile(path, cfg)
    with cap:
        n = cap.n_complete_frames
        times = np.arange(n) * float(prof.config.frame_period_s)
        return _chain_clouds(cap, prof.config, times, path.name, str(path))


def _live_folder(path: Path) -> list:
    """The radars and skeletons of a ``fmcw live --record`` folder."""
    from ..capture import open_capture
    from ..config import RadarConfig
    from ..pointcloud import CheckedNpz, load_npz

    side = path / "live.json"
    try:
        if side.stat().st_size > (64 << 20):
            raise CaptureError(f"{side}: larger than 64 MiB: not a live recording's live.json")
        doc = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CaptureError(f"{side}: not readable as JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != LIVE_FORMAT:
        raise CaptureError(f"{side}: not a live recording (format is not {LIVE_FORMAT!r})")
    mounts = doc.get("mountings") if isinstance(doc.get("mountings"), dict) else {}
    world = bool(doc.get("world"))
    out = []
    for r in ("R-1", "R-2"):
        mounting = _mounting(mounts.get(r))
        if doc.get("raw"):
            if not (path / r / "adc_data.bin").exists():
                continue
            if not (path / "profile.cfg").is_file():
                raise CaptureError(f"{path}: a raw recording needs its profile.cfg")
            cfg = RadarConfig.from_file(path / "profile.cfg")
            with CheckedNpz(path / r / "frames.npz", what="frame times") as z:
                times = np.asarray(z.read("timestamp_s"), np.float64)
            with open_capture(path / r / "adc_data.bin", cfg) as cap:
                n = min(cap.n_complete_frames, times.size)
                out.append(_chain_clouds(cap, cfg, times[:n], r, str(path / r), mounting))
        else:
            files = sorted((path / r).glob("points_*.npz"))
            if not files:
                continue
            clouds = [c for f in files for c in load_npz(f)]
            if world and mounting is not None:
                clouds = _to_board(clouds, mounting)
            out.append(RadarInput(r, str(path / r), clouds, mounting))
    parts = []
    for f in sorted(path.glob("skeletons_*.npz")):
        with CheckedNpz(f, what="skeletons") as z:
            parts.append(_skeleton_arrays(z, f))
    if parts:
        out.append(SkeletonInput("skeleton", str(path), np.concatenate([p.joints_m for p in parts]),
                                 np.concatenate([p.times_s for p in parts]),
                                 np.concatenate([p.frame_index for p in parts])))
    return out


def read_inputs(paths, *, cfg=None) -> list:
    """The radars and skeletons of ``paths``, checked to form one recording.

    Raises
    ------
    CaptureError
        An input that holds no frame, that cannot be read, or whose frames do
        not overlap the others' on the time line (inputs of different
        recordings).
    """
    items = []
    for p in paths:
        p = Path(p)
        if p.is_dir():
            if not (p / "live.json").is_file():
                raise CaptureError(f"{p}: a folder without live.json: not a fmcw live --record folder")
            got = _live_folder(p)
            if not got:
                raise CaptureError(f"{p}: a live recording with no points, raw data or skeletons: nothing to export")
            items += got
            continue
        from ..untrusted import regular_file

        regular_file(p, what="export input")
        with open(p, "rb") as f:
            head = f.read(4)
        items.append(_npz(p) if head == b"PK\x03\x04" else _capture(p, cfg))
    spans = []
    for it in items:
        t = it.times_s
        if t.size == 0:
            raise CaptureError(f"{it.source}: holds no frames: nothing to export")
        if not np.isfinite(t).all():
            raise CaptureError(f"{it.source}: has frame times that are not finite numbers")
        spans.append((float(t.min()), float(t.max()), it.source))
    if len(spans) > 1:
        lo, hi = max(s[0] for s in spans), min(s[1] for s in spans)
        period = max(np.median(np.diff(np.sort(it.times_s))) if it.times_s.size > 1 else 0.0 for it in items)
        if lo > hi + max(period, 1e-6):
            a = min(spans, key=lambda s: s[1])
            b = max(spans, key=lambda s: s[0])
            raise CaptureError(f"{b[2]}: its frames ({b[0]:.3f} to {b[1]:.3f} s) do not overlap those of {a[2]} "
                               f"({a[0]:.3f} to {a[1]:.3f} s): not one recording's time line")
    radars = [r for r in items if isinstance(r, RadarInput)]
    for it in items:
        if isinstance(it, TracksInput):
            k = tracked_radar(it, radars)
            if k is not None and radars[k].mounting is None and radars[k].profile_text == it.profile.get("text"):
                # a capture knows no mounting; the tracks of its clouds record the one they were made with
                mount = it.points_provenance.get("mounting")
                if isinstance(mount, dict) and mount.get("axes") == "world":
                    radars[k].mounting = _mounting(mount)
    return items


def tracked_radar(tracks: TracksInput, radars) -> int | None:
    """Position in ``radars`` of the radar whose clouds ``tracks`` were made from (None: no radar given).

    The first radar whose profile is the one the track file records; the
    first radar when no profile is known on either side.

    Raises
    ------
    ParameterError
        The track file's profile is known and differs from every radar's
        known profile (tracks of another recording or chirp profile).
    """
    if not radars:
        return None
    made = tracks.profile.get("text")
    known = [k for k, r in enumerate(radars) if r.profile_text]
    if not isinstance(made, str) or not made or not known:
        return 0
    for k in known:
        if radars[k].profile_text == made:
            return k
    r = radars[known[0]]
    raise ParameterError(f"{tracks.source} was made from clouds of another chirp profile "
                         f"({tracks.profile.get('source')}) than {r.source}; track the same points")


def check_names(items) -> None:
    """Refuse two radars of the same name (they would share topics and frames)."""
    seen = {}
    for it in items:
        if isinstance(it, RadarInput):
            if it.name in seen:
                raise ParameterError(f"{it.source} and {seen[it.name]} are both radar {it.name!r}")
            seen[it.name] = it.source

