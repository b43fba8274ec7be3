"""TI mmWave CLI chirp profiles (``.cfg``) as a frozen, resolved :class:`RadarConfig`.

Two steps: the codec (:mod:`.codec`, with every command's fields, TI units,
SI scales and ranges stated once in :mod:`._schema`) turns text into typed
:class:`~fmcw.config.codec.Command` objects and back; :func:`.resolved.resolve`
checks them against each other and the device and builds the profile's
declared parts once (``cfg.layout``, ``cfg.tdm``, ``cfg.profile``,
``cfg.sweep``, ``cfg.adc``, ``cfg.timing``, ``cfg.processing``: frozen,
typed dataclasses). Nothing reads the commands again after that.
"""

from __future__ import annotations

import difflib
import operator
import os
import warnings as _warnings
from dataclasses import FrozenInstanceError, fields
from importlib import resources

from ..boards import SPEED_OF_LIGHT_MPS
from ..errors import ConfigError, FmcwError
from ..limits import current_limits
from ..untrusted import open_untrusted
from . import _schema
from .codec import (
    Command,
    check_profile_size,
    decode_profile,
    format_commands,
    parse_commands,
    validate_command,
)
from .devices import device_key
from .resolved import (
    AdvancedFrame,
    AoaFov,
    Processing,
    Timing,
    Adc,
    CalibDcRangeSig,
    CfarSettings,
    Chirp,
    Frame,
    MultiObjBeamForming,
    PeakGrouping,
    Profile,
    PARTS,
    PART_TYPES,
    Layout,
    Refusal,
    Resolved,
    SubFrame,
    Sweep,
    Tdm,
    resolve,
)

__all__ = [
    "RadarConfig",
    "load_config",
    "Command",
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
    "ConfigWarning",
    "DEFAULT_PROFILE",
    "MAX_FILE_BYTES",
]

#: File name of the packaged mm-Pose profile (in ``fmcw/profiles``).
DEFAULT_PROFILE = "mmpose_awr1642.cfg"
#: Default bound on a chirp profile's size; the bound in force is
#: :attr:`fmcw.limits.Limits.max_profile_bytes` (``--max-profile-kb``).
MAX_FILE_BYTES = 1 << 20

#: replace() keyword -> (command, TI field) it sets; the unit conversion is the schema field's
_REPLACE_FIELDS = {
    "n_samples": ("profileCfg", "numAdcSamples"),
    "sample_rate_hz": ("profileCfg", "digOutSampleRate"),
    "slope_hz_per_s": ("profileCfg", "freqSlopeConst"),
    "start_frequency_hz": ("profileCfg", "startFreq"),
    "idle_time_s": ("profileCfg", "idleTime"),
    "adc_start_time_s": ("profileCfg", "adcStartTime"),
    "ramp_end_time_s": ("profileCfg", "rampEndTime"),
    "tx_start_time_s": ("profileCfg", "txStartTime"),
    "n_loops": ("frameCfg", "numLoops"),
    "n_frames": ("frameCfg", "numFrames"),
    "frame_period_s": ("frameCfg", "framePeriodicity"),
}
_REPLACE_OTHER = ("tx_order", "rx_channels", "iq_swap", "device", "rx_gain_db")


class ConfigWarning(UserWarning):
    """Something in a chirp profile that a board accepts but that deserves a look."""


def _field(command, name):
    return next(f for f in _schema.COMMANDS[command][-1].fields if f.name == name)


