"""``fmcw pose train | evaluate | predict | compress``.

Thin: parses arguments and calls :mod:`pose.data`, :mod:`pose.train`,
:mod:`pose.evaluate`. torch is imported inside the handlers only.
"""

from __future__ import annotations

import inspect
import json
import sys

from fmcw.pointcloud import DEFAULT_POWER_FIELD, POWER_FIELDS

from .arguments import int_list, place, str_list

__all__ = ["register"]

_MODELS = ("mmpose", "mars", "mean", "temporal", "points")
_PRESETS = ("paper",)
#: ``--preset paper``: the mm-Pose paper's network, input and training. Adam and the MSE loss are the paper's;
#: its batch size and epoch count were not found in the text available here, so the toolkit's are kept
#: (batch 64, 30 epochs) and early stopping is off (patience = epochs), as a fixed-epoch Keras fit.
_PAPER = {"model": "mmpose", "order": "depth", "third": "power", "target_scaling": "unit", "batch_size": 64,
          "lr": 1e-3, "weight_decay": 0.0, "epochs": 30, "optimizer": "adam", "schedule": "constant",
          "bone_weight": 0.0}
_ORDERS = ("depth", "power", "grid")
_THIRDS = ("power", "constant", "density", "cross")
_SPLIT_CHOICES = ("time", "subject", "sequence")
_TRAIN_EXAMPLE = """example:
  fmcw pose train --data mmpose-nlp --parts fit -o nlp.pt
  fmcw pose evaluate nlp.pt --data mmpose-nlp --parts holdout --align centroid
  fmcw pose train --data mmpose-nlp --parts fit --window 10 -o nlp_p10.pt
  (the default point-set model over 10 frames: the most accurate measured, pose/RESULTS_NLP.md)
"""


def _add_data_args(p):
    p.add_argument("--data", required=True,
                   help="dataset: mars, sim, mmpose-nlp, NAME:PATH, or a path (MARS-layout folder, .npz recording "
                        "or folder of them, folder holding Data_Tr.mat/Data_Test.mat)")
    p.add_argument("--subjects", default=None, help="comma-separated subject ids, e.g. 1,3 (default all)")
    p.add_argument("--parts", default=None,
                   help="comma-separated named parts: MARS file splits (validate,test), sim parts (train,test), "
                        "recording file stems, mmpose-nlp train,test (the files) or fit,holdout (Data_Tr.mat "
                        "without / only its held-out sequences) (default all)")
    p.add_argument("--variant", default=None, choices=("woutlier", "wooutlier"),
                   help="MARS: outliers kept (woutlier, default) or removed")
    p.add_argument("--power-field", default=None, choices=POWER_FIELDS,
                   help=f"recordings: point field used as power (default {DEFAULT_POWER_FIELD})")
    p.add_argument("--tolerance-s", type=float, default=None,
                   help="recordings: radar/skeleton association tolerance in seconds (default 0.05)")
    p.add_argument("--drop-clipped", action="store_true",
                   help="mmpose-nlp: leave out rows with a joint clipped at the voxel grid's edge")
    p.add_argument("--skeletons", default=None, metavar="SK",
                   help="points:OUT.parquet (an fmcw archive table): skeleton NPZ joined with it by timestamp")
    p.add_argument("--sim-place", default=None, metavar="X,Y",
                   help="sim: every person on this one mark in metres (SimSpec.fixed_place_m), e.g. 0,3; "
                        "default: a place drawn per sequence")
    p.add_argument("--strict-data", action="store_true",
                   help="refuse a registry dataset whose files differ from the registry's checksums "
                        "(default: warn)")


def _add_split_args(p):
    p.add_argument("--split", default=None, choices=_SPLIT_CHOICES,
                   help="how the validation set (for early stopping) is held out of the data: time blocks "
                        "of every subject, whole subjects, or whole sequences drawn with --seed (default: the "
                        "dataset's own, sequence for mmpose-nlp, else time)")
    p.add_argument("--val-fraction", type=float, default=0.15,
                   help="time or sequence split: fraction held out (default 0.15)")
    p.add_argument("--val-subjects", default=None, help="subject split: held-out subjects (default the last)")


def _add_compute_args(p):
    """``--seed``, ``--threads``, ``--device`` (``p``: a parser or an argument group)."""
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the initial weights, batch order, augmentation and the validation draw "
                        "(default 0; the same seed, data and options give the same model on the same machine)")
    _add_device_args(p)


