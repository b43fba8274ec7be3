"""Every command exits 2 with one line, and no traceback, on wrong input (issue 11 §5, issue 16).

The walk enumerates the subcommands from the parser itself, so a command
added later is covered without editing this file: each input slot of each
command (its positional file arguments, its required ``--data``, else its
``--cfg``) gets, in turn, a missing file, a file of the wrong kind (a chirp
profile where data is expected, binary bytes where a profile is expected),
an empty file and a folder. A command with no input slot must be named in
:data:`NO_INPUT` or have a case in :data:`HARDWARE_CASES` (closed loopback
ports, a serial device that does not exist), or the walk fails.

Commands run in-process through :func:`fmcw.cli.main`, except those that
start servers or worker processes, which run as a child with a timeout.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmcw.cli import build_parser, iter_commands, main

PROFILE = Path(__file__).resolve().parents[3] / "fmcw" / "profiles" / "mmpose_awr1642.cfg"
KINDS = ("missing", "wrong-kind", "empty", "folder")
#: Options that name an input file when a command has no positional input.
OPTIONAL_INPUTS = ("cfg", "model", "points")
#: Commands that read no user file and need no hardware: nothing to get wrong.
NO_INPUT = {("data", "list"), ("board", "list"), ("bench", "all"), ("bench", "capture"), ("bench", "archive"),
            ("bench", "track")}
#: Commands run as a child process (they start servers or workers), with this timeout in seconds.
CHILD = {"bench": 120, "emulate": 60}
NO_SUCH_SERIAL = "/dev/fmcw-no-such-serial-device"
#: (command, kind) -> why it still fails; each is another helper's open work (see the report), run as xfail.
KNOWN_OPEN = {}


def _closed_port() -> int:
    """A loopback UDP port nobody listens on (bound, noted, released)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _is_profile_slot(path, action) -> bool:
    return action.dest == "cfg" or path[0] == "config" or "CFG" in str(action.metavar or "")


def _slots(path, parser):
    """The input slots of a command: positionals without choices, a required --data, else optional inputs."""
    pos = [a for a in parser._actions if not a.option_strings and a.choices is None
           and not isinstance(a, argparse._SubParsersAction)]
    req = [a for a in parser._actions if a.option_strings and a.required and a.dest == "data"]
    if pos or req:
        return pos + req
    return [a for a in parser._actions if a.option_strings and a.dest in OPTIONAL_INPUTS and a.choices is None]


def _fill(path, parser, bad_action, bad_value, out_dir: Path) -> list:
    """argv for ``path`` with ``bad_action`` given ``bad_value`` and every other required argument filled."""
    argv = list(path)
    group_firsts = {g._group_actions[0] for g in parser._mutually_exclusive_groups if g.required}
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)) or a.dest == "verbose":
            continue
        if a is bad_action:
            value = bad_value
        elif not (a.required or a in group_firsts or (not a.option_strings and a.nargs not in ("?", "*"))):
            continue
        elif a.choices is not None:
            value = str(list(a.choices)[0])
        elif a.dest == "output":
            meta = str(a.metavar or "")
            folder = meta == "DIR" or "folder" in (a.help or "")
            value = str(out_dir / ("out_dir" if folder else "out" + (Path(meta).suffix or ".bin")))
        elif a.dest == "port":
            value = NO_SUCH_SERIAL
        elif a.nargs == 0:
            value = None
        else:
            value = bad_value
        if a.option_strings:
            argv.append(a.option_strings[-1])
        if value is not None:
            argv.append(value)
    if path[0] == "capture" and path[1] == "record" or path[0] == "emulate":
        argv += _loopback_options(path)
    return argv


def _loopback_options(path) -> list:
    if path == ("capture", "record"):
        return ["--dca-ip", "127.0.0.1", "--host-ip", "127.0.0.1", "--config-port", str(_closed_port()),
                "--host-config-port", "0", "--data-port", "0", "--timeout", "0.3", "--first-packet-timeout", "0.3"]
    if path == ("emulate", "dca1000"):
        return ["--port", "0", "--data-port", "0", "--seconds", "1"]
    return ["--seconds", "1"]


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "empty.bin").write_bytes(b"")
    (d / "afolder").mkdir()
    (d / "profile.cfg").write_text(PROFILE.read_text())
    (d / "capture.bin").write_bytes(bytes(range(256)) * 8)
    return d


def _bad_value(d: Path, kind: str, profile_slot: bool) -> str:
    return str({"missing": d / "no_such_file.bin", "empty": d / "empty.bin", "folder": d / "afolder",
                "wrong-kind": d / ("capture.bin" if profile_slot else "profile.cfg")}[kind])


