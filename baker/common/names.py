"""Names and limits the command line shows, in a module without numpy so that a parser can read
them before any numerical library is loaded (a fast `vismap --help`: tests/system/test_startup.py).
Each has its one home here; the modules that check or use them import them."""

SEED_MAX = 2**32 - 1                   # random seeds (--seed)
THREADS_MAX = 1024                     # worker threads (--threads)
BLUR_MAX = 64.0                        # the chart-aware blur's sigma, texels (--blur)
TONEMAPS = ("none", "aces", "reinhard")   # tone maps, in the GLSL's numbering (display, viewer)
