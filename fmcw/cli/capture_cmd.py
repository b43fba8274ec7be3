"""``fmcw capture info`` and ``fmcw capture export``.

- ``fmcw capture info FILE [--cfg CFG] [--format F] [--flat] [--json]``: frames,
  complete frames, trailing bytes, lost/duplicate/out-of-order/corrupt
  packets, the format and where the profile came from. FILE may also be an
  array written by ``capture export``.
- ``fmcw capture export FILE [--cfg CFG] [--format F] [--iq-order O]
  [--frames A:B] -o OUT.npy``: complex64 ``(frames, loops, tx, rx, samples)``,
  with the profile beside it (``OUT.npy.cfg`` and the sidecar
  ``OUT.npy.json``, :mod:`fmcw.capture.profile`); with ``--flat`` the flat
  complex sample stream (recorded order after the lane layout's I/Q pairing)
  as a 1-D array, which needs no profile.

Without ``--cfg`` the capture's own profile is used: the sidecar beside it
(``fmcw simulate``, ``capture record`` and ``capture export`` write one), or
the registry's for a registered file. With neither the command refuses (exit
2) and names the profile it needs; it also refuses a capture whose size does
not fit the profile (no complete frame, or not the size its sidecar records),
a ``--cfg`` that contradicts its sidecar (unless ``--cfg-overrides-sidecar``)
and a data-port recording (``fmcw board parse`` reads those).

- ``fmcw capture compress FILE [--cfg CFG] -o OUT [--decompress]``: a
  lossless compressed capture (:mod:`fmcw.capture.compressed`) with its
  profile and sidecar; every reader takes OUT as a capture. ``--decompress``
  restores the original bytes, checked against the sidecar's SHA-256.

``fmcw capture record`` comes from :func:`hw.cli.add_record_parser`, which
:data:`fmcw.cli.commands.COMMANDS` adds under ``fmcw capture``.
"""

from __future__ import annotations

import json
import sys

from ..errors import FmcwError, ParameterError
from .options import CAPTURE_LIMITS, add_cfg_override_option, add_limit_options, progress_bar

__all__ = ["register", "parse_frames"]

_FORMATS = ("studio", "cli", "packets", "pcap", "compressed")
_CFG_HELP = ("chirp profile (default: the capture's own, from its sidecar FILE.json or the dataset registry; "
             "without one the command refuses)")


def _common(p, cfg_help):
    p.add_argument("file", metavar="FILE", help="capture file (any part of a split capture)")
    p.add_argument("--cfg", help=cfg_help)
    add_cfg_override_option(p)
    p.add_argument("--format", choices=_FORMATS, help="capture format (default: detected from the file)")
    p.add_argument("--device", help="chip family for the lane layout: xwr16xx (default), xwr18xx, xwr68xx, "
                                    "xwr64xx (2-lane) or xwr14xx, xwr12xx (4-lane)")
    p.add_argument("--iq-order", choices=("i-first", "q-first"),
                   help="recorded I/Q order (default: the profile's adcbufCfg sample swap; i-first without one)")
    p.add_argument("--port", type=int, default=4098, help="UDP port of the ADC data in pcap files (default 4098)")
    p.add_argument("--flat", action="store_true",
                   help="ignore frames: the flat sample stream only, which needs no profile (lane layout from "
                        "--device and --iq-order)")
    add_limit_options(p, CAPTURE_LIMITS)


