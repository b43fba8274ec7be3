"""The chirp simulator against closed forms: beat bin, Doppler bin, angle, noise floor, R^4, ADC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmcw.boards import SPEED_OF_LIGHT_MPS as C
from fmcw.boards import Mounting, get_board
from fmcw.config import RadarConfig
from fmcw.errors import ParameterError
from fmcw.simulate import (Frontend, Scatterer, effective_slope_hz_per_s, if_signal, point_target, simulate_frame,
                           thermal_noise_power_w, to_adc)
from fmcw.simulate.radar_equation import BOLTZMANN_J_PER_K


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default()


def _cfg_with(text_from, old, new):
    text = text_from.to_text()
    assert old in text
    return RadarConfig.from_text(text.replace(old, new))


def _peak_bin(x, pad=16):
    """Fractional FFT peak of a 1-D signal: zero padding, then a parabola through the log peak."""
    n = x.shape[-1]
    spec = np.log(np.abs(np.fft.fft(x, n * pad)) + 1e-30)
    k = int(np.argmax(spec))
    a, b, c = spec[k - 1], spec[k], spec[(k + 1) % spec.size]
    frac = 0.5 * (a - c) / (a - 2 * b + c)
    pos = (k + frac) / pad
    return pos - n if pos > n / 2 else pos


def test_range_peak_bin_is_f_beat_n_over_fs(cfg):
    r = 2.137
    f_beat = cfg.slope_hz_per_s * 2 * r / C
    expected = f_beat * cfg.n_samples / cfg.sample_rate_hz
    for mode in ("exact", "fast"):
        sig = if_signal(cfg, point_target(r, 0.0, 0.0), mode=mode)
        for s in range(2):
            for rx in range(4):
                assert abs(_peak_bin(sig[3, s, rx]) - expected) < 0.02, (mode, s, rx)


def test_doppler_bin_matches_velocity(cfg):
    v = 1.37  # m/s, receding
    sig = if_signal(cfg, point_target(2.5, v, 0.0), mode="exact")
    rng_bin = int(round(cfg.slope_hz_per_s * 2 * 2.5 / C * cfg.n_samples / cfg.sample_rate_hz))
    rp = np.fft.fft(sig, axis=-1)[:, 0, 0, rng_bin]  # slow time at the range peak
    v_bin = cfg.wavelength_m / (2 * cfg.n_loops * len(cfg.tx_order) * cfg.chirp_period_s)
    measured = _peak_bin(rp)
    assert abs(measured - v / v_bin) < 0.05
    assert measured > 0  # receding: phase grows from chirp to chirp


def test_tdm_slot_phase_is_doppler_over_one_chirp(cfg):
    v = 0.8
    # straight ahead of the midpoint between TX1 and TX2 (TX2 2 design wavelengths towards -x): equal paths
    x_mid = -get_board("AWR1642BOOST").design_wavelength_m
    sig = if_signal(cfg, Scatterer([[x_mid, 3.0, 0.0]], [[0.0, v, 0.0]], [10.0]), mode="exact")
    n_c = cfg.n_samples // 2
    # same RX, TX2 slot minus TX1 slot: at 0 deg the array adds nothing; the target moved v*Tc
    dphi = np.angle(sig[:, 1, 0, n_c] * np.conj(sig[:, 0, 0, n_c])).mean()
    f_sample = cfg.start_frequency_hz + cfg.slope_hz_per_s * (cfg.adc_start_time_s + n_c / cfg.sample_rate_hz)
    expected = 2 * math.pi * f_sample * 2 * v * cfg.chirp_period_s / C
    assert abs(np.angle(np.exp(1j * (dphi - expected)))) < 0.02


def _virtual_phases(sig, cfg, r):
    rng_bin = cfg.slope_hz_per_s * 2 * r / C * cfg.n_samples / cfg.sample_rate_hz
    n = np.arange(cfg.n_samples)
    steer = np.exp(-2j * np.pi * rng_bin * n / cfg.n_samples)
    x = (sig[:, :, :, :] * steer).sum(-1).mean(0)  # (slots, rx) at the range peak
    return np.angle(x.reshape(-1))


def _expected_progression(cfg, az_deg, board=None):
    board = board or get_board("AWR1642BOOST")
    pos = board.virtual_lambda(cfg.tx_order)[:, 0] * board.design_wavelength_m
    return -2 * np.pi * pos * math.sin(math.radians(az_deg)) / cfg.wavelength_m


@pytest.mark.parametrize("az", [-35.0, 12.0, 40.0])
def test_phase_across_virtual_array_matches_angle(cfg, az):
    r = 5.0  # far enough for the plane-wave phases (aperture 1.3 cm: curvature < 0.02 rad)
    sig = if_signal(cfg, point_target(r, 0.0, az), mode="exact")
    ph = _virtual_phases(sig, cfg, r)
    exp = _expected_progression(cfg, az)
    err = np.angle(np.exp(1j * ((ph - ph[0]) - (exp - exp[0]))))
    assert np.max(np.abs(err)) < 0.03


@pytest.mark.parametrize("az", [-30.0, 20.0])
def test_phase_grows_along_the_channels_for_a_target_at_plus_x(cfg, az):
    """TI's convention: along the virtual channels in TDM order the phase grows for a target at +x."""
    r = 5.0
    sig = if_signal(cfg, point_target(r, 0.0, az), mode="exact")
    step = np.angle(np.exp(1j * np.diff(_virtual_phases(sig, cfg, r))))
    d = 0.5 * get_board("AWR1642BOOST").design_wavelength_m / cfg.wavelength_m
    np.testing.assert_allclose(step, 2 * np.pi * d * math.sin(math.radians(az)), atol=0.03)


