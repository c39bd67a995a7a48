"""CUDA backend: parity with the CPU backend and awkward sizes. Runs where a GPU is usable."""

import ctypes
import gc
import re

import numpy as np
import pytest

import sphcore
from helpers import (LAYOUTS, assert_ran_on_cuda, cuda_pair, cuda_step_layout, runs_in_each_grid_layout, set_layout,
                     sum_lanes)
from sphcore import _core

pytestmark = pytest.mark.cuda


@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("name", ["seed_cube", "dam_break"])
def test_step0_densities_match_cpu(name, precision):
    cpu, gpu = cuda_pair(sphcore.load_scene(name).replace(precision=precision))
    assert gpu.backend == "cuda" and gpu.precision == precision
    rel = np.abs(gpu.densities - cpu.densities) / cpu.densities
    assert rel.max() < 1e-5
    np.testing.assert_allclose(gpu.pressures, cpu.pressures, rtol=1e-4, atol=1e-5 * 200 * 1000)


@pytest.mark.parametrize("threads", ["auto", *LAYOUTS])
@pytest.mark.parametrize("precision, tol", [("float32", 1e-5), ("float64", 1e-9)])
def test_seed_cube_100_steps_positions_match_cpu(monkeypatch, precision, tol, threads):
    # each layout forced on the seed cube (auto: a warp a particle)
    if threads != "auto":
        set_layout(monkeypatch, threads)
    cpu, gpu = cuda_pair(sphcore.load_scene("seed_cube").replace(precision=precision),
                         threads="32" if threads == "auto" else threads)
    cpu.step(100)
    gpu.step(100)
    assert gpu.steps == 100 and gpu.time == pytest.approx(cpu.time)
    assert np.abs(gpu.positions - cpu.positions).max() < tol
    assert np.abs(gpu.velocities - cpu.velocities).max() < 1e3 * tol


@pytest.mark.parametrize("precision, tol", [("float32", 1e-5), ("float64", 1e-9)])
def test_monaghan_pressure_force_matches_cpu(precision, tol):
    cpu, gpu = cuda_pair(sphcore.load_scene("seed_cube").replace(precision=precision, pressure_force="monaghan"))
    cpu.step(100)
    gpu.step(100)
    assert np.abs(gpu.positions - cpu.positions).max() < tol


def test_dam_break_1000_steps_matches_cpu_in_aggregate():
    cpu, gpu = cuda_pair(sphcore.load_scene("dam_break"))
    cpu.step(1000)
    gpu.step(1000)
    a, b = cpu.stats(), gpu.stats()
    assert b["finite"]
    assert b["mean_density"] == pytest.approx(a["mean_density"], rel=0.01)
    assert b["kinetic_energy"] == pytest.approx(a["kinetic_energy"], rel=0.01)


@pytest.mark.parametrize("n", [1, 2, 127, 129, 1000, 4099])
def test_sizes_not_multiple_of_block(n):
    scene = sphcore.load_scene("seed_cube").replace(precision="float64")
    rng = np.random.default_rng(n)
    x = rng.uniform(scene.box_min, scene.box_max, (n, 3))
    v = rng.normal(0, 0.1, (n, 3))
    cpu, gpu = cuda_pair(scene, positions=x, velocities=v)
    np.testing.assert_allclose(gpu.densities, cpu.densities, rtol=1e-12)
    cpu.step(20)
    gpu.step(20)
    np.testing.assert_allclose(gpu.positions, cpu.positions, rtol=0, atol=1e-9)


def test_faces_and_empty_cells():
    """Particles exactly on all six faces and corners of a box whose grid is mostly empty."""
    scene = sphcore.load_scene("seed_cube").replace(precision="float64")
    lo, hi = np.array(scene.box_min), np.array(scene.box_max)
    corners = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)], float)
    faces = np.array([[0.5, 0.5, 0], [0.5, 0.5, 1], [0.5, 0, 0.5], [0.5, 1, 0.5], [0, 0.5, 0.5], [1, 0.5, 0.5]])
    x = lo + np.concatenate([corners, faces]) * (hi - lo)
    cpu, gpu = cuda_pair(scene, positions=x)
    cpu.step(50)
    gpu.step(50)
    g = gpu.positions
    assert np.isfinite(g).all() and (g >= lo).all() and (g <= hi).all()
    np.testing.assert_allclose(g, cpu.positions, atol=1e-10)


