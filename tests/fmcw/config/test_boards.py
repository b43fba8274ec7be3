"""Antenna geometry and mountings against the boards' documented layouts."""

import numpy as np
import pytest

from fmcw.boards import BOARDS, Mounting, get_board
from fmcw.errors import ParameterError


def test_awr1642_virtual_array_is_a_uniform_half_wavelength_line():
    # TI's convention: the channels in TDM order run from +x towards -x (a phase that grows
    # along them comes from +x), λ/2 apart, TX1 RX1 at the origin
    v = get_board("AWR1642BOOST").virtual_lambda((0, 1))
    assert v.shape == (8, 2)
    np.testing.assert_allclose(np.diff(v[:, 0]), -0.5)
    assert v[0, 0] == 0.0
    np.testing.assert_allclose(v[:, 1], 0.0)
    assert not get_board("AWR1642BOOST").has_elevation


def test_tdm_order_permutes_virtual_slots():
    b = get_board("AWR1642BOOST")
    v01, v10 = b.virtual_lambda((0, 1)), b.virtual_lambda((1, 0))
    np.testing.assert_allclose(v10[:4], v01[4:])
    np.testing.assert_allclose(v10[4:], v01[:4])


@pytest.mark.parametrize("name", ["IWR1443BOOST", "AWR1843BOOST", "IWR6843ISK"])
def test_three_tx_boards_have_eight_azimuth_and_four_elevated_channels(name):
    b = get_board(name)
    assert b.has_elevation
    v = b.virtual_lambda((0, 2, 1))  # TI demo order: TX1, TX3, TX2
    azimuth = v[v[:, 1] == 0]
    elevated = v[v[:, 1] == 0.5]
    assert len(azimuth) == 8 and len(elevated) == 4
    np.testing.assert_allclose(np.diff(azimuth[:, 0]), -0.5)
    # the elevated row sits over azimuth channels 2..5 (TI's "+2 Wx" in the AoA DPU)
    np.testing.assert_allclose(elevated[:, 0], azimuth[2:6, 0])


def test_positions_in_metres_use_the_design_wavelength():
    b = get_board("AWR1642BOOST")
    rx = b.rx_positions_m()
    np.testing.assert_allclose(rx[0, 0] - rx[1, 0], 0.5 * 299_792_458.0 / 79e9)
    assert np.all(rx[:, 1] == 0)


def test_bad_tx_index_and_unknown_board_raise():
    with pytest.raises(ParameterError, match="tx_order"):
        get_board("AWR1642BOOST").virtual_lambda((0, 2))
    with pytest.raises(ParameterError, match="unknown"):
        get_board("AWR9999")
    assert set(BOARDS) >= {"AWR1642BOOST", "IWR1443BOOST", "AWR1843BOOST", "IWR6843ISK"}


def test_rotated_board_measures_elevation():
    r2 = Mounting.elevation_radar()
    # a point above boresight is on the board's +x side: its azimuth is positive
    up = r2.world_to_board([0.0, 3.0, 0.5])
    assert up[0] > 0 and abs(up[2]) < 1e-12
    # rotations preserve length and round-trip
    m = Mounting(position_m=(0.1, -0.2, 1.0), yaw_deg=20, pitch_deg=-5, roll_deg=33)
    p = np.random.default_rng(0).normal(size=(10, 3))
    np.testing.assert_allclose(m.world_to_board(m.board_to_world(p)), p, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(m.rotation), 1.0)


def test_yaw_turns_boresight_towards_plus_x():
    m = Mounting(yaw_deg=90)
    np.testing.assert_allclose(m.board_to_world([0, 1, 0]), [1, 0, 0], atol=1e-12)
    with pytest.raises(ParameterError):
        Mounting(position_m=(1, 2))


def test_r2_is_turned_counter_clockwise_seen_from_behind():
    """README's drawing: roll = -90°, the board's right edge (+x) goes up, its top (+z) goes left."""
    r2 = Mounting.elevation_radar(position_m=(0.0, 0.0, 1.0))
    assert r2.roll_deg == -90.0
    np.testing.assert_allclose(r2.rotation @ [1, 0, 0], [0, 0, 1], atol=1e-12)   # board +x -> world up
    np.testing.assert_allclose(r2.rotation @ [0, 0, 1], [-1, 0, 0], atol=1e-12)  # board up -> world left
    np.testing.assert_allclose(r2.rotation @ [0, 1, 0], [0, 1, 0], atol=1e-12)   # boresight unchanged
    # so board channel 1 (λ/2 towards the board's -x) sits below channel 0 in the world
    rx = r2.board_to_world(get_board("AWR1642BOOST").rx_positions_m())
    assert np.all(np.diff(rx[:, 2]) < 0) and np.allclose(rx[:, 0], 0.0)


@pytest.mark.parametrize("field, kwargs", [
    ("position_m", {"position_m": (0.0, float("nan"), 1.0)}),
    ("position_m", {"position_m": (float("inf"), 0.0, 1.0)}),
    ("position_m", {"position_m": ("a", 0.0, 1.0)}),
    ("yaw_deg", {"yaw_deg": float("nan")}),
    ("pitch_deg", {"pitch_deg": float("-inf")}),
    ("roll_deg", {"roll_deg": float("inf")}),
    ("roll_deg", {"roll_deg": "left"}),
])
def test_mounting_refuses_non_finite_fields(field, kwargs):
    with pytest.raises(ParameterError, match=field):
        Mounting(**kwargs)


@pytest.mark.parametrize("option, value", [
    ("position_m", "0,nan,1"), ("position_m", "inf,0,1"), ("yaw_deg", float("nan")),
    ("pitch_deg", float("inf")), ("roll_deg", float("-inf")),
])
def test_process_mounting_options_refuse_non_finite_values(option, value):
    import argparse

    from fmcw.cli.process_cmd import _mounting

    args = argparse.Namespace(position_m=None, yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0)
    setattr(args, option, value)
    with pytest.raises(ParameterError, match="--" + option.replace("_", "-")):
        _mounting(args)
    args = argparse.Namespace(position_m="0,0,1", yaw_deg=0.0, pitch_deg=0.0, roll_deg=-90.0)
    assert _mounting(args) == Mounting.elevation_radar((0.0, 0.0, 1.0))