def test_r2_turned_90_degrees_measures_elevation(cfg):
    r, el = 5.0, 15.0
    above = point_target(r, 0.0, 0.0, el)  # world: above boresight
    r2 = Mounting.elevation_radar()
    sig2 = if_signal(cfg, above, mounting=r2, mode="exact")
    ph2 = _virtual_phases(sig2, cfg, r)
    exp = _expected_progression(cfg, el)  # R-2 shows the elevation as its azimuth
    err = np.angle(np.exp(1j * ((ph2 - ph2[0]) - (exp - exp[0]))))
    assert np.max(np.abs(err)) < 0.03
    # R-1 sees no horizontal progression for that target ...
    ph1 = _virtual_phases(if_signal(cfg, above, mode="exact"), cfg, r)
    assert np.max(np.abs(np.angle(np.exp(1j * (ph1 - ph1[0]))))) < 0.03
    # ... and R-2 none for a target straight ahead at the same height
    ph2b = _virtual_phases(if_signal(cfg, point_target(r, 0.0, 0.0), mounting=r2, mode="exact"), cfg, r)
    assert np.max(np.abs(np.angle(np.exp(1j * (ph2b - ph2b[0]))))) < 0.03


def test_noise_floor_is_ktbf_times_gain(cfg):
    fe = Frontend()
    adc = simulate_frame(cfg, Scatterer.empty(), seed=3)
    x = adc[..., 0].astype(np.float64) + 1j * adc[..., 1]
    measured = np.mean(np.abs(x) ** 2)
    # independent closed form: k T F Fs, IF power gain, into R0, volts to counts; plus rounding (1/12 per rail)
    ktbf = BOLTZMANN_J_PER_K * 290.0 * 10 ** (15.0 / 10) * cfg.sample_rate_hz
    v2 = ktbf * 10 ** (cfg.rx_gain_db / 10) * 50.0
    counts2 = v2 * (2 ** 15 / 0.5) ** 2 + 2 / 12
    assert measured == pytest.approx(counts2, rel=0.02)
    assert thermal_noise_power_w(cfg.sample_rate_hz, 15.0) == pytest.approx(ktbf)
    assert fe.noise_rms_counts(cfg) ** 2 == pytest.approx(counts2 - 2 / 12, rel=1e-9)
    assert abs(x.mean()) < 0.05 * math.sqrt(measured)
    # I and Q carry half each, independently
    assert np.var(adc[..., 0]) == pytest.approx(np.var(adc[..., 1]), rel=0.03)
    assert abs(np.corrcoef(adc[..., 0].ravel(), adc[..., 1].ravel())[0, 1]) < 0.01
    # 10 dB more IF gain: 10 times the noise power
    louder = simulate_frame(cfg, Scatterer.empty(), seed=3, frontend=fe.with_(rx_gain_db=cfg.rx_gain_db + 10))
    y = louder[..., 0].astype(np.float64) + 1j * louder[..., 1]
    assert (np.mean(np.abs(y) ** 2) - 2 / 12) / (measured - 2 / 12) == pytest.approx(10.0, rel=0.03)


