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

The code is in four layers, lowest first, each importing only those below
it: :mod:`hw.dca1000.protocol` (the wire format above: frames, header,
payloads; no sockets), :mod:`hw.dca1000.control` (:class:`DCA1000`, the
command client), :mod:`hw.dca1000.receive` (:class:`DataReceiver`, the
receive engine with its loss accounting) and :mod:`hw.dca1000.recorder`
(:func:`record`: board, card and receiver for one capture). This module
re-exports their public names (and the few private ones its tests use).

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

from fmcw.capture.packets import DATA_PORT, HEADER_BYTES  # noqa: F401 - re-exported as before

from .protocol import (  # noqa: F401 - re-exported
    ASYNC_STATUS,
    CONFIG_PORT,
    Command,
    DCA_REPLY_PORT,
    DEFAULT_DCA_IP,
    DEFAULT_HOST_IP,
    FpgaVersion,
    LINK_RATE_BPS,
    MAX_DATAGRAM_BYTES,
    PACKET_PAYLOAD_BYTES,
    PACKET_SIZE,
    Reply,
    SIDECAR_FORMAT,
    async_status_names,
    decode_command,
    decode_data_header,
    decode_reply,
    encode_command,
    encode_data_header,
    encode_reply,
    fpga_config_payload,
    packet_delay_clocks,
    record_config_payload,
    _MAX_PACKET_PAYLOAD,
)
from .control import (  # noqa: F401 - re-exported
    DCA1000,
)
from .receive import (  # noqa: F401 - re-exported
    DataReceiver,
    LossLimitError,
    ReceiveStats,
    _Gaps,
    _RxState,
)
from .recorder import (  # noqa: F401 - re-exported
    RecordResult,
    record,
)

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
