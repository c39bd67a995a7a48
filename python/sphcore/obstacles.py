"""Static solid obstacles (the effect "obstacles"): boxes, spheres and triangle meshes in the scene,
their surfaces sampled as boundary particles (Akinci et al. 2012; the physics is
cpp/include/sphcore/effects.hpp).

In a scene file, one table per obstacle:

    [[obstacle]]
    shape = "box"            # min, max: corners [m]
    min = [0.66, 0.0, 0.30]
    max = [0.82, 0.16, 0.70]

    [[obstacle]]
    shape = "sphere"         # centre [m], radius [m]
    centre = [0.5, 0.3, 0.5]
    radius = 0.1

    [[obstacle]]
    shape = "mesh"           # mesh: a file (.obj, .stl, .ply), relative to the scene file; placed
    mesh = "pier.stl"        # by scale, then rotation [degrees about x, then y, then z], then
    scale = 0.1              # translation [m], as a mesh block is (sphcore/geometry.py)
    translation = [0.8, 0.0, 0.3]

A mesh body may be closed (a solid: no fluid particle may start inside it) or open (a sheet, a
plate: solid from both sides). Its triangles are wound outwards where it is closed
(geometry.oriented), sampled evenly (geometry.surface_samples), and drawn with smooth normals where
the mesh is smooth (geometry.shading_normals).

The boundary particles lie on each surface at about `obstacle_spacing` apart (a scene field;
default: half the smoothing radius, the seed's particle spacing). No fluid particle ever enters an
obstacle: the backends put one that would back on the surface.
"""

from __future__ import annotations

import math
import dataclasses
from dataclasses import dataclass

import numpy as np

from . import _core
from . import geometry as _geometry
from . import motion as _motion
from .errors import SceneError

SHAPES = ("box", "sphere", "mesh")
MESH_FIELDS = ("mesh", "scale", "rotation", "translation")  # checked as a mesh block's are


