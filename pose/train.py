"""Training: Adam on the mean squared error, validation every epoch, early stopping.

Targets are standardised per coordinate with the training set's mean and
standard deviation, or (``target_scaling="unit"``, the paper's) scaled to
[0, 1] per axis over the training skeletons' extent (the model's output
affine map holds either, so the saved model predicts metres). The temporal
model (``model="temporal"``) trains on causal windows
(:mod:`pose.data.windows`) built on the training part alone, in batches of
consecutive frames so each frame's features serve all its windows. The checkpoint kept is the one with the lowest
validation loss; training stops when the validation loss has not improved
for ``patience`` epochs. Everything is seeded: the same data, config and
seed give the same model on the same machine and torch build.
"""

from __future__ import annotations

import copy
import math
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from .checkpoint import PoseModel
from .data.dataset import PoseDataset
from .encode import ImageEncoder, MarsEncoder, PointEncoder
from .device import resolve_device
from .errors import ParameterError
from .data.windows import time_order, window_indices
from .model import MODELS, TARGET_KINDS, TEMPORAL_KINDS, TemporalConfig, build_model, model_kind
from .skeleton import BONES, LEFT_JOINTS, RIGHT_JOINTS

__all__ = ["TrainConfig", "train_model", "encoder_for", "training_provenance", "target_stats", "bone_length_loss",
           "TARGET_SCALINGS"]

#: How targets are normalised for the loss (see :class:`TrainConfig`).
TARGET_SCALINGS = ("standard", "unit")
#: Optimisers and learning-rate schedules of :class:`TrainConfig`.
OPTIMIZERS = ("adam", "adamw")
SCHEDULES = ("constant", "plateau")
#: The network ``pose train`` trains when none is named: the point-set model, the most accurate measured on
#: every dataset (pose/RESULTS.md, pose/RESULTS_NLP.md).
DEFAULT_MODEL = "points"
#: Training settings that differ by model when not given: the point-set model's measured best (a learning
#: rate halved on plateaus, which needs the longer patience; pose/RESULTS_NLP.md); the others'.
#: The point-set model runs until early stopping ends it, 100 epochs at most (runs allowed 60 or 100 stopped
#: after 29 to 60; at 30 the simulated runs were still improving: pose/RESULTS.md).
MODEL_DEFAULTS = {"points": {"schedule": "plateau", "patience": 10, "epochs": 100}}
OTHER_MODEL_DEFAULTS = {"schedule": "constant", "patience": 6, "epochs": 30}
#: Length unit of the bone-length term of the loss (:class:`TrainConfig` ``bone_weight``): its squared errors
#: are in this unit, near the spread of a joint's coordinate, so that a weight of 1 weighs it like the MSE.
BONE_LOSS_UNIT_M = 0.1


