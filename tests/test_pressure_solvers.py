"""The pressure solvers as strategies (cpp/include/sphcore/pressure_solver.hpp): one registry in the
core, which the scene's choices and the bindings follow; each solver's passes run only where it is
the scene's (the WCSPH step carries no DFSPH state, on either backend)."""

import pytest

import sphcore
from sphcore import _core
from sphcore.scene import PRESSURE_SOLVERS


def test_the_scene_offers_exactly_the_core_registry():
    assert list(_core.PRESSURE_SOLVERS) == list(PRESSURE_SOLVERS) == ["wcsph", "dfsph"]


def test_the_core_default_is_the_equation_of_state():
    assert _core.SceneConfig().pressure_solver == "wcsph"


@pytest.mark.parametrize("name", ["wcsph", "dfsph"])
def test_each_registered_name_round_trips_through_the_core(name):
    c = _core.SceneConfig()
    c.pressure_solver = name
    assert c.pressure_solver == name


def test_an_unknown_solver_is_refused_by_the_core_naming_the_field_and_the_choices():
    c = _core.SceneConfig()
    with pytest.raises(ValueError, match=r"field 'pressure_solver' = 'iisph': expected one of 'wcsph', 'dfsph'"):
        c.pressure_solver = "iisph"
    assert c.pressure_solver == "wcsph"  # unchanged


def _memory(solver_name: str, backend: str = "cpu") -> dict[str, int]:
    scene = sphcore.load_scene("seed_cube").replace(pressure_solver=solver_name)
    return dict(sphcore.Solver(scene, backend=backend).memory())


def test_the_equation_of_state_step_holds_no_solver_state():
    """State bytes: the 15 per-particle values of every step (id order x, v; cell order x, v, rho,
    1/rho, p), and with DFSPH its predicted v* and u (6) and its own 9 (alpha, gs, k, kappa, kappa_v
    in cell order, the two warm starts in id order)."""
    n = 1000
    wcsph, dfsph = _memory("wcsph")["state"], _memory("dfsph")["state"]
    real = 4  # seed_cube is float32
    assert wcsph == n * 15 * real
    assert dfsph == n * (15 + 6 + 9) * real
