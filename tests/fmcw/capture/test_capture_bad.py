"""Hostile capture files: a clear CaptureError or a counted, reported loss; never a crash or a hang."""

from __future__ import annotations

import struct
import time
import tracemalloc

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmcw.capture import (FrameLayout, LaneLayout, Packet, encode_packet, open_capture, packetize, write_capture,
                          write_packets, write_stream)
from fmcw.errors import CaptureError

LAY = FrameLayout(4, 2, 4, 16, LaneLayout(2, "i-first"))  # 2048-byte frames
FMT_NAMES = {"studio": "adc_data.bin", "cli": "r_Raw_0.bin", "packets": "r.dca", "pcap": "r.pcap"}


def _frames(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(-32768, 32768, (n,) + LAY.shape).astype(np.int16)


def _stream(n, seed=0):
    f = _frames(n, seed)
    return f, b"".join(LAY.to_bytes(x) for x in f)


@pytest.mark.parametrize("fmt", list(FMT_NAMES))
def test_empty_and_missing_files(tmp_path, fmt):
    path = tmp_path / FMT_NAMES[fmt]
    with pytest.raises(CaptureError, match="no such file"):
        open_capture(path, LAY, format=fmt)
    path.write_bytes(b"")
    with pytest.raises(CaptureError, match="empty"):
        open_capture(path, LAY)
    with pytest.raises(CaptureError, match="empty"):
        open_capture(path, LAY, format=fmt)


def test_pcap_with_header_only_and_no_data_packets(tmp_path):
    path = write_packets(tmp_path / "none.pcap", [], "pcap")
    with open_capture(path, LAY) as cap:
        assert (cap.n_frames, cap.n_complete_frames, cap.lost_packets) == (0, 0, 0)
        assert any("no DCA1000 data packets" in w for w in cap.warnings)
        with pytest.raises(IndexError):
            cap[0]


@pytest.mark.parametrize("fmt", ["studio", "cli", "packets", "pcap"])
def test_truncated_files_report_the_partial_frame(tmp_path, fmt):
    frames, stream = _stream(3)
    path = write_capture(tmp_path / FMT_NAMES[fmt], frames, LAY, format=fmt, packet_bytes=512)[0]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) - 1500])  # cut inside the last frame (and a packet record)
    with open_capture(path, LAY) as cap:
        assert cap.n_complete_frames == 2 and cap.n_frames == 3 and 0 < cap.trailing_bytes < LAY.frame_bytes
        assert (cap[:] == frames[:2]).all()
        with pytest.raises(CaptureError, match="truncated"):
            cap[2]
        if fmt in ("packets", "pcap"):
            assert cap.info["truncated_records"] == 1 and cap.warnings


def test_file_of_the_wrong_size_for_the_config(tmp_path):
    big = FrameLayout(16, 2, 4, 256)  # 128 KiB frames, like the xWR18xx profile
    path = write_stream(tmp_path / "small.bin", bytes(16384))[0]
    with open_capture(path, big) as cap:
        assert (cap.n_frames, cap.n_complete_frames, cap.trailing_bytes) == (1, 0, 16384)
        assert any("less than one frame" in w for w in cap.warnings)
        assert len(cap) == 0
        with pytest.raises(CaptureError, match="frame 0 is truncated"):
            cap[0]
    odd = write_stream(tmp_path / "odd.bin", bytes(2 * LAY.frame_bytes + 3))[0]
    with open_capture(odd, LAY) as cap:
        assert cap.trailing_bytes == 3 and any("odd number of bytes" in w for w in cap.warnings)


def _pcap_bytes(tmp_path, stream, packet_bytes=400):
    path = write_packets(tmp_path / "ok.pcap", packetize(stream, packet_bytes), "pcap")
    return path.read_bytes()


def test_garbage_pcap_record_length_stops_cleanly(tmp_path):
    frames, stream = _stream(3)
    data = bytearray(_pcap_bytes(tmp_path, stream))
    rec = 24
    recs = []
    while rec < len(data):  # record offsets
        recs.append(rec)
        rec += 16 + struct.unpack_from("<I", data, rec + 8)[0]
    k = len(recs) // 2
    struct.pack_into("<II", data, recs[k] + 8, 0xFFFFFFF0, 0xFFFFFFF0)  # absurd caplen mid-file
    path = tmp_path / "garbage.pcap"
    path.write_bytes(bytes(data))
    tracemalloc.start()
    try:
        with open_capture(path, LAY) as cap:
            _, peak = tracemalloc.get_traced_memory()
            assert cap.info["unparsed_bytes"] == len(data) - recs[k]
            assert any("corrupt pcap record" in w for w in cap.warnings)
            assert cap.stream_bytes == k * 400 and cap.lost_packets == 0
            n = cap.n_complete_frames
            assert n == (k * 400) // LAY.frame_bytes and (cap[:n] == frames[:n]).all()
    finally:
        tracemalloc.stop()
    assert peak < 2 << 20  # never tried to read the 4 GB the record claims


