"""``fmcw simulate``: simulated captures of a scene, with ground truth.

Usage::

    fmcw simulate [--cfg CFG] --scene walk|arm-left|arm-right|arms|stand|point|crowd
                  --frames N --seed S -o DIR
                  [--point R_M,V_MPS,AZ_DEG[,EL_DEG,RCS_DBSM] ...]
                  [--format studio|cli|packets|pcap] [--mode fast|exact]
                  [--no-noise] [--no-clutter] [--realistic-frontend]
                  [--scatterers N] [--people N] [--start-utc ISO] [--quiet] [--overwrite]

The paper's two radars (R-1, and R-2 at the same place turned 90° to
measure elevation) record the scene with the same chirp profile (``--cfg``,
default the packaged mm-Pose AWR1642 profile). ``--point`` targets are
relative to R-1 (range, radial velocity, azimuth, elevation, RCS) and move
on straight lines.

Output folder layout (``DIR``)::

    DIR/
      scene.json          sidecar: config text, scene, radars, per-frame UTC
                          timestamps (fmcw.simulate.sidecar)
      skeleton.npz        ground truth (numpy, no pickles):
                            joints          (n_frames, 25, 3) float64, first person,
                                            world metres (NaN when there is nobody)
                            joints_all      (n_frames, n_people, 25, 3)
                            joints_R-1, joints_R-2
                                            (n_frames, n_people, 25, 3) in each
                                            radar's board frame
                            pose_time_s     (n_frames,) simulation clock
                            frame_start_s   (n_frames,)
                            timestamp_utc_ns (n_frames,) int64, frame starts
                            joint_names     (25,) Kinect V2 order
      R-1/<capture>       R-1's capture in the chosen format:
      R-2/<capture>         studio  adc_data.bin
                            cli     adc_data_Raw_0.bin (split as the DCA1000 CLI does)
                            packets adc_data.pkt (the toolkit's packet log)
                            pcap    adc_data.pcap (UDP port 4098)
      R-1/<capture>.cfg   the chirp profile of the captures, and the sidecar
      R-1/<capture>.json    naming it (fmcw.capture.profile), so that
                            ``fmcw process R-1/<capture>`` needs no --cfg

World axes: x right and y along R-1's boresight, z up, origin on the floor
below the radars (R-1 and R-2 sit 1 m above it). The same ``--seed`` gives
the same captures and skeletons (the sidecar's creation time and, without
``--start-utc``, its time stamps differ).
"""

from __future__ import annotations

from .options import add_overwrite_option

__all__ = ["register"]


def register(sub) -> None:
    from ..simulate import CAPTURE_NAMES, SCENES

    p = sub.add_parser("simulate", help="simulated captures of a scene, with ground-truth skeletons",
                       description="Simulate the paper's two radars (R-1, and R-2 turned 90 degrees) recording "
                                   "a person or point targets; write one capture per radar, skeleton.npz and "
                                   "scene.json into DIR.")
    p.add_argument("--cfg", help="chirp profile (default: the packaged mm-Pose AWR1642 profile)")
    p.add_argument("--scene", required=True, choices=SCENES, help="what is in front of the radars")
    p.add_argument("--frames", type=int, default=20, metavar="N", help="frames to simulate (default 20)")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of body, motion, clutter and noise "
                                                                     "(default 0)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder (created; one that holds "
                                                                         "files already needs --overwrite)")
    add_overwrite_option(p)
    p.add_argument("--point", action="append", default=[], metavar="R_M,V_MPS,AZ_DEG[,EL_DEG,RCS_DBSM]",
                   help="add a point target relative to R-1 (repeatable)")
    p.add_argument("--format", choices=tuple(CAPTURE_NAMES), default="studio",
                   help="capture format (default studio)")
    p.add_argument("--mode", choices=("fast", "exact"), default="fast",
                   help="fast separable synthesis (default) or exact per-sample delays")
    p.add_argument("--no-noise", action="store_true", help="no thermal noise (rounding remains)")
    p.add_argument("--no-clutter", action="store_true", help="no walls or furniture")
    p.add_argument("--realistic-frontend", action="store_true",
                   help="seeded channel gain/phase errors, IQ imbalance, DC offsets and TX-RX leakage")
    p.add_argument("--scatterers", type=int, default=500, metavar="N",
                   help="surface points of each person (default 500)")
    p.add_argument("--people", type=int, default=1, metavar="N",
                   help="people doing the scene's motion side by side, 1 to 4 (default 1); with --scene crowd, "
                        "1 to 7 people walking, stopping to stand and crossing")
    p.add_argument("--start-utc", metavar="ISO", help="UTC time of frame 0 (default: now)")
    p.add_argument("--quiet", action="store_true", help="no progress bar and no summary")
    p.set_defaults(func=_handler)


def _handler(args) -> int:
    from ..atomicio import check_output_folder
    from ..config import load_config
    from ..simulate import run_simulation

    check_output_folder(args.output, overwrite=args.overwrite)
    cfg = load_config(args.cfg)
    summary = run_simulation(cfg, args.scene, args.frames, args.seed, args.output, points=args.point,
                             capture_format=args.format, mode=args.mode, noise=not args.no_noise,
                             clutter=not args.no_clutter, realistic_frontend=args.realistic_frontend,
                             n_scatterers=args.scatterers, n_people=args.people, start_utc=args.start_utc,
                             progress=not args.quiet)
    if not args.quiet:
        files = ", ".join(str(f) for r in summary["captures"].values() for f in r["files"])
        print(f"{summary['n_frames']} frames of scene {args.scene!r} -> {summary['output']} ({files}, "
              "skeleton.npz, scene.json)")
    return 0
