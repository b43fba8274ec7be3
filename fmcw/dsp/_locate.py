"""The chain's detection back end, fused into one numba call of the public steps' kernels.

After the first CFAR pass everything touches only the detected cells, and
done step by step from Python it costs more than the FFTs. :func:`_locate`
runs, in one call, the same ``@njit`` kernels that the public functions
call (numba inlines calls between njit functions):

============================  =====================================================
second CFAR pass              :func:`fmcw.dsp.cfar._second_pass` (:func:`~fmcw.dsp.cfar_two_pass`)
peak grouping, range limits   :func:`fmcw.dsp.cfar._group_peaks` (:func:`~fmcw.dsp.group_peaks`)
cfarFovCfg                    :func:`fmcw.dsp.fov._in_cfar_fov` (:func:`~fmcw.dsp.cfar_fov_mask`)
the strongest ``max_points``  :func:`_strongest` (chain only)
range/Doppler interpolation   :func:`fmcw.dsp.peaks._refine_peaks` (:func:`~fmcw.dsp.refine_peaks`)
hypotheses, compensation,     :func:`fmcw.dsp.angle._estimate_angles` (:func:`~fmcw.dsp.estimate_angles`)
angles
aoaFovCfg                     :func:`fmcw.dsp.fov._in_aoa_fov` (:func:`~fmcw.dsp.aoa_fov_mask`)
point fields                  :func:`fmcw.dsp.points._write_point` (:func:`~fmcw.dsp.make_point_cloud`)
============================  =====================================================

Each stage takes its parameters as one named tuple built once by the
chain (:class:`LocateParams` holds them), so no two numbers can change
places. :func:`locate_stages` runs the same steps one at a time from Python
and returns what each produced (``Chain.stages``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from .angle import AngleParams, _estimate_angles
from .cfar import CfarKernel, GroupParams, _group_peaks, _second_pass
from .fov import AoaFov, CfarFov, _in_aoa_fov, _in_cfar_fov
from .mimo import _signed_bin
from .peaks import _refine_peaks
from .points import PointParams, _snr_db, _write_point

__all__ = ["LocateParams", "locate_stages"]


class LocateParams(NamedTuple):
    """The back end of one chain: frame layout and the parameters of each stage."""

    n_doppler: int
    n_range: int
    range_first: bool          # the first CFAR pass ran along range (rows of det are Doppler bins)
    second_pass: CfarKernel
    grouping: GroupParams
    cfar_fov: CfarFov
    max_points: int            # 0: keep all
    interpolate: bool
    log_form: bool             # the detection matrix holds log2 magnitudes (else powers)
    angles: AngleParams
    aoa_fov: AoaFov
    points: PointParams


@njit(cache=True)
def _strongest(det, r, d, keep, max_points):
    """Indices of the kept cells; with ``max_points > 0`` only the strongest that many (in cell order)."""
    n_det = 0
    for j in range(keep.size):
        n_det += keep[j]
    sel = np.empty(n_det, np.int64)
    n_det = 0
    for j in range(keep.size):
        if keep[j]:
            sel[n_det] = j
            n_det += 1
    if max_points > 0 and n_det > max_points:
        strength = np.empty(n_det)
        for j in range(n_det):
            strength[j] = -det[d[sel[j]], r[sel[j]]]
        top = np.sort(np.argsort(strength, kind="mergesort")[:max_points])
        sel = sel[top]
    return sel


@njit(cache=True)
def _signed_bins(d, n_dop, doppler_offset):
    """Signed Doppler bins (``k - N`` for ``k >= N/2``) and the interpolated ones."""
    ks = np.empty(d.size, np.int64)
    kd = np.empty(d.size)
    for j in range(d.size):
        ks[j] = _signed_bin(d[j], n_dop)
        kd[j] = ks[j] + doppler_offset[j]
    return ks, kd


@njit(cache=True)
def _write_points(det, r, d, noise, dr, ks, kd, o_det, o_az, o_el, o_amp, o_h, n_pts, aoa, pp, frame,
                  timestamp_s, out):
    """aoaFovCfg and the point fields of the angle kernel's points; returns the number written to ``out``."""
    n_out = 0
    for p in range(n_pts):
        j = o_det[p]
        az = o_az[p]
        el = o_el[p]
        if not _in_aoa_fov(az, el, aoa):
            continue
        h = o_h[p]
        rng = (r[j] + dr[j]) * pp.range_bin_m - pp.range_bias_m
        snr = _snr_db(det[d[j], r[j]], noise[j], pp)
        vel = (kd[j] + h * pp.n_doppler) * pp.velocity_bin_mps
        _write_point(out[n_out], rng, vel, az, el, snr, o_amp[p], r[j], ks[j] + h * pp.n_doppler, frame,
                     timestamp_s, pp.rcs_calibration_db)
        n_out += 1
    return n_out


