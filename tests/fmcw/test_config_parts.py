"""``cfg.processing``: the processing commands as one frozen, typed part that the chain and provenance read."""

import dataclasses

import pytest

from fmcw.chain import Chain
from fmcw.config import CfarSettings, Processing, RadarConfig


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
