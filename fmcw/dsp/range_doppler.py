"""Range FFT, DC range-signature calibration, static clutter removal, Doppler FFT, detection matrix.

Layouts (``../shared/DESIGN.md``): a frame is ``(n_loops, n_tx, n_rx, n_samples)``
and its virtual view ``(n_loops, n_virtual, n_samples)``. The range FFT
transforms the last (sample) axis, the Doppler FFT the loop axis, so a
*range cube* is ``(n_loops, n_virtual, n_range)`` and a *Doppler cube*
``(n_doppler, n_virtual, n_range)``. Detection matrices are
``(n_range, n_doppler)``, Doppler bins in FFT order (bin ``k >= n/2`` is the
negative velocity ``k - n``).

Windows come from :func:`scipy.signal.get_window` (periodic) and are
normalised to unit sum by default, so that a complex tone of amplitude ``A``
ADC counts peaks at ``|X| = A`` after both FFTs (power in "ADC counts²").

Sign convention: the IF sample of a target at delay τ is
``A exp(+j 2π (f0 τ + S τ t - S τ²/2))``; the forward FFT (``exp(-j...)``)
puts a target at the positive beat frequency ``S τ`` (range bin
``S τ n_fft / Fs``) and a receding target (phase growing from loop to loop)
at a positive Doppler bin.
"""

from __future__ import annotations

import numpy as np
import scipy.fft
import scipy.signal
from numba import njit

from ..constants import is_power_of_two, next_power_of_two
from ..errors import ParameterError
from ._fft import (LANES, _U, _accumulate, _bf2_gather, _bf2_scatter, _bf4_gather, _bf4_scatter, _fft_columns,
                   _fft_lanes, _fft_pass, fft_plan)

__all__ = [
    "window_spectrum",
    "POWER_FLOOR",
    "get_window",
    "adc_to_windowed",
    "range_fft",
    "doppler_fft",
    "remove_static_clutter",
    "dc_range_signature_bins",
    "estimate_dc_range_signature",
    "subtract_dc_range_signature",
    "detection_matrix",
    "range_doppler_map",
]

#: Power floor added to every channel's ``|X|²`` (ADC counts²) before taking
#: logarithms, so that an all-zero cell gives a finite detection value.
POWER_FLOOR = 1e-9

_LOG2E2 = 2.0 / np.log(2.0)


def get_window(window, n: int, *, normalize: bool = True) -> np.ndarray:
    """A float32 window of ``n`` points.

    Parameters
    ----------
    window : str, tuple, None or array_like
        A :func:`scipy.signal.get_window` spec (``"hann"``, ``"blackman"``,
        ``("kaiser", 8.0)``, ...; periodic form), ``None`` or ``"boxcar"``
        for no window, or the ``n`` coefficients themselves.
    n : int
        Length.
    normalize : bool
        Divide by the sum, so that the window's coherent gain is 1.

    Examples
    --------
    >>> w = get_window("hann", 8)
    >>> w.dtype, round(float(w.sum()), 6)
    (dtype('float32'), 1.0)
    """
    n = int(n)
    if n < 1:
        raise ParameterError(f"window length n = {n} is outside the allowed range [1, inf]")
    if window is None:
        w = np.ones(n)
    elif isinstance(window, (str, tuple)):
        try:
            w = scipy.signal.get_window(window, n, fftbins=True)
        except (ValueError, TypeError) as exc:
            raise ParameterError(f"window = {window!r} is not a scipy.signal.get_window spec: {exc}") from exc
    else:
        w = np.asarray(window, dtype=np.float64).reshape(-1)
        if w.size != n:
            raise ParameterError(f"window has {w.size} coefficients; the axis has n = {n}")
    w = np.asarray(w, dtype=np.float64)
    if not np.all(np.isfinite(w)):
        raise ParameterError(f"window = {window!r} has non-finite coefficients")
    if normalize:
        s = w.sum()
        if s == 0:
            raise ParameterError(f"window = {window!r} sums to zero and cannot be normalised")
        w = w / s
    return w.astype(np.float32)


