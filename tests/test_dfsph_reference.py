"""Self-checks of the float64 DFSPH reference (sph_reference.dfsph_step and its pieces), which the
core's DFSPH is tested against: they need no compiled core. Small lattices (<= 216 particles) of
the seed's h = 2 cm, with m = rho0 (h / 2)^3 (rest spacing h / 2)."""

import dataclasses
import math
import types

import numpy as np
import pytest

import sphcore
import sph_reference as ref

H = 0.02
RHO0 = 1000.0
MASS = RHO0 * (0.5 * H) ** 3


def lattice(n, spacing, origin):
    return np.stack(np.meshgrid(*[np.arange(n)] * 3, indexing="ij"), -1).reshape(-1, 3) * spacing + origin


def params(**changes):
    """No effects, no walls, a 1 ms step; DFSPH's defaults."""
    P = ref.Params(rest_density=RHO0, gas_constant=0.0, viscosity=0.0, particle_mass=MASS, smoothing_radius=H,
                   time_step=0.001, gravity=(0.0, 0.0, 0.0), walls=False, wall_damping=-0.3,
                   box_min=(0.0, 0.0, 0.0), box_max=(1.0, 1.0, 1.0))
    return dataclasses.replace(P, **changes)


def in_core_units(errors):
    """The mean of relative errors as the core sums them, computed here: each capped at 1 and
    floored to units of 2^-32."""
    return float(np.floor(np.minimum(errors, 1.0) * 2.0**32).sum()) / 2.0**32 / len(errors)


def mean_positive_divergence(f, vel, P):
    """The divergence solve's error measure, mean_i(max(div_i dt - c max(rho0 - rho_i, 0), 0)) / rho0
    (c = dfsph_recompression), computed here."""
    credit = P.dfsph_recompression * np.maximum(P.rest_density - f.rho, 0.0)
    e = np.maximum(ref.dfsph_source(f, vel) * P.time_step - credit, 0.0) / P.rest_density
    return in_core_units(e)


def test_params_of_a_scene_take_dfsph_from_its_sub_table():
    scene = sphcore.load_scene("seed_cube").replace(wall_boundary="analytic")
    P = ref.Params.of(scene)  # a scene without a dfsph table: the defaults
    assert P.wall_boundary == "analytic" and P.rest_density == scene.rest_density
    assert (P.dfsph_density_tolerance, P.dfsph_divergence_tolerance, P.dfsph_max_iterations,
            P.dfsph_divergence_free, P.dfsph_recompression) == (1e-3, 1e-3, 100, True, 0.03)
    # the reference's defaults are the scene's
    assert dataclasses.asdict(sphcore.scene.Dfsph()) == {f: getattr(P, "dfsph_" + f) for f in dataclasses.asdict(sphcore.scene.Dfsph())}

    class WithDfsph:  # the scene, with a dfsph sub-table
        def __init__(self, scene, dfsph):
            self._scene, self.dfsph = scene, dfsph

        def __getattr__(self, name):
            return getattr(self._scene, name)

    table = dict(density_tolerance=1e-4, divergence_tolerance=2e-3, max_iterations=7, divergence_free=False,
                 recompression=0.2)
    for dfsph in (types.SimpleNamespace(**table), table):
        P = ref.Params.of(WithDfsph(scene, dfsph))
        assert (P.dfsph_density_tolerance, P.dfsph_divergence_tolerance, P.dfsph_max_iterations,
                P.dfsph_divergence_free, P.dfsph_recompression) == (1e-4, 2e-3, 7, False, 0.2)
        assert P.time_step == scene.time_step and P.wall_boundary == "analytic"


