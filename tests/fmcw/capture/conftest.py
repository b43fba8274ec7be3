"""Fixtures of the capture tests."""

import pytest

from fmcw.config import RadarConfig


@pytest.fixture(scope="module")
def small_cfg(tmp_path_factory):
    """``(path, RadarConfig)`` of a small profile file: 8 loops, TX1/TX2, 4 RX, 64 samples, I first."""
    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64, iq_swap=False)
    path = tmp_path_factory.mktemp("cfg") / "small.cfg"
    path.write_text(cfg.to_text())
    return path, RadarConfig.from_file(path)
