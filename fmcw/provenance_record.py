"""The provenance record as files store it: its NPZ form (UTF-8 JSON in a ``uint8`` member) and its schema.

A point file, a track file and a checkpoint's data record carry one such
record (:mod:`fmcw.provenance` builds and compares them). Records come from
files someone else may have written, so :func:`decode_provenance` checks the
size before parsing and every field's type and length after
(:func:`check_provenance`), and a message quotes only a short escaped
excerpt of a bad value. This module imports neither :mod:`fmcw.pointcloud`
nor :mod:`fmcw.provenance`, which both use it.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .errors import CaptureError, ParameterError
from .untrusted import excerpt

__all__ = ["PROVENANCE_FORMAT", "PROVENANCE_VERSION", "NPZ_KEY", "MAX_PROVENANCE_BYTES",
           "encode_provenance", "decode_provenance", "check_provenance"]

#: The provenance record (:mod:`fmcw.provenance`) as a point file stores it: format name and version, the
#: NPZ member, the largest text accepted (a profile is at most 1 MiB).
PROVENANCE_FORMAT = "fmcw-point-provenance"
PROVENANCE_VERSION = 1
NPZ_KEY = "provenance"
MAX_PROVENANCE_BYTES = 4 << 20


def encode_provenance(record: dict) -> np.ndarray:
    """The record as UTF-8 JSON in a 1-D ``uint8`` array (the NPZ member :data:`NPZ_KEY`)."""
    if not isinstance(record, dict):
        raise ParameterError(f"provenance must be a dict, got {type(record).__name__}")
    try:
        text = json.dumps(record, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"provenance is not plain JSON data: {exc}") from None
    return np.frombuffer(text.encode("utf-8"), dtype=np.uint8).copy()


def decode_provenance(array, *, what: str = "provenance", expected_format: str = PROVENANCE_FORMAT) -> dict:
    """The record stored by :func:`encode_provenance`, its schema checked by :func:`check_provenance`.

    ``expected_format`` is the record's ``format`` (a track file's is ``"fmcw-tracks"``).

    Raises
    ------
    CaptureError
        Naming ``what``, when it is not such a record.
    """
    a = np.asarray(array)
    if a.dtype.kind == "U" and a.ndim == 0:  # tolerated: the text as a 0-d string array
        raw = str(a[()]).encode("utf-8")
    elif a.dtype == np.uint8 and a.ndim == 1:
        raw = a.tobytes()
    else:
        raise CaptureError(f"{what}: expected UTF-8 JSON as a 1-D uint8 array, got dtype {a.dtype} shape {a.shape}")
    if len(raw) > MAX_PROVENANCE_BYTES:
        raise CaptureError(f"{what}: {len(raw)} bytes is more than a provenance record holds "
                           f"({MAX_PROVENANCE_BYTES})")
    try:
        record = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise CaptureError(f"{what}: not valid UTF-8 JSON ({str(exc)[:120]})") from None
    check_provenance(record, what=what, expected_format=expected_format)
    return record


# ------------------------------------------------------------------ schema
# Every field is optional (older files lack some; None means not known), but one that is there has its type.
_BOOL, _NUM, _STR, _INT = "bool", "number", "str", "int"
_CHAIN_FIELDS = {
    "on_chip": _BOOL, "peak_grouping": _BOOL, "peak_grouping_range": _BOOL, "peak_grouping_doppler": _BOOL,
    "clutter_removal": _BOOL, "extended_velocity": _BOOL, "detection": _STR, "multi_obj_threshold": _NUM,
    "range_bias_m": _NUM, "cfar_fov_range_m": (_NUM, 2), "cfar_fov_velocity_mps": (_NUM, 2),
    "aoa_fov_deg": (_NUM, 4), "cfar": "cfar",
}
_CFAR_FIELDS = {"mode": _STR, "guard_cells": _INT, "window_cells": _INT, "threshold": _NUM, "threshold_db": _NUM,
                "domain": _STR, "cyclic": _BOOL}
_MOUNTING_FIELDS = {"position_m": (_NUM, 3), "yaw_deg": _NUM, "pitch_deg": _NUM, "roll_deg": _NUM, "axes": _STR}
#: Longest string a provenance field may hold (the profile text is bounded by the record's size).
_MAX_FIELD_CHARS = 4096
#: Most entries of ``power_fields``.
_MAX_POWER_FIELDS = 32


def _bad(what, key, value, want):
    return CaptureError(f"{what}: provenance {key} = {excerpt(value)} is not {want}")


def _check_value(what, key, value, kind):
    if value is None:
        return
    if kind == _BOOL:
        if not isinstance(value, bool):
            raise _bad(what, key, value, "true, false or null")
    elif kind in (_NUM, _INT):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                or (kind == _INT and (not isinstance(value, int) or value < 0)):
            raise _bad(what, key, value, "a finite number" if kind == _NUM else "a whole number >= 0")
    elif kind == _STR:
        if not isinstance(value, str) or len(value) > _MAX_FIELD_CHARS:
            raise _bad(what, key, value, f"a string of at most {_MAX_FIELD_CHARS} characters")
    elif isinstance(kind, tuple):
        item, n = kind
        if not isinstance(value, list) or len(value) != n:
            raise _bad(what, key, value, f"a list of {n} numbers")
        for k, v in enumerate(value):
            if v is None:
                raise _bad(what, f"{key}[{k}]", v, "a finite number")
            _check_value(what, f"{key}[{k}]", v, item)
    elif kind == "cfar":
        if not isinstance(value, dict) or not set(value) <= {"range", "doppler"}:
            raise _bad(what, key, value, "an object with 'range' and 'doppler' settings")
        for direction, settings in value.items():
            _check_object(what, f"{key}.{direction}", settings, _CFAR_FIELDS)


def _check_object(what, key, value, fields):
    if value is None:
        return
    if not isinstance(value, dict):
        raise _bad(what, key, value, "an object")
    for name, kind in fields.items():
        _check_value(what, f"{key}.{name}", value.get(name), kind)


def check_provenance(record, *, what: str = "provenance", expected_format: str = PROVENANCE_FORMAT) -> dict:
    """Refuse a record whose fields do not have the types and lengths this module writes.

    Every field may be missing or null (not known); one that is there must be
    what :func:`chain_provenance` / :func:`onchip_provenance` write: ``chain``
    an object of booleans, numbers and strings, ``aoa_fov_deg`` 4 numbers and
    the field-of-view pairs 2, ``mounting.position_m`` 3 finite numbers and
    the angles finite numbers, ``power_fields`` a list of names, ``version``
    :data:`PROVENANCE_VERSION`. Keys it does not know are kept.

    Raises
    ------
    CaptureError
        Naming the field and a short escaped excerpt of its value.
    """
    if not isinstance(record, dict) or record.get("format") != expected_format:
        kind = "point-file provenance" if expected_format == PROVENANCE_FORMAT else f"{expected_format} provenance"
        raise CaptureError(f"{what}: not a {kind} record (format != {expected_format!r})")
    version = record.get("version")
    if version is not None and (type(version) is not int or version != PROVENANCE_VERSION):
        raise CaptureError(f"{what}: provenance version {excerpt(version)} is not supported (known: {PROVENANCE_VERSION})")
    for key in ("producer", "board", "toolkit_version"):
        _check_value(what, key, record.get(key), _STR)
    _check_object(what, "source", record.get("source"), {"path": _STR})
    size = (record.get("source") or {}).get("size_bytes")
    _check_value(what, "source.size_bytes", size, _INT)
    prof = record.get("profile")
    if prof is not None:
        if not isinstance(prof, dict) or not isinstance(prof.get("text"), str):
            raise _bad(what, "profile", prof, "an object with the profile's 'text'")
        _check_value(what, "profile.source", prof.get("source"), _STR)
    _check_object(what, "chain", record.get("chain"), _CHAIN_FIELDS)
    _check_object(what, "mounting", record.get("mounting"), _MOUNTING_FIELDS)
    axes = (record.get("mounting") or {}).get("axes")
    if axes not in (None, "board", "world"):
        raise _bad(what, "mounting.axes", axes, "'board' or 'world'")
    power = record.get("power_fields")
    if power is not None and (not isinstance(power, list) or len(power) > _MAX_POWER_FIELDS
                              or not all(isinstance(f, str) and len(f) <= 64 for f in power)):
        raise _bad(what, "power_fields", power, f"a list of at most {_MAX_POWER_FIELDS} field names")
    return record