# --------------------------------------------------------------------------- kernels


# Kernels index through per-row slices (``row = x[a:b]``, then ``row[i]`` with
# ``i`` from ``range``): numba then knows the index is non-negative, emits no
# wraparound code, and LLVM vectorises the inner loops (4-7x faster here).


@njit(cache=True, nogil=True)
def _iq_to_windowed(a, win2, n_lines, n_samples, n_fft, out):
    """Interleaved I, Q lines -> windowed, zero-padded complex64 lines (float32 pairs).

    ``a``: flat ``(n_lines * n_samples * 2)`` int16/float32; ``win2``: the
    window with each coefficient twice (I and Q); ``out``: flat float32 view
    of ``(n_lines, n_fft)`` complex64.
    """
    m_in = 2 * n_samples
    m_out = 2 * n_fft
    for ln in range(n_lines):
        src = a[ln * m_in:(ln + 1) * m_in]
        dst = out[ln * m_out:(ln + 1) * m_out]
        for s in range(m_in):
            dst[s] = np.float32(src[s]) * win2[s]
        for s in range(m_in, m_out):
            dst[s] = 0.0


@njit(cache=True, nogil=True)
def _iq_to_windowed_declutter(a, win2, n_loops, n_per_loop, n_samples, n_fft, mean, out):
    """As :func:`_iq_to_windowed`, minus the mean over loops (static clutter removal).

    The loop mean is removed in the time domain: the range FFT is linear, so
    this equals TI's subtraction of the mean range profile. ``mean`` is a
    float32 scratch of ``n_per_loop * 2 * n_samples``.
    """
    m_in = 2 * n_samples
    m_out = 2 * n_fft
    span = n_per_loop * m_in
    for i in range(span):
        mean[i] = 0.0
    for lp in range(n_loops):
        src = a[lp * span:(lp + 1) * span]
        for i in range(span):
            mean[i] += np.float32(src[i])
    inv = np.float32(1.0 / n_loops)
    for i in range(span):
        mean[i] *= inv
    for lp in range(n_loops):
        for c in range(n_per_loop):
            ln = lp * n_per_loop + c
            src = a[ln * m_in:(ln + 1) * m_in]
            mu = mean[c * m_in:(c + 1) * m_in]
            dst = out[ln * m_out:(ln + 1) * m_out]
            for s in range(m_in):
                dst[s] = (np.float32(src[s]) - mu[s]) * win2[s]
            for s in range(m_in, m_out):
                dst[s] = 0.0


@njit(cache=True, nogil=True)
def _iq_to_windowed_mean(a, win2, n_loops, n_per_loop, n_samples, n_fft, acc, out):
    """:func:`_iq_to_windowed` of ``n_loops * n_per_loop`` lines, plus the windowed loop mean.

    The mean over loops of each of the ``n_per_loop`` lines is accumulated
    in the same pass (``acc``: float32 scratch of ``n_per_loop * 2 *
    n_samples``) and written, windowed, as ``n_per_loop`` extra lines after
    the others: its range FFT is the mean range profile that static clutter
    removal subtracts (see :func:`_doppler_stage`, ``clutter``).
    """
    m_in = 2 * n_samples
    m_out = 2 * n_fft
    span = n_per_loop * m_in
    for i in range(span):
        acc[i] = 0.0
    for lp in range(n_loops):
        for c in range(n_per_loop):
            ln = lp * n_per_loop + c
            src = a[ln * m_in:(ln + 1) * m_in]
            dst = out[ln * m_out:(ln + 1) * m_out]
            su = acc[c * m_in:(c + 1) * m_in]
            for s in range(m_in):
                x = np.float32(src[s])
                dst[s] = x * win2[s]
                su[s] += x
            for s in range(m_in, m_out):
                dst[s] = 0.0
    inv = np.float32(1.0 / n_loops)
    for c in range(n_per_loop):
        ln = n_loops * n_per_loop + c
        dst = out[ln * m_out:(ln + 1) * m_out]
        su = acc[c * m_in:(c + 1) * m_in]
        for s in range(m_in):
            dst[s] = su[s] * inv * win2[s]
        for s in range(m_in, m_out):
            dst[s] = 0.0


