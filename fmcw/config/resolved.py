"""The resolved profile: a chirp profile's declared parts, each computed once at construction.

:func:`resolve` takes the typed commands of the codec (:mod:`.codec`), indexes them (by name, profiles by id,
chirps by index: linear in the commands), checks them against each other and against the device limits, and
builds the parts in SI units, eagerly: :class:`Layout` (channels and the ADC data format), :class:`Tdm` (the
frame's chirp sequence), :class:`Sweep` (the RF chirp and what it resolves), :class:`Adc`, :class:`Timing` and
:class:`Processing`, besides the typed views of the commands themselves (:class:`Profile`, :class:`Frame`, ...).
A profile the board refuses raises its :class:`~fmcw.errors.ConfigError` here, at load. A part that a valid
profile cannot have (the frame parts of an advanced frame, the profile parts of a frame that mixes profiles, the
TDM order of a chirp on several TX) is kept as its refusal (:class:`Refusal`), decided here and raised whenever
the part is read.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..boards import SPEED_OF_LIGHT_MPS
from ..errors import ConfigError
from . import _schema
from .codec import Command
from .devices import get_device

__all__ = [
    "resolve",
    "Resolved",
    "Refusal",
    "PARTS",
    "PART_TYPES",
    "Profile",
    "Chirp",
    "Frame",
    "AdvancedFrame",
    "SubFrame",
    "CfarSettings",
    "PeakGrouping",
    "MultiObjBeamForming",
    "CalibDcRangeSig",
    "AoaFov",
    "Processing",
    "Timing",
    "Adc",
    "Layout",
    "Tdm",
    "Sweep",
]

_TIME_TOL_S = 1e-9  # TI timing fields have a 10 ns LSB
_AVERAGE_MODES = ("CA", "CAGO", "CASO")


# ------------------------------------------------------------------ typed views


@dataclass(frozen=True)
class Profile:
    """A ``profileCfg``, in SI units."""

    profile_id: int
    start_frequency_hz: float
    idle_time_s: float
    adc_start_time_s: float
    ramp_end_time_s: float
    tx_out_power_backoff: int
    tx_phase_shifter: int
    slope_hz_per_s: float
    tx_start_time_s: float
    n_samples: int
    sample_rate_hz: float
    hpf1_code: int
    hpf2_code: int
    rx_gain_code: int

    @classmethod
    def from_command(cls, c: Command) -> "Profile":
        """The profile of a ``profileCfg``, converted by the schema's units."""
        return cls(**c.to_si())

    @property
    def rx_gain_db(self) -> int:
        """RX gain in dB: bits 5..0 of ``rxGain`` (bits 7..6 select the RF gain target)."""
        return self.rx_gain_code & 0x3F

    @property
    def sampling_time_s(self) -> float:
        return self.n_samples / self.sample_rate_hz

    @property
    def adc_end_time_s(self) -> float:
        return self.adc_start_time_s + self.sampling_time_s

    @property
    def bandwidth_hz(self) -> float:
        return self.slope_hz_per_s * self.sampling_time_s

    @property
    def center_frequency_hz(self) -> float:
        return self.start_frequency_hz + self.slope_hz_per_s * (self.adc_start_time_s + 0.5 * self.sampling_time_s)

    @property
    def chirp_period_s(self) -> float:
        return self.idle_time_s + self.ramp_end_time_s


@dataclass(frozen=True)
class Chirp:
    """One chirp index of a ``chirpCfg`` (variations in SI units)."""

    index: int
    profile_id: int
    start_frequency_var_hz: float
    slope_var_hz_per_s: float
    idle_time_var_s: float
    adc_start_time_var_s: float
    tx_mask: int

    @property
    def tx(self) -> tuple:
        """0-based TX antennas this chirp transmits on."""
        return tuple(i for i in range(3) if self.tx_mask >> i & 1)

    @classmethod
    def from_command(cls, c: Command, index: int) -> "Chirp":
        """Chirp ``index`` of a ``chirpCfg`` (which covers startIdx..endIdx), converted by the schema's units."""
        si = c.to_si()
        del si["start_index"], si["end_index"]
        return cls(index, **si)


@dataclass(frozen=True)
class Frame:
    """A ``frameCfg``."""

    chirp_start: int
    chirp_end: int
    n_loops: int
    n_frames: int
    period_s: float
    trigger_select: int
    trigger_delay_s: float

    @classmethod
    def from_command(cls, c: Command) -> "Frame":
        """From its command, converted by the schema's units."""
        return cls(**c.to_si())


@dataclass(frozen=True)
class AdvancedFrame:
    """An ``advFrameCfg``."""

    n_subframes: int
    force_profile: int
    n_frames: int
    trigger_select: int
    trigger_delay_s: float

    @classmethod
    def from_command(cls, c: Command) -> "AdvancedFrame":
        """From its command, converted by the schema's units."""
        return cls(**c.to_si())


@dataclass(frozen=True)
class SubFrame:
    """A ``subFrameCfg``."""

    index: int
    force_profile_index: int
    chirp_start: int
    n_chirps: int
    n_loops: int
    burst_period_s: float
    chirp_start_offset: int
    n_bursts: int
    n_bursts_in_loops: int
    period_s: float

    @classmethod
    def from_command(cls, c: Command) -> "SubFrame":
        """From its command, converted by the schema's units."""
        return cls(**c.to_si())


