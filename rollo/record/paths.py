"""Entity paths, timelines and application ids: defined once, used by the recorder, the
blueprints, the checks and docs/recordings.md (``python -m rollo.record.paths`` prints its table).
"""

from __future__ import annotations

#: The timeline every row is on: seconds from the run's start (what the viewer shows).
RUN_TIMELINE = "run_time"
#: A timeline of stamps (s since the epoch), as older rollo recordings had on every row beside
#: the run timeline, and other writers' recordings have: read, never written.
TIMELINE = "time"

#: Application ids, one per kind of recording. A blueprint (.rbl) applies only to its own.
APP_SQUARE = "rollo_square"
APP_SIM = "rollo_sim"
APP_TELEOP = "rollo_teleop"
APP_DRIVE = "rollo_drive"
APP_REPLAY = "rollo_replay"
APP_LOCALIZE = "rollo_localize"
APP_FOLLOW = "rollo_follow"

WORLD = "world"
#: The truth's every row: its position (Points3D) and its heading (Scalars, rad, unwrapped: the
#: heading plot's line), one row a sample
TRUTH_POSE = "world/truth/pose"
#: The truth's heading arrow, thinned (a glyph: the rows are TRUTH_POSE's)
TRUTH_ARROW = "world/truth/arrow"
TRUTH_TRAJECTORY = "world/truth/trajectory"
#: The mocap's samples, as the truth's: position and heading in one row
MOCAP_POSE = "world/mocap/pose"
MOCAP_TRAIL = "world/mocap/trail"

ESTIMATE = "world/estimate"
ESTIMATE_POSE = "world/estimate/pose"
ESTIMATE_ELLIPSE = "world/estimate/ellipse"
ESTIMATE_TRAIL = "world/estimate/trail"
DEAD_RECKONING_POSE = "world/dead_reckoning/pose"
DEAD_RECKONING_TRAIL = "world/dead_reckoning/trail"
MEASUREMENT = "world/measurement"
MEASUREMENT_REJECTED = "world/rejected"
LOGGED_POSE = "world/logged/pose"
LOGGED_TRAIL = "world/logged/trail"
#: What happened where: outages, the mocap's return, resets, emergency stops (labelled points)
MAP_MARKERS = "world/markers"
#: Where the mocap went out (the filter's timeout in a gap) and where it came back: dots
OUTAGE_BEGAN = "world/outage/began"
OUTAGE_ENDED = "world/outage/ended"
#: A square's legs (numbered at their middle) and each square's end point, drawn at the end
SQUARE_MARKS = "world/square_marks"
#: A square's plan: where its commands take the robot in the model (static, drawn from the start);
#: a follow's path
PLAN = "world/plan"
#: ``rollo follow``: the estimate's signed distance from the path's leg (what the follower
#: steers on, mm, + left) at each decision, and the truth's distance from the path (mm)
FOLLOW_PLOT = "plots/follow"
FOLLOW_CROSS_TRACK = "plots/follow/cross_track_mm"
FOLLOW_TRUTH_DISTANCE = "plots/follow/truth_distance_mm"
#: The RTS smoother's trajectory (rollo replay --smooth): its own entities beside the filter's
SMOOTHED_POSE = "world/smoothed/pose"
SMOOTHED_ELLIPSE = "world/smoothed/ellipse"
SMOOTHED_TRAIL = "world/smoothed/trail"
SMOOTHED_COVARIANCE = "filter/smoothed_covariance"


def smoothed_entity(axis: str) -> str:
    """``plots/smoothed/<axis>``: per row the smoothed state and its +2σ and −2σ."""
    return f"plots/smoothed/{axis}"


