"""The emulated board's protocol: configure it, stream its points, compare with what it sent.

These use ``points="scatterers"`` (the scene's scatterers with noise, no
signal processing): fast, and exactly predictable with :func:`scene_points`.
The simulator -> radar chain path is tested in test_emulator_chain.py.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import serial

from fmcw.config import RadarConfig
from fmcw.errors import ParameterError
from fmcw.pointcloud import PointCloud, load_npz, save_npz
from fmcw.simulate import make_scene, paper_radars, point_target
from hw.board import Board
from hw.emulator import EmulatedBoard, scene_points, scene_scatterers
from hw.uart import UartParser, read_frames

pytestmark = pytest.mark.timeout(60)

#: Three point targets in the board's frame: static, approaching, receding.
_TARGETS = make_scene("point", 0, clutter=False, radars=paper_radars()[:1],
                      points=("2,0,0,0,10", "4,-0.5,-15,3,0", "3,0.8,30,-5,5"))


def _cfg(gui="guiMonitor -1 1 1 1 0 0 1", frame_ms=25):
    text = RadarConfig.default().to_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("guiMonitor")]
    lines = [ln if not ln.startswith("frameCfg") else ln.rsplit(" ", 3)[0] + f" {frame_ms} 1 0" for ln in lines]
    lines.insert(-1, gui)
    return RadarConfig.from_text("\n".join(lines), warn=False)


def test_scene_points_are_deterministic_and_inside_the_profile():
    cfg = RadarConfig.default()
    a = scene_points("walk", 10, cfg, seed=3)
    b = scene_points("walk", 10, cfg, seed=3)
    assert isinstance(a, PointCloud) and len(a) > 3
    np.testing.assert_array_equal(a.points, b.points)
    assert (a.range_m < cfg.max_range_m).all() and (np.abs(a.velocity_mps) <= cfg.max_velocity_mps + 1e-6).all()
    assert (a.snr_db > 0).all()
    assert len(scene_points(point_target(2.0, 0.0, 0.0, rcs_dbsm=-200.0), 1, cfg)) == 0  # too faint to detect
    with pytest.raises(ParameterError, match="'nope' is not one of .*'walk'"):
        scene_points("nope", 0, cfg)


def test_bad_emulator_arguments_are_refused():
    for kwargs in ({"scene": 42}, {"points": "magic"}, {"ring_frames": 0}, {"ring_frames": 2, "prefill_frames": 3},
                   {"frame_period_s": 0.0}, {"sdk": 4}):
        with pytest.raises(ParameterError):
            EmulatedBoard(**kwargs)


def test_stream_points_round_trip():
    cfg = _cfg()
    with EmulatedBoard(scene="walk", seed=5, points="scatterers") as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(cfg, start=True)
            parser = UartParser(cfg)
            frames = list(read_frames(data, cfg, max_frames=4, parser=parser))
            board.sensor_stop()
    assert [f.frame_number for f in frames] == [1, 2, 3, 4]
    assert parser.stats.bytes_dropped == 0
    for f in frames:
        sent = scene_points("walk", f.frame_number, cfg, seed=5)
        assert len(f.cloud) == len(sent)
        np.testing.assert_allclose(f.cloud.x_m, sent.x_m, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(f.cloud.velocity_mps, sent.velocity_mps, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(f.cloud.snr_db, sent.snr_db, atol=0.051)
        assert f.range_profile.shape == (cfg.adc.range_fft_size,)
        assert f.noise_profile.shape == (cfg.adc.range_fft_size,)
        assert f.stats is not None and f.temperature is not None and f.temperature.valid
        assert f.range_doppler_heatmap is None


def test_frames_are_paced_at_the_frame_period():
    cfg = _cfg(frame_ms=50)
    with EmulatedBoard(scene="point", points="scatterers") as emu:
        with Board(emu.cli_port) as board:
            with serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
                board.configure(cfg, start=True)
                t0 = time.monotonic()
                frames = list(read_frames(data, cfg, max_frames=6))
                elapsed = time.monotonic() - t0
    assert len(frames) == 6
    assert elapsed >= 0.2  # 5 periods of 50 ms after the first: paced, not as fast as it can
    assert elapsed < 30  # hang guard


def test_heatmaps_and_sdk2_points():
    cfg = _cfg(gui="guiMonitor -1 1 0 0 1 1 0")
    with EmulatedBoard(scene=_TARGETS, sdk=2, realtime=False, points="scatterers") as emu:
        with Board(emu.cli_port) as board:
            with serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
                board.configure(cfg, start=True)
                frames = list(read_frames(data, cfg, max_frames=2))
                board.sensor_stop()
    f = frames[0]
    assert f.sdk_version[0] == 2 and len(f.cloud) > 0
    assert f.range_doppler_heatmap.shape == (cfg.adc.range_fft_size, cfg.tdm.doppler_fft_size)
    assert f.azimuth_heatmap.shape == (cfg.adc.range_fft_size, cfg.n_virtual)
    sent = scene_points(_TARGETS, f.frame_number, cfg)
    np.testing.assert_array_equal(f.cloud.range_bin, sent.range_bin)
    np.testing.assert_allclose(f.cloud.y_m, sent.y_m, atol=2 ** -9)


def test_unread_data_port_drops_frames_instead_of_blocking():
    cfg = _cfg(gui="guiMonitor -1 1 1 1 0 1 1", frame_ms=30)
    with EmulatedBoard(scene="walk", frame_period_s=0.01, points="scatterers") as emu:
        with Board(emu.cli_port) as board:
            board.configure(cfg, start=True)
            time.sleep(1.0)
            t0 = time.monotonic()
            board.sensor_stop()  # answers promptly even though nobody reads the data port
            assert time.monotonic() - t0 < 10  # hang guard: a blocked CLI would never answer
    assert emu.frames_dropped > 0


def test_points_save_and_load():
    cfg = _cfg()
    with EmulatedBoard(scene="walk", realtime=False, points="scatterers") as emu:
        with Board(emu.cli_port) as board:
            with serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
                board.configure(cfg, start=True)
                clouds = [f.cloud for f in read_frames(data, cfg, max_frames=3)]
    import tempfile
    import os

    path = os.path.join(tempfile.mkdtemp(), "points.npz")
    save_npz(path, clouds)
    back = load_npz(path)
    assert [c.frame for c in back] == [1, 2, 3]
    for name in back[1].points.dtype.names:
        np.testing.assert_array_equal(back[1].points[name], clouds[1].points[name])


# ----------------------------------------------------------------- scenes: those of fmcw simulate


def test_the_emulators_see_what_fmcw_simulate_records(tmp_path):
    """One scene vocabulary: `fmcw simulate --scene walk` records at R-1 what both emulators simulate."""
    from fmcw.capture import open_capture
    from fmcw.cli import main
    from hw.emulator import SceneFrames, scene_stream

    path = tmp_path / "small.cfg"
    RadarConfig.default().replace(n_loops=8, n_samples=64).write(path)
    cfg = RadarConfig.from_file(path)
    out = tmp_path / "sim"
    assert main(["simulate", "--cfg", str(path), "--scene", "walk", "--scatterers", "100", "--frames", "2",
                 "--seed", "3", "-o", str(out), "--quiet"]) == 0
    cap = open_capture(out / "R-1" / "adc_data.bin", cfg)
    frames = SceneFrames(cfg, "walk", seed=3)
    for k in range(2):
        np.testing.assert_array_equal(frames(k), cap[k])
    cap.close()
    assert scene_stream(cfg, "walk", 2, seed=3) == (out / "R-1" / "adc_data.bin").read_bytes()
    # the scatterers are the recorded person's body surface, in the board's frame
    joints = np.load(out / "skeleton.npz")["joints_R-1"]  # (n_frames, n_people, 25, 3)
    for k in range(2):
        pos = scene_scatterers("walk", k, cfg, seed=3).position_m
        assert len(pos) > 20
        nearest = np.linalg.norm(pos[:, None, :] - joints[k, 0][None, :, :], axis=2).min(axis=1)
        assert nearest.max() < 0.4, nearest.max()


def test_former_scene_names_warn_once_and_mean_the_new_scenes(monkeypatch):
    import warnings

    from hw.emulator import resolve_scene, scenes

    monkeypatch.setattr(scenes, "_warned", set())
    cfg = RadarConfig.default()
    with pytest.warns(FutureWarning, match="'walker' is a former emulator name; use walk"):
        a = scene_points("walker", 4, cfg, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b = scene_points("walker", 4, cfg, seed=2)  # warned once already
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.points, scene_points("walk", 4, cfg, seed=2).points)
    with pytest.warns(FutureWarning, match="'targets'.*use point --point"):
        t = scene_scatterers("targets", 0, cfg)
    r = np.linalg.norm(t.position_at(0.0), axis=1)
    np.testing.assert_allclose(r, [2.0, 4.0, 3.0], atol=1e-9)
    radial = np.einsum("ij,ij->i", t.position_at(0.0), t.velocity_mps) / r
    np.testing.assert_allclose(radial, [0.0, -0.5, 0.8], atol=1e-9)
    with pytest.warns(FutureWarning, match="'empty'.*the room alone"):
        empty = resolve_scene("empty", seed=2)
    assert not empty.people and empty.points is None and len(scene_scatterers(empty, 0, cfg)) == 0
    # the same room as the other scenes of that seed
    np.testing.assert_array_equal(empty.clutter.position_m, resolve_scene("walk", seed=2).clutter.position_m)


def test_scene_kinds_and_bad_scenes():
    from hw.emulator import resolve_scene

    cfg = RadarConfig.default()
    paper = make_scene("stand", 1, n_scatterers=50)
    one = resolve_scene(paper)
    assert [r.name for r in one.radars] == ["R-1"] and one.people == paper.people
    fixed = point_target(2.0, 0.5, 10.0)
    assert resolve_scene(fixed) is fixed and scene_scatterers(fixed, 3, cfg) is fixed
    moving = scene_scatterers(lambda frame, c: point_target(1.0 + frame, 0.0, 0.0), 2, cfg)
    np.testing.assert_allclose(np.linalg.norm(moving.position_m), 3.0)
    with pytest.raises(ParameterError, match="expected a fmcw.simulate.Scatterer"):
        scene_scatterers(lambda frame, c: None, 0, cfg)
    for bad in (42, None, ["walk"]):
        with pytest.raises(ParameterError, match="is not one of"):
            resolve_scene(bad)
    with pytest.raises(ParameterError, match="seed"):
        resolve_scene("walk", seed=-1)


def test_emulate_cli_takes_the_scenes_of_fmcw_simulate(monkeypatch, capsys, tmp_path):
    from fmcw.cli import main
    from hw.emulator import scenes

    path = tmp_path / "small.cfg"
    RadarConfig.default().replace(n_loops=8, n_samples=64).write(path)
    args = ["emulate", "dca1000", "--cfg", str(path), "--port", "0", "--frames", "1", "--seconds", "0.1"]
    assert main(args + ["--scene", "arms", "--scatterers", "60", "--no-clutter"]) == 0
    assert main(args + ["--scene", "arms", "--scatterers", "10"]) == 2
    assert "n_scatterers = 10 is outside the allowed range" in capsys.readouterr().err
    monkeypatch.setattr(scenes, "_warned", set())
    with pytest.warns(FutureWarning, match="'walker'"):
        assert main(args + ["--scene", "walker"]) == 0
    assert "DCA1000 control" in capsys.readouterr().out


def test_configure_takes_a_profile_as_a_client_would():
    cfg = _cfg()
    with EmulatedBoard(scene="stand", points="scatterers") as emu:
        assert emu.configure(cfg) and emu.running and emu.cfg == cfg
        assert emu.history[:2] == ["sensorStop", "flushCfg"] and emu.history[-1] == "sensorStart"
        with serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            assert len(list(read_frames(data, cfg, max_frames=2))) == 2
    bad = RadarConfig.default().to_text().replace("channelCfg 15 3 0", "channelCfg 15 0 0")
    with EmulatedBoard(points="scatterers") as emu:
        assert not emu.configure(bad) and not emu.running
