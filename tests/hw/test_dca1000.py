"""DCA1000EVM control and data: the protocol, real traffic, the emulator, losses and silence."""

from __future__ import annotations

import json
from pathlib import Path
import socket
import threading
import time

import numpy as np
import pytest

from fmcw.errors import HardwareError, ParameterError
from hw.dca1000 import (
    CONFIG_PORT,
    DATA_PORT,
    DCA_REPLY_PORT,
    DEFAULT_DCA_IP,
    DEFAULT_HOST_IP,
    DCA1000,
    Command,
    DataReceiver,
    FpgaVersion,
    Reply,
    async_status_names,
    decode_command,
    decode_data_header,
    decode_reply,
    encode_command,
    encode_data_header,
    encode_reply,
    fpga_config_payload,
    record,
    record_config_payload,
)
from hw.emulator import EmulatedDCA1000, Faults

pytestmark = pytest.mark.timeout(60)

LOCAL = "127.0.0.1"


def _udp_datagrams(path):
    import dpkt

    out = []
    with open(path, "rb") as f:
        for ts, buf in dpkt.pcap.Reader(f):
            ip = dpkt.ethernet.Ethernet(buf).data
            udp = ip.data
            out.append((socket.inet_ntoa(ip.src), udp.sport, socket.inet_ntoa(ip.dst), udp.dport, bytes(udp.data)))
    return out


# ------------------------------------------------------------------ protocol


def test_commands_are_what_ti_tools_send():
    assert encode_command(Command.SYSTEM_ALIVENESS).hex() == "5aa509000000aaee"
    assert encode_command(Command.RECORD_START).hex() == "5aa505000000aaee"
    # 2 lanes, 16 bit, raw mode, LVDS capture to Ethernet, 30 s LVDS timeout
    assert encode_command(Command.CONFIG_FPGA, fpga_config_payload(2, 16)).hex() == "5aa50300060001020102031eaaee"
    assert fpga_config_payload(4, 12)[1:5:3] == bytes([1, 1])
    # 1470-byte packets, 25 us delay (3125 clocks of 8 ns)
    assert encode_command(Command.CONFIG_RECORD, record_config_payload(25)).hex() == "5aa50b000600be05350c0000aaee"
    assert record_config_payload(5)[2:4] == (625).to_bytes(2, "little")


def test_command_and_reply_round_trip_and_malformed_input():
    pkt = encode_command(Command.CONFIG_FPGA, b"\x01\x02\x01\x02\x03\x1e")
    assert decode_command(pkt) == (Command.CONFIG_FPGA, b"\x01\x02\x01\x02\x03\x1e")
    assert decode_reply(encode_reply(Command.RECORD_STOP, 5)) == Reply(Command.RECORD_STOP, 5)
    for bad in (b"", b"\x5a\xa5", pkt[:-1], b"\x00" + pkt[1:], pkt[:-2] + b"\x00\x00"):
        with pytest.raises(HardwareError):
            decode_command(bad)
    with pytest.raises(HardwareError, match="framing"):
        decode_reply(b"\x00" * 8)
    with pytest.raises(HardwareError, match="expected 8"):
        decode_reply(b"\x5a\xa5")
    with pytest.raises(ParameterError):
        encode_command(1, bytes(600))
    with pytest.raises(ParameterError, match="lanes"):
        fpga_config_payload(3, 16)
    with pytest.raises(ParameterError, match="adc_bits"):
        fpga_config_payload(2, 10)
    with pytest.raises(ParameterError, match="packet_delay_us"):
        record_config_payload(1e6)


def test_data_header():
    h = encode_data_header(7, (3 << 32) + 1456)
    assert len(h) == 10 and decode_data_header(h) == (7, (3 << 32) + 1456)


def test_fpga_version_bits():
    v = FpgaVersion.from_status(0x0402)
    assert (v.major, v.minor, v.playback) == (2, 8, False) and str(v) == "2.8"
    assert FpgaVersion.from_status(FpgaVersion(3, 1, True).to_status()) == FpgaVersion(3, 1, True)
    assert async_status_names(0x0100) == ["record completed"]
    assert async_status_names(0x0201) == ["no LVDS data", "LVDS buffer full"]


