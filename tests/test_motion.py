"""Prescribed motion (cpp/include/sphcore/motion.hpp, sphcore/motion.py): the core's pose of each
kind against the NumPy float64 reference, its rates against finite differences of its pose, the
ramp's smooth start, the path's clamped ends and its angles' convention (a mesh's rotation), the
core's trigonometry against mpmath, and the scene's motion tables and their errors."""

import math
import re

import mpmath
import numpy as np
import pytest

import sphcore
from sphcore import _core, geometry
from sphcore import motion as M
from sphcore.scene import scene_from_toml

# one of each kind, with the optional fields set (a tilted axis, a phase, a late start, a ramp)
SINUSOID = M.Sinusoid(axis=(1.0, 0.0, 0.5), amplitude=0.05, period=1.3, phase=20.0, start=0.5, ramp=2.0)
FLAP = M.Rotation(axis=(0.0, 0.0, 1.0), pivot=(0.1, 0.0, 0.3), amplitude=15.0, period=2.0, phase=10.0, ramp=1.0)
STIRRER = M.Rotation(axis=(1.0, 1.0, 0.0), pivot=(0.4, 0.2, 0.3), rate=-90.0, start=0.2, ramp=1.0)
PATH = M.Path(times=(0.0, 1.0, 2.5, 3.0), positions=((0.0, 0.0, 0.0), (0.1, 0.0, -0.05), (0.1, 0.2, 0.0), (0.0, 0.2, 0.0)),
              angles=((0.0, 0.0, 0.0), (30.0, -20.0, 45.0), (400.0, 10.0, -700.0), (400.0, 10.0, -650.0)),
              pivot=(0.5, 0.5, 0.5))
GATE = M.Lift(speed=0.3, distance=0.2, start=0.1, ramp=0.3)
MOTIONS = {"sinusoid": SINUSOID, "flap": FLAP, "stirrer": STIRRER, "path": PATH, "lift": GATE}

# before, during and long after each start: uniform, a few random, and large times
TIMES = np.concatenate([np.linspace(-1.0, 6.0, 1401), np.random.default_rng(3).uniform(0.0, 50.0, 300),
                        [1e3 + 0.123, 4.56e4, 1e5 + 0.77, 3.3e6]])


def core_pose(motion, t):
    core, rows = motion.to_core()
    return _core.body_pose(core, rows, t)


@pytest.mark.parametrize("name", MOTIONS)
def test_core_pose_matches_the_numpy_reference(name):
    motion = MOTIONS[name]
    got, want = core_pose(motion, TIMES), motion.pose(TIMES)
    for what, g, w in zip(("R", "d", "v", "omega"), got, want):
        assert g.shape == w.shape
        scale = max(1.0, float(np.abs(w).max()))
        assert np.abs(g - w).max() <= 1e-14 * scale, (name, what, float(np.abs(g - w).max()))
    # one time, as a scalar: the same pose
    for g, w in zip(core_pose(motion, 1.7), core_pose(motion, np.array([1.7]))):
        assert g.shape == w.shape[1:] and np.array_equal(g, w[0])


def skew_part(m):
    return np.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1) / 2


@pytest.mark.parametrize("name", MOTIONS)
def test_rates_are_the_derivatives_of_the_pose(name):
    """d' by centred differences of d, and omega from R' R^T = [omega]x, at times away from the
    instants where the velocity may jump (starts, keyframes, the lift's stop)."""
    motion, h = MOTIONS[name], 1e-6
    t = np.array([0.31, 0.77, 1.23, 1.9, 2.2, 2.71, 3.6, 5.05])
    r, d, v, omega = core_pose(motion, t)
    rp, dp, _, _ = core_pose(motion, t + h)
    rm, dm, _, _ = core_pose(motion, t - h)
    np.testing.assert_allclose(v, (dp - dm) / (2 * h), atol=1e-7)
    w = skew_part((rp - rm) / (2 * h) @ np.swapaxes(r, -1, -2))
    np.testing.assert_allclose(omega, w, atol=1e-6)
    assert np.abs(v).max() + np.abs(omega).max() > 0.01  # these times are in motion
    # and a body point's velocity (motion.points: omega x R (x0 - c) + d') is its position's derivative
    x0 = np.array([[0.9, 0.1, -0.4], [0.2, 0.6, 0.35]])
    for ti in t:
        _, vel = M.points(motion, x0, ti)
        xp, _ = M.points(motion, x0, ti + h)
        xm, _ = M.points(motion, x0, ti - h)
        np.testing.assert_allclose(vel, (xp - xm) / (2 * h), atol=1e-6)


