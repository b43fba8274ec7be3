"""A simulated recording session: the paper's radars record a scene into a folder, with ground truth.

:func:`run_simulation` is what ``fmcw simulate`` does (the folder layout is
described there, :mod:`fmcw.cli.simulate_cmd`): one capture per radar in a
DCA1000 format, each with its profile beside it (:mod:`fmcw.capture.profile`),
``skeleton.npz`` (the people's joints in world and board axes) and
``scene.json`` (:mod:`fmcw.simulate.sidecar`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import ParameterError

__all__ = ["run_simulation", "CAPTURE_NAMES"]

#: File name of each capture format inside a radar's folder.
CAPTURE_NAMES = {"studio": "adc_data.bin", "cli": "adc_data_Raw_0.bin", "packets": "adc_data.pkt",
                 "pcap": "adc_data.pcap"}


def run_simulation(cfg, scene_kind: str, n_frames: int, seed: int, output, *, points=(), capture_format="studio",
                   mode="fast", noise=True, clutter=True, realistic_frontend=False, n_scatterers=500,
                   n_people=1, start_utc=None, progress=False) -> dict:
    """Simulate a scene and write captures, skeletons and the sidecar into ``output``.

    Parameters
    ----------
    cfg : RadarConfig
        The chirp profile both radars run.
    scene_kind : str
        One of :data:`fmcw.simulate.SCENES` (``"walk"``, ``"point"``, ...).
    n_frames : int
        Frames to simulate, >= 1.
    seed : int
        Seed of body, motion, clutter and noise: the same seed gives the same captures.
    output : path-like
        Folder to write (created).
    points : sequence of str or Scatterer, optional
        Extra point targets relative to R-1 (``"R_M,V_MPS,AZ_DEG[,EL_DEG,RCS_DBSM]"``).
    capture_format : {"studio", "cli", "packets", "pcap"}
        DCA1000 format of the captures (file names in :data:`CAPTURE_NAMES`).
    mode, noise, clutter, realistic_frontend, n_scatterers, n_people
        As :class:`fmcw.simulate.SceneSimulator` and :func:`fmcw.simulate.make_scene`.
    start_utc : str, optional
        ISO time of frame 0 (default now).
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    dict
        ``output``, ``n_frames``, ``captures`` ({radar: {format, files, sidecar, profile}}, paths
        relative to ``output``).
    """
    import datetime as dt

    import numpy as np
    from tqdm import tqdm

    from ..capture import write_capture, write_capture_profile
    from ..capture.profile import profile_copy_path
    from .human import JOINT_NAMES, N_JOINTS
    from .scene import SceneSimulator, make_scene, room_boxes
    from .sidecar import parse_utc, write_sidecar

    n_frames = int(n_frames)
    if n_frames < 1:
        raise ParameterError(f"frames = {n_frames} is outside the allowed range [1, inf)")
    if capture_format not in CAPTURE_NAMES:
        raise ParameterError(f"format = {capture_format!r} is not one of {tuple(CAPTURE_NAMES)}")
    start = parse_utc(start_utc) if start_utc else dt.datetime.now(dt.timezone.utc)
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    scene = make_scene(scene_kind, seed, clutter=clutter, points=points, n_scatterers=n_scatterers,
                       realistic_frontend=realistic_frontend, n_people=n_people)
    sim = SceneSimulator(scene, cfg, mode=mode, seed=seed, noise=noise)
    n_people = len(scene.people)
    frame_start = np.array([sim.frame_start_s(k) for k in range(n_frames)])
    pose_time = np.array([sim.pose_time_s(k) for k in range(n_frames)])
    joints_all = np.zeros((n_frames, n_people, N_JOINTS, 3))
    # frames go to a scratch array per radar (memory-mapped), then to the capture writer
    scratch = {}
    for r in scene.radars:
        (out / r.name).mkdir(exist_ok=True)
    try:
        bar = tqdm(total=n_frames, unit="frame", file=sys.stderr, disable=True if not progress else None,
                   leave=False, desc="simulate")
        for k in range(n_frames):
            frames = sim.frame(k)
            for name, fr in frames.items():
                if name not in scratch:
                    scratch[name] = np.lib.format.open_memmap(out / name / ".frames.tmp.npy", mode="w+",
                                                              dtype=np.int16, shape=(n_frames,) + fr.shape)
                scratch[name][k] = fr
            if n_people:
                joints_all[k] = sim.skeleton(k)
            bar.update(1)
        bar.close()
        captures = {}
        for r in scene.radars:
            path = out / r.name / CAPTURE_NAMES[capture_format]
            written = write_capture(path, scratch[r.name], cfg, format=capture_format)
            side = write_capture_profile(written[0], cfg, capture_format=capture_format, files=written,
                                         stream_bytes=n_frames * cfg.adc.frame_bytes, n_frames=n_frames,
                                         written_by="fmcw simulate", extra={"radar": r.name, "scene": "../scene.json"})
            rel = lambda q: Path(q).relative_to(out).as_posix()  # noqa: E731
            captures[r.name] = {"format": capture_format, "files": [rel(w) for w in written],
                                "sidecar": rel(side), "profile": rel(profile_copy_path(written[0]))}
    finally:
        for name, arr in scratch.items():
            tmp = Path(arr.filename)
            del arr
            tmp.unlink(missing_ok=True)
        scratch.clear()
    stamps_ns = np.array([int(round(start.timestamp() * 1e9)) + int(round(t * 1e9)) for t in frame_start],
                         dtype=np.int64)
    gt = {
        "joints": joints_all[:, 0] if n_people else np.full((n_frames, N_JOINTS, 3), np.nan),
        "joints_all": joints_all,
        "pose_time_s": pose_time,
        "frame_start_s": frame_start,
        "timestamp_utc_ns": stamps_ns,
        "joint_names": np.array(JOINT_NAMES),
    }
    for r in scene.radars:
        gt[f"joints_{r.name}"] = r.mounting.world_to_board(joints_all)
    np.savez(out / "skeleton.npz", **gt)
    write_sidecar(out / "scene.json", cfg=cfg, scene=scene, n_frames=n_frames, start_utc=start,
                  frame_start_s=frame_start, pose_time_s=pose_time,
                  simulation={"mode": mode, "seed": int(seed), "noise": bool(noise), "clutter": bool(clutter),
                              "realistic_frontend": bool(realistic_frontend), "scene": scene_kind,
                              "n_people": len(scene.people),
                              "loops_per_block": sim.loops_per_block, "fast_order": sim.fast_order,
                              "points": list(points) if all(isinstance(p, str) for p in points) else None},
                  captures=captures,
                  ground_truth={"file": "skeleton.npz", "joint_names": list(JOINT_NAMES),
                                "axes": "world: x right and y along R-1's boresight, z up, origin on the floor "
                                        "below the radars, metres; joints_<radar>: that radar's board frame",
                                "time": "pose_time_s: the centre of each frame's active chirps"},
                  tracking_boxes=room_boxes())
    return {"output": str(out), "n_frames": n_frames, "captures": captures}
