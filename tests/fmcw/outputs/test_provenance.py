"""Provenance of point files (fmcw.provenance) and the bounded point-file reader (fmcw.pointcloud.CheckedNpz)."""

import io
import json
import zipfile

import numpy as np
import pytest

from fmcw.boards import Mounting
from fmcw.chain import Chain
from fmcw.config import RadarConfig
from fmcw.errors import CaptureError, FmcwError
from fmcw.limits import LimitError, Limits, use_limits
from fmcw.pointcloud import PointCloud, load_npz, read_provenance, save_npz
from fmcw.provenance import (
    NPZ_KEY,
    chain_provenance,
    compare_provenance,
    decode_provenance,
    encode_provenance,
    onchip_provenance,
    pose_summary,
)


@pytest.fixture(scope="module")
def cfg():
    return RadarConfig.default()


def _clouds(n=3):
    return [PointCloud.from_fields(frame=k, timestamp_s=0.05 * k, range_m=[1.0 + k, 2.0], azimuth_rad=[0.1, -0.2],
                                   velocity_mps=[0.5, -0.5], snr_db=[12.0, 15.0]) for k in range(n)]


def test_chain_record_states_the_settings(cfg):
    m = Mounting(position_m=(0, 0, 1), roll_deg=-90)
    rec = chain_provenance(Chain(cfg, mounting=m, peak_grouping=False, clutter_removal=False), source=None)
    c = rec["chain"]
    assert c["peak_grouping"] is False and c["clutter_removal"] is False
    # the profile's own settings where not overridden: cfarCfg thresholds, cfarFovCfg, aoaFovCfg
    assert c["cfar"]["range"]["mode"] == "CASO" and c["cfar"]["doppler"]["mode"] == "CA"
    assert c["cfar_fov_velocity_mps"] == [-5.15, 5.15]
    lo, hi = c["cfar_fov_range_m"]
    assert 0.25 <= lo < 0.25 + 0.1 and 6.0 - 0.1 < hi <= 6.0  # whole range bins inside the profile's 0.25..6 m
    assert c["aoa_fov_deg"] == [-90.0, 90.0, -90.0, 90.0]
    assert rec["mounting"] == {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": -90.0,
                               "axes": "world"}
    # the profile text reproduces the profile
    assert RadarConfig.from_text(rec["profile"]["text"]) == cfg
    grouped = chain_provenance(Chain(cfg))
    assert grouped["chain"]["peak_grouping"] is True and grouped["mounting"]["axes"] == "board"
    import fmcw

    assert rec["toolkit_version"] == fmcw.__version__


def test_npz_round_trip_plain_array(tmp_path, cfg):
    rec = chain_provenance(Chain(cfg, peak_grouping=False), source=tmp_path / "cap.bin")
    p = tmp_path / "pts.npz"
    save_npz(p, _clouds(), provenance=rec)
    with np.load(p, allow_pickle=False) as z:  # a plain uint8 array: no pickle needed
        assert z[NPZ_KEY].dtype == np.uint8 and z[NPZ_KEY].ndim == 1
        assert json.loads(z[NPZ_KEY].tobytes().decode())["chain"]["peak_grouping"] is False
    clouds, again = load_npz(p, with_provenance=True)
    assert again == rec and len(clouds) == 3
    np.testing.assert_allclose(clouds[1].range_m, [2.0, 2.0])
    save_npz(tmp_path / "old.npz", _clouds())
    assert read_provenance(tmp_path / "old.npz") is None


def test_onchip_without_profile_is_unknown(cfg):
    rec = onchip_provenance(None, source="loop://")
    assert rec["chain"]["peak_grouping"] is None and rec["profile"] is None and rec["chain"]["on_chip"]
    assert rec["source"] == {"path": "loop://", "size_bytes": None}
    known = onchip_provenance(cfg)
    assert known["chain"]["peak_grouping"] is True and known["chain"]["clutter_removal"] is True
    assert known["board"] == "AWR1642BOOST"


def test_compare_names_field_and_tolerates_rounding(cfg):
    a = pose_summary(chain_provenance(Chain(cfg, peak_grouping=False)), power_field="rcs_db")
    b = pose_summary(chain_provenance(Chain(cfg)), power_field="rcs_db")
    mism, unknown = compare_provenance(a, b)
    assert mism == [("peak_grouping", False, True)] and unknown == []
    c = dict(a, mounting=dict(a["mounting"], position_m=[0.004, 0.0, 0.0], roll_deg=0.2))
    assert compare_provenance(a, c) == ([], [])
    d = dict(a, mounting=dict(a["mounting"], position_m=[0.0, 0.0, 1.0]))
    assert [m[0] for m in compare_provenance(a, d)[0]] == ["mounting"]
    # what the model does not know is not compared; what the input does not say is unknown
    assert compare_provenance(dict(a, clutter_removal=None), dict(b, peak_grouping=False, clutter_removal=None)) \
        == ([], [])
    assert compare_provenance(a, pose_summary(None, power_field="rcs_db"))[1][0][0] == "peak_grouping"


def test_decode_refuses_garbage():
    for bad in (np.zeros((2, 2), np.uint8), np.array([1.0]), np.frombuffer(b"\xff\xfe", np.uint8),
                np.frombuffer(b'{"format": "other"}', np.uint8), np.frombuffer(b"[1,2]", np.uint8)):
        with pytest.raises(CaptureError):
            decode_provenance(bad)
    with pytest.raises(FmcwError):
        encode_provenance({"x": object()})


