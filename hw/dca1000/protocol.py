"""The DCA1000 wire protocol: addresses and ports, command and reply frames, the data-packet header,
the FPGA and record configuration payloads (no sockets).

Part of :mod:`hw.dca1000` (which re-exports every public name); the protocol is described there.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

from fmcw.capture.packets import DEFAULT_PACKET_BYTES, HEADER_BYTES, decode_header, encode_packet
from fmcw.errors import HardwareError, ParameterError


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
