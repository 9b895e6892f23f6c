"""OBJ read by numpy for the common shapes (meshes.readers): `v` (3 or more values: the first
three), `vt` (the first two), `vn`, and `f` in one of v, v/vt, v//vn, v/vt/vn with negative
indices, objects and groups merged (`o`, `g`, `s` ignored), comments on their own lines, `mtllib`
and one material name in `usemtl`.

A position used with different vt/vn indices becomes several vertices, one per distinct
(v, vt, vn) used, ordered by (v, vt, vn) (trimesh orders them by v, ties in no set order; the
vertex set and every corner's position, UV and normal are the same).  Polygons: as trimesh,
fanned per face when faces of different sizes are mixed, otherwise in trimesh's order
(meshes.polygons); a face line of more than MAX_CORNERS corners is refused before parsing.
One vertex referred to both by a positive and by a negative index is one
vertex here, may be two equal ones in trimesh (meshes.load's weld merges them: the same Mesh).
Blocks of lines are read on threads by numpy digit arithmetic (meshes.ascii_numbers).
"""

from __future__ import annotations

import ctypes
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from . import ascii_numbers
from .ascii_numbers import FLOAT_SENTINEL, INT_SENTINEL, blocks_of, fast_floats, fast_ints, parse_lines
from .polygons import MAX_CORNERS, check_corners, triangulate
from .weld import drop_unused

_WORKERS = min(os.cpu_count() or 1, 4)     # threads parsing blocks (fast paths: no GIL)
_MAX_RUNS = 20000                          # more blocks of one kind of line: leave it to trimesh


_V, _VT, _VN, _F, _MTL = 1, 2, 3, 4, 5
_SLASH_TO_SPACE = bytes.maketrans(b"/", b" ")
_PREFIX = {_V: b"v ", _VT: b"vt ", _VN: b"vn ", _F: b"f "}
_FACE_FORMATS = {1: "v", 2: "vt", 3: "vtn"}          # values per corner -> format ("vn": v//vn)


def _line_starts(data: bytes) -> np.ndarray:
    """Offsets of every line's first byte (data ends with a newline), found in windows."""
    a = np.frombuffer(data, dtype=np.uint8)
    window = 16 << 20

    def newlines(lo):
        return np.flatnonzero(a[lo:lo + window] == 10) + (lo + 1)

    windows = range(0, len(a), window)
    if len(windows) > 2 and _WORKERS > 1:
        with ThreadPoolExecutor(_WORKERS) as pool:
            parts = list(pool.map(newlines, windows))
    else:
        parts = [newlines(lo) for lo in windows]
    starts = np.concatenate([np.zeros(1, dtype=np.int64)] + parts)
    return starts[:-1]                                  # the last newline starts no line


def _check_face_lines(data: bytes, starts: np.ndarray) -> None:
    """UserError for a face line of more than MAX_CORNERS corners, before anything is parsed
    (trimesh's reader too would fan it): only lines long enough to hold that many (2 bytes a
    corner at least) are counted, a token being a non-blank byte after a blank one, in windows
    of 16 MB, so a 100 MB line costs its own size in temporaries, not gigabytes."""
    ends = np.r_[starts[1:], len(data)]
    long_lines = np.flatnonzero(ends - starts > 2 * MAX_CORNERS)
    a = np.frombuffer(data, dtype=np.uint8)
    window = 16 << 20
    for i in long_lines:
        lo, hi = int(starts[i]), int(ends[i])
        if a[lo] != ord("f"):
            continue
        tokens = 0
        for w in range(lo, hi - 1, window):
            blank = a[w:min(w + window + 1, hi)] <= 32
            tokens += int(np.count_nonzero(blank[:-1] & ~blank[1:]))
        check_corners(tokens)


def _line_kinds(data: bytes, starts: np.ndarray) -> np.ndarray | None:
    a = np.frombuffer(data, dtype=np.uint8)
    b0 = a[starts]
    b1 = a[np.minimum(starts + 1, len(a) - 1)]
    kind = np.full(len(starts), -1, dtype=np.int8)
    v = b0 == ord("v")                     # "vt "/"vn ": the block parser checks the space
    kind[v & (b1 == 32)] = _V
    kind[v & (b1 == ord("t"))] = _VT
    kind[v & (b1 == ord("n"))] = _VN
    kind[(b0 == ord("f")) & (b1 == 32)] = _F
    end = (b1 == 10) | (b1 == 13) | (b1 == 32)
    named = (b0 == ord("o")) | (b0 == ord("g")) | (b0 == ord("s"))
    kind[(b0 == ord("#")) | (b0 == 10) | ((b0 == 13) & (b1 == 10)) | (named & end)] = 0
    kind[(b0 == ord("m")) | (b0 == ord("u"))] = _MTL
    return None if (kind < 0).any() else kind


