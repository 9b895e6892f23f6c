"""conftest's `frame_artifacts`: a failing frame comparison leaves its expected, actual and
difference images (PNG) in $VISMAP_TEST_ARTIFACTS and names them in the failure's message."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest


@pytest.fixture
def artifacts(tmp_path, monkeypatch) -> Path:
    """Requested before frame_artifacts, so that it reads this folder."""
    monkeypatch.setenv("VISMAP_TEST_ARTIFACTS", str(tmp_path))
    return tmp_path


def test_failing_comparison_writes_and_names_the_images(artifacts, frame_artifacts):
    from PIL import Image

    expected = np.zeros((12, 16, 4), np.float32)
    expected[..., :3] = 0.5
    actual = expected.copy()
    actual[3:5, 6:9, 0] = 2.0
    with pytest.raises(AssertionError) as info:
        with frame_artifacts("demo frame", expected, actual):
            np.testing.assert_allclose(actual, expected)
    message = str(info.value)
    assert "Mismatched elements" in message  # the comparison's own message comes first
    paths = {label: Path(p) for label, p in re.findall(r"^\s+(\w+): (\S+)$", message, re.M)}
    assert set(paths) == {"expected", "actual", "difference"}
    for path in paths.values():
        assert path.is_file() and artifacts in path.parents and path.name.startswith("demo_frame-")
    diff = np.asarray(Image.open(paths["difference"]))
    assert diff.shape == (12, 16)
    assert diff[3:5, 6:9].min() == 255 and diff.sum() == diff[3:5, 6:9].sum()


def test_sampled_pixels_are_laid_out_as_a_frame(artifacts, frame_artifacts):
    from PIL import Image

    rows, cols = np.array([0, 2]), np.array([1, 3])
    with pytest.raises(AssertionError) as info:
        with frame_artifacts("pixels", np.full((2, 3), 0.5), np.array([[0.5] * 3, [0.9] * 3]),
                             at=(rows, cols, (4, 5)), encoded=True):
            assert False, "two pixels differ"
    path = Path(re.search(r"actual: (\S+)", str(info.value)).group(1))
    image = np.asarray(Image.open(path))
    assert image.shape == (4, 5, 3)
    assert image[0, 1, 0] == 128 and image[2, 3, 0] == 230 and image.sum() == 3 * (128 + 230)


def test_passing_comparison_writes_nothing(artifacts, frame_artifacts):
    with frame_artifacts("same", np.ones((2, 2)), np.ones((2, 2))):
        assert True
    assert not any(artifacts.rglob("*.png"))
