"""The DCA1000 receive engine: ADC data packets from UDP 4098 into a capture file, with loss accounting
(:class:`DataReceiver`, :class:`ReceiveStats`).

Part of :mod:`hw.dca1000` (which re-exports every public name); the protocol is described there.
"""

from __future__ import annotations

import bisect
import contextvars
import errno
import os
import select
import socket
import struct
import sys
import threading
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fmcw.capture.files import RawWriter
from fmcw.capture.packets import DATA_PORT, HEADER_BYTES
from fmcw.capture.packets import DATA_HEADER as _DATA_HEAD  # the one definition of the 10-byte data header
from fmcw.errors import HardwareError, ParameterError
from fmcw.limits import DEFAULT_LIMITS, LimitError, check_limit, current_limits

from .protocol import (
    DCA_REPLY_PORT,
    DEFAULT_DCA_IP,
    DEFAULT_HOST_IP,
    LINK_RATE_BPS,
    MAX_DATAGRAM_BYTES,
    PACKET_PAYLOAD_BYTES,
    _LINK_MARGIN,
    _MAX_PACKET_PAYLOAD,
    _MAX_REJECTED_SOURCES,
    _SLACK_PACKETS,
    _WIRE_OVERHEAD_BYTES,
    _WRITE_CHUNK_BYTES,
)


@dataclass
class ReceiveStats:
    """What a :class:`DataReceiver` got.

    ``lost_packets`` are sequence numbers never received (from the first to
    the highest seen); ``late_packets`` arrived after a higher sequence
    number (out of order, still used); ``duplicate_packets`` were dropped;
    ``lost_bytes`` are zero-filled bytes below ``end_bytes``;
    ``rate_mbps`` is ADC payload bits per second between the first and last
    packet. Datagrams that were not used at all: ``rejected_packets`` came
    from another address than the card's (``rejected_sources``: the first
    few, ``"ip:port"``); ``malformed_packets`` are no data packet (no byte
    of data after the 10-byte header, longer than any data packet, sequence
    number 0); ``corrupt_packets`` have a header that cannot be true (a jump
    in sequence number or byte count beyond what the link could have carried
    since the packet before, more bytes before them than their predecessors
    could hold, or a late packet reaching past the stream).
    """

    packets: int = 0
    bytes_received: int = 0
    end_bytes: int = 0
    lost_packets: int = 0
    lost_bytes: int = 0
    late_packets: int = 0
    duplicate_packets: int = 0
    malformed_packets: int = 0
    corrupt_packets: int = 0
    rejected_packets: int = 0
    offset_mismatches: int = 0
    beyond_end_packets: int = 0
    first_seq: int = 0
    last_seq: int = 0
    duration_s: float = 0.0
    rate_mbps: float = 0.0
    rcvbuf_bytes: int = 0
    stopped_by: str = ""
    source: str = ""
    rejected_sources: list = field(default_factory=list)
    lost_seq_sample: list = field(default_factory=list)
    files: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return asdict(self)

    def summary(self) -> str:
        return (f"{self.packets} packets, {self.bytes_received} bytes at {self.rate_mbps:.1f} Mbit/s; "
                f"lost {self.lost_packets} packets ({self.lost_bytes} bytes zero-filled), "
                f"{self.late_packets} out of order, {self.duplicate_packets} duplicates, "
                f"{self.malformed_packets} malformed, {self.corrupt_packets} corrupt, "
                f"{self.rejected_packets} from other senders"
                + (f" ({', '.join(self.rejected_sources)})" if self.rejected_sources else ""))


class LossLimitError(LimitError):
    """More bytes of a capture were lost than ``max_loss_bytes`` allows.

    Raised by :meth:`DataReceiver.receive` after it stopped and closed the
    capture; :attr:`stats` is what it received until then.
    """

    def __init__(self, message: str, stats: ReceiveStats):
        super().__init__(message)
        self.stats = stats


