"""Solver.bodies(): each obstacle's pose and rates, and the force and torque the fluid exerts on it
(obstacle_loads.hpp). Checked by momentum: with no gravity and no walls the fluid's own pair forces
cancel (they are antisymmetric), so over a step the fluid's momentum changes by minus the bodies'
force times dt, and, with central forces only (no viscosity), its angular momentum by minus their
torque times dt: both to float64 rounding. Both backends give the same bits."""

import numpy as np
import pytest
import trimesh

import sphcore
from helpers import cuda_pair

BACKENDS = ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)]
DAM = sphcore.load_scene("dam_break")


def jet(tmp_path, viscosity=True, moving=True):
    """A float64 block moving at 1 m/s toward a static box and (moving) a spinning mesh ball, no gravity,
    no walls, nothing touching yet: the bodies push on the block's front."""
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.04)
    ball.apply_translation([0.16, 0.06, 0.05])
    ball.export(tmp_path / "ball.stl")
    obstacles = [dict(shape="box", min=[0.12, 0.12, 0.0], max=[0.16, 0.2, 0.1])]
    if moving:
        obstacles.append(dict(shape="mesh", mesh=str(tmp_path / "ball.stl"),
                              motion=dict(kind="rotation", axis=[0.0, 0.0, 1.0], pivot=[0.16, 0.06, 0.05], rate=180.0)))
    effects = ["gravity", "obstacles"] + (["viscosity"] if viscosity else [])
    return DAM.replace(precision="float64", viscosity=DAM.viscosity if viscosity else 0.0, box_max=[0.3, 0.2, 0.1], walls=False, gravity=[0.0, 0.0, 0.0],
                       effects=effects, obstacles=obstacles, time_step=0.0001,
                       block=[dict(min=[0.005, 0.002, 0.005], count=[12, 20, 10], spacing=0.01,
                                   velocity=[1.0, 0.0, 0.0])])


def momentum(sim):
    m = sim.scene.particle_mass
    x, v = sim.positions, sim.velocities
    return m * v.sum(axis=0), m * np.cross(x, v).sum(axis=0)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("viscosity", [True, False])
def test_the_bodies_force_and_torque_balance_the_fluids_momentum(tmp_path, backend, viscosity):
    sim = sphcore.Solver(jet(tmp_path, viscosity), backend=backend)
    dt = sim.scene.time_step
    for _ in range(3):
        p0, l0 = momentum(sim)
        sim.step(1)
        p1, l1 = momentum(sim)
        bodies = sim.bodies()
        force = sum(b["force"] for b in bodies)
        assert np.abs(force).max() > 1e-3, "the bodies must be pushing"
        np.testing.assert_allclose(p1 - p0, -dt * force, rtol=0, atol=1e-12 * np.abs(force).max() + 1e-15)
        if not viscosity:  # central pair forces: the torques balance too (about any point; here the origin)
            torque_origin = sum(b["torque"] + np.cross(b["torque_about"], b["force"]) for b in bodies)
            np.testing.assert_allclose(l1 - l0, -dt * torque_origin, rtol=0,
                                       atol=1e-12 * np.abs(torque_origin).max() + 1e-15)
        assert bodies[0]["force"][0] > 0  # the block pushes the box along its way


def test_the_bodies_poses_and_rates_are_their_motions():
    scene = DAM.replace(box_max=[0.3, 0.2, 0.1], effects=["gravity", "viscosity", "obstacles"],
                        block=[dict(min=[0.005, 0.005, 0.005], count=[5, 5, 5], spacing=0.01)],
                        obstacles=[dict(shape="box", min=[0.2, 0.0, 0.0], max=[0.22, 0.1, 0.1],
                                        motion=dict(kind="rotation", axis=[0.0, 0.0, 1.0], pivot=[0.21, 0.0, 0.05],
                                                    amplitude=20.0, period=0.5)),
                                   dict(shape="sphere", centre=[0.1, 0.15, 0.05], radius=0.02)])
    sim = sphcore.Solver(scene, backend="cpu")
    sim.step(137)
    moving, still = sim.bodies()
    R, d, v, w = scene.obstacles[0].motion.pose(np.array(sim.time))
    np.testing.assert_allclose(moving["rotation"], R, atol=1e-14)
    np.testing.assert_allclose(moving["translation"], d, atol=1e-14)
    np.testing.assert_allclose(moving["angular_velocity"], w, atol=1e-12)
    assert np.abs(w).max() > 0.1 and moving["shape"] == "box"
    np.testing.assert_array_equal(still["rotation"], np.eye(3))
    np.testing.assert_array_equal(still["torque_about"], [0.1, 0.15, 0.05])
    np.testing.assert_array_equal(still["force"], 0.0)  # no fluid near it


@pytest.mark.cuda
def test_cuda_loads_match_cpu(tmp_path):
    cpu, gpu = cuda_pair(jet(tmp_path))
    cpu.step(5)
    gpu.step(5)
    for a, b in zip(cpu.bodies(), gpu.bodies()):
        np.testing.assert_array_equal(a["force"], b["force"])
        np.testing.assert_array_equal(a["torque"], b["torque"])
