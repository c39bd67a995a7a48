"""Prescribed motion of an obstacle: a piston or flap wave maker, a paddle, a stirrer, a gate, or a
path given as keyframes. The motion is a function of time that both backends evaluate on their own
(cpp/include/sphcore/motion.hpp); this module reads it from the scene, hands it to the core, and
evaluates it independently in NumPy float64 (`pose`), the reference the tests hold the core to.

In a scene file, the sub-table right after its [[obstacle]]:

    [[obstacle]]
    shape = "box"
    min = [0.05, 0.0, 0.0]
    max = [0.07, 0.5, 0.2]

    [obstacle.motion]
    kind = "sinusoid"        # a piston wave maker
    axis = [1, 0, 0]
    amplitude = 0.04         # [m]
    period = 1.5             # [s]
    ramp = 3.0               # [s]

A body point whose place in the scene (at rest) is x0 is at time t at

    x(t) = c + R(t) (x0 - c) + d(t),    v(t) = omega(t) x R(t) (x0 - c) + d'(t)

with c the motion's pivot, R the rotation, d the translation and omega the angular velocity. Angles
are in degrees, times in seconds, lengths in metres; axes are directions (their length does not
matter). s = t - start below. The kinds and their fields:

- "sinusoid" (a translation): `axis`, `amplitude`, `period`; `phase` (0), `start` (0), `ramp` (0).
  d(t) = amplitude ramp(s) sin(360 s / period + phase) axis.
- "rotation" about `axis` through `pivot`, by an angle theta(t) about the axis (right-handed):
  either at a constant `rate` [degrees/s], theta = rate travel(s) (a stirrer, a paddle wheel),
  or as an oscillation, `amplitude` [degrees], `period`, `phase` (0),
  theta = amplitude ramp(s) sin(360 s / period + phase) (a flap wave maker); `start` (0), `ramp` (0).
- "path": keyframes, in the table (`times`, and `positions` and/or `angles`, one [x, y, z] per
  time) or in a CSV `file` (path relative to the scene file; columns t, x, y, z and optionally
  rx, ry, rz, comma-separated; a header line and lines starting with # are skipped). positions are
  the translation d [m]; angles are degrees about x, then y, then z (R = Rz Ry Rx, as a mesh's
  `rotation`), turning about `pivot` (which a path with angles needs). Between keyframes both go
  linearly, so the velocity and the angles' rates are constant on each segment (omega is the exact
  angular velocity of that R(t)); before the first time the body rests at the first keyframe, after
  the last at the last.
- "lift" (a gate): `speed` [m/s]; `axis` (up, [0, 1, 0]), `start` (0), `distance` (none: it does not
  stop), `ramp` (0). d(t) = speed travel(s) axis, held once it has moved `distance`.

Before its start a sinusoid, rotation or lift rests at its pose at s = 0 (its scene position when
phase = 0 or with a ramp). `ramp` (> 0) raises the amplitude, the rate or the speed smoothly over
that many seconds, ramp(s) = (1 - cos(pi s / ramp)) / 2 then 1, so that the motion starts from rest
with a continuous velocity (no shock at the start); travel(s) is the integral of ramp(s) (s without
a ramp).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from typing import ClassVar, Union

import numpy as np

from . import _core
from .errors import SceneError

Vec3 = tuple[float, float, float]
UP: Vec3 = (0.0, 1.0, 0.0)  # against the default gravity


@dataclass(frozen=True)
class Sinusoid:
    """A translation along `axis`: d = amplitude ramp(s) sin(360 s / period + phase) axis."""
    axis: Vec3
    amplitude: float  # [m]
    period: float     # [s]
    phase: float = 0.0  # [degrees]
    start: float = 0.0  # [s]
    ramp: float = 0.0   # [s]
    kind: ClassVar[str] = "sinusoid"
    pivot: ClassVar[Vec3] = (0.0, 0.0, 0.0)

    def to_toml(self) -> list[str]:
        return _toml_lines(self, ("axis", "amplitude", "period", "phase", "start", "ramp"))

    def to_core(self, path_first: int = 0) -> tuple["_core.Motion", np.ndarray]:
        """The core's Motion and its keyframe rows (none)."""
        return _core_motion(_core.MOTION_SINUSOID, axis=_unit(self.axis), amplitude=self.amplitude,
                            period=self.period, phase=self.phase, start=self.start, ramp=self.ramp), _no_rows()

    def pose(self, t):
        """(R, d, v, omega) at the times t (float64; shapes t.shape + (3, 3) and t.shape + (3,))."""
        t = np.asarray(t, dtype=np.float64)
        s, moving = _since(t, self.start)
        value, rate = _oscillation(s, moving, self.amplitude, self.period, self.phase, self.ramp)
        axis = np.asarray(_unit(self.axis))
        return _identity(t.shape), value[..., None] * axis, rate[..., None] * axis, np.zeros(t.shape + (3,))


