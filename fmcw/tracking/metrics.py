"""Tracks against ground truth: MOTA, IDF1, identity switches and position errors, by motmetrics.

The CLEAR-MOT figures (Bernardin and Stiefelhagen, "Evaluating multiple
object tracking performance: the CLEAR MOT metrics", EURASIP JIVP 2008)
and IDF1 (Ristani et al., "Performance measures and a data set for
multi-target, multi-camera tracking", ECCV workshops 2016) are computed by
the motmetrics library (the optional extra ``tracking``); nothing here
counts matches itself. A track and a person match when they are within
``max_distance_m`` in the floor plane (x, y); the position errors are the
distances of the matches motmetrics made.

Ground truth is where each person's SpineMid joint (Kinect joint 1) is,
from the simulator's ``skeleton.npz`` (``joints_all``, world axes).
"""

from __future__ import annotations

import numpy as np

from ..errors import FmcwError, ParameterError

__all__ = ["mot_metrics", "truth_positions", "TRUTH_JOINT"]

#: The joint whose floor position is the person's (SpineMid).
TRUTH_JOINT = 1


def truth_positions(skeleton_npz) -> np.ndarray:
    """Floor positions of every person per frame, float64 ``(n_frames, n_people, 2)``, world metres.

    ``skeleton_npz`` is the simulator's ``skeleton.npz`` (a path or a loaded mapping).
    """
    from ..pointcloud import CheckedNpz

    with CheckedNpz(skeleton_npz, what="ground truth") as npz:
        if "joints_all" not in npz:
            raise FmcwError(f"{skeleton_npz}: ground truth lacks 'joints_all' (a simulator's skeleton.npz has it)")
        shape, _ = npz.headers["joints_all"]
        if len(shape) != 4 or shape[2:] != (25, 3):
            raise FmcwError(f"{skeleton_npz}: joints_all has shape {shape}, not (n_frames, n_people, 25, 3)")
        joints = npz.read("joints_all").astype(np.float64)
    return joints[:, :, TRUTH_JOINT, :2]


def mot_metrics(frames, truth_xy, *, max_distance_m: float = 0.5, first_frame: int = 0) -> dict:
    """MOTA, IDF1, identity switches and position errors of tracks against ground truth.

    Parameters
    ----------
    frames : iterable of (frame, ids, xy)
        Per frame: its index into ``truth_xy``, the track ids (int) and their
        floor positions ``(n_tracks, 2)`` metres.
    truth_xy : (n_frames, n_people, 2) float
        Where each person is (NaN: absent).
    max_distance_m : float
        Largest distance at which a track may match a person.
    first_frame : int
        Frames before this one are not scored (the warm-up).

    Returns
    -------
    dict
        ``mota``, ``idf1``, ``id_switches``, ``median_position_error_m``,
        ``mean_position_error_m`` (MOTP), ``misses``, ``false_positives``,
        ``n_truth`` (person-frames scored), ``n_frames``.
    """
    try:
        import motmetrics as mm
    except ImportError:
        raise FmcwError("the tracking metrics need motmetrics: pip install 'fmcw[tracking]'") from None
    if not max_distance_m > 0:
        raise ParameterError(f"max_distance_m = {max_distance_m!r} is outside the allowed range (0, inf)")
    truth_xy = np.asarray(truth_xy, dtype=np.float64)
    acc = mm.MOTAccumulator(auto_id=False)
    n_frames = 0
    for frame, ids, xy in frames:
        frame = int(frame)
        if frame < first_frame:
            continue
        if not 0 <= frame < truth_xy.shape[0]:
            raise ParameterError(f"track frame {frame} has no ground truth (the truth has {truth_xy.shape[0]} "
                                 "frames)")
        gt = truth_xy[frame]
        present = np.flatnonzero(np.all(np.isfinite(gt), axis=1))
        hyp = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        d2 = mm.distances.norm2squared_matrix(gt[present], hyp, max_d2=float(max_distance_m) ** 2)
        acc.update(present.tolist(), [int(i) for i in ids], np.sqrt(d2), frameid=frame)
        n_frames += 1
    if n_frames == 0:
        raise ParameterError(f"no frame to score from frame {first_frame} on")
    mh = mm.metrics.create()
    summary = mh.compute(acc, metrics=["mota", "idf1", "num_switches", "motp", "num_misses",
                                       "num_false_positives", "num_objects"], name="tracks")
    events = acc.mot_events
    matched = events[events["Type"].isin(["MATCH", "SWITCH"])]["D"].to_numpy(dtype=np.float64)
    row = summary.loc["tracks"]
    return {
        "mota": float(row["mota"]),
        "idf1": float(row["idf1"]),
        "id_switches": int(row["num_switches"]),
        "median_position_error_m": float(np.median(matched)) if matched.size else float("nan"),
        "mean_position_error_m": float(row["motp"]),
        "misses": int(row["num_misses"]),
        "false_positives": int(row["num_false_positives"]),
        "n_truth": int(row["num_objects"]),
        "n_frames": n_frames,
    }
