"""Hostile ``fmcw live --replay`` inputs: damaged recording folders, timestamps and frame lists.

Each case is a small ``--record`` folder (points or raw ADC), a point NPZ or a
``fmcw simulate`` folder with one thing changed, replayed by ``fmcw live
--no-web`` with an untrained two-radar model, all in one child under the
harness's limits. Damaged files exit 2 with one line; a recording with huge
gaps between its (finite) timestamps replays in bounded time, paced by its own
frame period.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile

import numpy as np
import pytest

from fmcw.pointcloud import PointCloud, save_npz

pytest.importorskip("torch")

N_FRAMES = 8
PERIOD_S = 0.05
MOUNT = {"position_m": [0.0, 0.0, 1.0], "yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0}


def _tiny_model(path):
    import torch

    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.encode import ImageEncoder
    from pose.model import MmPoseConfig, MmPoseNet

    torch.manual_seed(0)
    net = MmPoseNet(MmPoseConfig(conv_channels=(4, 4, 8), hidden=(64, 32, 16))).eval()
    mean = np.zeros((25, 3), np.float32)
    mean[:, 1] = 3.0
    net.set_target_stats(torch.from_numpy(mean.reshape(-1)), torch.full((75,), 0.3))
    enc = ImageEncoder(bounds={"depth_m": (0.0, 6.0), "lateral_m": (-3.0, 3.0), "elevation_m": (-1.0, 3.0),
                               "power_xy_db": (0.0, 80.0), "power_xz_db": (0.0, 80.0)})
    save_checkpoint(path, PoseModel(net, enc, mean, info={"two_radar": True}))


def _clouds(stamps, y0, seed):
    rng = np.random.default_rng(seed)
    return [PointCloud.from_fields(frame=k, timestamp_s=float(t), x_m=rng.normal(0, 0.2, 6), y_m=np.full(6, y0),
                                   z_m=rng.normal(1, 0.2, 6), range_m=np.full(6, y0), snr_db=np.full(6, 20.0),
                                   rcs_db=np.full(6, 20.0), power_db=np.full(6, 50.0))
            for k, t in enumerate(stamps)]


def _header(**changes):
    doc = {"format": "fmcw-live-recording", "version": 1, "raw": False, "world": True,
           "mountings": {"R-1": dict(MOUNT), "R-2": dict(MOUNT)}, "source": {"kind": "test"}, "chunk_frames": 200,
           "complete": True, "metrics": {}}
    doc.update(changes)
    return doc


def _points_folder(d, stamps1=None, stamps2=None, header=None):
    stamps = PERIOD_S * np.arange(N_FRAMES)
    d.mkdir(parents=True)
    for r, st, y0 in (("R-1", stamps1, 2.0), ("R-2", stamps2, 3.0)):
        (d / r).mkdir()
        save_npz(d / r / "points_00000.npz", _clouds(stamps if st is None else st, y0, len(r)))
    (d / "live.json").write_text(json.dumps(_header() if header is None else header))
    return d


def _raw_folder(d, cfg, frames_npz=None):
    from fmcw.capture import write_capture

    d.mkdir(parents=True)
    (d / "profile.cfg").write_text(cfg.to_text())
    adc = np.zeros((N_FRAMES, cfg.n_loops, cfg.n_tx, cfg.n_rx, cfg.n_samples, 2), np.int16)
    for r in ("R-1", "R-2"):
        (d / r).mkdir()
        write_capture(d / r / "adc_data.bin", adc, cfg)
        if frames_npz is None:
            np.savez(d / r / "frames.npz", frame_index=np.arange(N_FRAMES), timestamp_s=PERIOD_S * np.arange(N_FRAMES))
        else:
            (d / r / "frames.npz").write_bytes(frames_npz)
    (d / "live.json").write_text(json.dumps(_header(raw=True, world=False)))
    return d


def _npz(**arrays) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, raw in arrays.items():
            z.writestr(name + ".npy", raw)
    return buf.getvalue()


def _npy(a, allow_pickle=False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=allow_pickle)
    return buf.getvalue()


def _npy_header(shape, descr) -> bytes:
    from numpy.lib import format as npy_format

    buf = io.BytesIO()
    npy_format.write_array_header_1_0(buf, {"descr": descr, "fortran_order": False, "shape": shape})
    return buf.getvalue()


def _cases(root, cfg):
    """(name, replay argv, expected: "refused" or "runs")."""
    out = []
    nan = np.full(N_FRAMES, np.nan)
    for name, st in (("nan", nan), ("inf", np.full(N_FRAMES, np.inf)), ("minus_inf", np.full(N_FRAMES, -np.inf)),
                     ("one_nan", np.r_[PERIOD_S * np.arange(N_FRAMES - 1), np.nan])):
        out.append((f"stamps_{name}", ["--replay", _points_folder(root / f"stamps_{name}", stamps1=st)], "refused"))
    gap = PERIOD_S * np.arange(N_FRAMES)
    gap[N_FRAMES // 2:] += 1e9
    out.append(("gap_1e9_s", ["--replay", _points_folder(root / "gap", stamps1=gap, stamps2=gap)], "runs"))
    out.append(("r2_offset_1e6_s", ["--replay", _points_folder(root / "offset", stamps2=PERIOD_S * np.arange(N_FRAMES)
                                                                + 1e6)], "runs"))
    for name, header in (("deep", None), ("not_json", None), ("huge", None), ("version_2", _header(version=2)),
                         ("raw_str", _header(raw="yes")), ("mountings_list", _header(mountings=[1, 2])),
                         ("mountings_missing", _header(mountings={"R-1": MOUNT})),
                         ("position_str", _header(mountings={"R-1": {**MOUNT, "position_m": ["a", "b", "c"]},
                                                             "R-2": MOUNT})),
                         ("position_huge", _header(mountings={"R-1": {**MOUNT, "position_m": [0.0] * 100000},
                                                              "R-2": MOUNT})),
                         ("mounting_extra_key", _header(mountings={"R-1": {**MOUNT, "evil": 1}, "R-2": MOUNT})),
                         ("yaw_nan", _header(mountings={"R-1": {**MOUNT, "yaw_deg": float("nan")}, "R-2": MOUNT}))):
        d = _points_folder(root / f"header_{name}", header=header)
        if name == "deep":
            (d / "live.json").write_text("[" * 100_000 + "]" * 100_000)
        elif name == "not_json":
            (d / "live.json").write_bytes(b"\xff\xfe{not json")
        elif name == "huge":
            (d / "live.json").write_text(json.dumps(_header(pad="x" * (5 << 20))))
        out.append((f"header_{name}", ["--replay", d], "refused"))
    d = _points_folder(root / "header_link")
    (d / "live.json").unlink()
    (d / "live.json").symlink_to("/etc/passwd")
    out.append(("header_link_out", ["--replay", d], "refused"))
    frame_lists = {
        "missing_key": _npz(frame_index=_npy(np.arange(N_FRAMES))),
        "zero_d": _npz(frame_index=_npy(np.array(3)), timestamp_s=_npy(np.array(0.1))),
        "two_d": _npz(frame_index=_npy(np.arange(N_FRAMES)), timestamp_s=_npy(np.zeros((N_FRAMES, 2)))),
        "strings": _npz(frame_index=_npy(np.array(["a"] * N_FRAMES)), timestamp_s=_npy(np.zeros(N_FRAMES))),
        "object": _npz(frame_index=_npy(np.arange(N_FRAMES)),
                       timestamp_s=_npy(np.array([None] * N_FRAMES, object), allow_pickle=True)),
        "declares_2e9": _npz(frame_index=_npy(np.arange(N_FRAMES)), timestamp_s=_npy_header((2_000_000_000,), "<f8")),
        "nan": _npz(frame_index=_npy(np.arange(N_FRAMES)), timestamp_s=_npy(nan)),
        "lengths": _npz(frame_index=_npy(np.arange(N_FRAMES)), timestamp_s=_npy(np.zeros(3))),
        "not_zip": b"PK\x03\x04 this is not a zip",
    }
    for name, raw in frame_lists.items():
        out.append((f"frames_{name}", ["--replay", _raw_folder(root / f"frames_{name}", cfg, raw)], "refused"))
    a, b = root / "nan_r1.npz", root / "nan_r2.npz"
    save_npz(a, _clouds(nan, 2.0, 0))
    save_npz(b, _clouds(PERIOD_S * np.arange(N_FRAMES), 3.0, 1))
    out.append(("npz_nan", ["--replay", a, "--replay-r2", b], "refused"))
    return out


@pytest.mark.timeout(600)
def test_hostile_replays(tmp_path, run_cli_cases, assert_case_refused):
    from fmcw.config import RadarConfig

    cfg = RadarConfig.default().replace(n_loops=8, n_samples=32)
    model = tmp_path / "tiny.pt"
    _tiny_model(model)
    good_points = _points_folder(tmp_path / "good_points")
    good_raw = _raw_folder(tmp_path / "good_raw", cfg)
    cases = _cases(tmp_path / "cases", cfg)
    common = ["live", "--model", model, "--no-web", "--backend", "eager", "--quiet", "--duration-s", "30",
              "--speed", "4", "--queue-frames", "64"]
    argvs = [common + ["--replay", good_points], common + ["--replay", good_raw]]
    argvs += [common + argv for _, argv, _ in cases]
    results = run_cli_cases(argvs, per_case_s=60, timeout_s=540)
    for res in results[:2]:
        assert res.returncode == 0, res.describe()
        assert "skeletons" in res.stdout, res.describe()
    for (name, _, expected), res in zip(cases, results[2:]):
        assert res.returncode is not None, f"{name} hung: " + res.describe()
        if expected == "refused":
            assert_case_refused(res, leaks=("root:x:0",))
        else:  # huge gaps: paced by the recording's own frame period, done long before --duration-s
            assert res.returncode == 0 and res.seconds < 20, (name, res.describe())
    print(f"{len(cases)} hostile replays")
