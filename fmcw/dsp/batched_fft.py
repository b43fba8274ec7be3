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

``FFTW_MEASURE`` times candidate algorithms and keeps the fastest, so two
processes planning the same transform may pick different ones, whose
float32 results differ in the last bit: the same capture would give points
that differ by a rounding step from one run to the next. With
``wisdom_path`` the plan is made once per machine and reused: the planner's
wisdom is read from that file before planning and written back (atomically)
when planning added to it, so every later process executes the same
algorithm and gives identical numbers (the chain keeps it in the download
cache, :func:`fmcw.chain.fftw_wisdom_path`). Two processes planning for the
first time at once may still choose differently; the file then holds one
of their choices for every process after them. A plan measured while the
machine was busy may not be the fastest: delete the file to measure again.
"""

from __future__ import annotations

import numpy as np
import scipy.fft

from ..atomicio import atomic_output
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
    wisdom_path : path-like, optional
        FFTW only: the planner's wisdom file, read before planning and
        rewritten when the plan added to it (see the module's text); None:
        planned afresh by every process. An unreadable or unwritable file
        only costs the planning time.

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

    def __init__(self, shape, backend: str = "auto", *, wisdom_path=None):
        shape = tuple(int(n) for n in shape)
        if not shape or min(shape) < 1:
            raise ParameterError(f"FFT buffer shape {shape} must have at least one axis, all of length >= 1")
        self.backend = resolve_fft_backend(backend)
        self._plan = None
        if self.backend == "fftw":
            import pyfftw

            self.buffer = pyfftw.empty_aligned(shape, dtype=np.complex64)
            known = _import_wisdom(wisdom_path) if wisdom_path is not None else None
            # planning with FFTW_MEASURE overwrites the buffer: done here, before any data is written
            self._plan = pyfftw.FFTW(self.buffer, self.buffer, axes=(-1,), direction="FFTW_FORWARD",
                                     flags=("FFTW_MEASURE",), threads=1)
            self.buffer[...] = 0
            if wisdom_path is not None:
                _export_wisdom(wisdom_path, known)
        else:
            self.buffer = np.zeros(shape, np.complex64)

    def __call__(self) -> np.ndarray:
        """Transform :attr:`buffer`; returns the spectrum (the buffer is clobbered either way)."""
        if self._plan is None:
            return scipy.fft.fft(self.buffer, axis=-1, overwrite_x=True, workers=1)
        self._plan.execute()
        return self.buffer


#: Precisions of FFTW's wisdom, in the order of ``pyfftw.export_wisdom()``.
_WISDOM_KEYS = ("double", "single", "long_double")
#: Largest wisdom file read (a few plans take a few KiB).
_WISDOM_MAX_BYTES = 1 << 20


def _import_wisdom(path):
    """Load the wisdom file into FFTW's planner; returns what the planner knew after it.

    The file is JSON text, FFTW's own wisdom strings by precision; an absent,
    oversized or malformed one is ignored (the transform is planned afresh
    and a good file written afterwards).
    """
    import json

    import pyfftw

    from ..errors import FmcwError
    from ..untrusted import read_bounded

    try:
        doc = json.loads(read_bounded(path, max_bytes=_WISDOM_MAX_BYTES, what="FFTW wisdom"))
        wisdom = tuple(doc[k].encode("ascii") for k in _WISDOM_KEYS)
        pyfftw.import_wisdom(wisdom)
    except (FmcwError, ValueError, KeyError, TypeError, AttributeError, UnicodeError):
        pass
    return pyfftw.export_wisdom()


def _export_wisdom(path, known) -> None:
    """Write the planner's wisdom to ``path`` when planning added to what was loaded (errors ignored)."""
    import json
    from pathlib import Path

    import pyfftw

    from ..errors import FmcwError

    wisdom = pyfftw.export_wisdom()
    if wisdom == known:
        return
    text = json.dumps({k: w.decode("ascii") for k, w in zip(_WISDOM_KEYS, wisdom)})
    try:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        with atomic_output(path, "w", what="FFTW wisdom", encoding="ascii") as f:
            f.write(text)
    except (OSError, FmcwError):
        pass
