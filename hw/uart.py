"""The TI mmWave demo's data-port stream: TLV packets of point clouds and more.

Every frame the demo writes one packet to its data UART (921600 baud by
default): a header that starts with the magic word ``02 01 04 03 06 05 08 07``
then ``num_tlvs`` items of type, length and value, padded with zeros so that
the whole packet is a multiple of 32 bytes. Layout (little-endian), from TI's
mmWave SDK 3.x demo documentation (``mmw_output.h``):

Header, 40 bytes (36 for the xWR14xx demo of SDK 1.x/2.x and for SDK 1.0,
which have no ``subFrameNumber``; TI's mmWave Demo Visualizer reads it only
on xWR16xx from TLV version 1.1 on): ``magicWord[4]`` (uint16), then uint32 ``version``
(major<<24 | minor<<16 | bugfix<<8 | build), ``totalPacketLen`` (header,
TLVs and padding), ``platform`` (0xA1642, 0xA1843, 0xA6843, ...),
``frameNumber``, ``timeCpuCycles``, ``numDetectedObj``, ``numTLVs``,
``subFrameNumber``. (TI: ``MmwDemo_output_message_header_t`` in the SDK's
``mmw_output.h``; "Understanding the Out of Box Demo Data Output",
mmwave_industrial_toolbox ``labs/Out_Of_Box_Demo/docs/understanding_oob_uart_data``.)

Every fixed-size field is read through :func:`_unpack`, which checks the
bounds first: a short or lying buffer is a :class:`UartPacketError` (or, in
the stream parser, a counted loss), never a ``struct.error``.

TLV header, 8 bytes: uint32 type, uint32 length of the value (not counting
the TLV header). Types:

===  ===========================================  ==========================================
 1   detected points                              SDK 3.x: float32 x, y, z (m), velocity (m/s)
                                                  per point (``DPIF_PointCloudCartesian``);
                                                  SDK 1.x/2.x: uint16 numDetetedObj, uint16
                                                  xyzQFormat (``MmwDemo_output_message_dataObjDescr``),
                                                  then per point (``MmwDemo_detectedObj``) uint16
                                                  rangeIdx, int16 dopplerIdx (uint16, wrapped at
                                                  numDopplerBins/2, in TLV version 1.0), uint16
                                                  peakVal, int16 x, y, z in Q(xyzQFormat) metres
 2   range profile                                uint16 per range bin, log2 magnitude in Q9
 3   noise profile                                as the range profile, at the last Doppler bin
 4   azimuth static heatmap                       int16 (imag, real) pairs, range-major
                                                  ``(n_range_bins, n_azimuth_virtual)``
 5   range-Doppler heatmap                        uint16 detection matrix, range-major
                                                  ``(n_range_bins, n_doppler_bins)``
 6   stats                                        uint32 interFrameProcessingTime,
                                                  transmitOutputTime, interFrameProcessingMargin,
                                                  interChirpProcessingMargin (µs),
                                                  activeFrameCPULoad, interFrameCPULoad (%)
 7   detected points side info                    int16 snr, int16 noise per point, 0.1 dB steps
 8   azimuth-elevation static heatmap             as type 4, every virtual antenna (AOP demos)
 9   temperature stats                            int32 tempReportValid (0 = valid), uint32 time
                                                  (ms), int16 rx0..rx3, tx0..tx2, pm, dig0, dig1
                                                  sensors (°C)
===  ===========================================  ==========================================

:class:`UartParser` takes bytes as they come, in pieces of any size, and
gives back one :class:`UartFrame` per complete packet. Garbage before a magic
word, packets cut short by the next magic word, impossible lengths and
inconsistent TLVs are dropped and counted (:class:`ParserStats`); the parser
resynchronises on the next magic word. :func:`build_packet` writes packets in
the same format (for the emulator and tests). :func:`read_recording` and
:func:`parse_recording` read a recording of the data port (a TI mmWave Demo
Visualizer ``.dat`` file or a raw serial dump) through the same parser, in
chunks, for ``fmcw board parse``.

Each decoded frame says where every point field came from
(:attr:`UartFrame.sources`): SDK 3.x points carry float metres and m/s; SDK
1.x/2.x points carry Q-format metres (the Q format is read from each packet)
and a Doppler index, whose velocity needs the profile — without one it is
NaN, never a default profile's.

Examples
--------
>>> from fmcw.pointcloud import PointCloud
>>> pc = PointCloud.from_fields(x_m=[0.5], y_m=[2.0], z_m=[0.1], velocity_mps=[-0.3],
...                             snr_db=[18.0], power_db=[60.0])
>>> packet = build_packet(7, pc)
>>> len(packet) % 32, packet[:8].hex()
(0, '0201040306050807')
>>> parser = UartParser()
>>> [f.frame_number for f in parser.feed(b"garbage" + packet)], parser.stats.bytes_dropped
([7], 7)
>>> frame = parser.feed(packet)[0]
>>> round(float(frame.cloud.y_m[0]), 3), round(float(frame.cloud.snr_db[0]), 1)
(2.0, 18.0)
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, field

import numpy as np

from fmcw.constants import DATA_PORT_MAGIC_WORD
from fmcw.errors import CaptureError, ConfigError, FmcwError, HardwareError, ParameterError
from fmcw.pointcloud import POINT_DTYPE, PointCloud

from .board import port_errors
from .tracker_tlv import claimed_tlvs

__all__ = [
    "MAGIC_WORD",
    "TLV",
    "PLATFORMS",
    "SDK_VERSION_3_5",
    "UartPacketError",
    "ProcessingStats",
    "TemperatureReport",
    "UartFrame",
    "ParserStats",
    "UartParser",
    "parse_packet",
    "build_packet",
    "read_frames",
    "parse_bytes",
    "read_recording",
    "parse_recording",
    "Recording",
    "RECORDING_CHUNK_BYTES",
    "version_string",
    "sdk_version_tuple",
    "q9_to_db",
]

#: The sync word at the start of every packet.
MAGIC_WORD = DATA_PORT_MAGIC_WORD

#: Packets are padded to a multiple of this many bytes.
SEGMENT_BYTES = 32

#: SDK 3.5.0.4 in the header's version encoding.
SDK_VERSION_3_5 = 0x03050004
#: SDK 2.1.0.4 (a 2.x version, for Q-format point packets).
SDK_VERSION_2_1 = 0x02010004

#: ``platform`` header values of TI devices.
PLATFORMS = {
    0xA1443: "xWR14xx",
    0xA1642: "xWR16xx",
    0xA1843: "xWR18xx",
    0xA6843: "xWR68xx",
    0xA6443: "xWR64xx",
}

_HEADER = struct.Struct("<8sIIIIIIII")  # 40 bytes
_HEADER_14XX = struct.Struct("<8sIIIIIII")  # 36 bytes, no subFrameNumber
_TL = struct.Struct("<II")
_STATS = struct.Struct("<6I")
_TEMPERATURE = struct.Struct("<iI10h")
_Q_DESCR = struct.Struct("<HH")
_VERSION_LEN_PLATFORM = struct.Struct("<III")  # header bytes 8..20, the same in every variant

_POINT3 = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("velocity", "<f4")])
_SIDE = np.dtype([("snr", "<i2"), ("noise", "<i2")])
_POINT2 = np.dtype(
    [("range_idx", "<u2"), ("doppler_idx", "<i2"), ("peak_val", "<u2"),
     ("x", "<i2"), ("y", "<i2"), ("z", "<i2")]
)

#: 20·log10(2)/512: Q9 log2 magnitude to dB.
_Q9_TO_DB = 20.0 * math.log10(2.0) / 512.0

#: Largest packet accepted by default (a 256x256 uint16 range-Doppler map is 128 KiB).
DEFAULT_MAX_PACKET_BYTES = 4 * 1024 * 1024
_MAX_TLVS = 64
#: Distinct header versions/platforms that ParserStats keeps counts of.
_MAX_KINDS = 16


def _unpack(st: struct.Struct, buf, pos: int = 0, what: str = "field"):
    """``st.unpack_from(buf, pos)`` after checking that the bytes are there.

    The one way this module reads a fixed-size field: every unpack is preceded
    by this bounds check, so a short buffer is a :class:`UartPacketError`
    naming what was cut, never a ``struct.error``.
    """
    if pos < 0 or pos + st.size > len(buf):
        raise UartPacketError(f"{what} needs {st.size} bytes at offset {pos}, "
                              f"only {max(0, len(buf) - pos)} are there")
    return st.unpack_from(buf, pos)


class TLV:
    """TLV type numbers of the SDK 3.x out-of-box demo (``MmwDemo_output_message_type``)."""

    DETECTED_POINTS = 1
    RANGE_PROFILE = 2
    NOISE_PROFILE = 3
    AZIMUTH_STATIC_HEATMAP = 4
    RANGE_DOPPLER_HEATMAP = 5
    STATS = 6
    DETECTED_POINTS_SIDE_INFO = 7
    AZIMUTH_ELEVATION_STATIC_HEATMAP = 8
    TEMPERATURE_STATS = 9


class UartPacketError(HardwareError):
    """A data-port packet is malformed (bad magic word, length or TLV)."""


def sdk_version_tuple(version: int) -> tuple:
    """``(major, minor, bugfix, build)`` of a header ``version`` field."""
    return ((version >> 24) & 0xFF, (version >> 16) & 0xFF, (version >> 8) & 0xFF, version & 0xFF)


def q9_to_db(values) -> np.ndarray:
    """Convert the demo's Q9 log2 magnitudes (range/noise profile, heatmap) to dB, float32."""
    return (np.asarray(values, dtype=np.float32) * np.float32(_Q9_TO_DB)).astype(np.float32)


