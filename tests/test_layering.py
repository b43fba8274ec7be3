"""The import rules of ``docs/architecture.md``, checked on the source with :mod:`ast`.

1. No library module imports a command-line module. A command-line module is
   ``fmcw/cli/*``, any ``cli.py`` or ``*_cmd.py``, and ``__main__.py``; the
   command line may import every library, never the reverse.
2. No module imports a private (underscored) name, or from a private module,
   of another top-level package (``fmcw``, ``pose``, ``hw``, ``bench``,
   ``live``): what is shared across packages has a public name.
3. ``fmcw`` does not import torch, pyserial, aiohttp or dask at module level:
   ``import fmcw`` and the radar chain stay light, and those imports live
   inside the functions that need them.
4. The libraries point one way (:data:`MAY_IMPORT`): ``fmcw`` imports none of
   the other packages, ``pose`` and ``hw`` only ``fmcw``; and ``fmcw.dsp``
   touches no capture, chain, simulator, dataset or command line.
5. No import circle: the graph of every import between the toolkit's modules
   (at module level or inside a function, ``TYPE_CHECKING`` ones left out) has
   no cycle.
6. Inside a package, imports run down the layers of :data:`LAYERS` (a module
   imports from its own layer or lower ones); the command line of ``pose``,
   ``hw``, ``bench`` and ``live`` takes from ``fmcw.cli`` only the shared
   options (``fmcw.cli.options``), never another command module.

The checks read every module once (no imports, no side effects); each
violation is reported as ``path:line: what``. The last tests feed the
checker small sources with known violations, so that a checker that finds
nothing cannot pass silently.
"""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("fmcw", "pose", "hw", "bench", "live")
#: Imports that ``fmcw`` keeps out of module level (top-level module names).
HEAVY = ("torch", "serial", "aiohttp", "dask", "distributed", "rosbags", "rerun", "pyarrow")
#: The other packages that a package's library modules may import (its command line may import anything).
MAY_IMPORT = {"fmcw": (), "pose": ("fmcw",), "hw": ("fmcw",), "bench": ("fmcw", "pose", "hw", "live"),
              "live": ("fmcw", "pose", "hw")}
#: Parts of fmcw that fmcw.dsp, the numerical steps, never imports.
DSP_NEVER = ("capture", "chain", "simulate", "datasets", "cli", "reference", "plotting")
#: The layers of each package's library, lowest first: a module (or a package and everything below it, by the
#: longest name that matches) imports only from its own layer or lower ones. Command-line modules sit above all.
LAYERS = {
    "fmcw": (("fmcw.constants", "fmcw.errors", "fmcw.limits", "fmcw.untrusted", "fmcw.atomicio", "fmcw.skeleton"),
             ("fmcw", "fmcw.config", "fmcw.boards", "fmcw.provenance_record", "fmcw.pointcloud", "fmcw.provenance",
              "fmcw.datasets"),
             ("fmcw.dsp",),
             ("fmcw.capture", "fmcw.simulate", "fmcw.chain", "fmcw.reference", "fmcw.tracking"),
             ("fmcw.archive", "fmcw.plotting", "fmcw.export")),
    "pose": (("pose.errors", "pose.skeleton", "pose.arguments"),
             ("pose.nlp", "pose.data"),
             ("pose.encode", "pose.model"),
             ("pose", "pose.checkpoint"),
             ("pose.train", "pose.evaluate"),
             ("pose.compress", "pose.figures", "pose.people"),
             ("pose.inference",)),
    "hw": (("hw.uart", "hw.board", "hw.dca1000.protocol", "hw.tracker_tlv"),
           ("hw.dca1000.control", "hw.dca1000.receive"),
           ("hw.dca1000.recorder",),
           ("hw.dca1000", "hw.discover", "hw.emulator"),
           ("hw",)),
    "live": (("live.stages", "live.associate", "live.people"),
             ("live.sources", "live.record", "live.inference"),
             ("live.pipeline", "live.web"),
             ("live",)),
}


