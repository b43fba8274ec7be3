"""Lossless compressed captures (issue 25): the codec, the block format, damage, and every reader."""

from __future__ import annotations

import hashlib
import json
import struct

import numpy as np
import pytest

from fmcw.capture import FrameLayout, detect_format, open_capture, open_capture_with_profile, write_capture
from fmcw.capture import compressed as cz
from fmcw.capture.compressed import READ_AHEAD_BLOCKS, CompressedBlockError, CompressedStream, CompressedWriter
from fmcw.cli import main
from fmcw.config import RadarConfig

REAL = "raw/xwr16xx_2tx4rx_128s_255loops.bin"


def _frames(cfg, n, seed=0):
    lay = FrameLayout.from_config(cfg)
    rng = np.random.default_rng(seed)
    return rng.normal(0, 200, (n,) + lay.shape).astype(np.int16)


def _one_frame_blocks(path, cfg, n):
    """``n`` random frames (:func:`_frames`) written to ``path``, one per block; returns them."""
    frames = _frames(cfg, n)
    layout = FrameLayout.from_config(cfg)
    with CompressedWriter(path, cfg.frame_bytes, block_frames=1) as w:
        for f in frames:
            w.write(layout.to_bytes(f))
    return frames


@pytest.mark.parametrize("planes", [True, False])
@pytest.mark.parametrize("period,lag", [(0, 0), (256, 0), (7, 0), (0, 4), (256, 4), (7, 3)])
@pytest.mark.parametrize("n_bytes", [0, 1, 2, 3, 4097, 65536])
def test_block_round_trip_of_any_bytes(period, lag, n_bytes, planes):
    rng = np.random.default_rng(n_bytes + 31 * period + lag)
    raw = rng.integers(0, 256, n_bytes, dtype=np.uint8)
    if n_bytes >= 8:  # the extremes of int16, where zigzag and prediction wrap
        raw[:8] = np.array([0x00, 0x80, 0xFF, 0x7F, 0xFF, 0xFF, 0x00, 0x00], np.uint8)
    payload, flags, tail = cz.encode_block(raw.tobytes(), period_words=period, lag_words=lag, planes=planes)
    back = cz.decode_block(payload, n_bytes, period_words=period, lag_words=lag, flags=flags, tail_byte=tail,
                           planes=planes)
    assert back.tobytes() == raw.tobytes()


@pytest.mark.parametrize("sigma,modes", [(3.0, (1, 1)), (3000.0, (0, 1))])
def test_a_byte_plane_zstd_barely_shrinks_is_stored_raw(sigma, modes):
    """Gaussian noise of sigma: the low bytes of zigzag words hold ~log2(sigma) + 2 bits, so at sigma 3000 they are
    near-random (zstd would save < 10 %: raw) and at sigma 3 they compress; high bytes compress in both."""
    words = np.random.default_rng(1).normal(0, sigma, 1 << 15).astype(np.int16)
    payload, _, _ = cz.encode_block(words.tobytes())
    m_lo, m_hi, n_lo, n_hi = cz._PLANES.unpack_from(payload)
    assert (m_lo, m_hi) == modes
    assert (n_lo == words.size) == (m_lo == 0) and n_hi < words.size
    assert np.array_equal(cz.decode_block(payload, words.nbytes).view(np.int16), words)


def test_a_plane_table_that_does_not_fit_its_payload_is_refused():
    payload, _, _ = cz.encode_block(np.arange(4096, dtype=np.int16).tobytes())
    m_lo, m_hi, n_lo, n_hi = cz._PLANES.unpack_from(payload)
    forged = cz._PLANES.pack(m_lo, m_hi, n_lo + 1, n_hi) + payload[cz._PLANES.size:]
    with pytest.raises(ValueError, match="do not fill"):
        cz.decode_block(forged, 8192)
    unknown = cz._PLANES.pack(7, m_hi, n_lo, n_hi) + payload[cz._PLANES.size:]
    with pytest.raises(ValueError, match="unknown mode 7"):
        cz.decode_block(unknown, 8192)


