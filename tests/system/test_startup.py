"""Start-up: building the `vismap` parser imports no numerical library, and the bake
reaches its first line before trimesh and scipy.  What is checked is what gets imported (in a
fresh interpreter), never a time: these machines are noisy; `vismap bench --only startup`
reports the times."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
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


def parser_flag(verb: str, flag: str):
    """The argparse action of `vismap VERB FLAG`."""
    import argparse

    from viewer.cli import build_parser

    verbs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return next(a for a in verbs.choices[verb]._actions if flag in a.option_strings)


def default_of(function, name: str):
    import inspect

    return inspect.signature(function).parameters[name].default


def test_the_restated_names_match_their_homes():
    """What the parser spells itself (because its home imports numpy) equals that home: the bake
    tables' ranges and choices, and every verb's defaults and choice lists that have a home.
    The bake's own defaults are the settings' (tests/baker/pipeline/test_settings_tables.py)."""
    from dataclasses import fields

    from baker.common import checks, display, shading_models
    from baker.environments import envmap, irradiance, lights
    from baker.pipeline import settings as bake_settings
    from baker.rays import sampling, settings as ray_settings
    from baker.shading import shade
    from baker.texels import filtering
    from viewer import capture, camera
    from viewer.cli import env, view
    from viewer.numpy_shading import MODES
    from viewer.view_data import ViewSettings

    # one home each (baker.common.names, baker.environments.defaults, viewer.modes): the same objects
    assert ray_settings.WEIGHTINGS is sampling.WEIGHTINGS
    assert (ray_settings.SEED_MAX, ray_settings.THREADS_MAX) == (checks.SEED_MAX, checks.THREADS_MAX)
    assert bake_settings.BLUR_MAX is filtering.BLUR_MAX
    for verb in ("bake", "bake-many"):
        assert parser_flag(verb, "--weighting").choices == sampling.WEIGHTINGS

    assert env.DEFAULT_SIZE is irradiance.DEFAULT_SIZE
    assert env.DEFAULT_MAX_LIGHTS == lights.DEFAULT_MAX_LIGHTS
    assert env.METHODS is irradiance.METHODS and env.MAPPINGS is envmap.MAPPINGS
    assert parser_flag("filter-env", "--size").default == irradiance.DEFAULT_SIZE
    assert parser_flag("filter-env", "--method").choices == irradiance.METHODS
    assert parser_flag("filter-env", "--method").default == default_of(irradiance.filter_environment, "method")
    assert parser_flag("filter-env", "--source-height").default == irradiance.DEFAULT_SOURCE_HEIGHT
    for verb in ("filter-env", "shade"):
        assert parser_flag(verb, "--lights").default == lights.DEFAULT_MAX_LIGHTS
        assert parser_flag(verb, "--mapping").choices == envmap.MAPPINGS
    for verb in ("filter-env", "shade", "view"):
        assert parser_flag(verb, "--mapping").default == default_of(envmap.load_environment, "mapping")
    assert parser_flag("shade", "--model").choices == shading_models.MODELS
    for flag, name in (("--albedo", "albedo"), ("--samples", "samples"), ("--seed", "seed"),
                       ("--lights", "max_lights")):
        assert parser_flag("shade", flag).default == default_of(shade.shade, name), flag

    assert view.MODES is MODES and view.TONEMAPS is display.TONEMAPS
    view_settings = {f.name: f.default for f in fields(ViewSettings)}
    for flag, name in (("--mode", "mode"), ("--tonemap", "tonemap"), ("--env-rotation", "env_rotation"),
                       ("--anisotropy", "anisotropy")):
        assert parser_flag("view", flag).default == view_settings[name], flag
    assert parser_flag("view", "--fov").default == default_of(camera.framing_camera, "fov_y")
    assert parser_flag("view", "--fps").default == default_of(capture.write_turntable, "fps")
    for verb in ("view", "demo"):
        assert parser_flag(verb, "--frames").default == default_of(capture.write_turntable, "frames")


def test_the_startup_bench_section_is_registered():
    from viewer.bench import cli, startup

    assert cli.SECTIONS["startup"] == "viewer.bench.startup"
    seconds = startup.first_line_seconds([sys.executable, "-c", "print('one'); print('two')"])
    assert 0 < seconds < 120