#: The map's legend: a labelled dot per source drawn, above the top-left of the data
MAP_LEGEND = "world/legend"
#: The map's scale: a labelled bar (1, 2 or 5 × 10ⁿ m) at the bottom left of the framed data
MAP_SCALE = "world/scale"
#: Map entities drawn from the start to the cursor (trails, markers, rejections), not latest-at
MAP_HISTORY = (
    TRUTH_TRAJECTORY,
    MOCAP_TRAIL,
    ESTIMATE_TRAIL,
    SMOOTHED_TRAIL,
    DEAD_RECKONING_TRAIL,
    LOGGED_TRAIL,
    MEASUREMENT_REJECTED,
    MAP_MARKERS,
    SQUARE_MARKS,
    OUTAGE_BEGAN,
    OUTAGE_ENDED,
)

DATAGRAM = "robot/datagram"
COMMAND = "robot/command"
KEY = "teleop/key"

PLOTS = "plots"
COMMAND_PCT = "plots/command_pct"
COMMAND_LEFT_PCT = "plots/command_pct/left"
COMMAND_RIGHT_PCT = "plots/command_pct/right"
WHEEL_SPEED = "plots/wheel_speed_rad_s"
#: Both wheels' speeds, one row per sample: (left, right) rad/s
WHEEL_SPEEDS = "plots/wheel_speed_rad_s/left_right"
#: The poses whose headings the heading plot draws (each its pose entity's Scalars)
HEADING_SERIES = (TRUTH_POSE, MOCAP_POSE)
TWIST = "plots/twist"
TWIST_LINEAR = "plots/twist/linear"
TWIST_ANGULAR = "plots/twist/angular"
EMERGENCY = "plots/emergency"

STATE = "plots/state"
INNOVATION = "plots/innovation"
#: NIS on a log scale (Rerun's axes are linear): log₁₀ of the values and of the bounds
NIS_LOG10_PLOT = "plots/nis_log10"
#: The NIS of each update: (log₁₀ NIS, NIS) a row; the plot draws the first (NaN where NIS ≤ 0,
#: which has no log), readers take the second (:meth:`rollo.record.reader.Recording.nis`)
NIS_VALUE = "plots/nis_log10/nis"
NIS_LOWER_LOG10 = "plots/nis_log10/chi2_lower_2.5pct"
NIS_UPPER_LOG10 = "plots/nis_log10/chi2_upper_97.5pct"
REJECTED_NIS_LOG10 = "plots/nis_log10/rejected"
NIS_LOG10_SERIES = (NIS_VALUE, NIS_LOWER_LOG10, NIS_UPPER_LOG10)
#: The events strip under the plots: when the mocap was there, rejections, resets
MARKERS = "plots/markers"
MOCAP_AVAILABLE = "plots/markers/mocap_available"
REJECTED_MARKER = "plots/markers/rejected"
RESET_MARKER = "plots/markers/reset"
STATE_AXES = ("x_m", "y_m", "theta_rad")
#: The state axis that is an angle: plotted unwrapped, read back wrapped.
HEADING_AXIS = "theta_rad"


#: The values of a state entity's rows, in order: one series each in its plot.
STATE_PARTS = ("estimate", "plus_2sigma", "minus_2sigma")


def state_entity(axis: str) -> str:
    """``plots/state/<axis>``: per row the estimate and its +2σ and −2σ band (NaN past the data)."""
    return f"{STATE}/{axis}"


def state_series(axis: str, part: str) -> str:
    """``plots/state/<axis>/<part>``: a series of its own beside the state (``logged``)."""
    return f"{STATE}/{axis}/{part}"


#: The innovation, one entity per unit: x and y (mm) two values a row, θ (°) one
INNOVATION_XY = "plots/innovation/xy_mm"
INNOVATION_THETA = "plots/innovation/theta_deg"


#: the estimate's full covariance (x, y, θ; upper triangle) per row: what NEES needs
ESTIMATE_COVARIANCE = "filter/covariance"
COVARIANCE_FIELDS = ("xx", "xy", "xt", "yy", "yt", "tt")

#: what ``rollo eval`` writes beside a run (same application and recording id)
EVAL = "eval"
EVAL_SUBJECTS = ("estimate", "dead_reckoning")


