"""The mmPose-NLP recordings: two-radar voxel point clouds with Kinect V2 skeletons.

The lab that wrote the mm-Pose paper published, with its mmPose-NLP work
(Sengupta and Cao, arXiv 2107.10327), MATLAB files ``Data_Tr.mat`` and
``Data_Test.mat`` holding two-radar (TI AWR1843) point clouds and Kinect V2
skeletons of the paper's own motions. This module reads them.

Layout of a file (MATLAB 5, read with :func:`scipy.io.loadmat`):

- ``Input_ML`` ``(n_rows, 1, 90)`` uint16: per row up to 90 voxel indices of
  radar points, 0 = padding (trailing).
- ``Output_GT`` ``(n_rows, 25)`` uint16: the voxel index of each Kinect V2
  joint (Kinect order, :mod:`pose.skeleton`).
- ``Centroid_GT`` ``(n_rows, 3)`` float64, metres, (depth, horizontal,
  vertical): the centroid of the row's radar points in the sensor frame.
- ``Frames_bifurcation`` ``(n_sequences, 2)``: first and last row (1-based,
  inclusive) of each continuous sequence. Optional here; a file without it is
  read as one sequence. The published ``Data_Test.mat`` (1,166 rows) carries
  ``Data_Tr.mat``'s table (88 ranges, of which only the first 7 lie inside
  it): ranges that end beyond the file's rows are left out with a
  :class:`NlpTableWarning` that counts them (and a note), and the rows they
  would have covered are dropped like any row outside the table.

Decoding. Indices are MATLAB 1-based linear indices into a 29 × 35 × 45 grid
of 5 cm voxels, depth varying fastest. For ``i > 0`` and ``k = i - 1``::

    depth      = -0.70 + 0.05 * (k mod 29)
    horizontal = -0.85 + 0.05 * ((k div 29) mod 35)
    vertical   = -1.10 + 0.05 * (k div 1015)

Horizontal is positive towards the sensors' left, so in the toolkit's axes
(x right of the board, y depth, z up): ``x = -horizontal``, ``y = depth``,
``z = vertical``. Points come relative to their own centroid (add
:attr:`NlpData.centroid_m` to get them in the sensor frame); joints come
relative to the mean of the 25 joints, which is not stored, so absolute joint
positions cannot be recovered and errors must be centroid-aligned.

Rows come at the Kinect's 30 Hz while the radars run at 20 Hz, so about a
third of consecutive rows repeat the previous row's radar frame. Such rows
are kept; :attr:`NlpData.radar_frame` numbers the distinct radar frames so
that a split never puts one radar frame on both sides, and
:func:`split_sequences` holds out whole sequences only.

Examples
--------
>>> decode_voxel_indices(np.array([1, 0]))  # doctest: +NORMALIZE_WHITESPACE
array([[ 0.85, -0.7 , -1.1 ],
       [  nan,   nan,   nan]])
"""

from __future__ import annotations

import math
import os
import struct
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fmcw.errors import FmcwError, ParameterError
from fmcw.limits import check_limit, current_limits
from fmcw.untrusted import open_untrusted

from .errors import DatasetError

__all__ = [
    "GRID_SHAPE",
    "VOXEL_SIZE_M",
    "GRID_ORIGIN_M",
    "MAX_POINTS",
    "FILE_NAMES",
    "DATASET_NAME",
    "NlpFormatError",
    "NlpTableWarning",
    "NlpData",
    "decode_voxel_indices",
    "voxel_at_grid_edge",
    "default_folder",
    "read_mat",
    "load_mmpose_nlp",
    "split_sequences",
    "shared_radar_frames",
]

#: Voxels along (depth, horizontal, vertical); depth varies fastest.
GRID_SHAPE = (29, 35, 45)
#: Edge of a voxel, metres.
VOXEL_SIZE_M = 0.05
#: Centre of voxel (0, 0, 0) in (depth, horizontal, vertical), metres.
GRID_ORIGIN_M = (-0.70, -0.85, -1.10)
#: Largest valid 1-based index.
_MAX_INDEX = GRID_SHAPE[0] * GRID_SHAPE[1] * GRID_SHAPE[2]
#: Point slots per row in the published files.
MAX_POINTS = 90
#: File name per subset, in the order they are read.
FILE_NAMES = {"train": "Data_Tr.mat", "test": "Data_Test.mat"}
#: Name of the dataset in :mod:`fmcw.datasets`.
DATASET_NAME = "mmpose-nlp"
_N_JOINTS = 25


