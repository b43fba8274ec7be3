"""The ``fmcw`` command table (:mod:`fmcw.cli.commands`): one place, and a missing module is an error."""

import subprocess
import sys

from fmcw.cli import build_parser, iter_commands
from fmcw.cli.commands import COMMANDS


def test_a_missing_command_module_is_an_error_not_a_missing_command():
    # Python's way of making `import live.cli` fail as an uninstalled module does
    code = ("import sys; sys.modules['live.cli'] = None\n"
            "from fmcw.cli import main\n"
            "try:\n    main(['config', 'show'])\n"
            "except ImportError as exc:\n    print('refused:', exc)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "refused:" in out.stdout and "live.cli" in out.stdout


def test_capture_record_is_added_under_capture():
    parents = [parent for parent, _ in COMMANDS]
    assert parents.index(("capture",)) > 0 and all(p in ((), ("capture",)) for p in parents)
    leaves = [path for path, _ in iter_commands(build_parser())]
    assert [p for p in leaves if p[0] == "capture"] == [("capture", "info"), ("capture", "export"),
                                                        ("capture", "compress"), ("capture", "record")]


def test_no_command_module_is_loaded_by_importlib_strings():
    import inspect

    import fmcw.cli

    source = inspect.getsource(fmcw.cli) + inspect.getsource(sys.modules["fmcw.cli.capture_cmd"])
    assert "import_module" not in source and "ModuleNotFoundError" not in source
