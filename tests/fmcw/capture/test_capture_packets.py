"""Lost, reordered, duplicated packets and truncated frames in packet logs and pcap files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmcw.capture import FrameLayout, LaneLayout, Packet, open_capture, packetize, write_packets
from fmcw.errors import CaptureError

LAY = FrameLayout(4, 2, 4, 16, LaneLayout(2, "q-first"))  # 2048-byte frames


def _stream(n_frames, seed=0, lay=LAY):
    rng = np.random.default_rng(seed)
    frames = rng.integers(-32768, 32768, (n_frames,) + lay.shape).astype(np.int16)
    return frames, b"".join(lay.to_bytes(f) for f in frames)


def _expected(stream, packets_lost, lay=LAY):
    """Frames of the stream with the bytes of the lost packets zeroed."""
    ref = bytearray(stream)
    for p in packets_lost:
        ref[p.byte_count:p.byte_count + len(p.data)] = bytes(len(p.data))
    n = len(ref) // lay.frame_bytes
    words = np.frombuffer(bytes(ref[: n * lay.frame_bytes]), "<i2").reshape(n, -1)
    return np.stack([lay.decode(w) for w in words]) if n else np.zeros((0,) + lay.shape, np.int16)


@pytest.mark.parametrize("fmt", ["packets", "pcap"])
def test_lost_packets_zero_filled_and_counted_per_frame(tmp_path, fmt):
    frames, stream = _stream(5)
    pk = packetize(stream, 300)
    lost = [pk[2], pk[6], pk[7]]  # bytes 600-900, 1800-2400 (frame 0 / frames 0 and 1)
    path = write_packets(tmp_path / f"x.{fmt}", [p for p in pk if p not in lost], fmt)
    with open_capture(path, LAY) as cap:
        assert cap.lost_packets == 3 and cap.lost_bytes == 900
        assert cap.frame_lost_bytes.tolist() == [300 + 248, 352, 0, 0, 0]
        assert cap.frame_lost_packets.tolist() == [2, 1, 0, 0, 0]
        assert cap.damaged_frames.tolist() == [0, 1]
        f0, f2 = cap.frame(0), cap.frame(2)
        assert not f0.complete and f0.lost_bytes == 548 and f0.lost_packets == 2
        assert f2.complete and (f2.adc == frames[2]).all()
        assert (cap[:] == _expected(stream, lost)).all()
        assert cap.data_bytes + cap.lost_bytes == cap.stream_bytes == len(stream)


@pytest.mark.parametrize("fmt", ["packets", "pcap"])
def test_out_of_order_and_duplicates(tmp_path, fmt):
    frames, stream = _stream(3)
    pk = packetize(stream, 256)
    order = list(pk)
    order[3], order[5] = order[5], order[3]
    order.insert(8, pk[1])
    order.append(pk[10])
    path = write_packets(tmp_path / f"x.{fmt}", order, fmt)
    with open_capture(path, LAY) as cap:
        assert (cap.lost_packets, cap.duplicate_packets, cap.corrupt_packets) == (0, 2, 0)
        assert cap.out_of_order_packets == 2  # pk[4] and pk[3] arrive after pk[5]
        assert (cap[:] == frames).all()


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10**6), packet_bytes=st.integers(50, 1500), fmt=st.sampled_from(["packets", "pcap"]),
       p_drop=st.floats(0, 0.3), p_dup=st.floats(0, 0.2), window=st.integers(1, 8))
def test_random_loss_reorder_duplicates(tmp_path_factory, seed, packet_bytes, fmt, p_drop, p_dup, window):
    rng = np.random.default_rng(seed)
    frames, stream = _stream(4, seed)
    pk = packetize(stream, packet_bytes)
    drop = rng.random(len(pk)) < p_drop
    drop[-1] = False  # a lost last packet cannot be seen
    kept = [p for p, d in zip(pk, drop) if not d]
    lost = [p for p, d in zip(pk, drop) if d]
    # reorder within a window, then add duplicates anywhere
    keys = np.arange(len(kept)) + rng.uniform(0, window, len(kept))
    arrived = [kept[i] for i in np.argsort(keys, kind="stable")]
    n_dup = int((rng.random(len(kept)) < p_dup).sum())
    for _ in range(n_dup):
        arrived.insert(int(rng.integers(0, len(arrived) + 1)), kept[int(rng.integers(0, len(kept)))])
    path = write_packets(tmp_path_factory.mktemp("loss") / f"x.{fmt}", arrived, fmt)
    with open_capture(path, LAY) as cap:
        assert cap.lost_packets == len(lost)
        assert cap.duplicate_packets == n_dup
        assert cap.corrupt_packets == 0 and not cap.warnings
        assert cap.lost_bytes == sum(len(p.data) for p in lost)
        assert int(cap.frame_lost_bytes.sum()) == cap.lost_bytes
        assert int(cap.frame_lost_packets.sum()) == cap.lost_packets
        assert cap.n_complete_frames == 4
        assert (cap[:] == _expected(stream, lost)).all()
        for f in cap.iter_frames():
            assert f.complete == (cap.frame_lost_bytes[f.index] == 0)


def test_truncated_last_frame_is_never_a_whole_frame(tmp_path):
    frames, stream = _stream(3)
    cut = stream[: 2 * LAY.frame_bytes + 1000]
    path = write_packets(tmp_path / "t.dca", packetize(cut, 300))
    with open_capture(path, LAY) as cap:
        assert (cap.n_frames, cap.n_complete_frames, cap.trailing_bytes) == (3, 2, 1000)
        assert len(cap) == 2 and cap[:].shape[0] == 2 and len(list(cap)) == 2
        assert any("truncated" in w for w in cap.warnings)
        with pytest.raises(CaptureError, match="frame 2 is truncated: the stream holds 1000 of its 2048 bytes"):
            cap[2]
        with pytest.raises(CaptureError, match="truncated"):
            cap.frame(2)
        with pytest.raises(IndexError):
            cap[3]
        part = cap.frame(2, allow_partial=True)
        assert part.truncated and not part.complete and part.missing_bytes == 1048
        words = np.frombuffer(cut[2 * LAY.frame_bytes:] + bytes(1048), "<i2")
        assert (part.adc == LAY.decode(words)).all()
        assert [f.index for f in cap.iter_frames(allow_partial=True)] == [0, 1, 2]
        assert [f.index for f in cap.iter_frames()] == [0, 1]
        assert (cap[-1] == frames[1]).all()


def test_lost_first_packets_are_counted(tmp_path):
    frames, stream = _stream(2)
    pk = packetize(stream, 400)
    path = write_packets(tmp_path / "x.pcap", pk[2:], "pcap")
    with open_capture(path, LAY) as cap:
        assert cap.stream_start == 0 and cap.lost_packets == 2 and cap.lost_bytes == 800
        assert cap.frame_lost_packets.tolist() == [2, 0]
        assert (cap[:] == _expected(stream, pk[:2])).all()


def test_capture_that_starts_late_begins_at_a_frame_boundary(tmp_path):
    frames, stream = _stream(6)
    pk = packetize(stream, 500)
    late = [p for p in pk if p.byte_count >= 3 * LAY.frame_bytes + 100]  # recorder started in frame 3
    path = write_packets(tmp_path / "late.dca", late)
    with open_capture(path, LAY, max_gap_bytes=4096) as cap:
        assert cap.first_frame == 3 and cap.stream_start == 3 * LAY.frame_bytes
        assert cap.n_complete_frames == 3
        assert (cap[1] == frames[4]).all() and (cap[2] == frames[5]).all()
        assert cap.frame_lost_bytes[0] > 0 and cap.lost_packets >= 1
    with open_capture(path, LAY) as cap:  # default: the lead is a (large) loss from byte 0
        assert cap.first_frame == 0 and cap.n_complete_frames == 6 and (cap[5] == frames[5]).all()
        assert cap.lost_packets == late[0].seq - 1


def test_packets_given_as_raw_payloads(tmp_path):
    _, stream = _stream(1)
    from fmcw.capture import encode_packet

    raw = [encode_packet(*p) for p in packetize(stream, 1000)]
    path = write_packets(tmp_path / "raw.dca", raw)
    with open_capture(path, LAY) as cap:
        assert cap.n_complete_frames == 1 and cap.n_packets == len(raw)
    assert isinstance(packetize(b"abc", 2)[0], Packet)
