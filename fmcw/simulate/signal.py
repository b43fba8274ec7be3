"""The IF signal of point scatterers, thermal noise and the ADC.

Physics
-------
For TX antenna ``t`` and RX antenna ``r`` (world positions from the
board and its mounting) and a scatterer moving on ``p(T) = p + v (T - t_ref)``,
the round-trip delay of the ADC sample taken at absolute time ``T`` is::

    τ(T) = (|p(T) - x_t| + |p(T) - x_r|) / c

and the complex baseband sample (the toolkit's sign convention) is::

    s = A · exp(+j 2π (f0 τ + S τ u − S τ² / 2))

with ``f0`` the start frequency, ``S`` the slope and ``u`` the time since
the ramp started. The sample times are::

    T = frame_start + (loop · n_slots + slot) · T_chirp + T_idle + T_adc_start + n / Fs,
    u = T_adc_start + n / Fs,

so beat frequency, Doppler, range migration, the TDM-MIMO phase shift of
the later slots and the angle all come from the geometry. A receding target
(range rate > 0) has a phase that grows from chirp to chirp; range ``R``
gives the FFT bin ``S · (2R/c) · N / Fs``. Across a horizontal array the
phase falls with the element's x for a target at positive azimuth:
``exp(−j 2π (x_t + x_r) sin(az) cos(el) / λ)``; the boards' channels run
from +x towards −x (:mod:`fmcw.boards`), so along the virtual channels in
TDM order the phase grows for a target at +x, as TI's demo expects. An
elevated element (TX2 of the 3-TX boards) is nearer to a target above the
board: its phase is lower by ``2π Δh sin(el) / λ``.

Amplitudes follow :mod:`fmcw.simulate.radar_equation`, in ADC counts.

Modes
-----
``exact``
    The delay is evaluated at every sample of every chirp, TX and RX
    (numba kernel). Cost ``∝ n_scatterers × n_loops × n_virtual × n_samples``
    transcendental evaluations.
``fast``
    Separable phasors per block of ``loops_per_block`` loops (default 16)
    and TDM slot: for each scatterer the slow-time × RX factor
    ``exp(jΦ(l, s, r, n_c))`` (exact at the centre sample ``n_c``, one
    quadratic phase over the frame) and the fast-time factor
    ``exp(j(Φ_ref(n) − Φ_ref(n_c)))`` of a reference channel (the slot's TX,
    the centre of the RX array) at the block's centre chirp, summed over
    scatterers by a complex matrix product (Gauss's three real products,
    float32, in a numba kernel: single-threaded whatever the BLAS does).
    Both factors are exact quadratic-phase recurrences, vectorised over
    the scatterers. The block factor alone (``fast_order=0``) leaves out
    the coupling of fast time with slow time and RX (range migration
    inside a block, the millimetre range differences across the RX array):
    relative errors against ``exact`` of about 1% for targets below
    0.2 m/s within ±40°, 4% for a target at 1.2 m/s, and, because that
    error repeats every block, Doppler spurs every
    ``n_loops / loops_per_block`` bins about 38 dB below a target moving at
    1.5 m/s (a CFAR detects them). ``fast_order=1``, the default, adds the
    first-order correction of that coupling (twice the product's inner
    dimension): errors below 0.05% and 1%, and the windowed range-Doppler
    map of a 1.5 m/s target within 67 dB (of its peak) of the exact
    mode's everywhere: no spurs. Cost on one core of the 2-core test
    machine (``fmcw bench simulate``): about 20 ms per radar for 250
    scatterers with the mm-Pose profile (13 ms with ``fast_order=0``),
    most of it the product, 3 ms the noise.

Randomness
----------
Noise is drawn from a :class:`numpy.random.Generator`: ``seed`` may be a
Generator (used as is) or an int, which is combined with ``frame_index``
(``default_rng([seed, frame_index])``) so that every frame of a run has
its own noise and the same ``(seed, frame_index)`` gives the same frame.
The noise values are the Generator's own ``standard_normal`` in float32
(numpy's float32 ziggurat) written into a reused buffer: I, then Q, of
every sample in the frame's order (a real ADC takes the values in turn).
"""

from __future__ import annotations

import math
import sys
import threading
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..boards import Board, Mounting, get_board
from ..config import RadarConfig
from ..constants import SPEED_OF_LIGHT_MPS
from ..errors import ParameterError
from .radar_equation import Frontend
from .scatterers import Scatterer

__all__ = [
    "simulate_frame",
    "if_signal",
    "static_if_signal",
    "to_adc",
    "RadarGeometry",
    "radar_geometry",
    "frame_start_s",
    "sample_times_s",
    "effective_slope_hz_per_s",
    "rng_for_frame",
    "MODES",
]

MODES = ("fast", "exact")

_TWO_PI = 2.0 * math.pi

#: The profile parts the simulator reads (:class:`fmcw.config.Timing`, :class:`~fmcw.config.Adc`,
#: :class:`~fmcw.config.Sweep`); reading one of an advanced frame raises its ConfigError.
_PARTS = ("timing", "adc", "sweep")


def _check_cfg(cfg):
    for name in _PARTS:
        try:
            getattr(cfg, name)
        except AttributeError:
            raise ParameterError(f"cfg has no property {name!r}; a RadarConfig is expected") from None
    timing, adc = cfg.timing, cfg.adc
    if int(adc.n_samples) < 1 or int(timing.n_loops) < 1 or len(timing.tx_order) < 1 or len(adc.rx_channels) < 1:
        raise ParameterError(
            f"cfg describes an empty frame: n_loops={timing.n_loops}, n_samples={adc.n_samples}, "
            f"tx_order={tuple(timing.tx_order)}, rx_channels={tuple(adc.rx_channels)}")
    if float(adc.sample_rate_hz) <= 0:
        raise ParameterError(f"sample_rate_hz = {adc.sample_rate_hz!r} is outside the allowed range (0, inf)")


def _chirp_period_s(cfg) -> float:
    return float(cfg.timing.chirp_period_s)


def effective_slope_hz_per_s(cfg, quantize: bool = False) -> float:
    """The slope the chip makes: the profile's, or rounded to the chip's LSB.

    The frequency-slope LSB of the xWR devices is ``F_base · 900 / 2^26`` per
    µs with ``F_base`` = 3.6 GHz at 77 GHz and 2.7 GHz at 60 GHz (48.279 and
    36.210 kHz/µs).

    Examples
    --------
    >>> from fmcw.config import RadarConfig
    >>> cfg = RadarConfig.default()                  # 60.012 MHz/us from 77 GHz
    >>> round(effective_slope_hz_per_s(cfg, True) / 1e12, 4)
    60.0117
    """
    slope = float(cfg.sweep.slope_hz_per_s)
    if not quantize:
        return slope
    base = 3.6e9 if float(cfg.sweep.start_frequency_hz) > 70e9 else 2.7e9
    lsb = base * 900.0 / 2.0 ** 26 * 1e6  # Hz/s
    return round(slope / lsb) * lsb