class _Gaps:
    """Missing sequence numbers as sorted, disjoint half-open ranges ``[lo, hi)``.

    Memory grows with the number of holes (at most one per datagram
    received), never with the numbers a header claims.

    Examples
    --------
    >>> g = _Gaps(); g.add(3, 7); g.discard(5), g.discard(5), len(g), g.sample(10)
    (True, False, 3, [3, 4, 6])
    """

    __slots__ = ("lo", "hi", "count")

    def __init__(self):
        self.lo = []
        self.hi = []
        self.count = 0

    def __len__(self) -> int:
        return self.count

    def add(self, lo: int, hi: int) -> None:
        """Mark ``[lo, hi)`` missing; ``lo`` lies at or past every range already held."""
        if self.hi and self.hi[-1] == lo:
            self.hi[-1] = hi
        else:
            self.lo.append(lo)
            self.hi.append(hi)
        self.count += hi - lo

    def discard(self, seq: int) -> bool:
        """Remove ``seq``; False if it was not missing."""
        i = bisect.bisect_right(self.lo, seq) - 1
        if i < 0 or seq >= self.hi[i]:
            return False
        lo, hi = self.lo[i], self.hi[i]
        if lo == seq and hi == seq + 1:
            del self.lo[i], self.hi[i]
        elif lo == seq:
            self.lo[i] = seq + 1
        elif hi == seq + 1:
            self.hi[i] = seq
        else:
            self.lo.insert(i + 1, seq + 1)
            self.hi.insert(i + 1, hi)
            self.hi[i] = seq
        self.count -= 1
        return True

    def sample(self, n: int) -> list:
        """The first ``n`` missing sequence numbers."""
        out = []
        for lo, hi in zip(self.lo, self.hi):
            out.extend(range(lo, min(hi, lo + n - len(out))))
            if len(out) >= n:
                break
        return out


# What a well-formed data packet from the card is to the stream (see _RxState.classify).
_FRONT, _LATE, _DUPLICATE, _CORRUPT = "front", "late", "duplicate", "corrupt"


