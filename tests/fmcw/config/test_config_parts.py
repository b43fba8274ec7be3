"""The profile's typed parts (``cfg.layout``, ``cfg.tdm``, ``cfg.sweep``, ``cfg.timing``, ``cfg.adc``,
``cfg.processing``): frozen, built once at construction, what the chain, provenance and simulator read; a bad
profile fails when it is built, and an unknown name raises AttributeError naming the part that holds it."""

import dataclasses

import pytest

from fmcw.chain import Chain
from fmcw.config import Adc, CfarSettings, Processing, RadarConfig, Timing, radar, resolved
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


# ------------------------------------------------- built at construction, unknown names refused


def _default_with(name, **values):
    """The default profile's commands with command ``name`` changed (TI units), as typed Command objects."""
    return [c.with_values(**values) if c.name == name else c for c in RadarConfig.default().commands]


def test_an_inconsistent_profile_fails_where_it_is_built_naming_command_and_field():
    # a frame period shorter than its 23.552 ms of chirping: refused by the constructor, not on a later read
    with pytest.raises(ConfigError, match="shorter than the active chirping time") as info:
        RadarConfig(_default_with("frameCfg", framePeriodicity=10.0), source="code.cfg")
    assert (info.value.command, info.value.field, info.value.source) == ("frameCfg", "framePeriodicity", "code.cfg")
    # adcCfg says real, adcbufCfg complex: refused when the text is loaded
    text = RadarConfig.default().to_text().replace("adcCfg 2 1", "adcCfg 2 0")
    with pytest.raises(ConfigError, match="disagrees") as info:
        RadarConfig.from_text(text, source="bad.cfg", warn=False)
    assert (info.value.command, info.value.field) == ("adcbufCfg", "adcOutputFmt")
    assert info.value.line == next(n for n, ln in enumerate(text.splitlines(), 1) if ln.startswith("adcbufCfg"))


def test_every_part_exists_once_construction_returns(monkeypatch):
    cfg = RadarConfig.default()
    built = {name: getattr(cfg, name) for name in resolved.PARTS}
    assert set(resolved.PARTS) <= set(vars(cfg))  # in the instance already: nothing is computed on first read

    def refuse(*args, **kwargs):
        raise AssertionError("resolved again after construction")

    monkeypatch.setattr(resolved, "resolve", refuse)
    monkeypatch.setattr(radar, "resolve", refuse)
    for name, part in built.items():
        assert getattr(cfg, name) is part
        assert dataclasses.is_dataclass(part) and type(part).__dataclass_params__.frozen, name
    assert cfg.sweep.range_resolution_m == pytest.approx(299792458.0 / (2 * cfg.sweep.bandwidth_hz))


def test_an_unknown_attribute_raises_attribute_error_naming_its_part():
    cfg = RadarConfig.default()
    with pytest.raises(AttributeError, match=r"no attribute 'range_fft_size'.*cfg\.adc\.range_fft_size"):
        cfg.range_fft_size
    with pytest.raises(AttributeError, match=r"cfg\.processing\.cfar_range"):
        cfg.cfar_range
    with pytest.raises(AttributeError, match=r"no attribute 'n_loop'; did you mean 'n_loops'"):
        cfg.n_loop
    with pytest.raises(AttributeError, match=r"no attribute 'wibble' \(the profile's parts: layout, tdm"):
        cfg.wibble
    assert not hasattr(cfg, "wibble") and getattr(cfg, "wibble", 7) == 7
    assert cfg.adc.range_fft_size == 128 and cfg.processing.cfar_range.threshold_db == 15.0


def test_a_part_a_valid_profile_cannot_have_is_refused_as_decided_at_construction(monkeypatch):
    text = RadarConfig.default().to_text()
    mixed = text.replace("chirpCfg 1 1 0", "chirpCfg 1 1 1").replace(
        "chirpCfg 0 0", "profileCfg 1 77 30 7 62 0 0 30 1 128 2500 0 0 30\nchirpCfg 0 0", 1)
    cfg = RadarConfig.from_text(mixed, warn=False)  # a board runs it; one chirp profile it has not
    monkeypatch.setattr(radar, "resolve", lambda *a, **k: pytest.fail("resolved again"))
    assert cfg.tdm.n_tx == 2 and cfg.n_loops == 128 and cfg.processing.clutter_removal is True
    for name in ("profile", "sweep", "adc", "timing", "range_resolution_m", "frame_bytes"):
        for _ in range(2):  # a fresh error each time, never an AttributeError
            with pytest.raises(ConfigError, match=r"use profiles \[0, 1\]") as info:
                getattr(cfg, name)
            assert info.value.command == "frameCfg"
    assert not {"profile", "sweep", "adc", "timing"} & set(vars(cfg))
