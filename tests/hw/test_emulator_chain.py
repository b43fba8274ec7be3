"""The emulated board's points through the real signal path: simulated ADC frames -> fmcw.chain -> UART.

A point target at 2 m, receding at 0.5 m/s, 20° to the right, seen with the
packaged mm-Pose profile (128 loops x 2 TX x 4 RX x 128 samples, 50 ms
frames): what comes out of the data port must be where the target is,
within a range cell, a velocity cell and a few degrees, and equal to what
the chain detected. Also: the CLI end to end (``fmcw board stream`` against
an emulator, ``fmcw emulate board``), the heatmaps from
the chain's detection matrix, and a machine too slow for the frame period
skipping frames and saying so.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import serial

from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.pointcloud import load_npz
from fmcw.simulate import point_target
from hw.board import Board
from hw.emulator import EmulatedBoard, SimulatedRadar, warm_up
from hw.uart import UartParser, read_frames

# the first test may have to compile the simulator's and the chain's kernels (cold numba cache)
pytestmark = pytest.mark.timeout(180)

TARGET = dict(range_m=2.0, velocity_mps=0.5, azimuth_deg=20.0)


def _target():
    return point_target(TARGET["range_m"], TARGET["velocity_mps"], TARGET["azimuth_deg"], rcs_dbsm=0.0)


def _pinned_target(frame, cfg):
    """The target back at 2 m at the start of every frame (still moving at 0.5 m/s within it)."""
    return point_target(TARGET["range_m"], TARGET["velocity_mps"], TARGET["azimuth_deg"], rcs_dbsm=0.0,
                        time_s=frame * cfg.frame_period_s)


def _cfg(gui=None, clutter=None, frame_ms=None):
    lines = RadarConfig.default().to_text().splitlines()
    if gui is not None:
        lines = [gui if ln.startswith("guiMonitor") else ln for ln in lines]
    if clutter is not None:
        lines = [f"clutterRemoval -1 {int(clutter)}" if ln.startswith("clutterRemoval") else ln for ln in lines]
    if frame_ms is not None:
        lines = [ln.rsplit(" ", 3)[0] + f" {frame_ms} 1 0" if ln.startswith("frameCfg") else ln for ln in lines]
    return RadarConfig.from_text("\n".join(lines), warn=False)


@pytest.fixture(scope="module")
def cfg():
    cfg = RadarConfig.default()
    warm_up(cfg)  # numba kernels loaded (or compiled) here, not under a stream's idle timeout
    return cfg


def _check_target(cloud, frame, cfg, strength=None, pinned=False):
    """The strongest point is the target where it is at ``frame``; every point is near it."""
    assert len(cloud) > 0, f"frame {frame}: no points"
    t = 0.0 if pinned else frame * cfg.frame_period_s
    r_true = TARGET["range_m"] + TARGET["velocity_mps"] * t
    best = int(np.argmax(cloud.snr_db if strength is None else strength))
    rbin, vbin = cfg.range_bin_m(), cfg.velocity_bin_mps()
    assert abs(cloud.range_m[best] - r_true) <= rbin, (frame, cloud.range_m[best], r_true)
    assert abs(cloud.velocity_mps[best] - TARGET["velocity_mps"]) <= vbin
    assert abs(math.degrees(cloud.azimuth_rad[best]) - TARGET["azimuth_deg"]) <= 3.0
    assert abs(math.degrees(cloud.elevation_rad[best])) <= 3.0
    az = math.radians(TARGET["azimuth_deg"])
    np.testing.assert_allclose([cloud.x_m[best], cloud.y_m[best]], [r_true * math.sin(az), r_true * math.cos(az)],
                               atol=rbin + r_true * math.radians(3.0))
    if strength is None:
        assert cloud.snr_db[best] > 40.0
    # the rest are the target's sidelobes, ghosts of the clutter removal and the simulator: close by
    assert (np.abs(cloud.range_m - r_true) <= 2.5 * rbin).all()
    assert (np.abs(np.degrees(cloud.azimuth_rad) - TARGET["azimuth_deg"]) <= 8.0).all()


def test_point_target_through_simulator_and_chain(cfg):
    with EmulatedBoard(scene=_target(), seed=3) as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(cfg, start=True)
            parser = UartParser(cfg)
            frames = list(read_frames(data, cfg, max_frames=6, parser=parser, idle_timeout_s=10.0))
            t0 = time.monotonic()
            board.sensor_stop()
            assert time.monotonic() - t0 < 10  # hang guard
        sent = {c.frame: c for c in emu.sent_clouds}
        skipped = emu.frames_skipped
        assert emu.error is None
    assert parser.stats.bytes_dropped == 0 and parser.stats.packets_corrupt == 0
    numbers = [f.frame_number for f in frames]
    assert numbers[0] == 1 and numbers == sorted(numbers)
    assert numbers[-1] - numbers[0] + 1 - len(numbers) <= skipped  # every gap is a frame the emulator skipped
    independent = SimulatedRadar(cfg, _target(), seed=3)
    for f in frames:
        _check_target(f.cloud, f.frame_number, cfg)
        # the packet carries exactly what the chain detected, with its SNR and noise side info
        mine = sent[f.frame_number]
        assert len(f.cloud) == len(mine) == f.num_detected_obj
        for name in ("x_m", "y_m", "z_m", "velocity_mps"):
            np.testing.assert_allclose(f.cloud.points[name], mine.points[name], rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(f.cloud.snr_db, mine.snr_db, atol=0.051)
        np.testing.assert_allclose(f.cloud.power_db, mine.power_db, atol=0.11)
        # ... and what an independent simulator + chain make of that frame
        again = independent.frame(f.frame_number)
        np.testing.assert_allclose(f.cloud.y_m, again.y_m, rtol=1e-6, atol=1e-6)
        # range profile: the detection matrix at zero Doppler, sum of log2 magnitudes in Q9
        np.testing.assert_array_equal(f.range_profile, independent.detection_q9()[:, 0])
        assert f.range_profile.shape == (cfg.adc.range_fft_size,)
        r_bin = round((TARGET["range_m"] + TARGET["velocity_mps"] * f.frame_number * cfg.frame_period_s)
                      / cfg.range_bin_m())
        assert abs(int(np.argmax(f.range_profile)) - r_bin) <= 1
        s = f.stats
        assert s is not None and 0 < s.inter_frame_processing_time_s < 1.0
        assert s.inter_frame_cpu_load_percent > 0
        assert f.noise_profile is None and f.range_doppler_heatmap is None  # not asked for by guiMonitor


def test_heatmaps_and_profiles_come_from_the_detection_matrix(cfg):
    # a static target at 3 m, -30°: with clutter removal off it shows at zero Doppler
    static = point_target(3.0, 0.0, -30.0, rcs_dbsm=0.0)
    c = _cfg(gui="guiMonitor -1 1 1 1 1 1 1", clutter=False)
    with EmulatedBoard(scene=static, seed=1, realtime=False) as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(c, start=True)
            f = next(iter(read_frames(data, c, max_frames=1, idle_timeout_s=10.0)))
            board.sensor_stop()
    r_bin = round(3.0 / c.range_bin_m())
    assert abs(int(np.argmax(f.range_profile)) - r_bin) <= 1
    peak = np.unravel_index(int(np.argmax(f.range_doppler_heatmap)), f.range_doppler_heatmap.shape)
    assert abs(int(peak[0]) - r_bin) <= 1 and peak[1] == 0
    np.testing.assert_array_equal(f.range_doppler_heatmap[:, 0], f.range_profile)
    np.testing.assert_array_equal(f.range_doppler_heatmap[:, c.tdm.doppler_fft_size // 2], f.noise_profile)
    db = 20 * math.log10(2) / 512 / c.n_virtual  # Q9 sum over antennas -> dB per antenna
    assert (float(f.range_profile[r_bin]) - float(f.noise_profile[r_bin])) * db > 30.0
    # azimuth heatmap: the target's zero-Doppler spectrum across the virtual array points to -30°
    from fmcw.boards import get_board

    pos = get_board("AWR1642BOOST").virtual_lambda(c.tx_order)[:, 0]
    row = f.azimuth_heatmap[int(np.argmax(np.abs(f.azimuth_heatmap).sum(axis=1)))]
    grid = np.radians(np.arange(-90.0, 90.05, 0.1))
    steer = np.exp(2j * np.pi * pos[None, :] * np.sin(grid)[:, None])  # IF phase -2π p sin(az)
    assert abs(math.degrees(grid[int(np.argmax(np.abs(steer @ row)))]) + 30.0) <= 3.0
    best = int(np.argmax(f.cloud.snr_db))
    assert abs(math.degrees(f.cloud.azimuth_rad[best]) + 30.0) <= 3.0


def test_a_walking_person_in_a_room_is_detected_where_the_skeleton_is(cfg):
    # fmcw simulate's "walk" scene: the board is R-1, 1 m above the floor; with clutterRemoval on, the walls and
    # furniture vanish and every detection is on the person
    radar = SimulatedRadar(cfg, "walk", seed=1)
    scene = radar.scene
    assert scene.clutter is not None and len(scene.clutter) > 0 and len(scene.people) == 1
    mounting = scene.radars[0].mounting
    for k in range(1, 5):
        cloud = radar.frame(k)
        pose_s = k * cfg.frame_period_s + 0.5 * cfg.active_frame_time_s  # people are posed mid-frame
        pelvis = mounting.world_to_board(scene.skeletons([pose_s])[0, 0])[0]
        assert len(cloud) >= 3, k
        xy = np.stack([cloud.x_m, cloud.y_m], axis=1)
        assert (np.linalg.norm(xy - pelvis[:2], axis=1) < 0.8).all(), (k, xy, pelvis)
        assert (np.abs(cloud.z_m - pelvis[2]) < 1.0).all()


def test_sdk2_points_carry_the_chain_bins(cfg):
    with EmulatedBoard(scene=_target(), seed=3, sdk=2, realtime=False) as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(cfg, start=True)
            f = next(iter(read_frames(data, cfg, max_frames=1, idle_timeout_s=10.0)))
            board.sensor_stop()
        mine = emu.sent_clouds[0]
    assert f.sdk_version[0] == 2
    np.testing.assert_array_equal(f.cloud.range_bin, mine.range_bin)
    np.testing.assert_array_equal(f.cloud.doppler_bin, mine.doppler_bin)
    np.testing.assert_allclose(f.cloud.y_m, mine.y_m, atol=2 ** -9)
    _check_target(f.cloud, f.frame_number, cfg, strength=f.peak_value)  # SDK 2.x: peakVal, no SNR


def test_a_machine_slower_than_the_frame_period_skips_frames_and_says_so(cfg):
    # pace at 0.2 ms: simulating and processing a frame of this profile takes longer on any machine
    # (the frame numbers run far ahead: a target that recedes would leave the profile's range)
    with EmulatedBoard(scene=_pinned_target, seed=3, frame_period_s=0.0002, ring_frames=2, prefill_frames=1) as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(cfg, start=True)
            parser = UartParser(cfg)
            frames = list(read_frames(data, cfg, max_frames=8, timeout_s=5.0, parser=parser, idle_timeout_s=10.0))
            t0 = time.monotonic()
            board.sensor_stop()  # the CLI answers while frames are being computed
            assert time.monotonic() - t0 < 10  # hang guard
        stats = emu.stream_stats()
    assert len(frames) == 8
    assert stats["frames_skipped"] > 0 and stats["mean_simulate_s"] + stats["mean_chain_s"] > 0.0002
    assert 0 < parser.stats.frames_missing <= stats["frames_skipped"] + stats["frames_dropped"]
    for f in frames[1:]:
        assert f.stats.inter_frame_processing_margin_s == 0.0
        assert f.stats.inter_frame_cpu_load_percent > 100.0
        _check_target(f.cloud, f.frame_number, cfg, pinned=True)  # frames after skipped ones are still right


def test_a_failing_scene_stops_the_stream_without_a_hang(cfg):
    def broken(frame, cfg):
        raise RuntimeError("scene failed")

    with EmulatedBoard(scene=broken) as emu:
        with Board(emu.cli_port) as board, serial.Serial(emu.data_port, 921600, timeout=0.05) as data:
            board.configure(cfg, start=True)
            from fmcw.errors import HardwareError

            with pytest.raises(HardwareError, match="no data-port packet"):
                list(read_frames(data, cfg, max_frames=1, idle_timeout_s=0.5))
            assert "scene failed" in emu.error and not emu.running
            board.sensor_stop()


def test_board_stream_cli_against_the_emulator(cfg, tmp_path, capsys):
    path = tmp_path / "default.cfg"
    cfg.write(path)
    out = tmp_path / "points.npz"
    with EmulatedBoard(scene=_target(), seed=4) as emu:
        rc = main(["board", "stream", "--port", emu.data_port, "--cli-port", emu.cli_port, "--cfg", str(path),
                   "--frames", "4", "--idle-timeout", "10", "-o", str(out)])
    assert rc == 0
    text = capsys.readouterr().out
    assert "wrote 4 frames" in text and "0 bytes dropped" in text
    clouds = load_npz(out)
    assert [c.frame for c in clouds] == sorted(c.frame for c in clouds) and len(clouds) == 4
    for c in clouds:
        _check_target(c, c.frame, cfg)


def test_emulate_board_cli(cfg, tmp_path, capsys):
    """``fmcw emulate board --cfg --point`` (in a thread of this process), read through ``read_frames``."""
    path = tmp_path / "default.cfg"
    cfg.write(path)
    result = []
    argv = ["emulate", "board", "--cfg", str(path), "--point", "2.0,0.5,20,0,0", "--seed", "3", "--seconds", "2"]
    thread = threading.Thread(target=lambda: result.append(main(argv)), daemon=True)
    thread.start()
    text = ""
    deadline = time.monotonic() + 60.0
    while "streaming" not in text:
        assert thread.is_alive() and time.monotonic() < deadline, "fmcw emulate board printed no ports"
        time.sleep(0.02)
        text += capsys.readouterr().out
    data_port = text.split("data port:", 1)[1].split()[0]
    with serial.Serial(data_port, 921600, timeout=0.05) as data:
        parser = UartParser(cfg)
        frames = list(read_frames(data, cfg, max_frames=4, parser=parser, idle_timeout_s=10.0))
    thread.join(30.0)
    assert result == [0]
    assert parser.stats.packets_corrupt == 0 and len(frames) == 4
    for f in frames:
        _check_target(f.cloud, f.frame_number, cfg)
    err = capsys.readouterr().err
    assert "frames sent" in err and "skipped (the emulator was too slow)" in err