def test_codec_1_files_still_read(tmp_path, small_cfg):
    """Captures written before the per-plane codec (both planes in one zstd frame) read and say so."""
    _, cfg = small_cfg
    frames = _frames(cfg, 3)
    path = tmp_path / "old.fmcwz"
    with CompressedWriter(path, cfg.frame_bytes, planes=False) as w:
        w.write(b"".join(FrameLayout.from_config(cfg).to_bytes(f) for f in frames))
    with open_capture(path, cfg, format="compressed") as cap:
        assert np.array_equal(cap[0:3], frames)
    s = CompressedStream(path)
    assert (s.codec, s.summary()["codec"]) == (1, "zigzag+byteshuffle+zstd")
    s.close()


def test_zigzag_and_shuffle_put_small_values_in_low_bytes():
    words = np.array([0, -1, 1, -2, 2, 300], np.int16)
    out = np.empty(12, np.uint8)
    cz._encode_words(words, np.zeros(0, np.int16), 0, out)
    z = out[:6].astype(np.int32) | (out[6:].astype(np.int32) << 8)
    assert z.tolist() == [0, 1, 2, 3, 4, 600]  # zigzag: 2|x| - (x < 0)
    assert out[6:11].tolist() == [0] * 5  # high bytes after the low bytes, zero for small values


def test_writer_blocks_hold_whole_frames_whatever_the_pieces(tmp_path):
    raw = np.random.default_rng(1).integers(-500, 500, 5 * 4096 + 37, dtype=np.int16).tobytes()
    path = tmp_path / "c.fmcwz"
    with CompressedWriter(path, frame_bytes=4096 * 2, block_frames=2) as w:
        for lo in range(0, len(raw), 3001):
            w.write(raw[lo:lo + 3001])
    s = CompressedStream(path)
    assert (s.n_blocks, s.end) == (3, len(raw))
    assert s.read(0, s.end).tobytes() == raw
    assert s.read(10000, 30000).tobytes() == raw[10000:30000]
    assert s.read(len(raw) - 5, len(raw) + 10).tobytes() == raw[-5:] + bytes(10)
    s.close()


def test_detected_by_content_not_name(tmp_path, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 3)
    path = write_capture(tmp_path / "adc_data.bin", frames, cfg, format="compressed")[0]
    assert detect_format(path) == "compressed"
    with open_capture(path, cfg) as cap:
        assert cap.format == "compressed" and len(cap) == 3
        assert np.array_equal(cap[0:3], frames)


def _spy_on_decode(monkeypatch) -> list:
    """The block numbers every compressed reader decodes from now on, in order (the decoding still happens)."""
    calls = []
    real = CompressedStream._decode
    monkeypatch.setattr(CompressedStream, "_decode", lambda self, k: calls.append(k) or real(self, k))
    return calls


def test_reading_frame_k_decodes_only_its_block(tmp_path, small_cfg, monkeypatch):
    _, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    frames = _one_frame_blocks(path, cfg, 6)
    calls = _spy_on_decode(monkeypatch)
    with open_capture(path, cfg, format="compressed") as cap:
        assert np.array_equal(cap[1], frames[1])
    assert set(calls) <= set(range(1, 2 + READ_AHEAD_BLOCKS)) and calls[0] == 1  # its block, the next ones ahead
    calls.clear()
    with open_capture(path, cfg, format="compressed") as cap:  # in order: each block decoded once
        for k in range(6):
            assert np.array_equal(cap[k], frames[k])
    assert sorted(calls) == list(range(6))
    import threading

    threads = {}
    real = CompressedStream._decode  # the spy above, which still decodes
    monkeypatch.setattr(CompressedStream, "_decode",
                        lambda self, k: threads.setdefault(k, threading.current_thread().name) and real(self, k))
    with open_capture(path, cfg, format="compressed") as cap:  # a second pass: read ahead again at once
        for k in (4, 5, 0, 1):
            assert np.array_equal(cap[k], frames[k])
    assert threads[0] == threading.current_thread().name and threads[1].startswith("fmcwz-decode"), threads


def test_a_reader_that_keeps_jumping_gets_nothing_read_ahead(tmp_path, small_cfg, monkeypatch):
    _, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    frames = _one_frame_blocks(path, cfg, 16)
    calls = _spy_on_decode(monkeypatch)
    with open_capture(path, cfg, format="compressed") as cap:  # every fourth frame
        for k in (0, 4, 8, 12):
            assert np.array_equal(cap[k], frames[k])
    assert {0, 4, 8, 12} <= set(calls) <= {0, 1, 2, 4, 5, 6, 8, 12}  # none after the second jump