def test_analytic_wall_is_rest_density_fluid_filling_the_half_space():
    # rho0 phi(d) against the poly6 sum of rest-density fluid filling x < 0, beyond the lower x face, on
    # a fine grid: h / 10 along the face (the kernel is smooth there), h / 100 across it (the midpoint
    # rule's error, from the cut at x = 0, goes as the square of that spacing)
    sx, s = H / 100, H / 10
    gx = -sx / 2 - sx * np.arange(100)
    gy = s * np.arange(-10, 11)
    fill = np.stack(np.meshgrid(gx, gy, gy, indexing="ij"), -1).reshape(-1, 3)
    P = params(walls=True, wall_boundary="analytic", box_min=(0.0, -1.0, -1.0), box_max=(1.0, 1.0, 1.0))
    for d in (0.0, 0.3 * H, 0.7 * H, 0.999 * H):
        rho_w, grad_w = ref.analytic_walls(np.array([[d, 0.0, 0.0]]), P)
        r = fill - np.array([d, 0.0, 0.0])
        want = RHO0 * sx * s * s * ref._poly6(np.einsum("ij,ij->i", r, r), H).sum()
        assert abs(rho_w[0] - want) < 1e-4 * RHO0, d
        assert grad_w[0, 0] <= 0.0 and grad_w[0, 1] == grad_w[0, 2] == 0.0  # the fill thins away from it
    rho_w, _ = ref.analytic_walls(np.array([[0.0, 0.0, 0.0], [H, 0.0, 0.0], [-0.5 * H, 0.0, 0.0]]), P)
    np.testing.assert_allclose(rho_w, [0.5 * RHO0, 0.0, 0.5 * RHO0], rtol=1e-14, atol=1e-12)  # phi(0) = 1/2


def test_gradient_and_diagonal_against_finite_differences():
    # a jittered block in a corner of a box with analytic walls (particles between 0.3 h and 2.3 h from
    # three faces), under a sheet of boundary particles, and one particle alone (alpha = 0)
    rng = np.random.default_rng(3)
    x = lattice(5, 0.5 * H, 0.3 * H) + rng.uniform(-0.1 * H, 0.1 * H, (125, 3))
    x = np.vstack([x, [[0.2, 0.2, 0.2]]])
    sheet = lattice(6, 0.4 * H, 0.0)
    sheet = sheet[sheet[:, 1] == 0.0] + np.array([0.0, 2.7 * H, 0.0])
    P = params(walls=True, wall_boundary="analytic", box_max=(0.3, 0.3, 0.3)).with_boundary(sheet)
    f = ref.dfsph_factors(x, P)

    np.testing.assert_array_equal(f.rho, ref.densities(x, P) + ref.analytic_walls(x, P)[0])

    def rho(y):
        """The density whose gradient DFSPH's g_i is: the fluid's and the boundary particles' sums
        with the spiky kernel (its pair terms' gradient), the walls' poly6 share."""
        h = P.smoothing_radius
        spiky = lambda r2: np.where(r2 < h * h, 15.0 / (math.pi * h**6) * (h - np.sqrt(r2)) ** 3, 0.0)
        d = y[:, None, :] - y[None, :, :]
        db = y[:, None, :] - sheet[None, :, :]
        return (MASS * spiky(np.einsum("ijk,ijk->ij", d, d)).sum(axis=1)
                + spiky(np.einsum("ijk,ijk->ij", db, db)) @ ref.boundary_psi(sheet, P) + ref.analytic_walls(y, P)[0])

    # jac[i, j] = d rho_i / d x_j by central differences
    eps = 1e-5 * H
    jac = np.zeros((len(x), len(x), 3))
    for j in range(len(x)):
        for k in range(3):
            up, down = x.copy(), x.copy()
            up[j, k] += eps
            down[j, k] -= eps
            jac[:, j, k] = (rho(up) - rho(down)) / (2 * eps)
    g_fd = jac[np.arange(len(x)), np.arange(len(x))]
    scale = np.abs(g_fd).max()
    np.testing.assert_allclose(f.g, g_fd, rtol=1e-6, atol=1e-6 * scale)
    # the walls and the sheet are a real part of it
    no_static = f.g - f.gs
    assert np.abs(f.gs).max() > 0.3 * scale and np.abs(f.g - g_fd).max() < 1e-6 * np.abs(no_static - g_fd).max()
    # D_i is how fast k_i alone changes div_i: the fluid's sum_j |d rho_i / d x_j|^2 (j = i included:
    # |g_i|^2), plus g_i . gs_i from the boundary's mirrored pressure (its push is 2 k_i gs_i, not the
    # k_i gs_i of d rho_i / d x_i), that own part g_i . (g_i + gs_i) clamped at 0; alpha_i = 1 / D_i
    others = np.einsum("ijk,ijk->i", jac, jac) - np.einsum("ik,ik->i", g_fd, g_fd)
    own = np.einsum("ik,ik->i", g_fd, g_fd + f.gs)
    D_fd = np.maximum(own, 0.0) + others
    np.testing.assert_allclose(f.D, D_fd, rtol=1e-6, atol=1e-6 * D_fd.max())
    assert (own < 0).any() and (own > 0).any()  # both branches of the clamp are in play
    assert np.abs(np.einsum("ik,ik->i", g_fd, f.gs)).max() > 0.1 * D_fd.max()  # and the mirrored part
    np.testing.assert_allclose(f.alpha[:-1], 1.0 / f.D[:-1], rtol=1e-14)
    assert f.D[-1] == 0.0 and f.alpha[-1] == 0.0
    # what alpha_i inverts: a k on particle i alone changes div_i by -dt k D_i where the own part is
    # >= 0, and by less (the clamp: never more) where it is negative
    dt = P.time_step
    v0 = np.zeros_like(x)
    for i in range(0, len(x) - 1, 5):
        k = np.zeros(len(x))
        k[i] = 1.0
        change = ref.dfsph_source(f, ref.dfsph_apply(f, v0, k, dt))[i]
        exact = -dt * (own[i] + others[i])
        assert change == pytest.approx(exact, rel=1e-6, abs=1e-9 * dt * D_fd.max())
        if own[i] >= 0:
            assert change == pytest.approx(-dt * f.D[i], rel=1e-6)
        else:
            assert -dt * f.D[i] < change < 0


