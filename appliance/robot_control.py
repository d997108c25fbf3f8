"""The robot's modes, the e-stop and checked motions, as methods of the appliance
(appliance/service.py Appliance): every mode change and e-stop goes through the link client
and is said in the event log; every motion is checked before it starts (appliance/motion.py)."""
from __future__ import annotations

import numpy as np

from appliance import motion
from appliance.api import EstopInfo, MotionPreview
from appliance.errors import UserError
from appliance.events import abort_message, utc_now
from appliance.motion import MotionAborted, MotionError
from drivers.fri.client import LinkCommandError
from drivers.fri.trajectory import path_length_m, peak_force_n
from drivers.types import LinkMode


class RobotControl:
    """Part of :class:`appliance.service.Appliance` (its client, watcher and event log)."""

    def set_mode(self, mode: str, who: str = "") -> None:
        names = {"monitor": LinkMode.MONITOR, "hold": LinkMode.HOLD, "teach": LinkMode.TEACH}
        if mode not in names:
            raise UserError(f"unknown mode {mode!r}: use monitor, hold or teach")
        self._require_running()
        before = self.client.status().mode
        if before == LinkMode.STOPPED:
            raise UserError(f"the e-stop is latched ({self._estop_words()}): reset it first")
        self.watcher.expect(names[mode])
        try:
            self.client.set_mode(names[mode])
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None
        if before != names[mode]:
            self.event_log.add("mode", f"mode {mode}", who=who)

    def estop(self, who: str = "", why: str = "") -> None:
        self._require_running()
        already = self.client.status().mode == LinkMode.STOPPED
        self.watcher.expect(LinkMode.STOPPED)
        self.client.estop()
        if not already:
            self._estop = EstopInfo(who or "unknown", why or "the STOP button", utc_now())
            self.event_log.add("estop", f"E-STOP: {self._estop.why}; the arm holds where it is", "error", who=who)

    def reset(self, who: str = "") -> None:
        self._require_running()
        stopped = self.client.status().mode == LinkMode.STOPPED
        self.watcher.expect(LinkMode.HOLD)
        try:
            self.client.reset()
        except LinkCommandError as exc:
            raise UserError(str(exc)) from None
        if stopped:
            self.event_log.add("estop", "e-stop reset: the arm holds", who=who)
        self._estop = None

    def estop_info(self) -> EstopInfo | None:
        """Who latched the e-stop, why and when; None while it is not latched."""
        if self.client is None or self.client.status().mode != LinkMode.STOPPED:
            return None
        return self._estop or EstopInfo("unknown", "the e-stop is latched", "")

    def _estop_words(self) -> str:
        info = self.estop_info()
        return "latched" if info is None else f"{info.why}, by {info.who}"

    def _link_estop(self, why: str) -> None:
        self._estop = EstopInfo("the link's safety guard", why, utc_now())

    def execute(self, points: np.ndarray, timeout_s: float | None = None):
        """Check and stream a trajectory, then wait until it ends (appliance/motion.py); returns
        the final link status. Raises a MotionError naming the violated limit, or why the
        motion stopped early (in the operator's words); the message is kept for the panel."""
        self._require_running()
        try:
            return motion.execute(self.client, points, timeout_s=timeout_s)
        except MotionAborted as exc:
            if exc.state is None or not exc.state.name.startswith("ABORTED"):
                self.message = str(exc)
                raise
            self.message = abort_message(exc.state)
            raise MotionAborted(self.message, exc.state, exc.error) from None
        except MotionError as exc:
            self.message = str(exc)
            raise

    def preview(self, points: np.ndarray, description: str):
        """What a motion will do, for the operator's confirmation."""
        return MotionPreview(
            description=description,
            duration_s=float(points["t_s"][-1]) if len(points) else 0.0,
            path_length_m=path_length_m(points),
            peak_force_n=peak_force_n(points),
        )
