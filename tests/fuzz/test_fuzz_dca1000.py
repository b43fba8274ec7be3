"""Hostile DCA1000 data traffic: spoofed senders, impossible headers, loss past --max-loss, random datagrams.

Everything runs on 127.0.0.1, with a bounded number of datagrams, in child
processes under the harness's address-space limit (2 GiB) and timeouts. The
attacks are those of issue 16: three 11-byte datagrams whose sequence numbers
jump by 2**24 (before: a 4 GB set of missing numbers, MemoryError), one
datagram claiming 2**24 * 2038 bytes before it (before: 33 sparse files,
31.8 GiB, 16.8 M "lost packets", exit 0), and the same from another port.
"""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest

from hw.dca1000 import encode_data_header
from hw.emulator import EmulatedDCA1000, Faults

pytestmark = pytest.mark.timeout(180)

LOCAL = "127.0.0.1"

# One child: the card's packets interleaved with each attack; prints one JSON verdict per attack.
_ATTACKS = r"""
import json, socket, sys, tempfile, time
from pathlib import Path
import numpy as np
from hw.dca1000 import DataReceiver, encode_data_header

L = "127.0.0.1"
P = 1456
stream = np.random.default_rng(1).integers(0, 256, 8 * P, dtype=np.uint8).tobytes()

def peak_rss_mib():
    # VmHWM belongs to this process's own memory map. ru_maxrss does not: after fork and exec it keeps the
    # parent's high-water mark, so a child of a 1 GiB pytest process would report 1 GiB whatever it did.
    with open("/proc/self/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmHWM:")) / 1024

def jumps(card, other):      # three 11-byte datagrams, sequence numbers 2**24 apart, from the card's address
    return [(card, encode_data_header(k << 24, k) + b"j") for k in (1, 2, 3)]
def offset(card, other):     # one datagram claiming 2**24 * 2038 bytes before it
    return [(card, encode_data_header((1 << 24) + 1, (1 << 24) * 2038) + bytes(P))]
def spoofer(card, other):    # the same from another port, and forged copies of real packets
    return ([(other, encode_data_header(k << 24, k) + b"s") for k in (1, 2, 3)]
            + [(other, encode_data_header(k + 1, k * P) + bytes(P)) for k in range(8)])
def small(card, other):      # 11-byte and shorter datagrams with random headers
    rng = np.random.default_rng(2)
    return [(card, rng.integers(0, 256, int(rng.integers(0, 12)), dtype=np.uint8).tobytes()) for _ in range(200)]

for attack in (jumps, offset, spoofer, small):
    tmp = Path(tempfile.mkdtemp())
    card = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); card.bind((L, 0))
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); other.bind((L, 0))
    t0 = time.monotonic()
    with DataReceiver(L, 0, source=card.getsockname()) as rx:
        rx.start(tmp / "adc_data.bin", max_bytes=len(stream), idle_timeout_s=0.3, max_file_bytes=1 << 30)
        hostile = attack(card, other)
        for k in range(8):
            for sock, d in hostile[k::8]:
                sock.sendto(d, rx.address)
            card.sendto(encode_data_header(k + 1, k * P) + stream[k * P:(k + 1) * P], rx.address)
            time.sleep(0.002)
        stats = rx.join(20)
    files = sorted(tmp.iterdir())
    print(json.dumps({
        "attack": attack.__name__, "hostile": len(hostile), "wall_s": time.monotonic() - t0,
        "peak_rss_mib": peak_rss_mib(),
        "files": [f.name for f in files], "apparent_bytes": sum(f.stat().st_size for f in files),
        "same_data": (tmp / "adc_data.bin").read_bytes() == stream, "stats": stats.as_dict()}), flush=True)
"""


