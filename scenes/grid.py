"""A wavy height field with its own UVs, at any size: the big meshes of `vismap bench --only big`
(1 M and 10 M triangles), written as binary PLY, ascii OBJ or binary STL straight from numpy
(no per-line loop: the OBJ's text is made by numpy digit arithmetic, in blocks of lines)."""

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


_OBJ_BLOCK = 1 << 20                      # lines formatted at once (~100 MB of temporaries)


def _digits(q: np.ndarray, width: int, min_digits: int = 1) -> np.ndarray:
    """(n, width) uint8 decimal digits of non-negative ints q (< 10**width), leading zeros
    beyond min_digits as 0 bytes (removed when the text is joined)."""
    q = q.astype(np.int64)
    out = np.empty((len(q), width), dtype=np.uint8)
    for k in range(width):
        out[:, width - 1 - k] = q % 10
        q = q // 10
    lead = np.cumsum(out != 0, axis=1) == 0               # zeros before the first non-zero
    lead[:, width - min_digits:] = False
    out += 48
    out[lead] = 0
    return out


def _fixed(x: np.ndarray, decimals: int = 6) -> np.ndarray:
    """(n, k) uint8 text of floats as `-12.345678` (sign only when negative, 0 bytes as gaps)."""
    scale = 10 ** decimals
    q = np.rint(np.abs(x.astype(np.float64)) * scale).astype(np.int64)
    if len(q) and not q.max() < 10 ** 8 * scale:
        raise ValueError("a value of 1e8 or more (or not finite): not written in fixed point")
    whole = _digits(q // scale, 8)
    sign = np.where((x < 0) & (q > 0), ord("-"), 0).astype(np.uint8)[:, None]
    dot = np.full((len(x), 1), ord("."), dtype=np.uint8)
    return np.hstack([sign, whole, dot, _digits(q % scale, decimals, decimals)])


def _text(columns: list, n: int) -> bytes:
    """The lines made of `columns` (each an (n, k) uint8 array or a bytes constant), joined."""
    parts = [np.broadcast_to(np.frombuffer(c, np.uint8), (n, len(c))) if isinstance(c, bytes)
             else c for c in columns]
    text = np.hstack(parts)
    return text[text != 0].tobytes()


def write_height_grid_obj(path: str | Path, triangles: int, uvs: bool = True) -> Path:
    """Write a height grid of about `triangles` triangles as ascii OBJ: `v x y z` (6 decimals),
    with `uvs` also `vt u v` and faces `f a/a b/b c/c`, else faces `f a b c`."""
    path = Path(path)
    vertices, faces, uv = height_grid(side_for(triangles))
    with open(path, "wb") as fh:
        fh.write(b"# vismap height grid\n")
        for lo in range(0, len(vertices), _OBJ_BLOCK):
            v = vertices[lo:lo + _OBJ_BLOCK]
            fh.write(_text([b"v ", _fixed(v[:, 0]), b" ", _fixed(v[:, 1]), b" ",
                            _fixed(v[:, 2]), b"\n"], len(v)))
        for lo in range(0, len(uv) if uvs else 0, _OBJ_BLOCK):
            t = uv[lo:lo + _OBJ_BLOCK]
            fh.write(_text([b"vt ", _fixed(t[:, 0]), b" ", _fixed(t[:, 1]), b"\n"], len(t)))
        width = len(str(len(vertices)))
        for lo in range(0, len(faces), _OBJ_BLOCK):
            f = faces[lo:lo + _OBJ_BLOCK].astype(np.int64) + 1
            cols = [b"f"]
            for k in range(3):
                d = _digits(f[:, k], width)
                cols += [b" ", d] + ([b"/", d] if uvs else [])
            fh.write(_text(cols + [b"\n"], len(f)))
    return path


def write_height_grid_stl(path: str | Path, triangles: int) -> Path:
    """Write a height grid of about `triangles` triangles as binary STL (a triangle soup, each
    facet with its unit normal in float32)."""
    path = Path(path)
    vertices, faces, _ = height_grid(side_for(triangles))
    record = np.zeros(len(faces), dtype=[("normal", "<f4", 3), ("vertices", "<f4", (3, 3)),
                                         ("attr", "<u2")])
    for lo in range(0, len(faces), _OBJ_BLOCK):
        tri = vertices[faces[lo:lo + _OBJ_BLOCK]]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(n, axis=1, keepdims=True)
        record["normal"][lo:lo + _OBJ_BLOCK] = np.divide(n, length, out=np.zeros_like(n),
                                                         where=length > 0)
        record["vertices"][lo:lo + _OBJ_BLOCK] = tri
    with open(path, "wb") as fh:
        fh.write(b"vismap height grid".ljust(80, b" "))
        fh.write(np.uint32(len(faces)).astype("<u4").tobytes())
        record.tofile(fh)
    return path