def _add_device_args(p):
    from .device import DEVICES, available_cores

    p.add_argument("--threads", type=int, default=None, metavar="N",
                   help=f"torch CPU threads (default: every core this process may use, {available_cores()} here)")
    p.add_argument("--device", default="auto", choices=DEVICES,
                   help="where torch runs: auto (a CUDA GPU when torch sees one, else the CPU; default), cpu, cuda")


def _add_output_args(p):
    p.add_argument("-o", "--output", required=True, help="model file to write (.pt)")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout instead of the text line")
    p.add_argument("--quiet", action="store_true", help="no per-epoch log and no progress bar")


def _threads(args) -> int:
    """``--threads``, or every available core when it is not given (a bad count exits 2)."""
    from .device import available_cores
    from .errors import ParameterError

    if args.threads is None:
        return available_cores()
    if args.threads < 1:
        raise ParameterError(f"--threads {args.threads} must be >= 1")
    return int(args.threads)


def _model_on_device(args, model):
    """``model`` moved to ``--device`` with torch set to ``--threads`` threads."""
    import torch

    from .device import resolve_device

    torch.set_num_threads(_threads(args))
    return model.to(resolve_device(args.device))


def _train_val(args, ds):
    """``(how, train, val)``: ``ds`` split as ``--split``, ``--val-fraction``, ``--val-subjects``, ``--seed`` say."""
    from .data import split

    how = args.split or ds.meta.get("default_split", "time")
    keep, hold = split(ds, how, fraction=args.val_fraction, holdout_subjects=int_list(args.val_subjects, "--val-subjects"),
                       seed=args.seed)
    return how, ds.take(keep, name=f"{ds.name} [train]"), ds.take(hold, name=f"{ds.name} [val]")


def _loader_for(spec):
    """The loader function ``load_dataset`` would use for ``spec`` (None when it will refuse ``spec``)."""
    from .data import get_loader, resolve_dataset
    from .errors import DatasetError

    try:
        name, _ = resolve_dataset(spec)
    except DatasetError:  # load_dataset says why
        return None
    return get_loader(name)


def _load(args):
    from .data import load_dataset

    options = {"variant": args.variant, "power_field": args.power_field, "tolerance_s": args.tolerance_s,
               "drop_clipped": True if getattr(args, "drop_clipped", False) else None,
               "fixed_place_m": place(getattr(args, "sim_place", None)),
               "skeletons": getattr(args, "skeletons", None)}
    options = {k: v for k, v in options.items() if v is not None}
    loader = _loader_for(args.data)
    if loader is not None and options:
        accepted = inspect.signature(loader).parameters
        if not any(p.kind == p.VAR_KEYWORD for p in accepted.values()):
            options = {k: v for k, v in options.items() if k in accepted}
    from fmcw.datasets import strict_data

    with strict_data(getattr(args, "strict_data", False)):
        return load_dataset(args.data, subjects=int_list(args.subjects), parts=str_list(args.parts), **options)


