"""Effects (issue 6's mechanism): the scene's `effects` list, validated; the solver compiled for the
listed set, so that an effect left out costs nothing and changes nothing else; every reachable set
checked against the float64 reference, and on CUDA against the CPU backend."""

import itertools
import math

import numpy as np
import pytest

import sphcore
import sph_reference as ref
from sphcore.scene import EFFECTS, scene_from_toml
from helpers import DTYPE, TOL_X, base_scene, cuda_pair, initial_state, run_reference

PAIR_EFFECTS = ("viscosity", "artificial_viscosity", "xsph", "surface_tension")
PARAMS = {"viscosity": 3.5, "artificial_viscosity": 0.1, "xsph": 0.5, "surface_tension": 2.0}
# every subset of the pair effects: masks the force pass is compiled for
SUBSETS = [c for k in range(len(PAIR_EFFECTS) + 1) for c in itertools.combinations(PAIR_EFFECTS, k)]


def scene_with(effects, precision="float64", **changes):
    """The reference test's scene with exactly these pair effects (and gravity), each at PARAMS."""
    params = {e: (PARAMS[e] if e in effects else 0.0) for e in PAIR_EFFECTS}
    return base_scene(precision).replace(effects=("gravity",) + tuple(effects), **params, **changes)


# --- the scene field ---------------------------------------------------------------------------


def test_builtin_scenes_list_the_seed_effects():
    for name in ("seed_cube", "dam_break"):
        assert sphcore.load_scene(name).effects == ("gravity", "viscosity")


def test_effects_are_inferred_from_parameters_when_not_listed():
    text = sphcore.load_scene("seed_cube").to_toml()
    lines = [l for l in text.splitlines() if not l.startswith("effects")]
    s = scene_from_toml("\n".join(lines))
    assert s.effects == ("gravity", "viscosity")
    s = scene_from_toml("\n".join(l if not l.startswith("viscosity") else "viscosity = 0.0" for l in lines))
    assert s.effects == ("gravity",)


def test_effects_round_trip_through_toml_in_canonical_order():
    s = sphcore.load_scene("seed_cube").replace(effects=["xsph", "artificial_viscosity", "gravity", "viscosity"],
                                                artificial_viscosity=0.05, xsph=0.2)
    assert s.effects == ("gravity", "viscosity", "artificial_viscosity", "xsph")
    assert scene_from_toml(s.to_toml()) == s


def test_replace_adds_the_effects_it_turns_on_but_keeps_a_listed_one_at_zero():
    s = sphcore.load_scene("seed_cube")
    assert s.replace(artificial_viscosity=0.05).effects == ("gravity", "viscosity", "artificial_viscosity")
    assert s.replace(viscosity=0.0).effects == ("gravity", "viscosity")  # listed, coefficient 0
    assert s.replace(viscosity=0.0, effects=["gravity"]).effects == ("gravity",)


@pytest.mark.parametrize("effects, match", [
    ("viscosity", "must be a list"),
    (["gravity", "gravity", "viscosity"], "twice"),
    (["gravity", "viscosity", "magnetism"], "unknown effect 'magnetism'; allowed: gravity, viscosity"),
])
def test_bad_effect_lists_are_refused(effects, match):
    with pytest.raises(sphcore.SceneError, match=match):
        sphcore.load_scene("seed_cube").replace(effects=effects)


@pytest.mark.parametrize("effect", list(EFFECTS))
def test_a_parameter_of_an_effect_not_listed_is_refused(effect):
    param, _ = EFFECTS[effect]
    value = {"gravity": [0.0, -9.81, 0.0], "viscosity": 3.5, "artificial_viscosity": 0.05, "xsph": 0.3,
             "surface_tension": 1.0, "obstacles": [dict(shape="box", min=[0.4] * 3, max=[0.45] * 3)],
             "foam": {"lifetime": [1.0, 2.0]}}[effect]
    others = [e for e in EFFECTS if e != effect]
    s = sphcore.load_scene("seed_cube").replace(**{EFFECTS[e][0]: EFFECTS[e][1] for e in others})
    match = (r"the \[foam\] table belongs to the effect 'foam'" if effect == "foam"
             else f"field '{param}' = .* belongs to the effect '{effect}'")
    with pytest.raises(sphcore.SceneError, match=match):
        s.replace(effects=[], **{param: value})


