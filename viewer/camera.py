"""Look-at cameras in OpenGL conventions (right-handed, −Z forward in eye space, clip z ∈ [−w, w]).

Matrices are (4, 4) float64 numpy arrays acting on column vectors (p_clip = P·V·p_world);
upload them to GLSL with `gl_bytes` (column-major float32).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class Camera:
    """eye, target, up: world-space 3-vectors; fov_y in degrees; near/far > 0 in world units."""

    eye: tuple
    target: tuple
    up: tuple = (0.0, 1.0, 0.0)
    fov_y: float = 35.0
    near: float = 0.01
    far: float = 100.0

    def view(self) -> np.ndarray:
        return look_at(self.eye, self.target, self.up)

    def projection(self, aspect: float) -> np.ndarray:
        return perspective(self.fov_y, aspect, self.near, self.far)

    def with_clip_for(self, center, radius: float) -> "Camera":
        """This camera with near/far bracketing a bounding sphere (center, radius)."""
        near, far = clip_planes(self.eye, center, radius)
        return replace(self, near=near, far=far)


def look_at(eye, target, up) -> np.ndarray:
    """World → eye matrix: eye at the origin looking down −Z, `up` projected to +Y."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    f = target - eye
    if np.linalg.norm(f) == 0:
        raise ValueError("camera eye and target coincide")
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:
        raise ValueError("camera up is parallel to the viewing direction")
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """OpenGL perspective projection (gluPerspective): vertical fov in degrees."""
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def clip_planes(eye, center, radius: float) -> tuple[float, float]:
    """Near and far planes that keep a bounding sphere inside the depth range."""
    dist = float(np.linalg.norm(np.asarray(eye, float) - np.asarray(center, float)))
    far = dist + 1.05 * radius
    near = max(dist - 1.05 * radius, far * 1e-3)
    return near, far


def bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of the bounding box and the radius of the sphere about it holding every vertex."""
    vertices = np.asarray(vertices, dtype=np.float64)
    center = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    return center, float(np.linalg.norm(vertices - center, axis=1).max())


def default_camera(vertices: np.ndarray, fov_y: float = 35.0, direction=(0.35, 0.15, 1.0),
                   margin: float = 1.1) -> Camera:
    """A camera framing the mesh's bounding sphere, from +Z, a little to the right and above."""
    center, radius = bounding_sphere(vertices)
    radius = max(radius, 1e-6)
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    dist = margin * radius / math.sin(math.radians(fov_y) / 2.0)
    eye = center + dist * d
    cam = Camera(eye=tuple(eye), target=tuple(center), up=(0.0, 1.0, 0.0), fov_y=fov_y)
    return cam.with_clip_for(center, radius)


def framing_camera(vertices: np.ndarray, fov_y: float = 35.0, eye=None, target=None, up=None) -> Camera:
    """The default framing camera with any of eye/target/up the user gave, clipped to the mesh.

    Raises UserError when eye and target coincide, or up is zero or parallel to the view (and
    then, when up is the default, says to give one).
    """
    from baker.common.errors import UserError

    cam = default_camera(vertices, fov_y=fov_y)
    cam = replace(cam, eye=cam.eye if eye is None else eye, target=cam.target if target is None else target,
                  up=cam.up if up is None else up)
    forward = np.subtract(cam.target, cam.eye)
    if np.linalg.norm(forward) == 0:
        raise UserError("--eye and --target are the same point")
    if np.linalg.norm(cam.up) == 0:
        raise UserError("--up is the zero vector; give a direction, e.g. --up 0,1,0")
    if np.linalg.norm(np.cross(forward, cam.up)) < 1e-9 * np.linalg.norm(forward) * np.linalg.norm(cam.up):
        if up is None:          # the default +Y: the eye is straight above or below the target
            raise UserError("--eye is straight above or below --target, along the default up "
                            "(+Y); give --up, e.g. --up 0,0,-1, or move --eye off the vertical")
        raise UserError("--up is parallel to the viewing direction; give another --up")
    center, radius = bounding_sphere(vertices)
    return cam.with_clip_for(center, radius)


def orbit(camera: Camera, d_azimuth: float, d_elevation: float, zoom: float = 1.0) -> Camera:
    """The camera turned about its target by azimuth/elevation (radians) and scaled in distance."""
    eye, target = np.asarray(camera.eye, float), np.asarray(camera.target, float)
    offset = (eye - target) * zoom
    r = np.linalg.norm(offset)
    az = math.atan2(offset[0], offset[2]) + d_azimuth
    el = math.asin(np.clip(offset[1] / r, -1, 1)) + d_elevation
    el = float(np.clip(el, -math.radians(89), math.radians(89)))
    new = target + r * np.array([math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)])
    return replace(camera, eye=tuple(new))


def gl_bytes(matrix: np.ndarray) -> bytes:
    """A numpy matrix (row-major, column-vector convention) as GLSL column-major float32 bytes."""
    return np.ascontiguousarray(np.asarray(matrix, dtype=np.float32).T).tobytes()
