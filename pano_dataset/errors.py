"""The one exception type for user mistakes: the CLI prints its message and exits with 2."""


class PanoError(Exception):
    """A problem with what the user asked for (bad name, value or file), not a bug."""


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name where it has none): what a
    one-line error quotes of a library's exception."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
