"""The scene field table (sphcore/scene_fields.py): each field declared once, and everything that
knows a field generated from it: the dataclasses, the validation, the schema text and --help, the
core's parameters. The C++ defaults (SceneConfig, FoamConfig) are the table's."""

import dataclasses
import inspect
import math
import re

import numpy as np
import pytest

import sphcore
from sphcore import _core, run
from sphcore import scene as scene_module
from sphcore import scene_fields as sf
from sphcore.scene import Block, Camera, Dfsph, Foam, Light, Scene, WaterLook


def default_scene() -> Scene:
    """Every field at the table's default (a scene needs one block: one particle)."""
    return Scene(blocks=(Block(min=(0.5, 0.5, 0.5), count=(1, 1, 1), spacing=0.01),))


def core_value(c, path):
    for part in path.split("."):
        c = getattr(c, part)
    return c


def same(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    return a == b


# --- the C++ defaults are the table's ------------------------------------------------------------


def test_the_cpp_scene_config_defaults_are_the_tables():
    """For every field that feeds the core, SceneConfig()'s default (through the bindings) is the
    table's default converted as the solver converts it."""
    fed = sphcore.solver._config(default_scene())
    cpp = _core.SceneConfig()
    checked = []
    for f in sf.core_fields():
        if not f.core or f.table == "foam":
            continue
        assert same(core_value(cpp, f.core), core_value(fed, f.core)), (
            f"field '{f.name}': the table's default {f.default!r} feeds SceneConfig.{f.core} = "
            f"{core_value(fed, f.core)!r}, but SceneConfig() has {core_value(cpp, f.core)!r} (params.hpp)")
        checked.append(f.core)
    # and the mask's bits: the default scene's effects, pressure force and walls
    assert fed.effects == cpp.effects
    assert len(checked) >= 25


@pytest.mark.parametrize("config", ["FoamConfig()", "SceneConfig().foam"])
def test_the_cpp_foam_defaults_are_the_tables(config):
    cpp = _core.FoamConfig() if config == "FoamConfig()" else _core.SceneConfig().foam
    for f in sf.fields_of("foam"):
        leaf = f.core.removeprefix("foam.")
        assert same(getattr(cpp, leaf), f.default), (f.name, getattr(cpp, leaf), f.default)
    assert same([getattr(Foam().to_core(), f.leaf) for f in sf.fields_of("foam")],
                [getattr(cpp, f.leaf) for f in sf.fields_of("foam")])


def test_every_core_parameter_is_fed_by_a_field():
    """A SceneConfig or FoamConfig attribute the bindings expose that no field feeds would be a default
    no scene can change (and that this test could not compare)."""
    def attributes(obj):
        return {a for a in dir(obj) if not a.startswith("_")}
    fed = {f.core for f in sf.FIELDS if f.core}
    # sampled on the obstacles' surfaces, whose each is, and the moving ones' keyframes (solver.py)
    solver_made = {"boundary_particles", "boundary_obstacle", "motion_path"}
    assert attributes(_core.SceneConfig()) - {"foam"} == {c for c in fed if not c.startswith("foam.")} | solver_made
    assert attributes(_core.FoamConfig()) == {c.removeprefix("foam.") for c in fed if c.startswith("foam.")}


def test_the_pressure_solver_feeds_the_core_through_its_field_alone():
    f = sf.field("pressure_solver")
    base = sphcore.load_scene("seed_cube")
    fed = {v: core_value(sphcore.solver._config(base.replace(pressure_solver=v)), f.core) for v in f.type.choices}
    assert len(set(map(repr, fed.values()))) == len(f.type.choices)
    assert all(fed[v] == (f.to_core(v, base) if f.to_core else v) for v in f.type.choices)
    assert [g.name for g in sf.FIELDS if g.core == f.core] == ["pressure_solver"]


# --- the dataclasses ----------------------------------------------------------------------------


@pytest.mark.parametrize("cls, table", [(Scene, ""), (Dfsph, "dfsph"), (Foam, "foam"), (WaterLook, "water_look"),
                                        (Camera, "camera"), (Light, "light"), (Block, "block")])
def test_the_dataclasses_have_the_tables_fields_and_defaults(cls, table):
    fields = dataclasses.fields(cls)
    assert [g.name for g in fields] == [f.attr for f in sf.fields_of(table)]
    for g, f in zip(fields, sf.fields_of(table)):
        if isinstance(f.type, sf.Table):
            assert (g.default is None) if f.type.optional else (g.default_factory is f.type.cls)
        elif f.default is sf.REQUIRED:
            assert g.default is dataclasses.MISSING and g.default_factory is dataclasses.MISSING
        else:
            assert g.default == f.default, f.name


def test_a_default_scene_holds_the_tables_defaults():
    s = default_scene()
    for f in sf.FIELDS:
        if f.table in ("", "dfsph", "camera", "light", "water_look") and f.default is not sf.REQUIRED \
                and not isinstance(f.type, sf.Table) and f.name not in ("effects", "block"):
            obj = getattr(s, f.table) if f.table else s
            assert same(getattr(obj, f.attr), f.default), f.name
    assert s.effects == ("gravity", "viscosity")  # inferred: the parameters that are not off


# --- the effects come from the core -------------------------------------------------------------


def test_the_effects_are_the_cores_list_each_with_its_parameter_field():
    names = [name for name, _ in _core.EFFECTS]
    assert list(sf.EFFECTS) == names == list(scene_module.EFFECTS)
    assert names[:2] == ["gravity", "viscosity"]
    for name, bit in _core.EFFECTS:
        param, off = sf.EFFECTS[name]
        (f,) = [f for f in sf.FIELDS if f.effect == name]
        assert (f.attr, f.off) == (param, off)
        assert _core.EFFECT_BITS.get(name, 0) == bit
    # one bit each, distinct; the pressure force's form is a bit of the same mask, not an effect
    bits = [bit for _, bit in _core.EFFECTS if bit]
    assert len(set(bits)) == len(bits) and all(b & (b - 1) == 0 for b in bits)
    assert "monaghan_pressure" in _core.EFFECT_BITS and "monaghan_pressure" not in sf.EFFECTS


# --- validation generated from the table ----------------------------------------------------------


def bad_values(f):
    """Values the field's type refuses (None where there is none to try)."""
    t = f.type
    if isinstance(t, sf.Number):
        out = ["x", math.nan, True]
        for b in t.bounds:
            out += [b.lo if b.lo_open else b.lo - 1.0] + ([b.hi if b.hi_open else b.hi + 1.0] if math.isfinite(b.hi) else [])
        return out
    if isinstance(t, sf.Integer):
        return [1.5, True, "3", t.lo - 1] + ([t.hi + 1] if t.hi is not None else [])
    if isinstance(t, sf.Choice):
        return ["no_such_value", 3]
    if isinstance(t, sf.Bool):
        return ["yes", 1]
    if isinstance(t, sf.String):
        return [3, None]
    if isinstance(t, sf.Vec3):
        return [[1.0, 2.0], "abc", [0.0, math.inf, 0.0]] + ([[-1.0, 0.5, 0.5]] if t.lo is not None else [])
    if isinstance(t, sf.Interval):
        return [[2.0, 1.0], "high", [-1.0, 1.0]]
    if isinstance(t, sf.Count3):
        return [[0, 1, 1], [1, 1], [1, 1.5, 1]]
    return []


CHECKED = [(f, v) for f in sf.FIELDS if f.table in ("", "dfsph", "foam", "camera", "light", "water_look")
           for v in bad_values(f)]


@pytest.mark.parametrize("f, value", CHECKED, ids=[f"{f.name}-{i}" for i, (f, _) in enumerate(CHECKED)])
def test_every_field_refuses_what_its_type_does_not_allow(f, value):
    base = sphcore.load_scene("seed_cube")
    if f.table:
        change = {f.table: {f.leaf: value}}
        if f.table == "foam":
            change["effects"] = ["gravity", "viscosity", "foam"]
    else:
        change = {f.attr: value}
    with pytest.raises(sphcore.SceneError, match=f"'{f.name}(\\[\\d\\])?'") as e:
        base.replace(**change)
    assert isinstance(e.value, ValueError)


def test_a_block_field_is_named_by_its_block():
    base = sphcore.load_scene("seed_cube")
    block = dict(min=[0.455, 0.5, 0.455], count=[2, 2, 2], spacing=0.01)
    for f in sf.fields_of("block"):
        for value in bad_values(f):
            with pytest.raises(sphcore.SceneError, match=f"'block\\[1\\]\\.{f.leaf}(\\[\\d\\])?'"):
                base.replace(block=[block, {**block, f.leaf: value}])
    with pytest.raises(sphcore.SceneError, match="block\\[0\\] lacks the field 'spacing' \\(a block needs min, count and spacing\\)"):
        base.replace(block=[dict(min=[0.5] * 3, count=[1, 1, 1])])


def test_good_values_pass_and_are_converted():
    s = sphcore.load_scene("seed_cube").replace(rest_density=998, check_every=np.int64(5), gravity=[0, -10, 0],
                                                 dfsph={"max_iterations": np.int32(7)})
    assert s.rest_density == 998.0 and isinstance(s.rest_density, float)
    assert s.check_every == 5 and type(s.check_every) is int
    assert s.gravity == (0.0, -10.0, 0.0) and all(isinstance(g, float) for g in s.gravity)
    assert s.dfsph.max_iterations == 7 and type(s.dfsph.max_iterations) is int


def test_the_rules_that_relate_fields_are_named_checks():
    names = [rule.__name__ for rule in scene_module._RULES]
    assert len(names) == len(set(names)) >= 10
    for rule in scene_module._RULES:  # each a short function
        assert len(inspect.getsource(rule).splitlines()) <= 25, rule.__name__


# --- the schema text and --help ----------------------------------------------------------------


def test_the_schema_text_has_every_field_with_its_range_and_default():
    text = sf.schema_text()
    for f in sf.FIELDS:
        key = f"[{f.name}]" if isinstance(f.type, sf.Table) else (
            f"[[{f.name}]]" if f.name in ("block", "obstacle", "panel") else f.leaf)
        assert f"\n{'    ' * (1 + f.name.count('.'))}{key} " in "\n" + text or \
            f"\n{'    ' * (1 + f.name.count('.'))}{key}\n" in "\n" + text, f.name
    assert "gas_constant               a number > 0 [m^2/s^2] (default 200)" in text
    flat = " ".join(text.split())
    assert '"clamp", "analytic", "particles" ("seed": the old name of "clamp") (default "clamp")' in flat
    assert '"average" or "monaghan" ("seed": the old name of "average") (default "average")' in flat
    assert "jitter a number in [0, 0.5) (default 0)" in flat and "an integer in [1, 2^31] (default 100)" in flat
    for name in sf.EFFECTS:
        assert f'"{name}"' in text


def test_the_scene_docstring_and_help_are_the_schema_text():
    assert scene_module.__doc__.endswith(sf.schema_text())
    help_text = run.build_parser().format_help()
    for line in sf.schema_text().splitlines():
        assert line in help_text


def test_no_measurement_or_date_in_the_schema():
    text = sf.schema_text()
    assert not re.search(r"\b20\d\d-\d\d-\d\d\b|\blog \d|\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)[0-9a-f]{7,40}\b|measured", text)
