"""A wavy height field with its own UVs, at any size: the big meshes of `vismap bench --only big`
(1 M and 10 M triangles), written as binary PLY straight from numpy (no per-vertex loop)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def height_grid(side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices (side², 3) float32, faces (2(side−1)², 3) int32, uvs (side², 2) float32): a unit
    square in x–z with y = 0.04·sin(9x)·cos(7z) + 0.02·sin(23(x + z)) (ridges that occlude),
    u = x, v = z, counter-clockwise seen from +Y."""
    t = np.linspace(0.0, 1.0, side, dtype=np.float32)
    x, z = np.meshgrid(t, t)
    y = 0.04 * np.sin(9 * x) * np.cos(7 * z) + 0.02 * np.sin(23 * (x + z))
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3).astype(np.float32)
    i = np.arange(side * side, dtype=np.int32).reshape(side, side)[:-1, :-1].reshape(-1)
    a, b, c, d = i, i + 1, i + side, i + side + 1
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    uvs = np.stack([x, z], axis=-1).reshape(-1, 2).astype(np.float32)
    return vertices, faces, uvs


def side_for(triangles: int) -> int:
    """The grid side whose triangle count is closest to `triangles`."""
    return int(round(np.sqrt(triangles / 2.0))) + 1


def write_height_grid_ply(path: str | Path, triangles: int, uvs: bool = True) -> Path:
    """Write a height grid of about `triangles` triangles as binary little-endian PLY (with
    texture coordinates `s`, `t` when `uvs`)."""
    path = Path(path)
    vertices, faces, uv = height_grid(side_for(triangles))
    names = ["x", "y", "z"] + (["s", "t"] if uvs else [])
    record = np.empty(len(vertices), dtype=[(n, "<f4") for n in names])
    for k, n in enumerate("xyz"):
        record[n] = vertices[:, k]
    if uvs:
        record["s"], record["t"] = uv[:, 0], uv[:, 1]
    face_record = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
    face_record["n"], face_record["i"] = 3, faces
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(vertices)}",
              *[f"property float {n}" for n in names], f"element face {len(faces)}",
              "property list uchar int vertex_indices", "end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode())
        record.tofile(fh)
        face_record.tofile(fh)
    return path