class RadarConfig:
    """A TI mmWave chirp profile: its commands and every derived quantity, resolved once.

    Build one with :meth:`from_file`, :meth:`from_text` or :meth:`default`;
    make variants with :meth:`replace`. The constructor takes already typed
    :class:`Command` objects (what :attr:`commands` holds), so a profile
    can also be assembled in code.

    A RadarConfig is frozen. At construction its commands are validated and
    its declared parts built, once (:func:`~fmcw.config.resolved.resolve`):
    :attr:`layout` (:class:`Layout`: channels, ADC format), :attr:`tdm`
    (:class:`Tdm`: the frame's chirp sequence), :attr:`profile`,
    :attr:`sweep` (:class:`Sweep`: the RF chirp and its resolutions),
    :attr:`adc` (:class:`Adc`), :attr:`timing` (:class:`Timing`) and
    :attr:`processing` (:class:`Processing`), plus the typed views
    :attr:`profiles`, :attr:`chirps`, :attr:`frame`, :attr:`advanced_frame`,
    :attr:`subframes`. A profile that is malformed or inconsistent raises its
    :class:`~fmcw.errors.ConfigError` there, when it is loaded. A part a valid
    profile cannot have (the frame parts of an advanced frame, the profile
    parts of a frame that mixes profiles, the timing of a chirp on several
    TX) raises the ConfigError decided at construction each time it is read.
    A name that is neither raises AttributeError, naming the part that holds
    a field of that name.

    The quantities of :attr:`SUMMARY_KEYS` (``n_tx, n_rx, n_loops,
    n_samples, range_resolution_m, frame_bytes, ...``: the keys of
    ``fmcw config show --json``) are also read-only attributes, each the
    field of one part (:data:`ALIASES`).

    Parameters
    ----------
    commands : iterable of Command
        ``sensorStop``, ``flushCfg`` and ``sensorStart`` are dropped: they
        sequence a board and :meth:`to_text` writes them.
    source : str
        Where the text came from (for messages).
    device : str, optional
        Chip family or board (``"xwr16xx"``, ``"AWR1642BOOST"``, ...) whose
        limits are checked; ``None`` checks the loosest limits of all known
        families.
    warnings : sequence of str
        Notes collected while parsing (kept in :attr:`warnings`).

    Notes
    -----
    Equality compares the commands (names, syntaxes and values) in board
    order; comments, line numbers, ``source``, ``device`` and warnings do not
    take part. ``parse(write(parse(text))) == parse(text)``.

    Examples
    --------
    >>> cfg = RadarConfig.default()
    >>> cfg.n_tx, cfg.n_rx, cfg.n_loops, cfg.n_samples
    (2, 4, 128, 128)
    >>> round(cfg.range_resolution_m, 4), round(cfg.max_velocity_mps, 2)
    (0.0488, 5.16)
    >>> RadarConfig.from_text(cfg.to_text()) == cfg
    True
    """

    def __init__(self, commands, *, source="<string>", device=None, warnings=(), _parsed=False):
        source = str(source)
        kept = []
        checked = set()  # a command repeated verbatim is checked once
        for c in commands:
            if not isinstance(c, Command):
                raise ConfigError(f"commands must be Command objects, got {type(c).__name__}", source=source)
            if c.name in _schema.MARKERS:
                continue
            if not _parsed and (c.name, c.args) not in checked:
                validate_command(c, source)
                checked.add((c.name, c.args))
            kept.append(c)
        kept.sort(key=lambda c: _schema.rank(c.name))  # stable: keeps order within a name
        device = device_key(device)
        resolved = resolve(kept, source, device)
        state = self.__dict__
        refused = {}
        for name in _RESOLVED_NAMES:
            value = getattr(resolved, name)
            if isinstance(value, Refusal):
                refused[name] = value
            else:
                state[name] = value
        state.update(source=source, device=device, commands=tuple(kept),
                     warnings=list(warnings) + list(resolved.notes), _parse_notes=tuple(warnings), _refused=refused)

    def __getattr__(self, name):
        # only reached for a name that is not an attribute: a part this profile cannot have, or an unknown name
        refused = self.__dict__.get("_refused")
        if refused is not None and name in refused:
            raise refused[name].error()
        if name.startswith("__"):  # a protocol probe (copy, numpy, ...): no hint to compute
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        raise AttributeError(_unknown_attribute(type(self).__name__, name))

    def __setattr__(self, name, value):
        raise FrozenInstanceError(f"RadarConfig is frozen: cannot set {name!r}; make a variant with replace()")

    def __delattr__(self, name):
        raise FrozenInstanceError(f"RadarConfig is frozen: cannot delete {name!r}")

    def __dir__(self):
        return sorted(set(super().__dir__()) | set(self.__dict__.get("_refused", ())))

    def __reduce__(self):
        return (_rebuild, (self.commands, self.source, self.device, self._parse_notes))

    # ---------------------------------------------------------- constructors

    @classmethod
    def from_text(cls, text, source="<string>", *, device=None, strict=False, warn=True) -> "RadarConfig":
        """Parse TI mmWave CLI text.

        Parameters
        ----------
        text : str or bytes
        source : str
            Name used in messages.
        device : str, optional
            Chip family whose limits to check (see :class:`RadarConfig`).
        strict : bool
            Refuse number fields with trailing characters instead of reading
            their numeric prefix the way the firmware does.
        warn : bool
            Also report :attr:`warnings` through :func:`warnings.warn`.

        Raises
        ------
        ConfigError
            Naming the source, line, command and field.
        """
        cfg = cls._parse(text, source, device, strict)
        if warn:
            cfg._emit_warnings(stacklevel=3)
        return cfg

    @classmethod
    def _parse(cls, text, source, device, strict):
        if isinstance(text, (bytes, bytearray, memoryview)):
            check_profile_size(len(text), source)
            text = decode_profile(bytes(text), source)
        if not isinstance(text, str):
            raise ConfigError(f"text must be str or bytes, got {type(text).__name__}", source=source)
        check_profile_size(len(text), source)
        commands, notes = parse_commands(text, source, strict)
        return cls(commands, source=source, device=device, warnings=notes, _parsed=True)

    def _emit_warnings(self, stacklevel):
        for note in self.warnings:
            _warnings.warn(note, ConfigWarning, stacklevel=stacklevel)

    @classmethod
    def from_file(cls, path, *, device=None, strict=False, warn=True, limits=None) -> "RadarConfig":
        """Read and parse a ``.cfg`` file (see :meth:`from_text`).

        The file is opened without blocking and must be a regular file (a
        FIFO or a device is refused at once); its size is checked against
        :attr:`fmcw.limits.Limits.max_profile_bytes` (``--max-profile-kb``)
        before it is read. A missing or unreadable file, a binary file or an
        oversized one is a :class:`ConfigError`.
        """
        path = os.fspath(path)
        bound = (current_limits() if limits is None else limits).max_profile_bytes
        try:
            with open_untrusted(path, what="chirp profile") as handle:
                check_profile_size(os.fstat(handle.fileno()).st_size, path, limits)
                data = handle.read(bound + 1)  # the file may grow between fstat and read
        except ConfigError:
            raise
        except FmcwError as exc:  # not a regular file, missing, unreadable
            if not os.path.lexists(path):
                raise ConfigError("no such file", source=path) from None
            raise ConfigError(_strip_path(str(exc), path), source=path) from None
        except OSError as exc:
            raise ConfigError(f"cannot read: {exc.strerror or exc}", source=path) from None
        check_profile_size(len(data), path, limits)
        cfg = cls._parse(decode_profile(data, path), path, device, strict)
        if warn:
            cfg._emit_warnings(stacklevel=3)
        return cfg

    @classmethod
    def default(cls) -> "RadarConfig":
        """The packaged mm-Pose profile for the AWR1642BOOST (device ``"xwr16xx"``)."""
        text = resources.files("fmcw").joinpath("profiles", DEFAULT_PROFILE).read_text(encoding="utf-8")
        return cls.from_text(text, source=f"<fmcw.profiles/{DEFAULT_PROFILE}>", device="xwr16xx")

    @classmethod
    def from_cfg(cls, path_or_text, **kwargs) -> "RadarConfig":
        """:meth:`from_file` for a path, :meth:`from_text` for text with newlines."""
        if isinstance(path_or_text, str) and "\n" in path_or_text:
            return cls.from_text(path_or_text, **kwargs)
        return cls.from_file(path_or_text, **kwargs)


    # ---------------------------------------------------------------- output

    def to_text(self, *, header=True, start=True) -> str:
        """CLI text in the order a board expects.

        ``sensorStop`` and ``flushCfg`` come first, then the configuration
        (``dfeDataOutputMode, channelCfg, adcCfg, adcbufCfg, lowPower,
        profileCfg, chirpCfg, ..., frameCfg``, processing commands, unknown
        commands verbatim), then ``sensorStart`` unless ``start=False``.
        """
        return format_commands(self.commands, header=f"written by fmcw.config from {self.source}" if header else None,
                               start=start)

    def write(self, path, **kwargs) -> None:
        """Write :meth:`to_text` to ``path``."""
        with open(path, "w", encoding="ascii", errors="strict", newline="\n") as handle:
            handle.write(self.to_text(**kwargs))

    def __eq__(self, other):
        if not isinstance(other, RadarConfig):
            return NotImplemented
        return self.commands == other.commands

    def __hash__(self):
        return hash(self.commands)

    def __repr__(self):
        try:
            summary = (f"n_tx={self.n_tx}, n_rx={self.n_rx}, n_loops={self.n_loops}, "
                       f"n_samples={self.n_samples}")
        except ConfigError:
            summary = f"advanced frame, {len(self.subframes)} subframes"
        return f"RadarConfig({self.source!r}, {summary})"

    # ------------------------------------------------------- FFT bin sizes

    def range_bin_m(self, n_fft=None) -> float:
        """Metres per range-FFT bin, Fs c / (2 S n_fft) (``n_fft`` default :attr:`range_fft_size`).

        Equals :attr:`range_resolution_m` when ``n_fft == n_samples``.
        """
        adc = self.adc
        n_fft = adc.range_fft_size if n_fft is None else int(n_fft)
        return adc.sample_rate_hz * SPEED_OF_LIGHT_MPS / (2.0 * abs(self.sweep.slope_hz_per_s) * n_fft)

    def velocity_bin_mps(self, n_fft=None) -> float:
        """m/s per Doppler-FFT bin, lambda / (2 n_fft n_tx Tc) (``n_fft`` default ``tdm.doppler_fft_size``)."""
        tdm, sweep = self.tdm, self.sweep
        n_fft = tdm.doppler_fft_size if n_fft is None else int(n_fft)
        return sweep.wavelength_m / (2.0 * n_fft * tdm.n_tx * sweep.chirp_period_s)

    def _plain(self):
        """Raise the refusal of an advanced frame (the frame quantities are not defined)."""
        if self.is_advanced:
            self.tdm  # raises the refusal decided at construction

    # ------------------------------------------------------------- variants

    def with_commands(self, commands) -> "RadarConfig":
        """A new config from ``commands`` with this one's source and device."""
        return RadarConfig(commands, source=self.source, device=self.device)

    def replace(self, **changes) -> "RadarConfig":
        """A validated copy with some quantities changed (SI units).

        Accepted keywords: ``n_loops, n_frames, frame_period_s, n_samples,
        sample_rate_hz, slope_hz_per_s, start_frequency_hz, idle_time_s,
        adc_start_time_s, ramp_end_time_s, tx_start_time_s, rx_gain_db,
        tx_order`` (rewrites the chirps: one chirp per TDM slot on that TX,
        and enables those TX), ``rx_channels``, ``iq_swap``, ``device``.
        The profile changed is the one the frame uses. Each SI value is
        converted to the TI unit of its field by the schema
        (``slope_hz_per_s=21.002e12`` writes ``freqSlopeConst`` 21.002
        MHz/us); an integer field needs a whole number of its unit.

        Examples
        --------
        >>> cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
        >>> cfg.n_loops, cfg.n_samples, cfg.frame_bytes
        (16, 64, 32768)
        """
        allowed = set(_REPLACE_FIELDS) | set(_REPLACE_OTHER)
        unknown = set(changes) - allowed
        if unknown:
            raise ConfigError(f"replace() got unknown keywords {sorted(unknown)}; allowed: {sorted(allowed)}",
                              source=self.source)
        self._plain()
        commands = list(self.commands)
        pid = self.profile.profile_id

        def edit(pred, **values):
            for i, c in enumerate(commands):
                if pred(c):
                    commands[i] = c.with_values(**values)

        by_command = {"profileCfg": {}, "frameCfg": {}}
        for key, value in changes.items():
            if key in _REPLACE_FIELDS:
                command, name = _REPLACE_FIELDS[key]
                field = _field(command, name)
                try:
                    by_command[command][name] = field.from_si(value, command=command, source=self.source)
                except ConfigError as exc:  # name the keyword the caller wrote
                    raise ConfigError(exc.message.replace(f"{field.si} =", f"{key} =", 1), source=self.source,
                                      command=command, field=name) from None
        if "rx_gain_db" in changes:
            code = int(self.profile.rx_gain_code)
            by_command["profileCfg"]["rxGain"] = (code & ~0x3F) | (int(changes["rx_gain_db"]) & 0x3F)
        if by_command["profileCfg"]:
            edit(lambda c: c.name == "profileCfg" and int(c["profileId"]) == pid, **by_command["profileCfg"])
        if by_command["frameCfg"]:
            edit(lambda c: c.name == "frameCfg", **by_command["frameCfg"])
        if "iq_swap" in changes:
            edit(lambda c: c.name == "adcbufCfg", SampleSwap=int(bool(changes["iq_swap"])))
        if "rx_channels" in changes:
            mask = 0
            for r in changes["rx_channels"]:
                if not 0 <= int(r) <= 3:
                    raise ConfigError(f"rx_channels entry {r} is outside the allowed range [0, 3]",
                                      source=self.source, command="channelCfg", field="rxChannelEn")
                mask |= 1 << int(r)
            edit(lambda c: c.name == "channelCfg", rxChannelEn=mask)
        if "tx_order" in changes:
            order = [int(t) for t in changes["tx_order"]]
            if not order or any(not 0 <= t <= 2 for t in order):
                raise ConfigError(f"tx_order = {tuple(order)} must hold 1 to 512 entries in [0, 2]",
                                  source=self.source, command="chirpCfg", field="txEnable")
            start = self.frame.chirp_start
            # the chirpCfg that defines the frame's first chirp (the last definition counts)
            template = next(c for c in reversed(commands)
                            if c.name == "chirpCfg" and c["startIdx"] <= start <= c["endIdx"])
            chirp_cmds = [template.with_values(startIdx=k, endIdx=k, profileId=pid, txEnable=1 << t)
                          for k, t in enumerate(order)]
            commands = [c for c in commands if c.name != "chirpCfg"]
            commands += chirp_cmds
            mask = 0
            for t in order:
                mask |= 1 << t
            edit(lambda c: c.name == "channelCfg", txChannelEn=mask)
            edit(lambda c: c.name == "frameCfg", chirpStartIdx=0, chirpEndIdx=len(order) - 1)
            edit(lambda c: c.name == "bpmCfg", enabled=0, chirp0Idx=0, chirp1Idx=min(1, len(order) - 1))
        device = changes.get("device", self.device)
        return RadarConfig(commands, source=self.source, device=device)

    def subframe(self, k: int) -> "RadarConfig":
        """Subframe ``k`` of an advanced frame as a plain-frame config.

        The subframe's chirps and loops become a ``frameCfg`` whose period is
        the whole advanced frame (the rate at which that subframe repeats);
        processing commands for subframe ``k`` or all subframes are kept (with
        ``subFrameIdx -1``).
        """
        if not self.is_advanced:
            raise ConfigError("subframe() needs an advanced frame config (advFrameCfg)", source=self.source)
        subframes = {s.index: s for s in self.subframes}
        if k not in subframes:
            raise ConfigError(f"subframe = {k} is outside the allowed range [0, {len(subframes) - 1}]",
                              source=self.source, command="subFrameCfg")
        s = subframes[k]
        if s.n_bursts != 1 or s.n_bursts_in_loops != 1:
            raise ConfigError(f"subframe {k} has {s.n_bursts} bursts; only 1 burst per subframe is supported",
                              source=self.source, command="subFrameCfg", field="numOfBurst")
        adv = self.advanced_frame
        period = sum(v.period_s for v in self.subframes)
        commands = []
        for c in self.commands:
            if c.name in ("advFrameCfg", "subFrameCfg"):
                continue
            if c.name == "dfeDataOutputMode":
                commands.append(c.with_values(modeType=1))
                continue
            idx = c.subframe
            if idx is not None:
                if idx not in (-1, k):
                    continue
                c = c.with_values(subFrameIdx=-1)
            commands.append(c)
        frame = Command("frameCfg", (0,) * len(_schema.COMMANDS["frameCfg"][0].fields), "any")
        commands.append(frame.with_si(chirp_start=s.chirp_start, chirp_end=s.chirp_start + s.n_chirps - 1,
                                      n_loops=s.n_loops, n_frames=adv.n_frames, period_s=period,
                                      trigger_select=adv.trigger_select, trigger_delay_s=adv.trigger_delay_s))
        return RadarConfig(commands, source=f"{self.source}[subframe {k}]", device=self.device)

    # ------------------------------------------------------------- summaries

    SUMMARY_KEYS = (
        "n_tx", "n_rx", "n_virtual", "tx_order", "rx_channels", "n_loops", "n_samples", "chirps_per_frame",
        "n_frames", "start_frequency_hz", "slope_hz_per_s", "sample_rate_hz", "idle_time_s", "adc_start_time_s",
        "ramp_end_time_s", "bandwidth_hz", "center_frequency_hz", "wavelength_m", "range_resolution_m",
        "max_range_m", "chirp_period_s", "max_velocity_mps", "velocity_resolution_mps", "frame_period_s",
        "active_frame_time_s", "duty_cycle", "frame_bytes", "complex_adc", "adc_bits", "iq_swap", "rx_gain_db",
    )

    def summary(self) -> dict:
        """Derived quantities as a JSON-ready dict (SI units).

        For an advanced frame the frame-level keys are ``None`` and
        ``"subframes"`` holds one summary per subframe.
        """
        out = {"source": self.source, "device": self.device, "sdk_dialect": self.sdk_dialect,
               "advanced_frame": self.is_advanced}
        for key in self.SUMMARY_KEYS:
            try:
                value = getattr(self, key)
            except ConfigError:
                value = None
            out[key] = list(value) if isinstance(value, tuple) else value
        if self.is_advanced:
            out["subframes"] = []
            for k in sorted(s.index for s in self.subframes):
                try:
                    out["subframes"].append(self.subframe(k).summary())
                except FmcwError as exc:
                    out["subframes"].append({"error": str(exc)})
        out["cfar_range_threshold_db"] = _get(lambda: self.processing.cfar_range.threshold_db)
        out["cfar_doppler_threshold_db"] = _get(lambda: self.processing.cfar_doppler.threshold_db)
        out["clutter_removal"] = _get(lambda: self.processing.clutter_removal)
        out["unknown_commands"] = [c.name for c in self.unknown_commands]
        out["warnings"] = list(self.warnings)
        return out




