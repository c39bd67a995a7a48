"""Errors are part of the API: every invalid scene field raises SceneError (a ValueError) whose
message names the field (and, where there is one, the allowed range); bad arrays raise ValueError
naming the array; bad backends, step counts and files say what is allowed."""

import math
import re
from importlib import resources

import numpy as np
import pytest

import sphcore
from sphcore import SceneError

NAN, INF = math.nan, math.inf


@pytest.fixture(scope="module")
def seed():
    return sphcore.load_scene("seed_cube")


def named(field):
    """Regex: the message names `field`, quoted as the validator does ('field' or field=value)."""
    return f"{re.escape(repr(field))}|\\b{re.escape(field)}="


# (changes to seed_cube, field the message must name, extra regex the message must match or None)
POSITIVE = ["rest_density", "gas_constant", "particle_mass", "smoothing_radius", "time_step"]
CASES = []
for f in POSITIVE:
    CASES += [({f: "1.0"}, f, "must be a number"), ({f: True}, f, "must be a number"), ({f: None}, f, "number"),
              ({f: 0.0}, f, "> 0"), ({f: -1.0}, f, "> 0"), ({f: NAN}, f, "finite"), ({f: INF}, f, "finite"),
              ({f: -INF}, f, "finite")]
CASES += [
    ({"viscosity": "3.5"}, "viscosity", "number"), ({"viscosity": -0.1}, "viscosity", ">= 0"),
    ({"viscosity": NAN}, "viscosity", "finite"), ({"viscosity": INF}, "viscosity", "finite"),
    ({"name": 3}, "name", "string"), ({"description": None}, "description", "string"),
    ({"precision": "float16"}, "precision", "float32, float64"), ({"precision": 32}, "precision", "float32"),
    ({"walls": 1}, "walls", "true or false"), ({"walls": "yes"}, "walls", "true or false"),
    ({"wall_damping": 0.5}, "wall_damping", r"\[-1, 0\]"), ({"wall_damping": -1.5}, "wall_damping", r"\[-1, 0\]"),
    ({"wall_damping": NAN}, "wall_damping", "finite"), ({"wall_damping": "x"}, "wall_damping", "number"),
    ({"jitter": -0.1}, "jitter", r"\[0, 0\.5\)"), ({"jitter": 0.5}, "jitter", r"\[0, 0\.5\)"),
    ({"jitter": NAN}, "jitter", "finite"), ({"jitter": "0.1"}, "jitter", "number"),
    ({"seed": -1}, "seed", ">= 0"), ({"seed": 1.5}, "seed", "integer"), ({"seed": True}, "seed", "integer"),
    ({"seed": "1"}, "seed", "integer"),
    # box
    ({"box_max": [0.6, 0.4, 0.6]}, "box_max", "box_min"), ({"box_max": [0.6, 0.7, 0.3]}, "box_max", "box_min"),
    ({"box_min": [0.4, 0.4, 0.6]}, "box_max", "box_min"),
    ({"box_min": [0.4, 0.4]}, "box_min", "3 numbers"), ({"box_max": 0.6}, "box_max", "3 numbers"),
    ({"box_min": [0.4, "a", 0.4]}, "box_min[1]", "number"), ({"box_max": [0.6, 0.7, INF]}, "box_max[2]", "finite"),
    ({"box_min": "abc"}, "box_min", "3 numbers"),
    ({"smoothing_radius": 1e-8}, "smoothing_radius", "grid cells"),
    # gravity
    ({"gravity": [0.0, -9.81]}, "gravity", "3 numbers"), ({"gravity": [0.0, NAN, 0.0]}, "gravity[1]", "finite"),
    ({"gravity": [0.0, "down", 0.0]}, "gravity[1]", "number"), ({"gravity": -9.81}, "gravity", "3 numbers"),
    # colours and light
    ({"water_color": [1.2, 0.5, 0.5]}, "water_color", r"\[0, 1\]"), ({"water_color": [0.2, -0.1, 0.5]}, "water_color", r"\[0, 1\]"),
    ({"water_color": [0.2, 0.6]}, "water_color", "3 numbers"), ({"water_color": [NAN, 0.6, 1.0]}, "water_color[0]", "finite"),
    ({"light": {"color": [2.0, 1.0, 1.0]}}, "light.color", r"\[0, 1\]"),
    ({"light": {"position": [0.0, 0.0]}}, "light.position", "3 numbers"),
    ({"light": {"position": [0.0, INF, 0.0]}}, "light.position[1]", "finite"),
    ({"light": {"intensity": 2.0}}, "light.intensity", "unknown field"),
    ({"light": 1.0}, "light", "table"),
    # camera
    ({"camera": {"fov_deg": 0.0}}, "camera.fov_deg", r"\(0, 180\)"), ({"camera": {"fov_deg": 180.0}}, "camera.fov_deg", r"\(0, 180\)"),
    ({"camera": {"fov_deg": NAN}}, "camera.fov_deg", "finite"), ({"camera": {"fov_deg": "wide"}}, "camera.fov_deg", "number"),
    ({"camera": {"near": 0.0}}, "camera.near", "> 0"), ({"camera": {"near": -1.0}}, "camera.near", "> 0"),
    ({"camera": {"near": 1.0, "far": 0.5}}, "camera.far", "camera.near"), ({"camera": {"far": INF}}, "camera.far", "finite"),
    ({"camera": {"position": [0.5, 0.5, 0.5], "target": [0.5, 0.5, 0.5]}}, "camera.target", "camera.position"),
    ({"camera": {"position": [0.5, 0.0, 0.5], "target": [0.5, 0.5, 0.5], "up": [0.0, 2.0, 0.0]}}, "camera.up", "parallel"),
    ({"camera": {"position": [1.0, 2.0]}}, "camera.position", "3 numbers"),
    ({"camera": {"up": [0.0, NAN, 0.0]}}, "camera.up[1]", "finite"),
    ({"camera": {"zoom": 2.0}}, "camera.zoom", "unknown field"),
    ({"camera": "front"}, "camera", "table"),
    # unknown top-level field (lists the allowed ones)
    ({"gas_const": 200.0}, "gas_const", "allowed fields: .*gas_constant"),
    ({"blocks_": []}, "blocks_", "unknown field"),
]
BLOCK = dict(min=[0.455, 0.5, 0.455], count=[10, 10, 10], spacing=0.01)
for change, field, extra in [
    ({"count": [0, 10, 10]}, "block[0].count[0]", ">= 1"), ({"count": [10, 1.5, 10]}, "block[0].count[1]", "integer"),
    ({"count": [10, 10]}, "block[0].count", "3 integers"), ({"count": [10, 10, True]}, "block[0].count[2]", "integer"),
    ({"count": [10, 10, -2]}, "block[0].count[2]", ">= 1"),
    ({"spacing": 0.0}, "block[0].spacing", "> 0"), ({"spacing": NAN}, "block[0].spacing", "finite"),
    ({"spacing": "0.01"}, "block[0].spacing", "number"),
    ({"min": [0.455, 0.5]}, "block[0].min", "3 numbers"), ({"min": [0.455, INF, 0.455]}, "block[0].min[1]", "finite"),
    ({"velocity": [0.0, NAN, 0.0]}, "block[0].velocity[1]", "finite"), ({"velocity": "up"}, "block[0].velocity", "3 numbers"),
    ({"colour": "blue"}, "block[0].colour", "unknown field"),
]:
    CASES.append(({"block": [{**BLOCK, **change}]}, field, extra))


