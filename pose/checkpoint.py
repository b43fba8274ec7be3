"""Model files: a trained network with everything needed to use it.

A checkpoint is a ``torch.save`` of plain data only (dicts, lists, strings,
numbers, tensors), so it loads with ``torch.load(weights_only=True)``:

``format``, ``version``
    ``"fmcw-pose-checkpoint"``, 1.
``model``
    ``{"kind": "mmpose" | "mars" | "mean" | "temporal" | "points", "config": {...}}``.
``state_dict``
    the network's tensors (the target affine map included).
``encoder``
    the fitted encoder (:meth:`ImageEncoder.to_dict` / :meth:`MarsEncoder.to_dict` / :meth:`PointEncoder.to_dict`).
``mean_pose_m``
    ``(25, 3)`` float32: the training set's mean skeleton (the baseline).
``history``, ``info``
    loss history per epoch and how the model was trained; ``info["provenance"]``
    is the pose summary of the training clouds (:func:`fmcw.provenance.pose_summary`
    fields: peak grouping, clutter removal, mounting(s), power field, with the
    dataset's name and the clouds' own records), which ``fmcw pose predict``
    compares with its input's.

:func:`load_checkpoint` treats the file as untrusted: after a safe
``torch.load``, the stored network config is validated (positive sizes,
dropouts in [0, 1), conv channels present, 25 joints) and its parameter count
computed from the config (:func:`parameter_count`) and checked against
``max_model_parameters`` (:mod:`fmcw.limits`) *before* the network is built;
the encoder description is validated likewise (its bounds complete and
finite). Anything else is refused with :class:`CheckpointError` naming the
file (the ``fmcw`` command exits with status 2).
"""

from __future__ import annotations

import math
import os
import pickle
import re
import warnings
import zipfile
from dataclasses import dataclass, field, fields

import numpy as np
import torch

from fmcw.errors import FmcwError
from fmcw.limits import check_limit
from fmcw.untrusted import open_untrusted

from .data.dataset import PoseDataset
from .encode import ORDERS, THIRD_CHANNELS, encoder_from_dict
from .errors import CheckpointError, PoseError
from .model import MODELS, TEMPORAL_KINDS, build_model, config_dict, model_kind
from .skeleton import N_JOINTS

__all__ = ["FORMAT", "VERSION", "PoseModel", "save_checkpoint", "load_checkpoint", "validate_model_config",
           "parameter_count", "validate_encoder_dict"]

FORMAT = "fmcw-pose-checkpoint"
VERSION = 1


