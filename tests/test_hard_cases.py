"""The hard-case suite (sphcore.hardcases) on both backends: each case runs its steps (5,000, or
100,000 for the resting tank) and stays finite, inside the box, below the energy the initial state
can release, and within its density-error bound. Cases the seed's model does not pass yet carry
their reason in hardcases.CASES and are reported by bench/stability.py."""

import types

import pytest

import sphcore
from helpers import assert_ran_on_cuda, cuda_pair
from sphcore.hardcases import CASES, run_case

STABLE = [c for c in CASES if c.open_problem is None]


@pytest.mark.parametrize("backend", ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)])
@pytest.mark.parametrize("case", STABLE, ids=[c.name for c in STABLE])
def test_hard_case_stays_stable(case, backend):
    result = run_case(case, backend)
    assert result["steps"] == case.steps
    assert result["backend"] == backend
    if backend == "cuda":
        assert_ran_on_cuda(types.SimpleNamespace(backend=result["backend"], step_layout=result["step_layout"]))


def test_stiff_eos_with_the_seed_step_fails_clearly_before_running():
    stiff = sphcore.load_scene("seed_cube").replace(gas_constant=200.0 * 100)
    with pytest.raises(sphcore.SceneError, match=r"time_step.*CFL limit.*5\.657e-05.*adaptive"):
        sphcore.Solver(stiff, backend="cpu")
    with pytest.warns(RuntimeWarning, match="CFL limit"):
        sphcore.Solver(stiff.replace(dt_check="warn"), backend="cpu")
    with pytest.raises(sphcore.SceneError, match="viscous limit"):
        sphcore.Solver(sphcore.load_scene("seed_cube").replace(viscosity=350.0), backend="cpu")


@pytest.mark.parametrize("backend", ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)])
def test_adaptive_steps_respect_every_limit_and_land_on_output_times(backend):
    scene = sphcore.load_scene("seed_cube").replace(time_stepping="adaptive", gas_constant=800.0)
    sim = sphcore.Solver(scene, backend=backend)
    h, c = scene.smoothing_radius, 800.0 ** 0.5
    for frame in range(1, 31):
        sim.advance(1 / 60)
        assert sim.time == pytest.approx(frame / 60, abs=1e-12)  # lands on the output time
        s = sim.stats()
        assert 0 < s["dt"] <= scene.time_step
        if s["dt_limit"] != "output time":  # a full step: within the CFL limit of the speeds it saw
            assert s["dt"] <= scene.cfl_factor * h / c * (1 + 1e-6)
    assert sim.stats()["finite"]


@pytest.mark.cuda
def test_adaptive_parity_cuda_cpu():
    import numpy as np

    scene = sphcore.load_scene("seed_cube").replace(time_stepping="adaptive", gas_constant=800.0)
    cpu, gpu = cuda_pair(scene)
    for sim in (cpu, gpu):
        sim.step(150)
        sim.advance(0.01)
    assert gpu.steps == cpu.steps and gpu.time == cpu.time
    np.testing.assert_array_equal(gpu.positions, cpu.positions)  # bit-identical, dt included


def test_coincident_particles_are_nudged_apart_deterministically():
    import numpy as np

    scene = sphcore.load_scene("seed_cube")
    x, _ = scene.initial_state()
    x[:100] = x[555]
    with pytest.warns(RuntimeWarning, match="100 particles shared a position"):
        a = sphcore.Solver(scene, backend="cpu", positions=x)
    with pytest.warns(RuntimeWarning):
        b = sphcore.Solver(scene, backend="cpu", positions=x)
    xa = a.positions.astype(np.float64)
    np.testing.assert_array_equal(xa, b.positions)  # deterministic
    assert len(np.unique(xa, axis=0)) == len(xa)  # no two left at one point
    assert np.abs(xa[:100] - x[555]).max() < 1e-3 * scene.smoothing_radius * 5  # tiny
    kept = sphcore.Solver(scene.replace(separate_coincident=False), backend="cpu", positions=x)
    assert len(np.unique(kept.positions, axis=0)) == len(x) - 100  # 101 at one point