@pytest.mark.parametrize("changes,field,extra", CASES, ids=[f"{c[1]}-{i}" for i, c in enumerate(CASES)])
def test_invalid_field_names_the_field(seed, changes, field, extra):
    with pytest.raises(SceneError, match=named(field)) as info:
        seed.replace(**changes)
    assert isinstance(info.value, ValueError)
    if extra:
        assert re.search(extra, str(info.value)), str(info.value)


def test_scene_error_is_a_value_error():
    assert issubclass(SceneError, ValueError)


def test_block_outside_the_box(seed):
    # 10 particles spaced 0.01 from x = 0.55 reach 0.64 > box_max 0.6
    with pytest.raises(SceneError, match=r"block\[0\].*outside the box"):
        seed.replace(block=[{**BLOCK, "min": [0.55, 0.5, 0.455]}])
    with pytest.raises(SceneError, match=r"block\[1\].*outside the box"):
        seed.replace(block=[BLOCK, {**BLOCK, "min": [0.455, 0.39, 0.455]}])
    # with walls off the box only bounds the grid: allowed
    assert seed.replace(walls=False, block=[{**BLOCK, "min": [0.55, 0.5, 0.455]}]).n_particles == 1000


@pytest.mark.parametrize("blocks", [[], ()])
def test_zero_blocks(seed, blocks):
    with pytest.raises(SceneError, match=r"at least one \[\[block\]\]"):
        seed.replace(block=blocks)


def test_block_lacking_a_field(seed):
    # the message names the block and the missing field
    with pytest.raises(SceneError, match=r"block\[0\].*spacing.*(missing)|block\[0\] lacks .*'spacing'"):
        seed.replace(block=[{"min": [0.5, 0.5, 0.5], "count": [1, 1, 1]}])
    with pytest.raises(SceneError, match=r"block\[1\].*count.*(missing)|block\[1\] lacks .*'count'"):
        seed.replace(block=[BLOCK, {"min": [0.5, 0.5, 0.5], "spacing": 0.01}])


