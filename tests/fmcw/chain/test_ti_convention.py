"""The chain against TI's own equations, written here from TI's documentation (numpy only).

Nothing here comes from ``fmcw.boards`` or ``fmcw.dsp``: the virtual-channel
model and the x, y, z formulas are TI's, as documented in the mmWave SDK:

* Azimuth (SDK 2.x/3.x mmw demo, AoA DPU ``aoaprocdsp.c``,
  ``AoAProcDSP_XYZestimation``): a forward ``N = 64``-point FFT over the
  azimuth virtual channels in TDM order (TX1 RX1..RX4, TX2/TX3 RX1..RX4),
  peak bin ``k`` made signed (``k - N`` for ``k >= N/2``),
  ``Wx = 2k/N`` (``sin(az)·cos(el)`` for λ/2 spacing), ``x = R·Wx``.
* Elevation on the 3-TX boards (TX order TX1, TX3, TX2 as in the SDK's
  ``profile_3d.cfg``; TX2 is λ/2 above the others and its row starts two
  channels along the azimuth row): ``P_az``, ``P_el`` the FFTs of the
  azimuth and elevation channels at the azimuth peak,
  ``Wz = angle(P_az·conj(P_el))/π + 2·Wx`` wrapped into [-1, 1],
  ``z = R·Wz``; ``y = sqrt(R² − x² − z²)``. 2-TX boards: ``z = 0``,
  ``y = sqrt(R² − x²)``.
* Range: bin ``r`` of the range FFT, ``R = r·c·Fs / (2·S·N_range)``.

The data model is the one those formulas invert: along the azimuth
channels in TDM order the phase grows by ``π·Wx`` per channel, the elevated
row's channel ``m`` has the phase of azimuth channel ``m + 2`` minus
``π·Wz`` (a target above the board, ``Wz > 0``, is nearer the raised TX2).
Known scene (TI's on-chip output, xWR1843, SDK 3.6): a person to the right
of the board, seen from behind it, comes out at x > 0; so does a phase that
grows along the channels here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmcw.chain import Chain
from fmcw.config import RadarConfig
from fmcw.reference import ReferenceChain

C = 299_792_458.0
N_ANGLE = 64  # TI's DPU_AOAPROCDSP_NUM_ANGLE_BINS
AMPLITUDE = 800.0  # ADC counts per sample
NOISE = 4.0  # ADC counts rms per rail

# board -> (profile changes, number of azimuth channels, elevated channels?)
BOARDS = {
    "AWR1642BOOST": ({"device": "xwr16xx"}, 8, False),
    "AWR1843BOOST": ({"device": "xwr18xx", "tx_order": (0, 2, 1)}, 8, True),
    "IWR1443BOOST": ({"device": "xwr14xx", "tx_order": (0, 2, 1)}, 8, True),
    "IWR6843ISK": ({"device": "xwr68xx", "tx_order": (0, 2, 1), "start_frequency_hz": 60e9}, 8, True),
}


# ----------------------------------------------------------------- TI's side


def ti_channels(wx, wz, n_az, elevated):
    """Virtual-channel phasors in TDM order for TI's direction cosines ``Wx``, ``Wz``."""
    n = np.arange(n_az)
    az = np.exp(1j * math.pi * wx * n)
    if not elevated:
        return az
    m = np.arange(4)
    return np.concatenate([az, np.exp(1j * math.pi * (wx * (m + 2) - wz))])


def ti_xyz(channels, range_m, n_az, elevated):
    """TI's x, y, z of one detection from its virtual-channel vector (SDK AoA DPU equations)."""
    p_az = np.fft.fft(channels[:n_az], N_ANGLE)
    k = int(np.argmax(np.abs(p_az)))
    k_signed = k - N_ANGLE if k > N_ANGLE // 2 - 1 else k
    wx = 2.0 * k_signed / N_ANGLE
    x = range_m * wx
    z = 0.0
    if elevated:
        p_el = np.fft.fft(channels[n_az:], N_ANGLE)
        wz = np.angle(p_az[k] * np.conj(p_el[k])) / math.pi + 2.0 * wx
        wz = wz - 2.0 if wz > 1.0 else (wz + 2.0 if wz < -1.0 else wz)
        z = range_m * wz
    return np.array([x, math.sqrt(range_m ** 2 - x ** 2 - z ** 2), z])


