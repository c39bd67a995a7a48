"""Whole steps of the solver against an independent dense O(N^2) float64 NumPy implementation of
the seed's method (tests/sph_reference.py): densities, pressures, forces, symplectic Euler, walls.

Measures used:
  positions:  max_i |x_i - x_ref_i|_inf / L, L = the largest box edge
  velocities: max_i |v_i - v_ref_i|_inf / max_i |v_ref_i|_inf
  densities:  max_i |rho_i - rho_ref_i| / rest_density
  pressures:  max_i |p_i - p_ref_i| / (gas_constant * rest_density)
The float32 run starts from the float32-rounded state and the reference from that same state
(in float64), so that only the solver's arithmetic differs."""

import math

import numpy as np
import pytest

import sphcore
import sph_reference as ref
from helpers import DTYPE, TOL_V, TOL_X, base_scene, initial_state, run_reference

TOL_RHO = {"float64": 1e-12, "float32": 1e-5}       # at step 0
TOL_RHO_LATE = {"float64": 1e-10, "float32": 1e-4}  # after 20 steps (state already differs a little)
N_STEPS = 20
N_FEW = 8


@pytest.fixture(scope="module", params=["float64", "float32"])
def runs(request):
    precision = request.param
    scene = base_scene(precision)
    x0, v0 = initial_state(scene)
    dt = DTYPE[precision]
    x0p, v0p = x0.astype(dt), v0.astype(dt)
    sim = sphcore.Solver(scene, backend="cpu", positions=x0p, velocities=v0p)
    rho0_core, p0_core = sim.densities.copy(), sim.pressures.copy()
    sim.step(N_STEPS)
    P = ref.Params.of(scene)
    xr, vr, rho_last, p_last, hits = run_reference(x0p.astype(np.float64), v0p.astype(np.float64), P, N_STEPS)
    rho0_ref = ref.densities(x0p.astype(np.float64), P)
    return dict(precision=precision, scene=scene, sim=sim, x0=x0p, rho0_core=rho0_core, p0_core=p0_core,
                rho0_ref=rho0_ref, xr=xr, vr=vr, rho_last=rho_last, p_last=p_last, hits=hits, P=P)


def test_reference_run_is_a_real_test(runs):
    # the scene exercises all terms: walls are hit, densities span both sides of rest density,
    # and particles moved by much more than the tolerance
    assert runs["hits"] > 20
    rho = runs["rho0_ref"]
    assert rho.min() < 800 and rho.max() > 1050
    L = max(runs["scene"].box_max)
    assert np.abs(runs["xr"] - runs["x0"]).max() / L > 1e3 * TOL_X["float32"]


def test_positions_after_20_steps(runs):
    sim, xr = runs["sim"], runs["xr"]
    x = sim.positions
    assert x.dtype == DTYPE[runs["precision"]]
    assert x.shape == xr.shape
    L = max(np.subtract(runs["scene"].box_max, runs["scene"].box_min))
    err = np.abs(x.astype(np.float64) - xr).max() / L
    assert err < TOL_X[runs["precision"]], f"max |dx| / L = {err:.3g}"


def test_velocities_after_20_steps(runs):
    v, vr = runs["sim"].velocities.astype(np.float64), runs["vr"]
    err = np.abs(v - vr).max() / np.abs(vr).max()
    assert err < TOL_V[runs["precision"]], f"max |dv| / max |v| = {err:.3g}"


def test_step_counter_and_clock(runs):
    sim = runs["sim"]
    assert sim.steps == N_STEPS
    assert sim.time == pytest.approx(N_STEPS * runs["scene"].time_step, rel=1e-12)
    assert sim.n_particles == len(runs["x0"])
    assert sim.precision == runs["precision"]
    assert sim.backend == "cpu"


def test_densities_and_pressures_at_step_0(runs):
    P, prec = runs["P"], runs["precision"]
    rho, p = runs["rho0_core"], runs["p0_core"]
    assert rho.dtype == DTYPE[prec] and p.dtype == DTYPE[prec]
    assert rho.shape == (len(runs["x0"]),) and p.shape == rho.shape
    err = np.abs(rho.astype(np.float64) - runs["rho0_ref"]).max() / P.rest_density
    assert err < TOL_RHO[prec], err
    p_ref = P.gas_constant * (runs["rho0_ref"] - P.rest_density)
    err = np.abs(p.astype(np.float64) - p_ref).max() / (P.gas_constant * P.rest_density)
    assert err < TOL_RHO[prec], err


