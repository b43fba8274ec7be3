"""A person for the radar: a moving Kinect V2 skeleton with a scattering body surface.

Skeleton
--------
25 joints in Kinect V2 ``JointType`` order (:data:`JOINT_NAMES`: 0
SpineBase ... 24 ThumbRight), world metres in the toolkit's axes (x right,
y away from the radar, z up; floor at z = 0). Segment lengths are fractions
of the standing height after the anthropometric tables of Drillis and
Contini (as given in Winter, *Biomechanics and Motor Control of Human
Movement*): thigh 0.245 H, shank 0.246 H, upper arm 0.186 H, forearm
0.146 H, hand 0.108 H, shoulder height 0.818 H.

Kinematics: a body frame (forward, left, up) on the path, a pelvis and a
thorax turned about it, and hinge/ball joints for hips, knees, ankles,
shoulders and elbows; every joint lies at a fixed distance from its parent,
so bone lengths are constant.

Motions
-------
:class:`Walk`
    The walking model of Boulic, Magnenat-Thalmann and Thalmann ("A global
    human walking model with real-time kinematic personification", The
    Visual Computer 6, 1990) at its first level: with the relative velocity
    ``RV = V / H_t`` (``H_t`` the hip-joint height), the relative cycle
    length is ``RL = 1.346 √RV`` and the cycle lasts ``RL / RV`` seconds;
    support lasts ``0.752 D_c − 0.143`` s. The second level (body
    translations and joint angles over the normalised cycle) follows the
    same parametric shapes: lateral sway ``a_l sin 2π(t − 0.1)``,
    forward/backward oscillation at twice the cycle rate, pelvis list,
    tilt and torsion and counter-rotating thorax with amplitudes growing
    with RV; hip, knee and ankle flexion curves are smooth periodic fits to
    normal gait (hip excursion set by the stride length); the vertical
    motion comes from keeping the lower foot on the floor. Arms swing
    opposite to the legs. The path is a straight line or an ellipse (which
    moves the person in range and in azimuth), walked at constant speed.
:class:`ArmSwing`
    Standing, one arm (``"left"``, ``"right"``) or both swinging forward
    and back at the shoulder; the other joints stay still.
:class:`Stand`
    Standing, with an optional slow postural sway of a few millimetres.

Body surface
------------
Each segment (head, neck, chest, abdomen, pelvis, upper arms, forearms,
hands, thighs, shanks, feet) is an ellipsoid moving with its bone. Surface
points are drawn once per person (seeded, uniform in area) and move
rigidly with their segment, so the radar sees a spread, speckled body whose
scatterers keep their identity from frame to frame. Seen from a radar at
direction ``u`` (segment coordinates), a segment's RCS is that of the
ellipsoid in the optical limit,

    σ(u) = π a² b² c² / (a² u_x² + b² u_y² + c² u_z²)²,

times the skin's power reflectivity; it is shared among the segment's
points that face the radar in proportion to ``area · (n·u)²``. Points that
face away get no RCS (self-shadowing of a segment; one segment hiding
another is not modelled).
"""

from __future__ import annotations

import functools
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import ParameterError
from ..skeleton import BONES, JOINT_NAMES, N_JOINTS
from .scatterers import Scatterer

__all__ = [
    "JOINT_NAMES",
    "N_JOINTS",
    "BONES",
    "ARM_JOINTS",
    "BodyShape",
    "Walk",
    "ArmSwing",
    "Stand",
    "WalkStop",
    "Person",
    "walking_cycle",
    "random_person",
    "MOTIONS",
]

#: Joints that belong to each arm (shoulder to thumb).
ARM_JOINTS = {"left": (4, 5, 6, 7, 21, 22), "right": (8, 9, 10, 11, 23, 24)}

_DEG = math.pi / 180.0


# ---------------------------------------------------------------- body size


@dataclass(frozen=True)
class BodyShape:
    """Size of a person.

    Parameters
    ----------
    height_m : float
        Standing height (floor to the top of the head), 1.0 to 2.3 m.
    girth : float
        Scale of all segment radii (0.6 to 1.6).
    limb_scale : float
        Scale of limb lengths relative to the standard proportions (0.9 to 1.1).
    """

    height_m: float = 1.75
    girth: float = 1.0
    limb_scale: float = 1.0

    def __post_init__(self):
        for name, lo, hi in (("height_m", 1.0, 2.3), ("girth", 0.6, 1.6), ("limb_scale", 0.9, 1.1)):
            v = float(getattr(self, name))
            if not (lo <= v <= hi):
                raise ParameterError(f"{name} = {v!r} is outside the allowed range [{lo}, {hi}]")
            object.__setattr__(self, name, v)

    @classmethod
    def random(cls, seed=None, height_mean_m: float = 1.72, height_sd_m: float = 0.08) -> "BodyShape":
        """A drawn adult: height ~ N(mean, sd) clipped to [1.50, 1.98] m, girth ~ N(1, 0.08), limbs ~ N(1, 0.02)."""
        rng = np.random.default_rng(seed)
        return cls(float(np.clip(rng.normal(height_mean_m, height_sd_m), 1.50, 1.98)),
                   float(np.clip(rng.normal(1.0, 0.08), 0.75, 1.3)),
                   float(np.clip(rng.normal(1.0, 0.02), 0.94, 1.06)))

    def dims(self) -> dict:
        """Segment lengths and offsets in metres."""
        h = self.height_m
        s = self.limb_scale
        d = {
            "height": h,
            "hip_half_width": 0.050 * h,
            "hip_drop": 0.030 * h,
            "thigh": 0.245 * h * s,
            "shank": 0.246 * h * s,
            "ankle_height": 0.039 * h,
            "foot_forward": 0.085 * h,
            "heel_back": 0.030 * h,
            "spine_mid": 0.130 * h,
            "spine_shoulder": 0.262 * h,
            "neck": 0.300 * h,
            "head": 0.377 * h,
            "shoulder_half_width": 0.100 * h,
            "shoulder_drop": 0.012 * h,
            "upper_arm": 0.186 * h * s,
            "forearm": 0.146 * h * s,
            "hand_centre": 0.045 * h * s,
            "hand_length": 0.108 * h * s,
            "thumb_down": 0.050 * h * s,
            "thumb_forward": 0.022 * h,
            "thumb_in": 0.006 * h,
        }
        # SpineBase height when standing straight: the legs and the hip drop
        d["pelvis_height"] = d["hip_drop"] + d["thigh"] + d["shank"] + d["ankle_height"]
        d["hip_joint_height"] = d["thigh"] + d["shank"] + d["ankle_height"]
        return d


