"""Fuzzing checkpoints: crafted configs, encoders and damaged files end in FmcwError, never a big allocation.

One child process (RLIMIT_AS 2 GiB, timeout) loads a batch of checkpoints
with :func:`pose.checkpoint.load_checkpoint` and prints one verdict per file.
"""

from __future__ import annotations

import numpy as np
import torch

from pose.checkpoint import PoseModel, save_checkpoint
from pose.encode import MarsEncoder
from pose.model import build_model

_CHILD = r"""
import glob
from fmcw.errors import FmcwError
from pose.checkpoint import load_checkpoint
for path in sorted(glob.glob(FOLDER + "/*.pt")):
    try:
        load_checkpoint(path)
        verdict = "ok"
    except FmcwError:
        verdict = "refused"
    except BaseException as exc:
        verdict = f"FAIL {type(exc).__name__}: {str(exc)[:200]}"
    print(path.rsplit("/", 1)[-1], verdict, flush=True)
"""

_HOSTILE_VALUES = [0, -1, 40000, 10**9, 2**63, float("nan"), float("inf"), -0.5, 1.5, "16", None, [], [0], [-4],
                   [40000, 40000], {"a": 1}, True]


def test_fuzz_checkpoints(tmp_path, fuzz_rng, fuzz_cases, run_python):
    net = build_model("mars", {"conv_channels": [2], "hidden": 4})
    model = PoseModel(net, MarsEncoder(bounds={k: (0.0, 1.0) for k in MarsEncoder._KEYS}), np.zeros((25, 3), np.float32))
    base = tmp_path / "base.pt"
    save_checkpoint(base, model)
    payload = torch.load(base, weights_only=True)
    cases = tmp_path / "cases"
    cases.mkdir()
    torch.save(payload, cases / "000_good.pt")
    n = 0
    # every config field and every encoder field set to hostile values
    mm_fields = ["image_size", "in_channels", "conv_channels", "conv_dropout", "hidden", "mlp_dropout", "n_joints",
                 "conv_ranks", "dense_rank"]
    for kind, fields in (("mars", ["grid", "in_channels", "conv_channels", "conv_dropout", "hidden", "dropout",
                                   "bn_momentum", "n_joints"]), ("mmpose", mm_fields)):
        for field in fields:
            for v in [_HOSTILE_VALUES[i] for i in fuzz_rng.choice(len(_HOSTILE_VALUES), 4, replace=False)]:
                p = {k: v for k, v in payload.items()}
                cfg = dict(payload["model"]["config"]) if kind == "mars" else {}
                cfg[field] = v
                p["model"] = {"kind": kind, "config": cfg}
                torch.save(p, cases / f"c_{n:03d}.pt")
                n += 1
    for key in ("grid", "bounds", "kind"):
        for v in (None, 10**6, {}, {"x_m": [float("nan"), 1]}, [1, 2], "x"):
            p = dict(payload)
            p["encoder"] = dict(payload["encoder"], **{key: v})
            torch.save(p, cases / f"e_{n:03d}.pt")
            n += 1
    for key in ("state_dict", "mean_pose_m", "model", "history", "info"):
        p = dict(payload)
        p[key] = [1, 2, 3]
        torch.save(p, cases / f"k_{n:03d}.pt")
        n += 1
    data = base.read_bytes()
    for i in range(fuzz_cases * 2):
        buf = bytearray(data)
        if i % 2:
            buf = buf[: int(fuzz_rng.integers(0, len(buf)))]
        else:
            for _ in range(int(fuzz_rng.integers(1, 6))):
                buf[int(fuzz_rng.integers(0, len(buf)))] ^= int(fuzz_rng.integers(1, 256))
        (cases / f"r_{i:03d}.pt").write_bytes(bytes(buf))
    done = run_python(f"FOLDER = {str(cases)!r}\n" + _CHILD, timeout_s=240)
    assert not done.timed_out, done.describe()
    assert done.returncode == 0, done.describe()
    lines = done.stdout.splitlines()
    assert len(lines) == len(list(cases.iterdir())), done.describe()
    failures = [ln for ln in lines if " FAIL " in ln]
    assert not failures, "\n".join(failures)
    assert lines[0] == "000_good.pt ok"


class _Evil:
    """Pickles as a call of ``print``: what a hostile checkpoint does with ``os.system``."""

    def __reduce__(self):
        return (print, ("PAYLOAD RAN",))


def test_a_pickle_payload_is_refused_without_torchs_advice(tmp_path, run_cli_cases, assert_case_refused):
    import pickle

    files = {}
    torch.save({"format": "fmcw-pose-checkpoint", "evil": _Evil()}, tmp_path / "zip.pt")
    files["zip"] = tmp_path / "zip.pt"
    with open(tmp_path / "legacy.pt", "wb") as f:
        pickle.dump({"evil": _Evil()}, f, protocol=2)
    files["legacy"] = tmp_path / "legacy.pt"
    (tmp_path / "garbage.pt").write_bytes(b"PK\x03\x04" + bytes(200))
    files["garbage"] = tmp_path / "garbage.pt"
    (tmp_path / "empty.pt").write_bytes(b"")
    files["empty"] = tmp_path / "empty.pt"
    points = tmp_path / "p.npz"
    from fmcw.pointcloud import PointCloud, save_npz

    save_npz(points, [PointCloud.from_fields(x_m=[1.0], y_m=[2.0], z_m=[0.0])])
    results = run_cli_cases([["pose", "predict", f, points, "-o", tmp_path / f"{k}.npz"] for k, f in files.items()])
    for (kind, _), res in zip(files.items(), results):
        assert_case_refused(res)
        assert "PAYLOAD RAN" not in res.stdout + res.stderr, kind
        assert "weights_only" not in res.stderr and "trust" not in res.stderr, (kind, res.stderr)
    assert "Python objects (print)" in results[0].stderr and "torch.save zip archive" in results[0].stderr
    assert "bare Python pickle" in results[1].stderr