@dataclass(frozen=True)
class CfarSettings:
    """One ``cfarCfg`` (one direction).

    ``threshold_db`` is in dB for every dialect: SDK 3.x writes dB; the
    linear SDK 1.x/2.x ``thresholdScale`` is converted with TI's formula
    (``threshold_raw`` keeps the written value, ``dialect`` the syntax).
    ``peak_grouping`` comes from the SDK 3.x field, or from the separate
    SDK 1.x/2.x ``peakGrouping`` command (False when that is absent).
    """

    direction: str  # "range" or "doppler"
    average_mode: str  # "CA", "CAGO", "CASO"
    window_cells: int
    guard_cells: int
    divide_shift: int
    cyclic: bool
    threshold_db: float
    threshold_raw: float
    peak_grouping: bool
    dialect: str
    subframe: int | None = None


@dataclass(frozen=True)
class PeakGrouping:
    """Peak grouping: the SDK 1.x/2.x ``peakGrouping`` command or the SDK 3.x cfarCfg fields.

    ``scheme`` (1 detection-matrix based, 2 CFAR-peak based) and the range
    index limits exist only in the SDK 1.x/2.x command (``None`` otherwise).
    """

    range_enabled: bool
    doppler_enabled: bool
    scheme: int | None = None
    start_range_index: int | None = None
    end_range_index: int | None = None


@dataclass(frozen=True)
class MultiObjBeamForming:
    enabled: bool
    threshold: float


@dataclass(frozen=True)
class CalibDcRangeSig:
    enabled: bool
    negative_bin_index: int
    positive_bin_index: int
    n_average: int


@dataclass(frozen=True)
class AoaFov:
    """Angle-of-arrival field of view, degrees."""

    min_azimuth_deg: float
    max_azimuth_deg: float
    min_elevation_deg: float
    max_elevation_deg: float


@dataclass(frozen=True)
class Layout:
    """The channels and the ADC data format as one typed part (``cfg.layout``): what every frame of the profile
    shares, so an advanced frame has it too (channelCfg, adcCfg, adcbufCfg, lowPower, lvdsStreamCfg)."""

    tx_enabled: tuple  # 0-based TX antennas enabled by channelCfg
    rx_channels: tuple  # 0-based enabled RX channels
    n_rx: int
    complex_adc: bool  # complex (I and Q) ADC data: adcbufCfg adcOutputFmt 0
    adc_output_format: str  # adcCfg: "real", "complex1x" or "complex2x"
    adc_bits: int
    iq_swap: bool  # Q before I in the data: adcbufCfg SampleSwap 1
    channel_interleave: bool  # interleaved RX channels: adcbufCfg ChanInterleave 0
    bytes_per_sample: int  # one sample of one RX in the DCA1000 stream: 4 complex, 2 real
    low_power_adc: bool
    lvds_stream: dict | None  # lvdsStreamCfg: {"header", "data_format", "software"}, None without one


@dataclass(frozen=True)
class Tdm:
    """The plain frame's chirp sequence as one typed part (``cfg.tdm``): TDM slots (the chirps of one loop) and
    their TX masks, loops, virtual channels, the frame period and the time spent chirping. Defined for a frame
    that mixes profiles too; an advanced frame has it per subframe (``cfg.subframe(k).tdm``)."""

    n_tx: int  # TDM slots: chirpEndIdx - chirpStartIdx + 1
    tx_masks: tuple  # TX bit mask (bit 0 = TX1) of each slot
    n_virtual: int  # n_tx x n_rx
    n_loops: int
    chirps_per_frame: int
    doppler_fft_size: int  # the TI demos' Doppler-FFT length: the next power of two >= n_loops
    frame_period_s: float
    frame_rate_hz: float
    active_frame_time_s: float  # sum over the frame's chirps of idle + ramp end (TI's "Frame time (total)")
    duty_cycle: float  # active frame time / frame period


@dataclass(frozen=True)
class Sweep:
    """The frame's RF chirp and what it resolves as one typed part (``cfg.sweep``), from the one profile the
    frame's chirps use (SI units)."""

    start_frequency_hz: float
    slope_hz_per_s: float
    sampling_time_s: float  # N / Fs
    bandwidth_hz: float  # sampled: slope x N / Fs
    ramp_bandwidth_hz: float  # whole sweep: slope x rampEndTime (TI's "Total BW")
    center_frequency_hz: float  # start + slope x (adcStartTime + N / (2 Fs))
    wavelength_m: float  # at the centre frequency
    rx_gain_db: int
    tx_out_power_backoff: int  # profileCfg txOutPower (TI's backoff code)
    chirp_period_s: float  # idle + ramp end
    range_resolution_m: float  # c / (2 B)
    max_range_m: float  # Fs c / (2 S) complex, half of that real
    max_velocity_mps: float  # lambda / (4 n_tx Tc)
    velocity_resolution_mps: float  # lambda / (2 n_loops n_tx Tc)
    ramp_frame_time_s: float  # chirps per frame x ramp end (TI's "Frame time (active)")


@dataclass(frozen=True)
class Timing:
    """The frame's timing as one typed part (``cfg.timing``): loops, TDM slots and their order, chirp and frame
    periods, the chirp's own times (SI units). A profile whose frame has no single timing (an advanced frame)
    raises its :class:`~fmcw.errors.ConfigError` when ``cfg.timing`` is read; ``cfg.subframe(k).timing`` has it."""

    n_loops: int
    n_tx: int
    tx_order: tuple
    chirps_per_frame: int
    n_frames: int
    chirp_period_s: float
    frame_period_s: float
    idle_time_s: float
    adc_start_time_s: float
    ramp_end_time_s: float
    tx_start_time_s: float


