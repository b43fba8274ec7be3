"""People in the point cloud: a group tracker, tracks per frame with ids, and their files.

- :mod:`~fmcw.tracking.params`: :class:`TrackerParams`, the tracker's parameters
  (one frozen dataclass, TI's GTRACK names in its docstring).
- :mod:`~fmcw.tracking.group`: :class:`GroupTracker`, an EKF per person with
  gating on the group's spread, association by likelihood, allocation from
  moving points and the states detect → active → free, written from TI's
  documentation and the papers (not from TI's code).
- :mod:`~fmcw.tracking.nearest`: :class:`NearestNeighbourTracker`, the naive
  baseline (clusters and nearest-neighbour matching) the figures are compared with,
  and :func:`assign_by_depth` (R-2's points to R-1's tracks).
- :mod:`~fmcw.tracking.files`: TRACKS.npz, written and read (:func:`save_tracks`,
  :func:`load_tracks`).
- :mod:`~fmcw.tracking.metrics`: MOTA, IDF1, identity switches and position
  errors against ground truth, through motmetrics (optional extra ``tracking``).
"""

from .group import (MAX_TRACK_ID, POINT_NOT_ASSOCIATED, POINT_OUTSIDE, POINT_TOO_WEAK, STATE_ACTIVE, STATE_DETECT,
                    STATE_NAMES, TRACK_DTYPE, GroupTracker, TrackFrame)
from .files import TrackFile, load_tracks, save_tracks
from .nearest import NearestNeighbourTracker, assign_by_depth
from .params import MAX_BOXES, STATE_MODELS, TrackerParams, parse_box, scene_boxes_from_json

__all__ = [
    "TrackerParams",
    "STATE_MODELS",
    "parse_box",
    "scene_boxes_from_json",
    "MAX_BOXES",
    "GroupTracker",
    "TrackFrame",
    "TRACK_DTYPE",
    "STATE_NAMES",
    "STATE_DETECT",
    "STATE_ACTIVE",
    "POINT_TOO_WEAK",
    "POINT_OUTSIDE",
    "POINT_NOT_ASSOCIATED",
    "MAX_TRACK_ID",
    "NearestNeighbourTracker",
    "assign_by_depth",
    "save_tracks",
    "load_tracks",
    "TrackFile",
]
