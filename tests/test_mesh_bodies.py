"""Solid bodies from triangle meshes (`[[obstacle]] shape = "mesh"`, sphcore.obstacles and
sphcore.geometry): the surface sampling checked by brute force on a sphere, an open plate, a cube
(against the box obstacle's lattice) and a torus; the winding against signed volumes; the shading
normals against the sphere's radii and the cube's faces; the scene fields and the errors a bad
body gets; the renderer's drawing of a body against a ray cast here, in the spheres look and
refracted under the water look; and the built-in pier_dam_break.

The core's side (OBSTACLE_MESH, to_core's triangles) is tested with the solver's runs, where the
core takes them."""

import math
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import sphcore
from sphcore import geometry, render
from sphcore.errors import SceneError
from sphcore.obstacles import Obstacle
from helpers import camera_basis

SPACING = 0.01


def plate():
    """An open sheet, 0.2 x 0.1 m (two triangles), in z = 0."""
    return trimesh.Trimesh([[0, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0], [0, 0.1, 0]], [[0, 1, 2], [0, 2, 3]], process=False)


def bodies():
    return {"sphere": trimesh.creation.icosphere(subdivisions=4, radius=0.1),
            "plate": plate(),
            "cube": trimesh.creation.box(extents=(0.1, 0.1, 0.1)),
            "torus": trimesh.creation.torus(major_radius=0.07, minor_radius=0.03)}  # non-convex


def nearest_distances(points, samples, chunk=4000) -> np.ndarray:
    """Each point's distance to its nearest sample, by brute force."""
    out = np.empty(len(points))
    for k in range(0, len(points), chunk):
        d = points[k:k + chunk, None, :] - samples[None, :, :]
        out[k:k + chunk] = np.sqrt(np.einsum("pqk,pqk->pq", d, d).min(axis=1))
    return out


def signed_volume(v, f) -> float:
    t = np.asarray(v)[np.asarray(f)]
    return float(np.einsum("ij,ij->i", t[:, 0], np.cross(t[:, 1], t[:, 2])).sum() / 6)


# --- the surface sampling ----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sphere", "plate", "cube", "torus"])
def test_a_body_surface_is_sampled_evenly(name):
    """Every point of the surface (40,000 uniform random ones and every vertex) lies within 0.75
    spacings of a sample; no two samples lie closer than 0.4 spacings (so no edge or corner is
    sampled twice); the count is about area / spacing^2 (a square lattice's: 1 to 1.25 times it;
    an open sheet's rim adds a row, up to 1.4); the samples lie on the surface."""
    mesh = bodies()[name]
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    x = geometry.surface_samples(v, f, SPACING)
    points, _ = trimesh.sample.sample_surface(mesh, 40000, seed=3)
    cover = nearest_distances(np.concatenate([points, v]), x)
    assert cover.max() < 0.75 * SPACING, cover.max() / SPACING
    d = np.linalg.norm(x[:, None] - x[None], axis=2) + np.eye(len(x))
    assert d.min() > 0.4 * SPACING, d.min() / SPACING
    ratio = len(x) * SPACING**2 / mesh.area
    assert 1.0 <= ratio <= (1.4 if name == "plate" else 1.25), ratio
    if name == "sphere":  # on the polygon: between its inradius and the sphere
        r = np.linalg.norm(x, axis=1)
        assert r.max() <= 0.1 + 1e-12 and r.min() > 0.1 * math.cos(math.radians(5))
    elif name == "plate":
        assert np.all(x[:, 2] == 0) and np.all((x[:, :2] >= 0) & (x[:, :2] <= [0.2, 0.1]))
    elif name == "cube":
        assert np.allclose(np.abs(x).max(axis=1), 0.05, atol=1e-12)


