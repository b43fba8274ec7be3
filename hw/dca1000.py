"""The DCA1000EVM capture card over Ethernet: control on UDP 4096, ADC data on UDP 4098.

Control (from TI's DCA1000EVM CLI sources, ``rf_api.h``): every command is
``0xA55A`` (uint16 LE), the command code (uint16), the payload length
(uint16), the payload, ``0xEEAA``; every reply is ``0xA55A``, the command
code, a status (uint16, 0 = success; for *read FPGA version* the version
itself: bits 0-6 major, 7-13 minor, bit 14 playback image), ``0xEEAA``. The
card sends its replies from UDP port 1024 to the host's port 4096. Codes:

====  ==========================  ==================================================
0x01  reset FPGA
0x02  reset radar (AR device)
0x03  configure FPGA              6 bytes: log mode (1 raw, 2 multi), LVDS lanes
                                  (1 = four, 2 = two), transfer (1 capture, 2 playback),
                                  capture (1 SD card, 2 Ethernet), format (1 12-bit,
                                  2 14-bit, 3 16-bit), LVDS timeout (s)
0x04  configure EEPROM            (IP and MAC addresses; never sent by this module)
0x05  start record
0x06  stop record
0x09  system aliveness
0x0A  system (async) status       bitmask of :data:`ASYNC_STATUS` bits
0x0B  configure record            6 bytes: packet size (uint16, 1470), packet delay
                                  (uint16, in 8 ns FPGA clocks: µs · 1000 / 8), 0
0x0E  read FPGA version
====  ==========================  ==================================================

Data: each UDP datagram carries a 10-byte header, uint32 LE sequence number
(1 for the first packet of a record) and a 48-bit LE count of ADC bytes sent
before this packet, then up to 1456 bytes of the raw LVDS byte stream (what
mmWave Studio saves as ``adc_data.bin``). :class:`DataReceiver` writes each
payload at its byte offset, so lost packets leave zero-filled holes at the
right place, and counts lost, late (out-of-order) and duplicate packets.
The card sends its data, like its replies, from port 1024; the receiver
takes data only from there, treats a jump in the stream further than Gigabit
Ethernet could have carried since the packet before as a corrupt header (not
as loss to zero-fill), keeps the missing sequence numbers as ranges, and
stops when more bytes are lost than ``--max-loss`` allows.

Examples
--------
>>> encode_command(Command.SYSTEM_ALIVENESS).hex()
'5aa509000000aaee'
>>> decode_reply(bytes.fromhex("5aa50e000204aaee"))
Reply(code=14, status=1026)
>>> FpgaVersion.from_status(0x0402)
FpgaVersion(major=2, minor=8, playback=False)
>>> packet_delay_clocks(25)
3125
"""

from __future__ import annotations

import bisect
import contextlib
import contextvars
import errno
import json
import os
import select
import socket
import struct
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from enum import IntEnum
from pathlib import Path

import numpy as np

from fmcw.capture.files import RawWriter
from fmcw.capture.packets import DATA_PORT, DEFAULT_PACKET_BYTES, HEADER_BYTES, decode_header, encode_packet
from fmcw.capture.packets import DATA_HEADER as _DATA_HEAD  # the one definition of the 10-byte data header
from fmcw.errors import FmcwError, HardwareError, ParameterError
from fmcw.limits import DEFAULT_LIMITS, LimitError, check_limit, current_limits

__all__ = [
    "DEFAULT_DCA_IP",
    "DEFAULT_HOST_IP",
    "CONFIG_PORT",
    "DATA_PORT",
    "DCA_REPLY_PORT",
    "PACKET_PAYLOAD_BYTES",
    "PACKET_SIZE",
    "HEADER_BYTES",
    "MAX_DATAGRAM_BYTES",
    "SIDECAR_FORMAT",
    "Command",
    "ASYNC_STATUS",
    "async_status_names",
    "Reply",
    "FpgaVersion",
    "encode_command",
    "decode_command",
    "encode_reply",
    "decode_reply",
    "encode_data_header",
    "decode_data_header",
    "packet_delay_clocks",
    "fpga_config_payload",
    "record_config_payload",
    "DCA1000",
    "ReceiveStats",
    "LossLimitError",
    "LINK_RATE_BPS",
    "DataReceiver",
    "RecordResult",
    "record",
]

