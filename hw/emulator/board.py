"""An emulated TI mmWave board running the SDK 3.x out-of-box demo, for work and tests without hardware.

:class:`EmulatedBoard` opens two pseudo-terminals, the CLI port and the data
port. On the CLI port it answers like the SDK 3.x out-of-box demo: the
command echoed, ``Done`` or ``Error -1`` (for lines that
:class:`fmcw.config.RadarConfig` rejects), ``'x' is not recognized as a CLI
command``, then the prompt ``mmwDemo:/>``. After ``sensorStart`` it writes one
UART TLV packet (:func:`hw.uart.build_packet`) per frame period to the data
port (the TLVs that the profile's ``guiMonitor`` line asks for). By default
each frame's points are what the demo would detect: the scene's ADC frame is
simulated (:class:`hw.emulator.scenes.SceneFrames`, the simulator's fast
mode) and processed by the radar chain (:class:`fmcw.chain.Chain`) in a
background thread, see :class:`SimulatedRadar`; ``points="scatterers"``
sends the scene's scatterers with noise instead
(:func:`hw.emulator.scenes.scene_points`, no signal processing). Scenes are
those of ``fmcw simulate`` (:mod:`hw.emulator.scenes`).
"""

from __future__ import annotations

import collections
import errno
import os
import queue
import select
import sys
import threading
import time

import numpy as np

from fmcw.config import RadarConfig
from fmcw.errors import ConfigError, FmcwError, ParameterError
from fmcw.pointcloud import PointCloud
from fmcw.simulate import point_target

from ..uart import ProcessingStats, TemperatureReport, build_packet, q9_to_db
from ..board import PROMPT, config_lines
from .scenes import DEFAULT_SCATTERERS, SceneFrames, resolve_scene, scene_points

__all__ = ["EmulatedBoard", "SimulatedRadar", "processing_stats", "warm_up", "POINT_SOURCES"]

#: Commands of the SDK 3.x demo CLI (plus SDK 2.x ``peakGrouping``) that the
#: emulated board accepts.
_KNOWN = {
    "dfeDataOutputMode", "channelCfg", "adcCfg", "adcbufCfg", "profileCfg", "chirpCfg", "frameCfg",
    "advFrameCfg", "subFrameCfg", "lowPower", "guiMonitor", "cfarCfg", "multiObjBeamForming",
    "calibDcRangeSig", "clutterRemoval", "extendedMaxVelocity", "bpmCfg", "lvdsStreamCfg",
    "compRangeBiasAndRxChanPhase", "measureRangeBiasAndRxChanPhase", "aoaFovCfg", "cfarFovCfg",
    "CQRxSatMonitor", "CQSigImgMonitor", "analogMonitor", "calibData", "peakGrouping",
    "nearFieldCfg", "configDataPort",
}

#: dB of one step of the demo's Q9 log2 magnitudes.
_DB_PER_Q9 = float(q9_to_db(1.0))

_VERSION_TEXT = (
    "Platform                : xWR16xx\r\n"
    "mmWave SDK Version      : 03.05.00.04\r\n"
    "Device Info             : AWR16XX ES 02.00\r\n"
    "RF F/W Version          : 06.02.01.02\r\n"
    "RF F/W Patch            : 00.00.00.00\r\n"
    "mmWaveLink Version      : 01.02.06.06\r\n"
    "Lot number              : 0\r\n"
    "Wafer number            : 0\r\n"
    "Die coordinates in wafer: X = 0, Y = 0\r\n"
)


# =========================================================================== simulated radar