# ------------------------------------------------------------------ real traffic


def test_real_config_command_pcap_decodes_to_the_right_replies(data_file):
    datagrams = _udp_datagrams(data_file("pcap/dca1000_config_commands.pcap"))
    assert all((src, sport, dst, dport) == (DEFAULT_DCA_IP, DCA_REPLY_PORT, DEFAULT_HOST_IP, CONFIG_PORT)
               for src, sport, dst, dport, _ in datagrams)
    replies = [decode_reply(d) for *_, d in datagrams]
    assert [r.code for r in replies] == [
        Command.RESET_FPGA, Command.RESET_RADAR, Command.RECORD_START, Command.RECORD_STOP,
        Command.CONFIG_RECORD, Command.CONFIG_FPGA, Command.CONFIG_EEPROM, Command.SYSTEM_ALIVENESS,
        Command.SYSTEM_STATUS, Command.READ_FPGA_VERSION,
    ]
    assert all(r.ok for r in replies[:-1])
    assert FpgaVersion.from_status(replies[-1].status) == FpgaVersion(2, 8, False)


class ReplayDCA:
    """Answers commands with recorded replies; after record start sends recorded data packets.

    Data goes out from the port the replies come from, as the real card sends both from port 1024.
    """

    def __init__(self, replies, data=(), async_after_data=()):
        self.replies = {decode_reply(r).code: r for r in replies}
        self.data = list(data)
        self.async_after_data = list(async_after_data)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOCAL, 0))
        self.sock.settimeout(0.05)
        self.address = self.sock.getsockname()
        self.data_dest = None
        self.received = []
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._loop, daemon=True)
        self._t.start()

    def _loop(self):
        while not self._stop.is_set():
            try:
                pkt, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            except OSError:
                return
            code, _ = decode_command(pkt)
            self.received.append(code)
            self.sock.sendto(self.replies.get(code, encode_reply(code, 0)), addr)
            if code == Command.RECORD_START:
                for d in self.data:
                    self.sock.sendto(d, self.data_dest)
                for a in self.async_after_data:
                    self.sock.sendto(a, addr)

    def close(self):
        self._stop.set()
        self._t.join(2)
        self.sock.close()


def test_real_capture_session_replayed(data_file, tmp_path):
    """The one-frame pcap: replies and data of a real session drive record() to the same bytes."""
    datagrams = _udp_datagrams(data_file("pcap/dca1000_one_frame.pcap"))
    replies = [d for *_, dport, d in datagrams if dport == CONFIG_PORT and decode_reply(d).code != Command.SYSTEM_STATUS]
    asyncs = [d for *_, dport, d in datagrams if dport == CONFIG_PORT and decode_reply(d).code == Command.SYSTEM_STATUS]
    data = [d for *_, dport, d in datagrams if dport == DATA_PORT]
    assert len(data) == 12 and sum(len(d) - 10 for d in data) == 16384
    replay = ReplayDCA(replies, data, asyncs)
    try:
        with DataReceiver(LOCAL, 0) as rx, DCA1000(LOCAL, LOCAL, config_port=replay.address[1],
                                                     host_config_port=0, timeout_s=1.0) as dca:
            replay.data_dest = rx.address
            result = record(tmp_path, None, duration_s=1.0, dca=dca, receiver=rx, idle_timeout_s=0.3)
    finally:
        replay.close()
    assert replay.received[:5] == [Command.SYSTEM_ALIVENESS, Command.RESET_FPGA, Command.READ_FPGA_VERSION,
                                   Command.CONFIG_FPGA, Command.CONFIG_RECORD]
    assert result.stats.packets == 12 and result.stats.lost_packets == 0
    assert result.path.read_bytes() == b"".join(d[10:] for d in data)
    meta = json.loads(result.sidecar.read_text())
    assert meta["stats"]["lost_packets"] == 0
    assert meta["dca1000"]["async_status"] == [{"status": 0x0100, "names": ["record completed"]}]
    assert meta["format"] == "fmcw-record-sidecar" and meta["capture"] == {"format": "studio", "files": ["adc_data.bin"]}


