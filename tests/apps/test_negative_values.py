"""A value that starts with "-" but is a number or a comma vector of numbers is a value, not an
option, in every verb's parser (`--eye -5,21,-12` as `--eye=-5,21,-12`); anything else that
starts with "-" is still an option, and bad vectors are still one line and exit 2."""

from __future__ import annotations

import pytest

from viewer.cli import NEGATIVE_VALUE, build_parser, main


def parse(*argv):
    return build_parser().parse_args([str(a) for a in argv])


@pytest.mark.parametrize("text", ["-5", "-0.5", "-.5", "-5.", "-1e-3", "-1E+300", "-inf", "-NaN",
                                  "-5,21,-12", "-1.5,+2,3e2", "-0,-0,-1"])
def test_numbers_and_vectors_are_values(text):
    assert NEGATIVE_VALUE.match(text)


@pytest.mark.parametrize("text", ["-o", "-q", "--eye", "-", "-5,", "-5,,1", "-e5", "-5,a", "-x1", "-1-2"])
def test_options_and_words_are_not(text):
    assert not NEGATIVE_VALUE.match(text)


def test_every_verb_takes_negative_values_and_vectors():
    a = parse("view", "b.vm", "--eye", "-5,21,-12", "--target", "-1,-2,-3", "--up", "0,-1,0",
              "--exposure", "-1.5", "--env-rotation", "-90")
    assert (a.eye, a.target, a.up, a.exposure, a.env_rotation) == ("-5,21,-12", "-1,-2,-3", "0,-1,0", "-1.5", -90.0)
    assert parse("filter-env", "e.hdr", "--rotation", "-30").rotation == -30.0
    a = parse("shade", "b.vm", "e.hdr", "--rotation", "-1e2", "--seed", "-1")
    assert (a.rotation, a.seed) == (-100.0, -1)
    assert parse("bake", "m.glb", "--seed", "-1").seed == -1
    # the same as with "=": one meaning whichever way it is written
    assert parse("view", "b.vm", "--eye=-5,21,-12").eye == "-5,21,-12"


def test_options_after_a_flag_are_still_options(capsys):
    with pytest.raises(SystemExit) as exc:
        parse("view", "b.vm", "--eye", "--headless")
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--eye: expected one argument" in err[0]


def test_a_bad_negative_vector_is_one_line_exit_2(capsys, tmp_path):
    code = main(["view", str(tmp_path / "missing.vm"), "--eye", "-5,21", "--screenshot", str(tmp_path / "x.png")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert "--eye '-5,21': expected three numbers X,Y,Z" in err[0]


def test_a_negative_rotation_runs(tmp_path, capsys):
    import numpy as np

    from baker.common.images import write_exr

    env = tmp_path / "sky.exr"
    write_exr(env, np.ones((8, 16, 3), np.float32))
    out = tmp_path / "e.exr"
    assert main(["filter-env", str(env), "-o", str(out), "--rotation", "-30", "--size", "16x8",
                 "--lights", "0", "--no-report", "--quiet"]) == 0
    assert out.is_file()
