"""Group tracker speed: one frame of ``--people`` walking people (default 10), target 0.2 ms.

The clouds are synthetic, so that the figure is the tracker's alone: each
person is ``--points-per-person`` points (default 25) scattered 0.12 m round a body
centre walking a straight line at 1 m/s in a 6 m x 5 m room, with the
radial velocity a radar at the origin measures plus 0.3 m/s of spread
(limbs), and ``--noise-points`` (default 20) points of clutter spread over
the room. Every person is inside the field, at least 1 m from the others,
so that the tracker carries ``--people`` active tracks through the timed
frames (``active_tracks_median`` says it did).

How it is measured: in a child process with every numeric library held to
one thread (unless ``--in-process``); all clouds are built first; the
tracker runs ``--warmup`` untimed frames (numba compilation, allocation of
the tracks) and then ``--frames`` timed frames, each timed alone by wall
clock and by the thread's CPU time. ``--json`` prints ``{"frame_median_ms",
"frame_p90_ms", "cpu_median_ms", "within_target", "active_tracks_median",
"points_per_frame", ...}``.
"""

from __future__ import annotations

import os

from ._worker import run_single_threaded, worker_result

__all__ = ["add_arguments", "run", "format_result", "TARGET_MS"]

#: Issue 24's target for one frame of 10 people.
TARGET_MS = 0.2


def add_arguments(parser) -> None:
    parser.add_argument("--people", type=int, default=10, help="people in the room (default %(default)s)")
    parser.add_argument("--points-per-person", type=int, default=25,
                        help="points of each person (default %(default)s)")
    parser.add_argument("--noise-points", type=int, default=20, help="clutter points per frame (default %(default)s)")
    parser.add_argument("--frames", type=int, default=400, help="timed frames (default %(default)s)")
    parser.add_argument("--warmup", type=int, default=20, help="untimed frames first (default %(default)s)")
    parser.add_argument("--state-model", default="cv2d", choices=("cv2d", "ca2d", "cv3d", "ca3d"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--in-process", action="store_true", help="measure in this process (threads as they are)")


def _clouds(people, points, noise_points, n_frames, seed):
    import numpy as np

    from fmcw.pointcloud import PointCloud

    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(people)))
    starts = np.array([(-2.5 + 1.4 * (i % cols), 1.5 + 1.2 * (i // cols)) for i in range(people)])
    heading = rng.uniform(0, 2 * np.pi, people)
    vel = np.c_[np.sin(heading), np.cos(heading)] * 1.0
    period = 0.05
    clouds = []
    for k in range(n_frames):
        # walk back and forth over 0.4 m so that people stay apart for as long as the run lasts
        phase = (k * period) % 0.8
        offset = phase if phase < 0.4 else 0.8 - phase
        sign = 1.0 if phase < 0.4 else -1.0
        centres = starts + vel * offset
        xy = (centres[:, None, :] + rng.normal(0, 0.12, (people, points, 2))).reshape(-1, 2)
        v_xy = np.repeat(vel * sign, points, axis=0)
        radial = np.einsum("ij,ij->i", xy, v_xy) / np.linalg.norm(xy, axis=1) + rng.normal(0, 0.3, len(xy))
        noise = np.c_[rng.uniform(-3, 3, noise_points), rng.uniform(1, 6, noise_points)]
        xy = np.concatenate([xy, noise])
        radial = np.concatenate([radial, rng.normal(0, 0.02, noise_points)])
        snr = rng.uniform(12, 30, len(radial))
        z = 1.0 + rng.normal(0, 0.3, len(radial))
        clouds.append(PointCloud.from_fields(frame=k, timestamp_s=k * period, x_m=xy[:, 0], y_m=xy[:, 1], z_m=z,
                                             velocity_mps=radial, snr_db=snr))
    return clouds


def _measure(people, points, noise_points, frames, warmup, state_model, seed) -> dict:
    import time

    import numpy as np

    from fmcw.tracking import GroupTracker, TrackerParams

    clouds = _clouds(int(people), int(points), int(noise_points), int(warmup) + int(frames), int(seed))
    tracker = GroupTracker(TrackerParams(state_model=state_model, frame_period_s=0.05))
    for c in clouds[:warmup]:
        tracker.step(c)
    wall, cpu, active = [], [], []
    for c in clouds[warmup:]:
        t0, c0 = time.perf_counter(), time.thread_time()
        out = tracker.step(c)
        c1, t1 = time.thread_time(), time.perf_counter()
        wall.append(t1 - t0)
        cpu.append(c1 - c0)
        active.append(len(out.active))
    w, c = np.asarray(wall) * 1e3, np.asarray(cpu) * 1e3
    return {"frame_median_ms": float(np.median(w)), "frame_p90_ms": float(np.percentile(w, 90)),
            "frame_min_ms": float(w.min()), "cpu_median_ms": float(np.median(c)),
            "cpu_p90_ms": float(np.percentile(c, 90)), "frames_timed": int(w.size),
            "within_target": bool(np.median(w) <= TARGET_MS), "target_ms": TARGET_MS,
            "active_tracks_median": float(np.median(active)), "people": int(people),
            "points_per_frame": int(people) * int(points) + int(noise_points), "state_model": state_model,
            "cpu_count": os.cpu_count()}


def run(args) -> dict:
    from fmcw.errors import ParameterError

    for name, low in (("people", 1), ("points_per_person", 1), ("noise_points", 0), ("frames", 1), ("warmup", 0)):
        if getattr(args, name) < low:
            raise ParameterError(f"--{name.replace('_', '-')} = {getattr(args, name)} is outside the allowed range "
                                 f"[{low}, inf)")
    params = dict(people=args.people, points=args.points_per_person, noise_points=args.noise_points, frames=args.frames,
                  warmup=args.warmup, state_model=args.state_model, seed=args.seed)
    if args.in_process:
        return _measure(**params)
    return worker_result(run_single_threaded("bench.track", "_measure", params), "track")


def format_result(r: dict) -> str:
    return (f"group tracker ({r['state_model']}), {r['people']} people, {r['points_per_frame']} points per frame, "
            f"one thread: wall median {r['frame_median_ms']:.3f} ms, p90 {r['frame_p90_ms']:.3f} ms, min "
            f"{r['frame_min_ms']:.3f} ms; cpu median {r['cpu_median_ms']:.3f} ms ({r['frames_timed']} frames; "
            f"{r['active_tracks_median']:.0f} active tracks); target {r['target_ms']} ms: "
            f"{'met' if r['within_target'] else 'NOT met'}")
