"""End-to-end latency: int16 ADC frames of both radars (in memory) to the 25-joint skeleton, on one core.

What one frame costs, timed per stage: the chain of R-1 (``chain_r1``) and
of R-2 (``chain_r2``), the association of the two frames by timestamp
(:class:`live.associate.Associator`), the encoding of the two clouds
(``encode``: the two mm-Pose images, or the point-set features of a
``--model`` trained with ``fmcw pose train --model points``; the model's
``encode_frame``, as ``fmcw live`` runs it) and the network at batch 1
(``model``). Frames: a
simulated person seen by the paper's two radars (default the packaged
mm-Pose AWR1642 profile), computed once and cycled.

The inference backends of :mod:`pose.inference` (torch eager, TorchScript,
int8, the low-rank network, ONNX Runtime at one thread) are measured side by
side on the encoded frames; the end-to-end run uses the fastest whose
predictions stay within ``--tolerance-cm`` of fp32 (what ``fmcw live
--backend auto`` picks; ``fmcw live --backend-from`` reads this result).

``frames_per_s_one_core`` is ``1000 / median e2e ms``; ``frames_per_s_all_cores``
runs the same loop in one worker process per core at once (each single
threaded) and adds their rates.

The measurement runs in a child process with one thread for numba, BLAS and
OpenMP (torch at one thread), unless ``--in-process``.

The causal temporal model (``fmcw pose train --model temporal``, or a
point-set model of more than one frame) is timed
the same way, on the same frames, as ``temporal``: its rolling window (one
new frame per call, :class:`pose.inference.RollingWindow`) in place of the
1-frame network, with the faster of its backends within tolerance. Its model
is ``--temporal-model`` (a checkpoint), else an untrained default
``TemporalNet`` of ``--window`` frames; ``--no-temporal`` leaves it out.
When ``--model`` itself reads windows (temporal, or a point-set model of
more than one frame), ``temporal`` repeats the main figures.

``e2e_cpu`` is the same loop's CPU time (``time.thread_time``): what a frame
costs with the core to itself, without the time other processes held it (on
a shared machine the wall-clock p99 measures those).

``--json`` prints ``{"e2e": {"median_ms", "p99_ms"}, "e2e_cpu": {...}, "stages": {"chain_r1",
"chain_r2", "encode", "model"}, "backend", "frames_per_s_one_core",
"frames_per_s_all_cores", ...}`` (stages in median ms), plus ``backends``
(each backend's batch-1 median/p99 ms and its difference from fp32 in cm)
and ``temporal`` (``{"model", "window", "backend", "backends", "model_ms":
{"median_ms", "p99_ms"}, "e2e": {"median_ms", "p99_ms"}, "target_model_ms"}``,
or None).
"""

from __future__ import annotations

import os

from fmcw.errors import ParameterError

from ._worker import run_single_threaded, worker_result

__all__ = ["add_arguments", "run", "format_result", "measure"]


def add_arguments(parser) -> None:
    parser.add_argument("--cfg", default=None, help="chirp profile (default: the packaged mm-Pose profile)")
    parser.add_argument("--model", default=None,
                        help="two-radar checkpoint, mm-Pose or point-set (default: untrained paper network)")
    parser.add_argument("--frames", type=int, default=300, help="frames timed end to end (default %(default)s)")
    parser.add_argument("--scene-frames", type=int, default=8, help="distinct simulated frames (default %(default)s)")
    parser.add_argument("--backend-repeat", type=int, default=100, help="batch-1 calls timed per backend")
    parser.add_argument("--tolerance-cm", type=float, default=0.1, help="accuracy tolerance of the backend choice")
    parser.add_argument("--backend", default=None, help="time this backend end to end instead of the fastest")
    parser.add_argument("--workers", type=int, default=None, help="processes of the all-cores figure (default: cores)")
    parser.add_argument("--temporal-model", default=None, metavar="T.pt",
                        help="temporal checkpoint timed as `temporal` (default: untrained, --window frames)")
    parser.add_argument("--window", type=int, default=10, help="frames of the untrained temporal model (default 10)")
    parser.add_argument("--no-temporal", action="store_true", help="do not time the temporal model")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--in-process", action="store_true", help="measure in this process (threads as they are)")


