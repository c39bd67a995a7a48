"""Scenes: what to simulate. Loaded from TOML (built-in names or paths), validated field by field.

Each field is declared once, in sphcore/scene_fields.py (its type, default, allowed values, unit,
effect, documentation and core parameter); the dataclasses below take their fields from there, and
the schema that follows is generated from it. Rules that relate fields are the named checks at the
end of this module (_RULES).

Schema (SI units). A scene file's keys:

"""

from __future__ import annotations

import dataclasses
import os
import re
import tomllib
from importlib import resources
from typing import Any

import numpy as np

from . import _core
from . import geometry as _geometry
from . import obstacles as _obstacles
from . import scene_fields as _fields
from .errors import SceneError

__doc__ += _fields.schema_text()

# The effects a scene can list (the core's list, _core.EFFECTS): each one's parameter and the value
# that means off. The compiled ones are in the solver's mask (_core.EFFECT_BITS, effects.hpp).
EFFECTS = _fields.EFFECTS


def _is_off(value, off) -> bool:
    if off is None:
        return value is None
    try:
        return bool(np.all(np.asarray(value, dtype=float) == np.asarray(off, dtype=float)))
    except (TypeError, ValueError):
        return False  # not a number: validation reports it


def _choices(name: str) -> tuple[str, ...]:
    return _fields.field(name).type.choices


PRECISIONS = _choices("precision")
BLOCK_SHAPES = _choices("block.shape")
LOOKS = _choices("look")
DEPTH_FILTERS = _choices("water_look.depth_filter")
MAX_DEPTH_FILTER_ITERATIONS = _fields.field("water_look.depth_filter_iterations").type.hi
MAX_DEPTH_FILTER_RADIUS = _fields.field("water_look.depth_filter_radius").type.hi  # particle radii
WALL_BOUNDARIES = _choices("wall_boundary")
PRESSURE_FORCES = _choices("pressure_force")
PRESSURE_SOLVERS = _choices("pressure_solver")
EQUATIONS_OF_STATE = _choices("equation_of_state")
MAX_DIFFUSE = _fields.field("foam.capacity").type.hi
MAX_DFSPH_ITERATIONS = _fields.field("dfsph.max_iterations").type.hi


@_fields.dataclass_of("block")
class Block:
    """A block of particles ([[block]]): min, count, spacing, velocity, shape."""

    @property
    def n_particles(self) -> int:
        """Particles in the block (for a ball, those inside its ellipsoid; for a mesh, inside it)."""
        return self.count[0] * self.count[1] * self.count[2] if self.shape == "box" else len(self.lattice())

    def lattice(self) -> np.ndarray:
        """The block's particle positions (float64, (n, 3), x fastest): its whole lattice, or for
        shape "ball" the points inside the ellipsoid inscribed in its cells (semi-axis
        count * spacing / 2 along each axis, so that a ball holds its own volume's worth), or for
        shape "mesh" the points of its lattice inside its mesh (sphcore.geometry)."""
        if self.shape == "mesh":
            return np.array(_geometry.mesh_block_lattice(self.mesh, self.scale, self.rotation, self.translation,
                                                         self.spacing, "block.mesh"))
        axes = [self.min[a] + self.spacing * np.arange(self.count[a]) for a in range(3)]
        z, y, x = np.meshgrid(axes[2], axes[1], axes[0], indexing="ij")
        points = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
        if self.shape == "ball":
            centre = np.asarray(self.min) + 0.5 * self.spacing * (np.asarray(self.count) - 1)
            semi = 0.5 * self.spacing * np.asarray(self.count, dtype=float)
            points = points[(((points - centre) / semi) ** 2).sum(axis=1) <= 1.0]
        return points

    @property
    def max(self) -> tuple[float, float, float]:
        """The last lattice point's position, min + spacing * (count - 1) on each axis [m]."""
        return tuple(self.min[a] + self.spacing * (self.count[a] - 1) for a in range(3))