def register(sub) -> None:
    parser = sub.add_parser("pose", help="pose estimation: train, evaluate, predict")
    psub = parser.add_subparsers(dest="pose_command", metavar="ACTION")
    psub.required = True

    import argparse

    p = psub.add_parser("train", help="train a model on a dataset",
                        formatter_class=argparse.RawDescriptionHelpFormatter,
                        description="Train a pose model on a dataset; validation frames held out of it choose the "
                                    "kept epoch and stop training early.",
                        epilog=_TRAIN_EXAMPLE)
    data, model, training, output = (p.add_argument_group(t) for t in ("data", "model", "training", "output"))
    _add_data_args(data)
    _add_split_args(data)
    model.add_argument("--model", default=None, choices=_MODELS,
                   help="network (default points: the point-set model, the most accurate measured; mmpose: the "
                        "paper's forked CNN; temporal: its causal multi-frame form over --window frames)")
    model.add_argument("--window", type=int, default=None,
                   help="temporal and point-set models: frames per window, the newest and the ones before it "
                        "(default 10 for temporal, 1 for points)")
    model.add_argument("--pool", type=int, default=None,
                   help="temporal model: max pooling of the branches' feature maps before the frame layer "
                        "(1: none; default 2)")
    model.add_argument("--newest-features", type=int, default=None, metavar="N",
                   help="temporal model: the newest frame's own dense path of N units to the head, around the "
                        "frame and temporal layers (0: none; default 0)")
    model.add_argument("--chunk-frames", type=int, default=None, metavar="N",
                   help="temporal model: each training batch is made of runs of N consecutive frames, so a "
                        "frame's features serve every window that holds it (smaller: more varied batches, "
                        "slower epochs; default 4)")
    model.add_argument("--temporal", default=None, choices=("conv", "gru"),
                   help="temporal model: window-wide causal temporal convolution or a GRU (default conv)")
    model.add_argument("--max-points", type=int, default=None, metavar="N",
                       help="point-set model: points kept a frame, evenly spaced when there are more (default 64)")
    model.add_argument("--dropout", type=float, default=None, metavar="P",
                       help="point-set model: dropout of its dense layers (default 0.1)")
    model.add_argument("--targets", default=None, choices=("absolute", "root"),
                       help="point-set model: predict every joint's position, or the root joint's (SpineBase) and "
                            "the other joints' offsets from it (default absolute)")
    model.add_argument("--preset", default=None, choices=_PRESETS,
                   help="paper: the mm-Pose paper's network and input (mmpose, depth order, power channel, "
                        "targets scaled to [0, 1] per axis, Adam 1e-3 on MSE, batch 64, 30 epochs, no early "
                        "stopping); --epochs may still be given, conflicting options are refused")
    model.add_argument("--order", default=None, choices=_ORDERS,
                   help="mm-Pose point order in the image (default grid: best on MARS, see pose/RESULTS.md)")
    model.add_argument("--third", default=None, choices=_THIRDS,
                   help="mm-Pose image third channel: power (paper), constant, density (points per cell) or "
                        "cross (the other plane's coordinate); for data without power (default power)")
    training.add_argument("--epochs", type=int, default=None, help="most epochs (default 100 for --model points, which early "
                          "stopping ends first; 30 for the others)")
    training.add_argument("--augment-shift-m", type=float, default=0.0,
                   help="translation augmentation: move each training frame by up to this many metres in x and "
                        "y, anew every epoch (default 0: off)")
    training.add_argument("--augment-rotate-deg", type=float, default=None, metavar="DEG",
                          help="point-set model: turn each training frame's points and skeleton about the vertical "
                               "by up to DEG degrees, anew every batch (default 0: off)")
    training.add_argument("--augment-mirror", action="store_true",
                          help="point-set model: mirror half the training frames left to right, joints swapped")
    training.add_argument("--augment-drop", type=float, default=None, metavar="P",
                          help="point-set model: drop each training point with probability P, anew every batch "
                               "(default 0: off)")
    training.add_argument("--augment-scale", type=float, default=None, metavar="A",
                          help="point-set model: scale each training frame's points and skeleton together about "
                               "the training box's centre by a factor in [1-A, 1+A], anew every batch (default 0: off)")
    training.add_argument("--augment-drop-r2", type=float, default=None, metavar="P",
                          help="point-set model: with probability P a training frame loses all its R-2 points, as "
                               "for a person outside R-2's field of view (default 0: off)")
    training.add_argument("--bone-weight", type=float, default=None, metavar="W",
                          help="add W times the mean squared bone-length error (in 10 cm units) to the training loss "
                               "(default 0: off)")
    training.add_argument("--optimizer", default=None, choices=("adam", "adamw"),
                          help="adam (weight decay as an L2 gradient term) or adamw (decoupled; default adam)")
    training.add_argument("--schedule", default=None, choices=("constant", "plateau"),
                          help="learning rate: constant, or halved after 2 epochs without a better validation "
                               "loss (default constant; plateau for --model points); neither depends on --epochs")
    training.add_argument("--batch-size", type=int, default=None, help="training frames per batch (default 64)")
    training.add_argument("--lr", type=float, default=None, help="Adam learning rate (default 1e-3)")
    training.add_argument("--weight-decay", type=float, default=None, help="Adam L2 penalty (default 0)")
    training.add_argument("--patience", type=int, default=None,
                          help="early stopping patience in epochs (default 6; 10 for --model points)")
    training.add_argument("--max-minutes", type=float, default=None, metavar="MIN",
                          help="wall-clock budget in minutes, checked between batches; a part of an epoch is "
                               "discarded, so `--epochs` = the epochs it ran gives the same model (default: none)")
    _add_compute_args(training)
    _add_output_args(output)
    p.set_defaults(func=_train)

    p = psub.add_parser("evaluate", help="score a model on a dataset (MAE per axis and joint, baseline)")
    p.add_argument("model", help="model file (.pt)")
    _add_data_args(p)
    from .evaluate import ALIGNMENTS

    p.add_argument("--align", default="none", choices=sorted(ALIGNMENTS),
                   help="alignment before scoring (default none: absolute positions)")
    p.add_argument("--figures", default=None, help="folder for PNG figures (one that holds files already needs "
                                                     "--overwrite)")
    from fmcw.cli.options import add_overwrite_option

    add_overwrite_option(p, "--figures")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--per-joint", action="store_true", help="also print the per-joint table")
    _add_device_args(p)
    p.set_defaults(func=_evaluate)

    p = psub.add_parser("compress", help="low-rank mm-Pose or temporal model for faster CPU inference (calibrated, optionally "
                                          "fine-tuned on training data)")
    p.add_argument("model", help="trained full-rank mm-Pose or temporal model file (.pt)")
    _add_data_args(p)
    p.add_argument("--dense-rank", type=int, default=64, help="rank of the first dense layer (the temporal model: its frame layer and newest-frame path; 0: keep; default 64)")
    p.add_argument("--conv-ranks", default="0,0,16",
                   help="per-convolution ranks of each branch, 0 = keep (default 0,0,16)")
    p.add_argument("--calibration-frames", type=int, default=1024,
                   help="training frames (evenly spaced) whose layer responses set the factors (default 1024)")
    p.add_argument("--epochs", type=int, default=0, help="fine-tuning epochs after compression (default 0)")
    p.add_argument("--lr", type=float, default=1e-4, help="fine-tuning Adam learning rate (default 1e-4)")
    _add_split_args(p)
    _add_compute_args(p)
    _add_output_args(p)
    p.set_defaults(func=_compress)

    p = psub.add_parser("predict", help="skeletons from point clouds (NPZ from fmcw process / save_npz)")
    p.add_argument("model", help="model file (.pt)")
    p.add_argument("points", help="point-cloud NPZ (fmcw.pointcloud.save_npz layout; r2_* arrays for R-2)")
    p.add_argument("-o", "--output", required=True, help="NPZ to write: joints_m (n, 25, 3), frame_index, timestamp_s")
    p.add_argument("--power-field", default=None, choices=POWER_FIELDS,
                   help="point field used as power (default: the one the model was trained with, else "
                        f"{DEFAULT_POWER_FIELD})")
    p.add_argument("--force", action="store_true",
                   help="predict even when the clouds were made differently from the model's training clouds "
                        "(peak grouping, clutter removal, mounting, power field) or do not say how: a warning "
                        "instead of the refusal")
    p.add_argument("--r2", default=None, metavar="R2_POINTS.npz",
                   help="R-2 (elevation radar) clouds in a second NPZ, e.g. its `fmcw process` output in world axes")
    p.add_argument("--tolerance-s", type=float, default=0.05, help="R-1/R-2 frame association tolerance")
    p.add_argument("--truth", default=None, metavar="SKELETON.npz",
                   help="ground truth by frame index (`joints` (n_frames, 25, 3), e.g. fmcw simulate's "
                        "skeleton.npz): print the errors of the prediction")
    p.add_argument("--figure", default=None, metavar="FIG.png", help="draw a few predicted (and true) skeletons")
    p.add_argument("--tracks", default=None, metavar="TRACKS.npz",
                   help="fmcw track's tracks of POINTS: one skeleton per track and frame, keyed by track id "
                        "(pose.people); each person is predicted where the training people stood and moved back "
                        "to their track")
    p.add_argument("--absolute", action="store_true",
                   help="with --tracks: predict each person's points where they were measured, without moving "
                        "them to where the training people stood")
    from fmcw.cli.options import add_limit_options

    add_limit_options(p, ("max_points", "max_frames", "max_array_bytes", "max_model_parameters"))
    _add_device_args(p)
    p.set_defaults(func=_predict)