def test_rotation_matrices_are_rotations():
    for motion in MOTIONS.values():
        r = core_pose(motion, TIMES)[0]
        np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=2e-15)
        np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=2e-15)


def test_a_ramped_sinusoid_starts_from_rest_and_is_c1():
    m, eps = SINUSOID, 1e-9
    start, ramp_end = m.start, m.start + m.ramp
    axis = np.array(m.axis) / np.linalg.norm(m.axis)
    _, d, v, _ = core_pose(m, np.array([-1.0, 0.0, start - eps, start, start + eps]))
    assert np.array_equal(d[:4], np.zeros((4, 3))) and np.array_equal(v[:4], np.zeros((4, 3)))  # at rest, at 0
    assert np.abs(d[4]).max() < 1e-20 and np.abs(v[4]).max() < 1e-8  # leaves with zero slope
    # the velocity is continuous where the ramp ends, and so is its slope's jump-free derivative
    _, d, v, _ = core_pose(m, np.array([ramp_end - eps, ramp_end, ramp_end + eps]))
    assert np.abs(v[2] - v[0]).max() < 1e-7 and np.abs(d[2] - d[0]).max() < 1e-9
    # after the ramp: the full sinusoid, from the formula
    t = start + m.ramp + 0.4
    want = m.amplitude * math.sin(2 * math.pi * (t - start) / m.period + math.radians(m.phase)) * axis
    np.testing.assert_allclose(core_pose(m, t)[1], want, atol=1e-15)
    # the acceleration stays bounded across the start (C1: no jump in velocity, so no impulse)
    t = start + np.array([-2e-4, -1e-4, 1e-4, 2e-4])
    a = np.diff(core_pose(m, t)[2], axis=0) / np.diff(t)[:, None]
    assert np.abs(a).max() < 0.5
    # without a ramp the piston starts at full speed (and with a phase, away from its scene position)
    sharp = M.Sinusoid(axis=(1.0, 0.0, 0.0), amplitude=0.05, period=1.3, phase=30.0, start=0.5)
    _, d, v, _ = core_pose(sharp, np.array([0.2, 0.5]))
    np.testing.assert_allclose(d[:, 0], 0.05 * math.sin(math.radians(30.0)), rtol=1e-15)
    assert v[0, 0] == 0 and v[1, 0] == pytest.approx(0.05 * 2 * math.pi / 1.3 * math.cos(math.radians(30)), rel=1e-14)


def test_rotation_at_a_rate_turns_by_the_rate_and_the_ramp_travel():
    m = M.Rotation(axis=(0.0, 1.0, 0.0), pivot=(0.0, 0.0, 0.0), rate=45.0, start=1.0, ramp=2.0)
    # after the ramp the angle is rate (s - ramp / 2): at s = 9 s, 45 * 8 = 360 degrees: a whole turn
    r, _, _, omega = core_pose(m, 10.0)
    np.testing.assert_allclose(r, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(omega, [0.0, math.radians(45.0), 0.0], rtol=1e-15)
    r, _, _, omega = core_pose(m, 3.0 + 1.0)  # 45 * 2 = 90 degrees about y: x goes to -z
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 0.0, -1.0], atol=1e-15)
    r, _, _, omega = core_pose(m, 0.5)
    assert np.array_equal(r, np.eye(3)) and np.array_equal(omega, np.zeros(3))