@dataclass
class TrainConfig:
    """How to train.

    Parameters
    ----------
    model : {"points", "mmpose", "temporal", "mars", "mean"}
        Network (default :data:`DEFAULT_MODEL`, the point-set model).
    epochs : int or None
        Most epochs (None: the model's default, :data:`MODEL_DEFAULTS`: 100
        for the point-set model, which early stopping ends first, 30 for the others).
    batch_size : int
    lr : float
        Adam learning rate.
    weight_decay : float
        Adam's L2 penalty.
    patience : int or None
        Early stopping: epochs without a better validation loss (None: the
        model's default, :data:`MODEL_DEFAULTS`: 10 for the point-set model, 6
        for the others).
    seed : int
    order : str
        mm-Pose encoder point order (``"depth"``, ``"power"``, ``"grid"``; default
        ``"grid"``, the best of the three on MARS).
    third : str
        mm-Pose encoder third channel (``"power"``, ``"constant"``,
        ``"density"``, ``"cross"``; see :mod:`pose.encode`).
    image_size : int
        mm-Pose image side.
    quantiles : tuple
        Quantiles of the training values used as normalisation bounds
        (``(0, 1)``: min and max).
    threads : int or None
        ``torch.set_num_threads`` during training (None leaves it).
    device : {"cpu", "cuda", "auto"}
        Where the network trains (:func:`pose.device.resolve_device`); the
        model returned is on the CPU either way.
    max_minutes : float or None
        Wall-clock budget, checked between batches: training stops at the
        first batch boundary past it. A partly run epoch is discarded (its
        weights are not kept and it is not in the history), so the model is
        the one ``epochs = epochs_run`` gives (``info["discarded_batches"]``
        counts the batches thrown away); if no epoch completed, the partly
        trained network is kept and ``info["partial_epoch_batches"]`` says
        how many batches it saw.
    progress : bool
        tqdm progress bar on stderr, inside an epoch (only when stderr is a terminal).
    window : int or None
        Temporal and point-set models: frames per window (the newest and the
        ones before it); None: 10 for the temporal model, 1 for the point-set one.
    temporal : {"conv", "gru"}
        Temporal model: how the window's per-frame features are combined.
    pool : int
        Temporal model: max pooling of each branch's feature maps before the
        frame layer (1: none, the frame layer reads every pixel's features).
    newest_features : int
        Temporal model: width of the newest frame's own dense path to the head,
        around the frame and temporal layers (0: none).
    chunk_frames : int
        Temporal model: training batches are made of runs of this many
        consecutive frames (``batch_size // chunk_frames`` of them), so each
        frame's features are computed once for every window that holds it.
        Short runs make varied batches (16 runs of 4 frames: batch norm and
        the gradient see 16 moments of the data, not 4), at about twice the
        feature work of runs of 16 (``pose/RESULTS.md``: 7.7 against 9.5 cm
        mean MAE on the simulated test people).
    target_scaling : {"standard", "unit"}
        ``"standard"``: targets z-scored per coordinate (the toolkit's
        default); ``"unit"``: scaled to [0, 1] over the training joints'
        extent per axis, the same range for every joint (the paper's).
    max_points : int
        Point-set model: points kept a frame (:class:`pose.encode.PointEncoder`).
    optimizer : {"adam", "adamw"}
        Adam with ``weight_decay`` as an L2 penalty in the gradient, or AdamW
        (decoupled weight decay).
    schedule : {"constant", "plateau"} or None
        None: the model's default (plateau for the point-set model, constant
        for the others). Learning rate: constant, or halved after ``plateau_epochs`` epochs
        without a better validation loss. Neither depends on ``epochs``, so
        a run cut short (by ``max_minutes``) is reproduced by ``epochs``.
    plateau_epochs : int
    augment_rotate_deg : float
        Point-set model: each training frame (its points and skeleton
        together) turned about the vertical through the encoder's centre by
        a uniform random angle in ``[-a, a]`` degrees, anew every batch (a
        window's frames by one angle, each window its own). 0: off.
    augment_mirror : bool
        Point-set model: half the training frames mirrored (x -> -x about the
        encoder's centre, left and right joints swapped). Off by default.
    augment_drop : float
        Point-set model: each point of a training frame left out with this
        probability, anew every batch. 0: off.
    augment_drop_r2 : float
        Point-set model: with this probability a training frame (a run of
        windows: all its frames) loses every R-2 point, as when a person
        stands outside R-2's narrow horizontal field of view (46 degrees off
        its boresight in ``make demo``'s crowd). 0: off.
    augment_scale : float
        Point-set model: each training frame's points and skeleton scaled
        together about the encoder's centre by a factor drawn uniformly from
        ``[1 - a, 1 + a]``, anew every batch (a window's frames by one
        factor): a taller or shorter person, nearer or farther from the box's
        centre. 0: off.
    targets : {"absolute", "root"}
        Point-set model: what the output stands for: every joint's
        position, or the root joint's (SpineBase) and every other joint's
        offset from it (:data:`pose.model.TARGET_KINDS`), standardised either way.
    dropout : float or None
        Point-set model: dropout of its dense layers (None: the model's
        default, ``PointNetConfig.mlp_dropout``).
    bone_weight : float
        Weight of a bone-length term added to the training loss: the mean
        over the 24 bones of the squared difference between the predicted
        and the true bone length, in units of :data:`BONE_LOSS_UNIT_M`. 0: off.
        The validation loss (early stopping, the kept epoch) stays the MSE.
    augment_shift_m : float
        Translation augmentation: every epoch each training frame (its
        clouds and skeleton together) is moved by a fresh uniform random
        offset in ``[-s, s]`` metres along x (lateral) and y (depth), then
        encoded again; the encoder's depth and lateral bounds are widened by
        ``s`` to hold the shifted points. 0 (default): off, as in the paper.
    """

    model: str = DEFAULT_MODEL
    epochs: int | None = None
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    patience: int | None = None
    seed: int = 0
    order: str = "grid"
    image_size: int = 16
    quantiles: tuple = (0.0, 1.0)
    threads: int | None = 1
    device: str = "cpu"
    max_minutes: float | None = None
    progress: bool = True
    third: str = "power"
    augment_shift_m: float = 0.0
    window: int | None = None
    temporal: str = "conv"
    pool: int = 2
    newest_features: int = 0
    chunk_frames: int = 4
    target_scaling: str = "standard"
    max_points: int = 64
    optimizer: str = "adam"
    schedule: str | None = None
    plateau_epochs: int = 2
    augment_rotate_deg: float = 0.0
    augment_mirror: bool = False
    augment_drop: float = 0.0
    augment_scale: float = 0.0
    augment_drop_r2: float = 0.0
    targets: str = "absolute"
    bone_weight: float = 0.0
    dropout: float | None = None

    def __post_init__(self):
        if self.window is None:  # the model's own default
            self.window = 10 if self.model == "temporal" else 1
        if self.model not in MODELS:
            raise ParameterError(f"model = {self.model!r} is unknown; allowed: {sorted(MODELS)}")
        for key, value in MODEL_DEFAULTS.get(self.model, OTHER_MODEL_DEFAULTS).items():
            if getattr(self, key) is None:
                setattr(self, key, value)
        if self.target_scaling not in TARGET_SCALINGS:
            raise ParameterError(f"target_scaling = {self.target_scaling!r} is unknown; allowed: {TARGET_SCALINGS}")
        if self.temporal not in TEMPORAL_KINDS:
            raise ParameterError(f"temporal = {self.temporal!r} is unknown; allowed: {TEMPORAL_KINDS}")
        if self.optimizer not in OPTIMIZERS:
            raise ParameterError(f"optimizer = {self.optimizer!r} is unknown; allowed: {OPTIMIZERS}")
        if self.schedule not in SCHEDULES:
            raise ParameterError(f"schedule = {self.schedule!r} is unknown; allowed: {SCHEDULES}")
        if self.targets not in TARGET_KINDS:
            raise ParameterError(f"targets = {self.targets!r} is unknown; allowed: {TARGET_KINDS}")
        if self.targets != "absolute" and self.model != "points":
            raise ParameterError(f"targets = {self.targets!r} is for the point-set model (model='points'); "
                                 f"this trains {self.model!r}")
        if self.dropout is not None and not (0.0 <= float(self.dropout) < 1.0):
            raise ParameterError(f"dropout = {self.dropout!r} is outside the allowed range [0, 1)")
        if self.dropout is not None and self.model != "points":
            raise ParameterError(f"dropout is set for the point-set model (model='points'); this trains {self.model!r}")
        if not (0.0 <= float(self.bone_weight) < 1e3):
            raise ParameterError(f"bone_weight = {self.bone_weight!r} is outside the allowed range [0, 1000)")
        if not (0.0 <= float(self.augment_drop) < 1.0):
            raise ParameterError(f"augment_drop = {self.augment_drop!r} is outside the allowed range [0, 1)")
        if not (0.0 <= float(self.augment_drop_r2) <= 1.0):
            raise ParameterError(f"augment_drop_r2 = {self.augment_drop_r2!r} is outside the allowed range [0, 1]")
        if not (0.0 <= float(self.augment_scale) < 1.0):
            raise ParameterError(f"augment_scale = {self.augment_scale!r} is outside the allowed range [0, 1)")
        if not (0.0 <= float(self.augment_rotate_deg) <= 180.0):
            raise ParameterError(f"augment_rotate_deg = {self.augment_rotate_deg!r} is outside the allowed "
                                 "range [0, 180]")
        if self.model != "points" and (self.augment_drop or self.augment_rotate_deg or self.augment_mirror
                                        or self.augment_scale or self.augment_drop_r2):
            raise ParameterError("rotation, mirror, scale and point-dropout augmentation are for the point-set model "
                                 f"(model='points'); this trains {self.model!r}")
        for name, low in (("epochs", 0), ("batch_size", 1), ("patience", 1), ("image_size", 1), ("window", 1),
                          ("chunk_frames", 1), ("pool", 1), ("newest_features", 0), ("max_points", 1),
                          ("plateau_epochs", 1)):
            if int(getattr(self, name)) < low:
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be >= {low}")
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ParameterError(f"lr = {self.lr!r} must be a positive number")
        if not (0.0 <= float(self.augment_shift_m) < 10.0):
            raise ParameterError(f"augment_shift_m = {self.augment_shift_m!r} is outside the allowed range [0, 10) m")


