"""mm-Pose network inference latency on one CPU thread (eager, TorchScript, torch.compile, int8).

Variants of the same trained network: :data:`pose.inference.DEFAULT_VARIANTS` and the others of
:func:`pose.inference.build_variant` (its module docstring lists them).

Temporal model (``temporal`` in the result; ``--temporal-model`` or the
``--model`` checkpoint when it is one, else untrained weights of the default
:class:`pose.model.TemporalConfig` with ``--window`` frames): the latency per
new frame of :class:`pose.model.TemporalPredictor` (a rolling window: only
the newest frame's branch features are computed, the previous frames'
features are cached), eager and with int8 linear layers (dynamic
quantisation, the GRU too) traced and frozen (``TemporalPredictor(optimise=True)``),
against recomputing the whole window every frame.

Batch-1 latency: ``--repeat`` calls after ``--warmup``; median and 99th
percentile. Throughput: frames per second at batch 256. With ``--model``
and ``--data`` the accuracy change of each variant against eager
(``mae_cm_17_delta``, cm, 17-joint MAE averaged over the axes) is measured
on that data; otherwise it is null and ``max_abs_diff_cm`` (largest output
difference against eager on random inputs) is reported instead.
"""

from __future__ import annotations

import time

import numpy as np

from pose.inference import DEFAULT_VARIANTS, build_variants, time_calls

__all__ = ["add_arguments", "run", "format_result"]


def add_arguments(parser) -> None:
    parser.add_argument("--model", default=None, help="trained mm-Pose checkpoint (default: untrained weights)")
    parser.add_argument("--data", default=None, help="dataset for the accuracy cost (e.g. a MARS folder)")
    parser.add_argument("--subjects", default=None, help="subjects of --data, e.g. 1,3")
    parser.add_argument("--parts", default=None, help="parts of --data, e.g. test")
    parser.add_argument("--strict-data", action="store_true",
                        help="refuse a registry dataset whose files differ from the registry's checksums")
    parser.add_argument("--compressed", default=None,
                        help="low-rank checkpoint from `fmcw pose compress` of --model (variants compressed*)")
    parser.add_argument("--repeat", type=int, default=300, help="batch-1 calls timed per variant")
    parser.add_argument("--warmup", type=int, default=30)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--temporal-model", default=None,
                        help="temporal checkpoint for the per-new-frame latency (default: --model when it is "
                             "temporal, else untrained weights)")
    parser.add_argument("--window", type=int, default=10, help="window of the untrained temporal model (default 10)")
    parser.add_argument("--no-temporal", action="store_true", help="skip the temporal model's latency")
    parser.add_argument("--variants", default=None,
                        help="comma-separated variants to run (default: " + ",".join(DEFAULT_VARIANTS)
                        + ", and compressed,compressed_int8_torchscript with --compressed)")


def _time_batch1(fn, x, warmup, repeat):
    ts = time_calls(fn, x, warmup, repeat)
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 99) * 1e3)


def _throughput(fn, xb, n=3):
    fn(xb)
    t0 = time.perf_counter()
    for _ in range(n):
        fn(xb)
    return float(n * xb.shape[0] / (time.perf_counter() - t0))


def _temporal_latency(net, warmup: int, repeat: int) -> dict:
    """Per-new-frame latency of a TemporalNet or PointNet: rolling window (eager, int8) and whole-window recomputation."""
    import torch

    from pose.model import TemporalPredictor, count_parameters

    net = net.eval()
    n = net.window
    shape = tuple(net.frame_shape)
    gen = torch.Generator().manual_seed(1)
    frame = torch.rand(shape, generator=gen).numpy()
    window = torch.rand((1, n, *shape), generator=gen)
    out = {"window": n, "temporal": getattr(net.config, "temporal", "point-set"), "parameters": count_parameters(net)}
    for name, optimise in (("rolling_eager", False), ("rolling_int8_torchscript", True)):
        live = TemporalPredictor(net, optimise=optimise)
        med, p99 = _time_batch1(live.step, frame, warmup, repeat)
        out[f"{name}_median_ms"], out[f"{name}_p99_ms"] = med, p99
        steps = [live.step(f) for f in torch.rand((3, *shape), generator=gen).numpy()]
        if not optimise:
            ref = steps
        else:
            out["int8_torchscript_max_abs_diff_cm"] = float(max(np.abs(a - b).max() for a, b in zip(steps, ref)) * 100)
    with torch.inference_mode():
        med, p99 = _time_batch1(net, window, warmup, repeat)
    out["full_window_median_ms"], out["full_window_p99_ms"] = med, p99
    return out


