"""Low-rank compression of a trained mm-Pose (or temporal) network, for faster batch-1 inference on a CPU.

The paper's network spends its batch-1 time in two places on a CPU: the
first dense layer (32768 x 512 weights, 64 MiB in float32, larger than the
caches) and the two 64-channel 3x3 convolutions (most of the 24 MFLOP).
:func:`compress_mmpose` replaces chosen layers by rank-r factorisations:

- a dense layer ``y = W x + b`` by two linear layers ``y = B (A x) + b``
  (``A``: r x n_in, no bias; ``B``: n_out x r);
- a 3x3 convolution by a 3x3 convolution to r channels followed by a 1x1
  convolution back to the output channels (the same factorisation applied
  to the weight reshaped to ``c_out x (9 c_in)``).

The factors come either from the weight alone (truncated SVD: the best
rank-r weight in Frobenius norm), or, given calibration inputs, from the
layer's responses to them: with ``C = E[(W x)(W x)^T]`` over the inputs and
``U_r`` its top-r eigenvectors, ``B = U_r`` and ``A = U_r^T W`` minimise the
mean squared output error ``E |W x - B A x|^2`` (the response-based
decomposition of Zhang et al., "Accelerating very deep convolutional
networks", 2015). Layers are compressed in forward order, each calibrated
on the responses of the already compressed layers before it.

The temporal model (:class:`pose.model.TemporalNet`) runs the same two
branches on every frame, then pools them into its frame layer (8192 x 256
at the defaults): its convolutions and that frame layer (and the
newest-frame path, which reads the same pooled features) are compressed the
same way, and its temporal layer and head are kept.

The result is a plain :class:`pose.model.MmPoseNet` (or ``TemporalNet``) whose config records
the ranks (``conv_ranks``, ``dense_rank``), so it saves and loads like any
checkpoint. It is an approximation of the trained network: measure its
accuracy (``fmcw pose evaluate``) before using it.

:func:`compress_checkpoint` is the whole workflow of ``fmcw pose compress``:
calibration frames evenly spaced over the training set, the compressed
network, the RMS change of its output on them, optional fine-tuning, and the
checkpoint written with what was done in its ``info["compressed"]``.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from .errors import ParameterError
from .model import MmPoseNet, TemporalNet

__all__ = ["factorise", "compress_mmpose", "compress_checkpoint"]


def factorise(weight: torch.Tensor, rank: int, responses: torch.Tensor | None = None):
    """Rank-``rank`` factors ``(a, b)`` of a ``(n_out, n_in)`` weight, ``b @ a ≈ weight``.

    Parameters
    ----------
    weight : torch.Tensor
        ``(n_out, n_in)``.
    rank : int
        1 <= rank <= min(n_out, n_in).
    responses : torch.Tensor, optional
        ``(n_samples, n_out)`` values of ``weight @ x`` (no bias) over
        calibration inputs ``x``; the factors then minimise the mean squared
        error of those responses instead of the weight's.

    Returns
    -------
    a : torch.Tensor ``(rank, n_in)``
    b : torch.Tensor ``(n_out, rank)``
    """
    w = weight.detach().to(torch.float64)
    n_out, n_in = w.shape
    if not 1 <= int(rank) <= min(n_out, n_in):
        raise ParameterError(f"rank {rank} is outside the allowed range [1, {min(n_out, n_in)}]")
    r = int(rank)
    if responses is None:
        u, s, vh = torch.linalg.svd(w, full_matrices=False)
        return vh[:r].to(weight.dtype), (u[:, :r] * s[:r]).to(weight.dtype)
    y = responses.detach().to(torch.float64).reshape(-1, n_out)
    if y.shape[0] < 1:
        raise ParameterError("factorise: no calibration responses")
    cov = y.T @ y / y.shape[0]
    _, vecs = torch.linalg.eigh(cov)          # ascending eigenvalues
    u = vecs[:, -r:].flip(1)                  # top r, strongest first
    return (u.T @ w).to(weight.dtype), u.to(weight.dtype)


def _conv_responses(conv: nn.Conv2d, x: torch.Tensor) -> torch.Tensor:
    """``(n_pixels, c_out)`` responses of a convolution without its bias."""
    y = nn.functional.conv2d(x, conv.weight, None, conv.stride, conv.padding)
    return y.permute(0, 2, 3, 1).reshape(-1, y.shape[1])


def _factorised_conv(conv: nn.Conv2d, rank: int, x: torch.Tensor | None) -> nn.Sequential:
    c_out, c_in, kh, kw = conv.weight.shape
    a, b = factorise(conv.weight.reshape(c_out, -1), rank, None if x is None else _conv_responses(conv, x))
    first = nn.Conv2d(c_in, rank, (kh, kw), padding=conv.padding, bias=False)
    second = nn.Conv2d(rank, c_out, 1)
    with torch.no_grad():
        first.weight.copy_(a.reshape(rank, c_in, kh, kw))
        second.weight.copy_(b.reshape(c_out, rank, 1, 1))
        second.bias.copy_(conv.bias)
    return nn.Sequential(first, second)


def _factorised_linear(lin: nn.Linear, rank: int, x: torch.Tensor | None) -> nn.Sequential:
    a, b = factorise(lin.weight, rank, None if x is None else x @ lin.weight.T)
    first = nn.Linear(lin.in_features, rank, bias=False)
    second = nn.Linear(rank, lin.out_features)
    with torch.no_grad():
        first.weight.copy_(a)
        second.weight.copy_(b)
        second.bias.copy_(lin.bias)
    return nn.Sequential(first, second)


def _dense_input(net, feats):
    """The first dense layer's input from the two branches' outputs (the temporal model pools them first)."""
    if isinstance(net, TemporalNet):
        feats = [net.pool(f) for f in feats]
    return torch.cat([f.flatten(1) for f in feats], dim=1)


def _first_dense(net) -> list:
    """``(container, index)`` of each dense layer that reads the branch features: mm-Pose's first head
    layer; the temporal model's frame layer, and its newest-frame path when it has one."""
    if not isinstance(net, TemporalNet):
        return [(net.head, 0)]
    return [(net.frame, 0)] + ([(net.newest, 0)] if net.newest is not None else [])


