"""Inference of the pose networks: the torch variants of a model, the backends that run it, and their timing.

Used by ``fmcw live`` (:mod:`live.inference` picks a backend), ``fmcw bench
pose`` (every variant) and ``fmcw bench e2e`` (the backends end to end).

Variants of the same trained network:

``eager``
    the module in eval mode under ``torch.inference_mode``;
``torchscript``
    ``torch.jit.trace`` + ``torch.jit.freeze`` + ``optimize_for_inference``;
``compile``
    ``torch.compile`` (inductor; needs a C++ compiler, skipped with the error otherwise);
``int8``
    dynamic int8 quantisation of the linear layers
    (``torch.ao.quantization.quantize_dynamic``), weights int8, activations
    quantised per batch;
``int8_torchscript``
    the int8 model traced and frozen;
``lowrank<R>_int8_torchscript`` (e.g. ``lowrank128_int8_torchscript``)
    the first dense layer (32768 × 512 weights, 64 MiB in float32, which
    no cache of this machine holds) replaced by its rank-R truncated SVD
    (two linear layers, ``32768 × R`` and ``R × 512``), then int8 linear
    layers, traced and frozen: an approximation of the trained network,
    not the same arithmetic, so its accuracy cost is what to look at;
``lowrank<R>_conv<C>_int8_torchscript`` (e.g. ``lowrank64_conv16_int8_torchscript``)
    as above, and each branch's last (64-channel) convolution replaced by
    the rank-C SVD of its weight (:func:`pose.compress.compress_mmpose`
    without calibration data): the latency of the compressed network, with
    the weight-SVD's accuracy (``--compressed`` gives the calibrated one);
``fused_int8_torchscript``
    the two branches' convolutions merged into grouped convolutions (one
    call per layer for both images; the same arithmetic), channels-last,
    int8 linear layers, traced and frozen;
``compressed``, ``compressed_int8_torchscript``
    the low-rank network given with ``--compressed`` (``fmcw pose compress``
    of ``--model``: factorised first dense layer and 64-channel
    convolutions, calibrated and fine-tuned on training data), in eager
    mode, and with int8 linear layers, traced and frozen. Included in the
    default variants when ``--compressed`` is given.

Backends (:func:`build_backend`; all at batch 1 on one thread in the live loop):

``eager``
    the torch module under ``torch.inference_mode`` (the fp32 reference);
``torchscript``
    traced, frozen and ``optimize_for_inference``;
``int8``
    dynamic int8 linear layers, traced and frozen (the ``int8_torchscript`` variant);
``lowrank``
    the low-rank network of :func:`pose.compress.compress_mmpose` (first dense
    layer at rank 64, weight SVD) with int8 linear layers, traced and frozen;
    a checkpoint already made by ``fmcw pose compress`` is used as it is;
``onnx``
    the fp32 network exported to ONNX and run by ONNX Runtime on one thread.

A temporal model (:class:`pose.model.TemporalNet`) runs as a
:class:`RollingWindow`: each call adds the frames it is given to the window
and returns the newest frame's skeleton, computing only the new frame's
features (:class:`pose.model.TemporalPredictor`). Its backends are
``eager`` (fp32) and ``int8`` (int8 linear layers, traced and frozen):
:data:`TEMPORAL_BACKENDS`.

:func:`choose_backend` times the candidates on the inputs at hand and takes
the fastest whose predictions stay within ``tolerance_cm`` (mean absolute
joint-coordinate difference against ``eager``, which bounds the change of
any mean absolute error: ``|MAE_b - MAE_fp32| <= mean |pred_b - pred_fp32|``).
"""

from __future__ import annotations

import copy
import io
import re
import time
import warnings

import numpy as np

from fmcw.errors import ParameterError

__all__ = ["BACKENDS", "TEMPORAL_BACKENDS", "DEFAULT_VARIANTS", "RollingWindow", "backends_for", "build_backend",
           "build_variant", "build_variants", "compare_backends", "choose_backend", "time_calls"]

BACKENDS = ("eager", "torchscript", "int8", "lowrank", "onnx")

#: The backends of a temporal model: its rolling window in fp32, or with int8 linear layers (traced, frozen).
TEMPORAL_BACKENDS = ("eager", "int8")

#: The torch variants (:func:`build_variant`) that the backends are.
_BACKEND_VARIANT = {"torchscript": "torchscript", "int8": "int8_torchscript", "lowrank": "lowrank64_int8_torchscript"}