def run(args) -> dict:
    import copy

    import torch

    from pose.model import MmPoseNet, TemporalConfig, TemporalNet, WindowNet

    old = torch.get_num_threads()
    torch.set_num_threads(int(args.threads))
    try:
        model = encoded = None  # encoded: the checkpoint whose encoder --data times (a temporal one too)
        temporal_net, temporal_from = None, None
        if getattr(args, "temporal_model", None):
            from pose.checkpoint import load_checkpoint

            temporal_net, temporal_from = load_checkpoint(args.temporal_model).net, args.temporal_model
        if args.model:
            from pose.checkpoint import load_checkpoint

            model = encoded = load_checkpoint(args.model)
            net = model.net
            if isinstance(net, WindowNet):  # temporal or point-set: the mm-Pose variants run on untrained weights then
                temporal_net = temporal_net if temporal_net is not None else net
                temporal_from = temporal_from or args.model
                model, net = None, MmPoseNet()
        else:
            net = MmPoseNet()
        net = net.eval()
        shape = (2, 3, net.config.image_size, net.config.image_size)
        gen = torch.Generator().manual_seed(0)
        x1 = torch.rand((1, *shape), generator=gen)
        x256 = torch.rand((256, *shape), generator=gen)
        eval_x = eval_y = None
        encode_ms = None
        if encoded is not None and args.data:
            from fmcw.datasets import strict_data
            from pose.arguments import int_list, str_list
            from pose.data import load_dataset

            with strict_data(args.strict_data):
                ds = load_dataset(args.data, subjects=int_list(args.subjects), parts=str_list(args.parts))
            t0 = time.perf_counter()
            x = encoded.encode(ds)
            encode_ms = 1e3 * (time.perf_counter() - t0) / len(ds)
            if model is not None:  # the accuracy cost of the variants: on this checkpoint's own inputs
                eval_x, eval_y = torch.from_numpy(x), ds.joints_m
        compressed = None
        if args.compressed:
            from pose.checkpoint import load_checkpoint

            compressed = load_checkpoint(args.compressed).net.eval()
        if args.variants is None:
            names = list(DEFAULT_VARIANTS) + (["compressed", "compressed_int8_torchscript"] if compressed else [])
        else:
            names = [n.strip() for n in str(args.variants).split(",") if n.strip()]
        built = build_variants(copy.deepcopy(net), x1, names, compressed)
        results = {}
        ref_out = None
        ref_mae = None
        with torch.inference_mode():
            for name in names:
                fn = built[name]
                if isinstance(fn, Exception):
                    results[name] = {"batch1_median_ms": None, "batch1_p99_ms": None, "batch256_frames_per_s": None,
                                     "mae_cm_17_delta": None, "error": f"{type(fn).__name__}: {str(fn)[:300]}"}
                    continue
                med, p99 = _time_batch1(fn, x1, args.warmup, args.repeat)
                thr = _throughput(fn, x256)
                entry = {"batch1_median_ms": med, "batch1_p99_ms": p99, "batch256_frames_per_s": thr,
                         "mae_cm_17_delta": None}
                if eval_x is not None:
                    from pose.evaluate import pose_metrics

                    pred = torch.cat([fn(eval_x[s : s + 256]) for s in range(0, eval_x.shape[0], 256)]).numpy()
                    mae = pose_metrics(pred, eval_y, "17")["mae_cm_mean"]
                    if name == "eager" or ref_mae is None:
                        ref_mae = mae if name == "eager" else ref_mae
                    entry["mae_cm_17"] = mae
                    entry["mae_cm_17_delta"] = None if ref_mae is None else mae - ref_mae
                else:
                    out = fn(x256).numpy()
                    if ref_out is None and name == "eager":
                        ref_out = out
                    if ref_out is not None:
                        entry["max_abs_diff_cm"] = float(np.abs(out - ref_out).max() * 100)
                results[name] = entry
        temporal = None
        if not getattr(args, "no_temporal", False):
            if temporal_net is None:
                temporal_net = TemporalNet(TemporalConfig(window=int(getattr(args, "window", 10))))
            temporal = _temporal_latency(temporal_net, args.warmup, args.repeat)
            temporal["model"] = temporal_from or "untrained temporal model (default config)"
        return {
            "variants": results,
            "temporal": temporal,
            "threads": int(args.threads),
            "model": args.model or "untrained mm-Pose (paper architecture)",
            "compressed": args.compressed,
            "data": args.data,
            "encode_ms_per_frame": encode_ms,
            "torch": torch.__version__,
            "repeat": int(args.repeat),
        }
    finally:
        torch.set_num_threads(old)


def format_result(r: dict) -> str:
    lines = [f"mm-Pose inference, {r['threads']} thread(s), torch {r['torch']}, model: {r['model']}",
             f"{'variant':34s} {'b1 median ms':>12s} {'b1 p99 ms':>10s} {'b256 frames/s':>14s} {'MAE17 delta cm':>15s}"]
    for name, v in r["variants"].items():
        if v.get("error"):
            lines.append(f"{name:34s} failed: {v['error']}")
            continue
        d = v["mae_cm_17_delta"]
        lines.append(f"{name:34s} {v['batch1_median_ms']:12.3f} {v['batch1_p99_ms']:10.3f} "
                     f"{v['batch256_frames_per_s']:14.0f} {'n/a' if d is None else f'{d:+.3f}':>15s}")
    t = r.get("temporal")
    if t:
        lines.append(f"temporal model ({t['model']}; {t['temporal']}, window {t['window']}, {t['parameters']} "
                     "parameters), batch 1, per new frame:")
        lines.append(f"  rolling window, eager {t['rolling_eager_median_ms']:.3f} ms (p99 {t['rolling_eager_p99_ms']:.3f}),"
                     f" int8 + TorchScript {t['rolling_int8_torchscript_median_ms']:.3f} ms "
                     f"(p99 {t['rolling_int8_torchscript_p99_ms']:.3f}); "
                     f"whole window recomputed {t['full_window_median_ms']:.3f} ms")
    if r.get("encode_ms_per_frame") is not None:
        lines.append(f"encoding (batched): {r['encode_ms_per_frame']:.3f} ms per frame")
    return "\n".join(lines)
