"""``fmcw live``: two radars to a skeleton on screen.

Usage::

    fmcw live --model MODEL.pt [--source sim|emulated-board|emulated-dca1000|board|dca1000]
              [--replay PATH [--replay-r2 PATH] [--speed X] [--loop]]
              [--host 127.0.0.1] [--port 8765] [--no-web] [--duration-s S] [--record DIR] [--rerun TARGET]
              [--backend auto|eager|torchscript|int8|lowrank|onnx] [--backend-from BENCH.json] [--device auto|cpu|cuda]
              [--json] [--tracks] [--scene S --people N]

Sources (R-1 and R-2 alike): ``sim`` the simulator in process (a person seen
by the paper's two radars, raw ADC through the chain; the default);
``emulated-dca1000`` two emulated DCA1000s on loopback streaming that
simulation over UDP; ``emulated-board`` two emulated boards (TI-style point
clouds over their data ports); ``board`` two real boards (``--r1-cli-port``,
``--r1-data-port``, ``--r2-...``: configured from ``--cfg``, ``sensorStop`` at
the end); ``dca1000`` two real DCA1000s (``--r1-dca-ip``, ``--r1-udp-port``,
...; the cards must be configured and recording, e.g. by ``fmcw capture
record``'s set-up). ``--replay`` plays recorded files at their frame rate
times ``--speed`` instead: a ``--record`` folder, a ``fmcw simulate`` folder,
point NPZ files or ``.dat`` data-port recordings.

``--tracks`` tracks the people in R-1's clouds (:class:`fmcw.tracking.GroupTracker`)
and gives each active track its own skeleton from its own points
(:mod:`live.people`, split as ``fmcw pose predict --tracks`` splits them),
drawn in the track's colour and recorded by ``--record`` as ``people_*.npz``;
it needs a single-frame model. ``--scene crowd --people N`` simulates a crowd.

A temporal model (``fmcw pose train --model temporal``) runs with a rolling
window of its last N frames (:class:`live.inference.RollingWindow`): each
new frame's features are computed once, and a gap in the stream starts a new
window, as in training.

The page is served on ``--host``/``--port`` (loopback by default: serving on
another address is an explicit choice). It answers only its own ``Host`` and
``Origin``, and its stream only with the run's token, which the printed URL
carries; ``--allow-origin`` adds an origin deliberately (:mod:`live.web`). Ctrl-C stops cleanly: the source is
stopped (boards get ``sensorStop``), recordings are closed complete.
"""

from __future__ import annotations

import base64
import json
import signal
import sys
import threading

__all__ = ["register"]

SOURCES = ("sim", "emulated-board", "emulated-dca1000", "board", "dca1000")


