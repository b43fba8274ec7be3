"""fmcw.config: the packaged profile, real profiles, TI's header numbers, round trips."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from fmcw.boards import SPEED_OF_LIGHT_MPS
from fmcw.config import ConfigWarning, RadarConfig, load_config
from fmcw.errors import ConfigError

C = SPEED_OF_LIGHT_MPS
#: TI's SDK profile headers and its visualizer compute with c = 3e8 m/s
TI_C = 3e8


def _parse_quiet(path, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConfigWarning)
        return RadarConfig.from_file(path, **kwargs)


def close(actual, printed, slack=0.0):
    """``actual`` rounds to ``printed`` (a string as TI wrote it), within half a last digit."""
    decimals = len(printed.split(".")[1]) if "." in printed else 0
    tol = 0.5 * 10.0 ** -decimals * (1 + 1e-6) + slack
    return abs(actual - float(printed)) <= tol


def _all_profiles(data_dir):
    paths = sorted((data_dir / "cfg").rglob("*.cfg")) + sorted((data_dir / "pcap").glob("*.cfg"))
    if not paths:
        pytest.skip(f"no .cfg files under {data_dir}")
    return paths


# ----------------------------------------------------------------- default


def test_default_is_the_mmpose_profile():
    cfg = RadarConfig.default()
    assert cfg.device == "xwr16xx"
    assert cfg.warnings == []
    assert (cfg.n_tx, cfg.n_rx, cfg.n_virtual) == (2, 4, 8)
    assert cfg.tx_order == (0, 1) and cfg.rx_channels == (0, 1, 2, 3)
    assert (cfg.n_loops, cfg.n_samples, cfg.chirps_per_frame) == (128, 128, 256)
    # the numbers: 3.07 GHz around 79 GHz, 92 us, 4.9 cm, 6.2 m, +-5.2 m/s, 20 fps
    assert round(cfg.bandwidth_hz / 1e9, 2) == 3.07
    assert round(cfg.center_frequency_hz / 1e9) == 79
    assert cfg.chirp_period_s == pytest.approx(92e-6, rel=1e-12)
    assert round(cfg.range_resolution_m * 100, 1) == 4.9
    assert round(cfg.max_range_m, 1) == 6.2
    assert round(cfg.max_velocity_mps, 1) == 5.2
    assert cfg.frame_period_s == pytest.approx(0.05) and round(cfg.tdm.frame_rate_hz) == 20
    # exact formulas
    b = 60.012e12 * 128 / 2.5e6
    fc = 77e9 + 60.012e12 * (7e-6 + 64 / 2.5e6)
    assert cfg.bandwidth_hz == pytest.approx(b, rel=1e-12)
    assert cfg.center_frequency_hz == pytest.approx(fc, rel=1e-12)
    assert cfg.wavelength_m == pytest.approx(C / fc, rel=1e-12)
    assert cfg.range_resolution_m == pytest.approx(C / (2 * b), rel=1e-12)
    assert cfg.max_range_m == pytest.approx(2.5e6 * C / (2 * 60.012e12), rel=1e-12)
    assert cfg.max_velocity_mps == pytest.approx(C / fc / (4 * 2 * 92e-6), rel=1e-12)
    assert cfg.velocity_resolution_mps == pytest.approx(C / fc / (2 * 128 * 2 * 92e-6), rel=1e-12)
    assert cfg.active_frame_time_s == pytest.approx(256 * 92e-6, rel=1e-12)
    assert cfg.duty_cycle == pytest.approx(256 * 92e-6 / 0.05, rel=1e-12)
    assert cfg.frame_bytes == 128 * 2 * 4 * 128 * 4
    assert cfg.complex_adc and cfg.iq_swap and cfg.adc_bits == 16 and cfg.rx_gain_db == 30
    assert cfg.start_frequency_hz == 77e9 and cfg.sample_rate_hz == 2.5e6
    assert cfg.idle_time_s == 30e-6 and cfg.adc_start_time_s == 7e-6 and cfg.ramp_end_time_s == 62e-6
    assert cfg.profile.tx_start_time_s == 1e-6 and cfg.n_frames == 0


def test_default_processing_settings():
    cfg = RadarConfig.default()
    r, d = cfg.processing.cfar_range, cfg.processing.cfar_doppler
    assert (r.direction, r.average_mode, r.window_cells, r.guard_cells, r.divide_shift, r.cyclic) == (
        "range", "CASO", 8, 4, 3, False)
    assert (d.direction, d.average_mode, d.window_cells, d.guard_cells, d.divide_shift, d.cyclic) == (
        "doppler", "CA", 4, 2, 3, True)
    assert r.threshold_db == d.threshold_db == 15.0 and r.dialect == "3.x"
    assert r.peak_grouping and d.peak_grouping
    assert cfg.processing.peak_grouping.range_enabled and cfg.processing.peak_grouping.doppler_enabled
    assert cfg.processing.multi_obj_beamforming.enabled and cfg.processing.multi_obj_beamforming.threshold == 0.5
    assert cfg.processing.clutter_removal is True and cfg.processing.extended_max_velocity is False
    dc = cfg.processing.calib_dc_range_sig
    assert dc.enabled is False and dc.negative_bin_index == -5
    assert cfg.processing.aoa_fov.min_azimuth_deg == -90 and cfg.processing.aoa_fov.max_elevation_deg == 90
    assert cfg.processing.cfar_fov_range_m == (0.25, 6.0)
    assert cfg.processing.cfar_fov_velocity_mps == (-5.15, 5.15)
    assert cfg.processing.range_bias_m == 0.0
    assert cfg.processing.rx_phase_comp.dtype == np.complex128 and cfg.processing.rx_phase_comp.shape == (8,)
    np.testing.assert_array_equal(cfg.processing.rx_phase_comp, np.ones(8))
    assert cfg.layout.lvds_stream == {"header": False, "data_format": 1, "software": False}


def test_load_config():
    default = RadarConfig.default()
    assert load_config(None) == default
    assert load_config(default) is default


def test_load_config_from_path(tmp_path):
    path = tmp_path / "p.cfg"
    RadarConfig.default().write(path)
    assert load_config(path) == RadarConfig.default()
    assert load_config(str(path)).source == str(path)


# -------------------------------------------------------- every real profile


def test_every_real_profile_parses_and_round_trips(data_dir):
    for path in _all_profiles(data_dir):
        cfg = _parse_quiet(path)
        text = cfg.to_text()
        again = RadarConfig.from_text(text, source="rewritten", warn=False)
        assert again == cfg, path
        assert hash(again) == hash(cfg)
        assert again.to_text(header=False) == cfg.to_text(header=False), path  # writing is idempotent
        assert cfg.summary()["n_rx"] is not None or cfg.is_advanced


def test_written_text_is_in_board_order(data_dir):
    for path in _all_profiles(data_dir):
        lines = [ln.split()[0] for ln in _parse_quiet(path).to_text().splitlines() if not ln.startswith("%")]
        assert lines[:2] == ["sensorStop", "flushCfg"], path
        assert lines[-1] == "sensorStart" and lines.count("sensorStart") == 1
        head = [n for n in lines if n in ("dfeDataOutputMode", "channelCfg", "adcCfg", "adcbufCfg")]
        assert head == ["dfeDataOutputMode", "channelCfg", "adcCfg", "adcbufCfg"], path
        last_profile = max(i for i, n in enumerate(lines) if n == "profileCfg")
        first_chirp = min(i for i, n in enumerate(lines) if n == "chirpCfg")
        last_chirp = max(i for i, n in enumerate(lines) if n == "chirpCfg")
        frame = [i for i, n in enumerate(lines) if n in ("frameCfg", "advFrameCfg")]
        assert lines.index("adcbufCfg") < last_profile < first_chirp <= last_chirp < frame[0], path


def test_dialects_of_real_profiles(data_dir, data_file):
    cfg = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1642es2_short_range.cfg"))
    assert cfg.sdk_dialect == "2.x"
    assert "cfarCfg -1 0 0 8 4 4 0 3072" in cfg.to_text()
    assert "peakGrouping -1 1 0 1 1 255" in cfg.to_text()
    cfg = _parse_quiet(data_file("cfg/ti_sdk_3_5/xwr16xx_profile_2d.cfg"))
    assert cfg.sdk_dialect == "3.x"
    assert "cfarCfg -1 1 0 8 4 4 1 15 1" in cfg.to_text()
    cfg = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg"))
    assert cfg.sdk_dialect == "1.x"
    assert "cfarCfg 0 2 8 4 4 0 4000" in cfg.to_text()
    assert "multiObjBeamForming 1 0.5" in cfg.to_text() and "clutterRemoval 0\n" in cfg.to_text()
    assert "adcbufCfg 0 1 0 1" in cfg.to_text()


def test_sdk2_cfar_threshold_converted_with_tis_formula(data_file):
    # TI mmWave SDK user guide: xWR16xx Tcli = 256 x numVirtualAntennas x TdB / 6 (Q8, summed over
    # virtual antennas); xWR14xx Tcli = 512 x TdB / 6 (Q9).
    cfg = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1642es2_short_range.cfg"))
    assert cfg.n_virtual == 8
    assert cfg.processing.cfar_range.threshold_raw == 3072
    assert cfg.processing.cfar_range.threshold_db == pytest.approx(6 * 3072 / (256 * 8))
    assert cfg.processing.cfar_range.dialect == "2.x"
    # peakGrouping -1 1 0 1 1 255: range off, Doppler on
    assert cfg.processing.cfar_range.peak_grouping is False and cfg.processing.cfar_doppler.peak_grouping is True
    pg = cfg.processing.peak_grouping
    assert (pg.scheme, pg.range_enabled, pg.doppler_enabled, pg.start_range_index, pg.end_range_index) == (
        1, False, True, 1, 255)
    long_range = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1642es2_long_range.cfg"))
    assert long_range.n_virtual == 4
    assert long_range.processing.cfar_doppler.threshold_db == pytest.approx(6 * 1200 / (256 * 4))
    xwr14 = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg"))
    assert xwr14.processing.threshold_family == "xwr14xx"
    assert xwr14.processing.cfar_range.threshold_db == pytest.approx(6 * 4000 / 512)
    assert xwr14.processing.cfar_doppler is None  # the SDK 1.x xWR14xx demo has CFAR along range only
    # a device given explicitly decides the formula
    as16 = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg"), device="xwr16xx")
    assert as16.processing.cfar_range.threshold_db == pytest.approx(6 * 4000 / (256 * 12))


def test_1443_profile_typo_read_like_the_firmware(data_file):
    path = data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg")
    with pytest.warns(ConfigWarning, match=r"txEnable = '4a' read as 4"):
        cfg = RadarConfig.from_file(path)
    assert any("'4a'" in w and "line 24" in w for w in cfg.warnings)
    assert cfg.chirps[1].tx_mask == 4
    assert cfg.tx_order == (0, 2, 1)  # TX1, TX3, TX2: TI's 1443 3-D order
    assert "chirpCfg 1 1 0 0 0 0 0 4\n" in cfg.to_text()
    with pytest.raises(ConfigError) as info:
        RadarConfig.from_file(path, strict=True)
    err = info.value
    assert (err.line, err.command, err.field) == (24, "chirpCfg", "txEnable")
    assert str(path) in str(err) and "[0, 7]" in str(err)


def test_1443_sdk1_adcbuf_form(data_file):
    cfg = _parse_quiet(data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg"))
    assert cfg.complex_adc and cfg.iq_swap  # adcbufCfg 0 1 0 1: complex, SampleSwap 1
    assert cfg.frame_bytes == 16 * 3 * 4 * 208 * 4
    assert cfg.processing.rx_phase_comp.shape == (12,)


def test_unknown_commands_kept_and_reported(data_file):
    path = data_file("cfg/mmpose_nlp/radar_0.cfg")
    with pytest.warns(ConfigWarning) as record:
        cfg = RadarConfig.from_file(path)
    assert any("unknown command 'trackingCfg'" in str(w.message) for w in record)
    assert all(w.filename == __file__ for w in record)  # reported at the caller
    names = [c.name for c in cfg.unknown_commands]
    assert names == ["staticBoundaryBox", "boundaryBox", "gatingParam", "stateParam", "allocationParam",
                     "maxAcceleration", "trackingCfg"]
    text = cfg.to_text()
    assert "trackingCfg 1 2 250 20 52 82 50 90\n" in text
    assert text.index("trackingCfg") < text.index("sensorStart")
    assert len([w for w in cfg.warnings if "unknown command" in w]) == 7
    assert cfg.processing.clutter_removal is True and cfg.processing.extended_max_velocity is True


def test_pcap_profile(data_file):
    cfg = _parse_quiet(data_file("pcap/xwr18xx_profile.cfg"))
    assert cfg.iq_swap is True  # SampleSwap = 1: Q before I, as the data README says
    assert cfg.tx_order == (0, 2)
    assert cfg.frame_bytes == 16 * 2 * 4 * 256 * 4
    # visualizer header: range resolution 0.044 m, radial velocity 1 m/s and 0.13 m/s resolution,
    # frame 100 ms (the visualizer computes at the start frequency with c = 3e8)
    assert close(cfg.range_resolution_m, "0.044")
    lam0 = TI_C / cfg.start_frequency_hz
    assert close(lam0 / (4 * cfg.n_tx * cfg.chirp_period_s), "1")
    assert close(lam0 / (2 * cfg.n_loops * cfg.n_tx * cfg.chirp_period_s), "0.13")
    assert close(cfg.frame_period_s * 1e3, "100")
    # "Maximum unambiguous Range(m):9.02" is the request typed into the visualizer; the profile it made
    # reaches 80 % x Fs c / (2 S) = 8.93 m (and its own cfarFovCfg says 8.92)
    assert 0.8 * cfg.max_range_m * TI_C / C == pytest.approx(9.02, rel=0.015)
