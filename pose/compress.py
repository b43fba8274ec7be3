"""Low-rank compression of a trained mm-Pose network, for faster batch-1 inference on a CPU.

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

The result is a plain :class:`pose.model.MmPoseNet` whose config records
the ranks (``conv_ranks``, ``dense_rank``), so it saves and loads like any
checkpoint. It is an approximation of the trained network: measure its
accuracy (``fmcw pose evaluate``) before using it.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from .errors import ParameterError
from .model import MmPoseConfig, MmPoseNet

__all__ = ["factorise", "compress_mmpose"]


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


def compress_mmpose(net: MmPoseNet, *, conv_ranks=(), dense_rank: int = 0,
                    inputs: torch.Tensor | None = None) -> MmPoseNet:
    """A copy of a trained full-rank mm-Pose network with low-rank layers.

    Parameters
    ----------
    net : MmPoseNet
        Trained, all layers full rank.
    conv_ranks : sequence of int
        Per convolution of each branch, 0 (keep) or a rank; empty keeps all.
    dense_rank : int
        0 (keep) or the rank of the first dense layer.
    inputs : torch.Tensor, optional
        Encoded calibration frames ``(B, 2, 3, N, N)`` (training data, not
        the test set); without them the factors are truncated SVDs of the
        weights.
    """
    if not isinstance(net, MmPoseNet):
        raise ParameterError(f"compress_mmpose needs an MmPoseNet, got {type(net).__name__}")
    cfg = net.config
    if any(cfg.conv_ranks) or cfg.dense_rank:
        raise ParameterError("this network is already compressed; compress the full-rank network")
    fields = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    fields.update(conv_ranks=tuple(int(r) for r in conv_ranks), dense_rank=int(dense_rank))
    new_cfg = MmPoseConfig(**fields)  # checks the ranks
    ranks = new_cfg.conv_ranks or (0,) * len(cfg.conv_channels)
    if inputs is not None:
        inputs = torch.as_tensor(inputs, dtype=torch.float32)
        if inputs.ndim != 5 or inputs.shape[1:] != (2, cfg.in_channels, cfg.image_size, cfg.image_size):
            raise ParameterError(f"calibration inputs have shape {tuple(inputs.shape)}, expected "
                                 f"(B, 2, {cfg.in_channels}, {cfg.image_size}, {cfg.image_size})")
    out = MmPoseNet(new_cfg)
    src = copy.deepcopy(net).eval()
    out.eval()
    with torch.no_grad():
        feats = []
        for b, (s_br, o_br) in enumerate(((src.branch_xy, out.branch_xy), (src.branch_xz, out.branch_xz))):
            h = None if inputs is None else inputs[:, b]
            conv_i = 0
            for i, s_layer in enumerate(s_br):
                if isinstance(s_layer, nn.Conv2d):
                    r = int(ranks[conv_i])
                    o_br[i] = _factorised_conv(s_layer, r, h) if r else copy.deepcopy(s_layer)
                    conv_i += 1
                if h is not None:
                    h = o_br[i](h)  # calibrate later layers on the compressed ones' output
            feats.append(h)
        head_in = None if inputs is None else torch.cat(feats, dim=1).flatten(1)
        first = src.head[0]
        out.head[0] = _factorised_linear(first, new_cfg.dense_rank, head_in) if new_cfg.dense_rank \
            else copy.deepcopy(first)
        for i in range(1, len(src.head)):
            out.head[i] = copy.deepcopy(src.head[i])
        out.target_mean.copy_(src.target_mean)
        out.target_scale.copy_(src.target_scale)
    return out.eval()
