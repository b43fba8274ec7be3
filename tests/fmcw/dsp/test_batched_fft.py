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