def register(sub) -> None:
    parser = sub.add_parser("capture", help="DCA1000 raw ADC captures: info, export",
                            description="Read DCA1000EVM captures: mmWave Studio adc_data.bin, DCA1000 CLI "
                                        "<prefix>_Raw_<n>.bin, packet logs, pcap/pcapng of UDP port 4098.")
    csub = parser.add_subparsers(dest="capture_command", metavar="ACTION")
    csub.required = True

    p = csub.add_parser("info", help="frames, truncation and packet loss of a capture")
    _common(p, _CFG_HELP)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_info)

    p = csub.add_parser("export", help="write a capture as a complex64 .npy array")
    _common(p, _CFG_HELP)
    p.add_argument("--frames", help="frames A:B (Python slice of the complete frames, e.g. 0:10, -5:, 3)")
    p.add_argument("--allow-partial", action="store_true",
                   help="also export a truncated last frame (zero-padded)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.npy", help="output .npy file")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_export)

    from ..capture.compressed import DEFAULT_LEVEL
    from ..capture.compression import DEFAULT_PREDICTION, PREDICTIONS

    p = csub.add_parser("compress", help="lossless compressed capture (and back with --decompress)",
                        description="Write CAPTURE as a lossless compressed capture OUT (mean-chirp prediction + "
                                    "zigzag + byte shuffle + zstd per byte plane, raw where zstd saves < 10 %, frames decodable one at a time) with OUT.cfg and OUT.json; with "
                                    "--decompress write the original raw bytes back, checked against the "
                                    "sidecar's SHA-256.")
    p.add_argument("file", metavar="CAPTURE", help="raw capture (Studio or DCA1000 CLI; any part of a split one)")
    p.add_argument("--cfg", help=_CFG_HELP)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="output capture file")
    p.add_argument("--decompress", action="store_true", help="CAPTURE is compressed: restore its raw bytes")
    p.add_argument("--level", type=int, default=DEFAULT_LEVEL,
                   help=f"zstd level, 1 to 22 (default {DEFAULT_LEVEL}: higher levels gain under 1 %% on radar data; "
                        "the high bytes take at least level 3)")
    p.add_argument("--predict", choices=PREDICTIONS, default=DEFAULT_PREDICTION,
                   help=f"prediction subtracted before zigzag (default {DEFAULT_PREDICTION}: each TX's mean chirp "
                        "over the frame, chosen by the README's measurements)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    add_limit_options(p, CAPTURE_LIMITS)
    p.set_defaults(func=_compress)


def parse_frames(text, n):
    """``"A:B"`` (slice), ``"K"`` (one frame) -> range over ``n`` frames.

    Examples
    --------
    >>> parse_frames("1:3", 5), parse_frames("-1", 5), parse_frames(":", 2)
    (range(1, 3), range(4, 5), range(0, 2))
    """
    if text is None:
        return range(n)
    t = text.strip()
    try:
        if ":" in t:
            parts = t.split(":")
            if len(parts) > 3:
                raise ValueError
            vals = [int(x) if x.strip() else None for x in parts]
            return range(*slice(*vals).indices(n))
        k = int(t)
    except ValueError:
        raise ParameterError(f"--frames = {text!r} is not a frame range like 0:10, 5: or 3") from None
    kk = k + n if k < 0 else k
    if not 0 <= kk < n:
        raise ParameterError(f"--frames = {text!r} is outside the allowed range [{-n}, {n - 1}]")
    return range(kk, kk + 1)


def _open(args):
    """``(Capture, CaptureProfile)``; the profile is None with ``--flat``."""
    from ..capture import check_capture_input, open_capture, open_capture_with_profile

    if args.flat:
        if args.cfg is not None:
            raise ParameterError("--flat reads the sample stream without frames: leave out --cfg")
        check_capture_input(args.file)
        return open_capture(args.file, None, format=args.format, iq_order=args.iq_order, device=args.device,
                            port=args.port), None
    return open_capture_with_profile(args.file, args.cfg, format=args.format, iq_order=args.iq_order,
                                     device=args.device, port=args.port, overrides_sidecar=args.cfg_overrides_sidecar)


def _warn_notes(prof) -> None:
    for note in prof.notes if prof is not None else ():
        print(f"fmcw: warning: {note}", file=sys.stderr)


def _is_npy(path) -> bool:
    """Whether ``path`` is a regular file that starts as a .npy array (never opens a FIFO or device blocking:
    anything else is left to the capture reader, which refuses it in one line)."""
    from ..untrusted import open_untrusted

    try:
        with open_untrusted(path, what="capture") as f:
            return f.read(6) == b"\x93NUMPY"
    except (FmcwError, OSError):
        return False


def _npy_summary(args) -> dict:
    """``capture info`` of an array written by ``capture export``: its shape against its profile."""
    import numpy as np

    from ..capture import find_capture_profile
    from ..errors import CaptureError

    if args.flat:
        raise ParameterError(f"--flat: {args.file} is an exported array, not a capture stream")
    prof = find_capture_profile(args.file, args.cfg, format="studio", overrides_sidecar=args.cfg_overrides_sidecar)
    cfg = prof.config
    try:
        with open(args.file, "rb") as f:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(f)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f".npy format version {version} is not 1.0 or 2.0")
    except (OSError, ValueError) as exc:
        raise CaptureError(f"{args.file}: not a readable .npy array: {exc}") from None
    want = (cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples)
    if dtype != np.complex64 or len(shape) != 5 or tuple(shape[1:]) != want:
        raise CaptureError(f"{args.file}: a {dtype} array of shape {tuple(shape)}; its profile ({prof.source}) "
                           f"gives complex64 frames of shape (n_frames, {', '.join(map(str, want))})"
                           + "".join(f"; {n}" for n in prof.notes))
    if shape[0] == 0:
        raise CaptureError(f"{args.file}: holds no frames (shape {tuple(shape)})")
    _warn_notes(prof)
    return {"format": "npy", "container": "npy", "paths": [str(args.file)], "n_frames": int(shape[0]),
            "n_complete_frames": int(shape[0]), "trailing_bytes": 0, "lost_packets": 0, "lost_bytes": 0,
            "frame_shape": list(shape[1:]), "dtype": "complex64", "cfg": prof.source, "profile": prof.as_dict(),
            "warnings": []}


