"""The renderer: particles as shaded sphere impostors over an environment cubemap (moderngl, GLSL).

The look is the starting point's (shaders/particles.frag says it formula by formula). This module
holds what the shaders need and what tests check independently: the camera matrices (`look_at`,
`perspective`, glm's conventions, NumPy, row-major: clip = P @ V @ [x, 1]), the environment
(`environment_color`, `cubemap_faces`, `load_cubemap_images`) and the per-particle foam factor
(`foam_factor`).

Transparency: sprites are drawn back to front. Each frame the particles are sorted by their depth
along the camera's view axis (NumPy, a stable radix sort of the depth quantised to 16 bits) and
drawn through an index buffer in that order with "over" blending; the depth test (against the
exact per-fragment sphere depth) stays on, so where spheres intersect the nearer surface wins.
Sorting, not an order-independent method: "over" with alpha 0.2 is order dependent, and a sort
gives the exact result from any view.

Diffuse particles (a scene with foam, and only then): streaks added to the image (additive
blending, no depth writes), stretched along their motion. Bubbles are drawn before the water, so
that the water in front of them veils them; spray and foam after it, depth-tested against it.

The look (the scene's `look`): "spheres" is the above; "water" draws one smoothed surface instead
(screen-space fluid rendering), in passes, each run only for that look (`_WaterPasses`, a shader
each): background (environment, obstacles and bubbles, into a texture with its depth); depth (the
spheres' eye-space depth, nearest per pixel); thickness (the spheres' chords summed, half
resolution, blurred); smoothing (the scene's depth filter, narrow-range or bilateral, x then y per
iteration); normals (from the smoothed depth); composite (refraction, Beer-Lambert absorption,
Fresnel reflection, specular; it writes the water's depth); then spray and foam as in the spheres
look. The stage around the fluid (sphcore/stage.py, the scene's [stage]; each part only where the
scene has it, in both looks): the contact shadow's passes before everything (they read the
positions), the floor in the background pass, the glass tank's far walls after it (so that the water
refracts them) and its near walls last, over the image, depth-tested against the fluid.
The water look needs no depth sort and no per-particle foam factor.
Compute shaders (OpenGL 4.3) for depth, thickness and smoothing: the depth and thickness passes
splat each particle's sphere into an image by atomics (water_splat.comp: the pixels of particles.vert's
sprite, tested against the background pass's depth), the filters run a pixel an invocation. Why
(bench/NOTES.md, "Rendering: the water look's passes"): a GPU may run vertex and fragment shaders on
a few of its multiprocessors only, so that the sprite and full-screen passes bound the frame; a
compute dispatch runs on all of them.
Early depth tests (the spheres look): the sprites write each fragment's exact sphere depth
(gl_FragDepth) and discard outside the disc, which would leave the GPU's early depth test off;
particles.vert rasterises each sprite at its sphere's nearest point and particles.frag declares
`depth_greater` (GL_ARB_conservative_depth), so occluded fragments can be rejected before shading.
With `time_passes=True` each pass is timed with GL timer queries (`pass_ms`).

Contexts: headless EGL by default (`create_context`); a window passes its own (sphcore.window).
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import warnings
import weakref
from importlib import resources
from pathlib import Path

import numpy as np

from . import stage as _stage

GL_VERSION = 330  # what the spheres look needs: GLSL 3.30 core (gl_PointCoord, gl_VertexID, gl_FragDepth)
COMPUTE_GL_VERSION = 430  # what the water look needs: compute shaders, image atomics
# The water look's compute shaders: the splats' invocations a group (water_splat.comp), the most
# groups a dispatch row (GL's guaranteed minimum), the image passes' groups (IMAGE_GROUP^2 pixels),
# and the thickness's fixed point (units a metre: 1 um steps, 4 km at most). Passed as #defines.
SPLAT_GROUP = 128
MAX_GROUPS_X = 65535
IMAGE_GROUP = 16
THICKNESS_UNITS = 2**20

#: Direction towards the sun of the generated environment (world space, y up).
SUN_DIRECTION = (0.55, 0.6, 0.58)
OBSTACLE_COLOR = (0.72, 0.7, 0.66)  # a light stone grey
# Diffuse particles (foam): brightness of spray, foam and bubbles, added to the image; the streak's
# width [px] and the time over which a particle's motion stretches it [s].
DIFFUSE_BRIGHTNESS = (0.55, 0.45, 0.25)
DIFFUSE_WIDTH_PX = 3.0
DIFFUSE_STRETCH_S = 0.01
# The water look's fixed choices: the narrow-range filter's threshold and clamp and the bilateral
# filter's depth sigma, in particle radii (Truong & Yuksel's defaults: 10 and 1); the largest
# filter radius in pixels (its cost per pixel grows with it); the thickness blur's radius in
# half-resolution pixels.
NARROW_RANGE_THRESHOLD_RADII = 10.0
NARROW_RANGE_CLAMP_RADII = 1.0
BILATERAL_DEPTH_SIGMA_RADII = 1.0
MAX_FILTER_RADIUS_PX = 32
THICKNESS_BLUR_PX = 3
#: Names of the water look's passes, in the order they run (keys of Renderer.pass_ms).
WATER_PASSES = ("shadow", "background", "depth", "thickness", "smoothing", "normals", "composite", "diffuse", "tank")


class RenderUnavailable(RuntimeError):
    """No usable OpenGL context (or moderngl is not installed); the message says what to do."""


HOW_TO_GET_RENDERING = (
    "rendering needs moderngl and an OpenGL 3.3 driver reachable through EGL: "
    "`pip install moderngl` and, without a GPU driver, Mesa's EGL and llvmpipe "
    "(`apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri`)"
)


# ---------------------------------------------------------------------------------------------
# Shaders


def shader_dir() -> Path:
    """Folder of the GLSL sources.

    In a source checkout (an editable install: python/sphcore/ beside shaders/ and pyproject.toml)
    the live sources in <repo>/shaders, so that edits take effect without a rebuild; otherwise the
    package data sphcore/shaders that the CMake install copies.
    """
    repo = Path(__file__).resolve().parents[2]
    if (repo / "pyproject.toml").is_file() and (repo / "shaders" / "particles.frag").is_file():
        return repo / "shaders"
    installed = resources.files("sphcore") / "shaders"
    if installed.is_dir():
        return Path(str(installed))
    raise RenderUnavailable(f"the GLSL shaders are missing: neither {repo / 'shaders'} nor {installed} exists")


def shader_source(name: str, defines: dict | None = None) -> str:
    """The text of one shader file, e.g. 'particles.frag', with `#define name value` lines for
    `defines` after its #version line."""
    text = (shader_dir() / name).read_text(encoding="utf-8")
    if not defines:
        return text
    version, rest = text.split("\n", 1)
    return "\n".join([version] + [f"#define {k} {v}" for k, v in defines.items()] + [rest])