#: eval's series over time: APE position (mm) and heading (°), the first RPE's position (mm)
EVAL_METRICS = ("ape_mm", "ape_heading_deg", "rpe_mm")
#: eval's error plots: estimate − truth in x, y (mm) and θ (°)
EVAL_ERROR_AXES = ("x_mm", "y_mm", "theta_deg")


def eval_series(metric: str, subject: str) -> str:
    """``eval/<metric>/<subject>``: metric one of :data:`EVAL_METRICS`."""
    return f"{EVAL}/{metric}/{subject}"


def eval_error(axis: str) -> str:
    """``eval/error/<axis>`` (axis one of :data:`EVAL_ERROR_AXES`): per row estimate − truth and
    the ±2σ the filter claimed."""
    return f"{EVAL}/error/{axis}"


EVAL_NEES_LOG10 = "eval/nees_log10"
EVAL_DRIFT = "eval/outage_drift"
#: their names are the bars' legend: the unit (mm) is in the view's title
EVAL_DRIFT_MEAN = "eval/outage_drift/mean"
EVAL_DRIFT_MAX = "eval/outage_drift/largest"
#: the map of the aligned trajectories against the truth, static
EVAL_MAP = "eval/map"
EVAL_MAP_TRUTH = "eval/map/truth"

EVENTS = "events"
#: The recording property (``__properties/rollo``) that states the settings a run was made with:
#: the simulator's mocap rate, the driver's tick rate, the filter's timeout; check expects by it.
SETTINGS_PROPERTY = "rollo"
#: The setting that holds run time 0 as a stamp (s since the epoch): a row's stamp is it plus
#: the row's run time (:mod:`rollo.record.timeline`).
RUN_ORIGIN_SETTING = "run_origin_s"
SUMMARY = "summary"
SUMMARY_SQUARES = "summary/squares"
SUMMARY_CENTROIDS = "summary/centroids"
#: The UMBmark plot (Borenstein & Feng): each square's return error and the centroids, in mm
UMBMARK = "umbmark"
UMBMARK_ERRORS = "umbmark/errors"
UMBMARK_CENTROIDS = "umbmark/centroids"
UMBMARK_E_MAX = "umbmark/e_max"
UMBMARK_AXES = "umbmark/axes"
UMBMARK_TICKS = "umbmark/ticks"
UMBMARK_TICK_LABELS = "umbmark/tick_labels"
UMBMARK_RADII = "umbmark/radii"

SQUARE, SIM, TELEOP, DRIVE, REPLAY = "square", "sim", "teleop", "drive", "replay"
LOCALIZE, FOLLOW = "localize", "follow"
_ALL = (SQUARE, SIM, TELEOP, DRIVE, FOLLOW)
_SIMULATED = _ALL  # truth and mocap: whenever the simulator runs
_LIVE = (TELEOP, DRIVE)
_FILTERED = (SQUARE, TELEOP, DRIVE, FOLLOW, REPLAY)  # live runs: when the simulator gives mocap
REPLAY_WITH_TRUTH = "replay with a truth"  # of a simulator recording or MRCLAM
_SIMULATED_OR_REPLAYED = (*_SIMULATED, REPLAY_WITH_TRUTH)