@dataclass(frozen=True)
class Adc:
    """The ADC data of the frame as one typed part (``cfg.adc``): samples and rate, receivers, complex or real,
    bits, I/Q swap, bytes per sample, per chirp and per frame, and the TI demos' range-FFT length. An advanced
    frame has it per subframe (``cfg.subframe(k).adc``)."""

    n_samples: int
    sample_rate_hz: float
    n_rx: int
    rx_channels: tuple
    complex_adc: bool
    adc_bits: int
    iq_swap: bool
    bytes_per_sample: int
    range_fft_size: int  # the next power of two >= n_samples
    chirp_bytes: int  # one chirp, all enabled RX, in the DCA1000 stream
    frame_bytes: int  # one frame in the DCA1000 stream


@dataclass(frozen=True)
class Processing:
    """The profile's processing commands as one typed part (``cfg.processing``), resolved once.

    What :class:`fmcw.chain.Chain` and :mod:`fmcw.provenance` read instead of the commands: CFAR per
    direction and which direction the first cfarCfg runs along, peak grouping, multi-object beamforming,
    clutter removal, calibDcRangeSig, extendedMaxVelocity, compRangeBiasAndRxChanPhase and the fields of
    view. ``None`` where the profile has no such command. ``threshold_family`` is the chip family whose
    SDK 1.x/2.x CFAR threshold formula applies: the device when given; else ``"xwr14xx"`` for an SDK 1.x
    profile with 3 TX enabled (the xWR16xx has 2 TX), else ``"xwr16xx"``.
    """

    cfar_range: CfarSettings | None
    cfar_doppler: CfarSettings | None
    cfar_first: str  # "range" or "doppler": the direction of the profile's first cfarCfg ("range" without one)
    peak_grouping: PeakGrouping | None
    multi_obj_beamforming: MultiObjBeamForming | None
    clutter_removal: bool | None
    calib_dc_range_sig: CalibDcRangeSig | None
    extended_max_velocity: bool | None
    range_bias_m: float | None
    rx_phase_comp: np.ndarray | None  # per virtual channel of this frame, complex128 (n_virtual,)
    cfar_fov_range_m: tuple | None
    cfar_fov_velocity_mps: tuple | None
    aoa_fov: AoaFov | None
    threshold_family: str


class _NoSuchPart(ConfigError):
    """Raised while building a part that this valid profile cannot have; :func:`resolve` keeps it as a
    :class:`Refusal`. Every other error while building propagates: the profile fails when it is loaded."""


class Refusal:
    """Why a valid profile has no such part (an advanced frame's frame parts, ...): decided at construction,
    raised as a fresh :class:`~fmcw.errors.ConfigError` each time the part is read."""

    __slots__ = ("message", "source", "line", "command", "field")

    def __init__(self, exc: ConfigError):
        self.message, self.source, self.line = exc.message, exc.source, exc.line
        self.command, self.field = exc.command, exc.field

    def error(self) -> ConfigError:
        return ConfigError(self.message, source=self.source, line=self.line, command=self.command,
                           field=self.field)

    def __eq__(self, other):
        return isinstance(other, Refusal) and self.error().args == other.error().args

    def __repr__(self):
        return f"Refusal({str(self.error())!r})"


#: The declared parts of a :class:`~fmcw.config.RadarConfig` and their types, each an attribute of it and a
#: field of :class:`Resolved`: a frozen dataclass (or a :class:`Refusal`).
PART_TYPES = {"layout": Layout, "tdm": Tdm, "profile": Profile, "sweep": Sweep, "adc": Adc, "timing": Timing,
              "processing": Processing}
PARTS = tuple(PART_TYPES)


@dataclass(frozen=True)
class Resolved:
    """Everything :func:`resolve` derives from a profile, once; :class:`~fmcw.config.RadarConfig` holds it."""

    is_advanced: bool
    profiles: dict  # {profile_id: Profile}
    chirps: dict  # {chirp_index: Chirp}
    frame: Frame | None
    advanced_frame: AdvancedFrame | None
    subframes: tuple  # SubFrame by index
    n_frames: int  # frames to send, 0 until sensorStop (the advanced frame's for one)
    sdk_dialect: str | None  # "1.x", "2.x" or "3.x" judged from the processing commands, None if unclear
    unknown_commands: tuple  # commands this package does not know, kept verbatim
    layout: Layout
    tdm: Tdm | Refusal
    profile: Profile | Refusal  # the one profile the frame's chirps use
    sweep: Sweep | Refusal
    adc: Adc | Refusal
    timing: Timing | Refusal
    processing: Processing | Refusal
    notes: tuple  # warnings found while resolving (repeated commands, silent chirps)


# --------------------------------------------------------------------- resolver

_CHIRP_FIELDS = ("profile_id", "start_frequency_var_hz", "slope_var_hz_per_s", "idle_time_var_s",
                 "adc_start_time_var_s", "tx_mask")


def resolve(commands, source, device) -> Resolved:
    """Index and validate ``commands`` (board order, no sequencing markers) and build every part, once.

    Parameters
    ----------
    commands : tuple of Command
    source : str
        Where they came from (for messages).
    device : str or None
        Chip family key whose limits are checked (``None``: the loosest).

    Raises
    ------
    ConfigError
        For a profile a board refuses, naming the source, line, command and field.
    """
    ix = _Index(commands, source, device)
    layout = _layout(ix)
    tdm = _part(_tdm, ix, layout)
    profile = _part(_profile, ix)
    sweep = _part(_sweep, ix, layout, tdm, profile)
    adc = _part(_adc, ix, layout, tdm, profile)
    timing = _part(_timing, ix, tdm, profile, sweep)
    processing = _part(lambda: _processing(ix, layout, tdm))  # an advanced frame may have it: tdm may be refused
    advanced_frame = _built(AdvancedFrame, ix._last("advFrameCfg"))
    frame = _built(Frame, ix._last("frameCfg"))
    return Resolved(
        is_advanced=ix.advanced,
        profiles={k: v[0] for k, v in sorted(ix.profiles.items())},
        chirps={k: v[0] for k, v in sorted(ix.chirps.items())},
        frame=frame, advanced_frame=advanced_frame,
        subframes=tuple(v[0] for k, v in sorted(ix.subframes.items())),
        n_frames=advanced_frame.n_frames if ix.advanced else frame.n_frames,
        sdk_dialect=_sdk_dialect(ix),
        unknown_commands=tuple(c for c in ix.commands if not c.known),
        layout=layout, tdm=tdm, profile=profile, sweep=sweep, adc=adc, timing=timing, processing=processing,
        notes=tuple(ix.notes))


