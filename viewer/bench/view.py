"""Viewer benchmark: frame time of `vm` shading at 1280×720 on the face mask against a
flat-shaded draw of the same mesh in the same run (docs/testing.md, "How we know it works"), and of
`vm-lights` with 1, 2 and 4 shadowed lights against `vm` (goal: ≤ 2× with 4 lights):
with the camera moving (the shadow maps are kept) and with the environment turning every frame
(all maps rebuilt each frame); and `vm-transfer` against `vm-lights` with the same lights (goal:
≤ 1.3×; `vs_lights`), its transfer a synthetic one where the scene has none (frame time does not
depend on its values, only its size).

`run(quick)` returns one dict per row and prints a table; `vismap bench` calls it.  A frame is
what the window draws: the environment background, the mesh, and the tone-map pass, timed
as wall time over a few frames ending in glFinish (no vsync, headless EGL).
"""

from __future__ import annotations

import time

import numpy as np

from baker.common.errors import UserError

SIZE = (1280, 720)
#: (label, ViewSettings changes); "flat" is the baseline: N·L of a fixed light, no textures
CASES = (("flat", {"mode": "flat"}), ("vm", {"mode": "vm"}), ("vm, aniso off", {"mode": "vm", "anisotropy": 1.0}),
         ("vm, no mipmaps", {"mode": "vm", "mipmaps": False}), ("ao", {"mode": "ao"}),
         ("no-occlusion", {"mode": "no-occlusion"}),
         ("vm-lights, 1 light", {"mode": "vm-lights"}, 1), ("vm-lights, 2 lights", {"mode": "vm-lights"}, 2),
         ("vm-lights, 4 lights", {"mode": "vm-lights"}, 4),
         ("vm-lights, 4, turning", {"mode": "vm-lights"}, 4, 1.0),
         ("vm-transfer, 1 light", {"mode": "vm-transfer"}, 1), ("vm-transfer, 4 lights", {"mode": "vm-transfer"}, 4))
#: the benchmark's lights (world direction, RGB power, angular radius in degrees): a sun, lamps
BENCH_LIGHTS = (((0.8, 0.5, 0.6), (8.0, 7.5, 7.0), 0.5), ((-0.6, 0.6, 0.5), (2.0, 2.0, 2.5), 3.0),
                ((0.2, 0.9, 0.3), (1.5, 1.5, 1.5), 6.0), ((-0.3, 0.2, 0.9), (1.0, 1.2, 1.0), 10.0))


def bench_lights(count: int) -> list:
    """The first `count` of BENCH_LIGHTS as baker.environments.lights.Light."""
    from baker.environments.lights import Light

    out = []
    for direction, power, radius in BENCH_LIGHTS[:count]:
        d = np.asarray(direction) / np.linalg.norm(direction)
        out.append(Light(direction=tuple(d), power=power, angular_radius=float(np.radians(radius)), fraction=0.2))
    return out


def face_mask_scene():
    """(SceneData, source label): the demo bundle if it is cached, else the face-mask mesh with a
    synthetic 400² VM (frame time does not depend on the VM's values, only its size)."""
    from scenes import library

    from .. import scene as scenes
    from scenes import synthetic
    from ..cli.bake import DEFAULT_WEIGHTING
    from ..cli.demo import DEMO_RAYS, DEMO_RESOLUTION
    from ..view_data import SceneData

    env = library.scene_path(library.DEFAULT_ENVIRONMENT)
    bundle = library.bundle_cache_path(library.DEFAULT_MESH, DEMO_RESOLUTION, DEMO_RAYS, DEFAULT_WEIGHTING)
    if bundle.is_dir():
        try:
            return scenes.load_scene(bundle, env).data, f"bundle {bundle.name}"
        except UserError:
            pass  # stale or broken: fall back to the synthetic VM
    import trimesh

    mesh = trimesh.load(library.scene_path(library.DEFAULT_MESH), force="mesh", process=False)
    vis, bent = synthetic.smooth_vm(DEMO_RESOLUTION)
    from baker.environments.envmap import load_environment
    from baker.environments.irradiance import irradiance_map

    radiance = load_environment(env).radiance
    vertices, normals, uv, faces = scenes.mesh_arrays(mesh)
    data = SceneData(vertices=vertices, normals=normals, uv=uv, faces=faces,
                     vm=np.dstack([vis, bent]).astype(np.float32), environment=radiance,
                     irradiance=irradiance_map(radiance))
    return data, "face-mask mesh, synthetic 400² VM"