def module_name(path: Path) -> str:
    """``fmcw/dsp/cfar.py`` -> ``fmcw.dsp.cfar``; a package's ``__init__.py`` -> the package."""
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def is_cli(module: str) -> bool:
    """True for a command-line module: ``fmcw.cli`` and below, ``*.cli``, ``*_cmd``, ``__main__``."""
    parts = module.split(".")
    return (module == "fmcw.cli" or module.startswith("fmcw.cli.") or parts[-1] in ("cli", "__main__")
            or parts[-1].endswith("_cmd"))


def is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _resolve(module: str, is_package: bool, level: int, name: str | None) -> str:
    """The absolute module of ``from <level dots><name> import ...`` written in ``module``."""
    if level == 0:
        return name or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([name] if name else []))


def _module_level(tree: ast.Module):
    """The import statements that run when the module is imported (not inside a function)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node.test):
            todo.extend(node.orelse)
        elif isinstance(node, (ast.If, ast.Try, ast.With, ast.ClassDef, ast.For, ast.While)):
            for field in ("body", "orelse", "finalbody", "handlers"):
                for child in getattr(node, field, []):
                    todo.extend(child.body if isinstance(child, ast.ExceptHandler) else [child])


def _is_import_call(func) -> bool:
    """``importlib.import_module(...)``, ``import_module(...)`` or ``__import__(...)``."""
    name = func.attr if isinstance(func, ast.Attribute) else func.id if isinstance(func, ast.Name) else ""
    return name in ("import_module", "__import__")


def _is_type_checking(test) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def violations(source: str, module: str, is_package: bool = False, where: str = "?") -> list[str]:
    """Every breach of the three rules in one module's ``source``."""
    tree = ast.parse(source)
    top = module.split(".")[0]
    found = []
    imported = []  # (line, absolute module, imported name or None)
    bound = {}  # local name -> absolute dotted target, for attribute access `alias._name`
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and _is_import_call(node.func) and node.args
                and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            imported.append((node.lineno, node.args[0].value, None))  # importlib.import_module("pose.cli")
        if isinstance(node, ast.Import):
            for alias in node.names:
                imported.append((node.lineno, alias.name, None))
                if alias.asname:
                    bound[alias.asname] = alias.name
                else:
                    bound.setdefault(alias.name.split(".")[0], alias.name.split(".")[0])
        elif isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_package, node.level, node.module)
            for alias in node.names:
                imported.append((node.lineno, base, alias.name))
                bound[alias.asname or alias.name] = f"{base}.{alias.name}"
    for line, target, name in imported:
        full = f"{target}.{name}" if name and name != "*" else target
        target_top = target.split(".")[0]
        if target_top in PACKAGES and not is_cli(module):
            # `from fmcw import cli` names the CLI module through its parent
            if is_cli(target) or (name and is_cli(full)):
                found.append(f"{where}:{line}: library module {module} imports command-line module {full}")
        if target_top in PACKAGES and target_top != top and not is_cli(module) and top in MAY_IMPORT \
                and target_top not in MAY_IMPORT[top]:
            found.append(f"{where}:{line}: {module} imports {full}: {top} may import only {MAY_IMPORT[top]}")
        if module.startswith("fmcw.dsp") and target.startswith("fmcw.") and target.split(".")[1] in DSP_NEVER:
            found.append(f"{where}:{line}: {module} imports {full}: fmcw.dsp never imports fmcw.{target.split('.')[1]}")
        if target_top in PACKAGES and target_top != top:
            private = [p for p in full.split(".") if is_private(p)]
            if private:
                found.append(f"{where}:{line}: {module} imports private {full} of package {target_top}")
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and is_private(node.attr):
            chain = []
            value = node.value
            while isinstance(value, ast.Attribute):
                chain.append(value.attr)
                value = value.value
            if isinstance(value, ast.Name) and value.id in bound:
                target = ".".join([bound[value.id], *reversed(chain)])
                target_top = target.split(".")[0]
                if target_top in PACKAGES and target_top != top:
                    found.append(f"{where}:{node.lineno}: {module} uses private {target}.{node.attr} "
                                 f"of package {target_top}")
    if top == "fmcw":
        for node in _module_level(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if node.level == 0 else [])
            for name in names:
                if name.split(".")[0] in HEAVY:
                    found.append(f"{where}:{node.lineno}: {module} imports {name} at module level")
    return found


