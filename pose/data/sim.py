"""Simulated two-radar dataset: the mm-Pose experiment set out with the toolkit's simulator and chain.

Scene (:mod:`fmcw.simulate.scene`): the paper's two AWR1642 radars at 1 m
height, R-1 looking along +y and R-2 turned 90° about its boresight
(measuring elevation), a room's static clutter, and one person (the
Kinect-25 human model of :mod:`fmcw.simulate.human`) doing one of the
paper's four motions: both arms swinging (``"arms"``), the left arm, the
right arm, walking (``"walk"``). Each radar's ADC frames go through
:class:`fmcw.chain.Chain` (mounting given, so points are in world axes: R-1
gives x and y, R-2 gives y and z); ground truth is the model's skeleton at
the centre of each frame's chirps.

People: ``n_train_people`` (24) body shapes for the ``"train"`` part and
``n_test_people`` (6) others for the ``"test"`` part (subject ids 1, 2,
... continue across parts); each person does every motion for
``frames_per_sequence`` (40) frames at 20 frames/s, with motion parameters
(place, arm-swing period and range, walking speed and path) drawn per
sequence: 3840 training and 960 test frames.

Radar processing: the packaged mm-Pose profile as it is (``n_loops`` can
lower its 128 loops to make the simulation cheaper), and the chain without
TI's peak grouping (which keeps one point per local maximum, a handful per
person). Everything else is the profile's, including static clutter
removal, so body parts at rest give no points.

Generated once: every sequence is written as a recording
(:mod:`pose.data.recorded`, with R-2 arrays) in a cache folder named by a
hash of the settings (``$FMCW_CACHE/sim-<hash>``, default
``~/.cache/fmcw``), with ``spec.json`` beside it; later loads read the
files (``--data sim:FOLDER`` reads such a folder with its own settings).
The key covers the settings and a digest of the code that makes the data
(:func:`code_digest`: the simulator, the chain and its kernels, the board
geometry, the packaged profile and this module), so a changed simulator or
chain gets a fresh folder instead of stale files.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from .recorded import load_recording, save_recording

__all__ = ["SIM_MOTIONS", "SimSpec", "sim_cache_dir", "generate_sim", "load_sim", "code_digest",
           "estimate_sim_seconds", "SIM_SECONDS_PER_RADAR_FRAME"]

#: The mm-Pose paper's four motions, as scene kinds of :func:`fmcw.simulate.scene.make_scene`.
SIM_MOTIONS = ("arms", "arm-left", "arm-right", "walk")


@dataclass(frozen=True)
class SimSpec:
    """What to simulate (every field enters the cache key)."""

    n_train_people: int = 24
    n_test_people: int = 6
    frames_per_sequence: int = 40
    n_loops: int = 128
    n_scatterers: int = 300
    clutter: bool = True
    peak_grouping: bool = False
    seed: int = 0
    motions: tuple = SIM_MOTIONS
    version: int = 1
    #: ``(x, y)`` metres: every person swings their arms at, or walks round,
    #: this one place (as subjects of a lab recording stand on a mark), instead
    #: of a place drawn per sequence. None (default): drawn.
    fixed_place_m: tuple | None = None

    def __post_init__(self):
        if self.fixed_place_m is not None:
            place = tuple(float(v) for v in self.fixed_place_m)
            if len(place) != 2 or not all(np.isfinite(place)) or place[1] <= 0.5:
                raise DatasetError(f"fixed_place_m = {self.fixed_place_m!r} must be (x, y) metres with y > 0.5")
            object.__setattr__(self, "fixed_place_m", place)

    def key(self) -> str:
        """12 hex digits of the settings and the :func:`code_digest`."""
        text = json.dumps(asdict(self), sort_keys=True) + code_digest()
        return hashlib.sha256(text.encode()).hexdigest()[:12]

    def sequences(self):
        """(part, subject id, motion) of every sequence."""
        out = []
        for p in range(self.n_train_people + self.n_test_people):
            part = "train" if p < self.n_train_people else "test"
            for m in self.motions:
                out.append((part, p + 1, m))
        return out


def _code_files() -> list:
    import fmcw

    root = Path(fmcw.__file__).parent
    files = sorted((root / "simulate").glob("*.py")) + sorted((root / "dsp").glob("*.py"))
    files += [root / "chain.py", root / "boards.py", root / "pointcloud.py", root / "profiles" / "mmpose_awr1642.cfg",
              Path(__file__)]
    return files


def code_digest() -> str:
    """SHA-256 (hex) of the source files that turn a :class:`SimSpec` into data."""
    h = hashlib.sha256()
    for f in _code_files():
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _file_name(part, subject, motion):
    return f"{part}_s{subject}_{motion}.npz"


def sim_cache_dir(spec: SimSpec | None = None, root=None) -> Path:
    """The cache folder of ``spec`` under ``root`` (default :func:`fmcw.datasets.cache_root`)."""
    spec = spec or SimSpec()
    if root is None:
        from fmcw.datasets import cache_root

        root = cache_root()
    return Path(root) / f"sim-{spec.key()}"


def _simulate_sequence(spec: SimSpec, subject: int, motion: str, cfg):
    from fmcw.chain import Chain
    from fmcw.simulate.human import BodyShape, Person, random_person
    from fmcw.simulate.scene import Scene, SceneSimulator, paper_radars, room_clutter

    body_rng = np.random.default_rng([spec.seed, subject])
    shape = BodyShape.random(body_rng)
    seq_ss = np.random.SeedSequence([spec.seed, subject, SIM_MOTIONS.index(motion) if motion in SIM_MOTIONS else 99])
    s_motion, s_surface, s_clutter, s_noise = seq_ss.spawn(4)
    place = {} if spec.fixed_place_m is None else \
        {("centre_m" if motion == "walk" else "position_m"): tuple(spec.fixed_place_m)}
    drawn = random_person(motion, seed=np.random.default_rng(s_motion), n_scatterers=spec.n_scatterers, **place)
    person = Person(drawn.motion, shape, n_scatterers=spec.n_scatterers, seed=np.random.default_rng(s_surface),
                    name=f"s{subject}")
    clutter = room_clutter(np.random.default_rng(s_clutter)) if spec.clutter else None
    scene = Scene(paper_radars(), [person], clutter, None, name=f"{motion}-s{subject}")
    sim = SceneSimulator(scene, cfg, seed=int(s_noise.generate_state(1)[0]))
    chains = {r.name: Chain(cfg, r.board, mounting=r.mounting, peak_grouping=spec.peak_grouping)
              for r in scene.radars}
    r1, r2, joints, stamps = [], [], [], []
    for k in range(spec.frames_per_sequence):
        t = sim.frame_start_s(k)
        adc = sim.frame(k)
        r1.append(chains["R-1"](adc["R-1"], frame=k, timestamp_s=t))
        r2.append(chains["R-2"](adc["R-2"], frame=k, timestamp_s=t))
        joints.append(sim.skeleton(k)[0])
        stamps.append(t)
    return r1, r2, np.array(joints, np.float32), np.array(stamps)


#: Seconds to simulate and process one frame of one radar with the default settings (128 loops, 300 body
#: scatterers, room clutter), measured on a busy 2-core machine: an "arms" sequence of 40 frames took 3.0 s and a
#: "walk" sequence 1.6 s for both radars.
SIM_SECONDS_PER_RADAR_FRAME = 0.03


def estimate_sim_seconds(spec: SimSpec, n_sequences: int) -> float:
    """Rough time to simulate ``n_sequences`` of ``spec`` on two cores (linear in loops and scatterers)."""
    scale = (spec.n_loops / 128) * (0.3 + 0.7 * spec.n_scatterers / 300)
    return n_sequences * spec.frames_per_sequence * 2 * SIM_SECONDS_PER_RADAR_FRAME * scale


def _minutes(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.0f} min"


def generate_sim(folder=None, spec: SimSpec | None = None, *, progress: bool = True) -> Path:
    """Simulate every missing sequence of ``spec`` into ``folder`` (default :func:`sim_cache_dir`)."""
    from fmcw.config import RadarConfig

    spec = spec or SimSpec()
    folder = Path(folder) if folder is not None else sim_cache_dir(spec)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "spec.json").write_text(json.dumps(asdict(spec), indent=2))
    (folder / "code_digest.txt").write_text(code_digest() + "\n")
    cfg = RadarConfig.default().replace(n_loops=int(spec.n_loops))
    todo = [s for s in spec.sequences() if not (folder / _file_name(*s)).is_file()]
    if progress and todo:
        print(f"the simulated dataset: simulating {len(todo)} of {len(spec.sequences())} sequences once "
              f"({spec.frames_per_sequence} frames each, two radars), then cached in {folder}; about "
              f"{_minutes(estimate_sim_seconds(spec, len(todo)))} on two cores", file=sys.stderr, flush=True)
    t_start = time.monotonic()
    for i, (part, subject, motion) in enumerate(todo):
        if progress:
            left = "" if i == 0 else \
                f", about {_minutes((time.monotonic() - t_start) / i * (len(todo) - i))} left"
            print(f"simulating {part} subject {subject} {motion} ({i + 1}/{len(todo)}, "
                  f"{spec.frames_per_sequence} frames, two radars{left})", file=sys.stderr, flush=True)
        r1, r2, joints, stamps = _simulate_sequence(spec, subject, motion, cfg)
        final = folder / _file_name(part, subject, motion)
        tmp = folder / f".tmp_{final.name}"
        save_recording(tmp, r1, joints, stamps, clouds_r2=r2, subject=subject)
        os.replace(tmp, final)
    return folder


def load_sim(path=None, *, subjects=None, parts=None, regenerate: bool = False, progress: bool = True,
             **spec_fields):
    """The simulated dataset (generated on first use, then read from the cache).

    Parameters
    ----------
    path : path-like, optional
        Cache folder (default :func:`sim_cache_dir` of the spec).
    subjects : sequence of int, optional
    parts : sequence of {"train", "test"}, optional
        Default both.
    regenerate : bool
        Simulate again even when the files exist.
    **spec_fields
        Fields of :class:`SimSpec` (e.g. ``frames_per_sequence=60``).
    """
    if path is not None and not spec_fields and (Path(path) / "spec.json").is_file():
        try:  # a folder written by generate_sim: its own settings
            spec_fields = json.loads((Path(path) / "spec.json").read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}/spec.json is unreadable ({exc})") from exc
    try:
        spec = SimSpec(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in spec_fields.items()})
    except TypeError as exc:
        raise DatasetError(f"bad simulated-dataset settings: {exc}") from exc
    folder = Path(path) if path is not None else sim_cache_dir(spec)
    wanted_parts = ("train", "test") if parts is None else tuple(parts)
    unknown = [p for p in wanted_parts if p not in ("train", "test")]
    if unknown:
        raise DatasetError(f"simulated parts {unknown} are unknown; allowed: train, test")
    if regenerate and folder.is_dir():
        for f in folder.glob("*.npz"):
            f.unlink()
    if any(not (folder / _file_name(*s)).is_file() for s in spec.sequences()):
        generate_sim(folder, spec, progress=progress)
    stems = [Path(_file_name(*s)).stem for s in spec.sequences() if s[0] in wanted_parts]
    ds = load_recording(folder, subjects=subjects, parts=stems, tolerance_s=1e-3)
    ds.name = f"sim {','.join(wanted_parts)}"
    ds.meta = {"source": str(folder), "spec": asdict(spec), "parts": list(wanted_parts)}
    return ds
