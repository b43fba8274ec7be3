"""``fmcw live --replay SIMDIR --cfg OTHER.cfg``: a profile that contradicts the captures' own is refused, as
``fmcw process`` refuses it (issue 23), unless ``--cfg-overrides-sidecar``."""

import pytest

from fmcw.config import RadarConfig
from fmcw.errors import CaptureError
from fmcw.simulate import run_simulation
from live.sources import ReplaySource


def test_replay_of_a_simulate_folder_refuses_a_contradicting_cfg(tmp_path, small_cfg):
    run_simulation(small_cfg, "point", 2, 0, tmp_path / "sim", points=["2.0,0.5,10"], clutter=False)
    other = tmp_path / "other.cfg"
    RadarConfig.default().replace(n_loops=8, n_samples=64).write(other)
    with pytest.raises(CaptureError, match="contradicts the capture's own") as err:
        ReplaySource(tmp_path / "sim", cfg=other)
    assert str(other) in str(err.value) and "--cfg-overrides-sidecar" in str(err.value)
    assert ReplaySource(tmp_path / "sim", cfg=other, cfg_overrides_sidecar=True).cfg.n_loops == 8
    same = tmp_path / "same.cfg"
    small_cfg.write(same)
    assert ReplaySource(tmp_path / "sim", cfg=same).cfg == small_cfg
    assert ReplaySource(tmp_path / "sim").cfg == small_cfg


def test_a_stopped_replay_closes_its_captures(tmp_path, small_cfg):
    run_simulation(small_cfg, "point", 2, 0, tmp_path / "sim", points=["2.0,0.5,10"], clutter=False)
    with ReplaySource(tmp_path / "sim") as src:
        caps = {id(obj): obj for s in src._streams.values() for kind, _k, _t, obj in s if kind == "adc"}
        assert len(caps) == 2 and all(cap[0].shape for cap in caps.values())  # both radars' captures, readable
    for cap in caps.values():
        with pytest.raises(CaptureError, match="the capture is closed"):
            cap[0]  # closed with the source
