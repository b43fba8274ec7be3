"""Scenes with several radars, the ``fmcw simulate`` command, its output folder and the benchmark."""

from __future__ import annotations

import argparse
import datetime as dt
import json

import numpy as np
import pytest

from fmcw.boards import Mounting
from fmcw.capture import open_capture
from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.errors import FmcwError, ParameterError
from fmcw.simulate import Scatterer, if_signal, point_target, simulate_frame
from fmcw.simulate.human import JOINT_NAMES
from fmcw.simulate.scene import (SCENES, Radar, Scene, SceneSimulator, make_scene, paper_radars, parse_point,
                                 room_clutter)
from fmcw.simulate.sidecar import read_sidecar


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default()


def test_paper_radars_share_a_place_r2_turned():
    r1, r2 = paper_radars()
    assert r1.name == "R-1" and r2.name == "R-2"
    assert r1.mounting.position_m == r2.mounting.position_m
    assert r2.mounting == Mounting.elevation_radar(r1.mounting.position_m)
    # R-2's board x axis is world up
    assert np.allclose(r2.mounting.rotation[:, 0], [0.0, 0.0, 1.0])


def test_scene_frames_every_radar_and_static_clutter(cfg):
    scene = make_scene("point", seed=0, clutter=True, points=["2.0,0.0,10"])
    assert scene.people == [] and len(scene.points) == 1 and len(scene.clutter) > 30
    sim = SceneSimulator(scene, cfg, seed=4, noise=False)
    f0, f1 = sim.frame(0), sim.frame(1)
    assert set(f0) == {"R-1", "R-2"} and f0["R-1"].shape == (128, 2, 4, 128, 2)
    # everything static and noise-free: frames repeat
    assert np.array_equal(f0["R-1"], f1["R-1"])
    # the scene's frame equals the sum of its parts through the single-radar simulator (up to rounding)
    both = Scatterer.concatenate([scene.clutter, scene.points])
    r = scene.radars[1]
    ref = simulate_frame(cfg, both, r.board, r.mounting, 0, mode="exact", noise=False)
    assert np.max(np.abs(ref.astype(int) - f0["R-2"])) <= 1


def test_seeded_scenes_repeat(cfg):
    a = SceneSimulator(make_scene("walk", seed=5, n_scatterers=150), cfg, seed=5).frame(3)
    b = SceneSimulator(make_scene("walk", seed=5, n_scatterers=150), cfg, seed=5).frame(3)
    c = SceneSimulator(make_scene("walk", seed=6, n_scatterers=150), cfg, seed=6).frame(3)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not np.array_equal(a["R-1"], c["R-1"])


def test_walking_person_seen_by_both_radars(cfg):
    scene = make_scene("walk", seed=2, clutter=False)
    sim = SceneSimulator(scene, cfg, seed=2)
    frames = sim.frame(10)
    skel = sim.skeleton(10)[0]
    for r in scene.radars:
        x = frames[r.name][..., 0].astype(float) + 1j * frames[r.name][..., 1]
        prof = np.abs(np.fft.fft(x, axis=-1)).mean(axis=(0, 1, 2))
        # the range profile peaks near the person's distance from the radar
        d = np.linalg.norm(skel[1] - r.position_m)
        bin_m = 3e8 * cfg.sample_rate_hz / (2 * cfg.slope_hz_per_s * cfg.n_samples)
        assert abs(np.argmax(prof[5:64]) + 5 - d / bin_m) < 0.6 / bin_m
    assert sim.pose_time_s(10) == pytest.approx(10 * cfg.frame_period_s + cfg.active_frame_time_s / 2)


def test_several_people(cfg, tmp_path):
    scene = make_scene("arms", seed=3, n_people=2, n_scatterers=120, clutter=False)
    assert [p.name for p in scene.people] == ["person-1", "person-2"]
    sk = scene.skeletons([0.0, 0.5])
    assert sk.shape == (2, 2, 25, 3)
    assert abs(sk[0, 0, 0, 0] - sk[1, 0, 0, 0]) > 0.9  # side by side
    sim = SceneSimulator(scene, cfg, seed=3)
    assert sim.skeleton(2).shape == (2, 25, 3)
    rc = main(["simulate", "--scene", "walk", "--people", "2", "--frames", "2", "--seed", "1", "-o",
               str(tmp_path / "two"), "--scatterers", "100", "--format", "packets", "--quiet"])
    assert rc == 0
    gt = np.load(tmp_path / "two" / "skeleton.npz", allow_pickle=False)
    assert gt["joints_all"].shape == (2, 2, 25, 3)
    assert open_capture(tmp_path / "two" / "R-2" / "adc_data.pkt", cfg).n_frames == 2
    with pytest.raises(ParameterError, match="n_people"):
        make_scene("walk", n_people=9)


def test_parse_point_and_bad_scenes():
    p = parse_point("3,0.5,-20,10,5", Mounting(position_m=(0, 0, 1.0)))
    rel = p.position_m[0] - [0, 0, 1.0]
    assert np.linalg.norm(rel) == pytest.approx(3.0)
    assert np.degrees(np.arcsin(rel[2] / 3.0)) == pytest.approx(10.0)
    assert p.rcs_dbsm[0] == 5.0
    assert np.dot(p.velocity_mps[0], rel / 3.0) == pytest.approx(0.5)
    with pytest.raises(ParameterError, match="point"):
        parse_point("3,0.5")
    with pytest.raises(ParameterError, match="numbers"):
        parse_point("a,b,c")
    with pytest.raises(ParameterError, match="scene"):
        make_scene("dance")
    with pytest.raises(ParameterError, match="static"):
        Scene(paper_radars(), clutter=Scatterer([[0, 3, 0]], [0, 1, 0], [0.0]))
    with pytest.raises(ParameterError, match="unique"):
        Scene([Radar("A"), Radar("A")])
    with pytest.raises(ParameterError, match="radar name"):
        Radar("R 1")
    assert set(SCENES) == {"walk", "arm-left", "arm-right", "arms", "stand", "point", "crowd"}
    assert np.all(room_clutter(seed=0).velocity_mps == 0)


