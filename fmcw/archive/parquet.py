"""The archive's Parquet layout: one row per point, one file per task, written atomically.

``OUT.parquet/`` is a folder of partitions (read it with
:func:`read_archive`, ``pyarrow.parquet.read_table(OUT)`` or
``dask.dataframe.read_parquet(OUT)``)::

    OUT.parquet/<capture key>.<settings digest>.f<first>-<stop>.parquet

Columns (:data:`ARCHIVE_COLUMNS`): ``capture_id`` (string), ``frame_index``
(int64), ``frame_timestamp_s`` (float64: POSIX UTC seconds when the
capture's start time is known, else seconds from frame 0; the footer says
which), ``point_index`` (int32, the point's place in its frame's cloud),
then every field of :data:`fmcw.pointcloud.POINT_DTYPE` but the per-frame
``frame`` and ``timestamp_s`` (``x_m`` ... ``rcs_dbsm`` float32,
``range_bin``, ``doppler_bin`` int32). Frames without points have no rows;
the footer's frame range says which frames a partition covers.

Footer (file-level key-value metadata) of every partition:

- ``fmcw.capture``: JSON of :func:`fmcw.archive.tasks.capture_metadata`
  (profile text, chain settings, toolkit version, frame period, start time);
- ``fmcw.partition``: JSON ``{"frame_start", "frame_stop", "damaged_frames",
  "n_points"}``.

A partition is written to a hidden temporary file in the same folder
(``.tmp-<32 hex digits>-<partition name>``, :data:`TMP_NAME`) and renamed
into place, so a partition that exists is complete; Parquet readers skip
names starting with ``.`` or ``_``. A rerun still checks each partition it
finds (:func:`partition_problem`: a file copied over another, or cut, is
recomputed).
"""

from __future__ import annotations

import json
import os
import re
import uuid
from pathlib import Path

import numpy as np

from ..errors import CaptureError, FmcwError
from ..pointcloud import POINT_DTYPE

__all__ = ["ARCHIVE_COLUMNS", "POINT_COLUMNS", "points_table", "write_partition", "read_archive",
           "read_archive_metadata", "read_partitions", "partition_files", "partition_problem", "TMP_PREFIX",
           "TMP_NAME", "PARTITION_NAME"]

#: Point fields stored per row (the per-frame ones are columns of their own).
POINT_COLUMNS = tuple(n for n in POINT_DTYPE.names if n not in ("frame", "timestamp_s"))
ARCHIVE_COLUMNS = ("capture_id", "frame_index", "frame_timestamp_s", "point_index") + POINT_COLUMNS
TMP_PREFIX = ".tmp-"
_SUFFIX = ".parquet"
#: A partition's name: ``<capture key>.<digest>.f<first>-<stop>.parquet``.
PARTITION_NAME = re.compile(r"(?P<key>[A-Za-z0-9_-]{1,80})\.(?P<digest>[0-9a-f]{10})\.f(?P<start>[0-9]{9})-"
                            r"(?P<stop>[0-9]{9})\.parquet")
#: The temporary name :func:`write_partition` writes a partition under (8 to 32 hex digits: older runs' too).
TMP_NAME = re.compile(re.escape(TMP_PREFIX) + r"[0-9a-f]{8,32}-" + PARTITION_NAME.pattern)


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as exc:
        raise FmcwError(f"archives need pyarrow ({exc}); install the extra: pip install 'mmwave-pose[archive]'") \
            from None
    return pa, pq


def schema():
    """The :class:`pyarrow.Schema` of an archive (without footer metadata)."""
    pa, _ = _pa()
    fields = [pa.field("capture_id", pa.string()), pa.field("frame_index", pa.int64()),
              pa.field("frame_timestamp_s", pa.float64()), pa.field("point_index", pa.int32())]
    fields += [pa.field(n, pa.from_numpy_dtype(POINT_DTYPE.fields[n][0])) for n in POINT_COLUMNS]
    return pa.schema(fields)


def points_table(capture_id, clouds, *, start_utc_s=None, capture_json="{}", partition=None):
    """The rows of a sequence of :class:`~fmcw.pointcloud.PointCloud` as a :class:`pyarrow.Table`.

    ``frame_timestamp_s`` is ``start_utc_s + cloud.timestamp_s`` (the chain's
    frame time, frame index times the profile's frame period), or the cloud's
    own time when the start is unknown.
    """
    pa, _ = _pa()
    clouds = list(clouds)
    counts = np.array([len(c) for c in clouds], np.int64)
    n = int(counts.sum())
    pts = np.concatenate([c.points for c in clouds]) if clouds else np.zeros(0, POINT_DTYPE)
    origin = 0.0 if start_utc_s is None else float(start_utc_s)
    frame_t = np.array([c.timestamp_s for c in clouds], np.float64) + origin
    frame_k = np.array([c.frame for c in clouds], np.int64)
    point_index = (np.arange(n, dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)).astype(np.int32)
    arrays = [pa.array(np.full(n, str(capture_id), dtype=object), pa.string()),
              pa.array(np.repeat(frame_k, counts)), pa.array(np.repeat(frame_t, counts)), pa.array(point_index)]
    arrays += [pa.array(np.ascontiguousarray(pts[name])) for name in POINT_COLUMNS]
    meta = {b"fmcw.capture": capture_json.encode("utf-8"),
            b"fmcw.partition": json.dumps(partition or {}).encode("utf-8")}
    return pa.Table.from_arrays(arrays, schema=schema().with_metadata(meta))