def test_set_state_and_readback_order():
    scene = sphcore.load_scene("seed_cube")
    gpu = sphcore.Solver(scene, backend="cuda")
    assert_ran_on_cuda(gpu)
    x0 = gpu.positions
    gpu.step(10)
    gpu.set_state(x0, np.zeros_like(x0))
    np.testing.assert_array_equal(gpu.positions, x0)
    np.testing.assert_array_equal(gpu.velocities, 0)


def test_four_million_particles_1000_steps_finite():
    scene = sphcore.load_scene("dam_break").replace(
        box_max=[3.2, 2.0, 1.6],
        block=[{"min": [0.005, 0.005, 0.005], "count": [160, 160, 160], "spacing": 0.01}],
    )
    gpu = sphcore.Solver(scene, backend="cuda")
    assert_ran_on_cuda(gpu, "1")  # a large scene: one thread a particle
    assert gpu.n_particles == 160**3
    gpu.step(1000)
    s = gpu.stats()
    assert s["finite"]
    x = gpu.positions
    assert (x >= scene.box_min).all() and (x <= scene.box_max).all()


def test_a_failed_allocation_says_what_was_asked_and_what_is_free():
    """With all but ~16 MiB of the device's memory taken (through the driver API, in the primary
    context the runtime uses), a 1M-particle solver cannot allocate its buffers: a RuntimeError that
    names the bytes asked for and the MiB free, not a crash; with the memory back, the scene runs."""
    scene = sphcore.load_scene("dam_break").replace(
        box_max=[2.02, 1.02, 1.01], block=[{"min": [0.005, 0.005, 0.005], "count": [100, 100, 100], "spacing": 0.01}])
    warm = sphcore.Solver(scene, backend="cuda")  # its kernels loaded before the memory is taken
    warm.step(1)
    del warm
    gc.collect()
    driver = ctypes.CDLL("libcuda.so.1")

    def call(name, *args):
        result = getattr(driver, name)(*args)
        assert result == 0, f"{name}: CUresult {result}"

    call("cuInit", 0)
    device, context = ctypes.c_int(), ctypes.c_void_p()
    call("cuDeviceGet", ctypes.byref(device), 0)
    call("cuDevicePrimaryCtxRetain", ctypes.byref(context), device)
    taken = ctypes.c_uint64(0)
    try:
        call("cuCtxSetCurrent", context)
        free, total = ctypes.c_size_t(), ctypes.c_size_t()
        call("cuMemGetInfo_v2", ctypes.byref(free), ctypes.byref(total))
        size = free.value - (16 << 20)
        while driver.cuMemAlloc_v2(ctypes.byref(taken), ctypes.c_size_t(size)) != 0:
            size -= 16 << 20  # a free total need not be one block
            assert size > 0, "could not take the device's memory"
        message = r"CUDA out of memory: asked for (\d+) bytes \([\d.]+ MiB\), ([\d.]+) MiB free of ([\d.]+) MiB"
        with pytest.raises(RuntimeError, match=message) as e:
            sphcore.Solver(scene, backend="cuda")
        asked, free_mib, total_mib = (float(w) for w in re.search(message, str(e.value)).groups())
        assert asked >= 4 * scene.n_particles  # one float a particle at least
        left = free.value - size  # at most; the solver's first buffers took some of it
        assert free_mib * 2**20 <= left + 2**20  # (the message's MiB are rounded)
        assert total_mib * 2**20 == pytest.approx(total.value, rel=1e-4)
    finally:
        if taken.value:
            call("cuMemFree_v2", taken)
        call("cuDevicePrimaryCtxRelease_v2", device)
    again = sphcore.Solver(scene, backend="cuda")
    assert_ran_on_cuda(again)
    again.step(2)
    assert again.stats()["finite"]


@pytest.mark.parametrize("effects", [("gravity", "viscosity"), ("gravity", "viscosity", "artificial_viscosity", "xsph",
                                                                 "surface_tension")])
