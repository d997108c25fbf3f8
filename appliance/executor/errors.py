"""What an executor refuses or cannot deliver; each message names the rollout and the reason."""
from appliance.errors import UserError


class ExecutorError(UserError):
    """A batch that cannot run: bad settings, a missing back end, a task that cannot be sent."""


class RolloutFailed(ExecutorError):
    """A rollout's task raised: the same inputs would raise again, so it is not rerun.
    ``index`` is the rollout's, ``remote_traceback`` the worker's traceback text."""

    def __init__(self, message: str, index: int, remote_traceback: str = "") -> None:
        super().__init__(message)
        self.index = index
        self.remote_traceback = remote_traceback


class RolloutLost(ExecutorError):
    """A rollout whose worker died or hung on the first run and again on the rerun: the batch
    stops instead of updating without it."""

    def __init__(self, message: str, index: int) -> None:
        super().__init__(message)
        self.index = index