def test_a_mesh_cube_is_sampled_as_densely_as_a_box_obstacle():
    """The same cube as a mesh and as a box obstacle: within a quarter of the box's count (its
    square lattice covers every point within 0.71 spacings with area / spacing^2 points; the
    mesh's pattern, less regular, takes up to a quarter more for 0.75), and both cover the faces."""
    box = Obstacle("box", min=(0.2, 0.2, 0.2), max=(0.3, 0.3, 0.3)).surface_points(SPACING)
    cube = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    x = geometry.surface_samples(np.asarray(cube.vertices) + 0.25, cube.faces, SPACING)
    assert len(box) <= len(x) <= 1.25 * len(box), (len(x), len(box))
    points, _ = trimesh.sample.sample_surface(cube, 20000, seed=4)
    assert nearest_distances(points + 0.25, box).max() < 0.75 * SPACING


def test_the_sampling_is_deterministic_and_fast_on_a_big_mesh():
    """A 100,000-triangle torus sampled twice gives the same points, each time in well under a
    minute on a shared two-core machine (bench/NOTES.md, "Mesh bodies", has the times)."""
    torus = trimesh.creation.torus(major_radius=0.07, minor_radius=0.03, major_sections=500, minor_sections=100)
    v, f = np.asarray(torus.vertices), np.asarray(torus.faces)
    assert len(f) == 100_000
    start = time.perf_counter()
    a = geometry.surface_samples(v, f, 0.005)
    assert time.perf_counter() - start < 60
    np.testing.assert_array_equal(a, geometry.surface_samples(v, f, 0.005))
    assert 1.0 <= len(a) * 0.005**2 / torus.area <= 1.25


# --- the winding and the shading normals --------------------------------------------------------