# --- off means off ----------------------------------------------------------------------------


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_shear_without_viscosity_exchanges_no_momentum(precision):
    # Two particles side by side (0.5 h apart along y) sliding past each other along x, no gravity.
    # At the first step the pressure force lies along y, so along x only viscosity can act: listed,
    # it gives the analytic exchange; left out, none at all, to the last bit.
    s = base_scene(precision)
    h, m, mu, dt = s.smoothing_radius, s.particle_mass, s.viscosity, s.time_step
    x = np.array([[0.03, 0.03, 0.03], [0.03, 0.03 + 0.5 * h, 0.03]])
    u = 0.2
    v = np.array([[u, 0.0, 0.0], [-u, 0.0, 0.0]])
    off = sphcore.Solver(s.replace(effects=[], viscosity=0.0, gravity=[0.0, 0.0, 0.0]), backend="cpu",
                         positions=x, velocities=v)
    off.step(1)
    assert np.array_equal(off.velocities[:, 0], v[:, 0].astype(DTYPE[precision]))
    on = sphcore.Solver(s.replace(effects=["viscosity"], gravity=[0.0, 0.0, 0.0]), backend="cpu",
                        positions=x, velocities=v)
    on.step(1)
    r = 0.5 * h
    rho = m * 315.0 / (64.0 * math.pi * h**9) * (h**6 + (h * h - r * r) ** 3)
    lap = 45.0 / (math.pi * h**6) * (h - r)
    dvx = mu * m * (-2 * u) / rho * lap / rho * dt  # on particle 0, from v_j - v_i = -2u
    np.testing.assert_allclose(on.velocities[:, 0], [u + dvx, -u - dvx], rtol=1e-12 if precision == "float64" else 1e-5)
    assert abs(dvx) > 1e-3 * u


@pytest.mark.parametrize("effect", PAIR_EFFECTS)
def test_an_effect_listed_at_zero_gives_the_same_bits_as_left_out(effect):
    # the compiled-out term and the term with a zero coefficient round alike: the mask changes cost,
    # never results
    base = sphcore.load_scene("seed_cube").replace(**{effect: 0.0})
    listed = base.replace(effects=("gravity",) + PAIR_EFFECTS)
    left_out = base.replace(effects=[e for e in ("gravity",) + PAIR_EFFECTS if e != effect])
    a, b = sphcore.Solver(listed, backend="cpu"), sphcore.Solver(left_out, backend="cpu")
    a.step(60)
    b.step(60)
    assert np.array_equal(a.positions, b.positions) and np.array_equal(a.velocities, b.velocities)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("effects", SUBSETS, ids=lambda e: "+".join(e) or "none")
def test_every_effect_set_against_the_float64_reference(effects, precision):
    scene = scene_with(effects, precision)
    x0, v0 = initial_state(scene, seed=5)
    dt = DTYPE[precision]
    x0, v0 = x0.astype(dt).astype(np.float64), v0.astype(dt).astype(np.float64)
    sim = sphcore.Solver(scene, backend="cpu", positions=x0, velocities=v0)
    sim.step(8)
    x_ref, *_ = run_reference(x0, v0, ref.Params.of(scene), 8)
    L = max(scene.box_max)
    err = np.abs(sim.positions.astype(np.float64) - x_ref).max() / L
    assert err < TOL_X[precision], f"max |dx| / L = {err:.3g}"
    # and each listed effect is in play: the reference without it moves far more than the error
    for e in effects:
        x_alt, *_ = run_reference(x0, v0, ref.Params.of(scene.replace(**{e: 0.0})), 8)
        assert np.abs(x_alt - x_ref).max() / L > 5 * max(err, TOL_X["float64"]), e


@pytest.mark.cuda
@pytest.mark.parametrize("effects", SUBSETS, ids=lambda e: "+".join(e) or "none")
def test_cuda_matches_cpu_for_every_effect_set(effects):
    scene = sphcore.load_scene("seed_cube").replace(
        effects=("gravity",) + effects, **{e: (PARAMS[e] if e in effects else 0.0) for e in PAIR_EFFECTS})
    cpu, gpu = cuda_pair(scene)
    cpu.step(100)
    gpu.step(100)
    assert np.abs(gpu.positions - cpu.positions).max() < 1e-5


def test_the_core_refuses_an_effect_mask_it_was_not_built_for():
    cfg = sphcore.solver._config(sphcore.load_scene("seed_cube"))
    cfg.effects = 1 << 10
    x = np.full((1, 3), 0.5, dtype=np.float32)
    with pytest.raises(ValueError, match="unknown effects"):
        sphcore._core.make_solver(cfg, "cpu", "float32", x, x)
