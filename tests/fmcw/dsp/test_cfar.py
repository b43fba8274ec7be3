"""CFAR: semantics against a brute-force model, TI thresholds, Pfa formulas and false-alarm rates, peak grouping."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.config import RadarConfig
from fmcw.dsp import (
    CfarParams,
    cfar_1d,
    cfar_ca,
    cfar_os,
    cfar_two_pass,
    false_alarm_probability,
    group_peaks,
    pfa_alpha,
    ti_threshold_log2,
)
from fmcw.errors import ParameterError


def brute_noise(line, i, p: CfarParams):
    """Direct transcription of the documented window rules."""
    n, g, w = len(line), p.guard_cells, p.window_cells
    lok = p.cyclic or i - g - w >= 0
    rok = p.cyclic or i + g + w <= n - 1
    if not (lok or rok):
        return np.inf, None
    left = [line[j % n] for j in range(i - g - w, i - g)] if lok else []
    right = [line[j % n] for j in range(i + g + 1, i + g + w + 1)] if rok else []
    both = lok and rok
    if p.mode == "OS":
        return sorted(left + right)[(p.k if both else p.k_one) - 1], both
    db, do = p.divisors
    if not both:
        return sum(left + right) / do, False
    if p.mode == "CA":
        return (sum(left) + sum(right)) / db, True
    f = max if p.mode == "CAGO" else min
    return f(sum(left), sum(right)) / db, True


@pytest.mark.parametrize("mode, shift", [("CA", None), ("CA", 3), ("CAGO", None), ("CAGO", 3), ("CASO", None),
                                         ("CASO", 3), ("OS", None)])
@pytest.mark.parametrize("cyclic", [False, True])
def test_cfar_matches_the_window_rules(mode, cyclic, shift):
    rng = np.random.default_rng(1)
    domain = "linear" if mode == "OS" else "log"
    p = CfarParams(mode, 2, 4, 1.5 if domain == "linear" else 0.7, domain, cyclic, shift)
    x = rng.exponential(size=(3, 37)) if domain == "linear" else rng.standard_normal((3, 37))
    det, noise = cfar_1d(x, p)
    for row in range(3):
        for i in range(37):
            nz, both = brute_noise(list(x[row]), i, p)
            if both is None:
                assert np.isinf(noise[row, i]) and not det[row, i]
                continue
            assert noise[row, i] == pytest.approx(nz, rel=1e-12, abs=1e-12)
            t = p.threshold if both else p.threshold_one
            want = x[row, i] > (nz + t if domain == "log" else nz * t)
            assert det[row, i] == want


def test_axis_argument_is_honoured():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((20, 30, 5))
    p = CfarParams("CA", 1, 3, 0.5, cyclic=True)
    d1, n1 = cfar_1d(x, p, axis=1)
    d2, n2 = cfar_1d(np.moveaxis(x, 1, -1), p, axis=-1)
    np.testing.assert_array_equal(d1, np.moveaxis(d2, -1, 1))
    np.testing.assert_allclose(n1, np.moveaxis(n2, -1, 1))


def test_ti_divide_shift_and_edges():
    # CA, window 4 each side, shift 3 = divide by 8 (the mean); at an edge TI divides the one window by 2^(shift-1)
    p = CfarParams("CA", 0, 4, 0.0, divide_shift=3)
    x = np.arange(16, dtype=float)
    _, noise = cfar_1d(x, p)
    assert noise[8] == pytest.approx((4 + 5 + 6 + 7 + 9 + 10 + 11 + 12) / 8)
    assert noise[0] == pytest.approx((1 + 2 + 3 + 4) / 4)  # right window only
    assert noise[15] == pytest.approx((11 + 12 + 13 + 14) / 4)  # left window only


def test_ti_threshold_conversions():
    # SDK 3.x: dB / 6 per channel, summed over channels
    assert ti_threshold_log2(15.0, 8) == pytest.approx(20.0)
    # SDK 2.x xWR16xx: 256 * n_virtual * TdB / 6 in Q8 of the sum
    assert ti_threshold_log2(256 * 8 * 15 / 6, 8, "linear") == pytest.approx(20.0)
    with pytest.raises(ParameterError):
        ti_threshold_log2(1.0, 8, "percent")


def test_sdk2_profile_gives_the_same_log2_threshold(data_file):
    cfg = RadarConfig.from_file(data_file("cfg/ti_mmwave_rospkg/1642es2_short_range.cfg"))
    c = cfg.processing.cfar_range
    p = CfarParams.from_settings(c, cfg.n_virtual)
    if c.dialect == "3.x":
        assert p.threshold == pytest.approx(ti_threshold_log2(c.threshold_raw, cfg.n_virtual, "db"))
    else:
        assert p.threshold == pytest.approx(ti_threshold_log2(c.threshold_raw, cfg.n_virtual, "linear"))


def test_pfa_closed_forms():
    n = 16
    assert pfa_alpha(1e-4, n) == pytest.approx(n * (1e-4 ** (-1 / n) - 1))
    a = pfa_alpha(1e-4, n)
    assert false_alarm_probability(a, n) == pytest.approx(1e-4, rel=1e-9)
    # OS single look: prod (N - i) / (N - i + alpha)
    a = 7.0
    want = np.prod([(n - i) / (n - i + a) for i in range(12)])
    assert false_alarm_probability(a, n, "OS", k=12) == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("mode, n, k", [("CA", 16, 0), ("CASO", 8, 0), ("CAGO", 8, 0), ("OS", 16, 12)])
@pytest.mark.parametrize("looks", [1, 4])
def test_pfa_formula_against_monte_carlo(mode, n, k, looks):
    rng = np.random.default_rng(10 + looks)
    pfa = 2e-3
    a = pfa_alpha(pfa, n, mode, k=k, n_looks=looks)
    assert false_alarm_probability(a, n, mode, k=k, n_looks=looks) == pytest.approx(pfa, rel=1e-3)
    m = 300_000
    x = rng.gamma(looks, size=m)
    cells = rng.gamma(looks, size=(m, 2 * n if mode in ("CASO", "CAGO") else n))
    if mode == "CA":
        z = cells.mean(axis=1)
    elif mode == "OS":
        z = np.sort(cells, axis=1)[:, k - 1]
    else:
        halves = cells[:, :n].mean(axis=1), cells[:, n:].mean(axis=1)
        z = np.minimum(*halves) if mode == "CASO" else np.maximum(*halves)
    count = int(np.sum(x > a * z))
    sigma = np.sqrt(m * pfa * (1 - pfa))
    assert abs(count - m * pfa) < 5 * sigma, (count, m * pfa)


@pytest.mark.parametrize("mode", ["CA", "OS"])
@pytest.mark.parametrize("cyclic", [False, True])
def test_false_alarm_rate_on_noise(mode, cyclic):
    """Exponential noise through the CFAR kernel: the rate of detections is Pfa, edges included."""
    rng = np.random.default_rng(3 if cyclic else 4)
    pfa = 1e-3
    p = CfarParams.from_pfa(pfa, mode, guard_cells=2, window_cells=8, cyclic=cyclic)
    noise = rng.exponential(size=(4000, 64))  # 256000 cells, 18 of 64 per row at the edges when not cyclic
    det, _ = cfar_1d(noise, p)
    count = int(det.sum())
    m = noise.size
    sigma = np.sqrt(m * pfa * (1 - pfa))
    assert abs(count - m * pfa) < 5 * sigma, (count, m * pfa)
    if not cyclic:  # the one-sided edge cells keep the same Pfa through their own threshold
        edge = np.r_[0:10, 54:64]
        me = noise[:, edge].size
        ce = int(det[:, edge].sum())
        assert abs(ce - me * pfa) < 5 * np.sqrt(me * pfa), (ce, me * pfa)


def test_multi_look_pfa_thresholds_in_the_chain_settings():
    p = CfarParams.from_pfa(1e-4, "CASO", 4, 8, n_looks=8)
    assert p.domain == "linear" and p.threshold > 1 and p.threshold_one > 1
    assert false_alarm_probability(p.threshold, 8, "CASO", n_looks=8) == pytest.approx(1e-4, rel=1e-3)


def test_convenience_wrappers_and_errors():
    x = np.zeros(40)
    x[20] = 50.0
    det, _ = cfar_ca(x, 2, 4, 10.0)
    assert np.flatnonzero(det).tolist() == [20]
    det, _ = cfar_os(np.r_[np.ones(20), 100.0, np.ones(19)], 1, 4, 5.0, k=6)
    assert np.flatnonzero(det).tolist() == [20]
    with pytest.raises(ParameterError, match="mode"):
        CfarParams("XX", 1, 4, 1.0)
    with pytest.raises(ParameterError, match="linear"):
        CfarParams("OS", 1, 4, 1.0, domain="log")
    with pytest.raises(ParameterError):
        CfarParams("CA", 1, 0, 1.0)
    with pytest.raises(ParameterError):
        pfa_alpha(1.5, 16)


def test_two_pass_and_peak_grouping():
    det = np.zeros((32, 16))
    det[10, 3] = 30.0
    det[11, 3] = 25.0  # a range neighbour, weaker
    det[10, 4] = 24.0  # a Doppler neighbour, weaker
    det[20, 8] = 28.0
    pr = CfarParams("CASO", 1, 4, 10.0)
    pd = CfarParams("CA", 1, 4, 10.0, cyclic=True)
    r, d, noise = cfar_two_pass(det, pr, pd)
    cells = set(zip(r.tolist(), d.tolist()))
    assert {(10, 3), (20, 8)} <= cells
    keep = group_peaks(det, r, d)
    assert set(zip(r[keep].tolist(), d[keep].tolist())) == {(10, 3), (20, 8)}
    # CFAR-qualified: a stronger neighbour counts only when it is itself a detection
    det2 = det.copy()
    det2[10, 2] = 40.0
    keep_plain = group_peaks(det2, np.array([10]), np.array([3]), scheme=1)
    keep_qual = group_peaks(det2, np.array([10]), np.array([3]), scheme=2)
    assert not keep_plain[0] and keep_qual[0]
    # only along range: the Doppler neighbour does not matter
    keep_r = group_peaks(det2, np.array([10]), np.array([3]), in_doppler=False)
    assert keep_r[0]
    r2, d2, _ = cfar_two_pass(det, pr, pd, order=("doppler", "range"))
    assert {(10, 3), (20, 8)} <= set(zip(r2.tolist(), d2.tolist()))