def _model(path, window=None):
    """The checkpoint, or an untrained network with encoder bounds of the simulated room (and the point order
    of ``fmcw pose train``).

    Untrained: the paper's mm-Pose, or with ``window`` a default temporal model of that many frames.
    """
    if path:
        from pose.checkpoint import load_checkpoint

        from live.pipeline import LIVE_ENCODERS

        model = load_checkpoint(path)
        if model.encoder is None or model.encoder.kind not in LIVE_ENCODERS:
            raise ParameterError(f"{path}: the end-to-end benchmark needs a two-radar model that fmcw live runs "
                                 f"(encoder {' or '.join(LIVE_ENCODERS)}), not "
                                 f"{'none' if model.encoder is None else model.encoder.kind}")
        return model
    import numpy as np

    from fmcw.pointcloud import DEFAULT_POWER_FIELD
    from pose.checkpoint import PoseModel
    from pose.encode import ImageEncoder
    from pose.model import MmPoseNet, TemporalConfig, TemporalNet
    from pose.train import TrainConfig

    # the point order a trained model has by default (fmcw pose train --order)
    enc = ImageEncoder(order=TrainConfig.order,
                       bounds={"depth_m": (0.0, 6.0), "lateral_m": (-3.0, 3.0), "elevation_m": (-1.0, 3.0),
                               "power_xy_db": (0.0, 80.0), "power_xz_db": (0.0, 80.0)})
    import torch

    with torch.random.fork_rng():  # the same weights every run, so the backend chosen within tolerance does not vary
        torch.manual_seed(0)
        net = MmPoseNet() if window is None else TemporalNet(TemporalConfig(window=int(window)))
    # as if trained on the simulated pose dataset: clouds without peak grouping, the default power field
    summary = {"peak_grouping": False, "power_field": DEFAULT_POWER_FIELD}
    return PoseModel(net.eval(), enc, np.zeros((25, 3), np.float32), info={"two_radar": True, "provenance": summary})


def _stats_ms(seconds) -> dict:
    import numpy as np

    ms = np.asarray(seconds) * 1e3
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99))}


def _encode_all(encoder, clouds):
    """float32 ``(n, *input_shape)``: every frame's ``(R-1, R-2)`` points of ``clouds``, encoded one by one."""
    import numpy as np

    return np.concatenate([encoder.encode_frame(p1, p2) for p1, p2 in clouds])


def _temporal(cfg, model, clouds, sim, frames, backend_repeat, tolerance_cm, path, window, main=None) -> dict:
    """The e2e loop with the temporal model's rolling window: its backends, the chosen one, model and e2e times."""
    from pose.inference import choose_backend, compare_backends

    if main is not None:  # --model is temporal: the main run is this one
        return {"model": path, "window": int(model.window), "backend": main["backend"], "backends": main["backends"],
                "model_ms": main["model_ms"], "e2e": main["e2e"], "target_model_ms": 2.0}
    table = compare_backends(model.net, _encode_all(model.encoder, clouds), repeat=int(backend_repeat))
    chosen = choose_backend(table, tolerance_cm)
    predict = table[chosen]["fn"]
    predict.reset()
    t = _loop(cfg, model, predict, sim, int(frames))
    return {"model": path or f"untrained temporal model (default config, window {model.window})",
            "window": int(model.window), "backend": chosen,
            "backends": {k: {kk: vv for kk, vv in v.items() if kk != "fn"} for k, v in table.items()},
            "model_ms": _stats_ms(t["model"]), "e2e": _stats_ms(t["e2e"]), "target_model_ms": 2.0}


def _loops(cfg, model, mountings) -> dict:
    """One :class:`fmcw.chain.FrameLoop` per radar, its chain made as the model's training clouds were
    (:func:`fmcw.provenance.pose_chain_options` of the checkpoint's provenance)."""
    from fmcw.chain import Chain, FrameLoop
    from fmcw.provenance import pose_chain_options

    summary = model.info.get("provenance")
    return {r: FrameLoop(Chain(cfg, mounting=m, **pose_chain_options(summary, r))) for r, m in mountings.items()}