@njit(cache=True, nogil=True)
def _real_to_windowed(a, win, n_lines, n_samples, n_fft, out):
    """Real lines (flat ``n_lines * n_samples``) -> windowed, zero-padded complex64 (float32 pairs)."""
    m_out = 2 * n_fft
    for ln in range(n_lines):
        src = a[ln * n_samples:(ln + 1) * n_samples]
        dst = out[ln * m_out:(ln + 1) * m_out]
        for s in range(n_samples):
            dst[2 * s] = np.float32(src[s]) * win[s]
            dst[2 * s + 1] = 0.0
        for s in range(2 * n_samples, m_out):
            dst[s] = 0.0


# log2(1 + t) on t in [0, 1): degree-14 Chebyshev fit in power form, |error| < 1e-12.
def _log2_coefficients():
    t = 0.5 + 0.5 * np.cos(np.pi * (np.arange(400) + 0.5) / 400)
    fit = np.polynomial.chebyshev.Chebyshev.fit(t, np.log2(1.0 + t), 14, domain=[0.0, 1.0])
    return tuple(float(c) for c in fit.convert(kind=np.polynomial.Polynomial).coef)


(_L0, _L1, _L2, _L3, _L4, _L5, _L6, _L7, _L8, _L9, _L10, _L11, _L12, _L13, _L14) = _log2_coefficients()


@njit(cache=True, error_model="numpy", nogil=True)
def _fast_half_log2(prod, tmp, out):
    """``out[i] = 0.5 * log2(prod[i])`` for positive normal float64 ``prod``.

    Exponent from the bits, ``log2`` of the mantissa m in [1, 2) by a
    degree-14 polynomial (Estrin's scheme; |error| < 1e-12). Two vectorisable
    loops, 3x faster than ``np.log2``; ``tmp`` is an int64 scratch.
    """
    n = prod.size
    bits = prod.view(np.int64)
    for i in range(n):
        b = bits[i]
        out[i] = np.float64(((b >> 52) & 0x7FF) - 1023)
        tmp[i] = (b & 0x000FFFFFFFFFFFFF) | 0x3FF0000000000000
    mant = tmp.view(np.float64)
    for i in range(n):
        x = mant[i] - 1.0
        x2 = x * x
        x4 = x2 * x2
        x8 = x4 * x4
        p0 = _L0 + _L1 * x + (_L2 + _L3 * x) * x2 + (_L4 + _L5 * x + (_L6 + _L7 * x) * x2) * x4
        p1 = _L8 + _L9 * x + (_L10 + _L11 * x) * x2 + (_L12 + _L13 * x + _L14 * x2) * x4
        out[i] = 0.5 * (out[i] + p0 + p1 * x8)


#: Lanes of a Doppler block when the range rows are contiguous across virtual
#: channels (complex ADC): 256 was 10 % faster than 128 for 128-point FFTs here.
WIDE_LANES = 256


@njit(cache=True)
def _accumulate_columns(dre, dim, o, c0, w, n_range, acc, d, log_form, floor):
    """Detection-matrix update from Doppler row d, columns [c0, c0 + w) of ``v * n_range + k``."""
    c = c0
    while c < c0 + w:
        v = c // n_range
        k = c - v * n_range
        seg = min(n_range - k, c0 + w - c)
        start = o + (c - c0)
        _accumulate(dre[start:start + seg], dim[start:start + seg], acc, _U(d * n_range + k), v == 0, log_form,
                    floor, _U(seg))
        c += seg


@njit(cache=True)
def _declutter_row(dre, dim, o, xf, msrc, w, wr, wi):
    """Doppler row ``D[d] -= M W[d]``: static clutter removal after the fact (see ``clutter``)."""
    pr = dre[o:o + w]
    pi = dim[o:o + w]
    ms = xf[msrc:msrc + 2 * w]
    for b in range(w):
        mr = ms[2 * b]
        mi = ms[2 * b + 1]
        pr[b] -= mr * wr - mi * wi
        pi[b] -= mr * wi + mi * wr


