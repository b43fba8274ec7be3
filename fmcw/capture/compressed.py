"""Lossless compressed captures: the DCA1000 byte stream in independently decodable blocks.

``fmcw capture compress`` writes one, and every reader takes it as a capture:
:func:`fmcw.capture.detect_format` knows it by its magic header (never by its
name), and :func:`fmcw.capture.open_capture` reads it through a
:class:`CompressedStream`, so frame ``k`` decodes only the block that holds it.

The codec (chosen by measurement, see the README): each int16 word ``x`` of a
block, minus a prediction (by default the block's mean chirp of each TX: the
mean over the loops of the words at the same place in a loop, stored in the
block, which removes the static scene; optionally also the word ``lag`` words
earlier), is mapped to ``zigzag(x) = (x << 1) ^ (x >> 15)``
(small magnitudes become small unsigned numbers), the low bytes of all words
are put before the high bytes (byte shuffle: the nearly constant high bytes
become long runs), and each of the two byte planes is compressed with zstd
(pyarrow's), or stored as it is where zstd saves less than
:data:`RAW_PLANE_SAVING` of it (the near-random low bytes of a noisy capture:
decoding then skips zstd for half the bytes). Codec 1, still read, put both
planes in one zstd frame. All arithmetic wraps modulo 2**16, so every step
is a bijection on any bytes.

File layout (little-endian)::

    file header, 64 bytes:
      magic  b"\\x89FMCWZ\\r\\n"   version u16 (1)   header bytes u16 (64)
      codec u16 (2: zigzag + byte shuffle + zstd or raw per plane; 1: one zstd frame)   zstd level i16
      frame bytes u64 (of the profile)   frames per block u32
      reserved to 64 bytes
    block, repeated:
      header, 40 bytes:
        magic b"FZB1"   block number u32   raw bytes u64   payload bytes u64
        period words u32 (mean-chirp prediction; 0: none)   lag words u16 (previous-sample
        prediction; 0: none)   flags u8 (1: the raw bytes end in an odd byte)   that byte u8
        CRC-32 of the payload u32   CRC-32 of the 36 header bytes before it u32
      payload: the mean chirp (period int16 words, when period > 0), then
        codec 2: mode of the low plane u8, of the high plane u8 (0: raw, 1: zstd),
          their stored bytes u32, u32; the low plane, the high plane
        codec 1: one zstd frame of both planes

Every block but the last holds ``frames per block`` whole frames, so the
stream position of block ``i`` is known even when blocks before it are
damaged. A block whose header is damaged is skipped up to the next valid
block header; a truncated last block and a block whose payload CRC-32 differs are
reported with their frame range when read (:class:`CompressedBlockError`;
the payload's CRC-32 is checked before it is decoded),
and all other frames stay readable.

Examples
--------
>>> import os, tempfile, numpy as np
>>> rng = np.random.default_rng(0)
>>> raw = rng.normal(0, 30, 3 * 4096).astype(np.int16).tobytes()
>>> path = os.path.join(tempfile.mkdtemp(), "cap.fmcwz")
>>> with CompressedWriter(path, frame_bytes=8192) as w:
...     w.write(raw)
>>> s = CompressedStream(path)
>>> s.end == len(raw), bytes(s.read(8192, 16384)) == raw[8192:16384]
(True, True)
"""

from __future__ import annotations

import hashlib
import struct
import threading
import zlib
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import CaptureError, FmcwError, ParameterError
from .streams import closed_error, file_size, open_raw

__all__ = [
    "MAGIC",
    "CODEC_NAME",
    "DEFAULT_LEVEL",
    "CompressedBlockError",
    "CompressedWriter",
    "CompressingWriter",
    "CompressedStream",
    "encode_block",
    "decode_block",
    "is_compressed",
]

#: First 8 bytes of a compressed capture.
MAGIC = b"\x89FMCWZ\r\n"
_BLOCK_MAGIC = b"FZB1"
_VERSION = 1
_CODEC_ONE_FRAME = 1  # both byte planes in one zstd frame (read; written with planes=False)
_CODEC_PLANES = 2  # each byte plane on its own, zstd or raw (written)
#: Names of the codecs in sidecars and summaries, by the file header's codec number.
CODEC_NAMES = {_CODEC_ONE_FRAME: "zigzag+byteshuffle+zstd", _CODEC_PLANES: "zigzag+byteshuffle+zstd-or-raw-per-plane"}
#: The codec written.
CODEC_NAME = CODEC_NAMES[_CODEC_PLANES]
#: A byte plane that zstd shrinks by less than this fraction is stored raw (chosen by measurement, README:
#: near-random low bytes of a noisy capture gain ~6 % from zstd and take nine tenths of its decoding time).
RAW_PLANE_SAVING = 0.10
_PLANE_RAW, _PLANE_ZSTD = 0, 1
#: Lowest zstd level of the high byte plane: mostly zeros, whose level-1 frame of many short repeats decodes at
#: half the speed of level 3's (README); encoding it stays a small part of a block's.
HIGH_PLANE_LEVEL = 3
_PLANES = struct.Struct("<BBII")  # mode of the low plane, of the high plane, their stored bytes
#: zstd level: level 3 gains nothing on radar noise (README) and encodes slower.
DEFAULT_LEVEL = 1
#: A block holds whole frames, at least this many bytes where frames are small.
MIN_BLOCK_BYTES = 256 << 10
_FILE = struct.Struct("<8sHHHhQI")
_FILE_BYTES = 64
_BLOCK = struct.Struct("<4sIQQIHBBI")
_BLOCK_BYTES = _BLOCK.size + 4
_RESYNC_CHUNK = 1 << 20
#: Blocks decoded ahead of the one read, on one background thread (:meth:`CompressedStream.block`).
READ_AHEAD_BLOCKS = 2


