"""One skeleton per person: the clouds split by the tracks of ``fmcw track``, each predicted alone.

``fmcw pose predict MODEL POINTS --tracks TRACKS.npz`` gives every active
track of every frame its own skeleton: the R-1 points the tracker gave
that track (TRACKS.npz's ``point_track``) and, with the paper's second
radar, the R-2 points nearest the track in depth
(:func:`fmcw.tracking.assign_by_depth`) are encoded and predicted as one
person's cloud, exactly as the single-person path encodes a whole frame.
:func:`track_points` is that split for one frame; ``fmcw live --tracks``
(:mod:`live.people`) uses it too, so that both select a person's points alike.

Where it fails: R-2 sees height and depth, not the lateral position, so
two people at one depth (within ``ambiguity_m``, 0.3 m) cannot be told
apart in R-2's cloud; each of their R-2 points goes to the nearer track in
depth, and the heights and the vertical shape of their skeletons mix. The
number of such points is reported. A board that measures elevation itself
(3 TX, e.g. IWR6843) needs no R-2 and has no such case.

Output NPZ: ``joints_m`` (n_rows, 25, 3) float32, ``track_id`` (n_rows,)
int32, ``frame_index`` (n_rows,) int64, ``timestamp_s`` (n_rows,) float64,
``joint_names``; one row per (frame, active track).
"""

from __future__ import annotations

import sys

import numpy as np

__all__ = ["track_points", "recentre_people", "model_centre_xy_m", "check_single_frame_model", "split_by_track",
           "predict_people", "match_tracks_to_people"]

#: R-2 points whose two nearest tracks in depth are closer together than this are ambiguous (m).
AMBIGUITY_M = 0.3


def track_points(r1, point_track, tracks, r2=None, *, ambiguity_m: float = AMBIGUITY_M):
    """One frame's points split by person: what ``pose predict --tracks`` and ``live --tracks`` both encode.

    Parameters
    ----------
    r1 : (n, 5) float array
        R-1's points, columns :data:`pose.data.CLOUD_COLUMNS` (x, y, z, power, velocity; world axes).
    point_track : (n,) int
        The track id the tracker gave each R-1 point (its gate), or 253/254/255.
    tracks : numpy.ndarray
        Structured :data:`fmcw.tracking.TRACK_DTYPE`, the tracks of the frame; only the active ones get points.
    r2 : (m, 5) float array, optional
        R-2's points in world axes: given to the active tracks by depth
        (:func:`fmcw.tracking.assign_by_depth`).

    Returns
    -------
    people : list of (track_id, r1_points, r2_points or None)
        One entry per active track, in the order of ``tracks``.
    n_ambiguous : int
        R-2 points whose two nearest tracks lie within ``ambiguity_m`` of each other in depth.
    """
    from fmcw.tracking import STATE_ACTIVE, assign_by_depth

    point_track = np.asarray(point_track)
    if point_track.shape[0] != r1.shape[0]:
        from .errors import ParameterError

        raise ParameterError(f"{point_track.shape[0]} track ids for {r1.shape[0]} R-1 points")
    active = tracks[tracks["state"] == STATE_ACTIVE]
    r2_ids, n_amb = None, 0
    if r2 is not None:
        r2_ids, n_amb = assign_by_depth({"y_m": r2[:, 1]}, active, ambiguity_m=ambiguity_m)
    people = []
    for row in active:
        tid = int(row["id"])
        people.append((tid, r1[point_track == tid], None if r2 is None else r2[r2_ids == tid]))
    return people, n_amb


def model_centre_xy_m(model) -> np.ndarray:
    """``(2,)``: where the model's training people stood on the floor (x, y of its mean skeleton's joints)."""
    return np.asarray(model.mean_pose_m, np.float64)[:, :2].mean(axis=0)


def recentre_people(people, tracks, centre_xy_m):
    """Each person's points moved on the floor so that their track stands at ``centre_xy_m``.

    A network regresses absolute positions and has seen people only where
    its training people stood; a person elsewhere in the room (1.5 m to the
    side, say) gets a skeleton pulled back towards there. So each person is
    predicted where the training data stood, and the skeleton is moved back
    by the same offset: the tracker gives the position, the network the pose.
    R-1's points move in x and y; R-2's only in depth (y), since R-2 does
    not measure the lateral position (its x is the mounting's, for every
    person alike). Heights (z) never move: they are measured from the floor.

    Parameters
    ----------
    people : list of (track_id, r1_points, r2_points or None)
        What :func:`track_points` returns.
    tracks : numpy.ndarray
        The frame's tracks (:data:`fmcw.tracking.TRACK_DTYPE`), holding every id of ``people``.
    centre_xy_m : (2,) array
        Where to move each track (:func:`model_centre_xy_m`).

    Returns
    -------
    moved : list of (track_id, r1_points, r2_points or None)
        Copies, moved.
    offsets_xy_m : (n_people, 2) float64
        What was added to each person's x and y: subtract it from the skeleton's x and y.
    """
    centre = np.asarray(centre_xy_m, np.float64).reshape(2)
    moved, offsets = [], np.zeros((len(people), 2), np.float64)
    for i, (tid, mine, mine_r2) in enumerate(people):
        row = tracks[tracks["id"] == tid][0]
        offsets[i] = centre - (float(row["x_m"]), float(row["y_m"]))
        mine = mine.copy()
        mine[:, :2] += offsets[i].astype(mine.dtype)
        if mine_r2 is not None:
            mine_r2 = mine_r2.copy()
            mine_r2[:, 1] += mine_r2.dtype.type(offsets[i, 1])
        moved.append((tid, mine, mine_r2))
    return moved, offsets


