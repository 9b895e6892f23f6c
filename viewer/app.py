"""The live window (glfw): orbit the camera, turn the environment, switch modes, screenshots.

Mouse: left-drag orbits; right-drag or shift+left-drag turns the environment; scroll zooms.
Keys: see `HELP`.  The frame is drawn by the same Renderer as headless frames (into a float
FrameTarget, then tone-mapped onto the window), with the overlay on top.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from baker.common.errors import UserError
from baker.common.shading_models import DEFAULT_ALBEDO

from . import context as glcontext
from .numpy_shading import LIGHT_MODES, MODES

KEY_MODES = {str(i + 1): m for i, m in enumerate(MODES)}
HELP = [
    f"1-{len(MODES)}  mode: " + "  ".join(f"{k} {m}" for k, m in KEY_MODES.items()),
    "drag orbit   right/shift-drag turn environment   scroll zoom",
    "A auto-rotate   E / Shift-E exposure +/-   T tone map   B background   C colours/grey",
    "M mipmaps   S or F12 screenshot   R reset camera   H help   Esc/Q quit",
]
AUTO_ROTATE_DEG_PER_S = 30.0
TONEMAP_CYCLE = ("aces", "reinhard", "none")


class App:
    """One glfw window showing one scene.  `frame()` draws once; `run()` loops until closed."""

    def __init__(self, scene, request, screenshot_dir: str | Path = ".", title: str = "vismap"):
        import glfw

        from .camera import bounding_sphere, framing_camera
        from .overlay import Overlay
        from .framebuffers import FrameTarget
        from .renderer import Renderer

        if not glcontext.display_available():
            raise UserError("no display to open a window on (DISPLAY is not set); "
                            "use --headless --screenshot OUT.png")
        if not glfw.init():
            raise UserError("cannot open a window (glfw could not reach the display); "
                            "use --headless --screenshot OUT.png")
        self._glfw = glfw
        for hint, value in ((glfw.CONTEXT_VERSION_MAJOR, 3), (glfw.CONTEXT_VERSION_MINOR, 3),
                            (glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE),
                            (glfw.OPENGL_FORWARD_COMPAT, True), (glfw.SAMPLES, 0)):
            glfw.window_hint(hint, value)
        w, h = request.size
        self.window = glfw.create_window(w, h, title, None, None)
        if not self.window:
            glfw.terminate()
            raise UserError("cannot create an OpenGL 3.3 core window; install "
                            f"{glcontext.SYSTEM_PACKAGES} or use --headless")
        glfw.make_context_current(self.window)
        glfw.swap_interval(1)
        self.ctx = glcontext.window_context()
        self.scene, self.request = scene, request
        self.settings = request.settings
        # C toggles the asset's colours (albedo None) and a grey: the --albedo given, else the default
        self.grey_albedo = request.settings.albedo if request.settings.albedo is not None else DEFAULT_ALBEDO
        self.samples = min(request.msaa, glcontext.limits(self.ctx)["max_samples"])
        self.renderer = Renderer(self.ctx, scene.data)  # uploads scene.data.shaded too
        self.home = framing_camera(scene.data.vertices, request.fov, request.eye, request.target, request.up)
        self.camera = self.home
        self._sphere = bounding_sphere(scene.data.vertices)
        self._FrameTarget = FrameTarget
        self.target = None
        self.overlay = Overlay(self.ctx)
        self.auto_rotate = request.auto_rotate
        self.show_help = True
        self.screenshot_dir = Path(screenshot_dir)
        self.screenshots: list[Path] = []
        self.status = ""
        self._drag = None
        self._last = time.perf_counter()
        self._fps, self._frames, self._fps_clock = 0.0, 0, self._last
        self.frames_drawn = 0
        # what the ao mode shows the user did not choose (viewer.scene.shown_settings): the tone
        # map until --tonemap or T picks one; the exposure relative to the one the window picks
        # itself for the radiance modes (none picked: --exposure, a number or 'auto', wins)
        self.shaded_model = getattr(request, "shaded_model", "vm")
        self.tonemap_chosen = bool(getattr(request, "tonemap_given", False))
        self.exposure_base = None
        if request.auto_exposure:
            from .headless import auto_exposure

            picked = not getattr(request, "exposure_given", False)
            start = self.settings.but(mode="vm") if picked and self.settings.mode == "ao" else self.settings
            self.settings = self.settings.but(exposure=auto_exposure(self, self.camera, start))
            self.exposure_base = self.settings.exposure if picked else None
        self._last = self._fps_clock = time.perf_counter()  # time starts with the first frame
        glfw.set_key_callback(self.window, self.on_key)
        glfw.set_mouse_button_callback(self.window, self.on_mouse_button)
        glfw.set_cursor_pos_callback(self.window, self.on_cursor)
        glfw.set_scroll_callback(self.window, self.on_scroll)

    # -- input ------------------------------------------------------------------------------
    def on_key(self, window, key, scancode, action, mods) -> None:
        glfw = self._glfw
        if action not in (glfw.PRESS, glfw.REPEAT):
            return
        shift = bool(mods & glfw.MOD_SHIFT)
        digit = {getattr(glfw, f"KEY_{k}"): k for k in KEY_MODES}
        if key in digit:
            self.set_mode(KEY_MODES[digit[key]])
        elif key in (glfw.KEY_ESCAPE, glfw.KEY_Q):
            glfw.set_window_should_close(window, True)
        elif key == glfw.KEY_A:
            self.auto_rotate = not self.auto_rotate
        elif key == glfw.KEY_E:
            self.settings = self.settings.but(exposure=self.settings.exposure + (-0.5 if shift else 0.5))
        elif key == glfw.KEY_C:
            self.toggle_colours()
        elif key == glfw.KEY_B:
            self.settings = self.settings.but(background=not self.settings.background)
        elif key == glfw.KEY_M:
            self.settings = self.settings.but(mipmaps=not self.settings.mipmaps)
        elif key == glfw.KEY_T:   # the next after the one shown (the ao mode's own, until chosen)
            i = TONEMAP_CYCLE.index(self.shown().tonemap)
            self.settings = self.settings.but(tonemap=TONEMAP_CYCLE[(i + 1) % len(TONEMAP_CYCLE)])
            self.tonemap_chosen = True
        elif key in (glfw.KEY_S, glfw.KEY_F12):
            self.screenshot()
        elif key == glfw.KEY_H:
            self.show_help = not self.show_help
        elif key == glfw.KEY_R:
            self.camera = self.home

    def set_mode(self, mode: str) -> None:
        from . import scene as scenes

        if mode in scenes.SHADED_MODELS:
            model = scenes.SHADED_MODELS[mode] if mode != "shaded" else self.shaded_model
            try:
                image = scenes.shaded_map(self.scene, mode, self.settings.env_rotation,
                                            self.settings.albedo, model)
            except UserError:
                self.status = (f"no stored {model} map for this environment and rotation "
                               f"(vismap shade --model {model})")
                return
            self.renderer.set_shaded(mode, image)
            self.auto_rotate = False  # the map holds one rotation
        if mode == "vm-transfer" and self.scene.data.transfer is None:
            self.status = "no shadowed SH transfer in this bundle (vismap bake --transfer)"
            return
        status = ""
        if mode in LIGHT_MODES:  # split the environment now (once), not in the middle of a frame
            data = scenes.add_lights(self.scene).data   # the renderer's scene: it uploads them on the next frame
            status = (f"{len(data.lights)} shadowed light{'s' if len(data.lights) != 1 else ''} "
                      f"({', '.join(f'{100 * l.fraction:.0f} %' for l in data.lights) or 'none'} of the power)")
        self.settings = self.settings.but(mode=mode)
        self.status = status

    def toggle_colours(self) -> None:
        """Switch between the asset's base colours and the uniform grey; a stored map shown
        is fetched again for the new albedo (the asset's colours tint the map of albedo 1)."""
        albedo = None if self.settings.albedo is not None else self.grey_albedo
        self.settings = self.settings.but(albedo=albedo)
        if self.settings.mode in ("reference", "shaded"):
            self.set_mode(self.settings.mode)

    def on_mouse_button(self, window, button, action, mods) -> None:
        glfw = self._glfw
        if action == glfw.PRESS:
            env = button == glfw.MOUSE_BUTTON_RIGHT or bool(mods & glfw.MOD_SHIFT)
            self._drag = ("env" if env else "orbit", glfw.get_cursor_pos(window))
        elif action == glfw.RELEASE:
            self._drag = None

    def on_cursor(self, window, x, y) -> None:
        if self._drag is None:
            return
        kind, (x0, y0) = self._drag
        dx, dy = x - x0, y - y0
        self._drag = (kind, (x, y))
        if kind == "orbit":
            from .camera import orbit

            self.camera = orbit(self.camera, -dx * 0.01, dy * 0.01)
        elif self.settings.mode not in ("reference", "shaded"):
            self.settings = self.settings.but(env_rotation=(self.settings.env_rotation + dx * 0.5) % 360.0)

    def on_scroll(self, window, dx, dy) -> None:
        from .camera import orbit

        cam = orbit(self.camera, 0.0, 0.0, zoom=0.9 ** dy)
        self.camera = cam.with_clip_for(*self._sphere)

    # -- drawing ----------------------------------------------------------------------------
    def _ensure_target(self) -> tuple[int, int]:
        size = self._glfw.get_framebuffer_size(self.window)
        size = (max(1, size[0]), max(1, size[1]))
        if self.target is None or self.target.size != size:
            if self.target is not None:
                self.target.release()
            self.target = self._FrameTarget(self.ctx, *size, samples=self.samples)
        return size

    def frame(self, capture: bool = False):
        """Advance time, draw one frame with its overlay, swap, poll events.

        capture=True returns what the window shows, overlay included, as (H, W, 3) uint8
        (read before the swap, row 0 at the top)."""
        glfw = self._glfw
        now = time.perf_counter()
        dt, self._last = now - self._last, now
        if self.auto_rotate and self.settings.mode not in ("reference", "shaded"):
            self.settings = self.settings.but(
                env_rotation=(self.settings.env_rotation + AUTO_ROTATE_DEG_PER_S * dt) % 360.0)
        size = self._ensure_target()
        drawn = self.shown()
        self.renderer.render(self.target, self.camera, drawn)
        screen = self.ctx.screen  # the window's default framebuffer
        self.renderer.display(self.target, drawn, screen)
        self.overlay.set_lines(self.overlay_lines())
        screen.use()
        self.ctx.viewport = (0, 0, *size)
        self.overlay.draw(size)
        shown = None
        if capture:
            data = screen.read(viewport=(0, 0, *size), components=3, alignment=1)
            shown = np.frombuffer(data, np.uint8).reshape(size[1], size[0], 3)[::-1].copy()
        glfw.swap_buffers(self.window)
        glfw.poll_events()
        self.frames_drawn += 1
        self._frames += 1
        if now - self._fps_clock >= 0.5:
            self._fps = self._frames / (now - self._fps_clock)
            self._frames, self._fps_clock = 0, now
        return shown

    def shown(self):
        """The settings the frame is drawn with (viewer.scene.shown_settings: the ao mode's look)."""
        from .scene import shown_settings

        return shown_settings(self.settings, self.exposure_base, self.tonemap_chosen)

    def overlay_lines(self) -> list[str]:
        s = self.shown()
        mode = f"{s.mode} ({self.shaded_model})" if s.mode == "shaded" else s.mode
        lines = [f"mode {mode}   env {s.env_rotation:5.1f} deg{' (auto)' if self.auto_rotate else ''}   "
                 f"{self._fps:5.1f} fps",
                 f"EV {s.exposure:+.1f}  {s.tonemap}  mipmaps {'on' if s.mipmaps else 'off'}  "
                 f"background {'on' if s.background else 'off'}   "
                 f"colours {'asset' if s.albedo is None else f'grey {s.albedo:g}'}   env: {self.scene.env_label}"]
        if self.status:
            lines.append(self.status)
        return lines + (HELP if self.show_help else ["H help"])

    def linear(self, camera, settings) -> np.ndarray:
        """(H, W, 4) float32 linear frame at the window's size (for auto exposure)."""
        from .scene import shown_settings

        self._ensure_target()
        self.renderer.render(self.target, camera, shown_settings(settings))
        return self.target.read_linear()

    def screenshot(self) -> Path:
        """Write the current frame (tone-mapped sRGB, no overlay) as a PNG; returns its path."""
        from baker.common.images import write_png

        self._ensure_target()
        shown = self.shown()
        self.renderer.render(self.target, self.camera, shown)
        self.renderer.display(self.target, shown)
        image = self.target.read_display()
        stamp = time.strftime("%Y%m%d-%H%M%S")
        path = self.screenshot_dir / f"vismap-{stamp}-{len(self.screenshots):03d}.png"
        write_png(path, image.astype(np.float64) / 255.0)
        self.screenshots.append(path)
        self.status = f"wrote {path}"
        return path

    def should_close(self) -> bool:
        return bool(self._glfw.window_should_close(self.window))

    def run(self, max_frames: int | None = None) -> int:
        while not self.should_close() and (max_frames is None or self.frames_drawn < max_frames):
            self.frame()
        return 0

    def close(self) -> None:
        if self.target is not None:
            self.target.release()
        self.overlay.release()
        self.renderer.release()
        self._glfw.destroy_window(self.window)
        self._glfw.terminate()


def run_window(scene, request) -> int:
    """Open the window for a loaded scene and a ViewRequest; returns the exit status."""
    app = App(scene, request)
    try:
        print("vismap view: press H in the window for help; Esc closes it")
        return app.run()
    finally:
        app.close()
