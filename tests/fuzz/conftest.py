"""Harness of the fuzz suite: hostile inputs run in a child process under limits.

Every case runs in a fresh Python process with its address space capped
(``RLIMIT_AS``, :data:`MEMORY_LIMIT_BYTES`) and a wall-clock timeout, so that an
input that would allocate without bound or hang fails the test instead of the
machine. A case passes when the child ends in a clean refusal (an
:class:`fmcw.errors.FmcwError`, or exit 2 with one line on stderr for the
command line) or in a bounded correct answer; a traceback, a ``MemoryError``,
a signal or a timeout fails it.

Cases are drawn from a fixed seed (:data:`FUZZ_SEED`, or ``FMCW_FUZZ_SEED`` in
the environment) and their number per area is small (``FMCW_FUZZ_CASES``), so
the suite stays within CI's time; raise both to fuzz harder locally.

Fixtures
--------
fuzz_rng
    ``numpy.random.Generator`` seeded for the test.
fuzz_cases
    Number of random cases an area draws per run.
run_python(code, timeout_s=60, memory_bytes=MEMORY_LIMIT_BYTES) -> Completed
    Runs ``code`` in a child interpreter under the limits.
run_cli(args, timeout_s=60, memory_bytes=..., stdin=None) -> Completed
    Runs ``python -m fmcw ARGS`` under the limits.
assert_refused(completed)
    The command exited 2 with a one-line message and no traceback.
spawn_python(code) -> subprocess.Popen
    Starts ``code`` in a child interpreter under the limits without waiting
    (stdin, stdout and stderr are pipes); the child is killed at teardown.
run_cli_cases(cases, per_case_s=30, timeout_s=300) -> list of CliCase
    Runs many ``fmcw`` command lines in one child under the limits (one
    import of the toolkit), each bounded by its own alarm, and returns what
    each did; :func:`assert_case_refused` checks one.
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import zlib
from dataclasses import dataclass

import numpy as np
import pytest

#: Address-space limit of every fuzz child process (torch and numba fit in it).
MEMORY_LIMIT_BYTES = 2 << 30
#: Default seed of the random cases; ``FMCW_FUZZ_SEED`` overrides it.
FUZZ_SEED = 20261217
#: Default number of random cases per area; ``FMCW_FUZZ_CASES`` overrides it.
FUZZ_CASES = 12


@dataclass(frozen=True)
class Completed:
    """What a child process did: exit status, output, and whether it timed out."""

    returncode: int
    stdout: str
    stderr: str
    timed_out: bool

    def describe(self) -> str:
        state = "timed out" if self.timed_out else f"exit {self.returncode}"
        return f"{state}\n--- stdout ---\n{self.stdout[-2000:]}\n--- stderr ---\n{self.stderr[-4000:]}"


def _limit(memory_bytes):
    def apply():
        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

    return apply


def _run(cmd, timeout_s, memory_bytes, stdin=None, cwd=None, env=None) -> Completed:
    child_env = dict(os.environ if env is None else env)
    child_env.setdefault("MPLBACKEND", "Agg")
    try:
        proc = subprocess.run(
            cmd,
            input=stdin,
            capture_output=True,
            timeout=timeout_s,
            preexec_fn=_limit(memory_bytes),
            cwd=cwd,
            env=child_env,
        )
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"").decode("utf-8", "replace")
        err = (exc.stderr or b"").decode("utf-8", "replace")
        return Completed(-1, out, err, True)
    return Completed(
        proc.returncode, proc.stdout.decode("utf-8", "replace"), proc.stderr.decode("utf-8", "replace"), False
    )


@pytest.fixture
def run_python():
    def run(code, timeout_s=60, memory_bytes=MEMORY_LIMIT_BYTES, cwd=None, env=None):
        return _run([sys.executable, "-c", code], timeout_s, memory_bytes, cwd=cwd, env=env)

    return run


@pytest.fixture
def run_cli():
    def run(args, timeout_s=60, memory_bytes=MEMORY_LIMIT_BYTES, stdin=None, cwd=None, env=None):
        return _run([sys.executable, "-m", "fmcw", *map(str, args)], timeout_s, memory_bytes, stdin, cwd, env)

    return run


def _assert_refused(completed: Completed):
    assert not completed.timed_out, completed.describe()
    assert completed.returncode == 2, completed.describe()
    assert "Traceback" not in completed.stderr, completed.describe()
    lines = [line for line in completed.stderr.splitlines() if line.strip()]
    assert lines and lines[-1].startswith("fmcw"), completed.describe()


@pytest.fixture
def assert_refused():
    return _assert_refused


@pytest.fixture
def fuzz_rng(request):
    seed = int(os.environ.get("FMCW_FUZZ_SEED", FUZZ_SEED))
    # One stream per test, stable across runs and independent of test order.
    return np.random.default_rng([seed, zlib.crc32(request.node.nodeid.encode())])


@pytest.fixture
def fuzz_cases():
    return int(os.environ.get("FMCW_FUZZ_CASES", FUZZ_CASES))


@dataclass(frozen=True)
class CliCase:
    """What one command line of :func:`run_cli_cases` did."""

    argv: tuple
    returncode: int | None  # None: it ran past its alarm
    stdout: str
    stderr: str
    seconds: float

    def describe(self) -> str:
        return f"fmcw {' '.join(self.argv)}: exit {self.returncode} in {self.seconds:.1f} s\n{self.stderr[-2000:]}"


_CASES_CHILD = r"""
import contextlib, io, json, signal, sys, time
from fmcw.cli import main

