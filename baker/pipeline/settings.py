"""The options of a bake beyond its rays as one table: each BakeSettings field with its
`vismap bake` flag, default, range or choices, and help (the rays' are baker.rays.settings').

BakeSettings (baker.pipeline.bake) takes its defaults and its checks from here and
viewer.cli.bake builds its flags from it.  No numerical library is imported here: the command
line reads the table to build `vismap bake --help` (tests/system/test_startup.py).
"""

from __future__ import annotations

from ..common.names import BLUR_MAX
from ..rays.settings import Option

# In the order BakeSettings.validate checks them (the resolution first, then the rays, then the rest).
BAKE_OPTIONS = (
    Option("resolution", "--resolution", int, 400, "square map size in texels", lo=8, hi=8192,
           invalid="resolution {value} out of range [{lo}, {hi}]"),
    Option("blur", "--blur", float, 0.0,
           f"chart-aware Gaussian blur in texels (0: off; at most {BLUR_MAX:g})",
           lo=0, hi=BLUR_MAX, metavar="SIGMA"),
    Option("crease_angle", "--crease-angle", float, 60.0,
           "normals are split where faces meet at more than this (degrees), when the file has none",
           lo=0, hi=180),
    Option("uv_set", "--uv-set", int, 0,
           "the source's UV set (glTF TEXCOORD_N) to bake into when its UVs are kept",
           lo=0, hi=7, integer=True, invalid="{flag} {value!r}: a UV set number from {lo} to {hi}",
           metavar="N"),
    Option("normal_convention", "--normal-convention", str, "opengl",
           "green channel of bent_normals_tangent.*: opengl (+Y up: glTF, Blender, "
           "Unity) or directx (flipped: Unreal)",
           choices=("opengl", "directx"), invalid="{flag} {value!r}: {choices}"),
    Option("uv", "--uv", str, "auto",
           "keep the mesh's UVs, build an xatlas atlas, or keep them when valid",
           choices=("auto", "keep", "atlas"), invalid="unknown {flag} mode {value!r}"),
    Option("padding", None, int, 2, "texels between the charts of a built atlas"),
    Option("tangent_space", "--no-tangent-space", bool, True,
           "object space only: no bent_normals_tangent.* and no TANGENT in mesh.glb "
           "(MikkTSpace and the conversion cost ~8 s per million triangles, ~15 s "
           "at 4096²); without it both are written"),
    Option("ignore_normal_map", "--ignore-normal-map", bool, False,
           "bake about the interpolated normal, not the asset's normal map (by default a "
           "material's normalTexture tilts each texel's hemisphere and cosine)"),
    Option("ray_distance", "--ray-distance", str, "0.02",
           "--from: how far the projection looks from LOW's surface, FRONT[,BACK] (outward, "
           "inward; BACK = FRONT when one), in --ray-distance-unit", metavar="FRONT[,BACK]"),
    Option("ray_distance_unit", "--ray-distance-unit", str, "diagonal",
           "--from: --ray-distance as a fraction of LOW's bounding-box diagonal, or in mesh units",
           choices=("diagonal", "mesh"), invalid="{flag} {value!r}: {choices}"),
    Option("match_by_name", "--match-by-name", bool, False,
           "--from: LOW's parts X_low project onto, and are occluded by, HIGH's parts X_high only "
           "(glTF node or mesh names): close parts need not be exploded"),
    Option("low_occludes", "--low-occludes", bool, False,
           "--from: LOW's other parts (glTF names, else its connected pieces) occlude too, "
           "beside HIGH"),
)
BAKE = {option.field: option for option in BAKE_OPTIONS}
