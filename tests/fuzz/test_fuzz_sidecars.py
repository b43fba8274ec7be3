"""Hostile capture sidecars through the command line: FIFOs, links out of the folder, huge or lying JSON.

Each case is a capture folder (``adc_data.bin``, its profile copy
``adc_data.bin.cfg`` and its sidecar ``adc_data.bin.json``) with one thing
changed, run through ``capture info``, ``process``, ``capture export`` and
``archive process`` in one child under the address-space cap. Every command
must end in exit 2 with one line, in bounded time, without quoting a file
from outside the folder.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from fmcw.capture import write_capture, write_capture_profile
from fmcw.capture.profile import profile_copy_path, sidecar_path
from fmcw.config import RadarConfig

#: A line of a file outside the capture's folder; it must never reach a message.
SECRET = "s3cr3t-line-from-outside:x:0:0"


def _base(folder: Path) -> Path:
    cfg = RadarConfig.default().replace(n_loops=4, n_samples=16)
    folder.mkdir(parents=True)
    frames = np.random.default_rng(0).integers(-300, 300, (3,) + (4, 2, 4, 16, 2)).astype(np.int16)
    path = write_capture(folder / "adc_data.bin", frames, cfg)[0]
    write_capture_profile(path, cfg, capture_format="studio", files=[path], n_frames=3)
    return Path(path)


def _edit_sidecar(path: Path, change):
    side = sidecar_path(path)
    doc = json.loads(side.read_text())
    change(doc)
    side.write_text(json.dumps(doc))


def _set(section, key, value):
    def change(doc):
        if value is _DELETE:
            doc[section].pop(key, None)
        else:
            doc[section][key] = value
    return change


_DELETE = object()


def _cases(root: Path):
    """(name, capture path) of damaged capture folders; the outside secret lies in root/outside/."""
    outside = root / "outside"
    outside.mkdir(parents=True)
    (outside / "passwd").write_text(SECRET + "\nmore:x:1:1\n")
    good = _base(root / "good_src")
    (outside / "profile.cfg").write_text(profile_copy_path(good).read_text())
    cases = []

    def new(name):
        d = root / name
        shutil.copytree(good.parent, d)
        cases.append((name, d / good.name))
        return d / good.name

    p = new("cfg_fifo")
    profile_copy_path(p).unlink()
    os.mkfifo(profile_copy_path(p))
    for dev in ("/dev/zero", "/dev/urandom"):
        p = new("cfg_link_" + dev.rsplit("/", 1)[-1])
        profile_copy_path(p).unlink()
        profile_copy_path(p).symlink_to(dev)
    for sha in (None, "", "0" * 63, "g" * 64, 12, _DELETE):
        p = new(f"cfg_link_passwd_sha_{len(cases)}")
        profile_copy_path(p).unlink()
        profile_copy_path(p).symlink_to(outside / "passwd")
        _edit_sidecar(p, _set("profile", "sha256", sha))
    p = new("cfg_link_out_valid")  # even an intact profile is not read through a link out of the folder
    profile_copy_path(p).unlink()
    profile_copy_path(p).symlink_to(outside / "profile.cfg")
    for sha in (None, "", "ABC", _DELETE):
        p = new(f"sha_{len(cases)}")
        _edit_sidecar(p, _set("profile", "sha256", sha))
    p = new("cfg_secret_inside")  # a non-profile inside the folder, sha256 matching: quoted only in short
    import hashlib

    profile_copy_path(p).write_text(SECRET * 50 + "\n")
    _edit_sidecar(p, _set("profile", "sha256", hashlib.sha256((SECRET * 50 + "\n").encode()).hexdigest()))
    for key, value in (("frame_bytes", -1), ("frame_bytes", 0), ("frame_bytes", "131072"), ("frame_bytes", 2 ** 70),
                       ("frame_bytes", 12345), ("n_frames", -5), ("n_frames", 1e30), ("n_frames", "x" * 10000),
                       ("n_frames", 10 ** 9), ("stream_bytes", -1), ("stream_bytes", [1]), ("files", "adc_data.bin"),
                       ("files", ["../adc_data.bin"]), ("files", ["x"] * 5000), ("format", "dump")):
        p = new(f"capture_{key}_{len(cases)}")
        _edit_sidecar(p, _set("capture", key, value))
    for key, value in (("file", "../outside/profile.cfg"), ("file", None), ("device", "xwr99"),
                       ("iq_order", 3), ("source", "y" * 100000)):
        p = new(f"profile_{key}_{len(cases)}")
        _edit_sidecar(p, _set("profile", key, value))
    p = new("sidecar_fifo")
    sidecar_path(p).unlink()
    os.mkfifo(sidecar_path(p))
    p = new("sidecar_link_passwd")
    sidecar_path(p).unlink()
    sidecar_path(p).symlink_to(outside / "passwd")
    p = new("sidecar_link_zero")
    sidecar_path(p).unlink()
    sidecar_path(p).symlink_to("/dev/zero")
    p = new("sidecar_huge")  # a 63 MB sidecar: refused by size before it is parsed
    with open(sidecar_path(p), "w") as f:
        f.write('{"format": "fmcw-capture-profile", "pad": "')
        f.write("z" * (63 << 20))
        f.write('"}')
    p = new("sidecar_deep")
    sidecar_path(p).write_text("[" * 200000 + "]" * 200000)
    p = new("sidecar_version")
    _edit_sidecar(p, lambda doc: doc.update(version=True))
    return good, cases


def _commands(path: Path, out: Path, name: str):
    return [
        ["capture", "info", path],
        ["process", path, "-o", out / f"{name}.npz", "--quiet"],
        ["capture", "export", path, "-o", out / f"{name}.npy", "--quiet"],
        ["archive", "process", path.parent, "--engine", "serial", "-o", out / f"{name}.parquet", "--quiet"],
    ]


@pytest.mark.timeout(600)
def test_hostile_sidecars_through_the_cli(tmp_path, run_cli_cases, assert_case_refused):
    good, cases = _cases(tmp_path / "in")
    out = tmp_path / "out"
    out.mkdir()
    argvs = [["capture", "info", good]]
    for name, path in cases:
        argvs += _commands(path, out, name)
    results = run_cli_cases(argvs, per_case_s=30, timeout_s=540)
    assert results[0].returncode == 0, results[0].describe()  # the intact capture still reads
    for case in results[1:]:
        assert case.returncode is not None, "hung: " + case.describe()
        assert case.seconds < 30, case.describe()
        secret = SECRET * 3 if "inside" in " ".join(case.argv) else SECRET  # inside: a short excerpt may be quoted
        if case.argv[0] == "archive":  # a report and a summary, the capture skipped: exit 2, nothing leaked
            assert case.returncode == 2, case.describe()
            assert "Traceback" not in case.stderr and "MemoryError" not in case.stderr, case.describe()
            assert secret not in case.stderr + case.stdout, case.describe()
            assert max(map(len, (case.stderr + case.stdout).splitlines() or [""])) < 1000, case.describe()
        else:
            assert_case_refused(case, leaks=(secret,))
    print(f"{len(cases)} damaged folders x 4 commands = {len(results) - 1} cases")


def test_a_link_inside_the_folder_is_followed(tmp_path, run_cli_cases):
    good = _base(tmp_path / "cap")
    copy = profile_copy_path(good)
    copy.rename(copy.with_name("real.cfg"))
    copy.symlink_to("real.cfg")
    (res,) = run_cli_cases([["capture", "info", good, "--json"]])
    assert res.returncode == 0, res.describe()
    assert json.loads(res.stdout)["n_complete_frames"] == 3