class SimulatedRadar:
    """The emulated board's signal path: scene -> ADC frame -> radar chain -> point cloud.

    Each frame simulates the scene's int16 ADC frame with
    :class:`hw.emulator.scenes.SceneFrames` (``mode="fast"``, thermal noise
    seeded by ``seed`` and the frame number) and runs it through
    :class:`fmcw.chain.Chain` built from the same profile, so the points are
    what the demo's processing of that scene would report: CFAR detections
    with their SNR and noise, ghosts and misses included (with the packaged
    profile's ``clutterRemoval`` on, static scatterers vanish, as on the
    board).

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig
        Chirp profile and processing commands (cfarCfg, clutterRemoval, ...).
    scene : str, fmcw.simulate.Scene, fmcw.simulate.Scatterer or callable
        A name of ``fmcw simulate --scene`` or see
        :func:`hw.emulator.scenes.resolve_scene`.
    seed : int
        The named scene's seed and the noise's.
    board : str or fmcw.boards.Board, optional
        Antenna geometry of both the simulator and the chain (default from
        the profile, as :class:`fmcw.chain.Chain` picks it).
    mode : {"fast", "exact"}
        Simulator mode.
    clutter, n_scatterers :
        Of a named scene, see :func:`hw.emulator.scenes.resolve_scene`.
    **chain_options
        Passed to :class:`fmcw.chain.Chain`.

    Attributes
    ----------
    chain : fmcw.chain.Chain
    frames : hw.emulator.scenes.SceneFrames
        The scene's ADC frames.
    timings : dict
        Seconds spent on the last frame: ``simulate_s``, ``chain_s`` and one
        ``<stage>_s`` per stage of :data:`fmcw.chain.STAGES`.

    Examples
    --------
    >>> from fmcw.config import RadarConfig
    >>> from fmcw.simulate import point_target
    >>> cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
    >>> radar = SimulatedRadar(cfg, point_target(2.0, 1.0, 0.0, rcs_dbsm=0.0), seed=1)
    >>> cloud = radar.frame(0)
    >>> best = int(cloud.snr_db.argmax())
    >>> abs(float(cloud.range_m[best]) - 2.0) < cfg.range_bin_m()
    True
    """

    def __init__(self, cfg, scene="walk", *, seed: int = 0, board=None, mode: str = "fast", clutter: bool = True,
                 n_scatterers: int = DEFAULT_SCATTERERS, **chain_options):
        from fmcw.chain import Chain  # here, not at the top: loading its kernels takes seconds

        self.cfg = cfg
        self.seed = seed
        self.mode = mode
        self.chain = Chain(cfg, board, **chain_options)
        self.board = self.chain.board
        self.frames = SceneFrames(cfg, scene, seed=seed, board=self.board, mode=mode, clutter=clutter,
                                  n_scatterers=n_scatterers)
        self.scene = self.frames.scene
        self.timings = {"simulate_s": 0.0, "chain_s": 0.0}

    def adc(self, frame: int) -> np.ndarray:
        """The simulated int16 ADC frame of ``frame``."""
        return self.frames(frame)

    def frame(self, frame: int) -> PointCloud:
        """Simulate and process ``frame``; the cloud's timestamp is the frame's start on the simulation clock."""
        t0 = time.perf_counter()
        adc = self.adc(frame)
        t1 = time.perf_counter()
        cloud = self.chain(adc, frame=int(frame), timestamp_s=int(frame) * float(self.cfg.frame_period_s))
        t2 = time.perf_counter()
        timings = {"simulate_s": t1 - t0, "chain_s": t2 - t1}
        timings.update({f"{k}_s": float(v) for k, v in self.chain.timings.items()})
        self.timings = timings
        return cloud

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the simulator's and the chain's kernels for this profile.

        Runs frame 0 and then forgets the chain's state (DC calibration).
        """
        self.frame(0)
        self.chain.reset()

    def detection_log2(self) -> np.ndarray:
        """The last frame's detection matrix as the demo's sum over virtual antennas of log2 magnitudes.

        float64 ``(n_range, n_doppler)``, Doppler bin 0 = zero velocity. A
        chain with ``detection="power"`` is converted from its mean power
        per antenna.
        """
        d = self.chain.detection_matrix()
        s = self.chain.settings
        if s.detection == "power":
            nv = s.n_virtual
            d = 0.5 * nv * np.log2(np.maximum(d / nv, 1e-30))
        return d

    def detection_q9(self) -> np.ndarray:
        """:meth:`detection_log2` in the demo's unsigned Q9 (uint16, clipped)."""
        return np.clip(np.rint(self.detection_log2() * 512.0), 0, 65535).astype(np.uint16)

    def azimuth_heatmap(self) -> np.ndarray:
        """Zero-Doppler range spectrum of every virtual antenna, complex ``(n_range, n_virtual)``.

        The Doppler cube's bin 0 divided by the Doppler window's sum: the
        range FFT averaged over the frame's chirps (after clutter removal
        when the profile enables it), as the demo's static azimuth heatmap.
        """
        s = self.chain.settings
        zero = self.chain.doppler_cube()[0]  # (n_virtual, n_range)
        return (zero / float(np.sum(s.doppler_window))).T


