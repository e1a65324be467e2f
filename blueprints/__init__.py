"""Rerun blueprints, one per kind of recording, and the .rbl files made from them.

``python -m rollo.blueprints`` rewrites the .rbl files in this folder from the code.
"""

from __future__ import annotations

from pathlib import Path

import rerun.blueprint as rrb

from rollo.blueprints.eval import with_eval
from rollo.blueprints.filter import filter_blueprint
from rollo.blueprints.follow import follow_blueprint
from rollo.blueprints.pruned import blueprint_with_data
from rollo.blueprints.square import square_blueprint
from rollo.blueprints.teleop import commanded_blueprint, teleop_blueprint
from rollo.blueprints.views import Focus
from rollo.record import paths

#: Application id → blueprint factory. A .rbl applies only to recordings of its application id.
BLUEPRINTS = {
    paths.APP_SQUARE: square_blueprint,
    paths.APP_SIM: square_blueprint,
    paths.APP_TELEOP: teleop_blueprint,
    paths.APP_DRIVE: commanded_blueprint,
    paths.APP_REPLAY: filter_blueprint,
    paths.APP_LOCALIZE: commanded_blueprint,  # it drives too: its commands, wheel speeds, emergency stops
    paths.APP_FOLLOW: follow_blueprint,
}

RBL_DIR = Path(__file__).parent


def blueprint_for(
    application_id: str, focus: Focus | None = None, drawn: frozenset[str] | None = None
) -> rrb.Blueprint:
    """The blueprint of a kind of recording (KeyError if the id is not rollo's); ``focus``
    (centre x, centre y, extent, metres) frames the top-down map on the run's data; ``drawn``
    (the entities the recording holds) leaves out the views that would be empty."""
    return blueprint_with_data(BLUEPRINTS[application_id](focus), drawn)


def eval_blueprint_for(
    application_id: str, focus: Focus | None = None, drawn: frozenset[str] | None = None
) -> rrb.Blueprint | None:
    """The layout of ``rollo eval``'s series: the run's, with an eval tab (None for a recording
    that is not rollo's); ``drawn`` as for :func:`blueprint_for`."""
    if application_id not in BLUEPRINTS:
        return None
    return blueprint_with_data(with_eval(BLUEPRINTS[application_id](focus), focus), drawn)


def rbl_file(application_id: str) -> Path:
    """The shipped .rbl of an application id."""
    return RBL_DIR / f"{application_id}.rbl"


def write_all(folder: Path = RBL_DIR) -> list[Path]:
    """Write one .rbl per application id into ``folder``."""
    written = []
    for application_id, factory in BLUEPRINTS.items():
        target = folder / f"{application_id}.rbl"
        factory().save(application_id, str(target))
        written.append(target)
    return written


__all__ = [
    "BLUEPRINTS",
    "blueprint_for",
    "commanded_blueprint",
    "eval_blueprint_for",
    "filter_blueprint",
    "follow_blueprint",
    "rbl_file",
    "square_blueprint",
    "teleop_blueprint",
    "write_all",
]