def test_snr_falls_40_db_per_decade_of_range(cfg):
    range_bin_m = C * cfg.sample_rate_hz / (2 * cfg.slope_hz_per_s * cfg.n_samples)
    win_r = np.hanning(cfg.n_samples)
    win_d = np.hanning(cfg.n_loops)
    snr = {}
    for k in (8, 80):
        r = k * range_bin_m
        adc = simulate_frame(cfg, point_target(r, 0.0, 0.0, rcs_dbsm=-10.0), seed=k, mode="exact")
        x = (adc[..., 0].astype(np.float64) + 1j * adc[..., 1])[:, 0, 0, :]
        rd = np.fft.fft(np.fft.fft(x * win_r, axis=1) * win_d[:, None], axis=0)
        p = np.abs(rd) ** 2
        floor = np.mean(p[32:96, :])  # Doppler bins far from the static target
        snr[k] = 10 * np.log10(p[0, k] / floor)
    assert snr[8] - snr[80] == pytest.approx(40.0, abs=1.0)
    assert np.abs(adc).max() < 32767 and snr[80] > 20.0  # no clipping; well above the floor at 3.9 m


def test_int16_clipping(cfg):
    big = point_target(0.5, 0.0, 0.0, rcs_dbsm=50.0)
    adc = simulate_frame(cfg, big, seed=0, noise=False)
    assert adc.dtype == np.int16
    assert adc.max() == 32767 and adc.min() == -32768
    # clipped, not wrapped: where the ideal signal is large and positive the output is at the top rail
    ideal = if_signal(cfg, big, mode="fast")
    hi = ideal.real > 40000
    assert hi.any() and np.all(adc[..., 0][hi] == 32767)
    lo = ideal.imag < -40000
    assert lo.any() and np.all(adc[..., 1][lo] == -32768)
    # a 12-bit ADC clips at +-2048
    cfg12 = _cfg_with(cfg, "adcCfg 2 1", "adcCfg 0 1")
    assert cfg12.adc_bits == 12
    adc12 = simulate_frame(cfg12, big, seed=0, noise=False)
    assert adc12.max() == 2047 and adc12.min() == -2048


def test_to_adc_rounds_to_nearest(cfg):
    assert cfg.adc.adc_bits == 16 and cfg.adc.complex_adc
    x = np.array([0.4 - 0.6j, 1.6 + 2.5j, -2.4 + 0j, 1e9 - 1e9j]).reshape(1, 1, 1, 4)
    out = to_adc(x, cfg, noise=False)
    assert out[0, 0, 0].tolist() == [[0, -1], [2, 3], [-2, 0], [32767, -32768]]