def time_frames(viewer, camera, settings, frames: int, warmup: int = 3, turn: float = 0.0) -> float:
    """Mean seconds per frame (scene pass + tone-map pass), measured after `warmup` frames;
    turn: degrees the environment turns each frame."""
    for _ in range(warmup):
        viewer.render(camera, settings)
    viewer.ctx.finish()
    start = time.perf_counter()
    for k in range(frames):
        viewer.render(camera, settings.but(env_rotation=settings.env_rotation + turn * (k + 1)) if turn else settings)
    viewer.ctx.finish()
    return (time.perf_counter() - start) / frames


def run(quick: bool = False) -> list[dict]:
    """Time each case at 1280×720; rows: mode, msaa, ms (best round), ms_median, fps, vs_flat
    and vs_vm (ratios of best rounds to flat's and vm's, same msaa); lights (vm-lights cases).

    The cases are interleaved round by round and each keeps its fastest round, so load from
    other processes on a shared machine (llvmpipe runs on the CPU) biases no case.
    quick: 2 rounds of 3 frames, no MSAA; else 5 rounds of 6 frames, MSAA off and 4×."""
    from ..headless import HeadlessViewer
    from ..view_data import ViewSettings

    data, source = face_mask_scene()
    if data.transfer is None:            # vm-transfer's rows: a synthetic transfer of the VM's size
        from baker.common.sh import clamped_cosine_coefficients
        from baker.environments.shn import sh_project

        bent = data.vm[..., 1:4] / np.maximum(np.linalg.norm(data.vm[..., 1:4], axis=-1, keepdims=True), 1e-6)
        data.transfer = (clamped_cosine_coefficients(bent) * data.vm[..., :1]).astype(np.float32)
        data.residual_sh = sh_project(data.environment)
    rounds, frames = (2, 3) if quick else (5, 6)
    rows = []
    for samples in ((0,) if quick else (0, 4)):
        viewer = HeadlessViewer(data, size=SIZE, samples=samples)
        try:
            camera = viewer.default_camera()
            renderer = viewer.ctx.info["GL_RENDERER"]
            times = {case[0]: [] for case in CASES}
            for _ in range(rounds):
                for label, changes, *lights in CASES:
                    count, turn = (lights + [0, 0.0])[:2] if lights else (0, 0.0)
                    if count and len(viewer.renderer.scene.lights) != count:
                        viewer.renderer.set_lights(bench_lights(count), None)  # residual: the environment
                    times[label].append(time_frames(viewer, camera, ViewSettings(**changes), frames,
                                                    warmup=1, turn=turn))
            flat, vm = min(times["flat"]), min(times["vm"])
            for label, changes, *lights in CASES:
                best = min(times[label])
                peer = label.replace("vm-transfer", "vm-lights") if label.startswith("vm-transfer") else None
                rows.append({"benchmark": "viewer frame", "mode": label, "size": f"{SIZE[0]}x{SIZE[1]}",
                             "msaa": viewer.target.samples, "ms": 1000.0 * best,
                             "ms_median": 1000.0 * float(np.median(times[label])), "fps": 1.0 / best,
                             "vs_flat": best / flat, "vs_vm": best / vm, "lights": lights[0] if lights else 0,
                             **({"vs_lights": best / min(times[peer])} if peer else {}),
                             "frames": rounds * frames,
                             "triangles": int(len(data.faces)), "renderer": renderer, "scene": source})
        finally:
            viewer.release()
    print_table(rows)
    return rows


def print_table(rows: list[dict]) -> None:
    if not rows:
        return
    print(f"viewer frame time at {rows[0]['size']}, {rows[0]['triangles']} triangles "
          f"({rows[0]['scene']}; {rows[0]['renderer']})")
    print(f"{'mode':<24}{'msaa':>5}{'ms/frame':>10}{'median':>8}{'fps':>8}{'vs flat':>9}{'vs vm':>7}")
    for r in rows:
        print(f"{r['mode']:<24}{r['msaa']:>5}{r['ms']:>10.2f}{r['ms_median']:>8.1f}{r['fps']:>8.1f}"
              f"{r['vs_flat']:>9.2f}{r['vs_vm']:>7.2f}"
              + (f"  {r['vs_lights']:.2f}× vm-lights" if "vs_lights" in r else ""))


if __name__ == "__main__":
    run()