def _part(build, *needs):
    """``build(*needs)``, or the refusal of a part it needs or of its own (an advanced frame, mixed profiles)."""
    for need in needs:
        if isinstance(need, Refusal):
            return need
    try:
        return build(*needs)
    except _NoSuchPart as exc:
        return Refusal(exc)


def _built(view, c):
    return None if c is None else view.from_command(c)


def _layout(ix) -> Layout:
    channel, adc, adcbuf = ix._last("channelCfg"), ix._last("adcCfg"), ix._last("adcbufCfg")
    rx_mask, tx_mask = int(channel["rxChannelEn"]), int(channel["txChannelEn"])
    rx = tuple(i for i in range(4) if rx_mask >> i & 1)
    complex_adc = int(adcbuf["adcOutputFmt"]) == 0
    low = ix._last("lowPower")
    lvds = ix._last_applicable("lvdsStreamCfg")
    return Layout(
        tx_enabled=tuple(i for i in range(3) if tx_mask >> i & 1), rx_channels=rx, n_rx=len(rx),
        complex_adc=complex_adc, adc_output_format=("real", "complex1x", "complex2x")[int(adc["adcOutputFmt"])],
        adc_bits=(12, 14, 16)[int(adc["numADCBits"])], iq_swap=int(adcbuf["SampleSwap"]) == 1,
        channel_interleave=int(adcbuf["ChanInterleave"]) == 0, bytes_per_sample=4 if complex_adc else 2,
        low_power_adc=low is not None and int(low["adcMode"]) == 1,
        lvds_stream=None if lvds is None else {"header": bool(lvds["enableHeader"]),
                                               "data_format": int(lvds["dataFmt"]), "software": bool(lvds["enableSW"])})


def _tdm(ix, layout) -> Tdm:
    chirps = ix.frame_chirps()
    f = ix.frame
    n_tx, n_loops = len(chirps), f.n_loops
    active = f.n_loops * sum(ix.chirp_time_s(k) for k in range(f.chirp_start, f.chirp_end + 1))
    return Tdm(n_tx=n_tx, tx_masks=tuple(ch.tx_mask for ch in chirps), n_virtual=n_tx * layout.n_rx,
               n_loops=n_loops, chirps_per_frame=n_tx * n_loops, doppler_fft_size=_pow2_at_least(n_loops),
               frame_period_s=f.period_s, frame_rate_hz=1.0 / f.period_s, active_frame_time_s=active,
               duty_cycle=active / f.period_s)


def _profile(ix) -> Profile:
    ids = sorted({ch.profile_id for ch in ix.frame_chirps()})
    if len(ids) != 1:
        raise _NoSuchPart(f"the frame's chirps use profiles {ids}; derived quantities need one profile",
                           source=ix.source, command="frameCfg")
    return ix.profiles[ids[0]][0]


def _sweep(ix, layout, tdm, p) -> Sweep:
    wavelength = SPEED_OF_LIGHT_MPS / p.center_frequency_hz
    full_range = p.sample_rate_hz * SPEED_OF_LIGHT_MPS / (2.0 * abs(p.slope_hz_per_s))
    return Sweep(
        start_frequency_hz=p.start_frequency_hz, slope_hz_per_s=p.slope_hz_per_s, sampling_time_s=p.sampling_time_s,
        bandwidth_hz=p.bandwidth_hz, ramp_bandwidth_hz=p.slope_hz_per_s * p.ramp_end_time_s,
        center_frequency_hz=p.center_frequency_hz, wavelength_m=wavelength, rx_gain_db=p.rx_gain_db,
        tx_out_power_backoff=p.tx_out_power_backoff, chirp_period_s=p.chirp_period_s,
        range_resolution_m=SPEED_OF_LIGHT_MPS / (2.0 * abs(p.bandwidth_hz)),
        max_range_m=full_range if layout.complex_adc else 0.5 * full_range,
        max_velocity_mps=wavelength / (4.0 * tdm.n_tx * p.chirp_period_s),
        velocity_resolution_mps=wavelength / (2.0 * tdm.n_loops * tdm.n_tx * p.chirp_period_s),
        ramp_frame_time_s=tdm.chirps_per_frame * p.ramp_end_time_s)


def _adc(ix, layout, tdm, p) -> Adc:
    chirp_bytes = layout.n_rx * p.n_samples * layout.bytes_per_sample
    return Adc(n_samples=p.n_samples, sample_rate_hz=p.sample_rate_hz, n_rx=layout.n_rx,
               rx_channels=layout.rx_channels, complex_adc=layout.complex_adc, adc_bits=layout.adc_bits,
               iq_swap=layout.iq_swap, bytes_per_sample=layout.bytes_per_sample,
               range_fft_size=_pow2_at_least(p.n_samples), chirp_bytes=chirp_bytes,
               frame_bytes=tdm.chirps_per_frame * chirp_bytes)


