"""The live summary says what each count is, and the counts add up (issue 23); SIGTERM ends a run as
``--duration-s`` does, with the same summary."""

import json
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from live.cli import format_metrics
from live.inference import build_backend
from live.pipeline import LiveSession
from live.sources import SimSource, simulated_frames


@pytest.fixture(scope="module")
def tiny(tiny_model_path):
    from pose.checkpoint import load_checkpoint

    m = load_checkpoint(tiny_model_path)
    return m, build_backend("eager", m.net, m.encoder.input_shape)


def _check_flow(flow, n_frames):
    """Every frame the source delivered is in exactly one place once the session stopped."""
    for r, c in flow["radars"].items():
        assert c["frames_in"] == n_frames, (r, c)
        assert c["in_stages"] == 0 and c["pending"] == 0, (r, c)
        assert c["frames_in"] == c["dropped_in"] + c["dropped_assoc"] + c["paired"] + c["unmatched"], (r, c)
    assert flow["pose_in_stages"] == 0
    assert flow["pairs"] == flow["skeletons"] + flow["dropped_pose"]


def test_a_slow_network_drops_at_the_pose_queue_and_every_frame_is_accounted_for(small_cfg, tiny):
    frames, _, sc = simulated_frames(small_cfg, "arms", 6, 1, 120)
    model, predict = tiny

    def slow(x):
        time.sleep(0.05)
        return predict(x)

    src = SimSource(small_cfg, frames=frames, speed=8.0, duration_frames=40)  # 160 frames/s offered, 20/s served
    src.mountings = {r.name: r.mounting for r in sc.radars}
    s = LiveSession(src, model, slow, queue_frames=2)
    s.start()
    s.run(30.0)
    s.stop()
    m = s.metrics()
    flow = m["flow"]
    _check_flow(flow, 40)
    assert flow["dropped_pose"] > 0 and flow["skeletons"] == m["skeletons"] < 40
    assert m["drops"]["pose"] == flow["dropped_pose"] and m["pairs"] == flow["pairs"]
    text = format_metrics(m)
    r1 = flow["radars"]["R-1"]
    assert (f"R-1 frames in {r1['frames_in']:>6d} = {r1['paired']} paired + {r1['unmatched']} unmatched"
            in text), text
    assert f"pairs          {flow['pairs']:>6d} = {flow['skeletons']} skeletons out + {flow['dropped_pose']} " \
           "dropped at the pose queue" in text, text
    # the rate over the run is skeletons / elapsed, and the summary says which rate is which
    assert m["mean_fps"] == pytest.approx(m["skeletons"] / m["elapsed_s"], rel=0.05)
    assert f"{m['mean_fps']:.1f} per s on average" in text


def _numbers(text, label):
    line = next(ln for ln in text.splitlines() if ln.startswith(label))
    return [int(v) for v in re.findall(r"(?<![\w.-])(\d+)(?![\w.])", line.split(label, 1)[1])]


def test_sigterm_prints_the_same_summary_as_the_end_of_duration(tiny_model_path, tmp_path, small_cfg):
    cfg = tmp_path / "small.cfg"
    small_cfg.write(cfg)
    argv = [sys.executable, "-c", "import sys; from fmcw.cli import main; sys.exit(main())", "live", "--model",
            str(tiny_model_path), "--source", "sim", "--cfg", str(cfg), "--loop-frames", "4", "--scatterers", "60",
            "--no-web", "--backend", "eager"]
    timed = subprocess.run(argv + ["--duration-s", "3"], capture_output=True, text=True, timeout=240)
    assert timed.returncode == 0, timed.stderr
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        t_end = time.monotonic() + 120
        seen = ""
        while "live: running" not in seen and time.monotonic() < t_end:  # the session has started
            seen += proc.stderr.readline()
        time.sleep(3.0)
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopping (SIGTERM)" in err
    for text in (timed.stdout, out):
        assert [ln[:14] for ln in text.splitlines()[:4]] == ["R-1 frames in ", "R-2 frames in ", "pairs         ",
                                                             "skeletons out "], text
        for radar in ("R-1", "R-2"):
            n_in, paired, unmatched, dropped_in, dropped_assoc = _numbers(text, f"{radar} frames in")[:5]
            assert n_in > 0 and n_in == paired + unmatched + dropped_in + dropped_assoc, text
        pairs, skeletons, dropped_pose = _numbers(text, "pairs")[:3]
        assert pairs == skeletons + dropped_pose and skeletons > 0, text
        assert _numbers(text, "skeletons out")[0] == skeletons