class _RxState:
    """Bookkeeping of one receive: sequence numbers, offsets, counters, the link budget.

    A packet that moves the front of the stream (a sequence number at or
    past the next expected one) may skip packets and bytes only as far as
    Gigabit Ethernet could have carried since the front packet before it
    arrived: that one arrived after ``t_front``, the last time the socket
    was seen empty before it was read. ``link_bytes_per_s`` holds the link
    rate with :data:`_LINK_MARGIN`, ``slack_bytes`` covers timer and batch
    granularity. Beyond it the header is corrupt, and nothing is zero-filled.
    """

    def __init__(self, writer, max_bytes, max_seq_gap, log, *, link_rate_bps, max_loss_bytes):
        self.writer = writer
        self.max_bytes = max_bytes
        self.max_seq_gap = int(max_seq_gap)
        self.log = log.write_packet if log is not None else None
        self.stats = ReceiveStats()
        self.gaps = _Gaps()
        self.expected = 1
        self.next_offset = 0
        self.end = 0
        self.received = 0
        self.packets = 0
        self.late = self.dup = self.malformed = self.corrupt = self.rejected = self.mismatch = self.beyond = 0
        self.rejected_sources = []
        self.link_bytes_per_s = float(link_rate_bps) / 8 * _LINK_MARGIN
        self.slack_bytes = _SLACK_PACKETS * (PACKET_PAYLOAD_BYTES + HEADER_BYTES + _WIRE_OVERHEAD_BYTES)
        # stop at once when the zero-filled bytes pass the limit by more than a reordering window
        self.loss_stop = int(max_loss_bytes) + _SLACK_PACKETS * PACKET_PAYLOAD_BYTES
        self.over_loss = False
        self.t_start = time.monotonic()
        self.t_empty = self.t_start
        self.t_front = self.t_start
        self.t_first = None
        self.t_last = None
        self.done_at = None

    @property
    def missing(self) -> _Gaps:
        return self.gaps

    # ------------------------------------------------------------ per datagram
    def reject(self, source: str) -> None:
        """Count a datagram from another sender than the card."""
        self.rejected += 1
        if len(self.rejected_sources) < _MAX_REJECTED_SOURCES and source not in self.rejected_sources:
            self.rejected_sources.append(source)

    def one(self, mv, n, now) -> bool:
        """Handle one datagram ``mv[:n]`` from the card, read at ``now``; True to check for the end."""
        if not HEADER_BYTES < n <= MAX_DATAGRAM_BYTES:
            self.malformed += 1  # no data after the header, or longer than any data packet
            return False
        seq, lo, hi = _DATA_HEAD.unpack_from(mv)
        if seq == 0:
            self.malformed += 1  # the card counts from 1
            return False
        offset = lo | (hi << 32)
        size = n - HEADER_BYTES
        kind = self.classify(seq, offset, size, now)
        if kind is _CORRUPT:
            self.corrupt += 1
            return False
        if self.log is not None:
            self.log(mv[:n])
        if kind is _DUPLICATE:
            self.dup += 1
            return False
        if kind is _FRONT:
            self._advance_front(seq, offset, size)
        else:
            self.late += 1
        return self._place(mv, seq, offset, size, now)

    def classify(self, seq, offset, size, now) -> str:
        """:data:`_FRONT`, :data:`_LATE` (taken out of the gaps), :data:`_DUPLICATE` or :data:`_CORRUPT`."""
        if offset > (seq - 1) * _MAX_PACKET_PAYLOAD:
            return _CORRUPT  # more bytes before it than its predecessors could carry
        if seq >= self.expected:
            skipped = seq - self.expected
            ahead = offset - self.next_offset
            if skipped or ahead > 0:
                wire = max(ahead, skipped) + skipped * (HEADER_BYTES + _WIRE_OVERHEAD_BYTES)
                if skipped > self.max_seq_gap or wire > (now - self.t_front) * self.link_bytes_per_s + self.slack_bytes:
                    return _CORRUPT  # more than the link could have carried since the front packet
            return _FRONT
        if offset + size > self.next_offset:
            return _CORRUPT  # behind the front in sequence but past it in bytes
        return _LATE if self.gaps.discard(seq) else _DUPLICATE

    def _advance_front(self, seq, offset, size) -> None:
        if seq == self.expected:
            if offset != self.next_offset:
                self.mismatch += 1
        else:
            self.gaps.add(self.expected, seq)
        self.expected = seq + 1
        self.next_offset = offset + size
        self.t_front = self.t_empty

    def _place(self, mv, seq, offset, size, now) -> bool:
        """Write the packet's data at its offset (cut at ``max_bytes``); True to check for the end."""
        max_bytes = self.max_bytes
        if max_bytes is not None:
            if offset >= max_bytes:
                self.beyond += 1
                return True
            if offset + size > max_bytes:
                size = max_bytes - offset
        self.t_last = now
        if self.packets == 0:
            self.t_first = now
            self.stats.first_seq = seq
        self.packets += 1
        if self.writer is not None:
            self.writer.write_at(offset, mv[HEADER_BYTES:HEADER_BYTES + size])
        self.received += size
        if offset + size > self.end:
            self.end = offset + size
            if self.end - self.received > self.loss_stop:
                self.over_loss = True
                return True
            return max_bytes is not None and self.end >= max_bytes
        return False

    # ------------------------------------------------------------ per batch
    def batch(self, reader, k, now) -> bool:
        """Handle ``k`` datagrams of a :class:`_MMsgReader` read at ``now``; True to check for the end."""
        ok = reader.from_source(k)
        if self._in_order_run(reader, k, ok, now):
            return self.max_bytes is not None and self.end >= self.max_bytes
        check = False
        buf = reader.buf
        lens = reader.lens
        flags = reader.flags
        for i in range(k):
            if flags[i] & _MSG_TRUNC:
                self.malformed += 1
            elif not ok[i]:
                self.reject(reader.source_text(i))
            else:
                check = self.one(memoryview(buf[i]), int(lens[i]), now) or check
        return check

    def _in_order_run(self, reader, k, ok, now) -> bool:
        """The common case: ``k`` in-order packets from the card, one block of the stream. True if taken."""
        if self.log is not None or not ok.all() or reader.truncated(k):
            return False
        lens = reader.lens[:k].astype(np.int64)
        if lens.min() < HEADER_BYTES + 1 or lens.max() > MAX_DATAGRAM_BYTES:
            return False
        buf = reader.buf
        hdr = buf[:k, :HEADER_BYTES]
        seqs = hdr[:, 0:4].copy().view("<u4")[:, 0].astype(np.int64)
        offs = (hdr[:, 4:8].copy().view("<u4")[:, 0].astype(np.int64)
                | (hdr[:, 8:10].copy().view("<u2")[:, 0].astype(np.int64) << 32))
        sizes = lens - HEADER_BYTES
        last_end = int(offs[-1] + sizes[-1])
        if not (seqs[0] == self.expected and offs[0] == self.next_offset
                and (k == 1 or ((np.diff(seqs) == 1).all() and (np.diff(offs) == sizes[:-1]).all()
                                and (sizes[:-1] == sizes[0]).all()))
                and (self.max_bytes is None or last_end <= self.max_bytes)):
            return False
        p = int(sizes[0])
        if self.writer is not None:
            if k > 1:
                self.writer.write_at(int(offs[0]), buf[:k - 1, HEADER_BYTES:HEADER_BYTES + p])
            self.writer.write_at(int(offs[-1]), memoryview(buf[k - 1])[HEADER_BYTES:HEADER_BYTES + int(sizes[-1])])
        self.expected = int(seqs[-1]) + 1
        self.next_offset = last_end
        self.t_front = self.t_empty
        self.t_last = now
        if self.packets == 0:
            self.t_first = now
            self.stats.first_seq = int(seqs[0])
        self.packets += k
        self.received += int(sizes.sum())
        self.end = max(self.end, last_end)
        return True

    # ------------------------------------------------------------ the end
    def finish(self, stopped_by) -> ReceiveStats:
        s = self.stats
        t_end = time.monotonic()
        s.packets = self.packets
        s.bytes_received = self.received
        s.end_bytes = self.end
        s.lost_packets = len(self.gaps)
        s.lost_bytes = max(0, self.end - self.received)
        s.late_packets = self.late
        s.duplicate_packets = self.dup
        s.malformed_packets = self.malformed
        s.corrupt_packets = self.corrupt
        s.rejected_packets = self.rejected
        s.rejected_sources = list(self.rejected_sources)
        s.offset_mismatches = self.mismatch
        s.beyond_end_packets = self.beyond
        s.last_seq = self.expected - 1
        s.lost_seq_sample = self.gaps.sample(20)
        span = ((self.t_last or t_end) - self.t_first) if self.t_first is not None else 0.0
        s.duration_s = span
        s.rate_mbps = self.received * 8 / span / 1e6 if span > 0 else 0.0
        s.stopped_by = stopped_by
        return s


