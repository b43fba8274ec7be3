"""Angle of arrival: sign from the geometry, elevation rows, second peaks, TDM-MIMO compensation, extended velocity."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.boards import get_board
from fmcw.chain import Chain
from fmcw.config import RadarConfig
from fmcw.dsp import (
    VirtualArray,
    angle_spectrum,
    compensate_doppler,
    doppler_compensation,
    estimate_angles,
    signed_doppler_bin,
    velocity_hypotheses,
)
from fmcw.errors import ParameterError
from fmcw.simulate import point_target, sample_times_s, simulate_frame


def plane_wave(array: VirtualArray, az_deg, el_deg=0.0):
    """Channel phases from the geometry alone: a nearer element has a shorter delay, so a smaller phase."""
    az, el = np.radians(az_deg), np.radians(el_deg)
    p, h = array.positions[:, 0], array.positions[:, 1]
    return np.exp(-2j * np.pi * (p * np.sin(az) * np.cos(el) + h * np.sin(el)))


def test_awr1642_virtual_array():
    arr = VirtualArray.from_board("AWR1642BOOST", (0, 1), frequency_hz=79e9)
    # channels run from +x to -x (TI's convention): channel n at -n spacings
    assert arr.base.tolist() == list(range(8)) and arr.base_index.tolist() == [-n for n in range(8)]
    assert arr.spacing == pytest.approx(0.5) and not arr.has_elevation
    arr2 = VirtualArray.from_board("AWR1642BOOST", (0, 1), frequency_hz=77e9)
    assert arr2.spacing == pytest.approx(0.5 * 77 / 79)
    with pytest.raises(ParameterError):
        VirtualArray.from_board("AWR1642BOOST", (0, 1), n_fft=4)


@pytest.mark.parametrize("az", [-60.0, -33.3, -5.0, 0.0, 12.5, 41.0, 65.0])
def test_azimuth_sign_and_accuracy_from_geometry(az):
    arr = VirtualArray.from_board("AWR1642BOOST", (0, 1), frequency_hz=78.96e9)
    est = estimate_angles(plane_wave(arr, az)[None], arr)
    assert np.degrees(est["azimuth_rad"][0]) == pytest.approx(az, abs=0.5)
    spec = angle_spectrum(plane_wave(arr, az), arr)
    assert np.argmax(spec) > arr.n_fft // 2 if az > 3 else True  # positive azimuth: positive u


@pytest.mark.parametrize("k", [-20, -7, -1, 0, 3, 11, 24])
def test_phase_growing_along_the_channels_is_plus_x_as_in_ti_demo(k):
    """TI's demo: forward 64-point FFT over the channels in TDM order, peak k -> Wx = 2k/64 (λ/2 spacing)."""
    arr = VirtualArray.from_board("AWR1642BOOST", (0, 1), frequency_hz=79e9)  # design frequency: d = λ/2
    wx = 2.0 * k / 64
    x = np.exp(1j * np.pi * wx * np.arange(8))  # phase grows by π Wx from channel to channel
    spec = np.fft.fft(x, 64)
    assert (int(np.argmax(np.abs(spec))) + 32) % 64 - 32 == k  # what TI's demo finds
    est = estimate_angles(x[None], arr)
    assert np.sin(est["azimuth_rad"][0]) == pytest.approx(wx, abs=1e-6)


def test_reversed_tdm_order_is_placed_by_geometry():
    arr = VirtualArray.from_board("AWR1642BOOST", (1, 0))
    assert sorted(arr.base_index.tolist()) == list(range(-7, 1)) and arr.base_index[0] == -4
    est = estimate_angles(plane_wave(arr, 25.0)[None], arr)
    assert np.degrees(est["azimuth_rad"][0]) == pytest.approx(25.0, abs=0.5)


@pytest.mark.parametrize("az, el", [(0.0, 20.0), (30.0, -15.0), (-45.0, 10.0), (15.0, 0.0)])
def test_elevation_from_the_elevated_row(az, el):
    arr = VirtualArray.from_board("AWR1843BOOST", (0, 2, 1), frequency_hz=79e9)
    assert arr.has_elevation and arr.row_dh.tolist() == pytest.approx([0.5])
    assert arr.base.size == 8
    est = estimate_angles(plane_wave(arr, az, el)[None], arr)
    assert np.degrees(est["elevation_rad"][0]) == pytest.approx(el, abs=0.5)
    assert np.degrees(est["azimuth_rad"][0]) == pytest.approx(az, abs=0.5)


def test_second_peak_gives_a_second_point():
    arr = VirtualArray.from_board("AWR1642BOOST", (0, 1))
    x = plane_wave(arr, -30.0) + 0.8 * plane_wave(arr, 25.0)
    one = estimate_angles(x[None], arr)
    two = estimate_angles(x[None], arr, multi_obj_threshold=0.5)
    assert one["azimuth_rad"].size == 1 and two["azimuth_rad"].size == 2
    assert sorted(np.degrees(two["azimuth_rad"]).tolist()) == pytest.approx([-30.0, 25.0], abs=2.0)
    weak = estimate_angles((plane_wave(arr, -30.0) + 0.3 * plane_wave(arr, 25.0))[None], arr,
                           multi_obj_threshold=0.5)
    assert weak["azimuth_rad"].size == 1  # 0.09 of the power: under the threshold


