"""Fast numpy readers for the common shapes of PLY, OBJ and STL (issue 12: 10M triangles in
≤ 20 s and ≤ 3 GB), giving what baker.mesh's trimesh path gives for a single-part file:
(vertices float64 (n, 3), faces int64 (m, 3), the file's vertex normals or None, UVs or None).

`read_mesh(path)` returns that tuple, or None when the file is of a shape these readers do not
take (then trimesh reads it, as before): anything unusual falls back rather than risk a wrong
mesh.  A file that is plainly corrupt (a binary PLY whose header does not match its size)
raises ValueError with the reason; no count from a header is used to allocate before it has
been checked against the file's size.

What is read, and how it matches trimesh (`trimesh.load(..., process=False)`):
  * PLY, ascii and binary (either endian): a `vertex` element of scalar properties (x y z
    required; nx ny nz; texture_u texture_v, u v or s t, looked for in that order) and a `face`
    element whose one list is `vertex_indices`/`vertex_index` (plus scalar properties in
    binary).  Polygons are triangulated in trimesh's order (triangles, then every quad's
    (0, 1, 2), then every quad's (2, 3, 0), then fans).  Binary faces must all have the
    first face's corner count (trimesh reads them so too).  Ascii values are rounded to the
    declared type, as trimesh does.  With UVs, trimesh keeps only the vertices faces use:
    so do these; trimesh then also drops the file's normals when a vertex was unused (their
    count no longer matches): these keep them; and trimesh gives UVs within ~1e-8 of each
    other one of their values (its unique_rows rounds): these keep every UV as the file has it.
  * OBJ: `v` (3 or more values: the first three), `vt` (the first two), `vn`, and `f` in one
    of v, v/vt, v//vn, v/vt/vn with negative indices, objects and groups merged (`o`, `g`, `s`
    ignored), comments on their own lines, `mtllib` and one material name in `usemtl`.  A
    position used with different vt/vn indices becomes several vertices, one per distinct
    (v, vt, vn) used, ordered by (v, vt, vn) (trimesh orders them by v, ties in no set order;
    the vertex set and every corner's position, UV and normal are the same).  Polygons: as
    trimesh, fanned per face when faces of different sizes are mixed, otherwise as above.
    One vertex referred to both by a positive and by a negative index is one vertex here,
    may be two equal ones in trimesh (baker.mesh's weld merges them: the same Mesh).
  * STL: binary (the size matches the count) and ascii with one solid: a triangle soup,
    three vertices per face, as trimesh (binary float32 values, ascii parsed in float64).
ASCII is parsed in blocks of ~16 MB, each line's count of values checked without a Python loop
over lines.  OBJ's blocks are read on threads by numpy digit arithmetic (`_fast_floats`,
`_fast_ints`: decimals of up to 15 digits without exponent, indices without '-'), which frees
the GIL and gives np.fromstring's values bit for bit; any other block is read by np.fromstring
with a sentinel number after each line, as before (tests/test_mesh_readers.py compares them).

Length: about 800 lines, because the three formats share the block parsers and the
triangulation, and each needs its own checks that a file is of the shape read (a wrong mesh
is worse than the slower reader); split by format, each part would import the shared half.
"""

from __future__ import annotations

import ctypes
import os
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
              "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
              "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
              "uint64": "u8", "float16": "f2", "float32": "f4", "float64": "f8"}
_UV_NAMES = (("texture_u", "texture_v"), ("u", "v"), ("s", "t"))
_FLOAT_SENTINEL = -7.0e307                 # a number after each line: its count is checked
_INT_SENTINEL = -9111111111111111111
_BLOCK_BYTES = 16 << 20                    # ascii parsed in blocks of about this many bytes
_WORKERS = min(os.cpu_count() or 1, 4)     # threads parsing blocks (fast paths: no GIL)
_MAX_RUNS = 20000                          # more blocks of one kind of line: leave it to trimesh


