"""Open, inspect, read and write DCA1000 captures.

A :class:`Capture` is a byte stream (memory-mapped files, or the packets of
a packet log or pcap put back in place by their byte counts) cut into frames
by a :class:`~fmcw.capture.layout.FrameLayout`. Frames are read one at a
time, so a capture of any size is processed in constant memory.

Frame numbering starts at the frame that holds stream byte 0 (for packet
captures that start late, more than ``max_gap_bytes`` into the stream: the
frame holding the first received byte, see :attr:`Capture.first_frame`).

Losses:

- bytes that no packet carried are zero in the returned frames; per frame,
  :attr:`Capture.frame_lost_bytes` and :attr:`Capture.frame_lost_packets`
  count them, and :meth:`Capture.frame` / :meth:`Capture.iter_frames` mark
  such frames ``complete=False``;
- a last frame that the stream does not fill is *truncated*: it is counted in
  :attr:`Capture.n_frames` but not in :attr:`Capture.n_complete_frames` nor in
  ``len(capture)``; ``capture[k]`` refuses it with a :class:`CaptureError`,
  and only ``capture.frame(k, allow_partial=True)`` (or
  ``iter_frames(allow_partial=True)``) returns it, zero-padded and marked.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import CaptureError, ParameterError
from ..limits import LimitError, check_limit, current_limits
from .compressed import CompressedStream, CompressedWriter, is_compressed
from .files import CLI_NAME, DEFAULT_MAX_FILE_BYTES, RawWriter, cli_paths, studio_paths
from .index import DEFAULT_MAX_GAP_BYTES, RunBuilder, resolve
from .layout import DEFAULT_DEVICE, FrameLayout, LaneLayout, device_lanes, normalize_iq_order
from .packets import (DATA_PORT, DEFAULT_PACKET_BYTES, PACKET_LOG_MAGIC, Packetizer, PacketLogWriter,
                      scan_packet_log)
from .pcap import PcapWriter, pcap_container, scan_pcap
from .streams import FileStream, PacketStream, file_size, open_raw, regular_capture_file

__all__ = [
    "FORMATS",
    "Capture",
    "CaptureFrame",
    "open_capture",
    "detect_format",
    "write_capture",
    "write_stream",
    "write_packets",
]

#: Capture formats.
FORMATS = ("studio", "cli", "packets", "pcap", "compressed")
_FORMAT_ALIASES = {"studio": "studio", "adc_data": "studio", "bin": "studio", "raw": "studio",
                   "cli": "cli", "dca1000": "cli", "packets": "packets", "packet-log": "packets",
                   "pcap": "pcap", "pcapng": "pcap", "compressed": "compressed", "fmcwz": "compressed"}
_LE_INT16 = np.dtype("<i2")
#: Frames larger than this are read and decoded in blocks of loops of about this size.
_READ_BLOCK_BYTES = 8 << 20


def normalize_format(fmt) -> str:
    key = str(fmt).strip().lower()
    if key not in _FORMAT_ALIASES:
        raise ParameterError(f"format = {fmt!r} is not one of {FORMATS}")
    return _FORMAT_ALIASES[key]


@dataclass(frozen=True)
class CaptureFrame:
    """One frame of a capture.

    Attributes
    ----------
    index : int
        Frame number in the capture (0-based).
    adc : numpy.ndarray
        int16 ``(n_loops, n_tx, n_rx, n_samples, 2)`` (I, Q), or
        ``(n_loops, n_tx, n_rx, n_samples)`` for real ADC data. Lost and
        missing bytes are 0.
    lost_bytes : int
        Bytes of this frame that no packet carried (zero-filled).
    lost_packets : int
        Missing packets whose data falls in this frame (estimated for packets
        whose size is unknown: a hole's missing packets are spread evenly).
    missing_bytes : int
        Bytes after the end of the stream (truncated last frame only).
    """

    index: int
    adc: np.ndarray
    lost_bytes: int = 0
    lost_packets: int = 0
    missing_bytes: int = 0

    @property
    def truncated(self) -> bool:
        return self.missing_bytes > 0

    @property
    def complete(self) -> bool:
        """True when every byte of the frame was received."""
        return self.lost_bytes == 0 and self.missing_bytes == 0


def detect_format(path) -> str:
    """Capture format of a file from its content and name.

    pcap/pcapng by magic number, packet logs and compressed captures
    (:mod:`fmcw.capture.compressed`) by their magic, CLI files by the
    ``_Raw_<n>.bin`` name, anything else is a Studio ``adc_data.bin``.

    Raises
    ------
    CaptureError
        Missing, empty or unreadable files, a ``.pcap`` name without a pcap
        header.
    """
    p = Path(path)
    if not os.path.lexists(p):
        if Path(f"{p}_Raw_0.bin").is_file():
            return "cli"
        raise CaptureError(f"{p}: no such file")
    try:
        with open_raw(p, buffering=-1) as f:  # a FIFO or device is refused, never opened blocking
            head = f.read(8)
    except OSError as exc:
        raise CaptureError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not head:
        raise CaptureError(f"{p}: empty file (0 bytes)")
    if pcap_container(head):
        return "pcap"
    if head == PACKET_LOG_MAGIC:
        return "packets"
    if is_compressed(head):
        return "compressed"
    if p.suffix.lower() in (".pcap", ".pcapng", ".cap"):
        raise CaptureError(f"{p}: named like a pcap file but has no pcap/pcapng header (first bytes {head.hex()})")
    if CLI_NAME.match(p.name):
        return "cli"
    return "studio"


def _make_layout(cfg, device, iq_order, lanes, lane_slots):
    if isinstance(cfg, FrameLayout):
        lay = cfg
        if iq_order is not None:
            lay = dataclasses.replace(lay, lane=dataclasses.replace(lay.lane, iq_order=normalize_iq_order(iq_order)))
        return lay, lay.lane
    if cfg is None:
        n_lanes = int(lanes) if lanes is not None else device_lanes(device or DEFAULT_DEVICE)
        lane = LaneLayout(n_lanes, normalize_iq_order(iq_order or "i-first"), True,
                          4 if lane_slots is None else lane_slots)
        return None, lane
    lay = FrameLayout.from_config(cfg, device=device, iq_order=iq_order, lanes=lanes, lane_slots=lane_slots)
    return lay, lay.lane


def open_capture(path, cfg=None, format=None, iq_order=None, *, device=None, lanes=None, lane_slots=None,
                 port=DATA_PORT, split=True, max_gap_bytes=DEFAULT_MAX_GAP_BYTES, limits=None):
    """Open a DCA1000 capture.

    Parameters
    ----------
    path : path-like or sequence of path-like
        The capture file (for split captures any part; the others are found
        by name), or an explicit list of raw parts in stream order.
    cfg : RadarConfig or FrameLayout, optional
        Frame geometry. Without it only the flat sample stream is available.
    format : {"studio", "cli", "packets", "pcap", "compressed"}, optional
        Default: :func:`detect_format`.
    iq_order : {"i-first", "q-first"}, optional
        Overrides the config's sample-swap field (default i-first without a config).
    device : str, optional
        Chip family for the lane layout (default ``"xwr16xx"``, 2 lanes;
        ``"xwr14xx"`` for the 4-lane layout).
    lanes, lane_slots : int, optional
        Explicit lane layout (see :class:`~fmcw.capture.layout.LaneLayout`).
    port : int
        UDP port of the data (pcap only).
    split : bool
        Read the other parts of a split capture (default True).
    max_gap_bytes : int
        Largest hole between two packets that is believed (see
        :mod:`fmcw.capture.index`); never more than ``limits.max_loss_bytes``.
    limits : fmcw.limits.Limits, optional
        Default :func:`fmcw.limits.current_limits`. Checked before anything of
        that size is allocated: the bytes of one frame (``max_frame_bytes``,
        ``--max-frame-mb``), the bytes zero-filled over the whole capture
        (``max_loss_bytes``, ``--max-loss``) and the frames
        (``max_frames``, ``--max-frames``).

    Returns
    -------
    Capture

    Raises
    ------
    CaptureError
        Missing, empty or unreadable files, a FIFO or device, a wrong container,
        a packet capture whose packets describe far more stream than they carry.
    fmcw.limits.LimitError
        A frame over ``max_frame_bytes``, or more frames than ``max_frames``.

    Examples
    --------
    >>> import os, tempfile, numpy as np
    >>> lay = FrameLayout(4, 2, 4, 16)
    >>> frames = np.ones((3,) + lay.shape, np.int16)
    >>> path = os.path.join(tempfile.mkdtemp(), "adc_data.bin")
    >>> _ = write_capture(path, frames, lay)
    >>> cap = open_capture(path, lay)
    >>> cap.format, len(cap), cap[0].shape
    ('studio', 3, (4, 2, 4, 16, 2))
    """
    limits = current_limits() if limits is None else limits
    layout, lane = _make_layout(cfg, device, iq_order, lanes, lane_slots)
    first_path = Path(path[0] if isinstance(path, (list, tuple)) and path else path)
    if layout is not None:
        check_frame_bytes(layout, first_path, limits)
    # a hole larger than all the loss a capture may have is not loss: the far side is corrupt
    max_gap_bytes = min(int(max_gap_bytes), limits.max_loss_bytes)
    if isinstance(path, (list, tuple)):
        paths = [Path(p) for p in path]
        if not paths:
            raise CaptureError("no capture files given")
        fmt = normalize_format(format) if format is not None else detect_format(paths[0])
        if fmt in ("packets", "pcap", "compressed") and len(paths) != 1:
            raise CaptureError(f"format {fmt!r} reads one file, got {len(paths)}")
        paths = [regular_capture_file(p) for p in paths]
    else:
        fmt = normalize_format(format) if format is not None else detect_format(path)
        if fmt == "studio":
            paths = studio_paths(path, split)
        elif fmt == "cli":
            paths = cli_paths(path, split)
        else:
            paths = [regular_capture_file(path)]
    if fmt == "compressed":
        stream = CompressedStream(paths[0], limits=limits)
        info = {"container": "fmcwz", "compressed": stream.summary(),
                "warnings": [f"compressed block {d['block']} (frames {d['frames'][0]}-"
                             f"{'end' if d['frames'][1] is None else d['frames'][1]}) is {d['why']}"
                             for d in stream.damaged]}
        try:
            return Capture(stream, layout, lane, fmt, paths, info, None, max_gap_bytes, limits=limits)
        except BaseException:
            stream.close()
            raise
    if fmt in ("studio", "cli"):
        stream = FileStream(paths)
        if stream.end == 0:
            stream.close()
            raise CaptureError(f"{paths[0]}: empty capture (0 bytes of ADC data)")
        info = {"container": "raw"}
        try:
            return Capture(stream, layout, lane, fmt, paths, info, None, max_gap_bytes, limits=limits)
        except BaseException:
            stream.close()
            raise
    size = file_size(paths[0])
    if size == 0:
        raise CaptureError(f"{paths[0]}: empty file (0 bytes)")
    builder = RunBuilder()
    if fmt == "packets":
        with open_raw(paths[0]) as f:
            info = scan_packet_log(f, size, paths[0], builder.add)
        info["container"] = "packets"
    else:
        info = scan_pcap(paths[0], builder.add, port=port)
    index = resolve(builder, max_gap_bytes=max_gap_bytes)
    return Capture(paths[0], layout, lane, fmt, paths, info, index, max_gap_bytes, port=port, limits=limits)


def check_frame_bytes(layout, source, limits=None) -> int:
    """Refuse a frame geometry over ``max_frame_bytes`` (``--max-frame-mb``) before a frame is allocated.

    Parameters
    ----------
    layout : FrameLayout or RadarConfig
    source : str or path-like
        What the frame is read from (named in the message).

    Returns
    -------
    int
        Bytes of one frame.
    """
    lay = layout if isinstance(layout, FrameLayout) else FrameLayout.from_config(layout)
    return check_limit(
        "max_frame_bytes", lay.frame_bytes, limits=limits,
        what=f"{source}: one frame of {lay.n_loops} loops x {lay.n_tx} TX x {lay.n_rx} RX x {lay.n_samples} "
             f"samples (the profile)",
    )


class Capture:
    """A DCA1000 capture opened by :func:`open_capture`.

    Sequence of complete frames: ``len(capture)`` is :attr:`n_complete_frames`,
    ``capture[k]`` is an int16 ADC frame (slices give a stacked array).

    Attributes
    ----------
    format : str
        ``"studio"``, ``"cli"``, ``"packets"``, ``"pcap"`` or ``"compressed"``.
    container : str
        ``"raw"``, ``"packets"``, ``"pcap"`` or ``"pcapng"``.
    paths : tuple of Path
        Files read, in stream order.
    layout : FrameLayout or None
    lane : LaneLayout
    stream_start : int
        Stream byte (DCA1000 byte count) where frame 0 / the flat stream starts.
    stream_bytes : int
        Bytes from :attr:`stream_start` to the end of the last received byte,
        holes included.
    data_bytes : int
        Bytes actually received.
    n_frames, n_complete_frames, trailing_bytes : int or None
        Frames begun, frames the stream fills, bytes after the last complete
        frame (None without a layout, except trailing_bytes: the bytes after
        the last whole lane group).
    lost_packets, lost_bytes : int
        Missing sequence numbers, and zero-filled bytes, within the stream.
    duplicate_packets, out_of_order_packets, corrupt_packets, n_packets : int
    warnings : list of str
    """

    def __init__(self, source, layout, lane, fmt, paths, info, index, max_gap_bytes, port=DATA_PORT, limits=None):
        limits = current_limits() if limits is None else limits
        self.format = fmt
        self.container = info.get("container", "raw")
        self.paths = tuple(paths)
        self.layout = layout
        self.lane = lane
        self.port = port
        self.info = info
        self.warnings = list(info.get("warnings", []))
        unit = layout.frame_bytes if layout is not None else lane.group_bytes
        if index is None:
            self._stream = source
            self.stream_start = 0
            self.stream_bytes = source.end
            self.data_bytes = source.end
            self.n_packets = self.lost_packets = self.duplicate_packets = 0
            self.out_of_order_packets = self.corrupt_packets = 0
            gap_lo = gap_hi = gap_missing = np.zeros(0, np.int64)
        else:
            self.warnings += index.warnings
            self.n_packets = index.n_packets
            self.duplicate_packets = index.duplicate_packets
            self.out_of_order_packets = index.out_of_order_packets
            self.corrupt_packets = index.corrupt_packets
            gap_lo, gap_hi, gap_missing = index.gap_lo, index.gap_hi, index.gap_missing
            if index.empty:
                start = 0
                what = f"UDP port {port}" if fmt == "pcap" else "valid records"
                self.warnings.append(f"no DCA1000 data packets found ({what})")
                other = info.get("other_ports") or {}
                if other:
                    self.warnings.append(
                        "datagrams to other ports: " + ", ".join(f"{p}: {c}" for p, c in sorted(other.items()))
                    )
            else:
                first = index.first_byte
                start = 0 if first <= max_gap_bytes else (first // unit) * unit
                s = index.first_seq
                lead = first - start
                if start == 0:
                    missing = s - 1  # sequence numbers count from 1 at byte 0
                    if not missing <= lead <= missing * index.max_plen:
                        self.warnings.append(
                            f"the first kept packet (seq {s}) starts at byte {first}: its sequence number "
                            "and byte count disagree"
                        )
                else:  # a capture that starts late: estimate the packets of the partial first frame
                    missing = min(s - 1, math.ceil(lead / max(index.max_plen, 1)))
                if lead > 0 or missing > 0:
                    gap_lo = np.concatenate([[start], gap_lo]).astype(np.int64)
                    gap_hi = np.concatenate([[first], gap_hi]).astype(np.int64)
                    gap_missing = np.concatenate([[missing], gap_missing]).astype(np.int64)
            _check_loss(paths[0], index.data_bytes, max(0, index.end_byte - start),
                        int((gap_hi - gap_lo).sum()), limits)
            self._stream = PacketStream(source, index, start)
            self.stream_start = start
            self.stream_bytes = max(0, self._stream.end - start)
            self.data_bytes = index.data_bytes
            self.lost_packets = int(gap_missing.sum())
        self._gap_lo = gap_lo - self.stream_start
        self._gap_hi = gap_hi - self.stream_start
        self._gap_missing = gap_missing
        self.lost_bytes = int((gap_hi - gap_lo).sum())
        self.first_frame = self.stream_start // layout.frame_bytes if layout is not None else 0
        if layout is not None:
            fb = layout.frame_bytes
            self.frame_bytes = fb
            self.n_complete_frames = self.stream_bytes // fb
            self.trailing_bytes = self.stream_bytes - self.n_complete_frames * fb
            self.n_frames = self.n_complete_frames + (1 if self.trailing_bytes else 0)
            try:
                check_limit("max_frames", self.n_frames, limits=limits,
                            what=f"{self.paths[0]}: {self.stream_bytes} bytes of stream in frames of {fb} bytes")
            except LimitError:
                self._stream.close()
                raise
            if 0 < self.stream_bytes < fb:
                self.warnings.append(
                    f"the stream holds {self.stream_bytes} bytes, less than one frame ({fb} bytes for "
                    f"{layout.n_loops} loops x {layout.n_tx} TX x {layout.n_rx} RX x {layout.n_samples} samples): "
                    "check that the config matches the capture"
                )
            elif self.trailing_bytes:
                self.warnings.append(
                    f"the last frame is truncated: {self.trailing_bytes} of {fb} bytes"
                )
            self.frame_lost_bytes, self.frame_lost_packets = self._per_frame_losses(fb)
        else:
            self.frame_bytes = None
            self.n_frames = self.n_complete_frames = None
            self.trailing_bytes = self.stream_bytes % lane.group_bytes
            self.frame_lost_bytes = self.frame_lost_packets = None
        if self.stream_bytes % 2:
            self.warnings.append(f"the stream holds an odd number of bytes ({self.stream_bytes}): cut mid-sample")

    # ----------------------------------------------------------------- losses
    def _per_frame_losses(self, fb):
        """(lost bytes, lost packets) per frame, int64 ``(n_frames,)``.

        Only the frames a hole touches are computed; without holes both are a
        read-only zero view that takes no memory, whatever the frame count.
        """
        n = self.n_frames
        if self._gap_lo.size == 0 or n == 0:
            zero = np.broadcast_to(np.zeros(1, np.int64), (n,))
            return zero, zero
        k0 = np.clip(self._gap_lo // fb, 0, n - 1)
        k1 = np.clip(np.maximum(self._gap_lo, self._gap_hi - 1) // fb, 0, n - 1)
        span = k1 - k0 + 1
        rep = np.repeat(np.arange(span.size), span)
        k = np.unique(k0[rep] + (np.arange(rep.size) - (np.cumsum(span) - span)[rep]))
        lost_bytes = np.zeros(n, np.int64)
        lost_packets = np.zeros(n, np.int64)
        lost_bytes[k] = self._lost_bytes_below((k + 1) * fb) - self._lost_bytes_below(k * fb)
        lost_packets[k] = self._lost_packets_below((k + 1) * fb) - self._lost_packets_below(k * fb)
        return lost_bytes, lost_packets

    def _lost_bytes_below(self, x):
        """Zero-filled bytes before each stream position in ``x`` (relative to stream_start)."""
        x = np.asarray(x, dtype=np.int64)
        if self._gap_lo.size == 0:
            return np.zeros(x.shape, np.int64)
        length = self._gap_hi - self._gap_lo
        cum = np.concatenate([[0], np.cumsum(length)])
        i = np.searchsorted(self._gap_lo, x, side="left") - 1
        ic = np.clip(i, 0, None)
        part = np.clip(x - self._gap_lo[ic], 0, length[ic])
        return np.where(i >= 0, cum[ic] + part, 0)

    def _lost_packets_below(self, x):
        """Missing packets whose (estimated) start lies before each position in ``x``."""
        x = np.asarray(x, dtype=np.int64)
        if self._gap_lo.size == 0:
            return np.zeros(x.shape, np.int64)
        m = self._gap_missing
        cum = np.concatenate([[0], np.cumsum(m)])
        i = np.searchsorted(self._gap_lo, x, side="left") - 1
        ic = np.clip(i, 0, None)
        width = (self._gap_hi - self._gap_lo)[ic].astype(np.float64)
        mi = m[ic]
        rel = (x - self._gap_lo[ic]).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(mi > 0, width / np.maximum(mi, 1), 1.0)
            started = np.where(step > 0, np.ceil(rel / np.where(step > 0, step, 1.0)), mi)
        part = np.clip(started, 0, mi).astype(np.int64)
        return np.where(i >= 0, cum[ic] + part, 0)

    @property
    def damaged_frames(self) -> np.ndarray:
        """Indices of frames with lost bytes (int64)."""
        if self.frame_lost_bytes is None:
            return np.zeros(0, np.int64)
        return np.flatnonzero(self.frame_lost_bytes)

    # --------------------------------------------------------------- frames
    def _need_layout(self):
        if self.layout is None:
            raise CaptureError("this capture was opened without a config: frames are unknown "
                               "(pass cfg= to open_capture, or use read_flat)")

    def __len__(self) -> int:
        self._need_layout()
        return self.n_complete_frames

    def _index(self, k) -> int:
        k = int(k)
        if k < 0:
            k += self.n_complete_frames
        if not 0 <= k < self.n_frames:
            raise IndexError(f"frame {k} is outside the allowed range [0, {self.n_frames - 1}]"
                             if self.n_frames else "the capture holds no frames")
        return k

    def frame(self, k, allow_partial=False) -> CaptureFrame:
        """Frame ``k`` with its loss counts.

        Parameters
        ----------
        k : int
            Frame index (negative: from the last complete frame).
        allow_partial : bool
            Return the truncated last frame (zero-padded, ``missing_bytes > 0``)
            instead of raising :class:`CaptureError`.
        """
        self._need_layout()
        k = self._index(k)
        fb = self.layout.frame_bytes
        if k >= self.n_complete_frames and not allow_partial:
            raise CaptureError(
                f"frame {k} is truncated: the stream holds {self.trailing_bytes} of its {fb} bytes "
                "(use capture.frame(k, allow_partial=True) to get it zero-padded)"
            )
        lo = k * fb
        adc = self._read_frame(self.stream_start + lo)
        missing = max(0, lo + fb - self.stream_bytes)
        return CaptureFrame(k, adc, int(self.frame_lost_bytes[k]), int(self.frame_lost_packets[k]), int(missing))

    def _read_frame(self, pos) -> np.ndarray:
        """Decode the frame at stream byte ``pos`` a block of loops at a time.

        The frame itself is the only frame-sized allocation: raw bytes are read
        and rearranged in blocks of about :data:`_READ_BLOCK_BYTES`.
        """
        lay = self.layout
        loop_bytes = lay.frame_bytes // lay.n_loops
        if lay.frame_bytes <= _READ_BLOCK_BYTES:
            return lay.decode(self._stream.read(pos, pos + lay.frame_bytes).view(_LE_INT16))
        adc = np.empty(lay.shape, np.int16)
        step = max(1, _READ_BLOCK_BYTES // loop_bytes)
        for l0 in range(0, lay.n_loops, step):
            l1 = min(lay.n_loops, l0 + step)
            raw = self._stream.read(pos + l0 * loop_bytes, pos + l1 * loop_bytes)
            lay.decode(raw.view(_LE_INT16), out=adc[l0:l1])
        return adc

    def __getitem__(self, k):
        if isinstance(k, slice):
            self._need_layout()
            idx = range(*k.indices(self.n_complete_frames))
            out = np.empty((len(idx),) + self.layout.shape, np.int16)
            for j, i in enumerate(idx):
                out[j] = self.frame(i).adc
            return out
        if isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer)):
            raise TypeError(f"capture indices must be integers or slices, not {type(k).__name__}")
        self._need_layout()
        return self.frame(k).adc

    def __iter__(self):
        for f in self.iter_frames():
            yield f.adc

    def iter_frames(self, start=0, stop=None, allow_partial=False):
        """Yield :class:`CaptureFrame` objects for frames ``start`` to ``stop`` (exclusive).

        The truncated last frame is included only with ``allow_partial=True``.
        """
        self._need_layout()
        end = self.n_frames if allow_partial else self.n_complete_frames
        stop = end if stop is None else min(int(stop), end)
        for k in range(int(start), stop):
            yield self.frame(k, allow_partial=allow_partial)

    # ---------------------------------------------------------- flat stream
    @property
    def n_flat_samples(self) -> int:
        """Samples in the flat stream (whole lane groups only)."""
        return (self.stream_bytes // self.lane.group_bytes) * self.lane.group_samples

    def read_bytes(self, lo, hi) -> np.ndarray:
        """Stream bytes ``[lo, hi)`` relative to :attr:`stream_start` (uint8, holes zero)."""
        lo = max(0, int(lo))
        hi = min(int(hi), self.stream_bytes)
        return self._stream.read(self.stream_start + lo, self.stream_start + max(lo, hi))

    def read_flat(self, start=0, count=None) -> np.ndarray:
        """Samples of the flat stream in recorded order, after the lane layout's I/Q pairing.

        Parameters
        ----------
        start : int
            First sample; rounded down to a lane group.
        count : int, optional
            Number of samples (default: to the end); rounded up to whole groups.

        Returns
        -------
        numpy.ndarray
            int16 ``(n, 2)`` (I, Q) for complex data, ``(n,)`` for real data.
        """
        g = self.lane.group_samples
        gb = self.lane.group_bytes
        total = self.n_flat_samples
        start = max(0, min(int(start), total)) // g * g
        stop = total if count is None else min(total, start + int(count))
        n_groups = -(-(stop - start) // g)
        raw = self.read_bytes(start // g * gb, start // g * gb + n_groups * gb)
        return self.lane.decode_flat(raw.view(_LE_INT16))

    def iter_flat(self, chunk_samples=1 << 20):
        """Yield the flat stream in chunks of about ``chunk_samples`` samples."""
        g = self.lane.group_samples
        chunk = max(g, int(chunk_samples) // g * g)
        for s in range(0, self.n_flat_samples, chunk):
            yield self.read_flat(s, chunk)

    # -------------------------------------------------------------- export
    def check_export(self, n_frames=None, *, itemsize=8, output=None, allow_partial=False) -> int:
        """Bytes that exporting ``n_frames`` frames (``None``: the flat stream) would write; refused if absurd.

        Checked before anything is written: the stream bytes the export covers
        (``n_frames x frame_bytes``) must be bytes the capture holds (received
        or counted as lost, plus one zero-padded frame with ``allow_partial``),
        and the output (``itemsize`` bytes per complex sample, 8 for complex64)
        must fit the free space of ``output``'s folder when one is given.

        Raises
        ------
        CaptureError
            Naming both numbers.
        """
        if n_frames is None:
            covered, have = self.n_flat_samples * self.lane.group_bytes // self.lane.group_samples, self.stream_bytes
            samples = self.n_flat_samples
        else:
            self._need_layout()
            fb = self.layout.frame_bytes
            covered = int(n_frames) * fb
            have = self.stream_bytes + (fb - self.trailing_bytes if allow_partial and self.trailing_bytes else 0)
            lay = self.layout
            samples = int(n_frames) * lay.n_loops * lay.n_tx * lay.n_rx * lay.n_samples
        if covered > have:
            raise CaptureError(
                f"{self.paths[0]}: the export covers {covered} bytes of stream but the capture holds {have} "
                f"({self.data_bytes} received, {self.lost_bytes} zero-filled)"
            )
        out_bytes = samples * int(itemsize) + 128  # + the .npy header
        if output is not None:
            folder = Path(output).resolve().parent
            try:
                free = shutil.disk_usage(folder).free
            except OSError:
                free = None  # a missing folder is the writer's error to report
            if free is not None and out_bytes > free:
                raise CaptureError(
                    f"{output}: the export needs {out_bytes} bytes but {folder} has {free} bytes free"
                )
        return out_bytes

    # ---------------------------------------------------------------- info
    def summary(self) -> dict:
        """Everything ``fmcw capture info`` prints (JSON-serialisable)."""
        out = {
            "format": self.format,
            "container": self.container,
            "paths": [str(p) for p in self.paths],
            "n_frames": self.n_frames,
            "n_complete_frames": self.n_complete_frames,
            "trailing_bytes": self.trailing_bytes,
            "lost_packets": self.lost_packets,
            "lost_bytes": self.lost_bytes,
            "damaged_frames": [int(k) for k in self.damaged_frames[:1000]],
            "duplicate_packets": self.duplicate_packets,
            "out_of_order_packets": self.out_of_order_packets,
            "corrupt_packets": self.corrupt_packets,
            "n_packets": self.n_packets,
            "frame_bytes": self.frame_bytes,
            "stream_start": self.stream_start,
            "first_frame": self.first_frame,
            "stream_bytes": self.stream_bytes,
            "data_bytes": self.data_bytes,
            "n_flat_samples": self.n_flat_samples,
            "lanes": self.lane.lanes,
            "iq_order": self.lane.iq_order,
            "complex_adc": self.lane.complex_adc,
            "warnings": list(self.warnings),
        }
        if self.layout is not None:
            out["frame_shape"] = list(self.layout.shape)
        if self.format == "pcap":
            for key in ("linktype", "records", "udp_packets", "fragments", "truncated_records", "unparsed_bytes"):
                out[key] = self.info.get(key)
            out["other_ports"] = {str(k): v for k, v in (self.info.get("other_ports") or {}).items()}
        elif self.format == "packets":
            for key in ("records", "short_records", "truncated_records", "unparsed_bytes"):
                out[key] = self.info.get(key)
        elif self.format == "compressed":
            out["compressed"] = self.info["compressed"]
        return out

    def verify(self) -> list:
        """A compressed capture: check every block's CRC-32 (no decoding) and list the damaged blocks
        (``{"block", "frames", "why"}``), which :meth:`summary` then reports. Other formats: ``[]``."""
        if self.format != "compressed":
            return []
        damaged = self._stream.verify()
        self.info["compressed"] = self._stream.summary()
        return damaged

    def close(self) -> None:
        """Close the capture's files; reading it afterwards raises :class:`~fmcw.errors.CaptureError`
        (:func:`~fmcw.capture.streams.closed_error`)."""
        self._stream.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self) -> str:
        frames = (f"{self.n_complete_frames} complete of {self.n_frames} frames"
                  if self.layout is not None else f"{self.n_flat_samples} samples")
        return (f"<Capture {self.format} {self.paths[0].name if self.paths else ''}: {frames}, "
                f"{self.lost_packets} lost packets>")


def _check_loss(path, data_bytes, stream_bytes, lost_bytes, limits):
    """Refuse a packet capture whose holes would be zero-filled beyond ``max_loss_bytes`` (``--max-loss``).

    The per-gap rule of :mod:`fmcw.capture.index` bounds each hole; this bounds their sum, so a few
    consistent-looking packets cannot describe a stream vastly longer than what they carry.
    """
    bound = limits.max_loss_bytes
    if lost_bytes > bound:
        raise CaptureError(
            f"{path}: the packets carry {data_bytes} bytes but describe a stream of {stream_bytes} bytes: "
            f"{lost_bytes} bytes would be zero-filled, over the limit of {bound} bytes (max_loss_bytes); "
            f"the packet headers are corrupt or the capture lost too much (raise the limit with "
            f"{type(limits).OPTIONS['max_loss_bytes']} MiB)"
        )


# -------------------------------------------------------------------- writers
def _frames_iter(frames, layout):
    if isinstance(frames, np.ndarray) and frames.shape == layout.shape:
        frames = frames[None]
    for f in frames:
        yield layout.to_bytes(f)


def _packet_sink(path, fmt, container, linktype, port):
    if fmt == "packets":
        return PacketLogWriter(path, port=port)
    return PcapWriter(path, container=container, linktype=linktype, port=port)


def write_capture(path, frames, cfg, format="studio", iq_order=None, *, device=None, lanes=None,
                  lane_slots=None, packet_bytes=DEFAULT_PACKET_BYTES, max_file_bytes=DEFAULT_MAX_FILE_BYTES,
                  container="pcap", linktype="ethernet", port=DATA_PORT) -> list:
    """Write int16 ADC frames as a capture.

    Parameters
    ----------
    path : path-like
        Output file (Studio: ``adc_data.bin``; CLI: a prefix or
        ``<prefix>_Raw_0.bin``; packet log; pcap).
    frames : iterable of numpy.ndarray
        int16 ADC frames of the config's shape (or one array with a leading
        frame axis).
    cfg : RadarConfig or FrameLayout
    format : {"studio", "cli", "packets", "pcap", "compressed"}
    iq_order : {"i-first", "q-first"}, optional
        Recorded I/Q order (default: the config's sample-swap field).
    device, lanes, lane_slots
        Lane layout, as for :func:`open_capture`.
    packet_bytes : int
        ADC bytes per packet (packets, pcap).
    max_file_bytes : int or None
        Split size of raw files (studio, cli).
    container, linktype : str
        pcap only: ``"pcap"``/``"pcapng"``, ``"ethernet"``/``"sll"``.

    Returns
    -------
    list of Path
        Files written.
    """
    fmt = normalize_format(format)
    layout, _ = _make_layout(cfg, device, iq_order, lanes, lane_slots)
    if layout is None:
        raise ParameterError("cfg is required to write frames (a RadarConfig or a FrameLayout)")
    if fmt in ("studio", "cli"):
        with RawWriter(path, fmt, max_file_bytes) as w:
            for chunk in _frames_iter(frames, layout):
                w.write(chunk)
        return list(w.paths)
    if fmt == "compressed":
        with CompressedWriter(path, layout.frame_bytes) as w:
            for chunk in _frames_iter(frames, layout):
                w.write(chunk)
        return [Path(path)]
    pk = Packetizer(packet_bytes)
    with _packet_sink(path, fmt, container, linktype, port) as w:
        for chunk in _frames_iter(frames, layout):
            for p in pk.feed(chunk):
                w.write(p.seq, p.byte_count, p.data)
        for p in pk.flush():
            w.write(p.seq, p.byte_count, p.data)
    return [Path(path)]


def write_stream(path, data, format="studio", *, packet_bytes=DEFAULT_PACKET_BYTES,
                 max_file_bytes=DEFAULT_MAX_FILE_BYTES, container="pcap", linktype="ethernet",
                 port=DATA_PORT) -> list:
    """Write a raw ADC byte stream (any bytes-like, e.g. int16 words) in any format.

    Unlike :func:`write_capture` the data need not be whole frames.
    """
    fmt = normalize_format(format)
    if fmt == "compressed":
        raise ParameterError("format = 'compressed' needs whole frames: use write_capture (blocks hold frames)")
    buf = memoryview(np.ascontiguousarray(data) if isinstance(data, np.ndarray) else data).cast("B")
    if fmt in ("studio", "cli"):
        with RawWriter(path, fmt, max_file_bytes) as w:
            w.write(buf)
        return list(w.paths)
    pk = Packetizer(packet_bytes)
    write_packets(path, pk.feed(buf) + pk.flush(), fmt, container=container, linktype=linktype, port=port)
    return [Path(path)]


def write_packets(path, packets, format="packets", *, container="pcap", linktype="ethernet", port=DATA_PORT,
                  timestamps_s=None) -> Path:
    """Write packets exactly as given (any order, losses, duplicates, corrupt headers).

    Parameters
    ----------
    packets : iterable of Packet or bytes
        :class:`~fmcw.capture.packets.Packet` ``(seq, byte_count, data)``, or
        raw UDP payloads (header included) written verbatim.
    format : {"packets", "pcap"}
    timestamps_s : sequence of float, optional
        pcap only: one time stamp per packet.
    """
    fmt = normalize_format(format)
    if fmt not in ("packets", "pcap"):
        raise ParameterError(f"format = {format!r} is not one of ('packets', 'pcap')")
    ts = list(timestamps_s) if timestamps_s is not None else None
    with _packet_sink(path, fmt, container, linktype, port) as w:
        for i, p in enumerate(packets):
            if isinstance(p, (bytes, bytearray, memoryview)):
                if fmt == "packets":
                    w.write_packet(bytes(p))
                else:
                    w.write_packet(bytes(p), None if ts is None else ts[i])
            elif fmt == "packets":
                w.write(p.seq, p.byte_count, p.data)
            else:
                w.write(p.seq, p.byte_count, p.data, None if ts is None else ts[i])
    return Path(path)

