"""The one `WxH` parser of the command line (viewer.cli.parse_wxh), and each verb's own wording
and limits around it: filter-env (2:1, at most 4096 wide) and view/demo (at most 8192 a side)."""

from __future__ import annotations

import argparse

import pytest

from baker.common.errors import UserError
from viewer.cli import env, parse_wxh, view


@pytest.mark.parametrize("text, size", [("128x64", (128, 64)), ("128X64", (128, 64)), ("0x-3", (0, -3)),
                                        (" 64x32", (64, 32))])
def test_parse_wxh_reads_two_integers(text, size):
    assert parse_wxh(text) == size


@pytest.mark.parametrize("text", ["big", "", "x", "64", "1x2x3", "1.5x2", "64 by 32"])
def test_parse_wxh_refuses_anything_else(text):
    with pytest.raises(ValueError):
        parse_wxh(text)


def test_each_verb_keeps_its_words_and_limits():
    assert env._size("256x128") == (256, 128) and view.parse_size("1280x720") == (1280, 720)
    with pytest.raises(argparse.ArgumentTypeError, match=r"size 'big' is not WIDTHxHEIGHT \(e.g. 128x64\)"):
        env._size("big")
    with pytest.raises(argparse.ArgumentTypeError, match="must be 2:1"):
        env._size("64x64")
    with pytest.raises(UserError, match=r"--size 'big': expected WIDTHxHEIGHT, e.g. 1280x720"):
        view.parse_size("big")
    with pytest.raises(UserError, match="width and height must be positive"):
        view.parse_size("0x48")
    assert view.parse_size("64x64") == (64, 64)        # any aspect for a frame
