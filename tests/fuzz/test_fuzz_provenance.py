"""Hostile provenance records in point files: wrong types and lengths, huge values, a member that inflates.

Each case is a valid point file whose ``provenance`` member was replaced.
Through the library (:func:`fmcw.pointcloud.load_npz`,
:func:`pose.data.recorded.load_points`) every case is an ``FmcwError``; through
``fmcw pose predict`` (a mean-pose checkpoint that knows its training clouds)
every case exits 2 with one short line, in bounded time and memory.
"""

from __future__ import annotations

import copy
import json
import zipfile

import numpy as np
import pytest

from fmcw.chain import Chain
from fmcw.config import RadarConfig
from fmcw.pointcloud import PointCloud, save_npz
from fmcw.provenance import chain_provenance, encode_provenance

_CHILD = r"""
import sys, glob
from fmcw.errors import FmcwError
from fmcw.pointcloud import load_npz
from pose.data.recorded import load_points
for path in sorted(glob.glob(sys.argv[1] + "/*.npz")):
    for reader in (lambda p: load_npz(p, with_provenance=True), lambda p: load_points(p, with_provenance=True)):
        try:
            reader(path)
            verdict = "ok"
        except FmcwError as exc:
            verdict = "refused " + str(exc).replace("\n", "|")
        except BaseException as exc:
            verdict = f"FAIL {type(exc).__name__}: {str(exc)[:200]}"
        print(path.rsplit("/", 1)[-1], verdict, flush=True)
"""


def _edits():
    """(name, function editing a record in place): each leaves a record this toolkit never writes."""
    def at(path, value):
        def edit(rec):
            d = rec
            for k in path[:-1]:
                d = d[k]
            d[path[-1]] = value
        return edit

    return [
        ("chain_list", at(("chain",), [1, 2])),
        ("chain_str", at(("chain",), "chain")),
        ("yaw_str", at(("mounting", "yaw_deg"), "ninety")),
        ("yaw_nan", at(("mounting", "yaw_deg"), float("nan"))),
        ("position_huge", at(("mounting", "position_m"), [0.5] * 200_000)),
        ("position_short", at(("mounting", "position_m"), [1.0, 2.0])),
        ("position_str", at(("mounting", "position_m"), ["a", "b", "c"])),
        ("position_inf", at(("mounting", "position_m"), [1.0, float("inf"), 0.0])),
        ("position_dict", at(("mounting", "position_m"), {"x": 1})),
        ("mounting_list", at(("mounting",), [0, 0, 0])),
        ("axes_sky", at(("mounting", "axes"), "sky")),
        ("aoa_short", at(("chain", "aoa_fov_deg"), [-60.0, 60.0])),
        ("aoa_str", at(("chain", "aoa_fov_deg"), ["a", "b", "c", "d"])),
        ("fov_range_one", at(("chain", "cfar_fov_range_m"), [1.0])),
        ("power_fields_int", at(("power_fields",), 7)),
        ("power_fields_ints", at(("power_fields",), [1, 2])),
        ("power_fields_many", at(("power_fields",), ["snr_db"] * 10_000)),
        ("cfar_list", at(("chain", "cfar"), [1])),
        ("cfar_range_int", at(("chain", "cfar", "range"), 3)),
        ("cfar_guard_str", at(("chain", "cfar", "range", "guard_cells"), "x")),
        ("cfar_threshold_str", at(("chain", "cfar", "doppler", "threshold"), "high")),
        ("peak_grouping_str", at(("chain", "peak_grouping"), "yes")),
        ("clutter_int", at(("chain", "clutter_removal"), 1)),
        ("range_bias_str", at(("chain", "range_bias_m"), "0.1")),
        ("source_str", at(("source",), "/etc/passwd")),
        ("source_size_neg", at(("source", "size_bytes"), -5)),
        ("profile_str", at(("profile",), "profileCfg 0 77")),
        ("profile_text_int", at(("profile", "text"), 5)),
        ("board_int", at(("board",), 5)),
        ("producer_dict", at(("producer",), {"a": 1})),
        ("producer_huge", at(("producer",), "p" * 100_000)),
        ("version_2", at(("version",), 2)),
        ("version_str", at(("version",), "1")),
    ]


def _replace_member(src, dst, name, payload: bytes):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename == name + ".npy":
                zout.writestr(info.filename, payload)
            else:
                zout.writestr(info.filename, zin.read(info.filename))