def _sources():
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield path


def import_graph(sources: dict) -> dict:
    """``{module: set of modules it imports}`` among the modules of ``sources``.

    ``sources`` maps a module name to ``(source text, is_package)``. Every import counts, at module level or
    inside a function (a function-level import is a deferred edge, still an edge), except under
    ``if TYPE_CHECKING:``; ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to
    ``pkg``. Importing a submodule also runs its parent packages, but those implicit edges are not drawn.
    """
    graph = {}
    for module, (source, is_package) in sources.items():
        tree = ast.parse(source)
        hidden = {id(n) for node in ast.walk(tree) if isinstance(node, ast.If) and _is_type_checking(node.test)
                  for n in ast.walk(node) if n is not node}
        edges = set()
        for node in ast.walk(tree):
            if id(node) in hidden:
                continue
            if isinstance(node, ast.Import):
                edges.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_package, node.level, node.module)
                for a in node.names:
                    edges.add(f"{base}.{a.name}" if f"{base}.{a.name}" in sources else base)
        graph[module] = {t for t in edges if t in sources and t != module}
    return graph


def circles(graph: dict) -> list:
    """The import circles of ``graph``: each strongly connected set of two or more modules, sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]  # Tarjan's algorithm, without recursion
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                part = []
                while True:
                    m = stack.pop()
                    on_stack.discard(m)
                    part.append(m)
                    if m == node:
                        break
                if len(part) > 1:
                    found.append(sorted(part))
    return sorted(found)


def layer_of(module: str):
    """``(layer index, the name that placed it)`` of a library module in :data:`LAYERS`, or None."""
    best = None
    for i, names in enumerate(LAYERS.get(module.split(".")[0], ())):
        for name in names:
            if (module == name or module.startswith(name + ".")) and (best is None or len(name) > len(best[1])):
                best = (i, name)
    return best


def layer_violations(graph: dict) -> list:
    """Imports that run up the layers of one package, and command modules that take another's."""
    found = []
    for module, targets in sorted(graph.items()):
        for target in sorted(targets):
            if is_cli(module):
                if (module.split(".")[0] != "fmcw" and target.startswith("fmcw.cli")
                        and target != "fmcw.cli.options"):
                    found.append(f"{module} imports {target}: from fmcw.cli, only fmcw.cli.options is shared")
                continue
            if target.split(".")[0] != module.split(".")[0]:
                continue
            a, b = layer_of(module), layer_of(target)
            if a is not None and b is not None and b[0] > a[0]:
                found.append(f"{module} (layer {a[0]}, {a[1]}) imports {target} from a higher layer ({b[0]}, {b[1]})")
    return found


@functools.lru_cache(maxsize=1)
def _real_graph() -> dict:
    return import_graph({module_name(p): (p.read_text(encoding="utf-8"), p.name == "__init__.py")
                         for p in _sources()})


def test_the_packages_are_there():
    found = {p.relative_to(ROOT).parts[0] for p in _sources()}
    assert found == set(PACKAGES)


@pytest.mark.parametrize("package", PACKAGES)
def test_import_rules(package):
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        rel = path.relative_to(ROOT)
        found += violations(path.read_text(encoding="utf-8"), module_name(path),
                            is_package=path.name == "__init__.py", where=str(rel))
    assert not found, "\n".join(found)


@pytest.mark.parametrize("source, module, what", [
    ("from fmcw.cli.capture_cmd import parse_frames\n", "pose.data", "imports command-line module"),
    ("from .cli import main\n", "fmcw.chain", "imports command-line module"),
    ("from fmcw import cli\n", "bench.chain", "imports command-line module"),
    ("import hw.cli\n", "live.sources", "imports command-line module"),
    ("import importlib\nimportlib.import_module('pose.cli')\n", "live.sources", "imports command-line module"),
    ("from pose.data import _LOADERS\n", "bench.pose", "imports private"),
    ("from pose.encode import ImageEncoder\n", "fmcw.plotting", "fmcw may import only ()"),
    ("import live.pipeline\n", "hw.emulator", "hw may import only ('fmcw',)"),
    ("from bench.pose import run\n", "live.inference", "live may import only ('fmcw', 'pose', 'hw')"),
    ("from ..capture import open_capture\n", "fmcw.dsp.cfar", "fmcw.dsp never imports fmcw.capture"),
    ("from fmcw.dsp._fft import LANES\n", "pose.encode", "imports private"),
    ("import pose.data.recorded as r\nr._read(1)\n", "live.sources", "uses private"),
    ("import torch\n", "fmcw.chain", "imports torch at module level"),
    ("try:\n    import serial\nexcept ImportError:\n    pass\n", "fmcw.capture", "imports serial at module level"),
    ("class A:\n    import dask.array as da\n", "fmcw.archive", "imports dask.array at module level"),
])
def test_the_checker_finds(source, module, what):
    found = violations(source, module, is_package=False)
    assert len(found) == 1 and what in found[0], found


