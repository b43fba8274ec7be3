"""Lane layouts, I/Q order and int16 <-> complex of fmcw.capture.layout."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmcw.capture import FrameLayout, LaneLayout, adc_to_complex64, complex_to_adc, normalize_iq_order
from fmcw.config import RadarConfig
from fmcw.errors import ParameterError


def test_two_lane_complex_groups_pairs_of_samples():
    # one chirp, one RX, 4 samples: I(n) = 10 + n, Q(n) = 20 + n
    lay = FrameLayout(1, 1, 1, 4, LaneLayout(lanes=2))
    adc = np.zeros(lay.shape, np.int16)
    adc[0, 0, 0, :, 0] = [10, 11, 12, 13]
    adc[0, 0, 0, :, 1] = [20, 21, 22, 23]
    assert lay.encode(adc).tolist() == [10, 11, 20, 21, 12, 13, 22, 23]
    q_first = FrameLayout(1, 1, 1, 4, LaneLayout(lanes=2, iq_order="q-first"))
    assert q_first.encode(adc).tolist() == [20, 21, 10, 11, 22, 23, 12, 13]
    assert (q_first.decode(np.array([20, 21, 10, 11, 22, 23, 12, 13], np.int16)) == adc).all()


def test_two_lane_chirps_are_loop_major_with_rx_blocks():
    lay = FrameLayout(2, 2, 3, 2, LaneLayout(lanes=2))
    adc = np.zeros(lay.shape, np.int16)
    for loop in range(2):
        for tx in range(2):
            for rx in range(3):
                adc[loop, tx, rx, :, 0] = 1000 * loop + 100 * tx + 10 * rx + np.arange(2)
    words = lay.encode(adc).reshape(4, 3, 4)  # chirps in time order, RX blocks, one group each
    assert words[:, :, 0].tolist() == [[0, 10, 20], [100, 110, 120], [1000, 1010, 1020], [1100, 1110, 1120]]


def test_four_lane_complex_is_i_of_every_lane_then_q():
    lay = FrameLayout(1, 1, 4, 2, LaneLayout(lanes=4, lane_slots=4))
    adc = np.zeros(lay.shape, np.int16)
    for rx in range(4):
        adc[0, 0, rx, :, 0] = 10 * rx + np.arange(2)
        adc[0, 0, rx, :, 1] = 100 + 10 * rx + np.arange(2)
    assert lay.encode(adc).tolist() == [0, 10, 20, 30, 100, 110, 120, 130, 1, 11, 21, 31, 101, 111, 121, 131]


def test_four_lane_padded_slots_and_real_data():
    lay = FrameLayout(1, 1, 2, 2, LaneLayout(lanes=4, lane_slots=4))
    adc = np.arange(8, dtype=np.int16).reshape(lay.shape)  # rx0: (0,1),(2,3)  rx1: (4,5),(6,7)
    assert lay.encode(adc).tolist() == [0, 4, 0, 0, 1, 5, 0, 0, 2, 6, 0, 0, 3, 7, 0, 0]
    real = FrameLayout(1, 1, 2, 3, LaneLayout(lanes=4, complex_adc=False, lane_slots=2))
    x = np.array([[[[1, 2, 3], [4, 5, 6]]]], np.int16)
    assert real.encode(x).tolist() == [1, 4, 2, 5, 3, 6]
    real2 = FrameLayout(1, 1, 2, 3, LaneLayout(lanes=2, complex_adc=False))
    assert real2.encode(x).tolist() == [1, 2, 3, 4, 5, 6]
    assert real2.frame_bytes == 12 and real2.shape == (1, 1, 2, 3)


@st.composite
def layouts(draw):
    lanes = draw(st.sampled_from([2, 4]))
    complex_adc = draw(st.booleans())
    n_rx = draw(st.integers(1, 4))
    n_samples = draw(st.integers(1, 6))
    if lanes == 2 and complex_adc:
        n_samples *= 2
    slots = draw(st.integers(n_rx, 4)) if lanes == 4 else 4
    lane = LaneLayout(lanes, draw(st.sampled_from(["i-first", "q-first"])), complex_adc, slots)
    return FrameLayout(draw(st.integers(1, 3)), draw(st.integers(1, 3)), n_rx, n_samples, lane)


@settings(max_examples=150, deadline=None)
@given(layouts(), st.integers(0, 2**32 - 1))
def test_encode_decode_round_trip(lay, seed):
    rng = np.random.default_rng(seed)
    adc = rng.integers(-32768, 32768, lay.shape).astype(np.int16)
    words = lay.encode(adc)
    assert words.dtype == np.int16 and words.size == lay.frame_words
    assert lay.frame_bytes == 2 * words.size == len(lay.to_bytes(adc))
    back = lay.decode(words)
    assert back.dtype == np.int16 and back.shape == lay.shape
    assert (back == adc).all()
    # the flat stream of one frame is the frame in recorded order
    flat = lay.lane.decode_flat(words)
    if lay.complex_adc:
        if lay.lane.lanes == 2:
            assert (flat == adc.reshape(-1, 2)).all()
        else:
            assert (flat.reshape(lay.n_loops, lay.n_tx, lay.n_samples, lay.lane.lane_slots, 2)[..., : lay.n_rx, :]
                    == adc.transpose(0, 1, 3, 2, 4)).all()
        assert (lay.lane.encode_flat(flat) == words).all()


def test_iq_order_names():
    assert normalize_iq_order("IQ") == "i-first"
    assert normalize_iq_order("q_first") == "q-first"
    with pytest.raises(ParameterError, match="iq_order"):
        normalize_iq_order("sideways")


def test_layout_validation_messages():
    with pytest.raises(ParameterError, match="n_samples = 5 must be even"):
        FrameLayout(1, 1, 1, 5)
    with pytest.raises(ParameterError, match="n_loops = 0"):
        FrameLayout(0, 1, 1, 4)
    with pytest.raises(ParameterError, match="lanes = 3"):
        LaneLayout(lanes=3)
    with pytest.raises(ParameterError, match="lane_slots = 2"):
        FrameLayout(1, 1, 3, 4, LaneLayout(lanes=4, lane_slots=2))
    lay = FrameLayout(1, 1, 1, 4)
    with pytest.raises(ParameterError, match="shape"):
        lay.encode(np.zeros((1, 1, 1, 4), np.int16))
    with pytest.raises(ParameterError, match="int16 range"):
        lay.encode(np.full(lay.shape, 40000))
    with pytest.raises(ParameterError, match="one frame has 8"):
        lay.decode(np.zeros(6, np.int16))


def test_adc_to_complex64_and_back():
    adc = np.array([[[1, -2], [32767, -32768]]], np.int16)
    z = adc_to_complex64(adc)
    assert z.dtype == np.complex64 and z.shape == (1, 2)
    assert z.tolist() == [[1 - 2j, 32767 - 32768j]]
    assert (complex_to_adc(z) == adc).all()
    assert complex_to_adc(np.array([1e6 - 1e6j])).tolist() == [[32767, -32768]]
    real = adc_to_complex64(np.array([[3, 4, 5]], np.int16), complex_adc=False)
    assert real.tolist() == [[3, 4, 5]]
    out = np.empty((1, 2), np.complex64)
    assert adc_to_complex64(adc, out=out) is out
    with pytest.raises(ParameterError):
        adc_to_complex64(np.zeros((3, 3), np.int16), complex_adc=True)


def test_from_config_default_profile():
    cfg = RadarConfig.default()
    lay = FrameLayout.from_config(cfg)
    assert lay.shape == (cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2) == (128, 2, 4, 128, 2)
    assert lay.frame_bytes == cfg.frame_bytes
    assert lay.iq_order == ("q-first" if cfg.iq_swap else "i-first")
    assert lay.lane.lanes == 2
    assert FrameLayout.from_config(cfg, iq_order="i-first").iq_order == "i-first"
    four = FrameLayout.from_config(cfg, device="xwr14xx")
    assert four.lane.lanes == 4 and four.frame_bytes == cfg.frame_bytes
    assert FrameLayout.from_config(cfg, device="IWR1443").lane.lanes == 4
    with pytest.raises(ParameterError, match="device"):
        FrameLayout.from_config(cfg, device="xwr99xx")
