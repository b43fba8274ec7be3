"""``fmcw board ...``, ``fmcw emulate ...`` and ``fmcw capture record``.

- ``fmcw board list [--json]``: boards and DCA1000s on USB, CLI/data ports paired.
- ``fmcw board configure --port PORT CFG [--no-start]``: send a profile line by
  line, printing each command and the board's answer; exit status 2 on the
  first error.
- ``fmcw board status --port PORT``: ``version`` and ``queryDemoStatus``.
- ``fmcw board stream --port DATAPORT [--cfg CFG] [--frames N] -o POINTS.npz``:
  read the demo's point clouds from the data port into an NPZ file.
- ``fmcw board parse RECORDING [--cfg CFG] -o POINTS.npz [--json]``: the same
  from a recording of the data port (Visualizer ``.dat`` or a serial dump).
- ``fmcw emulate board [--cfg CFG] [--scene S | --point R,V,AZ ...] [--points chain|scatterers]``:
  an emulated board on two pseudo-terminals (prints their paths); its points
  come from the simulated ADC frames through the radar chain by default.
- ``fmcw emulate dca1000 [--cfg CFG] [--scene S]``: an emulated DCA1000 on
  127.0.0.1 (prints its address).
- Scenes are those of ``fmcw simulate --scene`` (:mod:`hw.emulator.scenes`).
- ``fmcw capture record [--cfg CFG] -o DIR [--frames N] [--dca-ip IP --host-ip IP]``:
  configure the DCA1000, record, print a summary with the lost-packet count
  (registered by :func:`add_record_parser` into ``fmcw capture``).

Heavy modules (pyserial, the emulators, the simulator) are imported inside
the handlers.
"""

from __future__ import annotations

import json
import sys
import time

__all__ = ["register", "add_record_parser", "record_handler", "write_onchip_points"]


def _load_cfg(path):
    from fmcw.config import load_config

    return load_config(path)


# ------------------------------------------------------------------ board


def _board_list(args) -> int:
    from .discover import discover

    found = discover()
    if args.json:
        print(json.dumps(found.as_dict(), indent=2))
        return 0
    if not found.devices:
        print("no boards found")
    for d in found.devices:
        line = f"{d.kind:8s} {d.usb_id}  serial {d.serial_number or '?'}"
        if d.cli_port or d.data_port:
            line += f"  CLI {d.cli_port or '?'}  data {d.data_port or '?'}"
        elif d.ports:
            line += "  ports " + ", ".join(d.ports)
        print(line)
        if d.note:
            print(f"         note: {d.note}")
    for note in found.notes:
        print(f"note: {note}", file=sys.stderr)
    return 0


def _board_configure(args) -> int:
    from .board import Board

    from fmcw.cli.options import require_ascii

    cfg = _load_cfg(args.cfg)
    require_ascii(cfg)  # before the port is opened: TI's CLI is ASCII

    def show(line, answer):
        print(f"> {line}")
        for ln in answer.splitlines():
            print(f"  {ln}")
        sys.stdout.flush()

    with Board(args.port, baudrate=args.baud, timeout_s=args.timeout) as board:
        board.configure(cfg, start=not args.no_start, on_line=show)
    print("configured" + ("" if args.no_start else " and started"))
    return 0


def _board_status(args) -> int:
    from fmcw.errors import HardwareError

    from .board import Board

    out = {}
    with Board(args.port, baudrate=args.baud, timeout_s=args.timeout) as board:
        for key, call in (("version", board.version), ("status", board.query_demo_status)):
            try:
                out[key] = call()
            except HardwareError as exc:
                out[key] = f"unavailable: {exc}"
    print(json.dumps(out, indent=2))
    return 0


def write_onchip_points(path, clouds, cfg=None, *, source=None, producer="fmcw board stream", mounting=None,
                        recording=None):
    """Write clouds that TI's demo firmware computed as a point file with their provenance.

    ``cfg`` is the profile the board ran (None when unknown: the chain
    settings are then recorded as unknown); ``source`` the port or recording
    read; ``recording`` what the packets said of themselves (SDK version,
    platform), stored under that key. ``fmcw board stream`` and
    ``fmcw board parse`` write through this.
    """
    from fmcw.pointcloud import save_npz
    from fmcw.provenance import onchip_provenance

    prov = onchip_provenance(cfg, source=source, producer=producer, mounting=mounting)
    if recording is not None:
        prov["recording"] = dict(recording)
    save_npz(path, clouds, provenance=prov)
    return prov