def frame_start_s(cfg, frame_index: int = 0) -> float:
    """Absolute start time of frame ``frame_index`` on the simulation clock, seconds."""
    return int(frame_index) * float(cfg.timing.frame_period_s)


def _first_sample_times(cfg, frame_index):
    """Time of sample 0 of each slot in loop 0, ``(n_slots,)``, and the loop period."""
    tc = _chirp_period_s(cfg)
    n_slots = len(cfg.timing.tx_order)
    t0 = frame_start_s(cfg, frame_index) + float(cfg.timing.idle_time_s) + float(cfg.timing.adc_start_time_s)
    return t0 + tc * np.arange(n_slots, dtype=np.float64), tc * n_slots


def sample_times_s(cfg, frame_index: int = 0) -> np.ndarray:
    """Absolute time of every ADC sample, float64 ``(n_loops, n_slots, n_samples)`` seconds."""
    first, loop_period = _first_sample_times(cfg, frame_index)
    loops = np.arange(int(cfg.timing.n_loops))[:, None, None] * loop_period
    n = np.arange(int(cfg.adc.n_samples))[None, None, :] / float(cfg.adc.sample_rate_hz)
    return first[None, :, None] + loops + n


@dataclass(frozen=True)
class RadarGeometry:
    """World positions of the antennas of one radar in the frame's order.

    Attributes
    ----------
    tx_m : (n_slots, 3) float64
        TX antenna of each TDM slot.
    rx_m : (n_rx, 3) float64
        Enabled RX antennas.
    tx_index, rx_index : tuple of int
        Board antenna indices.
    board : Board
    mounting : Mounting
    """

    tx_m: np.ndarray
    rx_m: np.ndarray
    tx_index: tuple
    rx_index: tuple
    board: Board
    mounting: Mounting


def radar_geometry(cfg, board=None, mounting=None) -> RadarGeometry:
    """Antenna positions of ``board`` placed by ``mounting``, for ``cfg``'s channels."""
    if board is None:
        board = get_board("AWR1642BOOST")
    elif isinstance(board, str):
        board = get_board(board)
    if mounting is None:
        mounting = Mounting()
    tx_index = board._check_tx(cfg.timing.tx_order)
    rx_index = board._check_rx(cfg.adc.rx_channels)
    tx = mounting.board_to_world(board.tx_positions_m()[list(tx_index)])
    rx = mounting.board_to_world(board.rx_positions_m()[list(rx_index)])
    return RadarGeometry(np.ascontiguousarray(tx), np.ascontiguousarray(rx), tx_index, rx_index, board, mounting)


def rng_for_frame(seed, frame_index: int = 0) -> np.random.Generator:
    """The noise generator of one frame (see the module notes on randomness)."""
    if isinstance(seed, np.random.Generator):
        return seed
    if seed is None:
        return np.random.default_rng()
    if int(seed) < 0 or int(frame_index) < 0:
        raise ParameterError(f"seed = {seed!r}, frame_index = {frame_index!r}: both must be >= 0")
    return np.random.default_rng([int(seed), int(frame_index)])


# --------------------------------------------------------------------------
# amplitudes


def _amplitudes(cfg, scat: Scatterer, geom: RadarGeometry, frontend: Frontend, t_mid: float):
    """Complex amplitude in ADC counts of every scatterer on every (slot, rx): ``(K, S, R)``.

    The bistatic radar equation (see :mod:`fmcw.simulate.radar_equation`)
    with the element pattern towards the board origin, the IF filters at
    each channel's beat frequency and the channel errors. Distances and the
    products are one numba kernel (a few dozen small numpy operations cost
    more than the arithmetic); the pattern and the filters are the front
    end's own methods.
    """
    pos = np.ascontiguousarray(scat.position_at(t_mid))
    lam = float(cfg.sweep.wavelength_m)
    n_k, n_slots, n_rx = pos.shape[0], geom.tx_m.shape[0], geom.rx_m.shape[0]
    d_tx = np.empty((n_k, n_slots))
    d_rx = np.empty((n_k, n_rx))
    beat_hz = np.empty((n_k, n_slots, n_rx))
    slope_per_m = effective_slope_hz_per_s(cfg, frontend.quantize_slope) / SPEED_OF_LIGHT_MPS
    _path_lengths(pos, geom.tx_m, geom.rx_m, slope_per_m, d_tx, d_rx, beat_hz)
    # direction in the board frame, from the board origin (same pattern for every element)
    gain = frontend.antenna.gain(geom.mounting.world_to_board(pos))  # (K,)
    rcs = np.where(np.isfinite(scat.rcs_dbsm), 10.0 ** (scat.rcs_dbsm / 10.0), 0.0)
    g_if = 10.0 ** (frontend.if_gain_db(cfg) / 10.0)
    # P_r · G_if · R0 = c_k / (d_tx² d_rx²)
    c_k = (frontend.tx_power_w(cfg) * gain * gain * lam * lam * rcs) / (4.0 * np.pi) ** 3 * (
        g_if * frontend.impedance_ohm)
    h = np.ascontiguousarray(frontend.if_response(cfg, beat_hz), dtype=np.float64)
    tx_g, rx_g = frontend.channel_gains(geom.board.n_tx, geom.board.n_rx)
    chan = tx_g[list(geom.tx_index)][:, None] * rx_g[list(geom.rx_index)][None, :] * frontend.counts_per_volt(cfg)
    out = np.empty((n_k, n_slots, n_rx), np.complex128)
    _amplitude_kernel(np.ascontiguousarray(c_k, dtype=np.float64), d_tx, d_rx, h,
                      np.ascontiguousarray(chan, dtype=np.complex128), out)
    return out


