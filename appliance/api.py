"""The appliance's public API: what the panel (ui/) and the CLI may call.

The panel never touches sockets, rings or the robot: every state change goes
through these methods, which check it (pre-motion checks, control
ownership) and raise ``UserError`` with a message fit for the operator when
it is refused. Implemented by ``appliance.service.Appliance``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

Progress = Callable[[float, str], None]  # fraction 0..1, message


@dataclass
class LinkStatus:
    fri_state: str  # "OFF", "MON", "CMD"
    quality: str  # "UNACCEPTABLE", "BAD", "OK", "PERFECT"
    mode: str  # "monitor", "hold", "teach", "execute", "stopped"
    connected: bool  # measurements arriving
    cycles: int
    deadline_misses: int
    latency_p99_us: float
    ft_status: str  # "ok", "no sensor", or the named device error
    ft_samples_missing: int
    message: str = ""  # last refusal or fault, for the operator
    ft_valid_pct: float = float("nan")  # share of the last second's cycles that carried an F/T reading


@dataclass
class LiveState:
    """The newest cycle, for the 3D view and the plots."""

    t_s: float
    q_rad: np.ndarray  # (7,)
    tcp_pose: np.ndarray  # (4, 4) base frame, metres
    wrench_base: np.ndarray  # (6,) compensated contact wrench [fx fy fz tx ty tz], base frame
    tcp_speed_m_s: float
    wrench_valid: bool = True  # False: no F/T reading in the newest cycles (wrench_base is then zeros)


@dataclass
class EpisodeInfo:
    episode_id: int
    kind: str  # "demonstration" or "rollout"
    name: str
    task: str
    board: str
    started_at: str  # ISO 8601 UTC
    duration_s: float
    peak_force_n: float
    path: str
    flags: tuple = ()  # why the episode is not an ordinary one ("the arm left teach mode ..."); empty when fine


@dataclass
class MotionPreview:
    """What a motion will do, shown to the operator before confirming."""

    description: str
    duration_s: float
    path_length_m: float
    peak_force_n: float
    details: tuple = ()  # more (label, text) rows: limits, what depends on the operator


@dataclass
class StrokeRequest:
    """The session waits for the chips weight of this stroke."""

    session_id: int
    stroke_index: int
    phase: str  # "IP", "EXP1", "UP1", "EXP2", "UP2"
    phase_index: int
    phase_total: int


@dataclass
class SessionReport:
    rows: list = field(default_factory=list)  # Table 3.1 columns
    figure_paths: list = field(default_factory=list)
    json_path: str = ""


class ApplianceApi(Protocol):
    # --- state
    def link_status(self) -> LinkStatus: ...
    def live_state(self) -> LiveState | None: ...
    def recent_samples(self, seconds: float) -> np.ndarray: ...  # CYCLE_SAMPLE_DTYPE records

    # --- robot (each refused with UserError when unsafe)
    def set_mode(self, mode: str, who: str = "") -> None: ...  # "monitor", "hold", "teach"
    def estop(self, who: str = "", why: str = "") -> None: ...
    def reset(self, who: str = "") -> None: ...
    def tare(self) -> None: ...
    def calibrate(self, progress: Progress | None = None) -> dict: ...

    # --- demonstrations
    def start_recording(self, name: str, task: str, board: str) -> int: ...
    def stop_recording(self) -> EpisodeInfo: ...
    def episodes(self, kind: str | None = None) -> list[EpisodeInfo]: ...
    def episode_arrays(self, episode_id: int) -> dict: ...
    def delete_episode(self, episode_id: int, who: str = "") -> None: ...
    def run_scripted_demonstrator(self, board: str, progress: Progress | None = None, *, seed: int = 0,
                                  name: str = "") -> EpisodeInfo: ...
    def push_hand(self, force_n: np.ndarray) -> None: ...  # emulator only: the draggable hand

    # --- export
    def export(self, fmt: str, out_dir: str, episode_ids: list[int] | None, progress: Progress | None = None) -> str: ...

    # --- operator events, e-stop, previews, boards (the panel's event log and banner)
    def events(self, since: int = 0) -> list["Event"]: ...  # the kept events with seq > since, oldest first
    def log_event(self, kind: str, message: str, level: str = "info", who: str = "") -> "Event": ...
    def estop_info(self) -> "EstopInfo | None": ...  # who latched the e-stop, why and when; None unless stopped
    def preview_action(self, action: str, **params) -> MotionPreview: ...  # "mode:teach", "calibrate", ...
    def board_presets(self) -> list["BoardPreset"]: ...


EVENT_LOG_SIZE = 100  # events every panel client sees


@dataclass(frozen=True)
class Event:
    """One thing that happened, in the operator's words (the panel's event log)."""

    seq: int  # increasing from 1
    at: str  # ISO 8601 UTC
    kind: str  # "mode", "estop", "link", "motion", "recording", "refusal", "recovery", "store", "sensor", ...
    level: str  # "info", "warning", "error"
    message: str
    who: str = ""  # "browser 3", "command line", "the link's force guard"; empty when nobody in particular


@dataclass(frozen=True)
class EstopInfo:
    who: str
    why: str
    at: str  # ISO 8601 UTC


@dataclass(frozen=True)
class BoardPreset:
    name: str  # "A".."D"
    description: str  # species, size, blade projection
