"""Fuzzed captures: truncated and mutated Studio, CLI, packet-log, pcap, pcapng and compressed files, hostile packets.

Every input ends in an FmcwError or in a bounded correct answer: the stream a
capture reports is never longer than what its file carries plus the loss limit,
its frames fit that stream, and reading frames stays within the child's
address-space limit. All cases of a run go through one child process.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from fmcw.capture import FrameLayout, LaneLayout, Packet, write_capture, write_packets, write_stream

#: Random inputs per run = FUZZ_PER_CASE x fuzz_cases.
FUZZ_PER_CASE = 6
MAX_CASE_S = 20.0
LAY = FrameLayout(4, 2, 4, 16, LaneLayout(2, "q-first"))  # 2048-byte frames

CHILD = r"""
import json, os, sys, time, traceback
from fmcw.errors import FmcwError
from fmcw.capture import FrameLayout, LaneLayout, open_capture
from fmcw.config import load_config
from fmcw.limits import current_limits
LAY = FrameLayout(4, 2, 4, 16, LaneLayout(2, "q-first"))
cases = json.load(open(CASES))
for i, (path, fmt, cfg) in enumerate(cases):
    t0 = time.perf_counter()
    try:
        layout = LAY if cfg is None else load_config(cfg)
        with open_capture(path, layout, format=fmt) as cap:
            s = cap.summary()
            size = sum(os.path.getsize(p) for p in cap.paths)
            bound = size + current_limits().max_loss_bytes
            assert cap.stream_bytes <= bound, ("unbounded stream", cap.stream_bytes, size)
            assert cap.n_complete_frames * cap.frame_bytes <= cap.stream_bytes
            assert cap.lost_bytes <= current_limits().max_loss_bytes
            for f in cap.iter_frames(0, 6, allow_partial=True):
                assert f.adc.shape == cap.layout.shape and f.lost_bytes <= cap.frame_bytes
            cap.read_flat(0, 4096)
            cap.check_export(cap.n_complete_frames)
        verdict = "ok"
    except FmcwError:
        verdict = "refused"
    except BaseException as exc:
        verdict = "FAIL " + type(exc).__name__ + ": " + str(exc)[:300] + " | " + traceback.format_exc()[-600:]
    print(json.dumps([i, verdict, round(time.perf_counter() - t0, 3)]), flush=True)
