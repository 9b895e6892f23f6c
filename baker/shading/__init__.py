"""Shading in texture space, for the comparisons and the viewer's map modes.

    surface    the surface behind each texel of a bundle, re-rasterised from its mesh
    shade      the models by name: vm, no-occlusion, vm-lights (and reference, below)
    reference  the ray-traced physically accurate direct lighting (MIS)
    metrics    error metrics of a shaded map against the reference
"""
