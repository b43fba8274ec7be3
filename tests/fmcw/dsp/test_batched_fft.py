"""The range-FFT backends: FFTW and scipy agree with numpy's FFT (the chain with each: chain/test_chain.py)."""

from __future__ import annotations

import numpy as np
import pytest

from fmcw.dsp import batched_fft
from fmcw.dsp.batched_fft import BatchedFft, fftw_available, resolve_fft_backend
from fmcw.errors import ParameterError

BACKENDS = ["scipy", pytest.param("fftw", marks=pytest.mark.skipif(not fftw_available(), reason="pyfftw not installed"))]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("shape", [(5, 128), (3, 2, 256), (7, 100), (1,)])
def test_matches_numpy_fft(backend, shape):
    rng = np.random.default_rng(0)
    x = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)).astype(np.complex64)
    f = BatchedFft(shape, backend)
    assert f.backend == backend and f.buffer.shape == shape and f.buffer.dtype == np.complex64
    for _ in range(2):  # the plan is reused frame after frame
        f.buffer[...] = x
        got = f()
        want = np.fft.fft(x.astype(np.complex128), axis=-1)
        np.testing.assert_allclose(got, want, rtol=0, atol=2e-5 * np.abs(want).max())


def test_bad_backend_is_refused(monkeypatch):
    with pytest.raises(ParameterError, match="not one of"):
        BatchedFft((4, 8), "mkl")
    with pytest.raises(ParameterError, match="shape"):
        BatchedFft((4, 0), "scipy")
    monkeypatch.setattr(batched_fft, "fftw_available", lambda: False)
    assert resolve_fft_backend("auto") == "scipy"
    with pytest.raises(ParameterError, match="pyfftw"):
        resolve_fft_backend("fftw")


_PLAN_AND_RUN = """
import sys, numpy as np
from fmcw.dsp.batched_fft import BatchedFft
f = BatchedFft((64, 8, 256), "fftw", wisdom_path=sys.argv[1])
f.buffer[:] = (np.random.default_rng(7).standard_normal((64, 8, 256)) * 1e3).astype(np.complex64)
sys.stdout.buffer.write(f().tobytes())
"""


def test_fftw_wisdom_file_makes_every_later_process_run_the_same_plan(tmp_path):
    """The first process measures and writes the wisdom; later ones read it, add nothing (the file is not
    rewritten) and give the same bytes; a damaged file is replaced by a good one."""
    import json
    import subprocess
    import sys

    pytest.importorskip("pyfftw")
    path = tmp_path / "fftw" / "wisdom.json"

    def run():
        return subprocess.run([sys.executable, "-c", _PLAN_AND_RUN, str(path)], capture_output=True,
                              check=True).stdout

    first = run()
    doc = json.loads(path.read_text())
    assert set(doc) == {"double", "single", "long_double"} and "fftwf" in doc["single"]
    stamp = path.stat().st_mtime_ns
    assert run() == first and run() == first
    assert path.stat().st_mtime_ns == stamp  # nothing new to write
    ref = np.fft.fft((np.random.default_rng(7).standard_normal((64, 8, 256)) * 1e3).astype(np.complex64))
    np.testing.assert_allclose(np.frombuffer(first, np.complex64).reshape(64, 8, 256), ref, rtol=1e-4, atol=0.5)
    path.write_text('{"single": 5')  # damaged: planned afresh, and a good file written
    assert len(run()) == len(first)
    assert "fftwf" in json.loads(path.read_text())["single"]


def test_chain_wisdom_file_lives_in_the_cache_and_can_be_turned_off(tmp_path, monkeypatch):
    from fmcw.chain import fftw_wisdom_path

    monkeypatch.setenv("FMCW_CACHE", str(tmp_path))
    p = fftw_wisdom_path()
    assert p.parent == tmp_path / "fftw" and p.suffix == ".json"
    monkeypatch.setenv("FMCW_FFTW_WISDOM", "0")
    assert fftw_wisdom_path() is None
