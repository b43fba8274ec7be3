"""``fmcw live --tracks``: one skeleton per track, from that person's points alone.

Each active track of a frame gets the R-1 points the tracker's gate gave it
and the R-2 points nearest it in depth, split by
:func:`pose.people.track_points`, the function ``fmcw pose predict
--tracks`` splits a point file's frames with; each person's points are
encoded and predicted alone by the session's backend (batch 1, as the rest
of the live loop). Where two people stand at one depth R-2 cannot tell them
apart (see :mod:`pose.people`); such points are counted in
``n_ambiguous``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["track_skeletons"]


def track_skeletons(encoder, predict, track_frame, r1, r2, centre_xy_m=None):
    """``([[track_id, joints (25, 3) float32], ...], n_ambiguous)`` of one frame's active tracks.

    Parameters
    ----------
    encoder : pose.encode.ImageEncoder
        The model's encoder.
    predict : callable
        A backend of :mod:`live.inference` (float32 ``(1, ...)`` -> ``(1, 25, 3)``), single-frame.
    track_frame : fmcw.tracking.TrackFrame
        What the tracker made of R-1's cloud ``r1`` (its ``point_track`` in ``r1``'s order).
    r1, r2 : (n, 5) float32
        R-1's and R-2's points, :data:`pose.data.CLOUD_COLUMNS`, world axes.
    centre_xy_m : (2,) array, optional
        Predict each person moved there, then move the skeleton back (:func:`pose.people.recentre_people`,
        as ``fmcw pose predict --tracks`` does); None: as measured.
    """
    from pose.people import recentre_people, track_points

    people, n_amb = track_points(r1, track_frame.point_track, track_frame.tracks, r2)
    offsets = np.zeros((len(people), 2))
    if centre_xy_m is not None:
        people, offsets = recentre_people(people, track_frame.tracks, centre_xy_m)
    out = []
    for (tid, mine, mine_r2), off in zip(people, offsets):
        x = encoder.encode_frame(mine, mine_r2)
        joints = np.asarray(predict(x), np.float32).reshape(-1, 25, 3)[0].copy()
        joints[:, :2] -= off.astype(np.float32)
        out.append([tid, joints])
    return out, n_amb