#: Options of ``pose train`` that only the temporal model reads (TrainConfig fields; unset: its defaults).
_TEMPORAL_OPTIONS = ("window", "pool", "temporal", "newest_features", "chunk_frames")
#: Options of ``pose train`` that only the point-set model reads (``--window`` and ``--chunk-frames`` too).
_POINT_OPTIONS = ("max_points", "augment_rotate_deg", "augment_mirror", "augment_drop", "augment_scale",
                  "augment_drop_r2", "targets", "dropout")
#: Options that the temporal and the point-set models share.
_WINDOW_OPTIONS = ("window", "chunk_frames")


def _train_settings(args) -> dict:
    """TrainConfig fields from the options, ``--preset`` applied (a conflicting explicit option is an error).

    Only what the options and the preset set: :class:`pose.train.TrainConfig` fills the rest with its
    defaults, the model's own among them (:data:`pose.train.MODEL_DEFAULTS`).
    """
    from .errors import ParameterError
    from .train import DEFAULT_MODEL

    given = {"model": args.model, "order": args.order, "third": args.third, "batch_size": args.batch_size,
             "lr": args.lr, "weight_decay": args.weight_decay, "epochs": args.epochs, "patience": args.patience,
             "optimizer": args.optimizer, "schedule": args.schedule, "bone_weight": args.bone_weight}
    out = {}
    if args.preset == "paper":
        for key, value in _PAPER.items():
            if key != "epochs" and given.get(key) is not None and given[key] != value:
                raise ParameterError(f"--{key.replace('_', '-')} {given[key]} conflicts with --preset paper, "
                                     f"which fixes it to {value}")
        out.update(_PAPER)
        epochs = given["epochs"] if given["epochs"] is not None else out["epochs"]
        out["patience"] = max(1, int(epochs))  # a fixed number of epochs, as the paper trains
    out.update({k: v for k, v in given.items() if v is not None})
    model = out.setdefault("model", DEFAULT_MODEL)
    for key in dict.fromkeys(_TEMPORAL_OPTIONS + _POINT_OPTIONS):  # a model's own options: refused for another
        value = getattr(args, key)
        if value is not None and value is not False:
            models = ("temporal", "points") if key in _WINDOW_OPTIONS else \
                ("temporal",) if key in _TEMPORAL_OPTIONS else ("points",)
            if model not in models:
                raise ParameterError(f"--{key.replace('_', '-')} applies to --model {' or '.join(models)} only; "
                                     f"this trains {model!r}")
            out[key] = value
    if args.preset == "paper" and args.augment_shift_m:
        raise ParameterError("--augment-shift-m conflicts with --preset paper (the paper does not augment)")
    return out


