"""``fmcw capture info`` and ``fmcw capture export``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fmcw.capture import FrameLayout, adc_to_complex64, packetize, write_capture, write_packets
from fmcw.cli import main
from fmcw.cli.capture_cmd import parse_frames
from fmcw.config import RadarConfig
from fmcw.errors import ParameterError

JSON_KEYS = {"format", "n_frames", "n_complete_frames", "trailing_bytes", "lost_packets"}


def _info(capsys, *args):
    assert main(["capture", "info", *map(str, args), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def _frames(cfg, n, seed=0):
    lay = FrameLayout.from_config(cfg)
    rng = np.random.default_rng(seed)
    return rng.integers(-2000, 2000, (n,) + lay.shape).astype(np.int16)


def test_info_json_for_each_format(tmp_path, capsys, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 3)
    names = {"studio": "adc_data.bin", "cli": "r_Raw_0.bin", "packets": "r.dca", "pcap": "r.pcap"}
    for fmt, name in names.items():
        path = write_capture(tmp_path / name, frames, cfg, format=fmt)[0]
        info = _info(capsys, path, "--cfg", cfg_path)
        assert JSON_KEYS <= set(info)
        assert (info["format"], info["n_frames"], info["n_complete_frames"], info["trailing_bytes"],
                info["lost_packets"]) == (fmt, 3, 3, 0, 0)
        assert _info(capsys, path, "--cfg", cfg_path, "--format", fmt)["format"] == fmt


def test_info_reports_loss_and_truncation(tmp_path, capsys, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 3)
    stream = b"".join(FrameLayout.from_config(cfg).to_bytes(f) for f in frames)
    pk = packetize(stream[:-100], 1456)
    path = write_packets(tmp_path / "lossy.pcap", pk[:3] + pk[5:], "pcap")
    info = _info(capsys, path, "--cfg", cfg_path)
    assert (info["n_frames"], info["n_complete_frames"], info["trailing_bytes"], info["lost_packets"]) == \
        (3, 2, cfg.frame_bytes - 100, 2)
    assert info["damaged_frames"] == [0]
    assert main(["capture", "info", str(path), "--cfg", str(cfg_path)]) == 0
    text = capsys.readouterr().out
    assert "lost packets    2" in text and "2 complete" in text and "warning: the last frame is truncated" in text


def test_info_needs_a_profile_and_errors(tmp_path, capsys):
    """No packaged default: a capture without --cfg or a sidecar is refused, naming what it needs."""
    path = write_capture(tmp_path / "adc_data.bin", np.zeros((1,) + FrameLayout.from_config(
        RadarConfig.default()).shape, np.int16), RadarConfig.default())[0]
    assert main(["capture", "info", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "adc_data.bin.json" in err and "--cfg" in err
    assert main(["capture", "info", str(path), "--flat", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["n_frames"] is None and info["profile"] is None
    assert info["stream_bytes"] == RadarConfig.default().frame_bytes
    assert main(["capture", "info", str(tmp_path / "absent.bin")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "empty.bin").write_bytes(b"")
    assert main(["capture", "info", str(tmp_path / "empty.bin")]) == 2
    assert "empty" in capsys.readouterr().err


def test_export_frames_and_ranges(tmp_path, capsys, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 4, seed=2)
    path = write_capture(tmp_path / "r.dca", frames, cfg, format="packets")[0]
    out = tmp_path / "all.npy"
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "-o", str(out)]) == 0
    arr = np.load(out, allow_pickle=False)
    assert arr.dtype == np.complex64 and arr.shape == (4, cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples)
    assert (arr == adc_to_complex64(frames)).all()
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--frames", "1:3", "-o", str(out)]) == 0
    assert (np.load(out) == adc_to_complex64(frames[1:3])).all()
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--frames", "-1", "-o", str(out)]) == 0
    assert (np.load(out) == adc_to_complex64(frames[3:])).all()
    assert "wrote" in capsys.readouterr().err
    # I/Q order override: Q taken as I
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--iq-order", "q-first",
                 "--frames", "0", "-o", str(out)]) == 0
    assert (np.load(out)[0] == adc_to_complex64(frames[0][..., ::-1])).all()
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--frames", "x:y", "-o", str(out)]) == 2


def test_export_flat_stream_and_partial_frame(tmp_path, capsys, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 2, seed=4)
    lay = FrameLayout.from_config(cfg)
    stream = b"".join(lay.to_bytes(f) for f in frames)
    path = tmp_path / "cut.bin"
    path.write_bytes(stream[: lay.frame_bytes + 1000])
    out = tmp_path / "flat.npy"
    assert main(["capture", "export", str(path), "--flat", "-o", str(out), "--quiet"]) == 0
    flat = np.load(out)
    assert flat.shape == ((lay.frame_bytes + 1000) // 4,) and flat.dtype == np.complex64
    assert (flat[: lay.frame_words // 2] == adc_to_complex64(frames[0]).reshape(-1)).all()
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "-o", str(out)]) == 0
    assert np.load(out).shape[0] == 1
    assert "truncated last frame" in capsys.readouterr().err
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--allow-partial", "-o", str(out)]) == 0
    assert np.load(out).shape[0] == 2
    assert main(["capture", "export", str(path), "--frames", "0:1", "-o", str(out)]) == 2  # needs a profile
    assert main(["capture", "export", str(path), "--flat", "--frames", "0:1", "-o", str(out)]) == 2
    assert main(["capture", "export", str(path), "--cfg", str(cfg_path), "--frames", "5:2", "-o", str(out)]) == 2
    assert "selects none" in capsys.readouterr().err


def test_real_files_through_the_cli(data_file, tmp_path, capsys):
    pcap = data_file("pcap/dca1000_one_frame.pcap")
    profile = data_file("pcap/xwr18xx_profile.cfg")
    # 16384 bytes of ADC data; the profile's frame is 16 loops x 2 TX x 4 RX x 256 samples x 4 bytes
    assert main(["capture", "info", str(pcap), "--cfg", str(profile)]) == 2
    err = capsys.readouterr().err
    assert "no complete frame" in err and "131072 bytes per frame" in err and f"{131072 - 16384} bytes short" in err
    info = _info(capsys, pcap, "--flat", "--iq-order", "q-first")
    assert (info["format"], info["stream_bytes"], info["lost_packets"], info["iq_order"]) == \
        ("pcap", 16384, 0, "q-first")
    out = tmp_path / "flat.npy"
    assert main(["capture", "export", str(pcap), "--flat", "--iq-order", "q-first", "-o", str(out)]) == 0
    assert np.load(out).shape == (4096,)
    info = _info(capsys, data_file("pcap/dca1000_config_commands.pcap"), "--flat")
    assert info["stream_bytes"] == 0 and info["warnings"]
    raw = data_file("raw/xwr16xx_2tx4rx_128s_255loops.bin")
    info = _info(capsys, raw)  # the registry's profile, found by the file's size and SHA-256
    assert info["profile"]["kind"] == "registry" and "raw_xwr16xx.cfg" in info["cfg"]
    assert (info["n_frames"], info["n_complete_frames"], info["trailing_bytes"]) == (5, 4, 4_190_862 - 4 * 1_044_480)


def test_parse_frames():
    assert parse_frames(None, 3) == range(3)
    assert parse_frames("::2", 5) == range(0, 5, 2)
    assert parse_frames("2:", 5) == range(2, 5)
    with pytest.raises(ParameterError, match="outside"):
        parse_frames("7", 5)
    with pytest.raises(ParameterError, match="not a frame range"):
        parse_frames("1:2:3:4", 5)