def read_mesh(path) -> tuple | None:
    """(vertices, faces, normals or None, uvs or None) of a PLY/OBJ/STL file, or None where
    trimesh should read it (see the module doc).  ValueError: the file is corrupt."""
    path = Path(path)
    ext = path.suffix.lower()
    reader = {".ply": read_ply, ".obj": read_obj, ".stl": read_stl}.get(ext)
    if reader is None:
        return None
    result = reader(path)
    if result is None or len(result[1]) == 0 or len(result[0]) == 0:
        return None                        # no faces: trimesh says what it is
    return result


# ---------------------------------------------------------------------------- shared

def _parse_lines(block: bytes, prefix: bytes, dtype, sentinel, lines: int) -> np.ndarray | None:
    """(lines, k) values of a block of `lines` lines, each `prefix` + k numbers + newline, or
    None when a line has another count or a token is not a number (a line without the
    prefix leaves a newline unmarked: one sentinel too few)."""
    if not block.startswith(prefix) or not block.endswith(b"\n") or lines == 0:
        return None
    mark = b" %d " % sentinel if dtype is np.int64 else b" %r " % sentinel
    body = block[len(prefix):-1].replace(b"\n" + prefix, mark) + mark
    try:
        values = np.fromstring(body, dtype=dtype, sep=" ")
    except ValueError:
        return None
    if len(values) % lines:
        return None
    rows = values.reshape(lines, -1)
    if rows.shape[1] < 2 or not (rows[:, -1] == sentinel).all() or \
            int((values == sentinel).sum()) != lines:
        return None
    return rows[:, :-1]


def _blocks_of(starts: np.ndarray, size: int, a: int, b: int):
    """(first byte, end byte, lines, first line) of blocks of about _BLOCK_BYTES covering
    lines a..b-1 (line i ends where line i + 1 starts; the last, at `size`)."""
    while a < b:
        c = int(np.searchsorted(starts, starts[a] + _BLOCK_BYTES, side="right"))
        c = min(max(c - 1, a + 1), b)
        yield int(starts[a]), int(starts[c]) if c < len(starts) else size, c - a, a
        a = c


def triangulate(counts: np.ndarray, flat: np.ndarray,
                fan_per_face: bool = False) -> np.ndarray | None:
    """(m, 3) triangles of polygons given by their corner counts and concatenated indices, in
    trimesh's order: triangles, then every quad's (0, 1, 2), then every quad's (2, 3, 0), then
    fans (0, i+1, i+2) of larger polygons; fan_per_face: each face's triangles in face order,
    a quad as (0, 1, 2), (2, 3, 0) (trimesh's OBJ reader for mixed sizes).  None: a polygon of
    fewer than 3 corners."""
    counts = np.asarray(counts, dtype=np.int64)
    if len(counts) == 0 or counts.min() < 3:
        return None
    if counts.min() == counts.max() and counts[0] == 3:
        return flat.reshape(-1, 3)
    offsets = np.cumsum(counts) - counts
    tris_per = counts - 2
    face_of = np.repeat(np.arange(len(counts)), tris_per)           # face of each triangle
    k = np.arange(len(face_of)) - np.repeat(np.cumsum(tris_per) - tris_per, tris_per)
    base = offsets[face_of]
    quad = counts[face_of] == 4
    a = base.copy()
    b = base + k + 1
    c = base + k + 2
    second = quad & (k == 1)                    # a quad's second triangle: (2, 3, 0)
    a[second], b[second], c[second] = base[second] + 2, base[second] + 3, base[second]
    tri = np.stack([flat[a], flat[b], flat[c]], axis=1)
    if fan_per_face:
        return tri
    kind = np.where(counts[face_of] == 3, 0, np.where(quad, 1 + k, 3))   # trimesh's grouping
    return tri[np.argsort(kind, kind="stable")]


# ---------------------------------------------------------------------------- fast ascii

