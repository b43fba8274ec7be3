"""CFAR detection: CA, CASO, CAGO and OS in 1-D along any axis, TI's two-pass scheme, peak grouping.

Cell ``i`` of a line of ``n`` cells has ``guard_cells`` guard cells and then
``window_cells`` training cells on each side: left ``[i-g-w, i-g-1]``, right
``[i+g+1, i+g+w]``. Cyclic lines wrap. On non-cyclic lines a cell whose
window runs off one end uses the other side alone (TI's mmWave library
behaviour); a cell with neither side complete is never detected.

Two threshold domains:

``"log"`` (TI's ``cfarCfg`` semantics)
    The line holds log values (TI's detection matrix: sum over virtual
    channels of log2 magnitude). Noise = training sum / divisor; detect when
    ``x > noise + threshold``. With ``divide_shift`` the divisor is TI's
    ``2**noiseDivShift`` (CA: both windows; CAGO/CASO: one window; a one-sided
    CA cell at an edge: ``2**(shift-1)``), otherwise the exact mean.
    :func:`ti_threshold_log2` turns a cfarCfg threshold (SDK 3.x dB, or the
    SDK 1.x/2.x linear ``thresholdScale``) into detection-matrix units.
``"linear"``
    The line holds powers. Noise = mean of the training cells (CA), the
    smaller/greater side mean (CASO/CAGO), or the k-th smallest training cell
    (OS); detect when ``x > alpha * noise``. :func:`pfa_alpha` gives alpha
    for a requested false-alarm probability.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ..errors import ParameterError
from .peaks import detection_cells

__all__ = [
    "CFAR_MODES",
    "CfarParams",
    "cfar_1d",
    "cfar_ca",
    "cfar_caso",
    "cfar_cago",
    "cfar_os",
    "cfar_two_pass",
    "CfarKernel",
    "GroupParams",
    "ti_threshold_log2",
    "pfa_alpha",
    "false_alarm_probability",
    "group_peaks",
    "group_params",
]

#: Averaging modes, in TI's cfarCfg numbering for the first three (0 CA, 1 CAGO, 2 CASO).
CFAR_MODES = ("CA", "CAGO", "CASO", "OS")
_MODE_CODE = {m: i for i, m in enumerate(CFAR_MODES)}

#: TI's dB -> log2 conversion factor (the SDK divides by 6, not 20 log10 2).
TI_DB_PER_LOG2 = 6.0


def ti_threshold_log2(value, n_virtual: int, form: str = "db", *, family: str = "xwr16xx") -> float:
    """A cfarCfg threshold in detection-matrix units (sum over channels of log2 |X|).

    Parameters
    ----------
    value : float
        The ``thresholdScale`` field.
    n_virtual : int
        Virtual channels summed in the detection matrix.
    form : ``"db"`` or ``"linear"``
        ``"db"``: SDK 3.x, the value is in dB; TI's DPU turns it into
        ``dB * 256/6 * n_virtual / 2**ceil(log2 n_virtual)`` in its Q8 matrix
        scaled by ``2**-ceil(log2 n_virtual)``, i.e. ``dB / 6 * n_virtual`` log2
        units of an unscaled sum. ``"linear"``: SDK 1.x/2.x, the value is
        TI's ``256 * n_virtual * TdB / 6`` (xWR16xx, Q8 sum) or ``512 * TdB / 6``
        (xWR14xx, Q9 of the channel average).

    Examples
    --------
    >>> ti_threshold_log2(15.0, 8)
    20.0
    >>> ti_threshold_log2(5120, 8, "linear")
    20.0
    """
    n_virtual = int(n_virtual)
    if n_virtual < 1:
        raise ParameterError(f"n_virtual = {n_virtual} is outside the allowed range [1, inf]")
    value = float(value)
    if form == "db":
        return value / TI_DB_PER_LOG2 * n_virtual
    if form == "linear":
        if family == "xwr14xx":
            return value / 512.0 * n_virtual
        return value / 256.0
    raise ParameterError(f"form = {form!r} is not one of 'db', 'linear'")


def _check_mode(mode):
    m = str(mode).upper()
    if m not in _MODE_CODE:
        raise ParameterError(f"mode = {mode!r} is not one of {CFAR_MODES}")
    return m


def noise_divisors(mode: str, window_cells: int, divide_shift=None):
    """(divisor with both windows, divisor with one window) of the training sum(s)."""
    w = int(window_cells)
    if mode == "OS":
        return 1.0, 1.0
    if divide_shift is None:
        return (2.0 * w, float(w)) if mode == "CA" else (float(w), float(w))
    s = int(divide_shift)
    if not 0 <= s <= 31:
        raise ParameterError(f"divide_shift = {s} is outside the allowed range [0, 31]")
    if mode == "CA":
        return float(2 ** s), float(2 ** max(s - 1, 0))
    return float(2 ** s), float(2 ** s)


class CfarKernel(NamedTuple):
    """One CFAR pass as the numba kernels take it (:meth:`CfarParams.kernel`): codes, divisors, thresholds."""

    mode: int            # index into CFAR_MODES
    guard_cells: int
    window_cells: int
    cyclic: bool
    div_both: float      # divisor of the training sum with both windows
    div_one: float       # ... with one window (edge cells)
    threshold: float     # with both windows
    threshold_one: float
    k: int               # OS ranks (1-based), both windows / one window
    k_one: int
    log_domain: bool


@dataclass(frozen=True)
class CfarParams:
    """One CFAR pass, validated and with its divisors and thresholds resolved.

    ``threshold`` applies when both training windows are used and
    ``threshold_one`` when an edge cell uses one (they differ only for
    Pfa-derived linear thresholds). ``k``/``k_one``: OS ranks (1-based).
    """

    mode: str
    guard_cells: int
    window_cells: int
    threshold: float
    domain: str = "log"
    cyclic: bool = False
    divide_shift: int | None = None
    k: int = 0
    threshold_one: float | None = None
    k_one: int = 0

    def __post_init__(self):
        mode = _check_mode(self.mode)
        object.__setattr__(self, "mode", mode)
        g, w = int(self.guard_cells), int(self.window_cells)
        if g < 0 or g > 255:
            raise ParameterError(f"guard_cells = {g} is outside the allowed range [0, 255]")
        if w < 1 or w > 255:
            raise ParameterError(f"window_cells = {w} is outside the allowed range [1, 255]")
        object.__setattr__(self, "guard_cells", g)
        object.__setattr__(self, "window_cells", w)
        if self.domain not in ("log", "linear"):
            raise ParameterError(f"domain = {self.domain!r} is not one of 'log', 'linear'")
        if mode == "OS" and self.domain != "linear":
            raise ParameterError("mode = 'OS' needs domain = 'linear' (an order statistic of powers)")
        thr = float(self.threshold)
        if not math.isfinite(thr):
            raise ParameterError(f"threshold = {self.threshold!r} must be finite")
        if self.domain == "linear" and thr <= 0:
            raise ParameterError(f"threshold = {thr} must be > 0 in the linear domain")
        object.__setattr__(self, "threshold", thr)
        object.__setattr__(self, "threshold_one", thr if self.threshold_one is None else float(self.threshold_one))
        if mode == "OS":
            k = int(self.k) if self.k else max(1, int(round(1.5 * w)))
            if not 1 <= k <= 2 * w:
                raise ParameterError(f"k = {k} is outside the allowed range [1, {2 * w}] (2 x window_cells)")
            k_one = int(self.k_one) if self.k_one else max(1, min(w, int(round(k / 2))))
            if not 1 <= k_one <= w:
                raise ParameterError(f"k_one = {k_one} is outside the allowed range [1, {w}]")
            object.__setattr__(self, "k", k)
            object.__setattr__(self, "k_one", k_one)
        object.__setattr__(self, "cyclic", bool(self.cyclic))
        if self.divide_shift is not None:
            noise_divisors(mode, w, self.divide_shift)  # validates

    @property
    def divisors(self):
        return noise_divisors(self.mode, self.window_cells, self.divide_shift)

    def kernel(self) -> CfarKernel:
        """The pass as the numba kernels take it."""
        div_both, div_one = self.divisors
        return CfarKernel(_MODE_CODE[self.mode], self.guard_cells, self.window_cells, self.cyclic, float(div_both),
                          float(div_one), self.threshold, self.threshold_one, int(self.k), int(self.k_one),
                          self.domain == "log")

    @classmethod
    def from_settings(cls, settings, n_virtual: int, *, cyclic=None) -> "CfarParams":
        """From a :class:`fmcw.config.CfarSettings` (TI log domain, divide shift and dB threshold)."""
        return cls(
            mode=settings.average_mode,
            guard_cells=settings.guard_cells,
            window_cells=settings.window_cells,
            threshold=ti_threshold_log2(settings.threshold_db, n_virtual, "db"),
            domain="log",
            cyclic=settings.cyclic if cyclic is None else cyclic,
            divide_shift=settings.divide_shift,
        )

    @classmethod
    def from_pfa(cls, pfa, mode="CA", guard_cells=2, window_cells=8, *, cyclic=False, k=0, n_looks=1):
        """Linear-domain parameters whose thresholds give false-alarm probability ``pfa``.

        Noise cells and the cell under test are taken to be sums of
        ``n_looks`` independent exponential powers (``n_looks`` virtual
        channels added non-coherently).
        """
        mode = _check_mode(mode)
        w = int(window_cells)
        if mode == "OS":
            k = int(k) if k else max(1, int(round(1.5 * w)))
            k_one = max(1, min(w, int(round(k / 2))))
            a = pfa_alpha(pfa, 2 * w, "OS", k=k, n_looks=n_looks)
            a1 = pfa_alpha(pfa, w, "OS", k=k_one, n_looks=n_looks)
            return cls(mode, guard_cells, w, a, "linear", cyclic, None, k, a1, k_one)
        a = pfa_alpha(pfa, 2 * w if mode == "CA" else w, mode, n_looks=n_looks)
        a1 = pfa_alpha(pfa, w, "CA", n_looks=n_looks)  # one side only: a plain mean of w cells
        return cls(mode, guard_cells, w, a, "linear", cyclic, None, 0, a1, 0)


# ------------------------------------------------------------------ kernels


@njit(cache=True)
def _select_kth(buf, n, k):
    """k-th smallest (1-based) of buf[:n] by insertion sort (n is a few dozen)."""
    for i in range(1, n):
        v = buf[i]
        j = i - 1
        while j >= 0 and buf[j] > v:
            buf[j + 1] = buf[j]
            j -= 1
        buf[j + 1] = v
    return buf[k - 1]


@njit(cache=True)
def _wrap(j, n):
    # j % n without an integer division for the usual |j| < 2n (integer modulo costs ~30 cycles)
    if j < 0:
        j += n
        while j < 0:
            j += n
    elif j >= n:
        j -= n
        while j >= n:
            j -= n
    return j


@njit(cache=True)
def _cell_noise(x, base, stride, n, i, p, buf):
    """Noise estimate of cell ``i`` of the line ``x[base + j*stride]`` for the pass ``p`` (a :class:`CfarKernel`).

    Returns (noise, both_sides): ``both_sides`` is 1 when both windows were
    used, 0 for one, -1 for none.
    """
    g = p.guard_cells
    w = p.window_cells
    cyclic = p.cyclic
    left_ok = cyclic or (i - g - w >= 0)
    right_ok = cyclic or (i + g + w <= n - 1)
    if not left_ok and not right_ok:
        return np.inf, -1
    sl = 0.0
    sr = 0.0
    cnt = 0
    os_mode = p.mode == 3
    if left_ok:
        for j in range(i - g - w, i - g):
            jj = _wrap(j, n) if cyclic else j
            v = x[base + jj * stride]
            sl += v
            if os_mode:
                buf[cnt] = v
                cnt += 1
    if right_ok:
        for j in range(i + g + 1, i + g + w + 1):
            jj = _wrap(j, n) if cyclic else j
            v = x[base + jj * stride]
            sr += v
            if os_mode:
                buf[cnt] = v
                cnt += 1
    both = left_ok and right_ok
    if os_mode:
        return _select_kth(buf, cnt, p.k if both else p.k_one), 1 if both else 0
    if not both:
        return (sl + sr) * (1.0 / p.div_one), 0
    if p.mode == 0:
        return (sl + sr) * (1.0 / p.div_both), 1
    if p.mode == 1:
        return max(sl, sr) * (1.0 / p.div_both), 1
    return min(sl, sr) * (1.0 / p.div_both), 1


@njit(cache=True)
def _passes(v, nz, both, p):
    """Whether a cell of value ``v`` and noise ``nz`` (``both``: from :func:`_cell_noise`) is a detection."""
    if both < 0:
        return False
    t = p.threshold if both == 1 else p.threshold_one
    return (v > nz + t) if p.log_domain else (v > nz * t)


@njit(cache=True)
def _window_sums(x, n, w, out, cur, nxt):
    """``out[i] = x[i] + ... + x[i + w - 1]`` for ``i in [0, n - w]``, by doubling.

    Sums of 1, 2, 4, ... cells are built ping-ponging between ``cur`` and
    ``nxt`` (one vectorised pass per doubling) and the binary digits of
    ``w`` are added into ``out``: ``log2(w)`` passes instead of ``w``.
    """
    m = n - w + 1
    if m <= 0:
        return
    src = x
    span = 1          # src[i] = sum of x[i : i + span]
    have = 0          # out[i] = sum of x[i : i + have]
    rem = w
    flip = False
    while rem > 0:
        if rem & 1:
            tail = src[have:have + m]
            if have == 0:
                for i in range(m):
                    out[i] = tail[i]
            else:
                for i in range(m):
                    out[i] += tail[i]
            have += span
        rem >>= 1
        if rem:
            valid = n - 2 * span + 1
            dst = nxt if flip else cur
            lo_part = src[0:valid]
            hi_part = src[span:span + valid]
            d = dst[0:valid]
            for i in range(valid):
                d[i] = lo_part[i] + hi_part[i]
            src = dst
            flip = not flip
            span *= 2


@njit(cache=True, nogil=True)
def _cfar_rows(x, n_rows, n, p, noise, flag):
    """CFAR pass ``p`` (a :class:`CfarKernel`) over every cell of ``n_rows`` contiguous rows of ``n`` cells (flat).

    CA/CAGO/CASO: the training-window sums of every position come from
    :func:`_window_sums` (log2(w) vectorised passes); the left window of
    cell i starts at ``i - g - w``, the right one at ``i + g + 1``. A cyclic
    row is first extended by ``g + w`` wrapped cells each side. OS sorts each
    window. Divisors are applied as reciprocals (exact for TI's powers of two).
    """
    mode, g, w, cyclic = p.mode, p.guard_cells, p.window_cells, p.cyclic
    thr_both, thr_one, log_domain = p.threshold, p.threshold_one, p.log_domain
    div_both, div_one = p.div_both, p.div_one
    off = g + w
    buf = np.empty(2 * w + 1)
    ext = np.empty(n + 2 * off)
    ws = np.zeros(n + 2 * off)
    cur = np.empty(n + 2 * off)
    nxt = np.empty(n + 2 * off)
    inv_both = 1.0 / div_both
    inv_one = 1.0 / div_one
    for r in range(n_rows):
        row = x[r * n:(r + 1) * n]
        nrow = noise[r * n:(r + 1) * n]
        frow = flag[r * n:(r + 1) * n]
        if mode == 3:
            for i in range(n):
                nz, both = _cell_noise(row, 0, 1, n, i, p, buf)
                nrow[i] = nz
                frow[i] = _passes(row[i], nz, both, p)
            continue
        if cyclic:
            for j in range(n + 2 * off):
                ext[j] = row[(j + n * (1 + off // n) - off) % n]
            _window_sums(ext, n + 2 * off, w, ws, cur, nxt)
            # cell i of the row is ext[i + off]: left window at ws[i], right window at ws[i + off + g + 1]
            sl = ws[0:n]
            sr = ws[off + g + 1:off + g + 1 + n]
            lo = 0
            hi = n
        else:
            _window_sums(row, n, w, ws, cur, nxt)
            lo = min(off, n)
            hi = max(n - off, lo)
            sl = ws[lo - off:hi - off] if hi > lo else ws[0:0]
            sr = ws[lo + g + 1:hi + g + 1] if hi > lo else ws[0:0]
        m = hi - lo
        xs = row[lo:hi]
        ns = nrow[lo:hi]
        fs = frow[lo:hi]
        if mode == 0:
            for i in range(m):
                ns[i] = (sl[i] + sr[i]) * inv_both
        elif mode == 1:
            for i in range(m):
                ns[i] = max(sl[i], sr[i]) * inv_both
        else:
            for i in range(m):
                ns[i] = min(sl[i], sr[i]) * inv_both
        if log_domain:
            for i in range(m):
                fs[i] = xs[i] > ns[i] + thr_both
        else:
            for i in range(m):
                fs[i] = xs[i] > ns[i] * thr_both
        if cyclic:
            continue
        for j in range(n - m):
            i = j if j < lo else j + m
            left_ok = i - g - w >= 0
            right_ok = i + g + w <= n - 1
            if left_ok == right_ok:  # neither (both cannot happen outside [lo, hi))
                nrow[i] = np.inf
                frow[i] = False
                continue
            nz = (ws[i - g - w] if left_ok else ws[i + g + 1]) * inv_one
            nrow[i] = nz
            frow[i] = (row[i] > nz + thr_one) if log_domain else (row[i] > nz * thr_one)


@njit(cache=True)
def _second_pass(x, n_lines, n, range_first, p, flag1, noise1):
    """TI's second CFAR pass over the cells that passed the first; returns (range, doppler, noise1), sorted.

    ``x``, ``flag1``, ``noise1``: flat ``(n_lines, n)``, one first-pass line a
    row (``range_first``: rows are Doppler bins and the line runs over range;
    else rows are range bins). The second pass ``p`` (a :class:`CfarKernel`)
    runs along the columns. Detections are sorted by range, then Doppler;
    their noise is the first pass's.
    """
    n_cand = 0
    for i in range(flag1.size):
        n_cand += flag1[i]
    idx = np.empty(n_cand, np.int64)
    j = 0
    for i in range(flag1.size if n_cand > 0 else 0):
        idx[j] = i
        j += flag1[i]  # branch-free compaction
        if j == n_cand:
            break
    rr = np.empty(n_cand, np.int64)
    dd = np.empty(n_cand, np.int64)
    nn = np.empty(n_cand)
    buf = np.empty(2 * p.window_cells + 1)
    n_ok = 0
    for c in range(n_cand):
        i = idx[c]
        line = i // n
        pos = i - line * n
        nz2, both = _cell_noise(x, pos, n, n_lines, line, p, buf)
        if not _passes(x[i], nz2, both, p):
            continue
        if range_first:
            rr[n_ok] = pos
            dd[n_ok] = line
        else:
            rr[n_ok] = line
            dd[n_ok] = pos
        nn[n_ok] = noise1[i]
        n_ok += 1
    n_dop = n_lines if range_first else n
    key = np.empty(n_ok, np.int64)
    for j in range(n_ok):
        key[j] = rr[j] * n_dop + dd[j]
    order = np.argsort(key)
    r_s = np.empty(n_ok, np.int64)
    d_s = np.empty(n_ok, np.int64)
    n_s = np.empty(n_ok)
    for j in range(n_ok):
        r_s[j] = rr[order[j]]
        d_s[j] = dd[order[j]]
        n_s[j] = nn[order[j]]
    return r_s, d_s, n_s


# ------------------------------------------------------------------ public


def cfar_1d(x, params: CfarParams | None = None, *, axis=-1, **kwargs):
    """CFAR along one axis of an array.

    Parameters
    ----------
    x : array_like, real
        Detection values (log domain) or powers (linear domain).
    params : CfarParams, optional
        Or give its fields as keywords (``mode, guard_cells, window_cells,
        threshold, domain, cyclic, divide_shift, k``).
    axis : int
        The axis along which cells are neighbours.

    Returns
    -------
    detected : numpy.ndarray of bool
        Same shape as ``x``.
    noise : numpy.ndarray of float64
        The noise estimate of every cell (``inf`` where no window fits).

    Examples
    --------
    >>> x = np.zeros(32); x[10] = 30.0
    >>> det, noise = cfar_1d(x, mode="CA", guard_cells=1, window_cells=4, threshold=10.0)
    >>> np.flatnonzero(det).tolist()
    [10]
    """
    if params is None:
        params = CfarParams(**kwargs)
    elif kwargs:
        raise ParameterError(f"give params or keywords, not both (got {sorted(kwargs)})")
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        raise ParameterError("cfar_1d needs at least one axis")
    axis = int(axis)
    if not -a.ndim <= axis < a.ndim:
        raise ParameterError(f"axis = {axis} is outside the allowed range [{-a.ndim}, {a.ndim - 1}]")
    moved = np.moveaxis(a, axis, -1)
    n = moved.shape[-1]
    lines = np.ascontiguousarray(moved).reshape(-1, n)
    noise = np.empty(lines.shape, np.float64)
    flag = np.empty(lines.shape, np.bool_)
    if lines.size:
        _cfar_rows(lines.reshape(-1), lines.shape[0], n, params.kernel(), noise.reshape(-1), flag.reshape(-1))
    shape = moved.shape
    return np.moveaxis(flag.reshape(shape), -1, axis), np.moveaxis(noise.reshape(shape), -1, axis)


def cfar_ca(x, guard_cells, window_cells, threshold, **kwargs):
    """Cell-averaging CFAR; see :func:`cfar_1d`."""
    return cfar_1d(x, mode="CA", guard_cells=guard_cells, window_cells=window_cells, threshold=threshold, **kwargs)


def cfar_caso(x, guard_cells, window_cells, threshold, **kwargs):
    """Smallest-of cell-averaging CFAR; see :func:`cfar_1d`."""
    return cfar_1d(x, mode="CASO", guard_cells=guard_cells, window_cells=window_cells, threshold=threshold, **kwargs)


def cfar_cago(x, guard_cells, window_cells, threshold, **kwargs):
    """Greatest-of cell-averaging CFAR; see :func:`cfar_1d`."""
    return cfar_1d(x, mode="CAGO", guard_cells=guard_cells, window_cells=window_cells, threshold=threshold, **kwargs)


def cfar_os(x, guard_cells, window_cells, threshold, k=0, **kwargs):
    """Ordered-statistic CFAR (linear domain; k-th smallest training cell); see :func:`cfar_1d`."""
    kwargs.setdefault("domain", "linear")
    return cfar_1d(x, mode="OS", guard_cells=guard_cells, window_cells=window_cells, threshold=threshold, k=k,
                   **kwargs)


def cfar_two_pass(det, range_params: CfarParams, doppler_params: CfarParams, order=("range", "doppler")):
    """TI's two-pass CFAR on a detection matrix ``(n_range, n_doppler)``.

    The first pass runs over every cell along its axis; the second only on
    the cells that passed. A cell is detected when it passes both.

    Returns
    -------
    range_idx, doppler_idx : numpy.ndarray of int64
        Detected cells, sorted by range then Doppler.
    noise : numpy.ndarray of float64
        The first pass's noise estimate at each detection.
    """
    det = np.asarray(det, dtype=np.float64)
    if det.ndim != 2:
        raise ParameterError(f"det must be (n_range, n_doppler), got shape {det.shape}")
    order = tuple(order)
    if sorted(order) != ["doppler", "range"]:
        raise ParameterError(f"order = {order!r} must be ('range', 'doppler') or ('doppler', 'range')")
    for name, p in (("range_params", range_params), ("doppler_params", doppler_params)):
        if not isinstance(p, CfarParams):
            raise ParameterError(f"{name} must be a CfarParams, got {type(p).__name__}")
    range_first = order[0] == "range"
    first, second = (range_params, doppler_params) if range_first else (doppler_params, range_params)
    # one first-pass line a row: (n_doppler, n_range) when the first pass runs along range
    lines = np.ascontiguousarray(det.T if range_first else det)
    n_lines, n = lines.shape
    flat = lines.reshape(-1)
    noise = np.empty(flat.size)
    flag = np.empty(flat.size, np.bool_)
    if flat.size == 0:
        z = np.zeros(0, np.int64)
        return z, z.copy(), np.zeros(0)
    _cfar_rows(flat, n_lines, n, first.kernel(), noise, flag)
    return _second_pass(flat, n_lines, n, range_first, second.kernel(), flag, noise)


class GroupParams(NamedTuple):
    """Peak grouping as the kernel takes it (TI's peakGrouping; :func:`group_params` builds it)."""

    in_range: bool
    in_doppler: bool
    qualified: bool       # scheme 2: compare only with neighbours that are detections
    cyclic_doppler: bool
    range_lo: int         # startRangeIndex / endRangeIndex kept when grouping, -1: no limit
    range_hi: int


def group_params(*, in_range=True, in_doppler=True, scheme=1, cyclic_doppler=True, range_limits=None) -> GroupParams:
    """Validated :class:`GroupParams`; ``range_limits``: (first, last) range bin kept, inclusive."""
    if scheme not in (1, 2):
        raise ParameterError(f"scheme = {scheme!r} is not one of 1 (plain), 2 (CFAR-qualified)")
    lo, hi = -1, -1
    if range_limits is not None:
        lo, hi = (int(v) for v in range_limits)
        if lo < 0 or hi < lo:
            raise ParameterError(f"range_limits = {tuple(range_limits)} must be (first, last) with 0 <= first <= last")
    return GroupParams(bool(in_range), bool(in_doppler), scheme == 2, bool(cyclic_doppler), lo, hi)


def group_peaks(det, range_idx, doppler_idx, *, in_range=True, in_doppler=True, scheme=1, cyclic_doppler=True,
                range_limits=None):
    """Keep the detections that are peaks of the detection matrix among their neighbours.

    Parameters
    ----------
    det : (n_range, n_doppler) array
    range_idx, doppler_idx : int arrays
        Detected cells.
    in_range, in_doppler : bool
        Directions grouped; with both, the eight neighbours of the 3 x 3 block
        are compared (TI's SDK 2.x scheme), with one only the two along it.
    scheme : 1 or 2
        1 (plain): compare with the detection matrix at every neighbour;
        2 (CFAR-qualified): only with neighbours that are detections too.
    cyclic_doppler : bool
        Doppler neighbours wrap around.
    range_limits : (int, int), optional
        TI's startRangeIndex / endRangeIndex: when grouping, only peaks in
        these range bins (inclusive) are kept.

    Returns
    -------
    numpy.ndarray of bool
        Which detections are kept.

    Examples
    --------
    >>> det = np.zeros((8, 8)); det[3, 4] = 5.0; det[4, 4] = 4.0
    >>> group_peaks(det, [3, 4], [4, 4]).tolist()
    [True, False]
    """
    gp = group_params(in_range=in_range, in_doppler=in_doppler, scheme=scheme, cyclic_doppler=cyclic_doppler,
                      range_limits=range_limits)
    det, r, d = detection_cells(det, range_idx, doppler_idx)
    keep = np.ones(r.size, np.bool_)
    det_dr = np.ascontiguousarray(det.T)
    _group_peaks(det_dr, r, d, gp, np.zeros(det_dr.shape, np.bool_), keep)
    return keep


@njit(cache=True)
def _group_peaks(det, r_idx, d_idx, gp, mask, keep):
    """keep[c] = cell c is >= every grouped neighbour (a 3 x 3 block when both axes are grouped).

    ``det``: ``(n_doppler, n_range)``; ``gp``: :class:`GroupParams`; ``mask``:
    all False ``(n_doppler, n_range)`` scratch, left all False.
    """
    n_dop, n_range = det.shape
    for c in range(r_idx.size):
        keep[c] = True
    if not (gp.in_range or gp.in_doppler):
        return
    if gp.qualified:
        for c in range(r_idx.size):
            mask[d_idx[c], r_idx[c]] = True
    for c in range(r_idx.size):
        r = r_idx[c]
        d = d_idx[c]
        v = det[d, r]
        ok = True
        for dd in (-1, 0, 1):
            if dd != 0 and not gp.in_doppler:
                continue
            dx = d + dd
            if gp.cyclic_doppler:
                dx = dx % n_dop
            elif dx < 0 or dx >= n_dop:
                continue
            for drr in (-1, 0, 1):
                if drr != 0 and not gp.in_range:
                    continue
                if dd == 0 and drr == 0:
                    continue
                rx = r + drr
                if rx < 0 or rx >= n_range:
                    continue
                if gp.qualified and not mask[dx, rx]:
                    continue
                if det[dx, rx] > v:
                    ok = False
        if gp.range_lo >= 0 and (r < gp.range_lo or r > gp.range_hi):
            ok = False
        keep[c] = ok
    if gp.qualified:
        for c in range(r_idx.size):
            mask[d_idx[c], r_idx[c]] = False


# ------------------------------------------------------------------ Pfa


def _gamma_sf_int(t, looks):
    """P(Gamma(looks, 1) > t) for integer looks."""
    t = np.asarray(t, dtype=np.float64)
    term = np.exp(-t)
    total = term.copy()
    for i in range(1, looks):
        term = term * t / i
        total = total + term
    return total


def _noise_nodes(n, mode, k, looks, n_nodes=4000):
    """Quadrature nodes and weights over the noise estimate Z: E[g(Z)] = sum(w * g(z)).

    Z is written through its quantile function, Z = Q(p), and p = exp(-s)
    with s on a uniform grid to 80, so that the small-Z tail (where false
    alarms come from) is resolved down to p ~ 1e-35.
    """
    from scipy import special

    s = np.linspace(1e-9, 80.0, n_nodes)
    p = np.exp(-s)
    w = np.full(n_nodes, s[1] - s[0]) * p
    w[0] *= 0.5
    w[-1] *= 0.5
    if mode == "CA":
        z = special.gammaincinv(n * looks, p) / n
    elif mode == "CAGO":
        z = special.gammaincinv(n * looks, np.sqrt(p)) / n
    elif mode == "CASO":
        z = special.gammaincinv(n * looks, -np.expm1(0.5 * np.log1p(-p))) / n
    else:
        z = special.gammaincinv(looks, special.betaincinv(k, n - k + 1, p))
    return z, w


def _check_pfa_args(alpha, n_train, mode, k, n_looks):
    mode = _check_mode(mode)
    n, L, a = int(n_train), int(n_looks), float(alpha)
    if n < 1 or L < 1 or a < 0:
        raise ParameterError(f"n_train = {n}, n_looks = {L}, alpha = {a} must be >= 1, >= 1, >= 0")
    if mode == "OS" and not 1 <= int(k) <= n:
        raise ParameterError(f"k = {k} is outside the allowed range [1, {n}]")
    return mode, n, L, a


def false_alarm_probability(alpha, n_train, mode="CA", *, k=0, n_looks=1) -> float:
    """Pfa of a linear-domain CFAR on exponential (``n_looks``-look gamma) noise.

    ``n_train``: training cells (CA/OS: both windows together; CAGO/CASO:
    one window, the comparison being of the two window means). The cell
    under test and every training cell are sums of ``n_looks`` independent
    unit exponentials; detection when ``x > alpha * Z``.

    Closed forms for CA (any looks) and single-look OS; quadrature over
    the noise estimate's quantile function otherwise.
    """
    from scipy import special

    mode, n, L, a = _check_pfa_args(alpha, n_train, mode, k, n_looks)
    if mode == "CA":
        beta = a / n
        i = np.arange(L)
        logc = special.gammaln(n * L + i) - special.gammaln(n * L) - special.gammaln(i + 1)
        if beta == 0:
            return 1.0
        return float(np.sum(np.exp(logc + i * np.log(beta) - (n * L + i) * np.log1p(beta))))
    if mode == "OS" and L == 1:
        j = np.arange(int(k))
        return float(np.prod((n - j) / (n - j + a)))
    z, w = _noise_nodes(n, mode, int(k), L)
    return float(np.sum(w * _gamma_sf_int(a * z, L)))


def pfa_alpha(pfa, n_train, mode="CA", *, k=0, n_looks=1) -> float:
    """Threshold factor ``alpha`` (linear domain) giving false-alarm probability ``pfa``.

    For CA with single-look noise this is ``alpha = N (pfa**(-1/N) - 1)``;
    other cases are solved numerically from :func:`false_alarm_probability`.

    Examples
    --------
    >>> round(pfa_alpha(1e-3, 16), 4) == round(16 * (1e-3 ** (-1 / 16) - 1), 4)
    True
    """
    from scipy import optimize

    pfa = float(pfa)
    if not 0 < pfa < 1:
        raise ParameterError(f"pfa = {pfa} is outside the allowed range (0, 1)")
    mode, n, L, _ = _check_pfa_args(1.0, n_train, mode, k if mode != "OS" or k else 1, n_looks)
    if mode == "CA" and L == 1:
        return n * (pfa ** (-1.0 / n) - 1.0)
    if mode in ("CA",) or (mode == "OS" and L == 1):
        def f(a):
            return math.log(false_alarm_probability(a, n, mode, k=k, n_looks=L)) - math.log(pfa)
    else:
        z, w = _noise_nodes(n, mode, int(k), L)

        def f(a):
            return math.log(max(float(np.sum(w * _gamma_sf_int(a * z, L))), 1e-300)) - math.log(pfa)

    hi = 1.0
    while f(hi) > 0:
        hi *= 2.0
        if hi > 1e12:
            raise ParameterError(f"pfa = {pfa} is not reachable with {n} training cells in mode {mode}")
    return float(optimize.brentq(f, 0.0, hi, xtol=1e-12, rtol=1e-12))