def ti_range_bin_m(cfg):
    """TI's rangeStep for a complex ADC and a range FFT of the next power of two of the samples."""
    n_fft = 1 << (cfg.n_samples - 1).bit_length()
    return C * cfg.sample_rate_hz / (2.0 * cfg.slope_hz_per_s * n_fft), n_fft


def adc_cube(cfg, range_bin, channels, doppler_bin=0, seed=0):
    """Complex ADC samples ``(n_loops, n_tx, n_rx, n_samples)`` of one beat tone.

    The tone sits on range bin ``range_bin`` of the range FFT; channel ``v =
    slot·n_rx + rx`` carries ``channels[v]``; a Doppler bin ``k`` advances the
    phase by ``2πk/N_doppler`` per loop, and slot ``s`` of a loop, sent ``s``
    chirps later, by ``s/n_tx`` of that (TDM-MIMO).
    """
    n_loops, n_tx, n_rx, n_samples = cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples
    _, n_fft = ti_range_bin_m(cfg)
    n_dop = 1 << (n_loops - 1).bit_length()
    fast = np.exp(2j * math.pi * range_bin * np.arange(n_samples) / n_fft)
    t_chirp = np.arange(n_loops)[:, None] * n_tx + np.arange(n_tx)[None, :]  # chirps since the frame start
    slow = np.exp(2j * math.pi * doppler_bin * t_chirp / (n_dop * n_tx))
    chan = np.asarray(channels).reshape(n_tx, n_rx)
    x = AMPLITUDE * slow[:, :, None, None] * chan[None, :, :, None] * fast[None, None, None, :]
    rng = np.random.default_rng(seed)
    return x + NOISE * (rng.standard_normal(x.shape) + 1j * rng.standard_normal(x.shape))


def strongest(cloud):
    p = cloud.points
    assert len(p), "no detection"
    return p[np.argmax(p["snr_db"])]


def xyz_of(point):
    return np.array([point["x_m"], point["y_m"], point["z_m"]], dtype=np.float64)


# ----------------------------------------------------------------- the targets

# (range bin, TI azimuth bin k, Wz): on TI's 64-bin grid, so TI's x has no quantisation error
TARGETS_3D = [(30, 5, 0.30), (45, -9, -0.20), (62, 0, 0.45), (85, 14, 0.10), (52, -17, -0.35), (40, 22, 0.0)]
TARGETS_2D = [(30, 5, 0.0), (45, -9, 0.0), (62, 0, 0.0), (85, 14, 0.0), (52, -21, 0.0), (40, 26, 0.0)]


def profile(board, **more):
    changes, n_az, elevated = BOARDS[board]
    return RadarConfig.default().replace(**changes, **more), n_az, elevated


def test_ti_formulas_invert_the_data_model():
    """The test's own two halves agree: TI's equations give back (R, az, el) of the synthesized channels."""
    for rbin, k, wz in TARGETS_3D:
        wx = 2.0 * k / N_ANGLE
        got = ti_xyz(ti_channels(wx, wz, 8, True), 2.0, 8, True)
        np.testing.assert_allclose(got, [2.0 * wx, 2.0 * math.sqrt(1 - wx * wx - wz * wz), 2.0 * wz], atol=1e-9)