# ------------------------------------------------------------------ control against the emulator


@pytest.fixture()
def emu():
    with EmulatedDCA1000(stream=bytes(range(256)) * 64) as e:
        yield e


def _client(emu, **kw):
    return DCA1000(LOCAL, LOCAL, config_port=emu.address[1], host_config_port=0, **kw)


def test_client_commands_against_the_emulator(emu):
    with _client(emu) as dca:
        dca.system_aliveness()
        assert dca.read_fpga_version() == FpgaVersion(2, 8, False)
        assert dca.system_status() == []
        dca.configure_fpga(lanes=4, adc_bits=14)
        dca.configure_record(packet_delay_us=5)
        dca.reset_radar()
        dca.reset_fpga()
    codes = [c for c, _ in emu.commands]
    assert codes == [Command.SYSTEM_ALIVENESS, Command.READ_FPGA_VERSION, Command.SYSTEM_STATUS,
                     Command.CONFIG_FPGA, Command.CONFIG_RECORD, Command.RESET_RADAR, Command.RESET_FPGA]
    assert emu.commands[3][1] == bytes([1, 1, 1, 2, 2, 30])
    assert emu.commands[4][1] == record_config_payload(5)


def test_lane_count_and_bits_from_the_config(emu):
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default()
    with _client(emu) as dca:
        dca.configure_fpga(cfg)
    assert emu.commands[-1][1] == fpga_config_payload(2, cfg.adc_bits)


def test_failure_status_raises_naming_the_command():
    with EmulatedDCA1000(fail={Command.CONFIG_FPGA: 1}) as emu:
        with _client(emu) as dca:
            with pytest.raises(HardwareError, match=r"configure FPGA failed with status 1"):
                dca.configure_fpga()


def test_a_dca1000_that_does_not_answer_times_out():
    with EmulatedDCA1000(answer=False) as emu:
        with _client(emu, timeout_s=0.2, retries=1) as dca:
            t0 = time.monotonic()
            with pytest.raises(HardwareError, match=r"did not answer system aliveness within 0.2 s \(2 tries\)"):
                dca.system_aliveness()
            assert time.monotonic() - t0 < 30  # hang guard (2 tries of 0.2 s)
    assert len(emu.commands) == 2  # sent twice


def test_nothing_listening_at_all_times_out():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((LOCAL, 0))
    port = sock.getsockname()[1]
    sock.close()
    with DCA1000(LOCAL, LOCAL, config_port=port, host_config_port=0, timeout_s=0.1, retries=0) as dca:
        with pytest.raises(HardwareError, match="did not answer"):
            dca.read_fpga_version()


def test_stale_and_async_packets_are_skipped():
    replay = ReplayDCA([encode_reply(Command.SYSTEM_ALIVENESS, 0)])
    try:
        with DCA1000(LOCAL, LOCAL, config_port=replay.address[1], host_config_port=0, timeout_s=0.5) as dca:
            # junk, an async status and a reply to another command arrive first
            for junk in (b"junk", encode_reply(Command.SYSTEM_STATUS, 0x0200), encode_reply(Command.RECORD_STOP, 0)):
                dca.sock.sendto(junk, dca.host_address)
            dca.system_aliveness()
            assert dca.async_status == [0x0200]
            assert dca.stale_replies == 2
    finally:
        replay.close()


def test_bind_failure_is_a_clear_error():
    with pytest.raises(HardwareError, match="give this computer the address"):
        DCA1000(LOCAL, "192.0.2.1", host_config_port=0)
    with pytest.raises(HardwareError, match="cannot bind the DCA1000 data socket"):
        DataReceiver("192.0.2.1", 0)


# ------------------------------------------------------------------ data