def test_compensation_sign_and_magnitude():
    # slot 1 of two TX turned by -pi k / N
    c = doppler_compensation(np.array([10.0, -6.0]), 64, 2, 4)
    np.testing.assert_allclose(np.angle(c[:, 4:]), np.array([[-np.pi * 10 / 64] * 4, [np.pi * 6 / 64] * 4]))
    np.testing.assert_allclose(c[:, :4], 1.0)
    # three TX: slot s by -2 pi k s / (3 N)
    c3 = doppler_compensation(9.0, 32, 3, 1)
    np.testing.assert_allclose(np.angle(c3), [0.0, -2 * np.pi * 9 / 96, -4 * np.pi * 9 / 96])
    assert signed_doppler_bin(np.array([0, 31, 16]), 32).tolist() == [0, -1, -16]
    # a receding target's slot-1 channels lead by 2 pi k / (N n_tx): compensation removes exactly that
    arr = VirtualArray.from_board("AWR1642BOOST", (0, 1))
    k, n = 28.0, 64
    x = plane_wave(arr, 10.0) * np.exp(2j * np.pi * k * arr.slots / (n * 2))
    np.testing.assert_allclose(compensate_doppler(x, k, n, 2, 4), plane_wave(arr, 10.0), atol=1e-12)
    assert np.degrees(estimate_angles(x[None], arr, k, n)["azimuth_rad"][0]) == pytest.approx(10.0, abs=0.5)
    uncomp = estimate_angles(x[None], arr, 0.0, n)["azimuth_rad"][0]
    assert abs(np.degrees(uncomp) - 10.0) > 2.0


def test_fast_target_angle_needs_compensation():
    cfg = RadarConfig.default()
    v = 0.8 * cfg.max_velocity_mps
    sc = point_target(3.0, v, 20.0, rcs_dbsm=5.0, time_s=float(sample_times_s(cfg, 0).mean()))
    adc = simulate_frame(cfg, sc, seed=21)
    for comp, ok in ((True, True), (False, False)):
        pc = Chain(cfg, doppler_compensation=comp, multi_obj_beamforming=False)(adc)
        p = pc.points[np.argmax(pc.points["snr_db"])]
        assert p["velocity_mps"] == pytest.approx(v, abs=0.05)
        err = abs(np.degrees(p["azimuth_rad"]) - 20.0)
        assert (err <= 2.0) == ok, (comp, np.degrees(p["azimuth_rad"]))


def test_velocity_hypotheses():
    assert velocity_hypotheses(3, 16, 2).tolist() == [0, -1]
    assert velocity_hypotheses(-3, 16, 2).tolist() == [0, 1]
    assert velocity_hypotheses(3, 16, 2, extended=False).tolist() == [0]
    assert len(velocity_hypotheses(2.5, 32, 3)) == 3


def test_extended_max_velocity_unwraps_a_fast_target():
    cfg = RadarConfig.default()
    vmax = cfg.max_velocity_mps
    v = 1.55 * vmax
    sc = point_target(3.0, v, -15.0, rcs_dbsm=10.0, time_s=float(sample_times_s(cfg, 0).mean()))
    adc = simulate_frame(cfg, sc, seed=22)
    wide = {"cfar_fov": False, "multi_obj_beamforming": False}
    plain = Chain(cfg, **wide)(adc)
    ext = Chain(cfg, extended_max_velocity=True, **wide)(adc)
    p = plain.points[np.argmax(plain.points["snr_db"])]
    e = ext.points[np.argmax(ext.points["snr_db"])]
    assert p["velocity_mps"] == pytest.approx(v - 2 * vmax, abs=0.1)  # aliased
    assert e["velocity_mps"] == pytest.approx(v, abs=0.1)
    assert np.degrees(e["azimuth_rad"]) == pytest.approx(-15.0, abs=2.0)
    assert e["doppler_bin"] == p["doppler_bin"] + 128


def test_simulated_board_agrees_with_the_geometry_sign():
    """The simulator (computed from geometry) and the chain agree on which side is +azimuth."""
    cfg = RadarConfig.default()
    sc = point_target(2.0, 1.0, 35.0, rcs_dbsm=5.0, time_s=float(sample_times_s(cfg, 0).mean()))
    pc = Chain(cfg, board=get_board("AWR1642BOOST"))(simulate_frame(cfg, sc, seed=23))
    p = pc.points[np.argmax(pc.points["snr_db"])]
    assert np.degrees(p["azimuth_rad"]) == pytest.approx(35.0, abs=2.0) and p["x_m"] > 0
