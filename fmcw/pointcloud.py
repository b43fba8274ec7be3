"""Point clouds: the output of the radar chain and of the TI demo's UART.

A :class:`PointCloud` holds the detections of one frame as a numpy structured
array with the fields of :data:`POINT_DTYPE` (units in the names, SI inside).
Sequences of clouds are stored in NPZ files with one array per field plus
frame offsets and a provenance record (:func:`save_npz`, :func:`load_npz`,
:func:`read_provenance`; :mod:`fmcw.provenance`).

Point files come from outside, so they are read as untrusted: every member's
declared shape and dtype is checked from its ``.npy`` header against
:mod:`fmcw.limits` before anything is read (:class:`CheckedNpz`), and any
damage (a truncated archive, corrupt deflate data, string, 0-d or object
arrays, wrong dtypes or shapes) is a :class:`~fmcw.errors.CaptureError`
naming the file and the member.

Conventions (TI's demo and ``../shared/DESIGN.md``): x to the right of the
board, y along boresight (depth), z up; azimuth positive towards +x;
radial velocity positive for a target moving away;
x = R·cos(el)·sin(az), y = R·cos(el)·cos(az), z = R·sin(el).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass

import numpy as np
from numpy.lib import format as npy_format

from .errors import CaptureError, FmcwError, ParameterError
from .limits import check_limit
from .provenance_record import (MAX_PROVENANCE_BYTES, NPZ_KEY, PROVENANCE_FORMAT, PROVENANCE_VERSION,  # noqa: F401
                                decode_provenance, encode_provenance)
from .untrusted import open_untrusted

__all__ = [
    "POINT_DTYPE",
    "POINT_FIELDS",
    "POWER_FIELDS",
    "DEFAULT_POWER_FIELD",
    "PointCloud",
    "cartesian_from_spherical",
    "save_npz",
    "load_npz",
    "read_provenance",
    "CheckedNpz",
    "read_point_arrays",
]

#: One detected point. Angles in radians, powers in dB, RCS per the paper
#: (``rcs_db`` = 20·log10(4πR²A)) and calibrated (``rcs_dbsm``).
POINT_DTYPE = np.dtype(
    [
        ("x_m", "f4"),
        ("y_m", "f4"),
        ("z_m", "f4"),
        ("velocity_mps", "f4"),
        ("range_m", "f4"),
        ("azimuth_rad", "f4"),
        ("elevation_rad", "f4"),
        ("snr_db", "f4"),
        ("power_db", "f4"),
        ("rcs_db", "f4"),
        ("rcs_dbsm", "f4"),
        ("range_bin", "i4"),
        ("doppler_bin", "i4"),
        ("frame", "i8"),
        ("timestamp_s", "f8"),
    ]
)
POINT_FIELDS = tuple(POINT_DTYPE.names)
#: Point fields that can serve as a point's power (the power channel of the pose images).
POWER_FIELDS = ("rcs_db", "snr_db", "power_db", "rcs_dbsm")
#: The power of a point when nothing says otherwise (a model's checkpoint records the one it was trained
#: with, and ``fmcw pose predict`` and ``fmcw live`` use that). The mm-Pose paper's power channel is the
#: reflected power normalised by range, the RCS value ``20·log10(4πR²A)`` (``rcs_db``): a property of the
#: reflector at its place. ``snr_db`` also carries the noise floor that CFAR estimated around the point
#: (clutter, neighbouring detections, the board's noise figure), so the same body gives other values on
#: another board or in another room; ``power_db`` falls with range as R⁻⁴.
DEFAULT_POWER_FIELD = "rcs_db"


def cartesian_from_spherical(range_m, azimuth_rad, elevation_rad):
    """Return ``(x, y, z)`` in metres from range, azimuth and elevation.

    Examples
    --------
    >>> x, y, z = cartesian_from_spherical(2.0, np.pi / 2, 0.0)
    >>> round(float(x), 6), round(float(y), 6), round(float(z), 6)
    (2.0, 0.0, 0.0)
    """
    r = np.asarray(range_m)
    az = np.asarray(azimuth_rad)
    el = np.asarray(elevation_rad)
    cos_el = np.cos(el)
    return r * cos_el * np.sin(az), r * cos_el * np.cos(az), r * np.sin(el)


@dataclass
class PointCloud:
    """The detections of one frame.

    Parameters
    ----------
    points : numpy.ndarray
        Structured array of dtype :data:`POINT_DTYPE`, shape ``(n_points,)``.
    frame : int
        Frame index within the capture or stream.
    timestamp_s : float
        Frame time in seconds (UTC epoch for recordings, 0-based for files).

    Examples
    --------
    >>> pc = PointCloud.from_fields(range_m=[1.0, 2.0], azimuth_rad=[0.0, 0.1])
    >>> len(pc), pc.xyz.shape
    (2, (2, 3))
    """

    points: np.ndarray
    frame: int = 0
    timestamp_s: float = 0.0

    def __post_init__(self):
        pts = np.asarray(self.points)
        if pts.dtype != POINT_DTYPE or pts.ndim != 1:
            raise ParameterError(
                f"points must be a 1-D structured array of POINT_DTYPE, got dtype {pts.dtype} "
                f"with shape {pts.shape}"
            )
        self.points = pts

    @classmethod
    def empty(cls, frame: int = 0, timestamp_s: float = 0.0) -> "PointCloud":
        """A cloud with no points."""
        return cls(np.zeros(0, POINT_DTYPE), frame, timestamp_s)

    @classmethod
    def from_fields(cls, frame: int = 0, timestamp_s: float = 0.0, **fields) -> "PointCloud":
        """Build a cloud from per-point arrays named like :data:`POINT_FIELDS`.

        Missing fields are zero, except that ``x_m``/``y_m``/``z_m`` are
        computed from ``range_m``/``azimuth_rad``/``elevation_rad`` when only
        the spherical ones are given, and ``frame``/``timestamp_s`` columns are
        filled from the cloud's own values.
        """
        unknown = set(fields) - set(POINT_FIELDS)
        if unknown:
            raise ParameterError(f"unknown point fields {sorted(unknown)}; allowed: {POINT_FIELDS}")
        lengths = {k: np.size(v) for k, v in fields.items()}
        if len(set(lengths.values())) > 1:
            raise ParameterError(f"point fields differ in length: {lengths}")
        n = next(iter(lengths.values()), 0)
        pts = np.zeros(n, POINT_DTYPE)
        for name, values in fields.items():
            pts[name] = np.asarray(values).reshape(-1)
        if "range_m" in fields and not {"x_m", "y_m", "z_m"} & set(fields):
            pts["x_m"], pts["y_m"], pts["z_m"] = cartesian_from_spherical(
                pts["range_m"], pts["azimuth_rad"], pts["elevation_rad"]
            )
        if "frame" not in fields:
            pts["frame"] = frame
        if "timestamp_s" not in fields:
            pts["timestamp_s"] = timestamp_s
        return cls(pts, frame, timestamp_s)

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def __getattr__(self, name):
        # Column access: ``pc.range_m`` is ``pc.points["range_m"]``.
        if name in POINT_FIELDS:
            return self.points[name]
        raise AttributeError(name)

    @property
    def xyz(self) -> np.ndarray:
        """Positions, float32 of shape ``(n_points, 3)``, metres."""
        return np.stack([self.points["x_m"], self.points["y_m"], self.points["z_m"]], axis=-1)

    @property
    def structured(self) -> np.ndarray:
        """The structured-array view (no copy)."""
        return self.points

    def to_json_dict(self) -> dict:
        """One JSON-ready object: frame, timestamp and the list of points."""
        return {
            "frame": int(self.frame),
            "timestamp_s": float(self.timestamp_s),
            "points": [
                {name: p[name].item() for name in POINT_FIELDS} for p in self.points
            ],
        }


def save_npz(path, clouds, *, provenance: dict | None = None) -> None:
    """Write clouds as one array per field plus ``frame_offsets`` and the provenance record.

    Layout: every field of :data:`POINT_DTYPE` as a concatenated 1-D array;
    ``frame_offsets`` (int64, ``n_frames + 1``) so that the points of frame
    ``k`` are ``[frame_offsets[k], frame_offsets[k+1])``; ``frame_index``
    (int64) and ``frame_timestamp_s`` (float64) per frame; ``provenance``
    (:func:`fmcw.provenance.encode_provenance`: UTF-8 JSON as ``uint8``) when
    given. Writers of point files (``fmcw process``, ``fmcw board stream``,
    ``fmcw board parse``) always give it.

    The file is written beside ``path`` and renamed into place, so a failed
    write leaves no partial file and never replaces what was there.
    """
    clouds = list(clouds)
    counts = np.array([len(c) for c in clouds], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    allpts = np.concatenate([c.points for c in clouds]) if clouds else np.zeros(0, POINT_DTYPE)
    arrays = {name: allpts[name] for name in POINT_FIELDS}
    arrays["frame_offsets"] = offsets
    arrays["frame_index"] = np.array([c.frame for c in clouds], dtype=np.int64)
    arrays["frame_timestamp_s"] = np.array([c.timestamp_s for c in clouds], dtype=np.float64)
    if provenance is not None:
        arrays[NPZ_KEY] = encode_provenance(provenance)
    _write_npz_atomic(path, arrays)


def _write_npz_atomic(path, arrays) -> None:
    from .atomicio import atomic_output

    with atomic_output(path, "wb", what="-o") as handle:
        np.savez_compressed(handle, **arrays)


#: Zip members a point NPZ may have at most (each costs a header read).
MAX_NPZ_MEMBERS = 1024


class CheckedNpz:
    """An NPZ opened as untrusted input: members' headers checked before any array is read.

    Opening reads the zip directory and every ``.npy`` header (never the
    data): an object dtype, an unreadable header, or a member whose declared
    size exceeds what the archive holds or ``max_array_bytes``
    (:mod:`fmcw.limits`) is refused at once. :meth:`read` then reads one
    member, turning corrupt deflate data, CRC errors and truncation into
    :class:`~fmcw.errors.CaptureError`.

    Parameters
    ----------
    path : path-like
        The file (FIFOs and devices are refused, :func:`fmcw.untrusted.open_untrusted`).
    what : str
        What the file is, for messages (``"point file"``).
    error : type
        :class:`~fmcw.errors.FmcwError` subclass raised (default :class:`CaptureError`).

    Attributes
    ----------
    headers : dict
        Member name (without ``.npy``) -> ``(shape, dtype)``.
    """

    def __init__(self, path, *, what: str = "point file", error=CaptureError):
        self.path = os.fspath(path)
        self.what = what
        self.error = error
        self._fh = open_untrusted(self.path, what=what)
        try:
            try:
                self._zip = zipfile.ZipFile(self._fh)
            except (zipfile.BadZipFile, zlib.error, OSError, ValueError, EOFError, NotImplementedError) as exc:
                raise error(f"{self.path}: not a {what} (not a readable NPZ archive: {_first_line(exc)})") from None
            infos = self._zip.infolist()
            if len(infos) > MAX_NPZ_MEMBERS:
                raise error(f"{self.path}: {len(infos)} members, more than a {what} has ({MAX_NPZ_MEMBERS})")
            self._infos = {}
            self.headers = {}
            for info in infos:
                name = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
                self._infos[name] = info
                self.headers[name] = self._header(name, info)
        except BaseException:
            self.close()
            raise

    # -- context manager
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        z = getattr(self, "_zip", None)
        if z is not None:
            z.close()
        self._fh.close()

    def __contains__(self, name) -> bool:
        return name in self.headers

    def _fail(self, name, problem):
        return self.error(f"{self.path}: member {name!r}: {problem}")

    def _header(self, name, info):
        try:
            with self._zip.open(info) as fp:
                version = npy_format.read_magic(fp)
                if version == (1, 0):
                    shape, fortran, dtype = npy_format.read_array_header_1_0(fp)
                elif version in ((2, 0), (3, 0)):
                    shape, fortran, dtype = npy_format.read_array_header_2_0(fp)
                else:
                    raise ValueError(f"unsupported .npy format version {version}")
                header_len = fp.tell()
        except (ValueError, zlib.error, zipfile.BadZipFile, EOFError, OSError, NotImplementedError,
                SyntaxError, TypeError, RuntimeError) as exc:
            raise self._fail(name, f"not a readable .npy array ({_first_line(exc)})") from None
        if dtype.hasobject:
            raise self._fail(name, f"holds Python objects (dtype {dtype}); refused for safety")
        n_bytes = math.prod(int(d) for d in shape) * int(dtype.itemsize)
        if n_bytes + header_len > info.file_size:
            raise self._fail(name, f"declares {shape} of {dtype} ({n_bytes} bytes) but the archive holds "
                                   f"{max(0, info.file_size - header_len)} bytes of it (truncated or corrupt)")
        check_limit("max_array_bytes", n_bytes, what=f"{self.path}: member {name!r} of shape {shape}")
        return tuple(int(d) for d in shape), dtype

    def member_bytes(self, name) -> int:
        """Uncompressed bytes the zip directory declares for member ``name`` (header included)."""
        return int(self._infos[name].file_size)

    def array_bytes(self, name) -> int:
        """Bytes of the array that member ``name``'s ``.npy`` header declares."""
        shape, dtype = self.headers[name]
        return math.prod(shape) * int(dtype.itemsize)

    def read(self, name) -> np.ndarray:
        """Read member ``name`` (its header already checked)."""
        if name not in self._infos:
            raise self.error(f"{self.path}: no member {name!r} (a {self.what} has {sorted(self.headers)[:12]})")
        try:
            with self._zip.open(self._infos[name]) as fp:
                return npy_format.read_array(fp, allow_pickle=False)
        except (ValueError, zlib.error, zipfile.BadZipFile, EOFError, OSError, NotImplementedError) as exc:
            raise self._fail(name, f"cannot be read ({_first_line(exc)})") from None


