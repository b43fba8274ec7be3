"""Scenes: people, static clutter and point targets seen by several radars.

World axes: x to the right and y along the boresight of the first radar
(R-1), z up, origin on the floor below the radars, metres. The paper's
set-up (:func:`paper_radars`) is R-1 at 1 m height looking along +y, and R-2
at the same place turned 90° about its boresight
(:meth:`fmcw.boards.Mounting.elevation_radar`), so that its azimuth axis is
vertical and its angle FFT measures elevation.

Frame timing: frame ``k`` starts at ``k · frame_period_s`` on the
simulation clock; people are posed at the centre of the frame's active
chirps (:meth:`SceneSimulator.pose_time_s`), and their scatterers move on
straight lines through that pose during the frame. Static clutter is
simulated once per radar (exactly) and added to every frame.

Examples
--------
>>> from fmcw.config import RadarConfig
>>> scene = make_scene("stand", seed=1, n_scatterers=120)
>>> sim = SceneSimulator(scene, RadarConfig.default(), seed=1)
>>> frames = sim.frame(0)
>>> sorted(frames), frames["R-1"].shape
(['R-1', 'R-2'], (128, 2, 4, 128, 2))
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..boards import Board, Mounting, get_board
from ..errors import ParameterError
from .human import N_JOINTS, BodyShape, Person, Walk, WalkStop, random_person
from .radar_equation import Frontend
from .scatterers import Scatterer, point_target
from .signal import MODES, _adc, _add_complex, _synthesize, frame_start_s, static_if_signal

__all__ = [
    "Radar",
    "Scene",
    "SceneSimulator",
    "SCENES",
    "paper_radars",
    "room_clutter",
    "room_boxes",
    "make_scene",
    "crowd_people",
    "CROWD_MAX_PEOPLE",
    "parse_point",
]

#: Scene names of :func:`make_scene` (and ``fmcw simulate --scene``).
SCENES = ("walk", "arm-left", "arm-right", "arms", "stand", "point", "crowd")

# The crowd's places, in the order people are added: (motion, its fields). The first three never come
# closer than about 0.8 m; the fourth and fifth walk parallel lines 0.6 m apart in opposite directions and
# pass each other at x = 0 at t = 2 s; the sixth and seventh fill the back of the room.
_CROWD = (
    (Walk, dict(speed_mps=0.8, path="ellipse", centre_m=(1.2, 4.2), radii_m=(0.5, 0.35))),
    (WalkStop, dict(speed_mps=0.8, start_m=(-2.6, 1.6), heading_deg=30.0, walk_s=1.2)),
    (Walk, dict(speed_mps=0.6, path="line", start_m=(2.3, 1.6), heading_deg=0.0)),
    (Walk, dict(speed_mps=0.9, path="line", start_m=(-1.8, 2.5), heading_deg=90.0)),
    (Walk, dict(speed_mps=0.9, path="line", start_m=(1.8, 3.1), heading_deg=270.0)),
    (Walk, dict(speed_mps=0.7, path="ellipse", centre_m=(-1.2, 4.3), radii_m=(0.45, 0.3))),
    (WalkStop, dict(speed_mps=0.6, start_m=(0.6, 4.6), heading_deg=200.0, walk_s=1.5)),
)
#: Most people of the crowd scene.
CROWD_MAX_PEOPLE = len(_CROWD)


def crowd_people(n_people: int, seed=None, n_scatterers: int = 500) -> list:
    """The people of the ``"crowd"`` scene: walking, stopping to stand, and two crossing.

    Person 1 walks round an ellipse at the back right; person 2 walks in
    from the left and stands still from t = 1.2 s; person 3 walks away from
    the radar on the right; persons 4 and 5 walk towards each other on
    lines 0.6 m apart (y = 2.5 and 3.1 m) and pass at x = 0 at t = 2 s;
    persons 6 and 7 circle and stop at the back. Body sizes and gait phases
    are drawn from ``seed``; the paths are fixed so that crossings happen
    when the scene says.

    Parameters
    ----------
    n_people : int
        1 to :data:`CROWD_MAX_PEOPLE`.
    seed : int or SeedSequence, optional
    n_scatterers : int
        Surface points of each person.
    """
    if not 1 <= int(n_people) <= CROWD_MAX_PEOPLE:
        raise ParameterError(f"n_people = {n_people!r} is outside the allowed range [1, {CROWD_MAX_PEOPLE}] "
                             "for the crowd scene")
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    people = []
    for i, s_i in enumerate(ss.spawn(int(n_people))):
        rng = np.random.default_rng(s_i)
        motion_cls, kw = _CROWD[i]
        motion = motion_cls(phase=float(rng.random()), arm_swing=float(rng.uniform(0.7, 1.3)), **kw)
        people.append(Person(motion, BodyShape.random(rng), n_scatterers=n_scatterers, seed=rng,
                             name=f"person-{i + 1}"))
    return people


@dataclass(frozen=True)
class Radar:
    """One radar of a scene: a board, where it sits, and its front end.

    Parameters
    ----------
    name : str
        Used for file and folder names (letters, digits, ``-`` and ``_``).
    mounting : Mounting
    board : Board or str
    frontend : Frontend
    """

    name: str
    mounting: Mounting = field(default_factory=Mounting)
    board: Board | str = "AWR1642BOOST"
    frontend: Frontend = field(default_factory=Frontend)

    def __post_init__(self):
        if not self.name or not all(c.isalnum() or c in "-_" for c in self.name):
            raise ParameterError(f"radar name = {self.name!r} must be letters, digits, '-' or '_'")
        if isinstance(self.board, str):
            object.__setattr__(self, "board", get_board(self.board))

    @property
    def position_m(self) -> np.ndarray:
        return np.asarray(self.mounting.position_m)

    def to_json_dict(self) -> dict:
        return {"name": self.name, "board": self.board.name, "mounting": self.mounting.to_json_dict(),
                "frontend": self.frontend.to_json_dict()}


def paper_radars(position_m=(0.0, 0.0, 1.0), board="AWR1642BOOST", frontend: Frontend | None = None,
                 seed=None) -> list:
    """The mm-Pose set-up: R-1 looking along +y, R-2 at the same place turned 90° (elevation).

    Parameters
    ----------
    position_m : (3,) float
        Where both boards sit (default 1 m above the floor at the origin).
    board : str or Board
    frontend : Frontend, optional
        Shared front end (default ideal). With ``seed`` given and no
        ``frontend``, each radar gets its own :meth:`Frontend.realistic`.
    """
    b = get_board(board) if isinstance(board, str) else board
    fes = []
    for i in range(2):
        if frontend is not None:
            fes.append(frontend)
        elif seed is not None:
            fes.append(Frontend.realistic(b.n_tx, b.n_rx, seed=np.random.SeedSequence([int(seed), 7, i])))
        else:
            fes.append(Frontend())
    return [Radar("R-1", Mounting(position_m=position_m), b, fes[0]),
            Radar("R-2", Mounting.elevation_radar(position_m), b, fes[1])]


#: The simulated room (:func:`room_clutter`'s walls; :func:`room_boxes`): width across x, depth along y, height (m).
ROOM_WIDTH_M, ROOM_DEPTH_M, ROOM_HEIGHT_M = 5.0, 5.0, 2.5


def room_boxes(width_m: float = ROOM_WIDTH_M, depth_m: float = ROOM_DEPTH_M, height_m: float = ROOM_HEIGHT_M) -> dict:
    """The group tracker's boxes of the simulated room, as ``fmcw simulate`` writes them into ``scene.json``.

    The boundary box is the room itself: across between the side walls (x =
    ±width/2), from 0.2 m in front of the radars to the back wall (y =
    depth), from 0.2 m below the floor to 0.2 m above the ceiling (elevation
    noise); points outside it are outside the scene. The static box, where a
    person standing or sitting still keeps their track, is the room 0.3 m in
    from its walls. Keys and layout as :class:`fmcw.tracking.TrackerParams`
    (``[x0, x1, y0, y1, z0, z1]``, world metres).

    Examples
    --------
    >>> room_boxes()["boundary_boxes"]
    [[-2.5, 2.5, 0.2, 5.0, -0.2, 2.7]]
    """
    w, d, h = float(width_m) / 2, float(depth_m), float(height_m)
    return {"boundary_boxes": [[-w, w, 0.2, d, -0.2, h + 0.2]],
            "static_boxes": [[-w + 0.3, w - 0.3, 0.5, d - 0.3, 0.0, h]]}


def room_clutter(seed=None, width_m: float = ROOM_WIDTH_M, depth_m: float = ROOM_DEPTH_M,
                 height_m: float = ROOM_HEIGHT_M, spacing_m: float = 0.8, wall_rcs_dbsm: float = -5.0,
                 furniture: bool = True) -> Scatterer:
    """Static clutter of a room: back and side walls as jittered point grids, and furniture clusters.

    Parameters
    ----------
    seed : int or Generator, optional
    width_m, depth_m, height_m : float
        Side walls at x = ±width/2 from y = 1 m to the back wall at y = depth.
    spacing_m : float
        Grid spacing of the wall points.
    wall_rcs_dbsm : float
        Mean RCS of one wall point (spread ±5 dB).
    furniture : bool
        Add a table at (1.4, 2.0) and a cabinet at (-1.8, 3.8).

    Returns
    -------
    Scatterer
        Static points (zero velocity), world frame.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    if not (0.2 <= spacing_m <= 5.0):
        raise ParameterError(f"spacing_m = {spacing_m!r} is outside the allowed range [0.2, 5]")
    pts = []
    xs = np.arange(-width_m / 2 + spacing_m / 2, width_m / 2, spacing_m)
    zs = np.arange(spacing_m / 2, height_m, spacing_m)
    ys = np.arange(1.0 + spacing_m / 2, depth_m, spacing_m)
    gx, gz = np.meshgrid(xs, zs)
    pts.append(np.stack([gx.ravel(), np.full(gx.size, depth_m), gz.ravel()], -1))
    for side in (-1.0, 1.0):
        gy, gz2 = np.meshgrid(ys, zs)
        pts.append(np.stack([np.full(gy.size, side * width_m / 2), gy.ravel(), gz2.ravel()], -1))
    walls = np.concatenate(pts)
    walls += rng.uniform(-0.15, 0.15, walls.shape) * spacing_m
    rcs = [wall_rcs_dbsm + rng.uniform(-5.0, 5.0, walls.shape[0])]
    allp = [walls]
    if furniture:
        for centre, size, n in (((1.4, 2.0, 0.75), (0.6, 0.4, 0.05), 8), ((-1.8, 3.8, 0.9), (0.4, 0.3, 0.9), 8)):
            allp.append(np.asarray(centre) + rng.uniform(-1.0, 1.0, (n, 3)) * np.asarray(size) / 2)
            rcs.append(-10.0 + rng.uniform(-5.0, 5.0, n))
    p = np.concatenate(allp)
    return Scatterer(p, np.zeros_like(p), np.concatenate(rcs), 0.0)


