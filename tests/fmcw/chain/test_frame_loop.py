"""One frame loop (:func:`fmcw.chain.process_frames`): frame k gives the same points whichever way it is made.

With calibDcRangeSig on (the signature is the mean of the capture's first
chirps), frame K of a simulated capture is processed by ``fmcw process
--frames K:``, by ``--frames 0:`` (from the start), by an archive task that
starts at K, by ``fmcw plot --frame K`` and by ``fmcw live --replay`` of the
simulated folder; every one must give the same points. A chain that
calibrated from the frames before K only (what ``--frames K:`` did before the
loop was shared) gives different ones, which the last test checks, so the
comparison can fail.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.chain import Chain, FrameLoop, process_frames
from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.pointcloud import load_npz

N_FRAMES = 10
# Clutter removal is off: it takes out the chirps' mean, and with it any calibDcRangeSig signature.
K = 6  # after the 4 reference frames (64 chirps of 16 loops), so a live stream has calibrated too
#: calibDcRangeSig bins -5..8 of 9.8 cm: the first 0.78 m
FIELDS = ("x_m", "y_m", "z_m", "velocity_mps", "rcs_db", "snr_db")


def _cfg():
    text = RadarConfig.default().replace(n_loops=16, n_samples=64).to_text()
    assert "calibDcRangeSig -1 0 -5 8 256" in text
    return RadarConfig.from_text(text.replace("calibDcRangeSig -1 0 -5 8 256", "calibDcRangeSig -1 1 -5 8 64"))


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    from fmcw.simulate import run_simulation

    out = tmp_path_factory.mktemp("frame_loop") / "sim"
    # a target in the calibrated bins (0.5 m, moving: the signature depends on which frames it averages)
    run_simulation(_cfg(), "walk", N_FRAMES, 5, out, n_scatterers=80, points=["0.5,0.4,10,0,10"])
    side = json.loads((out / "scene.json").read_text())
    mount = next(r["mounting"] for r in side["radars"] if r["name"] == "R-1")
    return out, mount


def _mount_args(m):
    return ["--position-m", ",".join(str(v) for v in m["position_m"]), "--yaw-deg", str(m["yaw_deg"]),
            "--pitch-deg", str(m["pitch_deg"]), "--roll-deg", str(m["roll_deg"])]


def _process(sim, frames, tmp_path, name):
    folder, mount = sim
    out = tmp_path / f"{name}.npz"
    assert main(["process", str(folder / "R-1" / "adc_data.bin"), "--frames", frames, "--no-peak-grouping",
                 "--no-clutter-removal",
                 "--quiet", "-o", str(out)] + _mount_args(mount)) == 0
    return {c.frame: c for c in load_npz(out)}


def _same(a, b, fields=FIELDS):
    assert len(a) == len(b) > 0
    for f in fields:
        np.testing.assert_allclose(a.points[f], b.points[f], rtol=1e-5, atol=1e-5, err_msg=f)


def test_frame_k_is_the_same_from_every_path(sim, tmp_path):
    folder, mount = sim
    cfg = RadarConfig.from_text((folder / "R-1" / "adc_data.bin.cfg").read_text()) \
        if (folder / "R-1" / "adc_data.bin.cfg").is_file() else _cfg()
    assert cfg.processing.calib_dc_range_sig.enabled
    ref = _process(sim, f"{K}:", tmp_path, "from_k")[K]
    _same(_process(sim, "0:", tmp_path, "from_0")[K], ref)
    _same(_process(sim, f"{K}:{K + 1}", tmp_path, "only_k")[K], ref)

    # the archive, a task that starts at K
    pytest.importorskip("pyarrow")
    from fmcw.archive import chain_settings, find_captures, plan_archive, read_archive, run_archive

    settings = chain_settings(peak_grouping=False, clutter_removal=False, mounting=_mounting(mount))
    tasks, existing, failed = plan_archive(find_captures([folder / "R-1"]), tmp_path / "a.parquet", settings,
                                           frames_per_task=K)
    run_archive(tasks, tmp_path / "a.parquet", engine="serial", progress=False, existing=existing, failed=failed)
    table = read_archive(tmp_path / "a.parquet")
    rows = np.asarray(table["frame_index"].to_numpy()) == K
    assert rows.sum() == len(ref)
    for f in ("x_m", "y_m", "z_m", "velocity_mps"):
        np.testing.assert_allclose(table[f].to_numpy()[rows], ref.points[f], rtol=1e-5, atol=1e-5, err_msg=f)

    # fmcw plot --frame K
    from fmcw.capture import open_capture_with_profile
    from fmcw.plotting import plot_capture_frame

    cap, prof = open_capture_with_profile(folder / "R-1" / "adc_data.bin")
    with cap:
        done = plot_capture_frame(cap, Chain(prof.config, mounting=_mounting(mount), peak_grouping=False, clutter_removal=False),
                                  tmp_path / "k.png", frame=K, kind="points")
    _same(done["cloud"], ref)


def test_live_replay_gives_frame_k_as_process(sim, tmp_path):
    pytest.importorskip("torch")
    from live.inference import build_backend
    from live.pipeline import LiveSession
    from live.sources import ReplaySource
    from tests.live.conftest import make_tiny_model

    folder, _ = sim
    ref = _process(sim, f"{K}:", tmp_path, "from_k")[K]
    model = make_tiny_model()
    model.info["provenance"] = {"peak_grouping": False, "clutter_removal": False, "power_field": "snr_db"}  # the chain and field to use
    out = []
    session = LiveSession(ReplaySource(folder, speed=4.0), model,
                          build_backend("eager", model.net, model.encoder.input_shape), queue_frames=64,
                          on_output=out.append)
    assert session.power_field == "snr_db"
    assert not session.chains["R-1"].settings.group_in_range and not session.chains["R-1"].settings.clutter_removal
    session.start()
    try:
        session.run(30.0)
    finally:
        session.stop()
    assert not session.errors
    got = next(sk for sk in out if sk["frame"] == K)["r1"]  # x, y, z, power: world axes
    assert len(got) == len(ref) > 0
    np.testing.assert_allclose(got, np.stack([ref.points[f] for f in ("x_m", "y_m", "z_m", "snr_db")], -1),
                               rtol=1e-5, atol=1e-5)


def test_calibrating_from_the_frames_before_k_differs(sim):
    """What the loops did before: ``--frames K:`` calibrated on frames K.. (no reference frames first)."""
    from fmcw.capture import open_capture_with_profile

    folder, _ = sim
    cap, prof = open_capture_with_profile(folder / "R-1" / "adc_data.bin")
    with cap:
        chain = Chain(prof.config, peak_grouping=False, clutter_removal=False)
        loop = FrameLoop(chain)
        shared = [f.cloud for f in process_frames(cap, chain, range(K, N_FRAMES), loop=loop)]
        assert loop.n_frames == N_FRAMES - K and loop.damaged == 0
        assert loop.n_points == sum(len(c) for c in shared)
        late = Chain(prof.config, peak_grouping=False, clutter_removal=False)
        own = [late(cap.frame(k).adc, frame=k) for k in range(K, N_FRAMES)]
    assert chain.dc_reference_frames == 4
    # the last frame: the late chain has calibrated on frames K..K+3 instead of 0..3
    a, b = shared[-1], own[-1]
    assert np.any(a.points["range_m"] < 0.78) or np.any(b.points["range_m"] < 0.78)
    assert len(a) != len(b) or not np.allclose(a.points["rcs_db"], b.points["rcs_db"], atol=1e-3)


def _mounting(m):
    from fmcw.boards import Mounting

    return Mounting(position_m=tuple(m["position_m"]), yaw_deg=m["yaw_deg"], pitch_deg=m["pitch_deg"],
                    roll_deg=m["roll_deg"])