class CompressedBlockError(CaptureError):
    """A compressed block that cannot be decoded (truncated, or its CRC-32 differs); names its frames."""


def is_compressed(head: bytes) -> bool:
    """Whether the first bytes of a file are a compressed capture's magic."""
    return bytes(head[:len(MAGIC)]) == MAGIC


# ------------------------------------------------------------------ kernels
@njit(cache=True, nogil=True)
def _decode_plain(low, high, out):
    """Un-shuffle and un-zigzag the uint8 byte planes ``low`` and ``high`` (out.size each) into uint16 ``out``,
    in 16-bit arithmetic (a loop the compiler vectorises)."""
    one = np.uint16(1)
    for i in range(out.size):
        z = np.uint16(low[i]) | (np.uint16(high[i]) << np.uint16(8))
        out[i] = (z >> one) ^ (np.uint16(0) - (z & one))


@njit(cache=True, nogil=True)
def _decode_plus_mean(low, high, mean, out):
    """:func:`_decode_plain` with the mean chirp added (``out += mean`` chirp by chirp) in the same pass.

    Works on one chirp's slices at a time, so the compiler sees unit-stride loops it vectorises.
    """
    n = out.size
    period = mean.size
    one = np.uint16(1)
    for lo in range(0, n, period):
        m = min(period, n - lo)
        o = out[lo:lo + m]
        a = low[lo:lo + m]
        b = high[lo:lo + m]
        for j in range(m):
            z = np.uint16(a[j]) | (np.uint16(b[j]) << np.uint16(8))
            o[j] = np.uint16((z >> one) ^ (np.uint16(0) - (z & one))) + mean[j]


@njit(cache=True, nogil=True)
def _encode_plain(words, out):
    """Zigzag and byte-shuffle uint16 ``words`` (int16 bit patterns) into uint8 ``out`` (2 x words.size)."""
    n = words.size
    for i in range(n):
        x = words[i]
        z = (x << np.uint16(1)) ^ (np.uint16(0) - (x >> np.uint16(15)))
        out[i] = np.uint8(z & np.uint16(0xFF))
        out[n + i] = np.uint8(z >> np.uint16(8))


@njit(cache=True, nogil=True)
def _delta(x, lag, out):
    """``out[i] = x[i] - x[i - lag]`` (``x[i]`` for ``i < lag``), wrapping uint16."""
    for i in range(min(lag, x.size)):
        out[i] = x[i]
    for i in range(lag, x.size):
        out[i] = x[i] - x[i - lag]


@njit(cache=True, nogil=True)
def _undelta(x, lag):
    """Inverse of :func:`_delta`, in place."""
    for i in range(lag, x.size):
        x[i] = x[i] + x[i - lag]


def _add_mean(words: np.ndarray, mean: np.ndarray, sign: int) -> None:
    """``words += sign * mean`` chirp by chirp, in place, wrapping uint16."""
    period = mean.size
    m = mean.view(np.uint16) if sign > 0 else (np.uint16(0) - mean.view(np.uint16)).astype(np.uint16)
    full = words.size // period * period
    body = words[:full].reshape(-1, period)
    np.add(body, m, out=body, casting="unsafe")
    tail = words[full:]
    np.add(tail, m[:tail.size], out=tail, casting="unsafe")


def _encode_words(words, mean, lag, out):
    """Prediction (mean chirp, then previous sample), zigzag and byte shuffle of int16 ``words``."""
    x = words.view(np.uint16)
    if mean.size:
        x = x.copy()
        _add_mean(x, mean, -1)
    if lag:
        d = np.empty_like(x)
        _delta(x, int(lag), d)
        x = d
    _encode_plain(np.ascontiguousarray(x), out)


def _decode_words(low, high, mean, lag, out):
    """Inverse of :func:`_encode_words` (given its two byte planes) into int16 ``out``."""
    u = out.view(np.uint16)
    if mean.size and not lag:
        _decode_plus_mean(low, high, mean.view(np.uint16), u)
        return
    _decode_plain(low, high, u)
    if lag:
        _undelta(u, int(lag))
    if mean.size:
        _add_mean(u, mean, +1)