def processing_stats(cfg, timings: dict, *, frame_period_s: float | None = None,
                     transmit_s: float = 0.0) -> ProcessingStats:
    """The stats TLV of a frame from measured times of this emulator.

    - ``inter_frame_processing_time_s``: the radar chain (``chain_s``), the
      work the demo's DSP does between frames;
    - ``transmit_output_time_s``: ``transmit_s``, the time the previous
      packet took to write to the data port;
    - ``inter_frame_processing_margin_s``: frame period − (simulation +
      chain + transmit), clipped at 0 (0: the emulator cannot keep up and
      skips frames);
    - ``inter_chirp_processing_margin_s``: chirp period − (convert + range
      FFT) per chirp, clipped at 0;
    - ``active_frame_cpu_load_percent``: 100·(convert + range FFT) / active
      frame time; ``inter_frame_cpu_load_percent``: 100·(simulation + chain)
      / frame period. Both exceed 100 when this machine is too slow.
    """
    if frame_period_s is None and cfg is None:
        raise ParameterError("processing_stats needs frame_period_s or cfg (its frame_period_s)")
    period = float(frame_period_s if frame_period_s is not None else cfg.frame_period_s)
    chain_s = float(timings.get("chain_s", 0.0))
    sim_s = float(timings.get("simulate_s", 0.0))
    per_frame = float(timings.get("convert_s", 0.0)) + float(timings.get("range_fft_s", 0.0))
    # without a profile there are no chirps to time: the chirp and active-frame figures read 0
    n_chirps = int(cfg.chirps_per_frame) if cfg is not None else 1
    chirp_s = float(cfg.chirp_period_s) if cfg is not None else 0.0
    active_s = float(cfg.active_frame_time_s) if cfg is not None else 0.0
    return ProcessingStats(
        inter_frame_processing_time_s=chain_s,
        transmit_output_time_s=float(transmit_s),
        inter_frame_processing_margin_s=max(0.0, period - sim_s - chain_s - transmit_s),
        inter_chirp_processing_margin_s=max(0.0, chirp_s - per_frame / n_chirps),
        active_frame_cpu_load_percent=100.0 * per_frame / active_s if active_s > 0 else 0.0,
        inter_frame_cpu_load_percent=100.0 * (sim_s + chain_s) / period if period > 0 else 0.0,
    )


# =========================================================================== board


def _open_pty():
    import tty

    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, slave, os.ttyname(slave)


def _parse_gui_monitor(line: str) -> dict:
    """TLVs asked for by a ``guiMonitor`` line (SDK 3.x 7 fields, SDK 2.x 6)."""
    vals = line.split()[1:]
    if len(vals) == 7:
        vals = vals[1:]
    try:
        det, rng_prof, noise, az, rd, stats = (int(float(v)) for v in vals[:6])
    except ValueError:
        return {}
    return {"points": det, "range_profile": bool(rng_prof), "noise_profile": bool(noise),
            "azimuth_heatmap": bool(az), "range_doppler_heatmap": bool(rd), "stats": bool(stats)}


_WARMED = threading.Event()  # warm_up() of the default profile has run in this process


def warm_up(cfg=None) -> float:
    """Load (or compile) the numba kernels of the simulator and the chain; seconds it took.

    Simulates and processes one frame of ``cfg`` (default: the packaged
    profile, whose kernels serve every complex-ADC profile). Takes a few
    seconds with numba's cache, up to a minute without. ``EmulatedBoard.start``
    calls it once per process, ``fmcw emulate board`` before printing the
    ports, so that the first frames after ``sensorStart`` come on time.
    """
    t0 = time.perf_counter()
    default = cfg is None
    if default:
        cfg = RadarConfig.default()
    # both ways a frame is simulated: a scene of fmcw.simulate in its room, and fixed scatterers
    SimulatedRadar(cfg, "point").warm_up()
    SimulatedRadar(cfg, point_target(2.0, 0.5, 10.0)).warm_up()
    if default:
        _WARMED.set()
    return time.perf_counter() - t0


class _Stream:
    """One sensorStart .. sensorStop run: a producer filling a bounded ring of packets, a writer pacing them."""

    def __init__(self, cfg, first_frame: int, n_frames: int, ring_frames: int, prefill_frames: int):
        self.cfg = cfg
        self.first = int(first_frame)
        self.last = self.first + int(n_frames) - 1 if n_frames else None
        self.ring = queue.Queue(maxsize=ring_frames)
        self.prefill = prefill_frames
        self.stop = threading.Event()
        self.produced = threading.Event()  # the producer has finished
        self.t0 = None  # monotonic time of the first packet
        self.next_frame = self.first
        self.threads = []