def _board_stream(args) -> int:
    from fmcw.atomicio import check_output_path

    from .board import Board, open_serial
    from .uart import UartParser, read_frames

    check_output_path(args.output, what="-o")  # before streaming, not after
    cfg = _load_cfg(args.cfg) if (args.cfg or args.cli_port) else None
    if cfg is not None and args.cli_port:
        from fmcw.cli.options import require_ascii

        require_ascii(cfg)
    board = None
    if args.cli_port:
        board = Board(args.cli_port, timeout_s=args.timeout)
        board.configure(cfg, start=True)
    port = open_serial(args.port, args.baud, 0.05)
    parser = UartParser(cfg)
    clouds = []
    stats = []
    try:
        for frame in read_frames(port, cfg, max_frames=args.frames, timeout_s=args.seconds,
                                 idle_timeout_s=args.idle_timeout, parser=parser):
            clouds.append(frame.cloud)
            if frame.stats is not None:
                stats.append(frame.stats.inter_frame_processing_time_s)
            if args.verbose:
                print(f"frame {frame.frame_number}: {len(frame.cloud)} points", file=sys.stderr)
    except KeyboardInterrupt:
        pass
    except Exception:
        if clouds:
            _save_stream(args.output, clouds, cfg, args.port)  # keep what was read, then report the failure
        raise
    finally:
        if board is not None:
            board.sensor_stop()
            board.close()
        if hasattr(port, "close"):
            port.close()
    if not clouds:
        from fmcw.errors import HardwareError

        raise HardwareError(f"{args.port}: no frame was read; nothing written to {args.output}")
    _save_stream(args.output, clouds, cfg, args.port)
    s = parser.stats
    n_points = sum(len(c) for c in clouds)
    print(f"wrote {len(clouds)} frames, {n_points} points to {args.output}; "
          f"{s.bytes_dropped} bytes dropped, {s.packets_truncated} truncated and {s.packets_corrupt} corrupt "
          f"packets, {s.frames_missing} frames missing")
    if stats:
        print(f"on-chip inter-frame processing time: mean {1e3 * sum(stats) / len(stats):.3f} ms")
    return 0


def _save_stream(output, clouds, cfg, port) -> None:
    """Write the clouds read so far to ``output``; if that fails, to a rescue file named in the error."""
    import os
    import tempfile
    import time

    from fmcw.atomicio import OutputError

    try:
        write_onchip_points(output, clouds, cfg, source=port, producer="fmcw board stream")
    except OutputError as exc:
        rescue = os.path.join(tempfile.gettempdir(), f"fmcw_board_stream_{time.strftime('%Y%m%dT%H%M%S')}"
                                                     f"_{os.getpid()}.npz")
        try:
            write_onchip_points(rescue, clouds, cfg, source=port, producer="fmcw board stream")
        except (OutputError, OSError):
            raise exc from None
        raise OutputError(f"{exc}; the {len(clouds)} frames read were saved to {rescue}") from None


def _chip_tracks(args, cfg, rec):
    """The chip's tracker output (hw.tracker_tlv) when the recording is a people-tracking demo's, else None."""
    from fmcw.errors import ParameterError

    if any(len(c) for c in rec.clouds):  # TLV 1 points: the out-of-box demo, which tracks nobody
        if args.tracks:
            raise ParameterError(f"--tracks: {args.recording} holds no tracker TLVs (TI's people-tracking demos "
                                 "send them); nothing to write")
        return None
    from .tracker_tlv import read_tracker_recording
    from .uart import read_recording

    tracked = read_tracker_recording(read_recording(args.recording, cfg))
    if tracked is None and args.tracks:
        raise ParameterError(f"--tracks: {args.recording} holds no tracker TLVs; nothing to write")
    return tracked


def _write_chip_tracks(args, tracked, points_prov, summary) -> None:
    from fmcw.tracking import save_tracks
    from fmcw.tracking.files import tracks_provenance

    n_points = sum(len(c) for c in tracked.clouds)
    summary["n_points"] = n_points
    summary["tracker"] = {"demo": tracked.demo, "n_frames": len(tracked.frames),
                          "n_targets": int(sum(len(f.tracks) for f in tracked.frames)),
                          "target_ids": sorted({int(i) for f in tracked.frames for i in f.tracks["id"]}),
                          "frames_without_point_index": tracked.n_index_unmatched,
                          "target_heights": tracked.n_heights, "frames_with_presence": tracked.presence_frames,
                          "tracks_output": str(args.tracks) if args.tracks else None}
    if args.tracks:
        prov = tracks_provenance(None, None, points_prov, producer="fmcw board parse", on_chip=tracked.demo)
        save_tracks(args.tracks, tracked.frames, prov)


