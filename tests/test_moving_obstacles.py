"""Obstacles on prescribed paths (moving_obstacles.hpp; their motion: motion.hpp, sphcore/motion.py)
in whole runs: no particle ever enters a closed body moving at 5 m/s, a sliding plate drags the
fluid above it (the wall's velocity in the viscous term) and a still one does not, a piston
pushes a wave; the backends agree to the bit, a checkpoint resumes the motion where it was, and
what the solvers cannot yet do is refused."""

import numpy as np
import pytest
import trimesh
from scipy.special import erfc

import sphcore
from sphcore.errors import SceneError
from sphcore.geometry import inside
from helpers import cuda_pair

BACKENDS = ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)]
DAM = sphcore.load_scene("dam_break")


def tank(box_max, blocks, obstacles, **changes):
    return DAM.replace(box_max=box_max, block=blocks, effects=list(DAM.effects) + ["obstacles"], obstacles=obstacles,
                       **changes)


def ball_through_water(tmp_path, precision="float32"):
    """A closed icosphere mesh of radius 5 cm shot at 5 m/s (lift along x) through a resting block."""
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    ball.apply_translation([0.07, 0.1, 0.1])
    path = tmp_path / "ball.stl"
    ball.export(path)
    motion = dict(kind="lift", axis=[1.0, 0.0, 0.0], speed=5.0, start=0.0, distance=0.3)
    scene = tank([0.5, 0.2, 0.2], [dict(min=[0.15, 0.005, 0.005], count=[19, 19, 19], spacing=0.01)],
                 [dict(shape="mesh", mesh=str(path), motion=motion)], precision=precision, gravity=[0.0, 0.0, 0.0],
                 time_stepping="adaptive")
    return scene, ball


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_particle_enters_a_closed_body_moving_at_5_m_s(tmp_path, backend):
    scene, ball = ball_through_water(tmp_path)
    motion = scene.obstacles[0].motion
    sim = sphcore.Solver(scene, backend=backend)
    swept = 0
    while sim.time < 0.07:
        sim.step(4)
        _, d, _, _ = motion.pose(np.array(sim.time))
        x = sim.positions.astype(np.float64) - d  # in the ball's frame (a translation)
        assert not inside(x, ball.vertices, ball.faces).any(), f"t = {sim.time:.4f} s"
        swept = max(swept, int((np.linalg.norm(x - [0.07, 0.1, 0.1], axis=1) < 0.05 + 0.02).sum()))
    _, d, _, _ = motion.pose(np.array(sim.time))
    assert d[0] > 0.25 and swept > 300 and sim.stats()["finite"]  # the ball went through the water


def sliding_plate(speed):
    """A layer of water 8 cm deep in the middle of a 1.2 m channel whose floor is a plate that
    slides along x at `speed` (after a 0.05 s ramp): only the plate's drag moves the water along x."""
    plate = dict(shape="box", min=[0.0, 0.0, 0.0], max=[1.2, 0.02, 0.1])
    if speed:
        plate["motion"] = dict(kind="lift", axis=[1.0, 0.0, 0.0], speed=speed, ramp=0.05)
    return tank([1.2, 0.2, 0.1], [dict(min=[0.4, 0.03, 0.005], count=[40, 8, 10], spacing=0.01)], [plate],
                time_stepping="adaptive")


def stokes_layer(y, t, depth, nu, speed, ramp, terms=20, samples=400):
    """Stokes' first problem in a layer: the velocity along x at heights y above a plate whose speed
    rises from 0 to `speed` over `ramp` (half a cosine: motion.py's ramp), under a depth of fluid
    with a free (stress-free) top, at time t. For a plate stepped to speed 1 the solution is the
    images' sum u = sum_n (-1)^n [erfc((2 n H + y) / (2 sqrt(nu t))) + erfc((2 (n + 1) H - y) / (2 sqrt(nu t)))];
    the ramp by Duhamel's integral over the plate's acceleration."""
    def stepped(y, t):
        width = 2.0 * np.sqrt(nu * np.maximum(t, 1e-12))
        return sum((-1) ** n * (erfc((2 * n * depth + y) / width) + erfc((2 * (n + 1) * depth - y) / width))
                   for n in range(terms))
    tau = np.linspace(0.0, min(t, ramp), samples)
    acceleration = speed * 0.5 * np.pi / ramp * np.sin(np.pi * tau / ramp)
    return np.trapezoid(acceleration[:, None] * stepped(y[None, :], t - tau[:, None]), tau, axis=0)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_sliding_plate_drags_the_water_as_stokes_first_problem_says(backend):
    """The no-slip wall's velocity in the viscous term (Akinci et al. 2012, with v_b): the water over
    a plate sliding at 0.5 m/s follows Stokes' first problem (nu = viscosity / rest_density), within
    a tenth of the plate's speed in every 1.5 cm band up to 6 cm above it; over a still plate
    nothing moves along x."""
    speed, plate_top, depth = 0.5, 0.02, 0.085  # the water's surface at rest: 0.105 m
    bands = np.array([0.02, 0.035, 0.05, 0.065, 0.08])
    centres = 0.5 * (bands[1:] + bands[:-1]) - plate_top
    for moving in (True, False):
        sim = sphcore.Solver(sliding_plate(speed if moving else 0.0), backend=backend)
        for t in (0.2, 0.3):
            sim.advance(t - sim.time)
            x, v = sim.positions.astype(np.float64), sim.velocities.astype(np.float64)
            u = np.array([v[(x[:, 1] > a) & (x[:, 1] < b), 0].mean() for a, b in zip(bands[:-1], bands[1:])])
            if moving:
                want = stokes_layer(centres, t, depth, DAM.viscosity / DAM.rest_density, speed, 0.05)
                assert np.abs(u - want).max() < 0.1 * speed, (t, u.round(3), want.round(3))
                assert np.all(np.diff(u) < 0)
            else:
                assert np.abs(u).max() < 0.01, (t, u.round(4))
        assert sim.stats()["finite"]