def test_densities_and_pressures_after_20_steps_are_those_of_the_last_step_start(runs):
    P, prec, sim = runs["P"], runs["precision"], runs["sim"]
    rho, p = sim.densities.astype(np.float64), sim.pressures.astype(np.float64)
    err = np.abs(rho - runs["rho_last"]).max() / P.rest_density
    assert err < TOL_RHO_LATE[prec], err
    err = np.abs(p - runs["p_last"]).max() / (P.gas_constant * P.rest_density)
    assert err < TOL_RHO_LATE[prec], err
    # and not those of the final positions (which differ by far more than the tolerance)
    rho_final = ref.densities(runs["xr"], P)
    assert np.abs(rho_final - runs["rho_last"]).max() / P.rest_density > 100 * TOL_RHO_LATE[prec]


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_each_constant_matters(precision):
    # The comparison above is sensitive to every constant of the model: a 1% change of any of
    # them in the reference moves particles by far more than the solver's deviation (over a
    # few steps only, so that the solver must get each step right).
    scene = base_scene(precision)
    x0, v0 = initial_state(scene, seed=7)
    dt = DTYPE[precision]
    x0, v0 = x0.astype(dt).astype(np.float64), v0.astype(dt).astype(np.float64)
    sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    sim.step(N_FEW)
    x_core = sim.positions.astype(np.float64)
    x_ref, *_ = run_reference(x0, v0, ref.Params.of(scene), N_FEW)
    L = max(scene.box_max)
    err = np.abs(x_core - x_ref).max() / L
    assert err < TOL_X[precision]
    for field, value in (("gas_constant", 202.0), ("rest_density", 1010.0), ("viscosity", 3.535),
                         ("particle_mass", 0.00101), ("smoothing_radius", 0.0202),
                         ("time_step", 0.000505), ("gravity", [0.0, -9.81 * 1.5, 0.0]),
                         ("wall_damping", -0.6)):
        x_alt, *_ = run_reference(x0, v0, ref.Params.of(scene.replace(**{field: value})), N_FEW)
        assert np.abs(x_alt - x_ref).max() / L > 5 * max(err, TOL_X["float64"]), field


def steps_match_the_reference(scene, precision, seed):
    """N_FEW core steps of a jittered start against the float64 reference, within the precision's
    tolerances; returns the start (x0, v0), the reference's positions and the position error / L."""
    x0, v0 = initial_state(scene, seed=seed)
    dt = DTYPE[precision]
    x0, v0 = x0.astype(dt).astype(np.float64), v0.astype(dt).astype(np.float64)
    sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    sim.step(N_FEW)
    x_ref, v_ref, *_ = run_reference(x0, v0, ref.Params.of(scene), N_FEW)
    err = np.abs(sim.positions.astype(np.float64) - x_ref).max() / max(scene.box_max)
    assert err < TOL_X[precision], f"max |dx| / L = {err:.3g}"
    err_v = np.abs(sim.velocities.astype(np.float64) - v_ref).max() / np.abs(v_ref).max()
    assert err_v < TOL_V[precision], f"max |dv| / max |v| = {err_v:.3g}"
    return x0, v0, x_ref, err


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_artificial_viscosity(precision):
    # Monaghan's term alone (no physical viscosity), strong enough to matter over a few steps
    scene = base_scene(precision, viscosity=0.0, artificial_viscosity=0.1)
    x0, v0, x_ref, err = steps_match_the_reference(scene, precision, seed=11)
    L = max(scene.box_max)
    # the term is in play: without it, or 1% weaker, the reference moves far more than the error
    for alpha in (0.0, 0.099):
        x_alt, *_ = run_reference(x0, v0, ref.Params.of(scene.replace(artificial_viscosity=alpha)), N_FEW)
        assert np.abs(x_alt - x_ref).max() / L > 5 * max(err, TOL_X["float64"]), alpha


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_monaghan_pressure_force(precision):
    scene = base_scene(precision, pressure_force="monaghan")
    x0, v0, x_ref, err = steps_match_the_reference(scene, precision, seed=5)
    L = max(scene.box_max)
    # the form is in play: the seed's moves the reference far more than the error
    x_seed, *_ = run_reference(x0, v0, ref.Params.of(scene.replace(pressure_force="seed")), N_FEW)
    assert np.abs(x_seed - x_ref).max() / L > 5 * max(err, TOL_X["float64"])


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_tait_equation_of_state(precision):
    # c0 = 14 m/s, as stiff at rest as the seed's k = 200; with artificial viscosity, whose c is c0
    scene = base_scene(precision, equation_of_state="tait", sound_speed=14.0, artificial_viscosity=0.05)
    x0, v0, x_ref, err = steps_match_the_reference(scene, precision, seed=7)
    L = max(scene.box_max)
    # the equation is in play: the linear one, as stiff at rest (k = c0^2), moves the reference far more
    linear = scene.replace(equation_of_state="linear", sound_speed=0.0, gas_constant=14.0**2)
    x_lin, *_ = run_reference(x0, v0, ref.Params.of(linear), N_FEW)
    assert np.abs(x_lin - x_ref).max() / L > 5 * max(err, TOL_X["float64"])


