"""TI mmWave chirp profiles: :class:`RadarConfig`, parsed from and written to ``.cfg`` text.

>>> from fmcw.config import RadarConfig, load_config
>>> cfg = load_config(None)          # the packaged mm-Pose AWR1642 profile
>>> round(cfg.bandwidth_hz / 1e9, 2), round(cfg.tdm.frame_rate_hz)
(3.07, 20)
"""

from .devices import DEVICES, DeviceLimits, get_device
from .radar import (
    DEFAULT_PROFILE,
    AdvancedFrame,
    AoaFov,
    Processing,
    Timing,
    Adc,
    Layout,
    Tdm,
    Sweep,
    CalibDcRangeSig,
    CfarSettings,
    Chirp,
    Command,
    ConfigWarning,
    Frame,
    MultiObjBeamForming,
    PeakGrouping,
    Profile,
    RadarConfig,
    SubFrame,
    load_config,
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
    "DeviceLimits",
    "DEVICES",
    "get_device",
    "DEFAULT_PROFILE",
]
