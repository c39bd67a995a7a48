"""Foam (Ihmsen et al. 2012; core foam.hpp): potentials, emission, the classes' motion and lifetimes,
checked against a float64 brute-force reference written here from the paper's equations."""

import math

import numpy as np
import pytest

import sphcore
from sphcore.errors import SceneError
from sphcore.scene import Foam, scene_from_toml
from sphcore.solver import DIFFUSE_KINDS
from helpers import FOAM_TOML, assert_ran_on_cuda, cuda_pair, rng_state


def foam_scene(gravity=(0.0, -9.81, 0.0), **foam) -> sphcore.Scene:
    """A pool filling the floor of its box, with these foam parameters."""
    return scene_from_toml(FOAM_TOML).replace(foam=Foam(**foam), gravity=gravity)


# --- the reference (float64, all pairs) -------------------------------------------------------


def pair_geometry(a, b):
    d = a[:, None, :] - b[None, :, :]
    r2 = np.einsum("ijk,ijk->ij", d, d)
    return d, r2, np.sqrt(r2)


def reference_potentials(x, v, scene):
    """Ihmsen's trapped-air and wave-crest potentials, the kinetic energy and the neighbour count of
    each particle, with Akinci's normals from brute-force densities."""
    h, m, f = scene.smoothing_radius, scene.particle_mass, scene.foam
    d, r2, r = pair_geometry(x, x)
    within = r2 < h * h
    apart = within & (r2 >= 1e-12 * h * h)
    rho = m * np.where(within, 315 / (64 * math.pi * h**9) * (h * h - r2) ** 3, 0).sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        grad_over_r = np.where(apart, -45 / (math.pi * h**6) * (h - r) ** 2 / r, 0)
        n = h * m * np.einsum("ij,ijk->ik", grad_over_r / rho[None, :], d)
        length = np.linalg.norm(n, axis=1)
        surface = length >= f.surface_normal_min
        nhat = np.where(surface[:, None], -n / length[:, None], 0)
        w = np.where(apart, 1 - r / h, 0)
        vij = v[:, None, :] - v[None, :, :]
        speed = np.linalg.norm(vij, axis=2)
        trapped = ((speed - np.einsum("ijk,ijk->ij", vij, d) / r) * w)
        trapped = np.where(apart, trapped, 0).sum(axis=1)
    behind = np.einsum("ijk,ik->ij", -d, nhat) < 0
    crest_pairs = behind & surface[:, None] & surface[None, :]
    crest = np.where(crest_pairs, (1 - nhat @ nhat.T) * w, 0).sum(axis=1)
    vs = np.linalg.norm(v, axis=1)
    cresting = surface & (vs > 0) & (np.einsum("ij,ij->i", v, nhat) >= 0.6 * vs)
    return {"trapped_air": trapped, "wave_crest": np.where(cresting, crest, 0),
            "kinetic_energy": 0.5 * m * vs**2, "neighbours": within.sum(axis=1)}


def ramp(value, lo, hi):
    return (np.minimum(value, hi) - np.minimum(value, lo)) / (hi - lo)


def expected_emission(u, scene):
    """n_d = I_k (k_ta I_ta + k_wc I_wc) dt per particle (Ihmsen, eq. 7)."""
    f, m = scene.foam, scene.particle_mass
    energy = [0.5 * m * s * s for s in f.speed]
    return (ramp(u["kinetic_energy"], *energy)
            * (f.trapped_air_rate * ramp(u["trapped_air"], *f.trapped_air)
               + f.wave_crest_rate * ramp(u["wave_crest"], *f.wave_crest)) * scene.time_step)


def classify(neighbours, f):
    return np.where(neighbours < f.spray_below, 0, np.where(neighbours > f.bubble_above, 2, 1))


def reference_diffuse_step(xd, vd, fluid_x, fluid_v, scene):
    """One step of diffuse particles among the fluid's start state (Ihmsen, sec. 5)."""
    h, dt, f, g = scene.smoothing_radius, scene.time_step, scene.foam, np.asarray(scene.gravity)
    _, r2, r = pair_geometry(xd, fluid_x)
    within = r2 < h * h
    w = np.where(within, 1 - r / h, 0)
    kinds = classify(within.sum(axis=1), f)
    with np.errstate(invalid="ignore", divide="ignore"):
        fluid_velocity = (w @ fluid_v) / w.sum(axis=1)[:, None]
    v = np.where((kinds == 0)[:, None], vd + dt * g,
                 np.where((kinds == 1)[:, None], fluid_velocity,
                          vd - f.buoyancy * dt * g + f.drag * (fluid_velocity - vd)))
    return xd + dt * v, v, kinds


# --- tests -------------------------------------------------------------------------------------


