"""The environments' defaults and names that the command line shows too, in a module without numpy so that
the parser can read them (a fast `vismap --help`: tests/system/test_startup.py)."""

DEFAULT_SIZE = (128, 64)      # the irradiance map's width × height (equirect 2:1)
DEFAULT_MAX_LIGHTS = 4        # compact lights split off an environment, at most
METHODS = ("exact", "sh9")    # irradiance: the exact convolution, or nine SH coefficients
DEFAULT_SOURCE_HEIGHT = 128   # the exact method area-averages the environment to these rows
MAPPINGS = ("equirect", "angular")   # an environment file's mapping (angular: a light probe)