def test_path_clamps_at_its_ends_and_keyframes_follow_the_mesh_rotation():
    m = PATH
    before, first = core_pose(m, np.array([-5.0, -0.1])), core_pose(m, 0.0)
    after = core_pose(m, np.array([3.0, 3.5, 1e6]))
    for got in (before, after):
        assert np.array_equal(got[2], np.zeros_like(got[2])) and np.array_equal(got[3], np.zeros_like(got[3]))
    np.testing.assert_array_equal(before[0], np.broadcast_to(first[0], (2, 3, 3)))
    np.testing.assert_array_equal(before[1], np.broadcast_to(m.positions[0], (2, 3)))
    np.testing.assert_array_equal(after[1], np.broadcast_to(m.positions[-1], (3, 3)))
    for t, position, angles in zip(m.times, m.positions, m.angles):
        r, d, _, _ = core_pose(m, t)
        np.testing.assert_allclose(r, geometry.rotation_matrix(angles), atol=1e-15)
        np.testing.assert_allclose(d, position, atol=1e-17)
    # halfway along the first segment: halfway in position and in each angle
    r, d, v, _ = core_pose(m, 0.5)
    np.testing.assert_allclose(d, [0.05, 0.0, -0.025], atol=1e-17)
    np.testing.assert_allclose(v, [0.1, 0.0, -0.05], atol=1e-16)
    np.testing.assert_allclose(r, geometry.rotation_matrix((15.0, -10.0, 22.5)), atol=1e-15)


def test_lift_starts_at_its_time_and_stops_after_its_distance():
    m = M.Lift(speed=0.5, start=1.0, distance=0.2)
    _, d, v, _ = core_pose(m, np.array([0.0, 1.0, 1.2, 1.45, 1.5, 9.0]))
    np.testing.assert_allclose(d[:, 1], [0.0, 0.0, 0.1, 0.2, 0.2, 0.2], atol=1e-16)
    np.testing.assert_array_equal(v[:, 1], [0.0, 0.5, 0.5, 0.0, 0.0, 0.0])
    assert np.array_equal(d[:, [0, 2]], np.zeros((6, 2)))
    endless = M.Lift(speed=0.5, axis=(0.0, 0.0, -2.0))
    np.testing.assert_allclose(core_pose(endless, 100.0)[1], [0.0, 0.0, -50.0], rtol=1e-15)


def test_the_core_trigonometry_is_within_an_ulp_of_mpmath():
    rng = np.random.default_rng(7)
    degrees = np.concatenate([rng.uniform(-r, r, 300) for r in (1.0, 90.0, 360.0, 1e5, 1e9, 1e13, 4e15)]
                             + [45.0 * np.arange(-12, 13) + rng.uniform(-1e-7, 1e-7, 25), [0.0, 30.0, 60.0, -135.0]])
    s, c = _core.probe_sin_cos_deg(degrees)
    mpmath.mp.prec = 256  # the angle's radians exactly enough for 4e15 degrees
    worst = 0.0
    for a, sa, ca in zip(degrees, s, c):
        x = mpmath.mpf(float(a)) * mpmath.pi / 180
        for got, want in ((sa, mpmath.sin(x)), (ca, mpmath.cos(x))):
            # in ulps of the correctly rounded value; where that is zero to mpmath's precision (sin of a
            # multiple of 180 degrees, which the core gives exactly), against that precision
            want = float(want)
            worst = max(worst, float(abs(mpmath.mpf(float(got)) - want) / max(np.spacing(abs(want)), 1e-40)))
    assert worst <= 1.0
    # and NumPy's, of the angle reduced exactly, agrees to 1e-15 (relative or absolute)
    r = np.remainder(degrees, 360.0)
    x = np.radians(np.where(r >= 180.0, r - 360.0, r))
    np.testing.assert_allclose(s, np.sin(x), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(c, np.cos(x), rtol=1e-15, atol=1e-15)


def test_core_motions_share_one_keyframe_table():
    other = M.Path(times=(1.0, 2.0), positions=((0.0, 0.0, 0.0), (0.0, -1.0, 0.0)))
    cores, rows = M.core_motions([None, PATH, SINUSOID, other])
    assert rows.shape == (6, _core.PATH_COLUMNS)
    assert [m.kind for m in cores] == [_core.MOTION_NONE, _core.MOTION_PATH, _core.MOTION_SINUSOID, _core.MOTION_PATH]
    assert (cores[1].path_first, cores[1].path_rows, cores[3].path_first, cores[3].path_rows) == (0, 4, 4, 2)
    for core, motion in ((cores[1], PATH), (cores[3], other)):
        for g, w in zip(_core.body_pose(core, rows, TIMES), motion.pose(TIMES)):
            assert np.abs(g - w).max() <= 1e-14 * max(1.0, float(np.abs(w).max()))
    r, d, v, omega = _core.body_pose(cores[0], rows, 2.0)  # none: at rest
    assert np.array_equal(r, np.eye(3)) and not d.any() and not v.any() and not omega.any()
    with pytest.raises(ValueError, match="do not lie in the path's 4 rows"):
        _core.body_pose(cores[3], rows[:4], 1.5)


def write(path, text):
    path.write_text(text)
    return str(path)


def base_scene():
    """A column beside a box obstacle, in a scene file's text (sphcore.load_scene reads it)."""
    return sphcore.load_scene("seed_cube").replace(
        effects=["gravity", "viscosity", "obstacles"], box_min=[0.0, 0.0, 0.0], box_max=[0.8, 0.4, 0.2],
        block=[dict(min=[0.005, 0.005, 0.005], count=[20, 30, 20], spacing=0.01)],
        obstacles=[dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.48, 0.08, 0.14])])