@_fields.dataclass_of("camera")
class Camera:
    """The renderer's camera (the [camera] table)."""


@_fields.dataclass_of("light")
class Light:
    """The renderer's point light (the [light] table)."""


@_fields.dataclass_of("foam")
class Foam:
    """The foam effect's parameters (the [foam] table; the module docstring says what each means)."""

    def to_core(self) -> "_core.FoamConfig":
        return _fields.foam_config(self)


@_fields.dataclass_of("water_look")
class WaterLook:
    """The "water" look's settings (the [water_look] table; the module docstring says what each means)."""


@_fields.dataclass_of("stage")
class Stage:
    """What the renderer draws around the fluid (the [stage] table): the glass tank, the floor and the
    fluid's contact shadow on it."""


@_fields.dataclass_of("dfsph")
class Dfsph:
    """DFSPH's settings (the [dfsph] table; the module docstring says what each means)."""


@_fields.dataclass_of("")
class Scene:
    """A scene: every scene field as an attribute (the tables as their own dataclasses: dfsph,
    foam, camera, light, water_look; the arrays as tuples: blocks, obstacles, panels), validated
    when made. The fields, their types, defaults and meanings are the module docstring's schema
    (and the documentation's scene field reference), both generated from
    sphcore.scene_fields.FIELDS. Make one with load_scene() or scene_from_toml(), change one
    with replace(); a bad value raises SceneError naming the field, the value and what is
    allowed."""

    def __post_init__(self):
        _validate(self)

    @property
    def n_particles(self) -> int:
        """Particles of all the blocks."""
        return sum(b.n_particles for b in self.blocks)

    def replace(self, **changes: Any) -> "Scene":
        """A changed copy, validated. Fields take the same values as in a scene file. Unless the
        changes give `effects`, an effect whose parameter they turn on is added to the scene's."""
        if "effects" not in changes:
            turned_on = [e for e, (param, off) in EFFECTS.items()
                         if param in changes and not _is_off(changes[param], off) and e not in self.effects]
            changes = {**changes, "effects": tuple(self.effects) + tuple(turned_on)}
        return _from_mapping({**_to_mapping(self), **changes}, where="replace()")

    def to_toml(self) -> str:
        """The scene as a scene file: load_scene() of it gives an equal scene."""
        lines = []
        for f in _fields.fields_of(""):
            value = getattr(self, f.attr)
            if f.attr in _TABLES or f.attr in ("blocks", "obstacles", "panels"):
                continue
            if f.attr == "environment" and value == "":
                continue
            lines.append(f"{f.name} = {_toml_value(value)}")
        for name, cls in _TABLES.items():
            sub = getattr(self, name)
            if sub is None or (sub == cls() and not _written_at_default(self, name)):
                continue
            lines.append(f"\n[{name}]")
            lines += [f"{g.name} = {_toml_value(getattr(sub, g.name))}" for g in dataclasses.fields(sub)
                      if getattr(sub, g.name) is not None]  # None: left out (TOML has no null)
        for b in self.blocks:
            lines.append("\n[[block]]")
            # a mesh block's min and count are its mesh's; the other shapes' mesh fields are unread
            skip = _LATTICE_FIELDS if b.shape == "mesh" else _MESH_BLOCK_FIELDS
            lines += [f"{g.name} = {_toml_value(getattr(b, g.name))}" for g in dataclasses.fields(b) if g.name not in skip]
        for o in self.obstacles:
            lines.append("\n[[obstacle]]")
            lines += o.to_toml()
        for panel in self.panels:
            lines.append("\n[[panel]]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in panel.items()]
        return "\n".join(lines) + "\n"

    def panel_scenes(self) -> list["Scene"]:
        """The scenes shown side by side, left to right: each panel's changes to this scene; this
        scene alone when it has no panels."""
        if not self.panels:
            return [self]
        return [self.replace(panels=(), **panel) for panel in self.panels]

    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities (float64, shape (n, 3)) of the scene's blocks."""
        xs, vs = [], []
        for b in self.blocks:
            xs.append(b.lattice())
            vs.append(np.broadcast_to(np.asarray(b.velocity, float), (len(xs[-1]), 3)))
        positions = np.concatenate(xs)
        velocities = np.array(np.concatenate(vs))
        if self.jitter > 0:
            rng = np.random.default_rng(self.seed)
            spacing = np.concatenate([np.full(b.n_particles, b.spacing) for b in self.blocks])
            positions += rng.uniform(-self.jitter, self.jitter, positions.shape) * spacing[:, None]
        if self.walls:  # jitter, and rounding of a block that ends on a face
            np.clip(positions, self.box_min, self.box_max, out=positions)
        return positions, velocities


# the sub-tables ([name]) by attribute, and their dataclasses
_TABLES = {f.attr: f.type.cls for f in _fields.fields_of("") if isinstance(f.type, _fields.Table)}


def _written_at_default(scene: Scene, table: str) -> bool:
    """Whether to_toml writes a sub-table that holds its defaults: those a scene reads (the water
    look's with look = "water", DFSPH's with pressure_solver = "dfsph"; the camera, the light and a foam table always)."""
    if table == "water_look":
        return scene.look == "water"
    if table == "dfsph":
        return scene.pressure_solver == "dfsph"
    return table in ("camera", "light", "foam")


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # shortest repr that round-trips
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} to TOML")