# ------------------------------------------------------------------ hostile point files (issue 16, named examples)


def _npy_header_only(shape, dtype="<f4") -> bytes:
    """A .npy member whose header declares ``shape`` but that holds no data."""
    buf = io.BytesIO()
    from numpy.lib import format as npy_format

    npy_format.write_array_header_1_0(buf, {"descr": dtype, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def test_header_declaring_1e12_elements_is_refused_without_allocating(tmp_path):
    p = tmp_path / "huge.npz"
    with zipfile.ZipFile(p, "w") as z:
        z.writestr("frame_offsets.npy", _npy_header_only((2,), "<i8") + np.array([0, 10**12], "<i8").tobytes())
        for name in ("x_m", "range_m"):
            z.writestr(f"{name}.npy", _npy_header_only((10**12,)))
    with pytest.raises(CaptureError, match=r"member 'x_m'.*truncated"):
        load_npz(p)
    # a member that does hold its data but is larger than --max-array-mb allows
    big = tmp_path / "big.npz"
    save_npz(big, [PointCloud.from_fields(range_m=np.ones(40_000))])
    with use_limits(Limits(max_array_bytes=100_000)), pytest.raises(LimitError, match="--max-array-mb"):
        load_npz(big)
    with use_limits(Limits(max_points=1000)), pytest.raises(LimitError, match="--max-points"):
        load_npz(big)


def test_a_million_empty_frames_is_refused_by_max_frames(tmp_path):
    p = tmp_path / "empty_frames.npz"
    arrays = {name: np.zeros(0, np.float32) for name in ("x_m", "y_m", "z_m", "range_m")}
    np.savez_compressed(p, frame_offsets=np.zeros(10**6 + 1, np.int64), **arrays)
    assert p.stat().st_size < 20_000
    with use_limits(Limits(max_frames=10**5)), pytest.raises(LimitError, match=r"1000000 frames.*--max-frames"):
        load_npz(p)


@pytest.mark.parametrize("case", ["truncated", "deflate", "string", "zero-d", "object", "float-offsets", "2-d",
                                  "lengths", "offsets"])
def test_damaged_point_files_name_file_and_member(tmp_path, case):
    good = tmp_path / "good.npz"
    save_npz(good, _clouds())
    p = tmp_path / f"{case}.npz"
    data = good.read_bytes()
    with np.load(good) as z:
        arrays = {k: z[k] for k in z.files}
    member = None
    if case == "truncated":
        p.write_bytes(data[: len(data) // 2])
    elif case == "deflate":
        with zipfile.ZipFile(good) as z:
            info = z.getinfo("x_m.npy")
        start = info.header_offset + 30 + len(info.filename) + len(info.extra)
        buf = bytearray(data)
        for i in range(start, start + info.compress_size):
            buf[i] ^= 0x5A
        p.write_bytes(bytes(buf))
        member = "x_m"
    else:
        member = {"string": "x_m", "zero-d": "range_m", "object": "y_m", "float-offsets": "frame_offsets",
                  "2-d": "z_m", "lengths": "snr_db", "offsets": "frame_offsets"}[case]
        arrays[member] = {
            "string": np.array(["a", "b"]), "zero-d": np.float32(3.0), "object": np.array([1, "x"], dtype=object),
            "float-offsets": np.array([0.0, 2.0]), "2-d": np.zeros((3, 2), np.float32),
            "lengths": np.zeros(5, np.float32), "offsets": np.array([0, 5, 2, 6], np.int64),
        }[case]
        np.savez(p, allow_pickle=True, **arrays) if case == "object" else np.savez(p, **arrays)
    with pytest.raises(CaptureError) as err:
        load_npz(p)
    assert str(p) in str(err.value)
    if member is not None and case != "offsets":
        assert repr(member) in str(err.value)


def test_fifo_is_refused(tmp_path):
    import os

    fifo = tmp_path / "pipe.npz"
    os.mkfifo(fifo)
    with pytest.raises(FmcwError, match="FIFO"):
        load_npz(fifo)


def test_schema_accepts_what_the_writers_write_and_older_records(cfg):
    from fmcw.provenance import check_provenance, onchip_provenance

    for rec in (chain_provenance(Chain(cfg, mounting=Mounting((0.0, 0.0, 1.0), yaw_deg=10.0)), producer="t"),
                onchip_provenance(cfg), onchip_provenance(None)):
        assert decode_provenance(encode_provenance(rec)) == rec
    old = {"format": "fmcw-point-provenance", "chain": {"peak_grouping": False}}  # fields added later are absent
    assert check_provenance(old) is old


@pytest.mark.parametrize("path, value, words", [
    (("chain",), [1], "chain = [1] is not an object"),
    (("mounting", "position_m"), [0.5] * 200_000, "is not a list of 3 numbers"),
    (("mounting", "yaw_deg"), "ninety", "mounting.yaw_deg = 'ninety' is not a finite number"),
    (("chain", "aoa_fov_deg"), [1.0, 2.0], "chain.aoa_fov_deg = [1.0, 2.0] is not a list of 4 numbers"),
    (("power_fields",), 7, "power_fields = 7 is not a list"),
])
def test_schema_refuses_wrong_types_and_lengths_in_one_short_line(cfg, path, value, words):
    rec = chain_provenance(Chain(cfg), producer="t")
    d = rec
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value
    with pytest.raises(CaptureError, match="provenance") as info:
        decode_provenance(encode_provenance(rec), what="p.npz")
    msg = str(info.value)
    assert words in msg and len(msg) < 300 and "\n" not in msg