def register(sub) -> None:
    from fmcw.cli.options import add_cfg_override_option, add_overwrite_option
    from fmcw.pointcloud import POWER_FIELDS
    from pose.device import DEVICES

    p = sub.add_parser("live", help="live skeletons from two radars, shown on a web page",
                       description="Two radars (emulated, real or replayed) -> point clouds -> images -> CNN -> "
                                   "skeleton, live, with a web view.")
    p.add_argument("--model", required=True, metavar="MODEL.pt", help="pose checkpoint (fmcw pose train)")
    p.add_argument("--source", choices=SOURCES, default="sim", help="where the frames come from (default sim)")
    p.add_argument("--cfg", default=None, help="chirp profile (default: the packaged mm-Pose profile)")
    p.add_argument("--replay", default=None, metavar="PATH",
                   help="replay a --record folder, a fmcw simulate folder, a point NPZ or a .dat recording")
    p.add_argument("--replay-r2", default=None, metavar="PATH", help="R-2's file for --replay of one-radar files")
    add_cfg_override_option(p)
    p.add_argument("--speed", type=float, default=1.0, help="replay/emulation speed factor (default 1)")
    p.add_argument("--loop", action="store_true", help="replay from the start again at the end")
    p.add_argument("--host", default="127.0.0.1", help="address of the page (default 127.0.0.1, loopback)")
    p.add_argument("--port", type=int, default=8765, help="port of the page (0: any free port; default 8765)")
    p.add_argument("--allow-origin", action="append", default=[], metavar="ORIGIN",
                   help="also accept this origin (http://host:port) and its host:port as Host, e.g. the machine's "
                        "address when serving on 0.0.0.0 (repeatable; the page's own is always accepted)")
    p.add_argument("--no-web", action="store_true", help="do not serve the page")
    p.add_argument("--duration-s", type=float, default=None, help="stop by itself after this long")
    p.add_argument("--record", default=None, metavar="DIR", help="record inputs, skeletons and metrics into DIR "
                                                                  "(one that holds files already needs --overwrite)")
    add_overwrite_option(p, "--record")
    p.add_argument("--rerun", default=None, metavar="TARGET",
                   help="also stream to Rerun (extra rerun): a .rrd file, 'spawn' (a viewer), or a viewer's URL")
    p.add_argument("--backend", default="auto", choices=("auto", "eager", "torchscript", "int8", "lowrank", "onnx"),
                   help="inference backend (auto: the fastest within --tolerance-cm of fp32, checked at start; "
                        "a temporal model runs its rolling window with eager or int8)")
    p.add_argument("--backend-from", default=None, metavar="BENCH.json",
                   help="use the backend that `fmcw bench e2e --json` chose")
    p.add_argument("--tolerance-cm", type=float, default=0.1, help="accuracy tolerance of --backend auto")
    p.add_argument("--device", default="auto", choices=DEVICES,
                   help="where the network runs: auto (a CUDA GPU when torch sees one, else the CPU), cpu or "
                        "cuda; on a GPU the backend is eager")
    p.add_argument("--tolerance-s", type=float, default=0.025, help="R-1/R-2 association tolerance (s)")
    p.add_argument("--queue-frames", type=int, default=4, help="length of each stage's queue")
    p.add_argument("--power-field", default=None, choices=POWER_FIELDS)  # default: the model's own
    p.add_argument("--scene", default="arms", help="sim/emulated-dca1000: the simulated scene (default arms)")
    p.add_argument("--loop-frames", type=int, default=40, help="sim: distinct simulated frames, cycled")
    p.add_argument("--scatterers", type=int, default=200, help="sim: body scatterers")
    p.add_argument("--people", type=int, default=1, metavar="N",
                   help="sim/emulated-dca1000: people in the scene (--scene crowd: walking, stopping, crossing)")
    p.add_argument("--seed", type=int, default=0)
    for r in ("r1", "r2"):
        p.add_argument(f"--{r}-cli-port", default=None, help=f"board: {r.upper()}'s CLI port")
        p.add_argument(f"--{r}-data-port", default=None, help=f"board: {r.upper()}'s data port")
        p.add_argument(f"--{r}-dca-ip", default=None, help=f"dca1000: {r.upper()}'s card address")
    p.add_argument("--dca-host-ip", default="192.168.33.30", help="dca1000: this computer's address")
    p.add_argument("--r1-udp-port", type=int, default=4098)
    p.add_argument("--r2-udp-port", type=int, default=4099)
    p.add_argument("--json", action="store_true", help="print the final metrics as JSON")
    p.add_argument("--tracks", action="store_true", help="track the people in R-1's clouds (fmcw.tracking) and "
                                                         "draw each track with its id and its own skeleton "
                                                         "(a single-frame model)")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_handler)