def _board_parse(args) -> int:
    from fmcw.atomicio import check_output_path
    from fmcw.untrusted import regular_file

    from .uart import parse_recording

    check_output_path(args.output, what="-o")  # before reading: a bad -o is refused at once
    if args.tracks:
        check_output_path(args.tracks, what="--tracks")
    cfg = None
    if args.cfg:
        regular_file(args.cfg, what="profile")
        cfg = _load_cfg(args.cfg)
    rec = parse_recording(args.recording, cfg, profile=args.cfg, require_velocity=args.require_velocity)
    summary = rec.summary()
    recording = {"sdk_version": summary["sdk_version"], "platform": summary["platform"],
                 "first_frame_number": summary["first_frame_number"],
                 "last_frame_number": summary["last_frame_number"]}
    tracked = _chip_tracks(args, cfg, rec)
    prov = write_onchip_points(args.output, tracked.clouds if tracked else rec.clouds, cfg, source=args.recording,
                               producer="fmcw board parse", recording=recording)
    if tracked:
        _write_chip_tracks(args, tracked, prov, summary)
    summary["output"] = str(args.output)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"wrote {summary['n_frames']} frames, {summary['n_points']} points to {summary['output']} "
          f"({summary['platform']}, SDK {summary['sdk_version']}, frames {summary['first_frame_number']}"
          f"..{summary['last_frame_number']}); {summary['bytes_dropped']} of {summary['bytes_read']} bytes dropped, "
          f"{summary['packets_truncated']} truncated and {summary['packets_corrupt']} corrupt packets, "
          f"{summary['frames_missing']} frames missing")
    for key, texts in summary["sources"].items():
        print(f"  {key}: {'; '.join(texts)}")
    t = summary.get("tracker")
    if t:
        where = f"written to {t['tracks_output']}" if t["tracks_output"] else "--tracks TRACKS.npz writes them"
        print(f"  the chip's tracker ({t['demo']}): {t['n_targets']} target reports of ids {t['target_ids']} over "
              f"{t['n_frames']} frames ({where}); {t['frames_without_point_index']} frames without a fitting point "
              "index")
    return 0


# ------------------------------------------------------------------ emulate


def _wait(seconds):
    try:
        if seconds is None:
            while True:
                time.sleep(3600)
        else:
            time.sleep(seconds)
    except KeyboardInterrupt:
        pass


def _add_scene_options(p) -> None:
    """``--scene`` (the names of ``fmcw simulate --scene``), ``--scatterers`` and ``--no-clutter``."""
    from fmcw.simulate import SCENES

    from .emulator.scenes import DEFAULT_SCATTERERS, SCENE_ALIASES

    p.add_argument("--scene", default="walk", choices=SCENES + tuple(SCENE_ALIASES), metavar="SCENE",
                   help=f"what the radar sees, as in fmcw simulate: {', '.join(SCENES)} (default: %(default)s; "
                        f"the former names {', '.join(SCENE_ALIASES)} still work, with a warning)")
    p.add_argument("--scatterers", type=int, default=DEFAULT_SCATTERERS, metavar="N",
                   help="surface points of the scene's person (default: %(default)s)")
    p.add_argument("--no-clutter", action="store_true", help="no walls or furniture around the scene")