class Overdue(BaseException):
    pass

def overdue(signum, frame):
    raise Overdue()

signal.signal(signal.SIGALRM, overdue)
cases, per_case_s = json.load(sys.stdin)
for argv in cases:
    out, err = io.StringIO(), io.StringIO()
    t0 = time.process_time(), time.perf_counter()
    signal.alarm(per_case_s)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as exc:  # argparse
                code = exc.code if isinstance(exc.code, int) else 2
        signal.alarm(0)
    except Overdue:
        code = None
    except BaseException as exc:  # a crash that escaped main: reported, not hidden
        signal.alarm(0)
        code = 99
        err.write(f"ESCAPED {type(exc).__name__}: {str(exc)[:300]}")
    print(json.dumps({"argv": argv, "rc": code, "stdout": out.getvalue()[-4000:], "stderr": err.getvalue()[-4000:],
                      "seconds": time.perf_counter() - t0[1]}), flush=True)
"""


@pytest.fixture
def run_cli_cases():
    def run(cases, per_case_s=30, timeout_s=300, memory_bytes=MEMORY_LIMIT_BYTES, cwd=None, env=None):
        cases = [[str(a) for a in argv] for argv in cases]
        done = _run([sys.executable, "-c", _CASES_CHILD], timeout_s, memory_bytes,
                    json.dumps([cases, int(per_case_s)]).encode(), cwd, env)
        results = [json.loads(line) for line in done.stdout.splitlines() if line.startswith("{")]
        assert len(results) == len(cases), done.describe()
        return [CliCase(tuple(r["argv"]), r["rc"], r["stdout"], r["stderr"], r["seconds"]) for r in results]

    return run


def _assert_case_refused(case: CliCase, *, leaks=()):
    """One command line of :func:`run_cli_cases` exited 2 with one ``fmcw`` line, no traceback, nothing leaked."""
    assert case.returncode == 2, case.describe()
    lines = [line for line in case.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("fmcw: error: "), case.describe()
    assert "Traceback" not in case.stderr and "MemoryError" not in case.stderr, case.describe()
    assert len(lines[0]) < 1000, case.describe()
    for secret in leaks:
        assert secret not in case.stderr and secret not in case.stdout, (secret, case.describe())


@pytest.fixture
def assert_case_refused():
    return _assert_case_refused


@pytest.fixture
def spawn_python():
    children = []

    def spawn(code, memory_bytes=MEMORY_LIMIT_BYTES, env=None):
        child_env = dict(os.environ if env is None else env)
        child_env.setdefault("MPLBACKEND", "Agg")
        proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, preexec_fn=_limit(memory_bytes), env=child_env)
        children.append(proc)
        return proc

    yield spawn
    for proc in children:
        if proc.poll() is None:
            proc.kill()
        proc.wait(10)