# Numbers parsed by numpy arithmetic on the bytes (about 4x np.fromstring, which holds the GIL
# for each number): each digit run of up to 16 digits is read as two 8-byte words whose digits
# are combined in parallel (SWAR).  A decimal of at most 15 digits and no exponent is the
# integer of its digits over a power of ten: both exact in float64, so their one rounded
# quotient is the correctly rounded value, that of strtod and np.fromstring (the fast path
# of Clinger's algorithm).  Anything else (exponents, '+', longer numbers, other bytes):
# None, and np.fromstring reads the block as before.
_FAST = True                               # tests turn it off to compare the two paths
_SEP, _DIGIT, _DOT, _MINUS, _OTHER = 0, 1, 2, 3, 4
_CLASS = np.full(256, _OTHER, dtype=np.uint8)
_CLASS[[32, 9, 13, 10]] = _SEP              # space, tab, CR, LF: fromstring's whitespace here
_CLASS[48:58] = _DIGIT
_CLASS[ord(".")] = _DOT
_CLASS[ord("-")] = _MINUS
_ZEROS = np.uint64(0x3030303030303030)
_KEEP = np.array([0] + [((1 << (8 * L)) - 1) << (8 * (8 - L)) for L in range(1, 9)],
                 dtype=np.uint64)            # the top L bytes of a word (the last L chars)
_ZKEEP = _KEEP & _ZEROS
_POW10 = 10.0 ** np.arange(23)
_IPOW10 = 10 ** np.arange(17, dtype=np.int64)


def _words(a: np.ndarray) -> np.ndarray:
    """Every 8-byte little-endian window of a (8 padding bytes first): w[i] = a[i-8:i]."""
    pad = np.concatenate([np.full(8, 32, np.uint8), a])
    return np.ndarray(shape=(len(pad) - 7,), dtype="<u8", buffer=pad, strides=(1,))


