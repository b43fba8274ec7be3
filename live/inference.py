"""The inference backends of ``fmcw live``: those of :mod:`pose.inference`, and the choice read from a bench result.

The backends (:data:`BACKENDS`, :func:`build_backend`, :class:`RollingWindow`,
:func:`compare_backends`, :func:`choose_backend`) live in
:mod:`pose.inference` and are named here for the live code;
:func:`backend_from_bench` reads the backend that ``fmcw bench e2e --json``
chose (``fmcw live --backend-from``).
"""

from __future__ import annotations

from fmcw.errors import ParameterError
from pose.inference import (
    BACKENDS,
    TEMPORAL_BACKENDS,
    RollingWindow,
    backends_for,
    build_backend,
    choose_backend,
    compare_backends,
)

__all__ = ["BACKENDS", "TEMPORAL_BACKENDS", "RollingWindow", "backends_for", "build_backend", "compare_backends",
           "choose_backend", "backend_from_bench"]


def backend_from_bench(path) -> str:
    """The ``backend`` that ``fmcw bench e2e --json`` chose (its output file)."""
    import json

    try:
        with open(path) as f:
            name = json.load(f).get("backend")
    except (OSError, ValueError, AttributeError) as exc:
        raise ParameterError(f"--backend-from {path}: not a `fmcw bench e2e --json` result ({exc})") from exc
    if name not in BACKENDS:
        raise ParameterError(f"--backend-from {path}: backend {name!r} is not one of {BACKENDS}")
    return name