def compress_mmpose(net, *, conv_ranks=(), dense_rank: int = 0, inputs: torch.Tensor | None = None):
    """A copy of a trained full-rank mm-Pose (or temporal) network with low-rank layers.

    Parameters
    ----------
    net : MmPoseNet or TemporalNet
        Trained, all layers full rank. For a temporal model the mm-Pose
        branches it runs on every frame, its frame layer and its newest-frame
        path (the dense layers that read the branches) are compressed; the
        temporal layer and the head are kept.
    conv_ranks : sequence of int
        Per convolution of each branch, 0 (keep) or a rank; empty keeps all.
    dense_rank : int
        0 (keep) or the rank of the first dense layer.
    inputs : torch.Tensor, optional
        Encoded calibration frames ``(B, 2, 3, N, N)`` (training data, not
        the test set; single frames for a temporal model too); without them
        the factors are truncated SVDs of the weights.
    """
    if not isinstance(net, (MmPoseNet, TemporalNet)):
        raise ParameterError(f"compress_mmpose needs an MmPoseNet or a TemporalNet, got {type(net).__name__}")
    cfg = net.config
    if any(cfg.conv_ranks) or cfg.dense_rank:
        raise ParameterError("this network is already compressed; compress the full-rank network")
    fields = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    fields.update(conv_ranks=tuple(int(r) for r in conv_ranks), dense_rank=int(dense_rank))
    new_cfg = type(cfg)(**fields)  # checks the ranks
    ranks = new_cfg.conv_ranks or (0,) * len(cfg.conv_channels)
    if inputs is not None:
        inputs = torch.as_tensor(inputs, dtype=torch.float32)
        if inputs.ndim != 5 or inputs.shape[1:] != (2, cfg.in_channels, cfg.image_size, cfg.image_size):
            raise ParameterError(f"calibration inputs have shape {tuple(inputs.shape)}, expected "
                                 f"(B, 2, {cfg.in_channels}, {cfg.image_size}, {cfg.image_size})")
    src = copy.deepcopy(net).eval()
    out = copy.deepcopy(src)  # every layer not compressed is kept as trained
    out.config = new_cfg
    with torch.no_grad():
        feats = []
        for b, (s_br, o_br) in enumerate(((src.branch_xy, out.branch_xy), (src.branch_xz, out.branch_xz))):
            h = None if inputs is None else inputs[:, b]
            conv_i = 0
            for i, s_layer in enumerate(s_br):
                if isinstance(s_layer, nn.Conv2d):
                    r = int(ranks[conv_i])
                    if r:
                        o_br[i] = _factorised_conv(s_layer, r, h)
                    conv_i += 1
                if h is not None:
                    h = o_br[i](h)  # calibrate later layers on the compressed ones' output
            feats.append(h)
        if new_cfg.dense_rank:
            head_in = None if inputs is None else _dense_input(out, feats)
            for (container, i), (s_container, _) in zip(_first_dense(out), _first_dense(src)):
                container[i] = _factorised_linear(s_container[i], new_cfg.dense_rank, head_in)
    check = type(net)(new_cfg)  # the compressed network is what its config builds: it saves and loads
    check.load_state_dict(out.state_dict())
    return out.eval()


