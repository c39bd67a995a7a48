"""Momentum. Pressure and viscosity forces, divided by rho_i, are antisymmetric in (i, j):
  m a_i^p = -sum_j m^2 (p_i + p_j) / (2 rho_i rho_j) grad W(r_ij),   grad W(r_ji) = -grad W(r_ij)
  m a_i^v =  sum_j mu m^2 (v_j - v_i) / (rho_i rho_j) lap W(r_ij)
so without walls the total momentum P = m sum_i v_i changes only by gravity: P(t) = P(0) + M g t,
and (symplectic Euler: x_{n+1} = x_n + v_{n+1} dt) the centre of mass moves as X(0) + P t / M.

Normalisation: |P(t) - P(0) - M g t| / |P(0)|, with P(0) made large on purpose (a bulk drift of
0.37 m/s under random velocities of 0.2 m/s), so |P(0)| is of the order of m sum |v_i|."""

import numpy as np
import pytest

import sphcore

DRIFT = np.array([0.3, -0.2, 0.1])


def scene(precision, gravity=(0.0, 0.0, 0.0)):
    # an 8 x 8 x 8 block (512 particles) in a large box; walls off, so the box only sets the grid
    return sphcore.load_scene("seed_cube").replace(
        precision=precision, gravity=list(gravity), walls=False,
        box_min=[-0.3, -0.3, -0.3], box_max=[0.3, 0.3, 0.3],
        block=[dict(min=[-0.04, -0.04, -0.04], count=[8, 8, 8], spacing=0.01)])


def start(s, seed=1):
    rng = np.random.default_rng(seed)
    x, _ = s.initial_state()
    x = x + rng.uniform(-0.001, 0.001, x.shape)
    v = DRIFT + rng.normal(0.0, 0.2, x.shape)
    return x, v


def momentum(sim, m):
    return m * sim.velocities.astype(np.float64).sum(axis=0)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_momentum_conserved_without_gravity_and_walls(precision):
    s = scene(precision)
    x, v = start(s)
    sim = sphcore.Solver(s, backend="cpu", positions=x, velocities=v)
    m, n = s.particle_mass, sim.n_particles
    P0 = momentum(sim, m)
    X0 = sim.positions.astype(np.float64).mean(axis=0)
    assert np.linalg.norm(P0) > 0.5 * m * np.linalg.norm(sim.velocities.astype(np.float64), axis=1).sum()
    worst = 0.0
    speed_change = 0.0
    v_first = sim.velocities.astype(np.float64)
    for _ in range(20):
        sim.step(10)
        worst = max(worst, np.linalg.norm(momentum(sim, m) - P0) / np.linalg.norm(P0))
    speed_change = np.abs(sim.velocities.astype(np.float64) - v_first).max()
    assert sim.steps == 200
    assert worst < 1e-5, f"relative momentum change {worst:.3g}"
    # the forces are not trivially zero: individual velocities changed a lot
    assert speed_change > 0.1
    # centre of mass: X(t) = X(0) + P t / M, relative to the distance travelled
    X = sim.positions.astype(np.float64).mean(axis=0)
    travel = P0 / (m * n) * sim.time
    assert np.linalg.norm(X - X0 - travel) / np.linalg.norm(travel) < 1e-5


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_momentum_changes_only_by_gravity(precision):
    g = np.array([0.0, -9.81, 0.0])
    s = scene(precision, gravity=g)
    x, v = start(s, seed=2)
    sim = sphcore.Solver(s, backend="cpu", positions=x, velocities=v)
    m, n = s.particle_mass, sim.n_particles
    P0 = momentum(sim, m)
    sim.step(200)
    expected = P0 + m * n * g * sim.time
    err = np.linalg.norm(momentum(sim, m) - expected) / np.linalg.norm(P0)
    assert err < 1e-5, f"relative momentum error {err:.3g}"
    # gravity's share is not small against the tolerance
    assert np.linalg.norm(m * n * g * sim.time) / np.linalg.norm(P0) > 0.1
