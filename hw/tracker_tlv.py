"""TLVs of TI's people-tracking demos: the chip's group tracker (GTRACK) output, in the TRACKS layout.

Two families of TI demos run the group tracker on the chip and send its
output on the data port, in the same packet frame as the out-of-box demo
(:mod:`hw.uart`: magic word, 40-byte header, TLVs of uint32 type and uint32
length of the value):

SDK 3.x People Counting (3D People Counting lab, xWR68xx)
    ===  =================  ======================================================
     6   point cloud        ``pointUnit`` (float32 elevationUnit, azimuthUnit,
                            dopplerUnit, rangeUnit, snrUnit), then per point
                            int8 elevation, int8 azimuth, int16 doppler,
                            uint16 range, uint16 snr (each times its unit:
                            rad, rad, m/s, m, and TI's SNR ratio)
     7   target list        per target uint32 tid, float32 posX, posY, posZ,
                            velX, velY, velZ, accX, accY, accZ, ec[16] (error
                            covariance), g (gating gain), confidenceLevel:
                            112 bytes
     8   target index       uint8 per point: the target id, or 253 (too weak),
                            254 (outside the boundary box), 255 (not
                            associated)
    ===  =================  ======================================================

3D People Tracking (radar toolbox)
    ====  ================  =====================================================
    1010  target list       as type 7
    1011  target index      as type 8
    1012  target height     per target uint32 tid, float32 maxZ, minZ (m)
    1020  point cloud       as type 6 (compressed points with ``pointUnit``)
    1021  presence          uint32 (0: nobody, 1: someone present)
    ====  ================  =====================================================

The target-index TLV of a frame refers to the point cloud of the frame
before (the tracker runs on the previous frame's points while the current
ones are measured, as TI's documentation of both demos says); an index
whose length does not fit that frame's points is counted and left out.

Types 6, 7 and 8 are also the out-of-box demo's stats, side info and
heatmap; :func:`claimed_tlvs` tells them apart by the People Counting
packet's shape: no TLV 1, and a TLV 6 of ``20 + 8 n`` bytes (the out-of-box
stats TLV is 24 bytes, which no point cloud can be). :mod:`hw.uart` keeps the
claimed TLVs raw (``UartFrame.unknown_tlvs``); :func:`tracker_frame` decodes
them.

:func:`tracker_tlvs` writes the same layouts (for tests and emulators), as
``(type, bytes)`` pairs for :func:`hw.uart.build_packet`'s ``extra_tlvs``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmcw.errors import CaptureError, ParameterError
from fmcw.pointcloud import PointCloud
from fmcw.tracking import POINT_NOT_ASSOCIATED, STATE_ACTIVE, TRACK_DTYPE, TrackFrame

__all__ = ["DEMOS", "claimed_tlvs", "tracker_frame", "tracker_tlvs", "TrackerOutput", "read_tracker_recording",
           "TrackerRecording", "POINT_UNIT", "COMPRESSED_POINT", "TARGET", "TARGET_HEIGHT"]

#: TLV types of each demo: points, targets, index, height, presence (None: the demo has none).
DEMOS = {
    "people-counting": {"points": 6, "targets": 7, "index": 8, "height": None, "presence": None},
    "3d-people-tracking": {"points": 1020, "targets": 1010, "index": 1011, "height": 1012, "presence": 1021},
}
POINT_UNIT = np.dtype([("elevation", "<f4"), ("azimuth", "<f4"), ("doppler", "<f4"), ("range", "<f4"),
                       ("snr", "<f4")])
COMPRESSED_POINT = np.dtype([("elevation", "i1"), ("azimuth", "i1"), ("doppler", "<i2"), ("range", "<u2"),
                             ("snr", "<u2")])
TARGET = np.dtype([("tid", "<u4"), ("pos", "<f4", 3), ("vel", "<f4", 3), ("acc", "<f4", 3), ("ec", "<f4", 16),
                   ("g", "<f4"), ("confidence", "<f4")])
TARGET_HEIGHT = np.dtype([("tid", "<u4"), ("max_z", "<f4"), ("min_z", "<f4")])
_3D_TYPES = frozenset(v for v in DEMOS["3d-people-tracking"].values() if v is not None)


def claimed_tlvs(items) -> frozenset:
    """The TLV types of a packet that belong to a people-tracking demo (``items``: (type, start, length)).

    3D People Tracking's types (1010-1021) always; People Counting's 6, 7 and 8
    when the packet has no TLV 1 and its TLV 6 is a point cloud (20 + 8 n bytes).
    """
    types = {int(t): int(n) for t, _s, n in items}
    claimed = set(types) & _3D_TYPES
    six = types.get(6)
    if 1 not in types and six is not None and six >= POINT_UNIT.itemsize and \
            (six - POINT_UNIT.itemsize) % COMPRESSED_POINT.itemsize == 0:
        claimed |= set(types) & {6, 7, 8}
    return frozenset(claimed)


@dataclass
class TrackerOutput:
    """One packet's tracker TLVs, decoded."""

    demo: str
    cloud: PointCloud
    targets: np.ndarray  # TRACK_DTYPE, state active
    index: np.ndarray | None  # uint8 per point of the previous frame, or None
    heights: np.ndarray | None = None  # TARGET_HEIGHT
    presence: int | None = None


