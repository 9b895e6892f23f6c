"""Blender Cycles' AO bake as the peer of `vismap bake LOW --from HIGH` (docs/high-to-low.md):
the same meshes, texels and samples, baked by Cycles' "selected to active" in a Python that has
`bpy` (named by $VISMAP_BPY_PYTHON) or a `blender` executable, and the benchmark row timing the
whole vismap command against Cycles' bake (tests/apps/test_blender_peer.py checks the values).

What makes the two bake the same quantity (docs/high-to-low.md#against-blender-cycles): a
float, Non-Color image (a byte sRGB image stores 0.5 as 0.735), the world's AO distance beyond
the scene (Cycles' default is 10 units), the cage extrusion FRONT and the ray distance
FRONT + BACK, LOW and HIGH smooth-shaded, no denoising and no adaptive sampling.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BPY_ENV = "VISMAP_BPY_PYTHON"     # a Python interpreter that can `import bpy`

# Run by that Python (or `blender -b --python-expr`): arguments as one JSON after "--" (Blender)
# or as argv[1] (a Python with bpy); writes the baked AO, row 0 = top as vismap's maps.
SCRIPT = r'''
import json, sys, time
import numpy as np
import bpy
args = json.loads(sys.argv[sys.argv.index("--") + 1] if "--" in sys.argv else sys.argv[1])
d = np.load(args["npz"])
bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = args["samples"]
scene.cycles.use_denoising = False
scene.cycles.use_adaptive_sampling = False
if args.get("threads"):
    scene.render.threads_mode = "FIXED"
    scene.render.threads = args["threads"]
scene.world = bpy.data.worlds.new("world")
scene.world.light_settings.distance = args["ao_distance"]

def mesh_object(name, v, f, uv=None, normals=None):
    me = bpy.data.meshes.new(name)
    me.from_pydata(v.tolist(), [], f.tolist())
    if uv is not None:                       # one UV per corner, in the faces' corner order
        me.uv_layers.new(name="UV").data.foreach_set("uv", uv.astype(np.float32).ravel())
    me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
    if normals is not None:
        if hasattr(me, "use_auto_smooth"):   # Blender < 4.1: custom normals need auto smooth
            me.use_auto_smooth = True
        me.normals_split_custom_set_from_vertices(normals.tolist())
    me.update()
    ob = bpy.data.objects.new(name, me)
    scene.collection.objects.link(ob)
    return ob

low = mesh_object("low", d["low_v"], d["low_f"], d["low_uv"], d["low_n"])
high = mesh_object("high", d["high_v"], d["high_f"])
R = args["res"]
image = bpy.data.images.new("ao", R, R, float_buffer=True, alpha=False)
image.colorspace_settings.name = "Non-Color"
material = bpy.data.materials.new("baked")
material.use_nodes = True
node = material.node_tree.nodes.new("ShaderNodeTexImage")
node.image = image
material.node_tree.nodes.active = node
low.data.materials.append(material)
for ob in (low, high):
    ob.select_set(True)
bpy.context.view_layer.objects.active = low
start = time.perf_counter()
bpy.ops.object.bake(type="AO", use_selected_to_active=True, cage_extrusion=args["front"],
                    max_ray_distance=args["front"] + args["back"], margin=args["margin"],
                    use_clear=True)
seconds = time.perf_counter() - start
pixels = np.empty(R * R * 4, np.float32)
image.pixels.foreach_get(pixels)
np.save(args["out"], pixels.reshape(R, R, 4)[::-1, :, 0])
print("VISMAP-CYCLES " + json.dumps({"seconds": seconds, "version": bpy.app.version_string}))
'''


def bpy_command() -> list[str] | None:
    """The command that runs SCRIPT: $VISMAP_BPY_PYTHON when it imports bpy, else `blender`
    on the PATH; None when neither (the callers skip)."""
    python = os.environ.get(BPY_ENV)
    if python:
        try:
            ok = subprocess.run([python, "-c", "import bpy"], capture_output=True, timeout=120).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            ok = False
        return [python, "-c", SCRIPT] if ok else None
    if shutil.which("blender"):
        return ["blender", "-b", "--factory-startup", "--python-expr", SCRIPT, "--"]
    return None


def cycles_bake(command: list[str], folder: Path, low: dict, high: dict, res: int, samples: int,
                front: float, back: float, threads: int = 0, margin: int = 4) -> tuple[np.ndarray, dict]:
    """Cycles' AO of HIGH in LOW's texels ((res, res) float32, row 0 = top) and its record
    ({"seconds": the bake operator's time, "version"}).  low: v, f, uv (per corner, (F, 3, 2)),
    n (per vertex); high: v, f."""
    folder = Path(folder)
    npz, out = folder / "cycles_in.npz", folder / "cycles_ao.npy"
    np.savez(npz, low_v=low["v"], low_f=low["f"], low_uv=low["uv"], low_n=low["n"],
             high_v=high["v"], high_f=high["f"])
    # AO rays reach any occluder in the scene: beyond its diagonal, as vismap's unlimited rays
    extent = np.ptp(np.concatenate([low["v"], high["v"]]), axis=0)
    args = dict(npz=str(npz), out=str(out), res=res, samples=samples, front=front, back=back,
                threads=threads, margin=margin, ao_distance=float(10 * np.linalg.norm(extent)))
    done = subprocess.run([*command, json.dumps(args)], capture_output=True, text=True, timeout=3600)
    lines = [s for s in done.stdout.splitlines() if s.startswith("VISMAP-CYCLES ")]
    if done.returncode != 0 or not lines:
        raise RuntimeError(f"Cycles' bake failed: {(done.stdout + done.stderr)[-1500:]}")
    return np.load(out), json.loads(lines[-1].split(" ", 1)[1])


def sculpt_pair(high_subdivisions: int = 5, low_subdivisions: int = 2,
                amplitude: float = 1.0) -> tuple[dict, dict]:
    """A sculpt and its game mesh: HIGH an icosphere whose vertices v are scaled by
    1 + a·(0.06·(sin 9x + sin(9y + 1) + sin(9z + 2)) − 0.05·|sin(14x + 7y)|) (a = 1: the
    README's figure's), LOW a coarser icosphere with its exact sphere normals and one UV chart per
    triangle (a grid of cells, each a right triangle inset by 12 % of the cell)."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=high_subdivisions)
    v = np.asarray(ico.vertices)
    x, y, z = v.T
    scale = 1 + amplitude * (0.06 * (np.sin(9 * x) + np.sin(9 * y + 1) + np.sin(9 * z + 2))
                             - 0.05 * np.abs(np.sin(14 * x + 7 * y)))
    high = {"v": v * scale[:, None], "f": np.asarray(ico.faces)}
    lo = trimesh.creation.icosphere(subdivisions=low_subdivisions)
    lv, lf = np.asarray(lo.vertices), np.asarray(lo.faces)
    n = len(lf)
    cols = int(np.ceil(np.sqrt(n)))
    cell = 1.0 / cols
    k = np.arange(n)
    origin = np.stack([k % cols, k // cols], axis=1) * cell
    corner = np.array([[0.12, 0.12], [0.88, 0.12], [0.12, 0.88]]) * cell
    uv = origin[:, None, :] + corner[None]
    low = {"v": lv, "f": lf, "uv": uv, "n": lv / np.linalg.norm(lv, axis=1, keepdims=True)}
    return high, low


def write_obj(path: Path, v, f, uv=None, normals=None) -> Path:
    """An OBJ of positions, faces (1-based), per-corner UVs (F, 3, 2) and per-vertex normals."""
    lines = ["v %.9g %.9g %.9g" % tuple(p) for p in v]
    if normals is not None:
        lines += ["vn %.9g %.9g %.9g" % tuple(p) for p in normals]
    if uv is not None:
        lines += ["vt %.9g %.9g" % tuple(t) for t in np.asarray(uv).reshape(-1, 2)]
    for i, face in enumerate(np.asarray(f) + 1):
        if uv is not None:
            t = 3 * i + 1
            corners = [f"{a}/{t + c}" + (f"/{a}" if normals is not None else "") for c, a in enumerate(face)]
        else:
            corners = [f"{a}//{a}" if normals is not None else f"{a}" for a in face]
        lines.append("f " + " ".join(corners))
    Path(path).write_text("\n".join(lines) + "\n")
    return Path(path)


def vismap_bake(low_path: Path, high_path: Path, out: Path, res: int, rays: int, front: float,
                back: float) -> float:
    """Seconds of the whole `vismap bake LOW --from HIGH` process (start-up included)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", "import sys; from viewer.cli import main; "
                           "sys.exit(main(sys.argv[1:]))", "bake", str(low_path), "--from",
                           str(high_path), "-o", str(out), "--resolution", str(res), "--rays",
                           str(rays), "--uv", "keep", "--ray-distance", f"{front},{back}",
                           "--ray-distance-unit", "mesh", "--force", "--quiet"],
                          capture_output=True, text=True)
    seconds = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"vismap bake failed: {done.stderr.strip()[-600:]}")
    return seconds


def interior(coverage: np.ndarray, texels: int = 2) -> np.ndarray:
    """Covered texels at least `texels` from any uncovered one (4-neighbour erosion): where
    both bakers bake the surface itself, not their gutters or conservative bands."""
    inside = coverage.astype(bool).copy()
    for _ in range(texels):
        e = inside.copy()
        e[1:] &= inside[:-1]; e[:-1] &= inside[1:]
        e[:, 1:] &= inside[:, :-1]; e[:, :-1] &= inside[:, 1:]
        e[0] = e[-1] = False; e[:, 0] = e[:, -1] = False
        inside = e
    return inside


GOALS = {"cycles_over_vismap": 3.0}


def run(quick: bool = False) -> list[dict]:
    """The row: vismap's whole `bake --from` (start-up, load, projection, rays, maps, write)
    against Cycles' bake operator alone, of the same LOW texels, HIGH and samples, on every core
    each, in one run (best of 2, interleaved; 1 with --quick).  Goal: Cycles / vismap ≥ 3."""
    from baker.bundle.read import read_bundle

    command = bpy_command()
    if command is None:
        print(f"cycles: skipped (no bpy: set ${BPY_ENV} to a Python with bpy, or install blender)")
        return []
    high_sub, low_sub, res, rays = (5, 2, 256, 16) if quick else (7, 4, 1024, 64)
    front = back = 0.3
    high, low = sculpt_pair(high_sub, low_sub)
    with tempfile.TemporaryDirectory(prefix="vismap-bench-cycles-") as tmp:
        tmp = Path(tmp)
        low_path = write_obj(tmp / "low.obj", low["v"], low["f"], low["uv"], low["n"])
        high_path = write_obj(tmp / "high.obj", high["v"], high["f"])
        # interleaved, the best of each (a shared machine's load moves both alike)
        ours, cycles_s = [], []
        for _ in range(1 if quick else 2):
            whole = vismap_bake(low_path, high_path, tmp / "out.vm", res, rays, front, back)
            ours.append((whole, float(read_bundle(tmp / "out.vm").meta["seconds"])))
            theirs, record = cycles_bake(command, tmp, low, high, res, rays, front, back,
                                         threads=os.cpu_count() or 1)
            cycles_s.append(record["seconds"])
        (ours, ray_s), record["seconds"] = min(ours), min(cycles_s)
        b = read_bundle(tmp / "out.vm")
        mask = interior(b.coverage)
        diff = float(np.abs(b.visibility[mask] - theirs[mask]).mean())
    row = {"case": f"HIGH {len(high['f']):,} triangles onto LOW {len(low['f']):,}, {res}² × {rays}",
           "texels": int(mask.sum()), "vismap_s": ours, "vismap_ray_s": ray_s, "cycles_s": record["seconds"],
           "ratio": record["seconds"] / ours, "mean_abs_ao": diff, "blender": record["version"]}
    print("| case | compared texels | vismap bake --from s (whole command) | its ray stage s | "
          "Cycles bake s | Cycles / vismap | mean abs AO difference |")
    print("|---|---|---|---|---|---|---|")
    print(f"| {row['case']} (Blender {row['blender']}) | {row['texels']:,} | {ours:.2f} | {ray_s:.2f} | "
          f"{row['cycles_s']:.2f} | {row['ratio']:.2f} | {diff:.4f} |", flush=True)
    return [row]
