"""Scenes: what to simulate. Loaded from TOML (built-in names or paths), validated field by field.

Schema (SI units). Top-level keys:

    name, description          strings
    precision                  "float32" | "float64"
    rest_density               rho0 [kg/m^3], > 0
    gas_constant               k of p = k (rho - rho0) [m^2/s^2], > 0 (the linear equation of state)
    equation_of_state          "linear" (default, the seed's p = k (rho - rho0)) or "tait":
                               p = B ((rho / rho0)^7 - 1), B = rho0 c0^2 / 7, stiffer the more it is
                               compressed; c0 = sound_speed
    sound_speed                Tait's c0 [m/s], > 0 (needed with equation_of_state = "tait", refused
                               without): c0 = v_max / sqrt(eta) holds the density error near eta
                               (10 v_max for 1%, v_max the flow's largest speed, e.g. sqrt(2 g H))
    viscosity                  mu [Pa s], >= 0
    particle_mass              m [kg], > 0
    smoothing_radius           h [m], > 0
    time_step                  dt [s], > 0: the step ("fixed"), or the largest step ("adaptive")
    time_stepping              "fixed" (the seed's) or "adaptive": each step the smallest of the
                               CFL limit cfl_factor h / (c (1 + 1.2 artificial_viscosity) + v_max)
                               (c = sqrt(gas_constant), or Tait's sound_speed), the
                               viscous limit viscous_factor h^2 rest_density / viscosity and the force
                               limit force_factor sqrt(h / a_max), and time_step
    cfl_factor, viscous_factor, force_factor
                               those factors, in (0, 1] (defaults 0.4, 0.125, 0.25)
    dt_check                   fixed steps beyond the CFL or viscous limit: "error" (default) stops
                               before the run starts, "warn" warns with the limit and runs
    gravity                    [gx, gy, gz] [m/s^2]
    walls                      true | false: the box walls act on particles
    wall_damping               factor on the wall-normal velocity at a wall, in [-1, 0]
    wall_boundary              how the fluid beside a wall feels it (needs walls = true):
                               "seed" (default): the seed's walls, which only put a particle back on
                               the face, so the fluid within h of a wall lacks neighbours, looks thin
                               and packs closer; "analytic": each face within h also adds the poly6
                               share of rest-density fluid filling the half-space beyond it to the
                               density, and its mirrored pressure pushes (core stages.hpp); "particles":
                               boundary particles on the faces, sampled and weighted as the obstacles'
                               (Akinci et al. 2012; costs the obstacles' boundary terms)
    pressure_force             the pressure force's form: "seed" (default): Mueller 2003's
                               m (p_i + p_j) / (2 rho_j) grad W, which inside the fluid is half the
                               pressure gradient (the fluid moves as with gas constant k / 2, and a
                               resting tank's pressure grows as 2 rho g d); "monaghan": Monaghan 1992's
                               rho_i m (p_i / rho_i^2 + p_j / rho_j^2) grad W, the full gradient
    pressure_solver            "wcsph" (default: the pressure from the equation of state above, weakly
                               compressible) or "dfsph": Bender & Koschier's divergence-free SPH, which
                               each step solves for the pressures that hold the density at
                               rest_density (core dfsph.hpp). With it, gas_constant is unused, and
                               equation_of_state = "tait" and pressure_force = "monaghan" are refused
                               (its pressure force is its own symmetric form); it never pulls, as with
                               clamp_negative_pressure; and the CFL limit has no speed of sound
                               (cfl_factor h / v_max), so its steps can be far longer
    [dfsph]                    DFSPH's settings (read only with pressure_solver = "dfsph"):
        density_tolerance      the mean predicted density error, relative to rest_density, at which
                               the density solve stops, in [0, 1) (default 0.001; 0: always
                               max_iterations). The accuracy sweep runs 0.01 to 0.0001 (README);
                               0.01 once threw particles off in the square column, before two fixes
                               of the adaptive step (bench/NOTES.md)
        divergence_tolerance   the same for the divergence solve: the mean density gain over a step
                               from the velocity's divergence, relative (default 0.001)
        max_iterations         iterations each solve may take a step, an integer in [1, 10000]
                               (default 100; the density solve takes at least 2, the divergence 1)
        divergence_free        true (default): the divergence solve at each step's start; false: the
                               density solve alone
        recompression          the fraction of a particle's density deficit (rho0 - rho_i, where
                               positive) the divergence solve lets it regain in a step, in [0, 1]
                               (default 0.03; 0: none, as before 2026-12-20: a fluid the density
                               solve expanded then stayed expanded, 12-20% deep at tolerance 0.0001;
                               1, all of it, made a resting tank 40 deep erupt: bench/NOTES.md)
    box_min, box_max           box corners [m]; box_max > box_min on every axis
    clamp_negative_pressure    true: no negative pressure (p = max(k (rho - rho0), 0)), against the
                               tensile instability; default false (the seed's model)
    effects                    the effects the scene simulates, from "gravity" (its parameter:
                               gravity), "viscosity" (viscosity), "artificial_viscosity"
                               (artificial_viscosity), "xsph" (xsph) and "surface_tension"
                               (surface_tension), "obstacles" (the [[obstacle]] tables), "foam" (the
                               [foam] table; listed without one, its defaults); the solver
                               is compiled for each set, so an
                               effect that is not listed costs nothing. A parameter of an effect not
                               listed must be off (0). Without this field: the effects whose
                               parameters are not 0. (replace() adds the effects it turns on.)
    artificial_viscosity       Monaghan's alpha, in [0, 1] (default 0, the seed's model): a viscous
                               pressure alpha c h |v.r| / ((r^2 + 0.01 h^2) rho) between approaching
                               pairs that keeps runs without physical viscosity, with a stiff
                               equation of state, or with few particles from gaining energy
    xsph                       XSPH's epsilon, in [0, 1] (default 0): particles move with their
                               velocity plus epsilon times the kernel-weighted mean of their
                               neighbours' velocity differences (Monaghan 1989), keeping them ordered
    surface_tension            Akinci et al. 2013's gamma, >= 0 (default 0): cohesion between
                               neighbours and a force against the surface's curvature, so that a
                               free blob pulls itself round; use with clamp_negative_pressure = true
                               (the linear EOS's negative pressure is a cohesion of its own). Its
                               strength in N/m depends on the resolution: bench/NOTES.md measures it
    check_every                CUDA: steps between checks for a non-finite state, >= 1 (default 100)
    separate_coincident        true (default): particles given at exactly one position are nudged
                               apart (by ~1e-3 h) when the state is set; false keeps them coincident
    jitter                     random displacement of the initial lattice, fraction of spacing, in [0, 0.5)
    seed                       integer seed of that jitter
    [[block]]                  one or more blocks of particles on a cubic lattice:
        min                    first particle's position [m]
        count                  [nx, ny, nz] particles, each >= 1
        spacing                lattice spacing [m], > 0
        velocity               initial velocity [m/s] (default [0, 0, 0])
        shape                  "box" (default: the whole lattice) or "ball" (its points inside the
                               ellipsoid inscribed in the block's cells: a drop)
    [[obstacle]]               static solid boxes and spheres (sphcore/obstacles.py says how)
    obstacle_spacing           spacing of the obstacles' boundary particles [m]; 0 (default): half
                               the smoothing radius
    [foam]                     diffuse spray, foam and air bubbles (Ihmsen et al. 2012; core foam.hpp),
                               emitted where the fluid traps air or breaks into crests and moves fast:
        trapped_air            [min, max] of the trapped-air potential [m/s] (default [5, 20]):
                               sum_j |v_ij| (1 - v^_ij . x^_ij) (1 - r_ij / h), ramped from 0 to 1
        wave_crest             [min, max] of the wave-crest potential (default [2, 8]): the surface's
                               convex curvature, sum_j (1 - n^_i . n^_j) (1 - r_ij / h), where it moves
                               outwards
        speed                  [min, max] speeds whose kinetic energies m v^2 / 2 ramp the emission
                               from 0 to 1 [m/s] (default [0.5, 2])
        trapped_air_rate, wave_crest_rate
                               diffuse particles per second a fluid particle emits at full potential
                               (defaults 2000, 2000), >= 0
        lifetime               [min, max] [s] (default [1, 3]): each particle's, uniform between them
        buoyancy, drag         a bubble's rise, -buoyancy g, and its pull towards the fluid's
                               velocity, a fraction in [0, 1] per step (defaults 10, 0.5): their terminal
                               speed relative to the fluid is buoyancy |g| time_step / drag
        surface_normal_min     |n| (h sum_j m / rho_j grad W) from which a particle counts as at the
                               surface, for the crests (default 0.2), > 0
        spray_below, bubble_above
                               fluid neighbours within h: fewer, spray (ballistic); more, a bubble;
                               between, foam (carried by the surface) (defaults 6, 20)
        capacity               diffuse particles at most (default 262144); beyond, none are emitted
    [[panel]]                  2 to 4 tables, each a set of changes to this scene (e.g. viscosity =
                               0.5): the CLI runs them side by side, left to right, in one video;
                               they share the clock, camera, light, particles and obstacles
    [camera]                   position, target, up (3-vectors), fov_deg in (0, 180), near > 0, far > near
    [light]                    position (3-vector), color (RGB in [0, 1])
    water_color                RGB in [0, 1]
    environment_reflections    true (default): the water reflects and refracts the environment
                               (Schlick-mixed); false: lighting only, and the renderer's particle
                               program then has no cubemap terms at all
    environment                cubemap of the renderer: "" (generated sky, sun and ground), a folder
                               of six face images (px/nx/py/ny/pz/nz, posx/negx/..., or
                               right/left/top/bottom/front/back, .png or .jpg), or a list of six image
                               paths in the order +X -X +Y -Y +Z -Z; relative to the scene file
    look                       how the renderer draws the fluid: "spheres" (default: the seed's
                               translucent sphere impostors) or "water" (screen-space fluid: one
                               smoothed surface that refracts, absorbs and reflects; sphcore/render.py
                               says pass by pass). With "water", environment_reflections = false
                               leaves the environment's reflection out (the light's highlight stays)
    [water_look]               the "water" look's settings (read only when look = "water"):
        depth_filter           how the surface is smoothed from the spheres' depth: "narrow_range"
                               (default; Truong & Yuksel 2018) or "bilateral"
        depth_filter_iterations
                               passes of that filter, an integer in [0, 20] (default 3; 0: the
                               unsmoothed sphere surface)
        depth_filter_radius    the filter's radius in particle radii (world size, projected to
                               pixels at each pixel's depth), in (0, 20] (default 3)
        absorption             Beer-Lambert absorption coefficients [1/m] of red, green, blue, each
                               >= 0: light through d metres of water keeps exp(-absorption d)
                               (default [8, 2.5, 0.5]: some 20 times pure water's, so that a tank a
                               few decimetres deep reads as blue)
        tank                   true: the box (box_min..box_max) drawn as an open-topped tank of
                               thin glass: its far walls behind the water (which refracts them), its
                               near walls over it, each reflecting the environment by Fresnel;
                               false (default): no tank, and no tank pass at all
        tank_rim_fraction      height of the tank's darker bottom rim (a tinted band round its
                               walls, from the floor up), as a fraction of the box's height, in
                               [0, 1] (default 0.1; 0: no rim)
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np

from . import _core
from . import obstacles as _obstacles
from .errors import SceneError

PRECISIONS = ("float32", "float64")

# The effects a scene can list: each one's parameter and the value that means off. The pair
# effects among them are compiled into the solver by mask (_core.EFFECT_BITS, effects.hpp).
EFFECTS = {
    "gravity": ("gravity", (0.0, 0.0, 0.0)),
    "viscosity": ("viscosity", 0.0),
    "artificial_viscosity": ("artificial_viscosity", 0.0),
    "xsph": ("xsph", 0.0),
    "surface_tension": ("surface_tension", 0.0),
    "obstacles": ("obstacles", ()),
    "foam": ("foam", None),
}


def _is_off(value, off) -> bool:
    if off is None:
        return value is None
    try:
        return bool(np.all(np.asarray(value, dtype=float) == np.asarray(off, dtype=float)))
    except (TypeError, ValueError):
        return False  # not a number: validation reports it


BLOCK_SHAPES = ("box", "ball")
LOOKS = ("spheres", "water")
DEPTH_FILTERS = ("narrow_range", "bilateral")
MAX_DEPTH_FILTER_ITERATIONS = 20
MAX_DEPTH_FILTER_RADIUS = 20.0  # particle radii
WALL_BOUNDARIES = ("seed", "analytic", "particles")
PRESSURE_FORCES = ("seed", "monaghan")
PRESSURE_SOLVERS = ("wcsph", "dfsph")
EQUATIONS_OF_STATE = ("linear", "tait")


@dataclass(frozen=True)
class Block:
    min: tuple[float, float, float]
    count: tuple[int, int, int]
    spacing: float
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    shape: str = "box"

    @property
    def n_particles(self) -> int:
        return self.count[0] * self.count[1] * self.count[2] if self.shape == "box" else len(self.lattice())

    def lattice(self) -> np.ndarray:
        """The block's particle positions (float64, (n, 3), x fastest): its whole lattice, or for
        shape "ball" the points inside the ellipsoid inscribed in its cells (semi-axis
        count * spacing / 2 along each axis, so that a ball holds its own volume's worth)."""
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
        return tuple(self.min[a] + self.spacing * (self.count[a] - 1) for a in range(3))


@dataclass(frozen=True)
class Camera:
    position: tuple[float, float, float] = (2.0, 1.0, 0.5)
    target: tuple[float, float, float] = (0.5, 0.5, 0.5)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov_deg: float = 45.0
    near: float = 0.01
    far: float = 100.0


@dataclass(frozen=True)
class Light:
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Foam:
    """The foam effect's parameters (the [foam] table; the module docstring says what each means)."""
    trapped_air: tuple[float, float] = (5.0, 20.0)
    wave_crest: tuple[float, float] = (2.0, 8.0)
    speed: tuple[float, float] = (0.5, 2.0)
    trapped_air_rate: float = 2000.0
    wave_crest_rate: float = 2000.0
    lifetime: tuple[float, float] = (1.0, 3.0)
    buoyancy: float = 10.0
    drag: float = 0.5
    surface_normal_min: float = 0.2
    spray_below: int = 6
    bubble_above: int = 20
    capacity: int = 262144

    def to_core(self) -> "_core.FoamConfig":
        c = _core.FoamConfig()
        for f in dataclasses.fields(Foam):
            setattr(c, f.name, getattr(self, f.name))
        return c


@dataclass(frozen=True)
class WaterLook:
    """The "water" look's settings (the [water_look] table; the module docstring says what each means)."""
    depth_filter: str = "narrow_range"
    depth_filter_iterations: int = 3
    depth_filter_radius: float = 3.0
    absorption: tuple[float, float, float] = (8.0, 2.5, 0.5)
    tank: bool = False
    tank_rim_fraction: float = 0.1


@dataclass(frozen=True)
class Dfsph:
    """DFSPH's settings (the [dfsph] table; the module docstring says what each means)."""
    density_tolerance: float = 1e-3
    divergence_tolerance: float = 1e-3
    max_iterations: int = 100
    divergence_free: bool = True
    recompression: float = 0.03


MAX_DIFFUSE = 2**28
MAX_DFSPH_ITERATIONS = 10000


@dataclass(frozen=True)
class Scene:
    name: str = "custom"
    description: str = ""
    precision: str = "float32"
    rest_density: float = 1000.0
    gas_constant: float = 200.0
    equation_of_state: str = "linear"
    sound_speed: float = 0.0  # Tait's c0; 0: not given
    viscosity: float = 3.5
    particle_mass: float = 0.001
    smoothing_radius: float = 0.02
    time_step: float = 0.0005
    time_stepping: str = "fixed"
    cfl_factor: float = 0.4
    viscous_factor: float = 0.125
    force_factor: float = 0.25
    dt_check: str = "error"
    gravity: tuple[float, float, float] = (0.0, -9.81, 0.0)
    walls: bool = True
    wall_damping: float = -0.3
    wall_boundary: str = "seed"
    pressure_force: str = "seed"
    pressure_solver: str = "wcsph"
    dfsph: Dfsph = field(default_factory=Dfsph)
    box_min: tuple[float, float, float] = (0.0, 0.0, 0.0)
    box_max: tuple[float, float, float] = (1.0, 1.0, 1.0)
    clamp_negative_pressure: bool = False
    effects: tuple[str, ...] | None = None  # None: the effects whose parameters are not off
    artificial_viscosity: float = 0.0
    xsph: float = 0.0
    surface_tension: float = 0.0
    check_every: int = 100
    separate_coincident: bool = True
    jitter: float = 0.0
    seed: int = 0
    blocks: tuple[Block, ...] = ()
    obstacles: tuple[_obstacles.Obstacle, ...] = ()
    obstacle_spacing: float = 0.0
    foam: Foam | None = None  # None: no foam (unless effects lists it: then Foam())
    panels: tuple[dict, ...] = ()
    camera: Camera = field(default_factory=Camera)
    light: Light = field(default_factory=Light)
    water_color: tuple[float, float, float] = (0.2, 0.6, 1.0)
    environment_reflections: bool = True
    environment: "str | tuple[str, ...]" = ""
    look: str = "spheres"
    water_look: WaterLook = field(default_factory=WaterLook)

    def __post_init__(self):
        _validate(self)

    @property
    def n_particles(self) -> int:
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
        for f in dataclasses.fields(Scene):
            value = getattr(self, f.name)
            if f.name in ("blocks", "camera", "light", "obstacles", "panels", "foam", "water_look", "dfsph"):
                continue
            if f.name == "environment" and value == "":
                continue
            lines.append(f"{f.name} = {_toml_value(value)}")
        for name in ("camera", "light", "foam", "water_look", "dfsph"):
            sub = getattr(self, name)
            if sub is None or (name == "water_look" and self.look != "water" and sub == WaterLook()):
                continue
            if name == "dfsph" and self.pressure_solver != "dfsph" and sub == Dfsph():
                continue
            lines.append(f"\n[{name}]")
            lines += [f"{g.name} = {_toml_value(getattr(sub, g.name))}" for g in dataclasses.fields(sub)]
        for b in self.blocks:
            lines.append("\n[[block]]")
            lines += [f"{g.name} = {_toml_value(getattr(b, g.name))}" for g in dataclasses.fields(b)]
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
    if text.endswith(".toml") or os.sep in text or os.path.exists(text):
        if not os.path.isfile(text):
            raise SceneError(f"scene file '{text}' does not exist")
        with open(text, "rb") as f:
            return _parse(f.read(), where=text, folder=os.path.dirname(os.path.abspath(text)))
    known = scenes()
    if text not in known:
        raise SceneError(f"unknown scene '{text}'; built-in scenes are: {', '.join(known)} (or give a path to a .toml file)")
    return _parse((resources.files("sphcore") / "scenes" / f"{text}.toml").read_bytes(), where=text)


def _parse(data: bytes, where: str, folder: str | None = None) -> Scene:
    try:
        table = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise SceneError(f"{where}: not a valid TOML file: {e}") from None
    env = table.get("environment")
    if folder and env:  # paths in a scene file are relative to it
        if isinstance(env, str):
            table["environment"] = os.path.join(folder, env)
        elif isinstance(env, list):
            table["environment"] = [os.path.join(folder, e) if isinstance(e, str) else e for e in env]
    return _from_mapping(table, where=where)


_TOP_FIELDS = {f.name for f in dataclasses.fields(Scene)} - {"blocks", "obstacles", "panels"} | {"block", "obstacle", "panel"}


def _from_mapping(table: dict, where: str) -> Scene:
    table = dict(table)
    unknown = sorted(set(table) - _TOP_FIELDS - {"blocks", "obstacles", "panels"})
    if unknown:
        raise SceneError(f"{where}: unknown field '{unknown[0]}'; allowed fields: {', '.join(sorted(_TOP_FIELDS))}")
    blocks = table.pop("block", table.pop("blocks", []))
    if not isinstance(blocks, (list, tuple)):
        raise SceneError(f"{where}: field 'block' must be an array of tables ([[block]]), got {blocks!r}")
    if "obstacle" in table:
        table["obstacles"] = table.pop("obstacle")
    if "panel" in table:
        table["panels"] = table.pop("panel")
    if not isinstance(table.get("obstacles", ()), (list, tuple)):
        raise SceneError(f"{where}: field 'obstacle' must be an array of tables ([[obstacle]]), got {table['obstacles']!r}")
    kwargs: dict[str, Any] = {}
    try:
        for key, value in table.items():
            if key == "camera":
                kwargs[key] = _sub(Camera, value, "camera")
            elif key == "light":
                kwargs[key] = _sub(Light, value, "light")
            elif key == "foam" and value is not None:
                kwargs[key] = _sub(Foam, value, "foam")
            elif key == "water_look":
                kwargs[key] = _sub(WaterLook, value, "water_look")
            elif key == "dfsph":
                kwargs[key] = _sub(Dfsph, value, "dfsph")
            else:
                kwargs[key] = value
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
    if isinstance(b, Block):
        return b
    if not isinstance(b, dict):
        raise SceneError(f"block {i} must be a table with min, count, spacing, got {b!r}")
    allowed = {"min", "count", "spacing", "velocity", "shape"}
    for k in b:
        if k not in allowed:
            raise SceneError(f"unknown field 'block[{i}].{k}'; allowed: {', '.join(sorted(allowed))}")
    for k in ("min", "count", "spacing"):
        if k not in b:
            raise SceneError(f"block[{i}] lacks the field '{k}' (a block needs min, count and spacing)")
    return Block(
        min=_vec3(b["min"], f"block[{i}].min"),
        count=_count3(b["count"], f"block[{i}].count"),
        spacing=_positive(b["spacing"], f"block[{i}].spacing"),
        velocity=_vec3(b.get("velocity", (0.0, 0.0, 0.0)), f"block[{i}].velocity"),
        shape=_block_shape(b.get("shape", "box"), i),
    )


def _block_shape(v, i: int) -> str:
    if v not in BLOCK_SHAPES:
        raise SceneError(f"field 'block[{i}].shape' must be one of {', '.join(BLOCK_SHAPES)}, got {v!r}")
    return v


def _to_mapping(scene: Scene) -> dict:
    return {f.name: getattr(scene, f.name) for f in dataclasses.fields(Scene)}


# ---------------------------------------------------------------------------------------------
# Validation: each check names the field, the value and what is allowed.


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


def _color(v, name: str) -> tuple[float, float, float]:
    c = _vec3(v, name)
    if not all(0.0 <= x <= 1.0 for x in c):
        raise SceneError(f"field '{name}' must be an RGB colour with components in [0, 1], got {list(v)!r}")
    return c


def _count3(v, name: str) -> tuple[int, int, int]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3:
        raise SceneError(f"field '{name}' must be a list of 3 integers, got {v!r}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, np.integer)) or x < 1:
            raise SceneError(f"field '{name}[{i}]' must be an integer >= 1, got {x!r}")
        out.append(int(x))
    return tuple(out)


def _set(scene, name, value):
    object.__setattr__(scene, name, value)


def _validate(s: Scene) -> None:
    for name in ("name", "description"):
        if not isinstance(getattr(s, name), str):
            raise SceneError(f"field '{name}' must be a string, got {getattr(s, name)!r}")
    if s.precision not in PRECISIONS:
        raise SceneError(f"field 'precision' must be one of {', '.join(PRECISIONS)}, got {s.precision!r}")
    for name in ("rest_density", "gas_constant", "particle_mass", "smoothing_radius", "time_step"):
        _set(s, name, _positive(getattr(s, name), name))
    for name, allowed in (("time_stepping", ("fixed", "adaptive")), ("dt_check", ("error", "warn"))):
        if getattr(s, name) not in allowed:
            raise SceneError(f"field '{name}' must be one of {', '.join(allowed)}, got {getattr(s, name)!r}")
    for name in ("cfl_factor", "viscous_factor", "force_factor"):
        _set(s, name, _positive(getattr(s, name), name))
        if getattr(s, name) > 1:
            raise SceneError(f"field '{name}' must be in (0, 1], got {getattr(s, name)!r}")
    _set(s, "viscosity", _number(s.viscosity, "viscosity"))
    if s.viscosity < 0:
        raise SceneError(f"field 'viscosity' must be >= 0, got {s.viscosity!r}")
    _set(s, "artificial_viscosity", _number(s.artificial_viscosity, "artificial_viscosity"))
    if not 0.0 <= s.artificial_viscosity <= 1.0:
        raise SceneError(f"field 'artificial_viscosity' must be in [0, 1], got {s.artificial_viscosity!r}")
    _set(s, "xsph", _number(s.xsph, "xsph"))
    if not 0.0 <= s.xsph <= 1.0:
        raise SceneError(f"field 'xsph' must be in [0, 1], got {s.xsph!r}")
    _set(s, "surface_tension", _number(s.surface_tension, "surface_tension"))
    if s.surface_tension < 0:
        raise SceneError(f"field 'surface_tension' must be >= 0, got {s.surface_tension!r}")
    _set(s, "gravity", _vec3(s.gravity, "gravity"))
    if not isinstance(s.obstacles, (list, tuple)):
        raise SceneError(f"field 'obstacle' must be a list of obstacles, got {s.obstacles!r}")
    _set(s, "obstacles", tuple(_obstacles.parse(o, i, _vec3, _positive) for i, o in enumerate(s.obstacles)))
    _set(s, "obstacle_spacing", _number(s.obstacle_spacing, "obstacle_spacing"))
    if s.obstacle_spacing < 0:
        raise SceneError(f"field 'obstacle_spacing' must be >= 0 (0: half the smoothing radius), got {s.obstacle_spacing!r}")
    _set(s, "effects", _effects(s))
    if "foam" in s.effects:
        _set(s, "foam", _validate_foam(Foam() if s.foam is None else s.foam))
    for name in ("walls", "clamp_negative_pressure", "separate_coincident", "environment_reflections"):
        if not isinstance(getattr(s, name), bool):
            raise SceneError(f"field '{name}' must be true or false, got {getattr(s, name)!r}")
    if isinstance(s.check_every, bool) or not isinstance(s.check_every, (int, np.integer)) or not 1 <= s.check_every <= 2**31:
        raise SceneError(f"field 'check_every' must be an integer in [1, 2^31], got {s.check_every!r}")
    if s.wall_boundary not in WALL_BOUNDARIES:
        raise SceneError(f"field 'wall_boundary' must be one of {', '.join(WALL_BOUNDARIES)}, got {s.wall_boundary!r}")
    if s.wall_boundary != "seed" and not s.walls:
        raise SceneError(f"field 'wall_boundary' = {s.wall_boundary!r} needs walls = true (it is how the walls act)")
    if s.equation_of_state not in EQUATIONS_OF_STATE:
        raise SceneError(f"field 'equation_of_state' must be one of {', '.join(EQUATIONS_OF_STATE)}, "
                         f"got {s.equation_of_state!r}")
    _set(s, "sound_speed", _number(s.sound_speed, "sound_speed"))
    if s.equation_of_state == "tait" and not s.sound_speed > 0:
        raise SceneError(f"field 'sound_speed' must be > 0 with equation_of_state = \"tait\" (Tait's c0 [m/s]), "
                         f"got {s.sound_speed!r}")
    if s.equation_of_state == "linear" and s.sound_speed != 0:
        raise SceneError(f"field 'sound_speed' is Tait's c0: give it only with equation_of_state = \"tait\" "
                         f"(the linear equation of state's is sqrt(gas_constant)), got {s.sound_speed!r}")
    if s.pressure_force not in PRESSURE_FORCES:
        raise SceneError(f"field 'pressure_force' must be one of {', '.join(PRESSURE_FORCES)}, got {s.pressure_force!r}")
    if s.pressure_solver not in PRESSURE_SOLVERS:
        raise SceneError(f"field 'pressure_solver' must be one of {', '.join(PRESSURE_SOLVERS)}, got {s.pressure_solver!r}")
    if s.pressure_solver == "dfsph":
        if s.equation_of_state != "linear":
            raise SceneError(f"field 'equation_of_state' = {s.equation_of_state!r} is WCSPH's: with pressure_solver = "
                             f"\"dfsph\" the pressure is solved for, from no equation of state")
        if s.pressure_force != "seed":
            raise SceneError(f"field 'pressure_force' = {s.pressure_force!r} is WCSPH's: with pressure_solver = "
                             f"\"dfsph\" the pressure force is DFSPH's own symmetric form")
    _set(s, "dfsph", _validate_dfsph(s.dfsph))
    _set(s, "wall_damping", _number(s.wall_damping, "wall_damping"))
    if not -1.0 <= s.wall_damping <= 0.0:
        raise SceneError(f"field 'wall_damping' must be in [-1, 0] (a factor on the wall-normal velocity), got {s.wall_damping!r}")
    for name in ("box_min", "box_max"):
        _set(s, name, _vec3(getattr(s, name), name))
    for a in range(3):
        if s.box_max[a] <= s.box_min[a]:
            raise SceneError(f"field 'box_max' must exceed 'box_min' on every axis, got box_min={list(s.box_min)} box_max={list(s.box_max)}")
    try:
        _core.grid_cells(s.box_min, s.box_max, s.smoothing_radius)
    except ValueError as e:
        raise SceneError(str(e)) from None
    _set(s, "jitter", _number(s.jitter, "jitter"))
    if not 0.0 <= s.jitter < 0.5:
        raise SceneError(f"field 'jitter' must be in [0, 0.5) (a fraction of the spacing), got {s.jitter!r}")
    if isinstance(s.seed, bool) or not isinstance(s.seed, (int, np.integer)) or s.seed < 0:
        raise SceneError(f"field 'seed' must be an integer >= 0, got {s.seed!r}")
    if not isinstance(s.blocks, tuple) or not s.blocks:
        raise SceneError("a scene needs at least one [[block]] of particles (zero particles given)")
    # a block may end on a face up to rounding of min + spacing * (count - 1)
    slack = 1e-9 * max(s.box_max[a] - s.box_min[a] for a in range(3))
    for i, b in enumerate(s.blocks):
        if not isinstance(b, Block):
            raise SceneError(f"block[{i}] must be a Block, got {b!r}")
        hi = b.max
        for a in range(3):
            if s.walls and (b.min[a] < s.box_min[a] - slack or hi[a] > s.box_max[a] + slack):
                raise SceneError(f"block[{i}] spans {list(b.min)}..{[round(x, 9) for x in hi]}, outside the box {list(s.box_min)}..{list(s.box_max)}")
    _obstacles.validate(s.obstacles, s)
    _set(s, "panels", _panels(s))
    _validate_camera(s.camera)
    _set(s.light, "position", _vec3(s.light.position, "light.position"))
    _set(s.light, "color", _color(s.light.color, "light.color"))
    _set(s, "water_color", _color(s.water_color, "water_color"))
    _validate_environment(s)
    if s.look not in LOOKS:
        raise SceneError(f"field 'look' must be one of {', '.join(LOOKS)}, got {s.look!r}")
    _set(s, "water_look", _validate_water_look(s.water_look))


# what a panel may not change: the clock every panel of a frame shares, the frame's look, and
# the particles and obstacles (the panels compare physics on one setup)
_PANEL_FIXED = ("panels", "time_step", "time_stepping", "camera", "light", "name", "description",
                "blocks", "block", "obstacles", "obstacle")
MAX_PANELS = 4


def _panels(s: Scene) -> tuple[dict, ...]:
    """The [[panel]] tables, each a valid set of changes to the scene (checked by applying it)."""
    if not isinstance(s.panels, (list, tuple)):
        raise SceneError(f"field 'panel' must be an array of tables ([[panel]]), got {s.panels!r}")
    if len(s.panels) == 1 or len(s.panels) > MAX_PANELS:
        raise SceneError(f"field 'panel': 2 to {MAX_PANELS} panels side by side, got {len(s.panels)}")
    panels = []
    for i, panel in enumerate(s.panels):
        if not isinstance(panel, dict) or not panel:
            raise SceneError(f"panel[{i}] must be a table of scene fields to change, got {panel!r}")
        for k in panel:
            if k in _PANEL_FIXED:
                raise SceneError(f"panel[{i}] may not change '{k}' (the panels share the clock, camera, light, "
                                 f"particles and obstacles); it may change any other scene field")
            if k not in _TOP_FIELDS:
                raise SceneError(f"panel[{i}]: unknown field '{k}'")
        try:
            s.replace(panels=(), **panel)
        except SceneError as e:
            raise SceneError(f"panel[{i}]: {str(e).removeprefix('replace(): ')}") from None
        panels.append(dict(panel))
    return tuple(panels)


def _effects(s: Scene) -> tuple[str, ...]:
    """The scene's effects in EFFECTS order: as listed (checked), or inferred from its parameters."""
    if s.effects is None:
        return tuple(e for e, (param, off) in EFFECTS.items() if not _is_off(getattr(s, param), off))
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
    return tuple(e for e in EFFECTS if e in listed)


def _range(v, name: str, lowest: float, strict: bool) -> tuple[float, float]:
    """[min, max] with lowest <= min and min < max (strict) or min <= max."""
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
        raise SceneError(f"field '{name}' must be a list [min, max] of 2 numbers, got {v!r}")
    lo, hi = (_number(x, f"{name}[{i}]") for i, x in enumerate(v))
    if lo < lowest or (hi <= lo if strict else hi < lo):
        order = "min < max" if strict else "min <= max"
        bound = "min > 0" if lowest > 0 else f"min >= {lowest:g}"
        raise SceneError(f"field '{name}' must be [min, max] with {bound} and {order}, got {list(v)!r}")
    return lo, hi


def _integer(v, name: str, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
        raise SceneError(f"field '{name}' must be an integer in [{lo}, {hi}], got {v!r}")
    return int(v)


def _validate_foam(f: Foam) -> Foam:
    """The [foam] table checked field by field (a new Foam: the scene's own may be shared)."""
    if not isinstance(f, Foam):
        raise SceneError(f"field 'foam' must be a table, got {f!r}")
    out = {}
    for name in ("trapped_air", "wave_crest", "speed"):
        out[name] = _range(getattr(f, name), f"foam.{name}", 0.0, strict=True)
    lo, hi = _range(f.lifetime, "foam.lifetime", 0.0, strict=False)
    if lo <= 0:
        raise SceneError(f"field 'foam.lifetime' must be [min, max] with min > 0 and min <= max, got {list(f.lifetime)!r}")
    out["lifetime"] = (lo, hi)
    for name in ("trapped_air_rate", "wave_crest_rate", "buoyancy"):
        out[name] = _number(getattr(f, name), f"foam.{name}")
        if out[name] < 0:
            raise SceneError(f"field 'foam.{name}' must be >= 0, got {getattr(f, name)!r}")
    out["drag"] = _number(f.drag, "foam.drag")
    if not 0.0 <= out["drag"] <= 1.0:
        raise SceneError(f"field 'foam.drag' must be in [0, 1] (a fraction per step), got {f.drag!r}")
    out["surface_normal_min"] = _positive(f.surface_normal_min, "foam.surface_normal_min")
    out["spray_below"] = _integer(f.spray_below, "foam.spray_below", 0, 10**6)
    out["bubble_above"] = _integer(f.bubble_above, "foam.bubble_above", out["spray_below"], 10**6)
    out["capacity"] = _integer(f.capacity, "foam.capacity", 1, MAX_DIFFUSE)
    return Foam(**out)


def _validate_dfsph(d: Dfsph) -> Dfsph:
    """The [dfsph] table checked field by field (a new Dfsph: the scene's own may be shared)."""
    if not isinstance(d, Dfsph):
        raise SceneError(f"field 'dfsph' must be a table, got {d!r}")
    out = {}
    for name in ("density_tolerance", "divergence_tolerance"):
        out[name] = _number(getattr(d, name), f"dfsph.{name}")
        if not 0.0 <= out[name] < 1.0:
            raise SceneError(f"field 'dfsph.{name}' must be in [0, 1) (a mean relative density error), "
                             f"got {getattr(d, name)!r}")
    out["max_iterations"] = _integer(d.max_iterations, "dfsph.max_iterations", 1, MAX_DFSPH_ITERATIONS)
    out["recompression"] = _number(d.recompression, "dfsph.recompression")
    if not 0.0 <= out["recompression"] <= 1.0:
        raise SceneError(f"field 'dfsph.recompression' must be in [0, 1] (a fraction of the density deficit a step), "
                         f"got {d.recompression!r}")
    if not isinstance(d.divergence_free, bool):
        raise SceneError(f"field 'dfsph.divergence_free' must be true or false, got {d.divergence_free!r}")
    return Dfsph(divergence_free=d.divergence_free, **out)


def _validate_water_look(w: WaterLook) -> WaterLook:
    """The [water_look] table checked field by field (a new WaterLook: the scene's own may be shared)."""
    if not isinstance(w, WaterLook):
        raise SceneError(f"field 'water_look' must be a table, got {w!r}")
    if w.depth_filter not in DEPTH_FILTERS:
        raise SceneError(f"field 'water_look.depth_filter' must be one of {', '.join(DEPTH_FILTERS)}, "
                         f"got {w.depth_filter!r}")
    iterations = _integer(w.depth_filter_iterations, "water_look.depth_filter_iterations", 0,
                          MAX_DEPTH_FILTER_ITERATIONS)
    radius = _positive(w.depth_filter_radius, "water_look.depth_filter_radius")
    if radius > MAX_DEPTH_FILTER_RADIUS:
        raise SceneError(f"field 'water_look.depth_filter_radius' must be in (0, {MAX_DEPTH_FILTER_RADIUS:g}] "
                         f"(particle radii), got {w.depth_filter_radius!r}")
    absorption = _vec3(w.absorption, "water_look.absorption")
    if min(absorption) < 0:
        raise SceneError(f"field 'water_look.absorption' must be 3 coefficients >= 0 [1/m] (red, green, blue), "
                         f"got {list(w.absorption)!r}")
    if not isinstance(w.tank, bool):
        raise SceneError(f"field 'water_look.tank' must be true or false, got {w.tank!r}")
    rim = _number(w.tank_rim_fraction, "water_look.tank_rim_fraction")
    if not 0.0 <= rim <= 1.0:
        raise SceneError(f"field 'water_look.tank_rim_fraction' must be in [0, 1] (a fraction of the box's "
                         f"height), got {w.tank_rim_fraction!r}")
    return WaterLook(depth_filter=w.depth_filter, depth_filter_iterations=iterations,
                     depth_filter_radius=radius, absorption=absorption, tank=w.tank, tank_rim_fraction=rim)


def _validate_environment(s: Scene) -> None:
    env = s.environment
    if isinstance(env, str):
        if env and not os.path.isdir(env):
            raise SceneError(f"field 'environment' must be \"\" (the generated sky) or a folder of six cubemap "
                             f"images, or a list of six image paths; the folder {env!r} does not exist")
        return
    if not isinstance(env, (list, tuple)) or len(env) != 6 or not all(isinstance(e, str) for e in env):
        raise SceneError(f"field 'environment' must be \"\", a folder, or a list of six image paths "
                         f"(+X -X +Y -Y +Z -Z), got {env!r}")
    for e in env:
        if not os.path.isfile(e):
            raise SceneError(f"field 'environment': the image {e!r} does not exist")
    _set(s, "environment", tuple(env))


def _validate_camera(c: Camera) -> None:
    for name in ("position", "target", "up"):
        _set(c, name, _vec3(getattr(c, name), f"camera.{name}"))
    _set(c, "fov_deg", _number(c.fov_deg, "camera.fov_deg"))
    if not 0.0 < c.fov_deg < 180.0:
        raise SceneError(f"field 'camera.fov_deg' must be in (0, 180), got {c.fov_deg!r}")
    _set(c, "near", _positive(c.near, "camera.near"))
    _set(c, "far", _number(c.far, "camera.far"))
    if c.far <= c.near:
        raise SceneError(f"field 'camera.far' must exceed camera.near={c.near}, got {c.far!r}")
    view = np.subtract(c.target, c.position)
    if np.linalg.norm(view) == 0:
        raise SceneError("field 'camera.target' must differ from camera.position")
    if np.linalg.norm(np.cross(view, c.up)) < 1e-9 * np.linalg.norm(view) * max(np.linalg.norm(c.up), 1e-300):
        raise SceneError(f"field 'camera.up' must not be parallel to the view direction, got {list(c.up)}")
