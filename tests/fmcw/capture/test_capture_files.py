"""fmcw.capture.files.RawWriter: appends, writes at offsets in any order, holes as zeros, split parts."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.capture import open_capture
from fmcw.capture.files import RawWriter, cli_paths, studio_paths
from fmcw.config import RadarConfig
from fmcw.errors import CaptureError, ParameterError


def _packets(rng, total, size):
    """(offset, bytes) of a stream cut into ``size``-byte packets, shuffled, a few dropped and duplicated."""
    data = rng.integers(0, 256, total, dtype=np.uint8)
    offsets = list(range(0, total, size))
    keep = [o for o in offsets if rng.random() > 0.1]
    order = list(rng.permutation(keep)) + list(rng.choice(keep, 5))
    expected = np.zeros(total, np.uint8)
    for o in keep:
        expected[o:o + size] = data[o:o + size]
    return data, [(int(o), data[o:o + size].tobytes()) for o in order], expected


@pytest.mark.parametrize("chunk_bytes", [0, 1000, 4096])
@pytest.mark.parametrize("fmt", ["studio", "cli"])
def test_writes_at_offsets_in_any_order_read_back_with_zeros_for_holes(tmp_path, fmt, chunk_bytes):
    rng = np.random.default_rng(chunk_bytes)
    total, size, part = 50_000, 1456, 7_000  # parts and buffers end inside packets
    _, packets, expected = _packets(rng, total, size)
    name = tmp_path / ("adc_data.bin" if fmt == "studio" else "rec_Raw_0.bin")
    with RawWriter(name, fmt, part, chunk_bytes=chunk_bytes) as w:
        for offset, data in packets:
            w.write_at(offset, data)
    assert w.size == total
    paths = studio_paths(name) if fmt == "studio" else cli_paths(name)
    assert paths == w.paths and len(paths) == -(-total // part)
    assert [p.stat().st_size for p in paths] == [min(part, total - k * part) for k in range(len(paths))]
    back = np.concatenate([np.fromfile(p, np.uint8) for p in paths])
    np.testing.assert_array_equal(back, expected)


def test_rows_and_appends_and_the_cut(tmp_path):
    rng = np.random.default_rng(1)
    rows = rng.integers(0, 256, (6, 100), dtype=np.uint8)
    batch = np.zeros((6, 110), np.uint8)
    batch[:, 10:] = rows  # payload columns of datagrams: not contiguous
    with RawWriter(tmp_path / "a.bin", max_file_bytes=None, chunk_bytes=256) as w:
        w.write(b"head")
        w.write_at(4, batch[:, 10:])
        w.write(b"tail")
        w.write_at(10_000, b"past the cut")
        w.close(606)
    assert w.paths == [tmp_path / "a.bin"]
    assert (tmp_path / "a.bin").read_bytes() == b"head" + rows.tobytes() + b"ta"


def test_cut_and_stale_parts_of_an_earlier_capture_are_removed(tmp_path):
    name = tmp_path / "adc_data.bin"
    for k in (1, 2, 3):
        (tmp_path / f"adc_data_{k}.bin").write_bytes(b"old")
    # unbuffered: a buffer would write the hole before byte 35 as zeros, taking part 2 over
    with RawWriter(name, max_file_bytes=10) as w:
        w.write(bytes(15))
        w.write_at(35, b"beyond the cut")  # creates parts 3 and 4, removed by the cut at 15 bytes
        w.close(15)
    assert [p.name for p in w.paths] == ["adc_data.bin", "adc_data_1.bin"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adc_data.bin", "adc_data_1.bin"]
    assert {p.name for p in w.removed} == {"adc_data_2.bin"}
    assert (tmp_path / "adc_data_1.bin").stat().st_size == 5


def test_frames_written_at_offsets_open_as_a_capture(tmp_path):
    cfg = RadarConfig.default().replace(n_loops=4, n_samples=32)
    from fmcw.capture.layout import FrameLayout

    lay = FrameLayout.from_config(cfg)
    frames = np.random.default_rng(2).integers(-2000, 2000, (3,) + lay.shape).astype(np.int16)
    stream = b"".join(lay.to_bytes(f) for f in frames)
    with RawWriter(tmp_path / "adc_data.bin", max_file_bytes=5000, chunk_bytes=3000) as w:
        for off in reversed(range(0, len(stream), 1456)):
            w.write_at(off, memoryview(stream)[off:off + 1456])
    cap = open_capture(tmp_path / "adc_data.bin", cfg)
    for k, f in enumerate(frames):
        np.testing.assert_array_equal(cap[k], f)
    cap.close()


def test_bad_arguments_and_a_failing_disk(tmp_path):
    with pytest.raises(ParameterError, match="chunk_bytes"):
        RawWriter(tmp_path / "a.bin", chunk_bytes=-1)
    with pytest.raises(ParameterError, match="max_file_bytes"):
        RawWriter(tmp_path / "a.bin", max_file_bytes=0)
    with pytest.raises(ParameterError, match="format"):
        RawWriter(tmp_path / "a.bin", "dat")
    with RawWriter(tmp_path / "a.bin") as w:
        with pytest.raises(ParameterError, match="offset = -1"):
            w.write_at(-1, b"x")
    import os

    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full to stand for a full disk")
    w = RawWriter("/dev/full", max_file_bytes=None, chunk_bytes=1024)
    w.write(bytes(5000))
    with pytest.raises(CaptureError, match="writing the capture failed"):
        w.close()


@pytest.mark.parametrize("chunk_bytes", [0, 64])
def test_any_buffer_is_written_as_its_bytes(tmp_path, chunk_bytes):
    words = np.arange(-3, 5, dtype=np.int16)
    strided = memoryview(np.arange(12, dtype=np.uint8))[::3]
    with RawWriter(tmp_path / "a.bin", max_file_bytes=None, chunk_bytes=chunk_bytes) as w:
        w.write_at(0, memoryview(words))  # 8 int16 words: 16 bytes
        w.write(strided)
        w.write(words.reshape(2, 4))
    assert w.size == 16 + 4 + 16
    assert (tmp_path / "a.bin").read_bytes() == words.tobytes() + bytes([0, 3, 6, 9]) + words.tobytes()
