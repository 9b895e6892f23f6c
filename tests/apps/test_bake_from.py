"""`vismap bake LOW --from HIGH` on the command line: its bundle read back (the projection
channel, normal.png), bad input as one line and exit 2, resume (the checkpoint key holds HIGH and
the projection), the estimate counting HIGH's triangles."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.pipeline import costs
from baker.pipeline.bake import BakeSettings
from baker.rays.visibility import RaySettings
from baker.rays import checkpoint
from surfaces import bump_plane, flat_plane
from viewer.cli import main
from bake_runs import interrupt_after, local_cluster, small_tiles  # noqa: F401 (small_tiles: a fixture)

RES, RAYS = 64, 16
FILES = ("visibility.exr", "ao.png", "bent_normals.png", "normal.png", "mesh.glb")


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pair")
    return {"low": flat_plane(tmp / "low.obj", 0.3), "high": bump_plane(tmp / "high.obj"),
            "other": bump_plane(tmp / "other.obj", cells=30)}


def bake(pair, out, *extra, high="high", quiet=True):
    argv = ["bake", str(pair["low"]), "--from", str(pair[high]), "-o", str(out), "--resolution",
            str(RES), "--rays", str(RAYS), "--ray-distance", "0.1", "--ray-distance-unit", "mesh",
            *(["--quiet"] if quiet else []), *map(str, extra)]
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_bundle_reads_back_with_its_projection(pair, tmp_path, capsys):
    assert bake(pair, tmp_path / "a.vm", quiet=False) == 0
    out = capsys.readouterr().out
    line = [s for s in out.splitlines() if s.startswith("projection onto high")]
    b = read_bundle(tmp_path / "a.vm")
    projected = b.meta["projection"]["projected"]
    assert len(line) == 1 and f"{b.meta['projection']['kept_low']:,} (" in line[0]
    assert b.projection is not None and int(b.projection[b.coverage].sum()) == projected
    assert 0 < projected < b.meta["texels"]            # 0.1 below LOW reaches the bump's top only
    assert not b.projection[~b.coverage].any()
    assert (tmp_path / "a.vm" / "normal.png").is_file()
    assert b.meta["projection"]["high"] == {"path": "high.obj", "sha256": sha256_file(pair["high"])}
    assert b.meta["settings"]["ray_distance"] == "0.1"


def test_a_plain_bundle_has_no_projection(pair, tmp_path):
    assert main(["bake", str(pair["low"]), "-o", str(tmp_path / "p.vm"), "--resolution", "16",
                 "--rays", "4", "--quiet"]) == 0
    b = read_bundle(tmp_path / "p.vm")
    assert b.projection is None and "projection" not in b.meta
    assert "ray_distance" not in b.meta["settings"]
    assert not (tmp_path / "p.vm" / "normal.png").exists()


@pytest.mark.parametrize("extra, words", [
    (["--ray-distance", "x"], "--ray-distance 'x'"),
    (["--ray-distance", "0,0"], "not both 0"),
    (["--ray-distance-unit", "feet"], "invalid choice: 'feet'"),
    (["--cage", "nowhere.obj"], "nowhere.obj"),
])
def test_bad_input_is_one_line(pair, tmp_path, capsys, extra, words):
    assert bake(pair, tmp_path / "x.vm", *extra) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0] and "Traceback" not in err[0], err
    assert not (tmp_path / "x.vm").exists()


def test_missing_high_and_cage_without_from(pair, tmp_path, capsys):
    code = main(["bake", str(pair["low"]), "--from", str(tmp_path / "none.obj"), "-o",
                 str(tmp_path / "x.vm"), "--resolution", "16", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "none.obj" in err[0], err
    code = main(["bake", str(pair["low"]), "--cage", str(pair["low"]), "-o", str(tmp_path / "x.vm"),
                 "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--cage needs --from" in err[0], err


def test_interrupted_from_bake_resumes_to_the_same_bytes(pair, tmp_path, monkeypatch, capsys,
                                                         small_tiles):
    """A longer distance (everything projected: several HIGH tiles); the resumed bake traces only
    the tiles left and writes the whole bake's bytes."""
    args = ("--ray-distance", "0.35")
    assert bake(pair, tmp_path / "whole.vm", *args) == 0
    whole = read_bundle(tmp_path / "whole.vm")
    assert whole.meta["tiles"]["count"] >= 3
    out = tmp_path / "b.vm"
    traced = interrupt_after(monkeypatch, 2)
    assert bake(pair, out, *args) == 130
    assert "kept 2 finished tiles" in capsys.readouterr().err
    traced.clear()
    assert bake(pair, out, *args) == 0
    b = read_bundle(out)
    assert b.meta["tiles"]["resumed"] == 2 and traced == list(range(2, whole.meta["tiles"]["count"]))
    for f in FILES:
        assert sha256_file(out / f) == sha256_file(whole.path / f), f
    assert not checkpoint.checkpoint_folder(out).exists()