def test_potentials_match_the_float64_reference():
    scene = foam_scene()
    x, v = rng_state(scene, speed=0.8)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    got, want = sim.foam_potentials(), reference_potentials(x, v, scene)
    np.testing.assert_array_equal(got["neighbours"], want["neighbours"])
    for k in ("trapped_air", "wave_crest", "kinetic_energy"):
        np.testing.assert_allclose(got[k], want[k], rtol=1e-9, atol=1e-9 * np.abs(want[k]).max(), err_msg=k)
    # the case is not trivial: many values fall below each lower threshold, many above it
    for k, (lo, hi) in (("trapped_air", scene.foam.trapped_air), ("wave_crest", scene.foam.wave_crest)):
        assert (want[k] < lo).sum() > 10 and (want[k] > lo).sum() > 10, k


def test_particles_are_emitted_only_where_the_potentials_pass_their_thresholds():
    scene = foam_scene(trapped_air_rate=400.0, wave_crest_rate=400.0)
    x, v = rng_state(scene, seed=2)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    n_d = expected_emission(reference_potentials(x, v, scene), scene)
    d = sim.diffuse()
    emitted, dropped = sim._core.foam_counts
    assert dropped == 0 and emitted == len(d["positions"]) > 100
    # rounding each n_d down or up at random: the total is sum n_d within its spread
    frac = n_d - np.floor(n_d)
    assert abs(emitted - n_d.sum()) <= 4 * math.sqrt((frac * (1 - frac)).sum()) + 1
    # each takes its parent's velocity exactly: the parent passed the thresholds, emitted floor(n_d)
    # or ceil(n_d) particles, and each lies in the cylinder around its path over the step
    parent = np.array([np.flatnonzero((v == vd).all(axis=1))[0] for vd in d["velocities"]])
    assert (n_d[parent] > 0).all()
    per_parent = np.bincount(parent, minlength=len(x))
    assert (per_parent >= np.floor(n_d)).all() and (per_parent <= np.ceil(n_d)).all()
    offset = d["positions"] - x[parent]
    axis = v[parent] / np.linalg.norm(v[parent], axis=1)[:, None]
    along = np.einsum("ij,ij->i", offset, axis)
    radial = np.linalg.norm(offset - along[:, None] * axis, axis=1)
    r_v = 0.5 * (scene.particle_mass / scene.rest_density) ** (1 / 3)
    assert (along >= -1e-12).all() and (along <= np.linalg.norm(v[parent], axis=1) * scene.time_step + 1e-12).all()
    assert (radial <= r_v * (1 + 1e-9)).all()
    lo, hi = scene.foam.lifetime
    assert (d["lifetimes"] >= lo).all() and (d["lifetimes"] < hi).all()
    want_kinds = classify(reference_potentials(x, v, scene)["neighbours"][parent], scene.foam)
    np.testing.assert_array_equal(d["kinds"], want_kinds)


def test_fluid_slower_than_the_kinetic_threshold_emits_nothing():
    """Stirred, but below speed[0] everywhere: the trapped-air and crest potentials pass their
    thresholds, the kinetic energy does not (the same stirring faster emits)."""
    scene = foam_scene(gravity=(0.0, 0.0, 0.0), speed=(0.5, 2.0))
    x, v = rng_state(scene, seed=9, speed=0.1)
    v *= 0.45 / np.linalg.norm(v, axis=1).max()
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(1)
    u = sim.foam_potentials()
    assert (u["wave_crest"] > scene.foam.wave_crest[0]).sum() > 0 or (u["trapped_air"] > 0).all()
    assert sim.n_diffuse == 0 and sim._core.foam_counts == (0, 0)
    fast = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v * 4)
    fast.step(1)
    assert fast.n_diffuse > 0