def _stream(n=200_000, seed=0):
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def _receive(tmp_path, stream, faults=None, rate_mbps=50.0, **kw):
    out = tmp_path / "rx.bin"
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(stream, data_address=rx.address, rate_mbps=rate_mbps, faults=faults) as emu:
            rx.source = emu.data_source
            with _client(emu) as dca:
                rx.start(out, max_bytes=kw.pop("max_bytes", len(stream)), idle_timeout_s=0.3, **kw)
                dca.start_record()
                stats = rx.join(20)
                dca.stop_record()
    return out.read_bytes(), stats


@pytest.mark.parametrize("batch", [True, False])
def test_receive_lossless(tmp_path, batch):
    stream = _stream()
    got, stats = _receive(tmp_path, stream, batch=batch)
    assert got == stream
    assert stats.packets == -(-len(stream) // 1456) and stats.lost_packets == 0 and stats.stopped_by == "bytes"
    assert stats.late_packets == stats.duplicate_packets == stats.offset_mismatches == 0
    assert stats.rcvbuf_bytes > 0


@pytest.mark.parametrize("batch", [True, False])
def test_gaps_duplicates_and_reordering_are_counted_and_placed(tmp_path, batch):
    stream = _stream()
    faults = Faults(drop={3, 50}, duplicate={10, 11}, reorder={20, 40})
    got, stats = _receive(tmp_path, stream, faults, batch=batch)
    assert stats.lost_packets == 2 and stats.lost_seq_sample == [3, 50]
    assert stats.duplicate_packets == 2 and stats.late_packets == 2
    assert stats.lost_bytes == 2 * 1456
    assert len(got) == len(stream)
    expect = bytearray(stream)
    for seq in (3, 50):
        expect[(seq - 1) * 1456: seq * 1456] = bytes(1456)  # zero-filled at the right place
    assert got == bytes(expect)


def test_lost_first_and_last_packets(tmp_path):
    stream = _stream(20 * 1456)
    got, stats = _receive(tmp_path, stream, Faults(drop={1, 20}), drain_s=0.05)
    # the last packet never came: the stream ends one packet early, by idle time-out
    assert stats.lost_packets == 1 and stats.stopped_by == "idle"
    assert got[:1456] == bytes(1456) and got[1456:] == stream[1456:19 * 1456]


@pytest.mark.parametrize("batch", [True, False])
def test_malformed_datagrams_are_counted_never_fatal(tmp_path, batch):
    out = tmp_path / "rx.bin"
    payload = _stream(1456 * 3)
    with DataReceiver(LOCAL, 0) as rx:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.bind((LOCAL, 0))
        rx.source = tx.getsockname()
        rx.start(out, max_bytes=len(payload), idle_timeout_s=0.3, batch=batch)
        send = lambda d: tx.sendto(d, rx.address)  # noqa: E731
        send(b"short")                                        # shorter than a header
        send(encode_data_header(1, 0))                        # a header without data
        send(encode_data_header(0, 0) + b"x" * 10)            # sequence 0
        send(encode_data_header(1, 0) + payload[:1456])
        send(encode_data_header(4_000_000_000, 1456) + b"y")  # implausible jump
        send(encode_data_header(2, 1456) + payload[1456:2912])
        send(encode_data_header(2, 1456) + payload[1456:2912])  # duplicate
        send(encode_data_header(3, 2912) + bytes(3000))       # larger than any DCA1000 packet
        send(encode_data_header(3, 1 << 40) + b"z" * 10)      # impossible byte count
        send(encode_data_header(1, 1000) + b"w" * 1000)       # behind the front, reaching past it
        send(encode_data_header(3, 2912) + payload[2912:])
        stats = rx.join(10)
        tx.close()
    assert out.read_bytes() == payload
    assert stats.malformed_packets == 4 and stats.corrupt_packets == 3 and stats.duplicate_packets == 1
    assert stats.lost_packets == 0 and stats.rejected_packets == 0
    assert stats.packets == 3


def test_no_data_at_all_is_an_error(tmp_path):
    with DataReceiver(LOCAL, 0) as rx:
        t0 = time.monotonic()
        with pytest.raises(HardwareError, match="no DCA1000 data"):
            rx.receive(tmp_path / "x.bin", first_packet_timeout_s=0.2)
        assert time.monotonic() - t0 < 30  # hang guard (first packet within 0.2 s)


def test_stop_and_duration_end_a_receive(tmp_path):
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(_stream(1456 * 8), data_address=rx.address, rate_mbps=5.0, repeat=True) as emu:
            rx.source = emu.data_source
            with _client(emu) as dca:
                dca.start_record()
                stats = rx.receive(tmp_path / "a.bin", duration_s=0.3)
                assert stats.stopped_by == "duration" and stats.packets > 0
                rx.start(tmp_path / "b.bin")
                time.sleep(0.2)
                rx.stop()
                assert rx.join(5).stopped_by == "stop"
                dca.stop_record()


def test_record_and_read_back_equal_to_what_was_sent(tmp_path):
    """Simulated ADC frames through the emulated DCA1000, the receiver and fmcw.capture."""
    from fmcw.capture import open_capture
    from fmcw.config import RadarConfig
    from fmcw.simulate import point_target, simulate_frame

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64)
    frames = [simulate_frame(cfg, point_target(2.0 + 0.1 * k, 0.5, 10.0), frame_index=k, seed=1) for k in range(3)]
    for fmt in ("studio", "cli", "packets", "pcap", "compressed"):
        out = tmp_path / fmt
        with DataReceiver(LOCAL, 0) as rx:
            with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=rx.address, rate_mbps=100) as emu:
                with _client(emu) as dca:
                    result = record(out, cfg, n_frames=3, dca=dca, receiver=rx, format=fmt)
            codes = [c for c, _ in emu.commands]
        assert Command.RECORD_START in codes and codes[-1] == Command.RECORD_STOP
        assert result.stats.lost_packets == 0
        cap = open_capture(result.path, cfg)
        assert cap.format == fmt and cap.n_complete_frames == 3 and cap.lost_packets == 0
        for k in range(3):
            np.testing.assert_array_equal(cap[k], frames[k])
        cap.close()
        meta = json.loads(result.sidecar.read_text())
        assert meta["n_complete_frames"] == 3 and meta["dca1000"]["fpga_version"] == "2.8"
        assert meta["capture"]["format"] == fmt and "profileCfg" in meta["config"]["text"]
    # compressed while receiving: --decompress gives the Studio recording's bytes, checked by the sidecar's SHA-256
    from fmcw.cli import main

    back = tmp_path / "back.bin"
    assert main(["capture", "compress", str(tmp_path / "compressed" / "adc_data.fmcwz"), "--decompress",
                 "-o", str(back), "--quiet"]) == 0
    assert back.read_bytes() == (tmp_path / "studio" / "adc_data.bin").read_bytes()


