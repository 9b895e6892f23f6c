"""One source for every bake default (baker.rays.settings, baker.pipeline.settings): the settings'
fields are their tables', `vismap bake` and `vismap bake-many` build their flags from the same
tables, validation refuses what the tables refuse, naming their flags, and `bake_file()` makes the
same bundle as `vismap bake` with the same parameters."""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import MISSING, fields

import pytest

import golden_cases as golden
from baker.common.errors import UserError
from baker.pipeline.bake import BakeSettings, bake_file
from baker.pipeline.settings import BAKE, BAKE_OPTIONS
from baker.rays.settings import RAY, RAY_OPTIONS
from baker.rays.visibility import RaySettings
from scenes.library import scene_path
from viewer.cli import bake as cli_bake, build_parser, main

VERBS = ("bake", "bake-many")


def field_defaults(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def flag_actions(verb: str) -> dict:
    """`vismap VERB`'s argparse actions by dest."""
    verbs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {a.dest: a for a in verbs.choices[verb]._actions}


def test_the_settings_fields_are_the_tables():
    assert {f.name for f in fields(RaySettings)} == set(RAY)
    assert {f.name for f in fields(BakeSettings)} - {"rays"} == set(BAKE)
    assert field_defaults(RaySettings) == {o.field: o.default for o in RAY_OPTIONS}
    assert field_defaults(BakeSettings) == {o.field: o.default for o in BAKE_OPTIONS}
    flagged = {o.field for o in RAY_OPTIONS + BAKE_OPTIONS if o.flag} - {"rule"}   # RULE of --adaptive
    assert sorted(cli_bake.FLAG_ORDER) == sorted(flagged)


@pytest.mark.parametrize("verb", VERBS)
def test_every_settings_default_is_the_parsers(verb):
    """Each RaySettings and BakeSettings field default is the flag's default, so a default
    restated on either side (and changed on one) fails here."""
    actions = flag_actions(verb)
    defaults = {**field_defaults(BakeSettings), **field_defaults(RaySettings)}
    for name, default in defaults.items():
        if name == "padding":                     # no flag
            assert BAKE[name].flag is None
        elif name == "adaptive":                  # --adaptive [RULE]: absent is off, alone the rule
            assert default is False and actions[name].default is None
            assert actions[name].const == defaults["rule"]
        elif name == "rule":
            assert "rule" not in actions
        elif name == "tangent_space":             # --no-tangent-space: absent is the default, True
            assert default is True and actions[name].default is argparse.SUPPRESS
            assert actions[name].const is False
        else:
            assert actions[name].default == default, name
            assert type(actions[name].default) is type(default), name
    # and as a whole: no flag given is the settings' defaults
    argv = [verb, "mesh.obj"] + (["-o", "out"] if verb == "bake-many" else [])
    assert cli_bake.settings_from_args(build_parser().parse_args(argv)) == BakeSettings()


def test_the_library_and_the_command_line_default_to_cosine():
    assert RaySettings().weighting == BakeSettings().rays.weighting == "cosine"
    assert flag_actions("bake")["weighting"].default == "cosine"


@pytest.mark.parametrize("option", [o for o in RAY_OPTIONS + BAKE_OPTIONS if o.lo is not None or o.choices],
                         ids=lambda o: o.field)
def test_validation_refuses_what_the_table_refuses(option):
    """A value just beyond an option's range (or not among its choices) is refused naming the
    option's flag; its default is taken."""
    if option.choices:
        bad = "no-such-choice"
    elif option.hi is not None:
        bad = option.hi + 1
    else:
        bad = option.lo - 1 if not option.lo_open else option.lo
    if option.field in RAY:
        settings = BakeSettings(rays=RaySettings(**{option.field: bad}))
    else:
        settings = BakeSettings(**{option.field: bad})
    with pytest.raises(UserError) as refused:
        settings.validate()
    named = {"rays": "ray count", "resolution": "resolution"}.get(option.field, option.flag)
    assert named in str(refused.value)
    BakeSettings().validate()


def test_a_non_finite_number_is_refused_naming_its_flag():
    for option in RAY_OPTIONS + BAKE_OPTIONS:
        if option.type is float and option.lo is not None:
            owner = RAY if option.field in RAY else BAKE
            settings = (BakeSettings(rays=RaySettings(**{option.field: math.nan})) if owner is RAY
                        else BakeSettings(**{option.field: math.nan}))
            with pytest.raises(UserError, match=option.flag):
                settings.validate()


PARAMETERS = {"resolution": 24, "rays": 8, "seed": 5}


def same_bundle(a, b) -> bool:
    """The same bytes in every compared file, and the same bake.json but for the clock and machine."""
    for name in golden.BUNDLE_FILES:
        if (a / name).is_file() != (b / name).is_file():
            return False
        if (a / name).is_file() and (a / name).read_bytes() != (b / name).read_bytes():
            return False
    steady = []
    for bundle in (a, b):
        record = json.loads((bundle / "bake.json").read_text())
        for key in golden.MACHINE_KEYS:
            record.pop(key, None)
        steady.append(record)
    return steady[0] == steady[1]


@pytest.fixture(scope="module")
def bundles(tmp_path_factory):
    """The same parameters baked by bake_file() and by `vismap bake`, with the default weighting
    and with the seed's."""
    tmp = tmp_path_factory.mktemp("same-bundle")
    mesh = str(scene_path("sphere-over-plane"))
    flags = [f"--{k}={v}" for k, v in PARAMETERS.items()]
    out = {}
    for weighting in ("default", "uniform"):
        extra = {} if weighting == "default" else {"weighting": weighting}
        out[weighting, "python"] = bake_file(mesh, tmp / f"python-{weighting}.vm", **PARAMETERS, **extra)
        cli = tmp / f"cli-{weighting}.vm"
        argv = ["bake", mesh, "-o", str(cli), *flags, "--quiet"]
        assert main(argv + ([f"--weighting={weighting}"] if extra else [])) == 0
        out[weighting, "cli"] = cli
    return out


@pytest.mark.parametrize("weighting", ["default", "uniform"])
def test_bake_file_makes_the_bundle_vismap_bake_makes(bundles, weighting):
    assert same_bundle(bundles[weighting, "python"], bundles[weighting, "cli"])
    meta = json.loads((bundles[weighting, "python"] / "bake.json").read_text())
    assert meta["weighting"] == ("cosine" if weighting == "default" else "uniform")


def test_the_comparison_sees_the_weighting(bundles):
    """Negative control: the two weightings' bundles differ, in the maps and in bake.json."""
    a, b = bundles["default", "python"], bundles["uniform", "python"]
    assert (a / "visibility.exr").read_bytes() != (b / "visibility.exr").read_bytes()
    assert not same_bundle(a, b)
