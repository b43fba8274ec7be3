"""Command-line options, and the progress bar, shared by several commands.

:func:`add_limit_options` gives a command the options that raise the limits of
:mod:`fmcw.limits`; :func:`limits_from_args` turns them back into a
:class:`~fmcw.limits.Limits`. :func:`fmcw.cli.main` applies them around every
command, so a command only adds the options of the limits its readers check.
:func:`progress_bar` is the bar of the commands that walk over frames.
"""

from __future__ import annotations

import contextlib
import os
import sys

from ..limits import DEFAULT_LIMITS, MIB, Limits

__all__ = ["require_ascii", "compile_notice", "COMPILE_ESTIMATE", "add_limit_options", "add_cfg_override_option",
           "add_overwrite_option", "limits_from_args", "progress_bar", "LIMIT_OPTION_NAMES", "PROFILE_LIMITS",
           "CAPTURE_LIMITS"]

#: Limits field -> (option, dest, scale from the option's unit to the field's, help).
_SPECS = {
    "max_frame_bytes": ("--max-frame-mb", "max_frame_mb", MIB, "largest raw frame a profile may declare, MiB"),
    "max_loss_bytes": ("--max-loss", "max_loss_mb", MIB, "most bytes of a capture that may be lost (zero-filled), MiB"),
    "max_points": ("--max-points", "max_points", 1, "most points a point file may hold"),
    "max_frames": ("--max-frames", "max_frames", 1, "most frames a point file or capture may hold"),
    "max_array_bytes": ("--max-array-mb", "max_array_mb", MIB, "largest array read from a file, MiB"),
    "max_profile_bytes": ("--max-profile-kb", "max_profile_kb", 1024, "largest chirp profile text, KiB"),
    "max_model_parameters": ("--max-model-params", "max_model_params", 1, "largest network a checkpoint may ask for"),
}
LIMIT_OPTION_NAMES = tuple(_SPECS)
#: The limits of a command that reads a chirp profile.
PROFILE_LIMITS = ("max_profile_bytes",)
#: The limits of a command that reads a capture (and its profile).
CAPTURE_LIMITS = ("max_frame_bytes", "max_loss_bytes", "max_frames", "max_profile_bytes")


def add_limit_options(parser, names=LIMIT_OPTION_NAMES):
    """Add the options raising the limits ``names`` (fields of :class:`Limits`) to ``parser``."""
    group = parser.add_argument_group("limits on untrusted input")
    for name in names:
        option, dest, scale, text = _SPECS[name]
        default = getattr(DEFAULT_LIMITS, name) / scale
        kind = float if scale != 1 else int
        shown = f"{default:g}" if scale != 1 else f"{int(default)}"
        group.add_argument(option, dest=dest, type=kind, default=None, metavar="N",
                           help=f"{text} (default {shown})")
    return group


def limits_from_args(args) -> Limits:
    """The :class:`Limits` that ``args`` ask for: defaults, raised where an option was given."""
    changes = {}
    for name, (_option, dest, scale, _text) in _SPECS.items():
        value = getattr(args, dest, None)
        if value is not None:
            changes[name] = int(value * scale)
    return DEFAULT_LIMITS.replace(**changes)


def add_cfg_override_option(parser):
    """``--cfg-overrides-sidecar``: decode a capture with a ``--cfg`` that its own profile contradicts."""
    parser.add_argument("--cfg-overrides-sidecar", action="store_true",
                        help="use --cfg even where the capture's sidecar names another profile (without it the "
                             "command refuses: decoding with another profile gives wrong numbers)")


def add_overwrite_option(parser, option: str = "-o"):
    """``--overwrite``: write into an output folder that holds files already (see
    :func:`fmcw.atomicio.check_output_folder`)."""
    parser.add_argument("--overwrite", action="store_true",
                        help=f"write into the {option} folder even when it holds files already (files of the same "
                             "names are replaced); without it such a folder is refused")


#: How long numba takes to compile the kernels of a first command: with an empty NUMBA_CACHE_DIR, on a busy
#: 2-core machine, ``fmcw simulate`` took 9 s and then ``fmcw process`` 24 s (1.8 s once cached); the issue
#: that asked for this line measured about 50 s for a first ``fmcw process``.
COMPILE_ESTIMATE = "up to a minute on two cores"


def _is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def _kernel_cache() -> str:
    where = os.environ.get("NUMBA_CACHE_DIR")
    return where if where else "the __pycache__ folders of the installed package"


@contextlib.contextmanager
def compile_notice(stream=None):
    """Say once, when numba starts compiling a kernel, that it does (and only once per install).

    The kernels are compiled on first use and cached (``@njit(cache=True)``):
    the first command after an install waits for the compiler, silently
    otherwise. numba's ``numba:compile`` event fires only when a kernel is
    not in the cache, so the line appears on the first run, never on the
    runs that load the kernels (and again only after the sources change).
    Like the progress bars, it is for a person at a terminal: when stderr
    is not one (a pipe, a log) the output stays as it is.
    """
    from numba.core import event

    out = sys.stderr if stream is None else stream

    class _Once(event.Listener):
        said = False

        def on_start(self, ev):
            if not self.said and _is_terminal(out):
                self.said = True
                print(f"fmcw: compiling the radar kernels, once per install ({COMPILE_ESTIMATE}; later runs "
                      f"load them from {_kernel_cache()})", file=out, flush=True)

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", _Once()):
        yield


def progress_bar(total, unit, quiet):
    """A tqdm bar on stderr, hidden when ``quiet`` or when stderr is not a terminal."""
    from tqdm import tqdm

    return tqdm(total=total, unit=unit, file=sys.stderr, disable=True if quiet else None, leave=False)


def require_ascii(cfg) -> None:
    """Refuse a profile with a non-ASCII token: TI's mmWave CLI reads ASCII only.

    Raises
    ------
    ConfigError
        Naming the file, the line, the command and the token.
    """
    from ..errors import ConfigError

    for command in cfg.commands:
        line = command.to_line()
        if not line.isascii():
            bad = next(t for t in line.split() if not t.isascii())
            raise ConfigError(f"token {bad!r} is not ASCII; TI's mmWave CLI reads ASCII only",
                              source=cfg.source, line=command.line, command=command.name)