def encoder_for(config: TrainConfig):
    """The encoder the model of ``config`` reads (None for the mean pose)."""
    if config.model in ("mmpose", "temporal"):
        return ImageEncoder(size=config.image_size, order=config.order, third=config.third)
    if config.model == "mars":
        return MarsEncoder()
    if config.model == "points":
        return PointEncoder(max_points=config.max_points)
    return None


def _sim_provenance(meta: dict) -> dict:
    """The simulated dataset (:mod:`pose.data.sim`): the toolkit's chain on the packaged profile, paper radars."""
    from fmcw.config import RadarConfig
    from fmcw.pointcloud import DEFAULT_POWER_FIELD
    from fmcw.provenance import mounting_record
    from fmcw.simulate.scene import paper_radars

    spec = meta.get("spec") or {}
    r1, r2 = paper_radars()
    return {"peak_grouping": bool(spec.get("peak_grouping", False)),
            "clutter_removal": bool(RadarConfig.default().processing.clutter_removal),
            "mounting": mounting_record(r1.mounting), "mounting_r2": mounting_record(r2.mounting),
            "power_field": DEFAULT_POWER_FIELD,  # pose.data.sim loads its recordings with the default
            "note": "simulated: fmcw.chain on the packaged mm-Pose profile"}


#: What is known of the clouds of published datasets (None: not known, so not compared).
_KNOWN = {
    # TI's on-chip demo on an IWR1443 (SDK out-of-box demo): its peak grouping; the recorded
    # profile (hence clutter removal) is not published; points in the radar's own axes;
    # power = 10*log10(the demo's Intensity).
    "mars": {"peak_grouping": True, "clutter_removal": None, "mounting": "board", "mounting_r2": None,
             "power_field": "power_db", "note": "MARS: TI IWR1443 on-chip demo clouds"},
    # the lab's two radars fused into one voxel grid, points relative to their centroid, no power
    "mmpose-nlp": {"peak_grouping": None, "clutter_removal": None, "mounting": None, "mounting_r2": None,
                   "power_field": None, "note": "mmPose-NLP: fused voxel clouds, centroid-relative"},
}


