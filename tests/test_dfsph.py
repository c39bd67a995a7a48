"""DFSPH (pressure_solver = "dfsph", core dfsph.hpp) against the independent float64 reference
(tests/sph_reference.py: dfsph_step), and what it is for: a resting tank held at rest density.

The exact comparisons use density_tolerance = divergence_tolerance = 0, so that both run exactly
max_iterations iterations whatever their rounding; the convergence test then checks that the
core stops where the reference does."""

import dataclasses
import functools

import numpy as np
import pytest

import sphcore
import sph_reference as ref
from sphcore.obstacles import Obstacle
from helpers import DTYPE, TOL_V, TOL_X, base_scene, initial_state

FIXED = dict(density_tolerance=0.0, divergence_tolerance=0.0, max_iterations=4)


def dfsph_scene(precision="float64", dfsph=FIXED, **changes):
    """The reference test's box, with DFSPH: a 6 x 6 x 5 lattice (180 particles) at 0.9 of the rest
    spacing (densities 1.2 rho0 on average, up to 1.5 with the analytic walls' shares), 5 mm from the
    lower walls and 13-14 mm from the upper ones, all within h. (The reference test's 7 x 7 x 6
    lattice at 0.95 of it, 294 particles, overfills the box by a third: it can never reach rho0, and
    its start throws particles so fast against the walls' mirrored pressure that float32's rounding,
    grown by the flow over the steps compared, passes the positions' tolerance.)"""
    changes.setdefault("block", [dict(min=[0.005] * 3, count=[6, 6, 5], spacing=0.009)])
    return base_scene(precision, pressure_solver="dfsph", dfsph=dfsph, **changes)


def run_core(scene, x0, v0, n):
    sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    stats = []
    for _ in range(n):
        sim.step(1)
        stats.append(sim.pressure_solve_stats)
    return sim, stats


def run_reference(x, v, P, n):
    stats, kappa, kappa_v = [], None, None
    for _ in range(n):
        x, v, rho, p, s = ref.dfsph_step(x, v, P, kappa, kappa_v)
        kappa, kappa_v = s["kappa"], s["kappa_v"]
        stats.append(s)
    return x, v, rho, p, stats


def start(scene, precision, seed):
    x0, v0 = initial_state(scene, seed=seed)
    dt = DTYPE[precision]
    return x0.astype(dt).astype(np.float64), v0.astype(dt).astype(np.float64)


def errors(sim, x_ref, v_ref, scene):
    ex = np.abs(sim.positions.astype(np.float64) - x_ref).max() / max(scene.box_max)
    ev = np.abs(sim.velocities.astype(np.float64) - v_ref).max() / np.abs(v_ref).max()
    return ex, ev


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("walls", ["seed", "analytic"])
def test_steps_against_the_float64_reference(precision, walls):
    scene = dfsph_scene(precision, wall_boundary=walls)
    x0, v0 = start(scene, precision, seed=7)
    sim, stats = run_core(scene, x0, v0, 6)
    P = ref.Params.of(scene)
    x_ref, v_ref, _, p_ref, ref_stats = run_reference(x0, v0, P, 6)
    ex, ev = errors(sim, x_ref, v_ref, scene)
    assert ex < TOL_X[precision], f"max |dx| / L = {ex:.3g}"
    assert ev < TOL_V[precision], f"max |dv| / max |v| = {ev:.3g}"
    # the last step's pressures p = rho^2 sum k, against the reference's (with the seed's walls the
    # divergence solve has taken all compression out by then: no pressure is left to compare)
    scale = np.abs(p_ref).max()
    assert scale > 0 or walls == "seed"
    tol_p = 1e-9 if precision == "float64" else 2e-3
    assert np.abs(sim.pressures - p_ref).max() <= tol_p * scale
    # with zero tolerances a solve stops at max_iterations, or early where its error is exactly 0
    # (which float32's rounding may reach an iteration sooner or later than float64)
    if precision == "float64":
        for core, want in zip(stats, ref_stats):
            for solve in ("density", "divergence"):
                assert core[f"{solve}_iterations"] == want[f"{solve}_iterations"]
    assert stats[0]["divergence_iterations"] == 4 and stats[0]["density_iterations"] >= 2
    # the solves are in play: without their iterations (no pressure at all) the reference moves far more
    x_free, *_ = run_reference(x0, v0, dataclasses.replace(P, dfsph_max_iterations=0), 6)
    assert np.abs(x_free - x_ref).max() / max(scene.box_max) > 100 * max(ex, TOL_X["float64"])


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_steps_with_obstacles_and_xsph_against_the_float64_reference(precision):
    box = Obstacle("box", min=(0.026, 0.0, 0.021), max=(0.038, 0.02, 0.033))
    blocks = [dict(min=[0.002, 0.025, 0.002], count=[7, 4, 6], spacing=0.01),
              dict(min=[0.002, 0.002, 0.002], count=[2, 2, 6], spacing=0.01),
              dict(min=[0.045, 0.002, 0.002], count=[2, 2, 6], spacing=0.01)]
    scene = dfsph_scene(precision, effects=["gravity", "viscosity", "obstacles", "xsph"], xsph=0.2,
                        obstacles=[box], block=blocks, dfsph=dict(FIXED, divergence_free=False))
    x0, v0 = start(scene, precision, seed=3)
    sim, stats = run_core(scene, x0, v0, 5)
    P = ref.Params.of(scene).with_boundary(sphcore.solver._config(scene).boundary_particles, [(box.min, box.max)])
    x_ref, v_ref, *_ = run_reference(x0, v0, P, 5)
    ex, ev = errors(sim, x_ref, v_ref, scene)
    assert ex < TOL_X[precision], f"max |dx| / L = {ex:.3g}"
    assert ev < TOL_V[precision], f"max |dv| / max |v| = {ev:.3g}"
    assert stats[-1]["divergence_iterations"] == 0 and stats[-1]["divergence_error"] == 0
    # the boundary particles are in play: without them the reference moves far more than the error
    x_free, *_ = run_reference(x0, v0, ref.Params.of(scene), 5)
    assert np.abs(x_free - x_ref).max() / max(scene.box_max) > 5 * max(ex, TOL_X["float64"])