#: What :func:`~fmcw.config.resolved.resolve` gives a RadarConfig: the parts and the typed views.
_RESOLVED_NAMES = tuple(f.name for f in fields(Resolved) if f.name != "notes")

#: Each quantity of :attr:`RadarConfig.SUMMARY_KEYS` (``fmcw config show``'s keys) is a read-only attribute:
#: the field of that name of this part.
ALIASES = {
    "n_tx": "tdm", "n_rx": "layout", "n_virtual": "tdm", "tx_order": "timing", "rx_channels": "layout",
    "n_loops": "tdm", "n_samples": "adc", "chirps_per_frame": "tdm", "start_frequency_hz": "sweep",
    "slope_hz_per_s": "sweep", "sample_rate_hz": "adc", "idle_time_s": "profile", "adc_start_time_s": "profile",
    "ramp_end_time_s": "profile", "bandwidth_hz": "sweep", "center_frequency_hz": "sweep",
    "wavelength_m": "sweep", "range_resolution_m": "sweep", "max_range_m": "sweep", "chirp_period_s": "sweep",
    "max_velocity_mps": "sweep", "velocity_resolution_mps": "sweep", "frame_period_s": "tdm",
    "active_frame_time_s": "tdm", "duty_cycle": "tdm", "frame_bytes": "adc", "complex_adc": "layout",
    "adc_bits": "layout", "iq_swap": "layout", "rx_gain_db": "sweep",
}


