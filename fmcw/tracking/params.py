"""The parameters of the group tracker: one frozen dataclass, with TI's names.

Every field of :class:`TrackerParams` says which parameter of TI's group
tracker (GTRACK, as its user guide and the People Counting / 3D People
Tracking demo documents name the CLI commands ``boundaryBox``, ``staticBoundaryBox``,
``gatingParam``, ``allocationParam``, ``stateParam``, ``maxAcceleration`` and
``trackingCfg``) it plays the part of. Units are SI, and times are frame
counts where TI's are, so that a TI tuning carries over.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

from ..errors import ParameterError

__all__ = ["TrackerParams", "STATE_MODELS", "MAX_BOXES", "parse_box", "scene_boxes_from_json"]

#: State models: (dimensions of position, constant acceleration?). TI's ``stateVectorType``
#: GTRACK_STATE_VECTORS_2DV, 2DA, 3DV, 3DA.
STATE_MODELS = {"cv2d": (2, False), "ca2d": (2, True), "cv3d": (3, False), "ca3d": (3, True)}

#: Most boundary boxes, and most static boxes, of one scene (every point is tested against each box).
MAX_BOXES = 8

#: The keys of a scene's boxes (``--scene-boxes FILE.json``, ``scene.json``'s ``tracking_boxes``).
BOX_KEYS = ("boundary_boxes", "static_boxes")


def scene_boxes_from_json(doc, where: str) -> dict:
    """``{"boundary_boxes": (...), "static_boxes": (...)}`` (6-tuples, only the keys given) of a JSON object.

    ``doc`` is untrusted (a file's): an object with one or both of
    :data:`BOX_KEYS`, each a list of at most :data:`MAX_BOXES` boxes
    ``[x0, x1, y0, y1, z0, z1]`` of finite numbers (metres) with each min <
    max; anything else is a :class:`ParameterError` naming ``where``.

    Examples
    --------
    >>> scene_boxes_from_json({"boundary_boxes": [[-2, 2, 0.2, 5, 0, 2.5]]}, "boxes.json")
    {'boundary_boxes': ((-2.0, 2.0, 0.2, 5.0, 0.0, 2.5),)}
    """
    from ..untrusted import excerpt

    if not isinstance(doc, dict) or not doc:
        raise ParameterError(f"{where}: expected an object with {' and/or '.join(BOX_KEYS)}, got {excerpt(doc)}")
    unknown = sorted(set(doc) - set(BOX_KEYS))
    if unknown:
        raise ParameterError(f"{where}: unknown key(s) {unknown}; the keys are {list(BOX_KEYS)}")
    out = {}
    for key, boxes in doc.items():
        if not isinstance(boxes, list) or (key == "boundary_boxes" and not boxes) or len(boxes) > MAX_BOXES:
            least = 1 if key == "boundary_boxes" else 0
            raise ParameterError(f"{where}: {key} = {excerpt(boxes)} must be a list of {least} to {MAX_BOXES} boxes "
                                 "[x0, x1, y0, y1, z0, z1]")
        checked = []
        for k, box in enumerate(boxes):
            if (not isinstance(box, list) or len(box) != 6
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                               for v in box)):
                raise ParameterError(f"{where}: {key}[{k}] = {excerpt(box)} must be six finite numbers "
                                     "[x0, x1, y0, y1, z0, z1] in metres")
            checked.append(_check_box(box, f"{where}: {key}[{k}]"))
        out[key] = tuple(checked)
    return out




def parse_box(text: str) -> tuple:
    """``"X0,X1,Y0,Y1,Z0,Z1"`` (metres) -> a 6-tuple box; :class:`ParameterError` otherwise.

    Examples
    --------
    >>> parse_box("-3,3,0.5,6,0,2.5")
    (-3.0, 3.0, 0.5, 6.0, 0.0, 2.5)
    """
    try:
        box = tuple(float(v) for v in str(text).split(","))
    except ValueError:
        box = ()
    if len(box) != 6 or not all(math.isfinite(v) for v in box):
        raise ParameterError(f"box = {text!r} must be six finite numbers X0,X1,Y0,Y1,Z0,Z1 in metres")
    return _check_box(box, "box")


def _check_box(box, name):
    box = tuple(float(v) for v in box)
    if len(box) != 6 or box[0] >= box[1] or box[2] >= box[3] or box[4] >= box[5]:
        raise ParameterError(f"{name} = {box!r} must be X0 < X1, Y0 < Y1, Z0 < Z1 (metres)")
    return box


@dataclass(frozen=True)
class TrackerParams:
    """Parameters of :class:`fmcw.tracking.GroupTracker` (TI's GTRACK names in brackets).

    Parameters
    ----------
    state_model : {"cv2d", "ca2d", "cv3d", "ca3d"}
        Constant velocity or constant acceleration, in the floor plane or in
        3-D [``stateVectorType``: 2DV, 2DA, 3DV, 3DA]. 2-D models suit a
        board with azimuth only (AWR1642: z is not measured).
    max_tracks : int
        Most tracks alive at once, at most 250 [``maxNumTracks``].
    max_points : int
        Most points taken from one frame (the strongest are kept) [``maxNumPoints``].
    frame_period_s : float
        Time between frames [``deltaT``]; ``fmcw track`` takes it from the profile.
    max_acceleration_mps2 : (3,) float
        Process noise: the acceleration a person may have along x, y, z
        [``maxAcceleration``].
    range_std_m, azimuth_std_rad, elevation_std_rad, doppler_std_mps : float
        Measurement noise of one point, in the measurement space of the EKF
        (range, azimuth, elevation, radial velocity).
    width_std_m, depth_std_m, height_std_m, doppler_spread_std_mps : float
        The expected spread of one person's points, the starting group
        dispersion [``variationParams``: widthStd, depthStd, heightStd, dopplerStd].
    dispersion_forgetting : float
        Weight of one frame's measured spread in the running group dispersion (0: fixed).
    gating_gain : float
        A point gates into a track when its Mahalanobis distance to the
        predicted centroid, over the group's spread, is within this many
        standard deviations [``gatingParam``: gain].
    gating_limits : (4,) float
        Width (x), depth (y), height (z) in metres and radial velocity in m/s of the
        box round the predicted centroid that a point must also lie in; 0 = no limit
        [``gatingParam``: limits width, depth, height, vel].
    allocation_snr_db : float
        Least total SNR of a set of points to allocate a track from,
        ``10·log10(Σ 10^(snr/10))`` [``allocationParam``: snrThre].
    allocation_velocity_mps : float
        Least |mean radial velocity| of the set [``allocationParam``: velocityThre].
    allocation_min_points : int
        Least points in the set [``allocationParam``: pointsThre].
    allocation_max_distance_m : float
        Largest distance of a point from the set's seed [``allocationParam``: maxDistanceThre].
    allocation_max_velocity_delta_mps : float
        Largest radial-velocity difference from the seed [``allocationParam``: maxVelThre].
    allocation_min_separation_m : float
        Least floor distance from a new track's centroid to every live track
        (not one of TI's parameters: it keeps a second track from growing on
        one person's points that fell outside its gate).
    static_velocity_mps : float
        Points with |radial velocity| below this are static: they update and
        keep alive a track they gate into, and never allocate one.
    min_snr_db : float
        Points weaker than this are left out (point id 253, too weak).
    det_to_active_frames : int
        Frames with points that make a detected track active [``stateParam``: det2actThre].
    det_to_free_frames : int
        Frames without points that free a detected track [``stateParam``: det2freeThre].
    active_to_free_frames : int
        Frames without points that free an active track outside every static
        box [``stateParam``: active2freeThre].
    static_to_free_frames : int
        Frames that free an active track inside a static box with no points,
        or anywhere with only static points [``stateParam``: static2freeThre].
    exit_to_free_frames : int
        Frames without points that free a track outside the boundary boxes
        [``stateParam``: exit2freeThre].
    miss_velocity_decay : float
        Factor on a track's velocity (and acceleration) per frame without
        points, so that a person who stops is not carried away by the model.
    boundary_boxes : tuple of (6,) tuples
        ``(x0, x1, y0, y1, z0, z1)`` world metres: points outside every box
        are outside the scene (point id 254) [``sceneryParam``: boundaryBox].
    static_boxes : tuple of (6,) tuples
        Where a person may sit or stand still: tracks there live
        ``static_to_free_frames`` without points [``sceneryParam``: staticBoundaryBox].
        Empty: the boundary boxes.
    """

    state_model: str = "cv2d"
    max_tracks: int = 20
    max_points: int = 1000
    frame_period_s: float = 0.05
    max_acceleration_mps2: tuple = (3.0, 3.0, 1.0)
    range_std_m: float = 0.05
    azimuth_std_rad: float = 0.03
    elevation_std_rad: float = 0.05
    doppler_std_mps: float = 0.1
    width_std_m: float = 0.15
    depth_std_m: float = 0.12
    height_std_m: float = 0.4
    doppler_spread_std_mps: float = 1.0
    dispersion_forgetting: float = 0.1
    gating_gain: float = 4.0
    gating_limits: tuple = (1.2, 1.2, 2.0, 0.0)
    allocation_snr_db: float = 30.0
    allocation_velocity_mps: float = 0.1
    allocation_min_points: int = 3
    allocation_max_distance_m: float = 0.6
    allocation_max_velocity_delta_mps: float = 2.0
    allocation_min_separation_m: float = 0.6
    static_velocity_mps: float = 0.05
    min_snr_db: float = 0.0
    det_to_active_frames: int = 3
    det_to_free_frames: int = 3
    active_to_free_frames: int = 20
    static_to_free_frames: int = 600
    exit_to_free_frames: int = 5
    miss_velocity_decay: float = 0.5
    boundary_boxes: tuple = field(default=((-6.0, 6.0, 0.2, 10.0, -1.0, 3.0),))
    static_boxes: tuple = ()

    def __post_init__(self):
        if self.state_model not in STATE_MODELS:
            raise ParameterError(f"state_model = {self.state_model!r} is not one of {tuple(STATE_MODELS)}")
        ints = {"max_tracks": (1, 250), "max_points": (1, 100000), "allocation_min_points": (1, 10000),
                "det_to_active_frames": (1, 10**6), "det_to_free_frames": (1, 10**6),
                "active_to_free_frames": (1, 10**6), "static_to_free_frames": (1, 10**7),
                "exit_to_free_frames": (1, 10**6)}
        for name, (lo, hi) in ints.items():
            v = getattr(self, name)
            if int(v) != v or not lo <= int(v) <= hi:
                raise ParameterError(f"{name} = {v!r} is outside the allowed range [{lo}, {hi}] (an integer)")
            object.__setattr__(self, name, int(v))
        positive = ("frame_period_s", "range_std_m", "azimuth_std_rad", "elevation_std_rad", "doppler_std_mps",
                    "width_std_m", "depth_std_m", "height_std_m", "doppler_spread_std_mps", "gating_gain",
                    "allocation_max_distance_m", "allocation_max_velocity_delta_mps")
        for name in positive:
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} = {getattr(self, name)!r} is outside the allowed range (0, inf)")
            object.__setattr__(self, name, v)
        for name in ("allocation_snr_db", "allocation_velocity_mps", "static_velocity_mps", "min_snr_db",
                     "allocation_min_separation_m"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ParameterError(f"{name} = {getattr(self, name)!r} must be finite")
            object.__setattr__(self, name, v)
        for name in ("dispersion_forgetting", "miss_velocity_decay"):
            v = float(getattr(self, name))
            if not 0.0 <= v <= 1.0:
                raise ParameterError(f"{name} = {v!r} is outside the allowed range [0, 1]")
            object.__setattr__(self, name, v)
        acc = tuple(float(v) for v in self.max_acceleration_mps2)
        if len(acc) != 3 or not all(math.isfinite(v) and v > 0 for v in acc):
            raise ParameterError(f"max_acceleration_mps2 = {self.max_acceleration_mps2!r} must be three positive "
                                 "numbers (x, y, z)")
        object.__setattr__(self, "max_acceleration_mps2", acc)
        lim = tuple(float(v) for v in self.gating_limits)
        if len(lim) != 4 or not all(math.isfinite(v) and v >= 0 for v in lim):
            raise ParameterError(f"gating_limits = {self.gating_limits!r} must be four numbers >= 0 "
                                 "(width, depth, height in m, velocity in m/s; 0 = no limit)")
        object.__setattr__(self, "gating_limits", lim)
        if not self.boundary_boxes:
            raise ParameterError("boundary_boxes is empty; give at least one box (X0,X1,Y0,Y1,Z0,Z1)")
        for name in BOX_KEYS:
            if len(getattr(self, name)) > MAX_BOXES:
                raise ParameterError(f"{name}: {len(getattr(self, name))} boxes; at most {MAX_BOXES}")
        object.__setattr__(self, "boundary_boxes",
                           tuple(_check_box(b, "boundary box") for b in self.boundary_boxes))
        object.__setattr__(self, "static_boxes", tuple(_check_box(b, "static box") for b in self.static_boxes))

    @property
    def n_dims(self) -> int:
        """Dimensions of position: 2 (floor plane) or 3."""
        return STATE_MODELS[self.state_model][0]

    @property
    def constant_acceleration(self) -> bool:
        return STATE_MODELS[self.state_model][1]

    @property
    def n_state(self) -> int:
        """Length of the state vector: position, velocity (and acceleration) per dimension."""
        return self.n_dims * (3 if self.constant_acceleration else 2)

    def replace(self, **changes) -> "TrackerParams":
        return replace(self, **changes)

    def to_json_dict(self) -> dict:
        d = asdict(self)
        d["boundary_boxes"] = [list(b) for b in self.boundary_boxes]
        d["static_boxes"] = [list(b) for b in self.static_boxes]
        return d

    @classmethod
    def from_json_dict(cls, d: dict) -> "TrackerParams":
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ParameterError(f"unknown tracker parameters {sorted(unknown)}")
        kw = dict(d)
        for key in ("boundary_boxes", "static_boxes"):
            if key in kw:
                kw[key] = tuple(tuple(b) for b in kw[key])
        return cls(**kw)