def test_spoofed_and_impossible_datagrams_stay_bounded(run_python):
    done = run_python(_ATTACKS, timeout_s=90)
    assert done.returncode == 0 and not done.timed_out, done.describe()
    verdicts = {v["attack"]: v for v in map(json.loads, done.stdout.splitlines())}
    assert set(verdicts) == {"jumps", "offset", "spoofer", "small"}, done.describe()
    for name, v in verdicts.items():
        s = v["stats"]
        # the card's 8 packets, intact, whatever came in between; nothing zero-filled, nothing beyond the stream
        assert v["same_data"] and v["files"] == ["adc_data.bin"] and v["apparent_bytes"] == 8 * 1456, (name, v)
        assert s["packets"] == 8 and s["lost_packets"] == 0 and s["lost_bytes"] == 0, (name, s)
        assert v["peak_rss_mib"] < 1024 and v["wall_s"] < 10, (name, v)
    assert verdicts["jumps"]["stats"]["corrupt_packets"] == 3
    assert verdicts["offset"]["stats"]["corrupt_packets"] == 1
    assert verdicts["spoofer"]["stats"]["rejected_packets"] == 11
    assert verdicts["spoofer"]["stats"]["corrupt_packets"] == 0
    small = verdicts["small"]["stats"]
    assert small["malformed_packets"] + small["corrupt_packets"] + small["duplicate_packets"] == 200


# Random datagrams, mutated from a valid stream, straight into the receiver's parser (a synthetic clock).
_PARSER = r"""
import sys, tempfile
from pathlib import Path
import numpy as np
from fmcw.errors import FmcwError
from fmcw.capture.files import RawWriter
from hw.dca1000 import _RxState, decode_data_header, encode_data_header, _MAX_PACKET_PAYLOAD

seed, cases, n = int(sys.argv[1]), int(sys.argv[2]), 300
rng = np.random.default_rng(seed)
P = 256
DT = 1e-4
for case in range(cases):
    tmp = Path(tempfile.mkdtemp())
    writer = RawWriter(tmp / "rx.bin", max_file_bytes=1 << 20, chunk_bytes=1 << 16)
    st = _RxState(writer, None, 1 << 24, None, link_rate_bps=1e9, max_loss_bytes=1 << 40)
    st.t_start = st.t_empty = st.t_front = 0.0
    try:
        for i in range(n):
            seq, off = i + 1, i * P
            data = bytearray(encode_data_header(seq, off) + rng.integers(0, 256, P, dtype=np.uint8).tobytes())
            kind = rng.integers(0, 8)
            if kind == 1:
                data[:10] = rng.integers(0, 256, 10, dtype=np.uint8).tobytes()
            elif kind == 2:
                data[:10] = encode_data_header(int(rng.integers(1, 1 << 32)), int(rng.integers(0, 1 << 48)))
            elif kind == 3:
                data = data[:int(rng.integers(0, 12))]
            elif kind == 4:
                data += bytes(int(rng.integers(1, 3000)))
            elif kind == 5:
                data[int(rng.integers(0, 10))] ^= 1 << int(rng.integers(0, 8))
            mv = memoryview(bytes(data) + bytes(4096))
            if rng.random() < 0.5:
                st.t_empty = i * DT
            st.one(mv, len(data), i * DT + DT / 2)
            try:
                decode_data_header(bytes(data))
            except FmcwError:
                pass
    finally:
        writer.close(st.end)
    size = sum(p.stat().st_size for p in writer.paths)
    # what the link could carry in the time that passed, plus each datagram's slack and data
    bound = st.link_bytes_per_s * n * DT + n * (st.slack_bytes + _MAX_PACKET_PAYLOAD)
    ok = size == st.end <= bound and len(st.gaps.lo) <= n and st.received <= n * P
    print(("ok" if ok else "FAIL"), case, st.end, int(bound), len(st.gaps), st.corrupt, st.malformed, flush=True)
"""


def test_random_datagrams_into_the_parser_end_bounded(run_python, fuzz_rng, fuzz_cases):
    seed = int(fuzz_rng.integers(0, 1 << 31))
    code = "import sys; sys.argv[1:] = [%r, %r]\n" % (str(seed), str(fuzz_cases)) + _PARSER
    done = run_python(code, timeout_s=120)
    assert done.returncode == 0 and not done.timed_out, done.describe()
    lines = done.stdout.splitlines()
    assert len(lines) == fuzz_cases and all(line.startswith("ok ") for line in lines), done.describe()
    assert any(int(line.split()[5]) > 0 for line in lines)  # the mutations did make corrupt headers


# ------------------------------------------------------------------ through `fmcw capture record`


def _frames_cfg(tmp_path, n_frames=6):
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=64)
    path = tmp_path / "small.cfg"
    path.write_text(cfg.to_text())
    rng = np.random.default_rng(9)
    shape = (cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2)
    return path, cfg, [rng.integers(-3000, 3000, shape).astype(np.int16) for _ in range(n_frames)]


