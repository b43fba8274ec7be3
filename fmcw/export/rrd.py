"""A Rerun recording (``.rrd``) of radars, their points and range-Doppler maps, and skeletons (extra ``rerun``).

Entities (timeline ``time``, the frames' times; Rerun's viewer opens the file):

- ``world/<radar>``: the mounting (``Transform3D``: translation and rotation
  from the radar's axes to the world's);
- ``world/<radar>/points``: ``Points3D`` in the radar's axes, coloured by
  radial velocity (blue towards the radar, red away, white at rest, full
  colour at ``velocity_scale_mps``);
- ``<radar>/range_doppler``: the range-Doppler map (the chain's detection
  matrix, log2 power, range down, Doppler across with zero velocity in the
  middle) as an image, when the input is a capture or a raw recording;
- ``world/skeleton/joints`` and ``world/skeleton/bones``: ``Points3D`` and
  ``LineStrips3D`` (one strip per bone);
- ``world/tracks``: the active tracks of each frame of a TRACKS.npz as
  ``Boxes3D`` (centred on the track, 0.5 x 0.5 x 1.8 m) with the label
  ``track <id>`` and the track id as class id; an ``AnnotationContext`` on
  ``world`` (static) gives every id its colour and label
  (:func:`fmcw.export.people.track_color`), so a track keeps its colour, and
  a frame without tracks logs an empty batch;
- ``world/people/<id>/joints`` and ``.../bones``: the per-person skeletons of
  ``pose predict --tracks``, one entity path per track, in the track's
  colour; a track whose skeleton is gone is cleared (``Clear``, recursive).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np

from ..errors import FmcwError, ParameterError
from .inputs import RadarInput, SkeletonInput, TracksInput
from .people import active_frames, ended_ids, skeleton_frames, track_color, track_label

__all__ = ["write_rerun", "velocity_colors", "RerunSink"]


def _need_rerun():
    try:
        import rerun  # noqa: F401
    except ModuleNotFoundError as exc:
        raise FmcwError(f"--format rerun needs rerun-sdk ({exc}); install the extra: "
                        "pip install 'mmwave-pose[rerun]'") from None


def velocity_colors(velocity_mps, scale_mps=2.0) -> np.ndarray:
    """uint8 RGB ``(n, 3)``: white at 0, towards red for positive (away), towards blue for negative."""
    v = np.clip(np.asarray(velocity_mps, np.float64) / float(scale_mps), -1.0, 1.0)
    a = np.abs(v)
    rgb = np.empty(v.shape + (3,), np.float64)
    rgb[..., 0] = np.where(v > 0, 1.0, 1.0 - a)
    rgb[..., 1] = 1.0 - a
    rgb[..., 2] = np.where(v < 0, 1.0, 1.0 - a)
    return np.round(rgb * 255).astype(np.uint8)


def _rd_image(det) -> np.ndarray:
    """The detection matrix as a viridis RGB image, zero Doppler in the middle column."""
    from matplotlib import colormaps

    d = np.fft.fftshift(np.asarray(det, np.float64), axes=1)
    lo, hi = np.percentile(d, 1), d.max()
    x = np.clip((d - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    return (colormaps["viridis"](x)[..., :3] * 255).astype(np.uint8)


def write_rerun(items, out, *, start_ns=0, velocity_scale_mps=2.0, application_id="fmcw") -> dict:
    """Write ``items`` (:func:`fmcw.export.inputs.read_inputs`) as the Rerun recording ``out`` (.rrd).

    Returns
    -------
    dict
        ``{"entities": {path: logged rows}}``.
    """
    _need_rerun()
    import rerun as rr

    from ..atomicio import atomic_path
    from ..skeleton import BONES

    out = Path(out)
    if out.is_dir():
        raise ParameterError(f"-o {out}: is a folder; a Rerun recording is one .rrd file")
    counts = {}
    with atomic_path(out, what="-o") as tmp:
        rec = rr.RecordingStream(application_id, recording_id=f"fmcw-export-{os.getpid()}")
        rec.save(str(tmp))

        def at(t_s):
            rec.set_time("time", timestamp=np.datetime64(int(start_ns + round(float(t_s) * 1e9)), "ns"))

        for r in (i for i in items if isinstance(i, RadarInput)):
            base = f"world/{r.name}"
            if r.mounting is not None:
                rec.log(base, rr.Transform3D(translation=np.asarray(r.mounting.position_m, np.float32),
                                             mat3x3=np.asarray(r.mounting.rotation, np.float32)), static=True)
            for k, c in enumerate(r.clouds):
                at(c.timestamp_s)
                p = c.points
                rec.log(f"{base}/points", rr.Points3D(np.stack([p["x_m"], p["y_m"], p["z_m"]], axis=1),
                                                      colors=velocity_colors(p["velocity_mps"], velocity_scale_mps),
                                                      radii=0.03))
                if r.rd_maps is not None:
                    rec.log(f"{r.name}/range_doppler", rr.Image(_rd_image(r.rd_maps[k])))
            counts[f"{base}/points"] = len(r.clouds)
            if r.rd_maps is not None:
                counts[f"{r.name}/range_doppler"] = len(r.rd_maps)
        ids = set()
        for s in (i for i in items if isinstance(i, SkeletonInput) and i.track_id is not None):
            ids.update(int(v) for v in s.track_id)
        for tr in (i for i in items if isinstance(i, TracksInput)):
            ids.update(int(v) for _, rows in active_frames(tr) for v in rows["id"])
        if ids:
            rec.log("world", rr.AnnotationContext([rr.AnnotationInfo(id=i, label=track_label(i), color=track_color(i))
                                                   for i in sorted(ids)]), static=True)
        n_people = 0
        for k, s in enumerate(i for i in items if isinstance(i, SkeletonInput)):
            if s.track_id is not None:
                counts.update(_log_people(rec, rr, at, s, "world/people" + ("" if n_people == 0 else str(n_people))))
                n_people += 1
                continue
            base = "world/skeleton" + ("" if k == 0 else str(k))
            for joints, t in zip(s.joints_m, s.times_s):
                at(t)
                rec.log(f"{base}/joints", rr.Points3D(joints, radii=0.04, colors=(60, 200, 60)))
                rec.log(f"{base}/bones", rr.LineStrips3D([joints[[a, b]] for a, b in BONES], colors=(230, 230, 230)))
            counts[f"{base}/joints"] = counts[f"{base}/bones"] = len(s.times_s)
        for k, tr in enumerate(i for i in items if isinstance(i, TracksInput)):
            path = "world/tracks" + ("" if k == 0 else str(k))
            frames = active_frames(tr)
            for t, rows in frames:
                at(t)
                rec.log(path, _track_boxes(rr, rows))
            counts[path] = len(frames)
        rec.flush()
        rec.disconnect()
    return {"entities": counts}


def _track_boxes(rr, rows):
    """The active tracks of one frame as boxes, labelled, with their ids as class ids (an empty batch: none)."""
    n = len(rows)
    centers = np.stack([rows["x_m"], rows["y_m"], rows["z_m"]], axis=1).astype(np.float32) if n else \
        np.zeros((0, 3), np.float32)
    half = np.tile(np.array([0.25, 0.25, 0.9], np.float32), (n, 1))
    return rr.Boxes3D(centers=centers, half_sizes=half, labels=[track_label(i) for i in rows["id"]],
                      class_ids=np.asarray(rows["id"], np.uint16))


def _log_people(rec, rr, at, s, base) -> dict:
    """Per-person skeletons, ``base/<id>/joints`` and ``base/<id>/bones``; a track gone is cleared."""
    from ..skeleton import BONES

    counts = {}
    before = []
    for t, ids, joints in skeleton_frames(s):
        at(t)
        for tid in ended_ids(before, ids):
            rec.log(f"{base}/{tid}", rr.Clear(recursive=True))
        for tid, j in zip(ids, joints):
            color = track_color(tid)
            rec.log(f"{base}/{tid}/joints", rr.Points3D(j, radii=0.04, colors=color))
            rec.log(f"{base}/{tid}/bones", rr.LineStrips3D([j[[a, b]] for a, b in BONES], colors=color))
            counts[f"{base}/{tid}"] = counts.get(f"{base}/{tid}", 0) + 1  # frames with this person's skeleton
        before = ids
    return counts


class RerunSink:
    """Streams a live run to Rerun next to the web page (``fmcw live --rerun TARGET``).

    Items are logged by the sink's own thread, so the live path never waits
    for Rerun (a full queue drops items, counted in :attr:`dropped`). The
    interface of :class:`live.record.Recorder`: :meth:`frame` with each
    incoming frame (``radar``, ``timestamp_s``, ``cloud`` or raw ``adc``),
    :meth:`skeleton` with each output (``timestamp_s``, ``joints_m``,
    ``r1``/``r2`` point rows in world axes, and ``tracks``, ``[[id, x_m,
    y_m, z_m], ...]``, with ``fmcw live --tracks``), :meth:`close`. The entities are
    those of :func:`write_rerun`: clouds of point sources coloured by velocity
    (under their radar's mounting, or in world axes when the source gives
    them so), and skeletons as joints and bone strips; for raw sources the
    points the model saw (``r1``, ``r2``, world axes) are logged with the
    skeleton, one colour per radar; the tracks of an output as on
    ``world/tracks`` (labelled boxes, the id as class id, the annotation
    context on ``world`` extended with each new id, so a track keeps its
    colour).

    Parameters
    ----------
    target : str
        A ``.rrd`` file to write, ``"spawn"`` (start a viewer), or a gRPC URL
        of a running viewer (``rerun+http://127.0.0.1:9876/proxy``).
    mountings : dict, optional
        ``{radar: Mounting}`` of the source.
    world : bool
        The source's clouds are in world axes already.
    start_ns : int
        Time of ``timestamp_s = 0``.
    """

    def __init__(self, target, *, mountings=None, world=False, start_ns=0, velocity_scale_mps=2.0, queue_items=256):
        _need_rerun()
        import rerun as rr

        self._rr = rr
        self.target = str(target)
        self.world = bool(world)
        self.start_ns = int(start_ns)
        self.scale = float(velocity_scale_mps)
        self.rec = rr.RecordingStream("fmcw-live", recording_id=f"fmcw-live-{os.getpid()}")
        if self.target == "spawn":
            self.rec.spawn()
        elif "://" in self.target:
            self.rec.connect_grpc(self.target)
        else:
            if Path(self.target).is_dir():
                raise ParameterError(f"--rerun {self.target}: is a folder; give a .rrd file, spawn, or a viewer URL")
            self.rec.save(self.target)
        self._closed = False
        self.dropped = 0
        self._track_ids = set()
        import queue

        self._queue = queue.Queue(maxsize=int(queue_items))
        self._thread = threading.Thread(target=self._drain, name="rerun-sink", daemon=True)
        self._thread.start()
        for name, m in sorted((mountings or {}).items()):
            if m is not None and not self.world:
                self.rec.log(f"world/{name}", rr.Transform3D(translation=np.asarray(m.position_m, np.float32),
                                                             mat3x3=np.asarray(m.rotation, np.float32)), static=True)

    def _at(self, t_s):
        self.rec.set_time("time", timestamp=np.datetime64(int(self.start_ns + round(float(t_s) * 1e9)), "ns"))

    def _put(self, item) -> None:
        """Hand an item to the logging thread; never waits (a full queue drops it and counts it)."""
        import queue

        if self._closed:
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            kind, value = item
            (self._log_frame if kind == "frame" else self._log_skeleton)(value)

    def frame(self, fr) -> None:
        """Called from the source's thread: the cloud is logged by the sink's own thread."""
        if getattr(fr, "cloud", None) is not None:
            self._put(("frame", (fr.radar, float(fr.timestamp_s), fr.cloud)))

    def skeleton(self, sk) -> None:
        """Called from the pose thread: logged by the sink's own thread."""
        self._put(("skeleton", {k: sk.get(k) for k in ("timestamp_s", "joints_m", "r1", "r2", "tracks")}))

    def _log_frame(self, item) -> None:
        radar, t_s, cloud = item
        p = cloud.points
        self._at(t_s)
        path = f"world/{radar}_points" if self.world else f"world/{radar}/points"
        self.rec.log(path, self._rr.Points3D(np.stack([p["x_m"], p["y_m"], p["z_m"]], axis=1),
                                             colors=velocity_colors(p["velocity_mps"], self.scale), radii=0.03))

    def _log_skeleton(self, sk) -> None:
        from ..skeleton import BONES

        rr = self._rr
        joints = np.asarray(sk["joints_m"], np.float32)
        self._at(sk["timestamp_s"])
        self.rec.log("world/skeleton/joints", rr.Points3D(joints, radii=0.04, colors=(60, 200, 60)))
        self.rec.log("world/skeleton/bones", rr.LineStrips3D([joints[[a, b]] for a, b in BONES],
                                                             colors=(230, 230, 230)))
        for key, color in (("r1", (255, 160, 40)), ("r2", (40, 160, 255))):
            pts = sk.get(key)
            if pts is not None and not self.world:  # raw sources: the points the model saw, world axes
                self.rec.log(f"world/model_input/{key}", rr.Points3D(np.asarray(pts)[:, :3], radii=0.02,
                                                                       colors=color))
        if sk.get("tracks") is not None:
            rows = np.array([tuple(t[:4]) for t in sk["tracks"]],
                            np.dtype([("id", "i4"), ("x_m", "f4"), ("y_m", "f4"), ("z_m", "f4")]))
            new = set(rows["id"].tolist()) - self._track_ids
            if new:
                self._track_ids |= new
                self.rec.log("world", rr.AnnotationContext([rr.AnnotationInfo(id=i, label=track_label(i),
                                                                              color=track_color(i))
                                                            for i in sorted(self._track_ids)]), static=True)
            self.rec.log("world/tracks", _track_boxes(rr, rows))

    def close(self, metrics=None) -> None:
        """Log what is queued, then close the recording."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        self.rec.flush()
        self.rec.disconnect()

