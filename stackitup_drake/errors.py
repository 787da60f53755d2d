"""Errors that describe a user's mistake (bad file, bad sketch).

The command-line tool prints these as one line and exits non-zero; anything
else escaping is a bug and keeps its traceback.
"""


class StackitupError(Exception):
    """A problem with the user's input, reported as one clear line."""


class LibraryError(StackitupError):
    """A block library file that cannot be used."""


class SketchError(StackitupError):
    """A sketch that cannot be read or contains no usable block."""


class StructureError(StackitupError):
    """A structure file that is malformed or physically impossible."""
