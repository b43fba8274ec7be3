"""In-place batched FFT along the last axis of a fixed buffer: FFTW when installed, else scipy's pocketfft.

The chain's range FFT transforms the same ``(n_lines, n_fft)`` complex64
block every frame, along its contiguous axis. That is the case FFTW's
planner is built for: planned once (``FFTW_MEASURE``, single thread) on
the chain's own aligned buffer, then executed with no Python-side checks.
Measured on the development machine (AMD EPYC, 2 GHz, one core), 1024
lines of 128 points: FFTW 0.19 ms, ``scipy.fft.fft(workers=1)`` 0.39 ms.

FFTW comes from the optional ``pyfftw`` package (``pip install
mmwave-pose[fftw]``). FFTW is GPL-licensed, while this toolkit is MIT: it
is therefore an optional extra, and everything works (slower) without it.

Backends: ``"fftw"`` (refused with a clear error when pyfftw is missing),
``"scipy"``, or ``"auto"`` (FFTW when importable).
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from ..errors import ParameterError

__all__ = ["BatchedFft", "FFT_BACKENDS", "fftw_available", "resolve_fft_backend"]

#: Accepted values of ``fft_backend``.
FFT_BACKENDS = ("auto", "fftw", "scipy")


def fftw_available() -> bool:
    """True when pyfftw (FFTW) can be imported."""
    try:
        import pyfftw  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_fft_backend(backend: str) -> str:
    """``"auto"`` -> ``"fftw"`` or ``"scipy"``; checks the name and that FFTW is there when asked for."""
    if backend not in FFT_BACKENDS:
        raise ParameterError(f"fft_backend = {backend!r} is not one of {', '.join(map(repr, FFT_BACKENDS))}")
    if backend == "auto":
        return "fftw" if fftw_available() else "scipy"
    if backend == "fftw" and not fftw_available():
        raise ParameterError("fft_backend = 'fftw' needs the pyfftw package: pip install 'mmwave-pose[fftw]'"
                             " (or use fft_backend='scipy')")
    return backend


class BatchedFft:
    """Forward FFT along the last axis of :attr:`buffer` (in place with FFTW).

    Parameters
    ----------
    shape : tuple of int
        Shape of the complex64 buffer; the transform runs along the last axis.
    backend : ``"auto"``, ``"fftw"`` or ``"scipy"``

    Attributes
    ----------
    buffer : numpy.ndarray
        complex64, C-contiguous (and SIMD-aligned for FFTW): write the input
        here, then call the object, which returns the spectrum (this buffer
        with FFTW; with scipy an array that may or may not share it).
    backend : str
        The backend in use (``"fftw"`` or ``"scipy"``).

    Examples
    --------
    >>> f = BatchedFft((3, 8), backend="scipy")
    >>> f.buffer[:] = 1.0
    >>> out = f()
    >>> float(out[0, 0].real), float(abs(out[0, 1:]).max())
    (8.0, 0.0)
    """

    def __init__(self, shape, backend: str = "auto"):
        shape = tuple(int(n) for n in shape)
        if not shape or min(shape) < 1:
            raise ParameterError(f"FFT buffer shape {shape} must have at least one axis, all of length >= 1")
        self.backend = resolve_fft_backend(backend)
        self._plan = None
        if self.backend == "fftw":
            import pyfftw

            self.buffer = pyfftw.empty_aligned(shape, dtype=np.complex64)
            # planning with FFTW_MEASURE overwrites the buffer: done here, before any data is written
            self._plan = pyfftw.FFTW(self.buffer, self.buffer, axes=(-1,), direction="FFTW_FORWARD",
                                     flags=("FFTW_MEASURE",), threads=1)
            self.buffer[...] = 0
        else:
            self.buffer = np.zeros(shape, np.complex64)

    def __call__(self) -> np.ndarray:
        """Transform :attr:`buffer`; returns the spectrum (the buffer is clobbered either way)."""
        if self._plan is None:
            return scipy.fft.fft(self.buffer, axis=-1, overwrite_x=True, workers=1)
        self._plan.execute()
        return self.buffer