def test_same_seed_same_output(cfg):
    tgt = Scatterer.concatenate([point_target(2.0, 0.3, 10.0, rcs_dbsm=0.0), point_target(3.0, -0.5, -20.0)])
    a = simulate_frame(cfg, tgt, seed=11, frame_index=4)
    b = simulate_frame(cfg, tgt, seed=11, frame_index=4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, simulate_frame(cfg, tgt, seed=12, frame_index=4))
    assert not np.array_equal(a, simulate_frame(cfg, tgt, seed=11, frame_index=5))
    g1, g2 = np.random.default_rng(7), np.random.default_rng(7)
    assert np.array_equal(simulate_frame(cfg, tgt, seed=g1), simulate_frame(cfg, tgt, seed=g2))


def test_fast_mode_close_to_exact_for_slow_targets(cfg):
    rng = np.random.default_rng(5)
    k = 12
    pos = np.stack([rng.uniform(1.0, 4.0, k), rng.uniform(-40, 40, k), rng.uniform(-15, 15, k)], -1)
    scat = Scatterer.concatenate([point_target(r, rng.uniform(-0.2, 0.2), az, el, rcs_dbsm=rng.uniform(-10, 0))
                                  for r, az, el in pos])
    # tangential motion as well
    scat = Scatterer(scat.position_m, scat.velocity_mps + rng.uniform(-0.1, 0.1, (k, 3)), scat.rcs_dbsm)
    exact = if_signal(cfg, scat, mode="exact")
    for order, bound in ((1, 0.0005), (0, 0.015)):  # measured 0.0002 and 0.011
        fast = if_signal(cfg, scat, mode="fast", fast_order=order)
        rel = np.linalg.norm(fast - exact) / np.linalg.norm(exact)
        assert rel < bound, (order, rel)
    # walking speed: within a few percent by default, and well within 1% with the first-order coupling
    walker = point_target(2.5, 1.2, 25.0)
    e = if_signal(cfg, walker, mode="exact")
    for order, bound in ((0, 0.05), (1, 0.003)):  # measured 0.041 and 0.0017
        f = if_signal(cfg, walker, mode="fast", fast_order=order)
        assert np.linalg.norm(f - e) / np.linalg.norm(e) < bound, order


def test_range_migration_follows_from_geometry(cfg):
    # a fast target moves ~0.09 m (two range bins) during the frame; the range peak moves with it
    v = 4.0
    sig = if_signal(cfg, point_target(2.0, v, 0.0), mode="exact")
    first, last = _peak_bin(sig[0, 0, 0]), _peak_bin(sig[-1, 1, 0])
    moved_m = v * (cfg.n_loops * 2 - 1) * cfg.chirp_period_s
    range_bin_m = C * cfg.sample_rate_hz / (2 * cfg.slope_hz_per_s * cfg.n_samples)
    doppler_bins = 2 * v / cfg.wavelength_m * cfg.n_samples / cfg.sample_rate_hz  # f0*tau' shifts the beat too
    assert last - first == pytest.approx(moved_m / range_bin_m, abs=0.05)
    assert _peak_bin(sig[0, 0, 0]) == pytest.approx(2.0 / range_bin_m + doppler_bins, abs=0.05)


def test_real_adc_output(cfg):
    real_cfg = RadarConfig.from_text(cfg.to_text().replace("adcbufCfg -1 0 1 1 1", "adcbufCfg -1 1 1 1 1")
                                     .replace("adcCfg 2 1", "adcCfg 2 0"))
    assert not real_cfg.complex_adc
    r = 1.5
    adc = simulate_frame(real_cfg, point_target(r, 0.0, 0.0), seed=1)
    assert adc.shape == (128, 2, 4, 128) and adc.dtype == np.int16
    spec = np.abs(np.fft.rfft(adc[0, 0, 0].astype(float)))
    expected = real_cfg.slope_hz_per_s * 2 * r / C * real_cfg.n_samples / real_cfg.sample_rate_hz
    assert abs(int(np.argmax(spec[1:])) + 1 - expected) <= 1
    # real noise: k T F (Fs/2) G R0
    quiet = simulate_frame(real_cfg, Scatterer.empty(), seed=2).astype(float)
    expected_var = Frontend().noise_rms_counts(real_cfg) ** 2 + 1 / 12
    assert np.var(quiet) == pytest.approx(expected_var, rel=0.03)
    assert Frontend().noise_rms_counts(real_cfg) ** 2 == pytest.approx(Frontend().noise_rms_counts(cfg) ** 2 / 2)