@dataclass
class ProcessingStats:
    """The stats TLV: on-chip processing times (seconds) and CPU loads (percent)."""

    inter_frame_processing_time_s: float
    transmit_output_time_s: float
    inter_frame_processing_margin_s: float
    inter_chirp_processing_margin_s: float
    active_frame_cpu_load_percent: float
    inter_frame_cpu_load_percent: float

    @classmethod
    def from_bytes(cls, data) -> "ProcessingStats":
        v = _unpack(_STATS, data, 0, "stats TLV")
        return cls(v[0] * 1e-6, v[1] * 1e-6, v[2] * 1e-6, v[3] * 1e-6, float(v[4]), float(v[5]))

    def to_bytes(self) -> bytes:
        return _STATS.pack(
            *(int(round(t * 1e6)) for t in (
                self.inter_frame_processing_time_s, self.transmit_output_time_s,
                self.inter_frame_processing_margin_s, self.inter_chirp_processing_margin_s)),
            int(round(self.active_frame_cpu_load_percent)),
            int(round(self.inter_frame_cpu_load_percent)),
        )

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class TemperatureReport:
    """The temperature TLV (``rlRfTempData_t``): sensor temperatures in °C."""

    valid: bool
    time_ms: int
    rx_c: tuple
    tx_c: tuple
    pm_c: int
    dig_c: tuple

    @classmethod
    def from_bytes(cls, data) -> "TemperatureReport":
        v = _unpack(_TEMPERATURE, data, 0, "temperature TLV")
        return cls(v[0] == 0, v[1], tuple(v[2:6]), tuple(v[6:9]), v[9], tuple(v[10:12]))

    def to_bytes(self) -> bytes:
        return _TEMPERATURE.pack(0 if self.valid else -1, self.time_ms, *self.rx_c, *self.tx_c,
                                 self.pm_c, *self.dig_c)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class UartFrame:
    """One decoded data-port packet.

    Attributes
    ----------
    frame_number : int
        The demo's frame counter (from 1 after power-up in SDK 3.x).
    cloud : fmcw.pointcloud.PointCloud
        The detected points. ``snr_db``/``power_db``/``rcs_db`` are NaN when
        the side-info TLV is absent; ``power_db`` is the detection level
        (SNR + noise, in the demo's uncalibrated dB); ``rcs_dbsm`` is NaN;
        ``range_bin``/``doppler_bin`` come from the config (-1 without one)
        or, for SDK 2.x, from the packet.
    stats : ProcessingStats or None
    temperature : TemperatureReport or None
    range_profile, noise_profile : numpy.ndarray of uint16 or None
        Q9 log2 magnitude per range bin (see :func:`q9_to_db`).
    azimuth_heatmap, azimuth_elevation_heatmap : numpy.ndarray of complex64 or None
        ``(n_range_bins, n_virtual)`` when the range-bin count is known, else 1-D.
    range_doppler_heatmap : numpy.ndarray of uint16 or None
        ``(n_range_bins, n_doppler_bins)`` when known (Doppler bin 0 = zero
        velocity, not shifted), else 1-D.
    peak_value : numpy.ndarray of uint16 or None
        SDK 2.x ``peakVal`` per point.
    unknown_tlvs : dict
        Type -> raw value bytes of TLVs this parser does not decode.
    sources : dict
        Point field (``xyz_m``, ``velocity_mps``, ``snr_db``, ``power_db``,
        ``range_bin``, ``doppler_bin``) -> where its values came from (which
        TLV and scaling, or why they are NaN / -1). Empty without points.
    """

    frame_number: int
    subframe: int
    version: int
    platform: int
    time_cpu_cycles: int
    num_detected_obj: int
    cloud: PointCloud
    packet_bytes: int
    stats: ProcessingStats | None = None
    temperature: TemperatureReport | None = None
    range_profile: np.ndarray | None = None
    noise_profile: np.ndarray | None = None
    azimuth_heatmap: np.ndarray | None = None
    azimuth_elevation_heatmap: np.ndarray | None = None
    range_doppler_heatmap: np.ndarray | None = None
    peak_value: np.ndarray | None = None
    unknown_tlvs: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    sources: dict = field(default_factory=dict)

    @property
    def sdk_version(self) -> tuple:
        return sdk_version_tuple(self.version)

    @property
    def platform_name(self) -> str:
        return PLATFORMS.get(self.platform, hex(self.platform))


