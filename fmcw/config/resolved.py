"""The resolved profile: every derived quantity of a chirp profile, computed once.

:class:`Resolver` takes the typed commands of the codec (:mod:`.codec`),
indexes them (by name, profiles by id, chirps by index: linear in the
commands), checks them against each other and against the device limits,
and derives the quantities in SI units. :class:`~fmcw.config.RadarConfig`
runs it once at construction and keeps the results as plain attributes
(:data:`DERIVED` names them); a quantity that this profile cannot have (the
frame quantities of an advanced frame, the profile quantities of a frame
that mixes profiles, the TDM order of a chirp on several TX) keeps its
:class:`~fmcw.errors.ConfigError`, raised on access.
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
    "Resolver",
    "DERIVED",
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
    """The ADC data as one typed part (``cfg.adc``): samples and rate, receivers, complex or real, bits, I/Q
    swap and bytes per sample (what a frame takes is ``cfg.frame_bytes``: it also depends on the frame). An
    advanced frame has it per subframe (``cfg.subframe(k).adc``)."""

    n_samples: int
    sample_rate_hz: float
    n_rx: int
    rx_channels: tuple
    complex_adc: bool
    adc_bits: int
    iq_swap: bool
    bytes_per_sample: int


@dataclass(frozen=True)
class Processing:
    """The profile's processing commands as one typed part (``cfg.processing``), resolved once.

    What :class:`fmcw.chain.Chain` and :mod:`fmcw.provenance` read instead of the commands: CFAR per
    direction and which direction the first cfarCfg runs along, peak grouping, multi-object beamforming,
    clutter removal, calibDcRangeSig, extendedMaxVelocity, compRangeBiasAndRxChanPhase and the fields of
    view. ``None`` where the profile has no such command.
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
    rx_phase_comp: np.ndarray | None
    cfar_fov_range_m: tuple | None
    cfar_fov_velocity_mps: tuple | None
    aoa_fov: AoaFov | None


# --------------------------------------------------------------------- resolver


class _Refused:
    __slots__ = ("error",)

    def __init__(self, error):
        self.error = error


class _derived:
    """A quantity of a :class:`Resolver`, computed once: its value, or the ConfigError refusing it, is kept."""

    def __init__(self, fn):
        self.fn = fn
        self.__doc__ = fn.__doc__
        self.name = fn.__name__

    def __get__(self, obj, owner=None):
        if obj is None:
            return self
        cache = obj.__dict__
        found = cache.get(self.name, _MISSING)
        if found is _MISSING:
            try:
                found = self.fn(obj)
            except ConfigError as exc:
                found = _Refused(exc)
            cache[self.name] = found
        if type(found) is _Refused:
            raise found.error
        return found

    def __set__(self, obj, value):  # a data descriptor: the cache in the instance never shadows it
        raise AttributeError(f"{self.name} is derived from the commands; it cannot be set")


_MISSING = object()

_CHIRP_FIELDS = ("profile_id", "start_frequency_var_hz", "slope_var_hz_per_s", "idle_time_var_s",
                 "adc_start_time_var_s", "tx_mask")


