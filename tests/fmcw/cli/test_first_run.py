"""The first command after an install says that it compiles the kernels, once (issue 23)."""

import os
import select
import subprocess
import sys
import time


def _simulate_on_a_terminal(tmp_path, cache, out):
    """``fmcw simulate`` with its stderr on a pseudo-terminal, as a person runs it; returns (status, stderr)."""
    master, slave = os.openpty()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    proc = subprocess.Popen([sys.executable, "-m", "fmcw", "simulate", "--scene", "point", "--point", "2,0.5,10",
                             "--frames", "1", "--no-clutter", "--quiet", "-o", str(tmp_path / out)],
                            stdout=subprocess.DEVNULL, stderr=slave, env=env)
    os.close(slave)
    chunks, t_end = [], time.monotonic() + 300
    try:
        while time.monotonic() < t_end:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    data = os.read(master, 4096)
                except OSError:  # the child closed the terminal
                    break
                if not data:
                    break
                chunks.append(data)
            elif proc.poll() is not None:
                break
        status = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    return status, b"".join(chunks).decode(errors="replace")


def test_compiling_the_kernels_is_announced_once_then_they_come_from_the_cache(tmp_path):
    cache = tmp_path / "numba_cache"
    status, err = _simulate_on_a_terminal(tmp_path, cache, "a")
    assert status == 0, err
    line = "fmcw: compiling the radar kernels, once per install"
    assert err.count(line) == 1, err  # once, however many kernels compile
    assert str(cache) in err.replace("\r\n", "").replace("\n", "")  # where they are kept
    assert any(cache.rglob("*.nbi"))  # and they are: numba's cache index files
    status, err = _simulate_on_a_terminal(tmp_path, cache, "b")
    assert status == 0 and line not in err, err


def test_not_on_a_pipe(tmp_path):
    """Scripts and logs that read stderr get what they got before (the line is for a person waiting)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "fresh")}
    r = subprocess.run([sys.executable, "-m", "fmcw", "simulate", "--scene", "point", "--point", "2,0.5,10",
                        "--frames", "1", "--no-clutter", "--quiet", "-o", str(tmp_path / "c")],
                       capture_output=True, text=True, timeout=300, env=env)
    assert r.returncode == 0 and "compiling" not in r.stderr, r.stderr