def _cases():
    cases, uncovered = [], []
    for path, parser in iter_commands(build_parser()):
        slots = _slots(path, parser)
        if not slots:
            if path not in NO_INPUT and path not in {c[0] for c in HARDWARE_CASES}:
                uncovered.append(path)
            continue
        for action in slots:
            for kind in KINDS:
                cid = f"{'-'.join(path)}[{action.dest}]-{kind}"
                marks = [pytest.mark.xfail(reason=KNOWN_OPEN[cid], strict=False)] if cid in KNOWN_OPEN else []
                cases.append(pytest.param(path, action.dest, kind, id=cid, marks=marks))
    return cases, uncovered


#: Commands without input files, exercised against hardware that is not there: (path, extra argv).
HARDWARE_CASES = (
    (("board", "status"), ["--port", NO_SUCH_SERIAL, "--timeout", "0.3"]),
    (("board", "stream"), ["--port", NO_SUCH_SERIAL, "--idle-timeout", "0.3"]),
    (("board", "configure"), ["--port", NO_SUCH_SERIAL, str(PROFILE)]),
    (("capture", "record"), []),
    (("data", "path"), ["mars"]),
    (("data", "verify"), ["mars"]),
    (("data", "fetch"), ["mars", "--dest", "@afile"]),
)

CASES, UNCOVERED = _cases()


def _run(argv, capsys, timeout=None):
    """(exit status, stderr) of ``fmcw argv``: in-process, or as a child for CHILD commands."""
    if argv[0] in CHILD:
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(__file__).resolve().parents[3])]
                                                          + ([os.environ["PYTHONPATH"]]
                                                             if os.environ.get("PYTHONPATH") else [])))
        try:
            proc = subprocess.run([sys.executable, "-m", "fmcw", *argv], capture_output=True, text=True,
                                  timeout=CHILD[argv[0]], env=env)
        except subprocess.TimeoutExpired:
            pytest.fail(f"fmcw {' '.join(argv)} hung (over {CHILD[argv[0]]} s)")
        return proc.returncode, proc.stderr
    capsys.readouterr()
    rc = main(argv)
    return rc, capsys.readouterr().err


def _check_refusal(argv, rc, err, names=None):
    cmd = "fmcw " + " ".join(argv)
    assert "Traceback" not in err, f"{cmd}: traceback\n{err[-2000:]}"
    errors = [ln for ln in err.splitlines() if ln.startswith("fmcw: error:")]
    assert rc == 2 and len(errors) == 1, f"{cmd}: exit {rc}, stderr:\n{err[-2000:]}"
    if names is not None:
        assert names in errors[0], f"{cmd}: the error does not name {names!r}: {errors[0]}"


def test_every_command_is_walked():
    """A new command gets wrong-input cases automatically, or must be listed as having no input."""
    assert not UNCOVERED, f"commands with no input slot and no hardware case: {UNCOVERED}"


@pytest.mark.parametrize("path,dest,kind", CASES)
def test_wrong_input_exits_2_with_one_line(path, dest, kind, bad_inputs, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FMCW_CACHE", str(tmp_path / "cache"))
    parser = dict(iter_commands(build_parser()))[path]
    action = next(a for a in parser._actions if a.dest == dest)
    value = _bad_value(bad_inputs, kind, _is_profile_slot(path, action))
    argv = _fill(path, parser, action, value, tmp_path)
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err, names=os.path.basename(value) if dest != "data" else None)
    leftovers = [p.name for p in tmp_path.iterdir() if p.name != "cache"]
    assert not leftovers, f"fmcw {' '.join(argv)} left {leftovers} behind after refusing"


@pytest.mark.parametrize("path,extra", HARDWARE_CASES, ids=["-".join(c[0]) for c in HARDWARE_CASES])
def test_absent_hardware_and_data_exit_2(path, extra, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FMCW_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("FMCW_DATA", str(tmp_path / "nodata"))
    (tmp_path / "afile").write_text("not a folder")
    extra = [str(tmp_path / "afile") if e == "@afile" else e for e in extra]
    if path == ("capture", "record"):
        argv = [*path, "-o", str(tmp_path / "rec"), *_loopback_options(path)]
    elif path == ("board", "stream"):
        argv = [*path, *extra, "-o", str(tmp_path / "p.npz")]
    else:
        argv = [*path, *extra]
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err)


# --------------------------------------------------------------------------- the examples


