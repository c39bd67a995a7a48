"""The interactive window of `python -m sphcore.run --window` (GLFW + moderngl, the same Renderer).

Mouse: drag with the left button to orbit the camera around its target, wheel to zoom.
Keys: space pause/resume, N or Right step one frame (while paused), R reset the simulation and the
camera, S or F12 save a screenshot, Esc or Q quit. With --frames N the window closes by itself after
N frames and saves a last screenshot (used by the tests, under Xvfb).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np


class WindowUnavailable(RuntimeError):
    """No display, no GLFW, or no OpenGL 3.3 window could be made; the message says what to do."""


class Orbit:
    """A camera orbiting its target: yaw about the up axis, pitch towards it, distance (zoom)."""

    def __init__(self, camera):
        self.home = camera
        self.reset()

    def reset(self) -> None:
        c = self.home
        self.target = np.asarray(c.target, dtype=float)
        self.up = np.asarray(c.up, dtype=float) / np.linalg.norm(c.up)
        offset = np.asarray(c.position, dtype=float) - self.target
        self.distance = float(np.linalg.norm(offset))
        along = float(offset @ self.up)
        flat = offset - along * self.up
        self.e1 = flat / np.linalg.norm(flat)
        self.e2 = np.cross(self.up, self.e1)
        self.yaw, self.pitch = 0.0, float(np.arcsin(np.clip(along / self.distance, -1.0, 1.0)))

    def rotate(self, dx: float, dy: float) -> None:
        self.yaw -= 0.008 * dx
        self.pitch = float(np.clip(self.pitch + 0.008 * dy, -1.55, 1.55))

    def zoom(self, steps: float) -> None:
        self.distance = float(np.clip(self.distance * 0.9 ** steps, 1e-3, 1e4))

    def camera(self):
        d = np.cos(self.pitch) * (np.cos(self.yaw) * self.e1 + np.sin(self.yaw) * self.e2) + np.sin(self.pitch) * self.up
        return dataclasses.replace(self.home, position=tuple(self.target + self.distance * d))


def _screenshot_paths(where: Path, scene_name: str):
    """Screenshot file names: `where` itself if it is a .png, then numbered; else numbered in the folder."""
    if where.suffix.lower() == ".png":
        yield where
        stem, i = where.with_suffix(""), 1
        while True:
            yield Path(f"{stem}_{i:04d}.png")
            i += 1
    i = 0
    while True:
        yield where / f"{scene_name}_{i:04d}.png"
        i += 1


def _save_png(path: Path, image: np.ndarray) -> None:
    from PIL import Image

    from .export import atomic_write

    atomic_write(path, lambda f: Image.fromarray(image).save(f, format="PNG"))


def run_window(solver, plan, radius=None) -> int:
    """Show the simulation in a window until it is closed (or plan.frames frames are drawn)."""
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise WindowUnavailable("--window needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set; "
                                "run under `xvfb-run -a` or leave out --window to write a video")
    try:
        import glfw
    except ImportError:
        raise WindowUnavailable("--window needs the glfw package: pip install glfw") from None
    import moderngl

    from .render import COMPUTE_GL_VERSION, GL_VERSION, Renderer
    from .solver import Solver

    if not glfw.init():
        raise WindowUnavailable(f"GLFW cannot open the display {os.environ.get('DISPLAY', '')!r}")
    scene = plan.scene  # the solver's, with the run's render options (--look)
    version = COMPUTE_GL_VERSION if scene.look == "water" else GL_VERSION  # the water look's compute shaders
    try:
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, version // 100)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, version // 10 % 10)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        w, h = plan.size
        win = glfw.create_window(w, h, f"sphcore: {scene.name}", None, None)
        if not win:
            raise WindowUnavailable(f"GLFW could not open an OpenGL {version // 100}.{version // 10 % 10} core window "
                                    "on this display")
        glfw.make_context_current(win)
        glfw.swap_interval(1)
        ctx = moderngl.create_context(require=version)
        renderer = Renderer(scene, size=glfw.get_framebuffer_size(win), context=ctx, radius=radius)
        orbit = Orbit(renderer.camera)
        shots = _screenshot_paths(plan.screenshot, scene.name)
        state = {"paused": False, "step": False, "reset": False, "shot": False, "drag": None}

        def on_key(_win, key, _scancode, action, _mods):
            if action not in (glfw.PRESS, glfw.REPEAT):
                return
            if key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
                glfw.set_window_should_close(win, True)
            elif key == glfw.KEY_SPACE:
                state["paused"] = not state["paused"]
            elif key in (glfw.KEY_N, glfw.KEY_RIGHT):
                state["step"] = True
            elif key == glfw.KEY_R:
                state["reset"] = True
            elif key in (glfw.KEY_S, glfw.KEY_F12):
                state["shot"] = True

        def on_button(_win, button, action, _mods):
            if button == glfw.MOUSE_BUTTON_LEFT:
                state["drag"] = glfw.get_cursor_pos(win) if action == glfw.PRESS else None

        def on_cursor(_win, x, y):
            if state["drag"] is not None:
                x0, y0 = state["drag"]
                orbit.rotate(x - x0, y - y0)
                state["drag"] = (x, y)

        def on_scroll(_win, _dx, dy):
            orbit.zoom(dy)

        glfw.set_key_callback(win, on_key)
        glfw.set_mouse_button_callback(win, on_button)
        glfw.set_cursor_pos_callback(win, on_cursor)
        glfw.set_scroll_callback(win, on_scroll)

        frames, saved, t0, t_title = 0, [], time.perf_counter(), 0.0
        while not glfw.window_should_close(win):
            glfw.poll_events()
            if state["reset"]:
                solver = Solver(scene, backend=solver.backend)
                orbit.reset()
                state["reset"] = False
            elif frames > 0 and (not state["paused"] or state["step"]):
                solver.step(plan.steps_per_frame)
            state["step"] = False
            renderer.resize(glfw.get_framebuffer_size(win))
            renderer.camera = orbit.camera()
            renderer.draw_solver(solver, framebuffer=ctx.screen)
            frames += 1
            last = plan.frames is not None and frames >= plan.frames
            if state["shot"] or last:
                path = next(shots)
                _save_png(path, renderer.read(framebuffer=ctx.screen))
                saved.append(path)
                state["shot"] = False
            glfw.swap_buffers(win)
            now = time.perf_counter()
            if now - t_title > 0.5:
                fps = frames / max(now - t0, 1e-9)
                glfw.set_window_title(win, f"sphcore: {scene.name}  t={solver.time:.3f} s  {fps:.1f} frames/s"
                                           + ("  [paused]" if state["paused"] else ""))
                t_title = now
            if last:
                break
        wall = time.perf_counter() - t0
        info = renderer.info["renderer"]
        renderer.release()
    finally:
        glfw.terminate()
    where = ", ".join(str(p) for p in saved) or "none"
    print(f"sphcore.run: window closed after {frames} frames, {solver.time:.3f} s simulated, {wall:.1f} s wall, "
          f"backend {solver.backend}, renderer {info}; screenshots: {where}", flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit("use: python -m sphcore.run --window")
