"""The real DCA1000 recordings in FMCW_DATA: sizes, I/Q order and the look of real ADC data."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.capture import FrameLayout, LaneLayout, adc_to_complex64, open_capture
from fmcw.config import RadarConfig
from fmcw.errors import CaptureError

STUDIO = "raw/xwr16xx_2tx4rx_128s_255loops.bin"
PCAP = "pcap/dca1000_one_frame.pcap"
PCAP_CFG = "pcap/xwr18xx_profile.cfg"
PCAP_CMDS = "pcap/dca1000_config_commands.pcap"


def _spectrum(z, axis=-1):
    """Mean power per beat-frequency bin, per-chirp mean removed, Hann window."""
    z = z - z.mean(axis=axis, keepdims=True)
    n = z.shape[axis]
    return (np.abs(np.fft.fft(z * np.hanning(n), axis=axis)) ** 2).reshape(-1, n).mean(axis=0)


def _pos_neg(p, guard):
    """Power at positive over negative beat frequencies, ``guard`` bins around DC and Nyquist left out."""
    n = p.size
    return p[guard: n // 2 - guard].sum() / p[n // 2 + guard: n - guard].sum()


@pytest.fixture(scope="module")
def studio_cfg(raw_capture_cfg):
    """The Studio capture's profile (tests/conftest.py)."""
    return raw_capture_cfg


def test_studio_capture_sizes(data_file, studio_cfg):
    path = data_file(STUDIO)
    assert studio_cfg.frame_bytes == 255 * 2 * 4 * 128 * 4 == 1_044_480
    with open_capture(path, studio_cfg) as cap:
        assert cap.format == "studio" and cap.layout.iq_order == "i-first"
        assert (cap.n_frames, cap.n_complete_frames) == (5, 4)
        assert cap.trailing_bytes == 4_190_862 - 4 * 1_044_480 == 12_942
        assert cap.lost_packets == 0 and len(cap) == 4
        with pytest.raises(CaptureError, match="frame 4 is truncated"):
            cap[4]
        part = cap.frame(4, allow_partial=True)
        assert part.missing_bytes == 1_044_480 - 12_942 and not part.complete
        assert cap[0].shape == (255, 2, 4, 128, 2) and cap[0].dtype == np.int16


def test_studio_capture_looks_like_real_adc_data(data_file, studio_cfg):
    with open_capture(data_file(STUDIO), studio_cfg) as cap:
        adc = cap[:].astype(np.float64)  # (4, 255, 2, 4, 128, 2)
        i, q = adc[..., 0], adc[..., 1]
        # centred, I and Q of comparable power, not zero-filled
        assert abs(i.mean()) < 0.1 * i.std() and abs(q.mean()) < 0.1 * q.std()
        assert 1 / 3 < i.var() / q.var() < 3
        assert (adc == 0).mean() < 0.01
        # the 2-lane pairing: I and Q nearly uncorrelated; pairing words as I, Q, I, Q would
        # put neighbouring samples of one channel together (correlation near 1)
        words = np.frombuffer(data_file(STUDIO).read_bytes()[: cap.frame_bytes], "<i2").astype(float)
        assert abs(np.corrcoef(i[0].ravel(), q[0].ravel())[0, 1]) < 0.5
        assert np.corrcoef(words[0::2], words[1::2])[0, 1] > 0.8
        # complex 1x sampling rejects the image band: with the right I/Q order the reflections
        # sit at positive beat frequencies
        z = adc_to_complex64(cap[0])
        assert _pos_neg(_spectrum(z), 5) > 10
        assert _pos_neg(_spectrum(np.conj(z)), 5) < 0.1
        # static reflectors: the same range profile, the same peaks, in every frame
        profiles = [_spectrum(adc_to_complex64(cap[k])) for k in range(4)]
        top = [set(np.argsort(p[:64])[::-1][:5]) for p in profiles]
        assert all(t == top[0] for t in top)
        for p in profiles[1:]:
            assert np.corrcoef(np.log(profiles[0]), np.log(p))[0, 1] > 0.99
        # clear peaks: 30 dB above the floor of the (rejected) image band, and valleys between them
        p = 10 * np.log10(profiles[0])
        assert p[5:60].max() - np.median(p[68:124]) > 30
        assert p[5:60].max() - p[5:60].min() > 15


def test_pcap_one_frame_flat_stream_is_q_first(data_file):
    path = data_file(PCAP)
    with open_capture(path, iq_order="q-first") as cap:
        assert cap.format == "pcap" and cap.n_packets == 12 and cap.lost_packets == 0
        assert cap.data_bytes == cap.stream_bytes == 16_384
        assert cap.n_flat_samples == 4096
        assert cap.info["other_ports"] == {4096: 6}
        flat = cap.read_flat()
    # per chirp 4 RX blocks of 256 samples (xWR18xx, 2 lanes): 4 chirps in 16 KB
    z = adc_to_complex64(flat).reshape(4, 4, 256)
    assert _pos_neg(_spectrum(z), 3) > 10  # Q first: the signal is at positive beat frequencies
    with open_capture(path, iq_order="i-first") as cap:
        z_wrong = adc_to_complex64(cap.read_flat()).reshape(4, 4, 256)
    assert _pos_neg(_spectrum(z_wrong), 3) < 0.1
    assert (z_wrong == (1j * np.conj(z)).astype(np.complex64)).all()  # swapping I and Q: j * conj


def test_pcap_with_its_profile_holds_an_eighth_of_a_frame(data_file):
    cfg = RadarConfig.from_file(data_file(PCAP_CFG))
    assert cfg.iq_swap and cfg.frame_bytes == 16 * 2 * 4 * 256 * 4 == 131_072
    with open_capture(data_file(PCAP), cfg, device="xwr18xx") as cap:
        assert cap.layout.iq_order == "q-first" and cap.layout == FrameLayout(16, 2, 4, 256, LaneLayout(2, "q-first"))
        assert (cap.n_frames, cap.n_complete_frames, cap.trailing_bytes) == (1, 0, 16_384)
        assert any("less than one frame" in w for w in cap.warnings)
        with pytest.raises(CaptureError, match="truncated"):
            cap[0]
        part = cap.frame(0, allow_partial=True)
        assert part.missing_bytes == 131_072 - 16_384
        # the 16 KB are the first two loops (4 chirps) of the frame
        assert (adc_to_complex64(part.adc[:2]).reshape(-1) ==
                adc_to_complex64(cap.read_flat())).all()


def test_config_command_pcap_has_no_adc_data(data_file):
    with open_capture(data_file(PCAP_CMDS), RadarConfig.default()) as cap:
        assert (cap.n_frames, cap.n_packets, cap.lost_packets) == (0, 0, 0)
        assert cap.info["other_ports"] == {4096: 10}
        assert any("no DCA1000 data packets" in w for w in cap.warnings)