# ---------------------------------------------------------------------------------------------
# Loading


def scenes() -> list[str]:
    """Names of the built-in scenes."""
    folder = resources.files("sphcore") / "scenes"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def scene_from_toml(text: str, where: str = "scene text") -> Scene:
    """A scene from the text of a scene file."""
    return _parse(text.encode("utf-8"), where=where)


def load_scene(name_or_path: "str | os.PathLike | Scene") -> Scene:
    """A built-in scene by name, or a scene file (.toml) by path."""
    if isinstance(name_or_path, Scene):
        return name_or_path
    text = str(name_or_path)
    if text.endswith(".toml") or os.sep in text or os.path.isfile(text):
        if not os.path.isfile(text):
            raise SceneError(f"scene file '{text}' does not exist")
        with open(text, "rb") as f:
            return _parse(f.read(), where=text, folder=os.path.dirname(os.path.abspath(text)))
    known = scenes()
    if text not in known:
        raise SceneError(f"unknown scene '{text}'; built-in scenes are: {', '.join(known)} (or give a path to a .toml file)")
    folder = resources.files("sphcore") / "scenes"
    return _parse((folder / f"{text}.toml").read_bytes(), where=text, folder=str(folder))


def _toml_error(where: str, text: str, e: "tomllib.TOMLDecodeError") -> SceneError:
    """A TOML syntax error as a SceneError that names the file, the line and column, quotes the
    line, and says what a scene file's lines look like."""
    message = str(e)
    m = re.search(r"\(at line (\d+), column (\d+)\)$", message)
    if m is None:  # e.g. "(at end of document)"
        return SceneError(f"{where}: not a valid TOML file: {message}")
    line, column = int(m.group(1)), int(m.group(2))
    what = message[:m.start()].rstrip()
    lines = text.splitlines()
    quoted = f": {lines[line - 1].strip()!r}" if 0 < line <= len(lines) else ""
    return SceneError(f"{where}: not a valid TOML file: line {line}, column {column}{quoted}: {what}. Fix that line: "
                      "a scene file's lines are `key = value` (text in double quotes, lists in [ ]) under "
                      "[table] or [[block]] headers; `python -m sphcore.run --help` lists the keys")


