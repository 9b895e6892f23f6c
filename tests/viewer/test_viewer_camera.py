"""Camera maths (no GL): look-at, perspective, framing, orbit; the overlay's text image."""

from __future__ import annotations

import math

import numpy as np
import pytest

from viewer.camera import Camera, bounding_sphere, default_camera, gl_bytes, look_at, orbit, perspective


def test_look_at_puts_eye_at_origin_and_target_on_minus_z():
    eye, target = np.array([1.0, 2.0, 3.0]), np.array([0.5, -1.0, 0.0])
    v = look_at(eye, target, (0, 1, 0))
    np.testing.assert_allclose(v @ np.append(eye, 1), [0, 0, 0, 1], atol=1e-12)
    t = v @ np.append(target, 1)
    np.testing.assert_allclose(t[:2], 0, atol=1e-12)
    assert t[2] == pytest.approx(-np.linalg.norm(target - eye))
    np.testing.assert_allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3), atol=1e-12)
    assert (v[:3, :3] @ np.array([0, 1, 0]))[1] > 0  # up stays up


def test_perspective_maps_near_far_and_fov():
    p = perspective(60.0, 2.0, 0.5, 10.0)
    for z, ndc in ((-0.5, -1.0), (-10.0, 1.0)):
        c = p @ np.array([0, 0, z, 1])
        assert c[2] / c[3] == pytest.approx(ndc)
    top = p @ np.array([0, math.tan(math.radians(30)), -1, 1])
    assert top[1] / top[3] == pytest.approx(1.0)
    right = p @ np.array([2 * math.tan(math.radians(30)), 0, -1, 1])
    assert right[0] / right[3] == pytest.approx(1.0)


def test_default_camera_keeps_the_bounding_sphere_in_view():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(500, 3)) * [1, 2, 0.5] + [3, -1, 2]
    cam = default_camera(pts, fov_y=30.0)
    c, r = bounding_sphere(pts)
    clip = (cam.projection(1.0) @ cam.view() @ np.c_[pts, np.ones(len(pts))].T).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert (np.abs(ndc) <= 1).all()
    assert cam.near < np.linalg.norm(np.subtract(cam.eye, c)) - r and cam.far > np.linalg.norm(np.subtract(cam.eye, c)) + r


def test_orbit_keeps_distance_and_zoom_scales_it():
    cam = Camera(eye=(0, 0, 5), target=(0, 0, 0))
    turned = orbit(cam, math.radians(90), 0.0)
    np.testing.assert_allclose(turned.eye, (5, 0, 0), atol=1e-9)
    zoomed = orbit(cam, 0.0, 0.0, zoom=0.5)
    assert np.linalg.norm(zoomed.eye) == pytest.approx(2.5)
    high = orbit(cam, 0.0, math.radians(200))  # clamped short of the pole
    assert high.eye[1] < 5 and np.linalg.norm(high.eye) == pytest.approx(5)


def test_gl_bytes_is_column_major():
    m = np.arange(16, dtype=float).reshape(4, 4)
    assert np.frombuffer(gl_bytes(m), np.float32)[:4].tolist() == [0, 4, 8, 12]


def test_overlay_text_image_is_premultiplied():
    from viewer.overlay import text_image

    img = text_image(["mode vm", "env 10.0 deg"])
    assert img.ndim == 3 and img.shape[2] == 4 and img.dtype == np.uint8
    assert (img[..., :3] <= img[..., 3:4]).all()   # premultiplied: colour never exceeds alpha
    assert (img[..., 0] > 200).sum() > 20          # there is text