def parse_point(text: str, mounting: Mounting | None = None) -> Scatterer:
    """``"R_M,V_MPS,AZ_DEG[,EL_DEG,RCS_DBSM]"`` -> a point target (from ``mounting``'s radar).

    Examples
    --------
    >>> p = parse_point("2.0,0.5,10")
    >>> round(float(np.linalg.norm(p.position_m)), 6), p.rcs_dbsm.tolist()
    (2.0, [10.0])
    """
    parts = [s.strip() for s in str(text).split(",")]
    if len(parts) not in (3, 4, 5):
        raise ParameterError(f"point = {text!r} must be R_M,V_MPS,AZ_DEG[,EL_DEG[,RCS_DBSM]]")
    try:
        vals = [float(s) for s in parts]
    except ValueError:
        raise ParameterError(f"point = {text!r} must be numbers: R_M,V_MPS,AZ_DEG[,EL_DEG[,RCS_DBSM]]") from None
    r, v, az = vals[:3]
    el = vals[3] if len(vals) > 3 else 0.0
    rcs = vals[4] if len(vals) > 4 else 10.0
    if not (-90.0 <= az <= 90.0) or not (-90.0 <= el <= 90.0):
        raise ParameterError(f"point = {text!r}: angles must lie in [-90, 90] degrees")
    return point_target(r, v, az, el, rcs, mounting=mounting)