def _train(args) -> int:
    from fmcw.atomicio import check_output_path

    from .checkpoint import save_checkpoint
    from .device import resolve_device
    from .train import TrainConfig, train_model

    check_output_path(args.output, what="-o")  # before training, not after
    settings = _train_settings(args)
    args.model = settings["model"]
    ds = _load(args)
    how, train, val = _train_val(args, ds)
    cfg = TrainConfig(**settings, seed=args.seed, threads=_threads(args), device=resolve_device(args.device),
                      max_minutes=args.max_minutes, progress=not args.quiet, augment_shift_m=args.augment_shift_m)
    log = None if (args.quiet or args.json) else (lambda line: print(line, file=sys.stderr, flush=True))
    if log:
        log(f"{ds.name}: {len(train)} training frames, {len(val)} validation frames ({how} split); "
            f"{cfg.model} on {cfg.device}, {cfg.threads} thread(s), at most {cfg.epochs} epochs"
            + (f" or {cfg.max_minutes:g} min" if cfg.max_minutes is not None else ""))
    model = train_model(train, val, cfg, log=log)
    model.info["data"] = {"spec": str(args.data), "subjects": int_list(args.subjects),
                          "parts": str_list(args.parts), "variant": args.variant, "split": how,
                          "drop_clipped": bool(args.drop_clipped)}
    model.info["preset"] = args.preset
    save_checkpoint(args.output, model)
    result = _train_summary(args.output, model, len(train), len(val))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        mae = result["best_val_mae_cm"]
        print(f"wrote {args.output}: {args.model}, {result['epochs_run']} epochs (best {result['best_epoch']}), "
              f"validation MAE of the kept epoch {'n/a' if mae is None else f'{mae:.2f}'} cm, "
              f"{result['train_s']:.0f} s" + ("; stopped on the time budget" if result["stopped_on_budget"] else ""))
    return 0


def _train_summary(output, model, n_train: int, n_val: int) -> dict:
    """What ``pose train`` reports: the kept epoch (1-based) and its validation MAE, from the model's own record."""
    import math

    info = model.info
    mae = info.get("best_val_mae_cm")
    return {"output": str(output), "model": model.kind, "n_train": n_train, "n_val": n_val,
            "epochs_run": info.get("epochs_run"), "best_epoch": info.get("best_epoch"),
            "best_val_mae_cm": None if mae is None or not math.isfinite(mae) else round(float(mae), 3),
            "stopped_early": bool(info.get("stopped_early")), "stopped_on_budget": bool(info.get("stopped_on_budget")),
            "train_s": info.get("train_s")}