def test_radar_equation_amplitude(cfg):
    # |s|^2 = Pt Gt Gr lambda^2 sigma / ((4 pi)^3 R^4) * G_if * R0, in counts
    r, rcs = 3.0, 5.0
    sig = if_signal(cfg, point_target(r, 0.0, 0.0, rcs_dbsm=rcs), mode="exact")
    fe = Frontend()
    g = 10 ** (fe.antenna.peak_gain_dbi / 10)
    p = 10 ** ((12.5 - 30) / 10) * g * g * cfg.wavelength_m ** 2 * 10 ** (rcs / 10) / ((4 * np.pi) ** 3 * r ** 4)
    counts = math.sqrt(p * 10 ** (cfg.rx_gain_db / 10) * 50.0) * 2 ** 15 / 0.5
    assert np.abs(sig).mean() == pytest.approx(counts, rel=0.01)
    # txOutPower back-off of the profile lowers it
    backed = _cfg_with(cfg, "profileCfg 0 77 30 7 62 0 0", "profileCfg 0 77 30 7 62 6 0")
    sig6 = if_signal(backed, point_target(r, 0.0, 0.0, rcs_dbsm=rcs), mode="exact")
    assert 20 * np.log10(np.abs(sig).mean() / np.abs(sig6).mean()) == pytest.approx(6.0, abs=0.01)
    # element pattern: off boresight less
    off = if_signal(cfg, point_target(r, 0.0, 50.0, rcs_dbsm=rcs), mode="exact")
    assert 20 * np.log10(np.abs(sig).mean() / np.abs(off).mean()) == pytest.approx(6.0, abs=0.1)  # 2 x 3 dB


def test_frontend_imperfections(cfg):
    r = 1.0
    tgt = point_target(r, 0.0, 0.0, rcs_dbsm=20.0)
    # channel errors: virtual phase = tx error + rx error
    fe = Frontend(tx_phase_error_deg=(0.0, 30.0), rx_phase_error_deg=(0.0, 10.0, -20.0, 5.0),
                  tx_gain_error_db=(0.0, -1.0))
    clean = if_signal(cfg, tgt, mode="exact")
    bad = if_signal(cfg, tgt, mode="exact", frontend=fe)
    ratio = (bad / clean)[5, :, :, 40]
    expected = (10 ** (np.array([0.0, -1.0]) / 20) * np.exp(1j * np.deg2rad([0.0, 30.0])))[:, None] * \
        np.exp(1j * np.deg2rad([0.0, 10.0, -20.0, 5.0]))[None, :]
    assert np.allclose(ratio, expected, atol=1e-6)
    # DC offset and IQ imbalance: the image at the mirror bin has the level of the formula
    g_db, phi_deg = 0.5, 5.0
    fe2 = Frontend(dc_offset_counts=(3 + 2j, 0, 0, 0), iq_gain_imbalance_db=g_db, iq_phase_imbalance_deg=phi_deg)
    bin_ = int(round(cfg.slope_hz_per_s * 2 * r / C * 128 / cfg.sample_rate_hz))
    tone = point_target(bin_ * C * cfg.sample_rate_hz / (2 * cfg.slope_hz_per_s * 128), 0.0, 0.0, rcs_dbsm=20.0)
    xt = simulate_frame(cfg, tone, frontend=fe2.with_(dc_offset_counts=0), noise=False)
    xt = (xt[..., 0].astype(float) + 1j * xt[..., 1])[:, 0, 0]
    spec = np.abs(np.fft.fft(xt, axis=-1)).mean(0) ** 2
    g, phi = 10 ** (g_db / 20), np.deg2rad(phi_deg)
    irr = (1 + g * g - 2 * g * np.cos(phi)) / (1 + g * g + 2 * g * np.cos(phi))
    assert 10 * np.log10(spec[-bin_] / spec[bin_]) == pytest.approx(10 * np.log10(irr), abs=0.5)
    # the DC offset lands in bin 0 of RX1 only
    xd = simulate_frame(cfg, Scatterer.empty(), frontend=fe2, noise=False)
    assert np.all(xd[:, :, 0, :, 0] == 3) and np.all(xd[:, :, 0, :, 1] == 2) and np.all(xd[:, :, 1:] == 0)
    # TX-RX leakage: a static return at the leakage range, at its dBFS level
    leak = Frontend(leakage_dbfs=-20.0, leakage_range_m=0.2)
    xl = if_signal(cfg, Scatterer.empty(), frontend=leak)
    assert np.abs(xl).mean() == pytest.approx(2 ** 15 * 0.1, rel=1e-6)
    assert np.allclose(xl[0], xl[77])
    assert _peak_bin(xl[0, 0, 0]) == pytest.approx(
        cfg.slope_hz_per_s * 0.4 / C * 128 / cfg.sample_rate_hz, abs=0.05)


