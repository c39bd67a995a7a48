"""Mesh obstacles' non-penetration (effects.hpp: mesh_crossing, keep_out_of_mesh; the geometry of
obstacle_set.hpp) through the core's probe, against a brute-force float64 reference written here
(Moeller-Trumbore over every triangle, no bins), and the invariant behind it: a particle that
starts outside a closed mesh ends its step outside, whatever its path, in both precisions."""

import numpy as np
import pytest
import trimesh

from sphcore import _core
from sphcore.geometry import inside

H = 0.02


def mesh_config(meshes, box=(0.0, 1.0), h=H):
    """A SceneConfig with the given (vertices, faces) meshes as obstacles (obstacles on)."""
    c = _core.SceneConfig()
    c.smoothing_radius = h
    c.box_min, c.box_max = [box[0]] * 3, [box[1]] * 3
    shapes = []
    for vertices, faces in meshes:
        o = _core.ObstacleShape()
        o.kind = _core.OBSTACLE_MESH
        o.triangles = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)].reshape(-1)
        shapes.append(o)
    c.obstacles = shapes
    return c


def first_crossing(x0, x1, tris):
    """Moeller-Trumbore for the segments x0 -> x1 (n, 3) against every triangle (T, 3, 3): the
    first crossing's parameter s (inf where none), the normal on x0's side there, and whether any
    crossing comes close to a triangle's edge or plane end (ambiguous to rounding: those segments
    are left out of the exact comparison)."""
    a, b, c = tris[:, 0], tris[:, 1], tris[:, 2]
    e1, e2 = b - a, c - a
    n = np.cross(e1, e2)
    n /= np.linalg.norm(n, axis=1)[:, None]
    d = x1 - x0
    p = np.cross(d[:, None, :], e2[None])                       # (n, T, 3)
    det = np.einsum("ntk,tk->nt", p, e1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s_vec = x0[:, None, :] - a[None]
        u = np.einsum("ntk,ntk->nt", s_vec, p) * inv
        q = np.cross(s_vec, e1[None])
        v = np.einsum("nk,ntk->nt", d, q) * inv
        s = np.einsum("tk,ntk->nt", e2, q) * inv
    hit = (u >= 0) & (v >= 0) & (u + v <= 1) & (s >= 0) & (s <= 1) & np.isfinite(s)
    near = 1e-6
    close = np.isfinite(s) & (s > -near) & (s < 1 + near) & (u > -near) & (v > -near) & (u + v < 1 + near) & ~(
        (u > near) & (v > near) & (u + v < 1 - near) & (s > near) & (s < 1 - near))
    s_first = np.where(hit, s, np.inf).min(axis=1)
    which = np.where(hit, s, np.inf).argmin(axis=1)
    side = np.sign(np.einsum("nk,nk->n", x0 - a[which], n[which]))
    side[side == 0] = 1.0
    return s_first, side[:, None] * n[which], close.any(axis=1)


def reference_keep_out(x0, x1, v, tris, margin, damping=-0.3):
    """What keep_out_of_mesh does, from its contract: stop at the first crossing, margin off the
    surface on the coming side; stay at the start if that shorter path crosses again; the
    velocity's component into the surface times damping."""
    s, n, close = first_crossing(x0, x1, tris)
    crossed = np.isfinite(s)
    stopped = x0 + s[:, None] * (x1 - x0) + margin * n
    s2, _, close2 = first_crossing(x0, np.where(crossed[:, None], stopped, x1), tris)
    x = np.where(crossed[:, None], np.where(np.isfinite(s2)[:, None], x0, stopped), x1)
    vn = np.einsum("nk,nk->n", v, n)
    into = crossed & (vn < 0)
    v = np.where(into[:, None], v + ((damping - 1.0) * vn)[:, None] * n, v)
    return x, v, crossed, close | (crossed & close2)


def cube(lo, hi):
    m = trimesh.creation.box(bounds=[lo, hi])
    return m.vertices, m.faces


def random_segments(rng, n, lo, hi, length):
    x0 = rng.uniform(lo, hi, (n, 3))
    x1 = x0 + rng.normal(size=(n, 3)) * length
    return x0, x1


@pytest.mark.parametrize("name", ["icosphere", "torus", "thin_plate"])
def test_keep_out_matches_a_brute_force_reference(name):
    rng = np.random.default_rng(7)
    if name == "icosphere":
        m = trimesh.creation.icosphere(subdivisions=3, radius=0.2)
        m.apply_translation([0.5, 0.5, 0.5])
    elif name == "torus":
        m = trimesh.creation.torus(major_radius=0.2, minor_radius=0.06, major_sections=48, minor_sections=16)
        m.apply_translation([0.5, 0.5, 0.5])
    else:  # an open sheet: two triangles, no thickness
        m = trimesh.Trimesh([[0.3, 0.2, 0.2], [0.7, 0.2, 0.2], [0.7, 0.8, 0.8], [0.3, 0.8, 0.8]], [[0, 1, 2], [0, 2, 3]],
                            process=False)
    tris = np.asarray(m.vertices)[np.asarray(m.faces)]
    cfg = mesh_config([(m.vertices, m.faces)])
    x0, x1 = random_segments(rng, 12000, 0.25, 0.75, 0.02)
    v = rng.normal(size=x0.shape)
    x, w = _core.probe_keep_out(cfg, x0, x1, v, "float64")
    margin = 1e-3 * H
    x_ref, w_ref, crossed, ambiguous = reference_keep_out(x0, x1, v, tris, margin)
    sure = ~ambiguous
    assert crossed[sure].sum() > 300, "the segments must cross the surface often enough to test it"
    np.testing.assert_allclose(x[sure], x_ref[sure], rtol=0, atol=1e-12)
    np.testing.assert_allclose(w[sure], w_ref[sure], rtol=0, atol=1e-12)
    assert ambiguous.mean() < 0.01


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("length", [0.2 * H, H, 1.9 * H])
def test_no_path_from_outside_ends_inside_a_closed_mesh(precision, length):
    """A closed mesh with a concave side (a torus) and a cube: paths of any direction from outside,
    many of them grazing, never end inside (the independent parity test of sphcore.geometry)."""
    rng = np.random.default_rng(11)
    torus = trimesh.creation.torus(major_radius=0.2, minor_radius=0.07, major_sections=40, minor_sections=14)
    torus.apply_translation([0.5, 0.5, 0.5])
    box_v, box_f = cube([0.1, 0.1, 0.1], [0.25, 0.3, 0.2])
    meshes = [(torus.vertices, torus.faces), (box_v, box_f)]
    cfg = mesh_config(meshes)
    # starts just off the surfaces (up to a path's length out), heading anywhere
    starts = []
    for vertices, faces in meshes:
        m = trimesh.Trimesh(vertices, faces, process=False)
        points, face = trimesh.sample.sample_surface(m, 10000, seed=4)
        starts.append(points + m.face_normals[face] * rng.uniform(0.0, length, (len(points), 1)))
    x0 = np.concatenate(starts)
    direction = rng.normal(size=x0.shape)
    x1 = x0 + direction / np.linalg.norm(direction, axis=1)[:, None] * length * rng.uniform(0.5, 1.0, (len(x0), 1))
    dt = np.float32 if precision == "float32" else np.float64
    x0, x1 = x0.astype(dt).astype(np.float64), x1.astype(dt).astype(np.float64)
    outside = np.ones(len(x0), dtype=bool)
    for vertices, faces in meshes:
        outside &= ~inside(x0, vertices, faces)
    x0, x1 = x0[outside], x1[outside]
    ended_inside = np.zeros(len(x1), dtype=bool)
    for vertices, faces in meshes:
        ended_inside |= inside(x1, vertices, faces)
    assert ended_inside.sum() > 500, "the test must send paths into the meshes"
    x, _ = _core.probe_keep_out(cfg, x0, x1, np.zeros_like(x0), precision)
    for vertices, faces in meshes:
        assert not inside(x, vertices, faces).any()
    # a path that crossed nothing is left alone
    untouched = ~ended_inside
    moved = np.any(x[untouched] != x1[untouched], axis=1)
    assert moved.mean() < 0.02  # only paths that pass through a mesh and out again are stopped


def test_a_path_through_a_thin_plate_is_stopped_on_its_side():
    """A plate a twentieth of h thick (a closed box mesh): every path through it stops on the side
    it came from, margin off the face."""
    lo, hi = [0.3, 0.2, 0.2], [0.3 + H / 20, 0.8, 0.8]
    cfg = mesh_config([cube(lo, hi)])
    rng = np.random.default_rng(3)
    n = 2000
    x0 = np.column_stack([rng.uniform(0.28, 0.299, n), rng.uniform(0.25, 0.75, n), rng.uniform(0.25, 0.75, n)])
    x1 = x0 + np.array([0.04, 0.0, 0.0]) + rng.normal(scale=0.002, size=(n, 3))
    x, v = _core.probe_keep_out(cfg, x0, x1, np.tile([2.0, 0.5, 0.0], (n, 1)), "float64")
    assert np.all(x[:, 0] < lo[0]) and np.all(x[:, 0] > lo[0] - 2e-3 * H)
    np.testing.assert_allclose(v, np.tile([-0.6, 0.5, 0.0], (n, 1)), rtol=1e-15)  # wall_damping -0.3


def test_many_obstacles_each_keep_their_particles_out():
    """Two hundred and sixteen small boxes and spheres, apart, on a jittered lattice (the former
    limit was 16): each holds."""
    rng = np.random.default_rng(5)
    shapes = []
    for k, corner in enumerate(np.stack(np.meshgrid(*[np.arange(6) / 6 + 0.03] * 3, indexing="ij"), -1).reshape(-1, 3)):
        lo = corner + rng.uniform(0.0, 0.05, 3)
        o = _core.ObstacleShape()
        if k % 2:
            o.kind, o.a, o.b = _core.OBSTACLE_BOX, lo, lo + 0.06
        else:
            o.kind, o.a, o.b = _core.OBSTACLE_SPHERE, lo + 0.03, (0.03, 0.0, 0.0)
        shapes.append(o)
    cfg = mesh_config([])
    cfg.obstacles = shapes
    x0 = rng.uniform(0.0, 1.0, (30000, 3))
    x, _ = _core.probe_keep_out(cfg, x0, x0, np.zeros_like(x0), "float64")
    for k, o in enumerate(shapes):
        a, b = np.asarray(o.a), np.asarray(o.b)
        if o.kind == _core.OBSTACLE_BOX:
            assert not np.all((x > a) & (x < b), axis=1).any(), k
        else:
            assert not (np.linalg.norm(x - a, axis=1) < b[0] * (1 - 1e-12)).any(), k
    assert np.any(x != x0), "some particles started inside and were put out"


@pytest.mark.parametrize("bad, why", [
    (np.zeros(0), "9 coordinates per triangle"),
    (np.zeros(10), "9 coordinates per triangle"),
    (np.array([0, 0, 0, 1, 0, 0, 0, np.nan, 0.0]), "finite"),
])
def test_bad_triangles_are_refused_naming_the_obstacle(bad, why):
    cfg = mesh_config([])
    o = _core.ObstacleShape()
    o.kind = _core.OBSTACLE_MESH
    o.triangles = bad
    cfg.obstacles = [o]
    with pytest.raises(ValueError, match=rf"obstacle\[0\].*{why}"):
        _core.probe_keep_out(cfg, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), "float64")


