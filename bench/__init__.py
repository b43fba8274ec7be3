"""Latency and throughput benchmarks, run by ``fmcw bench NAME [--json]``.

Each benchmark is a module ``bench.<name>`` with ``add_arguments(parser)``
and ``run(args) -> dict``; the dict is what ``--json`` prints.
"""

__all__ = ["BENCHMARKS"]

#: Benchmark names, each a module of this package.
BENCHMARKS = ("chain", "simulate", "pose", "capture", "e2e", "archive", "track")