def check_single_frame_model(model, what: str) -> None:
    """Refuse a temporal model where each person's frames are predicted alone (one window per stream)."""
    from .errors import ParameterError

    if model.window > 1 or model.kind == "temporal":
        raise ParameterError(f"{what} is a temporal model; one skeleton per track predicts each person's frames "
                             "alone (use a single-frame model)")


def split_by_track(clouds, clouds_r2, frame_index, track_file, *, source="POINTS",
                   ambiguity_m: float = AMBIGUITY_M, centre_xy_m=None):
    """Per (frame, active track): that person's R-1 (and R-2) points.

    Parameters
    ----------
    clouds, clouds_r2 : pose.data.Clouds
        R-1's clouds, and R-2's associated to them (or None).
    frame_index : (n_frames,) int
        Frame index of each cloud (the point file's).
    track_file : fmcw.tracking.TrackFile
        The tracks of the same point file.
    centre_xy_m : (2,) array, optional
        Move each person there first (:func:`recentre_people`); None: the points as measured.

    Returns
    -------
    person, person_r2 : Clouds, Clouds or None
        One entry per row.
    rows : dict
        ``track_id`` (int32), ``frame`` (position in ``clouds``), ``frame_index`` (int64),
        ``offset_xy_m`` (n_rows, 2; what :func:`recentre_people` added, zeros without ``centre_xy_m``), and
        ``n_ambiguous`` (R-2 points between two tracks at one depth).
    """
    from .data.dataset import Clouds
    from .errors import ParameterError

    by_frame = track_file.by_frame()
    parts, parts_r2, ids, pos, offsets = [], [], [], [], []
    n_amb = 0
    for k, f_idx in enumerate(np.asarray(frame_index).tolist()):
        tf = by_frame.get(int(f_idx))
        if tf is None:
            continue
        pts = clouds.frame(k)
        if tf.point_track.size != pts.shape[0]:
            raise ParameterError(f"frame {f_idx}: the track file gives {tf.point_track.size} points a track, "
                                 f"{source} has {pts.shape[0]}; the tracks were made from other clouds")
        people, amb = track_points(pts, tf.point_track, tf.tracks, None if clouds_r2 is None else clouds_r2.frame(k),
                                   ambiguity_m=ambiguity_m)
        n_amb += amb
        off = np.zeros((len(people), 2))
        if centre_xy_m is not None:
            people, off = recentre_people(people, tf.tracks, centre_xy_m)
        offsets.extend(off)
        for tid, mine, mine_r2 in people:
            parts.append(mine)
            if mine_r2 is not None:
                parts_r2.append(mine_r2)
            ids.append(tid)
            pos.append(k)
    pos = np.asarray(pos, np.int64)
    person = Clouds.from_list(parts)
    person_r2 = Clouds.from_list(parts_r2) if clouds_r2 is not None else None
    return person, person_r2, {"track_id": np.asarray(ids, np.int32), "frame": pos,
                               "frame_index": np.asarray(frame_index, np.int64)[pos],
                               "offset_xy_m": np.asarray(offsets, np.float64).reshape(-1, 2), "n_ambiguous": n_amb}


def match_tracks_to_people(track_xy, frame_index, joints_all, max_distance_m: float = 0.5):
    """For each row, the person of the ground truth whose SpineMid is nearest in the floor plane (-1: none)."""
    out = np.full(len(frame_index), -1, np.int64)
    for i, (xy, f) in enumerate(zip(track_xy, frame_index)):
        if not 0 <= f < joints_all.shape[0]:
            continue
        d = np.linalg.norm(joints_all[f, :, 1, :2] - xy, axis=1)
        d = np.where(np.isfinite(d), d, np.inf)  # NaN: a person absent from the ground truth of that frame
        if d.size and d.min() <= max_distance_m:
            out[i] = int(np.argmin(d))
    return out