def _timing(ix, tdm, p, sweep) -> Timing:
    order = []
    for ch in ix.frame_chirps():
        if len(ch.tx) != 1:
            raise _NoSuchPart(
                f"chirp {ch.index} transmits on TX mask {ch.tx_mask}; a TDM order needs exactly one TX "
                "per chirp", source=ix.source, command="chirpCfg", field="txEnable")
        order.append(ch.tx[0])
    return Timing(n_loops=tdm.n_loops, n_tx=tdm.n_tx, tx_order=tuple(order), chirps_per_frame=tdm.chirps_per_frame,
                  n_frames=ix.frame.n_frames, chirp_period_s=sweep.chirp_period_s,
                  frame_period_s=tdm.frame_period_s, idle_time_s=p.idle_time_s,
                  adc_start_time_s=p.adc_start_time_s, ramp_end_time_s=p.ramp_end_time_s,
                  tx_start_time_s=p.tx_start_time_s)


def _pow2_at_least(n) -> int:
    return 1 << max(0, int(n - 1).bit_length())


def _sdk_dialect(ix):
    cfar = ix._all("cfarCfg")
    if cfar:
        return cfar[-1].dialect
    if any(c.name in ("aoaFovCfg", "cfarFovCfg", "advFrameCfg") for c in ix.commands):
        return "3.x"
    if any(c.dialect == "2.x" for c in ix.commands):
        return "2.x"
    if any(c.dialect == "1.x" for c in ix.commands):
        return "1.x"
    return None


def _threshold_family(ix, layout):
    if ix.device is not None:
        return ix.device
    if _sdk_dialect(ix) == "1.x" and len(layout.tx_enabled) == 3:
        return "xwr14xx"
    return "xwr16xx"


def _processing(ix, layout, tdm) -> Processing:
    """The processing commands that apply to the plain frame; ``tdm`` may be a refusal (an advanced frame):
    then an SDK 1.x/2.x CFAR threshold (per virtual channel) refuses the part, and there is no per-channel
    compensation."""
    family = _threshold_family(ix, layout)

    def threshold_db(c):
        raw = float(c["thresholdScale"])
        if c.dialect == "3.x":
            return raw
        # TI mmWave SDK user guide, cfarCfg thresholdScale: the detection matrix is
        # log2 magnitude; xWR14xx: Tcli = 512 x TdB / 6 (Q9); xWR16xx and later:
        # Tcli = 256 x numVirtualAntennas x TdB / 6 (Q8, summed over virtual antennas).
        if family == "xwr14xx":
            return raw * 6.0 / 512.0
        if isinstance(tdm, Refusal):
            raise _NoSuchPart(tdm.message, source=tdm.source, line=tdm.line, command=tdm.command, field=tdm.field)
        return raw * 6.0 / (256.0 * tdm.n_virtual)

    pg_c = ix._last_applicable("peakGrouping")

    def cfar(direction):
        found = [c for c in ix._applicable("cfarCfg") if int(c["procDirection"]) == direction]
        if not found:
            return None
        c = found[-1]
        if c.dialect == "3.x":
            grouping = bool(c["peakGroupingEn"])
        else:
            key = "rangeDimEn" if direction == 0 else "dopplerDimEn"
            grouping = bool(pg_c[key]) if pg_c is not None else False
        return CfarSettings(direction=("range", "doppler")[direction],
                            average_mode=_AVERAGE_MODES[int(c["averageMode"])], window_cells=int(c["winLen"]),
                            guard_cells=int(c["guardLen"]),
                            divide_shift=int(c["noiseDiv"]), cyclic=bool(c["cyclicMode"]),
                            threshold_db=threshold_db(c), threshold_raw=float(c["thresholdScale"]),
                            peak_grouping=grouping, dialect=c.dialect, subframe=c.subframe)

    cfar_range, cfar_doppler = cfar(0), cfar(1)
    if pg_c is not None:
        grouping = PeakGrouping(bool(pg_c["rangeDimEn"]), bool(pg_c["dopplerDimEn"]), int(pg_c["groupingMode"]),
                                int(pg_c["startRangeIdx"]), int(pg_c["endRangeIdx"]))
    elif cfar_range is None and cfar_doppler is None:
        grouping = None
    else:
        grouping = PeakGrouping(bool(cfar_range and cfar_range.peak_grouping),
                                bool(cfar_doppler and cfar_doppler.peak_grouping))

    def enabled(name):
        c = ix._last_applicable(name)
        return None if c is None else bool(c["enabled"])

    def fov(direction):
        found = [c for c in ix._applicable("cfarFovCfg") if int(c["procDirection"]) == direction]
        return None if not found else (float(found[-1]["min"]), float(found[-1]["max"]))

    mob = ix._last_applicable("multiObjBeamForming")
    dc = ix._last_applicable("calibDcRangeSig")
    aoa = ix._last_applicable("aoaFovCfg")
    comp_c = ix._last("compRangeBiasAndRxChanPhase")
    comp = None
    if comp_c is not None and not isinstance(tdm, Refusal):
        values = np.asarray(comp_c.args[comp_c.syntax.repeat_from:], dtype=np.float64)
        values = values[0::2] + 1j * values[1::2]
        # the SDK applies coefficient slot * n_rx + rx to TDM slot `slot` and RX `rx`: the first n_virtual
        if values.size >= tdm.n_virtual:
            comp = _frozen(values[: tdm.n_virtual].copy())
    first = ix._applicable("cfarCfg")
    return Processing(
        cfar_range=cfar_range, cfar_doppler=cfar_doppler,
        cfar_first="doppler" if first and int(first[0]["procDirection"]) == 1 else "range",
        peak_grouping=grouping,
        multi_obj_beamforming=None if mob is None else MultiObjBeamForming(bool(mob["enabled"]),
                                                                           float(mob["threshold"])),
        clutter_removal=enabled("clutterRemoval"),
        calib_dc_range_sig=None if dc is None else CalibDcRangeSig(bool(dc["enabled"]), int(dc["negativeBinIdx"]),
                                                                   int(dc["positiveBinIdx"]), int(dc["numAvg"])),
        extended_max_velocity=enabled("extendedMaxVelocity"),
        range_bias_m=None if comp_c is None else comp_c.si("rangeBias"),
        rx_phase_comp=comp, cfar_fov_range_m=fov(0), cfar_fov_velocity_mps=fov(1),
        aoa_fov=None if aoa is None else AoaFov(float(aoa["minAzimuthDeg"]), float(aoa["maxAzimuthDeg"]),
                                                float(aoa["minElevationDeg"]), float(aoa["maxElevationDeg"])),
        threshold_family=family)


