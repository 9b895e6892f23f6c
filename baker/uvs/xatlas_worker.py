"""Child process of baker.uvs.atlas: one xatlas atlas from an .npz of positions, indices, normals.

`python -m baker.uvs.xatlas_worker IN.npz OUT.npz`.  It runs apart because xatlas segfaults on
some inputs (jpcy/xatlas#146); the parent retries on jittered positions when it dies, and
bounds its time.  It dies with its parent ($VISMAP_PARENT_PID, PR_SET_PDEATHSIG on Linux).
"""

import os
import signal
import sys

import numpy as np
import xatlas


def generate_atlas(p, f, normals, res: int, padding: int, max_chart_area: float):
    """xatlas with charts capped at `max_chart_area`, regenerated at lower texel density until
    it fits in res × res up to a 0.8 shrink (xatlas only approximates the size, 10-65 % over)."""
    chart = xatlas.ChartOptions()
    # xatlas' time grows steeply with chart size (31 s for the 37k-triangle mask's 9 charts,
    # 3 s with charts capped at 1/32 of the surface): cap it, the gutter fill makes seams harmless
    chart.max_chart_area = max_chart_area

    def generate(tpu, r):
        atlas = xatlas.Atlas()
        atlas.add_mesh(p, f, normals)
        pack = xatlas.PackOptions()
        pack.resolution = r
        pack.padding = padding
        pack.bilinear = True
        pack.texels_per_unit = float(tpu)
        atlas.generate(chart, pack)
        return atlas

    atlas = generate(0.0, int(0.8 * res))  # xatlas overshoots: aim low, then scale up to fit
    for _ in range(4):
        # baker.uvs.atlas scales the atlas to the map: a shrink to ≥ 0.8 keeps the gap between
        # charts (≥ 2·padding texels, 2·padding + 1 measured) wider than two conservative bands
        if atlas.atlas_count == 1 and max(atlas.width, atlas.height) <= res / 0.8:
            break
        scale = min(res / max(atlas.width, atlas.height, 1), 1.0) * 0.97
        atlas = generate(atlas.texels_per_unit * scale, 0)
    return atlas


def main(src: str, dst: str) -> None:
    d = np.load(src)
    p, f = d["positions"], d["indices"]
    area = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1).sum()
    atlas = generate_atlas(p, f, d["normals"], int(d["resolution"]), int(d["padding"]),
                           float(area) / float(d["max_charts_area_fraction"]))
    vmapping, indices, uv = atlas[0]
    np.savez(dst, vmapping=vmapping, indices=indices, uv=uv,
             size=np.array([atlas.width, atlas.height, atlas.atlas_count, atlas.chart_count]))


def die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent exits; exit now if it already has."""
    parent = os.environ.get("VISMAP_PARENT_PID")
    if not parent or not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass  # not Linux: the parent's timeout and kill still bound the child
    if str(os.getppid()) != parent:
        sys.exit(1)  # the parent died before the request took effect


if __name__ == "__main__":
    die_with_parent()
    main(sys.argv[1], sys.argv[2])