def test_the_solves_stop_where_the_reference_stops():
    # tolerances that stop both solves after a few iterations, well short of max_iterations
    settings = dict(density_tolerance=2e-3, divergence_tolerance=2e-3, max_iterations=100)
    scene = dfsph_scene("float64", dfsph=settings, wall_boundary="analytic")
    x0, v0 = start(scene, "float64", seed=9)
    sim, stats = run_core(scene, x0, v0, 6)
    *_, ref_stats = run_reference(x0, v0, ref.Params.of(scene), 6)
    for core, want in zip(stats, ref_stats):
        for solve in ("density", "divergence"):
            assert core[f"{solve}_iterations"] == want[f"{solve}_iterations"]
            assert abs(core[f"{solve}_error"] - want[f"{solve}_error"]) < 1e-9
        assert 2 <= core["density_iterations"] < 100 and core["density_error"] <= 2e-3
        assert 1 <= core["divergence_iterations"] < 100 and core["divergence_error"] <= 2e-3
    assert sim.pressure_solve_stats["density_iterations_total"] == sum(s["density_iterations"] for s in stats)
    assert sim.pressure_solve_stats["divergence_iterations_total"] == sum(s["divergence_iterations"] for s in stats)


def tank(pressure_solver, precision="float32", **changes):
    """A resting tank 24 particles deep (spacing 0.01 m, h = 0.02 m), analytic walls, no viscosity."""
    s = sphcore.load_scene("seed_cube").replace(
        precision=precision, pressure_solver=pressure_solver, wall_boundary="analytic", viscosity=0.0,
        effects=["gravity", "artificial_viscosity"], artificial_viscosity=0.05,
        box_min=[0.0, 0.0, 0.0], box_max=[0.08, 0.3, 0.08], time_step=0.002 if pressure_solver == "dfsph" else 0.0005,
        block=[dict(min=[0.005, 0.005, 0.005], count=[8, 24, 8], spacing=0.01)])
    return s.replace(**changes) if changes else s


@functools.lru_cache(maxsize=None)
def settled_tank(pressure_solver: str, seed: int = 0):
    """The tank after 0.5 s (CPU, float32) from its lattice (seed 0) or from the lattice moved by up
    to 1e-8 m (random `seed`): each particle's density error rho / rho0 - 1, and the positions."""
    scene = tank(pressure_solver)
    if seed:
        x0, v0 = scene.initial_state()
        x0 = x0 + np.random.default_rng(seed).uniform(-1e-8, 1e-8, x0.shape)
        sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    else:
        sim = sphcore.Solver(scene, backend="cpu")
    sim.advance(0.5)
    return sim.densities / scene.rest_density - 1, sim.positions