def test_bad_container_headers(tmp_path):
    bad = tmp_path / "bad.pcap"
    bad.write_bytes(b"\xd4\xc3\xb2\xa1" + bytes(6))  # magic, then a cut file header
    with pytest.raises(CaptureError, match="corrupt pcap file header"):
        open_capture(bad, LAY)
    ng = tmp_path / "bad.pcapng"
    ng.write_bytes(b"\x0a\x0d\x0d\x0a" + struct.pack("<I", 0xFFFFFFFF) + bytes(20))
    with pytest.raises(CaptureError, match="corrupt pcapng file header"):
        open_capture(ng, LAY)
    log = tmp_path / "bad.dca"
    log.write_bytes(b"DCA1KPKT" + struct.pack("<HHHH", 7, 16, 4098, 0))
    with pytest.raises(CaptureError, match="version 7"):
        open_capture(log, LAY)
    bad.write_bytes(b"\xd4\xc3\xb2\xa1" + bytes(60))
    with pytest.raises(CaptureError, match="not a packet log"):
        open_capture(bad, LAY, format="packets")
    with pytest.raises(CaptureError, match="too short for a packet log header"):
        open_capture(bad.with_name("x.dca").write_bytes(b"DCA1") and bad.with_name("x.dca"), LAY, format="packets")


def test_packet_log_with_impossible_record_length(tmp_path):
    frames, stream = _stream(2)
    path = write_packets(tmp_path / "x.dca", packetize(stream, 512))
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 16 + 4 * (4 + 522), 1 << 30)  # record 4's length
    path.write_bytes(bytes(data))
    with open_capture(path, LAY) as cap:
        assert cap.stream_bytes == 4 * 512 and cap.n_complete_frames == 1
        assert (cap[0] == frames[0]).all() and any("claims" in w for w in cap.warnings)


def test_absurd_byte_count_is_corrupt_not_a_huge_stream(tmp_path):
    frames, stream = _stream(3)
    pk = packetize(stream, 300)
    bad = list(pk)
    bad[4] = Packet(pk[4].seq, 1 << 46, pk[4].data)
    with open_capture(write_packets(tmp_path / "x.dca", bad), LAY) as cap:
        assert cap.corrupt_packets == 1 and cap.lost_packets == 1 and cap.lost_bytes == 300
        assert cap.stream_bytes == len(stream) and cap.n_frames == 3
        assert cap.frame_lost_bytes.tolist() == [300, 0, 0]
        assert (cap[1] == frames[1]).all() and cap.warnings


def test_sequence_going_backwards_is_corrupt(tmp_path):
    frames, stream = _stream(3)
    pk = packetize(stream, 300)
    bad = list(pk)
    bad[12] = Packet(3, pk[12].byte_count, pk[12].data)  # header says seq 3 with the byte count of seq 13
    with open_capture(write_packets(tmp_path / "x.pcap", bad, "pcap"), LAY) as cap:
        assert cap.corrupt_packets == 1 and cap.lost_packets == 1 and cap.lost_bytes == 300
        assert (cap[0] == frames[0]).all() and (cap[2] == frames[2]).all()


def test_absurd_sequence_number_at_the_end(tmp_path):
    frames, stream = _stream(2)
    pk = packetize(stream, 512)
    tail = Packet(2**31, (2**31 - 1) * 512, b"\x01\x02" * 256)  # consistent with itself, far away
    with open_capture(write_packets(tmp_path / "x.dca", pk + [tail]), LAY) as cap:
        assert cap.corrupt_packets == 1 and cap.n_frames == 2 and cap.lost_packets == 0
        assert (cap[:] == frames).all()
        assert any("inconsistently" in w for w in cap.warnings)