def _stop_on_sigterm(stop: threading.Event, log):
    """SIGTERM (a service manager, ``kill``) ends the run as ``--duration-s`` does: the stages drain, the
    recording is closed and the summary printed. Returns the handler it replaced (None off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def on_term(signum, frame):
        log("live: stopping (SIGTERM)")
        stop.set()

    return signal.signal(signal.SIGTERM, on_term)


def make_source(args):
    """The :class:`live.sources.Source` that the options ask for."""
    from fmcw.errors import ParameterError

    from . import sources as S

    sim = dict(scene=args.scene, n_frames=args.loop_frames, seed=args.seed, n_scatterers=args.scatterers,
               n_people=args.people)
    if args.replay is not None:
        return S.ReplaySource(args.replay, r2_path=args.replay_r2, cfg=args.cfg, speed=args.speed, loop=args.loop,
                              cfg_overrides_sidecar=args.cfg_overrides_sidecar)
    if args.source == "sim":
        return S.SimSource(args.cfg, speed=args.speed, **sim)
    if args.source == "emulated-dca1000":
        return S.emulated_dca1000(args.cfg, speed=args.speed, **sim)
    if args.source == "emulated-board":
        return S.emulated_boards(args.cfg, seed=args.seed)
    if args.source == "board":
        missing = [f"--{r}-{k}-port" for r in ("r1", "r2") for k in ("cli", "data")
                   if getattr(args, f"{r}_{k}_port") is None]
        if missing:
            raise ParameterError(f"--source board needs {', '.join(missing)}")
        from fmcw.config import load_config

        cfg = load_config(args.cfg)
        return S.Pair({R: S.BoardSource(cfg, R, cli_port=getattr(args, f"{r}_cli_port"),
                                        data_port=getattr(args, f"{r}_data_port"))
                       for R, r in (("R-1", "r1"), ("R-2", "r2"))}, cfg)
    missing = [f"--{r}-dca-ip" for r in ("r1", "r2") if getattr(args, f"{r}_dca_ip") is None]
    if missing:
        raise ParameterError(f"--source dca1000 needs {', '.join(missing)}")
    from fmcw.config import load_config

    cfg = load_config(args.cfg)
    return S.Pair({R: S.DcaUdpSource(cfg, R, host_ip=args.dca_host_ip, data_port=getattr(args, f"{r}_udp_port"),
                                     card_address=(getattr(args, f"{r}_dca_ip"), 1024))
                   for R, r in (("R-1", "r1"), ("R-2", "r2"))}, cfg)


def pick_backend(args, model, device="cpu", log=print):
    """``(name, predict, table)``: the backend asked for, or the fastest within tolerance (a quick check).

    On a GPU (``device`` not ``"cpu"``) ``auto`` is the eager network there; a named CPU-only backend is
    refused by :func:`pose.inference.build_backend`.
    """
    import numpy as np

    from fmcw.errors import ParameterError

    from .inference import backend_from_bench, build_backend, choose_backend, compare_backends

    shape = model.encoder.input_shape
    if args.backend_from:
        if device != "cpu":
            raise ParameterError(f"--backend-from {args.backend_from}: a bench result chooses among CPU backends; "
                                 f"on {device} only the eager backend runs (drop --backend-from or use --device cpu)")
        name = backend_from_bench(args.backend_from)
        return name, build_backend(name, model.net, shape), None
    if args.backend != "auto":
        return args.backend, build_backend(args.backend, model.net, shape, device=device), None
    if device != "cpu":  # the other backends are CPU builds: nothing to compare
        return "eager", build_backend("eager", model.net, shape, device=device), None
    rng = np.random.default_rng(0)
    x = (rng.random((16, *shape)) * (rng.random((16, *shape)) < 0.3)).astype(np.float32)
    table = compare_backends(model.net, x, repeat=20)
    name = choose_backend(table, args.tolerance_cm)
    return name, table[name]["fn"], {k: {kk: vv for kk, vv in v.items() if kk != "fn"} for k, v in table.items()}


def page_setup(source) -> dict:
    """What the page needs once: bones, radars (position, boresight, FoV in each view), extent."""
    import numpy as np

    from pose.skeleton import BONES, JOINT_NAMES

    radars = []
    for name, m in sorted(source.mountings.items()):
        rot = m.rotation
        xw = rot @ np.array([1.0, 0.0, 0.0])
        azimuth_horizontal = abs(xw[2]) < 0.5  # the board's azimuth plane is the world's horizontal
        radars.append({"name": name, "position_m": list(m.position_m), "boresight": list(rot @ [0.0, 1.0, 0.0]),
                       "fov_azimuth_deg": 60.0 if azimuth_horizontal else 15.0,
                       "fov_elevation_deg": 15.0 if azimuth_horizontal else 60.0})
    return {"bones": [list(b) for b in BONES], "joint_names": list(JOINT_NAMES), "radars": radars,
            "extent_m": {"x": [-2.5, 2.5], "y": [-0.5, 5.0], "z": [-0.5, 2.5]}, "raw": bool(source.raw)}


def _tracker(args, source):
    """A group tracker of R-1's world-axes clouds for ``--tracks`` (None without it)."""
    if not args.tracks:
        return None
    from fmcw.tracking import GroupTracker, TrackerParams

    period = getattr(source.cfg, "frame_period_s", None) if source.cfg is not None else None
    params = TrackerParams(frame_period_s=period) if period else TrackerParams()
    return GroupTracker(params, sensor_position_m=source.mountings["R-1"].position_m)