def _format_eval(s: dict, per_joint: bool) -> str:
    """The short table of ``pose evaluate``: per axis, mean, MPJPE and PCK of the model and the mean pose."""
    def row(label, mae, mean, mpjpe, pck):
        cells = "".join(f"{mae[a]:8.2f}" for a in ("x", "y", "z"))
        pck_cells = "" if pck is None else f"{pck['5']:7.1f}%{pck['10']:7.1f}%"
        return f"  {label:24s}{cells}{mean:8.2f}{mpjpe:8.2f}{pck_cells}"

    lines = [f"{s['model']} on {s['data']}: {s['n_frames']} frames, align {s['align']}",
             f"  {'MAE, cm':24s}{'x lat.':>8s}{'y depth':>8s}{'z up':>8s}{'mean':>8s}{'MPJPE':>8s}"
             f"{'PCK@5cm':>8s}{'PCK@10cm':>9s}"]
    for n, suffix in (("17", "_17"), ("25", "")):
        lines.append(row(f"model, {n} joints", s[f"mae_cm{suffix}"], s[f"mae_cm{suffix}_mean"],
                         s[f"mpjpe_cm{suffix}"], s.get(f"pck_cm{suffix}")))
        lines.append(row(f"mean pose, {n}", s[f"baseline_mae_cm{suffix}"], s[f"baseline_mae_cm{suffix}_mean"],
                         s[f"baseline_mpjpe_cm{suffix}"], s.get(f"baseline_pck_cm{suffix}")))
    beats = "yes" if s["beats_baseline_every_axis_17"] else "no"
    lines.append(f"beats the mean pose in every axis (17 joints): {beats}")
    grid = s.get("grid")
    if grid:
        g = grid["model"]
        lines.append(f"on the {100 * g['step_m']:g} cm joint grid, 17 joints (snapped: each predicted joint "
                     "moved to the nearest grid point):")
        for kind in ("raw", "snapped"):
            for al in ("none", "centroid"):
                m = g[kind][al]
                lines.append(row(f"{kind}, align {al}", m["mae_cm"], m["mae_cm_mean"], m["mpjpe_cm"], m["pck_cm"]))
    clipped = sum(int(v) for v in s.get("encoder_clipped", {}).values())
    if clipped:
        lines.append(f"encoder: {clipped} of {s.get('encoder_points', 0)} point values clipped to the training bounds")
    if per_joint:
        lines.append("joint             x      y      z   euclid  mean pose")
        for name, j in s["per_joint"].items():
            lines.append(f"  {name:14s} {j['mae_cm']['x']:6.2f} {j['mae_cm']['y']:6.2f} {j['mae_cm']['z']:6.2f} "
                         f"{j['euclid_cm']:7.2f} {j['baseline_euclid_cm']:7.2f}")
    return "\n".join(lines)


def _evaluate(args) -> int:
    from fmcw.atomicio import check_output_folder

    from .checkpoint import load_checkpoint
    from .evaluate import evaluate_model

    if args.figures:  # refused before any work: an earlier run's figures are not replaced by accident
        check_output_folder(args.figures, overwrite=args.overwrite, option="--figures")
    model = _model_on_device(args, load_checkpoint(args.model))
    ds = _load(args)
    summary, arrays = evaluate_model(model, ds, align_name=args.align)
    if args.figures:
        from .figures import write_figures

        paths = write_figures(args.figures, summary, arrays, model.history)
        summary["figures"] = [str(p) for p in paths]
    if args.json:
        from .evaluate import rounded

        print(json.dumps(rounded(summary, 3), indent=1))  # cm to 0.01 mm
    else:
        print(_format_eval(summary, args.per_joint))
        if args.figures:
            print(f"figures: {', '.join(summary['figures'])}")
    return 0