@pytest.mark.parametrize("fmt, names", [("studio", ["rx.bin", "rx_1.bin", "rx_2.bin"]),
                                         ("cli", ["rx_Raw_0.bin", "rx_Raw_1.bin", "rx_Raw_2.bin"])])
def test_receive_splits_files_like_the_ti_tools(tmp_path, fmt, names):
    """A stream past max_file_bytes goes on in numbered parts that fmcw.capture reads back as one stream."""
    from fmcw.capture.files import cli_paths, studio_paths

    stream = _stream(100_000, seed=3)
    stale = tmp_path / (("rx_3.bin") if fmt == "studio" else "rx_Raw_3.bin")
    stale.write_bytes(b"left from an earlier capture")
    out = tmp_path / ("rx.bin" if fmt == "studio" else "rx_Raw_0.bin")
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(stream, data_address=rx.address, rate_mbps=50.0,
                             faults=Faults(drop={20}, reorder={5, 28})) as emu:  # 28 straddles a split
            rx.source = emu.data_source
            with _client(emu) as dca:
                rx.start(out, max_bytes=len(stream), idle_timeout_s=0.3, format=fmt, max_file_bytes=40_000)
                dca.start_record()
                stats = rx.join(20)
                dca.stop_record()
    assert [Path(f).name for f in stats.files] == names
    assert [p.stat().st_size for p in map(Path, stats.files)] == [40_000, 40_000, 20_000]
    assert not stale.exists()
    parts = studio_paths(out) if fmt == "studio" else cli_paths(out)
    got = b"".join(p.read_bytes() for p in parts)
    lost = slice(19 * 1456, 20 * 1456)  # the dropped packet is zero-filled, wherever the split falls
    assert stats.lost_packets == 1 and got[lost] == bytes(1456)
    assert got[:lost.start] == stream[:lost.start] and got[lost.stop:] == stream[lost.stop:]


