"""The live pipeline: source -> per-radar chain and mounting -> association -> encoding and CNN -> skeleton.

Threads and bounded queues (each drops its oldest frame when the next stage
is behind, and counts it)::

    source ──► in R-1 ──► radar R-1 (chain or mounting) ─┐
           └─► in R-2 ──► radar R-2 (chain or mounting) ─┴─► assoc ──► associate ──► pose ──► pose (encode, CNN) ──► output

Per-stage latency (``chain_r1``, ``chain_r2``, ``associate``, ``encode``,
``model``, and ``e2e`` from a frame's arrival to its skeleton) is kept over
the last frames by :class:`live.stages.StageMeter`; :meth:`LiveSession.metrics`
gives them with the drops, the unmatched frames and the frame rate.
"""

from __future__ import annotations

import gc
import threading
import time

import numpy as np

from fmcw.errors import ParameterError
from fmcw.pointcloud import DEFAULT_POWER_FIELD
from fmcw.provenance import pose_chain_options, pose_power_field
from pose.data.dataset import cloud_rows

from .associate import RADARS, Associator
from .stages import Closed, DropOldestQueue, StageMeter

__all__ = ["LIVE_ENCODERS", "LiveSession", "Skeleton", "rd_image", "cloud_xyzp"]

#: The encoders whose models the live loop runs: both take the two radars' clouds of one frame (``encode_frame``).
LIVE_ENCODERS = ("mmpose-image", "point-set")

_STAGES = ("chain_r1", "chain_r2", "associate", "encode", "model", "e2e")


class Skeleton(dict):
    """One output: ``frame``, ``timestamp_s``, ``joints_m`` (25, 3), ``r1``/``r2`` (n, 4: x, y, z, power) world axes,
    and ``truth_m`` (25, 3), the simulator's true joints (None from other sources)."""


def cloud_xyzp(cloud, power_field: str = DEFAULT_POWER_FIELD) -> np.ndarray:
    """float32 ``(n, 5)`` rows ``x, y, z, power, velocity`` (pose.data.CLOUD_COLUMNS) of a PointCloud."""
    return cloud_rows(cloud.points, power_field)


