"""The live page in a real browser: headless Chromium (OS package) driven by selenium.

An emulated two-radar session (simulator -> chain -> tiny CNN) is served;
the page must connect, draw frames, and show on a screenshot the R-1/R-2
point colours and the skeleton's colour.
"""

import io
import time

import numpy as np


def _colour_count(img, rgb, tol=40):
    d = np.abs(img[..., :3].astype(int) - np.array(rgb)).max(axis=-1)
    return int((d <= tol).sum())


def test_page_draws_points_and_skeleton(small_cfg, tiny_model_path, open_page):
    from matplotlib.image import imread

    from live.cli import _message, page_setup
    from live.inference import build_backend
    from live.pipeline import LiveSession
    from live.sources import SimSource
    from live.web import LiveServer
    from pose.checkpoint import load_checkpoint

    model = load_checkpoint(tiny_model_path)
    src = SimSource(small_cfg, n_frames=4, n_scatterers=120, seed=2, speed=1.0)
    session = LiveSession(src, model, build_backend("eager", model.net, model.encoder.input_shape))
    server = LiveServer("127.0.0.1", 0, setup=page_setup(src), metrics=session.metrics).start()
    session.on_output = lambda sk: server.publish(_message(session, sk, True))
    try:
        session.start()
        driver = open_page(server.url)
        t_end = time.monotonic() + 60
        while time.monotonic() < t_end and (driver.execute_script("return window.liveFrames") or 0) < 5:
            time.sleep(0.2)
        assert driver.execute_script("return window.liveFrames") >= 5, "the page drew no frames"
        assert "connected" in driver.find_element("id", "status").text
        assert "chain_r1" in driver.find_element("id", "stats").text
        img = imread(io.BytesIO(driver.get_screenshot_as_png()))
        img = (img * 255).astype(np.uint8) if img.dtype != np.uint8 else img
        assert _colour_count(img, (0, 255, 0)) > 50, "no skeleton drawn"
        assert _colour_count(img, (51, 153, 255)) + _colour_count(img, (255, 153, 0)) > 20, "no points drawn"
        assert server.sent >= 5
    finally:
        session.stop()
        server.stop()