def test_every_layout_gives_the_same_bits(monkeypatch, effects):
    # the kernels' layouts of grid.hpp's partial sums (ParticleThreads, WarpParticle): same order, same bits
    params = {"artificial_viscosity": 0.05, "xsph": 0.2, "surface_tension": 0.5}
    scene = sphcore.load_scene("dam_break").replace(effects=effects, viscosity=3.5,
                                                    **{k: v for k, v in params.items() if k in effects})
    runs = []
    for threads in LAYOUTS:
        set_layout(monkeypatch, threads)
        sim = sphcore.Solver(scene, backend="cuda")
        assert_ran_on_cuda(sim, threads)  # each layout ran, not one of them three times
        sim.step(200)
        runs.append((sim.positions, sim.velocities, sim.densities))
    for run in runs[1:]:
        for a, b in zip(runs[0], run):
            np.testing.assert_array_equal(a, b)


def test_step_layout_says_how_the_step_runs(monkeypatch):
    seed = sphcore.load_scene("seed_cube")
    wide = "%s threads a particle" % sum_lanes()
    assert sphcore.Solver(seed, backend="cuda").step_layout == (
        "graph of kernels: a warp a particle (density, forces), %s (the other pair kernels); sort in one kernel" % wide)
    set_layout(monkeypatch, "sum_lanes")
    assert sphcore.Solver(seed, backend="cuda").step_layout == "graph of kernels: %s; sort in one kernel" % wide
    set_layout(monkeypatch, "1")
    assert sphcore.Solver(seed, backend="cuda").step_layout == "graph of kernels: 1 thread a particle; sort in one kernel"
    monkeypatch.setenv("SPHCORE_SORT", "scan")
    assert sphcore.Solver(seed, backend="cuda").step_layout == (
        "graph of kernels: 1 thread a particle; sort: scan, binning, reorder")
    monkeypatch.delenv("SPHCORE_SORT")
    monkeypatch.delenv("SPHCORE_THREADS_PER_PARTICLE")
    # the dam break's grid (256,000 columns) is too large for the one-kernel sort
    assert sphcore.Solver(sphcore.load_scene("dam_break"), backend="cuda").step_layout.endswith(
        "; sort: scan, binning, reorder")
    # in a small grid it is the sort of the scenes small enough for a warp a particle
    for count in ([10, 20, 15], [20, 20, 20], [40, 20, 20]):
        block = [{"min": [0.005, 0.005, 0.005], "count": count, "spacing": 0.01}]
        layout = sphcore.Solver(small_dam_break().replace(block=block), backend="cuda").step_layout
        assert ("a warp a particle" in layout) == layout.endswith("; sort in one kernel"), layout
    assert sphcore.Solver(seed, backend="cpu").step_layout == "cpu"
    # the parity tests' spelling of the layouts (helpers.cuda_step_layout) is the solver's
    assert cuda_step_layout("32", "lists") == (
        "graph of kernels: a warp a particle (density, forces), %s (the other pair kernels); sort in one kernel" % wide)
    assert cuda_step_layout("sum_lanes", "lists") == "graph of kernels: %s; sort in one kernel" % wide
    assert cuda_step_layout("1", "scan") == "graph of kernels: 1 thread a particle; sort: scan, binning, reorder"


def test_a_bad_threads_per_particle_setting_is_refused(monkeypatch):
    monkeypatch.setenv("SPHCORE_THREADS_PER_PARTICLE", "3")
    with pytest.raises(ValueError, match="SPHCORE_THREADS_PER_PARTICLE must be 1, %s .* or 32" % sum_lanes()):
        sphcore.Solver(sphcore.load_scene("seed_cube"), backend="cuda")


def test_a_bad_sort_setting_is_refused(monkeypatch):
    monkeypatch.setenv("SPHCORE_SORT", "radix")
    with pytest.raises(ValueError, match="SPHCORE_SORT must be 'lists' .* or 'scan' .*, got 'radix'"):
        sphcore.Solver(sphcore.load_scene("seed_cube"), backend="cuda")
    monkeypatch.setenv("SPHCORE_SORT", "lists")
    with pytest.raises(ValueError, match="SPHCORE_SORT=lists takes grids of at most 65535 columns; this scene's has 256000"):
        sphcore.Solver(sphcore.load_scene("dam_break"), backend="cuda")


