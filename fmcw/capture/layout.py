"""How ADC samples sit in the DCA1000 byte stream: lane layouts and I/Q order.

The DCA1000EVM records the LVDS lanes of the radar chip as a stream of
little-endian int16 words. How the words of one frame map to
``(loop, tdm_slot, rx, sample, I/Q)`` depends on the chip family and on the
ADC format (TI, "mmWave Radar Device ADC Raw Data Capture", SWRA581, and the
reader scripts of mmWave Studio):

``lanes=2`` (xWR16xx, xWR18xx, xWR64xx, xWR68xx; 2-lane LVDS)
    Per chirp, one block of ``n_samples`` samples per enabled RX, RX after
    RX. Complex data: each pair of samples is stored as the group
    ``I(n) I(n+1) Q(n) Q(n+1)``. Real data: ``x(0) x(1) ...`` per RX block.
``lanes=4`` (xWR12xx, xWR14xx; one LVDS lane per RX)
    Per chirp, sample after sample; for each sample the I value of every RX
    lane, then the Q value of every RX lane
    (``I_rx0 I_rx1 I_rx2 I_rx3 Q_rx0 Q_rx1 Q_rx2 Q_rx3``). Real data: one
    value per lane per sample. By default one lane per enabled RX;
    ``lane_slots=4`` reads recordings that keep all four lanes with the
    unused ones zero-filled.

``iq_order="q-first"`` (the ``adcbufCfg`` sample-swap bit set) exchanges the
roles of I and Q in every group above. Whatever was recorded, decoded frames
have the last axis in (I, Q) order.

Decoded frames are int16 ``(n_loops, n_tx, n_rx, n_samples, 2)`` (complex
ADC) or ``(n_loops, n_tx, n_rx, n_samples)`` (real ADC); ``n_tx`` counts TDM
slots (chirps per loop) in the frame's order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import ParameterError

__all__ = [
    "DEVICE_LANES",
    "IQ_ORDERS",
    "LaneLayout",
    "FrameLayout",
    "normalize_iq_order",
    "adc_to_complex64",
    "complex_to_adc",
]

#: Number of LVDS data lanes of each chip family, as the DCA1000 stores them.
DEVICE_LANES = {
    "xwr12xx": 4,
    "xwr14xx": 4,
    "xwr16xx": 2,
    "xwr18xx": 2,
    "xwr64xx": 2,
    "xwr68xx": 2,
}

#: Accepted I/Q orders; ``"q-first"`` is the sample-swap setting of adcbufCfg.
IQ_ORDERS = ("i-first", "q-first")

#: Default chip family when neither the caller nor the data says otherwise.
DEFAULT_DEVICE = "xwr16xx"

_LE_INT16 = np.dtype("<i2")

_IQ_ALIASES = {
    "i-first": "i-first", "i_first": "i-first", "iq": "i-first", "i": "i-first",
    "q-first": "q-first", "q_first": "q-first", "qi": "q-first", "q": "q-first",
}


def normalize_iq_order(iq_order) -> str:
    """Return ``"i-first"`` or ``"q-first"`` for the spellings users write.

    Examples
    --------
    >>> normalize_iq_order("QI"), normalize_iq_order("i-first")
    ('q-first', 'i-first')
    """
    key = str(iq_order).strip().lower()
    if key not in _IQ_ALIASES:
        raise ParameterError(f"iq_order = {iq_order!r} is not one of {IQ_ORDERS}")
    return _IQ_ALIASES[key]


def device_lanes(device) -> int:
    """LVDS lane count of a chip family name such as ``"xwr16xx"`` or ``"AWR1642"``."""
    key = str(device).strip().lower()
    if key in DEVICE_LANES:
        return DEVICE_LANES[key]
    # Part numbers: AWR1642, IWR6843, xWR1443 ... -> family by the two digits.
    digits = "".join(ch for ch in key if ch.isdigit())
    if len(digits) >= 2:
        family = f"xwr{digits[:2]}xx"
        if family in DEVICE_LANES:
            return DEVICE_LANES[family]
    raise ParameterError(f"device = {device!r} is unknown; known families: {sorted(DEVICE_LANES)}")


@dataclass(frozen=True)
class LaneLayout:
    """How consecutive samples are interleaved on the LVDS lanes.

    Parameters
    ----------
    lanes : {2, 4}
        2: xWR16xx/18xx/64xx/68xx groups ``I(n) I(n+1) Q(n) Q(n+1)``;
        4: xWR12xx/14xx, per sample the I of each lane then the Q of each lane.
    iq_order : {"i-first", "q-first"}
        Recorded order inside each group.
    complex_adc : bool
        False for real-only ADC data (one int16 per sample).
    lane_slots : int
        4-lane layout only: lanes stored per sample (the flat stream of a
        4-lane recording without a config uses 4).
    """

    lanes: int = 2
    iq_order: str = "i-first"
    complex_adc: bool = True
    lane_slots: int = 4

    def __post_init__(self):
        if self.lanes not in (2, 4):
            raise ParameterError(f"lanes = {self.lanes!r} is not one of (2, 4)")
        object.__setattr__(self, "iq_order", normalize_iq_order(self.iq_order))
        object.__setattr__(self, "complex_adc", bool(self.complex_adc))
        if self.lanes == 4 and not 1 <= int(self.lane_slots) <= 4:
            raise ParameterError(f"lane_slots = {self.lane_slots!r} is outside the allowed range [1, 4]")
        object.__setattr__(self, "lane_slots", int(self.lane_slots))

    @classmethod
    def for_device(cls, device=DEFAULT_DEVICE, iq_order="i-first", complex_adc=True, lane_slots=4):
        """The lane layout of a chip family (``"xwr16xx"``, ``"xwr14xx"``, ...)."""
        return cls(device_lanes(device), iq_order, complex_adc, lane_slots)

    @property
    def group_words(self) -> int:
        """int16 words of the smallest self-contained unit of the flat stream."""
        if self.lanes == 2:
            return 4 if self.complex_adc else 1
        return self.lane_slots * (2 if self.complex_adc else 1)

    @property
    def group_bytes(self) -> int:
        return 2 * self.group_words

    @property
    def group_samples(self) -> int:
        """Samples (complex or real) in one group."""
        return 2 if (self.lanes == 2 and self.complex_adc) else (1 if self.lanes == 2 else self.lane_slots)

    def decode_flat(self, words: np.ndarray) -> np.ndarray:
        """Flat sample stream in recorded order.

        Parameters
        ----------
        words : numpy.ndarray
            int16 1-D, a whole number of groups.

        Returns
        -------
        numpy.ndarray
            int16 ``(n, 2)`` (I, Q) for complex data, ``(n,)`` for real data.
            For the 4-lane layout the RX lanes of a sample follow each other.
        """
        w = np.asarray(words).reshape(-1)
        if w.size % self.group_words:
            raise ParameterError(
                f"words has {w.size} int16 values, not a whole number of {self.group_words}-word groups"
            )
        if not self.complex_adc:
            return np.array(w, dtype=np.int16)
        if self.lanes == 2:
            g = w.reshape(-1, 2, 2)  # (group, iq-slot, sample-in-group)
            out = g.transpose(0, 2, 1)
        else:
            g = w.reshape(-1, 2, self.lane_slots)  # (sample, iq-slot, lane)
            out = g.transpose(0, 2, 1)
        out = out.reshape(-1, 2)
        if self.iq_order == "q-first":
            out = out[:, ::-1]
        return np.ascontiguousarray(out, dtype=np.int16)

    def encode_flat(self, samples: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`decode_flat`: int16 words in recorded order."""
        s = np.asarray(samples)
        if self.complex_adc:
            if s.ndim != 2 or s.shape[1] != 2:
                raise ParameterError(f"samples.shape = {s.shape} is not (n, 2)")
            if s.shape[0] % self.group_samples:
                raise ParameterError(
                    f"samples has {s.shape[0]} samples, not a multiple of the group size {self.group_samples}"
                )
            if self.iq_order == "q-first":
                s = s[:, ::-1]
            if self.lanes == 2:
                g = s.reshape(-1, 2, 2).transpose(0, 2, 1)
            else:
                g = s.reshape(-1, self.lane_slots, 2).transpose(0, 2, 1)
            return np.ascontiguousarray(g, dtype=np.int16).reshape(-1)
        return np.ascontiguousarray(s, dtype=np.int16).reshape(-1)


