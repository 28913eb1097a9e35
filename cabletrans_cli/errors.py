"""Errors that reach the user as one sentence and exit code 2."""


class InputError(Exception):
    """Bad user input (spec, argument, log file): the message is one clear sentence."""