def _check_same_clouds(args, track_file, prov):
    """Refuse a track file made from clouds of another profile than POINTS (exit 2)."""
    from .errors import ParameterError

    made = (track_file.provenance.get("points") or {}).get("profile") or {}
    given = ((prov or {}).get("r1") or {}).get("profile") or {}
    if made.get("text") and given.get("text") and made["text"] != given["text"]:
        raise ParameterError(f"{args.tracks} was made from clouds of another chirp profile ({made.get('source')}) "
                             f"than {args.points} ({given.get('source')}); track the same point file")


def predict_people(args, model, clouds, clouds_r2, index, stamps, prov) -> int:
    """``fmcw pose predict ... --tracks TRACKS.npz``: one skeleton per (frame, active track)."""
    from fmcw.atomicio import atomic_path
    from fmcw.tracking import load_tracks

    from .errors import ParameterError
    from .skeleton import JOINT_NAMES

    track_file = load_tracks(args.tracks)
    _check_same_clouds(args, track_file, prov)
    centre = None if args.absolute or model.encoder is None else model_centre_xy_m(model)
    person, person_r2, rows = split_by_track(clouds, clouds_r2, index, track_file, source=args.points,
                                             centre_xy_m=centre)
    n = len(person)
    if n == 0:
        raise ParameterError(f"{args.tracks}: no active track in any frame of {args.points}; nothing written to "
                             f"{args.output}")
    if model.encoder is None:
        joints = model.baseline(n)
    else:
        check_single_frame_model(model, str(args.model))
        model.check_radars(person_r2 is not None)
        joints = np.zeros((n, 25, 3), np.float32)
        for start in range(0, n, 4096):
            idx = np.arange(start, min(start + 4096, n))
            x = model.encoder.encode_clouds(person.take(idx), None if person_r2 is None else person_r2.take(idx))
            joints[idx] = model.predict_inputs(x)
        joints[:, :, :2] -= rows["offset_xy_m"][:, None, :].astype(np.float32)  # back where each person stands
    with atomic_path(args.output, what="-o") as tmp:
        np.savez_compressed(tmp, joints_m=joints.astype(np.float32), track_id=rows["track_id"],
                            frame_index=rows["frame_index"], timestamp_s=np.asarray(stamps)[rows["frame"]],
                            joint_names=np.array(JOINT_NAMES))
    n_people = len(set(rows["track_id"].tolist()))
    print(f"wrote {args.output}: {n} skeletons of {n_people} tracks over {len(set(rows['frame'].tolist()))} frames")
    if person_r2 is not None and rows["n_ambiguous"]:
        print(f"fmcw pose predict: {rows['n_ambiguous']} R-2 point(s) lay between two tracks at one depth and went "
              "to the nearer (their skeletons' heights may mix)", file=sys.stderr)
    if args.truth is not None:
        _score(args, joints, rows, track_file)
    return 0


def _score(args, joints, rows, track_file):
    """MPJPE of each track's skeletons against the person it stands on (SpineMid within 0.5 m)."""
    from fmcw.pointcloud import CheckedNpz

    from .errors import DatasetError
    from .evaluate import pose_metrics

    with CheckedNpz(args.truth, what="ground-truth skeleton file", error=DatasetError) as z:
        if "joints_all" not in z:
            raise DatasetError(f"{args.truth}: no `joints_all` array (fmcw simulate's skeleton.npz has it): "
                               "--tracks scores each person")
        shape, _ = z.headers["joints_all"]
        if len(shape) != 4 or shape[2:] != (25, 3):
            raise DatasetError(f"{args.truth}: `joints_all` has shape {shape}, expected (n_frames, n_people, 25, 3)")
        joints_all = z.read("joints_all").astype(np.float64)
    by_frame = track_file.by_frame()
    xy = []
    for tid, f in zip(rows["track_id"], rows["frame_index"]):
        t = by_frame[int(f)].tracks
        r = t[t["id"] == tid][0]
        xy.append((float(r["x_m"]), float(r["y_m"])))
    who = match_tracks_to_people(np.asarray(xy).reshape(-1, 2), rows["frame_index"], joints_all)
    ok = who >= 0
    if not ok.any():
        print(f"against {args.truth}: no track stands on a person of the ground truth")
        return
    truth = joints_all[rows["frame_index"][ok], who[ok]]
    m = pose_metrics(joints[ok], truth, "17")
    print(f"against {args.truth} ({int(ok.sum())} of {ok.size} skeletons on a person, 17 joints): MPJPE "
          f"{m['mpjpe_cm']:.2f} cm, MAE x {m['mae_cm']['x']:.2f} y {m['mae_cm']['y']:.2f} z {m['mae_cm']['z']:.2f} cm")