def test_record_with_losses_reports_them(tmp_path):
    from fmcw.capture import open_capture
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64)
    rng = np.random.default_rng(2)
    shape = (cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2)
    frames = [rng.integers(-2000, 2000, shape).astype(np.int16) for _ in range(2)]
    for fmt in ("studio", "packets", "compressed"):
        with DataReceiver(LOCAL, 0) as rx:
            with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=rx.address, rate_mbps=100,
                                 faults=Faults(drop={4}, duplicate={6}, reorder={8})) as emu:
                with _client(emu) as dca:
                    result = record(tmp_path / fmt, cfg, n_frames=2, dca=dca, receiver=rx, format=fmt)
        assert result.stats.lost_packets == 1 and result.stats.duplicate_packets == 1
        assert result.stats.late_packets == 1
        meta = json.loads(result.sidecar.read_text())
        assert meta["stats"]["lost_packets"] == 1
        cap = open_capture(result.path, cfg)
        if fmt == "packets":  # the log keeps the packets as received: the reader sees the loss too
            assert cap.lost_packets == 1 and cap.duplicate_packets == 1
        np.testing.assert_array_equal(cap[1], frames[1])  # packet 4 lies in frame 0
        cap.close()


def test_record_needs_a_length():
    with pytest.raises(ParameterError, match="n_frames"):
        record("/tmp/never", None)


# ------------------------------------------------------------------ hostile senders and headers


def test_decode_data_header_of_too_few_bytes_names_the_length():
    from fmcw.errors import CaptureError

    for n in range(10):
        with pytest.raises(CaptureError, match=f"packet of {n} bytes is shorter than the 10-byte header"):
            decode_data_header(bytes(n))
    with pytest.raises(ParameterError, match="seq"):
        encode_data_header(1 << 32, 0)


def test_missing_sequence_numbers_are_ranges_that_match_a_set():
    from hw.dca1000 import _Gaps

    rng = np.random.default_rng(5)

    gaps, model, front = _Gaps(), set(), 1
    for _ in range(3000):
        if rng.random() < 0.3:
            jump = int(rng.integers(1, 50))
            gaps.add(front, front + jump)
            model.update(range(front, front + jump))
            front += jump + 1
        else:
            seq = int(rng.integers(0, front + 2))
            assert gaps.discard(seq) == (seq in model)
            model.discard(seq)
        assert len(gaps) == len(model)
    assert gaps.sample(25) == sorted(model)[:25]
    assert len(gaps.lo) <= 3000  # one range per hole, never one entry per number
    huge = _Gaps()
    huge.add(2, 1 << 40)
    assert len(huge) == (1 << 40) - 2 and len(huge.lo) == 1 and huge.discard(1 << 39) and len(huge.lo) == 2


