"""The mmPose-NLP recordings as a :class:`~pose.data.PoseDataset` (``--data mmpose-nlp``).

Decoding, sequences, clipped joints and repeated radar frames are done by
:mod:`pose.nlp`; this module turns its :class:`~pose.nlp.NlpData` into the
common dataset type:

- one 3-D cloud per row (the two radars' points were fused into one voxel
  grid by the lab), so both images are projections of ``clouds``;
- points relative to their own centroid (``frame="centroid"``, default) or
  in the sensor frame (``frame="sensor"``: ``Centroid_GT`` added);
- ``power_db`` and ``velocity_mps`` are 0: the files carry neither;
- joints relative to the skeleton's 25-joint mean; ``centroid_relative`` is
  True, so evaluation should align centroids (``--align centroid``);
- ``sequence`` = the ``Frames_bifurcation`` sequence; ``timestamp_s`` = row
  within its sequence / 30 Hz (rows come at the Kinect's rate);
- per-row extras in :class:`NlpPoseDataset`: ``radar_frame`` (rows repeating
  a radar frame share an id) and ``clipped`` (a joint on the grid's edge).

``subjects`` is not meaningful (the files carry no subject ids). ``parts``
chooses rows:

``"train"``, ``"test"``
    all of ``Data_Tr.mat`` / ``Data_Test.mat``;
``"fit"``, ``"holdout"``
    ``Data_Tr.mat`` without / only its held-out sequences: a fixed
    sequence-wise draw (:func:`pose.nlp.split_sequences` with
    ``HOLDOUT_FRACTION`` = 0.2 and ``HOLDOUT_SEED`` = 0: 17 of the 88
    sequences, 2674 rows), so that a model trained on ``fit`` is scored on
    sequences, and radar frames, it never saw.

The dataset's ``meta["default_split"]`` is ``"sequence"``: validation
splits hold out whole sequences, since neighbouring rows share radar frames.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import nlp
from ..errors import DatasetError
from ..nlp import load_mat_checked  # noqa: F401 - re-exported: the untrusted MATLAB reader (pose.nlp)
from .dataset import CLOUD_COLUMNS, Clouds, PoseDataset

__all__ = ["NlpPoseDataset", "load_mmpose_nlp", "is_mmpose_nlp", "to_pose_dataset", "load_mat_checked",
           "ROW_RATE_HZ", "PARTS", "HOLDOUT_FRACTION", "HOLDOUT_SEED"]

#: Rows come at the Kinect V2's frame rate.
ROW_RATE_HZ = 30.0
#: The radars' frame rate (the profiles in cfg/mmpose_nlp/).
RADAR_RATE_HZ = 20.0
#: Named parts accepted by :func:`load_mmpose_nlp`.
PARTS = ("train", "test", "fit", "holdout")
#: The fixed held-out draw of ``Data_Tr.mat`` behind the ``fit`` / ``holdout`` parts.
HOLDOUT_FRACTION = 0.2
HOLDOUT_SEED = 0


@dataclass
class NlpPoseDataset(PoseDataset):
    """A :class:`PoseDataset` with the per-row facts of mmPose-NLP.

    Parameters
    ----------
    radar_frame : numpy.ndarray, optional
        int64 ``(n_frames,)``: id of the distinct radar frame of each row
        (rows repeating the previous row's radar frame share it). Default:
        every row its own.
    clipped : numpy.ndarray, optional
        bool ``(n_frames,)``: a joint of the row lies on a face of the voxel grid.
    """

    radar_frame: np.ndarray | None = None
    clipped: np.ndarray | None = None

    def __post_init__(self):
        super().__post_init__()
        n = len(self)
        self.radar_frame = self._column(self.radar_frame, np.int64, np.arange(n, dtype=np.int64), "radar_frame")
        self.clipped = self._column(self.clipped, bool, np.zeros(n, bool), "clipped")

    def take(self, indices, name: str | None = None) -> "NlpPoseDataset":
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        base = super().take(idx, name)
        return NlpPoseDataset(
            clouds=base.clouds, joints_m=base.joints_m, clouds_xz=base.clouds_xz,
            timestamp_s=base.timestamp_s, subject=base.subject, sequence=base.sequence,
            name=base.name, meta=base.meta, centroid_relative=base.centroid_relative,
            radar_frame=self.radar_frame[idx], clipped=self.clipped[idx],
        )

    def summary(self) -> dict:
        out = super().summary()
        rep = np.zeros(len(self), bool)
        rep[1:] = self.radar_frame[1:] == self.radar_frame[:-1]
        out["n_radar_frames"] = int(np.unique(self.radar_frame).size)
        out["n_repeated_rows"] = int(rep.sum())
        out["n_clipped_rows"] = int(self.clipped.sum())
        return out


def to_pose_dataset(data: "nlp.NlpData", *, frame: str = "centroid", name: str = "mmpose-nlp",
                    meta: dict | None = None) -> NlpPoseDataset:
    """Convert decoded :class:`pose.nlp.NlpData` rows to an :class:`NlpPoseDataset`."""
    if frame not in ("centroid", "sensor"):
        raise DatasetError(f"frame = {frame!r} is unknown; allowed: ('centroid', 'sensor')")
    n = len(data)
    counts = data.n_points.astype(np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    slots = np.arange(data.points_m.shape[1])[None, :] < counts[:, None]
    xyz = data.points_m[slots]  # row-major: frame by frame, points in stored order
    if frame == "sensor":
        xyz = xyz + np.repeat(data.centroid_m, counts, axis=0)
    pts = np.zeros((xyz.shape[0], len(CLOUD_COLUMNS)), np.float32)
    pts[:, :3] = xyz
    # row position within its sequence -> time at the Kinect's rate
    t = np.zeros(n, np.float64)
    if n:
        starts = np.r_[True, data.sequence[1:] != data.sequence[:-1]]
        first = np.maximum.accumulate(np.where(starts, np.arange(n), 0))
        t = (np.arange(n) - first) / ROW_RATE_HZ
    info = {"frame": frame, "row_rate_hz": ROW_RATE_HZ, "radar_rate_hz": RADAR_RATE_HZ,
            "joint_grid_m": nlp.VOXEL_SIZE_M,  # joints are voxel centres, on a lattice of this step (pose.evaluate)
            "default_split": "sequence", "notes": list(data.notes), **data.summary()}
    if meta:
        info.update(meta)
    return NlpPoseDataset(
        clouds=Clouds(pts, offsets),
        joints_m=data.joints_m,
        timestamp_s=t,
        subject=np.zeros(n, np.int64),
        sequence=data.sequence.astype(np.int64),
        name=name,
        meta=info,
        centroid_relative=True,
        radar_frame=data.radar_frame,
        clipped=data.clipped,
    )


def is_mmpose_nlp(path) -> bool:
    """True for a folder holding ``Data_Tr.mat`` or ``Data_Test.mat``, or such a file."""
    p = Path(path)
    names = set(nlp.FILE_NAMES.values())
    if p.is_file():
        return p.name in names
    return p.is_dir() and any((p / n).is_file() for n in names)


def load_mmpose_nlp(path=None, *, subjects=None, parts=None, frame: str = "centroid",
                    drop_clipped: bool = False) -> NlpPoseDataset:
    """Load mmPose-NLP rows as a dataset.

    Parameters
    ----------
    path : path-like, optional
        Folder with ``Data_Tr.mat`` / ``Data_Test.mat`` or one such file;
        default the registry's ``mmpose-nlp`` (``$FMCW_DATA/mmpose_nlp``, else the download cache).
    subjects : optional
        Must be None (or ``[0]``): the files carry no subject ids.
    parts : sequence of str, optional
        Any of :data:`PARTS` (see the module docstring); default every file present.
    frame : {"centroid", "sensor"}
        Points relative to their centroid (as stored) or in the sensor frame.
    drop_clipped : bool
        Leave out rows with a joint on the grid's edge (about 2 %).
    """
    if subjects is not None and [int(s) for s in subjects] != [0]:
        raise DatasetError(f"subjects = {list(subjects)}: mmPose-NLP files carry no subject ids (use all)")
    wanted = None if parts is None else ([parts] if isinstance(parts, str) else list(parts))
    if wanted is not None:
        unknown = [p for p in wanted if p not in PARTS]
        if unknown or not wanted:
            raise DatasetError(f"parts = {wanted}: mmpose-nlp parts are {PARTS}")
        if "train" in wanted and ({"fit", "holdout"} & set(wanted)):
            raise DatasetError(f"parts = {wanted}: 'train' already holds 'fit' and 'holdout'")
    files = None
    if wanted is not None:
        files = [s for s in ("train", "test") if s in wanted or (s == "train" and {"fit", "holdout"} & set(wanted))]
    data = nlp.load_mmpose_nlp(path, subsets=files)
    if wanted is not None and {"fit", "holdout"} & set(wanted):
        from_train = np.flatnonzero(data.subset == "train")
        tr = data.take(from_train)
        fit_rows, hold_rows = nlp.split_sequences(tr, HOLDOUT_FRACTION, HOLDOUT_SEED)
        rows = []
        if "fit" in wanted:
            rows.append(from_train[fit_rows])
        if "holdout" in wanted:
            rows.append(from_train[hold_rows])
        if "test" in wanted:
            rows.append(np.flatnonzero(data.subset == "test"))
        data = data.take(np.sort(np.concatenate(rows)))
    source = str(path) if path is not None else str(nlp.default_folder())
    what = "all" if wanted is None else ",".join(wanted)
    ds = to_pose_dataset(data, frame=frame, name=f"mmpose-nlp {what}", meta={"source": source, "parts": what})
    if drop_clipped:
        ds = ds.take(np.flatnonzero(~ds.clipped))
        ds.meta = {**ds.meta, "dropped_clipped_rows": int(data.clipped.sum())}
    return ds