# --- whole runs: the keep-out in the solvers' steps --------------------------------------------

import sphcore  # noqa: E402
from helpers import assert_plate_holds_the_dam, cuda_pair  # noqa: E402

BACKENDS = ["cpu", pytest.param("cuda", marks=pytest.mark.cuda)]


def write_mesh(path, vertices, faces):
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return str(path)


def plate_scene(tmp_path, kind):
    """dam_break in a 0.5 m tank with a plate across it at x = 0.25: a closed slab a twentieth of h
    thick, or an open sheet (two triangles, no thickness)."""
    x0 = 0.25
    if kind == "slab":
        vertices, faces = cube([x0, 0.0, 0.0], [x0 + 0.001, 0.4, 0.1])
    else:
        vertices, faces = [[x0, 0.0, 0.0], [x0, 0.4, 0.0], [x0, 0.4, 0.1], [x0, 0.0, 0.1]], [[0, 1, 2], [0, 2, 3]]
    dam = sphcore.load_scene("dam_break")
    return dam.replace(box_max=[0.5, 0.4, 0.1], block=[dict(min=[0.005, 0.005, 0.005], count=[20, 30, 10], spacing=0.01)],
                       effects=list(dam.effects) + ["obstacles"],
                       obstacles=[dict(shape="mesh", mesh=write_mesh(tmp_path / f"{kind}.stl", vertices, faces))])


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("kind", ["slab", "sheet"])
def test_a_mesh_plate_thinner_than_h_holds_water_on_one_side(tmp_path, backend, kind):
    scene = plate_scene(tmp_path, kind)
    sim = sphcore.Solver(scene, backend=backend)
    assert_plate_holds_the_dam(sim, 0.25)