@pytest.mark.parametrize("source, module", [
    ("from fmcw.cli.capture_cmd import parse_frames\n", "pose.cli"),  # the command line may import anything
    ("from ._fft import LANES\n", "fmcw.dsp.range_doppler"),  # inside a package
    ("from .capture_cmd import register\n", "fmcw.cli"),
    ("def f():\n    import torch\n", "fmcw.chain"),  # inside the function that needs it
    ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import torch\n", "fmcw.pointcloud"),
    ("import torch\n", "pose.model"),
    ("from pose.data import load_dataset\n", "bench.pose"),
    ("import hw.cli\n", "fmcw.cli.commands"),
    ("from ..boards import get_board\n", "fmcw.dsp.angle"),
    ("from fmcw.pointcloud import PointCloud\nPointCloud.__name__\n", "pose.encode"),
])
def test_the_checker_allows(source, module):
    assert violations(source, module, is_package=False) == []


def test_no_import_circle():
    found = circles(_real_graph())
    assert not found, "import circles: " + "; ".join(" <-> ".join(c) for c in found)


def test_imports_run_down_the_layers():
    graph = _real_graph()
    unplaced = [m for m in graph if m.split(".")[0] in LAYERS and not is_cli(m) and layer_of(m) is None]
    assert not unplaced, f"modules in no layer of LAYERS: {unplaced}"
    found = layer_violations(graph)
    assert not found, "\n".join(found)


def _graph(**modules):
    """A graph of small sources: keyword ``a__b`` is module ``a.b`` (``__init__``: a package)."""
    sources = {}
    for key, text in modules.items():
        name = key.replace("__init__", "").replace("__", ".").rstrip(".")
        sources[name] = (text, key.endswith("__init__"))
    return import_graph(sources)


def test_the_circle_checker_finds_a_small_circle():
    # two modules, one edge deferred into a function: still a circle
    g = _graph(p__a="from p.b import f\n", p__b="def g():\n    from .a import h\n")
    assert circles(g) == [["p.a", "p.b"]]
    # three modules around, beside one outside the circle; `from p import c` is an edge to the module p.c
    g = _graph(p__init__="", p__a="import p.b\n", p__b="from p import c\n", p__c="from .a import x\n",
               p__d="import p.a\n")
    assert circles(g) == [["p.a", "p.b", "p.c"]]


def test_the_circle_checker_allows_a_chain_and_type_checking_imports():
    g = _graph(p__a="import p.b\n", p__b="import p.c\n",
               p__c="from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from p.a import A\n")
    assert g == {"p.a": {"p.b"}, "p.b": {"p.c"}, "p.c": set()} and circles(g) == []


def test_the_layer_checker_finds_an_import_up_the_layers():
    g = _graph(fmcw__provenance="from .dsp.angle import f\n", fmcw__dsp__angle="from ..boards import g\n",
               fmcw__boards="", hw__cli="from fmcw.cli.config_cmd import require_ascii\n",
               fmcw__cli__config_cmd="", pose__cli="from fmcw.cli.options import add_limit_options\n",
               fmcw__cli__options="")
    found = layer_violations(g)
    assert len(found) == 2, found
    assert "fmcw.provenance (layer 1, fmcw.provenance) imports fmcw.dsp.angle from a higher layer" in found[0]
    assert "hw.cli imports fmcw.cli.config_cmd" in found[1]
