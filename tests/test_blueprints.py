"""Blueprints: shipped .rbl files match their application ids; README lists every entity path."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from rerun.chunk import RrdReader

from rollo.blueprints import BLUEPRINTS, rbl_file, write_all
from rollo.record import paths
from tests.conftest import ROOT


def test_shipped_rbl_files_are_blueprints_of_their_application() -> None:
    for application_id in BLUEPRINTS:
        reader = RrdReader(rbl_file(application_id))
        assert [b.application_id for b in reader.blueprints()] == [application_id]
        assert reader.recordings() == []


_BOOKKEEPING = ("rerun.controls.RowId", "blueprint", "log_time", "ViewportBlueprint:root_container")


def _layout(path: Path) -> tuple[Any, ...]:
    """A .rbl's layout without its random ids: the panels, and the tree of containers and views
    from the root, each with its own settings and those of its sub-entities (overrides, axes)."""
    reader = RrdReader(path)
    (store,) = reader.blueprints()
    entities: dict[str, dict[str, Any]] = {}
    for chunk in reader.stream(store=store):
        for row in chunk.to_record_batch().to_pylist():
            fields = {k: v for k, v in row.items() if k not in _BOOKKEEPING}
            entities.setdefault(chunk.entity_path.lstrip("/"), {}).update(fields)
    contained = {child for fields in entities.values() for child in fields.get("ContainerBlueprint:contents") or []}

    def tree(entity: str) -> tuple[Any, ...]:
        own = {k: v for k, v in entities[entity].items() if k != "ContainerBlueprint:contents"}
        below = sorted((e[len(entity) :], repr(v)) for e, v in entities.items() if e.startswith(f"{entity}/"))
        children = [tree(child) for child in entities[entity].get("ContainerBlueprint:contents") or []]
        return entity.split("/", maxsplit=1)[0], repr(sorted(own.items())), below, children

    panels = sorted(
        (e, repr(sorted(v.items()))) for e, v in entities.items() if not e.startswith(("container/", "view/"))
    )
    roots = [tree(e) for e in entities if e.startswith("container/") and e not in contained]
    return tuple(panels), tuple(roots)


def test_the_shipped_rbl_files_are_what_the_code_makes(tmp_path: Path) -> None:
    """The .rbl files cannot drift from blueprints/*.py: ``python -m rollo.blueprints`` remakes them."""
    for made in write_all(tmp_path):
        assert _layout(made) == _layout(rbl_file(made.stem)), f"{made.name} is stale: run python -m rollo.blueprints"


def test_write_all(tmp_path: Path) -> None:
    written = write_all(tmp_path)
    assert sorted(p.name for p in written) == sorted(f"{a}.rbl" for a in BLUEPRINTS)
    assert all(p.stat().st_size > 0 for p in written)


def test_every_run_blueprint_takes_an_eval_tab(tmp_path: Path) -> None:
    from rollo.blueprints import blueprint_for
    from rollo.blueprints.eval import with_eval

    for application_id in BLUEPRINTS:
        combined = with_eval(blueprint_for(application_id))
        assert combined.root_container is not None
        run, series = combined.root_container.contents
        assert (run.name, series.name) == ("Run", "Eval") and combined.root_container.active_tab == 1
        target = tmp_path / f"{application_id}.eval.rbl"
        combined.save(application_id, str(target))
        assert [b.application_id for b in RrdReader(target).blueprints()] == [application_id]


def test_the_docs_list_every_entity_path_and_the_timeline() -> None:
    recordings = (ROOT / "docs" / "recordings.md").read_text()
    assert paths.markdown_table() in recordings  # python -m rollo.record.paths prints it
    assert f"`{paths.TIMELINE}`" in recordings
    assert paths.APP_SQUARE in recordings


def test_the_readme_is_short_and_its_links_resolve() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.encode()) <= 8 * 1024
    links = re.findall(r"\]\(((?:docs/)?[\w./-]+\.md)\)", readme)
    assert len(links) >= 7
    for link in links:
        assert (ROOT / link).is_file(), link
    for doc in (ROOT / "docs").glob("*.md"):
        for link in re.findall(r"\]\(([\w./-]+\.md)\)", doc.read_text()):
            assert (doc.parent / link).is_file(), (doc.name, link)


def test_the_readme_names_every_command() -> None:
    from rollo.cli.main import COMMANDS

    readme = (ROOT / "README.md").read_text()
    for name in COMMANDS:
        assert f"`rollo {name}`" in readme, name


def test_the_command_reference_lists_and_documents_every_command() -> None:
    """docs/commands.md: its command list is the CLI's (issue 26: it left out export), and each
    command has its section."""
    from rollo.cli.main import COMMANDS

    reference = (ROOT / "docs" / "commands.md").read_text()
    listed = reference.split("Commands: ", 1)[1].split("(`rollo COMMAND --help`", 1)[0]
    assert re.findall(r"`(\w+)`", listed) == list(COMMANDS)
    assert sorted(re.findall(r"^## `rollo (\w+)`", reference, re.MULTILINE)) == sorted(COMMANDS)


def test_readme_opens_with_the_two_commands() -> None:
    readme = (ROOT / "README.md").read_text()
    blocks = [b.split("```", 1)[0].strip() for b in readme.split("```sh")[1:3]]
    assert blocks[0].startswith("pip install . && rollo square")  # a normal install, as users do
    assert blocks[1] == "pip install -e '.[test]' && pytest"


def test_the_architecture_lists_every_module_and_only_modules_that_are() -> None:
    text = (ROOT / "docs" / "architecture.md").read_text()
    layout = text.split("## Layout", 1)[1].split("```", 2)[1]
    listed = set(re.findall(r"\b(\w+\.py)\b", layout))
    files = {
        path.name
        for folder in ("rollo", "cli", "blueprints")
        for path in (ROOT / folder).rglob("*.py")
        if path.name not in ("__init__.py", "__main__.py") and folder == "rollo"
    }
    assert files - listed == set(), "modules the architecture does not list"
    assert {name for name in listed if not any((ROOT / "rollo").rglob(name))} == set(), "listed, not there"
