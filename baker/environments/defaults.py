"""The environments' defaults that the command line shows too, in a module without numpy so that
the parser can read them (a fast `vismap --help`: tests/test_startup.py)."""

DEFAULT_SIZE = (128, 64)      # the irradiance map's width × height (equirect 2:1)
DEFAULT_MAX_LIGHTS = 4        # compact lights split off an environment, at most
