"""Every subcommand of ``fmcw``, in one table.

Each entry is ``(parent, register)``: ``register(subparsers)`` adds its
parsers to the subcommands of the command ``parent`` (``()`` for the top
level, ``("capture",)`` for ``fmcw capture``) and sets ``func`` on each leaf
to a handler ``handler(args) -> int``. The order of the table is the order
of ``fmcw --help``. A new command is one import and one line here.

Why a table of imported functions, and not entry points in
``pyproject.toml``: entry points are read from the installed metadata, so a
checkout run through ``PYTHONPATH`` (every worktree and CI job here) or an
editable install made before a command was added would not see it; and a
reader has to know the plugin machinery to find where ``fmcw capture
record`` comes from. Here the imports say it, a missing or broken module
fails at import with its own traceback (never a silently absent command),
and the layering test (``tests/test_layering.py``) sees every edge. The
packages of the toolkit are one distribution, so there is nothing to plug in
from outside.

The command line sits above the libraries: this module may import the
command modules of every package, and no library module imports it.
:func:`fmcw.cli.build_parser` imports this module when it builds the parser,
so that a command module (``bench.cli``, ``hw.cli``) may import
``fmcw.cli.options`` without a cycle.
"""

from __future__ import annotations

from bench.cli import register as register_bench
from hw.cli import add_record_parser as register_capture_record
from hw.cli import register as register_hw
from live.cli import register as register_live
from pose.cli import register as register_pose

from .archive_cmd import register as register_archive
from .capture_cmd import register as register_capture
from .config_cmd import register as register_config
from .data_cmd import register as register_data
from .export_cmd import register as register_export
from .process_cmd import register as register_process
from .simulate_cmd import register as register_simulate
from .track_cmd import register as register_track

__all__ = ["COMMANDS"]

#: ``(parent command path, register function)`` in help order.
COMMANDS = (
    ((), register_config),  # fmcw config show | write
    ((), register_data),  # fmcw data list | path | fetch | verify
    ((), register_capture),  # fmcw capture info | export
    (("capture",), register_capture_record),  # fmcw capture record (hw: the DCA1000EVM)
    ((), register_simulate),  # fmcw simulate
    ((), register_process),  # fmcw process, fmcw plot
    ((), register_track),  # fmcw track
    ((), register_archive),  # fmcw archive process | compress (Dask or serial)
    ((), register_export),  # fmcw export (ROS 2 bags, Rerun recordings)
    ((), register_bench),  # fmcw bench NAME
    ((), register_pose),  # fmcw pose train | evaluate | compress | predict
    ((), register_hw),  # fmcw board ..., fmcw emulate ...
    ((), register_live),  # fmcw live
)