def _array(raw, dtype, what):
    if len(raw) % dtype.itemsize:
        raise CaptureError(f"{what} TLV is {len(raw)} bytes, not a multiple of {dtype.itemsize}")
    return np.frombuffer(raw, dtype)


def _points(raw, frame, timestamp_s, what) -> PointCloud:
    if len(raw) < POINT_UNIT.itemsize:
        raise CaptureError(f"{what} point-cloud TLV is {len(raw)} bytes, shorter than its pointUnit")
    unit = np.frombuffer(raw[:POINT_UNIT.itemsize], POINT_UNIT)[0]
    pts = _array(raw[POINT_UNIT.itemsize:], COMPRESSED_POINT, f"{what} point-cloud")
    r = pts["range"].astype(np.float64) * float(unit["range"])
    az = pts["azimuth"].astype(np.float64) * float(unit["azimuth"])
    el = pts["elevation"].astype(np.float64) * float(unit["elevation"])
    return PointCloud.from_fields(frame=frame, timestamp_s=timestamp_s, range_m=r, azimuth_rad=az,
                                  elevation_rad=el, velocity_mps=pts["doppler"] * float(unit["doppler"]),
                                  snr_db=pts["snr"] * float(unit["snr"]), range_bin=np.full(r.size, -1),
                                  doppler_bin=np.full(r.size, -1))


def tracker_frame(unknown_tlvs: dict, frame: int = 0, timestamp_s: float = 0.0) -> TrackerOutput | None:
    """Decode the tracker TLVs among a frame's raw TLVs (``UartFrame.unknown_tlvs``); None without any."""
    for demo, t in DEMOS.items():
        if t["points"] in unknown_tlvs or t["targets"] in unknown_tlvs:
            break
    else:
        return None
    what = f"{demo} frame {frame}"
    raw_pts = unknown_tlvs.get(t["points"])
    cloud = _points(raw_pts, frame, timestamp_s, what) if raw_pts is not None else PointCloud.empty(frame,
                                                                                                   timestamp_s)
    tg = _array(unknown_tlvs.get(t["targets"], b""), TARGET, f"{what} target-list")
    targets = np.zeros(tg.size, TRACK_DTYPE)
    if np.any(tg["tid"] > 249):
        raise CaptureError(f"{what}: target id {int(tg['tid'].max())} is outside TI's range [0, 249]")
    targets["id"] = tg["tid"]
    for i, axis in enumerate("xyz"):
        targets[f"{axis}_m"] = tg["pos"][:, i]
        targets[f"v{axis}_mps"] = tg["vel"][:, i]
        targets[f"a{axis}_mps2"] = tg["acc"][:, i]
    targets["state"] = STATE_ACTIVE
    index = unknown_tlvs.get(t["index"])
    index = None if index is None else np.frombuffer(index, np.uint8).copy()
    heights = None
    if t["height"] is not None and t["height"] in unknown_tlvs:
        heights = _array(unknown_tlvs[t["height"]], TARGET_HEIGHT, f"{what} target-height").copy()
    presence = None
    if t["presence"] is not None and t["presence"] in unknown_tlvs:
        raw = unknown_tlvs[t["presence"]]
        if len(raw) != 4:
            raise CaptureError(f"{what}: presence TLV is {len(raw)} bytes, not 4")
        presence = int(np.frombuffer(raw, "<u4")[0])
    return TrackerOutput(demo, cloud, targets, index, heights, presence)


