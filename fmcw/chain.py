"""The per-frame radar chain: int16 ADC frame (or complex cube) -> :class:`~fmcw.pointcloud.PointCloud`.

``Chain(cfg)`` is built once from a :class:`fmcw.config.RadarConfig`:
windows, FFT plans, CFAR thresholds, steering and compensation vectors and
all buffers; then ``chain(adc)`` processes a frame with no allocation of
frame-sized arrays::

    windowed, de-cluttered complex64 samples        (numba, "convert")
    -> range FFT along samples                       (FFTW or scipy.fft, one core, "range_fft")
    -> [calibDcRangeSig]
    -> Doppler FFT along loops + detection matrix    (numba, SIMD across range bins, "doppler")
    -> first CFAR pass over every cell               (numba, "cfar")
    -> second pass, peak grouping, cfarFovCfg, range/Doppler interpolation,
       TDM-MIMO Doppler compensation, [extendedMaxVelocity], angle FFT,
       [multiObjBeamForming], elevation, aoaFovCfg, point fields   (numba, "locate")

Processing settings come from the profile's commands (cfarCfg, peakGrouping,
multiObjBeamForming, clutterRemoval, calibDcRangeSig, extendedMaxVelocity,
compRangeBiasAndRxChanPhase, cfarFovCfg, aoaFovCfg) unless overridden by
keyword. Every stage is a kernel of a public :mod:`fmcw.dsp` step (the back
end, :func:`fmcw.dsp._locate._locate`, calls the kernels of
:func:`~fmcw.dsp.cfar_two_pass`, :func:`~fmcw.dsp.group_peaks`,
:func:`~fmcw.dsp.cfar_fov_mask`, :func:`~fmcw.dsp.refine_peaks`,
:func:`~fmcw.dsp.estimate_angles`, :func:`~fmcw.dsp.aoa_fov_mask` and
:func:`~fmcw.dsp.make_point_cloud`, each stage's parameters one named tuple
built here); :meth:`Chain.stages` returns every stage's output, and
``tests/fmcw/chain/test_chain_stages.py`` holds each public step equal to it.
:mod:`fmcw.reference` is the same chain in plain numpy; the tests hold the
two equal.

Speed (``fmcw bench chain``, mm-Pose profile: 128 samples x 256 chirps x 4
RX, one core, numba threads 1; development VM with 2 vCPUs of a 2 GHz AMD
EPYC): median 0.86 ms per frame (p99 0.91 ms) against 14 ms for the
reference (16x) and 0.88 ms for the range and Doppler ``scipy.fft``
transforms alone. Stage medians: convert 0.08, range FFT 0.19 (FFTW,
planned once on the chain's buffer; pocketfft takes 0.41 and the chain then
1.08 ms), Doppler FFT + detection matrix 0.43, CFAR 0.07, back end 0.07 ms.
The Doppler FFT is the numba lane FFT of :mod:`fmcw.dsp._fft`, faster than
pocketfft or FFTW along that strided axis and fused with the windowing,
clutter removal and detection-matrix accumulation.
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from numba import typeof

from .boards import Mounting, get_board
from .constants import is_power_of_two
from .dsp._fft import fft_plan
from .dsp._locate import LocateParams, _locate, locate_stages
from .dsp.angle import VirtualArray, angle_params, board_for_config
from .dsp.batched_fft import BatchedFft
from .dsp.cfar import CfarParams, _cfar_rows, group_params
from .dsp.fov import aoa_fov, cfar_fov, range_limits_bins
from .dsp.points import PointParams
from .dsp.range_doppler import (
    POWER_FLOOR,
    _doppler_stage,
    _fast_half_log2,
    _iq_to_windowed,
    _iq_to_windowed_mean,
    _real_to_windowed,
    dc_range_signature_bins,
    get_window,
    window_spectrum,
)
from .errors import ParameterError
from .pointcloud import POINT_DTYPE, PointCloud

__all__ = ["Chain", "ChainSettings", "FrameLoop", "ProcessedFrame", "STAGES", "default_cfar", "process_frames",
           "resolve_settings"]

#: Stage names of :attr:`Chain.timings`, in processing order.
STAGES = ("convert", "range_fft", "doppler", "cfar", "locate")

_LOG2_TO_DB = 20.0 * math.log10(2.0)


#: ``FMCW_FFTW_WISDOM=0`` makes every chain plan its FFTW transform afresh (no wisdom file).
WISDOM_ENV = "FMCW_FFTW_WISDOM"


def fftw_wisdom_path():
    """The chain's FFTW wisdom file, one per machine and FFTW build, in the download cache (None: turned off).

    ``$FMCW_CACHE/fftw/wisdom-<machine>-<tag>.json`` (:func:`fmcw.datasets.cache_root`; the tag hashes
    the CPU model and the pyfftw version): a plan measured on one CPU is reused on that CPU only. See
    :mod:`fmcw.dsp.batched_fft` for why.
    """
    import os
    import platform

    if os.environ.get(WISDOM_ENV, "1") == "0":
        return None
    from .datasets import cache_root

    return cache_root() / "fftw" / f"wisdom-{platform.machine()}-{_machine_tag()}.json"


@functools.lru_cache(maxsize=1)
def _machine_tag() -> str:
    """12 hex digits of this machine's CPU model and pyfftw version (read once a process, not per chain)."""
    import hashlib
    import platform

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        from importlib.metadata import version

        fftw = version("pyfftw")
    except Exception:  # noqa: BLE001 - no pyfftw metadata: the file name just says so
        fftw = "unknown"
    return hashlib.sha256(f"{platform.machine()}|{cpu}|{fftw}".encode()).hexdigest()[:12]


