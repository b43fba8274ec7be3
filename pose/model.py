"""Torch models: the mm-Pose forked CNN, the MARS CNN peer, the mean-pose baseline.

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
    "MODELS",
    "build_model",
    "model_kind",
    "count_parameters",
]


class _TargetAffine(nn.Module):
    """Common part: standardised output -> metres."""

    def _init_target(self, n_joints):
        self.register_buffer("target_mean", torch.zeros(n_joints * 3))
        self.register_buffer("target_scale", torch.ones(n_joints * 3))

    def set_target_stats(self, mean, scale) -> None:
        """Set the affine map from standardised outputs to metres (``(n_joints, 3)`` each)."""
        self.target_mean.copy_(torch.as_tensor(mean, dtype=torch.float32).reshape(-1))
        self.target_scale.copy_(torch.as_tensor(scale, dtype=torch.float32).reshape(-1))

    def standardise(self, joints_m: torch.Tensor) -> torch.Tensor:
        """``(B, J, 3)`` metres -> ``(B, J*3)`` standardised targets."""
        return (joints_m.reshape(joints_m.shape[0], -1) - self.target_mean) / self.target_scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z = self.forward_standardised(x)
        return (z * self.target_scale + self.target_mean).reshape(z.shape[0], -1, 3)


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


#: name -> (module class, config class)
MODELS = {
    "mmpose": (MmPoseNet, MmPoseConfig),
    "mars": (MarsCnn, MarsCnnConfig),
    "mean": (MeanPose, MeanPoseConfig),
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