@dataclass(frozen=True)
class Rotation:
    """A rotation about `axis` through `pivot`: at a constant `rate`, or as an oscillation
    theta = amplitude ramp(s) sin(360 s / period + phase)."""
    axis: Vec3
    pivot: Vec3
    rate: float | None = None       # [degrees/s]
    amplitude: float | None = None  # [degrees]
    period: float | None = None     # [s]
    phase: float = 0.0  # [degrees]
    start: float = 0.0  # [s]
    ramp: float = 0.0   # [s]
    kind: ClassVar[str] = "rotation"

    def to_toml(self) -> list[str]:
        names = ("rate",) if self.rate is not None else ("amplitude", "period", "phase")
        return _toml_lines(self, ("axis", "pivot") + names + ("start", "ramp"))

    def to_core(self, path_first: int = 0) -> tuple["_core.Motion", np.ndarray]:
        """The core's Motion and its keyframe rows (none)."""
        return _core_motion(_core.MOTION_ROTATION, axis=_unit(self.axis), pivot=self.pivot, rate=self.rate or 0.0,
                            amplitude=self.amplitude or 0.0, period=self.period or 0.0, phase=self.phase,
                            start=self.start, ramp=self.ramp), _no_rows()

    def pose(self, t):
        """(R, d, v, omega) at the times t (float64; shapes t.shape + (3, 3) and t.shape + (3,))."""
        t = np.asarray(t, dtype=np.float64)
        s, moving = _since(t, self.start)
        if self.rate is not None:
            value, slope, travel = _ramp(s, self.ramp)
            theta, theta_rate = self.rate * travel, np.where(moving, self.rate * value, 0.0)
        else:
            theta, theta_rate = _oscillation(s, moving, self.amplitude, self.period, self.phase, self.ramp)
        k = np.asarray(_unit(self.axis))
        sn, cs = _sin_cos_degrees(theta)
        cross = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])  # [k]x
        # Rodrigues: R = I + sin(theta) [k]x + (1 - cos(theta)) [k]x^2
        r = np.eye(3) + sn[..., None, None] * cross + (1.0 - cs)[..., None, None] * (cross @ cross)
        return r, np.zeros(t.shape + (3,)), np.zeros(t.shape + (3,)), np.radians(theta_rate)[..., None] * k