@dataclass
class PoseModel:
    """A network with its encoder and the training mean pose.

    Parameters
    ----------
    net : torch.nn.Module
        One of :data:`pose.model.MODELS`.
    encoder : ImageEncoder or MarsEncoder or None
        Fitted encoder matching ``net`` (None for the mean-pose model).
    mean_pose_m : numpy.ndarray
        float32 ``(25, 3)``, the training mean skeleton.
    history : dict
        ``{"train_loss": [...], "val_loss": [...], ...}`` per epoch.
    info : dict
        JSON-ready facts about training (data, seed, epochs, best epoch).
    """

    net: torch.nn.Module
    encoder: object
    mean_pose_m: np.ndarray
    history: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    @property
    def kind(self) -> str:
        return model_kind(self.net)

    def check_radars(self, two_radar: bool) -> None:
        """Refuse input from a single radar for a model trained on two (and the reverse)."""
        trained = self.info.get("two_radar")
        if self.encoder is None or trained is None or bool(trained) == bool(two_radar):
            return
        if trained:
            raise PoseError("this model was trained on two radars (R-1 azimuth, R-2 elevation) but the input has "
                            "one cloud per frame; give the R-2 cloud too (r2_* arrays in the NPZ)")
        raise PoseError("this model was trained on a single 3-D radar but the input has two clouds per frame")

    @property
    def reads_windows(self) -> bool:
        """Whether the network reads causal windows of frames (the temporal model, a multi-frame point-set model)."""
        return bool(getattr(self.net, "reads_windows", False))

    @property
    def window(self) -> int:
        """Frames a prediction reads: the temporal model's window, else 1."""
        return int(getattr(self.net, "window", 1))

    def windows_for(self, dataset: PoseDataset):
        """Causal windows of ``dataset`` for a temporal model (:func:`pose.data.windows.window_indices`), else None."""
        if not self.reads_windows:
            return None
        from .data.windows import window_indices

        return window_indices(dataset, self.window)

    def encode(self, dataset: PoseDataset) -> np.ndarray:
        """Network input for every frame of ``dataset``."""
        if self.encoder is None:
            return np.zeros((len(dataset), 1), np.float32)
        self.check_radars(dataset.two_radar)
        return self.encoder.encode(dataset)

    @property
    def device(self) -> torch.device:
        """Where the network is (:meth:`to` moves it); inputs go there and predictions come back to the CPU."""
        return self.net.target_mean.device

    def to(self, device) -> "PoseModel":
        """Run the network on ``device`` (``"cpu"``, ``"cuda"``: :func:`pose.device.resolve_device`); returns self."""
        self.net.to(device)
        return self

    @torch.no_grad()
    def predict_inputs(self, inputs: np.ndarray, batch_size: int = 512, windows=None) -> np.ndarray:
        """Joints in metres, float32 ``(n, 25, 3)``, from encoded inputs.

        For a temporal model, ``inputs`` are single frames and ``windows``
        (``(n, window)`` indices into them, :meth:`windows_for`) say which
        frames each prediction reads; without ``windows`` the inputs are
        taken as one unbroken stream in time order.
        """
        self.net.eval()
        out = []
        if not self.reads_windows:
            for s in range(0, inputs.shape[0], batch_size):
                x = torch.from_numpy(np.ascontiguousarray(inputs[s : s + batch_size])).to(self.device)
                out.append(self.net(x).cpu().numpy())
        else:
            from .data.windows import window_indices_from_times

            n = inputs.shape[0]
            if windows is None:
                windows = window_indices_from_times(np.arange(n, dtype=np.float64), self.window)
            if np.shape(windows)[0] != n:
                raise PoseError(f"windows have {np.shape(windows)[0]} rows for {n} inputs (one window per input)")
            return self.predict_windows(inputs, windows, batch_size)
        if not out:
            return np.zeros((0, N_JOINTS, 3), np.float32)
        return np.concatenate(out).astype(np.float32)

    @torch.no_grad()
    def predict_windows(self, inputs: np.ndarray, windows, batch_size: int = 512) -> np.ndarray:
        """Temporal model: joints ``(len(windows), 25, 3)`` of the newest frame of each window.

        ``windows`` is ``(m, window)`` int indices into ``inputs`` (encoded
        single frames), oldest first; each frame's features are computed
        once per batch of windows.
        """
        if not self.reads_windows:
            raise PoseError(f"predict_windows needs a model that reads windows; this is {self.kind!r} of "
                            f"{self.window} frame(s)")
        n = inputs.shape[0]
        w = np.asarray(windows, np.int64)
        if w.ndim != 2 or w.shape[1] != self.window or (w.size and (w.min() < 0 or w.max() >= n)):
            raise PoseError(f"windows have shape {w.shape}; expected (m, {self.window}) indices into the {n} inputs")
        self.net.eval()
        x = torch.from_numpy(np.ascontiguousarray(inputs, dtype=np.float32)).to(self.device)
        out = [self.net.forward_windows(x, torch.from_numpy(w[s : s + batch_size]).to(self.device)).cpu().numpy()
               for s in range(0, w.shape[0], batch_size)]
        if not out:
            return np.zeros((0, N_JOINTS, 3), np.float32)
        return np.concatenate(out).astype(np.float32)

    def predict(self, dataset: PoseDataset, batch_size: int = 512) -> np.ndarray:
        """Joints in metres, float32 ``(n_frames, 25, 3)`` (a temporal model reads each frame's causal window)."""
        return self.predict_inputs(self.encode(dataset), batch_size, self.windows_for(dataset))

    def baseline(self, n_frames: int) -> np.ndarray:
        """The mean-pose baseline's prediction for ``n_frames`` frames."""
        return np.broadcast_to(self.mean_pose_m, (n_frames, N_JOINTS, 3)).astype(np.float32)


