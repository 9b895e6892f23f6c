"""The ray stage in tiles (baker.rays.tiles): the maps do not depend on the tile size; an
interrupted bake keeps its finished tiles and the next run goes on from them to the very same
bytes; a checkpoint of other settings, a corrupt tile or a lock held elsewhere is one line."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from baker.pipeline import bake as bake_module
from baker.rays import checkpoint, tiles
from baker.pipeline.bake import BakeSettings, bake_mesh
from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.rays.visibility import RaySettings
from scenes.library import scene_path
from viewer.cli import main
from bake_runs import interrupt_after, small_tiles  # noqa: F401 (small_tiles: a fixture)

FILES = ("visibility.exr", "ao.png", "bent_normals.png", "mesh.glb")
RES, RAYS = 64, 16     # sphere-over-plane covers every texel of 64²: 4096 texels


def test_tile_size_rule():
    assert tiles.tile_texels(1) == tiles.TILE_TEXELS_MAX
    assert tiles.tile_texels(65536) == tiles.TILE_TEXELS_MIN
    for rays in (16, 64, 100, 1000):
        n = tiles.tile_texels(rays)
        assert n % tiles.TILE_TEXELS_MIN == 0 and n * rays <= tiles.TILE_RAYS


@pytest.mark.parametrize("rays", [RaySettings(rays=RAYS, seed=3, weighting="cosine"),
                                  RaySettings(rays=96, seed=1, adaptive=True, rule="error",
                                              v_error=0.05, b_error=10.0, batch=16)])
def test_maps_do_not_depend_on_the_tile_size(rays):
    settings = BakeSettings(resolution=RES, rays=rays)
    one = bake_mesh(scene_path("sphere-over-plane"), settings)            # a single tile
    assert one.meta["tiles"]["count"] == 1
    for size in (1024, 1000, 3072):
        other = bake_mesh(scene_path("sphere-over-plane"), settings, prepared=one.baked,
                          tile_texels=size)
        assert other.meta["tiles"]["count"] == -(-one.meta["texels"] // size) > 1
        assert np.array_equal(one.visibility, other.visibility)
        assert np.array_equal(one.bent, other.bent)
        assert np.array_equal(one.rays_per_texel, other.rays_per_texel)
    # negative control: another seed changes the maps
    moved = bake_mesh(scene_path("sphere-over-plane"),
                      BakeSettings(resolution=RES, rays=replace(rays, seed=rays.seed + 1)),
                      prepared=one.baked, tile_texels=1024)
    assert not np.array_equal(one.visibility, moved.visibility)


def _bake(out, *extra):
    return main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--quiet",
                 "--resolution", str(RES), "--rays", str(RAYS), *extra])


def test_an_interrupted_bake_resumes_to_the_same_bytes(tmp_path, monkeypatch, capsys, small_tiles):
    assert _bake(tmp_path / "whole.vm") == 0
    whole = read_bundle(tmp_path / "whole.vm")
    assert whole.meta["tiles"] == {"count": 4, "texels_per_tile": 1024, "traced": 4, "resumed": 0}
    out = tmp_path / "b.vm"
    traced = interrupt_after(monkeypatch, 2)
    assert _bake(out) == 130
    err = capsys.readouterr().err
    folder = checkpoint.checkpoint_folder(out)
    assert "kept 2 finished tiles" in err and str(folder) in err and not out.exists()
    assert sorted(p.name for p in folder.iterdir()) == ["key.json", "tile-000000.npz", "tile-000001.npz"]
    traced.clear()
    assert _bake(out) == 0
    assert traced == [2, 3]                       # only the tiles left
    b = read_bundle(out)
    assert b.meta["tiles"]["resumed"] == 2 and b.meta["tiles"]["traced"] == 2
    for f in FILES:
        assert sha256_file(out / f) == sha256_file(whole.path / f), f
    assert not folder.exists()                    # a finished bake removes its checkpoint


def _loud_bake(out, *extra):
    """A bake without --quiet (its lines are read from capsys)."""
    return main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--resolution",
                 str(RES), "--rays", str(RAYS), *extra])


def test_a_corrupt_tile_is_traced_again(tmp_path, monkeypatch, capsys, small_tiles):
    out = tmp_path / "b.vm"
    traced = interrupt_after(monkeypatch, 3)
    assert _bake(out, "--seed", "9") == 130
    (checkpoint.checkpoint_folder(out) / "tile-000001.npz").write_bytes(b"PK\x03\x04 cut short")
    capsys.readouterr()
    traced.clear()
    assert _loud_bake(out, "--seed", "9") == 0
    lines = capsys.readouterr().out.splitlines()
    assert sum("corrupt tile" in line for line in lines) == 1
    assert sum("resuming from 2 of 4" in line for line in lines) == 1
    assert sorted(traced) == [1, 3]
    assert _bake(tmp_path / "ref.vm", "--seed", "9") == 0
    for f in FILES:
        assert sha256_file(out / f) == sha256_file(tmp_path / "ref.vm" / f), f


def test_a_checkpoint_of_other_settings_is_ignored(tmp_path, monkeypatch, capsys, small_tiles):
    out = tmp_path / "b.vm"
    traced = interrupt_after(monkeypatch, 2)
    assert _bake(out, "--seed", "9") == 130
    capsys.readouterr()
    traced.clear()
    assert _loud_bake(out, "--seed", "10") == 0
    lines = capsys.readouterr().out.splitlines()
    assert sum("other settings" in line for line in lines) == 1
    assert sorted(traced) == [0, 1, 2, 3] and read_bundle(out).meta["tiles"]["resumed"] == 0
    assert not checkpoint.checkpoint_folder(out).exists()


def test_no_resume_discards_the_kept_tiles(tmp_path, monkeypatch, capsys, small_tiles):
    out = tmp_path / "b.vm"
    traced = interrupt_after(monkeypatch, 2)
    assert _bake(out) == 130
    traced.clear()
    assert _bake(out, "--no-resume") == 0
    assert sorted(traced) == [0, 1, 2, 3] and read_bundle(out).meta["tiles"]["resumed"] == 0


def test_a_checkpoint_held_by_another_bake_is_left_alone(tmp_path, capsys, small_tiles):
    import fcntl
    import os

    out = tmp_path / "b.vm"
    folder = checkpoint.checkpoint_folder(out)
    folder.mkdir()
    (folder / "key.json").write_text('{"key": "another bake"}\n')
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        code = main(["bake", str(scene_path("sphere-over-plane")), "-o", str(out), "--resolution",
                     str(RES), "--rays", str(RAYS)])
        lines = capsys.readouterr().out.splitlines()
        assert code == 0 and sum("another bake of this output" in line for line in lines) == 1
        assert (folder / "key.json").read_text() == '{"key": "another bake"}\n'   # untouched
    finally:
        os.close(fd)


@pytest.mark.parametrize("case", ["one tile", "few rays"])
def test_a_short_bake_keeps_no_checkpoint(tmp_path, monkeypatch, case):
    def no_save(self, i, result):
        raise AssertionError(f"a bake of {case} wrote a checkpoint")

    monkeypatch.setattr(checkpoint.Checkpoint, "save", no_save)
    if case == "few rays":             # four tiles, 4096 × 16 rays < CHECKPOINT_RAYS
        monkeypatch.setattr(tiles, "tile_texels", lambda rays: 1024)
    else:
        monkeypatch.setattr(tiles, "CHECKPOINT_RAYS", 0)
    assert _bake(tmp_path / "b.vm") == 0
    assert read_bundle(tmp_path / "b.vm").meta["tiles"]["count"] == (4 if case == "few rays" else 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.vm"]
    assert bake_module.tiles is tiles


def test_an_interrupt_in_the_ray_stage_leaves_the_previous_bundle(tmp_path, monkeypatch):
    out = tmp_path / "b.vm"
    assert _bake(out) == 0
    before = {f: sha256_file(out / f) for f in FILES}

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tiles, "visibility_at_points", interrupt)
    assert _bake(out, "--seed", "8") == 130
    assert {f: sha256_file(out / f) for f in FILES} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.vm"]   # one tile: no checkpoint
