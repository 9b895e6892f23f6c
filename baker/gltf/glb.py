"""The binary side of writing a glTF: one BIN buffer built of aligned views and accessors
(`Binary`), the GLB container (`glb_bytes`), and the face corners made output vertices
(`unique_corners`: one vertex per distinct corner key, in the order of first appearance;
`in_source_order`: in the source's vertex order instead, where no source vertex is split)."""

from __future__ import annotations

import json
import struct

import numpy as np

from .source import DTYPES

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_SHORT, UNSIGNED_INT = 5126, 5123, 5125


class Binary:
    """The GLB's one buffer being built: bufferViews and accessors appended in order."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None, stride: int | None = None, base=None) -> int:
        self.data += b"\0" * (-len(self.data) % 4)
        view = dict(base or {})
        view.update(buffer=0, byteOffset=len(self.data), byteLength=len(data))
        view.pop("byteStride", None)
        if stride:
            view["byteStride"] = stride
        if target:
            view["target"] = target
        self.data += data
        self.views.append(view)
        return len(self.views) - 1

    def accessor(self, values: np.ndarray, component_type: int, kind: str, normalized=False,
                 target: int | None = ARRAY_BUFFER, bounds=False) -> int:
        """A new tightly packed accessor (vertex elements padded to 4 bytes, as glTF requires)."""
        values = np.ascontiguousarray(values, dtype=DTYPES[component_type])
        count = len(values)
        values = values.reshape(count, -1)
        elem = values.dtype.itemsize * values.shape[1]
        stride = None
        data = values.tobytes()
        if target == ARRAY_BUFFER and elem % 4:
            stride = elem + (-elem % 4)
            padded = np.zeros((count, stride), np.uint8)
            padded[:, :elem] = values.view(np.uint8).reshape(count, elem)
            data = padded.tobytes()
        acc = {"bufferView": self.view(data, target, stride), "componentType": component_type,
               "count": count, "type": kind}
        if normalized:
            acc["normalized"] = True
        if bounds and count:
            acc["min"] = values.min(axis=0).tolist()
            acc["max"] = values.max(axis=0).tolist()
        self.accessors.append(acc)
        return len(self.accessors) - 1


def glb_bytes(doc: dict, binary: bytes) -> bytes:
    text = json.dumps(doc, separators=(",", ":"), allow_nan=False).encode("utf-8")
    text += b" " * (-len(text) % 4)
    binary = bytes(binary) + b"\0" * (-len(binary) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if binary:
        chunks += struct.pack("<I4s", len(binary), b"BIN\x00") + binary
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def unique_corners(keys: list[np.ndarray], extra: list[np.ndarray] = ()
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(first corner of each distinct row in order of first appearance, row id per corner) of
    the rows (keys..., extra...): common.rows.unique_rows' answer.

    keys are non-negative integer columns (vertex ids).  Usually every corner of a key row
    agrees in the extra columns (one tangent per vertex): then the rows are the key rows, found
    from one packed integer by np.minimum.at, not by hashing every column (0.1 s, not 0.8 s, at
    1 M triangles)."""
    from ..common.rows import unique_rows

    key = _packed(keys)
    if key is not None:
        first, inverse = _first_appearance(key)
        if all(np.array_equal(c, c[first][inverse]) for c in extra):
            return first, inverse
    return unique_rows(*keys, *extra)


def in_source_order(first: np.ndarray, inverse: np.ndarray, source: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
    """unique_corners' (first, inverse) renumbered so that the output vertices follow their
    source vertices' order, when no source vertex is split: `source` (per corner) gives each
    corner's source vertex, and every output vertex has a source vertex of its own.  Where some
    source vertex becomes several output vertices, (first, inverse) as they are (first-use
    order).  With every source vertex used, the output is then the source's vertex order."""
    first, inverse = np.asarray(first, np.int64), np.asarray(inverse, np.int64)
    s = np.asarray(source, np.int64)[first]
    order = np.argsort(s, kind="stable")
    if len(s) > 1 and (np.diff(s[order]) == 0).any():
        return first, inverse                  # a split: first-use order, as before
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    return first[order], rank[inverse]


def _packed(keys: list[np.ndarray]) -> np.ndarray | None:
    """One int64 per row equal exactly where all key columns are, or None if it cannot fit."""
    key, span = np.zeros(len(keys[0]), np.int64), 1
    for c in keys:
        c = np.asarray(c, np.int64)
        top = int(c.max()) + 1 if len(c) else 1
        if len(c) and c.min() < 0 or span * top >= 2 ** 62:
            return None
        key = key * top + c
        span *= top
    return key


def _first_appearance(key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """unique_rows for one non-negative integer column."""
    n = len(key)
    if n == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if key.max() >= 4 * n:                      # sparse values: renumber them first
        key = np.unique(key, return_inverse=True)[1].reshape(-1)
    first_of = np.full(int(key.max()) + 1, n, np.int64)
    np.minimum.at(first_of, key, np.arange(n))
    first = np.sort(first_of[first_of < n])
    rank = np.empty(len(first_of), np.int64)
    rank[key[first]] = np.arange(len(first))
    return first, rank[key]


def tangent_columns(tangents: np.ndarray) -> list[np.ndarray]:
    """Corner tangents (k, 4) as integer columns that split vertices where corners disagree."""
    q = np.round(np.nan_to_num(tangents) * 1e6).astype(np.int64)
    return [q[:, j] for j in range(4)]


def local_tangents(tangents: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """World tangents (k, 4) into a node's space: xyz by M⁻¹ (unit), w flipped by a mirror."""
    linear = matrix[:3, :3]
    xyz = tangents[:, :3] @ np.linalg.inv(linear).T
    xyz /= np.maximum(np.linalg.norm(xyz, axis=1, keepdims=True), 1e-30)
    w = np.where(tangents[:, 3] < 0, -1.0, 1.0) * np.sign(np.linalg.det(linear) or 1.0)
    return np.column_stack([xyz, w])


def index_accessor(binary: Binary, faces: np.ndarray, vertex_count: int) -> int:
    kind = UNSIGNED_SHORT if vertex_count < 65535 else UNSIGNED_INT
    return binary.accessor(faces.reshape(-1), kind, "SCALAR", target=ELEMENT_ARRAY_BUFFER)
