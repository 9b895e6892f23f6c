"""PLY, ascii and binary (either endian), read by numpy for the common shapes (meshes.readers).

A `vertex` element of scalar properties (x y z required; nx ny nz; texture_u texture_v, u v or
s t, looked for in that order) and a `face` element whose one list is `vertex_indices` /
`vertex_index` (plus scalar properties in binary).  Polygons are triangulated in trimesh's order
(meshes.polygons).  Binary faces must all have the first face's corner count (trimesh reads them
so too).  Ascii values are rounded to the declared type, as trimesh does.  With UVs, trimesh
keeps only the vertices faces use: so does this reader; trimesh then also drops the file's
normals when a vertex was unused (their count no longer matches): this reader keeps them; and
trimesh gives UVs within ~1e-8 of each other one of their values (its unique_rows rounds): this
reader keeps every UV as the file has it.  No count from a header is used to allocate before it
has been checked against the file's size; a binary file whose header does not match its size
raises ValueError.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from .ascii_numbers import INT_SENTINEL, lines_with_sentinel, nth_newline
from .polygons import triangulate
from .weld import drop_unused


_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "i2", "ushort": "u2", "int": "i4",
              "uint": "u4", "float": "f4", "double": "f8", "int8": "i1", "uint8": "u1",
              "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4", "int64": "i8",
              "uint64": "u8", "float16": "f2", "float32": "f4", "float64": "f8"}
_UV_NAMES = (("texture_u", "texture_v"), ("u", "v"), ("s", "t"))


def _ply_header(data: bytes):
    if not data.startswith(b"ply"):
        return None
    end = data.find(b"\nend_header") + 1      # on a line of its own, as trimesh reads it
    if end <= 0:
        return None
    nl = data.find(b"\n", end)
    if nl < 0 or data[end + 10:nl].strip():
        return None
    try:                              # as trimesh reads it: a header that is not UTF-8 is not read
        lines = data[:end].decode("utf-8").splitlines()
    except UnicodeDecodeError:
        return None
    if not lines or lines[0].strip() != "ply":
        return None
    fmt, elements = None, []
    for raw in lines[1:]:
        words = raw.split()
        if not words:                 # a blank header line: trimesh cannot read it, so neither do we
            return None
        if words[0] in ("comment", "obj_info"):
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
        return drop_unused(vertices, faces, normals, uvs)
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
    split = nth_newline(body, nv)
    if split is None:
        return None
    vals = lines_with_sentinel(body[:split], np.float64)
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




def _ascii_faces(text: bytes, nf: int, index_type: str):
    """(flat indices, corner counts) of ascii PLY face lines `count i0 i1 ...`, any counts."""
    sentinel = INT_SENTINEL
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