def test_pressure_solves_conserve_momentum():
    # no walls, no gravity, no viscosity: apply() exchanges m (k_i + k_j) grad W_ij between pairs only
    rng = np.random.default_rng(5)
    x = lattice(6, 0.45 * H, 0.0) + rng.uniform(-0.05 * H, 0.05 * H, (216, 3))
    v = rng.normal(0.0, 0.3, x.shape) + np.array([0.2, -0.1, 0.05])
    P = params(dfsph_density_tolerance=1e-6, dfsph_divergence_tolerance=1e-6)
    _, v_new, rho, p, stats = ref.dfsph_step(x, v, P)
    assert stats["divergence_iterations"] > 1 and stats["density_iterations"] >= 2
    assert rho.max() > 1.2 * RHO0 and p.max() > 0.0 and p.min() >= 0.0
    exchanged = MASS * np.abs(v_new - v).sum()
    assert exchanged > 0.1 * MASS * np.abs(v).sum()  # the solves did change the velocities
    drift = np.abs(MASS * (v_new.sum(axis=0) - v.sum(axis=0))).max()
    assert drift < 1e-12 * exchanged


@pytest.fixture(params=["free block, 0.4 h", "walled box, 0.45 h"])
def compressed(request):
    """A compressed block at rest: alone in space (6^3 at 0.4 h), or filling a box with analytic walls
    (6^3 at 0.45 h, 0.225 h from the faces, so that every particle is above rest density)."""
    if request.param.startswith("free"):
        return lattice(6, 0.4 * H, 0.0), params()
    L = 6 * 0.45 * H
    return (lattice(6, 0.45 * H, 0.225 * H),
            params(walls=True, wall_boundary="analytic", box_max=(L, L, L)))


def test_density_solve_converges_on_a_compressed_block(compressed):
    x, P = compressed
    v = np.zeros_like(x)
    f = ref.dfsph_factors(x, P)
    assert np.mean(f.rho) > 1.3 * RHO0
    _, v_new, rho, p, stats = ref.dfsph_step(x, v, P)
    assert stats["density_error"] <= P.dfsph_density_tolerance
    assert 2 <= stats["density_iterations"] < P.dfsph_max_iterations
    assert stats["divergence_iterations"] == 1 and stats["divergence_error"] == 0.0  # at rest: nothing to do
    # at rest without effects v* = v: the error is the predicted density error of the solve's
    # velocities (before the walls, which the solve's outward push makes particles hit here)
    v_solved, kappa, iterations, error = ref.dfsph_density_solve(f, v, P, np.zeros(len(x)))
    assert (iterations, error) == (stats["density_iterations"], stats["density_error"])
    predicted = np.maximum(f.rho + P.time_step * ref.dfsph_source(f, v_solved) - RHO0, 0.0) / RHO0
    assert error == in_core_units(predicted)
    assert error == pytest.approx(predicted.mean(), abs=2.0**-32)
    np.testing.assert_array_equal(p, rho**2 * kappa)
    assert p.max() > 0.0 and p.min() >= 0.0
    # with the tolerance 0, more iterations never leave a larger error (they stop early only at 0)
    errors = []
    for n in (2, 4, 8):
        *_, st = ref.dfsph_step(x, v, dataclasses.replace(P, dfsph_density_tolerance=0.0, dfsph_max_iterations=n))
        assert st["density_iterations"] == n or st["density_error"] == 0.0
        errors.append(st["density_error"])
    assert errors[1] <= errors[0] + 1e-12 and errors[2] <= errors[1] + 1e-12, errors