@njit(cache=True, nogil=True)
def _doppler_stage(xf, n_loops, n_virtual, n_range, row_len, wd, n_dop, plan, twr, twi,
                   log_form, floor, dre, dim, acc, clutter, wspec_r, wspec_i):
    """Windowed Doppler FFT of a range cube and detection-matrix accumulation.

    Parameters
    ----------
    xf : float32, flat
        The range cube ``(n_loops, n_virtual, row_len)`` complex64 as float32
        pairs; only the first ``n_range`` bins of each row are used.
    wd : float32 (n_loops,)
        Doppler window.
    dre, dim : float32, flat
        Out: the Doppler cube ``(n_dop, n_virtual, n_range)`` as two planes.
    acc : float64, flat ``(n_dop * n_range)``
        Out: per cell, the product over virtual channels of ``|X|² + floor``
        (``log_form``) or their sum (power form), layout ``[doppler][range]``.

    clutter : bool
        Static clutter removal: the cube then holds one more "loop", the range
        FFT of the windowed loop mean M (:func:`_iq_to_windowed_mean`), and
        each Doppler row becomes ``D[d] - M W[d]`` with ``W`` the Doppler
        window's spectrum (``wspec_r + j wspec_i``): by linearity exactly the
        FFT of the mean-removed loops, without a pass to remove the mean.
        Rows where ``W`` is 0 (all but 3 for a periodic Hann window) are skipped.

    Lanes are consecutive columns ``c = v * n_range + k`` of the cube: up to
    ``WIDE_LANES`` across virtual channels when ``row_len == n_range`` (the
    rows are then contiguous), else ``LANES`` within one channel. The first
    FFT pass reads (and windows) the range cube directly, the last writes the
    Doppler cube, and the detection matrix is accumulated from it: two sweeps
    over the scratch blocks fewer than gather + FFT + scatter (the stage is
    bound by memory traffic).
    """
    wide = row_len == n_range
    nb = WIDE_LANES if wide else LANES
    xr = np.zeros(n_dop * nb, np.float32)
    xi = np.zeros(n_dop * nb, np.float32)
    yr = np.zeros(n_dop * nb, np.float32)
    yi = np.zeros(n_dop * nb, np.float32)
    srcs = np.empty(4, np.uint64)
    gs = np.empty(4, np.float32)
    c_out = n_virtual * n_range
    n_pass = plan.shape[0]
    if wide:
        n_blocks = (c_out + nb - 1) // nb
    else:
        per_v = (n_range + nb - 1) // nb
        n_blocks = n_virtual * per_v
    for blk in range(n_blocks):
        if wide:
            c0 = blk * nb
            w = min(nb, c_out - c0)
        else:
            v = blk // per_v
            k0 = (blk - v * per_v) * nb
            c0 = v * n_range + k0
            w = min(nb, n_range - k0)
        v0 = c0 // n_range
        src0 = 2 * (v0 * row_len + (c0 - v0 * n_range))   # offset of the block in loop 0
        step = 2 * n_virtual * row_len                     # one loop further
        msrc = src0 + n_loops * step                       # the mean "loop" (clutter removal)
        uw = _U(w)
        if n_pass < 2:
            # tiny FFTs (2 or 4 points): gather, transform, scatter
            for m in range(n_dop):
                gr = xr[m * nb:m * nb + w]
                gi = xi[m * nb:m * nb + w]
                if m < n_loops:
                    src = xf[src0 + m * step:src0 + m * step + 2 * w]
                    g = wd[m]
                    for b in range(w):
                        gr[b] = src[2 * b] * g
                        gi[b] = src[2 * b + 1] * g
                else:
                    for b in range(w):
                        gr[b] = 0.0
                        gi[b] = 0.0
            res = _fft_lanes(xr, xi, yr, yi, plan, twr, twi, nb)
            rr = xr if res == 0 else yr
            ri = xi if res == 0 else yi
            for d in range(n_dop):
                dst = d * c_out + c0
                pr = dre[dst:dst + w]
                pi = dim[dst:dst + w]
                sr = rr[d * nb:d * nb + w]
                si = ri[d * nb:d * nb + w]
                for b in range(w):
                    pr[b] = sr[b]
                    pi[b] = si[b]
                if clutter and (wspec_r[d] != 0.0 or wspec_i[d] != 0.0):
                    _declutter_row(dre, dim, dst, xf, msrc, w, wspec_r[d], wspec_i[d])
                _accumulate_columns(dre, dim, dst, c0, w, n_range, acc, d, log_form, floor)
            continue
        # ---- first pass (m = 1) straight from the range cube
        r0 = plan[0, 0]
        l0 = plan[0, 1]
        off0 = plan[0, 3]
        for j in range(l0):
            if r0 == 4:
                for q in range(4):
                    mrow = j + q * l0
                    if mrow < n_loops:
                        srcs[q] = _U(src0 + mrow * step)
                        gs[q] = wd[mrow]
                    else:
                        srcs[q] = _U(src0)
                        gs[q] = 0.0
                t = off0 + 3 * j
                o = 4 * j
                _bf4_gather(xf, srcs[0], srcs[1], srcs[2], srcs[3], gs[0], gs[1], gs[2], gs[3], xr, xi,
                            _U(o * nb), _U((o + 1) * nb), _U((o + 2) * nb), _U((o + 3) * nb),
                            twr[t], twi[t], twr[t + 1], twi[t + 1], twr[t + 2], twi[t + 2], uw)
            else:
                m0 = j
                m1 = j + l0
                s0 = _U(src0 + m0 * step) if m0 < n_loops else _U(src0)
                s1 = _U(src0 + m1 * step) if m1 < n_loops else _U(src0)
                g0 = wd[m0] if m0 < n_loops else np.float32(0.0)
                g1 = wd[m1] if m1 < n_loops else np.float32(0.0)
                _bf2_gather(xf, s0, s1, g0, g1, xr, xi, _U(2 * j * nb), _U((2 * j + 1) * nb),
                            twr[off0 + j], twi[off0 + j], uw)
        # ---- middle passes, ping-pong
        src = 0
        for p in range(1, n_pass - 1):
            if src == 0:
                _fft_pass(xr, xi, yr, yi, plan[p, 0], plan[p, 1], plan[p, 2], plan[p, 3], twr, twi, nb)
            else:
                _fft_pass(yr, yi, xr, xi, plan[p, 0], plan[p, 1], plan[p, 2], plan[p, 3], twr, twi, nb)
            src = 1 - src
        sr = xr if src == 0 else yr
        si = xi if src == 0 else yi
        # ---- last pass (l = 1, no twiddles) into the Doppler cube, then the detection matrix
        rl = plan[n_pass - 1, 0]
        ml = plan[n_pass - 1, 2]
        for k in range(ml):
            if rl == 4:
                d0 = k
                d1 = k + ml
                d2 = k + 2 * ml
                d3 = k + 3 * ml
                _bf4_scatter(sr, si, _U(d0 * nb), _U(d1 * nb), _U(d2 * nb), _U(d3 * nb), dre, dim,
                             _U(d0 * c_out + c0), _U(d1 * c_out + c0), _U(d2 * c_out + c0), _U(d3 * c_out + c0), uw)
                for d in (d0, d1, d2, d3):
                    if clutter and (wspec_r[d] != 0.0 or wspec_i[d] != 0.0):
                        _declutter_row(dre, dim, d * c_out + c0, xf, msrc, w, wspec_r[d], wspec_i[d])
                    _accumulate_columns(dre, dim, d * c_out + c0, c0, w, n_range, acc, d, log_form, floor)
            else:
                d0 = k
                d1 = k + ml
                _bf2_scatter(sr, si, _U(d0 * nb), _U(d1 * nb), dre, dim, _U(d0 * c_out + c0), _U(d1 * c_out + c0),
                             uw)
                for d in (d0, d1):
                    if clutter and (wspec_r[d] != 0.0 or wspec_i[d] != 0.0):
                        _declutter_row(dre, dim, d * c_out + c0, xf, msrc, w, wspec_r[d], wspec_i[d])
                    _accumulate_columns(dre, dim, d * c_out + c0, c0, w, n_range, acc, d, log_form, floor)