@dataclass(frozen=True)
class Path:
    """Keyframes: at each of `times`, the translation `positions` [m] and the `angles` [degrees about x,
    then y, then z, turning about `pivot`], linear between them; from the table or a CSV `file`."""
    times: tuple[float, ...]
    positions: tuple[Vec3, ...]
    angles: tuple[Vec3, ...] | None = None
    pivot: Vec3 | None = None
    file: str | None = None  # where the keyframes came from (to_toml writes the file, not the rows)
    kind: ClassVar[str] = "path"

    def to_toml(self) -> list[str]:
        if self.file is not None:
            return _toml_lines(self, ("file", "pivot"))
        return _toml_lines(self, ("times", "positions", "angles", "pivot"))

    def rows(self) -> np.ndarray:
        """The keyframe table the core reads: (times, PATH_COLUMNS): t, x, y, z, rx, ry, rz."""
        angles = np.zeros((len(self.times), 3)) if self.angles is None else np.asarray(self.angles, np.float64)
        return np.column_stack([np.asarray(self.times, np.float64), np.asarray(self.positions, np.float64), angles])

    def to_core(self, path_first: int = 0) -> tuple["_core.Motion", np.ndarray]:
        """The core's Motion, its rows starting at row `path_first` of the shared keyframe table, and
        its rows."""
        return _core_motion(_core.MOTION_PATH, pivot=self.pivot or (0.0, 0.0, 0.0), path_first=path_first,
                            path_rows=len(self.times)), self.rows()

    def pose(self, t):
        """(R, d, v, omega) at the times t (float64; shapes t.shape + (3, 3) and t.shape + (3,))."""
        t = np.asarray(t, dtype=np.float64)
        rows = self.rows()
        times = rows[:, 0]
        # the segment k with times[k] <= t < times[k + 1]; outside them the body rests
        k = np.searchsorted(times, t, side="right") - 1
        on_segment = (k >= 0) & (k < len(times) - 1)
        k = np.clip(k, 0, len(times) - 2)
        slopes = np.diff(rows[:, 1:], axis=0) / np.diff(times)[:, None]  # per segment, per column
        rates = np.where(on_segment[..., None], slopes[k], 0.0)
        values = np.stack([np.interp(t, times, rows[:, c]) for c in range(1, 7)], axis=-1)
        rx, ry, rz = (_axis_matrices(a, values[..., 3 + a]) for a in range(3))
        r = rz @ ry @ rx
        # R' R^T = [omega]x: each factor's own rate about its axis, carried out by those to its left
        e = np.eye(3)
        w = np.radians(rates[..., 3:])
        omega = (w[..., 2, None] * e[2] + w[..., 1, None] * (rz @ e[1]) + w[..., 0, None] * (rz @ ry @ e[0]))
        return r, values[..., :3], rates[..., :3], omega


@dataclass(frozen=True)
class Lift:
    """A gate: from `start`, d = speed travel(s) axis, held once it has moved `distance`."""
    speed: float  # [m/s]
    axis: Vec3 = UP
    start: float = 0.0  # [s]
    distance: float | None = None  # [m]; None: it does not stop
    ramp: float = 0.0   # [s]
    kind: ClassVar[str] = "lift"
    pivot: ClassVar[Vec3] = (0.0, 0.0, 0.0)

    def to_toml(self) -> list[str]:
        return _toml_lines(self, ("speed", "axis", "start", "distance", "ramp"))

    def to_core(self, path_first: int = 0) -> tuple["_core.Motion", np.ndarray]:
        """The core's Motion and its keyframe rows (none)."""
        return _core_motion(_core.MOTION_LIFT, axis=_unit(self.axis), speed=self.speed, start=self.start,
                            distance=self.distance or 0.0, ramp=self.ramp), _no_rows()

    def pose(self, t):
        """(R, d, v, omega) at the times t (float64; shapes t.shape + (3, 3) and t.shape + (3,))."""
        t = np.asarray(t, dtype=np.float64)
        s, moving = _since(t, self.start)
        value, _, travel = _ramp(s, self.ramp)
        moved, speed = self.speed * travel, np.where(moving, self.speed * value, 0.0)
        if self.distance is not None:
            speed = np.where(moved >= self.distance, 0.0, speed)
            moved = np.minimum(moved, self.distance)
        axis = np.asarray(_unit(self.axis))
        return _identity(t.shape), moved[..., None] * axis, speed[..., None] * axis, np.zeros(t.shape + (3,))