def _digits8(word: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Values of the last `length` (0..8) ASCII digits of each word (SWAR)."""
    w = word & _KEEP[length]
    w -= _ZKEEP[length]                      # digits 0..9; the bytes not kept stay 0
    w = (w * np.uint64(10) + (w >> np.uint64(8))) & np.uint64(0x00FF00FF00FF00FF)
    w = ((w * np.uint64(6553601)) >> np.uint64(16)) & np.uint64(0x0000FFFF0000FFFF)
    return ((w * np.uint64(42949672960001)) >> np.uint64(32)).astype(np.int64)


def _digit_runs(words: np.ndarray, end: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Values of the digit runs ending before byte `end`, `length` (0..16) digits each."""
    lo = np.minimum(length, 8)
    value = _digits8(words[end], lo)
    long = length > 8
    if long.any():
        value[long] += _digits8(words[end[long] - 8], length[long] - 8) * 100_000_000
    return value


def _tokens(a: np.ndarray, cls: np.ndarray):
    """(start, end) of each maximal run of non-separator bytes (a ends with a separator)."""
    solid = cls != _SEP
    edge = np.flatnonzero(solid[1:] != solid[:-1]) + 1
    if solid[0]:
        edge = np.r_[0, edge]
    return edge[0::2], edge[1::2]


def _per_line(starts: np.ndarray, line_starts: np.ndarray) -> np.ndarray:
    """Tokens per line, from the tokens' and the lines' first bytes (the usual case, k on
    every line, is checked by each line's first and last token alone)."""
    lines, t = len(line_starts), len(starts)
    k = t // lines if lines else 0
    if k and k * lines == t:
        head = starts[::k]                        # line i's first token, if k on each
        if (head >= line_starts).all() and (starts[k - 1::k][:-1] < line_starts[1:]).all():
            return np.full(lines, k)
    return np.diff(np.r_[np.searchsorted(starts, line_starts), t])


def _fast_floats(block: bytes, line_starts: np.ndarray, prefix: bytes) -> np.ndarray | None:
    """(lines, k) float64 values of lines `prefix` + k decimals, as np.fromstring reads them;
    None: not of that plain shape (then the slow path decides)."""
    a = np.frombuffer(block, dtype=np.uint8)
    if not _FAST or len(a) == 0 or a[-1] != 10 or len(line_starts) == 0 or \
            int(line_starts[-1]) + len(prefix) >= len(a):
        return None
    cls = _CLASS[a]
    for j, byte in enumerate(prefix):
        if not (a[line_starts + j] == byte).all():
            return None
        cls[line_starts + j] = _SEP
    if (cls == _OTHER).any():
        return None
    start, end = _tokens(a, cls)
    per = _per_line(start, line_starts)
    k = int(per[0]) if len(per) else 0
    if k < 1 or not (per == k).all():
        return None
    cls = np.r_[cls, np.uint8(_SEP)]              # so that end + 1 is in range
    minus = np.flatnonzero(cls == _MINUS)
    dots = np.flatnonzero(cls == _DOT)
    if (cls[minus - 1] != _SEP).any() or (cls[minus + 1] != _DIGIT).any() or \
            (cls[dots - 1] != _DIGIT).any() or (cls[dots + 1] != _DIGIT).any():
        return None                               # '-' only first, '.' between digits
    if len(dots) == len(start) and (dots > start).all() and (dots < end).all():
        dot = dots                                # the usual case: one dot in each number
    else:
        tok_of_dot = np.searchsorted(start, dots, side="right") - 1
        if len(dots) > 1 and not (np.diff(tok_of_dot) > 0).all():
            return None                           # two dots in one number
        dot = end.copy()
        dot[tok_of_dot] = dots
    negative = cls[start] == _MINUS
    int_start = start + negative
    int_len = dot - int_start
    frac_len = np.maximum(end - dot - 1, 0)
    if int(int_len.max()) > 15 or int((int_len + frac_len).max()) > 15:
        return None
    words = _words(a)
    whole = _digit_runs(words, dot, int_len)
    frac = _digit_runs(words, end, frac_len)
    mantissa = whole * _IPOW10[frac_len] + frac   # < 10**15: exact in float64
    values = mantissa.astype(np.float64) / _POW10[frac_len]
    np.negative(values, out=values, where=negative)
    return values.reshape(-1, k)


def _fast_ints(block: bytes, line_starts: np.ndarray):
    """(values, tokens per line) of a block of face lines already checked to be `f` and
    corners of digits (no '-'), as np.fromstring reads them; None: a number too long."""
    a = np.frombuffer(block, dtype=np.uint8)
    digit = (a >= 48) & (a <= 57)
    edge = np.flatnonzero(digit[1:] != digit[:-1]) + 1    # a line starts with 'f', ends '\n'
    start, end = edge[0::2], edge[1::2]
    length = end - start
    if len(length) == 0 or int(length.max()) > 16:
        return None
    values = _digit_runs(_words(a), end, length)
    return values, _per_line(start, line_starts)


# ---------------------------------------------------------------------------- PLY

def _ply_header(data: bytes):
    if not data.startswith(b"ply"):
        return None
    end = data.find(b"end_header")
    if end < 0:
        return None
    nl = data.find(b"\n", end)
    if nl < 0 or data[end + 10:nl].strip():
        return None
    lines = data[:end].decode("latin-1").splitlines()
    if not lines or lines[0].strip() != "ply":
        return None
    fmt, elements = None, []
    for raw in lines[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) == 3 and fmt is None:
            fmt = words[1]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and elements:
            if len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1][2].append((words[2], _PLY_TYPES[words[1]], None))
            elif len(words) == 5 and words[1] == "list" and words[2] in _PLY_TYPES \
                    and words[3] in _PLY_TYPES:
                elements[-1][2].append((words[4], _PLY_TYPES[words[3]], _PLY_TYPES[words[2]]))
            else:
                return None
        else:
            return None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        return None
    if [e[0] for e in elements] != ["vertex", "face"]:
        return None
    (_, nv, vprops), (_, nf, fprops) = elements
    names = [p[0] for p in vprops]
    if len(set(names)) != len(names) or any(p[2] for p in vprops) or \
            not {"x", "y", "z"} <= set(names):
        return None
    lists = [p for p in fprops if p[2]]
    if len(lists) != 1 or lists[0][0] not in ("vertex_indices", "vertex_index") or \
            lists[0][1][0] not in "iu" or lists[0][2][0] not in "iu" or \
            len({p[0] for p in fprops}) != len(fprops):
        return None
    return fmt, nl + 1, nv, vprops, nf, fprops


