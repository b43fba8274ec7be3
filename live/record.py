"""``fmcw live --record DIR``: what came in, the skeletons and the metrics, in the toolkit's own formats.

Layout::

    DIR/
      live.json           format "fmcw-live-recording", version 1; raw or points, world axes or
                          board axes, the mountings, the source, and at the end the metrics
      profile.cfg         the chirp profile (raw sources, and board sources that were configured)
      R-1/, R-2/          raw sources: adc_data.bin (mmWave Studio raw format, read by fmcw capture)
                          and frames.npz (frame_index, timestamp_s of each frame);
                          point sources: points_00000.npz, ... (fmcw.pointcloud.save_npz, 200 frames each)
      skeletons_00000.npz ... joints_m (n, 25, 3) float32, frame_index, timestamp_s (as fmcw pose predict)
      people_00000.npz ...    with --tracks: one skeleton per (frame, active track), joints_m, track_id (int32),
                              frame_index, timestamp_s (as fmcw pose predict --tracks)

Chunks are written as they fill, so memory stays bounded; :meth:`Recorder.close`
writes the partial last chunks and the final ``live.json``. ``fmcw live
--replay DIR`` reads it back through :func:`open_recording`.
"""

from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np

from fmcw.atomicio import atomic_output
from fmcw.boards import Mounting
from fmcw.errors import CaptureError

__all__ = ["FORMAT", "Recorder", "open_recording"]

FORMAT = "fmcw-live-recording"
CHUNK_FRAMES = 200


def _mount_dict(m: Mounting) -> dict:
    return m.to_json_dict()