def test_a_closed_body_is_wound_outwards_whatever_its_file_says():
    """A sphere as given, inside out, and with half its triangles flipped at random: wound
    consistently and outwards (positive signed volume, every edge once each way); a hollow body
    (a shell in a shell): its inner shell faces its cavity (the shell's own volume negative)."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    flip = np.random.default_rng(5).random(len(f)) < 0.5
    scrambled = np.where(flip[:, None], f[:, ::-1], f)
    for given in (f, f[:, ::-1], scrambled):
        wound, closed = geometry.oriented(v, given)
        assert closed and geometry.open_edges(wound) == 0
        assert signed_volume(v, wound) == pytest.approx(s.volume, rel=1e-12)
        assert {tuple(sorted(t)) for t in wound.tolist()} == {tuple(sorted(t)) for t in f.tolist()}
    inner = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    hv = np.concatenate([v, inner.vertices])
    hf = np.concatenate([f[:, ::-1], np.asarray(inner.faces) + len(v)])  # both shells inside out
    wound, closed = geometry.oriented(hv, hf)
    assert closed
    assert signed_volume(hv, wound[:len(f)]) == pytest.approx(s.volume, rel=1e-12)
    assert signed_volume(hv, wound[len(f):]) == pytest.approx(-inner.volume, rel=1e-12)


def test_an_open_sheet_is_wound_consistently_and_counts_as_open():
    v = np.asarray(plate().vertices)
    wound, closed = geometry.oriented(v, [[0, 1, 2], [0, 3, 2]])  # the second turned over
    assert not closed
    n = np.cross(v[wound[:, 1]] - v[wound[:, 0]], v[wound[:, 2]] - v[wound[:, 0]])
    assert n[0] @ n[1] > 0  # both triangles face one way


def test_shading_normals_are_smooth_on_a_sphere_and_flat_across_a_cube_edge():
    s = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    v, f = np.asarray(s.vertices), np.asarray(s.faces)
    n = geometry.shading_normals(v, f)
    radial = v[f.reshape(-1)] / np.linalg.norm(v[f.reshape(-1)], axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", n, radial).min() > 0.999  # a vertex's normal: its radius
    cube = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    n = geometry.shading_normals(cube.vertices, cube.faces)
    np.testing.assert_allclose(n, np.repeat(cube.face_normals, 3, axis=0), atol=1e-12)  # each face flat


# --- the scene fields and their errors ----------------------------------------------------------


def body_scene(mesh_line: str, extra: str = "", block="min = [0.05, 0.05, 0.05]\ncount = [4, 4, 4]") -> str:
    return (f'name = "body"\neffects = ["gravity", "viscosity", "obstacles"]\nbox_min = [0.0, 0.0, 0.0]\n'
            f'box_max = [0.6, 0.6, 0.6]\n\n[[block]]\n{block}\nspacing = 0.01\n\n'
            f'[[obstacle]]\nshape = "mesh"\n{mesh_line}\n{extra}')


def write(folder: Path, text: str, name: str = "scene.toml") -> Path:
    (folder / name).write_text(text)
    return folder / name


def test_a_mesh_body_in_a_scene_file(tmp_path):
    """The mesh's path is relative to the scene file, placed as a mesh block's (scale, then
    rotation, then translation); the body's samples, contains and triangles are the placed mesh's;
    the scene round-trips."""
    (tmp_path / "meshes").mkdir()
    trimesh.creation.torus(major_radius=1.0, minor_radius=0.4).export(tmp_path / "meshes" / "ring.stl")
    path = write(tmp_path, body_scene('mesh = "meshes/ring.stl"',
                                      "scale = 0.1\nrotation = [90, 0, 0]\ntranslation = [0.3, 0.2, 0.3]\n"))
    scene = sphcore.load_scene(str(path))
    (o,) = scene.obstacles
    assert o.mesh == str(tmp_path / "meshes" / "ring.stl") and o.scale == (0.1, 0.1, 0.1)
    stored = trimesh.load(o.mesh, force="mesh")
    placed = geometry.placed(stored.vertices, (0.1,) * 3, (90, 0, 0), (0.3, 0.2, 0.3))
    v, f, closed = o.body()
    np.testing.assert_allclose(v, placed, atol=1e-15)
    assert closed and np.ptp(v[:, 1]) < 0.5 * np.ptp(v[:, 0])  # the ring lies flat
    assert signed_volume(v, f) > 0
    x = o.surface_points(0.01)
    np.testing.assert_array_equal(x, geometry.surface_samples(v, f, 0.01))
    positions, normals = o.render_triangles()
    assert positions.dtype == normals.dtype == np.float32 and positions.shape == normals.shape == (3 * len(f), 3)
    np.testing.assert_allclose(positions, v[f].reshape(-1, 3), atol=1e-6)
    # inside: in the ring's tube, not in its hole
    assert o.contains(np.array([[0.3 + 0.1, 0.2, 0.3], [0.3, 0.2, 0.3]])).tolist() == [True, False]
    assert sphcore.scene.scene_from_toml(scene.to_toml()) == scene
    assert sphcore.load_scene(str(write(tmp_path, scene.to_toml(), "again.toml"))) == scene


def test_bad_bodies_get_a_scene_error_naming_the_obstacle_the_file_and_what_is_wrong(tmp_path):
    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "box.stl")
    trimesh.creation.box(extents=(0.004, 0.004, 0.004)).export(tmp_path / "speck.stl")
    plate().export(tmp_path / "sheet.stl")
    (tmp_path / "junk.stl").write_bytes(b"solid junk\n facet normal oops\n")
    (tmp_path / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")  # a triangle of no area
    centred = "translation = [0.3, 0.3, 0.3]\n"
    cases = [
        ('mesh = "missing.stl"', "", r"obstacle\[0\]\.mesh': the mesh file '.*missing.stl' does not exist"),
        ('mesh = "junk.stl"', "", r"obstacle\[0\]\.mesh': mesh file '.*junk.stl' (could not be read|holds no triangles)"),
        ('mesh = "flat.obj"', "", r"obstacle\[0\]: the mesh '.*flat.obj' has no area"),
        ('mesh = "box.stl"', "", r"obstacle\[0\]: the mesh '.*box.stl', placed, spans .* outside the box"),
        ('mesh = "speck.stl"', centred, r"obstacle\[0\]: the mesh '.*speck.stl', placed, is 0.004 m across at most, "
                                        r"less than the obstacles' spacing 0.01 m .* give obstacle_spacing = 0.002 or less"),
        ('mesh = "box.stl"', "scale = [1, 0, 1]\n" + centred, r"'obstacle\[0\]\.scale' must be a factor > 0"),
        ('mesh = "box.stl"', "min = [0, 0, 0]\n" + centred, r"unknown field 'obstacle\[0\]\.min' for a mesh; allowed: shape, mesh"),
        ("", centred, r"obstacle\[0\] \(a mesh\) lacks the field 'mesh'"),
        ('mesh = "box.stl"', "translation = [0.1, 0.1, 0.1]\n",
         r"fluid particles start inside obstacle\[0\]"),  # the block at 0.05..0.08 is in the cube
    ]
    for mesh_line, extra, message in cases:
        with pytest.raises(SceneError, match=message) as e:
            sphcore.load_scene(str(write(tmp_path, body_scene(mesh_line, extra))))
        assert "scene.toml" in str(e.value)
    # the same place for a sheet: fluid round an open mesh is no error (it has no inside)
    scene = sphcore.load_scene(str(write(tmp_path, body_scene('mesh = "sheet.stl"', "translation = [0.0, 0.0, 0.065]\n"))))
    assert not scene.obstacles[0].contains(scene.initial_state()[0]).any()
    assert not scene.obstacles[0].body()[2]


# --- drawing -----------------------------------------------------------------------------------


WEDGE = (np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1]], float),
         np.array([[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [0, 3, 5], [0, 5, 2], [1, 2, 5], [1, 5, 4]]))


def ray_cast(eye, rays, v, f):
    """Per pixel the nearest triangle hit along each ray (Moller & Trumbore 1997): distance (inf:
    none) and the triangle's index; rays (h, w, 3), brute force over the triangles."""
    d = rays.reshape(-1, 3)
    best, which = np.full(len(d), np.inf), np.full(len(d), -1)
    for k, (a, b, c) in enumerate(v[f]):
        e1, e2 = b - a, c - a
        p = np.cross(d, e2)
        det = p @ e1
        with np.errstate(divide="ignore", invalid="ignore"):
            s = eye - a
            u = (p @ s) / det
            q = np.cross(s, e1)
            w = (d @ q) / det
            t = (q @ e2) / det
        hit = (np.abs(det) > 1e-15) & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 0) & (t < best)
        best[hit], which[hit] = t[hit], k
    return best.reshape(rays.shape[:2]), which.reshape(rays.shape[:2])


