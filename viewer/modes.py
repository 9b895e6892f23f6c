"""The viewer's modes by name, in a module without numpy so that `vismap view --help` lists them
before anything numerical is loaded (tests/system/test_startup.py).

"shaded" shows a texture-space map that `vismap shade` stored in the bundle, of the model
`--shaded-model` names (vm by default; viewer.scene.SHADED_MODELS), "reference" the stored
ray-traced one; "ao" shows ρ·V on a white surface (ρ = 1, no tone map) unless told otherwise; "vm-lights" is the VM
on the residual of the environment plus its compact lights (baker.environments.lights), each
shadowed in real time by a shadow map (viewer.shadows); "vm-transfer" those lights and the
residual through the bundle's shadowed SH transfer (a bundle baked with --transfer;
viewer.transfer_maps).  New modes are appended, so the numbers
(and the window's keys 1..N) of the others stay.
"""

MODES = ("vm", "ao", "no-occlusion", "reference", "shaded", "visibility", "bent", "vm-lights",
         "vm-transfer")
#: the modes the web page draws (viewer.web, `vismap export-web`): the stored-map modes need
#: the bundle's shaded store, and vm-transfer its transfer textures, which the page does not load
WEB_MODES = ("vm", "ao", "no-occlusion", "visibility", "bent", "vm-lights")
