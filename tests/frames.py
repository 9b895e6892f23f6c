"""The frame comparison the viewer tests share: the GPU's linear radiance and its display
image at chosen pixels against the numpy model (viewer.numpy_shading)."""

from __future__ import annotations

import numpy as np

from baker.common import display
from viewer import numpy_shading


def assert_frame_matches(viewer, settings, linear, rows, cols, expected, frame_artifacts) -> None:
    """Linear radiance within rtol 3e-3 / atol 1e-3 of `expected` at (rows, cols), and the
    display image (exposure, tone map, sRGB; colour modes: values as they are) within two 8-bit
    steps; a failure leaves the frames beside the test (frame_artifacts)."""
    mode, rotation = settings.mode, settings.env_rotation
    at = (rows, cols, linear.shape[:2])
    got = linear[rows, cols, :3]
    with frame_artifacts(f"{mode}-{rotation:g}-linear", expected, got, at=at):
        np.testing.assert_allclose(got, expected, rtol=3e-3, atol=1e-3)
    viewer.renderer.display(viewer.target, settings)
    shown = viewer.target.read_display()[rows, cols].astype(int)
    if mode in numpy_shading.COLOUR_MODES:
        want = np.round(np.clip(expected, 0, 1) * 255)
    else:
        want = np.round(display.display(expected, settings.exposure, settings.tonemap) * 255)
    with frame_artifacts(f"{mode}-{rotation:g}-display", want / 255, shown / 255, at=at, encoded=True):
        assert np.abs(shown - want).max() <= 2


def sheet_and_sky(folder, sections: int = 24):
    """(bundle, environment) paths in `folder`: a synthetic bundle of a wavy sheet of
    `sections` (32² map, scenes.synthetic) and its small sky (16 rows), what the viewer's
    command-line and window tests view."""
    from baker.common.images import write_exr
    from scenes import synthetic

    bundle = synthetic.write_synthetic_bundle(folder / "sheet.vm", mesh=synthetic.wavy_sheet(sections),
                                              resolution=32)
    env = folder / "sky.exr"
    write_exr(env, synthetic.sky(16))
    return bundle, env
