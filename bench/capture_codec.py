"""Compressed captures: ratio per codec, encode and decode rate per core, process time per frame raw vs compressed.

Run by ``fmcw bench capture --codec [--files CAPTURE...]``. Each capture
(default: the registry's real xWR16xx capture and a simulated person, made on
the spot by ``fmcw simulate --scene walk``) is compressed with each candidate
(zigzag + byte shuffle + zstd, with no prediction, the block's mean chirp of
each TX, one mean chirp over all TX, the previous sample of the same lane
slot, or mean chirp and previous sample; zstd levels 1 and 3; both byte
planes in one zstd frame, or each zstd or raw; zstd alone for reference), every block is decoded back and compared, and the chain is run
over every frame of the raw and of the compressed capture. Encoding and
decoding run on one thread and are timed by that thread's CPU clock, so their
rates are per core and hold on a busy machine; ``process`` reads
the compressed capture as every reader does, the next block decoded ahead on
a second thread, through ``fmcw process``'s frame loop, and is given in wall
time, in CPU time (both threads) and in the processing thread's CPU time
(what the chain's thread spends when a second core takes the decoding), with
the machine's 1-minute load average before and after (wall time overlaps the
decoding only where a core is free).
Times are the best of ``--repeats`` + 2.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

__all__ = ["run_codec", "format_codec"]

#: (name, predict, level, planes); the first is the toolkit's default. ``planes``: each byte plane zstd or raw
#: (codec 2); otherwise both planes in one zstd frame (codec 1).
CANDIDATES = (("meanchirp/tx+zz+shuffle+zstd1/plane", "mean-chirp", 1, True),
              ("meanchirp/tx+zz+shuffle+zstd1", "mean-chirp", 1, False),
              ("meanchirp/tx+zz+shuffle+zstd3", "mean-chirp", 3, False),
              ("zz+shuffle+zstd1", "none", 1, False), ("zz+shuffle+zstd3", "none", 3, False),
              ("meanchirp(all tx)+zz+shuffle+zstd1", "mean-chirp-all-tx", 1, False),
              ("prevsample+zz+shuffle+zstd1", "previous-sample", 1, False),
              ("meanchirp/tx+prevsample+zz+shuffle+zstd1", "mean-chirp+previous-sample", 1, False))


def _best(fn, repeats, clock=time.perf_counter):
    best = None
    for _ in range(max(1, repeats)):
        t0 = clock()
        fn()
        dt = clock() - t0
        best = dt if best is None else min(best, dt)
    return best


def _zstd_alone(raw: bytes, block: int) -> int:
    import pyarrow as pa

    codec = pa.Codec("zstd", compression_level=1)
    return sum(len(codec.compress(raw[lo:lo + block], asbytes=True)) + 40 for lo in range(0, len(raw), block)) + 64


def _one_codec(cap, raw: bytes, predict: str, level: int, planes: bool, repeats: int) -> dict:
    import io

    from fmcw.capture.compressed import CompressedStream, CompressedWriter
    from fmcw.capture.compression import prediction_words

    period, lag = prediction_words(cap.layout, cap.lane, predict)
    fb = cap.layout.frame_bytes

    def encode():
        buf = io.BytesIO()
        w = CompressedWriter(buf, fb, level=level, period_words=period, lag_words=lag, planes=planes)
        w.write(raw)
        w.close()
        encode.data = buf.getvalue()

    enc_s = _best(encode, repeats, time.thread_time)
    with tempfile.TemporaryDirectory(prefix="fmcw-bench-codec-") as tmp:
        path = Path(tmp) / "c.fmcwz"
        path.write_bytes(encode.data)
        s = CompressedStream(path)
        try:
            def decode():  # on this thread only (no read-ahead): the rate of one core
                for k in range(s.n_blocks):
                    s._decode(k)

            dec_s = _best(decode, repeats, time.thread_time)
            same = s.read(0, s.end).tobytes() == raw
        finally:
            s.close()
    return {"predict": predict, "zstd_level": level, "planes": planes, "compressed_bytes": len(encode.data),
            "ratio": round(len(raw) / len(encode.data), 4), "lossless": bool(same),
            "encode_mb_per_s": round(len(raw) / enc_s / 1e6, 1), "decode_mb_per_s": round(len(raw) / dec_s / 1e6, 1)}


def _process_per_frame_ms(path, repeats) -> tuple:
    """(wall ms, CPU ms of the whole process (read-ahead thread included), CPU ms of the processing thread)
    per frame of the chain over ``path``."""
    from fmcw.capture import open_capture_with_profile
    from fmcw.chain import Chain, FrameLoop, process_frames

    cap, prof = open_capture_with_profile(path)
    with cap:
        chain = Chain(prof.config)
        n = cap.n_complete_frames
        FrameLoop(chain).warm_up()  # kernels compiled, buffers made
        cpu, own = [], []

        def walk():  # fmcw process's frame loop
            c0, t0 = time.process_time(), time.thread_time()
            for _ in process_frames(cap, chain, range(n)):
                pass
            cpu.append(time.process_time() - c0)
            own.append(time.thread_time() - t0)

        wall = _best(walk, repeats)
        return wall / n * 1e3, min(cpu) / n * 1e3, min(own) / n * 1e3


def _simulated(tmp: Path, frames: int) -> Path:
    """R-1 of ``fmcw simulate --scene walk --frames N`` (the packaged mm-Pose profile, seed 0)."""
    from fmcw.config import load_config
    from fmcw.simulate import run_simulation

    run_simulation(load_config(None), "walk", int(frames), 0, tmp / "sim")
    return tmp / "sim" / "R-1" / "adc_data.bin"


def run_codec(args) -> dict:
    from fmcw.capture import open_capture_with_profile
    from fmcw.capture.compression import compress_capture
    from fmcw.datasets import dataset_path

    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    repeats = int(getattr(args, "repeats", 1) or 1) + 2
    with tempfile.TemporaryDirectory(prefix="fmcw-bench-codec-") as tmp:
        tmp = Path(tmp)
        files = [Path(f) for f in (args.files or [])]
        if not files:
            try:
                files.append(Path(dataset_path("raw-xwr16xx")) / "xwr16xx_2tx4rx_128s_255loops.bin")
            except Exception:  # noqa: BLE001 - the registry copy is optional; the simulated capture is not
                pass
            files.append(_simulated(tmp, args.sim_frames))
        results = []
        for f in files:
            if not f.exists():
                continue
            cap, _ = open_capture_with_profile(f)
            with cap:
                raw = cap.read_bytes(0, cap.stream_bytes).tobytes()
                row = {"capture": str(f), "stream_bytes": len(raw), "frame_bytes": cap.layout.frame_bytes,
                       "frames": cap.n_complete_frames,
                       "zstd1_alone_ratio": round(len(raw) / _zstd_alone(raw, cap.layout.frame_bytes), 4),
                       "codecs": {name: _one_codec(cap, raw, predict, level, planes, repeats)
                                  for name, predict, level, planes in CANDIDATES}}
            out = tmp / (f.name + ".fmcwz")
            compress_capture(f, out)
            load_before = os.getloadavg()[0]
            (raw_ms, raw_cpu, raw_own), (comp_ms, comp_cpu, comp_own) = (_process_per_frame_ms(f, repeats),
                                                                         _process_per_frame_ms(out, repeats))
            load = (load_before, os.getloadavg()[0])
            row["process_ms_per_frame"] = {"raw": round(raw_ms, 3), "compressed": round(comp_ms, 3),
                                           "ratio": round(comp_ms / raw_ms, 4), "raw_cpu": round(raw_cpu, 3),
                                           "compressed_cpu": round(comp_cpu, 3),
                                           "cpu_ratio": round(comp_cpu / raw_cpu, 4),
                                           "raw_thread_cpu": round(raw_own, 3),
                                           "compressed_thread_cpu": round(comp_own, 3),
                                           "thread_cpu_ratio": round(comp_own / raw_own, 4),
                                           "load_average_1min": [round(x, 2) for x in load],
                                           "cpus": os.cpu_count()}
            results.append(row)
    return {"mode": "codec", "targets": {"ratio": 1.8, "decode_mb_per_s": 1000.0, "process_ratio": 1.10},
            "captures": results}


def format_codec(result: dict) -> str:
    lines = []
    for r in result["captures"]:
        lines.append(f"{r['capture']}: {r['stream_bytes']} bytes, {r['frames']} frames; zstd-1 alone "
                     f"{r['zstd1_alone_ratio']:.3f}x")
        for name, c in r["codecs"].items():
            lines.append(f"  {name:<40} {c['ratio']:.3f}x  encode {c['encode_mb_per_s']:7.1f} MB/s  "
                         f"decode {c['decode_mb_per_s']:7.1f} MB/s  {'lossless' if c['lossless'] else 'NOT LOSSLESS'}")
        p = r["process_ms_per_frame"]
        lines.append(f"  process: {p['raw']:.3f} ms/frame raw, {p['compressed']:.3f} ms/frame compressed "
                     f"({(p['ratio'] - 1) * 100:+.1f} %); CPU {p['raw_cpu']:.3f} vs {p['compressed_cpu']:.3f} "
                     f"ms/frame ({(p['cpu_ratio'] - 1) * 100:+.1f} %); processing thread's CPU "
                     f"{p['raw_thread_cpu']:.3f} vs {p['compressed_thread_cpu']:.3f} ms/frame "
                     f"({(p['thread_cpu_ratio'] - 1) * 100:+.1f} %); load average {p['load_average_1min'][0]:.2f} "
                     f"-> {p['load_average_1min'][1]:.2f} on {p['cpus']} CPUs")
    lines.append("targets: ratio >= 1.8, decode >= 1000 MB/s per core, process within +10 %")
    return "\n".join(lines)
