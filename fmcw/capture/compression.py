"""``fmcw capture compress``: a raw capture to a compressed one and back, byte for byte.

:func:`compress_capture` writes ``OUT`` (:mod:`fmcw.capture.compressed`) with
the profile copy ``OUT.cfg`` and the sidecar ``OUT.json`` like every capture
the toolkit writes; the sidecar's ``"compressed"`` object records the codec
and the original stream (format, files, bytes, SHA-256).
:func:`decompress_capture` writes the stream back as one raw file and refuses
(removing its output) unless its SHA-256 is the recorded one.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..errors import CaptureError
from .compressed import CODEC_NAME, DEFAULT_LEVEL, CompressedWriter

__all__ = ["compress_capture", "decompress_capture", "prediction_words", "PREDICTIONS", "DEFAULT_PREDICTION"]

#: ``--predict`` choices: none; the block's mean chirp of each TX (one mean loop: chirps of the same TX see the
#: same static scene); the previous sample of the same lane slot; both.
PREDICTIONS = ("mean-chirp", "none", "previous-sample", "mean-chirp+previous-sample")
#: The default, chosen by measurement (README, ``fmcw bench capture --codec``).
DEFAULT_PREDICTION = "mean-chirp"
_CHUNK_BYTES = 8 << 20


def prediction_words(layout, lane, predict) -> tuple:
    """``(period_words, lag_words)`` of a ``--predict`` choice for captures of ``layout`` / ``lane``.

    ``"mean-chirp-all-tx"`` (one mean over the chirps of all TX) is measured by the benchmark only.
    """
    loop_words = layout.frame_bytes // layout.n_loops // 2
    table = {"none": (0, 0), "mean-chirp": (loop_words, 0), "previous-sample": (0, lane.group_bytes // 2),
             "mean-chirp+previous-sample": (loop_words, lane.group_bytes // 2),
             "mean-chirp-all-tx": (loop_words // layout.n_tx, 0)}
    if predict not in table:
        raise CaptureError(f"predict = {predict!r} is not one of {PREDICTIONS}")
    return table[predict]


def _stream_chunks(cap, bar=None):
    for lo in range(0, cap.stream_bytes, _CHUNK_BYTES):
        chunk = cap.read_bytes(lo, lo + _CHUNK_BYTES)
        yield chunk
        if bar is not None:
            bar.update(len(chunk))


def compress_capture(src, out, cfg=None, *, level=DEFAULT_LEVEL, predict=DEFAULT_PREDICTION,
                     written_by="fmcw capture compress",
                     bar=None) -> dict:
    """Compress the capture ``src`` into ``out`` (with ``out.cfg`` and ``out.json``).

    Parameters
    ----------
    src : path-like
        A Studio or CLI raw capture (any part of a split one) with a profile
        (its sidecar, the registry, or ``cfg``).
    out : path-like
    cfg : path-like or RadarConfig, optional
    level : int
        zstd level.
    predict : str
        One of :data:`PREDICTIONS` (default :data:`DEFAULT_PREDICTION`).
    bar : progress bar with ``update(n_bytes)``, optional

    Returns
    -------
    dict
        The sidecar's ``"compressed"`` object.

    Raises
    ------
    CaptureError
        No profile, a packet log or pcap (their bytes are packets, not the
        stream: export them first), an already compressed capture.
    """
    from ..atomicio import atomic_output
    from .profile import open_capture_with_profile, write_capture_profile

    cap, prof = open_capture_with_profile(src, cfg)
    with cap:
        if cap.format not in ("studio", "cli"):
            what = "already compressed" if cap.format == "compressed" else (
                f"a {cap.format} file: its bytes are packets, and only a raw stream is restored byte for byte")
            raise CaptureError(f"{src}: {what}; compress a Studio or DCA1000 CLI raw capture")
        period, lag = prediction_words(cap.layout, cap.lane, predict)
        digest = hashlib.sha256()
        with atomic_output(out, "wb", what="-o") as f:
            w = CompressedWriter(f, cap.layout.frame_bytes, level=level, period_words=period, lag_words=lag)
            for chunk in _stream_chunks(cap, bar):
                digest.update(chunk)
                w.write(chunk)
            w.close()
        doc = {"codec": CODEC_NAME, "zstd_level": int(level), "predict": predict, "blocks": w.n_blocks,
               "frames_per_block": w.block_frames, "compressed_bytes": w.written_bytes,
               "ratio": round(w.raw_bytes / w.written_bytes, 4),
               "original": {"format": cap.format, "files": [p.name for p in cap.paths],
                            "stream_bytes": int(cap.stream_bytes), "sha256": digest.hexdigest()}}
        write_capture_profile(out, prof.config, capture_format="compressed", files=[out],
                              stream_bytes=cap.stream_bytes, n_frames=cap.n_complete_frames, device=prof.device,
                              iq_order=prof.iq_order, written_by=written_by,
                              extra={"compressed": doc, "compressed_from": prof.source})
    return doc


def _recorded_original(src) -> dict:
    from .profile import read_capture_sidecar, sidecar_path

    side = sidecar_path(src)
    if not side.is_file():
        raise CaptureError(f"{src}: no sidecar {side.name}: nothing to check the restored bytes against")
    doc = read_capture_sidecar(side)
    orig = doc.get("compressed", {}).get("original") if isinstance(doc.get("compressed"), dict) else None
    sha = orig.get("sha256") if isinstance(orig, dict) else None
    if not isinstance(sha, str) or len(sha) != 64:
        raise CaptureError(f"{side}: records no SHA-256 of the original capture (compressed.original.sha256): "
                           "nothing to check the restored bytes against")
    return orig


def decompress_capture(src, out, cfg=None, *, bar=None) -> dict:
    """Restore the raw stream of the compressed capture ``src`` into the file ``out``.

    The bytes written are hashed as they go; unless the SHA-256 is the one
    the sidecar recorded, ``out`` is not left behind and a
    :class:`CaptureError` says so. ``out.cfg`` and ``out.json`` are written
    beside it.

    Returns
    -------
    dict
        ``{"stream_bytes", "sha256", "original": {...}}``.
    """
    from ..atomicio import atomic_output
    from .profile import open_capture_with_profile, write_capture_profile

    orig = _recorded_original(src)
    cap, prof = open_capture_with_profile(src, cfg)
    with cap:
        if cap.format != "compressed":
            raise CaptureError(f"{src}: a {cap.format} capture, not a compressed one: nothing to decompress")
        digest = hashlib.sha256()
        with atomic_output(out, "wb", what="-o") as f:
            for chunk in _stream_chunks(cap, bar):
                digest.update(chunk)
                f.write(chunk)
            if digest.hexdigest() != orig["sha256"]:
                raise CaptureError(f"{src}: the restored stream's SHA-256 {digest.hexdigest()} differs from the "
                                   f"original's {orig['sha256']} in its sidecar; nothing written to {out}")
        write_capture_profile(out, prof.config, capture_format="studio", files=[out], stream_bytes=cap.stream_bytes,
                              n_frames=cap.n_complete_frames, device=prof.device, iq_order=prof.iq_order,
                              written_by="fmcw capture compress --decompress",
                              extra={"decompressed_from": str(Path(src))})
    return {"stream_bytes": int(cap.stream_bytes), "sha256": digest.hexdigest(), "original": orig}