def _ply_result(columns, faces):
    """(vertices, faces, normals, uvs) from vertex columns by name (trimesh's choices)."""
    vertices = np.stack([columns[c].astype(np.float64) for c in "xyz"], axis=1)
    normals = None
    if all(c in columns for c in ("nx", "ny", "nz")):
        normals = np.stack([columns[c].astype(np.float64) for c in ("nx", "ny", "nz")], axis=1)
    uvs = None
    for u, v in _UV_NAMES:
        if u in columns and v in columns:
            uvs = np.stack([columns[u].astype(np.float64), columns[v].astype(np.float64)], axis=1)
            break
    faces = np.asarray(faces).astype(np.int64)
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        return None                        # trimesh says which face is wrong
    if uvs is not None:                    # trimesh keeps the used vertices only (see above)
        used = np.zeros(len(vertices), dtype=bool)
        used[faces.reshape(-1)] = True
        if not used.all():
            remap = np.cumsum(used) - 1
            faces = remap[faces]
            vertices, uvs = vertices[used], uvs[used]
            normals = None if normals is None else normals[used]
    return vertices, faces, normals, uvs


def read_ply(source):
    data = Path(source).read_bytes() if isinstance(source, (str, Path)) else source
    head = _ply_header(data)
    if head is None:
        return None
    fmt, start, nv, vprops, nf, fprops = head
    if fmt == "ascii":
        return _ply_ascii(data, start, nv, vprops, nf, fprops)
    order = "<" if fmt == "binary_little_endian" else ">"
    vdtype = np.dtype([(n, order + t) for n, t, _ in vprops])
    body = len(data) - start
    if nv * vdtype.itemsize > body:
        raise ValueError(f"the header's {nv:,} vertices need {nv * vdtype.itemsize:,} bytes, "
                         f"the file has {body:,} after its header")
    fstart = start + nv * vdtype.itemsize
    # every face has the first face's corner count (as trimesh reads it); the rest is checked
    fields, count_field, index_field, k = [], None, None, None
    offset = fstart
    for name, t, ct in fprops:
        if ct is None:
            fields.append((name, order + t))
            offset += np.dtype(t).itemsize
            continue
        csize = np.dtype(ct).itemsize
        if nf == 0 or offset + csize > len(data):
            return None
        k = int(np.frombuffer(data, dtype=order + ct, count=1, offset=offset)[0])
        if not 3 <= k <= 1000:
            return None
        count_field, index_field = name + "_count", name
        fields += [(count_field, order + ct), (index_field, order + t, (k,))]
        offset += csize + k * np.dtype(t).itemsize
    fdtype = np.dtype(fields)
    need = nv * vdtype.itemsize + nf * fdtype.itemsize
    if need != body:
        raise ValueError(f"the header's {nv:,} vertices and {nf:,} faces of {k} corners need "
                         f"{need:,} bytes, the file has {body:,} after its header")
    vert = np.frombuffer(data, dtype=vdtype, count=nv, offset=start)
    face = np.frombuffer(data, dtype=fdtype, count=nf, offset=fstart)
    if not (face[count_field] == k).all():
        raise ValueError(f"faces have different corner counts (the first has {k}); "
                         "convert the polygons to triangles")
    idx = face[index_field]
    faces = triangulate(np.full(nf, k), idx.reshape(-1)) if k != 3 else idx
    return _ply_result({n: vert[n] for n, _, _ in vprops}, faces)


