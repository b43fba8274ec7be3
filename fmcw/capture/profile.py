"""The chirp profile travels with the capture: written beside it, found again when it is read.

Nothing is decoded with a profile it was not given or could not find. Every
capture the toolkit writes (``fmcw simulate``, ``fmcw capture record``,
``fmcw capture export``) gets two files beside its first part::

    DIR/adc_data.bin            the capture (any format; split parts follow it)
    DIR/adc_data.bin.cfg        a copy of the chirp profile (TI mmWave CLI text)
    DIR/adc_data.bin.json       the sidecar that names it

The sidecar (``format`` :data:`SIDECAR_FORMAT`, ``version`` 1)::

    {"format": "fmcw-capture-profile", "version": 1, "created_utc": "...",
     "toolkit_version": "...", "written_by": "fmcw simulate",
     "capture": {"format": "studio", "files": ["adc_data.bin"], "stream_bytes": 2621440,
                 "frame_bytes": 131072, "n_frames": 20},
     "profile": {"file": "adc_data.bin.cfg", "sha256": "...", "source": "<where it was read from>",
                 "device": "xwr16xx", "iq_order": "i-first"},
     ...anything the writer adds (e.g. "scene": "../scene.json")}

:func:`find_capture_profile` looks, in this order, for

1. the profile given (``--cfg``), refused when the capture's own (2. or 3.)
   is another profile, unless ``overrides_sidecar`` (``--cfg-overrides-sidecar``);
2. the sidecar ``<first part>.json`` and the ``.cfg`` it names (refused when
   the ``.cfg`` is missing or was changed since: its SHA-256 is in the sidecar);
3. the sidecars of earlier versions: ``record.json`` (``fmcw capture record``)
   in the capture's folder and ``scene.json`` (``fmcw simulate``) one folder
   up, when they list the capture's file and hold the profile text;
4. the registry (:mod:`fmcw.datasets`): a registered file with a packaged
   profile, recognised by its size and SHA-256 wherever it lies (never by its
   name alone);

and otherwise refuses with a :class:`~fmcw.errors.CaptureError` that names the
capture and the profile it needs. :func:`check_capture_size` refuses a
capture that holds no complete frame under its profile, or whose size differs
from what its sidecar recorded (with bytes per frame, whole frames and the
excess or shortfall in bytes). :func:`check_capture_input` refuses files that
are plainly not captures (a ``.cfg`` profile, JSON, NPZ/NPY arrays, text),
judged by content. :func:`open_capture_with_profile` does all of it.

Examples
--------
>>> import os, tempfile, numpy as np
>>> from fmcw.config import RadarConfig
>>> from fmcw.capture import write_capture
>>> cfg = RadarConfig.default().replace(n_loops=4, n_samples=16)
>>> path = os.path.join(tempfile.mkdtemp(), "adc_data.bin")
>>> files = write_capture(path, np.zeros((2, 4, 2, 4, 16, 2), np.int16), cfg)
>>> _ = write_capture_profile(path, cfg, capture_format="studio", files=files, written_by="doctest")
>>> prof = find_capture_profile(path)
>>> prof.config == cfg, prof.kind, prof.stream_bytes == 2 * cfg.frame_bytes
(True, 'sidecar', True)
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..constants import DATA_PORT_MAGIC_WORD
from ..errors import CaptureError, ConfigError, FmcwError, ParameterError

__all__ = [
    "SIDECAR_FORMAT",
    "SIDECAR_VERSION",
    "CaptureProfile",
    "capture_first_part",
    "sidecar_path",
    "profile_copy_path",
    "write_capture_profile",
    "read_capture_sidecar",
    "read_sidecar_json",
    "find_capture_profile",
    "check_capture_input",
    "check_capture_size",
    "open_capture_with_profile",
    "packaged_profile",
    "packaged_profiles",
    "registered_capture",
]

#: ``format`` field of the per-capture sidecar.
SIDECAR_FORMAT = "fmcw-capture-profile"
SIDECAR_VERSION = 1
_RECORD_FORMAT = "fmcw-record-sidecar"  # hw.dca1000.record's record.json
_SCENE_FORMAT = "fmcw-simulate-sidecar"  # fmcw.simulate.sidecar's scene.json
#: Largest sidecar JSON read (one is a few KB; ``scene.json`` holds a profile and a scene).
_SIDECAR_MAX_BYTES = 1 << 20
#: Largest ``scene.json`` (``fmcw simulate``) or ``record.json`` read: they list every frame's start time.
_LISTING_MAX_BYTES = 32 << 20
_SNIFF_BYTES = 4096
_CLI_WORDS = re.compile(
    r"^[ \t]*(sensorStop|sensorStart|flushCfg|dfeDataOutputMode|channelCfg|adcCfg|adcbufCfg|profileCfg|chirpCfg|"
    r"frameCfg|advFrameCfg|subFrameCfg|lowPower|cfarCfg|guiMonitor|lvdsStreamCfg)\b", re.MULTILINE)


@dataclass(frozen=True)
class CaptureProfile:
    """The profile of a capture and where it came from.

    Attributes
    ----------
    config : RadarConfig
    source : str
        Where it came from, for people: ``"--cfg run.cfg"``, ``"sidecar
        R-1/adc_data.bin.json (profile R-1/adc_data.bin.cfg)"``, ``"registry
        raw-xwr16xx (packaged profile raw_xwr16xx.cfg)"``.
    kind : {"given", "sidecar", "record.json", "scene.json", "registry"}
    sidecar : Path or None
        The file the profile was found through.
    device, iq_order : str or None
        Lane layout the writer used (None: the config's own).
    stream_bytes : int or None
        Bytes of ADC data the writer recorded for the capture (None: unknown).
    notes : tuple of str
        Things the reader should be told (e.g. ``--cfg`` differs from the sidecar).
    """

    config: object
    source: str
    kind: str
    sidecar: Path | None = None
    device: str | None = None
    iq_order: str | None = None
    stream_bytes: int | None = None
    notes: tuple = field(default=())

    def as_dict(self) -> dict:
        """JSON-serialisable description (no config object)."""
        side = None if self.sidecar is None else str(self.sidecar)
        return {"kind": self.kind, "source": self.source, "sidecar": side,
                "device": self.device, "iq_order": self.iq_order, "stream_bytes": self.stream_bytes}


# ------------------------------------------------------------------ names
def capture_first_part(path, format=None) -> Path:
    """The first file of a capture (part 0 of a split Studio/CLI capture; the file itself otherwise)."""
    from .capture import normalize_format, detect_format
    from .files import cli_paths, studio_paths

    p = Path(path)
    fmt = normalize_format(format) if format is not None else detect_format(p)  # missing/empty/folder: refused
    try:
        if fmt == "studio":
            return studio_paths(p)[0]
        if fmt == "cli":
            return cli_paths(p)[0]
    except CaptureError:
        return p
    return p


def sidecar_path(capture_path) -> Path:
    """``<first part>.json`` of the capture whose first part is ``capture_path``."""
    p = Path(capture_path)
    return p.with_name(p.name + ".json")


def profile_copy_path(capture_path) -> Path:
    """``<first part>.cfg``: the copy of the profile beside the capture."""
    p = Path(capture_path)
    return p.with_name(p.name + ".cfg")


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


# ----------------------------------------------------------------- writing
def write_capture_profile(capture_path, cfg, *, capture_format, files=None, stream_bytes=None, n_frames=None,
                          device=None, iq_order=None, written_by=None, extra=None) -> Path:
    """Write the profile copy and the sidecar beside a capture.

    Parameters
    ----------
    capture_path : path-like
        The capture's first file (``adc_data.bin``, ``adc_data_Raw_0.bin``,
        ``adc_data.pcap``, ``frames.npy``).
    cfg : RadarConfig
        The profile it was made with (its :meth:`to_text` is stored).
    capture_format : str
        ``"studio"``, ``"cli"``, ``"packets"``, ``"pcap"``, ``"npy"`` or ``"compressed"``.
    files : sequence of path-like, optional
        All files of the capture (stored by name; default the first).
    stream_bytes : int, optional
        Bytes of ADC data in the stream (readers refuse a capture whose
        stream differs). Default for raw formats: the sizes of ``files``.
    n_frames : int, optional
    device, iq_order : str, optional
        Lane layout used when writing, if not the config's own.
    written_by : str, optional
        The command or function that wrote the capture.
    extra : dict, optional
        More JSON keys (they may not replace ``format``, ``version``,
        ``capture``, ``profile``).

    Returns
    -------
    Path
        The sidecar.
    """
    from .. import __version__

    first = Path(capture_path)
    names = [Path(f).name for f in (files or [first])]
    if stream_bytes is None and capture_format in ("studio", "cli"):
        try:
            stream_bytes = sum(os.path.getsize(first.with_name(n)) for n in names)
        except OSError:
            stream_bytes = None
    try:
        text = cfg.to_text()
    except AttributeError:
        raise ParameterError(f"cfg = {cfg!r} is not a RadarConfig: a capture's profile must be a chirp "
                             "profile") from None
    copy = profile_copy_path(first)
    side = sidecar_path(first)
    doc = {
        "format": SIDECAR_FORMAT,
        "version": SIDECAR_VERSION,
        "created_utc": _utc_now(),
        "toolkit_version": __version__,
        "written_by": written_by,
        "capture": {"format": capture_format, "files": names,
                    "stream_bytes": None if stream_bytes is None else int(stream_bytes),
                    "frame_bytes": int(cfg.frame_bytes),
                    "n_frames": None if n_frames is None else int(n_frames)},
        "profile": {"file": copy.name, "sha256": _sha256_text(text), "source": str(getattr(cfg, "source", "")),
                    "device": device if device is not None else getattr(cfg, "device", None),
                    "iq_order": iq_order},
    }
    for k, v in (extra or {}).items():
        if k in ("format", "version", "capture", "profile"):
            raise ParameterError(f"extra key {k!r} would replace the sidecar's own")
        doc[k] = v
    try:
        copy.write_text(text, encoding="utf-8")
        side.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        raise CaptureError(f"{side}: cannot write the capture's profile: {exc.strerror or exc}") from None
    return side


# ----------------------------------------------------------------- reading
#: Formats a sidecar may name (``capture.format``).
_CAPTURE_FORMATS = ("studio", "cli", "packets", "pcap", "npy", "compressed")
#: Most file names one sidecar may list (a split capture of 1 GiB parts at the size limit of any disk).
_MAX_SIDECAR_FILES = 4096
_SHA256 = re.compile(r"[0-9a-f]{64}")


def read_sidecar_json(path, *, folder=None, what="capture sidecar", max_bytes=None):
    """The JSON value of a sidecar file, read the way a profile is: never hanging, never large.

    A regular file only (a FIFO or a device is refused without blocking), at
    most ``max_bytes`` (default :data:`_SIDECAR_MAX_BYTES`; ``scene.json`` and
    ``record.json``, which list every frame, :data:`_LISTING_MAX_BYTES`), and never through a symbolic link that
    leads out of ``folder`` (default: the sidecar's own folder). A message
    never quotes the file's content.

    Raises
    ------
    CaptureError
    """
    from ..untrusted import read_bounded

    path = Path(path)
    try:
        data = read_bounded(path, max_bytes=_SIDECAR_MAX_BYTES if max_bytes is None else max_bytes, what=what,
                            folder=path.parent if folder is None else folder)
    except FmcwError as exc:
        raise CaptureError(f"{exc}; a sidecar is a small JSON file") from None
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise CaptureError(f"{path}: not a readable sidecar JSON: not UTF-8 text (byte {exc.start})") from None
    except RecursionError:
        raise CaptureError(f"{path}: not a readable sidecar JSON: nested too deeply") from None
    except ValueError as exc:  # json.JSONDecodeError: its message names a position, never the content
        raise CaptureError(f"{path}: not a readable sidecar JSON: {exc}") from None


def _read_json(path: Path, max_bytes=None):
    return read_sidecar_json(path, max_bytes=max_bytes)


def read_capture_sidecar(path) -> dict:
    """Read a sidecar written by :func:`write_capture_profile`, with every field checked.

    The file is read by :func:`read_sidecar_json`; ``format`` and ``version``
    must be this module's; ``capture`` and ``profile`` must be objects whose
    fields have the types and ranges :func:`write_capture_profile` writes
    (``profile.sha256`` is required: 64 lower-case hex digits). Keys a writer
    added (``extra``) are kept as they are.

    Raises
    ------
    CaptureError
        Naming the sidecar, the field and a short escaped excerpt of its value.
    """
    from ..limits import current_limits
    from ..untrusted import excerpt
    from .layout import DEVICE_LANES, IQ_ORDERS

    path = Path(path)
    doc = _read_json(path)
    if not isinstance(doc, dict) or doc.get("format") != SIDECAR_FORMAT:
        got = doc.get("format") if isinstance(doc, dict) else f"a JSON {type(doc).__name__}"
        raise CaptureError(f"{path}: format is {excerpt(got)}; expected {SIDECAR_FORMAT!r}")
    if type(doc.get("version")) is not int or doc["version"] != SIDECAR_VERSION:
        raise CaptureError(f"{path}: sidecar version {excerpt(doc.get('version'))} is not supported "
                           f"(known: {SIDECAR_VERSION})")
    if not isinstance(doc.get("profile"), dict) or not isinstance(doc.get("capture"), dict):
        raise CaptureError(f"{path}: has no 'profile' or 'capture' object")
    limits = current_limits()
    for key in ("created_utc", "toolkit_version", "written_by"):
        _field(doc, key, str, path, max_len=200)
    cap, prof = doc["capture"], doc["profile"]
    _field(cap, "format", str, path, allowed=set(_CAPTURE_FORMATS), where="capture.")
    files = _field(cap, "files", list, path, where="capture.")
    if files is not None and (len(files) > _MAX_SIDECAR_FILES or any(not _bare_name(f) for f in files)):
        raise CaptureError(f"{path}: capture.files = {excerpt(files)} is not a list of at most "
                           f"{_MAX_SIDECAR_FILES} file names beside the sidecar")
    stream = _field(cap, "stream_bytes", int, path, high=1 << 62, where="capture.")
    fb = _field(cap, "frame_bytes", int, path, low=1, high=limits.max_frame_bytes, where="capture.",
                hint="max_frame_bytes, --max-frame-mb")
    n_frames = _field(cap, "n_frames", int, path, high=limits.max_frames, where="capture.",
                      hint="max_frames, --max-frames")
    if stream is not None and fb is not None and n_frames is not None and n_frames * fb > stream:
        raise CaptureError(f"{path}: capture.n_frames = {n_frames} frames of {fb} bytes do not fit in "
                           f"capture.stream_bytes = {stream}: the sidecar contradicts itself")
    name = prof.get("file")
    if not _bare_name(name):
        raise CaptureError(f"{path}: profile.file = {excerpt(name)} is not a file name beside the capture")
    sha = prof.get("sha256")
    if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
        raise CaptureError(f"{path}: profile.sha256 = {excerpt(sha)} is not a SHA-256 (64 lower-case hex digits): "
                           f"the profile copy cannot be checked; if you trust it, give it with --cfg")
    _field(prof, "source", str, path, max_len=4096, where="profile.")
    _field(prof, "device", str, path, allowed=set(DEVICE_LANES), where="profile.")
    _field(prof, "iq_order", str, path, allowed=set(IQ_ORDERS), where="profile.")
    return doc


def _bare_name(name) -> bool:
    return (isinstance(name, str) and 0 < len(name) <= 255 and Path(name).name == name and name not in (".", "..")
            and "\x00" not in name)


def _config_from_text(text, source, device):
    from ..config import RadarConfig

    return RadarConfig.from_text(text, source=source, device=device)


def _field(doc, key, kind, side, allowed=None, *, low=0, high=None, max_len=None, where="", hint=None):
    """``doc[key]`` when it is None or a ``kind`` within its range; else a CaptureError naming the sidecar.

    ``int`` fields are whole numbers in ``[low, high]``, ``str`` fields at most
    ``max_len`` characters (or one of ``allowed``), ``list`` fields lists of
    strings. The message quotes a short escaped excerpt of the value.
    """
    from ..untrusted import excerpt

    v = doc.get(key)
    if v is None:
        return None
    ok = isinstance(v, kind) and not isinstance(v, bool)
    if ok and kind is list:
        ok = all(isinstance(x, str) for x in v)
    if ok and allowed is not None:
        ok = v in allowed
    if ok and kind is int:
        ok = v >= low and (high is None or v <= high)
    if ok and kind is str and max_len is not None:
        ok = len(v) <= max_len
    if not ok:
        if allowed is not None:
            want = f"one of {sorted(allowed)}"
        elif kind is int:
            want = f"a whole number in [{low}, {high if high is not None else 'inf'}]" + (f" ({hint})" if hint else "")
        elif kind is str:
            want = "a string" + (f" of at most {max_len} characters" if max_len is not None else "")
        else:
            want = "a list of file names"
        raise CaptureError(f"{side}: {where}{key} = {excerpt(v)} is not {want}")
    return v


def _from_sidecar(first: Path):
    from ..untrusted import read_bounded

    side = sidecar_path(first)
    if not os.path.lexists(side):
        return None
    doc = read_capture_sidecar(side)
    prof, cap = doc["profile"], doc["capture"]
    files = cap.get("files") or []
    if files and first.name not in files:
        raise CaptureError(f"{side}: describes files other than {first.name}: the sidecar belongs to another capture")
    copy = side.with_name(prof["file"])
    if not os.path.lexists(copy):
        raise CaptureError(f"{first}: its sidecar {side.name} names the profile {copy.name}, which is missing; "
                           f"give the profile with --cfg")
    try:  # as --cfg is read: a regular file, size-capped, never through a link out of the capture's folder
        data = read_bounded(copy, max_bytes=_profile_bound(), what="capture's profile copy", folder=side.parent)
    except FmcwError as exc:
        raise CaptureError(f"{exc}; give the profile with --cfg") from None
    if hashlib.sha256(data).hexdigest() != prof["sha256"]:
        raise CaptureError(f"{copy}: changed since the capture was written (SHA-256 differs from {side.name}); "
                           f"if it is the right profile, give it with --cfg")
    device = prof.get("device")
    cfg = _config_from_text(data, str(copy), device)
    fb = cap.get("frame_bytes")
    if fb is not None and fb != cfg.frame_bytes:
        raise CaptureError(f"{side}: capture.frame_bytes = {fb} but its profile {copy.name} makes frames of "
                           f"{cfg.frame_bytes} bytes: the sidecar is not this profile's")
    return CaptureProfile(cfg, f"sidecar {side} (profile {copy.name})", "sidecar", side, device, prof.get("iq_order"),
                          cap.get("stream_bytes"))


def _profile_bound() -> int:
    from ..limits import current_limits

    return current_limits().max_profile_bytes


def _legacy_text(doc):
    c = doc.get("config") if isinstance(doc, dict) else None
    text = c.get("text") if isinstance(c, dict) else None
    return text if isinstance(text, str) and text.strip() else None


def _from_record_json(first: Path):
    side = first.parent / "record.json"
    if not os.path.lexists(side):
        return None
    doc = _read_json(side, _LISTING_MAX_BYTES)
    if not isinstance(doc, dict) or doc.get("format") != _RECORD_FORMAT:
        return None
    cap = doc.get("capture")
    files = cap.get("files") if isinstance(cap, dict) else None
    text = _legacy_text(doc)
    if not isinstance(files, list) or first.name not in files or text is None:
        return None
    return CaptureProfile(_config_from_text(text, f"{side}:config", None), f"record sidecar {side}", "record.json",
                          side)


def _from_scene_json(first: Path):
    side = first.parent.parent / "scene.json"
    if not os.path.lexists(side):
        return None
    doc = _read_json(side, _LISTING_MAX_BYTES)
    if not isinstance(doc, dict) or doc.get("format") != _SCENE_FORMAT:
        return None
    rel = f"{first.parent.name}/{first.name}"
    radars = doc.get("radars")
    caps = [r.get("capture") for r in radars if isinstance(r, dict)] if isinstance(radars, list) else []
    listed = any(isinstance(c, dict) and isinstance(c.get("files"), list) and rel in c["files"] for c in caps)
    text = _legacy_text(doc)
    if not listed or text is None:
        return None
    return CaptureProfile(_config_from_text(text, f"{side}:config", None), f"simulation sidecar {side}",
                          "scene.json", side)


def packaged_profiles() -> list:
    """Names of the profiles shipped in ``fmcw/profiles/``."""
    from importlib import resources

    return sorted(p.name for p in resources.files("fmcw").joinpath("profiles").iterdir() if p.name.endswith(".cfg"))


def packaged_profile(name: str, device=None):
    """A :class:`~fmcw.config.RadarConfig` of a profile shipped in ``fmcw/profiles/``.

    Examples
    --------
    >>> packaged_profile("raw_xwr16xx.cfg", "xwr16xx").frame_bytes
    1044480
    """
    from importlib import resources

    known = packaged_profiles()
    if name not in known:
        raise ParameterError(f"packaged profile = {name!r} is not one of {known}")
    text = resources.files("fmcw").joinpath("profiles", name).read_text(encoding="utf-8")
    return _config_from_text(text, f"<fmcw.profiles/{name}>", device)


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def registered_capture(path):
    """``(Dataset, RemoteFile)`` of a registry file with a profile that ``path`` is a copy of, else None.

    Recognised by size and SHA-256 (the file is hashed only when its size is
    the registered one), wherever it lies.
    """
    from ..datasets import DATASETS

    p = Path(path)
    try:
        size = p.stat().st_size
    except OSError:
        return None
    digest = None
    for ds in DATASETS.values():
        for f in ds.files:
            if getattr(f, "profile", None) is None or getattr(f, "size_bytes", None) != size or f.sha256 is None:
                continue
            if digest is None:
                try:
                    digest = _sha256_file(p)
                except OSError:
                    return None
            if digest == f.sha256:
                return ds, f
    return None


def _from_registry(first: Path):
    found = registered_capture(first)
    if found is None:
        return None
    ds, f = found
    cfg = packaged_profile(f.profile, getattr(f, "device", None))
    return CaptureProfile(cfg, f"registry {ds.name} ({f.path}; packaged profile {f.profile})", "registry", None,
                          getattr(f, "device", None), None, f.size_bytes)


def _missing_profile(first: Path, path: Path) -> CaptureError:
    return CaptureError(
        f"{path}: no chirp profile for this capture: no sidecar {sidecar_path(first).name} beside it (as fmcw "
        f"simulate, capture record and capture export write) and not a registered dataset file; "
        f"give the profile it was recorded with: --cfg PROFILE.cfg")


def _profile_words(cfg) -> str:
    """A profile in a few words, enough to tell two apart: frame shape and chirp."""
    return (f"{_frame_words(cfg)}, {cfg.bandwidth_hz / 1e9:.3g} GHz at {cfg.start_frequency_hz / 1e9:.4g} GHz, "
            f"{cfg.frame_period_s * 1e3:.4g} ms frames")


def _contradicting_profile(path: Path, what: str, given, found: CaptureProfile) -> CaptureError:
    mine, theirs = _profile_words(given), _profile_words(found.config)
    if mine == theirs:
        mine, theirs = mine + ", and other settings", theirs
    return CaptureError(
        f"{path}: the profile given, {what} ({mine}), contradicts the capture's own, {found.source} ({theirs}); "
        f"decoding it with another profile gives wrong numbers. Leave out --cfg to use its own, or add "
        f"--cfg-overrides-sidecar to use the one given on purpose")


def find_capture_profile(capture_path, cfg=None, *, format=None, overrides_sidecar=False) -> CaptureProfile:
    """The profile to decode a capture with, and where it came from.

    Parameters
    ----------
    capture_path : path-like
        Any file of the capture (for split captures any part).
    cfg : path-like or RadarConfig, optional
        The profile given by the user. When the capture's own (its sidecar,
        ``record.json`` or ``scene.json``) is another profile, it is refused,
        unless ``overrides_sidecar``.
    format : str, optional
        Capture format (default: detected).
    overrides_sidecar : bool
        Use ``cfg`` even where the capture's own profile differs (the
        commands' ``--cfg-overrides-sidecar``); the difference is reported
        in :attr:`CaptureProfile.notes`.

    Raises
    ------
    CaptureError
        No profile given or found (the message names the sidecar that would
        hold it and ``--cfg``), a sidecar that names a missing or changed
        profile, a sidecar of another capture, or a ``cfg`` that contradicts
        the capture's own profile (naming both).
    ConfigError
        A profile that does not parse.
    """
    from ..config import RadarConfig, load_config

    path = Path(capture_path)
    # a profile given by the user is read first: it is refused at once (a FIFO, a binary file, a typo) whatever
    # state the capture is in, and reading it never blocks (load_config refuses anything but a regular file)
    given = None if cfg is None else cfg if isinstance(cfg, RadarConfig) else load_config(cfg)
    first = capture_first_part(path, format)
    finders = (_from_sidecar, _from_record_json, _from_scene_json)
    if given is not None:
        notes = []
        what = f"--cfg {cfg}" if not isinstance(cfg, RadarConfig) else f"given ({given.source})"
        for find in finders:
            try:
                found = find(first)
            except FmcwError:
                found = None
            if found is not None:
                if found.config != given:
                    if not overrides_sidecar:
                        raise _contradicting_profile(path, what, given, found)
                    notes.append(f"the profile given ({what}) differs from the capture's own ({found.source}); "
                                 "used as asked (--cfg-overrides-sidecar)")
                break
        return CaptureProfile(given, what, "given", notes=tuple(notes))
    for find in finders + (_from_registry,):
        found = find(first)
        if found is not None:
            return found
    raise _missing_profile(first, path)


# ---------------------------------------------------------------- checking
def check_capture_input(path) -> None:
    """Refuse, by content, files that are not DCA1000 captures.

    A TI chirp profile (``.cfg`` text), a JSON file (a sidecar), an NPZ
    (point file) or NPY array, a recording of a TI demo's data port (its
    packets' magic word in the first 4 KiB: ``fmcw board parse`` reads
    those), or any other text file. Raw ADC data
    (little-endian int16) practically never reads as text over its first
    4 KiB. Missing files are left to the capture reader.

    Raises
    ------
    CaptureError
    NotARegularFileError
        A FIFO, a device, a socket or a folder (never opened).
    """
    from ..untrusted import regular_file

    p = Path(path)
    if not p.exists():
        return
    regular_file(p, what="capture")  # a FIFO or a device is refused before anything waits on it
    try:
        with open(p, "rb") as f:
            head = f.read(_SNIFF_BYTES)
    except OSError:
        return  # the capture reader says why
    if head.startswith(b"\x93NUMPY"):
        raise CaptureError(f"{p}: a NumPy .npy array, not a DCA1000 capture (fmcw capture export writes these; "
                           "give the capture it came from)")
    if head.startswith(b"PK\x03\x04"):
        raise CaptureError(f"{p}: a zip/NPZ file (a point file?), not a DCA1000 capture")
    at = head.find(DATA_PORT_MAGIC_WORD)
    if at >= 0:
        raise CaptureError(f"{p}: this is a data-port recording: use `fmcw board parse {p} -o POINTS.npz` (it "
                           f"holds the TI demo's TLV packets, magic word {DATA_PORT_MAGIC_WORD.hex(' ')} at byte "
                           f"{at}, not DCA1000 raw ADC data)")
    if not head or b"\x00" in head:
        return
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError:
        text = None
        if len(head) == _SNIFF_BYTES:  # a multi-byte character cut at the end
            try:
                text = head[:-3].decode("utf-8", errors="strict")
            except UnicodeDecodeError:
                text = None
    if text is None:
        return
    if _CLI_WORDS.search(text):
        raise CaptureError(f"{p}: a chirp profile (TI mmWave CLI text), not a capture: give it with --cfg and "
                           "the capture file as the argument")
    if text.lstrip().startswith(("{", "[")):
        raise CaptureError(f"{p}: a JSON file (a capture's sidecar?), not a capture: give the capture file itself")
    printable = sum(1 for ch in text if ch.isprintable() or ch in "\t\r\n")
    if printable == len(text):
        raise CaptureError(f"{p}: a text file, not a DCA1000 capture (raw ADC data is binary int16)")


def _frame_words(cfg) -> str:
    kind = "complex" if cfg.complex_adc else "real"
    return f"{cfg.n_loops} loops x {cfg.n_tx} TX x {cfg.n_rx} RX x {cfg.n_samples} {kind} int16 samples"


def check_capture_size(cap, profile: CaptureProfile) -> None:
    """Refuse a capture whose size does not fit its profile.

    - When the sidecar (or registry) recorded the capture's size, the stream
      must hold exactly that many bytes.
    - The stream must hold at least one complete frame.

    A last partial frame is allowed (a capture stopped by hand ends in one);
    it is reported by the reader.

    Raises
    ------
    CaptureError
        Naming the file, the bytes per frame, the whole frames and the
        excess or shortfall in bytes.
    """
    name = cap.paths[0] if cap.paths else "capture"
    fb = int(cap.frame_bytes)
    got = int(cap.stream_bytes)
    whole, rest = divmod(got, fb)
    per = f"{fb} bytes per frame ({_frame_words(profile.config)})"
    want = profile.stream_bytes
    if want is not None and got != want:
        w_whole, w_rest = divmod(want, fb)
        diff = got - want
        where = profile.sidecar.name if profile.sidecar is not None else profile.source
        raise CaptureError(
            f"{name}: holds {got} bytes of ADC data ({whole} whole frames + {rest} bytes at {per}), but {where} "
            f"records {want} ({w_whole} whole frames + {w_rest} bytes): {abs(diff)} bytes "
            f"{'in excess' if diff > 0 else 'short'}; the capture was cut or changed, or the sidecar is not its own")
    if whole == 0:
        raise CaptureError(
            f"{name}: no complete frame under its profile ({profile.source}): {got} bytes of ADC data, {per}, "
            f"{fb - got} bytes short of one frame; check that the profile is the one the capture was made with")


def open_capture_with_profile(path, cfg=None, *, format=None, iq_order=None, device=None, port=None, check=True,
                              overrides_sidecar=False):
    """Open a capture with its own profile, refusing what cannot be decoded right.

    :func:`check_capture_input`, :func:`find_capture_profile`,
    :func:`fmcw.capture.open_capture` with the profile's lane layout (unless
    ``iq_order``/``device`` override it), then :func:`check_capture_size`
    (``check=False`` skips it). ``overrides_sidecar``: see
    :func:`find_capture_profile`.

    Returns
    -------
    (Capture, CaptureProfile)
        The capture also carries its profile as ``capture.profile``.
    """
    from .capture import open_capture
    from .packets import DATA_PORT

    check_capture_input(path)
    prof = find_capture_profile(path, cfg, format=format, overrides_sidecar=overrides_sidecar)
    try:
        cap = open_capture(path, prof.config, format=format, iq_order=iq_order or prof.iq_order,
                           device=device or prof.device, port=DATA_PORT if port is None else port)
    except ConfigError as exc:
        raise CaptureError(f"{path}: its profile ({prof.source}) cannot describe a frame: {exc}") from None
    cap.profile = prof
    if check:
        try:
            check_capture_size(cap, prof)
        except CaptureError:
            cap.close()
            raise
    return cap, prof