@njit(cache=True)
def _decode_two_lane_iq(w, q_first, out):
    """2-lane complex words -> (I, Q) pairs in one pass: each group of 4 words is two samples' one IQ slot
    (slot 0: samples 0, 1; slot 1: samples 0, 1); ``out`` int16 flat, sample-major, I then Q."""
    a = 1 if q_first else 0
    for j in range(w.size // 4):
        b = 4 * j
        out[b + a] = w[b]
        out[b + 1 - a] = w[b + 2]
        out[b + 2 + a] = w[b + 1]
        out[b + 3 - a] = w[b + 3]


@njit(cache=True)
def _decode_four_lane_iq(w, n_chirps, n_samples, n_slots, n_rx, q_first, out):
    """4-lane complex words ``(chirp, sample, iq-slot, lane)`` -> ``(chirp, rx, sample, iq)`` in one pass."""
    a = 1 if q_first else 0
    for c in range(n_chirps):
        for n in range(n_samples):
            src = (c * n_samples + n) * 2 * n_slots
            for r in range(n_rx):
                dst = ((c * n_rx + r) * n_samples + n) * 2
                out[dst + a] = w[src + r]
                out[dst + 1 - a] = w[src + n_slots + r]


@dataclass(frozen=True)
class FrameLayout:
    """Geometry of one frame in the DCA1000 stream.

    Parameters
    ----------
    n_loops, n_tx, n_rx, n_samples : int
        Chirp loops, TDM slots per loop, enabled RX, ADC samples per chirp.
    lane : LaneLayout
        Lane interleaving, I/Q order, complex or real.

    Examples
    --------
    >>> lay = FrameLayout(2, 1, 4, 8, LaneLayout(lanes=2))
    >>> lay.frame_bytes, lay.shape
    (256, (2, 1, 4, 8, 2))
    >>> adc = np.arange(2 * 4 * 8 * 2, dtype=np.int16).reshape(lay.shape)
    >>> bool((lay.decode(lay.encode(adc)) == adc).all())
    True
    """

    n_loops: int
    n_tx: int
    n_rx: int
    n_samples: int
    lane: LaneLayout = LaneLayout()

    def __post_init__(self):
        for name in ("n_loops", "n_tx", "n_rx", "n_samples"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ParameterError(f"{name} = {value!r} is outside the allowed range [1, inf)")
            object.__setattr__(self, name, int(value))
        if self.n_rx > 4:
            raise ParameterError(f"n_rx = {self.n_rx} is outside the allowed range [1, 4]")
        lane = self.lane
        if lane.lanes == 2 and lane.complex_adc and self.n_samples % 2:
            raise ParameterError(
                f"n_samples = {self.n_samples} must be even for the 2-lane complex layout "
                "(samples are stored in pairs I(n) I(n+1) Q(n) Q(n+1))"
            )
        if lane.lanes == 4 and lane.lane_slots < self.n_rx:
            raise ParameterError(
                f"lane_slots = {lane.lane_slots} is outside the allowed range [{self.n_rx}, 4] for n_rx = {self.n_rx}"
            )

    @classmethod
    def from_config(cls, cfg, device=None, iq_order=None, lanes=None, lane_slots=None):
        """Frame layout of a :class:`fmcw.config.RadarConfig`.

        Parameters
        ----------
        cfg : RadarConfig
            Uses ``n_loops, n_tx, n_rx, n_samples, complex_adc, iq_swap``.
        device : str, optional
            Chip family for the lane layout; default the config's ``device``
            when it has one, else ``"xwr16xx"`` (2-lane): the commands of a
            profile do not tell the families apart.
        iq_order : {"i-first", "q-first"}, optional
            Overrides the config's sample-swap field.
        lanes : {2, 4}, optional
            Overrides the device's lane count.
        lane_slots : int, optional
            4-lane only: lanes stored per sample (default ``n_rx``).
        """
        if lanes is None:
            lanes = device_lanes(device or cfg.device or DEFAULT_DEVICE)  # cfg.device None: family unknown
        if iq_order is None:
            iq_order = "q-first" if cfg.iq_swap else "i-first"
        complex_adc = bool(cfg.complex_adc)
        n_rx = int(cfg.n_rx)
        lane = LaneLayout(int(lanes), iq_order, complex_adc, n_rx if lane_slots is None else lane_slots)
        return cls(int(cfg.n_loops), int(cfg.n_tx), n_rx, int(cfg.n_samples), lane)

    @property
    def complex_adc(self) -> bool:
        return self.lane.complex_adc

    @property
    def iq_order(self) -> str:
        return self.lane.iq_order

    @property
    def shape(self) -> tuple:
        """Shape of a decoded int16 frame."""
        base = (self.n_loops, self.n_tx, self.n_rx, self.n_samples)
        return base + (2,) if self.complex_adc else base

    @property
    def _rx_slots(self) -> int:
        return self.lane.lane_slots if self.lane.lanes == 4 else self.n_rx

    @property
    def chirp_words(self) -> int:
        return self._rx_slots * self.n_samples * (2 if self.complex_adc else 1)

    @property
    def frame_words(self) -> int:
        """int16 words of one frame."""
        return self.n_loops * self.n_tx * self.chirp_words

    @property
    def chirp_bytes(self) -> int:
        return 2 * self.chirp_words

    @property
    def frame_bytes(self) -> int:
        """Bytes of one frame in the stream."""
        return 2 * self.frame_words

    @property
    def group_bytes(self) -> int:
        return self.lane.group_bytes

    def decode(self, words: np.ndarray, *, out=None) -> np.ndarray:
        """One frame of int16 words (recorded order) -> int16 ADC frame of :attr:`shape`.

        ``words`` may also hold a whole number of loops (the first loops of a
        frame): the result then has that many loops. ``out``: an int16 array
        of the result's shape to fill instead of a new one.
        """
        w = np.asarray(words)
        loop_words = self.frame_words // self.n_loops
        if w.size != self.frame_words and (w.size == 0 or w.size % loop_words or w.size > self.frame_words):
            raise ParameterError(f"words has {w.size} int16 values; one frame has {self.frame_words}")
        L = w.size // loop_words
        T, R, N = self.n_tx, self.n_rx, self.n_samples
        if self.complex_adc:  # the lanes de-interleaved in one pass, into out (the caller's buffer) or a new one
            if out is None or out.dtype != np.int16 or not out.flags.c_contiguous:
                dst = np.empty((L, T, R, N, 2), np.int16)
            else:
                dst = out
            if dst.shape != (L, T, R, N, 2):
                raise ParameterError(f"out has shape {dst.shape}; {L} loops decode to {(L, T, R, N, 2)}")
            src = np.ascontiguousarray(w.reshape(-1), dtype=np.int16)
            q_first = self.iq_order == "q-first"
            if self.lane.lanes == 2:
                _decode_two_lane_iq(src, q_first, dst.reshape(-1))
            else:
                _decode_four_lane_iq(src, L * T, N, self.lane.lane_slots, R, q_first, dst.reshape(-1))
            if out is not None and dst is not out:
                out[...] = dst
                return out
            return dst
        if out is not None:
            out[...] = self.decode(w)  # (out: the caller's buffer, filled loop block by loop block)
            return out
        if self.lane.lanes == 2:  # real samples: one lane word per sample, in order
            return np.array(w.reshape(L, T, R, N), dtype=np.int16)
        S = self.lane.lane_slots
        return np.ascontiguousarray(w.reshape(L, T, N, S)[..., :R].transpose(0, 1, 3, 2), dtype=np.int16)

    def encode(self, adc: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`decode`: int16 ADC frame -> 1-D int16 words in recorded order."""
        a = check_adc_frame(adc, self)
        L, T, R, N = self.n_loops, self.n_tx, self.n_rx, self.n_samples
        if self.complex_adc and self.iq_order == "q-first":
            a = a[..., ::-1]
        if self.lane.lanes == 2:
            if self.complex_adc:
                w = a.reshape(L, T, R, N // 2, 2, 2).transpose(0, 1, 2, 3, 5, 4)
            else:
                w = a
            return np.ascontiguousarray(w, dtype=np.int16).reshape(-1)
        S = self.lane.lane_slots
        if self.complex_adc:
            out = np.zeros((L, T, N, 2, S), dtype=np.int16)
            out[..., :R] = a.transpose(0, 1, 3, 4, 2)
        else:
            out = np.zeros((L, T, N, S), dtype=np.int16)
            out[..., :R] = a.transpose(0, 1, 3, 2)
        return out.reshape(-1)

    def to_bytes(self, adc: np.ndarray) -> bytes:
        """One frame as it appears in the stream (little-endian bytes)."""
        return self.encode(adc).astype(_LE_INT16, copy=False).tobytes()


def check_adc_frame(adc, layout: FrameLayout) -> np.ndarray:
    """Validate one int16 ADC frame against ``layout``; return it as an int16 array."""
    a = np.asarray(adc)
    if a.shape != layout.shape:
        raise ParameterError(f"ADC frame shape {a.shape} does not match the layout's {layout.shape}")
    if a.dtype != np.int16:
        if not np.issubdtype(a.dtype, np.integer):
            raise ParameterError(f"ADC frame dtype {a.dtype} is not int16")
        if a.size and (a.min() < -32768 or a.max() > 32767):
            raise ParameterError(
                f"ADC frame values span [{a.min()}, {a.max()}], outside the int16 range [-32768, 32767]"
            )
        a = a.astype(np.int16)
    return a


def adc_to_complex64(adc, *, complex_adc=None, out=None) -> np.ndarray:
    """Integer ADC data -> complex64 samples.

    Parameters
    ----------
    adc : numpy.ndarray
        int16 ``(..., n_samples, 2)`` with (I, Q) on the last axis, or, for
        real ADC data, int16 ``(..., n_samples)``.
    complex_adc : bool, optional
        Default: complex when the last axis has length 2.
    out : numpy.ndarray, optional
        complex64 ``(..., n_samples)`` to fill.

    Returns
    -------
    numpy.ndarray
        complex64 ``(..., n_samples)``: I + jQ (real data: imaginary part 0).

    Examples
    --------
    >>> adc_to_complex64(np.array([[1, 2], [-3, 4]], dtype=np.int16))
    array([ 1.+2.j, -3.+4.j], dtype=complex64)
    """
    a = np.asarray(adc)
    if complex_adc is None:
        complex_adc = a.ndim >= 1 and a.shape[-1] == 2
    if complex_adc:
        if a.ndim < 1 or a.shape[-1] != 2:
            raise ParameterError(f"adc.shape = {a.shape}: the last axis must be (I, Q) of length 2")
        shape = a.shape[:-1]
        if out is None:
            out = np.empty(shape, dtype=np.complex64)
        elif out.shape != shape or out.dtype != np.complex64:
            raise ParameterError(f"out must be complex64 of shape {shape}, got {out.dtype} {out.shape}")
        pair = out.view(np.float32).reshape(shape + (2,))
        pair[...] = a
        return out
    if out is None:
        out = np.empty(a.shape, dtype=np.complex64)
    elif out.shape != a.shape or out.dtype != np.complex64:
        raise ParameterError(f"out must be complex64 of shape {a.shape}, got {out.dtype} {out.shape}")
    out.real = a
    out.imag = 0
    return out


def complex_to_adc(x) -> np.ndarray:
    """complex samples -> int16 ``(..., 2)`` (I, Q), rounded and saturated to the int16 range."""
    z = np.asarray(x)
    out = np.empty(z.shape + (2,), dtype=np.int16)
    out[..., 0] = np.clip(np.rint(z.real), -32768, 32767)
    out[..., 1] = np.clip(np.rint(z.imag), -32768, 32767)
    return out
