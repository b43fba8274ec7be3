"""``fmcw board parse``: recordings of the demo's data port, as real ones look.

The recordings here are written by :func:`_ti_packet`, a writer of TI's
documented packet format that shares nothing with :mod:`hw.uart` (TI:
``MmwDemo_output_message_header_t`` in the SDK's ``mmw_output.h``; "Understanding
the Out of Box Demo Data Output", mmwave_industrial_toolbox). Real recordings
begin and end inside a packet; SDK 3.6 xWR16xx/xWR18xx packets carry TLVs
1, 7, 2, 6, 9 at 100 ms frames; SDK 2.1 xWR16xx packets carry TLVs 1, 2, 6 with
Q-format points.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

import numpy as np
import pytest

from fmcw.errors import CaptureError, FmcwError
from fmcw.pointcloud import load_npz, read_provenance
from hw.uart import parse_recording

MAGIC = struct.pack("<4H", 0x0102, 0x0304, 0x0506, 0x0708)
SDK_3_6 = (3 << 24) | (6 << 16) | (0 << 8) | 4
SDK_2_1 = (2 << 24) | (1 << 16) | (0 << 8) | 4
XWR16XX, XWR18XX, XWR14XX = 0xA1642, 0xA1843, 0xA1443
DSP_HZ = 600e6  # C674x DSP clock of xWR16xx/18xx: timeCpuCycles


def _ti_packet(version, platform, frame, tlvs, num_obj, *, subframe=0, cycles=0, header36=False):
    """One packet in TI's layout: header, TLVs (type, length of the value, value), zeros to 32 bytes."""
    body = b"".join(struct.pack("<II", t, len(v)) + v for t, v in tlvs)
    head_len = 36 if header36 else 40
    total = -(-(head_len + len(body)) // 32) * 32
    fields = [version, total, platform, frame, cycles & 0xFFFFFFFF, num_obj, len(tlvs)]
    if not header36:
        fields.append(subframe)
    head = MAGIC + struct.pack(f"<{len(fields)}I", *fields)
    return head + body + bytes(total - head_len - len(body))


def _sdk36_packet(platform, frame, rng):
    """TLVs 1 (x, y, z, v float32), 7 (snr, noise int16 in 0.1 dB), 2 (256 Q9 bins), 6 (stats), 9 (temperature)."""
    n = int(rng.integers(1, 12))
    pts = rng.uniform([-3, 0.5, -1, -2], [3, 8, 1, 2], size=(n, 4)).astype("<f4")
    side = np.stack([rng.integers(50, 400, n), rng.integers(100, 700, n)], axis=1).astype("<i2")
    profile = rng.integers(0, 40000, 256).astype("<u2")
    stats = struct.pack("<6I", 1500, 2100, 95000, 30, 41, 12)
    temp = struct.pack("<iI10h", 0, 1000 + frame, 40, 41, 41, 42, 44, 45, 45, 39, 38, 38)
    tlvs = [(1, pts.tobytes()), (7, side.tobytes()), (2, profile.tobytes()), (6, stats), (9, temp)]
    return _ti_packet(SDK_3_6, platform, frame, tlvs, n, cycles=int(frame * 0.1 * DSP_HZ)), pts, side


def _sdk36_recording(platform, frames, rng, *, lead=300, tail=123):
    """A recording that starts ``lead`` bytes before the end of a packet and ends ``tail`` bytes into one."""
    before, _, _ = _sdk36_packet(platform, frames[0] - 1, rng)
    while len(before) < lead:  # a longer packet so that the lead is all of its tail
        before, _, _ = _sdk36_packet(platform, frames[0] - 1, rng)
    packets, truth = [], []
    for k in frames:
        pkt, pts, side = _sdk36_packet(platform, k, rng)
        packets.append(pkt)
        truth.append((k, pts, side))
    after, _, _ = _sdk36_packet(platform, frames[-1] + 1, rng)
    assert MAGIC not in before[-lead:]
    return before[-lead:] + b"".join(packets) + after[:tail], truth


def _check_points(rec, truth):
    assert [c.frame for c in rec.clouds] == [k for k, _, _ in truth]
    for cloud, (_, pts, side) in zip(rec.clouds, truth):
        np.testing.assert_array_equal(cloud.x_m, pts[:, 0])
        np.testing.assert_array_equal(cloud.y_m, pts[:, 1])
        np.testing.assert_array_equal(cloud.z_m, pts[:, 2])
        np.testing.assert_array_equal(cloud.velocity_mps, pts[:, 3])
        np.testing.assert_allclose(cloud.snr_db, side[:, 0] / 10.0, rtol=1e-6)
        np.testing.assert_allclose(cloud.power_db, (side[:, 0] + side[:, 1]) / 10.0, rtol=1e-6)


@pytest.mark.parametrize("platform,name,chunk", [(XWR16XX, "xWR16xx", 1 << 16), (XWR18XX, "xWR18xx", 7)])
def test_sdk36_recording_starting_and_ending_mid_packet(tmp_path, platform, name, chunk):
    rng = np.random.default_rng(platform)
    data, truth = _sdk36_recording(platform, list(range(100, 112)), rng, lead=300, tail=123)
    path = tmp_path / "rec.dat"
    path.write_bytes(data)
    rec = parse_recording(path, chunk_bytes=chunk)
    _check_points(rec, truth)
    s = rec.summary()
    assert s["bytes_dropped"] == 300 + 123
    assert s["n_frames"] == 12 and s["frames_missing"] == 0
    assert s["n_points"] == sum(len(p) for _, p, _ in truth)
    assert (s["first_frame_number"], s["last_frame_number"]) == (100, 111)
    assert s["platform"] == name and s["sdk_version"] == "3.6.0.4"
    assert s["sources"]["velocity_mps"] == ["TLV 1 float32 velocity (computed on the chip)"]
    assert s["sources"]["range_bin"] == ["-1: no profile (--cfg)"]
    assert all((c.range_bin == -1).all() for c in rec.clouds)


def test_recording_ending_inside_the_header(tmp_path):
    rng = np.random.default_rng(3)
    data, truth = _sdk36_recording(XWR18XX, [5, 6, 7], rng, lead=17, tail=20)
    path = tmp_path / "rec.dat"
    path.write_bytes(data)
    rec = parse_recording(path)
    _check_points(rec, truth)
    assert rec.stats.bytes_dropped == 17 + 20


def test_frame_number_gaps_and_garbage_between_packets(tmp_path):
    rng = np.random.default_rng(4)
    garbage = bytes(rng.integers(0, 256, 500, dtype=np.uint8)) + MAGIC[:6]  # a magic word's start, then none
    parts, truth = [], []
    for k in (10, 11, 14, 15, 20):
        pkt, pts, side = _sdk36_packet(XWR16XX, k, rng)
        parts.append(pkt)
        truth.append((k, pts, side))
    data = parts[0] + garbage + parts[1] + parts[2] + b"\x00" * 33 + parts[3] + parts[4]
    path = tmp_path / "rec.dat"
    path.write_bytes(data)
    rec = parse_recording(path)
    _check_points(rec, truth)
    assert rec.stats.frames_missing == 2 + 4
    assert rec.stats.bytes_dropped == len(garbage) + 33


def test_corrupt_length_and_overrunning_tlv_resync(tmp_path):
    rng = np.random.default_rng(5)
    pkts = [_sdk36_packet(XWR16XX, k, rng) for k in range(1, 5)]
    bad_len = bytearray(pkts[1][0])
    struct.pack_into("<I", bad_len, 12, 0x7FFFFFF0)  # totalPacketLen far beyond any packet
    bad_tlv = bytearray(pkts[2][0])
    struct.pack_into("<I", bad_tlv, 44, 60000)  # TLV 1 claims more than the packet holds
    data = pkts[0][0] + bytes(bad_len) + bytes(bad_tlv) + pkts[3][0]
    path = tmp_path / "rec.dat"
    path.write_bytes(data)
    rec = parse_recording(path)
    assert [c.frame for c in rec.clouds] == [1, 4]
    assert rec.stats.bytes_dropped == len(bad_len) + len(bad_tlv)
    assert rec.stats.packets_corrupt == 2 and rec.stats.frames_missing == 2


def _sdk21_points(objs, q):
    """TLV 1 of SDK 2.x: uint16 numDetetedObj, uint16 xyzQFormat, then rangeIdx, dopplerIdx, peakVal, x, y, z."""
    return struct.pack("<HH", len(objs), q) + b"".join(struct.pack("<HhHhhh", *o) for o in objs)


def _sdk21_recording():
    # (rangeIdx, dopplerIdx, peakVal, x, y, z) in Q9: x = 256/512 = 0.5 m, y = 1024/512 = 2.0 m, ...
    a = [(40, -3, 1200, 256, 1024, -128), (100, 5, 800, -640, 2560, 64)]
    # the same place in Q10 in the next packet: the Q format is the packet's, not a constant
    b = [(46, 0, 999, 512, 2048, 0)]
    stats = struct.pack("<6I", 2000, 3000, 30000, 20, 50, 10)
    profile = np.arange(256, dtype="<u2").tobytes()
    p1 = _ti_packet(SDK_2_1, XWR16XX, 7, [(1, _sdk21_points(a, 9)), (2, profile), (6, stats)], 2)
    p2 = _ti_packet(SDK_2_1, XWR16XX, 8, [(1, _sdk21_points(b, 10)), (2, profile), (6, stats)], 1)
    return p1[-200:] + p1 + p2 + p2[:50], 200 + 50


def test_sdk21_q_format_points_without_profile(tmp_path):
    data, dropped = _sdk21_recording()
    path = tmp_path / "sdk21.dat"
    path.write_bytes(data)
    rec = parse_recording(path)
    assert rec.stats.bytes_dropped == dropped
    first, second = rec.clouds
    np.testing.assert_array_equal(first.x_m, [0.5, -1.25])
    np.testing.assert_array_equal(first.y_m, [2.0, 5.0])
    np.testing.assert_array_equal(first.z_m, [-0.25, 0.125])
    np.testing.assert_array_equal(second.xyz, [[0.5, 2.0, 0.0]])
    np.testing.assert_array_equal(first.range_bin, [40, 100])
    np.testing.assert_array_equal(first.doppler_bin, [-3, 5])
    assert np.isnan(first.velocity_mps).all() and np.isnan(second.velocity_mps).all()
    s = rec.summary()
    assert s["sdk_version"] == "2.1.0.4" and s["platform"] == "xWR16xx"
    assert any(t.startswith("NaN") for t in s["sources"]["velocity_mps"])
    assert sorted(s["sources"]["xyz_m"]) == ["TLV 1 int16 x, y, z / 2^10 (xyzQFormat 10 from the packet)",
                                            "TLV 1 int16 x, y, z / 2^9 (xyzQFormat 9 from the packet)"]
    with pytest.raises(CaptureError, match="needs the profile|need the profile"):
        parse_recording(path, require_velocity=True)


def _rospkg_profile():
    root = os.environ.get("FMCW_DATA")
    path = Path(root or "/nonexistent") / "cfg" / "ti_mmwave_rospkg" / "1642es2_short_range.cfg"
    if not path.is_file():
        pytest.skip(f"real SDK 2.x profile {path} is absent (set FMCW_DATA)")
    return path


def test_sdk21_velocity_from_the_profile(tmp_path):
    from fmcw.config import load_config

    cfg_path = _rospkg_profile()
    data, _ = _sdk21_recording()
    path = tmp_path / "sdk21.dat"
    path.write_bytes(data)
    rec = parse_recording(path, load_config(cfg_path), profile=str(cfg_path))
    # TI's tool wrote "Doppler resolution: 0.615 m/s" into this profile's header
    np.testing.assert_allclose(rec.clouds[0].velocity_mps, [-3 * 0.615, 5 * 0.615], rtol=1e-3)
    assert rec.clouds[1].velocity_mps[0] == 0.0
    np.testing.assert_array_equal(rec.clouds[0].range_bin, [40, 100])  # from the packet, not recomputed
    assert any("m/s per Doppler bin" in t for t in rec.summary()["sources"]["velocity_mps"])


def test_sdk1_xwr14xx_36_byte_header_and_unsigned_doppler(tmp_path):
    cfg_path = _rospkg_profile()  # 16 Doppler bins: index 14 is -2
    from fmcw.config import load_config

    v10 = 1 << 24  # SDK 1.0.0.0: dopplerIdx unsigned in FFT order
    objs = [(10, 14, 100, 0, 512, 0), (11, 2, 100, 512, 512, 0)]
    pkt = _ti_packet(v10, XWR14XX, 3, [(1, _sdk21_points(objs, 9))], 2, header36=True)
    path = tmp_path / "x14.dat"
    path.write_bytes(pkt)
    rec = parse_recording(path, load_config(cfg_path))
    np.testing.assert_array_equal(rec.clouds[0].doppler_bin, [-2, 2])
    assert rec.summary()["platform"] == "xWR14xx" and rec.stats.bytes_dropped == 0
    # without the profile the sign of an unsigned index is unknown: no velocity
    assert np.isnan(parse_recording(path).clouds[0].velocity_mps).all()


# ------------------------------------------------------------------ the command


def _main(argv, capsys):
    from fmcw.cli import main

    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_json_keys_and_point_file(tmp_path, capsys):
    rng = np.random.default_rng(6)
    data, truth = _sdk36_recording(XWR16XX, [1, 2, 3, 5], rng)
    rec_path, out = tmp_path / "rec.dat", tmp_path / "points.npz"
    rec_path.write_bytes(data)
    code, stdout, _ = _main(["board", "parse", rec_path, "-o", out, "--json"], capsys)
    assert code == 0
    summary = json.loads(stdout)  # exactly one object
    for key in ("n_frames", "n_points", "bytes_dropped", "frames_missing", "platform", "sdk_version",
                "first_frame_number", "last_frame_number"):
        assert key in summary
    assert (summary["n_frames"], summary["frames_missing"], summary["bytes_dropped"]) == (4, 1, 300 + 123)
    assert (summary["first_frame_number"], summary["last_frame_number"]) == (1, 5)
    clouds = load_npz(out)
    assert [c.frame for c in clouds] == [1, 2, 3, 5]
    np.testing.assert_array_equal(clouds[3].x_m, truth[3][1][:, 0])
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left
    prov = read_provenance(out)
    assert prov["producer"] == "fmcw board parse" and prov["source"]["path"].endswith("rec.dat")
    assert prov["recording"]["sdk_version"] == summary["sdk_version"]
    assert prov["chain"]["on_chip"] is True and prov["chain"]["peak_grouping"] is None  # no --cfg: unknown


def test_cli_text_summary(tmp_path, capsys):
    data, _ = _sdk21_recording()
    rec_path = tmp_path / "rec.dat"
    rec_path.write_bytes(data)
    code, stdout, _ = _main(["board", "parse", rec_path, "-o", tmp_path / "p.npz"], capsys)
    assert code == 0 and "wrote 2 frames, 3 points" in stdout and "velocity_mps: NaN" in stdout


def _refused(argv, capsys, match):
    code, stdout, stderr = _main(argv, capsys)
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("fmcw: error:"), stderr
    assert match in lines[0], lines[0]
    return lines[0]


def test_cli_refusals(tmp_path, capsys):
    out = tmp_path / "p.npz"
    _refused(["board", "parse", tmp_path / "absent.dat", "-o", out], capsys, "does not exist")
    fifo = tmp_path / "pipe.dat"
    os.mkfifo(fifo)
    _refused(["board", "parse", fifo, "-o", out], capsys, "is a FIFO")
    cfg = tmp_path / "profile.cfg"
    cfg.write_text("sensorStop\nflushCfg\nchannelCfg 15 3 0\nprofileCfg 0 77 7 7 57 0 0 70 1 256 5209 0 0 30\n")
    _refused(["board", "parse", cfg, "-o", out], capsys, "is a chirp profile")
    noise = tmp_path / "noise.dat"
    noise.write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)))
    _refused(["board", "parse", noise, "-o", out], capsys, "no complete data-port packet in 5000 bytes")
    empty = tmp_path / "empty.dat"
    empty.write_bytes(b"")
    _refused(["board", "parse", empty, "-o", out], capsys, "no complete data-port packet")
    data, _ = _sdk21_recording()
    half = tmp_path / "half.dat"
    half.write_bytes(data[:300])  # one packet's tail and part of the next
    _refused(["board", "parse", half, "-o", out], capsys, "no complete data-port packet")
    sdk2 = tmp_path / "sdk2.dat"
    sdk2.write_bytes(data)
    _refused(["board", "parse", sdk2, "-o", out, "--require-velocity"], capsys, "--cfg")
    _refused(["board", "parse", sdk2, "-o", tmp_path / "no" / "p.npz"], capsys, "does not exist")
    _refused(["board", "parse", sdk2, "-o", tmp_path], capsys, "is a folder")
    _refused(["board", "parse", sdk2, "-o", out, "--max-points", "2"], capsys, "--max-points")
    assert not out.exists()