def pixel_rays(cam, w, h):
    eye, forward, right, up = camera_basis(cam)
    tan = math.tan(math.radians(cam.fov_deg) / 2)
    rows, cols = np.mgrid[0:h, 0:w]
    x = ((cols + 0.5) / w * 2 - 1) * tan * w / h
    y = (1 - (rows + 0.5) / h * 2) * tan
    return eye, forward + x[..., None] * right + y[..., None] * up


def edge_band(mask: np.ndarray) -> np.ndarray:
    """The pixels within one of the mask's edge (where a pixel centre's test and the rasteriser's
    coverage may differ by rounding)."""
    pad = np.pad(mask, 1, mode="edge")
    near = np.zeros_like(mask)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= pad[1 + dy:1 + dy + mask.shape[0], 1 + dx:1 + dx + mask.shape[1]] != mask
    return near


def wedge_scene(tmp_path, look="spheres"):
    """The seed cube's box with a wedge body (a triangular prism, sharp edges all round) beside the
    block, seen from a fixed camera; the stage off (the environment only around it)."""
    trimesh.Trimesh(*WEDGE, process=False).export(tmp_path / "wedge.stl")
    scene = sphcore.load_scene("seed_cube").replace(
        effects=["gravity", "viscosity", "obstacles"], look=look, stage={"tank": False, "floor": False},
        camera=dict(position=[0.75, 0.75, 0.75], target=[0.5, 0.45, 0.5]), light=dict(position=[1.0, 0.6, 0.45]),
        block=[dict(min=[0.41, 0.41, 0.41], count=[3, 3, 3], spacing=0.01)],
        obstacles=[dict(shape="mesh", mesh=str(tmp_path / "wedge.stl"), scale=[0.08, 0.1, 0.06],
                        rotation=[0, 30, 0], translation=[0.47, 0.4, 0.47])])
    return scene


