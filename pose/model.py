"""Torch models: the mm-Pose forked CNN, the MARS CNN peer, the mean-pose baseline, the temporal model.

Each model is a plain :class:`torch.nn.Module` built from a config
dataclass (saved in checkpoints as a dict). Every model maps a batch of
encoded frames to joints in metres, ``(batch, n_joints, 3)``: the last
linear layer predicts standardised coordinates, which a fixed affine map
(buffers ``target_mean`` and ``target_scale``, set from training data)
turns into metres. :meth:`forward_standardised` gives the raw output that
training compares with standardised targets.

mm-Pose (Sengupta et al.): two identical branches, one for the XY image
and one for the XZ image, each three 3×3 convolutions with 16, 32 and 64
channels, same padding, ReLU and 20 % dropout, no pooling; the two
``64 × N × N`` maps are concatenated and flattened, then dense layers of
512, 256 and 128 units with ReLU and 30 % dropout, and a linear output of
``25 × 3``.

MARS CNN (An and Ogras 2021): ``5 × 8 × 8`` input; Conv 16 then Conv 32
(3×3, ReLU, same padding), each followed by 30 % dropout; batch norm;
flatten; dense 512 with ReLU; batch norm; 40 % dropout; linear output.

Examples
--------
>>> import torch
>>> net = MmPoseNet(MmPoseConfig())
>>> net.eval()(torch.zeros(2, 2, 3, 16, 16)).shape
torch.Size([2, 25, 3])
>>> sum(p.numel() for p in net.parameters())
16998795
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields

import numpy as np
import torch
from torch import nn

from .errors import CheckpointError, ParameterError
from .skeleton import N_JOINTS

__all__ = [
    "MmPoseConfig",
    "MarsCnnConfig",
    "MeanPoseConfig",
    "MmPoseNet",
    "MarsCnn",
    "MeanPose",
    "TemporalConfig",
    "TemporalNet",
    "TemporalPredictor",
    "WindowNet",
    "PointNet",
    "PointNetConfig",
    "TEMPORAL_KINDS",
    "TARGET_KINDS",
    "MODELS",
    "build_model",
    "model_kind",
    "count_parameters",
]


#: What a network's outputs stand for, before standardisation (``PointNetConfig.targets``): every joint's
#: position, or the root joint's (SpineBase, joint 0) and every other joint's offset from it.
TARGET_KINDS = ("absolute", "root")
#: The root joint of ``targets="root"``: Kinect V2's SpineBase.
ROOT_JOINT = 0


class _TargetAffine(nn.Module):
    """Common part: standardised output -> metres.

    The targets are the joints (``targets = "absolute"``, every model) or,
    for ``targets = "root"``, the root joint followed by every other joint
    minus the root (:meth:`targets_of`); either is standardised per
    coordinate by the buffers ``target_mean`` and ``target_scale``.
    """

    targets = "absolute"

    def _init_target(self, n_joints, targets: str = "absolute"):
        if targets not in TARGET_KINDS:
            raise ParameterError(f"targets = {targets!r} is unknown; allowed: {TARGET_KINDS}")
        self.targets = targets
        self.register_buffer("target_mean", torch.zeros(n_joints * 3))
        self.register_buffer("target_scale", torch.ones(n_joints * 3))

    def set_target_stats(self, mean, scale) -> None:
        """Set the affine map from standardised outputs to targets in metres (``(n_joints, 3)`` each)."""
        self.target_mean.copy_(torch.as_tensor(mean, dtype=torch.float32).reshape(-1))
        self.target_scale.copy_(torch.as_tensor(scale, dtype=torch.float32).reshape(-1))

    def targets_of(self, joints_m: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` joints in metres -> ``(B, J, 3)`` targets in metres (the joints, or root and offsets)."""
        if self.targets == "absolute":
            return joints_m
        root = joints_m[:, ROOT_JOINT:ROOT_JOINT + 1]
        rel = joints_m - root
        return torch.cat([rel[:, :ROOT_JOINT], root, rel[:, ROOT_JOINT + 1:]], dim=1)

    def standardise(self, joints_m: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` metres -> ``(B, J*3)`` standardised targets."""
        t = self.targets_of(joints_m.reshape(joints_m.shape[0], -1, 3))
        return (t.reshape(t.shape[0], -1) - self.target_mean) / self.target_scale

    def to_metres(self, z: torch.Tensor) -> torch.Tensor:
        """``(B, J*3)`` standardised outputs -> ``(B, J, 3)`` joints in metres (the inverse of :meth:`standardise`)."""
        t = (z * self.target_scale + self.target_mean).reshape(z.shape[0], -1, 3)
        if self.targets == "absolute":
            return t
        root = t[:, ROOT_JOINT:ROOT_JOINT + 1]
        return torch.cat([t[:, :ROOT_JOINT] + root, root, t[:, ROOT_JOINT + 1:] + root], dim=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.to_metres(self.forward_standardised(x))


@dataclass
class MmPoseConfig:
    """The mm-Pose forked CNN (defaults are the paper's)."""

    image_size: int = 16
    in_channels: int = 3
    conv_channels: tuple = (16, 32, 64)
    conv_dropout: float = 0.2
    hidden: tuple = (512, 256, 128)
    mlp_dropout: float = 0.3
    n_joints: int = N_JOINTS
    #: Compressed variants (:mod:`pose.compress`), not the paper's network:
    #: per convolution, 0 (full) or a rank r (3x3 conv to r channels, then
    #: a 1x1 conv); empty = all full.
    conv_ranks: tuple = ()
    #: 0 (full) or the rank of the first dense layer (two linear layers).
    dense_rank: int = 0

    def __post_init__(self):
        ranks = tuple(int(r) for r in self.conv_ranks)
        if ranks and len(ranks) != len(self.conv_channels):
            raise ParameterError(f"conv_ranks {ranks} must have one entry per convolution ({len(self.conv_channels)})")
        c_in = self.in_channels
        for r, c in zip(ranks, self.conv_channels):
            if not 0 <= r <= min(c, 9 * c_in):
                raise ParameterError(f"conv rank {r} is outside the allowed range [0, {min(c, 9 * c_in)}]"
                                     f" for a {c_in} -> {c} channel 3x3 convolution")
            c_in = c
        n_in = 2 * self.conv_channels[-1] * self.image_size ** 2
        if not 0 <= int(self.dense_rank) <= min(n_in, self.hidden[0]):
            raise ParameterError(f"dense_rank {self.dense_rank} is outside the allowed range "
                                 f"[0, {min(n_in, self.hidden[0])}]")


def _conv3x3(c_in: int, c_out: int, rank: int) -> nn.Module:
    """A 3x3 same-padding convolution, or its rank-``rank`` factorisation (3x3 to ``rank``, then 1x1)."""
    if not rank:
        return nn.Conv2d(c_in, c_out, 3, padding=1)
    return nn.Sequential(nn.Conv2d(c_in, rank, 3, padding=1, bias=False), nn.Conv2d(rank, c_out, 1))


def _linear(n_in: int, n_out: int, rank: int) -> nn.Module:
    """A dense layer, or its rank-``rank`` factorisation (two linear layers, the first without bias)."""
    if not rank:
        return nn.Linear(n_in, n_out)
    return nn.Sequential(nn.Linear(n_in, rank, bias=False), nn.Linear(rank, n_out))


def _branch(cfg: MmPoseConfig) -> nn.Sequential:
    layers, c_in = [], cfg.in_channels
    ranks = tuple(cfg.conv_ranks) or (0,) * len(cfg.conv_channels)
    for c, r in zip(cfg.conv_channels, ranks):
        layers += [_conv3x3(c_in, c, int(r)), nn.ReLU(), nn.Dropout(cfg.conv_dropout)]
        c_in = c
    return nn.Sequential(*layers)


class MmPoseNet(_TargetAffine):
    """mm-Pose forked CNN. Input ``(B, 2, 3, N, N)``: branch 0 XY image, branch 1 XZ image."""

    input_kind = "mmpose-image"

    def __init__(self, config: MmPoseConfig | None = None):
        super().__init__()
        cfg = config or MmPoseConfig()
        self.config = cfg
        self.branch_xy = _branch(cfg)
        self.branch_xz = _branch(cfg)
        layers, n_in = [], 2 * cfg.conv_channels[-1] * cfg.image_size * cfg.image_size
        for i, h in enumerate(cfg.hidden):
            layers += [_linear(n_in, h, int(cfg.dense_rank) if i == 0 else 0), nn.ReLU(), nn.Dropout(cfg.mlp_dropout)]
            n_in = h
        layers.append(nn.Linear(n_in, cfg.n_joints * 3))
        self.head = nn.Sequential(*layers)
        self._init_target(cfg.n_joints)

    def forward_standardised(self, x: torch.Tensor) -> torch.Tensor:
        a = self.branch_xy(x[:, 0])
        b = self.branch_xz(x[:, 1])
        return self.head(torch.cat([a, b], dim=1).flatten(1))


@dataclass
class MarsCnnConfig:
    """The MARS CNN (defaults are MARS's, except 25 output joints here)."""

    grid: int = 8
    in_channels: int = 5
    conv_channels: tuple = (16, 32)
    conv_dropout: float = 0.3
    hidden: int = 512
    dropout: float = 0.4
    bn_momentum: float = 0.05  # Keras momentum 0.95
    n_joints: int = N_JOINTS


class MarsCnn(_TargetAffine):
    """MARS CNN peer. Input ``(B, 5, 8, 8)``."""

    input_kind = "mars-map"

    def __init__(self, config: MarsCnnConfig | None = None):
        super().__init__()
        cfg = config or MarsCnnConfig()
        self.config = cfg
        layers, c_in = [], cfg.in_channels
        for c in cfg.conv_channels:
            layers += [nn.Conv2d(c_in, c, 3, padding=1), nn.ReLU(), nn.Dropout(cfg.conv_dropout)]
            c_in = c
        layers.append(nn.BatchNorm2d(c_in, momentum=cfg.bn_momentum))
        self.features = nn.Sequential(*layers)
        self.head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(c_in * cfg.grid * cfg.grid, cfg.hidden),
            nn.ReLU(),
            nn.BatchNorm1d(cfg.hidden, momentum=cfg.bn_momentum),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.hidden, cfg.n_joints * 3),
        )
        self._init_target(cfg.n_joints)

    def forward_standardised(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(x))


@dataclass
class MeanPoseConfig:
    """The mean-pose baseline: always the training set's mean skeleton."""

    n_joints: int = N_JOINTS


class MeanPose(_TargetAffine):
    """Predicts ``target_mean`` (the training mean pose) for every input."""

    input_kind = "any"

    def __init__(self, config: MeanPoseConfig | None = None):
        super().__init__()
        self.config = config or MeanPoseConfig()
        self._init_target(self.config.n_joints)

    def forward_standardised(self, x: torch.Tensor) -> torch.Tensor:
        return torch.zeros(x.shape[0], self.target_mean.numel(), dtype=self.target_mean.dtype, device=x.device)


#: How the temporal model combines the per-frame features of its window.
TEMPORAL_KINDS = ("conv", "gru")


@dataclass
class TemporalConfig:
    """The causal multi-frame model: mm-Pose branches per frame, then a temporal layer, then an MLP.

    Per frame (the same weights for every frame of the window): the two
    mm-Pose branches (3x3 convolutions ``conv_channels``, ReLU, dropout),
    ``pool`` x ``pool`` max pooling, flatten both, one dense layer to
    ``frame_features`` units (batch norm, ReLU, dropout). Over the window of ``window``
    frames, oldest first: ``temporal = "conv"``, one causal temporal
    convolution whose kernel spans the window (a dense layer over the
    ``window x frame_features`` stacked features) to ``temporal_hidden``
    units with batch norm and ReLU; or ``"gru"``, a GRU of ``temporal_hidden`` units run
    over the window, its last state. With ``newest_features`` > 0 the newest
    frame also has a path of its own around the frame layer and the temporal
    layer: one dense layer from its pooled branch features to that many units
    (ReLU, dropout, no batch norm, as mm-Pose's head), joined to the temporal
    layer's output. Then dense layers ``hidden`` (ReLU, dropout) and the
    linear ``25 x 3`` output. The newest frame's skeleton is predicted;
    nothing after it is seen.

    ``conv_ranks`` and ``dense_rank`` are for compressed variants
    (:mod:`pose.compress`), as in :class:`MmPoseConfig`; ``dense_rank`` is the
    rank of the dense layers that read the branch features: the frame layer
    and the newest-frame path.
    """

    window: int = 10
    image_size: int = 16
    in_channels: int = 3
    conv_channels: tuple = (16, 32, 64)
    conv_dropout: float = 0.2
    pool: int = 2
    frame_features: int = 256
    temporal: str = "conv"
    temporal_hidden: int = 512
    hidden: tuple = (256, 128)
    mlp_dropout: float = 0.3
    n_joints: int = N_JOINTS
    conv_ranks: tuple = ()
    dense_rank: int = 0
    newest_features: int = 0

    def __post_init__(self):
        self.branch_config()  # checks conv_ranks
        if int(self.newest_features) < 0:
            raise ParameterError(f"newest_features = {self.newest_features!r} must be >= 0 (0: no newest-frame path)")
        widest = min(self.branch_features, self.frame_features, int(self.newest_features) or self.frame_features)
        if not 0 <= int(self.dense_rank) <= widest:
            raise ParameterError(f"dense_rank {self.dense_rank} is outside the allowed range [0, {widest}]")
        if self.temporal not in TEMPORAL_KINDS:
            raise ParameterError(f"temporal = {self.temporal!r} is unknown; allowed: {TEMPORAL_KINDS}")
        if int(self.window) < 1:
            raise ParameterError(f"window = {self.window!r} must be >= 1 frame")
        if int(self.pool) < 1 or int(self.image_size) % int(self.pool):
            raise ParameterError(f"pool = {self.pool!r} must be >= 1 and divide image_size = {self.image_size}")

    @property
    def branch_features(self) -> int:
        """Flattened features of both branches of one frame."""
        return 2 * self.conv_channels[-1] * (self.image_size // max(int(self.pool), 1)) ** 2

    @property
    def cached_features(self) -> int:
        """Width of the per-frame vector that :meth:`TemporalNet.frame_features` returns and a rolling
        window caches: the frame layer's units, then the newest-frame path's."""
        return int(self.frame_features) + int(self.newest_features)

    def branch_config(self) -> MmPoseConfig:
        """The per-frame branches' part of the config (mm-Pose's branches, its conv-rank checks)."""
        return MmPoseConfig(image_size=self.image_size, in_channels=self.in_channels,
                            conv_channels=tuple(self.conv_channels), conv_dropout=self.conv_dropout,
                            conv_ranks=tuple(self.conv_ranks))


class WindowNet(_TargetAffine):
    """A network split into per-frame features and a head over a window of them (:class:`TemporalPredictor`).

    Subclasses give ``frame_features(frames) -> (M, cached_features)``,
    ``from_features(feats (B, window, cached_features)) -> (B, 25*3)``,
    ``frame_shape`` (one encoded frame) and ``reads_windows`` (whether the
    training and evaluation code must hand it causal windows).
    """

    reads_windows = True

    @property
    def window(self) -> int:
        return int(self.config.window)

    def forward_standardised(self, x: torch.Tensor) -> torch.Tensor:
        if x.dim() == len(self.frame_shape) + 1 and self.window == 1:  # single frames
            x = x[:, None]
        b, n = x.shape[:2]
        if n != self.window:
            raise ParameterError(f"input holds windows of {n} frames; this model reads {self.window}")
        f = self.frame_features(x.reshape(b * n, *x.shape[2:]))
        return self.from_features(f.reshape(b, n, -1))

    def forward_frames(self, frames: torch.Tensor, windows: torch.Tensor) -> torch.Tensor:
        """Standardised outputs for ``windows`` (``(B, window)`` indices into ``frames``), features once per frame."""
        uniq, inv = torch.unique(windows, return_inverse=True)
        f = self.frame_features(frames[uniq])
        return self.from_features(f[inv])

    def forward_windows(self, frames: torch.Tensor, windows: torch.Tensor) -> torch.Tensor:
        """Joints in metres ``(B, 25, 3)`` for ``windows`` of ``frames`` (see :meth:`forward_frames`)."""
        return self.to_metres(self.forward_frames(frames, windows))


class TemporalNet(WindowNet):
    """Causal multi-frame network. Input ``(B, window, 2, 3, N, N)``: the window's frames, oldest first.

    :meth:`frame_features` and :meth:`from_features` split the network so
    that a frame's features are computed once and reused by every window
    holding it (training on consecutive frames, :class:`TemporalPredictor`
    live).
    """

    input_kind = "mmpose-image"

    def __init__(self, config: TemporalConfig | None = None):
        super().__init__()
        cfg = config or TemporalConfig()
        self.config = cfg
        branch_cfg = cfg.branch_config()
        self.branch_xy = _branch(branch_cfg)
        self.branch_xz = _branch(branch_cfg)
        self.pool = nn.MaxPool2d(cfg.pool) if cfg.pool > 1 else nn.Identity()
        # batch norm (per feature, over the frames of a batch) before the ReLUs. Not layer norm: the
        # sparse images give every frame nearly the same pre-activation vector (the biases and the
        # mean image; the frame-to-frame part is ~10 % of it on MARS), and layer norm, which
        # normalises each frame's vector by its own mean and spread, keeps that shared pattern
        # and leaves the frames nearly identical: training sat at the mean pose's loss (1.0).
        # Batch norm removes the part common to all frames and scales what differs between them.
        self.frame = nn.Sequential(_linear(cfg.branch_features, cfg.frame_features, int(cfg.dense_rank)),
                                   nn.BatchNorm1d(cfg.frame_features), nn.ReLU(), nn.Dropout(cfg.mlp_dropout))
        # the newest frame's own path (computed for every frame, as each is the newest once, and cached
        # beside the frame layer's features; only the newest frame's is read)
        self.newest = (nn.Sequential(_linear(cfg.branch_features, int(cfg.newest_features), int(cfg.dense_rank)),
                                     nn.ReLU(), nn.Dropout(cfg.mlp_dropout)) if cfg.newest_features else None)
        d, h = cfg.frame_features, cfg.temporal_hidden
        if cfg.temporal == "conv":
            self.temporal = nn.Sequential(nn.Linear(cfg.window * d, h), nn.BatchNorm1d(h), nn.ReLU(),
                                          nn.Dropout(cfg.mlp_dropout))
        else:
            self.temporal = nn.GRU(d, h, batch_first=True)
        layers, n_in = [], h + int(cfg.newest_features)
        for width in cfg.hidden:
            layers += [nn.Linear(n_in, width), nn.ReLU(), nn.Dropout(cfg.mlp_dropout)]
            n_in = width
        layers.append(nn.Linear(n_in, cfg.n_joints * 3))
        self.head = nn.Sequential(*layers)
        self._init_target(cfg.n_joints)

    @property
    def frame_shape(self) -> tuple:
        """One encoded frame: ``(2, 3, N, N)``."""
        return (2, int(self.config.in_channels), int(self.config.image_size), int(self.config.image_size))

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """``(M, 2, 3, N, N)`` single frames -> ``(M, cached_features)``: the frame layer's, then the newest-frame path's."""
        a = self.pool(self.branch_xy(frames[:, 0])).flatten(1)
        b = self.pool(self.branch_xz(frames[:, 1])).flatten(1)
        x = torch.cat([a, b], dim=1)
        if self.newest is None:
            return self.frame(x)
        return torch.cat([self.frame(x), self.newest(x)], dim=1)

    def from_features(self, feats: torch.Tensor) -> torch.Tensor:
        """``(B, window, cached_features)``, oldest first -> standardised ``(B, 25*3)``."""
        d = int(self.config.frame_features)
        window_feats = feats[..., :d]
        if self.config.temporal == "conv":
            z = self.temporal(window_feats.flatten(1))
        else:
            z = self.temporal(window_feats)[1][-1]
        if self.newest is not None:
            z = torch.cat([z, feats[:, -1, d:]], dim=1)
        return self.head(z)


@dataclass
class PointNetConfig:
    """The point-set model: a per-point MLP, symmetric pooling, a causal window of frames, an MLP head.

    Per frame (:class:`pose.encode.PointEncoder`: up to ``max_points``
    points of ``in_features`` features, the last one 1 for a point and 0
    for an empty slot): the same dense layers ``point_mlp`` (ReLU) on every
    point; the maximum and the mean of each feature over the frame's points
    (empty slots left out; a frame without points gives zeros), joined; one
    dense layer to ``frame_features`` units (batch norm, ReLU, dropout).
    Over the window of ``window`` frames, oldest first (1: the newest frame
    alone): one dense layer over the stacked frame features to
    ``temporal_hidden`` units (batch norm, ReLU, dropout), so each frame's
    age is its place in the window; then dense layers ``hidden`` (ReLU,
    dropout) and the linear ``25 x 3`` output. A frame's features do not
    depend on its age, so a rolling window computes only the new frame's
    (:class:`TemporalPredictor`): the cost per new frame does not grow with
    the window. ``targets``: what the output stands for (:data:`TARGET_KINDS`):
    every joint's position, or the root joint's and the other joints' offsets
    from it (each standardised over the training set).
    """

    window: int = 1
    max_points: int = 64
    in_features: int = 7
    point_mlp: tuple = (64, 128, 256)
    frame_features: int = 256
    temporal_hidden: int = 512
    hidden: tuple = (256, 128)
    mlp_dropout: float = 0.1
    n_joints: int = N_JOINTS
    targets: str = "absolute"

    def __post_init__(self):
        if self.targets not in TARGET_KINDS:
            raise ParameterError(f"targets = {self.targets!r} is unknown; allowed: {TARGET_KINDS}")
        for name in ("window", "max_points", "in_features", "frame_features", "temporal_hidden"):
            if int(getattr(self, name)) < 1:
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be >= 1")
        if not self.point_mlp or min(int(c) for c in self.point_mlp) < 1:
            raise ParameterError(f"point_mlp = {self.point_mlp!r} must be one or more positive widths")

    @property
    def cached_features(self) -> int:
        """Width of the per-frame vector a rolling window caches."""
        return int(self.frame_features)


class PointNet(WindowNet):
    """Point-set model (PointNet-style). Input ``(B, window, P, F)`` (or ``(B, P, F)`` with ``window`` 1).

    Examples
    --------
    >>> net = PointNet(PointNetConfig(window=3, point_mlp=(8,), frame_features=8, temporal_hidden=8, hidden=(8,)))
    >>> net.eval()(torch.zeros(2, 3, 64, 7)).shape
    torch.Size([2, 25, 3])
    """

    input_kind = "point-set"

    def __init__(self, config: PointNetConfig | None = None):
        super().__init__()
        cfg = config or PointNetConfig()
        self.config = cfg
        layers, c_in = [], int(cfg.in_features)
        for c in cfg.point_mlp:
            layers += [nn.Linear(c_in, int(c)), nn.ReLU()]
            c_in = int(c)
        self.points = nn.Sequential(*layers)
        self.frame = nn.Sequential(nn.Linear(2 * c_in, cfg.frame_features), nn.BatchNorm1d(cfg.frame_features),
                                   nn.ReLU(), nn.Dropout(cfg.mlp_dropout))
        h = cfg.temporal_hidden
        self.temporal = nn.Sequential(nn.Linear(cfg.window * cfg.frame_features, h), nn.BatchNorm1d(h), nn.ReLU(),
                                      nn.Dropout(cfg.mlp_dropout))
        layers, n_in = [], h
        for width in cfg.hidden:
            layers += [nn.Linear(n_in, int(width)), nn.ReLU(), nn.Dropout(cfg.mlp_dropout)]
            n_in = int(width)
        layers.append(nn.Linear(n_in, cfg.n_joints * 3))
        self.head = nn.Sequential(*layers)
        self._init_target(cfg.n_joints, cfg.targets)

    @property
    def reads_windows(self) -> bool:
        return self.window > 1

    @property
    def frame_shape(self) -> tuple:
        """One encoded frame: ``(max_points, in_features)``."""
        return (int(self.config.max_points), int(self.config.in_features))

    def frame_features(self, frames: torch.Tensor) -> torch.Tensor:
        """``(M, P, F)`` single frames -> ``(M, frame_features)``."""
        valid = frames[..., -1:] > 0.5
        h = self.points(frames)
        count = valid.sum(dim=1).clamp(min=1)
        mean = torch.where(valid, h, torch.zeros((), dtype=h.dtype, device=h.device)).sum(dim=1) / count
        # ReLU outputs are >= 0, so 0 in the empty slots leaves the maximum of the points (0 for no point)
        top = torch.where(valid, h, torch.zeros((), dtype=h.dtype, device=h.device)).amax(dim=1)
        return self.frame(torch.cat([top, mean], dim=1))

    def from_features(self, feats: torch.Tensor) -> torch.Tensor:
        """``(B, window, frame_features)``, oldest first -> standardised ``(B, 25*3)``."""
        return self.head(self.temporal(feats.flatten(1)))


class TemporalPredictor:
    """Live use of a :class:`TemporalNet`: one frame in, the newest skeleton out.

    Keeps the features of the last ``window`` frames; each :meth:`step`
    computes only the new frame's features (branches, pooling, frame layer)
    and runs the temporal layer and the head over the cached window. At the
    start of a stream (or after :meth:`reset`) the window is filled with the
    first frame, as in training.

    Parameters
    ----------
    model : TemporalNet or pose.checkpoint.PoseModel
        A PoseModel also gives :meth:`step_clouds` (its encoder).
    optimise : bool
        Run int8 linear layers (dynamic quantisation; the GRU too) and the
        two parts traced and frozen with TorchScript: faster on a CPU, an
        approximation of the float network (``fmcw bench pose`` measures both).
    device : {"cpu", "cuda"}
        Where the network runs (the cached window stays there too); skeletons
        come back as numpy arrays either way. ``optimise`` is CPU-only.

    Examples
    --------
    >>> net = TemporalNet(TemporalConfig(window=3, conv_channels=(4,), frame_features=8, temporal_hidden=8,
    ...                                  hidden=(8,)))
    >>> live = TemporalPredictor(net)
    >>> live.step(np.zeros((2, 3, 16, 16), np.float32)).shape
    (25, 3)
    """

    def __init__(self, model, *, optimise: bool = False, device: str = "cpu"):
        net = getattr(model, "net", model)
        if not isinstance(net, WindowNet):
            raise ParameterError("TemporalPredictor needs a temporal model or a point-set model, "
                                 f"got {type(net).__name__}")
        if optimise and device != "cpu":
            raise ParameterError(f"the optimised (int8, TorchScript) predictor runs on the CPU, not on {device!r}")
        self.device = device
        self.net = net.eval().to(device)
        self.encoder = getattr(model, "encoder", None)
        self._frame_fn, self._window_fn = self.net.frame_features, self.net.from_features
        if optimise:
            self._frame_fn, self._window_fn = _optimised_parts(self.net)
        self._feats = None
        self._size = 0

    @property
    def window(self) -> int:
        return self.net.window

    def reset(self) -> None:
        """Forget the cached frames (the next frame starts a new run)."""
        self._feats = None
        self._size = 0

    @torch.inference_mode()
    def step(self, frame_input) -> np.ndarray:
        """Skeleton ``(25, 3)`` float32 metres of the newest frame from its encoding (``net.frame_shape``)."""
        x = torch.as_tensor(np.asarray(frame_input, np.float32)).to(self.device)
        if x.dim() == len(self.net.frame_shape):
            x = x[None]
        f = self._frame_fn(x)[0]
        if self._feats is None:
            self._feats = f.repeat(self.window, 1)
        else:
            self._feats = torch.cat([self._feats[1:], f[None]])
        self._size = min(self._size + 1, self.window)
        z = self._window_fn(self._feats[None])
        return self.net.to_metres(z)[0].cpu().numpy().astype(np.float32)

    def step_clouds(self, cloud_xy, cloud_xz=None) -> np.ndarray:
        """Encode one frame's cloud(s) (``(n, 5)`` arrays, :data:`pose.data.CLOUD_COLUMNS`) and :meth:`step`."""
        if self.encoder is None:
            raise ParameterError("step_clouds needs the model's encoder: build the predictor from a PoseModel")
        return self.step(self.encoder.encode_frame(cloud_xy, cloud_xz)[0])


class _Part(nn.Module):
    def __init__(self, net, which):
        super().__init__()
        self.net, self.which = net, which

    def forward(self, x):
        return self.net.frame_features(x) if self.which == "frame" else self.net.from_features(x)


def _optimised_parts(net: WindowNet):
    """int8 linear layers, then ``frame_features`` and ``from_features`` traced and frozen."""
    import copy
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        q = torch.ao.quantization.quantize_dynamic(copy.deepcopy(net).eval(), {nn.Linear, nn.GRU}, dtype=torch.qint8)
        cfg = net.config
        frame = torch.zeros(1, *net.frame_shape)
        feats = torch.zeros(1, cfg.window, cfg.cached_features)
        with torch.inference_mode(False), torch.no_grad():
            parts = [torch.jit.freeze(torch.jit.trace(_Part(q, w).eval(), (x,), check_trace=False))
                     for w, x in (("frame", frame), ("window", feats))]
    return parts[0], parts[1]


#: name -> (module class, config class)
MODELS = {
    "mmpose": (MmPoseNet, MmPoseConfig),
    "mars": (MarsCnn, MarsCnnConfig),
    "mean": (MeanPose, MeanPoseConfig),
    "temporal": (TemporalNet, TemporalConfig),
    "points": (PointNet, PointNetConfig),
}


def _config_from_dict(cls, d):
    names = {f.name for f in fields(cls)}
    unknown = set(d) - names
    if unknown:
        raise CheckpointError(f"{cls.__name__} has no fields {sorted(unknown)}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return cls(**kwargs)


def build_model(kind: str, config: dict | object | None = None) -> nn.Module:
    """Build a model by name (``"mmpose"``, ``"mars"``, ``"mean"``) from a config dataclass or dict."""
    if kind not in MODELS:
        raise CheckpointError(f"model kind {kind!r} is unknown; known: {sorted(MODELS)}")
    module_cls, config_cls = MODELS[kind]
    if config is None:
        cfg = config_cls()
    elif isinstance(config, dict):
        try:
            cfg = _config_from_dict(config_cls, config)
        except (TypeError, ParameterError) as exc:
            raise CheckpointError(f"bad {config_cls.__name__}: {exc}") from exc
    else:
        cfg = config
    return module_cls(cfg)


def model_kind(model: nn.Module) -> str:
    """The registry name of a model instance."""
    for name, (cls, _) in MODELS.items():
        if type(model) is cls:
            return name
    raise CheckpointError(f"{type(model).__name__} is not a pose model of this toolkit")


def config_dict(model: nn.Module) -> dict:
    """The model's config as plain data (tuples become lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(model.config).items()}


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return int(sum(p.numel() for p in model.parameters() if p.requires_grad))