def _compress(args) -> int:
    from fmcw.atomicio import check_output_path

    from .checkpoint import load_checkpoint
    from .compress import compress_checkpoint

    check_output_path(args.output, what="-o")  # before the work, not after
    model = load_checkpoint(args.model)
    _, train, val = _train_val(args, _load(args))
    log = None if (args.quiet or args.json) else (lambda line: print(line, file=sys.stderr, flush=True))
    result = compress_checkpoint(model, train, val, output=args.output, source=args.model,
                                 conv_ranks=int_list(args.conv_ranks, "--conv-ranks") or (),
                                 dense_rank=args.dense_rank, calibration_frames=args.calibration_frames,
                                 epochs=args.epochs, lr=args.lr, seed=args.seed, threads=_threads(args), log=log,
                                 progress=not args.quiet)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"wrote {args.output}: {result['parameters']} -> {result['parameters_compressed']} parameters, "
              f"RMS output change {result['calibration_rms_change_cm']:.2f} cm on {result['calibration_frames']} "
              "calibration frames"
              + (f", fine-tuned {result['fine_tune_epochs']} epochs (best {result['best_epoch']})"
                 if args.epochs > 0 else ""))
    return 0


def _predict(args) -> int:
    import numpy as np

    from .checkpoint import load_checkpoint
    from .errors import ParameterError
    from .data.recorded import load_points
    from .skeleton import JOINT_NAMES

    from fmcw.atomicio import atomic_path, check_output_path
    from fmcw.limits import check_limit

    check_output_path(args.output, what="-o")  # before the work, not after
    if args.figure:
        check_output_path(args.figure, what="--figure")
    if args.absolute and not args.tracks:
        raise ParameterError("--absolute applies with --tracks only")
    model = _model_on_device(args, load_checkpoint(args.model))
    trained = model.info.get("provenance") or {}
    power_field = args.power_field or trained.get("power_field") or DEFAULT_POWER_FIELD
    clouds, clouds_r2, index, stamps, prov = load_points(args.points, power_field=power_field,
                                                         tolerance_s=args.tolerance_s, r2_path=args.r2,
                                                         with_provenance=True)
    _check_provenance(args, trained, prov, power_field, two_radar=clouds_r2 is not None)
    if args.tracks:
        from .people import predict_people

        return predict_people(args, model, clouds, clouds_r2, index, stamps, prov)
    if not clouds.points.shape[0] and (clouds_r2 is None or not clouds_r2.points.shape[0]):
        raise ParameterError(f"{args.points}: none of its {len(clouds)} frames holds a point; "
                             f"nothing to predict from, nothing written to {args.output}")
    if model.encoder is None:
        joints = model.baseline(len(clouds))
    else:
        model.check_radars(clouds_r2 is not None)
        per_frame = 4 * int(np.prod(model.encoder.input_shape))
        check_limit("max_array_bytes", len(clouds) * per_frame,
                    what=f"{args.points}: network input for {len(clouds)} frames")
        joints = np.zeros((len(clouds), 25, 3), np.float32)
        windows = None
        if model.reads_windows:  # causal windows by timestamp (a gap starts a new run)
            from .data.windows import window_indices_from_times

            windows = window_indices_from_times(stamps, model.window)
        for start in range(0, len(clouds), _CHUNK_FRAMES):  # bounded memory, whatever the frame count
            idx = np.arange(start, min(start + _CHUNK_FRAMES, len(clouds)))
            if windows is None:
                need, local = idx, None
            else:  # the chunk's frames and the earlier frames their windows read
                need, inv = np.unique(windows[idx], return_inverse=True)
                local = inv.reshape(idx.size, -1)
            part_r2 = None if clouds_r2 is None else clouds_r2.take(need)
            x = model.encoder.encode_clouds(clouds.take(need), part_r2)
            joints[idx] = model.predict_inputs(x) if local is None else model.predict_windows(x, local)
        if windows is not None:
            runs = int(np.sum(windows[:, 0] == np.arange(len(clouds))))
            print(f"{model.kind} model: windows of {model.window} frames over {runs} runs (the first frames of a run "
                  "repeat its earliest frame)", file=sys.stderr)
    with atomic_path(args.output, what="-o") as tmp:
        np.savez_compressed(tmp, joints_m=joints.astype(np.float32), frame_index=index, timestamp_s=stamps,
                            joint_names=np.array(JOINT_NAMES))
    print(f"wrote {args.output}: {joints.shape[0]} skeletons")
    truth = None if args.truth is None else _truth_for_frames(args.truth, index)
    if truth is not None:
        from .evaluate import pose_metrics

        ok = np.isfinite(truth).all(axis=(1, 2))
        if not ok.any():
            raise ParameterError(f"{args.truth}: no ground truth for any predicted frame")
        m = pose_metrics(joints[ok], truth[ok], "17")
        base = pose_metrics(np.broadcast_to(model.mean_pose_m, truth[ok].shape), truth[ok], "17")
        print(f"against {args.truth} ({int(ok.sum())} frames, 17 joints): MAE x {m['mae_cm']['x']:.2f}  "
              f"y {m['mae_cm']['y']:.2f}  z {m['mae_cm']['z']:.2f} cm, MPJPE {m['mpjpe_cm']:.2f} cm "
              f"(training mean pose: MPJPE {base['mpjpe_cm']:.2f} cm)")
    if args.figure:
        from .figures import plot_skeletons

        shown = np.flatnonzero(np.isfinite(truth).all(axis=(1, 2))) if truth is not None else np.arange(len(joints))
        pick = shown[np.linspace(0, shown.size - 1, min(4, shown.size)).astype(int)] if shown.size else []
        plot_skeletons(joints, truth, args.figure, frames=pick, clouds=clouds, clouds_r2=clouds_r2,
                       title=f"{args.points}" + (f" + {args.r2}" if args.r2 else "") + ": the radars' points, "
                             + ("predicted (red) and true (black) skeletons" if truth is not None else
                                "predicted skeletons"))
        print(f"figure: {args.figure}")
    return 0