def small_dam_break(effects=("gravity", "viscosity"), **kw):
    """A dam break in a box small enough for the one-kernel sort (12,000 columns), 3,000 particles."""
    return sphcore.load_scene("dam_break").replace(
        box_max=[0.4, 0.3, 0.2], block=[{"min": [0.005, 0.005, 0.005], "count": [10, 20, 15], "spacing": 0.01}],
        effects=effects, **kw)


@pytest.mark.parametrize("threads", ["auto", "1"])
@pytest.mark.parametrize("effects", [("gravity", "viscosity"), ("gravity", "viscosity", "artificial_viscosity", "xsph",
                                                                 "surface_tension")])
def test_both_sorts_give_the_same_bits(monkeypatch, threads, effects):
    # the one-kernel sort (column lists) places each particle where the general one (scan, binning,
    # reorder) does: a stable sort of the id order, so the same sums
    params = {"artificial_viscosity": 0.05, "xsph": 0.2, "surface_tension": 0.5}
    scene = small_dam_break(effects, viscosity=3.5, **{k: v for k, v in params.items() if k in effects})
    if threads != "auto":
        set_layout(monkeypatch, threads)
    runs = []
    for sort in ["lists", "scan"]:
        monkeypatch.setenv("SPHCORE_SORT", sort)
        sim = sphcore.Solver(scene, backend="cuda")
        assert sim.step_layout.endswith("sort in one kernel" if sort == "lists" else "sort: scan, binning, reorder")
        assert_ran_on_cuda(sim, "32" if threads == "auto" else threads, sort)  # auto: a warp a particle (small)
        sim.step(300)
        runs.append((sim.positions, sim.velocities, sim.densities))
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_crowded_columns_sort_as_the_cpu(monkeypatch):
    """Columns of more particles than the one-kernel sort lists (16) are placed by a search of all the
    particles' bins: in the CPU's order, the same bits as the general sort."""
    scene = small_dam_break(precision="float64")
    h = scene.smoothing_radius
    rng = np.random.default_rng(5)
    block, _ = scene.initial_state()
    crowd = np.array([0.2, 0.15, 0.1]) + rng.uniform(-0.6 * h, 0.6 * h, (400, 3))
    x = np.concatenate([block, crowd])
    v = rng.normal(0.0, 0.05, x.shape)
    edge = h * _core.CELL_OVERSIZE  # the grid's columns: a quarter cell along x, a cell along y and z
    columns = np.floor((x - np.array(scene.box_min)) / (edge / np.array([4, 1, 1]))).astype(int)
    assert np.unique(columns, axis=0, return_counts=True)[1].max() > 2 * 16  # many more than a list holds
    cpu = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    runs = []
    for sort in ["lists", "scan"]:
        monkeypatch.setenv("SPHCORE_SORT", sort)
        sim = sphcore.Solver(scene, backend="cuda", positions=x, velocities=v)
        assert_ran_on_cuda(sim, sort=sort)
        sim.step(3)
        runs.append([sim.positions])
        sim.step(17)
        runs[-1] += [sim.positions, sim.velocities, sim.densities]
    cpu.step(3)
    np.testing.assert_allclose(runs[0][0], cpu.positions, rtol=0, atol=1e-12)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("threads", LAYOUTS)
