"""Opening a run's recording: where it goes, its blueprint, the viewer."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from rollo.blueprints import blueprint_for
from rollo.record.recorder import Recorder


@dataclass(frozen=True, slots=True)
class ViewerOptions:
    spawn: bool = False
    connect_url: str | None = None


def open_recorder(output: Path, application_id: str, viewer: ViewerOptions) -> Recorder:
    """The recording of a run, with its kind's blueprint and the viewer options."""
    return Recorder(
        output,
        application_id,
        blueprint_for(application_id),
        spawn_viewer=viewer.spawn,
        connect_url=viewer.connect_url,
    )