def _mean_chirp(words: np.ndarray, period: int) -> np.ndarray:
    """int16 mean over the whole chirps of ``words`` at each of ``period`` positions (zeros if none)."""
    n_chirps = words.size // period
    if n_chirps == 0:
        return np.zeros(period, np.int16)
    m = words[:n_chirps * period].reshape(n_chirps, period).mean(axis=0, dtype=np.float64)
    return np.clip(np.rint(m), -32768, 32767).astype(np.int16)


def _zstd(level):
    try:
        import pyarrow as pa
    except ModuleNotFoundError as exc:
        raise CaptureError(f"compressed captures need pyarrow's zstd ({exc}); install the extra: "
                           "pip install 'mmwave-pose[archive]'") from None
    return pa.Codec("zstd", compression_level=int(level))


def _plane_zstd_or_raw(plane, codec) -> tuple:
    """``(mode, data)`` of one byte plane: zstd (mode 1), or the plane itself (mode 0) where zstd saves less
    than :data:`RAW_PLANE_SAVING` of it (near-random low bytes: a raw plane decodes as a view, no zstd)."""
    z = codec.compress(plane, asbytes=True)
    if len(z) <= (1.0 - RAW_PLANE_SAVING) * plane.size:
        return _PLANE_ZSTD, z
    return _PLANE_RAW, plane.tobytes()


def encode_block(raw, *, level=DEFAULT_LEVEL, period_words=0, lag_words=0, codec=None, planes=True,
                 high_codec=None) -> tuple:
    """Compress one block of raw ADC bytes.

    Parameters
    ----------
    raw : bytes-like
        The block's stream bytes (any length).
    level : int
        zstd level.
    period_words : int
        Mean-chirp prediction over chirps of this many int16 words (0: none).
    lag_words : int
        Previous-sample prediction from the word this far back (0: none).
    planes : bool
        Codec 2 (default): each byte plane on its own, zstd or raw (the high
        plane at zstd level ``max(level, HIGH_PLANE_LEVEL)``); False: codec 1,
        both planes in one zstd frame.
    codec, high_codec : pyarrow.Codec, optional
        zstd of ``level`` and of the high plane's level, made once by a writer.

    Returns
    -------
    (payload, flags, tail_byte) : (bytes, int, int)
    """
    buf = np.frombuffer(memoryview(raw).cast("B"), np.uint8)
    n_words = buf.size // 2
    words = buf[:2 * n_words].view("<i2")
    mean = _mean_chirp(words, int(period_words)) if period_words else np.zeros(0, np.int16)
    shuffled = np.empty(2 * n_words, np.uint8)
    _encode_words(words, mean, int(lag_words), shuffled)
    codec = _zstd(level) if codec is None else codec
    if planes:
        high_codec = _zstd(max(int(level), HIGH_PLANE_LEVEL)) if high_codec is None else high_codec
        (m_lo, lo), (m_hi, hi) = (_plane_zstd_or_raw(shuffled[:n_words], codec),
                                  _plane_zstd_or_raw(shuffled[n_words:], high_codec))
        body = _PLANES.pack(m_lo, m_hi, len(lo), len(hi)) + lo + hi
    else:
        body = codec.compress(shuffled, asbytes=True)
    payload = mean.astype("<i2").tobytes() + body
    odd = buf.size % 2
    return payload, odd, int(buf[-1]) if odd else 0


def _decoded_plane(mode, data, n, codec, which):
    import pyarrow as pa

    if mode == _PLANE_RAW:
        if len(data) != n:
            raise ValueError(f"raw {which} byte plane of {len(data)} bytes, not {n}")
        return np.frombuffer(data, np.uint8)
    if mode != _PLANE_ZSTD:
        raise ValueError(f"{which} byte plane stored in unknown mode {mode}")
    try:
        got = codec.decompress(data, decompressed_size=n, asbytes=False)
    except (pa.ArrowException, OSError) as exc:
        raise ValueError(f"zstd: {exc}") from None
    if got.size != n:
        raise ValueError(f"zstd gave {got.size} bytes of the {which} byte plane, not {n}")
    return np.frombuffer(got, np.uint8)