@pytest.mark.parametrize("batch", [True, False])
def test_datagrams_from_other_senders_are_rejected_never_written(tmp_path, batch):
    """Same sequence numbers and offsets as the card's, sent first, from another port and another address."""
    out = tmp_path / "rx.bin"
    payload = _stream(1456 * 4, seed=7)
    card = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    card.bind((LOCAL, 0))
    other_port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other_port.bind((LOCAL, 0))
    other_host = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other_host.bind(("127.0.0.2", 0))
    names = ["%s:%d" % s.getsockname()[:2] for s in (card, other_port, other_host)]
    try:
        with DataReceiver(LOCAL, 0, source=card.getsockname()) as rx:
            rx.start(out, max_bytes=len(payload), idle_timeout_s=0.3, batch=batch)
            for k in range(4):
                forged = encode_data_header(k + 1, k * 1456) + bytes(1456)
                other_port.sendto(forged, rx.address)
                other_host.sendto(forged, rx.address)
                other_port.sendto(encode_data_header((k + 1) << 24, k) + b"x", rx.address)  # the MemoryError attack
                card.sendto(encode_data_header(k + 1, k * 1456) + payload[k * 1456:(k + 1) * 1456], rx.address)
            stats = rx.join(10)
    finally:
        for s in (card, other_port, other_host):
            s.close()
    assert out.read_bytes() == payload
    assert stats.rejected_packets == 12 and stats.packets == 4 and stats.lost_packets == 0
    assert sorted(stats.rejected_sources) == sorted(names[1:]) and stats.source == names[0]
    assert "12 from other senders" in stats.summary()


def test_a_receiver_source_must_be_an_address_and_port():
    with DataReceiver(LOCAL, 0) as rx:
        assert rx.source == (DEFAULT_DCA_IP, DCA_REPLY_PORT)  # the card as shipped sends from port 1024
        for bad in (None, "127.0.0.1", ("not an ip", 1), (LOCAL, 0), (LOCAL, 70000)):
            with pytest.raises(ParameterError, match="source"):
                rx.source = bad


def _state(link_rate_bps=1e9, max_loss_bytes=1 << 40):
    from hw.dca1000 import _RxState

    st = _RxState(None, None, 1 << 24, None, link_rate_bps=link_rate_bps, max_loss_bytes=max_loss_bytes)
    st.t_start = st.t_empty = st.t_front = 0.0
    return st


def _feed(st, seq, offset, size, now):
    pkt = encode_data_header(seq, offset) + bytes(size)
    return st.one(memoryview(pkt), len(pkt), now)


def test_a_jump_the_link_could_carry_is_loss_one_it_could_not_is_corrupt():
    """1 Gbit/s carries 125 MB/s: a gap it could carry since the packet before is lost data, a larger one is corrupt."""
    p = 1456
    st = _state()
    _feed(st, 1, 0, p, now=0.0)
    # 10 ms later: 1 Gbit/s carried at most 1.25 MB; 500 packets (0.73 MB) may have been lost
    _feed(st, 502, 501 * p, p, now=0.010)
    assert st.corrupt == 0 and len(st.gaps) == 500 and st.end - st.received == 500 * p
    # 1 ms after that the link carried at most 125 kB (x2 margin, plus 64 packets): 1e4 packets is a corrupt header
    st.t_empty = 0.010
    _feed(st, 502 + 10_001, (501 + 10_001) * p, p, now=0.011)
    assert st.corrupt == 1 and len(st.gaps) == 500 and st.expected == 503
    # a byte count that jumps without the sequence number is held to the same budget
    _feed(st, 503, 502 * p + (50 << 20), p, now=0.011)
    assert st.corrupt == 2
    # the claim of the issue: one datagram asking for 2**24 * 2038 bytes ahead
    _feed(st, (1 << 24) + 1, (1 << 24) * 2038, p, now=0.02)
    assert st.corrupt == 3 and st.end == 502 * p
    # a slower link allows less
    slow = _state(link_rate_bps=1e6)
    _feed(slow, 1, 0, p, now=0.0)
    _feed(slow, 502, 501 * p, p, now=0.010)
    assert slow.corrupt == 1


