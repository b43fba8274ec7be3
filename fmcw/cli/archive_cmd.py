"""``fmcw archive process``: the radar chain over many captures, on Dask, into a Parquet dataset.

Usage::

    fmcw archive process SRC... -o OUT.parquet/ [--engine dask|serial] [--scheduler ADDRESS]
                         [--workers N] [--frames-per-task K] [chain options as in fmcw process]
    fmcw archive compress SRC... -o DST/ [--cfg CFG] [--engine dask|serial] [--scheduler ADDRESS] [--workers N]

SRC are captures or folders of captures (searched recursively), each
decoded with its own profile as ``fmcw process`` finds it (sidecar, or
``--cfg`` for all). Tasks of K frames (default about 1 s) run in-process
(``--engine serial``), on a local cluster of N worker processes (``--engine
dask``, the default; N defaults to the cores) or on the cluster whose
scheduler is at ``--scheduler``. OUT gets one Parquet partition per task
(:mod:`fmcw.archive.parquet`); a rerun computes only the partitions that are
missing or damaged (each one found is checked). A second run into the same
OUT refuses while the first holds its lock. Exit status 0 when every capture was processed; 2 when a capture
was unreadable or corrupt (it is reported and skipped, the others are
complete) or on wrong input. ``archive compress`` (:mod:`fmcw.archive.compress`)
writes every raw capture of SRC compressed into DST, on the same engine.
"""

from __future__ import annotations

import sys

__all__ = ["register"]


def register(sub) -> None:
    """Add ``fmcw archive``."""
    from .process_cmd import add_chain_options

    parser = sub.add_parser("archive", help="process archives of captures (Dask, Parquet)")
    asub = parser.add_subparsers(dest="archive_command", metavar="ACTION")
    asub.required = True
    p = asub.add_parser(
        "process", help="captures -> a Parquet dataset of points, on Dask or serially",
        description="Run the radar chain over many captures: one task per (capture, frame range), on a Dask "
                    "cluster or in-process, into a partitioned Parquet dataset with one row per point. A rerun "
                    "skips the partitions already written. A corrupt or unreadable capture is reported and "
                    "skipped and the others go on; the exit status is then 2 (0 when every capture was "
                    "processed).")
    p.add_argument("sources", nargs="+", metavar="SRC", help="captures, or folders searched for captures")
    p.add_argument("-o", "--output", required=True, metavar="OUT.parquet/", help="archive folder to write")
    _add_engine_options(p, "an existing Dask scheduler, e.g. tcp://host:8786 (its workers must see the captures "
                           "and OUT at the same paths)")
    p.add_argument("--frames-per-task", type=int, metavar="K", help="frames per task (default: about 1 s)")
    add_chain_options(p)
    p.set_defaults(func=_process)

    p = asub.add_parser(
        "compress", help="captures -> lossless compressed captures (fmcw capture compress), on Dask or serially",
        description="Compress every raw capture of SRC (files, or folders searched recursively) into DST at the "
                    "same relative path and name, with its profile and sidecar (fmcw capture compress); packet "
                    "logs, pcaps, compressed captures and all other files of a SRC folder are copied, so DST reads "
                    "like SRC. One task per file, on a Dask cluster or in-process; a rerun skips what DST holds. "
                    "Exit status 2 when a file could not be compressed (the others are done).")
    p.add_argument("sources", nargs="+", metavar="SRC", help="captures, or folders searched for captures")
    p.add_argument("-o", "--output", required=True, metavar="DST/", help="folder to write")
    p.add_argument("--cfg", help="chirp profile for every capture (default: each capture's own)")
    _add_engine_options(p, "an existing Dask scheduler, e.g. tcp://host:8786")
    p.set_defaults(func=_compress)


