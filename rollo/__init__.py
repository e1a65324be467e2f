"""rollo: drive, localize and record Rollo, a small two-wheeled robot, with Rerun.

Pure domain code (protocol, wheel model, driver core, square test, ``filter``, ``metrics``,
``formats``), thin I/O around it (``link``, ``mocap.client``, ``sim.server``, ``record``), one
run per command in ``rollo.run``, the click commands in ``rollo.cli`` and the layouts in
``rollo.blueprints``. docs/architecture.md draws the data flow and states the layer rules.
"""

__version__ = "0.1.0"
