"""The one error type users see: a clear line, exit code 2, no traceback."""


class UserError(Exception):
    """Bad input from the user (config, scenario, creature, paths). The CLI prints it as one line."""
