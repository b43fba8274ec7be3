"""``fmcw process`` (capture -> point clouds) and ``fmcw plot`` (one frame's maps).

- ``fmcw process CAPTURE [--cfg CFG] [--format F] [--frames A:B] -o POINTS.npz``
  writes one array per point field plus frame offsets
  (:func:`fmcw.pointcloud.save_npz`); ``--json-lines`` prints one JSON object
  per frame instead (``frame``, ``timestamp_s``, ``points``: a list of
  objects with the point-field keys), after a first header line
  ``{"provenance": {...}}`` (the record the NPZ stores as ``provenance``:
  source, profile text, chain settings, mounting, toolkit version; see
  :mod:`fmcw.provenance`). A progress bar goes to stderr.
- ``fmcw plot CAPTURE [--cfg CFG] --frame K --kind range|range-doppler|
  range-azimuth|points -o FIG.png``: one frame of a capture.
- ``fmcw plot POINTS.npz [--frames A:B] --kind top|side|3d [--color
  velocity|snr] [--gif] [--overlay OTHER.npz] -o FIG.png``: the clouds of a
  point file (:func:`fmcw.plotting.plot_point_file`), with another radar's
  in the same axes; chosen when the input is an NPZ. A capture's ``--kind
  points`` is drawn the same way, ``--view top|side|3d``.

Without ``--cfg`` the capture's own profile is used (its sidecar, or the
registry's for a registered file: :func:`fmcw.capture.find_capture_profile`);
without one, or when the capture's size does not fit the profile, the command
refuses with exit 2; a ``--cfg`` that contradicts the capture's own profile is refused too (both named),
unless ``--cfg-overrides-sidecar``. The summary on stderr says where the profile came from.
Processing settings come from the profile; ``--no-clutter-removal``, ``--pfa`` and
``--extended-velocity`` override the common ones.
"""

from __future__ import annotations

import json
import math
import sys

from ..errors import ParameterError
from ..plotting import CAPTURE_KINDS, KINDS
from .options import CAPTURE_LIMITS, add_cfg_override_option, add_limit_options, progress_bar

__all__ = ["register", "add_chain_options", "chain_options", "mounting_from_args"]

_FORMATS = ("studio", "cli", "packets", "pcap", "compressed")
_KINDS = CAPTURE_KINDS
_POINT_KINDS = KINDS


def _common(p):
    p.add_argument("capture", metavar="CAPTURE", help="capture file (any part of a split capture)")
    add_chain_options(p)


def add_chain_options(p):
    """The profile, reader, chain, mounting and limit options of ``fmcw process`` (also ``fmcw archive process``)."""
    add_limit_options(p, CAPTURE_LIMITS)
    p.add_argument("--cfg", help="chirp profile (default: the capture's own, from its sidecar CAPTURE.json or "
                                 "the dataset registry; without one the command refuses)")
    add_cfg_override_option(p)
    p.add_argument("--format", choices=_FORMATS, help="capture format (default: detected from the file)")
    p.add_argument("--device", help="chip family for the lane layout (default xwr16xx)")
    p.add_argument("--iq-order", choices=("i-first", "q-first"), help="recorded I/Q order (default: the profile's)")
    p.add_argument("--board", help="antenna geometry, e.g. AWR1642BOOST (default: from the profile)")
    p.add_argument("--no-clutter-removal", action="store_true", help="keep static reflectors")
    p.add_argument("--no-peak-grouping", action="store_true",
                   help="keep every CFAR detection, not only local maxima (denser clouds of extended targets, "
                        "as the simulated pose dataset is processed)")
    p.add_argument("--pfa", type=float, help="linear-domain CFAR for this false-alarm probability")
    p.add_argument("--extended-velocity", action="store_true", help="TI's extendedMaxVelocity hypothesis test")
    m = p.add_argument_group("mounting", "where the board sits: points come out in world axes "
                             "(default: the board frame)")
    m.add_argument("--position-m", metavar="X,Y,Z", help="board position in world metres")
    m.add_argument("--yaw-deg", type=float, default=0.0, help="boresight turned towards +x")
    m.add_argument("--pitch-deg", type=float, default=0.0, help="boresight raised")
    m.add_argument("--roll-deg", type=float, default=0.0,
                   help="turned about boresight; -90 is the paper's R-2, whose azimuth measures elevation")


