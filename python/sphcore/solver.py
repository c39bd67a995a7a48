"""sphcore.Solver: a scene advanced on a backend. Thin: validation here, physics in the core."""

from __future__ import annotations

import os
import tempfile
import warnings
import zipfile
import zlib

import numpy as np

from . import _core, scene_fields, surface
from .errors import BackendError, SceneError, SimulationError
from .motion import core_motions
from .obstacles import Obstacle, boundary_particles
from .scene import Scene, load_scene, scene_from_toml

CHECKPOINT_FORMAT = 3  # 2: with the diffuse particles (foam); 3: with what a step carries over
READABLE_CHECKPOINT_FORMATS = (2, 3)  # a format 2 checkpoint resumes with cold DFSPH solves and a fresh first dt

# the diffuse particles' classes (core foam.hpp: DiffuseKind), by their kind value
DIFFUSE_KINDS = ("spray", "foam", "bubble")

BACKENDS = ("cpu", "cuda", "auto")


def backends() -> dict[str, dict]:
    """For each backend: whether it is usable here and, if not, why."""
    ok, why = _core.cuda_usable()
    return {
        "cpu": {"usable": True, "why": "always built"},
        "cuda": {"usable": bool(ok), "why": "usable: " + _core.cuda_device_name() if ok else why},
    }


def build_info() -> dict:
    """What was compiled: version, compiler, OpenMP threads, CUDA (yes/no and why), precisions."""
    return dict(_core.build_info())


def _config(scene: Scene) -> "_core.SceneConfig":
    """The scene's parameters (scene_fields.core_config: every field that feeds the core), with the
    boundary particles sampled on the obstacles' surfaces (and, with wall_boundary = "particles", on
    the box's faces, sampled as an obstacle's are: the core's boundary terms)."""
    c = scene_fields.core_config(scene)
    solids = scene.obstacles
    if scene_fields.canonical("wall_boundary", scene.wall_boundary) == "particles":
        solids = solids + (Obstacle("box", min=scene.box_min, max=scene.box_max),)
    c.boundary_particles, owners = boundary_particles(solids, scene.obstacle_spacing or 0.5 * scene.smoothing_radius)
    if scene.obstacles:  # whose each boundary particle is (the moving ones move with their body; the loads)
        c.boundary_obstacle = np.where(owners < len(scene.obstacles), owners, -1).astype(np.int32)  # -1: walls
        c.motion_path = core_motions([o.motion for o in scene.obstacles])[1]
    return c


def _check_fixed_step(scene: Scene) -> None:
    """A fixed time_step beyond the CFL limit at the speed of sound (cfl_factor h / c: sqrt(k), or Tait's c0)
    or the viscous limit stops here, before it can blow up (or warns, with dt_check = "warn").
    Flow speeds are left out: weakly compressible SPH assumes them well below c, and the seed's
    own step sits just inside cfl_factor h / c."""
    if scene.time_stepping != "fixed":
        return
    limit, which = _core.step_limit(_config(scene), 0.0, 0.0)
    if scene.time_step <= limit:
        return
    why = {"cfl": f"the CFL limit cfl_factor h / c = {scene.cfl_factor} * {scene.smoothing_radius} m / "
                  f"{scene.cfl_factor * scene.smoothing_radius / limit:.4g} m/s "  # the core's c, from its limit
                  f"(c (1 + 1.2 artificial_viscosity), c = {'sound_speed' if scene.equation_of_state == 'tait' else 'sqrt(gas_constant)'})",
           "viscous": "the viscous limit viscous_factor h^2 rest_density / viscosity"}[which]
    msg = (f"field 'time_step' = {scene.time_step:g} s exceeds {why} = {limit:.4g} s: the run would go unstable. "
           f"Use time_step <= {limit:.4g}, or time_stepping = \"adaptive\"")
    if scene.dt_check == "warn":
        warnings.warn(msg, RuntimeWarning, stacklevel=3)
    else:
        raise SceneError(msg)


