"""Outputs: a temporary file beside the target, renamed on success; nothing of others ever removed."""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from fmcw.atomicio import OutputError, atomic_output, atomic_path, check_output_path
from fmcw.cli import main

ROOT = Path(__file__).resolve().parents[3]
PROFILE = ROOT / "fmcw" / "profiles" / "mmpose_awr1642.cfg"


def test_success_replaces_the_target_and_keeps_its_mode(tmp_path):
    target = tmp_path / "a.bin"
    target.write_bytes(b"old")
    os.chmod(target, 0o640)
    with atomic_output(target) as f:
        f.write(b"new")
        assert target.read_bytes() == b"old"  # readers see the old file until the rename
    assert target.read_bytes() == b"new"
    assert stat.S_IMODE(target.stat().st_mode) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.bin"]


def test_failure_keeps_the_old_target_and_removes_only_the_temporary(tmp_path):
    target = tmp_path / "a.npz"
    target.write_bytes(b"precious")
    for exc in (RuntimeError("boom"), KeyboardInterrupt()):
        with pytest.raises(type(exc)):
            with atomic_path(target) as tmp:
                np.savez(tmp, x=np.arange(3))
                assert tmp.suffix == ".npz" and tmp.parent == tmp_path and tmp.exists()
                raise exc
        assert target.read_bytes() == b"precious"
        assert sorted(p.name for p in tmp_path.iterdir()) == ["a.npz"]


def test_writers_that_add_a_suffix_write_the_target(tmp_path):
    with atomic_path(tmp_path / "p.npz") as tmp:
        np.savez(tmp, x=np.arange(3))
    with np.load(tmp_path / "p.npz") as z:
        assert z["x"].tolist() == [0, 1, 2]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.npz"]


def test_symlink_target_is_written_through(tmp_path):
    real = tmp_path / "real.txt"
    real.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(real)
    with atomic_output(link, "w") as f:
        f.write("new")
    assert link.is_symlink() and real.read_text() == "new"


@pytest.mark.parametrize("case", ["missing-folder", "folder", "parent-is-a-file", "empty"])
def test_bad_output_places_are_refused_before_writing(tmp_path, case):
    (tmp_path / "afile").write_text("x")
    path = {"missing-folder": tmp_path / "nope" / "o.bin", "folder": tmp_path,
            "parent-is-a-file": tmp_path / "afile" / "o.bin", "empty": ""}[case]
    with pytest.raises(OutputError) as info:
        check_output_path(path, what="-o")
    assert str(info.value).startswith("-o")


def test_full_device_is_an_output_error_naming_it():
    for opener in (lambda: atomic_output("/dev/full"), lambda: atomic_output("/dev/full", "w")):
        with pytest.raises(OutputError, match="/dev/full: cannot write: No space left on device"):
            with opener() as f:
                f.write(b"x" * 100_000 if "b" in f.mode else "x" * 100_000)
    with pytest.raises(OutputError, match="No space left"):
        with atomic_path("/dev/full") as tmp:
            np.save(tmp, np.zeros(1000))
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


def test_dev_null_is_written_and_kept():
    with atomic_path("/dev/null") as tmp:
        np.save(tmp, np.zeros(3))
    assert not tmp.exists() and not tmp.parent.exists()
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)
    assert not os.path.exists("/dev/null.npy")


def test_fifo_is_written_directly_and_never_removed(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(open(fifo, "rb").read()))
    reader.start()
    with atomic_output(fifo) as f:
        f.write(b"through the pipe")
    reader.join(5)
    assert got == [b"through the pipe"]
    # a failure while writing to it leaves it alone
    reader = threading.Thread(target=lambda: open(fifo, "rb").read())
    reader.start()
    with pytest.raises(RuntimeError):
        with atomic_output(fifo) as f:
            raise RuntimeError("stop")
    reader.join(5)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)


