"""Range and Doppler steps: closed-form peak bins, windows, clutter, DC signature, detection matrix, kernels."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft

from fmcw.dsp import (
    POWER_FLOOR,
    dc_range_signature_bins,
    detection_matrix,
    doppler_fft,
    estimate_dc_range_signature,
    get_window,
    range_doppler_map,
    range_fft,
    remove_static_clutter,
    subtract_dc_range_signature,
)
from fmcw.dsp._fft import _fft_columns, fft_plan
from fmcw.dsp.range_doppler import (_doppler_stage, _fast_half_log2, _iq_to_windowed_declutter,
                                    _iq_to_windowed_mean, window_spectrum)
from fmcw.errors import ParameterError


def iq(x):
    """complex -> int16 (..., 2) I, Q."""
    return np.stack([np.round(x.real), np.round(x.imag)], axis=-1).astype(np.int16)


def test_windows():
    w = get_window("blackman", 64)
    assert w.dtype == np.float32 and w.sum() == pytest.approx(1.0, rel=1e-6)
    assert get_window(None, 4, normalize=False).tolist() == [1.0, 1.0, 1.0, 1.0]
    assert get_window(("kaiser", 8.0), 16).shape == (16,)
    assert get_window(np.ones(5), 5).sum() == pytest.approx(1.0)
    with pytest.raises(ParameterError):
        get_window("no-such-window", 8)
    with pytest.raises(ParameterError):
        get_window(np.ones(3), 5)


@pytest.mark.parametrize("n_fft", [64, 256])
def test_range_peak_at_beat_frequency(n_fft):
    """Closed form: a beat frequency f lands in bin f N / Fs (zero-padding scales N)."""
    fs, n = 4e6, 64
    f_beat = 0.8e6 + 1234.0
    t = np.arange(n) / fs
    tone = 1000.0 * np.exp(2j * np.pi * f_beat * t)
    for x in (tone.astype(np.complex64), iq(tone)):
        spec = range_fft(x, n_fft, window="hann")
        k = int(np.argmax(np.abs(spec)))
        assert abs(k - f_beat * n_fft / fs) <= 0.5
    # a unit-sum window keeps the amplitude at an exact bin
    on_bin = 500.0 * np.exp(2j * np.pi * 10 * np.arange(n) / n)
    assert np.abs(range_fft(on_bin, window="hann")).max() == pytest.approx(500.0, rel=1e-5)


def test_real_adc_keeps_positive_half():
    n, k = 64, 9
    x = (800 * np.cos(2 * np.pi * k * np.arange(n) / n)).astype(np.int16)
    spec = range_fft(x)
    assert spec.shape == (32,)
    assert int(np.argmax(np.abs(spec))) == k


def test_range_fft_matches_numpy_on_a_cube():
    rng = np.random.default_rng(0)
    adc = rng.integers(-2000, 2000, size=(8, 2, 4, 32, 2)).astype(np.int16)
    got = range_fft(adc, window="blackman")
    x = adc[..., 0] + 1j * adc[..., 1]
    w = get_window("blackman", 32).astype(np.float64)
    np.testing.assert_allclose(got, np.fft.fft(x * w), rtol=0, atol=1e-3)


def test_doppler_sign_and_kernel():
    n_loops = 32
    k_true = 5
    loops = np.arange(n_loops)
    x = np.exp(2j * np.pi * k_true * loops / n_loops)[:, None, None] * np.ones((1, 3, 7))
    d = doppler_fft(x, window=None)
    assert d.shape == (32, 3, 7)
    assert int(np.argmax(np.abs(d[:, 1, 2]))) == k_true  # phase growing over loops -> positive bin
    x2 = np.exp(-2j * np.pi * k_true * loops / n_loops)[:, None]
    assert int(np.argmax(np.abs(doppler_fft(x2, window=None)[:, 0]))) == n_loops - k_true
    rng = np.random.default_rng(1)
    cube = (rng.standard_normal((24, 5, 9)) + 1j * rng.standard_normal((24, 5, 9))).astype(np.complex64)
    w = get_window("hann", 24).astype(np.float64)
    want = np.fft.fft(cube * w[:, None, None], n=32, axis=0)
    np.testing.assert_allclose(doppler_fft(cube, 32), want, atol=1e-5)
    # other axis, and a non-power-of-two size through scipy
    np.testing.assert_allclose(doppler_fft(np.moveaxis(cube, 0, 2), 32, axis=2), np.moveaxis(want, 0, 2), atol=1e-5)
    np.testing.assert_allclose(doppler_fft(cube, 30), np.fft.fft(cube * w[:, None, None], n=30, axis=0), atol=1e-5)


@pytest.mark.parametrize("n", [2, 4, 8, 32, 128, 256, 512])
def test_lane_fft_against_numpy(n):
    rng = np.random.default_rng(n)
    x = (rng.standard_normal((n, 300)) + 1j * rng.standard_normal((n, 300))).astype(np.complex64)
    plan, twr, twi = fft_plan(n)
    out = np.empty_like(x)
    _fft_columns(x, np.ones(n, np.float32), n, plan, twr, twi, out)
    np.testing.assert_allclose(out, np.fft.fft(x.astype(np.complex128), axis=0), atol=2e-5 * np.sqrt(n) * 4)


def test_static_clutter_and_its_time_domain_form():
    rng = np.random.default_rng(2)
    r = rng.standard_normal((16, 3, 8)) + 1j * rng.standard_normal((16, 3, 8)) + 5.0
    out = remove_static_clutter(r)
    np.testing.assert_allclose(out.mean(axis=0), 0, atol=1e-12)
    # the chain removes the loop mean before the range FFT; linearity makes it the same
    adc = rng.integers(-300, 300, size=(16, 2, 2, 32, 2)).astype(np.int16)
    w = get_window("blackman", 32)
    buf = np.empty((16, 4, 32), np.complex64)
    _iq_to_windowed_declutter(adc.reshape(-1), np.repeat(w, 2), 16, 4, 32, 32, np.empty(4 * 64, np.float32),
                              buf.reshape(-1).view(np.float32))
    got = scipy.fft.fft(buf, axis=-1)
    want = remove_static_clutter(range_fft(adc, window="blackman")).reshape(16, 4, 32)
    np.testing.assert_allclose(got, want, atol=1e-3)


def test_dc_range_signature():
    assert dc_range_signature_bins(-5, 8, 128).tolist() == list(range(123, 128)) + list(range(9))
    with pytest.raises(ParameterError):
        dc_range_signature_bins(1, 8, 128)
    rng = np.random.default_rng(3)
    sig = rng.standard_normal((4, 3)) + 1j * rng.standard_normal((4, 3))
    bins = np.array([0, 1, 15])
    cube = rng.standard_normal((64, 4, 16)) * 0.01 + 0j
    cube[:, :, bins] += sig[None]
    est = estimate_dc_range_signature(cube, bins)
    np.testing.assert_allclose(est, sig, atol=0.01)
    cleaned = subtract_dc_range_signature(cube, est, bins)
    assert np.abs(cleaned[:, :, bins]).max() < 0.05


def test_detection_matrix_forms():
    rng = np.random.default_rng(4)
    d = rng.standard_normal((8, 4, 5)) + 1j * rng.standard_normal((8, 4, 5))
    det = detection_matrix(d)
    assert det.shape == (5, 8)
    assert det[2, 3] == pytest.approx(np.sum(np.log2(np.abs(d[3, :, 2]) ** 2 + POWER_FLOOR)) / 2)
    powr = detection_matrix(d, "power")
    assert powr[2, 3] == pytest.approx(np.sum(np.abs(d[3, :, 2]) ** 2))
    with pytest.raises(ParameterError):
        detection_matrix(d, "dB")


def test_fast_log2():
    x = np.concatenate([np.logspace(-60, 200, 5000), np.random.default_rng(5).uniform(1, 2, 5000)])
    out = np.empty_like(x)
    _fast_half_log2(x, np.empty(x.size, np.int64), out)
    np.testing.assert_allclose(out, 0.5 * np.log2(x), atol=1e-11, rtol=0)


@pytest.mark.parametrize("n_loops, n_range, n_dop", [(48, 40, 64), (48, 64, 64), (128, 64, 128), (3, 64, 4)])
def test_fused_doppler_stage_equals_numpy(n_loops, n_range, n_dop):
    """Narrow blocks (rows longer than the bins kept), wide blocks across channels, tiny FFTs."""
    rng = np.random.default_rng(6)
    nv = 8
    rc = (rng.standard_normal((n_loops, nv, 64)) + 1j * rng.standard_normal((n_loops, nv, 64))).astype(np.complex64)
    wd = get_window("hann", n_loops)
    plan, twr, twi = fft_plan(n_dop)
    dre = np.empty(n_dop * nv * n_range, np.float32)
    dim = np.empty_like(dre)
    for log_form in (True, False):
        acc = np.empty(n_dop * n_range)
        _doppler_stage(rc.reshape(-1).view(np.float32), n_loops, nv, n_range, 64, wd, n_dop, plan, twr, twi,
                       log_form, POWER_FLOOR, dre, dim, acc, False, *window_spectrum(wd, n_dop))
        want = np.fft.fft(rc[..., :n_range].astype(np.complex128) * wd[:, None, None], n=n_dop, axis=0)
        got = (dre + 1j * dim).reshape(n_dop, nv, n_range)
        np.testing.assert_allclose(got, want, atol=2e-5)
        p = (np.abs(want) ** 2 + (POWER_FLOOR if log_form else 0)).astype(np.float64)
        ref = np.prod(p, axis=1) if log_form else np.sum(p, axis=1)
        np.testing.assert_allclose(acc.reshape(n_dop, n_range), ref, rtol=1e-4)


@pytest.mark.parametrize("window", ["hann", ("kaiser", 5.0)])
def test_clutter_removed_after_the_doppler_fft(window):
    """Mean row + D[d] - M W[d] equals the FFT of mean-removed loops (any window, zero-padding)."""
    rng = np.random.default_rng(7)
    n_loops, nv, ns, n_dop = 40, 4, 32, 64
    adc = rng.integers(-300, 300, size=(n_loops, 2, 2, ns, 2)).astype(np.int16)
    adc[..., 0] += 200  # a strong static part
    wr = get_window("blackman", ns)
    wd = get_window(window, n_loops)
    buf = np.empty((n_loops + 1, nv, ns), np.complex64)
    _iq_to_windowed_mean(adc.reshape(-1), np.repeat(wr, 2), n_loops, nv, ns, ns, np.empty(nv * 2 * ns, np.float32),
                         buf.reshape(-1).view(np.float32))
    x = scipy.fft.fft(buf, axis=-1)
    plan, twr, twi = fft_plan(n_dop)
    dre = np.empty(n_dop * nv * ns, np.float32)
    dim = np.empty_like(dre)
    acc = np.empty(n_dop * ns)
    _doppler_stage(x.reshape(-1).view(np.float32), n_loops, nv, ns, ns, wd, n_dop, plan, twr, twi, True,
                   POWER_FLOOR, dre, dim, acc, True, *window_spectrum(wd, n_dop, tol=0.0))
    r = remove_static_clutter(range_fft(adc, window="blackman").reshape(n_loops, nv, ns).astype(np.complex128))
    want = np.fft.fft(r * wd[:, None, None], n=n_dop, axis=0)
    got = (dre + 1j * dim).reshape(n_dop, nv, ns)
    np.testing.assert_allclose(got, want, atol=2e-3 * np.abs(want).max() / 1000 + 1e-4)


def test_range_doppler_map():
    n_loops, n = 32, 64
    loops = np.arange(n_loops)[:, None, None]
    s = np.arange(n)[None, None, :]
    x = 200 * np.exp(2j * np.pi * (7 * s / n + 3 * loops / n_loops)) * np.ones((1, 4, 1))
    dop, det = range_doppler_map(x.astype(np.complex64))
    assert det.shape == (64, 32)
    assert np.unravel_index(np.argmax(det), det.shape) == (7, 3)
