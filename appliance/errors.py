"""Errors that are a user's mistake: the CLI prints them in one line."""


class UserError(Exception):
    """Bad input, a missing device, a refused action: said plainly, exit 2."""