def _emulate_board(args) -> int:
    from fmcw.errors import ParameterError

    from .emulator import EmulatedBoard, warm_up

    scene = args.scene
    if args.point:
        from fmcw.simulate import Scatterer
        from fmcw.simulate.scene import parse_point

        scene = Scatterer.concatenate([parse_point(p) for p in args.point])
    if args.ring < 1:
        raise ParameterError(f"--ring = {args.ring} is outside the allowed range [1, inf]")
    cfg = _load_cfg(args.cfg) if args.cfg else None
    emu = EmulatedBoard(scene=scene, seed=args.seed, sdk=args.sdk, points=args.points, ring_frames=args.ring,
                        clutter=not args.no_clutter, n_scatterers=args.scatterers, warm=False)
    if args.points == "chain":
        # numba's kernels load (or compile) now rather than under the first frames
        print("loading the simulator and the radar chain ...", file=sys.stderr, flush=True)
        print(f"ready after {warm_up(cfg):.1f} s", file=sys.stderr, flush=True)
    emu.start()
    try:
        if cfg is not None:
            emu.configure(cfg)
        print(f"CLI port:  {emu.cli_port}")
        print(f"data port: {emu.data_port}")
        print("streaming" if emu.running else "waiting for a profile on the CLI port", flush=True)
        _wait(args.seconds)
    finally:
        emu.stop()
        s = emu.stream_stats()
        if s["frames_computed"]:
            print(f"{s['frames_sent']} frames sent, {s['frames_skipped']} skipped (the emulator was too slow), "
                  f"{s['frames_dropped']} dropped (nobody read the data port), {s['frames_late']} late; "
                  f"per frame: simulation {1e3 * s['mean_simulate_s']:.1f} ms (max {1e3 * s['max_simulate_s']:.1f}),"
                  f" chain {1e3 * s['mean_chain_s']:.1f} ms (max {1e3 * s['max_chain_s']:.1f}); "
                  f"frame period {1e3 * s['frame_period_s']:.1f} ms", file=sys.stderr)
        if s["error"]:
            print(f"error: {s['error']}", file=sys.stderr)
    return 0


def _emulate_dca(args) -> int:
    from .emulator import EmulatedDCA1000, scene_stream

    cfg = _load_cfg(args.cfg)
    stream = scene_stream(cfg, args.scene, args.frames, seed=args.seed, clutter=not args.no_clutter,
                          n_scatterers=args.scatterers)
    emu = EmulatedDCA1000(stream, cfg=cfg, address=(args.ip, args.port), rate_mbps=args.rate_mbps,
                          repeat=args.repeat,
                          data_address=(args.host_ip or args.ip, args.data_port))
    emu.start()
    try:
        print(f"DCA1000 control: {emu.address[0]}:{emu.address[1]}")
        print(f"ADC data: {args.frames} frames of {cfg.frame_bytes} bytes "
              f"({'repeated' if args.repeat else 'once'}) after record start from "
              f"{emu.data_address[0]}, to {emu.data_address[0]}:{emu.data_address[1]}", flush=True)
        _wait(args.seconds)
    finally:
        emu.stop()
    return 0


# ------------------------------------------------------------------ capture record


def _max_file_bytes(mib: float) -> int:
    from fmcw.errors import ParameterError

    if not mib > 0:
        raise ParameterError(f"--max-file-mb = {mib} is outside the allowed range (0, inf)")
    return max(1, int(round(mib * (1 << 20))))


def record_handler(args) -> int:
    """``fmcw capture record``: configure the DCA1000 (and the board), record, summarise."""
    from .board import Board
    from fmcw.atomicio import check_output_folder

    from .dca1000 import DCA1000, DataReceiver, record

    check_output_folder(args.output, overwrite=args.overwrite)
    if args.compress and args.format != "studio":
        from fmcw.errors import ParameterError

        raise ParameterError(f"--compress writes the raw stream compressed: leave out --format {args.format}")
    fmt = "compressed" if args.compress else args.format
    cfg = _load_cfg(args.cfg)
    board = None
    if args.port:
        lvds = cfg.layout.lvds_stream
        if lvds is not None and not lvds.get("data_format"):
            print("warning: the profile's lvdsStreamCfg sends no ADC data over LVDS (dataFmt 0): "
                  "the DCA1000 will receive nothing from the demo firmware", file=sys.stderr)
        board = Board(args.port, timeout_s=args.timeout)
        board.configure(cfg, start=False)
    try:
        with DataReceiver(args.host_ip, args.data_port) as rx, \
                DCA1000(args.dca_ip, args.host_ip, config_port=args.config_port,
                        host_config_port=args.host_config_port, timeout_s=args.timeout) as dca:
            result = record(args.output, cfg, n_frames=args.frames, duration_s=args.seconds, dca=dca,
                            receiver=rx, board=board, format=fmt, packet_delay_us=args.packet_delay_us,
                            lanes=args.lanes, first_packet_timeout_s=args.first_packet_timeout,
                            max_file_bytes=_max_file_bytes(args.max_file_mb))
    finally:
        if board is not None:
            board.close()
    s = result.stats
    meta = json.loads(result.sidecar.read_text())
    print(f"recorded {result.path} ({meta.get('n_complete_frames')} complete frames), sidecar {result.sidecar}")
    print(f"FPGA {result.fpga_version}; {s.summary()}")
    print(f"lost packets: {s.lost_packets}")
    return 1 if s.lost_packets and args.strict else 0