@dataclass
class Scene:
    """People, static clutter and moving point targets, and the radars that see them.

    Parameters
    ----------
    radars : list of Radar
    people : list of Person
    clutter : Scatterer, optional
        Static points (their velocity must be zero: they are simulated once).
    points : Scatterer, optional
        Point targets on straight lines (simulated every frame).
    name : str
    """

    radars: list
    people: list = field(default_factory=list)
    clutter: Scatterer | None = None
    points: Scatterer | None = None
    name: str = "custom"

    def __post_init__(self):
        if not self.radars:
            raise ParameterError("radars is empty; a scene needs at least one radar")
        names = [r.name for r in self.radars]
        if len(set(names)) != len(names):
            raise ParameterError(f"radar names {names} are not unique")
        if self.clutter is not None and len(self.clutter) and np.any(self.clutter.velocity_mps != 0):
            raise ParameterError("clutter must be static (zero velocity); put moving points in points")

    def scatterers(self, t_s: float, radar: Radar) -> Scatterer:
        """Moving scatterers (people posed at ``t_s``, point targets) as ``radar`` sees them."""
        parts = [p.scatterers(t_s, radar.position_m) for p in self.people]
        if self.points is not None:
            parts.append(self.points)
        return Scatterer.concatenate(parts)

    def skeletons(self, t_s) -> np.ndarray:
        """Joints of every person, float64 ``(n_people, n_t, 25, 3)``."""
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        if not self.people:
            return np.zeros((0, t.shape[0], N_JOINTS, 3))
        return np.stack([p.joints(t) for p in self.people])

    def to_json_dict(self) -> dict:
        return {
            "name": self.name,
            "world_axes": "x right and y along the boresight of the first radar, z up, origin on the floor, metres",
            "radars": [r.to_json_dict() for r in self.radars],
            "people": [p.to_json_dict() for p in self.people],
            "clutter": None if self.clutter is None else self.clutter.to_json_dict(max_points=1000),
            "points": None if self.points is None else self.points.to_json_dict(max_points=1000),
        }


