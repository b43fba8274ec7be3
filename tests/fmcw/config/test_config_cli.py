"""``fmcw config show/write`` and RadarConfig variants (replace, equality)."""

from __future__ import annotations

import json
import warnings

import pytest

from fmcw.cli import main
from fmcw.config import ConfigWarning, RadarConfig
from fmcw.errors import ConfigError

JSON_KEYS = {
    "n_tx", "n_rx", "n_virtual", "n_loops", "n_samples", "chirps_per_frame", "bandwidth_hz", "center_frequency_hz",
    "wavelength_m", "range_resolution_m", "max_range_m", "chirp_period_s", "max_velocity_mps",
    "velocity_resolution_mps", "frame_period_s", "frame_bytes", "iq_swap",
}


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_show_default_table(capsys):
    code, out, err = run(capsys, "config", "show")
    assert code == 0
    assert "mmpose_awr1642.cfg" in out
    assert "range resolution" in out and "0.0488 m" in out
    assert "chirp period               92 us" in out
    assert "bytes per frame (DCA1000)  524288 B" in out


def test_show_json(capsys, tmp_path):
    path = tmp_path / "p.cfg"
    RadarConfig.default().write(path)
    code, out, _ = run(capsys, "config", "show", str(path), "--json")
    assert code == 0
    data = json.loads(out)
    assert JSON_KEYS <= set(data)
    cfg = RadarConfig.default()
    for key in JSON_KEYS:
        assert data[key] == pytest.approx(getattr(cfg, key)), key
    assert data["iq_swap"] is True and data["tx_order"] == [0, 1]


def test_show_every_real_file(capsys, data_dir):
    paths = sorted((data_dir / "cfg").rglob("*.cfg")) + sorted((data_dir / "pcap").glob("*.cfg"))
    for path in paths:
        code, out, _ = run(capsys, "config", "show", str(path), "--json", "--compact")
        assert code == 0, path
        data = json.loads(out)
        if data["advanced_frame"]:
            assert all(JSON_KEYS <= set(s) for s in data["subframes"])
        else:
            assert all(data[k] is not None for k in JSON_KEYS), path
        code, out, _ = run(capsys, "config", "show", str(path))
        assert code == 0 and "range resolution" in out


def test_show_invalid_file_exits_2(capsys, tmp_path):
    path = tmp_path / "bad.cfg"
    path.write_text(RadarConfig.default().to_text().replace("frameCfg 0 1 128 0 50", "frameCfg 0 1 128 0 5"))
    code, out, err = run(capsys, "config", "show", str(path))
    assert code == 2 and out == ""
    assert "bad.cfg" in err and "framePeriodicity" in err and "shorter than the active chirping time" in err
    code, _, err = run(capsys, "config", "show", str(tmp_path / "missing.cfg"), "--json")
    assert code == 2 and "missing.cfg: no such file" in err and "Traceback" not in err


def test_show_device_and_strict(capsys, data_file):
    path = data_file("cfg/ti_mmwave_rospkg/1443es1_mid_range_3d.cfg")
    code, out, err = run(capsys, "config", "show", str(path))
    assert code == 0 and "'4a' read as 4" in err
    code, _, err = run(capsys, "config", "show", str(path), "--strict")
    assert code == 2 and "chirpCfg.txEnable" in err
    path = data_file("cfg/ti_sdk_3_5/xwr18xx_profile_2d.cfg")
    code, _, err = run(capsys, "config", "show", str(path), "--device", "xwr16xx")
    assert code == 2 and "digOutSampleRate = 7200 ksps is beyond the device" in err


def test_write_round_trip(capsys, tmp_path, data_file):
    src = data_file("cfg/ti_mmwave_rospkg/1642es2_short_range.cfg")
    out_path = tmp_path / "out.cfg"
    code, _, _ = run(capsys, "config", "write", str(src), "-o", str(out_path))
    assert code == 0
    assert RadarConfig.from_file(out_path) == RadarConfig.from_file(src)
    code, out, _ = run(capsys, "config", "write", "--no-header", "--no-start")
    assert code == 0 and out.startswith("sensorStop\nflushCfg\ndfeDataOutputMode 1\nchannelCfg 15 3 0\n")
    assert "sensorStart" not in out


