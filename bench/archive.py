"""Archive throughput: fmcw archive process serially and on Dask local clusters of 1 and 2 workers.

The archive: ``--captures`` captures of ``--frames`` frames each with the
packaged mm-Pose profile (128 samples x 128 loops x 2 TX x 4 RX, 512 KiB a
frame, 20 frames/s). One ``fmcw simulate`` run of a walking person gives R-1
and R-2; further captures are hard-linked copies of them (with their
sidecars) in folders of their own: the chain's cost depends on the profile
and the scene, not on which file it reads. Generated once into
``$FMCW_CACHE/bench-archive-<frames>`` (default ``~/.cache/fmcw``).

Each engine processes the whole archive into a fresh output folder (tasks
of ``--frames-per-task`` frames, default about 1 s, Parquet written). Dask
workers are started and warmed up (kernels loaded, chain built) before the
clock starts; the clock covers planning-free task execution and writing.
The measurement runs in a child process with one thread per numeric
library (inherited by the workers).

``--json`` prints ``{"serial": {"frames_per_s", "cpu_ms_per_frame"}, "dask":
{"workers": {"1": frames_per_s, "2": frames_per_s}, "cpu_ms_per_frame_workers",
"cpu_ms_per_frame_client"}, "scaling_efficiency", "per_core_vs_serial",
"per_core_cpu_vs_serial", "load_average", ...}``; ``scaling_efficiency`` is the
2-worker rate over twice the 1-worker rate, ``per_core_vs_serial`` the
1-worker rate over the serial rate. The CPU time of the reported runs, per
frame: ``serial.cpu_ms_per_frame`` (the process), Dask's summed over its
workers and, apart, this process's (client and local scheduler);
``per_core_cpu_vs_serial`` is serial's over one worker's, the per-core ratio
that other load on the machine does not change. Targets: per-core rate
within 20 % of serial, 2 workers >= 1.8x one worker on a 2-core machine.
Each engine runs ``--repeat`` times (default
3) and its fastest run is reported (the machine's other load only slows a
run down); ``runs_frames_per_s`` lists every run, which shows the noise.
"""

from __future__ import annotations

import os

from ._worker import run_single_threaded, worker_result

#: Frames per capture by default: 4 x 600 frames are about 1.2 s of serial work at 2000 frames/s, so the
#: rates measure throughput; with 200 a 2-worker run lasted 0.26 s and Dask's fixed start of a run
#: (about 0.03 s) was a tenth of it (2 workers 1.68-1.73x one worker, against 1.80-1.86x with 600).
DEFAULT_FRAMES = 600

__all__ = ["add_arguments", "run", "format_result", "measure", "make_archive"]


def add_arguments(parser) -> None:
    parser.add_argument("--captures", type=int, default=4, help="captures in the archive (default %(default)s)")
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help="frames per capture (default %(default)s)")
    parser.add_argument("--frames-per-task", type=int, default=None, help="frames per task (default about 1 s)")
    parser.add_argument("--repeat", type=int, default=3,
                        help="runs of each engine; the fastest is reported, all are listed (default %(default)s)")
    parser.add_argument("--in-process", action="store_true", help="measure in this process (threads as they are)")


def make_archive(frames: int, captures: int):
    """The cached simulated archive folder (made on first use)."""
    from pathlib import Path

    from fmcw.simulate import run_simulation
    from fmcw.config import load_config

    root = Path(os.environ.get("FMCW_CACHE") or Path.home() / ".cache" / "fmcw") / f"bench-archive-{frames}"
    base = root / "run-0"
    if not (base / "skeleton.npz").exists():
        run_simulation(load_config(None), "walk", frames, 0, base, n_scatterers=200,
                       start_utc="2024-05-01T12:00:00Z")
    caps = []
    for i in range(captures):
        radar = ("R-1", "R-2")[i % 2]
        src = base / radar
        if i < 2:
            caps.append(src / "adc_data.bin")
            continue
        dst = root / f"copy-{i // 2}" / radar
        if not (dst / "adc_data.bin.json").exists():
            dst.mkdir(parents=True, exist_ok=True)
            for f in src.iterdir():
                if not (dst / f.name).exists():
                    os.link(f, dst / f.name)
        caps.append(dst / "adc_data.bin")
    return caps


def _warm():
    """Load the chain's kernels in this process (a worker) before timing."""
    import numpy as np

    from fmcw.chain import Chain
    from fmcw.config import load_config

    cfg = load_config(None)
    chain = Chain(cfg)
    chain(np.zeros((cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2), np.int16))
    return True