def _first_line(exc) -> str:
    text = str(exc).strip()
    return (text.splitlines()[0][:200] if text else type(exc).__name__)


def _numeric(dtype) -> bool:
    return dtype.kind in "fiu"


def read_point_arrays(npz: CheckedNpz, *, prefix: str = "", fields=POINT_FIELDS, required=("x_m", "y_m", "z_m")):
    """The point arrays of one cloud sequence in ``npz`` (members named ``prefix + field``), checked.

    Headers are checked first: ``frame_offsets`` a 1-D integer array of at
    most ``max_frames + 1`` entries, every field a 1-D numeric array of one
    common length within ``max_points``, ``frame_index`` / ``frame_timestamp_s``
    1-D numeric with one entry per frame. Then ``frame_offsets`` is read and
    must run from 0 to the number of points without decreasing.

    Returns
    -------
    dict
        ``"frame_offsets"`` int64, ``"frame_index"`` int64 and
        ``"frame_timestamp_s"`` float64 (defaults when absent), and each
        present field as stored (key without ``prefix``).
    """
    h = npz.headers
    off_key = f"{prefix}frame_offsets"
    need = [off_key] + [f"{prefix}{f}" for f in required]
    missing = [k for k in need if k not in h]
    if missing:
        raise npz.error(f"{npz.path}: {npz.what} lacks arrays {missing}")
    shape, dtype = h[off_key]
    if len(shape) != 1 or shape[0] < 1 or dtype.kind not in "iu":
        raise npz.error(f"{npz.path}: member {off_key!r} must be a 1-D integer array of n_frames + 1 entries, "
                        f"got shape {shape} dtype {dtype}")
    n_frames = shape[0] - 1
    check_limit("max_frames", n_frames, what=f"{npz.path}: {off_key}")
    n_points = None
    present = []
    for f in fields:
        key = f"{prefix}{f}"
        if key not in h:
            continue
        shape, dtype = h[key]
        if len(shape) != 1 or not _numeric(dtype):
            raise npz.error(f"{npz.path}: member {key!r} must be a 1-D numeric array, got shape {shape} "
                            f"dtype {dtype}")
        if n_points is None:
            n_points = shape[0]
            check_limit("max_points", n_points, what=f"{npz.path}: {key}")
        elif shape[0] != n_points:
            raise npz.error(f"{npz.path}: member {key!r} has {shape[0]} entries, {prefix}{present[0]} has "
                            f"{n_points}")
        present.append(f)
    for key in (f"{prefix}frame_index", f"{prefix}frame_timestamp_s"):
        if key in h:
            shape, dtype = h[key]
            if shape != (n_frames,) or not _numeric(dtype):
                raise npz.error(f"{npz.path}: member {key!r} must be 1-D numeric with {n_frames} entries (one "
                                f"per frame), got shape {shape} dtype {dtype}")
    offsets = npz.read(off_key).astype(np.int64)
    if offsets[0] != 0 or offsets[-1] != n_points or np.any(np.diff(offsets) < 0):
        raise npz.error(f"{npz.path}: {off_key} are inconsistent with {n_points} points (must rise from 0 to "
                        f"{n_points})")
    out = {"frame_offsets": offsets}
    for f in present:
        out[f] = npz.read(f"{prefix}{f}")
    k_index, k_stamp = f"{prefix}frame_index", f"{prefix}frame_timestamp_s"
    out["frame_index"] = npz.read(k_index).astype(np.int64) if k_index in h else np.arange(n_frames, dtype=np.int64)
    out["frame_timestamp_s"] = (npz.read(k_stamp).astype(np.float64) if k_stamp in h
                                else np.zeros(n_frames, np.float64))
    return out


