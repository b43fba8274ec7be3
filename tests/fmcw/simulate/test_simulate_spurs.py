"""Fast mode has no Doppler spurs: its range-Doppler map matches exact mode's, and the chain sees the same points."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.chain import Chain
from fmcw.config import RadarConfig
from fmcw.simulate import Scatterer, if_signal, point_target, simulate_frame


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default()


@pytest.fixture(scope="module")
def scene():
    # a strong static target and a strong one walking away at 1.5 m/s, both at 3 m
    return Scatterer.concatenate([point_target(3.0, 0.0, 10.0, rcs_dbsm=10.0),
                                  point_target(3.0, 1.5, -5.0, rcs_dbsm=10.0)])


def _range_doppler_power(x):
    """Hann-windowed range and Doppler FFTs, power summed over the virtual channels: (n_loops, n_samples)."""
    n_loops, n_samples = x.shape[0], x.shape[-1]
    spec = np.fft.fft(x * np.hanning(n_samples), axis=-1)
    spec = np.fft.fft(spec * np.hanning(n_loops)[:, None, None, None], axis=0)
    return np.sum(np.abs(spec) ** 2, axis=(1, 2))


def test_fast_mode_range_doppler_map_matches_exact(cfg, scene):
    exact = if_signal(cfg, scene, mode="exact")
    fast = if_signal(cfg, scene)  # the defaults: 16 loops per block, first-order coupling
    peak = _range_doppler_power(exact).max()
    residual_db = 10 * np.log10(_range_doppler_power(fast - exact).max() / peak)
    assert residual_db < -60.0, residual_db  # measured -67 dB (fast_order=0: -39 dB, spurs every 8 bins)
    # so no bin of the fast map differs from the exact map by more than the residual allows
    p_fast, p_exact = _range_doppler_power(fast), _range_doppler_power(exact)
    assert np.max(np.abs(np.sqrt(p_fast) - np.sqrt(p_exact))) < 10 ** (-60.0 / 20) * np.sqrt(peak)


@pytest.mark.parametrize("seed", [1, 2])
def test_chain_finds_no_spurs_in_fast_mode(cfg, scene, seed):
    chain = Chain(cfg)
    n_exact = len(chain(simulate_frame(cfg, scene, mode="exact", seed=seed)))
    n_fast = len(chain(simulate_frame(cfg, scene, seed=seed)))
    assert n_exact >= 1
    assert abs(n_fast - n_exact) <= 1, (n_fast, n_exact)  # fast_order=0 gave 31-32 points against 2
    walker = point_target(3.0, 1.5, 0.0, rcs_dbsm=10.0)
    n_exact = len(chain(simulate_frame(cfg, walker, mode="exact", seed=seed)))
    n_fast = len(chain(simulate_frame(cfg, walker, seed=seed)))
    assert n_exact >= 1 and abs(n_fast - n_exact) <= 1, (n_fast, n_exact)
