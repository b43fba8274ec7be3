"""A rosbag2 folder (``metadata.yaml`` + MCAP) that ``ros2 bag play`` and Foxglove open, written with rosbags.

No ROS installation is needed: the messages are serialised with the
`rosbags <https://gitlab.com/ternaris/rosbags>`_ type store of ROS 2 Humble
(extra ``ros2``). Topics:

- ``[PREFIX]/ti_mmwave/radar_scan_pcl``: ``sensor_msgs/msg/PointCloud2``, one
  message per frame, the layout of TI's ROS driver: float32 fields ``x, y, z,
  intensity, velocity`` (intensity = SNR in dB, velocity in m/s, positive
  away), little-endian, 20 bytes a point, in the radar's frame
  (``frame_id`` per radar); ``header.stamp`` is the frame's time to the
  nanosecond (TI's driver truncates it to whole seconds; this does not);
- ``/tf_static``: ``tf2_msgs/msg/TFMessage``, the mountings (``world`` to each
  radar's frame), latched (transient-local QoS);
- ``/skeleton``: ``visualization_msgs/msg/MarkerArray``, per frame a
  SPHERE_LIST of the 25 joints and a LINE_LIST of the 24 bones (marker ids
  0 and 1, namespace ``skeleton``); for the per-person skeletons of ``pose
  predict --tracks``, one MarkerArray per frame with one namespace per track
  (``skeleton_<id>``, the joints in the track's colour), and DELETE markers
  (ids 0 and 1) for the namespaces of tracks whose skeleton was there in the
  frame before and is gone;
- ``[PREFIX]/fmcw/tracks``: ``visualization_msgs/msg/MarkerArray``, one
  message per frame of a TRACKS.npz (every frame, also those without a
  track): per active track a CYLINDER (namespace ``tracks``) at the track's
  position and a TEXT_VIEW_FACING label ``track <id>`` above it (namespace
  ``track_labels``), both with the track id as marker id, in the track's
  colour (:func:`fmcw.export.people.track_color`), and DELETE markers of both
  namespaces for tracks drawn in the frame before that have ended; in the
  ``world`` frame, under the prefix of the radar that was tracked
  (:func:`fmcw.export.inputs.tracked_radar`).

With one radar there is no prefix; with several, each radar's topics sit
under its own namespace (``--topic-prefix``, default ``/r1``, ``/r2`` for
R-1, R-2, else ``/radar0``, ``/radar1``, ...).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np

from ..errors import FmcwError, ParameterError
from .inputs import RadarInput, SkeletonInput, TracksInput, tracked_radar
from .people import active_frames, ended_ids, skeleton_frames, track_color, track_label

__all__ = ["POINTCLOUD_TOPIC", "TRACKS_TOPIC", "POINT_FIELDS", "write_ros2", "default_prefixes", "frame_id_of",
           "stamp_ns"]

#: The point cloud topic of TI's ROS driver.
POINTCLOUD_TOPIC = "/ti_mmwave/radar_scan_pcl"
#: The tracks of a TRACKS.npz (under the tracked radar's prefix).
TRACKS_TOPIC = "/fmcw/tracks"
#: Size of a track's cylinder (diameter, height) in metres, and of its label's letters.
TRACK_CYLINDER_M = (0.5, 1.8)
TRACK_LABEL_HEIGHT_M = 0.25
#: (name, byte offset) of the float32 fields of a point, as TI's driver writes them.
POINT_FIELDS = (("x", 0), ("y", 4), ("z", 8), ("intensity", 12), ("velocity", 16))
#: rosbag2 metadata version: 8, the older of the two rosbags writes (ROS 2 Iron; Jazzy reads 8 and 9).
ROSBAG2_VERSION = 8
_POINT_STEP = 20
_FLOAT32 = 7  # sensor_msgs/msg/PointField.FLOAT32
WORLD_FRAME = "world"


def _need_rosbags():
    try:
        import rosbags  # noqa: F401
    except ModuleNotFoundError as exc:
        raise FmcwError(f"--format ros2 needs rosbags ({exc}); install the extra: pip install 'mmwave-pose[ros2]'") \
            from None


def default_prefixes(radars) -> list:
    """Topic namespaces: none for one radar; ``/r1``, ``/r2`` for R-1 and R-2; else ``/radar<i>``."""
    if len(radars) <= 1:
        return [""]
    names = [r.name for r in radars]
    if all(n.upper().startswith("R-") and n[2:].isdigit() for n in names):
        return [f"/r{n[2:]}" for n in names]
    return [f"/radar{i}" for i in range(len(radars))]


def frame_id_of(prefix: str) -> str:
    """``ti_mmwave`` for one radar (TI's driver's name), ``ti_mmwave_r1`` under the prefix ``/r1``."""
    tail = prefix.strip("/").replace("/", "_")
    return "ti_mmwave" + (f"_{tail}" if tail else "")


def stamp_ns(t_s: float, start_ns: int) -> int:
    """Nanoseconds of a frame time ``t_s`` (seconds on the time line) after ``start_ns``."""
    return int(start_ns) + int(round(float(t_s) * 1e9))


def _quaternion(r: np.ndarray) -> tuple:
    """(x, y, z, w) of a rotation matrix (Shepperd's method, sign with w >= 0)."""
    m = np.asarray(r, np.float64)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        v = [0.0, 0.0, 0.0]
        v[i] = s / 4
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    q = np.array(q)
    q /= np.linalg.norm(q)
    return tuple(float(x) for x in (q if q[3] >= 0 else -q))


def _cloud_bytes(cloud) -> np.ndarray:
    p = cloud.points
    rec = np.empty(len(p), np.dtype([(n, "<f4") for n, _ in POINT_FIELDS]))
    rec["x"], rec["y"], rec["z"] = p["x_m"], p["y_m"], p["z_m"]
    rec["intensity"], rec["velocity"] = p["snr_db"], p["velocity_mps"]
    return rec.view(np.uint8).reshape(-1)


class _Messages:
    """The ROS 2 message classes of the type store and helpers that build them."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.t = self.store.types

    def time(self, ns):
        return self.t["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def header(self, ns, frame_id):
        return self.t["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame_id)

    def cloud(self, c, ns, frame_id):
        data = _cloud_bytes(c)
        field = self.t["sensor_msgs/msg/PointField"]
        fields = [field(name=n, offset=o, datatype=_FLOAT32, count=1) for n, o in POINT_FIELDS]
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=self.header(ns, frame_id), height=1, width=len(c), fields=fields, is_bigendian=False,
            point_step=_POINT_STEP, row_step=_POINT_STEP * len(c), data=data, is_dense=True)

    def transforms(self, radars, frame_ids, ns):
        t = self.t
        out = []
        for r, fid in zip(radars, frame_ids):
            pos = (0.0, 0.0, 0.0) if r.mounting is None else tuple(float(v) for v in r.mounting.position_m)
            q = (0.0, 0.0, 0.0, 1.0) if r.mounting is None else _quaternion(r.mounting.rotation)
            tf = t["geometry_msgs/msg/Transform"](translation=t["geometry_msgs/msg/Vector3"](x=pos[0], y=pos[1], z=pos[2]),
                                                  rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2],
                                                                                             w=q[3]))
            out.append(t["geometry_msgs/msg/TransformStamped"](header=self.header(ns, WORLD_FRAME), child_frame_id=fid,
                                                               transform=tf))
        return t["tf2_msgs/msg/TFMessage"](transforms=out)

    def marker(self, ns, frame_id, space, mid, kind=0, *, action=None, position=(0.0, 0.0, 0.0), points=(),
               scale=(1.0, 1.0, 1.0), rgba=(1.0, 1.0, 1.0, 1.0), text=""):
        """A ``visualization_msgs/msg/Marker`` (namespace ``space``, id ``mid``) stamped ``ns``; lifetime forever."""
        t = self.t
        marker = t["visualization_msgs/msg/Marker"]
        point = t["geometry_msgs/msg/Point"]
        pose = t["geometry_msgs/msg/Pose"](position=point(x=float(position[0]), y=float(position[1]),
                                                          z=float(position[2])),
                                           orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
        return marker(header=self.header(ns, frame_id), ns=space, id=int(mid), type=int(kind),
                      action=marker.ADD if action is None else int(action), pose=pose,
                      scale=t["geometry_msgs/msg/Vector3"](x=float(scale[0]), y=float(scale[1]), z=float(scale[2])),
                      color=t["std_msgs/msg/ColorRGBA"](r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]),
                                                        a=float(rgba[3])),
                      lifetime=t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0), frame_locked=False,
                      points=list(points), colors=[], texture_resource="",
                      texture=t["sensor_msgs/msg/CompressedImage"](header=self.header(ns, frame_id), format="",
                                                                   data=np.zeros(0, np.uint8)),
                      uv_coordinates=[], text=str(text), mesh_resource="",
                      mesh_file=t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8)),
                      mesh_use_embedded_materials=False)

    def skeleton_markers(self, joints, ns, frame_id, space="skeleton", rgb=(0.2, 0.8, 0.2)) -> list:
        """Joints (SPHERE_LIST, id 0) and bones (LINE_LIST, id 1) of one skeleton."""
        from ..skeleton import BONES

        marker = self.t["visualization_msgs/msg/Marker"]
        point = self.t["geometry_msgs/msg/Point"]
        pts = [point(x=float(x), y=float(y), z=float(z)) for x, y, z in joints]
        bones = [pts[i] for a, b in BONES for i in (a, b)]
        return [self.marker(ns, frame_id, space, 0, marker.SPHERE_LIST, points=pts, scale=(0.05,) * 3,
                            rgba=(*rgb, 1.0)),
                self.marker(ns, frame_id, space, 1, marker.LINE_LIST, points=bones, scale=(0.02,) * 3,
                            rgba=(0.9, 0.9, 0.9, 1.0))]

    def skeleton(self, joints, ns, frame_id):
        return self.t["visualization_msgs/msg/MarkerArray"](markers=self.skeleton_markers(joints, ns, frame_id))

    def people(self, ids, joints, ended, ns, frame_id):
        """One frame of per-person skeletons: namespace ``skeleton_<id>`` per track, DELETE for ended ones."""
        marker = self.t["visualization_msgs/msg/Marker"]
        out = [self.marker(ns, frame_id, f"skeleton_{tid}", mid, action=marker.DELETE)
               for tid in ended for mid in (0, 1)]
        for tid, j in zip(ids, joints):
            rgb = tuple(c / 255 for c in track_color(tid))
            out += self.skeleton_markers(j, ns, frame_id, f"skeleton_{int(tid)}", rgb)
        return self.t["visualization_msgs/msg/MarkerArray"](markers=out)

    def tracks(self, rows, ended, ns, frame_id):
        """One frame of tracks: a cylinder and a label per active track, DELETE for ended ones."""
        marker = self.t["visualization_msgs/msg/Marker"]
        out = [self.marker(ns, frame_id, space, tid, action=marker.DELETE)
               for tid in ended for space in ("tracks", "track_labels")]
        d, h = TRACK_CYLINDER_M
        for r in rows:
            tid = int(r["id"])
            rgba = (*(c / 255 for c in track_color(tid)), 1.0)
            xyz = (float(r["x_m"]), float(r["y_m"]), float(r["z_m"]))
            out.append(self.marker(ns, frame_id, "tracks", tid, marker.CYLINDER, position=xyz, scale=(d, d, h),
                                   rgba=(*rgba[:3], 0.6), text=track_label(tid)))
            out.append(self.marker(ns, frame_id, "track_labels", tid, marker.TEXT_VIEW_FACING,
                                   position=(xyz[0], xyz[1], xyz[2] + h / 2 + TRACK_LABEL_HEIGHT_M),
                                   scale=(TRACK_LABEL_HEIGHT_M,) * 3, rgba=rgba, text=track_label(tid)))
        return self.t["visualization_msgs/msg/MarkerArray"](markers=out)


def write_ros2(items, out, *, prefixes=None, start_ns=0, skeleton_frame=WORLD_FRAME) -> dict:
    """Write ``items`` (:func:`fmcw.export.inputs.read_inputs`) as the rosbag2 folder ``out``.

    The bag is written beside ``out`` and renamed into place when complete;
    ``out`` must not exist.

    Returns
    -------
    dict
        ``{"topics": {topic: messages}, "frame_ids": [...]}``.
    """
    _need_rosbags()
    from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
    from rosbags.rosbag2 import StoragePlugin, Writer

    radars = [i for i in items if isinstance(i, RadarInput)]
    skeletons = [i for i in items if isinstance(i, SkeletonInput)]
    tracks = [i for i in items if isinstance(i, TracksInput)]
    prefixes = default_prefixes(radars) if prefixes is None else [p.rstrip("/") for p in prefixes]
    if len(prefixes) != max(1, len(radars)) or (len(radars) > 1 and len(set(prefixes)) != len(prefixes)):
        raise ParameterError(f"--topic-prefix given {len(prefixes)} time(s) ({', '.join(prefixes) or 'none'}) for "
                             f"{len(radars)} radar(s): give one distinct prefix per radar, in the order of the inputs")
    out = Path(out)
    if os.path.lexists(out):
        raise ParameterError(f"-o {out}: exists; a rosbag2 folder is written new (remove it or choose another name)")
    if not out.parent.is_dir():
        raise ParameterError(f"-o {out}: folder {out.parent} does not exist")
    holder = out.with_name(f".{out.name}.tmp-{os.getpid()}")  # the bag inside keeps OUT's name (its MCAP's too)
    shutil.rmtree(holder, ignore_errors=True)
    holder.mkdir()
    tmp = holder / out.name
    m = _Messages()
    ser = m.store.serialize_cdr
    frame_ids = [frame_id_of(p) for p in prefixes[:len(radars)]]
    latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, QosTime(0, 0),
                  QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
    counts = {}
    t0_ns = min(stamp_ns(float(i.times_s.min()), start_ns) for i in items)
    try:
        with Writer(tmp, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP) as w:
            if radars:
                conn = w.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=m.store,
                                        offered_qos_profiles=[latched])
                msg = m.transforms(radars, frame_ids, t0_ns)
                w.write(conn, t0_ns, ser(msg, msg.__msgtype__))
                counts["/tf_static"] = 1
            for r, prefix, fid in zip(radars, prefixes, frame_ids):
                topic = prefix + POINTCLOUD_TOPIC
                conn = w.add_connection(topic, "sensor_msgs/msg/PointCloud2", typestore=m.store)
                for c in r.clouds:
                    ns = stamp_ns(c.timestamp_s, start_ns)
                    msg = m.cloud(c, ns, fid)
                    w.write(conn, ns, ser(msg, msg.__msgtype__))
                counts[topic] = len(r.clouds)
            for k, s in enumerate(skeletons):
                topic = "/skeleton" if len(skeletons) == 1 else f"/skeleton{k}"
                conn = w.add_connection(topic, "visualization_msgs/msg/MarkerArray", typestore=m.store)
                if s.track_id is None:
                    for joints, t in zip(s.joints_m, s.times_s):
                        ns = stamp_ns(t, start_ns)
                        msg = m.skeleton(joints, ns, skeleton_frame)
                        w.write(conn, ns, ser(msg, msg.__msgtype__))
                    counts[topic] = len(s.times_s)
                    continue
                before = []
                frames = skeleton_frames(s)
                for t, ids, joints in frames:
                    ns = stamp_ns(t, start_ns)
                    msg = m.people(ids, joints, ended_ids(before, ids), ns, skeleton_frame)
                    w.write(conn, ns, ser(msg, msg.__msgtype__))
                    before = ids
                counts[topic] = len(frames)
            for k, tr in enumerate(tracks):
                which = tracked_radar(tr, radars)
                topic = prefixes[0 if which is None else which] + TRACKS_TOPIC
                if topic in counts:  # a second track file of the same radar
                    topic = f"{topic}{k}"
                conn = w.add_connection(topic, "visualization_msgs/msg/MarkerArray", typestore=m.store)
                before = []
                frames = active_frames(tr)
                for t, rows in frames:
                    ns = stamp_ns(t, start_ns)
                    msg = m.tracks(rows, ended_ids(before, rows["id"]), ns, WORLD_FRAME)
                    w.write(conn, ns, ser(msg, msg.__msgtype__))
                    before = rows["id"]
                counts[topic] = len(frames)
        os.replace(tmp, out)
    finally:
        shutil.rmtree(holder, ignore_errors=True)
    return {"topics": counts, "frame_ids": frame_ids}