def read_provenance(path_or_npz, *, prefix: str = "") -> dict | None:
    """The provenance record of a point file (None for files written before provenance existed)."""
    if isinstance(path_or_npz, CheckedNpz):
        return _provenance_of(path_or_npz, prefix)
    with CheckedNpz(path_or_npz) as npz:
        return _provenance_of(npz, prefix)


def _provenance_of(npz, prefix):
    key = f"{prefix}{NPZ_KEY}"
    if key not in npz:
        return None
    declared = max(npz.member_bytes(key), npz.array_bytes(key))
    if declared > MAX_PROVENANCE_BYTES + 4096:  # checked before inflating: the member may expand to gigabytes
        raise npz.error(f"{npz.path}: member {key!r} declares {declared} bytes, more than a provenance record "
                        f"holds ({MAX_PROVENANCE_BYTES})")
    try:
        return decode_provenance(npz.read(key), what=f"{npz.path}: member {key!r}")
    except FmcwError as exc:
        raise npz.error(str(exc)) from None


def load_npz(path, *, with_provenance: bool = False, prefix: str = ""):
    """Read what :func:`save_npz` wrote; raise :class:`CaptureError` on a bad file.

    Returns the list of :class:`PointCloud`, or ``(clouds, provenance)``
    with ``with_provenance=True`` (provenance None for older files).
    ``prefix`` reads the clouds stored under that prefix instead: ``"r2_"``
    for the R-2 clouds of a pose recording (:mod:`pose.data.recorded`).
    """
    with CheckedNpz(path) as npz:
        data = read_point_arrays(npz, prefix=prefix, required=("x_m", "range_m"))
        prov = _provenance_of(npz, prefix) if with_provenance else None
    offsets = data["frame_offsets"]
    n_points = int(offsets[-1])
    pts = np.zeros(n_points, POINT_DTYPE)
    for name in POINT_FIELDS:
        if name in data:
            pts[name] = data[name]
    frame_index, stamps = data["frame_index"], data["frame_timestamp_s"]
    clouds = [
        PointCloud(pts[offsets[k] : offsets[k + 1]].copy(), int(frame_index[k]), float(stamps[k]))
        for k in range(offsets.size - 1)
    ]
    return (clouds, prov) if with_provenance else clouds
