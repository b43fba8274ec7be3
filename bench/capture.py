"""DCA1000 receive rate: the toolkit's receiver fed by the emulated DCA1000 on loopback.

For each offered rate the emulated card (in a separate process, so that it
does not share the receiver's interpreter lock) streams ADC packets in the
real format to :class:`hw.dca1000.DataReceiver` on 127.0.0.1, which writes
them to a temporary file exactly as it does during a recording. A run is
loss-free when no sequence number is missing at the end. Rates count ADC
payload bits (the 10-byte packet headers and UDP/IP overhead are not
counted). The target is 700 Mbit/s, the DCA1000's maximum at a 5 µs packet
delay. ``sent_mbps`` is what the emulator managed to send: when it is below
``offered_mbps`` the sender, not the receiver, was the limit of that run.
``one_core_mbps`` is the rate one core would sustain: bits received per
second of the receiving process's CPU time (its receive loop and, with
``--compress``, the compressing thread), which holds on a busy machine where
the sender is the limit.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import tempfile
import time

__all__ = ["add_arguments", "run", "format_result"]

_DEFAULT_RATES = (200, 400, 600, 700, 800, 1000, 1200)


def add_arguments(parser) -> None:
    parser.add_argument("--rates", type=float, nargs="+", default=list(_DEFAULT_RATES),
                        help="offered rates in Mbit/s (default: %(default)s)")
    parser.add_argument("--seconds", type=float, default=1.5, help="length of each run (default: %(default)s)")
    parser.add_argument("--repeats", type=int, default=1, help="runs per rate (default: %(default)s)")
    parser.add_argument("--rcvbuf-mib", type=float, default=64.0,
                        help="receive buffer asked for, MiB (default: %(default)s)")
    parser.add_argument("--compress", action="store_true",
                        help="receive as fmcw capture record --compress does (compressed while receiving; the "
                             "emulated card then sends a simulated person's ADC data instead of random bytes)")
    parser.add_argument("--codec", action="store_true",
                        help="measure compressed captures instead (ratio per codec, decode MB/s per core, process "
                             "time per frame raw vs compressed; bench/capture_codec.py)")
    parser.add_argument("--files", nargs="+", metavar="CAPTURE",
                        help="--codec: captures to measure (default: the registry's real xWR16xx capture and a "
                             "simulated person)")
    parser.add_argument("--sim-frames", type=int, default=10,
                        help="--codec: frames of the simulated person (default: %(default)s)")


def _emulator_process(ready, stop, data_address, rate_mbps, conn, stream=None):
    import numpy as np

    from hw.emulator import EmulatedDCA1000

    if stream is None:
        stream = np.random.default_rng(0).integers(0, 256, 16 << 20, dtype=np.uint8).tobytes()
    emu = EmulatedDCA1000(stream, data_address=data_address, rate_mbps=rate_mbps, repeat=True)
    emu.start()
    conn.send(emu.address)
    ready.set()
    stop.wait(120)
    emu.stop()
    conn.send((emu.bytes_sent, emu.send_seconds))


def _simulated_stream(tmp) -> tuple:
    """(ADC bytes of a simulated walk, its profile) for ``--compress``: radar data, not random bytes."""
    from pathlib import Path

    from fmcw.config import load_config
    from fmcw.simulate import run_simulation

    cfg = load_config(None)
    run_simulation(cfg, "walk", 16, 0, Path(tmp) / "sim")
    return (Path(tmp) / "sim" / "R-1" / "adc_data.bin").read_bytes(), cfg


def _compressing_writer(path, cfg):
    from fmcw.capture.compressed import CompressingWriter
    from fmcw.capture.compression import DEFAULT_PREDICTION, prediction_words
    from fmcw.capture.layout import FrameLayout

    lay = FrameLayout.from_config(cfg)
    period, lag = prediction_words(lay, lay.lane, DEFAULT_PREDICTION)
    return CompressingWriter(path, lay.frame_bytes, period_words=period, lag_words=lag)


def _one_run(rate_mbps: float, seconds: float, rcvbuf_bytes: int, sim=None) -> dict:
    from hw.dca1000 import DCA1000, DataReceiver

    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    n_bytes = int(rate_mbps * 1e6 / 8 * seconds)
    with tempfile.TemporaryDirectory(prefix="fmcw-bench-capture-") as tmp:
        rx = DataReceiver("127.0.0.1", 0, rcvbuf_bytes=rcvbuf_bytes)
        ready, stop = ctx.Event(), ctx.Event()
        parent, child = ctx.Pipe()
        proc = ctx.Process(target=_emulator_process, args=(ready, stop, rx.address, rate_mbps, child,
                                                            None if sim is None else sim[0]), daemon=True)
        proc.start()
        writer = None
        try:
            if not ready.wait(30):
                from ._worker import BenchError

                raise BenchError("capture benchmark: the emulated DCA1000 did not start within 30 s")
            address = parent.recv()
            rx.source = address  # the emulated card sends its data from its control address, as the real one
            with DCA1000(address[0], "127.0.0.1", config_port=address[1], host_config_port=0, timeout_s=2.0) as dca:
                dca.setup(packet_delay_us=5)
                dca.start_record()
                writer = None if sim is None else _compressing_writer(os.path.join(tmp, "adc_data.fmcwz"), sim[1])
                cpu0 = time.process_time()  # this process: the receive loop and the compressing thread
                stats = rx.receive(os.path.join(tmp, "adc_data.bin"), max_bytes=n_bytes,
                                   first_packet_timeout_s=10.0, idle_timeout_s=0.5,
                                   duration_s=seconds * 4 + 5, writer=writer)
                cpu_s = time.process_time() - cpu0
                dca.stop_record()
        finally:
            stop.set()
            sent_bytes, send_s = parent.recv() if parent.poll(10) else (0, 0.0)
            proc.join(10)
            if proc.is_alive():
                proc.terminate()
            rx.close()
    return {
        "offered_mbps": float(rate_mbps),
        "sent_mbps": round(sent_bytes * 8 / send_s / 1e6, 1) if send_s else 0.0,
        "received_mbps": round(stats.rate_mbps, 1),
        "lost_packets": int(stats.lost_packets),
        "late_packets": int(stats.late_packets),
        "packets": int(stats.packets),
        "rcvbuf_bytes": int(stats.rcvbuf_bytes),
        "receiver_cpu_s": round(cpu_s, 4),
        "one_core_mbps": round(stats.bytes_received * 8 / cpu_s / 1e6, 1) if cpu_s > 0 else None,
        "compressed_ratio": (round(writer.raw_bytes / writer.written_bytes, 3)
                             if writer is not None and writer.written_bytes else None),
    }


def run(args) -> dict:
    if getattr(args, "codec", False):
        from .capture_codec import run_codec

        return run_codec(args)
    runs = []
    with tempfile.TemporaryDirectory(prefix="fmcw-bench-sim-") as tmp:
        sim = _simulated_stream(tmp) if getattr(args, "compress", False) else None
        for rate in args.rates:
            for _ in range(max(1, args.repeats)):
                runs.append(_one_run(rate, args.seconds, int(args.rcvbuf_mib * (1 << 20)), sim))
                time.sleep(0.2)
    lossless = [r["received_mbps"] for r in runs if r["lost_packets"] == 0 and r["packets"] > 0]
    return {
        "max_lossless_mbps": max(lossless) if lossless else 0.0,
        "target_mbps": 700.0,
        "runs_with_loss": sum(1 for r in runs if r["lost_packets"]),
        "compressed": bool(getattr(args, "compress", False)),
        "runs": runs,
    }


def format_result(result: dict) -> str:
    if result.get("mode") == "codec":
        from .capture_codec import format_codec

        return format_codec(result)
    lines = [f"max loss-free receive rate{' (compressed while receiving)' if result.get('compressed') else ''}: "
             f"{result['max_lossless_mbps']:.1f} Mbit/s (target 700); "
             f"{result.get('runs_with_loss', 0)} of {len(result['runs'])} runs lost packets"]
    for r in result["runs"]:
        lines.append(f"  offered {r['offered_mbps']:7.1f}  sent {r.get('sent_mbps', 0):7.1f}  "
                     f"received {r['received_mbps']:7.1f} Mbit/s  "
                     f"lost {r['lost_packets']} packets  "
                     f"receiver CPU {r['receiver_cpu_s']:.3f} s: one core takes "
                     + (f"{r['one_core_mbps']:.0f} Mbit/s" if r.get("one_core_mbps") else "?"))
    return "\n".join(lines)