def default_cfar(direction: str, n_virtual: int) -> CfarParams:
    """TI's out-of-box xWR16xx CFAR for a direction, when a profile has no cfarCfg.

    Range: CASO, window 8, guard 4, shift 3, non-cyclic, 15 dB; Doppler: CA,
    window 8, guard 4, shift 4, cyclic, 15 dB.
    """
    from .dsp.cfar import ti_threshold_log2

    if direction == "range":
        return CfarParams("CASO", 4, 8, ti_threshold_log2(15.0, n_virtual), "log", False, 3)
    return CfarParams("CA", 4, 8, ti_threshold_log2(15.0, n_virtual), "log", True, 4)


@dataclass(frozen=True)
class ChainSettings:
    """The resolved processing settings of a :class:`Chain` (also used by :mod:`fmcw.reference`)."""

    n_loops: int
    n_tx: int
    n_rx: int
    n_samples: int
    complex_adc: bool
    n_range_fft: int
    n_range: int
    n_doppler: int
    range_window: np.ndarray
    doppler_window: np.ndarray
    detection: str  # "log2" or "power"
    cfar_range: CfarParams
    cfar_doppler: CfarParams
    cfar_order: tuple
    clutter_removal: bool
    dc_bins: np.ndarray | None  # calibDcRangeSig bins, None when off
    dc_n_average: int
    group_in_range: bool
    group_in_doppler: bool
    group_scheme: int
    group_range_limits: tuple | None
    multi_obj_threshold: float | None
    extended_velocity: bool
    doppler_compensation: bool
    range_bias_m: float
    rx_phase_comp: np.ndarray
    range_bin_m: float
    velocity_bin_mps: float
    fov_range_bins: tuple | None
    fov_velocity_mps: tuple | None
    aoa_fov_deg: tuple | None
    rcs_calibration_db: float
    max_points: int | None
    interpolate: bool
    power_floor: float

    @property
    def n_virtual(self) -> int:
        return self.n_tx * self.n_rx


