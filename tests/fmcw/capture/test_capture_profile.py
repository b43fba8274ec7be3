"""The profile travels with the capture (issue 11, section 2): written beside it, found again, or a refusal.

Round trips through the command line (simulate -> process, export -> info, record -> info) with no
``--cfg``; refusals with exit 2 and one line naming the file (no profile, a size that does not fit,
a ``.cfg`` given as the capture, no complete frame); the registry's real capture found by content.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from fmcw.capture import (FrameLayout, find_capture_profile, open_capture_with_profile, write_capture,
                          write_capture_profile)
from fmcw.capture.profile import check_capture_input, profile_copy_path, sidecar_path
from fmcw.cli import main
from fmcw.config import RadarConfig
from fmcw.errors import CaptureError
from fmcw.pointcloud import load_npz

C = 299_792_458.0


@pytest.fixture(scope="module")
def odd_cfg(tmp_path_factory):
    """A profile unlike the packaged one: 16 loops, 64 samples, 30 MHz/us, I first."""
    cfg = RadarConfig.default().replace(n_loops=16, n_samples=64, slope_hz_per_s=30e12, iq_swap=False)
    path = tmp_path_factory.mktemp("cfg") / "odd.cfg"
    cfg.write(path)
    return path, RadarConfig.from_file(path)


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory, odd_cfg):
    """``fmcw simulate`` with that profile: point targets at 2.0 m and 3.5 m, moving (clutter removal keeps them)."""
    cfg_path, _ = odd_cfg
    out = tmp_path_factory.mktemp("sim") / "run"
    assert main(["simulate", "--cfg", str(cfg_path), "--scene", "point", "--point", "2.0,1.0,10",
                 "--point", "3.5,-1.0,-20", "--frames", "3", "--no-clutter", "--no-noise", "--seed", "1",
                 "-o", str(out), "--quiet"]) == 0
    return out


def _frames(cfg, n, seed=0):
    lay = FrameLayout.from_config(cfg)
    return np.random.default_rng(seed).integers(-2000, 2000, (n,) + lay.shape).astype(np.int16)


def _refused(capsys, argv, *words):
    """The command exits 2 with one line on stderr that names each of ``words``."""
    assert main([str(a) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    for w in words:
        assert str(w) in err, (w, err)
    return err


# ------------------------------------------------------------ round trips
def test_simulate_then_process_without_cfg_finds_the_targets(sim_dir, odd_cfg, tmp_path, capsys):
    _, cfg = odd_cfg
    cap = sim_dir / "R-1" / "adc_data.bin"
    assert sidecar_path(cap).is_file() and profile_copy_path(cap).is_file()
    assert RadarConfig.from_file(profile_copy_path(cap)) == cfg
    scene = json.loads((sim_dir / "scene.json").read_text())
    assert scene["radars"][0]["capture"]["sidecar"] == "R-1/adc_data.bin.json"
    out = tmp_path / "p.npz"
    assert main(["process", str(cap), "-o", str(out)]) == 0
    assert "profile: sidecar" in capsys.readouterr().err
    # range resolution c / (2 B) of the sampled bandwidth, B = slope * N / Fs
    res_m = C / (2 * cfg.slope_hz_per_s * cfg.n_samples / cfg.sample_rate_hz)
    clouds = load_npz(out)
    assert len(clouds) == 3
    for cloud in clouds:
        got = np.sort(cloud.range_m)
        for want in (2.0, 3.5):
            assert np.min(np.abs(got - want)) < res_m, (want, got)


def test_export_then_info_without_cfg(sim_dir, odd_cfg, tmp_path, capsys):
    _, cfg = odd_cfg
    out = tmp_path / "frames.npy"
    assert main(["capture", "export", str(sim_dir / "R-2" / "adc_data.bin"), "--frames", "1:3", "-o", str(out),
                 "--quiet"]) == 0
    assert RadarConfig.from_file(profile_copy_path(out)) == cfg
    assert main(["capture", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["format"] == "npy" and info["n_frames"] == 2
    assert info["frame_shape"] == [cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples]
    assert info["profile"]["kind"] == "sidecar"
    # the array against another profile: refused as a contradiction of its sidecar, and, when that is
    # overridden on purpose, because its shape does not fit (both shapes named)
    other = tmp_path / "other.cfg"
    RadarConfig.default().write(other)
    _refused(capsys, ["capture", "info", out, "--cfg", other], out, f"--cfg {other}", "frames.npy.json",
             "--cfg-overrides-sidecar")
    _refused(capsys, ["capture", "info", out, "--cfg", other, "--cfg-overrides-sidecar"], out,
             "(2, 16, 2, 4, 64)", "128, 2, 4, 128")


def test_info_and_plot_use_the_sidecar(sim_dir, odd_cfg, tmp_path, capsys):
    _, cfg = odd_cfg
    cap = sim_dir / "R-1" / "adc_data.bin"
    assert main(["capture", "info", str(cap), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["n_frames"], info["n_complete_frames"], info["frame_bytes"]) == (3, 3, cfg.frame_bytes)
    assert info["profile"]["kind"] == "sidecar" and "adc_data.bin.json" in info["cfg"]
    png = tmp_path / "rd.png"
    assert main(["plot", str(cap), "--kind", "range", "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("command", [["process", "{cap}", "-o", "{tmp}/p.npz", "--quiet"],
                                     ["plot", "{cap}", "--kind", "range", "-o", "{tmp}/r.png"],
                                     ["capture", "info", "{cap}", "--json"],
                                     ["capture", "export", "{cap}", "-o", "{tmp}/f.npy", "--quiet"],
                                     ["archive", "process", "{cap}", "-o", "{tmp}/a.parquet", "--engine",
                                      "serial", "--quiet"]])
def test_a_cfg_that_contradicts_the_sidecar_is_refused_naming_both(command, sim_dir, odd_cfg, tmp_path, capsys):
    """A --cfg unlike the capture's own profile would decode garbage: exit 2, naming both profiles, nothing
    written; --cfg-overrides-sidecar accepts it on purpose and says so."""
    if command[0] == "archive":
        pytest.importorskip("pyarrow")
    _, cfg = odd_cfg
    cap = sim_dir / "R-1" / "adc_data.bin"
    other = tmp_path / "other.cfg"
    RadarConfig.default().replace(n_loops=8, n_samples=64).write(other)
    argv = [a.format(cap=cap, tmp=tmp_path) for a in command] + ["--cfg", str(other)]
    err = _refused(capsys, argv, cap, f"--cfg {other}", "R-1/adc_data.bin.json",
                   "8 loops x 2 TX x 4 RX x 64", f"{cfg.n_loops} loops x 2 TX x 4 RX x {cfg.n_samples}",
                   "--cfg-overrides-sidecar")
    assert "contradicts" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["other.cfg"]
    assert main(argv + ["--cfg-overrides-sidecar"]) == 0
    captured = capsys.readouterr()
    assert "differs from the capture's own" in captured.err and "--cfg-overrides-sidecar" in captured.err
    if command[:2] == ["capture", "info"]:
        assert json.loads(captured.out)["profile"]["kind"] == "given"


def test_a_cfg_equal_to_the_sidecar_is_accepted_silently(sim_dir, odd_cfg, capsys):
    cfg_path, _ = odd_cfg
    assert main(["capture", "info", str(sim_dir / "R-1" / "adc_data.bin"), "--cfg", str(cfg_path), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["profile"]["kind"] == "given" and "warning" not in captured.err


def test_older_sidecars_stay_readable(sim_dir, odd_cfg, tmp_path):
    """scene.json (fmcw simulate) and record.json (fmcw capture record) from before the per-capture sidecar."""
    _, cfg = odd_cfg
    old = tmp_path / "old"
    shutil.copytree(sim_dir, old)
    cap = old / "R-1" / "adc_data.bin"
    sidecar_path(cap).unlink()
    profile_copy_path(cap).unlink()
    prof = find_capture_profile(cap)
    assert prof.kind == "scene.json" and prof.config == cfg
    rec = tmp_path / "rec"
    rec.mkdir()
    path = write_capture(rec / "adc_data.bin", _frames(cfg, 1), cfg)[0]
    (rec / "record.json").write_text(json.dumps({"format": "fmcw-record-sidecar", "version": 1,
                                                 "capture": {"format": "studio", "files": ["adc_data.bin"]},
                                                 "config": {"text": cfg.to_text(), "source": "x"}}))
    prof = find_capture_profile(path)
    assert prof.kind == "record.json" and prof.config == cfg
    # a record.json of other files is not this capture's
    (rec / "record.json").write_text(json.dumps({"format": "fmcw-record-sidecar", "version": 1,
                                                 "capture": {"format": "studio", "files": ["other.bin"]},
                                                 "config": {"text": cfg.to_text(), "source": "x"}}))
    with pytest.raises(CaptureError, match="no chirp profile"):
        find_capture_profile(path)


def test_record_writes_the_profile_beside_the_capture(tmp_path, capsys):
    from hw.dca1000 import DCA1000, DataReceiver, record
    from hw.emulator import EmulatedDCA1000

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64)
    frames = list(_frames(cfg, 2, seed=5))
    with DataReceiver("127.0.0.1", 0) as rx:
        with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=rx.address, rate_mbps=100) as emu:
            with DCA1000("127.0.0.1", "127.0.0.1", config_port=emu.address[1], host_config_port=0) as dca:
                result = record(tmp_path, cfg, n_frames=2, dca=dca, receiver=rx, format="studio")
    meta = json.loads(result.sidecar.read_text())
    assert meta["profile"] == {"file": "adc_data.bin.cfg", "sidecar": "adc_data.bin.json"}
    cap, prof = open_capture_with_profile(result.path)
    with cap:
        assert prof.kind == "sidecar" and prof.config == cfg and prof.stream_bytes == 2 * cfg.frame_bytes
        np.testing.assert_array_equal(cap[1], frames[1])


# --------------------------------------------------------------- refusals
def test_no_profile_is_refused_everywhere(tmp_path, capsys, odd_cfg):
    _, cfg = odd_cfg
    path = write_capture(tmp_path / "adc_data.bin", _frames(cfg, 2), cfg)[0]
    for argv in (["process", path, "-o", tmp_path / "p.npz"], ["plot", path, "-o", tmp_path / "f.png"],
                 ["capture", "info", path], ["capture", "export", path, "-o", tmp_path / "e.npy"]):
        _refused(capsys, argv, path, "no chirp profile", "adc_data.bin.json", "--cfg")
    assert not (tmp_path / "p.npz").exists() and not (tmp_path / "e.npy").exists()
    # the flat stream needs no profile, and says so
    assert main(["capture", "export", str(path), "--flat", "-o", str(tmp_path / "flat.npy"), "--quiet"]) == 0
    assert np.load(tmp_path / "flat.npy").shape == (2 * cfg.frame_bytes // 4,)


def test_a_size_that_differs_from_the_sidecar_is_refused_with_the_numbers(tmp_path, capsys, odd_cfg):
    _, cfg = odd_cfg
    fb = cfg.frame_bytes
    path = write_capture(tmp_path / "adc_data.bin", _frames(cfg, 3), cfg)[0]
    write_capture_profile(path, cfg, capture_format="studio", files=[path], n_frames=3)
    with open(path, "ab") as f:
        f.write(bytes(1000))  # something appended
    err = _refused(capsys, ["process", path, "-o", tmp_path / "p.npz"], path, f"{fb} bytes per frame",
                   "3 whole frames + 1000 bytes", "1000 bytes in excess")
    assert str(3 * fb + 1000) in err and str(3 * fb) in err
    data = path.read_bytes()
    path.write_bytes(data[: 2 * fb + 500])  # cut short
    _refused(capsys, ["capture", "info", path], path, "2 whole frames + 500 bytes", f"{fb - 500} bytes short")


def test_no_complete_frame_is_refused_with_the_shortfall(tmp_path, capsys, odd_cfg):
    cfg_path, cfg = odd_cfg
    path = tmp_path / "short.bin"
    path.write_bytes(_frames(cfg, 1).tobytes()[: cfg.frame_bytes - 96])
    for argv in (["process", path, "--cfg", cfg_path, "-o", tmp_path / "p.npz"],
                 ["capture", "export", path, "--cfg", cfg_path, "-o", tmp_path / "e.npy"],
                 ["capture", "info", path, "--cfg", cfg_path]):
        _refused(capsys, argv, path, "no complete frame", f"{cfg.frame_bytes} bytes per frame", "96 bytes short")


def test_a_profile_given_as_the_capture_is_refused(tmp_path, capsys, odd_cfg):
    cfg_path, _ = odd_cfg
    renamed = tmp_path / "adc_data.bin"  # detected by content, not by name
    shutil.copy(cfg_path, renamed)
    for f in (cfg_path, renamed):
        for argv in (["process", f, "-o", tmp_path / "p.npz"], ["capture", "info", f, "--cfg", cfg_path],
                     ["capture", "export", f, "--flat", "-o", tmp_path / "e.npy"],
                     ["plot", f, "-o", tmp_path / "x.png"]):
            _refused(capsys, argv, f, "a chirp profile", "--cfg")
    side = tmp_path / "x.json"
    side.write_text('{"format": "fmcw-capture-profile"}')
    _refused(capsys, ["process", side, "-o", tmp_path / "p.npz"], side, "JSON")


def test_raw_adc_is_not_mistaken_for_text(odd_cfg, tmp_path):
    _, cfg = odd_cfg
    path = tmp_path / "a.bin"
    path.write_bytes((_frames(cfg, 1) // 64).tobytes())  # quiet ADC data
    check_capture_input(path)


def test_a_changed_or_missing_profile_copy_is_refused(tmp_path, odd_cfg, capsys):
    _, cfg = odd_cfg
    path = write_capture(tmp_path / "adc_data.pcap", _frames(cfg, 2), cfg, format="pcap")[0]
    write_capture_profile(path, cfg, capture_format="pcap")
    copy = profile_copy_path(path)
    copy.write_text(copy.read_text().replace("frameCfg 0 1 16", "frameCfg 0 1 8"))
    _refused(capsys, ["capture", "info", path], copy, "changed since the capture was written", "--cfg")
    copy.unlink()
    _refused(capsys, ["capture", "info", path], path, "adc_data.pcap.cfg", "missing", "--cfg")


# ------------------------------------------------------ the registry's capture
def test_registry_raw_capture_needs_no_cfg(data_file, tmp_path, capsys):
    raw = data_file("raw/xwr16xx_2tx4rx_128s_255loops.bin")
    out = tmp_path / "raw.npz"
    assert main(["process", str(raw), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert "registry raw-xwr16xx" in err and "raw_xwr16xx.cfg" in err and "12942 trailing bytes" in err
    assert len(load_npz(out)) == 4
    prof = find_capture_profile(raw)
    assert prof.kind == "registry"
    c = prof.config
    assert (c.start_frequency_hz, c.slope_hz_per_s, c.n_samples, c.sample_rate_hz, c.n_loops, c.n_tx, c.n_rx,
            c.iq_swap) == (77e9, pytest.approx(21.002e12), 128, 4e6, 255, 2, 4, False)
    # recognised by content wherever it lies; a file with the same name and other bytes is not
    copy = tmp_path / "elsewhere.bin"
    shutil.copy(raw, copy)
    assert find_capture_profile(copy).kind == "registry"
    fake = tmp_path / "xwr16xx_2tx4rx_128s_255loops.bin"
    data = bytearray(raw.read_bytes())
    data[100] ^= 1
    fake.write_bytes(bytes(data))
    _refused(capsys, ["process", fake, "-o", tmp_path / "f.npz"], fake, "no chirp profile")