def _free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((LOCAL, 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _record_args(cfg_path, out, n_frames, emu, data_port, *extra):
    return ["capture", "record", "--cfg", cfg_path, "-o", out, "--frames", n_frames, "--dca-ip", LOCAL,
            "--host-ip", LOCAL, "--config-port", emu.address[1], "--host-config-port", 0, "--data-port", data_port,
            "--first-packet-timeout", 20, *extra]


def _when_recording(emu, timeout_s=30.0):
    t_end = time.monotonic() + timeout_s
    while emu.packets_sent == 0 and time.monotonic() < t_end:
        time.sleep(0.005)
    return emu.packets_sent > 0


def _run_in_thread(fn):
    import threading

    box = {}
    t = threading.Thread(target=lambda: box.setdefault("done", fn()), daemon=True)
    t.start()
    return t, box


def test_capture_record_under_spoofing_keeps_the_data_and_reports(run_cli, tmp_path):
    """The attacks sent to `fmcw capture record` while it records the emulator: exit 0, same data, counted."""
    from fmcw.capture import open_capture

    cfg_path, cfg, frames = _frames_cfg(tmp_path)
    stream_bytes = len(frames) * cfg.frame_bytes
    data_port = _free_port()
    out = tmp_path / "rec"
    spoof = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    spoof.bind((LOCAL, 0))
    spoof_name = "%s:%d" % spoof.getsockname()
    # about 1 s of streaming, so that the spoofed datagrams land in the middle of it
    with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=(LOCAL, data_port),
                         rate_mbps=stream_bytes * 8 / 1e6) as emu:
        t, box = _run_in_thread(lambda: run_cli(_record_args(cfg_path, out, len(frames), emu, data_port),
                                                timeout_s=90))
        try:
            assert _when_recording(emu)
            dest = (LOCAL, data_port)
            for k in (1, 2, 3):  # from another port: rejected
                spoof.sendto(encode_data_header(k << 24, k) + b"x", dest)
            for k in (1, 2, 3):  # from the card's own port: corrupt (beyond the link budget)
                emu.sock.sendto(encode_data_header((k << 24) + emu.packets_sent, k) + b"x", dest)
            emu.sock.sendto(encode_data_header((1 << 24) + 1, (1 << 24) * 2038) + bytes(1456), dest)
        finally:
            t.join(120)
            spoof.close()
    done = box["done"]
    assert done.returncode == 0, done.describe()
    assert "3 from other senders" in done.stdout and "4 corrupt" in done.stdout, done.stdout
    meta = json.loads((out / "record.json").read_text())
    s = meta["stats"]
    assert s["rejected_packets"] == 3 and s["corrupt_packets"] == 4 and s["lost_packets"] == 0
    assert s["rejected_sources"] == [spoof_name]
    assert meta["capture"]["files"] == ["adc_data.bin"] and (out / "adc_data.bin").stat().st_size == stream_bytes
    cap = open_capture(out / "adc_data.bin", cfg)
    for k, frame in enumerate(frames):
        np.testing.assert_array_equal(cap[k], frame)
    cap.close()


def test_capture_record_past_max_loss_exits_2_and_keeps_what_it_got(run_cli, assert_refused, tmp_path):
    cfg_path, cfg, frames = _frames_cfg(tmp_path, n_frames=24)
    data_port = _free_port()
    out = tmp_path / "rec"
    with EmulatedDCA1000(frames=frames, cfg=cfg, data_address=(LOCAL, data_port), rate_mbps=4,
                         faults=Faults(drop_every=3)) as emu:
        done = run_cli(_record_args(cfg_path, out, len(frames), emu, data_port, "--max-loss", 0.01), timeout_s=90)
    assert_refused(done)
    line = done.stderr.strip().splitlines()[-1]
    assert "max_loss_bytes" in line and "--max-loss" in line and "10485 bytes" in line, line
    meta = json.loads((out / "record.json").read_text())
    s = meta["stats"]
    assert s["stopped_by"] == "max_loss" and s["lost_bytes"] > 10485
    assert s["end_bytes"] < len(frames) * cfg.frame_bytes  # stopped before the end of the stream
    assert (out / "adc_data.bin").stat().st_size == s["end_bytes"]  # closed, cut where the data ended
