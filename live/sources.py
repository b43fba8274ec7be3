"""Where the live radar frames come from.

Every source yields :class:`RadarFrame` s of the two radars ``"R-1"`` and
``"R-2"`` through a callback (``emit``) from its own threads, until
:meth:`Source.stop`. A frame carries either an int16 ADC frame (raw
sources: the chain runs in the pipeline) or a point cloud in the board's
frame (TI's on-chip detections); :attr:`Source.world` says when the clouds
are already in world axes (point files written by ``fmcw process`` with a
mounting).

Sources:

:class:`SimSource`
    the chirp simulator in process: a person seen by the paper's two radars,
    ADC frames computed once for a loop of frames, then sent at the frame rate;
:class:`DcaUdpSource`
    one DCA1000's raw ADC over UDP (real card, or :class:`hw.emulator.EmulatedDCA1000`
    via :func:`emulated_dca1000`);
:class:`BoardSource`
    one board's data port (TI's point cloud), the board configured first and
    sent ``sensorStop`` at the end (real board, or :class:`hw.emulator.EmulatedBoard`
    via :func:`emulated_boards`);
:class:`ReplaySource`
    recorded files at their recorded frame rate times ``speed``: a
    ``fmcw live --record`` folder, a ``fmcw simulate`` folder (captures of
    R-1 and R-2), point NPZ files, ``.dat`` data-port recordings.

:class:`Pair` of sources runs one source per radar together.
"""

from __future__ import annotations

import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmcw.boards import Mounting
from fmcw.errors import CaptureError, HardwareError, ParameterError

__all__ = ["RadarFrame", "Source", "Pair", "SimSource", "DcaUdpSource", "BoardSource", "ReplaySource",
           "emulated_dca1000", "emulated_boards", "paper_mountings", "Pacer"]


@dataclass
class RadarFrame:
    """One frame of one radar.

    Attributes
    ----------
    radar : str
        ``"R-1"`` or ``"R-2"``.
    frame : int
        Frame number of that radar.
    timestamp_s : float
        Frame time on the source's clock (seconds), used for association.
    adc : numpy.ndarray or None
        int16 ADC frame ``(n_loops, n_tx, n_rx, n_samples[, 2])`` of a raw source.
    cloud : fmcw.pointcloud.PointCloud or None
        Points of a point source (board axes unless the source's ``world``).
    arrival_s : float
        ``time.perf_counter()`` when the frame was complete on this host (latency origin).
    """

    radar: str
    frame: int
    timestamp_s: float
    adc: np.ndarray | None = None
    cloud: object = None
    arrival_s: float = 0.0
    truth_m: np.ndarray | None = None  # the simulator's true joints (25, 3), world axes; None off the simulator


def paper_mountings(position_m=(0.0, 0.0, 1.0)) -> dict:
    """The mm-Pose set-up: R-1 at ``position_m`` looking along +y, R-2 there turned 90° (roll -90°)."""
    return {"R-1": Mounting(position_m=position_m), "R-2": Mounting.elevation_radar(position_m)}


class Pacer:
    """Sleeps so that frames go out at their recorded times divided by ``speed``.

    The first call fixes the origin; ``wait(t)`` returns when the wall clock
    reaches ``origin + (t - t0) / speed``, or at once when ``stop`` is set.
    With ``max_step_s`` a gap between two frames' stamps counts as at most
    that long (a recording's own frame period bounds the wait: a stamp 10⁹ s
    on does not hang the replay); stamps going back count as no gap.
    """

    def __init__(self, speed: float, stop: threading.Event, *, max_step_s: float | None = None):
        speed = float(speed)
        if not np.isfinite(speed) or speed <= 0:
            raise ParameterError(f"speed = {speed!r} is outside the allowed range (0, inf)")
        if max_step_s is not None and not (np.isfinite(max_step_s) and max_step_s > 0):
            raise ParameterError(f"max_step_s = {max_step_s!r} is outside the allowed range (0, inf)")
        self.speed = speed
        self.stop = stop
        self.max_step_s = None if max_step_s is None else float(max_step_s)
        self._t0 = None
        self._w0 = 0.0
        self._last_t = None
        self._play_s = 0.0  # recorded time played so far, gaps bounded

    def wait(self, t_s: float) -> bool:
        """Wait for the send time of a frame stamped ``t_s``; False once stopped."""
        t_s = float(t_s)
        if self._t0 is None:
            self._t0, self._w0, self._last_t = t_s, time.monotonic(), t_s
        step = max(0.0, t_s - self._last_t)
        if self.max_step_s is not None:
            step = min(step, self.max_step_s)
        self._play_s += step
        self._last_t = max(self._last_t, t_s)
        due = self._w0 + self._play_s / self.speed
        delay = due - time.monotonic()
        if delay > 0:
            return not self.stop.wait(delay)
        return not self.stop.is_set()


