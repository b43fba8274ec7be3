"""Figures of an evaluation, as PNG (matplotlib, Agg): the mm-Pose paper's kinds of plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .skeleton import BONES, JOINT_NAMES, JOINTS_17

__all__ = ["write_figures", "plot_loss_curves", "plot_mae_per_joint", "plot_skeletons",
           "plot_euclid_vs_baseline", "plot_error_cdf"]


def _savefig(fig, path) -> None:
    """``fig.savefig(path)`` through :func:`fmcw.atomicio.atomic_path` (no half-written figure)."""
    from fmcw.atomicio import atomic_path

    try:
        with atomic_path(path, what="figure") as tmp:
            fig.savefig(tmp, dpi=110)
    finally:
        _plt().close(fig)


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def plot_loss_curves(history: dict, path) -> Path | None:
    """Training and validation loss per epoch (standardised MSE)."""
    tr = history.get("train_loss") or []
    if len(tr) == 0:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    epochs = np.arange(1, len(tr) + 1)
    ax.plot(epochs, tr, label="train")
    va = history.get("val_loss") or []
    if len(va):
        ax.plot(epochs[: len(va)], va, label="validation")
        best = int(np.argmin(va))
        ax.axvline(best + 1, color="grey", ls=":", label=f"best epoch {best + 1}")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (standardised joints)")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("Loss curves")
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)
    return Path(path)


def plot_mae_per_joint(per_joint_mae_cm, path, title="MAE per joint") -> Path:
    """Grouped bars: MAE in x (lateral), y (depth), z (up) for each of the 25 joints."""
    plt = _plt()
    m = np.asarray(per_joint_mae_cm)
    fig, ax = plt.subplots(figsize=(11, 4))
    pos = np.arange(m.shape[0])
    for i, (a, lab) in enumerate((("x", "x (lateral)"), ("y", "y (depth)"), ("z", "z (up)"))):
        ax.bar(pos + (i - 1) * 0.27, m[:, i], width=0.27, label=lab)
    ax.set_xticks(pos)
    ax.set_xticklabels([n + ("" if j in JOINTS_17 else "*") for j, n in enumerate(JOINT_NAMES)], rotation=70, fontsize=8)
    ax.set_ylabel("MAE (cm)")
    ax.set_title(title + "  (* = not among the paper's 17 joints)")
    ax.legend()
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)
    return Path(path)


def plot_skeletons(pred_m, true_m, path, frames=None, n=4, *, clouds=None, clouds_r2=None, title=None) -> Path:
    """Predicted (red) and ground-truth (black; ``true_m=None``: none) skeletons, front (x–z) and side (y–z) views.

    Parameters
    ----------
    pred_m, true_m : array (n_frames, 25, 3)
        World metres (x right, y depth, z up).
    path : path-like
        PNG to write.
    frames : sequence of int, optional
        Frames to draw (default ``n`` spread over the sequence).
    clouds, clouds_r2 : Clouds, optional
        R-1's and R-2's points of the same frames (:class:`pose.data.dataset.Clouds`, world axes), drawn under
        the skeletons: what the network saw.
    title : str, optional
        The figure's title, e.g. the dataset and its split.
    """
    plt = _plt()
    pred = np.asarray(pred_m)
    true = None if true_m is None else np.asarray(true_m)
    if frames is None:
        frames = np.linspace(0, pred.shape[0] - 1, min(n, pred.shape[0])).astype(int)
    frames = list(frames)
    radars = [(name, c, style) for name, c, style in
              (("R-1 points", clouds, dict(marker="o", color="tab:blue")),
               ("R-2 points", clouds_r2, dict(marker="^", color="tab:green"))) if c is not None]
    fig, axes = plt.subplots(2, max(1, len(frames)), figsize=(3.2 * max(1, len(frames)), 7.2), squeeze=False,
                             layout="constrained")
    for c, f in enumerate(frames):
        for r, (a, b, lab) in enumerate(((0, 2, "x (m, right)"), (1, 2, "y (m, depth)"))):
            ax = axes[r, c]
            for name, cl, style in radars:
                pts = cl.frame(int(f))
                ax.scatter(pts[:, a], pts[:, b], s=9, alpha=0.6, lw=0, label=f"{name}", zorder=1, **style)
            shown = ((pred[f], "tab:red", "predicted"),) if true is None else \
                ((true[f], "k", "ground truth"), (pred[f], "tab:red", "predicted"))
            for sk, col, name in shown:
                for i, j in BONES:
                    ax.plot([sk[i, a], sk[j, a]], [sk[i, b], sk[j, b]], color=col, lw=1.5, zorder=3)
                ax.plot(sk[:, a], sk[:, b], "o", color=col, ms=2.5, label=name, zorder=3)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(lab)
            ax.grid(True, alpha=0.3)
            if c == 0:
                ax.set_ylabel("z (m, up)")
            counts = ", ".join(f"{name.split()[0]} {len(cl.frame(int(f)))}" for name, cl, _s in radars)
            view = "front" if r == 0 else "side"
            ax.set_title(f"frame {f} ({view})" + (f"\n{counts} points" if counts else ""), fontsize=9)
    if frames:
        handles, labels = axes[0, 0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=8, markerscale=1.5)
    if title:
        fig.suptitle(title, fontsize=10)
    _savefig(fig, path)
    plt.close(fig)
    return Path(path)


def plot_euclid_vs_baseline(euclid_joint_cm, baseline_joint_cm, path) -> Path:
    """Mean Euclidean error per joint, model against the mean-pose baseline."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 4))
    pos = np.arange(len(JOINT_NAMES))
    ax.bar(pos - 0.2, euclid_joint_cm, width=0.4, label="model")
    ax.bar(pos + 0.2, baseline_joint_cm, width=0.4, label="mean-pose baseline")
    ax.set_xticks(pos)
    ax.set_xticklabels(JOINT_NAMES, rotation=70, fontsize=8)
    ax.set_ylabel("mean Euclidean error (cm)")
    ax.set_title("Euclidean error per joint")
    ax.legend()
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)
    return Path(path)