def register(sub) -> None:
    """Add ``fmcw process`` and ``fmcw plot``."""
    p = sub.add_parser("process", help="process a capture into point clouds",
                       description="Run the radar chain over a DCA1000 capture: one point cloud per frame.")
    _common(p)
    p.add_argument("--frames", help="frames A:B (a slice of the complete frames, e.g. 0:100, -10:, 3)")
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("-o", "--output", metavar="POINTS.npz", help="write the clouds as NPZ")
    out.add_argument("--json-lines", action="store_true", help="print one JSON object per frame")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_process)

    p = sub.add_parser("plot", help="plot one frame of a capture, or the clouds of a point file",
                       description="A capture: plot one frame (range profile, range-Doppler map, range-azimuth "
                                   "map or points). A point file (.npz from fmcw process, board stream or board "
                                   "parse): top, side or 3-D view of its clouds with the radar and its field of "
                                   "view, coloured by velocity or SNR, optionally a GIF over frames.")
    _common(p)
    p.add_argument("--frame", type=int, default=0, help="capture: frame index (default 0; negative from the end)")
    p.add_argument("--frames", help="point file: frames A:B to draw (positions in the file; default all)")
    p.add_argument("--kind", choices=_KINDS + _POINT_KINDS, default=None,
                   help="capture: range, range-doppler (default), range-azimuth, points; "
                        "point file: top (default), side, 3d")
    p.add_argument("--view", choices=_POINT_KINDS, default="top",
                   help="capture --kind points: top (default), side or 3d view (R-2, turned 90 degrees, measures "
                        "elevation: draw it from the side)")
    p.add_argument("--overlay", action="append", default=[], metavar="POINTS.npz",
                   help="point file: another radar's point file drawn in the same axes (e.g. R-2's over R-1's), "
                        "frames matched by number; repeatable")
    p.add_argument("--color", choices=("velocity", "snr"), default="velocity",
                   help="points: colour by radial velocity (diverging, centred on 0, at least +-0.5 m/s; "
                        "default) or SNR")
    p.add_argument("--gif", action="store_true", help="point file: a GIF over the frames (-o FIG.gif)")
    p.add_argument("-o", "--output", required=True, metavar="FIG.png", help="output image")
    add_limit_options(p, ("max_points", "max_array_bytes"))  # --max-frames came with the capture limits
    p.set_defaults(func=_plot)


def _setup(args):
    """``(cfg, chain, cap)``: the capture opened with its own profile (``cap.profile``), refusing one without."""
    from ..capture import open_capture_with_profile
    from ..chain import Chain

    cap, prof = open_capture_with_profile(args.capture, args.cfg, format=args.format, iq_order=args.iq_order,
                                          device=args.device, overrides_sidecar=args.cfg_overrides_sidecar)
    for note in prof.notes:
        print(f"fmcw: warning: {note}", file=sys.stderr)
    cfg = prof.config
    try:
        chain = Chain(cfg, args.board, mounting=_mounting(args), **chain_options(args))
    except BaseException:
        cap.close()
        raise
    return cfg, chain, cap


def mounting_from_args(args):
    """The :class:`fmcw.boards.Mounting` the mounting options ask for (None: the board frame)."""
    return _mounting(args)


def chain_options(args) -> dict:
    """The :class:`fmcw.chain.Chain` keywords that the options of :func:`add_chain_options` ask for."""
    options = {}
    if args.no_clutter_removal:
        options["clutter_removal"] = False
    if args.no_peak_grouping:
        options["peak_grouping"] = False
    if args.pfa is not None:
        options["cfar_pfa"] = args.pfa
    if args.extended_velocity:
        options["extended_max_velocity"] = True
    return options


def _mounting(args):
    """A :class:`fmcw.boards.Mounting` from the options, or None for the board frame."""
    from ..boards import Mounting

    for option in ("yaw_deg", "pitch_deg", "roll_deg"):
        value = getattr(args, option)
        if not math.isfinite(value):
            raise ParameterError(f"--{option.replace('_', '-')} = {value!r} must be a finite number of degrees")
    if args.position_m is None and not (args.yaw_deg or args.pitch_deg or args.roll_deg):
        return None
    position = (0.0, 0.0, 0.0)
    if args.position_m is not None:
        try:
            position = tuple(float(v) for v in args.position_m.split(","))
        except ValueError:
            position = ()
        if len(position) != 3:
            raise ParameterError(f"--position-m = {args.position_m!r} must be three numbers X,Y,Z in metres")
        if not all(math.isfinite(v) for v in position):
            raise ParameterError(f"--position-m = {args.position_m!r} must be three finite numbers X,Y,Z in metres")
    return Mounting(position_m=position, yaw_deg=args.yaw_deg, pitch_deg=args.pitch_deg, roll_deg=args.roll_deg)