def test_a_mesh_body_is_drawn_as_its_triangles_lit_by_the_scene_light(ctx, tmp_path):
    """Its silhouette is the pixels whose view rays hit its triangles (cast here), but for the edge's
    own pixels; each pixel's colour is obstacle.frag's light (ambient, diffuse and specular of the
    scene's light) at the hit, with the hit face's own normal (the wedge's faces are flat)."""
    w, h = 160, 120
    scene = wedge_scene(tmp_path)
    bare = scene.replace(obstacles=[], effects=["gravity", "viscosity"])
    with render.Renderer(scene, size=(w, h), context=ctx) as r:
        img = r.render(np.zeros((0, 3))).astype(float)
    with render.Renderer(bare, size=(w, h), context=ctx) as r:
        bg = r.render(np.zeros((0, 3))).astype(float)
    (o,) = scene.obstacles
    v, f, _ = o.body()
    eye, rays = pixel_rays(scene.camera, w, h)
    t, face = ray_cast(eye, rays, v, f)
    hit = np.isfinite(t)
    drawn = np.abs(img - bg).sum(axis=2) > 6
    band = edge_band(hit)
    assert hit.sum() > 400 and np.all(drawn[~band] == hit[~band]), np.argwhere(drawn[~band] != hit[~band])[:5]
    # the light, at the pixels clear of the edges
    inner = hit & ~band
    p = eye + t[inner][:, None] * rays[inner]
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])[face[inner]]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    to_view = eye - p
    to_view /= np.linalg.norm(to_view, axis=1, keepdims=True)
    n *= np.sign(np.einsum("ij,ij->i", n, to_view))[:, None]
    to_light = np.asarray(scene.light.position) - p
    to_light /= np.linalg.norm(to_light, axis=1, keepdims=True)
    diffuse = np.maximum(np.einsum("ij,ij->i", n, to_light), 0)
    mirrored = 2 * np.einsum("ij,ij->i", n, to_light)[:, None] * n - to_light
    spec = np.maximum(np.einsum("ij,ij->i", to_view, mirrored), 0) ** 16
    want = np.minimum((0.35 + 0.6 * diffuse)[:, None] * np.asarray(render.OBSTACLE_COLOR) + 0.15 * spec[:, None], 1)
    assert np.abs(img[inner] - 255 * want).max() < 4
    assert np.ptp(diffuse) > 0.2  # the faces are lit differently: the light is in the test


def test_under_the_water_look_a_mesh_body_is_refracted(ctx, tmp_path):
    """The water look's background pass draws the body as its triangles (its pixels: the ray cast's,
    but for the edge); in the final image the body's pixels are the background's where no water
    covers them, and where water covers them, they are moved (the composite samples the background
    along the refracted ray): some pixels show the body where its background has none."""
    w, h = 160, 120
    scene = wedge_scene(tmp_path, look="water").replace(water_look=dict(absorption=[0.0, 0.0, 0.0]))
    bare = scene.replace(obstacles=[], effects=["gravity", "viscosity"])
    # a pool 4 cm deep over the floor round the wedge, those particles inside it left out
    cells = np.arange(0.405, 0.6, 0.01)
    x, y, z = np.meshgrid(cells, 0.405 + 0.01 * np.arange(4), cells, indexing="ij")
    pool = np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)
    pool = pool[~scene.obstacles[0].contains(pool)]
    images = {}
    for key, s in (("body", scene), ("bare", bare)):
        with render.Renderer(s, size=(w, h), context=ctx) as r:
            images[key] = r.render(pool).astype(float)
            passes = r.water_pass_images()
            images[key + "_bg"] = 255 * passes["background"].astype(float)
            water = passes["smoothed_depth"] > 0
    v, f, _ = scene.obstacles[0].body()
    eye, rays = pixel_rays(scene.camera, w, h)
    hit = np.isfinite(ray_cast(eye, rays, v, f)[0])
    in_bg = np.abs(images["body_bg"] - images["bare_bg"]).sum(axis=2) > 6
    in_final = np.abs(images["body"] - images["bare"]).sum(axis=2) > 6
    band = edge_band(hit)
    assert np.all(in_bg[~band] == hit[~band])
    dry = ~water & ~edge_band(water)
    assert np.array_equal(in_final[dry & ~band], in_bg[dry & ~band])
    covered = water & ~edge_band(water)
    moved = covered & in_final & ~in_bg  # the body seen where, unrefracted, it is not
    assert (covered & in_bg).sum() > 100 and moved.sum() > 20, ((covered & in_bg).sum(), moved.sum())