_MSG_TRUNC = 0x20
_MSG_DONTWAIT = 0x40
_SOCKADDR_IN_BYTES = 16


class _MMsgReader:
    """``recvmmsg(2)`` through ctypes: up to ``n`` datagrams per system call (Linux only)."""

    def __init__(self, fd: int, source, n: int = 64, slot: int = MAX_DATAGRAM_BYTES):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.recvmmsg

        class IoVec(ctypes.Structure):
            _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]

        class MsgHdr(ctypes.Structure):
            _fields_ = [("msg_name", ctypes.c_void_p), ("msg_namelen", ctypes.c_uint32),
                        ("msg_iov", ctypes.POINTER(IoVec)), ("msg_iovlen", ctypes.c_size_t),
                        ("msg_control", ctypes.c_void_p), ("msg_controllen", ctypes.c_size_t),
                        ("msg_flags", ctypes.c_int)]

        class MMsgHdr(ctypes.Structure):
            _fields_ = [("msg_hdr", MsgHdr), ("msg_len", ctypes.c_uint)]

        fn.argtypes = [ctypes.c_int, ctypes.POINTER(MMsgHdr), ctypes.c_uint, ctypes.c_int, ctypes.c_void_p]
        fn.restype = ctypes.c_int
        self._ctypes = ctypes
        self.fn = fn
        self.fd = int(fd)
        self.n = int(n)
        self.buf = np.zeros((n, slot), np.uint8)
        self.names = np.zeros((n, _SOCKADDR_IN_BYTES), np.uint8)  # each datagram's sender (sockaddr_in)
        self.iov = (IoVec * n)()
        self.msgs = (MMsgHdr * n)()
        base = self.buf.ctypes.data
        names = self.names.ctypes.data
        for i in range(n):
            self.iov[i].iov_base = base + i * slot
            self.iov[i].iov_len = slot
            self.msgs[i].msg_hdr.msg_iov = ctypes.pointer(self.iov[i])
            self.msgs[i].msg_hdr.msg_iovlen = 1
            self.msgs[i].msg_hdr.msg_name = names + i * _SOCKADDR_IN_BYTES
        view = np.frombuffer(self.msgs, dtype=np.dtype({
            "names": ["flags", "len", "namelen"], "formats": ["<i4", "<u4", "<u4"],
            "offsets": [MsgHdr.msg_flags.offset, MMsgHdr.msg_len.offset, MsgHdr.msg_namelen.offset],
            "itemsize": ctypes.sizeof(MMsgHdr)}))
        self.lens = view["len"]
        self.flags = view["flags"]
        self.namelen = view["namelen"]
        # sin_port (network order) and sin_addr of the card, as they lie in a sockaddr_in
        self.want = np.frombuffer(struct.pack("!H", source[1]) + socket.inet_aton(source[0]), np.uint8)

    @classmethod
    def create(cls, sock, source):
        """A reader for ``sock`` that tells datagrams from ``source`` apart, or None without ``recvmmsg``."""
        if not sys.platform.startswith("linux"):
            return None
        try:
            return cls(sock.fileno(), source)
        except (OSError, AttributeError, ValueError):
            return None

    def recv(self) -> int:
        """Datagrams now waiting, up to ``n``, without blocking (0 if none)."""
        self.namelen[:] = _SOCKADDR_IN_BYTES
        k = self.fn(self.fd, self.msgs, self.n, _MSG_DONTWAIT, None)
        if k < 0:
            err = self._ctypes.get_errno()
            if err in (errno.EAGAIN, errno.EWOULDBLOCK, errno.EINTR):
                return 0
            raise OSError(err, os.strerror(err))
        return k

    def truncated(self, k) -> bool:
        return bool((self.flags[:k] & _MSG_TRUNC).any())

    def from_source(self, k) -> np.ndarray:
        """bool ``(k,)``: which of the last ``k`` datagrams came from the card's address and port."""
        return (self.names[:k, 2:8] == self.want).all(axis=1) & (self.namelen[:k] == _SOCKADDR_IN_BYTES)

    def source_text(self, i) -> str:
        """``"ip:port"`` of datagram ``i``'s sender."""
        name = self.names[i].tobytes()
        return f"{socket.inet_ntoa(name[4:8])}:{int.from_bytes(name[2:4], 'big')}"