def test_block_not_a_table(seed):
    with pytest.raises(SceneError, match=r"block(\[0\]'| 0) must be a table"):
        seed.replace(block=[3])
    with pytest.raises(SceneError, match=named("block")):
        seed.replace(block={"min": [0.5, 0.5, 0.5]})


def test_unknown_scene_name_lists_built_in_names():
    with pytest.raises(SceneError, match="unknown scene 'seed_cub'") as info:
        sphcore.load_scene("seed_cub")
    names = sphcore.scenes()
    assert {"seed_cube", "dam_break"} <= set(names)
    for n in names:
        assert n in str(info.value)


def test_missing_scene_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(SceneError, match="does not exist"):
        sphcore.load_scene(str(path))


def test_bad_toml_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text('name = "broken"\nrest_density = = 1000\n')
    with pytest.raises(SceneError, match="not a valid TOML file") as info:
        sphcore.load_scene(str(path))
    assert str(path) in str(info.value)
    path.write_bytes(b"name = \"\xff\xfe\"\n")
    with pytest.raises(SceneError, match="not a valid TOML"):
        sphcore.load_scene(str(path))


def test_invalid_field_in_toml_file_names_file_and_field(tmp_path):
    text = (resources.files("sphcore") / "scenes" / "seed_cube.toml").read_text() + "\n[camera]\nfov_deg = 45.0\n"
    for old, new, field in [("gas_constant = 200.0", "gas_constant = -200.0", "gas_constant"),
                            ("rest_density = 1000.0", "rest_density = nan", "rest_density"),
                            ("time_step = 0.0005", "time_step = inf", "time_step"),
                            ("wall_damping = -0.3", "wall_damping = '-0.3'", "wall_damping"),
                            ("fov_deg = 45.0", "fov_deg = 200.0", "camera.fov_deg"),
                            ("precision = \"float32\"", "precision = \"half\"", "precision"),
                            ("viscosity = 3.5", "viscosity = 3.5\nviscosityy = 1.0", "viscosityy")]:
        assert old in text
        path = tmp_path / f"bad_{field.replace('.', '_').replace('[', '').replace(']', '')}.toml"
        path.write_text(text.replace(old, new))
        with pytest.raises(SceneError, match=named(field)) as info:
            sphcore.load_scene(str(path))
        assert str(path) in str(info.value)


def test_invalid_block_in_toml_file_names_file_and_field(tmp_path):
    # as for the top-level fields above: a user loading a file must be told which file
    text = (resources.files("sphcore") / "scenes" / "seed_cube.toml").read_text()
    for old, new, field in [("spacing = 0.01", "spacing = -0.01", "block[0].spacing"),
                            ("count = [10, 10, 10]", "count = [10, 10]", "block[0].count"),
                            ("count = [10, 10, 10]", "count = [10, 10, 10]\nsize = 3", "block[0].size")]:
        assert old in text
        path = tmp_path / "bad_block.toml"
        path.write_text(text.replace(old, new))
        with pytest.raises(SceneError, match=named(field)) as info:
            sphcore.load_scene(str(path))
        assert str(path) in str(info.value), str(info.value)


# --- arrays -------------------------------------------------------------------------------------


@pytest.fixture(scope="module", params=["float32", "float64"])
def small(request):
    scene = sphcore.load_scene("seed_cube").replace(
        precision=request.param, block=[dict(min=[0.45, 0.45, 0.45], count=[3, 3, 3], spacing=0.01)])
    x, v = scene.initial_state()
    return scene, x, v


def bad_arrays(x):
    n = len(x)
    nan_row = x.copy(); nan_row[4, 1] = np.nan
    inf_row = x.copy(); inf_row[7, 2] = np.inf
    return [
        (x[:, :2], r"shape \(n, 3\)"), (x.reshape(-1), r"shape \(n, 3\)"), (x[:, :, None], r"shape \(n, 3\)"),
        (x.T, r"shape \(n, 3\)"), (np.zeros((0, 3)), "at least one particle"),
        ([[0.5, 0.5, 0.5], [0.5, 0.5]], "array of shape|shape"),
        (x.astype(str), "real numbers"), (x.astype(complex), "real numbers"), (x > 0.5, "real numbers"),
        (nan_row, "finite: particle 4"), (inf_row, "finite: particle 7"),
    ]