class Recorder:
    """Writes a live run into ``out_dir`` (see the module docstring)."""

    def __init__(self, out_dir, source, *, chunk_frames: int = CHUNK_FRAMES):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.source = source
        self.raw = bool(source.raw)
        self.chunk = int(chunk_frames)
        self._lock = threading.Lock()
        self._closed = False
        self._clouds = {"R-1": [], "R-2": []}
        self._chunks = {"R-1": 0, "R-2": 0}
        self._stamps = {"R-1": [], "R-2": []}
        self._files = {}
        self._layout = None
        self._sk = []
        self._sk_chunk = 0
        self._people = []  # (frame, timestamp_s, track_id, joints) of --tracks
        self._people_chunk = 0
        for r in ("R-1", "R-2"):
            (self.dir / r).mkdir(exist_ok=True)
        if source.cfg is not None:
            (self.dir / "profile.cfg").write_text(source.cfg.to_text(), encoding="utf-8")
        if self.raw:
            from fmcw.capture.layout import FrameLayout

            self._layout = FrameLayout.from_config(source.cfg)
            self._files = {r: open(self.dir / r / "adc_data.bin", "wb") for r in ("R-1", "R-2")}
        self._write_header(None)

    def _write_header(self, metrics):
        doc = {"format": FORMAT, "version": 1, "raw": self.raw, "world": bool(self.source.world),
               "mountings": {r: _mount_dict(m) for r, m in self.source.mountings.items()},
               "source": self.source.describe(), "chunk_frames": self.chunk,
               "complete": metrics is not None, "metrics": metrics}
        with atomic_output(self.dir / "live.json", "w", what="live.json", encoding="utf-8") as handle:
            handle.write(json.dumps(doc, indent=1, default=str) + "\n")

    def frame(self, fr) -> None:
        """One incoming frame (called from the source's thread)."""
        with self._lock:
            if self._closed:
                return
            if fr.adc is not None:
                self._files[fr.radar].write(self._layout.to_bytes(fr.adc))
                self._stamps[fr.radar].append((fr.frame, fr.timestamp_s))
                return
            cloud = fr.cloud
            if cloud.frame != fr.frame or cloud.timestamp_s != fr.timestamp_s:
                cloud = type(cloud)(cloud.points, fr.frame, fr.timestamp_s)
            self._clouds[fr.radar].append(cloud)
            if len(self._clouds[fr.radar]) >= self.chunk:
                self._flush_points(fr.radar)

    def _flush_points(self, radar):
        from fmcw.pointcloud import save_npz

        if self._clouds[radar]:
            save_npz(self.dir / radar / f"points_{self._chunks[radar]:05d}.npz", self._clouds[radar])
            self._chunks[radar] += 1
            self._clouds[radar] = []

    def skeleton(self, sk) -> None:
        with self._lock:
            if self._closed:
                return
            self._sk.append((sk["frame"], sk["timestamp_s"], sk["joints_m"]))
            if len(self._sk) >= self.chunk:
                self._flush_skeletons()
            self._people.extend((sk["frame"], sk["timestamp_s"], tid, j) for tid, j in sk.get("people", ()))
            if len(self._people) >= self.chunk:
                self._flush_people()

    def _flush_people(self):
        from pose.skeleton import JOINT_NAMES

        if self._people:
            np.savez_compressed(self.dir / f"people_{self._people_chunk:05d}.npz",
                                joints_m=np.stack([s[3] for s in self._people]).astype(np.float32),
                                track_id=np.array([s[2] for s in self._people], np.int32),
                                frame_index=np.array([s[0] for s in self._people], np.int64),
                                timestamp_s=np.array([s[1] for s in self._people], np.float64),
                                joint_names=np.array(JOINT_NAMES))
            self._people_chunk += 1
            self._people = []

    def _flush_skeletons(self):
        from pose.skeleton import JOINT_NAMES

        if self._sk:
            np.savez_compressed(self.dir / f"skeletons_{self._sk_chunk:05d}.npz",
                                joints_m=np.stack([s[2] for s in self._sk]).astype(np.float32),
                                frame_index=np.array([s[0] for s in self._sk], np.int64),
                                timestamp_s=np.array([s[1] for s in self._sk], np.float64),
                                joint_names=np.array(JOINT_NAMES))
            self._sk_chunk += 1
            self._sk = []

    def close(self, metrics=None) -> None:
        """Write what is pending and the final ``live.json``; idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            for r, f in self._files.items():
                f.close()
                st = np.array(self._stamps[r], np.float64).reshape(-1, 2)
                np.savez(self.dir / r / "frames.npz", frame_index=st[:, 0].astype(np.int64), timestamp_s=st[:, 1])
            for r in ("R-1", "R-2"):
                self._flush_points(r)
            self._flush_skeletons()
            self._flush_people()
            self._write_header(metrics or {})


#: Largest ``live.json`` read back (the header and the final metrics: a few KB).
MAX_HEADER_BYTES = 4 << 20
_MOUNTING_KEYS = ("position_m", "yaw_deg", "pitch_deg", "roll_deg")


def _read_header(p: Path) -> dict:
    """``live.json``, read as untrusted input: a small regular file of the right format, with checked fields."""
    from fmcw.errors import FmcwError
    from fmcw.untrusted import excerpt, read_bounded

    path = p / "live.json"
    try:
        doc = json.loads(read_bounded(path, max_bytes=MAX_HEADER_BYTES, what="live recording header",
                                      folder=p).decode("utf-8"))
    except FmcwError as exc:
        raise CaptureError(str(exc)) from None
    except UnicodeDecodeError:
        raise CaptureError(f"{path}: not UTF-8 text") from None
    except RecursionError:
        raise CaptureError(f"{path}: not readable as JSON (nested too deeply)") from None
    except ValueError as exc:
        raise CaptureError(f"{path}: not readable as JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise CaptureError(f"{path}: not a live recording (format != {FORMAT!r})")
    if type(doc.get("version")) is not int or doc["version"] != 1:
        raise CaptureError(f"{path}: version {excerpt(doc.get('version'))} is not supported (known: 1)")
    for key in ("raw", "world"):
        if not isinstance(doc.get(key), bool):
            raise CaptureError(f"{path}: {key} = {excerpt(doc.get(key))} is not true or false")
    mounts = doc.get("mountings")
    if not isinstance(mounts, dict) or set(mounts) != {"R-1", "R-2"}:
        raise CaptureError(f"{path}: mountings = {excerpt(mounts)} is not an object of R-1's and R-2's")
    for r, m in mounts.items():
        if not isinstance(m, dict) or not set(m) <= set(_MOUNTING_KEYS):
            raise CaptureError(f"{path}: mountings.{r} = {excerpt(m)} is not a mounting ({', '.join(_MOUNTING_KEYS)})")
        pos = m.get("position_m", [0.0, 0.0, 0.0])
        nums = (pos if isinstance(pos, list) and len(pos) == 3 else [None]) + [m.get(k, 0.0) for k in _MOUNTING_KEYS[1:]]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in nums):
            raise CaptureError(f"{path}: mountings.{r} = {excerpt(m)} is not a mounting (3 finite coordinates in m, "
                               "finite angles in degrees)")
    return doc


def _read_frame_stamps(path: Path):
    """``(frame_index int64, timestamp_s float64)`` of a raw recording's ``frames.npz``, through the checked reader."""
    from fmcw.limits import check_limit
    from fmcw.pointcloud import CheckedNpz

    with CheckedNpz(path, what="frame list") as npz:
        for key, kinds in (("frame_index", "iu"), ("timestamp_s", "fiu")):
            if key not in npz:
                raise CaptureError(f"{path}: no {key!r} array (a frame list has frame_index and timestamp_s)")
            shape, dtype = npz.headers[key]
            if len(shape) != 1 or dtype.kind not in kinds:
                raise CaptureError(f"{path}: {key!r} must be a 1-D {'integer' if kinds == 'iu' else 'numeric'} "
                                   f"array, got shape {shape} dtype {dtype}")
        n = npz.headers["frame_index"][0][0]
        if npz.headers["timestamp_s"][0][0] != n:
            raise CaptureError(f"{path}: {n} frame indices but {npz.headers['timestamp_s'][0][0]} timestamps")
        check_limit("max_frames", n, what=f"{path}: frame list")
        return npz.read("frame_index").astype(np.int64), npz.read("timestamp_s").astype(np.float64)


