"""The simulator's own kernels: thermal noise from numpy's Generator, the complex product, odd frame shapes."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from scipy import stats

from fmcw.config import RadarConfig
from fmcw.simulate import Frontend, Scatterer, if_signal, point_target, simulate_frame
from fmcw.simulate import signal as sig

def test_noise_is_the_frame_generators_standard_normal():
    # the ADC noise is numpy's Generator.standard_normal (float32), I plane then Q plane, scaled to counts
    cfg = RadarConfig.default()
    fe = Frontend()
    adc = simulate_frame(cfg, Scatterer.empty(), seed=np.random.default_rng(11), frontend=fe)
    shape = adc.shape[:-1]
    z = np.random.default_rng(11).standard_normal((2,) + shape, dtype=np.float32).astype(np.float64)
    want = np.floor(z * (fe.noise_rms_counts(cfg) / math.sqrt(2.0)) + 0.5)
    assert np.array_equal(adc[..., 0], want[0]) and np.array_equal(adc[..., 1], want[1])
    # an int seed is combined with the frame index
    a = simulate_frame(cfg, Scatterer.empty(), seed=4, frame_index=2)
    b = simulate_frame(cfg, Scatterer.empty(), seed=np.random.default_rng([4, 2]))
    assert np.array_equal(a, b)


def test_noise_statistics():
    cfg = RadarConfig.default()
    fe = Frontend()
    sigma = fe.noise_rms_counts(cfg) / math.sqrt(2.0)
    x = simulate_frame(cfg, Scatterer.empty(), seed=3, frontend=fe).astype(np.float64).ravel()
    n = x.size
    # rounding adds 1/12 count² of variance
    assert abs(x.mean()) < 5 * sigma / math.sqrt(n)
    assert abs(x.var() / (sigma ** 2 + 1.0 / 12.0) - 1.0) < 5 * math.sqrt(2.0 / n)
    for t in (1.0, 2.0, 3.0):
        p = 2 * stats.norm.sf(t)
        frac = (np.abs(x) > t * sigma + 0.5).mean()
        assert frac < p + 5 * math.sqrt(p / n) + 0.02 * p, t


def test_adc_noise_is_white_and_independent_across_channels():
    cfg = RadarConfig.default()
    adc = simulate_frame(cfg, Scatterer.empty(), seed=8).astype(np.float64)
    x = adc[..., 0] + 1j * adc[..., 1]  # (loops, slots, rx, samples)
    spec = np.mean(np.abs(np.fft.fft(x, axis=-1)) ** 2, axis=(0, 1, 2))
    # 1024 chirps per bin: the flat spectrum's bins scatter by about 1/sqrt(1024)
    assert np.max(np.abs(spec / spec.mean() - 1.0)) < 6 / math.sqrt(x.shape[0] * x.shape[1] * x.shape[2])
    ch = x.reshape(-1, x.shape[2], x.shape[3]).transpose(1, 0, 2).reshape(x.shape[2], -1)
    c = np.abs(np.corrcoef(ch))
    assert np.max(c - np.eye(len(c))) < 4 / math.sqrt(ch.shape[1])
    # frames differ and do not correlate
    y = simulate_frame(cfg, Scatterer.empty(), seed=8, frame_index=1).astype(np.float64)
    assert abs(np.corrcoef(adc.ravel(), y.ravel())[0, 1]) < 4 / math.sqrt(adc.size)


@pytest.mark.parametrize("k, m, n, groups", [(248, 64, 128, 2), (7, 5, 9, 3), (1, 1, 1, 1), (70, 3, 6, 1)])
def test_gauss_product_matches_complex_product(k, m, n, groups):
    rng = np.random.default_rng(k * 1000 + m)
    cap = -(-k // 64) * 64
    a = (rng.standard_normal((groups, m, k)) + 1j * rng.standard_normal((groups, m, k)))
    b = (rng.standard_normal((groups, n, k)) + 1j * rng.standard_normal((groups, n, k)))
    pa = np.zeros((3, groups, m, cap), np.float32)
    pb = np.zeros((3, groups, n, cap), np.float32)
    for p, (x, y) in enumerate(((a.real, b.real), (a.imag, b.imag), (a.real + a.imag, b.real + b.imag))):
        pa[p, ..., :k] = x
        pb[p, ..., :k] = y
    pa[..., k:] = np.nan  # columns past n_k are never read
    pb[..., k:] = np.nan
    out = np.full((2, groups, m, n), np.nan, np.float32)
    sig._gauss_product(pa, pb, k, out)
    ref = np.einsum("gmk,gnk->gmn", pa[0, ..., :k] + 1j * pa[1, ..., :k], pb[0, ..., :k] + 1j * pb[1, ..., :k])
    got = out[0] + 1j * out[1]
    assert np.max(np.abs(got - ref)) < 1e-5 * math.sqrt(k) * 4


def test_fast_mode_on_an_odd_frame_shape():
    # 3 RX, 102 samples, 37 loops in blocks of 5: odd product rows, samples not a multiple of 4, padded blocks
    text = (RadarConfig.default().to_text().replace("channelCfg 15 3 0", "channelCfg 7 3 0")
            .replace(" 1 128 2500 0 0 30", " 1 102 2500 0 0 30").replace("frameCfg 0 1 128 0 50 1 0",
                                                                          "frameCfg 0 1 37 0 50 1 0"))
    cfg = RadarConfig.from_text(text)
    assert (cfg.n_rx, cfg.n_samples, cfg.n_loops) == (3, 102, 37)
    scat = Scatterer.concatenate([point_target(2.0, 0.1, 10.0), point_target(3.1, -0.15, -25.0, 5.0, rcs_dbsm=-5.0)])
    exact = if_signal(cfg, scat, mode="exact")
    for order, bound in ((0, 0.02), (1, 0.001)):
        fast = if_signal(cfg, scat, mode="fast", loops_per_block=5, fast_order=order)
        assert fast.shape == exact.shape == (37, 2, 3, 102)
        assert np.linalg.norm(fast - exact) / np.linalg.norm(exact) < bound, order
    adc = simulate_frame(cfg, scat, seed=1, loops_per_block=5)
    assert adc.shape == (37, 2, 3, 102, 2) and adc.dtype == np.int16


def test_scratch_buffers_do_not_leak_between_calls():
    cfg = RadarConfig.default()
    big = Scatterer.concatenate([point_target(1.0 + 0.01 * i, 0.0, i - 40.0) for i in range(80)])
    small = point_target(2.0, 0.2, 5.0)
    ref = if_signal(cfg, small)
    if_signal(cfg, big, fast_order=1)  # grows the buffers
    assert np.array_equal(if_signal(cfg, small), ref)


@pytest.mark.skipif(sys.byteorder != "little", reason="the packed kernel writes I | Q << 16 words")
def test_packed_and_interleaved_adc_kernels_agree():
    rng = np.random.default_rng(3)
    for n_parts in (2, 3):
        parts = (rng.standard_normal((n_parts, 2, 2, 3, 4, 10)) * 3e4).astype(np.float32)  # clips too
        noise = rng.standard_normal((2, 6, 2, 4, 10)).astype(np.float32)
        dc = np.array([1.5 - 2j, 0, 3j, -0.5])
        args = (parts, noise[0], noise[1], 4.0, 1.05, 0.99, 0.05, dc, -2048, 2047)
        iq = np.empty((6, 2, 4, 10, 2), np.int16)
        packed = np.empty((6, 2, 4, 10, 2), np.int16)
        sig._adc_complex(*args, iq)
        sig._adc_complex_packed(*args, packed.view(np.int32)[..., 0])
        assert np.array_equal(iq, packed) and iq.min() == -2048 and iq.max() == 2047