def piston_tank(precision="float32", **motion):
    piston = dict(shape="box", min=[0.0, 0.0, 0.0], max=[0.04, 0.3, 0.1],
                  motion=dict(dict(kind="sinusoid", axis=[1.0, 0.0, 0.0], amplitude=0.03, period=0.6, ramp=0.3), **motion))
    return tank([0.8, 0.3, 0.1], [dict(min=[0.045, 0.005, 0.005], count=[75, 15, 10], spacing=0.01)], [piston],
                precision=precision, time_stepping="adaptive")


def test_a_piston_pushes_a_wave_down_the_tank():
    """As the piston strokes forward the water at its face rises above the level far down the
    tank; it never holds a particle."""
    scene = piston_tank()
    motion = scene.obstacles[0].motion
    sim = sphcore.Solver(scene, backend="cpu")
    sim.advance(0.35)  # settle a little while the ramp starts
    rise = []
    while sim.time < 0.8:
        sim.advance(0.025)
        x = sim.positions.astype(np.float64)
        _, d, v, _ = motion.pose(np.array(sim.time))
        assert not np.all((x > np.array([0.0, 0.0, 0.0]) + d + 1e-6) & (x < np.array([0.04, 0.3, 0.1]) + d - 1e-6), axis=1).any()
        face = x[(x[:, 0] > 0.04 + d[0]) & (x[:, 0] < 0.1 + d[0])]
        far = x[(x[:, 0] > 0.6)]
        rise.append((v[0], face[:, 1].max() - np.percentile(far[:, 1], 99)))
    forward = [r for speed, r in rise if speed > 0.1]
    backward = [r for speed, r in rise if speed < -0.1]
    assert forward and backward and np.mean(forward) > np.mean(backward) + 0.005, rise


@pytest.mark.cuda
def test_cuda_matches_cpu_with_moving_obstacles(tmp_path):
    """A rotating mesh paddle and a piston (float64, fixed step): the same bits on both backends."""
    paddle = trimesh.creation.box(extents=[0.02, 0.12, 0.06])
    paddle.apply_translation([0.5, 0.12, 0.05])
    path = tmp_path / "paddle.stl"
    paddle.export(path)
    scene = piston_tank("float64", ramp=0.0).replace(time_stepping="fixed", time_step=0.0002)
    stirrer = dict(shape="mesh", mesh=str(path),
                   motion=dict(kind="rotation", axis=[0.0, 0.0, 1.0], pivot=[0.5, 0.12, 0.05], rate=360.0))
    scene = scene.replace(obstacles=list(scene.obstacles) + [stirrer],
                          block=[dict(min=[0.045, 0.005, 0.005], count=[30, 15, 10], spacing=0.01)])
    cpu, gpu = cuda_pair(scene)
    for _ in range(3):
        cpu.step(100)
        gpu.step(100)
        np.testing.assert_array_equal(gpu.positions, cpu.positions)
        np.testing.assert_array_equal(gpu.velocities, cpu.velocities)
    assert cpu.time == gpu.time


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_checkpoint_resumes_the_motion_where_it_was(tmp_path, backend):
    scene = piston_tank("float64", ramp=0.0)
    whole = sphcore.Solver(scene, backend=backend)
    whole.step(300)
    half = sphcore.Solver(scene, backend=backend)
    half.step(150)
    half.save(tmp_path / "half.npz")
    resumed = sphcore.Solver.load(tmp_path / "half.npz", backend=backend)
    resumed.step(150)
    assert resumed.time == whole.time
    np.testing.assert_array_equal(resumed.positions, whole.positions)


def test_moving_obstacles_with_dfsph_are_refused():
    with pytest.raises(SceneError, match=r"obstacle\[0\] moves.*wcsph"):
        piston_tank().replace(pressure_solver="dfsph")
