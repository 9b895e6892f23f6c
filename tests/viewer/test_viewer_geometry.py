"""Geometry: our frame's silhouette and depth against pyrender's offscreen render of the same
mesh and camera.  pyrender runs in a subprocess (its own EGL context, PYOPENGL_PLATFORM=egl),
so the two GL libraries never share a thread's current context."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from scenes import synthetic
from viewer.camera import Camera, default_camera
from viewer.headless import HeadlessViewer
from viewer.scene import white_environment
from viewer.view_data import SceneData, ViewSettings

pytestmark = pytest.mark.gl
SIZE = (128, 96)

PYRENDER = textwrap.dedent("""
    import json, sys
    import numpy as np, pyrender, trimesh
    import pyrender.renderer as R
    # pyrender draws into a 4x multisampled framebuffer and reads depth back through a blit
    # that keeps one sample: edges move by a sub-pixel offset.  Single-sample storage makes
    # its depth a plain per-pixel-centre rasterisation, like ours.
    R.glRenderbufferStorageMultisample = lambda target, samples, fmt, w, h: R.glRenderbufferStorage(target, fmt, w, h)
    r = None
    for job in json.loads(sys.stdin.read()):
        data = np.load(job["mesh"])
        mesh = trimesh.Trimesh(vertices=data["vertices"], faces=data["faces"], process=False)
        scene = pyrender.Scene(bg_color=[0, 0, 0, 0], ambient_light=[1, 1, 1])
        scene.add(pyrender.Mesh.from_trimesh(mesh, smooth=False))
        r = r or pyrender.OffscreenRenderer(job["width"], job["height"])
        for k, cam in enumerate(job["cameras"]):
            node = scene.add(pyrender.PerspectiveCamera(
                yfov=np.radians(cam["fov_y"]), znear=cam["near"], zfar=cam["far"],
                aspectRatio=job["width"] / job["height"]), pose=np.array(cam["pose"]))
            np.save(job["out"] + f"-{k}.npy", r.render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY))
            scene.remove_node(node)
    r.delete()
""")


def meshes():
    import trimesh

    sheet = synthetic.wavy_sheet(32)
    torus = trimesh.creation.torus(major_radius=0.8, minor_radius=0.25)
    torus.apply_transform(trimesh.transformations.rotation_matrix(0.7, [1, 0.3, 0]))
    return {"sheet": sheet, "torus": torus}


def scene_of(mesh) -> SceneData:
    env, irr = white_environment()
    uv = getattr(mesh.visual, "uv", None)
    uv = np.zeros((len(mesh.vertices), 2)) if uv is None else uv
    vis, bent = synthetic.smooth_vm(16)
    return SceneData(vertices=np.asarray(mesh.vertices, np.float32), normals=np.asarray(mesh.vertex_normals, np.float32),
                     uv=np.asarray(uv, np.float32), faces=np.asarray(mesh.faces, np.uint32),
                     vm=np.dstack([vis, bent]), environment=env, irradiance=irr)


def cameras(vertices):
    base = default_camera(vertices, fov_y=40.0)
    oblique = Camera(eye=(1.5, 1.2, 2.2), target=(0.1, 0.0, 0.0), up=(0.0, 1.0, 0.2), fov_y=55.0)
    from viewer.camera import bounding_sphere

    return [base, oblique.with_clip_for(*bounding_sphere(vertices))]


def linear_depth(window_depth: np.ndarray, near: float, far: float) -> np.ndarray:
    z_ndc = 2.0 * window_depth.astype(np.float64) - 1.0
    return 2.0 * near * far / ((far + near) - z_ndc * (far - near))


@pytest.fixture(scope="module")
def pyrender_depths(tmp_path_factory):
    pytest.importorskip("pyrender")
    tmp = tmp_path_factory.mktemp("pyrender")
    jobs = []
    for name, mesh in meshes().items():
        np.savez(tmp / f"{name}.npz", vertices=mesh.vertices, faces=mesh.faces)
        jobs.append({"mesh": str(tmp / f"{name}.npz"), "width": SIZE[0], "height": SIZE[1],
                     "out": str(tmp / name), "cameras": [
                         {"fov_y": c.fov_y, "near": c.near, "far": c.far,
                          "pose": np.linalg.inv(c.view()).tolist()} for c in cameras(mesh.vertices)]})
    env = dict(os.environ, PYOPENGL_PLATFORM="egl")
    proc = subprocess.run([sys.executable, "-c", PYRENDER], input=json.dumps(jobs), text=True,
                          capture_output=True, env=env, timeout=120)
    if proc.returncode != 0:
        pytest.skip(f"pyrender offscreen (EGL) unavailable: {proc.stderr.strip().splitlines()[-1:]}")
    return {job["out"].rsplit("/", 1)[-1]: [np.load(job["out"] + f"-{k}.npy") for k in range(len(job["cameras"]))]
            for job in jobs}


@pytest.mark.parametrize("name", ["sheet", "torus"])
def test_silhouette_and_depth_match_pyrender(ctx, pyrender_depths, name, frame_artifacts):
    mesh = meshes()[name]
    viewer = HeadlessViewer(scene_of(mesh), size=SIZE, ctx=ctx)
    try:
        for k, (cam, theirs) in enumerate(zip(cameras(mesh.vertices), pyrender_depths[name])):
            frame = viewer.linear(cam, ViewSettings(mode="ao", background=False))
            ours_mask = frame[..., 3] > 0.5
            their_mask = theirs > 0
            iou = (ours_mask & their_mask).sum() / (ours_mask | their_mask).sum()
            assert their_mask.sum() > 1000
            with frame_artifacts(f"{name}-{k}-silhouette", their_mask.astype(float), ours_mask.astype(float),
                                 encoded=True):
                assert iou >= 0.99, f"IoU {iou:.4f}"
            both = ours_mask & their_mask
            ours = linear_depth(viewer.target.read_depth(), cam.near, cam.far)
            rel = np.abs(ours[both] - theirs[both]) / theirs[both]
            with frame_artifacts(f"{name}-{k}-depth", np.where(both, theirs, 0), np.where(both, ours, 0)):
                assert np.median(rel) < 1e-3 and np.percentile(rel, 99) < 1e-2
    finally:
        viewer.release()
