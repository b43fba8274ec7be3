"""The archive task: (capture path, profile text, chain settings, frame range) -> Arrow table.

A task is pure: it opens its capture itself (frames are read from the file
by offset, one at a time; no frame data travels through a scheduler), builds
the chain from the profile text and the settings, processes frames
``[frame_start, frame_stop)`` exactly as ``fmcw process`` would (same chain,
same frame numbers, same time stamps) and returns the points as a
:class:`pyarrow.Table` (:func:`fmcw.archive.parquet.points_table`). Running it
twice gives the same table, so a task lost with its worker is simply rerun.

:func:`run_task` is what an engine calls: the task, then its partition
written atomically into the output folder; it returns a small summary dict
(the only thing sent back to the client).

:func:`capture_metadata` builds what every partition of a capture carries in
its Parquet footer (profile text, chain settings, toolkit version, clock):
the one place to change when point files get a common provenance record.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from ..errors import CaptureError, FmcwError, ParameterError

__all__ = ["ArchiveTask", "chain_settings", "capture_metadata", "build_chain", "prepare_worker", "process_task",
           "run_task"]

#: Built chains (with their FFTW plans) kept per worker process, keyed by (profile text, device, settings): a
#: worker builds the chain of a profile once, for all the tasks it runs. Parsed profiles likewise.
_CHAIN_CACHE: dict = {}
_CONFIG_CACHE: dict = {}
_CHAIN_CACHE_SIZE = 4


@dataclass(frozen=True)
class ArchiveTask:
    """One unit of work: frames ``[frame_start, frame_stop)`` of one capture.

    Attributes
    ----------
    capture_path : str
        The capture's first file (absolute).
    capture_id : str
        The ``capture_id`` column of its rows.
    profile_text : str
        The chirp profile (TI mmWave CLI text) it is decoded and processed with.
    profile_source, profile_kind : str
        Where the profile came from (:class:`fmcw.capture.CaptureProfile`).
    device, iq_order : str or None
        Lane layout (None: the profile's own).
    stream_bytes : int or None
        Size of the ADC stream recorded in the capture's sidecar (checked again).
    settings_json : str
        :func:`chain_settings` as JSON.
    frame_start, frame_stop : int
    start_utc_s : float or None
        UTC time (POSIX seconds) of frame 0 when known.
    metadata_json : str
        :func:`capture_metadata` as JSON, stored in the partition's footer.
    partition : str
        File name of the partition this task writes.
    """

    capture_path: str
    capture_id: str
    profile_text: str
    profile_source: str
    profile_kind: str
    device: str | None
    iq_order: str | None
    stream_bytes: int | None
    settings_json: str
    frame_start: int
    frame_stop: int
    start_utc_s: float | None
    metadata_json: str
    partition: str

    @property
    def n_frames(self) -> int:
        return self.frame_stop - self.frame_start


def chain_settings(*, board=None, mounting=None, format=None, device=None, iq_order=None, **options) -> dict:
    """The chain and reader settings of an archive run as a JSON-ready dict.

    Parameters
    ----------
    board : str, optional
        Antenna geometry name (None: from the profile).
    mounting : fmcw.boards.Mounting, optional
    format, device, iq_order : str, optional
        Reader overrides (None: detected / the capture's sidecar / the profile).
    **options
        Keywords of :class:`fmcw.chain.Chain` (``clutter_removal``,
        ``peak_grouping``, ``cfar_pfa``, ``extended_max_velocity``, ...):
        JSON scalars only.

    Examples
    --------
    >>> chain_settings(peak_grouping=False)["chain_options"]
    {'peak_grouping': False}
    """
    for k, v in options.items():
        if not isinstance(v, (bool, int, float, str)) and v is not None:
            raise ParameterError(f"chain option {k} = {v!r} must be a JSON scalar to travel with an archive task")
    if board is not None and not isinstance(board, str):
        raise ParameterError(f"board = {board!r} must be a board name (e.g. AWR1642BOOST)")
    mount = None
    if mounting is not None:
        mount = {"position_m": [float(v) for v in mounting.position_m], "yaw_deg": float(mounting.yaw_deg),
                 "pitch_deg": float(mounting.pitch_deg), "roll_deg": float(mounting.roll_deg)}
    return {"board": board, "mounting": mount, "chain_options": dict(sorted(options.items())),
            "reader": {"format": format, "device": device, "iq_order": iq_order}}


def capture_metadata(capture_id, profile, settings: dict, *, start_utc=None) -> dict:
    """What every partition of a capture carries in its footer (key ``fmcw.capture``).

    Parameters
    ----------
    capture_id : str
    profile : fmcw.capture.CaptureProfile
        The capture's profile, as found by :func:`fmcw.capture.find_capture_profile`.
    settings : dict
        :func:`chain_settings`.
    start_utc : str, optional
        ISO 8601 UTC time of frame 0 when the capture's sidecars say it.

    Returns
    -------
    dict
        ``capture_id``, ``profile_text``, ``profile_source``, ``profile_kind``,
        ``chain_settings``, ``toolkit_version``, ``frame_period_s``,
        ``start_utc`` (or None) and ``timestamp_origin`` (``"utc"``: the
        ``frame_timestamp_s`` column is POSIX seconds; ``"capture start"``:
        seconds from frame 0).
    """
    from .. import __version__

    return {"capture_id": str(capture_id), "profile_text": profile.config.to_text(),
            "profile_source": profile.source, "profile_kind": profile.kind, "chain_settings": settings,
            "toolkit_version": __version__, "frame_period_s": float(profile.config.frame_period_s),
            "start_utc": start_utc, "timestamp_origin": "utc" if start_utc else "capture start"}


def _config(task: ArchiveTask):
    """``(cfg, commands)``: the task's profile, parsed once per worker process, and its commands as text
    without the header (which names the file it came from: captures of one profile share their chain)."""
    from ..config import RadarConfig

    key = (task.profile_text, task.profile_source, task.device)
    entry = _CONFIG_CACHE.pop(key, None)
    if entry is None:
        cfg = RadarConfig.from_text(task.profile_text, source=task.profile_source, device=task.device)
        entry = (cfg, cfg.to_text(header=False))
    _CONFIG_CACHE[key] = entry  # most recent last
    while len(_CONFIG_CACHE) > 4 * _CHAIN_CACHE_SIZE:
        _CONFIG_CACHE.pop(next(iter(_CONFIG_CACHE)))
    return entry


def build_chain(cfg, settings: dict):
    """A :class:`fmcw.chain.Chain` for ``cfg`` with :func:`chain_settings` ``settings``."""
    from ..boards import Mounting
    from ..chain import Chain

    m = settings.get("mounting")
    mounting = None if m is None else Mounting(position_m=tuple(m["position_m"]), yaw_deg=m["yaw_deg"],
                                               pitch_deg=m["pitch_deg"], roll_deg=m["roll_deg"])
    return Chain(cfg, settings.get("board"), mounting=mounting, **settings.get("chain_options", {}))


def _cached_chain(task: ArchiveTask, cfg, commands: str):
    key = (commands, task.device, task.settings_json)
    chain = _CHAIN_CACHE.pop(key, None)
    if chain is None:
        chain = build_chain(cfg, json.loads(task.settings_json))
    _CHAIN_CACHE[key] = chain  # most recent last
    while len(_CHAIN_CACHE) > _CHAIN_CACHE_SIZE:
        _CHAIN_CACHE.pop(next(iter(_CHAIN_CACHE)))
    chain.reset()
    return chain


def _open(task: ArchiveTask, cfg):
    from ..capture import CaptureProfile, check_capture_size, open_capture

    reader = json.loads(task.settings_json).get("reader", {})
    prof = CaptureProfile(cfg, task.profile_source, task.profile_kind, None, task.device, task.iq_order,
                          task.stream_bytes)
    cap = open_capture(task.capture_path, cfg, format=reader.get("format"),
                       iq_order=reader.get("iq_order") or task.iq_order, device=reader.get("device") or task.device)
    try:
        check_capture_size(cap, prof)
        if task.frame_stop > cap.n_complete_frames:
            raise CaptureError(f"{task.capture_path}: frames [{task.frame_start}, {task.frame_stop}) asked for, "
                               f"but it holds {cap.n_complete_frames} complete frames now")
    except BaseException:
        cap.close()
        raise
    return cap


def process_task(task: ArchiveTask):
    """Run the chain over the task's frames.

    Returns
    -------
    table : pyarrow.Table
        The points (:data:`fmcw.archive.parquet.ARCHIVE_COLUMNS`), frame by
        frame; the footer metadata holds the capture's and the partition's.
    damaged : int
        Frames with lost (zero-filled) data.

    Raises
    ------
    CaptureError, ConfigError
        The capture cannot be read as its profile says.
    """
    from .parquet import points_table

    from ..chain import FrameLoop, process_frames

    cfg, commands = _config(task)
    chain = _cached_chain(task, cfg, commands)
    loop = FrameLoop(chain)
    with _open(task, cfg) as cap:
        clouds = [f.cloud for f in process_frames(cap, chain, range(task.frame_start, task.frame_stop), loop=loop)]
    damaged = loop.damaged
    partition = {"frame_start": task.frame_start, "frame_stop": task.frame_stop, "damaged_frames": damaged,
                 "n_points": int(sum(len(c) for c in clouds))}
    table = points_table(task.capture_id, clouds, start_utc_s=task.start_utc_s, capture_json=task.metadata_json,
                         partition=partition)
    return table, damaged


def prepare_worker(tasks) -> int:
    """Build, in this process, the chain (and its FFTW plans) of every profile and settings among ``tasks``, run
    it once on a frame of zeros (its numba kernels loaded) and load the Parquet writer: what a Dask worker does
    once before its first task. Returns the chains built."""
    from . import parquet  # noqa: F401 - pyarrow, loaded once

    import pyarrow  # noqa: F401

    from ..chain import FrameLoop

    seen = set()
    for task in tasks:
        try:
            cfg, commands = _config(task)
            key = (commands, task.device, task.settings_json)
            if key not in seen:
                seen.add(key)
                FrameLoop(_cached_chain(task, cfg, commands)).warm_up()
        except FmcwError:  # the task itself reports it
            continue
    return len(seen)


def run_task(task: ArchiveTask, out_dir) -> dict:
    """Compute a task and write its partition into ``out_dir`` atomically; a small summary dict.

    A partition already there is left as it is (``"status": "exists"``). A
    capture that cannot be read gives ``"status": "error"`` with the message
    rather than an exception, so one bad file does not stop an archive.
    """
    from .parquet import write_partition

    t0 = time.perf_counter()
    out = Path(out_dir) / task.partition
    base = {"partition": task.partition, "capture_id": task.capture_id, "n_frames": task.n_frames}
    if out.exists():
        return dict(base, status="exists", n_points=None, damaged_frames=0, seconds=0.0)
    try:
        table, damaged = process_task(task)
        write_partition(table, out)
    except (FmcwError, OSError) as exc:
        return dict(base, status="error", error=str(exc), n_points=0, damaged_frames=0,
                    seconds=time.perf_counter() - t0)
    return dict(base, status="done", n_points=table.num_rows, damaged_frames=damaged,
                seconds=time.perf_counter() - t0)


def task_dict(task: ArchiveTask) -> dict:
    """The task as a plain dict (for logs and tests)."""
    return asdict(task)