def compress_checkpoint(model, train, val=None, *, output, source=None, conv_ranks=(), dense_rank: int = 64,
                        calibration_frames: int = 1024, epochs: int = 0, lr: float = 1e-4, seed: int = 0,
                        threads: int = 1, log=None, progress: bool = False) -> dict:
    """Compress a trained mm-Pose model, calibrated on training frames, optionally fine-tune, and save it.

    Parameters
    ----------
    model : PoseModel
        A trained full-rank mm-Pose model (:func:`pose.checkpoint.load_checkpoint`).
    train, val : PoseDataset
        Training frames (the calibration frames and the fine-tuning data) and
        validation frames for the fine-tuning's early stopping (None: none).
    output : path-like
        Checkpoint to write (:func:`pose.checkpoint.save_checkpoint`).
    source : str, optional
        Where ``model`` came from, for messages and ``info["compressed"]["from"]``.
    conv_ranks, dense_rank
        As :func:`compress_mmpose`.
    calibration_frames : int
        At most this many training frames, evenly spaced, whose layer
        responses set the factors (>= 1).
    epochs, lr : int, float
        Fine-tuning epochs after compression (0: none) and Adam learning rate.
    seed, threads : int
        Fine-tuning seed; torch threads while compressing and fine-tuning.
    log : callable, optional
        ``log(line)`` for the fine-tuning's per-epoch lines.
    progress : bool
        The fine-tuning's progress bar.

    Returns
    -------
    dict
        ``output``, ``parameters`` and ``parameters_compressed``, ``conv_ranks``,
        ``dense_rank``, ``calibration_frames`` (used), ``calibration_rms_change_cm``
        (RMS change of the output joints on the calibration frames, cm),
        ``fine_tune_epochs`` and ``best_epoch`` (None without fine-tuning).
    """
    import numpy as np

    from .checkpoint import PoseModel, save_checkpoint
    from .model import count_parameters
    from .train import TrainConfig, train_model

    name = str(source) if source is not None else "the model"
    if not isinstance(model.net, (MmPoseNet, TemporalNet)):
        extra = (f" ({count_parameters(model.net):,} parameters: small already, see `fmcw bench pose`)"
                 if model.kind == "points" else "")
        raise ParameterError(f"{name} is a {model.kind} model{extra}; `pose compress` factorises the mm-Pose "
                             "and temporal networks only")
    if int(calibration_frames) < 1:
        raise ParameterError(f"--calibration-frames = {calibration_frames} must be >= 1")
    if len(train) < 1:
        raise ParameterError(f"{train.name}: no training frames to calibrate on")
    pick = np.unique(np.linspace(0, len(train) - 1, min(int(calibration_frames), len(train))).round().astype(int))
    old_threads = torch.get_num_threads()
    torch.set_num_threads(int(threads))
    try:
        x_cal = torch.from_numpy(model.encode(train.take(pick, name=f"{train.name} [calibration]")))
        small = compress_mmpose(model.net, conv_ranks=tuple(conv_ranks), dense_rank=dense_rank, inputs=x_cal)
        with torch.inference_mode():
            x_out = x_cal
            if isinstance(small, TemporalNet):  # each calibration frame as a run of its own (padded window)
                x_out = x_cal[:, None].expand(-1, small.window, *x_cal.shape[1:])
            rms_cm = float((small(x_out) - model.net(x_out)).pow(2).mean().sqrt() * 100)
    finally:
        torch.set_num_threads(old_threads)
    info = dict(model.info)
    info["compressed"] = {"from": name, "conv_ranks": list(small.config.conv_ranks),
                          "dense_rank": int(small.config.dense_rank), "calibration_frames": int(pick.size),
                          "calibration_rms_change_cm": rms_cm}
    out = PoseModel(small, model.encoder, model.mean_pose_m, model.history, info)
    if epochs > 0:
        cfg = TrainConfig(model=model.kind, epochs=epochs, lr=lr, seed=seed, threads=threads, progress=progress,
                          **({"window": small.window, "temporal": small.config.temporal}
                             if isinstance(small, TemporalNet) else {}))
        out = train_model(train, val, cfg, log=log, init=out)
        out.info["compressed"] = info["compressed"]
    save_checkpoint(output, out)
    return {"output": str(output), "parameters": count_parameters(model.net),
            "parameters_compressed": count_parameters(small), "conv_ranks": list(small.config.conv_ranks),
            "dense_rank": int(small.config.dense_rank), "calibration_frames": int(pick.size),
            "calibration_rms_change_cm": rms_cm, "fine_tune_epochs": out.info["epochs_run"] if epochs > 0 else 0,
            "best_epoch": out.info["best_epoch"] if epochs > 0 else None}
