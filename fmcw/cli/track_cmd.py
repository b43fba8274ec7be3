"""``fmcw track``: people in a capture or a point file, tracked, with an id per person.

Usage::

    fmcw track INPUT [--cfg CFG] [--format F] [--r2 INPUT2] [mounting options]
               -o TRACKS.npz [--json-lines] [--truth SCENE/] [--max-tracks N]
               [--state-model cv2d|ca2d|cv3d|ca3d] [--boundary-box X0,X1,Y0,Y1,Z0,Z1 ...]
               [--static-box X0,X1,Y0,Y1,Z0,Z1 ...] [--scene-boxes FILE.json|SCENE/]

INPUT is a capture (run through the radar chain with the profile,
chain and mounting options of ``fmcw process``) or a point NPZ (``fmcw
process``, ``board stream``, ``board parse``). The group tracker
(:class:`fmcw.tracking.GroupTracker`) runs over its frames; ``-o`` writes
TRACKS.npz (layout in :mod:`fmcw.tracking.files`), ``--json-lines`` prints
the provenance header ``{"provenance": {...}}`` and then one line per
frame ``{"frame", "timestamp_s", "tracks": [{"id", "x_m", "y_m", "z_m",
"vx_mps", "vy_mps", "vz_mps", "n_points", "state"}]}``.

``--r2`` adds the paper's second radar (turned 90°: height and depth): its
points go to the tracks by depth (:func:`fmcw.tracking.assign_by_depth`),
and a 2-D track's height becomes the median height of its R-2 points.

``--truth SCENE/`` (a folder of ``fmcw simulate``, or its ``skeleton.npz``)
scores the active tracks with motmetrics after ``--warmup-frames`` frames:
MOTA, IDF1, identity switches and the position error, beside the same
figures of a nearest-neighbour tracker (:class:`fmcw.tracking.NearestNeighbourTracker`).

Boundary and static boxes come from ``--boundary-box``/``--static-box``, or
from the scene: ``--scene-boxes`` names a JSON file ``{"boundary_boxes":
[[x0, x1, y0, y1, z0, z1], ...], "static_boxes": [...]}`` (one or both keys,
at most :data:`fmcw.tracking.MAX_BOXES` boxes each, finite numbers with each
min < max; world metres) or a folder of ``fmcw simulate`` (its
``scene.json``'s ``tracking_boxes``: the simulated room). A kind of box given
both ways is refused.

Refused with exit 2 and one line: points without velocity, mounting
options that disagree with the point file's, an R-2 input not in world axes
or from another profile. A crowd larger than ``--max-tracks`` is counted
and reported (the points of the people left out get id 255).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from ..errors import ParameterError

__all__ = ["register"]


def register(sub) -> None:
    from ..tracking import STATE_MODELS, TrackerParams
    from .process_cmd import add_chain_options

    p = sub.add_parser("track", help="track the people in a capture or a point file",
                       description="Track people (a group tracker: an EKF per person) in a capture or point file; "
                                   "write TRACKS.npz and/or JSON lines, and score against simulated ground truth.")
    p.add_argument("input", metavar="INPUT", help="capture (any part of a split capture) or point file (.npz)")
    add_chain_options(p)
    p.add_argument("--r2", metavar="INPUT2", help="the elevation radar's capture or point file (the paper's R-2)")
    p.add_argument("-o", "--output", metavar="TRACKS.npz", help="write the tracks")
    p.add_argument("--json-lines", action="store_true", help="print the provenance, then one JSON line per frame")
    p.add_argument("--truth", metavar="SCENE/", help="simulated scene folder (or its skeleton.npz): print MOTA, "
                                                     "IDF1, identity switches and position errors")
    p.add_argument("--warmup-frames", type=int, default=10, metavar="N",
                   help="frames left out of the --truth scores (default 10)")
    default = TrackerParams()
    p.add_argument("--max-tracks", type=int, default=default.max_tracks, metavar="N",
                   help=f"most people tracked at once, 1 to 250 (default {default.max_tracks})")
    p.add_argument("--state-model", choices=tuple(STATE_MODELS), default=None,
                   help="constant velocity or acceleration, 2-D or 3-D (default cv2d for boards with azimuth only, "
                        "cv3d for boards that measure elevation)")
    p.add_argument("--boundary-box", action="append", default=[], metavar="X0,X1,Y0,Y1,Z0,Z1",
                   help="where people can be, world metres (repeatable; default "
                        + ",".join(f"{v:g}" for v in default.boundary_boxes[0]) + ")")
    p.add_argument("--static-box", action="append", default=[], metavar="X0,X1,Y0,Y1,Z0,Z1",
                   help="where a person may stand or sit still and keep the track (repeatable; default the "
                        "boundary boxes)")
    p.add_argument("--scene-boxes", metavar="FILE.json|SCENE/",
                   help="boundary and static boxes of the scene: a JSON file {\"boundary_boxes\": [[X0,X1,Y0,Y1,Z0,"
                        "Z1], ...], \"static_boxes\": [...]} or a fmcw simulate folder (its scene.json)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_track)


def _track(args) -> int:
    import numpy as np

    from ..tracking import GroupTracker, NearestNeighbourTracker, assign_by_depth, save_tracks
    from ..tracking.files import tracks_provenance

    if args.warmup_frames < 0:
        raise ParameterError(f"--warmup-frames = {args.warmup_frames} is outside the allowed range [0, inf)")
    truth = _truth(args.truth) if args.truth else None
    boxes = _scene_boxes(args.scene_boxes) if args.scene_boxes else {}  # refused before the input is read
    clouds, prov = _clouds(args.input, args, role="INPUT")
    if args.output is None and not args.json_lines:
        raise ParameterError("fmcw track needs -o TRACKS.npz or --json-lines")
    r2_clouds, r2_prov = (None, None)
    if args.r2:
        r2_clouds, r2_prov = _clouds(args.r2, args, role="--r2")
        _check_pair(prov, r2_prov, args)
    params = _params(args, prov, clouds, boxes)
    sensor = prov["mounting"]["position_m"] if prov.get("mounting") else [0.0, 0.0, 0.0]
    tracker = GroupTracker(params, sensor_position_m=sensor)
    r2_by_frame = {c.frame: c for c in r2_clouds} if r2_clouds is not None else None
    provenance = tracks_provenance(params, sensor, prov, r2_points_provenance=r2_prov)
    out = sys.stdout
    if args.json_lines:
        out.write(json.dumps({"provenance": provenance}) + "\n")
    frames, r2_ids = [], []
    n_ambiguous = 0
    for cloud in clouds:
        tf = tracker.step(cloud)
        if r2_by_frame is not None:
            r2 = r2_by_frame.get(cloud.frame)
            pts = r2.points if r2 is not None else np.zeros(0, clouds[0].points.dtype)
            ids, amb = assign_by_depth(pts, tf.tracks)
            n_ambiguous += amb
            r2_ids.append(ids)
            if params.n_dims == 2:
                for row in tf.tracks:
                    mine = ids == row["id"]
                    if np.any(mine):
                        row["z_m"] = float(np.median(pts["z_m"][mine]))
        frames.append(tf)
        if args.json_lines:
            out.write(json.dumps(tf.to_json_dict()) + "\n")
    if args.output:
        save_tracks(args.output, frames, provenance, r2_point_track=r2_ids if r2_by_frame is not None else None)
    report = sys.stderr if args.json_lines else sys.stdout
    if not args.quiet:
        active_ids = {int(i) for f in frames for i in f.active["id"]}
        refused = sum(f.refused for f in frames)
        notes = [f"{len(frames)} frames", f"{len(active_ids)} people tracked"]
        if refused:
            n = sum(1 for f in frames if f.refused)
            notes.append(f"{refused} set(s) of moving points in {n} frame(s) found no free track: the crowd is "
                         f"larger than --max-tracks {params.max_tracks}")
        if r2_by_frame is not None:
            notes.append(f"{n_ambiguous} R-2 point(s) between two tracks at one depth")
        print("fmcw track: " + "; ".join(notes), file=sys.stderr)
    if truth is not None:
        from ..tracking.metrics import mot_metrics

        nn = NearestNeighbourTracker(frame_period_s=params.frame_period_s, boundary_box=params.boundary_boxes[0])
        nn_frames = [nn.step(c) for c in clouds]
        for name, fs in (("group tracker", frames), ("nearest neighbour", nn_frames)):
            m = mot_metrics(((f.frame, f.active["id"], np.c_[f.active["x_m"], f.active["y_m"]]) for f in fs),
                            truth, first_frame=args.warmup_frames)
            print(f"{name}: MOTA {m['mota']:.3f}, IDF1 {m['idf1']:.3f}, identity switches {m['id_switches']}, "
                  f"position error median {m['median_position_error_m']:.3f} m (mean "
                  f"{m['mean_position_error_m']:.3f} m), misses {m['misses']}, false positives "
                  f"{m['false_positives']} of {m['n_truth']} person-frames over {m['n_frames']} frames "
                  f"(after {args.warmup_frames} warm-up)", file=report)
    return 0


def _truth(path):
    from ..tracking.metrics import truth_positions

    p = Path(path)
    if p.is_dir():
        p = p / "skeleton.npz"
    if not p.is_file():
        raise ParameterError(f"--truth {path}: no skeleton.npz there (give a folder of fmcw simulate)")
    return truth_positions(p)


def _is_point_file(path) -> bool:
    from ..untrusted import open_untrusted

    with open_untrusted(path, what="input") as handle:
        return handle.read(4) == b"PK\x03\x04"


def _clouds(path, args, *, role):
    """``(clouds, provenance)`` of a point file or of a capture run through the chain."""
    if _is_point_file(path):
        return _point_file(path, args, role)
    return _capture(path, args, role)


def _point_file(path, args, role):
    from ..errors import CaptureError
    from ..pointcloud import CheckedNpz, load_npz
    from ..provenance import _mount_equal, mounting_record
    from .process_cmd import mounting_from_args

    with CheckedNpz(path) as npz:
        if "velocity_mps" not in npz:
            raise CaptureError(f"{role} {path}: its points have no velocity (member 'velocity_mps'); the tracker "
                               "allocates people from moving points and needs the radial velocity of each")
    clouds, prov = load_npz(path, with_provenance=True)
    prov = dict(prov or {})
    if role == "INPUT":
        given = mounting_from_args(args)
        if given is not None:
            recorded = prov.get("mounting")
            if recorded is None or recorded.get("axes") != "world" or not _mount_equal(recorded,
                                                                                       mounting_record(given)):
                raise ParameterError(f"the mounting options ({_mount_text(mounting_record(given))}) disagree with "
                                     f"{path}'s ({_mount_text(recorded)}); its points are already placed: leave "
                                     "the options out, or process the capture again with them")
    prov.setdefault("mounting", None)
    return clouds, prov


def _mount_text(m):
    if not m:
        return "not recorded"
    if m.get("axes") != "world":
        return "board axes"
    pos = ",".join(f"{float(v):g}" for v in m["position_m"])
    return f"position {pos} m, yaw {m['yaw_deg']:g}, pitch {m['pitch_deg']:g}, roll {m['roll_deg']:g} deg"


def _capture(path, args, role):
    from ..provenance import chain_provenance
    from .process_cmd import _setup

    a = argparse.Namespace(**vars(args))
    a.capture = path
    if role == "--r2" and not a.roll_deg:
        a.roll_deg = -90.0  # the paper's R-2: at R-1's place, turned about its boresight
    if role == "--r2" and a.position_m is None:
        a.position_m = "0,0,0"
    cfg, chain, cap = _setup(a)
    prov = chain_provenance(chain, source=path, producer="fmcw track")
    clouds = []
    with cap:
        period = cfg.frame_period_s
        for k in range(cap.n_complete_frames):
            clouds.append(chain(cap.frame(k).adc, frame=k, timestamp_s=k * period))
    if not clouds:
        raise ParameterError(f"{role} {path}: no complete frame to track")
    return clouds, prov


def _check_pair(prov, r2_prov, args):
    m1, m2 = prov.get("mounting"), r2_prov.get("mounting")
    if not m1 or not m2 or m1.get("axes") != "world" or m2.get("axes") != "world":
        raise ParameterError(f"the mountings disagree: INPUT is in {_mount_text(m1)} and --r2 in {_mount_text(m2)}; "
                             "both radars' points must be in world axes (give each its mounting)")
    p1, p2 = prov.get("profile"), r2_prov.get("profile")
    if p1 and p2 and p1.get("text") != p2.get("text"):
        raise ParameterError("INPUT and --r2 were made with different chirp profiles; the two radars of one "
                             "recording run the same one")


def _params(args, prov, clouds, boxes):
    from ..tracking import TrackerParams, parse_box

    kw = {"max_tracks": args.max_tracks}
    period = _frame_period_s(prov, clouds)
    if period is not None:
        kw["frame_period_s"] = period
    model = args.state_model
    if model is None:
        model = "cv3d" if _measures_elevation(prov) else "cv2d"
    kw["state_model"] = model
    kw.update(boxes)
    for key, option, given in (("boundary_boxes", "--boundary-box", args.boundary_box),
                               ("static_boxes", "--static-box", args.static_box)):
        if given and key in kw:
            raise ParameterError(f"{option} and --scene-boxes {args.scene_boxes} both give the {key.replace('_', ' ')};"
                                 " give them one way")
        if given:
            kw[key] = tuple(parse_box(b) for b in given)
    return TrackerParams(**kw)


#: Largest --scene-boxes JSON file read (a few boxes: under a kilobyte; scene.json: see fmcw.simulate.sidecar).
_BOXES_MAX_BYTES = 1 << 16


def _scene_boxes(path) -> dict:
    """The boxes of ``--scene-boxes``: a JSON file of boxes, or a fmcw simulate folder's scene.json."""
    from ..errors import FmcwError
    from ..simulate.sidecar import read_sidecar
    from ..tracking import scene_boxes_from_json
    from ..untrusted import read_bounded

    p = Path(path)
    if p.is_dir():
        side = p / "scene.json"
        if not side.is_file():
            raise ParameterError(f"--scene-boxes {path}: no scene.json there (give a folder of fmcw simulate or a "
                                 "JSON file of boxes)")
        try:
            doc = read_sidecar(side)
        except FmcwError as exc:
            raise ParameterError(f"--scene-boxes {path}: {exc}") from None
        if "tracking_boxes" not in doc:
            raise ParameterError(f"--scene-boxes {path}: its scene.json has no tracking_boxes (written before fmcw "
                                 "simulate recorded them); simulate it again, or give the boxes")
        return scene_boxes_from_json(doc["tracking_boxes"], f"--scene-boxes {side} tracking_boxes")
    try:
        text = read_bounded(p, max_bytes=_BOXES_MAX_BYTES, what="--scene-boxes file").decode("utf-8")
        doc = json.loads(text)
    except FmcwError as exc:
        raise ParameterError(f"--scene-boxes: {exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"--scene-boxes {path}: not UTF-8 text") from None
    except RecursionError:
        raise ParameterError(f"--scene-boxes {path}: not readable as JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ParameterError(f"--scene-boxes {path}: not readable as JSON ({exc})") from None
    return scene_boxes_from_json(doc, f"--scene-boxes {path}")


def _frame_period_s(prov, clouds):
    """The profile's frame period, else the median step of the frame times (None when neither says)."""
    import numpy as np

    from ..config import RadarConfig
    from ..errors import FmcwError

    text = (prov.get("profile") or {}).get("text")
    if text:
        try:
            return float(RadarConfig.from_text(text, warn=False).frame_period_s)
        except FmcwError:
            pass
    stamps = np.array([c.timestamp_s for c in clouds], dtype=np.float64)
    steps = np.diff(stamps)
    steps = steps[steps > 0]
    if steps.size and math.isfinite(float(np.median(steps))):
        return float(np.median(steps))
    return None


def _measures_elevation(prov) -> bool:
    """True when the board has TX antennas at two heights (its points carry a measured z)."""
    from ..boards import get_board
    from ..errors import FmcwError

    name = prov.get("board")
    if not name:
        return False
    try:
        board = get_board(name)
    except (FmcwError, KeyError):
        return False
    return bool(getattr(board, "has_elevation", False))
