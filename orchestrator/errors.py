"""The one exception type the command line turns into a one-line message and exit code 2."""


class MdofError(Exception):
    """Bad input or a failed run: the message names the file, key, variable or FMU."""
