"""The layers of docs/architecture.md, enforced: read every module's imports (module level and
inside functions) and fail on one that crosses a rule (issue 12, item 4)."""

from __future__ import annotations

import ast
from collections.abc import Iterator
from fnmatch import fnmatch
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Pure modules: numbers in, numbers out. No sockets, threads, signals, terminals, Rerun or CLI.
PURE = [
    "rollo.numerics.angles",
    "rollo.numerics.chi2",
    "rollo.io.clock",
    "rollo.robot.command",
    "rollo.numerics.covariance",
    "rollo.robot.driver",
    "rollo.errors",
    "rollo.io.files",
    "rollo.robot.keymap",
    "rollo.robot.protocol",
    "rollo.robot.model",
    "rollo.robot.square",
    "rollo.robot.steering",
    "rollo.io.tally",
    "rollo.numerics.timeseries",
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
    "rollo.robot.kinematics",
    "rollo.sim.robot",
]
#: What a pure module must not import: I/O, concurrency, the viewer's SDK, the CLI.
IMPURE_EXTERNAL = [
    "asyncio",
    "click",
    "multiprocessing",
    "pyarrow",
    "rerun",
    "select",
    "selectors",
    "signal",
    "socket",
    "subprocess",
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
    "rollo.numerics.chi2",
    "rollo.numerics.covariance",
    "rollo.numerics.timeseries",
    "rollo.process",  # Rerun's reader runs in a forked child: a corrupt file must not end rollo
]
#: The command layer and the layouts: the library below never imports them.
TOP = ["rollo.cli", "rollo.cli.*", "rollo.blueprints", "rollo.blueprints.*", "rollo.__main__"]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] in ("cli", "blueprints"):  # installed as rollo.cli and rollo.blueprints
        parts = ["rollo", *parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _sources() -> Iterator[Path]:
    for folder in ("rollo", "cli", "blueprints"):
        yield from sorted((ROOT / folder).rglob("*.py"))


def imports_of(path: Path) -> set[str]:
    """Every module ``path`` imports, anywhere in it (``from a import b`` gives a and a.b)."""
    tree = ast.parse(path.read_text(), str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module)
            found |= {f"{node.module}.{alias.name}" for alias in node.names}
    return found


MODULES = {_module_name(path): imports_of(path) for path in _sources()}
ROLLO_MODULES = set(MODULES)


def _matches(name: str, patterns: list[str]) -> bool:
    return any(fnmatch(name, pattern) for pattern in patterns)


def _rollo_imports(module: str) -> set[str]:
    """The rollo modules ``module`` imports (a name imported from a module counts as the module)."""
    return {name for name in MODULES[module] if name in ROLLO_MODULES and name != module}


def _external_roots(module: str) -> set[str]:
    return {name.split(".")[0] for name in MODULES[module] if not name.startswith("rollo")}


def test_the_rules_see_every_module() -> None:
    # a rule that matches nothing, or a module list that is empty, would pass whatever changed
    assert len(MODULES) > 80
    for pattern in PURE + RECORD_MAY_IMPORT + TOP:
        assert any(fnmatch(module, pattern) for module in MODULES), pattern
    assert "socket" in MODULES["rollo.io.link"] and "rerun" in MODULES["rollo.record.sink"]


@pytest.mark.parametrize("module", sorted(m for m in MODULES if _matches(m, PURE)))
def test_pure_modules_do_no_io(module: str) -> None:
    bad_external = sorted(_external_roots(module) & set(IMPURE_EXTERNAL))
    assert not bad_external, f"{module} imports {bad_external}"
    bad_internal = sorted(name for name in _rollo_imports(module) if not _matches(name, PURE))
    assert not bad_internal, f"{module} (pure) imports {bad_internal}, which are not"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if fnmatch(m, "rollo.record*")))
def test_record_is_a_sink(module: str) -> None:
    bad = sorted(name for name in _rollo_imports(module) if not _matches(name, RECORD_MAY_IMPORT))
    assert not bad, f"{module} imports {bad}: record/ takes arrays and knows only Rerun and the entity paths"


@pytest.mark.parametrize("module", sorted(m for m in MODULES if not _matches(m, [*TOP, "rollo"])))
def test_the_library_imports_no_command_layer(module: str) -> None:
    bad = sorted(name for name in _rollo_imports(module) if _matches(name, TOP))
    assert not bad, f"{module} imports {bad}: the command hands the library what it chose"
    assert "click" not in _external_roots(module), f"{module} imports click"


def _package_of(module: str) -> str:
    """rollo.filter.batch → rollo.filter; rollo.io.link → rollo.io.link (a top-level module is its own)."""
    return ".".join(module.split(".")[:2])


def package_graph() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for module in MODULES:
        if module == "rollo":
            continue
        source = _package_of(module)
        graph.setdefault(source, set())
        for name in _rollo_imports(module):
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
