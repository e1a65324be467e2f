"""rollo: drive, localize and record Rollo, a small two-wheeled robot, with Rerun.

Pure domain code (``robot``: protocol, wheel model, kinematics, driver core, square test;
``numerics``, with the one pose series ``numerics.trajectory.Trajectory``; ``filter``,
``metrics``, ``formats``), thin I/O around it (``io``, ``mocap.client``, ``sim.server``,
``record``; ``process`` for the process machinery), one run per command in ``rollo.run``, the
click commands in ``rollo.cli`` and the layouts in ``rollo.blueprints``. docs/architecture.md
draws the data flow and states the layer rules.
"""

__version__ = "0.1.0"