def rd_image(chain, size: int = 64) -> dict:
    """The chain's last range-Doppler map for the page: uint8 grey levels and what they mean.

    Returns ``{"u8": (<=size, <=size) uint8 (range rows, zero Doppler centred), "range_m": [lo, hi],
    "velocity_mps": [lo, hi]`` (edges of the image), ``"db": [lo, hi]``} (mean channel power in dB that grey
    levels 0 and 255 stand for, as :func:`fmcw.plotting.detection_db` gives it).
    """
    from fmcw.plotting import detection_db

    s = chain.settings
    db = detection_db(chain.detection_matrix(), s)
    u8, (lo, hi), (fr, fd) = _pool_u8(db, size)
    n_r, n_d = u8.shape[0] * fr, u8.shape[1] * fd
    v0 = -(s.n_doppler // 2) * s.velocity_bin_mps
    return {"u8": u8, "range_m": [0.0, n_r * s.range_bin_m], "velocity_mps": [v0, v0 + n_d * s.velocity_bin_mps],
            "db": [lo, hi]}


def _pool_u8(d, size):
    """Max-pool ``d`` (fftshifted along Doppler) to at most ``size`` square, scaled 5th percentile..max to 0..255."""
    d = np.fft.fftshift(np.asarray(d, np.float64), axes=1)
    fr = max(1, d.shape[0] // size)
    fd = max(1, d.shape[1] // size)
    d = d[: d.shape[0] // fr * fr, : d.shape[1] // fd * fd]
    d = d.reshape(d.shape[0] // fr, fr, d.shape[1] // fd, fd).max(axis=(1, 3))
    lo, hi = float(np.percentile(d, 5)), float(d.max())
    u8 = np.clip((d - lo) / max(hi - lo, 1e-12) * 255.0, 0, 255).astype(np.uint8)
    return u8, (lo, max(hi, lo + 1e-12)), (fr, fd)


class LiveSession:
    """Runs a source through the chain, association, encoding and the network.

    Parameters
    ----------
    source : live.sources.Source
    model : pose.checkpoint.PoseModel
    predict : callable
        ``predict(x)``: float32 ``(1, 2, 3, N, N)`` -> ``(1, 25, 3)`` (a backend of :mod:`live.inference`).
        A temporal model's :class:`live.inference.RollingWindow` is told each frame's timestamp first, so
        that a gap in the stream (frames dropped, the source paused) starts a new window as in training.
    tolerance_s : float
        Association tolerance of R-1 and R-2 frames.
    queue_frames : int
        Length of each queue (the associator keeps twice as many unpaired frames per radar, at least 8).
    power_field : str, optional
        Point field feeding the images' power channel (default the model's own, from its provenance:
        :func:`fmcw.provenance.pose_power_field`).
    chain_options : dict, optional
        For :class:`fmcw.chain.Chain` of raw sources, over the settings of the model's training clouds
        (:func:`fmcw.provenance.pose_chain_options` of its provenance; the profile's own where it does not say).
    on_output : callable, optional
        Called with every :class:`Skeleton` (from the pose thread; keep it short).
    recorder : live.record.Recorder, optional
        Gets every incoming frame and every skeleton.
    tracker : fmcw.tracking.GroupTracker, optional
        Tracks the people in R-1's world-axes clouds; each output then has ``tracks``
        (``[[id, x_m, y_m, z_m], ...]`` of the active tracks), ``people`` (``[[id, joints_m
        (25, 3)], ...]``: each active track's skeleton from its own points, :mod:`live.people`;
        needs a single-frame model) and ``n_ambiguous`` (R-2 points between two tracks at one
        depth); the time of the tracker and the per-track skeletons is the ``people`` stage
        (``e2e`` ends at the whole cloud's skeleton, before it). Without one, a replayed
        people-tracking demo's recording gives the chip's own tracks there (and no ``people``).
    """

    def __init__(self, source, model, predict, *, tolerance_s: float = 0.025, queue_frames: int = 4,
                 power_field: str | None = None, chain_options=None, on_output=None, recorder=None,
                 tracker=None):
        if model.encoder is None:
            raise ParameterError("the live view needs an image model (mm-Pose), not the mean-pose baseline")
        if source.raw and source.cfg is None:
            raise ParameterError("a raw (ADC) source needs its chirp profile")
        self.source = source
        self.model = model
        self.predict = predict
        summary = model.info.get("provenance") if isinstance(model.info, dict) else None
        self.power_field = power_field or pose_power_field(summary)
        self.on_output = on_output
        self.recorder = recorder
        self.tracker = tracker
        if tracker is not None:  # each person predicted where the training people stood (pose.people)
            from pose.people import model_centre_xy_m

            self.people_centre_xy_m = model_centre_xy_m(model)
        # unpaired frames kept per radar: as many as two of its queues hold, so that one radar's chain
        # running ahead of the other's (a warm-up, a busy core) by a queue's worth loses no pair
        self.associator = Associator(tolerance_s, max_pending=max(8, 2 * int(queue_frames)))
        self.queues = {"in_R-1": DropOldestQueue(queue_frames, "in_R-1"),
                       "in_R-2": DropOldestQueue(queue_frames, "in_R-2"),
                       "assoc": DropOldestQueue(2 * queue_frames, "assoc", key=lambda item: item[0].radar),
                       "pose": DropOldestQueue(queue_frames, "pose")}
        self.meters = {s: StageMeter(s) for s in _STAGES}
        if tracker is not None:  # the tracker and the per-track skeletons, after e2e's end (the whole cloud's)
            self.meters["people"] = StageMeter("people")
        self.chains = {}
        self.loops = {}
        if source.raw:
            from fmcw.chain import Chain, FrameLoop

            self.chains = {r: Chain(source.cfg, mounting=source.mountings[r],
                                    **{**pose_chain_options(summary, r), **dict(chain_options or {})})
                           for r in RADARS}
            self.loops = {r: FrameLoop(c) for r, c in self.chains.items()}
        self.rd_map = None
        self.frames_out = 0
        self.errors = []
        self._out_times = np.zeros(64)
        self._threads = []
        self._started = None
        self._done = threading.Event()
        self._busy = {}  # stage thread -> True while it holds a frame taken from its queue

    # ------------------------------------------------------------------ lifecycle
    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the chains' kernels and run the network once, before any frame."""
        for radar, loop in self.loops.items():
            loop.warm_up()
            reference = self.source.reference_frames(radar)  # a replayed capture: calibDcRangeSig from its start
            if reference is not None:
                loop.calibrate(reference)
        empty = np.zeros((0, 5), np.float32)
        self.predict(self.model.encoder.encode_frame(empty, empty))
        reset = getattr(self.predict, "reset", None)
        if reset is not None:  # the warm-up frame is no part of the stream
            reset()

    def start(self) -> "LiveSession":
        self.warm_up()
        gc.collect()
        gc.freeze()  # the model, chains and buffers are never scanned again: no long collection inside a frame
        self._started = time.monotonic()
        # (the queue each stage reads, the stage), in the order frames flow
        workers = [(f"in_{r}", self._radar_loop, r) for r in RADARS] + [("assoc", self._assoc_loop, None),
                                                                         ("pose", self._pose_loop, None)]
        for queue, fn, arg in workers:
            t = threading.Thread(target=self._guard, args=(fn, arg), name=f"live-{fn.__name__}-{arg}", daemon=True)
            t.start()
            self._threads.append((queue, t))
        self.source.start(self._emit)
        return self

    def _guard(self, fn, arg):
        try:
            fn(arg) if arg is not None else fn()
        except Closed:
            pass
        except Exception as exc:  # noqa: BLE001 - a stage failure stops the run and is reported
            self.errors.append(f"{fn.__name__}: {type(exc).__name__}: {exc}")
            self._done.set()

    def _emit(self, frame) -> None:
        if self.recorder is not None:
            self.recorder.frame(frame)
        self.queues[f"in_{frame.radar}"].put(frame)

    def run(self, duration_s: float | None = None, stop: threading.Event | None = None) -> None:
        """Block until ``duration_s`` passed, ``stop`` was set, the source ended or a stage failed."""
        end = None if duration_s is None else time.monotonic() + float(duration_s)
        stop = stop or threading.Event()
        while not (self._done.is_set() or stop.is_set()):
            if end is not None and time.monotonic() >= end:
                break
            if self.source.finished.is_set():
                self._drain()
                break
            time.sleep(0.02)

    def _drain(self):
        """After the source ended: let what is queued go through (bounded wait)."""
        t_end = time.monotonic() + 5.0
        idle = 0  # two looks in a row with nothing queued and no stage holding a frame
        while time.monotonic() < t_end and idle < 2:
            busy = any(len(q) for q in self.queues.values()) or any(self._busy.values())
            idle = 0 if busy else idle + 1
            time.sleep(0.02)
        time.sleep(0.05)

    def stop(self) -> None:
        """Stop the source (boards get sensorStop), then the stages; close the recorder."""
        try:
            self.source.stop()
        finally:
            # stage by stage, in the order frames flow: each stage drains its queue into the next one before
            # that one closes, so that no frame vanishes uncounted (see flow())
            for stage in (("in_R-1", "in_R-2"), ("assoc",), ("pose",)):
                for name in stage:
                    self.queues[name].close()
                for queue, t in self._threads:
                    if queue in stage:
                        t.join(5.0)
            for name in self.queues:  # the stages never started
                self.queues[name].close()
            self._threads = []
            self.associator.flush()
            if self.recorder is not None:
                self.recorder.close(self.metrics())

    # ------------------------------------------------------------------ stages
    def _radar_loop(self, radar):
        q_in = self.queues[f"in_{radar}"]
        out = self.queues["assoc"]
        meter = self.meters["chain_r1" if radar == "R-1" else "chain_r2"]
        loop = self.loops.get(radar)
        mount = self.source.mountings[radar]
        while True:
            fr = q_in.get()
            self._busy[radar] = True
            t0 = time.perf_counter()
            if fr.adc is not None:
                cloud = loop.step(fr.adc, fr.frame, fr.timestamp_s)
                if radar == "R-1":
                    self.rd_map = rd_image(loop.chain)
            else:
                cloud = fr.cloud
                if not self.source.world and len(cloud):
                    pts = cloud.points.copy()
                    xyz = mount.board_to_world(np.stack([pts["x_m"], pts["y_m"], pts["z_m"]], axis=-1))
                    pts["x_m"], pts["y_m"], pts["z_m"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
                    cloud = type(cloud)(pts, cloud.frame, cloud.timestamp_s)
            meter.add(time.perf_counter() - t0)
            out.put((fr, cloud))
            self._busy[radar] = False

    def _assoc_loop(self):
        q = self.queues["assoc"]
        out = self.queues["pose"]
        meter = self.meters["associate"]
        while True:
            fr, cloud = q.get()
            self._busy["assoc"] = True
            t0 = time.perf_counter()
            pair = self.associator.add(fr.radar, fr.timestamp_s, (fr, cloud))
            meter.add(time.perf_counter() - t0)
            if pair is not None:
                out.put(pair)
            self._busy["assoc"] = False

    def _pose_loop(self):
        q = self.queues["pose"]
        enc = self.model.encoder
        observe_time = getattr(self.predict, "observe_time", None)  # a temporal model's rolling window
        while True:
            (f1, c1), (f2, c2) = q.get()
            self._busy["pose"] = True
            t0 = time.perf_counter()
            if observe_time is not None:
                observe_time(f1.timestamp_s)
            p1, p2 = cloud_xyzp(c1, self.power_field), cloud_xyzp(c2, self.power_field)
            x = enc.encode_frame(p1, p2)
            t1 = time.perf_counter()
            joints = np.asarray(self.predict(x), np.float32).reshape(-1, 25, 3)[0]
            t2 = time.perf_counter()
            self.meters["encode"].add(t1 - t0)
            self.meters["model"].add(t2 - t1)
            self.meters["e2e"].add(t2 - max(f1.arrival_s, f2.arrival_s))
            self._out_times[self.frames_out % self._out_times.size] = time.monotonic()
            self.frames_out += 1
            sk = Skeleton(frame=int(f1.frame), timestamp_s=float(f1.timestamp_s), joints_m=joints,
                          r1=p1[:, :4], r2=p2[:, :4], truth_m=f1.truth_m)
            chip = getattr(self.source, "chip_tracks", {}).get("R-1")
            tf = self.tracker.step(c1) if self.tracker is not None else None
            a = tf.active if tf is not None else None
            if tf is not None:  # one skeleton per track, from its own points (live.people)
                from .people import track_skeletons

                sk["people"], sk["n_ambiguous"] = track_skeletons(enc, self.predict, tf, p1, p2,
                                                                  centre_xy_m=self.people_centre_xy_m)
                self.meters["people"].add(time.perf_counter() - t2)
            if a is None and chip is not None and int(f1.frame) in chip:  # the chip's own tracker (TI TLVs)
                a = chip[int(f1.frame)].active
            if a is not None:
                sk["tracks"] = [[int(t["id"]), float(t["x_m"]), float(t["y_m"]), float(t["z_m"])] for t in a]
            if self.recorder is not None:
                self.recorder.skeleton(sk)
            if self.on_output is not None:
                self.on_output(sk)
            self._busy["pose"] = False

    # ------------------------------------------------------------------ metrics
    def fps(self) -> float:
        """Skeletons per second over the last (up to 64) outputs (``metrics()["mean_fps"]``: over the run)."""
        n = min(self.frames_out, self._out_times.size)
        if n < 2:
            return 0.0
        last = self._out_times[(self.frames_out - 1) % self._out_times.size]
        first = self._out_times[(self.frames_out - n) % self._out_times.size]
        return float((n - 1) / (last - first)) if last > first else 0.0

    def flow(self) -> dict:
        """Where every frame went, in counts that add up.

        Per radar: ``frames_in`` (what the source delivered) = ``dropped_in``
        (its input queue, the chain behind) + ``dropped_assoc`` (the
        association queue) + ``paired`` + ``unmatched`` (no partner within
        the tolerance) + ``pending`` (waiting for a partner) + ``in_stages``
        (queued or being processed: 0 once the session stopped). And
        ``pairs`` = ``dropped_pose`` (the pose queue, the network behind) +
        ``skeletons`` + ``pose_in_stages``.
        """
        q = self.queues
        pending = self.associator.pending()
        radars = {}
        for r in RADARS:
            frames_in = int(q[f"in_{r}"].put_count)
            dropped_in = int(q[f"in_{r}"].dropped)
            dropped_assoc = int(q["assoc"].dropped_by.get(r, 0))
            fates = dropped_in + dropped_assoc + self.associator.pairs + self.associator.unmatched[r] + pending[r]
            radars[r] = {"frames_in": frames_in, "dropped_in": dropped_in, "dropped_assoc": dropped_assoc,
                         "paired": int(self.associator.pairs), "unmatched": int(self.associator.unmatched[r]),
                         "pending": int(pending[r]), "in_stages": frames_in - fates}
        pairs = int(self.associator.pairs)
        dropped_pose = int(q["pose"].dropped)
        return {"radars": radars, "pairs": pairs, "dropped_pose": dropped_pose, "skeletons": int(self.frames_out),
                "pose_in_stages": pairs - dropped_pose - int(self.frames_out)}

    def metrics(self) -> dict:
        """JSON-ready: fps, skeletons, per-stage latency, queue drops, unmatched frames, the :meth:`flow` of
        the frames, source counters."""
        elapsed = 0.0 if self._started is None else time.monotonic() - self._started
        return {
            "fps": self.fps(),
            "mean_fps": self.frames_out / elapsed if elapsed > 0 else 0.0,
            "skeletons": int(self.frames_out),
            "elapsed_s": elapsed,
            "flow": self.flow(),
            "stages": {k: m.summary() for k, m in self.meters.items()},
            "drops": {k: q.dropped for k, q in self.queues.items()},
            "pairs": self.associator.pairs,
            "unmatched": dict(self.associator.unmatched),
            "source": self.source.describe(),
            "source_error": self.source.error,
            "errors": list(self.errors[-5:]),
        }