def _plain(obj):
    """Convert numpy scalars/arrays and tuples to types weights_only accepts."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(obj))
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, torch.Tensor):
        return obj
    # exact builtin types: subclasses (e.g. torch.__version__) would be refused by weights_only
    for t in (bool, int, float, str):
        if isinstance(obj, t):
            return t(obj)
    raise CheckpointError(f"cannot store {type(obj).__name__} in a checkpoint")


def save_checkpoint(path, model: PoseModel) -> None:
    """Write ``model`` to ``path`` (see the module docstring for the layout)."""
    payload = {
        "format": FORMAT,
        "version": VERSION,
        "model": {"kind": model.kind, "config": config_dict(model.net)},
        "state_dict": {k: v.detach().cpu().clone() for k, v in model.net.state_dict().items()},
        "encoder": None if model.encoder is None else model.encoder.to_dict(),
        "mean_pose_m": torch.as_tensor(np.asarray(model.mean_pose_m, np.float32)),
        "history": _plain(model.history),
        "info": _plain(model.info),
    }
    from fmcw.atomicio import atomic_path

    with atomic_path(path, what="checkpoint") as tmp:
        torch.save(payload, tmp)


def _untensor(obj):
    if isinstance(obj, dict):
        return {k: _untensor(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_untensor(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return obj.numpy()
    return obj


# ------------------------------------------------------------------ validation of untrusted checkpoints

#: Largest side of an image/grid and largest layer width a checkpoint may declare (before the parameter count).
_MAX_WIDTH = 1 << 20


def _int_field(name, v, low=1, high=_MAX_WIDTH):
    if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
        raise CheckpointError(f"model config {name} = {v!r:.60} must be an integer in [{low}, {high}]")
    return v


def _int_list(name, v, *, allow_empty=False, low=1):
    if not isinstance(v, (list, tuple)) or (not v and not allow_empty) or len(v) > 64:
        raise CheckpointError(f"model config {name} = {v!r:.80} must be a list of 1 to 64 integers")
    return tuple(_int_field(f"{name}[{i}]", x, low) for i, x in enumerate(v))


def _fraction(name, v, *, closed=False):
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    if not ok or not (0.0 <= v <= 1.0 if closed else 0.0 <= v < 1.0):
        raise CheckpointError(f"model config {name} = {v!r:.60} must be a finite number in "
                              f"[0, 1{']' if closed else ')'}")
    return float(v)


def validate_model_config(kind, config) -> dict:
    """Check a stored network config (plain data) field by field; the config with tuples, or CheckpointError."""
    if not isinstance(kind, str) or kind not in MODELS:
        raise CheckpointError(f"model kind {kind!r:.60} is unknown; known: {sorted(MODELS)}")
    if config is None:
        config = {}
    if not isinstance(config, dict):
        raise CheckpointError(f"model config must be a dict, got {type(config).__name__}")
    names = {f.name for f in fields(MODELS[kind][1])}
    unknown = sorted(str(k) for k in set(config) - names)
    if unknown:
        raise CheckpointError(f"model config of {kind!r} has unknown fields {unknown[:8]}")
    c = {f.name: f.default for f in fields(MODELS[kind][1])}
    c.update(config)
    out = dict(c)
    out["n_joints"] = _int_field("n_joints", c["n_joints"], N_JOINTS, N_JOINTS)
    if kind == "mmpose":
        out["image_size"] = _int_field("image_size", c["image_size"], 1, 256)
        out["in_channels"] = _int_field("in_channels", c["in_channels"], 3, 3)
        out["conv_channels"] = _int_list("conv_channels", c["conv_channels"])
        out["hidden"] = _int_list("hidden", c["hidden"])
        out["conv_dropout"] = _fraction("conv_dropout", c["conv_dropout"])
        out["mlp_dropout"] = _fraction("mlp_dropout", c["mlp_dropout"])
        out["conv_ranks"] = _int_list("conv_ranks", c["conv_ranks"], allow_empty=True, low=0)
        out["dense_rank"] = _int_field("dense_rank", c["dense_rank"], 0)
    elif kind == "temporal":
        out["window"] = _int_field("window", c["window"], 1, 256)
        out["image_size"] = _int_field("image_size", c["image_size"], 1, 256)
        out["in_channels"] = _int_field("in_channels", c["in_channels"], 3, 3)
        out["conv_channels"] = _int_list("conv_channels", c["conv_channels"])
        out["pool"] = _int_field("pool", c["pool"], 1, out["image_size"])
        if out["image_size"] % out["pool"]:
            raise CheckpointError(f"model config pool = {out['pool']} does not divide image_size = {out['image_size']}")
        out["frame_features"] = _int_field("frame_features", c["frame_features"])
        out["temporal_hidden"] = _int_field("temporal_hidden", c["temporal_hidden"])
        out["newest_features"] = _int_field("newest_features", c["newest_features"], 0)
        out["conv_ranks"] = _int_list("conv_ranks", c["conv_ranks"], allow_empty=True, low=0)
        out["dense_rank"] = _int_field("dense_rank", c["dense_rank"], 0)
        out["hidden"] = _int_list("hidden", c["hidden"], allow_empty=True)
        out["conv_dropout"] = _fraction("conv_dropout", c["conv_dropout"])
        out["mlp_dropout"] = _fraction("mlp_dropout", c["mlp_dropout"])
        if c["temporal"] not in TEMPORAL_KINDS:
            raise CheckpointError(f"model config temporal = {c['temporal']!r:.40} is unknown; allowed: {TEMPORAL_KINDS}")
    elif kind == "points":
        out["window"] = _int_field("window", c["window"], 1, 256)
        out["max_points"] = _int_field("max_points", c["max_points"], 1, 1024)
        out["in_features"] = _int_field("in_features", c["in_features"], 7, 7)
        out["point_mlp"] = _int_list("point_mlp", c["point_mlp"])
        out["frame_features"] = _int_field("frame_features", c["frame_features"])
        out["temporal_hidden"] = _int_field("temporal_hidden", c["temporal_hidden"])
        out["hidden"] = _int_list("hidden", c["hidden"], allow_empty=True)
        out["mlp_dropout"] = _fraction("mlp_dropout", c["mlp_dropout"])
    elif kind == "mars":
        out["grid"] = _int_field("grid", c["grid"], 1, 64)
        out["in_channels"] = _int_field("in_channels", c["in_channels"], 5, 5)
        out["conv_channels"] = _int_list("conv_channels", c["conv_channels"])
        out["hidden"] = _int_field("hidden", c["hidden"])
        out["conv_dropout"] = _fraction("conv_dropout", c["conv_dropout"])
        out["dropout"] = _fraction("dropout", c["dropout"])
        out["bn_momentum"] = _fraction("bn_momentum", c["bn_momentum"], closed=True)
    return out


def _branch_parameters(config: dict) -> tuple:
    """``(parameters of one mm-Pose branch, its output channels)``, low-rank convolutions counted as built."""
    convs = config["conv_channels"]
    ranks = tuple(config["conv_ranks"]) or (0,) * len(convs)
    total, c_in = 0, config["in_channels"]
    for c, r in zip(convs, ranks):
        total += (9 * c_in * c + c) if not r else (9 * c_in * r + r * c + c)
        c_in = c
    return total, c_in


def _dense_parameters(n_in: int, n_out: int, rank: int = 0) -> int:
    """A dense layer with bias, or its rank-``rank`` factorisation (:func:`pose.model._linear`)."""
    return (n_in * n_out + n_out) if not rank else (n_in * rank + rank * n_out + n_out)


def parameter_count(kind: str, config: dict) -> int:
    """Trainable parameters of the network ``kind`` with ``config`` (validated), counted without building it."""
    nj3 = 3 * int(config["n_joints"])
    if kind == "mean":
        return 0
    if kind == "mmpose":
        branch, c_out = _branch_parameters(config)
        n_in, head = 2 * c_out * config["image_size"] ** 2, 0
        for i, h in enumerate(config["hidden"]):
            head += _dense_parameters(n_in, h, config["dense_rank"] if i == 0 else 0)
            n_in = h
        return 2 * branch + head + _dense_parameters(n_in, nj3)
    if kind == "temporal":
        branch, c_out = _branch_parameters(config)
        d, h, k = config["frame_features"], config["temporal_hidden"], config["newest_features"]
        n_feat = 2 * c_out * (config["image_size"] // config["pool"]) ** 2
        total = 2 * branch + _dense_parameters(n_feat, d, config["dense_rank"]) + 2 * d  # frame layer, batch norm
        if config["temporal"] == "conv":
            total += _dense_parameters(config["window"] * d, h) + 2 * h
        else:
            total += 3 * (d * h + h * h + 2 * h)
        total += _dense_parameters(n_feat, k, config["dense_rank"]) if k else 0
        n_in = h + k
        for width in config["hidden"]:
            total += _dense_parameters(n_in, width)
            n_in = width
        return total + _dense_parameters(n_in, nj3)
    if kind == "points":
        total, c_in = 0, config["in_features"]
        for c in config["point_mlp"]:
            total += _dense_parameters(c_in, c)
            c_in = c
        d, h = config["frame_features"], config["temporal_hidden"]
        total += _dense_parameters(2 * c_in, d) + 2 * d + _dense_parameters(config["window"] * d, h) + 2 * h
        n_in = h
        for width in config["hidden"]:
            total += _dense_parameters(n_in, width)
            n_in = width
        return total + _dense_parameters(n_in, nj3)
    convs, c_in, total = config["conv_channels"], config["in_channels"], 0
    for c in convs:
        total += 9 * c_in * c + c
        c_in = c
    h = config["hidden"]
    return total + 2 * c_in + (c_in * config["grid"] ** 2 * h + h) + 2 * h + (h * nj3 + nj3)


def _bounds_ok(bounds, need, what):
    if not isinstance(bounds, dict) or not bounds:
        raise CheckpointError(f"encoder {what} bounds are missing or empty")
    missing = [k for k in need if k not in bounds]
    if missing:
        raise CheckpointError(f"encoder {what} bounds lack {missing}")
    for k, v in bounds.items():
        ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)
        if not ok or v[0] > v[1]:
            raise CheckpointError(f"encoder {what} bound {str(k)[:40]!r} = {v!r:.60} must be two finite numbers "
                                  "low <= high")


def validate_encoder_dict(d, kind: str, config: dict) -> None:
    """Check a stored encoder description against the network it feeds (raise CheckpointError)."""
    if kind == "mean":
        if d is not None:
            raise CheckpointError("the mean-pose model has no encoder, but one is stored")
        return
    if d is None:  # a bare network (e.g. compressed for benchmarking): nothing to validate
        return
    if not isinstance(d, dict):
        raise CheckpointError(f"encoder must be a dict or None, the checkpoint holds {type(d).__name__}")
    if kind in ("mmpose", "temporal"):
        if d.get("kind") != "mmpose-image":
            raise CheckpointError(f"encoder {d.get('kind')!r:.40} does not feed model {kind!r}")
        if d.get("size") != config["image_size"]:
            raise CheckpointError(f"encoder size {d.get('size')!r:.20} differs from the model's image_size "
                                  f"{config['image_size']}")
        if d.get("order") not in ORDERS or d.get("third", "power") not in THIRD_CHANNELS:
            raise CheckpointError(f"encoder order/third {d.get('order')!r:.20}/{d.get('third')!r:.20} unknown")
        need = ["depth_m", "lateral_m", "elevation_m", "power_xy_db", "power_xz_db"]
        if d.get("third") == "density":
            need += ["density_xy", "density_xz"]
        _bounds_ok(d.get("bounds"), need, "mmpose-image")
    elif kind == "points":
        if d.get("kind") != "point-set":
            raise CheckpointError(f"encoder {d.get('kind')!r:.40} does not feed model 'points'")
        if d.get("max_points") != config["max_points"]:
            raise CheckpointError(f"encoder max_points {d.get('max_points')!r:.20} differs from the model's "
                                  f"{config['max_points']}")
        _bounds_ok(d.get("bounds"), ["x_m", "y_m", "z_m", "velocity_mps", "power_db"], "point-set")
    else:
        if d.get("kind") != "mars-map":
            raise CheckpointError(f"encoder {d.get('kind')!r:.40} does not feed model 'mars'")
        if d.get("grid") != config["grid"]:
            raise CheckpointError(f"encoder grid {d.get('grid')!r:.20} differs from the model's grid {config['grid']}")
        _bounds_ok(d.get("bounds"), ["x_m", "y_m", "z_m", "velocity_mps", "power_db"], "mars-map")


_PICKLED_GLOBAL = re.compile(r"GLOBAL ([A-Za-z_][\w.]{0,80})")


def _file_kind(path) -> str:
    """What the file looks like from its first bytes, for messages."""
    try:
        with open_untrusted(path, what="model file") as f:
            head = f.read(8)
    except (FmcwError, OSError):
        return "a file"
    if head.startswith(b"PK\x03\x04"):
        return "a torch.save zip archive"
    if head[:1] == b"\x80":
        return "a bare Python pickle (an old torch.save format)"
    return "not a torch.save file" if head else "an empty file"


def _unloadable_reason(path, exc) -> str:
    """Why ``torch.load(weights_only=True)`` refused a file, in this toolkit's words.

    Torch's own message advises loading with ``weights_only=False``: that runs
    whatever code the file holds, so it is never repeated. The reason says
    what the file is instead: which pickled objects it holds (by name, never
    run), or that it is damaged.
    """
    kind = _file_kind(path)
    text = str(exc)
    if "Weights only load failed" in text or "WeightsUnpickler" in text:
        names = sorted(set(_PICKLED_GLOBAL.findall(text)))
        what = (f"Python objects ({', '.join(names)[:200]})" if names
                else "pickle instructions other than tensors and plain data")
        return (f"{kind} that holds {what}; a pose checkpoint holds only tensors and plain data, and a file that "
                "holds more is refused for safety, without running it (it may run any code: do not load it elsewhere "
                "either)")
    first = " ".join(text.split())
    if "weights_only" in first:  # any other torch message that gives the same advice
        first = ""
    return f"{kind}, damaged or of another program ({type(exc).__name__}{': ' + first[:200] if first else ''})"


def load_checkpoint(path) -> PoseModel:
    """Read a checkpoint safely (``weights_only=True``); raise :class:`CheckpointError` if it is not one.

    Nothing of the size a file declares is built before it is validated:
    see the module docstring.
    """
    p = os.fspath(path)
    if not os.path.exists(p):
        raise CheckpointError(f"{p}: no such model file")
    try:
        handle = open_untrusted(p, what="model file")
    except FmcwError as exc:
        raise CheckpointError(str(exc)) from None
    try:
        with handle, warnings.catch_warnings():  # torch warns about odd pickle protocols of foreign files
            warnings.simplefilter("ignore", UserWarning)
            payload = torch.load(handle, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, OSError, ValueError, zipfile.BadZipFile,
            AttributeError, ImportError, TypeError, KeyError, IndexError, UnicodeDecodeError,
            NotImplementedError, OverflowError, MemoryError) as exc:
        raise CheckpointError(f"{p}: not a loadable pose checkpoint: {_unloadable_reason(p, exc)}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{p}: not a pose checkpoint of this toolkit (no format = {FORMAT!r})")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"{p}: checkpoint version {payload.get('version')!r:.40}, this toolkit reads {VERSION}")
    missing = [k for k in ("model", "state_dict", "encoder", "mean_pose_m") if k not in payload]
    if missing:
        raise CheckpointError(f"{p}: checkpoint lacks {missing}")
    try:
        spec = payload["model"]
        if not isinstance(spec, dict):
            raise CheckpointError(f"model must be a dict, got {type(spec).__name__}")
        kind = spec.get("kind")
        config = validate_model_config(kind, spec.get("config"))
        check_limit("max_model_parameters", parameter_count(kind, config), what=f"{p}: {kind} network config")
        validate_encoder_dict(payload["encoder"], kind, config)
        state = payload["state_dict"]
        if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
            raise CheckpointError("state_dict must map names to tensors")
        mean_pose_t = payload["mean_pose_m"]
        if not isinstance(mean_pose_t, torch.Tensor) or tuple(mean_pose_t.shape) != (N_JOINTS, 3):
            raise CheckpointError(f"mean_pose_m must be a ({N_JOINTS}, 3) tensor")
        stored = {k: (list(v) if isinstance(v, tuple) else v) for k, v in config.items()}
        net = build_model(kind, stored)
        net.load_state_dict(state, strict=True)
        encoder = None if payload["encoder"] is None else encoder_from_dict(payload["encoder"])
        mean_pose = np.asarray(mean_pose_t.detach().to(torch.float32).numpy(), np.float32)
        if not np.all(np.isfinite(mean_pose)):
            raise CheckpointError("mean_pose_m holds non-finite values")
        history = _untensor(payload.get("history", {}))
        info = _untensor(payload.get("info", {}))
        if not isinstance(history, dict) or not isinstance(info, dict):
            raise CheckpointError("history and info must be dicts")
    except CheckpointError as exc:
        raise CheckpointError(f"{p}: {exc}") from None
    except FmcwError:
        raise
    except (KeyError, TypeError, RuntimeError, AttributeError, ValueError, IndexError, OverflowError) as exc:
        raise CheckpointError(f"{p}: inconsistent checkpoint ({type(exc).__name__}: {str(exc)[:300]})") from exc
    if encoder is not None and getattr(net, "input_kind", None) != encoder.kind:
        raise CheckpointError(f"{p}: encoder {encoder.kind!r} does not feed model {kind!r}")
    net.eval()
    return PoseModel(net, encoder, mean_pose, history, info)