MOTION_TABLES = """
[[obstacle]]
shape = "box"
min = [0.3, 0.0, 0.02]
max = [0.32, 0.3, 0.18]

[obstacle.motion]
kind = "sinusoid"
axis = [2, 0, 0]
amplitude = 0.02
period = 1.2
ramp = 2.4

[[obstacle]]
shape = "sphere"
centre = [0.6, 0.2, 0.1]
radius = 0.04

[obstacle.motion]
kind = "path"
file = "keyframes.csv"
pivot = [0.6, 0.2, 0.1]

[[obstacle]]
shape = "box"
min = [0.55, 0.0, 0.0]
max = [0.57, 0.2, 0.2]

[obstacle.motion]
kind = "lift"
speed = 0.5
start = 0.2
distance = 0.25

[[obstacle]]
shape = "box"
min = [0.7, 0.0, 0.05]
max = [0.72, 0.15, 0.15]

[obstacle.motion]
kind = "rotation"
axis = [0, 0, 1]
pivot = [0.71, 0.0, 0.1]
amplitude = 10
period = 2
"""

KEYFRAMES = """t, x, y, z, rx, ry, rz
# a comment line
0.0, 0.0, 0.0, 0.0, 0, 0, 0

1.0, 0.05, 0.0, 0.0, 0, 90, 0
2.0, 0.05, 0.1, 0.0, 0, 90, 30
"""


def test_motion_tables_from_a_scene_file_round_trip(tmp_path):
    write(tmp_path / "keyframes.csv", KEYFRAMES)
    scene_file = write(tmp_path / "moving.toml", base_scene().to_toml() + MOTION_TABLES)
    s = sphcore.load_scene(scene_file)
    static, piston, ball, gate, flap = s.obstacles
    assert static.motion is None
    assert piston.motion == M.Sinusoid(axis=(2.0, 0.0, 0.0), amplitude=0.02, period=1.2, ramp=2.4)
    assert ball.motion.times == (0.0, 1.0, 2.0) and ball.motion.positions[2] == (0.05, 0.1, 0.0)
    assert ball.motion.angles[1] == (0.0, 90.0, 0.0) and ball.motion.pivot == (0.6, 0.2, 0.1)
    assert ball.motion.file == str(tmp_path / "keyframes.csv")  # relative to the scene file
    assert gate.motion == M.Lift(speed=0.5, start=0.2, distance=0.25)
    assert flap.motion == M.Rotation(axis=(0.0, 0.0, 1.0), pivot=(0.71, 0.0, 0.1), amplitude=10.0, period=2.0)
    text = s.to_toml()
    assert text.count("[obstacle.motion]") == 4
    assert scene_from_toml(text) == s
    assert sphcore.load_scene(write(tmp_path / "again.toml", text)) == s
    # a path written inline round-trips too, and its pose is the reference's
    inline = s.replace(obstacles=[static, M_obstacle(ball, M.Path(times=ball.motion.times, positions=ball.motion.positions,
                                                                  angles=ball.motion.angles, pivot=ball.motion.pivot))])
    assert "times = [0.0, 1.0, 2.0]" in inline.to_toml() and scene_from_toml(inline.to_toml()) == inline
    np.testing.assert_allclose(core_pose(ball.motion, 1.0)[0], geometry.rotation_matrix((0, 90, 0)), atol=1e-15)


def M_obstacle(obstacle, motion):
    import dataclasses
    return dataclasses.replace(obstacle, motion=motion)