def _ply_ascii(data, start, nv, vprops, nf, fprops):
    if len(fprops) != 1:
        return None
    body = data[start:]
    if not body.isascii() or body.count(b"\r") != body.count(b"\r\n") or \
            re.search(rb"[\x0b\x0c\x1c-\x1e]", body):
        return None
    body = body.rstrip() + b"\n"
    if body.count(b"\n") != nv + nf:
        return None                        # blank lines, or counts unlike the header's
    split = _nth_newline(body, nv)
    if split is None:
        return None
    vals = _lines_with_sentinel(body[:split], np.float64)
    if vals is None or vals.shape != (nv, len(vprops)):
        return None
    columns = {}
    for j, (name, t, _) in enumerate(vprops):
        with np.errstate(all="ignore"):
            col = vals[:, j].astype(t)
        if t[0] in "iu" and not np.array_equal(col, vals[:, j]):
            return None                    # an int property out of range or not an integer
        columns[name] = col
    flat, counts = _ascii_faces(body[split:], nf, fprops[0][1])
    if flat is None:
        return None
    faces = triangulate(counts, flat)
    if faces is None:
        return None
    return _ply_result(columns, faces)


def _nth_newline(body: bytes, n: int) -> int | None:
    """Offset just past the n-th newline of body (0: 0)."""
    if n == 0:
        return 0
    nl = np.flatnonzero(np.frombuffer(body, dtype=np.uint8) == 10)
    return int(nl[n - 1]) + 1 if len(nl) >= n else None


def _lines_with_sentinel(text: bytes, dtype):
    """(lines, k) values of newline-ended lines of k numbers each, or None."""
    sentinel = _INT_SENTINEL if dtype is np.int64 else _FLOAT_SENTINEL
    lines = text.count(b"\n")
    mark = b" %d\n" % sentinel if dtype is np.int64 else b" %r\n" % sentinel
    try:
        values = np.fromstring(text.replace(b"\n", mark), dtype=dtype, sep=" ")
    except ValueError:
        return None
    if lines == 0 or len(values) % lines or int((values == sentinel).sum()) != lines:
        return None
    rows = values.reshape(lines, -1)
    return rows[:, :-1] if (rows[:, -1] == sentinel).all() else None


def _ascii_faces(text: bytes, nf: int, index_type: str):
    """(flat indices, corner counts) of ascii PLY face lines `count i0 i1 ...`, any counts."""
    sentinel = _INT_SENTINEL
    mark = b" %d\n" % sentinel
    try:
        values = np.fromstring(text.replace(b"\n", mark), dtype=np.int64, sep=" ")
    except ValueError:
        return None, None
    ends = np.flatnonzero(values == sentinel)
    if len(ends) != nf or nf == 0:
        return None, None
    starts = np.r_[0, ends[:-1] + 1]
    counts = values[starts]
    if not (counts == ends - starts - 1).all():
        return None, None
    keep = np.ones(len(values), dtype=bool)
    keep[starts] = False
    keep[ends] = False
    flat = values[keep]
    info = np.iinfo(index_type)
    if flat.size and (flat.min() < info.min or flat.max() > info.max):
        return None, None
    return flat, counts


# ---------------------------------------------------------------------------- STL

_STL_RECORD = np.dtype([("normal", "<f4", 3), ("vertices", "<f4", (3, 3)), ("attr", "<u2")])


def read_stl(source):
    data = Path(source).read_bytes() if isinstance(source, (str, Path)) else source
    if len(data) >= 84:
        n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
        if len(data) == 84 + 50 * n:
            if n == 0:
                return None
            rec = np.frombuffer(data, dtype=_STL_RECORD, count=n, offset=84)
            vertices = rec["vertices"].reshape(-1, 3).astype(np.float64)
            return vertices, np.arange(3 * n, dtype=np.int64).reshape(-1, 3), None, None
    return _stl_ascii(data)