def test_bad_positions_to_solver(small):
    scene, x, v = small
    for bad, msg in bad_arrays(x):
        with pytest.raises(ValueError, match=msg) as info:
            sphcore.Solver(scene, backend="cpu", positions=bad)
        assert "positions" in str(info.value)


def test_bad_velocities_to_solver(small):
    scene, x, v = small
    for bad, msg in bad_arrays(v + 0.5):
        if "at least one" in msg:
            msg = "at least one particle|27 rows"
        with pytest.raises(ValueError, match=msg) as info:
            sphcore.Solver(scene, backend="cpu", positions=x, velocities=bad)
        assert "velocities" in str(info.value)
    with pytest.raises(ValueError, match="velocities must have 27 rows"):
        sphcore.Solver(scene, backend="cpu", positions=x, velocities=v[:-1])
    with pytest.raises(ValueError, match="velocities given without positions"):
        sphcore.Solver(scene, backend="cpu", velocities=v)


def test_bad_arrays_to_set_state(small):
    scene, x, v = small
    sim = sphcore.Solver(scene, backend="cpu")
    sim.step(2)
    before = sim.positions, sim.velocities
    for bad, msg in bad_arrays(x):
        with pytest.raises(ValueError, match=msg) as info:
            sim.set_state(bad, v)
        assert "positions" in str(info.value)
    for bad, msg in bad_arrays(v + 0.5):
        if "at least one" in msg:
            msg = "at least one particle|27 rows"
        with pytest.raises(ValueError, match=msg) as info:
            sim.set_state(x, bad)
        assert "velocities" in str(info.value)
    # a rejected state leaves the solver as it was
    np.testing.assert_array_equal(sim.positions, before[0])
    np.testing.assert_array_equal(sim.velocities, before[1])
    assert sim.n_particles == 27


def test_positions_outside_the_box_are_put_on_its_faces(small):
    scene, x, v = small
    out = x.copy()
    out[5] = [0.39, 0.5, 0.5]
    with pytest.warns(RuntimeWarning, match=r"1 particles started outside the box.*particle 5.*put on its faces"):
        sim = sphcore.Solver(scene, backend="cpu", positions=out)
    assert sim.positions[5, 0] == sim.positions.dtype.type(scene.box_min[0])
    sim = sphcore.Solver(scene, backend="cpu")
    out[7] = [0.5, 0.5, 9.0]
    with pytest.warns(RuntimeWarning, match=r"2 particles started outside.*particle 5"):
        sim.set_state(out, v)
    assert sim.positions[7, 2] <= scene.box_max[2] and sim.positions[5, 0] >= scene.box_min[0]
    # without walls, positions outside the box are fine
    sim = sphcore.Solver(scene.replace(walls=False), backend="cpu", positions=out)
    assert sim.positions[5, 0] == pytest.approx(0.39)


def test_values_that_overflow_the_solver_precision():
    # 1e39 is finite in float64 but not in float32: a float32 solver would hold inf
    scene = sphcore.load_scene("seed_cube").replace(
        precision="float32", walls=False, block=[dict(min=[0.45, 0.45, 0.45], count=[3, 3, 3], spacing=0.01)])
    x, v = scene.initial_state()
    big_v = v.copy(); big_v[2, 0] = 1e39
    with pytest.raises(ValueError, match="velocities"):
        sphcore.Solver(scene, backend="cpu", positions=x, velocities=big_v)
    big_x = x.copy(); big_x[3, 1] = -1e39
    with pytest.raises(ValueError, match="positions"):
        sphcore.Solver(scene, backend="cpu", positions=big_x)
    sim = sphcore.Solver(scene, backend="cpu")
    with pytest.raises(ValueError, match="velocities"):
        sim.set_state(x, big_v)


def test_unknown_backend_lists_the_allowed_ones(seed):
    for name in ("gpu", "CPU", "", "opencl"):
        with pytest.raises(ValueError, match=f"unknown backend {re.escape(repr(name))}") as info:
            sphcore.Solver(seed, backend=name)
        for allowed in ("cpu", "cuda", "auto"):
            assert allowed in str(info.value)


@pytest.mark.parametrize("n", [-1, 1.5, "3", True, None, np.float64(2.0)])
def test_bad_step_counts(small, n):
    scene, x, v = small
    sim = sphcore.Solver(scene, backend="cpu")
    with pytest.raises(ValueError, match=r"step\(n\).*integer >= 0"):
        sim.step(n)
    assert sim.steps == 0


def test_good_step_counts(small):
    scene, _, _ = small
    sim = sphcore.Solver(scene, backend="cpu")
    sim.step(0)
    sim.step(np.int64(2))
    sim.step()
    assert sim.steps == 3