@njit(cache=True)
def _path_lengths(pos, txw, rxw, beat_per_m, d_tx, d_rx, beat_hz):
    """TX and RX distances of every scatterer, ``(K, S)``, ``(K, R)``, and the beat ``S (d_tx + d_rx) / c``."""
    for k in range(pos.shape[0]):
        for s in range(txw.shape[0]):
            ax = pos[k, 0] - txw[s, 0]
            ay = pos[k, 1] - txw[s, 1]
            az = pos[k, 2] - txw[s, 2]
            d_tx[k, s] = math.sqrt(ax * ax + ay * ay + az * az)
        for r in range(rxw.shape[0]):
            bx = pos[k, 0] - rxw[r, 0]
            by = pos[k, 1] - rxw[r, 1]
            bz = pos[k, 2] - rxw[r, 2]
            d_rx[k, r] = math.sqrt(bx * bx + by * by + bz * bz)
        for s in range(txw.shape[0]):
            for r in range(rxw.shape[0]):
                beat_hz[k, s, r] = beat_per_m * (d_tx[k, s] + d_rx[k, r])


@njit(cache=True)
def _amplitude_kernel(c_k, d_tx, d_rx, h, chan, out):
    """``out[k, s, r] = sqrt(c_k / (d_tx² d_rx²)) · h[k, s, r] · chan[s, r]``."""
    for k in range(out.shape[0]):
        for s in range(out.shape[1]):
            dt2 = d_tx[k, s] * d_tx[k, s]
            for r in range(out.shape[2]):
                volts = math.sqrt(c_k[k] / (dt2 * (d_rx[k, r] * d_rx[k, r]))) * h[k, s, r]
                out[k, s, r] = volts * chan[s, r]


# --------------------------------------------------------------------------
# numba kernels


@njit(cache=True)
def _phase(px, py, pz, vx, vy, vz, tref, tx, rx, t_abs, u, f0, slope):
    dt = t_abs - tref
    x = px + vx * dt
    y = py + vy * dt
    z = pz + vz * dt
    ax = x - tx[0]
    ay = y - tx[1]
    az = z - tx[2]
    bx = x - rx[0]
    by = y - rx[1]
    bz = z - rx[2]
    tau = (math.sqrt(ax * ax + ay * ay + az * az) + math.sqrt(bx * bx + by * by + bz * bz)) / SPEED_OF_LIGHT_MPS
    return 2.0 * math.pi * (f0 * tau + slope * tau * u - 0.5 * slope * tau * tau)


@njit(cache=True)
def _exact_kernel(pos, vel, tref, amp, txw, rxw, t_first, loop_period, fs, f0, slope, adc_start, out):
    n_loops, n_slots, n_rx, n_samples = out.shape
    n_k = pos.shape[0]
    c = SPEED_OF_LIGHT_MPS
    for l in range(n_loops):
        for s in range(n_slots):
            t_chirp = t_first[s] + l * loop_period
            for k in range(n_k):
                px, py, pz = pos[k, 0], pos[k, 1], pos[k, 2]
                vx, vy, vz = vel[k, 0], vel[k, 1], vel[k, 2]
                for n in range(n_samples):
                    dtn = n / fs
                    dt = t_chirp + dtn - tref[k]
                    x = px + vx * dt
                    y = py + vy * dt
                    z = pz + vz * dt
                    ax = x - txw[s, 0]
                    ay = y - txw[s, 1]
                    az = z - txw[s, 2]
                    d_t = math.sqrt(ax * ax + ay * ay + az * az)
                    u = adc_start + dtn
                    for r in range(n_rx):
                        bx = x - rxw[r, 0]
                        by = y - rxw[r, 1]
                        bz = z - rxw[r, 2]
                        tau = (d_t + math.sqrt(bx * bx + by * by + bz * bz)) / c
                        ph = 2.0 * math.pi * (f0 * tau + slope * tau * u - 0.5 * slope * tau * tau)
                        a = amp[k, s, r]
                        cph = math.cos(ph)
                        sph = math.sin(ph)
                        out[l, s, r, n] += complex(a.real * cph - a.imag * sph, a.real * sph + a.imag * cph)


@njit(cache=True)
def _quad_coeffs(p0, p1, p2, h):
    """Phase p(x) = p0 + b x + c x² through x = 0, h, 2h."""
    if h <= 0.0:
        return 0.0, 0.0
    c = (p2 - 2.0 * p1 + p0) / (2.0 * h * h)
    b = (p1 - p0) / h - c * h
    return b, c


@njit(cache=True)
def _cis_small(x):
    """``(cos x, sin x)``; a Taylor series (exact in float64) for ``|x| < 1e-3``, libm otherwise."""
    if abs(x) < 1e-3:
        x2 = x * x
        return 1.0 - x2 * (0.5 - x2 * (1.0 / 24.0)), x * (1.0 - x2 * (1.0 / 6.0 - x2 * (1.0 / 120.0)))
    return math.cos(x), math.sin(x)


@njit(cache=True)
def _fast_time_factors(pos, vel, tref, txw, rxw, t_first, loop_period, fs, f0, slope, adc_start, lb, order, n_k,
                       b_out, w_ref_out):
    """Fast-time phasors of each slot's reference channel (its TX, the RX centre) at each block's centre chirp.

    b_out (3, nb*S, N, cap) float32, C-contiguous, row ``b * S + s``: Re,
    Im, Re+Im of ``exp(j(Φ_ref(n) − Φ_ref(n_c)))`` in columns ``0..K-1``
    and, with ``order`` 1, the same times ``n − n_c`` in columns
    ``K..2K-1``; w_ref_out (nb, S, cap) float64: dΦ_ref/dn at n_c. Only
    the first ``n_k`` scatterers of the inputs are used. The phasor
    recurrence runs over all scatterers at once (the inner loop, vectorised:
    it needs the C-contiguous outputs).
    """
    n_slots = txw.shape[0]
    n_samples = b_out.shape[2]
    nb = w_ref_out.shape[0]
    n_rx = rxw.shape[0]
    n_c = 0.5 * (n_samples - 1)
    h_l = 0.5 * (lb - 1)
    rx_c = np.zeros(3)
    for i in range(3):
        for r in range(n_rx):
            rx_c[i] += rxw[r, i] / n_rx
    inv_fs = 1.0 / fs
    st = np.empty((6, n_k))  # Re z, Im z, Re w, Im w, Re q, Im q of every scatterer
    for b in range(nb):
        for s in range(n_slots):
            bs = b * n_slots + s
            t_ref0 = t_first[s] + (b * lb + h_l) * loop_period
            tx = txw[s]
            for k in range(n_k):
                px, py, pz = pos[k, 0], pos[k, 1], pos[k, 2]
                vx, vy, vz = vel[k, 0], vel[k, 1], vel[k, 2]
                tr = tref[k]
                q0 = _phase(px, py, pz, vx, vy, vz, tr, tx, rx_c, t_ref0, adc_start, f0, slope)
                q1 = _phase(px, py, pz, vx, vy, vz, tr, tx, rx_c, t_ref0 + n_c * inv_fs, adc_start + n_c * inv_fs,
                            f0, slope)
                q2 = _phase(px, py, pz, vx, vy, vz, tr, tx, rx_c, t_ref0 + 2.0 * n_c * inv_fs,
                            adc_start + 2.0 * n_c * inv_fs, f0, slope)
                bb, cc = _quad_coeffs(q0, q1, q2, n_c)
                w_ref_out[b, s, k] = bb + 2.0 * cc * n_c
                ph = q0 - q1
                st[0, k] = math.cos(ph)
                st[1, k] = math.sin(ph)
                st[2, k] = math.cos(bb + cc)
                st[3, k] = math.sin(bb + cc)
                st[4, k], st[5, k] = _cis_small(2.0 * cc)
            for n in range(n_samples):
                for k in range(n_k):
                    x = st[0, k]
                    y = st[1, k]
                    b_out[0, bs, n, k] = x
                    b_out[1, bs, n, k] = y
                    b_out[2, bs, n, k] = x + y
                    u = st[2, k]
                    v = st[3, k]
                    st[0, k] = x * u - y * v
                    st[1, k] = x * v + y * u
                    c = st[4, k]
                    d = st[5, k]
                    st[2, k] = u * c - v * d
                    st[3, k] = u * d + v * c
                if order >= 1:
                    dn = np.float32(n - n_c)
                    for p in range(3):
                        for k in range(n_k):
                            b_out[p, bs, n, n_k + k] = b_out[p, bs, n, k] * dn