class NlpFormatError(DatasetError, ValueError):
    """A ``Data_Tr.mat`` / ``Data_Test.mat`` file does not have the published layout."""


class NlpTableWarning(UserWarning):
    """A file's ``Frames_bifurcation`` holds ranges beyond its rows (they are left out, counted)."""


# --------------------------------------------------------------------------- decoding


def decode_voxel_indices(indices):
    """Return voxel centres in the toolkit's axes for 1-based linear voxel indices.

    Parameters
    ----------
    indices : array_like of int, shape ``(...)``
        MATLAB 1-based linear indices into the 29 × 35 × 45 grid; 0 means
        padding.

    Returns
    -------
    numpy.ndarray, float64, shape ``(..., 3)``
        ``(x, y, z)`` in metres: x = −horizontal, y = depth, z = vertical;
        NaN where the index is 0.

    Raises
    ------
    ParameterError
        If an index is negative or above 29·35·45 = 45675.

    Examples
    --------
    >>> centre = 1 + 14 + 29 * 17 + 1015 * 22  # voxel (14, 17, 22): the grid's origin
    >>> decode_voxel_indices([centre]).round(6) + 0.0
    array([[0., 0., 0.]])
    """
    idx = np.asarray(indices)
    if idx.dtype.kind not in "iu":
        if idx.dtype.kind != "f" or (idx.size and not np.all(np.isfinite(idx) & (idx == np.round(idx)))):
            raise ParameterError(
                f"indices must be integers (1-based voxel indices, 0 = padding), got dtype {idx.dtype}"
            )
    idx = idx.astype(np.int64)
    if idx.size:
        low, high = int(idx.min()), int(idx.max())
        if low < 0 or high > _MAX_INDEX:
            bad = low if low < 0 else high
            raise ParameterError(
                f"voxel index = {bad} is outside the allowed range [0, {_MAX_INDEX}] "
                f"(1-based index into a {GRID_SHAPE[0]}x{GRID_SHAPE[1]}x{GRID_SHAPE[2]} grid, 0 = padding)"
            )
    k = idx - 1
    n_d, n_h, _ = GRID_SHAPE
    depth = GRID_ORIGIN_M[0] + VOXEL_SIZE_M * (k % n_d)
    horizontal = GRID_ORIGIN_M[1] + VOXEL_SIZE_M * ((k // n_d) % n_h)
    vertical = GRID_ORIGIN_M[2] + VOXEL_SIZE_M * (k // (n_d * n_h))
    out = np.stack([-horizontal, depth, vertical], axis=-1)
    out[idx == 0] = np.nan
    return out


def voxel_at_grid_edge(indices):
    """True where a (non-zero) voxel index lies on a face of the grid.

    A joint on a face of the 29 × 35 × 45 grid was probably clipped there
    (the feet at −1.10 m vertical, or a Kinect glitch at ±0.70 m depth).

    Parameters
    ----------
    indices : array_like of int, shape ``(...)``

    Returns
    -------
    numpy.ndarray of bool, shape ``(...)``

    Examples
    --------
    >>> voxel_at_grid_edge([1, 0, 1 + 14 + 29 * 17 + 1015 * 22]).tolist()
    [True, False, False]
    """
    idx = np.asarray(indices).astype(np.int64)
    k = idx - 1
    n_d, n_h, n_v = GRID_SHAPE
    d = k % n_d
    h = (k // n_d) % n_h
    v = k // (n_d * n_h)
    edge = (d == 0) | (d == n_d - 1) | (h == 0) | (h == n_h - 1) | (v == 0) | (v == n_v - 1)
    return edge & (idx > 0)


# --------------------------------------------------------------------------- container


@dataclass
class NlpData:
    """Decoded mmPose-NLP rows. Every per-row array has ``n_rows`` first.

    Attributes
    ----------
    points_m : numpy.ndarray, float32, ``(n_rows, max_points, 3)``
        Radar points ``(x, y, z)`` relative to the row's point centroid,
        metres, toolkit axes; slots past ``n_points`` are NaN.
    n_points : numpy.ndarray, int32, ``(n_rows,)``
        Points in each row (7 to 88 in the published training file).
    joints_m : numpy.ndarray, float32, ``(n_rows, 25, 3)``
        Kinect V2 joints relative to the skeleton's 25-joint mean (as
        stored: the mean of the decoded, 5 cm-quantised joints is within a
        centimetre or two of zero), metres, toolkit axes.
    centroid_m : numpy.ndarray, float64, ``(n_rows, 3)``
        Centroid of the row's radar points in the sensor frame, toolkit axes;
        ``points_m + centroid_m[:, None]`` are the points in the sensor frame.
        It carries no skeleton information.
    sequence : numpy.ndarray, int32, ``(n_rows,)``
        Index of the continuous sequence the row belongs to (0-based, unique
        across files).
    radar_frame : numpy.ndarray, int64, ``(n_rows,)``
        Id of the distinct radar frame of the row: consecutive rows of one
        sequence with identical ``Input_ML`` share an id.
    clipped_joints : numpy.ndarray of bool, ``(n_rows, 25)``
        Joints on a face of the voxel grid.
    source_row : numpy.ndarray, int64, ``(n_rows,)``
        1-based row number in its file (as ``Frames_bifurcation`` counts).
    subset : numpy.ndarray of str, ``(n_rows,)``
        ``"train"`` (``Data_Tr.mat``) or ``"test"`` (``Data_Test.mat``).
    sequence_bounds : numpy.ndarray, int64, ``(n_sequences, 2)``
        First and last position (0-based, inclusive) of each sequence in
        this object's rows, in ``sequence`` order (``-1`` where a sequence
        has no rows left after :meth:`take`).
    """

    points_m: np.ndarray
    n_points: np.ndarray
    joints_m: np.ndarray
    centroid_m: np.ndarray
    sequence: np.ndarray
    radar_frame: np.ndarray
    clipped_joints: np.ndarray
    source_row: np.ndarray
    subset: np.ndarray
    notes: list = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.n_points.shape[0])

    @property
    def n_rows(self) -> int:
        return len(self)

    @property
    def clipped(self) -> np.ndarray:
        """Rows with at least one clipped joint, bool ``(n_rows,)``."""
        return self.clipped_joints.any(axis=1)

    @property
    def sequences(self) -> np.ndarray:
        """Sorted distinct sequence ids present."""
        return np.unique(self.sequence)

    @property
    def n_sequences(self) -> int:
        return int(self.sequences.size)

    @property
    def n_radar_frames(self) -> int:
        """Distinct radar frames among the rows."""
        return int(np.unique(self.radar_frame).size)

    @property
    def repeated(self) -> np.ndarray:
        """Rows whose radar frame is the same as the previous row's, bool ``(n_rows,)``."""
        rep = np.zeros(len(self), dtype=bool)
        rep[1:] = self.radar_frame[1:] == self.radar_frame[:-1]
        return rep

    @property
    def sequence_bounds(self) -> np.ndarray:
        seqs = self.sequences
        out = np.empty((seqs.size, 2), dtype=np.int64)
        for j, s in enumerate(seqs):
            where = np.flatnonzero(self.sequence == s)
            out[j] = where[0], where[-1]
        return out

    def points_list(self, sensor_frame: bool = False):
        """The points of each row as a list of ``(n_points, 3)`` float32 arrays.

        Parameters
        ----------
        sensor_frame : bool
            Add the row's centroid (points in the sensor frame) when True.
        """
        out = []
        for r in range(len(self)):
            p = self.points_m[r, : self.n_points[r]]
            if sensor_frame:
                p = (p + self.centroid_m[r]).astype(np.float32)
            out.append(p)
        return out

    def take(self, rows) -> "NlpData":
        """A new :class:`NlpData` of the given rows (indices or boolean mask)."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            if rows.shape != (len(self),):
                raise ParameterError(f"rows mask has shape {rows.shape}, expected ({len(self)},)")
            rows = np.flatnonzero(rows)
        return NlpData(
            points_m=self.points_m[rows],
            n_points=self.n_points[rows],
            joints_m=self.joints_m[rows],
            centroid_m=self.centroid_m[rows],
            sequence=self.sequence[rows],
            radar_frame=self.radar_frame[rows],
            clipped_joints=self.clipped_joints[rows],
            source_row=self.source_row[rows],
            subset=self.subset[rows],
            notes=list(self.notes),
        )

    def summary(self) -> dict:
        """Counts for reports: rows, sequences, radar frames, clipped and repeated rows."""
        n = len(self)
        return {
            "n_rows": n,
            "n_sequences": self.n_sequences,
            "n_radar_frames": self.n_radar_frames,
            "n_repeated_rows": int(self.repeated.sum()),
            "n_clipped_rows": int(self.clipped.sum()),
            "points_per_row": [int(self.n_points.min()), int(self.n_points.max())] if n else [0, 0],
        }


# --------------------------------------------------------------------------- reading


def default_folder() -> Path:
    """The dataset's folder, from the registry (:func:`fmcw.datasets.dataset_path`).

    That is ``$FMCW_DATA/mmpose_nlp`` when present, else the download cache
    (``fmcw data fetch mmpose-nlp``).

    Raises
    ------
    FmcwError
        If neither holds the dataset (the message names the command to fetch it).
    """
    from fmcw.datasets import use_dataset

    return use_dataset(DATASET_NAME)


def _get(mat, name, path):
    if name not in mat:
        present = sorted(k for k in mat if not k.startswith("__"))
        raise NlpFormatError(f"{path}: variable {name!r} is missing (variables present: {present})")
    return np.asarray(mat[name])


def _integer_array(a, name, path):
    if a.dtype.kind in "iu":
        return a.astype(np.int64)
    if a.dtype.kind == "f" and a.size and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
        return a.astype(np.int64)
    if a.dtype.kind == "f" and a.size == 0:
        return a.astype(np.int64)
    raise NlpFormatError(f"{path}: {name} must hold integer voxel indices, got dtype {a.dtype}")


def _check_indices(a, name, path):
    if a.size and (a.min() < 0 or a.max() > _MAX_INDEX):
        bad = int(a.min()) if a.min() < 0 else int(a.max())
        raise NlpFormatError(
            f"{path}: {name} holds voxel index {bad}, outside the allowed range [0, {_MAX_INDEX}]"
        )


def read_mat(path, subset: str = "train", *, first_sequence: int = 0, first_radar_frame: int = 0):
    """Read and decode one ``Data_Tr.mat`` / ``Data_Test.mat`` file.

    Parameters
    ----------
    path : str or Path
        The ``.mat`` file.
    subset : str
        Label stored in :attr:`NlpData.subset` (``"train"`` or ``"test"``).
    first_sequence, first_radar_frame : int
        Offsets added to the sequence and radar-frame ids (so ids stay unique
        when several files are joined).

    Returns
    -------
    NlpData
        Only rows inside the ``Frames_bifurcation`` sequences (all rows, as
        one sequence, when the file has no ``Frames_bifurcation``).

    Raises
    ------
    NlpFormatError
        If the file is not a MATLAB file of the published layout.
    """
    path = Path(path)
    mat = load_mat_checked(path, ("Input_ML", "Output_GT", "Centroid_GT", "Frames_bifurcation"))
    notes = []

    inp = _integer_array(_get(mat, "Input_ML", path), "Input_ML", path)
    if inp.ndim == 3:
        if inp.shape[1] != 1:
            raise NlpFormatError(
                f"{path}: Input_ML has shape {inp.shape}; only the 1-frame layout (n_rows, 1, n_slots) "
                "is supported"
            )
        inp = inp[:, 0, :]
    if inp.ndim != 2:
        raise NlpFormatError(f"{path}: Input_ML has shape {inp.shape}, expected (n_rows, 1, n_slots)")
    n_rows, n_slots = inp.shape
    _check_indices(inp, "Input_ML", path)

    out = _integer_array(_get(mat, "Output_GT", path), "Output_GT", path)
    if out.shape != (n_rows, _N_JOINTS):
        raise NlpFormatError(f"{path}: Output_GT has shape {out.shape}, expected ({n_rows}, {_N_JOINTS})")
    _check_indices(out, "Output_GT", path)
    if out.size and out.min() == 0:
        raise NlpFormatError(f"{path}: Output_GT holds index 0 (padding) for a joint")

    cen = np.asarray(_get(mat, "Centroid_GT", path), dtype=np.float64)
    if cen.shape != (n_rows, 3):
        raise NlpFormatError(f"{path}: Centroid_GT has shape {cen.shape}, expected ({n_rows}, 3)")

    if "Frames_bifurcation" in mat:
        fb = _integer_array(np.asarray(mat["Frames_bifurcation"]), "Frames_bifurcation", path)
        if fb.ndim != 2 or fb.shape[1] != 2:
            raise NlpFormatError(f"{path}: Frames_bifurcation has shape {fb.shape}, expected (n_sequences, 2)")
        for j, (a, b) in enumerate(fb):
            if not 1 <= a <= b:
                raise NlpFormatError(
                    f"{path}: Frames_bifurcation[{j}] = ({a}, {b}) is not a 1-based inclusive row range "
                    f"(1 <= first <= last)"
                )
        # The published Data_Test.mat carries Data_Tr.mat's table (88 ranges over 14,120 rows) although it
        # holds 1,166 rows: keep the ranges inside the file, count and report the others.
        inside = fb[:, 1] <= n_rows
        if not inside.all():
            if not inside.any():
                raise NlpFormatError(
                    f"{path}: none of the {fb.shape[0]} Frames_bifurcation ranges lies within the file's rows "
                    f"[1, {n_rows}] (the first is ({fb[0, 0]}, {fb[0, 1]})): not this file's sequence table"
                )
            text = (f"{path.name}: {int((~inside).sum())} of {fb.shape[0]} Frames_bifurcation ranges end beyond "
                    f"the file's {n_rows} rows (the table of another file?); kept the {int(inside.sum())} "
                    "ranges inside it")
            notes.append(text)
            warnings.warn(text, NlpTableWarning, stacklevel=2)
            fb = fb[inside]
        order = np.argsort(fb[:, 0], kind="stable")
        fb_sorted = fb[order]
        if np.any(fb_sorted[1:, 0] <= fb_sorted[:-1, 1]):
            raise NlpFormatError(f"{path}: sequences in Frames_bifurcation overlap")
    else:
        fb = np.array([[1, n_rows]], dtype=np.int64) if n_rows else np.zeros((0, 2), dtype=np.int64)
        notes.append(f"{path.name}: no Frames_bifurcation; read as one sequence")

    rows_list, seq_list = [], []
    for j, (a, b) in enumerate(fb):
        rows_list.append(np.arange(a - 1, b))
        seq_list.append(np.full(b - a + 1, first_sequence + j, dtype=np.int32))
    rows = np.concatenate(rows_list) if rows_list else np.zeros(0, dtype=np.int64)
    sequence = np.concatenate(seq_list) if seq_list else np.zeros(0, dtype=np.int32)
    dropped = n_rows - rows.size
    if dropped:
        notes.append(f"{path.name}: {dropped} rows outside Frames_bifurcation dropped")

    inp = inp[rows]
    # Padding must be trailing; compact any row where it is not (counted).
    valid = inp > 0
    n_points = valid.sum(axis=1).astype(np.int32)
    trailing = np.arange(n_slots)[None, :] < n_points[:, None]
    not_trailing = np.flatnonzero(np.any(valid != trailing, axis=1))
    if not_trailing.size:
        notes.append(f"{path.name}: {not_trailing.size} rows had padding before points; compacted")
        for r in not_trailing:
            v = inp[r][inp[r] > 0]
            inp[r] = 0
            inp[r, : v.size] = v

    points = decode_voxel_indices(inp).astype(np.float32)
    joints = decode_voxel_indices(out[rows]).astype(np.float32)
    clipped = voxel_at_grid_edge(out[rows])
    c = cen[rows]
    centroid = np.stack([-c[:, 1], c[:, 0], c[:, 2]], axis=1)

    # Distinct radar frames: a new id unless the row repeats the previous row of its sequence.
    new = np.ones(rows.size, dtype=bool)
    if rows.size > 1:
        same_inp = np.all(inp[1:] == inp[:-1], axis=1)
        same_seq = sequence[1:] == sequence[:-1]
        new[1:] = ~(same_inp & same_seq)
    radar_frame = first_radar_frame + np.cumsum(new) - 1

    return NlpData(
        points_m=points,
        n_points=n_points,
        joints_m=joints,
        centroid_m=centroid,
        sequence=sequence,
        radar_frame=radar_frame.astype(np.int64),
        clipped_joints=clipped,
        source_row=(rows + 1).astype(np.int64),
        subset=np.full(rows.size, subset, dtype="<U5"),
        notes=notes,
    )


def _concat(parts):
    if len(parts) == 1:
        return parts[0]
    width = max(p.points_m.shape[1] for p in parts)

    def pad(p):
        if p.points_m.shape[1] == width:
            return p.points_m
        extra = np.full((len(p), width - p.points_m.shape[1], 3), np.nan, dtype=np.float32)
        return np.concatenate([p.points_m, extra], axis=1)

    return NlpData(
        points_m=np.concatenate([pad(p) for p in parts]),
        n_points=np.concatenate([p.n_points for p in parts]),
        joints_m=np.concatenate([p.joints_m for p in parts]),
        centroid_m=np.concatenate([p.centroid_m for p in parts]),
        sequence=np.concatenate([p.sequence for p in parts]),
        radar_frame=np.concatenate([p.radar_frame for p in parts]),
        clipped_joints=np.concatenate([p.clipped_joints for p in parts]),
        source_row=np.concatenate([p.source_row for p in parts]),
        subset=np.concatenate([p.subset for p in parts]),
        notes=[n for p in parts for n in p.notes],
    )


def load_mmpose_nlp(path=None, subsets=None) -> NlpData:
    """Load the mmPose-NLP data of a folder (or one ``.mat`` file).

    Parameters
    ----------
    path : str or Path, optional
        A folder holding ``Data_Tr.mat`` and/or ``Data_Test.mat``, or one such
        file. Default :func:`default_folder` (``$FMCW_DATA/mmpose_nlp``).
    subsets : sequence of str, optional
        ``"train"`` and/or ``"test"``; default every file present in the folder.

    Returns
    -------
    NlpData
        Rows of the sequences of every file read, in file order
        (``Data_Tr.mat`` first); sequence and radar-frame ids are unique across
        files.

    Raises
    ------
    FmcwError
        If the folder holds none of the requested files.
    NlpFormatError
        If a file does not have the published layout.
    """
    if path is None:
        path = default_folder()
    path = Path(path)
    if subsets is not None:
        subsets = [subsets] if isinstance(subsets, str) else list(subsets)
        for s in subsets:
            if s not in FILE_NAMES:
                raise ParameterError(f"subset = {s!r} is not one of {sorted(FILE_NAMES)}")
    if path.is_file():
        label = next((k for k, v in FILE_NAMES.items() if v == path.name), "train")
        return read_mat(path, label)
    if not path.is_dir():
        raise FmcwError(f"{path} does not exist (expected a folder holding {' or '.join(FILE_NAMES.values())})")
    wanted = subsets if subsets is not None else list(FILE_NAMES)
    parts = []
    for s in wanted:
        f = path / FILE_NAMES[s]
        if not f.is_file():
            if subsets is not None:
                raise FmcwError(f"{f} does not exist")
            continue
        first_seq = int(parts[-1].sequence.max()) + 1 if parts and len(parts[-1]) else 0
        first_rf = int(parts[-1].radar_frame.max()) + 1 if parts and len(parts[-1]) else 0
        parts.append(read_mat(f, s, first_sequence=first_seq, first_radar_frame=first_rf))
    if not parts:
        raise FmcwError(f"{path} holds neither {FILE_NAMES['train']} nor {FILE_NAMES['test']}")
    return _concat(parts)


# --------------------------------------------------------------------------- splits


def split_sequences(data, val_fraction: float = 0.2, seed=0):
    """Hold out whole sequences: return ``(train_rows, val_rows)`` index arrays.

    The sequences, in recording order, are cut into consecutive blocks of
    ``round(1 / val_fraction)``; one sequence is drawn from each block (and
    from a final partial block with the remaining probability), so the
    held-out sequences spread over the recording (the motions were recorded
    one after another) while the draw is seeded.

    Parameters
    ----------
    data : NlpData or PoseDataset
        Anything with a per-row ``sequence`` array.
    val_fraction : float
        Fraction of sequences held out, in (0, 0.5].
    seed : int or numpy.random.Generator

    Returns
    -------
    train_rows, val_rows : numpy.ndarray of int64
        Row indices into ``data``; no sequence and no radar frame is on both sides.
    """
    if not 0.0 < float(val_fraction) <= 0.5:
        raise ParameterError(f"val_fraction = {val_fraction!r} is outside the allowed range (0, 0.5]")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    seqs = np.unique(np.asarray(data.sequence))
    if seqs.size < 2:
        raise ParameterError(f"data has {seqs.size} sequence(s); a sequence-wise split needs at least 2")
    block = max(2, int(round(1.0 / float(val_fraction))))
    held = []
    for start in range(0, seqs.size, block):
        chunk = seqs[start : start + block]
        if chunk.size < block and rng.random() >= chunk.size / block:
            continue
        held.append(chunk[rng.integers(chunk.size)])
    if not held:
        held.append(seqs[rng.integers(seqs.size)])
    if len(held) == seqs.size:
        held = held[:-1]
    val_mask = np.isin(data.sequence, np.asarray(held))
    train_rows = np.flatnonzero(~val_mask)
    val_rows = np.flatnonzero(val_mask)
    return train_rows, val_rows


def shared_radar_frames(data, rows_a, rows_b) -> int:
    """Number of distinct radar frames that appear in both row sets (0 for an honest split).

    ``data`` is anything with a per-row ``radar_frame`` array (:class:`NlpData`,
    :class:`pose.data.mmpose_nlp.NlpPoseDataset`).
    """
    a = np.unique(data.radar_frame[np.asarray(rows_a)])
    b = np.unique(data.radar_frame[np.asarray(rows_b)])
    return int(np.intersect1d(a, b).size)


# ------------------------------------------------------------------ the untrusted MATLAB reader

#: Bytes per element of the numeric MATLAB classes scipy decodes (anything else is refused).
_MAT_ITEM_BYTES = {"double": 8, "single": 4, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4,
                   "uint32": 4, "int64": 8, "uint64": 8, "logical": 1}
#: What scipy.io raises on bytes it cannot decode (corrupt deflate data, cut tags, absurd sizes).
_MAT_DECODE_ERRORS = (ValueError, TypeError, KeyError, IndexError, EOFError, OSError, zlib.error,
                      struct.error, UnicodeDecodeError, OverflowError, NotImplementedError, AttributeError)



def load_mat_checked(path, variable_names, *, limits=None) -> dict:
    """The numeric variables ``variable_names`` of a MATLAB 5 file, read as untrusted input.

    The file is opened without blocking (a FIFO or device is refused); the
    shapes the file *declares* (:func:`scipy.io.whosmat`) are checked against
    ``max_array_bytes`` (``--max-array-mb``) before any variable is decoded;
    only the variables asked for are decoded; any decoding failure (corrupt
    deflate data, cut tags) becomes an :class:`~pose.NlpFormatError`
    naming the file. Variables that are absent are left out of the result.

    Parameters
    ----------
    path : path-like
    variable_names : sequence of str
    limits : fmcw.limits.Limits, optional
        Default :func:`fmcw.limits.current_limits`.

    Returns
    -------
    dict
        name -> numpy.ndarray (as :func:`scipy.io.loadmat` gives them).

    Raises
    ------
    FmcwError
        Missing file, not a regular file, a declared size over the limit
        (:class:`fmcw.limits.LimitError`), a non-numeric variable, undecodable bytes.
    """
    import scipy.io
    from scipy.io.matlab import MatReadError

    path = Path(path)
    limits = current_limits() if limits is None else limits
    wanted = list(variable_names)
    with open_untrusted(path, what="MATLAB file") as fh:
        size = os.fstat(fh.fileno()).st_size
        try:
            declared = scipy.io.whosmat(fh)
        except (MatReadError, *_MAT_DECODE_ERRORS) as exc:
            raise NlpFormatError(f"{path}: not a readable MATLAB 5 file ({type(exc).__name__}: {exc})") from None
        for name, shape, kind in declared:
            if name not in wanted:
                continue
            if kind not in _MAT_ITEM_BYTES:
                raise NlpFormatError(f"{path}: {name} is a MATLAB {kind} array; a numeric array is expected")
            n_bytes = math.prod(int(n) for n in shape) * _MAT_ITEM_BYTES[kind]
            check_limit("max_array_bytes", n_bytes, limits=limits,
                        what=f"{path}: {name} declares shape {tuple(shape)} of {kind} ({size}-byte file)")
        present = [name for name, _shape, _kind in declared if name in wanted]
        if not present:
            return {}
        _check_mat5_elements(fh, size, path, set(present))
        fh.seek(0)
        try:
            mat = scipy.io.loadmat(fh, variable_names=present)
        except (MatReadError, *_MAT_DECODE_ERRORS) as exc:
            raise NlpFormatError(f"{path}: not a readable MATLAB 5 file ({type(exc).__name__}: {exc})") from None
    return {k: v for k, v in mat.items() if not k.startswith("__")}


#: MAT-file 5 numeric data types (miINT8 ... miUINT64) -> bytes per element.
_MI_BYTES = {1: 1, 2: 1, 3: 2, 4: 2, 5: 4, 6: 4, 7: 4, 9: 8, 12: 8, 13: 8}
_MI_MATRIX, _MI_COMPRESSED = 14, 15


def _check_mat5_elements(fh, size, path, names) -> None:
    """Check the element tags of the variables ``names`` before scipy decodes them.

    scipy trusts the data-type tag and byte count of a variable's real part
    (a mutated tag has crashed the interpreter in ``read_var_array``), so
    they are read here first: the type must be numeric and the byte count
    must be exactly what the declared dimensions need. Compressed variables
    are inflated only as far as their tags (a few hundred bytes).
    """
    fh.seek(0)
    head = fh.read(128)
    if len(head) < 128 or head[126:128] not in (b"IM", b"MI"):
        raise NlpFormatError(f"{path}: not a MATLAB 5 file (no endian indicator)")
    end = "<" if head[126:128] == b"IM" else ">"
    pos = 128
    while pos + 8 <= size:
        fh.seek(pos)
        mdtype, nbytes = struct.unpack(end + "II", fh.read(8))
        body = pos + 8
        pos = body + nbytes + (-nbytes % 8 if mdtype != _MI_COMPRESSED else 0)
        if mdtype == _MI_COMPRESSED:
            inflater = zlib.decompressobj()
            try:
                prefix = inflater.decompress(fh.read(min(nbytes, 4096)), 4096)
            except zlib.error as exc:
                raise NlpFormatError(f"{path}: corrupt compressed variable at byte {body - 8} ({exc})") from None
            if len(prefix) < 8:
                continue  # too short to hold a variable: scipy's error, with its message
            mdtype, nbytes = struct.unpack(end + "II", prefix[:8])
            _check_matrix(prefix[8:], nbytes, mdtype, end, path, names, compressed=True)
        elif mdtype == _MI_MATRIX:
            _check_matrix(fh.read(min(nbytes, 4096)), nbytes, mdtype, end, path, names, compressed=False)


def _sub(data, at, end):
    """(mdtype, nbytes, payload offset, next offset) of the subelement at ``at``; small-element aware."""
    if at + 8 > len(data):
        return None
    word, nbytes = struct.unpack_from(end + "II", data, at)
    if word >> 16:  # small data element: 2 bytes type, 2 bytes count, 4 bytes data
        return word & 0xFFFF, word >> 16, at + 4, at + 8
    return word, nbytes, at + 8, at + 8 + nbytes + (-nbytes % 8)


def _check_matrix(data, total, mdtype, end, path, names, compressed):
    if mdtype != _MI_MATRIX:
        return
    flags, dims, name = _sub(data, 0, end), None, None
    if flags is None:
        return
    dims = _sub(data, flags[3], end)
    if dims is None or dims[0] != 5:
        return
    name = _sub(data, dims[3], end)
    if name is None:
        return
    label = bytes(data[name[2]:name[2] + name[1]]).decode("latin-1")
    if label not in names:
        return
    shape = struct.unpack_from(end + f"{dims[1] // 4}i", data, dims[2]) if dims[2] + dims[1] <= len(data) else ()
    real = _sub(data, name[3], end)
    if real is None:
        raise NlpFormatError(f"{path}: variable {label} is cut before its data")
    kind, nbytes = real[0], real[1]
    if kind not in _MI_BYTES:
        raise NlpFormatError(f"{path}: variable {label} stores its data as MAT type {kind}, not a numeric type")
    need = math.prod(max(0, n) for n in shape) * _MI_BYTES[kind]
    if nbytes != need or (not compressed and real[2] + nbytes > total):
        raise NlpFormatError(
            f"{path}: variable {label} holds {nbytes} bytes of data; its shape {tuple(shape)} needs {need}"
        )
