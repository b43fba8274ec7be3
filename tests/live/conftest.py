"""Shared fixtures of the live tests: tiny untrained two-radar mm-Pose and temporal checkpoints, a small profile."""

import shutil
import tempfile

import numpy as np
import pytest


def make_tiny_model(seed: int = 0, temporal: bool = False, newest_features: int = 0):
    """Untrained two-radar image model (mm-Pose, or with ``temporal`` a window-3 temporal model, with a
    newest-frame path of ``newest_features`` units)."""
    import torch

    from pose.checkpoint import PoseModel
    from pose.encode import ImageEncoder
    from pose.model import MmPoseConfig, MmPoseNet, TemporalConfig, TemporalNet

    torch.manual_seed(seed)
    if temporal:
        net = TemporalNet(TemporalConfig(window=3, conv_channels=(4, 8), frame_features=16, temporal_hidden=16,
                                         hidden=(16,), newest_features=newest_features)).eval()
    else:
        net = MmPoseNet(MmPoseConfig(conv_channels=(4, 4, 8), hidden=(64, 32, 16))).eval()
    # a standing person 3 m in front of the radars: outputs land near it whatever the input
    mean = np.zeros((25, 3), np.float32)
    mean[:, 1] = 3.0
    mean[:, 2] = np.linspace(0.1, 1.7, 25)
    net.set_target_stats(torch.from_numpy(mean.reshape(-1)), torch.full((75,), 0.3))
    enc = ImageEncoder(bounds={"depth_m": (0.0, 6.0), "lateral_m": (-3.0, 3.0), "elevation_m": (-1.0, 3.0),
                               "power_xy_db": (0.0, 80.0), "power_xz_db": (0.0, 80.0)})
    return PoseModel(net, enc, mean, info={"two_radar": True})


@pytest.fixture(scope="session")
def tiny_model_path(tmp_path_factory):
    from pose.checkpoint import save_checkpoint

    path = tmp_path_factory.mktemp("live_model") / "tiny.pt"
    save_checkpoint(path, make_tiny_model())
    return path


@pytest.fixture(scope="session")
def temporal():
    return make_tiny_model(temporal=True)


@pytest.fixture(scope="session")
def temporal_newest():
    return make_tiny_model(temporal=True, newest_features=8)


@pytest.fixture(scope="session")
def temporal_path(tmp_path_factory, temporal):
    from pose.checkpoint import save_checkpoint

    path = tmp_path_factory.mktemp("live_temporal") / "temporal.pt"
    save_checkpoint(path, temporal)
    return path


@pytest.fixture(scope="session")
def small_cfg():
    from fmcw.config import RadarConfig

    return RadarConfig.default().replace(n_loops=32, n_samples=64)


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
CHROMEDRIVER = shutil.which("chromedriver")


@pytest.fixture
def open_page():
    """``open_page(url) -> selenium driver``: headless Chromium at ``url`` (a profile of its own, no network
    services); every driver opened is quit and its profile removed when the test ends. Skips without
    Chromium and its driver (the OS packages) or selenium."""
    if CHROMIUM is None or CHROMEDRIVER is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium chromium-driver)")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (pip install .[live])")
    from selenium.webdriver.chrome.service import Service

    opened = []

    def _open(url):
        profile = tempfile.mkdtemp(prefix="live-chromium-")
        opened.append((None, profile))
        opts = webdriver.ChromeOptions()
        opts.binary_location = CHROMIUM
        for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                     "--disable-background-networking", "--disable-component-update", "--disable-sync",
                     f"--user-data-dir={profile}", "--window-size=1400,900"):
            opts.add_argument(flag)
        driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=opts)
        opened[-1] = (driver, profile)
        driver.set_page_load_timeout(30)
        driver.get(url)
        return driver

    try:
        yield _open
    finally:
        for driver, profile in opened:
            if driver is not None:
                driver.quit()
            shutil.rmtree(profile, ignore_errors=True)
