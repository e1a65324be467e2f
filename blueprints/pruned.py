"""A blueprint without the views a recording has no data for: no empty pane (issue 27, item 7).

A view shows what its contents select: ``+ PATH/**`` (the default ``$origin/**``) every entity
at or below PATH, ``+ PATH`` that entity. A view none of whose selections holds a drawn entity
is left out, and so is a container left with nothing in it.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import rerun.blueprint as rrb

Part = rrb.Container | rrb.View


def selections(origin: str, rules: Iterable[object]) -> list[str]:
    """The entity paths (``PATH`` or ``PATH/**``) that content rules (``+ $origin/**``, one or
    more a line; ``-`` rules left out) of a view at ``origin`` include."""
    out = []
    for rule in rules:
        for text in str(rule).splitlines():
            line = text.strip()
            if line.startswith("-") or not line:
                continue
            out.append(line.removeprefix("+ ").replace("$origin", origin).strip().lstrip("/"))
    return out


def _selections(view: rrb.View) -> list[str]:
    contents = view.contents
    given: Iterable[object] = contents or ["$origin/**"]  # type: ignore[assignment]
    return selections(str(view.origin), [contents] if isinstance(contents, str) else list(given))


def selects(selection: str, entity: str) -> bool:
    """Whether a view's content rule (``PATH/**`` or ``PATH``) takes ``entity``."""
    if selection.endswith("/**"):
        root = selection[:-3]
        return entity == root or entity.startswith(root + "/")
    return entity == selection


def has_data(view: rrb.View, drawn: Iterable[str]) -> bool:
    """Whether any of ``drawn`` (entity paths) is in the view."""
    selections = _selections(view)
    return any(selects(s, entity) for entity in drawn for s in selections)


def _shares(shares: Sequence[float] | None, kept: Sequence[int]) -> list[float] | None:
    if shares is None:
        return None
    values = list(shares)
    return [values[k] for k in kept] if len(values) > max(kept, default=-1) else None


def pruned(part: Part, drawn: frozenset[str]) -> Part | None:
    """``part`` without the views that would show nothing (None: nothing left)."""
    if isinstance(part, rrb.View):
        return part if has_data(part, drawn) else None
    children = [pruned(child, drawn) for child in part.contents]
    kept = [k for k, child in enumerate(children) if child is not None]
    if not kept:
        return None
    parts = [children[k] for k in kept]
    name = part.name
    if isinstance(part, rrb.Tabs):
        active = part.active_tab
        index = kept.index(active) if isinstance(active, int) and active in kept else 0
        return rrb.Tabs(*parts, active_tab=index, name=name)  # type: ignore[arg-type]
    if isinstance(part, rrb.Horizontal):
        return rrb.Horizontal(*parts, column_shares=_shares(part.column_shares, kept), name=name)  # type: ignore[arg-type]
    if isinstance(part, rrb.Vertical):
        return rrb.Vertical(*parts, row_shares=_shares(part.row_shares, kept), name=name)  # type: ignore[arg-type]
    return rrb.Grid(*parts, name=name)  # type: ignore[arg-type]


def blueprint_with_data(blueprint: rrb.Blueprint, drawn: frozenset[str] | None) -> rrb.Blueprint:
    """``blueprint`` with only the views that show some of ``drawn``, its panels as they were
    (``drawn`` None: not known yet, at a recording's opening: every view)."""
    if drawn is None:
        return blueprint
    root = blueprint.root_container
    kept = None if root is None else pruned(root, drawn)
    parts: list[rrb.BlueprintPart] = [] if kept is None else [kept]
    parts += [p for p in (blueprint.blueprint_panel, blueprint.time_panel, blueprint.selection_panel) if p is not None]
    return rrb.Blueprint(*parts)


__all__ = ["blueprint_with_data", "has_data", "pruned", "selections", "selects"]