# ---------------------------------------------------------------- rotations


def _rot(a, i, j):
    """Rotations by angles ``a`` (any shape) in the (i, j) plane: (..., 3, 3)."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    r = np.zeros(a.shape + (3, 3))
    k = 3 - i - j
    r[..., k, k] = 1.0
    r[..., i, i] = c
    r[..., j, j] = c
    r[..., i, j] = -s
    r[..., j, i] = s
    return r


def _rx(a):
    return _rot(a, 1, 2)


def _ry(a):
    return _rot(a, 2, 0)


def _rz(a):
    return _rot(a, 0, 1)


def _body_rotation(heading_rad):
    """Body (forward, left, up) to world; heading 0 = facing +y, 90° = facing +x."""
    h = np.asarray(heading_rad, dtype=np.float64)
    c, s = np.cos(h), np.sin(h)
    r = np.zeros(h.shape + (3, 3))
    r[..., 0, 0] = s   # columns: forward, left, up
    r[..., 1, 0] = c
    r[..., 0, 1] = -c
    r[..., 1, 1] = s
    r[..., 2, 2] = 1.0
    return r


def _mv(r, v):
    """(T, 3, 3) @ (3,) or (T, 3) -> (T, 3)."""
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        return r @ v
    return np.einsum("tij,tj->ti", r, v)


def _bump(t, centre, width):
    """Periodic Gaussian bump on the unit cycle."""
    d = (np.asarray(t) - centre + 0.5) % 1.0 - 0.5
    return np.exp(-0.5 * (d / width) ** 2)


# ---------------------------------------------------------------- motions


def _zeros_params(t):
    n = t.shape[0]
    z1 = np.zeros(n)
    z2 = np.zeros((n, 2))
    return {
        "root_xy": np.zeros((n, 2)), "heading": z1.copy(), "root_dz": z1.copy(),
        "pelvis_list": z1.copy(), "pelvis_tilt": z1.copy(), "pelvis_torsion": z1.copy(),
        "thorax_torsion": z1.copy(), "trunk_lean": z1.copy(),
        "hip_flex": z2.copy(), "hip_abd": z2.copy(), "knee": z2.copy(), "ankle": z2.copy(),
        "shoulder_flex": z2.copy(), "shoulder_abd": np.full((n, 2), 6.0 * _DEG), "elbow": np.full((n, 2), 10 * _DEG),
        "floor_contact": False,
    }


def walking_cycle(speed_mps: float, hip_joint_height_m: float) -> dict:
    """Boulic-Thalmann global level: cycle length and timing for a walking speed.

    Returns
    -------
    dict
        ``relative_velocity`` (1/s), ``cycle_length_m`` (two steps),
        ``cycle_s``, ``support_s`` and ``support_fraction``.

    Examples
    --------
    >>> c = walking_cycle(1.2, 0.93)
    >>> round(c["cycle_length_m"], 2), round(c["cycle_s"], 2), round(c["support_fraction"], 2)
    (1.42, 1.18, 0.63)
    """
    v = float(speed_mps)
    ht = float(hip_joint_height_m)
    if not (0.05 <= v <= 2.5):
        raise ParameterError(f"speed_mps = {v!r} is outside the allowed range [0.05, 2.5]")
    rv = v / ht
    rl = 1.346 * math.sqrt(rv)
    dc = rl / rv
    ds = 0.752 * dc - 0.143
    return {"relative_velocity": rv, "cycle_length_m": rl * ht, "cycle_s": dc, "support_s": ds,
            "support_fraction": ds / dc}


@functools.lru_cache(maxsize=64)
def _ellipse_table(rx_, ry_):
    """Angle and arc length from the start (0, -ry) of an ellipse, 4097 samples."""
    th = np.linspace(0.0, 2.0 * math.pi, 4097)
    pts = np.stack([rx_ * np.sin(th), -ry_ * np.cos(th)], -1)
    seg = np.hypot(*np.diff(pts, axis=0).T)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    th.flags.writeable = False
    arc.flags.writeable = False
    return th, arc


class _Motion:
    """Base of the motion dataclasses: their fields as a JSON dict, tagged with ``kind``."""

    kind = ""

    def to_json_dict(self) -> dict:
        d = asdict(self)
        d["kind"] = self.kind
        return d


@dataclass(frozen=True)
class Walk(_Motion):
    """Walking along a path at constant speed (Boulic-Thalmann gait).

    Parameters
    ----------
    speed_mps : float
        Walking speed, 0.05 to 2.5 m/s.
    path : {"ellipse", "line"}
        ``"ellipse"``: round an ellipse of ``radii_m`` (x, y) about ``centre_m``
        (moves in range and azimuth); ``"line"``: straight from ``start_m``
        towards ``heading_deg`` (0 = away from the radar along +y, 90 = +x).
    centre_m, radii_m : (2,) float
        Ellipse centre and semi-axes in the floor plane, metres.
    start_m : (2,) float
        Line start (x, y), metres.
    heading_deg : float
        Line direction.
    clockwise : bool
        Direction round the ellipse (seen from above).
    phase : float
        Gait phase at t = 0 (cycles) and, for the ellipse, the start point as a
        fraction of the way round.
    arm_swing : float
        Scale of the arm swing (1 = normal).
    """

    speed_mps: float = 1.0
    path: str = "ellipse"
    centre_m: tuple = (0.0, 3.0)
    radii_m: tuple = (1.0, 0.8)
    start_m: tuple = (0.0, 2.0)
    heading_deg: float = 0.0
    clockwise: bool = False
    phase: float = 0.0
    arm_swing: float = 1.0

    kind = "walk"

    def __post_init__(self):
        if self.path not in ("ellipse", "line"):
            raise ParameterError(f"path = {self.path!r} is not one of ('ellipse', 'line')")
        if not (0.05 <= float(self.speed_mps) <= 2.5):
            raise ParameterError(f"speed_mps = {self.speed_mps!r} is outside the allowed range [0.05, 2.5]")
        rx_, ry_ = (float(v) for v in self.radii_m)
        if self.path == "ellipse" and not (rx_ > 0.05 and ry_ > 0.05):
            raise ParameterError(f"radii_m = {self.radii_m!r} must both exceed 0.05 m")
        if not (0.0 <= float(self.arm_swing) <= 3.0):
            raise ParameterError(f"arm_swing = {self.arm_swing!r} is outside the allowed range [0, 3]")
        object.__setattr__(self, "centre_m", tuple(float(v) for v in self.centre_m))
        object.__setattr__(self, "radii_m", (rx_, ry_))
        object.__setattr__(self, "start_m", tuple(float(v) for v in self.start_m))

    # path: position and heading against distance travelled
    def _path(self, s):
        s = np.asarray(s, dtype=np.float64)
        if self.path == "line":
            h = self.heading_deg * _DEG
            d = np.array([math.sin(h), math.cos(h)])
            return np.asarray(self.start_m)[None, :] + s[:, None] * d[None, :], np.full(s.shape, h)
        rx_, ry_ = self.radii_m
        th, arc = _ellipse_table(rx_, ry_)
        perimeter = arc[-1]
        sign = -1.0 if self.clockwise else 1.0
        s_mod = (s + self.phase * perimeter) % perimeter
        theta = sign * np.interp(s_mod, arc, th)
        xy = np.asarray(self.centre_m)[None, :] + np.stack([rx_ * np.sin(theta), -ry_ * np.cos(theta)], -1)
        dxy = sign * np.stack([rx_ * np.cos(theta), ry_ * np.sin(theta)], -1)
        heading = np.arctan2(dxy[:, 0], dxy[:, 1])
        return xy, heading

    def params(self, t, dims) -> dict:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        p = _zeros_params(t)
        cyc = walking_cycle(self.speed_mps, dims["hip_joint_height"])
        rv, ht = cyc["relative_velocity"], dims["hip_joint_height"]
        ds_rel = cyc["support_fraction"]
        dist = self.speed_mps * t
        ph = (dist / cyc["cycle_length_m"] + self.phase) % 1.0  # left heel strike at ph = 0
        xy, heading = self._path(dist)
        f = np.stack([np.sin(heading), np.cos(heading)], -1)
        left = np.stack([-np.cos(heading), np.sin(heading)], -1)
        # body translations (Boulic's shapes; amplitudes in units of H_t)
        a_l = -0.032 if rv > 0.5 else -0.128 * rv * rv + 0.128 * rv
        a_fb = -0.021 if rv > 0.5 else -0.084 * rv * rv + 0.084 * rv
        lateral = a_l * ht * np.sin(2.0 * math.pi * (ph - 0.1))
        fwd = a_fb * ht * np.sin(2.0 * math.pi * (2.0 * ph + 2.0 * (0.625 - ds_rel)))
        p["root_xy"] = xy + lateral[:, None] * left + fwd[:, None] * f
        p["heading"] = heading
        g = min(rv, 1.0)
        p["pelvis_list"] = 2.0 * g * _DEG * np.cos(2.0 * math.pi * (ph - 0.1))
        p["pelvis_tilt"] = 1.5 * g * _DEG * np.sin(2.0 * math.pi * (2.0 * ph - 0.1))
        p["pelvis_torsion"] = -4.0 * g * _DEG * np.cos(2.0 * math.pi * ph)
        p["thorax_torsion"] = 3.0 * g * _DEG * np.cos(2.0 * math.pi * ph)
        p["trunk_lean"] = np.full(t.shape, (2.0 + 2.0 * g) * _DEG)
        # leg angles; the hip excursion gives the step length: 2 H_t sin(A) cos(c) = L_c / 2
        c_hip = 5.0 * _DEG
        amp_hip = math.asin(min(0.95, cyc["cycle_length_m"] / (4.0 * ht * math.cos(c_hip))))
        speed_k = min(1.3, 0.5 + 0.5 * rv / 1.3)
        swing_peak = ds_rel + 0.08
        for side, offset in ((0, 0.0), (1, 0.5)):
            q = (ph + offset) % 1.0
            p["hip_flex"][:, side] = c_hip + amp_hip * np.cos(2.0 * math.pi * (q - 0.95))
            p["knee"][:, side] = (4.0 + 15.0 * speed_k * _bump(q, 0.14, 0.06)
                                  + 58.0 * speed_k * _bump(q, swing_peak, 0.11)) * _DEG
            p["ankle"][:, side] = (-6.0 * _bump(q, 0.06, 0.035) + 9.0 * _bump(q, 0.42, 0.1)
                                   - 17.0 * speed_k * _bump(q, ds_rel, 0.05)) * _DEG
            # arm swings opposite to the leg of its side
            amp_arm = (6.0 + 10.0 * g) * _DEG * float(self.arm_swing)
            p["shoulder_flex"][:, side] = -amp_arm * np.cos(2.0 * math.pi * (q - 0.95))
            p["elbow"][:, side] = (15.0 + 10.0 * g * 0.5 * (1.0 - np.cos(2.0 * math.pi * (q - 0.45)))) * _DEG
        p["floor_contact"] = True
        return p


@dataclass(frozen=True)
class ArmSwing(_Motion):
    """Standing and swinging one arm or both at the shoulder.

    Parameters
    ----------
    side : {"left", "right", "both"}
    period_s : float
        One forward-and-back swing.
    low_deg, high_deg : float
        Shoulder flexion range (0 = hanging, 90 = horizontal forward).
    abduction_deg : float
        Sideways opening of the swinging arm.
    elbow_deg : float
        Elbow flexion of the swinging arm.
    position_m : (2,) float
        Where the person stands (x, y).
    heading_deg : float
        Facing direction (180 = facing a radar at the origin).
    phase : float
        Swing phase at t = 0, cycles.
    anti_phase : bool
        With ``side="both"``, swing the arms alternately instead of together.
    """

    side: str = "left"
    period_s: float = 2.0
    low_deg: float = -20.0
    high_deg: float = 90.0
    abduction_deg: float = 10.0
    elbow_deg: float = 10.0
    position_m: tuple = (0.0, 3.0)
    heading_deg: float = 180.0
    phase: float = 0.0
    anti_phase: bool = False

    kind = "arm-swing"

    def __post_init__(self):
        if self.side not in ("left", "right", "both"):
            raise ParameterError(f"side = {self.side!r} is not one of ('left', 'right', 'both')")
        if not (0.3 <= float(self.period_s) <= 20.0):
            raise ParameterError(f"period_s = {self.period_s!r} is outside the allowed range [0.3, 20]")
        if not (-60.0 <= float(self.low_deg) <= float(self.high_deg) <= 180.0):
            raise ParameterError(f"low_deg, high_deg = {self.low_deg!r}, {self.high_deg!r} must satisfy "
                                 "-60 <= low_deg <= high_deg <= 180")
        object.__setattr__(self, "position_m", tuple(float(v) for v in self.position_m))

    def params(self, t, dims) -> dict:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        p = _zeros_params(t)
        p["root_xy"] = np.broadcast_to(np.asarray(self.position_m), (t.shape[0], 2)).copy()
        p["heading"] = np.full(t.shape, self.heading_deg * _DEG)
        mid = 0.5 * (self.low_deg + self.high_deg)
        half = 0.5 * (self.high_deg - self.low_deg)
        sides = {"left": (0,), "right": (1,), "both": (0, 1)}[self.side]
        for side in sides:
            shift = 0.5 if (self.anti_phase and side == 1) else 0.0
            w = 2.0 * math.pi * (t / self.period_s + self.phase + shift)
            p["shoulder_flex"][:, side] = (mid - half * np.cos(w)) * _DEG
            p["shoulder_abd"][:, side] = self.abduction_deg * _DEG
            p["elbow"][:, side] = self.elbow_deg * _DEG
        return p


@dataclass(frozen=True)
class Stand(_Motion):
    """Standing still, with an optional slow postural sway (seeded phase in :func:`random_person`).

    Parameters
    ----------
    position_m : (2,) float
    heading_deg : float
        Facing direction (180 = facing a radar at the origin).
    sway_m : float
        Amplitude of the sway of the whole body, metres (0 = still).
    sway_hz : float
    phase : float
    """

    position_m: tuple = (0.0, 3.0)
    heading_deg: float = 180.0
    sway_m: float = 0.004
    sway_hz: float = 0.2
    phase: float = 0.0

    kind = "stand"

    def __post_init__(self):
        if not (0.0 <= float(self.sway_m) <= 0.1):
            raise ParameterError(f"sway_m = {self.sway_m!r} is outside the allowed range [0, 0.1]")
        object.__setattr__(self, "position_m", tuple(float(v) for v in self.position_m))

    def params(self, t, dims) -> dict:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        p = _zeros_params(t)
        w = 2.0 * math.pi * (self.sway_hz * t + self.phase)
        h = self.heading_deg * _DEG
        sway = self.sway_m * np.stack([np.sin(w), 0.6 * np.sin(0.7 * w + 1.0)], -1)
        p["root_xy"] = np.asarray(self.position_m)[None, :] + sway
        p["heading"] = np.full(t.shape, h)
        return p


@dataclass(frozen=True)
class WalkStop(_Motion):
    """Walking a straight line for ``walk_s`` seconds, then standing still where the walk ended.

    A person who comes in and stops (the crowd scene's "standing" people,
    and the case a tracker must not lose: the radar sees them move, then
    hardly at all).

    Parameters
    ----------
    speed_mps : float
    start_m : (2,) float
        Line start (x, y), metres.
    heading_deg : float
        Line direction (0 = away from the radar along +y, 90 = +x).
    walk_s : float
        How long the walk lasts; the person stands from then on, facing the
        way they walked.
    phase, arm_swing : float
        As :class:`Walk`.
    """

    speed_mps: float = 1.0
    start_m: tuple = (0.0, 2.0)
    heading_deg: float = 0.0
    walk_s: float = 2.0
    phase: float = 0.0
    arm_swing: float = 1.0

    kind = "walk-stop"

    def __post_init__(self):
        if not (0.0 <= float(self.walk_s) <= 3600.0):
            raise ParameterError(f"walk_s = {self.walk_s!r} is outside the allowed range [0, 3600]")
        object.__setattr__(self, "start_m", tuple(float(v) for v in self.start_m))
        self._walk()  # validates speed and arm swing

    def _walk(self) -> Walk:
        return Walk(speed_mps=self.speed_mps, path="line", start_m=self.start_m, heading_deg=self.heading_deg,
                    phase=self.phase, arm_swing=self.arm_swing)

    def params(self, t, dims) -> dict:
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        walk = self._walk()
        p = walk.params(np.minimum(t, self.walk_s), dims)
        still = t > self.walk_s
        if np.any(still):
            rest = _zeros_params(t)
            end_xy, _ = walk._path(np.array([self.speed_mps * self.walk_s]))
            rest["root_xy"][:] = end_xy[0]
            rest["heading"][:] = self.heading_deg * _DEG
            for key, value in rest.items():
                if isinstance(value, np.ndarray):
                    p[key] = np.where(still.reshape((-1,) + (1,) * (value.ndim - 1)), value, p[key])
        return p


#: Motion classes by kind.
MOTIONS = {"walk": Walk, "arm-swing": ArmSwing, "stand": Stand, "walk-stop": WalkStop}


# ---------------------------------------------------------------- kinematics

# segment name, ellipsoid semi-axes (forward, left, along) as fractions of height
# (radii scaled by girth), and the relative number of surface points
_SEGMENTS = (
    # name         frame        a_f     a_l     a_z     girth
    ("pelvis", "pelvis", 0.062, 0.098, 0.055, True),
    ("abdomen", "thorax", 0.060, 0.088, 0.075, True),
    ("chest", "thorax", 0.068, 0.100, 0.085, True),
    ("neck", "thorax", 0.030, 0.030, 0.030, True),
    ("head", "thorax", 0.057, 0.046, 0.066, False),
    ("upper_arm_l", "upper_arm_l", 0.026, 0.026, None, True),
    ("forearm_l", "forearm_l", 0.021, 0.021, None, True),
    ("hand_l", "forearm_l", 0.026, 0.010, 0.052, False),
    ("upper_arm_r", "upper_arm_r", 0.026, 0.026, None, True),
    ("forearm_r", "forearm_r", 0.021, 0.021, None, True),
    ("hand_r", "forearm_r", 0.026, 0.010, 0.052, False),
    ("thigh_l", "thigh_l", 0.042, 0.042, None, True),
    ("shank_l", "shank_l", 0.030, 0.030, None, True),
    ("foot_l", "foot_l", 0.070, 0.028, 0.024, False),
    ("thigh_r", "thigh_r", 0.042, 0.042, None, True),
    ("shank_r", "shank_r", 0.030, 0.030, None, True),
    ("foot_r", "foot_r", 0.070, 0.028, 0.024, False),
)


def _kinematics(dims, p):
    """Joints (T, 25, 3) and segment (centre (T, n_seg, 3), rotation (T, n_seg, 3, 3))."""
    n = p["heading"].shape[0]
    rb = _body_rotation(p["heading"])
    r_pelvis = rb @ _rz(p["pelvis_torsion"]) @ _rx(p["pelvis_list"]) @ _ry(p["pelvis_tilt"])
    r_thorax = rb @ _rz(p["thorax_torsion"]) @ _ry(p["trunk_lean"])
    root = np.zeros((n, 3))
    j = np.zeros((n, N_JOINTS, 3))
    frames = {"pelvis": r_pelvis, "thorax": r_thorax}
    j[:, 0] = root
    j[:, 1] = _mv(r_thorax, [0.0, 0.0, dims["spine_mid"]])
    j[:, 20] = _mv(r_thorax, [0.0, 0.0, dims["spine_shoulder"]])
    j[:, 2] = _mv(r_thorax, [0.0, 0.0, dims["neck"]])
    j[:, 3] = _mv(r_thorax, [0.0, 0.0, dims["head"]])
    heels = []
    for side, name, sign, (hip, knee, ankle, foot) in ((0, "l", 1.0, (12, 13, 14, 15)), (1, "r", -1.0, (16, 17, 18, 19))):
        j[:, hip] = _mv(r_pelvis, [0.0, sign * dims["hip_half_width"], -dims["hip_drop"]])
        r_th = r_pelvis @ _rx(sign * p["hip_abd"][:, side]) @ _ry(-p["hip_flex"][:, side])
        j[:, knee] = j[:, hip] + _mv(r_th, [0.0, 0.0, -dims["thigh"]])
        r_sh = r_th @ _ry(p["knee"][:, side])
        j[:, ankle] = j[:, knee] + _mv(r_sh, [0.0, 0.0, -dims["shank"]])
        r_ft = r_sh @ _ry(-p["ankle"][:, side])
        j[:, foot] = j[:, ankle] + _mv(r_ft, [dims["foot_forward"], 0.0, -dims["ankle_height"]])
        heels.append(j[:, ankle] + _mv(r_ft, [-dims["heel_back"], 0.0, -dims["ankle_height"]]))
        frames[f"thigh_{name}"], frames[f"shank_{name}"], frames[f"foot_{name}"] = r_th, r_sh, r_ft
    for side, name, sign, (sh, el, wr, hand, tip, thumb) in ((0, "l", 1.0, (4, 5, 6, 7, 21, 22)),
                                                             (1, "r", -1.0, (8, 9, 10, 11, 23, 24))):
        j[:, sh] = _mv(r_thorax, [0.0, sign * dims["shoulder_half_width"],
                                  dims["spine_shoulder"] - dims["shoulder_drop"]])
        r_ua = r_thorax @ _ry(-p["shoulder_flex"][:, side]) @ _rx(sign * p["shoulder_abd"][:, side])
        j[:, el] = j[:, sh] + _mv(r_ua, [0.0, 0.0, -dims["upper_arm"]])
        r_fa = r_ua @ _ry(-p["elbow"][:, side])
        j[:, wr] = j[:, el] + _mv(r_fa, [0.0, 0.0, -dims["forearm"]])
        j[:, hand] = j[:, wr] + _mv(r_fa, [0.0, 0.0, -dims["hand_centre"]])
        j[:, tip] = j[:, wr] + _mv(r_fa, [0.0, 0.0, -dims["hand_length"]])
        j[:, thumb] = j[:, wr] + _mv(r_fa, [dims["thumb_forward"], -sign * dims["thumb_in"], -dims["thumb_down"]])
        frames[f"upper_arm_{name}"], frames[f"forearm_{name}"] = r_ua, r_fa
    # height of SpineBase: standing height, or the lower foot on the floor
    if p["floor_contact"]:
        low = np.minimum.reduce([j[:, 15, 2], j[:, 19, 2], heels[0][:, 2], heels[1][:, 2]])
        z0 = -low
    else:
        z0 = np.full(n, dims["pelvis_height"])
    offset = np.zeros((n, 3))
    offset[:, :2] = p["root_xy"]
    offset[:, 2] = z0 + p["root_dz"]
    j += offset[:, None, :]
    # segment centres
    h = dims["height"]
    centres = []
    rots = []
    limb = {"upper_arm_l": (4, 5), "forearm_l": (5, 6), "upper_arm_r": (8, 9), "forearm_r": (9, 10),
            "thigh_l": (12, 13), "shank_l": (13, 14), "thigh_r": (16, 17), "shank_r": (17, 18)}
    for name, frame, *_ in _SEGMENTS:
        r = frames[frame]
        if name in limb:
            a, b = limb[name]
            c = 0.5 * (j[:, a] + j[:, b])
        elif name == "pelvis":
            c = j[:, 0] + _mv(r, [0.0, 0.0, -0.02 * h])
        elif name == "abdomen":
            c = j[:, 0] + _mv(r, [0.0, 0.0, 0.07 * h])
        elif name == "chest":
            c = j[:, 0] + _mv(r, [0.0, 0.0, 0.195 * h])
        elif name == "neck":
            c = 0.5 * (j[:, 20] + j[:, 2])
        elif name == "head":
            c = j[:, 3] + _mv(r, [0.008 * h, 0.0, 0.0])
        elif name.startswith("hand"):
            wr = 6 if name.endswith("l") else 10
            c = j[:, wr] + _mv(r, [0.0, 0.0, -0.054 * h])
        else:  # feet
            an = 14 if name.endswith("l") else 18
            c = j[:, an] + _mv(r, [0.028 * h, 0.0, -0.018 * h])
        centres.append(c)
        rots.append(r)
    return j, np.stack(centres, 1), np.stack(rots, 1)


def _segment_axes(shape: BodyShape, dims) -> np.ndarray:
    """Ellipsoid semi-axes (n_seg, 3) metres in segment coordinates (forward, left, along)."""
    h = shape.height_m
    lengths = {"upper_arm": dims["upper_arm"], "forearm": dims["forearm"], "thigh": dims["thigh"],
               "shank": dims["shank"]}
    axes = []
    for name, _frame, af, al, az, girth in _SEGMENTS:
        g = shape.girth if girth else 1.0
        if az is None:
            half = 0.55 * lengths[name[:-2]]
        else:
            half = az * h
        axes.append((af * h * g, al * h * g, half))
    return np.asarray(axes)


def _ellipsoid_area(a, b, c):
    p = 1.6075  # Knud Thomsen's approximation
    return 4.0 * math.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p)


def _sample_surface(axes, n_points, rng):
    """Points uniform in area over the segments' ellipsoids; (seg (P,), local (P, 3), normal (P, 3), area (P,))."""
    areas = np.array([_ellipsoid_area(*ax) for ax in axes])
    counts = np.maximum(2, np.round(n_points * areas / areas.sum()).astype(int))
    seg_ids, locs, normals, patch = [], [], [], []
    for s, (ax, m) in enumerate(zip(axes, counts)):
        a, b, c = ax
        got = []
        need = int(m)
        while need > 0:
            u = rng.standard_normal((4 * need + 8, 3))
            u /= np.linalg.norm(u, axis=1, keepdims=True)
            # area stretch of the sphere-to-ellipsoid map
            stretch = a * b * c * np.sqrt((u[:, 0] / a) ** 2 + (u[:, 1] / b) ** 2 + (u[:, 2] / c) ** 2)
            keep = rng.random(u.shape[0]) < stretch / (a * b * c / min(a, b, c))
            sel = u[keep][:need]
            got.append(sel)
            need -= sel.shape[0]
        u = np.concatenate(got)
        pts = u * ax
        nrm = pts / ax ** 2
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        seg_ids.append(np.full(m, s))
        locs.append(pts)
        normals.append(nrm)
        patch.append(np.full(m, areas[s] / m))
    return np.concatenate(seg_ids), np.concatenate(locs), np.concatenate(normals), np.concatenate(patch)


