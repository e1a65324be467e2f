"""Files of the original package (2016): EKF test runs (``ekf_runs_280216/*.csv``) and mocap logs
(``mocap_logs/ros.T*.csv``).

An EKF run has rows ``series, t_rel_s, x_m, y_m, theta_rad`` for three series: ``meas`` (the
preprocessor's output, the filter's measurement), ``ekf`` (the logged estimate) and ``odom`` (the
filter's dead-reckoning pose). Wheel speeds were not logged; they are worked back from
consecutive ``odom`` samples: Δθ = −(θ_k − θ_{k−1}), ΔS = |Δp|,
ω_L,R = (ΔS ± L·Δθ/2)/(dt·r). ``odom`` θ was wrapped once for plotting, so it is unwrapped first.
The file name carries q and r: ``…-EKF-q0-1-r100…`` is q = 0.1, r = 100.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rollo.errors import MalformedDatagramError, RolloError
from rollo.formats.text import first_sentence, load_table
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import unicycle_wheel_speeds
from rollo.robot.protocol import Mode, encode

SERIES = ("meas", "ekf", "odom")


class FormatError(RolloError, ValueError):
    """A file is not in the format it was given as."""


@dataclass(frozen=True, slots=True)
class EkfRun:
    name: str
    meas: Trajectory
    ekf: Trajectory
    odom: Trajectory
    q: float | None  # from the file name, when it says
    r: float | None


def _number(token: str) -> float:
    """``0-1`` → 0.1, ``-1-0`` → 1.0, ``100`` → 100 (dashes stand for the decimal point)."""
    return float(token.strip("-").replace("-", ".", 1).replace("-", ""))


def noise_from_name(name: str) -> tuple[float | None, float | None]:
    match = re.search(r"-q(-?[\d-]+?)-r([\d-]+?)(?:wrttime|$|\.)", name)
    if match is None:
        return None, None
    return _number(match.group(1)), _number(match.group(2))


def read_ekf_run(path: Path) -> EkfRun:
    rows: dict[str, list[tuple[float, float, float, float]]] = {s: [] for s in SERIES}
    try:
        with path.open(newline="") as handle:
            reader = csv.reader(handle)
            header = next(reader, None)
            if header is None or [h.strip() for h in header[:2]] != ["series", "t_rel_s"]:
                raise FormatError(f"{path}: not a rollo-ekf-run file (expected a 'series,t_rel_s,…' header)")
            for number, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != 5 or row[0] not in rows:
                    raise FormatError(f"{path}:{number}: expected 'series,t,x,y,theta' with series in {SERIES}")
                try:
                    rows[row[0]].append((float(row[1]), float(row[2]), float(row[3]), float(row[4])))
                except ValueError:
                    raise FormatError(f"{path}:{number}: not a number in {row!r}") from None
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    except (UnicodeDecodeError, csv.Error):
        raise FormatError(f"{path}: not a text file (a rollo-ekf-run is CSV)") from None
    series = {}
    for name, values in rows.items():
        if len(values) < 2:
            raise FormatError(f"{path}: series {name!r} has {len(values)} rows, needs at least 2")
        array = np.array(values)
        order = np.argsort(array[:, 0], kind="stable")
        series[name] = Trajectory(array[order, 0], array[order, 1:])
    q, r = noise_from_name(path.name)
    return EkfRun(path.stem, series["meas"], series["ekf"], series["odom"], q, r)


def odometry_from_odom(odom: Trajectory) -> Odometry:
    """Wheel speeds worked back from the dead-reckoning pose, stamped at the later sample."""
    t = odom.t_s
    theta = np.unwrap(odom.pose[:, 2])
    dt = np.diff(t)
    if np.any(dt <= 0):
        raise FormatError("odom stamps must increase")
    ds = np.hypot(np.diff(odom.pose[:, 0]), np.diff(odom.pose[:, 1]))
    left, right = unicycle_wheel_speeds(ds / dt, np.diff(theta) / dt)
    return Odometry(t[1:], left, right)


def odometry_held(odom: Trajectory) -> Odometry:
    """The same wheel speeds stamped at the start of their interval (held forward), for the
    ordered policy."""
    worked = odometry_from_odom(odom)
    return Odometry(odom.t_s[:-1], worked.left_rad_s, worked.right_rad_s)


def measurements(meas: Trajectory, offset_s: float = 0.0) -> Trajectory:
    return Trajectory(meas.t_s + offset_s, meas.pose)


# --- mocap logs (mocap_logs/ros.T*.csv) -------------------------------------------------------

#: Keys 0..9 of the original's keyboard levels (9 = 56 % again).
KEY_LEVELS_PCT = (6, 12, 19, 25, 31, 38, 44, 50, 56, 56)
_MODES = {
    "forward": Mode.FORWARD,
    "backward": Mode.BACKWARD,
    "left": Mode.ROTATE_LEFT,
    "right": Mode.ROTATE_RIGHT,
    "stop": Mode.STOP,
}


@dataclass(frozen=True, slots=True)
class MocapLog:
    name: str
    samples: Trajectory  # as the preprocessor's callback logged them
    valid: np.ndarray  # False where a sample repeats the previous one exactly (tracking lost)


def read_mocap_log(path: Path) -> MocapLog:
    """``t_callback_s, x_m, y_m, theta_rad, theta_deg_logged`` rows (the preprocessor's log)."""
    try:
        with path.open(newline="") as handle:
            header = handle.readline().strip().split(",")
            if header[:4] != ["t_callback_s", "x_m", "y_m", "theta_rad"]:
                raise FormatError(
                    f"{path}: not a rollo-mocap-log file (expected a 't_callback_s,x_m,y_m,theta_rad' header)"
                )
            table = load_table(handle, delimiter=",")
    except FormatError:
        raise
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{path}: not a text file (a rollo-mocap-log is CSV)") from None
    except ValueError as exc:
        raise FormatError(f"{path}: {first_sentence(exc)}") from None
    if table.shape[0] < 2 or table.shape[1] < 4:
        raise FormatError(f"{path}: needs at least 2 rows of t_callback_s,x_m,y_m,theta_rad")
    t, xyz = table[:, 0], table[:, 1:4]
    repeated = np.append(False, np.all(xyz[1:] == xyz[:-1], axis=1))
    return MocapLog(path.stem, Trajectory(t, xyz), ~repeated)


def command_from_name(name: str) -> bytes | None:
    """The command a mocap log's file name gives (its suffix is authoritative): ``.F1`` forward
    at key 1 (12 %) on both wheels, ``.B9`` backward, ``.R0``/``.L0`` rotation right/left,
    ``.f5-4`` forward with left key 5 and right key 4."""
    match = re.search(r"\.(?:([FB])(\d)|([RL])0|f(\d)-(\d))\.", name + ".")
    if match is None:
        return None
    if match.group(1):
        level = KEY_LEVELS_PCT[int(match.group(2))]
        return encode(Mode.FORWARD if match.group(1) == "F" else Mode.BACKWARD, level, level)
    if match.group(3):
        return encode(Mode.ROTATE_RIGHT if match.group(3) == "R" else Mode.ROTATE_LEFT, 6, 6)
    return encode(Mode.FORWARD, KEY_LEVELS_PCT[int(match.group(4))], KEY_LEVELS_PCT[int(match.group(5))])


def parse_command(text: str) -> bytes:
    """``forward:12/19``, ``backward:12``, ``left``, ``right``, ``stop`` → a datagram."""
    mode_text, _, levels = text.partition(":")
    mode = _MODES.get(mode_text.strip().lower())
    if mode is None:
        raise FormatError(f"bad command {text!r}: expected forward|backward|left|right|stop[:L[/R]]")
    if not levels:
        return encode(mode, 6, 6)
    parts = levels.split("/")
    try:
        left = int(parts[0])
        right = int(parts[1]) if len(parts) > 1 else left
        return encode(mode, left, right)
    except (ValueError, MalformedDatagramError) as exc:
        raise FormatError(f"bad command {text!r}: {exc}") from None