def training_provenance(dataset: PoseDataset) -> dict:
    """The pose summary of a dataset's clouds (:data:`fmcw.provenance.POSE_FIELDS`, None where unknown).

    Recordings carry point-file records (``meta["provenance"]`` and
    ``meta["provenance_r2"]``, set by :func:`pose.data.recorded.load_recording`,
    and ``meta["power_field"]``); the simulated, MARS and mmPose-NLP datasets
    are described from what is known of how their clouds were made. A field
    that some part does not record is None (not known); parts that disagree
    make it ``{"differs between parts": [...]}``, which matches no input.
    """
    from fmcw.provenance import mounting_record, pose_summary

    meta = dataset.meta or {}
    name = str(dataset.name or "")
    if "spec" in meta and "peak_grouping" in (meta.get("spec") or {}):
        out = _sim_provenance(meta)
    elif "variant" in meta and "axes" in meta:  # pose.data.mars.load_mars
        out = dict(_KNOWN["mars"], mounting=mounting_record(None))
    elif "row_rate_hz" in meta:  # pose.data.mmpose_nlp
        out = dict(_KNOWN["mmpose-nlp"])
    else:
        parts = meta.get("parts") if isinstance(meta.get("parts"), list) and meta["parts"] and \
            all(isinstance(m, dict) for m in meta["parts"]) else [meta]
        summaries, records = [], []
        for m in parts:
            rec, rec2 = m.get("provenance"), m.get("provenance_r2")
            summ = pose_summary(rec, power_field=m.get("power_field"), r2=rec2) if rec else \
                {k: None for k in ("peak_grouping", "clutter_removal", "mounting", "mounting_r2")} | \
                {"power_field": m.get("power_field")}
            summaries.append(summ)
            for r in (rec, rec2):
                if r is not None and r not in records and len(records) < 8:
                    records.append(r)
        out = {}
        for key in summaries[0]:
            values = [s_[key] for s_ in summaries]
            if any(v is None for v in values):
                out[key] = None  # some part does not say: not known for the whole
            elif all(v == values[0] for v in values):
                out[key] = values[0]
            else:
                out[key] = {"differs between parts": values[:8]}
        out["records"] = records
        out["note"] = "recordings"
    out["dataset"] = name
    return out


def _progress(iterable, total, desc, enabled):
    if not enabled:
        return iterable
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return iterable
    return tqdm(iterable, total=total, desc=desc, leave=False, file=sys.stderr, disable=not _on_terminal())


def _on_terminal() -> bool:
    """Whether stderr is a terminal (the progress bar is drawn only there)."""
    return bool(getattr(sys.stderr, "isatty", lambda: False)())


def target_stats(joints_m: np.ndarray, scaling: str = "standard"):
    """``(offset, scale)``, each float32 ``(25, 3)``: the affine map of standardised outputs to metres.

    ``"standard"``: the mean and standard deviation of every coordinate.
    ``"unit"``: per axis, the lowest value of any joint and the extent of
    all joints (targets in [0, 1] over the space the training skeletons
    span, one range per axis as the paper scales them).
    """
    j = np.asarray(joints_m, np.float32)
    if scaling == "standard":
        return j.mean(axis=0), np.maximum(j.std(axis=0), 1e-3)
    if scaling == "unit":
        low, high = j.min(axis=(0, 1)), j.max(axis=(0, 1))
        shape = j.shape[1:]
        return (np.broadcast_to(low, shape).astype(np.float32),
                np.broadcast_to(np.maximum(high - low, 1e-3), shape).astype(np.float32))
    raise ParameterError(f"target_scaling = {scaling!r} is unknown; allowed: {TARGET_SCALINGS}")


def bone_length_loss(pred_m: torch.Tensor, true_m: torch.Tensor) -> torch.Tensor:
    """Mean over the batch and :data:`pose.skeleton.BONES` of the squared bone-length error, in :data:`BONE_LOSS_UNIT_M`.

    ``pred_m`` and ``true_m`` are ``(B, 25, 3)`` joints in metres.
    """
    a, b = _BONE_ENDS
    pred = (pred_m[:, a] - pred_m[:, b]).norm(dim=-1)
    true = (true_m[:, a] - true_m[:, b]).norm(dim=-1)
    return (((pred - true) / BONE_LOSS_UNIT_M) ** 2).mean()


