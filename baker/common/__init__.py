"""Helpers every stage shares (no stage imports above this package).

    errors          UserError: bad input, one line on stderr and exit 2 in the CLI
    checks          numbers checked where they enter (flags, settings, files)
    images          image files through OpenImageIO, written atomically
    folders         folders written whole (a bundle), locks, sha256 of files
    locks           folder locks (flock, never waited for): live writers told from dead ones
    safe_files      files read where anyone may write: regular only, links not followed, bounded
    children        child processes killed when the call that started them is left
    progress        progress lines on stderr (a terminal only, not --quiet)
    parallel        array work in blocks on every core
    graph           connected components of edge arrays
    rows            equal rows of arrays found fast and exactly (unique_rows)
    bilinear        the one bilinear lookup (GL_LINEAR on texel centres)
    texture_lookup  a glTF texture read as its sampler says (nearest, linear; wrap modes)
    display         luminance, exposure, tone maps, sRGB
    shading_models  the shading models' names and the defaults every stage shares (albedo)
"""