class Source:
    """Base of the sources: ``start(emit)``, ``stop()``, and what the frames are.

    Attributes
    ----------
    cfg : fmcw.config.RadarConfig or None
        The chirp profile (needed by raw sources for the chain).
    raw : bool
        Frames carry ADC data.
    world : bool
        Clouds are already in world axes.
    mountings : dict
        ``{"R-1": Mounting, "R-2": Mounting}``.
    finished : threading.Event
        Set when the source has nothing more to send (a replay's end).
    error : str or None
        Why the source stopped early.
    stats : dict
        Source-specific counters (lost frames, bytes, ...).
    """

    raw = False
    world = False
    kind = "source"

    def __init__(self, cfg=None, mountings=None):
        self.cfg = cfg
        self.mountings = dict(mountings or paper_mountings())
        self.finished = threading.Event()
        self.error = None
        self.stats = {}
        self._stop = threading.Event()
        self._threads = []

    def start(self, emit) -> None:
        self._stop.clear()
        t = threading.Thread(target=self._guarded, args=(emit,), name=f"live-{self.kind}", daemon=True)
        t.start()
        self._threads.append(t)

    def _guarded(self, emit) -> None:
        try:
            self._run(emit)
        except Exception as exc:  # noqa: BLE001 - reported by the pipeline, not lost in a thread
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.finished.set()

    def _run(self, emit) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def reference_frames(self, radar: str):
        """The ADC frames a radar's calibDcRangeSig averages when they are known before the stream starts
        (the start of a replayed capture), else None: the chain then calibrates on the frames as they come."""
        return None

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5.0)
        self._threads = []

    def describe(self) -> dict:
        return {"kind": self.kind, "raw": self.raw, "world": self.world, **self.stats}


class Pair(Source):
    """Two one-radar sources (``{"R-1": src, "R-2": src}``) run as one."""

    kind = "pair"

    def __init__(self, parts: dict, cfg=None, mountings=None, cleanup=()):
        super().__init__(cfg, mountings)
        self.parts = parts
        self.raw = all(p.raw for p in parts.values())
        self.world = all(p.world for p in parts.values())
        self.kind = "+".join(sorted({p.kind for p in parts.values()}))
        self._cleanup = list(cleanup)

    def start(self, emit) -> None:
        for p in self.parts.values():
            p.start(emit)
        t = threading.Thread(target=self._watch, daemon=True)
        t.start()
        self._threads.append(t)

    def _watch(self):
        while not self._stop.is_set():
            errors = [f"{r}: {p.error}" for r, p in self.parts.items() if p.error]
            if errors:
                self.error = "; ".join(errors)
            if all(p.finished.is_set() for p in self.parts.values()):
                self.finished.set()
                return
            self._stop.wait(0.05)

    def stop(self) -> None:
        for p in self.parts.values():
            p.stop()
        super().stop()
        for fn in self._cleanup:
            fn()
        self._cleanup = []

    def describe(self) -> dict:
        return {"kind": self.kind, "raw": self.raw, "world": self.world,
                **{r: p.stats for r, p in self.parts.items()}}


# --------------------------------------------------------------------------- simulator


def simulated_frames(cfg, scene: str = "arms", n_frames: int = 40, seed: int = 0, n_scatterers: int = 200,
                     clutter: bool = False, n_people: int = 1):
    """ADC frames of both paper radars and the skeletons: ``({"R-1": (n, ...), "R-2": ...}, joints (n, 25, 3), scene)``.

    ``n_people``: people of the scene (:func:`fmcw.simulate.make_scene`; ``"crowd"``: walking, stopping,
    crossing); ``joints`` are the first person's."""
    from fmcw.simulate import SceneSimulator, make_scene

    if int(n_frames) < 1:
        raise ParameterError(f"loop frames = {n_frames!r} is outside the allowed range [1, inf)")
    sc = make_scene(scene, seed, clutter=clutter, n_scatterers=int(n_scatterers), n_people=int(n_people))
    sim = SceneSimulator(sc, cfg, mode="fast", seed=seed)
    frames = {r.name: [] for r in sc.radars}
    joints = []
    for k in range(int(n_frames)):
        for name, fr in sim.frame(k).items():
            frames[name].append(fr)
        joints.append(sim.skeleton(k)[0] if sc.people else np.full((25, 3), np.nan))
    return {k: np.stack(v) for k, v in frames.items()}, np.asarray(joints, np.float32), sc