DEFAULT_VARIANTS = ("eager", "torchscript", "compile", "int8", "int8_torchscript", "fused_int8_torchscript",
                    "lowrank128_int8_torchscript", "lowrank64_int8_torchscript", "lowrank64_conv16_int8_torchscript")

#: ``lowrank<D>[_conv<C>]_int8_torchscript``: weight-SVD ranks of the first dense layer and the last convolutions.
_LOWRANK = re.compile(r"lowrank(?P<dense>\d+)(?:_conv(?P<conv>\d+))?_int8_torchscript")


class _FusedBranches:
    """Build an nn.Module equal to an MmPoseNet in eval mode, with both branches as grouped convolutions."""

    @staticmethod
    def build(net):
        import torch
        from torch import nn

        class Fused(nn.Module):
            def __init__(self):
                super().__init__()
                layers = []
                convs_a = [m for m in net.branch_xy if isinstance(m, nn.Conv2d)]
                convs_b = [m for m in net.branch_xz if isinstance(m, nn.Conv2d)]
                for a, b in zip(convs_a, convs_b):
                    c = nn.Conv2d(2 * a.in_channels, 2 * a.out_channels, a.kernel_size, padding=a.padding, groups=2)
                    with torch.no_grad():
                        c.weight.copy_(torch.cat([a.weight, b.weight]))
                        c.bias.copy_(torch.cat([a.bias, b.bias]))
                    layers += [c, nn.ReLU()]  # dropout is the identity in eval mode
                self.conv = nn.Sequential(*layers)
                self.head = copy.deepcopy(net.head)
                self.register_buffer("mean", net.target_mean.clone())
                self.register_buffer("scale", net.target_scale.clone())

            def forward(self, x):
                x = x.flatten(1, 2).contiguous(memory_format=torch.channels_last)
                z = self.head(self.conv(x).contiguous().flatten(1))
                return (z * self.scale + self.mean).reshape(x.shape[0], -1, 3)

        return Fused().eval().to(memory_format=torch.channels_last)


def build_variants(net, example, names, compressed=None):
    """``{name: variant}`` of :func:`build_variant`; a variant that cannot be built here is its exception."""
    out = {}
    for name in names:
        try:
            with warnings.catch_warnings():  # torch.jit and torch.ao announce their deprecation
                warnings.simplefilter("ignore")
                out[name] = build_variant(name, net, example, compressed)
        except Exception as exc:  # noqa: BLE001 - a variant that cannot be built is reported, not fatal
            out[name] = exc
    return out


def build_variant(name, net, example, compressed=None):
    """The variant ``name`` (see the module docstring) of ``net`` (an eval-mode MmPoseNet).

    Traced on ``example`` (a ``(1, 2, 3, N, N)`` input) where it is traced; the
    backends of :func:`build_backend` are some of these variants.
    """
    import torch
    from torch.ao.quantization import quantize_dynamic

    def int8(module):
        return quantize_dynamic(module, {torch.nn.Linear}, dtype=torch.qint8)

    def frozen(module):
        with torch.no_grad():
            return torch.jit.freeze(torch.jit.trace(module, example).eval())

    if name == "eager":
        return net
    if name == "torchscript":
        return torch.jit.optimize_for_inference(frozen(net))
    if name == "compile":
        fn = torch.compile(net, dynamic=False)
        fn(example)  # compile now, so that errors surface here
        return fn
    if name == "int8":
        return int8(net)
    if name == "int8_torchscript":
        return frozen(int8(net))
    if name.startswith("compressed"):
        if compressed is None:
            raise ValueError(f"variant {name!r} needs --compressed MODEL.pt (a compressed network)")
        if name == "compressed":
            return compressed
        if name == "compressed_int8_torchscript":
            return frozen(int8(compressed))
    if name == "fused_int8_torchscript":
        return frozen(int8(_FusedBranches.build(net)))
    m = _LOWRANK.fullmatch(name)
    if m:
        from pose.compress import compress_mmpose

        conv = int(m.group("conv") or 0)
        small = compress_mmpose(net, dense_rank=int(m.group("dense")), conv_ranks=(0, 0, conv) if conv else ())
        return frozen(int8(small))
    raise ValueError(f"unknown variant {name!r}")


def _is_compressed(net) -> bool:
    cfg = getattr(net, "config", None)
    return bool(getattr(cfg, "dense_rank", 0) or any(getattr(cfg, "conv_ranks", ()) or ()))


def _is_temporal(net) -> bool:
    """Whether ``net`` reads causal windows (the temporal model, a multi-frame point-set model): a rolling window."""
    return bool(getattr(net, "reads_windows", False))