@dataclass
class ParserStats:
    """What a :class:`UartParser` has seen and dropped.

    ``bytes_dropped`` counts every byte that did not end in a frame (garbage,
    truncated or corrupt packets, a partial packet at :meth:`UartParser.flush`).
    ``frames_missing`` counts gaps in the frame numbers of good packets (a
    number that goes back, as after a board reset, is counted in
    ``frame_number_resets`` instead). ``versions`` and ``platforms`` count the
    good packets per header ``version`` and ``platform`` value (at most
    :data:`_MAX_KINDS` distinct values are kept).
    """

    bytes_received: int = 0
    bytes_dropped: int = 0
    packets: int = 0
    packets_truncated: int = 0
    packets_corrupt: int = 0
    frames_missing: int = 0
    frame_number_resets: int = 0
    first_frame_number: int | None = None
    last_frame_number: int | None = None
    versions: dict = field(default_factory=dict)
    platforms: dict = field(default_factory=dict)
    errors: list = field(default_factory=list)

    def note(self, message: str) -> None:
        if len(self.errors) >= 100:
            del self.errors[0]
        self.errors.append(message)

    def count_frame(self, frame: "UartFrame") -> None:
        """Book one good packet: frame-number gaps, first/last numbers, version and platform."""
        number = frame.frame_number
        last = self.last_frame_number
        if last is not None:
            if number > last + 1:
                self.frames_missing += number - last - 1
            elif number < last:
                self.frame_number_resets += 1
                self.note(f"frame number went back from {last} to {number} (board reset?)")
        if self.first_frame_number is None:
            self.first_frame_number = number
        self.last_frame_number = number
        self.packets += 1
        for table, key in ((self.versions, frame.version), (self.platforms, frame.platform)):
            if key in table or len(table) < _MAX_KINDS:
                table[key] = table.get(key, 0) + 1

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["errors"] = list(self.errors[-10:])
        return d


# --------------------------------------------------------------------------- parsing


def _cfg_bins(cfg):
    """(n_range_bins, n_doppler_bins) of the TI demo for ``cfg``.

    ``(None, None)`` without a profile, or for an advanced frame (whose
    subframes differ): the caller then cannot size heat maps.
    """
    if cfg is None:
        return None, None
    try:
        n_range = cfg.adc.range_fft_size if cfg.complex_adc else cfg.adc.range_fft_size // 2
        return n_range, cfg.tdm.doppler_fft_size
    except ConfigError:  # advanced frame: no single frame geometry
        return None, None


def _cfg_bin_sizes(cfg):
    """(metres per range bin, m/s per Doppler bin) of the demo's FFTs, or (None, None)."""
    if cfg is None:
        return None, None
    try:
        rbin = cfg.range_bin_m() if hasattr(cfg, "range_bin_m") else cfg.range_resolution_m
        vbin = cfg.velocity_bin_mps() if hasattr(cfg, "velocity_bin_mps") else cfg.velocity_resolution_mps
        return float(rbin), float(vbin)
    except (AttributeError, TypeError, ValueError, FmcwError):
        return None, None


def _bins(values, step):
    """``rint(values / step)`` as int32, -1 where there is no step or the value is not finite."""
    out = np.full(values.shape, -1, np.int32)
    if step:
        with np.errstate(over="ignore", invalid="ignore"):
            q = values.astype(np.float64) / step
        ok = np.isfinite(q) & (np.abs(q) < 2**31 - 1)
        out[ok] = np.rint(q[ok]).astype(np.int32)
    return out


def _header_struct(version: int, platform: int):
    """The 36-byte header (no ``subFrameNumber``) or the 40-byte one.

    xWR14xx demos before SDK 3 and every demo of TLV version 1.0 send 36 bytes
    (TI's Visualizer reads ``subFrameNumber`` only from version 1.1 on, and
    never on xWR14xx); every other demo sends 40.
    """
    major, minor = (version >> 24) & 0xFF, (version >> 16) & 0xFF
    if (platform == 0xA1443 and major < 3) or (major, minor) < (1, 1):
        return _HEADER_14XX
    return _HEADER


def _check_header(buf, pos: int, max_packet_bytes: int):
    """Return (struct, fields) of a plausible header at ``pos``, or a reason string."""
    # version and platform sit at the same place in both header variants
    try:
        version, total_len, platform = _unpack(_VERSION_LEN_PLATFORM, buf, pos + 8, "header")
        hs = _header_struct(version, platform)
        fields = _unpack(hs, buf, pos, f"{hs.size}-byte header")
    except UartPacketError as exc:
        return str(exc)
    num_tlvs = fields[7]
    if total_len < hs.size or total_len > max_packet_bytes:
        return f"packet length {total_len} is outside [{hs.size}, {max_packet_bytes}]"
    if num_tlvs > _MAX_TLVS:
        return f"TLV count {num_tlvs} is outside [0, {_MAX_TLVS}]"
    if total_len < hs.size + num_tlvs * _TL.size:
        return f"packet length {total_len} cannot hold {num_tlvs} TLVs"
    return hs, fields


def _walk_tlvs(buf, start: int, end: int, num_tlvs: int):
    """List of (type, value_start, value_len) or a reason string if inconsistent."""
    items = []
    pos = start
    end = min(end, len(buf))
    for k in range(num_tlvs):
        if pos + _TL.size > end:
            return f"TLV {k + 1} of {num_tlvs} header runs past the packet end"
        tlv_type, length = _unpack(_TL, buf, pos, "TLV header")
        pos += _TL.size
        if length > end - pos:
            return f"TLV {k + 1} (type {tlv_type}) length {length} runs past the packet end by {length - (end - pos)} bytes"
        items.append((tlv_type, pos, length))
        pos += length
    return items


def _tlv_end(items, start: int) -> int:
    return items[-1][1] + items[-1][2] if items else start


def _precheck_tlvs(buf, start: int, end: int, num_tlvs: int, k0: int = 0):
    """Check the TLV headers already received of a packet still arriving.

    Starts at TLV ``k0`` at byte ``start`` (where an earlier call stopped) and
    returns ``(reason or None, k, pos)``: the next TLV not yet checked and
    where it starts, so that a packet arriving in many pieces is walked once.
    """
    pos = start
    avail = len(buf)
    for k in range(k0, num_tlvs):
        if pos + _TL.size > avail:
            return None, k, pos
        tlv_type, length = _unpack(_TL, buf, pos, "TLV header")
        if length > end - pos - _TL.size:
            over = length - (end - pos - _TL.size)
            return f"TLV {k + 1} (type {tlv_type}) length {length} runs past the packet end by {over} bytes", k, pos
        pos += _TL.size + length
    return None, num_tlvs, pos


