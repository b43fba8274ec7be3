"""``fmcw archive compress SRC... -o DST/``: a whole archive of captures compressed, on Dask or serially.

Each raw capture (Studio or DCA1000 CLI) of SRC becomes a compressed capture
(:func:`fmcw.capture.compression.compress_capture`) at the same place under
DST and under the same name (readers know it by its content), with its own
``.cfg`` and ``.json``; packet logs, pcaps and captures already compressed
are copied as they are, and so is every other file of a SRC folder (a
``scene.json``, skeletons, point files), so DST reads like SRC. One task per
capture runs through :func:`fmcw.archive.engine.run_archive` (the engine of
``archive process``); a rerun leaves the captures already in DST alone.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from ..errors import FmcwError, ParameterError

__all__ = ["CompressTask", "plan_compress", "compress_task"]


@dataclass(frozen=True)
class CompressTask:
    """One capture (or other file) of an archive to compress (or copy) to ``partition`` under DST.

    The fields ``archive process``'s engine reads are there too
    (``capture_id``, ``frame_start``, ``frame_stop``, ``n_frames``).
    """

    capture_path: str
    partition: str  # path relative to DST
    copy: bool = False
    cfg: str | None = None
    capture_id: str = ""
    frame_start: int = 0
    frame_stop: int = 0

    @property
    def n_frames(self) -> int:
        return self.frame_stop - self.frame_start


def _sidecar_names(first: Path) -> set:
    return {first.name + ".json", first.name + ".cfg"}


def plan_compress(sources, out_dir, *, cfg=None) -> list:
    """Tasks that write DST from ``sources`` (captures, or folders searched recursively).

    Raises
    ------
    ParameterError
        A missing source, DST inside a source folder, DST that is a file.
    """
    from ..capture import detect_format
    from ..errors import CaptureError
    from .engine import _CAPTURE_SUFFIXES, _is_later_part

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"-o {out}: exists and is not a folder; the compressed archive is a folder")
    tasks = []
    for s in sources:
        p = Path(s)
        if not p.exists():
            raise ParameterError(f"SRC {s}: no such file or folder")
        root = p if p.is_dir() else p.parent
        if p.is_dir() and out.resolve().is_relative_to(p.resolve()):
            raise ParameterError(f"-o {out} is inside SRC {s}: it would compress its own output")
        files = ([q for q in sorted(p.rglob("*")) if q.is_file()
                  and not any(part.startswith(".") for part in q.relative_to(p).parts)] if p.is_dir() else [p])
        captures = [q for q in files if q.suffix.lower() in _CAPTURE_SUFFIXES and not _is_later_part(q)] \
            if p.is_dir() else files
        skip = set()
        for q in captures:
            try:
                fmt = detect_format(q)
            except CaptureError:
                fmt = None
            rel = q.relative_to(root).as_posix()
            # a file named on the command line is compressed (or refused); one found in a folder may be copied
            raw = fmt in ("studio", "cli") or not p.is_dir()
            if raw:
                from ..capture.files import cli_paths, studio_paths

                skip |= {q.with_name(n) for n in _sidecar_names(q)}
                skip |= set((studio_paths if fmt == "studio" else cli_paths)(q))
            tasks.append(CompressTask(str(q.resolve()), rel, copy=not raw, cfg=None if cfg is None else str(cfg),
                                      capture_id=q.resolve().as_posix()))
            skip.add(q)
        for q in files:
            if q not in skip:
                tasks.append(CompressTask(str(q.resolve()), q.relative_to(root).as_posix(), copy=True,
                                          capture_id=q.resolve().as_posix()))
    seen = {}
    for t in tasks:
        if t.partition in seen and seen[t.partition] != t.capture_path:
            raise ParameterError(f"SRC {t.capture_path} and {seen[t.partition]} would both be written to "
                                 f"{out / t.partition}: give them in separate runs")
        seen[t.partition] = t.capture_path
    return list({t.partition: t for t in tasks}.values())


def compress_task(task: CompressTask, out_dir) -> dict:
    """Compress (or copy) one file into ``out_dir``; a summary dict as ``archive process``'s tasks return."""
    from ..capture.compression import compress_capture
    from ..capture.profile import sidecar_path

    t0 = time.perf_counter()
    dst = Path(out_dir) / task.partition
    base = {"partition": task.partition, "capture_id": task.capture_id, "n_frames": 0, "n_points": 0,
            "damaged_frames": 0, "copied": task.copy}
    if dst.exists() and (task.copy or sidecar_path(dst).exists()):
        return dict(base, status="exists", seconds=0.0)
    made = [d for d in [dst.parent, *dst.parent.parents] if not d.exists()][::-1]
    try:
        for d in made:
            d.mkdir(exist_ok=True)
        if task.copy:
            shutil.copyfile(task.capture_path, dst)
            return dict(base, status="done", raw_bytes=dst.stat().st_size, compressed_bytes=dst.stat().st_size,
                        seconds=time.perf_counter() - t0)
        doc = compress_capture(task.capture_path, dst, task.cfg, written_by="fmcw archive compress")
    except (FmcwError, OSError) as exc:
        for d in reversed(made):  # the folders this task made, if nothing else went into them
            try:
                d.rmdir()
            except OSError:
                break
        return dict(base, status="error", error=str(exc), seconds=time.perf_counter() - t0)
    return dict(base, status="done", raw_bytes=doc["original"]["stream_bytes"],
                compressed_bytes=doc["compressed_bytes"], seconds=time.perf_counter() - t0)