def _message(session, sk, every_metrics):
    import numpy as np

    msg = {"frame": sk["frame"], "t": sk["timestamp_s"],
           "r1": sk["r1"][:, :3].round(3).tolist(), "r2": sk["r2"][:, :3].round(3).tolist(),
           "joints": sk["joints_m"].round(3).tolist()}
    if "tracks" in sk:
        msg["tracks"] = [[t[0]] + [round(v, 3) for v in t[1:]] for t in sk["tracks"]]
    if "people" in sk:  # --tracks: one skeleton per track, drawn in the track's colour instead of the whole cloud's
        msg["people"] = [[int(tid), np.asarray(j, float).round(3).tolist()] for tid, j in sk["people"]]
        del msg["joints"]
    truth = sk.get("truth_m")
    if truth is not None and bool(np.isfinite(truth).all()):  # the simulator's true joints (none: nobody there)
        msg["truth"] = np.asarray(truth, float).round(3).tolist()
    rd = session.rd_map
    if rd is not None:
        msg["rd"] = {"shape": list(rd["u8"].shape), "data": base64.b64encode(rd["u8"].tobytes()).decode("ascii"),
                     "range_m": rd["range_m"], "velocity_mps": rd["velocity_mps"], "db": rd["db"]}
    if every_metrics:
        msg["metrics"] = session.metrics()
    return msg


def format_metrics(m: dict) -> str:
    """The end-of-run summary: where the frames went (counts that add up), the output rate, stage latencies."""
    f = m["flow"]
    lines = []
    for r, c in f["radars"].items():
        lines.append(f"{r} frames in {c['frames_in']:>6d} = {c['paired']} paired + {c['unmatched']} unmatched "
                     f"(no {'R-2' if r == 'R-1' else 'R-1'} frame within the tolerance) + {c['dropped_in']} dropped "
                     f"at its input queue (chain behind) + {c['dropped_assoc']} dropped at the association queue"
                     + (f" + {c['pending']} waiting" if c["pending"] else "")
                     + (f" + {c['in_stages']} in the stages" if c["in_stages"] else ""))
    lines.append(f"pairs          {f['pairs']:>6d} = {f['skeletons']} skeletons out + {f['dropped_pose']} dropped at "
                 "the pose queue (network behind)"
                 + (f" + {f['pose_in_stages']} in the network" if f["pose_in_stages"] else ""))
    lines.append(f"skeletons out  {m['skeletons']:>6d} in {m['elapsed_s']:.1f} s: {m['mean_fps']:.1f} per s on "
                 f"average, {m['fps']:.1f} per s over the last {min(m['skeletons'], 64)}")
    lines.append(f"{'stage':10s} {'median ms':>10s} {'p99 ms':>8s} {'frames':>7s}")
    for k, v in m["stages"].items():
        med = "-" if v["median_ms"] is None else f"{v['median_ms']:.2f}"
        p99 = "-" if v["p99_ms"] is None else f"{v['p99_ms']:.2f}"
        lines.append(f"{k:10s} {med:>10s} {p99:>8s} {v['count']:>7d}")
    return "\n".join(lines)


class _Sinks:
    """Several recorders (``--record`` and ``--rerun``) where the session takes one."""

    def __init__(self, sinks):
        self.sinks = list(sinks)

    def frame(self, fr) -> None:
        for s in self.sinks:
            s.frame(fr)

    def skeleton(self, sk) -> None:
        for s in self.sinks:
            s.skeleton(sk)

    def close(self, metrics=None) -> None:
        for s in self.sinks:
            s.close(metrics)


