"""Evaluation: mean absolute error per axis and per joint, Euclidean error, the mean-pose baseline.

All errors are in centimetres, in the toolkit's axes (x lateral, y depth,
z up). For predictions ``P`` and ground truth ``G`` of shape
``(n_frames, n_joints, 3)`` on a joint subset ``J``:

- ``mae_cm[a] = 100 · mean over frames and j in J of |P[..., a] − G[..., a]|``;
- ``mae_cm_mean`` the average of the three axes' MAE;
- ``mpjpe_cm = 100 · mean over frames and j in J of ‖P − G‖₂`` (mean
  per-joint position error, the mean Euclidean error);
- per joint: MAE per axis and mean Euclidean error over frames;
- ``pck_cm[t]``: the percentage of joints (over frames and ``J``) whose
  Euclidean error is below ``t`` cm (PCK at 5 and 10 cm).

Datasets whose true joints lie on a lattice (mmPose-NLP's 5 cm voxel
centres, ``dataset.meta["joint_grid_m"]``) are also scored with each
predicted joint snapped to the nearest lattice point, as a model that
predicts voxels would be, raw and snapped, each unaligned and
centroid-aligned (``summary["grid"]``).

The mean-pose baseline predicts the training set's mean skeleton (stored in
the checkpoint) for every frame.

Alignment before scoring is pluggable (:func:`register_alignment`):
``"none"`` scores absolute positions; ``"centroid"`` subtracts from every
predicted and true skeleton its own centroid (the mean of its 25 joints)
first, for data whose skeletons are known only up to a translation. An
alignment is
``fn(pred, true, dataset) -> (pred, true)`` applied to the model's and the
baseline's predictions alike (e.g. subtracting each skeleton's centroid for
datasets that only know skeletons up to a translation).
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .skeleton import JOINT_NAMES, JOINTS_17, N_JOINTS, subset_indices

__all__ = [
    "AXES",
    "pose_metrics",
    "evaluate_predictions",
    "evaluate_model",
    "ALIGNMENTS",
    "register_alignment",
    "align",
    "snap_to_grid",
    "grid_scores",
    "rounded",
    "PCK_THRESHOLDS_CM",
]

AXES = ("x", "y", "z")
#: Euclidean error thresholds of the PCK scores, cm.
PCK_THRESHOLDS_CM = (5.0, 10.0)


def _align_none(pred, true, dataset=None):
    return pred, true


def _align_centroid(pred, true, dataset=None):
    """Subtract each skeleton's own centroid (mean of its 25 joints) from it."""
    return pred - pred.mean(axis=1, keepdims=True), true - true.mean(axis=1, keepdims=True)


#: name -> fn(pred, true, dataset) -> (pred, true)
ALIGNMENTS = {"none": _align_none, "centroid": _align_centroid}


def register_alignment(name: str, fn) -> None:
    """Add an alignment usable as ``evaluate_model(..., align=name)`` and ``--align name``."""
    ALIGNMENTS[str(name)] = fn


def align(name: str, pred, true, dataset=None):
    """Apply a registered alignment."""
    if name not in ALIGNMENTS:
        raise ParameterError(f"align = {name!r} is unknown; allowed: {sorted(ALIGNMENTS)}")
    return ALIGNMENTS[name](pred, true, dataset)


def _check(pred, true):
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(true, dtype=np.float64)
    if p.shape != t.shape or p.ndim != 3 or p.shape[2] != 3:
        raise ParameterError(f"pred and true must both be (n_frames, n_joints, 3), got {p.shape} and {t.shape}")
    return p, t