def _loop(cfg, model, predict, frames, n, time_stages=True):
    """Run ``n`` frames through chain R-1, chain R-2, association, encoding and the model; per-stage seconds."""
    import gc
    import time

    import numpy as np

    from fmcw.provenance import pose_power_field
    from live.associate import Associator
    from live.pipeline import cloud_xyzp

    loops = _loops(cfg, model, frames["mountings"])
    power_field = pose_power_field(model.info.get("provenance"))
    assoc = Associator(0.5 * float(cfg.frame_period_s))
    enc = model.encoder
    period = float(cfg.frame_period_s)
    a1, a2 = frames["R-1"], frames["R-2"]
    m = len(a1)
    for radar, loop in loops.items():  # warm-up: compile or load the kernels; calibDcRangeSig from the scene
        loop.warm_up()
        loop.calibrate(frames[radar])
    l1, l2 = loops["R-1"], loops["R-2"]
    out = {s: np.empty(n) for s in ("chain_r1", "chain_r2", "associate", "encode", "model", "e2e", "e2e_cpu")}
    gc.collect()
    gc.freeze()  # what exists now (torch, the chains) is never scanned again: no long collection inside a frame
    pc, tc = time.perf_counter, time.thread_time
    for i in range(n):
        k = i % m
        c0 = tc()
        t0 = pc()
        c1 = l1.step(a1[k], i, i * period)
        t1 = pc()
        c2 = l2.step(a2[k], i, i * period + 0.002)
        t2 = pc()
        assoc.add("R-1", i * period, c1)
        pair = assoc.add("R-2", i * period + 0.002, c2)
        t3 = pc()
        p1, p2 = cloud_xyzp(pair[0], power_field), cloud_xyzp(pair[1], power_field)
        x = enc.encode_frame(p1, p2)
        t4 = pc()
        joints = predict(x)
        t5 = pc()
        out["e2e_cpu"][i] = tc() - c0
        if joints.shape != (1, 25, 3):
            raise RuntimeError(f"the model gave {joints.shape}, not (1, 25, 3)")
        for s, v in (("chain_r1", t1 - t0), ("chain_r2", t2 - t1), ("associate", t3 - t2), ("encode", t4 - t3),
                     ("model", t5 - t4), ("e2e", t5 - t0)):
            out[s][i] = v
    return out


def _simulate(cfg, scene_frames, seed):
    from live.sources import simulated_frames

    frames, _, sc = simulated_frames(cfg, "walk", scene_frames, seed, 300, clutter=True)
    return {"R-1": frames["R-1"], "R-2": frames["R-2"], "mountings": {r.name: r.mounting for r in sc.radars}}


def _throughput_worker(cfg_path, model_path, backend, n, scene_frames, seed):
    """One all-cores worker: frames per second of the e2e loop (single threaded)."""
    import torch

    from fmcw.config import load_config
    from pose.inference import build_backend

    torch.set_num_threads(1)
    cfg = load_config(cfg_path)
    model = _model(model_path)
    predict = build_backend(backend, model.net, model.encoder.input_shape)
    frames = _simulate(cfg, scene_frames, seed)
    _loop(cfg, model, predict, frames, 5)
    import time

    t0 = time.perf_counter()
    _loop(cfg, model, predict, frames, n)
    return n / (time.perf_counter() - t0)


def measure(cfg_path=None, model_path=None, frames=300, scene_frames=8, backend_repeat=100, tolerance_cm=0.1,
            backend=None, workers=None, seed=0, temporal_model=None, window=10, no_temporal=False) -> dict:
    import numpy as np
    import torch

    from fmcw.config import load_config
    from fmcw.errors import ParameterError
    from pose.inference import build_backend, choose_backend, compare_backends
    from live.pipeline import cloud_xyzp

    torch.set_num_threads(1)
    cfg = load_config(cfg_path)
    model = _model(model_path)
    sim = _simulate(cfg, scene_frames, seed)
    # the backends compared on the encoded frames of this scene
    from fmcw.provenance import pose_power_field

    loops = _loops(cfg, model, sim["mountings"])
    power_field = pose_power_field(model.info.get("provenance"))
    for radar, loop in loops.items():
        loop.calibrate(sim[radar])
    clouds = [tuple(cloud_xyzp(loops[r].step(sim[r][k], k), power_field) for r in ("R-1", "R-2"))
              for k in range(len(sim["R-1"]))]
    xs = _encode_all(model.encoder, clouds)
    table = compare_backends(model.net, xs, repeat=int(backend_repeat))
    chosen = backend or choose_backend(table, tolerance_cm)
    predict = table[chosen]["fn"] if chosen in table and not table[chosen].get("error") else \
        build_backend(chosen, model.net, model.encoder.input_shape)
    if hasattr(predict, "reset"):  # a temporal model's window: the timed stream starts afresh
        predict.reset()
    t = _loop(cfg, model, predict, sim, int(frames))
    ms = {k: v * 1e3 for k, v in t.items()}
    e2e = _stats_ms(t["e2e"])
    e2e_med = e2e["median_ms"]
    n_workers = int(workers or os.cpu_count() or 1)
    rates = []
    if n_workers > 1:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        with ctx.Pool(n_workers) as pool:
            rates = pool.starmap(_throughput_worker, [(cfg_path, model_path, chosen, int(frames), int(scene_frames),
                                                       seed + w) for w in range(n_workers)])
    all_cores = float(sum(rates)) if rates else 1e3 / e2e_med
    backends = {k: {kk: vv for kk, vv in v.items() if kk != "fn"} for k, v in table.items()}
    temporal = None
    if model.window > 1 or model.kind == "temporal":
        temporal = _temporal(cfg, model, clouds, sim, frames, backend_repeat, tolerance_cm, model_path, window,
                             main={"backend": chosen, "backends": backends, "model_ms": _stats_ms(t["model"]),
                                   "e2e": _stats_ms(t["e2e"])})
    elif not no_temporal:
        tmodel = _model(temporal_model, window)
        if not tmodel.reads_windows:
            raise ParameterError(f"--temporal-model {temporal_model}: a {tmodel.kind} model of single frames, not a "
                                 "temporal one (a rolling window)")
        temporal = _temporal(cfg, tmodel, clouds, sim, frames, backend_repeat, tolerance_cm, temporal_model, window)
    return {
        "e2e": e2e,
        "e2e_cpu": _stats_ms(t["e2e_cpu"]),
        "stages": {k: float(np.median(ms[k])) for k in ("chain_r1", "chain_r2", "encode", "model")},
        "backend": chosen,
        "frames_per_s_one_core": 1e3 / e2e_med,
        "frames_per_s_all_cores": all_cores,
        "associate_ms": float(np.median(ms["associate"])),
        "workers": n_workers,
        "backends": backends,
        "temporal": temporal,
        "tolerance_cm": float(tolerance_cm),
        "model": model_path or "untrained mm-Pose (paper architecture)",
        "frames": int(frames),
        "fft_backend": loops["R-1"].chain.fft_backend,
        "target_p99_ms": 3.0,
    }