def test_library_refusals_are_fmcw_errors(tmp_path):
    with pytest.raises(FmcwError, match="does not exist"):
        parse_recording(tmp_path / "absent.dat")
    with pytest.raises(FmcwError, match="chunk_bytes"):
        list(__import__("hw.uart").uart.read_recording(tmp_path / "absent.dat", chunk_bytes=0))


@pytest.mark.parametrize("command", [["capture", "info", "{dat}"], ["capture", "info", "{dat}", "--flat"],
                                     ["capture", "export", "{dat}", "-o", "{tmp}/f.npy"],
                                     ["process", "{dat}", "-o", "{tmp}/p.npz"],
                                     ["process", "{dat}", "--cfg", "{cfg}", "-o", "{tmp}/p.npz"],
                                     ["plot", "{dat}", "--cfg", "{cfg}", "-o", "{tmp}/p.png"]])
def test_a_data_port_recording_given_to_a_capture_reader_is_named_as_such(command, tmp_path, capsys):
    """Issue 23: a .dat of the demo's data port is not raw ADC data: the capture readers recognise its magic
    word (even when the recording starts mid-packet) and point to `fmcw board parse`, which reads it."""
    from fmcw.cli import main
    from fmcw.config import RadarConfig

    data, truth = _sdk36_recording(XWR16XX, [1, 2, 3], np.random.default_rng(0), lead=300, tail=10)
    dat = tmp_path / "rec.dat"
    dat.write_bytes(data)
    cfg = tmp_path / "profile.cfg"
    RadarConfig.default().write(cfg)
    argv = [a.format(dat=dat, tmp=tmp_path, cfg=cfg) for a in command]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert f"{dat}: this is a data-port recording: use `fmcw board parse" in err
    assert "byte 300" in err  # where the first packet starts
    assert sorted(p.name for p in tmp_path.iterdir()) == ["profile.cfg", "rec.dat"]
    # the advice holds
    assert main(["board", "parse", str(dat), "-o", str(tmp_path / "points.npz")]) == 0
    assert len(load_npz(tmp_path / "points.npz")) == 3
