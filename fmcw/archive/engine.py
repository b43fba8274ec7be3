"""Planning an archive and running its tasks: in-process, on a local Dask cluster or on an existing one.

- :func:`find_captures` turns SRC arguments (captures or folders of them)
  into the captures' first files.
- :func:`plan_archive` opens each capture with its own profile exactly as
  ``fmcw process`` does (:func:`fmcw.capture.open_capture_with_profile`:
  sidecar or the profile given, refusing otherwise), splits it into tasks of
  ``frames_per_task`` frames (default: about one second, ``round(1 /
  frame_period_s)``) and leaves out the tasks whose partition is already in
  the output folder, after checking each of those
  (:func:`fmcw.archive.parquet.partition_problem`; a bad one is removed and
  recomputed). A capture that cannot be read, for whatever reason, is
  reported, not planned; it never stops the others.
- :func:`archive_lock` holds ``OUT/.fmcw-archive.lock`` for a run, so that a
  second run into the same folder refuses at once instead of racing it.
- :func:`run_archive` runs the tasks (:func:`fmcw.archive.tasks.run_task`)
  serially or on Dask (``dask.distributed``: a :class:`LocalCluster` of
  ``workers`` single-threaded processes, or the scheduler at ``scheduler``),
  with a progress bar over completed tasks. On Dask, one Dask task runs a
  few consecutive archive tasks back to back (:func:`task_chunks`: the
  scheduler's per-task cost paid once for several partitions). Workers write
  their partitions themselves, one by one; only small summaries come back.
  Before the clock starts, every process builds the chain of each profile
  once and runs it on a frame of zeros
  (:func:`fmcw.archive.tasks.prepare_worker`); a local cluster's workers get
  their tasks up front, run without Dask's statistical profiler and without
  its ``MALLOC_TRIM_THRESHOLD_`` (see :func:`local_cluster`).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import re
import stat
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import FmcwError, ParameterError
from .parquet import TMP_NAME, partition_problem
from .tasks import ArchiveTask, build_chain, capture_metadata, prepare_worker, run_task

__all__ = ["ENGINES", "ArchiveResult", "find_captures", "plan_archive", "run_archive", "capture_start_utc",
           "archive_lock", "LOCK_NAME"]

#: The lock file of an archive folder (hidden: Parquet readers skip it).
LOCK_NAME = ".fmcw-archive.lock"

ENGINES = ("dask", "serial")
#: Thread counts of the numeric libraries in Dask workers: one core per worker process.
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1"}
#: Archive tasks that one Dask task runs back to back at most: the scheduler's round trips and the worker's
#: bookkeeping (a few ms of CPU a task, measured) are paid once for several partitions.
CHUNK_TASKS_MAX = 8
#: Dask tasks per worker thread at least, so that the last ones still balance the workers.
CHUNKS_PER_THREAD = 4
_CAPTURE_SUFFIXES = (".bin", ".pkt", ".pcap", ".pcapng", ".fmcwz")
_STUDIO_PART = re.compile(r"^(?P<stem>.+)_(?P<n>\d+)\.bin$")
_CLI_PART = re.compile(r"^(?P<stem>.+)_Raw_(?P<n>\d+)\.bin$")


@dataclass
class ArchiveResult:
    """What an archive run did.

    Attributes
    ----------
    computed : int
        Tasks run (partitions written) by this run.
    existing : int
        Tasks left out because their partition was already there.
    n_frames, n_points, damaged_frames : int
        Of the partitions written by this run.
    failed : dict
        ``{capture path or id: message}``: captures reported and skipped.
    seconds : float
        Wall time of the run (tasks only: not the cluster's start, nor each worker building its chains first).
    results : list of dict
        The task summaries.
    """

    computed: int = 0
    existing: int = 0
    n_frames: int = 0
    n_points: int = 0
    damaged_frames: int = 0
    failed: dict = field(default_factory=dict)
    seconds: float = 0.0
    results: list = field(default_factory=list)

    @property
    def frames_per_s(self) -> float:
        return self.n_frames / self.seconds if self.seconds > 0 else float("nan")


# ------------------------------------------------------------------ inputs
def _is_later_part(p: Path) -> bool:
    """``adc_data_1.bin`` beside ``adc_data.bin``, or ``x_Raw_1.bin``: parts that are not a capture's first."""
    m = _CLI_PART.match(p.name)
    if m:
        return int(m["n"]) != 0
    m = _STUDIO_PART.match(p.name)
    return bool(m) and (p.with_name(m["stem"] + ".bin")).exists()


def find_captures(sources) -> list:
    """The captures named by ``sources``: files as they are, folders searched (recursively) for captures.

    In a folder, files ending in ``.bin``, ``.pkt``, ``.pcap``, ``.pcapng``, ``.fmcwz``
    are captures, except later parts of split captures (``adc_data_1.bin``,
    ``*_Raw_1.bin``) and hidden files. Returns absolute paths, sorted, each once.

    Raises
    ------
    ParameterError
        A source that does not exist, or a folder without captures.
    """
    found = []
    for s in sources:
        p = Path(s)
        if p.is_dir():
            inside = [q for q in sorted(p.rglob("*")) if q.is_file() and q.suffix.lower() in _CAPTURE_SUFFIXES
                      and not any(part.startswith(".") for part in q.relative_to(p).parts)
                      and not _is_later_part(q)]
            if not inside:
                raise ParameterError(f"SRC {s}: a folder without captures (*.bin, *.pkt, *.pcap, *.pcapng, *.fmcwz)")
            found += inside
        elif p.exists():
            found.append(p)
        else:
            raise ParameterError(f"SRC {s}: no such file or folder")
    return sorted(dict.fromkeys(q.resolve() for q in found))


def _parse_utc(text):
    from ..simulate.sidecar import parse_utc

    return parse_utc(text)


def capture_start_utc(first) -> str | None:
    """ISO UTC time of a capture's frame 0 when a sidecar says it, else None.

    Looked for in the capture's own sidecar (a ``start_utc`` key), in
    ``record.json`` beside it (``fmcw capture record``: the host's time at
    the start, to the second) and in ``scene.json`` one folder up
    (``fmcw simulate``: ``frames.start_utc``).
    """
    from ..capture.profile import _LISTING_MAX_BYTES, read_sidecar_json, sidecar_path

    first = Path(first)

    def load(p):  # regular files only, size-capped, no link out of their folder (the profile finder refuses those)
        if not os.path.lexists(p):
            return None
        try:
            doc = read_sidecar_json(p, max_bytes=_LISTING_MAX_BYTES)
        except FmcwError:
            return None
        return doc if isinstance(doc, dict) else None

    doc = load(sidecar_path(first))
    candidates = [doc.get("start_utc") if doc else None]
    doc = load(first.parent / "record.json")
    cap = doc.get("capture") if doc else None
    if isinstance(cap, dict) and isinstance(cap.get("files"), list) and first.name in cap["files"]:
        candidates.append(doc.get("start_utc"))
    doc = load(first.parent.parent / "scene.json")
    if doc:
        rel = f"{first.parent.name}/{first.name}"
        radars = doc.get("radars") if isinstance(doc.get("radars"), list) else []
        listed = any(isinstance(r, dict) and isinstance(r.get("capture"), dict)
                     and isinstance(r["capture"].get("files"), list) and rel in r["capture"]["files"] for r in radars)
        frames = doc.get("frames") if isinstance(doc.get("frames"), dict) else {}
        if listed:
            candidates.append(frames.get("start_utc"))
    for c in candidates:
        if isinstance(c, str):
            try:
                return _parse_utc(c).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
            except (FmcwError, ValueError):
                continue
    return None


def _capture_key(capture_id: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", "_".join(Path(capture_id).parts[-2:]))[-60:]
    return f"{stem}-{hashlib.sha1(capture_id.encode('utf-8')).hexdigest()[:10]}"


def _digest(*texts) -> str:
    h = hashlib.sha256()
    for t in texts:
        h.update(t.encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()[:10]


# ---------------------------------------------------------------- planning
def plan_archive(captures, out_dir, settings: dict, *, cfg=None, frames_per_task=None, warn=None,
                 cfg_overrides_sidecar=False):
    """Tasks for ``captures``, leaving out partitions already in ``out_dir``.

    Parameters
    ----------
    captures : sequence of path-like
        From :func:`find_captures`.
    out_dir : path-like
        The archive folder (created, unless no capture can be read).
    settings : dict
        :func:`fmcw.archive.chain_settings`.
    cfg : path-like or RadarConfig, optional
        The profile for every capture (``--cfg``); default each one's own.
        A capture whose own profile contradicts it is skipped (in ``failed``)
        unless ``cfg_overrides_sidecar``.
    frames_per_task : int, optional
        Default about one second of frames.
    warn : callable, optional
        Called with each note of a capture's profile.

    Returns
    -------
    tasks : list of ArchiveTask
        Still to compute.
    existing : int
        Tasks whose partition is there already.
    failed : dict
        ``{capture: message}`` of captures that cannot be read (skipped).

    Raises
    ------
    ParameterError
        Bad ``frames_per_task`` or chain settings (they apply to every capture).
    """
    from ..capture import open_capture_with_profile

    if frames_per_task is not None and (isinstance(frames_per_task, bool) or int(frames_per_task) < 1):
        raise ParameterError(f"--frames-per-task = {frames_per_task!r} is outside the allowed range [1, inf)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"-o {out}: exists and is not a folder; the archive is a folder of partitions")
    run_started = time.time()
    if out.is_dir():
        _remove_own_temp_files(out, run_started)
        present = {f.name for f in out.iterdir() if f.suffix == ".parquet"}
    else:
        present = set()
    reader = settings.get("reader", {})
    settings_json = json.dumps(settings, sort_keys=True)
    checked = set()
    tasks, existing, failed, n_captures = [], 0, {}, 0
    for path in captures:
        n_captures += 1
        path = Path(path)
        try:
            cap, prof = open_capture_with_profile(path, cfg, format=reader.get("format"),
                                                  iq_order=reader.get("iq_order"), device=reader.get("device"),
                                                  overrides_sidecar=cfg_overrides_sidecar)
            with cap:
                n = int(cap.n_complete_frames)
                first = Path(cap.paths[0]) if cap.paths else path
        except Exception as exc:  # noqa: BLE001 - any failure of one capture (MemoryError, a timeout) skips it
            failed[str(path)] = _failure_line(exc)
            continue
        for note in prof.notes:
            if warn is not None:
                warn(f"{path}: {note}")
        text = prof.config.to_text()
        key_cfg = (text, prof.device, settings_json)
        if key_cfg not in checked:  # wrong options fail the whole command, before any work
            build_chain(prof.config, settings)
            checked.add(key_cfg)
        capture_id = first.resolve().as_posix()
        start = capture_start_utc(first)
        start_s = None if start is None else _parse_utc(start).timestamp()
        k = int(frames_per_task) if frames_per_task is not None else max(1, round(1.0 / prof.config.frame_period_s))
        ckey = _capture_key(capture_id)
        digest = _digest(text, str(prof.device), str(prof.iq_order), settings_json, str(k))
        # the footer carries the digest of its name, so that a rerun can tell a partition from a copy of another
        meta = json.dumps(dict(capture_metadata(capture_id, prof, settings, start_utc=start), archive_digest=digest),
                          sort_keys=True)
        names = [f"{ckey}.{digest}.f{a:09d}-{min(a + k, n):09d}.parquet" for a in range(0, n, k)]
        stale = sorted(x for x in present if x.startswith(ckey + ".") and x not in set(names))
        if stale:
            failed[str(path)] = (f"{out} holds partitions of this capture made with another profile, other chain "
                                 f"settings or another --frames-per-task ({stale[0]}, ...): write to a new -o "
                                 "folder or remove them")
            continue
        mine, done_here = [], 0
        for name, a in zip(names, range(0, n, k)):
            if name in present:
                problem = partition_problem(out / name, capture_id=capture_id, digest=digest)
                if problem is None:
                    done_here += 1
                    continue
                try:
                    (out / name).unlink(missing_ok=True)
                except OSError as exc:  # a folder in its place: not ours to remove
                    failed[str(path)] = f"{out / name}: {problem}, and it cannot be replaced ({exc.strerror or exc})"
                    break
                if warn is not None:
                    warn(f"{out / name}: {problem}; computing it again")
            mine.append(ArchiveTask(
                capture_path=str(path.resolve()), capture_id=capture_id, profile_text=text,
                profile_source=prof.source, profile_kind=prof.kind, device=prof.device, iq_order=prof.iq_order,
                stream_bytes=prof.stream_bytes, settings_json=settings_json, frame_start=a,
                frame_stop=min(a + k, n), start_utc_s=start_s, metadata_json=meta, partition=name))
        if str(path) not in failed:
            tasks += mine
            existing += done_here
    if len(failed) < n_captures:  # nothing is created when no capture can be read
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ParameterError(f"-o {out}: cannot create the archive folder: {exc.strerror or exc}") from None
    return tasks, existing, failed


def _remove_own_temp_files(out: Path, run_started: float) -> None:
    """Remove what a dead run left: temporary partitions in :data:`TMP_NAME`'s format, older than this run.

    Nothing else in the folder is touched (a user's ``.tmp-notes.txt``, other
    programs' files); another live run cannot be writing here, the lock says so.
    """
    for f in out.iterdir():
        if not TMP_NAME.fullmatch(f.name):
            continue
        try:
            st = f.lstat()
        except OSError:
            continue
        if stat.S_ISREG(st.st_mode) and st.st_mtime < run_started:
            f.unlink(missing_ok=True)


def _failure_line(exc: BaseException) -> str:
    """One line for a capture or task that failed (an FmcwError's message; the type for anything else)."""
    text = " ".join(str(exc).split())
    if isinstance(exc, (FmcwError, OSError)) and text:
        return text[:1000]
    return f"{type(exc).__name__}: {text[:300]}" if text else type(exc).__name__


@contextlib.contextmanager
def archive_lock(out_dir):
    """Hold ``OUT/.fmcw-archive.lock`` (an advisory ``flock``) while a run writes into ``out_dir``.

    The folder is created when missing (and removed again at the end when
    the run left nothing in it but the lock). A second run into the same
    folder gets a :class:`ParameterError` at once, naming the run that holds
    it. The lock goes with its process: a run that died leaves no stale lock.
    """
    import fcntl

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ParameterError(f"-o {out}: exists and is not a folder; the archive is a folder of partitions")
    created = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd = os.open(out / LOCK_NAME, os.O_RDWR | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | os.O_CLOEXEC, 0o644)
    except OSError as exc:
        raise ParameterError(f"-o {out}: cannot create the archive folder's lock: {exc.strerror or exc}") from None
    try:
        locked = True
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
            raise ParameterError(f"-o {out}: another fmcw archive process is writing into this folder "
                                 f"({' '.join(holder.split())[:120] or 'unknown process'}); wait for it to end, "
                                 "or write to another folder") from None
        except OSError as exc:  # a file system without locks (some network mounts): go on, and say so
            import warnings

            locked = False
            warnings.warn(f"-o {out}: cannot lock the archive folder ({exc.strerror or exc}); make sure no other "
                          "fmcw archive process writes into it at the same time", stacklevel=3)
        if locked:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} since {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime())}\n".encode(),
                      0)
        try:
            yield out
        finally:
            if locked:
                os.ftruncate(fd, 0)
    finally:
        os.close(fd)
        if created:
            with contextlib.suppress(OSError):
                if [f.name for f in out.iterdir()] == [LOCK_NAME]:
                    (out / LOCK_NAME).unlink()
                    out.rmdir()


# ----------------------------------------------------------------- running
def _task_failure(task, exc: BaseException) -> dict:
    return {"partition": task.partition, "capture_id": task.capture_id, "n_frames": task.n_frames,
            "status": "error", "error": f"frames [{task.frame_start}, {task.frame_stop}): {_failure_line(exc)}",
            "n_points": 0, "damaged_frames": 0}


def task_chunks(tasks, n_threads: int) -> list:
    """``tasks`` in runs of consecutive tasks, one run per Dask task: at most :data:`CHUNK_TASKS_MAX` a run, at
    least :data:`CHUNKS_PER_THREAD` runs per worker thread (where there are that many tasks), and as many runs as
    a whole number of rounds of the threads needs, their lengths within one of each other.

    The last condition is what keeps every worker busy to the end: 120 tasks in 15 runs of 8 on 2 workers leave
    one worker idle for the 15th run (a fifteenth of the time); in 16 runs of 7 or 8 they finish together.

    Examples
    --------
    >>> [len(c) for c in task_chunks(list(range(40)), 2)], [len(c) for c in task_chunks(list(range(5)), 2)]
    ([5, 5, 5, 5, 5, 5, 5, 5], [1, 1, 1, 1, 1])
    >>> [len(c) for c in task_chunks(list(range(120)), 2)]
    [8, 8, 8, 8, 8, 8, 8, 8, 7, 7, 7, 7, 7, 7, 7, 7]
    """
    tasks = list(tasks)
    if not tasks:
        return []
    threads = max(1, int(n_threads))
    n_runs = max(-(-len(tasks) // CHUNK_TASKS_MAX), CHUNKS_PER_THREAD * threads)
    n_runs = min(len(tasks), -(-n_runs // threads) * threads)  # whole rounds of the threads
    size, longer = divmod(len(tasks), n_runs)
    bounds = list(itertools.accumulate((size + (k < longer) for k in range(n_runs)), initial=0))
    return [tasks[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def run_chunk(tasks, out_dir, fn=None) -> list:
    """Run archive tasks one after the other in this process (what one Dask task does): a summary dict each;
    a task that raises gets its failure summary and the next one runs."""
    fn = run_task if fn is None else fn
    out = []
    for t in tasks:
        try:
            out.append(fn(t, out_dir))
        except Exception as exc:  # noqa: BLE001 - MemoryError, a timeout ...: this task is reported
            out.append(_task_failure(t, exc))
    return out


def _progress(total, disable):
    from tqdm import tqdm

    return tqdm(total=total, unit="task", file=sys.stderr, disable=True if disable else None, leave=False,
                desc="archive")


def _collect(result: ArchiveResult, r: dict, tasks_by_partition) -> None:
    result.results.append(r)
    if r["status"] == "done":
        result.computed += 1
        result.n_frames += r["n_frames"]
        result.n_points += r["n_points"]
        result.damaged_frames += r["damaged_frames"]
    elif r["status"] == "exists":
        result.existing += 1
    else:
        task = tasks_by_partition.get(r["partition"])
        where = task.capture_path if task is not None else r["capture_id"]
        result.failed.setdefault(where, r.get("error", "failed"))


def local_cluster(workers=None, **kwargs):
    """A :class:`dask.distributed.LocalCluster` of ``workers`` single-threaded processes (default: the cores)."""
    from dask.distributed import LocalCluster

    n = (os.cpu_count() or 1) if workers is None else int(workers)
    if n < 1:
        raise ParameterError(f"--workers = {workers!r} is outside the allowed range [1, inf)")
    opts = dict(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, env=dict(WORKER_ENV))
    opts.update(kwargs)
    import dask

    # - tasks are alike and known at once: each worker gets its share up front rather than one at a time
    #   (queuing makes a worker wait a scheduler round trip between tasks, long on a loaded machine);
    # - no MALLOC_TRIM_THRESHOLD_ (Dask's default 64 KiB): setting it turns off glibc's adaptive mmap
    #   threshold, so every frame-sized buffer would be a fresh mmap, page-faulted in and zeroed (3x the CPU
    #   time per frame of the same task run serially)
    # - no statistical profiler thread taking the GIL every 10 ms from the thread that runs the chain
    with dask.config.set({"distributed.scheduler.worker-saturation": float("inf"),
                          "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                          "distributed.worker.profile.enabled": False}):
        return LocalCluster(**opts)


def run_archive(tasks, out_dir, *, engine="serial", scheduler=None, workers=None, client=None, progress=True,
                task_fn=None, existing=0, failed=None) -> ArchiveResult:
    """Run archive tasks and collect their summaries.

    Parameters
    ----------
    tasks : sequence of ArchiveTask
        From :func:`plan_archive`.
    out_dir : path-like
    engine : {"serial", "dask"}
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); its
        workers must see ``out_dir`` and the captures at the same paths.
    workers : int, optional
        Worker processes of the local cluster (default: the cores).
    client : dask.distributed.Client, optional
        Use this client (and its cluster) instead.
    progress : bool
        Progress bar on stderr.
    task_fn : callable, optional
        ``task_fn(task, out_dir) -> dict`` (default :func:`run_task`).
    existing : int
    failed : dict
        Carried into the result (from :func:`plan_archive`).
    """
    if engine not in ENGINES:
        raise ParameterError(f"--engine = {engine!r} is not one of {ENGINES}")
    if engine == "serial" and (scheduler is not None or client is not None):
        raise ParameterError("--scheduler needs --engine dask")
    fn = run_task if task_fn is None else task_fn
    out = str(Path(out_dir))
    tasks = list(tasks)
    by_part = {t.partition: t for t in tasks}
    result = ArchiveResult(existing=int(existing), failed=dict(failed or {}))
    # one task per profile and settings: each process builds those chains (FFTW plans) before the clock starts
    # (only for the chain's own tasks: another task_fn, such as archive compress, builds no chain)
    profiles = (list({(t.profile_text, t.device, t.settings_json): t for t in tasks}.values())
                if task_fn is None else [])
    if engine == "serial":
        prepare_worker(profiles)
        t0 = time.perf_counter()
        with _progress(len(tasks), not progress) as bar:
            for t in tasks:
                try:
                    r = fn(t, out)
                except Exception as exc:  # noqa: BLE001 - MemoryError, a timeout ...: this capture is skipped
                    r = _task_failure(t, exc)
                _collect(result, r, by_part)
                bar.update(1)
        result.seconds = time.perf_counter() - t0
        return result
    try:
        from dask.distributed import Client, as_completed
        from distributed import KilledWorker
    except ModuleNotFoundError as exc:
        raise FmcwError(f"--engine dask needs dask.distributed ({exc}); install the extra: "
                        "pip install 'mmwave-pose[archive]'") from None
    own_client = own_cluster = None
    try:
        if client is None:
            if scheduler is not None:
                try:
                    own_client = client = Client(scheduler, timeout="30s")
                except (OSError, TimeoutError, ValueError) as exc:
                    raise ParameterError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
            else:
                own_cluster = local_cluster(workers)
                own_client = client = Client(own_cluster)
        client.run(prepare_worker, profiles)
        t0 = time.perf_counter()
        run = uuid.uuid4().hex[:8]
        # several partitions per Dask task (task_chunks); each partition is still written on its own, atomically
        chunks = task_chunks(tasks, sum(client.nthreads().values()))
        futures = client.map(run_chunk, chunks, out_dir=out, fn=task_fn,
                             key=[f"fmcw-archive-{run}-{c[0].partition}-{len(c)}" for c in chunks], pure=False)
        keyed = dict(zip((f.key for f in futures), chunks))
        with _progress(len(tasks), not progress) as bar:
            # results fetched as each chunk completes, concurrently (not one blocking round trip after another)
            for fut, rs in as_completed(futures, with_results=True, raise_errors=False):
                chunk = keyed[fut.key]
                try:
                    if isinstance(rs, BaseException):  # cancelled
                        raise rs
                    if fut.status == "error":  # (type, exception, traceback)
                        raise rs[1].with_traceback(rs[2])
                except KilledWorker as exc:
                    rs = [{"partition": t.partition, "capture_id": t.capture_id, "n_frames": t.n_frames,
                           "status": "error", "error": f"frames [{t.frame_start}, {t.frame_stop}) killed its "
                                                       f"workers repeatedly ({exc})"} for t in chunk]
                except Exception as exc:  # noqa: BLE001 - raised in the chunk, outside its tasks
                    rs = [_task_failure(t, exc) for t in chunk]
                for r in rs:
                    _collect(result, r, by_part)
                fut.release()
                bar.update(len(chunk))
        result.seconds = time.perf_counter() - t0
    finally:
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    return result
