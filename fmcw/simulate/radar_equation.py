"""Amplitudes and noise: the radar equation, antenna patterns, the receiver.

Conventions (shared by the simulator and its tests):

- Received power of a point of RCS σ seen from TX at range R_t and RX at
  range R_r (bistatic form of the radar equation)::

      P_r = P_t · G_t(θ_t) · G_r(θ_r) · λ² · σ / ((4π)³ · R_t² · R_r²)

- The IF chain has power gain ``G_if`` (the profile's ``rxGain``, dB) from
  the antenna port to the ADC input, into a reference impedance ``R0``.
  A complex IF sample of a point then has ``|s|² = P_r · G_if · R0`` (V²),
  i.e. I and Q each carry half of that power.
- Thermal noise at the ADC input, complex sampling at ``Fs``:
  ``E|n|² = k·T·F·Fs · G_if · R0`` (V²), split equally over I and Q.
  Real sampling: ``E[n²] = k·T·F·(Fs/2) · G_if · R0`` and the real IF of a
  point is ``√2 · Re(s)`` (same power as the complex ``s``), so the SNR
  after an FFT is the same for both.
- The ADC maps ``±adc_full_scale_v`` (per I or Q rail) to
  ``±2^(adc_bits-1)`` counts, rounds to the nearest integer and clips.

The antenna model is a cosine-power element pattern,
``G(az, el) = G0 · cos(az)^q_h · cos(el)^q_v`` in the board frame (zero
behind the board, floored at ``backlobe_db``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..constants import BOLTZMANN_J_PER_K
from ..errors import ParameterError

__all__ = [
    "BOLTZMANN_J_PER_K",
    "AntennaPattern",
    "Frontend",
    "received_power_w",
    "thermal_noise_power_w",
    "dbm_to_w",
    "w_to_dbm",
    "cos_power_exponent",
]

# BOLTZMANN_J_PER_K lives in fmcw.constants; re-exported here.


def dbm_to_w(dbm):
    """dBm to watts. ``dbm_to_w(30.0) == 1.0``."""
    return 10.0 ** ((np.asarray(dbm, dtype=np.float64) - 30.0) / 10.0)


def w_to_dbm(w):
    """Watts to dBm."""
    return 10.0 * np.log10(np.asarray(w, dtype=np.float64)) + 30.0


def cos_power_exponent(half_power_angle_deg: float) -> float:
    """Exponent ``q`` with ``cos(θ)^q = 1/2`` at ``θ = half_power_angle_deg``.

    Examples
    --------
    >>> round(cos_power_exponent(60.0), 6)
    1.0
    """
    a = float(half_power_angle_deg)
    if not 0.0 < a < 90.0:
        raise ParameterError(f"half_power_angle_deg = {a!r} is outside the allowed range (0, 90)")
    return float(np.log(0.5) / np.log(np.cos(np.deg2rad(a))))


def received_power_w(tx_power_w, gain_tx, gain_rx, wavelength_m, rcs_m2, range_tx_m, range_rx_m):
    """Bistatic radar equation, linear units; broadcasts.

    Examples
    --------
    >>> p = received_power_w(1.0, 1.0, 1.0, 4 * np.pi, 1.0, 1.0, 1.0)
    >>> bool(np.isclose(p, 1 / (4 * np.pi)))
    True
    """
    lam = np.asarray(wavelength_m, dtype=np.float64)
    return (np.asarray(tx_power_w, dtype=np.float64) * gain_tx * gain_rx * lam * lam * rcs_m2
            / ((4.0 * np.pi) ** 3 * np.square(range_tx_m) * np.square(range_rx_m)))


def thermal_noise_power_w(bandwidth_hz, noise_figure_db=15.0, temperature_k=290.0):
    """``k·T·F·B`` in watts (referred to the receiver input).

    Examples
    --------
    >>> round(float(w_to_dbm(thermal_noise_power_w(1.0, 0.0))), 2)
    -173.98
    """
    return BOLTZMANN_J_PER_K * float(temperature_k) * 10.0 ** (float(noise_figure_db) / 10.0) * float(bandwidth_hz)


@dataclass(frozen=True)
class AntennaPattern:
    """Cosine-power element pattern of one patch (TX and RX alike).

    Parameters
    ----------
    peak_gain_dbi : float
        Boresight gain.
    q_horizontal, q_vertical : float
        Exponents of ``cos(az)`` and ``cos(el)`` in the board frame.
    backlobe_db : float
        Gain floor relative to the peak (behind the board and far off axis).
    """

    peak_gain_dbi: float = 10.5
    q_horizontal: float = cos_power_exponent(50.0)
    q_vertical: float = cos_power_exponent(20.0)
    backlobe_db: float = -30.0

    def gain(self, direction_board) -> np.ndarray:
        """Linear gain towards unit (or any non-zero) vectors ``(..., 3)`` in the board frame."""
        d = np.asarray(direction_board, dtype=np.float64)
        norm = np.linalg.norm(d, axis=-1)
        norm = np.where(norm > 0, norm, 1.0)
        x, y = d[..., 0] / norm, d[..., 1] / norm  # the vertical component enters through hypot(x, y)
        horiz = np.hypot(x, y)
        cos_el = horiz
        cos_az = np.where(horiz > 0, y / np.where(horiz > 0, horiz, 1.0), 0.0)
        pattern = np.clip(cos_az, 0.0, None) ** self.q_horizontal * np.clip(cos_el, 0.0, None) ** self.q_vertical
        floor = 10.0 ** (self.backlobe_db / 10.0)
        return 10.0 ** (self.peak_gain_dbi / 10.0) * np.maximum(pattern, floor)

    def to_json_dict(self) -> dict:
        return {"peak_gain_dbi": self.peak_gain_dbi, "q_horizontal": self.q_horizontal,
                "q_vertical": self.q_vertical, "backlobe_db": self.backlobe_db}


#: Maximum TX output power of the 77 GHz xWR devices, dBm (datasheets: 12.5 dBm);
#: the profile's txOutPower field backs off from it.
DEFAULT_MAX_TX_POWER_DBM = 12.5


@dataclass(frozen=True)
class Frontend:
    """The analogue front end and ADC of one radar, and its imperfections.

    Every field has an ideal default except thermal noise, which is always
    modelled (switch it off per frame with ``noise=False``).

    Parameters
    ----------
    tx_power_dbm : float, optional
        Power of each TX antenna. Default: ``max_tx_power_dbm`` minus the
        profile's txOutPower back-off (0 dB when the configuration has none).
    max_tx_power_dbm : float
        Used with the back-off, default 12.5 dBm.
    noise_figure_db : float
        Receiver noise figure (xWR16xx datasheet: 14-15 dB).
    temperature_k : float
        Noise temperature, default 290 K.
    rx_gain_db : float, optional
        IF power gain antenna-to-ADC; default the profile's ``rxGain``.
    adc_full_scale_v : float
        Peak voltage of one I or Q rail that maps to ``2^(adc_bits-1)``.
    impedance_ohm : float
        Reference impedance ``R0`` for power-to-voltage.
    antenna : AntennaPattern
        Element pattern of every TX and RX.
    tx_gain_error_db, tx_phase_error_deg : sequence, optional
        Per TX antenna (board index) gain and phase errors.
    rx_gain_error_db, rx_phase_error_deg : sequence, optional
        Per RX antenna (board index) gain and phase errors.
    iq_gain_imbalance_db, iq_phase_imbalance_deg : float
        Q rail gain and phase error relative to I:
        ``Q' = g·(Q·cos φ + I·sin φ)``.
    dc_offset_counts : complex or sequence of complex
        Added to every sample of each RX (board index), in ADC counts.
    leakage_dbfs : float, optional
        TX-to-RX coupling as a static return, power relative to a
        full-scale complex sine; ``None`` = off.
    leakage_range_m : float
        Equivalent (one-way) range of the coupling path.
    quantize_slope : bool
        Use the slope the chip really makes: the profile's slope rounded to
        its LSB (``3.6 GHz · 900 / 2^26`` per µs at 77 GHz, ``2.7 GHz``
        base at 60 GHz).
    if_lowpass_fraction : float or None
        Anti-alias low-pass of the IF chain: Butterworth of order
        ``if_lowpass_order`` with its corner at this fraction of the
        largest unaliased beat frequency (``Fs`` complex, ``Fs/2`` real);
        applied to each scatterer's amplitude at its beat frequency, so
        that a wall beyond the maximum range does not fold back unattenuated.
    if_lowpass_order : int
    if_highpass_hz : float, optional
        First-order IF high-pass corner (the profile's HPF1, e.g. 175 kHz);
        ``None`` = off.
    """

    tx_power_dbm: float | None = None
    max_tx_power_dbm: float = DEFAULT_MAX_TX_POWER_DBM
    noise_figure_db: float = 15.0
    temperature_k: float = 290.0
    rx_gain_db: float | None = None
    adc_full_scale_v: float = 0.5
    impedance_ohm: float = 50.0
    antenna: AntennaPattern = field(default_factory=AntennaPattern)
    tx_gain_error_db: tuple | None = None
    tx_phase_error_deg: tuple | None = None
    rx_gain_error_db: tuple | None = None
    rx_phase_error_deg: tuple | None = None
    iq_gain_imbalance_db: float = 0.0
    iq_phase_imbalance_deg: float = 0.0
    dc_offset_counts: complex | tuple = 0.0
    leakage_dbfs: float | None = None
    leakage_range_m: float = 0.05
    quantize_slope: bool = False
    if_lowpass_fraction: float | None = 0.9
    if_lowpass_order: int = 6
    if_highpass_hz: float | None = None

    def __post_init__(self):
        for name in ("noise_figure_db", "temperature_k", "adc_full_scale_v", "impedance_ohm",
                     "max_tx_power_dbm", "iq_gain_imbalance_db", "iq_phase_imbalance_deg", "leakage_range_m"):
            v = getattr(self, name)
            if not np.isfinite(float(v)):
                raise ParameterError(f"{name} = {v!r} must be finite")
        for name in ("temperature_k", "adc_full_scale_v", "impedance_ohm"):
            if float(getattr(self, name)) <= 0:
                raise ParameterError(f"{name} = {getattr(self, name)!r} is outside the allowed range (0, inf)")
        for name in ("tx_gain_error_db", "tx_phase_error_deg", "rx_gain_error_db", "rx_phase_error_deg"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, tuple(float(x) for x in np.asarray(v, float).reshape(-1)))
        dc = self.dc_offset_counts
        if np.ndim(dc) > 0:
            object.__setattr__(self, "dc_offset_counts", tuple(complex(x) for x in np.asarray(dc).reshape(-1)))

    # -- derived -----------------------------------------------------------
    def tx_power_w(self, cfg) -> float:
        """TX power per antenna in watts for this configuration."""
        if self.tx_power_dbm is not None:
            return float(dbm_to_w(self.tx_power_dbm))
        return float(dbm_to_w(self.max_tx_power_dbm - tx_backoff_db(cfg)))

    def if_gain_db(self, cfg) -> float:
        if self.rx_gain_db is not None:
            return float(self.rx_gain_db)
        return float(cfg.sweep.rx_gain_db)

    def counts_per_volt(self, cfg) -> float:
        bits = int(cfg.adc.adc_bits)
        return 2.0 ** (bits - 1) / float(self.adc_full_scale_v)

    def noise_power_v2(self, cfg) -> float:
        """Thermal noise at the ADC input, V², over the whole sampled band.

        Complex ADC: ``E|n|²``; real ADC: ``E[n²]`` (half the bandwidth).
        """
        fs = float(cfg.adc.sample_rate_hz)
        band = fs if cfg.adc.complex_adc else fs / 2.0
        g = 10.0 ** (self.if_gain_db(cfg) / 10.0)
        return thermal_noise_power_w(band, self.noise_figure_db, self.temperature_k) * g * float(self.impedance_ohm)

    def noise_rms_counts(self, cfg) -> float:
        """RMS thermal noise in ADC counts (complex: of ``|n|``; real: of ``n``), before rounding."""
        return float(np.sqrt(self.noise_power_v2(cfg)) * self.counts_per_volt(cfg))

    def if_response(self, cfg, beat_hz) -> np.ndarray:
        """Magnitude of the IF filters at beat frequencies ``beat_hz`` (any shape)."""
        f = np.abs(np.asarray(beat_hz, dtype=np.float64))
        h = np.ones_like(f)
        if self.if_lowpass_fraction is not None:
            fs = float(cfg.adc.sample_rate_hz)
            top = fs if cfg.adc.complex_adc else fs / 2.0
            fc = float(self.if_lowpass_fraction) * top
            h = h / np.sqrt(1.0 + (f / fc) ** (2 * int(self.if_lowpass_order)))
        if self.if_highpass_hz is not None:
            fh = float(self.if_highpass_hz)
            h = h * f / np.sqrt(f * f + fh * fh)
        return h

    def channel_gains(self, n_tx_board: int, n_rx_board: int):
        """Complex per-antenna factors ``(tx (n_tx_board,), rx (n_rx_board,))``."""

        def make(gdb, pdeg, n, what):
            g = np.zeros(n) if gdb is None else np.asarray(gdb, float)
            p = np.zeros(n) if pdeg is None else np.asarray(pdeg, float)
            if g.shape != (n,) or p.shape != (n,):
                raise ParameterError(f"{what} errors have {g.size}/{p.size} entries; the board has {n} antennas")
            return 10.0 ** (g / 20.0) * np.exp(1j * np.deg2rad(p))

        return (make(self.tx_gain_error_db, self.tx_phase_error_deg, n_tx_board, "TX"),
                make(self.rx_gain_error_db, self.rx_phase_error_deg, n_rx_board, "RX"))

    def dc_offsets(self, n_rx_board: int) -> np.ndarray:
        dc = self.dc_offset_counts
        if np.ndim(dc) == 0:
            return np.full(n_rx_board, complex(dc))
        arr = np.asarray(dc, dtype=np.complex128)
        if arr.shape != (n_rx_board,):
            raise ParameterError(f"dc_offset_counts has {arr.size} entries; the board has {n_rx_board} RX")
        return arr

    @classmethod
    def realistic(cls, n_tx_board: int = 2, n_rx_board: int = 4, seed=None, **overrides) -> "Frontend":
        """A front end with drawn imperfections of typical size (seeded).

        Gains ±0.5 dB and phases ±15° per antenna, IQ imbalance up to
        0.2 dB / 2°, DC offsets of a few counts, TX-RX leakage at about
        −25 dBFS from 5 cm.
        """
        rng = np.random.default_rng(seed)
        kw = dict(
            tx_gain_error_db=tuple(rng.uniform(-0.5, 0.5, n_tx_board)),
            tx_phase_error_deg=tuple(rng.uniform(-15, 15, n_tx_board)),
            rx_gain_error_db=tuple(rng.uniform(-0.5, 0.5, n_rx_board)),
            rx_phase_error_deg=tuple(rng.uniform(-15, 15, n_rx_board)),
            iq_gain_imbalance_db=float(rng.uniform(-0.2, 0.2)),
            iq_phase_imbalance_deg=float(rng.uniform(-2, 2)),
            dc_offset_counts=tuple(rng.normal(0, 3, n_rx_board) + 1j * rng.normal(0, 3, n_rx_board)),
            leakage_dbfs=float(rng.uniform(-28, -22)),
        )
        kw.update(overrides)
        return cls(**kw)

    def with_(self, **changes) -> "Frontend":
        """A copy with some fields changed."""
        return replace(self, **changes)

    def to_json_dict(self) -> dict:
        out = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            if name == "antenna":
                v = v.to_json_dict()
            elif name == "dc_offset_counts":
                v = [[c.real, c.imag] for c in np.atleast_1d(np.asarray(v, dtype=complex))]
            elif isinstance(v, tuple):
                v = list(v)
            out[name] = v
        return out


def tx_backoff_db(cfg) -> float:
    """The profile's TX output-power back-off in dB.

    ``cfg.sweep.tx_out_power_backoff``: TI's profileCfg ``txOutPower``,
    1 dB steps (0 in TI's demo profiles).
    """
    return float(cfg.sweep.tx_out_power_backoff)
