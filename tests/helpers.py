"""What the test modules share (imported as `helpers`: pytest puts tests/ on sys.path for its
conftest.py). Test modules import only from here, from sph_reference (the float64 reference) and
from the package.

- The reference step's setting: a small box of the seed's constants, a jittered start, the
  reference run, the precisions' dtypes and tolerances.
- The foam tests' pool and its stirred start.
- CUDA: why the CUDA tests cannot run here, by cause (for the skip, or with SPHCORE_REQUIRE_CUDA=1
  the failure), and what a CUDA solver ran (its backend and step layout), which the tests that
  compare CUDA with the CPU assert: a CPU solver, or a layout other than the one a test means,
  fails instead of passing by comparing the CPU with itself, or the wrong kernels with the CPU.
"""

from __future__ import annotations

import os

import numpy as np

import sphcore
import sph_reference as ref

# --- the reference step (test_reference_step.py, and the effect, obstacle and DFSPH tests) -------

DTYPE = {"float64": np.float64, "float32": np.float32}
# Positions (max_i |x_i - x_ref_i|_inf / L, L the largest box edge) and velocities (max_i |v_i -
# v_ref_i|_inf / max_i |v_ref_i|_inf) against the float64 reference over a few steps: float64 differs
# from it only in the order of its sums (rounding of 1e-16 a value, grown by the flow's sensitivity
# to its start over the steps compared), float32 in its rounding of every value (6e-8 relative), which
# the pressure k (rho - rho0), a difference of nearly equal densities, magnifies: the velocities take
# it at once, the positions through a step's dt, against the box's size.
TOL_X = {"float64": 1e-10, "float32": 1e-4}
TOL_V = {"float64": 1e-10, "float32": 1e-3}


def base_scene(precision="float64", **changes):
    """The seed's constants in a 6.4 x 6.4 x 5.4 cm box filled by a 7 x 7 x 6 lattice (294 particles)."""
    s = sphcore.load_scene("seed_cube").replace(
        precision=precision, box_min=[0.0, 0.0, 0.0], box_max=[0.064, 0.064, 0.054],
        block=[dict(min=[0.002, 0.002, 0.002], count=[7, 7, 6], spacing=0.01)])
    return s.replace(**changes) if changes else s


def initial_state(scene, seed=42):
    """Jittered lattice (+-0.1 spacing) with random velocities (sigma 0.2 m/s) heading into the walls."""
    rng = np.random.default_rng(seed)
    x, _ = scene.initial_state()
    x = x + rng.uniform(-0.001, 0.001, x.shape)
    v = rng.normal(0.0, 0.2, x.shape)
    return x, v


def run_reference(x, v, P, n):
    """n steps of the float64 reference (sph_reference.step) from (x, v): the positions, velocities,
    the last step's densities and pressures, and the wall hits counted over the steps."""
    hits = 0
    rho = p = None
    for _ in range(n):
        x, v, rho, p, h = ref.step(x, v, P)
        hits += h
    return x, v, rho, p, hits


# --- foam (test_foam.py, and the export of a foam scene) ------------------------------------------

FOAM_H = 0.02
FOAM_SPACING = 0.01

# A pool filling the floor of its box, with foam
FOAM_TOML = f"""
name = "foam_test"
precision = "float64"
effects = ["gravity", "viscosity", "foam"]
viscosity = 1.0
clamp_negative_pressure = true
gas_constant = 200.0
rest_density = 1000.0
particle_mass = 0.001
smoothing_radius = {FOAM_H}
time_step = 0.0004
box_min = [0.0, 0.0, 0.0]
box_max = [0.125, 0.3, 0.125]

[[block]]
min = [0.005, 0.005, 0.005]
count = [12, 8, 12]
spacing = {FOAM_SPACING}
"""


def rng_state(scene, seed=1, speed=1.5):
    """The scene's lattice, jittered, with random velocities (a violently stirred block)."""
    rng = np.random.default_rng(seed)
    x, _ = scene.initial_state()
    x = x + rng.uniform(-0.2, 0.2, x.shape) * FOAM_SPACING
    return x, rng.normal(0.0, speed, x.shape)


# --- CUDA: why it cannot run here -----------------------------------------------------------------

