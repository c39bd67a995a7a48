"""Surface tension (Akinci et al. 2013; effects.hpp), as physics: a cube of fluid in zero gravity
pulls itself round and stays round at liquid density; without the effect the same cube, whose
pressure cannot pull (clamp_negative_pressure), spreads out like a gas. On both backends."""

import functools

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


@functools.lru_cache(maxsize=None)
def relaxed_droplet(spacings: float, gamma: float, seed: int):
    """validation.relaxed_droplet on the CPU, once for each droplet (mode2_oscillation only reads it)."""
    return V.relaxed_droplet(spacings, gamma, backend="cpu", seed=seed)


def mode2(spacings: float, gamma: float, push: float = 0.1, seed: int = 1) -> dict:
    """A zero-gravity droplet's mode-2 oscillation (validation.relaxed_droplet with jitter `seed`,
    mode2_oscillation: the CPU, float32, 1.2 s) with its volume radius."""
    drop, radius = relaxed_droplet(spacings, gamma, seed)
    out = V.mode2_oscillation(drop, radius, push=push)
    return {**out, "radius": radius}


def test_a_droplet_oscillates_as_rayleigh_says_with_radius_and_strength():
    # Rayleigh's mode 2, omega^2 = 8 sigma / (rho R^3): at one gamma, omega^2 R^3 is the same for
    # two radii; at twice the gamma, omega^2 doubles (sigma is linear in gamma). Within 15%.
    # A droplet of a few particles across is noisy: one jittered start's omega is a draw whose spread
    # is of the order of the 15% itself, and a droplet may drift too much to cross its mean 4 times
    # (NaN). So the median over five starts of omega^2 R^3, which spreads about half as much (the
    # median of five draws: sqrt(pi / 10) of one draw's spread).
    def omega2_r3(spacings: float, gamma: float) -> float:
        runs = [mode2(spacings, gamma, seed=seed) for seed in range(1, 6)]
        measured = [r["omega"] ** 2 * r["radius"] ** 3 for r in runs if np.isfinite(r["omega"])]
        assert len(measured) >= 4, f"R = {spacings} spacings, gamma {gamma}: {5 - len(measured)} of 5 did not oscillate"
        return float(np.median(measured))
    small, large, strong = omega2_r3(4.5, 1.0), omega2_r3(6.0, 1.0), omega2_r3(4.5, 2.0)
    assert small == pytest.approx(large, rel=0.15)
    assert strong == pytest.approx(2 * small, rel=0.15)


def test_a_droplets_frequency_is_rayleighs_for_the_sigma_of_its_surface_energy():
    # Issue 6's check at h = 2 spacings, R = 6 spacings (3 h, 904 particles), gamma = 1: sigma is the
    # model's surface energy per unit area, from the droplet's own energy balance (kinetic energy
    # traded for area), not from its frequency; Rayleigh's omega = sqrt(8 sigma / (rho R^3)) for it
    # is within 15% of the measured one. A push of 0.2 (about 20% deformation) gives the energy fit
    # ~1.2% of area to work with (0.3% at 0.1). The study: bench/NOTES.md, "Surface tension: what its
    # gamma is in N/m".
    drop = mode2(6.0, 1.0, push=0.2)
    assert np.isfinite(drop["omega"]), "no oscillation: fewer than 4 zero crossings"
    rayleigh = np.sqrt(8 * drop["sigma_energy"] / (1000.0 * drop["radius"] ** 3))
    assert drop["omega"] == pytest.approx(rayleigh, rel=0.15), (drop["omega"], drop["sigma_energy"], rayleigh)