#: The card's address as shipped.
DEFAULT_DCA_IP = "192.168.33.180"
#: The host address the card sends to as shipped.
DEFAULT_HOST_IP = "192.168.33.30"
#: Control port (on the card and on the host).
CONFIG_PORT = 4096
# ADC data port on the host: :data:`DATA_PORT` (from :mod:`fmcw.capture.packets`).
#: Source port of the card's replies.
DCA_REPLY_PORT = 1024
#: ADC bytes per data packet (the last one of a record may be shorter).
PACKET_PAYLOAD_BYTES = DEFAULT_PACKET_BYTES
#: The packet-size field of *configure record* (TI's ``MAX_BYTES_PER_PACKET``).
PACKET_SIZE = 1470
# Bytes of the data-packet header: :data:`HEADER_BYTES` (from :mod:`fmcw.capture.packets`).
#: ``format`` field of the sidecar ``record.json`` written by :func:`record`.
SIDECAR_FORMAT = "fmcw-record-sidecar"
#: Longest datagram accepted as a data packet (the card sends at most 1466).
MAX_DATAGRAM_BYTES = 2048

#: Rate of the card's Ethernet link (Gigabit), bits per second: bounds how far the stream can jump.
LINK_RATE_BPS = 1e9

_HEADER = 0xA55A
_FOOTER = 0xEEAA
_CMD_HEAD = struct.Struct("<HHH")
_REPLY = struct.Struct("<HHHH")
_FPGA_CLOCK_NS = 8
_MAX_PAYLOAD = 504
# Bytes a datagram costs on Ethernet beyond its UDP payload: UDP 8, IPv4 20, Ethernet header 14,
# FCS 4, preamble 8, inter-frame gap 12.
_WIRE_OVERHEAD_BYTES = 66
# A jump may be up to this many times what the link rate allows, plus _SLACK_PACKETS full packets.
_LINK_MARGIN = 2.0
_SLACK_PACKETS = 64
_MAX_PACKET_PAYLOAD = MAX_DATAGRAM_BYTES - HEADER_BYTES
_MAX_REJECTED_SOURCES = 8
# the receiver gathers packets into buffers of this size, written out by the writer's thread
_WRITE_CHUNK_BYTES = 8 << 20


class Command(IntEnum):
    """DCA1000EVM command codes."""

    RESET_FPGA = 0x01
    RESET_RADAR = 0x02
    CONFIG_FPGA = 0x03
    CONFIG_EEPROM = 0x04
    RECORD_START = 0x05
    RECORD_STOP = 0x06
    PLAYBACK_START = 0x07
    PLAYBACK_STOP = 0x08
    SYSTEM_ALIVENESS = 0x09
    SYSTEM_STATUS = 0x0A
    CONFIG_RECORD = 0x0B
    CONFIG_RADAR = 0x0C
    INIT_FPGA_PLAYBACK = 0x0D
    READ_FPGA_VERSION = 0x0E


#: Bits of the asynchronous system status (``SYS_ASYNC_STATUS``).
ASYNC_STATUS = {
    0: "no LVDS data",
    1: "no header",
    2: "EEPROM failure",
    3: "SD card detected",
    4: "SD card removed",
    5: "SD card full",
    6: "mode config failure",
    7: "DDR full",
    8: "record completed",
    9: "LVDS buffer full",
    10: "playback completed",
    11: "playback out of sequence",
}


def async_status_names(status: int) -> list:
    """Names of the bits set in a system-status word (e.g. 0x0100 -> ['record completed'])."""
    return [ASYNC_STATUS.get(b, f"bit {b}") for b in range(16) if status >> b & 1]


_NAMES = {
    Command.RESET_FPGA: "reset FPGA", Command.RESET_RADAR: "reset radar", Command.CONFIG_FPGA: "configure FPGA",
    Command.CONFIG_EEPROM: "configure EEPROM", Command.RECORD_START: "start record",
    Command.RECORD_STOP: "stop record", Command.PLAYBACK_START: "start playback",
    Command.PLAYBACK_STOP: "stop playback", Command.SYSTEM_ALIVENESS: "system aliveness",
    Command.SYSTEM_STATUS: "system status", Command.CONFIG_RECORD: "configure record",
    Command.CONFIG_RADAR: "configure radar data mode", Command.INIT_FPGA_PLAYBACK: "init FPGA playback",
    Command.READ_FPGA_VERSION: "read FPGA version",
}


