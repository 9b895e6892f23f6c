"""The whole jobs, over every stage.

    bake      one mesh file → one bundle (estimate, load, UVs, rasterise, rays, filter, write)
    batch     bake-many: many meshes, here or on a Dask cluster
    costs     what a bake will cost (rays, time, peak memory), said before the work
    projection  high-poly onto low-poly (`--from`): LOW's texels projected onto HIGH and baked there
    pairs     bake-many's LOW:HIGH pairs, and X_low / X_high found by stem
    parts     a --from bake's mesh parts: by glTF name (X_low, X_high) or connected piece
    settings  the bake's options beyond the rays as one table (flag, default, range, help)
"""