def _info(args) -> int:
    if _is_npy(args.file):
        s = _npy_summary(args)
        if args.json:
            print(json.dumps(s, indent=2))
        else:
            for k, v in (("format", "npy (complex64 frames from fmcw capture export)"), ("files", s["paths"][0]),
                         ("profile", s["cfg"]), ("frame", f"{tuple(s['frame_shape'])} complex64"),
                         ("frames", s["n_frames"])):
                print(f"{k:<8}  {v}")
        return 0
    cap, prof = _open(args)
    with cap:
        cap.verify()  # a compressed capture: every block's CRC-32, so corrupt blocks are named with their frames
        s = cap.summary()
    _warn_notes(prof)
    s["cfg"] = prof.source if prof is not None else "none (--flat: the sample stream only)"
    s["profile"] = prof.as_dict() if prof is not None else None
    damage = _compressed_damage(s)
    if args.json:
        print(json.dumps(s, indent=2))
        if damage is not None:
            raise damage
        return 0
    rows = [
        ("format", f"{s['format']} ({s['container']})"),
        ("files", ", ".join(s["paths"])),
        ("profile", s["cfg"]),
        ("frame", f"{s['frame_shape']} int16, {s['frame_bytes']} bytes" if s.get("frame_shape") else "-"),
        ("lane layout", f"{s['lanes']}-lane, {s['iq_order']}, {'complex' if s['complex_adc'] else 'real'}"),
        ("frames", f"{s['n_frames']} ({s['n_complete_frames']} complete)"),
        ("trailing bytes", s["trailing_bytes"]),
        ("stream bytes", f"{s['stream_bytes']} ({s['n_flat_samples']} samples), from byte {s['stream_start']}"),
    ]
    if s["format"] in ("packets", "pcap"):
        rows += [
            ("packets", s["n_packets"]),
            ("lost packets", f"{s['lost_packets']} ({s['lost_bytes']} bytes zero-filled)"),
            ("damaged frames", _short_list(s["damaged_frames"])),
            ("duplicates", s["duplicate_packets"]),
            ("out of order", s["out_of_order_packets"]),
            ("corrupt", s["corrupt_packets"]),
        ]
    if s["format"] == "compressed":
        c = s["compressed"]
        rows += [("compression", f"{c['codec']} level {c['zstd_level']}: {c['compressed_bytes']} bytes, "
                                 f"{c['ratio']}x, {c['blocks']} blocks of {c['frames_per_block']} frame(s)")]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
    for w in s["warnings"]:
        print(f"warning: {w}")
    if damage is not None:
        raise damage
    return 0