@njit(cache=True, nogil=True)
def _locate(det, det_lines, flag1, noise1, dre, dim, mask, lp, frame, timestamp_s, out):
    """Detected cells -> points; returns the number of points written to ``out``.

    ``det``: flat ``[doppler][range]``; ``det_lines``, ``flag1``, ``noise1``:
    the first pass, flat ``[doppler][range]`` when ``lp.range_first`` else
    ``[range][doppler]`` (``det_lines`` is ``det`` or its transpose);
    ``dre, dim``: the Doppler cube ``(n_doppler, n_virtual, n_range)``;
    ``mask``: all-False scratch of ``det``'s size; ``lp``: :class:`LocateParams`.
    """
    n_dop = lp.n_doppler
    n_range = lp.n_range
    n_lines = n_dop if lp.range_first else n_range
    r, d, noise = _second_pass(det_lines, n_lines, det.size // n_lines, lp.range_first, lp.second_pass, flag1,
                               noise1)
    det2 = det.reshape((n_dop, n_range))
    keep = np.empty(r.size, np.bool_)
    _group_peaks(det2, r, d, lp.grouping, mask.reshape((n_dop, n_range)), keep)
    for j in range(r.size):
        if keep[j] and not _in_cfar_fov(r[j], d[j], lp.cfar_fov):
            keep[j] = False
    sel = _strongest(det2, r, d, keep, lp.max_points)
    r_k = r[sel]
    d_k = d[sel]
    noise_k = noise[sel]
    dr = np.zeros(sel.size)
    dd = np.zeros(sel.size)
    if lp.interpolate:
        _refine_peaks(det2, r_k, d_k, lp.log_form, dr, dd)
    ks, kd = _signed_bins(d_k, n_dop, dd)
    n2 = 2 * sel.size
    o_det = np.empty(n2, np.int64)
    o_az = np.empty(n2)
    o_el = np.empty(n2)
    o_amp = np.empty(n2)
    o_u = np.empty(n2)
    o_h = np.empty(n2, np.int64)
    n_pts = _estimate_angles(dre, dim, n_range, r_k, d_k, kd, lp.angles, o_det, o_az, o_el, o_amp, o_u, o_h)
    return _write_points(det2, r_k, d_k, noise_k, dr, ks, kd, o_det, o_az, o_el, o_amp, o_h, n_pts, lp.aoa_fov,
                         lp.points, frame, timestamp_s, out)


def locate_stages(det, det_lines, flag1, noise1, dre, dim, lp: LocateParams, frame, timestamp_s, out) -> dict:
    """:func:`_locate` one step at a time, returning every intermediate (for inspection and tests).

    Same arguments as :func:`_locate` (less the mask); ``out`` receives the
    points. Keys: ``cells`` (range, Doppler, first-pass noise after the
    second pass), ``grouped`` (kept by grouping), ``in_cfar_fov`` (kept by
    grouping and cfarFovCfg), ``selected`` (indices into ``cells``),
    ``range_offset``, ``doppler_offset``, ``doppler_bin`` (signed,
    interpolated), ``angles`` (the angle kernel's points, before aoaFovCfg),
    ``n_points``.
    """
    n_dop, n_range = lp.n_doppler, lp.n_range
    n_lines = n_dop if lp.range_first else n_range
    r, d, noise = _second_pass(det_lines, n_lines, det.size // n_lines, lp.range_first, lp.second_pass, flag1,
                               noise1)
    det2 = det.reshape(n_dop, n_range)
    grouped = np.empty(r.size, np.bool_)
    _group_peaks(det2, r, d, lp.grouping, np.zeros((n_dop, n_range), np.bool_), grouped)
    in_fov = grouped.copy()
    for j in range(r.size):
        if in_fov[j] and not _in_cfar_fov(int(r[j]), int(d[j]), lp.cfar_fov):
            in_fov[j] = False
    sel = _strongest(det2, r, d, in_fov, lp.max_points)
    r_k, d_k, noise_k = r[sel], d[sel], noise[sel]
    dr = np.zeros(sel.size)
    dd = np.zeros(sel.size)
    if lp.interpolate:
        _refine_peaks(det2, r_k, d_k, lp.log_form, dr, dd)
    ks, kd = _signed_bins(d_k, n_dop, dd)
    n2 = 2 * sel.size
    o = (np.empty(n2, np.int64), np.empty(n2), np.empty(n2), np.empty(n2), np.empty(n2), np.empty(n2, np.int64))
    n_pts = _estimate_angles(dre, dim, n_range, r_k, d_k, kd, lp.angles, *o)
    names = ("detection", "azimuth_rad", "elevation_rad", "amplitude", "u", "hypothesis")
    angles = {k: v[:n_pts] for k, v in zip(names, o)}
    n_out = _write_points(det2, r_k, d_k, noise_k, dr, ks, kd, o[0], o[1], o[2], o[3], o[5], n_pts, lp.aoa_fov,
                          lp.points, frame, timestamp_s, out)
    return {"cells": (r, d, noise), "grouped": grouped, "in_cfar_fov": in_fov, "selected": sel,
            "range_offset": dr, "doppler_offset": dd, "doppler_bin": kd, "angles": angles, "n_points": n_out}