def test_csv_keyframes_without_angles_and_their_errors(tmp_path):
    path = write(tmp_path / "p.csv", "0,0,0,0\n0.5,0.1,0,0\n")
    times, positions, angles = M.read_csv(path, "m.file")
    assert times == (0.0, 0.5) and positions == ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0)) and angles is None
    cases = [
        ("0,0,0\n1,0,0\n", r"line 1 has 3 columns; a path's rows have 4 \(t, x, y, z\) or 7"),
        ("t,x,y,z\n0,0,0,0\n1,0,0,0,0,0,0\n", r"line 3 has 7 columns, the rows above 4"),
        ("0,0,0,0\n1,0,abc,0\n", r"line 2, column 3: 'abc' is not a number"),
        ("0,0,0,0\n1,0,nan,0\n", r"line 2, column 3: 'nan' is not finite"),
        ("0,0,0,0\n2,0,0,0\n2,1,0,0\n", r"line 3: time 2.0 does not follow line 2's 2.0 \(times must increase strictly\)"),
        ("t,x,y,z\n0,0,0,0\n", r"holds 1 keyframe row; a path needs at least 2"),
        ("t,x,y,z\nt,x,y,z\n0,0,0,0\n", r"line 2, column 1: 't' is not a number"),
    ]
    for text, match in cases:
        bad = write(tmp_path / "bad.csv", text)
        with pytest.raises(sphcore.SceneError, match=r"field 'm.file': '[^']*bad.csv' " + match):
            M.read_csv(bad, "m.file")
    with pytest.raises(sphcore.SceneError, match=r"field 'm.file': the path file '.*missing.csv' does not exist"):
        M.read_csv(str(tmp_path / "missing.csv"), "m.file")
    (tmp_path / "binary.csv").write_bytes(b"\xff\xfe\x00t")
    with pytest.raises(sphcore.SceneError, match=r"the path file '.*binary.csv' could not be read"):
        M.read_csv(str(tmp_path / "binary.csv"), "m.file")


def test_a_missing_keyframe_file_is_named_from_the_scene_file(tmp_path):
    text = base_scene().to_toml() + MOTION_TABLES
    scene_file = write(tmp_path / "moving.toml", text)
    with pytest.raises(sphcore.SceneError, match=re.escape(f"moving.toml: field 'obstacle[2].motion.file': the path file "
                                                           f"'{tmp_path / 'keyframes.csv'}' does not exist")):
        sphcore.load_scene(scene_file)


