"""Angle of arrival over the TDM-MIMO virtual array: zero-padded angle FFT, interpolated peak, elevation.

Sign convention, from the IF convention (``../shared/DESIGN.md``): a virtual
element at horizontal position ``p`` and height ``h`` (wavelengths, board
frame: +x right, +z up) sees a target at azimuth ``az`` (positive towards
+x) and elevation ``el`` with the phase ``-2π (p sin(az) cos(el) + h sin(el))``
(it is nearer to the target, so its delay is shorter). The beamformer
``S(u) = Σ x_v exp(+j 2π p_v u)`` therefore peaks at ``u = sin(az) cos(el)``.
On a uniform row of spacing ``d`` this is a zero-padded FFT: this module
evaluates it on the FFT's grid ``u_q = (q - M/2) / (M d)``, ``q = 0..M-1``
(the FFT bin ``(M/2 - q) mod M`` of the channels placed at ``p / d``),
interpolates the peak with a parabola through ``|S|`` at the three bins
around it, and evaluates ``S`` at the interpolated ``u`` exactly.

This is TI's convention (the SDK's AoA DPU, ``aoaprocdsp.c``): the boards'
channels run from +x towards −x (:mod:`fmcw.boards`), ``p_n = −n d`` for
channel ``n`` of the azimuth row in TDM order, so ``S(u)`` is TI's forward
FFT ``Σ x_n exp(−j 2π k n / M)`` over the channels with ``k/M = u d``: a
phase that grows along the channels peaks at ``k > 0`` and gives ``u > 0``,
``x = R u`` (TI: ``Wx = 2k/M``, ``x = R·Wx`` for ``d = λ/2``).

Elevation, on boards with elevated virtual channels (xWR14xx/18xx/68xx
with three TX): the phase of ``S_row(u) conj(S_base(u))`` at the azimuth
peak is ``-2π Δh sin(el)`` for a row ``Δh`` wavelengths above the base row,
so ``sin(el) = phase(S_base conj(S_row)) / (2π Δh)``. This is TI's formula
(SDK 3.x xwr18xx/xwr68xx AoA DPU, ``AoAProcDSP_XYZestimation``):
``Wz = phase(P_az · conj(P_el)) / π + 2 Wx`` with ``P_az, P_el`` the
azimuth and elevation FFTs at the azimuth peak, ``z = R·Wz``, ``x = R·Wx``,
``y = sqrt(R² − x² − z²)``; its ``+2 Wx`` undoes the elevated row's
horizontal offset of two channels, which the beams here include by being
evaluated at every channel's true position. A target above the board
(el > 0) gives z > 0. Then ``az = asin(u / cos(el))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from ..boards import Board, board_for_config, get_board  # noqa: F401 - board_for_config: re-exported
from ..errors import ParameterError
from .mimo import _velocity_hypotheses, tdm_slot_of_virtual
from .peaks import _parabola

__all__ = ["VirtualArray", "AngleParams", "angle_params", "angle_spectrum", "estimate_angles", "board_for_config"]


@dataclass(frozen=True, eq=False)
class VirtualArray:
    """The virtual array of one frame layout, ready for angle estimation.

    Build it with :meth:`from_config` or :meth:`from_board`.

    Attributes
    ----------
    positions : float64 ``(n_virtual, 2)``
        (horizontal, vertical) position of each virtual channel in
        wavelengths at the processing frequency.
    n_tx, n_rx : int
        TDM slots and RX channels (``v = slot * n_rx + rx``).
    base : int64 ``(n_base,)``
        Virtual channels of the base (azimuth) row: the height with most channels.
    base_index : int64 ``(n_base,)``
        Their positions in units of ``spacing`` (FFT placement).
    spacing : float
        Element spacing of the base row, wavelengths.
    rows : int64 ``(n_virtual,)``
        Elevated-row id of each channel, -1 for base-row and other channels.
    row_dh : float64 ``(n_rows,)``
        Height of each elevated row above the base row, wavelengths.
    n_fft : int
        Angle-FFT size M.
    """

    positions: np.ndarray
    n_tx: int
    n_rx: int
    base: np.ndarray
    base_index: np.ndarray
    spacing: float
    rows: np.ndarray
    row_dh: np.ndarray
    n_fft: int

    @classmethod
    def from_board(cls, board, tx_order, rx_channels=None, frequency_hz=None, n_fft=64) -> "VirtualArray":
        """From a :class:`fmcw.boards.Board` (or its name) and the frame's TDM order.

        ``frequency_hz`` scales the board's design-wavelength geometry to the
        processing frequency (default: the design frequency).
        """
        if isinstance(board, str):
            board = get_board(board)
        tx_order = tuple(int(t) for t in tx_order)
        rx = tuple(range(board.n_rx)) if rx_channels is None else tuple(int(r) for r in rx_channels)
        scale = 1.0 if frequency_hz is None else float(frequency_hz) / board.design_frequency_hz
        pos = board.virtual_lambda(tx_order, rx) * scale
        n_fft = int(n_fft)
        heights = np.round(pos[:, 1] / scale, 6)
        values, counts = np.unique(heights, return_counts=True)
        h0 = values[np.argmax(counts)]
        base = np.flatnonzero(heights == h0).astype(np.int64)
        xs = pos[base, 0]
        if base.size > 1:
            diffs = np.diff(np.unique(np.round(xs / scale, 6)))
            spacing = float(diffs.min()) * scale if diffs.size else 0.5 * scale
        else:
            spacing = 0.5 * scale
        rel = (xs - xs.min()) / spacing
        idx = np.round(rel).astype(np.int64)
        if np.max(np.abs(rel - idx)) > 1e-6:
            raise ParameterError(f"the base row of {board.name} with tx_order {tx_order} is not on a uniform grid")
        idx = idx + int(round(xs.min() / spacing))
        if n_fft < 2 or n_fft & (n_fft - 1) or n_fft < int(idx.max() - idx.min() + 1):
            raise ParameterError(f"n_angle_fft = {n_fft} must be a power of two >= the array span "
                                 f"{int(idx.max() - idx.min() + 1)}")
        rows = -np.ones(pos.shape[0], np.int64)
        dh = []
        for h in values:
            if h == h0:
                continue
            members = np.flatnonzero(heights == h)
            rows[members] = len(dh)
            dh.append(float((h - h0) * scale))
        arr = cls(pos, len(tx_order), len(rx), base, idx, float(spacing), rows, np.asarray(dh, np.float64), n_fft)
        for a in (arr.positions, arr.base, arr.base_index, arr.rows, arr.row_dh):
            a.setflags(write=False)
        return arr

    @classmethod
    def from_config(cls, cfg, board=None, n_fft=64) -> "VirtualArray":
        """For a :class:`fmcw.config.RadarConfig` at its centre frequency."""
        board = board_for_config(cfg) if board is None else (get_board(board) if isinstance(board, str) else board)
        return cls.from_board(board, cfg.tx_order, cfg.rx_channels, cfg.center_frequency_hz, n_fft)

    @property
    def n_virtual(self) -> int:
        return int(self.positions.shape[0])

    @property
    def has_elevation(self) -> bool:
        return self.row_dh.size > 0

    @property
    def slots(self) -> np.ndarray:
        return tdm_slot_of_virtual(self.n_tx, self.n_rx)

    @property
    def u_grid(self) -> np.ndarray:
        """Direction cosines ``u_q = (q - M/2) / (M spacing)`` of the grid, float64 ``(M,)``."""
        m = self.n_fft
        return (np.arange(m) - m // 2) / (m * self.spacing)

    def steering(self) -> np.ndarray:
        """``exp(+j 2π p_b u_q)`` on the grid, complex128 ``(M, n_base)``, from the integer placement."""
        m = self.n_fft
        q = np.arange(m)[:, None] - m // 2
        return np.exp(2j * np.pi * ((q * self.base_index[None, :]) % m) / m)


def angle_spectrum(x, array: VirtualArray) -> np.ndarray:
    """Beamformer power ``|S(u_q)|²`` over the grid of ``array``, float64 ``(..., M)``.

    ``x``: complex ``(..., n_virtual)``, already Doppler-compensated.
    """
    x = np.asarray(x)
    if x.shape[-1] != array.n_virtual:
        raise ParameterError(f"x has {x.shape[-1]} channels on its last axis; the array has {array.n_virtual}")
    s = x[..., array.base] @ array.steering().T
    return np.abs(s) ** 2


class AngleParams(NamedTuple):
    """Everything the angle kernel needs besides the data, built once by :func:`angle_params`."""

    n_doppler: int
    n_tx: int
    n_rx: int
    extended_velocity: bool     # test the n_tx velocity hypotheses (extendedMaxVelocity)
    doppler_compensation: bool  # TDM-MIMO Doppler phase compensation
    comp_r: np.ndarray          # rx_phase_comp, float64 (n_virtual,) real and imaginary parts
    comp_i: np.ndarray
    base: np.ndarray            # virtual channels of the azimuth row, int64
    idx_h: np.ndarray           # horizontal position of every channel in units of spacing, int64
    row_chans: np.ndarray       # channels of the elevated rows, row by row, int64
    row_start: np.ndarray       # row r is row_chans[row_start[r]:row_start[r + 1]]
    row_dh: np.ndarray          # height of each elevated row above the base row, wavelengths
    spacing: float              # base-row spacing, wavelengths
    ster_r: np.ndarray          # steering on the FFT grid, float64 (n_base, M), real and imaginary parts
    ster_i: np.ndarray
    multi_obj: bool             # multiObjBeamForming on
    multi_obj_threshold: float


def angle_params(array: VirtualArray, n_doppler: int, *, extended_velocity=False, doppler_compensation=True,
                 rx_phase_comp=None, multi_obj_threshold=None) -> AngleParams:
    """The :class:`AngleParams` of a virtual array and a Doppler-FFT size (see :func:`estimate_angles`)."""
    if not isinstance(array, VirtualArray):
        raise ParameterError(f"array must be a VirtualArray, got {type(array).__name__}")
    n_doppler = int(n_doppler)
    if n_doppler < 1:
        raise ParameterError(f"n_doppler = {n_doppler} is outside the allowed range [1, inf]")
    nv = array.n_virtual
    comp = np.ones(nv, np.complex128) if rx_phase_comp is None else \
        np.asarray(rx_phase_comp, dtype=np.complex128).reshape(-1)
    if comp.size != nv:
        raise ParameterError(f"rx_phase_comp has {comp.size} coefficients; the array has {nv} virtual channels")
    if multi_obj_threshold is not None and not 0.0 <= float(multi_obj_threshold) <= 1.0:
        raise ParameterError(f"multi_obj_threshold = {multi_obj_threshold} is outside the allowed range [0, 1]")
    idx = np.round(array.positions[:, 0] / array.spacing).astype(np.int64)
    if np.max(np.abs(idx * array.spacing - array.positions[:, 0])) > 1e-6:
        raise ParameterError("virtual channels off the base row's grid are not supported")
    order = np.argsort(array.rows, kind="stable")
    order = order[array.rows[order] >= 0].astype(np.int64)
    counts = np.bincount(array.rows[array.rows >= 0], minlength=array.row_dh.size)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    ster = array.steering().T
    return AngleParams(n_doppler, array.n_tx, array.n_rx, bool(extended_velocity), bool(doppler_compensation),
                       np.ascontiguousarray(comp.real), np.ascontiguousarray(comp.imag),
                       np.ascontiguousarray(array.base, dtype=np.int64), idx, order, start,
                       np.ascontiguousarray(array.row_dh, dtype=np.float64), float(array.spacing),
                       np.ascontiguousarray(ster.real), np.ascontiguousarray(ster.imag),
                       multi_obj_threshold is not None, float(multi_obj_threshold or 0.0))


# ------------------------------------------------------------------ kernel


@njit(cache=True)
def _beam_at(xr, xi, chans, idx_h, spacing, u):
    """``S(u) = sum_v x_v exp(+j 2π p_v u)`` over ``chans``, ``p_v = idx_h[v] * spacing``.

    One sincos: the phasor of the grid step raised to each integer position.
    """
    ph = 2.0 * np.pi * spacing * u
    zr = math.cos(ph)
    zi = math.sin(ph)
    sr = 0.0
    si = 0.0
    for j in range(chans.size):
        v = chans[j]
        n = idx_h[v]
        # z^n by repeated squaring (n may be negative)
        pr = 1.0
        pi = 0.0
        br = zr
        bi = zi if n >= 0 else -zi
        e = n if n >= 0 else -n
        while e > 0:
            if e & 1:
                t = pr * br - pi * bi
                pi = pr * bi + pi * br
                pr = t
            t = br * br - bi * bi
            bi = 2.0 * br * bi
            br = t
            e >>= 1
        sr += xr[v] * pr - xi[v] * pi
        si += xr[v] * pi + xi[v] * pr
    return sr, si


@njit(cache=True)
def _point_angles(xr, xi, base, idx_h, row_chans, row_start, row_dh, spacing, m, q, pw):
    """Interpolated direction and elevation of the spectrum peak at grid bin q."""
    a = math.sqrt(pw[q - 1 if q > 0 else m - 1])
    b = math.sqrt(pw[q])
    c = math.sqrt(pw[q + 1 if q + 1 < m else 0])
    u = (q + _parabola(a, b, c) - m // 2) / (m * spacing)
    br, bi = _beam_at(xr, xi, base, idx_h, spacing, u)
    amp = math.sqrt(br * br + bi * bi) / base.size
    sin_el = 0.0
    if row_dh.size > 0:
        num = 0.0
        wsum = 0.0
        for r in range(row_dh.size):
            rr, ri = _beam_at(xr, xi, row_chans[row_start[r]:row_start[r + 1]], idx_h, spacing, u)
            # S_row conj(S_base)
            pr = rr * br + ri * bi
            pi = ri * br - rr * bi
            mag = math.sqrt(rr * rr + ri * ri)
            phase = math.atan2(pi, pr)
            num += mag * (-phase / (2.0 * np.pi * row_dh[r]))
            wsum += mag
        if wsum > 0.0:
            sin_el = num / wsum
        sin_el = min(1.0, max(-1.0, sin_el))
    cos_el = math.sqrt(1.0 - sin_el * sin_el)
    s_az = u / cos_el if cos_el > 0.0 else 0.0
    s_az = min(1.0, max(-1.0, s_az))
    return math.asin(s_az), math.asin(sin_el), amp, u


@njit(cache=True)
def _estimate_angles(dre, dim, n_range, r_bin, d_bin, kd, ap, out_det, out_az, out_el, out_amp, out_u, out_h):
    """Angles of detections; returns the number of points written (<= 2 per detection).

    ``dre, dim``: Doppler cube planes ``(n_doppler, n_virtual, n_range)``,
    flat; ``r_bin, d_bin``: the detections' cells; ``kd``: their signed,
    interpolated Doppler bins; ``ap``: :class:`AngleParams`. Each velocity
    hypothesis (:func:`fmcw.dsp.mimo._velocity_hypotheses`) is compensated
    and the one with the highest spectrum peak kept.
    """
    n_dop = ap.n_doppler
    n_tx = ap.n_tx
    n_rx = ap.n_rx
    comp_r = ap.comp_r
    comp_i = ap.comp_i
    base = ap.base
    idx_h = ap.idx_h
    row_chans = ap.row_chans
    row_start = ap.row_start
    row_dh = ap.row_dh
    spacing = ap.spacing
    ster_r = ap.ster_r
    ster_i = ap.ster_i
    multi_thr = ap.multi_obj_threshold
    n_virtual = comp_r.size
    hyps = np.zeros(max(1, n_tx), np.int64)
    nbase = base.size
    m = ster_r.shape[1]
    xr = np.empty(n_virtual)
    xi = np.empty(n_virtual)
    cr = np.empty(n_virtual)
    ci = np.empty(n_virtual)
    sr = np.empty(m)
    si = np.empty(m)
    pw = np.empty(m)
    best_pw = np.empty(m)
    best_xr = np.empty(n_virtual)
    best_xi = np.empty(n_virtual)
    n_out = 0
    plane = n_virtual * n_range
    for i in range(r_bin.size):
        off = d_bin[i] * plane + r_bin[i]
        for v in range(n_virtual):
            a = dre[off + v * n_range]
            b = dim[off + v * n_range]
            xr[v] = a * comp_r[v] - b * comp_i[v]
            xi[v] = a * comp_i[v] + b * comp_r[v]
        best = -1.0
        best_h = 0
        best_q = 0
        n_hyp = _velocity_hypotheses(kd[i], n_dop, n_tx, ap.extended_velocity, hyps)
        for hh in range(n_hyp):
            h = hyps[hh]
            k = (kd[i] + h * n_dop) if ap.doppler_compensation else 0.0
            # slot s turned by exp(-j 2π k s / (n_dop n_tx)): powers of one phasor
            ph = -2.0 * np.pi * k / (n_dop * n_tx)
            zr = math.cos(ph)
            zi = math.sin(ph)
            fr = 1.0
            fi = 0.0
            for slot in range(n_tx):
                for rx in range(n_rx):
                    v = slot * n_rx + rx
                    cr[v] = xr[v] * fr - xi[v] * fi
                    ci[v] = xr[v] * fi + xi[v] * fr
                t = fr * zr - fi * zi
                fi = fr * zi + fi * zr
                fr = t
            for q in range(m):
                sr[q] = 0.0
                si[q] = 0.0
            for j in range(nbase):
                v = base[j]
                a = cr[v]
                b = ci[v]
                ar = ster_r[j]
                ai = ster_i[j]
                for q in range(m):
                    sr[q] += a * ar[q] - b * ai[q]
                    si[q] += a * ai[q] + b * ar[q]
            top = -1.0
            qtop = 0
            for q in range(m):
                p = sr[q] * sr[q] + si[q] * si[q]
                pw[q] = p
                if p > top:
                    top = p
                    qtop = q
            if top > best:
                best = top
                best_h = h
                best_q = qtop
                for q in range(m):
                    best_pw[q] = pw[q]
                for v in range(n_virtual):
                    best_xr[v] = cr[v]
                    best_xi[v] = ci[v]
        az, el, amp, u = _point_angles(best_xr, best_xi, base, idx_h, row_chans, row_start, row_dh, spacing, m,
                                       best_q, best_pw)
        out_det[n_out] = i
        out_az[n_out] = az
        out_el[n_out] = el
        out_amp[n_out] = amp
        out_u[n_out] = u
        out_h[n_out] = best_h
        n_out += 1
        if ap.multi_obj:
            q2 = -1
            p2 = -1.0
            prev = best_pw[m - 1]
            for q in range(m):
                p = best_pw[q]
                nxt = best_pw[q + 1] if q + 1 < m else best_pw[0]
                if q != best_q and p > prev and p >= nxt and p > p2:
                    p2 = p
                    q2 = q
                prev = p
            if q2 >= 0 and p2 > multi_thr * best:
                az, el, amp, u = _point_angles(best_xr, best_xi, base, idx_h, row_chans, row_start, row_dh, spacing,
                                               m, q2, best_pw)
                out_det[n_out] = i
                out_az[n_out] = az
                out_el[n_out] = el
                out_amp[n_out] = amp
                out_u[n_out] = u
                out_h[n_out] = best_h
                n_out += 1
    return n_out


def estimate_angles(x, array: VirtualArray, doppler_bin=0.0, n_doppler=1, *, extended_velocity=False,
                    multi_obj_threshold=None, rx_phase_comp=None, doppler_compensation=True):
    """Azimuth and elevation of detections from their virtual-channel vectors.

    Parameters
    ----------
    x : complex ``(n_det, n_virtual)``
        Doppler-cube values of each detection, not yet compensated.
    array : VirtualArray
    doppler_bin : float or ``(n_det,)``
        Signed, possibly interpolated, Doppler bin of each detection.
    n_doppler : int
        Doppler FFT size.
    extended_velocity : bool
        Test the ``n_tx`` velocity hypotheses (TI's extendedMaxVelocity).
    multi_obj_threshold : float, optional
        TI's multiObjBeamForming: a second spectrum peak whose power exceeds
        this fraction of the first gives a second point.
    rx_phase_comp : complex ``(n_virtual,)``, optional
        Per-channel calibration (compRangeBiasAndRxChanPhase), applied first.
    doppler_compensation : bool
        Remove the TDM-MIMO Doppler phase before the angle FFT (default on).

    Returns
    -------
    dict of numpy.ndarray
        ``detection`` (index into x), ``azimuth_rad``, ``elevation_rad``,
        ``amplitude`` (per-channel amplitude of the beam, units of x),
        ``u`` (direction cosine), ``hypothesis`` (velocity wrap ``h``).
    """
    x = np.asarray(x)
    if x.ndim != 2 or x.shape[1] != array.n_virtual:
        raise ParameterError(f"x must be (n_det, {array.n_virtual}), got shape {x.shape}")
    n_det = x.shape[0]
    kd = np.ascontiguousarray(np.broadcast_to(np.asarray(doppler_bin, dtype=np.float64), (n_det,)))
    if not np.all(np.isfinite(kd)):
        raise ParameterError("doppler_bin must be finite")
    ap = angle_params(array, n_doppler, extended_velocity=extended_velocity,
                      doppler_compensation=doppler_compensation, rx_phase_comp=rx_phase_comp,
                      multi_obj_threshold=multi_obj_threshold)
    # the kernel reads a Doppler cube (n_doppler, n_virtual, n_range) of float32 planes: here one
    # Doppler row whose "range bins" are the detections
    cube_r = np.ascontiguousarray(x.real.T, dtype=np.float32).reshape(-1)
    cube_i = np.ascontiguousarray(x.imag.T, dtype=np.float32).reshape(-1)
    out = (np.empty(2 * n_det, np.int64), np.empty(2 * n_det), np.empty(2 * n_det), np.empty(2 * n_det),
           np.empty(2 * n_det), np.empty(2 * n_det, np.int64))
    n = _estimate_angles(cube_r, cube_i, n_det, np.arange(n_det, dtype=np.int64), np.zeros(n_det, np.int64), kd,
                         ap, *out)
    names = ("detection", "azimuth_rad", "elevation_rad", "amplitude", "u", "hypothesis")
    return {k: v[:n] for k, v in zip(names, out)}