def _parse(data: bytes, where: str, folder: str | None = None) -> Scene:
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise SceneError(f"{where}: not a valid TOML file: it is not UTF-8 text (byte 0x{data[e.start]:02x} at "
                         f"offset {e.start}); save it as UTF-8") from None
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _toml_error(where, text, e) from None
    for key in ("block", "obstacle"):  # paths in a scene file are relative to it
        tables = table.get(key)
        if folder and isinstance(tables, list):
            table[key] = [dict(b, mesh=os.path.join(folder, b["mesh"])) if isinstance(b, dict)
                          and isinstance(b.get("mesh"), str) and b["mesh"] else b for b in tables]
    obstacles = table.get("obstacle")
    if folder and isinstance(obstacles, list):  # a motion's keyframe file, as a mesh, is relative to the scene file
        for o in obstacles:
            m = o.get("motion") if isinstance(o, dict) else None
            if isinstance(m, dict) and isinstance(m.get("file"), str) and m["file"]:
                m["file"] = os.path.join(folder, m["file"])
    env = table.get("environment")
    if folder and env:
        if isinstance(env, str):
            table["environment"] = os.path.join(folder, env)
        elif isinstance(env, list):
            table["environment"] = [os.path.join(folder, e) if isinstance(e, str) else e for e in env]
    return _from_mapping(table, where=where)


# a scene file's keys ([[block]], [[obstacle]] and [[panel]] by those names; replace() also takes the
# attributes blocks, obstacles and panels)
_TOP_FIELDS = {f.name for f in _fields.fields_of("")}
_ARRAYS = {f.name: f.attr for f in _fields.fields_of("") if f.name != f.attr}  # block -> blocks, ...


# fields that moved to another table: (old table, key) -> new table. A scene file (or a checkpoint's
# scene) that gives one there is read as if it gave it in the new table.
_MOVED = {("water_look", "tank"): "stage", ("water_look", "tank_rim_fraction"): "stage"}


def _moved_fields(table: dict) -> dict:
    table = dict(table)
    for (old, key), new in _MOVED.items():
        sub = table.get(old)
        if isinstance(sub, dict) and key in sub:
            sub = table[old] = dict(sub)
            target = table.setdefault(new, {})
            if isinstance(target, dict):
                target = table[new] = dict(target)
                if key in target:
                    raise SceneError(f"field '{old}.{key}' moved to '{new}.{key}': give it once, as '{new}.{key}'")
                target[key] = sub.pop(key)
    return table


def _from_mapping(table: dict, where: str) -> Scene:
    table = _moved_fields(table)
    unknown = sorted(set(table) - _TOP_FIELDS - set(_ARRAYS.values()))
    if unknown:
        raise SceneError(f"{where}: unknown field '{unknown[0]}'; allowed fields: {', '.join(sorted(_TOP_FIELDS))}")
    blocks = table.pop("block", table.pop("blocks", []))
    if not isinstance(blocks, (list, tuple)):
        raise SceneError(f"{where}: field 'block' must be an array of tables ([[block]]), got {blocks!r}")
    for key, attr in _ARRAYS.items():
        if key in table:
            table[attr] = table.pop(key)
    if not isinstance(table.get("obstacles", ()), (list, tuple)):
        raise SceneError(f"{where}: field 'obstacle' must be an array of tables ([[obstacle]]), got {table['obstacles']!r}")
    kwargs: dict[str, Any] = {}
    try:
        for key, value in table.items():
            optional = key in _TABLES and _fields.field(key).type.optional
            kwargs[key] = _sub(_TABLES[key], value, key) if key in _TABLES and not (optional and value is None) else value
        kwargs["blocks"] = tuple(_block(b, i) for i, b in enumerate(blocks))
        return Scene(**kwargs)
    except SceneError as e:
        raise SceneError(f"{where}: {e}") from None


def _sub(cls, value, name: str):
    if isinstance(value, cls):
        return value
    if not isinstance(value, dict):
        raise SceneError(f"field '{name}' must be a table, got {value!r}")
    allowed = {f.name for f in dataclasses.fields(cls)}
    for k in value:
        if k not in allowed:
            raise SceneError(f"unknown field '{name}.{k}'; allowed: {', '.join(sorted(allowed))}")
    return cls(**value)