def _process(args) -> int:
    from ..chain import FrameLoop, process_frames
    from ..pointcloud import save_npz
    from ..provenance import chain_provenance
    from .capture_cmd import parse_frames

    _cfg, chain, cap = _setup(args)
    provenance = chain_provenance(chain, source=args.capture, producer="fmcw process")
    with cap:
        if args.json_lines:
            sys.stdout.write(json.dumps({"provenance": provenance}) + "\n")
        frames = parse_frames(args.frames, cap.n_complete_frames)
        if not len(frames):
            raise ParameterError(f"--frames = {args.frames!r} selects none of the {cap.n_complete_frames} complete "
                                 f"frames of {args.capture}")
        clouds = []
        loop = FrameLoop(chain)
        with progress_bar(len(frames), "frame", args.quiet or args.json_lines) as bar:
            for f in process_frames(cap, chain, frames, loop=loop):
                if args.json_lines:
                    sys.stdout.write(json.dumps(f.cloud.to_json_dict()) + "\n")
                else:
                    clouds.append(f.cloud)
                bar.update(1)
        damaged, n_points = loop.damaged, loop.n_points
        if not frames:
            raise ParameterError(f"{args.capture}: no complete frame to process"
                                 + (f" in --frames {args.frames}" if args.frames else "")
                                 + (f"; nothing written to {args.output}" if args.output else ""))
        if not args.json_lines:
            save_npz(args.output, clouds, provenance=provenance)
        if not args.quiet:
            notes = [f"{len(frames)} frames, {n_points} points", f"profile: {cap.profile.source}"]
            if damaged:
                notes.append(f"{damaged} frame(s) with lost data, zero-filled")
            if cap.trailing_bytes:
                notes.append(f"{cap.trailing_bytes} trailing bytes of a truncated frame skipped")
            print("fmcw process: " + "; ".join(notes), file=sys.stderr)
    return 0


def _is_point_file(path) -> bool:
    """True for an NPZ (a zip archive: ``PK`` magic) given to ``fmcw plot``."""
    from ..untrusted import open_untrusted

    with open_untrusted(path, what="input") as handle:
        return handle.read(4) == b"PK\x03\x04"


def _plot(args) -> int:
    if _is_point_file(args.capture):
        return _plot_points(args)
    if args.kind in _POINT_KINDS:
        raise ParameterError(f"--kind {args.kind} draws a point file (.npz), but {args.capture} is a capture; "
                             f"for a capture use --kind {'|'.join(_KINDS)}")
    if args.frames is not None or args.gif or args.overlay:
        raise ParameterError("--frames, --gif and --overlay draw point files; for a capture give one --frame")
    if args.view != "top" and args.kind != "points":
        raise ParameterError(f"--view {args.view} draws --kind points; --kind {args.kind or 'range-doppler'} has "
                             "one view")
    args.kind = args.kind or "range-doppler"
    return _plot_capture(args)


def _plot_points(args) -> int:
    from ..plotting import plot_point_file
    from .capture_cmd import parse_frames

    if args.kind in _KINDS:
        raise ParameterError(f"--kind {args.kind} draws a capture, but {args.capture} is a point file; "
                             f"use --kind {'|'.join(_POINT_KINDS)}")
    if args.view != "top":
        raise ParameterError("--view is for a capture's --kind points; for a point file use --kind top|side|3d")
    done = plot_point_file(args.capture, args.output, frames=lambda n: parse_frames(args.frames, n),
                           kind=args.kind or "top", color=args.color, gif=args.gif, overlays=args.overlay)
    print(f"wrote {done['output']}: {done['n_frames']} frames, {done['n_points']} points", file=sys.stderr)
    return 0


def _plot_capture(args) -> int:
    from ..plotting import plot_capture_frame

    _cfg, chain, cap = _setup(args)
    with cap:
        plot_capture_frame(cap, chain, args.output, frame=args.frame, kind=args.kind, title=args.capture,
                           view=args.view, color=args.color)
    return 0