# ---------------------------------------------------------------- person


@dataclass
class BodySurface:
    """World-frame state of the body's surface points at one time.

    Attributes
    ----------
    position_m, velocity_mps, normal : (P, 3) float64
    segment : (P,) int
        Index into the person's segment table.
    area_m2 : (P,) float64
    time_s : float
    """

    position_m: np.ndarray
    velocity_mps: np.ndarray
    normal: np.ndarray
    segment: np.ndarray
    area_m2: np.ndarray
    time_s: float
    rotation: np.ndarray  # (n_seg, 3, 3) segment-to-world at time_s


class Person:
    """A moving person: Kinect-25 skeleton and body-surface scatterers.

    Parameters
    ----------
    motion : Walk, ArmSwing or Stand
    shape : BodyShape
    n_scatterers : int
        Surface points over the whole body (at least 50); about half face
        any one radar.
    reflectivity : float
        Power reflection coefficient of skin and clothing at mm-wave (0.4).
    seed : int or numpy.random.Generator, optional
        Draws the surface points.
    name : str

    Examples
    --------
    >>> p = Person(Stand(), BodyShape(height_m=1.8), n_scatterers=200, seed=0)
    >>> p.joints([0.0, 0.5]).shape
    (2, 25, 3)
    """

    def __init__(self, motion=None, shape: BodyShape | None = None, n_scatterers: int = 500,
                 reflectivity: float = 0.4, seed=None, name: str = "person-1"):
        self.motion = Stand() if motion is None else motion
        if not hasattr(self.motion, "params"):
            raise ParameterError(f"motion must be a Walk, ArmSwing or Stand; got {type(motion).__name__}")
        self.shape = BodyShape() if shape is None else shape
        if int(n_scatterers) < 50:
            raise ParameterError(f"n_scatterers = {n_scatterers!r} is outside the allowed range [50, inf)")
        if not (0.0 < float(reflectivity) <= 1.0):
            raise ParameterError(f"reflectivity = {reflectivity!r} is outside the allowed range (0, 1]")
        self.reflectivity = float(reflectivity)
        self.name = str(name)
        self.dims = self.shape.dims()
        self.axes = _segment_axes(self.shape, self.dims)
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self._seg, self._local, self._normal_local, self._area = _sample_surface(self.axes, int(n_scatterers), rng)
        self._cache = None  # (key, BodySurface) of the last surface() call

    @property
    def n_scatterers(self) -> int:
        return int(self._seg.shape[0])

    @property
    def segment_names(self) -> tuple:
        return tuple(s[0] for s in _SEGMENTS)

    def _pose(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=np.float64))
        return _kinematics(self.dims, self.motion.params(t, self.dims))

    def joints(self, t) -> np.ndarray:
        """Kinect-25 joints at times ``t`` (s): float64 ``(n_t, 25, 3)`` world metres."""
        return self._pose(t)[0]

    def surface(self, t_s: float, dt_s: float = 1e-3) -> BodySurface:
        """Surface points at time ``t_s``, with velocities by a central difference over ``dt_s``."""
        t_s = float(t_s)
        key = (t_s, float(dt_s))
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        _, centres, rots = self._pose([t_s - 0.5 * dt_s, t_s, t_s + 0.5 * dt_s])
        r = rots[:, self._seg]  # (3, P, 3, 3)
        pos = centres[:, self._seg] + np.einsum("tpij,pj->tpi", r, self._local)
        normal = np.einsum("pij,pj->pi", r[1], self._normal_local)
        vel = (pos[2] - pos[0]) / dt_s
        surf = BodySurface(pos[1], vel, normal, self._seg, self._area, t_s, rots[1])
        self._cache = (key, surf)
        return surf

    def rcs_dbsm(self, surface: BodySurface, radar_position_m) -> np.ndarray:
        """Aspect-dependent RCS of every surface point seen from a radar, dBsm (``-inf`` = shadowed)."""
        to_radar = np.asarray(radar_position_m, dtype=np.float64)[None, :] - surface.position_m
        u = to_radar / np.linalg.norm(to_radar, axis=1, keepdims=True)
        cos_i = np.einsum("pi,pi->p", surface.normal, u)
        w = surface.area_m2 * np.clip(cos_i, 0.0, None) ** 2
        # ellipsoid RCS of each segment towards the radar (segment coordinates)
        n_seg = self.axes.shape[0]
        seg_u = np.zeros((n_seg, 3))
        np.add.at(seg_u, surface.segment, u)
        seg_u /= np.maximum(np.linalg.norm(seg_u, axis=1, keepdims=True), 1e-12)
        u_loc = np.einsum("sji,sj->si", surface.rotation, seg_u)
        a2 = self.axes ** 2
        sigma_seg = math.pi * np.prod(a2, axis=1) / np.einsum("si,si->s", a2, u_loc ** 2) ** 2
        w_sum = np.zeros(n_seg)
        np.add.at(w_sum, surface.segment, w)
        share = np.divide(w, w_sum[surface.segment], out=np.zeros_like(w), where=w_sum[surface.segment] > 0)
        sigma = self.reflectivity * sigma_seg[surface.segment] * share
        with np.errstate(divide="ignore"):
            return np.where(sigma > 0, 10.0 * np.log10(np.where(sigma > 0, sigma, 1.0)), -np.inf)

    def scatterers(self, t_s: float, radar_position_m) -> Scatterer:
        """Scatterers at time ``t_s`` as one radar sees them (shadowed points dropped)."""
        surf = self.surface(t_s)
        rcs = self.rcs_dbsm(surf, radar_position_m)
        keep = np.isfinite(rcs)
        return Scatterer(surf.position_m[keep], surf.velocity_mps[keep], rcs[keep], t_s)

    def to_json_dict(self) -> dict:
        return {"name": self.name, "motion": self.motion.to_json_dict(), "shape": asdict(self.shape),
                "n_scatterers": self.n_scatterers, "reflectivity": self.reflectivity}


