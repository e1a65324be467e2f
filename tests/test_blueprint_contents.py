"""Each command's recording opens with no empty view (issue 27, item 7): the blueprint written
beside it (and into it) holds only views that show some of its entities; drive has no keys, a
square sent to a robot shows its commands and its plan, localize its commands and wheel speeds,
eval's tab the smoother's errors when the run has a smoother."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from rollo.blueprints import rbl_file
from rollo.blueprints.pruned import selections, selects
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import DATASETS, invoke_rollo, run_rollo


def blueprint_views(rbl: Path) -> dict[str, list[str]]:
    """The views of the .rbl's blueprint: name → the entity rules its contents take."""
    reader = RrdReader(rbl)
    (store,) = reader.blueprints()
    names: dict[str, str] = {}
    origins: dict[str, str] = {}
    queries: dict[str, list[str]] = {}
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        entity = str(chunk.entity_path)
        if not entity.startswith("/view/"):
            continue
        view = entity.split("/")[2]
        columns = {f.name: batch.column(f.name).to_pylist()[-1] for f in batch.schema}
        if "ViewBlueprint:display_name" in columns:
            names[view] = columns["ViewBlueprint:display_name"][0]
            origins[view] = columns["ViewBlueprint:space_origin"][0]
        if "ViewContents:query" in columns:
            queries[view] = list(columns["ViewContents:query"])
    return {name: selections(origins[view], queries.get(view, ["+ $origin/**"])) for view, name in names.items()}


def _empty_views(run: Path, rbl: Path, *, more: Path | None = None) -> tuple[dict[str, list[str]], list[str]]:
    entities = set(read_recording(run).entity_paths())
    if more is not None:
        entities |= set(read_recording(more).entity_paths())
    views = blueprint_views(rbl)
    return views, [name for name, rules in views.items() if not any(selects(r, e) for r in rules for e in entities)]


@pytest.mark.slow
def test_the_simulator_s_square_and_its_eval_show_what_they_hold(tmp_path: Path) -> None:
    run = tmp_path / "sq.rrd"
    assert invoke_rollo(["square", "--order", "2", "-o", str(run)]).returncode == 0
    views, empty = _empty_views(run, run.with_suffix(".rbl"))
    assert not empty and {"Map (top-down)", "Commanded level (%)", "Innovation θ (°)", "Summary"} <= set(views)
    assert invoke_rollo(["eval", str(run)]).returncode == 0
    views, empty = _empty_views(run, tmp_path / "sq.eval.rbl", more=tmp_path / "sq.eval.rrd")
    assert not empty and "Estimate: APE position (mm)" in views
    assert "Smoothed: APE position (mm)" not in views  # no smoother in a square


@pytest.mark.slow
def test_a_square_sent_to_a_robot_shows_its_commands_and_its_plan(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as robot:  # the robot: a port that takes them
        robot.bind(("127.0.0.1", 0))
        port = robot.getsockname()[1]
        run = tmp_path / "robot.rrd"
        args = ["square", "--robot", f"127.0.0.1:{port}", "--forward-time", "0.2", "--turn-time", "0.2", "-o", str(run)]
        assert run_rollo(args).returncode == 0
    views, empty = _empty_views(run, run.with_suffix(".rbl"))
    assert not empty
    assert {"Map (top-down)", "Commanded level (%)", "Events"} <= set(views)  # the plan on the map
    assert not any("with ±2σ" in name or name.startswith("Innovation") for name in views)  # no filter without mocap
    assert "UMBmark return errors (mm)" not in views  # no truth: no summary plot


@pytest.mark.slow
@pytest.mark.parametrize("command", ["drive", "localize"])
def test_drive_and_localize_show_their_commands_and_no_keys(tmp_path: Path, command: str) -> None:
    run = tmp_path / f"{command}.rrd"
    assert run_rollo([command, "--duration", "1", "-o", str(run)]).returncode == 0
    views, empty = _empty_views(run, run.with_suffix(".rbl"))
    assert not empty and "Keys" not in views
    assert "Wheel speeds (rad/s, modelled)" in views and "x (m) with ±2σ" in views


def test_the_shipped_layouts_of_drive_and_localize_have_no_keys_view() -> None:
    """The .rbl a viewer gets for a recording without its own (a late web viewer, ``rollo view``
    on a file alone): drive and localize take no keys, teleop does."""
    assert "Keys" in blueprint_views(rbl_file(paths.APP_TELEOP))
    for application_id in (paths.APP_DRIVE, paths.APP_LOCALIZE):
        views = blueprint_views(rbl_file(application_id))
        assert "Keys" not in views and {"Commanded level (%)", "Wheel speeds (rad/s, modelled)"} <= set(views)


@pytest.mark.slow
@pytest.mark.skipif(not (DATASETS / "MRCLAM").is_dir(), reason=f"the MRCLAM dataset is not at {DATASETS}")
def test_a_smoothed_replay_s_eval_tab_plots_the_smoother(tmp_path: Path) -> None:
    run = tmp_path / "m.rrd"
    args = ["replay", str(DATASETS / "MRCLAM" / "MRCLAM_Dataset6"), "--format", "mrclam", "--smooth", "-o", str(run)]
    assert invoke_rollo(args).returncode == 0
    views, empty = _empty_views(run, run.with_suffix(".rbl"))
    assert not empty and "Commanded level (%)" not in views  # a replay has no commands
    assert invoke_rollo(["eval", str(run)]).returncode == 0
    views, empty = _empty_views(run, tmp_path / "m.eval.rbl", more=tmp_path / "m.eval.rrd")
    assert not empty and {"Smoothed: APE position (mm)", "Estimate: APE position (mm)"} <= set(views)