@pytest.mark.parametrize("change", [("--high", "other"), ("--ray-distance", "0.3")])
def test_checkpoint_of_another_high_or_distance_is_not_used(pair, tmp_path, monkeypatch, capsys,
                                                            small_tiles, change):
    out = tmp_path / "b.vm"
    interrupt_after(monkeypatch, 2)
    assert bake(pair, out, "--ray-distance", "0.35") == 130
    capsys.readouterr()
    if change[0] == "--high":
        assert bake(pair, out, "--ray-distance", "0.35", high="other", quiet=False) == 0
    else:
        assert bake(pair, out, *change, quiet=False) == 0
    captured = capsys.readouterr()
    assert "from a bake of other settings or another mesh" in captured.out + captured.err
    assert read_bundle(out).meta["tiles"]["resumed"] == 0


def test_estimate_counts_high(pair, tmp_path, capsys, monkeypatch):
    """The exact estimate counts LOW's and HIGH's triangles, and the memory refusal does too."""
    monkeypatch.delenv(costs.MEMORY_ENV, raising=False)
    assert bake(pair, tmp_path / "a.vm", quiet=False) == 0
    line = [s for s in capsys.readouterr().out.splitlines() if s.startswith("estimate:")]
    low, high = 32, 2 * 36 * 36
    assert len(line) == 1 and line[0].startswith(f"estimate: {low + high:,} triangles"), line
    # room for LOW alone but not for HIGH's triangles too: refused, one line
    settings = BakeSettings(resolution=RES, rays=RaySettings(rays=1))
    room = costs.estimate_bake(low, settings, texels=RES * RES).peak_bytes + costs.HIGH_FIXED_BYTES // 2
    monkeypatch.setenv(costs.MEMORY_ENV, str(room))
    assert main(["bake", str(pair["low"]), "-o", str(tmp_path / "alone.vm"), "--resolution",
                 str(RES), "--rays", "1", "--quiet"]) == 0
    capsys.readouterr()
    assert bake(pair, tmp_path / "b.vm") == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "of memory" in err[0] and costs.MEMORY_ENV in err[0], err


def test_normal_map_neutral_where_missed(pair, tmp_path):
    """Where the ray found no HIGH, normal.png holds LOW's own normal: (0, 0, 1), encoded
    (0.5, 0.5, 1.0); where projected onto the bump's slope, a tilted normal."""
    from baker.common.images import read_image

    assert bake(pair, tmp_path / "a.vm") == 0
    b = read_bundle(tmp_path / "a.vm")
    pixels, _ = read_image(tmp_path / "a.vm" / "normal.png")
    kept = b.coverage & ~b.projection
    assert kept.any() and np.abs(pixels[kept] - [0.5, 0.5, 1.0]).max() <= 1 / 65535
    assert np.abs(pixels[b.projection][:, :2] - 0.5).max() > 0.05
    assert json.loads((tmp_path / "a.vm" / "bake.json").read_text())["normal_convention"] == "opengl"