#: (path, archetype or fields, what it holds, kinds of recording that hold it) for docs/recordings.md,
#: the checks and the tests. Truth and mocap appear only when the simulator runs.
ENTITY_TABLE: tuple[tuple[str, str, str, tuple[str, ...]], ...] = (
    (
        TRUTH_POSE,
        "Points3D (z = 0) + Scalars",
        "true pose, every row: the simulator's (120 Hz), or a replay's truth (simulator, Vicon); its heading"
        " in the same row as Scalars (rad, unwrapped: a turn is drawn as it is), the heading plot's line",
        _SIMULATED_OR_REPLAYED,
    ),
    (
        TRUTH_ARROW,
        "Arrows3D (z = 0)",
        "true heading arrow, at most every 0.1 s (a glyph; the rows are world/truth/pose's)",
        _SIMULATED_OR_REPLAYED,
    ),
    (
        TRUTH_TRAJECTORY,
        "LineStrips3D, a segment per row",
        "true trajectory: one segment per 0.2 s, shown from the start to the cursor",
        _SIMULATED_OR_REPLAYED,
    ),
    (
        MOCAP_POSE,
        "Points3D + Scalars",
        "mocap samples (tracked ones), position and heading (rad, unwrapped) a row; a replay's: the filter's"
        " measurements",
        _SIMULATED_OR_REPLAYED,
    ),
    (MOCAP_TRAIL, "LineStrips3D, a segment per row", "mocap trail, as the truth's", _SIMULATED_OR_REPLAYED),
    (
        ESTIMATE_POSE,
        "Arrows3D",
        "filter estimate's heading arrow, at most every 0.1 s (every row is in plots/state)",
        _FILTERED,
    ),
    (ESTIMATE_ELLIPSE, "LineStrips3D", "k-sigma position covariance ellipse (default k = 2) per update", _FILTERED),
    (ESTIMATE_TRAIL, "LineStrips3D, a segment per row", "estimated trajectory, as the truth's", _FILTERED),
    (DEAD_RECKONING_POSE, "Points3D", "dead-reckoning pose (same control, no correction)", _FILTERED),
    (
        DEAD_RECKONING_TRAIL,
        "LineStrips3D, a segment per row",
        "dead-reckoning trajectory, as the truth's",
        _FILTERED,
    ),
    (
        MEASUREMENT,
        "Points3D",
        "measurement used at each update (a replay's are its mocap, world/mocap/pose, drawn over the last second)",
        (SQUARE, TELEOP, DRIVE),
    ),
    (MEASUREMENT_REJECTED, "Points3D, red", "measurements the χ² gate rejected (ordered timing), when any", ()),
    (LOGGED_POSE, "Points3D", "the original's logged estimate (rollo-ekf-run input)", (REPLAY,)),
    (LOGGED_TRAIL, "LineStrips3D, a segment per row", "the original's logged estimate's trail", (REPLAY,)),
    (
        SQUARE_MARKS,
        "Points3D, labelled",
        "each leg's number at its middle (first square of each direction), each square's end point",
        (SQUARE,),
    ),
    (
        f"{OUTAGE_BEGAN}, {OUTAGE_ENDED}",
        "Points3D",
        "where each mocap outage began (the filter's timeout) and where the mocap came back",
        (),
    ),
    (SMOOTHED_POSE, "Arrows3D", "the RTS smoother's pose (replay --smooth), at most every 0.1 s", ()),
    (SMOOTHED_ELLIPSE, "LineStrips3D", "the smoothed k-sigma position ellipse, at most every 0.25 s", ()),
    (SMOOTHED_TRAIL, "LineStrips3D, a segment per row", "the smoothed trajectory, as the truth's", ()),
    (
        "plots/smoothed/<x_m|y_m|theta_rad>",
        "Scalars, 3 per row: smoothed, +2σ, −2σ",
        "each smoothed state with its band, every filter row",
        (),
    ),
    (SMOOTHED_COVARIANCE, "Scalars, 6 per row", "the smoothed covariance, as filter/covariance", ()),
    (MAP_LEGEND, "Points3D, static, labelled", "the map's legend: a dot in each source's colour", _FILTERED),
    (MAP_SCALE, "LineStrips3D, static, labelled", "the map's scale bar: 1, 2 or 5 × 10ⁿ m, labelled", _FILTERED),
    (
        MAP_MARKERS,
        "Points3D, labelled",
        "where the estimate re-started, where an emergency stop held",
        (),
    ),
    (
        "plots/state/<x_m|y_m|theta_rad>",
        "Scalars, 3 per row: estimate, +2σ, −2σ",
        "each state with its ±2σ band (NaN past an offline run's last measurement; θ's capped at ±π;"
        " θ unwrapped: a turn through ±π drawn as it is)",
        _FILTERED,
    ),
    ("plots/state/<x_m|y_m|theta_rad>/logged", "Scalars", "replaying an EKF run: the logged estimate", (REPLAY,)),
    (INNOVATION_XY, "Scalars, 2 per row: x, y", "innovation z − x̂⁻ per update (mm)", _FILTERED),
    (INNOVATION_THETA, "Scalars", "innovation of the heading per update (°)", _FILTERED),
    (
        ESTIMATE_COVARIANCE,
        "Scalars, 6 per row: xx, xy, xt, yy, yt, tt",
        "the estimate's covariance (m², m·rad, rad²), upper triangle, per row",
        _FILTERED,
    ),
    (
        NIS_VALUE,
        "Scalars (log₁₀ NIS, NIS)",
        "normalised innovation squared (3 DOF) of each update and its log₁₀, the plot's line (Rerun's axes are"
        " linear; NaN where the NIS is 0)",
        _FILTERED,
    ),
    (
        f"{NIS_LOG10_PLOT}/<chi2_lower_2.5pct|chi2_upper_97.5pct|rejected>",
        "Scalars",
        "log₁₀ of the χ²(3) 2.5 % and 97.5 % bounds, and of each rejected measurement's NIS",
        _FILTERED,
    ),
    (
        MOCAP_AVAILABLE,
        "Scalars, steps",
        "1 while measurements come, 0 from the filter's timeout in a gap until the next",
        _FILTERED,
    ),
    (f"{REJECTED_MARKER}, {RESET_MARKER}", "Scalars, points", "a point at each gate rejection, each re-start", ()),
    (DATAGRAM, "AnyValues hex, mode, left_pct, right_pct", "one row per datagram sent (received, for sim)", _ALL),
    (COMMAND, "AnyValues linear, angular, source", "every velocity command the driver took", _LIVE),
    (KEY, "TextLog + AnyValues key, speed, turn", "every key and the speed/turn it gave", (TELEOP,)),
    (COMMAND_LEFT_PCT, "Scalars, steps", "commanded left wheel level (%) at each datagram", _ALL),
    (COMMAND_RIGHT_PCT, "Scalars, steps", "commanded right wheel level (%) at each datagram", _ALL),
    (
        WHEEL_SPEEDS,
        "Scalars (left, right), steps",
        "modelled wheel speeds (rad/s), both in one row: per datagram; driver: per tick; replay: the filter's odometry",
        (*_ALL, REPLAY),
    ),
    (TWIST_LINEAR, "Scalars, steps", "commanded linear velocity (unit range)", _LIVE),
    (TWIST_ANGULAR, "Scalars, steps", "commanded angular velocity (unit range)", _LIVE),
    (EMERGENCY, "Scalars, steps", "1 while the watchdog holds the robot stopped, 0 after", _LIVE),
    (
        EVENTS,
        "TextLog",
        "phases (leg k of square n, turn-around, stop), emergencies, rejected commands; replay settings",
        (*_ALL, REPLAY),
    ),
    (SUMMARY, "TextDocument, static", "the UMBmark summary as printed", (SQUARE,)),
    (
        f"{EVAL}/<{'|'.join(EVAL_METRICS)}>/<estimate|smoothed|dead_reckoning>",
        "Scalars",
        "position (mm) and heading (°) APE over time, the first RPE's position error (mm) (rollo eval, in"
        " RUN.eval.rrd)",
        ("eval",),
    ),
    (f"{EVAL}/nees/<nees|lower_2.5pct|upper_97.5pct>", "Scalars", "NEES of the estimate and its χ²(3) band", ("eval",)),
    (f"{EVAL_NEES_LOG10}/<nees|lower_2.5pct|upper_97.5pct>", "Scalars", "log₁₀ of the NEES: the plot", ("eval",)),
    (
        f"{EVAL}/error/<{'|'.join(EVAL_ERROR_AXES)}>",
        "Scalars, 3 per row: error, +2σ, −2σ",
        "the estimate's error against the truth per axis (mm, mm, °), with the ±2σ the filter claimed (from its"
        " first update: the prior's is not drawn)",
        ("eval",),
    ),
    (
        f"{EVAL_DRIFT_MEAN}, {EVAL_DRIFT_MAX}",
        "BarChart, static",
        "position error at the end of mocap outages (mm) by outage length (s, the abscissa)",
        ("eval",),
    ),
    (
        f"{EVAL_MAP}/<truth|estimate|dead_reckoning>",
        "LineStrips3D, static",
        "the trajectories as aligned for the scores (--align), against the truth",
        ("eval",),
    ),
    (f"{EVAL}/summary", "TextDocument, static", "the eval table as printed", ("eval",)),
    (
        SUMMARY_SQUARES,
        "AnyValues, static: square, direction, error_x_m, error_y_m, heading_error_rad",
        "one row, a list per field, per square",
        (SQUARE,),
    ),
    (
        SUMMARY_CENTROIDS,
        "AnyValues, static: direction, x_m, y_m, radius_m, e_max_syst_m",
        "per direction (e_max_syst_m NaN with one direction)",
        (SQUARE,),
    ),
    (
        PLAN,
        "LineStrips3D, static",
        "a square's plan: where its commands take the robot in the model; a follow's path",
        (SQUARE, FOLLOW),
    ),
    (
        FOLLOW_CROSS_TRACK,
        "Scalars",
        "the estimate's distance left (+) or right (−) of the leg it follows (mm), at each decision",
        (FOLLOW,),
    ),
    (
        FOLLOW_TRUTH_DISTANCE,
        "Scalars",
        "the truth's distance from the path (mm), every 0.1 s, written at the end of the run",
        (FOLLOW,),
    ),
    (
        UMBMARK_ERRORS,
        "Points2D, static, labelled",
        "each square's return error (x ahead, y left of its start pose, mm), coloured cw/ccw; drawn y up:"
        " the positions are (x, −y), Rerun's 2D view being y down",
        (SQUARE,),
    ),
    (UMBMARK_CENTROIDS, "Points2D, static, labelled", "the centre of gravity of each direction (mm, y up)", (SQUARE,)),
    (UMBMARK_RADII, "LineStrips2D, static", "a line from the start to each centre of gravity: its r", (SQUARE,)),
    (
        UMBMARK_E_MAX,
        "LineStrips2D, static, labelled",
        "the circle of radius E_max,syst about the start (both directions)",
        (),
    ),
    (
        UMBMARK_AXES,
        "LineStrips2D, static",
        "x and y axes through the start, past every point",
        (SQUARE,),
    ),
    (UMBMARK_TICKS, "LineStrips2D, static", "the axes' ticks, 1, 2 or 5 × 10ⁿ mm apart", (SQUARE,)),
    (UMBMARK_TICK_LABELS, "Points2D, static, labelled", "the ticks' values (mm) and the axes' names", (SQUARE,)),
)


def entities_of(kind: str) -> set[str]:
    """Entity paths a recording of ``kind`` holds (with the simulator); patterns left out."""
    return {row[0] for row in ENTITY_TABLE if kind in row[3] and "<" not in row[0] and "," not in row[0]}


def markdown_table() -> str:
    """The entity table of docs/recordings.md (``python -m rollo.record.paths`` prints it)."""
    lines = ["| entity path | type | contents | in |", "|---|---|---|---|"]
    lines += [f"| `{path}` | {kind} | {what} | {', '.join(kinds)} |" for path, kind, what, kinds in ENTITY_TABLE]
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown_table())