_BONE_ENDS = tuple(torch.tensor(ends) for ends in zip(*BONES))


def _temporal_batches(order: np.ndarray, chunk: int, batch_size: int, gen: torch.Generator):
    """Index batches of consecutive-frame chunks: a random phase, chunks shuffled, ``batch_size // chunk`` a batch."""
    n = order.size
    phase = int(torch.randint(chunk, (1,), generator=gen))
    cuts = np.r_[0, np.arange(phase if phase else chunk, n, chunk), n]
    chunks = [order[a:b] for a, b in zip(cuts[:-1], cuts[1:]) if b > a]
    perm = torch.randperm(len(chunks), generator=gen).numpy()
    per = max(1, batch_size // chunk)
    return [torch.from_numpy(np.concatenate([chunks[i] for i in perm[s : s + per]]))
            for s in range(0, len(perm), per)]


def _forward(net, x, idx, windows):
    """Standardised outputs of the frames ``idx``: per-frame networks read ``x[idx]``, temporal ones their windows."""
    if windows is None:
        return net.forward_standardised(x[idx])
    return net.forward_frames(x, windows[idx])


@torch.no_grad()
def _evaluate_loss(net, x, y_std, batch_size, windows=None):
    """``(loss, mae_cm)``: standardised MSE and MAE in cm over every coordinate of the frames of ``x``."""
    net.eval()
    total, n = 0.0, 0
    abs_err = 0.0
    for s in range(0, x.shape[0], batch_size):
        yb = y_std[s : s + batch_size]
        out = _forward(net, x, torch.arange(s, s + yb.shape[0], device=x.device), windows)
        total += float(((out - yb) ** 2).sum())
        abs_err += float((net.to_metres(out) - net.to_metres(yb)).abs().sum())
        n += yb.numel()
    return total / max(n, 1), 100.0 * abs_err / max(n, 1)


def train_model(train: PoseDataset, val: PoseDataset | None = None, config: TrainConfig | None = None,
                *, model_config=None, log=None, init: PoseModel | None = None) -> PoseModel:
    """Fit the encoder and the network on ``train``; early-stop on ``val``.

    Parameters
    ----------
    train, val : PoseDataset
        Training frames; validation frames (None: no early stopping, the
        last epoch is kept).
    config : TrainConfig
    model_config : dataclass or dict, optional
        Architecture (default: the paper's / MARS's).
    log : callable, optional
        Called with one line of text per epoch.
    init : PoseModel, optional
        Fine-tune this model instead of a freshly initialised one: its
        network (copied), its fitted encoder (not refitted) and its target
        statistics are kept; ``model_config`` is then ignored and
        ``config.model`` must name the same kind of network.

    Returns
    -------
    PoseModel
        Best-validation network (on the CPU), fitted encoder, training mean
        pose; ``history`` holds per-epoch ``train_loss``, ``val_loss``
        (standardised MSE), ``val_mae_cm`` and ``epoch_s``; ``info`` has
        ``best_epoch`` (1-based; 0: the start of a fine-tuning was kept),
        ``best_val_loss`` and ``best_val_mae_cm``, the kept weights' values,
        which are that epoch's entries in ``history``.
    """
    cfg = config or TrainConfig()
    if len(train) == 0:
        raise ParameterError("the training set is empty")
    old_threads = torch.get_num_threads()
    if cfg.threads:
        torch.set_num_threads(int(cfg.threads))
    try:
        return _train(train, val, cfg, model_config, log, init)
    finally:
        if cfg.threads:
            torch.set_num_threads(old_threads)


class _PointAugment:
    """Rotation about the vertical, mirroring, scaling and point dropout of point-set training batches (on the device).

    The encoded coordinates are ``(p - centre) / scale`` with one scale for
    every axis, so turning or mirroring them about the origin turns or
    mirrors the points about the encoder's centre; the joints (metres) are
    moved the same way about the same centre. Draws come from the training
    generator: a seeded run repeats.
    """

    def __init__(self, cfg, encoder, gen, device):
        self.angle = math.radians(float(cfg.augment_rotate_deg))
        self.mirror = bool(cfg.augment_mirror)
        self.drop = float(cfg.augment_drop)
        self.scale = float(cfg.augment_scale)
        self.drop_r2 = float(cfg.augment_drop_r2)
        self.active = bool(self.angle or self.mirror or self.drop or self.scale or self.drop_r2)
        self.chunk = max(1, int(cfg.chunk_frames))
        self.gen, self.device = gen, device
        if self.active:
            self.centre = torch.as_tensor(encoder.centre_m, dtype=torch.float32, device=device)
            swap = np.arange(25)
            swap[list(LEFT_JOINTS)], swap[list(RIGHT_JOINTS)] = list(RIGHT_JOINTS), list(LEFT_JOINTS)
            self.swap = torch.as_tensor(swap, device=device)

    def _draw(self, n):
        """``(cos, sin, mirrored, scale)`` per sample, ``(n,)`` each (the scale only drawn when on, so
        the draws of the other moves do not change with it)."""
        theta = (2 * torch.rand(n, generator=self.gen) - 1) * self.angle
        flip = torch.rand(n, generator=self.gen) < 0.5 if self.mirror else torch.zeros(n, dtype=torch.bool)
        k = 1 + (2 * torch.rand(n, generator=self.gen) - 1) * self.scale if self.scale else torch.ones(n)
        return (theta.cos().to(self.device), theta.sin().to(self.device), flip.to(self.device),
                k.to(self.device))

    def _draw_r2_off(self, n):
        """``(n,)`` bool: which samples lose their R-2 points (None when off; drawn after :meth:`_draw`)."""
        if not self.drop_r2:
            return None
        return (torch.rand(n, generator=self.gen) < self.drop_r2).to(self.device)

    def _points(self, x, c, s, f, k, r2_off=None):
        """Frames ``(m, P, F)`` moved by per-frame ``c, s, f, k``; points dropped (R-2's all, where ``r2_off``)."""
        x = x.clone()
        if r2_off is not None:  # the R-2 points' slots become empty
            x = x * ~(r2_off[:, None] & (x[..., PointEncoder.RADAR_FEATURE] > 0.5))[..., None]
        px = torch.where(f[:, None], -x[..., 0], x[..., 0])
        py = x[..., 1]
        x[..., 0], x[..., 1] = c[:, None] * px - s[:, None] * py, s[:, None] * px + c[:, None] * py
        if self.scale:
            x[..., :3] = x[..., :3] * k[:, None, None]
        if self.drop:
            keep = (torch.rand(x.shape[:2], generator=self.gen) >= self.drop).to(self.device)
            x = x * keep[..., None]
        return x

    def _joints(self, j, c, s, f, k):
        """Skeletons ``(m, 25, 3)`` metres moved like their points."""
        j = j - self.centre
        j = torch.where(f[:, None, None], j[:, self.swap] * torch.tensor([-1.0, 1.0, 1.0], device=j.device), j)
        jx, jy = j[..., 0], j[..., 1]
        j = torch.stack([c[:, None] * jx - s[:, None] * jy, s[:, None] * jx + c[:, None] * jy, j[..., 2]], dim=-1)
        return j * k[:, None, None] + self.centre

    def forward(self, net, x, joints_m, idx, windows):
        """``(standardised output, standardised target)`` of the augmented batch ``idx``."""
        if windows is None:
            c, s, f, k = self._draw(idx.numel())
            xb = self._points(x[idx], c, s, f, k, self._draw_r2_off(idx.numel()))
            return net.forward_standardised(xb), net.standardise(self._joints(joints_m[idx], c, s, f, k))
        # one move per run of consecutive windows (a batch is made of runs of ``chunk_frames``), its
        # windows' frames together, and each of the run's frames encoded once: a move per window would
        # encode a frame once for every window that reads it (N times the work). Not one move for the
        # whole batch: batch norm would take a move shared by every frame of the batch out of the
        # features, and the target could not follow (that trained to worse than the mean pose).
        w = windows[idx]
        b, n = w.shape
        run = torch.arange(b, device=w.device) // self.chunk
        keys, where = torch.unique(run[:, None] * x.shape[0] + w, return_inverse=True)
        frame, frame_run = keys % x.shape[0], keys // x.shape[0]
        n_runs = int(run[-1]) + 1
        c, s, f, k = self._draw(n_runs)
        r2_off = self._draw_r2_off(n_runs)
        moved = self._points(x[frame], c[frame_run], s[frame_run], f[frame_run], k[frame_run],
                             None if r2_off is None else r2_off[frame_run])
        out = net.from_features(net.frame_features(moved)[where])
        return out, net.standardise(self._joints(joints_m[idx], c[run], s[run], f[run], k[run]))


def _widen_bounds(encoder, shift_m: float) -> None:
    """Room in the encoder's depth and lateral bounds for points moved by up to ``shift_m``."""
    b = getattr(encoder, "bounds", None)
    if not b:
        raise ParameterError(f"augment_shift_m needs an encoder with bounds; {type(encoder).__name__} has none")
    for key in ("depth_m", "lateral_m", "x_m", "y_m"):  # mm-Pose images; MARS maps
        if key in b:
            lo, hi = b[key]
            b[key] = (float(lo) - shift_m, float(hi) + shift_m)


def _train(train, val, cfg, model_config, log, init=None):
    t_start = time.perf_counter()
    np.random.seed(cfg.seed)
    torch.manual_seed(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)

    if init is not None:
        if model_kind(init.net) != cfg.model or init.encoder is None:
            raise ParameterError(f"init is a {model_kind(init.net)} model; config.model is {cfg.model!r}"
                                 " (fine-tuning needs the same kind, with an encoder)")
        net = copy.deepcopy(init.net)
        mean_pose = np.asarray(init.mean_pose_m, np.float32)
        encoder = init.encoder
    else:
        mean_pose = train.joints_m.mean(axis=0).astype(np.float32)
        if cfg.model == "temporal" and model_config is None:
            model_config = TemporalConfig(window=int(cfg.window), temporal=cfg.temporal, image_size=cfg.image_size,
                                          pool=int(cfg.pool), newest_features=int(cfg.newest_features))
        if cfg.model == "points" and (model_config is None or isinstance(model_config, dict)):
            model_config = {"window": int(cfg.window), "max_points": int(cfg.max_points), "targets": cfg.targets,
                            **({} if cfg.dropout is None else {"mlp_dropout": float(cfg.dropout)}),
                            **(model_config or {})}
        net = build_model(cfg.model, model_config)
        with torch.no_grad():
            targets_m = net.targets_of(torch.from_numpy(np.asarray(train.joints_m, np.float32))).numpy()
        net.set_target_stats(*target_stats(targets_m, cfg.target_scaling))
        encoder = encoder_for(cfg)
    temporal = bool(getattr(net, "reads_windows", False))
    info = {
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "train_data": train.name,
        "val_data": None if val is None else val.name,
        "two_radar": bool(train.two_radar),
        "n_train": len(train),
        "n_val": 0 if val is None else len(val),
        "train_subjects": sorted(int(s) for s in np.unique(train.subject)),
        "torch_version": torch.__version__,
        "provenance": (dict(init.info["provenance"]) if init is not None and init.info.get("provenance")
                       else training_provenance(train)),
    }
    history = {"train_loss": [], "val_loss": [], "val_mae_cm": [], "epoch_s": []}
    if encoder is None:  # the mean pose needs no fitting beyond its mean
        info.update(best_epoch=0, epochs_run=0, stopped_early=False, train_s=time.perf_counter() - t_start)
        return PoseModel(net.eval(), None, mean_pose, history, info)

    shift = float(cfg.augment_shift_m)
    if init is None:
        encoder.fit(train, quantiles=cfg.quantiles)
        if shift > 0:
            _widen_bounds(encoder, shift)
    else:
        info["fine_tuned_from"] = dict(init.info)
    x_train = torch.from_numpy(encoder.encode(train))
    w_train = torch.from_numpy(window_indices(train, net.window)) if temporal else None
    order_train = time_order(train) if temporal else None
    info["train_clipped"] = dict(encoder.last_stats.get("n_clipped", {}))
    info["train_dropped_points"] = int(encoder.last_stats.get("n_dropped", 0))
    y_train = net.standardise(torch.from_numpy(train.joints_m)).detach()
    if val is not None and len(val):
        x_val = torch.from_numpy(encoder.encode(val))
        info["val_clipped"] = dict(encoder.last_stats.get("n_clipped", {}))
        y_val = net.standardise(torch.from_numpy(val.joints_m)).detach()
        w_val = torch.from_numpy(window_indices(val, net.window)) if temporal else None
    else:
        x_val = y_val = w_val = None
    if temporal:
        info["window"] = {"frames": net.window, "padding": "earliest frame of the run repeated",
                          "train_runs": int(np.sum(w_train[:, 0].numpy() == np.arange(len(train)))),
                          "val_runs": 0 if w_val is None else int(np.sum(w_val[:, 0].numpy() == np.arange(len(val))))}

    device = resolve_device(cfg.device)
    info["device"] = device
    net = net.to(device)
    x_train, y_train = x_train.to(device), y_train.to(device)
    w_train = None if w_train is None else w_train.to(device)
    if x_val is not None:
        x_val, y_val = x_val.to(device), y_val.to(device)
        w_val = None if w_val is None else w_val.to(device)
    opt_cls = torch.optim.AdamW if cfg.optimizer == "adamw" else torch.optim.Adam
    try:
        opt = opt_cls(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    except (RuntimeError, TypeError):  # fused Adam unavailable on this build
        opt = opt_cls(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    lr_now, since_lr = float(cfg.lr), 0
    history["lr"] = []
    augment = _PointAugment(cfg, encoder, gen, device) if cfg.model == "points" else None
    j_train = torch.from_numpy(train.joints_m).to(device) if augment is not None and augment.active else None
    best_loss, best_mae, best_state, best_epoch, since_best = math.inf, float("nan"), None, -1, 0
    if init is not None and x_val is not None:  # fine-tuning keeps the start if no epoch beats it
        best_loss, best_mae = _evaluate_loss(net, x_val, y_val, 512, w_val)
        best_state = copy.deepcopy(net.state_dict())
    stopped_early = out_of_time = False
    deadline = None if cfg.max_minutes is None else t_start + 60.0 * float(cfg.max_minutes)
    partial_batches = 0
    aug_rng = np.random.default_rng(cfg.seed)
    n = x_train.shape[0]
    n_batches = math.ceil(n / cfg.batch_size)
    for epoch in range(int(cfg.epochs)):
        t0 = time.perf_counter()
        if shift > 0:
            offsets = np.zeros((n, 3), np.float32)
            offsets[:, :2] = aug_rng.uniform(-shift, shift, size=(n, 2))
            if temporal:  # one offset per sequence: a window's frames move together
                _, first = np.unique(train.sequence, return_index=True)
                offsets = offsets[first][np.unique(train.sequence, return_inverse=True)[1].reshape(-1)]
            moved = train.translated(offsets)
            x_train = torch.from_numpy(encoder.encode(moved)).to(device)
            y_train = net.standardise(torch.from_numpy(moved.joints_m).to(device)).detach()
        net.train()
        if temporal:
            batches = _temporal_batches(order_train, int(cfg.chunk_frames), cfg.batch_size, gen)
        else:
            perm = torch.randperm(n, generator=gen)
            batches = [perm[b * cfg.batch_size : (b + 1) * cfg.batch_size] for b in range(n_batches)]
        total, done = 0.0, 0
        for idx in _progress(batches, len(batches), f"epoch {epoch + 1}/{cfg.epochs}", cfg.progress):
            if deadline is not None and time.perf_counter() > deadline:
                out_of_time = True
                break
            done += 1
            if idx.numel() < 2 and cfg.model in ("mars", "temporal", "points"):
                continue  # batch norm needs two samples
            idx = idx.to(device)
            opt.zero_grad(set_to_none=True)
            if j_train is not None:
                out, target = augment.forward(net, x_train, j_train, idx, w_train)
            else:
                out, target = _forward(net, x_train, idx, w_train), y_train[idx]
            loss = torch.nn.functional.mse_loss(out, target)
            if cfg.bone_weight:
                loss = loss + float(cfg.bone_weight) * bone_length_loss(net.to_metres(out), net.to_metres(target))
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
        if out_of_time:  # a part of an epoch: not kept (the model is the one `epochs = epochs_run` gives)
            partial_batches = done
            if log is not None:
                log(f"epoch {epoch + 1:3d}  stopped after {done} of {len(batches)} batches: the "
                    f"{cfg.max_minutes:g}-minute budget is spent; this part of an epoch is "
                    + ("discarded" if epoch > 0 or best_state is not None else
                       "kept, as no epoch completed (the model is barely trained)"))
            break
        train_loss = total / n
        if x_val is not None:
            val_loss, val_mae = _evaluate_loss(net, x_val, y_val, 512, w_val)
        else:
            val_loss, val_mae = train_loss, float("nan")
        dt = time.perf_counter() - t0
        history["train_loss"].append(train_loss)
        history["val_loss"].append(val_loss)
        history["val_mae_cm"].append(val_mae)
        history["epoch_s"].append(dt)
        history["lr"].append(lr_now)
        improved = val_loss < best_loss or x_val is None
        if improved:
            best_loss, best_mae, best_epoch, since_best = val_loss, val_mae, epoch, 0
            best_state = copy.deepcopy(net.state_dict())
        else:
            since_best += 1
        since_lr = 0 if improved else since_lr + 1
        if cfg.schedule == "plateau" and since_lr >= cfg.plateau_epochs:
            lr_now, since_lr = lr_now / 2, 0
            for group in opt.param_groups:
                group["lr"] = lr_now
        if log is not None:
            elapsed = time.perf_counter() - t_start
            log(f"epoch {epoch + 1:3d}/{int(cfg.epochs)}  train {train_loss:.4f}  val {val_loss:.4f}  "
                f"val MAE {val_mae:.2f} cm  {dt:.1f} s (total {elapsed / 60:.1f} min)"
                f"{'  * best' if improved else f'  (best {best_epoch + 1}: {best_mae:.2f} cm)'}")
        if x_val is not None and since_best >= cfg.patience:
            stopped_early = True
            break
        if deadline is not None and time.perf_counter() > deadline:
            out_of_time = True
            break
    if best_state is not None:
        net.load_state_dict(best_state)
    net = net.cpu().eval()
    info.update(best_epoch=best_epoch + 1, epochs_run=len(history["train_loss"]), stopped_early=stopped_early,
                stopped_on_budget=out_of_time, best_val_loss=best_loss, best_val_mae_cm=best_mae,
                train_s=time.perf_counter() - t_start)
    if partial_batches:  # the budget ended inside an epoch
        info["partial_epoch_batches" if best_state is None else "discarded_batches"] = partial_batches
    return PoseModel(net, encoder, mean_pose, history, info)
