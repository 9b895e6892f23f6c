"""The one exception type for bad user input: the CLI prints its message on one line, exit 2."""


class UserError(Exception):
    """A problem with what the user gave us (a file, a flag, a value), not a bug in vismap."""
