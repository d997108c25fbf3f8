"""What the panel shows of a running appliance (appliance/service.py Appliance): the event
log, the link's status, the live state of the arm and the newest samples."""
from __future__ import annotations

import numpy as np

from appliance.api import Event, LinkStatus, LiveState
from drivers.fri.codec import FriQuality, FriState


class PanelState:
    """Part of :class:`appliance.service.Appliance` (its client, recorder and event log)."""

    def events(self, since: int = 0) -> list[Event]:
        return self.event_log.since(since)

    def log_event(self, kind: str, message: str, level: str = "info", who: str = "") -> Event:
        return self.event_log.add(kind, message, level, who)

    def link_status(self) -> LinkStatus:
        if self.client is None:
            return LinkStatus(fri_state="OFF", quality="-", mode="off", connected=False, cycles=0, deadline_misses=0,
                              latency_p99_us=float("nan"), ft_status="-", ft_samples_missing=0,
                              message="the appliance is stopped")
        st = self.client.status()
        stats = st.stats
        return LinkStatus(
            fri_state=FriState(st.fri_state).name if st.fri_state in FriState._value2member_map_ else str(st.fri_state),
            quality=FriQuality(st.quality).name if st.quality in FriQuality._value2member_map_ else str(st.quality),
            mode=st.mode.name.lower(),
            connected=st.cycles > 0 and not st.link_lost,
            cycles=st.cycles,
            deadline_misses=stats["deadline_misses"],
            latency_p99_us=stats["answer_latency_us"]["p99"],
            ft_status="ok" if st.ft_connected else (st.ft_error or "no sensor"),
            ft_samples_missing=stats["ft_missing"],
            message=self.message or st.error or st.hold_reason,
            ft_valid_pct=self._ft_valid_pct() if st.ft_connected else float("nan"),
            foreign_datagrams=stats["foreign_datagrams"],
            implausible_measurements=stats["implausible"],
            controller=st.controller,
        )

    def _ft_valid_pct(self) -> float:
        recent = self.client.latest_samples(int(1000.0 / self.config.robot.cycle_ms))
        return 100.0 * float(recent["ft_valid"].mean()) if len(recent) else float("nan")

    def live_state(self) -> LiveState | None:
        if self.client is None or self.recorder is None:
            return None
        recent = self.client.latest_samples(20)
        if len(recent) == 0:
            return None
        last = recent[-1]
        frames = recent["msr_cart_pos"].reshape(-1, 3, 4)
        tcp = np.eye(4)
        tcp[:3, :] = frames[-1]
        speed = 0.0
        if len(recent) > 1:
            dt = recent["t_host_s"][-1] - recent["t_host_s"][0]
            if dt > 0:
                speed = float(np.linalg.norm(frames[-1, :, 3] - frames[0, :, 3]) / dt)
        wrench_base = np.zeros(6)
        valid = recent[recent["ft_valid"] == 1]
        if len(valid):
            _, comp_base = self.recorder.compensator.contact_wrench_batch(valid["ft_wrench"][-1:], frames[-1:, :, :3])
            wrench_base = comp_base[0]
        return LiveState(t_s=float(last["t_host_s"]), q_rad=last["msr_jnt_pos"].copy(), tcp_pose=tcp,
                         wrench_base=wrench_base, tcp_speed_m_s=speed, wrench_valid=bool(len(valid)))

    def recent_samples(self, seconds: float) -> np.ndarray:
        self._require_running()
        return self.client.latest_samples(int(seconds * 1000.0 / self.config.robot.cycle_ms))
