"""`vismap figures` at a tiny size: every output exists and is not blank, and the Figure 4
ordering holds on the procedural environments (a quality regression fails here).

The ordering asserted is the one the full-size run shows with a wide margin (docs/figures/
figure4-quality.md), averaged over four environment rotations:
* under the overcast and the clear sky, the VM (either weighting) is closer to the ray-traced
  reference than shading that ignores occlusion;
* under the overcast and the interior, the cosine-weighted VM is closer than the seed's
  uniform VM.
(Under the interior's small bright lights neither VM beats ignoring occlusion on this mostly
open mask; under the clear sky the two weightings are within a point or two of each other.)
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from viewer import cli
from viewer.figures.cli import MANIFEST, OUTPUTS


@pytest.fixture(scope="module")
def figures(tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    missing = tmp_path_factory.mktemp("no-data") / "absent"
    code = cli.main(["figures", "-o", str(out), "--size", "small", "--real", "--data", str(missing), "-q"])
    assert code == 0
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", [f for files in OUTPUTS.values() for f in files])
def test_every_output_exists_and_is_not_blank(figures, name):
    path = figures / name
    assert path.is_file() and path.stat().st_size > 0
    if path.suffix in (".png", ".gif"):
        from PIL import Image, ImageSequence

        with Image.open(path) as img:
            frames = [np.asarray(f.convert("RGB"), dtype=np.int16) for f in ImageSequence.Iterator(img)]
        assert all(f.std() > 1.0 for f in frames), "a blank (constant) picture"
        if path.suffix == ".gif":
            assert len(frames) > 1 and any(np.abs(a - b).max() > 0 for a, b in zip(frames, frames[1:]))
    elif path.suffix == ".json":
        json.loads(path.read_text())
    else:
        text = path.read_text()
        assert "| overcast |" in text and "| interior |" in text


@pytest.mark.slow
def test_real_table_skipped_cleanly_without_data(figures):
    assert not (figures / "figure4-quality-real.md").exists()
    manifest = json.loads((figures / MANIFEST).read_text())
    assert "real" not in manifest and set(manifest["figures"]) == set(OUTPUTS)


@pytest.mark.slow
def test_figure4_ordering_holds(figures):
    record = json.loads((figures / "figure4-quality.json").read_text())
    table = {e["environment"]: e["models"] for e in record["environments"]}
    assert set(table) == {"overcast", "clear-sky", "interior", "carport"}
    assert all("vm-transfer" in models for models in table.values())
    rmse = {env: {m: v["rel_rmse"] for m, v in models.items()} for env, models in table.items()}
    for env in ("overcast", "clear-sky"):
        for vm in ("vm-uniform", "vm-cosine"):
            assert rmse[env][vm] < rmse[env]["no-occlusion"], (env, vm, rmse[env])
    for env in ("overcast", "interior"):
        assert rmse[env]["vm-cosine"] < rmse[env]["vm-uniform"], (env, rmse[env])
    for e in record["environments"]:
        assert e["reference_noise"] < 0.1 and len(e["per_rotation"]) == 4


def test_figures_rejects_an_unknown_figure(tmp_path, capsys):
    assert cli.main(["figures", "-o", str(tmp_path), "--only", "7"]) == 2
    err = capsys.readouterr().err
    assert "error" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
