"""Byte streams behind a capture: raw files and indexed packets.

Both give ``read(lo, hi) -> uint8`` over absolute stream positions, reading
only the bytes asked for straight into the result (``readinto``, no
intermediate copy for contiguous data); holes are zero-filled. Nothing keeps
more than the requested range in memory whatever the file size, and, unlike a
memory map, reading frame after frame does not grow the process's resident
memory. A stream is not safe to share between threads.
"""

from __future__ import annotations

import stat
from pathlib import Path

import numpy as np
from numpy.lib.stride_tricks import as_strided

from ..errors import CaptureError, FmcwError
from ..untrusted import describe_file_mode, open_untrusted

__all__ = ["FileStream", "PacketStream", "open_raw", "file_size", "regular_capture_file", "closed_error"]


def regular_capture_file(path) -> Path:
    """``Path(path)`` if it names a regular file; a :class:`CaptureError` otherwise.

    A FIFO, a device, a socket or a folder is refused without being opened
    (reading one would block or never end).
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise CaptureError(f"{p}: no such file") from None
    except OSError as exc:
        raise CaptureError(f"{p}: cannot read: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        kind = ("a folder, not a capture file" if stat.S_ISDIR(st.st_mode) else
                f"{describe_file_mode(st.st_mode)}, not a regular file; refusing to read it")
        raise CaptureError(f"{p}: is {kind}")
    return p


def file_size(path: Path) -> int:
    return regular_capture_file(path).stat().st_size


def open_raw(path: Path, buffering: int = 0):
    """Binary file object of a regular file, opened without blocking on a FIFO or device.

    Unbuffered by default (``readinto`` goes straight to the caller's buffer).
    """
    regular_capture_file(path)
    try:
        return open_untrusted(path, what="capture file", buffering=buffering)
    except FmcwError as exc:
        raise CaptureError(f"{path}: cannot open: {exc}") from None


def closed_error(path) -> CaptureError:
    """What a stream raises when it is read after :meth:`close` (every stream of a capture says the same)."""
    return CaptureError(f"{path}: the capture is closed; open it again to read frames")


def _read_exact(f, offset: int, out) -> None:
    """Fill the writable buffer ``out`` from ``offset`` of ``f``."""
    mv = memoryview(out).cast("B")
    f.seek(offset)
    got = 0
    while got < len(mv):
        n = f.readinto(mv[got:])
        if not n:
            raise CaptureError(f"{getattr(f, 'name', 'capture')}: the file shrank while being read "
                               f"(at byte {offset + got})")
        got += n


class FileStream:
    """The concatenation of one or more raw files (split captures)."""

    def __init__(self, paths):
        self.paths = tuple(Path(p) for p in paths)
        sizes = [file_size(p) for p in self.paths]
        self._files = [open_raw(p) if s else None for p, s in zip(self.paths, sizes)]
        self.file_sizes = tuple(sizes)
        self._starts = np.concatenate([[0], np.cumsum(np.array(sizes, dtype=np.int64))]).astype(np.int64)
        self.start = 0
        self.end = int(self._starts[-1])
        self._closed = False

    def read(self, lo: int, hi: int) -> np.ndarray:
        """Bytes ``[lo, hi)`` (zero beyond the end)."""
        if self._closed:
            raise closed_error(self.paths[0])
        lo_c, hi_c = max(lo, 0), min(hi, self.end)
        if hi_c <= lo_c:
            return np.zeros(max(0, hi - lo), np.uint8)
        out = np.empty(max(0, hi - lo), np.uint8)  # the files cover [lo_c, hi_c): only the rest is zeroed
        out[: lo_c - lo] = 0
        out[hi_c - lo:] = 0
        k = int(np.searchsorted(self._starts, lo_c, side="right")) - 1
        pos = lo_c
        while pos < hi_c and k < len(self._files):
            f0 = int(self._starts[k])
            b = min(hi_c, int(self._starts[k + 1]))
            if b > pos:
                _read_exact(self._files[k], pos - f0, out[pos - lo: b - lo])
                pos = b
            k += 1
        return out

    def close(self):
        for f in self._files:
            if f is not None:
                f.close()
        self._files = [None] * len(self._files)
        self._closed = True


class PacketStream:
    """ADC bytes of the kept packets of a :class:`~fmcw.capture.index.PacketIndex`."""

    def __init__(self, path: Path, index, start: int):
        self.path = Path(path)
        self._file = open_raw(path) if not index.empty else None
        self._closed = False
        self.index = index
        r = index.runs
        self._bc0 = r["bc0"]
        self._n = r["n"]
        self._plen = r["plen"]
        self._off0 = r["off0"]
        self._stride = r["stride"]
        self._end = self._bc0 + self._n * self._plen
        self.start = int(start)
        self.end = index.end_byte if not index.empty else self.start

    def read(self, lo: int, hi: int) -> np.ndarray:
        """Bytes ``[lo, hi)`` of the stream; bytes no packet carried are 0."""
        if self._closed:
            raise closed_error(self.path)
        out = np.zeros(max(0, hi - lo), np.uint8)
        if hi <= lo or self._bc0.size == 0:
            return out
        i = int(np.searchsorted(self._end, lo, side="right"))
        while i < self._bc0.size and self._bc0[i] < hi:
            bc0 = int(self._bc0[i])
            plen = int(self._plen[i])
            a = max(lo, bc0)
            b = min(hi, int(self._end[i]))
            off0 = int(self._off0[i])
            stride = int(self._stride[i])
            if b > a:
                if stride == plen:
                    _read_exact(self._file, off0 + a - bc0, out[a - lo: b - lo])
                else:
                    p0 = (a - bc0) // plen
                    p1 = (b - 1 - bc0) // plen + 1
                    span = np.empty((p1 - p0 - 1) * stride + plen, np.uint8)
                    _read_exact(self._file, off0 + p0 * stride, span)
                    rows = as_strided(span, shape=(p1 - p0, plen), strides=(stride, 1), writeable=False)
                    j0 = (a - bc0) - p0 * plen
                    out[a - lo: b - lo] = rows.reshape(-1)[j0: j0 + (b - a)]
            i += 1
        return out

    def close(self):
        if self._file is not None:
            self._file.close()
            self._file = None
        self._closed = True