def _state_array(value, name: str, dtype, n: int | None) -> np.ndarray:
    """A validated C-contiguous (n, 3) array of `dtype`, or a ValueError naming `name`."""
    try:
        a = np.asarray(value)
    except Exception as e:  # e.g. ragged lists
        raise ValueError(f"{name} must be an array of shape (n, 3): {e}") from None
    if a.dtype.kind not in "fiu" or a.dtype == bool:
        raise ValueError(f"{name} must hold real numbers, got dtype {a.dtype}")
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {a.shape}")
    if a.shape[0] == 0:
        raise ValueError(f"{name} must hold at least one particle (zero particles given)")
    if n is not None and a.shape[0] != n:
        raise ValueError(f"{name} must have {n} rows to match positions, got {a.shape[0]}")
    bad = ~np.isfinite(a).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be finite: particle {i} has {a[i].tolist()} ({int(bad.sum())} such particles)")
    return _in_precision(a, name, dtype)


def _in_precision(a: np.ndarray, name: str, dtype) -> np.ndarray:
    """`a` as a C-contiguous array of `dtype`, or a ValueError if a value overflows it."""
    with np.errstate(over="ignore"):
        out = np.ascontiguousarray(a, dtype=dtype)
    bad = ~np.isfinite(out).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} must be representable in {np.dtype(dtype).name}: particle {i} has {a[i].tolist()}")
    return out


def _separate_coincident(x: np.ndarray, h: float, lo, hi) -> np.ndarray:
    """Positions with exact duplicates nudged apart. Coincident particles feel no pressure from each
    other (the pair's direction is undefined, grad W is taken as 0 there), so a group started at one
    point would move as one forever. The k-th duplicate (k >= 1) of a point moves by
    1e-3 h cbrt(k) along the k-th direction of a Fibonacci sphere: deterministic, tiny, and the
    density then pushes the group apart."""
    # candidates first, by a 64-bit hash of each row's bits (a 1-D sort: fast at millions of rows);
    # the exact grouping then runs on those alone
    bits = np.ascontiguousarray(x, dtype=np.float64).view(np.uint64).reshape(-1, 3)
    with np.errstate(over="ignore"):
        key = (bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)) \
            ^ (bits[:, 2] * np.uint64(0x165667B19E3779F9))
    sorted_key = np.sort(key)
    repeated = sorted_key[1:][sorted_key[1:] == sorted_key[:-1]]
    if repeated.size == 0:
        return x
    candidates = np.flatnonzero(np.isin(key, repeated))
    x_c = x[candidates]
    _, inverse, counts = np.unique(x_c, axis=0, return_inverse=True, return_counts=True)
    if counts.max() == 1:
        return x
    inverse = inverse.ravel()
    order = np.argsort(inverse, kind="stable")
    starts = np.cumsum(counts) - counts
    rank_c = np.empty(len(x_c), dtype=np.int64)
    rank_c[order] = np.arange(len(x_c)) - np.repeat(starts, counts)
    rank = np.zeros(len(x), dtype=np.int64)
    rank[candidates] = rank_c
    k = rank[rank > 0].astype(np.float64)
    z = 1 - 2 * (k % 1024 + 0.5) / 1024
    phi = k * np.pi * (3 - np.sqrt(5))
    ring = np.sqrt(1 - z * z)
    d = np.stack([ring * np.cos(phi), ring * np.sin(phi), z], axis=1)
    out = x.copy()
    out[rank > 0] += 1e-3 * h * np.cbrt(k)[:, None] * d
    if lo is not None:
        np.clip(out, lo, hi, out=out)
    warnings.warn(f"{int((rank > 0).sum())} particles shared a position with another; nudged apart by up to "
                  f"{1e-3 * h * np.cbrt(k.max()):.3g} m", RuntimeWarning, stacklevel=4)
    return out