def _block(b, i: int) -> Block:
    """One [[block]] table as a Block, checked field by field."""
    if isinstance(b, Block):
        return b
    if not isinstance(b, dict):
        raise SceneError(f"block {i} must be a table with min, count, spacing, got {b!r}")
    fields = _fields.fields_of("block")
    allowed = {f.attr for f in fields}
    for k in b:
        if k not in allowed:
            raise SceneError(f"unknown field 'block[{i}].{k}'; allowed: {', '.join(sorted(allowed))}")
    if b.get("shape") == "mesh":
        return _mesh_block(b, i)
    for k in _MESH_BLOCK_FIELDS:
        if k in b:
            raise SceneError(f"field 'block[{i}].{k}' belongs to shape = \"mesh\" (this block's shape is "
                             f"{b.get('shape', 'box')!r})")
    required = [f.attr for f in fields if f.default is _fields.REQUIRED]
    for k in required:
        if k not in b:
            raise SceneError(f"block[{i}] lacks the field '{k}' (a block needs "
                             f"{', '.join(required[:-1])} and {required[-1]})")
    return Block(**{f.attr: f.check(b.get(f.attr, f.default), f"block[{i}].{f.attr}") for f in fields})


_MESH_BLOCK_FIELDS = ("mesh", "scale", "rotation", "translation")  # read only with shape = "mesh"
_LATTICE_FIELDS = ("min", "count")  # a mesh block's come from its mesh


def _mesh_block(b: dict, i: int) -> Block:
    """A [[block]] of shape "mesh": its fields checked, its mesh read, closed-checked, placed and
    filled (sphcore.geometry), and min and count set to its lattice's (so that the rules on blocks,
    the framing and n_particles hold for it as for the others)."""
    given = [k for k in _LATTICE_FIELDS if k in b]
    if given:
        raise SceneError(f"block[{i}]: a mesh block's lattice comes from its mesh and spacing: leave out "
                         f"{' and '.join(given)}")
    for k in ("mesh", "spacing"):
        if k not in b:
            raise SceneError(f"block[{i}] lacks the field '{k}' (a mesh block needs mesh and spacing)")
    checked = {f.attr: f.check(b.get(f.attr, f.default), f"block[{i}].{f.attr}")
               for f in _fields.fields_of("block") if f.attr not in _LATTICE_FIELDS}
    x = _geometry.mesh_block_lattice(checked["mesh"], checked["scale"], checked["rotation"], checked["translation"],
                                     checked["spacing"], f"block[{i}].mesh")
    lo = x.min(axis=0)
    count = np.rint((x.max(axis=0) - lo) / checked["spacing"]).astype(int) + 1
    return Block(min=tuple(float(c) for c in lo), count=tuple(int(c) for c in count), **checked)


def _to_mapping(scene: Scene) -> dict:
    return {f.name: getattr(scene, f.name) for f in dataclasses.fields(Scene)}


# ---------------------------------------------------------------------------------------------
# Validation: each field by its entry in the table (type, range, choices), then the rules that
# relate fields, each naming the field, the value and what is allowed.


def _set(obj, name, value):
    object.__setattr__(obj, name, value)


def _validate(s: Scene) -> None:
    for f in _fields.fields_of(""):
        _set(s, f.attr, f.check(getattr(s, f.attr)))
    for rule in _RULES:
        rule(s)


def _canonical(s: Scene, name: str) -> str:
    return _fields.canonical(name, getattr(s, name))