def test_ctrl_c_during_capture_export_leaves_a_fifo_target_in_place(tmp_path):
    """Issue 16 class 4: Ctrl-C during `capture export -o FIFO` used to delete the FIFO."""
    from fmcw.config import load_config

    cfg = load_config(PROFILE)
    cap = tmp_path / "adc_data.bin"
    rng = np.random.default_rng(0)
    frames = rng.integers(-100, 100, size=(6, cfg.frame_bytes // 2), dtype=np.int16)
    cap.write_bytes(frames.tobytes())
    fifo = tmp_path / "out.npy"
    os.mkfifo(fifo)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    # the child gets the default SIGINT disposition whatever this process has (an ignored SIGINT is inherited
    # through exec, and Python then installs no KeyboardInterrupt handler)
    proc = subprocess.Popen([sys.executable, "-m", "fmcw", "capture", "export", str(cap), "--cfg", str(PROFILE),
                             "-o", str(fifo), "--quiet"], env=env, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    fd = os.open(fifo, os.O_RDONLY)  # the writer blocks until here: it is mid-export
    drain = threading.Thread(target=lambda: [None for _ in iter(lambda: os.read(fd, 1 << 16), b"")], daemon=True)
    try:
        os.read(fd, 4096)
        proc.send_signal(signal.SIGINT)
        drain.start()  # a reader that keeps reading, as a real one would
        _, err = proc.communicate(timeout=60)
    finally:
        drain.join(5)
        os.close(fd)
    assert proc.returncode in (130, 2), err
    assert "Traceback" not in err
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adc_data.bin", "out.npy"]


def test_ctrl_c_during_capture_export_keeps_an_existing_file(tmp_path, monkeypatch, capsys):
    """Interrupted export: the old output is intact and no temporary is left."""
    import fmcw.cli.capture_cmd as capture_cmd
    from fmcw.config import load_config

    cfg = load_config(PROFILE)
    cap = tmp_path / "adc_data.bin"
    cap.write_bytes(np.zeros(3 * cfg.frame_bytes // 2, np.int16).tobytes())
    out = tmp_path / "out.npy"
    out.write_bytes(b"keep me")
    real_write = capture_cmd._NpyWriter.write
    calls = []

    def interrupted(self, block):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real_write(self, block)

    monkeypatch.setattr(capture_cmd._NpyWriter, "write", interrupted)
    assert main(["capture", "export", str(cap), "--cfg", str(PROFILE), "-o", str(out), "--quiet"]) == 130
    assert out.read_bytes() == b"keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adc_data.bin", "out.npy"]


@pytest.mark.parametrize("where", ["nofolder/x", "afolder", "/dev/full"])
def test_output_options_refuse_bad_places(tmp_path, capsys, where):
    """`-o` of process, config write and capture export: one line, exit 2, nothing written."""
    from fmcw.config import load_config

    (tmp_path / "afolder").mkdir()
    cfg = load_config(PROFILE)
    cap = tmp_path / "adc_data.bin"
    cap.write_bytes(np.zeros(cfg.frame_bytes // 2, np.int16).tobytes())
    out = where if where.startswith("/") else str(tmp_path / where)
    for argv in (["config", "write", "-o", out + ".cfg" if where == "nofolder/x" else out],
                 ["capture", "export", str(cap), "--cfg", str(PROFILE), "-o", out, "--quiet"],
                 ["process", str(cap), "--cfg", str(PROFILE), "-o", out, "--quiet"]):
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("fmcw: error: -o "), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adc_data.bin", "afolder"]
    assert not any((tmp_path / "afolder").iterdir())


def test_config_write_refuses_a_non_ascii_token_and_escapes_a_non_ascii_file_name(tmp_path, capsys):
    bad = tmp_path / "bad.cfg"
    bad.write_text(PROFILE.read_text() + "myCommand h\u00e9llo 1\n", encoding="utf-8")
    assert main(["config", "write", str(bad), "-o", str(tmp_path / "o.cfg")]) == 2
    err = capsys.readouterr().err
    assert "bad.cfg" in err and "line" in err and "not ASCII" in err and err.count("\n") == 1
    assert not (tmp_path / "o.cfg").exists()
    named = tmp_path / "prof\u00efl.cfg"
    named.write_text(PROFILE.read_text())
    assert main(["config", "write", str(named), "-o", str(tmp_path / "o.cfg")]) == 0
    text = (tmp_path / "o.cfg").read_bytes().decode("ascii")
    assert "prof\\xefl.cfg" in text.splitlines()[0]


@pytest.mark.filterwarnings("ignore::fmcw.config.ConfigWarning")
def test_board_configure_refuses_a_non_ascii_token_before_opening_the_port(tmp_path, capsys):
    bad = tmp_path / "bad.cfg"
    bad.write_text(PROFILE.read_text() + "myCommand \u00fc 1\n", encoding="utf-8")
    assert main(["board", "configure", "--port", "/dev/fmcw-no-such-port", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "not ASCII" in err and "fmcw-no-such-port" not in err


def test_board_stream_keeps_the_frames_it_read_when_the_stream_fails(tmp_path, capsys, monkeypatch):
    """A failure after some frames (the board unplugged) still writes those frames."""
    from fmcw.errors import HardwareError
    from fmcw.pointcloud import PointCloud, load_npz
    import hw.board
    import hw.uart

    class Frame:
        def __init__(self, k):
            self.cloud = PointCloud.from_fields(frame=k, timestamp_s=0.1 * k, x_m=[0.0], y_m=[1.0], z_m=[0.0])
            self.stats = None
            self.frame_number = k

    def frames(*args, **kwargs):
        yield Frame(0)
        yield Frame(1)
        raise HardwareError("data port: device disconnected")

    monkeypatch.setattr(hw.board, "open_serial", lambda *a, **k: object())
    monkeypatch.setattr(hw.uart, "read_frames", frames)
    out = tmp_path / "p.npz"
    assert main(["board", "stream", "--port", "loop://", "-o", str(out)]) == 2
    assert "disconnected" in capsys.readouterr().err
    assert [c.frame for c in load_npz(out)] == [0, 1]
    # the output place is checked before streaming starts
    assert main(["board", "stream", "--port", "loop://", "-o", str(tmp_path / "no" / "p.npz")]) == 2
    assert "folder" in capsys.readouterr().err


def test_a_failure_while_a_fifo_reader_has_stalled_does_not_hang(tmp_path):
    """The reader of a FIFO stops reading with the pipe full: an interrupted write still returns at once.

    The final flush of the data still buffered used to block forever (a Ctrl-C'd ``capture export -o FIFO``
    hung until the reader went away).
    """
    import fcntl
    import threading

    fifo = tmp_path / "out.npy"
    os.mkfifo(fifo)
    fds = []
    opener = threading.Thread(target=lambda: fds.append(os.open(fifo, os.O_RDONLY)))  # opens, never reads
    opener.start()
    outcome = []

    def write():
        try:
            with atomic_output(fifo) as f:
                opener.join(5)
                f.write(b"x" * fcntl.fcntl(fds[0], fcntl.F_GETPIPE_SZ))  # fills the pipe (a direct write)
                f.write(b"y" * 100)  # stays in the file object's buffer
                raise RuntimeError("stop")
        except RuntimeError as exc:
            outcome.append(str(exc))

    writer = threading.Thread(target=write, daemon=True)
    writer.start()
    writer.join(10)
    try:
        assert outcome == ["stop"], "the write hung on the final flush to a stalled FIFO"
    finally:
        os.close(fds[0])
        writer.join(5)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