def test_corrupt_first_packet(tmp_path):
    frames, stream = _stream(2)
    pk = packetize(stream, 512)
    bad = [Packet(50, 0, pk[0].data)] + pk[1:]  # seq 50 claims byte 0
    with open_capture(write_packets(tmp_path / "x.dca", bad), LAY) as cap:
        assert cap.corrupt_packets == 1 and cap.lost_packets == 1 and cap.frame_lost_bytes.tolist() == [512, 0]
        assert (cap[1] == frames[1]).all()


def test_short_and_foreign_datagrams(tmp_path):
    frames, stream = _stream(1)
    pk = [encode_packet(*p) for p in packetize(stream, 700)]
    items = [b"\x01\x02\x03"] + pk[:1] + [encode_packet(2, 700, b"")] + pk[1:]
    with open_capture(write_packets(tmp_path / "x.pcap", items, "pcap"), LAY) as cap:
        assert cap.info["short_packets"] == 2 and (cap[0] == frames[0]).all()


def _check_consistent(cap):
    """Whatever was read back must add up and be readable."""
    assert cap.data_bytes + cap.lost_bytes == cap.stream_bytes
    if cap.layout is not None:
        assert cap.n_complete_frames * LAY.frame_bytes + cap.trailing_bytes == cap.stream_bytes
        assert int(cap.frame_lost_bytes.sum()) == cap.lost_bytes
        n = cap.n_frames
        for k in sorted({0, 1, n // 2, n - 2, n - 1} & set(range(n))):
            f = cap.frame(k, allow_partial=True)
            assert f.adc.shape == LAY.shape and f.complete == (f.lost_bytes == 0 and not f.truncated)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10**6), fmt=st.sampled_from(["packets", "pcap", "pcapng"]),
       n_flips=st.integers(1, 40), cut=st.integers(0, 3000))
def test_fuzzed_packet_files_never_crash(tmp_path_factory, seed, fmt, n_flips, cut):
    tmp = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(seed)
    _, stream = _stream(3, seed)
    pk = packetize(stream, 700)
    if fmt == "packets":
        path = write_packets(tmp / "f.dca", pk)
    else:
        path = write_packets(tmp / f"f.{fmt}", pk, "pcap", container=fmt)
    data = bytearray(path.read_bytes())
    for _ in range(n_flips):
        data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
    if cut:
        del data[-cut:]
    path.write_bytes(bytes(data))
    t0 = time.monotonic()
    try:
        cap = open_capture(path, LAY, format="packets" if fmt == "packets" else "pcap")
    except CaptureError:
        return
    with cap:
        _check_consistent(cap)
        assert cap.stream_bytes <= 2 * len(stream)  # never an invented huge stream
    assert time.monotonic() - t0 < 20


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_random_headers_never_crash(tmp_path_factory, data):
    """Packets with arbitrary sequence numbers and byte counts: reported, never trusted blindly."""
    n = data.draw(st.integers(1, 60))
    seqs = data.draw(st.lists(st.integers(0, 2**32 - 1), min_size=n, max_size=n))
    bcs = data.draw(st.lists(st.integers(0, 2**48 - 1), min_size=n, max_size=n))
    sizes = data.draw(st.lists(st.integers(1, 300), min_size=n, max_size=n))
    pkts = [Packet(s, b, bytes(k)) for s, b, k in zip(seqs, bcs, sizes)]
    path = write_packets(tmp_path_factory.mktemp("hdr") / "h.dca", pkts)
    try:
        cap = open_capture(path, LAY)
    except CaptureError as exc:  # gaps that pass one by one but sum past the loss limit: refused, by name
        assert "(max_loss_bytes)" in str(exc) and "h.dca" in str(exc), exc
        return
    with cap:
        _check_consistent(cap)
        assert cap.n_packets == n
        assert cap.corrupt_packets + cap.duplicate_packets + cap._stream.index.kept_packets == n


def test_first_packet_whose_sequence_number_and_byte_count_disagree(tmp_path):
    frames, stream = _stream(1)
    pk = packetize(stream, 512)
    bad = [Packet(1, 300, pk[0].data[:212])] + pk[1:]  # seq 1 must start at byte 0
    with open_capture(write_packets(tmp_path / "x.dca", bad), LAY) as cap:
        assert cap.lost_bytes == 300 and any("disagree" in w for w in cap.warnings)
        assert cap.data_bytes + cap.lost_bytes == cap.stream_bytes


# ------------------------------------------------- issue 16: bounded work, no hangs