# --- the built-in scene -------------------------------------------------------------------------


def test_pier_dam_break_ships_its_mesh_and_its_piers_stand_clear_of_the_water(ctx):
    """Two closed piers from meshes/pier.stl (beside the scene, in the package), standing on the
    floor inside the box, wound outwards, no water inside; the renderer draws their triangles."""
    scene = sphcore.load_scene("pier_dam_break")
    assert [o.shape for o in scene.obstacles] == ["mesh", "mesh"]
    x, _ = scene.initial_state()
    for o in scene.obstacles:
        assert Path(o.mesh).is_file() and Path(o.mesh).parent.name == "meshes"
        v, f, closed = o.body()
        assert closed and signed_volume(v, f) == pytest.approx(0.3 * (math.pi * 0.03**2 + 0.1 * 0.06), rel=2e-3)
        assert v[:, 1].min() == 0.0 and np.all(v >= scene.box_min) and np.all(v <= scene.box_max)
        assert not o.contains(x).any()
        assert v[:, 0].min() > x[:, 0].max() + 0.3  # downstream of the column
    with render.Renderer(scene, size=(96, 64), context=ctx) as r:
        vertices = sum(len(o.render_triangles()[0]) for o in scene.obstacles)
        assert r._obstacle_vbo.size == vertices * 6 * 4  # both piers' triangles: position and normal, float32
        assert r.render(x).std() > 5


def test_a_moving_body_is_drawn_where_its_motion_has_taken_it(ctx, tmp_path):
    """The wedge on a keyframed path (moved and turned about its centre), drawn from a solver at
    t = 0.3 s: its silhouette is the ray cast's of its triangles moved by the pose the core gives
    there (Solver.body_models, whose rotation is the motion's reference pose), not the wedge's at rest."""
    w, h = 160, 120
    scene = wedge_scene(tmp_path)
    (o,) = scene.obstacles
    v, f, _ = o.body()
    centre = 0.5 * (v.min(axis=0) + v.max(axis=0))
    motion = dict(kind="path", times=[0.0, 0.5], positions=[[0.0, 0.0, 0.0], [-0.05, 0.02, 0.0]],
                  angles=[[0.0, 0.0, 0.0], [0.0, 60.0, 0.0]], pivot=centre.tolist())
    moving = scene.replace(obstacles=[dict(shape="mesh", mesh=o.mesh, scale=list(o.scale), rotation=list(o.rotation),
                                           translation=list(o.translation), motion=motion)])
    sim = sphcore.Solver(moving, backend="cpu")
    while sim.time < 0.3 - 1e-9:
        sim.advance(min(0.05, 0.3 - sim.time))
    (model,) = sim.body_models()
    with render.Renderer(moving, size=(w, h), context=ctx) as r:
        r.draw_solver(sim)
        img = r.read().astype(float)
    bare = scene.replace(obstacles=[], effects=["gravity", "viscosity"])
    with render.Renderer(bare, size=(w, h), context=ctx) as r:
        r.draw_solver(sphcore.Solver(bare, backend="cpu", positions=sim.positions, velocities=sim.velocities))
        bg = r.read().astype(float)
    moved = v @ model[:3, :3].T + model[:3, 3]
    eye, rays = pixel_rays(scene.camera, w, h)
    hit = np.isfinite(ray_cast(eye, rays, moved, f)[0])
    at_rest = np.isfinite(ray_cast(eye, rays, v, f)[0])
    # the particles are drawn over both images alike: compare where neither has one
    drawn = np.abs(img - bg).sum(axis=2) > 6
    band = edge_band(hit)
    assert hit.sum() > 300 and np.all(drawn[~band] == hit[~band])
    assert (hit != at_rest).sum() > 200  # it did move on screen
    R, d, _, _ = sim.scene.obstacles[0].motion.pose(np.array(sim.time))
    np.testing.assert_allclose(model[:3, :3], R, atol=1e-12)