def resolve_settings(cfg, *, range_window="blackman", doppler_window="hann", n_range_fft=None, n_doppler_fft=None,
        detection=None, cfar_pfa=None, cfar_mode=None, cfar_range=None, cfar_doppler=None,
        cfar_order="range-doppler", clutter_removal=None, calib_dc_range_sig=None, peak_grouping=None,
        multi_obj_beamforming=None, extended_max_velocity=None, doppler_compensation=True,
        range_bias_m=None, rx_phase_comp=None, cfar_fov=True, aoa_fov=True, rcs_calibration_db=0.0,
        max_points=None, interpolate=True, power_floor=POWER_FLOOR) -> ChainSettings:
    """The :class:`ChainSettings` of ``cfg`` with these options: what :class:`Chain` and
    :class:`fmcw.reference.ReferenceChain` both run (one resolution, two implementations)."""
    timing, adc, proc = cfg.timing, cfg.adc, cfg.processing  # the profile's typed parts (no command re-read)
    n_loops, n_tx, n_rx, n_samples = timing.n_loops, timing.n_tx, adc.n_rx, adc.n_samples
    nv = n_tx * n_rx
    complex_adc = adc.complex_adc
    n_rfft = adc.range_fft_size if n_range_fft is None else int(n_range_fft)
    if n_rfft < n_samples:
        raise ParameterError(f"n_range_fft = {n_rfft} is outside the allowed range [{n_samples}, inf] (n_samples)")
    n_range = n_rfft if complex_adc else n_rfft // 2
    n_dop = cfg.tdm.doppler_fft_size if n_doppler_fft is None else int(n_doppler_fft)
    if n_dop < n_loops or not is_power_of_two(n_dop) or n_dop < 2:
        raise ParameterError(f"n_doppler_fft = {n_dop} must be a power of two >= n_loops = {n_loops} (and >= 2)")

    # ---- detection form and CFAR
    if cfar_pfa is not None:
        form = "power" if detection is None else detection
        if form != "power":
            raise ParameterError("cfar_pfa needs detection = 'power' (a linear-domain threshold)")
    else:
        form = "log2" if detection is None else detection
    if form not in ("log2", "power"):
        raise ParameterError(f"detection = {form!r} is not one of 'log2', 'power'")

    def one(direction, given):
        if given is not None:
            if not isinstance(given, CfarParams):
                raise ParameterError(f"cfar_{direction} must be a CfarParams, got {type(given).__name__}")
            return given
        s = proc.cfar_range if direction == "range" else proc.cfar_doppler
        if cfar_pfa is not None:
            mode = cfar_mode or (s.average_mode if s is not None else ("CASO" if direction == "range" else "CA"))
            g = s.guard_cells if s is not None else 4
            w = s.window_cells if s is not None else 8
            cyc = s.cyclic if s is not None else direction == "doppler"
            return CfarParams.from_pfa(cfar_pfa, mode, g, w, cyclic=cyc, n_looks=nv)
        if s is None:
            return default_cfar(direction, nv)
        return CfarParams.from_settings(s, nv)

    cr, cd = one("range", cfar_range), one("doppler", cfar_doppler)
    want = "linear" if form == "power" else "log"
    for name, p in (("cfar_range", cr), ("cfar_doppler", cd)):
        if p.domain != want:
            raise ParameterError(f"{name} is in the {p.domain} domain but detection = {form!r} needs {want}")
    if cfar_order == "cfg":
        order = ("range", "doppler") if proc.cfar_first == "range" else ("doppler", "range")
    elif cfar_order in ("range-doppler", ("range", "doppler")):
        order = ("range", "doppler")
    elif cfar_order in ("doppler-range", ("doppler", "range")):
        order = ("doppler", "range")
    else:
        raise ParameterError(f"cfar_order = {cfar_order!r} is not one of 'range-doppler', 'doppler-range', 'cfg'")

    # ---- optional steps
    clutter = bool(proc.clutter_removal) if clutter_removal is None else bool(clutter_removal)
    dc = proc.calib_dc_range_sig if calib_dc_range_sig is None else calib_dc_range_sig
    dc_bins, dc_avg = None, 0
    if dc is not None and dc is not False:
        if dc is True:
            from .config import CalibDcRangeSig

            dc = CalibDcRangeSig(True, -5, 8, 256)
        if dc.enabled:
            dc_bins = dc_range_signature_bins(dc.negative_bin_index, dc.positive_bin_index, n_rfft)
            if not complex_adc:
                dc_bins = dc_bins[dc_bins < n_range]
            dc_avg = max(1, int(dc.n_average))
    pg = proc.peak_grouping if peak_grouping is None else peak_grouping
    if pg is True:
        g_r, g_d, g_s, g_lim = True, True, 1, None
    elif pg is False or pg is None:
        g_r, g_d, g_s, g_lim = False, False, 1, None
    else:
        g_r, g_d = bool(pg.range_enabled), bool(pg.doppler_enabled)
        g_s = int(pg.scheme) if pg.scheme else 1
        g_lim = None
        if pg.start_range_index is not None and pg.end_range_index is not None:
            g_lim = (int(pg.start_range_index), int(pg.end_range_index))
    mob = proc.multi_obj_beamforming if multi_obj_beamforming is None else multi_obj_beamforming
    if mob is None or mob is False:
        mthr = None
    elif isinstance(mob, (int, float)) and not isinstance(mob, bool):
        mthr = float(mob)
    elif mob is True:
        mthr = 0.5
    else:
        mthr = float(mob.threshold) if mob.enabled else None
    ext = bool(proc.extended_max_velocity) if extended_max_velocity is None else bool(extended_max_velocity)
    bias = (proc.range_bias_m or 0.0) if range_bias_m is None else float(range_bias_m)
    comp = proc.rx_phase_comp if rx_phase_comp is None else np.asarray(rx_phase_comp, dtype=np.complex128)
    if comp is None:
        comp = np.ones(nv, np.complex128)
    comp = np.asarray(comp, dtype=np.complex128).reshape(-1)
    if comp.size != nv:
        raise ParameterError(f"rx_phase_comp has {comp.size} coefficients; the frame has {nv} virtual channels")

    range_bin_m = cfg.range_bin_m(n_rfft)
    velocity_bin_mps = cfg.velocity_bin_mps(n_dop)
    fov_r = None
    if cfar_fov and proc.cfar_fov_range_m is not None:
        fov_r = range_limits_bins(proc.cfar_fov_range_m, range_bin_m)
    fov_v = proc.cfar_fov_velocity_mps if cfar_fov else None
    aoa = None
    if aoa_fov and proc.aoa_fov is not None:
        a = proc.aoa_fov
        aoa = (a.min_azimuth_deg, a.max_azimuth_deg, a.min_elevation_deg, a.max_elevation_deg)
    if max_points is not None and int(max_points) < 1:
        raise ParameterError(f"max_points = {max_points} is outside the allowed range [1, inf]")
    return ChainSettings(
        n_loops=n_loops, n_tx=n_tx, n_rx=n_rx, n_samples=n_samples, complex_adc=complex_adc, n_range_fft=n_rfft,
        n_range=n_range, n_doppler=n_dop, range_window=get_window(range_window, n_samples),
        doppler_window=get_window(doppler_window, n_loops), detection=form, cfar_range=cr, cfar_doppler=cd,
        cfar_order=order, clutter_removal=clutter, dc_bins=dc_bins, dc_n_average=dc_avg, group_in_range=g_r,
        group_in_doppler=g_d, group_scheme=g_s, group_range_limits=g_lim, multi_obj_threshold=mthr,
        extended_velocity=ext, doppler_compensation=bool(doppler_compensation), range_bias_m=float(bias),
        rx_phase_comp=comp, range_bin_m=range_bin_m, velocity_bin_mps=velocity_bin_mps, fov_range_bins=fov_r,
        fov_velocity_mps=None if fov_v is None else (float(fov_v[0]), float(fov_v[1])), aoa_fov_deg=aoa,
        rcs_calibration_db=float(rcs_calibration_db), max_points=None if max_points is None else int(max_points),
        interpolate=bool(interpolate), power_floor=float(power_floor),
    )