def _face_block(block: bytes, lines: int, line_starts: np.ndarray | None = None):
    """(format, corner count of each face, (corners, values) ints) of a block of `f` lines
    whose corners all have one format (v, v/vt, v//vn or v/vt/vn), or None.  line_starts:
    the lines' first bytes (then, without '-', numpy reads the digits: fast_ints)."""
    first = block[:block.find(b"\n") + 1]
    groups = first.split()[1:]
    if not groups:
        return None
    parts = groups[0].split(b"/")
    fmt = {1: "v", 2: "vt", 3: "vtn"}.get(len(parts))
    if fmt is None:
        return None
    if len(parts) == 3 and parts[1] == b"":
        fmt = "vn"
    end = b"\r\n" if first.endswith(b"\r\n") else b"\n"
    layout = block.translate(None, b"0123456789-")
    slashes = {"v": b"", "vt": b"/", "vn": b"//", "vtn": b"//"}[fmt]
    # every line is `f` and corners of this format: with the digits gone, `f` + " /"... + end
    if layout.replace(b" " + slashes, b"") != (b"f" + end) * lines:
        return None
    # corners per line, from the layout's line lengths; each must hold `per` numbers (so no
    # slot between slashes is empty, but v//vn's, whose "//" each corner must have)
    line_len = np.diff(np.r_[-1, np.flatnonzero(np.frombuffer(layout, np.uint8) == 10)])
    corners = (line_len - 1 - len(end)) // (1 + len(slashes))
    per = {"v": 1, "vt": 2, "vn": 2, "vtn": 3}[fmt]
    if fmt in ("vn", "vtn") and block.count(b"//") != (int(corners.sum()) if fmt == "vn" else 0):
        return None
    if not block.startswith(b"f ") or not block.endswith(b"\n"):
        return None
    fast = None
    if ascii_numbers.FAST and line_starts is not None and b"-" not in block:
        fast = fast_ints(block, line_starts)
    if fast is not None:
        values, tokens = fast
        if fmt == "v":
            corners = tokens
        if not np.array_equal(tokens, corners * per) or corners.min() < 3:
            return None
        return fmt, corners, values.reshape(-1, per)
    mark = b" %d " % INT_SENTINEL
    body = block[2:-1].replace(b"\nf ", mark) + mark
    if slashes:
        body = body.translate(_SLASH_TO_SPACE)
    try:
        values = np.fromstring(body, dtype=np.int64, sep=" ")
    except ValueError:
        return None
    del body
    ends = np.flatnonzero(values == INT_SENTINEL)
    if len(ends) != lines or ends[-1] != len(values) - 1:
        return None
    tokens = np.diff(np.r_[-1, ends]) - 1
    if fmt == "v":
        corners = tokens                   # plain indices: any spacing
    if not np.array_equal(tokens, corners * per) or corners.min() < 3:
        return None
    counts = corners
    keep = np.ones(len(values), dtype=bool)
    keep[ends] = False
    return fmt, counts, values[keep].reshape(-1, per)


def _obj_index(idx: np.ndarray, count: int) -> np.ndarray | None:
    """0-based indices from OBJ's 1-based (negative: from the end, as trimesh reads them)."""
    if idx.size == 0 or count == 0:
        return None
    lo, hi = int(idx.min()), int(idx.max())
    if lo > 0:                             # the usual case: all positive
        return None if hi > count else np.subtract(idx, 1, out=idx)
    if (idx == 0).any():
        return None
    out = np.where(idx > 0, idx - 1, idx + count)
    if out.min() < 0 or out.max() >= count:
        return None
    return out


def read_obj(source):
    data = Path(source).read_bytes() if isinstance(source, (str, Path)) else source
    if (b"\\" in data and (b"\\\n" in data or b"\\\r\n" in data)) or \
            (b"\r" in data and data.count(b"\r") != data.count(b"\r\n")):
        return None                        # line continuations, old Mac line ends
    if not data.endswith(b"\n"):
        data = data + (b"\r\n" if b"\r\n" in data else b"\n")
    starts = _line_starts(data)
    _check_face_lines(data, starts)
    kind = _line_kinds(data, starts)
    if kind is None:
        return None
    face_lines = np.flatnonzero(kind == _F)
    if len(face_lines) == 0:
        return None
    mtl = np.flatnonzero(kind == _MTL)
    if len(mtl) > 1000:
        return None
    materials = set()
    for i in mtl:
        words = data[starts[i]:int(starts[i + 1]) if i + 1 < len(starts) else len(data)].split()
        if words[0] == b"usemtl":
            if i > face_lines[0]:
                return None                # materials between faces: trimesh groups by them
            materials.add(b" ".join(words[1:]))
        elif words[0] != b"mtllib":
            return None
    if len(materials) > 1:
        return None
    change = np.flatnonzero(np.diff(kind)) + 1
    run_starts = np.r_[0, change]
    run_ends = np.r_[change, len(kind)]
    run_kind = kind[run_starts]
    keep = (run_kind >= _V) & (run_kind <= _F)
    if keep.sum() > _MAX_RUNS:
        return None
    rows = {_V: [], _VT: [], _VN: []}
    faces = []
    tasks = [(int(k), *block) for k, a, b in zip(run_kind[keep], run_starts[keep], run_ends[keep])
             for block in blocks_of(starts, len(data), int(a), int(b))]

    def parse(task):
        k, lo, hi, lines, first = task
        block = data[lo:hi]
        line_starts = starts[first:first + lines] - lo
        if k == _F:
            return _face_block(block, lines, line_starts)
        got = fast_floats(block, line_starts, _PREFIX[k])
        if got is None:
            got = parse_lines(block, _PREFIX[k], np.float64, FLOAT_SENTINEL, lines)
        return got

    if len(tasks) > 2 and _WORKERS > 1:      # numpy's digit arithmetic releases the GIL
        with ThreadPoolExecutor(_WORKERS) as pool:
            results = list(pool.map(parse, tasks))
    else:
        results = [parse(t) for t in tasks]
    for (k, *_), got in zip(tasks, results):
        if got is None:
            return None
        (faces if k == _F else rows[k]).append(got)
    del results
    last_vertex_line = np.flatnonzero((kind >= _V) & (kind <= _VN))
    late_vertices = len(last_vertex_line) and last_vertex_line[-1] > face_lines[0]
    del data, starts, kind
    result = _obj_mesh(rows, faces, late_vertices)
    if len(tasks) > 2:
        _trim_heap()
    return result