def tracker_tlvs(demo: str, cloud: PointCloud | None = None, targets=None, index=None, heights=None,
                 presence=None, *, units=(0.01, 0.01, 0.00028, 0.00025, 0.04)) -> list:
    """The TLVs of one frame of ``demo`` in TI's layouts, as ``[(type, bytes)]`` for ``build_packet``.

    Parameters
    ----------
    demo : {"people-counting", "3d-people-tracking"}
    cloud : PointCloud, optional
        Points (their range, azimuth, elevation, velocity and SNR are quantised with ``units``).
    targets : structured TRACK_DTYPE, optional
    index : uint8 array, optional
        Target id per point of the previous frame.
    heights : sequence of (tid, max_z_m, min_z_m), optional (3D People Tracking)
    presence : int, optional (3D People Tracking)
    units : (5,) float
        pointUnit: elevation, azimuth (rad), doppler (m/s), range (m), snr.
    """
    if demo not in DEMOS:
        raise ParameterError(f"demo = {demo!r} is not one of {tuple(DEMOS)}")
    t = DEMOS[demo]
    out = []
    if cloud is not None:
        unit = np.zeros(1, POINT_UNIT)
        for name, u in zip(POINT_UNIT.names, units):
            unit[name] = u
        p = cloud.points
        pts = np.zeros(len(p), COMPRESSED_POINT)
        for name, src, lo, hi in (("elevation", "elevation_rad", -128, 127), ("azimuth", "azimuth_rad", -128, 127),
                                  ("doppler", "velocity_mps", -32768, 32767), ("range", "range_m", 0, 65535),
                                  ("snr", "snr_db", 0, 65535)):
            pts[name] = np.clip(np.rint(p[src].astype(np.float64) / unit[name][0]), lo, hi)
        out.append((t["points"], unit.tobytes() + pts.tobytes()))
    if targets is not None:
        tg = np.zeros(len(targets), TARGET)
        tg["tid"] = targets["id"]
        for i, axis in enumerate("xyz"):
            tg["pos"][:, i] = targets[f"{axis}_m"]
            tg["vel"][:, i] = targets[f"v{axis}_mps"]
            tg["acc"][:, i] = targets[f"a{axis}_mps2"]
        tg["g"] = 3.0
        tg["confidence"] = 1.0
        out.append((t["targets"], tg.tobytes()))
    if index is not None:
        out.append((t["index"], np.asarray(index, np.uint8).tobytes()))
    if heights is not None:
        if t["height"] is None:
            raise ParameterError(f"the {demo} demo sends no target heights")
        h = np.zeros(len(heights), TARGET_HEIGHT)
        for i, (tid, hi, lo) in enumerate(heights):
            h[i] = (tid, hi, lo)
        out.append((t["height"], h.tobytes()))
    if presence is not None:
        if t["presence"] is None:
            raise ParameterError(f"the {demo} demo sends no presence")
        out.append((t["presence"], np.array([presence], "<u4").tobytes()))
    return out


@dataclass
class TrackerRecording:
    """The tracker output of a whole recording: clouds, frames in the TRACKS layout, what was left out."""

    demo: str
    clouds: list
    frames: list
    n_index_unmatched: int = 0
    n_heights: int = 0
    presence_frames: int = 0
    notes: list = field(default_factory=list)


def read_tracker_recording(frames) -> TrackerRecording | None:
    """The chip's tracks of a sequence of :class:`hw.uart.UartFrame` (None: no tracker TLV in any frame).

    Frame ``k``'s points get the ids of the target-index TLV of frame ``k + 1``
    (TI's one-frame lag); where that index is missing or does not fit their
    number, 255 for every point (and the miss is counted).
    """
    outs = []
    for k, f in enumerate(frames):
        out = tracker_frame(f.unknown_tlvs, frame=int(f.frame_number), timestamp_s=float(f.cloud.timestamp_s))
        outs.append(out)
    if not any(o is not None for o in outs):
        return None
    outs = [o for o in outs if o is not None]
    demos = {o.demo for o in outs}
    if len(demos) > 1:
        raise CaptureError(f"the recording mixes the TLVs of {sorted(demos)}")
    rec = TrackerRecording(demos.pop(), [], [])
    for k, o in enumerate(outs):
        n = len(o.cloud)
        nxt = outs[k + 1].index if k + 1 < len(outs) else None
        if nxt is not None and nxt.size == n:
            ids = nxt
        else:
            ids = np.full(n, POINT_NOT_ASSOCIATED, np.uint8)
            rec.n_index_unmatched += int(n > 0)
        targets = o.targets.copy()
        for row in targets:
            row["n_points"] = int(np.sum(ids == row["id"]))
        rec.clouds.append(o.cloud)
        rec.frames.append(TrackFrame(targets, ids, o.cloud.frame, o.cloud.timestamp_s))
        rec.n_heights += 0 if o.heights is None else len(o.heights)
        rec.presence_frames += int(bool(o.presence))
    return rec