def test_realistic_frontend_is_seeded():
    a, b = Frontend.realistic(seed=4), Frontend.realistic(seed=4)
    assert a == b and a != Frontend.realistic(seed=5)
    assert a.leakage_dbfs is not None and len(a.rx_phase_error_deg) == 4


def test_slope_quantisation(cfg):
    q = effective_slope_hz_per_s(cfg, True)
    lsb = 3.6e9 * 900 / 2 ** 26 * 1e6
    assert abs(q - cfg.slope_hz_per_s) <= lsb / 2 and (q / lsb) == pytest.approx(round(q / lsb))
    r = 5.0
    a = if_signal(cfg, point_target(r, 0.0, 0.0), mode="exact")
    b = if_signal(cfg, point_target(r, 0.0, 0.0), mode="exact", frontend=Frontend(quantize_slope=True))
    shift = _peak_bin(b[0, 0, 0]) - _peak_bin(a[0, 0, 0])
    assert shift == pytest.approx((q - cfg.slope_hz_per_s) * 2 * r / C * 128 / cfg.sample_rate_hz, abs=0.01)


def test_bad_input(cfg):
    with pytest.raises(ParameterError, match="mode"):
        simulate_frame(cfg, Scatterer.empty(), mode="quick")
    with pytest.raises(ParameterError, match="range_m"):
        point_target(-1.0)
    with pytest.raises(ParameterError, match="position_m"):
        Scatterer(np.zeros((2, 2)), np.zeros((2, 3)), [0, 0])
    with pytest.raises(ParameterError, match="finite"):
        Scatterer([[np.nan, 1, 1]], [0, 0, 0], [0.0])
    with pytest.raises(ParameterError, match="cfg has no property"):
        simulate_frame(object(), Scatterer.empty())
    with pytest.raises(ParameterError, match="tx_order"):
        simulate_frame(cfg, Scatterer.empty(), board=get_board("AWR1642BOOST").__class__(
            "one-tx", ((0.0, 0.0),), ((0.0, 0.0),) * 4, 79e9))
    with pytest.raises(ParameterError, match="loops_per_block"):
        if_signal(cfg, point_target(1.0), loops_per_block=0)
    with pytest.raises(ParameterError, match="rcs_dbsm"):
        Scatterer(np.zeros((3, 3)), np.zeros((3, 3)), [0.0, 1.0])
    with pytest.raises(ParameterError, match="seed"):
        simulate_frame(cfg, Scatterer.empty(), seed=-1)
