"""The golden outputs: a few small bakes, environments, texture-space shades and headless frames
made through the command line, whose bytes are kept in `tests/golden/` with their SHA-256.

`tests/system/test_golden.py` makes them again and requires the same bytes, so that a change of layout,
a refactor or a dependency update that moves a single bit of a result is seen. Regenerate only
on purpose, when a result is meant to change:

    .venv/bin/python tests/golden_cases.py        # rewrites tests/golden/ and its hashes.json

The inputs (`tests/golden/inputs/`) are kept as files, so that the golden results do not depend
on the scene generators staying the same.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

GOLDEN = Path(__file__).resolve().parent / "golden"
INPUTS = GOLDEN / "inputs"
HASHES = GOLDEN / "hashes.json"

#: bake.json keys that record the machine and the clock, not the result
MACHINE_KEYS = ("seconds", "total_seconds", "rays_per_second", "threads", "runner")

#: the bakes: output name → (input, flags)
BAKES = {
    "scene.vm": ("scene.glb", ("--resolution", "40", "--rays", "24", "--seed", "3")),
    "floor-wall.vm": ("floor-wall.glb", ("--resolution", "32", "--rays", "48", "--uv", "atlas",
                                         "--weighting", "uniform", "--adaptive", "error",
                                         "--normal-convention", "directx", "--blur", "0.7")),
    "floor-wall-ao.vm": ("floor-wall.glb", ("--resolution", "24", "--rays", "16", "--ao-only",
                                            "--no-tangent-space", "--adaptive")),
}
#: files of a bundle compared byte for byte (bake.json is compared without MACHINE_KEYS)
BUNDLE_FILES = ("visibility.exr", "ao.png", "bent_normals.png", "bent_normals_tangent.exr",
                "bent_normals_tangent.png", "mesh.glb")
#: texture-space shades of scene.vm: output stem → flags
SHADES = {
    "shade-vm": ("--model", "vm", "--rotation", "30"),
    "shade-no-occlusion": ("--model", "no-occlusion",),
    "shade-vm-lights": ("--model", "vm-lights", "--lights", "2"),
    "shade-reference": ("--model", "reference", "--samples", "16", "--seed", "2"),
}
#: headless frames of a bundle: output stem → flags
FRAMES = {
    "frame-vm": ("--mode", "vm", "--env-rotation", "45"),
    "frame-vm-lights": ("--mode", "vm-lights",),
    "frame-ao": ("--mode", "ao",),
    "frame-bent": ("--mode", "bent",),
    "frame-no-occlusion": ("--mode", "no-occlusion", "--albedo", "0.6", "--tonemap", "reinhard"),
}
FRAME_FLAGS = ("--headless", "--size", "64x48", "--eye", "3,2.5,4", "--target", "0,0.3,0",
               "--exposure", "0")


def make_inputs(folder: Path) -> None:
    """The inputs as the scene generators make them today (run only when regenerating)."""
    from scenes import environments, gltf_scene
    from scenes.library import mesh_bytes

    folder.mkdir(parents=True, exist_ok=True)
    gltf_scene.write_scene(folder / "scene.glb")
    (folder / "floor-wall.glb").write_bytes(mesh_bytes("floor-wall"))
    environments.write_environment("clear-sky", folder / "sky.exr", height=32)


def _run(argv: list[str]) -> None:
    from viewer.cli import main

    code = main([*argv, "--quiet"] if argv[0] == "bake" else argv)
    if code != 0:
        raise AssertionError(f"vismap {' '.join(argv)} exited {code}")


def produce(inputs: Path, out: Path, golden_bundle: Path | None = None) -> dict[str, Path]:
    """Run every golden case into `out`; the produced files by their name in hashes.json.
    `golden_bundle`: the kept scene.vm, viewed as it is (a bundle of today read by later code)."""
    files: dict[str, Path] = {}
    for name, (mesh, flags) in BAKES.items():
        _run(["bake", str(inputs / mesh), "-o", str(out / name), *flags])
        for f in BUNDLE_FILES:
            if (out / name / f).is_file():
                files[f"{name}/{f}"] = out / name / f
        record = json.loads((out / name / "bake.json").read_text())
        for key in MACHINE_KEYS:
            record.pop(key, None)
        steady = out / f"{name}.bake-steady.json"
        steady.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
        files[f"{name}/bake.json (steady)"] = steady
    sky = inputs / "sky.exr"
    _run(["filter-env", str(sky), "-o", str(out / "irradiance.exr"), "--size", "32x16",
          "--lights", "2", "--no-report", "-q"])
    for f in ("irradiance.exr", "irradiance.lights.json", "irradiance.residual.exr"):
        files[f] = out / f
    for stem, flags in SHADES.items():
        _run(["shade", str(out / "scene.vm"), str(sky), *flags, "--no-store", "--threads", "2",
              "-o", str(out / f"{stem}.exr"), "-q"])
        files[f"{stem}.exr (steady)"] = steady_exr(out / f"{stem}.exr")
        files[f"{stem}.png"] = out / f"{stem}.png"
    views = {"": out / "scene.vm"}
    if golden_bundle is not None:
        views["kept-"] = golden_bundle
    for prefix, bundle in views.items():
        for stem, flags in FRAMES.items():
            shot = out / f"{prefix}{stem}.png"
            _run(["view", str(bundle), "--env", str(sky), *FRAME_FLAGS, *flags, "--screenshot", str(shot)])
            files[shot.name] = shot
    return files


def steady_exr(path: Path) -> Path:
    """A shaded EXR as pixels and header, without the clock (its entry's "seconds"): the
    header records how long the shade took, so the file's bytes differ from run to run."""
    import OpenImageIO as oiio
    import numpy as np

    image = oiio.ImageInput.open(str(path))
    spec = image.spec()
    pixels = image.read_image(oiio.FLOAT)
    image.close()
    header = {a.name: str(a.value) for a in spec.extra_attribs}
    entry = json.loads(header.pop("vismap:entry"))
    entry.pop("seconds")
    header["vismap:entry"] = entry
    header["channels"] = list(spec.channelnames)
    steady = path.with_name(path.name + ".steady")
    digest = hashlib.sha256(np.ascontiguousarray(pixels, np.float32).tobytes()).hexdigest()
    steady.write_text(json.dumps({"header": header, "pixels_sha256": digest}, indent=1,
                                 sort_keys=True) + "\n")
    return steady


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def regenerate() -> None:
    """Rewrite tests/golden/: inputs, the kept scene.vm bundle, and hashes.json."""
    import tempfile

    if GOLDEN.exists():
        shutil.rmtree(GOLDEN)
    make_inputs(INPUTS)
    with tempfile.TemporaryDirectory() as tmp:
        files = produce(INPUTS, Path(tmp))
        kept = GOLDEN / "scene.vm"
        shutil.copytree(Path(tmp) / "scene.vm", kept)
        hashes = {name: sha256(p) for name, p in sorted(files.items())}
    # the kept bundle viewed as it is gives the frames of the fresh one
    hashes.update({f"kept-{stem}.png": hashes[f"{stem}.png"] for stem in FRAMES})
    HASHES.write_text(json.dumps(dict(sorted(hashes.items())), indent=1) + "\n")
    print(f"wrote {len(hashes)} hashes to {HASHES}")


if __name__ == "__main__":
    sys.path.insert(0, str(GOLDEN.parents[1]))
    regenerate()
