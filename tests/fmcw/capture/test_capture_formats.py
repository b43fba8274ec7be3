"""Write-then-read round trips of every capture format, split files, detection, memory."""

from __future__ import annotations

import os
import tracemalloc

import dpkt
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmcw.capture import (FrameLayout, LaneLayout, PcapWriter, detect_format, encode_packet, open_capture,
                          packetize, write_capture, write_packets, write_stream)
from fmcw.config import RadarConfig
from fmcw.errors import CaptureError

FORMATS = ["studio", "cli", "packets", "pcap"]
NAMES = {"studio": "adc_data.bin", "cli": "rec_Raw_0.bin", "packets": "rec.dca", "pcap": "rec.pcap"}
LAYOUTS = {
    "2lane-i": FrameLayout(3, 2, 4, 8, LaneLayout(2, "i-first")),
    "2lane-q": FrameLayout(3, 2, 4, 8, LaneLayout(2, "q-first")),
    "4lane-q": FrameLayout(2, 3, 3, 5, LaneLayout(4, "q-first", lane_slots=3)),
    "real": FrameLayout(2, 2, 4, 7, LaneLayout(2, complex_adc=False)),
}


def _frames(lay, n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(-32768, 32768, (n,) + lay.shape).astype(np.int16)


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("name", list(LAYOUTS))
def test_round_trip_every_format_and_layout(tmp_path, fmt, name):
    lay = LAYOUTS[name]
    frames = _frames(lay, 4)
    paths = write_capture(tmp_path / NAMES[fmt], iter(frames), lay, format=fmt, packet_bytes=100)
    assert all(p.is_file() for p in paths)
    assert detect_format(paths[0]) == fmt
    with open_capture(paths[0], lay) as cap:
        assert cap.format == fmt
        assert (cap.n_frames, cap.n_complete_frames, cap.trailing_bytes, cap.lost_packets) == (4, 4, 0, 0)
        assert len(cap) == 4
        for k in range(4):
            assert cap[k].dtype == np.int16
            assert (cap[k] == frames[k]).all()
        assert (cap[-1] == frames[-1]).all()
        assert (cap[1:3] == frames[1:3]).all()
        got = list(cap.iter_frames())
        assert [f.index for f in got] == [0, 1, 2, 3] and all(f.complete for f in got)


@pytest.mark.parametrize("iq", ["i-first", "q-first"])
def test_iq_order_override_swaps_i_and_q(tmp_path, iq):
    lay = FrameLayout(2, 2, 4, 8, LaneLayout(2, iq))
    frames = _frames(lay, 2)
    path = write_capture(tmp_path / "adc_data.bin", frames, lay)[0]
    other = "q-first" if iq == "i-first" else "i-first"
    with open_capture(path, lay, iq_order=other) as cap:
        assert (cap[0] == frames[0][..., ::-1]).all()
    with open_capture(path, lay) as cap:
        assert (cap[0] == frames[0]).all()


def test_round_trip_with_a_real_config(tmp_path):
    cfg = RadarConfig.default()
    lay = FrameLayout.from_config(cfg)
    frames = _frames(lay, 2, seed=3)
    for fmt in FORMATS:
        path = write_capture(tmp_path / NAMES[fmt], frames, cfg, format=fmt)[0]
        with open_capture(path, cfg) as cap:
            assert cap.layout == lay and cap.n_complete_frames == 2 and cap.frame_bytes == cfg.frame_bytes
            assert (cap[1] == frames[1]).all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(fmt=st.sampled_from(FORMATS), lanes=st.sampled_from([2, 4]), iq=st.sampled_from(["i-first", "q-first"]),
       n_frames=st.integers(1, 4), packet_bytes=st.integers(2, 700), seed=st.integers(0, 1000),
       container=st.sampled_from(["pcap", "pcapng"]), linktype=st.sampled_from(["ethernet", "sll"]))
def test_round_trip_property(tmp_path_factory, fmt, lanes, iq, n_frames, packet_bytes, seed, container, linktype):
    tmp = tmp_path_factory.mktemp("rt")
    lay = FrameLayout(2, 2, 4, 6, LaneLayout(lanes, iq, lane_slots=4))
    frames = _frames(lay, n_frames, seed)
    path = write_capture(tmp / NAMES[fmt], frames, lay, format=fmt, packet_bytes=packet_bytes,
                         max_file_bytes=1 + seed, container=container, linktype=linktype)[0]
    with open_capture(path, lay) as cap:
        assert cap.n_complete_frames == n_frames and cap.lost_packets == 0 and cap.trailing_bytes == 0
        assert (cap[:] == frames).all()
        flat = cap.read_flat()
        assert flat.shape == (cap.n_flat_samples, 2)
        assert (lay.lane.encode_flat(flat) == np.concatenate([lay.encode(f) for f in frames])).all()


def test_studio_split_files_read_as_one_stream(tmp_path):
    lay = LAYOUTS["2lane-i"]
    frames = _frames(lay, 3)
    paths = write_capture(tmp_path / "adc_data.bin", frames, lay, max_file_bytes=1001)  # splits mid-sample
    assert [p.name for p in paths[:3]] == ["adc_data.bin", "adc_data_1.bin", "adc_data_2.bin"]
    assert sum(p.stat().st_size for p in paths) == 3 * lay.frame_bytes
    for start in (paths[0], paths[2]):
        with open_capture(start, lay) as cap:
            assert cap.paths == tuple(paths) and (cap[:] == frames).all()
    with open_capture(paths[0], lay, split=False) as cap:
        assert cap.paths == (paths[0],) and (cap.n_frames, cap.n_complete_frames, cap.trailing_bytes) == (2, 1, 233)
    # continuous-capture naming adc_data_0.bin, adc_data_1.bin, ...
    for k, p in enumerate(paths):
        os.rename(p, tmp_path / f"cont_{k}.bin")
    with open_capture(tmp_path / "cont_1.bin", lay) as cap:
        assert cap.paths[0].name == "cont_0.bin" and (cap[2] == frames[2]).all()


def test_cli_split_files_and_missing_parts(tmp_path):
    lay = LAYOUTS["2lane-q"]
    frames = _frames(lay, 3)
    paths = write_capture(tmp_path / "run", frames, lay, format="cli", max_file_bytes=700)
    assert paths[0].name == "run_Raw_0.bin" and len(paths) == -(-3 * lay.frame_bytes // 700)
    assert detect_format(tmp_path / "run") == "cli"
    for p in (tmp_path / "run", paths[1], paths[-1]):
        with open_capture(p, lay) as cap:
            assert cap.format == "cli" and (cap[:] == frames).all()
    # rewriting with fewer parts removes the stale ones
    again = write_capture(tmp_path / "run_Raw_0.bin", frames[:1], lay, format="cli", max_file_bytes=700)
    assert not (tmp_path / f"run_Raw_{len(again)}.bin").exists()
    with open_capture(again[0], lay) as cap:
        assert cap.n_frames == 1 and (cap[0] == frames[0]).all()
    # a hole in the numbering is an error, not silently shorter data
    paths = write_capture(tmp_path / "gap", frames, lay, format="cli", max_file_bytes=700)
    paths[1].unlink()
    with pytest.raises(CaptureError, match="gap_Raw_1.bin is missing"):
        open_capture(paths[0], lay)
    paths[0].unlink()
    with pytest.raises(CaptureError, match="must start with part 0"):
        open_capture(paths[2], lay)


def test_explicit_list_of_parts(tmp_path):
    lay = LAYOUTS["real"]
    frames = _frames(lay, 2)
    paths = write_capture(tmp_path / "a.bin", frames, lay, max_file_bytes=50)
    with open_capture([str(p) for p in paths], lay, format="studio") as cap:
        assert (cap[:] == frames).all()


def test_pcap_link_layers_and_other_ports(tmp_path):
    lay = LAYOUTS["2lane-i"]
    frames = _frames(lay, 2)
    stream = b"".join(lay.to_bytes(f) for f in frames)
    pk = packetize(stream, 256)
    # Ethernet with a VLAN tag, written with dpkt directly; config traffic on port 4096 in between
    path = tmp_path / "vlan.pcap"
    with open(path, "wb") as f:
        w = dpkt.pcap.Writer(f, snaplen=65535)
        for i, p in enumerate(pk):
            udp = dpkt.udp.UDP(sport=1024, dport=4098, data=encode_packet(*p))
            udp.ulen = len(udp)
            ip = dpkt.ip.IP(src=b"\xc0\xa8\x21\xb4", dst=b"\xc0\xa8\x21\x1e", p=17, data=udp)
            ip.len = len(ip)
            eth = bytes(dpkt.ethernet.Ethernet(src=b"\x01" * 6, dst=b"\x02" * 6, type=0x0800, data=ip))
            tagged = eth[:12] + b"\x81\x00\x00\x05" + eth[12:]
            w.writepkt(tagged, ts=i * 1e-4)
            if i % 3 == 0:
                w.writepkt(eth[:36] + b"\x10\x00" + eth[38:], ts=i * 1e-4)  # same datagram to port 4096
    with open_capture(path, lay) as cap:
        assert cap.n_complete_frames == 2 and (cap[:] == frames).all()
        assert cap.info["other_ports"] == {4096: len(range(0, len(pk), 3))}
    # pcapng with Linux cooked headers, and the writer's per-packet port
    path = tmp_path / "sll.pcapng"
    with PcapWriter(path, container="pcapng", linktype="sll") as w:
        for p in pk:
            w.write(p.seq, p.byte_count, p.data)
            w.write_packet(b"\x5a\xa5" + bytes(8), dport=4096)
    assert detect_format(path) == "pcap"
    with open_capture(path, lay) as cap:
        assert cap.container == "pcapng" and (cap[:] == frames).all() and cap.info["linktype"] == 113
    with open_capture(path, lay, port=4096) as cap:
        assert cap.n_complete_frames == 0  # the 4096 datagrams are not ADC data


def test_detect_format(tmp_path):
    lay = LAYOUTS["2lane-i"]
    frames = _frames(lay, 1)
    for fmt in FORMATS:
        path = write_capture(tmp_path / ("x" + NAMES[fmt]), frames, lay, format=fmt)[0]
        assert detect_format(path) == fmt
    odd = tmp_path / "capture.dat"
    odd.write_bytes(bytes(64))
    assert detect_format(odd) == "studio"
    fake = tmp_path / "fake.pcap"
    fake.write_bytes(bytes(64))
    with pytest.raises(CaptureError, match="no pcap/pcapng header"):
        detect_format(fake)
    with pytest.raises(CaptureError, match="no such file"):
        detect_format(tmp_path / "absent.bin")
    with pytest.raises(CaptureError, match="folder"):
        detect_format(tmp_path)


def test_flat_stream_without_config(tmp_path):
    lay = LAYOUTS["2lane-q"]
    frames = _frames(lay, 2)
    path = write_capture(tmp_path / "f.pcap", frames, lay, format="pcap")[0]
    with open_capture(path, iq_order="q-first") as cap:
        assert cap.layout is None and cap.n_frames is None
        assert cap.n_flat_samples == 2 * lay.frame_words // 2
        flat = cap.read_flat()
        assert (flat == frames.reshape(-1, 2)).all()
        assert (cap.read_flat(6, 4) == flat[6:10]).all()
        assert (np.concatenate(list(cap.iter_flat(10))) == flat).all()
        with pytest.raises(CaptureError, match="without a config"):
            cap[0]
    # a stream that ends inside a lane group: the group is not a sample
    p2 = write_stream(tmp_path / "s.bin", bytes(8 * 5 + 6))[0]
    with open_capture(p2) as cap:
        assert cap.n_flat_samples == 10 and cap.trailing_bytes == 6


def test_large_sparse_capture_constant_memory(tmp_path):
    """A 6 GiB Studio file (sparse: no disk used) is indexed and read frame by frame in constant memory."""
    lay = FrameLayout(64, 2, 4, 256)  # 512 KiB frames
    path = tmp_path / "big.bin"
    size = 6 << 30
    with open(path, "wb") as f:
        f.truncate(size)
        f.seek(size - lay.frame_bytes)
        last = _frames(lay, 1, seed=9)[0]
        f.write(lay.to_bytes(last))
    tracemalloc.start()
    try:
        with open_capture(path, lay) as cap:
            assert cap.n_complete_frames == size // lay.frame_bytes and cap.trailing_bytes == 0
            for k in (0, 5000, len(cap) - 1):
                adc = cap[k]
            assert (adc == last).all()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 6 * lay.frame_bytes


def test_packet_index_stays_small_for_clean_and_lossy_captures(tmp_path):
    lay = FrameLayout(8, 2, 4, 64)
    frames = _frames(lay, 40)
    stream = b"".join(lay.to_bytes(f) for f in frames)
    pk = packetize(stream, 1456)
    assert len(pk) > 400
    path = write_packets(tmp_path / "clean.dca", pk)
    with open_capture(path, lay) as cap:
        assert cap._stream.index.runs["n"].size <= 2
        assert (cap[39] == frames[39]).all()
    lossy = [p for p in pk if p.seq % 50 != 0]
    path = write_packets(tmp_path / "lossy.pcap", lossy, "pcap")
    with open_capture(path, lay) as cap:
        assert cap.lost_packets == len(pk) // 50
        assert cap._stream.index.runs["n"].size <= len(pk) // 50 + 2


def test_four_lane_device_from_a_real_config(tmp_path):
    cfg = RadarConfig.default().replace(n_loops=4, n_samples=32)
    lay = FrameLayout.from_config(cfg, device="xwr14xx")
    assert lay.lane.lanes == 4 and lay.frame_bytes == cfg.frame_bytes
    frames = _frames(lay, 2)
    path = write_capture(tmp_path / "x.pcap", frames, cfg, format="pcap", device="xwr14xx")[0]
    with open_capture(path, cfg, device="xwr14xx") as cap:
        assert (cap[:] == frames).all()
    with open_capture(path, cfg) as cap:  # read as 2-lane: same size, other numbers
        assert cap.n_complete_frames == 2 and not (cap[0] == frames[0]).all()
    with open_capture(path, device="xwr14xx", iq_order=lay.iq_order) as cap:  # flat: 4 lanes per sample
        flat = cap.read_flat()
        assert (flat.reshape(2, 4, 2, 32, 4, 2) == frames.transpose(0, 1, 2, 4, 3, 5)).all()
