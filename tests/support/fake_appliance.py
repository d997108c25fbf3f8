"""TEST DOUBLE: an in-memory ApplianceApi for the panel's unit and browser tests.

Not the appliance. A background thread moves a private MuJoCo model of the
emulator's scene (teach: follows the pushed hand; the scripted demonstrator
and improvement strokes: a planing-like sweep), so the panel has live joint
angles, a TCP pose, a wrench and a speed. Recording keeps the sampled states
in memory. Everything a test wants to check is recorded in ``calls``.
"""
from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import mujoco
import numpy as np

from appliance.api import (BoardPreset, ChipEntry, EpisodeInfo, EstopInfo, Event, LinkStatus, LiveState,
                           MotionPreview, SessionProgress, SessionReport, SessionSummary, StrokeRequest)
from appliance.errors import UserError
from appliance.events import EventLog, utc_now

MODEL_PATH = Path(__file__).resolve().parents[2] / "sim" / "models" / "scene_planing.xml"
Q_HOME = np.array([0.0, -0.5, 0.0, 1.5, 0.0, -0.9, 0.0])  # tool above the board
PHASES = (("IP", 3), ("EXP1", 2), ("UP1", 2))


class FakeAppliance:
    """A clearly fake appliance: same API, no robot, no sockets."""

    def __init__(self, stroke_s: float = 0.6, demo_s: float = 1.0, step_hz: float = 200.0):
        self.calls: list[tuple] = []
        self.stroke_s, self.demo_s = stroke_s, demo_s
        self._model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
        self._data = mujoco.MjData(self._model)
        self._hinge = [int(self._model.jnt_qposadr[j]) for j in range(self._model.njnt)][:7]
        self._tcp = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._lock = threading.RLock()
        self._mode = "monitor"
        self._q = Q_HOME.copy()
        self._hand = np.zeros(3)
        self._wrench = np.zeros(6)
        self._speed = 0.0
        self._tcp_pose = np.eye(4)
        self._t0 = time.monotonic()
        self._message = ""
        self._motion_until = 0.0
        self._recording: dict | None = None
        self._episodes: dict[int, tuple[EpisodeInfo, dict]] = {}
        self._next_episode = 1
        self._sessions: dict[int, FakeImprovementSession] = {}
        self.event_log = EventLog()
        self._estop: EstopInfo | None = None
        self._step_dt = 1.0 / step_hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-appliance", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)

    # --- simulation of the arm
    def _run(self) -> None:
        prev_tcp = None
        while not self._stop.wait(self._step_dt):
            with self._lock:
                now = time.monotonic()
                if self._mode == "teach":
                    self._q[[0, 1, 3]] += 0.002 * np.array([self._hand[1], -self._hand[0], self._hand[2]])
                if self._motion_until > now:
                    phase = 1.0 - (self._motion_until - now) / self._motion_len
                    self._q = Q_HOME + np.array([0.0, -0.25, 0.0, 0.3, 0.0, -0.1, 0.0]) * math.sin(math.pi * phase)
                    self._wrench = np.array([0.0, 0.0, 25.0 * math.sin(math.pi * phase), 0.0, 0.0, 0.0])
                else:
                    self._wrench = np.concatenate([self._hand, np.zeros(3)])
                for adr, q in zip(self._hinge, self._q):
                    self._data.qpos[adr] = q
                mujoco.mj_kinematics(self._model, self._data)
                pose = np.eye(4)
                pose[:3, :3] = self._data.site_xmat[self._tcp].reshape(3, 3)
                pose[:3, 3] = self._data.site_xpos[self._tcp]
                self._speed = 0.0 if prev_tcp is None else float(np.linalg.norm(pose[:3, 3] - prev_tcp) / self._step_dt)
                prev_tcp = pose[:3, 3].copy()
                self._tcp_pose = pose
                if self._recording is not None:
                    rec = self._recording
                    rec["t_s"].append(now - rec["t0"])
                    rec["joint_position_rad"].append(self._q.copy())
                    rec["wrench_ft_base"].append(self._wrench.copy())
                    rec["position_m"].append(pose[:3, 3].copy())

    def _move_for(self, seconds: float, progress=None) -> None:
        """Run a sweep for ``seconds``; interrupted by hold, monitor or STOP."""
        with self._lock:
            if self._mode == "stopped":
                raise UserError("e-stop is latched: reset first")
            if self._mode != "teach":
                self._mode = "execute"
            self._motion_len = seconds
            self._motion_until = time.monotonic() + seconds
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            time.sleep(0.01)
            if progress:
                progress(1.0 - (end - time.monotonic()) / seconds, "moving")
            with self._lock:
                if self._motion_until == 0.0:
                    raise UserError(f"motion interrupted ({self._mode})")
        with self._lock:
            self._motion_until = 0.0
            if self._mode == "execute":
                self._mode = "hold"

    def _interrupt(self) -> None:
        self._motion_until = 0.0

    # --- state
    def link_status(self) -> LinkStatus:
        cycles = int((time.monotonic() - self._t0) * 1000)
        return LinkStatus("CMD", "PERFECT", self._mode, True, cycles, 0, 180.0, "ok", 0, self._message)

    def live_state(self) -> LiveState | None:
        with self._lock:
            return LiveState(time.monotonic() - self._t0, self._q.copy(), self._tcp_pose.copy(), self._wrench.copy(), self._speed)

    def recent_samples(self, seconds: float) -> np.ndarray:
        from drivers.types import CYCLE_SAMPLE_DTYPE

        return np.zeros(0, dtype=CYCLE_SAMPLE_DTYPE)

    # --- robot
    def set_mode(self, mode: str, who: str = "") -> None:
        self.calls.append(("set_mode", mode))
        if mode not in ("monitor", "hold", "teach"):
            raise UserError(f"unknown mode {mode!r}")
        with self._lock:
            if self._mode == "stopped":
                raise UserError("e-stop is latched: reset first")
            self._mode = mode
            self._interrupt()

    def estop(self, who: str = "", why: str = "") -> None:
        self.calls.append(("estop",))
        with self._lock:
            self._mode = "stopped"
            self._interrupt()
            self._message = "e-stop latched"
            self._estop = EstopInfo(who or "unknown", why or "the STOP button", utc_now())
        self.event_log.add("estop", f"E-STOP: {self._estop.why}", "error", who=who)

    def reset(self, who: str = "") -> None:
        self.calls.append(("reset",))
        with self._lock:
            if self._mode == "stopped":
                self._mode = "monitor"
            self._message = ""
            self._estop = None

    def estop_info(self) -> EstopInfo | None:
        return self._estop if self._mode == "stopped" else None

    def events(self, since: int = 0) -> list[Event]:
        return self.event_log.since(since)

    def log_event(self, kind: str, message: str, level: str = "info", who: str = "") -> Event:
        return self.event_log.add(kind, message, level, who)

    def board_presets(self) -> list[BoardPreset]:
        return [BoardPreset(name, f"fake board {name}") for name in "ABCD"]

    def tare(self) -> None:
        self.calls.append(("tare",))

    def calibrate(self, progress=None) -> dict:
        self.calls.append(("calibrate",))
        for i in range(4):
            if progress:
                progress(i / 4, f"pose {i + 1} of 4")
            self._move_for(0.1)
        if progress:
            progress(1.0, "done")
        return {"tool_mass_kg": 1.234, "com_m": [0.0, 0.0, 0.05], "residual_n": 0.12}

    # --- demonstrations
    def start_recording(self, name: str, task: str, board: str) -> int:
        self.calls.append(("start_recording", name, task, board))
        if not name:
            raise UserError("a recording needs a name")
        with self._lock:
            if self._recording is not None:
                raise UserError("already recording")
            eid = self._next_episode
            self._next_episode += 1
            self._recording = {"id": eid, "name": name, "task": task, "board": board, "t0": time.monotonic(),
                               "t_s": [], "joint_position_rad": [], "wrench_ft_base": [], "position_m": []}
        return eid

    def stop_recording(self) -> EpisodeInfo:
        self.calls.append(("stop_recording",))
        with self._lock:
            rec, self._recording = self._recording, None
        if rec is None:
            raise UserError("not recording")
        return self._store(rec, "demonstration")

    def _store(self, rec: dict, kind: str) -> EpisodeInfo:
        # The names of recorder.reader.Episode, which the real appliance returns.
        arrays = {k: np.asarray(rec[k], dtype=float) for k in ("t_s", "joint_position_rad", "wrench_ft_base", "position_m")}
        if len(arrays["t_s"]) == 0:
            arrays = {"t_s": np.zeros(1), "joint_position_rad": self._q[None].copy(),
                      "wrench_ft_base": np.zeros((1, 6)), "position_m": np.zeros((1, 3))}
        peak = float(np.max(np.linalg.norm(arrays["wrench_ft_base"][:, :3], axis=1)))
        info = EpisodeInfo(rec["id"], kind, rec["name"], rec["task"], rec["board"],
                           datetime.now(timezone.utc).isoformat(timespec="seconds"),
                           float(arrays["t_s"][-1]), peak, f"/fake/episode_{rec['id']}.mcap")
        self._episodes[info.episode_id] = (info, arrays)
        return info

    def episodes(self, kind: str | None = None) -> list[EpisodeInfo]:
        return [info for info, _ in self._episodes.values() if kind is None or info.kind == kind]

    def episode_arrays(self, episode_id: int) -> dict:
        if episode_id not in self._episodes:
            raise UserError(f"no episode {episode_id}")
        return self._episodes[episode_id][1]

    def delete_episode(self, episode_id: int, who: str = "") -> None:
        self.calls.append(("delete_episode", episode_id))
        if self._episodes.pop(episode_id, None) is None:
            raise UserError(f"no episode {episode_id}")

    def run_scripted_demonstrator(self, board: str, progress=None, *, seed: int = 0, name: str = "") -> EpisodeInfo:
        self.calls.append(("run_scripted_demonstrator", board))
        with self._lock:
            if self._mode == "stopped":
                raise UserError("e-stop is latched: reset first")
            self._mode = "teach"
        eid = self.start_recording(name or f"scripted {board}", "planing", board)
        try:
            self._move_for(self.demo_s, progress)
        finally:
            info = self.stop_recording()
            with self._lock:
                if self._mode == "teach":
                    self._mode = "hold"
        assert info.episode_id == eid
        return info

    def push_hand(self, force_n) -> None:
        force = np.asarray(force_n, dtype=float)
        self.calls.append(("push_hand", force.copy()))
        with self._lock:
            if self._mode != "teach":
                raise UserError("the hand pushes the arm in teach mode only")
            self._hand = force[:3]

    def export(self, fmt: str, out_dir: str, episode_ids, progress=None) -> str:
        self.calls.append(("export", fmt, list(episode_ids or [])))
        if fmt not in ("lerobot", "hdf5", "csv"):
            raise UserError(f"unknown export format {fmt!r}")
        ids = list(episode_ids) if episode_ids else list(self._episodes)
        if not ids:
            raise UserError("nothing to export")
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / f"export.{ 'csv' if fmt == 'csv' else fmt}"
        lines = ["episode_id,t_s,fz_n"]
        for k, eid in enumerate(ids):
            arrays = self.episode_arrays(eid)
            lines += [f"{eid},{t:.4f},{f:.3f}" for t, f in zip(arrays["t_s"], arrays["wrench_ft_base"][:, 2])]
            if progress:
                progress((k + 1) / len(ids), f"episode {eid}")
            time.sleep(0.05)
        path.write_text("\n".join(lines) + "\n")
        return str(path)

    def preview_action(self, action: str, **params) -> MotionPreview:
        return MotionPreview(f"fake preview of {action}", self.demo_s, 0.42, 25.0)

    # --- improvement sessions (the planing wizard's panel-facing interface)
    def start_improvement(self, demo_id: int, board: str) -> "FakeImprovementSession":
        self.calls.append(("start_improvement", demo_id, board))
        if demo_id not in self._episodes:
            raise UserError(f"no demonstration {demo_id}")
        sid = len(self._sessions) + 1
        self._sessions[sid] = FakeImprovementSession(self, sid, demo_id, board)
        return self._sessions[sid]

    def improvement_sessions(self) -> list[SessionSummary]:
        out = []
        for s in reversed(list(self._sessions.values())):
            p = s.progress()
            out.append(SessionSummary(s.session_id, s.board, s.demo_id, p.strokes_done, p.strokes_total, p.finished))
        return out

    def resume_improvement(self, session_id: int) -> "FakeImprovementSession":
        if session_id not in self._sessions:
            raise UserError(f"no session {session_id}")
        return self._sessions[session_id]


