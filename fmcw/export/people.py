"""What tracks and per-person skeletons look like in both formats: a colour and a label per track id, frames.

One track id keeps one colour in the bag and in the recording
(:func:`track_color`), and both formats draw the same rows: the active
tracks of each frame (:func:`active_frames`, state active; tracks still in
detect are not drawn) and, per frame, the ids that were drawn in the frame
before and are gone now (:func:`ended_ids`), which the bag deletes.
"""

from __future__ import annotations

import numpy as np

__all__ = ["track_color", "track_label", "active_frames", "ended_ids", "skeleton_frames"]

_GOLDEN = 0.6180339887498949


def track_color(track_id: int) -> tuple:
    """uint8 RGB of a track id: hues a golden-ratio turn apart, so ids next to each other differ clearly."""
    import colorsys

    h = (int(track_id) * _GOLDEN) % 1.0
    return tuple(int(round(255 * c)) for c in colorsys.hsv_to_rgb(h, 0.75, 0.95))


def track_label(track_id: int) -> str:
    """The text a track and its skeleton carry: ``"track 3"``."""
    return f"track {int(track_id)}"


def active_frames(tracks) -> list:
    """``[(timestamp_s, rows)]``: every frame of a :class:`~fmcw.export.inputs.TracksInput`, its active rows."""
    from ..tracking import STATE_ACTIVE

    return [(float(f.timestamp_s), f.tracks[f.tracks["state"] == STATE_ACTIVE]) for f in tracks.frames]


def ended_ids(before, now) -> list:
    """Ids drawn in the frame before and absent now, in rising order."""
    return sorted(set(int(i) for i in before) - set(int(i) for i in now))


def skeleton_frames(skeletons) -> list:
    """``[(timestamp_s, track_ids, joints_m)]``: the rows of a per-person skeleton file, grouped by frame.

    Rows of one frame share its ``frame_index`` (``fmcw pose predict --tracks`` writes one row per frame and
    active track); frames come in the order of the file's frame indices.
    """
    index = np.asarray(skeletons.frame_index)
    out = []
    for f in np.unique(index):
        rows = np.flatnonzero(index == f)
        out.append((float(skeletons.times_s[rows[0]]), np.asarray(skeletons.track_id)[rows].astype(np.int64),
                    skeletons.joints_m[rows]))
    return out