def _alias(name, part):
    return property(operator.attrgetter(f"{part}.{name}"), doc=f"``cfg.{part}.{name}``")


for _name, _part_name in ALIASES.items():
    setattr(RadarConfig, _name, _alias(_name, _part_name))
del _name, _part_name


def _unknown_attribute(owner, name) -> str:
    """The AttributeError message for ``name``: the parts that hold a field of that name, or close names."""
    holders = [part for part, kind in PART_TYPES.items() if name in {f.name for f in fields(kind)}]
    if holders:
        where = " or ".join(f"cfg.{part}.{name}" for part in holders)
        return f"{owner!r} object has no attribute {name!r}; it is a field of a profile part: {where}"
    known = set(dir(RadarConfig)) | set(_RESOLVED_NAMES)
    close = difflib.get_close_matches(name, sorted(n for n in known if not n.startswith("_")), n=3)
    hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return (f"{owner!r} object has no attribute {name!r}{hint} (the profile's parts: "
            f"{', '.join(PARTS)})")


def _rebuild(commands, source, device, notes):
    """Unpickle a :class:`RadarConfig` (resolved again from its commands)."""
    return RadarConfig(commands, source=source, device=device, warnings=notes, _parsed=True)


def _strip_path(message, path):
    """``message`` of :mod:`fmcw.untrusted` without the path (a ConfigError names its source itself)."""
    return message.replace(f" {path} ", " ", 1)


def _get(fn):
    try:
        return fn()
    except (AttributeError, ConfigError):
        return None


def load_config(path_or_config=None, **kwargs) -> RadarConfig:
    """A :class:`RadarConfig` from a path, or the packaged default when ``None``.

    A :class:`RadarConfig` passed in is returned as it is.
    """
    if path_or_config is None:
        return RadarConfig.default()
    if isinstance(path_or_config, RadarConfig):
        return path_or_config
    return RadarConfig.from_file(path_or_config, **kwargs)