def decode_block(payload, raw_bytes, *, period_words=0, lag_words=0, flags=0, tail_byte=0, out=None,
                 codec=None, planes=True) -> np.ndarray:
    """Decode a block written by :func:`encode_block` (``planes`` as written) into uint8 ``out``
    (``raw_bytes`` long).

    Raises
    ------
    ValueError
        The payload does not decode to ``raw_bytes`` bytes.
    """
    out = np.empty(raw_bytes, np.uint8) if out is None else out
    n_words = raw_bytes // 2
    mb = 2 * int(period_words)
    if len(payload) < mb:
        raise ValueError(f"payload of {len(payload)} bytes is shorter than its mean chirp ({mb} bytes)")
    mean = np.frombuffer(payload, "<i2", count=int(period_words)) if period_words else np.zeros(0, np.int16)
    codec = _zstd(DEFAULT_LEVEL) if codec is None else codec
    body = memoryview(payload)[mb:]
    if planes:
        if len(body) < _PLANES.size:
            raise ValueError(f"payload of {len(payload)} bytes ends before its byte-plane table")
        m_lo, m_hi, n_lo, n_hi = _PLANES.unpack_from(body)
        if _PLANES.size + n_lo + n_hi != len(body):
            raise ValueError(f"byte planes of {n_lo} + {n_hi} bytes do not fill the {len(body) - _PLANES.size} "
                             "bytes after the table")
        a = _PLANES.size
        low = _decoded_plane(m_lo, body[a:a + n_lo], n_words, codec, "low")
        high = _decoded_plane(m_hi, body[a + n_lo:], n_words, codec, "high")
    else:
        shuffled = _decoded_plane(_PLANE_ZSTD, body, 2 * n_words, codec, "shuffled")
        low, high = shuffled[:n_words], shuffled[n_words:]
    _decode_words(low, high, mean, int(lag_words), out[:2 * n_words].view("<i2"))
    if flags & 1:
        out[-1] = tail_byte
    return out


