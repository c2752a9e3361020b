"""The CLI's one error type: a problem with the user's input, reported as one line without a traceback."""


class CliError(Exception):
    """A problem with the user's input, reported as one line without a traceback."""
