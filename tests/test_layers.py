"""The layers of docs/architecture.md, enforced: read every module's imports (module level and
inside functions, absolute and relative, and ``importlib``'s by name) and fail on one that
crosses a rule (issue 12, item 4; its holes closed in issue 24, item 7)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from fnmatch import fnmatch
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Pure modules: numbers in, numbers out. No sockets, threads, signals, processes, terminals,
#: Rerun or CLI; files only read, or written through :mod:`rollo.io.files` (the one door to the
#: file system's renames and syncs).
PURE = [
    "rollo.errors",
    "rollo.numerics",
    "rollo.numerics.*",
    "rollo.robot",
    "rollo.robot.command",
    "rollo.robot.driver",
    "rollo.robot.keymap",
    "rollo.robot.kinematics",
    "rollo.robot.model",
    "rollo.robot.protocol",
    "rollo.robot.square",
    "rollo.robot.steering",
    "rollo.io.clock",
    "rollo.io.tally",
    "rollo.io.tomlfile",
    "rollo.filter",
    "rollo.filter.*",
    "rollo.formats",
    "rollo.formats.*",
    "rollo.metrics",
    "rollo.metrics.*",
    "rollo.mocap",
    "rollo.mocap.natnet",
    "rollo.mocap.preprocess",
    "rollo.sim",
    "rollo.sim.robot",
    "rollo.publish.schema",
]
#: What a pure module may import of rollo's that is not pure itself.
PURE_MAY_ALSO_IMPORT = ["rollo.io.files"]
#: What a pure module must not import: I/O, concurrency, processes, native calls, the viewer's
#: SDK, a cluster, the CLI.
IMPURE_EXTERNAL = [
    "asyncio",
    "click",
    "concurrent",
    "ctypes",
    "distributed",
    "fcntl",
    "mmap",
    "multiprocessing",
    "os",
    "pyarrow",
    "rerun",
    "select",
    "selectors",
    "shutil",
    "signal",
    "socket",
    "sqlite3",
    "subprocess",
    "tempfile",
    "termios",
    "threading",
    "tty",
]
#: The record/ package is a sink: Rerun, the entity paths, and plain numeric helpers only.
RECORD_MAY_IMPORT = [
    "rollo.record",
    "rollo.record.*",
    "rollo.errors",
    "rollo.io.files",
    "rollo.numerics.angles",  # headings plotted unwrapped, read back wrapped
    "rollo.numerics.chi2",
    "rollo.numerics.covariance",
    "rollo.numerics.availability",
    "rollo.numerics.timeseries",
    "rollo.numerics.trajectory",
    "rollo.process",  # Rerun's reader runs in a forked child: a corrupt file must not end rollo
    "rollo.process.*",
]
#: The simulator is the robot's stand-in: the wire protocol, the robot's model and Motive's
#: NatNet on sockets, never the filter, the recording or the commands.
SIM_MAY_IMPORT = [
    "rollo.sim",
    "rollo.sim.*",
    "rollo.errors",
    "rollo.numerics.*",
    "rollo.robot.kinematics",
    "rollo.robot.model",
    "rollo.robot.protocol",
    "rollo.mocap.natnet",
    "rollo.io.clock",
    "rollo.io.link",
]
#: The NatNet client: sockets and the protocol's decoder, nothing of the filter or the recording.
MOCAP_CLIENT_MAY_IMPORT = ["rollo.mocap.natnet", "rollo.errors", "rollo.io.link", "rollo.numerics.*"]
#: The layouts: Rerun's blueprint API and the entity paths and styles they lay out, only.
BLUEPRINTS_MAY_IMPORT = [
    "rollo.blueprints",
    "rollo.blueprints.*",
    "rollo.record",
    "rollo.record.paths",
    "rollo.record.style",
]
BLUEPRINTS_EXTERNAL = {"rerun"}
#: The process machinery knows processes, not what they compute: no Rerun, no numbers.
PROCESS_MAY_IMPORT = ["rollo.process", "rollo.process.*", "rollo.errors", "rollo.io.files"]
PROCESS_NOT_EXTERNAL = {"rerun", "numpy", "pyarrow", "numba", "click"}
#: The command layer and the layouts: the library below never imports them.
TOP = ["rollo.cli", "rollo.cli.*", "rollo.blueprints", "rollo.blueprints.*", "rollo.__main__"]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] in ("cli", "blueprints"):  # installed as rollo.cli and rollo.blueprints
        parts = ["rollo", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _sources() -> Iterator[Path]:
    for folder in ("rollo", "cli", "blueprints"):
        yield from sorted((ROOT / folder).rglob("*.py"))


def imports_in(source: str, module: str, is_package: bool = False) -> set[str]:
    """Every module ``source`` (the text of ``module``) imports, anywhere in it: ``import a``,
    ``from a import b`` (a and a.b), relative imports resolved against the module's package, and
    ``importlib.import_module("a")`` / ``__import__("a")`` with a literal name."""
    package = module if is_package else module.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join([*anchor, *([base] if base else [])])
            if base:
                found.add(base)
            found |= {f"{base}.{alias.name}" if base else alias.name for alias in node.names}
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            called = node.func
            name = called.attr if isinstance(called, ast.Attribute) else getattr(called, "id", "")
            if name in ("import_module", "__import__") and isinstance(node.args[0].value, str):
                found.add(node.args[0].value)
    return found


MODULES = {
    module_name(path): imports_in(path.read_text(), module_name(path), path.name == "__init__.py")
    for path in _sources()
}
ROLLO_MODULES = set(MODULES)


def _matches(name: str, patterns: list[str]) -> bool:
    return any(fnmatch(name, pattern) for pattern in patterns)


def _rollo_imports(imports: set[str], module: str) -> set[str]:
    """The rollo modules among ``imports`` (a name imported from a module counts as the module)."""
    return {name for name in imports if name in ROLLO_MODULES and name != module}


def _external_roots(imports: set[str]) -> set[str]:
    return {name.split(".")[0] for name in imports if not name.startswith("rollo")}


@dataclass(frozen=True)
class Rule:
    """Modules matching ``applies_to`` import only rollo modules matching ``may_import`` (None:
    any), and none of the external packages ``not_external`` (or only ``only_external``)."""

    name: str
    applies_to: list[str]
    may_import: list[str] | None = None
    not_external: frozenset[str] = frozenset()
    only_external: frozenset[str] | None = None
    not_rollo: tuple[str, ...] = ()


RULES = [
    Rule("pure", PURE, PURE + PURE_MAY_ALSO_IMPORT, frozenset(IMPURE_EXTERNAL)),
    Rule("record is a sink", ["rollo.record", "rollo.record.*"], RECORD_MAY_IMPORT, frozenset({"click"})),
    Rule(
        "the simulator is the robot's stand-in",
        ["rollo.sim", "rollo.sim.*"],
        SIM_MAY_IMPORT,
        frozenset({"rerun", "click"}),
    ),
    Rule("the NatNet client", ["rollo.mocap.client"], MOCAP_CLIENT_MAY_IMPORT, frozenset({"rerun", "click"})),
    Rule(
        "blueprints lay out entity paths",
        ["rollo.blueprints", "rollo.blueprints.*"],
        BLUEPRINTS_MAY_IMPORT,
        only_external=frozenset(BLUEPRINTS_EXTERNAL | {"__future__", "pathlib"}),
    ),
    Rule(
        "the process machinery",
        ["rollo.process", "rollo.process.*"],
        PROCESS_MAY_IMPORT,
        frozenset(PROCESS_NOT_EXTERNAL),
    ),
    Rule("the library imports no command layer", ["rollo.*"], None, frozenset({"click"}), not_rollo=tuple(TOP)),
]


def violations(module: str, imports: set[str]) -> list[str]:
    """What of ``imports`` breaks a rule that applies to ``module`` (one line each)."""
    found = []
    for rule in RULES:
        if not _matches(module, rule.applies_to) or (rule.not_rollo and _matches(module, [*TOP, "rollo"])):
            continue
        external = _external_roots(imports)
        bad_external = sorted(external & rule.not_external)
        if rule.only_external is not None:
            bad_external += sorted(external - rule.only_external - _STDLIB_PLAIN)
        internal = _rollo_imports(imports, module)
        bad = sorted(n for n in internal if rule.may_import is not None and not _matches(n, rule.may_import))
        bad += sorted(n for n in internal if _matches(n, list(rule.not_rollo)))
        if bad_external or bad:
            found.append(f"{module} ({rule.name}) imports {bad_external + bad}")
    return found


#: Standard-library modules that hold no I/O, allowed where a rule lists what a module may import.
_STDLIB_PLAIN = {"collections", "dataclasses", "enum", "functools", "math", "typing", "__future__"}


def test_the_rules_see_every_module() -> None:
    # a rule that matches nothing, or a module list that is empty, would pass whatever changed
    assert len(MODULES) > 80
    for pattern in PURE + RECORD_MAY_IMPORT + SIM_MAY_IMPORT + MOCAP_CLIENT_MAY_IMPORT + PROCESS_MAY_IMPORT + TOP:
        assert any(fnmatch(module, pattern) for module in MODULES), pattern
    for rule in RULES:
        assert any(_matches(module, rule.applies_to) for module in MODULES), rule.name
    assert "socket" in MODULES["rollo.io.link"] and "rerun" in MODULES["rollo.record.sink"]


@pytest.mark.parametrize("module", sorted(MODULES))
def test_every_module_keeps_its_layer(module: str) -> None:
    assert violations(module, MODULES[module]) == []


#: Violations injected into real modules, each through one of the holes the old check had: a
#: relative import, importlib by name, an I/O module it did not list, and the rules of their own.
INJECTED = [
    ("rollo.filter.model", "from ..record import sink"),
    ("rollo.filter.model", "from . import params\nfrom ..run import replay"),
    ("rollo.metrics.pose_errors", "import importlib\nimportlib.import_module('rollo.record.sink')"),
    ("rollo.formats.tum", "def f():\n    __import__('rerun')"),
    ("rollo.filter.seed", "import os"),
    ("rollo.numerics.chi2", "import ctypes"),
    ("rollo.filter.batch", "from concurrent.futures import ThreadPoolExecutor"),
    ("rollo.formats.mrclam", "import mmap"),
    ("rollo.filter.fit", "from distributed import Client"),
    ("rollo.sim.server", "from rollo.filter.live import LiveLocalizer"),
    ("rollo.sim.natnet_server", "import rerun as rr"),
    ("rollo.mocap.client", "from rollo.record.sink import RecordingSink"),
    ("rollo.blueprints.views", "from rollo.run.recording import Recorder"),
    ("rollo.blueprints.square", "import socket"),
    ("rollo.process.pool", "import numpy as np"),
    ("rollo.process.child", "from rollo.record.reader import read_here"),
    ("rollo.run.replay", "from ..cli.main import cli"),
]


@pytest.mark.parametrize(("module", "injected"), INJECTED)
def test_an_injected_violation_is_caught(module: str, injected: str) -> None:
    path = ROOT / (module.replace("rollo.blueprints", "blueprints").replace(".", "/") + ".py")
    source = path.read_text() + "\n" + injected + "\n"
    assert violations(module, MODULES[module]) == []
    caught = violations(module, imports_in(source, module))
    assert caught, f"{injected!r} in {module} is not caught"
    print("caught:", "; ".join(caught))


def _package_of(module: str) -> str:
    """rollo.filter.batch → rollo.filter; rollo.errors → rollo.errors (a top-level module is its own)."""
    return ".".join(module.split(".")[:2])


def package_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for module, imports in MODULES.items():
        if module == "rollo":
            continue
        source = _package_of(module)
        graph.setdefault(source, set())
        for name in _rollo_imports(imports, module):
            target = _package_of(name)
            if target not in (source, "rollo"):
                graph[source].add(target)
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of the graph as a path (first node repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state and (cycle := visit(nxt)) is not None:
                return cycle
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (cycle := visit(node)) is not None:
            return cycle
    return None


def test_find_cycle_finds_one() -> None:
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def test_no_cycles_between_packages() -> None:
    cycle = find_cycle(package_graph())
    assert cycle is None, " → ".join(cycle or [])
