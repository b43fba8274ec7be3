"""The DCA1000 recorder: board, card and receiver together for one capture with its sidecar (:func:`record`).

Part of :mod:`hw.dca1000` (which re-exports every public name); the protocol is described there.
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmcw.capture.packets import DATA_PORT
from fmcw.errors import FmcwError, HardwareError, ParameterError

from .protocol import DEFAULT_DCA_IP, DEFAULT_HOST_IP, SIDECAR_FORMAT, async_status_names
from .control import DCA1000
from .receive import DataReceiver, LossLimitError, ReceiveStats


@dataclass
class RecordResult:
    """Files and statistics of one :func:`record`."""

    path: Path
    sidecar: Path
    stats: ReceiveStats
    fpga_version: str | None
    n_frames_expected: int | None
    format: str


def _capture_name(fmt: str) -> str:
    return {"studio": "adc_data.bin", "cli": "adc_data_Raw_0.bin", "packets": "adc_data.dcapkt",
            "pcap": "adc_data.pcap", "compressed": "adc_data.fmcwz"}[fmt]


def record(out_dir, cfg=None, *, n_frames: int | None = None, duration_s: float | None = None,
           dca: DCA1000 | None = None, receiver: DataReceiver | None = None, board=None,
           format: str = "studio", dca_ip: str = DEFAULT_DCA_IP, host_ip: str = DEFAULT_HOST_IP,
           data_port: int = DATA_PORT, packet_delay_us: float = 25.0, lanes=None,
           first_packet_timeout_s: float = 5.0, idle_timeout_s: float = 1.0, setup: bool = True,
           progress=None, max_file_bytes: int | None = None) -> RecordResult:
    """Configure the card, record ADC data into ``out_dir``, stop, write the sidecar.

    Parameters
    ----------
    out_dir : path
        Created if needed. Holds the capture and ``record.json``, the
        sidecar: ``format`` (:data:`SIDECAR_FORMAT`), ``version``,
        ``created_utc``, ``start_utc``, ``capture`` (format, files),
        ``dca1000`` (address, FPGA version, packet delay, asynchronous status
        words seen), ``host``, ``n_frames_expected``, ``frame_bytes``,
        ``n_complete_frames``, ``stats`` (:class:`ReceiveStats`: lost, late,
        duplicate packets, rate), ``notes``, ``config`` (the profile text) and
        ``profile`` (the names of the profile copy and of its sidecar). With a
        ``cfg``, the capture's first file also gets ``<file>.cfg`` and the
        sidecar ``<file>.json`` of :func:`fmcw.capture.write_capture_profile`,
        which ``fmcw capture info``, ``process`` and ``plot`` read.
    cfg : fmcw.config.RadarConfig, optional
        Gives the bytes per frame (``frame_bytes``), lane count and ADC bits;
        needed for ``n_frames`` and for formats other than ``"studio"``.
    n_frames : int, optional
        Frames to record (default: the profile's frame count, if finite).
    duration_s : float, optional
        Record for this long instead.
    dca, receiver : optional
        Already open control and data objects (the defaults open both at
        ``dca_ip``/``host_ip``).
    board : hw.board.Board, optional
        If given, ``sensorStart`` is sent after record start and
        ``sensorStop`` at the end.
    format : {"studio", "cli", "packets", "pcap", "compressed"}
        Capture format of :mod:`fmcw.capture`: the raw stream
        (``adc_data.bin`` or ``adc_data_Raw_0.bin``, lost packets
        zero-filled) or the packet log (``adc_data.dcapkt``, every datagram
        as received) are written while receiving; pcap (``adc_data.pcap``)
        is converted from a packet log afterwards; ``"compressed"``
        (``adc_data.fmcwz``, needs ``cfg``) is the raw stream compressed while
        receiving (:class:`fmcw.capture.compressed.CompressingWriter`).
    max_file_bytes : int, optional
        ``"studio"`` and ``"cli"``: split the stream into files of this size,
        as both TI tools do (default
        :data:`fmcw.capture.files.DEFAULT_MAX_FILE_BYTES`, 1 GiB; the
        sidecar lists the parts, which :func:`fmcw.capture.open_capture`
        reads as one stream).

    Data is accepted only from the card (:attr:`DCA1000.data_source`, the
    address its replies come from).

    Raises
    ------
    LossLimitError
        More than ``max_loss_bytes`` of :func:`fmcw.limits.current_limits`
        (``--max-loss``) were lost: recording stopped there, and the capture
        (closed, cut at the end of the data received) and ``record.json``
        describe what was received.
    """
    from fmcw.capture.files import DEFAULT_MAX_FILE_BYTES

    if max_file_bytes is None:
        max_file_bytes = DEFAULT_MAX_FILE_BYTES
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n_frames, frame_bytes, max_bytes = _record_length(cfg, n_frames, duration_s, format)
    path, stream_path, log_path = _capture_paths(out_dir, format)
    notes = []
    loss = None
    with contextlib.ExitStack() as owned:
        if receiver is None:
            receiver = owned.enter_context(DataReceiver(host_ip, data_port))
        if dca is None:
            dca = owned.enter_context(DCA1000(dca_ip, host_ip))
        version = dca.setup(cfg, lanes=lanes, packet_delay_us=packet_delay_us) if setup else None
        receiver.source = dca.data_source  # data only from where the card answers
        options = {"max_bytes": max_bytes, "duration_s": duration_s, "first_packet_timeout_s": first_packet_timeout_s,
                   "idle_timeout_s": idle_timeout_s}
        writer = None
        if format == "compressed":
            writer = _compressing_writer(stream_path, cfg)
            options.update(writer=writer)
        elif stream_path is not None:
            options.update(format=format, max_file_bytes=max_file_bytes)
        join_s = duration_s + first_packet_timeout_s + 5.0 if duration_s is not None else None
        t_start_utc = time.time()
        try:
            stats = _receive_while_recording(dca, receiver, board, stream_path, log_path, options, join_s, notes)
        except LossLimitError as exc:  # the capture is closed and consistent: describe it, then refuse
            stats, loss = exc.stats, exc
            notes.append(str(exc))
    if progress is not None:
        progress(stats)
    if format == "pcap":
        _packets_to_pcap(log_path, path)
        log_path.unlink(missing_ok=True)
    sidecar = out_dir / "record.json"
    meta = {
        "format": SIDECAR_FORMAT,
        "version": 1,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "start_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t_start_utc)),
        "capture": {"format": format, "files": [Path(f).name for f in stats.files] or [path.name]},
        "dca1000": {
            "ip": dca.dca_address[0] if dca is not None else dca_ip,
            "fpga_version": str(version) if version is not None else None,
            "packet_delay_us": packet_delay_us,
            "async_status": [{"status": st, "names": async_status_names(st)} for st in dca.async_status],
        },
        "host": list(receiver.address),
        "n_frames_expected": n_frames,
        "frame_bytes": frame_bytes,
        "n_complete_frames": (min(stats.end_bytes, max_bytes or stats.end_bytes) // frame_bytes) if frame_bytes else None,
        "stats": stats.as_dict(),
        "notes": notes,
        "config": {"text": cfg.to_text(), "source": cfg.source} if cfg is not None else None,
    }
    if cfg is not None:
        # the profile travels with the capture: <first file>.cfg and <first file>.json (fmcw.capture.profile)
        from fmcw.capture import write_capture_profile

        names = meta["capture"]["files"]
        extra = {"record": sidecar.name}
        if writer is not None:  # what --decompress restores and checks: the stream as a Studio capture would hold it
            extra["compressed"] = writer.summary()
            if writer.dropped_bytes:
                meta["notes"].append(f"{writer.dropped_bytes} bytes of packets that came after their block was "
                                     "compressed were not written (they read as zeros)")
        side = write_capture_profile(out_dir / names[0], cfg, capture_format=format, files=[out_dir / n for n in names],
                                     n_frames=meta["n_complete_frames"], device=cfg.device,
                                     stream_bytes=writer.raw_bytes if writer is not None else None,
                                     written_by="fmcw capture record", extra=extra)
        meta["profile"] = {"file": f"{names[0]}.cfg", "sidecar": side.name}
    else:
        meta["profile"] = None
        meta["notes"].append("no chirp profile given: readers need --cfg")
    sidecar.write_text(json.dumps(meta, indent=2))
    if loss is not None:
        raise loss
    return RecordResult(path, sidecar, stats, meta["dca1000"]["fpga_version"], n_frames, format)


def _compressing_writer(path, cfg):
    """The writer of ``record(format="compressed")``: per-TX mean-chirp prediction, as ``capture compress``."""
    from fmcw.capture.compressed import CompressingWriter
    from fmcw.capture.compression import DEFAULT_PREDICTION, prediction_words
    from fmcw.capture.layout import FrameLayout

    lay = FrameLayout.from_config(cfg)
    period, lag = prediction_words(lay, lay.lane, DEFAULT_PREDICTION)
    return CompressingWriter(path, lay.frame_bytes, period_words=period, lag_words=lag)


def _record_length(cfg, n_frames, duration_s, format) -> tuple:
    """``(n_frames, frame_bytes, max_bytes)`` of a :func:`record`, its arguments checked."""
    if format not in ("studio", "cli", "packets", "pcap", "compressed"):
        raise ParameterError(f"format = {format!r} is not one of 'studio', 'cli', 'packets', 'pcap', 'compressed'")
    if format == "compressed" and cfg is None:
        raise ParameterError("format = 'compressed' needs cfg: blocks hold whole frames of the profile")
    frame_bytes = int(cfg.frame_bytes) if cfg is not None else None
    if n_frames is None and duration_s is None and cfg is not None and cfg.n_frames:
        n_frames = int(cfg.n_frames)
    if n_frames is None and duration_s is None:
        raise ParameterError("n_frames = None and duration_s = None: give one of them (or a cfg with a frame count)")
    if n_frames is not None and frame_bytes is None:
        raise ParameterError("n_frames needs cfg (its frame_bytes)")
    max_bytes = n_frames * frame_bytes if n_frames is not None else None
    return n_frames, frame_bytes, max_bytes


def _capture_paths(out_dir: Path, format: str) -> tuple:
    """``(capture path, raw stream path or None, packet log path or None)`` of a :func:`record`.

    The raw formats are written while receiving; ``"packets"`` is the packet
    log itself; ``"pcap"`` is converted from a temporary packet log afterwards.
    """
    path = out_dir / _capture_name(format)
    if format in ("studio", "cli", "compressed"):
        return path, path, None
    return path, None, (path if format == "packets" else out_dir / "adc_data.dcapkt.tmp")


def _receive_while_recording(dca, receiver, board, stream_path, log_path, options, join_s, notes) -> ReceiveStats:
    """Start the receiver, then the card's record (and the sensor); wait; stop both; the stats.

    Failures to stop are appended to ``notes``; any other error stops the
    receiver and is raised.
    """
    from fmcw.capture import PacketLogWriter

    log = PacketLogWriter(log_path, port=receiver.address[1]) if log_path is not None else None
    try:
        receiver.start(stream_path, packet_log=log, **options)
        started = False
        try:
            dca.start_record()
            started = True
            if board is not None:
                board.sensor_start()
            return receiver.join(join_s)
        except BaseException:
            _abandon(receiver)
            raise
        finally:
            _stop_sources(dca if started else None, board, notes)
    finally:
        if log is not None:
            log.close()


def _abandon(receiver) -> None:
    """Stop a background receive whose result is no longer wanted."""
    receiver.stop()
    try:
        receiver.join(5.0)
    except FmcwError:
        pass  # the error being raised says more


def _stop_sources(dca, board, notes) -> None:
    """``sensorStop`` on the board and *stop record* on the card (if given), failures noted."""
    if board is not None:
        try:
            board.sensor_stop()
        except HardwareError as exc:
            notes.append(f"sensorStop: {exc}")
    if dca is not None:
        try:
            dca.stop_record()
        except HardwareError as exc:
            notes.append(f"stop record: {exc}")


def _packets_to_pcap(log_path, pcap_path) -> None:
    """Re-write a packet log as pcap, datagrams in the same order."""
    import numpy as np

    from fmcw.capture import PcapWriter

    data = np.fromfile(log_path, dtype=np.uint8)
    with PcapWriter(pcap_path) as w:
        pos = 16
        end = data.size
        while pos + 4 <= end:
            n = int.from_bytes(data[pos:pos + 4].tobytes(), "little")
            pos += 4
            if pos + n > end:
                break
            w.write_packet(data[pos:pos + n].tobytes())
            pos += n
