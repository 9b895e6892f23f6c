"""Bombs the estimate must see and inputs that crashed: one line on stderr and exit 2 (or a
valid result), bounded in time and memory, with warnings as errors.

Each test builds its hostile input itself: a GLB whose nodes instance one mesh 10 k times, a PNG
declaring 20,000 × 10,000 from a small zlib stream of zeros, an honest 16,384 × 8,192 EXR, a
glTF texture declaring 14,000², environments of 100×50, 66×33 and 2×1, and damaged bundles and
checkpoints.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest

from baker.pipeline.costs import declared_triangles
from viewer.cli import main


def run_cli(argv, capsys) -> tuple[int, list[str]]:
    """(exit status, stderr lines) of `vismap ARGV`, every warning an error."""
    with warnings.catch_warnings(), np.errstate(all="raise"):
        warnings.simplefilter("error")
        try:
            code = main([str(a) for a in argv])
        except SystemExit as exc:
            code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


def assert_one_line(code, err, needle):
    assert code == 2, err
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert needle in err[0], err


def run_child(argv, timeout=120):
    """`vismap ARGV` in a fresh process: (exit status, stderr lines, peak resident kB since exec)."""
    code = ("import pathlib, re, sys, warnings; warnings.simplefilter('error'); "
            "from viewer.cli import main; rc = main(sys.argv[1:]); print(re.search(r'VmHWM:\\s*(\\d+)', "
            "pathlib.Path('/proc/self/status').read_text())[1], file=sys.stderr); sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                         text=True, timeout=timeout)
    lines = run.stderr.strip().splitlines()
    return run.returncode, lines[:-1], int(lines[-1]) if lines and lines[-1].isdigit() else None


# --- the estimate sees instancing ---------------------------------------------------------------

def grid_glb(path, n, instances, offset=3.0):
    """A GLB of one n×n grid mesh (2n² triangles) instanced by `instances` nodes in a row."""
    k = n + 1
    u, v = np.meshgrid(np.arange(k, dtype=np.float32) / n, np.arange(k, dtype=np.float32) / n)
    pos = np.stack([u.ravel(), np.zeros(k * k, np.float32), v.ravel()], axis=1).astype(np.float32)
    i = (np.arange(n)[:, None] * k + np.arange(n)[None, :]).ravel().astype(np.uint32)
    tri = np.concatenate([np.stack([i, i + k, i + 1], 1), np.stack([i + 1, i + k, i + k + 1], 1)])
    idx = tri.astype(np.uint32).ravel()
    blob = pos.tobytes() + idx.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                        {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                       "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0, "translation": [offset * j, 0.0, 0.0]} for j in range(instances)],
        "scenes": [{"nodes": list(range(instances))}],
        "scene": 0,
    }
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return 2 * n * n * instances


def test_declared_triangles_are_what_the_loader_expands_to(tmp_path):
    from baker.meshes.load import load_mesh

    for n, instances in ((4, 1), (3, 5), (6, 2)):
        path = tmp_path / f"g{n}_{instances}.glb"
        want = grid_glb(path, n, instances)
        assert declared_triangles(path) == want == len(load_mesh(path).faces)


def test_a_glb_of_10k_instances_is_refused_up_front(tmp_path):
    """10 k nodes instancing an 80 k-triangle mesh: 800 M triangles, refused before loading
    (seconds, and no more memory than the file and the imports)."""
    path = tmp_path / "bomb.glb"
    assert grid_glb(path, 200, 10_000) == 800_000_000
    assert path.stat().st_size < 3_000_000
    start = time.perf_counter()
    code, err, peak_kb = run_child(["bake", path, "-o", tmp_path / "bomb.vm", "--quiet"])
    seconds = time.perf_counter() - start
    assert code == 2, err
    assert "Traceback" not in "\n".join(err) and "800,000,000 triangles" in err[-1], err
    assert seconds < 30 and peak_kb < 500_000, (seconds, peak_kb)
    assert not (tmp_path / "bomb.vm").exists()


# --- vm-lights on environments whose height is below 64 and not 32 ----------------------------

@pytest.mark.parametrize("width", [100, 66, 2])
def test_vm_lights_takes_small_environments(plane_bake, tmp_path, capsys, width):
    from baker.common.images import read_image, write_exr

    env = tmp_path / f"e{width}.exr"
    write_exr(env, np.random.default_rng(width).gamma(1.0, 1.0, (width // 2, width, 3)).astype(np.float32))
    out = tmp_path / "s.exr"
    code, err = run_cli(["shade", plane_bake["bundle"], env, "--model", "vm-lights", "--no-store",
                         "-o", out], capsys)
    assert code == 0, err
    assert np.isfinite(read_image(out)[0]).all()