Motion = Union[Sinusoid, Rotation, Path, Lift]
KINDS = {c.kind: c for c in (Sinusoid, Rotation, Path, Lift)}


def points(motion: Motion, x0, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the body points at rest at x0 ((n, 3)) are at time t, and their velocities (float64
    (n, 3) each): x = c + R (x0 - c) + d, v = omega x R (x0 - c) + d'."""
    r, d, v, omega = motion.pose(float(t))
    c = np.asarray(motion.pivot or (0.0, 0.0, 0.0))
    arm = (np.asarray(x0, dtype=np.float64) - c) @ r.T
    return c + d + arm, np.cross(omega, arm) + v


def core_motions(motions) -> tuple[list["_core.Motion"], np.ndarray]:
    """The core's Motion of each body (None: at rest) and the keyframe table their paths share
    ((rows, PATH_COLUMNS) float64), each path's rows after the previous paths'."""
    out, rows, first = [], [], 0
    for m in motions:
        if m is None:
            out.append(_core.Motion())
            continue
        core, r = m.to_core(path_first=first)
        out.append(core)
        rows.append(r)
        first += len(r)
    return out, np.concatenate(rows) if rows else _no_rows()


# ---------------------------------------------------------------------------------------------
# The NumPy reference's pieces (written from the formulas in the module docstring)


def _since(t: np.ndarray, start: float) -> tuple[np.ndarray, np.ndarray]:
    """s = t - start from the start on (0 before it), and whether it has started."""
    moving = t >= start
    return np.where(moving, t - start, 0.0), moving


def _sin_cos_degrees(a) -> tuple[np.ndarray, np.ndarray]:
    """sin and cos of angles in degrees: reduced exactly into [-180, 180) (the remainder of a
    division by 360 is exact, and so is the subtraction of 360 from a value in [180, 360)) before
    turning into radians, so large angles keep their accuracy."""
    r = np.remainder(np.asarray(a, dtype=np.float64), 360.0)
    x = np.radians(np.where(r >= 180.0, r - 360.0, r))
    return np.sin(x), np.cos(x)


def _ramp(s: np.ndarray, ramp: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ramp(s) = (1 - cos(pi s / ramp)) / 2 = sin^2(pi s / (2 ramp)) within the ramp, then 1; its
    slope; and its integral from 0 to s (travel)."""
    if ramp <= 0:
        return np.ones_like(s), np.zeros_like(s), s
    within = s < ramp
    u = np.pi * np.minimum(s, ramp) / ramp
    value = np.where(within, np.sin(u / 2) ** 2, 1.0)
    slope = np.where(within, np.pi / (2 * ramp) * np.sin(u), 0.0)
    travel = np.where(within, s / 2 - ramp / (2 * np.pi) * np.sin(u), s - ramp / 2)
    return value, slope, travel


def _oscillation(s, moving, amplitude, period, phase, ramp) -> tuple[np.ndarray, np.ndarray]:
    """amplitude ramp(s) sin(360 s / period + phase) and its rate of change (0 before the start)."""
    value, slope, _ = _ramp(s, ramp)
    # the phase is formed as the core forms it, 360 (s / period) + phase: at large s its rounding
    # (not the trigonometry) would otherwise set the difference
    sn, cs = _sin_cos_degrees(360.0 * (s / period) + phase)
    rate = amplitude * (slope * sn + value * (2 * np.pi / period) * cs)
    return amplitude * value * sn, np.where(moving, rate, 0.0)


def _axis_matrices(axis: int, degrees: np.ndarray) -> np.ndarray:
    """The rotations by `degrees` about the coordinate axis `axis` (shape degrees.shape + (3, 3))."""
    sn, cs = _sin_cos_degrees(degrees)
    u, w = (axis + 1) % 3, (axis + 2) % 3
    r = np.zeros(np.shape(degrees) + (3, 3))
    r[..., axis, axis] = 1.0
    r[..., u, u] = r[..., w, w] = cs
    r[..., u, w], r[..., w, u] = -sn, sn
    return r


def _identity(shape) -> np.ndarray:
    return np.broadcast_to(np.eye(3), tuple(shape) + (3, 3)).copy()


def _unit(v) -> Vec3:
    a = np.asarray(v, dtype=np.float64)
    return tuple(float(x) for x in a / np.linalg.norm(a))


def _no_rows() -> np.ndarray:
    return np.zeros((0, _core.PATH_COLUMNS))


def _core_motion(kind: int, **fields) -> "_core.Motion":
    m = _core.Motion()
    m.kind = kind
    for k, v in fields.items():
        setattr(m, k, v)
    return m


def _toml_lines(motion, names) -> list[str]:
    return [f'kind = "{motion.kind}"'] + [f"{n} = {_toml(getattr(motion, n))}" for n in names
                                          if getattr(motion, n) is not None]


def _toml(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(float(v))


# ---------------------------------------------------------------------------------------------
# Parsing


def parse(table, name: str) -> Motion:
    """An obstacle's motion table (or a Motion, returned as it is), checked field by field; `name`
    is the table's place in the scene for the errors, e.g. "obstacle[3].motion"."""
    if isinstance(table, tuple(KINDS.values())):
        return table
    if not isinstance(table, dict):
        raise SceneError(f"field '{name}' must be a table ([obstacle.motion]) with a kind, got {table!r}")
    kind = table.get("kind")
    if kind not in KINDS:
        raise SceneError(f"field '{name}.kind' must be one of {', '.join(KINDS)}, got {kind!r}")
    allowed = ("kind",) + _FIELDS[kind]
    for k in table:
        if k not in allowed:
            raise SceneError(f"unknown field '{name}.{k}' for a {kind} motion; allowed: {', '.join(allowed)}")
    return _PARSERS[kind](_Fields(table, name, kind))


_FIELDS = {
    "sinusoid": ("axis", "amplitude", "period", "phase", "start", "ramp"),
    "rotation": ("axis", "pivot", "rate", "amplitude", "period", "phase", "start", "ramp"),
    "path": ("times", "positions", "angles", "file", "pivot"),
    "lift": ("speed", "axis", "start", "distance", "ramp"),
}


class _Fields:
    """A motion table's values, each checked as it is read; errors name `name.field`."""

    def __init__(self, table: dict, name: str, kind: str):
        self.table, self.name, self.kind = table, name, kind

    def given(self, key: str) -> bool:
        return key in self.table

    def field(self, key: str) -> str:
        return f"{self.name}.{key}"

    def lacks(self, key: str, needs: str) -> SceneError:
        return SceneError(f"{self.name} (a {self.kind} motion) lacks the field '{key}' ({needs})")

    def number(self, key: str, default=None, required: str | None = None) -> float:
        if key not in self.table:
            if required is not None:
                raise self.lacks(key, required)
            return default
        return _number(self.table[key], self.field(key))

    def positive(self, key: str, default=None, required: str | None = None) -> float:
        v = self.number(key, default, required)
        if v is not None and key in self.table and not v > 0:
            raise SceneError(f"field '{self.field(key)}' must be > 0, got {v!r}")
        return v

    def non_negative(self, key: str) -> float:
        v = self.number(key, 0.0)
        if v < 0:
            raise SceneError(f"field '{self.field(key)}' must be >= 0, got {v!r}")
        return v

    def vec3(self, key: str, default=None, required: str | None = None) -> Vec3 | None:
        if key not in self.table:
            if required is not None:
                raise self.lacks(key, required)
            return default
        return _vec3(self.table[key], self.field(key))

    def axis(self, key: str = "axis", default=None, required: str | None = None) -> Vec3:
        v = self.vec3(key, default, required)
        if not math.hypot(*v) > 0:
            raise SceneError(f"field '{self.field(key)}' must be a direction (a length > 0), got {list(v)}")
        return v


def _number(v, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise SceneError(f"field '{name}' must be a number, got {v!r}")
    if not math.isfinite(v):
        raise SceneError(f"field '{name}' must be finite, got {v!r}")
    return float(v)


def _vec3(v, name: str) -> Vec3:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3:
        raise SceneError(f"field '{name}' must be a list of 3 numbers, got {v!r}")
    return tuple(_number(x, f"{name}[{i}]") for i, x in enumerate(v))


def _sinusoid(f: _Fields) -> Sinusoid:
    needs = "a sinusoid needs axis, amplitude and period"
    return Sinusoid(axis=f.axis(required=needs), amplitude=f.positive("amplitude", required=needs),
                    period=f.positive("period", required=needs), phase=f.number("phase", 0.0),
                    start=f.non_negative("start"), ramp=f.non_negative("ramp"))


def _rotation(f: _Fields) -> Rotation:
    needs = "a rotation needs axis, pivot, and rate or amplitude and period"
    axis, pivot = f.axis(required=needs), f.vec3("pivot", required=needs)
    start, ramp = f.non_negative("start"), f.non_negative("ramp")
    oscillation = [k for k in ("amplitude", "period", "phase") if f.given(k)]
    if f.given("rate"):
        if oscillation:
            raise SceneError(f"{f.name}: a rotation turns at a constant rate or oscillates (amplitude, period, "
                             f"phase), not both: leave out rate or {', '.join(oscillation)}")
        rate = f.number("rate")
        if rate == 0:
            raise SceneError(f"field '{f.field('rate')}' must not be 0 (degrees/s; its sign turns either way "
                             f"about the axis)")
        return Rotation(axis=axis, pivot=pivot, rate=rate, start=start, ramp=ramp)
    if not oscillation:
        raise f.lacks("rate", "a rotation turns at a rate [degrees/s], or oscillates with amplitude [degrees] "
                              "and period [s]")
    needs = "an oscillating rotation needs amplitude and period"
    return Rotation(axis=axis, pivot=pivot, amplitude=f.positive("amplitude", required=needs),
                    period=f.positive("period", required=needs), phase=f.number("phase", 0.0),
                    start=start, ramp=ramp)


def _lift(f: _Fields) -> Lift:
    return Lift(speed=f.positive("speed", required="a lift needs its speed [m/s]"), axis=f.axis(default=UP),
                start=f.non_negative("start"), distance=f.positive("distance"), ramp=f.non_negative("ramp"))


def _path(f: _Fields) -> Path:
    if f.given("file"):
        inline = [k for k in ("times", "positions", "angles") if f.given(k)]
        if inline:
            raise SceneError(f"{f.name}: a path's keyframes come from its file or from times, positions and "
                             f"angles, not both: leave out file or {', '.join(inline)}")
        path = f.table["file"]
        if not isinstance(path, str) or not path:
            raise SceneError(f"field '{f.field('file')}' must name a CSV file, got {path!r}")
        times, positions, angles = read_csv(path, f.field("file"))
    else:
        if not f.given("times"):
            raise f.lacks("times", "a path needs times and positions and/or angles, or a file")
        times = _times(f.table["times"], f.field("times"))
        if not (f.given("positions") or f.given("angles")):
            raise f.lacks("positions", "a path needs positions and/or angles, one [x, y, z] per time")
        positions = _per_time(f.table.get("positions"), len(times), f.field("positions")) if f.given("positions") \
            else ((0.0, 0.0, 0.0),) * len(times)
        angles = _per_time(f.table["angles"], len(times), f.field("angles")) if f.given("angles") else None
    if angles is not None and not f.given("pivot"):
        raise f.lacks("pivot", "the point its angles turn the body about, at rest [m]")
    if angles is None and f.given("pivot"):
        raise SceneError(f"field '{f.field('pivot')}': this path has no angles, so nothing turns about a pivot; "
                         f"leave it out")
    return Path(times=times, positions=positions, angles=angles, pivot=f.vec3("pivot"),
                file=f.table.get("file"))


def _times(v, name: str) -> tuple[float, ...]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__"):
        raise SceneError(f"field '{name}' must be a list of times [s], got {v!r}")
    times = tuple(_number(x, f"{name}[{i}]") for i, x in enumerate(v))
    if len(times) < 2:
        raise SceneError(f"field '{name}' must hold at least 2 times (a path goes from one keyframe to "
                         f"another), got {len(times)}")
    for i in range(1, len(times)):
        if not times[i] > times[i - 1]:
            raise SceneError(f"field '{name}' must increase strictly: {name}[{i}] = {times[i]!r} follows "
                             f"{name}[{i - 1}] = {times[i - 1]!r}")
    return times


def _per_time(v, n: int, name: str) -> tuple[Vec3, ...]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != n:
        got = f"{len(v)}" if hasattr(v, "__len__") and not isinstance(v, (str, bytes)) else repr(v)
        raise SceneError(f"field '{name}' must hold one [x, y, z] per time ({n} times), got {got}")
    return tuple(_vec3(x, f"{name}[{i}]") for i, x in enumerate(v))


def read_csv(path: str, name: str) -> tuple[tuple[float, ...], tuple[Vec3, ...], tuple[Vec3, ...] | None]:
    """A path's keyframes from a CSV file: times, positions, and angles (None without those columns).
    Columns t, x, y, z[, rx, ry, rz]; a header line before the first row and lines starting with #
    are skipped; a SceneError naming the field, the file and the line where it is missing,
    unreadable or malformed."""
    if not os.path.isfile(path):
        raise SceneError(f"field '{name}': the path file '{path}' does not exist")
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            lines = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise SceneError(f"field '{name}': the path file '{path}' could not be read: {e}") from None
    rows, columns, first = [], None, True
    for number, cells in enumerate(lines, start=1):
        cells = [c.strip() for c in cells]
        if not any(cells) or cells[0].startswith("#"):
            continue
        where = f"field '{name}': '{path}' line {number}"
        header, first = first and _is_header(cells), False
        if header:
            continue
        if len(cells) not in (4, 7):
            raise SceneError(f"{where} has {len(cells)} columns; a path's rows have 4 (t, x, y, z) or 7 "
                             f"(t, x, y, z, rx, ry, rz), comma-separated")
        if columns is not None and len(cells) != columns:
            raise SceneError(f"{where} has {len(cells)} columns, the rows above {columns}")
        columns = len(cells)
        values = []
        for j, c in enumerate(cells, start=1):
            try:
                x = float(c)
            except ValueError:
                raise SceneError(f"{where}, column {j}: {c!r} is not a number") from None
            if not math.isfinite(x):
                raise SceneError(f"{where}, column {j}: {c!r} is not finite")
            values.append(x)
        if rows and not values[0] > rows[-1][1][0]:
            raise SceneError(f"{where}: time {values[0]!r} does not follow line {rows[-1][0]}'s "
                             f"{rows[-1][1][0]!r} (times must increase strictly)")
        rows.append((number, values))
    if len(rows) < 2:
        raise SceneError(f"field '{name}': '{path}' holds {len(rows)} keyframe row{'s' if len(rows) != 1 else ''}; "
                         f"a path needs at least 2")
    v = [r for _, r in rows]
    return (tuple(r[0] for r in v), tuple(tuple(r[1:4]) for r in v),
            tuple(tuple(r[4:7]) for r in v) if columns == 7 else None)


def _is_header(cells: list[str]) -> bool:
    try:
        float(cells[0])
    except ValueError:
        return True
    return False


_PARSERS = {"sinusoid": _sinusoid, "rotation": _rotation, "path": _path, "lift": _lift}
