"""Start-up (issue 12): building the `vismap` parser imports no numerical library, and the bake
reaches its first line before trimesh and scipy.  What is checked is what gets imported (in a
fresh interpreter), never a time: these machines are noisy; `vismap bench --only startup`
reports the times."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("trimesh", "scipy", "embreex", "OpenImageIO", "moderngl", "PIL", "xatlas", "networkx",
         "numpy", "glfw", "imageio")


def loaded_after(code: str) -> list[str]:
    """The HEAVY top-level packages in sys.modules after running `code` in a fresh Python."""
    probe = (f"{code}\nimport json, sys\n"
             f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                         timeout=120, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_the_probe_sees_an_import():
    # negative control: the check does see a heavy import
    assert "numpy" in loaded_after("import viewer.cli.bake; import baker.pipeline.bake")
    assert "trimesh" in loaded_after("import trimesh")


def test_building_the_parser_imports_no_numerical_library():
    assert loaded_after("import viewer.cli; viewer.cli.build_parser()") == []


@pytest.mark.parametrize("verb", ["bake", "bake-many", "filter-env", "shade", "view", "demo", "figures", "bench"])
def test_a_verbs_help_imports_no_numerical_library(verb):
    code = ("import contextlib, io, viewer.cli\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
            f"    viewer.cli.main([{verb!r}, '--help'])")
    assert loaded_after(code) == []


def test_the_bake_reaches_its_first_line_before_trimesh_and_scipy():
    """baker.pipeline.bake (what `vismap bake` imports before its estimate line) leaves trimesh, scipy and
    xatlas to the stages that use them."""
    assert set(loaded_after("import baker.pipeline.bake")).isdisjoint({"trimesh", "scipy", "xatlas", "networkx"})


def test_the_restated_names_match_their_homes():
    from baker.environments import irradiance, lights
    from baker.common.display import TONEMAPS
    from viewer.cli import env, view
    from viewer.numpy_shading import MODES

    assert env.DEFAULT_SIZE == irradiance.DEFAULT_SIZE
    assert env.DEFAULT_MAX_LIGHTS == lights.DEFAULT_MAX_LIGHTS
    assert view.MODES == MODES and view.TONEMAPS == TONEMAPS


def test_the_startup_bench_section_is_registered():
    from viewer.bench import cli, startup

    assert cli.SECTIONS["startup"] == "viewer.bench.startup"
    seconds = startup.first_line_seconds([sys.executable, "-c", "print('one'); print('two')"])
    assert 0 < seconds < 120
