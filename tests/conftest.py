"""Shared fixtures.

Real recordings are found through the ``FMCW_DATA`` environment variable
(``make test`` points it at ``../shared/data``); tests that need a file that
is absent skip with the reason.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: The chirp profile of ``raw/xwr16xx_2tx4rx_128s_255loops.bin`` (see ../shared/data/README.md: the publishing
#: repository's Radar_data_Processing.m): 77 GHz, 21.002 MHz/us, 128 complex samples at 4 Msps, TX1/TX2 in TDM,
#: 4 RX, 255 loops, about 60 us per chirp; mmWave Studio writes I before Q (SampleSwap 0), as
#: tests/fmcw/test_capture_real.py checks from the spectrum. The frame period is not published (100 ms here).
#: The processing lines are for the chain: no clutter removal (the reflectors are static), cfarFovCfg 1-28 m.
RAW_XWR16XX_CFG = """\
sensorStop
flushCfg
dfeDataOutputMode 1
channelCfg 15 3 0
adcCfg 2 1
adcbufCfg -1 0 0 1 1
profileCfg 0 77 10 6 50 0 0 21.002 1 128 4000 0 0 30
chirpCfg 0 0 0 0 0 0 0 1
chirpCfg 1 1 0 0 0 0 0 2
frameCfg 0 1 255 0 100 1 0
cfarCfg -1 0 2 8 4 3 0 10.0 1
cfarCfg -1 1 0 8 4 4 1 15.0 1
multiObjBeamForming -1 1 0.5
clutterRemoval -1 0
calibDcRangeSig -1 0 -5 8 256
extendedMaxVelocity -1 0
compRangeBiasAndRxChanPhase 0.0 1 0 1 0 1 0 1 0 1 0 1 0 1 0 1 0
aoaFovCfg -1 -90 90 -90 90
cfarFovCfg -1 0 1.0 28.0
cfarFovCfg -1 1 -16 16
sensorStart
"""


@pytest.fixture(scope="session")
def raw_capture_cfg():
    """The :class:`fmcw.config.RadarConfig` of the real raw xWR16xx capture (``RAW_XWR16XX_CFG``)."""
    from fmcw.config import RadarConfig

    return RadarConfig.from_text(RAW_XWR16XX_CFG, source="<raw xwr16xx capture profile>", device="xwr16xx")


def _data_root():
    root = os.environ.get("FMCW_DATA")
    return Path(root) if root else None


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The folder of real recordings; skips when ``FMCW_DATA`` is unset or missing."""
    root = _data_root()
    if root is None:
        pytest.skip("FMCW_DATA is not set: real recordings unavailable")
    if not root.is_dir():
        pytest.skip(f"FMCW_DATA={root} is not a folder: real recordings unavailable")
    return root


@pytest.fixture(scope="session")
def data_file(data_dir):
    """``data_file("raw/x.bin")`` -> Path, skipping when that file is absent."""

    def get(relative: str) -> Path:
        path = data_dir / relative
        if not path.exists():
            pytest.skip(f"{path} is absent: real recording unavailable")
        return path

    return get
