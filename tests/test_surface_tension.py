"""Surface tension (Akinci et al. 2013; effects.hpp), as physics: a cube of fluid in zero gravity
pulls itself round and stays round at liquid density; without the effect the same cube, whose
pressure cannot pull (clamp_negative_pressure), spreads out like a gas. On both backends."""

import numpy as np
import pytest

import sphcore
from sphcore import validation as V

BACKENDS = ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)]


def free_cube(surface_tension: float, precision: str = "float32"):
    """8^3 particles at the seed's spacing in a box far larger than the blob, no gravity."""
    effects = ["viscosity"] + (["surface_tension"] if surface_tension else [])
    return sphcore.load_scene("seed_cube").replace(
        gravity=[0.0, 0.0, 0.0], effects=effects, surface_tension=surface_tension, clamp_negative_pressure=True,
        blocks=[dict(min=[0.115] * 3, count=[8, 8, 8], spacing=0.01)], box_min=[0.0] * 3, box_max=[0.3] * 3,
        time_step=4e-4, precision=precision)


def outer_spread(x: np.ndarray) -> float:
    """Spread of the outer 40% of the particles' distances from the centre, relative to their mean:
    0 for a sphere, 0.097 for this cube's lattice."""
    r = np.linalg.norm(x - x.mean(axis=0), axis=1)
    outer = r[r >= np.quantile(r, 0.6)]
    return float(outer.std() / outer.mean())


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_cube_in_zero_gravity_pulls_itself_round_and_stays_round(backend):
    scene = free_cube(1.0)
    sim = sphcore.Solver(scene, backend=backend)
    assert outer_spread(sim.positions) == pytest.approx(0.097, abs=0.001)
    volume = scene.n_particles * scene.particle_mass / scene.rest_density
    sphere_radius = (3 * volume / (4 * np.pi)) ** (1 / 3)
    spreads = []
    for _ in range(12):
        sim.step(250)
        x = sim.positions
        spreads.append(outer_spread(x))
        r = np.linalg.norm(x - x.mean(axis=0), axis=1)
        assert r.max() < 1.2 * sphere_radius  # one blob: nothing flies off
    # round within 1% after 1,500 steps (0.6 s), and it stays so
    assert max(spreads[5:]) < 0.01, np.round(spreads, 4)
    # at liquid density: the surface's pull holds the blob together against its pressure
    assert abs(sim.densities.mean() / scene.rest_density - 1) < 0.02
    np.testing.assert_allclose(sim.positions.mean(axis=0), 0.15, atol=1e-4)  # momentum: no drift


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_surface_tension_the_same_cube_spreads_out(backend):
    sim = sphcore.Solver(free_cube(0.0), backend=backend)
    sim.step(2000)
    # nothing pulls the surface in: the blob expands until no particle is compressed
    assert sim.densities.mean() < 0.7 * 1000.0
    assert outer_spread(sim.positions) > 0.05  # and keeps the cube's corners


def mode2_frequency(spacings: float, gamma: float, backend: str = "cpu") -> tuple[float, float]:
    """(omega in rad/s, volume radius in m) of a zero-gravity droplet's mode-2 oscillation (bench/droplet.py's set-up,
    shortened): a ball of `spacings` lattice spacings, jittered, relaxed at viscosity 1, set going
    at about 10% deformation, run at viscosity 0.3."""
    spacing, radius = 0.01, spacings * 0.01
    g = np.arange(-radius, radius + 1e-9, spacing)
    x = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x = x[np.linalg.norm(x, axis=1) <= radius]
    side = 4 * radius + 0.2
    x = x + side / 2 + np.random.default_rng(1).uniform(-0.25 * spacing, 0.25 * spacing, x.shape)

    def scene(viscosity):
        return free_cube(gamma).replace(viscosity=viscosity, box_max=[side] * 3,
                                        blocks=[dict(min=[0.05] * 3, count=[2, 2, 2], spacing=spacing)])

    sim = sphcore.Solver(scene(1.0), backend=backend, positions=x, velocities=np.zeros_like(x))
    sim.advance(0.6)
    r = (len(x) * spacing**3 * 3 / (4 * np.pi)) ** (1 / 3)
    d = sim.positions - sim.positions.mean(axis=0)
    push = 0.1 * np.sqrt(64.0 * gamma / (1000 * r**3))  # ~10% of the expected omega (bench/NOTES.md)
    run = sphcore.Solver(scene(0.3), backend=backend, positions=sim.positions,
                         velocities=push * np.stack([-d[:, 0] / 2, -d[:, 1] / 2, d[:, 2]], axis=1))
    t, q = [], []
    while run.time < 1.2 - 1e-9:
        run.advance(0.004)
        d = run.positions - run.positions.mean(axis=0)
        t.append(run.time)
        q.append((d[:, 2] ** 2).mean() - 0.5 * ((d[:, 0] ** 2).mean() + (d[:, 1] ** 2).mean()))
    q = np.array(q) - np.mean(q[len(q) // 2:])
    omega = V.oscillation_frequency(t, q, least=4)
    assert np.isfinite(omega), "no oscillation: fewer than 4 zero crossings"
    return omega, r


def test_a_droplet_oscillates_as_rayleigh_says_with_radius_and_strength():
    # Rayleigh's mode 2, omega^2 = 8 sigma / (rho R^3): at one gamma, omega^2 R^3 is the same for
    # two radii; at twice the gamma, omega^2 doubles (sigma is linear in gamma). Within 15%.
    # (The absolute sigma at this resolution, h = 2 spacings, is in bench/NOTES.md: ~7-9 N/m per
    # unit gamma; no independent static sigma could be measured to hold it against.)
    (w_small, r_small), (w_large, r_large) = mode2_frequency(4.5, 1.0), mode2_frequency(6.0, 1.0)
    assert w_small**2 * r_small**3 == pytest.approx(w_large**2 * r_large**3, rel=0.15)
    w_strong, _ = mode2_frequency(4.5, 2.0)
    assert w_strong**2 == pytest.approx(2 * w_small**2, rel=0.15)