def add_record_parser(capture_sub) -> None:
    """Add ``record`` to the ``fmcw capture`` subparsers (registered in :data:`fmcw.cli.commands.COMMANDS`)."""
    from fmcw.cli.options import add_limit_options, add_overwrite_option

    from .dca1000 import CONFIG_PORT, DATA_PORT, DEFAULT_DCA_IP, DEFAULT_HOST_IP

    p = capture_sub.add_parser("record", help="record raw ADC data with a DCA1000EVM",
                               description="Configure the DCA1000EVM (and the board with --port), record, "
                                           "and print a summary with the lost-packet count. Data is taken only "
                                           "from the card's address and port; more lost data than --max-loss "
                                           "stops the recording (what was received is kept) with exit status 2.")
    p.add_argument("--cfg", help="chirp profile (default: the packaged mm-Pose profile)")
    p.add_argument("-o", "--output", required=True, help="output folder (one that holds files already needs "
                                                         "--overwrite)")
    add_overwrite_option(p)
    p.add_argument("--frames", type=int, help="frames to record (default: the profile's frame count)")
    p.add_argument("--seconds", type=float, help="record for this long instead")
    p.add_argument("--format", default="studio", choices=("studio", "cli", "packets", "pcap"))
    p.add_argument("--compress", action="store_true",
                   help="write the raw stream compressed while receiving (adc_data.fmcwz, fmcw capture compress's "
                        "format; needs the profile; not with --format other than studio)")
    p.add_argument("--max-file-mb", type=float, default=1024.0,
                   help="studio/cli: split into files of this many MiB, like the TI tools (default 1024)")
    p.add_argument("--dca-ip", default=DEFAULT_DCA_IP, help="DCA1000 address (default: %(default)s)")
    p.add_argument("--host-ip", default=DEFAULT_HOST_IP, help="this computer's address (default: %(default)s)")
    p.add_argument("--config-port", type=int, default=CONFIG_PORT, help="DCA1000 control port")
    p.add_argument("--host-config-port", type=int, default=CONFIG_PORT, help="local control port")
    p.add_argument("--data-port", type=int, default=DATA_PORT, help="local ADC data port")
    p.add_argument("--port", help="the board's CLI port: configure it and start/stop the sensor")
    p.add_argument("--packet-delay-us", type=float, default=25.0)
    p.add_argument("--lanes", type=int, choices=(2, 4), help="LVDS lanes (default 2)")
    p.add_argument("--timeout", type=float, default=2.0, help="command timeout, s")
    p.add_argument("--first-packet-timeout", type=float, default=5.0, help="s to wait for the first packet")
    p.add_argument("--strict", action="store_true", help="exit status 1 when packets were lost")
    add_limit_options(p, ["max_loss_bytes"])  # past it recording stops, the capture is kept, exit 2
    p.set_defaults(func=record_handler)


# ------------------------------------------------------------------ register