def test_tait_needs_its_sound_speed_and_only_it():
    with pytest.raises(sphcore.SceneError, match="'sound_speed' must be > 0 with equation_of_state"):
        base_scene(equation_of_state="tait")
    with pytest.raises(sphcore.SceneError, match="'sound_speed' is Tait's c0"):
        base_scene(sound_speed=10.0)
    with pytest.raises(sphcore.SceneError, match="'equation_of_state' must be one of linear, tait"):
        base_scene(equation_of_state="ideal_gas")
    # the CFL limit takes c0
    s = base_scene(equation_of_state="tait", sound_speed=40.0)
    limit, which = sphcore._core.step_limit(sphcore.solver._config(s), 0.0, 0.0)
    assert which == "cfl" and limit == pytest.approx(s.cfl_factor * s.smoothing_radius / 40.0, rel=1e-12)


def test_a_bad_pressure_force_is_refused():
    with pytest.raises(sphcore.SceneError, match="'pressure_force' must be one of seed, monaghan, got 'tait'"):
        base_scene(pressure_force="tait")


def test_artificial_viscosity_is_validated_and_shortens_the_cfl_step():
    s = base_scene()
    for bad in (-0.1, 1.5, "x", float("nan")):
        with pytest.raises(sphcore.SceneError, match="artificial_viscosity"):
            s.replace(artificial_viscosity=bad)
    # CFL: cfl_factor h / (c (1 + 1.2 alpha)), c = sqrt(k)
    limit, which = sphcore._core.step_limit(sphcore.solver._config(s.replace(artificial_viscosity=0.5)), 0.0, 0.0)
    assert which == "cfl"
    assert limit == pytest.approx(s.cfl_factor * s.smoothing_radius / (math.sqrt(s.gas_constant) * 1.6), rel=1e-12)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_isolated_particle_density_counts_itself(precision):
    s = base_scene(precision)
    x = np.array([[0.01, 0.01, 0.01], [0.05, 0.05, 0.04]])  # farther apart than h
    sim = sphcore.Solver(s, backend="cpu", positions=x)
    expected = s.particle_mass * 315.0 / (64.0 * math.pi * s.smoothing_radius**3)
    np.testing.assert_allclose(sim.densities, expected, rtol=1e-6)
    np.testing.assert_allclose(sim.pressures, s.gas_constant * (expected - s.rest_density), rtol=1e-6)
    # no neighbours: free fall, exactly v = g dt, x += v dt
    sim.step(1)
    g = np.asarray(s.gravity)
    np.testing.assert_allclose(sim.velocities, np.tile(g * s.time_step, (2, 1)), rtol=1e-6, atol=0)
    np.testing.assert_allclose(sim.positions, x + g * s.time_step**2, rtol=0, atol=1e-7)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_coincident_particles(precision):
    # Two particles at the same point (and one neighbour): the coincident pair exerts no pressure
    # force on each other, but viscosity still couples their velocities (r = 0 < h).
    # (separate_coincident off: the solver would otherwise nudge the pair apart when given it)
    s = base_scene(precision, gravity=[0.0, 0.0, 0.0]).replace(separate_coincident=False)
    h = s.smoothing_radius
    x = np.array([[0.03, 0.03, 0.03], [0.03, 0.03, 0.03], [0.03 + 0.4 * h, 0.03 + 0.1 * h, 0.03]])
    v = np.array([[0.1, 0.0, 0.0], [-0.1, 0.05, 0.0], [0.0, 0.0, 0.2]])
    dt = DTYPE[precision]
    x, v = x.astype(dt).astype(np.float64), v.astype(dt).astype(np.float64)
    sim = sphcore.Solver(s, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    xr, vr, *_ = ref.step(x, v, ref.Params.of(s))
    vs = sim.velocities.astype(np.float64)
    assert np.isfinite(vs).all()
    tol = 1e-10 if precision == "float64" else 2e-5
    np.testing.assert_allclose(vs, vr, rtol=0, atol=tol * np.abs(vr).max())
    np.testing.assert_allclose(sim.positions, xr, rtol=0, atol=tol * 0.064)
    # the pair's own pressure would have been undefined: the reference says what "none" gives,
    # and the two particles keep a common pressure push from the third only
    assert np.abs(vr[0] - v[0]).max() > 0


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_walls_clamp_and_damp(precision):
    # isolated particles (no neighbours) flying through each face, an edge and a corner
    s = base_scene(precision, gravity=[0.0, 0.0, 0.0])
    lo, hi, dtime, damp = np.array(s.box_min), np.array(s.box_max), s.time_step, s.wall_damping
    x = np.array([[0.0005, 0.03, 0.03], [0.0635, 0.01, 0.01], [0.03, 0.0005, 0.05],
                  [0.05, 0.0635, 0.01], [0.01, 0.05, 0.0005], [0.045, 0.03, 0.0535],
                  [0.0635, 0.0635, 0.0535]])
    v = np.array([[-2.0, 0.1, 0.0], [2.0, 0.0, 0.0], [0.0, -2.0, 0.0],
                  [0.0, 3.0, 0.0], [0.0, 0.0, -2.0], [0.0, 0.0, 2.0], [2.0, 2.0, 2.0]])
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(x))
    assert d.min() > s.smoothing_radius  # no neighbours
    sim = sphcore.Solver(s, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    x_exp = np.clip(x + v * dtime, lo, hi)
    out = (x + v * dtime < lo) | (x + v * dtime > hi)
    assert out.sum() == 9  # one face each for six particles, three for the corner one
    v_exp = np.where(out, damp * v, v)
    dt = DTYPE[precision]
    np.testing.assert_allclose(sim.positions, x_exp.astype(dt), rtol=0, atol=1e-6 if dt == np.float32 else 1e-15)
    np.testing.assert_allclose(sim.velocities, v_exp, rtol=1e-6, atol=0)
    # clamped exactly onto the face, as the solver's precision spells it rounded inwards (the
    # nearest value of dt inside the box)
    pos = sim.positions
    for i, a in zip(*np.nonzero(out)):
        if x_exp[i, a] == lo[a]:
            face = dt(lo[a]) if float(dt(lo[a])) >= lo[a] else np.nextafter(dt(lo[a]), dt(np.inf))
        else:
            face = dt(hi[a]) if float(dt(hi[a])) <= hi[a] else np.nextafter(dt(hi[a]), dt(-np.inf))
        assert pos[i, a] == face, (i, a, pos[i, a], face)
        assert lo[a] <= float(pos[i, a]) <= hi[a]
    # with walls off they fly straight through
    s_off = s.replace(walls=False)
    sim = sphcore.Solver(s_off, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    np.testing.assert_allclose(sim.positions, x + v * dtime, rtol=0, atol=1e-6 if dt == np.float32 else 1e-15)
    np.testing.assert_allclose(sim.velocities, v, rtol=1e-6)


def test_particle_order_does_not_matter():
    # id order in, id order out: a permuted start gives the permuted result
    scene = base_scene("float64")
    x0, v0 = initial_state(scene, seed=3)
    perm = np.random.default_rng(0).permutation(len(x0))
    a = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    b = sphcore.Solver(scene, backend="cpu", positions=x0[perm], velocities=v0[perm])
    a.step(10)
    b.step(10)
    np.testing.assert_allclose(b.positions, a.positions[perm], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.densities, a.densities[perm], rtol=1e-12)


def test_set_state_restarts_from_the_given_state():
    scene = base_scene("float64")
    x0, v0 = initial_state(scene, seed=4)
    a = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    a.step(5)
    x5, v5 = a.positions, a.velocities
    a.step(5)
    b = sphcore.Solver(scene, backend="cpu")
    b.set_state(x5, v5)
    # densities are recomputed for the new state at once
    np.testing.assert_allclose(b.densities, ref.densities(x5, ref.Params.of(scene)), rtol=1e-12)
    b.step(5)
    np.testing.assert_allclose(b.positions, a.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.velocities, a.velocities, rtol=0, atol=1e-9)
    # step(0) changes nothing
    before = b.positions
    b.step(0)
    np.testing.assert_array_equal(b.positions, before)