def _name(code: int) -> str:
    return _NAMES.get(code, f"command 0x{int(code):02x}")


@dataclass(frozen=True)
class Reply:
    """A control reply: command code and status."""

    code: int
    status: int

    @property
    def ok(self) -> bool:
        return self.status == 0


@dataclass(frozen=True)
class FpgaVersion:
    """FPGA image version from the *read FPGA version* reply."""

    major: int
    minor: int
    playback: bool

    @classmethod
    def from_status(cls, status: int) -> "FpgaVersion":
        return cls(status & 0x7F, (status >> 7) & 0x7F, bool(status & 0x4000))

    def to_status(self) -> int:
        return (self.major & 0x7F) | ((self.minor & 0x7F) << 7) | (0x4000 if self.playback else 0)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}" + (" (playback)" if self.playback else "")


def encode_command(code: int, payload: bytes = b"") -> bytes:
    """One control command datagram."""
    payload = bytes(payload)
    if len(payload) > _MAX_PAYLOAD:
        raise ParameterError(f"payload length = {len(payload)} is outside the allowed range [0, {_MAX_PAYLOAD}]")
    return _CMD_HEAD.pack(_HEADER, int(code), len(payload)) + payload + struct.pack("<H", _FOOTER)


def decode_command(data) -> tuple:
    """``(code, payload)`` of a command datagram; :class:`HardwareError` if malformed."""
    data = bytes(data)
    if len(data) < 8:
        raise HardwareError(f"DCA1000 command of {len(data)} bytes is shorter than 8: {data.hex()}")
    head, code, length = _CMD_HEAD.unpack_from(data)
    if head != _HEADER:
        raise HardwareError(f"DCA1000 command header 0x{head:04x} is not 0xa55a: {data.hex()}")
    if len(data) != 8 + length:
        raise HardwareError(f"DCA1000 command length field {length} does not match its {len(data)} bytes: {data.hex()}")
    (foot,) = struct.unpack_from("<H", data, 6 + length)
    if foot != _FOOTER:
        raise HardwareError(f"DCA1000 command footer 0x{foot:04x} is not 0xeeaa: {data.hex()}")
    return code, data[6:6 + length]


def encode_reply(code: int, status: int = 0) -> bytes:
    """One control reply datagram."""
    return _REPLY.pack(_HEADER, int(code), int(status) & 0xFFFF, _FOOTER)


def decode_reply(data) -> Reply:
    """Decode a reply datagram; :class:`HardwareError` if malformed."""
    data = bytes(data)
    if len(data) != _REPLY.size:
        raise HardwareError(f"DCA1000 reply of {len(data)} bytes, expected 8: {data.hex()}")
    head, code, status, foot = _REPLY.unpack(data)
    if head != _HEADER or foot != _FOOTER:
        raise HardwareError(f"DCA1000 reply without 0xa55a/0xeeaa framing: {data.hex()}")
    return Reply(code, status)


def encode_data_header(seq: int, byte_count: int) -> bytes:
    """The 10-byte data-packet header (:func:`fmcw.capture.packets.encode_packet` without data).

    Raises :class:`~fmcw.errors.ParameterError` for a sequence number outside
    32 bits or a byte count outside 48 bits.
    """
    return encode_packet(seq, byte_count, b"")


def decode_data_header(data) -> tuple:
    """``(sequence number, byte count)`` of a data packet.

    Raises :class:`~fmcw.errors.CaptureError`, naming the length, for fewer than 10 bytes.
    """
    return decode_header(data)


def packet_delay_clocks(delay_us: float) -> int:
    """Packet delay in FPGA clocks (8 ns) for *configure record*."""
    clocks = int(round(delay_us * 1000 / _FPGA_CLOCK_NS))
    if not 0 <= clocks <= 0xFFFF:
        raise ParameterError(f"packet_delay_us = {delay_us} is outside the allowed range [0, {0xFFFF * _FPGA_CLOCK_NS / 1000}]")
    return clocks


_FORMATS = {12: 1, 14: 2, 16: 3}
_LANES = {4: 1, 2: 2}