def test_loss_over_max_loss_stops_the_receive_and_keeps_the_capture(tmp_path):
    from hw.dca1000 import LossLimitError

    stream = _stream(1456 * 400, seed=4)
    out = tmp_path / "rx.bin"
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(stream, data_address=rx.address, rate_mbps=50.0, faults=Faults(drop_every=4)) as emu:
            rx.source = emu.data_source
            with _client(emu) as dca:
                rx.start(out, max_bytes=len(stream), idle_timeout_s=0.3, max_loss_bytes=10 * 1456)
                dca.start_record()
                with pytest.raises(LossLimitError, match=r"over the limit of 14560 bytes \(max_loss_bytes\); "
                                                         r"raise it with --max-loss") as err:
                    rx.join(20)
                dca.stop_record()
    stats = err.value.stats
    assert stats.stopped_by == "max_loss" and stats.lost_bytes > 10 * 1456
    assert stats.packets < 400 * 3 // 4  # stopped early, not at the end of the stream
    got = out.read_bytes()
    assert len(got) == stats.end_bytes  # closed, cut where the data ended
    for k in range(stats.end_bytes // 1456):  # what is there is the stream or zero-filled where dropped
        part = got[k * 1456:(k + 1) * 1456]
        assert part == (bytes(1456) if (k + 1) % 4 == 0 else stream[k * 1456:(k + 1) * 1456])


def test_record_over_max_loss_writes_the_sidecar_then_refuses(tmp_path):
    """The limit in force where record() is called applies in its receiver thread."""
    from fmcw.config import RadarConfig
    from fmcw.limits import Limits, use_limits
    from hw.dca1000 import LossLimitError

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64)
    rng = np.random.default_rng(3)
    frames = [rng.integers(-2000, 2000, (cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2)).astype(np.int16)
              for _ in range(2)]
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=rx.address, rate_mbps=100,
                             faults=Faults(drop={3, 5})) as emu:
            with _client(emu) as dca, use_limits(Limits(max_loss_bytes=1456)):
                with pytest.raises(LossLimitError, match="max_loss_bytes"):
                    record(tmp_path, cfg, n_frames=2, dca=dca, receiver=rx)
    meta = json.loads((tmp_path / "record.json").read_text())
    assert meta["stats"]["lost_bytes"] == 2 * 1456 and meta["stats"]["lost_packets"] == 2
    assert any("--max-loss" in n for n in meta["notes"])
    assert (tmp_path / "adc_data.bin").stat().st_size == meta["stats"]["end_bytes"]


# ------------------------------------------------------------------ the emulator as a target


def test_emulator_command_log_is_bounded_and_counts_what_fell_off():
    with EmulatedDCA1000(max_commands=16) as emu:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.settimeout(2.0)
        try:
            for k in range(40):
                tx.sendto(encode_command(Command.CONFIG_RECORD, record_config_payload(packet_delay_us=k + 1)),
                          emu.address)
                assert decode_reply(tx.recv(64)).ok
        finally:
            tx.close()
        assert len(emu.commands) == 16 and emu.commands_dropped == 24
        assert emu.commands[0][1] == record_config_payload(packet_delay_us=25)  # the newest 16 kept
        assert emu.commands[-1][1] == record_config_payload(packet_delay_us=40)
    with pytest.raises(ParameterError, match="max_commands"):
        EmulatedDCA1000(max_commands=0)


def test_emulator_streams_only_to_its_configured_host(tmp_path):
    """*start record* from another host is refused and nothing is sent; from the configured host data flows."""
    stream = _stream(1456 * 4)
    with DataReceiver(LOCAL, 0) as rx:
        with EmulatedDCA1000(stream, data_address=rx.address) as emu:
            assert emu.host_ip == LOCAL and emu.data_source == emu.address
            with DCA1000(LOCAL, "127.0.0.2", config_port=emu.address[1], host_config_port=0) as stranger:
                with pytest.raises(HardwareError, match="start record failed with status 1"):
                    stranger.start_record()
                stranger.system_aliveness()  # it still answers
            assert emu.refused_record_starts == 1 and emu.packets_sent == 0 and not emu.recording
            with _client(emu) as dca:
                result = record(tmp_path, None, duration_s=2.0, dca=dca, receiver=rx, idle_timeout_s=0.3)
    assert result.path.read_bytes() == stream and result.stats.source == "%s:%d" % emu.address[:2]
