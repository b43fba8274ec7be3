"""The pose network through several inference backends, and the choice of one.

Backends (all at batch 1 on one thread in the live loop):

``eager``
    the torch module under ``torch.inference_mode`` (the fp32 reference);
``torchscript``
    traced, frozen and ``optimize_for_inference``;
``int8``
    dynamic int8 linear layers, traced and frozen (:mod:`bench.pose`'s ``int8_torchscript``);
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

import io
import time
import warnings

import numpy as np

from fmcw.errors import ParameterError

__all__ = ["BACKENDS", "TEMPORAL_BACKENDS", "RollingWindow", "backends_for", "build_backend", "compare_backends",
           "choose_backend", "backend_from_bench"]

BACKENDS = ("eager", "torchscript", "int8", "lowrank", "onnx")

#: The backends of a temporal model: its rolling window in fp32, or with int8 linear layers (traced, frozen).
TEMPORAL_BACKENDS = ("eager", "int8")

#: The torch variants of bench.pose that the backends are.
_BENCH_VARIANT = {"torchscript": "torchscript", "int8": "int8_torchscript", "lowrank": "lowrank64_int8_torchscript"}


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

    def __init__(self, net, *, optimise: bool = False, period_s: float | None = None):
        from pose.model import TemporalPredictor

        if period_s is not None and not float(period_s) > 0:
            raise ParameterError(f"period_s = {period_s!r} is outside the allowed range (0, inf)")
        self.predictor = TemporalPredictor(net, optimise=optimise)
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


def build_backend(name: str, net, input_shape, *, threads: int = 1):
    """A callable ``f(x) -> joints``: float32 ``(n, *input_shape)`` numpy in, float32 ``(n, 25, 3)`` out.

    For a temporal model, a :class:`RollingWindow` (a stream: each call moves the window on).

    Raises
    ------
    ParameterError
        Unknown ``name``, or one that cannot run this kind of model.
    ImportError, RuntimeError
        The backend cannot be built here (e.g. onnxruntime missing).
    """
    import torch

    if name not in BACKENDS:
        raise ParameterError(f"backend = {name!r} is not one of {BACKENDS}")
    if _is_temporal(net):
        if name not in TEMPORAL_BACKENDS:
            raise ParameterError(f"backend = {name!r} cannot run a temporal model; its backends are "
                                 f"{TEMPORAL_BACKENDS}")
        return RollingWindow(net.eval(), optimise=name == "int8")
    net = net.eval()
    example = torch.zeros((1, *input_shape), dtype=torch.float32)
    if name == "onnx":
        return _onnx_backend(net, example, threads)
    if name == "eager":
        module = net
    elif name == "lowrank" and _is_compressed(net):
        from bench.pose import build_variant

        module = build_variant("int8_torchscript", net, example)
    else:
        from bench.pose import build_variant

        with warnings.catch_warnings():  # torch.jit and torch.ao announce their deprecation
            warnings.simplefilter("ignore")
            module = build_variant(_BENCH_VARIANT[name], net, example)

    def run(x):
        with torch.inference_mode():
            return module(torch.from_numpy(np.ascontiguousarray(x, np.float32))).numpy()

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


def _time(fn, x1, warmup, repeat):
    for _ in range(warmup):
        fn(x1)
    ts = np.empty(repeat)
    for i in range(repeat):
        t0 = time.perf_counter()
        fn(x1)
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
            ts = _time(fn, x[:1], warmup, repeat) * 1e3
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


def backend_from_bench(path) -> str:
    """The ``backend`` that ``fmcw bench e2e --json`` chose (its output file)."""
    import json

    try:
        with open(path) as f:
            name = json.load(f).get("backend")
    except (OSError, ValueError, AttributeError) as exc:
        raise ParameterError(f"--backend-from {path}: not a `fmcw bench e2e --json` result ({exc})") from exc
    if name not in BACKENDS:
        raise ParameterError(f"--backend-from {path}: backend {name!r} is not one of {BACKENDS}")
    return name