class Solver:
    """An SPH simulation of `scene` on `backend` ("cpu", "cuda" or "auto": CUDA when usable).

    `scene` is a Scene, a built-in scene's name or the path of a scene file. positions /
    velocities: optional (n, 3) initial state replacing the scene's blocks. Raises BackendError
    where the backend asked for cannot run, SceneError for a scene it refuses (a fixed time_step
    beyond its stability limits), RuntimeError for one too large for the device's free memory.

    Advance it with step(n) or advance(seconds); read the state with positions, velocities,
    densities and pressures (NumPy copies, in the order the particles were given); save(path) and
    Solver.load(path) checkpoint it.
    """

    def __init__(self, scene: "Scene | str", backend: str = "auto", positions=None, velocities=None):
        backend = self._set_scene(scene, backend)
        if positions is None:
            if velocities is not None:
                raise ValueError("velocities given without positions")
            positions, velocities = self.scene.initial_state()
        x = self._checked_positions(positions)
        v = np.zeros_like(x) if velocities is None else _state_array(velocities, "velocities", self._dtype, len(x))
        self._start(backend, x, v)

    def _set_scene(self, scene, backend: str) -> str:
        """Take the scene (validated) and its precision; the backend to run on ("auto" resolved)."""
        self.scene = load_scene(scene)
        """The scene it simulates (a Scene, validated)."""
        if backend not in BACKENDS:
            raise ValueError(f"unknown backend {backend!r}; allowed: {', '.join(BACKENDS)}")
        usable = backends()
        if backend == "auto":
            backend = "cuda" if usable["cuda"]["usable"] else "cpu"
        elif not usable[backend]["usable"]:
            raise BackendError(f"backend '{backend}' is not usable here: {usable[backend]['why']}")
        self._dtype = np.float32 if self.scene.precision == "float32" else np.float64
        return backend

    def _start(self, backend: str, x: np.ndarray, v: np.ndarray) -> None:
        """The backend's solver for the state x, v (checked arrays in the solver's precision)."""
        _check_fixed_step(self.scene)
        try:
            self._core = _core.make_solver(_config(self.scene), backend, self.scene.precision, x, v)
        except ValueError as e:
            raise SceneError(str(e)) from None

    # --- running -----------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance n steps of scene.time_step.

        Raises SimulationError naming the first step, particle and quantity (density, velocity or
        position) that went non-finite: on the CPU at that step, on CUDA at the next check (every
        scene.check_every steps); the state is then that of the step the check ran at.
        """
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"step(n): n must be an integer >= 0, got {n!r}")
        try:
            self._core.step(int(n))
        except _core.NonFiniteError as e:
            raise SimulationError(f"{self.scene.name} on {self.backend}: {e}") from None

    def advance(self, seconds: float) -> None:
        """Advance the simulated time by `seconds`: fixed steps, round(seconds / time_step) of them;
        adaptive, as many as it takes, the last one shortened to land on the time exactly."""
        seconds = float(seconds)
        if not (np.isfinite(seconds) and seconds >= 0):
            raise ValueError(f"advance(seconds): seconds must be finite and >= 0, got {seconds!r}")
        try:
            self._core.advance(seconds)
        except _core.NonFiniteError as e:
            raise SimulationError(f"{self.scene.name} on {self.backend}: {e}") from None

    def set_state(self, positions, velocities=None) -> None:
        """Replace the state: positions (n, 3) inside the box, velocities (n, 3) (zero if omitted)."""
        x = self._checked_positions(positions)
        v = np.zeros_like(x) if velocities is None else _state_array(velocities, "velocities", self._dtype, len(x))
        self._core.set_state(x, v)

    def _checked_positions(self, positions) -> np.ndarray:
        x = _state_array(positions, "positions", np.float64, None)
        if self.scene.separate_coincident:
            walls = (self.scene.box_min, self.scene.box_max) if self.scene.walls else (None, None)
            x = _separate_coincident(x, self.scene.smoothing_radius, *walls)
        if self.scene.walls:  # particles started outside the box are put on its faces
            lo, hi = np.asarray(self.scene.box_min), np.asarray(self.scene.box_max)
            outside = ((x < lo) | (x > hi)).any(axis=1)
            if outside.any():
                i = int(np.flatnonzero(outside)[0])
                far = float(np.max(np.maximum(lo - x, x - hi)))
                warnings.warn(f"{int(outside.sum())} particles started outside the box {lo.tolist()}..{hi.tolist()} "
                              f"(the first: particle {i} at {x[i].tolist()}; up to {far:.3g} m out) and were put "
                              f"on its faces", RuntimeWarning, stacklevel=3)
                x = np.clip(x, lo, hi)
        return _in_precision(x, "positions", self._dtype)

    # --- state (copies, in particle order) -----------------------------------------------------
    @property
    def positions(self) -> np.ndarray:
        """Positions [m], (n, 3) in the solver's precision, in the order the particles were given."""
        return self._core.read("positions")

    @property
    def velocities(self) -> np.ndarray:
        """Velocities [m/s], (n, 3) in the solver's precision, in the order the particles were given."""
        return self._core.read("velocities")

    @property
    def densities(self) -> np.ndarray:
        """Densities of the last density evaluation (the start of the last step)."""
        return self._core.read("densities")

    @property
    def pressures(self) -> np.ndarray:
        """Pressures [Pa] of the last density evaluation, (n,): the equation of state's, or DFSPH's
        solved pressure."""
        return self._core.read("pressures")

    def write_positions_to_gl_buffer(self, gl_buffer: int) -> None:
        """The positions (float32 x, y, z, particle order) into the OpenGL buffer object `gl_buffer`
        of the calling thread's current context, at least 12 bytes a particle: on CUDA a copy on the
        device (CUDA-OpenGL interop, for a context on the same GPU), the buffer kept registered until
        release_gl_buffer; the CPU backend raises ValueError (the renderer then uploads `positions`)."""
        try:
            self._core.write_positions_to_gl_buffer(int(gl_buffer))
        except RuntimeError as e:
            raise RuntimeError(f"the positions could not be written into GL buffer {gl_buffer}: {e}") from None

    def release_gl_buffer(self, gl_buffer: int) -> None:
        """Let go of a GL buffer that write_positions_to_gl_buffer wrote (CUDA keeps it registered
        between frames); call it before the buffer is deleted. A no-op for a buffer never written."""
        self._core.release_gl_buffer(int(gl_buffer))

    # --- the surface ---------------------------------------------------------------------------
    def surface_mesh(self, *, cube_size: float = surface.CUBE_SIZE,
                     iso_threshold: float = surface.ISO_THRESHOLD) -> surface.SurfaceMesh:
        """The water's surface now, a closed triangle mesh around the fluid particles (splashsurf:
        sphcore.surface): (vertices (V, 3) in the solver's precision, triangles (T, 3) int64), wound
        counter-clockwise seen from outside. From the scene's smoothing radius and spacing
        (cbrt(particle_mass / rest_density)); cube_size is the marching cubes' edge as a fraction of
        the spacing (0.1..1), iso_threshold the colour field's level taken as the surface (0..1)."""
        return surface.scene_surface(self.scene, self.positions, cube_size=cube_size, iso_threshold=iso_threshold)

    # --- foam (a scene with the effect "foam") --------------------------------------------------
    @property
    def n_diffuse(self) -> int:
        """Diffuse (spray, foam, bubble) particles now; 0 in a scene without foam."""
        return self._core.n_diffuse

    def diffuse(self) -> dict:
        """The diffuse particles: positions and velocities (n, 3), lifetimes left [s] (n,), and
        kinds (n,) (0 spray, 1 foam, 2 bubble: DIFFUSE_KINDS), in the solver's precision (kinds int8)."""
        d = self._core.read_diffuse()
        return {"positions": d[:, 0:3].copy(), "velocities": d[:, 4:7].copy(), "lifetimes": d[:, 3].copy(),
                "kinds": d[:, 7].astype(np.int8)}

    def set_diffuse(self, positions, velocities, lifetimes, kinds) -> None:
        """Replace the diffuse particles (a scene with foam): positions and velocities (n, 3),
        lifetimes (n,) > 0 [s], kinds (n,) in 0..2; n may be 0 (none), at most the foam's capacity."""
        if self.scene.foam is None:
            raise ValueError(f"scene {self.scene.name!r} has no foam: its effects do not list 'foam'")
        lifetimes = np.asarray(lifetimes, dtype=np.float64)
        kinds = np.asarray(kinds)
        n = len(lifetimes)
        if lifetimes.shape != (n,) or kinds.shape != (n,):
            raise ValueError(f"lifetimes and kinds must have shape (n,), got {lifetimes.shape} and {kinds.shape}")
        if n and not (np.isfinite(lifetimes).all() and (lifetimes > 0).all()):
            raise ValueError("lifetimes must be finite and > 0")
        if n and not (np.issubdtype(kinds.dtype, np.integer) and ((kinds >= 0) & (kinds < len(DIFFUSE_KINDS))).all()):
            raise ValueError(f"kinds must be integers in 0..{len(DIFFUSE_KINDS) - 1} ({', '.join(DIFFUSE_KINDS)})")
        if n > self.scene.foam.capacity:
            raise ValueError(f"{n} diffuse particles given; the scene's foam.capacity is {self.scene.foam.capacity}")
        state = np.zeros((n, 8), dtype=self._dtype)
        if n:
            state[:, 0:3] = _state_array(positions, "positions", self._dtype, n)
            state[:, 4:7] = _state_array(velocities, "velocities", self._dtype, n)
            state[:, 3] = lifetimes
            state[:, 7] = kinds
        self._core.set_diffuse(state)

    def foam_potentials(self) -> dict:
        """Each fluid particle's foam potentials of the last step (particle order): trapped_air [m/s],
        wave_crest, kinetic_energy [J] (before the thresholds), and neighbours (fluid within h)."""
        if self.scene.foam is None:
            raise ValueError(f"scene {self.scene.name!r} has no foam: its effects do not list 'foam'")
        u = self._core.read_foam_potentials()
        return {"trapped_air": u[:, 0].copy(), "wave_crest": u[:, 1].copy(), "kinetic_energy": u[:, 2].copy(),
                "neighbours": u[:, 3].astype(np.int64)}

    def body_models(self) -> list[np.ndarray]:
        """Each obstacle's rigid motion now as a 4 x 4 matrix (float64) taking a point of the body
        as the scene file places it to where it is: [R | pivot + translation - R pivot] (bodies()'
        pose; the identity for one at rest). The renderer draws moving bodies with it."""
        models = []
        for pose in self._poses(self.time):
            rotation, translation, pivot = pose[0], pose[1], pose[4]
            m = np.eye(4)
            m[:3, :3] = rotation
            m[:3, 3] = pivot + translation - rotation @ pivot
            models.append(m)
        return models

    def _poses(self, t: float) -> list[tuple]:
        """Each obstacle's (rotation, translation, velocity, angular velocity, pivot) at time t, as the
        core's pose pass evaluates them (motion.hpp); at rest for a static one (pivot: its bounds'
        centre)."""
        motions, path = core_motions([o.motion for o in self.scene.obstacles])
        out = []
        for i, o in enumerate(self.scene.obstacles):
            if o.motion is None:
                lo, hi = o.bounds()
                out.append((np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.5 * (lo + hi)))
            else:
                pose = _core.body_pose(motions[i], path, t)
                out.append(tuple(np.asarray(a) for a in pose) + (np.asarray(o.motion.pivot, dtype=np.float64),))
        return out

    def bodies(self) -> list[dict]:
        """Each obstacle, in the scene's [[obstacle]] order: where it is now and what the fluid did to
        it in the last step taken. Keys: `shape`; `rotation` (3, 3) and `translation` (3,) of its pose
        now (a point x0 of the body as the scene file places it is at pivot + translation +
        rotation (x0 - pivot); at rest: the identity and 0); `pivot` (3,) [m]; `velocity` (3,) of the
        moving pivot [m/s] and `angular_velocity` (3,) [rad/s]; `force` (3,) [N] and `torque` (3,)
        [N m] about `torque_about` (3,) [m]: the fluid's push and drag on the body's boundary
        particles (Akinci et al. 2012's boundary terms' reactions) as the last step computed them,
        from its start state, about the pivot where it was then (a static body's: the centre of its
        bounds). Before any step: those of the state as loaded."""
        loads = self._core.obstacle_loads()
        t_load = self.time - self._core.last_dt if self.steps > 0 else self.time
        out = []
        for i, (o, now, then) in enumerate(zip(self.scene.obstacles, self._poses(self.time), self._poses(t_load))):
            rotation, translation, velocity, omega, pivot = now
            about = then[4] + then[1]  # the pivot where the step that made the loads saw it
            force, torque_origin = loads[i, :3], loads[i, 3:]
            out.append({"shape": o.shape, "rotation": rotation, "translation": translation, "pivot": pivot,
                        "velocity": velocity, "angular_velocity": omega, "force": force.copy(),
                        "torque": torque_origin - np.cross(about, force), "torque_about": about})
        return out

    @property
    def pressure_solve_stats(self) -> dict:
        """DFSPH's work (pressure_solver = "dfsph"): the last step's density and divergence solves'
        iterations and mean relative errors, and their iterations summed over all steps; all 0
        with WCSPH."""
        return dict(self._core.pressure_solve_stats)

    @property
    def time(self) -> float:
        """Simulated time [s] since the start (a resumed checkpoint keeps its clock)."""
        return self._core.time

    @property
    def steps(self) -> int:
        """Steps taken since the start."""
        return self._core.steps

    @property
    def n_particles(self) -> int:
        """Fluid particles (the diffuse ones of foam not counted: n_diffuse)."""
        return self._core.n_particles

    @property
    def backend(self) -> str:
        """The backend that runs it: "cpu" or "cuda" ("auto" resolved)."""
        return self._core.backend

    @property
    def precision(self) -> str:
        """The state's floating-point precision: "float32" or "float64" (the scene's)."""
        return self._core.precision

    @property
    def step_layout(self) -> str:
        """How a step runs here, in words (CUDA: a graph of kernels, and the threads a particle has)."""
        return self._core.step_layout

    # --- checkpoints -------------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the full state to `path` (.npz), atomically (a temporary file in the same folder,
        renamed over `path` once complete): the scene, positions, velocities, the diffuse particles,
        the clock, and what the next step starts from besides: with DFSPH its solves' last pressures
        (the warm start), and the largest squared speed and acceleration that set the next adaptive step."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=".sphcore-checkpoint-", suffix=".npz")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, format=CHECKPOINT_FORMAT, scene=self.scene.to_toml(), backend=self.backend,
                         positions=self.positions, velocities=self.velocities,
                         diffuse=self._core.read_diffuse(), warm_start=self._warm_start(),
                         step_maxima=np.array(self._core.step_maxima, dtype=np.float64),
                         steps=np.int64(self.steps), time=np.float64(self.time))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise

    def _warm_start(self) -> np.ndarray:
        """DFSPH's warm start, (n, 2): the density and divergence solves' last kappa; (0, 2) without DFSPH."""
        if self.scene.pressure_solver != "dfsph":
            return np.zeros((0, 2))
        return np.stack([self._core.read("density_warm_start"), self._core.read("divergence_warm_start")], axis=1)

    @classmethod
    def load(cls, path, backend: str = "auto") -> "Solver":
        """A solver resuming from a checkpoint written by save(). On the same backend and precision
        the run continues bit for bit as if it had not stopped (the state determines the future)."""
        path = os.fspath(path)
        if not os.path.isfile(path):
            raise ValueError(f"checkpoint {path!r} does not exist" + (" (it is a folder)" if os.path.isdir(path) else ""))
        try:
            with np.load(path, allow_pickle=False) as data:
                fmt = int(data["format"])
                if fmt not in READABLE_CHECKPOINT_FORMATS:
                    raise ValueError(f"checkpoint {path!r} has format {fmt}; this sphcore reads formats "
                                     f"{', '.join(map(str, READABLE_CHECKPOINT_FORMATS))}")
                scene = scene_from_toml(str(data["scene"]), where=f"checkpoint {path}")
                x, v = data["positions"], data["velocities"]
                diffuse = data["diffuse"]
                steps, time = int(data["steps"]), float(data["time"])
                warm_start = data["warm_start"] if fmt >= 3 else None
                step_maxima = tuple(float(m) for m in data["step_maxima"]) if fmt >= 3 else None
        except SceneError:
            raise
        except KeyError as e:
            raise ValueError(f"{path!r} is not a sphcore checkpoint: it holds no {e.args[0].split()[0]} "
                             f"(a checkpoint is what Solver.save or `--checkpoint-every` writes)") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error) as e:
            raise ValueError(
                f"checkpoint {path!r} is damaged or truncated ({type(e).__name__}: {e}), so it cannot be resumed. "
                "sphcore writes a checkpoint whole or not at all (into a temporary file, then renamed), so "
                "this file was cut or changed afterwards (a copy that did not finish, a full disk): resume "
                "from an intact copy, or run the scene again without --resume") from None
        # the saved state is the solver's own, exactly: checked as arrays, but never nudged apart where
        # particles coincide nor put back in the box (what the constructor does to a state a user gives)
        sim = cls.__new__(cls)
        backend = sim._set_scene(scene, backend)
        x = _state_array(x, "positions", sim._dtype, None)
        sim._start(backend, x, _state_array(v, "velocities", sim._dtype, len(x)))
        sim._core.set_clock(steps, time)
        if step_maxima is not None:
            sim._core.set_step_maxima(*step_maxima)
        if warm_start is not None and len(warm_start):
            if warm_start.shape != (sim.n_particles, 2):
                raise ValueError(f"checkpoint {path!r}: warm_start has shape {warm_start.shape}, "
                                 f"expected ({sim.n_particles}, 2)")
            dtype = np.float64 if sim.precision == "float64" else np.float32
            sim._core.set_warm_start(*(np.ascontiguousarray(warm_start[:, k], dtype=dtype) for k in (0, 1)))
        if len(diffuse):
            sim.set_diffuse(diffuse[:, 0:3], diffuse[:, 4:7], diffuse[:, 3], diffuse[:, 7].astype(np.int64))
        return sim

    def memory(self) -> dict:
        """Bytes the backend holds (host for cpu, device for cuda), by purpose: state, sort, grid."""
        return dict(self._core.memory())

    def stats(self) -> dict:
        """Summary of the state: speeds, density error, energies, momentum."""
        v = self.velocities.astype(np.float64)
        rho = self.densities.astype(np.float64)
        x = self.positions.astype(np.float64)
        m = self.scene.particle_mass
        speed2 = np.einsum("ij,ij->i", v, v)
        rel = (rho - self.scene.rest_density) / self.scene.rest_density
        g = np.asarray(self.scene.gravity)
        return {
            "time": self.time,
            "steps": self.steps,
            "n_particles": self.n_particles,
            "dt": self._core.last_dt,
            "dt_limit": self._core.last_limiter,
            "max_speed": float(np.sqrt(speed2.max())),
            "mean_density": float(rho.mean()),
            "mean_density_error": float(np.abs(rel).mean()),
            "max_density_error": float(np.abs(rel).max()),
            "kinetic_energy": float(0.5 * m * speed2.sum()),
            "potential_energy": float(-m * (x @ g).sum()),
            "momentum": (m * v.sum(axis=0)).tolist(),
            "finite": bool(np.isfinite(x).all() and np.isfinite(v).all() and np.isfinite(rho).all()),
            **self._foam_stats(),
            **({"pressure_solve": self.pressure_solve_stats} if self.scene.pressure_solver == "dfsph" else {}),
        }

    def _foam_stats(self) -> dict:
        if self.scene.foam is None:
            return {}
        kinds = self._core.read_diffuse()[:, 7].astype(np.int64)
        emitted, dropped = self._core.foam_counts
        return {"diffuse": {k: int((kinds == i).sum()) for i, k in enumerate(DIFFUSE_KINDS)},
                "diffuse_emitted": int(emitted), "diffuse_dropped": int(dropped)}

    def __repr__(self) -> str:
        return (f"Solver(scene={self.scene.name!r}, backend={self.backend!r}, precision={self.precision!r}, "
                f"n_particles={self.n_particles}, steps={self.steps}, time={self.time:.6g})")