# SPHCORE_REQUIRE_CUDA=1: a CUDA test that cannot run here fails (with the cause) instead of being
# skipped; unset, empty or 0: it is skipped with the cause. The GPU machine's scripts set it, so that
# a build without kernels for the card, or a driver too old for the build, cannot pass as a machine
# without a GPU.
REQUIRE_CUDA = "SPHCORE_REQUIRE_CUDA"


def cuda_required() -> bool:
    """Whether SPHCORE_REQUIRE_CUDA asks for the CUDA tests to run (1) or lets them skip (unset, "", 0)."""
    value = os.environ.get(REQUIRE_CUDA, "")
    if value not in ("", "0", "1"):
        raise ValueError(f"{REQUIRE_CUDA} must be 1 (the CUDA tests must run) or 0 (they may skip), got {value!r}")
    return value == "1"


def cuda_unusable_reason(usable: bool, why: str, compiled: bool) -> str | None:
    """Why the CUDA backend cannot run here, by cause, from sphcore.backends()["cuda"] (usable, why)
    and build_info()["cuda_compiled"]; None where it can. The core's `why` (solver.hpp:
    cuda_usable) says "no GPU: ..." for a missing device and for a missing or unusable driver alike;
    the reason tells them apart, and from a build without CUDA or without kernels for this GPU."""
    if usable:
        return None
    if not compiled:
        return f"a build without CUDA: {why}"
    if why.startswith("no GPU: no CUDA device"):
        return f"no CUDA device: {why.removeprefix('no GPU: ')}"
    if why.startswith("no GPU: the CUDA driver"):
        return f"no usable CUDA driver: {why.removeprefix('no GPU: ')}"
    if "has no kernels in this build" in why:
        return f"a build without kernels for this GPU: {why}"
    return f"CUDA unusable: {why}"


def cuda_skip_reason() -> str | None:
    """Why the CUDA tests cannot run here (cuda_unusable_reason of this process); None where they can."""
    cuda = sphcore.backends()["cuda"]
    return cuda_unusable_reason(bool(cuda["usable"]), cuda["why"], bool(sphcore.build_info()["cuda_compiled"]))


# --- CUDA: what a solver ran ----------------------------------------------------------------------

# The CUDA kernels' layouts, as SPHCORE_THREADS_PER_PARTICLE names them (grid.hpp's partial sums):
# one thread a particle, the build's sum lanes a particle (a thread a partial sum), and the density
# and force kernels a warp a particle (the other pair kernels the sum lanes).
LAYOUTS = ("1", "sum_lanes", "32")
# The sorts (SPHCORE_SORT): the one-kernel sort of column lists, and the general scan, binning, reorder;
# and a tiled grid's (params.hpp: beyond the dense grid's reach, or SPHCORE_GRID=tiled) radix sort
SORTS = ("lists", "scan", "tiles")


def sum_lanes() -> str:
    return str(sphcore.build_info()["sum_lanes"])


def set_layout(monkeypatch, threads):
    """Force the CUDA solvers made from now on into a layout of LAYOUTS."""
    monkeypatch.setenv("SPHCORE_THREADS_PER_PARTICLE", sum_lanes() if threads == "sum_lanes" else threads)


def forced_layout() -> str | None:
    """The layout of LAYOUTS that SPHCORE_THREADS_PER_PARTICLE forces, None where unset."""
    value = os.environ.get("SPHCORE_THREADS_PER_PARTICLE", "")
    if not value:
        return None
    return "sum_lanes" if value == sum_lanes() else value


def forced_sort() -> str | None:
    """The sort of SORTS that SPHCORE_SORT (or SPHCORE_GRID=tiled) forces, None where unset."""
    if os.environ.get("SPHCORE_GRID", "") == "tiled":
        return "tiles"
    return os.environ.get("SPHCORE_SORT", "") or None


def cuda_step_layout(threads: str, sort: str) -> str:
    """The step layout a CUDA solver reports (Solver.step_layout) for a layout of LAYOUTS and a sort
    of SORTS: the step as one graph of kernels."""
    lanes = "%s threads a particle" % sum_lanes()
    kernels = {"1": "1 thread a particle", "sum_lanes": lanes,
               "32": "a warp a particle (density, forces), %s (the other pair kernels)" % lanes}[threads]
    return "graph of kernels: %s; %s" % (kernels, {"lists": "sort in one kernel", "scan": "sort: scan, binning, reorder",
                                                    "tiles": "sort: radix, tiles"}[sort])