#: Frames encoded and predicted at a time by ``pose predict``.
_CHUNK_FRAMES = 4096


def _check_provenance(args, trained: dict, prov: dict, power_field: str, two_radar: bool) -> None:
    """Refuse (exit 2) input clouds made differently from the model's training clouds, unless --force."""
    from fmcw.provenance import compare_provenance, describe_value, pose_summary

    from .errors import PoseError

    def warn(text):
        print(f"fmcw pose predict: warning: {text}", file=sys.stderr)

    if not trained:
        warn(f"{args.model} does not record how its training clouds were made (an older model): "
             "the input cannot be checked against it")
        return
    problems = []
    files = [("", args.points, prov["r1"])] + ([("R-2 ", args.r2 or args.points, prov["r2"])] if two_radar else [])
    fields = (prov["r1"] or {}).get("power_fields")
    if fields is not None and power_field not in fields:
        problems.append(f"power field {power_field!r}: {args.points} does not carry it (it has "
                        f"{describe_value('power_fields', fields)})")
    given = pose_summary(prov["r1"], power_field=power_field, r2=prov["r2"] if two_radar else None)
    mism, unknown = compare_provenance(trained, given)
    if not two_radar:
        unknown = [u for u in unknown if u[0] != "mounting_r2"]
    for key, t, g in mism:
        problems.append(f"{key.replace('_', ' ')}: the model was trained on {describe_value(key, t)}, "
                        f"the input has {describe_value(key, g)}")
    if unknown:
        missing = [f"{label}{path}" for label, path, rec in files if rec is None]
        why = (f"{', '.join(missing)} has no provenance (written before point files recorded it)" if missing
               else "the input's provenance does not say")
        problems.append(f"{why}, so it is unknown whether its clouds were made like the training clouds ("
                        + ", ".join(f"{k.replace('_', ' ')} {describe_value(k, t)}" for k, t, _ in unknown) + ")")
    untold = [k for k in ("peak_grouping", "clutter_removal", "mounting", "power_field") if trained.get(k) is None]
    if untold:
        warn(f"the model's training data ({trained.get('dataset', '?')}) does not record {', '.join(untold)}: "
             "not checked")
    if not problems:
        return
    text = f"{args.points}: clouds differ from {args.model}'s training clouds: " + "; ".join(problems)
    if args.force:
        warn(text + " (--force: predicting anyway)")
        return
    raise PoseError(text + "; --force predicts anyway")


def _truth_for_frames(path, frame_index):
    """``joints`` of a ground-truth NPZ at the given frame indices (NaN where it has none)."""
    import numpy as np

    from .errors import DatasetError

    from fmcw.pointcloud import CheckedNpz

    with CheckedNpz(path, what="ground-truth skeleton file", error=DatasetError) as z:
        if "joints" not in z:
            raise DatasetError(f"{path}: no `joints` array (expected fmcw simulate's skeleton.npz layout)")
        shape, dtype = z.headers["joints"]
        if len(shape) != 3 or shape[1:] != (25, 3) or dtype.kind not in "fiu":
            raise DatasetError(f"{path}: `joints` has shape {shape} dtype {dtype}, expected numeric (n_frames, 25, 3)")
        joints = z.read("joints").astype(np.float64)
    out = np.full((len(frame_index), 25, 3), np.nan)
    have = (frame_index >= 0) & (frame_index < joints.shape[0])
    out[have] = joints[frame_index[have]]
    return out
