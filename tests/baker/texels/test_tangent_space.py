"""Tangent-space bent normals (baker.texels.tangent_space): frames, conversions, encodings.

The curved mesh is a torus in two UV charts, the second mirrored (w = −1 there), with seams
around both circles; its bent field leans off the normal by up to ~35°.
"""

import numpy as np
import pytest

from surfaces import grid_chart
from baker.texels.rasterizer import rasterize
from baker.common.images import read_image
from baker.meshes.mesh import Mesh
from baker.texels.tangent_space import (NEUTRAL, TANGENT_EXR, TANGENT_PNG, tangent_exr_pixels, tangent_from_png_pixels, tangent_png_pixels, tangent_space_bent, texel_frames, to_object_space, to_tangent_space, write_tangent_maps)
from baker.meshes.tangents import corner_tangents

R = 96


def _mesh(P, N, F, UV):
    return Mesh(vertices=P, faces=F, normals=N, uvs=UV, name="t", source_sha256="",
                skipped_degenerate=0)


def torus(nu=24, nv=12, major=1.0, minor=0.4):
    """Two charts: θ in [0, π] at u in [0.03, 0.47], θ in [π, 2π] mirrored into [0.53, 0.97]
    (u decreasing with θ); φ (around the tube) at v in [0.03, 0.97].  Seams at θ = 0, π and
    φ = 0 (vertices duplicated)."""
    def part(theta0, u_of):
        def surface(s, t):
            th, ph = theta0 + np.pi * s, 2 * np.pi * t
            ring = major + minor * np.cos(ph)
            return np.stack([ring * np.cos(th), minor * np.sin(ph), ring * np.sin(th)], -1)

        def normal(s, t):
            th, ph = theta0 + np.pi * s, 2 * np.pi * t
            return np.stack([np.cos(ph) * np.cos(th), np.sin(ph), np.cos(ph) * np.sin(th)], -1)

        return surface, normal, lambda s, t: np.stack([u_of(s), 0.03 + 0.94 * t], -1)

    P1, N1, UV1, F1 = grid_chart(nu // 2, nv, *part(0.0, lambda s: 0.03 + 0.44 * s))
    P2, N2, UV2, F2 = grid_chart(nu // 2, nv, *part(np.pi, lambda s: 0.97 - 0.44 * s),
                                 offset=len(P1))
    return _mesh(np.r_[P1, P2], np.r_[N1, N2], np.r_[F1, F2], np.r_[UV1, UV2])


def plane(facing):
    """The unit square in y = 0 facing `facing`·y; u = x, v = z (UVs inset from the border)."""
    P, N, UV, F = grid_chart(
        4, 4, lambda s, t: np.stack([s, 0 * s, t], -1),
        lambda s, t: np.stack([0 * s, facing + 0 * s, 0 * s], -1),
        lambda s, t: np.stack([0.1 + 0.8 * s, 0.1 + 0.8 * t], -1))
    return _mesh(P, N, F, UV)


def frames_of(mesh, resolution=R, dtype=np.float64):
    ct = corner_tangents(mesh.vertices, mesh.normals, mesh.faces, mesh.uvs[mesh.faces])
    return texel_frames(mesh, ct.astype(dtype), resolution), ct


def bent_field(g):
    """Unit vectors leaning off the G-buffer normal by a smooth, position-dependent amount."""
    p = g.position
    lean = 0.7 * np.stack([np.sin(3 * p[..., 0]), np.cos(2 * p[..., 2]), np.sin(5 * p[..., 1])], -1)
    b = g.normal + lean - (lean * g.normal).sum(-1, keepdims=True) * g.normal
    b /= np.linalg.norm(b, axis=-1, keepdims=True)
    b[~g.valid] = 0.0
    return b


def test_frames_are_the_gbuffers_texels_and_orthonormal():
    mesh = torus()
    frames, _ = frames_of(mesh)
    g = rasterize(mesh, R)
    np.testing.assert_array_equal(frames.valid, g.valid)
    np.testing.assert_array_equal(frames.normal[g.valid], g.normal[g.valid])   # same point
    v = frames.valid
    T, B, N = frames.tangent[v], frames.bitangent[v], frames.normal[v]
    for x, y in ((T, B), (T, N), (B, N)):
        assert np.abs((x * y).sum(-1)).max() < 1e-12
    for x in (T, B):
        np.testing.assert_allclose(np.linalg.norm(x, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(B, frames.sign[v][:, None] * np.cross(N, T))
    # chart 1 (u along θ, v along φ) has cross(N, dP/dθ) = −dP/dφ: w = −1; mirrored, w = +1
    u = (np.arange(R) + 0.5) / R
    left = np.broadcast_to(u < 0.5, (R, R))
    assert (frames.sign[v & left] == -1.0).all() and (frames.sign[v & ~left] == 1.0).all()


def test_frames_follow_the_parametrisation():
    """T points along +u (dP/dθ on chart 1, −dP/dθ on mirrored chart 2) and B along +v
    (dP/dφ), within the mesh's faceting (24 × 12 cells)."""
    mesh = torus()
    frames, _ = frames_of(mesh)
    g = rasterize(mesh, R)
    v = g.valid
    p = g.position[v]
    theta = np.arctan2(p[:, 2], p[:, 0])
    d_theta = np.stack([-np.sin(theta), 0 * theta, np.cos(theta)], -1)
    mirrored = np.broadcast_to((np.arange(R) + 0.5) / R >= 0.5, (R, R))[v]
    along_u = np.where(mirrored[:, None], -d_theta, d_theta)
    assert (frames.tangent[v] * along_u).sum(-1).min() > np.cos(np.radians(8))
    radial = np.stack([np.cos(theta), 0 * theta, np.sin(theta)], -1)
    rho = (p * radial).sum(-1) - 1.0
    phi = np.arctan2(p[:, 1], rho)
    d_phi = -np.sin(phi)[:, None] * radial + np.cos(phi)[:, None] * [0.0, 1.0, 0.0]
    assert (frames.bitangent[v] * d_phi).sum(-1).min() > np.cos(np.radians(8))


def test_round_trip_through_8_and_16_bit_png_with_written_tangents():
    """Object → tangent space → PNG → decoded → object space, with the frames rebuilt from
    the tangents as a glTF stores them (float32): back within the PNG's quantisation."""
    mesh = torus()
    frames, ct = frames_of(mesh)
    g = rasterize(mesh, R)
    bent = bent_field(g)
    tangent = to_tangent_space(bent, frames)
    assert tangent[g.valid][:, 2].min() > 0.5                    # leaning, above the surface
    written = texel_frames(mesh, ct.astype(np.float32), R)
    v = g.valid
    errors = {}
    for bits, step in ((8, 2 / 255), (16, 2 / 65535)):
        decoded = tangent_from_png_pixels(tangent_png_pixels(tangent, bits=bits))
        back = to_object_space(decoded, written)
        err = np.linalg.norm(back[v] - bent[v], axis=-1)
        # each component within half a step; the frame is orthonormal: |Δ| ≤ √3 · step / 2
        assert err.max() <= np.sqrt(3) * step / 2 + 1e-6, bits
        errors[bits] = err.max()
    assert errors[16] < errors[8] / 100                           # 16 bits is 256× finer
    # and the test can fail: the right map with the handedness ignored is far off
    wrong = texel_frames(mesh, np.concatenate([ct[..., :3], np.abs(ct[..., 3:])], -1), R)
    back = to_object_space(tangent, wrong)
    assert np.linalg.norm(back[v] - bent[v], axis=-1).max() > 0.3


def test_inverse_is_exact_before_quantisation():
    mesh = torus()
    frames, _ = frames_of(mesh)
    g = rasterize(mesh, R)
    bent = bent_field(g)
    back = to_object_space(to_tangent_space(bent, frames), frames)
    np.testing.assert_allclose(back[g.valid], bent[g.valid], atol=1e-12)
    assert (back[~g.valid] == 0.0).all()


@pytest.mark.parametrize("facing", [1.0, -1.0])
def test_flat_plane_bent_equal_to_normal_is_neutral(facing):
    mesh = plane(facing)
    frames, _ = frames_of(mesh, 64)
    g = rasterize(mesh, 64)
    tangent = to_tangent_space(g.normal, frames)
    np.testing.assert_array_equal(tangent, np.broadcast_to([0.0, 0.0, 1.0], tangent.shape))
    assert (0.5 * tangent + 0.5 == [0.5, 0.5, 1.0]).all()          # exactly (0.5, 0.5, 1.0)
    assert (tangent_png_pixels(tangent) == [32768, 32768, 65535]).all()
    assert g.valid.sum() < 64 * 64                                 # gutters are in the test


@pytest.mark.parametrize("facing", [1.0, -1.0])
def test_tilt_toward_u_reads_x_and_toward_v_reads_y(facing):
    """Seen from either side of the plane (w = −1 facing +y, +1 facing −y)."""
    mesh = plane(facing)
    frames, _ = frames_of(mesh, 64)
    v = frames.valid
    n = np.array([0.0, facing, 0.0])
    c = np.cos(np.radians(30.0))
    s = np.sin(np.radians(30.0))
    for direction, want_gl in (([1.0, 0.0, 0.0], [s, 0.0, c]),      # +u = +x
                               ([0.0, 0.0, 1.0], [0.0, s, c])):     # +v = +z
        bent = np.zeros((64, 64, 3))
        bent[v] = c * n + s * np.array(direction)
        gl = to_tangent_space(bent, frames, "opengl")
        dx = to_tangent_space(bent, frames, "directx")
        np.testing.assert_allclose(gl[v], np.broadcast_to(want_gl, gl[v].shape), atol=1e-15)
        want_dx = np.array(want_gl) * [1, -1, 1]
        np.testing.assert_allclose(dx[v], np.broadcast_to(want_dx, dx[v].shape), atol=1e-15)


def test_directx_is_opengl_with_green_flipped():
    mesh = torus()
    frames, _ = frames_of(mesh)
    g = rasterize(mesh, R)
    bent = bent_field(g)
    gl = to_tangent_space(bent, frames, "opengl")
    dx = to_tangent_space(bent, frames, "directx")
    np.testing.assert_array_equal(dx[..., [0, 2]], gl[..., [0, 2]])
    np.testing.assert_array_equal(dx[..., 1], -gl[..., 1])
    np.testing.assert_array_equal(to_object_space(dx, frames, "directx"),
                                  to_object_space(gl, frames, "opengl"))
    assert (gl[~g.valid] == [0.0, 0.0, 1.0]).all() and (dx[~g.valid] == [0.0, 0.0, 1.0]).all()
    with pytest.raises(ValueError, match="convention"):
        to_tangent_space(bent, frames, "vulkan")


def test_files_hold_the_encodings(tmp_path):
    mesh = torus()
    frames, _ = frames_of(mesh, 32)
    g = rasterize(mesh, 32)
    tangent = to_tangent_space(bent_field(g), frames, "directx")
    write_tangent_maps(tmp_path, tangent, "directx")
    png, _ = read_image(tmp_path / TANGENT_PNG)
    np.testing.assert_array_equal(np.round(png * 65535).astype(np.uint16),
                                  tangent_png_pixels(tangent))
    exr, attrs = read_image(tmp_path / TANGENT_EXR)
    assert attrs["channelnames"] == ("R", "G", "B")
    assert "directx" in attrs["vismap:tangent_space"]
    np.testing.assert_array_equal(exr, tangent_exr_pixels(tangent))
    np.testing.assert_allclose(exr, tangent, atol=1e-7)


@pytest.mark.parametrize("convention", ["opengl", "directx"])
def test_tiled_conversion_is_the_frames_definition(convention, monkeypatch):
    """tangent_space_bent (the bake's fused, tiled, threaded path) gives to_tangent_space of
    texel_frames (the definition) on the torus's mirrored charts, whatever the tile size, and
    the neutral (0, 0, 1) outside the charts."""
    import baker.texels.tangent_space as ts

    mesh = torus()
    frames, ct = frames_of(mesh)
    rng = np.random.default_rng(11)
    bent = rng.normal(size=(R, R, 3))
    bent /= np.linalg.norm(bent, axis=2, keepdims=True)
    want = to_tangent_space(bent, frames, convention)
    for tile in (ts._TILE, 37):
        monkeypatch.setattr(ts, "_TILE", tile)
        got = tangent_space_bent(mesh, ct, bent.astype(np.float32), convention)
        assert got.dtype == np.float32
        np.testing.assert_allclose(got[frames.valid], want[frames.valid], atol=2e-6, rtol=0)
        np.testing.assert_array_equal(got[~frames.valid], np.broadcast_to(NEUTRAL, got[~frames.valid].shape))