def jet_at_a_ball(tmp_path, precision="float32"):
    """A block of water shot at 5 m/s (no gravity) at a closed icosphere mesh."""
    ball = trimesh.creation.icosphere(subdivisions=2, radius=0.06)
    ball.apply_translation([0.3, 0.15, 0.15])
    dam = sphcore.load_scene("dam_break")
    scene = dam.replace(precision=precision, box_max=[0.5, 0.3, 0.3], gravity=[0.0, 0.0, 0.0],
                        block=[dict(min=[0.02, 0.09, 0.09], count=[8, 12, 12], spacing=0.01, velocity=[5.0, 0.0, 0.0])],
                        effects=list(dam.effects) + ["obstacles"], time_stepping="adaptive",
                        obstacles=[dict(shape="mesh", mesh=write_mesh(tmp_path / "ball.stl", ball.vertices, ball.faces))])
    return scene, ball


@pytest.mark.parametrize("backend", BACKENDS)
def test_no_particle_enters_a_closed_mesh_hit_at_5_m_s(tmp_path, backend):
    scene, ball = jet_at_a_ball(tmp_path)
    sim = sphcore.Solver(scene, backend=backend)
    hit = 0
    while sim.time < 0.08:
        sim.step(5)
        x = sim.positions.astype(np.float64)
        assert not inside(x, ball.vertices, ball.faces).any(), f"t = {sim.time:.4f} s"
        hit = max(hit, int((np.linalg.norm(x - [0.3, 0.15, 0.15], axis=1) < 0.06 + H).sum()))
    assert hit > 200 and sim.stats()["finite"]  # the jet did reach the ball


@pytest.mark.cuda
def test_cuda_matches_cpu_with_mesh_obstacles(tmp_path):
    scene, _ = jet_at_a_ball(tmp_path, precision="float64")
    cpu, gpu = cuda_pair(scene.replace(time_stepping="fixed", time_step=0.0002))
    cpu.step(150)
    gpu.step(150)
    np.testing.assert_array_equal(gpu.positions, cpu.positions)
    np.testing.assert_array_equal(gpu.velocities, cpu.velocities)


def test_pier_dam_break_runs_around_its_piers():
    """The built-in mesh scene: its two piers (one mesh file) stand in the flow and stay dry inside."""
    scene = sphcore.load_scene("pier_dam_break")
    sim = sphcore.Solver(scene, backend="cpu")
    piers = [o for o in scene.obstacles if o.shape == "mesh"]
    assert len(piers) == 2
    sim.step(200)
    x = sim.positions.astype(np.float64)
    for o in piers:
        assert not o.contains(x).any()
    assert sim.stats()["finite"]
