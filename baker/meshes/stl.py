"""STL, binary (the size matches the count) and ascii with one solid: a triangle soup, three
vertices per face, as trimesh gives it (binary float32 values, ascii parsed in float64)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .ascii_numbers import FLOAT_SENTINEL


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
    mark = b" %r " % FLOAT_SENTINEL
    for word, by in ((b"facet normal", mark), (b"vertex", mark), (b"outer loop", b" "),
                     (b"endloop", b" "), (b"endfacet", b" ")):
        body = body.replace(word, by)
    try:
        values = np.fromstring(body, dtype=np.float64, sep=" ")
    except ValueError:
        return None
    if len(values) != 16 * n or int((values == FLOAT_SENTINEL).sum()) != 4 * n:
        return None
    rows = values.reshape(n, 16)
    if not (rows[:, [0, 4, 8, 12]] == FLOAT_SENTINEL).all():
        return None
    vertices = rows[:, [5, 6, 7, 9, 10, 11, 13, 14, 15]].reshape(-1, 3)
    return vertices, np.arange(3 * n, dtype=np.int64).reshape(-1, 3), None, None
