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
    foreign_datagrams: int = 0  # dropped: from anyone but the locked controller
    implausible_measurements: int = 0  # dropped: from the controller, failed a plausibility check
    controller: str = ""  # host:port of the KRC the link is locked to ('' until heard)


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


# --- improvement sessions (the panel's Improve tab) -----------------------------------------
# The planing improvement wizard (IP reenactments, then PI2 update rounds, UP1/UP2) belongs
# to the appliance (appliance/improvement.py); the panel drives it through the interface
# below, offered when ``supports_improvement(api)``. Flow per stroke: ``preview_next()``
# (shown for confirmation) -> ``run_next_stroke()`` (moves the robot, returns the
# StrokeRequest that now waits) -> ``enter_weight(grams)``; ``correct_weight`` fixes an
# earlier entry. On a real robot the board is registered first (``register_board``).


@dataclass
class SessionProgress:
    strokes_done: int
    strokes_total: int
    phase: str  # phase of the next stroke ("IP", "EXP1", ...), "done" at the end
    finished: bool


@dataclass
class ChipEntry:
    stroke_index: int
    phase: str
    grams: float
    correction_reason: str = ""  # non-empty when the entry was corrected


@dataclass
class SessionSummary:
    session_id: int
    board: str
    demo_id: int
    strokes_done: int
    strokes_total: int
    finished: bool


@dataclass
class BoardFrame:
    """A registered board in the robot's base frame (metres, unit vectors): ``origin_m`` the
    centre of its near end on the top face, the grain along ``along_axis``, ``up_axis`` out of
    the top face; its extent; how it was found and how well the surface fits a plane."""

    origin_m: np.ndarray
    along_axis: np.ndarray
    across_axis: np.ndarray
    up_axis: np.ndarray
    length_m: float
    width_m: float
    tilt_deg: float = 0.0
    flatness_m: float = 0.0  # largest distance of a probed point from the fitted plane
    points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # the probed surface points
    method: str = "probe"  # "probe" (guarded contacts) or "corners" (taught in teach mode)

    def corners_m(self) -> np.ndarray:
        """(4, 3) corners of the top face: near-left, near-right, far-right, far-left."""
        half = 0.5 * self.width_m * self.across_axis
        far = self.length_m * self.along_axis
        o = self.origin_m
        return np.stack([o + half, o - half, o + far - half, o + far + half])

    def pose(self) -> np.ndarray:
        """4x4 board frame in base: x along the grain, y across, z up, origin at the near end."""
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = self.along_axis, self.across_axis, self.up_axis, self.origin_m
        return T

    def to_dict(self) -> dict:
        return {"origin_m": list(map(float, self.origin_m)), "along_axis": list(map(float, self.along_axis)),
                "across_axis": list(map(float, self.across_axis)), "up_axis": list(map(float, self.up_axis)),
                "length_m": float(self.length_m), "width_m": float(self.width_m), "tilt_deg": float(self.tilt_deg),
                "flatness_m": float(self.flatness_m), "points_m": np.asarray(self.points_m, float).tolist(),
                "method": self.method}

    @classmethod
    def from_dict(cls, data: dict) -> "BoardFrame":
        return cls(**{**data, **{k: np.asarray(data[k], dtype=float)
                                 for k in ("origin_m", "along_axis", "across_axis", "up_axis", "points_m")}})


class ImprovementSession(Protocol):
    session_id: int

    def request(self) -> StrokeRequest | None: ...  # the stroke waiting for its weight, else None
    def preview_next(self) -> MotionPreview: ...  # what the next stroke will do; UserError when finished
    def run_next_stroke(self, progress: Progress | None = None) -> StrokeRequest: ...  # moves the robot
    def enter_weight(self, grams: float) -> None: ...  # UserError on a bad value or nothing waiting
    def correct_weight(self, stroke_index: int, grams: float, reason: str) -> None: ...
    def progress(self) -> SessionProgress: ...
    def weights(self) -> list[ChipEntry]: ...
    def report(self) -> SessionReport: ...
    # what the chip dialog shows beside the entry
    def stroke_profile(self, stroke_index: int): ...  # (t_s, normal_force_n) of the stroke's recording, or None
    def stroke_problem(self, stroke_index: int) -> str: ...  # what went wrong in the stroke, "" when nothing


class ImprovementApi(Protocol):
    """Methods an ApplianceApi adds to offer the Improve tab."""

    def start_improvement(self, demo_id: int, board: str) -> ImprovementSession: ...
    def improvement_sessions(self) -> list[SessionSummary]: ...  # newest first, unfinished ones resumable
    def resume_improvement(self, session_id: int) -> ImprovementSession: ...


class BoardRegistrationApi(Protocol):
    """What an ImprovementApi adds on a real robot, where the board is found by touching it."""

    needs_board_registration: bool  # False on the emulator, which knows where the board is
    board_frame: BoardFrame | None  # the board registered last (shown in the 3D view)

    def register_board(self, board: str, progress: Progress | None = None) -> BoardFrame: ...  # moves the robot


def supports_improvement(api) -> bool:
    """True when ``api`` offers the improvement-session methods."""
    return all(callable(getattr(api, name, None)) for name in ("start_improvement", "improvement_sessions", "resume_improvement"))


class ApplianceApi(Protocol):
    # --- state
    def link_status(self) -> LinkStatus: ...
    def live_state(self) -> LiveState | None: ...
    def recent_samples(self, seconds: float) -> np.ndarray: ...  # CYCLE_SAMPLE_DTYPE records

    # --- robot (each refused with UserError when unsafe)
    def set_mode(self, mode: str, who: str = "") -> None: ...  # "monitor", "hold", "teach"
    def estop(self, who: str = "", why: str = "") -> None: ...
    def reset(self, who: str = "") -> None: ...
    def tare(self) -> np.ndarray: ...  # the bias removed from now on, [fx fy fz tx ty tz] (N, N m)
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
