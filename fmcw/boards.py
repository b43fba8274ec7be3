"""Antenna geometry of TI evaluation boards and how a board is mounted.

Positions are in the board's antenna plane, in units of the board's design
wavelength (``design_frequency_hz``): column 0 is horizontal (towards the
board's +x, to the right for someone standing behind the board looking
along boresight), column 1 vertical (+z, up). The virtual array of TDM-MIMO
is the sum of every TX position in the frame's TDM order with every RX
position, slot-major: virtual channel ``slot * n_rx + rx`` is the
``(slot, rx)`` element of a frame cube ``(n_loops, n_tx, n_rx, n_samples)``.

Which way the channels run is TI's convention, fixed by its demo's output:
the SDK demo takes a forward FFT over the virtual channels in TDM order
(TX1 RX1..RX4, TX2 RX1..RX4, ...), maps the signed peak bin ``k`` of an
``N``-point FFT to ``sin(az) = 2k/N`` and reports ``x = R·2k/N``; the
xWR1843 out-of-box demo (SDK 3.6) puts a person standing to the right of
the board at x > 0. So a capture whose phase *grows* along the channels
comes from +x. With the toolkit's IF convention (the phase is
``+2π f0 τ``: a nearer element has a smaller phase, see
:mod:`fmcw.simulate.signal`) that means the channels run from +x towards
−x: RX1 is the element furthest to the right, RX2..RX4 follow it to the
left at λ/2, and TX2 (two TX) or TX3 (three TX) sits 2λ to the left of TX1.
These are the phase centres as the signal sees them (TX1/RX1 at the
origin), whatever the silkscreen shows from the front.

A :class:`Mounting` places a board in a world frame. With roll = -90° about
boresight the board's +x points up, so its azimuth measures elevation (the
mm-Pose paper's second radar, R-2; see the README's drawing).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .constants import SPEED_OF_LIGHT_MPS
from .errors import ParameterError

__all__ = ["Board", "Mounting", "BOARDS", "board_for_config", "get_board", "SPEED_OF_LIGHT_MPS"]

# SPEED_OF_LIGHT_MPS lives in fmcw.constants; re-exported here for existing callers.


@dataclass(frozen=True)
class Board:
    """Antenna geometry of one board.

    Parameters
    ----------
    name : str
        TI's name of the evaluation module.
    tx_lambda, rx_lambda : tuple of (horizontal, vertical)
        Antenna phase-centre positions in design wavelengths, TX1.. and RX1..
    design_frequency_hz : float
        Frequency at which the spacings above are exact.
    """

    name: str
    tx_lambda: tuple
    rx_lambda: tuple
    design_frequency_hz: float

    @property
    def n_tx(self) -> int:
        return len(self.tx_lambda)

    @property
    def n_rx(self) -> int:
        return len(self.rx_lambda)

    @property
    def design_wavelength_m(self) -> float:
        return SPEED_OF_LIGHT_MPS / self.design_frequency_hz

    @property
    def has_elevation(self) -> bool:
        """True when some TX or RX sits at another height than the others."""
        heights = {p[1] for p in self.tx_lambda} | {p[1] for p in self.rx_lambda}
        return len(heights) > 1

    def _check_tx(self, tx_order):
        order = tuple(int(t) for t in tx_order)
        for t in order:
            if not 0 <= t < self.n_tx:
                raise ParameterError(
                    f"tx_order entry {t} is outside the allowed range [0, {self.n_tx - 1}] of {self.name}"
                )
        return order

    def _check_rx(self, rx_channels):
        if rx_channels is None:
            return tuple(range(self.n_rx))
        rx = tuple(int(r) for r in rx_channels)
        for r in rx:
            if not 0 <= r < self.n_rx:
                raise ParameterError(
                    f"rx_channels entry {r} is outside the allowed range [0, {self.n_rx - 1}] of {self.name}"
                )
        return rx

    def virtual_lambda(self, tx_order, rx_channels=None) -> np.ndarray:
        """Virtual-array positions in design wavelengths.

        Parameters
        ----------
        tx_order : sequence of int
            0-based TX index of each TDM slot, e.g. ``(0, 1)`` for TX1 then TX2.
        rx_channels : sequence of int, optional
            0-based enabled RX (default all).

        Returns
        -------
        numpy.ndarray
            float64 ``(len(tx_order) * n_rx, 2)``, slot-major.

        Examples
        --------
        >>> get_board("AWR1642BOOST").virtual_lambda((0, 1))[:, 0].tolist()
        [0.0, -0.5, -1.0, -1.5, -2.0, -2.5, -3.0, -3.5]
        """
        order = self._check_tx(tx_order)
        rx = self._check_rx(rx_channels)
        tx = np.asarray(self.tx_lambda, dtype=np.float64)[list(order)]
        rxp = np.asarray(self.rx_lambda, dtype=np.float64)[list(rx)]
        return (tx[:, None, :] + rxp[None, :, :]).reshape(-1, 2)

    def tx_positions_m(self) -> np.ndarray:
        """TX positions in the board frame, ``(n_tx, 3)`` metres (x, y=0, z)."""
        return _plane_to_xyz(np.asarray(self.tx_lambda, float) * self.design_wavelength_m)

    def rx_positions_m(self) -> np.ndarray:
        """RX positions in the board frame, ``(n_rx, 3)`` metres (x, y=0, z)."""
        return _plane_to_xyz(np.asarray(self.rx_lambda, float) * self.design_wavelength_m)


def _plane_to_xyz(hv: np.ndarray) -> np.ndarray:
    out = np.zeros((hv.shape[0], 3))
    out[:, 0] = hv[:, 0]
    out[:, 2] = hv[:, 1]
    return out


_RX_LINE = ((0.0, 0.0), (-0.5, 0.0), (-1.0, 0.0), (-1.5, 0.0))

#: Boards by name. Sources: TI's EVM user guides and the antenna figures of the
#: mmWave SDK demo documentation: RX at λ/2; the azimuth TX pair 2λ apart; on
#: the 3-TX boards TX2 sits λ/2 higher and λ along the row from TX1, between TX1
#: and TX3 (IWR6843ISK: "Tx1 and Tx2 spaced at λ in azimuth and λ/2 in
#: elevation, Tx2 and Tx3 at λ/2 in elevation and λ in azimuth" at 62 GHz, in TI's
#: IWR6843L EVM guide SWRU585 §4.1, the same layout as the ISK antenna). The SDK 3.x AoA DPU (aoaprocdsp.c, AoAProcDSP_XYZestimation) reads
#: the same layout: it adds ``2·Wx`` to the elevated row's phase, i.e. the row
#: starts two λ/2 channels along from TX1's. The horizontal axis runs from +x
#: to −x along the channels (module docstring: TI's sign).
BOARDS = {
    "AWR1642BOOST": Board("AWR1642BOOST", ((0.0, 0.0), (-2.0, 0.0)), _RX_LINE, 79e9),
    "IWR1443BOOST": Board("IWR1443BOOST", ((0.0, 0.0), (-1.0, 0.5), (-2.0, 0.0)), _RX_LINE, 79e9),
    "AWR1843BOOST": Board("AWR1843BOOST", ((0.0, 0.0), (-1.0, 0.5), (-2.0, 0.0)), _RX_LINE, 79e9),
    "IWR6843ISK": Board("IWR6843ISK", ((0.0, 0.0), (-1.0, 0.5), (-2.0, 0.0)), _RX_LINE, 62e9),
}

_ALIASES = {
    "AWR1642": "AWR1642BOOST", "IWR1642": "AWR1642BOOST", "XWR16XX": "AWR1642BOOST",
    "IWR1443": "IWR1443BOOST", "AWR1443": "IWR1443BOOST", "XWR14XX": "IWR1443BOOST",
    "AWR1843": "AWR1843BOOST", "IWR1843": "AWR1843BOOST", "XWR18XX": "AWR1843BOOST",
    "IWR6843": "IWR6843ISK", "XWR68XX": "IWR6843ISK", "XWR64XX": "IWR6843ISK",
}


def get_board(name: str = "AWR1642BOOST") -> Board:
    """Look a board up by name or chip family (case-insensitive).

    Examples
    --------
    >>> get_board("xwr16xx").name
    'AWR1642BOOST'
    """
    key = str(name).upper()
    key = _ALIASES.get(key, key)
    if key not in BOARDS:
        raise ParameterError(f"board = {name!r} is unknown; known: {sorted(BOARDS)}")
    return BOARDS[key]


def _rotation_deg(yaw_deg: float, pitch_deg: float, roll_deg: float) -> np.ndarray:
    """Board-to-world rotation: R = Rz(yaw) · Rx(pitch) · Ry(roll).

    yaw turns boresight towards +x about +z, pitch raises boresight about +x,
    roll turns the board about its boresight (+y), right-hand rule.
    """
    y, p, r = np.deg2rad([yaw_deg, pitch_deg, roll_deg])
    rz = np.array([[np.cos(y), np.sin(y), 0], [-np.sin(y), np.cos(y), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, np.cos(p), -np.sin(p)], [0, np.sin(p), np.cos(p)]])
    ry = np.array([[np.cos(r), 0, np.sin(r)], [0, 1, 0], [-np.sin(r), 0, np.cos(r)]])
    return rz @ rx @ ry


@dataclass(frozen=True)
class Mounting:
    """Where a board sits in the world and how it is turned.

    Parameters
    ----------
    position_m : (3,) float
        Board origin (its first antenna's reference) in world metres.
    yaw_deg, pitch_deg, roll_deg : float
        Rotations, see :func:`_rotation_deg`. ``roll_deg=-90`` makes the
        board's +x point to world +z, so its azimuth measures elevation.

    Examples
    --------
    >>> m = Mounting(roll_deg=-90.0)
    >>> np.round(m.world_to_board([[0.0, 2.0, 1.0]]), 6).tolist()
    [[1.0, 2.0, 0.0]]
    """

    position_m: tuple = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    _r: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        try:
            arr = np.asarray(self.position_m, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            raise ParameterError(f"position_m = {self.position_m!r} must be 3 finite numbers (metres)") from None
        if arr.size != 3:
            raise ParameterError(f"position_m = {self.position_m!r} must have 3 coordinates")
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"position_m = {self.position_m!r} must be finite (metres)")
        object.__setattr__(self, "position_m", tuple(float(v) for v in arr))
        for name in ("yaw_deg", "pitch_deg", "roll_deg"):
            value = getattr(self, name)
            try:
                angle = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"{name} = {value!r} must be a finite number of degrees") from None
            if isinstance(value, bool) or not np.isfinite(angle):
                raise ParameterError(f"{name} = {value!r} must be a finite number of degrees")
            object.__setattr__(self, name, angle)
        object.__setattr__(self, "_r", _rotation_deg(self.yaw_deg, self.pitch_deg, self.roll_deg))

    @classmethod
    def elevation_radar(cls, position_m=(0.0, 0.0, 0.0)) -> "Mounting":
        """The paper's R-2: turned 90° about boresight so that it measures elevation."""
        return cls(position_m=position_m, roll_deg=-90.0)

    @property
    def rotation(self) -> np.ndarray:
        """Board-to-world rotation matrix, ``(3, 3)``."""
        return self._r.copy()

    def board_to_world(self, points_m) -> np.ndarray:
        """Map ``(..., 3)`` board-frame points to the world frame."""
        p = np.asarray(points_m, dtype=np.float64)
        return p @ self._r.T + np.asarray(self.position_m)

    def world_to_board(self, points_m) -> np.ndarray:
        """Map ``(..., 3)`` world points to the board frame."""
        p = np.asarray(points_m, dtype=np.float64)
        return (p - np.asarray(self.position_m)) @ self._r

    def to_json_dict(self) -> dict:
        return {
            "position_m": list(self.position_m),
            "yaw_deg": self.yaw_deg,
            "pitch_deg": self.pitch_deg,
            "roll_deg": self.roll_deg,
        }


def board_for_config(cfg) -> Board:
    """The board a profile is for: ``cfg.device`` when it names one, else by band and the TX in use.

    60-64 GHz profiles: IWR6843ISK; 76-81 GHz: AWR1642BOOST with TX1/TX2 only,
    AWR1843BOOST (the xWR14xx/18xx 3-TX geometry) when TX3 is used.
    """
    device = getattr(cfg, "device", None)
    if device:
        try:
            return get_board(device)
        except ParameterError:
            pass
    if cfg.start_frequency_hz < 70e9:
        return get_board("IWR6843ISK")
    return get_board("AWR1642BOOST" if max(cfg.tx_order) <= 1 else "AWR1843BOOST")