@pytest.mark.parametrize("board", list(BOARDS))
def test_chain_and_reference_give_tis_xyz(board):
    cfg, n_az, elevated = profile(board, n_loops=16)
    bin_m, _ = ti_range_bin_m(cfg)
    assert cfg.range_resolution_m == pytest.approx(bin_m, rel=1e-3)
    opts = {"clutter_removal": False, "multi_obj_beamforming": False}
    chain, ref = Chain(cfg, **opts), ReferenceChain(cfg, **opts)
    for i, (rbin, k, wz) in enumerate(TARGETS_3D if elevated else TARGETS_2D):
        wx = 2.0 * k / N_ANGLE
        chans = ti_channels(wx, wz, n_az, elevated)
        r = rbin * bin_m
        ti = ti_xyz(chans, r, n_az, elevated)
        adc = adc_cube(cfg, rbin, chans, seed=i)
        for name, proc in (("chain", chain), ("reference", ref)):
            got = xyz_of(strongest(proc(adc)))
            assert np.all(np.abs(got - ti) <= 0.01 * r), (board, name, rbin, k, wz, got, ti)
        if wx > 0:
            assert ti[0] > 0  # a phase growing along the channels is to the right


@pytest.mark.parametrize("board", ["AWR1642BOOST", "AWR1843BOOST"])
def test_off_grid_directions_agree_within_tis_grid(board):
    """Between TI's angle bins the chain interpolates: it stays within TI's half-bin of TI's x."""
    cfg, n_az, elevated = profile(board, n_loops=16)
    bin_m, _ = ti_range_bin_m(cfg)
    chain = Chain(cfg, clutter_removal=False, multi_obj_beamforming=False)
    for i, (wx, wz) in enumerate([(0.37, 0.21), (-0.52, -0.13), (0.08, 0.4)]):
        wz = wz if elevated else 0.0
        chans = ti_channels(wx, wz, n_az, elevated)
        r = 50 * bin_m
        ti = ti_xyz(chans, r, n_az, elevated)
        got = xyz_of(strongest(chain(adc_cube(cfg, 50, chans, seed=10 + i))))
        assert abs(got[0] - ti[0]) <= r / N_ANGLE + 0.002 * r
        assert got[0] == pytest.approx(r * wx, abs=0.01 * r)  # and near the truth
        assert got[2] == pytest.approx(r * wz, abs=0.01 * r)
        assert np.sign(got[0]) == np.sign(ti[0]) == np.sign(wx)


@pytest.mark.parametrize("board", ["AWR1642BOOST", "AWR1843BOOST"])
def test_raw_int16_capture_with_growing_phase_is_at_plus_x(board):
    """A raw ADC frame as the DCA1000 delivers it (int16 I/Q, (n_loops, n_tx, n_rx, n_samples, 2)),
    a moving target whose phase grows along the channels, through the profile's own processing."""
    cfg, n_az, elevated = profile(board)
    bin_m, _ = ti_range_bin_m(cfg)
    wx, wz, rbin, kd = 2.0 * 7 / N_ANGLE, (0.25 if elevated else 0.0), 41, 12
    chans = ti_channels(wx, wz, n_az, elevated)
    x = adc_cube(cfg, rbin, chans, doppler_bin=kd, seed=3)
    adc = np.empty(x.shape + (2,), np.int16)
    adc[..., 0] = np.rint(x.real)
    adc[..., 1] = np.rint(x.imag)
    chain = Chain(cfg)  # the profile as it stands: clutter removal, multi-object beamforming, CFAR
    p = strongest(chain(adc))
    r = rbin * bin_m
    ti = ti_xyz(chans, r, n_az, elevated)
    assert p["x_m"] > 0.1 * r  # to the right of the board
    assert np.all(np.abs(xyz_of(p) - ti) <= 0.01 * r), (xyz_of(p), ti)
    if elevated:
        assert p["z_m"] > 0  # TX2's row lags: the target is above the board
    n_dop = 1 << (cfg.n_loops - 1).bit_length()
    assert p["velocity_mps"] == pytest.approx(kd * cfg.velocity_resolution_mps * cfg.n_loops / n_dop, rel=0.02)