# ------------------------------------------------------------------ writing
class CompressedWriter:
    """Write a compressed capture from stream bytes given in any pieces.

    Parameters
    ----------
    path : path-like or binary file object
        Output (a file object is written to and not closed).
    frame_bytes : int
        Bytes of one frame of the capture's profile.
    level, period_words, lag_words, planes
        See :func:`encode_block`.
    block_frames : int, optional
        Frames per block (default: one, or enough for :data:`MIN_BLOCK_BYTES`).
    """

    def __init__(self, path, frame_bytes, *, level=DEFAULT_LEVEL, period_words=0, lag_words=0, block_frames=None,
                 planes=True):
        frame_bytes = int(frame_bytes)
        if frame_bytes <= 0:
            raise ParameterError(f"frame_bytes = {frame_bytes} must be > 0")
        if block_frames is None:
            block_frames = max(1, -(-MIN_BLOCK_BYTES // frame_bytes))
        if int(block_frames) < 1:
            raise ParameterError(f"block_frames = {block_frames} must be >= 1")
        if not 0 <= int(lag_words) < 1 << 16:
            raise ParameterError(f"lag_words = {lag_words} is outside the allowed range [0, 65535]")
        self.frame_bytes = frame_bytes
        self.block_frames = int(block_frames)
        self.block_bytes = self.frame_bytes * self.block_frames
        self.level = int(level)
        self.period_words = int(period_words)
        self.lag_words = int(lag_words)
        self.planes = bool(planes)
        self._codec = _zstd(self.level)
        self._high_codec = _zstd(max(self.level, HIGH_PLANE_LEVEL))
        self._own = not hasattr(path, "write")
        self._f = open(path, "wb") if self._own else path
        self._pending = bytearray()
        self.n_blocks = 0
        self.raw_bytes = 0
        self.written_bytes = _FILE_BYTES
        self._f.write(_FILE.pack(MAGIC, _VERSION, _FILE_BYTES, _CODEC_PLANES if self.planes else _CODEC_ONE_FRAME,
                                 self.level, frame_bytes,
                                 self.block_frames).ljust(_FILE_BYTES, b"\0"))

    def write(self, data) -> None:
        """Append stream bytes; every full block is compressed and written at once."""
        mv = memoryview(data).cast("B")
        bb = self.block_bytes
        pos = 0
        if self._pending:
            take = min(len(mv), bb - len(self._pending))
            self._pending += mv[:take]
            pos = take
            if len(self._pending) == bb:
                self._block(self._pending)
                self._pending = bytearray()
        while len(mv) - pos >= bb:
            self._block(mv[pos:pos + bb])
            pos += bb
        if pos < len(mv):
            self._pending += mv[pos:]

    def _block(self, raw) -> None:
        payload, flags, tail = encode_block(raw, level=self.level, period_words=self.period_words,
                                            lag_words=self.lag_words, codec=self._codec, planes=self.planes,
                                            high_codec=self._high_codec)
        head = _BLOCK.pack(_BLOCK_MAGIC, self.n_blocks, len(raw), len(payload), self.period_words, self.lag_words,
                           flags, tail, zlib.crc32(payload))
        self._f.write(head + struct.pack("<I", zlib.crc32(head)))
        self._f.write(payload)
        self.n_blocks += 1
        self.raw_bytes += len(raw)
        self.written_bytes += _BLOCK_BYTES + len(payload)

    def close(self) -> None:
        """Write the last (partial) block; close the file if this writer opened it."""
        if self._f is None:
            return
        if self._pending:
            self._block(self._pending)
            self._pending = bytearray()
        if self._own:
            self._f.close()
        self._f = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()
        elif self._own and self._f is not None:
            self._f.close()
            self._f = None


# ------------------------------------------------------------------ reading
class CompressedStream:
    """The stream bytes of a compressed capture, ``read(lo, hi)`` like the other streams.

    Opening reads the file header and every block header (a seek and 40 bytes
    each), never a payload; reading decodes only the blocks a range touches
    and keeps the last one decoded.

    Attributes
    ----------
    start, end : int
        Stream positions (``end``: raw bytes of all blocks, damaged ones included).
    frame_bytes, block_frames : int
    n_blocks : int
    compressed_bytes : int
        File size.
    damaged : list of dict
        Blocks known to be damaged at open (header damage, truncation):
        ``{"block", "frames": [first, last], "why"}``.
    """

    def __init__(self, path, limits=None):
        from ..limits import check_limit

        self.path = Path(path)
        size = file_size(self.path)
        self.compressed_bytes = size
        self._file = open_raw(self.path)
        try:
            head = self._file.read(_FILE_BYTES)
            if len(head) < _FILE_BYTES or not is_compressed(head):
                raise CaptureError(f"{self.path}: not a compressed capture (no {MAGIC!r} header of "
                                   f"{_FILE_BYTES} bytes)")
            _, version, hbytes, codec, level, fb, bf = _FILE.unpack_from(head)
            if version != _VERSION or hbytes != _FILE_BYTES or codec not in CODEC_NAMES:
                raise CaptureError(f"{self.path}: compressed capture version {version}, codec {codec}: this toolkit "
                                   f"reads version {_VERSION}, codecs {sorted(CODEC_NAMES)}")
            if fb <= 0 or bf <= 0:
                raise CaptureError(f"{self.path}: header gives {fb} bytes per frame and {bf} frames per block")
            check_limit("max_frame_bytes", fb * bf, limits=limits,
                        what=f"{self.path}: one compressed block of {bf} frame(s) of {fb} bytes")
            self.level = level
            self.codec = int(codec)
            self.frame_bytes = int(fb)
            self.block_frames = int(bf)
            self.block_bytes = self.frame_bytes * self.block_frames
            self._scan(size)
        except BaseException:
            self._file.close()
            raise
        self._cache_k = -1
        self._cache = None
        self._ahead = {}
        self._last_k = None
        self._jumped = False
        self._pool = None
        self._lock = threading.Lock()

    # -- index
    def _header_at(self, off, size):
        """The parsed block header at file offset ``off``, or None when none valid is there."""
        self._file.seek(off)
        b = self._file.read(_BLOCK_BYTES)
        if len(b) < _BLOCK_BYTES or b[:4] != _BLOCK_MAGIC:
            return None
        if zlib.crc32(b[:_BLOCK.size]) != struct.unpack_from("<I", b, _BLOCK.size)[0]:
            return None
        fields = _BLOCK.unpack_from(b)
        _, k, raw, payload, period, lag, flags, tail, crc = fields
        if not 0 < raw <= self.block_bytes or 2 * period > payload or payload > 2 * raw + (1 << 16) + 2 * period:
            return None
        return k, raw, payload, period, lag, flags, tail, crc

    def _resync(self, off, size):
        """File offset of the next valid block header at or after ``off`` (None: none)."""
        while off < size:
            self._file.seek(off)
            chunk = self._file.read(_RESYNC_CHUNK + _BLOCK_BYTES)
            j = chunk.find(_BLOCK_MAGIC)
            while j >= 0:
                if self._header_at(off + j, size) is not None:
                    return off + j
                j = chunk.find(_BLOCK_MAGIC, j + 1)
            off += _RESYNC_CHUNK
        return None

    def _scan(self, size):
        rows = []  # block number, header offset, raw bytes, payload bytes, period, lag, flags, tail, crc
        self.damaged = []
        off = _FILE_BYTES
        expect = 0
        while off < size:
            h = self._header_at(off, size)
            if h is None:
                nxt = self._resync(off + 1, size)
                # a block number the skipped bytes cannot hold (each block takes a header) is not believed
                while nxt is not None and not expect <= self._header_at(nxt, size)[0] <= \
                        expect + max(1, (nxt - off) // _BLOCK_BYTES):
                    nxt = self._resync(nxt + 1, size)
                if nxt is None:
                    if size - off >= _BLOCK_BYTES:
                        self._note_lost(expect, None, f"unreadable from file byte {off} to the end")
                    else:
                        self._note_lost(expect, None, f"truncated: the file ends {size - off} bytes into its header")
                    break
                k = self._header_at(nxt, size)[0]
                if k > expect:
                    self._note_lost(expect, k - 1, f"header damaged (file bytes {off} to {nxt})")
                    for j in range(expect, k):
                        rows.append((j, -1, self.block_bytes, 0, 0, 0, 0, 0, 0))
                    expect = k
                off = nxt
                continue
            k, raw, payload, period, lag, flags, tail, crc = h
            if k != expect:
                raise CaptureError(f"{self.path}: block {k} at file byte {off} follows block {expect - 1}: "
                                   "blocks out of order (not a capture this toolkit wrote)")
            if rows and rows[-1][2] != self.block_bytes and rows[-1][1] >= 0:
                raise CaptureError(f"{self.path}: block {rows[-1][0]} holds {rows[-1][2]} bytes, not "
                                   f"{self.block_bytes}, yet is not the last")
            end = off + _BLOCK_BYTES + payload
            if end > size:
                rows.append((k, -2, raw, payload, period, lag, flags, tail, crc))
                self._note_lost(k, k, f"truncated: the file ends {size - off - _BLOCK_BYTES} bytes into its "
                                      f"{payload}-byte payload", raw)
                break
            rows.append((k, off, raw, payload, period, lag, flags, tail, crc))
            expect = k + 1
            off = end
        a = np.array(rows, dtype=np.int64).reshape(-1, 9)
        self.n_blocks = len(a)
        self._off = a[:, 1]
        self._raw = a[:, 2]
        self._payload = a[:, 3]
        self._period = a[:, 4]
        self._lag = a[:, 5]
        self._flags = a[:, 6]
        self._tail = a[:, 7]
        self._crc = a[:, 8]
        self._lo = np.concatenate([[0], np.cumsum(self._raw)]).astype(np.int64)
        self.start = 0
        self.end = int(self._lo[-1])
        self._damage = {d["block"]: d["why"] for d in self.damaged}

    def _frames_of(self, k0, k1, raw_last=None):
        first = k0 * self.block_frames
        last_bytes = (k1 - k0) * self.block_bytes + (self.block_bytes if raw_last is None else raw_last)
        return first, first + max(1, -(-last_bytes // self.frame_bytes)) - 1

    def _note_lost(self, k0, k1, why, raw_last=None):
        if k1 is None:
            self.damaged.append({"block": k0, "frames": [k0 * self.block_frames, None], "why": why})
            return
        f0, f1 = self._frames_of(k0, k1, raw_last)
        for k in range(k0, k1 + 1):
            self.damaged.append({"block": k, "frames": [f0, f1], "why": why})

    def block_frame_range(self, k) -> tuple:
        """(first, last) frame of block ``k``."""
        lo, hi = int(self._lo[k]), int(self._lo[k + 1])
        return lo // self.frame_bytes, (hi - 1) // self.frame_bytes

    # -- decoding
    def _error(self, k, why) -> CompressedBlockError:
        f0, f1 = self.block_frame_range(k)
        frames = f"frame {f0}" if f0 == f1 else f"frames {f0}-{f1}"
        return CompressedBlockError(f"{self.path}: compressed block {k} ({frames}) is {why}; the other frames "
                                    "are readable")

    def _decode(self, k) -> np.ndarray:
        """Block ``k`` decoded into a new array (any thread: the file is read under a lock)."""
        if k in self._damage or self._off[k] < 0:
            raise self._error(k, self._damage.get(k, "damaged"))
        payload = np.empty(int(self._payload[k]), np.uint8)  # not zero-filled: readinto fills it
        with self._lock:
            if self._file is None:
                raise closed_error(self.path)
            self._file.seek(int(self._off[k]) + _BLOCK_BYTES)
            got = self._file.readinto(payload)
        if got != len(payload):
            raise self._error(k, "truncated (the file shrank while being read)")
        if zlib.crc32(payload) != int(self._crc[k]):
            raise self._error(k, "corrupt (its CRC-32 differs from the one written)")
        raw = int(self._raw[k])
        try:
            out = decode_block(payload, raw, period_words=int(self._period[k]), lag_words=int(self._lag[k]),
                               flags=int(self._flags[k]), tail_byte=int(self._tail[k]), codec=_zstd(DEFAULT_LEVEL),
                               planes=self.codec == _CODEC_PLANES)
        except ValueError as exc:
            raise self._error(k, f"corrupt ({exc})") from None
        return out

    def block(self, k) -> np.ndarray:
        """Decoded raw bytes of block ``k`` (uint8; the caller may keep and change it).

        Reading block ``k`` starts decoding blocks ``k + 1 .. k +``
        :data:`READ_AHEAD_BLOCKS` on a background thread while the caller
        works on this one (zstd, the decoding kernels and the chain's kernels
        release the interpreter lock), so a reader that goes in order finds
        them decoded when a second core is free; after one jump (a seek, a
        second pass from the start) it reads ahead again at once, but a reader
        that keeps jumping (every fifth frame) gets nothing read ahead after
        its second jump. Only those blocks are decoded: reading frame ``k``
        never decodes the whole file. A damaged block read ahead raises only
        when it is itself read.
        """
        k = int(k)
        if k == self._cache_k:
            return self._cache
        fut = self._ahead.pop(k, None)
        out = fut.result() if fut is not None else self._decode(k)
        jump = self._last_k is not None and not 0 <= k - self._last_k <= 1  # not the next block nor this one
        self._read_ahead(None if jump and self._jumped else k)
        self._last_k, self._jumped = k, jump
        self._cache, self._cache_k = out, k
        return out

    def _read_ahead(self, k) -> None:
        """Decode blocks ``k + 1 .. k + READ_AHEAD_BLOCKS`` in the background (none for ``k`` None); forget
        others read ahead."""
        want = range(0) if k is None else range(k + 1, min(self.n_blocks, k + 1 + READ_AHEAD_BLOCKS))
        for j in [j for j in self._ahead if j not in want]:
            self._ahead.pop(j).cancel()
        if self._file is None or not len(want):
            return
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="fmcwz-decode")
        for j in want:
            if j not in self._ahead:
                self._ahead[j] = self._pool.submit(self._decode, j)

    def read(self, lo: int, hi: int) -> np.ndarray:
        """Bytes ``[lo, hi)`` of the stream (zero beyond the end)."""
        lo_c, hi_c = max(lo, 0), min(hi, self.end)
        k = int(np.searchsorted(self._lo, lo_c, side="right")) - 1 if hi_c > lo_c else -1
        if k >= 0 and lo == self._lo[k] and hi == self._lo[k + 1]:  # a whole block (a frame): no copy
            out = self.block(k)
            self._cache_k = -1  # handed to the caller, who may change it
            self._cache = None
            return out
        out = np.zeros(max(0, hi - lo), np.uint8)
        while 0 <= k < self.n_blocks and self._lo[k] < hi_c:
            b0 = int(self._lo[k])
            a, b = max(lo_c, b0), min(hi_c, int(self._lo[k + 1]))
            out[a - lo: b - lo] = self.block(k)[a - b0: b - b0]
            k += 1
        return out

    def verify(self) -> list:
        """Check every block's payload CRC-32 (reads the file once, decodes nothing).

        Blocks that fail join :attr:`damaged` (and are refused when read).

        Returns
        -------
        list of dict
            All damaged blocks, as :attr:`damaged`.
        """
        for k in range(self.n_blocks):
            if k in self._damage or self._off[k] < 0:
                continue
            payload = bytearray(int(self._payload[k]))
            with self._lock:
                self._file.seek(int(self._off[k]) + _BLOCK_BYTES)
                got = self._file.readinto(payload)
            why = None
            if got != len(payload):
                why = "truncated (the file shrank while being read)"
            elif zlib.crc32(payload) != int(self._crc[k]):
                why = "corrupt (its CRC-32 differs from the one written)"
            if why is not None:
                f0, f1 = self.block_frame_range(k)
                self.damaged.append({"block": k, "frames": [f0, f1], "why": why})
                self._damage[k] = why
        self.damaged.sort(key=lambda d: d["block"])
        return [dict(d) for d in self.damaged]

    def summary(self) -> dict:
        """What ``fmcw capture info`` adds for a compressed capture."""
        return {"codec": CODEC_NAMES[self.codec], "zstd_level": int(self.level), "blocks": int(self.n_blocks),
                "frames_per_block": self.block_frames, "compressed_bytes": int(self.compressed_bytes),
                "ratio": round(self.end / self.compressed_bytes, 4) if self.compressed_bytes else None,
                "damaged_blocks": [dict(d) for d in self.damaged]}

    def close(self):
        for fut in self._ahead.values():
            fut.cancel()
        self._ahead = {}
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        with self._lock:
            if self._file is not None:
                self._file.close()
                self._file = None
        self._cache = None
        self._cache_k = -1


class CompressingWriter:
    """:class:`~fmcw.capture.files.RawWriter`'s interface, writing a compressed capture while data arrives.

    For the DCA1000 receiver (:class:`hw.dca1000.DataReceiver`, ``fmcw
    capture record --compress``): :meth:`write_at` places bytes at any
    stream offset into the open blocks (never-written bytes are zeros, like
    lost packets in a raw capture); a block is sealed, compressed and written
    by a background thread once the stream has moved ``window_bytes`` past
    it (packets arrive only slightly out of order). Bytes that arrive for a
    block already sealed cannot be placed: they are counted in
    :attr:`dropped_bytes` (the recording says so). The thread compresses
    with zstd and numba kernels that release the interpreter lock.

    Parameters
    ----------
    path : path-like
    frame_bytes, level, period_words, lag_words, block_frames
        As for :class:`CompressedWriter`.
    window_bytes : int
        How far behind the newest byte a block stays open (default 32 MiB, at
        least two blocks).

    Attributes
    ----------
    size : int
        Stream length so far (the end of the furthest byte written).
    paths, removed : list of Path
        The file written; nothing removed (RawWriter's interface).
    dropped_bytes : int
    raw_bytes, written_bytes : int
        After :meth:`close`: stream bytes, and the file's size.
    sha256 : str or None
        After :meth:`close`: SHA-256 of the stream (what ``--decompress`` restores).
    """

    QUEUED_BLOCKS = 16

    def __init__(self, path, frame_bytes, *, level=DEFAULT_LEVEL, period_words=0, lag_words=0, block_frames=None,
                 window_bytes=32 << 20):
        import queue

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._w = CompressedWriter(self.path, frame_bytes, level=level, period_words=period_words,
                                   lag_words=lag_words, block_frames=block_frames)
        self.block_bytes = self._w.block_bytes
        self.window_blocks = max(2, -(-int(window_bytes) // self.block_bytes))
        self.paths = [self.path]
        self.removed = []
        self.size = 0
        self.error = None
        self.dropped_bytes = 0
        self.raw_bytes = self.written_bytes = 0
        self.sha256 = None
        self._open = {}
        self._next_seal = 0
        self._closed = False
        self._sha = hashlib.sha256()
        self._queue = queue.Queue(maxsize=self.QUEUED_BLOCKS)
        self._thread = threading.Thread(target=self._drain, name="compressing-writer", daemon=True)
        self._thread.start()

    def write(self, data) -> None:
        """Append bytes at :attr:`size`."""
        self.write_at(self.size, data)

    def write_at(self, offset: int, data) -> None:
        """Put ``data`` (bytes-like, or a 2-D uint8 array whose rows go back to back) at stream byte ``offset``."""
        if offset < 0:
            raise ParameterError(f"offset = {offset} is outside the allowed range [0, inf)")
        if isinstance(data, np.ndarray):
            flat = np.ascontiguousarray(data).reshape(-1).view(np.uint8)
        else:
            mv = memoryview(data)
            flat = np.frombuffer(mv if mv.c_contiguous else mv.tobytes(), np.uint8)
        bb = self.block_bytes
        end = offset + flat.size
        pos = offset
        while pos < end:
            k = pos // bb
            lo = k * bb
            take = min(end, lo + bb) - pos
            if k < self._next_seal:
                self.dropped_bytes += take
            else:
                buf = self._open.get(k)
                if buf is None:
                    buf = self._open[k] = np.zeros(bb, np.uint8)
                buf[pos - lo: pos - lo + take] = flat[pos - offset: pos - offset + take]
            pos += take
        if end > self.size:
            self.size = end
        newest = (self.size - 1) // bb
        while self._next_seal <= newest - self.window_blocks:
            self._seal(self._next_seal, bb)

    def _seal(self, k, n) -> None:
        buf = self._open.pop(k, None)
        if buf is None:
            buf = np.zeros(self.block_bytes, np.uint8)
        self._queue.put(buf[:n])
        self._next_seal = k + 1

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.error is None:
                try:
                    self._sha.update(item)
                    self._w.write(item)
                except (OSError, FmcwError) as exc:  # disk full and the like: raised by close()
                    self.error = exc

    def close(self, size: int | None = None) -> None:
        """Seal what is open, cut at ``size`` bytes (default :attr:`size`), wait for the thread, close the file.

        Raises
        ------
        CaptureError
            Writing failed, or ``size`` falls inside blocks already written.
        """
        if self._closed:
            return
        self._closed = True
        size = self.size if size is None else int(size)
        bb = self.block_bytes
        if size < self._next_seal * bb and self.error is None:
            self.error = f"cut at {size} bytes, inside blocks already written ({self._next_seal * bb} bytes)"
        for k in range(self._next_seal, -(-size // bb)):
            self._seal(k, min(bb, size - k * bb))
        self._open.clear()
        self._queue.put(None)
        self._thread.join()
        try:
            self._w.close()
        except OSError as exc:
            self.error = self.error or exc
        self.size = size
        self.raw_bytes, self.written_bytes = self._w.raw_bytes, self._w.written_bytes
        self.sha256 = self._sha.hexdigest()
        if self.error is not None:
            raise CaptureError(f"{self.path}: writing the compressed capture failed: {self.error}")

    def summary(self, predict="mean-chirp") -> dict:
        """After :meth:`close`: the sidecar's ``"compressed"`` object, as ``fmcw capture compress`` writes it
        (the original is the stream a Studio ``adc_data.bin`` would hold)."""
        return {"codec": CODEC_NAME, "zstd_level": self._w.level, "predict": predict, "blocks": self._w.n_blocks,
                "frames_per_block": self._w.block_frames, "compressed_bytes": self.written_bytes,
                "ratio": round(self.raw_bytes / self.written_bytes, 4) if self.written_bytes else None,
                "original": {"format": "studio", "files": ["adc_data.bin"], "stream_bytes": self.raw_bytes,
                             "sha256": self.sha256},
                "dropped_late_bytes": self.dropped_bytes}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