def test_dfsph_holds_a_tank_at_rest_density_where_wcsph_compresses_it():
    results = {}
    for solver in ("dfsph", "wcsph"):
        error, x = settled_tank(solver)
        interior = x[:, 1].max() - x[:, 1] > 2 * tank(solver).smoothing_radius  # below the free surface's thin layer
        results[solver] = (np.abs(error[interior]).mean(), np.quantile(error, 0.99))
    (mean_dfsph, p99_dfsph), (mean_wcsph, p99_wcsph) = results["dfsph"], results["wcsph"]
    # DFSPH's mean tolerance is 0.1% of predicted compression; WCSPH at the seed's k = 200 compresses
    # by about rho g d / k (1.2% at the bottom of 0.24 m) and more while it sloshes. The worst 1%,
    # not the worst particle, for the comparison: one particle's peak is a chaotic draw (below).
    assert mean_dfsph < 0.005, results
    assert mean_wcsph > 3 * mean_dfsph and p99_wcsph > 3 * p99_dfsph, results


def test_dfsph_keeps_every_particle_of_the_tank_near_rest_density():
    # The solve bounds the mean compression, not one particle's, and one particle's peak is a chaotic
    # draw: it differs between starts moved by 1e-8 m, and with the rounding of the sums. So the
    # peaks of five starts: their median within 2%, each within 3%.
    peaks = [float(settled_tank("dfsph", seed)[0].max()) for seed in range(5)]
    assert np.median(peaks) < 0.02 and max(peaks) < 0.03, peaks


def test_dfsph_tank_pressure_is_hydrostatic_on_average():
    """The solves' pressure rho^2 (kappa + kappa_v) grows with depth as rho g, time-averaged: a
    Jacobi solve of a few iterations leaves each snapshot noisy (the divergence solve's share most
    of all), and the clamped solves' kicks leave a positive bias, larger at larger steps. One start's
    mean over 0.5 s is a chaotic draw (the tank's slow sloshing), so four starts are averaged, and
    the bound leaves the bias room above rho g."""
    slopes = []
    for seed in range(4):  # the lattice and three starts jittered by 5% of a spacing
        scene = tank("dfsph", **({"jitter": 0.05, "seed": seed} if seed else {}))
        sim = sphcore.Solver(scene, backend="cpu")
        sim.advance(1.0)
        for _ in range(10):
            sim.advance(0.05)
            x, p = sim.positions, sim.pressures
            depth = x[:, 1].max() - x[:, 1]
            inner = (x[:, 0] > 0.02) & (x[:, 0] < 0.06) & (x[:, 2] > 0.02) & (x[:, 2] < 0.06) & (depth > 0.04)
            slopes.append(np.polyfit(depth[inner], p[inner], 1)[0] / (scene.rest_density * 9.81))
    assert 0.8 < np.mean(slopes) < 1.45, slopes


def test_dfsph_tank_bottom_pressure_as_the_accuracy_sweep_measures_it():
    """The accuracy sweep's DFSPH tank (10 deep, analytic walls, tolerance 0.001, steps of at most
    4 ms), measured as the sweep does (validation.run_hydrostatic): the bottom layer's pressure error
    relative to rho0 g H, and the particles held off the walls by their pressure (the walls' mirrored
    pressure, 2 k_i gs_i, dfsph.hpp), not by the walls' clamp: walls that only clamp leave the bottom
    layer's pressure short of the weight above it and particles lying on the floor and the side walls
    (within 5% of a spacing), which this counts at each of 10 steps."""
    from sphcore import validation as V

    scene = V.hydrostatic_scene(10, pressure_solver="dfsph", wall_boundary="analytic", time_step=0.004,
                                dfsph=dict(density_tolerance=1e-3, divergence_tolerance=1e-3))
    r = V.run_hydrostatic(scene, backend="cpu")
    assert abs(r["bottom_pressure_error"]) < 0.05 and r["profile_pressure_error"] < 0.15, r
    sim = sphcore.Solver(scene, backend="cpu")
    sim.advance(1.0)
    spacing = float(scene.blocks[0].spacing)
    for _ in range(10):
        sim.step(1)
        x = sim.positions
        side = np.minimum(np.minimum(x[:, 0], scene.box_max[0] - x[:, 0]), np.minimum(x[:, 2], scene.box_max[2] - x[:, 2]))
        assert (x[:, 1] < 0.05 * spacing).sum() == 0 and (side < 0.05 * spacing).sum() <= 5