def test_bake_many_pairs(pair, tmp_path, capsys):
    """bake-many: `LOW:HIGH` and --pair-by-stem (X_low.* with X_high.*) bake as `bake --from`
    does, byte for byte; a _high without its _low is one line, exit 2."""
    import shutil

    folder = tmp_path / "assets"
    folder.mkdir()
    shutil.copy(pair["low"], folder / "rock_low.obj")
    shutil.copy(pair["high"], folder / "rock_high.obj")
    shutil.copy(pair["low"], folder / "plain.obj")
    assert bake(pair, tmp_path / "one.vm") == 0
    flags = ["--resolution", str(RES), "--rays", str(RAYS), "--ray-distance", "0.1",
             "--ray-distance-unit", "mesh", "--quiet"]
    assert main(["bake-many", str(folder / "*.obj"), "--pair-by-stem", "-o", str(tmp_path / "many"),
                 *flags]) == 0
    assert sorted(p.name for p in (tmp_path / "many").iterdir()) == ["plain.vm", "rock_low.vm"]
    rock = read_bundle(tmp_path / "many" / "rock_low.vm")
    assert rock.meta["projection"]["high"]["path"] == "rock_high.obj"
    assert "projection" not in read_bundle(tmp_path / "many" / "plain.vm").meta
    for f in ("visibility.exr", "normal.png"):
        assert sha256_file(rock.path / f) == sha256_file(tmp_path / "one.vm" / f), f
    assert main(["bake-many", f"{pair['low']}:{pair['high']}", "-o", str(tmp_path / "colon"),
                 *flags]) == 0
    assert sha256_file(tmp_path / "colon" / "low.vm" / "visibility.exr") == \
        sha256_file(tmp_path / "one.vm" / "visibility.exr")
    (folder / "rock_low.obj").unlink()
    capsys.readouterr()
    assert main(["bake-many", str(folder / "*.obj"), "--pair-by-stem", "-o", str(tmp_path / "bad"),
                 *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rock_high.obj: a _high mesh without its _low" in err[0], err


@pytest.mark.slow
def test_from_bake_on_a_cluster_gives_the_local_bytes(pair, tmp_path):
    """`--scheduler`: HIGH's tiles and LOW's own (the misses) traced by two worker processes,
    the local bake's bytes."""
    with local_cluster(2) as (client, address):
        assert bake(pair, tmp_path / "local.vm") == 0
        assert bake(pair, tmp_path / "cluster.vm", "--scheduler", address) == 0
    local, remote = read_bundle(tmp_path / "local.vm"), read_bundle(tmp_path / "cluster.vm")
    assert 0 < local.meta["projection"]["kept_low"] < local.meta["texels"]
    assert remote.meta["runner"]["runner"] != "local"
    for f in ("ao.png", "bent_normals.png", "normal.png", "mesh.glb"):
        assert sha256_file(local.path / f) == sha256_file(remote.path / f), f
    assert np.array_equal(local.visibility, remote.visibility)
    assert np.array_equal(local.projection, remote.projection)


def test_misses_keep_low_own_bake_with_its_normal_map(tmp_path):
    """LOW with a normalTexture (a constant 40° tilt) and a HIGH out of reach: every texel keeps
    LOW's own bake, the mapped hemisphere included, byte for byte in visibility.exr's V and B."""
    from surfaces import normal_mapped_plane_gltf

    n = np.array([np.sin(np.radians(40.0)), 0.0, np.cos(np.radians(40.0))])
    rgb = np.round((n + 1) / 2 * 255).astype(np.uint8)
    low = normal_mapped_plane_gltf(tmp_path / "plane.gltf", np.tile(rgb, (4, 4, 1)))
    far = flat_plane(tmp_path / "far.obj", 5.0)
    flags = ["--resolution", "32", "--rays", "64", "--uv", "keep", "--quiet"]
    assert main(["bake", str(low), "-o", str(tmp_path / "own.vm"), *flags]) == 0
    assert main(["bake", str(low), "-o", str(tmp_path / "plain.vm"), "--ignore-normal-map", *flags]) == 0
    assert main(["bake", str(low), "--from", str(far), "-o", str(tmp_path / "from.vm"), *flags]) == 0
    own, plain, got = (read_bundle(tmp_path / f"{n}.vm") for n in ("own", "plain", "from"))
    assert got.meta["projection"]["projected"] == 0 and not got.projection.any()
    assert np.array_equal(got.visibility, own.visibility) and np.array_equal(got.bent, own.bent)
    assert not np.array_equal(own.visibility, plain.visibility)      # the map matters here
    # without the tangent-space maps: no normal.png, the asset's map kept with its TANGENT
    assert main(["bake", str(low), "--from", str(far), "-o", str(tmp_path / "flat.vm"),
                 "--no-tangent-space", *flags]) == 0
    flat = read_bundle(tmp_path / "flat.vm")
    assert not (flat.path / "normal.png").exists() and np.array_equal(flat.visibility, got.visibility)
    from baker.gltf.readback import load_bundle_tangents

    assert load_bundle_tangents(flat.path / "mesh.glb") is not None


def _card_scene(path, mode):
    """A 20 × 20 ground at y = 0 under a 2 × 2 card at y = 0.25 (x, z in [−1, 1]): "cut" an 8 × 8
    checkerboard of alphaMode MASK cut-outs, "holed" its opaque cells as geometry, "opaque" the
    card whole.  As a GLB (trimesh)."""
    import trimesh
    from PIL import Image

    def quad(x0, x1, z0, z1, y, **visual):
        m = trimesh.Trimesh([[x0, y, z0], [x1, y, z0], [x1, y, z1], [x0, y, z1]], [[0, 1, 2], [0, 2, 3]],
                            process=False)
        m.visual = trimesh.visual.TextureVisuals(**visual) if visual else m.visual
        return m

    ground = quad(-10, 10, 10, -10, 0.0)                       # wound to face +Y
    if mode == "holed":
        cells = [quad(-1 + j / 4, -1 + (j + 1) / 4, -1 + i / 4, -1 + (i + 1) / 4, 0.25)
                 for i in range(8) for j in range(8) if (i + j) % 2 == 0]
        card = trimesh.util.concatenate(cells)
    else:
        i = np.arange(32) // 4
        rgba = np.full((32, 32, 4), 255, np.uint8)
        rgba[..., 3] = np.where((i[:, None] + i[None, :]) % 2 == 0, 255, 0)
        material = trimesh.visual.material.PBRMaterial(
            baseColorTexture=Image.fromarray(rgba, "RGBA") if mode == "cut" else None,
            alphaMode="MASK" if mode == "cut" else "OPAQUE", alphaCutoff=0.5 if mode == "cut" else None)
        card = quad(-1, 1, -1, 1, 0.25, uv=[[0, 1], [1, 1], [1, 0], [0, 0]], material=material)
    path.write_bytes(trimesh.Scene([ground, card]).export(file_type="glb"))
    return path


def test_high_cutouts_let_rays_through(tmp_path):
    """HIGH = a ground under a checkerboard card (alphaMode MASK): LOW just above the ground is
    projected onto it, and its V is that of HIGH with the holes cut in the geometry (within the
    rays' tolerance), far lighter than under the opaque card."""
    low = flat_plane(tmp_path / "low.obj", 0.01)
    v = {}
    for name in ("cut", "holed", "opaque"):
        high = _card_scene(tmp_path / f"{name}.glb", name)
        out = tmp_path / f"{name}.vm"
        assert main(["bake", str(low), "--from", str(high), "-o", str(out), "--resolution", "32",
                     "--rays", "256", "--ray-distance", "0.05", "--ray-distance-unit", "mesh",
                     "--weighting", "uniform", "--quiet"]) == 0
        b = read_bundle(out)
        assert b.meta["projection"]["kept_low"] == 0
        v[name] = b.visibility[b.coverage]
    assert abs(v["cut"].mean() - v["holed"].mean()) < 0.01
    assert np.abs(v["cut"] - v["holed"]).mean() < 0.03
    assert v["opaque"].mean() < v["holed"].mean() - 0.2


def test_from_bake_carries_the_transfer(pair, tmp_path):
    """--transfer with --from: transfer.exr holds HIGH's transfer at the projected texels (and
    LOW's own at the misses).  With cosine weighting each texel's T_0 is Y_0 · π · V exactly
    (the open hemisphere's part less the blocked rays' π Y_0 each), so it must follow V."""
    assert bake(pair, tmp_path / "t.vm", "--transfer") == 0
    got = read_bundle(tmp_path / "t.vm")
    assert got.transfer is not None and got.transfer.shape == (RES, RES, 25)
    assert got.meta["version"] == 3 and got.projection[got.coverage].any()
    y00 = 0.5 / np.sqrt(np.pi)
    t0 = got.transfer[..., 0][got.coverage & (got.projection > 0.5)]
    v = got.visibility[got.coverage & (got.projection > 0.5)]
    np.testing.assert_allclose(t0, y00 * np.pi * v, atol=2e-3)    # half floats: 2⁻¹¹ of T