def parse_packet(data, cfg=None, *, sdk=None, timestamp_s: float = 0.0,
                 max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES) -> UartFrame:
    """Decode one complete packet (starting with the magic word).

    Parameters
    ----------
    data : bytes-like
        The packet; bytes past ``totalPacketLen`` are ignored.
    cfg : fmcw.config.RadarConfig, optional
        Gives the range and Doppler bin counts (heatmap shapes) and the
        resolutions that turn SDK 2.x indices into range and velocity.
    sdk : {None, 2, 3}
        Point format; ``None`` takes it from the header's version field.
    timestamp_s : float
        Stored in the cloud (the host's receive time for live streams).

    Raises
    ------
    UartPacketError
        Wrong magic word, impossible lengths, inconsistent TLVs.
    """
    buf = memoryview(data).cast("B") if not isinstance(data, (bytes, bytearray)) else data
    if len(buf) < _HEADER_14XX.size:
        raise UartPacketError(f"packet of {len(buf)} bytes is shorter than a header ({_HEADER.size} bytes)")
    if bytes(buf[:8]) != MAGIC_WORD:
        raise UartPacketError(f"packet starts with {bytes(buf[:8]).hex(' ')}, not the magic word {MAGIC_WORD.hex(' ')}")
    checked = _check_header(buf, 0, max_packet_bytes)
    if isinstance(checked, str):
        raise UartPacketError(checked)
    hs, fields = checked
    total_len = fields[2]
    if total_len > len(buf):
        raise UartPacketError(f"packet is truncated: header says {total_len} bytes, got {len(buf)}")
    items = _walk_tlvs(buf, hs.size, total_len, fields[7])
    if isinstance(items, str):
        raise UartPacketError(items)
    return _decode(buf, hs, fields, items, cfg, sdk, timestamp_s)


