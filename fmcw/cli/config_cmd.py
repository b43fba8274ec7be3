"""``fmcw config``: inspect and normalise TI mmWave chirp profiles.

``fmcw config show [FILE.cfg] [--json] [--device D]`` prints the derived
quantities (the packaged mm-Pose profile when FILE is left out);
``fmcw config write [FILE.cfg] [-o OUT]`` writes the profile back in board
order.
"""

from __future__ import annotations

import json
import sys

from .options import PROFILE_LIMITS, add_limit_options
from .options import require_ascii  # shared with hw.cli (sending a profile to a board)

__all__ = ["register", "format_table", "require_ascii"]

#: (key, label, unit, scale, format) rows of the table
_ROWS = (
    ("tx_order", "TX order (TDM)", "", None, None),
    ("n_tx", "TDM slots (TX)", "", None, "d"),
    ("n_rx", "RX channels", "", None, "d"),
    ("n_virtual", "virtual channels", "", None, "d"),
    ("n_loops", "loops per frame", "", None, "d"),
    ("n_samples", "ADC samples per chirp", "", None, "d"),
    ("chirps_per_frame", "chirps per frame", "", None, "d"),
    ("n_frames", "frames (0 = endless)", "", None, "d"),
    ("start_frequency_hz", "start frequency", "GHz", 1e-9, ".4f"),
    ("slope_hz_per_s", "slope", "MHz/us", 1e-12, ".4g"),
    ("sample_rate_hz", "sample rate", "Msps", 1e-6, ".4g"),
    ("idle_time_s", "idle time", "us", 1e6, ".4g"),
    ("adc_start_time_s", "ADC start time", "us", 1e6, ".4g"),
    ("ramp_end_time_s", "ramp end time", "us", 1e6, ".4g"),
    ("bandwidth_hz", "sampled bandwidth", "MHz", 1e-6, ".2f"),
    ("center_frequency_hz", "centre frequency", "GHz", 1e-9, ".4f"),
    ("wavelength_m", "wavelength", "mm", 1e3, ".4f"),
    ("range_resolution_m", "range resolution", "m", 1.0, ".4f"),
    ("max_range_m", "maximum range", "m", 1.0, ".3f"),
    ("chirp_period_s", "chirp period", "us", 1e6, ".4g"),
    ("max_velocity_mps", "maximum velocity", "m/s", 1.0, ".3f"),
    ("velocity_resolution_mps", "velocity resolution", "m/s", 1.0, ".4f"),
    ("frame_period_s", "frame period", "ms", 1e3, ".4g"),
    ("active_frame_time_s", "active frame time", "ms", 1e3, ".4g"),
    ("duty_cycle", "duty cycle", "%", 100.0, ".1f"),
    ("frame_bytes", "bytes per frame (DCA1000)", "B", None, "d"),
    ("complex_adc", "complex ADC", "", None, None),
    ("adc_bits", "ADC bits", "", None, "d"),
    ("iq_swap", "Q before I (SampleSwap)", "", None, None),
    ("rx_gain_db", "RX gain", "dB", None, "d"),
    ("cfar_range_threshold_db", "CFAR range threshold", "dB", 1.0, ".2f"),
    ("cfar_doppler_threshold_db", "CFAR Doppler threshold", "dB", 1.0, ".2f"),
    ("clutter_removal", "static clutter removal", "", None, None),
)


def _cell(value, scale, fmt):
    if value is None:
        return "-"
    if isinstance(value, (list, tuple)):
        return " ".join(str(v) for v in value)
    if isinstance(value, bool) or fmt is None:
        return str(value)
    if scale is not None:
        value = value * scale
    return format(value, fmt)


def format_table(summary: dict, indent: str = "") -> str:
    """A readable table of :meth:`RadarConfig.summary`."""
    lines = []
    width = max(len(label) for _, label, *_ in _ROWS)
    for key, label, unit, scale, fmt in _ROWS:
        if key not in summary:
            continue
        text = _cell(summary[key], scale, fmt)
        lines.append(f"{indent}{label:<{width}}  {text} {unit}".rstrip())
    return "\n".join(lines)