def _bind(kernel, *args):
    """The compiled entry point of a numba kernel for the types of ``args`` (compiled or loaded from cache now).

    Calling it skips the dispatcher's typing of every argument; it must be
    called with arguments of exactly these types (the chain's own buffers).
    """
    return kernel.compile(tuple(typeof(a) for a in args))


class Chain:
    """The radar chain of one chirp profile.

    Parameters
    ----------
    cfg : fmcw.config.RadarConfig
        The chirp profile (and its processing commands).
    board : str or fmcw.boards.Board, optional
        Antenna geometry; default from ``cfg.device`` or the TX in use.
    mounting : fmcw.boards.Mounting, optional
        When given, points' x, y, z are in the world frame.
    range_window, doppler_window : window spec
        scipy.signal.get_window specs (default Blackman and Hann, TI's choice).
    n_range_fft, n_doppler_fft : int, optional
        FFT sizes (zero-padding); default the next powers of two.
    n_angle_fft : int
        Angle FFT size (default 64).
    fft_backend : ``"auto"``, ``"fftw"`` or ``"scipy"``
        Range-FFT library (:mod:`fmcw.dsp.batched_fft`): FFTW (the optional
        pyfftw package; ``"auto"`` takes it when installed) or scipy's pocketfft.
    detection : ``"log2"`` or ``"power"``
        TI's detection matrix (sum of log2 magnitudes) or the linear sum of powers.
    cfar_pfa : float, optional
        Use linear-domain CFAR thresholds giving this false-alarm probability
        (implies ``detection="power"``); ``cfar_mode`` overrides the modes (e.g. ``"OS"``).
    cfar_range, cfar_doppler : fmcw.dsp.CfarParams, optional
        Explicit CFAR passes.
    cfar_order : ``"range-doppler"``, ``"doppler-range"`` or ``"cfg"``
        Which pass runs over every cell (the first; its noise gives the SNR).
    clutter_removal, calib_dc_range_sig, peak_grouping, multi_obj_beamforming, extended_max_velocity :
        Override the profile's commands (``None``: as the profile says).
        ``multi_obj_beamforming`` may be a threshold; ``peak_grouping`` True/False
        or a :class:`fmcw.config.PeakGrouping`.
    doppler_compensation : bool
        TDM-MIMO Doppler phase compensation before the angle FFT (default on).
    range_bias_m, rx_phase_comp :
        Override compRangeBiasAndRxChanPhase.
    cfar_fov, aoa_fov : bool
        Apply the profile's cfarFovCfg and aoaFovCfg.
    rcs_calibration_db : float
        Constant of the calibrated RCS (:func:`fmcw.dsp.rcs_calibration_db`).
    max_points : int, optional
        Keep at most this many detections (the strongest).
    interpolate : bool
        Parabolic interpolation of range and Doppler peaks.

    Attributes
    ----------
    settings : ChainSettings
    array : fmcw.dsp.VirtualArray
    fft_backend : str
        The range-FFT backend in use, ``"fftw"`` or ``"scipy"``.
    timings : dict
        Seconds spent in each stage of :data:`STAGES` by the last frame.

    Examples
    --------
    >>> from fmcw.config import RadarConfig
    >>> cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
    >>> chain = Chain(cfg)
    >>> adc = np.zeros((16, 2, 4, 64, 2), np.int16)
    >>> len(chain(adc))
    0
    """

    def __init__(self, cfg, board=None, *, mounting=None, n_angle_fft=64, fft_backend="auto", **options):
        self.cfg = cfg
        self.settings = s = resolve_settings(cfg, **options)
        if board is None:
            board = board_for_config(cfg)
        elif isinstance(board, str):
            board = get_board(board)
        self.board = board
        if mounting is not None and not isinstance(mounting, Mounting):
            raise ParameterError(f"mounting must be a fmcw.boards.Mounting, got {type(mounting).__name__}")
        self.mounting = mounting
        self.array = VirtualArray.from_config(cfg, board, n_angle_fft)
        nv = s.n_virtual
        # buffers
        # one extra "loop": the windowed loop mean, for static clutter removal after the Doppler FFT
        extra = 1 if (s.clutter_removal and s.complex_adc) else 0
        self._range_fft = BatchedFft((s.n_loops + extra, nv, s.n_range_fft), fft_backend,
                                     wisdom_path=fftw_wisdom_path() if fft_backend != "scipy" else None)
        self._rin = self._range_fft.buffer
        self._declutter_late = bool(extra)
        self._wspec = window_spectrum(s.doppler_window, s.n_doppler)
        self._rin_f = self._rin.reshape(-1).view(np.float32)
        self._mean = np.empty(nv * 2 * s.n_samples, np.float32)
        self._win2 = np.repeat(s.range_window, 2)
        self._plan, self._twr, self._twi = fft_plan(s.n_doppler)
        cells = s.n_doppler * s.n_range
        self._dre = np.empty(s.n_doppler * nv * s.n_range, np.float32)
        self._dim = np.empty_like(self._dre)
        self._acc = np.empty(cells, np.float64)
        self._tmp = np.empty(cells, np.int64)
        self._det = np.empty(cells, np.float64) if s.detection == "log2" else self._acc
        self._noise = np.empty(cells, np.float64)
        self._flag = np.empty(cells, np.bool_)
        self._mask = np.zeros((s.n_doppler, s.n_range), np.bool_)
        first, second = (s.cfar_range, s.cfar_doppler) if s.cfar_order[0] == "range" else \
            (s.cfar_doppler, s.cfar_range)
        self._cfar_first = first.kernel()
        self._locate_params = LocateParams(
            n_doppler=s.n_doppler, n_range=s.n_range, range_first=s.cfar_order[0] == "range",
            second_pass=second.kernel(),
            grouping=group_params(in_range=s.group_in_range, in_doppler=s.group_in_doppler, scheme=s.group_scheme,
                                  cyclic_doppler=True, range_limits=s.group_range_limits),
            cfar_fov=cfar_fov(s.n_range, s.n_doppler, range_bins=s.fov_range_bins, velocity_mps=s.fov_velocity_mps,
                              velocity_bin_mps=s.velocity_bin_mps),
            max_points=0 if s.max_points is None else s.max_points, interpolate=s.interpolate,
            log_form=s.detection == "log2",
            angles=angle_params(self.array, s.n_doppler, extended_velocity=s.extended_velocity,
                                doppler_compensation=s.doppler_compensation, rx_phase_comp=s.rx_phase_comp,
                                multi_obj_threshold=s.multi_obj_threshold),
            aoa_fov=aoa_fov() if s.aoa_fov_deg is None else aoa_fov(s.aoa_fov_deg[:2], s.aoa_fov_deg[2:]),
            points=PointParams(range_bin_m=s.range_bin_m, range_bias_m=s.range_bias_m,
                               velocity_bin_mps=s.velocity_bin_mps, n_doppler=s.n_doppler,
                               log_form=s.detection == "log2", snr_db_per_unit=_LOG2_TO_DB / nv,
                               rcs_calibration_db=s.rcs_calibration_db),
        )
        self._det_t = None if s.cfar_order[0] == "range" else np.empty(cells, np.float64)
        self._out = np.zeros(256, POINT_DTYPE)
        self.timings = {k: 0.0 for k in STAGES}
        self.reset()
        # the kernels' compiled entry points for exactly these buffers and parameters: the per-frame
        # calls then skip numba's type dispatch (tens of microseconds for the named-tuple parameters)
        det_lines = self._det if self._det_t is None else self._det_t
        self._cfar_fn = _bind(_cfar_rows, det_lines, s.n_doppler, s.n_range, self._cfar_first, self._noise,
                              self._flag)
        self._locate_fn = _bind(_locate, self._det, det_lines, self._flag, self._noise, self._dre, self._dim,
                                self._mask.reshape(-1), self._locate_params, 0, 0.0, self._out)

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget the DC range-signature calibration (it restarts with the next frame)."""
        s = self.settings
        self._dc_sum = None if s.dc_bins is None else np.zeros((s.n_virtual, s.dc_bins.size), np.complex128)
        self._dc_count = 0
        self._dc_sig = None

    @property
    def fft_backend(self) -> str:
        """The range-FFT backend in use: ``"fftw"`` or ``"scipy"``."""
        return self._range_fft.backend

    @property
    def dc_signature(self):
        """The DC range signature once calibrated, complex64 ``(n_virtual, n_bins)``, else ``None``."""
        return self._dc_sig

    # ------------------------------------------------------------------ calls

    def __call__(self, adc, frame=0, timestamp_s=0.0):
        """Process one frame, or a batch (leading axes) into a list of clouds.

        Parameters
        ----------
        adc : numpy.ndarray
            int16 ``(n_loops, n_tx, n_rx, n_samples, 2)`` (I, Q) for complex
            ADC, int16 ``(n_loops, n_tx, n_rx, n_samples)`` for real ADC, or a
            complex cube ``(n_loops, n_tx, n_rx, n_samples)``; extra leading
            axes are frames.
        frame, timestamp_s :
            Of the (first) frame; a batch counts on by one frame and one
            frame period.
        """
        x = self._checked(adc)
        s = self.settings
        base = (s.n_loops, s.n_tx, s.n_rx, s.n_samples)
        nd = 4 if (np.iscomplexobj(x) or not s.complex_adc) else 5
        base = base + (2,) * (nd - 4)
        if x.ndim == nd:
            return self._frame(x, int(frame), float(timestamp_s))
        lead = x.shape[: x.ndim - nd]
        flat = x.reshape((-1,) + base)
        period = self.cfg.timing.frame_period_s
        out = [self._frame(flat[i], int(frame) + i, float(timestamp_s) + i * period) for i in range(flat.shape[0])]
        if len(lead) == 1:
            return out
        return np.array(out, dtype=object).reshape(lead).tolist()

    # ------------------------------------------------------------------ calibDcRangeSig

    @property
    def dc_reference_frames(self) -> int:
        """Frames whose chirps calibDcRangeSig averages (``ceil(n_average / n_loops)``; 0 when off)."""
        s = self.settings
        return 0 if s.dc_bins is None else -(-s.dc_n_average // s.n_loops)

    def calibrate_dc(self, adc) -> bool:
        """Add one frame's chirps to the DC range-signature calibration (convert and range FFT only).

        Returns True once calibrated (or when calibDcRangeSig is off); the
        frame itself gives no points. :func:`process_frames` calibrates this
        way from the capture's first frames before any frame is processed.
        """
        s = self.settings
        if s.dc_bins is None or self._dc_sig is not None:
            return True
        self._convert(self._checked(adc, single=True))
        self._dc_calibrate(self._range_fft())
        return self._dc_sig is not None

    def finish_dc_calibration(self) -> None:
        """End the calibration with the chirps seen so far (a capture shorter than the reference frames)."""
        if self.settings.dc_bins is not None and self._dc_sig is None and self._dc_count:
            self._dc_sig = (self._dc_sum / self._dc_count).astype(np.complex64)

    # ------------------------------------------------------------------ stages

    def _checked(self, adc, single=False):
        """``adc`` as an array of this chain's frame shape (after batch axes unless ``single``)."""
        x = np.asarray(adc)
        s = self.settings
        base = (s.n_loops, s.n_tx, s.n_rx, s.n_samples)
        nd = 4 if (np.iscomplexobj(x) or not s.complex_adc) else 5
        base = base + (2,) * (nd - 4)
        if x.ndim < nd or x.shape[x.ndim - nd:] != base or (single and x.ndim != nd):
            raise ParameterError(f"adc has shape {x.shape}; this chain expects {base}"
                                 f"{'' if single else ' (optionally after batch axes)'}"
                                 f" of {'complex' if nd == 4 and s.complex_adc else 'int16'} data")
        return x

    def _convert(self, x):
        s = self.settings
        nv = s.n_virtual
        n_lines = s.n_loops * nv
        if np.iscomplexobj(x):
            a = np.ascontiguousarray(x, dtype=np.complex64).reshape(-1).view(np.float32)
        elif s.complex_adc:
            a = x.reshape(-1) if x.dtype in (np.int16, np.float32) and x.flags.c_contiguous else \
                np.ascontiguousarray(x, dtype=np.float32).reshape(-1)
        else:
            r = np.asarray(x, dtype=np.float32).reshape(s.n_loops, nv, s.n_samples)
            if s.clutter_removal:
                r = r - r.mean(axis=0, keepdims=True)
            _real_to_windowed(np.ascontiguousarray(r).reshape(-1), s.range_window, n_lines, s.n_samples,
                              s.n_range_fft, self._rin_f)
            return
        if s.clutter_removal:
            _iq_to_windowed_mean(a, self._win2, s.n_loops, nv, s.n_samples, s.n_range_fft, self._mean, self._rin_f)
        else:
            _iq_to_windowed(a, self._win2, n_lines, s.n_samples, s.n_range_fft, self._rin_f)

    def _dc_calibrate(self, xr):
        s = self.settings
        bins = s.dc_bins
        if self._dc_sig is None:
            need = s.dc_n_average - self._dc_count
            take = min(need, s.n_loops)
            self._dc_sum += xr[:take, :, bins].sum(axis=0, dtype=np.complex128)
            self._dc_count += take
            if self._dc_count >= s.dc_n_average:
                self._dc_sig = (self._dc_sum / self._dc_count).astype(np.complex64)
            return
        xr[:, :, bins] -= self._dc_sig[None]

    def _front(self, x):
        """convert, range FFT, DC calibration, Doppler FFT and detection matrix, first CFAR pass (timed)."""
        s = self.settings
        tm = self.timings
        t0 = time.perf_counter()
        self._convert(x)
        t1 = time.perf_counter()
        xr = self._range_fft()
        if s.dc_bins is not None:
            self._dc_calibrate(xr)
        t2 = time.perf_counter()
        _doppler_stage(xr.reshape(-1).view(np.float32), s.n_loops, s.n_virtual, s.n_range, s.n_range_fft,
                       s.doppler_window, s.n_doppler, self._plan, self._twr, self._twi, s.detection == "log2",
                       s.power_floor, self._dre, self._dim, self._acc, self._declutter_late, *self._wspec)
        if s.detection == "log2":
            _fast_half_log2(self._acc, self._tmp, self._det)
        t3 = time.perf_counter()
        if self._det_t is None:
            det_lines = self._det
            self._cfar_fn(det_lines, s.n_doppler, s.n_range, self._cfar_first, self._noise, self._flag)
        else:  # the first pass runs along Doppler: lines are the columns of det
            det_lines = self._det_t
            det_lines.reshape(s.n_range, s.n_doppler)[...] = self._det.reshape(s.n_doppler, s.n_range).T
            self._cfar_fn(det_lines, s.n_range, s.n_doppler, self._cfar_first, self._noise, self._flag)
        t4 = time.perf_counter()
        tm["convert"] = t1 - t0
        tm["range_fft"] = t2 - t1
        tm["doppler"] = t3 - t2
        tm["cfar"] = t4 - t3
        return xr, det_lines, t4

    def _cloud(self, n, frame, timestamp_s):
        pts = self._out[:n].copy()
        if self.mounting is not None and n:
            xyz = self.mounting.board_to_world(np.stack([pts["x_m"], pts["y_m"], pts["z_m"]], axis=-1))
            pts["x_m"], pts["y_m"], pts["z_m"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
        return PointCloud(pts, frame, timestamp_s)

    def _frame(self, x, frame, timestamp_s) -> PointCloud:
        _, det_lines, t4 = self._front(x)
        n = self._locate_fn(self._det, det_lines, self._flag, self._noise, self._dre, self._dim,
                            self._mask.reshape(-1), self._locate_params, frame, timestamp_s, self._out_buffer())
        cloud = self._cloud(n, frame, timestamp_s)
        self.timings["locate"] = time.perf_counter() - t4
        return cloud

    def stages(self, adc, frame=0, timestamp_s=0.0) -> dict:
        """Process one frame as :meth:`__call__` does and return what every stage produced.

        For inspection and for checking the chain against the public
        :mod:`fmcw.dsp` functions; the back end runs its kernels one at a time
        (:func:`fmcw.dsp._locate.locate_stages`), so this is slower than a call.
        The DC-calibration state advances as in a call.

        Returns
        -------
        dict
            ``range_cube`` complex64 ``(n_loops, n_virtual, n_range)`` (after
            calibDcRangeSig, before clutter removal when that follows the
            Doppler FFT); ``doppler_cube`` complex64 ``(n_doppler, n_virtual,
            n_range)``; ``detection_matrix`` float64 ``(n_range, n_doppler)``;
            ``first_pass`` (detected, noise), both ``(n_range, n_doppler)``;
            the back end's ``cells`` (range, Doppler, noise), ``grouped``,
            ``in_cfar_fov``, ``selected``, ``range_offset``,
            ``doppler_offset``, ``doppler_bin``, ``angles``; and ``points``,
            the :class:`PointCloud`.
        """
        s = self.settings
        x = np.asarray(adc)
        xr, det_lines, _ = self._front(x)
        shape_lines = (s.n_doppler, s.n_range) if s.cfar_order[0] == "range" else (s.n_range, s.n_doppler)

        def as_rd(a):
            a = a.reshape(shape_lines)
            return (a.T if s.cfar_order[0] == "range" else a).copy()

        out = {
            "range_cube": np.array(xr[:s.n_loops, :, :s.n_range], dtype=np.complex64),
            "doppler_cube": self.doppler_cube(),
            "detection_matrix": self.detection_matrix(),
            "first_pass": (as_rd(self._flag), as_rd(self._noise)),
        }
        out.update(locate_stages(self._det, det_lines, self._flag, self._noise, self._dre, self._dim,
                                 self._locate_params, int(frame), float(timestamp_s), self._out_buffer()))
        out["points"] = self._cloud(out.pop("n_points"), int(frame), float(timestamp_s))
        return out

    def _out_buffer(self):
        # worst case: every cell detected, two points each
        mp = self._locate_params.max_points
        need = 2 * int(np.count_nonzero(self._flag)) if mp <= 0 else 2 * mp
        if self._out.size < need:
            self._out = np.zeros(max(need, 2 * self._out.size), POINT_DTYPE)
        return self._out

    # ------------------------------------------------------------------ views

    def detection_matrix(self) -> np.ndarray:
        """The last frame's detection matrix, float64 ``(n_range, n_doppler)`` (a copy)."""
        s = self.settings
        return self._det.reshape(s.n_doppler, s.n_range).T.copy()

    def doppler_cube(self) -> np.ndarray:
        """The last frame's Doppler cube, complex64 ``(n_doppler, n_virtual, n_range)`` (a copy)."""
        s = self.settings
        shape = (s.n_doppler, s.n_virtual, s.n_range)
        return (self._dre.reshape(shape) + 1j * self._dim.reshape(shape)).astype(np.complex64)


# ---------------------------------------------------------------------------- the frame loop


@dataclass
class ProcessedFrame:
    """One frame through :func:`process_frames`.

    Attributes
    ----------
    index : int
        Frame index in the capture (the cloud's ``frame``).
    timestamp_s : float
        ``index * frame_period_s`` (the cloud's ``timestamp_s``).
    complete : bool
        False for a frame with lost (zero-filled) or missing data.
    adc : numpy.ndarray
        The frame's int16 samples.
    cloud : PointCloud or None
        The chain's points; None when the loop runs without a chain (reading only).
    """

    index: int
    timestamp_s: float
    complete: bool
    adc: np.ndarray
    cloud: PointCloud | None


class FrameLoop:
    """The one frame loop of the toolkit: what every command, the archive, the plots, ``bench e2e`` and ``live``
    do with a frame.

    - **warm-up** (:meth:`warm_up`): the chain's kernels compiled (or loaded from numba's cache) on a frame of
      zeros before any timed frame; the chain's state is reset after it.
    - **DC calibration** (calibDcRangeSig, :meth:`calibrate`): the signature is the mean of the first
      ``dc_n_average`` chirps of the capture (its first :attr:`Chain.dc_reference_frames` frames), computed
      before the first processed frame whatever that frame is, so frame ``k`` gives the same points from
      ``fmcw process --frames k:``, an archive partition, ``fmcw plot --frame k`` or a replay. A stream with
      no capture behind it (a live board) calibrates on its first frames as they come, as TI's demo does.
    - **damaged frames**: counted (:attr:`damaged`), processed as read (lost data zero-filled).
    - **timestamps**: ``index * frame_period_s`` unless the source gives its own.

    ``chain`` None reads frames without processing them (``fmcw capture export``).
    """

    def __init__(self, chain, *, frame_period_s=None):
        self.chain = chain
        if frame_period_s is None:  # reading only, without a period: the timestamps are not known (NaN)
            frame_period_s = chain.cfg.timing.frame_period_s if chain is not None else math.nan
        self.frame_period_s = float(frame_period_s)
        self.n_frames = 0
        self.damaged = 0
        self.n_points = 0

    def warm_up(self) -> None:
        """Run the chain once on a frame of zeros (compile its kernels), then reset its state."""
        if self.chain is None:
            return
        s = self.chain.settings
        shape = (s.n_loops, s.n_tx, s.n_rx, s.n_samples) + ((2,) if s.complex_adc else ())
        self.chain(np.zeros(shape, np.int16))
        self.chain.reset()

    def calibrate(self, frames) -> int:
        """calibDcRangeSig from the reference frames ``frames`` (a capture, or a sequence of ADC frames).

        Starts the calibration afresh; returns the frames used (0 when calibDcRangeSig is off).
        """
        chain = self.chain
        if chain is None or chain.settings.dc_bins is None:
            return 0
        chain.reset()
        if hasattr(frames, "n_complete_frames"):
            n = min(chain.dc_reference_frames, int(frames.n_complete_frames))
            ref = (frames.frame(k).adc for k in range(n))
        else:
            ref = list(itertools.islice(frames, chain.dc_reference_frames))
            n = len(ref)
        for adc in ref:
            chain.calibrate_dc(adc)
        chain.finish_dc_calibration()
        return n

    def step(self, adc, index: int, timestamp_s=None, *, complete: bool = True):
        """One frame: its :class:`PointCloud` (None without a chain), counted."""
        t = int(index) * self.frame_period_s if timestamp_s is None else float(timestamp_s)
        self.n_frames += 1
        self.damaged += not complete
        if self.chain is None:
            return None
        cloud = self.chain(adc, frame=int(index), timestamp_s=t)
        self.n_points += len(cloud)
        return cloud

    def run(self, capture, frames, *, allow_partial: bool = False):
        """Yield a :class:`ProcessedFrame` for each index of ``frames`` of ``capture`` (calibrated first)."""
        self.calibrate(capture)
        for k in frames:
            f = capture.frame(k, allow_partial=allow_partial)
            t = int(f.index) * self.frame_period_s
            cloud = self.step(f.adc, f.index, t, complete=f.complete)
            yield ProcessedFrame(int(f.index), t, bool(f.complete), f.adc, cloud)


def process_frames(capture, chain, frames=None, *, allow_partial: bool = False, loop: FrameLoop | None = None):
    """Frames ``frames`` (indices; default all complete frames) of an open ``capture`` through ``chain``.

    The one frame loop (:class:`FrameLoop`): DC calibration from the capture's first frames, damaged frames
    counted, timestamps ``index * frame_period_s``. Pass ``loop`` to read its counters afterwards
    (``loop.damaged``, ``loop.n_points``); ``chain`` None reads the frames only.

    Yields
    ------
    ProcessedFrame

    Examples
    --------
    >>> from fmcw.config import RadarConfig
    >>> cfg = RadarConfig.default().replace(n_loops=16, n_samples=64)
    >>> class Zeros:  # anything with n_complete_frames and frame(k) is a capture here
    ...     n_complete_frames = 3
    ...     def frame(self, k, allow_partial=False):
    ...         from fmcw.capture import CaptureFrame
    ...         return CaptureFrame(k, np.zeros((16, 2, 4, 64, 2), np.int16))
    >>> [(f.index, len(f.cloud)) for f in process_frames(Zeros(), Chain(cfg), range(1, 3))]
    [(1, 0), (2, 0)]
    """
    if loop is None:
        loop = FrameLoop(chain)
    elif loop.chain is not chain:
        raise ParameterError("process_frames: loop was built for another chain")
    if frames is None:
        frames = range(int(capture.n_complete_frames))
    return loop.run(capture, frames, allow_partial=allow_partial)