def random_person(kind: str = "walk", seed=None, name: str = "person-1", n_scatterers: int = 500,
                  **motion_overrides) -> Person:
    """A person with seeded variation of body size and motion.

    Parameters
    ----------
    kind : {"walk", "arm-left", "arm-right", "arms", "stand"}
    seed : int or numpy.random.Generator, optional
    name : str
    n_scatterers : int
    **motion_overrides
        Fields of the motion to set instead of drawing them.

    Walking speed ~ U(0.8, 1.4) m/s round an ellipse of about 1.0 x 0.8 m
    about (0, 3) m; arm swings with a period ~ U(1.6, 2.6) s and a top of
    ~ U(70, 110)°; standing with a sway of 2-6 mm. Every person faces or
    circles the radar at the origin.
    """
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    shape = BodyShape.random(rng)
    if kind == "walk":
        kw = dict(speed_mps=float(rng.uniform(0.8, 1.4)), centre_m=(float(rng.normal(0, 0.1)), float(rng.uniform(2.7, 3.3))),
                  radii_m=(float(rng.uniform(0.8, 1.2)), float(rng.uniform(0.6, 0.9))), phase=float(rng.random()),
                  clockwise=bool(rng.random() < 0.5), arm_swing=float(rng.uniform(0.7, 1.3)))
        kw.update(motion_overrides)
        motion = Walk(**kw)
    elif kind in ("arm-left", "arm-right", "arms"):
        side = {"arm-left": "left", "arm-right": "right", "arms": "both"}[kind]
        kw = dict(side=side, period_s=float(rng.uniform(1.6, 2.6)), high_deg=float(rng.uniform(70, 110)),
                  low_deg=float(rng.uniform(-30, -10)), abduction_deg=float(rng.uniform(0, 20)),
                  position_m=(float(rng.normal(0, 0.15)), float(rng.uniform(2.5, 3.5))),
                  heading_deg=float(180.0 + rng.normal(0, 8)), phase=float(rng.random()))
        kw.update(motion_overrides)
        motion = ArmSwing(**kw)
    elif kind == "stand":
        kw = dict(position_m=(float(rng.normal(0, 0.15)), float(rng.uniform(2.5, 3.5))),
                  heading_deg=float(180.0 + rng.normal(0, 8)), sway_m=float(rng.uniform(0.002, 0.006)),
                  phase=float(rng.random()))
        kw.update(motion_overrides)
        motion = Stand(**kw)
    else:
        raise ParameterError(f"kind = {kind!r} is not one of ('walk', 'arm-left', 'arm-right', 'arms', 'stand')")
    return Person(motion, shape, n_scatterers=n_scatterers, seed=rng, name=name)
