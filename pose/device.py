"""Where torch runs: ``--device auto|cpu|cuda`` and ``--threads`` (default: every core this process may use).

Plain functions; torch is imported inside them, so importing this module is light.
"""

from __future__ import annotations

import os

from .errors import ParameterError

__all__ = ["DEVICES", "available_cores", "resolve_device"]

#: The values of ``--device``.
DEVICES = ("auto", "cpu", "cuda")


def available_cores() -> int:
    """CPU cores this process may run on (its affinity mask where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - no affinity on this system
        return max(1, os.cpu_count() or 1)


def resolve_device(name: str | None) -> str:
    """``"cpu"`` or ``"cuda"``: ``auto`` (or None) picks a GPU when torch sees one; ``cuda`` without one is refused."""
    import torch

    name = "auto" if name is None else str(name)
    if name not in DEVICES:
        raise ParameterError(f"device = {name!r} is unknown; allowed: {DEVICES}")
    has_gpu = bool(torch.cuda.is_available())
    if name == "auto":
        return "cuda" if has_gpu else "cpu"
    if name == "cuda" and not has_gpu:
        raise ParameterError("--device cuda: torch sees no CUDA GPU here (torch "
                             f"{torch.__version__}); use --device cpu or auto")
    return name
