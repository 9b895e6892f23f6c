"""Property-based tests of the stores vismap reads back from disk: a bundle's visibility.exr,
a checkpoint's tiles and key, an atlas-cache entry.  Each generated file is either read as a
valid value of its kind (the invariants below hold) or refused (a UserError, one line) or
treated as absent (a tile traced again, a cache miss); never another exception, within the
time and memory bounds of tests/fuzzing.py."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, strategies as st  # noqa: E402

from baker.bundle.read import read_bundle  # noqa: E402
from baker.bundle.spec import VISIBILITY_CHANNELS  # noqa: E402
from baker.common.images import write_exr  # noqa: E402
from baker.rays.checkpoint import Checkpoint  # noqa: E402
from baker.uvs import atlas_cache  # noqa: E402
from fuzzing import FUZZ, bounded  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")

VALUES = st.sampled_from([0.0, 0.5, 1.0, -1.0, 2.0, 1e30, -1e30, 1e-45, np.nan, np.inf, -np.inf])


@st.composite
def float_array(draw, shape):
    """An array of `shape`: mostly plausible values, some hostile ones in places."""
    base = draw(st.sampled_from([0.0, 0.5, 1.0]))
    a = np.full(shape, base, np.float32)
    flat = a.reshape(-1)
    for _ in range(draw(st.integers(0, 3))):
        if flat.size:
            flat[draw(st.integers(0, flat.size - 1))] = draw(VALUES)
    if draw(st.booleans()):
        flat[:] = draw(VALUES)
    return a


# --- a bundle's visibility.exr ---------------------------------------------------------------

@st.composite
def visibility_exr(draw):
    """(channel names, (h, w, c) float32): the bundle's channels, some dropped, renamed,
    repeated or added, at its size or another."""
    names = list(VISIBILITY_CHANNELS)
    how = draw(st.sampled_from(["values", "values", "drop", "rename", "extra", "size", "one"]))
    size = (16, 16)
    if how == "drop":
        del names[draw(st.integers(0, len(names) - 1))]
    elif how == "rename":
        names[draw(st.integers(0, len(names) - 1))] = draw(st.sampled_from(["A", "bent.x", "Z", "R"]))
    elif how == "extra":
        names.append(draw(st.sampled_from(["projection", "A", "sh_0"])))
    elif how == "size":
        size = draw(st.sampled_from([(8, 8), (16, 8), (1, 1), (32, 32)]))
    elif how == "one":
        names = ["Y"]
    if how == "values":              # a plausible map (V alike in R, G, B; unit B), hostile spots
        v = draw(float_array(size))
        pixels = np.concatenate([np.repeat(v[..., None], 3, -1), draw(float_array((*size, 3))),
                                 np.full((*size, 1), draw(st.sampled_from([1.0, 1.0, 0.0, 0.5])),
                                         np.float32)], axis=-1)
        if draw(st.booleans()):
            pixels[..., 3:6] = (0.0, 0.0, 1.0)
        if draw(st.booleans()):      # a map a bake could have written, but for a spot or two
            pixels[..., :3] = np.clip(np.nan_to_num(pixels[..., :3]), 0, 1)
            pixels[..., 6] = 1.0
        pixels = pixels[..., [0, 1, 2, 6, 3, 4, 5]] if names[3] == "coverage" else pixels
    else:
        pixels = draw(float_array((*size, len(names))))
    return names, pixels


def exr_attributes(path: Path) -> dict:
    """The vismap:* header attributes of an EXR (what the bundle reader checks)."""
    import OpenImageIO as oiio

    image = oiio.ImageInput.open(str(path))
    try:
        return {a.name: a.value for a in image.spec().extra_attribs if a.name.startswith("vismap:")}
    finally:
        image.close()


def test_visibility_exr_reader(plane_bake):
    bundle = plane_bake["bundle"]
    header = exr_attributes(bundle / "visibility.exr")
    seen = set()

    @FUZZ
    @given(case=visibility_exr())
    def run(case):
        names, pixels = case
        folder = Path(tempfile.mkdtemp(prefix="vismap-fuzz-"))
        copy = folder / "b.vm"
        shutil.copytree(bundle, copy)
        try:
            write_exr(copy / "visibility.exr", pixels, channels=names, attributes=header)
            kind, read = bounded(read_bundle, copy)
            seen.add(kind)
            if kind == "ok":
                r = read.visibility.shape[0]
                assert read.visibility.shape == (r, r) and read.bent.shape == (r, r, 3)
                assert np.isfinite(read.visibility).all() and np.isfinite(read.bent).all()
                assert read.visibility.min() >= 0 and read.visibility.max() <= 1
                norms = np.linalg.norm(read.bent[read.coverage], axis=-1)
                assert np.allclose(norms, 1, atol=1e-3)
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    run()
    assert seen == {"ok", "user"}        # the cases reach both outcomes


# --- a checkpoint's tiles and key ------------------------------------------------------------

TILE, TILES, RAYS = 8, 2, 16
KEY = "k" * 64


def _job():
    """What Checkpoint.load asks of a tile job: its key, its tile layout and its ray count."""
    count = TILE * TILES
    return SimpleNamespace(key=KEY, tiles=TILES, tile_size=TILE, count=count,
                           span=lambda i: slice(i * TILE, min((i + 1) * TILE, count)),
                           tile_len=lambda i: TILE, settings=SimpleNamespace(rays=RAYS))


@st.composite
def tile_file(draw):
    """The fields of a tile .npz: a true tile of this key with some field made hostile."""
    fields = {"key": np.str_(KEY), "tile": np.int64(draw(st.integers(0, TILES - 1))),
              "visibility": np.clip(draw(float_array((TILE,))), -2, 2).astype(np.float32),
              "bent": draw(float_array((TILE, 3))),
              "rays": np.full(TILE, draw(st.sampled_from([1, RAYS, 0, RAYS + 1, -3])), np.int32)}
    how = draw(st.sampled_from(["as is", "as is", "key", "tile", "shape", "dtype", "drop", "junk"]))
    if how == "key":
        fields["key"] = np.str_(draw(st.sampled_from(["", "x" * 64, KEY + "x"])))
    elif how == "tile":
        fields["tile"] = np.int64(draw(st.sampled_from([-1, TILES, 10 ** 12])))
    elif how == "shape":
        name = draw(st.sampled_from(["visibility", "bent", "rays"]))
        fields[name] = fields[name][: TILE // 2]
    elif how == "dtype":
        name = draw(st.sampled_from(["visibility", "bent", "rays"]))
        fields[name] = fields[name].astype(draw(st.sampled_from([np.float64, np.int8, np.complex64])))
    elif how == "drop":
        del fields[draw(st.sampled_from(sorted(fields)))]
    else:
        fields["extra"] = np.zeros(3)
    return fields


def test_checkpoint_reader(tmp_path):
    kept = []

    @FUZZ
    @given(tiles=st.lists(tile_file(), min_size=1, max_size=3), key=st.sampled_from(["good", "junk"]))
    def run(tiles, key):
        folder = Path(tempfile.mkdtemp(prefix="vismap-fuzz-", dir=tmp_path)) / ".b.vm.partial"
        folder.mkdir()
        (folder / "key.json").write_text(json.dumps({"key": KEY}) if key == "good" else "[{]")
        for n, fields in enumerate(tiles):
            np.savez(folder / f"tile-{n:06d}.npz", **fields)
        vis, bent = np.zeros(TILE * TILES, np.float32), np.zeros((TILE * TILES, 3), np.float32)
        rays = np.zeros(TILE * TILES, np.int32)
        lines = []
        checkpoint = Checkpoint(folder, report=lines.append)
        try:
            assert checkpoint.open()
            kind, done = bounded(checkpoint.load, _job(), vis, bent, rays)
            assert kind == "ok" and all(len(line.splitlines()) == 1 for line in lines), lines
            for i in done:        # every tile read back is one a bake could have written
                s = slice(i * TILE, (i + 1) * TILE)
                assert np.isfinite(vis[s]).all() and vis[s].min() >= 0 and vis[s].max() <= 1
                assert np.isfinite(bent[s]).all() and rays[s].min() >= 1 and rays[s].max() <= RAYS
            assert key == "good" or not done
            kept.append(len(done))
        finally:
            checkpoint.close()
            shutil.rmtree(folder.parent, ignore_errors=True)
    run()
    assert 0 in kept and max(kept) > 0   # some tiles read back, some traced again


# --- an atlas-cache entry --------------------------------------------------------------------

VERTICES, FACES = 4, 2
QUAD = {"vmapping": np.arange(4, dtype=np.uint32), "indices": np.array([[0, 1, 2], [0, 2, 3]], np.uint32),
        "uv": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32),
        "size": np.array([64, 64, 1, 1], np.uint32)}


@st.composite
def cache_entry(draw):
    """The fields of an entry for a two-triangle quad, one of them made hostile."""
    fields = {k: v.copy() for k, v in QUAD.items()}
    fields["format_version"] = np.int64(atlas_cache.FORMAT_VERSION)
    name = draw(st.sampled_from(sorted(QUAD) + ["format_version", "none"]))
    how = draw(st.sampled_from(["values", "shape", "dtype", "drop"]))
    if name == "none":
        return fields
    if how == "drop":
        del fields[name]
    elif how == "shape":
        fields[name] = np.resize(fields[name], draw(st.sampled_from([(0,), (1,), (9, 3), (2, 2, 2)])))
    elif how == "dtype":
        fields[name] = fields[name].astype(draw(st.sampled_from([np.float64, np.int8, np.bool_])))
    else:
        a = np.array(fields[name], dtype=np.float64 if fields[name].dtype.kind == "f" else np.int64)
        flat = a.reshape(-1)
        flat[draw(st.integers(0, flat.size - 1))] = draw(st.sampled_from(
            [-1, 5, 2 ** 40, 0.5, 1e30, np.nan] if a.dtype.kind == "f" else [-1, 5, 2 ** 40, 0]))
        fields[name] = a.astype(fields[name].dtype) if a.dtype.kind != "f" or np.isfinite(a).all() else a
    return fields


def test_atlas_cache_entry_reader(tmp_path, monkeypatch):
    monkeypatch.setenv("VISMAP_CACHE", str(tmp_path / "cache" / "scenes"))
    root = atlas_cache.cache_root()
    root.mkdir(parents=True, exist_ok=True)
    used = []

    @FUZZ
    @given(fields=cache_entry())
    def run(fields):
        key = "e" * 64
        np.savez(atlas_cache.entry_path(key), key=np.str_(key), **fields)
        kind, out = bounded(atlas_cache.load, key, VERTICES, FACES)
        assert kind == "ok"
        used.append(out is not None)
        if out is not None:       # used: an atlas xatlas could have made for the quad
            assert atlas_cache.valid(out, VERTICES, FACES)
            uv, idx = np.asarray(out["uv"]), np.asarray(out["indices"])
            assert np.isfinite(uv).all() and uv.min() >= 0 and uv.max() <= 1
            assert idx.shape == (FACES, 3) and idx.max() < len(uv)
            assert np.asarray(out["vmapping"]).max() < VERTICES
    run()
    assert True in used and False in used   # the true entry is used, the hostile ones missed