def _amplifying_pcap(path, n=5, gap=1 << 30, plen=8192):
    """``n`` packets whose sequence numbers and byte counts each jump by exactly what a lossy link allows:
    every gap is ``gap`` bytes for ``gap // plen`` missing packets, so each gap alone looks consistent."""
    pk = [Packet(1 + i * (gap // plen + 1), i * (gap + plen), bytes(plen)) for i in range(n)]
    write_packets(path, pk, "pcap")
    return path


def test_five_packets_cannot_describe_a_4_gib_stream(tmp_path):
    from fmcw.limits import Limits, use_limits

    path = _amplifying_pcap(tmp_path / "amp.pcap")
    assert path.stat().st_size < 45_000
    # 1 GiB holes are larger than the whole loss a capture may have (256 MiB): corruption, not loss
    with open_capture(path, LAY) as cap:
        assert cap.stream_bytes == 8192 and cap.lost_bytes == 0
        assert cap.corrupt_packets == 4 and cap.n_frames == 4
        assert any("inconsistently" in w for w in cap.warnings)
    # with a limit that lets each hole through, the sum is refused, naming both numbers
    with use_limits(Limits(max_loss_bytes=3 << 30)):
        with pytest.raises(CaptureError) as info:
            open_capture(path, LAY)
    text = str(info.value)
    assert "amp.pcap" in text and "carry 40960 bytes" in text and f"stream of {4 * (1 << 30) + 40960} bytes" in text
    assert "--max-loss" in text
    # raised far enough, the zero-filled stream is believed (and counted)
    with use_limits(Limits(max_loss_bytes=5 << 30, max_frames=1 << 22)):
        with open_capture(path, LAY) as cap:
            assert cap.lost_bytes == 4 << 30 and cap.corrupt_packets == 0


def test_total_loss_over_the_limit_is_refused_in_the_cli(tmp_path, capsys):
    from fmcw.cli import main

    from fmcw.config import RadarConfig

    path = _amplifying_pcap(tmp_path / "amp.pcap", n=40, gap=8 << 20)  # 40 x 8 MiB holes: 312 MiB
    # a pcap carries no profile: give one, so that the loss limit (not the missing profile) is what refuses
    cfg = tmp_path / "profile.cfg"
    cfg.write_text(RadarConfig.default().to_text())
    assert main(["capture", "info", str(path), "--cfg", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "over the limit of 268435456 bytes (max_loss_bytes)" in err
    out = tmp_path / "x.npy"
    assert main(["capture", "export", str(path), "--cfg", str(cfg), "-o", str(out), "--quiet"]) == 2
    assert "(max_loss_bytes)" in capsys.readouterr().err
    assert not out.exists()
    assert main(["capture", "info", str(path), "--cfg", str(cfg), "--max-loss", "400", "--json"]) == 0
    assert '"lost_bytes": ' + str(39 * (8 << 20)) in capsys.readouterr().out


def _big_frame_profile():
    """A valid profile whose frame is 360 MiB: 45 loops x 512 chirps x 4 RX x 1024 complex samples."""
    from fmcw.config import RadarConfig

    out = []
    for line in RadarConfig.default().to_text().splitlines():
        f = line.split()
        if line.startswith("profileCfg"):
            f = "profileCfg 0 77 2 1 56.11 0 0 1 1 1024 18750 0 0 30".split()
        elif line.startswith("lowPower"):
            f = ["lowPower", "0", "0"]
        elif line.startswith("chirpCfg"):
            if not line.startswith("chirpCfg 0"):
                continue
            f = "chirpCfg 0 511 0 0 0 0 0 1".split()
        elif line.startswith("frameCfg"):
            f = "frameCfg 0 511 45 0 1342 1 0".split()
        out.append(" ".join(f))
    return "\n".join(out) + "\n"


def test_a_frame_over_the_limit_is_refused_before_it_is_read(tmp_path, capsys):
    from fmcw.cli import main
    from fmcw.config import RadarConfig
    from fmcw.limits import LimitError

    text = _big_frame_profile()
    cfg = RadarConfig.from_text(text, warn=False)
    assert cfg.frame_bytes == 45 * 512 * 4 * 1024 * 4
    cap_path = tmp_path / "adc_data.bin"
    cap_path.write_bytes(bytes(4096))
    with pytest.raises(LimitError, match=r"adc_data.bin: one frame of 45 loops x 512 TX x 4 RX x 1024 samples"):
        open_capture(cap_path, cfg)
    cfg_path = tmp_path / "big.cfg"
    cfg_path.write_text(text)
    for argv in (["capture", "info", str(cap_path), "--cfg", str(cfg_path)],
                 ["capture", "export", str(cap_path), "--cfg", str(cfg_path), "-o", str(tmp_path / "o.npy")],
                 ["process", str(cap_path), "--cfg", str(cfg_path), "-o", str(tmp_path / "p.npz")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "(max_frame_bytes); raise it with --max-frame-mb" in err
    # raised, the frame limit passes; the file holds less than one frame, which a capture with no complete
    # frame under its profile is refused for (exit 2, one line), and nothing frame-sized was allocated
    tracemalloc.start()
    try:
        assert main(["capture", "info", str(cap_path), "--cfg", str(cfg_path), "--max-frame-mb", "400"]) == 2
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "short of one frame" in err and "max_frame_bytes" not in err
    assert peak < 32 << 20, peak  # a frame is 360 MiB


def test_a_large_frame_is_read_in_blocks_and_equals_the_whole(tmp_path, monkeypatch):
    import fmcw.capture.capture as capmod

    for lane in (LaneLayout(2, "q-first"), LaneLayout(4, "i-first", True, 4), LaneLayout(2, "i-first", False)):
        lay = FrameLayout(8, 2, 3 if lane.lanes == 4 else 4, 16, lane)
        frames = np.random.default_rng(1).integers(-32768, 32768, (3,) + lay.shape).astype(np.int16)
        path = tmp_path / f"r{lane.lanes}{lane.complex_adc}.pcap"
        write_capture(path, frames, lay, format="pcap", packet_bytes=1000)
        whole = open_capture(path, lay)[:]
        monkeypatch.setattr(capmod, "_READ_BLOCK_BYTES", lay.frame_bytes // 3)  # 2 loops per block
        blocks = open_capture(path, lay)[:]
        monkeypatch.undo()
        assert (whole == frames).all() and (blocks == frames).all()


def test_frame_count_is_checked_before_per_frame_arrays(tmp_path):
    from fmcw.limits import LimitError, Limits, use_limits

    tiny = FrameLayout(1, 1, 1, 2, LaneLayout(2, "i-first"))  # 8-byte frames
    path = tmp_path / "adc_data.bin"
    path.write_bytes(bytes(8 * 1000))
    with use_limits(Limits(max_frames=999)):
        with pytest.raises(LimitError, match=r"1000 frames is over the limit of 999 frames \(max_frames\); "
                                             r"raise it with --max-frames"):
            open_capture(path, tiny)
    with open_capture(path, tiny) as cap:
        assert cap.n_frames == 1000 and cap.frame_lost_bytes.nbytes <= 8000 and cap.damaged_frames.size == 0


def test_export_size_is_checked_against_the_input(tmp_path):
    path = tmp_path / "adc_data.bin"
    write_capture(path, _frames(3), LAY)
    with open_capture(path, LAY) as cap:
        assert cap.check_export(3) == 3 * LAY.frame_words // 2 * 8 + 128
        with pytest.raises(CaptureError, match=r"covers 8192 bytes of stream but the capture holds 6144"):
            cap.check_export(4)
        with pytest.raises(CaptureError, match=r"needs \d+ bytes but .* has \d+ bytes free"):
            cap.check_export(3, itemsize=1 << 60, output=tmp_path / "o.npy")


def _fifo(tmp_path, name):
    import os

    p = tmp_path / name
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("fmt", [None, "studio", "cli", "packets", "pcap"])
def test_a_fifo_given_as_a_capture_is_refused_at_once(tmp_path, fmt):
    import signal

    path = _fifo(tmp_path, "adc_data.bin" if fmt != "cli" else "r_Raw_0.bin")
    signal.alarm(20)  # a regression would block on open(): fail instead of hanging the suite
    try:
        t0 = time.perf_counter()
        with pytest.raises(CaptureError, match="is a FIFO, not a regular file; refusing to read it"):
            open_capture(path, LAY, format=fmt)
        assert time.perf_counter() - t0 < 5
    finally:
        signal.alarm(0)


def test_a_fifo_among_the_parts_of_a_split_capture_is_refused(tmp_path):
    write_stream(tmp_path / "adc_data.bin", bytes(4096))
    _fifo(tmp_path, "adc_data_1.bin")
    with pytest.raises(CaptureError, match="adc_data_1.bin: is a FIFO"):
        open_capture(tmp_path / "adc_data.bin", LAY)