def test_each_class_moves_as_its_class():
    """Spray above the fluid, foam at its surface, bubbles inside: one step against the reference."""
    scene = foam_scene(trapped_air_rate=0.0, wave_crest_rate=0.0, buoyancy=3.0, drag=0.4)
    x, v = rng_state(scene, seed=3, speed=0.3)
    top = x[:, 1].max()
    xd = np.array([[0.1, top + 0.05, 0.1], [0.11, top + 0.002, 0.1], [0.06, 0.03, 0.06], [0.05, 0.04, 0.07],
                   [0.09, top - 0.004, 0.12]])
    vd = np.array([[0.3, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.2, -0.1, 0.0], [0.0, 0.5, 0.0]])
    life = np.array([1.0, 0.5, 0.7, 0.9, 1e-5])  # the last one's lifetime runs out in this step
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.set_diffuse(xd, vd, life, np.zeros(len(xd), dtype=np.int64))
    sim.step(1)
    want_x, want_v, want_kinds = reference_diffuse_step(xd, vd, x, v, scene)
    assert set(want_kinds[:4]) == {0, 1, 2}  # every class is in the case
    d = sim.diffuse()
    np.testing.assert_allclose(d["positions"], want_x[:4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(d["velocities"], want_v[:4], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(d["kinds"], want_kinds[:4])
    np.testing.assert_allclose(d["lifetimes"], life[:4] - scene.time_step, rtol=1e-12)


def test_spray_flies_ballistically_over_many_steps():
    """Spray far above the pool falls as a body in free flight under symplectic Euler:
    v_k = v_0 + g k dt, y_k = y_0 + v_0 k dt + g dt^2 k (k + 1) / 2."""
    scene = foam_scene(trapped_air_rate=0.0, wave_crest_rate=0.0, lifetime=(5.0, 5.0))
    sim = sphcore.Solver(scene, backend="cpu")
    y0, v0 = 0.25, 0.3
    sim.set_diffuse([[0.06, y0, 0.06]], [[0.0, v0, 0.1]], [5.0], [0])
    steps, dt, g = 60, scene.time_step, -9.81
    sim.step(steps)
    d = sim.diffuse()
    assert d["kinds"][0] == 0
    assert d["velocities"][0, 1] == pytest.approx(v0 + g * steps * dt, rel=1e-12)
    assert d["positions"][0, 1] == pytest.approx(y0 + v0 * steps * dt + g * dt * dt * steps * (steps + 1) / 2, rel=1e-12)
    assert d["positions"][0, 2] == pytest.approx(0.06 + 0.1 * steps * dt, rel=1e-12)
    assert d["lifetimes"][0] == pytest.approx(5.0 - steps * dt, rel=1e-12)


def test_all_vanish_after_their_lifetime_once_the_flow_is_calm():
    scene = foam_scene(gravity=(0.0, 0.0, 0.0), lifetime=(0.04, 0.08), speed=(1.0, 3.0))
    x, v = rng_state(scene, seed=4)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.advance(0.02)
    alive = sim.n_diffuse
    assert alive > 100
    sim.set_state(sim.positions, np.zeros_like(x))  # calm: nothing moves fast enough to emit
    emitted = sim._core.foam_counts[0]
    sim.advance(0.03)  # shorter than the shortest lifetime: the youngest still live
    assert sim._core.foam_counts[0] == emitted
    assert sim.n_diffuse > 0
    sim.advance(0.08 - 0.03 + 2 * scene.time_step)
    assert sim._core.foam_counts[0] == emitted and sim.n_diffuse == 0


def test_the_drop_of_drop_in_pool_sheds_no_foam_in_flight():
    """Its wave-crest thresholds sit above the curvature of the lattice-cut ball's corners."""
    scene = sphcore.load_scene("drop_in_pool")
    drop = scene.replace(blocks=scene.blocks[1:])
    sim = sphcore.Solver(drop, backend="cpu")
    sim.advance(0.08)
    assert sim.positions[:, 1].min() > scene.blocks[0].max[1] + scene.smoothing_radius  # still in flight
    assert sim._core.foam_counts[0] <= 5
    wide_open = sphcore.Solver(drop.replace(foam=Foam(wave_crest=(2.0, 8.0))), backend="cpu")
    wide_open.advance(0.08)
    assert wide_open._core.foam_counts[0] > 100  # the paper's thresholds: the corners count as crests


def test_the_capacity_bounds_the_count_and_counts_what_it_drops():
    scene = foam_scene(capacity=50)
    x, v = rng_state(scene, seed=5)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(3)
    emitted, dropped = sim._core.foam_counts
    assert sim.n_diffuse == 50 and emitted >= 50 and dropped > 0


def test_a_checkpoint_keeps_the_diffuse_particles(tmp_path):
    scene = foam_scene()
    x, v = rng_state(scene, seed=6)
    a = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    a.step(5)
    a.save(tmp_path / "c.npz")
    b = sphcore.Solver.load(tmp_path / "c.npz", backend="cpu")
    for s in (a, b):
        s.step(5)
    for k, want in a.diffuse().items():
        np.testing.assert_array_equal(b.diffuse()[k], want, err_msg=k)


def test_foam_off_costs_nothing_and_its_parameters_need_the_effect():
    plain = scene_from_toml(FOAM_TOML.replace('"viscosity", "foam"', '"viscosity"'))
    sim = sphcore.Solver(plain, backend="cpu")
    sim.step(2)
    assert sim.n_diffuse == 0 and sim.memory()["foam"] == 0 and "diffuse" not in sim.stats()
    with pytest.raises(ValueError, match="no foam"):
        sim.set_diffuse(np.zeros((0, 3)), np.zeros((0, 3)), [], [])
    with pytest.raises(SceneError, match=r"\[foam\] table belongs to the effect 'foam'"):
        plain.replace(foam=Foam(), effects=plain.effects)
    assert plain.replace(foam=Foam()).effects[-1] == "foam"  # replace() turns the effect on


@pytest.mark.parametrize("field, value, message", [
    ("trapped_air", (5.0, 5.0), r"foam.trapped_air' must be \[min, max\] with min >= 0 and min < max"),
    ("speed", (-1.0, 2.0), r"foam.speed'"),
    ("lifetime", (0.0, 1.0), r"foam.lifetime' must be \[min, max\] with min > 0"),
    ("drag", 1.5, r"foam.drag' must be in \[0, 1\]"),
    ("trapped_air_rate", -1.0, r"foam.trapped_air_rate' must be >= 0"),
    ("bubble_above", 3, r"foam.bubble_above' must be an integer in \[6, "),
    ("capacity", 0, r"foam.capacity' must be an integer in \[1, "),
    ("wave_crest", "high", r"foam.wave_crest' must be a list \[min, max\]"),
])
def test_bad_foam_parameters_are_refused_by_name(field, value, message):
    with pytest.raises(SceneError, match=message):
        foam_scene(**{field: value})


def test_diffuse_particles_are_classed_by_their_fluid_neighbours():
    """A stirred pool's diffuse particles after a step: each one's kind is its class by the fluid
    particles within h of it at the step's start (foam.hpp, Ihmsen sec. 5: spray below spray_below,
    bubble above bubble_above, foam between), counted here over all pairs: for the particles that
    lived through the step at their place before it, for those emitted in it at their parent's.
    DIFFUSE_KINDS names them in the core's numbering, and stats() counts them by those names."""
    assert DIFFUSE_KINDS == ("spray", "foam", "bubble")
    scene = foam_scene(trapped_air_rate=200.0, wave_crest_rate=200.0, lifetime=(1.0, 2.0))
    f, h2 = scene.foam, scene.smoothing_radius**2
    x, v = rng_state(scene, seed=10, speed=3.0)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(30)
    fluid_x, fluid_v, before = sim.positions, sim.velocities, sim.diffuse()
    sim.step(1)
    after = sim.diffuse()

    def neighbours(at):
        _, r2, _ = pair_geometry(at, fluid_x)
        return (r2 < h2).sum(axis=1)

    def names(count):
        return np.where(count < f.spray_below, "spray", np.where(count > f.bubble_above, "bubble", "foam"))

    # none is old enough to go in one step: the survivors come first, in their order
    m = len(before["positions"])
    assert (before["lifetimes"] > scene.time_step).all() and len(after["kinds"]) > m
    want = names(neighbours(before["positions"]))
    # the newly emitted move with their parent's velocity: which fluid particle is whose
    parent = np.array([np.flatnonzero((fluid_v == vd).all(axis=1))[0] for vd in after["velocities"][m:]])
    want = np.concatenate([want, names(neighbours(fluid_x[parent]))])
    np.testing.assert_array_equal(np.array(DIFFUSE_KINDS)[after["kinds"]], want)
    counts = {k: int((want == k).sum()) for k in DIFFUSE_KINDS}
    assert sim.stats()["diffuse"] == counts
    assert min(counts.values()) >= 10, counts  # every class is in the case


@pytest.mark.cuda
def test_cuda_emits_and_moves_the_same_diffuse_particles():
    scene = foam_scene()
    x, v = rng_state(scene, seed=7)
    cpu, gpu = cuda_pair(scene, positions=x, velocities=v)
    for s in (cpu, gpu):
        s.step(1)
    for k, want in cpu.foam_potentials().items():
        np.testing.assert_allclose(gpu.foam_potentials()[k], want, rtol=1e-12, atol=1e-15, err_msg=k)
    assert gpu._core.foam_counts == cpu._core.foam_counts
    for s in (cpu, gpu):
        s.step(30)
    assert gpu.n_diffuse == cpu.n_diffuse > 100
    for k, want in cpu.diffuse().items():
        np.testing.assert_allclose(gpu.diffuse()[k], want, rtol=0, atol=1e-9, err_msg=k)


@pytest.mark.cuda
def test_cuda_diffuse_particles_age_and_vanish_as_on_the_cpu():
    scene = foam_scene(gravity=(0.0, 0.0, 0.0), lifetime=(0.01, 0.02), speed=(1.0, 3.0), capacity=400)
    x, v = rng_state(scene, seed=8)
    counts = {}
    for backend in ("cpu", "cuda"):
        sim = sphcore.Solver(scene, backend=backend, positions=x, velocities=v)
        if backend == "cuda":
            assert_ran_on_cuda(sim)
        sim.advance(0.01)
        sim.set_state(sim.positions, np.zeros_like(x))
        before = sim.n_diffuse
        sim.advance(0.021)
        counts[backend] = (before, sim.n_diffuse, sim._core.foam_counts)
    assert counts["cuda"] == counts["cpu"] and counts["cpu"][1] == 0 and counts["cpu"][0] > 0