# ------------------------------------------------------------------ variants


def test_replace():
    cfg = RadarConfig.default()
    small = cfg.replace(n_loops=16, n_samples=64, frame_period_s=0.01)
    assert (small.n_loops, small.n_samples, small.frame_period_s) == (16, 64, 0.01)
    assert small.frame_bytes == 16 * 2 * 4 * 64 * 4
    assert small.slope_hz_per_s == cfg.slope_hz_per_s and small.device == "xwr16xx"
    assert small != cfg and RadarConfig.from_text(small.to_text()) == small
    one = cfg.replace(tx_order=(1,))
    assert one.tx_order == (1,) and one.n_virtual == 4 and one.layout.tx_enabled == (1,)
    three = cfg.replace(tx_order=(0, 1, 0))
    assert three.tx_order == (0, 1, 0) and three.chirps_per_frame == 384
    swapped = cfg.replace(iq_swap=False, rx_channels=(0, 1), rx_gain_db=36)
    assert swapped.iq_swap is False and swapped.n_rx == 2 and swapped.rx_gain_db == 36
    timing = cfg.replace(idle_time_s=10e-6, ramp_end_time_s=60e-6, sample_rate_hz=3e6, adc_start_time_s=5e-6,
                         slope_hz_per_s=50e12, start_frequency_hz=77.5e9, n_frames=10)
    assert timing.chirp_period_s == pytest.approx(70e-6) and timing.sample_rate_hz == 3e6
    assert timing.n_frames == 10 and timing.start_frequency_hz == pytest.approx(77.5e9)


def test_replace_validates():
    cfg = RadarConfig.default()
    with pytest.raises(ConfigError, match="ADC window ends after the ramp"):
        cfg.replace(n_samples=256)
    with pytest.raises(ConfigError, match="beyond the device"):
        cfg.replace(sample_rate_hz=10e6)
    with pytest.raises(ConfigError, match="whole number of ksps"):
        cfg.replace(sample_rate_hz=2.5005e6)
    with pytest.raises(ConfigError, match="unknown keywords"):
        cfg.replace(n_chirps=3)
    with pytest.raises(ConfigError, match="tx_order"):
        cfg.replace(tx_order=(3,))
    assert cfg.replace(sample_rate_hz=9e6, device=None).sample_rate_hz == 9e6


def test_equality_is_meaningful():
    a = RadarConfig.default()
    lines = a.to_text().splitlines()
    # moving commands between groups does not change the config
    moved = [ln for ln in lines if not ln.startswith("channelCfg")]
    moved.insert(len(moved) - 1, "channelCfg 15 3 0")
    assert RadarConfig.from_text("\n".join(moved)) == a
    # a different value does
    assert RadarConfig.from_text(a.to_text().replace("clutterRemoval -1 1", "clutterRemoval -1 0")) != a
    # comments, spacing and number spelling do not
    spelled = a.to_text().replace("60.012", "60.0120").replace("cfarCfg -1 0 2 8 4 3 0 15 1",
                                                                "cfarCfg  -1 0 2 8 4 3 0 15.0 1  % x"[:-4])
    assert RadarConfig.from_text("% hello\n" + spelled) == a
    assert a != "not a config"
    assert len({a, RadarConfig.default()}) == 1


def test_unknown_command_round_trip_and_warning():
    text = RadarConfig.default().to_text().replace("sensorStart", "myVendorCmd 1 two 3.0\nsensorStart")
    with pytest.warns(ConfigWarning, match="unknown command 'myVendorCmd'"):
        cfg = RadarConfig.from_text(text)
    assert "myVendorCmd 1 two 3.0\nsensorStart" in cfg.to_text()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = RadarConfig.from_text(cfg.to_text(), warn=False)
    assert again == cfg and again != RadarConfig.default()