def test_blocks_read_in_order_are_decoded_on_the_read_ahead_thread(tmp_path, small_cfg, monkeypatch):
    import threading

    _, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    frames = _one_frame_blocks(path, cfg, 6)
    where = {}
    real = CompressedStream._decode
    monkeypatch.setattr(CompressedStream, "_decode",
                        lambda self, k: where.setdefault(k, threading.current_thread().name) and real(self, k))
    with open_capture(path, cfg, format="compressed") as cap:
        for k in range(6):
            assert np.array_equal(cap[k], frames[k])
    assert where[0] == threading.current_thread().name  # nothing to read ahead of the first
    assert all(where[k].startswith("fmcwz-decode") for k in range(1, 6)), where


def test_the_chains_per_frame_kernels_release_the_interpreter_lock():
    """So that the read-ahead thread's Python steps between zstd and its kernels need not wait for a frame."""
    from fmcw.dsp import _locate, cfar, range_doppler

    kernels = [range_doppler._iq_to_windowed, range_doppler._iq_to_windowed_declutter,
               range_doppler._iq_to_windowed_mean, range_doppler._real_to_windowed, range_doppler._fast_half_log2,
               range_doppler._doppler_stage, cfar._cfar_rows, _locate._locate, cz._decode_plain, cz._decode_plus_mean]
    assert [k.__name__ for k in kernels if not k.targetoptions.get("nogil")] == []


def _block_offsets(path):
    """File offsets of the block headers (walking the payload sizes)."""
    data = path.read_bytes()
    off, out = 64, []
    while off < len(data):
        out.append(off)
        payload = struct.unpack_from("<Q", data, off + 16)[0]
        off += 40 + payload
    return out


@pytest.fixture(scope="module")
def block_cfg(tmp_path_factory):
    """Frames of 256 KiB: one frame per block."""
    cfg = RadarConfig.default().replace(n_loops=128, n_samples=64, iq_swap=False)
    path = tmp_path_factory.mktemp("cfg") / "block.cfg"
    path.write_text(cfg.to_text())
    return path, RadarConfig.from_file(path)


@pytest.fixture()
def compressed6(tmp_path, block_cfg):
    cfg_path, cfg = block_cfg
    frames = _frames(cfg, 6, seed=3)
    src = write_capture(tmp_path / "adc_data.bin", frames, cfg)[0]
    out = tmp_path / "c.fmcwz"
    assert main(["capture", "compress", str(src), "--cfg", str(cfg_path), "-o", str(out), "--quiet"]) == 0
    return out, frames, cfg


