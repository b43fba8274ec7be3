"""The first command after an install says that it compiles the kernels, once (issue 23)."""

import os
import subprocess
import sys


def _simulate(tmp_path, cache, out):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    return subprocess.run([sys.executable, "-m", "fmcw", "simulate", "--scene", "point", "--point", "2,0.5,10",
                           "--frames", "1", "--no-clutter", "--quiet", "-o", str(tmp_path / out)],
                          capture_output=True, text=True, timeout=300, env=env)


def test_compiling_the_kernels_is_announced_once_then_they_come_from_the_cache(tmp_path):
    cache = tmp_path / "numba_cache"
    first = _simulate(tmp_path, cache, "a")
    assert first.returncode == 0, first.stderr
    line = "fmcw: compiling the radar kernels, once per install"
    assert first.stderr.count(line) == 1, first.stderr  # once, however many kernels compile
    assert str(cache) in first.stderr  # where they are kept
    assert any(cache.rglob("*.nbi"))  # and they are: numba's cache index files
    second = _simulate(tmp_path, cache, "b")
    assert second.returncode == 0 and line not in second.stderr, second.stderr