def register(sub) -> None:
    from fmcw.cli.options import add_limit_options

    from .board import CLI_BAUD, DATA_BAUD

    board = sub.add_parser("board", help="TI mmWave boards: list, configure, stream point clouds")
    bsub = board.add_subparsers(dest="board_command", metavar="ACTION")
    bsub.required = True

    p = bsub.add_parser("list", help="boards and DCA1000s on USB")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_board_list)

    p = bsub.add_parser("configure", help="send a chirp profile to the board's CLI port")
    p.add_argument("--port", required=True, help="CLI port (e.g. /dev/ttyACM0, COM3)")
    p.add_argument("cfg", metavar="CFG", help="chirp profile (.cfg)")
    p.add_argument("--baud", type=int, default=CLI_BAUD)
    p.add_argument("--timeout", type=float, default=2.0, help="s to wait for each answer")
    p.add_argument("--no-start", action="store_true", help="do not send sensorStart")
    p.set_defaults(func=_board_configure)

    p = bsub.add_parser("status", help="firmware version and demo status")
    p.add_argument("--port", required=True, help="CLI port")
    p.add_argument("--baud", type=int, default=CLI_BAUD)
    p.add_argument("--timeout", type=float, default=2.0)
    p.set_defaults(func=_board_status)

    p = bsub.add_parser("stream", help="read point clouds from the data port into an NPZ file")
    p.add_argument("--port", required=True, help="data port (e.g. /dev/ttyACM1)")
    p.add_argument("--cfg", help="chirp profile (heatmap shapes, range/Doppler bins)")
    p.add_argument("--cli-port", help="also configure and start the board on this CLI port first")
    p.add_argument("--frames", type=int, help="stop after N frames")
    p.add_argument("--seconds", type=float, help="stop after this long")
    p.add_argument("--baud", type=int, default=DATA_BAUD)
    p.add_argument("--timeout", type=float, default=2.0)
    p.add_argument("--idle-timeout", type=float, default=3.0, help="error after this long without a frame")
    p.add_argument("-o", "--output", required=True, help="POINTS.npz")
    p.add_argument("-v", "--verbose", action="store_true")
    p.set_defaults(func=_board_stream)

    p = bsub.add_parser("parse", help="read a recording of the data port (.dat or serial dump) into an NPZ file",
                        description="Read a TI mmWave Demo Visualizer recording (.dat) or a raw dump of the demo's "
                                    "data port (SDK 1.x-3.x, xWR14xx/16xx/18xx/68xx) into a point file like "
                                    "'board stream' writes. Bytes outside whole packets (a partial packet at "
                                    "either end, garbage, corrupt packets) are dropped and counted. SDK 1.x/2.x "
                                    "points carry Doppler indices: their velocity needs --cfg, else it is NaN.")
    p.add_argument("recording", metavar="RECORDING", help="the .dat recording or serial dump")
    p.add_argument("--cfg", help="the chirp profile it was recorded with (bins, SDK 2.x velocity)")
    p.add_argument("--require-velocity", action="store_true",
                   help="refuse instead of writing NaN velocities when they cannot be known")
    p.add_argument("-o", "--output", required=True, help="POINTS.npz")
    p.add_argument("--tracks", metavar="TRACKS.npz",
                   help="also write the chip's tracks (TI's People Counting / 3D People Tracking TLVs) in fmcw "
                        "track's layout")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    add_limit_options(p, ("max_points", "max_frames"))
    p.set_defaults(func=_board_parse)

    emulate = sub.add_parser("emulate", help="emulated board or DCA1000 for work without hardware")
    esub = emulate.add_subparsers(dest="emulate_command", metavar="DEVICE")
    esub.required = True
    p = esub.add_parser("board", help="a board on two pseudo-terminals",
                        description="An emulated board running the SDK 3.x demo: answers the CLI port and, once "
                                    "started, streams UART TLV packets at the frame rate. By default each frame is "
                                    "simulated as ADC data and processed by the radar chain (fmcw.chain), so the "
                                    "points are what the demo would detect; --points scatterers sends the scene's "
                                    "scatterers with noise instead (no signal processing).")
    p.add_argument("--cfg", help="start streaming at once with this profile")
    _add_scene_options(p)
    p.add_argument("--point", action="append", metavar="R_M,V_MPS,AZ_DEG[,EL_DEG[,RCS_DBSM]]",
                   help="a point target instead of --scene (repeatable; the board at the origin, no room)")
    p.add_argument("--points", default="chain", choices=("chain", "scatterers"),
                   help="where the points come from (default: %(default)s)")
    p.add_argument("--ring", type=int, default=8, help="frames computed ahead at most (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sdk", type=int, default=3, choices=(2, 3))
    p.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(func=_emulate_board)

    p = esub.add_parser("dca1000", help="a DCA1000EVM on the loopback interface")
    p.add_argument("--cfg", help="chirp profile (default: the packaged mm-Pose profile)")
    _add_scene_options(p)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--frames", type=int, default=4, help="simulated frames to stream")
    p.add_argument("--repeat", action="store_true", help="cycle the frames until record stop")
    p.add_argument("--rate-mbps", type=float, default=None, help="ADC data rate (default: as fast as possible)")
    p.add_argument("--ip", default="127.0.0.1")
    p.add_argument("--port", type=int, default=4096, help="control port (0: any free port)")
    p.add_argument("--host-ip", help="the configured host: data goes there, and only it may start a record "
                                     "(default: --ip)")
    p.add_argument("--data-port", type=int, default=4098)
    p.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    p.set_defaults(func=_emulate_dca)
