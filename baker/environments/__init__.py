"""HDR environments and what is computed from them (never from meshes).

    defaults         the defaults the command line shows too (map size, lights): no numpy
    equirect         the lat-long mapping, row angles and edges, exact pixel solid angles
    envmap           load equirect maps and angular probes as linear RGB
    sh9              nine-coefficient spherical harmonics and SH9 irradiance
    shn              SH projection to any band (the residual's, for the shadowed transfer)
    irradiance       cosine-filtered environments: E(n), exact and SH9, and their errors
    cone_irradiance  the environment prefiltered for visible-cone apertures
    lights           compact dominant lights split off (sun, lamps) and the residual
    sampler          importance sampling by luminance × solid angle (the reference's)
"""