@pytest.mark.parametrize("fmt", ["studio", "cli", "pcap"])
def test_cli_writes_captures_skeletons_sidecar(tmp_path, cfg, fmt, capsys):
    out = tmp_path / "run"
    rc = main(["simulate", "--scene", "arm-left", "--frames", "3", "--seed", "7", "-o", str(out),
               "--format", fmt, "--point", "2.0,0.5,10", "--start-utc", "2024-05-01T12:00:00Z",
               "--scatterers", "150"])
    assert rc == 0
    doc = read_sidecar(out / "scene.json")
    assert RadarConfig.from_text(doc["config"]["text"]) == cfg
    assert doc["frames"]["n_frames"] == 3
    assert doc["frames"]["frame_start_utc"] == ["2024-05-01T12:00:00.000000Z", "2024-05-01T12:00:00.050000Z",
                                                "2024-05-01T12:00:00.100000Z"]
    assert [r["name"] for r in doc["radars"]] == ["R-1", "R-2"]
    assert doc["radars"][1]["mounting"]["roll_deg"] == -90.0
    assert doc["scene"]["people"][0]["motion"]["side"] == "left"
    gt = np.load(out / "skeleton.npz", allow_pickle=False)
    assert gt["joints"].shape == (3, 25, 3) and list(gt["joint_names"]) == list(JOINT_NAMES)
    assert np.allclose(gt["joints_R-1"][:, 0], gt["joints"] - [0.0, 0.0, 1.0])
    assert np.allclose(np.diff(gt["timestamp_utc_ns"]), 50_000_000)
    assert np.allclose(gt["pose_time_s"], doc["frames"]["pose_time_s"])
    # the captures read back as the frames the simulator makes
    scene = make_scene("arm-left", 7, points=["2.0,0.5,10"], n_scatterers=150)
    sim = SceneSimulator(scene, cfg, seed=7)
    for r in ("R-1", "R-2"):
        files = doc["radars"][[x["name"] for x in doc["radars"]].index(r)]["capture"]["files"]
        cap = open_capture(out / files[0], cfg)
        assert cap.n_frames == 3 and cap.format == fmt
        assert np.array_equal(cap[2], sim.frame(2)[r])
    assert not list(out.rglob("*.tmp.npy"))


def test_cli_errors(tmp_path, capsys):
    rc = main(["simulate", "--scene", "point", "--frames", "1", "-o", str(tmp_path / "x"), "--point", "1,2"])
    assert rc == 2 and "point" in capsys.readouterr().err
    rc = main(["simulate", "--scene", "point", "--frames", "0", "-o", str(tmp_path / "y")])
    assert rc == 2
    rc = main(["simulate", "--scene", "point", "--frames", "1", "-o", str(tmp_path / "z"), "--start-utc", "noon"])
    assert rc == 2
    with pytest.raises(FmcwError):
        read_sidecar(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(FmcwError, match="format"):
        read_sidecar(tmp_path / "bad.json")


def test_bench_simulate_reports_both_modes():
    from bench import simulate as bench_sim

    p = argparse.ArgumentParser()
    bench_sim.add_arguments(p)
    r = bench_sim.run(p.parse_args(["--frames", "2", "--exact-frames", "0", "--scatterers", "100", "--in-process"]))
    assert r["fast"]["n_scatterers"] >= 100 and r["fast"]["frame_median_ms"] > 0
    assert r["fast"]["n_radars"] == 2 and "exact" not in r
    assert "fast" in bench_sim.format_result(r)


def test_crowd_scene_people_walk_stop_and_cross():
    from fmcw.simulate import CROWD_MAX_PEOPLE, WalkStop

    scene = make_scene("crowd", seed=1, n_people=5, n_scatterers=60, clutter=False)
    assert [p.name for p in scene.people] == [f"person-{i}" for i in range(1, 6)]
    t = np.arange(0.0, 3.5, 0.05)
    xy = scene.skeletons(t)[:, :, 1, :2]  # SpineMid, (person, t, 2)
    # person 2 walks for 1.2 s and then stands still
    assert isinstance(scene.people[1].motion, WalkStop)
    assert np.linalg.norm(xy[1, 5] - xy[1, 0]) > 0.15
    assert np.allclose(xy[1, t > 1.25], xy[1, -1])
    # persons 4 and 5 pass each other on lines 0.6 m apart, at x = 0 about t = 2 s
    gap = np.linalg.norm(xy[3] - xy[4], axis=1)
    assert abs(gap.min() - 0.6) < 0.08 and abs(t[np.argmin(gap)] - 2.0) < 0.15
    assert xy[3, 0, 0] < xy[4, 0, 0] and xy[3, -1, 0] > xy[4, -1, 0]
    # nobody else comes that close to anyone
    for i in range(5):
        for j in range(i + 1, 5):
            if {i, j} != {3, 4}:
                assert np.linalg.norm(xy[i] - xy[j], axis=1).min() > 0.7, (i, j)
    with pytest.raises(ParameterError, match="crowd"):
        make_scene("crowd", n_people=CROWD_MAX_PEOPLE + 1)
    with pytest.raises(ParameterError, match=r"\[1, 4\]"):
        make_scene("walk", n_people=5)
