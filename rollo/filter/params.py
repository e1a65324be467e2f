"""Fitted parameters of a robot and its filter, and their TOML file (``rollo calibrate -o``).

.. code-block:: toml

    [odometry]             # applied to the commanded motion before the filter sees it
    speed_scale = 1.0      # actual / commanded forward speed
    turn_scale = 0.75      # actual / commanded turn rate
    lag_s = 0.2            # the motion follows the command this much later
    heading_offset_deg = 0.0  # added to every mocap heading (rigid body vs direction of travel)
    turn_per_m = 0.0       # rad per metre: the curve of unequal wheels when driving straight
    speed_per_turn = -0.07 # m per rad: forward speed lost per rad/s of turning (slower in curves)

    [filter]
    q = [0.01, 0.01, 0.02]  # process noise std per axis (per second with q_mode = "time")
    r = [0.01, 0.01, 0.017]
    q_mode = "time"
    q_turn = 0.06           # rad per √rad turned (heading noise that grows with turning)
    q_drive = 0.0           # m per √m driven
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from rollo.errors import RolloError
from rollo.filter.gate import DEFAULT_GATE_PROBABILITY
from rollo.filter.model import DEFAULT_NOISE_STD, MAX_NOISE_STD, Noise, usable_std
from rollo.filter.types import DEFAULT_Q_MODE, DEFAULT_TIMEOUT_S, FilterConfig, QMode
from rollo.io.files import write_atomically
from rollo.io.tomlfile import read_toml
from rollo.robot.kinematics import OdometryParams


class ParamsError(RolloError):
    """A parameter file that cannot be used."""


@dataclass(frozen=True, slots=True)
class Params:
    odometry: OdometryParams = field(default_factory=OdometryParams)
    noise: Noise | None = None
    q_mode: QMode = DEFAULT_Q_MODE
    q_turn: float = 0.0  # rad per √rad turned
    q_drive: float = 0.0  # m per √m driven


Triple = tuple[float, float, float]


def filter_config(
    fitted: Params | None = None,
    *,
    q: Triple | None = None,
    r: Triple | None = None,
    q_mode: QMode | None = None,
    input_noise: Noise | None = None,
    gate_probability: float | None = DEFAULT_GATE_PROBABILITY,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    grid_s: float | None = None,
) -> FilterConfig:
    """The filter a command runs, built the same way by every command. Each of the noise and
    the Q mode is the user's option (``q``, ``r``, ``q_mode``) when given, else the fitted
    parameters' (``--params``, :func:`read_params`), else the input's own (``input_noise``: a
    2016 run's file name says its q and r), else the default (:class:`~rollo.filter.model.Noise`,
    :data:`~rollo.filter.types.DEFAULT_Q_MODE`: each written once, there). The heading and
    distance noise (``q_turn``, ``q_drive``) come from the fit only. The rest is the run's: the
    gate the user chose, the sensor timeout of its mocap rate, a grid for sparse measurements."""
    noise = fitted.noise if fitted is not None and fitted.noise is not None else input_noise or Noise()
    return FilterConfig(
        noise=Noise(q or noise.q, r or noise.r),
        q_mode=q_mode or (fitted.q_mode if fitted is not None else DEFAULT_Q_MODE),
        q_turn=fitted.q_turn if fitted is not None else 0.0,
        q_drive=fitted.q_drive if fitted is not None else 0.0,
        gate_probability=gate_probability,
        timeout_s=timeout_s,
        grid_s=grid_s,
    )


def _triple(value: object, name: str, path: Path) -> tuple[float, float, float]:
    if isinstance(value, (int, float)) and usable_std(value):
        return (float(value),) * 3
    if (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, (int, float)) and usable_std(v) for v in value)
    ):
        return (float(value[0]), float(value[1]), float(value[2]))
    raise ParamsError(
        f"{path}: [filter] {name} must be a positive number at most {MAX_NOISE_STD:g}, or a list of three"
    )


#: What a fit can sensibly say: (lowest, highest) of each [odometry] value.
ODOMETRY_RANGES = {
    "speed_scale": (0.1, 10.0),
    "turn_scale": (0.1, 10.0),
    "lag_s": (-1.0, 5.0),  # the fit searches −0.1..0.6 s
    "heading_offset_rad": (-math.pi, math.pi),
    "turn_per_m": (-100.0, 100.0),
    "speed_per_turn": (-10.0, 10.0),
}


def _check_odometry(odometry: OdometryParams, path: Path) -> None:
    for name, (low, high) in ODOMETRY_RANGES.items():
        value = getattr(odometry, name)
        if not (math.isfinite(value) and low <= value <= high):
            shown = name.replace("_rad", "_deg")
            scale = 180.0 / math.pi if shown != name else 1.0
            raise ParamsError(
                f"{path}: [odometry] {shown} = {value * scale:g} is outside {low * scale:g}..{high * scale:g}"
            )


def read_params(path: Path) -> Params:
    document = read_toml(path, ParamsError)
    unknown = set(document) - {"odometry", "filter"}
    if unknown:
        raise ParamsError(f"{path}: unknown section(s) {', '.join(sorted(unknown))} (odometry, filter)")
    odo = document.get("odometry", {})
    known = {"speed_scale", "turn_scale", "lag_s", "heading_offset_deg", "turn_per_m", "speed_per_turn"}
    if set(odo) - known:
        raise ParamsError(f"{path}: [odometry] takes {', '.join(sorted(known))}")
    try:
        odometry = OdometryParams(
            float(odo.get("speed_scale", 1.0)),
            float(odo.get("turn_scale", 1.0)),
            float(odo.get("lag_s", 0.0)),
            math.radians(float(odo.get("heading_offset_deg", 0.0))),
            float(odo.get("turn_per_m", 0.0)),
            float(odo.get("speed_per_turn", 0.0)),
        )
    except (TypeError, ValueError):
        raise ParamsError(f"{path}: [odometry] values must be numbers") from None
    _check_odometry(odometry, path)
    flt = document.get("filter", {})
    if set(flt) - {"q", "r", "q_mode", "q_turn", "q_drive"}:
        raise ParamsError(f"{path}: [filter] takes q, r, q_mode, q_turn, q_drive")
    noise = None
    if "q" in flt or "r" in flt:
        noise = Noise(
            _triple(flt.get("q", DEFAULT_NOISE_STD), "q", path), _triple(flt.get("r", DEFAULT_NOISE_STD), "r", path)
        )
    try:
        q_mode = QMode(str(flt.get("q_mode", DEFAULT_Q_MODE)))
    except ValueError:
        raise ParamsError(f"{path}: [filter] q_mode must be step or time, not {flt.get('q_mode')!r}") from None
    try:
        q_turn, q_drive = float(flt.get("q_turn", 0.0)), float(flt.get("q_drive", 0.0))
    except (TypeError, ValueError):
        raise ParamsError(f"{path}: [filter] q_turn and q_drive must be numbers") from None
    if not (math.isfinite(q_turn) and math.isfinite(q_drive)) or q_turn < 0 or q_drive < 0:
        raise ParamsError(f"{path}: [filter] q_turn and q_drive must not be negative")
    return Params(odometry, noise, q_mode, q_turn, q_drive)


def params_toml(params: Params, comment: str = "") -> str:
    o = params.odometry
    lines = [f"# {line}" for line in comment.splitlines()] + [
        "[odometry]",
        f"speed_scale = {o.speed_scale:.6f}",
        f"turn_scale = {o.turn_scale:.6f}",
        f"lag_s = {o.lag_s:.4f}",
        f"heading_offset_deg = {math.degrees(o.heading_offset_rad):.4f}",
        f"turn_per_m = {o.turn_per_m:.6f}",
        f"speed_per_turn = {o.speed_per_turn:.6f}",
    ]
    if params.noise is not None:
        lines += [
            "",
            "[filter]",
            f"q = [{', '.join(f'{v:.6g}' for v in params.noise.q)}]",
            f"r = [{', '.join(f'{v:.6g}' for v in params.noise.r)}]",
            f'q_mode = "{params.q_mode}"',
            f"q_turn = {params.q_turn:.6g}",
            f"q_drive = {params.q_drive:.6g}",
        ]
    return "\n".join(lines) + "\n"


def write_params(path: Path, params: Params, comment: str = "") -> None:
    try:
        write_atomically(path, params_toml(params, comment).encode())
    except OSError as exc:
        raise ParamsError(f"cannot write {path}: {exc.strerror or exc}") from None


__all__ = ["Params", "ParamsError", "read_params", "write_params"]