def fpga_config_payload(lanes: int = 2, adc_bits: int = 16, *, log_mode: str = "raw",
                        lvds_timeout_s: int = 30) -> bytes:
    """Payload of *configure FPGA*: raw or multi mode, LVDS capture to Ethernet."""
    if lanes not in _LANES:
        raise ParameterError(f"lanes = {lanes!r} is not one of 2 (xWR16xx/18xx/68xx), 4 (xWR12xx/14xx)")
    if adc_bits not in _FORMATS:
        raise ParameterError(f"adc_bits = {adc_bits!r} is not one of 12, 14, 16")
    if log_mode not in ("raw", "multi"):
        raise ParameterError(f"log_mode = {log_mode!r} is not one of 'raw', 'multi'")
    if not 0 <= lvds_timeout_s <= 255:
        raise ParameterError(f"lvds_timeout_s = {lvds_timeout_s} is outside the allowed range [0, 255]")
    return bytes([1 if log_mode == "raw" else 2, _LANES[lanes], 1, 2, _FORMATS[adc_bits], int(lvds_timeout_s)])


def record_config_payload(packet_delay_us: float = 25.0, packet_size: int = PACKET_SIZE) -> bytes:
    """Payload of *configure record*: packet size, delay in FPGA clocks, reserved 0."""
    if not 64 <= packet_size <= PACKET_SIZE:
        raise ParameterError(f"packet_size = {packet_size} is outside the allowed range [64, {PACKET_SIZE}]")
    return struct.pack("<HHH", packet_size, packet_delay_clocks(packet_delay_us), 0)


def _cfg_lanes(cfg, lanes):
    """LVDS lanes: ``lanes`` when given, else those of the profile's chip family (``cfg.device``; the
    2-lane xWR16xx when the profile names none), else 2 without a profile (the DCA1000 CLI's default)."""
    if lanes is not None:
        return int(lanes)
    if cfg is None:
        return 2
    from fmcw.capture.layout import DEFAULT_DEVICE, device_lanes

    return device_lanes(cfg.device or DEFAULT_DEVICE)


def _cfg_bits(cfg, adc_bits):
    """ADC bits: ``adc_bits`` when given, else the profile's, else 16 without a profile (the CLI's default)."""
    if adc_bits is not None:
        return int(adc_bits)
    return 16 if cfg is None else int(cfg.adc_bits)


# =========================================================================== control