class DataReceiver:
    """Receives the DCA1000's ADC packets on the host's data port.

    Only datagrams from ``source``, the card's address and port, are data;
    any other sender's are counted (``rejected_packets``) and never written.
    A header that jumps further than the link could have carried since the
    packet before is corrupt, not a loss: it is counted and dropped. The
    missing sequence numbers are kept as ranges. Bytes lost (zero-filled)
    over the whole receive are capped by ``max_loss_bytes``
    (:class:`LossLimitError`).

    Parameters
    ----------
    host_ip : str
        Local address to bind (192.168.33.30 as the card ships; 127.0.0.1
        for emulators).
    port : int
        4098, or 0 for a free port (emulators; see :attr:`address`).
    source : (str, int)
        The card's address and the port its data comes from (192.168.33.180
        and 1024 as shipped: the port its control replies come from too, so
        :func:`record` sets it to :attr:`DCA1000.data_source`). Settable.
    link_rate_bps : float
        Rate of the link from the card (Gigabit Ethernet); a jump in the
        stream beyond :data:`_LINK_MARGIN` times what it carries in the time
        since the packet before is corruption.
    rcvbuf_bytes : int
        Socket receive buffer asked for. Linux caps it at
        ``net.core.rmem_max`` unless the process may force it;
        :attr:`rcvbuf_bytes` tells what was granted.
    poll_s : float
        Granularity of stop and timeout checks.
    """

    def __init__(self, host_ip: str = DEFAULT_HOST_IP, port: int = DATA_PORT, *,
                 source=(DEFAULT_DCA_IP, DCA_REPLY_PORT), link_rate_bps: float = LINK_RATE_BPS,
                 rcvbuf_bytes: int = 64 << 20, poll_s: float = 0.05):
        if not link_rate_bps > 0:
            raise ParameterError(f"link_rate_bps = {link_rate_bps} is outside the allowed range (0, inf)")
        self.source = source
        self.link_rate_bps = float(link_rate_bps)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
            if opt is None:
                continue
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, opt, int(rcvbuf_bytes))
                break
            except OSError:
                continue
        try:
            self.sock.bind((host_ip, int(port)))
        except OSError as exc:
            self.sock.close()
            raise HardwareError(
                f"cannot bind the DCA1000 data socket to {host_ip}:{port} ({exc}); another recorder "
                f"(mmWave Studio, DCA1000EVM_CLI_Record) may hold it, or this computer is not {host_ip}") from exc
        self.sock.settimeout(poll_s)
        self.poll_s = float(poll_s)
        self.address = self.sock.getsockname()
        self.rcvbuf_bytes = self.sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        self._stop = threading.Event()
        self._thread = None
        self._result = None

    @property
    def source(self) -> tuple:
        """``(ip, port)`` that data is accepted from."""
        return self._source

    @source.setter
    def source(self, value) -> None:
        try:
            ip, port = value
            ip = socket.inet_ntoa(socket.inet_aton(ip))
            port = int(port)
        except (TypeError, ValueError, OSError):
            raise ParameterError(f"source = {value!r} is not an (IPv4 address, port) pair") from None
        if not 0 < port <= 0xFFFF:
            raise ParameterError(f"source port = {port} is outside the allowed range [1, 65535]")
        self._source = (ip, port)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        self.close()

    def stop(self) -> None:
        """Ask a running :meth:`receive` to finish (returns at once)."""
        self._stop.set()

    def receive(self, path, *, max_bytes: int | None = None, duration_s: float | None = None,
                first_packet_timeout_s: float = 5.0, idle_timeout_s: float = 1.0,
                drain_s: float = 0.05, packet_log=None, max_seq_gap: int = 1 << 24,
                batch: bool = True, format: str = "studio", max_file_bytes: int | None = None,
                max_loss_bytes: int | None = None, writer=None) -> ReceiveStats:
        """Receive into ``path`` (raw byte stream, the layout of ``adc_data.bin``; None: none).

        Stops when ``max_bytes`` of ADC data have arrived (then waits
        ``drain_s`` for late packets), after ``duration_s``, when no packet
        comes for ``idle_timeout_s`` after the first, on :meth:`stop`, or
        when more than ``max_loss_bytes`` are missing. Raises
        :class:`HardwareError` when no packet at all arrives within
        ``first_packet_timeout_s``.

        Parameters
        ----------
        packet_log : object with ``write_packet(payload)``, optional
            Gets every data packet from the card as received (header and
            data; duplicates and out-of-order ones included; not the
            rejected, malformed or corrupt ones), e.g. a
            :class:`fmcw.capture.PacketLogWriter`.
        max_seq_gap : int
            A jump in sequence numbers larger than this is corrupt whatever
            the link budget.
        batch : bool
            On Linux, take up to 64 datagrams per system call (``recvmmsg``)
            and handle runs of in-order packets as one block; otherwise one
            ``recvfrom_into`` per datagram.
        format, max_file_bytes :
            Split the stream into files of at most ``max_file_bytes`` (None:
            one file), named as mmWave Studio (``"studio"``: ``adc_data.bin``,
            ``adc_data_1.bin``, ...) or the DCA1000 CLI (``"cli"``:
            ``<prefix>_Raw_0.bin``, ...) name them; ``stats.files`` lists them.
        writer : object, optional
            Write into this instead of a :class:`fmcw.capture.files.RawWriter`
            of ``path``: anything with its ``write_at``, ``paths`` and
            ``close(size)`` (``fmcw capture record --compress`` gives a
            :class:`fmcw.capture.compressed.CompressingWriter`).
        max_loss_bytes : int, optional
            Most bytes that may be lost (zero-filled) in all (default
            :func:`fmcw.limits.current_limits`, ``--max-loss``). Past it the
            receive stops, closes the capture cut at the end of the data
            received, and raises :class:`LossLimitError` (the same when the
            final count is over it).
        """
        if max_bytes is not None and max_bytes <= 0:
            raise ParameterError(f"max_bytes = {max_bytes} is outside the allowed range [1, inf)")
        if max_loss_bytes is None:
            max_loss_bytes = current_limits().max_loss_bytes
        if writer is None:
            writer = (RawWriter(path, format, max_file_bytes, chunk_bytes=_WRITE_CHUNK_BYTES)
                      if path is not None else None)
        st = _RxState(writer, max_bytes, max_seq_gap, packet_log, link_rate_bps=self.link_rate_bps,
                      max_loss_bytes=max_loss_bytes)
        st.stats.rcvbuf_bytes = self.rcvbuf_bytes
        st.stats.source = "%s:%d" % self.source
        limits = (self._stop, max_bytes, duration_s, first_packet_timeout_s, idle_timeout_s, drain_s)
        reader = _MMsgReader.create(self.sock, self.source) if batch else None
        try:
            if reader is not None:
                stopped_by = self._loop_batch(st, reader, limits)
            else:
                stopped_by = self._loop_single(st, limits)
        finally:
            if writer is not None:
                writer.close(max_bytes if (max_bytes is not None and st.end >= max_bytes) else st.end)
        stats = st.finish(stopped_by)
        stats.files = [str(p) for p in writer.paths] if writer is not None else []
        _check_loss(stats, max_loss_bytes, path if path is not None else getattr(packet_log, "path", None))
        return stats

    def _check(self, st, now, limits):
        """Reason to stop, or None; raises when no packet ever came."""
        stop, max_bytes, duration_s, first_timeout, idle_timeout, drain_s = limits
        if stop.is_set():
            return "stop"
        if st.over_loss:
            return "max_loss"
        if max_bytes is not None and st.end >= max_bytes and st.done_at is None:
            st.done_at = now
        if st.done_at is not None and (not st.missing or now - st.done_at >= drain_s):
            return "bytes"
        if duration_s is not None and now - st.t_start >= duration_s:
            return "duration"
        if st.packets == 0 and now - st.t_start >= first_timeout:
            raise HardwareError(
                f"no DCA1000 data from {self.source[0]}:{self.source[1]} on {self.address[0]}:{self.address[1]} "
                f"within {first_timeout:g} s: is the radar streaming over LVDS (lvdsStreamCfg), was record started, "
                "is this computer the card's host address?"
                + (f" ({st.rejected} datagrams came from other senders: {', '.join(st.rejected_sources)})"
                   if st.rejected else ""))
        if st.packets and now - st.t_last >= idle_timeout:
            return "idle"
        return None

    def _loop_single(self, st, limits):
        buf = bytearray(65536)
        mv = memoryview(buf)
        recv = self.sock.recvfrom_into
        source = self.source
        one = st.one
        monotonic = time.monotonic
        count = 0
        while True:
            try:
                n, sender = recv(buf)
            except socket.timeout:
                n = -1
            except OSError as exc:
                raise HardwareError(f"DCA1000 data socket {self.address}: {exc}") from exc
            now = monotonic()
            check = n < 0
            if check:
                st.t_empty = now
            else:
                count += 1
                if sender == source:
                    check = one(mv, n, now) or not count & 255
                else:
                    st.reject("%s:%d" % sender[:2])
                    check = not count & 255
            if check:
                reason = self._check(st, now, limits)
                if reason:
                    return reason

    def _loop_batch(self, st, reader, limits):
        fd = self.sock.fileno()
        poll_s = self.poll_s
        monotonic = time.monotonic
        count = 0
        while True:
            try:
                k = reader.recv()
                if k == 0:
                    st.t_empty = monotonic()  # what is read next arrived after this
                    ready, _, _ = select.select([fd], [], [], poll_s)
                    if ready:
                        k = reader.recv()
            except OSError as exc:
                raise HardwareError(f"DCA1000 data socket {self.address}: {exc}") from exc
            now = monotonic()
            check = k == 0
            if k:
                count += 1
                check = st.batch(reader, k, now) or not count & 15
            if check:
                reason = self._check(st, now, limits)
                if reason:
                    return reason

    def start(self, path, **kwargs) -> None:
        """Run :meth:`receive` in a background thread; :meth:`join` returns its stats.

        The thread runs in a copy of the caller's context, so the limits in
        force (:func:`fmcw.limits.use_limits`) apply to it.
        """
        if self._thread is not None:
            raise HardwareError("this receiver is already running")
        self._stop.clear()
        self._result = None
        context = contextvars.copy_context()

        def run():
            try:
                self._result = context.run(self.receive, path, **kwargs)
            except BaseException as exc:  # handed to join()
                self._result = exc

        self._thread = threading.Thread(target=run, name="dca1000-receiver", daemon=True)
        self._thread.start()

    def join(self, timeout_s: float | None = None) -> ReceiveStats:
        """Wait for the background :meth:`receive`; re-raise its error."""
        if self._thread is None:
            raise HardwareError("this receiver was not started")
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            self.stop()
            self._thread.join(max(1.0, 10 * self.poll_s))
        self._thread = None
        result = self._result
        if isinstance(result, BaseException):
            raise result
        return result


def _check_loss(stats: ReceiveStats, max_loss_bytes: int, path) -> None:
    """Raise :class:`LossLimitError` when ``stats`` lost more bytes than ``max_loss_bytes``."""
    try:
        check_limit("max_loss_bytes", stats.lost_bytes, what=f"ADC data lost while recording {path or 'the stream'} "
                    f"({stats.lost_packets} packets missing)",
                    limits=DEFAULT_LIMITS.replace(max_loss_bytes=int(max_loss_bytes)))
    except LimitError as exc:
        raise LossLimitError(str(exc), stats) from None