def test_divergence_solve_reduces_the_positive_divergence():
    # a block flowing together (v = -c (x - centre), plus noise): compressing everywhere
    rng = np.random.default_rng(7)
    x = lattice(6, 0.5 * H, 0.0) + rng.uniform(-0.05 * H, 0.05 * H, (216, 3))
    v = -2.0 * (x - x.mean(axis=0)) + rng.normal(0.0, 0.02, x.shape)
    P = params(dfsph_divergence_tolerance=0.0, dfsph_max_iterations=1)
    f = ref.dfsph_factors(x, P)
    before = mean_positive_divergence(f, v, P)
    assert before > 1e-3
    v1, iterations, error, _ = ref.dfsph_divergence_solve(f, v, P)
    assert iterations == 1 and error == mean_positive_divergence(f, v1, P)
    assert error < 0.5 * before, (before, error)
    *_, stats = ref.dfsph_step(x, v, P)
    assert stats["divergence_iterations"] == 1 and stats["divergence_error"] == error
    # and off, it does nothing
    *_, stats = ref.dfsph_step(x, v, dataclasses.replace(P, dfsph_divergence_free=False))
    assert stats["divergence_iterations"] == 0 and stats["divergence_error"] == 0.0


def test_the_divergence_solve_lets_a_particle_below_rest_density_regain_its_share():
    """A block flowing together, its outer particles below rho0: with recompression c, a particle
    whose density gain over the step, div_i dt, is within c (rho0 - rho_i) gets no k of the solve
    (nothing of it is removed); c = 0 corrects every gain, as Bender & Koschier's solve does."""
    rng = np.random.default_rng(3)
    x = lattice(6, 0.5 * H, 0.0) + rng.uniform(-0.05 * H, 0.05 * H, (216, 3))
    v = -0.2 * (x - x.mean(axis=0))
    P = params(dfsph_divergence_tolerance=0.0, dfsph_max_iterations=1, dfsph_recompression=0.5)
    f = ref.dfsph_factors(x, P)
    gain = ref.dfsph_source(f, v) * P.time_step
    deficit = np.maximum(RHO0 - f.rho, 0.0)
    within = (gain > 0) & (gain <= 0.5 * deficit)
    beyond = gain > 0.5 * deficit
    assert within.sum() >= 10 and beyond.sum() >= 10, (within.sum(), beyond.sum())
    *_, kappa_v = ref.dfsph_divergence_solve(f, v, P)
    assert (kappa_v[within] == 0).all() and (kappa_v[beyond] > 0).all()
    *_, kappa_v0 = ref.dfsph_divergence_solve(f, v, dataclasses.replace(P, dfsph_recompression=0.0))
    assert (kappa_v0[gain > 0] > 0).all()


def test_without_solves_the_step_is_steps_without_pressure():
    # no iterations and no divergence solve: dfsph_step() is step() with p = 0 (gas_constant 0), to
    # the last bit: viscosity (with the boundary's), surface tension, gravity, XSPH, obstacles, walls
    rng = np.random.default_rng(11)
    x = lattice(5, 0.5 * H, 0.002) + rng.uniform(-0.1 * H, 0.1 * H, (125, 3))
    v = rng.normal(0.0, 0.5, x.shape)
    sheet = lattice(6, 0.4 * H, 0.0)
    sheet = sheet[sheet[:, 1] == 0.0] + np.array([0.0, 0.055, 0.0])
    box = (np.array([0.0, 0.055, 0.0]), np.array([0.05, 0.07, 0.05]))
    P = params(viscosity=3.5, surface_tension=0.3, xsph=0.2, gravity=(0.0, -9.81, 0.0), walls=True,
               box_max=(0.05, 0.06, 0.05), time_step=0.005, dfsph_divergence_free=False,
               dfsph_max_iterations=0).with_boundary(sheet, [box])
    x_ref, v_ref, rho_ref, _, hits = ref.step(x, v, P)
    x_new, v_new, rho, p, stats = ref.dfsph_step(x, v, P)
    assert hits > 0 and stats["wall_hits"] == hits and stats["density_iterations"] == 0
    np.testing.assert_array_equal(rho, rho_ref)
    np.testing.assert_array_equal(x_new, x_ref)
    np.testing.assert_array_equal(v_new, v_ref)
    assert not p.any()
