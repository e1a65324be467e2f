"""rollo: drive, localize and record Rollo, a small two-wheeled robot, with Rerun.

The library is pure domain code (protocol, kinematics, square-test plan, metrics) plus thin I/O
adapters (UDP link, simulator server, Rerun recorder). The click commands live in ``rollo.cli``.
"""

__version__ = "0.1.0"