def backends_for(net) -> tuple:
    """The backend names that can run ``net``: :data:`TEMPORAL_BACKENDS` for a temporal model, else :data:`BACKENDS`."""
    return TEMPORAL_BACKENDS if _is_temporal(net) else BACKENDS


class RollingWindow:
    """A temporal model as a live backend: a stream of frames in, the newest frame's skeleton out.

    ``f(x)`` adds the ``n`` frames of ``x`` (float32 ``(n, *input_shape)``,
    oldest first) to the window one by one and returns each one's skeleton,
    float32 ``(n, 25, 3)``. As in training, a run of frames starts afresh
    (the window refilled with its first frame) at :meth:`reset`, or when
    :meth:`observe_time` sees a time step that is not positive or longer than
    :data:`pose.data.windows.GAP_FACTOR` frame periods.

    Parameters
    ----------
    net : pose.model.TemporalNet
    optimise : bool
        int8 linear layers, traced and frozen (the ``int8`` backend).
    period_s : float, optional
        The frame period; default: the median of the last time steps seen.

    Examples
    --------
    >>> from pose.model import TemporalConfig, TemporalNet
    >>> net = TemporalNet(TemporalConfig(window=3, conv_channels=(4,), frame_features=8, temporal_hidden=8,
    ...                                  hidden=(8,)))
    >>> f = RollingWindow(net)
    >>> f(np.zeros((2, 2, 3, 16, 16), np.float32)).shape
    (2, 25, 3)
    >>> [f.observe_time(t) for t in (0.0, 0.05, 0.10, 0.30)]  # a gap of 4 periods starts a new run
    [True, False, False, True]
    """

    _STEPS_KEPT = 32

    def __init__(self, net, *, optimise: bool = False, period_s: float | None = None, device: str = "cpu"):
        from pose.model import TemporalPredictor

        if period_s is not None and not float(period_s) > 0:
            raise ParameterError(f"period_s = {period_s!r} is outside the allowed range (0, inf)")
        self.predictor = TemporalPredictor(net, optimise=optimise, device=device)
        self.period_s = None if period_s is None else float(period_s)
        self._last_t = None
        self._steps = []
        self.runs = 0

    @property
    def window(self) -> int:
        return self.predictor.window

    def reset(self) -> None:
        """The next frame starts a new run."""
        self.predictor.reset()
        self._last_t = None

    def observe_time(self, timestamp_s: float) -> bool:
        """Note the timestamp of the frame about to be added; True when it starts a new run (the window reset)."""
        from pose.data.windows import GAP_FACTOR

        t = float(timestamp_s)
        last, self._last_t = self._last_t, t
        if last is None:
            self.predictor.reset()
            self.runs += 1
            return True
        step = t - last
        if step > 0:
            self._steps = (self._steps + [step])[-self._STEPS_KEPT:]
        period = self.period_s
        if period is None and self._steps:
            period = float(np.median(self._steps))
        if step <= 0 or (period is not None and step > GAP_FACTOR * period):
            self.predictor.reset()
            self.runs += 1
            return True
        return False

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, np.float32)
        return np.stack([self.predictor.step(frame) for frame in x]).astype(np.float32, copy=False)


def build_backend(name: str, net, input_shape, *, threads: int = 1, device: str = "cpu"):
    """A callable ``f(x) -> joints``: float32 ``(n, *input_shape)`` numpy in, float32 ``(n, 25, 3)`` out.

    For a temporal model, a :class:`RollingWindow` (a stream: each call moves the window on).
    ``device`` other than ``"cpu"`` (a GPU, :func:`pose.device.resolve_device`) runs the network
    there; only the ``eager`` backend can (the others are CPU builds).

    Raises
    ------
    ParameterError
        Unknown ``name``, or one that cannot run this kind of model, or on this device.
    ImportError, RuntimeError
        The backend cannot be built here (e.g. onnxruntime missing).
    """
    import torch

    if name not in BACKENDS:
        raise ParameterError(f"backend = {name!r} is not one of {BACKENDS}")
    if device != "cpu" and name != "eager":
        raise ParameterError(f"backend = {name!r} runs on the CPU; on {device!r} only the eager backend runs")
    if _is_temporal(net):
        if name not in TEMPORAL_BACKENDS:
            raise ParameterError(f"backend = {name!r} cannot run a temporal model; its backends are "
                                 f"{TEMPORAL_BACKENDS}")
        return RollingWindow(net.eval(), optimise=name == "int8", device=device)
    net = net.eval()
    if device != "cpu":
        return _device_backend(net.to(device), device)
    example = torch.zeros((1, *input_shape), dtype=torch.float32)
    if name == "onnx":
        return _onnx_backend(net, example, threads)
    if name == "eager":
        module = net
    elif name == "lowrank" and _is_compressed(net):
        module = build_variant("int8_torchscript", net, example)
    else:
        with warnings.catch_warnings():  # torch.jit and torch.ao announce their deprecation
            warnings.simplefilter("ignore")
            module = build_variant(_BACKEND_VARIANT[name], net, example)

    def run(x):
        with torch.inference_mode():
            return module(torch.from_numpy(np.ascontiguousarray(x, np.float32))).numpy()

    return run