@dataclass
class _Stroke:
    phase: str
    phase_index: int
    phase_total: int


class FakeImprovementSession:
    def __init__(self, app: FakeAppliance, session_id: int, demo_id: int, board: str):
        self.app, self.session_id, self.demo_id, self.board = app, session_id, demo_id, board
        self._plan = [_Stroke(name, i, n) for name, n in PHASES for i in range(n)]
        self._entries: list[ChipEntry] = []
        self._waiting: StrokeRequest | None = None

    def request(self) -> StrokeRequest | None:
        return self._waiting

    def preview_next(self) -> MotionPreview:
        if self._waiting is not None:
            raise UserError("enter the chips weight of the last stroke first")
        if len(self._entries) >= len(self._plan):
            raise UserError("the session is finished")
        s = self._plan[len(self._entries)]
        return MotionPreview(f"stroke {len(self._entries) + 1}: {s.phase} {s.phase_index + 1}/{s.phase_total}",
                             self.app.stroke_s, 0.5, 30.0)

    def stroke_profile(self, stroke_index: int):
        t = np.linspace(0.0, self.app.stroke_s, 50)
        return t, 30.0 * np.sin(np.pi * t / self.app.stroke_s) ** 2

    def stroke_problem(self, stroke_index: int) -> str:
        return ""

    def run_next_stroke(self, progress=None) -> StrokeRequest:
        self.preview_next()
        s = self._plan[len(self._entries)]
        self.app._move_for(self.app.stroke_s)
        self._waiting = StrokeRequest(self.session_id, len(self._entries), s.phase, s.phase_index, s.phase_total)
        return self._waiting

    def enter_weight(self, grams: float) -> None:
        if self._waiting is None:
            raise UserError("no stroke waits for a chips weight")
        _check_grams(grams)
        self._entries.append(ChipEntry(self._waiting.stroke_index, self._waiting.phase, float(grams)))
        self._waiting = None

    def correct_weight(self, stroke_index: int, grams: float, reason: str) -> None:
        _check_grams(grams)
        if not reason.strip():
            raise UserError("a correction needs a reason")
        for i, e in enumerate(self._entries):
            if e.stroke_index == stroke_index:
                self._entries[i] = ChipEntry(stroke_index, e.phase, float(grams), reason)
                return
        raise UserError(f"stroke {stroke_index} has no weight yet")

    def progress(self) -> SessionProgress:
        done = len(self._entries)
        finished = done >= len(self._plan)
        return SessionProgress(done, len(self._plan), "done" if finished else self._plan[done].phase, finished)

    def weights(self) -> list[ChipEntry]:
        return list(self._entries)

    def report(self) -> SessionReport:
        means = {}
        for e in self._entries:
            means.setdefault(e.phase, []).append(e.grams)
        row = {"board": self.board, **{k: round(float(np.mean(v)), 3) for k, v in means.items()}}
        return SessionReport(rows=[row])


def _check_grams(grams) -> None:
    if not isinstance(grams, (int, float)) or not math.isfinite(grams) or not 0 <= grams <= 500:
        raise UserError(f"chips weight must be 0..500 g, got {grams!r}")