def write_partition(table, path) -> Path:
    """Write ``table`` to ``path`` atomically (hidden temporary file in the same folder, then rename)."""
    _, pq = _pa()
    path = Path(path)
    tmp = path.with_name(f"{TMP_PREFIX}{uuid.uuid4().hex}-{path.name}")
    try:
        pq.write_table(table, tmp, compression="zstd")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def partition_files(path) -> list:
    """The finished partitions of an archive folder, sorted by name."""
    p = Path(path)
    if not p.is_dir():
        raise CaptureError(f"{p}: not an archive folder (fmcw archive process -o writes one)")
    return sorted(f for f in p.iterdir() if f.name.endswith(_SUFFIX) and not f.name.startswith((".", "_")))


def _footer(f) -> dict:
    _, pq = _pa()
    try:
        kv = pq.read_metadata(f).metadata or {}
    except (OSError, ValueError) as exc:  # pyarrow.ArrowInvalid is a ValueError
        raise CaptureError(f"{f}: not a readable Parquet partition ({exc})") from None
    try:
        cap = json.loads(kv[b"fmcw.capture"])
        part = json.loads(kv[b"fmcw.partition"])
    except (KeyError, ValueError, TypeError, RecursionError) as exc:
        raise CaptureError(f"{f}: no fmcw.capture / fmcw.partition footer: not an fmcw archive partition "
                           f"({exc})") from None
    return {"file": f, "capture": cap, "partition": part}


def partition_problem(path, *, capture_id: str, digest: str) -> str | None:
    """Why the partition file ``path`` is not the one its name promises, or None when it is.

    Its Parquet footer must be readable, with the archive's columns and the
    ``fmcw.capture`` / ``fmcw.partition`` metadata; the capture it holds
    (``capture_id``, ``archive_digest``: profile, lane layout, settings and
    task size) and its frame range must be those in its name, and its row
    count the one its footer records. Only the footer is read.
    """
    m = PARTITION_NAME.fullmatch(Path(path).name)
    if m is None:
        return "not a partition name"
    try:
        info = _footer(path)
        _, pq = _pa()
        meta = pq.read_metadata(path)
        names = meta.schema.to_arrow_schema().names
    except (CaptureError, OSError, ValueError) as exc:
        return f"unreadable ({_first_line(exc)})"
    cap, part = info["capture"], info["partition"]
    if not isinstance(cap, dict) or not isinstance(part, dict):
        return "its footer is not an fmcw partition's"
    if list(names) != list(ARCHIVE_COLUMNS):
        return "its columns are not the archive's"
    if cap.get("capture_id") != capture_id or cap.get("archive_digest") != digest:
        return "it holds another capture's points, or points made with other settings"
    if (part.get("frame_start"), part.get("frame_stop")) != (int(m["start"]), int(m["stop"])):
        return f"it holds frames [{part.get('frame_start')!r:.20}, {part.get('frame_stop')!r:.20}), not its name's"
    if part.get("n_points") != meta.num_rows:
        return f"{meta.num_rows} rows where its footer records {part.get('n_points')!r:.20}"
    return None


def _first_line(exc) -> str:
    text = " ".join(str(exc).split())
    return text[:160] or type(exc).__name__


def read_partitions(path) -> list:
    """Footers of every partition: ``[{"file", "capture", "partition"}]`` (no rows read)."""
    return [_footer(f) for f in partition_files(path)]


def read_archive_metadata(path) -> dict:
    """``{capture_id: capture metadata}`` with ``"frames"``: the sorted ``[start, stop)`` ranges covered."""
    out = {}
    for info in read_partitions(path):
        cid = info["capture"].get("capture_id")
        d = out.setdefault(cid, dict(info["capture"], frames=[]))
        d["frames"].append((int(info["partition"]["frame_start"]), int(info["partition"]["frame_stop"])))
    for d in out.values():
        d["frames"].sort()
    return out


def read_archive(path, columns=None):
    """The whole table, sorted by ``capture_id``, ``frame_index``, ``point_index``.

    Parameters
    ----------
    path : path-like
        The archive folder.
    columns : sequence of str, optional
        Columns to read (the sort keys are always read).
    """
    pa, pq = _pa()
    files = partition_files(path)
    keys = ["capture_id", "frame_index", "point_index"]
    cols = None if columns is None else list(dict.fromkeys(keys + list(columns)))
    if not files:
        t = schema().empty_table()
        return t if cols is None else t.select(cols)
    try:
        tables = [pq.read_table(f, columns=cols) for f in files]
    except (OSError, ValueError) as exc:
        raise CaptureError(f"{path}: a partition is not readable ({exc})") from None
    t = pa.concat_tables([x.replace_schema_metadata(None) for x in tables])
    return t.sort_by([(k, "ascending") for k in keys])