def _add_engine_options(p, scheduler_help: str) -> None:
    """Where the tasks of an archive command run: ``--engine``, ``--scheduler``, ``--workers``, ``--quiet``."""
    # fmcw.archive.ENGINES, written out: importing the engine would load the chain for every command's --help
    # (tests/fmcw/archive/test_archive.py checks that the two agree)
    p.add_argument("--engine", choices=("dask", "serial"), default="dask",
                   help="dask (default): a local cluster or --scheduler; serial: the same tasks in this process")
    p.add_argument("--scheduler", metavar="ADDRESS", help=scheduler_help)
    p.add_argument("--workers", type=int, metavar="N", help="worker processes of the local cluster "
                   "(default: the cores)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _process(args) -> int:
    from ..archive import chain_settings, find_captures, plan_archive, run_archive
    from ..archive.engine import archive_lock
    from ..errors import ParameterError
    from .process_cmd import chain_options, mounting_from_args

    if args.engine == "serial" and (args.scheduler or args.workers):
        raise ParameterError("--scheduler and --workers need --engine dask")
    if args.scheduler and args.workers:
        raise ParameterError("--workers starts a local cluster; with --scheduler the cluster has its own")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers} is outside the allowed range [1, inf)")
    settings = chain_settings(board=args.board, mounting=mounting_from_args(args), format=args.format,
                              device=args.device, iq_order=args.iq_order, **chain_options(args))
    captures = find_captures(args.sources)
    with archive_lock(args.output):  # a second run into the same folder refuses (exit 2) instead of racing
        tasks, existing, failed = plan_archive(captures, args.output, settings, cfg=args.cfg,
                                               cfg_overrides_sidecar=args.cfg_overrides_sidecar,
                                               frames_per_task=args.frames_per_task,
                                               warn=lambda m: print(f"fmcw: warning: {m}", file=sys.stderr))
        _refuse_if_none_usable(captures, failed)
        res = run_archive(tasks, args.output, engine=args.engine, scheduler=args.scheduler, workers=args.workers,
                          progress=not args.quiet, existing=existing, failed=failed)
        _refuse_if_none_usable(captures, res.failed)
    rate = f", {res.frames_per_s:.1f} frames/s" if res.computed else ""
    notes = [f"{len(captures) - len(res.failed)} of {len(captures)} captures",
             f"{res.computed} partitions written ({res.n_frames} frames, {res.n_points} points{rate})",
             f"{res.existing} already there"]
    if res.damaged_frames:
        notes.append(f"{res.damaged_frames} frame(s) with lost data, zero-filled")
    print(f"fmcw archive process: {args.output}: " + "; ".join(notes), file=sys.stderr)
    for path, msg in res.failed.items():
        print(f"fmcw archive process: skipped {path}: {msg}", file=sys.stderr)
    return 2 if res.failed else 0


def _compress(args) -> int:
    from ..archive.compress import compress_task, plan_compress
    from ..archive.engine import run_archive
    from ..errors import ParameterError

    if args.engine == "serial" and (args.scheduler or args.workers):
        raise ParameterError("--scheduler and --workers need --engine dask")
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers = {args.workers} is outside the allowed range [1, inf)")
    tasks = plan_compress(args.sources, args.output, cfg=args.cfg)
    if not tasks:
        raise ParameterError(f"SRC {' '.join(args.sources)}: no files to compress")
    res = run_archive(tasks, args.output, engine=args.engine, scheduler=args.scheduler, workers=args.workers,
                      progress=not args.quiet, task_fn=compress_task)
    _refuse_if_none_usable([t.capture_path for t in tasks], res.failed)
    done = [r for r in res.results if r["status"] == "done"]
    comp = [r for r in done if not r["copied"]]
    raw_b = sum(r["raw_bytes"] for r in comp)
    comp_b = sum(r["compressed_bytes"] for r in comp)
    ratio = f" ({raw_b} bytes in {comp_b}, {raw_b / comp_b:.3f}x)" if comp_b else ""
    print(f"fmcw archive compress: {args.output}: {len(comp)} captures compressed{ratio}, "
          f"{len(done) - len(comp)} files copied, {res.existing} already there", file=sys.stderr)
    for path, msg in res.failed.items():
        print(f"fmcw archive compress: failed {path}: {msg}", file=sys.stderr)
    return 2 if res.failed else 0


def _refuse_if_none_usable(captures, failed: dict) -> None:
    """One ``fmcw: error:`` line when no capture could be processed (the others' reasons printed before it);
    when some were processed, the summary and exit 2 report the skipped ones instead."""
    from ..errors import FmcwError

    if not captures or len(failed) < len(captures):
        return
    items = list(failed.items())
    for path, msg in items[1:]:
        print(f"fmcw archive process: skipped {path}: {msg}", file=sys.stderr)
    path, msg = items[0]
    line = msg if str(path) in msg else f"{path}: {msg}"
    if len(items) > 1:
        line = f"none of the {len(items)} captures could be processed; {line}"
    raise FmcwError(line)