@dataclass(frozen=True)
class Obstacle:
    shape: str
    min: tuple[float, float, float] | None = None     # box
    max: tuple[float, float, float] | None = None     # box
    centre: tuple[float, float, float] | None = None  # sphere
    radius: float | None = None                       # sphere
    mesh: str | None = None                           # mesh: the file's path
    scale: tuple[float, float, float] | None = None   # mesh: per axis
    rotation: tuple[float, float, float] | None = None  # mesh: degrees about x, then y, then z
    translation: tuple[float, float, float] | None = None  # mesh [m]
    motion: "_motion.Motion | None" = None            # [obstacle.motion] (sphcore/motion.py); None: static

    def body(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """A mesh's placed vertices, its triangles (wound outwards where closed) and whether it is
        closed (geometry.mesh_body; cached)."""
        return _geometry.mesh_body(self.mesh, self.scale, self.rotation, self.translation, "obstacle.mesh")

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Its bounds as the scene places it: (lo, hi), float64 (3,) each."""
        if self.shape == "box":
            return np.asarray(self.min, dtype=np.float64), np.asarray(self.max, dtype=np.float64)
        if self.shape == "sphere":
            c = np.asarray(self.centre, dtype=np.float64)
            return c - self.radius, c + self.radius
        v, _, _ = self.body()
        return v.min(axis=0), v.max(axis=0)

    def contains(self, x: np.ndarray) -> np.ndarray:
        """Whether each point (n, 3) is strictly inside."""
        x = np.asarray(x, dtype=float)
        if self.shape == "box":
            return np.all((x > np.asarray(self.min)) & (x < np.asarray(self.max)), axis=1)
        if self.shape == "mesh":  # an open mesh (a sheet) has no inside
            v, f, closed = self.body()
            return _geometry.inside(x, v, f) if closed else np.zeros(len(x), dtype=bool)
        return np.linalg.norm(x - np.asarray(self.centre), axis=1) < self.radius

    def surface_points(self, spacing: float) -> np.ndarray:
        """Points on the surface about `spacing` apart: a box's faces on a grid that includes its
        edges and corners once; a sphere's by the Fibonacci lattice; a mesh's by
        geometry.surface_samples (cached)."""
        if self.shape == "mesh":
            return np.array(_geometry.mesh_body_samples(self.mesh, self.scale, self.rotation, self.translation,
                                                        spacing, "obstacle.mesh"))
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

    def render_triangles(self, segments: int = 32) -> tuple[np.ndarray, np.ndarray]:
        """Triangles of the surface for the renderer: (positions, normals), float32 (3 t, 3); a mesh's
        own triangles, with geometry.shading_normals."""
        if self.shape == "mesh":
            v, f, _ = self.body()
            return v[f].reshape(-1, 3).astype(np.float32), _geometry.shading_normals(v, f).astype(np.float32)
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
        elif self.shape == "mesh":
            # its triangles in world coordinates, 9 numbers each, wound counter-clockwise seen from
            # outside (closed) or consistently (open); a and b: their bounds
            v, f, _ = self.body()
            o.kind, o.a, o.b = _core.OBSTACLE_MESH, tuple(v.min(axis=0)), tuple(v.max(axis=0))
            o.triangles = np.ascontiguousarray(v[f], dtype=np.float64).reshape(-1)
        else:
            o.kind, o.a, o.b = _core.OBSTACLE_SPHERE, self.centre, (self.radius, 0.0, 0.0)
        return o

    def to_toml(self) -> list[str]:
        names = {"box": ("min", "max"), "sphere": ("centre", "radius"), "mesh": MESH_FIELDS}[self.shape]
        lines = [f'shape = "{self.shape}"'] + [f"{n} = {_toml(getattr(self, n))}" for n in names]
        return lines + (["", "[obstacle.motion]"] + self.motion.to_toml() if self.motion is not None else [])


def _toml(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, tuple) else repr(float(v))


def parse(table, i: int, vec3, positive, mesh_fields: dict) -> Obstacle:
    """One [[obstacle]] table (or an Obstacle), checked field by field; a mesh's fields by
    `mesh_fields` (MESH_FIELDS: the scene field table's entries for a mesh block's, with their
    defaults), and its file read and placed (a SceneError naming the obstacle and the file where it
    is missing, unreadable or has no area)."""
    if isinstance(table, Obstacle):
        table = {k: v for k, v in vars(table).items() if v is not None}
    if not isinstance(table, dict):
        raise SceneError(f"obstacle[{i}] must be a table with a shape, got {table!r}")
    shape = table.get("shape")
    if shape not in SHAPES:
        raise SceneError(f"field 'obstacle[{i}].shape' must be one of {', '.join(SHAPES)}, got {shape!r}")
    fields = {"box": ("min", "max"), "sphere": ("centre", "radius"), "mesh": MESH_FIELDS}[shape]
    for k in table:
        if k not in ("shape", "motion") and k not in fields:
            raise SceneError(f"unknown field 'obstacle[{i}].{k}' for a {shape}; allowed: shape, {', '.join(fields)}, motion")
    for k in fields[:1] if shape == "mesh" else fields:  # a mesh's placement has defaults
        if k not in table:
            raise SceneError(f"obstacle[{i}] (a {shape}) lacks the field '{k}'")
    motion = _motion.parse(table["motion"], f"obstacle[{i}].motion") if "motion" in table else None
    if shape == "mesh":
        return dataclasses.replace(_mesh(table, i, mesh_fields), motion=motion)
    if shape == "box":
        lo, hi = vec3(table["min"], f"obstacle[{i}].min"), vec3(table["max"], f"obstacle[{i}].max")
        if not all(hi[a] > lo[a] for a in range(3)):
            raise SceneError(f"obstacle[{i}]: max {list(hi)} must exceed min {list(lo)} on every axis")
        return Obstacle("box", min=lo, max=hi, motion=motion)
    return Obstacle("sphere", centre=vec3(table["centre"], f"obstacle[{i}].centre"),
                    radius=positive(table["radius"], f"obstacle[{i}].radius"), motion=motion)


def _mesh(table: dict, i: int, mesh_fields: dict) -> Obstacle:
    o = Obstacle("mesh", **{k: mesh_fields[k].check(table.get(k, mesh_fields[k].default), f"obstacle[{i}].{k}")
                            for k in MESH_FIELDS})
    v, f, _ = _geometry.mesh_body(o.mesh, o.scale, o.rotation, o.translation, f"obstacle[{i}].mesh")
    if not np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1).sum() > 0:
        raise SceneError(f"obstacle[{i}]: the mesh '{o.mesh}' has no area (its {len(f)} triangles are all "
                         f"degenerate: points or lines), so it has no surface to sample")
    return o


def validate(obstacles: tuple[Obstacle, ...], scene) -> None:
    """Obstacles inside the box (a sphere at least h from every wall, so that the walls and the
    sphere never push a particle into each other), none filling the box across, a mesh large
    enough to sample at the obstacles' spacing, and no fluid particle starting inside one."""
    lo_box, hi_box, h = np.asarray(scene.box_min), np.asarray(scene.box_max), scene.smoothing_radius
    moving = [i for i, o in enumerate(obstacles) if o.motion is not None]
    if moving and scene.pressure_solver != "wcsph":
        raise SceneError(f"obstacle[{moving[0]}] moves (its motion table), which works with pressure_solver = "
                         f"\"wcsph\" only (DFSPH's solves do not yet take a moving boundary's velocity), "
                         f"got {scene.pressure_solver!r}")
    for i, o in enumerate(obstacles):
        if o.shape == "box":
            if np.any(np.asarray(o.min) < lo_box) or np.any(np.asarray(o.max) > hi_box):
                raise SceneError(f"obstacle[{i}] spans {list(o.min)}..{list(o.max)}, outside the box "
                                 f"{list(scene.box_min)}..{list(scene.box_max)}")
            if all(o.min[a] <= lo_box[a] and o.max[a] >= hi_box[a] for a in range(3)):
                raise SceneError(f"obstacle[{i}] fills the whole box")
        elif o.shape == "mesh":
            _validate_mesh(o, i, scene)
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


def _validate_mesh(o: Obstacle, i: int, scene) -> None:
    v, _, _ = o.body()
    lo, hi = v.min(axis=0), v.max(axis=0)
    lo_box, hi_box = np.asarray(scene.box_min), np.asarray(scene.box_max)
    # a mesh may stand on a wall, to rounding: STL keeps float32 vertices (a relative 6e-8)
    slack = 1e-6 * float(max(np.max(hi_box - lo_box), np.max(np.abs(v))))
    if np.any(lo < lo_box - slack) or np.any(hi > hi_box + slack):
        raise SceneError(f"obstacle[{i}]: the mesh '{o.mesh}', placed, spans {lo.round(6).tolist()}.."
                         f"{hi.round(6).tolist()}, outside the box {list(scene.box_min)}..{list(scene.box_max)}; "
                         f"change its scale or translation")
    spacing = scene.obstacle_spacing or 0.5 * scene.smoothing_radius
    extent = float(np.max(hi - lo))
    if extent < spacing:
        raise SceneError(f"obstacle[{i}]: the mesh '{o.mesh}', placed, is {extent:.3g} m across at most, less than "
                         f"the obstacles' spacing {spacing:g} m (obstacle_spacing, or half the smoothing radius): "
                         f"too small to sample as boundary particles; give obstacle_spacing = {extent / 2:.3g} "
                         f"or less, or a larger scale")


def boundary_particles(obstacles: tuple[Obstacle, ...], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """All obstacles' surface points, (n, 3) float64, and the index of the obstacle each samples (n,)."""
    surfaces = [o.surface_points(spacing) for o in obstacles]
    if not surfaces:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int32)
    owners = np.repeat(np.arange(len(surfaces), dtype=np.int32), [len(x) for x in surfaces])
    return np.concatenate(surfaces), owners