def _effects(s: Scene) -> None:
    """The scene's effects in EFFECTS order: as listed (checked), or inferred from its parameters."""
    if s.effects is None:
        _set(s, "effects", tuple(e for e, (param, off) in EFFECTS.items() if not _is_off(getattr(s, param), off)))
        return
    listed = s.effects
    if isinstance(listed, str) or not isinstance(listed, (list, tuple)):
        raise SceneError(f"field 'effects' must be a list of effect names, got {listed!r}")
    for e in listed:
        if e not in EFFECTS:
            raise SceneError(f"field 'effects': unknown effect {e!r}; allowed: {', '.join(EFFECTS)}")
        if list(listed).count(e) > 1:
            raise SceneError(f"field 'effects' lists {e!r} twice")
    if "foam" not in listed and s.foam is not None:
        raise SceneError("the [foam] table belongs to the effect 'foam', which field 'effects' does not list: "
                         "add 'foam' to effects, or remove the [foam] table")
    for e, (param, off) in EFFECTS.items():
        if e not in listed and not _is_off(getattr(s, param), off):
            raise SceneError(f"field '{param}' = {getattr(s, param)!r} belongs to the effect {e!r}, which field "
                             f"'effects' does not list: add {e!r} to effects, or set {param} to {off!r}")
    _set(s, "effects", tuple(e for e in EFFECTS if e in listed))


def _foam_when_listed(s: Scene) -> None:
    """The effect "foam" listed without a [foam] table: its defaults."""
    if "foam" in s.effects and s.foam is None:
        _set(s, "foam", _fields.field("foam").check(Foam()))


def _foam_bubbles_above_spray(s: Scene) -> None:
    if s.foam is not None and s.foam.bubble_above < s.foam.spray_below:
        bound = _fields.field("foam.bubble_above").type.range_text(lo=s.foam.spray_below)
        raise SceneError(f"field 'foam.bubble_above' must be an integer {bound}, got {s.foam.bubble_above!r}")


def _wall_boundary_needs_walls(s: Scene) -> None:
    if _canonical(s, "wall_boundary") != "clamp" and not s.walls:
        raise SceneError(f"field 'wall_boundary' = {s.wall_boundary!r} needs walls = true (it is how the walls act)")


def _tait_needs_sound_speed(s: Scene) -> None:
    if s.equation_of_state == "tait" and not s.sound_speed > 0:
        raise SceneError(f"field 'sound_speed' must be > 0 with equation_of_state = \"tait\" (Tait's c0 [m/s]), "
                         f"got {s.sound_speed!r}")


def _sound_speed_only_with_tait(s: Scene) -> None:
    if s.equation_of_state == "linear" and s.sound_speed != 0:
        raise SceneError(f"field 'sound_speed' is Tait's c0: give it only with equation_of_state = \"tait\" "
                         f"(the linear equation of state's is sqrt(gas_constant)), got {s.sound_speed!r}")


def _dfsph_has_no_equation_of_state(s: Scene) -> None:
    if s.pressure_solver == "dfsph" and s.equation_of_state != "linear":
        raise SceneError(f"field 'equation_of_state' = {s.equation_of_state!r} is WCSPH's: with pressure_solver = "
                         f"\"dfsph\" the pressure is solved for, from no equation of state")


def _dfsph_has_its_own_pressure_force(s: Scene) -> None:
    if s.pressure_solver == "dfsph" and _canonical(s, "pressure_force") != "average":
        raise SceneError(f"field 'pressure_force' = {s.pressure_force!r} is WCSPH's: with pressure_solver = "
                         f"\"dfsph\" the pressure force is DFSPH's own symmetric form")


def _box_max_above_box_min(s: Scene) -> None:
    if any(s.box_max[a] <= s.box_min[a] for a in range(3)):
        raise SceneError(f"field 'box_max' must exceed 'box_min' on every axis, got box_min={list(s.box_min)} box_max={list(s.box_max)}")


def _grid_fits(s: Scene) -> None:
    try:
        _core.grid_cells(s.box_min, s.box_max, s.smoothing_radius)
    except ValueError as e:
        raise SceneError(str(e)) from None


def _blocks_inside_box(s: Scene) -> None:
    if not s.walls:
        return
    # a block may end on a face up to rounding of min + spacing * (count - 1)
    slack = 1e-9 * max(s.box_max[a] - s.box_min[a] for a in range(3))
    for i, b in enumerate(s.blocks):
        hi = b.max
        if any(b.min[a] < s.box_min[a] - slack or hi[a] > s.box_max[a] + slack for a in range(3)):
            raise SceneError(f"block[{i}] spans {list(b.min)}..{[round(x, 9) for x in hi]}, outside the box {list(s.box_min)}..{list(s.box_max)}")