def run(args) -> dict:
    kwargs = {"cfg_path": args.cfg, "model_path": args.model, "frames": args.frames, "scene_frames": args.scene_frames,
              "backend_repeat": args.backend_repeat, "tolerance_cm": args.tolerance_cm, "backend": args.backend,
              "workers": args.workers, "seed": args.seed, "temporal_model": args.temporal_model,
              "window": args.window, "no_temporal": args.no_temporal}
    if args.in_process:
        return measure(**kwargs)
    # the inputs are checked here, so that a bad --cfg or --model is refused in one line before the worker starts
    from fmcw.config import load_config

    load_config(args.cfg)
    if args.model:
        _model(args.model)
    if args.temporal_model and not args.no_temporal:
        if not _model(args.temporal_model).reads_windows:
            raise ParameterError(f"--temporal-model {args.temporal_model}: not a temporal model (a rolling window)")
    return worker_result(run_single_threaded("bench.e2e", "measure", kwargs), "e2e")


def format_result(r: dict) -> str:
    lines = [f"end to end (2 radars, ADC in memory -> skeleton), one core, backend {r['backend']}: "
             f"median {r['e2e']['median_ms']:.2f} ms, p99 {r['e2e']['p99_ms']:.2f} ms "
             f"(target p99 <= {r['target_p99_ms']:g} ms); CPU time of the thread: median "
             f"{r['e2e_cpu']['median_ms']:.2f} ms, p99 {r['e2e_cpu']['p99_ms']:.2f} ms",
             "stages (median ms): " + ", ".join(f"{k} {v:.3f}" for k, v in r["stages"].items())
             + f", associate {r['associate_ms']:.4f}",
             f"frames/s: one core {r['frames_per_s_one_core']:.0f}, all cores ({r['workers']} workers) "
             f"{r['frames_per_s_all_cores']:.0f}",
             f"{'backend':12s} {'b1 median ms':>12s} {'b1 p99 ms':>10s} {'mean |diff| cm':>15s}"]
    for k, v in r["backends"].items():
        if v.get("error"):
            lines.append(f"{k:12s} failed: {v['error']}")
        else:
            lines.append(f"{k:12s} {v['median_ms']:12.3f} {v['p99_ms']:10.3f} {v['mean_abs_diff_cm']:15.4f}")
    t = r.get("temporal")
    if t:
        lines.append(f"temporal model ({t['model']}), rolling window of {t['window']} frames, backend {t['backend']}: "
                     f"model {t['model_ms']['median_ms']:.2f} ms per new frame (p99 {t['model_ms']['p99_ms']:.2f}; "
                     f"target <= {t['target_model_ms']:g} ms), end to end median {t['e2e']['median_ms']:.2f} ms, "
                     f"p99 {t['e2e']['p99_ms']:.2f} ms")
    return "\n".join(lines)