def make_scene(kind: str, seed=None, *, clutter: bool = True, points=(), n_scatterers: int = 500,
               radars=None, realistic_frontend: bool = False, n_people: int = 1) -> Scene:
    """One of the CLI's scenes with the paper's two radars.

    Parameters
    ----------
    kind : {"walk", "arm-left", "arm-right", "arms", "stand", "point", "crowd"}
        A person walking round an ellipse in front of the radars, swinging
        the left, right or both arms, standing, or no person (point targets
        only; a 2 m, 0 m/s, 0° target when ``points`` is empty); or a crowd
        of ``n_people`` walking, stopping and crossing (:func:`crowd_people`).
    seed : int, optional
        Body size, motion, surface points and clutter.
    clutter : bool
        Add :func:`room_clutter`.
    points : sequence of str or Scatterer
        Extra point targets (``"R,V,AZ[,EL,RCS]"`` relative to the first radar).
    n_scatterers : int
        Surface points of the person.
    radars : list of Radar, optional
        Default :func:`paper_radars`.
    realistic_frontend : bool
        Give the default radars drawn channel errors, IQ imbalance, DC
        offsets and leakage (seeded).
    n_people : int
        People doing ``kind`` side by side, 1.3 m apart across the room
        (ignored for ``"point"``); for ``"crowd"`` the people of
        :func:`crowd_people` (1 to :data:`CROWD_MAX_PEOPLE`).
    """
    if kind not in SCENES:
        raise ParameterError(f"scene = {kind!r} is not one of {SCENES}")
    if seed is not None and int(seed) < 0:
        raise ParameterError(f"seed = {seed!r} is outside the allowed range [0, inf)")
    ss = np.random.SeedSequence(None if seed is None else int(seed))
    s_person, s_clutter, s_front = ss.spawn(3)
    if radars is None:
        radars = paper_radars(seed=int(s_front.generate_state(1)[0]) if realistic_frontend else None)
    if kind != "crowd" and not 1 <= int(n_people) <= 4:
        raise ParameterError(f"n_people = {n_people!r} is outside the allowed range [1, 4]")
    people = []
    if kind == "crowd":
        people = crowd_people(n_people, s_person, n_scatterers)
    elif kind != "point":
        for i, s_i in enumerate(s_person.spawn(int(n_people))):
            rng = np.random.default_rng(s_i)
            x = 1.3 * (i - 0.5 * (int(n_people) - 1)) + float(rng.normal(0.0, 0.1))
            y = float(rng.uniform(2.7, 3.3))
            where = {"centre_m": (x, y)} if kind == "walk" else {"position_m": (x, y)}
            if kind == "walk" and n_people > 1:
                where["radii_m"] = (0.5, 0.8)
            people.append(random_person(kind, seed=rng, n_scatterers=n_scatterers, name=f"person-{i + 1}",
                                        **where))
    pts = [p if isinstance(p, Scatterer) else parse_point(p, radars[0].mounting) for p in points]
    if kind == "point" and not pts:
        pts = [point_target(2.0, 0.0, 0.0, 0.0, 10.0, mounting=radars[0].mounting)]
    return Scene(list(radars), people, room_clutter(np.random.default_rng(s_clutter)) if clutter else None,
                 Scatterer.concatenate(pts) if pts else None, name=kind)


