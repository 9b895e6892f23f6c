"""OpenGL contexts: headless EGL (moderngl standalone) or the current glfw window's context.

Failures become UserError with one line that says what to do: no display suggests
`--headless`; a missing EGL/GL library names the system packages that provide it.
"""

from __future__ import annotations

import os

from baker.common.errors import UserError

GL_REQUIRED = 330
SYSTEM_PACKAGES = "libegl1 and libgl1-mesa-dri (Debian/Ubuntu: apt-get install libegl1 libgl1-mesa-dri)"


def headless_context():
    """A standalone moderngl context through EGL, OpenGL ≥ 3.3 core."""
    import moderngl

    try:
        ctx = moderngl.create_standalone_context(backend="egl", require=GL_REQUIRED)
    except Exception as exc:  # glcontext raises plain Exception for a missing libEGL
        raise UserError(f"cannot create a headless OpenGL {GL_REQUIRED // 100}.{GL_REQUIRED % 100 // 10} "
                        f"context through EGL ({_short(exc)}); install {SYSTEM_PACKAGES}") from None
    return ctx


def window_context():
    """A moderngl context wrapping the OpenGL context current on this thread (glfw's)."""
    import moderngl

    try:
        return moderngl.create_context(require=GL_REQUIRED)
    except Exception as exc:
        raise UserError(f"the window's OpenGL context is unusable ({_short(exc)}); "
                        f"install {SYSTEM_PACKAGES} or use --headless") from None


def display_available() -> bool:
    """True when a window system is likely reachable (X11 DISPLAY or Wayland)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def limits(ctx) -> dict:
    """The GL limits the viewer checks: texture, renderbuffer and viewport sizes, samples."""
    info = ctx.info
    viewport = info.get("GL_MAX_VIEWPORT_DIMS", (16384, 16384))
    return {
        "max_texture_size": int(info.get("GL_MAX_TEXTURE_SIZE", 4096)),
        "max_renderbuffer_size": int(info.get("GL_MAX_RENDERBUFFER_SIZE", 4096)),
        "max_viewport": tuple(int(v) for v in viewport),
        "max_samples": int(ctx.max_samples),
        "max_anisotropy": float(ctx.max_anisotropy or 1.0),   # 0 without the extension
    }


def _short(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    return text[:160] if text else type(exc).__name__
