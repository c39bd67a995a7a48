"""Obstacles (Akinci et al. 2012 boundary particles; effects.hpp, sphcore/obstacles.py): the surface
sampling, Psi_b against brute force, whole steps against the float64 reference, and the physics:
no fluid particle ever enters an obstacle, a dam break flows around a box; CPU and CUDA agree."""

import numpy as np
import pytest

import sphcore
import sph_reference as ref
from sphcore import _core
from sphcore.obstacles import Obstacle, boundary_particles
from sphcore.scene import scene_from_toml
from helpers import DTYPE, TOL_X, assert_plate_holds_the_dam, base_scene, cuda_pair, initial_state, run_reference

BACKENDS = ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)]


def test_a_box_surface_is_sampled_on_its_faces_once():
    box = Obstacle("box", min=(0.1, 0.2, 0.3), max=(0.25, 0.3, 0.38))
    x = box.surface_points(0.01)
    lo, hi = np.array(box.min), np.array(box.max)
    on_face = np.isclose(x, lo, atol=1e-12) | np.isclose(x, hi, atol=1e-12)
    assert np.all(on_face.any(axis=1)) and np.all((x >= lo - 1e-12) & (x <= hi + 1e-12))
    assert len(np.unique(np.round(x, 9), axis=0)) == len(x)  # edges and corners once
    # 16 x 11 x 9 grid points, minus the 14 x 9 x 7 inside
    assert len(x) == 16 * 11 * 9 - 14 * 9 * 7


def test_a_sphere_surface_is_sampled_evenly():
    ball = Obstacle("sphere", centre=(0.5, 0.5, 0.5), radius=0.1)
    x = ball.surface_points(0.01)
    np.testing.assert_allclose(np.linalg.norm(x - 0.5, axis=1), 0.1, rtol=1e-12)
    assert len(x) == round(4 * np.pi * 0.1**2 / 0.01**2)
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(x))
    nearest = d.min(axis=1)
    assert 0.7 * 0.01 < nearest.min() and nearest.max() < 1.3 * 0.01  # no clumps, no holes


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_boundary_psi_against_brute_force(precision):
    scene = obstacle_scene(precision)
    cfg = sphcore.solver._config(scene)
    x, psi = _core.probe_boundary(cfg, precision)
    # the same particles, sorted; Psi_b = rho0 / sum_k W(x_b - x_k) in float64 here
    assert len(x) == len(cfg.boundary_particles)
    want = ref.boundary_psi(np.asarray(x, dtype=np.float64), ref.Params.of(scene))
    np.testing.assert_allclose(psi, want, rtol=1e-12 if precision == "float64" else 1e-6)
    # a face's particles weigh about rho0 times their area's share of h: far from the cube's 1000 x 1e-6
    assert 0 < psi.min() and psi.max() < 1e-2


def obstacle_scene(precision="float64", **changes):
    """The reference test's 294-particle box with a small box obstacle standing in its middle
    (the lattice's particles there taken out), viscosity on."""
    s = base_scene(precision)
    box = Obstacle("box", min=(0.026, 0.0, 0.021), max=(0.038, 0.02, 0.033))
    blocks = [dict(min=[0.002, 0.025, 0.002], count=[7, 4, 6], spacing=0.01),
              dict(min=[0.002, 0.002, 0.002], count=[2, 2, 6], spacing=0.01),
              dict(min=[0.045, 0.002, 0.002], count=[2, 2, 6], spacing=0.01)]
    return s.replace(effects=["gravity", "viscosity", "obstacles"], obstacles=[box], block=blocks, **changes)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_steps_with_obstacles_against_the_float64_reference(precision):
    scene = obstacle_scene(precision)
    x0, v0 = initial_state(scene, seed=3)
    dt = DTYPE[precision]
    x0, v0 = x0.astype(dt).astype(np.float64), v0.astype(dt).astype(np.float64)
    sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    box = scene.obstacles[0]
    P = ref.Params.of(scene).with_boundary(sphcore.solver._config(scene).boundary_particles, [(box.min, box.max)])
    np.testing.assert_allclose(sim.densities, ref.densities(x0, P), rtol=1e-12 if precision == "float64" else 2e-6)
    sim.step(8)
    x_ref, *_ = run_reference(x0, v0, P, 8)
    err = np.abs(sim.positions.astype(np.float64) - x_ref).max() / max(scene.box_max)
    assert err < TOL_X[precision], f"max |dx| / L = {err:.3g}"
    # the boundary particles are in play: without them the reference moves far more than the error
    x_free, *_ = run_reference(x0, v0, ref.Params.of(scene), 8)
    assert np.abs(x_free - x_ref).max() / max(scene.box_max) > 5 * max(err, TOL_X["float64"])