def _trim_heap() -> None:
    """Give the heap's free memory back to the system: glibc keeps the parsed blocks' freed
    memory (up to 1 GB at 10M triangles, mostly in the threads' arenas) for reuse, which
    the later steps then add to (Dask's workers trim so too); a no-op without glibc."""
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def _obj_mesh(rows, faces, late_vertices):
    widths = {k: {r.shape[1] for r in rows[k]} for k in rows}
    if any(len(w) > 1 for w in widths.values()) or not rows[_V] or \
            min(widths[_V]) < 3 or (rows[_VT] and min(widths[_VT]) < 2) or \
            (rows[_VN] and widths[_VN] != {3}):
        return None
    v = np.ascontiguousarray(np.concatenate(rows[_V])[:, :3])
    vt = np.ascontiguousarray(np.concatenate(rows[_VT])[:, :2]) if rows[_VT] else np.zeros((0, 2))
    vn = np.concatenate(rows[_VN]) if rows[_VN] else np.zeros((0, 3))
    rows.clear()                           # the parsed blocks (the caller holds the dict)
    fmts = {f[0] for f in faces}
    if len(fmts) != 1:
        return None
    fmt = fmts.pop()
    counts = np.concatenate([f[1] for f in faces])
    mixed_sizes = counts.min() != counts.max()
    sizes = {"v": [len(v)], "vt": [len(v), len(vt)], "vn": [len(v), len(vn)],
             "vtn": [len(v), len(vt), len(vn)]}[fmt]
    ends = np.cumsum([len(f[2]) for f in faces])
    flats = [np.empty(int(ends[-1]), dtype=np.int64) for _ in sizes]

    def fill(i):                           # each block's columns into place, then freed
        block, faces[i] = faces[i][2], None
        for j, flat in enumerate(flats):
            flat[ends[i] - len(block):ends[i]] = block[:, j]

    if len(faces) > 2 and _WORKERS > 1:
        with ThreadPoolExecutor(_WORKERS) as pool:
            list(pool.map(fill, range(len(faces))))
    else:
        for i in range(len(faces)):
            fill(i)
    faces.clear()
    idx = []
    for flat, count in zip(flats, sizes):
        if late_vertices and (flat < 0).any():
            return None                    # relative indices before later vertices: trimesh
        flat = _obj_index(flat, count)
        if flat is None:
            return None
        tri = triangulate(counts, flat, fan_per_face=mixed_sizes)
        if tri is None:
            return None
        idx.append(tri)
    del flats
    fv = idx[0]
    if fmt == "v":
        return (*drop_unused(v, fv), None, None)
    # one vertex per distinct (v, vt, vn) the corners use, ordered by (v, vt, vn)
    attrs = idx[1:]
    consistent = True
    per_vertex = []
    for a in attrs:
        of_v = np.full(len(v), -1, dtype=np.int64)
        of_v[fv.reshape(-1)] = a.reshape(-1)
        per_vertex.append(of_v)
        consistent = consistent and bool((of_v[fv] == a).all())
    if consistent:                         # no position with two UVs/normals: keep v's order
        vertices, faces_out, *picks = drop_unused(v, fv, *per_vertex)
    else:
        if float(np.prod(np.array(sizes, dtype=np.float64))) >= 2.0 ** 62:
            return None
        key = fv.reshape(-1).astype(np.int64)
        for a, size in zip(attrs, sizes[1:]):
            key = key * size + a.reshape(-1)
        uniq, inverse = np.unique(key, return_inverse=True)
        faces_out = inverse.reshape(-1, 3).astype(np.int64)
        picks = []
        for size in sizes[:0:-1]:
            uniq, r = np.divmod(uniq, size)
            picks.insert(0, r)
        vertices = v[uniq]
    uvs = normals = None
    if fmt in ("vt", "vtn"):
        uvs = vt[picks[0]]
    if fmt in ("vn", "vtn"):
        normals = vn[picks[-1]]
    return vertices, faces_out, normals, uvs
