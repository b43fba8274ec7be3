"""The chain end to end: simulated targets recovered, fast chain == numpy reference, real capture."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.boards import Mounting, get_board
from fmcw.chain import STAGES, Chain
from fmcw.config import RadarConfig
from fmcw.dsp import CfarParams, rcs_calibration_db, ti_threshold_log2
from fmcw.dsp.batched_fft import fftw_available
from fmcw.errors import ParameterError
from fmcw.pointcloud import POINT_FIELDS, PointCloud
from fmcw.reference import ReferenceChain
from fmcw.simulate import Scatterer, point_target, sample_times_s, simulate_frame


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default()


@pytest.fixture(scope="module")
def chain(cfg):
    return Chain(cfg)


def mid_frame_s(cfg):
    """Mean sample time of frame 0: a moving target is estimated where it is then."""
    return float(sample_times_s(cfg, 0).mean())


def target(cfg, range_m, velocity_mps=0.0, azimuth_deg=0.0, elevation_deg=0.0, rcs_dbsm=0.0, mounting=None):
    return point_target(range_m, velocity_mps, azimuth_deg, elevation_deg, rcs_dbsm=rcs_dbsm,
                        time_s=mid_frame_s(cfg), mounting=mounting)


def nearest(cloud, range_m, velocity_mps, cfg=None):
    """The strongest point within 2 cells of (range, velocity), else None."""
    p = cloud.points
    cfg = RadarConfig.default() if cfg is None else cfg
    cfg_r, cfg_v = cfg.range_resolution_m, cfg.velocity_resolution_mps
    near = (np.abs(p["range_m"] - range_m) < 2 * cfg_r) & (np.abs(p["velocity_mps"] - velocity_mps) < 2 * cfg_v)
    if not near.any():
        return None
    cand = p[near]
    return cand[np.argmax(cand["snr_db"])]


def check_recovered(cfg, cloud, truth, clutter_removed=True):
    res_r, res_v = cfg.range_resolution_m, cfg.velocity_resolution_mps
    for r, v, az in truth:
        pt = nearest(cloud, r, v, cfg)
        assert pt is not None, f"target at {r} m, {v} m/s, {az} deg not found in {cloud.points[['range_m', 'velocity_mps']]}"
        assert abs(pt["range_m"] - r) <= 0.25 * res_r, (r, pt["range_m"])
        assert abs(pt["velocity_mps"] - v) <= 0.25 * res_v, (v, pt["velocity_mps"])
        err = (np.degrees(pt["azimuth_rad"]) - az + 180.0) % 360.0 - 180.0
        assert abs(err) <= 2.0, (az, np.degrees(pt["azimuth_rad"]))


# ---------------------------------------------------------------- recovery

@pytest.mark.parametrize("range_m, velocity_mps, azimuth_deg", [
    (0.8, 0.5, 0.0),        # near, slow, boresight
    (2.0, 1.0, 20.0),
    (3.1, -2.5, -40.0),
    (4.4, 3.7, 55.0),       # wide angle, fast
    (5.6, -4.2, -60.0),     # far, fast, wide
    (1.5, 0.1, -10.0),      # barely moving
])
def test_single_target_recovered(cfg, chain, range_m, velocity_mps, azimuth_deg):
    adc = simulate_frame(cfg, target(cfg, range_m, velocity_mps, azimuth_deg), seed=3)
    check_recovered(cfg, chain(adc), [(range_m, velocity_mps, azimuth_deg)])


def test_several_targets_recovered(cfg, chain):
    truth = [(0.9, -1.0, 30.0), (2.2, 1.5, -25.0), (3.3, -3.0, 45.0), (4.8, 2.0, 0.0), (5.5, 0.8, -50.0)]
    sc = Scatterer.concatenate([target(cfg, r, v, a, rcs_dbsm=5.0) for r, v, a in truth])
    check_recovered(cfg, chain(simulate_frame(cfg, sc, seed=4)), truth)


def test_static_targets_need_clutter_removal_off(cfg):
    truth = [(1.2, 0.0, 15.0), (3.6, 0.0, -35.0)]
    sc = Scatterer.concatenate([target(cfg, r, v, a, rcs_dbsm=5.0) for r, v, a in truth])
    adc = simulate_frame(cfg, sc, seed=5)
    check_recovered(cfg, Chain(cfg, clutter_removal=False)(adc), truth)
    removed = Chain(cfg)(adc)  # the profile's clutterRemoval 1 takes static reflectors out
    assert all(nearest(removed, r, v) is None or nearest(removed, r, v)["snr_db"] < 30 for r, v, _ in truth)


def test_velocity_sign_is_range_rate(cfg, chain):
    away = chain(simulate_frame(cfg, target(cfg, 2.5, 2.0, 0.0), seed=6))
    towards = chain(simulate_frame(cfg, target(cfg, 2.5, -2.0, 0.0), seed=6))
    assert away.points["velocity_mps"][np.argmax(away.points["snr_db"])] > 1.9
    assert towards.points["velocity_mps"][np.argmax(towards.points["snr_db"])] < -1.9


def test_positions_follow_the_convention(cfg, chain):
    pc = chain(simulate_frame(cfg, target(cfg, 3.0, 1.0, 30.0), seed=7))
    p = pc.points[np.argmax(pc.points["snr_db"])]
    assert p["x_m"] == pytest.approx(3.0 * np.sin(np.radians(30.0)), abs=0.05)  # +x: to the right
    assert p["y_m"] == pytest.approx(3.0 * np.cos(np.radians(30.0)), abs=0.05)
    assert abs(p["z_m"]) < 1e-6


def test_elevation_on_a_three_tx_board():
    cfg = RadarConfig.default().replace(tx_order=(0, 2, 1))
    board = get_board("AWR1843BOOST")
    chain = Chain(cfg, board)
    for az, el in [(20.0, 15.0), (-30.0, -10.0), (0.0, 25.0)]:
        sc = target(cfg, 2.5, 1.0, az, el)
        pc = chain(simulate_frame(cfg, sc, board=board, seed=8))
        p = pc.points[np.argmax(pc.points["snr_db"])]
        assert np.degrees(p["elevation_rad"]) == pytest.approx(el, abs=2.0)
        assert np.degrees(p["azimuth_rad"]) == pytest.approx(az, abs=2.0)
        assert np.sign(p["z_m"]) == np.sign(el)  # above the board: z > 0
        assert az == 0.0 or np.sign(p["x_m"]) == np.sign(az)  # to the right: x > 0


@pytest.mark.parametrize("dz", [0.6, -0.45])
def test_elevation_radar_mounting_gives_world_height(cfg, dz):
    """R-2 (README drawing: roll -90°, turned counter-clockwise seen from behind) at 1 m: a target
    above it comes out above 1 m, one below it below (simulator + chain + mounting)."""
    m = Mounting.elevation_radar((0.0, 0.0, 1.0))
    world = np.array([0.3, 2.5, 1.0 + dz])
    d = world - np.asarray(m.position_m)
    sc = Scatterer(position_m=world[None], velocity_mps=(1.0 * d / np.linalg.norm(d))[None], rcs_dbsm=np.array([5.0]),
                   time_s=np.array([mid_frame_s(cfg)]))
    adc = simulate_frame(cfg, sc, mounting=m, seed=9)
    pc = Chain(cfg, mounting=m)(adc)
    p = pc.points[np.argmax(pc.points["snr_db"])]
    assert np.sign(p["z_m"] - 1.0) == np.sign(dz)
    assert p["z_m"] == pytest.approx(world[2], abs=0.05)  # the turned board's azimuth is world elevation
    assert p["y_m"] == pytest.approx(np.sqrt(np.sum(d ** 2) - d[2] ** 2), abs=0.05)
    assert abs(p["x_m"]) < 1e-6  # and it cannot resolve world x: the point lies in its own x-y plane


@pytest.mark.parametrize("wx", [0.25, -0.3])
def test_elevation_radar_phase_ramp_gives_world_height(cfg, wx):
    """The phase-ramp path: R-2's channels (TDM order) with a phase growing by π·Wx each, TI's x = R·Wx
    on the turned board, is a target Wx·R above the radar in the world (below for Wx < 0)."""
    m = Mounting.elevation_radar((0.0, 0.0, 1.2))
    rbin, kd = 48, 10
    n = np.arange(cfg.n_samples)
    t_chirp = np.arange(cfg.n_loops)[:, None] * cfg.n_tx + np.arange(cfg.n_tx)[None, :]
    slow = np.exp(2j * np.pi * kd * t_chirp / (cfg.n_loops * cfg.n_tx))
    chan = np.exp(1j * np.pi * wx * np.arange(cfg.n_tx * cfg.n_rx)).reshape(cfg.n_tx, cfg.n_rx)
    x = 500.0 * slow[:, :, None, None] * chan[None, :, :, None] * np.exp(2j * np.pi * rbin * n / cfg.n_samples)
    x = x + np.random.default_rng(1).normal(0, 3, x.shape)
    p = Chain(cfg, mounting=m)(x.astype(np.complex64)).points
    p = p[np.argmax(p["snr_db"])]
    r = rbin * cfg.range_resolution_m
    assert np.sign(p["z_m"] - 1.2) == np.sign(wx)
    assert p["z_m"] - 1.2 == pytest.approx(r * wx, abs=0.01 * r)


def test_rcs_calibration(cfg):
    ch = Chain(cfg)
    ref = ch(simulate_frame(cfg, target(cfg, 2.0, 1.0, 0.0, rcs_dbsm=0.0), seed=10))
    p = ref.points[np.argmax(ref.points["snr_db"])]
    cal = rcs_calibration_db(p["range_m"], 10 ** (p["power_db"] / 20.0), 0.0)
    ch2 = Chain(cfg, rcs_calibration_db=cal)
    pc = ch2(simulate_frame(cfg, target(cfg, 4.0, -1.0, 10.0, rcs_dbsm=10.0), seed=11))
    q = pc.points[np.argmax(pc.points["snr_db"])]
    assert q["rcs_dbsm"] == pytest.approx(10.0, abs=1.5)
    assert q["rcs_db"] == pytest.approx(20 * np.log10(4 * np.pi * q["range_m"] ** 2 * 10 ** (q["power_db"] / 20)),
                                        abs=1e-3)


# ---------------------------------------------------------------- fast == reference


def assert_same_cloud(a: PointCloud, b: PointCloud):
    assert len(a) == len(b), (a.points[["range_bin", "doppler_bin"]], b.points[["range_bin", "doppler_bin"]])
    if not len(a):
        return
    pa, pb = a.points, b.points
    np.testing.assert_array_equal(pa["range_bin"], pb["range_bin"])
    np.testing.assert_array_equal(pa["doppler_bin"], pb["doppler_bin"])
    for f in POINT_FIELDS:
        if f in ("range_bin", "doppler_bin", "frame", "timestamp_s"):
            np.testing.assert_array_equal(pa[f], pb[f])
            continue
        tol = 2e-3 if f in ("snr_db", "power_db", "rcs_db", "rcs_dbsm") else 2e-4
        np.testing.assert_allclose(pa[f], pb[f], atol=tol, rtol=0, err_msg=f)


SCENE = [(2.0, 1.0, 20.0, 0.0), (4.0, -2.0, -35.0, 5.0), (1.0, 0.0, 5.0, -5.0), (5.5, 3.0, 50.0, 10.0),
         (2.05, 1.0, -30.0, 0.0)]


@pytest.fixture(scope="module")
def scene_adc(cfg):
    sc = Scatterer.concatenate([target(cfg, r, v, a, rcs_dbsm=s) for r, v, a, s in SCENE])
    return simulate_frame(cfg, sc, seed=12)


@pytest.mark.parametrize("opts", [
    {},
    {"clutter_removal": False},
    {"cfar_pfa": 1e-4},
    {"cfar_pfa": 1e-3, "cfar_mode": "OS"},
    {"cfar_order": "doppler-range"},
    {"extended_max_velocity": True},
    {"peak_grouping": False},
    {"multi_obj_beamforming": 0.2, "doppler_compensation": False},
    {"range_window": "hann", "doppler_window": ("kaiser", 6.0), "n_range_fft": 256, "max_points": 3},
    {"rx_phase_comp": np.exp(1j * np.linspace(0, 1, 8)), "range_bias_m": 0.03},
], ids=lambda o: ",".join(sorted(o)) or "profile")
def test_fast_chain_equals_reference(cfg, scene_adc, opts):
    assert_same_cloud(Chain(cfg, **opts)(scene_adc, 3, 1.5), ReferenceChain(cfg, **opts)(scene_adc, 3, 1.5))


@pytest.mark.parametrize("backend", ["scipy", pytest.param("fftw", marks=pytest.mark.skipif(
    not fftw_available(), reason="pyfftw not installed"))])
def test_fast_chain_equals_reference_with_either_fft_backend(cfg, scene_adc, backend):
    chain = Chain(cfg, fft_backend=backend)
    assert chain.fft_backend == backend
    assert_same_cloud(chain(scene_adc, 3, 1.5), ReferenceChain(cfg)(scene_adc, 3, 1.5))


def test_fast_equals_reference_three_tx_and_dc_calibration():
    cfg = RadarConfig.default().replace(tx_order=(0, 2, 1), n_loops=64)
    board = get_board("AWR1843BOOST")
    sc = Scatterer.concatenate([target(cfg, 2.0, 1.0, 20.0, 10.0, 5.0), target(cfg, 3.5, -1.5, -15.0, -8.0, 5.0)])
    opts = {"calib_dc_range_sig": True, "clutter_removal": False}
    fast, ref = Chain(cfg, board, **opts), ReferenceChain(cfg, board, **opts)
    for k in range(6):  # 256 chirps of calibration = 4 frames of 64 loops, then compensated frames
        adc = simulate_frame(cfg, sc, board=board, frame_index=k, seed=13)
        assert_same_cloud(fast(adc, k), ref(adc, k))
    assert fast.dc_signature is not None


def test_real_adc_profile():
    text = RadarConfig.default().to_text().replace("adcbufCfg -1 0 1 1 1", "adcbufCfg -1 1 1 1 1")
    cfg = RadarConfig.from_text(text.replace("adcCfg 2 1", "adcCfg 2 0"))
    assert not cfg.complex_adc
    adc = simulate_frame(cfg, target(cfg, 2.0, 1.0, 20.0, rcs_dbsm=5.0), seed=14)
    assert adc.shape == (cfg.n_loops, 2, 4, cfg.n_samples) and adc.dtype == np.int16
    fast = Chain(cfg)(adc)
    check_recovered(cfg, fast, [(2.0, 1.0, 20.0)])
    assert_same_cloud(fast, ReferenceChain(cfg)(adc))


def test_batch_equals_frames_and_complex_input(cfg, chain, scene_adc):
    batch = np.stack([scene_adc, scene_adc[::-1].copy()])
    clouds = chain(batch, frame=5, timestamp_s=2.0)
    assert isinstance(clouds, list) and len(clouds) == 2
    assert_same_cloud(clouds[0], chain(scene_adc, 5, 2.0))
    assert clouds[1].frame == 6 and clouds[1].timestamp_s == pytest.approx(2.0 + cfg.frame_period_s)
    cube = (scene_adc[..., 0] + 1j * scene_adc[..., 1]).astype(np.complex64)
    assert_same_cloud(chain(cube, 5, 2.0), clouds[0])
    assert set(chain.timings) == set(STAGES) and all(v > 0 for v in chain.timings.values())


def test_bad_input_is_refused(chain):
    with pytest.raises(ParameterError, match="shape"):
        chain(np.zeros((3, 2, 4, 128, 2), np.int16))
    with pytest.raises(ParameterError):
        Chain(RadarConfig.default(), n_doppler_fft=100)
    with pytest.raises(ParameterError):
        Chain(RadarConfig.default(), cfar_pfa=1e-3, detection="log2")


def test_empty_frame_gives_empty_cloud(cfg, chain):
    pc = chain(np.zeros((cfg.n_loops, 2, 4, cfg.n_samples, 2), np.int16), frame=2)
    assert len(pc) == 0 and pc.frame == 2


# ---------------------------------------------------------------- real capture


def test_real_capture_processes_end_to_end(data_file, raw_capture_cfg):
    from fmcw.capture import open_capture

    cfg = raw_capture_cfg
    cap = open_capture(data_file("raw/xwr16xx_2tx4rx_128s_255loops.bin"), cfg)
    assert cap.n_complete_frames == 4
    chain = Chain(cfg)
    clouds = [chain(cap[k], k) for k in range(len(cap))]
    assert all(len(c) > 0 for c in clouds)
    # the strongest reflectors of a plain range FFT (mean power over loops and channels, beyond 1 m)
    adc = cap[0]
    x = adc[..., 0].astype(np.float64) + 1j * adc[..., 1]
    profile = (np.abs(np.fft.fft(x * np.hanning(cfg.n_samples), axis=-1)) ** 2).mean(axis=(0, 1, 2))
    # the same range window as the profile's cfarFovCfg (1 m to 28 m)
    first = int(np.ceil(1.0 / cfg.range_resolution_m))
    last = int(28.0 / cfg.range_resolution_m)
    peaks = [k for k in range(first, min(last, cfg.n_samples - 1)) if profile[k] > profile[k - 1] and profile[k] >= profile[k + 1]]
    strongest = sorted(peaks, key=lambda k: -profile[k])[:3]
    for c in clouds:
        static = c.points[c.points["doppler_bin"] == 0]
        bins = static["range_m"] / cfg.range_resolution_m
        for k in strongest:
            assert np.min(np.abs(bins - k)) <= 1.0, (k, np.sort(bins))