def _npy(array) -> bytes:
    import io

    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def _inflating(src, dst, n_bytes: int):
    """A point file whose provenance member is a ``(n_bytes,)`` uint8 array of zeros, deflated (a few MB)."""
    from numpy.lib import format as npy_format
    import io

    head = io.BytesIO()
    npy_format.write_array_header_1_0(head, {"descr": "|u1", "fortran_order": False, "shape": (n_bytes,)})
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zout:
        for info in zin.infolist():
            if info.filename != "provenance.npy":
                zout.writestr(info.filename, zin.read(info.filename))
        with zout.open("provenance.npy", "w", force_zip64=True) as fp:
            fp.write(head.getvalue())
            block = bytes(1 << 24)
            left = n_bytes
            while left:
                fp.write(block[:min(left, len(block))])
                left -= min(left, len(block))


def _base_files(tmp_path):
    rng = np.random.default_rng(1)
    clouds = [PointCloud.from_fields(frame=k, range_m=rng.uniform(1, 5, 6), azimuth_rad=rng.uniform(-1, 1, 6),
                                     snr_db=rng.uniform(0, 20, 6), rcs_db=rng.uniform(0, 20, 6)) for k in range(8)]
    record = chain_provenance(Chain(RadarConfig.default(), peak_grouping=False), producer="fmcw process",
                              source=__file__)
    good = tmp_path / "good.npz"
    save_npz(good, clouds, provenance=record)
    return good, record


def _cases(tmp_path):
    good, record = _base_files(tmp_path)
    cases = tmp_path / "cases"
    cases.mkdir()
    (cases / "000_good.npz").write_bytes(good.read_bytes())
    names = []
    for name, edit in _edits():
        rec = copy.deepcopy(record)
        edit(rec)
        text = json.dumps(rec).encode()  # NaN and inf as JSON's NaN/Infinity, which json.loads accepts
        _replace_member(good, cases / f"e_{name}.npz", "provenance", _npy(np.frombuffer(text, np.uint8)))
        names.append(f"e_{name}.npz")
    deep = b'{"format": "fmcw-point-provenance", "chain": ' + b"[" * 100_000 + b"]" * 100_000 + b"}"
    _replace_member(good, cases / "e_deep.npz", "provenance", _npy(np.frombuffer(deep, np.uint8)))
    names.append("e_deep.npz")
    _inflating(good, cases / "e_inflates_2e9.npz", 2_000_000_000)
    names.append("e_inflates_2e9.npz")
    return good, record, cases, names


def _mean_pose_checkpoint(path, record):
    from fmcw.provenance import pose_summary
    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.model import build_model

    model = PoseModel(build_model("mean"), None, np.zeros((25, 3), np.float32),
                      info={"provenance": pose_summary(record, power_field="rcs_db")})
    save_checkpoint(path, model)


@pytest.mark.timeout(600)
def test_hostile_provenance_is_refused(tmp_path, run_python, run_cli_cases, assert_case_refused):
    good, record, cases, names = _cases(tmp_path)
    done = run_python(_CHILD.replace("sys.argv[1]", repr(str(cases))), timeout_s=240)
    assert not done.timed_out and done.returncode == 0, done.describe()
    verdicts = {}
    for line in done.stdout.splitlines():
        name, verdict = line.split(" ", 1)
        verdicts.setdefault(name, []).append(verdict)
    assert verdicts["000_good.npz"] == ["ok", "ok"], verdicts["000_good.npz"]
    for name in names:
        assert len(verdicts[name]) == 2 and all(v.startswith("refused ") for v in verdicts[name]), (name, verdicts[name])
        assert all(len(v) < 600 for v in verdicts[name]), (name, verdicts[name])

    model = tmp_path / "mean.pt"
    _mean_pose_checkpoint(model, record)
    out = tmp_path / "out"
    out.mkdir()
    argvs = [["pose", "predict", model, cases / "000_good.npz", "-o", out / "good.npz"]]
    argvs += [["pose", "predict", model, cases / name, "-o", out / name] for name in names]
    results = run_cli_cases(argvs, per_case_s=60, timeout_s=480)
    assert results[0].returncode == 0, results[0].describe()
    for case in results[1:]:
        assert case.returncode is not None and case.seconds < 60, case.describe()
        assert_case_refused(case, leaks=("0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5", "p" * 200))
    print(f"{len(names)} hostile provenance records x 3 readers = {3 * len(names)} cases")


def test_echoed_values_are_cut_short():
    from fmcw.provenance import describe_value

    text = describe_value("power_field", ["snr_db"] * 100_000)
    assert len(text) < 200 and text.endswith("...")
    assert describe_value("clutter_removal", True) == "on"
    rec = {"axes": "world", "position_m": [1.0, 2.0, 3.0] + [9.0] * 100_000, "yaw_deg": 0, "pitch_deg": 0,
           "roll_deg": 0}
    assert "9" not in describe_value("mounting", rec).split("m,")[0]