class Resolver:
    """Index, validate and derive a profile's quantities (run once by :class:`~fmcw.config.RadarConfig`).

    Parameters
    ----------
    commands : tuple of Command
        Configuration commands in board order (no sequencing markers).
    source : str
        Where they came from (for messages).
    device : str or None
        Chip family key whose limits are checked (``None``: the loosest).

    Attributes
    ----------
    notes : list of str
        Warnings found while resolving (repeated commands, silent chirps).

    Raises
    ------
    ConfigError
        For a profile a board refuses, naming the source, line, command and field.
    """

    def __init__(self, commands, source, device):
        self._commands = tuple(commands)
        self.source = source
        self.device = device
        self.notes = []
        self._index()
        self._validate()

    def resolve(self):
        """``(values, errors)``: every :data:`DERIVED` quantity, or the ConfigError that refuses it."""
        values, errors = {}, {}
        for name in DERIVED:
            try:
                values[name] = getattr(self, name)
            except ConfigError as exc:  # kept without its traceback: the resolver is dropped
                errors[name] = ConfigError(exc.message, source=exc.source, line=exc.line, command=exc.command,
                                           field=exc.field)
        return values, errors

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
        for c in self._commands:
            self._by_name.setdefault(c.name, []).append(c)
        for name in ("dfeDataOutputMode", "channelCfg", "adcCfg", "adcbufCfg", "frameCfg", "advFrameCfg", "lowPower"):
            found = self._all(name)
            if len(found) > 1:
                self._note(f"{name} is given {len(found)} times; the last one (line {found[-1].line}) counts")
        self._profiles = {}
        again = []
        for c in self._all("profileCfg"):
            p = Profile.from_command(c)
            if p.profile_id in self._profiles:
                again.append(c)
            self._profiles[p.profile_id] = (p, c)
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
        self._chirps = {}
        made = {}  # one Chirp per line and index, converted once per line
        for k, i in enumerate(owner):
            if i < 0:
                continue
            c = chirp_cs[i]
            if i not in made:
                made[i] = Chirp.from_command(c, k)
            first = made[i]
            chirp = first if first.index == k else Chirp(k, *(getattr(first, f) for f in _CHIRP_FIELDS))
            self._chirps[k] = (chirp, c)
        self._subframes = {}
        for c in self._all("subFrameCfg"):
            s = SubFrame.from_command(c)
            self._subframes[s.index] = (s, c)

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
        if not self._profiles:
            self._require("profileCfg")
        if not self._chirps:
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
        self._advanced = advanced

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
        for k, (chirp, c) in self._chirps.items():
            if chirp.tx_mask & ~tx_enabled:
                raise self._error(
                    f"txEnable = {chirp.tx_mask} (chirp {k}) uses TX not enabled by channelCfg txChannelEn = "
                    f"{tx_enabled}; allowed: a subset of {tx_enabled}", c, "txEnable")

        limits = get_device(self.device)
        low_power = self._last("lowPower") is not None and int(self._last("lowPower")["adcMode"]) == 1
        n_rx = bin(rx_enabled).count("1")
        for pid, (p, c) in self._profiles.items():
            self._validate_profile(p, c, limits, low_power, adc_fmt, n_rx)

        if advanced:
            self._validate_advanced(adv_c)
        else:
            self._validate_frame(frame_c)

        bpm = [c for c in self._all("bpmCfg") if int(c["enabled"]) == 1]
        for c in bpm:
            for key in ("chirp0Idx", "chirp1Idx"):
                if int(c[key]) not in self._chirps:
                    raise self._error(f"{key} = {int(c[key])} is not a defined chirp; defined: "
                                      f"{_ranges(self._chirps)}", c, key)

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
            if k not in self._chirps:
                fld = end_field if (end_field and k > start) else start_field
                raise self._error(
                    f"chirp {k} (of chirps {start}..{start + count - 1}) is not defined by any chirpCfg; "
                    f"defined chirps: {_ranges(self._chirps)}", c, fld)
            pid = self._chirps[k][0].profile_id
            if pid not in self._profiles:
                chirp_c = self._chirps[k][1]
                raise self._error(
                    f"profileId = {pid} (chirp {k}) is not a defined profile; defined profiles: "
                    f"{sorted(self._profiles) or 'none'}", chirp_c, "profileId")

    def _validate_frame(self, c):
        start, end, loops = int(c["chirpStartIdx"]), int(c["chirpEndIdx"]), int(c["numLoops"])
        if end < start:
            raise self._error(f"chirpEndIdx = {end} is before chirpStartIdx = {start}; allowed: "
                              f"[{start}, 511]", c, "chirpEndIdx")
        self._check_chirp_range(c, start, end - start + 1, "chirpStartIdx", "chirpEndIdx")
        active = loops * sum(self._chirp_time_s(k) for k in range(start, end + 1))
        period = c["framePeriodicity"] / 1e3
        if period + _TIME_TOL_S < active:
            raise self._error(
                f"framePeriodicity = {c['framePeriodicity']:g} ms is shorter than the active chirping time "
                f"{active * 1e3:.6g} ms ({loops} loops x chirps {start}..{end}); allowed: >= {active * 1e3:.6g} ms",
                c, "framePeriodicity")
        masks = [self._chirps[k][0].tx_mask for k in range(start, end + 1)]
        if any(m == 0 for m in masks):
            self._note("a chirp of the frame transmits on no TX (txEnable = 0)")

    def _chirp_time_s(self, k):
        chirp = self._chirps[k][0]
        p = self._profiles[chirp.profile_id][0]
        return p.idle_time_s + chirp.idle_time_var_s + p.ramp_end_time_s

    def _validate_advanced(self, adv_c):
        n_sub = int(adv_c["numOfSubFrames"])
        for k in range(n_sub):
            if k not in self._subframes:
                raise self._error(f"numOfSubFrames = {n_sub} but subFrameCfg {k} is missing; "
                                  f"given: {sorted(self._subframes) or 'none'}", adv_c, "numOfSubFrames")
        for k, (s, c) in self._subframes.items():
            if k >= n_sub:
                raise self._error(f"subFrameNum = {k} is beyond numOfSubFrames = {n_sub}; allowed: "
                                  f"[0, {n_sub - 1}]", c, "subFrameNum")
            self._check_chirp_range(c, s.chirp_start, s.n_chirps, "chirpStartIdx", "numOfChirps")
            burst = s.n_loops * sum(self._chirp_time_s(i) for i in range(s.chirp_start, s.chirp_start + s.n_chirps))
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

    @_derived
    def is_advanced(self) -> bool:
        """True for an ``advFrameCfg``/``subFrameCfg`` profile."""
        return self._advanced

    @_derived
    def profiles(self) -> dict:
        """``{profile_id: Profile}`` of every ``profileCfg``."""
        return {k: v[0] for k, v in sorted(self._profiles.items())}

    @_derived
    def chirps(self) -> dict:
        """``{chirp_index: Chirp}`` of every defined chirp."""
        return {k: v[0] for k, v in sorted(self._chirps.items())}

    @_derived
    def frame(self) -> Frame | None:
        c = self._last("frameCfg")
        if c is None:
            return None
        return Frame.from_command(c)

    @_derived
    def advanced_frame(self) -> AdvancedFrame | None:
        c = self._last("advFrameCfg")
        if c is None:
            return None
        return AdvancedFrame.from_command(c)

    @_derived
    def subframes(self) -> tuple:
        """The :class:`SubFrame` objects, by index."""
        return tuple(v[0] for k, v in sorted(self._subframes.items()))

    def _plain(self):
        if self._advanced:
            raise ConfigError(
                "advanced frame config not supported for processing (advFrameCfg with "
                f"{len(self._subframes)} subframes); use cfg.subframe(k) for one subframe",
                source=self.source, command="advFrameCfg")

    @_derived
    def _frame_chirps(self):
        self._plain()
        f = self.frame
        return [self._chirps[k][0] for k in range(f.chirp_start, f.chirp_end + 1)]

    @_derived
    def profile(self) -> Profile:
        """The one profile the frame's chirps use.

        Raises
        ------
        ConfigError
            For an advanced frame, or when the frame mixes profiles.
        """
        ids = sorted({ch.profile_id for ch in self._frame_chirps})
        if len(ids) != 1:
            raise ConfigError(f"the frame's chirps use profiles {ids}; derived quantities need one profile",
                              source=self.source, command="frameCfg")
        return self._profiles[ids[0]][0]

    # ------------------------------------------------------- derived: counts

    @_derived
    def tx_masks(self) -> tuple:
        """TX bit mask (bit 0 = TX1) of each TDM slot (chirp of one loop)."""
        return tuple(ch.tx_mask for ch in self._frame_chirps)

    @_derived
    def tx_order(self) -> tuple:
        """0-based TX antenna of each TDM slot, e.g. ``(0, 1)`` for TX1 then TX2.

        Raises
        ------
        ConfigError
            When a chirp of the frame transmits on no TX or on several.
        """
        order = []
        for ch in self._frame_chirps:
            if len(ch.tx) != 1:
                raise ConfigError(
                    f"chirp {ch.index} transmits on TX mask {ch.tx_mask}; a TDM order needs exactly one TX "
                    "per chirp", source=self.source, command="chirpCfg", field="txEnable")
            order.append(ch.tx[0])
        return tuple(order)

    @_derived
    def n_tx(self) -> int:
        """TDM slots: chirps per loop (chirpEndIdx - chirpStartIdx + 1)."""
        return len(self._frame_chirps)

    @_derived
    def rx_channels(self) -> tuple:
        """0-based enabled RX channels."""
        mask = int(self._last("channelCfg")["rxChannelEn"])
        return tuple(i for i in range(4) if mask >> i & 1)

    @_derived
    def n_rx(self) -> int:
        return len(self.rx_channels)

    @_derived
    def tx_enabled(self) -> tuple:
        """0-based TX antennas enabled by channelCfg."""
        mask = int(self._last("channelCfg")["txChannelEn"])
        return tuple(i for i in range(3) if mask >> i & 1)

    @_derived
    def n_virtual(self) -> int:
        return self.n_tx * self.n_rx

    @_derived
    def n_loops(self) -> int:
        self._plain()
        return self.frame.n_loops

    @_derived
    def n_samples(self) -> int:
        return self.profile.n_samples

    @_derived
    def chirps_per_frame(self) -> int:
        return self.n_tx * self.n_loops

    @_derived
    def n_frames(self) -> int:
        """Frames to send; 0 means until ``sensorStop``."""
        if self._advanced:
            return self.advanced_frame.n_frames
        return self.frame.n_frames

    # -------------------------------------------------- derived: chirp timing

    @_derived
    def start_frequency_hz(self) -> float:
        return self.profile.start_frequency_hz

    @_derived
    def slope_hz_per_s(self) -> float:
        return self.profile.slope_hz_per_s

    @_derived
    def sample_rate_hz(self) -> float:
        return self.profile.sample_rate_hz

    @_derived
    def idle_time_s(self) -> float:
        return self.profile.idle_time_s

    @_derived
    def adc_start_time_s(self) -> float:
        return self.profile.adc_start_time_s

    @_derived
    def ramp_end_time_s(self) -> float:
        return self.profile.ramp_end_time_s

    @_derived
    def tx_start_time_s(self) -> float:
        return self.profile.tx_start_time_s

    @_derived
    def sampling_time_s(self) -> float:
        """ADC sampling time of one chirp, N / Fs."""
        return self.profile.sampling_time_s

    @_derived
    def rx_gain_db(self) -> int:
        return self.profile.rx_gain_db

    @_derived
    def bandwidth_hz(self) -> float:
        """Sampled bandwidth: slope x N / Fs."""
        return self.profile.bandwidth_hz

    @_derived
    def ramp_bandwidth_hz(self) -> float:
        """Whole swept bandwidth: slope x rampEndTime (TI's "Total BW")."""
        return self.slope_hz_per_s * self.ramp_end_time_s

    @_derived
    def center_frequency_hz(self) -> float:
        """Centre of the sampled band: start + slope x (adcStartTime + N / (2 Fs))."""
        return self.profile.center_frequency_hz

    @_derived
    def wavelength_m(self) -> float:
        """Wavelength at :attr:`center_frequency_hz`."""
        return SPEED_OF_LIGHT_MPS / self.center_frequency_hz

    @_derived
    def range_resolution_m(self) -> float:
        """c / (2 B) with B the sampled bandwidth."""
        return SPEED_OF_LIGHT_MPS / (2.0 * abs(self.bandwidth_hz))

    @_derived
    def max_range_m(self) -> float:
        """Fs c / (2 S) for complex sampling, half of that for real sampling."""
        full = self.sample_rate_hz * SPEED_OF_LIGHT_MPS / (2.0 * abs(self.slope_hz_per_s))
        return full if self.complex_adc else 0.5 * full

    @_derived
    def range_fft_size(self) -> int:
        """Range-FFT length of the TI demos: the next power of two >= ``n_samples``."""
        return 1 << max(0, int(self.n_samples - 1).bit_length())

    @_derived
    def doppler_fft_size(self) -> int:
        """Doppler-FFT length of the TI demos: the next power of two >= ``n_loops``."""
        return 1 << max(0, int(self.n_loops - 1).bit_length())

    @_derived
    def chirp_period_s(self) -> float:
        """Idle time + ramp end time of the frame's profile."""
        return self.profile.chirp_period_s

    @_derived
    def max_velocity_mps(self) -> float:
        """lambda / (4 n_tx Tc): the largest unambiguous radial speed."""
        return self.wavelength_m / (4.0 * self.n_tx * self.chirp_period_s)

    @_derived
    def velocity_resolution_mps(self) -> float:
        """lambda / (2 n_loops n_tx Tc)."""
        return self.wavelength_m / (2.0 * self.n_loops * self.n_tx * self.chirp_period_s)

    @_derived
    def frame_period_s(self) -> float:
        self._plain()
        return self.frame.period_s

    @_derived
    def frame_rate_hz(self) -> float:
        return 1.0 / self.frame_period_s

    @_derived
    def active_frame_time_s(self) -> float:
        """Time the frame spends chirping: sum over its chirps of idle + ramp end (TI's "Frame time (total)")."""
        self._plain()
        f = self.frame
        return f.n_loops * sum(self._chirp_time_s(k) for k in range(f.chirp_start, f.chirp_end + 1))

    @_derived
    def ramp_frame_time_s(self) -> float:
        """Chirps per frame x ramp end time, without idle times (TI's "Frame time (active)")."""
        return self.chirps_per_frame * self.ramp_end_time_s

    @_derived
    def duty_cycle(self) -> float:
        """Active frame time / frame period."""
        return self.active_frame_time_s / self.frame_period_s

    # ------------------------------------------------------------ ADC format

    @_derived
    def complex_adc(self) -> bool:
        """True for complex (I and Q) ADC data (adcbufCfg adcOutputFmt 0)."""
        return int(self._last("adcbufCfg")["adcOutputFmt"]) == 0

    @_derived
    def adc_output_format(self) -> str:
        """adcCfg output format: ``"real"``, ``"complex1x"`` or ``"complex2x"``."""
        return ("real", "complex1x", "complex2x")[int(self._last("adcCfg")["adcOutputFmt"])]

    @_derived
    def adc_bits(self) -> int:
        return (12, 14, 16)[int(self._last("adcCfg")["numADCBits"])]

    @_derived
    def iq_swap(self) -> bool:
        """True when Q comes before I in the data (adcbufCfg SampleSwap = 1)."""
        return int(self._last("adcbufCfg")["SampleSwap"]) == 1

    @_derived
    def channel_interleave(self) -> bool:
        """True for interleaved RX channels (adcbufCfg ChanInterleave = 0)."""
        return int(self._last("adcbufCfg")["ChanInterleave"]) == 0

    @_derived
    def bytes_per_sample(self) -> int:
        """Bytes of one sample of one RX in the DCA1000 stream: 4 complex, 2 real."""
        return 4 if self.complex_adc else 2

    @_derived
    def chirp_bytes(self) -> int:
        """Bytes of one chirp (all enabled RX) in the DCA1000 stream."""
        return self.n_rx * self.n_samples * self.bytes_per_sample

    @_derived
    def frame_bytes(self) -> int:
        """Bytes of one frame in the DCA1000 stream (int16 I and Q per complex sample)."""
        return self.chirps_per_frame * self.chirp_bytes

    @_derived
    def low_power_adc(self) -> bool:
        c = self._last("lowPower")
        return c is not None and int(c["adcMode"]) == 1

    # ---------------------------------------------------------- processing

    def _applicable(self, name, subframe=None):
        """Commands ``name`` that apply to the plain frame (subFrameIdx -1, 0 or none)."""
        out = []
        for c in self._all(name):
            idx = c.subframe
            if idx is None or idx == -1 or idx == (0 if subframe is None else subframe):
                out.append(c)
        return out

    def _last_applicable(self, name):
        found = self._applicable(name)
        return found[-1] if found else None

    @_derived
    def sdk_dialect(self) -> str | None:
        """``"1.x"``, ``"2.x"`` or ``"3.x"`` judged from the processing commands, ``None`` if unclear."""
        cfar = self._all("cfarCfg")
        if cfar:
            return cfar[-1].dialect
        if any(c.name in ("aoaFovCfg", "cfarFovCfg", "advFrameCfg") for c in self._commands):
            return "3.x"
        if any(c.dialect == "2.x" for c in self._commands):
            return "2.x"
        if any(c.dialect == "1.x" for c in self._commands):
            return "1.x"
        return None

    @_derived
    def threshold_family(self) -> str:
        """Chip family whose SDK 1.x/2.x CFAR threshold formula applies.

        The device when given; else ``"xwr14xx"`` for an SDK 1.x profile with
        3 TX enabled (the xWR16xx has 2 TX), else ``"xwr16xx"``.
        """
        if self.device is not None:
            return self.device
        if self.sdk_dialect == "1.x" and len(self.tx_enabled) == 3:
            return "xwr14xx"
        return "xwr16xx"

    def _threshold_db(self, c):
        raw = float(c["thresholdScale"])
        if c.dialect == "3.x":
            return raw
        # TI mmWave SDK user guide, cfarCfg thresholdScale: the detection matrix is
        # log2 magnitude; xWR14xx: Tcli = 512 x TdB / 6 (Q9); xWR16xx and later:
        # Tcli = 256 x numVirtualAntennas x TdB / 6 (Q8, summed over virtual antennas).
        if self.threshold_family == "xwr14xx":
            return raw * 6.0 / 512.0
        return raw * 6.0 / (256.0 * self.n_virtual)

    def _cfar(self, direction):
        found = [c for c in self._applicable("cfarCfg") if int(c["procDirection"]) == direction]
        if not found:
            return None
        c = found[-1]
        if c.dialect == "3.x":
            grouping = bool(c["peakGroupingEn"])
        else:
            pg = self._last_applicable("peakGrouping")
            key = "rangeDimEn" if direction == 0 else "dopplerDimEn"
            grouping = bool(pg[key]) if pg is not None else False
        return CfarSettings(
            direction=("range", "doppler")[direction],
            average_mode=_AVERAGE_MODES[int(c["averageMode"])],
            window_cells=int(c["winLen"]),
            guard_cells=int(c["guardLen"]),
            divide_shift=int(c["noiseDiv"]),
            cyclic=bool(c["cyclicMode"]),
            threshold_db=self._threshold_db(c),
            threshold_raw=float(c["thresholdScale"]),
            peak_grouping=grouping,
            dialect=c.dialect,
            subframe=c.subframe,
        )

    @_derived
    def cfar_range(self) -> CfarSettings | None:
        """CFAR along range (cfarCfg procDirection 0), or ``None``."""
        return self._cfar(0)

    @_derived
    def cfar_doppler(self) -> CfarSettings | None:
        """CFAR along Doppler (cfarCfg procDirection 1), or ``None``."""
        return self._cfar(1)

    @_derived
    def peak_grouping(self) -> PeakGrouping | None:
        """Peak grouping from ``peakGrouping`` (SDK 1.x/2.x) or the SDK 3.x cfarCfg fields."""
        c = self._last_applicable("peakGrouping")
        if c is not None:
            return PeakGrouping(bool(c["rangeDimEn"]), bool(c["dopplerDimEn"]), int(c["groupingMode"]),
                                int(c["startRangeIdx"]), int(c["endRangeIdx"]))
        r, d = self.cfar_range, self.cfar_doppler
        if r is None and d is None:
            return None
        return PeakGrouping(bool(r and r.peak_grouping), bool(d and d.peak_grouping))

    @_derived
    def multi_obj_beamforming(self) -> MultiObjBeamForming | None:
        c = self._last_applicable("multiObjBeamForming")
        return None if c is None else MultiObjBeamForming(bool(c["enabled"]), float(c["threshold"]))

    @_derived
    def clutter_removal(self) -> bool | None:
        """Static clutter removal on/off, ``None`` when the command is absent."""
        c = self._last_applicable("clutterRemoval")
        return None if c is None else bool(c["enabled"])

    @_derived
    def calib_dc_range_sig(self) -> CalibDcRangeSig | None:
        c = self._last_applicable("calibDcRangeSig")
        if c is None:
            return None
        return CalibDcRangeSig(bool(c["enabled"]), int(c["negativeBinIdx"]), int(c["positiveBinIdx"]),
                               int(c["numAvg"]))

    @_derived
    def extended_max_velocity(self) -> bool | None:
        c = self._last_applicable("extendedMaxVelocity")
        return None if c is None else bool(c["enabled"])

    @_derived
    def aoa_fov(self) -> AoaFov | None:
        c = self._last_applicable("aoaFovCfg")
        if c is None:
            return None
        return AoaFov(float(c["minAzimuthDeg"]), float(c["maxAzimuthDeg"]), float(c["minElevationDeg"]),
                      float(c["maxElevationDeg"]))

    def _fov(self, direction):
        found = [c for c in self._applicable("cfarFovCfg") if int(c["procDirection"]) == direction]
        return None if not found else (float(found[-1]["min"]), float(found[-1]["max"]))

    @_derived
    def cfar_fov_range_m(self) -> tuple | None:
        """(min, max) range of detections kept, metres (cfarFovCfg procDirection 0)."""
        return self._fov(0)

    @_derived
    def cfar_fov_velocity_mps(self) -> tuple | None:
        """(min, max) radial velocity of detections kept, m/s (cfarFovCfg procDirection 1)."""
        return self._fov(1)

    @_derived
    def timing(self) -> Timing:
        """The frame's timing as one frozen part (:class:`Timing`)."""
        return Timing(n_loops=self.n_loops, n_tx=self.n_tx, tx_order=tuple(self.tx_order),
                      chirps_per_frame=self.chirps_per_frame, n_frames=self.n_frames,
                      chirp_period_s=self.chirp_period_s, frame_period_s=self.frame_period_s,
                      idle_time_s=self.idle_time_s, adc_start_time_s=self.adc_start_time_s,
                      ramp_end_time_s=self.ramp_end_time_s, tx_start_time_s=self.tx_start_time_s)

    @_derived
    def adc(self) -> Adc:
        """The ADC data as one frozen part (:class:`Adc`)."""
        return Adc(n_samples=self.n_samples, sample_rate_hz=self.sample_rate_hz, n_rx=self.n_rx,
                   rx_channels=tuple(self.rx_channels), complex_adc=bool(self.complex_adc), adc_bits=self.adc_bits,
                   iq_swap=bool(self.iq_swap), bytes_per_sample=self.bytes_per_sample)

    @_derived
    def processing(self) -> Processing:
        """The processing commands as one frozen part (:class:`Processing`)."""
        first = self._applicable("cfarCfg")
        try:
            comp = self.rx_phase_comp
        except ConfigError:  # no virtual-channel count (an advanced frame): no per-channel compensation
            comp = None
        return Processing(
            cfar_range=self.cfar_range, cfar_doppler=self.cfar_doppler,
            cfar_first="doppler" if first and int(first[0]["procDirection"]) == 1 else "range",
            peak_grouping=self.peak_grouping, multi_obj_beamforming=self.multi_obj_beamforming,
            clutter_removal=self.clutter_removal, calib_dc_range_sig=self.calib_dc_range_sig,
            extended_max_velocity=self.extended_max_velocity, range_bias_m=self.range_bias_m,
            rx_phase_comp=comp, cfar_fov_range_m=self.cfar_fov_range_m,
            cfar_fov_velocity_mps=self.cfar_fov_velocity_mps, aoa_fov=self.aoa_fov)

    @_derived
    def range_bias_m(self) -> float | None:
        c = self._last("compRangeBiasAndRxChanPhase")
        return None if c is None else c.si("rangeBias")

    @_derived
    def rx_phase_comp_all(self) -> np.ndarray | None:
        """Every coefficient of compRangeBiasAndRxChanPhase, complex128 (TX-major, RX-minor)."""
        c = self._last("compRangeBiasAndRxChanPhase")
        if c is None:
            return None
        values = np.asarray(c.args[c.syntax.repeat_from:], dtype=np.float64)
        return _frozen(values[0::2] + 1j * values[1::2])

    @_derived
    def rx_phase_comp(self) -> np.ndarray | None:
        """Phase compensation per virtual channel of this frame, complex128 ``(n_virtual,)``.

        The SDK applies coefficient ``slot * n_rx + rx`` to TDM slot ``slot``
        and RX ``rx``: the first ``n_virtual`` coefficients. ``None`` when the
        command is absent or has fewer coefficients than virtual channels.
        """
        values = self.rx_phase_comp_all
        if values is None or values.size < self.n_virtual:
            return None
        return _frozen(values[: self.n_virtual].copy())

    @_derived
    def lvds_stream(self) -> dict | None:
        c = self._last_applicable("lvdsStreamCfg")
        if c is None:
            return None
        return {"header": bool(c["enableHeader"]), "data_format": int(c["dataFmt"]), "software": bool(c["enableSW"])}

    @_derived
    def unknown_commands(self) -> tuple:
        """Commands this package does not know, kept verbatim."""
        return tuple(c for c in self._commands if not c.known)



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




#: Names of the derived quantities a :class:`~fmcw.config.RadarConfig` holds as attributes.
DERIVED = tuple(name for name, value in vars(Resolver).items()
                if isinstance(value, _derived) and not name.startswith("_"))