@njit(cache=True)
def _slow_time_factors(pos, vel, tref, amp, txw, rxw, t_first, loop_period, fs, f0, slope, adc_start, n_samples,
                       n_loops, lb, order, n_k, w_ref, a_out):
    """Slow-time x channel phasors at the centre sample, ``amp · exp(jΦ(l, s, r, n_c))``.

    One quadratic phase over the frame per (scatterer, slot, rx) (exact for
    straight-line motion up to the cubic term of the range). a_out
    (3, nb*S, Lb*R, cap) float32, C-contiguous, row ``b * S + s``, line
    ``i * R + r`` for loop ``b * Lb + i``: Re, Im, Re+Im in columns
    ``0..K-1``; with ``order`` 1, the same of ``a · j (ω(l, s, r) −
    ω_ref(block, slot))`` in columns ``K..2K-1``. w_ref (nb, S, cap). The
    recurrence over loops runs over all scatterers at once (the inner,
    vectorised loop).
    """
    n_slots = txw.shape[0]
    n_rx = rxw.shape[0]
    nb = w_ref.shape[0]
    n_pad = nb * lb
    n_c = 0.5 * (n_samples - 1)
    h_l = 0.5 * (n_loops - 1)
    inv_fs = 1.0 / fs
    u_c = adc_start + n_c * inv_fs
    dts = 0.5 * inv_fs
    st = np.empty((6, n_rx, n_k))  # Re z, Im z, Re w, Im w, Re q, Im q
    oc = np.zeros((3, n_rx, n_k))  # order 1: ω(l) = oc0 + oc1 l + oc2 l²
    om = np.zeros(3)
    for s in range(n_slots):
        t_s0 = t_first[s] + n_c * inv_fs
        for r in range(n_rx):
            for k in range(n_k):
                px, py, pz = pos[k, 0], pos[k, 1], pos[k, 2]
                vx, vy, vz = vel[k, 0], vel[k, 1], vel[k, 2]
                tr = tref[k]
                a = amp[k, s, r]
                p0 = _phase(px, py, pz, vx, vy, vz, tr, txw[s], rxw[r], t_s0, u_c, f0, slope)
                p1 = _phase(px, py, pz, vx, vy, vz, tr, txw[s], rxw[r], t_s0 + h_l * loop_period, u_c, f0, slope)
                p2 = _phase(px, py, pz, vx, vy, vz, tr, txw[s], rxw[r], t_s0 + 2.0 * h_l * loop_period, u_c, f0,
                            slope)
                bl, cl = _quad_coeffs(p0, p1, p2, h_l)
                z = a * complex(math.cos(p0), math.sin(p0))
                st[0, r, k] = z.real
                st[1, r, k] = z.imag
                st[2, r, k] = math.cos(bl + cl)
                st[3, r, k] = math.sin(bl + cl)
                st[4, r, k], st[5, r, k] = _cis_small(2.0 * cl)
                if order >= 1:
                    for j in range(3):
                        tj = t_s0 + j * h_l * loop_period
                        om[j] = (_phase(px, py, pz, vx, vy, vz, tr, txw[s], rxw[r], tj + dts, u_c + dts, f0, slope)
                                 - _phase(px, py, pz, vx, vy, vz, tr, txw[s], rxw[r], tj - dts, u_c - dts, f0, slope))
                    oc[0, r, k] = om[0]
                    oc[1, r, k], oc[2, r, k] = _quad_coeffs(om[0], om[1], om[2], h_l)
        for l in range(n_pad):
            b = l // lb
            i = l - b * lb
            bs = b * n_slots + s
            for r in range(n_rx):
                m = i * n_rx + r
                if order >= 1:
                    for k in range(n_k):
                        x = st[0, r, k]
                        y = st[1, r, k]
                        d = oc[0, r, k] + oc[1, r, k] * l + oc[2, r, k] * l * l - w_ref[b, s, k]
                        a_out[0, bs, m, n_k + k] = -y * d
                        a_out[1, bs, m, n_k + k] = x * d
                        a_out[2, bs, m, n_k + k] = (x - y) * d
                for k in range(n_k):
                    x = st[0, r, k]
                    y = st[1, r, k]
                    a_out[0, bs, m, k] = x
                    a_out[1, bs, m, k] = y
                    a_out[2, bs, m, k] = x + y
                    u = st[2, r, k]
                    v = st[3, r, k]
                    st[0, r, k] = x * u - y * v
                    st[1, r, k] = x * v + y * u
                    c = st[4, r, k]
                    e = st[5, r, k]
                    st[2, r, k] = u * c - v * e
                    st[3, r, k] = u * e + v * c


_WORKSPACE = threading.local()


