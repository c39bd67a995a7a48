"""`python -m sphcore.run`: outputs read back, exports loaded back, errors, the window under Xvfb.

Small images, few frames and steps: the seed scene's 1,000 particles.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sphcore
from sphcore import export, render, run
from helpers import FOAM_TOML, rng_state

FAST = ["--frames", "3", "--steps-per-frame", "2", "--size", "96x64"]


def gl_or_skip():
    try:
        render.create_context().release()
    except render.RenderUnavailable as e:
        pytest.skip(f"no OpenGL context: {e}")


def cli(*args, timeout=120, **kw):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.run([sys.executable, "-m", "sphcore.run", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, **kw)


# --- videos and frames -----------------------------------------------------------------------


def test_mp4_has_the_requested_frames_and_size(tmp_path, capsys):
    gl_or_skip()
    import imageio.v3 as iio

    out = tmp_path / "v.mp4"
    assert run.main([*FAST, "--out", str(out)]) == 0
    frames = iio.imread(out)
    assert frames.shape == (3, 64, 96, 3)
    # non-trivial: not one flat colour, and the water (bluer than anything in the environment) is there
    assert frames.std() > 5
    f = frames[0].astype(int)
    assert ((f[..., 2] - f[..., 0]) > 60).sum() > 5
    summary = capsys.readouterr().out.strip().splitlines()[-1]
    assert str(out) in summary and "3 frames" in summary and "backend cpu" in summary


def test_gif_and_png_frames(tmp_path):
    gl_or_skip()
    import imageio.v3 as iio

    gif = tmp_path / "v.gif"
    assert run.main([*FAST, "--out", str(gif)]) == 0
    frames = iio.imread(gif, index=None)
    assert frames.shape[:3] == (3, 64, 96)
    folder = tmp_path / "frames"
    assert run.main([*FAST, "--out", f"{folder}/"]) == 0
    pngs = sorted(folder.glob("frame_*.png"))
    assert [p.name for p in pngs] == ["frame_000000.png", "frame_000001.png", "frame_000002.png"]
    assert iio.imread(pngs[0]).shape == (64, 96, 3)
    assert not list(folder.glob(".*tmp"))  # no leftovers of the atomic writes


def test_look_option_draws_the_water_look(tmp_path, monkeypatch):
    gl_or_skip()
    import imageio.v3 as iio

    drawn = []
    real = render.Renderer.__init__
    monkeypatch.setattr(render.Renderer, "__init__",
                        lambda self, scene, *a, **kw: (drawn.append(scene.look), real(self, scene, *a, **kw))[1])
    images = {}
    for look in ("spheres", "water"):
        folder = tmp_path / look
        assert run.main([*FAST, "--look", look, "--out", f"{folder}/"]) == 0
        images[look] = iio.imread(folder / "frame_000002.png").astype(int)
    assert drawn == ["spheres", "water"]
    assert np.abs(images["water"] - images["spheres"]).max() > 20


def test_interrupted_run_leaves_a_playable_video(tmp_path, monkeypatch):
    gl_or_skip()
    import imageio.v3 as iio

    calls = {"n": 0}
    step = sphcore.Solver.step

    def interrupting_step(self, n=1):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        step(self, n)

    monkeypatch.setattr(sphcore.Solver, "step", interrupting_step)
    out = tmp_path / "cut.mp4"
    assert run.main(["--frames", "50", "--steps-per-frame", "1", "--size", "64x48", "--out", str(out)]) == 130
    assert iio.imread(out).shape == (3, 48, 64, 3)


# --- particle files --------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", export.FORMATS)
def test_export_files_load_back(tmp_path, fmt):
    folder = tmp_path / "p"
    assert run.main(["--no-render", "--frames", "2", "--steps-per-frame", "3", "--export", fmt,
                     "--out", str(folder)]) == 0
    files = sorted(folder.glob(f"frame_*.{fmt}"))
    assert len(files) == 2
    scene = sphcore.load_scene("seed_cube")
    reference = sphcore.Solver(scene, backend="cpu")
    for i, path in enumerate(files):
        if i:
            reference.step(3)
        d = export.read_particles(path)
        assert d["step"] == reference.steps and d["time"] == pytest.approx(reference.time)
        for key in export.FIELDS:
            want = getattr(reference, key)
            assert d[key].dtype == want.dtype and d[key].shape == want.shape
            np.testing.assert_allclose(d[key], want, rtol=1e-5, atol=1e-5 * np.abs(want).max())
    if fmt == "vtk":
        assert (folder / "particles.vtk.series").is_file()


def test_export_of_a_foam_scene_keeps_its_diffuse_particles(tmp_path):
    from sphcore.scene import scene_from_toml
    scene = scene_from_toml(FOAM_TOML)
    x, v = rng_state(scene)
    sim = sphcore.Solver(scene, backend="cpu", positions=x, velocities=v)
    sim.step(3)
    exporter = export.FrameExporter("ply", tmp_path / "p")
    exporter.write(sim)
    with np.load(tmp_path / "p" / "frame_000000_diffuse.npz") as z:
        assert int(z["step"]) == 3 and len(z["positions"]) == sim.n_diffuse > 0
        for k, want in sim.diffuse().items():
            np.testing.assert_array_equal(z[k], want)


def test_export_formats_hold_identical_arrays(tmp_path):
    rng = np.random.default_rng(0)
    arrays = [rng.random((40, 3), dtype=np.float32), rng.random((40, 3), dtype=np.float32),
              rng.random(40, dtype=np.float32), rng.random(40, dtype=np.float32)]
    for fmt in export.FORMATS:
        d = export.read_particles(export.write_particles(fmt, tmp_path / f"a.{fmt}", *arrays, time=0.5, step=7))
        for key, want in zip(export.FIELDS, arrays):
            assert np.array_equal(d[key], want), (fmt, key)
        assert d["time"] == 0.5 and d["step"] == 7


def test_export_files_are_standard(tmp_path):
    """An independent reader (meshio) reads the PLY and VTK files to the same arrays."""
    meshio = pytest.importorskip("meshio")
    rng = np.random.default_rng(1)
    x, v = rng.random((30, 3), dtype=np.float32), rng.random((30, 3), dtype=np.float32)
    rho, p = rng.random(30, dtype=np.float32), rng.random(30, dtype=np.float32)
    m = meshio.read(export.write_vtk(tmp_path / "a.vtk", x, v, rho, p))
    assert np.array_equal(m.points, x) and np.array_equal(m.point_data["velocity"], v)
    assert np.array_equal(m.point_data["pressure"].ravel(), p)
    m = meshio.read(export.write_ply(tmp_path / "a.ply", x, v, rho, p))
    assert np.array_equal(m.points, x) and np.array_equal(m.point_data["density"], rho)


def test_without_gl_it_still_simulates_and_exports(tmp_path, monkeypatch, capsys):
    def no_gl(*a, **k):
        raise render.RenderUnavailable("no OpenGL here (test); " + render.HOW_TO_GET_RENDERING)

    monkeypatch.setattr(render, "create_context", no_gl)
    out = tmp_path / "v.mp4"
    assert run.main([*FAST, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "no rendering" in err and "apt-get install" in err
    assert not out.exists()
    assert len(list((tmp_path / "v_npz").glob("frame_*.npz"))) == 3


# --- options ---------------------------------------------------------------------------------


def test_defaults_and_pacing():
    scene = sphcore.load_scene("seed_cube")
    plan = run.Plan(run.build_parser().parse_args([]), scene)
    assert plan.video == Path("sphcore_out/seed_cube.mp4") and plan.size == (800, 600)
    assert plan.fps == 30 and plan.steps_per_frame == round(1 / (30 * scene.time_step))
    assert (plan.frames - 1) * plan.steps_per_frame * scene.time_step == pytest.approx(3.0, abs=0.05)
    plan = run.Plan(run.build_parser().parse_args(["--fps", "100", "--frames", "4"]), scene)
    assert plan.steps_per_frame == 20 and plan.frames == 4
    args = run.build_parser().parse_args(["--seed", "7", "--scene", "dam_break"])
    assert run._load(args).seed == 7 and run._load(args).name == "dam_break"


def test_help_lists_the_scenes():
    r = cli("--help")
    assert r.returncode == 0
    for name in sphcore.scenes():
        assert name in r.stdout
    for option in ("--scene", "--backend", "--frames", "--steps-per-frame", "--fps", "--size", "--out",
                   "--window", "--export", "--no-render", "--seed"):
        assert option in r.stdout


@pytest.mark.parametrize("args", [
    ["--size", "800by600"],
    ["--frames", "0"],
    ["--steps-per-frame", "2", "--fps", "30"],
    ["--export", "obj"],
    ["--scene", "no_such_scene"],
    ["--scene", "missing.toml"],
    ["--out", "video.avi"],
    ["--size", "97x64", "--out", "odd.mp4"],
    ["--window", "--no-render"],
    ["--look", "glass"],
])
def test_bad_options_fail_with_one_line_and_code_2(args, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as e:
        raise SystemExit(run.main(args))
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "error" in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_unusable_backend_is_code_2(capsys):
    if sphcore.backends()["cuda"]["usable"]:
        pytest.skip("CUDA is usable here")
    assert run.main(["--backend", "cuda", *FAST, "--no-render"]) == 2
    assert "cuda" in capsys.readouterr().err


def test_bad_option_through_the_command(tmp_path):
    r = cli("--size", "0x0", cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--size" in r.stderr


# --- the window ------------------------------------------------------------------------------


def test_window_under_xvfb_saves_a_screenshot(tmp_path):
    if shutil.which("xvfb-run") is None:
        pytest.skip("xvfb-run is not installed (apt-get install xvfb; .ci/run installs it)")
    pytest.importorskip("glfw", reason="the window needs the glfw package")
    shot = tmp_path / "shot.png"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 640x480x24", sys.executable, "-m", "sphcore.run",
                        "--window", "--frames", "3", "--steps-per-frame", "2", "--size", "128x96",
                        "--out", str(shot)], capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 0, r.stderr
    import imageio.v3 as iio

    img = iio.imread(shot)
    assert img.shape == (96, 128, 3) and img.std() > 5
    assert "window closed after 3 frames" in r.stdout


def test_window_without_a_display_is_code_2(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert run.main(["--window", "--frames", "1"]) == 2
    assert "display" in capsys.readouterr().err


def test_checkpoint_every_and_resume_continue_the_run_exactly(tmp_path, monkeypatch):
    import numpy as np

    import sphcore
    from sphcore import run

    monkeypatch.chdir(tmp_path)
    assert run.main(["--no-render", "--frames", "4", "--steps-per-frame", "10", "--checkpoint-every", "2",
                     "--backend", "cpu"]) == 0
    ck = tmp_path / "sphcore_out" / "seed_cube_checkpoint.npz"
    saved = sphcore.Solver.load(ck, backend="cpu")
    assert saved.steps == 30  # frames 0..3: the 4th frame is 30 steps in; saved after it
    assert run.main(["--no-render", "--frames", "3", "--steps-per-frame", "10", "--resume", str(ck),
                     "--backend", "cpu", "--out", str(tmp_path / "resumed")]) == 0
    straight = sphcore.Solver("seed_cube", backend="cpu")
    straight.step(50)
    last = sorted((tmp_path / "resumed").glob("*.npz"))[-1]  # the resumed run's last frame
    with np.load(last) as frame:
        assert int(frame["step"]) == 50
        np.testing.assert_array_equal(frame["positions"], straight.positions)
    assert run.main(["--no-render", "--resume", str(tmp_path / "nope.npz")]) == 2


def test_adaptive_scene_frames_land_on_output_times(tmp_path):
    import sphcore
    from sphcore import run

    scene = sphcore.load_scene("seed_cube").replace(time_stepping="adaptive", gas_constant=800.0)
    path = tmp_path / "adaptive.toml"
    path.write_text(scene.to_toml())
    out = tmp_path / "frames_npz"
    assert run.main(["--scene", str(path), "--no-render", "--export", "npz", "--frames", "4", "--fps", "50",
                     "--backend", "cpu", "--out", str(out)]) == 0
    files = sorted(out.glob("*.npz"))
    assert [f.name for f in files] == [f"frame_{i:06d}.npz" for i in range(4)]
    # frame i is the state at i / 50 s: its time stamp, and the state of a solver advanced there
    reference = sphcore.Solver(scene, backend="cpu")
    steps = []
    for i, f in enumerate(files):
        if i:
            reference.advance(1 / 50)
        d = export.read_particles(f)
        assert d["time"] == pytest.approx(i / 50, abs=1e-12) and reference.time == pytest.approx(i / 50, abs=1e-12)
        assert d["step"] == reference.steps
        for key in export.FIELDS:
            np.testing.assert_array_equal(d[key], getattr(reference, key), err_msg=f"{f.name}: {key}")
        steps.append(d["step"])
    # the steps are the adaptive ones, shorter than the scene's time_step (the CFL limit of k = 800):
    # more of them a frame than a fixed step takes
    assert all(b - a > round(1 / (50 * scene.time_step)) for a, b in zip(steps, steps[1:])), steps


def test_panels_render_side_by_side_each_as_its_own_scene(tmp_path):
    # two_viscosities: the left half of each frame is the low-viscosity scene rendered alone at
    # half the width, the right half the seed's viscosity, both after the same steps
    gl_or_skip()
    import imageio.v3 as iio

    out = tmp_path / "frames"
    assert run.main(["--scene", "two_viscosities", "--frames", "3", "--steps-per-frame", "40", "--size", "96x64",
                     "--backend", "cpu", "--out", f"{out}/"]) == 0
    last = iio.imread(sorted(out.glob("*.png"))[-1])
    assert last.shape == (64, 96, 3)
    scene = sphcore.load_scene("two_viscosities")
    low, seed = scene.panel_scenes()
    assert (low.viscosity, seed.viscosity) == (0.5, 3.5)
    for half, s in ((last[:, :48], low), (last[:, 48:], seed)):
        sim = sphcore.Solver(s, backend="cpu")
        sim.step(80)
        with render.Renderer(s, size=(48, 64)) as r:
            np.testing.assert_array_equal(half, r.render(sim.positions, sim.velocities, sim.densities))
    assert np.abs(last[:, :48].astype(int) - last[:, 48:].astype(int)).max() > 20  # they differ


def test_panel_scenes_are_validated(tmp_path):
    scene = sphcore.load_scene("two_viscosities")
    from sphcore.scene import scene_from_toml
    assert scene_from_toml(scene.to_toml()) == scene
    for panels, match in (([{"viscosity": 0.5}], "2 to 4 panels"),
                          ([{"viscosity": 0.5}, {"time_step": 0.001}], "may not change 'time_step'"),
                          ([{"viscosity": 0.5}, {"viscosty": 1.0}], "unknown field 'viscosty'"),
                          ([{"viscosity": 0.5}, {"viscosity": -1.0}], "panel\\[1\\]: field 'viscosity' must be >= 0")):
        with pytest.raises(sphcore.SceneError, match=match):
            scene.replace(panels=panels)
    assert run.main(["--scene", "two_viscosities", "--export", "npz", "--out", f"{tmp_path}/x/"]) == 2