# --------------------------------------------------------------------------- public


def window_spectrum(window, n_fft: int, *, tol: float = 1e-7):
    """DFT of a window zero-padded to ``n_fft``, float32 (real, imag), with ``|W| <= tol max|W|`` set to 0.

    A periodic Hann window of ``n_fft`` points has three non-zero bins, a
    periodic Blackman five. Used to remove the loop mean after the Doppler FFT.
    """
    w = np.fft.fft(np.asarray(window, dtype=np.float64), n=int(n_fft))
    w[np.abs(w) <= tol * np.abs(w).max()] = 0.0
    return w.real.astype(np.float32), w.imag.astype(np.float32)



def _as_lines(x):
    """Classify an input as complex samples, int IQ pairs or real samples."""
    x = np.asarray(x)
    if np.iscomplexobj(x):
        return "complex", x
    if np.issubdtype(x.dtype, np.integer) and x.ndim >= 2 and x.shape[-1] == 2:
        return "iq", x
    if np.issubdtype(x.dtype, np.integer) or np.issubdtype(x.dtype, np.floating):
        return "real", x
    raise ParameterError(f"ADC data of dtype {x.dtype} is neither complex, integer I/Q pairs nor real")


def adc_to_windowed(x, window="blackman", n_fft=None, *, normalize=True) -> np.ndarray:
    """Samples along the last axis, windowed and zero-padded, as complex64.

    Parameters
    ----------
    x : array_like
        int16 I/Q ``(..., n_samples, 2)`` (I first), complex ``(..., n_samples)``
        or real ``(..., n_samples)``.
    window, normalize : see :func:`get_window`
    n_fft : int, optional
        Output length (>= n_samples); default n_samples.

    Returns
    -------
    numpy.ndarray
        complex64 ``(..., n_fft)``.
    """
    kind, x = _as_lines(x)
    n_samples = x.shape[-2] if kind == "iq" else x.shape[-1]
    n_fft = n_samples if n_fft is None else int(n_fft)
    if n_fft < n_samples:
        raise ParameterError(f"n_fft = {n_fft} is outside the allowed range [{n_samples}, inf] (n_samples)")
    w = get_window(window, n_samples, normalize=normalize)
    lead = x.shape[:-2] if kind == "iq" else x.shape[:-1]
    out = np.empty(lead + (n_fft,), np.complex64)
    if out.size == 0:
        return out
    flat_out = out.reshape(-1).view(np.float32)
    n_lines = int(np.prod(lead)) if lead else 1
    if kind == "iq":
        a = np.ascontiguousarray(x)
        if a.dtype not in (np.int16, np.float32):
            a = a.astype(np.float32)
        _iq_to_windowed(a.reshape(-1), np.repeat(w, 2), n_lines, n_samples, n_fft, flat_out)
    elif kind == "complex":
        a = np.ascontiguousarray(x, dtype=np.complex64).reshape(-1).view(np.float32)
        _iq_to_windowed(a, np.repeat(w, 2), n_lines, n_samples, n_fft, flat_out)
    else:
        a = np.ascontiguousarray(x)
        if a.dtype not in (np.int16, np.float32):
            a = a.astype(np.float32)
        _real_to_windowed(a.reshape(-1), w, n_lines, n_samples, n_fft, flat_out)
    return out