def open_recording(path) -> dict:
    """Read a :class:`Recorder` folder: ``{"cfg", "raw", "world", "mountings", "streams"}`` for :class:`live.sources.ReplaySource`.

    Everything is read as untrusted input: ``live.json`` size-capped with its
    fields checked, ``frames.npz`` and the point chunks through
    :class:`fmcw.pointcloud.CheckedNpz`, ``profile.cfg`` as ``--cfg`` is.

    Raises
    ------
    CaptureError
    """
    from fmcw.config import RadarConfig

    p = Path(path)
    doc = _read_header(p)
    cfg = None
    if (p / "profile.cfg").is_file():
        cfg = RadarConfig.from_file(p / "profile.cfg")
    try:
        mountings = {r: Mounting(**m) for r, m in doc["mountings"].items()}
    except (KeyError, TypeError, AttributeError, ValueError) as exc:
        raise CaptureError(f"{p / 'live.json'}: bad mountings ({exc})") from None
    streams = {}
    raw = doc["raw"]
    for r in ("R-1", "R-2"):
        if raw:
            from fmcw.capture import open_capture

            if cfg is None:
                raise CaptureError(f"{p}: a raw recording needs profile.cfg")
            cap = open_capture(p / r / "adc_data.bin", cfg)
            idx, ts = _read_frame_stamps(p / r / "frames.npz")
            n = min(len(cap), idx.size)
            streams[r] = [("adc", k, float(ts[k]), cap) for k in range(n)]
        else:
            from fmcw.pointcloud import load_npz

            clouds = [c for f in sorted((p / r).glob("points_*.npz")) for c in load_npz(f)]
            streams[r] = [("cloud", int(c.frame), float(c.timestamp_s), c) for c in clouds]
    return {"cfg": cfg, "raw": raw, "world": doc["world"], "mountings": mountings, "streams": streams}