class DCA1000:
    """Control of a DCA1000EVM.

    Parameters
    ----------
    dca_ip : str
        The card's address (192.168.33.180 as shipped).
    host_ip : str
        This computer's address on the card's network (192.168.33.30 as
        shipped); the control socket binds there.
    config_port : int
        The card's control port.
    host_config_port : int
        Local control port (the card replies to 4096; 0 picks a free one,
        for emulators).
    timeout_s : float
        Longest wait for each reply.
    retries : int
        Times a command is re-sent after a timeout before giving up.

    Attributes
    ----------
    reply_address : (str, int) or None
        Where the card's last reply came from (port 1024 on a real card,
        which sends its ADC data from there too); datagrams from any other
        address than ``dca_ip`` are not replies and are counted in
        ``stale_replies``.
    """

    def __init__(self, dca_ip: str = DEFAULT_DCA_IP, host_ip: str = DEFAULT_HOST_IP, *,
                 config_port: int = CONFIG_PORT, host_config_port: int = CONFIG_PORT,
                 timeout_s: float = 1.0, retries: int = 1):
        if timeout_s <= 0:
            raise ParameterError(f"timeout_s = {timeout_s} is outside the allowed range (0, inf)")
        if retries < 0:
            raise ParameterError(f"retries = {retries} is outside the allowed range [0, inf)")
        self.dca_address = (dca_ip, int(config_port))
        self.reply_address = None
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.async_status = []  # status words of unsolicited 0x0A packets
        self.stale_replies = 0
        self.log = []  # (command name, payload hex, status)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host_ip, int(host_config_port)))
        except OSError as exc:
            self.sock.close()
            raise HardwareError(
                f"cannot bind the DCA1000 control socket to {host_ip}:{host_config_port} ({exc}); "
                f"give this computer the address {host_ip} on the card's network, or pass host_ip") from exc
        self.host_address = self.sock.getsockname()
        try:
            self._dca_ip = socket.gethostbyname(dca_ip)
        except OSError as exc:
            self.sock.close()
            raise HardwareError(f"dca_ip = {dca_ip!r} is not an IPv4 address or known host name ({exc})") from exc

    @property
    def data_source(self) -> tuple:
        """The address the card's ADC data comes from: that of its replies (port 1024 before any reply)."""
        return self.reply_address or (self._dca_ip, DCA_REPLY_PORT)

    def close(self) -> None:
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def command(self, code: int, payload: bytes = b"", *, check: bool = True) -> int:
        """Send one command and return the reply's status.

        Raises :class:`HardwareError` on a timeout (after ``retries``) and,
        with ``check``, on a non-zero status.
        """
        packet = encode_command(code, payload)
        name = _name(code)
        for attempt in range(self.retries + 1):
            self.sock.sendto(packet, self.dca_address)
            deadline = time.monotonic() + self.timeout_s
            while True:
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    break
                self.sock.settimeout(remaining)
                try:
                    data, addr = self.sock.recvfrom(2048)
                except socket.timeout:
                    break
                if addr[0] != self._dca_ip:
                    self.stale_replies += 1  # not from the card
                    continue
                try:
                    reply = decode_reply(data)
                except HardwareError:
                    self.stale_replies += 1
                    continue
                self.reply_address = addr
                if reply.code == code:
                    self.log.append((name, payload.hex(), reply.status))
                    if check and reply.status != 0:
                        raise HardwareError(
                            f"DCA1000 at {self.dca_address[0]}:{self.dca_address[1]}: {name} failed "
                            f"with status {reply.status} (0x{reply.status:04x})")
                    return reply.status
                if reply.code == Command.SYSTEM_STATUS:
                    self.async_status.append(reply.status)
                else:
                    self.stale_replies += 1
        raise HardwareError(
            f"DCA1000 at {self.dca_address[0]}:{self.dca_address[1]} did not answer {name} within "
            f"{self.timeout_s:g} s ({self.retries + 1} tries); check the Ethernet cable, that this computer "
            f"is {self.host_address[0]} on the card's network, the card's power and its SW2 switch settings")

    # named commands --------------------------------------------------------
    def system_aliveness(self) -> None:
        """Check that the card answers."""
        self.command(Command.SYSTEM_ALIVENESS)

    def read_fpga_version(self) -> FpgaVersion:
        return FpgaVersion.from_status(self.command(Command.READ_FPGA_VERSION, check=False))

    def system_status(self) -> list:
        """Names of the bits set in the card's status word (empty when all is well)."""
        return async_status_names(self.command(Command.SYSTEM_STATUS, check=False))

    def configure_fpga(self, cfg=None, *, lanes: int | None = None, adc_bits: int | None = None,
                       log_mode: str = "raw", lvds_timeout_s: int = 30) -> None:
        """*Configure FPGA*, lane count and sample format from ``cfg`` unless given."""
        self.command(Command.CONFIG_FPGA, fpga_config_payload(
            _cfg_lanes(cfg, lanes), _cfg_bits(cfg, adc_bits), log_mode=log_mode, lvds_timeout_s=lvds_timeout_s))

    def configure_record(self, packet_delay_us: float = 25.0, packet_size: int = PACKET_SIZE) -> None:
        """*Configure record*: packet size and inter-packet delay."""
        self.command(Command.CONFIG_RECORD, record_config_payload(packet_delay_us, packet_size))

    def start_record(self) -> None:
        self.command(Command.RECORD_START)

    def stop_record(self) -> None:
        self.command(Command.RECORD_STOP)

    def reset_fpga(self) -> None:
        self.command(Command.RESET_FPGA)

    def reset_radar(self) -> None:
        self.command(Command.RESET_RADAR)

    def setup(self, cfg=None, *, lanes=None, adc_bits=None, packet_delay_us: float = 25.0,
              reset: bool = True) -> FpgaVersion:
        """Aliveness, reset FPGA, FPGA version, configure FPGA and record; returns the version.

        The order of TI's DCA1000EVM CLI (and of a real capture session).
        """
        self.system_aliveness()
        if reset:
            self.reset_fpga()
        version = self.read_fpga_version()
        self.configure_fpga(cfg, lanes=lanes, adc_bits=adc_bits)
        self.configure_record(packet_delay_us)
        return version


# =========================================================================== data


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


# =========================================================================== recording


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