def test_advance_to_any_time_leaves_no_sliver_of_a_step():
    """advance() lands on its end time without a sliver of a step: DFSPH's density solve removes the
    compression a step starts with within that step, so the velocities of a sliver grow as 1 / dt:
    a 1e-6 s sliver of a 4 ms step kicks the particles thousands of times harder than a whole step.
    So the last two steps share what is left (clamp_to_end), and the tank, at rest but for its slow
    sloshing, stays below 1 m/s."""
    scene = tank("dfsph", time_stepping="adaptive", time_step=0.004)
    sim = sphcore.Solver(scene, backend="cpu")
    sim.advance(0.5)
    sim.step(1)
    assert sim.stats()["dt"] == pytest.approx(0.004)  # at rest the step is the largest allowed
    for left_over in (1e-6, 1e-4, 3e-3, 1e-6):
        steps = sim.steps
        sim.advance(0.008 + left_over)
        s = sim.stats()
        # 4 ms, then the 4-8 ms that remain as two halves
        assert s["dt"] >= 0.002 - 1e-9 and sim.steps - steps == 3, (left_over, s["dt"], sim.steps - steps)
        assert s["max_speed"] < 1.0, (left_over, s["max_speed"])


@pytest.mark.parametrize("seed", [0, 1])
def test_the_square_column_from_jittered_starts_stays_calm(seed):
    """The accuracy sweep's DFSPH column (24 across, analytic walls, tolerance 0.001, adaptive steps
    of at most 4 ms, 5%-jittered start, advance() to its 65 sample times). Sample times that leave
    slivers of steps, and the solves' impulse fed to the force limit (which shortens the steps
    further), make such starts go non-finite. A calm run's speeds are the column's fall's, at most
    sqrt(2 g 2a) (its height 2a: about 1.5 m/s); the bound leaves room above that, far below a run on
    its way to non-finite, and the steps are not cut short: fewer than 400 over the 0.24 s (61 at
    the largest step)."""
    from sphcore import validation as V

    scene = V.martin_moyce_scene(24, pressure_solver="dfsph", wall_boundary="analytic", time_step=0.004,
                                 dfsph=dict(density_tolerance=1e-3, divergence_tolerance=1e-3), jitter=0.05, seed=seed)
    sim = sphcore.Solver(scene, backend="cpu")
    top = 0.0
    for t in np.linspace(0.0, 3.2 / np.sqrt(9.81 / V.MARTIN_MOYCE_A), 65)[1:]:
        sim.advance(t - sim.time)
        top = max(top, sim.stats()["max_speed"])
    assert top < 2.0 and sim.steps < 400, (top, sim.steps)


def test_dfsph_scene_fields_are_validated():
    with pytest.raises(sphcore.SceneError, match="pressure_solver"):
        base_scene(pressure_solver="iisph")
    with pytest.raises(sphcore.SceneError, match="equation_of_state"):
        base_scene(pressure_solver="dfsph", equation_of_state="tait", sound_speed=20.0)
    with pytest.raises(sphcore.SceneError, match="pressure_force"):
        base_scene(pressure_solver="dfsph", pressure_force="monaghan")
    with pytest.raises(sphcore.SceneError, match="dfsph.density_tolerance"):
        dfsph_scene(dfsph=dict(density_tolerance=1.5))
    with pytest.raises(sphcore.SceneError, match="dfsph.max_iterations"):
        dfsph_scene(dfsph=dict(max_iterations=0))
    with pytest.raises(sphcore.SceneError, match="dfsph.divergence_free"):
        dfsph_scene(dfsph=dict(divergence_free="yes"))
    for bad in (-0.1, 1.5):
        with pytest.raises(sphcore.SceneError, match=r"dfsph.recompression.*\[0, 1\]"):
            dfsph_scene(dfsph=dict(recompression=bad))
    with pytest.raises(sphcore.SceneError, match="dfsph.recompression.*finite"):
        dfsph_scene(dfsph=dict(recompression=float("nan")))
    with pytest.raises(sphcore.SceneError, match="unknown field 'dfsph.tolerance'"):
        dfsph_scene(dfsph=dict(tolerance=0.1))
    # a scene file round-trips its settings
    scene = dfsph_scene(dfsph=dict(density_tolerance=0.002, max_iterations=7))
    again = sphcore.scene.scene_from_toml(scene.to_toml())
    assert again.dfsph == scene.dfsph and again.pressure_solver == "dfsph"


def test_wcsph_reports_no_solve():
    sim = sphcore.Solver(base_scene(), backend="cpu")
    sim.step(2)
    assert all(v == 0 for v in sim.pressure_solve_stats.values())