# ---------------------------------------------------------------------------------------------
# Camera maths (glm::lookAt and glm::perspective, OpenGL clip space with z in [-1, 1])


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def look_at(eye, target, up) -> np.ndarray:
    """The 4x4 view matrix of a camera at `eye` looking at `target` (right-handed, looking down -z)."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    f = _normalize(target - eye)
    s = _normalize(np.cross(f, up))
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """The 4x4 projection matrix for a vertical field of view `fov_deg` and aspect = width / height."""
    t = 1.0 / np.tan(np.radians(fov_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = t / aspect
    m[1, 1] = t
    m[2, 2] = -(far + near) / (far - near)
    m[2, 3] = -2.0 * far * near / (far - near)
    m[3, 2] = -1.0
    return m


def camera_matrices(camera, size) -> tuple[np.ndarray, np.ndarray]:
    """(view, projection) of a scene camera for an image of `size` = (width, height) pixels."""
    w, h = size
    return (look_at(camera.position, camera.target, camera.up),
            perspective(camera.fov_deg, w / h, camera.near, camera.far))


def _gl(m: np.ndarray) -> bytes:
    """A NumPy (row-major) matrix as the column-major float32 bytes GLSL expects."""
    return np.ascontiguousarray(m.T, dtype=np.float32).tobytes()


# ---------------------------------------------------------------------------------------------
# Environment


def environment_color(directions, sun_direction=SUN_DIRECTION) -> np.ndarray:
    """RGB in [0, 1] (float64, shape (..., 3)) of the generated environment seen along `directions`.

    Sky: a gradient from a pale horizon to a blue zenith, with a sun disc and its glow.
    Ground: a warm grey, darker away from the horizon. The two meet in a narrow soft band.
    """
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    y = d[..., 1:2]
    horizon, zenith = np.array([0.86, 0.91, 0.96]), np.array([0.25, 0.48, 0.85])
    sky = horizon + (zenith - horizon) * np.sqrt(np.clip(y, 0.0, 1.0))
    sun = _normalize(np.asarray(sun_direction, dtype=np.float64))
    c = np.clip(d @ sun, 0.0, 1.0)[..., None]
    sky = sky + np.array([1.0, 0.9, 0.7]) * (0.35 * c**64 + 2.0 * (c > np.cos(np.radians(2.0))))
    ground_near, ground_far = np.array([0.62, 0.60, 0.54]), np.array([0.40, 0.38, 0.34])
    ground = ground_near + (ground_far - ground_near) * np.sqrt(np.clip(-y, 0.0, 1.0))
    t = np.clip((y + 0.02) / 0.04, 0.0, 1.0)
    t = t * t * (3.0 - 2.0 * t)  # smoothstep across the horizon band
    return np.clip(ground + (sky - ground) * t, 0.0, 1.0)


def cube_face_directions(n: int) -> np.ndarray:
    """Directions (6, n, n, 3) through the texel centres of a cubemap's faces, in OpenGL's order
    +X, -X, +Y, -Y, +Z, -Z, rows from the first stored row (t = -1) on, columns from s = -1 on."""
    c = (np.arange(n) + 0.5) / n * 2.0 - 1.0
    tc, sc = np.meshgrid(c, c, indexing="ij")  # row index -> t, column index -> s
    one = np.ones_like(sc)
    faces = [
        (one, -tc, -sc),   # +X
        (-one, -tc, sc),   # -X
        (sc, one, tc),     # +Y
        (sc, -one, -tc),   # -Y
        (sc, -tc, one),    # +Z
        (-sc, -tc, -one),  # -Z
    ]
    return np.stack([np.stack(f, axis=-1) for f in faces])


def cubemap_faces(n: int = 256, sun_direction=SUN_DIRECTION) -> np.ndarray:
    """The generated environment as six uint8 RGB faces, shape (6, n, n, 3)."""
    rgb = environment_color(cube_face_directions(n), sun_direction)
    return np.round(rgb * 255.0).astype(np.uint8)


CUBE_FACE_NAMES = (
    ("px", "nx", "py", "ny", "pz", "nz"),
    ("posx", "negx", "posy", "negy", "posz", "negz"),
    ("right", "left", "top", "bottom", "front", "back"),
)


def load_cubemap_images(source) -> np.ndarray:
    """Six square images of one size as cubemap faces (6, n, n, 3) uint8, in the order +X -X +Y -Y +Z -Z.

    `source`: a list of six image paths in that order, or a folder holding px/nx/py/ny/pz/nz,
    posx/negx/..., or right/left/top/bottom/front/back images (.png/.jpg).
    """
    from PIL import Image

    if isinstance(source, (str, os.PathLike)):
        folder = Path(source)
        if not folder.is_dir():
            raise ValueError(f"environment '{folder}' is not a folder of six cubemap images")
        files = {p.stem.lower(): p for p in folder.iterdir() if p.suffix.lower() in (".png", ".jpg", ".jpeg")}
        for names in CUBE_FACE_NAMES:
            if all(n in files for n in names):
                paths = [files[n] for n in names]
                break
        else:
            raise ValueError(f"environment folder '{folder}' lacks six face images named "
                             + " or ".join("/".join(n) for n in CUBE_FACE_NAMES))
    else:
        paths = [Path(p) for p in source]
        if len(paths) != 6:
            raise ValueError(f"an environment needs six face images (+X -X +Y -Y +Z -Z), got {len(paths)}")
    faces = []
    for p in paths:
        try:
            img = np.asarray(Image.open(p).convert("RGB"))
        except OSError as e:
            raise ValueError(f"environment image '{p}' cannot be read: {e}") from None
        if img.shape[0] != img.shape[1] or (faces and img.shape != faces[0].shape):
            raise ValueError(f"environment image '{p}' is {img.shape[1]}x{img.shape[0]}; "
                             "the six faces must be square and of one size")
        faces.append(img)
    return np.stack(faces)


# ---------------------------------------------------------------------------------------------
# Foam


def _smoothstep(lo: float, hi: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def foam_factor(velocities, densities, rest_density: float, *, speed_range=(0.8, 2.0),
                deficit_range=(0.02, 0.1)) -> np.ndarray:
    """Per-particle foam factor in [0, 1] (float32, shape (n,)): fast particles that have lost neighbours.

        foam = smoothstep(s0, s1, |v|) * smoothstep(d0, d1, 1 - rho / rho0)

    |v| is the speed [m/s], 1 - rho/rho0 the density deficit: about 0 inside the fluid, a few per
    cent at its surface (the solver's cohesive pressure keeps surface particles near rho0), up to
    0.8 for a lone drop with the seed's constants. Fast particles inside the fluid and slow ones at
    its surface get no foam; spray and breaking fronts (fast and thinly surrounded) turn white.
    Defaults, read off the seed scene (its block hits the floor at about 1.4 m/s, the splash front
    reaches 2.6 m/s): speeds from 0.8 to 2 m/s, deficits from 0.02 to 0.1.
    """
    v = np.asarray(velocities, dtype=np.float32)
    rho = np.asarray(densities, dtype=np.float32)
    speed = np.sqrt(np.einsum("ij,ij->i", v, v))
    deficit = 1.0 - rho / np.float32(rest_density)
    return (_smoothstep(*speed_range, speed) * _smoothstep(*deficit_range, deficit)).astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Contexts


def create_context(backend: str = "egl", device_index: int = 0):
    """A headless moderngl context (EGL: the GPU driver where there is one, else Mesa): of
    COMPUTE_GL_VERSION where the driver has it (the water look's), else of GL_VERSION (the spheres')."""
    try:
        import moderngl
    except ImportError:
        raise RenderUnavailable(f"moderngl is not installed; {HOW_TO_GET_RENDERING}") from None
    kwargs = {"device_index": device_index} if backend == "egl" else {}
    try:
        return moderngl.create_standalone_context(require=COMPUTE_GL_VERSION, backend=backend, **kwargs)
    except Exception:  # glcontext raises plain Exceptions; a driver without 4.3 may still have 3.3
        pass
    try:
        return moderngl.create_standalone_context(require=GL_VERSION, backend=backend, **kwargs)
    except Exception as e:
        msg = " ".join(str(e).split()) or type(e).__name__
        raise RenderUnavailable(f"no OpenGL {GL_VERSION // 100}.{GL_VERSION // 10 % 10} context "
                                f"through {backend.upper()} ({msg}); {HOW_TO_GET_RENDERING}") from None


def context_info(ctx) -> dict:
    return {"renderer": ctx.info.get("GL_RENDERER", "?"), "vendor": ctx.info.get("GL_VENDOR", "?"),
            "version": ctx.info.get("GL_VERSION", "?")}


# ---------------------------------------------------------------------------------------------
# The renderer


class _InstanceBatch:
    """A growing buffer of diffuse-particle records (3f position, 3f velocity, 1f kind), drawn as
    instanced quads (a triangle strip of 4 corners) with `program`."""

    RECORD = "3f 3f 1f/i"

    def __init__(self, ctx, program):
        import moderngl

        self._mgl = moderngl
        self.ctx, self.program = ctx, program
        corners = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]], dtype=np.float32)
        self.corners = ctx.buffer(corners.tobytes())
        self.capacity = 0
        self.vbo = self.vao = None

    def render(self, records: np.ndarray) -> None:
        n = len(records)
        if n > self.capacity:
            for b in (self.vao, self.vbo):
                if b is not None:
                    b.release()
            self.capacity = max(1024, 1 << (n - 1).bit_length())
            self.vbo = self.ctx.buffer(reserve=self.capacity * records.itemsize * records.shape[1], dynamic=True)
            self.vao = self.ctx.vertex_array(self.program, [(self.corners, "2f", "in_corner"),
                                                            (self.vbo, self.RECORD, "in_position", "in_velocity", "in_kind")])
        self.vbo.write(records)
        self.vao.render(self._mgl.TRIANGLE_STRIP, vertices=4, instances=n)

    def release(self) -> None:
        for b in (self.vao, self.vbo, self.corners):
            if b is not None:
                b.release()


class _PassTimer:
    """GL timer queries around named passes (only when enabled: reading one waits for the GPU).
    moderngl 5 has no Query.release: the queries live as long as the context."""

    def __init__(self, ctx, enabled: bool):
        self.ctx, self.enabled = ctx, enabled
        self._queries: dict = {}
        self._ran: list[str] = []

    @contextlib.contextmanager
    def time(self, name: str):
        if not self.enabled:
            yield
            return
        query = self._queries.get(name)
        if query is None:
            query = self._queries[name] = self.ctx.query(time=True)
        self._ran.append(name)
        with query:
            yield

    def results_ms(self) -> dict[str, float]:
        """Milliseconds of each pass that ran since the last call, in the order they ran."""
        out = {name: self._queries[name].elapsed / 1e6 for name in self._ran}
        self._ran = []
        return out


class _WaterPasses:
    """The water look's programs and textures (the module docstring lists the passes), for one
    image size at a time; made only for a scene whose look is "water"."""

    def __init__(self, ctx, scene, radius: float, environment_light: bool):
        import moderngl

        if ctx.version_code < COMPUTE_GL_VERSION:
            raise RenderUnavailable(
                f"the water look needs OpenGL {COMPUTE_GL_VERSION // 100}.{COMPUTE_GL_VERSION // 10 % 10} "
                f"(compute shaders); this context is {ctx.info.get('GL_VERSION', '?')}. Use look = \"spheres\", "
                "or a driver with OpenGL 4.3 (Mesa's llvmpipe has it)")
        self._mgl, self.ctx = moderngl, ctx
        self.settings = scene.water_look
        self.radius = radius
        # particle volume over sphere volume: the thickness sum then estimates the path length
        self.volume_ratio = (scene.particle_mass / scene.rest_density) / (4.0 / 3.0 * np.pi * radius**3)
        full_screen = shader_source("background.vert")
        narrow = int(self.settings.depth_filter == "narrow_range")
        units = {"THICKNESS_UNITS": f"{THICKNESS_UNITS:.1f}", "IMAGE_GROUP": IMAGE_GROUP}
        # the splats: depth (full resolution) and thickness (half), each with the background pass's
        # depth to test against (frames whose background pass left depth) or without
        self.splat = {(depth, scene_depth): ctx.compute_shader(shader_source("water_splat.comp", {
            "DEPTH": int(depth), "SCENE_DEPTH": int(scene_depth), "SCALE": 1 if depth else 2, "SPLAT_GROUP": SPLAT_GROUP,
            **units}))
            for depth in (True, False) for scene_depth in (False, True)}
        self.clear = ctx.compute_shader(shader_source("water_clear.comp", {"IMAGE_GROUP": IMAGE_GROUP}))
        # the first direction of each filter reads its splat's image, the others a float image
        self.blur = {raw: ctx.compute_shader(shader_source("water_blur_thickness.comp", {"RAW_SOURCE": int(raw), **units}))
                     for raw in (True, False)}
        self.filter = {raw: ctx.compute_shader(shader_source("water_filter_depth.comp", {
            "NARROW_RANGE": narrow, "MAX_RADIUS_PX": MAX_FILTER_RADIUS_PX, "RAW_SOURCE": int(raw), "IMAGE_GROUP": IMAGE_GROUP}))
            for raw in (True, False)}
        self.normals = ctx.program(vertex_shader=full_screen, fragment_shader=shader_source("water_normals.frag"))
        self.composite = ctx.program(vertex_shader=full_screen, fragment_shader=shader_source(
            "water_composite.frag", {"ENVIRONMENT_LIGHT": int(environment_light)}))
        self.environment_light = environment_light
        self._full_screen = {prog: ctx.vertex_array(prog, []) for prog in (self.normals, self.composite)}
        self.positions = None
        self._resources: list = []
        self.size = None

    def bind_positions(self, vbo) -> None:
        """The renderer's position buffer (x, y, z per particle, float32), which the splats read."""
        self.positions = vbo

    def resize(self, size) -> None:
        if self.size == size:
            return
        self._release_targets()
        ctx, mgl = self.ctx, self._mgl
        w, h = size
        half = (max(1, (w + 1) // 2), max(1, (h + 1) // 2))

        def texture(sz, components, dtype, filtered=False):
            t = ctx.texture(sz, components, dtype=dtype)
            t.filter = (mgl.LINEAR, mgl.LINEAR) if filtered else (mgl.NEAREST, mgl.NEAREST)
            t.repeat_x = t.repeat_y = False
            self._resources.append(t)
            return t

        def target(colour, depth=None):
            f = ctx.framebuffer(color_attachments=[colour], depth_attachment=depth)
            self._resources.append(f)
            return f

        self.scene_colour = texture(size, 4, "f1", filtered=True)
        self.scene_depth = ctx.depth_texture(size)
        self.scene_depth.compare_func = ""  # read as values, not compared
        self.scene_depth.filter = (mgl.NEAREST, mgl.NEAREST)
        self._resources.append(self.scene_depth)
        self.scene_fbo = target(self.scene_colour, self.scene_depth)
        self.raw_depth = texture(size, 1, "u4")  # the depth splat's: eye depth's float bits
        self.smoothed = [texture(size, 1, "f4") for _ in range(2)]
        self.normal_map = texture(size, 4, "f2")
        self.normals_fbo = target(self.normal_map)
        self.half_size = half
        self.raw_thickness = texture(half, 1, "u4")  # the thickness splat's: fixed point
        self.thick = [texture(half, 1, "f4", filtered=True) for _ in range(2)]
        self.size = size

    def _run(self, prog, size) -> None:
        """One dispatch of an image's compute shader, IMAGE_GROUP^2 pixels a group, then a barrier."""
        prog.run(-(-size[0] // IMAGE_GROUP), -(-size[1] // IMAGE_GROUP))
        self.ctx.memory_barrier()

    def _splat(self, n: int, image, depth: bool, scene_depth: bool, view, proj) -> None:
        """The depth or thickness splat of n particles into `image` (water_splat.comp)."""
        image.bind_to_image(0, read=True, write=True)
        self.clear["value"].value = 0xFFFFFFFF if depth else 0
        self._run(self.clear, image.size)
        if not n:
            return
        prog = self.splat[(depth, scene_depth)]
        prog["view"].write(_gl(view))
        prog["projection"].write(_gl(proj))
        prog["radius"].value = self.radius
        prog["count"].value = n
        if not depth:
            prog["volumeRatio"].value = float(self.volume_ratio)
        if scene_depth:
            prog["sceneDepth"].value = 1
        self.positions.bind_to_storage_buffer(0)
        groups = -(-n // SPLAT_GROUP)
        rows = -(-groups // MAX_GROUPS_X)
        prog.run(-(-groups // rows), rows)
        self.ctx.memory_barrier()

    def _filter(self, programs, source, outputs, passes: int, sampler: str):
        """A separable filter's directions, x then y, `passes` times: the first reads `source` (a
        splat's image, with programs[True]), pass k writes outputs[k % 2]; returns the last written."""
        for k in range(2 * passes):
            prog = programs[k == 0]
            dst = outputs[k % 2]
            source.use(location=2)
            prog[sampler].value = 2
            prog["direction"].value = (1, 0) if k % 2 == 0 else (0, 1)
            dst.bind_to_image(0, read=False, write=True)
            self._run(prog, dst.size)
            source = dst
        return source

    def draw(self, n: int, target, view, proj, inv_view, light, timer: _PassTimer, scene_depth: bool = True) -> None:
        """The passes after the background (already in scene_fbo): depth, thickness, smoothing,
        normals, then the composite into `target`. scene_depth: whether the background pass may have
        left depth (obstacles); without, its depth is the cleared 1 everywhere, and the splats skip
        their tests against it."""
        mgl, ctx = self._mgl, self.ctx
        w, h = self.size
        self.scene_depth.use(location=1)

        with timer.time("depth"):
            self._splat(n, self.raw_depth, True, scene_depth, view, proj)

        with timer.time("thickness"):
            self._splat(n, self.raw_thickness, False, scene_depth, view, proj)
            for prog in self.blur.values():
                prog["blurRadius"].value = THICKNESS_BLUR_PX
            # x into thick[1], y into thick[0] (the composite's)
            self._filter(self.blur, self.raw_thickness, self.thick[::-1], 1, "thickness")

        with timer.time("smoothing"):
            r = self.radius
            for f in self.filter.values():
                f["radiusPxPerDepth"].value = float(self.settings.depth_filter_radius * r * proj[1, 1] * h / 2)
                if "threshold" in f:  # narrow range
                    f["threshold"].value = NARROW_RANGE_THRESHOLD_RADII * r
                    f["clampDepth"].value = NARROW_RANGE_CLAMP_RADII * r
                else:
                    f["depthSigma"].value = BILATERAL_DEPTH_SIGMA_RADII * r
            source = self._filter(self.filter, self.raw_depth, self.smoothed,
                                  self.settings.depth_filter_iterations, "depth")
            self.surface_depth = source

        with timer.time("normals"):
            self.normals_fbo.use()
            ctx.viewport = (0, 0, w, h)
            nm = self.normals
            source.use(location=2)
            nm["depth"].value = 2
            nm["viewport"].value = (float(w), float(h))
            nm["focal"].value = (float(proj[0, 0]), float(proj[1, 1]))
            self._full_screen[nm].render(mgl.TRIANGLES, vertices=3)

        with timer.time("composite"):
            target.use()
            ctx.viewport = (0, 0, w, h)
            c = self.composite
            self.scene_colour.use(location=3)
            self.normal_map.use(location=4)
            self.thick[0].use(location=5)
            source.use(location=2)
            for name, unit in (("sceneColor", 3), ("sceneDepth", 1), ("eyeDepth", 2), ("normals", 4),
                               ("thickness", 5)):
                c[name].value = unit
            c["projection"].write(_gl(proj))
            c["invView"].write(_gl(inv_view))
            c["viewport"].value = (float(w), float(h))
            c["absorption"].value = tuple(self.settings.absorption)
            c["lightPos"].value = tuple(light.position)
            c["lightColor"].value = tuple(light.color)
            if self.environment_light:
                c["skybox"].value = 0
            ctx.enable(mgl.DEPTH_TEST)
            ctx.depth_func = "1"  # always: the composite writes every pixel's depth
            self._full_screen[c].render(mgl.TRIANGLES, vertices=3)
            ctx.depth_func = "<"
            ctx.disable(mgl.DEPTH_TEST)

    def images(self) -> dict[str, np.ndarray]:
        """The last frame's pass outputs (Renderer.water_pass_images says what each is)."""

        def read(tex, components, dtype):
            w, h = tex.size
            return np.frombuffer(tex.read(alignment=1), dtype=dtype).reshape(h, w, components)[::-1]

        bits = read(self.raw_depth, 1, np.uint32)[..., 0]
        depth = np.where(bits == 0xFFFFFFFF, np.uint32(0), bits).view(np.float32)  # 0: no water
        return {"background": read(self.scene_colour, 4, np.uint8)[..., :3].astype(np.float32) / np.float32(255.0),
                "depth": depth,
                "smoothed_depth": read(self.surface_depth, 1, np.float32)[..., 0].copy(),
                "normals": read(self.normal_map, 4, np.float16)[..., :3].astype(np.float32),
                "thickness": read(self.thick[0], 1, np.float32)[..., 0].copy()}

    def _release_targets(self) -> None:
        for r in self._resources:
            r.release()
        self._resources = []

    def release(self) -> None:
        self._release_targets()
        for vao in self._full_screen.values():
            vao.release()
        for prog in (*self.splat.values(), self.clear, *self.blur.values(), *self.filter.values(), self.normals,
                     self.composite):
            prog.release()


class Renderer:
    """Renders particle states of `scene` (its camera, light, water colour) into images.

    size: (width, height) in pixels. context: a moderngl context (default: a headless EGL one).
    radius: sphere radius [m] (default 0.5 * scene.smoothing_radius). base_alpha: opacity of
    foam-free water (0.2 in the starting point). env_weight: share of the environment term in the
    colour. environment: six cubemap images (see load_cubemap_images), default the scene's
    `environment` field where it has one, else the generated sky and ground. time_passes: time each
    pass with GL timer queries; `pass_ms` then holds the last frame's milliseconds per pass.
    The scene's `look` picks the passes (the module docstring says which).
    """

    def __init__(self, scene, size=(800, 600), context=None, *, radius=None, base_alpha=0.2,
                 env_weight=0.5, environment=None, cubemap_size=256, time_passes=False):
        import moderngl

        self._mgl = moderngl
        self.scene = scene
        self._camera = scene.camera  # without a position: framed for each image size (camera_for)
        self._views: dict = {}  # (width, height) -> (camera, light) of _camera: framing is worked out once a size
        self.water_color = tuple(scene.water_color)
        self.radius = float(radius if radius is not None else 0.5 * scene.smoothing_radius)
        if not self.radius > 0:
            raise ValueError(f"radius must be > 0, got {radius!r}")
        self.base_alpha = float(base_alpha)
        self.env_weight = float(env_weight)
        # the scene's look: without environment reflections the program has no cubemap terms at all
        self.environment_light = bool(getattr(scene, "environment_reflections", True))
        self._own_context = context is None
        self.ctx = create_context() if context is None else context
        self.info = context_info(self.ctx)
        self.look = getattr(scene, "look", "spheres")
        self._timer = _PassTimer(self.ctx, time_passes)
        self.pass_ms: dict[str, float] = {}

        # each look builds only its own programs: spheres, or the water passes
        self._particles = self._water = None
        if self.look == "water":
            self._water = _WaterPasses(self.ctx, scene, self.radius, self.environment_light)
        else:
            self._particles = self.ctx.program(
                vertex_shader=shader_source("particles.vert"),
                fragment_shader=shader_source("particles.frag", {"ENVIRONMENT_LIGHT": int(self.environment_light)}))
        self._background = self.ctx.program(vertex_shader=shader_source("background.vert"),
                                            fragment_shader=shader_source("background.frag"))
        self._background_vao = self.ctx.vertex_array(self._background, [])
        self._flip = self.ctx.program(vertex_shader=shader_source("background.vert"),
                                      fragment_shader=shader_source("flip_rows.frag"))
        self._flip_vao = self.ctx.vertex_array(self._flip, [])
        # the scene's obstacles: a pass of their own, only where the scene has some
        self._obstacles = self._obstacle_vbo = self._obstacle_vao = None
        obstacles = tuple(getattr(scene, "obstacles", ()))
        # a moving obstacle is drawn at its pose each frame (draw_solver: Solver.body_models), by a
        # draw of its own triangles; without moving ones, all in one draw
        self._moving_obstacles = any(o.motion is not None for o in obstacles)
        self._obstacle_models = [np.eye(4)] * len(obstacles)
        if obstacles:
            meshes = [o.render_triangles() for o in obstacles]
            counts = [len(x) for x, _ in meshes]
            self._obstacle_ranges = list(zip(np.cumsum([0] + counts[:-1]).tolist(), counts))
            vertices = np.concatenate([np.concatenate([x, n], axis=1) for x, n in meshes]).astype(np.float32)
            self._obstacles = self.ctx.program(vertex_shader=shader_source("body.vert"),
                                               fragment_shader=shader_source("obstacle.frag"))
            self._obstacle_vbo = self.ctx.buffer(np.ascontiguousarray(vertices).tobytes())
            self._obstacle_vao = self.ctx.vertex_array(
                self._obstacles, [(self._obstacle_vbo, "3f 3f", "in_position", "in_normal")])

        # the stage (sphcore/stage.py): each of the tank, the floor and its contact shadow a pass of
        # its own, only where the scene's [stage] asks for it
        st = scene.stage
        self._shadow = self._floor = self._tank = None
        if st.floor and st.shadow > 0:
            self._shadow = _stage.ContactShadow(self.ctx, scene, scene.particle_mass / scene.rest_density,
                                                _stage.floor_level(scene, self.radius))
        if st.floor:
            self._floor = _stage.Floor(self.ctx, scene, self.radius, self._shadow)
        if st.tank:
            self._tank = _stage.GlassTank(self.ctx, scene, margin=self.radius, floor=st.floor)

        # the scene's foam: a pass of its own, only where the scene has it (bubbles, the rest)
        self._diffuse = None
        self._diffuse_batches: tuple[_InstanceBatch, ...] = ()
        if getattr(scene, "foam", None) is not None:
            self._diffuse = self.ctx.program(vertex_shader=shader_source("diffuse.vert"),
                                             fragment_shader=shader_source("diffuse.frag"))
            self._diffuse_batches = (_InstanceBatch(self.ctx, self._diffuse), _InstanceBatch(self.ctx, self._diffuse))

        environment = environment if environment is not None else getattr(scene, "environment", None)
        faces = load_cubemap_images(environment) if environment else cubemap_faces(cubemap_size)
        n = faces.shape[1]
        self._skybox = self.ctx.texture_cube((n, n), 3, np.ascontiguousarray(faces).tobytes())
        self._skybox.filter = (moderngl.LINEAR, moderngl.LINEAR)
        self._skybox.repeat_x = self._skybox.repeat_y = False

        self._capacity = 0
        self._vbo_pos = self._vbo_foam = self._ibo = self._vao = None
        self._device_positions = True  # draw_solver: a CUDA solver writes the water look's positions itself
        self._device_writers = weakref.WeakSet()  # the solvers that did (into self._vbo_pos)
        self.fbo = self._flipped_fbo = None
        self.size = None
        self.resize(size)

    # --- setup -----------------------------------------------------------------------------------
    def resize(self, size) -> None:
        w, h = (int(x) for x in size)
        if w < 1 or h < 1:
            raise ValueError(f"size must be positive (width, height), got {size!r}")
        if self.size == (w, h):
            return
        self._release_framebuffers()
        self.size = (w, h)
        # the frame in a texture, so that read() can turn it top row first on the GPU (flip_rows.frag)
        self.fbo = self.ctx.framebuffer(color_attachments=[self.ctx.texture((w, h), 4)],
                                        depth_attachment=self.ctx.depth_renderbuffer((w, h)))
        self._flipped_fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((w, h), 4)])

    def _release_framebuffers(self) -> None:
        for f in (self.fbo, self._flipped_fbo):
            if f is not None:
                for a in (*f.color_attachments, f.depth_attachment, f):
                    if a is not None:
                        a.release()

    def _reserve(self, n: int) -> None:
        if n <= self._capacity:
            return
        self._release_device_writers()
        for b in (self._vao, self._vbo_pos, self._vbo_foam, self._ibo):
            if b is not None:
                b.release()
        cap = max(1024, 1 << (n - 1).bit_length())
        self._vbo_pos = self.ctx.buffer(reserve=cap * 12, dynamic=True)
        if self._water is not None:  # positions only: no foam factor, no draw order
            self._water.bind_positions(self._vbo_pos)
        else:
            self._vbo_foam = self.ctx.buffer(reserve=cap * 4, dynamic=True)
            self._ibo = self.ctx.buffer(reserve=cap * 4, dynamic=True)
            self._vao = self.ctx.vertex_array(
                self._particles, [(self._vbo_pos, "3f", "in_position"), (self._vbo_foam, "f", "in_foam")],
                index_buffer=self._ibo, index_element_size=4)
        self._capacity = cap

    def _release_device_writers(self) -> None:
        """Before the position buffer goes: the CUDA solvers that wrote into it let it go (they keep
        it registered with CUDA between frames)."""
        for solver in list(self._device_writers):
            solver.release_gl_buffer(self._vbo_pos.glo)
        self._device_writers.clear()

    @property
    def camera(self):
        """The camera for the current image size: the scene's, or where it gives no position, the
        framed one (stage.framed_camera). Setting it fixes it (a Camera with a position and target)."""
        return self.camera_for(self.size)

    @camera.setter
    def camera(self, camera) -> None:
        self._camera = camera
        self._views.clear()

    def _view(self, size):
        """The camera and light for an image of `size`: the scene's, or where they give no position,
        the framed ones (stage.framed_camera, stage.framed_light), worked out once a size."""
        size = tuple(int(x) for x in size)
        if size not in self._views:
            camera = self._camera
            if camera.position is None:
                camera = _stage.framed_camera(self.scene, size[0] / size[1], margin=self.radius, camera=camera)
            light = self.scene.light if self.scene.light.position is not None else _stage.framed_light(self.scene, camera)
            self._views[size] = (camera, light)
        return self._views[size]

    def camera_for(self, size):
        """The camera for an image of `size` = (width, height) pixels."""
        return self._view(size)[0]

    @property
    def light(self):
        """The light for the current camera."""
        return self._view(self.size)[1]

    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """(view, projection) of the current camera and size."""
        return camera_matrices(self.camera, self.size)

    # --- drawing ---------------------------------------------------------------------------------
    def _foam(self, n, velocities, densities, foam) -> np.ndarray:
        if foam is not None:
            f = np.broadcast_to(np.asarray(foam, dtype=np.float32), (n,)) if np.ndim(foam) == 0 \
                else np.asarray(foam, dtype=np.float32)
            if f.shape != (n,):
                raise ValueError(f"foam must have shape ({n},) to match positions, got {f.shape}")
            return np.ascontiguousarray(f)
        if velocities is not None and densities is not None:
            return foam_factor(velocities, densities, self.scene.rest_density)
        return np.zeros(n, dtype=np.float32)

    def _diffuse_records(self, diffuse) -> tuple[np.ndarray, np.ndarray]:
        """The diffuse particles as instance records (position, velocity, kind): bubbles, the rest."""
        x = np.asarray(diffuse["positions"], dtype=np.float32).reshape(-1, 3)
        v = np.asarray(diffuse["velocities"], dtype=np.float32).reshape(-1, 3)
        kinds = np.asarray(diffuse["kinds"]).reshape(-1)
        if v.shape != x.shape or kinds.shape != (len(x),):
            raise ValueError(f"diffuse: positions {x.shape}, velocities {v.shape} and kinds {kinds.shape} must agree")
        records = np.ascontiguousarray(np.concatenate([x, v, kinds[:, None].astype(np.float32)], axis=1))
        bubble = kinds == 2
        return records[bubble], records[~bubble]

    def _draw_diffuse(self, target, batch: "_InstanceBatch", records, view, proj, w, h) -> None:
        if len(records) == 0:
            return
        mgl, ctx, d = self._mgl, self.ctx, self._diffuse
        d["view"].write(_gl(view))
        d["projection"].write(_gl(proj))
        d["viewport"].value = (float(w), float(h))
        d["width"].value = DIFFUSE_WIDTH_PX
        d["stretch_time"].value = DIFFUSE_STRETCH_S
        d["kindBrightness"].value = DIFFUSE_BRIGHTNESS
        ctx.enable(mgl.DEPTH_TEST | mgl.BLEND)
        ctx.depth_func = "<"
        target.depth_mask = False  # streaks add light; they hide nothing
        target.use()
        ctx.blend_func = mgl.ONE, mgl.ONE
        batch.render(records)
        target.depth_mask = True
        target.use()
        ctx.disable(mgl.DEPTH_TEST | mgl.BLEND)

    def draw_solver(self, solver, framebuffer=None) -> None:
        """Draw a solver's state: its particles and, in a scene with foam, its diffuse particles.

        The water look needs the positions only, and takes a CUDA solver's on the GPU: the solver
        copies them into the renderer's vertex buffer (CUDA-OpenGL interop), with no round trip
        through the host (12 MB each way at 1M particles). Where it cannot (a context on another
        device or driver) the renderer warns once and reads and uploads them instead."""
        diffuse = solver.diffuse() if self._diffuse is not None else None
        if self._moving_obstacles:
            self._obstacle_models = solver.body_models()
        if self._water is not None and self._device_positions and solver.backend == "cuda":
            n = solver.n_particles
            self._reserve(max(n, 1))
            try:
                self._device_writers.add(solver)
                solver.write_positions_to_gl_buffer(self._vbo_pos.glo)
            except (RuntimeError, ValueError) as e:
                self._device_positions = False
                warnings.warn(f"{e}; the renderer reads the positions and uploads them instead", RuntimeWarning,
                              stacklevel=2)
            else:
                self._draw(n, None, None, None, None, framebuffer, diffuse)
                return
        self.draw(solver.positions, solver.velocities, solver.densities, framebuffer=framebuffer, diffuse=diffuse)

    def render_solver(self, solver) -> np.ndarray:
        """A solver's state as an image (draw_solver, then read)."""
        self.draw_solver(solver)
        return self.read()

    def draw(self, positions, velocities=None, densities=None, foam=None, framebuffer=None, diffuse=None) -> None:
        """Draw one state into `framebuffer` (default: the renderer's own offscreen one). diffuse: the
        diffuse particles (Solver.diffuse(): positions, velocities, kinds), in a scene with foam.
        The water look uses positions only (foam there is the diffuse particles)."""
        x = np.ascontiguousarray(np.asarray(positions, dtype=np.float32).reshape(-1, 3))
        self._draw(len(x), x, velocities, densities, foam, framebuffer, diffuse)

    def _draw(self, n, x, velocities, densities, foam, framebuffer, diffuse) -> None:
        """draw() of n particles at x, float32 (n, 3); x None: the water look's positions are already
        in the vertex buffer (draw_solver)."""
        if diffuse is not None and self._diffuse is None:
            raise ValueError(f"diffuse particles given, but scene {self.scene.name!r} has no foam")
        fbo = framebuffer if framebuffer is not None else self.fbo
        w, h = fbo.size if framebuffer is not None else self.size
        camera, light = self._view((w, h))
        view, proj = camera_matrices(camera, (w, h))
        inv_view = np.linalg.inv(view)
        mgl, ctx, timer = self._mgl, self.ctx, self._timer
        bubbles = rest = None
        if diffuse is not None:
            bubbles, rest = self._diffuse_records(diffuse)

        # the positions first: the contact shadow reads them before the background pass
        self._reserve(max(n, 1))
        if n and x is not None:
            self._vbo_pos.write(x)
        if self._shadow is not None:
            with timer.time("shadow"):
                self._shadow.draw(self._vbo_pos, n)

        if self._water is not None:
            self._water.resize((w, h))
            background_fbo = self._water.scene_fbo
        else:
            f = self._foam(n, velocities, densities, foam)
            background_fbo = fbo
        with timer.time("background"):
            background_fbo.use()
            ctx.viewport = (0, 0, w, h)
            ctx.clear(0.0, 0.0, 0.0, 1.0, depth=1.0)
            self._skybox.use(location=0)
            self._draw_background(view, proj, inv_view, camera, light)
            if self._tank is not None:  # behind the fluid (and the bubbles in it): the water refracts it
                self._tank.draw(background_fbo, "inside", view, proj, camera.position)
            if bubbles is not None:  # behind the water: veiled by it (and, as water, refracted)
                self._draw_diffuse(background_fbo, self._diffuse_batches[0], bubbles, view, proj, w, h)

        if self._water is not None:
            # depth in the background pass that may hide water: only the obstacles' (the floor lies
            # below every sphere, the tank's glass and the bubbles write none)
            scene_depth = self._obstacles is not None
            self._water.draw(n, fbo, view, proj, inv_view, light, timer, scene_depth=scene_depth)
        elif n:
            self._draw_spheres(x, f, view, proj, inv_view, h, timer, camera, light)
        if rest is not None:
            with timer.time("diffuse"):
                self._draw_diffuse(fbo, self._diffuse_batches[1], rest, view, proj, w, h)  # spray and foam, on top
        if self._tank is not None:
            with timer.time("tank"):
                self._skybox.use(location=0)
                self._tank.draw(fbo, "outside", view, proj, camera.position)
        if timer.enabled:
            self.pass_ms = timer.results_ms()

    def _draw_background(self, view, proj, inv_view, camera, light) -> None:
        """The environment behind everything, the floor over it, and the scene's obstacles (depth-tested)."""
        mgl, ctx = self._mgl, self.ctx
        ctx.disable(mgl.DEPTH_TEST | mgl.BLEND)
        bg = self._background
        bg["invProjection"].write(_gl(np.linalg.inv(proj)))
        bg["invView"].write(_gl(inv_view))
        bg["skybox"].value = 0
        self._background_vao.render(mgl.TRIANGLES, vertices=3)
        if self._floor is not None:
            self._floor.draw(view, proj, SUN_DIRECTION)
        if self._obstacles is not None:
            o = self._obstacles
            o["view"].write(_gl(view))
            o["projection"].write(_gl(proj))
            o["lightPos"].value = tuple(light.position)
            o["lightColor"].value = tuple(light.color)
            o["viewPos"].value = tuple(camera.position)
            o["obstacleColor"].value = OBSTACLE_COLOR
            ctx.enable(mgl.DEPTH_TEST)
            ctx.depth_func = "<"
            if self._moving_obstacles:
                for (first, count), model in zip(self._obstacle_ranges, self._obstacle_models):
                    o["model"].write(_gl(model))
                    self._obstacle_vao.render(mgl.TRIANGLES, vertices=count, first=first)
            else:
                o["model"].write(_gl(np.eye(4)))
                self._obstacle_vao.render(mgl.TRIANGLES)
            ctx.disable(mgl.DEPTH_TEST)

    def _draw_spheres(self, x, foam, view, proj, inv_view, h, timer: _PassTimer, camera, light) -> None:
        """The spheres look: translucent sphere impostors, back to front. The pass's timer ("spheres")
        holds the GPU's drawing only: the CPU's depth sort and the uploads come before it (inside it,
        the GPU would count its idle wait for them)."""
        mgl, ctx, n = self._mgl, self.ctx, len(x)
        # Back-to-front order: depth along the view axis, quantised to 16 bits, stable radix sort.
        forward = (-view[2, :3]).astype(np.float32)
        depth = x @ forward
        lo, hi = float(depth.min()), float(depth.max())
        scale = 65535.0 / (hi - lo) if hi > lo else 0.0
        key = ((hi - depth) * np.float32(scale)).astype(np.uint16)  # 0 = farthest
        order = np.argsort(key, kind="stable").astype(np.uint32)

        self._vbo_foam.write(foam)  # (the positions are in _vbo_pos already: _draw wrote them)
        self._ibo.write(order)

        p = self._particles
        p["view"].write(_gl(view))
        p["projection"].write(_gl(proj))
        p["invView"].write(_gl(inv_view))
        p["radius"].value = self.radius
        p["viewport_height"].value = float(h)
        p["lightPos"].value = tuple(light.position)
        p["lightColor"].value = tuple(light.color)
        p["viewPos"].value = tuple(camera.position)
        p["waterColor"].value = self.water_color
        p["baseAlpha"].value = self.base_alpha
        if self.environment_light:
            p["envWeight"].value = self.env_weight
            p["skybox"].value = 0
        with timer.time("spheres"):
            ctx.enable(mgl.DEPTH_TEST | mgl.BLEND | mgl.PROGRAM_POINT_SIZE)
            ctx.depth_func = "<"
            ctx.blend_func = mgl.SRC_ALPHA, mgl.ONE_MINUS_SRC_ALPHA
            self._vao.render(mgl.POINTS, vertices=n)
            ctx.disable(mgl.DEPTH_TEST | mgl.BLEND)

    def water_pass_images(self) -> dict[str, np.ndarray]:
        """The water look's pass outputs of the last frame (float32 arrays, top row first): background
        (h, w, 3) in [0, 1], depth and smoothed_depth (h, w) [m, eye space; 0 = no water], normals
        (h, w, 3) (view space; 0 where no water), thickness (half resolution) [m]."""
        if self._water is None:
            raise ValueError(f"scene {self.scene.name!r} has look {self.look!r}: no water passes to read")
        if self._water.size is None:
            raise ValueError("nothing drawn yet: draw a state first")
        return self._water.images()

    def render(self, positions, velocities=None, densities=None, foam=None) -> np.ndarray:
        """One state as an image: uint8 array (height, width, 3), top row first.

        foam: per-particle factors in [0, 1] (or one number); default foam_factor(velocities,
        densities, scene.rest_density) where both are given, else none.
        """
        self.draw(positions, velocities, densities, foam)
        return self.read()

    def read(self, framebuffer=None) -> np.ndarray:
        """The last frame drawn into `framebuffer` (default: the renderer's own) as a uint8 array
        (height, width, 3), top row first. The renderer's own frame is turned over on the GPU and
        read straight into the array; another framebuffer's rows are turned over on the host."""
        if framebuffer is not None:
            w, h = framebuffer.size
            data = framebuffer.read(viewport=(0, 0, w, h), components=3, alignment=1)
            return np.frombuffer(data, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()
        w, h = self.size
        mgl, ctx = self._mgl, self.ctx
        self._flipped_fbo.use()
        ctx.viewport = (0, 0, w, h)
        ctx.disable(mgl.DEPTH_TEST | mgl.BLEND)
        self.fbo.color_attachments[0].use(location=7)  # a unit no pass binds
        self._flip["frame"].value = 7
        self._flip_vao.render(mgl.TRIANGLES, vertices=3)
        image = np.empty((h, w, 3), dtype=np.uint8)
        self._flipped_fbo.read_into(image, viewport=(0, 0, w, h), components=3, alignment=1)
        return image

    def set_camera(self, **changes) -> None:
        """Change the camera (position, target, up, fov_deg, near, far), starting from the current
        one (a framed camera becomes fixed where it is)."""
        self.camera = dataclasses.replace(self.camera, **changes)

    # --- lifetime --------------------------------------------------------------------------------
    def release(self) -> None:
        if self.ctx is None:
            return
        self._release_device_writers()
        for r in (self._vao, self._vbo_pos, self._vbo_foam, self._ibo, self._background_vao,
                  self._skybox, self._particles, self._background, self._obstacle_vao, self._obstacle_vbo,
                  self._obstacles, *self._diffuse_batches, self._diffuse, self._water, self._tank,
                  self._floor, self._shadow, self._flip_vao, self._flip):
            if r is not None:
                r.release()
        self._release_framebuffers()
        if self._own_context:
            self.ctx.release()
        self.ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()