def dam_break_onto_a_box(precision="float32"):
    """A 0.2 x 0.3 x 0.2 m column (spacing 0.01) collapsing onto a box on the floor of a 0.8 m tank."""
    return sphcore.load_scene("seed_cube").replace(
        precision=precision, effects=["gravity", "viscosity", "obstacles"],
        box_min=[0.0, 0.0, 0.0], box_max=[0.8, 0.4, 0.2],
        block=[dict(min=[0.005, 0.005, 0.005], count=[20, 30, 20], spacing=0.01)],
        obstacles=[dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.48, 0.08, 0.14])])


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_fluid_particle_ever_enters_an_obstacle_and_the_flow_goes_around(backend):
    scene = dam_break_onto_a_box()
    box = scene.obstacles[0]
    sim = sphcore.Solver(scene, backend=backend)
    beyond = 0
    for _ in range(30):
        sim.step(50)
        x = sim.positions
        inside = box.contains(x)
        assert not inside.any(), f"step {sim.steps}: {inside.sum()} particles inside the box"
        beyond = max(beyond, int((x[:, 0] > box.max[0]).sum()))
    assert sim.stats()["finite"]
    # the front reached the box (at x = 0.4) and water went past it, over and beside it
    assert beyond > 500
    # the fluid beside the box is not starved of density by it: the boundary particles count
    x, rho = sim.positions, sim.densities
    near = (np.abs(x[:, 0] - 0.39) < 0.01) & (x[:, 1] < 0.05) & (np.abs(x[:, 2] - 0.1) < 0.03)
    if near.any():
        assert rho[near].mean() > 0.9 * scene.rest_density


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("thickness", [0.004, 0.001])
def test_a_plate_thinner_than_h_holds_water_on_one_side(backend, thickness):
    """A wall across the tank a fifth and a twentieth of h thick, water breaking against it: no
    particle ever gets to its far side (the boundary particles on its two faces are within each
    other's support, and every particle that would cross is put back on the near face)."""
    scene = sphcore.load_scene("dam_break").replace(
        box_max=[0.5, 0.4, 0.1], block=[dict(min=[0.005, 0.005, 0.005], count=[20, 30, 10], spacing=0.01)],
        effects=list(sphcore.load_scene("dam_break").effects) + ["obstacles"],
        obstacles=[dict(shape="box", min=[0.25, 0.0, 0.0], max=[0.25 + thickness, 0.4, 0.1])])
    assert thickness < scene.smoothing_radius / 4
    sim = sphcore.Solver(scene, backend=backend)
    assert_plate_holds_the_dam(sim, 0.25)


@pytest.mark.cuda
@pytest.mark.parametrize("threads", ["auto", "32"])
def test_cuda_matches_cpu_with_obstacles(monkeypatch, threads):
    # auto: 12,000 particles, a thread a partial sum; 32: the density and force kernels a warp a particle
    if threads != "auto":
        monkeypatch.setenv("SPHCORE_THREADS_PER_PARTICLE", threads)
    scene = dam_break_onto_a_box()
    cpu, gpu = cuda_pair(scene, threads="sum_lanes" if threads == "auto" else threads)
    cpu.step(100)
    gpu.step(100)
    assert np.abs(gpu.positions - cpu.positions).max() < 1e-5


def test_obstacle_scenes_round_trip_and_bad_obstacles_are_refused():
    s = dam_break_onto_a_box()
    assert scene_from_toml(s.to_toml()) == s
    sphere = dict(shape="sphere", centre=[0.6, 0.2, 0.1], radius=0.05)
    assert scene_from_toml(s.replace(obstacles=[sphere]).to_toml()).obstacles[0].radius == 0.05
    cases = [
        (dict(shape="cone"), "must be one of box, sphere"),
        (dict(shape="box", min=[0.4, 0.0, 0.06]), "lacks the field 'max'"),
        (dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.3, 0.1, 0.1]), "must exceed min"),
        (dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.9, 0.1, 0.1]), "outside the box"),
        (dict(shape="sphere", centre=[0.6, 0.2, 0.1], radius=0.09), "at least smoothing_radius"),
        (dict(shape="sphere", centre=[0.6, 0.2, 0.1], radius=0.05, min=[0, 0, 0]), "unknown field 'obstacle\\[0\\].min'"),
        (dict(shape="box", min=[0.0, 0.0, 0.0], max=[0.1, 0.1, 0.1]), "fluid particles start inside obstacle\\[0\\]"),
    ]
    for obstacle, match in cases:
        with pytest.raises(sphcore.SceneError, match=match):
            s.replace(obstacles=[obstacle])
    with pytest.raises(sphcore.SceneError, match="belongs to the effect 'obstacles'"):
        s.replace(effects=["gravity", "viscosity"])


def test_boundary_particles_of_no_obstacles():
    assert boundary_particles((), 0.01)[0].shape == (0, 3)


@pytest.mark.parametrize("backend", BACKENDS)
def test_water_poured_onto_a_sphere_flows_off_it_and_never_enters(backend):
    scene = sphcore.load_scene("seed_cube").replace(
        effects=["gravity", "viscosity", "obstacles"], box_min=[0.0, 0.0, 0.0], box_max=[0.3, 0.4, 0.3],
        block=[dict(min=[0.105, 0.25, 0.105], count=[10, 8, 10], spacing=0.01)],
        obstacles=[dict(shape="sphere", centre=[0.15, 0.12, 0.15], radius=0.06)])
    ball = scene.obstacles[0]
    sim = sphcore.Solver(scene, backend=backend)
    lowest = []
    for _ in range(24):
        sim.step(50)
        x = sim.positions
        assert not ball.contains(x).any(), f"step {sim.steps}: {ball.contains(x).sum()} particles inside the sphere"
        lowest.append(float(x[:, 1].min()))
    # the water ran off the ball to the floor below its equator
    assert min(lowest) < 0.12 - 0.06 and sim.stats()["finite"]