def pose_metrics(pred_m, true_m, joints="all") -> dict:
    """Errors of ``pred_m`` against ``true_m`` on a joint subset, in cm.

    Parameters
    ----------
    pred_m, true_m : array_like
        ``(n_frames, 25, 3)`` metres.
    joints : str or sequence of int
        ``"all"``, ``"17"``, ``"19"`` or indices.

    Returns
    -------
    dict
        ``mae_cm`` {x, y, z}, ``mae_cm_mean``, ``mpjpe_cm``,
        ``per_joint_mae_cm`` ``(n_sel, 3)``, ``per_joint_euclid_cm``
        ``(n_sel,)``, ``joints`` (indices), ``euclid_cm`` ``(n_frames, n_sel)``,
        ``pck_cm`` {"5", "10"}: percent of joints within that Euclidean error.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.zeros((2, 25, 3)); p = t.copy()
    >>> p[:, :, 0] = 0.03; p[:, :, 2] = -0.04      # 3 cm in x, 4 cm in z: 5 cm Euclidean
    >>> m = pose_metrics(p, t, "17")
    >>> {k: round(v, 6) for k, v in m["mae_cm"].items()}, round(m["mpjpe_cm"], 6)
    ({'x': 3.0, 'y': 0.0, 'z': 4.0}, 5.0)
    """
    p, t = _check(pred_m, true_m)
    idx = list(subset_indices(joints))
    if p.shape[1] != N_JOINTS:
        raise ParameterError(f"expected {N_JOINTS} joints, got {p.shape[1]}")
    err = (p[:, idx] - t[:, idx]) * 100.0
    if err.shape[0] == 0:
        raise ParameterError("no frames to evaluate")
    abs_err = np.abs(err)
    euclid = np.sqrt((err ** 2).sum(axis=-1))
    mae_axis = abs_err.mean(axis=(0, 1))
    return {
        "mae_cm": {a: float(mae_axis[i]) for i, a in enumerate(AXES)},
        "mae_cm_mean": float(mae_axis.mean()),
        "mpjpe_cm": float(euclid.mean()),
        "per_joint_mae_cm": abs_err.mean(axis=0),
        "per_joint_euclid_cm": euclid.mean(axis=0),
        "joints": idx,
        "euclid_cm": euclid,
        "pck_cm": {f"{t:g}": float(100.0 * (euclid < t).mean()) for t in PCK_THRESHOLDS_CM},
    }


def snap_to_grid(joints_m, step_m: float) -> np.ndarray:
    """Every coordinate rounded to the nearest multiple of ``step_m`` (the lattice of mmPose-NLP's voxel centres).

    Examples
    --------
    >>> snap_to_grid([[[0.024, -0.026, 0.101]]], 0.05).round(6).tolist()
    [[[0.0, -0.05, 0.1]]]
    """
    if not step_m > 0:
        raise ParameterError(f"step_m = {step_m!r} must be > 0")
    return np.round(np.asarray(joints_m, np.float64) / step_m) * step_m


def _short(m: dict) -> dict:
    return {"mae_cm": m["mae_cm"], "mae_cm_mean": m["mae_cm_mean"], "mpjpe_cm": m["mpjpe_cm"], "pck_cm": m["pck_cm"]}


def grid_scores(pred_m, true_m, step_m: float, joints="17", dataset=None) -> dict:
    """17-joint scores raw and snapped to the ``step_m`` lattice, each unaligned and centroid-aligned.

    Snapping is done in the data's own frame (where the true joints are
    lattice points), before any alignment.
    """
    out = {"step_m": float(step_m), "joints": str(joints)}
    for name, p in (("raw", np.asarray(pred_m, np.float64)), ("snapped", snap_to_grid(pred_m, step_m))):
        out[name] = {a: _short(pose_metrics(*align(a, p, np.asarray(true_m, np.float64), dataset), joints))
                     for a in ("none", "centroid")}
    return out


