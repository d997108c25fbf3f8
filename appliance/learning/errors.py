"""Exceptions raised by the learning package for bad input."""


class LearningError(ValueError):
    """A caller passed data the learning code cannot work with; the message names the problem."""
