"""Derived quantities against the numbers TI's tools wrote into the profiles' headers.

Two header families, two conventions (read off the headers themselves):

- ``ti_mmwave_rospkg`` ("List of parameters"): f_c is the centre of the sampled
  band, velocities use the wavelength at f_c, c is the exact 299 792 458 m/s,
  "Max range" is the full Fs c / (2 S), "Number of chirps" is loops per frame.
- TI SDK 3.5 and the visualizer: the carrier is the *start* frequency, c = 3e8,
  "Max distance (80%)" (90 % in the advanced-subframe profile) is that
  fraction of Fs c / (2 S); "Frame time (total)" counts idle + ramp end per
  chirp (our ``active_frame_time_s``), "Frame time (active)" only the ramp end
  (our ``ramp_frame_time_s``).

Some headers were not regenerated when the lab edited the commands below
them; those tests pin what the header describes with ``replace()`` and say so.
"""

from __future__ import annotations

import re
import warnings

import pytest

from fmcw.boards import SPEED_OF_LIGHT_MPS as C
from fmcw.config import ConfigWarning, RadarConfig

TI_C = 3e8


def _parse(path, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return RadarConfig.from_file(path, **kw)


def close(actual, printed, slack=0.0):
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    tol = 0.5 * 10.0 ** -decimals * (1 + 1e-6) + slack
    return abs(actual - float(printed)) <= tol


def header(path):
    """``{key: printed value}`` of the '% key: value' (rospkg) header lines."""
    out = {}
    for line in path.read_text().splitlines():
        m = re.match(r"%\s*([^:]+):\s*\+?-?\+?-?([-0-9.]+)", line)
        if m:
            out[m.group(1).strip()] = m.group(2)
    return out


def check_rospkg(cfg, h, skip=()):
    """Compare a rospkg header with ``cfg``; returns the keys compared."""
    derived = {
        "Number of range samples": cfg.n_samples,
        "Number of chirps": cfg.n_loops,
        "f_s": cfg.sample_rate_hz / 1e6,
        "f_c": cfg.center_frequency_hz / 1e9,
        "Bandwidth": cfg.bandwidth_hz / 1e6,
        "PRI": cfg.chirp_period_s * 1e6,
        "Frame time": cfg.frame_period_s * 1e3,
        "Max range": cfg.max_range_m,
        "Range resolution": cfg.range_resolution_m,
        "Max Doppler": cfg.max_velocity_mps,
        "Doppler resolution": cfg.velocity_resolution_mps,
    }
    compared = []
    for key, value in derived.items():
        if key in skip:
            continue
        printed = h[key]
        # "Bandwidth: 3440.200" is printed from an f_s rounded to 5.209 MHz x 49.146 us: allow 0.05 MHz
        slack = 0.05 if key == "Bandwidth" else 0.0
        assert close(value, printed, slack), f"{key}: derived {value!r}, header {printed}"
        compared.append(key)
    return compared


def test_rospkg_1642es2_short_range(data_file):
    path = data_file("cfg/ti_mmwave_rospkg/1642es2_short_range.cfg")
    cfg = _parse(path)
    assert len(check_rospkg(cfg, header(path))) == 11


def test_rospkg_1642es2_short_range_20hz(data_file):
    # the header was copied from the 30 Hz profile; the commands run frameCfg ... 50 ms (20 Hz)
    path = data_file("cfg/ti_mmwave_rospkg/1642es2_short_range_20hz.cfg")
    cfg = _parse(path)
    h = header(path)
    assert len(check_rospkg(cfg, h, skip=("Frame time",))) == 10
    assert h["Frame time"] == "33.333" and cfg.frame_period_s == pytest.approx(0.05)


def test_rospkg_1642es2_long_range_header_describes_an_earlier_profile(data_file):
    # The commands: slope 9 MHz/us, 112 samples, 1 TX, 128 loops, 100 ms. The header: 256 samples,
    # 614.4 MHz, 32 chirps, PRI 55.98 us, 33.333 ms. What the two share agrees; the header's own numbers
    # are reproduced exactly by the profile it was made for (slope 15, 256 samples, ramp end 48.98 us,
    # TX1/TX2, 32 loops, 33.333 ms), which pins every formula.
    path = data_file("cfg/ti_mmwave_rospkg/1642es2_long_range.cfg")
    cfg = _parse(path)
    h = header(path)
    assert close(cfg.sample_rate_hz / 1e6, h["f_s"])
    assert (cfg.n_tx, cfg.n_samples, cfg.n_loops) == (1, 112, 128)
    made_for = cfg.replace(slope_hz_per_s=15e12, n_samples=256, ramp_end_time_s=48.98e-6, tx_order=(0, 1),
                           n_loops=32, frame_period_s=0.033333)
    assert len(check_rospkg(made_for, h)) == 11


def test_rospkg_1443_mid_range(data_file):
    # Sampling quantities agree with the commands. The header's PRI (61.68 us) and its Doppler numbers are
    # those of 2 TX with idle 14 us (the commands have 3 TX, idle 7 us: 54.68 us): the variant reproduces
    # them, the commands give lambda / (4 x 3 x 54.68 us).
    path = data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg")
    cfg = _parse(path)
    h = header(path)
    velocity = ("PRI", "Max Doppler", "Doppler resolution")
    assert len(check_rospkg(cfg, h, skip=velocity)) == 8
    assert cfg.chirp_period_s == pytest.approx(54.68e-6) and cfg.n_tx == 3
    made_for = cfg.replace(idle_time_s=14e-6, tx_order=(0, 2))
    assert len(check_rospkg(made_for, h)) == 11


def test_visualizer_header_1843_long_range(data_file):
    # TI mmWave Demo Visualizer 3.2 header: what the user asked for, rounded as printed.
    cfg = _parse(data_file("cfg/ti_mmwave_rospkg/1843es1_long_range_3d.cfg"))
    lam0 = TI_C / cfg.start_frequency_hz
    assert close(cfg.range_resolution_m, "0.244")
    assert close(0.8 * cfg.max_range_m * TI_C / C, "50")  # "Maximum unambiguous Range(m):50" (80 %)
    assert close(lam0 / (4 * cfg.n_tx * cfg.chirp_period_s), "1")
    assert close(lam0 / (2 * cfg.n_loops * cfg.n_tx * cfg.chirp_period_s), "0.13")
    assert close(cfg.frame_period_s * 1e3, "100")
    assert cfg.n_tx == 3 and cfg.tx_order == (0, 2, 1)


_UNITS = {"GHz", "MHz", "MHz/us", "Msps", "us", "ms", "m", "m/s", "m/bin", "m/s/bin", "kmph", "KB", "-",
          "range", "bin"}


def sdk_header(path):
    """``{label without units: [printed values]}`` of TI's SDK 3.5 header table."""
    out = {}
    for line in path.read_text().splitlines():
        m = re.match(r"%\s*(.*?)\s+(-?\.?\d[\d.]*(?:\s+-?\.?\d[\d.]*)*)\s*$", line)
        if not m or not re.search(r"[A-Za-z]", m.group(1)):
            continue
        words = m.group(1).split()
        while words and words[-1] in _UNITS:
            words.pop()
        out[" ".join(words)] = m.group(2).split()
    return out


def _sdk_derived(cfg, fraction):
    lam0 = TI_C / cfg.start_frequency_hz
    k = TI_C / C
    v_max = lam0 / (4 * cfg.n_tx * cfg.chirp_period_s)
    return {
        "Carrier frequency": cfg.start_frequency_hz / 1e9,
        "Ramp Slope": cfg.slope_hz_per_s / 1e12,
        "Num ADC Samples": cfg.n_samples,
        "ADC Sampling Rate": cfg.sample_rate_hz / 1e6,
        "ADC Collection Time": cfg.sweep.sampling_time_s * 1e6,
        "Extra ramp time required (start time)": cfg.adc_start_time_s * 1e6,
        "Chirp time (end time - start time)": (cfg.ramp_end_time_s - cfg.adc_start_time_s) * 1e6,
        "Chirp duration (end time)": cfg.ramp_end_time_s * 1e6,
        "Sweep BW (useful)": cfg.bandwidth_hz / 1e6,
        "Total BW": cfg.sweep.ramp_bandwidth_hz / 1e6,
        f"Max beat freq ({fraction:.0%} of ADC sampling rate)": fraction * cfg.sample_rate_hz / 1e6,
        f"Max beat freq ({fraction:.0%} of ADC sampling rate)".replace("%", " %"): fraction * cfg.sample_rate_hz / 1e6,
        "Max distance (80%)": fraction * cfg.max_range_m * k,
        "Max dist": fraction * cfg.max_range_m * k,
        "Range resolution": cfg.range_resolution_m * k,
        "Range resolution (meter per 1D-FFT bin)": cfg.range_bin_m() * k,
        "Inter-chirp duration": cfg.idle_time_s * 1e6,
        "Inter-chirp duration (idle time)": cfg.idle_time_s * 1e6,
        "Number of chirp intervals in frame": cfg.chirps_per_frame,
        "Number of TX (TDM MIMO)": cfg.n_tx,
        "Number of RX channels": cfg.n_rx,
        "Max umambiguous relative velocity": 3.6 * v_max,
        "Velocity Maximum": v_max,
        "Extended Maximum Velocity": cfg.n_tx * v_max,
        "Velocity resolution": cfg.velocity_bin_mps() * (lam0 / cfg.wavelength_m),
        "Velocity resolution (m/s per 2D-FFT bin)": cfg.velocity_bin_mps() * (lam0 / cfg.wavelength_m),
        "Frame time (total)": cfg.active_frame_time_s * 1e3,
        "Frame time (active)": cfg.sweep.ramp_frame_time_s * 1e3,
        "Frame time (active time)": cfg.active_frame_time_s * 1e3,
        "Range FFT size": cfg.adc.range_fft_size,
        "Doppler FFT size": cfg.tdm.doppler_fft_size,
    }


def _compare_sdk(cfgs, table):
    """Compare each column of an SDK header table with one config; return the labels compared."""
    compared = set()
    fraction = 0.9 if any("90 %" in key for key in table) else 0.8
    for column, cfg in enumerate(cfgs):
        for key, value in _sdk_derived(cfg, fraction).items():
            if key in table:
                printed = table[key][column]
                assert close(value, printed), f"{key} [{column}]: derived {value!r}, header {printed}"
                compared.add(key)
    return compared


SDK_PLAIN = [
    "xwr16xx_profile_2d.cfg",
    "xwr16xx_profile_2d_srr.cfg",
    "xwr16xx_profile_calibration.cfg",
    "xwr16xx_profile_heat_map.cfg",
    "xwr18xx_profile_2d.cfg",
    "xwr18xx_profile_3d.cfg",
]


@pytest.mark.parametrize("name", SDK_PLAIN)
def test_sdk35_headers(data_file, name):
    path = data_file(f"cfg/ti_sdk_3_5/{name}")
    cfg = _parse(path)
    compared = _compare_sdk([cfg], sdk_header(path))
    assert len(compared) >= 25, sorted(set(sdk_header(path)) - compared)


@pytest.mark.parametrize("name", ["xwr64xx_profile_3d.cfg", "xwr68xx_profile_3d.cfg"])
def test_sdk35_60ghz_3d_headers_describe_the_2tx_profile(data_file, name):
    # The header says 2 TX and 64 chirp intervals; the commands chirp TX1, TX3, TX2 (96 intervals).
    # The header is that of the 2-TX (TX1, TX3) variant, which reproduces every number.
    path = data_file(f"cfg/ti_sdk_3_5/{name}")
    cfg = _parse(path)
    assert cfg.n_tx == 3 and cfg.chirps_per_frame == 96
    compared = _compare_sdk([cfg.replace(tx_order=(0, 2))], sdk_header(path))
    assert len(compared) >= 25, sorted(set(sdk_header(path)) - compared)


def test_sdk35_advanced_subframe_header(data_file):
    path = data_file("cfg/ti_sdk_3_5/xwr16xx_profile_advanced_subframe.cfg")
    cfg = _parse(path)
    assert cfg.is_advanced and len(cfg.subframes) == 4
    compared = _compare_sdk([cfg.subframe(k) for k in range(4)], sdk_header(path))
    assert len(compared) >= 22, sorted(set(sdk_header(path)) - compared)