def evaluate_predictions(pred_m, true_m, baseline_m, *, align_name: str = "none", dataset=None) -> tuple:
    """Metrics of a model and of the baseline on 25 and 17 joints.

    Returns
    -------
    summary : dict
        JSON-ready: ``n_frames``, ``mae_cm``, ``mae_cm_mean``, ``mpjpe_cm``
        (25 joints), ``mae_cm_17``, ``mae_cm_17_mean``, ``mpjpe_cm_17``,
        ``mae_cm_19``, ``mae_cm_19_mean`` (MARS's 19 joints),
        the same with a ``baseline_`` prefix, ``per_joint`` (by name: MAE
        per axis, Euclidean error, baseline Euclidean error), ``align``.
    arrays : dict
        ``pred_m``, ``true_m``, ``baseline_m`` (aligned), ``euclid_cm``,
        ``baseline_euclid_cm`` (``(n_frames, 25)``), for figures.
    """
    pred, true = align(align_name, np.asarray(pred_m, np.float64), np.asarray(true_m, np.float64), dataset)
    base, true_b = align(align_name, np.asarray(baseline_m, np.float64), np.asarray(true_m, np.float64), dataset)
    m25, m17 = pose_metrics(pred, true, "all"), pose_metrics(pred, true, "17")
    m19 = pose_metrics(pred, true, "19")
    b25, b17 = pose_metrics(base, true_b, "all"), pose_metrics(base, true_b, "17")
    per_joint = {}
    for j, name in enumerate(JOINT_NAMES):
        per_joint[name] = {
            "mae_cm": {a: float(m25["per_joint_mae_cm"][j, i]) for i, a in enumerate(AXES)},
            "euclid_cm": float(m25["per_joint_euclid_cm"][j]),
            "baseline_euclid_cm": float(b25["per_joint_euclid_cm"][j]),
            "in_17": j in JOINTS_17,
        }
    summary = {
        "n_frames": int(pred.shape[0]),
        "align": align_name,
        "mae_cm": m25["mae_cm"],
        "mae_cm_mean": m25["mae_cm_mean"],
        "mpjpe_cm": m25["mpjpe_cm"],
        "mae_cm_17": m17["mae_cm"],
        "mae_cm_17_mean": m17["mae_cm_mean"],
        "mpjpe_cm_17": m17["mpjpe_cm"],
        "mae_cm_19": m19["mae_cm"],
        "mae_cm_19_mean": m19["mae_cm_mean"],
        "baseline_mae_cm": b25["mae_cm"],
        "baseline_mae_cm_mean": b25["mae_cm_mean"],
        "baseline_mpjpe_cm": b25["mpjpe_cm"],
        "baseline_mae_cm_17": b17["mae_cm"],
        "baseline_mae_cm_17_mean": b17["mae_cm_mean"],
        "baseline_mpjpe_cm_17": b17["mpjpe_cm"],
        "beats_baseline_every_axis_17": all(m17["mae_cm"][a] < b17["mae_cm"][a] for a in AXES),
        "pck_cm": m25["pck_cm"],
        "baseline_pck_cm": b25["pck_cm"],
        "pck_cm_17": m17["pck_cm"],
        "baseline_pck_cm_17": b17["pck_cm"],
        "per_joint": per_joint,
    }
    arrays = {
        "pred_m": pred, "true_m": true, "baseline_m": base,
        "euclid_cm": m25["euclid_cm"], "baseline_euclid_cm": b25["euclid_cm"],
        "per_joint_mae_cm": m25["per_joint_mae_cm"],
    }
    return summary, arrays


def evaluate_model(model, dataset, *, align_name: str = "none", batch_size: int = 512) -> tuple:
    """Run a :class:`pose.checkpoint.PoseModel` on ``dataset`` and score it.

    Returns ``(summary, arrays)`` as :func:`evaluate_predictions`, with
    ``model``, ``data`` and the encoder's clipping counts added to the summary.
    A temporal model predicts every frame from its causal window
    (:mod:`pose.data.windows`); the summary's ``window`` says how many runs
    the data had and how many frames had a window padded with the run's
    earliest frame.
    """
    inputs = model.encode(dataset)
    stats = dict(getattr(model.encoder, "last_stats", {}) or {})
    windows = model.windows_for(dataset)  # None for single-frame models
    pred = model.predict_inputs(inputs, batch_size, windows)
    summary, arrays = evaluate_predictions(pred, dataset.joints_m, model.baseline(len(dataset)),
                                           align_name=align_name, dataset=dataset)
    step = (dataset.meta or {}).get("joint_grid_m")
    if step:
        summary["grid"] = {"model": grid_scores(pred, dataset.joints_m, float(step), dataset=dataset),
                           "baseline": grid_scores(model.baseline(len(dataset)), dataset.joints_m, float(step),
                                                   dataset=dataset)}
    if windows is not None:
        summary["window"] = {"frames": int(windows.shape[1]), "padding": "earliest frame of the run repeated",
                             "runs": int(np.sum(windows[:, 0] == np.arange(len(dataset)))),
                             "padded_frames": int(np.sum(windows[:, 0] == windows[:, min(1, windows.shape[1] - 1)])
                                                  if windows.shape[1] > 1 else 0)}
    summary = {"model": model.kind, "data": dataset.name, **summary,
               "encoder_clipped": stats.get("n_clipped", {}), "encoder_points": stats.get("n_points", 0),
               "encoder_dropped_points": stats.get("n_dropped", 0)}
    return summary, arrays


def rounded(obj, digits: int = 3):
    """``obj`` with every float rounded to ``digits`` decimals (3: 0.01 mm for values in cm), for JSON output."""
    if isinstance(obj, float):
        return round(obj, digits)
    if isinstance(obj, dict):
        return {k: rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [rounded(v, digits) for v in obj]
    return obj
