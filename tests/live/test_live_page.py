"""The live page says what it shows (issue 23), checked in headless Chromium on the text it draws, not only
on coloured pixels: grid numbers, range-Doppler axes and colour scale, R-1/R-2 labels that do not overlap,
the simulator's true skeleton, and a "waiting for frames" note before the first frame."""

import io
import time

import numpy as np
import pytest

def _texts(driver, canvas):
    return driver.execute_script(f"return window.liveText[{canvas!r}] || []")


def _overlap(a, b):
    return a["x"] < b["x"] + b["w"] and b["x"] < a["x"] + a["w"] and a["y"] < b["y"] + b["h"] and \
        b["y"] < a["y"] + a["h"]


def _numbers(items):
    out = []
    for t in items:
        try:
            out.append(float(t["text"]))
        except ValueError:
            pass
    return out


@pytest.fixture
def page(small_cfg, tiny_model_path, open_page):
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
        yield open_page(server.url), session, src
    finally:
        session.stop()
        server.stop()


def _wait(driver, script, timeout_s=60):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if driver.execute_script(script):
            return True
        time.sleep(0.2)
    return False


def test_the_page_labels_what_it_draws(page, tmp_path):
    from matplotlib.image import imread

    driver, session, src = page
    # before the first frame: the note, on the canvases and beside the title, and the grids already numbered
    assert _wait(driver, "return (window.liveText.top || []).length > 0", 30)
    assert "waiting for frames" in driver.find_element("id", "note").text
    for canvas in ("top", "side", "rd"):
        assert any("waiting for frames" in t["text"] for t in _texts(driver, canvas)), canvas
    session.start()
    assert _wait(driver, "return window.liveFrames >= 5"), "the page drew no frames"
    assert "waiting" not in driver.find_element("id", "note").text
    # one snapshot of what was drawn with which message (frames keep arriving between script calls)
    snap = driver.execute_script("return {msg: window.liveLast, text: window.liveText, "
                                 "stats: document.getElementById('stats').textContent}")
    # grid numbers: every metre of the extent, on both axes of both views
    setup_extent = driver.execute_script("return setup.extent_m")
    for canvas, (h, v) in (("top", ("x", "y")), ("side", ("y", "z"))):
        items = snap["text"][canvas]
        got = set(_numbers(items))
        for axis in (h, v):
            lo, hi = setup_extent[axis]
            want = set(range(int(np.ceil(lo)), int(np.floor(hi)) + 1))
            assert want <= got, (canvas, axis, want - got)
        names = {t["text"] for t in items}
        assert f"{h} (m)" in names and f"{v} (m)" in names
        # sit at one place: their labels must not cover each other
        radar = [t for t in items if t["text"] in ("R-1", "R-2")]
        assert sorted(t["text"] for t in radar) == ["R-1", "R-2"]
        assert not _overlap(*radar), radar
    # range-Doppler: both axes named, ticks inside the map's extent, a colour scale in dB with its numbers
    msg = snap["msg"]
    rd = snap["text"]["rd"]
    names = {t["text"] for t in rd}
    assert {"radial velocity (m/s, + away)", "range (m)", "dB"} <= names, names
    v0, v1 = msg["rd"]["velocity_mps"]
    r0, r1 = msg["rd"]["range_m"]
    d0, d1 = msg["rd"]["db"]
    assert v0 < 0 < v1 and r0 == 0 < r1 and d0 < d1
    # which numbers are which, by where they stand: range left of the map, dB right of it, velocity below
    width = driver.execute_script("return document.getElementById('rd').width")
    label_x = {t["text"]: t["x"] for t in rd}
    ticks = [t for t in rd if _numbers([t])]
    range_ticks = _numbers([t for t in ticks if t["x"] + t["w"] <= label_x["range (m)"] + 40])
    db_ticks = _numbers([t for t in ticks if t["x"] >= width - 60])
    velocity_ticks = _numbers([t for t in ticks if label_x["range (m)"] + 40 < t["x"] + t["w"] and
                               t["x"] < width - 60])
    assert len(range_ticks) >= 3 and all(r0 <= x <= r1 for x in range_ticks), (range_ticks, r0, r1)
    assert len(velocity_ticks) >= 3 and all(v0 <= x <= v1 for x in velocity_ticks), (velocity_ticks, v0, v1)
    assert 0.0 in velocity_ticks
    assert len(db_ticks) >= 2 and all(d0 - 1e-6 <= x <= d1 + 1e-6 for x in db_ticks), (db_ticks, d0, d1)
    # the page's labels do not cover each other anywhere
    for canvas in ("top", "side", "rd"):
        items = [t for t in snap["text"][canvas] if t["w"] > 0]
        for i, a in enumerate(items):
            for b in items[i + 1:]:
                assert not _overlap(a, b), (canvas, a, b)
    # the counts beside the map add up (what is neither out nor dropped is said to be on its way)
    import re

    stats = snap["stats"]
    m = re.search(r"pairs (\d+): (\d+) skeletons, (\d+) dropped at pose(?:, (\d+) on the way)?", stats)
    assert m, stats
    pairs, out, dropped, on_way = (int(g or 0) for g in m.groups())
    assert pairs == out + dropped + on_way, stats
    # the simulator's true skeleton: sent, said, drawn (white, under the green prediction)
    truth = np.array(msg["truth"])
    np.testing.assert_allclose(truth, src.joints_m[msg["frame"] % len(src.joints_m)], atol=1e-3)
    assert driver.find_element("id", "truth").is_displayed()
    png = driver.get_screenshot_as_png()
    (tmp_path / "live.png").write_bytes(png)
    img = imread(io.BytesIO(png))
    img = (img * 255).astype(np.uint8) if img.dtype != np.uint8 else img
    box = driver.execute_script("const r = document.getElementById('top').getBoundingClientRect();"
                                "return [r.left, r.top, r.width, r.height, window.devicePixelRatio];")
    left, top, width, height = (int(round(v * box[4])) for v in box[:4])
    canvas = img[top: top + height, left: left + width, :3]
    white = int((canvas >= 250).all(axis=-1).sum())
    assert white > 30, "no true skeleton drawn on the top view"