print("DONE", flush=True)
"""


def _frames(n, rng):
    return rng.integers(-32768, 32768, (n,) + LAY.shape).astype(np.int16)


def _synthetic_bases(folder: Path, rng):
    """(path, format) of small clean captures in every format."""
    frames = _frames(5, rng)
    out = []
    for fmt, name, kw in (("studio", "adc_data.bin", {}), ("cli", "rec_Raw_0.bin", {"max_file_bytes": 3000}),
                          ("packets", "rec.dca", {"packet_bytes": 728}), ("pcap", "rec.pcap", {"packet_bytes": 1456}),
                          ("pcap", "rec.pcapng", {"packet_bytes": 1000, "container": "pcapng"}),
                          ("compressed", "rec.fmcwz", {})):
        d = folder / f"base_{fmt}_{len(out)}"
        d.mkdir()
        write_capture(d / name, frames, LAY, format=fmt, **kw)
        out.append((d / name, fmt))
    return out


def _hostile_packets(rng):
    """Packets whose headers lie: huge or wrapping sequence numbers and byte counts, repeats, reordering."""
    n = int(rng.integers(2, 30))
    plen = int(rng.choice([8, 728, 1456, 8192]))
    seq = np.cumsum(rng.choice([1, 1, 1, 2, 1 << 16, 1 << 24, -3], n)) + 1
    bc = (seq - 1) * plen
    kind = rng.integers(4)
    if kind == 1:
        bc = bc + rng.choice([0, 0, plen, -plen, 1 << 30, 1 << 40, (1 << 48) - 1], n)
    elif kind == 2:
        seq = seq + rng.choice([0, 0, 1 << 31, (1 << 32) - 1 - int(seq.max())], n)
    elif kind == 3:
        rng.shuffle(seq)
    seq = np.clip(seq, 0, (1 << 32) - 1)
    bc = np.clip(bc, 0, (1 << 48) - 1)
    return [Packet(int(s), int(b), bytes(plen)) for s, b in zip(seq, bc)]


def _mutate_file(src: Path, dst: Path, rng) -> str:
    data = bytearray(src.read_bytes())
    kind = str(rng.choice(["truncate", "flip", "head", "insert", "delete", "repeat"]))
    if kind == "truncate":
        data = data[: int(rng.integers(len(data)))]
    elif kind == "flip":
        for _ in range(int(rng.integers(1, 20))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
    elif kind == "head":  # file and record headers
        for _ in range(int(rng.integers(1, 6))):
            data[int(rng.integers(min(len(data), 80)))] = int(rng.integers(256))
    elif kind == "insert":
        at = int(rng.integers(len(data)))
        data[at:at] = rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes()
    elif kind == "delete":
        at = int(rng.integers(len(data)))
        del data[at: at + int(rng.integers(1, 300))]
    else:
        at, n = int(rng.integers(len(data))), int(rng.integers(1, 2000))
        data[at:at] = data[at: at + n] * int(rng.integers(1, 20))
    dst.write_bytes(bytes(data))
    return kind


def _verdicts(done, n):
    assert not done.timed_out, done.describe()
    lines = [json.loads(l) for l in done.stdout.splitlines() if l.startswith("[")]
    assert "DONE" in done.stdout and len(lines) == n, done.describe()
    return lines


def test_mutated_captures_end_in_an_error_or_a_bounded_answer(run_python, fuzz_rng, fuzz_cases, tmp_path):
    rng = fuzz_rng
    bases = _synthetic_bases(tmp_path, rng)
    cases, kinds = [], []
    for path, fmt in bases:
        cases.append((str(path), None, None))
        kinds.append(f"base-{fmt}")
    root = Path(os.environ.get("FMCW_DATA", "/nonexistent"))
    real = []
    raw = root / "raw/xwr16xx_2tx4rx_128s_255loops.bin"
    if raw.is_file():  # the first 64 KiB of a real Studio capture, with its frame geometry as a profile-free layout
        real.append((tmp_path / "real_adc.bin", raw.read_bytes()[: 1 << 16], "studio", None))
    pcap = root / "pcap/dca1000_one_frame.pcap"
    if pcap.is_file():
        real.append((tmp_path / "real.pcap", pcap.read_bytes(), "pcap", str(root / "pcap/xwr18xx_profile.cfg")))
    for path, data, fmt, cfg in real:
        path.write_bytes(data)
        cases.append((str(path), fmt, cfg))
        kinds.append(f"real-{fmt}")
    # the amplification of issue 16: five consistent-looking packets describing 4 GiB, and 40 x 8 MiB holes
    for n, gap in ((5, 1 << 30), (40, 8 << 20), (2, 255 << 20)):
        p = tmp_path / f"amp{n}.pcap"
        write_packets(p, [Packet(1 + i * (gap // 8192 + 1), i * (gap + 8192), bytes(8192)) for i in range(n)], "pcap")
        cases.append((str(p), None, None))
        kinds.append("amplify")
    sources = [(Path(p), f, c) for p, f, c in cases]
    for k in range(FUZZ_PER_CASE * fuzz_cases):
        choice = int(rng.integers(len(sources) + 2))
        if choice >= len(sources):  # packets with lying headers, in either packet format
            fmt = "pcap" if choice == len(sources) else "packets"
            p = tmp_path / f"lie{k}.{'pcap' if fmt == 'pcap' else 'dca'}"
            write_packets(p, _hostile_packets(rng), fmt)
            cases.append((str(p), fmt, None))
            kinds.append(f"lies-{fmt}")
            continue
        src, fmt, cfg = sources[choice]
        d = tmp_path / f"m{k}"
        d.mkdir()
        if fmt is None and src.name.endswith("_Raw_0.bin"):
            fmt = "cli"
        dst = d / src.name
        kind = _mutate_file(src, dst, rng)
        if src.name.endswith("_Raw_0.bin"):  # the other parts of a split capture come along
            for part in sorted(src.parent.glob("rec_Raw_*.bin"))[1:]:
                (d / part.name).write_bytes(part.read_bytes())
        cases.append((str(dst), fmt, cfg))
        kinds.append(f"{kind}-{fmt or src.suffix}")
    (tmp_path / "cases.json").write_text(json.dumps(cases))
    done = run_python(CHILD.replace("CASES", repr(str(tmp_path / "cases.json"))), timeout_s=600)
    results = _verdicts(done, len(cases))
    fails = [(kinds[i], cases[i], v) for i, v, _t in results if v.startswith("FAIL")]
    assert not fails, fails[:3]
    assert all(v == "ok" for i, v, _t in results if kinds[i].startswith(("base", "real")))
    assert not [t for *_, t in results if t > MAX_CASE_S]
    tally = {}
    for i, v, _t in results:
        key = kinds[i].split("-")[0]
        tally.setdefault(key, {}).setdefault(v, 0)
        tally[key][v] += 1
    print(f"\ncaptures: {len(cases)} inputs, max {max(t for *_, t in results):.2f} s: {json.dumps(tally)}",
          file=sys.stderr)


def test_amplifying_pcap_through_the_cli(run_cli, assert_refused, tmp_path):
    from fmcw.config import RadarConfig

    p = tmp_path / "amp.pcap"
    # a pcap carries no profile: give one, so that the loss limit (not the missing profile) is what refuses
    cfg = tmp_path / "profile.cfg"
    cfg.write_text(RadarConfig.default().replace(n_loops=4, n_samples=16).to_text())  # 2048-byte frames
    gap = 8 << 20
    write_packets(p, [Packet(1 + i * (gap // 8192 + 1), i * (gap + 8192), bytes(8192)) for i in range(40)], "pcap")
    for argv in (["capture", "info", p, "--cfg", cfg], ["capture", "export", p, "--cfg", cfg, "-o", tmp_path / "o.npy",
                                                        "--quiet"]):
        done = run_cli(argv)
        assert_refused(done)
        assert "(max_loss_bytes)" in done.stderr, done.describe()
    assert not (tmp_path / "o.npy").exists()
    # five packets with 1 GiB holes: the holes are corruption, the export is as small as the data
    write_packets(p, [Packet(1 + i * ((1 << 30) // 8192 + 1), i * ((1 << 30) + 8192), bytes(8192))
                      for i in range(5)], "pcap")
    done = run_cli(["capture", "export", p, "--cfg", cfg, "-o", tmp_path / "o.npy", "--quiet"])
    assert done.returncode == 0, done.describe()
    assert (tmp_path / "o.npy").stat().st_size < 20_000


_FIFO_CHILD = r"""
import contextlib, io, json, sys
from fmcw.cli import main
for argv in json.loads(sys.argv[1]):
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        try:
            rc = main(argv)
        except SystemExit as exc:
            rc = exc.code
    print(json.dumps([argv, rc, err.getvalue()]), flush=True)
