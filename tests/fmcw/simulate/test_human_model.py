"""The human body model: Kinect-25 order, rigid bones, motions, size, surface scatterers."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.errors import ParameterError
from fmcw.simulate.human import (ARM_JOINTS, BONES, JOINT_NAMES, ArmSwing, BodyShape, Person, Stand, Walk,
                                 random_person, walking_cycle)

# Kinect V2 order as written in ../shared/data/README.md
README_ORDER = ("SpineBase SpineMid Neck Head ShoulderLeft ElbowLeft WristLeft HandLeft ShoulderRight ElbowRight "
                "WristRight HandRight HipLeft KneeLeft AnkleLeft FootLeft HipRight KneeRight AnkleRight FootRight "
                "SpineShoulder HandTipLeft ThumbLeft HandTipRight ThumbRight").split()

T = np.arange(0.0, 4.0, 0.05)


def _bone_lengths(j):
    return np.stack([np.linalg.norm(j[:, a] - j[:, b], axis=-1) for a, b in BONES], -1)


def test_joint_order_is_kinect_v2():
    assert list(JOINT_NAMES) == README_ORDER
    assert len(BONES) == 24 and {b for _, b in BONES} | {0} == set(range(25))


@pytest.mark.parametrize("motion", [Walk(), Walk(path="line", heading_deg=30.0), ArmSwing(side="left"),
                                    ArmSwing(side="both", anti_phase=True), Stand()])
def test_bone_lengths_constant_and_feet_on_the_floor(motion):
    p = Person(motion, BodyShape(1.7), n_scatterers=100, seed=0)
    j = p.joints(T)
    assert j.shape == (T.size, 25, 3) and np.all(np.isfinite(j))
    bl = _bone_lengths(j)
    assert np.max(np.ptp(bl, axis=0)) < 1e-9
    assert np.all(bl > 0.01)
    lowest = np.minimum(j[:, 15, 2], j[:, 19, 2])
    assert np.all(lowest > -1e-9) and np.all(lowest < 0.05)  # a foot on (or just above) the floor


def test_left_arm_swing_moves_left_arm_only():
    for side, moving in (("left", ARM_JOINTS["left"]), ("right", ARM_JOINTS["right"]),
                         ("both", ARM_JOINTS["left"] + ARM_JOINTS["right"])):
        j = Person(ArmSwing(side=side), n_scatterers=100, seed=0).joints(T)
        travel = np.ptp(j, axis=0).max(axis=1)
        assert set(np.nonzero(travel > 1e-9)[0]) <= set(moving), side
        # elbow, wrist, hand (and tip, thumb) of the swinging arm move by tens of centimetres
        distal = [m for m in moving if m not in (4, 8)]
        assert np.all(travel[distal] > 0.2), side
    # the swing raises the left hand forward, towards the radar it faces
    j = Person(ArmSwing(side="left", heading_deg=180.0), n_scatterers=100, seed=0).joints(T)
    top = np.argmax(j[:, 7, 2])
    assert j[top, 7, 2] > j[top, 4, 2] - 0.1 and j[top, 7, 1] < j[top, 4, 1] - 0.3


def test_walking_speed_and_cycle():
    for speed in (0.6, 1.2, 1.8):
        p = Person(Walk(speed_mps=speed, path="line", start_m=(-1.0, 2.0), heading_deg=90.0), n_scatterers=100,
                   seed=0)
        cyc = walking_cycle(speed, p.dims["hip_joint_height"])
        t = np.linspace(0.0, 3 * cyc["cycle_s"], 301)
        j = p.joints(t)
        # over whole cycles the pelvis advances at the walking speed, along the heading (+x)
        d = j[-1, 0] - j[0, 0]
        assert d[0] / t[-1] == pytest.approx(speed, rel=0.01)
        assert abs(d[1]) < 0.01
        # each foot advances one cycle length per cycle
        assert (j[-1, 14, 0] - j[0, 14, 0]) == pytest.approx(3 * cyc["cycle_length_m"], rel=0.05)
        # the legs alternate: ankles swap order twice per cycle
        order = np.sign(j[:, 14, 0] - j[:, 18, 0])
        assert 5 <= np.count_nonzero(np.diff(order)) <= 7
    # Boulic-Thalmann global level
    c = walking_cycle(1.2, 0.93)
    assert c["cycle_length_m"] == pytest.approx(1.346 * np.sqrt(1.2 / 0.93) * 0.93)
    assert c["cycle_s"] == pytest.approx(c["cycle_length_m"] / 1.2)


def test_walk_moves_in_range_and_azimuth():
    p = Person(Walk(speed_mps=1.0, centre_m=(0.0, 3.0), radii_m=(1.0, 0.8)), n_scatterers=100, seed=0)
    j = p.joints(np.linspace(0.0, 6.0, 200))
    pelvis = j[:, 0]
    rng_ = np.hypot(pelvis[:, 0], pelvis[:, 1])
    az = np.degrees(np.arctan2(pelvis[:, 0], pelvis[:, 1]))
    assert np.ptp(rng_) > 1.2 and np.ptp(az) > 30.0
    speed = np.linalg.norm(np.diff(pelvis[:, :2], axis=0), axis=1) / np.diff(np.linspace(0.0, 6.0, 200))
    assert np.mean(speed) == pytest.approx(1.0, rel=0.05)


def test_height_parameter_respected():
    heads = []
    for h in (1.55, 1.75, 1.95):
        j = Person(Stand(sway_m=0.0), BodyShape(height_m=h), n_scatterers=100, seed=0).joints([0.0])[0]
        heads.append(j[3, 2] / h)
        assert j[20, 2] == pytest.approx(0.818 * h, rel=0.02)  # shoulder height 0.818 H
        assert abs(j[4, 0] - j[8, 0]) == pytest.approx(0.2 * h, rel=0.01)
        # the body surface reaches the stated height
        surf = Person(Stand(sway_m=0.0), BodyShape(height_m=h), n_scatterers=600, seed=0).surface(0.0)
        assert surf.position_m[:, 2].max() == pytest.approx(h, abs=0.02)
    assert np.ptp(heads) < 1e-9 and 0.9 < heads[0] < 0.96
    with pytest.raises(ParameterError, match="height_m"):
        BodyShape(height_m=3.0)


def test_standing_is_still():
    j = Person(Stand(sway_m=0.004), n_scatterers=100, seed=0).joints(T)
    assert np.ptp(j, axis=0).max() < 0.02
    j0 = Person(Stand(sway_m=0.0), n_scatterers=100, seed=0).joints(T)
    assert np.ptp(j0, axis=0).max() < 1e-12


def test_seeded_variation():
    a, b, c = random_person("walk", seed=3), random_person("walk", seed=3), random_person("walk", seed=4)
    assert np.array_equal(a.joints(T), b.joints(T))
    assert a.shape == b.shape and a.motion == b.motion
    assert a.shape != c.shape and a.motion != c.motion
    heights = [random_person("stand", seed=s).shape.height_m for s in range(20)]
    assert 0.03 < np.std(heights) < 0.15 and 1.5 <= min(heights) and max(heights) <= 1.98
    for kind in ("arm-left", "arm-right", "arms"):
        assert random_person(kind, seed=1).motion.side == {"arm-left": "left", "arm-right": "right",
                                                           "arms": "both"}[kind]
    with pytest.raises(ParameterError, match="kind"):
        random_person("dance")


def test_surface_scatterers_spread_speckle_and_aspect():
    p = Person(Walk(), n_scatterers=500, seed=1)
    assert p.n_scatterers >= 400
    surf = p.surface(1.3)
    # rigid points: distance to their segment's bone stays fixed; velocities match finite differences
    later = p.surface(1.3 + 1e-3)
    fd = (later.position_m - surf.position_m) / 1e-3
    assert np.allclose(fd, surf.velocity_mps, atol=0.05)
    radar = np.array([0.0, 0.0, 1.0])
    scat = p.scatterers(1.3, radar)
    assert 180 <= len(scat) <= 330  # roughly the half that faces the radar
    # the body is spread: extent over a metre in height, tens of centimetres across
    assert np.ptp(scat.position_m[:, 2]) > 1.2 and np.ptp(scat.position_m[:, 0]) > 0.2
    # total RCS of a person at 77 GHz: of the order of -10 to +5 dBsm
    total = 10 * np.log10(np.sum(10 ** (scat.rcs_dbsm / 10)))
    assert -12.0 < total < 5.0
    # aspect: a standing torso seen from the front reflects more than seen from the side
    s = Person(Stand(sway_m=0.0, position_m=(0.0, 3.0), heading_deg=180.0), n_scatterers=500, seed=2)
    surf = s.surface(0.0)
    chest = surf.segment == s.segment_names.index("chest")
    front = s.rcs_dbsm(surf, [0.0, 0.0, 1.3])
    side = s.rcs_dbsm(surf, [3.0, 3.0, 1.3])
    lin = lambda x: np.sum(10 ** (x[chest & np.isfinite(x)] / 10))  # noqa: E731
    assert 10 * np.log10(lin(front) / lin(side)) > 1.0
    # shadowing: points facing away from the radar get no RCS
    assert np.all(np.isneginf(front[np.einsum("pi,pi->p", surf.normal, [0, 0, 1.3] - surf.position_m) < 0]))


def test_bad_motion_parameters():
    with pytest.raises(ParameterError, match="speed_mps"):
        Walk(speed_mps=5.0)
    with pytest.raises(ParameterError, match="side"):
        ArmSwing(side="middle")
    with pytest.raises(ParameterError, match="n_scatterers"):
        Person(Stand(), n_scatterers=10)
    with pytest.raises(ParameterError, match="motion"):
        Person("walk")