def _obstacles_fit(s: Scene) -> None:
    _obstacles.validate(s.obstacles, s)


def _camera_far_beyond_near(s: Scene) -> None:
    if s.camera.far <= s.camera.near:
        raise SceneError(f"field 'camera.far' must exceed camera.near={s.camera.near}, got {s.camera.far!r}")


def _camera_position_with_target(s: Scene) -> None:
    if (s.camera.position is None) != (s.camera.target is None):
        given, missing = ("position", "target") if s.camera.target is None else ("target", "position")
        raise SceneError(f"field 'camera.{given}' needs camera.{missing}: give both (a fixed camera) or neither "
                         f"(the camera frames the scene)")


def _camera_looks_somewhere(s: Scene) -> None:
    if s.camera.position is not None and np.linalg.norm(np.subtract(s.camera.target, s.camera.position)) == 0:
        raise SceneError("field 'camera.target' must differ from camera.position")


def _camera_up_not_along_view(s: Scene) -> None:
    c = s.camera
    if c.position is None:  # framed: render.framed_camera looks along no up (it checks the up itself)
        return
    view = np.subtract(c.target, c.position)
    if np.linalg.norm(np.cross(view, c.up)) < 1e-9 * np.linalg.norm(view) * max(np.linalg.norm(c.up), 1e-300):
        raise SceneError(f"field 'camera.up' must not be parallel to the view direction, got {list(c.up)}")


# what a panel may not change: the clock every panel of a frame shares, the frame's look, and
# the particles and obstacles (the panels compare physics on one setup)
_PANEL_FIXED = ("panels", "time_step", "time_stepping", "camera", "light", "name", "description",
                "blocks", "block", "obstacles", "obstacle")
MAX_PANELS = 4


def _panel_keys(panel, i: int) -> None:
    if not isinstance(panel, dict) or not panel:
        raise SceneError(f"panel[{i}] must be a table of scene fields to change, got {panel!r}")
    for k in panel:
        if k in _PANEL_FIXED:
            raise SceneError(f"panel[{i}] may not change '{k}' (the panels share the clock, camera, light, "
                             f"particles and obstacles); it may change any other scene field")
        if k not in _TOP_FIELDS:
            raise SceneError(f"panel[{i}]: unknown field '{k}'")


def _panels(s: Scene) -> None:
    """The [[panel]] tables, each a valid set of changes to the scene (checked by applying it)."""
    if not isinstance(s.panels, (list, tuple)):
        raise SceneError(f"field 'panel' must be an array of tables ([[panel]]), got {s.panels!r}")
    if len(s.panels) == 1 or len(s.panels) > MAX_PANELS:
        raise SceneError(f"field 'panel': 2 to {MAX_PANELS} panels side by side, got {len(s.panels)}")
    for i, panel in enumerate(s.panels):
        _panel_keys(panel, i)
        try:
            s.replace(panels=(), **panel)
        except SceneError as e:
            raise SceneError(f"panel[{i}]: {str(e).removeprefix('replace(): ')}") from None
    _set(s, "panels", tuple(dict(panel) for panel in s.panels))


# The rules that relate fields, in the order they are checked (after each field's own check).
_RULES = (
    _effects, _foam_when_listed, _foam_bubbles_above_spray,
    _wall_boundary_needs_walls, _tait_needs_sound_speed, _sound_speed_only_with_tait,
    _dfsph_has_no_equation_of_state, _dfsph_has_its_own_pressure_force,
    _box_max_above_box_min, _grid_fits, _blocks_inside_box, _obstacles_fit,
    _camera_far_beyond_near, _camera_position_with_target, _camera_looks_somewhere, _camera_up_not_along_view,
    _panels,
)
