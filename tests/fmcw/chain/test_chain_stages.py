"""Every public dsp step against the stage of :class:`fmcw.chain.Chain` that does it, on the same input.

``Chain.stages(frame)`` returns what each stage of the chain produced; each
public function of :mod:`fmcw.dsp` is then run on the input of that stage
and must give the same output: exactly where the same kernel sees the same
numbers, within float32 rounding where the public function computes in its
own order (FFTs, clutter removal) or precision. The last check closes the
loop: the stage-by-stage points are the fused kernel's points.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmcw.boards import Mounting, get_board
from fmcw.chain import Chain
from fmcw.config import PeakGrouping, RadarConfig
from fmcw.dsp import (
    aoa_fov,
    aoa_fov_mask,
    cfar_1d,
    cfar_fov,
    cfar_fov_mask,
    cfar_two_pass,
    detection_matrix,
    doppler_fft,
    estimate_angles,
    group_peaks,
    make_point_cloud,
    range_fft,
    refine_peaks,
    remove_static_clutter,
    signed_doppler_bin,
)
from fmcw.pointcloud import POINT_FIELDS
from fmcw.simulate import Scatterer, point_target, sample_times_s, simulate_frame

SCENE = [(1.2, 0.8, 10.0, 0.0, 5.0), (2.6, -1.9, -30.0, 0.0, 0.0), (3.4, 2.4, 40.0, 0.0, -3.0),
         (4.1, 0.3, -5.0, 0.0, 2.0), (4.15, 0.3, 25.0, 0.0, 2.0)]


def _frame(cfg, board=None, elevation=False):
    t = float(sample_times_s(cfg, 0).mean())
    sc = Scatterer.concatenate([point_target(r, v, a, (12.0 if elevation and i % 2 else e), rcs_dbsm=s, time_s=t)
                                for i, (r, v, a, e, s) in enumerate(SCENE)])
    return simulate_frame(cfg, sc, board=board, seed=21)


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default().replace(n_loops=64)


@pytest.fixture(scope="module")
def adc(cfg):
    return _frame(cfg)


CASES = {
    "profile": {},
    "doppler-first": {"cfar_order": "doppler-range"},
    "linear-pfa": {"cfar_pfa": 1e-4, "extended_max_velocity": True},
    "os-multi": {"cfar_pfa": 1e-3, "cfar_mode": "OS", "multi_obj_beamforming": 0.2},
    "no-clutter-no-interp": {"clutter_removal": False, "interpolate": False, "max_points": 4},
    "grouping-scheme2": {"peak_grouping": PeakGrouping(True, True, 2, 10, 120), "rx_phase_comp":
                         np.exp(1j * np.linspace(0.0, 0.7, 8)), "range_bias_m": 0.02},
    "range-grouping-only": {"peak_grouping": PeakGrouping(True, False), "doppler_compensation": False},
}


def _check_stages(cfg, adc, chain: Chain, board_mounting=None):
    s = chain.settings
    st = chain.stages(adc, frame=7, timestamp_s=0.35)
    nv = s.n_virtual

    # ---- range FFT: the chain's (clutter removal, when on, follows the Doppler FFT for complex ADC)
    virt = adc.reshape(s.n_loops, nv, s.n_samples, 2)
    rc = range_fft(virt, s.n_range_fft, "blackman")[..., : s.n_range]
    scale = np.abs(rc).max()
    np.testing.assert_allclose(st["range_cube"], rc, rtol=0, atol=2e-6 * scale)

    # ---- Doppler FFT of the (de-cluttered) range cube
    src = remove_static_clutter(st["range_cube"]) if s.clutter_removal else st["range_cube"]
    dc = doppler_fft(src, s.n_doppler, "hann")
    np.testing.assert_allclose(st["doppler_cube"], dc, rtol=0, atol=2e-6 * np.abs(dc).max())

    # ---- detection matrix of the chain's Doppler cube
    det = st["detection_matrix"]
    form = "log2" if s.detection == "log2" else "power"
    pub = detection_matrix(st["doppler_cube"], form, floor=s.power_floor)
    # the chain forms |X|^2 in float32: half a float32 ulp per channel, ~1e-7 log2 units each
    if form == "log2":
        np.testing.assert_allclose(det, pub, rtol=0, atol=nv * 2e-7)
    else:
        np.testing.assert_allclose(det, pub, rtol=nv * 2e-7, atol=0)

    # ---- first CFAR pass over every cell: the same kernel on the same matrix
    first = s.cfar_range if s.cfar_order[0] == "range" else s.cfar_doppler
    hit, noise = cfar_1d(det, first, axis=0 if s.cfar_order[0] == "range" else 1)
    np.testing.assert_array_equal(st["first_pass"][0], hit)
    np.testing.assert_array_equal(st["first_pass"][1], noise)

    # ---- two-pass CFAR
    r, d, n1 = cfar_two_pass(det, s.cfar_range, s.cfar_doppler, s.cfar_order)
    cr, cd, cn = st["cells"]
    np.testing.assert_array_equal(cr, r)
    np.testing.assert_array_equal(cd, d)
    np.testing.assert_array_equal(cn, n1)
    assert r.size > 0

    # ---- peak grouping (and its range-index limits)
    keep = group_peaks(det, r, d, in_range=s.group_in_range, in_doppler=s.group_in_doppler, scheme=s.group_scheme,
                       range_limits=s.group_range_limits)
    np.testing.assert_array_equal(st["grouped"], keep)

    # ---- cfarFovCfg
    fov = cfar_fov(s.n_range, s.n_doppler, range_bins=s.fov_range_bins, velocity_mps=s.fov_velocity_mps,
                   velocity_bin_mps=s.velocity_bin_mps)
    np.testing.assert_array_equal(st["in_cfar_fov"], keep & cfar_fov_mask(r, d, fov))
    sel = st["selected"]
    if s.max_points is None:
        np.testing.assert_array_equal(sel, np.flatnonzero(st["in_cfar_fov"]))
    else:  # the strongest max_points, in cell order
        cand = np.flatnonzero(st["in_cfar_fov"])
        strongest = cand[np.argsort(-det[r[cand], d[cand]], kind="stable")[: s.max_points]]
        np.testing.assert_array_equal(sel, np.sort(strongest))
    rk, dk, nk = r[sel], d[sel], n1[sel]

    # ---- range and Doppler interpolation
    if s.interpolate:
        dr, dd = refine_peaks(det, rk, dk, domain="log" if form == "log2" else "linear")
    else:
        dr, dd = np.zeros(sel.size), np.zeros(sel.size)
    np.testing.assert_array_equal(st["range_offset"], dr)
    np.testing.assert_array_equal(st["doppler_offset"], dd)
    kd = signed_doppler_bin(dk, s.n_doppler) + dd
    np.testing.assert_array_equal(st["doppler_bin"], kd)

    # ---- hypotheses, compensation and angles from the detections' channel vectors
    x = st["doppler_cube"][dk, :, rk]
    ang = estimate_angles(x, chain.array, kd, s.n_doppler, extended_velocity=s.extended_velocity,
                          multi_obj_threshold=s.multi_obj_threshold, rx_phase_comp=s.rx_phase_comp,
                          doppler_compensation=s.doppler_compensation)
    for k in ang:
        np.testing.assert_array_equal(st["angles"][k], ang[k], err_msg=k)

    # ---- aoaFovCfg and the point fields
    a = s.aoa_fov_deg
    afov = aoa_fov() if a is None else aoa_fov(a[:2], a[2:])
    ok = aoa_fov_mask(ang["azimuth_rad"], ang["elevation_rad"], afov)
    j = ang["detection"][ok]
    h = ang["hypothesis"][ok]
    rng = (rk[j] + dr[j]) * cfg.range_bin_m(s.n_range_fft) - s.range_bias_m
    cut = det[rk[j], dk[j]]
    snr = (cut - nk[j]) * 20 * math.log10(2) / nv if form == "log2" else 10 * np.log10(cut / nk[j])
    ks = signed_doppler_bin(dk[j], s.n_doppler)
    pc = make_point_cloud(range_m=rng, velocity_mps=(kd[j] + h * s.n_doppler) * cfg.velocity_bin_mps(s.n_doppler),
                          azimuth_rad=ang["azimuth_rad"][ok], elevation_rad=ang["elevation_rad"][ok], snr_db=snr,
                          amplitude=ang["amplitude"][ok], range_bin=rk[j], doppler_bin=ks + h * s.n_doppler,
                          frame=7, timestamp_s=0.35, rcs_calibration_db_=s.rcs_calibration_db,
                          mounting=chain.mounting)
    got = st["points"].points
    assert len(got) == len(pc) > 0
    for f in POINT_FIELDS:
        np.testing.assert_allclose(got[f], pc.points[f], rtol=2e-7, atol=2e-6, err_msg=f)

    # ---- the fused kernel gives the stage-by-stage points, bit for bit
    fused = Chain(cfg, chain.board, mounting=chain.mounting, **_OPTS[id(chain)])(adc, 7, 0.35).points
    assert fused.tobytes() == got.tobytes()


_OPTS = {}


def _chain(cfg, board=None, mounting=None, **opts):
    c = Chain(cfg, board, mounting=mounting, fft_backend="scipy", **opts)
    _OPTS[id(c)] = dict(opts, fft_backend="scipy")
    return c


@pytest.mark.parametrize("opts", list(CASES.values()), ids=list(CASES))
def test_public_steps_equal_chain_stages(cfg, adc, opts):
    _check_stages(cfg, adc, _chain(cfg, **opts))


def test_public_steps_equal_chain_stages_three_tx_elevation_mounted():
    cfg = RadarConfig.default().replace(tx_order=(0, 2, 1), n_loops=32)
    board = get_board("AWR1843BOOST")
    adc = _frame(cfg, board, elevation=True)
    chain = _chain(cfg, board, mounting=Mounting(position_m=(0.3, -0.2, 1.1), yaw_deg=20.0), extended_max_velocity=True)
    assert chain.array.has_elevation
    _check_stages(cfg, adc, chain)


def test_chain_uses_the_profiles_bin_sizes(cfg):
    s = Chain(cfg, n_range_fft=256).settings
    assert s.range_bin_m == cfg.range_bin_m(256)
    assert s.velocity_bin_mps == cfg.velocity_bin_mps(cfg.tdm.doppler_fft_size)
    assert s.n_range_fft == 256 and s.n_doppler == cfg.tdm.doppler_fft_size


def test_stage_parameters_are_named(cfg):
    """Each fused stage takes one named tuple: a field is read by name, never by position."""
    lp = Chain(cfg)._locate_params
    assert lp.points.range_bin_m == cfg.range_bin_m() and lp.points.velocity_bin_mps == cfg.velocity_bin_mps()
    assert lp.angles.n_tx == 2 and lp.angles.comp_r.shape == (8,)
    assert lp.second_pass._fields[:3] == ("mode", "guard_cells", "window_cells")