def plot_error_cdf(euclid_cm, baseline_euclid_cm, path) -> Path:
    """Empirical CDF of per-joint Euclidean errors (17 joints), model and baseline."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 4))
    for e, lab in ((euclid_cm, "model"), (baseline_euclid_cm, "mean-pose baseline")):
        v = np.sort(np.asarray(e)[:, list(JOINTS_17)].ravel())
        ax.plot(v, np.arange(1, v.size + 1) / v.size, label=lab)
    ax.set_xlabel("Euclidean error (cm), 17 joints")
    ax.set_ylabel("fraction of joints")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title("CDF of errors")
    fig.tight_layout()
    _savefig(fig, path)
    plt.close(fig)
    return Path(path)


def write_figures(folder, summary: dict, arrays: dict, history: dict | None = None, n_skeletons: int = 4) -> list:
    """Write every figure into ``folder``; return the paths written."""
    from fmcw.atomicio import OutputError

    out = Path(folder)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"--figures {out}: cannot create the folder: {exc.strerror or exc}") from None
    paths = []
    if history:
        p = plot_loss_curves(history, out / "loss_curves.png")
        if p is not None:
            paths.append(p)
    paths.append(plot_mae_per_joint(arrays["per_joint_mae_cm"], out / "mae_per_joint.png"))
    n = len(arrays["pred_m"])
    paths.append(plot_skeletons(arrays["pred_m"], arrays["true_m"], out / "skeletons.png", n=n_skeletons,
                                title=f"{summary.get('data') or 'unnamed data'}: predicted and true skeletons, "
                                      f"{min(n_skeletons, n)} of {n} frames"))
    e = arrays["euclid_cm"].mean(axis=0)
    b = arrays["baseline_euclid_cm"].mean(axis=0)
    paths.append(plot_euclid_vs_baseline(e, b, out / "euclid_vs_baseline.png"))
    paths.append(plot_error_cdf(arrays["euclid_cm"], arrays["baseline_euclid_cm"], out / "error_cdf.png"))
    return paths
