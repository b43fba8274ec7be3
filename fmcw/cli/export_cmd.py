"""``fmcw export INPUT... --format ros2|rerun -o OUT``: recordings other tools read.

INPUT: point files (``fmcw process``, ``board stream``, ``board parse``),
skeleton files (``fmcw pose predict``, also per person with ``--tracks``),
track files (``fmcw track``'s TRACKS.npz), ``fmcw live --record`` folders
and captures, all on one time line (:mod:`fmcw.export`). ``ros2``: a
rosbag2 folder (MCAP) with ``/ti_mmwave/radar_scan_pcl`` point clouds,
``/tf_static`` mountings, ``/skeleton`` markers and ``/fmcw/tracks``
markers; ``rerun``: a ``.rrd`` recording.
"""

from __future__ import annotations

import sys

__all__ = ["register"]


def register(sub) -> None:
    from ..export import FORMATS

    p = sub.add_parser(
        "export", help="points, tracks, skeletons, live recordings or captures -> a ROS 2 bag or a Rerun recording",
        description="Write the inputs, on one time line, as a rosbag2 folder with MCAP storage (--format ros2: "
                    "sensor_msgs/PointCloud2 on /ti_mmwave/radar_scan_pcl with float32 x, y, z, intensity = SNR dB, "
                    "velocity; the mountings on /tf_static; skeletons as visualization_msgs/MarkerArray on "
                    "/skeleton, per-person skeletons of pose predict --tracks with one namespace per track id; tracks "
                    "of a TRACKS.npz as MarkerArray on /fmcw/tracks under the tracked radar's --topic-prefix: a "
                    "cylinder and a 'track <id>' label per active track, the id as marker id, DELETE markers for "
                    "tracks that ended) or as a Rerun .rrd (--format rerun: points coloured by velocity, "
                    "range-Doppler maps of captures, skeletons as line strips, one entity path per track for "
                    "per-person skeletons, tracks as labelled boxes whose class id is the track id, so a track "
                    "keeps its colour). Inputs are known by their content: point NPZ, skeleton NPZ, TRACKS.npz "
                    "(fmcw track; its clouds' profile must be a given radar's), a live --record folder, or a "
                    "capture (run through the chain).")
    p.add_argument("inputs", nargs="+", metavar="INPUT",
                   help="point/skeleton/TRACKS NPZ, live --record folder or capture")
    p.add_argument("--format", required=True, choices=FORMATS, help="ros2 (a rosbag2 folder) or rerun (.rrd)")
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="the bag folder (new) or the .rrd file")
    p.add_argument("--topic-prefix", action="append", metavar="PREFIX",
                   help="ros2: a topic namespace per radar, in the order of the inputs (repeat for each; default "
                        "none for one radar, /r1 and /r2 for R-1 and R-2); tracks go under their radar's")
    p.add_argument("--start-utc", metavar="ISO", help="UTC time of t = 0 on the time line (default: the epoch, so "
                                                      "stamps are the frames' own times)")
    p.add_argument("--cfg", help="chirp profile of capture inputs (default: each capture's own)")
    p.add_argument("--quiet", action="store_true", help="no summary")
    p.set_defaults(func=_export)


def _export(args) -> int:
    from ..errors import ParameterError
    from ..export import read_inputs, write_rerun, write_ros2
    from ..export.inputs import check_names

    start_ns = 0
    if args.start_utc is not None:
        from ..simulate.sidecar import parse_utc

        import datetime as dt

        since = parse_utc(args.start_utc) - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
        start_ns = (since.days * 86400 + since.seconds) * 10**9 + since.microseconds * 1000  # exact, no float
    if args.format == "rerun" and args.topic_prefix:
        raise ParameterError("--topic-prefix names ROS 2 topics: it needs --format ros2")
    items = read_inputs(args.inputs, cfg=args.cfg)
    check_names(items)
    if args.format == "ros2":
        got = write_ros2(items, args.output, prefixes=args.topic_prefix, start_ns=start_ns)
        what = ", ".join(f"{t} ({n})" for t, n in got["topics"].items())
    else:
        got = write_rerun(items, args.output, start_ns=start_ns)
        what = ", ".join(f"{e} ({n})" for e, n in got["entities"].items())
    if not args.quiet:
        print(f"wrote {args.output}: {what}", file=sys.stderr)
    return 0