def _ascii_comment(line: str) -> str:
    """A comment line made ASCII (a non-ASCII file name in the header is escaped, not refused)."""
    return line.encode("ascii", "backslashreplace").decode("ascii")


def _show(args) -> int:
    from ..config import RadarConfig

    if args.file is None:
        cfg = RadarConfig.default()
    else:
        cfg = RadarConfig.from_file(args.file, device=args.device, strict=args.strict, warn=False)
    summary = cfg.summary()
    if args.json:
        print(json.dumps(summary, indent=None if args.compact else 2))
        return 0
    head = f"{cfg.source}"
    extra = []
    if cfg.device:
        extra.append(f"device {cfg.device}")
    if cfg.sdk_dialect:
        extra.append(f"SDK {cfg.sdk_dialect} syntax")
    print(head + (f" ({', '.join(extra)})" if extra else ""))
    if cfg.is_advanced:
        print(f"advanced frame: {len(cfg.subframes)} subframes, {cfg.n_frames} frames (0 = endless)")
        for k, sub in enumerate(summary.get("subframes", [])):
            print(f"\nsubframe {k}:")
            if "error" in sub:
                print(f"  {sub['error']}")
            else:
                print(format_table(sub, indent="  "))
    else:
        print(format_table(summary))
    if summary["unknown_commands"]:
        print(f"unknown commands (kept verbatim): {' '.join(summary['unknown_commands'])}")
    for note in cfg.warnings:
        print(f"warning: {note}", file=sys.stderr)
    return 0


def _write(args) -> int:
    from ..config import RadarConfig

    cfg = RadarConfig.default() if args.file is None else RadarConfig.from_file(args.file, device=args.device,
                                                                                  warn=False)
    require_ascii(cfg)
    lines = cfg.to_text(header=not args.no_header, start=not args.no_start).split("\n")
    text = "\n".join(_ascii_comment(ln) if ln.startswith("%") else ln for ln in lines)
    if args.output in (None, "-"):
        sys.stdout.write(text)
    else:
        from ..atomicio import atomic_output

        with atomic_output(args.output, "w", what="-o", encoding="ascii", newline="\n") as handle:
            handle.write(text)
    for note in cfg.warnings:
        print(f"warning: {note}", file=sys.stderr)
    return 0


def register(subparsers) -> None:
    """Add ``fmcw config show`` and ``fmcw config write``."""
    parser = subparsers.add_parser("config", help="inspect TI mmWave chirp profiles (.cfg)",
                                   description="Inspect and normalise TI mmWave CLI chirp profiles.")
    sub = parser.add_subparsers(dest="config_command", metavar="ACTION")
    sub.required = True

    show = sub.add_parser("show", help="print the derived quantities of a profile",
                          description="Print the derived quantities of a chirp profile (SI units in --json).")
    show.add_argument("file", nargs="?", default=None, metavar="FILE.cfg",
                      help="profile to read (default: the packaged mm-Pose AWR1642 profile)")
    show.add_argument("--json", action="store_true", help="print one JSON object")
    show.add_argument("--compact", action="store_true", help="with --json: on one line")
    show.add_argument("--device", default=None, help="chip family whose limits to check, e.g. xwr16xx")
    show.add_argument("--strict", action="store_true",
                      help="refuse number fields with trailing characters (the firmware reads their prefix)")
    add_limit_options(show, PROFILE_LIMITS)
    show.set_defaults(func=_show)

    write = sub.add_parser("write", help="write a profile back in board order",
                           description="Parse a profile and write it back in the order a board expects.")
    write.add_argument("file", nargs="?", default=None, metavar="FILE.cfg",
                       help="profile to read (default: the packaged mm-Pose AWR1642 profile)")
    write.add_argument("-o", "--output", default=None, help="output file (default: stdout)")
    write.add_argument("--device", default=None, help="chip family whose limits to check")
    write.add_argument("--no-header", action="store_true", help="no leading comment line")
    write.add_argument("--no-start", action="store_true", help="leave out the final sensorStart")
    add_limit_options(write, PROFILE_LIMITS)
    write.set_defaults(func=_write)
