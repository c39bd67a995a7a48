"""Static solid obstacles (the effect "obstacles"): boxes and spheres in the scene, their surfaces
sampled as boundary particles (Akinci et al. 2012; the physics is cpp/include/sphcore/effects.hpp).

In a scene file, one table per obstacle:

    [[obstacle]]
    shape = "box"            # min, max: corners [m]
    min = [0.66, 0.0, 0.30]
    max = [0.82, 0.16, 0.70]

    [[obstacle]]
    shape = "sphere"         # centre [m], radius [m]
    centre = [0.5, 0.3, 0.5]
    radius = 0.1

The boundary particles lie on each surface at about `obstacle_spacing` apart (a scene field;
default: half the smoothing radius, the seed's particle spacing). No fluid particle ever enters an
obstacle: the backends put one that would back on the surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _core
from . import motion as _motion
from .errors import SceneError

SHAPES = ("box", "sphere")
MAX_OBSTACLES = 16  # params.hpp: kMaxObstacles


@dataclass(frozen=True)
class Obstacle:
    shape: str
    min: tuple[float, float, float] | None = None     # box
    max: tuple[float, float, float] | None = None     # box
    centre: tuple[float, float, float] | None = None  # sphere
    radius: float | None = None                       # sphere
    motion: "_motion.Motion | None" = None            # [obstacle.motion] (sphcore/motion.py); None: static

    def contains(self, x: np.ndarray) -> np.ndarray:
        """Whether each point (n, 3) is strictly inside."""
        x = np.asarray(x, dtype=float)
        if self.shape == "box":
            return np.all((x > np.asarray(self.min)) & (x < np.asarray(self.max)), axis=1)
        return np.linalg.norm(x - np.asarray(self.centre), axis=1) < self.radius

    def surface_points(self, spacing: float) -> np.ndarray:
        """Points on the surface about `spacing` apart: a box's faces on a grid that includes its
        edges and corners once; a sphere's by the Fibonacci lattice."""
        if self.shape == "box":
            lo, hi = np.asarray(self.min, float), np.asarray(self.max, float)
            # intervals of at most `spacing` (to rounding: a whole number of spacings is exact)
            axes = [np.linspace(lo[a], hi[a], max(2, math.ceil((hi[a] - lo[a]) / spacing - 1e-9) + 1)) for a in range(3)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            on_face = np.any(np.isclose(grid, lo) | np.isclose(grid, hi), axis=1)
            return grid[on_face]
        n = max(12, round(4 * math.pi * self.radius**2 / spacing**2))
        k = np.arange(n) + 0.5
        polar = np.arccos(1 - 2 * k / n)
        azimuth = math.pi * (1 + 5**0.5) * k
        unit = np.stack([np.cos(azimuth) * np.sin(polar), np.cos(polar), np.sin(azimuth) * np.sin(polar)], axis=1)
        return np.asarray(self.centre) + self.radius * unit

    def mesh(self, segments: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Triangles of the surface for the renderer: (positions, normals), float32 (3 t, 3)."""
        if self.shape == "box":
            lo, hi = np.asarray(self.min, float), np.asarray(self.max, float)
            corners = np.array([[hi[a] if (k >> a) & 1 else lo[a] for a in range(3)] for k in range(8)])
            tris, normals = [], []
            for axis in range(3):
                u, v = (axis + 1) % 3, (axis + 2) % 3
                for side in (0, 1):
                    quad = [k for k in range(8) if ((k >> axis) & 1) == side]
                    quad = sorted(quad, key=lambda k: (((k >> u) & 1), ((k >> v) & 1)))  # (0,0) (0,1) (1,0) (1,1)
                    a, b, c, d = (corners[k] for k in quad)
                    tris += [a, c, d, a, d, b]
                    normal = np.zeros(3)
                    normal[axis] = 1.0 if side else -1.0
                    normals += [normal] * 6
            return np.asarray(tris, np.float32), np.asarray(normals, np.float32)
        theta = np.linspace(0.0, np.pi, segments // 2 + 1)
        phi = np.linspace(0.0, 2 * np.pi, segments + 1)
        unit = lambda t, p: np.array([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)])  # noqa: E731
        normals = []
        for i in range(len(theta) - 1):
            for j in range(len(phi) - 1):
                a, b = unit(theta[i], phi[j]), unit(theta[i + 1], phi[j])
                c, d = unit(theta[i + 1], phi[j + 1]), unit(theta[i], phi[j + 1])
                normals += [a, b, c, a, c, d]
        normals = np.asarray(normals)
        return (np.asarray(self.centre) + self.radius * normals).astype(np.float32), normals.astype(np.float32)

    def to_core(self) -> "_core.ObstacleShape":
        o = _core.ObstacleShape()
        if self.shape == "box":
            o.kind, o.a, o.b = _core.OBSTACLE_BOX, self.min, self.max
        else:
            o.kind, o.a, o.b = _core.OBSTACLE_SPHERE, self.centre, (self.radius, 0.0, 0.0)
        return o

    def to_toml(self) -> list[str]:
        names = ("min", "max") if self.shape == "box" else ("centre", "radius")
        lines = [f'shape = "{self.shape}"'] + [f"{n} = {_toml(getattr(self, n))}" for n in names]
        return lines + (["", "[obstacle.motion]"] + self.motion.to_toml() if self.motion is not None else [])


def _toml(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, tuple) else repr(float(v))


def parse(table, i: int, vec3, positive) -> Obstacle:
    """One [[obstacle]] table (or an Obstacle), checked field by field."""
    if isinstance(table, Obstacle):
        table = {k: v for k, v in vars(table).items() if v is not None}
    if not isinstance(table, dict):
        raise SceneError(f"obstacle[{i}] must be a table with a shape, got {table!r}")
    shape = table.get("shape")
    if shape not in SHAPES:
        raise SceneError(f"field 'obstacle[{i}].shape' must be one of {', '.join(SHAPES)}, got {shape!r}")
    fields = ("min", "max") if shape == "box" else ("centre", "radius")
    for k in table:
        if k not in ("shape", "motion") and k not in fields:
            raise SceneError(f"unknown field 'obstacle[{i}].{k}' for a {shape}; allowed: shape, {', '.join(fields)}, motion")
    for k in fields:
        if k not in table:
            raise SceneError(f"obstacle[{i}] (a {shape}) lacks the field '{k}'")
    motion = _motion.parse(table["motion"], f"obstacle[{i}].motion") if "motion" in table else None
    if shape == "box":
        lo, hi = vec3(table["min"], f"obstacle[{i}].min"), vec3(table["max"], f"obstacle[{i}].max")
        if not all(hi[a] > lo[a] for a in range(3)):
            raise SceneError(f"obstacle[{i}]: max {list(hi)} must exceed min {list(lo)} on every axis")
        return Obstacle("box", min=lo, max=hi, motion=motion)
    return Obstacle("sphere", centre=vec3(table["centre"], f"obstacle[{i}].centre"),
                    radius=positive(table["radius"], f"obstacle[{i}].radius"), motion=motion)


def validate(obstacles: tuple[Obstacle, ...], scene) -> None:
    """Obstacles inside the box (a sphere at least h from every wall, so that the walls and the
    sphere never push a particle into each other), none filling the box across, and no fluid
    particle starting inside one."""
    if len(obstacles) > MAX_OBSTACLES:
        raise SceneError(f"field 'obstacle': at most {MAX_OBSTACLES} obstacles, got {len(obstacles)}")
    lo_box, hi_box, h = np.asarray(scene.box_min), np.asarray(scene.box_max), scene.smoothing_radius
    for i, o in enumerate(obstacles):
        if o.shape == "box":
            if np.any(np.asarray(o.min) < lo_box) or np.any(np.asarray(o.max) > hi_box):
                raise SceneError(f"obstacle[{i}] spans {list(o.min)}..{list(o.max)}, outside the box "
                                 f"{list(scene.box_min)}..{list(scene.box_max)}")
            if all(o.min[a] <= lo_box[a] and o.max[a] >= hi_box[a] for a in range(3)):
                raise SceneError(f"obstacle[{i}] fills the whole box")
        elif np.any(np.asarray(o.centre) - o.radius < lo_box + h) or np.any(np.asarray(o.centre) + o.radius > hi_box - h):
            raise SceneError(f"obstacle[{i}] (a sphere at {list(o.centre)}, radius {o.radius}) must keep at least "
                             f"smoothing_radius = {h} from every wall of the box")
    if obstacles:
        x, _ = scene.initial_state()
        for i, o in enumerate(obstacles):
            inside = np.nonzero(o.contains(x))[0]
            if len(inside):
                raise SceneError(f"{len(inside)} fluid particles start inside obstacle[{i}] (the first: particle "
                                 f"{inside[0]} at {x[inside[0]].tolist()}); move the blocks or the obstacle")


def boundary_particles(obstacles: tuple[Obstacle, ...], spacing: float) -> np.ndarray:
    """All obstacles' surface points, (n, 3) float64."""
    if not obstacles:
        return np.zeros((0, 3))
    return np.concatenate([o.surface_points(spacing) for o in obstacles])