class SimSource(Source):
    """The simulator in process: a loop of ``n_frames`` two-radar ADC frames sent at the frame rate.

    R-2's frames are stamped ``r2_offset_s`` after R-1's (two boards are never
    triggered at the same instant), so association has something to do.
    ``duration_frames`` bounds the frames sent (None: until stopped).
    """

    raw = True
    kind = "sim"

    def __init__(self, cfg, *, scene="arms", n_frames=40, seed=0, n_scatterers=200, speed=1.0,
                 r2_offset_s=0.002, duration_frames=None, frames=None, n_people=1):
        from fmcw.config import load_config

        cfg = load_config(cfg)
        super().__init__(cfg)
        self.joints_m = None
        if frames is None:
            frames, self.joints_m, sc = simulated_frames(cfg, scene, n_frames, seed, n_scatterers, n_people=n_people)
            self.mountings = {r.name: r.mounting for r in sc.radars}
        self.frames = frames
        self.speed = float(speed)
        self.r2_offset_s = float(r2_offset_s)
        self.duration_frames = duration_frames
        self.stats = {"frames_sent": 0, "loop_frames": int(len(frames["R-1"]))}

    def _run(self, emit):
        pacer = Pacer(self.speed, self._stop)
        period = float(self.cfg.frame_period_s)
        n = len(self.frames["R-1"])
        k = 0
        while self.duration_frames is None or k < self.duration_frames:
            t = k * period
            if not pacer.wait(t):
                return
            truth = None if self.joints_m is None else self.joints_m[k % n]
            for radar, dt in (("R-1", 0.0), ("R-2", self.r2_offset_s)):
                emit(RadarFrame(radar, k, t + dt, adc=self.frames[radar][k % n], arrival_s=time.perf_counter(),
                                truth_m=truth))
            self.stats["frames_sent"] = k = k + 1


# --------------------------------------------------------------------------- DCA1000 UDP