def test_process_of_a_profile_exits_2(tmp_path, capsys):
    """`fmcw process some.cfg` used to report "0 frames, 0 points" and exit 0."""
    cfg = tmp_path / "some.cfg"
    cfg.write_text(PROFILE.read_text())
    for extra in (["--json-lines"], ["-o", str(tmp_path / "p.npz")]):
        argv = ["process", str(cfg), "--cfg", str(PROFILE), *extra]
        rc, err = _run(argv, capsys)
        _check_refusal(argv, rc, err, names="some.cfg")
    assert not (tmp_path / "p.npz").exists()


def test_capture_export_of_no_frame_writes_nothing(tmp_path, capsys):
    """A capture shorter than one frame of its profile: exit 2, and no empty array written."""
    from fmcw.config import load_config

    cfg = load_config(PROFILE)
    short = tmp_path / "short.bin"
    short.write_bytes(b"\0" * (cfg.frame_bytes // 2))
    out = tmp_path / "x.npy"
    argv = ["capture", "export", str(short), "--cfg", str(PROFILE), "-o", str(out)]
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err, names="short.bin")
    assert not out.exists()
    argv = ["capture", "export", str(short), "-o", str(out)]  # flat samples of an empty file
    (tmp_path / "empty.bin").write_bytes(b"")
    argv = ["capture", "export", str(tmp_path / "empty.bin"), "-o", str(out)]
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err, names="empty.bin")
    assert not out.exists()


def _empty_points(path, n=3):
    from fmcw.pointcloud import PointCloud, save_npz

    save_npz(path, [PointCloud.empty(frame=k, timestamp_s=0.1 * k) for k in range(n)])


def test_point_file_without_points_is_refused(tmp_path, capsys):
    """`pose predict` of a point file whose frames hold no point: exit 2 naming the file."""
    from pose.checkpoint import PoseModel, save_checkpoint
    from pose.data import Clouds, PoseDataset
    from pose.encode import MarsEncoder
    from pose.model import build_model

    rng = np.random.default_rng(0)
    frames = [rng.random((8, 5)).astype(np.float32) for _ in range(4)]
    ds = PoseDataset(Clouds.from_list(frames), rng.normal(size=(4, 25, 3)).astype(np.float32))
    model = tmp_path / "m.pt"
    save_checkpoint(model, PoseModel(build_model("mars").eval(), MarsEncoder().fit(ds), ds.joints_m.mean(0)))
    points = tmp_path / "nopoints.npz"
    _empty_points(points)
    argv = ["pose", "predict", str(model), str(points), "-o", str(tmp_path / "j.npz")]
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err, names="nopoints.npz")
    assert not (tmp_path / "j.npz").exists()


def test_plot_of_a_point_file_without_points_in_the_frames(tmp_path, capsys):
    """`fmcw plot POINTS.npz --frames A:B`: no point in those frames is exit 2, not an empty figure."""
    points = tmp_path / "nopoints.npz"
    _empty_points(points)
    parser = dict(iter_commands(build_parser()))[("plot",)]
    if "--frames" not in parser._option_string_actions:
        pytest.skip("fmcw plot takes no --frames (point-file plotting, issue 11 §4, not merged yet)")
    argv = ["plot", str(points), "--frames", "0:2", "--kind", "top", "-o", str(tmp_path / "f.png")]
    rc, err = _run(argv, capsys)
    _check_refusal(argv, rc, err, names="nopoints.npz")
    assert not (tmp_path / "f.png").exists()


# --------------------------------------------------------------------------- unexpected errors


def test_a_bug_is_one_line_with_a_hint_and_v_shows_the_traceback(monkeypatch, capsys):
    import fmcw.cli.config_cmd as config_cmd

    def boom(args):
        raise KeyError("no such key")

    parser = build_parser()
    show = dict(iter_commands(parser))[("config", "show")]
    show.set_defaults(func=boom)
    monkeypatch.setattr("fmcw.cli.build_parser", lambda: parser)
    assert config_cmd is not None
    assert main(["config", "show"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert "unexpected KeyError" in err and "in boom" in err and "rerun with -v" in err
    for argv in (["-v", "config", "show"], ["config", "show", "-v"]):
        assert main(argv) == 1
        err = capsys.readouterr().err
        assert "Traceback" in err and err.strip().splitlines()[-1].startswith("fmcw: error: unexpected KeyError")


def test_os_error_is_one_line_naming_the_path(monkeypatch, capsys):
    parser = build_parser()

    def denied(args):
        raise PermissionError(13, "Permission denied", "/some/file.bin")

    dict(iter_commands(parser))[("config", "show")].set_defaults(func=denied)
    monkeypatch.setattr("fmcw.cli.build_parser", lambda: parser)
    assert main(["config", "show"]) == 2
    assert capsys.readouterr().err == "fmcw: error: /some/file.bin: Permission denied\n"
