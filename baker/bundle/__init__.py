"""The bake bundle, specified in docs/bundle-format.md.

    spec      its names (files, channels, versions, bake.json keys) and the Bundle read back
    write     written whole, atomically, replacing only vismap's own bundles
    read      read back and checked: version, files, maps, mesh and map belong together
    mismatch  what changed in a mesh.glb that is not the one baked
    shaded    texture-space results of `vismap shade` stored in <bundle>/shaded/
"""
