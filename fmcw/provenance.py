"""Where a point cloud came from: source, profile, chain settings, mounting.

A point file (``fmcw process``, ``fmcw board stream``, ``fmcw board parse``)
carries one provenance record, and a pose checkpoint carries the record of
its training clouds, so that a model is never fed clouds made differently
from those it learnt on without being told.

The record is a JSON object (plain data; ``None`` means *not known*):

``format``, ``version``
    ``"fmcw-point-provenance"``, 1.
``producer``
    The command or function that made the clouds (``"fmcw process"``, ...).
``source``
    ``{"path", "size_bytes"}`` of the capture or recording read, or None.
``profile``
    ``{"source", "text"}``: the chirp profile's origin and its ``.cfg`` text
    (None when the clouds were made without one, e.g. ``board stream``
    without ``--cfg``).
``board``
    Antenna geometry name (e.g. ``"AWR1642BOOST"``) or None.
``chain``
    Processing settings: ``peak_grouping`` (bool), ``peak_grouping_range``,
    ``peak_grouping_doppler``, ``clutter_removal`` (bool), ``detection``,
    ``cfar`` (per direction: mode, guard and window cells, threshold, domain),
    ``cfar_fov_range_m``, ``cfar_fov_velocity_mps``, ``aoa_fov_deg``
    (min/max azimuth, min/max elevation), ``extended_velocity``,
    ``multi_obj_threshold``, ``range_bias_m``. ``"on_chip": true`` for TI's
    demo firmware.
``mounting``
    ``{"position_m", "yaw_deg", "pitch_deg", "roll_deg", "axes"}``; ``axes``
    is ``"board"`` (no mounting: the board's own frame) or ``"world"``.
``power_fields``
    Point fields that carry a power value (``rcs_db``, ``snr_db``, ...).
``toolkit_version``
    :data:`fmcw.__version__` of the toolkit that wrote the record.

In an NPZ the record is the member ``provenance``: the UTF-8 JSON text as a
1-D ``uint8`` array (a plain array, so ``numpy.load(allow_pickle=False)``
reads it; :func:`decode_provenance` turns it back).

:func:`compare_provenance` says which of the fields that change what a pose
model sees differ (:data:`POSE_FIELDS`: peak grouping, clutter removal,
mounting, power field).

Examples
--------
>>> from fmcw.config import RadarConfig
>>> from fmcw.chain import Chain
>>> rec = chain_provenance(Chain(RadarConfig.default(), peak_grouping=False), producer="doc")
>>> rec["chain"]["peak_grouping"], rec["mounting"]["axes"]
(False, 'board')
>>> decode_provenance(encode_provenance(rec)) == rec
True
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from .errors import CaptureError, ParameterError
from .pointcloud import POWER_FIELDS
# the record's stored form (format, member name, encoding, schema) has a module of its own
from .provenance_record import (
    MAX_PROVENANCE_BYTES,
    NPZ_KEY,
    PROVENANCE_FORMAT as FORMAT,
    PROVENANCE_VERSION as VERSION,
    check_provenance,
    decode_provenance,
    encode_provenance,
)

__all__ = [
    "FORMAT",
    "VERSION",
    "NPZ_KEY",
    "POSE_FIELDS",
    "POWER_FIELDS",
    "chain_provenance",
    "onchip_provenance",
    "mounting_record",
    "source_record",
    "encode_provenance",
    "decode_provenance",
    "check_provenance",
    "pose_summary",
    "pose_chain_options",
    "pose_power_field",
    "compare_provenance",
    "describe_value",
]

#: Fields of a pose summary whose mismatch changes what a model sees.
POSE_FIELDS = ("peak_grouping", "clutter_removal", "mounting", "mounting_r2", "power_field")
#: Tolerances when comparing mountings.
MOUNT_POSITION_TOL_M = 0.01
MOUNT_ANGLE_TOL_DEG = 0.5
#: Characters of a value :func:`describe_value` writes into a message.
_MAX_DESCRIBED_CHARS = 120


def _version() -> str:
    from . import __version__

    return str(__version__)


def source_record(path) -> dict | None:
    """``{"path", "size_bytes"}`` of a source file (size None when it cannot be examined)."""
    if path is None:
        return None
    import stat

    p = os.fspath(path)
    try:
        st = os.stat(p)
    except OSError:  # a URL such as loop:// or a port that is gone
        return {"path": p, "size_bytes": None}
    return {"path": os.path.abspath(p), "size_bytes": st.st_size if stat.S_ISREG(st.st_mode) else None}


def mounting_record(mounting) -> dict:
    """A :class:`fmcw.boards.Mounting` (or None: the board's own frame) as plain data."""
    if mounting is None:
        return {"position_m": [0.0, 0.0, 0.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0, "axes": "board"}
    d = mounting.to_json_dict()
    return {"position_m": [float(v) for v in d["position_m"]], "yaw_deg": float(d["yaw_deg"]),
            "pitch_deg": float(d["pitch_deg"]), "roll_deg": float(d["roll_deg"]), "axes": "world"}


def _profile_record(cfg) -> dict | None:
    if cfg is None:
        return None
    return {"source": str(cfg.source), "text": cfg.to_text(header=False)}


def _cfar_record(p) -> dict:
    return {"mode": p.mode, "guard_cells": int(p.guard_cells), "window_cells": int(p.window_cells),
            "threshold": float(p.threshold), "domain": p.domain, "cyclic": bool(p.cyclic)}


def _pair(v):
    return None if v is None else [float(x) for x in v]


def chain_provenance(chain, *, source=None, producer: str = "fmcw.chain", board_name=None) -> dict:
    """The provenance record of clouds made by ``chain`` (a :class:`fmcw.chain.Chain`) from ``source``."""
    s = chain.settings
    fov_r = None
    if s.fov_range_bins is not None:
        fov_r = [s.fov_range_bins[0] * s.range_bin_m, s.fov_range_bins[1] * s.range_bin_m]
    return {
        "format": FORMAT,
        "version": VERSION,
        "producer": producer,
        "source": source_record(source),
        "profile": _profile_record(chain.cfg),
        "board": board_name or getattr(chain.board, "name", None),
        "chain": {
            "on_chip": False,
            "peak_grouping": bool(s.group_in_range or s.group_in_doppler),
            "peak_grouping_range": bool(s.group_in_range),
            "peak_grouping_doppler": bool(s.group_in_doppler),
            "clutter_removal": bool(s.clutter_removal),
            "detection": s.detection,
            "cfar": {"range": _cfar_record(s.cfar_range), "doppler": _cfar_record(s.cfar_doppler)},
            "cfar_fov_range_m": fov_r,
            "cfar_fov_velocity_mps": _pair(s.fov_velocity_mps),
            "aoa_fov_deg": _pair(s.aoa_fov_deg),
            "extended_velocity": bool(s.extended_velocity),
            "multi_obj_threshold": s.multi_obj_threshold,
            "range_bias_m": float(s.range_bias_m),
        },
        "mounting": mounting_record(chain.mounting),
        "power_fields": list(POWER_FIELDS),
        "toolkit_version": _version(),
    }


def onchip_provenance(cfg=None, *, source=None, producer: str = "fmcw board stream", mounting=None,
                      power_fields=("snr_db", "power_db", "rcs_db")) -> dict:
    """The provenance record of clouds computed by TI's demo firmware on the board.

    What the firmware did is read from the profile it ran (``cfg``); without
    one the chain settings are None (not known).
    """
    chain = {"on_chip": True, "peak_grouping": None, "peak_grouping_range": None, "peak_grouping_doppler": None,
             "clutter_removal": None, "detection": "log2", "cfar": None, "cfar_fov_range_m": None,
             "cfar_fov_velocity_mps": None, "aoa_fov_deg": None, "extended_velocity": None,
             "multi_obj_threshold": None, "range_bias_m": None}
    board = None
    if cfg is not None:
        proc = cfg.processing  # what the firmware was told to do, typed once by the profile
        pg = proc.peak_grouping
        if pg is not None and not isinstance(pg, bool):
            chain["peak_grouping_range"] = bool(pg.range_enabled)
            chain["peak_grouping_doppler"] = bool(pg.doppler_enabled)
            chain["peak_grouping"] = bool(pg.range_enabled or pg.doppler_enabled)
        elif isinstance(pg, bool):
            chain["peak_grouping"] = chain["peak_grouping_range"] = chain["peak_grouping_doppler"] = pg
        if proc.clutter_removal is not None:
            chain["clutter_removal"] = bool(proc.clutter_removal)
        cfar = {}
        for direction, p in (("range", proc.cfar_range), ("doppler", proc.cfar_doppler)):
            if p is not None:
                cfar[direction] = {"mode": p.average_mode, "guard_cells": int(p.guard_cells),
                                   "window_cells": int(p.window_cells), "threshold_db": float(p.threshold_db),
                                   "cyclic": bool(p.cyclic)}
        chain["cfar"] = cfar or None
        chain["cfar_fov_range_m"] = _pair(proc.cfar_fov_range_m)
        chain["cfar_fov_velocity_mps"] = _pair(proc.cfar_fov_velocity_mps)
        if proc.aoa_fov is not None:
            a = proc.aoa_fov
            chain["aoa_fov_deg"] = [float(a.min_azimuth_deg), float(a.max_azimuth_deg),
                                    float(a.min_elevation_deg), float(a.max_elevation_deg)]
        if proc.extended_max_velocity is not None:
            chain["extended_velocity"] = bool(proc.extended_max_velocity)
        from .boards import board_for_config

        try:
            board = board_for_config(cfg).name
        except (ParameterError, ValueError, KeyError):  # a profile no known board runs: board unknown
            board = None
    return {
        "format": FORMAT,
        "version": VERSION,
        "producer": producer,
        "source": source_record(source),
        "profile": _profile_record(cfg),
        "board": board,
        "chain": chain,
        "mounting": mounting_record(mounting),
        "power_fields": list(power_fields),
        "toolkit_version": _version(),
    }


# ------------------------------------------------------------------ pose comparison


def pose_summary(record: dict | None, *, power_field=None, r2: dict | None = None) -> dict:
    """The fields of :data:`POSE_FIELDS` from a point record (and its R-2 record), None where unknown."""
    chain = (record or {}).get("chain") or {}
    out = {
        "peak_grouping": chain.get("peak_grouping"),
        "clutter_removal": chain.get("clutter_removal"),
        "mounting": (record or {}).get("mounting"),
        "mounting_r2": None if r2 is None else r2.get("mounting"),
        "power_field": power_field,
    }
    if r2 is not None:
        c2 = r2.get("chain") or {}
        for key in ("peak_grouping", "clutter_removal"):
            if c2.get(key) != out[key]:
                out[key] = {"R-1": out[key], "R-2": c2.get(key)}
    return out


def describe_value(key: str, value) -> str:
    """A short human text of a summary value."""
    if value is None:
        return "unknown"
    if key.startswith("mounting") and isinstance(value, dict):
        if value.get("axes") == "board":
            return "none (board frame)"
        pos = ",".join(f"{float(v):g}" for v in list(value.get("position_m", ()))[:3])
        return (f"position {pos} m, yaw {float(value.get('yaw_deg', 0)):g}°, pitch "
                f"{float(value.get('pitch_deg', 0)):g}°, roll {float(value.get('roll_deg', 0)):g}°")
    if isinstance(value, bool):
        return "on" if value else "off"
    text = json.dumps(value) if isinstance(value, (dict, list)) else str(value)
    return text if len(text) <= _MAX_DESCRIBED_CHARS else text[:_MAX_DESCRIBED_CHARS] + "..."


def _mount_equal(a, b) -> bool:
    try:
        pa, pb = np.asarray(a["position_m"], float), np.asarray(b["position_m"], float)
        if pa.shape != (3,) or pb.shape != (3,) or np.max(np.abs(pa - pb)) > MOUNT_POSITION_TOL_M:
            return False
        for k in ("yaw_deg", "pitch_deg", "roll_deg"):
            d = (float(a[k]) - float(b[k]) + 180.0) % 360.0 - 180.0
            if not math.isfinite(d) or abs(d) > MOUNT_ANGLE_TOL_DEG:
                return False
    except (KeyError, TypeError, ValueError):
        return False
    return True


def compare_provenance(trained: dict, given: dict, *, fields=POSE_FIELDS) -> tuple:
    """``(mismatches, unknown)`` between a model's training summary and an input's.

    Each entry is ``(field, trained value, given value)``. A field the
    training side does not know (None) is not compared; one it knows and the
    input does not is *unknown*.
    """
    mismatches, unknown = [], []
    for key in fields:
        t, g = trained.get(key), given.get(key)
        if t is None:
            continue
        if g is None:
            unknown.append((key, t, g))
        elif key.startswith("mounting"):
            if not _mount_equal(t, g):
                mismatches.append((key, t, g))
        elif t != g:
            mismatches.append((key, t, g))
    return mismatches, unknown


def pose_chain_options(summary: dict | None, radar: str = "R-1") -> dict:
    """The :class:`fmcw.chain.Chain` keywords that make clouds as a pose model's training clouds were made.

    ``summary`` is the model's :func:`pose_summary` (``info["provenance"]`` of a checkpoint); ``radar`` picks
    the R-1 or R-2 value where the two radars' clouds were made differently. A setting the summary does not
    know is left to the profile's own command.

    >>> pose_chain_options({"peak_grouping": False, "clutter_removal": {"R-1": True, "R-2": False}}, "R-2")
    {'peak_grouping': False, 'clutter_removal': False}
    """
    out = {}
    for key in ("peak_grouping", "clutter_removal"):
        value = (summary or {}).get(key)
        if isinstance(value, dict):
            value = value.get(radar)
        if isinstance(value, bool):
            out[key] = value
    return out


def pose_power_field(summary: dict | None) -> str:
    """The point field a pose model's images took their power from (:data:`POWER_FIELDS`; the default when
    its summary does not say)."""
    from .pointcloud import DEFAULT_POWER_FIELD

    value = (summary or {}).get("power_field")
    return value if value in POWER_FIELDS else DEFAULT_POWER_FIELD
