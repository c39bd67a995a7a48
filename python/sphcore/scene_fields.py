"""The scene's fields, each declared once.

FIELDS is the one table of a scene file's keys: each Field gives the key's name (dotted inside a
sub-table: "dfsph.density_tolerance", "camera.position"), its type with the values it allows, its
default, its unit, the effect it is the parameter of (if any), its documentation, and how it feeds
the core (the _core.SceneConfig / FoamConfig attribute, and the conversion). Everything else that
knows a field is generated from it:

- the dataclasses Scene, Dfsph, Foam, WaterLook, Stage, Camera, Light and Block (scene.py, through
  dataclass_of): their fields, in table order, and defaults;
- the per-field validation (Field.check, check_table): type, range, choices; a SceneError naming the
  field, the value and what is allowed. Rules that relate fields are scene.py's named checks;
- the schema text (schema_text()): scene.py's docstring, `python -m sphcore.run --help`; and the
  documentation site's field reference (docs/hooks/generate.py, through doc_of and default_text);
- the core's parameters (core_config(), foam_config()), which solver.py hands to a backend.

The effects (EFFECTS) are the core's list (cpp/include/sphcore/effects.hpp: kEffectNames, as
_core.EFFECTS), each given its parameter here by the field whose `effect` names it.

API: FIELDS; field(name); fields_of(table) (a table's fields in order, "" the top level);
canonical(name, value) (an old option name as its new one); EFFECTS ({effect: (parameter, off)});
dataclass_of(table); check_table(obj, table, label); core_fields(), core_config(scene),
foam_config(foam); schema_text(); doc_of(field), default_text(field). A Field's type is one of
String, Bool, Number(*bounds, why), Integer(lo, hi), Choice(*choices, aliases), Vec3, Count3,
Interval, Table(optional), Custom; each type has check(value, name) (the value converted, or a
SceneError), describe() (its words in the schema) and hint (the dataclass annotation).
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import textwrap
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from . import _core
from . import motion as _motion
from . import obstacles as _obstacles
from .errors import SceneError

REQUIRED = object()  # the default of a field a table must give (a block's min, count, spacing)
_ABSENT = object()


# ---------------------------------------------------------------------------------------------
# Value types: each checks and converts a value (SceneError naming the field otherwise), says in
# words what it allows (for the schema text), and gives the dataclass annotation.


def _number(v, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise SceneError(f"field '{name}' must be a number, got {v!r}")
    v = float(v)
    if not math.isfinite(v):
        raise SceneError(f"field '{name}' must be finite, got {v!r}")
    return v


def _positive(v, name: str) -> float:
    v = _number(v, name)
    if v <= 0:
        raise SceneError(f"field '{name}' must be > 0, got {v!r}")
    return v


def _vec3(v, name: str) -> tuple[float, float, float]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3:
        raise SceneError(f"field '{name}' must be a list of 3 numbers, got {v!r}")
    return tuple(_number(x, f"{name}[{i}]") for i, x in enumerate(v))


def _is_integer(v) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, np.integer))


class String:
    hint = "str"

    def check(self, v, name):
        if not isinstance(v, str):
            raise SceneError(f"field '{name}' must be a string, got {v!r}")
        return v

    def describe(self):
        return "a string"


class Bool:
    hint = "bool"

    def check(self, v, name):
        if not isinstance(v, bool):
            raise SceneError(f"field '{name}' must be true or false, got {v!r}")
        return v

    def describe(self):
        return "true or false"


class _Bound:
    """One constraint on a number, written as the schema and the error messages say it:
    "> 0", ">= 0", or an interval "(0, 1]", "[0, 0.5)", "[-1, 0]"."""

    def __init__(self, text: str):
        self.text = text
        m = re.fullmatch(r"(>=?)\s*(\S+)", text)
        if m:
            self.lo, self.lo_open, self.hi, self.hi_open = float(m.group(2)), m.group(1) == ">", math.inf, True
            return
        m = re.fullmatch(r"([\[(])\s*([^,]+),\s*([^\])]+)([\])])", text)
        if not m:
            raise ValueError(f"not a bound: {text!r}")
        self.lo, self.lo_open = float(m.group(2)), m.group(1) == "("
        self.hi, self.hi_open = float(m.group(3)), m.group(4) == ")"

    def holds(self, v: float) -> bool:
        return (v > self.lo if self.lo_open else v >= self.lo) and (v < self.hi if self.hi_open else v <= self.hi)

    @property
    def words(self) -> str:
        return self.text if self.text[0] == ">" else f"in {self.text}"


class Number:
    """A finite number, converted to float, within each bound in turn (the last says the range;
    `why` follows it in the message: what the number is a fraction or factor of)."""
    hint = "float"

    def __init__(self, *bounds: str, why: str = ""):
        self.bounds = tuple(_Bound(b) for b in bounds)
        self.why = why

    def check(self, v, name):
        v = _number(v, name)
        for b in self.bounds:
            if not b.holds(v):
                why = f" {self.why}" if self.why and b is self.bounds[-1] else ""
                raise SceneError(f"field '{name}' must be {b.words}{why}, got {v!r}")
        return v

    def describe(self):
        return f"a number {self.bounds[-1].words}" if self.bounds else "a number"

    @property
    def hi(self) -> float:
        """The largest value allowed (inf if none)."""
        return min([b.hi for b in self.bounds], default=math.inf)


class Integer:
    hint = "int"

    def __init__(self, lo: int, hi: int | None = None, hi_text: str | None = None):
        self.lo, self.hi, self.hi_text = lo, hi, hi_text

    def range_text(self, lo: int | None = None) -> str:
        lo = self.lo if lo is None else lo
        return f">= {lo}" if self.hi is None else f"in [{lo}, {self.hi_text or self.hi}]"

    def check(self, v, name):
        if not _is_integer(v) or v < self.lo or (self.hi is not None and v > self.hi):
            raise SceneError(f"field '{name}' must be an integer {self.range_text()}, got {v!r}")
        return int(v)

    def describe(self):
        return f"an integer {self.range_text()}"


class Choice:
    """One of `choices`; an old name in `aliases` (old -> new) works as the new one."""
    hint = "str"

    def __init__(self, *choices: str, aliases: dict[str, str] | None = None):
        self.choices, self.aliases = choices, dict(aliases or {})

    def canonical(self, v):
        return self.aliases.get(v, v) if isinstance(v, str) else v

    def check(self, v, name):
        """The value as given (an old name stays the old name: compare through canonical())."""
        if self.canonical(v) not in self.choices:
            if not self.aliases:
                raise SceneError(f"field '{name}' must be one of {', '.join(self.choices)}, got {v!r}")
            old = {new: old for old, new in self.aliases.items()}
            legacy = ", ".join(old.get(c, c) for c in self.choices)
            raise SceneError(f"field '{name}' must be one of {legacy}, got {v!r} "
                             f"(or by the new names: {', '.join(self.choices)})")
        return v

    def describe(self):
        names = [f'"{c}"' for c in self.choices]
        text = " or ".join(names) if len(names) == 2 else "one of " + ", ".join(names)
        for old, new in self.aliases.items():
            text += f' ("{old}": the old name of "{new}")'
        return text


class Vec3:
    """Three numbers; with lo/hi, each within them (`what` then says so in the message). Optional:
    the field may be left out (None: the renderer chooses, as the field's doc says)."""

    def __init__(self, lo: float | None = None, hi: float | None = None, what: str = "", words: str = "[x, y, z]",
                 optional: bool = False, scalar: bool = False):
        self.lo, self.hi, self.what, self.words, self.optional = lo, hi, what, words, optional
        self.scalar = scalar  # a single number stands for three equal ones
        self.hint = "tuple[float, float, float] | None" if optional else "tuple[float, float, float]"

    def check(self, v, name):
        if v is None and self.optional:
            return None
        if self.scalar and not isinstance(v, bool) and isinstance(v, (int, float, np.integer, np.floating)):
            v = (v, v, v)
        out = _vec3(v, name)
        if self.lo == 0.0 and self.scalar and min(out) <= 0:  # a scale: each factor > 0
            raise SceneError(f"field '{name}' must be {self.what}, got {list(v)!r}")
        if (self.lo is not None and min(out) < self.lo) or (self.hi is not None and max(out) > self.hi):
            raise SceneError(f"field '{name}' must be {self.what}, got {list(v)!r}")
        return out

    def describe(self):
        return self.words


COLOR = dict(lo=0.0, hi=1.0, what="an RGB colour with components in [0, 1]", words="[r, g, b], each in [0, 1]")


class Count3:
    hint = "tuple[int, int, int]"

    def check(self, v, name):
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3:
            raise SceneError(f"field '{name}' must be a list of 3 integers, got {v!r}")
        for i, x in enumerate(v):
            if not _is_integer(x) or x < 1:
                raise SceneError(f"field '{name}[{i}]' must be an integer >= 1, got {x!r}")
        return tuple(int(x) for x in v)

    def describe(self):
        return "[nx, ny, nz], integers >= 1"


class Interval:
    """[min, max]: min >= lowest (min > lowest with lowest_open) and min < max (strict) or min <= max."""
    hint = "tuple[float, float]"

    def __init__(self, lowest: float = 0.0, lowest_open: bool = False, strict: bool = True):
        self.lowest, self.lowest_open, self.strict = lowest, lowest_open, strict

    def _words(self):
        bound = f"min {'>' if self.lowest_open else '>='} {self.lowest:g}"
        return f"{bound} and {'min < max' if self.strict else 'min <= max'}"

    def check(self, v, name):
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
            raise SceneError(f"field '{name}' must be a list [min, max] of 2 numbers, got {v!r}")
        lo, hi = (_number(x, f"{name}[{i}]") for i, x in enumerate(v))
        low_ok = lo > self.lowest if self.lowest_open else lo >= self.lowest
        if not low_ok or (hi <= lo if self.strict else hi < lo):
            raise SceneError(f"field '{name}' must be [min, max] with {self._words()}, got {list(v)!r}")
        return lo, hi

    def describe(self):
        return f"[min, max], {self._words()}"


class Table:
    """A sub-table ([name]): its fields are the table's entries "name.*"; the value is an instance of
    the dataclass generated for it (dataclass_of). Optional: None stands for no table."""

    def __init__(self, optional: bool = False):
        self.optional = optional
        self.name = ""  # set by Field

    @property
    def cls(self):
        return _CLASSES[self.name]

    @property
    def hint(self):
        return f"{self.cls.__name__} | None" if self.optional else self.cls.__name__

    def check(self, v, name):
        if v is None and self.optional:
            return None
        if not isinstance(v, self.cls):
            raise SceneError(f"field '{name}' must be a table, got {v!r}")
        return self.cls(**check_table(v, self.name, name))

    def describe(self):
        return f"a table [{self.name}]"


class Custom:
    """A field whose value is checked by its own function (value, name) -> value."""

    def __init__(self, check: Callable[[Any, str], Any], words: str, hint: str):
        self._check, self.words, self.hint = check, words, hint

    def check(self, v, name):
        return self._check(v, name)

    def describe(self):
        return self.words


# ---------------------------------------------------------------------------------------------
# The field


@dataclass(frozen=True)
class Field:
    """One scene field. `core` is the SceneConfig attribute it feeds ("foam.capacity": the
    FoamConfig's), `to_core(value, scene)` the conversion (default: the value itself) and
    `core_bits(value, scene)` the bits it adds to SceneConfig.effects. `effect` names the effect
    whose parameter it is, `off` the value that means the effect is off. `attr` is the dataclass
    attribute, where it differs from the key (blocks for [[block]]). A Table's default is its
    dataclass's default instance (an optional Table's, None), whatever `default` says."""
    name: str
    type: Any
    default: Any
    doc: str
    unit: str = ""
    effect: str | None = None
    off: Any = None
    core: str | None = None
    to_core: Callable[[Any, Any], Any] | None = None
    core_bits: Callable[[Any, Any], int] | None = None
    attr: str = ""

    def __post_init__(self):
        if not self.attr:
            object.__setattr__(self, "attr", self.leaf)
        if isinstance(self.type, Table):
            self.type.name = self.name

    @property
    def table(self) -> str:
        """The sub-table the field is in ("" for the top level)."""
        return self.name.rpartition(".")[0]

    @property
    def leaf(self) -> str:
        return self.name.rpartition(".")[2]

    def check(self, value, label: str | None = None):
        """The value checked and converted (SceneError naming `label`, default the field's name)."""
        return self.type.check(value, label or self.name)

    def canonical(self, value):
        """The value by its current name (an old name of a choice as the new one)."""
        return self.type.canonical(value) if isinstance(self.type, Choice) else value


# ---------------------------------------------------------------------------------------------
# Conversions to the core


def _effect_mask(listed, scene) -> int:
    return sum(_core.EFFECT_BITS.get(e, 0) for e in listed)


def _obstacle_shapes(obstacles, scene):
    # each moving obstacle's Motion, its path's rows after the previous paths' (solver.py hands the
    # core the table: motion.core_motions)
    motions, _ = _motion.core_motions([o.motion for o in obstacles])
    shapes = []
    for o, m in zip(obstacles, motions):
        shape = o.to_core()
        shape.motion = m
        shapes.append(shape)
    return shapes


def _mesh_or_motion_bits(obstacles, scene) -> int:
    # meshes' crossing test and moving bodies' terms (moving_obstacles.hpp), compiled in where a scene
    # has one: boxes and spheres at rest run their own tests alone
    heavy = any(o.shape == "mesh" or o.motion is not None for o in obstacles)
    return _core.EFFECT_BITS["meshes_or_motion"] if heavy else 0


def _tait_sound_speed(v, scene) -> float:
    return v if scene.equation_of_state == "tait" else 0.0


def _wall_bits(v, scene) -> int:
    # the box's faces sampled as an obstacle's are (solver.py): the core's boundary terms
    return _core.EFFECT_BITS["obstacles"] if field("wall_boundary").canonical(v) == "particles" else 0


def _pressure_force_bits(v, scene) -> int:
    # a form, not an effect, but compiled in by the same mask (effects.hpp: kMonaghanPressure)
    return _core.EFFECT_BITS["monaghan_pressure"] if field("pressure_force").canonical(v) == "monaghan" else 0


def _analytic_walls(v, scene) -> bool:
    return field("wall_boundary").canonical(v) == "analytic"


# ---------------------------------------------------------------------------------------------
# Custom checks


def _obstacle_list(v, name):
    if not isinstance(v, (list, tuple)):
        raise SceneError(f"field '{name}' must be a list of obstacles, got {v!r}")
    mesh_fields = {k: field(f"block.{k}") for k in _obstacles.MESH_FIELDS}  # a mesh body's as a mesh block's
    return tuple(_obstacles.parse(o, i, _vec3, _positive, mesh_fields) for i, o in enumerate(v))


def _block_list(v, name):
    if not isinstance(v, tuple) or not v:
        raise SceneError("a scene needs at least one [[block]] of particles (zero particles given)")
    for i, b in enumerate(v):
        if not isinstance(b, _CLASSES["block"]):
            raise SceneError(f"block[{i}] must be a Block, got {b!r}")
    return v


def _environment(v, name):
    if isinstance(v, str):
        if v and not os.path.isdir(v):
            raise SceneError(f"field '{name}' must be \"\" (the generated sky) or a folder of six cubemap "
                             f"images, or a list of six image paths; the folder {v!r} does not exist")
        return v
    if not isinstance(v, (list, tuple)) or len(v) != 6 or not all(isinstance(e, str) for e in v):
        raise SceneError(f"field '{name}' must be \"\", a folder, or a list of six image paths "
                         f"(+X -X +Y -Y +Z -Z), got {v!r}")
    for e in v:
        if not os.path.isfile(e):
            raise SceneError(f"field '{name}': the image {e!r} does not exist")
    return tuple(v)


def _as_given(v, name):
    return v  # checked by a rule of the whole scene (scene.py)


# ---------------------------------------------------------------------------------------------
# The table. Order: the dataclasses' field order; the schema text's.

F = Field
FIELDS: tuple[Field, ...] = (
    F("name", String(), "custom", "the scene's name (the output files are named after it)"),
    F("description", String(), "", "what the scene shows"),
    F("precision", Choice("float32", "float64"), "float32", "the solver's floating-point precision"),
    F("rest_density", Number("> 0"), 1000.0, "rho0, the fluid's density at rest", "kg/m^3", core="rest_density"),
    F("gas_constant", Number("> 0"), 200.0,
      "k of the linear equation of state p = k (rho - rho0); unused with pressure_solver = \"dfsph\"",
      "m^2/s^2", core="gas_constant"),
    F("equation_of_state", Choice("linear", "tait"), "linear",
      "the pressure from the density: \"linear\", p = k (rho - rho0) (k = gas_constant); \"tait\", "
      "p = B ((rho / rho0)^7 - 1), B = rho0 c0^2 / 7 (c0 = sound_speed), stiffer the more it is compressed"),
    F("sound_speed", Number(), 0.0,
      "Tait's c0: > 0 with equation_of_state = \"tait\", and given only with it (0: not given). "
      "c0 = v_max / sqrt(eta) holds the density error near eta (10 v_max for 1%, v_max the flow's "
      "largest speed, e.g. sqrt(2 g H))", "m/s", core="tait_sound_speed", to_core=_tait_sound_speed),
    F("viscosity", Number(">= 0"), 3.5, "mu, the dynamic viscosity (Mueller et al. 2003, eq. 14)", "Pa s",
      effect="viscosity", off=0.0, core="viscosity"),
    F("particle_mass", Number("> 0"), 0.001, "m, each particle's mass", "kg", core="particle_mass"),
    F("smoothing_radius", Number("> 0"), 0.02, "h, the kernels' support radius", "m", core="smoothing_radius"),
    F("time_step", Number("> 0"), 0.0005,
      "dt: the step (time_stepping = \"fixed\"), or the largest step (\"adaptive\")", "s", core="time_step"),
    F("time_stepping", Choice("fixed", "adaptive"), "fixed",
      "\"fixed\": every step time_step; \"adaptive\": each step the smallest of the CFL limit "
      "cfl_factor h / (c (1 + 1.2 artificial_viscosity) + v_max) (c = sqrt(gas_constant), or Tait's "
      "sound_speed; DFSPH's has no c), the viscous limit viscous_factor h^2 rest_density / viscosity, "
      "the force limit force_factor sqrt(h / a_max), and time_step",
      core="adaptive", to_core=lambda v, scene: v == "adaptive"),
    F("cfl_factor", Number("> 0", "(0, 1]"), 0.4, "the CFL limit's factor (time_stepping)", core="cfl_factor"),
    F("viscous_factor", Number("> 0", "(0, 1]"), 0.125, "the viscous limit's factor (time_stepping)",
      core="viscous_factor"),
    F("force_factor", Number("> 0", "(0, 1]"), 0.25, "the force limit's factor (time_stepping)",
      core="force_factor"),
    F("dt_check", Choice("error", "warn"), "error",
      "a fixed time_step beyond the CFL or viscous limit: \"error\" stops before the run starts, "
      "\"warn\" warns with the limit and runs"),
    F("gravity", Vec3(), (0.0, -9.81, 0.0), "the acceleration of gravity", "m/s^2",
      effect="gravity", off=(0.0, 0.0, 0.0), core="gravity"),
    F("walls", Bool(), True, "the box walls act on particles", core="walls"),
    F("wall_damping", Number("[-1, 0]", why="(a factor on the wall-normal velocity)"), -0.3,
      "the factor on the wall-normal velocity of a particle put back on a wall (or an obstacle's surface)",
      core="wall_damping"),
    F("wall_boundary", Choice("clamp", "analytic", "particles", aliases={"seed": "clamp"}), "clamp",
      "how the fluid beside a wall feels it (needs walls = true): \"clamp\": the walls only put a "
      "particle back on the face and damp its normal velocity, so the fluid within h of a wall lacks "
      "neighbours, looks thin and packs closer; \"analytic\": each face within h also adds the poly6 "
      "share of rest-density fluid filling the half-space beyond it to the density, and its mirrored "
      "pressure pushes (core stages.hpp); \"particles\": boundary particles on the faces, sampled and "
      "weighted as the obstacles' (Akinci et al. 2012; costs the obstacles' boundary terms)",
      core="analytic_walls", to_core=_analytic_walls, core_bits=_wall_bits),
    F("pressure_force", Choice("average", "monaghan", aliases={"seed": "average"}), "average",
      "the pressure force's form: \"average\": Mueller et al. 2003's m (p_i + p_j) / (2 rho_j) grad W, "
      "the average of the two pressures, which inside the fluid is half the pressure gradient (the "
      "fluid moves as with gas constant k / 2, and a resting tank's pressure grows as 2 rho g d); "
      "\"monaghan\": Monaghan 1992's rho_i m (p_i / rho_i^2 + p_j / rho_j^2) grad W, the full gradient",
      core_bits=_pressure_force_bits),
    F("pressure_solver", Choice(*_core.PRESSURE_SOLVERS), "wcsph",  # the core's registry (pressure_solver.hpp)
      "\"wcsph\": the pressure from the equation of state (weakly compressible); \"dfsph\": Bender & "
      "Koschier's divergence-free SPH, which each step solves for the pressures that hold the density "
      "at rest_density (core dfsph.hpp). With it, gas_constant is unused, equation_of_state = \"tait\" "
      "and pressure_force = \"monaghan\" are refused (its pressure force is its own symmetric form), "
      "the pressure never pulls (as with clamp_negative_pressure), and the CFL limit has no speed of "
      "sound (cfl_factor h / v_max), so its steps can be far longer",
      core="pressure_solver"),
    F("dfsph", Table(), None, "DFSPH's settings (read only with pressure_solver = \"dfsph\")"),
    F("dfsph.density_tolerance", Number("[0, 1)", why="(a mean relative density error)"), 1e-3,
      "the mean predicted density error, relative to rest_density, at which the density solve stops "
      "(0: always max_iterations). The accuracy sweep runs 0.01 to 0.0001 (docs: Accuracy)",
      core="dfsph_density_tolerance"),
    F("dfsph.divergence_tolerance", Number("[0, 1)", why="(a mean relative density error)"), 1e-3,
      "the same for the divergence solve: the mean density gain over a step from the velocity's "
      "divergence, relative to rest_density", core="dfsph_divergence_tolerance"),
    F("dfsph.max_iterations", Integer(1, 10000), 100,
      "iterations each solve may take a step (the density solve takes at least 2, the divergence 1)",
      core="dfsph_max_iterations"),
    F("dfsph.divergence_free", Bool(), True,
      "true: the divergence solve at each step's start; false: the density solve alone",
      core="dfsph_divergence_free"),
    F("dfsph.recompression", Number("[0, 1]", why="(a fraction of the density deficit a step)"), 0.03,
      "the fraction of a particle's density deficit (rho0 - rho_i, where positive) the divergence "
      "solve lets it regain in a step (0: none, so a fluid the density solve expanded stays expanded; "
      "1, all of it, makes a resting tank erupt: bench/NOTES.md, \"DFSPH: what its solves cost, and "
      "what it took to make them stable\")", core="dfsph_recompression"),
    F("box_min", Vec3(), (0.0, 0.0, 0.0), "the box's lower corner", "m", core="box_min"),
    F("box_max", Vec3(), (1.0, 1.0, 1.0), "the box's upper corner, above box_min on every axis", "m",
      core="box_max"),
    F("clamp_negative_pressure", Bool(), False,
      "true: no negative pressure (p = max(k (rho - rho0), 0)), against the tensile instability",
      core="clamp_negative_pressure"),
    F("effects", Custom(_as_given, "a list of effect names", "tuple[str, ...] | None"), None,
      "", core="effects", to_core=_effect_mask),  # doc: _effects_doc(), from EFFECTS
    F("artificial_viscosity", Number("[0, 1]"), 0.0,
      "Monaghan 1992's alpha: a viscous pressure alpha c h |v.r| / ((r^2 + 0.01 h^2) rho) between "
      "approaching pairs that keeps runs without physical viscosity, with a stiff equation of state, "
      "or with few particles from gaining energy", effect="artificial_viscosity", off=0.0,
      core="artificial_viscosity"),
    F("xsph", Number("[0, 1]"), 0.0,
      "XSPH's epsilon (Monaghan 1989): particles move with their velocity plus epsilon times the "
      "kernel-weighted mean of their neighbours' velocity differences, keeping them ordered",
      effect="xsph", off=0.0, core="xsph"),
    F("surface_tension", Number(">= 0"), 0.0,
      "Akinci et al. 2013's gamma: cohesion between neighbours and a force against the surface's "
      "curvature, so that a free blob pulls itself round; use with clamp_negative_pressure = true (the "
      "linear equation of state's negative pressure is a cohesion of its own). Its strength in N/m "
      "depends on the resolution: bench/NOTES.md, \"Surface tension: what its gamma is in N/m\"",
      effect="surface_tension", off=0.0, core="surface_tension"),
    F("check_every", Integer(1, 2**31, hi_text="2^31"), 100,
      "CUDA: steps between checks for a non-finite state", core="check_every"),
    F("separate_coincident", Bool(), True,
      "true: particles given at exactly one position are nudged apart (by about 1e-3 h) when the state "
      "is set; false keeps them coincident"),
    F("jitter", Number("[0, 0.5)", why="(a fraction of the spacing)"), 0.0,
      "random displacement of the initial lattice, a fraction of its spacing"),
    F("seed", Integer(0), 0, "the seed of that jitter's random numbers"),
    F("block", Custom(_block_list, "one or more tables [[block]]", "tuple[Block, ...]"), (),
      "blocks of particles on a cubic lattice", attr="blocks"),
    F("block.min", Vec3(), REQUIRED, "the first particle's position", "m"),
    F("block.count", Count3(), REQUIRED, "particles along each axis"),
    F("block.spacing", Number("> 0"), REQUIRED, "the lattice's spacing", "m"),
    F("block.velocity", Vec3(), (0.0, 0.0, 0.0), "the particles' initial velocity", "m/s"),
    F("block.shape", Choice("box", "ball", "mesh"), "box",
      "\"box\": the whole lattice; \"ball\": its points inside the ellipsoid inscribed in the block's "
      "cells (a drop); \"mesh\": the lattice of `spacing` inside a closed triangle mesh (`mesh`; then "
      "min and count come from it and are not given)"),
    F("block.mesh", String(), "",
      "shape = \"mesh\": the mesh file (.obj, .stl or .ply), relative to the scene file; it must be closed "
      "(watertight). Its points are placed by scale, then rotation, then translation, and the fluid is "
      "the lattice points inside it, in cells from its lower bound"),
    F("block.scale", Vec3(lo=0.0, what="a factor > 0, or three (x, y, z)", words="a number, or [sx, sy, sz]",
                          scalar=True), (1.0, 1.0, 1.0),
      "shape = \"mesh\": the factor on the mesh's coordinates (the file's units to metres), or one per axis"),
    F("block.rotation", Vec3(), (0.0, 0.0, 0.0),
      "shape = \"mesh\": the mesh's rotation about x, then y, then z (after the scale)", "degrees"),
    F("block.translation", Vec3(), (0.0, 0.0, 0.0), "shape = \"mesh\": the mesh's shift (after the rotation)", "m"),
    F("obstacle", Custom(_obstacle_list, "tables [[obstacle]]", "tuple[_obstacles.Obstacle, ...]"), (),
      "solid boxes, spheres and triangle meshes, at rest or on a prescribed motion (sphcore/obstacles.py "
      "and sphcore/motion.py say how)", attr="obstacles",
      effect="obstacles", off=(), core="obstacles", to_core=_obstacle_shapes, core_bits=_mesh_or_motion_bits),
    F("obstacle_spacing", Number(">= 0", why="(0: half the smoothing radius)"), 0.0,
      "the spacing of the obstacles' (and wall_boundary = \"particles\"' walls') boundary particles; "
      "0: half the smoothing radius", "m"),
    F("foam", Table(optional=True), None,
      "diffuse spray, foam and air bubbles (Ihmsen et al. 2012; core foam.hpp), emitted where the "
      "fluid traps air or breaks into crests and moves fast; no table: no foam (with the effect "
      "\"foam\" listed, the defaults)", effect="foam", off=None),
    F("foam.trapped_air", Interval(), (5.0, 20.0),
      "the trapped-air potential sum_j |v_ij| (1 - v^_ij . x^_ij) (1 - r_ij / h) over which the "
      "emission ramps from 0 to 1", "m/s", core="foam.trapped_air"),
    F("foam.wave_crest", Interval(), (2.0, 8.0),
      "the wave-crest potential over which the emission ramps: the surface's convex curvature, "
      "sum_j (1 - n^_i . n^_j) (1 - r_ij / h), where it moves outwards", core="foam.wave_crest"),
    F("foam.speed", Interval(), (0.5, 2.0),
      "the speeds whose kinetic energies m v^2 / 2 ramp the emission from 0 to 1", "m/s", core="foam.speed"),
    F("foam.trapped_air_rate", Number(">= 0"), 2000.0,
      "diffuse particles a fluid particle emits per second at full trapped-air potential", "1/s",
      core="foam.trapped_air_rate"),
    F("foam.wave_crest_rate", Number(">= 0"), 2000.0,
      "the same at full wave-crest potential", "1/s", core="foam.wave_crest_rate"),
    F("foam.lifetime", Interval(lowest_open=True, strict=False), (1.0, 3.0),
      "each diffuse particle's lifetime, uniform between them", "s", core="foam.lifetime"),
    F("foam.buoyancy", Number(">= 0"), 10.0,
      "a bubble's rise, -buoyancy g; with drag, its terminal speed relative to the fluid is "
      "buoyancy |g| time_step / drag", core="foam.buoyancy"),
    F("foam.drag", Number("[0, 1]", why="(a fraction per step)"), 0.5,
      "a bubble's pull towards the fluid's velocity, a fraction per step", core="foam.drag"),
    F("foam.surface_normal_min", Number("> 0"), 0.2,
      "|n| (h sum_j m / rho_j grad W) from which a particle counts as at the surface, for the crests",
      core="foam.surface_normal_min"),
    F("foam.spray_below", Integer(0, 10**6), 6,
      "fluid neighbours within h below which a diffuse particle is spray (ballistic)",
      core="foam.spray_below"),
    F("foam.bubble_above", Integer(0, 10**6), 20,
      "fluid neighbours within h above which it is a bubble (between the two: foam, carried by the "
      "surface); at least spray_below", core="foam.bubble_above"),
    F("foam.capacity", Integer(1, 2**28), 262144,
      "diffuse particles at most; beyond, none are emitted", core="foam.capacity"),
    F("panel", Custom(_as_given, "2 to 4 tables [[panel]]", "tuple[dict, ...]"), (),
      "each a set of changes to this scene (e.g. viscosity = 0.5): the CLI runs them side by side, left "
      "to right, in one video; they share the clock, camera, light, particles and obstacles",
      attr="panels"),
    F("camera", Table(), None, "the renderer's camera"),
    F("camera.position", Vec3(optional=True), None,
      "where the camera is. Give it with target for a fixed camera; leave both out and the camera frames "
      "the scene (the box and the fluid, from a three-quarter view above the front, fitted to the image). "
      "The starting point's camera is position = [2, 1, 0.5], target = [0.5, 0.5, 0.5] "
      "(`python -m sphcore.run --camera seed`)", "m"),
    F("camera.target", Vec3(optional=True), None, "the point it looks at (not its position); with position", "m"),
    F("camera.up", Vec3(), (0.0, 1.0, 0.0), "the image's up direction (not along the view)"),
    F("camera.fov_deg", Number("(0, 180)"), 45.0, "the vertical field of view", "degrees"),
    F("camera.near", Number("> 0"), 0.01, "the near clipping distance", "m"),
    F("camera.far", Number(), 100.0, "the far clipping distance, beyond near", "m"),
    F("light", Table(), None, "the renderer's point light"),
    F("light.position", Vec3(optional=True), None,
      "where it is; left out: above the scene, on the camera's side (the starting point's light is at "
      "[0, 0, 0])", "m"),
    F("light.color", Vec3(**COLOR), (1.0, 1.0, 1.0), "its colour"),
    F("water_color", Vec3(**COLOR), (0.2, 0.6, 1.0), "the fluid's colour"),
    F("environment_reflections", Bool(), True,
      "true: the water reflects and refracts the environment (Schlick-mixed); false: lighting only, "
      "and the renderer's particle program then has no cubemap terms at all"),
    F("environment", Custom(_environment, "\"\", a folder, or a list of six image paths", "str | tuple[str, ...]"),
      "",
      "the renderer's cubemap: \"\" (generated sky, sun and ground), a folder of six face images "
      "(px/nx/py/ny/pz/nz, posx/negx/..., or right/left/top/bottom/front/back, .png or .jpg), or a list "
      "of six image paths in the order +X -X +Y -Y +Z -Z; relative to the scene file"),
    F("look", Choice("spheres", "water"), "spheres",
      "how the renderer draws the fluid: \"spheres\": translucent sphere impostors; \"water\": "
      "screen-space fluid, one smoothed surface that refracts, absorbs and reflects (sphcore/render.py "
      "says pass by pass). With \"water\", environment_reflections = false leaves the environment's "
      "reflection out (the light's highlight stays)"),
    F("water_look", Table(), None, "the \"water\" look's settings (read only when look = \"water\")"),
    F("water_look.depth_filter", Choice("narrow_range", "bilateral"), "narrow_range",
      "how the surface is smoothed from the spheres' depth: \"narrow_range\" (Truong & Yuksel 2018) or "
      "\"bilateral\""),
    F("water_look.depth_filter_iterations", Integer(0, 20), 3,
      "passes of that filter (0: the unsmoothed sphere surface)"),
    F("water_look.depth_filter_radius", Number("> 0", "(0, 20]", why="(particle radii)"), 3.0,
      "the filter's radius (a world size, projected to pixels at each pixel's depth)", "particle radii"),
    F("water_look.absorption",
      Vec3(lo=0.0, what="3 coefficients >= 0 [1/m] (red, green, blue)", words="[r, g, b], each >= 0"),
      (8.0, 2.5, 0.5),
      "Beer-Lambert absorption coefficients of red, green, blue: light through d metres of water keeps "
      "exp(-absorption d) (the default, some 20 times pure water's, makes a tank a few decimetres deep "
      "read as blue)", "1/m"),
    F("stage", Table(), None, "what the renderer draws around the fluid, in both looks"),
    F("stage.tank", Bool(), True,
      "true: the box (box_min..box_max) drawn as an open-topped tank of thin glass: its far walls "
      "behind the fluid (the water look refracts them), its near walls over it, each reflecting the "
      "environment by Fresnel; false: no tank, and no tank pass at all"),
    F("stage.tank_rim_fraction", Number("[0, 1]", why="(a fraction of the box's height)"), 0.02,
      "the height of the tank's darker bottom rim (a tinted band round its walls, from the floor up), "
      "as a fraction of the box's height (0: no rim)"),
    F("stage.floor", Bool(), True,
      "true: a tiled floor under the box (tiles of a round size in metres, for scale) that fades into "
      "the environment, with the fluid's contact shadow; false: no floor, and no floor or shadow pass"),
    F("stage.shadow", Number("[0, 1]"), 0.6,
      "the contact shadow's strength: the floor's light under a deep column of fluid is (1 - shadow) "
      "of its own, softer and fainter under fluid higher above it (0: no shadow, and no shadow pass)"),
)
del F

_BY_NAME = {f.name: f for f in FIELDS}
_CLASSES: dict[str, type] = {}  # the dataclass of each table ("" the scene), as dataclass_of makes them


def field(name: str) -> Field:
    """The field of this (dotted) name."""
    return _BY_NAME[name]


def fields_of(table: str = "") -> tuple[Field, ...]:
    """The fields of a table ("": the top level), in order."""
    return tuple(f for f in FIELDS if f.table == table)


def canonical(name: str, value):
    """A field's value by its current name (an old name of a choice as the new one)."""
    return field(name).canonical(value)


def _effects() -> dict[str, tuple[str, Any]]:
    """Each effect the core lists (_core.EFFECTS, in its order): its parameter (the dataclass
    attribute of the field whose effect it is) and the value that means off."""
    params = {f.effect: (f.attr, f.off) for f in FIELDS if f.effect}
    names = [name for name, _ in _core.EFFECTS]
    if set(names) != set(params):
        raise ImportError(f"the core's effects {names} and the scene fields' {sorted(params)} differ: each "
                          "effect of cpp/include/sphcore/effects.hpp needs a field of scene_fields.py")
    return {name: params[name] for name in names}


EFFECTS = _effects()


# ---------------------------------------------------------------------------------------------
# Generated: dataclasses, validation


def dataclass_of(table: str):
    """A class decorator: the table's fields (in order, with their defaults) added to the class, made
    a frozen dataclass. A sub-table field's default is its own dataclass's default instance (the
    sub-table's class must be made first); an optional one's, None."""
    def make(cls):
        annotations = {}
        for f in fields_of(table):
            annotations[f.attr] = f.type.hint
            if f.default is not REQUIRED:
                setattr(cls, f.attr, _dataclass_field(f))
        cls.__annotations__ = annotations
        made = dataclasses.dataclass(frozen=True)(cls)
        _CLASSES[table] = made
        return made
    return make


def _dataclass_field(f: Field):
    if isinstance(f.type, Table):
        return dataclasses.field(default=None) if f.type.optional else dataclasses.field(default_factory=f.type.cls)
    return dataclasses.field(default=f.default)


def check_table(obj, table: str, label: str | None = None) -> dict:
    """Each field of `table` on `obj` checked and converted, by attribute; errors name the field as
    `label`.leaf (default: the table's name)."""
    prefix = (table if label is None else label) + "." if table else ""
    return {f.attr: f.check(getattr(obj, f.attr), prefix + f.attr) for f in fields_of(table)}


# ---------------------------------------------------------------------------------------------
# Generated: the core's parameters


def _value(scene, f: Field):
    obj = scene
    for part in f.table.split(".") if f.table else ():
        obj = getattr(obj, field(part).attr if part in _BY_NAME else part)
        if obj is None:
            return _ABSENT
    return getattr(obj, f.attr)


def _assign(obj, path: str, value) -> None:
    *parents, last = path.split(".")
    for p in parents:
        obj = getattr(obj, p)
    setattr(obj, last, value)


def core_fields() -> tuple[Field, ...]:
    """The fields that feed the core: through an attribute of SceneConfig (or FoamConfig), or bits of its
    effects mask."""
    return tuple(f for f in FIELDS if f.core or f.core_bits)


def core_config(scene) -> "_core.SceneConfig":
    """The scene's parameters as the core takes them: every field with a `core` attribute, converted,
    and the bits of the effects mask (the obstacles' boundary particles are solver.py's: sampled)."""
    c = _core.SceneConfig()
    bits = 0
    for f in core_fields():
        value = _value(scene, f)
        if value is _ABSENT:  # a field of an absent table ([foam]): the core's defaults
            continue
        if f.core:
            _assign(c, f.core, f.to_core(value, scene) if f.to_core else value)
        if f.core_bits:
            bits |= f.core_bits(value, scene)
    c.effects |= bits
    return c


def foam_config(foam) -> "_core.FoamConfig":
    """A [foam] table's values as the core's FoamConfig."""
    c = _core.FoamConfig()
    for f in fields_of("foam"):
        setattr(c, f.core.removeprefix("foam."), getattr(foam, f.attr))
    return c


# ---------------------------------------------------------------------------------------------
# Generated: the schema text

_NAME_WIDTH = 27


def default_text(f: Field) -> str:
    """A field's default as a scene file writes it ("required" for a field a table must give; "" for
    none: a sub-table, an array of tables, effects inferred from their parameters)."""
    v = f.default
    if v is REQUIRED:
        return "required"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(f"{x:g}" for x in v) + "]" if v else ""
    if isinstance(v, float):
        return f"{v:g}"
    return "" if v is None else str(v)


def _effects_doc() -> str:
    params = ", ".join(f'"{e}" ({_key_of(attr)})' for e, (attr, _) in EFFECTS.items())
    return ("the effects the scene simulates, from " + params + "; the solver is compiled for each set, "
            "so an effect that is not listed costs nothing. A parameter of an effect not listed must be "
            "off (0). Without this field: the effects whose parameters are not off. (replace() adds "
            "the effects it turns on.)")


def doc_of(f: Field) -> str:
    """What a field means, as the schema and the docs say it (the effects' list: generated from
    EFFECTS)."""
    return _effects_doc() if f.name == "effects" else f.doc


def _key_of(attr: str) -> str:
    """A top-level attribute's key in a scene file, as the schema names it."""
    f = next(f for f in fields_of("") if f.attr == attr)
    return {"obstacle": "the [[obstacle]] tables", "foam": "the [foam] table"}.get(f.name, f.name)


def _entry(f: Field) -> str:
    if isinstance(f.type, Table):
        head = f"[{f.name}]"
    elif f.name in ("block", "obstacle", "panel"):  # arrays of tables
        head = f"[[{f.name}]]"
    else:
        head = f.leaf
    arrays = ("block", "obstacle", "panel")
    what = [] if isinstance(f.type, Table) or f.name in arrays else [f.type.describe()]
    if f.unit:
        what.append(f"[{f.unit}]")
    default = default_text(f)
    if default and not isinstance(f.type, Table) and f.name not in arrays:
        what.append("(required)" if f.default is REQUIRED else f"(default {default})")
    doc = doc_of(f)
    text = " ".join(what) + (": " if what else "") + doc
    return _wrap("    " * (1 + f.name.count(".")) + head, text)


def _wrap(lead: str, text: str, width: int = 100) -> str:
    pad = " " * (4 + _NAME_WIDTH)
    if len(lead) >= len(pad) - 1:
        return lead + "\n" + textwrap.fill(text, width, initial_indent=pad, subsequent_indent=pad, break_on_hyphens=False)
    return textwrap.fill(text, width, initial_indent=lead.ljust(len(pad)), subsequent_indent=pad,
                         break_on_hyphens=False)


def schema_text() -> str:
    """Every scene field, one entry each, in the table's order: its key (sub-tables indented under
    their [table]), what it allows, its unit and default, and what it means."""
    return "\n".join(_entry(f) for f in FIELDS) + "\n"