class SceneSimulator:
    """Frames of every radar of a scene, one frame index at a time.

    Parameters
    ----------
    scene : Scene
    cfg : RadarConfig
        The profile every radar runs.
    mode : {"fast", "exact"}
    seed : int, optional
        Noise seed; radar ``i`` frame ``k`` draws from ``default_rng([seed, i, k])``.
    noise : bool
    loops_per_block, fast_order : int
        Fast-mode knobs (see :func:`fmcw.simulate.if_signal`).
    """

    def __init__(self, scene: Scene, cfg, mode: str = "fast", seed=None, noise: bool = True,
                 loops_per_block: int = 16, fast_order: int = 1):
        if mode not in MODES:
            raise ParameterError(f"mode = {mode!r} is not one of {MODES}")
        self.scene = scene
        self.cfg = cfg
        self.mode = mode
        self.seed = None if seed is None else int(seed)
        if self.seed is not None and self.seed < 0:
            raise ParameterError(f"seed = {seed!r} is outside the allowed range [0, inf)")
        self._entropy = np.random.SeedSequence(self.seed).entropy
        self.noise = bool(noise)
        self.loops_per_block = int(loops_per_block)
        self.fast_order = int(fast_order)
        self._static = {}
        for radar in scene.radars:
            if scene.clutter is not None and len(scene.clutter):
                # static points: identical on every chirp of every frame; simulate once, exactly
                self._static[radar.name] = static_if_signal(cfg, scene.clutter, radar.board, radar.mounting,
                                                            radar.frontend.with_(leakage_dbfs=None))

    def frame_start_s(self, k: int) -> float:
        return frame_start_s(self.cfg, k)

    def pose_time_s(self, k: int) -> float:
        """Time at which people are posed for frame ``k``: the centre of its active chirps."""
        return self.frame_start_s(k) + 0.5 * float(self.cfg.tdm.active_frame_time_s)

    def frame(self, k: int) -> dict:
        """int16 ADC frame ``k`` of every radar, ``{radar name: frame}``."""
        out = {}
        t_pose = self.pose_time_s(k)
        # Scene.scatterers depends on the radar's position only: radars at one place (the paper's R-1 and
        # R-2) share the posed body
        by_place = {} if type(self.scene).scatterers is Scene.scatterers else None
        for i, radar in enumerate(self.scene.radars):
            place = tuple(float(v) for v in radar.position_m)
            scat = None if by_place is None else by_place.get(place)
            if scat is None:
                scat = self.scene.scatterers(t_pose, radar)
                if by_place is not None:
                    by_place[place] = scat
            parts, geom = _synthesize(self.cfg, scat, radar.board, radar.mounting, k, self.mode, radar.frontend,
                                      self.loops_per_block, self.fast_order)
            static = self._static.get(radar.name)
            if static is not None:
                parts = _add_complex(parts, static)
            rng = np.random.default_rng([self._entropy, i, int(k)])
            out[radar.name] = _adc(parts, self.cfg, radar.frontend, self.noise, rng, geom.rx_index)
        return out

    def skeleton(self, k: int) -> np.ndarray:
        """Joints of every person for frame ``k``, ``(n_people, 25, 3)``."""
        return self.scene.skeletons([self.pose_time_s(k)])[:, 0]