def _cpu_s() -> float:
    """CPU seconds (user + system) this process has used: the client's, or a worker's through ``client.run``."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure(frames=DEFAULT_FRAMES, captures=4, frames_per_task=None, repeat=3) -> dict:
    import shutil
    import tempfile
    import time

    from dask.distributed import Client

    from fmcw.archive import chain_settings, plan_archive, run_archive
    from fmcw.archive.engine import local_cluster

    caps = make_archive(frames, captures)
    settings = chain_settings()
    scratch = tempfile.mkdtemp(prefix="fmcw-bench-archive-")
    out = {"captures": len(caps), "frames_per_capture": frames, "frames_per_task": frames_per_task}
    try:
        def once(name, client=None, **kw):
            """One run; its CPU milliseconds per frame are set on the result: ``cpu_ms_workers`` (this process
            when serial, the sum over the workers on Dask) and ``cpu_ms_client`` (this process: the client and
            the local cluster's scheduler on Dask)."""
            folder = os.path.join(scratch, name)
            tasks, _, failed = plan_archive(caps, folder, settings, frames_per_task=frames_per_task)
            if failed:
                raise RuntimeError(f"bench archive: captures failed: {failed}")
            w0, c0 = (client.run(_cpu_s) if client is not None else {}), _cpu_s()
            res = run_archive(tasks, folder, progress=False, client=client, **kw)
            c1, w1 = _cpu_s(), (client.run(_cpu_s) if client is not None else {})
            ms = 1e3 / max(res.n_frames, 1)
            res.cpu_ms_client = (c1 - c0) * ms
            res.cpu_ms_workers = sum(w1[k] - w0[k] for k in w1 if k in w0) * ms if client is not None \
                else res.cpu_ms_client
            shutil.rmtree(folder)
            return res

        runs = max(1, int(repeat))
        _warm()
        once("warm-serial", engine="serial")
        serial = [once(f"serial-{i}", engine="serial") for i in range(runs)]
        res = max(serial, key=lambda r: r.frames_per_s)
        out["serial"] = {"frames_per_s": res.frames_per_s, "n_frames": res.n_frames, "tasks": res.computed,
                         "seconds": res.seconds, "runs_frames_per_s": [r.frames_per_s for r in serial],
                         "cpu_ms_per_frame": res.cpu_ms_workers}
        out["dask"] = {"workers": {}, "seconds": {}, "runs_frames_per_s": {}, "cpu_ms_per_frame_workers": {},
                       "cpu_ms_per_frame_client": {}}
        for n in (1, 2):
            cluster = local_cluster(n, silence_logs=40)
            client = Client(cluster)
            try:
                client.run(_warm)
                dask = [once(f"dask-{n}-{i}", engine="dask", client=client) for i in range(runs)]
            finally:
                client.close()
                cluster.close()
            res = max(dask, key=lambda r: r.frames_per_s)
            out["dask"]["workers"][str(n)] = res.frames_per_s
            out["dask"]["seconds"][str(n)] = res.seconds
            out["dask"]["runs_frames_per_s"][str(n)] = [r.frames_per_s for r in dask]
            out["dask"]["cpu_ms_per_frame_workers"][str(n)] = res.cpu_ms_workers
            out["dask"]["cpu_ms_per_frame_client"][str(n)] = res.cpu_ms_client
        out["repeat"] = runs
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    r1, r2 = out["dask"]["workers"]["1"], out["dask"]["workers"]["2"]
    out["scaling_efficiency"] = r2 / (2 * r1)
    out["speedup_2_over_1"] = r2 / r1
    out["per_core_vs_serial"] = r1 / out["serial"]["frames_per_s"]
    # the same ratio in CPU time (what a frame costs a core, whatever else the machine runs): serial over 1 worker
    out["per_core_cpu_vs_serial"] = out["serial"]["cpu_ms_per_frame"] / out["dask"]["cpu_ms_per_frame_workers"]["1"]
    out["load_average"] = list(os.getloadavg())
    out["cpu_count"] = os.cpu_count()
    return out


def run(args) -> dict:
    params = {"frames": args.frames, "captures": args.captures, "frames_per_task": args.frames_per_task,
              "repeat": args.repeat}
    if args.in_process:
        return measure(**params)
    return worker_result(run_single_threaded("bench.archive", "measure", params), "archive")


def format_result(r: dict) -> str:
    w = r["dask"]["workers"]
    return (f"archive of {r['captures']} captures x {r['frames_per_capture']} frames: serial "
            f"{r['serial']['frames_per_s']:.1f} frames/s; dask 1 worker {w['1']:.1f}, 2 workers {w['2']:.1f} "
            f"frames/s; per core vs serial {r['per_core_vs_serial']:.2f}, 2 workers / 1 = "
            f"{r['speedup_2_over_1']:.2f} (efficiency {r['scaling_efficiency']:.2f}); CPU ms a frame: serial "
            f"{r['serial']['cpu_ms_per_frame']:.2f}, dask workers 1: {r['dask']['cpu_ms_per_frame_workers']['1']:.2f}, "
            f"2: {r['dask']['cpu_ms_per_frame_workers']['2']:.2f} (per core vs serial "
            f"{r['per_core_cpu_vs_serial']:.2f}); load average {r['load_average'][0]:.1f} on {r['cpu_count']} cores")
