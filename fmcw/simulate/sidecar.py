"""The sidecar JSON written beside simulated captures.

One file (``scene.json``) per simulation run::

    {
      "format": "fmcw-simulate-sidecar", "version": 1,
      "created_utc": "...", "toolkit_version": "...",
      "config": {"text": "<the .cfg text>", "source": "..."},
      "simulation": {"mode": "fast", "seed": 0, "noise": true, ...},
      "scene": {... radars, people, clutter, points ...},
      "radars": [{"name": "R-1", "board": ..., "mounting": ..., "frontend": ...,
                  "capture": {"format": "studio", "files": ["R-1/adc_data.bin"],
                              "sidecar": "R-1/adc_data.bin.json", "profile": "R-1/adc_data.bin.cfg"}},
                 ...],
      "frames": {"n_frames": N, "frame_period_s": ..., "start_utc": "...",
                 "frame_start_s": [...], "frame_start_utc": [...], "pose_time_s": [...]},
      "ground_truth": {"file": "skeleton.npz", "joint_names": [...], "axes": "..."},
      "tracking_boxes": {"boundary_boxes": [[x0, x1, y0, y1, z0, z1]], "static_boxes": [[...]]}
    }

``tracking_boxes`` (:func:`fmcw.simulate.scene.room_boxes`: the simulated
room) is what ``fmcw track --scene-boxes SCENE/`` reads; runs written
before it existed have none.

Each capture also has its own profile copy and sidecar beside it
(:func:`fmcw.capture.write_capture_profile`): that is what readers use;
``config.text`` here is kept for older readers (and is read by
:func:`fmcw.capture.find_capture_profile` for runs written before the
per-capture sidecars existed).

Times: ``frame_start_s`` is frame ``k``'s start on the simulation clock
(``k · frame_period_s``); ``frame_start_utc`` adds it to ``start_utc`` (ISO
8601, microseconds, ``Z``); ``pose_time_s`` is when the ground-truth
skeleton of that frame holds (the centre of the frame's active chirps).
"""

from __future__ import annotations

import datetime as _dt
import json
from pathlib import Path

import numpy as np

from ..errors import FmcwError, ParameterError

__all__ = ["SIDECAR_FORMAT", "SIDECAR_VERSION", "write_sidecar", "read_sidecar", "utc_iso", "parse_utc"]

SIDECAR_FORMAT = "fmcw-simulate-sidecar"
SIDECAR_VERSION = 1


def utc_iso(t: _dt.datetime) -> str:
    """``2024-01-02T03:04:05.123456Z`` for an aware or naive-UTC datetime."""
    if t.tzinfo is not None:
        t = t.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    return t.strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def parse_utc(text: str) -> _dt.datetime:
    """Parse an ISO 8601 time (``Z`` or an offset; naive means UTC) to an aware UTC datetime.

    Examples
    --------
    >>> utc_iso(parse_utc("2024-05-01T12:00:00+02:00"))
    '2024-05-01T10:00:00.000000Z'
    """
    s = str(text).strip()
    if s.endswith("Z") or s.endswith("z"):
        s = s[:-1] + "+00:00"
    try:
        t = _dt.datetime.fromisoformat(s)
    except ValueError:
        raise ParameterError(f"start time = {text!r} is not an ISO 8601 time (e.g. 2024-05-01T12:00:00Z)") from None
    if t.tzinfo is None:
        t = t.replace(tzinfo=_dt.timezone.utc)
    return t.astimezone(_dt.timezone.utc)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if np.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    if isinstance(obj, Path):
        return obj.as_posix()
    return obj


def write_sidecar(path, *, cfg, scene, n_frames: int, start_utc: _dt.datetime, frame_start_s, pose_time_s,
                  simulation: dict, captures: dict, ground_truth: dict | None = None,
                  tracking_boxes: dict | None = None) -> Path:
    """Write the sidecar JSON.

    Parameters
    ----------
    path : path-like
        Output file (``scene.json``).
    cfg : RadarConfig
        Its ``to_text()`` is stored.
    scene : Scene
    n_frames : int
    start_utc : datetime
        UTC time of frame 0's start.
    frame_start_s, pose_time_s : sequence of float
        Per frame, simulation clock.
    simulation : dict
        Mode, seed and the other knobs of the run.
    captures : dict
        ``{radar name: {"format": ..., "files": [relative paths]}}``.
    ground_truth : dict, optional
        Where the skeletons are and what they mean.
    tracking_boxes : dict, optional
        The group tracker's boundary and static boxes of the scene (``fmcw track --scene-boxes``).
    """
    from .. import __version__

    frame_start_s = np.asarray(frame_start_s, dtype=np.float64)
    if frame_start_s.shape != (int(n_frames),):
        raise ParameterError(f"frame_start_s has {frame_start_s.size} entries; n_frames = {n_frames}")
    start = start_utc.astimezone(_dt.timezone.utc) if start_utc.tzinfo else start_utc
    stamps = [utc_iso(start + _dt.timedelta(microseconds=round(float(t) * 1e6))) for t in frame_start_s]
    cfg_text = cfg.to_text()
    radars = []
    for r in scene.radars:
        d = r.to_json_dict()
        d["capture"] = captures.get(r.name)
        radars.append(d)
    doc = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "created_utc": utc_iso(_dt.datetime.now(_dt.timezone.utc)),
        "toolkit_version": __version__,
        "config": {"text": cfg_text, "source": str(cfg.source)},
        "simulation": simulation,
        "scene": scene.to_json_dict(),
        "radars": radars,
        "frames": {
            "n_frames": int(n_frames),
            "frame_period_s": float(cfg.timing.frame_period_s),
            "start_utc": utc_iso(start),
            "frame_start_s": frame_start_s,
            "frame_start_utc": stamps,
            "pose_time_s": np.asarray(pose_time_s, dtype=np.float64),
        },
        "ground_truth": ground_truth,
    }
    if tracking_boxes is not None:
        doc["tracking_boxes"] = tracking_boxes
    path = Path(path)
    path.write_text(json.dumps(_jsonable(doc), indent=1) + "\n", encoding="utf-8")
    return path


def read_sidecar(path) -> dict:
    """Read a sidecar written by :func:`write_sidecar`.

    Raises
    ------
    FmcwError
        When the file is not JSON or not a sidecar of a known version.
    """
    from ..capture.profile import _LISTING_MAX_BYTES, read_sidecar_json
    from ..untrusted import excerpt

    path = Path(path)
    doc = read_sidecar_json(path, what="simulation sidecar", max_bytes=_LISTING_MAX_BYTES)  # a small regular file, no link out of its folder
    if not isinstance(doc, dict) or doc.get("format") != SIDECAR_FORMAT:
        raise FmcwError(f"{path}: format is {excerpt(doc.get('format')) if isinstance(doc, dict) else None}; "
                        f"expected {SIDECAR_FORMAT!r}")
    if doc.get("version") != SIDECAR_VERSION:
        raise FmcwError(f"{path}: sidecar version {doc.get('version')!r} is not supported (known: {SIDECAR_VERSION})")
    return doc