"""


def test_fifo_and_device_captures_refused_by_the_cli(run_python, tmp_path):
    """A FIFO or a device as the capture is refused at once, in one line; all cases in one child process
    (a regression that blocks on open() times the child out)."""
    fifo = tmp_path / "adc_data.bin"
    os.mkfifo(fifo)
    cases = [["capture", "info", fifo], ["capture", "export", fifo, "-o", tmp_path / "o.npy"],
             ["process", fifo, "--json-lines"], ["capture", "info", "/dev/zero", "--format", "studio"],
             ["capture", "info", "/dev/zero", "--cfg", tmp_path / "missing.cfg"]]  # the capture is refused first
    cases = json.dumps([[str(a) for a in argv] for argv in cases])
    done = run_python(f"import sys; sys.argv[1:] = [{cases!r}]\n" + _FIFO_CHILD, timeout_s=30)
    assert done.returncode == 0 and not done.timed_out, done.describe()
    verdicts = [json.loads(line) for line in done.stdout.splitlines()]
    assert len(verdicts) == 5, done.describe()
    for argv, rc, err in verdicts:
        assert rc == 2 and err.count("\n") == 1 and err.startswith("fmcw: error:"), (argv, rc, err)
        assert "not a regular file" in err and "Traceback" not in err, (argv, err)
    assert not (tmp_path / "o.npy").exists()


def test_raw_bytes_written_as_every_format_are_read_back(tmp_path):
    """Sanity of the bases: what the fuzzer mutates is a capture the readers accept."""
    from fmcw.capture import open_capture

    data = np.arange(3 * LAY.frame_words, dtype=np.int16).tobytes()
    for fmt, name in (("studio", "adc_data.bin"), ("packets", "r.dca"), ("pcap", "r.pcap")):
        write_stream(tmp_path / name, data, fmt)
        with open_capture(tmp_path / name, LAY) as cap:
            assert cap.n_complete_frames == 3 and cap.lost_bytes == 0