#: Where the emulated board's points come from.
POINT_SOURCES = ("chain", "scatterers")


class EmulatedBoard:
    """A TI mmWave board running the SDK 3.x out-of-box demo, on two pseudo-terminals.

    After ``sensorStart`` a producer thread computes the frames and a writer
    thread sends one UART TLV packet per frame period; the CLI thread stays
    free to answer (``sensorStop`` included). With ``points="chain"`` (the
    default) every frame is simulated as ADC data and processed by the radar
    chain (:class:`SimulatedRadar`), so the points, their SNR and noise side
    info, the range and noise profiles and the range-Doppler heatmap (from
    the chain's detection matrix), the azimuth heatmap (zero-Doppler
    spectrum per antenna) and the stats TLV (measured processing times, see
    :func:`processing_stats`) are what the demo would report for that scene.
    ``points="scatterers"`` sends :func:`scene_points` instead (no signal
    processing: fast, for protocol tests) with synthetic profiles.

    The producer runs up to ``ring_frames`` ahead of the writer, which waits
    for ``prefill_frames`` before the first packet. When computing a frame
    takes longer than a frame period and the ring runs dry, frames whose
    send time has already passed are skipped (counted in
    :attr:`frames_skipped`); packets keep the radar's frame numbers, so a
    reader sees the gaps (``UartParser.stats.frames_missing``) and the stats
    TLV shows a zero margin and a CPU load over 100 %.

    Parameters
    ----------
    scene : str, fmcw.simulate.Scene, fmcw.simulate.Scatterer or callable
        What the emulated radar sees: a name of ``fmcw simulate --scene``
        (:data:`fmcw.simulate.SCENES`; the board is the scene's R-1) or see
        :func:`hw.emulator.scenes.resolve_scene`.
    seed : int
        Seeds the scene and the simulator's noise (with the frame number).
    clutter : bool
        Put a named scene in its room (static clutter; the profile's
        ``clutterRemoval`` decides whether the chain sees it).
    n_scatterers : int
        Surface points of a named scene's person.
    sdk : {2, 3}
        Format of the point TLV written.
    platform : int
        Header platform field.
    realtime : bool
        Pace frames at the frame period (else as fast as the reader takes
        them, never skipping).
    frame_period_s : float, optional
        Overrides the profile's frame period for pacing (the simulation
        clock keeps the profile's).
    device : str, optional
        Chip family whose limits RadarConfig checks.
    points : {"chain", "scatterers"}
        See above.
    board : str or fmcw.boards.Board, optional
        Antenna geometry of the simulated radar and its chain.
    ring_frames : int
        Bound of the ring of computed packets (>= 1).
    prefill_frames : int, optional
        Packets computed before the first is sent (default ``min(4, ring_frames)``).
    history_frames : int
        Sent clouds kept in :attr:`sent_clouds`.
    chain_options : dict, optional
        Passed to :class:`fmcw.chain.Chain`.
    warm : bool
        :meth:`start` first runs :func:`warm_up` (once per process, ``points="chain"``
        only): seconds, a minute when numba must compile. False: the first
        stream pays it instead, before its first packet.

    Attributes
    ----------
    cli_port, data_port : str
        Paths of the pseudo-terminals to open (``/dev/pts/N``).
    frame_number : int
        Frame number of the last packet sent.
    frames_computed, frames_sent, frames_dropped, frames_skipped, frames_late : int
        Packets computed; written to the data port; not written because
        nobody read the port; never computed because the emulator was
        behind; sent more than one frame period after their time.
    sent_clouds : collections.deque of PointCloud
        The last ``history_frames`` clouds sent.
    timings : dict
        Seconds of the last computed frame (``simulate_s``, ``chain_s``, stages).
    error : str or None
        Why the last stream stopped early (simulator or chain failure).
    """

    def __init__(self, *, scene="walk", seed: int = 0, sdk: int = 3, platform: int = 0xA1642,
                 realtime: bool = True, frame_period_s: float | None = None, device: str | None = None,
                 points: str = "chain", board=None, ring_frames: int = 8, prefill_frames: int | None = None,
                 history_frames: int = 64, chain_options: dict | None = None, warm: bool = True,
                 clutter: bool = True, n_scatterers: int = DEFAULT_SCATTERERS):
        if sdk not in (2, 3):
            raise ParameterError(f"sdk = {sdk!r} is not one of 2, 3")
        if points not in POINT_SOURCES:
            raise ParameterError(f"points = {points!r} is not one of {POINT_SOURCES}")
        if int(ring_frames) < 1:
            raise ParameterError(f"ring_frames = {ring_frames} is outside the allowed range [1, inf]")
        if prefill_frames is None:
            prefill_frames = min(4, int(ring_frames))
        if not 1 <= int(prefill_frames) <= int(ring_frames):
            raise ParameterError(f"prefill_frames = {prefill_frames} is outside the allowed range "
                                 f"[1, ring_frames = {ring_frames}]")
        if frame_period_s is not None and not frame_period_s > 0:
            raise ParameterError(f"frame_period_s = {frame_period_s} is outside the allowed range (0, inf)")
        self.scene = resolve_scene(scene, seed=seed, clutter=clutter, n_scatterers=n_scatterers)
        self.seed = seed
        self.sdk = sdk
        self.platform = platform
        self.realtime = realtime
        self.frame_period_override = frame_period_s
        self.device = device
        self.points = points
        self.board = board
        self.ring_frames = int(ring_frames)
        self.prefill_frames = int(prefill_frames)
        self.chain_options = dict(chain_options or {})
        self.warm = bool(warm)
        self.lines = []
        self.cfg = None
        self.running = False
        self.frame_number = 0
        self.frames_computed = 0
        self.frames_sent = 0
        self.frames_dropped = 0
        self.frames_skipped = 0
        self.frames_late = 0
        self.sent_clouds = collections.deque(maxlen=int(history_frames))
        self.timings = {}
        self.error = None
        self.history = []  # every CLI line received
        self._gui = {"points": 1, "stats": True}
        self._stop = threading.Event()
        self._stream = None
        self._packet_radar = None
        self._last_transmit_s = 0.0
        self._sums = {"simulate_s": 0.0, "chain_s": 0.0}
        self._maxes = {"simulate_s": 0.0, "chain_s": 0.0}
        self._threads = []
        self._fds = []
        self.cli_port = self.data_port = None

    # ------------------------------------------------------------ lifecycle
    def start(self) -> "EmulatedBoard":
        """Open the ports and answer the CLI (after :func:`warm_up`, once per process, unless ``warm=False``)."""
        if self._threads:
            return self
        if self.points == "chain" and self.warm and not _WARMED.is_set():
            warm_up()
        self._cli_master, self._cli_slave, self.cli_port = _open_pty()
        self._data_master, self._data_slave, self.data_port = _open_pty()
        self._fds = [self._cli_master, self._cli_slave, self._data_master, self._data_slave]
        self._stop.clear()
        # the boot banner, written before anyone can open the port (as a board
        # that booted long ago): a client's first input flush discards it
        self._write_cli("\r\n******************************************\r\n"
                        "xWR16xx MMW Demo 03.05.00.04 (emulated)\r\n"
                        "******************************************\r\n" + PROMPT)
        t = threading.Thread(target=self._cli_loop, name="emulated-board-cli", daemon=True)
        t.start()
        self._threads = [t]
        return self

    def stop(self) -> None:
        self._stop.set()
        self._stop_stream()
        for t in self._threads:
            t.join(2.0)
        self._threads = []
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = []

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def stream_stats(self) -> dict:
        """Counters and processing times (mean and max, seconds) of everything streamed so far."""
        n = max(1, self.frames_computed)
        return {
            "points": self.points,
            "frame_period_s": self.frame_period_s,
            "frames_computed": self.frames_computed,
            "frames_sent": self.frames_sent,
            "frames_dropped": self.frames_dropped,
            "frames_skipped": self.frames_skipped,
            "frames_late": self.frames_late,
            "mean_simulate_s": self._sums["simulate_s"] / n,
            "max_simulate_s": self._maxes["simulate_s"],
            "mean_chain_s": self._sums["chain_s"] / n,
            "max_chain_s": self._maxes["chain_s"],
            "error": self.error,
        }

    # ------------------------------------------------------------ CLI
    def configure(self, cfg) -> bool:
        """Take the profile ``cfg`` as if a client had sent it on the CLI port; True when streaming started.

        The lines are ``sensorStop``, ``flushCfg``, the profile's commands
        (:func:`hw.board.config_lines`) and ``sensorStart``; their answers go
        to the CLI port (and are discarded by the next client's input flush),
        the lines to :attr:`history`. The emulator must be started.
        """
        for line in ["sensorStop", "flushCfg"] + config_lines(cfg) + ["sensorStart"]:
            self._handle(line)
        return self.running

    def _write_cli(self, text: str) -> None:
        data = text.encode("ascii", errors="replace")
        deadline = time.monotonic() + 2.0
        while data and time.monotonic() < deadline and not self._stop.is_set():
            try:
                n = os.write(self._cli_master, data)
                data = data[n:]
            except BlockingIOError:
                select.select([], [self._cli_master], [], 0.05)
            except OSError:
                return

    def _cli_loop(self) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._cli_master], [], [], 0.05)
            except (OSError, ValueError):
                return
            if not ready:
                continue
            try:
                chunk = os.read(self._cli_master, 4096)
            except BlockingIOError:
                continue
            except OSError as exc:
                if exc.errno == errno.EIO:  # no client has the port open
                    time.sleep(0.05)
                    continue
                return
            buf += chunk
            while True:
                cut = [i for i in (buf.find(b"\n"), buf.find(b"\r")) if i >= 0]
                if not cut:
                    break
                i = min(cut)
                end = i + 2 if buf[i:i + 2] == b"\r\n" else i + 1
                line, buf = buf[:i], buf[end:]
                if len(buf) > 1 << 16:
                    buf = b""
                self._handle(line.decode("ascii", errors="replace"))

    def _handle(self, raw: str) -> None:
        line = " ".join(raw.split())
        if not line:
            self._write_cli(PROMPT)
            return
        self.history.append(line)
        out = [line]
        name = line.split()[0]
        if line.startswith("%"):
            out.append("Skipped")
        elif name == "sensorStop":
            if self.running:
                self._stop_stream()
            else:
                out.append("Ignored: Sensor is already stopped")
            out.append("Done")
        elif name == "flushCfg":
            if self.running:
                out.append("Error: sensor is running; send sensorStop first")
                out.append("Error -1")
            else:
                self.lines = []
                out.append("Done")
        elif name == "sensorStart":
            out += self._sensor_start(line)
        elif name == "queryDemoStatus":
            out += [f"Sensor State: {2 if self.running else 0}", "Data port baud rate: 921600", "Done"]
        elif name == "version":
            out += [_VERSION_TEXT.rstrip(), "Done"]
        elif name == "help":
            out += sorted(_KNOWN | {"sensorStart", "sensorStop", "flushCfg", "version", "queryDemoStatus"})
            out.append("Done")
        elif name not in _KNOWN:
            out.append(f"'{name}' is not recognized as a CLI command")
        elif self.running:
            out += ["Error: sensor is running; send sensorStop first", "Error -1"]
        else:
            error = self._check_line(line)
            if error:
                out += [f"Error: {error}", "Error -1"]
            else:
                self.lines.append(line)
                if name == "guiMonitor":
                    self._gui = _parse_gui_monitor(line) or self._gui
                out.append("Done")
        self._write_cli("\r\n".join(out) + "\r\n" + PROMPT)

    def _check_line(self, line: str):
        """Message of RadarConfig's complaint about ``line`` itself, or None (other errors: at sensorStart)."""
        text = "\n".join(self.lines + [line])
        number = len(self.lines) + 1
        try:
            RadarConfig.from_text(text, source="<cli>", device=self.device, warn=False)
        except ConfigError as exc:
            if exc.line == number:
                return exc.message if exc.field is None else f"{exc.command}.{exc.field}: {exc.message}"
        except FmcwError:
            return None
        return None

    def _sensor_start(self, line: str) -> list:
        args = line.split()[1:]
        if self.running:
            return ["Ignored: Sensor is already started", "Done"]
        if args and args[0] == "0" and self.cfg is not None:
            cfg = self.cfg
        else:
            try:
                cfg = RadarConfig.from_text("\n".join(self.lines), source="<cli>", device=self.device, warn=False)
            except FmcwError as exc:
                return [f"Error: {exc}", "Error -1"]
        self.cfg = cfg
        self._packet_radar = None
        self._start_stream()
        return ["Done"]

    # ------------------------------------------------------------ data port
    @property
    def frame_period_s(self) -> float | None:
        """Seconds between packets: the override, else the profile's (None before a profile is started)."""
        if self.frame_period_override is not None:
            return float(self.frame_period_override)
        return float(self.cfg.frame_period_s) if self.cfg is not None else None

    def _start_stream(self) -> None:
        self._stop_stream()
        n_frames = int(self.cfg.n_frames)  # 0: until sensorStop
        first = self._stream.next_frame if self._stream is not None else self.frame_number + 1
        st = _Stream(self.cfg, max(first, self.frame_number + 1), n_frames, self.ring_frames, self.prefill_frames)
        self._stream = st
        self.running = True
        self.error = None
        for target, name in ((self._produce_loop, "emulated-board-frames"), (self._data_loop, "emulated-board-data")):
            t = threading.Thread(target=target, args=(st,), name=name, daemon=True)
            st.threads.append(t)
            t.start()

    def _stop_stream(self) -> None:
        st = self._stream
        if st is None:
            self.running = False
            return
        st.stop.set()
        # the writer (the only user of the data port) checks the flag every 50 ms at most;
        # the producer may be inside a frame (or numba's first compilation): it ends on its own
        producer, writer = st.threads
        if writer is not threading.current_thread():
            writer.join(2.0)
        producer.join(0.05)
        self.running = False

    def _new_radar(self):
        return SimulatedRadar(self.cfg, self.scene, seed=self.seed, board=self.board, **self.chain_options)

    def packet(self, frame_number: int) -> bytes:
        """The data-port packet of ``frame_number`` for the current profile, computed now.

        In ``points="chain"`` mode a radar of its own processes the frame
        (separate from the streaming one; its chain sees only the frames
        asked for here).
        """
        radar = None
        if self.points == "chain":
            if self._packet_radar is None:
                self._packet_radar = self._new_radar()
            radar = self._packet_radar
        data, _, _ = self._build(frame_number, radar)
        return data

    def _build(self, k: int, radar):
        """(packet bytes, cloud, timings) of frame ``k``."""
        if radar is None:
            t0 = time.perf_counter()
            cloud = scene_points(self.scene, k, self.cfg, seed=self.seed)
            timings = {"simulate_s": 0.0, "chain_s": time.perf_counter() - t0}
        else:
            cloud = radar.frame(k)
            timings = dict(radar.timings)
        return self._assemble(k, cloud, radar, timings), cloud, timings

    def _assemble(self, frame_number: int, cloud: PointCloud, radar, timings: dict) -> bytes:
        gui = self._gui
        kwargs = {}
        # the demo's FFT sizes: a real ADC's range FFT keeps its positive half
        n_range = int(self.cfg.adc.range_fft_size) // (1 if self.cfg.complex_adc else 2)
        n_doppler = int(self.cfg.tdm.doppler_fft_size)
        want_det = gui.get("range_profile") or gui.get("noise_profile") or gui.get("range_doppler_heatmap")
        if radar is not None:
            if want_det:
                q9 = radar.detection_q9()  # (n_range, n_doppler), Doppler bin 0 = zero velocity
                if gui.get("range_profile"):
                    kwargs["range_profile"] = q9[:, 0]
                if gui.get("noise_profile"):  # the demo's noise profile: the maximum-speed Doppler bin
                    kwargs["noise_profile"] = q9[:, q9.shape[1] // 2]
                if gui.get("range_doppler_heatmap"):
                    kwargs["range_doppler_heatmap"] = q9
            if gui.get("azimuth_heatmap"):
                kwargs["azimuth_heatmap"] = radar.azimuth_heatmap()
        else:
            rng = np.random.default_rng([self.seed, frame_number, 1])
            if gui.get("range_profile") or gui.get("noise_profile"):
                floor = (rng.normal(0, 30, n_range) + 9000).clip(0, 65535)
                prof = floor.copy()
                for rb, snr in zip(cloud.range_bin, cloud.snr_db):
                    if 0 <= rb < n_range:
                        prof[rb] += snr / _DB_PER_Q9
                if gui.get("range_profile"):
                    kwargs["range_profile"] = prof.clip(0, 65535).astype(np.uint16)
                if gui.get("noise_profile"):
                    kwargs["noise_profile"] = floor.astype(np.uint16)
            if gui.get("range_doppler_heatmap"):
                kwargs["range_doppler_heatmap"] = (rng.normal(0, 30, (n_range, n_doppler)) + 9000).clip(
                    0, 65535).astype(np.uint16)
            if gui.get("azimuth_heatmap"):
                n_virt = int(self.cfg.n_virtual)
                kwargs["azimuth_heatmap"] = (rng.normal(0, 50, (n_range, n_virt))
                                             + 1j * rng.normal(0, 50, (n_range, n_virt)))
        if gui.get("stats"):
            kwargs["stats"] = processing_stats(self.cfg, timings, frame_period_s=self.frame_period_s,
                                               transmit_s=self._last_transmit_s)
            kwargs["temperature"] = TemperatureReport(True, int(frame_number * self.frame_period_s * 1000),
                                                           (41, 41, 42, 41), (44, 44, 43), 40, (39, 39))
        points = gui.get("points", 1)
        return build_packet(
            frame_number, cloud if points else None, sdk=self.sdk, side_info=points == 1,
            platform=self.platform, time_cpu_cycles=(frame_number * 12_345_678) & 0xFFFFFFFF, **kwargs)

    def _note_timings(self, timings: dict) -> None:
        self.timings = timings
        self.frames_computed += 1
        for key in ("simulate_s", "chain_s"):
            v = float(timings.get(key, 0.0))
            self._sums[key] += v
            self._maxes[key] = max(self._maxes[key], v)

    def _produce_loop(self, st: _Stream) -> None:
        """Compute packets in frame order into the ring, skipping frames already past their time."""
        try:
            radar = None
            if self.points == "chain":
                radar = self._new_radar()
                radar.warm_up()  # so that frame 1's timings are the chain's, not numba's
            k = st.first
            period = self.frame_period_s
            while not st.stop.is_set():
                if self.realtime and st.t0 is not None:
                    due_now = st.first + int((time.monotonic() - st.t0) / period)
                    if due_now > k:  # too late for these: like a DSP that missed its frames
                        if st.last is not None:
                            due_now = min(due_now, st.last + 1)
                        self.frames_skipped += due_now - k
                        k = due_now
                if st.last is not None and k > st.last:
                    break
                data, cloud, timings = self._build(k, radar)
                self._note_timings(timings)
                st.next_frame = k + 1
                while not st.stop.is_set():
                    try:
                        st.ring.put((k, data, cloud), timeout=0.05)
                        break
                    except queue.Full:
                        continue
                k += 1
        except Exception as exc:  # noqa: BLE001  (a worker thread must report, not die silently)
            self.error = f"{type(exc).__name__}: {exc}"
            print(f"emulated board: frames stopped: {self.error}", file=sys.stderr, flush=True)
        finally:
            st.produced.set()

    def _data_loop(self, st: _Stream) -> None:
        """Send the ring's packets, one per frame period from the first (or as fast as read)."""
        period = self.frame_period_s
        while not st.stop.is_set():
            if st.ring.qsize() >= st.prefill or st.produced.is_set():
                break
            st.stop.wait(0.005)
        st.t0 = time.monotonic()
        while not st.stop.is_set():
            try:
                k, data, cloud = st.ring.get(timeout=0.05)
            except queue.Empty:
                if st.produced.is_set() and st.ring.empty():
                    break
                continue
            if self.realtime:
                due = st.t0 + (k - st.first) * period
                wait = due - time.monotonic()
                if wait > 0 and st.stop.wait(wait):
                    break
                if -wait > period:
                    self.frames_late += 1
            t0 = time.perf_counter()
            ok = self._write_data(data, st.stop)
            self._last_transmit_s = time.perf_counter() - t0
            self.frame_number = k
            if ok:
                self.frames_sent += 1
                self.sent_clouds.append(cloud)
            else:
                self.frames_dropped += 1
        if self._stream is st:
            self.running = False

    def _write_data(self, data: bytes, stop: threading.Event) -> bool:
        """Write a packet within one frame period; False if nothing could be written."""
        deadline = time.monotonic() + max(self.frame_period_s, 0.02)
        view = memoryview(data)
        wrote = 0
        while wrote < len(data):
            if stop.is_set():
                return wrote > 0
            try:
                wrote += os.write(self._data_master, view[wrote:])
                continue
            except BlockingIOError:
                pass
            except OSError:
                return False
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return wrote > 0
            select.select([], [self._data_master], [], min(remaining, 0.05))
        return True