def _handler(args) -> int:
    from fmcw.atomicio import check_output_folder
    from fmcw.errors import FmcwError, ParameterError
    from pose.checkpoint import load_checkpoint

    from .pipeline import LIVE_ENCODERS, LiveSession
    from .record import Recorder
    from .web import LiveServer

    if args.duration_s is not None and not args.duration_s > 0:
        raise ParameterError(f"--duration-s = {args.duration_s} is outside the allowed range (0, inf)")
    if not 0 <= args.port <= 65535:
        raise ParameterError(f"--port = {args.port} is outside the allowed range [0, 65535]")
    from .web import check_origin

    for origin in args.allow_origin:  # refused before the model and the source start
        check_origin(origin)
    if args.record:
        check_output_folder(args.record, overwrite=args.overwrite, option="--record")
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    model = load_checkpoint(args.model)
    if model.encoder is None or model.encoder.kind not in LIVE_ENCODERS:
        raise ParameterError(f"--model {args.model}: fmcw live needs a two-radar mm-Pose image model or a "
                             "point-set model")
    if args.tracks:  # each person's skeleton from their own frames: no rolling window shared by the people
        from pose.people import check_single_frame_model

        check_single_frame_model(model, f"--model {args.model}")
    from pose.device import resolve_device

    device = resolve_device(args.device)
    name, predict, table = pick_backend(args, model, device)
    if table:
        log("backends (batch 1, one thread): " + ", ".join(
            f"{k} {v['median_ms']:.2f} ms ({v['mean_abs_diff_cm']:.3f} cm)" if not v.get("error") else f"{k} n/a"
            for k, v in table.items()))
    log(f"backend: {name}" + ("" if device == "cpu" else f" on {device}"))
    source = make_source(args)
    recorder = Recorder(args.record, source) if args.record else None
    if args.rerun:
        from fmcw.export.rrd import RerunSink

        sinks = [recorder] if recorder is not None else []
        sinks.append(RerunSink(args.rerun, mountings=getattr(source, "mountings", None),
                               world=bool(getattr(source, "world", False))))
        recorder = _Sinks(sinks) if len(sinks) > 1 else sinks[0]
    server = None
    counter = [0]
    session = LiveSession(source, model, predict, tolerance_s=args.tolerance_s, queue_frames=args.queue_frames,
                          power_field=args.power_field, recorder=recorder,  # None: the model's own
                          tracker=_tracker(args, source))
    if not args.no_web:
        server = LiveServer(args.host, args.port, setup=page_setup(source), metrics=session.metrics,
                            allow_origins=args.allow_origin).start()

        def on_output(sk):
            counter[0] += 1
            server.publish(_message(session, sk, counter[0] % 4 == 1))

        session.on_output = on_output
        # printed even with --quiet: the URL carries the run's token, without which the page shows nothing
        print(f"live: serving {server.url}" + ("" if args.host in ("127.0.0.1", "localhost", "::1")
                                                else f" (on {args.host}: reachable from other machines)"),
              file=sys.stderr, flush=True)
    stop = threading.Event()
    previous = _stop_on_sigterm(stop, log)
    try:
        session.start()
        log("live: running" + (f" for {args.duration_s:g} s" if args.duration_s else "")
            + " (Ctrl-C or SIGTERM stops it and prints the summary)")
        try:
            session.run(args.duration_s, stop)
        except KeyboardInterrupt:
            log("live: stopping (Ctrl-C)")
    finally:
        try:
            session.stop()
        finally:
            if server is not None:
                server.stop()
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)
    m = session.metrics()
    m["backend"] = name
    m["device"] = device
    if table:
        m["backends"] = table
    if args.json:
        print(json.dumps(m, indent=2, default=float))
    else:
        print(format_metrics(m))
    if session.errors:
        raise FmcwError(f"live pipeline failed: {session.errors[0]}")
    if source.error:
        raise FmcwError(f"live source failed: {source.error}")
    return 0
