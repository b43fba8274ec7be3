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

import math
import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmcw.limits import check_limit, current_limits
from fmcw.untrusted import open_untrusted

from .. import nlp
from ..errors import DatasetError
from .dataset import CLOUD_COLUMNS, Clouds, PoseDataset

__all__ = ["NlpPoseDataset", "load_mmpose_nlp", "is_mmpose_nlp", "to_pose_dataset", "load_mat_checked",
           "ROW_RATE_HZ", "PARTS", "HOLDOUT_FRACTION", "HOLDOUT_SEED"]

#: Bytes per element of the numeric MATLAB classes scipy decodes (anything else is refused).
_MAT_ITEM_BYTES = {"double": 8, "single": 4, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2, "int32": 4,
                   "uint32": 4, "int64": 8, "uint64": 8, "logical": 1}
#: What scipy.io raises on bytes it cannot decode (corrupt deflate data, cut tags, absurd sizes).
_MAT_DECODE_ERRORS = (ValueError, TypeError, KeyError, IndexError, EOFError, OSError, zlib.error,
                      struct.error, UnicodeDecodeError, OverflowError, NotImplementedError, AttributeError)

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


def load_mat_checked(path, variable_names, *, limits=None) -> dict:
    """The numeric variables ``variable_names`` of a MATLAB 5 file, read as untrusted input.

    The file is opened without blocking (a FIFO or device is refused); the
    shapes the file *declares* (:func:`scipy.io.whosmat`) are checked against
    ``max_array_bytes`` (``--max-array-mb``) before any variable is decoded;
    only the variables asked for are decoded; any decoding failure (corrupt
    deflate data, cut tags) becomes an :class:`~pose.nlp.NlpFormatError`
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
            raise nlp.NlpFormatError(f"{path}: not a readable MATLAB 5 file ({type(exc).__name__}: {exc})") from None
        for name, shape, kind in declared:
            if name not in wanted:
                continue
            if kind not in _MAT_ITEM_BYTES:
                raise nlp.NlpFormatError(f"{path}: {name} is a MATLAB {kind} array; a numeric array is expected")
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
            raise nlp.NlpFormatError(f"{path}: not a readable MATLAB 5 file ({type(exc).__name__}: {exc})") from None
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
        raise nlp.NlpFormatError(f"{path}: not a MATLAB 5 file (no endian indicator)")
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
                raise nlp.NlpFormatError(f"{path}: corrupt compressed variable at byte {body - 8} ({exc})") from None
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
        raise nlp.NlpFormatError(f"{path}: variable {label} is cut before its data")
    kind, nbytes = real[0], real[1]
    if kind not in _MI_BYTES:
        raise nlp.NlpFormatError(f"{path}: variable {label} stores its data as MAT type {kind}, not a numeric type")
    need = math.prod(max(0, n) for n in shape) * _MI_BYTES[kind]
    if nbytes != need or (not compressed and real[2] + nbytes > total):
        raise nlp.NlpFormatError(
            f"{path}: variable {label} holds {nbytes} bytes of data; its shape {tuple(shape)} needs {need}"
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
