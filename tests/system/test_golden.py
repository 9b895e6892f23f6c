"""Today's results, byte for byte: the golden bakes, environments, shades and frames that
tests/golden_cases.py made and keeps in tests/golden/ (hashes.json), made again by this code.

A failure means a result moved: a layout change or refactor that was meant to change nothing
did change something, or a dependency writes other bytes. Regenerate (tests/golden_cases.py)
only when the change of result is meant, and say so in the commit."""

from __future__ import annotations

import json

import pytest

import golden_cases as golden


@pytest.fixture(scope="module")
def produced(tmp_path_factory):
    out = tmp_path_factory.mktemp("golden")
    return golden.produce(golden.INPUTS, out, golden_bundle=golden.GOLDEN / "scene.vm")


@pytest.fixture(scope="module")
def hashes():
    return json.loads(golden.HASHES.read_text())


def test_every_golden_output_is_made(produced, hashes):
    assert sorted(produced) == sorted(hashes)


@pytest.mark.parametrize("name", sorted(json.loads(golden.HASHES.read_text())))
def test_same_bytes_as_the_golden_output(produced, hashes, name):
    assert golden.sha256(produced[name]) == hashes[name], f"{name} changed"


def test_kept_bundle_is_the_one_hashed(hashes):
    """The kept bundle is the fresh bake of its day (so its frames test reading a bundle of today)."""
    for f in golden.BUNDLE_FILES:
        kept = golden.GOLDEN / "scene.vm" / f
        assert golden.sha256(kept) == hashes[f"scene.vm/{f}"], f


def test_hashes_see_a_changed_bit(produced, hashes, tmp_path):
    """Negative control: one flipped bit in a produced file changes its hash."""
    data = bytearray(produced["scene.vm/visibility.exr"].read_bytes())
    data[len(data) // 2] ^= 1
    changed = tmp_path / "changed.exr"
    changed.write_bytes(bytes(data))
    assert golden.sha256(changed) != hashes["scene.vm/visibility.exr"]