BAD_MOTIONS = [
    ("not a table", r"field 'obstacle\[0\].motion' must be a table \(\[obstacle.motion\]\) with a kind"),
    (dict(kind="spin"), r"field 'obstacle\[0\].motion.kind' must be one of sinusoid, rotation, path, lift, got 'spin'"),
    (dict(axis=[1, 0, 0]), r"field 'obstacle\[0\].motion.kind' must be one of .*, got None"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1, period=1, speed=2),
     r"unknown field 'obstacle\[0\].motion.speed' for a sinusoid motion; allowed: kind, axis, amplitude, period, "
     r"phase, start, ramp"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1),
     r"obstacle\[0\].motion \(a sinusoid motion\) lacks the field 'period' \(a sinusoid needs axis, amplitude and period\)"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1, period=0),
     r"field 'obstacle\[0\].motion.period' must be > 0, got 0.0"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=-0.1, period=1), r"field 'obstacle\[0\].motion.amplitude' must be > 0"),
    (dict(kind="sinusoid", axis=[0, 0, 0], amplitude=0.1, period=1),
     r"field 'obstacle\[0\].motion.axis' must be a direction \(a length > 0\), got \[0.0, 0.0, 0.0\]"),
    (dict(kind="sinusoid", axis=[1, 0], amplitude=0.1, period=1), r"field 'obstacle\[0\].motion.axis' must be a list of 3 numbers"),
    (dict(kind="sinusoid", axis=[1, 0, "x"], amplitude=0.1, period=1), r"field 'obstacle\[0\].motion.axis\[2\]' must be a number"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1, period=1, ramp=-1), r"field 'obstacle\[0\].motion.ramp' must be >= 0"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1, period=1, start=-0.5), r"field 'obstacle\[0\].motion.start' must be >= 0"),
    (dict(kind="sinusoid", axis=[1, 0, 0], amplitude=0.1, period=1, phase=float("inf")),
     r"field 'obstacle\[0\].motion.phase' must be finite"),
    (dict(kind="rotation", axis=[0, 0, 1], amplitude=10, period=1), r"lacks the field 'pivot'"),
    (dict(kind="rotation", axis=[0, 0, 1], pivot=[0, 0, 0]),
     r"obstacle\[0\].motion \(a rotation motion\) lacks the field 'rate' \(a rotation turns at a rate \[degrees/s\], "
     r"or oscillates with amplitude \[degrees\] and period \[s\]\)"),
    (dict(kind="rotation", axis=[0, 0, 1], pivot=[0, 0, 0], rate=30, amplitude=10),
     r"obstacle\[0\].motion: a rotation turns at a constant rate or oscillates .* not both: leave out rate or amplitude"),
    (dict(kind="rotation", axis=[0, 0, 1], pivot=[0, 0, 0], rate=0), r"field 'obstacle\[0\].motion.rate' must not be 0"),
    (dict(kind="rotation", axis=[0, 0, 1], pivot=[0, 0, 0], amplitude=10),
     r"lacks the field 'period' \(an oscillating rotation needs amplitude and period\)"),
    (dict(kind="path", positions=[[0, 0, 0], [1, 0, 0]]), r"lacks the field 'times'"),
    (dict(kind="path", times=[0, 1]), r"lacks the field 'positions' \(a path needs positions and/or angles"),
    (dict(kind="path", times=[0], positions=[[0, 0, 0]]), r"field 'obstacle\[0\].motion.times' must hold at least 2 times"),
    (dict(kind="path", times=[0, 1, 1], positions=[[0, 0, 0]] * 3),
     r"field 'obstacle\[0\].motion.times' must increase strictly: obstacle\[0\].motion.times\[2\] = 1.0 follows "
     r"obstacle\[0\].motion.times\[1\] = 1.0"),
    (dict(kind="path", times=[0, 1, 2], positions=[[0, 0, 0]] * 2),
     r"field 'obstacle\[0\].motion.positions' must hold one \[x, y, z\] per time \(3 times\), got 2"),
    (dict(kind="path", times=[0, 1], angles=[[0, 0, 0], [0, 0, 90]]), r"lacks the field 'pivot' \(the point its angles turn"),
    (dict(kind="path", times=[0, 1], positions=[[0, 0, 0]] * 2, pivot=[0, 0, 0]),
     r"field 'obstacle\[0\].motion.pivot': this path has no angles"),
    (dict(kind="path", times=[0, 1], positions=[[0, 0, 0]] * 2, file="k.csv"),
     r"a path's keyframes come from its file or from times, positions and angles, not both: leave out file or times, positions"),
    (dict(kind="path", file=""), r"field 'obstacle\[0\].motion.file' must name a CSV file"),
    (dict(kind="lift"), r"lacks the field 'speed' \(a lift needs its speed \[m/s\]\)"),
    (dict(kind="lift", speed=1, distance=0), r"field 'obstacle\[0\].motion.distance' must be > 0"),
    (dict(kind="lift", speed=1, axis=[0, 0, 0]), r"field 'obstacle\[0\].motion.axis' must be a direction"),
]


@pytest.mark.parametrize("table, match", BAD_MOTIONS)
def test_bad_motion_tables_are_refused_naming_the_field(table, match):
    s = base_scene()
    obstacle = dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.48, 0.08, 0.14], motion=table)
    with pytest.raises(sphcore.SceneError, match=match):
        s.replace(obstacles=[obstacle])


def test_an_obstacle_lists_motion_among_its_fields():
    with pytest.raises(sphcore.SceneError, match=r"unknown field 'obstacle\[0\].moton' for a box; allowed: shape, min, max, motion"):
        base_scene().replace(obstacles=[dict(shape="box", min=[0.4, 0.0, 0.06], max=[0.48, 0.08, 0.14], moton={})])


def test_the_guide_shows_one_motion_of_each_kind_and_each_parses():
    from pathlib import Path
    import tomllib

    text = (Path(__file__).parents[1] / "docs" / "scenes" / "guide.md").read_text(encoding="utf-8")
    tables = [tomllib.loads(block) for block in re.findall(r"```toml\n(.*?)```", text, flags=re.S)]
    motions = [M.parse(t["obstacle"][0]["motion"], "guide") for t in tables if "motion" in t.get("obstacle", [{}])[0]]
    assert sorted(m.kind for m in motions) == sorted(M.KINDS)
