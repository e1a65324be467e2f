"""Entity paths, timelines and application ids: defined once, used by the recorder, the
blueprints, the checks and the README (``rollo paths`` prints this table).
"""

from __future__ import annotations

#: The one timeline: a timestamp, seconds since the epoch (wall clock, or the virtual clock
#: of a simulated run, which starts at the wall-clock time the run began).
TIMELINE = "time"

#: Application ids, one per kind of recording. A blueprint (.rbl) applies only to its own.
APP_SQUARE = "rollo_square"
APP_SIM = "rollo_sim"

WORLD = "world"
TRUTH_POSE = "world/truth/pose"
TRUTH_TRAJECTORY = "world/truth/trajectory"
TRUTH_WHOLE_RUN = "world/truth/whole_run"
MOCAP_POSE = "world/mocap/pose"
MOCAP_TRAIL = "world/mocap/trail"

DATAGRAM = "robot/datagram"

PLOTS = "plots"
COMMAND_PCT = "plots/command_pct"
COMMAND_LEFT_PCT = "plots/command_pct/left"
COMMAND_RIGHT_PCT = "plots/command_pct/right"
WHEEL_SPEED = "plots/wheel_speed_rad_s"
WHEEL_SPEED_LEFT = "plots/wheel_speed_rad_s/left"
WHEEL_SPEED_RIGHT = "plots/wheel_speed_rad_s/right"
HEADING = "plots/heading_rad"
HEADING_TRUTH = "plots/heading_rad/truth"
HEADING_MOCAP = "plots/heading_rad/mocap"

EVENTS = "events"
SUMMARY = "summary"
SUMMARY_SQUARES = "summary/squares"
SUMMARY_CENTROIDS = "summary/centroids"

#: (path, archetype or fields, what it holds) for the README and ``rollo paths``.
ENTITY_TABLE: tuple[tuple[str, str, str], ...] = (
    (TRUTH_POSE, "Arrows2D", "simulator's true pose, heading arrow (120 Hz)"),
    (TRUTH_TRAJECTORY, "LineStrips2D", "true trajectory so far"),
    (MOCAP_POSE, "Points2D", "mocap samples (valid ones; position only)"),
    (MOCAP_TRAIL, "LineStrips2D", "mocap trail so far"),
    (DATAGRAM, "AnyValues hex, mode, left_pct, right_pct", "every datagram sent (one row each)"),
    (COMMAND_LEFT_PCT, "Scalars (step lines)", "commanded left wheel level (%) at each datagram"),
    (COMMAND_RIGHT_PCT, "Scalars (step lines)", "commanded right wheel level (%) at each datagram"),
    (WHEEL_SPEED_LEFT, "Scalars (step lines)", "modelled left wheel speed (rad/s) at each datagram"),
    (WHEEL_SPEED_RIGHT, "Scalars (step lines)", "modelled right wheel speed (rad/s) at each datagram"),
    (HEADING_TRUTH, "Scalars", "true heading (rad, wrapped to (−π, π])"),
    (HEADING_MOCAP, "Scalars", "mocap heading (rad)"),
    (EVENTS, "TextLog", "phases (leg k of square n, turn-around, stop), interruptions"),
    (SUMMARY, "TextDocument, static", "UMBmark summary as printed"),
    (SUMMARY_SQUARES, "AnyValues, static: square, direction, error_x_m, error_y_m, heading_error_rad", "per square"),
    (
        SUMMARY_CENTROIDS,
        "AnyValues, static: direction, x_m, y_m, radius_m, e_max_syst_m",
        "per direction; e_max_syst_m NaN with one direction",
    ),
)