def cuda_step_layouts(threads: str | None = None, sort: str | None = None) -> list[str]:
    """The step layouts a CUDA solver may report with this layout and sort (None: the one forced by
    the environment, or where none is, any)."""
    threads, sort = threads or forced_layout(), sort or forced_sort()
    return [cuda_step_layout(t, s) for t in ([threads] if threads else LAYOUTS) for s in ([sort] if sort else SORTS)]


def assert_ran_on_cuda(sim, threads: str | None = None, sort: str | None = None) -> None:
    """`sim` (a Solver, or anything with its backend and step_layout) runs on the CUDA backend, its
    step one graph of kernels, in this layout of LAYOUTS and sort of SORTS (None: the one the
    environment forces, or where none is, any of them)."""
    assert sim.backend == "cuda", f"the solver runs on the {sim.backend} backend, not CUDA"
    allowed = cuda_step_layouts(threads, sort)
    assert sim.step_layout in allowed, (
        f"the CUDA step layout is {sim.step_layout!r}; the test means {' or '.join(map(repr, allowed))}")


def cuda_pair(scene, threads: str | None = None, sort: str | None = None, **kw):
    """A CPU and a CUDA solver of the same scene and state (kw: positions, velocities), checked to run
    on those backends: the CUDA one in this layout and sort (assert_ran_on_cuda)."""
    cpu = sphcore.Solver(scene, backend="cpu", **kw)
    gpu = sphcore.Solver(scene, backend="cuda", **kw)
    assert cpu.backend == "cpu" and cpu.step_layout == "cpu", (cpu.backend, cpu.step_layout)
    assert_ran_on_cuda(gpu, threads, sort)
    return cpu, gpu


def camera_basis(cam):
    """A pinhole camera's eye and unit forward, right and up vectors (float64), written out here
    (independent of render.look_at)."""
    eye, target, up = (np.asarray(a, float) for a in (cam.position, cam.target, cam.up))
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return eye, forward, right, np.cross(right, forward)


def seed_diffuse(sim, n: int = 600, seed: int = 3) -> None:
    """Diffuse particles in, on and above drop_in_pool's pool (its foam walks the fluid's grid): n
    a third each of bubbles, foam and spray, at rest, with 2 s to live."""
    rng = np.random.default_rng(seed)
    lo, hi = np.array(sim.scene.box_min), np.array(sim.scene.box_max)
    x = rng.uniform(lo + 0.02, hi - 0.02, (n, 3))
    x[:, 1] = np.repeat([0.06, 0.125, 0.2], n // 3 + 1)[:n] + rng.uniform(-0.01, 0.01, n)
    sim.set_diffuse(x, np.zeros((n, 3)), np.full(n, 2.0), np.repeat([2, 1, 0], n // 3 + 1)[:n])


def assert_plate_holds_the_dam(sim, plate_x: float, rounds: int = 12, steps: int = 100) -> None:
    """A dam breaking against a plate across the tank at x = plate_x: no particle is ever past it,
    and the water did reach it (over 100 particles within 2 cm of it at some point)."""
    reached = 0
    for _ in range(rounds):
        sim.step(steps)
        x = sim.positions
        assert not (x[:, 0] > plate_x).any(), f"step {sim.steps}: {(x[:, 0] > plate_x).sum()} particles past the plate"
        reached = max(reached, int((x[:, 0] > plate_x - 0.02).sum()))
    assert reached > 100 and sim.stats()["finite"]


GRID_LAYOUTS = ("dense", "tiled")  # the neighbour grid's cell starts (SPHCORE_GRID)


def runs_in_each_grid_layout(monkeypatch, scene, backend: str, steps: int, foam: bool, check=None) -> list[list]:
    """The state after `steps` steps of `scene` with the grid forced into each layout (GRID_LAYOUTS, by
    SPHCORE_GRID): positions, velocities, densities and, with foam (diffuse particles seeded at the
    start: they walk the grid from there), the diffuse particles. check(solver, layout) looks at
    each solver before it steps."""
    runs = []
    for grid in GRID_LAYOUTS:
        monkeypatch.setenv("SPHCORE_GRID", grid)
        sim = sphcore.Solver(scene, backend=backend)
        if check is not None:
            check(sim, grid)
        if foam:
            seed_diffuse(sim)
        sim.step(steps)
        runs.append([sim.positions, sim.velocities, sim.densities])
        if foam:
            assert sim.n_diffuse > 100
            runs[-1] += list(sim.diffuse().values())
    return runs
