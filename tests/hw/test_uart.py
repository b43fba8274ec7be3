"""The demo's data-port TLV stream: round trips, every TLV, and hostile input."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmcw.errors import HardwareError
from fmcw.pointcloud import PointCloud
from hw.uart import (
    MAGIC_WORD,
    TLV,
    ProcessingStats,
    TemperatureReport,
    UartPacketError,
    UartParser,
    build_packet,
    parse_bytes,
    parse_packet,
    q9_to_db,
    read_frames,
)


def _cloud(n=5, seed=0, frame=0):
    rng = np.random.default_rng(seed)
    return PointCloud.from_fields(
        frame=frame,
        x_m=rng.uniform(-2, 2, n), y_m=rng.uniform(0.5, 5, n), z_m=rng.uniform(-1, 1, n),
        velocity_mps=rng.uniform(-3, 3, n), snr_db=rng.uniform(8, 40, n).round(1),
        power_db=rng.uniform(50, 90, n).round(1),
        range_bin=rng.integers(1, 200, n), doppler_bin=rng.integers(-16, 16, n),
    )


def test_sdk3_round_trip_of_every_tlv():
    cloud = _cloud(7)
    rp = np.arange(256, dtype=np.uint16) * 7
    npf = np.arange(256, dtype=np.uint16)
    az = (np.arange(256 * 8) % 50 - 25 + 1j * (np.arange(256 * 8) % 30)).reshape(256, 8)
    rd = (np.arange(256 * 16) % 4000).astype(np.uint16).reshape(256, 16)
    stats = ProcessingStats(1.5e-3, 2e-3, 40e-3, 0.0, 35.0, 12.0)
    temp = TemperatureReport(True, 1234, (40, 41, 42, 43), (44, 45, 46), 39, (38, 37))
    pkt = build_packet(42, cloud, range_profile=rp, noise_profile=npf, azimuth_heatmap=az,
                       azimuth_elevation_heatmap=az, range_doppler_heatmap=rd, stats=stats, temperature=temp,
                       extra_tlvs=[(1020, b"\x01\x02")], subframe=1)
    assert len(pkt) % 32 == 0 and pkt[:8] == MAGIC_WORD
    f = parse_packet(pkt)
    assert f.frame_number == 42 and f.subframe == 1 and f.sdk_version[:2] == (3, 5)
    assert f.platform_name == "xWR16xx" and f.num_detected_obj == 7
    for name in ("x_m", "y_m", "z_m", "velocity_mps"):
        np.testing.assert_allclose(f.cloud.points[name], cloud.points[name], rtol=1e-6)
    np.testing.assert_allclose(f.cloud.snr_db, cloud.snr_db, atol=0.051)
    np.testing.assert_allclose(f.cloud.power_db, cloud.power_db, atol=0.11)
    np.testing.assert_allclose(f.cloud.range_m, np.linalg.norm(cloud.xyz, axis=1), rtol=1e-5)
    np.testing.assert_allclose(f.cloud.azimuth_rad, np.arctan2(cloud.x_m, cloud.y_m), rtol=1e-5)
    assert (f.cloud.points["frame"] == 42).all() and f.cloud.frame == 42
    np.testing.assert_array_equal(f.range_profile, rp)
    np.testing.assert_array_equal(f.noise_profile, npf)
    assert f.azimuth_heatmap.shape == (256, 8)  # range-bin count from the range profile
    np.testing.assert_allclose(f.azimuth_heatmap, az)
    np.testing.assert_allclose(f.azimuth_elevation_heatmap, az)
    np.testing.assert_array_equal(f.range_doppler_heatmap, rd)
    assert f.stats == stats
    assert f.temperature == temp
    assert f.unknown_tlvs == {1020: b"\x01\x02"}
    assert not f.warnings


def test_heatmap_is_imag_first_on_the_wire():
    pkt = build_packet(1, None, azimuth_heatmap=np.array([3 + 4j]))
    value = pkt[40 + 8: 40 + 8 + 4]
    assert struct.unpack("<hh", value) == (4, 3)  # imag, real


def test_q9_to_db():
    assert q9_to_db([512])[0] == pytest.approx(20 * np.log10(2), rel=1e-6)


def test_sdk2_q_format_points_with_config():
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default()
    cloud = _cloud(6)
    pkt = build_packet(9, cloud, sdk=2, xyz_q_format=9)
    f = parse_packet(pkt, cfg)
    assert f.sdk_version[0] == 2
    np.testing.assert_allclose(f.cloud.x_m, cloud.x_m, atol=1 / 512)
    np.testing.assert_allclose(f.cloud.y_m, cloud.y_m, atol=1 / 512)
    np.testing.assert_array_equal(f.cloud.range_bin, cloud.range_bin)
    np.testing.assert_array_equal(f.cloud.doppler_bin, cloud.doppler_bin)
    np.testing.assert_allclose(f.cloud.velocity_mps, cloud.doppler_bin * cfg.velocity_bin_mps(), rtol=1e-5)
    assert f.peak_value.dtype == np.uint16 and np.isnan(f.cloud.snr_db).all()


def test_sdk2_points_without_config_have_unknown_velocity():
    f = parse_packet(build_packet(1, _cloud(2), sdk=2))
    assert np.isnan(f.cloud.velocity_mps).all()


def test_xwr14xx_36_byte_header():
    pkt = build_packet(3, _cloud(2), sdk=2, platform=0xA1443)
    (total,) = struct.unpack_from("<I", pkt, 12)
    assert total == len(pkt)
    f = parse_packet(pkt)
    assert f.frame_number == 3 and len(f.cloud) == 2 and f.subframe == 0


def test_points_use_config_bins():
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default()
    pc = PointCloud.from_fields(x_m=[0.0], y_m=[2.0], z_m=[0.0], velocity_mps=[cfg.velocity_bin_mps() * 3])
    f = parse_packet(build_packet(1, pc), cfg)
    assert f.cloud.range_bin[0] == round(2.0 / cfg.range_bin_m())
    assert f.cloud.doppler_bin[0] == 3
    rd = np.zeros((cfg.adc.range_fft_size, cfg.tdm.doppler_fft_size), np.uint16)
    f = parse_packet(build_packet(1, None, range_doppler_heatmap=rd), cfg)
    assert f.range_doppler_heatmap.shape == rd.shape


def test_feed_byte_by_byte_equals_whole():
    packets = [build_packet(k, _cloud(k % 4, k)) for k in range(1, 6)]
    stream = b"".join(packets)
    p = UartParser(clock=None)
    got = []
    for i in range(len(stream)):
        got += p.feed(stream[i:i + 1])
    assert [f.frame_number for f in got] == [1, 2, 3, 4, 5]
    assert p.stats.bytes_dropped == 0 and p.stats.packets == 5


def test_garbage_is_dropped_and_counted():
    pkt = build_packet(1, _cloud(3))
    garbage = bytes(range(256)) * 3 + MAGIC_WORD[:5]
    frames, stats = parse_bytes(garbage + pkt + b"\xff" * 13 + build_packet(2, None))
    assert [f.frame_number for f in frames] == [1, 2]
    assert stats.bytes_dropped == len(garbage) + 13
    assert stats.packets == 2


def test_truncated_packet_resyncs_on_next_magic():
    a, b, c = (build_packet(k, _cloud(4, k)) for k in (1, 2, 3))
    cut = a[: len(a) - 40]  # into the side-info TLV
    frames, stats = parse_bytes(cut + b + c)
    assert [f.frame_number for f in frames] == [2, 3]
    assert stats.packets_truncated == 1
    assert stats.bytes_dropped == len(cut)


def test_packet_that_lost_only_its_padding_is_kept():
    a, b = build_packet(1, _cloud(4)), build_packet(2, _cloud(4))
    assert len(a) - 136 == 24  # 40 header + 72 points + 24 side info, padded to 160
    frames, stats = parse_bytes(a[:-20] + b)
    assert [f.frame_number for f in frames] == [1, 2]
    assert stats.packets_truncated == 1 and stats.bytes_dropped == 0


def test_truncated_tlv_inside_a_complete_length():
    pkt = bytearray(build_packet(5, _cloud(4)))
    # claim a longer points TLV than the packet holds
    struct.pack_into("<I", pkt, 44, 10_000)
    frames, stats = parse_bytes(bytes(pkt) + build_packet(6, None))
    assert [f.frame_number for f in frames] == [6]
    assert stats.packets_corrupt == 1 and stats.bytes_dropped == len(pkt)
    with pytest.raises(UartPacketError, match="runs past the packet end"):
        parse_packet(bytes(pkt))


def test_huge_length_is_corrupt_not_a_wait():
    pkt = bytearray(build_packet(1, _cloud(2)))
    struct.pack_into("<I", pkt, 12, 0xFFFFFFF0)
    p = UartParser(clock=None)
    assert p.feed(bytes(pkt)) == []
    assert p.stats.packets_corrupt == 1
    good = build_packet(2, None)
    assert [f.frame_number for f in p.feed(good)] == [2]
    assert p.pending_bytes == 0


def test_plausible_but_wrong_length_recovers_at_next_packet():
    # a header claiming 1 MiB: the parser must not sit on the stream for a MiB
    pkt = bytearray(build_packet(1, _cloud(2)))
    struct.pack_into("<I", pkt, 12, 1 << 20)
    p = UartParser(clock=None)
    frames = p.feed(bytes(pkt) + build_packet(2, _cloud(1)) + build_packet(3, None))
    assert [f.frame_number for f in frames] == [1, 2, 3]  # frame 1's TLVs are whole
    assert p.stats.packets_truncated == 1 and p.stats.bytes_dropped == 0
    # the same with a TLV that claims more than there is before the next packet
    struct.pack_into("<I", pkt, 44, 200)
    p = UartParser(clock=None)
    frames = p.feed(bytes(pkt) + build_packet(2, _cloud(1)))
    assert [f.frame_number for f in frames] == [2] and p.stats.bytes_dropped == len(pkt)


def test_wrong_magic_word():
    pkt = bytearray(build_packet(1, None))
    pkt[3] ^= 0xFF
    with pytest.raises(UartPacketError, match="magic word"):
        parse_packet(bytes(pkt))
    frames, stats = parse_bytes(bytes(pkt))
    assert frames == [] and stats.bytes_dropped == len(pkt)


def test_too_many_tlvs_and_short_packets():
    pkt = bytearray(build_packet(1, None))
    struct.pack_into("<I", pkt, 32, 1000)
    with pytest.raises(UartPacketError, match="TLV count"):
        parse_packet(bytes(pkt))
    with pytest.raises(UartPacketError, match="shorter than a header"):
        parse_packet(MAGIC_WORD)


def test_inconsistent_points_length():
    pc = _cloud(3)
    pkt = bytearray(build_packet(1, pc, side_info=False))
    struct.pack_into("<I", pkt, 44, 47)  # not a multiple of 16 but within the packet
    with pytest.raises(UartPacketError, match="multiple of 16"):
        parse_packet(bytes(pkt))


def test_frame_gaps_counted():
    frames, stats = parse_bytes(b"".join(build_packet(k, None) for k in (1, 2, 5, 6, 9)))
    assert len(frames) == 5 and stats.frames_missing == 4


def test_partial_packet_at_end_is_counted_on_flush():
    pkt = build_packet(1, _cloud(2))
    frames, stats = parse_bytes(pkt + pkt[:30])
    assert len(frames) == 1 and stats.bytes_dropped == 30


def test_magic_word_inside_a_payload_does_not_cut_the_packet():
    prof = np.frombuffer(MAGIC_WORD * 4, "<u2").astype(np.uint16)
    pkt = build_packet(1, None, range_profile=prof)
    p = UartParser(clock=None)
    got = []
    for i in range(0, len(pkt), 7):
        got += p.feed(pkt[i:i + 7])
    assert len(got) == 1 and p.stats.bytes_dropped == 0
    np.testing.assert_array_equal(got[0].range_profile, prof)


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=3000), st.integers(0, 3000))
def test_random_bytes_never_crash_and_are_counted(noise, where):
    good = build_packet(7, _cloud(3))
    stream = noise[:where] + good + noise[where:]
    t0 = time.monotonic()
    p = UartParser(clock=None)
    frames = p.feed(stream)
    p.flush()
    assert time.monotonic() - t0 < 20  # hang guard: 3 kB of noise, never a stuck parser
    assert all(isinstance(f.cloud, PointCloud) for f in frames)
    accounted = sum(f.packet_bytes for f in frames) + p.stats.bytes_dropped
    assert accounted == len(stream)


class _FakePort:
    """A serial-like object that plays back chunks, then times out."""

    def __init__(self, chunks):
        self.chunks = list(chunks)
        self.port = "fake"

    @property
    def in_waiting(self):
        return len(self.chunks[0]) if self.chunks else 0

    def read(self, n):
        if not self.chunks:
            time.sleep(0.01)
            return b""
        c = self.chunks.pop(0)
        if len(c) > n:
            self.chunks.insert(0, c[n:])
            c = c[:n]
        return c


def test_read_frames_from_a_serial_like_port():
    chunks = [b"\x00junk", build_packet(1, _cloud(2))[:50], build_packet(1, _cloud(2))[50:], build_packet(2, None)]
    port = _FakePort(chunks)
    parser = UartParser()
    frames = list(read_frames(port, max_frames=2, parser=parser))
    assert [f.frame_number for f in frames] == [1, 2]
    assert frames[0].cloud.timestamp_s > 1e9  # host clock
    assert parser.stats.bytes_dropped == 5


@pytest.mark.timeout(10)
def test_read_frames_idle_timeout_is_an_error():
    port = _FakePort([b"garbage without any packet"])
    with pytest.raises(HardwareError, match="no data-port packet"):
        list(read_frames(port, idle_timeout_s=0.2))


def test_a_vanishing_data_port_is_a_hardware_error():
    import serial

    class Unplugged(_FakePort):
        def read(self, n):
            raise serial.SerialException("device reports readiness to read but returned no data")

    with pytest.raises(HardwareError, match="reading the data port .* failed: device reports"):
        list(read_frames(Unplugged([]), idle_timeout_s=1.0))


def test_read_frames_total_timeout_stops_quietly():
    port = _FakePort([])
    t0 = time.monotonic()
    assert list(read_frames(port, timeout_s=0.1, idle_timeout_s=5)) == []
    assert time.monotonic() - t0 < 4.5  # the 0.1 s total timeout, not the 5 s idle one, ended it


def test_tlv_type_numbers():
    assert (TLV.DETECTED_POINTS, TLV.RANGE_PROFILE, TLV.NOISE_PROFILE, TLV.AZIMUTH_STATIC_HEATMAP,
            TLV.RANGE_DOPPLER_HEATMAP, TLV.STATS, TLV.DETECTED_POINTS_SIDE_INFO,
            TLV.AZIMUTH_ELEVATION_STATIC_HEATMAP, TLV.TEMPERATURE_STATS) == tuple(range(1, 10))


@pytest.mark.parametrize("n", [20, 35, 36, 37, 38, 39])
def test_short_buffer_after_the_magic_word_is_a_packet_error_not_struct_error(n):
    # issue 16: a 36-39-byte buffer with the magic word used to raise struct.error
    head = MAGIC_WORD + struct.pack("<III", 0x03060004, 64, 0xA1642)
    buf = (head + bytes(40))[:n]
    with pytest.raises(UartPacketError, match="header"):
        parse_packet(buf)
    frames, stats = parse_bytes(buf)
    assert frames == [] and stats.bytes_dropped == n


def test_stats_and_temperature_from_short_bytes_are_packet_errors():
    with pytest.raises(UartPacketError, match="stats TLV"):
        ProcessingStats.from_bytes(b"\x00" * 23)
    with pytest.raises(UartPacketError, match="temperature TLV"):
        TemperatureReport.from_bytes(b"\x00" * 27)


def test_every_struct_read_goes_through_the_bounds_check():
    import inspect

    import hw.uart as uart

    source = inspect.getsource(uart)
    calls = [line for line in source.splitlines() if "unpack_from(" in line and "def _unpack" not in line]
    # the one unpack_from call is the checked one inside _unpack (and its docstring)
    assert len(calls) == 2 and all("st.unpack_from(buf, pos)" in c for c in calls), calls


def test_frame_number_going_back_is_a_reset_not_a_gap():
    frames, stats = parse_bytes(b"".join(build_packet(k, None) for k in (5, 6, 1, 2, 4)))
    assert len(frames) == 5
    assert stats.frames_missing == 1 and stats.frame_number_resets == 1
    assert (stats.first_frame_number, stats.last_frame_number) == (5, 4)


def test_non_finite_points_give_unknown_bins_not_warnings():
    from fmcw.config import RadarConfig

    pc = PointCloud.from_fields(x_m=[np.nan, 1e30], y_m=[1.0, 1e30], z_m=[0.0, 0.0], velocity_mps=[np.inf, 0.0])
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        f = parse_packet(build_packet(1, pc), RadarConfig.default())
    np.testing.assert_array_equal(f.cloud.range_bin, [-1, -1])
    assert f.cloud.doppler_bin[0] == -1


def _longest_header_then_magic_words(n_bytes: int) -> bytes:
    """One plausible header announcing the largest packet, then only magic words (issue 22)."""
    from hw.uart import DEFAULT_MAX_PACKET_BYTES, MAGIC_WORD

    pkt = bytearray(build_packet(1, None))
    struct.pack_into("<I", pkt, 12, DEFAULT_MAX_PACKET_BYTES)  # totalPacketLen
    head = bytes(pkt[:40])
    return head + MAGIC_WORD * ((n_bytes - len(head)) // len(MAGIC_WORD))


def _feed_cpu_s(data: bytes, chunk: int = 64 * 1024) -> float:
    """Least CPU time of three runs of the stream parser over ``data`` in ``board parse``'s chunks."""
    best = float("inf")
    for _ in range(3):
        parser = UartParser(clock=None)
        decoded = 0
        t0 = time.process_time()
        for i in range(0, len(data), chunk):
            decoded += sum(f.packet_bytes for f in parser.feed(data[i:i + chunk]))
        best = min(best, time.process_time() - t0)
        assert decoded + parser.stats.bytes_dropped + parser.pending_bytes == len(data)  # every byte accounted for
    return best


def test_a_long_pending_packet_is_scanned_once_not_on_every_chunk():
    # The pending packet used to be rescanned for magic words on every 64 KiB chunk: 4x the bytes cost ~16x
    # the CPU (1 MiB 3 s, 4 MiB 33 s). Resuming the scan makes the work linear: 4x the bytes, ~4x the CPU.
    small = _feed_cpu_s(_longest_header_then_magic_words(1 << 20))
    large = _feed_cpu_s(_longest_header_then_magic_words(4 << 20))
    assert large / max(small, 1e-3) < 8.0, (small, large)