def _compress(args) -> int:
    import os

    from ..capture.compression import compress_capture, decompress_capture

    if not 1 <= args.level <= 22:
        raise ParameterError(f"--level = {args.level} is outside the allowed range [1, 22]")
    try:
        total = os.path.getsize(args.file)
    except OSError:
        total = None
    with progress_bar(total, "B", args.quiet) as bar:
        if args.decompress:
            got = decompress_capture(args.file, args.output, args.cfg, bar=bar)
            msg = f"wrote {args.output}: {got['stream_bytes']} bytes, SHA-256 {got['sha256'][:16]}... as recorded"
        else:
            got = compress_capture(args.file, args.output, args.cfg, level=args.level, predict=args.predict, bar=bar)
            msg = (f"wrote {args.output}: {got['original']['stream_bytes']} bytes in {got['compressed_bytes']} "
                   f"({got['ratio']:.3f}x, {got['blocks']} blocks of {got['frames_per_block']} frame(s))")
    if not args.quiet:
        print(msg + f"; profile {args.output}.cfg, sidecar {args.output}.json", file=sys.stderr)
    return 0


def _compressed_damage(s):
    """A CaptureError naming the damaged blocks of a compressed capture's summary (None when there are none)."""
    from ..errors import CaptureError

    damaged = (s.get("compressed") or {}).get("damaged_blocks") or []
    if not damaged:
        return None
    parts = [f"block {d['block']} (frames {d['frames'][0]}-{'end' if d['frames'][1] is None else d['frames'][1]}) "
             f"{d['why']}" for d in damaged[:5]]
    more = f" and {len(damaged) - 5} more" if len(damaged) > 5 else ""
    return CaptureError(f"{s['paths'][0]}: {len(damaged)} damaged compressed block(s): " + "; ".join(parts) + more
                        + "; the other frames are readable")


def _short_list(items, limit=12):
    if not items:
        return "none"
    text = ", ".join(str(i) for i in items[:limit])
    return text + (f", ... ({len(items)} in all)" if len(items) > limit else "")


class _NpyWriter:
    """Write a C-order .npy array sequentially (no memory map: resident memory stays flat).

    Through :func:`fmcw.atomicio.atomic_output`: a temporary file beside the
    target, renamed over it once the array is complete; a failure or Ctrl-C
    removes only that temporary file (never the target, a FIFO or a device).
    """

    def __init__(self, path, shape, dtype):
        import numpy as np

        from ..atomicio import atomic_output

        self._np = np
        self.dtype = np.dtype(dtype)
        self.shape = tuple(int(n) for n in shape)
        self._left = int(np.prod(self.shape, dtype=np.int64))
        self.path = path
        self._out = atomic_output(path, "wb", what="-o")
        self._f = self._out.__enter__()
        try:
            np.lib.format.write_array_header_1_0(
                self._f, {"descr": np.lib.format.dtype_to_descr(self.dtype), "fortran_order": False,
                          "shape": self.shape})
        except BaseException:
            self._out.__exit__(*sys.exc_info())
            raise

    def write(self, block) -> None:
        a = self._np.ascontiguousarray(block, dtype=self.dtype)
        if a.size > self._left:
            raise ParameterError(f"{a.size} values written past the end of the {self.shape} array")
        self._f.write(a.tobytes())
        self._left -= a.size

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None and self._left:
            try:
                raise ParameterError(f"{self._left} values of the {self.shape} array were not written")
            except ParameterError:
                exc_type, exc, tb = sys.exc_info()
                self._out.__exit__(exc_type, exc, tb)
                raise
        return self._out.__exit__(exc_type, exc, tb)