def range_fft(x, n_fft=None, window="blackman", *, normalize=True, real_half=None) -> np.ndarray:
    """Range FFT of ADC samples along the last axis.

    Parameters
    ----------
    x : array_like
        int16 I/Q ``(..., n_samples, 2)``, complex ``(..., n_samples)``, or
        real ``(..., n_samples)`` ADC data.
    n_fft : int, optional
        FFT length with zero-padding; default the next power of two >= n_samples.
    window : window spec, default ``"blackman"`` (TI's xWR16xx demo choice)
    normalize : bool
        Unit-sum window: a tone of amplitude A peaks at A.
    real_half : bool, optional
        Keep only bins ``[0, n_fft/2)``; default True for real input, False otherwise.

    Returns
    -------
    numpy.ndarray
        complex64 ``(..., n_range)``; bin k is the beat frequency ``k Fs / n_fft``.

    Examples
    --------
    >>> n = 64
    >>> t = np.arange(n)
    >>> tone = 100 * np.exp(2j * np.pi * 5 * t / n)
    >>> spec = range_fft(tone, window=None)
    >>> int(np.argmax(np.abs(spec))), round(float(np.abs(spec).max()), 3)
    (5, 100.0)
    """
    kind, _ = _as_lines(x)
    n_samples = np.shape(x)[-2] if kind == "iq" else np.shape(x)[-1]
    n_fft = next_power_of_two(n_samples) if n_fft is None else int(n_fft)
    buf = adc_to_windowed(x, window, n_fft, normalize=normalize)
    out = scipy.fft.fft(buf, axis=-1, overwrite_x=True, workers=1)
    half = (kind == "real") if real_half is None else bool(real_half)
    return out[..., : n_fft // 2] if half else out


def doppler_fft(x, n_fft=None, window="hann", *, axis=0, normalize=True) -> np.ndarray:
    """Doppler FFT along the loop axis (numba kernel, SIMD across the other axes).

    Parameters
    ----------
    x : array_like, complex
        A range cube, loops along ``axis`` (``(n_loops, n_virtual, n_range)`` by default).
    n_fft : int, optional
        FFT length with zero-padding; default the next power of two >= n_loops.
    window : window spec, default ``"hann"``
    axis : int
        The loop axis.

    Returns
    -------
    numpy.ndarray
        complex64, the same shape with ``n_fft`` along ``axis``; bin k in FFT
        order: a receding target (phase growing over loops) has ``k < n_fft/2``.

    Examples
    --------
    >>> loops = np.arange(16)
    >>> x = np.exp(2j * np.pi * 3 * loops / 16)[:, None] * np.ones((1, 4))
    >>> int(np.argmax(np.abs(doppler_fft(x, window=None)[:, 0])))
    3
    """
    x = np.asarray(x)
    if x.ndim == 0:
        raise ParameterError("doppler_fft needs at least one axis")
    axis = int(axis)
    if not -x.ndim <= axis < x.ndim:
        raise ParameterError(f"axis = {axis} is outside the allowed range [{-x.ndim}, {x.ndim - 1}]")
    xm = np.moveaxis(x, axis, 0)
    n_loops = xm.shape[0]
    n_fft = next_power_of_two(n_loops) if n_fft is None else int(n_fft)
    if n_fft < n_loops:
        raise ParameterError(f"n_fft = {n_fft} is outside the allowed range [{n_loops}, inf] (n_loops)")
    w = get_window(window, n_loops, normalize=normalize)
    rest = xm.shape[1:]
    cols = int(np.prod(rest)) if rest else 1
    x2 = np.ascontiguousarray(xm, dtype=np.complex64).reshape(n_loops, cols)
    if is_power_of_two(n_fft) and n_fft >= 2 and cols > 0:
        plan, twr, twi = fft_plan(n_fft)
        out = np.empty((n_fft, cols), np.complex64)
        _fft_columns(x2, w, n_fft, plan, twr, twi, out)
    else:
        out = scipy.fft.fft(x2 * w[:, None], n=n_fft, axis=0, workers=1).astype(np.complex64)
    return np.moveaxis(out.reshape((n_fft,) + rest), 0, axis)


def remove_static_clutter(x, axis=0) -> np.ndarray:
    """Subtract the mean over ``axis`` (the loops): TI's ``clutterRemoval``.

    Returns a new array of the same dtype (complex64 for complex64 input).
    """
    x = np.asarray(x)
    mean = x.mean(axis=axis, keepdims=True, dtype=np.complex128 if np.iscomplexobj(x) else np.float64)
    return (x - mean).astype(x.dtype if np.iscomplexobj(x) or np.issubdtype(x.dtype, np.floating) else np.float64)


def dc_range_signature_bins(negative_bin: int, positive_bin: int, n_range: int) -> np.ndarray:
    """Range bins covered by ``calibDcRangeSig``: ``negative_bin .. positive_bin``, negatives wrapped.

    Examples
    --------
    >>> dc_range_signature_bins(-2, 3, 16).tolist()
    [14, 15, 0, 1, 2, 3]
    """
    lo, hi = int(negative_bin), int(positive_bin)
    if lo > 0 or hi < 0:
        raise ParameterError(f"calibDcRangeSig bins [{lo}, {hi}] must satisfy negative_bin <= 0 <= positive_bin")
    if hi - lo + 1 > n_range:
        raise ParameterError(f"calibDcRangeSig covers {hi - lo + 1} bins; the range FFT has only {n_range}")
    return np.arange(lo, hi + 1) % n_range


def estimate_dc_range_signature(range_cube, bins, *, loop_axis=0) -> np.ndarray:
    """Mean over loops of a range cube at ``bins`` (complex128 ``(..., len(bins))``)."""
    x = np.moveaxis(np.asarray(range_cube), loop_axis, 0)
    return x[..., np.asarray(bins)].mean(axis=0, dtype=np.complex128)


def subtract_dc_range_signature(range_cube, signature, bins, *, loop_axis=0) -> np.ndarray:
    """Subtract a signature from every loop of a range cube at ``bins`` (a copy)."""
    x = np.array(range_cube, copy=True)
    xm = np.moveaxis(x, loop_axis, 0)
    xm[..., np.asarray(bins)] -= np.asarray(signature).astype(x.dtype)
    return x


def detection_matrix(doppler_cube, form="log2", *, floor=POWER_FLOOR) -> np.ndarray:
    """Detection matrix of a Doppler cube ``(n_doppler, n_virtual, n_range)``.

    Parameters
    ----------
    form : ``"log2"`` or ``"power"``
        ``"log2"``: TI's form, the sum over virtual channels of
        ``log2 |X|`` (computed as ``0.5 log2(|X|² + floor)``);
        ``"power"``: the sum over virtual channels of ``|X|²``.

    Returns
    -------
    numpy.ndarray
        float64 ``(n_range, n_doppler)``.
    """
    x = np.asarray(doppler_cube)
    if x.ndim != 3:
        raise ParameterError(f"doppler_cube must be (n_doppler, n_virtual, n_range), got shape {x.shape}")
    p = (x.real.astype(np.float64) ** 2 + x.imag.astype(np.float64) ** 2)
    if form == "log2":
        det = 0.5 * np.log2(p + floor).sum(axis=1)
    elif form == "power":
        det = p.sum(axis=1)
    else:
        raise ParameterError(f"form = {form!r} is not one of 'log2', 'power'")
    return np.ascontiguousarray(det.T)


def range_doppler_map(virtual_cube, *, range_window="blackman", doppler_window="hann", n_range_fft=None,
                      n_doppler_fft=None, clutter_removal=False, form="log2"):
    """Range FFT, optional clutter removal, Doppler FFT and detection matrix of one virtual cube.

    ``virtual_cube``: int16 I/Q ``(n_loops, n_virtual, n_samples, 2)`` or complex
    ``(n_loops, n_virtual, n_samples)``. Returns ``(doppler_cube, det)``.
    """
    r = range_fft(virtual_cube, n_range_fft, range_window)
    if clutter_removal:
        r = remove_static_clutter(r, axis=0)
    d = doppler_fft(r, n_doppler_fft, doppler_window, axis=0)
    return d, detection_matrix(d, form)