class DcaUdpSource(Source):
    """One DCA1000's raw ADC stream over UDP, assembled into frames as it arrives.

    Datagrams are accepted only from ``card_address`` (the card sends its
    data from its control port, 1024); each carries a sequence number and the
    stream byte offset of its payload (the 10-byte header), so a frame is
    complete when all its bytes have arrived. A frame with missing bytes is
    dropped when a later frame begins (counted in ``stats["frames_incomplete"]``),
    never zero-filled. Frame ``k`` is stamped with the host time of the first
    datagram plus ``k`` frame periods (the stream's own clock: steadier than
    arrival times for pairing with the other radar).

    Parameters
    ----------
    cfg : RadarConfig
    radar : {"R-1", "R-2"}
    host_ip, data_port : where to listen (``data_port`` 0 picks a free port, see :attr:`address`).
    card_address : (str, int) or None
        The only sender accepted (None: the first sender is taken as the card).
    start : callable, optional
        Called once listening (starts the card's recording).
    finish : callable, optional
        Called by :meth:`stop` (stops the card's recording).
    """

    raw = True
    kind = "dca1000"

    def __init__(self, cfg, radar: str, *, host_ip: str = "192.168.33.30", data_port: int = 4098,
                 card_address=None, start=None, finish=None, lanes=None):
        from fmcw.capture.layout import FrameLayout

        super().__init__(cfg)
        self.radar = radar
        self.layout = FrameLayout.from_config(cfg, lanes=lanes)
        self.card_address = None if card_address is None else (socket.gethostbyname(card_address[0]),
                                                               int(card_address[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
            self.sock.bind((host_ip, int(data_port)))
        except OSError as exc:
            self.sock.close()
            raise HardwareError(f"cannot listen for DCA1000 data on {host_ip}:{data_port} ({exc})") from exc
        self.sock.settimeout(0.1)
        self.address = self.sock.getsockname()
        self._on_start = start
        self._on_finish = finish
        self.stats = {"frames": 0, "frames_incomplete": 0, "datagrams": 0, "rejected": 0, "bytes": 0}

    def _run(self, emit):
        from hw.dca1000 import HEADER_BYTES, decode_data_header

        fb = self.layout.frame_bytes
        buf = bytearray(fb)
        have = 0
        current = -1
        t_start = None  # host time of the first datagram: frame k is stamped t_start + k * period
        period = float(self.cfg.frame_period_s)
        if self._on_start is not None:
            self._on_start()
        while not self._stop.is_set():
            try:
                data, src = self.sock.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            if self.card_address is None:
                self.card_address = src
            if src != self.card_address or len(data) <= HEADER_BYTES:
                self.stats["rejected"] += 1
                continue
            self.stats["datagrams"] += 1
            _, offset = decode_data_header(data)
            if t_start is None:
                t_start = time.time() - (offset // fb) * period
            payload = memoryview(data)[HEADER_BYTES:]
            pos = 0
            while pos < len(payload):
                k, within = divmod(offset + pos, fb)
                if k != current:
                    if current >= 0 and have < fb:
                        self.stats["frames_incomplete"] += 1
                    current, have = k, 0
                n = min(len(payload) - pos, fb - within)
                buf[within:within + n] = payload[pos:pos + n]
                have += n
                pos += n
                self.stats["bytes"] += n
                if have == fb:
                    words = np.frombuffer(bytes(buf), np.int16)
                    adc = self.layout.decode(words)
                    emit(RadarFrame(self.radar, int(k), t_start + k * period, adc=adc,
                                    arrival_s=time.perf_counter()))
                    self.stats["frames"] += 1
                    have = fb + 1  # complete: later bytes of this frame (duplicates) do not count again

    def stop(self):
        super().stop()
        if self._on_finish is not None:
            try:
                self._on_finish()
            except (HardwareError, OSError) as exc:
                self.error = self.error or f"stopping the DCA1000: {exc}"
            self._on_finish = None
        self.sock.close()


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def emulated_dca1000(cfg, *, speed=1.0, **sim) -> Pair:
    """Two :class:`hw.emulator.EmulatedDCA1000` on loopback streaming simulated frames, received by :class:`DcaUdpSource`.

    The emulators cycle through a loop of simulated frames at the profile's
    frame rate times ``speed`` (their ADC byte rate).
    """
    from fmcw.config import load_config
    from hw.dca1000 import DCA1000
    from hw.emulator import EmulatedDCA1000

    cfg = load_config(cfg)
    frames, _, sc = simulated_frames(cfg, **sim)
    from fmcw.capture.layout import FrameLayout

    rate_mbps = FrameLayout.from_config(cfg).frame_bytes * 8 / float(cfg.frame_period_s) * float(speed) / 1e6
    parts, cleanup = {}, []
    for radar in ("R-1", "R-2"):
        port = _free_udp_port()
        emu = EmulatedDCA1000(frames=frames[radar], cfg=cfg, repeat=True, rate_mbps=rate_mbps,
                              data_address=("127.0.0.1", port)).start()
        dca = DCA1000(emu.address[0], "127.0.0.1", config_port=emu.address[1], host_config_port=0)
        cleanup += [emu.stop, dca.close]
        parts[radar] = DcaUdpSource(cfg, radar, host_ip="127.0.0.1", data_port=port, card_address=emu.data_source,
                                    start=dca.start_record, finish=dca.stop_record)
    return Pair(parts, cfg, {r.name: r.mounting for r in sc.radars}, cleanup)


# --------------------------------------------------------------------------- boards


class BoardSource(Source):
    """One TI board: configured over its CLI port, its data port's TLV packets read as point clouds.

    Frames are stamped with this host's clock when complete. :meth:`stop`
    sends ``sensorStop`` and closes both ports.
    """

    kind = "board"

    def __init__(self, cfg, radar: str, *, cli_port, data_port, data_baud: int = 921600, configure: bool = True,
                 idle_timeout_s: float = 5.0):
        from fmcw.config import load_config

        super().__init__(load_config(cfg))
        self.radar = radar
        self.cli_port, self.data_port = cli_port, data_port
        self.data_baud = int(data_baud)
        self.configure = configure
        self.idle_timeout_s = float(idle_timeout_s)
        self.board = None
        self.stats = {"frames": 0, "frames_missing": 0, "bytes_dropped": 0}

    def _run(self, emit):
        from hw.board import Board, open_serial
        from hw.uart import UartParser, read_frames

        data = open_serial(self.data_port, self.data_baud, 0.05)
        try:
            self.board = Board(self.cli_port)
            if self.configure:
                self.board.configure(self.cfg, start=True)
            parser = UartParser(self.cfg)
            for fr in read_frames(data, self.cfg, parser=parser, idle_timeout_s=self.idle_timeout_s):
                if self._stop.is_set():
                    break
                cloud = fr.cloud
                emit(RadarFrame(self.radar, int(fr.frame_number), time.time(), cloud=cloud,
                                arrival_s=time.perf_counter()))
                self.stats.update(frames=self.stats["frames"] + 1, frames_missing=parser.stats.frames_missing,
                                  bytes_dropped=parser.stats.bytes_dropped)
        finally:
            if hasattr(data, "close"):
                data.close()

    def stop(self):
        self._stop.set()
        for t in self._threads:
            t.join(5.0)
        self._threads = []
        if self.board is not None:
            try:
                self.board.sensor_stop()
            except HardwareError as exc:
                self.error = self.error or f"sensorStop on {self.cli_port}: {exc}"
            finally:
                self.board.close()
                self.board = None


def emulated_boards(cfg, *, seed: int = 0) -> Pair:
    """Two :class:`hw.emulator.EmulatedBoard` s (a walker, TI-style point clouds), read as :class:`BoardSource` s.

    R-2's emulator sees the walker turned into its own board axes (roll -90°),
    as the paper's second board would.
    """
    from fmcw.config import load_config
    from fmcw.simulate import Scatterer
    from hw.emulator import EmulatedBoard, scene_scatterers

    cfg = load_config(cfg)
    mount = paper_mountings()
    rot = mount["R-2"].rotation.T @ mount["R-1"].rotation  # R-1 board axes -> R-2 board axes

    def r2_scene(frame, c):
        s = scene_scatterers("walker", frame, c, seed=seed)
        t = float(frame) * float(c.frame_period_s)
        return Scatterer(np.asarray(s.position_at(t)) @ rot.T, np.asarray(s.velocity_mps) @ rot.T,
                         np.asarray(s.rcs_dbsm), t)

    parts, cleanup = {}, []
    for radar, scene in (("R-1", "walker"), ("R-2", r2_scene)):
        emu = EmulatedBoard(scene=scene, seed=seed, points="scatterers").start()
        cleanup.append(emu.stop)
        parts[radar] = BoardSource(cfg, radar, cli_port=emu.cli_port, data_port=emu.data_port)
    return Pair(parts, cfg, mount, cleanup)


# --------------------------------------------------------------------------- replay


def _frame_starts(side: dict, path) -> np.ndarray:
    """``frames.frame_start_s`` of a ``fmcw simulate`` sidecar: a list of numbers (empty when absent)."""
    frames = side.get("frames", {})
    starts = frames.get("frame_start_s", []) if isinstance(frames, dict) else None
    if not isinstance(starts, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                               for v in starts):
        from fmcw.untrusted import excerpt

        raise CaptureError(f"{path}: frames.frame_start_s = {excerpt(starts)} is not a list of numbers")
    return np.asarray(starts, np.float64)


class ReplaySource(Source):
    """Recorded frames at their recorded rate times ``speed``.

    ``path`` may be:

    - a ``fmcw live --record`` folder (``live.json``; captures or point chunks of R-1 and R-2);
    - a ``fmcw simulate`` folder (``scene.json``, ``R-1/`` and ``R-2/`` captures);
    - a point NPZ (``fmcw process`` / :func:`fmcw.pointcloud.save_npz`; world or board axes as its
      provenance says, world axes for a file without provenance), with ``r2_path``
      the R-2 one, or a pose recording holding ``r2_*`` arrays;
    - a ``.dat`` data-port recording (board axes), with ``r2_path`` the R-2 one.

    ``loop`` replays from the start again at the end (the timestamps go on). A ``cfg`` given for a
    ``fmcw simulate`` folder that contradicts its captures' profile is refused unless
    ``cfg_overrides_sidecar`` (:func:`fmcw.capture.find_capture_profile`).
    """

    kind = "replay"

    def __init__(self, path, *, r2_path=None, cfg=None, speed=1.0, loop=False, mountings=None,
                 cfg_overrides_sidecar=False):
        from fmcw.config import RadarConfig, load_config

        p = Path(path)
        super().__init__(None, mountings)
        self.path, self.speed, self.loop = p, float(speed), bool(loop)
        self.chip_tracks = {}  # radar -> {frame: fmcw.tracking.TrackFrame} of a people-tracking demo's .dat
        Pacer(self.speed, self._stop)  # validates speed
        self._streams = {}
        if p.is_dir() and (p / "live.json").is_file():
            from .record import open_recording

            rec = open_recording(p)
            self.cfg, self.raw, self.world = rec["cfg"], rec["raw"], rec["world"]
            self.mountings = rec["mountings"]
            self._streams = rec["streams"]
        elif p.is_dir() and (p / "scene.json").is_file():
            from fmcw.capture import open_capture
            from fmcw.simulate.sidecar import read_sidecar

            side = read_sidecar(p / "scene.json")
            self.cfg = RadarConfig.from_text(side["config"]["text"], source=str(p / "scene.json"))
            if cfg is not None:  # refused where it contradicts the captures' own profile, unless on purpose
                from fmcw.capture import find_capture_profile

                first = sorted((p / "R-1").glob("adc_data*"))
                self.cfg = find_capture_profile(first[0] if first else p / "R-1" / "adc_data.bin", cfg,
                                                overrides_sidecar=cfg_overrides_sidecar).config
            self.mountings = self._sidecar_mountings(side)
            self.raw = True
            starts = _frame_starts(side, p / "scene.json")
            for radar in ("R-1", "R-2"):
                caps = [f for f in sorted((p / radar).glob("adc_data*")) if f.suffix in (".bin", ".pkt", ".pcap", ".fmcwz")]
                if not caps:
                    raise CaptureError(f"{p / radar}: no capture (adc_data*.bin/.pkt/.pcap) of {radar}")
                cap = open_capture(caps[0], self.cfg)
                n = len(cap)
                stamps = starts[:n] if starts.size >= n else np.arange(n) * float(self.cfg.frame_period_s)
                self._streams[radar] = [("adc", k, float(stamps[k]), cap) for k in range(n)]
        elif p.suffix == ".npz":
            self.cfg = None if cfg is None else load_config(cfg)
            q = p if r2_path is None else Path(r2_path)
            (self._streams["R-1"], w1), (self._streams["R-2"], w2) = (
                self._npz_stream(p, ""), self._npz_stream(q, "r2_" if r2_path is None else ""))
            if w1 != w2:
                raise ParameterError(f"--replay {p} and its R-2 clouds ({q}) are in different axes (one in world "
                                     "axes, one in its board's): process both with or both without a mounting")
            self.world = w1
        elif p.suffix == ".dat":
            from hw.uart import parse_recording

            if r2_path is None:
                raise ParameterError(f"--replay {p}: a data-port recording is one radar; give R-2's with --replay-r2")
            self.cfg = load_config(cfg)
            for radar, q in (("R-1", p), ("R-2", Path(r2_path))):
                clouds = parse_recording(q, self.cfg).clouds
                if not any(len(c) for c in clouds):  # a people-tracking demo's: points and tracks in its TLVs
                    from hw.tracker_tlv import read_tracker_recording
                    from hw.uart import read_recording

                    chip = read_tracker_recording(read_recording(q, self.cfg))
                    if chip is not None:
                        clouds = chip.clouds
                        self.chip_tracks[radar] = {f.frame: f for f in chip.frames}
                self._streams[radar] = [("cloud", int(c.frame), self._dat_time(c, k), c)
                                        for k, c in enumerate(clouds)]
        else:
            raise ParameterError(f"--replay {p}: not a live recording folder (live.json), a fmcw simulate folder "
                                 "(scene.json), a point NPZ or a .dat data-port recording")
        for radar in ("R-1", "R-2"):
            if not self._streams.get(radar):
                raise CaptureError(f"{p}: no frames of {radar} to replay")
        self.frame_period_s = self._check_stamps(p)
        self.stats = {"frames_sent": 0, **{f"frames_{r}": len(s) for r, s in self._streams.items()}}

    #: A gap between two replayed frames waits at most this many frame periods (a lost frame or two still shows).
    MAX_GAP_PERIODS = 2.0

    def _check_stamps(self, p) -> float:
        """Refuse non-finite timestamps; the recording's frame period (the profile's, else the median step)."""
        steps = []
        for radar, stream in self._streams.items():
            ts = np.array([e[2] for e in stream], np.float64)
            bad = int((~np.isfinite(ts)).sum())
            if bad:
                raise CaptureError(f"{p}: {bad} of {radar}'s {ts.size} frame timestamps are not finite (NaN or "
                                   "infinite): the recording is damaged; nothing to pace the replay by")
            d = np.diff(ts)
            steps.append(d[d > 0])
        if self.cfg is not None and np.isfinite(self.cfg.frame_period_s) and self.cfg.frame_period_s > 0:
            return float(self.cfg.frame_period_s)
        d = np.concatenate(steps)
        return float(np.median(d)) if d.size else 0.05

    def reference_frames(self, radar: str):
        """The first ADC frames of a replayed capture (what ``fmcw process`` calibrates calibDcRangeSig from)."""
        if not self.raw:
            return None
        return (obj[k] for kind, k, _t, obj in self._streams.get(radar, ()) if kind == "adc")

    def _sidecar_mountings(self, side) -> dict:
        out = dict(self.mountings)
        for r in side.get("radars", []):
            m = r.get("mounting") if isinstance(r, dict) else None
            if isinstance(m, dict) and r.get("name") in ("R-1", "R-2"):
                out[r["name"]] = Mounting(**{k: m[k] for k in ("position_m", "yaw_deg", "pitch_deg", "roll_deg")
                                             if k in m})
        return out

    def _dat_time(self, cloud, k):
        t = float(cloud.timestamp_s)
        return t if t > 0 or k == 0 else k * float(self.cfg.frame_period_s)

    @staticmethod
    def _npz_stream(path, prefix):
        """``(stream, world)`` of the clouds ``prefix*`` of a point NPZ; ``world`` from the file's provenance
        (``mounting.axes``), world axes for a file written before provenance existed."""
        from fmcw.pointcloud import POINT_DTYPE, POINT_FIELDS, CheckedNpz, PointCloud, read_point_arrays, \
            read_provenance

        with CheckedNpz(path) as npz:
            if prefix and f"{prefix}frame_offsets" not in npz:
                raise ParameterError(f"{path}: one radar's points (no r2_* arrays); give R-2's file with --replay-r2")
            data = read_point_arrays(npz, prefix=prefix)
            prov = read_provenance(npz, prefix=prefix)
        off = data["frame_offsets"]
        pts = np.zeros(int(off[-1]), POINT_DTYPE)
        for name in POINT_FIELDS:
            if name in data:
                pts[name] = data[name]
        idx, ts = data["frame_index"], data["frame_timestamp_s"]
        stream = [("cloud", int(idx[k]), float(ts[k]), PointCloud(pts[off[k]:off[k + 1]].copy(), int(idx[k]),
                                                                  float(ts[k]))) for k in range(off.size - 1)]
        axes = ((prov or {}).get("mounting") or {}).get("axes", "world")
        return stream, axes == "world"

    def stop(self) -> None:
        super().stop()
        self.close()

    def close(self) -> None:
        """Close the replayed captures (each once); the source replays nothing after it."""
        captures = {id(obj): obj for stream in self._streams.values() for kind, _k, _t, obj in stream if kind == "adc"}
        for cap in captures.values():
            cap.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def _run(self, emit):
        pacer = Pacer(self.speed, self._stop, max_step_s=self.MAX_GAP_PERIODS * self.frame_period_s)
        merged = sorted(((t, radar, kind, k, obj) for radar, s in self._streams.items() for kind, k, t, obj in s),
                        key=lambda e: e[0])
        t_first, t_last = merged[0][0], merged[-1][0]
        span = (t_last - t_first) + self.frame_period_s
        lap = 0
        while True:
            shift = lap * span
            for t, radar, kind, k, obj in merged:
                if not pacer.wait(t + shift):
                    return
                adc = obj[k] if kind == "adc" else None
                cloud = obj if kind == "cloud" else None
                emit(RadarFrame(radar, k, t + shift, adc=adc, cloud=cloud, arrival_s=time.perf_counter()))
                self.stats["frames_sent"] += 1
            lap += 1
            if not self.loop:
                return