def _export(args) -> int:
    import numpy as np

    from ..capture import adc_to_complex64, write_capture_profile
    from ..chain import FrameLoop, process_frames
    from ..errors import CaptureError

    if args.flat and args.frames is not None:
        raise ParameterError("--frames selects frames: leave out --flat (the flat sample stream has none)")
    cap, prof = _open(args)
    _warn_notes(prof)
    with cap:
        if prof is None:
            n = cap.n_flat_samples
            if n == 0:
                raise CaptureError(f"{args.file}: holds no whole sample group ({cap.stream_bytes} bytes of ADC "
                                   f"data, {cap.lane.group_bytes} bytes per group): nothing to export")
            shape = (n,)
            if n == 0:
                raise ParameterError(f"{args.file}: no samples to export; nothing written to {args.output}")
            cap.check_export(None, output=args.output)
            with _NpyWriter(args.output, shape, np.complex64) as out, progress_bar(n, "sample", args.quiet) as bar:
                pos = 0
                for block in cap.iter_flat(1 << 20):
                    m = min(len(block), n - pos)
                    out.write(adc_to_complex64(block[:m], complex_adc=cap.lane.complex_adc))
                    pos += m
                    bar.update(m)
            note = ""
        else:
            n_avail = cap.n_frames if args.allow_partial else cap.n_complete_frames
            frames = parse_frames(args.frames, n_avail)
            if not len(frames):
                raise ParameterError(f"--frames = {args.frames!r} selects none of the {n_avail} frames of "
                                     f"{args.file}")
            lay = cap.layout
            shape = (len(frames), lay.n_loops, lay.n_tx, lay.n_rx, lay.n_samples)
            if not frames:
                what = (f"--frames {args.frames} selects none of its {n_avail} frames" if n_avail else
                        f"no {'' if args.allow_partial else 'complete '}frame under its profile "
                        f"({cap.trailing_bytes} bytes of a partial frame)")
                raise ParameterError(f"{args.file}: {what}; nothing written to {args.output}")
            cap.check_export(len(frames), output=args.output, allow_partial=args.allow_partial)
            loop = FrameLoop(None)  # frames read, not processed
            with _NpyWriter(args.output, shape, np.complex64) as out, \
                    progress_bar(len(frames), "frame", args.quiet) as bar:
                for f in process_frames(cap, None, frames, allow_partial=args.allow_partial, loop=loop):
                    for part in np.array_split(f.adc, min(lay.n_loops, 1 + (f.adc.nbytes >> 23))):  # ~8 MiB
                        out.write(adc_to_complex64(part, complex_adc=lay.complex_adc))
                    bar.update(1)
            notes = []
            if loop.damaged:
                notes.append(f"{loop.damaged} frame(s) with lost data, zero-filled")
            if cap.trailing_bytes and not args.allow_partial:
                notes.append(f"truncated last frame ({cap.trailing_bytes} bytes) not exported")
            note = ("; " + "; ".join(notes)) if notes else ""
            write_capture_profile(args.output, prof.config, capture_format="npy", files=[args.output],
                                  n_frames=len(frames), written_by="fmcw capture export",
                                  extra={"exported_from": {"capture": [str(p) for p in cap.paths],
                                                           "profile": prof.source,
                                                           "frames": [frames.start, frames.stop, frames.step],
                                                           "allow_partial": bool(args.allow_partial)}})
            note += f"; profile {args.output}.cfg, sidecar {args.output}.json"
    if not args.quiet:
        print(f"wrote {args.output}: complex64 {tuple(shape)}{note}", file=sys.stderr)
    return 0
