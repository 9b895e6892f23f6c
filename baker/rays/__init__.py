"""The rays of the bake: directions, Embree, and V and B per texel (seed §1, §3–§5).

    sampling          Halton points (the seed's class), Cranley–Patterson rotation, warps
    raytrace          a thin wrapper of our own around Embree (occlusion queries)
    passes            which hits let a ray pass: cut-outs (alphaMode MASK, BLEND), back faces
    settings          the rays' options as one table (flag, default, range, help): no numpy
    visibility        V and B per surface point: fixed, adaptive (seed §4), AO only (seed §5)
    tiles             the ray stage in fixed-size tiles, traced here or on a cluster
    checkpoint        finished tiles kept on disk, so an interrupted bake goes on from them
    cluster           tiles on a Dask cluster (`--scheduler`)
    light_visibility  how much of a compact light's disc a point sees (soft shadows)
"""
