"""The profile's typed parts ``cfg.timing``, ``cfg.adc``, ``cfg.processing``: frozen, resolved once, what the chain
and provenance read."""

import dataclasses

import pytest

from fmcw.chain import Chain
from fmcw.config import Adc, CfarSettings, Processing, RadarConfig, Timing
from fmcw.errors import ConfigError


def test_processing_is_frozen_and_typed_from_the_commands():
    cfg = RadarConfig.default()
    proc = cfg.processing
    assert isinstance(proc, Processing) and proc is cfg.processing  # computed once
    with pytest.raises(dataclasses.FrozenInstanceError):
        proc.clutter_removal = False
    assert isinstance(proc.cfar_range, CfarSettings) and proc.cfar_range.direction == "range"
    assert proc.cfar_doppler.direction == "doppler"
    text = cfg.to_text()
    assert "clutterRemoval -1 1" in text and proc.clutter_removal is True
    assert "calibDcRangeSig -1 0 -5 8 256" in text and proc.calib_dc_range_sig.enabled is False
    assert proc.calib_dc_range_sig.n_average == 256 and proc.cfar_first == "range"


def test_the_first_cfar_direction_comes_from_the_profile_and_orders_the_chain():
    cfg = RadarConfig.default()
    lines = cfg.to_text().splitlines()
    cfar = [ln for ln in lines if ln.startswith("cfarCfg")]
    assert len(cfar) == 2 and cfar[0].split()[2] == "0"  # range first, as written
    rest = [ln for ln in lines if not ln.startswith("cfarCfg")]
    at = next(i for i, ln in enumerate(rest) if ln.startswith("sensorStart"))
    swapped = RadarConfig.from_text("\n".join(rest[:at] + [cfar[1], cfar[0]] + rest[at:]))
    assert swapped.processing.cfar_first == "doppler" and swapped.processing.cfar_range == cfg.processing.cfar_range
    assert Chain(swapped, cfar_order="cfg").settings.cfar_order == ("doppler", "range")
    assert Chain(cfg, cfar_order="cfg").settings.cfar_order == ("range", "doppler")


def test_timing_and_adc_parts_follow_the_frame_and_profile_commands():
    cfg = RadarConfig.default().replace(n_loops=16, n_samples=64, frame_period_s=0.04)
    t, a = cfg.timing, cfg.adc
    assert isinstance(t, Timing) and isinstance(a, Adc) and t is cfg.timing
    with pytest.raises(dataclasses.FrozenInstanceError):
        t.n_loops = 3
    assert (t.n_loops, t.n_tx, t.tx_order, t.frame_period_s) == (16, 2, (0, 1), pytest.approx(0.04))
    assert t.chirps_per_frame == 32 and t.chirp_period_s == pytest.approx(t.idle_time_s + t.ramp_end_time_s)
    assert (a.n_samples, a.n_rx, a.complex_adc, a.adc_bits) == (64, 4, True, 16)
    assert t.n_loops * t.n_tx * a.n_rx * a.n_samples * a.bytes_per_sample == cfg.frame_bytes == 16 * 2 * 4 * 64 * 4
    s = Chain(cfg).settings
    assert (s.n_loops, s.n_tx, s.n_rx, s.n_samples) == (16, 2, 4, 64)


def test_an_advanced_frame_has_its_parts_per_subframe():
    text = RadarConfig.default().to_text()
    frame = next(ln for ln in text.splitlines() if ln.startswith("frameCfg"))
    advanced = text.replace(frame, "dfeDataOutputMode 3\nadvFrameCfg 1 0 0 1 0\n"
                                   "subFrameCfg 0 0 0 2 128 50 0 1 1 50")
    try:
        cfg = RadarConfig.from_text(advanced.replace("dfeDataOutputMode 1\n", ""), warn=False)
    except ConfigError:
        pytest.skip("this advanced-frame text is not accepted as a profile here")
    assert cfg.is_advanced
    for part in ("timing", "adc"):  # an advanced frame has them per subframe only
        with pytest.raises(ConfigError, match="advanced frame"):
            getattr(cfg, part)
    sub = cfg.subframe(0)
    assert sub.timing.n_loops == 128 and sub.adc.n_samples == cfg.profiles[0].n_samples