_STL_FACET = (b"facet normal 0 0 0\nouter loop\nvertex 0 0 0\nvertex 0 0 0\nvertex 0 0 0\n"
              b"endloop\nendfacet\n")
_STL_STRIP = b"0123456789.+-eE \t\r\n"


def _stl_ascii(data: bytes):
    text = data.strip().lower()
    if not text.startswith(b"solid") or text.count(b"endsolid") != 1 or \
            text.count(b"solid") != 2:
        return None                        # not ascii, or several solids: trimesh
    first = text.find(b"\n")
    end = text.rfind(b"endsolid")
    if first < 0 or first > end:
        return None
    body = text[first + 1:end]
    n = body.count(b"endfacet")
    shape = _STL_FACET.translate(None, _STL_STRIP)
    if n == 0 or body.translate(None, _STL_STRIP) != shape * n:
        return None
    mark = b" %r " % _FLOAT_SENTINEL
    for word, by in ((b"facet normal", mark), (b"vertex", mark), (b"outer loop", b" "),
                     (b"endloop", b" "), (b"endfacet", b" ")):
        body = body.replace(word, by)
    try:
        values = np.fromstring(body, dtype=np.float64, sep=" ")
    except ValueError:
        return None
    if len(values) != 16 * n or int((values == _FLOAT_SENTINEL).sum()) != 4 * n:
        return None
    rows = values.reshape(n, 16)
    if not (rows[:, [0, 4, 8, 12]] == _FLOAT_SENTINEL).all():
        return None
    vertices = rows[:, [5, 6, 7, 9, 10, 11, 13, 14, 15]].reshape(-1, 3)
    return vertices, np.arange(3 * n, dtype=np.int64).reshape(-1, 3), None, None


# ---------------------------------------------------------------------------- OBJ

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
    the lines' first bytes (then, without '-', numpy reads the digits: _fast_ints)."""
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
    if _FAST and line_starts is not None and b"-" not in block:
        fast = _fast_ints(block, line_starts)
    if fast is not None:
        values, tokens = fast
        if fmt == "v":
            corners = tokens
        if not np.array_equal(tokens, corners * per) or corners.min() < 3:
            return None
        return fmt, corners, values.reshape(-1, per)
    mark = b" %d " % _INT_SENTINEL
    body = block[2:-1].replace(b"\nf ", mark) + mark
    if slashes:
        body = body.translate(_SLASH_TO_SPACE)
    try:
        values = np.fromstring(body, dtype=np.int64, sep=" ")
    except ValueError:
        return None
    del body
    ends = np.flatnonzero(values == _INT_SENTINEL)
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
             for block in _blocks_of(starts, len(data), int(a), int(b))]

    def parse(task):
        k, lo, hi, lines, first = task
        block = data[lo:hi]
        line_starts = starts[first:first + lines] - lo
        if k == _F:
            return _face_block(block, lines, line_starts)
        got = _fast_floats(block, line_starts, _PREFIX[k])
        if got is None:
            got = _parse_lines(block, _PREFIX[k], np.float64, _FLOAT_SENTINEL, lines)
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
        used = np.zeros(len(v), dtype=bool)
        used[fv.reshape(-1)] = True
        if used.all():
            return v, fv, None, None
        remap = np.cumsum(used) - 1
        return v[used], remap[fv], None, None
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
        used = np.zeros(len(v), dtype=bool)
        used[fv.reshape(-1)] = True
        picks = [p[used] for p in per_vertex]
        faces_out = fv if used.all() else (np.cumsum(used) - 1)[fv]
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
        used = uniq
    vertices = v[used]
    uvs = normals = None
    if fmt in ("vt", "vtn"):
        uvs = vt[picks[0]]
    if fmt in ("vn", "vtn"):
        normals = vn[picks[-1]]
    return vertices, faces_out, normals, uvs