def _buffer(name, shape, dtype=np.float32, grow_axis=None):
    """A reusable C-contiguous scratch array of this thread (fresh large arrays cost page faults every frame).

    With ``grow_axis``, the buffer's length along that axis is a capacity:
    at least the asked length, rounded up to a multiple of 64 and never
    shrunk; the whole buffer is returned (callers slice it). Valid until the
    next call with the same name; never returned to callers.
    """
    cache = getattr(_WORKSPACE, "arrays", None)
    if cache is None:
        cache = _WORKSPACE.arrays = {}
    want = [int(v) for v in shape]
    arr = cache.get(name)
    if grow_axis is not None:
        have = arr.shape[grow_axis] if arr is not None and arr.ndim == len(want) else 0
        want[grow_axis] = max(have, -(-max(want[grow_axis], 1) // 64) * 64)
    if arr is None or arr.shape != tuple(want) or arr.dtype != dtype:
        arr = np.empty(want, dtype)
        cache[name] = arr
    return arr


@njit(cache=True, fastmath={"reassoc", "contract"})
def _gauss_product(a, b, n_k, out):
    """Σ_k A[m, k] · B[n, k] for complex A, B given as Gauss parts, into (Re, Im).

    a (3, G, M, cap) and b (3, G, N, cap) float32, C-contiguous: (Re, Im,
    Re + Im) of the factors in columns ``0..n_k-1``; out (2, G, M, N)
    float32: ``Re = P0 − P1``, ``Im = P2 − P0 − P1`` with ``Pp = a[p] · b[p]ᵀ``
    (three real products instead of four). Register-blocked 2 × 4 dot
    products over the contiguous k axis; ``reassoc`` lets LLVM vectorise
    the sums (a BLAS reorders them too). Single-threaded by construction: a
    multi-threaded BLAS on a busy machine stalls for whole time slices.
    """
    n_groups = a.shape[1]
    n_m = a.shape[2]
    n_n = b.shape[2]
    m_end = n_m - n_m % 2
    n_end = n_n - n_n % 4
    acc = np.empty((3, 2, 4), np.float32)
    for g in range(n_groups):
        for m0 in range(0, m_end, 2):
            for n0 in range(0, n_end, 4):
                for p in range(3):
                    c00 = c01 = c02 = c03 = c10 = c11 = c12 = c13 = np.float32(0.0)
                    for k in range(n_k):
                        a0 = a[p, g, m0, k]
                        a1 = a[p, g, m0 + 1, k]
                        b0 = b[p, g, n0, k]
                        b1 = b[p, g, n0 + 1, k]
                        b2 = b[p, g, n0 + 2, k]
                        b3 = b[p, g, n0 + 3, k]
                        c00 += a0 * b0
                        c01 += a0 * b1
                        c02 += a0 * b2
                        c03 += a0 * b3
                        c10 += a1 * b0
                        c11 += a1 * b1
                        c12 += a1 * b2
                        c13 += a1 * b3
                    acc[p, 0, 0] = c00
                    acc[p, 0, 1] = c01
                    acc[p, 0, 2] = c02
                    acc[p, 0, 3] = c03
                    acc[p, 1, 0] = c10
                    acc[p, 1, 1] = c11
                    acc[p, 1, 2] = c12
                    acc[p, 1, 3] = c13
                for i in range(2):
                    for j in range(4):
                        t0 = acc[0, i, j]
                        t1 = acc[1, i, j]
                        out[0, g, m0 + i, n0 + j] = t0 - t1
                        out[1, g, m0 + i, n0 + j] = acc[2, i, j] - t0 - t1
        # edges (odd M, N not a multiple of 4): plain dot products
        for m in range(n_m):
            n_start = n_end if m < m_end else 0
            for n in range(n_start, n_n):
                t0 = np.float32(0.0)
                t1 = np.float32(0.0)
                t2 = np.float32(0.0)
                for k in range(n_k):
                    t0 += a[0, g, m, k] * b[0, g, n, k]
                    t1 += a[1, g, m, k] * b[1, g, n, k]
                    t2 += a[2, g, m, k] * b[2, g, n, k]
                out[0, g, m, n] = t0 - t1
                out[1, g, m, n] = t2 - t0 - t1


def _zeros(shape):
    """A reusable read-only float32 array of zeros of this thread."""
    arr = getattr(_WORKSPACE, "zeros", None)
    if arr is None or arr.shape != tuple(shape):
        arr = _WORKSPACE.zeros = np.zeros(shape, np.float32)
        arr.flags.writeable = False
    return arr


_LITTLE_ENDIAN = sys.byteorder == "little"


@njit(cache=True)
def _iq_counts(t0, t1, t2, gauss, n_i, n_q, iq_g, iq_cos, iq_sin, dcr, dci, lo_f, hi_f):
    """One complex sample to (I, Q) counts: parts -> + noise -> IQ imbalance -> DC -> round, clip (int32)."""
    if gauss:
        i_v = t0 - t1 + n_i
        q_v = t2 - t0 - t1 + n_q
    else:
        i_v = t0 + n_i
        q_v = t1 + n_q
    q2 = iq_g * (q_v * iq_cos + i_v * iq_sin)
    ci = np.int32(min(max(np.floor(i_v + dcr + 0.5), lo_f), hi_f))
    cq = np.int32(min(max(np.floor(q2 + dci + 0.5), lo_f), hi_f))
    return ci, cq


@njit(cache=True)
def _adc_complex(parts, noise_i, noise_q, noise_sigma, iq_g, iq_cos, iq_sin, dc, lo, hi, out):
    """signal (counts) + complex noise -> IQ imbalance -> DC -> round, clip -> int16 (I, Q).

    parts (2 or 3, nb, S, Lb, R, N), C-contiguous: (Re, Im), or Gauss parts
    with Re = p0 - p1, Im = p2 - p0 - p1; loop l = b * Lb + i (loops past
    out's n_loops are padding). noise_i, noise_q (n_loops, S, R, N):
    standard normal values, scaled by noise_sigma (zeros for no noise).
    out: int16 (n_loops, S, R, N, 2). Rounding and clipping stay in
    floating point until the final cast; no array views inside the loops
    (each would cost reference counting).
    """
    n_parts, nb, n_slots, lb, n_rx, n_samples = parts.shape
    q_part = n_parts - 1
    gauss = n_parts == 3
    lo_f = np.float64(lo)
    hi_f = np.float64(hi)
    for l in range(out.shape[0]):
        b = l // lb
        i = l - b * lb
        for s in range(n_slots):
            for r in range(n_rx):
                dcr = dc[r].real
                dci = dc[r].imag
                for n in range(n_samples):
                    ci, cq = _iq_counts(np.float64(parts[0, b, s, i, r, n]), np.float64(parts[1, b, s, i, r, n]),
                                        np.float64(parts[q_part, b, s, i, r, n]), gauss,
                                        noise_sigma * np.float64(noise_i[l, s, r, n]),
                                        noise_sigma * np.float64(noise_q[l, s, r, n]),
                                        iq_g, iq_cos, iq_sin, dcr, dci, lo_f, hi_f)
                    out[l, s, r, n, 0] = np.int16(ci)
                    out[l, s, r, n, 1] = np.int16(cq)


@njit(cache=True)
def _adc_complex_packed(parts, noise_i, noise_q, noise_sigma, iq_g, iq_cos, iq_sin, dc, lo, hi, out):
    """:func:`_adc_complex` into the int32 view (n_loops, S, R, N) of the int16 (..., 2) output.

    Little-endian machines only: each sample is stored as ``I | Q << 16``,
    one contiguous store (the loop vectorises; interleaved int16 stores do not).
    """
    n_parts, nb, n_slots, lb, n_rx, n_samples = parts.shape
    q_part = n_parts - 1
    gauss = n_parts == 3
    lo_f = np.float64(lo)
    hi_f = np.float64(hi)
    for l in range(out.shape[0]):
        b = l // lb
        i = l - b * lb
        for s in range(n_slots):
            for r in range(n_rx):
                dcr = dc[r].real
                dci = dc[r].imag
                for n in range(n_samples):
                    ci, cq = _iq_counts(np.float64(parts[0, b, s, i, r, n]), np.float64(parts[1, b, s, i, r, n]),
                                        np.float64(parts[q_part, b, s, i, r, n]), gauss,
                                        noise_sigma * np.float64(noise_i[l, s, r, n]),
                                        noise_sigma * np.float64(noise_q[l, s, r, n]),
                                        iq_g, iq_cos, iq_sin, dcr, dci, lo_f, hi_f)
                    out[l, s, r, n] = (ci & 0xFFFF) | (cq << 16)


@njit(cache=True)
def _adc_real(parts, noise, noise_sigma, dc, lo, hi, out):
    """Real ADC: ``√2 · Re`` of the signal + noise (n_loops, S, R, N) -> DC -> round, clip -> int16."""
    n_parts, nb, n_slots, lb, n_rx, n_samples = parts.shape
    im_part = n_parts - 2  # Gauss parts: Re = p0 - p1; (Re, Im): Re = p0 (minus 0 times p0)
    im_w = 1.0 if n_parts == 3 else 0.0
    root2 = math.sqrt(2.0)
    lo_f = np.float64(lo)
    hi_f = np.float64(hi)
    for l in range(out.shape[0]):
        b = l // lb
        i = l - b * lb
        for s in range(n_slots):
            for r in range(n_rx):
                dcr = dc[r].real
                for n in range(n_samples):
                    x = np.float64(parts[0, b, s, i, r, n])
                    if im_w > 0.0:
                        x -= np.float64(parts[im_part, b, s, i, r, n])
                    x = x * root2 + noise_sigma * np.float64(noise[l, s, r, n])
                    out[l, s, r, n] = np.int16(np.int32(min(max(np.floor(x + dcr + 0.5), lo_f), hi_f)))


# --------------------------------------------------------------------------
# public functions


def _prepare(cfg, scatterers, board, mounting, frontend, frame_index):
    _check_cfg(cfg)
    if not isinstance(scatterers, Scatterer):
        if isinstance(scatterers, (list, tuple)):
            scatterers = Scatterer.concatenate(scatterers)
        else:
            raise ParameterError(f"scatterers must be a Scatterer (or a list of them); got {type(scatterers).__name__}")
    frontend = Frontend() if frontend is None else frontend
    geom = radar_geometry(cfg, board, mounting)
    t_first, loop_period = _first_sample_times(cfg, frame_index)
    n_loops = int(cfg.timing.n_loops)
    t_mid = float(t_first[0] + 0.5 * n_loops * loop_period)
    if len(scatterers):
        amp = _amplitudes(cfg, scatterers, geom, frontend, t_mid)
        keep = np.any(np.abs(amp) > 0, axis=(1, 2))
        if not np.all(keep):
            scatterers = scatterers.select(keep)
            amp = amp[keep]
    else:
        amp = np.zeros((0, len(geom.tx_index), len(geom.rx_index)), np.complex128)
    return cfg, scatterers, frontend, geom, t_first, loop_period, np.ascontiguousarray(amp)


def _add_complex(parts, signal):
    """Add a complex signal to (Re, Im) or Gauss parts, in place (they are fresh arrays)."""
    if parts.shape[0] == 3:
        parts[0] += signal.real
        parts[2] += signal.real + signal.imag
    else:
        parts[0] += signal.real
        parts[1] += signal.imag
    return parts


def _synthesize(cfg, scatterers, board, mounting, frame_index, mode, frontend, loops_per_block, fast_order):
    """Noise-free IF in counts as (parts, geometry).

    parts is (2, nb, Lb, S, R, N) = (Re, Im), loop ``b * Lb + i``, possibly
    padded past n_loops (fast mode: a view of the thread's product buffer,
    valid until the next call); :func:`_adc` and :func:`_combine` also take
    (3, ...) Gauss parts (Re = p0 - p1, Im = p2 - p0 - p1).
    """
    if mode not in MODES:
        raise ParameterError(f"mode = {mode!r} is not one of {MODES}")
    if fast_order not in (0, 1):
        raise ParameterError(f"fast_order = {fast_order!r} is not one of (0, 1)")
    lb = int(loops_per_block)
    if lb < 1:
        raise ParameterError(f"loops_per_block = {loops_per_block!r} is outside the allowed range [1, n_loops]")
    cfg, scat, frontend, geom, t_first, loop_period, amp = _prepare(cfg, scatterers, board, mounting, frontend,
                                                                     frame_index)
    n_loops, n_samples = int(cfg.timing.n_loops), int(cfg.adc.n_samples)
    n_slots, n_rx = len(geom.tx_index), len(geom.rx_index)
    fs = float(cfg.adc.sample_rate_hz)
    f0 = float(cfg.sweep.start_frequency_hz)
    slope = effective_slope_hz_per_s(cfg, frontend.quantize_slope)
    adc_start = float(cfg.timing.adc_start_time_s)
    shape = (n_loops, n_slots, n_rx, n_samples)
    if len(scat) == 0:
        parts = np.zeros((2, 1) + shape)
    elif mode == "exact":
        out = np.zeros(shape, np.complex128)
        _exact_kernel(scat.position_m, scat.velocity_mps, scat.time_s, amp, geom.tx_m, geom.rx_m, t_first,
                      loop_period, fs, f0, slope, adc_start, out)
        parts = np.stack([out.real, out.imag])[:, None]
    else:
        lb = min(lb, n_loops)
        nb = -(-n_loops // lb)
        k = len(scat)
        kc = k * (1 + int(fast_order))  # order 1: [A, A1] · [B; B ⊙ (n - n_c)] in one product
        m = lb * n_rx
        # full C-contiguous buffers (the kernels vectorise over their last axis); columns 0..kc-1 are used
        a = _buffer("a", (3, nb * n_slots, m, kc), grow_axis=3)
        b = _buffer("b", (3, nb * n_slots, n_samples, kc), grow_axis=3)
        w_ref = _buffer("w_ref", (nb, n_slots, k), np.float64, grow_axis=2)
        _fast_time_factors(scat.position_m, scat.velocity_mps, scat.time_s, geom.tx_m, geom.rx_m, t_first,
                           loop_period, fs, f0, slope, adc_start, lb, int(fast_order), k, b, w_ref)
        _slow_time_factors(scat.position_m, scat.velocity_mps, scat.time_s, amp, geom.tx_m, geom.rx_m, t_first,
                           loop_period, fs, f0, slope, adc_start, n_samples, n_loops, lb, int(fast_order), k, w_ref,
                           a)
        t = _buffer("t", (2, nb * n_slots, m, n_samples))
        _gauss_product(a, b, kc, t)
        # (2, nb*S, Lb*R, N) -> (2, nb, Lb, S, R, N) view
        parts = t.reshape(2, nb, n_slots, lb, n_rx, n_samples).transpose(0, 1, 3, 2, 4, 5)
    if frontend.leakage_dbfs is not None:
        leak = _leakage(cfg, frontend, geom, f0, slope)
        parts = _add_complex(parts.astype(np.float64), leak)  # a copy, leakage added
    return parts, geom


def static_if_signal(cfg, scatterers, board=None, mounting=None, frontend: Frontend | None = None) -> np.ndarray:
    """Noise-free IF of static points: the same on every loop and frame, ``(n_slots, n_rx, n_samples)``.

    Exact per-sample delays, computed for one loop (static points give the
    same chirp every loop). Add it to every loop of :func:`if_signal`.
    """
    if not isinstance(scatterers, Scatterer):
        raise ParameterError(f"scatterers must be a Scatterer; got {type(scatterers).__name__}")
    if len(scatterers) and np.any(scatterers.velocity_mps != 0):
        raise ParameterError("static_if_signal needs static points (zero velocity)")
    cfg, scat, frontend, geom, t_first, loop_period, amp = _prepare(cfg, scatterers, board, mounting, frontend, 0)
    out = np.zeros((1, len(geom.tx_index), len(geom.rx_index), int(cfg.adc.n_samples)), np.complex128)
    if len(scat):
        _exact_kernel(scat.position_m, scat.velocity_mps, scat.time_s, amp, geom.tx_m, geom.rx_m, t_first,
                      loop_period, float(cfg.adc.sample_rate_hz), float(cfg.sweep.start_frequency_hz),
                      effective_slope_hz_per_s(cfg, frontend.quantize_slope), float(cfg.timing.adc_start_time_s), out)
    return out[0]


def _combine(parts, n_loops):
    """complex128 ``(n_loops, S, R, N)`` signal from (Re, Im) or Gauss parts."""
    p = parts.astype(np.float64)
    p = p.reshape((p.shape[0], p.shape[1] * p.shape[2]) + p.shape[3:])[:, :n_loops]
    out = np.empty(p.shape[1:], np.complex128)
    if p.shape[0] == 3:
        out.real = p[0] - p[1]
        out.imag = p[2] - p[0] - p[1]
    else:
        out.real = p[0]
        out.imag = p[1]
    return out


def if_signal(cfg, scatterers, board=None, mounting=None, frame_index: int = 0, mode: str = "fast",
              frontend: Frontend | None = None, loops_per_block: int = 16, fast_order: int = 1) -> np.ndarray:
    """Noise-free complex IF of one frame, in ADC counts, before quantisation.

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig
        Chirp profile (timing, slope, sampling, channels).
    scatterers : Scatterer
        World-frame points (see :class:`Scatterer` for their motion).
    board : fmcw.boards.Board or str, optional
        Antenna geometry, default AWR1642BOOST.
    mounting : fmcw.boards.Mounting, optional
        Where the board sits, default at the origin looking along +y.
    frame_index : int
        Frame number; frame ``k`` starts at ``k * cfg.timing.frame_period_s``.
    mode : {"fast", "exact"}
    frontend : Frontend, optional
        Powers, gains, ADC scale and channel errors (default ideal).
    loops_per_block : int
        Fast mode: loops that share one fast-time phasor.
    fast_order : {0, 1}
        Fast mode: 1 (default) adds the first-order fast-time/slow-time
        coupling; 0 is about 1.6 times as fast but puts Doppler spurs
        every ``n_loops / loops_per_block`` bins beside moving targets.

    Returns
    -------
    numpy.ndarray
        complex128 ``(n_loops, n_slots, n_rx, n_samples)``; the TX-RX
        leakage of the front end is included, noise and DC are not.
    """
    parts, _ = _synthesize(cfg, scatterers, board, mounting, frame_index, mode, frontend, loops_per_block,
                           fast_order)
    return _combine(parts, int(cfg.timing.n_loops))


def _leakage(cfg, frontend, geom, f0, slope):
    """Static TX-to-RX coupling: the same return on every chirp, ``(S, R, N)`` counts."""
    n = np.arange(int(cfg.adc.n_samples))
    u = float(cfg.timing.adc_start_time_s) + n / float(cfg.adc.sample_rate_hz)
    tau = 2.0 * float(frontend.leakage_range_m) / SPEED_OF_LIGHT_MPS
    ph = _TWO_PI * (f0 * tau + slope * tau * u - 0.5 * slope * tau * tau)
    full = 2.0 ** (int(cfg.adc.adc_bits) - 1)
    amp = full * 10.0 ** (float(frontend.leakage_dbfs) / 20.0)
    tx_g, rx_g = frontend.channel_gains(geom.board.n_tx, geom.board.n_rx)
    chan = tx_g[list(geom.tx_index)][:, None] * rx_g[list(geom.rx_index)][None, :]
    return amp * chan[:, :, None] * np.exp(1j * ph)[None, None, :]


def _adc(parts, cfg, frontend, noise, rng, rx_index, n_loops=None):
    """``parts`` to int16 ADC codes of ``n_loops`` loops (default the frame's, ``cfg.timing.n_loops``)."""
    bits = int(cfg.adc.adc_bits)
    if not 2 <= bits <= 16:
        raise ParameterError(f"adc_bits = {bits!r} is outside the allowed range [2, 16]")
    lo, hi = -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    n_rx = parts.shape[4]
    if rx_index is None:
        rx_index = tuple(range(n_rx))
    if len(rx_index) != n_rx:
        raise ParameterError(f"rx_index has {len(rx_index)} entries; the signal has {n_rx} RX")
    dc_n = len(frontend.dc_offset_counts) if np.ndim(frontend.dc_offset_counts) else max(rx_index) + 1
    dc = np.ascontiguousarray(frontend.dc_offsets(dc_n)[list(rx_index)], dtype=np.complex128)
    noise_rms = frontend.noise_rms_counts(cfg) if noise else 0.0
    shape = (int(cfg.timing.n_loops if n_loops is None else n_loops),) + parts.shape[3:]
    if parts.shape[1] * parts.shape[2] < shape[0]:
        raise ParameterError(f"signal has {parts.shape[1] * parts.shape[2]} loops; n_loops = {shape[0]}")
    # (P, nb, Lb, S, R, N) -> (P, nb, S, Lb, R, N): the fast mode's product layout, C-contiguous (no copy)
    parts = np.ascontiguousarray(parts.transpose(0, 1, 3, 2, 4, 5))
    complex_adc = bool(cfg.adc.complex_adc)
    n_values = int(np.prod(shape))
    if noise_rms > 0.0:
        # complex: plane 0 is I, plane 1 is Q; real: both planes, flattened
        # numpy's float32 ziggurat, straight into the reused buffer (no temporary)
        noise = _buffer("noise", (2, n_values if complex_adc else (n_values + 1) // 2))
        rng.standard_normal(dtype=np.float32, out=noise)
    else:
        noise = _zeros((2, n_values))
    if complex_adc:
        out = np.empty(shape + (2,), np.int16)
        g = 10.0 ** (float(frontend.iq_gain_imbalance_db) / 20.0)
        ph = math.radians(float(frontend.iq_phase_imbalance_deg))
        kernel, target = (_adc_complex_packed, out.view(np.int32)[..., 0]) if _LITTLE_ENDIAN else (_adc_complex, out)
        kernel(parts, noise[0, :n_values].reshape(shape), noise[1, :n_values].reshape(shape),
               noise_rms / math.sqrt(2.0), g, math.cos(ph), math.sin(ph), dc, lo, hi, target)
    else:
        out = np.empty(shape, np.int16)
        _adc_real(parts, noise.reshape(-1)[:n_values].reshape(shape), noise_rms, dc, lo, hi, out)
    return out


def to_adc(signal_counts, cfg, frontend: Frontend | None = None, noise: bool = True, rng=None,
           rx_index=None) -> np.ndarray:
    """Thermal noise, IQ imbalance, DC offset, rounding and int16 clipping.

    Parameters
    ----------
    signal_counts : numpy.ndarray
        complex ``(n_loops, n_slots, n_rx, n_samples)`` from :func:`if_signal`.
    cfg : RadarConfig
        Sample rate, ADC bits and complex or real ADC (``cfg.adc``), RX gain (``cfg.sweep``); the signal's
        own loops are kept.
    frontend : Frontend, optional
    noise : bool
        Add thermal noise ``k·T·F·Fs`` times the IF gain (real ADC: ``Fs/2``).
    rng : numpy.random.Generator or int, optional
    rx_index : sequence of int, optional
        Board RX index of each channel (for per-RX DC offsets), default ``0..n_rx-1``.

    Returns
    -------
    numpy.ndarray
        int16 ``(..., n_samples, 2)`` with (I, Q) for a complex ADC;
        ``(..., n_samples)`` for a real ADC (``√2·Re`` of the complex IF).

    Examples
    --------
    >>> from fmcw.config import RadarConfig
    >>> cfg = RadarConfig.default()          # 16-bit complex ADC
    >>> x = np.full((1, 1, 1, 2), 1e6 + 0.4j)
    >>> to_adc(x, cfg, noise=False).tolist()
    [[[[[32767, 0], [32767, 0]]]]]
    """
    frontend = Frontend() if frontend is None else frontend
    sig = np.asarray(signal_counts)
    if sig.ndim != 4:
        raise ParameterError(f"signal_counts has shape {sig.shape}; expected (n_loops, n_slots, n_rx, n_samples)")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    parts = np.stack([sig.real, sig.imag]).astype(np.float64)[:, None]
    return _adc(parts, cfg, frontend, noise, rng, rx_index, n_loops=sig.shape[0])


def simulate_frame(cfg, scatterers, board=None, mounting=None, frame_index: int = 0, mode: str = "fast",
                   noise: bool = True, seed=None, frontend: Frontend | None = None, loops_per_block: int = 16,
                   fast_order: int = 1) -> np.ndarray:
    """One frame of int16 ADC data, as a DCA1000 would record it.

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig
    scatterers : Scatterer
        World-frame points.
    board, mounting : optional
        Antenna geometry (default AWR1642BOOST) and its placement (default
        origin, boresight +y).
    frame_index : int
        Frame number on the simulation clock.
    mode : {"fast", "exact"}
        See the module notes.
    noise : bool
        Thermal noise on (default) or off (rounding still applies).
    seed : int, numpy.random.Generator or None
        Noise seed; an int is combined with ``frame_index``.
    frontend : Frontend, optional
        Front-end model and imperfections (default ideal, 12.5 dBm TX,
        15 dB NF, 0.5 V full scale).
    loops_per_block, fast_order : int
        Fast-mode accuracy knobs, see :func:`if_signal`.

    Returns
    -------
    numpy.ndarray
        int16 ``(n_loops, n_slots, n_rx, n_samples, 2)`` with (I, Q) for a
        complex ADC; int16 ``(n_loops, n_slots, n_rx, n_samples)`` for a
        real ADC.
    """
    frontend = Frontend() if frontend is None else frontend
    parts, geom = _synthesize(cfg, scatterers, board, mounting, frame_index, mode, frontend, loops_per_block,
                              fast_order)
    return _adc(parts, cfg, frontend, noise, rng_for_frame(seed, frame_index), geom.rx_index)