class _Index:
    """A profile's commands indexed (by name, profiles by id, chirps by index) and validated, for :func:`resolve`.
    ``notes`` collects warnings (repeated commands, silent chirps)."""

    def __init__(self, commands, source, device):
        self.commands = tuple(commands)
        self.source = source
        self.device = device
        self.notes = []
        self._index()
        self._validate()

    # --------------------------------------------------------------- indexing

    def _all(self, name):
        return self._by_name.get(name, [])

    def _last(self, name):
        found = self._by_name.get(name)
        return found[-1] if found else None

    def _error(self, message, c=None, field=None):
        return ConfigError(message, source=self.source, line=None if c is None else c.line,
                           command=None if c is None else c.name, field=field)

    def _note(self, message):
        self.notes.append(f"{self.source}: {message}")

    def _index(self):
        """Index the commands by name, the profiles by id and the chirps by index (linear in the commands)."""
        self._by_name = {}
        for c in self.commands:
            self._by_name.setdefault(c.name, []).append(c)
        for name in ("dfeDataOutputMode", "channelCfg", "adcCfg", "adcbufCfg", "frameCfg", "advFrameCfg", "lowPower"):
            found = self._all(name)
            if len(found) > 1:
                self._note(f"{name} is given {len(found)} times; the last one (line {found[-1].line}) counts")
        self.profiles = {}
        again = []
        for c in self._all("profileCfg"):
            p = Profile.from_command(c)
            if p.profile_id in self.profiles:
                again.append(c)
            self.profiles[p.profile_id] = (p, c)
        if again:
            self._note(f"profileCfg redefined {len(again)} times, {_lines(again)}; the last definition of each "
                       "profile counts")
        # Chirp indices are bounded (0..511, checked per command): one slot per index, filled by
        # slice, so that a line covering 512 chirps costs a few C-level steps, not 512 objects.
        n_max = _schema.MAX_CHIRPS
        owner = [-1] * n_max  # last chirpCfg defining each index; filled by slice, one C-level step per line
        defined, ones = bytearray(n_max), b"\x01" * n_max  # memchr, not 512 comparisons, per line
        starts = [0] * (n_max + 1)  # difference array of how many lines define each index
        chirp_cs = self._all("chirpCfg")
        again = []
        for i, c in enumerate(chirp_cs):
            start, end = int(c["startIdx"]), int(c["endIdx"])
            if end < start:
                raise self._error(f"endIdx = {end} is before startIdx = {start}; allowed: endIdx >= startIdx",
                                  c, "endIdx")
            n = end + 1 - start
            if defined.find(1, start, end + 1) >= 0:
                again.append(c)
            defined[start:end + 1] = ones[:n]
            owner[start:end + 1] = [i] * n
            starts[start] += 1
            starts[end + 1] -= 1
        if again:
            redefined, times = [], 0
            for k in range(n_max):
                times += starts[k]
                if times > 1:
                    redefined.append(k)
            self._note(f"chirpCfg redefined {len(again)} times, {_lines(again)} (chirps {_ranges(redefined)}); "
                       "the last definition of each chirp counts")
        self.chirps = {}
        made = {}  # one Chirp per line and index, converted once per line
        for k, i in enumerate(owner):
            if i < 0:
                continue
            c = chirp_cs[i]
            if i not in made:
                made[i] = Chirp.from_command(c, k)
            first = made[i]
            chirp = first if first.index == k else Chirp(k, *(getattr(first, f) for f in _CHIRP_FIELDS))
            self.chirps[k] = (chirp, c)
        self.subframes = {}
        for c in self._all("subFrameCfg"):
            s = SubFrame.from_command(c)
            self.subframes[s.index] = (s, c)

    # ------------------------------------------------------------- validation

    def _require(self, name):
        c = self._last(name)
        if c is None:
            raise ConfigError(f"the profile has no {name} command; a board needs one", source=self.source,
                              command=name)
        return c

    def _validate(self):
        channel = self._require("channelCfg")
        adc = self._require("adcCfg")
        adcbuf = self._require("adcbufCfg")
        if not self.profiles:
            self._require("profileCfg")
        if not self.chirps:
            self._require("chirpCfg")
        frame_c, adv_c = self._last("frameCfg"), self._last("advFrameCfg")
        if frame_c is None and adv_c is None:
            raise ConfigError("the profile has neither frameCfg nor advFrameCfg; a board needs one",
                              source=self.source, command="frameCfg")
        dfe = self._last("dfeDataOutputMode")
        if dfe is not None:
            mode = int(dfe["modeType"])
            if mode == 3 and adv_c is None:
                raise self._error("modeType = 3 (advanced frame) but there is no advFrameCfg; "
                                  "allowed: 1 with frameCfg, 3 with advFrameCfg", dfe, "modeType")
            if mode == 1 and frame_c is None:
                raise self._error("modeType = 1 (frame) but there is no frameCfg; "
                                  "allowed: 1 with frameCfg, 3 with advFrameCfg", dfe, "modeType")
            if mode == 2:
                raise self._error("modeType = 2 (continuous mode) is not supported; allowed: 1 or 3", dfe, "modeType")
        advanced = adv_c is not None and (dfe is None or int(dfe["modeType"]) == 3)
        self.advanced = advanced

        # ADC format: adcCfg and adcbufCfg must agree
        adc_fmt = int(adc["adcOutputFmt"])
        buf_complex = int(adcbuf["adcOutputFmt"]) == 0
        if (adc_fmt != 0) != buf_complex:
            raise self._error(
                f"adcOutputFmt = {int(adcbuf['adcOutputFmt'])} ({'complex' if buf_complex else 'real'}) disagrees "
                f"with adcCfg adcOutputFmt = {adc_fmt} ({'real' if adc_fmt == 0 else 'complex'}); "
                "allowed: adcbufCfg 0 with adcCfg 1 or 2, adcbufCfg 1 with adcCfg 0", adcbuf, "adcOutputFmt")

        tx_enabled = int(channel["txChannelEn"])
        rx_enabled = int(channel["rxChannelEn"])
        for k, (chirp, c) in self.chirps.items():
            if chirp.tx_mask & ~tx_enabled:
                raise self._error(
                    f"txEnable = {chirp.tx_mask} (chirp {k}) uses TX not enabled by channelCfg txChannelEn = "
                    f"{tx_enabled}; allowed: a subset of {tx_enabled}", c, "txEnable")

        limits = get_device(self.device)
        low_power = self._last("lowPower") is not None and int(self._last("lowPower")["adcMode"]) == 1
        n_rx = bin(rx_enabled).count("1")
        for pid, (p, c) in self.profiles.items():
            self._validate_profile(p, c, limits, low_power, adc_fmt, n_rx)

        if advanced:
            self._validate_advanced(adv_c)
        else:
            self._validate_frame(frame_c)

        bpm = [c for c in self._all("bpmCfg") if int(c["enabled"]) == 1]
        for c in bpm:
            for key in ("chirp0Idx", "chirp1Idx"):
                if int(c[key]) not in self.chirps:
                    raise self._error(f"{key} = {int(c[key])} is not a defined chirp; defined: "
                                      f"{_ranges(self.chirps)}", c, key)

    def _validate_profile(self, p, c, limits, low_power, adc_fmt, n_rx):
        complex_1x = adc_fmt == 1
        max_fs = limits.max_sample_rate_sps(complex_1x, low_power)
        where = "" if self.device else " (device unknown: loosest limit of all families)"
        mode = ("complex 1x" if complex_1x else "real/complex 2x") + (", low-power ADC" if low_power else "")
        if p.sample_rate_hz > max_fs * (1 + 1e-9):
            raise self._error(
                f"digOutSampleRate = {p.sample_rate_hz / 1e3:g} ksps is beyond the device: {limits.name}{where} "
                f"allows at most {max_fs / 1e3:g} ksps for {mode} output", c, "digOutSampleRate")
        bytes_per_sample = 2 if adc_fmt == 0 else 4
        max_n = limits.max_samples(n_rx, bytes_per_sample)
        if p.n_samples > max_n:
            raise self._error(
                f"numAdcSamples = {p.n_samples} is beyond the device: {n_rx} RX x {bytes_per_sample} bytes per "
                f"sample must fit the {limits.adc_buffer_bytes}-byte ADC buffer; allowed: [2, {max_n}]",
                c, "numAdcSamples")
        if abs(p.slope_hz_per_s) > limits.max_slope_hz_per_s * (1 + 1e-9):
            raise self._error(
                f"freqSlopeConst = {p.slope_hz_per_s / 1e12:g} MHz/us is beyond the device{where}: allowed "
                f"[-{limits.max_slope_hz_per_s / 1e12:g}, {limits.max_slope_hz_per_s / 1e12:g}]", c, "freqSlopeConst")
        if p.slope_hz_per_s == 0:
            raise self._error("freqSlopeConst = 0: a chirp needs a non-zero slope; allowed: a non-zero value",
                              c, "freqSlopeConst")
        f0 = p.start_frequency_hz
        f1 = f0 + p.slope_hz_per_s * p.ramp_end_time_s
        lo, hi = min(f0, f1), max(f0, f1)
        tol = 1e6
        if not any(b0 - tol <= lo and hi <= b1 + tol for b0, b1 in limits.bands_hz):
            bands = ", ".join(f"{b0 / 1e9:g}-{b1 / 1e9:g} GHz" for b0, b1 in limits.bands_hz)
            raise self._error(
                f"the chirp sweeps {lo / 1e9:.4f}-{hi / 1e9:.4f} GHz (startFreq + slope x rampEndTime); "
                f"allowed: inside one of {bands}{where}", c, "rampEndTime")
        if p.adc_end_time_s > p.ramp_end_time_s + _TIME_TOL_S:
            raise self._error(
                f"the ADC window ends after the ramp: adcStartTime + numAdcSamples/digOutSampleRate = "
                f"{p.adc_start_time_s * 1e6:g} + {p.sampling_time_s * 1e6:.4g} = {p.adc_end_time_s * 1e6:.4g} us > "
                f"rampEndTime = {p.ramp_end_time_s * 1e6:g} us; allowed: rampEndTime >= "
                f"{p.adc_end_time_s * 1e6:.4g} us", c, "rampEndTime")

    def _check_chirp_range(self, c, start, count, start_field, end_field=None):
        for k in range(start, start + count):
            if k not in self.chirps:
                fld = end_field if (end_field and k > start) else start_field
                raise self._error(
                    f"chirp {k} (of chirps {start}..{start + count - 1}) is not defined by any chirpCfg; "
                    f"defined chirps: {_ranges(self.chirps)}", c, fld)
            pid = self.chirps[k][0].profile_id
            if pid not in self.profiles:
                chirp_c = self.chirps[k][1]
                raise self._error(
                    f"profileId = {pid} (chirp {k}) is not a defined profile; defined profiles: "
                    f"{sorted(self.profiles) or 'none'}", chirp_c, "profileId")

    def _validate_frame(self, c):
        start, end, loops = int(c["chirpStartIdx"]), int(c["chirpEndIdx"]), int(c["numLoops"])
        if end < start:
            raise self._error(f"chirpEndIdx = {end} is before chirpStartIdx = {start}; allowed: "
                              f"[{start}, 511]", c, "chirpEndIdx")
        self._check_chirp_range(c, start, end - start + 1, "chirpStartIdx", "chirpEndIdx")
        active = loops * sum(self.chirp_time_s(k) for k in range(start, end + 1))
        period = c["framePeriodicity"] / 1e3
        if period + _TIME_TOL_S < active:
            raise self._error(
                f"framePeriodicity = {c['framePeriodicity']:g} ms is shorter than the active chirping time "
                f"{active * 1e3:.6g} ms ({loops} loops x chirps {start}..{end}); allowed: >= {active * 1e3:.6g} ms",
                c, "framePeriodicity")
        masks = [self.chirps[k][0].tx_mask for k in range(start, end + 1)]
        if any(m == 0 for m in masks):
            self._note("a chirp of the frame transmits on no TX (txEnable = 0)")

    def chirp_time_s(self, k):
        chirp = self.chirps[k][0]
        p = self.profiles[chirp.profile_id][0]
        return p.idle_time_s + chirp.idle_time_var_s + p.ramp_end_time_s

    def _validate_advanced(self, adv_c):
        n_sub = int(adv_c["numOfSubFrames"])
        for k in range(n_sub):
            if k not in self.subframes:
                raise self._error(f"numOfSubFrames = {n_sub} but subFrameCfg {k} is missing; "
                                  f"given: {sorted(self.subframes) or 'none'}", adv_c, "numOfSubFrames")
        for k, (s, c) in self.subframes.items():
            if k >= n_sub:
                raise self._error(f"subFrameNum = {k} is beyond numOfSubFrames = {n_sub}; allowed: "
                                  f"[0, {n_sub - 1}]", c, "subFrameNum")
            self._check_chirp_range(c, s.chirp_start, s.n_chirps, "chirpStartIdx", "numOfChirps")
            burst = s.n_loops * sum(self.chirp_time_s(i) for i in range(s.chirp_start, s.chirp_start + s.n_chirps))
            if s.burst_period_s + _TIME_TOL_S < burst:
                raise self._error(
                    f"burstPeriodicity = {s.burst_period_s * 1e3:g} ms is shorter than the active chirping time "
                    f"{burst * 1e3:.6g} ms; allowed: >= {burst * 1e3:.6g} ms", c, "burstPeriodicity")
            if s.period_s + _TIME_TOL_S < s.burst_period_s * s.n_bursts:
                raise self._error(
                    f"subFramePeriodicity = {s.period_s * 1e3:g} ms is shorter than its bursts "
                    f"({s.n_bursts} x {s.burst_period_s * 1e3:g} ms); allowed: >= "
                    f"{s.burst_period_s * s.n_bursts * 1e3:g} ms", c, "subFramePeriodicity")

    # ----------------------------------------------------------- frame access

    def _applicable(self, name):
        """Commands ``name`` that apply to the plain frame (subFrameIdx -1, 0 or none)."""
        return [c for c in self._all(name) if c.subframe is None or c.subframe in (-1, 0)]

    def _last_applicable(self, name):
        found = self._applicable(name)
        return found[-1] if found else None

    @property
    def frame(self) -> Frame:
        return Frame.from_command(self._last("frameCfg"))

    def frame_chirps(self):
        """The plain frame's chirps (one loop); an advanced frame refuses."""
        if self.advanced:
            raise _NoSuchPart(
                "advanced frame config not supported for processing (advFrameCfg with "
                f"{len(self.subframes)} subframes); use cfg.subframe(k) for one subframe",
                source=self.source, command="advFrameCfg")
        f = self.frame
        return [self.chirps[k][0] for k in range(f.chirp_start, f.chirp_end + 1)]


def _frozen(array):
    """``array``, read-only: a resolved profile is shared by every caller."""
    array.setflags(write=False)
    return array


def _lines(commands) -> str:
    """``"line 7"`` or ``"lines 7..90"`` of the commands (in file order)."""
    lines = [c.line for c in commands if c.line is not None]
    if not lines:
        return "lines unknown"
    lo, hi = min(lines), max(lines)
    return f"line {lo}" if lo == hi else f"lines {lo}..{hi}"


def _ranges(keys) -> str:
    keys = sorted(keys)
    if not keys:
        return "none"
    parts, start, prev = [], keys[0], keys[0]
    for k in keys[1:] + [None]:
        if k is not None and k == prev + 1:
            prev = k
            continue
        parts.append(str(start) if start == prev else f"{start}..{prev}")
        if k is not None:
            start = prev = k
    return ", ".join(parts)