def _decode(buf, hs, fields, items, cfg, sdk, timestamp_s) -> UartFrame:
    _, version, total_len, platform, frame_number, cycles, n_obj, _n_tlvs = fields[:8]
    subframe = fields[8] if hs is _HEADER else 0
    if sdk is None:
        sdk = 3 if (version >> 24) >= 3 else 2
    n_range, n_doppler = _cfg_bins(cfg)
    warnings = []
    points = side = pts2 = None
    out = dict(stats=None, temperature=None, range_profile=None, noise_profile=None,
               azimuth_heatmap=None, azimuth_elevation_heatmap=None, range_doppler_heatmap=None)
    unknown = {}
    raw_heatmaps = {}
    claimed = claimed_tlvs(items)  # TI's people-tracking demos' TLVs: kept raw, decoded by hw.tracker_tlv
    for tlv_type, start, length in items:
        value = buf[start:start + length]
        if tlv_type in claimed:
            unknown[tlv_type] = bytes(value)
        elif tlv_type == TLV.DETECTED_POINTS:
            if sdk >= 3:
                if length % _POINT3.itemsize:
                    raise UartPacketError(f"detected-points TLV length {length} is not a multiple of {_POINT3.itemsize}")
                points = np.frombuffer(bytes(value), _POINT3)
            else:
                if length < _Q_DESCR.size:
                    raise UartPacketError(f"SDK 2.x detected-points TLV length {length} is shorter than its descriptor")
                n, q = _unpack(_Q_DESCR, value, 0, "SDK 2.x points descriptor")
                if _Q_DESCR.size + n * _POINT2.itemsize != length:
                    raise UartPacketError(
                        f"SDK 2.x detected-points TLV holds {n} objects of {_POINT2.itemsize} bytes "
                        f"but is {length} bytes long")
                if q > 15:
                    raise UartPacketError(f"SDK 2.x xyzQFormat = {q} is outside the allowed range [0, 15]")
                pts2 = (np.frombuffer(bytes(value[_Q_DESCR.size:]), _POINT2), q)
        elif tlv_type == TLV.DETECTED_POINTS_SIDE_INFO:
            if length % _SIDE.itemsize:
                raise UartPacketError(f"side-info TLV length {length} is not a multiple of {_SIDE.itemsize}")
            side = np.frombuffer(bytes(value), _SIDE)
        elif tlv_type in (TLV.RANGE_PROFILE, TLV.NOISE_PROFILE):
            if length % 2:
                raise UartPacketError(f"profile TLV (type {tlv_type}) length {length} is odd")
            key = "range_profile" if tlv_type == TLV.RANGE_PROFILE else "noise_profile"
            out[key] = np.frombuffer(bytes(value), "<u2").copy()
        elif tlv_type in (TLV.AZIMUTH_STATIC_HEATMAP, TLV.AZIMUTH_ELEVATION_STATIC_HEATMAP,
                          TLV.RANGE_DOPPLER_HEATMAP):
            raw_heatmaps[tlv_type] = bytes(value)
        elif tlv_type == TLV.STATS:
            if length < _STATS.size:
                raise UartPacketError(f"stats TLV length {length} is shorter than {_STATS.size}")
            out["stats"] = ProcessingStats.from_bytes(value)
        elif tlv_type == TLV.TEMPERATURE_STATS:
            if length < _TEMPERATURE.size:
                raise UartPacketError(f"temperature TLV length {length} is shorter than {_TEMPERATURE.size}")
            out["temperature"] = TemperatureReport.from_bytes(value)
        else:
            unknown[tlv_type] = bytes(value)

    # range-bin count: the config, else a profile in the same packet
    if n_range is None:
        for prof in (out["range_profile"], out["noise_profile"]):
            if prof is not None and prof.size:
                n_range = int(prof.size)
                break
    for tlv_type, raw in raw_heatmaps.items():
        if tlv_type == TLV.RANGE_DOPPLER_HEATMAP:
            if len(raw) % 2:
                raise UartPacketError(f"range-Doppler heatmap TLV length {len(raw)} is odd")
            hm = np.frombuffer(raw, "<u2").copy()
            if n_range and hm.size % n_range == 0:
                cols = hm.size // n_range
                if n_doppler is not None and cols != n_doppler:
                    warnings.append(f"range-Doppler heatmap has {cols} Doppler bins, the config says {n_doppler}")
                hm = hm.reshape(n_range, cols)
            out["range_doppler_heatmap"] = hm
        else:
            if len(raw) % 4:
                raise UartPacketError(f"heatmap TLV (type {tlv_type}) length {len(raw)} is not a multiple of 4")
            iq = np.frombuffer(raw, "<i2").reshape(-1, 2).astype(np.float32)
            hm = (iq[:, 1] + 1j * iq[:, 0]).astype(np.complex64)  # imag first, real second
            if n_range and hm.size % n_range == 0:
                hm = hm.reshape(n_range, hm.size // n_range)
            key = "azimuth_heatmap" if tlv_type == TLV.AZIMUTH_STATIC_HEATMAP else "azimuth_elevation_heatmap"
            out[key] = hm

    peak_value = None
    rres, vres = _cfg_bin_sizes(cfg)
    cfg_name = "the profile (--cfg)"
    sources = {}
    if points is not None:
        n = points.shape[0]
        if n != n_obj:
            warnings.append(f"header says {n_obj} points, the points TLV holds {n}")
        x, y, z, v = (points[k].astype(np.float32) for k in ("x", "y", "z", "velocity"))
        rbin = dbin = None
        sources["xyz_m"] = "TLV 1 float32 x, y, z (SDK 3.x point cloud)"
        sources["velocity_mps"] = "TLV 1 float32 velocity (computed on the chip)"
    elif pts2 is not None:
        arr, q = pts2
        n = arr.shape[0]
        scale = np.float32(1.0 / (1 << q))
        x, y, z = (arr[k].astype(np.float32) * scale for k in ("x", "y", "z"))
        rbin = arr["range_idx"].astype(np.int32)
        dbin = arr["doppler_idx"].astype(np.int32)
        sources["xyz_m"] = f"TLV 1 int16 x, y, z / 2^{q} (xyzQFormat {q} from the packet)"
        sources["range_bin"] = "TLV 1 rangeIdx"
        if (sdk_version_tuple(version)[:2]) < (1, 1):
            # TLV version 1.0 sends dopplerIdx unsigned, FFT order: TI's Visualizer
            # subtracts numDopplerBins above numDopplerBins/2 - 1; later ones send int16
            if n_doppler:
                u = dbin & 0xFFFF
                dbin = np.where(u > n_doppler // 2 - 1, u - n_doppler, u).astype(np.int32)
                sources["doppler_bin"] = f"TLV 1 dopplerIdx, unsigned, wrapped at {n_doppler // 2} bins of the profile"
            else:
                vres = None  # cannot tell negative bins from positive ones without the bin count
                sources["doppler_bin"] = "TLV 1 dopplerIdx as sent (unsigned FFT order; no profile to wrap it)"
        else:
            sources["doppler_bin"] = "TLV 1 dopplerIdx (int16)"
        if vres:
            v = (dbin * np.float32(vres)).astype(np.float32)
            sources["velocity_mps"] = f"TLV 1 dopplerIdx x {vres:.6g} m/s per Doppler bin of {cfg_name}"
        else:
            v = np.full(n, np.nan, np.float32)
            sources["velocity_mps"] = ("NaN: SDK 1.x/2.x packets carry a Doppler index only; "
                                       "the profile (--cfg) is needed for m/s")
        peak_value = arr["peak_val"].copy()
    else:
        n = 0
        x = y = z = v = np.zeros(0, np.float32)
        rbin = dbin = None
        if n_obj:
            warnings.append(f"header says {n_obj} points but there is no points TLV")

    pts = np.zeros(n, POINT_DTYPE)
    if n:
        with np.errstate(over="ignore", invalid="ignore"):  # a corrupt float is inf/NaN, not a warning
            r = np.sqrt(x * x + y * y + z * z)
            elevation = np.arctan2(z, np.sqrt(x * x + y * y))
        pts["x_m"], pts["y_m"], pts["z_m"], pts["velocity_mps"] = x, y, z, v
        pts["range_m"] = r
        pts["azimuth_rad"] = np.arctan2(x, y)
        pts["elevation_rad"] = elevation
        if side is not None and side.shape[0] == n:
            snr = side["snr"].astype(np.float32) * np.float32(0.1)
            noise = side["noise"].astype(np.float32) * np.float32(0.1)
            pts["snr_db"] = snr
            pts["power_db"] = snr + noise
            with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
                pts["rcs_db"] = pts["power_db"] + 20.0 * np.log10(4.0 * np.pi * np.maximum(r, 1e-6) ** 2)
            sources["snr_db"] = "TLV 7 snr x 0.1 dB"
            sources["power_db"] = "TLV 7 (snr + noise) x 0.1 dB (uncalibrated detection level)"
        else:
            if side is not None:
                warnings.append(f"side info has {side.shape[0]} entries for {n} points; ignored")
            pts["snr_db"] = np.nan
            pts["power_db"] = np.nan
            pts["rcs_db"] = np.nan
            sources["snr_db"] = sources["power_db"] = "NaN: no side-info TLV (7) in the packet"
        pts["rcs_dbsm"] = np.nan
        if rbin is None:
            rbin = _bins(r, rres)
            sources["range_bin"] = (f"range / {rres:.6g} m per range bin of {cfg_name}" if rres
                                    else "-1: no profile (--cfg)")
        if dbin is None:
            dbin = _bins(v, vres)
            sources["doppler_bin"] = (f"velocity / {vres:.6g} m/s per Doppler bin of {cfg_name}" if vres
                                      else "-1: no profile (--cfg)")
        pts["range_bin"] = rbin
        pts["doppler_bin"] = dbin
        pts["frame"] = frame_number
        pts["timestamp_s"] = timestamp_s
    cloud = PointCloud(pts, int(frame_number), float(timestamp_s))
    return UartFrame(
        frame_number=int(frame_number), subframe=int(subframe), version=int(version),
        platform=int(platform), time_cpu_cycles=int(cycles), num_detected_obj=int(n_obj),
        cloud=cloud, packet_bytes=int(total_len), peak_value=peak_value,
        unknown_tlvs=unknown, warnings=warnings, sources=sources, **out,
    )


class UartParser:
    """Incremental packet parser that resynchronises after bad input.

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig, optional
        See :func:`parse_packet`.
    sdk : {None, 2, 3}
        Point format; ``None`` reads it from each header.
    max_packet_bytes : int
        Headers announcing a longer packet are treated as corrupt.
    clock : callable, optional
        Returns the timestamp (s) stored in each frame; ``time.time`` by
        default for live data, pass ``None`` for 0.

    Examples
    --------
    >>> p = UartParser(clock=None)
    >>> pkt = build_packet(1, None)
    >>> p.feed(pkt[:10]), len(p.feed(pkt[10:]))
    ([], 1)
    """

    def __init__(self, cfg=None, *, sdk=None, max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES,
                 clock=time.time):
        if sdk not in (None, 2, 3):
            raise ParameterError(f"sdk = {sdk!r} is not one of None, 2, 3")
        if max_packet_bytes < _HEADER.size:
            raise ParameterError(f"max_packet_bytes = {max_packet_bytes} is outside the allowed range [{_HEADER.size}, inf]")
        self.cfg = cfg
        self.sdk = sdk
        self.max_packet_bytes = int(max_packet_bytes)
        self.clock = clock
        self.stats = ParserStats()
        self._buf = bytearray()
        self._last_ident = None
        self._restart_scan()

    def _restart_scan(self) -> None:
        """Forget how far the packet at the buffer's start was examined (it changed)."""
        self._scan_from = 1  # next byte to look for a magic word inside the pending packet
        self._tlv_next = None  # (TLV index, byte) where the pending packet's TLV check goes on

    def _drop(self, n: int, reason: str | None = None) -> None:
        if n <= 0:
            return
        del self._buf[:n]
        self._restart_scan()
        self.stats.bytes_dropped += n
        if reason:
            self.stats.note(reason)

    def feed(self, data) -> list:
        """Add received bytes; return the frames completed by them (possibly none)."""
        self._buf += data
        self.stats.bytes_received += len(data)
        frames = []
        buf = self._buf
        while True:
            start = buf.find(MAGIC_WORD)
            if start < 0:
                # keep a tail that may be the start of a magic word
                keep = len(MAGIC_WORD) - 1
                if len(buf) > keep:
                    self._drop(len(buf) - keep)
                return frames
            if start > 0:
                self._drop(start, f"{start} bytes of garbage before a magic word")
                continue
            if len(buf) < _HEADER.size:
                return frames
            checked = _check_header(buf, 0, self.max_packet_bytes)
            if isinstance(checked, str):
                self.stats.packets_corrupt += 1
                self._drop(self._resync_point(1), f"corrupt header: {checked}")
                continue
            hs, fields = checked
            total_len = fields[2]
            nxt = self._next_packet_start(buf, fields, total_len)
            consume = total_len
            if nxt > 0:
                # a sane header starts inside this packet: this one was cut short;
                # keep it if its TLVs end before the next one
                self.stats.packets_truncated += 1
                items = _walk_tlvs(buf, hs.size, nxt, fields[7])
                consume = nxt
                if isinstance(items, str):
                    self._drop(nxt, f"packet of frame {fields[4]} cut short after {nxt} of {total_len} bytes ({items})")
                    continue
                self.stats.note(f"packet of frame {fields[4]} cut short after {nxt} of {total_len} bytes; "
                                "its TLVs were complete")
            elif len(buf) >= total_len:
                items = _walk_tlvs(buf, hs.size, total_len, fields[7])
                if isinstance(items, str):
                    self.stats.packets_corrupt += 1
                    self._drop(self._resync_point(total_len), f"corrupt packet of frame {fields[4]}: {items}")
                    continue
            else:
                k0, pos0 = self._tlv_next or (0, hs.size)
                early, k, pos = _precheck_tlvs(buf, pos0, total_len, fields[7], k0)
                self._tlv_next = (k, pos)
                if early is not None:
                    self.stats.packets_corrupt += 1
                    self._drop(self._resync_point(total_len), f"corrupt packet of frame {fields[4]}: {early}")
                    continue
                return frames
            try:
                stamp = self.clock() if self.clock is not None else 0.0
                frame = _decode(buf, hs, fields, items, self.cfg, self.sdk, stamp)
            except UartPacketError as exc:
                self.stats.packets_corrupt += 1
                self._drop(self._resync_point(consume), f"corrupt packet of frame {fields[4]}: {exc}")
                continue
            del buf[:consume]
            self._restart_scan()
            frame.packet_bytes = consume
            self._last_ident = (fields[1], fields[3])
            self.stats.count_frame(frame)
            frames.append(frame)

    def _next_packet_start(self, buf, fields, total_len: int) -> int:
        """Where a plausible header starts inside the pending packet, or -1; each byte is looked at once.

        The scan resumes where the last call stopped (``_scan_from``): at the
        first magic word whose header had not fully arrived, or just before
        the end of what had arrived, so that a long packet arriving in many
        chunks costs work linear in its bytes, not quadratic.
        """
        nxt = buf.find(MAGIC_WORD, self._scan_from, total_len)
        while nxt > 0:
            if len(buf) < nxt + _HEADER.size:  # its header has not arrived: look again from here next time
                self._scan_from = nxt
                return -1
            if self._next_header_plausible(buf, nxt, fields):
                return nxt
            nxt = buf.find(MAGIC_WORD, nxt + 1, total_len)
        self._scan_from = max(1, min(len(buf), total_len) - (len(MAGIC_WORD) - 1))
        return -1

    def _resync_point(self, limit: int) -> int:
        """Bytes to drop: up to the next magic word after the start, at most ``limit`` if none."""
        nxt = self._buf.find(MAGIC_WORD, 1)
        if nxt > 0:
            return nxt
        return max(1, min(limit, len(self._buf) - (len(MAGIC_WORD) - 1)))

    def _next_header_plausible(self, buf, pos: int, fields) -> bool:
        """A magic word inside a packet starts a new packet only if a sane header follows.

        The header must be complete, pass the length checks and carry the same
        version and platform as this packet or as the last good one, so that
        the magic word's bytes turning up inside a payload do not cut it.
        """
        if len(buf) < pos + _HEADER.size:
            return False
        checked = _check_header(buf, pos, self.max_packet_bytes)
        if isinstance(checked, str):
            return False
        ident = (checked[1][1], checked[1][3])
        return ident == (fields[1], fields[3]) or ident == self._last_ident

    def flush(self) -> None:
        """Count whatever partial packet is left as dropped (end of stream)."""
        if self._buf:
            self.stats.note(f"{len(self._buf)} bytes of an incomplete packet at the end of the stream")
            self.stats.bytes_dropped += len(self._buf)
            self._buf.clear()
            self._restart_scan()

    @property
    def pending_bytes(self) -> int:
        return len(self._buf)


def parse_bytes(data, cfg=None, *, sdk=None) -> tuple:
    """Parse a whole recording of the data port: ``(frames, ParserStats)``."""
    parser = UartParser(cfg, sdk=sdk, clock=None)
    frames = parser.feed(data)
    parser.flush()
    return frames, parser.stats


#: Bytes read from a recording file at a time (the parser holds at most one
#: packet, ``max_packet_bytes``, plus one chunk).
RECORDING_CHUNK_BYTES = 1 << 16

#: Commands whose presence marks a text as a chirp profile rather than a recording.
_PROFILE_WORDS = (b"profileCfg", b"channelCfg", b"frameCfg", b"chirpCfg", b"sensorStart", b"sensorStop")


def _refuse_profile_text(path, head: bytes) -> None:
    """Refuse a chirp profile given where a recording is expected (judged on its first bytes)."""
    if MAGIC_WORD in head:
        return
    sample = head[:4096]
    try:
        sample.decode("ascii")
    except UnicodeDecodeError:
        return
    if str(path).lower().endswith(".cfg") or any(w in sample for w in _PROFILE_WORDS):
        raise CaptureError(f"recording {path} is a chirp profile (.cfg text), not a data-port recording; "
                           "give the profile with --cfg and the .dat recording as RECORDING")


def read_recording(path, cfg=None, *, sdk=None, parser: UartParser | None = None,
                   chunk_bytes: int = RECORDING_CHUNK_BYTES):
    """Yield the :class:`UartFrame` s of a recording of the data port.

    A recording is what TI's mmWave Demo Visualizer saves (``.dat``) or a raw
    dump of the serial port: packets back to back, usually beginning and
    ending inside one. The file is read in chunks of ``chunk_bytes`` through
    :func:`fmcw.untrusted.open_untrusted` (FIFOs and devices are refused), so
    memory stays bounded whatever its size; everything that is not a whole
    packet is counted in ``parser.stats.bytes_dropped`` (pass ``parser`` to
    read the stats afterwards). Frame timestamps are 0: a recording carries
    no host time.

    Raises
    ------
    fmcw.errors.FmcwError
        Missing file, not a regular file, or a chirp profile given instead.
    """
    from fmcw.untrusted import open_untrusted

    if chunk_bytes < 1:
        raise ParameterError(f"chunk_bytes = {chunk_bytes} is outside the allowed range [1, inf]")
    parser = parser if parser is not None else UartParser(cfg, sdk=sdk, clock=None)
    with open_untrusted(path, what="recording") as fh:
        first = True
        while True:
            try:
                chunk = fh.read(chunk_bytes)
            except OSError as exc:
                raise CaptureError(f"recording {path} cannot be read: {exc.strerror or exc}") from None
            if not chunk:
                break
            if first:
                _refuse_profile_text(path, chunk)
                first = False
            yield from parser.feed(chunk)
    parser.flush()


def version_string(version: int) -> str:
    """``"3.6.0.4"`` for a header ``version`` field."""
    return ".".join(str(v) for v in sdk_version_tuple(version))


@dataclass
class Recording:
    """What :func:`parse_recording` read: the clouds, the parser's stats, where each value came from."""

    path: str
    clouds: list
    stats: ParserStats
    sources: dict
    profile: str | None = None

    @property
    def n_points(self) -> int:
        return int(sum(len(c) for c in self.clouds))

    @property
    def version(self) -> int:
        return max(self.stats.versions, key=self.stats.versions.get)

    @property
    def platform(self) -> int:
        return max(self.stats.platforms, key=self.stats.platforms.get)

    def summary(self) -> dict:
        """The ``fmcw board parse --json`` object (JSON-ready)."""
        s = self.stats
        out = {
            "recording": self.path,
            "n_frames": len(self.clouds),
            "n_points": self.n_points,
            "bytes_dropped": s.bytes_dropped,
            "frames_missing": s.frames_missing,
            "platform": PLATFORMS.get(self.platform, hex(self.platform)),
            "sdk_version": version_string(self.version),
            "first_frame_number": s.first_frame_number,
            "last_frame_number": s.last_frame_number,
            "bytes_read": s.bytes_received,
            "packets_truncated": s.packets_truncated,
            "packets_corrupt": s.packets_corrupt,
            "frame_number_resets": s.frame_number_resets,
            "platform_id": hex(self.platform),
            "profile": self.profile,
            "sources": self.sources,
            "errors": list(s.errors[-10:]),
        }
        if len(s.versions) > 1 or len(s.platforms) > 1:
            out["versions"] = {version_string(k): v for k, v in s.versions.items()}
            out["platforms"] = {PLATFORMS.get(k, hex(k)): v for k, v in s.platforms.items()}
        return out


def parse_recording(path, cfg=None, *, sdk=None, profile: str | None = None,
                    require_velocity: bool = False, chunk_bytes: int = RECORDING_CHUNK_BYTES,
                    max_packet_bytes: int = DEFAULT_MAX_PACKET_BYTES) -> Recording:
    """Read a whole recording of the data port into point clouds (see :func:`read_recording`).

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig, optional
        The profile the recording was made with: SDK 1.x/2.x points need it
        for velocity (m/s from the Doppler index); without it their velocity
        is NaN. No default profile is ever assumed.
    profile : str, optional
        Where ``cfg`` came from, stored in the summary.
    require_velocity : bool
        Refuse, rather than give NaN, when velocities cannot be known.

    Raises
    ------
    fmcw.errors.CaptureError
        No complete packet in the file; velocity required but unknown.
    fmcw.limits.LimitError
        More points or frames than :mod:`fmcw.limits` allows.
    """
    from fmcw.limits import check_limit

    parser = UartParser(cfg, sdk=sdk, clock=None, max_packet_bytes=max_packet_bytes)
    clouds = []
    sources: dict = {}
    n_points = 0
    for frame in read_recording(path, cfg, parser=parser, chunk_bytes=chunk_bytes):
        velocity = frame.sources.get("velocity_mps", "")
        if require_velocity and velocity.startswith("NaN"):
            raise CaptureError(
                f"recording {path}: frame {frame.frame_number} (SDK {version_string(frame.version)}) carries "
                "Doppler indices only: its velocities need the profile it was recorded with (--cfg)")
        n_points += len(frame.cloud)
        check_limit("max_points", n_points, what=f"points of recording {path}")
        check_limit("max_frames", len(clouds) + 1, what=f"frames of recording {path}")
        for key, text in frame.sources.items():
            seen = sources.setdefault(key, [])
            if text not in seen and len(seen) < 8:
                seen.append(text)
        clouds.append(frame.cloud)
    s = parser.stats
    if not clouds:
        reason = f"; {s.errors[-1]}" if s.errors else ""
        raise CaptureError(f"recording {path}: no complete data-port packet in {s.bytes_received} bytes "
                           f"(all {s.bytes_dropped} dropped{reason})")
    return Recording(str(path), clouds, s, sources, profile)


def read_frames(port, cfg=None, *, max_frames=None, timeout_s=None, idle_timeout_s: float = 3.0,
                sdk=None, parser: UartParser | None = None):
    """Yield :class:`UartFrame` s read from a serial-like data port.

    Parameters
    ----------
    port : serial-like
        Has ``read(n)`` (returning ``b""`` after its own timeout) and
        ideally ``in_waiting``; e.g. :class:`serial.Serial`.
    max_frames : int, optional
        Stop after this many frames.
    timeout_s : float, optional
        Stop after this long in total.
    idle_timeout_s : float
        Raise :class:`fmcw.errors.HardwareError` when no complete frame
        arrives for this long.
    parser : UartParser, optional
        To read its :attr:`UartParser.stats` afterwards.
    """
    parser = parser if parser is not None else UartParser(cfg, sdk=sdk)
    current = getattr(port, "timeout", 0.0)
    if current is None or current > 0.5:  # a blocking read could hang: bound it
        try:
            port.timeout = 0.05
        except (AttributeError, ValueError):
            pass
    t0 = time.monotonic()
    last = t0
    count = 0
    name = getattr(port, "port", None) or getattr(port, "name", None) or repr(port)
    while max_frames is None or count < max_frames:
        now = time.monotonic()
        if timeout_s is not None and now - t0 >= timeout_s:
            return
        if now - last > idle_timeout_s:
            raise HardwareError(
                f"no data-port packet from {name} for {idle_timeout_s:g} s "
                f"({parser.stats.bytes_received} bytes received, {parser.stats.bytes_dropped} dropped): "
                "is the sensor started, is this the data port, is the baud rate right?")
        try:
            waiting = getattr(port, "in_waiting", 0) or 0
            data = port.read(max(1, min(waiting, 1 << 16)))
        except port_errors() as exc:
            raise HardwareError(f"reading the data port {name} failed: {exc} (is it still connected?)") from exc
        if not data:
            continue
        for frame in parser.feed(data):
            last = time.monotonic()
            yield frame
            count += 1
            if max_frames is not None and count >= max_frames:
                return


# --------------------------------------------------------------------------- building


def _tlv(tlv_type: int, value: bytes) -> bytes:
    return _TL.pack(tlv_type, len(value)) + value


def build_packet(frame_number: int, cloud: PointCloud | None = None, *, sdk: int = 3,
                 side_info: bool = True, range_profile=None, noise_profile=None,
                 azimuth_heatmap=None, azimuth_elevation_heatmap=None, range_doppler_heatmap=None,
                 stats: ProcessingStats | None = None, temperature: TemperatureReport | None = None,
                 version: int | None = None, platform: int = 0xA1642, time_cpu_cycles: int = 0,
                 subframe: int = 0, xyz_q_format: int = 9, extra_tlvs=()) -> bytes:
    """Write one data-port packet in the demo's format.

    Parameters
    ----------
    frame_number : int
    cloud : PointCloud, optional
        Points; SDK 3.x writes x, y, z, velocity as float32 and, with
        ``side_info``, ``snr_db`` and ``power_db - snr_db`` (noise) in 0.1 dB
        steps. SDK 2.x writes Q-format x, y, z with ``range_bin``,
        ``doppler_bin`` and a ``peakVal`` of ``10**(power_db/10)`` clipped to uint16.
    range_profile, noise_profile : array of uint16, optional
    azimuth_heatmap, azimuth_elevation_heatmap : complex array, optional
        Written as int16 (imag, real) pairs, range-major.
    range_doppler_heatmap : array of uint16, optional
        ``(n_range_bins, n_doppler_bins)``, range-major.
    stats, temperature : optional
    version : int, optional
        Header version; SDK 3.5 or 2.1 by default, after ``sdk``.
    extra_tlvs : iterable of (type, bytes)
        Appended as they are.

    Returns
    -------
    bytes
        Header, TLVs and zero padding to a multiple of 32 bytes.
    """
    if sdk not in (2, 3):
        raise ParameterError(f"sdk = {sdk!r} is not one of 2, 3")
    if version is None:
        version = SDK_VERSION_3_5 if sdk == 3 else SDK_VERSION_2_1
    tlvs = []
    n = 0 if cloud is None else len(cloud)
    if n:
        p = cloud.points
        if sdk == 3:
            arr = np.zeros(n, _POINT3)
            arr["x"], arr["y"], arr["z"], arr["velocity"] = p["x_m"], p["y_m"], p["z_m"], p["velocity_mps"]
            tlvs.append(_tlv(TLV.DETECTED_POINTS, arr.tobytes()))
            if side_info:
                side = np.zeros(n, _SIDE)
                snr = np.nan_to_num(p["snr_db"].astype(np.float64))
                noise = np.nan_to_num(p["power_db"].astype(np.float64)) - snr
                side["snr"] = np.clip(np.rint(snr * 10), -32768, 32767)
                side["noise"] = np.clip(np.rint(noise * 10), -32768, 32767)
                tlvs.append(_tlv(TLV.DETECTED_POINTS_SIDE_INFO, side.tobytes()))
        else:
            if not 0 <= xyz_q_format <= 15:
                raise ParameterError(f"xyz_q_format = {xyz_q_format} is outside the allowed range [0, 15]")
            arr = np.zeros(n, _POINT2)
            s = float(1 << xyz_q_format)
            for src, dst in (("x_m", "x"), ("y_m", "y"), ("z_m", "z")):
                arr[dst] = np.clip(np.rint(p[src].astype(np.float64) * s), -32768, 32767)
            arr["range_idx"] = np.clip(p["range_bin"], 0, 65535)
            arr["doppler_idx"] = np.clip(p["doppler_bin"], -32768, 32767)
            power = np.nan_to_num(p["power_db"].astype(np.float64))
            arr["peak_val"] = np.clip(np.rint(10.0 ** (power / 10.0)), 0, 65535)
            tlvs.append(_tlv(TLV.DETECTED_POINTS, _Q_DESCR.pack(n, xyz_q_format) + arr.tobytes()))
    for tlv_type, prof in ((TLV.RANGE_PROFILE, range_profile), (TLV.NOISE_PROFILE, noise_profile)):
        if prof is not None:
            tlvs.append(_tlv(tlv_type, np.asarray(prof).astype("<u2").tobytes()))
    for tlv_type, hm in ((TLV.AZIMUTH_STATIC_HEATMAP, azimuth_heatmap),
                         (TLV.AZIMUTH_ELEVATION_STATIC_HEATMAP, azimuth_elevation_heatmap)):
        if hm is not None:
            hm = np.asarray(hm).reshape(-1)
            iq = np.empty((hm.size, 2), "<i2")
            iq[:, 0] = np.clip(np.rint(hm.imag), -32768, 32767)
            iq[:, 1] = np.clip(np.rint(hm.real), -32768, 32767)
            tlvs.append(_tlv(tlv_type, iq.tobytes()))
    if range_doppler_heatmap is not None:
        tlvs.append(_tlv(TLV.RANGE_DOPPLER_HEATMAP, np.asarray(range_doppler_heatmap).astype("<u2").tobytes()))
    if stats is not None:
        tlvs.append(_tlv(TLV.STATS, stats.to_bytes()))
    if temperature is not None:
        tlvs.append(_tlv(TLV.TEMPERATURE_STATS, temperature.to_bytes()))
    for tlv_type, value in extra_tlvs:
        tlvs.append(_tlv(int(tlv_type), bytes(value)))
    body = b"".join(tlvs)
    hs = _header_struct(version, platform)
    length = hs.size + len(body)
    total = SEGMENT_BYTES * ((length + SEGMENT_BYTES - 1) // SEGMENT_BYTES)
    values = [MAGIC_WORD, version, total, platform, frame_number & 0xFFFFFFFF,
              time_cpu_cycles & 0xFFFFFFFF, n, len(tlvs)]
    if hs is _HEADER:
        values.append(subframe)
    return hs.pack(*values) + body + bytes(total - length)
