"""One module per command's run, mirroring ``rollo/cli/``: what happens between the parsed
options and the exit code.

``square``, ``sim``, ``teleop``, ``drive``, ``localize`` (the live runs), ``replay``, ``eval``,
``check`` and ``calibrate`` (the offline ones). Shared by the live runs: ``target`` (the robot
end of a run: a real robot or the simulator, with its mocap and live filter), ``driving`` (the
driver loop in this process or in a ``rollo drive``, the command port) and ``recording`` (opening
a run's recording). A run holds no click; it prints only through the :data:`Report` callback it
is given, and takes its blueprint from the command.
"""

from __future__ import annotations

from collections.abc import Callable

#: Where a run tells the user what happens: one line per call (the CLI writes them to stderr).
Report = Callable[[str], None]

__all__ = ["Report"]
