"""The one exception type for user mistakes: the CLI prints its message and exits with 2."""


class PanoError(Exception):
    """A problem with what the user asked for (bad name, value or file), not a bug."""