@pytest.mark.parametrize("surface_tension", [False, True])
def test_more_candidates_than_the_neighbour_masks_hold(monkeypatch, threads, surface_tension):
    """Crowded particles (~200 neighbours each, more candidates) overfill the density kernel's
    neighbour masks (160 candidates a particle), past which the later pair kernels evaluate the
    candidates unrecorded. The sums must still run in the CPU's order: the forces (with surface
    tension, its normals and cohesion too) and the foam potentials, which walk all candidates."""
    set_layout(monkeypatch, threads)
    effects = ("gravity", "viscosity", "artificial_viscosity", "xsph", "foam")
    scene = sphcore.load_scene("seed_cube").replace(
        precision="float64", effects=effects + (("surface_tension",) if surface_tension else ()),
        artificial_viscosity=0.05, xsph=0.2, **({"surface_tension": 0.5} if surface_tension else {}))
    h = scene.smoothing_radius
    rng = np.random.default_rng(11)
    centre = (np.array(scene.box_min) + np.array(scene.box_max)) / 2
    x = centre + rng.uniform(-1.5 * h, 1.5 * h, (2000, 3))
    v = rng.normal(0.0, 0.1, x.shape)
    cpu, gpu = cuda_pair(scene, positions=x, velocities=v)
    d = x[:, None, :] - x[None, :, :]
    neighbours = (np.einsum("ijk,ijk->ij", d, d) < h * h).sum(axis=1)
    assert np.median(neighbours) > 160  # so more candidates still than the masks hold
    np.testing.assert_allclose(gpu.densities, cpu.densities, rtol=1e-13)
    cpu.step(3)
    gpu.step(3)
    np.testing.assert_allclose(gpu.positions, cpu.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(gpu.velocities, cpu.velocities, rtol=0, atol=1e-9)
    for k, want in cpu.foam_potentials().items():
        np.testing.assert_allclose(gpu.foam_potentials()[k], want, rtol=1e-12, atol=1e-15, err_msg=k)


@pytest.mark.parametrize("precision, tol", [("float32", 1e-5), ("float64", 1e-9)])
@pytest.mark.parametrize("walls", ["seed", "analytic", "particles"])
def test_dfsph_matches_cpu(precision, tol, walls):
    # the solves' loops run on the device (conditional graph nodes); their fixed-point error sums
    # make them stop after the same iteration as the CPU's, step by step
    scene = sphcore.load_scene("seed_cube").replace(precision=precision, pressure_solver="dfsph", wall_boundary=walls)
    cpu, gpu = cuda_pair(scene)
    for _ in range(5):
        cpu.step(20)
        gpu.step(20)
        assert gpu.pressure_solve_stats == cpu.pressure_solve_stats
    assert cpu.pressure_solve_stats["density_iterations_total"] >= 200
    assert np.abs(gpu.positions - cpu.positions).max() < tol
    assert np.abs(gpu.velocities - cpu.velocities).max() < 1e3 * tol
    np.testing.assert_allclose(gpu.pressures, cpu.pressures, rtol=1e-3, atol=1e-3 * np.abs(cpu.pressures).max())


def test_dfsph_adaptive_steps_match_cpu_and_both_layouts_agree(monkeypatch):
    scene = sphcore.load_scene("dam_break").replace(precision="float64", pressure_solver="dfsph",
                                                    time_stepping="adaptive", time_step=0.004,
                                                    dfsph=dict(density_tolerance=5e-4))
    cpu = sphcore.Solver(scene, backend="cpu")
    cpu.advance(0.05)
    runs = []
    for threads in LAYOUTS:
        set_layout(monkeypatch, threads)
        gpu = sphcore.Solver(scene, backend="cuda")
        assert_ran_on_cuda(gpu, threads)
        gpu.advance(0.05)
        assert gpu.steps == cpu.steps and gpu.time == pytest.approx(cpu.time, abs=1e-12)
        assert gpu.pressure_solve_stats == cpu.pressure_solve_stats
        runs.append((gpu.positions, gpu.velocities, gpu.pressures))
    for run in runs[1:]:
        for a, b in zip(runs[0], run):
            np.testing.assert_array_equal(a, b)
    assert np.abs(runs[0][0] - cpu.positions).max() < 1e-9


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_water_look_takes_a_cuda_solvers_positions_on_the_gpu(ctx, precision):
    """draw_solver with the water look: the CUDA solver copies its positions into the renderer's
    vertex buffer (CUDA-OpenGL interop), and the frame is the one its uploaded positions give, bit
    for bit (float64: converted to float32 on the device, as NumPy rounds)."""
    from sphcore import render

    scene = sphcore.load_scene("seed_cube").replace(look="water", precision=precision)
    sim = sphcore.Solver(scene, backend="cuda")
    assert_ran_on_cuda(sim)
    sim.step(40)
    with render.Renderer(scene, size=(160, 120), context=ctx) as r:
        r.draw_solver(sim)
        on_device = r.read()
        assert r._device_positions  # no fallback
        r.render(sim.positions)
        np.testing.assert_array_equal(on_device, r.read())
        assert (on_device != r.render(np.zeros((0, 3)))).any()  # the water is in the frame
        # a larger state replaces the vertex buffer: the solver lets the old one go, takes the new
        r.render(np.tile(sim.positions, (3, 1)))
        r.draw_solver(sim)
        np.testing.assert_array_equal(r.read(), on_device)
        assert r._device_positions


# --- The tiled grid (params.hpp: starts only for occupied tiles, through a hash table) ---

def flume(precision, **kw):
    """A 30 m flume at h = 1 cm (3e7 cells, beyond a dense grid): a dam of 3,000 particles in its
    first corner and 8 near the far end (tests/test_grid.py's flume)."""
    spacing = 0.005
    far = [{"min": [29.95, 0.0025, 0.45], "count": [2, 2, 2], "spacing": spacing}]
    return sphcore.load_scene("dam_break").replace(
        name="flume", precision=precision, box_min=[0.0, 0.0, 0.0], box_max=[30.0, 1.0, 1.0],
        smoothing_radius=0.01, particle_mass=1000.0 * spacing**3, time_step=0.00025,
        block=[{"min": [0.0025, 0.0025, 0.0025], "count": [10, 20, 15], "spacing": spacing}] + far, **kw)


@pytest.mark.parametrize("threads", LAYOUTS)
@pytest.mark.parametrize("precision", ["float32", "float64"])
@pytest.mark.parametrize("extra", ["plain", "obstacle", "surface_tension", "dfsph"])
def test_a_flume_beyond_a_dense_grid_runs_as_the_cpu_to_the_bit(monkeypatch, threads, precision, extra):
    monkeypatch.delenv("SPHCORE_GRID", raising=False)
    monkeypatch.delenv("SPHCORE_SORT", raising=False)
    set_layout(monkeypatch, threads)
    kw = {"plain": {}, "obstacle": {"obstacles": [{"shape": "box", "min": [0.08, 0.0, 0.0], "max": [0.1, 0.05, 1.0]}]},
          "surface_tension": {"surface_tension": 0.5, "xsph": 0.2},
          "dfsph": {"pressure_solver": "dfsph"}}[extra]
    scene = flume(precision, **kw)
    assert _core.grid_layout(scene.box_min, scene.box_max, scene.smoothing_radius) == "tiled"
    cpu, gpu = cuda_pair(scene, threads=threads, sort="tiles")
    np.testing.assert_array_equal(gpu.densities, cpu.densities)
    for steps in (1, 99):
        cpu.step(steps)
        gpu.step(steps)
        np.testing.assert_array_equal(gpu.positions, cpu.positions)
        np.testing.assert_array_equal(gpu.velocities, cpu.velocities)
        np.testing.assert_array_equal(gpu.densities, cpu.densities)
    assert gpu.memory()["grid"] < 400 * gpu.n_particles  # not the box's 16 B a cell (480 MB)


@pytest.mark.parametrize("threads", ["auto", "1"])
@pytest.mark.parametrize("case", ["effects", "foam", "dfsph"])
def test_the_tiled_grid_gives_the_dense_grids_bits(monkeypatch, threads, case):
    # today's scenes forced into the tiled layout: the same order, so the same sums, on CUDA
    monkeypatch.delenv("SPHCORE_SORT", raising=False)
    if threads != "auto":
        set_layout(monkeypatch, threads)
    scene = {"effects": small_dam_break(("gravity", "viscosity", "artificial_viscosity", "xsph", "surface_tension"),
                                        artificial_viscosity=0.05, xsph=0.2, surface_tension=0.5),
             "foam": sphcore.load_scene("drop_in_pool"),
             "dfsph": small_dam_break(pressure_solver="dfsph")}[case]
    def on_cuda_in_its_layout(sim, grid):
        assert sim.step_layout.endswith("sort: radix, tiles") == (grid == "tiled"), sim.step_layout

    runs = runs_in_each_grid_layout(monkeypatch, scene, "cuda", 200, foam=case == "foam", check=on_cuda_in_its_layout)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def test_a_sort_setting_is_refused_with_a_tiled_grid(monkeypatch):
    monkeypatch.setenv("SPHCORE_SORT", "scan")
    with pytest.raises(ValueError, match="SPHCORE_SORT sets the sort of a dense grid; this scene's grid is tiled"):
        sphcore.Solver(flume("float32"), backend="cuda")