def test_corrupt_payload_is_reported_with_its_frames_and_others_read(compressed6, capsys):
    out, frames, cfg = compressed6
    offs = _block_offsets(out)
    assert len(offs) == 6  # one frame per block
    k, f0, f1 = 4, 4, 4
    data = bytearray(out.read_bytes())
    data[offs[k] + 40 + 200] ^= 0x55
    out.write_bytes(bytes(data))
    cap, _ = open_capture_with_profile(out)
    with cap:
        with pytest.raises(CompressedBlockError, match=r"block 4 \(frame 4\) is corrupt"):
            cap[4]
        for j in range(6):
            if not f0 <= j <= f1:
                assert np.array_equal(cap[j], frames[j])
    assert main(["process", str(out), "-o", str(out.with_suffix(".npz")), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"block {k}" in err[0] and "other frames are readable" in err[0]
    assert main(["capture", "info", str(out), "--json"]) == 2  # info checks every block's CRC-32
    captured = capsys.readouterr()
    assert json.loads(captured.out)["compressed"]["damaged_blocks"][0]["frames"] == [4, 4]
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "block 4 (frames 4-4) corrupt" in err[0]


def test_truncated_file_reports_the_last_block(tmp_path, small_cfg, capsys):
    cfg_path, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    frames = _one_frame_blocks(path, cfg, 3)
    data = path.read_bytes()
    path.write_bytes(data[:-100])
    with open_capture(path, cfg) as cap:
        assert cap.n_complete_frames == 3  # the header of block 2 still says how much it held
        assert np.array_equal(cap[1], frames[1])
        with pytest.raises(CompressedBlockError, match=r"block 2 \(frame 2\) is truncated"):
            cap[2]
    assert main(["capture", "info", str(path), "--cfg", str(cfg_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "block 2 (frames 2-2) truncated" in err[0]


def test_damaged_header_is_skipped_to_the_next_block(tmp_path, small_cfg):
    _, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    frames = _one_frame_blocks(path, cfg, 4)
    offs = _block_offsets(path)
    data = bytearray(path.read_bytes())
    data[offs[1] + 9] ^= 0xFF  # block 1's raw size: its header CRC no longer matches
    path.write_bytes(bytes(data))
    with open_capture(path, cfg) as cap:
        assert cap.n_complete_frames == 4
        for j in (0, 2, 3):
            assert np.array_equal(cap[j], frames[j])
        with pytest.raises(CompressedBlockError, match="frame 1"):
            cap[1]
        assert cap.summary()["compressed"]["damaged_blocks"][0]["block"] == 1


def test_decompress_restores_bytes_and_checks_the_sha256(compressed6, capsys):
    out, frames, cfg = compressed6
    src = out.with_name("adc_data.bin")
    back = out.with_name("back.bin")
    assert main(["capture", "compress", str(out), "--decompress", "-o", str(back), "--quiet"]) == 0
    assert back.read_bytes() == src.read_bytes()
    side = json.loads(out.with_name(out.name + ".json").read_text())
    assert side["compressed"]["original"]["sha256"] == hashlib.sha256(src.read_bytes()).hexdigest()
    side["compressed"]["original"]["sha256"] = "0" * 64
    out.with_name(out.name + ".json").write_text(json.dumps(side))
    again = out.with_name("again.bin")
    assert main(["capture", "compress", str(out), "--decompress", "-o", str(again), "--quiet"]) == 2
    assert "SHA-256" in capsys.readouterr().err and not again.exists()


def test_packet_captures_are_refused(tmp_path, small_cfg, capsys):
    cfg_path, cfg = small_cfg
    src = write_capture(tmp_path / "r.pcap", _frames(cfg, 2), cfg, format="pcap")[0]
    assert main(["capture", "compress", str(src), "--cfg", str(cfg_path), "-o", str(tmp_path / "o.fmcwz")]) == 2
    assert "pcap" in capsys.readouterr().err


def test_real_capture_ratio_frames_and_round_trip(data_file, tmp_path, capsys):
    src = data_file(REAL)
    out = tmp_path / "real.fmcwz"
    assert main(["capture", "compress", str(src), "-o", str(out), "--quiet"]) == 0
    assert src.stat().st_size / out.stat().st_size >= 1.8
    assert main(["capture", "info", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["format"], info["n_complete_frames"], info["stream_bytes"]) == ("compressed", 4, 4190862)
    raw, _ = open_capture_with_profile(src)
    comp, _ = open_capture_with_profile(out)
    with raw, comp:
        for k in (3, 0):
            assert np.array_equal(raw[k], comp[k])
        assert np.array_equal(raw.frame(4, allow_partial=True).adc, comp.frame(4, allow_partial=True).adc)
    back = tmp_path / "back.bin"
    assert main(["capture", "compress", str(out), "--decompress", "-o", str(back), "--quiet"]) == 0
    assert back.read_bytes() == src.read_bytes()
    for cap_path, npz in ((src, tmp_path / "a.npz"), (out, tmp_path / "b.npz")):  # the chain, frames read ahead
        assert main(["process", str(cap_path), "-o", str(npz), "--quiet"]) == 0
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    keys = [k for k in a.files if k != "provenance"]
    assert keys and all(np.array_equal(a[k], b[k]) for k in keys) and sum(a[k].size for k in keys) > 0


def test_simulated_person_compresses_1_8x_and_processes_the_same(tmp_path):
    sim = tmp_path / "sim"
    assert main(["simulate", "--scene", "walk", "--frames", "3", "-o", str(sim), "--quiet"]) == 0
    src = sim / "R-1" / "adc_data.bin"
    out = tmp_path / "walk.fmcwz"
    assert main(["capture", "compress", str(src), "-o", str(out), "--quiet"]) == 0
    assert src.stat().st_size / out.stat().st_size >= 1.8
    for cap_path, npz in ((src, tmp_path / "a.npz"), (out, tmp_path / "b.npz")):
        assert main(["process", str(cap_path), "-o", str(npz), "--quiet"]) == 0
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    keys = [k for k in a.files if k != "provenance"]
    assert keys and all(np.array_equal(a[k], b[k]) for k in keys)


# ------------------------------------------------------------ every reader
@pytest.fixture(scope="module")
def sim_and_compressed(tmp_path_factory):
    """A simulated walk (both radars, scene.json, skeleton.npz) and ``archive compress`` of it."""
    root = tmp_path_factory.mktemp("arch")
    sim = root / "sim"
    assert main(["simulate", "--scene", "walk", "--frames", "4", "-o", str(sim), "--quiet"]) == 0
    dst = root / "dst"
    assert main(["archive", "compress", str(sim), "-o", str(dst), "--engine", "serial", "--quiet"]) == 0
    return sim, dst


def test_archive_compress_mirrors_the_folder(sim_and_compressed, capsys):
    sim, dst = sim_and_compressed
    names = sorted(p.relative_to(dst).as_posix() for p in dst.rglob("*") if p.is_file())
    assert names == ["R-1/adc_data.bin", "R-1/adc_data.bin.cfg", "R-1/adc_data.bin.json", "R-2/adc_data.bin",
                     "R-2/adc_data.bin.cfg", "R-2/adc_data.bin.json", "scene.json", "skeleton.npz"]
    for r in ("R-1", "R-2"):
        assert detect_format(dst / r / "adc_data.bin") == "compressed"
        assert (dst / r / "adc_data.bin").stat().st_size * 1.8 < (sim / r / "adc_data.bin").stat().st_size
    assert (dst / "skeleton.npz").read_bytes() == (sim / "skeleton.npz").read_bytes()
    capsys.readouterr()
    assert main(["archive", "compress", str(sim), "-o", str(dst), "--engine", "serial", "--quiet"]) == 0
    assert "4 already there" in capsys.readouterr().err


def test_archive_process_plot_export_and_replay_read_compressed(sim_and_compressed, tmp_path):
    from fmcw.archive import read_archive

    sim, dst = sim_and_compressed
    tables = []
    for src, out in ((sim, tmp_path / "a.parquet"), (dst, tmp_path / "b.parquet")):
        assert main(["archive", "process", str(src), "-o", str(out), "--engine", "serial", "--quiet"]) == 0
        tables.append(read_archive(out))
    a, b = tables
    cols = [c for c in a.column_names if c != "capture_id"]
    assert a.num_rows > 0 and all(a.column(c).equals(b.column(c)) for c in cols)
    comp = dst / "R-1" / "adc_data.bin"
    assert main(["plot", str(comp), "--kind", "range-doppler", "-o", str(tmp_path / "rd.png")]) == 0
    assert (tmp_path / "rd.png").stat().st_size > 1000
    for src, npy in ((sim / "R-1" / "adc_data.bin", tmp_path / "a.npy"), (comp, tmp_path / "b.npy")):
        assert main(["capture", "export", str(src), "-o", str(npy), "--quiet"]) == 0
    assert np.array_equal(np.load(tmp_path / "a.npy"), np.load(tmp_path / "b.npy"))
    from live.sources import ReplaySource

    rs = ReplaySource(dst)
    (_, k, _, cap) = rs._streams["R-1"][2]
    assert cap.format == "compressed"
    with open_capture(sim / "R-1" / "adc_data.bin", rs.cfg) as raw:
        assert np.array_equal(cap[k], raw[k])


def test_compressing_writer_takes_packets_in_any_order(tmp_path):
    from fmcw.capture.compressed import CompressingWriter

    rng = np.random.default_rng(7)
    fb = 4096
    raw = rng.normal(0, 50, 6 * fb // 2 + 100).astype(np.int16).view(np.uint8)
    pieces = [(lo, raw[lo:lo + 1000]) for lo in range(0, raw.size, 1000)]
    order = list(range(len(pieces)))
    for i in range(0, len(order) - 1, 3):  # neighbours swapped: packets slightly out of order
        order[i], order[i + 1] = order[i + 1], order[i]
    lost = order.pop(5)  # one packet never comes: zeros, as in a raw capture
    path = tmp_path / "rec.fmcwz"
    w = CompressingWriter(path, fb, block_frames=1, window_bytes=2 * fb)
    for i in order:
        lo, data = pieces[i]
        w.write_at(lo, memoryview(data.tobytes()) if i % 2 or data.size % 20 else data.reshape(-1, 20))
    late_lo, late = pieces[0]
    w.write_at(late_lo, late)  # block 0 is sealed by now: counted, not written
    w.close()
    want = raw.copy()
    lo, data = pieces[lost]
    want[lo:lo + data.size] = 0
    s = CompressedStream(path)
    assert s.read(0, s.end).tobytes() == want.tobytes()
    assert w.dropped_bytes == late.size and w.sha256 == hashlib.sha256(want.tobytes()).hexdigest()
    s.close()


def test_split_cli_capture_round_trips_as_one_stream(tmp_path, small_cfg):
    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 5)
    files = write_capture(tmp_path / "rec_Raw_0.bin", frames, cfg, format="cli", max_file_bytes=30000)
    assert len(files) > 2
    out = tmp_path / "rec.fmcwz"
    assert main(["capture", "compress", str(files[1]), "--cfg", str(cfg_path), "-o", str(out), "--quiet"]) == 0
    side = json.loads(out.with_name(out.name + ".json").read_text())
    assert side["compressed"]["original"]["files"] == [f.name for f in files]
    back = tmp_path / "back.bin"
    assert main(["capture", "compress", str(out), "--decompress", "-o", str(back), "--quiet"]) == 0
    assert back.read_bytes() == b"".join(f.read_bytes() for f in files)
    with open_capture(out, cfg) as cap:
        assert np.array_equal(cap[0:5], frames)


def test_archive_compress_on_dask_equals_serial(sim_and_compressed, tmp_path):
    pytest.importorskip("distributed", reason="the archive extra (dask.distributed) is not installed")
    sim, serial = sim_and_compressed
    out = tmp_path / "dask"
    assert main(["archive", "compress", str(sim), "-o", str(out), "--workers", "1", "--quiet"]) == 0
    for r in ("R-1", "R-2"):
        assert (out / r / "adc_data.bin").read_bytes() == (serial / r / "adc_data.bin").read_bytes()


def test_a_forged_block_number_is_not_believed(tmp_path, small_cfg):
    """A damaged header followed by a valid-looking header numbered 2**31: no 2**31 blocks are assumed."""
    _, cfg = small_cfg
    path = tmp_path / "c.fmcwz"
    _one_frame_blocks(path, cfg, 3)
    data = bytearray(path.read_bytes())
    offs = _block_offsets(path)
    head = bytearray(data[offs[2]:offs[2] + 36])
    head[4:8] = struct.pack("<I", 1 << 31)
    data[offs[2]:offs[2] + 40] = bytes(head) + struct.pack("<I", __import__("zlib").crc32(bytes(head)))
    data[offs[1] + 1] ^= 0xFF  # block 1's header damaged: the reader resyncs and finds the forged number
    path.write_bytes(bytes(data))
    s = CompressedStream(path)
    assert s.n_blocks <= 3
    assert s.read(0, cfg.frame_bytes).size == cfg.frame_bytes
    s.close()


@pytest.mark.parametrize("fmt, name", [("studio", "adc_data.bin"), ("packets", "adc_data.pkt"),
                                       ("pcap", "adc_data.pcap"), ("compressed", "adc_data.fmcwz")])
def test_a_closed_capture_of_any_format_refuses_reads_by_name(tmp_path, small_cfg, fmt, name):
    from fmcw.errors import CaptureError

    cfg_path, cfg = small_cfg
    frames = _frames(cfg, 2)
    path = write_capture(tmp_path / name, frames, cfg, format=fmt)[0]
    cap = open_capture(path, cfg)
    assert np.array_equal(cap[1], frames[1])
    cap.close()
    with pytest.raises(CaptureError, match="the capture is closed; open it again"):
        cap[0]  # block 0 is not in the compressed reader's cache: read from the (closed) file