def _device_backend(net, device):
    """``f(x)`` running ``net`` on ``device``: numpy in, numpy out (the copies both ways are part of the call)."""
    import torch

    def run(x):
        with torch.inference_mode():
            x = torch.from_numpy(np.ascontiguousarray(x, np.float32)).to(device)
            return net(x).cpu().numpy()

    return run


def _onnx_backend(net, example, threads):
    import onnxruntime as ort
    import torch

    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(net, (example,), buf, dynamo=False, input_names=["x"], output_names=["joints"],
                          dynamic_axes={"x": {0: "n"}, "joints": {0: "n"}})
    so = ort.SessionOptions()
    so.intra_op_num_threads = int(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    session = ort.InferenceSession(buf.getvalue(), so, providers=["CPUExecutionProvider"])

    def run(x):
        return session.run(None, {"x": np.ascontiguousarray(x, np.float32)})[0]

    return run


def time_calls(fn, x, warmup: int, repeat: int) -> np.ndarray:
    """Seconds of each of ``repeat`` calls ``fn(x)``, after ``warmup`` untimed ones (the one timing loop of the
    inference benchmarks: ``fmcw bench pose``, ``fmcw bench e2e``, :func:`compare_backends`)."""
    for _ in range(int(warmup)):
        fn(x)
    ts = np.empty(int(repeat))
    for i in range(int(repeat)):
        t0 = time.perf_counter()
        fn(x)
        ts[i] = time.perf_counter() - t0
    return ts


def compare_backends(net, inputs, names=None, *, warmup: int = 5, repeat: int = 50, threads: int = 1) -> dict:
    """Time each backend at batch 1 and measure its difference from eager on ``inputs``.

    ``names`` default: :func:`backends_for` ``net``. For a temporal model the
    inputs are a stream of consecutive frames, and the time is per new frame.

    Returns
    -------
    dict
        ``{name: {"median_ms", "p99_ms", "mean_abs_diff_cm", "max_abs_diff_cm", "error"}}``;
        a backend that cannot be built (or cannot run this kind of model) has only ``error``.
    """
    import torch

    x = np.ascontiguousarray(inputs, np.float32)
    if x.ndim < 2 or x.shape[0] < 1:
        raise ParameterError(f"inputs have shape {x.shape}; expected (n >= 1, *input_shape)")
    old = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        ref = build_backend("eager", net, x.shape[1:])(x)
        out = {}
        for name in backends_for(net) if names is None else names:
            try:
                fn = build_backend(name, net, x.shape[1:], threads=threads)
                pred = fn(x)
            except (ImportError, RuntimeError, ValueError, TypeError, AttributeError) as exc:
                out[name] = {"error": f"{type(exc).__name__}: {str(exc)[:200]}"}
                continue
            ts = time_calls(fn, x[:1], warmup, repeat) * 1e3
            if isinstance(fn, RollingWindow):
                fn.reset()
            d = np.abs(pred - ref) * 100.0
            out[name] = {"median_ms": float(np.median(ts)), "p99_ms": float(np.percentile(ts, 99)),
                         "mean_abs_diff_cm": float(d.mean()), "max_abs_diff_cm": float(d.max()), "error": None,
                         "fn": fn}
        return out
    finally:
        torch.set_num_threads(old)


def choose_backend(table: dict, tolerance_cm: float = 0.1) -> str:
    """The fastest (median batch-1 time) backend of a :func:`compare_backends` table within ``tolerance_cm``."""
    ok = [(v["median_ms"], k) for k, v in table.items()
          if not v.get("error") and v["mean_abs_diff_cm"] <= float(tolerance_cm)]
    if not ok:
        return "eager"
    return min(ok)[1]
